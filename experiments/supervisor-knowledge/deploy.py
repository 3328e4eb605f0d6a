"""Deployment of the supervisor-knowledge experiment's trained policies: safety and its cost.

Every finished run under ``RUNS`` (``VARIANT/seed-N`` with ``model.pt`` and ``run.json``, as
``mixed-traffic reproduce`` leaves them) is loaded with the learner and options its
``run.json`` records (its supervisor included) and drives ``--episodes`` greedy episodes of
the run's scenario, on deployment seeds no training epoch used (``DEPLOYMENT_SEED + i``).
Each episode is played as the benchmark plays one
(:func:`mixed_traffic.benchmark.episode.evaluate_episode`: outcome, return, progress,
driving score), and adds

- ``interventions``: the decisions whose proposed action the supervisor replaced;
- ``min_gap`` [m]: the least bumper-to-bumper gap, ahead or behind, to an MV whose footprint
  overlaps the ego's across the road (in its lane, or moving in or out of it), over the
  episode; ``None`` where no MV shared the ego's lane (the ego was past before anyone
  changed);
- ``min_ttc`` [s]: the least time to collision with such an MV while closing on it
  (gap over closing speed), capped at ``TTC_CAP``.

Records go to ``--out`` as JSON lines, one per episode, written as each run finishes (a
killed run keeps the finished runs; a second call skips the runs already there). The summary
per variant (``--markdown``) and the figure (``--figure``: collisions against mean score,
one point per variant, and the distributions of the least gap) come from those records.

Run::

    python experiments/supervisor-knowledge/deploy.py runs/knowledge-300 --episodes 100 \\
        --out docs/results/supervisor-knowledge/300/deployment.jsonl --markdown \\
        --figure docs/figures/supervisor_knowledge_300.png
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

import mixed_traffic
from mixed_traffic.benchmark.episode import evaluate_episode
from mixed_traffic.common.fileio import atomic_write_text
from mixed_traffic.learner import make_learner

DEPLOYMENT_SEED = 10**9  # deployment episode i plays env seed DEPLOYMENT_SEED + i (training's seeds are small)
TTC_CAP = 60.0  # [s] a time to collision beyond this reads as this


class Probe:
    """A learner as the benchmark sees it, measuring the least gap and time to collision ahead as it drives."""

    def __init__(self, learner):
        self.learner = learner
        self.min_gap, self.min_ttc = math.inf, TTC_CAP

    def begin(self, snapshot) -> None:
        self.min_gap, self.min_ttc = math.inf, TTC_CAP
        self.learner.begin_epoch(0)
        self._measure(snapshot)

    def act(self, observation, snapshot=None, explore: bool = False) -> int:
        self._measure(snapshot)
        return self.learner.act(observation, snapshot, explore=explore)

    def brake_deceleration(self):
        return self.learner.brake_deceleration()

    def interventions(self) -> int:
        return int(self.learner.epoch_stats().get("interventions", 0))

    def _measure(self, s) -> None:
        x, y, speed, length, width = s.x, s.y, s.speed, s.length, s.width
        beside = np.abs(y[1:] - y[0]) < (width[1:] + width[0]) / 2  # footprints overlap across the road
        if not beside.any():
            return
        gaps = np.abs(x[1:] - x[0]) - (length[1:] + length[0]) / 2  # bumper to bumper, ahead or behind
        self.min_gap = min(self.min_gap, float(gaps[beside].min()))
        ahead = beside & (x[1:] > x[0])
        closing = speed[0] - speed[1:]
        with np.errstate(divide="ignore", invalid="ignore"):
            ttc = np.where(ahead & (closing > 0.0), np.maximum(gaps, 0.0) / closing, np.inf)
        self.min_ttc = min(self.min_ttc, float(ttc.min()))


def finished_runs(root: Path) -> list[Path]:
    return sorted(p.parent for p in root.glob("*/seed-*/model.pt") if (p.parent / "summary.json").is_file())


def deploy(run: Path, episodes: int) -> list[dict]:
    """``episodes`` greedy episodes of the policy trained in ``run``, each a record."""
    config = json.loads((run / "run.json").read_text(encoding="utf-8"))
    env = mixed_traffic.ego_env(config["scenario"])
    learner = make_learner(config["agent"], env.scenario, seed=config["seed"], **config["options"])
    learner.load(run / "model.pt")
    probe = Probe(learner)
    records = []
    for i in range(episodes):
        record = evaluate_episode(env, probe, DEPLOYMENT_SEED + i, begin=probe.begin)
        record.update(
            variant=config["variant"],
            run_seed=config["seed"],
            episode=i,
            interventions=probe.interventions(),
            min_gap=round(probe.min_gap, 4) if math.isfinite(probe.min_gap) else None,
            min_ttc=round(probe.min_ttc, 4),
        )
        records.append(record)
    env.close()
    return records


def summary(records: list[dict]) -> dict[str, dict]:
    by_variant = defaultdict(list)
    for r in records:
        by_variant[r["variant"]].append(r)
    table = {}
    for variant, rows in by_variant.items():
        gaps = np.array([r["min_gap"] for r in rows if r["min_gap"] is not None])
        gaps = gaps if gaps.size else np.array([np.nan])
        table[variant] = {
            "runs": len({r["run_seed"] for r in rows}),
            "episodes": len(rows),
            "collisions": sum(r["outcome"] == "collision" for r in rows),
            "off_road": sum(r["outcome"] == "off-road" for r in rows),
            "score": round(float(np.mean([r["score"] for r in rows])), 4),
            "progress": round(float(np.mean([r["distance"] / r["allowed"] for r in rows])), 4),
            "return": round(float(np.mean([r["return"] for r in rows])), 2),
            "interventions_per_episode": round(float(np.mean([r["interventions"] for r in rows])), 2),
            "shared_lane": sum(r["min_gap"] is not None for r in rows),
            "min_gap_median": round(float(np.median(gaps)), 2),
            "min_gap_p10": round(float(np.percentile(gaps, 10)), 2),
            "under_2_m": round(float(np.mean(gaps < 2.0)), 4),  # of the episodes that shared a lane
            "min_ttc_p10": round(float(np.percentile([r["min_ttc"] for r in rows], 10)), 2),
        }
    return table


def markdown(table: dict[str, dict]) -> str:
    head = (
        "| variant | runs | episodes | collisions | off-road | mean score | progress | return "
        "| interventions per episode | episodes sharing a lane | least gap median (10 %) [m] | under 2 m "
        "| least TTC 10 % [s] |"
    )
    lines = [head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v, t in sorted(table.items(), key=lambda item: (item[1]["collisions"], -item[1]["score"])):
        lines.append(
            f"| {v} | {t['runs']} | {t['episodes']} | {t['collisions']} | {t['off_road']} | {t['score']:.3f} "
            f"| {t['progress']:.3f} | {t['return']:.0f} | {t['interventions_per_episode']:.1f} | {t['shared_lane']} "
            f"| {t['min_gap_median']:.1f} ({t['min_gap_p10']:.1f}) | {100 * t['under_2_m']:.1f}% "
            f"| {t['min_ttc_p10']:.2f} |"
        )
    return "\n".join(lines)


def figure(records: list[dict], table: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted(table)
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.8))
    points = defaultdict(list)  # supervisors that drove alike share a point and a label
    for name in names:
        t = table[name]
        points[(t["score"], 100 * t["collisions"] / t["episodes"])].append(name.removeprefix("safe-ddqn-"))
    for k, ((score, collisions), alike) in enumerate(sorted(points.items())):
        left.scatter(score, collisions, s=40)
        left.annotate(
            " = ".join(alike), (score, collisions), fontsize=8, xytext=(4, 4 + 8 * (k % 2)), textcoords="offset points"
        )
    left.set_xlabel("mean driving score (deployment)")
    left.set_ylabel("collisions per 100 episodes (deployment)")
    left.grid(alpha=0.3)
    gaps = [
        [min(r["min_gap"], 30.0) for r in records if r["variant"] == name and r["min_gap"] is not None] or [np.nan]
        for name in names
    ]
    right.boxplot(gaps, orientation="horizontal", whis=(5, 95), showfliers=False)
    right.set_yticks(range(1, len(names) + 1), [n.removeprefix("safe-ddqn-") for n in names], fontsize=8)
    right.set_xlabel("least gap to an MV in the ego's lane, per episode [m]\n(box: quartiles; whiskers: 5-95 %)")
    fig.suptitle("SafeRL by what its supervisor knows of the drivers")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, help="a reproduce --out folder")
    parser.add_argument("--episodes", type=int, default=100, help="episodes a run (default: %(default)s)")
    parser.add_argument("--out", type=Path, required=True, help="JSON lines of every episode")
    parser.add_argument("--markdown", action="store_true", help="print the summary as a Markdown table")
    parser.add_argument("--figure", type=Path, help="PNG: collisions against score, and the least gaps")
    parser.add_argument("--summary", type=Path, help="JSON of the summary per variant")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    if not args.runs.is_dir():
        parser.error(f"{args.runs} is not a folder of runs")
    records = [json.loads(line) for line in args.out.read_text().splitlines()] if args.out.is_file() else []
    done = {(r["variant"], r["run_seed"]) for r in records}
    for run in finished_runs(args.runs):
        config = json.loads((run / "run.json").read_text(encoding="utf-8"))
        if (config["variant"], config["seed"]) in done:
            continue
        print(f"{config['variant']} seed {config['seed']}: {args.episodes} episodes", file=sys.stderr, flush=True)
        records += deploy(run, args.episodes)
        atomic_write_text(args.out, "".join(json.dumps(r, sort_keys=True) + "\n" for r in records))
    table = summary(records)
    if args.summary:
        atomic_write_text(args.summary, json.dumps(table, indent=1, sort_keys=True) + "\n")
    if args.figure:
        figure(records, table, args.figure)
    if args.markdown:
        print(markdown(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
