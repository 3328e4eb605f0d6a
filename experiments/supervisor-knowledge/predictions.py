"""How the supervisors' driver models predict the family's MVs: their agreement, and how often they are right.

An ego that mostly accelerates in its lane (70 % of decisions; otherwise one of the three
lane-keeping actions at random) drives ``--episodes`` episodes of ``family.toml`` on the
deployment seeds of ``deploy.py``. At every decision each supervisor's regret prediction
(:meth:`mixed_traffic.safety.SafetySupervisor.predict_mv_lateral_speeds`) is taken for every MV
that is not already moving sideways, with each driver model: Table I, the model fitted to
the family's own population and the one fitted to another population. The MVs' actual
choices at that decision (the ego env's snapshot carries them: ``mv_lateral_actions``) say
which predicted starts were right.

Run::

    python experiments/supervisor-knowledge/predictions.py --episodes 60
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import mixed_traffic
from mixed_traffic.common.actions import KEEP, action_index, split
from mixed_traffic.safety import CHANGING_SPEED, SafetySupervisor

HERE = Path(__file__).resolve().parent
MODELS = {
    "table-i": "table-i",
    "fitted": str(HERE / "profiles" / "fitted-population.toml"),
    "misfit": str(HERE / "profiles" / "fitted-other.toml"),
}
DEPLOYMENT_SEED = 10**9  # as deploy.py
KEEP_LANE = [a for a in range(9) if split(a)[0] == KEEP]  # the three actions that keep the lane


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=60, help="episodes (default: %(default)s)")
    parser.add_argument("--json", type=Path, help="write the counts here")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    env = mixed_traffic.ego_env(str(HERE / "family.toml"))
    supervisors = {name: SafetySupervisor.from_scenario(env.scenario, driver_model=m) for name, m in MODELS.items()}
    rng = np.random.default_rng(0)
    accelerate = action_index(KEEP, 2)
    counts = {"decisions": 0, "decisions_where_the_models_differ": 0, "starts": 0}
    counts |= {f"{name}_{what}": 0 for name in MODELS for what in ("predicted_starts", "right")}
    for episode in range(args.episodes):
        env.reset(seed=DEPLOYMENT_SEED + episode)
        done = False
        while not done:
            snapshot = env.snapshot()
            still = np.abs(snapshot.lateral_speed[1:]) <= CHANGING_SPEED  # not yet moving sideways
            starts = still & (np.asarray(snapshot.mv_lateral_actions) != KEEP)
            predicted = {n: still & (s.predict_mv_lateral_speeds(snapshot) != 0.0) for n, s in supervisors.items()}
            counts["decisions"] += 1
            counts["starts"] += int(starts.sum())
            first = next(iter(predicted.values()))
            counts["decisions_where_the_models_differ"] += any(not np.array_equal(first, p) for p in predicted.values())
            for name, p in predicted.items():
                counts[f"{name}_predicted_starts"] += int(p.sum())
                counts[f"{name}_right"] += int((p & starts).sum())
            action = accelerate if rng.random() < 0.7 else int(rng.choice(KEEP_LANE))
            _, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    env.close()
    print(json.dumps(counts, indent=1))
    if args.json:
        args.json.write_text(json.dumps(counts, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
