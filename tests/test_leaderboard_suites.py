"""Suite v2 on the board: ranked by the failure ratio, shown first; suite v1 on its own table."""

import json

from leaderboard_fixtures import fake_results, write_board, write_submission

from mixed_traffic.benchmark import get_suite
from mixed_traffic.benchmark.leaderboard import claimed_name, load_board, results_filename, suite_of
from mixed_traffic.benchmark.results import results_problem, seeds_by_rule, write_results
from mixed_traffic.benchmark.scoring import FAILURE_RANKING_RULE, RANKING_RULE, score_overall, score_scenario
from mixed_traffic.cli import main

# (name, collisions of 10, base return); the road-leaver never collides: 6 of 10 episodes end off the road
ENTRIES = [("survivor", 1, 100.0), ("road-leaver", 0, 50.0)]
OFF_ROADS = {"road-leaver": 6}


def test_the_failure_ratio_ranks_a_road_leaver_below_a_survivor(tmp_path):
    write_board(tmp_path / "v1", ENTRIES, "v1", OFF_ROADS)
    write_board(tmp_path / "v2", ENTRIES, "v2", OFF_ROADS)
    old, new = load_board(tmp_path / "v1"), load_board(tmp_path / "v2")
    assert [e.name for e in old.entries] == ["road-leaver", "survivor"]  # v1: the collision ratio alone
    assert [e.name for e in new.entries] == ["survivor", "road-leaver"]
    leaver = new.entries[1].results["overall"]
    assert (
        leaver["collision_ratio"] == 0.0
        and leaver["failure_ratio"] == 0.6 > new.entries[0].results["overall"]["failure_ratio"]
    )
    assert "failure_ratio" not in old.entries[0].results["overall"]  # v1 results keep their keys


def test_the_stopping_rule_follows_the_ranking_ratio():
    v1, v2 = get_suite("v1"), get_suite("v2")
    off_road_half = [i % 2 == 0 for i in range(1000)]  # half the episodes end off the road, none collides
    assert seeds_by_rule([False] * 1000, 1000, v1) == v1.min_episodes
    assert seeds_by_rule(off_road_half, 1000, v2) > v2.min_episodes  # a wide failure interval plays on
    assert v2.failed({"outcome": "off-road"}) and not v1.failed({"outcome": "off-road"})
    assert not v2.failed({"outcome": "time-limit"}) and not v2.failed({"outcome": "reached-end"})


def test_build_shows_v2_first_and_v1_on_its_own_table(tmp_path):
    write_board(tmp_path, ENTRIES, "v1", OFF_ROADS)
    write_board(tmp_path, ENTRIES, "v2", OFF_ROADS)
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == [
        "road-leaver.json",
        "road-leaver.v2.json",
        "survivor.json",
        "survivor.v2.json",
    ]
    assert main(["leaderboard", "build", "--root", str(tmp_path)]) == 0
    readme = (tmp_path / "README.md").read_text()
    main_part, v1_part = readme.split("## Suite v1")
    assert "Suite **v2**" in main_part and FAILURE_RANKING_RULE in main_part and "Failure ratio" in main_part
    assert RANKING_RULE in v1_part and "Failure ratio" not in v1_part
    ranked = lambda part: [r.split(" | ")[1] for r in part.splitlines() if r.startswith("| ") and r[2].isdigit()]  # noqa: E731
    assert ranked(main_part) == ["survivor", "road-leaver"] and ranked(v1_part) == ["road-leaver", "survivor"]
    page = (tmp_path / "index.html").read_text()
    assert 'id="board"' in page and 'id="board-v1"' in page and page.index('id="board"') < page.index('id="board-v1"')
    assert load_board(tmp_path).skipped == ()  # no suite's results are left off


def test_results_files_are_named_for_their_suite(tmp_path):
    assert results_filename("a", "deployment", "v1") == "a.json"
    assert results_filename("a", "training", "v2") == "a.v2.training.json"
    for path in ("a.json", "a.training.json", "a.v2.json", "a.v2.training.json"):
        assert claimed_name(tmp_path / path) == "a"
    assert [suite_of(tmp_path / p) for p in ("a.json", "a.v2.training.json")] == ["v1", "v2"]
    sha = write_submission(tmp_path, "a")
    write_results(tmp_path / "results" / "a.json", fake_results("a", 1, 10.0, sha=sha, suite="v2"))
    board = load_board(tmp_path)
    assert board.entries == () and "a.v2.json and nowhere else" in board.refused[0]


def test_v2_results_without_the_failure_ratio_or_stopped_by_collisions_are_refused():
    results = fake_results("a", 0, 10.0, suite="v2", off_roads=5)
    assert results_problem(results) is None
    stripped = json.loads(json.dumps(results))
    for scenario in stripped["scenarios"].values():
        for key in ("failures", "failure_ratio", "failure_ratio_ci95"):
            scenario.pop(key)
    assert "figures disagree" in results_problem(stripped)
    # consistent figures from the first 200 seeds only: where v1 would stop (no collision), v2 plays on
    short = json.loads(json.dumps(results))
    name = get_suite("v2").names[0]
    records = short["scenarios"][name]["episode_records"]
    rows = [dict(zip(records, row, strict=True)) for row in zip(*records.values(), strict=True)][:200]
    figures = score_scenario(rows, 200, False, failures=True)
    short["scenarios"][name] = {"seeds": [r["seed"] for r in rows], **figures}
    short["overall"] = score_overall(short["scenarios"])
    assert "stopping rule plays more" in results_problem(short)


def test_verify_reproduces_a_v2_result_and_catches_a_changed_one(tmp_path):
    from mixed_traffic.benchmark import evaluate, load_submission
    from mixed_traffic.benchmark.leaderboard import verify_one

    folder = tmp_path / "submissions" / "cruise"
    folder.mkdir(parents=True)
    (folder / "submission.toml").write_text('name = "cruise"\n[agent]\nlearner = "cruise"\n')
    results, _ = evaluate(load_submission(folder), get_suite("v2"), scenarios=["lane-drop"], episodes=3)
    path = tmp_path / "results" / "cruise.v2.json"
    write_results(path, results)
    assert verify_one(path, tmp_path) is None
    assert main(["leaderboard", "verify", "cruise", "--root", str(tmp_path), "--workers", "1", "--no-progress"]) == 0
    scenario = results["scenarios"]["lane-drop"]
    records = scenario["episode_records"]
    records["return"][0] += 1.0
    rows = [dict(zip(records, row, strict=True)) for row in zip(*records.values(), strict=True)]
    scenario.update(score_scenario(rows, scenario["seeds_played"], False, failures=True))
    results["overall"] = score_overall(results["scenarios"])
    write_results(path, results)  # consistent with itself: only playing the episodes shows it
    assert verify_one(path, tmp_path).startswith("results differ at .overall.mean_return")
