"""Decision data and fitting: reader speed, fit time and parameter recovery.

* **Reader**: ``read_decisions`` on a CSV of 1e6 rows (bar: under 5 s).
* **Fit time**: ``mixed_traffic.regret.fit`` on 2,000 decisions with its defaults
  (6 starts, then 5-fold cross-validation from 3 of them: 21 optimiser runs), on one core
  (bar: under 30 s).
* **Recovery**: 2,000 decisions of the Table I driver with logistic noise
  (``P(C) = sigmoid(k e_ck)``, ``k = 2`` by default), fitted; on a fresh held-out set of
  decisions from the same source, the fitted parameters' accuracy next to the true
  parameters' (bar: within 2 points), and the largest gap between the fitted and the true
  decision boundary ``d*(v_f)`` over ``drivers plot``'s default range (``v_s = v_c = 5.56``,
  ``v_b = 12.5``, ``v_f`` from 5.56 to 16.67 m/s; bar: under 1 m). Two sources:
  ``sample`` (situations drawn from the paper scenario's ranges) and ``env`` (episodes of
  the parallel env with varied starts, as ``drivers simulate`` plays them), over several seeds.

Run::

    python benchmarks/fit.py                      # everything, a few minutes
    python benchmarks/fit.py --seeds 3 --sources sample --json fit.json
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from mixed_traffic.drivers.data import DecisionData, read_decisions, write_decisions
from mixed_traffic.regret import RegretParams, decision_boundary, fit, net_advantage
from mixed_traffic.tools.decisions import sample_decisions, simulate_decisions

TRUE = RegretParams()
V_F = np.linspace(5.56, 16.67, 400)  # [m/s]


def reader_seconds(rows: int) -> float:
    rng = np.random.default_rng(0)
    d = rng.uniform(0, 60, rows)
    d[::10] = np.inf
    data = DecisionData(
        np.full(rows, 5.56),
        rng.uniform(4, 7, rows),
        rng.uniform(5, 17, rows),
        np.full(rows, 12.5),
        d,
        rng.random(rows) < 0.5,
    )
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "big.csv"
        write_decisions(data, path)
        start = time.perf_counter()
        back = read_decisions(path)
        seconds = time.perf_counter() - start
    assert len(back) == rows
    return seconds


def decisions(source: str, n: int, noise: float, seed: int) -> DecisionData:
    if source == "sample":
        return sample_decisions(TRUE, n=n, noise=noise, seed=seed)
    parts, episodes, offset = [], 0, seed * 100_000
    while sum(len(p) for p in parts) < n:  # about two decisions an episode
        batch = max(50, (n - sum(len(p) for p in parts)) // 2)
        parts.append(simulate_decisions(TRUE, episodes=batch, noise=noise, seed=offset + episodes).data())
        episodes += batch
    return DecisionData.concatenate(parts).subset(slice(0, n))


def accuracy(params: RegretParams, data: DecisionData) -> float:
    return float(np.mean((np.asarray(net_advantage(*data.situations, params)) > 0) == data.changed))


def recovery(source: str, seed: int, noise: float, n: int, folds: int) -> dict:
    train = decisions(source, n, noise, 2 * seed)
    heldout = decisions(source, 2 * n, noise, 2 * seed + 1)
    start = time.perf_counter()
    result = fit(train, folds=folds)
    seconds = time.perf_counter() - start
    gap = np.abs(
        decision_boundary(result.params, 5.56, 5.56, V_F, 12.5) - decision_boundary(TRUE, 5.56, 5.56, V_F, 12.5)
    )
    return {
        "source": source,
        "seed": seed,
        "fit_s": round(seconds, 2),
        "true_heldout_accuracy": accuracy(TRUE, heldout),
        "fitted_heldout_accuracy": accuracy(result.params, heldout),
        "cv_accuracy": result.heldout_accuracy,
        "boundary_max_error_m": float(gap.max()),
        "boundary_worst_v_f": float(V_F[gap.argmax()]),
        "k": result.k,
        "identified": [name for name, i in result.identification.items() if i.identified],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1_000_000, help="rows of the reader benchmark")
    parser.add_argument("--n", type=int, default=2000, help="decisions to fit")
    parser.add_argument("--noise", type=float, default=2.0, help="k of the simulated decisions")
    parser.add_argument("--seeds", type=int, default=5, help="recovery runs per source")
    parser.add_argument("--sources", nargs="+", default=["sample", "env"], choices=["sample", "env"])
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    figures = {"reader_s": reader_seconds(args.rows), "rows": args.rows, "recovery": []}
    print(f"read {args.rows} rows in {figures['reader_s']:.2f} s (bar 5 s)")
    print(
        f"{'source':<8}{'seed':>5}{'fit s':>8}{'true acc':>10}{'fit acc':>9}{'gap pts':>9}{'cv acc':>8}{'d* err m':>10}"
    )
    for source in args.sources:
        for seed in range(args.seeds):
            r = recovery(source, seed, args.noise, args.n, folds=5)
            figures["recovery"].append(r)
            points = 100 * (r["true_heldout_accuracy"] - r["fitted_heldout_accuracy"])
            print(
                f"{source:<8}{seed:>5}{r['fit_s']:>8.1f}{r['true_heldout_accuracy']:>10.2%}"
                f"{r['fitted_heldout_accuracy']:>9.2%}{points:>9.2f}{r['cv_accuracy']:>8.2%}"
                f"{r['boundary_max_error_m']:>10.2f}"
            )
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")


if __name__ == "__main__":
    main()
