"""Drivers as a scenario gives them: a profile, a family around it, or a population of profiles.

A driver value of a scenario resolves to one of:

- :class:`Driver`: one driver (its regret parameters, its decision rule, the profile's name);
- :class:`DriverFamily`: a driver some of whose parameters are drawn per vehicle, by a
  distribution (``tau_s = { uniform = [2, 5] }``) or by a lognormal ``spread`` around the
  profile's value;
- :class:`Population`: profiles with weights (``population = { cautious = 0.3, ... }``),
  one drawn per vehicle;
- a :class:`~.distributions.Choice` of drivers (``{choice = [...]}``), equally likely.

:func:`draw_driver` draws one vehicle's :class:`Driver`. Distributions and choices draw
from the episode's generator, as every other distribution of the file does (so files
that have them replay as they always did); populations and spreads draw from a stream of
their own (``drivers``), so that giving a scenario a population changes nothing else
about its episodes: the start state of a seed stays what it was.
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from mixed_traffic.drivers.decision import DecisionRule
from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.scenarios.distributions import Choice, describe, draw
from mixed_traffic.scenarios.profile import REGRET_LIMITS

DEFAULT_NAME = "pilot-subject"  # the profile of Table I: the driver of a file that names none
MAX_SPREAD = 2.0  # the largest log-standard deviation of a spread (a factor e^2 = 7.4 per sd)
WEIGHT_TOLERANCE = 1e-6  # a population's weights must sum to 1 within this


@dataclass(frozen=True)
class Driver:
    """One vehicle's driver: its regret parameters, how it decides, and the profile it is from."""

    params: RegretParams = RegretParams()
    decision: DecisionRule = DecisionRule()
    name: str = DEFAULT_NAME  # the profile's name ("cautious"); a refined profile keeps its name

    def describe(self) -> dict:
        return driver_table(self.params, self.decision)


@dataclass(frozen=True)
class DriverFamily:
    """A driver whose parameters in ``draws`` (distributions) and ``spread`` (log-sd) are drawn per vehicle."""

    base: Driver
    draws: dict  # regret key -> Uniform or Choice, from the episode's generator
    spread: dict  # regret key -> log-standard deviation: value x exp(N(0, sd)), from the drivers' stream

    def describe(self) -> dict:
        out = {**self.base.describe(), **{k: describe(v) for k, v in self.draws.items()}}
        return out | ({"spread": dict(self.spread)} if self.spread else {})


@dataclass(frozen=True)
class Population:
    """Drivers with weights (summing to 1): each vehicle draws one from the drivers' stream."""

    names: tuple[str, ...]  # as the file names them
    drivers: tuple  # Driver, DriverFamily, Population or Choice, one per name
    weights: tuple[float, ...]

    def describe(self) -> dict:
        return {"population": dict(zip(self.names, self.weights, strict=True))}


def driver_table(params: RegretParams, decision: DecisionRule) -> dict:
    """A driver as a scenario's driver table: its regret parameters, and its decision rule unless the default."""
    rule = {} if decision == DecisionRule() else {"decisions": decision.rule, "k": decision.k}
    return dataclasses.asdict(params) | rule


def named_drivers(value) -> dict:
    """The drivers a value's populations name (and theirs), by name: what a file must define to hold it."""
    found = {}
    if isinstance(value, Population):
        for name, driver in zip(value.names, value.drivers, strict=True):
            found |= named_drivers(driver) | {name: driver}
    elif isinstance(value, Choice):
        for driver in value.values:
            found |= named_drivers(driver)
    return found


def draw_driver(value, rng: np.random.Generator, drivers: np.random.Generator) -> Driver:
    """One vehicle's driver: distributions and choices from ``rng``, populations and spreads from ``drivers``."""
    if isinstance(value, Driver):
        return value
    if isinstance(value, Choice):
        return draw_driver(value.sample(rng), rng, drivers)
    if isinstance(value, Population):
        cumulative = list(itertools.accumulate(value.weights))
        i = min(bisect.bisect_right(cumulative, float(drivers.random()) * cumulative[-1]), len(cumulative) - 1)
        return draw_driver(value.drivers[i], rng, drivers)
    if isinstance(value, DriverFamily):
        params = dataclasses.replace(value.base.params, **{k: draw(v, rng) for k, v in value.draws.items()})
        if value.spread:
            keys = list(value.spread)
            normals = drivers.standard_normal(len(keys)).tolist()
            spread = {}
            for key, normal in zip(keys, normals, strict=True):
                drawn = getattr(params, key) * math.exp(value.spread[key] * normal)
                spread[key] = min(drawn, REGRET_LIMITS[key][1])  # within what a profile may hold
            params = dataclasses.replace(params, **spread)
        return dataclasses.replace(value.base, params=params)
    raise TypeError(f"not a driver: {value!r}")


def with_decisions(value, rule: str | None = None, k: float | None = None):
    """``value`` with every driver in it deciding by ``rule`` and ``k`` (None: as it does)."""
    if rule is None and k is None:
        return value
    if isinstance(value, Driver):
        decision = DecisionRule(rule or value.decision.rule, value.decision.k if k is None else k)
        return dataclasses.replace(value, decision=decision)
    if isinstance(value, DriverFamily):
        return dataclasses.replace(value, base=with_decisions(value.base, rule, k))
    if isinstance(value, Population):
        return dataclasses.replace(value, drivers=tuple(with_decisions(d, rule, k) for d in value.drivers))
    if isinstance(value, Choice):
        return Choice(tuple(with_decisions(d, rule, k) for d in value.values))
    return value  # a value that failed its check


POPULATION_STREAM, DECISION_STREAM = 0, 1  # the keys of an episode's streams (:func:`stream`)


def episode_seeds(rng: np.random.Generator) -> np.random.SeedSequence:
    """The seed of an episode's driver streams: a child of ``rng``'s seed, taken without drawing from ``rng``.

    The first child after ``rng`` is made from a seed is the same every time: a seed replays.
    """
    seeds = getattr(rng.bit_generator, "seed_seq", None)
    if isinstance(seeds, np.random.SeedSequence):
        return seeds.spawn(1)[0]
    return np.random.SeedSequence(int(rng.integers(2**63)))  # a generator made without a SeedSequence


def stream(seeds: np.random.SeedSequence, *key: int) -> np.random.SeedSequence:
    """The stream of ``seeds`` named by ``key`` (``POPULATION_STREAM``; ``DECISION_STREAM, agent index``)."""
    return np.random.SeedSequence(seeds.entropy, spawn_key=seeds.spawn_key + key)


def drivers_stream(rng: np.random.Generator) -> np.random.Generator:
    """The generator of populations and spreads for an episode drawn from ``rng`` alone."""
    return np.random.default_rng(stream(episode_seeds(rng), POPULATION_STREAM))
