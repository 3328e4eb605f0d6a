import json

from leaderboard_fixtures import write_board

from mixed_traffic.benchmark import RANKING_RULE, evaluate, get_suite, load_submission, write_results
from mixed_traffic.benchmark.leaderboard import build, load_board, stored_results, verify_one
from mixed_traffic.benchmark.scoring import score_overall, score_scenario
from mixed_traffic.cli import main

ENTRIES = [("careful", 0, 100.0), ("fast", 3, 900.0), ("also-careful", 0, 300.0), ("quick-look", 0, 5000.0, False)]


def test_the_board_ranks_by_collision_ratio_then_return_and_leaves_narrowed_runs_off(tmp_path):
    write_board(tmp_path, ENTRIES)
    board = load_board(tmp_path)
    assert [e.name for e in board.entries] == ["also-careful", "careful", "fast"]
    assert any(s.startswith("quick-look.json: narrowed") for s in board.skipped)


def test_build_writes_the_table_and_the_ranking_rule(tmp_path):
    write_board(tmp_path, ENTRIES)
    assert main(["leaderboard", "build", "--root", str(tmp_path)]) == 0
    readme = (tmp_path / "README.md").read_text()
    assert RANKING_RULE in readme
    rows = [line for line in readme.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [row.split(" | ")[1] for row in rows] == ["also-careful", "careful", "fast"]
    page = (tmp_path / "index.html").read_text()
    assert "<svg" in page and "http" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "")


def test_verify_reproduces_stored_results_and_catches_a_changed_one(tmp_path):
    folder = tmp_path / "submissions" / "cruise"
    folder.mkdir(parents=True)
    (folder / "submission.toml").write_text('name = "cruise"\n[agent]\nlearner = "cruise"\n')
    results, _ = evaluate(load_submission(folder), get_suite("v1"), scenarios=["paper-random"], episodes=3)
    path = tmp_path / "results" / "cruise.json"
    write_results(path, results)
    assert verify_one(path, tmp_path) is None
    records = results["scenarios"]["paper-random"]["episode_records"]
    records["return"][1] += 1.0
    write_results(path, results)
    assert "figures disagree" in verify_one(path, tmp_path)  # seen without playing an episode
    rows = [dict(zip(records, row, strict=True)) for row in zip(*records.values(), strict=True)]
    scenario = results["scenarios"]["paper-random"]
    scenario.update(score_scenario(rows, scenario["seeds_played"], scenario["deterministic"]))
    results["overall"] = score_overall(results["scenarios"])
    write_results(path, results)  # a forgery consistent with itself: only playing the episodes shows it
    assert verify_one(path, tmp_path).startswith("results differ at .overall.mean_return")
    assert main(["leaderboard", "verify", "cruise", "--root", str(tmp_path), "--workers", "1", "--no-progress"]) == 2


def test_verify_takes_one_track(tmp_path, capsys):
    (tmp_path / "results").mkdir()
    for name in ("a.json", "a.training.json", "a.timing.json", "b.json"):
        (tmp_path / "results" / name).write_text("{}")
    names = lambda paths: [p.name for p in paths]  # noqa: E731
    assert names(stored_results(tmp_path)) == ["a.json", "a.training.json", "b.json"]
    assert names(stored_results(tmp_path, track="deployment")) == ["a.json", "b.json"]
    assert names(stored_results(tmp_path, ["a"], track="training")) == ["a.training.json"]
    assert main(["leaderboard", "verify", "b", "--track", "training", "--root", str(tmp_path)]) == 2
    assert "no stored training results for b" in capsys.readouterr().err


def test_build_survives_an_unreadable_results_file(tmp_path):
    write_board(tmp_path, ENTRIES[:1])
    (tmp_path / "results" / "broken.json").write_text("{")
    board = build(tmp_path)
    assert [e.name for e in board.entries] == ["careful"] and "broken.json" in board.skipped[0]
    json.loads(json.dumps(board.skipped))


def test_the_board_shows_each_checkpoint_of_a_submission_that_plays_several(tmp_path):
    from leaderboard_fixtures import fake_results

    from mixed_traffic.benchmark.results import write_results
    from mixed_traffic.benchmark.scoring import score_per_checkpoint
    from mixed_traffic.benchmark.submission import files_sha256

    folder = tmp_path / "submissions" / "seeds"
    folder.mkdir(parents=True)
    (folder / "submission.toml").write_text(
        'name = "seeds"\n[agent]\nlearner = "ddqn"\ncheckpoint = ["seed-0.pt", "seed-1.pt"]\n'
    )
    for name in ("seed-0.pt", "seed-1.pt"):
        (folder / name).write_bytes(name.encode())
    results = fake_results("seeds", 1, 200.0, sha=files_sha256(folder), suite="v2")
    results["submission"]["agent"] = {
        "learner": "ddqn",
        "checkpoint": ["seed-0.pt", "seed-1.pt"],
        "checkpoint_sha256": ["0" * 64, "1" * 64],
    }
    results["per_checkpoint"] = score_per_checkpoint(results["scenarios"], ["seed-0.pt", "seed-1.pt"])
    write_results(tmp_path / "results" / "seeds.v2.json", results)
    assert main(["leaderboard", "build", "--root", str(tmp_path)]) == 0
    readme = (tmp_path / "README.md").read_text()
    rows = [line.split(" | ") for line in readme.splitlines() if line.startswith("| seeds | seed-")]
    assert [row[1] for row in rows] == ["seed-0.pt", "seed-1.pt"]
    assert sum(int(row[2]) for row in rows) == results["overall"]["episodes"]
    assert 'class="sortable checkpoints"' in (tmp_path / "index.html").read_text()
    results["per_checkpoint"]["seed-1.pt"]["mean_return"] += 1.0  # a forged figure keeps the board from building
    write_results(tmp_path / "results" / "seeds.v2.json", results)
    assert main(["leaderboard", "build", "--root", str(tmp_path)]) == 2
