"""Suite v3: suite v2's seven families, its MVs with the guard's lane-change discipline; v2 stays as published."""

from pathlib import Path

from mixed_traffic.benchmark import get_suite
from mixed_traffic.drivers.guard import GuardParams
from mixed_traffic.scenarios import builtin_folder, load_scenario, load_template


def test_v3_plays_its_own_files_under_v2s_names_ranked_as_v2():
    v2, v3 = get_suite("v2"), get_suite("v3")
    assert v3.names == v2.names and v3.ranking == v2.ranking == "failure"
    assert v3.training == v2.training  # the same training experiment
    for name in v3.names:
        assert Path(v3.source(name)) == Path(str(builtin_folder())) / "v3" / f"{name}.toml"
        assert load_template(v3.source(name)).is_random, name


def test_v3_differs_from_v2_only_in_the_guard():
    v2, v3 = get_suite("v2"), get_suite("v3")
    for name in v3.names:
        old, new = load_scenario(v2.source(name)), load_scenario(v3.source(name))
        assert new.guard == GuardParams() != old.guard, name
        assert old.guard.enabled and not old.guard.target_speed, name
        assert new.with_overrides(guard=old.guard) == old, name


def test_the_board_takes_no_results_of_a_draft_suite(tmp_path, monkeypatch):
    import dataclasses
    import json

    from mixed_traffic.benchmark import evaluate, load_submission
    from mixed_traffic.benchmark import suite as suites
    from mixed_traffic.benchmark.leaderboard import load_board
    from mixed_traffic.benchmark.results import dumps, write_results

    assert not get_suite("v3").draft and not get_suite("v2").draft
    monkeypatch.setitem(suites.SUITES, "v3", dataclasses.replace(suites.SUITES["v3"], draft=True))
    folder = tmp_path / "submissions" / "cruise"
    folder.mkdir(parents=True)
    (folder / "submission.toml").write_text('name = "cruise"\n[agent]\nlearner = "cruise"\n')
    results, _ = evaluate(
        load_submission(folder), get_suite("v3"), scenarios=["paper-two-lane"], episodes=2, sandboxed=False
    )
    (tmp_path / "results").mkdir()
    write_results(tmp_path / "results" / "cruise.v3.json", json.loads(dumps(results)))
    assert any("v3 is a draft" in line for line in load_board(tmp_path).refused)


def test_stored_v3_results_reproduce_on_their_first_held_out_episodes():
    """Suite v3 is frozen: round 2's published key replays its stored baseline results."""
    import json

    from mixed_traffic.benchmark import evaluate, load_submission
    from mixed_traffic.benchmark.results import dumps
    from mixed_traffic.benchmark.seeds import SeedKey

    leaderboard = Path(__file__).resolve().parents[2] / "leaderboard"
    old = json.loads((leaderboard / "results" / "rule-based.v3.held-out.json").read_text(encoding="utf-8"))
    key = SeedKey.from_file(leaderboard / "keys" / "round-2.key")
    results, _ = evaluate(
        load_submission(leaderboard / "submissions" / "rule-based"), get_suite("v3"), episodes=2, seed_key=key
    )
    new = json.loads(dumps(results))
    assert new["seed_key_sha256"] == old["seed_key_sha256"]
    for scenario, before in old["scenarios"].items():
        after = new["scenarios"][scenario]["episode_records"]
        columns = list(after)
        first = [dict(zip(columns, values, strict=True)) for values in zip(*after.values(), strict=True)]
        stored = [
            dict(zip(columns, values, strict=True))
            for values in zip(*(before["episode_records"][c] for c in columns), strict=True)
        ]
        assert first == stored[: len(first)], scenario
