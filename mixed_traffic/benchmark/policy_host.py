"""The program a submission's policy runs in (:func:`main`, with the arguments below).

Started by :class:`mixed_traffic.benchmark.sandbox.PolicyProcess` (inside bubblewrap,
unless the run is unsandboxed). Before any submitted code is imported it gives up root
(``--uid``), caps its resources for itself and every process it starts (address space,
processes, file size, open files, no core dumps) and imports the harness's own modules;
then it answers the requests of :mod:`~mixed_traffic.benchmark.protocol` on two file
descriptors, one at a time. It never sees the env, the seeds or the harness's objects:
only what each request carries. Everything in this process is the submission's to
change, so nothing here is trusted: the harness checks every reply.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
import sys


def _drop_root(uid: int) -> None:
    import ctypes
    import signal

    os.setgroups([])
    os.setgid(uid)
    os.setuid(uid)  # from root to another uid: every capability goes too
    if os.getuid() == 0 or os.geteuid() == 0:
        raise SystemExit("could not give up root")
    # A change of uid clears the parent-death signal bubblewrap set: set it again, so that
    # this process (and with it, as pid 1, its namespace) dies with bubblewrap.
    if ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0) != 0:  # PR_SET_PDEATHSIG
        raise SystemExit("could not set the parent-death signal")


def _limit(which: int, value: int) -> None:
    _, hard = resource.getrlimit(which)
    value = value if hard == resource.RLIM_INFINITY else min(value, hard)
    resource.setrlimit(which, (value, value))


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0][:300]}" if text else type(error).__name__


class Slot:
    """One lockstep slot's learner, its submission's agent and the road of its episode."""

    def __init__(self):
        self.learner = None
        self.agent: dict = {}
        self.road = None
        self.last = None  # (observation, action) of the decision before, while training


class Host:
    def __init__(self, read_fd: int, write_fd: int, submission_folder: str):
        self.read_fd, self.write_fd, self.folder = read_fd, write_fd, submission_folder
        self.slots: dict[int, Slot] = {}

    def serve(self) -> None:
        from mixed_traffic.benchmark import protocol

        os.write(self.write_fd, protocol.reply("ok"))  # ready: the harness's modules are imported
        while True:
            body = self._read()
            kind = body[:1]
            if kind == b"Q" or not body:
                return
            try:
                if kind == b"B":
                    answer = self._batch(body)
                elif kind == b"A":
                    answer = protocol.reply("action", self._act([(0, memoryview(body))])[0])
                else:
                    {b"T": self._task, b"E": self._episode, b"F": self._finish}[bytes(kind)](memoryview(body)[1:])
                    answer = protocol.reply("ok")
            except _SlotFailure as failure:
                answer = protocol.reply("error", _one_line(failure.__cause__))
            except BaseException as error:  # noqa: BLE001  (submitted code may raise anything)
                answer = protocol.reply("error", _one_line(error))
            os.write(self.write_fd, answer)

    def _read(self) -> bytearray:
        head = self._exactly(4)
        return self._exactly(int.from_bytes(head, "little")) if head else bytearray()

    def _exactly(self, n: int) -> bytearray:
        data = bytearray()
        while len(data) < n:
            chunk = os.read(self.read_fd, n - len(data))
            if not chunk:
                return bytearray()
            data += chunk
        return data

    def _task(self, body) -> None:
        from mixed_traffic.learner import Learner, make_learner
        from mixed_traffic.scenarios import load_scenario

        task = json.loads(bytes(body))
        slot = self.slots[task.get("slot", 0)] = Slot()  # a task's learner is new, whatever the slot held
        slot.agent = agent = task["agent"]
        scenario = load_scenario(task["scenario"])
        options = agent.get("options", {})
        if agent.get("learner"):
            slot.learner = make_learner(agent["learner"], scenario, seed=task["seed"], **options)
            return
        if self.folder not in sys.path:
            sys.path.insert(0, self.folder)
        module_name, class_name = agent["entry_point"].split(":")
        cls = getattr(importlib.import_module(module_name), class_name)
        if not (isinstance(cls, type) and issubclass(cls, Learner)):
            raise TypeError(f"entry point {agent['entry_point']} is not a mixed_traffic.learner.Learner subclass")
        slot.learner = cls(scenario, seed=task["seed"], **options)

    def _episode(self, body) -> None:
        from mixed_traffic.world.road import LaneEnd, Road

        episode = json.loads(bytes(body))
        slot = self.slots[episode.get("slot", 0)]
        length, lanes, width, shoulder, ends = episode["road"]
        slot.road = Road(length, lanes, width, shoulder, tuple(LaneEnd(lane, x) for lane, x in ends))
        slot.last = None
        checkpoint = slot.agent.get("checkpoint")
        if episode["epoch"] is not None:
            slot.learner.begin_epoch(episode["epoch"])
        elif isinstance(checkpoint, list):  # several, played in turn: the harness says which
            slot.learner.load(os.path.join(self.folder, checkpoint[episode["checkpoint"]]))
        elif checkpoint:
            slot.learner.load(os.path.join(self.folder, checkpoint))

    def _batch(self, body) -> bytes:
        from mixed_traffic.benchmark import protocol

        requests = protocol.decode_batch(body)
        try:
            return protocol.reply("actions", self._act(requests))
        except _SlotFailure as failure:
            return protocol.reply("failed", [failure.slot, _one_line(failure.__cause__)])

    def _act(self, requests) -> list[int]:
        """The actions of ``[(slot, act request)]``: each slot's learner takes in its last transition
        (training), then acts; through its class's ``act_batch`` where it has one."""
        from mixed_traffic.benchmark.episode import checked_action
        from mixed_traffic.benchmark.protocol import decode_act
        from mixed_traffic.env.observe import EGO_OBS_SIZE, MV_OBS_SIZE
        from mixed_traffic.env.snapshot import TrafficSnapshot

        slots, observations, snapshots, explores = [], [], [], []
        for index, body in requests:
            try:
                slot = self.slots[index]
                observation, (names, arrays, mv_observations, time), explore, transition = decode_act(
                    body, EGO_OBS_SIZE, MV_OBS_SIZE
                )
                if transition is not None:
                    self._learn(slot, *transition, observation)
            except BaseException as error:  # noqa: BLE001
                raise _SlotFailure(index) from error
            slots.append(slot)
            explores.append(explore)
            observations.append(observation)
            snapshots.append(TrafficSnapshot(names, slot.road, *arrays, mv_observations, time))
        learners = [slot.learner for slot in slots]
        batched = getattr(type(learners[0]), "act_batch", None)
        if batched is not None:
            try:
                actions = list(batched(learners, observations, snapshots, explore=explores[0]))
                if len(actions) != len(learners):
                    raise ValueError(f"act_batch() returned {len(actions)} actions for {len(learners)} episodes")
                actions = [checked_action(action) for action in actions]
            except BaseException as error:  # noqa: BLE001
                raise _SlotFailure(requests[0][0]) from error
        else:
            actions = []
            for (index, _), learner, observation, snapshot, explore in zip(
                requests, learners, observations, snapshots, explores, strict=True
            ):
                try:
                    actions.append(checked_action(learner.act(observation, snapshot, explore=explore)))
                except BaseException as error:  # noqa: BLE001
                    raise _SlotFailure(index) from error
        for slot, observation, action in zip(slots, observations, actions, strict=True):
            slot.last = (observation, action)
        return actions

    def _finish(self, body) -> None:
        from mixed_traffic.benchmark.protocol import decode_finish
        from mixed_traffic.env.observe import EGO_OBS_SIZE

        index, transition = decode_finish(body, EGO_OBS_SIZE)
        self._learn(self.slots[index], *transition)

    @staticmethod
    def _learn(slot: Slot, reward: float, terminated: bool, observation) -> None:
        from mixed_traffic.learner import Transition

        previous, action = slot.last
        slot.learner.observe(Transition(previous, action, reward, observation, terminated))
        slot.learner.update()


class _SlotFailure(Exception):
    """The submission failed in slot ``slot``: its error is the cause."""

    def __init__(self, slot: int):
        super().__init__(slot)
        self.slot = slot


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--read-fd", type=int, required=True)
    parser.add_argument("--write-fd", type=int, required=True)
    parser.add_argument("--submission", required=True, help="the submission's folder (read-only)")
    parser.add_argument("--uid", type=int, help="give up root for this uid first")
    parser.add_argument("--memory-mb", type=int, required=True)
    parser.add_argument("--processes", type=int, required=True, help="0: no limit")
    parser.add_argument("--file-mb", type=int, required=True)
    args = parser.parse_args()
    if args.uid is not None:
        _drop_root(args.uid)
    _limit(resource.RLIMIT_CORE, 0)
    _limit(resource.RLIMIT_NOFILE, 256)
    _limit(resource.RLIMIT_FSIZE, args.file_mb * 2**20)
    if args.processes:
        _limit(resource.RLIMIT_NPROC, args.processes)
    import torch

    import mixed_traffic  # noqa: F401  (the harness's modules, imported before the memory limit)
    import mixed_traffic.benchmark.episode  # noqa: F401
    import mixed_traffic.env.snapshot  # noqa: F401

    torch.set_num_threads(1)
    _limit(resource.RLIMIT_AS, args.memory_mb * 2**20)
    Host(args.read_fd, args.write_fd, args.submission).serve()


if __name__ == "__main__":
    main()
