"""Evaluating a submission on a suite: the task grid, the workers, the merged results.

The grid depends only on the suite and the narrowing asked for, never on the number of
workers: per scenario, its first ``probe_episodes`` seeds are one task; a deterministic
scenario whose probe gave one and the same episode every time is scored as that one
distinct episode; the other scenarios go on in rounds (see :mod:`~mixed_traffic.benchmark.suite`),
each round's seeds in tasks of ``chunk_episodes``, until their interval is narrow enough.
Records are merged in seed order, so results are byte-identical for
any number of workers, locally or on Ray. Wall times go to a separate timing record.
"""

from __future__ import annotations

import math
import subprocess
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import mixed_traffic
from mixed_traffic.benchmark.journal import Journal
from mixed_traffic.benchmark.lockstep import DEFAULT_LOCKSTEP
from mixed_traffic.benchmark.sandbox import Limits, SandboxPool, Task
from mixed_traffic.benchmark.scoring import CURRENT_FORMAT, FORMATS, score_overall, score_per_checkpoint, score_scenario
from mixed_traffic.benchmark.seeds import SeedKey
from mixed_traffic.benchmark.stats import wilson
from mixed_traffic.benchmark.submission import Submission, SubmissionError
from mixed_traffic.benchmark.suite import Suite, SuiteError
from mixed_traffic.common import provenance
from mixed_traffic.scenarios import load_template

RESULTS_FORMAT = CURRENT_FORMAT
TRACKS = ("deployment", "training")
Progress = Callable[[int, int], None]  # (episodes done, episodes planned)


class Executor:
    """Runs lists of tasks for one submission; local (:class:`SandboxPool`) or on Ray."""

    def __init__(
        self,
        submission: Submission,
        workers: int,
        limits: Limits,
        ray_address: str | bool | None,
        sandboxed: bool,
        journal: Journal | None = None,
        lockstep: int = DEFAULT_LOCKSTEP,
    ):
        self.submission, self.workers, self.limits, self.ray_address = submission, workers, limits, ray_address
        self.sandboxed, self.lockstep = sandboxed, lockstep
        self.journal = journal
        self.pool = None
        self.cpu_seconds = 0.0  # [s] the local workers' CPU time on tasks
        self.ready_at = math.nan  # [s, monotonic] when the first local worker was ready to play

    def __enter__(self) -> Executor:
        if self.ray_address is None:
            self.pool = SandboxPool(self.submission, self.workers, self.limits, self.sandboxed, self.lockstep)
        return self

    def __exit__(self, *exc) -> None:
        if self.pool is not None:
            self.cpu_seconds = self.pool.cpu_seconds
            self.ready_at = self.pool.ready_at
            self.pool.close()

    def run(self, tasks: list[Task], on_record, names: dict[str, str] | None = None) -> list[list[dict]]:
        """The tasks' records; ``names``: the scenario name of each task's source (a suite's file),
        so that a failure names the scenario, not the file's path. With a journal, a task whose
        records are all in it is not played again, and every new record is added to it."""
        if self.journal is None:
            return self._run(tasks, on_record, names)
        journal = self.journal
        cached = [journal.cached(task.seeds) for task in tasks]
        for records in cached:
            for record in records or ():
                on_record(record)

        def record(payload):
            journal.add(payload)
            on_record(payload)

        fresh = iter(self._run([t for t, c in zip(tasks, cached, strict=True) if c is None], record, names))
        return [c if c is not None else next(fresh) for c in cached]

    def _run(self, tasks: list[Task], on_record, names: dict[str, str] | None) -> list[list[dict]]:
        if not tasks:
            return []
        try:
            if self.pool is not None:
                return self.pool.run(tasks, on_record)
            from mixed_traffic.benchmark.ray_runner import run_on_ray

            return run_on_ray(self.submission, tasks, self.limits, self.ray_address, on_record, self.sandboxed)
        except SubmissionError as error:
            message = str(error)
            for source, name in (names or {}).items():
                message = message.replace(f" on {source} ", f" on {name} ")
            if message == str(error):
                raise
            raise SubmissionError(message) from None


def git_commit() -> str:
    """The commit of the source tree the package runs from, or "unknown"."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(mixed_traffic.__file__).parent,
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def evaluate(
    submission: Submission,
    suite: Suite,
    track: str = "deployment",
    workers: int = 1,
    ray_address: str | bool | None = None,
    scenarios: list[str] | None = None,
    episodes: int | None = None,
    limits: Limits = Limits(),
    progress: Progress = lambda done, total: None,
    sandboxed: bool = True,
    seed_key: SeedKey | None = None,
    format: int = RESULTS_FORMAT,
    journal: Journal | None = None,
    lockstep: int = DEFAULT_LOCKSTEP,
) -> tuple[dict, dict]:
    """``(results, timing)``. ``scenarios`` / ``episodes`` narrow the run (results say so).

    ``seed_key``: play the held-out seeds derived from it (:mod:`~mixed_traffic.benchmark.seeds`);
    the results record its SHA-256 and neither the key nor the seeds. None: the suite's public
    development seeds. ``format`` 1 writes results as they were before the driving score (what
    ``leaderboard verify`` re-runs stored format-1 results with); it has no held-out seeds.
    ``journal``: records are added to it as they arrive, and tasks it holds whole are not
    played again (:mod:`~mixed_traffic.benchmark.journal`). ``lockstep``: the tasks each local
    worker plays side by side (:mod:`~mixed_traffic.benchmark.lockstep`; 1: one at a time);
    the results are the same bytes for any value; a submission with ``lockstep = false``
    plays one task at a time. On Ray each task plays alone.

    ``ray_address``: None runs locally; True or "" starts or joins a local Ray; a string joins
    that cluster. Raises :class:`SubmissionError` when the submission fails, and
    :class:`~mixed_traffic.benchmark.sandbox.SandboxUnavailable` when the policy cannot be
    sandboxed here; ``sandboxed=False`` runs it without the sandbox, and the results
    then say ``"sandboxed": false``.
    """
    if track not in TRACKS:
        raise SuiteError(f"unknown track {track!r}; tracks: {', '.join(TRACKS)}")
    if format not in FORMATS:
        raise SuiteError(f"unknown results format {format!r}; formats: {', '.join(map(str, FORMATS))}")
    if format == 1 and seed_key is not None:
        raise SuiteError("results format 1 has no held-out seeds; a seed key needs format 2")
    if not submission.lockstep:  # it keeps state outside its learner: one task at a time per policy process
        lockstep = 1
    if limits.planned_episodes is None:  # the run's total time budget follows from the suite's size
        limits = replace(limits, planned_episodes=_planned_episodes(suite, track, scenarios, episodes))
    started = time.perf_counter()
    commit = git_commit()  # of the code that runs: read before a long run, not after it
    with Executor(submission, workers, limits, ray_address, sandboxed, journal, lockstep) as executor:
        plan = _Plan(suite, seed_key, format)
        if track == "deployment":
            body = _deployment(executor, plan, scenarios, episodes, progress)
        else:
            body = _training(executor, plan, episodes, progress)
    if track == "deployment" and len(submission.checkpoints) > 1:  # played in turn: each one's figures too
        body["per_checkpoint"] = score_per_checkpoint(body["scenarios"], list(submission.checkpoints))
    full = not scenarios and episodes is None
    results = {
        "format": format,
        **({} if format == 1 else {"seed_key_sha256": None if seed_key is None else seed_key.sha256}),
        "suite": suite.version,
        "track": track,
        "complete": full,
        "narrowed": None if full else {"scenarios": scenarios or None, "episodes": episodes},
        "package_version": mixed_traffic.__version__,
        "commit": commit,
        "environment": provenance.environment(),  # versions, CPU, torch settings, the lock's hash
        "submission": submission.describe(),
        **({} if sandboxed else {"sandboxed": False}),
        **body,
    }
    timing = {
        "submission": submission.name,
        "wall_seconds": round(time.perf_counter() - started, 3),
        "workers": workers,
        "lockstep": lockstep,
        "worker_cpu_seconds": round(executor.cpu_seconds, 3),
        **({} if math.isnan(executor.ready_at) else {"ready_seconds": round(executor.ready_at - started, 3)}),
        "ray": ray_address is not None,
        "sandboxed": sandboxed,
    }
    return results, timing


def _planned_episodes(suite: Suite, track: str, names, episodes) -> int:
    """The most episodes a run may play: every seed of its scenarios, or every epoch of the training track."""
    if track == "training":
        return min(episodes or suite.training.epochs, suite.training.epochs) * len(suite.training.seeds)
    return sum(len(suite.scenario(n).seeds(episodes)) for n in names or suite.names)


class _Plan:
    """What a run plays and how it writes it: the suite, the seeds' key, the results format."""

    def __init__(self, suite: Suite, key: SeedKey | None, format: int):
        self.suite, self.key, self.format = suite, key, format

    def task(self, name: str, seeds: list[int], first: int) -> Task:
        """A deployment task: ``seeds`` of scenario ``name``, the first of them its episode ``first``."""
        if self.format == 1:
            return Task(self.suite.source(name), tuple(seeds))
        learner_seed = self.suite.learner_seed(name, first, self.key)
        held_out = self.key is not None
        return Task(
            self.suite.source(name), tuple(seeds), learner_seed=learner_seed, first_episode=first, held_out=held_out
        )

    def scenario_figures(self, seeds: list[int], records: list[dict], deterministic: bool) -> dict:
        distinct = records[:1] if deterministic else records
        for i, record in enumerate(distinct):
            record["episode"] = i
        failures = self.suite.ranking == "failure"
        figures = score_scenario(distinct, len(records), deterministic, failures=failures, format=self.format)
        return {"seeds": seeds, **figures} if self.format == 1 else figures


def _deployment(executor: Executor, plan: _Plan, names, episodes, progress: Progress) -> dict:
    suite = plan.suite
    names = list(names or suite.names)
    seeds = {n: suite.episode_seeds(n, episodes, plan.key) for n in names}
    probe = [plan.task(n, seeds[n][: suite.probe_episodes], 0) for n in names]
    counter = _Counter(sum(len(task.seeds) for task in probe), progress)
    sources = {suite.source(n): n for n in names}
    records = dict(zip(names, executor.run(probe, counter.tick, sources), strict=True))
    deterministic = {n: _one_episode(suite.source(n), records[n], suite.probe_episodes) for n in names}
    while True:
        rest, owners = [], []
        for n in names:
            more = 0 if deterministic[n] else _more_episodes(records[n], len(seeds[n]), suite)
            if more == 0:
                seeds[n] = seeds[n][: len(records[n])]
            done = len(records[n])
            upcoming = seeds[n][done : done + more]
            for i in range(0, len(upcoming), suite.chunk_episodes):
                rest.append(plan.task(n, upcoming[i : i + suite.chunk_episodes], done + i))
                owners.append(n)
        if not rest:
            break
        counter.plan(sum(len(task.seeds) for task in rest))
        for n, got in zip(owners, executor.run(rest, counter.tick, sources), strict=True):
            records[n].extend(got)
    scored = {n: plan.scenario_figures(seeds[n], records[n], deterministic[n]) for n in names}
    return {"overall": score_overall(scored), "scenarios": scored}


def _more_episodes(records: list[dict], available: int, suite: Suite) -> int:
    """How many more seeds a scenario plays: up to min_episodes, then steps while the interval of
    the suite's ranking ratio is wide."""
    n = len(records)
    if n >= available:
        return 0
    if n < suite.min_episodes:
        return min(suite.min_episodes, available) - n
    low, high = wilson(sum(suite.failed(r) for r in records), n)
    return min(suite.step_episodes, available - n) if (high - low) / 2 > suite.target_half_width else 0


def _one_episode(source: str, records: list[dict], probe: int) -> bool:
    """A fixed scenario (``source``: its built-in name or file) whose probe seeds all gave the very same episode."""
    if len(records) < probe or load_template(source).is_random:
        return False
    return len({r["fingerprint"] for r in records}) == 1


def _training(executor: Executor, plan: _Plan, epochs, progress: Progress) -> dict:
    suite = plan.suite
    track = suite.training
    if epochs is not None:
        track = replace(track, epochs=min(epochs, track.epochs))
    held_out = plan.key is not None
    tasks = [
        Task(
            track.source,
            tuple(suite.epoch_seed(s, e, plan.key) for e in range(track.epochs)),
            training_seed=s,
            first_episode=0,
            held_out=held_out,
        )
        for s in track.seeds
    ]
    counter = _Counter(track.epochs * len(tasks), progress)
    runs = executor.run(tasks, counter.tick, {track.source: track.scenario})
    records = [r for run in runs for r in run]
    scored = score_scenario(records, len(records), False, format=1)  # the training track's figure: its collisions
    scored.pop("episode_records")
    if plan.format == 1:
        scored = {"seeds": [r["seed"] for r in records], **scored}
    per_seed = {
        str(s): {
            "collisions": sum(r["outcome"] == "collision" for r in run),
            "off_roads": sum(r["outcome"] == "off-road" for r in run),
            "outcome": [r["outcome"] for r in run],
            "return": [r["return"] for r in run],
        }
        for s, run in zip(track.seeds, runs, strict=True)
    }
    training = {"scenario": track.scenario, "epochs": track.epochs, "seeds": list(track.seeds), "per_seed": per_seed}
    scenarios = {track.scenario: scored}
    return {"overall": score_overall(scenarios), "scenarios": scenarios, "training": training}


class _Counter:
    """Episodes played of those planned so far: a deployment plans its probe, then each round as
    the stopping rule asks for it, so the total is what will be played, not the most a suite holds."""

    def __init__(self, total: int, progress: Progress):
        self.done, self.total, self.progress = 0, total, progress
        progress(0, total)

    def tick(self, record=None) -> None:
        self.done += 1
        self.progress(self.done, self.total)

    def plan(self, n: int) -> None:
        self.total += n
        self.progress(self.done, self.total)
