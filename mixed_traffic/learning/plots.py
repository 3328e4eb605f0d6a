"""The paper's figures from run folders: training return per epoch (Fig. 5) and greedy
evaluation return every ``eval_every`` epochs (Fig. 6), one line per agent, the spread over
seeds shaded (min to max), the mean drawn.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from pathlib import Path

import numpy as np

from mixed_traffic.common.fileio import atomic_write
from mixed_traffic.learning.training import read_jsonl

COLOURS = {"safe-ddqn": "tab:blue", "ddqn": "tab:red"}
LABELS = {"safe-ddqn": "SafeRL (safe-ddqn)", "ddqn": "ConvRL (ddqn)"}
SMOOTHING = 20  # epochs in the moving average of Fig. 5


def find_runs(folders) -> dict[str, list[Path]]:
    """Run folders (holding run.json and epochs.jsonl) under ``folders``, by variant (a
    configuration of ``mixed-traffic reproduce``) or, for runs without one, by agent."""
    runs = defaultdict(list)
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder} is not a folder")
        for run_json in sorted([folder / "run.json"] + list(folder.rglob("*/run.json"))):
            if run_json.is_file() and (run_json.parent / "epochs.jsonl").is_file():
                run = json.loads(run_json.read_text())
                runs[run.get("variant") or run["agent"]].append(run_json.parent)
    if not runs:
        raise FileNotFoundError(f"no run folders (run.json + epochs.jsonl) under {', '.join(map(str, folders))}")
    return dict(runs)


def training_curves(run_folders: list[Path]) -> np.ndarray:
    """(seeds, epochs) training returns, cut to the shortest run."""
    curves = [[r["return"] for r in read_jsonl(f / "epochs.jsonl")] for f in run_folders]
    n = min(len(c) for c in curves)
    return np.array([c[:n] for c in curves], dtype=float)


def eval_curves(run_folders: list[Path]) -> tuple[np.ndarray, np.ndarray]:
    """(epochs,), (seeds, evaluations): mean greedy return at each evaluation."""
    per_run = []
    for folder in run_folders:
        path = folder / "evals.jsonl"
        by_epoch = defaultdict(list)
        for record in read_jsonl(path) if path.is_file() else []:
            by_epoch[record["epoch"] + 1].append(record["return"])
        per_run.append({epoch: float(np.mean(v)) for epoch, v in by_epoch.items()})
    common = sorted(set.intersection(*(set(r) for r in per_run))) if per_run else []
    return np.array(common), np.array([[r[e] for e in common] for r in per_run], dtype=float)


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    if values.shape[-1] < window:
        return values
    kernel = np.ones(window) / window
    return np.array([np.convolve(row, kernel, mode="valid") for row in np.atleast_2d(values)])


def plot_runs(folders, out_dir: str | os.PathLike) -> list[Path]:
    """Write ``fig5_training_return.png`` and ``fig6_eval_return.png`` into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = find_runs(folders)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []

    fig, ax = plt.subplots(figsize=(7, 4))
    for agent, run_folders in sorted(runs.items()):
        curves = moving_average(training_curves(run_folders), SMOOTHING)
        epochs = np.arange(curves.shape[1]) + min(SMOOTHING, training_curves(run_folders).shape[1])
        _band(ax, epochs, curves, agent, len(run_folders))
    ax.set(
        xlabel="training epoch",
        ylabel=f"return ({SMOOTHING}-epoch moving average)",
        title="Training return per epoch (paper Fig. 5)",
    )
    ax.legend()
    ax.grid(alpha=0.3)
    written.append(_save(fig, out_dir / "fig5_training_return.png"))

    fig, ax = plt.subplots(figsize=(7, 4))
    for agent, run_folders in sorted(runs.items()):
        epochs, curves = eval_curves(run_folders)
        if len(epochs):
            _band(ax, epochs, curves, agent, len(run_folders), marker="o")
    ax.set(
        xlabel="training epoch",
        ylabel="greedy evaluation return",
        title="Evaluation return during training (paper Fig. 6)",
    )
    ax.legend()
    ax.grid(alpha=0.3)
    written.append(_save(fig, out_dir / "fig6_eval_return.png"))
    plt.close("all")
    return written


def plot_ablation(table: dict, out_dir: str | os.PathLike) -> Path:
    """Write ``ablation.png`` into ``out_dir``: per variant of an ablation table
    (:func:`mixed_traffic.learning.reproduce.ablation_table`), the share of its training epochs that
    ended in a vehicle collision and off the road, each seed a dot over the bars of the mean."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = list(table["variants"])
    fig, ax = plt.subplots(figsize=(max(6.0, 1.3 * len(variants)), 4))
    width = 0.38
    for offset, key, label, colour in (
        (-1, "collisions", "vehicle collisions", "#c0392b"),
        (1, "off_roads", "off-road", "#7f8c8d"),
    ):
        for k, variant in enumerate(variants):
            per_seed = [
                100.0 * r[key] / r["epochs"] if r["epochs"] else 0.0 for r in table["variants"][variant]["per_seed"]
            ]
            x = k + offset * width / 2
            ax.bar(x, np.mean(per_seed) if per_seed else 0.0, width, color=colour, label=label if k == 0 else None)
            ax.plot([x] * len(per_seed), per_seed, "o", color="black", markersize=3)
    ax.set_xticks(range(len(variants)), [LABELS.get(v, v) for v in variants], rotation=20, ha="right")
    ax.set(
        ylabel="training epochs [%]",
        title=f"How training epochs ended: {table['scenario']}, {table['epochs']} epochs, seeds {table['seeds']}",
    )
    ax.set_ylim(bottom=0, top=max(ax.get_ylim()[1], 1.0))  # a share: never below 0, 0-1% where all are 0
    ax.legend()
    ax.grid(alpha=0.3, axis="y")
    path = _save(fig, Path(out_dir) / "ablation.png")
    plt.close(fig)
    return path


def _band(ax, x, curves: np.ndarray, agent: str, seeds: int, marker=None) -> None:
    colour = COLOURS.get(agent)
    label = f"{LABELS.get(agent, agent)}, {seeds} seed{'s' if seeds != 1 else ''}"
    ax.plot(x, curves.mean(axis=0), color=colour, label=label, marker=marker, markersize=3)
    if len(curves) > 1:
        ax.fill_between(x, curves.min(axis=0), curves.max(axis=0), color=colour, alpha=0.2, linewidth=0)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    atomic_write(path, lambda handle: fig.savefig(handle, format="png", dpi=120), sync=False)
    return path
