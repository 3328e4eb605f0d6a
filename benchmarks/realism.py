"""How the modelled humans drive: MV time gaps, speeds and lane changes per vehicle-km.

Every built-in scenario plays ``--episodes`` episodes (seeds 0, 1, ...) with the
rule-based ego (``agents/rule_based.py``, a considerate driver), and at every decision
step each MV on the road gives

- its speed [m/s];
- its time gap [s] when it follows someone: the bumper-to-bumper gap to its leader in
  its own lane, as its driver reads it (``MVObs.LEADER_GAP``), over its own speed; only
  where the leader is a vehicle within the MVs' sensing range and the MV moves faster
  than 1 m/s (a lane's end, which an MV also reads as a leader, is left out);

and each MV's lane changes (its centre crossing into another lane) are counted against
the distance it drove, giving lane changes per vehicle-km for the scenario.

The figure (``--figure``, default ``docs/figures/realism.png``) sets these beside what
the traffic literature reports for motorways; the references, and where each comes
from, are in ``REFERENCES`` and on the docs page ``docs/drivers.md``. ``--json`` writes
the figures (rewritten atomically after every scenario, so a killed run keeps what it
measured). Needs matplotlib (the ``plot`` extra).

Run::

    python benchmarks/realism.py                       # 5 episodes a scenario, about a minute
    python benchmarks/realism.py --episodes 20 --json realism.json --markdown
    python benchmarks/realism.py --scenario dense-highway --figure /tmp/dense.png
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

import mixed_traffic
from mixed_traffic.common.fileio import atomic_write_text
from mixed_traffic.drivers.observation import MVObs
from mixed_traffic.drivers.regret_driver import observed_range
from mixed_traffic.env.neighbours import find_neighbours, lane_end_obstacles
from mixed_traffic.learner import make_learner
from mixed_traffic.scenarios import builtin_names

MOVING = 1.0  # [m/s] below this a time gap says nothing (it grows without bound at a standstill)
FIGURE = Path(__file__).resolve().parent.parent / "docs" / "figures" / "realism.png"

# What the literature reports for motorways, drawn on the figure (docs/drivers.md cites each in full).
REFERENCES = {
    # highD (Krajewski et al., 2018, ITSC, abstract): 5,600 complete lane changes in 45,000 km driven.
    "lane_changes_per_vehicle_km": 5600 / 45000,
    # Highway Capacity Manual (TRB, 2010), Ch. 11: a basic freeway lane carries at most 2,400
    # passenger cars an hour at a free-flow speed of 70 mi/h or more, 1.5 s a car (front to front).
    "capacity_headway_s": 3600 / 2400,
    # The IDM's highway time gap (Treiber, Hennecke and Helbing, 2000, Phys. Rev. E 62, 1805, Table I),
    # the model Treiber & Kesting (2013, Traffic Flow Dynamics, Ch. 11) build on.
    "idm_time_gap_s": 1.6,
    # Vogel (2003, Accident Analysis and Prevention 35, 427-433, Sec. 1): US driver training holds
    # a headway under 2 s unsafe.
    "two_second_rule_s": 2.0,
}


def play(env, learner, seed: int) -> dict:
    """One episode: the MVs' speeds and time gaps at every decision, their lane changes and km."""
    observations, _ = env.reset(seed=seed)
    s = env.scenario
    period, seen = s.decision_period, observed_range(s.mv_sensing_range)
    speeds, gaps = [], []
    ends = lane_end_obstacles(s.road)  # found as leaders with indices from n on, as the MVs read them
    lanes: dict[str, int] = {}
    changes, metres = defaultdict(int), defaultdict(float)
    while env.agents:
        snap = env.snapshot()
        views = snap.mv_observations  # (n - 1, MV_OBS_SIZE)
        leaders = find_neighbours(snap.x, snap.y, snap.length, snap.width, snap.road, ends).front
        n = len(snap.names)
        for i, name in enumerate(snap.names[1:], start=1):
            view, speed = views[i - 1], float(snap.speed[i])
            lane = int(view[MVObs.LANE])
            speeds.append(speed)
            metres[name] += max(speed, 0.0) * period
            if name in lanes and lanes[name] != lane:
                changes[name] += 1
            lanes[name] = lane
            gap = float(view[MVObs.LEADER_GAP])
            if gap < seen and speed > MOVING and 0 <= leaders[i][lane] < n:  # a vehicle ahead, not a lane's end
                gaps.append(gap / speed)
        ego = learner.act(observations["ego"], snap)
        observations, *_ = env.step(env.with_mv_actions(observations, ego=ego))
    return {
        "speeds": speeds,
        "time_gaps": gaps,
        "lane_changes": sum(changes.values()),
        "km": sum(metres.values()) / 1e3,
    }


def measure(name: str, episodes: int) -> dict:
    env = mixed_traffic.parallel_env(name, infos="ego", roster="on_road")
    learner = make_learner("rule-based", env.template)
    start = time.perf_counter()
    speeds, gaps, lane_changes, km, rates = [], [], 0, 0.0, []
    for seed in range(episodes):
        played = play(env, learner, seed)
        speeds += played["speeds"]
        gaps += played["time_gaps"]
        lane_changes += played["lane_changes"]
        km += played["km"]
        if played["km"] > 0:
            rates.append(played["lane_changes"] / played["km"])
    env.close()
    return {
        "scenario": name,
        "episodes": episodes,
        "speed_limit_m_s": env.template.speed_limit,
        "vehicle_km": round(km, 3),
        "lane_changes": lane_changes,
        "lane_changes_per_vehicle_km": round(lane_changes / km, 4) if km > 0 else None,
        "lane_changes_per_vehicle_km_by_episode": [round(rate, 4) for rate in rates],
        "speed_m_s": quantiles(speeds),
        "time_gap_s": quantiles(gaps),
        "share_time_gap_below_1s": round(float(np.mean(np.asarray(gaps) < 1.0)), 4) if gaps else None,
        "seconds": round(time.perf_counter() - start, 1),
        "samples": {"speeds": speeds, "time_gaps": gaps},
    }


def quantiles(values: list[float]) -> dict | None:
    """Count, mean and the 5/25/50/75/95 % points of ``values``, rounded for the table."""
    if not values:
        return None
    q = np.percentile(values, [5, 25, 50, 75, 95])
    return {"n": len(values), "mean": round(float(np.mean(values)), 3)} | {
        f"p{p}": round(float(v), 3) for p, v in zip((5, 25, 50, 75, 95), q, strict=True)
    }


def plot(results: list[dict], path: Path) -> None:
    """Three panels: time gaps and speeds per scenario (box: quartiles, whiskers: 5-95 %), lane changes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["scenario"] for r in results]
    rows = range(len(names))
    figure, (gaps, speeds, changes) = plt.subplots(1, 3, figsize=(14, 0.55 * len(names) + 2.6), sharey=True)
    sideways = {"orientation": "horizontal"} if _version(matplotlib.__version__) >= (3, 10) else {"vert": False}
    box = sideways | {"whis": (5, 95), "showfliers": False, "widths": 0.6}
    gaps.boxplot([r["samples"]["time_gaps"] or [math.nan] for r in results], positions=list(rows), **box)
    gaps.axvline(REFERENCES["idm_time_gap_s"], color="tab:green", ls="--", label="IDM's motorway time gap, 1.6 s")
    gaps.axvline(REFERENCES["capacity_headway_s"], color="tab:red", ls=":", label="HCM capacity: 1.5 s a car")
    gaps.axvline(REFERENCES["two_second_rule_s"], color="tab:purple", ls="-.", label="the 2 s rule")
    gaps.set_xlim(0, 6)
    gaps.set_xlabel("MV time gap to its leader [s]")
    speeds.boxplot([r["samples"]["speeds"] for r in results], positions=list(rows), **box)
    limits = [r["speed_limit_m_s"] for r in results]
    speeds.scatter(limits, list(rows), marker="|", s=300, color="tab:red", label="the scenario's speed limit")
    speeds.set_xlabel("MV speed [m/s]")
    rate = [r["lane_changes_per_vehicle_km"] or 0.0 for r in results]
    # No spread by episode: an episode that ends early (the ego's crash) drove a few hundred
    # metres, and one lane change there reads as several per km; the JSON keeps each episode's.
    changes.barh(list(rows), rate, color="tab:blue", height=0.6)
    for k, value in enumerate(rate):
        changes.annotate(f"{value:.2f}", (value, k), xytext=(3, 0), textcoords="offset points", va="center", fontsize=8)
    highd = REFERENCES["lane_changes_per_vehicle_km"]
    changes.axvline(highd, color="tab:red", ls="--", label=f"highD, {highd:.2f} per vehicle-km")
    changes.set_xlabel("MV lane changes per vehicle-km (all episodes)")
    changes.set_xlim(0, max(rate + [highd]) * 1.15)
    for ax in (gaps, speeds, changes):
        ax.grid(axis="x", alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=8, ncol=3, frameon=False)
    gaps.set_yticks(list(rows), names)
    gaps.invert_yaxis()
    episodes = sorted({r["episodes"] for r in results})
    counts = "/".join(map(str, episodes))
    figure.suptitle(f"Modelled human drivers with the rule-based ego, episodes a scenario: {counts}")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    figure.savefig(tmp, dpi=110, format="png")
    tmp.replace(path)  # atomic: a reader never sees half a figure
    plt.close(figure)


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in text.split(".")[:2] if part.isdigit())


def row(r: dict) -> str:
    gap, speed = r["time_gap_s"] or {}, r["speed_m_s"] or {}
    rate = r["lane_changes_per_vehicle_km"]
    return (
        f"{r['scenario']:<26} {r['episodes']:>4} {r['vehicle_km']:>8.1f} {r['lane_changes']:>5}"
        f" {(rate if rate is not None else math.nan):>8.3f} {gap.get('p50', math.nan):>7.2f}"
        f" {gap.get('p5', math.nan):>6.2f} {r['share_time_gap_below_1s'] or 0.0:>6.1%}"
        f" {speed.get('p50', math.nan):>7.1f} {r['seconds']:>6.1f}"
    )


def markdown(results: list[dict]) -> str:
    """The summary as the Markdown table of docs/drivers.md."""
    lines = [
        "| scenario | episodes | vehicle-km | lane changes per vehicle-km | time gap median (5 %) [s] | under 1 s |"
        " speed median (5-95 %) [m/s] |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        gap, speed, rate = r["time_gap_s"], r["speed_m_s"], r["lane_changes_per_vehicle_km"]
        gaps = f"{gap['p50']:.2f} ({gap['p5']:.2f})" if gap else "-"
        share = f"{r['share_time_gap_below_1s']:.1%}" if gap else "-"
        speeds = f"{speed['p50']:.1f} ({speed['p5']:.1f}-{speed['p95']:.1f})" if speed else "-"
        rate = f"{rate:.2f}" if rate is not None else "-"
        cells = (r["scenario"], r["episodes"], f"{r['vehicle_km']:.1f}", rate, gaps, share, speeds)
        lines.append("| " + " | ".join(map(str, cells)) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes a scenario (default: %(default)s)")
    parser.add_argument("--scenario", action="append", help="a built-in scenario name or a path (repeatable)")
    parser.add_argument("--figure", default=str(FIGURE), help="PNG to write (default: docs/figures/realism.png)")
    parser.add_argument("--json", help="write the figures here (without the samples)")
    parser.add_argument("--markdown", action="store_true", help="print the summary as a Markdown table at the end")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        print(f"--episodes must be at least 1, got {args.episodes}", file=sys.stderr)
        return 2
    if not args.figure.lower().endswith(".png"):
        print(f"--figure must end in .png, got {args.figure!r}", file=sys.stderr)
        return 2
    names = args.scenario or builtin_names()
    print(
        f"{'scenario':<26} {'eps':>4} {'veh-km':>8} {'LCs':>5} {'LC/km':>8} {'gap p50':>7} {'p5':>6} {'<1 s':>6}"
        f" {'v p50':>7} {'s':>6}"
    )
    results = []
    for name in names:
        try:
            result = measure(name, args.episodes)
        except (mixed_traffic.ScenarioError, FileNotFoundError) as error:
            print(f"scenario {name!r}: {error}", file=sys.stderr)
            return 2
        results.append(result)
        print(row(result), flush=True)
        if args.json:
            summary = [{k: v for k, v in r.items() if k != "samples"} for r in results]
            atomic_write_text(args.json, json.dumps({"references": REFERENCES, "scenarios": summary}, indent=2))
    plot(results, Path(args.figure))
    print(f"figure written to {args.figure}")
    if args.markdown:
        print(markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
