"""Versioned evaluation suites: which scenarios, which seeds, how many episodes.

A suite is data: once published, its scenarios, seeds and episode counts never change
(a new suite gets a new version). Its seeds are the public development seeds; with a seed
key (:mod:`~mixed_traffic.benchmark.seeds`) the same episodes' seeds are held out instead,
derived from the key (:meth:`Suite.episode_seeds`, :meth:`Suite.epoch_seed`).
Public seeds start at :data:`SEED_BASE` = 10^10, above every
training seed (``seed * 100_000 + epoch``) and every in-training evaluation seed
(``10^9 + seed * 1_000 + episode``), so no training run has seen an evaluation episode.

Episodes: a scenario plays ``min_episodes`` seeds, then ``step_episodes`` more at a time
until the Wilson 95% interval of its ranking ratio (``ranking``: the collision ratio in v1,
the failure ratio, collisions and off-roads, from v2) is at most +-``target_half_width``
or it reaches ``episodes`` = 1000 seeds, where the interval is at most +-3.1 points (its
worst case, p = 0.5). The rule reads only results, so the seeds played do not depend on
the number of workers. A fixed scenario whose first ``probe_episodes`` seeds all give one
and the same episode (a deterministic policy) is scored as that one distinct episode:
more seeds would repeat it, not add information (see ``docs/benchmark.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

from mixed_traffic.benchmark.scoring import FAILURE_OUTCOMES
from mixed_traffic.benchmark.seeds import SeedKey
from mixed_traffic.scenarios import builtin_folder, builtin_names

SEED_BASE = 10**10  # first evaluation seed; training seeds stay far below
SCENARIO_SEED_STRIDE = 10**6  # seeds of the j-th scenario of a suite start at SEED_BASE + j * stride


class SuiteError(ValueError):
    """An unknown suite, or a suite that names a scenario this installation lacks."""


def _scenario_source(name: str, file: str | None) -> str:
    """What the env loads: the built-in scenario ``name``, or ``file`` in the built-in scenarios' folder."""
    return name if file is None else str(builtin_folder() / file)


@dataclass(frozen=True)
class SuiteScenario:
    name: str  # the scenario's name in results
    first_seed: int  # env seed of episode 0
    episodes: int  # seeds of the scenario: the most it plays
    file: str | None = None  # its file, relative to the built-in scenarios' folder; None: the built-in ``name``

    @property
    def source(self) -> str:
        """The built-in name or the file's path, as ``load_scenario`` and ``ego_env`` take it."""
        return _scenario_source(self.name, self.file)

    def seeds(self, episodes: int | None = None) -> list[int]:
        n = self.episodes if episodes is None else min(episodes, self.episodes)
        return [self.first_seed + i for i in range(n)]


@dataclass(frozen=True)
class TrainingTrack:
    """The training-safety track: the harness trains the learner and counts its collisions."""

    scenario: str = "paper-two-lane"  # its name in results
    epochs: int = 1500  # the paper's training length
    seeds: tuple[int, ...] = (0, 1, 2)  # the same seeds as ``mixed-traffic reproduce``
    file: str | None = None  # the scenario's file, relative to the built-in scenarios' folder

    @property
    def source(self) -> str:
        """The built-in name or the file's path, as ``load_scenario`` and ``ego_env`` take it."""
        return _scenario_source(self.scenario, self.file)


@dataclass(frozen=True)
class Suite:
    version: str
    scenarios: tuple[SuiteScenario, ...]
    probe_episodes: int = 10  # seeds played before deciding a scenario gives only one distinct episode
    min_episodes: int = 200  # seeds every scenario with distinct episodes plays
    step_episodes: int = 100  # seeds added per round while the interval is too wide
    target_half_width: float = 0.03  # Wilson 95% half-width at which a scenario stops
    chunk_episodes: int = 50  # seeds per task of the evaluation grid
    training: TrainingTrack = TrainingTrack()
    ranking: str = "collision"  # what ranks and stops: "collision" ratio, or "failure" ratio (crash or off-road)
    draft: bool = False  # not yet frozen: its files may still change, and the board takes none of its results

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.scenarios]

    @property
    def failed_outcomes(self) -> tuple[str, ...]:
        """The episode outcomes the ranking ratio counts."""
        return FAILURE_OUTCOMES if self.ranking == "failure" else ("collision",)

    def failed(self, record: dict) -> bool:
        """Whether an episode counts against the policy in this suite's ranking ratio."""
        return record["outcome"] in self.failed_outcomes

    def episode_seeds(self, name: str, episodes: int | None = None, key: SeedKey | None = None) -> list[int]:
        """The env seeds of scenario ``name``'s first ``episodes`` (all it has by default): the
        published ones, or with ``key`` the held-out ones derived from it."""
        scenario = self.scenario(name)
        if key is None:
            return scenario.seeds(episodes)
        n = scenario.episodes if episodes is None else min(episodes, scenario.episodes)
        return [key.seed("episode", self.version, name, i) for i in range(n)]

    def epoch_seed(self, seed: int, epoch: int, key: SeedKey | None = None) -> int:
        """The env seed of the training track's ``epoch`` for learner seed ``seed``: training's own
        (``seed * 100_000 + epoch``), or with ``key`` a held-out one."""
        if key is None:
            from mixed_traffic.learning.training import train_seed

            return train_seed(seed, epoch)
        return key.seed("training", self.version, self.training.scenario, seed, epoch)

    def learner_seed(self, name: str, first: int, key: SeedKey | None = None) -> int:
        """The seed a deployment task's learner is built with, the task's first episode being
        episode ``first`` of ``name``: that episode's public seed, or with ``key`` a seed of its
        own, so that the learner's seed tells nothing of the episodes'."""
        if key is None:
            return self.scenario(name).first_seed + first
        return key.seed("learner", self.version, name, first)

    def scenario(self, name: str) -> SuiteScenario:
        for s in self.scenarios:
            if s.name == name:
                return s
        raise SuiteError(f"suite {self.version} has no scenario {name!r}; it has: {', '.join(self.names)}")

    def source(self, name: str) -> str:
        """What the env loads for the suite's scenario ``name`` (the training track's included)."""
        if name == self.training.scenario and name not in self.names:
            return self.training.source
        return self.scenario(name).source

    def check(self) -> None:
        """Raise :class:`SuiteError` if a scenario of the suite is not installed."""
        missing = [s.name for s in self.scenarios if s.file is None and s.name not in builtin_names()]
        missing += [s.file for s in (*self.scenarios, self.training) if s.file and not _is_file(s.file)]
        if missing:
            raise SuiteError(
                f"suite {self.version} needs scenarios this installation lacks: {', '.join(missing)} "
                f"(installed: {', '.join(builtin_names())})"
            )


def _is_file(file: str) -> bool:
    return (builtin_folder() / file).is_file()


def _suite(version: str, names: list[str], episodes: int = 1000, folder: str | None = None, **settings) -> Suite:
    """Suite ``version`` of ``names``; with ``folder``, each scenario's file is ``folder/<name>.toml``."""
    specs = tuple(
        SuiteScenario(n, SEED_BASE + j * SCENARIO_SEED_STRIDE, episodes, _file(folder, n)) for j, n in enumerate(names)
    )
    if folder is not None:
        settings.setdefault("training", TrainingTrack(file=_file(folder, TrainingTrack.scenario)))
    return Suite(version, specs, **settings)


def _file(folder: str | None, name: str) -> str | None:
    return None if folder is None else f"{folder}/{name}.toml"


# Append-only within a version: the j-th name's seeds depend on j.
V1_SCENARIOS = [
    "paper-two-lane",
    "paper-random",
    "paper-two-lane-mirrored",
    "dense-highway",
    "heterogeneous-drivers",
    "stop-and-go",
    "lane-drop",
]

# v1 is frozen: it plays its own copies of the scenario files as they were when it was
# published (scenarios/v1/), so its results reproduce whatever the built-in scenarios and
# the drivers' defaults become.
# v2: the same seven situations, each a randomised family (scenarios/v2/): start gaps and
# speeds, drivers from a population, noisy decisions; ranked by the failure ratio. Its
# training track is v1's, the very same experiment, so training results serve both.
# v3: v2's seven families (scenarios/v3/), the MVs with the guard's lane-change discipline
# and its merging parts (docs/drivers.md#lane-change-discipline); v2 is frozen as it was
# published. Ranked by the failure ratio, with v1's training track, as v2.
V2_SCENARIOS = list(V1_SCENARIOS)  # its own list: v1 stays as it is
V3_SCENARIOS = list(V2_SCENARIOS)  # and v2 as it is
SUITES = {
    "v1": _suite("v1", V1_SCENARIOS, folder="v1"),
    "v2": _suite(
        "v2", V2_SCENARIOS, folder="v2", training=TrainingTrack(file="v1/paper-two-lane.toml"), ranking="failure"
    ),
    "v3": _suite(
        "v3", V3_SCENARIOS, folder="v3", training=TrainingTrack(file="v1/paper-two-lane.toml"), ranking="failure"
    ),
}
CURRENT = "v3"  # the suite new evaluations use and the board shows first


def get_suite(version: str) -> Suite:
    """The suite ``version`` (``"v1"``, ``"v2"``, ``"v3"``), checked against the installed scenarios."""
    if version not in SUITES:
        raise SuiteError(f"unknown suite {version!r}; suites: {', '.join(SUITES)}")
    suite = SUITES[version]
    suite.check()
    return suite
