"""Reproducing the paper's results: SafeRL and ConvRL trained side by side over seeds.

``reproduce(out)`` trains every (agent, seed) in ``out/AGENT/seed-S/`` in parallel, one
torch thread each, through the benchmark's job runner (local processes, or Ray with
``ray_address``), resuming runs that were interrupted and skipping finished ones, then
writes ``table4.json``, ``table4.md`` and the two figures. Local workers die with the
process that started them (however it dies), and SIGINT or SIGTERM stop every run at its
next safe point with a checkpoint.
"""

from __future__ import annotations

import ctypes
import json
import multiprocessing
import os
import signal
import sys
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mixed_traffic.benchmark.jobs import run_jobs
from mixed_traffic.training import read_jsonl, signals_handled_by, train, write_json

AGENTS = ("safe-ddqn", "ddqn")
PAPER_TABLE_IV = {"safe-ddqn": {"collisions": 0, "ratio": 0.0}, "ddqn": {"collisions": 129, "ratio": 0.086}}
PAPER_EPOCHS = 1500
PAPER_EPSILON_DECAY = 1000


@dataclass(frozen=True)
class Plan:
    epochs: int = PAPER_EPOCHS
    seeds: tuple[int, ...] = (0, 1, 2)
    scenario: str = "paper-two-lane"
    eval_every: int = 50
    eval_episodes: int = 3
    epsilon_decay_epochs: int = PAPER_EPSILON_DECAY

    @classmethod
    def quick(cls) -> Plan:
        """A few minutes on 2 cores: one seed, the paper's schedule shrunk to 120 epochs."""
        return cls(epochs=120, seeds=(0,), eval_every=10, eval_episodes=1, epsilon_decay_epochs=80)


def _train_one(folder: str, agent: str, seed: int, plan: Plan) -> dict:
    _die_with_parent()
    # the parent stops the runs (forwarding SIGTERM, see reproduce); a run catches both while it trains
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    import torch

    # before any torch op in a forked worker: a parent's OpenMP pool does not survive fork
    torch.set_num_threads(1)
    folder_path = Path(folder)
    if (folder_path / "summary.json").is_file():
        summary = json.loads((folder_path / "summary.json").read_text())
        if summary.get("epochs") >= plan.epochs:
            return summary
    resume = (folder_path / "run.json").is_file()  # without a checkpoint it trains again from epoch 0
    return train(
        folder,
        agent,
        scenario=plan.scenario,
        epochs=plan.epochs,
        seed=seed,
        resume=resume,
        eval_every=plan.eval_every,
        eval_episodes=plan.eval_episodes,
        options={"epsilon_decay_epochs": plan.epsilon_decay_epochs},
    )


PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def _die_with_parent() -> None:
    """In a worker process of the local pool: be killed (SIGKILL) when the parent dies, however
    it dies, rather than train on alone into a folder a rerun would train into too.

    Linux's parent-death signal (``prctl(PR_SET_PDEATHSIG)``); elsewhere, and on Ray (whose
    workers multiprocessing did not start), nothing. A run killed so resumes exactly.
    """
    parent = multiprocessing.parent_process()
    if parent is None or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if not parent.is_alive():  # it died before the signal was asked for
        os._exit(1)


def run_folder(out: Path, agent: str, seed: int) -> Path:
    return out / agent / f"seed-{seed}"


def reproduce(
    out: str | os.PathLike,
    plan: Plan = Plan(),
    workers: int | None = None,
    progress: bool = False,
    ray_address: str | bool | None = None,
) -> dict:
    """Train both agents on every seed; return the table (also written to ``out``).

    On a Ray cluster (``ray_address``) the run folders must be on storage every node shares.
    """
    out = Path(out)
    jobs = [(agent, seed) for seed in plan.seeds for agent in AGENTS]
    bar = _ProgressBar(out, jobs, plan.epochs) if progress else None
    try:
        with _forwarding_stops(ray_address is None):
            results = run_jobs(
                _train_one,
                [(str(run_folder(out, a, s).resolve()), a, s, plan) for a, s in jobs],
                workers=workers or os.cpu_count() or 1,
                ray_address=ray_address,
                poll_seconds=2.0,
                on_poll=bar.refresh if bar is not None else lambda: None,
            )
    finally:
        if bar is not None:
            bar.close()
    summaries = dict(zip(jobs, results, strict=True))
    table = table_iv(summaries, plan)
    write_json(out / "table4.json", table)
    (out / "table4.md").write_text(table_markdown(table))
    from mixed_traffic.plots import plot_runs

    plot_runs([out], out)
    return table


class Stopped(KeyboardInterrupt):
    """``reproduce`` stopped by a signal (``signum``); the runs saved their checkpoints."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@contextmanager
def _forwarding_stops(local: bool):
    """SIGINT or SIGTERM to this process: SIGTERM to the local workers, whose runs then stop at
    their next safe point with a checkpoint (:meth:`mixed_traffic.training.Run.run`), and
    :class:`Stopped` raised here (the pool then waits for its workers)."""
    if not local or threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        for worker in multiprocessing.active_children():
            if worker.pid is not None:
                os.kill(worker.pid, signal.SIGTERM)
        raise Stopped(signum)

    with signals_handled_by(stop):
        yield


class _ProgressBar:
    """Epochs done over all runs, with live training collisions per agent, read from the run folders."""

    def __init__(self, out: Path, jobs, epochs: int):
        from tqdm import tqdm

        self.out, self.jobs = out, jobs
        self.bar = tqdm(total=epochs * len(jobs), unit="epoch", desc="reproduce", dynamic_ncols=True)

    def refresh(self) -> None:
        done, collisions = 0, {}
        for agent, seed in self.jobs:
            path = run_folder(self.out, agent, seed) / "epochs.jsonl"
            records = read_jsonl(path) if path.is_file() else []
            done += len(records)
            collisions[agent] = collisions.get(agent, 0) + sum(r["collision"] for r in records)
        self.bar.set_postfix({f"{a} collisions": c for a, c in collisions.items()}, refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.refresh()
        self.bar.close()


def table_iv(summaries: dict[tuple[str, int], dict], plan: Plan) -> dict:
    """Collision counts and ratios per agent (mean, min, max over seeds), beside the paper's."""
    table = {"epochs": plan.epochs, "seeds": list(plan.seeds), "scenario": plan.scenario, "agents": {}}
    for agent in AGENTS:
        runs = [summaries[(agent, s)] for s in plan.seeds if (agent, s) in summaries]
        collisions = np.array([r["training_collisions"] for r in runs], dtype=float)
        ratios = np.array([r["collision_ratio"] for r in runs], dtype=float)
        off_road = np.array([r.get("off_road_ratio", 0.0) for r in runs], dtype=float)
        final = np.array([r["final_eval_return"] for r in runs], dtype=float)
        table["agents"][agent] = {
            "paper_collisions": PAPER_TABLE_IV[agent]["collisions"],
            "paper_ratio": PAPER_TABLE_IV[agent]["ratio"],
            "collisions_per_seed": collisions.astype(int).tolist(),
            "collisions_mean": float(collisions.mean()),
            "collision_ratio_mean": float(ratios.mean()),
            "collision_ratio_min": float(ratios.min()),
            "collision_ratio_max": float(ratios.max()),
            "off_road_ratio_mean": float(off_road.mean()),
            "final_eval_return_mean": float(final.mean()),
            "final_eval_return_per_seed": final.tolist(),
            "wall_seconds_per_seed": [r["wall_seconds"] for r in runs],
            "cpu_seconds_per_seed": [r.get("cpu_seconds") for r in runs],
        }
    return table


def table_markdown(table: dict) -> str:
    lines = [
        f"Training collisions over {table['epochs']} epochs on {table['scenario']}, seeds {table['seeds']}.",
        "",
        "| agent | paper: collisions | paper: ratio | ours: collisions per seed | ours: ratio, mean (min-max) "
        "| ours: off-road ratio | final eval return |",
        "|---|---|---|---|---|---|---|",
    ]
    for agent, row in table["agents"].items():
        lines.append(
            f"| {agent} | {row['paper_collisions']} | {row['paper_ratio']:.1%} | "
            f"{', '.join(map(str, row['collisions_per_seed']))} | {row['collision_ratio_mean']:.1%} "
            f"({row['collision_ratio_min']:.1%}-{row['collision_ratio_max']:.1%}) | {row['off_road_ratio_mean']:.1%} | "
            f"{row['final_eval_return_mean']:.1f} |"
        )
    return "\n".join(lines) + "\n"
