"""Double DQN (the paper, Sec. IV-C and Alg. 1): ConvRL, and SafeRL behind the safety supervisor.

Read top to bottom: the hyperparameters, the replay buffer, the Q-network, the target
(``y = r + gamma * Q_target(s', argmax_a Q(s', a))``, ``y = r`` at termination), then the
two learners. ``DDQN`` is ConvRL; ``SafeDDQN`` is SafeRL: every action it proposes goes
through :class:`~mixed_traffic.safety.SafetySupervisor`, an unsafe one is replaced before
it reaches the env, and the unsafe experience ``(s, a, terminal, r_col)`` goes into the
replay buffer beside the safe one (Alg. 1 lines 6-17).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from mixed_traffic.common.actions import N_ACTIONS
from mixed_traffic.env.observe import EGO_OBS_SIZE
from mixed_traffic.learner import Learner, Transition
from mixed_traffic.safety import SafetySupervisor
from mixed_traffic.scenarios import Scenario


@dataclass(frozen=True)
class DDQNConfig:
    hidden: int = 64  # units in each of the 2 hidden layers (paper)
    learning_rate: float = 1e-4  # Adam (paper)
    batch_size: int = 256  # K (paper)
    gamma: float = 0.99  # (paper)
    epsilon_start: float = 1.0  # (paper)
    epsilon_end: float = 0.05  # (paper)
    epsilon_decay_epochs: int = 1000  # linear over the first 1000 epochs, then constant (paper)
    target_update_steps: int = 2000  # N: copy the online net to the target every N updates (paper: not given)
    buffer_size: int = 100_000  # transitions kept (paper: not given)
    learning_starts: int = 256  # transitions collected before the first update
    reward_scale: float = 0.01  # rewards are multiplied by this for learning (-2000 -> -20)
    n_step: int = 1  # rewards summed before bootstrapping (1: the paper's one-step target)
    train_freq: int = 1  # decisions between two updates (stable-baselines3's name; 1: the paper's, every decision)
    gradient_steps: int = 1  # mini-batch gradient steps an update (stable-baselines3's name)


class ReplayBuffer:
    """A ring buffer of transitions, one row each in a preallocated CPU tensor.

    A row is ``obs | next_obs | action | reward | terminal | steps | next_allowed``:
    sampling a mini-batch is one ``index_select`` instead of one per field. The fields are
    column views of the rows. ``steps`` is how many decisions the reward sums (n-step
    returns: ``next_obs`` is that many decisions on). ``next_allowed`` (1 or 0 per action)
    marks the actions that can be taken in ``next_obs``: all of them unless :meth:`allow`
    says otherwise.
    """

    FIELDS = ("obs", "next_obs", "action", "reward", "terminal", "steps", "next_allowed")

    def __init__(self, capacity: int, obs_size: int = EGO_OBS_SIZE):
        self.capacity, self.obs_size = capacity, obs_size
        k = obs_size
        self.rows = torch.zeros((capacity, 2 * k + 4 + N_ACTIONS), dtype=torch.float32)
        self.obs, self.next_obs = self.rows[:, :k], self.rows[:, k : 2 * k]
        self.action, self.reward, self.terminal = self.rows[:, 2 * k], self.rows[:, 2 * k + 1], self.rows[:, 2 * k + 2]
        self.steps = self.rows[:, 2 * k + 3]
        self.next_allowed = self.rows[:, 2 * k + 4 :]
        self._rows = self.rows.numpy()  # a numpy view: cheap element writes
        self.size = 0
        self.cursor = 0

    def add(self, obs, action: int, reward: float, next_obs, terminal: bool, steps: int = 1) -> int:
        """Store one row; returns its index."""
        index, k = self.cursor, self.obs_size
        row = self._rows[index]
        row[:k], row[k : 2 * k] = obs, next_obs
        row[2 * k], row[2 * k + 1], row[2 * k + 2], row[2 * k + 3] = action, reward, float(terminal), steps
        row[2 * k + 4 :] = 1.0
        self.cursor = (self.cursor + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return index

    def allow(self, row: int, allowed: np.ndarray) -> None:
        """Mark which actions can be taken in row ``row``'s next state."""
        self._rows[row, 2 * self.obs_size + 4 :] = allowed

    def sample(self, index: torch.Tensor, device: torch.device | None = None) -> tuple[torch.Tensor, ...]:
        """(obs, next_obs, action (int64), reward, terminal, steps, next_allowed (bool)) of the rows ``index``."""
        batch, k = self.rows.index_select(0, index), self.obs_size
        if device is not None:
            batch = batch.to(device)
        fields = batch[:, :k], batch[:, k : 2 * k], batch[:, 2 * k].long(), batch[:, 2 * k + 1], batch[:, 2 * k + 2]
        return (*fields, batch[:, 2 * k + 3], batch[:, 2 * k + 4 :] > 0.5)

    def state_dict(self) -> dict:
        n = self.size
        state = {"size": n, "cursor": self.cursor, **{k: getattr(self, k)[:n].clone() for k in self.FIELDS}}
        state["action"], state["next_allowed"] = state["action"].long(), state["next_allowed"].bool()
        return state

    def load_state_dict(self, state: dict) -> None:
        n = int(state["size"])
        for key in self.FIELDS:
            if key == "steps" and key not in state:  # checkpoints from before n-step returns: one step each
                self.steps[:n] = 1.0
                continue
            getattr(self, key)[:n] = state[key]
        self.size, self.cursor = n, int(state["cursor"])


class QNetwork(nn.Sequential):
    """Q(s, .): 2 fully connected hidden layers of ``hidden`` units with ReLU (the paper, Sec. V-B)."""

    def __init__(self, hidden: int):
        layers = [nn.Linear(EGO_OBS_SIZE, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU()]
        super().__init__(*layers, nn.Linear(hidden, N_ACTIONS))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # F.linear on the layers' parameters: the same arithmetic as calling the layers in turn,
        # without five module calls per forward (a third of this small network's time on the CPU).
        first, _, second, _, last = self
        x = torch.relu(F.linear(x, first.weight, first.bias))
        x = torch.relu(F.linear(x, second.weight, second.bias))
        return F.linear(x, last.weight, last.bias)

    def huber_backward(self, obs: torch.Tensor, action: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """The mean Huber (smooth L1) loss of Q(obs, action) against ``y``, its gradient
        written by hand into each parameter's ``.grad``; returns the loss.

        The same gradient autograd computes (a test holds them equal), in a third of the time
        on the CPU: for a network this small, autograd's bookkeeping costs more than the
        arithmetic. Call it under ``torch.no_grad()``; the ``.grad`` tensors must exist.
        """
        first, _, second, _, last = self
        h1 = torch.relu(F.linear(obs, first.weight, first.bias))
        h2 = torch.relu(F.linear(h1, second.weight, second.bias))
        q = F.linear(h2, last.weight, last.bias)
        taken = action[:, None]
        q_taken = q.gather(1, taken).squeeze(1)
        loss = F.smooth_l1_loss(q_taken, y)
        d_q = torch.zeros_like(q).scatter_(1, taken, (q_taken - y).clamp_(-1.0, 1.0)[:, None] / len(obs))
        torch.mm(d_q.t(), h2, out=last.weight.grad)
        torch.sum(d_q, 0, out=last.bias.grad)
        d_h2 = (d_q @ last.weight).mul_(h2 > 0)
        torch.mm(d_h2.t(), h1, out=second.weight.grad)
        torch.sum(d_h2, 0, out=second.bias.grad)
        d_h1 = (d_h2 @ second.weight).mul_(h1 > 0)
        torch.mm(d_h1.t(), obs, out=first.weight.grad)
        torch.sum(d_h1, 0, out=first.bias.grad)
        return loss


def q_network(hidden: int) -> QNetwork:
    return QNetwork(hidden)


def flatten_parameters(module: nn.Module) -> torch.Tensor:
    """One flat tensor that holds all of ``module``'s parameters (they become views of it),
    with a flat ``.grad`` whose views are the parameters' ``.grad``.

    Adam on one tensor is one short step instead of one per layer. Call it after moving the
    module to its device (moving it again would undo the views).
    """
    params = list(module.parameters())
    flat = torch.cat([p.detach().reshape(-1) for p in params])
    flat.grad = torch.zeros_like(flat)
    offset = 0
    for p in params:
        n = p.numel()
        p.data = flat[offset : offset + n].view_as(p)
        p.grad = flat.grad[offset : offset + n].view_as(p)
        offset += n
    return flat


def double_dqn_targets(
    online: nn.Module, target: nn.Module, reward, next_obs, terminal, gamma, allowed: torch.Tensor | None = None
):
    """y = r + gamma * Q_target(s', argmax_a Q_online(s', a)), and y = r where terminal.

    ``gamma`` is a number or, with n-step returns, a tensor of each row's ``gamma ** steps``.
    With ``allowed`` ((batch, 9) bool), the argmax runs over the allowed actions of each s' only.
    """
    with torch.no_grad():
        q_next = online(next_obs)
        if allowed is not None:
            q_next = q_next.masked_fill(~allowed, -torch.inf)
        best = q_next.argmax(dim=1, keepdim=True)
        value = target(next_obs).gather(1, best).squeeze(1)
        return reward + gamma * (1.0 - terminal) * value


class DDQN(Learner):
    """ConvRL: Double DQN with epsilon-greedy exploration (the paper, Sec. IV-C)."""

    name = "ddqn"
    many_envs = True  # nothing kept per episode: epsilon follows the latest epoch begun
    masked_targets = False  # bootstrap over every action in s' (SafeDDQN: only those that can be taken)

    def __init__(self, scenario: Scenario, seed: int = 0, device: str = "cpu", **config):
        super().__init__(scenario, seed)
        self.config = DDQNConfig(**config)
        if device == "auto":
            device = "cuda" if torch.cuda.is_available() else "cpu"
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.online = q_network(self.config.hidden)
            self.target = q_network(self.config.hidden)
        self.online.to(self.device)
        self.target.to(self.device)
        self.target.load_state_dict(self.online.state_dict())
        self.parameters = flatten_parameters(self.online)
        self.optimizer = torch.optim.Adam([self.parameters], lr=self.config.learning_rate, foreach=False)
        self.buffer = ReplayBuffer(self.config.buffer_size)
        self.rng = np.random.default_rng(seed)  # exploration
        self.sampler = torch.Generator().manual_seed(seed)  # mini-batches (on the CPU: same on every device)
        self.updates = 0
        self.epsilon = self.config.epsilon_start
        for name in ("n_step", "train_freq", "gradient_steps"):
            value = getattr(self.config, name)
            if isinstance(value, bool) or not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be a whole number of at least 1, got {value!r}")
        self.calls = 0  # update() calls: one a decision; every train_freq-th trains
        self._pending: dict[int, list[tuple]] = {}  # per env: the last decisions, not yet n-step rows

    def begin_epoch(self, epoch: int, env_index: int = 0) -> None:
        self._flush(env_index)  # an epoch cut by the time limit: its last decisions, bootstrapped
        c = self.config
        fraction = min(epoch / c.epsilon_decay_epochs, 1.0) if c.epsilon_decay_epochs > 0 else 1.0
        self.epsilon = c.epsilon_start + fraction * (c.epsilon_end - c.epsilon_start)

    def epoch_stats(self, env_index: int = 0) -> dict:
        return {"epsilon": round(self.epsilon, 6)}

    def settings(self) -> dict:
        return {"config": asdict(self.config)}

    def greedy(self, observation: np.ndarray) -> int:
        with torch.no_grad():
            q = self.online(torch.as_tensor(observation, dtype=torch.float32, device=self.device)[None])
        return int(q.argmax(dim=1).item())

    def act(self, observation, snapshot=None, explore: bool = False, env_index: int = 0) -> int:
        if explore and self.rng.random() < self.epsilon:
            return int(self.rng.integers(N_ACTIONS))
        return self.greedy(observation)

    def observe(self, transition: Transition, env_index: int = 0) -> None:
        self._store(transition, env_index)

    def _store(self, transition: Transition, env_index: int = 0) -> list[int]:
        """Add ``transition`` to the buffer (with n-step returns, the rows it completes);
        returns the rows added whose next state is the transition's (none if it ended the episode)."""
        t, c = transition, self.config
        reward = t.reward * c.reward_scale
        if c.n_step == 1:
            row = self.buffer.add(t.observation, t.action, reward, t.next_observation, t.terminated)
            return [] if t.terminated else [row]
        pending = self._pending.setdefault(env_index, [])
        # copies: a vector env writes each step's observations into the same arrays
        pending.append((np.array(t.observation, dtype=np.float32), t.action, reward, np.array(t.next_observation)))
        if t.terminated:
            self._flush(env_index, t.next_observation, terminal=True)
            return []
        if len(pending) < c.n_step:
            return []
        return [self._emit(pending, t.next_observation, False)]

    def _emit(self, pending: list[tuple], next_obs, terminal: bool) -> int:
        """The row of ``pending``'s first decision: its rewards summed to ``next_obs``; drops it."""
        gamma, total = self.config.gamma, 0.0
        for _, _, reward, _ in reversed(pending):
            total = reward + gamma * total
        obs, action, _, _ = pending.pop(0)
        return self.buffer.add(obs, action, total, next_obs, terminal, steps=len(pending) + 1)

    def _flush(self, env_index: int, next_obs=None, terminal: bool = False) -> None:
        """Store every pending decision of env ``env_index`` (at the episode's end, or, cut by
        the time limit, at the next epoch's start: bootstrapped from the last state)."""
        pending = self._pending.get(env_index)
        if not pending:
            return
        next_obs = pending[-1][3] if next_obs is None else next_obs
        while pending:
            self._emit(pending, next_obs, terminal)

    def update(self) -> dict[str, float]:
        """Called once a decision: every ``train_freq``-th call, ``gradient_steps`` mini-batch steps
        (none until the buffer holds ``learning_starts`` transitions). ``target_update_steps``
        counts gradient steps."""
        c, b = self.config, self.buffer
        self.calls += 1
        if self.calls % c.train_freq or b.size < max(c.learning_starts, c.batch_size):
            return {}
        for _ in range(c.gradient_steps):
            loss = self._gradient_step()
        return {"loss": loss}

    def _gradient_step(self) -> float:
        c, b = self.config, self.buffer
        index = torch.randint(0, b.size, (c.batch_size,), generator=self.sampler)
        obs, next_obs, action, reward, terminal, steps, allowed = b.sample(index, self.device)
        allowed = allowed if self.masked_targets else None
        gamma = c.gamma if c.n_step == 1 else c.gamma**steps
        y = double_dqn_targets(self.online, self.target, reward, next_obs, terminal, gamma, allowed)
        with torch.no_grad():
            loss = self.online.huber_backward(obs, action, y)
            self.optimizer.step()
        self.updates += 1
        if self.updates % c.target_update_steps == 0:
            self.target.load_state_dict(self.online.state_dict())
        return loss.item()

    def state_dict(self, full: bool = True) -> dict:
        state = {"config": asdict(self.config), "online": self.online.state_dict()}
        if full:
            state.update(
                target=self.target.state_dict(),
                optimizer=self.optimizer.state_dict(),
                buffer=self.buffer.state_dict(),
                rng=self.rng.bit_generator.state,
                sampler=self.sampler.get_state(),
                updates=self.updates,
                calls=self.calls,
                epsilon=self.epsilon,
                pending={
                    str(env): [[torch.as_tensor(o), a, r, torch.as_tensor(n)] for o, a, r, n in entries]
                    for env, entries in self._pending.items()
                    if entries
                },
            )
        return state

    def load_state_dict(self, state: dict) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state.get("target", state["online"]))
        if "optimizer" in state:
            self.optimizer.load_state_dict(state["optimizer"])
            self.buffer.load_state_dict(state["buffer"])
            self.rng.bit_generator.state = state["rng"]
            self.sampler.set_state(state["sampler"])
            self.updates, self.epsilon = int(state["updates"]), float(state["epsilon"])
            self.calls = int(state.get("calls", 0))  # a checkpoint from before train_freq: it trained every call
            self._pending = {
                int(env): [(o.numpy(), int(a), float(r), n.numpy()) for o, a, r, n in entries]
                for env, entries in state.get("pending", {}).items()
            }


REFINEMENTS = (  # departures from the paper, on by default
    "braking_margin",
    "exempt_followers",
    "safe_targets",
    "skip_still_unsafe",
    "n_step",
)
SAFE_N_STEP = 10  # SafeRL's n-step returns: 2 s of decisions (the paper's, and ConvRL's: 1)


class SafeDDQN(DDQN):
    """SafeRL: DDQN behind the safety supervisor (the paper, Sec. IV-B; Alg. 1 lines 6-17).

    ``supervisor`` options (``t_pred``, ``d_s``, ``prediction``...) override the scenario's.

    Five departures from the paper (:data:`REFINEMENTS`), each on by default and each
    switchable, and a sixth off by default; ``paper_faithful=True`` turns off those not given
    explicitly:

    - ``braking_margin`` (the supervisor's): the gap to an MV ahead must leave room to brake.
    - ``exempt_followers`` (the supervisor's): a follower in the ego's lane is no conflict.
    - ``safe_targets``: the target's argmax over s' runs over the actions that can reach
      the env there, the 9 proposals after the supervisor's replacements. The supervised
      policy never takes the others, so their values, learnt only from the unsafe
      experience, do not belong in the value of s'.
    - ``skip_still_unsafe``: the unsafe experience is not stored where the replacement too
      is judged unsafe (every action is: an MV cutting in close ahead), since the state is
      to blame there, not the action.
    - ``n_step`` = :data:`SAFE_N_STEP` (the paper's: 1): the target sums the rewards of 10
      decisions before it bootstraps. Stopped, six of the nine actions leave the ego where
      it is; with one-step targets each such decision bootstraps on the same state's
      maximum over near-equal noisy values, so their overestimate compounds by up to
      ``1 / (1 - gamma)``, standing still came to look worth more than driving (values
      beyond any return the reward allows), and training policies stopped and stayed
      stopped once exploration had faded. Ten-step targets bootstrap once in ten decisions.
    - ``credit_fallback`` (off unless asked for: the stored SafeRL results, the leaderboard's
      training track among them, were made without it): where every action is judged unsafe, every proposal becomes the
      fallback (keep lane and brake), so the proposal is stored with the outcome the
      fallback had. Without it only the fallback's transition is stored there, the other
      actions' values in these states are never learnt, and the greedy policy, braked to a
      standstill by the fallback, went on proposing to brake where nothing was unsafe any
      more (on paper-two-lane-matched the ego stood still for the rest of the episode).
    """

    name = "safe-ddqn"

    def __init__(
        self,
        scenario: Scenario,
        seed: int = 0,
        device: str = "cpu",
        supervisor: dict | None = None,
        safe_targets: bool | None = None,
        skip_still_unsafe: bool | None = None,
        credit_fallback: bool | None = None,
        paper_faithful: bool = False,
        **config,
    ):
        refined = not paper_faithful
        config.setdefault("n_step", SAFE_N_STEP if refined else 1)
        super().__init__(scenario, seed, device, **config)
        supervisor = dict(supervisor or {})
        for name in ("braking_margin", "exempt_followers"):
            supervisor.setdefault(name, refined)
        self.supervisor = SafetySupervisor.from_scenario(scenario, **supervisor)
        self.paper_faithful = bool(paper_faithful)
        self.masked_targets = refined if safe_targets is None else bool(safe_targets)
        self.skip_still_unsafe = refined if skip_still_unsafe is None else bool(skip_still_unsafe)
        self.credit_fallback = bool(credit_fallback)  # None: off, the default
        self.collision_reward = -scenario.reward.w_s  # r_col: what an unsafe action is taught it would cost
        self.last_verdict = None
        # per env (training plays several episodes at once with num_envs > 1):
        self._interventions: dict[int, int] = {}  # in the env's current epoch
        self._last_rows: dict[int, list[int]] = {}  # the buffer rows of the env's last transition (and
        # its credited proposal), whose s' is the state that env acts in next
        self._credited: dict[int, int] = {}  # the proposal to credit with the outcome of the env's next step
        self._hard_brake: dict[int, bool] = {}  # the env's last action is the fallback at its harder deceleration

    def settings(self) -> dict:
        return {
            **super().settings(),
            "paper_faithful": self.paper_faithful,
            "safe_targets": self.masked_targets,
            "skip_still_unsafe": self.skip_still_unsafe,
            "credit_fallback": self.credit_fallback,
            "supervisor": self.supervisor.settings(),
        }

    def brake_deceleration(self, env_index: int = 0) -> float | None:
        """The supervisor's ``fallback_deceleration`` where the last action sent to env
        ``env_index`` is its fallback in place of an unsafe action; otherwise None."""
        return self.supervisor.fallback_deceleration if self._hard_brake.get(env_index) else None

    @property
    def interventions(self) -> int:
        """Actions replaced so far in the current epoch (all envs' current epochs together)."""
        return sum(self._interventions.values())

    def begin_epoch(self, epoch: int, env_index: int = 0) -> None:
        super().begin_epoch(epoch, env_index)
        self._interventions[env_index] = 0
        self._last_rows[env_index] = []
        self._credited.pop(env_index, None)

    def observe(self, transition: Transition, env_index: int = 0) -> None:
        t = transition
        rows = self._store(t, env_index)
        credited = self._credited.pop(env_index, None)
        if credited is not None and credited != t.action:  # one step: the fallback's outcome, this decision's
            row = self.buffer.add(
                t.observation, credited, t.reward * self.config.reward_scale, t.next_observation, t.terminated
            )
            rows = rows if t.terminated else [*rows, row]
        self._last_rows[env_index] = [] if t.terminated else rows

    def epoch_stats(self, env_index: int = 0) -> dict:
        return {**super().epoch_stats(env_index), "interventions": self._interventions.get(env_index, 0)}

    def act(self, observation, snapshot=None, explore: bool = False, env_index: int = 0) -> int:
        proposed = super().act(observation, explore=explore)
        if snapshot is None:
            raise ValueError("safe-ddqn needs the env's snapshot() to supervise its actions")
        judgement = self.supervisor.judge(snapshot)
        verdict = self.supervisor.check(proposed, snapshot, judgement)
        self.last_verdict = verdict
        self._hard_brake[env_index] = verdict.hard_brake
        last_rows = self._last_rows.pop(env_index, [])
        if explore and self.masked_targets and last_rows:  # this state is the last one's s'
            reachable = self.supervisor.reachable(snapshot, judgement)
            for row in last_rows:
                self.buffer.allow(row, reachable)
        if verdict.unsafe:
            self._interventions[env_index] = self._interventions.get(env_index, 0) + 1
            # The unsafe experience, as if it had ended in a collision; with skip_still_unsafe
            # only where the supervisor had a safe alternative: where every action is judged
            # unsafe (an MV cutting in close ahead) the state is to blame, not the action, and
            # labelling whatever was proposed would teach that every action there collides.
            if explore and not (self.skip_still_unsafe and verdict.still_unsafe):
                reward = self.collision_reward * self.config.reward_scale
                self.buffer.add(observation, proposed, reward, observation, True)
            elif explore and self.credit_fallback and verdict.still_unsafe:
                self._credited[env_index] = proposed
        return verdict.replacement
