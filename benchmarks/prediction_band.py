"""Where predicting the human's decision decides: a map of the paper's start over the ego's
approach speed and its gap to the blocked green MV.

For each (speed, gap) the paper's start is set up with red ``--red-gap`` m ahead of green,
green's decision at the first step is read from its own policy (keep or change), and the
episode is played four times behind the supervisor: with the regret prediction and with
``none`` (an MV counts as changing once it moves sideways), each with an ego that proposes
to accelerate at every decision and one that proposes to hold its speed (the supervisor
replaces what it judges unsafe). A cell shows ``k`` (green keeps its lane at the start) or
``C`` (it changes at once), then one mark per run, ``.`` no collision, ``X`` a collision:
regret-accelerate, regret-hold, none-accelerate, none-hold.

With the Table I driver no cell collides: green changes only with room to spare, and an ego
that brakes once it sees the change stops in time. With the aggressive profile a band above
the decision boundary collides under ``none`` only, and past 12.75 m/s even the regret
prediction is too late near the boundary; ``scenarios/paper-two-lane-aggressive.toml`` is
drawn inside the band's speeds. ``--figure`` draws the map.

Run::

    python benchmarks/prediction_band.py                                  # aggressive drivers
    python benchmarks/prediction_band.py --profile pilot-subject          # the Table I driver
    python benchmarks/prediction_band.py --speeds 12 12.5 13 --gaps 6 12 0.25 --figure band.png
    python benchmarks/prediction_band.py --speeds 11.5 12 12.25 12.5 12.75 13 13.5 \\
        --figure docs/figures/prediction_band.png --family 12.0 12.4 6.5 10.5    # the docs' figure
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import mixed_traffic
from mixed_traffic.common.actions import ACCELERATE, HOLD, KEEP, LEFT, action_index
from mixed_traffic.safety import SafetySupervisor
from mixed_traffic.scenarios.profile import load_profile

RUNS = (("regret", ACCELERATE), ("regret", HOLD), ("none", ACCELERATE), ("none", HOLD))


def cell(profile: str, speed: float, gap: float, red_gap: float) -> tuple[bool, list[bool]]:
    """(green changes at the first decision, a collision in each of :data:`RUNS`)."""
    base = mixed_traffic.load_scenario("paper-two-lane")
    green, red = base.mvs
    driver = load_profile(profile).params
    length = base.vehicle.length
    green = dataclasses.replace(green, x=base.ego.x + length + gap, driver=driver)
    red = dataclasses.replace(red, x=green.x + length + red_gap, driver=driver)
    scenario = dataclasses.replace(base, ego=dataclasses.replace(base.ego, speed=speed), mvs=(green, red))
    env = mixed_traffic.ego_env(scenario)
    collided = []
    for prediction, longitudinal in RUNS:
        env.reset(seed=0)
        changes = bool(env.snapshot().mv_lateral_actions[0] == LEFT)
        supervisor = SafetySupervisor.from_scenario(env.scenario, prediction=prediction)
        done = False
        while not done:
            verdict = supervisor.check(action_index(KEEP, longitudinal), env.snapshot())
            _, _, terminated, truncated, info = env.step(verdict.replacement)
            done = terminated or truncated
        collided.append(bool(info["collision"]))
    return changes, collided


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="aggressive", help="the MVs' driver profile (default: aggressive)")
    parser.add_argument("--speeds", type=float, nargs="+", default=[11.5, 12.0, 12.5, 12.75, 13.0, 13.5])
    parser.add_argument("--gaps", type=float, nargs=3, default=[6.0, 12.0, 0.25], metavar=("FROM", "TO", "STEP"))
    parser.add_argument("--red-gap", type=float, default=25.0, help="m, green's rear to red's, bumper to bumper")
    parser.add_argument("--figure", help="write the map as a PNG here")
    parser.add_argument(
        "--family",
        type=float,
        nargs=4,
        metavar=("V0", "V1", "GAP0", "GAP1"),
        help="draw a scenario family's box on the figure: its speeds and gaps",
    )
    args = parser.parse_args(argv)
    if args.family:
        args.family = (args.family[:2], args.family[2:])
    gaps = np.arange(args.gaps[0], args.gaps[1] + 1e-9, args.gaps[2])
    grid = {}
    print(f"{args.profile} drivers; columns: gap [m]; k/C green keeps/changes at once; then regret-accelerate, ")
    print("regret-hold, none-accelerate, none-hold: . no collision, X collision")
    for speed in args.speeds:
        marks = []
        for gap in gaps:
            changes, collided = grid[speed, gap] = cell(args.profile, speed, float(gap), args.red_gap)
            marks.append(("C" if changes else "k") + "".join("X" if c else "." for c in collided))
        print(f"{speed:6.2f} m/s  " + " ".join(f"{gap:.2f}:{m}" for gap, m in zip(gaps, marks, strict=True)))
    if args.figure:
        draw(grid, args)
    return 0


def draw(grid: dict, args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"keeps": "#d5dbdb", "safe": "#abebc6", "none": "#f5b041", "both": "#c0392b"}
    fig, ax = plt.subplots(figsize=(9, 4.2))
    step = args.gaps[2]
    speeds = sorted(set(args.speeds))
    height = 0.8 * min((b - a for a, b in zip(speeds[:-1], speeds[1:], strict=True)), default=0.5)
    for (speed, gap), (changes, collided) in grid.items():
        regret_hit, none_hit = collided[0] or collided[1], collided[2] or collided[3]
        kind = "keeps" if not changes else "both" if regret_hit else "none" if none_hit else "safe"
        ax.add_patch(
            plt.Rectangle((gap - step / 2, speed - height / 2), step, height, color=colours[kind], linewidth=0)
        )
    if args.family:  # the scenario family's box: speeds and gaps it draws
        (v0, v1), (g0, g1) = args.family
        ax.add_patch(plt.Rectangle((g0, v0), g1 - g0, v1 - v0, fill=False, linestyle="--", linewidth=1.5))
        ax.text(g1, v1, " the family", va="bottom", ha="right", fontsize=8)
    labels = {
        "keeps": "green keeps its lane at the start",
        "safe": "green changes; no supervisor collides",
        "none": "green changes; only 'none' collides",
        "both": "green changes; 'regret' collides too",
    }
    for kind, label in labels.items():
        ax.add_patch(plt.Rectangle((0, 0), 0, 0, color=colours[kind], label=label))
    gaps = sorted({gap for _, gap in grid})
    ax.set(
        xlim=(gaps[0] - step, gaps[-1] + step),
        ylim=(speeds[0] - height, speeds[-1] + height),
        xlabel="gap, ego front to green's rear, at the start [m]",
        ylabel="ego approach speed [m/s]",
        title=f"{args.profile} drivers: a supervised ego that proposes to accelerate or hold",
    )
    ax.legend(loc="upper left", fontsize=8, bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(args.figure, dpi=120)
    print(f"figure: {args.figure}")


if __name__ == "__main__":
    raise SystemExit(main())
