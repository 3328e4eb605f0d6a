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


class Host:
    def __init__(self, read_fd: int, write_fd: int, submission_folder: str):
        self.read_fd, self.write_fd, self.folder = read_fd, write_fd, submission_folder
        self.learner = None
        self.agent: dict = {}
        self.road = None
        self.last = None  # (observation, action) of the decision before, while training

    def serve(self) -> None:
        from mixed_traffic.benchmark import protocol

        os.write(self.write_fd, protocol.reply("ok"))  # ready: the harness's modules are imported
        while True:
            body = self._read()
            kind = body[:1]
            if kind == b"Q" or not body:
                return
            try:
                if kind == b"A":
                    answer = protocol.reply("action", self._act(body))
                else:
                    {b"T": self._task, b"E": self._episode, b"F": self._finish}[bytes(kind)](memoryview(body)[1:])
                    answer = protocol.reply("ok")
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
        self.agent = task["agent"]
        scenario = load_scenario(task["scenario"])
        options = self.agent.get("options", {})
        if self.agent.get("learner"):
            self.learner = make_learner(self.agent["learner"], scenario, seed=task["seed"], **options)
            return
        if self.folder not in sys.path:
            sys.path.insert(0, self.folder)
        module_name, class_name = self.agent["entry_point"].split(":")
        cls = getattr(importlib.import_module(module_name), class_name)
        if not (isinstance(cls, type) and issubclass(cls, Learner)):
            raise TypeError(f"entry point {self.agent['entry_point']} is not a mixed_traffic.learner.Learner subclass")
        self.learner = cls(scenario, seed=task["seed"], **options)

    def _episode(self, body) -> None:
        from mixed_traffic.world.road import LaneEnd, Road

        episode = json.loads(bytes(body))
        length, lanes, width, shoulder, ends = episode["road"]
        self.road = Road(length, lanes, width, shoulder, tuple(LaneEnd(lane, x) for lane, x in ends))
        self.last = None
        checkpoint = self.agent.get("checkpoint")
        if episode["epoch"] is not None:
            self.learner.begin_epoch(episode["epoch"])
        elif isinstance(checkpoint, list):  # several, played in turn: the harness says which
            self.learner.load(os.path.join(self.folder, checkpoint[episode["checkpoint"]]))
        elif checkpoint:
            self.learner.load(os.path.join(self.folder, checkpoint))

    def _act(self, body) -> int:
        from mixed_traffic.benchmark.episode import checked_action
        from mixed_traffic.benchmark.protocol import decode_act
        from mixed_traffic.env.observe import EGO_OBS_SIZE, MV_OBS_SIZE
        from mixed_traffic.env.snapshot import TrafficSnapshot

        observation, (names, arrays, mv_observations, time), explore, transition = decode_act(
            body, EGO_OBS_SIZE, MV_OBS_SIZE
        )
        if transition is not None:
            self._learn(*transition, observation)
        snapshot = TrafficSnapshot(names, self.road, *arrays, mv_observations, time)
        action = checked_action(self.learner.act(observation, snapshot, explore=explore))
        self.last = (observation, action)
        return action

    def _finish(self, body) -> None:
        from mixed_traffic.benchmark.protocol import decode_finish
        from mixed_traffic.env.observe import EGO_OBS_SIZE

        self._learn(*decode_finish(body, EGO_OBS_SIZE))

    def _learn(self, reward: float, terminated: bool, observation) -> None:
        from mixed_traffic.learner import Transition

        previous, action = self.last
        self.learner.observe(Transition(previous, action, reward, observation, terminated))
        self.learner.update()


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
