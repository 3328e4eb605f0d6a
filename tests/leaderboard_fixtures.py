"""Results files for leaderboard tests, built with the real scoring from made-up episodes."""

from mixed_traffic.benchmark.results import write_results
from mixed_traffic.benchmark.scoring import score_overall, score_scenario

SCENARIOS = ("paper-two-lane", "paper-random")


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
        "collided_with": None,
        "fingerprint": f"{seed:016x}",
    }


def fake_results(name: str, collisions: int, ret: float, complete: bool = True, n: int = 10) -> dict:
    scenarios = {}
    for s in SCENARIOS:
        records = [record(i, "collision" if i < collisions else "reached-end", ret + i) for i in range(n)]
        scenarios[s] = {"seeds": list(range(n)), **score_scenario(records, n, False)}
    return {
        "format": 1,
        "suite": "v1",
        "track": "deployment",
        "complete": complete,
        "narrowed": None if complete else {"scenarios": None, "episodes": n},
        "package_version": "0",
        "commit": "x",
        "submission": {"name": name, "authors": [], "description": "", "link": "", "agent": {"learner": "cruise"}},
        "overall": score_overall(scenarios),
        "scenarios": scenarios,
    }


def write_board(root, entries) -> None:
    """``entries``: (name, collisions of 10, base return[, complete])."""
    for name, collisions, ret, *complete in entries:
        write_results(root / "results" / f"{name}.json", fake_results(name, collisions, ret, *complete))
