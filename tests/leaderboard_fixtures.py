"""Results files for leaderboard tests, built with the real scoring from made-up episodes.

They follow a suite's protocol (its scenarios, its seeds, its stopping rule; v1 unless told)
and come with a submission folder whose files they hash, so that ``leaderboard build`` accepts them.
"""

import shutil
from pathlib import Path

from mixed_traffic.benchmark import get_suite
from mixed_traffic.benchmark.leaderboard import results_filename
from mixed_traffic.benchmark.results import seeds_by_rule, write_results
from mixed_traffic.benchmark.scoring import score_overall, score_scenario
from mixed_traffic.benchmark.submission import files_sha256


def record(seed: int, outcome: str, ret: float) -> dict:
    return {
        "seed": seed,
        "outcome": outcome,
        "return": ret,
        "steps": 100,
        "mean_speed": 8.0,
        "progress": 1.0 if outcome == "reached-end" else 0.5,
        "headway_violations": 3,
        "mv_collisions": 0,
        "ego_caused_mv_collisions": 0,
        "collided_with": ["mv_0"] if outcome == "collision" else None,
        "fingerprint": f"{seed:016x}",
    }


def write_submission(root, name: str, link: str = "") -> str:
    """A submission folder ``root/submissions/name``; its files' hash."""
    folder = root / "submissions" / name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "submission.toml").write_text(f'name = "{name}"\nlink = "{link}"\n[agent]\nlearner = "cruise"\n')
    return files_sha256(folder)


def fake_results(
    name: str,
    collisions: int,
    ret: float,
    complete: bool = True,
    sha: str = "0" * 64,
    suite: str = "v1",
    off_roads: int = 0,
) -> dict:
    """Every scenario of ``suite`` with ``collisions`` of every 10 episodes ending in a collision
    and the next ``off_roads`` of them off the road."""
    version, suite = suite, get_suite(suite)
    episodes = None if complete else 10
    scenarios = {}
    for spec in suite.scenarios:
        seeds = spec.seeds(episodes)
        outcomes = [
            "collision" if i % 10 < collisions else "off-road" if i % 10 < collisions + off_roads else "reached-end"
            for i in range(len(seeds))
        ]
        seeds = seeds[: seeds_by_rule([suite.failed({"outcome": o}) for o in outcomes], len(seeds), suite)]
        records = [record(s, o, ret + i % 10) for i, (s, o) in enumerate(zip(seeds, outcomes, strict=False))]
        figures = score_scenario(records, len(seeds), False, failures=suite.ranking == "failure")
        scenarios[spec.name] = {"seeds": seeds, **figures}
    return {
        "format": 1,
        "suite": version,
        "track": "deployment",
        "complete": complete,
        "narrowed": None if complete else {"scenarios": None, "episodes": episodes},
        "package_version": "0",
        "commit": "x",
        "submission": {
            "name": name,
            "authors": [],
            "description": "",
            "link": "",
            "agent": {"learner": "cruise"},
            "files_sha256": sha,
        },
        "overall": score_overall(scenarios),
        "scenarios": scenarios,
    }


def write_board(root, entries, suite: str = "v1", off_roads: dict | None = None) -> None:
    """``entries``: (name, collisions of 10, base return[, complete]); their submission folders too;
    ``off_roads``: name -> episodes of 10 that end off the road."""
    for name, collisions, ret, *complete in entries:
        sha = write_submission(root, name)
        results = fake_results(
            name, collisions, ret, *complete, sha=sha, suite=suite, off_roads=(off_roads or {}).get(name, 0)
        )
        write_results(root / "results" / results_filename(name, "deployment", suite), results)


STORED = Path(__file__).resolve().parents[1] / "leaderboard"


def copy_stored_board(tmp_path) -> Path:
    """A copy of the stored leaderboard: its results (no timing files), its submissions and its
    rounds of held-out seeds with their published keys."""
    root = tmp_path / "board"
    shutil.copytree(STORED / "submissions", root / "submissions")
    shutil.copytree(STORED / "keys", root / "keys")
    shutil.copy(STORED / "rounds.toml", root / "rounds.toml")
    (root / "results").mkdir()
    for path in STORED.glob("results/*.json"):
        if not path.name.endswith(".timing.json"):
            shutil.copy(path, root / "results" / path.name)
    return root


def build_board(root, capsys) -> tuple[int, list[str]]:
    """Exit status and error lines of ``leaderboard build``."""
    from mixed_traffic.cli import main

    status = main(["leaderboard", "build", "--root", str(root)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return status, [line for line in err.splitlines() if line]
