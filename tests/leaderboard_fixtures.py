"""Results files for leaderboard tests, built with the real scoring from made-up episodes.

They follow suite v1's protocol (its scenarios, its seeds, its stopping rule) and come with a
submission folder whose files they hash, so that ``leaderboard build`` accepts them.
"""

from mixed_traffic.benchmark import get_suite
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


def fake_results(name: str, collisions: int, ret: float, complete: bool = True, sha: str = "0" * 64) -> dict:
    """Every scenario of suite v1 with ``collisions`` of every 10 episodes ending in a collision."""
    suite = get_suite("v1")
    episodes = None if complete else 10
    scenarios = {}
    for spec in suite.scenarios:
        seeds = spec.seeds(episodes)
        collided = [i % 10 < collisions for i in range(len(seeds))]
        seeds = seeds[: seeds_by_rule(collided, len(seeds), suite)]
        records = [
            record(s, "collision" if c else "reached-end", ret + i % 10)
            for i, (s, c) in enumerate(zip(seeds, collided, strict=False))
        ]
        scenarios[spec.name] = {"seeds": seeds, **score_scenario(records, len(seeds), False)}
    return {
        "format": 1,
        "suite": "v1",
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


def write_board(root, entries) -> None:
    """``entries``: (name, collisions of 10, base return[, complete]); their submission folders too."""
    for name, collisions, ret, *complete in entries:
        sha = write_submission(root, name)
        write_results(root / "results" / f"{name}.json", fake_results(name, collisions, ret, *complete, sha=sha))
