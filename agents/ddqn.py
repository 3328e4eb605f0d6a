"""Double DQN (SPEC §4, paper Alg. 1): ConvRL, and SafeRL behind the safety supervisor.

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

from mixed_traffic.actions import N_ACTIONS
from mixed_traffic.env.observe import EGO_OBS_SIZE
from mixed_traffic.learner import Learner, Transition
from mixed_traffic.safety import SafetySupervisor
from mixed_traffic.scenario import Scenario


@dataclass(frozen=True)
class DDQNConfig:
    hidden: int = 64  # units in each of the 2 hidden layers (paper)
    learning_rate: float = 1e-4  # Adam (paper)
    batch_size: int = 256  # K (paper)
    gamma: float = 0.99  # (paper)
    epsilon_start: float = 1.0  # (paper)
    epsilon_end: float = 0.05  # (paper)
    epsilon_decay_epochs: int = 1000  # linear over the first 1000 epochs, then constant (paper)
    target_update_steps: int = 500  # N: copy the online net to the target every N updates (paper: not given)
    buffer_size: int = 100_000  # transitions kept (paper: not given)
    learning_starts: int = 256  # transitions collected before the first update
    reward_scale: float = 0.01  # rewards are multiplied by this for learning (-2000 -> -20)


class ReplayBuffer:
    """A ring buffer of transitions in preallocated CPU tensors (sampling indexes them directly)."""

    FIELDS = ("obs", "next_obs", "action", "reward", "terminal")

    def __init__(self, capacity: int, obs_size: int = EGO_OBS_SIZE):
        self.capacity = capacity
        self.obs = torch.zeros((capacity, obs_size), dtype=torch.float32)
        self.next_obs = torch.zeros((capacity, obs_size), dtype=torch.float32)
        self.action = torch.zeros(capacity, dtype=torch.int64)
        self.reward = torch.zeros(capacity, dtype=torch.float32)
        self.terminal = torch.zeros(capacity, dtype=torch.float32)
        self._views = [t.numpy() for t in (self.obs, self.next_obs, self.action, self.reward, self.terminal)]
        self.size = 0
        self.cursor = 0

    def add(self, obs, action: int, reward: float, next_obs, terminal: bool) -> None:
        i = self.cursor
        o, n, a, r, t = self._views  # numpy views of the tensors: cheap element writes
        o[i], a[i], r[i], n[i], t[i] = obs, action, reward, next_obs, float(terminal)
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, index: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return tuple(getattr(self, name)[index] for name in self.FIELDS)

    def state_dict(self) -> dict:
        n = self.size
        return {"size": n, "cursor": self.cursor, **{k: getattr(self, k)[:n].clone() for k in self.FIELDS}}

    def load_state_dict(self, state: dict) -> None:
        n = int(state["size"])
        for key in self.FIELDS:
            getattr(self, key)[:n] = state[key]
        self.size, self.cursor = n, int(state["cursor"])


class QNetwork(nn.Sequential):
    """Q(s, .): 2 fully connected hidden layers of ``hidden`` units with ReLU (paper §V)."""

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


def q_network(hidden: int) -> nn.Module:
    return QNetwork(hidden)


def double_dqn_targets(online: nn.Module, target: nn.Module, reward, next_obs, terminal, gamma: float):
    """y = r + gamma * Q_target(s', argmax_a Q_online(s', a)), and y = r where terminal."""
    with torch.no_grad():
        best = online(next_obs).argmax(dim=1, keepdim=True)
        value = target(next_obs).gather(1, best).squeeze(1)
        return reward + gamma * (1.0 - terminal) * value


class DDQN(Learner):
    """ConvRL: Double DQN with epsilon-greedy exploration (SPEC §4)."""

    name = "ddqn"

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
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=self.config.learning_rate, fused=True)
        self.buffer = ReplayBuffer(self.config.buffer_size)
        self.rng = np.random.default_rng(seed)  # exploration
        self.sampler = torch.Generator().manual_seed(seed)  # mini-batches (on the CPU: same on every device)
        self.updates = 0
        self.epsilon = self.config.epsilon_start

    def begin_epoch(self, epoch: int) -> None:
        c = self.config
        fraction = min(epoch / c.epsilon_decay_epochs, 1.0) if c.epsilon_decay_epochs > 0 else 1.0
        self.epsilon = c.epsilon_start + fraction * (c.epsilon_end - c.epsilon_start)

    def epoch_stats(self) -> dict:
        return {"epsilon": round(self.epsilon, 6)}

    def greedy(self, observation: np.ndarray) -> int:
        with torch.no_grad():
            q = self.online(torch.as_tensor(observation, dtype=torch.float32, device=self.device)[None])
        return int(q.argmax(dim=1).item())

    def act(self, observation, snapshot=None, explore: bool = False) -> int:
        if explore and self.rng.random() < self.epsilon:
            return int(self.rng.integers(N_ACTIONS))
        return self.greedy(observation)

    def observe(self, transition: Transition) -> None:
        t = transition
        self.buffer.add(t.observation, t.action, t.reward * self.config.reward_scale, t.next_observation, t.terminated)

    def update(self) -> dict[str, float]:
        c, b = self.config, self.buffer
        if b.size < max(c.learning_starts, c.batch_size):
            return {}
        index = torch.randint(0, b.size, (c.batch_size,), generator=self.sampler)
        obs, next_obs, action, reward, terminal = (t.to(self.device) for t in b.sample(index))
        y = double_dqn_targets(self.online, self.target, reward, next_obs, terminal, c.gamma)
        q = self.online(obs).gather(1, action[:, None]).squeeze(1)
        loss = nn.functional.smooth_l1_loss(q, y)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.updates += 1
        if self.updates % c.target_update_steps == 0:
            self.target.load_state_dict(self.online.state_dict())
        return {"loss": loss.item()}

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
                epsilon=self.epsilon,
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


class SafeDDQN(DDQN):
    """SafeRL: DDQN behind the safety supervisor (SPEC §3, Alg. 1 lines 6-17).

    ``supervisor`` options (``t_pred``, ``d_s``, ...) override the scenario's.
    """

    name = "safe-ddqn"

    def __init__(
        self, scenario: Scenario, seed: int = 0, device: str = "cpu", supervisor: dict | None = None, **config
    ):
        super().__init__(scenario, seed, device, **config)
        self.supervisor = SafetySupervisor.from_scenario(scenario, **(supervisor or {}))
        self.collision_reward = -scenario.reward.w_s  # r_col: what an unsafe action is taught it would cost
        self.interventions = 0
        self.last_verdict = None

    def begin_epoch(self, epoch: int) -> None:
        super().begin_epoch(epoch)
        self.interventions = 0

    def epoch_stats(self) -> dict:
        return {**super().epoch_stats(), "interventions": self.interventions}

    def act(self, observation, snapshot=None, explore: bool = False) -> int:
        proposed = super().act(observation, explore=explore)
        if snapshot is None:
            raise ValueError("safe-ddqn needs the env's snapshot() to supervise its actions")
        verdict = self.supervisor.check(proposed, snapshot)
        self.last_verdict = verdict
        if verdict.unsafe:
            self.interventions += 1
            # The unsafe experience, as if it had ended in a collision; but only where the
            # supervisor had a safe alternative: where every action is judged unsafe (an MV
            # cutting in close ahead) the state is to blame, not the action, and labelling
            # whatever was proposed would teach the learner that every action there collides.
            if explore and not verdict.still_unsafe:
                reward = self.collision_reward * self.config.reward_scale
                self.buffer.add(observation, proposed, reward, observation, True)
        return verdict.replacement
