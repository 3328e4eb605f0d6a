"""Table IV and Fig. 5/6 from finished training runs, by the code ``mixed-traffic reproduce`` uses.

For runs made with ``mixed-traffic train`` rather than ``reproduce``: FOLDER holds
``safe-ddqn/seed-S`` and ``ddqn/seed-S`` (each a ``train --out`` folder with its
``summary.json``); ``table4.json``, ``table4.md`` and the two figures are written into FOLDER.

Run::

    python benchmarks/table4.py docs/results/standstill
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mixed_traffic.common.fileio import atomic_write_text
from mixed_traffic.learning.plots import plot_runs
from mixed_traffic.learning.reproduce import AGENTS, Plan, table_iv, table_markdown
from mixed_traffic.learning.training import write_json


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a folder of AGENT/seed-S run folders")
    args = parser.parse_args(argv)
    summaries, scenarios, epochs = {}, set(), set()
    for agent in AGENTS:
        for path in sorted((args.folder / agent).glob("seed-*/summary.json")):
            run = json.loads((path.parent / "run.json").read_text(encoding="utf-8"))
            seed = int(path.parent.name.removeprefix("seed-"))
            summaries[(agent, seed)] = json.loads(path.read_text(encoding="utf-8"))
            scenarios.add(run["scenario"]["name"] if isinstance(run["scenario"], dict) else run["scenario"])
            epochs.add(run["epochs"])
    if not summaries:
        print(f"table4: error: no finished runs (AGENT/seed-S/summary.json) in {args.folder}", file=sys.stderr)
        return 2
    if len(scenarios) != 1 or len(epochs) != 1:
        differ = f"scenario {sorted(scenarios)} or epochs {sorted(epochs)}"
        print(f"table4: error: the runs differ in {differ}; tabulate runs of one plan", file=sys.stderr)
        return 2
    seeds = tuple(sorted({seed for _, seed in summaries}))
    plan = Plan(variants=AGENTS, epochs=epochs.pop(), seeds=seeds, scenario=scenarios.pop())
    table = table_iv(summaries, plan, args.folder)
    write_json(args.folder / "table4.json", table)
    atomic_write_text(args.folder / "table4.md", table_markdown(table))
    plot_runs([args.folder / agent for agent in AGENTS if (args.folder / agent).is_dir()], args.folder)
    print(table_markdown(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
