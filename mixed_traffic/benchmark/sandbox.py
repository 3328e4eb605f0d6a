"""Running a submission's tasks in worker processes with time and memory limits.

Each worker is a fresh process (forked from a ``forkserver`` that has imported the harness
and nothing of the submission's) that caps its address space
(``RLIMIT_AS``) and, before every episode, its CPU time (``RLIMIT_CPU``), then imports the
submission's code and plays the tasks it is sent, one record per episode back to the parent.
The parent holds a wall-clock deadline per episode. An exception in the submission, a
worker that dies (segfault, ``os._exit``, a CPU or memory limit) or one that stops
reporting is a :class:`SubmissionError`: the workers are killed, the harness carries on.

This contains crashes, hangs and runaway memory; it is not a security boundary against
deliberately hostile code (no filesystem or network isolation).
"""

from __future__ import annotations

import math
import multiprocessing
import resource
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Any

from mixed_traffic.benchmark.submission import Submission, SubmissionError


@dataclass(frozen=True)
class Limits:
    episode_seconds: float = 120.0  # [s] wall clock per episode (or training epoch), learner construction included
    startup_seconds: float = 300.0  # [s] wall clock for a worker to import the harness and start
    memory_mb: int = 4096  # [MiB] address space of a worker process
    episode_cpu_seconds: int = 120  # [s] CPU time per episode


@dataclass(frozen=True)
class Task:
    """Play ``seeds`` of ``scenario``: greedy (deployment), or training epochs of one learner seed."""

    scenario: str
    seeds: tuple[int, ...]  # env seeds, one episode each
    training_seed: int | None = None  # training track: one learner trained over all the seeds, exploring


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0][:300]}" if text else type(error).__name__


def build_learner(submission: Submission, scenario, seed: int, load: bool = True):
    """The submission's learner (called in a worker: this imports submitted code)."""
    from mixed_traffic.learner import Learner, make_learner

    if submission.learner:
        learner = make_learner(submission.learner, scenario, seed=seed, **submission.options)
    else:
        import importlib

        if submission.folder not in sys.path:
            sys.path.insert(0, submission.folder)
        module_name, class_name = submission.entry_point.split(":")
        cls = getattr(importlib.import_module(module_name), class_name)
        if not (isinstance(cls, type) and issubclass(cls, Learner)):
            raise TypeError(f"entry point {submission.entry_point} is not a mixed_traffic.learner.Learner subclass")
        learner = cls(scenario, seed=seed, **submission.options)
    if load and submission.checkpoint:
        learner.load(submission.checkpoint_path)
    return learner


def run_task(submission: Submission, task: Task, limit_cpu: Callable[[], None] = lambda: None):
    """Yield the task's episode records.

    Deployment: one learner per task, seeded with the task's first seed, its checkpoint
    reloaded before every episode (constructing a DDQN costs ~0.1 s, reloading 2 ms).
    """
    import mixed_traffic
    from mixed_traffic.benchmark.episode import evaluate_episode
    from mixed_traffic.training import train_seed

    env = mixed_traffic.ego_env(task.scenario)
    if task.training_seed is None:
        limit_cpu()
        learner = build_learner(submission, env.scenario, task.seeds[0], load=False)
        for seed in task.seeds:
            limit_cpu()
            if submission.checkpoint:
                learner.load(submission.checkpoint_path)
            yield evaluate_episode(env, learner, seed)
        return
    learner = build_learner(submission, env.scenario, task.training_seed, load=False)
    for epoch, seed in enumerate(task.seeds):
        limit_cpu()
        learner.begin_epoch(epoch)
        assert seed == train_seed(task.training_seed, epoch)
        yield {"epoch": epoch, **evaluate_episode(env, learner, seed, explore=True)}


def _cpu_seconds() -> float:
    used = resource.getrusage(resource.RUSAGE_SELF)
    return used.ru_utime + used.ru_stime


def _worker_main(conn, submission: Submission, limits: Limits) -> None:
    import torch

    import mixed_traffic  # noqa: F401  (imported before the limit: the harness is trusted)

    torch.set_num_threads(1)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    memory = limits.memory_mb * 2**20
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory if hard == resource.RLIM_INFINITY else min(memory, hard)))

    def limit_cpu() -> None:
        used = resource.getrusage(resource.RUSAGE_SELF)
        spent = int(used.ru_utime + used.ru_stime) + 1
        hard_cpu = resource.getrlimit(resource.RLIMIT_CPU)[1]
        soft = spent + limits.episode_cpu_seconds
        soft = soft if hard_cpu == resource.RLIM_INFINITY else min(soft, hard_cpu)
        resource.setrlimit(resource.RLIMIT_CPU, (soft, hard_cpu))

    conn.send(("ready", None, None))
    while True:
        message = conn.recv()
        if message is None:
            return
        task_id, task = message
        started = _cpu_seconds()
        try:
            for record in run_task(submission, task, limit_cpu):
                conn.send(("record", task_id, record))
            conn.send(("done", task_id, _cpu_seconds() - started))
        except BaseException as error:  # noqa: BLE001  (submitted code may raise anything)
            conn.send(("error", task_id, _one_line(error)))


class _Worker:
    def __init__(self, context, submission: Submission, limits: Limits):
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_worker_main, args=(child, submission, limits), daemon=True)
        self.process.start()
        child.close()
        self.task_id: int | None = None
        self.ready = False
        self.deadline = time.monotonic() + limits.startup_seconds

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=10)
        self.conn.close()

    def death(self) -> str:
        self.process.join(timeout=5)
        code = self.process.exitcode
        if code == -24:  # SIGXCPU
            return "its worker exceeded the CPU time limit"
        if code is not None and code < 0:
            return f"its worker was killed by signal {-code}"
        return f"its worker exited unexpectedly (exit code {code})"


def _context():
    """Workers fork from a clean server process that has imported the harness (fast, thread-safe)."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["mixed_traffic.benchmark.sandbox", "mixed_traffic", "torch"])
    return context


class SandboxPool:
    """``workers`` sandboxed processes for one submission; use as a context manager."""

    def __init__(self, submission: Submission, workers: int = 1, limits: Limits = Limits()):
        self.submission, self.limits = submission, limits
        self.context = _context()
        self.workers = [_Worker(self.context, submission, limits) for _ in range(max(1, workers))]
        self.cpu_seconds = 0.0  # [s] CPU time the workers spent on tasks

    def __enter__(self) -> SandboxPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for worker in self.workers:
            try:
                if worker.process.is_alive() and worker.ready:
                    worker.conn.send(None)
            except OSError:
                pass
            worker.process.join(timeout=2)
            worker.kill()
        self.workers = []

    def run(self, tasks: list[Task], on_record: Callable[[Any], None] = lambda record: None) -> list[list[dict]]:
        """Every task's records, in task order; the first failure raises :class:`SubmissionError`."""
        results: list[list[dict]] = [[] for _ in tasks]
        queue = list(range(len(tasks)))[::-1]
        running = 0
        try:
            while queue or running:
                for worker in self.workers:
                    if worker.ready and worker.task_id is None and queue:
                        worker.task_id = queue.pop()
                        worker.conn.send((worker.task_id, tasks[worker.task_id]))
                        worker.deadline = time.monotonic() + self.limits.episode_seconds
                        running += 1
                running -= self._collect(tasks, results, on_record)
        except SubmissionError:
            self.close()
            raise
        return results

    def _collect(self, tasks, results, on_record) -> int:
        """Handle what the workers sent; return how many tasks finished."""
        finished = 0
        timeout = max(0.0, min(w.deadline for w in self.workers) - time.monotonic())
        ready = wait([w.conn for w in self.workers], timeout=min(timeout, 60.0))
        for worker in self.workers:
            if worker.conn not in ready:
                if time.monotonic() > worker.deadline:
                    self._fail(worker, tasks, f"it stopped responding (no episode done in {self._window(worker)} s)")
                continue
            try:
                kind, task_id, payload = worker.conn.recv()
            except (EOFError, OSError):
                self._fail(worker, tasks, worker.death())
            if kind == "ready":
                worker.ready, worker.deadline = True, math.inf  # idle: no deadline until it has a task
            elif kind == "record":
                results[task_id].append(payload)
                worker.deadline = time.monotonic() + self.limits.episode_seconds
                on_record(payload)
            elif kind == "done":
                worker.task_id, worker.deadline = None, math.inf
                self.cpu_seconds += payload
                finished += 1
            else:
                self._fail(worker, tasks, payload)
        return finished

    def _window(self, worker: _Worker) -> float:
        return self.limits.episode_seconds if worker.ready else self.limits.startup_seconds

    def _fail(self, worker: _Worker, tasks, reason: str):
        where = ""
        if worker.task_id is not None:
            task = tasks[worker.task_id]
            where = f" on {task.scenario} (seeds {task.seeds[0]}..{task.seeds[-1]})"
        raise SubmissionError(f"submission {self.submission.name} failed{where}: {reason}")
