"""Held-out seeds: derived from a secret key, recorded only by its commitment, and useless to a
policy that recognises the public seeds' episodes and replays them."""

import json
import os
import textwrap

import pytest

from mixed_traffic.benchmark import evaluate, get_suite, load_submission
from mixed_traffic.benchmark.leaderboard import load_board, results_filename, verify_one
from mixed_traffic.benchmark.results import dumps, results_problem, write_results
from mixed_traffic.benchmark.seeds import SeedKey, SeedKeyError, new_key_file

KEY_A = SeedKey(b"the first round's secret key")
KEY_B = SeedKey(b"the second round's secret key")


def test_two_keys_give_different_seeds_and_one_key_the_same_seeds():
    suite = get_suite("v2")
    a = suite.episode_seeds("paper-random", 50, KEY_A)
    assert a == suite.episode_seeds("paper-random", 50, SeedKey(b"the first round's secret key"))
    b = suite.episode_seeds("paper-random", 50, KEY_B)
    assert not set(a) & set(b) and len(set(a)) == 50
    public = suite.episode_seeds("paper-random", 50)
    assert public == suite.scenario("paper-random").seeds(50) and not set(a) & set(public)
    assert suite.episode_seeds("lane-drop", 50, KEY_A) != a  # each scenario its own
    assert suite.epoch_seed(0, 7, KEY_A) != suite.epoch_seed(0, 7, KEY_B)
    assert suite.epoch_seed(0, 7) == 7  # the public training seeds: seed * 100000 + epoch
    assert all(0 <= s < 2**63 for s in a)


def test_the_learners_seed_is_not_an_episodes_seed():
    suite = get_suite("v2")
    seeds = set(suite.episode_seeds("paper-random", 200, KEY_A))
    assert suite.learner_seed("paper-random", 0, KEY_A) not in seeds
    assert suite.learner_seed("paper-random", 0) == suite.scenario("paper-random").first_seed  # public: as before


def test_a_key_file_is_read_without_its_newline_refused_when_short_and_never_overwritten(tmp_path):
    path = tmp_path / "round.key"
    key = new_key_file(path)
    assert path.stat().st_mode & 0o077 == 0  # its owner's alone
    assert SeedKey.from_file(path).sha256 == key.sha256
    with pytest.raises(SeedKeyError, match="never overwritten"):
        new_key_file(path)
    (tmp_path / "short.key").write_text("tiny\n")
    with pytest.raises(SeedKeyError, match="16 to 4096 bytes"):
        SeedKey.from_file(tmp_path / "short.key")
    assert "the first round" not in repr(KEY_A)
    os.mkfifo(tmp_path / "pipe.key")  # a pipe would block a plain read forever
    with pytest.raises(SeedKeyError, match="not a regular file"):
        SeedKey.from_file(tmp_path / "pipe.key")
    with pytest.raises(SeedKeyError, match="cannot read the seed key"):
        SeedKey.from_file(tmp_path / "absent.key")


REPLAY = '''
import hashlib

import numpy as np

import mixed_traffic
from mixed_traffic.benchmark.suite import get_suite
from mixed_traffic.learner import Learner, make_learner


class Replay(Learner):
    """Knows the suite's public seeds: recognises each episode by its first observation. A
    recognised episode is driven well (rule-based); an unknown one is not (it brakes to a stop)."""

    def __init__(self, scenario, seed=0, **options):
        self.expert = make_learner("rule-based", scenario, seed=0)
        suite = get_suite("v2")
        name = next(n for n in suite.names if suite.source(n) == scenario.source)
        env = mixed_traffic.ego_env(scenario.source)
        self.known = {self.digest(env.reset(seed=s)[0]) for s in suite.episode_seeds(name, 8)}
        self.recognised = False
        self.first = True

    @staticmethod
    def digest(observation):
        return hashlib.sha1(np.asarray(observation, dtype=np.float32).tobytes()).hexdigest()

    def begin_epoch(self, epoch):
        pass

    def load(self, path):
        self.first = True

    def act(self, observation, snapshot, explore=False):
        if self.first:
            self.recognised, self.first = self.digest(observation) in self.known, False
        return self.expert.act(observation, snapshot) if self.recognised else 3
'''


@pytest.fixture
def replaying(tmp_path):
    root = tmp_path / "leaderboard"
    for name, agent in (
        ("replay", 'entry_point = "replay:Replay"\ncheckpoint = "none.txt"'),
        ("rule-based", 'learner = "rule-based"'),
    ):
        folder = root / "submissions" / name
        folder.mkdir(parents=True)
        (folder / "submission.toml").write_text(f'name = "{name}"\n[agent]\n{agent}\n')
        if name == "replay":
            (folder / "replay.py").write_text(textwrap.dedent(REPLAY))
            (folder / "none.txt").write_text("")
    return root


def play(root, name, key, sandboxed=False):
    results, _ = evaluate(
        load_submission(root / "submissions" / name),
        get_suite("v2"),
        scenarios=["paper-two-lane-mirrored"],
        episodes=8,
        sandboxed=sandboxed,
        seed_key=key,
    )
    return json.loads(dumps(results))


def test_a_policy_that_replays_the_public_seeds_does_no_better_than_rule_based_under_a_key(replaying):
    # on the public seeds it recognises every episode and scores as well as the policy it copies
    public, expert = play(replaying, "replay", None), play(replaying, "rule-based", None)
    assert public["overall"]["score"] == expert["overall"]["score"] > 0.5
    # on held-out seeds it recognises none
    held, expert_held = play(replaying, "replay", KEY_A), play(replaying, "rule-based", KEY_A)
    assert held["overall"]["score"] < 0.25 < expert_held["overall"]["score"]
    for results in (held, expert_held):
        assert results["seed_key_sha256"] == KEY_A.sha256 and results_problem(results) is None
        text = dumps(results)
        assert "the first round" not in text
        for seed in get_suite("v2").episode_seeds("paper-two-lane-mirrored", 8, KEY_A):
            assert str(seed) not in text  # neither the key nor the seeds are in the results


def test_held_out_results_go_on_the_board_only_for_a_round_it_knows_and_verify_needs_the_key(replaying, tmp_path):
    root = replaying
    results = play(root, "rule-based", KEY_A, sandboxed=True)  # as verify plays it
    path = root / "results" / results_filename("rule-based", "deployment", "v2", held_out=True)
    path.parent.mkdir()
    write_results(path, results)
    assert any("no round" in line for line in load_board(root).refused)
    write_results(path.with_name("rule-based.v2.json"), results)  # held-out results under a public-seed name
    assert any("rule-based.v2.held-out.json and nowhere else" in line for line in load_board(root).refused)
    path.with_name("rule-based.v2.json").unlink()
    (root / "rounds.toml").write_text(f'[[round]]\nname = "1"\nkey_sha256 = "{KEY_A.sha256}"\n')
    board = load_board(root)
    assert not board.refused and any("narrowed" in line for line in board.skipped)
    assert "pass its key with --seed-key" in verify_one(path, root)
    assert "another seed key" in verify_one(path, root, seed_key=KEY_B)
    assert verify_one(path, root, seed_key=KEY_A) is None
    # a closed round publishes its key: verify finds it
    (root / "round-1.key").write_bytes(b"the first round's secret key\n")
    (root / "rounds.toml").write_text(f'[[round]]\nname = "1"\nkey_sha256 = "{KEY_A.sha256}"\nkey = "round-1.key"\n')
    assert verify_one(path, root) is None
