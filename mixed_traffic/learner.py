"""The ego learner interface, and the registry that finds learners by name.

A learner is what the training loop (:mod:`mixed_traffic.learning.training`) and the benchmark's
evaluation drive. They call, per decision::

    action = learner.act(observation, snapshot, explore=True)   # snapshot: env.snapshot()
    env.ego_brake_deceleration = learner.brake_deceleration()  # None but for a harder brake
    ...env.step(action)...
    learner.observe(Transition(observation, action, reward, next_observation, terminated))
    learner.update()

and per epoch ``begin_epoch(epoch)`` / ``epoch_stats()``. A learner that sets
``many_envs = True`` can play several episodes at once (``train(..., num_envs=N)``): the
loop then passes ``env_index=i`` (0 to N - 1) to ``act``, ``observe``, ``begin_epoch`` and
``epoch_stats``, so that what it keeps per episode is kept per env.

The benchmark builds one learner per task and may play several tasks side by side in one
process (``evaluate --lockstep K``); a learner class may define the classmethod
``act_batch(learners, observations, snapshots, explore=False)``, which then answers for
all of them at once (one action per learner, in order, what each ``act`` would return).

``save(path)`` / ``load(path)``
write and read the learner's state as tensors and plain numbers only, so a checkpoint
loads with ``torch.load(weights_only=True)`` and never runs code.

Learners are found by name through the ``mixed_traffic.learners`` entry-point group::

    [project.entry-points."mixed_traffic.learners"]
    my-learner = "my_package.module:MyLearner"

``MyLearner(scenario, seed=0, **options)`` must subclass :class:`Learner`.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from contextlib import contextmanager
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

import numpy as np

from mixed_traffic.common.fileio import atomic_write
from mixed_traffic.env.snapshot import TrafficSnapshot
from mixed_traffic.scenarios import Scenario

ENTRY_POINT_GROUP = "mixed_traffic.learners"

# Matrix products give the same bits on every x86-64 CPU: torch's CPU builds multiply
# through MKL, which picks its code by processor (AVX-512 on one, AVX2 on another, other
# code again on AMD), and a last-bit difference in a Q-value changes a greedy action and
# then the whole run. MKL's "compatible" branch is the same code everywhere (about 15%
# slower training). It must be set before MKL's first product; a user who sets MKL_CBWR
# (AUTO: fastest) keeps theirs. See docs/reproducibility.md.
os.environ.setdefault("MKL_CBWR", "COMPATIBLE")


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read: missing, truncated, corrupted or of another learner."""


@dataclass(frozen=True)
class Transition:
    observation: np.ndarray  # (12,) float32
    action: int  # the action the env carried out
    reward: float
    next_observation: np.ndarray  # (12,) float32
    terminated: bool  # ends bootstrapping; a truncation does not


class Learner(ABC):
    """An ego policy that can learn. Subclasses set ``name`` and implement ``act``."""

    name: str = "learner"
    many_envs: bool = False  # True: act/observe/begin_epoch/epoch_stats take env_index (several episodes at once)

    def __init__(self, scenario: Scenario, seed: int = 0):
        self.scenario = scenario
        self.seed = seed

    @abstractmethod
    def act(self, observation: np.ndarray, snapshot: TrafficSnapshot | None = None, explore: bool = False) -> int:
        """The action to send to the env; ``explore`` is True while training."""

    def brake_deceleration(self, env_index: int = 0) -> float | None:
        """[m/s^2] how hard the ego is to brake if the action ``act`` just gave (for env
        ``env_index``) brakes; None (the default): as the action does, at the scenario's
        ``acceleration``. The loops hand it to the env (``EgoEnv.ego_brake_deceleration``)."""
        return None

    def observe(self, transition: Transition) -> None:
        """Take in what the last action led to."""

    def update(self) -> dict[str, float]:
        """One learning step (a mini-batch update, say); returns metrics, possibly empty."""
        return {}

    def begin_epoch(self, epoch: int) -> None:
        """Called before each training epoch (one epoch = one episode), from 0."""

    def epoch_stats(self) -> dict[str, Any]:
        """Numbers to record for the epoch that just ended (``interventions``, ``epsilon``...)."""
        return {}

    def settings(self) -> dict[str, Any]:
        """What decides this learner's behaviour, its defaults resolved, as plain JSON values
        (a training run records them in run.json and summary.json)."""
        return {}

    def state_dict(self, full: bool = True) -> dict[str, Any]:
        """Tensors and plain values only. ``full=False``: just what acting needs (weights)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""

    def save(self, path: str | os.PathLike, full: bool = False) -> None:
        """Write the state atomically (a temporary file, then a rename)."""
        import torch

        state = {"learner": self.name, "state": self.state_dict(full=full)}
        atomic_write(path, lambda handle: torch.save(state, handle))

    def load(self, path: str | os.PathLike) -> None:
        """Read a state written by :meth:`save`; a bad file raises :class:`CheckpointError`."""
        saved = read_checkpoint(path)
        if not isinstance(saved, dict) or "state" not in saved:
            raise CheckpointError(f"{path} is not a mixed-traffic learner checkpoint")
        if saved.get("learner") != self.name:
            raise CheckpointError(f"{path} holds a {saved.get('learner')!r} learner, not {self.name!r}")
        try:
            self.load_state_dict(saved["state"])
        except (KeyError, RuntimeError, ValueError, TypeError) as error:
            raise CheckpointError(f"{path} does not fit this learner: {error}") from None


@contextmanager
def torch_threads(threads: int):
    """Run the block with ``threads`` torch CPU threads, then restore the previous count.

    Training is bit-reproducible for a seed with one thread (the default of every training
    path: ``train``, ``reproduce``, the benchmark's training track). With more, MKL's
    threaded matrix products may add partial sums in another order from run to run on some
    machines; for networks this small one thread is also the fastest.
    """
    import torch

    if threads < 1:
        raise ValueError(f"threads must be at least 1, got {threads}")
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def read_checkpoint(
    path: str | os.PathLike, advice: str = "delete it to start afresh, or restore it from a copy"
) -> Any:
    """``torch.load(path, weights_only=True)``, with one clear error for any bad file; ``advice``
    ends the error for a corrupted file (what the reader can do about it)."""
    import pickle
    import zipfile

    import torch

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        return torch.load(path, weights_only=True, map_location="cpu")
    except PermissionError as error:
        raise CheckpointError(f"checkpoint {path} cannot be read: {error.strerror or error}") from None
    except (RuntimeError, EOFError, ValueError, OSError, pickle.UnpicklingError, zipfile.BadZipFile) as error:
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise CheckpointError(f"checkpoint {path} is truncated or corrupted ({reason[:200]}); {advice}") from None


def learner_names() -> list[str]:
    return sorted(ep.name for ep in entry_points(group=ENTRY_POINT_GROUP))


def learner_class(name: str) -> type[Learner]:
    found = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    if not found:
        raise ValueError(f"unknown learner {name!r}; installed learners: {', '.join(learner_names()) or 'none'}")
    cls = found[0].load()
    if not (isinstance(cls, type) and issubclass(cls, Learner)):
        raise TypeError(f"entry point {name!r} ({found[0].value}) is not a mixed_traffic.learner.Learner subclass")
    return cls


def make_learner(name: str, scenario: Scenario, seed: int = 0, **options) -> Learner:
    """A learner by its registered name (``ddqn``, ``safe-ddqn``, ...)."""
    return learner_class(name)(scenario, seed=seed, **options)
