"""How the cost of a decision grows with traffic: 3 to 100 vehicles on a three-lane road.

For each size, ``ego_env`` and ``parallel_env`` step with random ego actions (a seeded
``numpy.random.Generator``) for ``--seconds`` of wall-clock time after a warm-up,
resetting when an episode ends (resets are in the loop, as in training), as
``benchmarks/speed.py`` does. Printed: decisions per second and the time per
vehicle-step, the wall time of one decision divided by the number of vehicles (the ego
and its MVs). A plot of both goes to ``docs/figures/scaling.png`` (``--plot``).

The scenario is written for each size: a 3-lane, 2000 m road, the ego at x = 20 m in
the middle lane and the MVs ahead of it, 36 m apart in each lane and staggered by 12 m
across lanes, each a little faster or slower than its leader so that some are blocked
and change lanes (spaced so that none crash at once).

Run::

    python benchmarks/scaling.py                       # the table
    python benchmarks/scaling.py --plot docs/figures/scaling.png --json scaling.json
    python benchmarks/scaling.py --plot docs/figures/scaling.png --before old.json  # old run dashed
    PYTHONPATH=/path/to/other/checkout python benchmarks/scaling.py   # another version's figures
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from speed import ego_env_stepper, measure, parallel_env_stepper  # benchmarks/speed.py, beside this file

import mixed_traffic

SIZES = (3, 10, 20, 50, 100)  # vehicles, the ego included
LANES = 3
SPACING = 36.0  # [m] between MVs of one lane, centre to centre
STAGGER = 12.0  # [m] lane k's MVs start k * STAGGER further ahead
BEST_SPEEDS = [14.0, 11.0, 13.0, 10.0, 12.5, 9.5, 15.0, 10.5]  # [m/s] repeated from the back


def scenario_toml(n_vehicles: int) -> str:
    """The ego and ``n_vehicles - 1`` MVs filling three lanes from the back to the front."""
    lines = [
        "schema = 1",
        f'name = "scaling-{n_vehicles}"',
        f'description = "Benchmark: {n_vehicles} vehicles on three lanes."',
        "",
        "[road]",
        "length = 2000.0",
        f"lanes = {LANES}",
        "lane_width = 3.5",
        "",
        "[ego]",
        "lane = 1",
        "x = 20.0",
        "speed = 10.0",
    ]
    for i in range(n_vehicles - 1):
        lane, slot = i % LANES, i // LANES
        best = BEST_SPEEDS[i % len(BEST_SPEEDS)]
        lines += [
            "",
            "[[mvs]]",
            f'name = "mv{i}"',
            f"lane = {lane}",
            f"x = {50.0 + STAGGER * lane + SPACING * slot}",
            f"speed = {min(best, 10.0)}",
            f"best_speed = {best}",
        ]
    return "\n".join(lines) + "\n"


def run(seconds: float, warmup: float, folder: Path) -> list[dict]:
    rows = []
    for n in SIZES:
        path = folder / f"scaling-{n}.toml"
        path.write_text(scenario_toml(n), encoding="utf-8")
        for env_name, stepper in (("ego_env", ego_env_stepper), ("parallel_env", parallel_env_stepper)):
            print(f"measuring {env_name} with {n} vehicles ...", flush=True)
            rate, episodes = measure(stepper(str(path)), seconds, warmup)
            rows.append(
                {
                    "env": env_name,
                    "vehicles": n,
                    "decisions_per_s": rate,
                    "us_per_vehicle_step": 1e6 / rate / n,
                    "episodes": episodes,
                }
            )
    return rows


def print_table(rows: list[dict]) -> None:
    print()
    print(f"{'env':<14} {'vehicles':>8} {'decisions/s':>12} {'us/vehicle-step':>16} {'episodes':>9}")
    print("-" * 63)
    for r in rows:
        print(
            f"{r['env']:<14} {r['vehicles']:>8} {r['decisions_per_s']:>12.1f} "
            f"{r['us_per_vehicle_step']:>16.2f} {r['episodes']:>9}"
        )
    print(f"(mixed_traffic from {Path(mixed_traffic.__file__).parent}; load average {os.getloadavg()[0]:.2f})")


def plot(rows: list[dict], path: str, title: str, before: list[dict] | None = None) -> None:
    """Both panels; ``before``: an earlier run's rows (``--json``), drawn dashed for comparison."""
    try:
        import matplotlib
    except ImportError:
        raise SystemExit("--plot needs matplotlib: pip install 'mixed-traffic[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (rate_ax, cost_ax) = plt.subplots(1, 2, figsize=(10, 4))
    runs = [(rows, "-", "")] + ([(before, "--", " (before)")] if before else [])
    for run_rows, style, suffix in runs:
        for env_name, marker, colour in (("ego_env", "o", "C0"), ("parallel_env", "s", "C1")):
            mine = [r for r in run_rows if r["env"] == env_name]
            sizes = [r["vehicles"] for r in mine]
            line = {"marker": marker, "linestyle": style, "color": colour, "label": env_name + suffix}
            rate_ax.plot(sizes, [r["decisions_per_s"] for r in mine], **line)
            cost_ax.plot(sizes, [r["us_per_vehicle_step"] for r in mine], **line)
    rate_ax.set(xscale="log", yscale="log", xlabel="vehicles (ego + MVs)", ylabel="decisions / s")
    cost_ax.set(xscale="log", xlabel="vehicles (ego + MVs)", ylabel="us per vehicle-step", ylim=(0, None))
    for ax in (rate_ax, cost_ax):
        ax.set_xticks(SIZES, [str(n) for n in SIZES])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="timing budget per measurement (default 3)")
    parser.add_argument("--warmup", type=float, default=1.0, help="warm-up seconds before each measurement")
    parser.add_argument("--plot", metavar="PNG", help="write the plot here (docs/figures/scaling.png)")
    parser.add_argument("--title", default="mixed-traffic: cost of a decision vs traffic (random ego actions)")
    parser.add_argument("--json", metavar="PATH", help="also write the figures to this JSON file")
    parser.add_argument("--before", metavar="JSON", help="an earlier run's --json, drawn dashed on the plot")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        rows = run(args.seconds, args.warmup, Path(folder))
    print_table(rows)
    if args.plot:
        before = json.loads(Path(args.before).read_text(encoding="utf-8")) if args.before else None
        plot(rows, args.plot, args.title, before)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
