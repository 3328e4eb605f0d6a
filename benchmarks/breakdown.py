"""Where a decision's time goes: py-spy samples of the speed benchmark's loop, by part.

Record the loop of ``benchmarks/speed.py`` with py-spy's raw (collapsed stacks) output,
then attribute each sample to the first part, in the order of ``PARTS``, whose pattern
matches a frame of its stack; samples outside the timed loop (imports, warm-up) are left
out. With ``--us`` (the time of one decision, e.g. 1e6 / decisions per second) the shares
become microseconds.

Run::

    py-spy record -r 2000 -f raw -o after.txt -- python benchmarks/breakdown.py --loop ego paper-two-lane 8
    python benchmarks/breakdown.py after.txt --us 354
    python benchmarks/breakdown.py after.txt --us 354 --before before.txt --before-us 521   # two columns
"""

from __future__ import annotations

import argparse
import re
import tempfile
from collections import Counter
from pathlib import Path

PARTS = [  # (part, pattern a frame of the stack matches), first match wins
    ("reset (new world, scenario draw)", r"\.reset \(mixed_traffic"),
    ("physics: pymunk Space.step", r"Space\.step \(|pymunk/space\.py"),
    ("physics: tyre forces", r"tyre_update"),
    ("physics: state read, command write (batch API)", r"World\.(kinematics|state|step|_learn)|_Batch|pymunk/batch"),
    ("low-level control (PID loops)", r"control\.py"),
    ("neighbours", r"neighbours\.py"),
    ("observations (ego and MVs)", r"observe\.py"),
    ("reward", r"reward\.py"),
    ("info dicts (each MV's e_ck too)", r"_observe"),
    ("driver decisions (RegretDriver.act)", r"with_mv_actions|regret_driver|drivers/"),
    ("API: step, action checks, dicts", r"."),
]


def shares(raw: Path) -> dict[str, float]:
    """Each part's share of the samples taken inside the timed loop."""
    counts: Counter[str] = Counter()
    for line in raw.read_text(encoding="utf-8").splitlines():
        stack, _, n = line.rpartition(" ")
        if "measure (" not in stack or "warm_up" in stack:
            continue
        part = next(name for name, pattern in PARTS if re.search(pattern, stack))
        counts[part] += int(n)
    total = sum(counts.values()) or 1
    return {name: counts[name] / total for name, _ in PARTS}


def loop(env: str, scenario: str, seconds: float) -> None:
    """The timed loop of benchmarks/speed.py, for py-spy to record."""
    import speed  # benchmarks/speed.py, beside this file

    with tempfile.TemporaryDirectory() as folder:
        if scenario == "twenty-mv":
            scenario = str(Path(folder) / "twenty-mv.toml")
            Path(scenario).write_text(speed.twenty_mv_toml(), encoding="utf-8")
        stepper = speed.ego_env_stepper if env == "ego" else speed.parallel_env_stepper
        rate, _ = speed.measure(stepper(scenario), seconds, 1.0)
    print(f"{env} {scenario}: {rate:.0f} decisions/s")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("raw", nargs="?", help="py-spy raw output of the loop")
    parser.add_argument("--us", type=float, help="[us] one decision, to turn shares into times")
    parser.add_argument("--before", help="another recording, shown in a first column")
    parser.add_argument("--before-us", type=float)
    parser.add_argument("--loop", nargs=3, metavar=("ENV", "SCENARIO", "SECONDS"), help="run the loop: ego|parallel")
    args = parser.parse_args(argv)
    if args.loop:
        loop(args.loop[0], args.loop[1], float(args.loop[2]))
        return
    columns = [(shares(Path(args.raw)), args.us)]
    if args.before:
        columns.insert(0, (shares(Path(args.before)), args.before_us))

    def cell(share, us):
        return f"{share * us:.0f} us ({100 * share:.0f}%)" if us else f"{100 * share:.0f}%"

    print("| part |" + (" before | after |" if args.before else " share |"))
    print("|---|" + "---|" * len(columns))
    for name, _ in PARTS:
        print(f"| {name} | " + " | ".join(cell(s[name], us) for s, us in columns) + " |")
    if all(us for _, us in columns):
        print("| **one decision** | " + " | ".join(f"**{us:.0f} us**" for _, us in columns) + " |")


if __name__ == "__main__":
    main()
