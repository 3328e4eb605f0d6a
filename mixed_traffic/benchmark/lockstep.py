"""A worker's tasks played side by side: one policy process, one round trip for many decisions.

A worker holds up to ``lockstep`` tasks at once, one in each **slot**. Each slot has its own
env and, in the policy process, its own learner, built for its task with the task's seed as
a task's learner always is; it plays its task's episodes in order, as a task with a worker
to itself would. Every round, each slot steps its env up to its next decision, and the
worker sends the decisions of all slots in one batch (``B``, several where they would not
fit one request) and gets their actions back in one reply. A slot whose task ends takes
the next task the pool hands the worker; with none left, the batch shrinks.

Why results do not move: a task's records depend only on its own env and its own learner,
and neither sees another slot's. The learners share one process, so a submission that keeps
state outside its learner (a module's global, the global ``random`` or ``torch`` generator)
would see the slots' calls interleaved; with ``--lockstep 1`` each worker plays one task at
a time, as before lockstep evaluation (and such a submission depends on the workers' count
either way, since a policy process plays many tasks in turn).

**An episode's clock.** The per-episode limits (wall clock and the policy's CPU time) hold
per episode, each on the clock of its own slot, charged by the :class:`Ledger`: the worker's
time stepping a slot's env and that slot's own requests (its learner's construction, an
episode's start, the last transition of a training epoch) go to that slot in full; the
time a batch takes (from the request written to the reply read) goes to the slots in it in
equal shares, since the harness cannot see which slot's ``act`` took it. The policy's CPU
time, read about once a second, is shared out in proportion to the policy time each slot
was charged since the reading before. A batch fails once its wait would take the slot
with the least time left past its limit, or once one wait passes the episode's whole limit
(so a policy that stops responding is stopped as soon as with one slot); the failure names
that slot's task. With one slot every charge goes to the one episode: today's limits.
"""

from __future__ import annotations

import math
import resource
import time
from collections.abc import Callable, Iterator
from typing import Any

from mixed_traffic.benchmark import protocol
from mixed_traffic.benchmark.sandbox import Limits, PolicyError, PolicyProcess, Task
from mixed_traffic.benchmark.submission import Submission, checkpoint_index

DEFAULT_LOCKSTEP = 8  # tasks a worker plays side by side, unless told otherwise


def task_request(submission: Submission, slot: int, scenario: str, seed: int) -> bytes:
    """The ``T`` request that builds slot ``slot``'s learner for a task of ``scenario``."""
    agent: dict[str, Any] = {"learner": submission.learner, "entry_point": submission.entry_point}
    checkpoint = list(submission.checkpoints) if len(submission.checkpoints) > 1 else submission.checkpoint
    agent.update(checkpoint=checkpoint, options=submission.options)
    try:
        return protocol.json_request(b"T", {"slot": slot, "agent": agent, "scenario": scenario, "seed": seed})
    except (TypeError, ValueError):
        raise PolicyError("[agent] options must be plain values (strings, numbers, booleans, arrays, tables)") from None


def episode_request(slot: int, road, epoch: int | None, checkpoint: int | None = None) -> bytes:
    """The ``E`` request of a new episode on ``road``: epoch ``epoch`` of the training track, or
    (None) a greedy one, played by the submission's checkpoint ``checkpoint`` where it has several."""
    ends = [[end.lane, end.x] for end in road.lane_ends]
    data = {"slot": slot, "road": [road.length, road.n_lanes, road.lane_width, road.shoulder, ends], "epoch": epoch}
    if checkpoint is not None:
        data["checkpoint"] = checkpoint
    return protocol.json_request(b"E", data)


class Ledger:
    """The policy process's time, charged to the episodes of the slots it served (the rule above)."""

    def __init__(self, process: PolicyProcess, limits: Limits):
        self.process, self.limits = process, limits
        self.slots: list[Slot] = []  # those playing a task
        self.flight: list[Slot] = []  # those of the request in flight
        self.since_reading: dict[Slot, float] = {}  # [s] policy time charged to each since the last CPU reading
        self.cpu_read = process.cpu_seconds()
        self.started = self.read_at = time.monotonic()
        self.request_seconds = 0.0  # [s] the policy's wall clock over all requests
        process.check = self.check

    def request(self, slots: list[Slot], message: bytes, expected: str):
        """Send ``message`` on behalf of ``slots``; charge its time to them in equal shares."""
        limit, n = self.limits.episode_seconds, len(slots)
        least = max(slots, key=lambda s: s.wall)  # the one with the least time left
        self.process.deadline = time.monotonic() + min(limit, n * (limit - least.wall))
        self.process.window = limit
        self.flight, self.started = slots, time.monotonic()
        try:
            return self.process.request(message, expected, n)
        except PolicyError as error:
            if error.slot is None:  # a death, a bad message, a deadline: the slot closest to its limit
                error.slot = least.index
            elif error.slot not in {s.index for s in self.slots}:
                raise PolicyError("it sent a malformed 'failed' message (no such slot)", least.index) from None
            raise
        finally:
            ended = time.monotonic()
            self.request_seconds += ended - self.started
            for slot in slots:
                slot.wall += (ended - self.started) / n
                share = (ended - max(self.started, self.read_at)) / n
                self.since_reading[slot] = self.since_reading.get(slot, 0.0) + share
            self.flight = []

    def check(self) -> None:
        """Share out the CPU time the policy used since the last reading; fail a slot past its limit,
        or the process once the kernel has killed any of its tree for the memory limit."""
        now = time.monotonic()
        shares = dict(self.since_reading)
        for slot in self.flight:  # the request in flight: its part since the last reading
            shares[slot] = shares.get(slot, 0.0) + (now - max(self.started, self.read_at)) / len(self.flight)
        shares = {slot: share for slot, share in shares.items() if slot in self.slots} or {s: 1.0 for s in self.slots}
        self.since_reading, self.read_at = {}, now
        cgroup = self.process.cgroup
        if cgroup is not None and cgroup.out_of_memory():
            slot = (self.flight or self.slots or [None])[0]
            raise PolicyError(
                f"its policy process exceeded the memory limit ({self.limits.memory_mb} MiB for all its processes)",
                None if slot is None else slot.index,
            )
        used = self.process.cpu_seconds()
        spent, self.cpu_read = used - self.cpu_read, used
        total = sum(shares.values())
        for slot, share in shares.items():
            slot.cpu += spent * share / total if total else 0.0
        over = [slot for slot in shares if slot.cpu > self.limits.episode_cpu_seconds]
        if over:
            raise PolicyError(
                f"its policy process exceeded the CPU time limit ({self.limits.episode_cpu_seconds} s in an episode)",
                over[0].index,
            )


class Slot:
    """One task in one slot: its env, its episodes in order, the clock of the episode it plays."""

    def __init__(self, index: int, task_id: int, task: Task, submission: Submission, ledger: Ledger):
        import mixed_traffic

        self.index, self.task_id, self.task, self.ledger = index, task_id, task, ledger
        self.env = mixed_traffic.ego_env(task.scenario)
        self.wall = self.cpu = 0.0  # [s] charged to the episode it plays
        self.pending = None  # the transition the next act request carries (training)
        self.request: bytes | None = None  # its decision waiting for an action
        self.events = self._play(submission)
        ledger.slots.append(self)

    def start_episode(self) -> None:
        self.wall = self.cpu = 0.0

    def call(self, message: bytes) -> None:
        """A request of this slot's alone (its learner built, an episode begun, a last transition)."""
        self.ledger.request([self], message, "ok")

    def advance(self, action: int | None, on_record: Callable[[dict], None]) -> bool:
        """Play on (with ``action`` for its decision) up to its next decision; False once its task is done."""
        started, requests = time.monotonic(), self.ledger.request_seconds
        try:
            event = self.events.send(action) if action is not None else next(self.events)
            while event[0] == "record":
                on_record(event[1])
                event = next(self.events)
            self.request = event[1]
            return True
        except StopIteration:
            self.request = None
            self.ledger.slots.remove(self)
            return False
        finally:  # the worker's own time on this slot: the env's steps and the records
            self.wall += time.monotonic() - started - (self.ledger.request_seconds - requests)

    def _play(self, submission: Submission) -> Iterator[tuple[str, Any]]:
        """The task as events: ``("act", request)`` (sent the action), ``("record", record)``.

        Deployment: one learner per task, seeded with ``task.learner_seed`` (format 1: the task's
        first seed), its checkpoint reloaded before every episode (of several, the one
        :func:`checkpoint_index` gives the episode's index, format 1 its seed). Training: one
        learner over all the task's epochs."""
        from mixed_traffic.benchmark.episode import episode_steps

        task = self.task
        training = task.training_seed is not None
        count = len(submission.checkpoints)
        learner_seed = task.seeds[0] if task.learner_seed is None else task.learner_seed
        self.start_episode()  # the first episode's clock runs from the learner's construction
        self.call(task_request(submission, self.index, task.scenario, task.training_seed if training else learner_seed))
        for epoch, seed in enumerate(task.seeds):
            if epoch:
                self.start_episode()
            picks = seed if task.first_episode is None else task.first_episode + epoch
            checkpoint = None if training or count < 2 else checkpoint_index(picks, count)

            def begin(snapshot, epoch=epoch, checkpoint=checkpoint):
                self.pending = None
                self.call(episode_request(self.index, snapshot.road, epoch if training else None, checkpoint))

            steps = episode_steps(self.env, seed, training, begin, self._observe)
            try:
                observation, snapshot = next(steps)
                while True:
                    transition, self.pending = self.pending, None
                    request = protocol.encode_act(observation, snapshot, training, transition)
                    observation, snapshot = steps.send((yield "act", request))
            except StopIteration as done:
                record = done.value
            if training:
                if self.pending is not None:
                    reward, terminated = self.pending
                    self.pending = None
                    self.call(protocol.encode_finish(self.index, reward, terminated, self.last_observation))
                record = {"epoch": epoch, **record}
            yield "record", record

    def _observe(self, transition) -> None:
        self.pending = (transition.reward, transition.terminated)
        self.last_observation = transition.next_observation


def play(conn, submission: Submission, limits: Limits, process: PolicyProcess, lockstep: int) -> None:
    """Serve the pool's tasks on ``conn`` until it sends None, up to ``lockstep`` of them at once.
    A failure raises :class:`TaskFailed`, naming the task it is charged to."""
    slots: dict[int, Slot] = {}  # by slot index
    try:
        _play(conn, submission, limits, process, lockstep, slots)
    except PolicyError as error:
        slot = slots.get(error.slot)
        raise TaskFailed(None if slot is None else slot.task_id, str(error)) from None


def _play(conn, submission, limits, process, lockstep: int, slots: dict[int, Slot]) -> None:
    ledger = Ledger(process, limits)
    reported = _cpu_seconds_used(process)

    def advance(slot: Slot, action: int | None) -> None:
        nonlocal reported
        if not slot.advance(action, lambda record: conn.send(("record", slot.task_id, record))):
            del slots[slot.index]
            used = _cpu_seconds_used(process)
            conn.send(("done", slot.task_id, used - reported))  # the worker's and its policy's CPU since the last
            reported = used

    while True:
        while len(slots) < lockstep and (not slots or conn.poll()):
            message = conn.recv()
            if message is None:
                return
            task_id, task = message
            index = min(set(range(lockstep)) - set(slots))
            slots[index] = Slot(index, task_id, task, submission, ledger)
            advance(slots[index], None)
        actions = {}
        for batch in _batches([slots[i] for i in sorted(slots)]):
            message = protocol.encode_batch([(slot.index, slot.request) for slot in batch])
            actions.update(zip((slot.index for slot in batch), ledger.request(batch, message, "actions"), strict=True))
        for index, action in actions.items():
            advance(slots[index], action)


def _batches(slots: list[Slot]) -> Iterator[list[Slot]]:
    """The slots' decisions in as few batches as fit a request each (:data:`protocol.MAX_REQUEST`)."""
    batch, size = [], 1 + protocol.BATCH_HEAD.size + protocol.HEADER.size
    for slot in slots:
        more = protocol.ENTRY_HEAD.size + math.ceil((len(slot.request) - protocol.HEADER.size) / 8) * 8
        if batch and size + more > protocol.MAX_REQUEST:
            yield batch
            batch, size = [], 1 + protocol.BATCH_HEAD.size + protocol.HEADER.size
        batch.append(slot)
        size += more
    if batch:
        yield batch


def _cpu_seconds_used(process: PolicyProcess) -> float:
    """[s] CPU time of this worker and of its policy process's tree."""
    used = resource.getrusage(resource.RUSAGE_SELF)
    return used.ru_utime + used.ru_stime + process.cpu_seconds()


class TaskFailed(Exception):
    """The submission failed in task ``task_id`` (None: in none known): ``message`` says how."""

    def __init__(self, task_id: int | None, message: str):
        super().__init__(message)
        self.task_id, self.message = task_id, message
