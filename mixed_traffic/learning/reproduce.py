"""Reproducing the paper's results: SafeRL and ConvRL trained side by side over seeds, and
the ablation of the supervisor that tests the paper's claim.

``reproduce(out)`` trains every (variant, seed) in ``out/VARIANT/seed-S/`` in parallel, one
torch thread each, through the benchmark's job runner (local processes, or Ray with
``ray_address``), resuming runs that were interrupted and skipping finished ones, then
writes ``table4.json`` / ``table4.md`` (SafeRL and ConvRL beside the paper's Table IV),
``ablation.json`` / ``ablation.md`` (a row per variant) and the figures. A variant
(:data:`VARIANTS`) is a learner and its options: SafeRL with each of the supervisor's
predictions, the paper-faithful SafeRL (every departure from the paper off), SafeRL with
one departure off, the paper-faithful SafeRL with one departure on, and ConvRL. Every run
writes its records as it goes, so a killed reproduction run again with the same command
goes on where each run stopped. Local workers die with the process that started them
(however it dies), and SIGINT or SIGTERM stop every run at its next safe point with a
checkpoint.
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

from mixed_traffic.common.fileio import atomic_write_text
from mixed_traffic.common.jobs import run_jobs
from mixed_traffic.learning.training import RunError, differences, read_jsonl, signals_handled_by, train, write_json
from mixed_traffic.scenarios.model import DRIVER_MODELS

AGENTS = ("safe-ddqn", "ddqn")  # Table IV's rows: the refined SafeRL and ConvRL
VARIANTS: dict[str, tuple[str, dict]] = {  # name -> (learner, options)
    "safe-ddqn": ("safe-ddqn", {}),  # SafeRL: the regret model's prediction, every refinement on
    "safe-ddqn-none": ("safe-ddqn", {"supervisor": {"prediction": "none"}}),
    "safe-ddqn-constant": ("safe-ddqn", {"supervisor": {"prediction": "constant"}}),
    "safe-ddqn-oracle": ("safe-ddqn", {"supervisor": {"prediction": "oracle"}}),
    "safe-ddqn-paper": ("safe-ddqn", {"paper_faithful": True}),  # every departure from the paper off
    "safe-ddqn-no-braking-margin": ("safe-ddqn", {"supervisor": {"braking_margin": False}}),
    "safe-ddqn-no-follower-exemption": ("safe-ddqn", {"supervisor": {"exempt_followers": False}}),
    "safe-ddqn-no-safe-targets": ("safe-ddqn", {"safe_targets": False}),
    "safe-ddqn-no-skip": ("safe-ddqn", {"skip_still_unsafe": False}),
    "safe-ddqn-no-n-step": ("safe-ddqn", {"n_step": 1}),  # one-step targets, as the paper's
    "safe-ddqn-credit": ("safe-ddqn", {"credit_fallback": True}),  # the fallback's outcome credited
    # the paper-faithful SafeRL with one departure back on each
    "safe-ddqn-paper-plus-braking-margin": (
        "safe-ddqn",
        {"paper_faithful": True, "supervisor": {"braking_margin": True}},
    ),
    "safe-ddqn-paper-plus-follower-exemption": (
        "safe-ddqn",
        {"paper_faithful": True, "supervisor": {"exempt_followers": True}},
    ),
    "safe-ddqn-paper-plus-safe-targets": ("safe-ddqn", {"paper_faithful": True, "safe_targets": True}),
    "safe-ddqn-paper-plus-skip": ("safe-ddqn", {"paper_faithful": True, "skip_still_unsafe": True}),
    "safe-ddqn-paper-plus-n-step": ("safe-ddqn", {"paper_faithful": True, "n_step": 10}),
    "ddqn": ("ddqn", {}),  # ConvRL
}
ABLATION = ("safe-ddqn", "safe-ddqn-none", "safe-ddqn-constant", "safe-ddqn-oracle", "safe-ddqn-paper", "ddqn")
DEPARTURES = tuple(name for name in VARIANTS if name.startswith("safe-ddqn-no-"))  # one departure off each
ADDITIONS = ("safe-ddqn-paper", *(name for name in VARIANTS if name.startswith("safe-ddqn-paper-plus-")))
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
    variants: tuple[str, ...] = ABLATION
    driver_model: str | None = None  # the supervised variants' driver model (None: the scenario's, table-i)
    variant_file: str | None = None  # a TOML file of more variants (read_variants)

    def __post_init__(self):
        known = self.catalogue
        unknown = [v for v in self.variants if v not in known]
        if unknown:
            raise ValueError(f"unknown variants {', '.join(unknown)}; known: {', '.join(known)}")

    @property
    def catalogue(self) -> dict[str, tuple[str, dict]]:
        """The variants this plan can train: :data:`VARIANTS` and those of its ``variant_file``."""
        return {**VARIANTS, **(read_variants(self.variant_file) if self.variant_file else {})}

    @classmethod
    def quick(cls) -> Plan:
        """A few minutes on 2 cores: one seed, the paper's schedule shrunk to 120 epochs."""
        return cls(epochs=120, seeds=(0,), eval_every=10, eval_episodes=1, epsilon_decay_epochs=80)


def read_variants(path: str | os.PathLike) -> dict[str, tuple[str, dict]]:
    """The variants of a TOML file, name -> (learner, options)::

        [variants.safe-ddqn-fitted]
        agent = "safe-ddqn"
        supervisor = { driver_model = "profiles/fitted.toml" }   # a profile path: relative to the file

    Every key but ``agent`` is a learner option. ``ValueError`` (one line) for a bad file.
    """
    import tomllib

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ValueError(f"variant file {str(path)!r} cannot be read: {error}") from None
    tables = data.get("variants")
    if set(data) - {"variants", "description"} or not isinstance(tables, dict) or not tables:
        raise ValueError(f"variant file {str(path)!r}: expected [variants.NAME] tables (and a description)")
    variants = {}
    for name, table in tables.items():
        if not isinstance(table, dict) or not isinstance(table.get("agent"), str):
            raise ValueError(f'variant file {str(path)!r}: variants.{name} needs agent = "LEARNER"')
        options = {key: value for key, value in table.items() if key != "agent"}
        supervisor = options.get("supervisor")
        model = supervisor.get("driver_model") if isinstance(supervisor, dict) else None
        if isinstance(model, str) and model not in DRIVER_MODELS and not Path(model).is_absolute():
            options["supervisor"] = {**supervisor, "driver_model": str((path.parent / model).resolve())}
        variants[name] = (table["agent"], options)
    return variants


def _train_one(folder: str, variant: str, seed: int, plan: Plan) -> dict:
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
    agent, options = _asked(variant, plan)
    return train(
        folder,
        agent,
        scenario=plan.scenario,
        epochs=plan.epochs,
        seed=seed,
        resume=resume,
        eval_every=plan.eval_every,
        eval_episodes=plan.eval_episodes,
        options=options,
        variant=variant,
    )


# Learner settings recorded now that runs trained before them lack: the value their code had.
SETTINGS_ADDED = {"config.n_step": 1, "config.train_freq": 1, "config.gradient_steps": 1}


def _asked(variant: str, plan: Plan) -> tuple[str, dict]:
    """The learner and the options a variant's runs are trained with under ``plan``."""
    agent, options = plan.catalogue[variant]
    if plan.driver_model is not None and agent == "safe-ddqn":
        options = {**options, "supervisor": {"driver_model": plan.driver_model, **options.get("supervisor", {})}}
    return agent, {"epsilon_decay_epochs": plan.epsilon_decay_epochs, **options}


def check_learner_settings(folder: Path, variant: str, seed: int, plan: Plan) -> None:
    """Refuse a run folder whose learner was made with other settings than its variant's today
    (a default changed since): skipped as finished or resumed, it would mix two experiments
    in one table."""
    import mixed_traffic
    from mixed_traffic.learner import make_learner

    try:
        trained = json.loads((folder / "run.json").read_text(encoding="utf-8")).get("learner_settings")
    except (OSError, ValueError, AttributeError):
        return  # no run yet, or one Run reports unreadable itself
    if trained is None:  # a run.json from before learner settings were recorded
        return
    agent, options = _asked(variant, plan)
    scenario = mixed_traffic.ego_env(plan.scenario).scenario
    today = make_learner(agent, scenario, seed=seed, **options).settings()
    supervisor = trained.get("supervisor")
    if isinstance(supervisor, dict):  # what a supervisor made before these settings existed had
        supervisor.setdefault("fallback_deceleration", scenario.acceleration)
        # the parameters its scenario's MVs share: the same run as today's where they are today's too
        same = supervisor.get("params") == today.get("supervisor", {}).get("params")
        supervisor.setdefault("driver_model", today["supervisor"]["driver_model"] if same else "scenario")
    for path, value in SETTINGS_ADDED.items():  # what a run made before a setting existed had
        *parents, name = path.split(".")
        record = trained
        for parent in parents:
            record = record.get(parent) if isinstance(record, dict) else None
        if isinstance(record, dict):
            record.setdefault(name, value)
    changed = differences(trained, today, "learner_settings")
    if changed:
        raise RunError(
            f"{folder} was trained with other learner settings than its variant has now "
            f"({'; '.join(changed)}): delete the folder to train it again, or choose another --out"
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


def run_folder(out: Path, variant: str, seed: int) -> Path:
    return out / variant / f"seed-{seed}"


def reproduce(
    out: str | os.PathLike,
    plan: Plan = Plan(),
    workers: int | None = None,
    progress: bool = False,
    ray_address: str | bool | None = None,
) -> dict:
    """Train every variant of the plan on every seed; return Table IV (also written to
    ``out``, with the ablation table and the figures).

    On a Ray cluster (``ray_address``) the run folders must be on storage every node shares.
    """
    out = Path(out)
    jobs = [(variant, seed) for seed in plan.seeds for variant in plan.variants]
    for variant, seed in jobs:
        check_learner_settings(run_folder(out, variant, seed), variant, seed, plan)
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
    table = table_iv(summaries, plan, out)
    write_json(out / "table4.json", table)
    atomic_write_text(out / "table4.md", table_markdown(table))
    ablation = ablation_table(out, plan)
    write_json(out / "ablation.json", ablation)
    atomic_write_text(out / "ablation.md", ablation_markdown(ablation))
    from mixed_traffic.learning.plots import plot_ablation, plot_runs

    plot_runs([out], out)
    plot_ablation(ablation, out)
    return table


class Stopped(KeyboardInterrupt):
    """``reproduce`` stopped by a signal (``signum``); the runs saved their checkpoints."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@contextmanager
def _forwarding_stops(local: bool):
    """SIGINT or SIGTERM to this process: SIGTERM to the local workers, whose runs then stop at
    their next safe point with a checkpoint (:meth:`mixed_traffic.learning.training.Run.run`), and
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
    """Epochs done over all runs, with live training collisions per variant, read from the run folders."""

    def __init__(self, out: Path, jobs, epochs: int):
        from tqdm import tqdm

        self.out, self.jobs = out, jobs
        self.bar = tqdm(total=epochs * len(jobs), unit="epoch", desc="reproduce", dynamic_ncols=True)

    def refresh(self) -> None:
        done, collisions = 0, {}
        for variant, seed in self.jobs:
            path = run_folder(self.out, variant, seed) / "epochs.jsonl"
            records = read_jsonl(path) if path.is_file() else []
            done += len(records)
            collisions[variant] = collisions.get(variant, 0) + sum(r["collision"] for r in records)
        self.bar.set_postfix({f"{a} collisions": c for a, c in collisions.items()}, refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.refresh()
        self.bar.close()


COMPARED_WITH_PAPER = (
    "The paper's ratio counts the training epochs that ended in a collision with a vehicle (its road has "
    "no wall at the lane line: an epoch ends on a collision or at the road's end), so it compares with "
    "the vehicle-collision ratio, and best on paper-two-lane-shoulder, where leaving the lanes ends an "
    "epoch only at the edge 2.5 m further out. A crash is either ending."
)


def table_iv(summaries: dict[tuple[str, int], dict], plan: Plan, out: str | os.PathLike) -> dict:
    """Training collisions with vehicles, off-road ends and crashes (either) per agent, as
    counts and ratios (mean, min, max over seeds), beside the paper's figures; the off-road
    and crash counts from the records of the runs in ``out``."""
    table = {
        "epochs": plan.epochs,
        "seeds": list(plan.seeds),
        "scenario": plan.scenario,
        "compared_with_paper": "collision_ratio",
        "agents": {},
    }
    for agent in AGENTS:
        seeds = [s for s in plan.seeds if (agent, s) in summaries]
        runs = [summaries[(agent, s)] for s in seeds]
        if not runs:
            continue
        collisions = np.array([r["training_collisions"] for r in runs], dtype=float)
        ratios = np.array([r["collision_ratio"] for r in runs], dtype=float)
        off_road = np.array([r.get("off_road_ratio", 0.0) for r in runs], dtype=float)
        final = np.array([r["final_eval_return"] for r in runs], dtype=float)
        figures = [run_figures(run_folder(Path(out), agent, s)) for s in seeds]
        off_roads = [f["off_roads"] for f in figures]
        crashes = [f["crashes"] for f in figures]
        crash_ratio = np.array([f["crashes"] / f["epochs"] if f["epochs"] else 0.0 for f in figures])
        table["agents"][agent] = {
            "paper_collisions": PAPER_TABLE_IV[agent]["collisions"],
            "paper_ratio": PAPER_TABLE_IV[agent]["ratio"],
            "collisions_per_seed": collisions.astype(int).tolist(),
            "collisions_mean": float(collisions.mean()),
            "collision_ratio_mean": float(ratios.mean()),
            "collision_ratio_min": float(ratios.min()),
            "collision_ratio_max": float(ratios.max()),
            "off_road_ratio_mean": float(off_road.mean()),
            "off_roads_per_seed": off_roads,
            "crashes_per_seed": crashes,
            "crash_ratio_mean": float(crash_ratio.mean()),
            "final_eval_return_mean": float(final.mean()),
            "final_eval_return_per_seed": final.tolist(),
            "wall_seconds_per_seed": [r["wall_seconds"] for r in runs],
            "cpu_seconds_per_seed": [r.get("cpu_seconds") for r in runs],
        }
    return table


def table_markdown(table: dict) -> str:
    lines = [
        f"Training epochs that ended in a collision with a vehicle, off the road, or either (a crash), over "
        f"{table['epochs']} epochs on {table['scenario']}, seeds {table['seeds']}.",
        "",
        "| agent | paper: collisions | paper: ratio | ours: vehicle collisions per seed "
        "| ours: vehicle-collision ratio, mean (min-max) | ours: off-road ratio | ours: crash ratio "
        "| final eval return |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for agent, row in table["agents"].items():
        lines.append(
            f"| {agent} | {row['paper_collisions']} | {row['paper_ratio']:.1%} | "
            f"{', '.join(map(str, row['collisions_per_seed']))} | {row['collision_ratio_mean']:.1%} "
            f"({row['collision_ratio_min']:.1%}-{row['collision_ratio_max']:.1%}) | {row['off_road_ratio_mean']:.1%} | "
            f"{row['crash_ratio_mean']:.1%} | {row['final_eval_return_mean']:.1f} |"
        )
    return "\n".join(lines) + "\n\n" + COMPARED_WITH_PAPER + "\n"


def run_figures(folder: Path) -> dict:
    """One run's figures from its records: training vehicle collisions, off-road ends and
    crashes (either), and its final evaluation's (deployment) collision ratio and return."""
    epochs = read_jsonl(folder / "epochs.jsonl")
    evals = read_jsonl(folder / "evals.jsonl") if (folder / "evals.jsonl").is_file() else []
    last = [e for e in evals if e["epoch"] == evals[-1]["epoch"]] if evals else []
    return {
        "epochs": len(epochs),
        "collisions": sum(bool(e["collision"]) for e in epochs),
        "off_roads": sum(bool(e["off_road"]) for e in epochs),
        "crashes": sum(bool(e["collision"] or e["off_road"]) for e in epochs),
        "interventions_per_epoch": float(np.mean([e.get("interventions", 0) for e in epochs])) if epochs else 0.0,
        "deployment_collision_ratio": float(np.mean([bool(e["collision"]) for e in last])) if last else None,
        "deployment_return": float(np.mean([e["return"] for e in last])) if last else None,
    }


def ablation_table(out: Path, plan: Plan) -> dict:
    """A row per variant of ``plan``: each seed's figures (:func:`run_figures`) and their sums."""
    table = {
        "epochs": plan.epochs,
        "seeds": list(plan.seeds),
        "scenario": plan.scenario,
        "eval_episodes": plan.eval_episodes,
        "variants": {},
    }
    for variant in plan.variants:
        agent, options = plan.catalogue[variant]
        per_seed = [run_figures(run_folder(out, variant, s)) for s in plan.seeds]
        deployed = [r["deployment_return"] for r in per_seed if r["deployment_return"] is not None]
        ratios = [r["deployment_collision_ratio"] for r in per_seed if r["deployment_collision_ratio"] is not None]
        table["variants"][variant] = {
            "agent": agent,
            "options": options,
            "per_seed": per_seed,
            **{key: sum(r[key] for r in per_seed) for key in ("epochs", "collisions", "off_roads", "crashes")},
            "deployment_collision_ratio": float(np.mean(ratios)) if ratios else None,
            "deployment_return": float(np.mean(deployed)) if deployed else None,
        }
    return table


def ablation_markdown(table: dict) -> str:
    lines = [
        f"The supervisor's ablation over {table['epochs']} epochs on {table['scenario']}, seeds {table['seeds']}: "
        "training epochs that ended in a vehicle collision, off the road, or either (a crash), in all and per seed; "
        "the final greedy evaluation's collision ratio and return "
        f"({table['eval_episodes']} episode{'' if table['eval_episodes'] == 1 else 's'} a seed).",
        "",
        "| variant | vehicle collisions | off-road | crashes | interventions / epoch | deployment: collision ratio "
        "| deployment: return |",
        "|---|---|---|---|---|---|---|",
    ]
    for variant, row in table["variants"].items():
        per_seed = row["per_seed"]
        collisions, off_roads, crashes = (_with_seeds(row, key) for key in ("collisions", "off_roads", "crashes"))
        interventions = np.mean([r["interventions_per_epoch"] for r in per_seed])
        ratio = "n/a" if row["deployment_collision_ratio"] is None else f"{row['deployment_collision_ratio']:.1%}"
        ret = "n/a" if row["deployment_return"] is None else f"{row['deployment_return']:.1f}"
        lines.append(f"| {variant} | {collisions} | {off_roads} | {crashes} | {interventions:.1f} | {ratio} | {ret} |")
    return "\n".join(lines) + "\n"


def _with_seeds(row: dict, key: str) -> str:
    """``total (seed 0, seed 1, ...)``."""
    return f"{row[key]} ({', '.join(str(r[key]) for r in row['per_seed'])})"
