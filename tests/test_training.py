import json
import os

import pytest

from mixed_traffic.cli import main
from mixed_traffic.learning.reproduce import ABLATION, ADDITIONS, DEPARTURES, Plan, reproduce
from mixed_traffic.learning.training import Run, RunError, read_jsonl, train

SHORT = """
schema = 1
name = "short-paper"
description = "The paper's start on a 120 m road with a 12 s limit: short epochs for tests."
[road]
length = 120.0
lanes = 2
lane_width = 3.5
[episode]
time_limit = 12.0
[ego]
lane = 1
x = 20.0
speed = 5.56
[[mvs]]
name = "green"
lane = 0
x = 34.6
speed = 5.56
best_speed = 12.5
[[mvs]]
name = "red"
lane = 0
x = 54.2
speed = 5.56
best_speed = 5.56
"""
RECORD_KEYS = {
    "epoch",
    "seed",
    "return",
    "steps",
    "outcome",
    "collision",
    "collided_with",
    "off_road",
    "interventions",
    "epsilon",
    "seconds",
    "wall_time",
}
SUMMARY_KEYS = {
    "agent",
    "scenario",
    "seed",
    "epochs",
    "training_collisions",
    "collision_ratio",
    "final_eval_return",
    "wall_seconds",
    "cpu_seconds",
}


@pytest.fixture
def short(write_scenario):
    return write_scenario(SHORT, "short.toml")


@pytest.mark.parametrize("agent", ["ddqn", "safe-ddqn"])
def test_short_training_writes_records_and_summary(tmp_path, short, agent):
    summary = train(tmp_path / agent, agent, scenario=short, epochs=4, seed=3, eval_every=2, eval_episodes=2)
    assert SUMMARY_KEYS <= set(summary)
    records = read_jsonl(tmp_path / agent / "epochs.jsonl")
    assert [r["epoch"] for r in records] == [0, 1, 2, 3]
    assert all(RECORD_KEYS <= set(r) for r in records)
    assert summary["training_collisions"] == sum(r["collision"] for r in records)
    assert summary["collision_ratio"] == pytest.approx(summary["training_collisions"] / 4)
    evals = read_jsonl(tmp_path / agent / "evals.jsonl")
    assert [(e["epoch"], e["episode"]) for e in evals] == [(1, 0), (1, 1), (3, 0), (3, 1)]
    assert summary["final_eval_return"] == pytest.approx((evals[2]["return"] + evals[3]["return"]) / 2)
    on_disk = json.loads((tmp_path / agent / "summary.json").read_text())
    assert on_disk == summary
    if agent == "safe-ddqn":
        assert summary["training_collisions"] == 0 and any(r["interventions"] > 0 for r in records)


def test_resume_continues_the_epoch_count_and_keeps_every_record(tmp_path, short):
    folder = tmp_path / "run"
    train(folder, "ddqn", scenario=short, epochs=3, seed=0, eval_every=2)
    before = read_jsonl(folder / "epochs.jsonl")
    # a run killed while writing: a half-written line after the last checkpoint
    with open(folder / "epochs.jsonl", "a") as handle:
        handle.write('{"epoch": 3, "ret')
    with pytest.raises(RunError, match="already holds a run"):
        train(folder, "ddqn", scenario=short, epochs=6, seed=0)
    train(folder, "ddqn", scenario=short, epochs=6, seed=0, resume=True, eval_every=2)
    after = read_jsonl(folder / "epochs.jsonl")
    assert [r["epoch"] for r in after] == list(range(6))
    assert after[:3] == before
    # the resumed run is the run that was never interrupted
    straight = tmp_path / "straight"
    train(straight, "ddqn", scenario=short, epochs=6, seed=0, eval_every=2)
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("seconds", "wall_time")} for r in rs]  # noqa: E731
    assert strip(read_jsonl(straight / "epochs.jsonl")) == strip(after)


@pytest.mark.parametrize("num_envs", [1, 3])
def test_a_run_killed_after_its_last_checkpoint_replays_the_epochs_since(tmp_path, short, monkeypatch, num_envs):
    folder = tmp_path / "run"
    play = "_one_round"  # one epoch, or a round of num_envs epochs
    played = getattr(Run, play)

    def killed_at_epoch_9(self, bar):
        if self.loop["epochs_done"] == 9:
            raise KeyboardInterrupt
        played(self, bar)

    monkeypatch.setattr(Run, play, killed_at_epoch_9)
    settings = {"scenario": short, "seed": 0, "eval_every": 6, "checkpoint_seconds": 1e9, "num_envs": num_envs}
    with pytest.raises(KeyboardInterrupt):
        train(folder, "ddqn", epochs=12, **settings)  # checkpoints after epoch 5 (an evaluation) only
    assert [r["epoch"] for r in read_jsonl(folder / "epochs.jsonl")] == list(range(9))
    monkeypatch.setattr(Run, play, played)
    train(folder, "ddqn", epochs=12, resume=True, **settings)
    straight = tmp_path / "straight"
    train(straight, "ddqn", epochs=12, **settings)
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("seconds", "wall_time")} for r in rs]  # noqa: E731
    for name in ("epochs.jsonl", "evals.jsonl"):
        assert strip(read_jsonl(folder / name)) == strip(read_jsonl(straight / name))
    assert [r["epoch"] for r in read_jsonl(folder / "epochs.jsonl")] == list(range(12))


def test_resume_without_a_checkpoint_and_with_another_agent_fail_clearly(tmp_path, short):
    with pytest.raises(RunError, match="nothing to resume"):
        train(tmp_path / "none", "ddqn", scenario=short, epochs=2, resume=True)
    train(tmp_path / "run", "ddqn", scenario=short, epochs=1)
    with pytest.raises(RunError, match="agent = 'ddqn'"):
        train(tmp_path / "run", "safe-ddqn", scenario=short, epochs=2, resume=True)


def test_corrupted_checkpoint_is_one_clear_line_from_the_cli(tmp_path, short, capsys):
    folder = tmp_path / "run"
    train(folder, "ddqn", scenario=short, epochs=1)
    checkpoint = folder / "checkpoint.pt"
    checkpoint.write_bytes(checkpoint.read_bytes()[:100])
    code = main(
        [
            "train",
            "--agent",
            "ddqn",
            "--scenario",
            short,
            "--epochs",
            "2",
            "--out",
            str(folder),
            "--resume",
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "truncated or corrupted" in err[0]


def test_unknown_agent_is_rejected(tmp_path, capsys):
    assert main(["train", "--agent", "dqn", "--out", str(tmp_path / "x")]) == 2
    assert "unknown agent 'dqn'" in capsys.readouterr().err


def test_train_records_the_supervisors_prediction_and_the_departures_in_run_json(tmp_path, short, capsys):
    out = tmp_path / "run"
    args = ["train", "--agent", "safe-ddqn", "--scenario", short, "--epochs", "1", "--out", str(out), "--no-progress"]
    assert main([*args, "--supervisor-prediction", "none", "--paper-faithful", "--safe-targets"]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["options"] == {"safe_targets": True, "paper_faithful": True, "supervisor": {"prediction": "none"}}
    settings = run["learner_settings"]
    assert settings["supervisor"]["prediction"] == "none" and settings["safe_targets"]
    assert not (settings["skip_still_unsafe"] or settings["supervisor"]["braking_margin"])
    assert json.loads((out / "summary.json").read_text())["learner_settings"] == settings
    # the defaults, resolved: the scenario's regret prediction and every refinement on
    assert main([*args[:-2], str(tmp_path / "default"), "--no-progress"]) == 0
    default = json.loads((tmp_path / "default" / "run.json").read_text())["learner_settings"]
    assert default["supervisor"]["prediction"] == "regret" and default["safe_targets"] and default["skip_still_unsafe"]


def test_supervision_options_are_refused_for_an_unsupervised_learner(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--agent", "ddqn", "--out", str(out), "--no-braking-margin"]) == 2
    assert "--braking-margin: only for a supervised learner" in capsys.readouterr().err and not out.exists()


def test_train_freq_and_gradient_steps_reach_the_double_dqn_learner_only(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--agent", "ddqn", "--epochs", "1", "--out", str(out), "--no-progress"]
    assert main([*argv, "--train-freq", "4", "--gradient-steps", "2"]) == 0
    config = json.loads((out / "run.json").read_text())["learner_settings"]["config"]
    assert (config["train_freq"], config["gradient_steps"]) == (4, 2)
    assert main(["train", "--agent", "rule-based", "--out", str(tmp_path / "r"), "--train-freq", "4"]) == 2
    assert "--train-freq: only for safe-ddqn, ddqn" in capsys.readouterr().err


def test_reproduce_writes_the_table_and_both_figures(tmp_path, short):
    plan = Plan(epochs=3, seeds=(0, 1), scenario=short, eval_every=2, eval_episodes=1, epsilon_decay_epochs=2)
    table = reproduce(tmp_path, plan, workers=2)
    assert set(table["agents"]) == {"safe-ddqn", "ddqn"}
    for agent, row in table["agents"].items():
        assert len(row["collisions_per_seed"]) == 2
        summaries = [json.loads((tmp_path / agent / f"seed-{s}" / "summary.json").read_text()) for s in (0, 1)]
        assert row["collisions_per_seed"] == [s["training_collisions"] for s in summaries]
        records = [read_jsonl(tmp_path / agent / f"seed-{s}" / "epochs.jsonl") for s in (0, 1)]
        assert row["off_roads_per_seed"] == [sum(r["off_road"] for r in rs) for rs in records]
        assert row["crashes_per_seed"] == [sum(r["collision"] or r["off_road"] for r in rs) for rs in records]
    assert table["agents"]["ddqn"]["paper_ratio"] == 0.086 and table["compared_with_paper"] == "collision_ratio"
    assert "crash ratio" in (tmp_path / "table4.md").read_text()
    names = (
        "fig5_training_return.png",
        "fig6_eval_return.png",
        "table4.md",
        "table4.json",
        "ablation.md",
        "ablation.png",
    )
    for name in names:
        assert (tmp_path / name).stat().st_size > 0
    # the ablation: a row per prediction mode, the paper-faithful SafeRL and ConvRL, from each run's records
    ablation = json.loads((tmp_path / "ablation.json").read_text())["variants"]
    assert list(ablation) == list(ABLATION)
    for variant, row in ablation.items():
        records = [read_jsonl(tmp_path / variant / f"seed-{s}" / "epochs.jsonl") for s in (0, 1)]
        assert row["crashes"] == sum(r["collision"] or r["off_road"] for rs in records for r in rs)
        assert [r["collisions"] for r in row["per_seed"]] == [sum(r["collision"] for r in rs) for rs in records]
        run = json.loads((tmp_path / variant / "seed-0" / "run.json").read_text())
        assert run["variant"] == variant and run["agent"] == row["agent"]
        if variant.startswith("safe-ddqn-") and variant != "safe-ddqn-paper":
            assert run["learner_settings"]["supervisor"]["prediction"] == variant.removeprefix("safe-ddqn-")
    rows = (tmp_path / "ablation.md").read_text().splitlines()
    assert [line.split(" | ")[0].removeprefix("| ") for line in rows[4:]] == list(ABLATION)
    # plot again from the run folders
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "fig6_eval_return.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("group", "reference"),
    [(DEPARTURES, "safe-ddqn"), (ADDITIONS[1:], "safe-ddqn-paper")],
    ids=["departures", "additions"],
)
def test_each_departure_variant_changes_one_setting_of_its_reference_and_each_a_different_one(group, reference):
    import mixed_traffic
    from mixed_traffic.learner import make_learner
    from mixed_traffic.learning.reproduce import _asked
    from mixed_traffic.learning.training import differences

    scenario = mixed_traffic.ego_env("paper-two-lane").scenario

    def settings(variant):
        agent, options = _asked(variant, Plan())
        return make_learner(agent, scenario, seed=0, **options).settings()

    reference_settings = settings(reference)
    changed = [differences(reference_settings, settings(variant), "") for variant in group]
    assert all(len(change) == 1 for change in changed), dict(zip(group, changed, strict=True))
    assert len({change[0].split(":")[0] for change in changed}) == len(group)
    assert ADDITIONS[0] == "safe-ddqn-paper" and len(ADDITIONS) == len(DEPARTURES) + 1


def test_reproduce_refuses_runs_trained_with_other_learner_settings(tmp_path, short, capsys):
    plan = Plan(epochs=1, seeds=(0,), scenario=short, eval_every=1, eval_episodes=1, variants=("safe-ddqn",))
    reproduce(tmp_path, plan, workers=1)
    folder = tmp_path / "safe-ddqn" / "seed-0"
    reproduce(tmp_path, plan, workers=1)  # finished with today's settings: skipped, not refused
    # as if trained before SafeRL's default target changed (and before run.json recorded the
    # target's length, whose value was then 1): that run must not join today's table
    run = json.loads((folder / "run.json").read_text())
    del run["learner_settings"]["config"]["n_step"]
    (folder / "run.json").write_text(json.dumps(run))
    records = (folder / "epochs.jsonl").read_bytes()
    with pytest.raises(RunError, match=r"learner_settings\.config\.n_step: 1 -> 10.*delete the folder"):
        reproduce(tmp_path, plan, workers=1)
    command = ["reproduce", "--scenario", short, "--variants", "safe-ddqn", "--seeds", "0", "--epochs", "1"]
    assert main([*command, "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "n_step: 1 -> 10" in err[0]
    assert (folder / "epochs.jsonl").read_bytes() == records  # nothing trained, nothing lost


@pytest.mark.skipif(
    os.environ.get("MIXED_TRAFFIC_TEST_RAY") != "1",
    reason="starting Ray takes a minute: set MIXED_TRAFFIC_TEST_RAY=1 (and pip install 'mixed-traffic[ray]')",
)
def test_reproduce_on_ray_trains_the_same_runs_as_local_processes(tmp_path, short):
    pytest.importorskip("ray")
    plan = Plan(epochs=2, seeds=(0,), scenario=short, eval_every=1, eval_episodes=1, epsilon_decay_epochs=2)
    reproduce(tmp_path / "local", plan, workers=2)
    reproduce(tmp_path / "ray", plan, ray_address=True)
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("seconds", "wall_time")} for r in rs]  # noqa: E731
    for agent in ("safe-ddqn", "ddqn"):
        local, ray = (read_jsonl(tmp_path / where / agent / "seed-0" / "epochs.jsonl") for where in ("local", "ray"))
        assert strip(local) == strip(ray)


def test_training_runs_on_one_torch_thread_and_restores_the_count(tmp_path, short, monkeypatch):
    import torch

    import mixed_traffic.learning.training as training

    seen = []
    one_epoch = training.Run._one_round
    monkeypatch.setattr(
        training.Run, "_one_round", lambda self, bar: (seen.append(torch.get_num_threads()), one_epoch(self, bar))
    )
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        train(tmp_path / "run", "ddqn", scenario=short, epochs=2, eval_every=2, eval_episodes=1)
        assert seen == [1, 1] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize(
    "setting", [{"epochs": 0}, {"eval_every": 0}, {"eval_episodes": -1}, {"threads": 0}, {"checkpoint_seconds": -1}]
)
def test_bad_settings_are_named_before_anything_is_written(tmp_path, short, setting):
    (name,) = setting
    with pytest.raises(RunError, match=f"{name} must be"):
        train(tmp_path / "bad", "ddqn", scenario=short, **setting)
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("agent", ["ddqn", "safe-ddqn"])
def test_several_envs_play_epochs_in_rounds_the_same_in_sync_and_async_mode(tmp_path, short, agent):
    settings = {"scenario": short, "epochs": 5, "seed": 2, "eval_every": 2, "eval_episodes": 1, "num_envs": 2}
    summary = train(tmp_path / "sync", agent, **settings)
    records = read_jsonl(tmp_path / "sync" / "epochs.jsonl")
    assert [(r["epoch"], r["seed"]) for r in records] == [(e, 2 * 100_000 + e) for e in range(5)]
    assert all(RECORD_KEYS <= set(r) for r in records)
    assert all(isinstance(r["collided_with"], list) and isinstance(r["collision"], bool) for r in records)
    assert summary["training_collisions"] == sum(r["collision"] for r in records)
    # evaluations between rounds: after epochs 1 and 3, and at the end
    assert [e["epoch"] for e in read_jsonl(tmp_path / "sync" / "evals.jsonl")] == [1, 3, 4]
    train(tmp_path / "async", agent, vector_mode="async", **settings)
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("seconds", "wall_time")} for r in rs]  # noqa: E731
    for name in ("epochs.jsonl", "evals.jsonl"):
        assert strip(read_jsonl(tmp_path / "sync" / name)) == strip(read_jsonl(tmp_path / "async" / name))
    if agent == "safe-ddqn":
        assert summary["training_collisions"] == 0 and all(r["interventions"] > 0 for r in records)


def test_several_envs_need_a_learner_that_plays_them_and_whole_rounds(tmp_path, short):
    with pytest.raises(RunError, match="random plays one episode at a time"):
        train(tmp_path / "a", "random", scenario=short, epochs=2, num_envs=2)
    with pytest.raises(RunError, match="eval_every .5. must be a multiple of num_envs .2."):
        train(tmp_path / "b", "ddqn", scenario=short, epochs=2, num_envs=2, eval_every=5)
    with pytest.raises(RunError, match="vector_mode must be"):
        train(tmp_path / "c", "ddqn", scenario=short, epochs=2, num_envs=2, eval_every=2, vector_mode="threads")
    train(tmp_path / "d", "ddqn", scenario=short, epochs=2, eval_every=2)
    with pytest.raises(RunError, match="num_envs = 1, not 2"):
        train(tmp_path / "d", "ddqn", scenario=short, epochs=4, eval_every=2, num_envs=2, resume=True)


def test_reproduce_prints_the_ablation_beside_table_iv(tmp_path, short, capsys):
    # guards: the ablation was only in ablation.md, which said "1 episodes a seed"
    command = ["reproduce", "--scenario", short, "--variants", "safe-ddqn", "ddqn", "--seeds", "0", "--epochs", "1"]
    assert main([*command, "--out", str(tmp_path), "--workers", "1", "--no-progress", "--quick"]) == 0
    out = capsys.readouterr().out
    ablation = (tmp_path / "ablation.md").read_text()
    assert ablation in out and "| safe-ddqn |" in ablation and "| ddqn |" in ablation
    assert out.index("The supervisor's ablation") > out.index("|")  # after Table IV
    episodes = json.loads((tmp_path / "ablation.json").read_text())["eval_episodes"]
    assert f"({episodes} episode{'' if episodes == 1 else 's'} a seed)" in ablation
