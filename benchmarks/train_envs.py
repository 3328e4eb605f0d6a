"""Training with several envs at once (``train --num-envs N``) against one env.

Trains ``--agent`` (default safe-ddqn) for ``--epochs`` epochs on paper-two-lane with one
env, then with N envs in sync and in async mode, each in a fresh temporary folder and in
its own process (one torch thread, as training runs), and prints wall seconds, decisions
and decisions per wall second for each.

    python benchmarks/train_envs.py                      # ~3 min on 2 cores
    python benchmarks/train_envs.py --epochs 40 --num-envs 2 4
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUN = """
import json, sys
from mixed_traffic.learning.training import read_jsonl, train
folder, agent, epochs, num_envs, mode = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
summary = train(folder, agent, epochs=epochs, eval_every=epochs, eval_episodes=1, num_envs=num_envs, vector_mode=mode)
decisions = sum(r["steps"] for r in read_jsonl(folder + "/epochs.jsonl"))
print(json.dumps({"decisions": decisions, "cpu_seconds": summary["cpu_seconds"]}))
"""


def measure(agent: str, epochs: int, num_envs: int, mode: str) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-c", RUN, f"{folder}/run", agent, str(epochs), str(num_envs), mode],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        wall = time.perf_counter() - started
    figures = json.loads(out.strip().splitlines()[-1])
    return {"num_envs": num_envs, "mode": mode, "wall_seconds": wall, **figures}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent", default="safe-ddqn")
    parser.add_argument("--epochs", type=int, default=60, help="epochs per run (a multiple of every --num-envs)")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[2])
    parser.add_argument("--json", metavar="PATH", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    bad = [n for n in args.num_envs if n < 2 or args.epochs % n]
    if bad:
        parser.error(f"--num-envs must be at least 2 and divide --epochs ({args.epochs}); got {bad}")
    cases = [(1, "sync")] + [(n, mode) for n in args.num_envs for mode in ("sync", "async")]
    rows = []
    print(f"{args.agent}, {args.epochs} epochs on paper-two-lane, one torch thread")
    print(f"{'envs':>5} {'mode':>6} {'wall s':>8} {'decisions':>10} {'decisions/s':>12} {'vs one env':>11}")
    for num_envs, mode in cases:
        row = measure(args.agent, args.epochs, num_envs, mode)
        row["decisions_per_second"] = row["decisions"] / row["wall_seconds"]
        rows.append(row)
        ratio = row["decisions_per_second"] / rows[0]["decisions_per_second"]
        shown = "" if num_envs == 1 else f"{ratio:.2f}x"
        print(
            f"{num_envs:>5} {mode if num_envs > 1 else '-':>6} {row['wall_seconds']:>8.1f} {row['decisions']:>10}"
            f" {row['decisions_per_second']:>12.0f} {shown:>11}",
            flush=True,
        )
    print("(wall time includes starting the process and, in async mode, the sub-env processes)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
