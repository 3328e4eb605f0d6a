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
the distance it drove, giving lane changes per vehicle-km for the scenario. Also counted:

- **reversals**: a change back into the lane the MV left at its previous change, within
  ``REVERSAL_WINDOW`` (5 s) of that change, centre crossing to centre crossing (the
  JSON also gives the share within 15 s);
- **MV-MV crashes** per 100 episodes, from the env's rich infos
  (``info["ego"]["mv_crashes"]``, see ``mixed_traffic/env/crashes.py``);
- on a road with a lane that ends, **merges**: every MV seen in an ending lane must leave
  it; a merge fails when the MV is still in that lane at its last decision on the road
  (stuck at the end, or the episode over first), or comes back into an ending lane after
  it left one.

``--suite VERSION`` plays a benchmark suite's own copies of the scenarios as well
(labelled ``VERSION/NAME``), so the figure shows, say, suite v3's MVs beside the built-in
scenarios'.

The figure (``--figure``, default ``docs/figures/realism.png``) sets these beside what
the traffic literature reports for motorways; the references, and where each comes
from, are in ``REFERENCES`` and on the docs page ``docs/drivers.md``. ``--json`` writes
the figures (rewritten atomically after every scenario, so a killed run keeps what it
measured). Needs matplotlib (the ``plot`` extra).

Run::

    python benchmarks/realism.py                       # 5 episodes a scenario, about a minute
    python benchmarks/realism.py --episodes 20 --json realism.json --markdown
    python benchmarks/realism.py --scenario dense-highway --figure /tmp/dense.png
    python benchmarks/realism.py --episodes 200 --suite v3 --json realism.json --markdown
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
from mixed_traffic.benchmark.suite import SuiteError, get_suite
from mixed_traffic.common.fileio import atomic_write_text
from mixed_traffic.drivers.observation import MVObs
from mixed_traffic.drivers.regret_driver import observed_range
from mixed_traffic.env.neighbours import find_neighbours, lane_end_obstacles
from mixed_traffic.learner import make_learner
from mixed_traffic.scenarios import builtin_names

MOVING = 1.0  # [m/s] below this a time gap says nothing (it grows without bound at a standstill)
REVERSAL_WINDOW = 5.0  # [s] a change back into the lane left within this long counts as a reversal
LONG_REVERSAL_WINDOW = 15.0  # [s] the same, more widely: a rule that only delays the way back shows here
HIGHD_FACTOR = 3.0  # the lane-change rate the MVs should keep under, in multiples of highD's
REVERSAL_TARGET = 0.05  # the share of changes reversed within REVERSAL_WINDOW the MVs should keep under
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
    """One episode: the MVs' speeds and time gaps at every decision, their lane changes, km, crashes and merges.

    ``env``: a parallel env with ``infos="full"`` (its MV-MV crashes) and ``roster="on_road"``.
    """
    observations, _ = env.reset(seed=seed)
    s = env.scenario
    period, seen = s.decision_period, observed_range(s.mv_sensing_range)
    ending = [end < math.inf for end in s.road.lane_end_xs]  # lanes that end
    speeds, gaps = [], []
    ends = lane_end_obstacles(s.road)  # found as leaders with indices from n on, as the MVs read them
    lanes: dict[str, int] = {}
    last_change: dict[str, tuple[float, int]] = {}  # name -> (time, the lane it left)
    changes, metres, reversals = defaultdict(int), defaultdict(float), []  # reversals: seconds since the last change
    must_merge, merged, returned = set(), set(), set()
    crashes, now = 0, 0.0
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
                if name in last_change and last_change[name][1] == lane:
                    reversals.append(now - last_change[name][0])
                last_change[name] = (now, lanes[name])
                if ending[lanes[name]] and not ending[lane]:
                    merged.add(name)
                if ending[lane] and name in merged:
                    returned.add(name)
            if ending[lane]:
                must_merge.add(name)
            lanes[name] = lane
            gap = float(view[MVObs.LEADER_GAP])
            if gap < seen and speed > MOVING and 0 <= leaders[i][lane] < n:  # a vehicle ahead, not a lane's end
                gaps.append(gap / speed)
        ego = learner.act(observations["ego"], snap)
        observations, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=ego))
        crashes += len(infos["ego"]["mv_crashes"])
        now += period
    stuck = {name for name in must_merge if ending[lanes[name]]}  # in an ending lane at its last decision
    return {
        "speeds": speeds,
        "time_gaps": gaps,
        "lane_changes": sum(changes.values()),
        "reversal_seconds": reversals,
        "km": sum(metres.values()) / 1e3,
        "mv_crashes": crashes,
        "must_merge": len(must_merge),
        "merges_failed": len(stuck | returned),
    }


def measure(name: str, episodes: int, label: str | None = None) -> dict:
    env = mixed_traffic.parallel_env(name, infos="full", roster="on_road")
    learner = make_learner("rule-based", env.template)
    start = time.perf_counter()
    speeds, gaps, lane_changes, km, rates, reversals = [], [], 0, 0.0, [], []
    crashes, must_merge, failed = 0, 0, 0
    for seed in range(episodes):
        played = play(env, learner, seed)
        speeds += played["speeds"]
        gaps += played["time_gaps"]
        lane_changes += played["lane_changes"]
        reversals += played["reversal_seconds"]
        km += played["km"]
        crashes += played["mv_crashes"]
        must_merge += played["must_merge"]
        failed += played["merges_failed"]
        if played["km"] > 0:
            rates.append(played["lane_changes"] / played["km"])
    env.close()
    within = sum(r <= REVERSAL_WINDOW for r in reversals)
    within_long = sum(r <= LONG_REVERSAL_WINDOW for r in reversals)
    return {
        "scenario": label or name,
        "episodes": episodes,
        "lanes": env.template.road.n_lanes,
        "speed_limit_m_s": env.template.speed_limit,
        "vehicle_km": round(km, 3),
        "lane_changes": lane_changes,
        "lane_changes_per_vehicle_km": round(lane_changes / km, 4) if km > 0 else None,
        "lane_changes_per_vehicle_km_by_episode": [round(rate, 4) for rate in rates],
        "reversed_within_5s": within,
        "share_reversed_within_5s": round(within / lane_changes, 4) if lane_changes else None,
        "share_reversed_within_15s": round(within_long / lane_changes, 4) if lane_changes else None,
        "mv_crashes": crashes,
        "mv_crashes_per_100_episodes": round(100.0 * crashes / episodes, 2),
        "must_merge": must_merge,
        "merges_failed": failed,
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
    """Four panels: time gaps and speeds per scenario (box: quartiles, whiskers: 5-95 %), lane changes, reversals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["scenario"] for r in results]
    rows = range(len(names))
    figure, (gaps, speeds, changes, back) = plt.subplots(1, 4, figsize=(18, 0.55 * len(names) + 2.6), sharey=True)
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
    changes.axvline(HIGHD_FACTOR * highd, color="tab:orange", ls=":", label=f"{HIGHD_FACTOR:g}x highD")
    changes.set_xlabel("MV lane changes per vehicle-km (all episodes)")
    changes.set_xlim(0, max(rate + [HIGHD_FACTOR * highd]) * 1.15)
    share = [100.0 * (r["share_reversed_within_5s"] or 0.0) for r in results]
    back.barh(list(rows), share, color="tab:blue", height=0.6)
    for k, (value, r) in enumerate(zip(share, results, strict=True)):
        label = f"{value:.1f} % of {r['lane_changes']}"
        if r["must_merge"]:
            label += f"; merges failed {r['merges_failed']} of {r['must_merge']}"
        back.annotate(label, (value, k), xytext=(3, 0), textcoords="offset points", va="center", fontsize=8)
    back.axvline(100.0 * REVERSAL_TARGET, color="tab:red", ls="--", label=f"{100 * REVERSAL_TARGET:g} %")
    back.set_xlabel(f"MV lane changes reversed within {REVERSAL_WINDOW:g} s [%]")
    back.set_xlim(0, max(share + [100.0 * REVERSAL_TARGET]) * 1.6)
    for ax in (gaps, speeds, changes, back):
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


HEADER = (
    f"{'scenario':<28} {'eps':>4} {'veh-km':>8} {'LCs':>5} {'LC/km':>7} {'back5s':>7} {'MV-MV':>6}"
    f" {'merge fails':>11} {'gap p50':>7} {'p5':>5} {'<1 s':>6} {'v p50':>6} {'s':>6}"
)


def row(r: dict) -> str:
    gap, speed = r["time_gap_s"] or {}, r["speed_m_s"] or {}
    rate, back = r["lane_changes_per_vehicle_km"], r["share_reversed_within_5s"]
    merges = f"{r['merges_failed']}/{r['must_merge']}" if r["must_merge"] else "-"
    return (
        f"{r['scenario']:<28} {r['episodes']:>4} {r['vehicle_km']:>8.1f} {r['lane_changes']:>5}"
        f" {(rate if rate is not None else math.nan):>7.3f} {f'{back:.1%}' if back is not None else '-':>7}"
        f" {r['mv_crashes']:>6} {merges:>11} {gap.get('p50', math.nan):>7.2f}"
        f" {gap.get('p5', math.nan):>5.2f} {r['share_time_gap_below_1s'] or 0.0:>6.1%}"
        f" {speed.get('p50', math.nan):>6.1f} {r['seconds']:>6.1f}"
    )


def markdown(results: list[dict]) -> str:
    """The summary as the Markdown table of docs/drivers.md."""
    lines = [
        "| scenario | episodes | vehicle-km | lane changes per vehicle-km | reversed within 5 s (15 s) |"
        " MV-MV crashes per 100 episodes | merges failed | time gap median (5 %) [s] | under 1 s |"
        " speed median (5-95 %) [m/s] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        gap, speed, rate = r["time_gap_s"], r["speed_m_s"], r["lane_changes_per_vehicle_km"]
        gaps = f"{gap['p50']:.2f} ({gap['p5']:.2f})" if gap else "-"
        share = f"{r['share_time_gap_below_1s']:.1%}" if gap else "-"
        speeds = f"{speed['p50']:.1f} ({speed['p5']:.1f}-{speed['p95']:.1f})" if speed else "-"
        rate = f"{rate:.2f}" if rate is not None else "-"
        back = r["share_reversed_within_5s"]
        back = f"{back:.1%} ({r['share_reversed_within_15s']:.1%})" if back is not None else "-"
        merges = f"{r['merges_failed']} of {r['must_merge']}" if r["must_merge"] else "-"
        crashes = f"{r['mv_crashes_per_100_episodes']:g}"
        counts = (r["scenario"], r["episodes"], f"{r['vehicle_km']:.1f}", rate, back, crashes, merges)
        cells = (*counts, gaps, share, speeds)
        lines.append("| " + " | ".join(map(str, cells)) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes a scenario (default: %(default)s)")
    parser.add_argument("--scenario", action="append", help="a built-in scenario name or a path (repeatable)")
    parser.add_argument("--suite", action="append", help="also play this suite's own scenario files (repeatable)")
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
    plays = [(name, None) for name in args.scenario or builtin_names()]
    for version in args.suite or []:
        try:
            suite = get_suite(version)
        except SuiteError as error:
            print(f"--suite: {error}", file=sys.stderr)
            return 2
        plays += [(suite.source(name), f"{version}/{name}") for name in suite.names]
    print(HEADER)
    results = []
    for name, label in plays:
        try:
            result = measure(name, args.episodes, label)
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
