"""Did two training runs give the same bits? Compare two run folders record by record.

For ``epochs.jsonl`` and ``evals.jsonl``: how many records each has, how many differ (timing
fields left out) and the first that does; whether the final weights (``model.pt``) are the
same bytes; and the CPU and torch kernels each run recorded in ``run.json``. Use it to check
a reproduction against the stored records, or one machine against another
(docs/reproducibility.md).

Run::

    mixed-traffic reproduce --scenario paper-two-lane-aggressive --variants safe-ddqn \\
        --epochs 300 --seeds 0 --out runs/check
    python benchmarks/same_bits.py runs/check/safe-ddqn/seed-0 \\
        docs/results/ablation/paper-two-lane-aggressive/safe-ddqn/seed-0

Exit code 0 where everything compared is the same, 1 where something differs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mixed_traffic.learning.training import read_jsonl

TIMING = frozenset({"seconds", "wall_time", "wall_s"})  # differ between any two runs


def records(path: Path) -> list[dict]:
    return [{k: v for k, v in record.items() if k not in TIMING} for record in read_jsonl(path)]


def machine(folder: Path) -> str:
    environment = json.loads((folder / "run.json").read_text(encoding="utf-8")).get("environment", {})
    return f"{environment.get('cpu', '?')}, torch {environment.get('torch', {}).get('cpu_capability', '?')}"


def compare(a: Path, b: Path) -> tuple[list[str], bool]:
    lines, same = [f"a: {a} ({machine(a)})", f"b: {b} ({machine(b)})"], True
    for name in ("epochs.jsonl", "evals.jsonl"):
        left, right = records(a / name), records(b / name)
        differ = [i for i, (x, y) in enumerate(zip(left, right, strict=False)) if x != y]
        first = f", first at record {differ[0]} (epoch {left[differ[0]].get('epoch')})" if differ else ""
        lines.append(f"{name}: {len(left)} and {len(right)} records, {len(differ)} of those compared differ{first}")
        same = same and not differ and len(left) == len(right)
    weights = [folder / "model.pt" for folder in (a, b)]
    if all(path.exists() for path in weights):
        equal = weights[0].read_bytes() == weights[1].read_bytes()
        lines.append(f"model.pt: {'the same bytes' if equal else 'different'}")
        same = same and equal
    return lines, same


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("a", type=Path, help="a run folder")
    parser.add_argument("b", type=Path, help="the run folder to compare it with")
    args = parser.parse_args(argv)
    for folder in (args.a, args.b):
        missing = [n for n in ("run.json", "epochs.jsonl", "evals.jsonl") if not (folder / n).exists()]
        if missing:
            print(f"error: {folder} is not a run folder: no {', '.join(missing)}", file=sys.stderr)
            return 2
    lines, same = compare(args.a, args.b)
    print("\n".join(lines))
    print("the same bits" if same else "the runs part")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
