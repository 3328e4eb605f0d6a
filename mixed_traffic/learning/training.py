"""Training an ego learner: epochs (episodes), records written as they go, resumable checkpoints.

A run folder holds:

| file            | what                                                                        |
|-----------------|-----------------------------------------------------------------------------|
| ``run.json``    | what was asked (agent, scenario, seed, epochs, options), learner_settings  |
| ``epochs.jsonl``| one JSON line per training epoch, appended as each ends                      |
| ``evals.jsonl`` | one JSON line per greedy evaluation episode (every ``eval_every`` epochs)    |
| ``checkpoint.pt``| everything needed to resume, rewritten atomically (see below)              |
| ``model.pt``    | the final weights only (small: what a submission ships)                      |
| ``summary.json``| the run's figures, written at the end                                       |
| ``run.lock``    | locked by the process training into the folder, which it names              |

A run killed at any moment resumes with ``resume=True`` from its last checkpoint: the
record files are checked against what the checkpoint saw of them (bytes, whole lines,
records; a file cut or edited since is refused, never appended to), cut back to it, and
the epochs after it are played again, exactly as before (resuming is exact), so no
completed epoch's record is lost and none is written twice. A run without a checkpoint
yet trains again from epoch 0, its record files emptied. The settings that decide the
records must be the run's own (:data:`RECORD_SHAPING`); ``epochs`` may grow. The
checkpoint is rewritten after an epoch once ``checkpoint_seconds`` have passed since the
last one (30 s; 0: after every epoch), after every evaluation, at a stop (SIGINT,
SIGTERM: :meth:`Run.run`) and at the end: with a full replay buffer it is ~10 MB and
~0.1 s to write, which after every epoch would be a fifth of a reproduction's time.
Checkpoints hold tensors and plain values only and load with
``torch.load(weights_only=True)``. The folder is locked (``run.lock``) by the process
training into it. docs/training.md says how to recover from each fault.

Seeds: training epoch ``e`` of seed ``s`` resets the env with ``s * 100_000 + e``;
evaluation episodes use ``EVAL_SEED_BASE + s * 1_000 + i`` (never a training seed).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

import mixed_traffic
from mixed_traffic.common import provenance
from mixed_traffic.common.actions import HOLD, KEEP, action_index
from mixed_traffic.common.fileio import (
    FolderBusy,
    FolderLock,
    atomic_write,
    atomic_write_text,
    naming,
    remove_temporaries,
)
from mixed_traffic.learner import (
    CheckpointError,
    Learner,
    Transition,
    make_learner,
    read_checkpoint,
    torch_threads,
)

EVAL_SEED_BASE = 1_000_000_000
TRAIN_SEED_STRIDE = 100_000
log = logging.getLogger(__name__)


class RunError(RuntimeError):
    """A run folder that cannot be used as asked (exists already, nothing to resume, other run)."""


@dataclass(frozen=True)
class RunConfig:
    agent: str
    scenario: str = "paper-two-lane"
    epochs: int = 1500
    seed: int = 0
    eval_every: int = 50  # epochs between greedy evaluations
    eval_episodes: int = 3
    device: str = "cpu"
    checkpoint_seconds: float = 30.0  # rewrite checkpoint.pt at most this often (0: after every epoch)
    threads: int = 1  # torch CPU threads while training (1: bit-reproducible, see learner.torch_threads)
    num_envs: int = 1  # episodes played at once (> 1: in rounds, on mixed_traffic.vector_env; see Run)
    vector_mode: str = "sync"  # with num_envs > 1: "sync" (this process) or "async" (a process per env)
    options: dict = field(default_factory=dict)  # passed to the learner
    variant: str = ""  # a name for this configuration in tables and figures (mixed_traffic.learning.reproduce.VARIANTS)

    def __post_init__(self):
        for name in ("epochs", "eval_every", "eval_episodes", "threads", "num_envs"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise RunError(f"{name} must be a whole number of at least 1, got {value!r}")
        if self.checkpoint_seconds < 0:
            raise RunError(f"checkpoint_seconds must be 0 or more, got {self.checkpoint_seconds!r}")
        if self.vector_mode not in ("sync", "async"):
            raise RunError(f"vector_mode must be 'sync' or 'async', got {self.vector_mode!r}")
        if self.eval_every % self.num_envs:
            raise RunError(
                f"eval_every ({self.eval_every}) must be a multiple of num_envs ({self.num_envs}): "
                "evaluations happen between rounds of num_envs epochs"
            )


def train_seed(seed: int, epoch: int) -> int:
    return seed * TRAIN_SEED_STRIDE + epoch


def eval_seed(seed: int, episode: int) -> int:
    return EVAL_SEED_BASE + seed * 1_000 + episode


def outcome_of(info: dict, truncated: bool) -> str:
    if info["collision"]:
        return "collision"
    if info["off_road"]:
        return "off-road"
    if info["reached_end"]:
        return "reached-end"
    return "time-limit" if truncated else "running"


def play_episode(env, learner: Learner, seed: int, explore: bool) -> dict[str, Any]:
    """One episode; while exploring the learner observes and updates after every decision."""
    observation, info = env.reset(seed=seed)
    total, steps, speeds = 0.0, 0, 0.0
    terminated = truncated = False
    while not (terminated or truncated):
        action = learner.act(observation, env.snapshot(), explore=explore)
        env.ego_brake_deceleration = learner.brake_deceleration()
        next_observation, reward, terminated, truncated, info = env.step(action)
        if explore:
            learner.observe(Transition(observation, action, reward, next_observation, terminated))
            learner.update()
        observation = next_observation
        total += reward
        speeds += info["speed"]
        steps += 1
    return episode_result(total, steps, speeds, info, truncated)


def episode_result(total: float, steps: int, speeds: float, info: dict, truncated: bool) -> dict[str, Any]:
    """An episode's record from its summed rewards and speeds and its last info."""
    return {
        "return": round(total, 6),
        "steps": steps,
        "outcome": outcome_of(info, truncated),
        "collision": info["collision"],
        "collided_with": info["collided_with"],
        "off_road": info["off_road"],
        "progress": round(info["progress"], 6),
        "mean_speed": round(speeds / max(steps, 1), 6),
        "final_speed": round(info["speed"], 6),
    }


IDLE_ACTION = action_index(KEEP, HOLD)  # what a sub-env whose epoch has ended is sent until the round ends


def play_round(envs, learner: Learner, seeds: list[int]) -> list[dict[str, Any]]:
    """Training epochs side by side, epoch ``i`` on sub-env ``i`` of ``envs`` reset with
    ``seeds[i]``, until every one has ended; returns their results in order.

    ``envs`` is a :func:`mixed_traffic.vector_env` with autoreset disabled. Each decision,
    every sub-env still in its epoch acts (``env_index=i``), then the learner observes and
    updates once per transition, sub-env by sub-env, as one env would in turn. A sub-env
    whose epoch has ended (or that has none: ``len(seeds) < num_envs``) plays on unseeded,
    unrecorded episodes with :data:`IDLE_ACTION` until the round ends, since a vector env
    steps all its sub-envs together.
    """
    n, count = len(seeds), envs.num_envs
    observations, _ = envs.reset(seed=[*seeds, *([None] * (count - n))])
    totals, steps, speeds = [0.0] * n, [0] * n, [0.0] * n
    ended: list[tuple[dict, bool] | None] = [None] * n
    playing = list(range(n))
    brakes: list[float | None] = [None] * count  # each sub-env's ego_brake_deceleration as last set
    while playing:
        snapshots = envs.call("snapshot")
        actions = np.full(count, IDLE_ACTION)
        asked: list[float | None] = [None] * count
        for i in playing:
            actions[i] = learner.act(observations[i], snapshots[i], explore=True, env_index=i)
            asked[i] = learner.brake_deceleration(env_index=i)
        if asked != brakes:  # (set only on a change: with async sub-envs each call is a round trip)
            envs.set_attr("ego_brake_deceleration", asked)
            brakes = asked
        next_observations, rewards, terminated, truncated, infos = envs.step(actions)
        for i in playing:
            reward = float(rewards[i])
            transition = Transition(observations[i], int(actions[i]), reward, next_observations[i], bool(terminated[i]))
            learner.observe(transition, env_index=i)
            learner.update()
            totals[i] += reward
            speeds[i] += float(infos["speed"][i])
            steps[i] += 1
            if terminated[i] or truncated[i]:
                ended[i] = (_sub_env_info(infos, i), bool(truncated[i]))
        playing = [i for i in playing if ended[i] is None]
        done = terminated | truncated
        if playing and done.any():
            restarted, _ = envs.reset(options={"reset_mask": done})
            next_observations = np.where(done[:, None], restarted, next_observations)
        observations = next_observations
    return [episode_result(totals[i], steps[i], speeds[i], *ended[i]) for i in range(n)]


def _sub_env_info(infos: dict, i: int) -> dict[str, Any]:
    """Sub-env ``i``'s info from Gymnasium's batched infos, as plain Python values."""
    return {
        "collision": bool(infos["collision"][i]),
        "collided_with": [str(name) for name in infos["collided_with"][i]],
        "off_road": bool(infos["off_road"][i]),
        "reached_end": bool(infos["reached_end"][i]),
        "progress": float(infos["progress"][i]),
        "speed": float(infos["speed"][i]),
    }


RUN_FILES = ("run.json", "epochs.jsonl", "evals.jsonl", "checkpoint.pt", "model.pt", "summary.json")
RECORD_FILES = ("epochs.jsonl", "evals.jsonl")
# What decides the records: a resumed run must be given the same, or its records would mix two runs.
RECORD_SHAPING = (
    "agent",
    "scenario",
    "seed",
    "num_envs",
    "eval_every",
    "eval_episodes",
    "options",
    "threads",
    "vector_mode",
)
CONFIG_DEFAULTS = {
    f.name: f.default if f.default is not MISSING else f.default_factory()
    for f in fields(RunConfig)
    if f.default is not MISSING or f.default_factory is not MISSING
}
START_AFRESH = "delete checkpoint.pt and resume with --resume to train again from epoch 0"


class RunInterrupted(RunError):
    """SIGINT or SIGTERM stopped a run at a safe point, after saving its checkpoint."""

    def __init__(self, message: str, signum: int):
        super().__init__(message)
        self.signum = signum

    def __reduce__(self):  # from a worker process back to its parent
        return type(self), (str(self), self.signum)


def pinned_supervisor(folder: Path, options: dict) -> dict:
    """``options`` for resuming the run in ``folder``: a run whose supervisor was made before
    its driver model was a setting assumed the parameters its scenario's MVs share, and goes
    on doing so (``driver_model = "scenario"``) unless ``options`` say otherwise."""
    try:
        trained = json.loads((folder / "run.json").read_text(encoding="utf-8"))["learner_settings"]["supervisor"]
    except (OSError, ValueError, KeyError, TypeError):
        return dict(options)
    if not isinstance(trained, dict) or "driver_model" in trained:
        return dict(options)
    supervisor = dict(options.get("supervisor") or {})
    supervisor.setdefault("driver_model", "scenario")
    return {**options, "supervisor": supervisor}


class Run:
    """One training run in one folder, which it locks (:class:`~mixed_traffic.common.fileio.FolderLock`)
    from construction until :meth:`run` returns or :meth:`close`."""

    def __init__(self, folder: str | os.PathLike, config: RunConfig, resume: bool = False, progress: bool = False):
        self.folder = Path(folder)
        self.config = config
        self.progress = progress
        self.checkpoint = self.folder / "checkpoint.pt"
        self.env = mixed_traffic.ego_env(config.scenario)
        self.eval_env = mixed_traffic.ego_env(config.scenario)
        options = dict(config.options) if not resume else pinned_supervisor(self.folder, config.options)
        if config.device != "cpu":  # learners without a device (random, cruise...) run on the CPU
            options["device"] = config.device
        try:
            self.learner = make_learner(config.agent, self.env.scenario, seed=config.seed, **options)
        except TypeError as error:  # an option the learner does not take
            raise RunError(f"{config.agent} cannot be made with {sorted(options)}: {error}") from None
        except ValueError as error:  # an option's value it does not take
            raise RunError(f"{config.agent}: {error}") from None
        self.envs = None  # with num_envs > 1, while running: the vector env the rounds are played on
        if config.num_envs > 1 and not self.learner.many_envs:
            raise RunError(
                f"{config.agent} plays one episode at a time (its learner does not set many_envs): "
                "train it with num_envs=1"
            )
        self.loop = {
            "epochs_done": 0,
            "offsets": {name: 0 for name in RECORD_FILES},  # bytes of each record file the checkpoint has seen
            "lines": {name: 0 for name in RECORD_FILES},  # and their records
            "wall_seconds": 0.0,
            "cpu_seconds": 0.0,
            "collisions": 0,
            "off_roads": 0,
            "last_eval_return": None,
        }
        self.environment = provenance.environment()
        self._stop: int | None = None  # the signal that asked the run to stop at the next safe point
        if resume and not self.folder.is_dir():
            raise RunError(f"nothing to resume in {self.folder}: no such folder (start without --resume)")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise naming(error, self.folder) from None
        self._lock = FolderLock(self.folder)
        try:
            self._lock.acquire()
        except FolderBusy as busy:
            raise RunError(f"{busy}: a run folder takes one trainer at a time; wait for it to end or stop it") from None
        try:
            for path in remove_temporaries(self.folder):
                log.info("removed %s, left by a killed write", path)
            if resume:
                self._resume()
            else:
                self._start()
        except BaseException:
            self.close()
            raise
        self._saved_at = time.perf_counter()
        self._saved_epochs: int | None = None  # epochs_done at the last checkpoint this process wrote

    def close(self) -> None:
        """Release the folder's lock (:meth:`run` does it when it returns or raises)."""
        self._lock.release()

    def _start(self) -> None:
        held = [name for name in RUN_FILES if (self.folder / name).exists()]
        if held:
            raise RunError(
                f"{self.folder} already holds a run ({', '.join(held)}); "
                "resume it with --resume or choose another --out"
            )
        write_json(self.folder / "run.json", self._run_record(self.environment))

    def _resume(self) -> None:
        run_json = self.folder / "run.json"
        held = [name for name in RUN_FILES if (self.folder / name).exists()]
        if not held:
            raise RunError(f"nothing to resume in {self.folder}: no run.json (start without --resume)")
        try:
            asked = json.loads(run_json.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise RunError(
                f"cannot resume {self.folder}: {run_json} is missing (it holds {', '.join(held)}); "
                "restore it from a copy, or start afresh with another --out"
            ) from None
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise RunError(f"cannot resume {self.folder}: {run_json} is not valid JSON ({error})") from None
        if not isinstance(asked, dict):
            raise RunError(f"cannot resume {self.folder}: {run_json} is not a JSON object")
        self._check_settings(asked)
        if self.checkpoint.exists():
            saved = read_checkpoint(self.checkpoint, advice=f"restore it from a copy, or {START_AFRESH}")
            try:
                self.learner.load_state_dict(saved["learner"])
                loop = saved["loop"]
                loop.setdefault("lines", {})  # checkpoints from before the line counts
            except (KeyError, TypeError, ValueError, RuntimeError) as error:
                raise CheckpointError(
                    f"checkpoint {self.checkpoint} does not fit a {self.config.agent} run ({error}); {START_AFRESH}"
                ) from None
            self._check_records(loop)
            self.loop = loop
            log.info("resuming %s at epoch %d", self.folder, loop["epochs_done"])
        else:  # killed before its first checkpoint, or the checkpoint deleted: the run starts again
            for name in RECORD_FILES:
                self._cut(name, 0)
            for name in ("model.pt", "summary.json"):
                (self.folder / name).unlink(missing_ok=True)
            log.warning("no checkpoint.pt in %s: training it again from epoch 0", self.folder)
        if self.config.epochs > asked.get("epochs", 0):
            (self.folder / "summary.json").unlink(missing_ok=True)  # rewritten when the longer run ends
        if asked.get("learner_settings") not in (None, self.learner.settings()):
            changed = differences(asked["learner_settings"], self.learner.settings(), "learner_settings")
            log.warning("resuming %s with other learner settings: %s", self.folder, "; ".join(changed))
        write_json(run_json, self._run_record(asked.get("environment", self.environment)))

    def _run_record(self, environment: dict) -> dict:
        """run.json: what was asked, the learner's settings with its defaults resolved, the environment."""
        return {**asdict(self.config), "learner_settings": self.learner.settings(), "environment": environment}

    def _check_settings(self, asked: dict) -> None:
        """Refuse a resume whose settings would change the records; ``epochs`` may only grow."""
        for key in RECORD_SHAPING:
            before = asked.get(key, CONFIG_DEFAULTS.get(key))  # runs from before a setting had its default
            now = json.loads(json.dumps(getattr(self.config, key)))  # as run.json holds it
            if before != now:
                raise RunError(
                    f"{self.folder} holds a run with {key} = {before!r}, not {now!r}: resume it with the "
                    "settings in its run.json, or train into another --out"
                )
        if self.config.epochs < asked.get("epochs", 0):
            raise RunError(
                f"{self.folder} holds a run of {asked['epochs']} epochs: resuming may keep or grow that, "
                f"not shrink it to {self.config.epochs}"
            )
        if asked.get("environment") not in (None, self.environment):
            changed = differences(asked["environment"], self.environment)
            log.warning("resuming %s in another environment than it started in: %s", self.folder, "; ".join(changed))

    def _check_records(self, loop: dict) -> None:
        """Check each record file against what the checkpoint saw of it (bytes, whole lines,
        records), then cut what it had not seen; refuse what cannot be repaired."""
        for name, size in loop["offsets"].items():
            path = self.folder / name
            expected = loop["lines"].get(name, loop["epochs_done"] if name == "epochs.jsonl" else None)
            try:
                with open(path, "rb") as handle:
                    seen = handle.read(size)
            except FileNotFoundError:
                seen = b""
            except OSError as error:
                raise naming(error, path) from None
            problem = None
            if len(seen) < size:
                problem = f"it holds {len(seen)} bytes of the {size} the checkpoint has seen"
            elif size and not seen.endswith(b"\n"):
                problem = "the last record the checkpoint has seen is not whole"
            else:
                lines = seen.splitlines()
                broken = next((i for i, line in enumerate(lines) if not _is_record(line)), None)
                if broken is not None:
                    problem = f"line {broken + 1} is not a whole JSON record"
                elif expected is not None and len(lines) != expected:
                    problem = f"it holds {len(lines)} records where the checkpoint has seen {expected}"
            if problem:
                raise RunError(
                    f"cannot resume {self.folder}: {path} does not match checkpoint.pt ({problem}); "
                    f"restore the file from a copy, or {START_AFRESH}"
                )
            loop["lines"][name] = len(seen.splitlines())  # (checkpoints from before the counts had none)
            self._cut(name, size)  # drop what the checkpoint had not seen

    def _cut(self, name: str, size: int) -> None:
        path = self.folder / name
        try:
            if path.exists() and path.stat().st_size > size:
                with open(path, "r+b") as handle:
                    handle.truncate(size)
        except OSError as error:
            raise naming(error, path) from None

    def _append(self, name: str, records: list[dict]) -> None:
        path = self.folder / name
        try:
            with open(path, "a", encoding="utf-8") as handle:
                for record in records:
                    handle.write(json.dumps(record) + "\n")
                handle.flush()  # against a killed process; no fsync: one every epoch costs more than it buys
            self.loop["offsets"][name] = path.stat().st_size
        except OSError as error:  # a full disk: what was written past the offset is cut on resume
            raise naming(error, path) from None
        self.loop["lines"][name] = self.loop["lines"].get(name, 0) + len(records)

    def _save_checkpoint(self) -> None:
        import torch

        state = {"learner": self.learner.state_dict(full=True), "loop": self.loop}
        atomic_write(self.checkpoint, lambda handle: torch.save(state, handle), sync=False)
        self._saved_at = time.perf_counter()
        self._saved_epochs = self.loop["epochs_done"]

    def evaluate(self, epoch: int) -> list[dict]:
        records = []
        for i in range(self.config.eval_episodes):
            seed = eval_seed(self.config.seed, i)
            record = {
                "epoch": epoch,
                "episode": i,
                "seed": seed,
                **play_episode(self.eval_env, self.learner, seed, False),
            }
            records.append(record)
        return records

    def run(self) -> dict:
        """Train to ``config.epochs`` and return the summary. SIGINT or SIGTERM (in the main
        thread) stop the run at the next safe point, the end of a round, with a checkpoint
        saved: :class:`RunInterrupted` (a second SIGINT stops at once, as a kill would)."""
        cfg = self.config
        bar = None
        try:
            with self._stopping_on_signals():
                if self.progress:
                    from tqdm import tqdm

                    bar = tqdm(
                        total=cfg.epochs,
                        initial=self.loop["epochs_done"],
                        desc=f"{cfg.agent} seed {cfg.seed}",
                        unit="epoch",
                        dynamic_ncols=True,
                    )
                if cfg.num_envs > 1:
                    from gymnasium.vector import AutoresetMode

                    self.envs = mixed_traffic.vector_env(
                        cfg.num_envs,
                        cfg.scenario,
                        cfg.vector_mode,
                        mv_infos=False,
                        autoreset_mode=AutoresetMode.DISABLED,
                    )
                with torch_threads(cfg.threads):
                    while self.loop["epochs_done"] < cfg.epochs:
                        self._one_round(bar)
                        if self._stop is not None and self.loop["epochs_done"] < cfg.epochs:
                            self._stopped()
                if bar is not None:
                    bar.close()
                    bar = None
                return self._finish()
        finally:
            if bar is not None:
                bar.close()
            if self.envs is not None:
                self.envs.close()
                self.envs = None
            self.close()

    def _stopped(self) -> None:
        if self._saved_epochs != self.loop["epochs_done"]:
            self._save_checkpoint()
        name = signal.Signals(self._stop).name
        raise RunInterrupted(
            f"stopped by {name} after epoch {self.loop['epochs_done']} of {self.config.epochs}, "
            f"checkpoint saved: resume with --resume (in {self.folder})",
            self._stop,
        )

    @contextmanager
    def _stopping_on_signals(self):
        """SIGINT and SIGTERM ask the run to stop at the next safe point (signal handlers can
        only be set from the main thread: elsewhere the signals keep their handlers)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return

        def stop(signum, frame):
            if signum == signal.SIGINT and self._stop == signal.SIGINT:
                raise KeyboardInterrupt  # asked twice: at once, as after a kill (resume is exact)
            self._stop = self._stop or signum

        with signals_handled_by(stop):
            yield

    def _one_round(self, bar) -> None:
        """num_envs epochs (fewer in the last round): one on the env, or one per sub-env."""
        cfg, loop = self.config, self.loop
        epochs = range(loop["epochs_done"], min(loop["epochs_done"] + cfg.num_envs, cfg.epochs))
        started, cpu_started = time.perf_counter(), time.process_time()
        # which sub-env, for learners that play several (one env: no env_index, as any learner takes)
        per_env = [{"env_index": i} if self.envs is not None else {} for i in range(len(epochs))]
        for epoch, env in zip(epochs, per_env, strict=True):
            self.learner.begin_epoch(epoch, **env)
        seeds = [train_seed(cfg.seed, epoch) for epoch in epochs]
        if self.envs is None:
            results = [play_episode(self.env, self.learner, seeds[0], True)]
        else:
            results = play_round(self.envs, self.learner, seeds)
        records = []
        for epoch, seed, result, env in zip(epochs, seeds, results, per_env, strict=True):
            record = {"epoch": epoch, "seed": seed, **result, **self.learner.epoch_stats(**env)}
            record.setdefault("interventions", 0)
            records.append(record)
        # Evaluate if due, time, count, append the records, checkpoint if due, show progress.
        last = records[-1]["epoch"]
        evals = self.evaluate(last) if (last + 1) % cfg.eval_every == 0 or last + 1 == cfg.epochs else []
        seconds = time.perf_counter() - started
        loop["wall_seconds"] += seconds
        loop["cpu_seconds"] = loop.get("cpu_seconds", 0.0) + time.process_time() - cpu_started
        for record in records:  # a round's epochs share its time
            record["seconds"] = round(seconds / len(records), 4)
            record["wall_time"] = round(loop["wall_seconds"], 3)
            loop["collisions"] += int(record["collision"])
            loop["off_roads"] += int(record["off_road"])
        self._append("epochs.jsonl", records)
        if evals:
            self._append("evals.jsonl", evals)
            loop["last_eval_return"] = sum(e["return"] for e in evals) / len(evals)
        loop["epochs_done"] = last + 1
        if evals or time.perf_counter() - self._saved_at >= cfg.checkpoint_seconds or last + 1 == cfg.epochs:
            self._save_checkpoint()
        if bar is not None:
            bar.set_postfix(
                collisions=loop["collisions"],
                ret=f"{records[-1]['return']:.0f}",
                eps=f"{records[-1].get('epsilon', 0):.2f}",
                refresh=False,
            )
            bar.update(len(records))

    def _finish(self) -> dict:
        cfg, loop = self.config, self.loop
        self.learner.save(self.folder / "model.pt", full=False)
        summary = {
            "agent": cfg.agent,
            "scenario": cfg.scenario,
            "seed": cfg.seed,
            "epochs": loop["epochs_done"],
            "training_collisions": loop["collisions"],
            "collision_ratio": loop["collisions"] / max(loop["epochs_done"], 1),
            "training_off_roads": loop["off_roads"],
            "off_road_ratio": loop["off_roads"] / max(loop["epochs_done"], 1),
            "final_eval_return": loop["last_eval_return"],
            "wall_seconds": round(loop["wall_seconds"], 3),
            "cpu_seconds": round(loop.get("cpu_seconds", 0.0), 3),  # this process's: what the wall time is when idle
            "device": cfg.device,
            "learner_settings": self.learner.settings(),
            "version": mixed_traffic.__version__,
            "environment": self.environment,
        }
        write_json(self.folder / "summary.json", summary)
        return summary


def train(
    folder,
    agent: str,
    scenario: str = "paper-two-lane",
    epochs: int = 1500,
    seed: int = 0,
    resume: bool = False,
    progress: bool = False,
    **settings,
) -> dict:
    """Train ``agent`` and return its summary; see the module docstring for the folder."""
    config = RunConfig(agent=agent, scenario=scenario, epochs=epochs, seed=seed, **settings)
    return Run(folder, config, resume=resume, progress=progress).run()


def _is_record(line: bytes) -> bool:
    try:
        return isinstance(json.loads(line), dict)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return False


def differences(before, now, prefix: str = "") -> list[str]:
    """``key: before -> now`` for each leaf of two nested dicts that differs."""
    if not (isinstance(before, dict) and isinstance(now, dict)):
        return [] if before == now else [f"{prefix or 'environment'}: {before!r} -> {now!r}"]
    changed = []
    for key in sorted(set(before) | set(now), key=str):
        changed += differences(before.get(key), now.get(key), f"{prefix}.{key}" if prefix else str(key))
    return changed


@contextmanager
def signals_handled_by(handler, signums=(signal.SIGINT, signal.SIGTERM)):
    """Run the block with ``handler`` for ``signums``, then give them back their handlers."""
    before = {signum: signal.getsignal(signum) for signum in signums}
    for signum in signums:
        signal.signal(signum, handler)
    try:
        yield
    finally:
        for signum, previous in before.items():
            signal.signal(signum, previous if previous is not None else signal.SIG_DFL)


def write_json(path: Path, data) -> None:
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def read_jsonl(path: str | os.PathLike) -> list[dict]:
    """The records of a JSON-lines file; a partly written last line (a killed run) is skipped."""
    records = []
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return records
