import dataclasses

import numpy as np
import pytest
import torch
from mixed_traffic.agents.ddqn import DDQN, QNetwork, SafeDDQN, double_dqn_targets, flatten_parameters
from torch import nn

import mixed_traffic
from mixed_traffic.common.actions import BRAKE, HOLD, KEEP, LEFT, action_index
from mixed_traffic.learner import CheckpointError, Transition, make_learner, torch_threads


def linear(weight, bias):
    layer = nn.Linear(len(weight[0]), len(weight))
    with torch.no_grad():
        layer.weight.copy_(torch.tensor(weight, dtype=torch.float32))
        layer.bias.copy_(torch.tensor(bias, dtype=torch.float32))
    return layer


def test_double_dqn_target_matches_a_hand_computed_batch():
    online = linear([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]], [0.0, 0.0, 0.0])
    target = linear([[2.0, 0.0], [0.0, -1.0], [1.0, 1.0]], [0.0, 0.0, 1.0])
    next_obs = torch.tensor([[3.0, 1.0], [1.0, 4.0], [2.0, 2.0]])
    reward = torch.tensor([1.0, -1.0, 0.5])
    terminal = torch.tensor([0.0, 0.0, 1.0])
    # online Q(s'): [3, 1, 2] -> a*=0; [1, 4, 2.5] -> a*=1; (terminal row ignored)
    # target Q(s', a*): 2*3 = 6; -4
    expected = torch.tensor([1.0 + 0.9 * 6.0, -1.0 + 0.9 * -4.0, 0.5])
    got = double_dqn_targets(online, target, reward, next_obs, terminal, gamma=0.9)
    assert torch.allclose(got, expected)
    # plain DQN would have taken max_a Q_target: 6 for row 0 and 4 (a = 2: 1*1 + 4 + 1 = 6) for row 1
    assert got[1] != pytest.approx(-1.0 + 0.9 * 6.0)


def test_masked_targets_bootstrap_over_the_allowed_actions_only():
    online = linear([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]], [0.0, 0.0, 0.0])
    target = linear([[2.0, 0.0], [0.0, -1.0], [1.0, 1.0]], [0.0, 0.0, 1.0])
    next_obs = torch.tensor([[3.0, 1.0], [1.0, 4.0]])
    reward, terminal = torch.tensor([1.0, -1.0]), torch.tensor([0.0, 0.0])
    allowed = torch.tensor([[False, True, True], [True, False, True]])
    # online Q(s') among the allowed: row 0 [-, 1, 2] -> a*=2; row 1 [1, -, 2.5] -> a*=2
    # target Q(s', 2): 3 + 1 + 1 = 5; 1 + 4 + 1 = 6
    expected = torch.tensor([1.0 + 0.9 * 5.0, -1.0 + 0.9 * 6.0])
    got = double_dqn_targets(online, target, reward, next_obs, terminal, gamma=0.9, allowed=allowed)
    assert torch.allclose(got, expected)


def test_the_hand_written_gradient_is_autograds():
    torch.manual_seed(0)
    net, reference = QNetwork(64), QNetwork(64)
    reference.load_state_dict(net.state_dict())
    flat = flatten_parameters(net)
    obs, action = torch.randn(256, 12), torch.randint(0, 9, (256,))
    y = torch.randn(256) * 3.0  # errors on both sides of the Huber loss's kink
    with torch.no_grad():
        loss = net.huber_backward(obs, action, y)
    expected = nn.functional.smooth_l1_loss(reference(obs).gather(1, action[:, None]).squeeze(1), y)
    expected.backward()
    assert loss.item() == pytest.approx(expected.item())
    for p, q in zip(net.parameters(), reference.parameters(), strict=True):
        assert torch.allclose(p.grad, q.grad, atol=1e-7)
    # the parameters are views of the flat tensor the optimiser steps
    flat.add_(1.0)
    assert torch.equal(next(net.parameters()), next(reference.parameters()) + 1.0)


def test_epsilon_anneals_linearly_over_1000_epochs_then_stays():
    learner = DDQN(mixed_traffic.load_scenario("paper-two-lane"))
    for epoch, expected in ((0, 1.0), (500, 0.525), (1000, 0.05), (1400, 0.05)):
        learner.begin_epoch(epoch)
        assert learner.epsilon == pytest.approx(expected)


def test_paper_architecture_and_hyperparameters():
    learner = make_learner("ddqn", mixed_traffic.load_scenario("paper-two-lane"))
    layers = [m for m in learner.online.modules() if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in layers] == [(12, 64), (64, 64), (64, 9)]
    c = learner.config
    assert (c.learning_rate, c.batch_size, c.gamma) == (1e-4, 256, 0.99)


def transitions(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield Transition(
            rng.uniform(-1, 1, 12).astype(np.float32),
            int(rng.integers(9)),
            float(rng.normal()),
            rng.uniform(-1, 1, 12).astype(np.float32),
            bool(rng.random() < 0.1),
        )


def trained(seed, updates=20):
    # one torch thread, as every training path runs (learner.torch_threads says why)
    learner = DDQN(mixed_traffic.load_scenario("paper-two-lane"), seed=seed, learning_starts=64, batch_size=64)
    with torch_threads(1):
        for t in transitions(200):
            learner.observe(t)
        for _ in range(updates):
            learner.update()
    return learner


def test_same_seed_gives_the_same_weights_on_the_cpu():
    a, b, c = trained(1), trained(1), trained(2)
    for pa, pb in zip(a.online.parameters(), b.online.parameters(), strict=True):
        assert torch.equal(pa, pb)
    assert not all(torch.equal(pa, pc) for pa, pc in zip(a.online.parameters(), c.online.parameters(), strict=True))


def test_updates_reduce_the_loss_on_a_fixed_batch():
    learner = trained(0, updates=0)
    first = learner.update()["loss"]
    for _ in range(300):
        last = learner.update()["loss"]
    assert last < first


def test_checkpoint_roundtrip_and_clear_errors(tmp_path):
    learner = trained(0)
    learner.save(tmp_path / "full.pt", full=True)
    restored = DDQN(mixed_traffic.load_scenario("paper-two-lane"), seed=5, learning_starts=64, batch_size=64)
    restored.load(tmp_path / "full.pt")
    assert restored.updates == learner.updates and restored.buffer.size == learner.buffer.size
    assert learner.update()["loss"] == pytest.approx(restored.update()["loss"])  # same sampler state, same weights
    # loads without running code
    state = torch.load(tmp_path / "full.pt", weights_only=True)
    assert state["learner"] == "ddqn"

    data = (tmp_path / "full.pt").read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupted"):
        restored.load(tmp_path / "truncated.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="truncated or corrupted"):
        restored.load(tmp_path / "garbage.pt")
    with pytest.raises(CheckpointError, match="does not exist"):
        restored.load(tmp_path / "missing.pt")
    safe = SafeDDQN(mixed_traffic.load_scenario("paper-two-lane"))
    with pytest.raises(CheckpointError, match="holds a 'ddqn' learner"):
        safe.load(tmp_path / "full.pt")


def alone_in_the_left_lane(write_scenario):
    return mixed_traffic.ego_env(
        write_scenario(
            'schema = 1\nname = "alone"\n[road]\nlength = 300.0\nlanes = 2\nlane_width = 3.5\n'
            "[ego]\nlane = 1\nx = 20.0\nspeed = 10.0\n"
        )
    )


def test_safe_ddqn_replaces_unsafe_actions_and_stores_the_unsafe_experience(write_scenario):
    env = alone_in_the_left_lane(write_scenario)
    observation, _ = env.reset(seed=0)
    learner = SafeDDQN(env.scenario, seed=0)
    learner.epsilon = 0.0
    learner.greedy = lambda obs: action_index(LEFT, HOLD)  # it insists on leaving the road
    sent = learner.act(observation, env.snapshot(), explore=True)
    assert sent == action_index(KEEP, HOLD) and learner.interventions == 1
    assert learner.buffer.size == 1 and learner.buffer.action[0] == action_index(LEFT, HOLD)
    assert learner.buffer.terminal[0] == 1.0
    assert learner.buffer.reward[0].item() == pytest.approx(-2000 * learner.config.reward_scale)
    # evaluation (explore=False) is supervised too, but stores nothing
    assert learner.act(observation, env.snapshot(), explore=False) == action_index(KEEP, HOLD)
    assert learner.buffer.size == 1
    with pytest.raises(ValueError, match="snapshot"):
        learner.act(observation)


@pytest.mark.parametrize("n_step", [1, 3])
def test_safe_ddqn_marks_what_can_be_taken_in_each_next_state(write_scenario, n_step):
    env = alone_in_the_left_lane(write_scenario)
    observation, _ = env.reset(seed=0)
    learner = SafeDDQN(env.scenario, seed=0, n_step=n_step)
    learner.begin_epoch(1000)
    reachable = []  # what can reach the env in each state acted in
    for _ in range(n_step + 4):
        reachable.append(learner.supervisor.reachable(env.snapshot()).astype(float).tolist())
        action = learner.act(observation, env.snapshot(), explore=True)
        next_observation, reward, terminated, _, _ = env.step(action)
        learner.observe(Transition(observation, action, reward, next_observation, terminated))
        observation = next_observation
    executed = learner.buffer.terminal[: learner.buffer.size] == 0
    marks = learner.buffer.next_allowed[: learner.buffer.size][executed].tolist()
    # the row of decision k bootstraps in the state n decisions on, marked when the ego acted there
    assert len(marks) == 5 and marks[:-1] == reachable[n_step : n_step + 4]
    assert [1.0] * 6 + [0.0] * 3 in reachable  # in the left lane, leaving the road to the left never reaches the env
    assert marks[-1] == [1.0] * 9  # the last s' has not been acted in yet
    plain = SafeDDQN(env.scenario, seed=0, safe_targets=False)
    assert plain.masked_targets is False


def test_safe_ddqn_stores_nothing_where_every_action_is_unsafe():
    env = mixed_traffic.ego_env("paper-two-lane-matched")
    observation, _ = env.reset(seed=0)
    learner = SafeDDQN(env.scenario, seed=0, credit_fallback=True)
    learner.begin_epoch(0)  # epsilon 1: random proposals
    sent = [learner.act(observation, env.snapshot(), explore=True) for _ in range(30)]
    # at the paper's start the green MV is about to cut in: every action is replaced by keep lane + brake,
    # and since even that is judged unsafe, no proposal is blamed for it
    assert set(sent) == {action_index(KEEP, BRAKE)} and learner.interventions == 30
    assert learner.last_verdict.still_unsafe and learner.buffer.size == 0


def test_without_skipping_the_unsafe_experience_is_stored_where_every_action_is_unsafe():
    env = mixed_traffic.ego_env("paper-two-lane-matched")  # green about to cut in: every action unsafe
    observation, _ = env.reset(seed=0)
    learner = SafeDDQN(env.scenario, seed=0, skip_still_unsafe=False)
    learner.begin_epoch(0)
    proposals = [learner.act(observation, env.snapshot(), explore=True) for _ in range(10)]
    assert learner.last_verdict.still_unsafe and learner.buffer.size == 10  # the paper's Alg. 1: each one stored
    assert learner.buffer.terminal[:10].tolist() == [1.0] * 10
    assert len(set(proposals)) == 1  # (all of them replaced by keep lane + brake)


def test_paper_faithful_safe_ddqn_turns_every_departure_off_unless_given():
    scenario = mixed_traffic.load_scenario("paper-two-lane")
    refined = SafeDDQN(scenario).settings()
    faithful = SafeDDQN(scenario, paper_faithful=True).settings()
    departures = ("safe_targets", "skip_still_unsafe")
    assert [refined[k] for k in departures] == [True, True]
    assert [refined["supervisor"][k] for k in ("braking_margin", "exempt_followers")] == [True, True]
    assert [faithful[k] for k in departures] == [False, False]
    assert [faithful["supervisor"][k] for k in ("braking_margin", "exempt_followers")] == [False, False]
    mixed = SafeDDQN(scenario, paper_faithful=True, safe_targets=True, supervisor={"prediction": "none"}).settings()
    assert mixed["safe_targets"] and not mixed["skip_still_unsafe"] and mixed["supervisor"]["prediction"] == "none"
    assert refined["supervisor"]["prediction"] == "regret" and refined["config"]["gamma"] == 0.99


def test_where_every_action_is_unsafe_the_proposal_is_credited_with_the_fallbacks_outcome():
    env = mixed_traffic.ego_env("paper-two-lane-matched")  # green about to cut in: every action unsafe
    observation, _ = env.reset(seed=0)
    learner = SafeDDQN(env.scenario, seed=0, credit_fallback=True, n_step=1)
    learner.begin_epoch(0)  # epsilon 1: random proposals
    proposals, fallback = [], action_index(KEEP, BRAKE)
    for _ in range(5):
        sent = learner.act(observation, env.snapshot(), explore=True)
        proposals.append(learner.last_verdict.action)
        assert learner.last_verdict.still_unsafe and sent == fallback
        next_observation, reward, terminated, _, _ = env.step(sent)
        learner.observe(Transition(observation, sent, reward, next_observation, terminated))
        observation = next_observation
    b = learner.buffer
    stored = b.action[: b.size].long().tolist()
    # each step: the fallback the env carried out, then the proposal with the same outcome
    expected = [a for p in proposals for a in ([fallback] if p == fallback else [fallback, p])]
    assert stored == expected
    pairs = [i for i in range(1, b.size) if stored[i] != fallback]
    for i in pairs:
        for field in ("obs", "next_obs", "reward", "terminal"):
            assert getattr(b, field)[i].tolist() == getattr(b, field)[i - 1].tolist()
    plain = SafeDDQN(env.scenario, seed=0)  # the default: off (the stored results were made so)
    assert not plain.settings()["credit_fallback"] and not SafeDDQN(env.scenario, paper_faithful=True).credit_fallback


def n_step_learner(n: int) -> DDQN:
    return DDQN(mixed_traffic.ego_env("paper-two-lane").scenario, seed=0, n_step=n, reward_scale=1.0, gamma=0.5)


def step(i: int, terminated: bool = False) -> Transition:
    """Decision i: observation i, action i, reward 2**i, next observation i + 1."""
    return Transition(np.full(12, i, np.float32), i, 2.0**i, np.full(12, i + 1, np.float32), terminated)


def rows(buffer, n: int) -> list[tuple]:
    """(first observation, action, reward, next observation, terminal, steps) of the first n rows."""
    return [
        (
            buffer.obs[i, 0].item(),
            int(buffer.action[i]),
            buffer.reward[i].item(),
            buffer.next_obs[i, 0].item(),
            bool(buffer.terminal[i]),
            int(buffer.steps[i]),
        )
        for i in range(n)
    ]


def test_n_step_rows_sum_the_discounted_rewards_to_n_decisions_on():
    learner = n_step_learner(3)
    for i in range(4):
        learner.observe(step(i))
    # gamma 0.5: rows from decisions 0 and 1, each 3 decisions long
    assert rows(learner.buffer, 2) == [
        (0, 0, 1 + 0.5 * 2 + 0.25 * 4, 3, False, 3),
        (1, 1, 2 + 0.5 * 4 + 0.25 * 8, 4, False, 3),
    ]
    learner.observe(step(4, terminated=True))  # the episode ends: every pending decision is stored, terminal
    assert rows(learner.buffer, 5)[2:] == [
        (2, 2, 4 + 0.5 * 8 + 0.25 * 16, 5, True, 3),
        (3, 3, 8 + 0.5 * 16, 5, True, 2),
        (4, 4, 16, 5, True, 1),
    ]


def test_an_episode_cut_by_the_time_limit_bootstraps_its_last_decisions_at_the_next_epoch():
    learner = n_step_learner(3)
    for i in range(2):
        learner.observe(step(i))
    assert learner.buffer.size == 0
    learner.begin_epoch(1)
    assert rows(learner.buffer, 2) == [(0, 0, 1 + 0.5 * 2, 2, False, 2), (1, 1, 2, 2, False, 1)]


def test_pending_decisions_survive_a_checkpoint(tmp_path):
    learner = n_step_learner(3)
    for i in range(2):
        learner.observe(step(i))
    resumed = n_step_learner(3)
    resumed.load_state_dict(learner.state_dict())
    for each in (learner, resumed):
        each.observe(step(2))
    assert rows(resumed.buffer, 1) == rows(learner.buffer, 1) == [(0, 0, 1 + 0.5 * 2 + 0.25 * 4, 3, False, 3)]


def test_n_step_targets_discount_by_the_rows_own_steps():
    learner = n_step_learner(3)
    learner.config = dataclasses.replace(learner.config, batch_size=4, learning_starts=4)
    for i in range(3):
        learner.observe(step(i))
    learner.observe(step(3, terminated=True))
    assert learner.buffer.steps[:4].tolist() == [3.0, 3.0, 2.0, 1.0]
    obs, next_obs, action, reward, terminal, steps, _ = learner.buffer.sample(torch.arange(4))
    gamma = learner.config.gamma**steps
    got = double_dqn_targets(learner.online, learner.target, reward, next_obs, terminal, gamma)
    value = learner.target(next_obs).gather(1, learner.online(next_obs).argmax(1, keepdim=True)).squeeze(1)
    assert torch.allclose(got, reward + (1 - terminal) * 0.5**steps * value)


@pytest.mark.parametrize("train_freq, gradient_steps", [(1, 1), (4, 1), (10, 1), (4, 2)])
def test_train_freq_and_gradient_steps_set_how_often_and_how_much_it_learns(train_freq, gradient_steps):
    learner = DDQN(
        mixed_traffic.load_scenario("paper-two-lane"),
        learning_starts=64,
        batch_size=64,
        train_freq=train_freq,
        gradient_steps=gradient_steps,
    )
    for t in transitions(200):
        learner.observe(t)
    with torch_threads(1):
        losses = [learner.update() for _ in range(40)]
    assert learner.updates == (40 // train_freq) * gradient_steps
    assert [bool(loss) for loss in losses] == [(call + 1) % train_freq == 0 for call in range(40)]


def test_the_train_freq_schedule_survives_a_checkpoint(tmp_path):
    scenario = mixed_traffic.load_scenario("paper-two-lane")

    def fresh():
        return DDQN(scenario, learning_starts=64, batch_size=64, train_freq=3)

    learner = fresh()
    for t in transitions(200):
        learner.observe(t)
    with torch_threads(1):
        for _ in range(5):  # the sixth call trains
            learner.update()
        learner.save(tmp_path / "full.pt", full=True)
        restored = fresh()
        restored.load(tmp_path / "full.pt")
        assert bool(restored.update()) and bool(learner.update())
    for a, b in zip(learner.online.parameters(), restored.online.parameters(), strict=True):
        assert torch.equal(a, b)


@pytest.mark.parametrize("name", ["train_freq", "gradient_steps"])
def test_train_freq_and_gradient_steps_must_be_whole_and_positive(name):
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match=name):
            DDQN(mixed_traffic.load_scenario("paper-two-lane"), **{name: bad})
