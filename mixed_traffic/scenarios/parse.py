"""TOML text -> a :class:`Template`: every key checked against :data:`~.keys.FORMAT`.

Problems are collected, not raised one by one, so that a file's every mistake is
reported at once, each with its key path and line; many of one kind are cut short
(:func:`cap`). A template is the file with its defaults filled in, its driver
profiles resolved to regret parameters, and its distributions kept as such: drawing
from it (:mod:`~.build`) gives one episode's :class:`~.model.Scenario`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from mixed_traffic.drivers.guard import GUARD_SWITCHES, GuardParams
from mixed_traffic.scenarios.distributions import Choice, Uniform, is_random
from mixed_traffic.scenarios.keys import (
    DECISIONS_KEY,
    DRIVER_TABLE,
    FORMAT,
    K_KEY,
    POPULATION_KEY,
    PROFILE_KEY,
    REGRET_KEYS,
    SCHEMA_VERSION,
    SCHEMA_VERSIONS,
    SPREAD_KEY,
    Key,
)
from mixed_traffic.scenarios.lines import key_lines, line_of
from mixed_traffic.scenarios.model import DRIVER_MODELS, TERMINATIONS, Problem, ScenarioError, cap, did_you_mean
from mixed_traffic.scenarios.population import WEIGHT_TOLERANCE, Driver, DriverFamily, Population, with_decisions
from mixed_traffic.scenarios.profile import (
    ProfileError,
    UnreadableFile,
    builtin_profile_names,
    guard_problems,
    load_profile,
    looks_like_path,
    parse_profile,
    read_toml_text,
)

INVALID = object()  # what a key that failed its check holds
GUARD_DOC = (
    "the MVs' guard, the simulator's part of their driving (false: the regret model and IDM alone; "
    "a table: the profile's guard with these parts set, as in a profile's [guard])"
)


@dataclass(frozen=True)
class Template:
    """A checked scenario file: plain values, distributions and resolved drivers, by key."""

    data: dict
    source: str
    schema: int
    is_random: bool


def parse(text: str, source: str, base_dir: Path | None = None) -> Template:
    """Check a scenario file's text; raise one :class:`ScenarioError` that lists every problem."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(source=source, problems=[Problem("", f"not valid TOML: {error}")]) from None
    checker = Checker(source, base_dir)
    resolved = checker.file(data)
    from mixed_traffic.scenarios.check import check_template

    checker.problems.extend(check_template(resolved))
    if checker.problems:
        lines = key_lines(text)
        located = [dataclasses.replace(p, line=line_of(p.path, lines)) for p in checker.problems]
        located.sort(key=lambda p: (p.line is None, p.line or 0))  # in the file's order; stable otherwise
        raise ScenarioError(source=source, problems=cap(located))
    return Template(resolved, source, checker.schema, checker.random)


def join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def show(value: Any) -> str:
    """A value as the file would spell it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value + '"'
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {show(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(show(v) for v in value) + "]"
    return repr(value)


def expected(key: Key) -> str:
    kind = {
        "number": "a number",
        "integer": "an integer",
        "string": "a string",
        "driver_model": "table-i, scenario or the path of a driver profile .toml file",
        "boolean": "true or false",
        "table": "a table",
        "tables": "an array of tables",
    }
    text = kind.get(key.kind, key.kind)
    if key.minimum is not None:
        text += f" {'>' if key.exclusive else '>='} {key.minimum:g}"
    if key.maximum is not None:
        text += f" and <= {key.maximum:g}"
    if key.unit:
        text += f" ({key.unit})"
    if key.random:
        text += ", or a distribution {uniform = [low, high]} or {choice = [...]}"
    return text


class Checker:
    def __init__(self, source: str, base_dir: Path | None):
        self.source = source
        self.base_dir = base_dir
        self.problems: list[Problem] = []
        self.schema = SCHEMA_VERSION
        self.random = False
        self.profiles: dict[str, Any] = {}  # this file's [profiles], resolved
        self.default_driver: Any = Driver()  # the file's [driver], once read
        self.file_decisions: tuple[Any, Any] = (None, None)  # [driver]'s decisions and k: for every driver

    def problem(self, path: str, message: str) -> None:
        self.problems.append(Problem(path, message))

    # --- the file and its tables ---------------------------------------------------------

    def file(self, data: dict) -> dict:
        schema = data.get("schema")
        if schema not in SCHEMA_VERSIONS:
            got = "missing" if schema is None else f"got {show(schema)}"
            self.problem("schema", f"{got}; expected one of {', '.join(map(str, SCHEMA_VERSIONS))}")
        else:
            self.schema = schema
        order = ["schema", "name", "description", "profiles", "driver"]  # profiles before their users
        keys = [FORMAT.child(n) for n in order] + [k for k in FORMAT.keys if k.name not in order]
        self.unknown(data, FORMAT, "")
        data, switch = self.guard_switch(data)
        out = {}
        out["schema"] = self.schema
        for key in keys[1:]:
            out[key.name] = self.child(data, key, key.name)
            if key.name == "driver" and out["driver"] is not INVALID:
                self.default_driver = out["driver"]
        self.decide_all(out)
        out["guard"] = self.guard(data.get("driver"), switch)
        return out

    def guard_switch(self, data: dict) -> tuple[dict, Any]:
        """``[driver] guard = true|false|{parts}``, taken out of the table (None where it is left out)."""
        driver = data.get("driver")
        if not isinstance(driver, dict) or "guard" not in driver:
            return data, None
        switch = driver["guard"]
        if isinstance(switch, dict):
            problems = guard_problems(switch, "driver.guard")
            for problem in problems:
                self.problem(*problem.split(": ", 1))
            switch = None if problems else switch
        elif not isinstance(switch, bool):
            self.problem("driver.guard", f"got {show(switch)}, expected true, false or a table: {GUARD_DOC}")
            switch = None
        return {**data, "driver": {k: v for k, v in driver.items() if k != "guard"}}, switch

    def guard(self, driver: Any, switch: Any) -> GuardParams:
        """Every MV's guard: the ``[driver]`` profile's ``[guard]`` (a built-in or a file), then ``guard``'s parts.

        ``guard = true|false`` switches the whole guard; a table sets the parts it names.
        """
        name = driver if isinstance(driver, str) else driver.get("profile") if isinstance(driver, dict) else None
        guard = GuardParams()
        if isinstance(name, str) and name not in self.profiles:
            if name in builtin_profile_names():
                guard = _builtin_guard(name)
            elif looks_like_path(name):
                candidate = Path(name) if self.base_dir is None else self.base_dir / name
                try:
                    guard = parse_profile(read_toml_text(candidate, "driver profile file"), str(candidate)).guard
                except (UnreadableFile, ProfileError):
                    pass  # reported where the profile is read as the driver
        if isinstance(switch, dict):
            return dataclasses.replace(guard, **{k: v if k in GUARD_SWITCHES else float(v) for k, v in switch.items()})
        return guard if switch is None else dataclasses.replace(guard, enabled=switch)

    def decide_all(self, out: dict) -> None:
        """``[driver]``'s ``decisions`` and ``k`` hold for every driver of the file."""
        rule, k = self.file_decisions
        if rule in (None, INVALID) and k in (None, INVALID):
            return
        rule, k = (None if v is INVALID else v for v in (rule, k))
        for table in ("mvs", "inflow"):
            for item in out[table] if isinstance(out[table], list) else []:
                if isinstance(item, dict):
                    item["driver"] = with_decisions(item["driver"], rule, k)
        if isinstance(out["profiles"], dict):
            out["profiles"] = {name: with_decisions(d, rule, k) for name, d in out["profiles"].items()}
        out["driver"] = with_decisions(out["driver"], rule, k)

    def child(self, data: dict, key: Key, path: str) -> Any:
        if key.name in data and key.since <= self.schema:
            return self.value(data[key.name], key, path)
        return self.missing(key, path)

    def unknown(self, data: dict, table: Key, path: str) -> None:
        names = {k.name: k for k in table.keys}
        for name in data:
            key = names.get(name)
            if key is None:
                allowed = ", ".join(sorted(k.name for k in table.keys if k.since <= self.schema))
                self.problem(join(path, name), f"unknown key{did_you_mean(name, names)}; allowed here: {allowed}")
            elif key.since > self.schema:
                self.problem(join(path, name), f"needs schema = {key.since} (this file says schema = {self.schema})")

    def missing(self, key: Key, path: str):
        if key.required:
            self.problem(path, f"missing; expected {expected(key)}: {key.doc}")
            return INVALID
        if key.kind == "table":
            return self.table({}, key, path)
        if key.kind == "driver":
            return self.default_driver
        return key.default

    def table(self, data: Any, key: Key, path: str) -> Any:
        if not isinstance(data, dict):
            self.problem(path, f"got {show(data)}, expected a table: {key.doc}")
            return INVALID
        self.unknown(data, key, path)
        return {child.name: self.child(data, child, join(path, child.name)) for child in key.keys}

    def tables(self, data: Any, key: Key, path: str) -> Any:
        if not isinstance(data, list) or not all(isinstance(item, dict) for item in data):
            self.problem(path, f"got {show(data)}, expected an array of tables ([[{path}]]): {key.doc}")
            return INVALID
        return [self.table(item, key, f"{path}[{i}]") for i, item in enumerate(data)]

    # --- values --------------------------------------------------------------------------

    def value(self, value: Any, key: Key, path: str) -> Any:
        kind = key.kind
        if kind == "table":
            return self.table(value, key, path)
        if kind == "tables":
            return self.tables(value, key, path)
        if kind == "driver":
            return self.driver(value, path, self.default_driver)
        if kind == "profiles":
            return self.profile_tables(value, path)
        if kind in ("number", "integer"):
            return self.number(value, key, path)
        if kind == "terminations":
            return self.terminations(value, path)
        if kind == "driver_model":
            return self.driver_model(value, key, path)
        python_type = {"string": str, "boolean": bool}[kind]
        if not isinstance(value, python_type):
            self.problem(path, f"got {show(value)}, expected {expected(key)}")
            return INVALID
        if key.choices and value not in key.choices:
            self.problem(path, f"got {show(value)}, expected one of {', '.join(key.choices)}: {key.doc}")
            return INVALID
        return value

    def number(self, value: Any, key: Key, path: str) -> Any:
        if isinstance(value, dict) and key.random:
            return self.distribution(value, key, path)
        integer = key.kind == "integer"
        ok = isinstance(value, int) if integer else isinstance(value, (int, float)) and math.isfinite(value)
        if isinstance(value, bool) or not ok:
            self.problem(path, f"got {show(value)}, expected {expected(key)}")
            return INVALID
        too_small = key.minimum is not None and (value <= key.minimum if key.exclusive else value < key.minimum)
        if too_small or (key.maximum is not None and value > key.maximum):
            self.problem(path, f"got {show(value)}, expected {expected(key)}: {key.doc}")
            return INVALID
        return value if integer else float(value)

    def distribution(self, value: dict, key: Key, path: str) -> Any:
        if self.schema < 2:
            self.problem(path, f"a distribution needs schema = 2 (this file says schema = {self.schema})")
            return INVALID
        plain = dataclasses.replace(key, random=False)
        if set(value) == {"uniform"}:
            bounds = value["uniform"]
            if not isinstance(bounds, list) or len(bounds) != 2:
                wanted = f"{{uniform = [low, high]}} with low, high {expected(plain)}"
                self.problem(path, f"got {show(value)}, expected {wanted}")
                return INVALID
            low, high = (self.number(b, plain, f"{path}.uniform[{i}]") for i, b in enumerate(bounds))
            if INVALID in (low, high):
                return INVALID
            if low > high:
                self.problem(path, f"got {show(value)}: the uniform's low ({low:g}) is above its high ({high:g})")
                return INVALID
            self.random = True
            return Uniform(low, high, integer=key.kind == "integer")
        if set(value) == {"choice"}:
            options = value["choice"]
            if not isinstance(options, list) or not options:
                self.problem(path, f"got {show(value)}, expected {{choice = [a, b, ...]}}, a non-empty list")
                return INVALID
            values = [self.number(v, plain, f"{path}.choice[{i}]") for i, v in enumerate(options)]
            if INVALID in values:
                return INVALID
            self.random = True
            return Choice(tuple(values))
        self.problem(path, f"got {show(value)}, expected {expected(key)}")
        return INVALID

    def terminations(self, value: Any, path: str) -> Any:
        if not isinstance(value, list) or any(v not in TERMINATIONS for v in value):
            self.problem(path, f"got {show(value)}, expected a list of {', '.join(map(show, TERMINATIONS))}")
            return INVALID
        return tuple(dict.fromkeys(value))

    # --- drivers -------------------------------------------------------------------------

    def profile_tables(self, value: Any, path: str) -> Any:
        if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
            self.problem(path, f"got {show(value)}, expected tables [profiles.NAME] of regret parameters")
            return INVALID
        for name, table in value.items():
            driver = self.driver(table, f"{path}.{name}", Driver())
            if isinstance(driver, Driver):
                driver = dataclasses.replace(driver, name=name)
            elif isinstance(driver, DriverFamily):
                driver = dataclasses.replace(driver, base=dataclasses.replace(driver.base, name=name))
            self.profiles[name] = driver
        return dict(self.profiles)

    def driver(self, value: Any, path: str, base: Any) -> Any:
        """A driver: a profile name, a choice of drivers, a population or a table; INVALID after a problem."""
        if isinstance(value, str):
            return self.named_profile(value, path)
        if isinstance(value, dict) and set(value) == {"choice"} and self.schema >= 2:
            options = value["choice"]
            if not isinstance(options, list) or not options:
                self.problem(path, f"got {show(value)}, expected {{choice = [profile, ...]}}, a non-empty list")
                return INVALID
            drivers = [self.driver(v, f"{path}.choice[{i}]", base) for i, v in enumerate(options)]
            if INVALID in drivers:
                return INVALID
            self.random = True
            return Choice(tuple(drivers))
        if isinstance(value, dict) and "population" in value and self.schema >= 2:
            return self.population(value, path)
        if isinstance(value, dict):
            return self.driver_table(value, path, base)
        self.problem(
            path, f"got {show(value)}, expected a profile name, a table of regret parameters, a choice or a population"
        )
        return INVALID

    def driver_table(self, value: dict, path: str, base: Any) -> Any:
        self.unknown(value, Key("driver", "table", "", keys=DRIVER_TABLE), path)
        if "profile" in value and PROFILE_KEY.since <= self.schema:
            profile = value["profile"]
            if not isinstance(profile, str):
                self.problem(f"{path}.profile", f"got {show(profile)}, expected a profile name or path")
                return INVALID
            base = self.named_profile(profile, f"{path}.profile")
        rule, k = self.decision_keys(value, path)
        if INVALID in (base, rule, k):
            return INVALID
        refines = [key.name for key in (*REGRET_KEYS, SPREAD_KEY) if key.name in value]
        if isinstance(base, (Choice, Population)):
            if refines:
                what = "a choice" if isinstance(base, Choice) else "a population"
                self.problem(path, f"this table refines {what} of drivers; name one with profile = ...")
                return INVALID
            return with_decisions(base, rule, k)
        family = base if isinstance(base, DriverFamily) else DriverFamily(base, {}, {})
        fixed, draws, spread = {}, dict(family.draws), dict(family.spread)
        for key in REGRET_KEYS:
            if key.name in value:
                v = self.number(value[key.name], key, f"{path}.{key.name}")
                draws.pop(key.name, None)
                (draws if is_random(v) else fixed)[key.name] = v
        if "spread" in value and self.schema >= SPREAD_KEY.since:
            spread.update(self.spread(value["spread"], f"{path}.spread"))
        if INVALID in (*fixed.values(), *draws.values(), *spread.values()):
            return INVALID
        driver = dataclasses.replace(family.base, params=dataclasses.replace(family.base.params, **fixed))
        driver = with_decisions(driver, rule, k)
        spread = {name: sd for name, sd in spread.items() if sd > 0.0}
        if spread:
            self.random = True
        return DriverFamily(driver, draws, spread) if draws or spread else driver

    def decision_keys(self, value: dict, path: str) -> tuple[Any, Any]:
        """The ``decisions`` and ``k`` of a driver table (None where it leaves them out)."""
        found = []
        for key in (DECISIONS_KEY, K_KEY):
            given = key.name in value and key.since <= self.schema
            found.append(self.value(value[key.name], key, join(path, key.name)) if given else None)
        if path == "driver":
            self.file_decisions = (found[0], found[1])
        return found[0], found[1]

    def spread(self, value: Any, path: str) -> dict:
        """A spread: one log-sd for every regret parameter, or a table of them by parameter."""
        plain = dataclasses.replace(SPREAD_KEY, kind="number")
        if isinstance(value, dict):
            names = [key.name for key in REGRET_KEYS]
            for name in value:
                if name not in names:
                    hint = did_you_mean(name, names)
                    self.problem(f"{path}.{name}", f"unknown regret parameter{hint}; allowed: {', '.join(names)}")
            return {n: self.number(value[n], plain, f"{path}.{n}") for n in names if n in value}
        sd = self.number(value, plain, path)
        return dict.fromkeys((key.name for key in REGRET_KEYS), sd)

    def population(self, value: dict, path: str) -> Any:
        """``{population = {NAME = weight, ...}}`` (with ``decisions`` and ``k`` beside it, if any)."""
        for name in value:
            if name in ("population", DECISIONS_KEY.name, K_KEY.name):
                continue
            self.problem(
                join(path, name),
                "a population draws whole profiles: only decisions and k may stand beside it; "
                "refine a profile in a [profiles.NAME] table and weigh that",
            )
        rule, k = self.decision_keys(value, path)
        weights = value["population"]
        where = join(path, "population")
        if not isinstance(weights, dict) or not weights:
            self.problem(where, f"got {show(weights)}, expected a table of weights by profile: {POPULATION_KEY.doc}")
            return INVALID
        names, drivers, numbers = [], [], []
        for name, weight in weights.items():
            ok = isinstance(weight, (int, float)) and not isinstance(weight, bool) and math.isfinite(weight)
            if not ok or not 0.0 < weight <= 1.0:
                self.problem(f"{where}.{name}", f"got {show(weight)}, expected a weight > 0 and <= 1")
                numbers.append(INVALID)
            else:
                numbers.append(float(weight))
            names.append(name)
            drivers.append(self.named_profile(name, f"{where}.{name}"))
        if INVALID in (*numbers, *drivers, rule, k):
            return INVALID
        total = math.fsum(numbers)
        if abs(total - 1.0) > WEIGHT_TOLERANCE:
            self.problem(where, f"the weights sum to {total:g}; they must sum to 1")
            return INVALID
        self.random = True
        return with_decisions(Population(tuple(names), tuple(drivers), tuple(numbers)), rule, k)

    def named_profile(self, name: str, path: str) -> Any:
        if name in self.profiles:
            return self.profiles[name]
        if name in builtin_profile_names():
            return _builtin_profile(name)
        if looks_like_path(name):
            return self.profile_file(name, path)
        known = [*self.profiles, *builtin_profile_names()]
        self.problem(
            path,
            f"got {show(name)}: no such driver profile{did_you_mean(name, known)}; "
            f"profiles: {', '.join(known)} (or a path to a profile .toml file)",
        )
        return INVALID

    def driver_model(self, value: Any, key: Key, path: str) -> Any:
        """``table-i``, ``scenario``, or a profile file's path (relative to the scenario file's
        folder), which must load: kept as the path it resolves to."""
        if value in DRIVER_MODELS:
            return value
        if not isinstance(value, str) or not looks_like_path(value):
            self.problem(path, f"got {show(value)}, expected {expected(key)}")
            return INVALID
        candidate = Path(value)
        if self.base_dir is not None and not candidate.is_absolute():
            candidate = self.base_dir / candidate
        return value if self.profile_file(value, path) is INVALID else str(candidate)

    def profile_file(self, name: str, path: str) -> Any:
        """The regret parameters of a profile file, its path relative to the scenario file's folder."""
        candidate = Path(name)
        if self.base_dir is not None and not candidate.is_absolute():
            candidate = self.base_dir / candidate
        try:
            profile = parse_profile(read_toml_text(candidate, "driver profile file"), str(candidate))
        except UnreadableFile as error:
            self.problem(path, str(error))
            return INVALID
        except ProfileError as error:
            for problem, line in zip(error.bare, error.lines, strict=True):
                where = f"{str(candidate)!r}" + (f", line {line}" if line else "")
                self.problem(path, f"in driver profile file {where}: {problem}")
            return INVALID
        return Driver(profile.params, profile.decision, profile.name)


@lru_cache(maxsize=64)
def _builtin_guard(name: str) -> GuardParams:
    return load_profile(name).guard


@lru_cache(maxsize=64)
def _builtin_profile(name: str) -> Driver:
    profile = load_profile(name)
    return Driver(profile.params, profile.decision, name)
