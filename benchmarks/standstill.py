"""Does a trained ego stop and stay stopped? Read it from training runs' records.

Per run folder (``mixed-traffic train --out F``): the training collisions and off-road ends,
the mean speed of the training epochs in blocks of 100, and every greedy evaluation's
slowest episode (mean speed over the episode). An evaluation counts as **stopped** where
one of its episodes averages below ``--slow`` m/s (default 5.56, the reward's v_min, below
which the speed reward is 0) and ends at the time limit; ``--from`` leaves out the
evaluations before an epoch (exploration is still high early on).

Run::

    python benchmarks/standstill.py runs/safe0 runs/safe1 runs/safe2
    python benchmarks/standstill.py docs/results/standstill/*/seed-* --from 500
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path


def records(path: Path) -> list[dict]:
    with open(path, encoding="utf-8") as handle:
        return [json.loads(line) for line in handle if line.strip()]


def summary(folder: Path, slow: float, start: int) -> dict:
    epochs = records(folder / "epochs.jsonl")
    evaluations: dict[int, list[dict]] = {}
    for record in records(folder / "evals.jsonl"):
        evaluations.setdefault(record["epoch"], []).append(record)
    blocks = [epochs[i : i + 100] for i in range(0, len(epochs), 100)]
    counted = {epoch: runs for epoch, runs in sorted(evaluations.items()) if epoch >= start}
    stopped = [
        epoch
        for epoch, runs in counted.items()
        if any(r["mean_speed"] < slow and r["outcome"] == "time-limit" for r in runs)
    ]
    last = evaluations[max(evaluations)] if evaluations else []
    return {
        "run": str(folder),
        "epochs": len(epochs),
        "collisions": sum(e["outcome"] == "collision" for e in epochs),
        "off_roads": sum(e["outcome"] == "off-road" for e in epochs),
        "training_speed_per_100": [round(statistics.mean(e["mean_speed"] for e in b), 1) for b in blocks],
        "evaluations": len(counted),
        "stopped": stopped,
        "slowest_evaluation_speed": round(min((r["mean_speed"] for rs in counted.values() for r in rs), default=0), 1),
        "final_return": round(statistics.mean(r["return"] for r in last), 1) if last else None,
        "final_speed": round(statistics.mean(r["mean_speed"] for r in last), 1) if last else None,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders")
    parser.add_argument("--slow", type=float, default=5.56, help="[m/s] an episode below this mean speed is slow")
    parser.add_argument("--from", dest="start", type=int, default=0, help="count evaluations from this epoch on")
    parser.add_argument("--json", action="store_true", help="one JSON object per run instead of the table")
    args = parser.parse_args(argv)
    missing = [str(f) for f in args.runs if not (f / "epochs.jsonl").is_file()]
    if missing:
        print(f"standstill.py: not a run folder (no epochs.jsonl): {', '.join(missing)}", file=sys.stderr)
        return 2
    rows = [summary(f, args.slow, args.start) for f in args.runs]
    if args.json:
        for row in rows:
            print(json.dumps(row))
        return 0
    print(
        "| run | epochs | collisions | off-road | training speed per 100 epochs (m/s) | evaluations stopped | "
        "slowest evaluation (m/s) | final return (m/s) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        stopped = f"{len(r['stopped'])} of {r['evaluations']}" + (
            f" ({', '.join(map(str, r['stopped']))})" if r["stopped"] else ""
        )
        print(
            f"| {r['run']} | {r['epochs']} | {r['collisions']} | {r['off_roads']} | "
            f"{' '.join(map(str, r['training_speed_per_100']))} | {stopped} | {r['slowest_evaluation_speed']} | "
            f"{r['final_return']} ({r['final_speed']}) |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
