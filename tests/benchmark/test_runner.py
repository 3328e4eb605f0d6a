import json

import pytest

from mixed_traffic.benchmark import Limits, SubmissionError, evaluate, load_submission
from mixed_traffic.benchmark.results import dumps, results_problem
from mixed_traffic.benchmark.submission import checkpoint_index
from mixed_traffic.learning.training import train_seed


def run(submissions, name, suite, **kwargs):
    kwargs.setdefault("scenarios", ["paper-two-lane"])
    return evaluate(load_submission(submissions / name), suite, **kwargs)


def test_results_are_byte_identical_for_any_number_of_workers(submissions, tiny_suite):
    one, _ = run(submissions, "random", tiny_suite, workers=1, scenarios=["paper-two-lane", "paper-random"], episodes=7)
    three, timing = run(
        submissions, "random", tiny_suite, workers=3, scenarios=["paper-two-lane", "paper-random"], episodes=7
    )
    assert dumps(one) == dumps(three)
    assert timing["workers"] == 3 and "wall_seconds" not in dumps(three)
    scenario = one["scenarios"]["paper-random"]
    assert "seeds" not in scenario and scenario["episode_records"]["episode"] == list(range(7))
    assert len(scenario["episode_records"]["outcome"]) == scenario["episodes"] == 7


def test_a_fixed_scenario_and_a_deterministic_policy_count_one_distinct_episode(submissions, tiny_suite):
    results, _ = run(submissions, "cruise", tiny_suite, scenarios=["paper-two-lane", "paper-random"], episodes=7)
    fixed, random = results["scenarios"]["paper-two-lane"], results["scenarios"]["paper-random"]
    assert (fixed["deterministic"], fixed["episodes"], fixed["seeds_played"]) == (True, 1, 3)
    assert fixed["collision_ratio_ci95"] == [fixed["collision_ratio"]] * 2
    assert (random["deterministic"], random["episodes"]) == (False, 7)
    # a stochastic policy on the fixed scenario gives distinct episodes: all of them are scored
    stochastic, _ = run(submissions, "random", tiny_suite, episodes=7)
    assert stochastic["scenarios"]["paper-two-lane"]["episodes"] == 7


def test_results_carry_what_the_leaderboard_needs(submissions, tiny_suite):
    results, _ = run(submissions, "steady", tiny_suite, episodes=3)
    json.loads(dumps(results))
    for key in ("suite", "track", "package_version", "commit", "submission", "overall", "scenarios"):
        assert key in results
    assert not results["complete"] and results["narrowed"] == {"scenarios": ["paper-two-lane"], "episodes": 3}
    overall = results["overall"]
    assert overall["episodes"] == 1 and 0.0 <= overall["collision_ratio_ci95"][0] <= overall["collision_ratio"]
    assert results["scenarios"]["paper-two-lane"]["episode_records"]["outcome"] == ["reached-end"]


@pytest.mark.parametrize(
    "name, message",
    [
        ("raises", "RuntimeError: the policy broke"),
        ("invalid", "InvalidAction: act\\(\\) returned 42"),
        ("hangs", "stopped responding"),
        ("crashes", "exited unexpectedly \\(exit code 3\\)"),
        ("greedy", "MemoryError"),
    ],
)
def test_a_misbehaving_submission_fails_cleanly(submissions, tiny_suite, name, message):
    with pytest.raises(SubmissionError, match=f"submission {name} failed on paper-two-lane.*{message}") as caught:
        run(submissions, name, tiny_suite, episodes=2, workers=2, limits=Limits(episode_seconds=3, memory_mb=2048))
    assert "\n" not in str(caught.value)


def test_the_training_track_trains_and_counts_collisions(submissions, tiny_suite):
    results, _ = run(submissions, "cruise", tiny_suite, track="training", scenarios=None, episodes=2, workers=2)
    training = results["training"]
    assert (training["epochs"], training["seeds"]) == (2, [0, 1, 2])
    assert all(len(s["outcome"]) == 2 for s in training["per_seed"].values())
    scored = results["scenarios"]["paper-two-lane"]
    assert scored["episodes"] == 6 and "score" not in scored  # the training track's figure is its collisions
    assert results["overall"]["collisions"] == sum(s["collisions"] for s in training["per_seed"].values())
    old, _ = run(submissions, "cruise", tiny_suite, track="training", scenarios=None, episodes=2, format=1)
    assert old["scenarios"]["paper-two-lane"]["seeds"] == [train_seed(s, e) for s in (0, 1, 2) for e in (0, 1)]


@pytest.mark.skipif(
    __import__("os").environ.get("MIXED_TRAFFIC_TEST_RAY") != "1",
    reason="starting Ray takes a minute: set MIXED_TRAFFIC_TEST_RAY=1 (and pip install 'mixed-traffic[ray]')",
)
def test_ray_gives_the_same_bytes_as_the_local_pool(submissions, tiny_suite):
    pytest.importorskip("ray")
    local, _ = run(submissions, "random", tiny_suite, scenarios=["paper-random"], episodes=7)
    on_ray, timing = run(submissions, "random", tiny_suite, scenarios=["paper-random"], episodes=7, ray_address=True)
    assert dumps(local) == dumps(on_ray) and timing["ray"]


def test_the_training_track_counts_what_the_training_loop_records(submissions, tiny_suite, tmp_path):
    from mixed_traffic.learning.training import read_jsonl, train

    folder = submissions / "ddqn"
    folder.mkdir()
    (folder / "submission.toml").write_text('name = "ddqn"\n[agent]\nlearner = "ddqn"\n')
    results, _ = run(submissions, "ddqn", tiny_suite, track="training", scenarios=None, episodes=2, workers=3)
    train(tmp_path / "run", "ddqn", scenario=tiny_suite.training.source, epochs=2, seed=1, eval_every=1000)
    epochs = read_jsonl(tmp_path / "run" / "epochs.jsonl")
    seed_1 = results["training"]["per_seed"]["1"]
    assert seed_1["outcome"] == [e["outcome"] for e in epochs]
    assert seed_1["return"] == [e["return"] for e in epochs]


def test_a_corrupted_checkpoint_fails_the_submission_not_the_harness(submissions, tiny_suite):
    folder = submissions / "broken-weights"
    folder.mkdir()
    (folder / "model.pt").write_bytes(b"not a checkpoint at all")
    toml = 'name = "broken-weights"\n[agent]\nlearner = "ddqn"\ncheckpoint = "model.pt"\n'
    (folder / "submission.toml").write_text(toml)
    with pytest.raises(SubmissionError, match="CheckpointError: checkpoint .*model.pt is truncated or corrupted"):
        run(submissions, "broken-weights", tiny_suite, episodes=2)


def test_results_carry_the_commit_the_run_started_at(submissions, tiny_suite, monkeypatch):
    import mixed_traffic.benchmark.runner as runner

    head = {"commit": "started-at"}
    monkeypatch.setattr(runner, "git_commit", lambda: head["commit"])

    def progress(done, total):  # somebody commits while the evaluation runs
        head["commit"] = "committed-during-the-run"

    results, _ = run(submissions, "steady", tiny_suite, episodes=3, progress=progress)
    assert head["commit"] == "committed-during-the-run"
    assert results["commit"] == "started-at"


def test_several_checkpoints_play_in_turn_and_are_scored_each(submissions, tiny_suite):
    results, _ = run(submissions, "pair", tiny_suite, scenarios=["paper-random"], episodes=6, workers=2)
    records = results["scenarios"]["paper-random"]["episode_records"]
    played = {seed: outcome for seed, outcome in zip(records["episode"], records["outcome"], strict=True)}
    # episode i is played by checkpoint i mod 2: keep.txt stays on the road, left.txt leaves it
    assert {checkpoint_index(s, 2) for s in played} == {0, 1}
    for seed, outcome in played.items():
        assert (outcome == "off-road") == (checkpoint_index(seed, 2) == 1)
    keep, left = results["per_checkpoint"]["keep.txt"], results["per_checkpoint"]["left.txt"]
    assert keep["episodes"] + left["episodes"] == results["overall"]["episodes"] == 6
    assert (keep["off_road_ratio"], left["off_road_ratio"]) == (0.0, 1.0)
    assert results["submission"]["agent"]["checkpoint"] == ["keep.txt", "left.txt"]
    assert len(results["submission"]["agent"]["checkpoint_sha256"]) == 2
    assert results_problem(json.loads(dumps(results))) is None
    forged = json.loads(dumps(results))
    forged["per_checkpoint"]["left.txt"]["off_road_ratio"] = 0.0
    assert "per_checkpoint.left.txt.off_road_ratio" in results_problem(forged)
    del forged["per_checkpoint"]
    assert "per_checkpoint must be present" in results_problem(forged)


def test_one_checkpoint_gives_no_per_checkpoint_figures(submissions, tiny_suite):
    results, _ = run(submissions, "steady", tiny_suite, scenarios=["paper-random"], episodes=3)
    assert "per_checkpoint" not in results and results_problem(results) is None
    results["per_checkpoint"] = {}
    assert "per_checkpoint must be absent" in results_problem(results)
