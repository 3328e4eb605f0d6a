"""Driver profiles: a named set of regret parameters in a small TOML file.

::

    schema = 1                      # required: the profile format's version
    kind = "driver-profile"         # required: what the file is
    name = "pilot-subject"          # required
    description = "The paper's Table I subject (one pilot driver, 83.33% accuracy)."

    [regret]                        # the regret model's parameters (the paper, Sec. III)
    sigma1 = 10.1795
    sigma2 = 0.1130
    sigma3 = 0.5108
    eta1 = 152.5796
    beta1 = 9.9170
    beta2 = 2.3812
    tau_s = 3.5193

    [decision]                      # how e_ck becomes a decision (mixed_traffic.drivers.decision)
    rule = "logit"                  # change with probability sigmoid(k * e_ck); or "deterministic"
    k = 1.0                         # the paper's logit at Table I's scale (the pilot subject's k)

    [guard]                         # the simulator's low-level safety (mixed_traffic.drivers.guard)
    enabled = true                  # false: the regret model and IDM alone
    leader_check = true             # each part on its own: leader_check, crossing_check, abort,
    emergency_deceleration = 7.0    # emergency_braking, safe_entry; and two decelerations in m/s^2

The format is strict: any other top-level key, or any other key in ``[regret]``, is a
problem (with a suggestion when it looks like a known one), and every problem of a file
is reported at once. ``[regret]`` may leave out parameters: those default to the Table I
driver's (``pilot-subject``), so ``[regret]`` with only ``tau_s = 6.0`` is the Table I
driver who waits for 6 s to collision. ``[decision]`` may be left out or leave out a key:
``rule`` defaults to :data:`~mixed_traffic.drivers.decision.DEFAULT_RULE`, ``k`` to
:data:`~mixed_traffic.drivers.decision.PILOT_K`. ``[guard]`` (the simulator's part of
driving, :class:`~mixed_traffic.drivers.guard.GuardParams`) may be left out or leave out a
key: every part defaults to on, ``safe_deceleration`` to 4 and ``emergency_deceleration``
to 7 m/s^2. A scenario's MVs all drive with the guard of its ``[driver]`` profile, which
``[driver] guard = false`` switches off. A ``[fit]`` table (written by
``mixed-traffic drivers fit``: what the parameters were fitted on) is kept in
:attr:`DriverProfile.extra` and otherwise ignored.

Built-in profiles live in the repository's ``scenarios/profiles/`` (shipped with the
package); :func:`load_profile` takes a built-in name or a path.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from mixed_traffic.common.fileio import atomic_write_text
from mixed_traffic.drivers.decision import DEFAULT_RULE, MAX_K, PILOT_K, RULES, DecisionRule
from mixed_traffic.drivers.guard import GUARD_LIMITS, GUARD_MAY_BE_ZERO, GUARD_SWITCHES, GuardParams
from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.scenarios.files import builtin_folder

PROFILE_SCHEMA = 1
PROFILE_KIND = "driver-profile"
TOP_LEVEL = ("schema", "kind", "name", "description", "regret", "decision", "guard", "fit")
DECISION_KEYS = ("rule", "k")  # of the [decision] table
EXTRA_TABLES = ("fit",)  # kept in DriverProfile.extra

# Every regret parameter: (unit, largest allowed value, meaning); all are >= 0. The bounds
# hold every value `drivers fit` can report (its search box, mixed_traffic.drivers.fit.BOUNDS)
# and keep the model's arithmetic finite.
REGRET_LIMITS = {
    "sigma1": ("", 1e6, "scale of the sinh part of the regret effect q"),
    "sigma2": ("", 20.0, "curvature of the regret effect"),
    "sigma3": ("", 1e6, "linear part of the regret effect"),
    "eta1": ("m^2/s^2", 1e5, "weight of the speed gain in the utility gap du_nc"),
    "beta1": ("", 1e4, "probability weighting w(p): scale (larger: more pessimistic)"),
    "beta2": ("", 20.0, "probability weighting w(p): curvature"),
    "tau_s": ("s", 60.0, "time to collision above which a lane change is judged safe"),
}


class ProfileError(ValueError):
    """A profile that cannot be loaded. ``problems`` lists every problem (``"key: what"``), ``source`` the file."""

    def __init__(
        self, message: str | None = None, *, source: str = "", problems: list[str] = (), lines: list[int | None] = ()
    ):
        self.source = source
        self.bare = list(problems) or [message or ""]  # without their lines
        self.lines = list(lines) or [None] * len(self.bare)  # the profile file's line of each problem
        self.problems = [p + (f" (line {n})" if n else "") for p, n in zip(self.bare, self.lines, strict=True)]
        if message is None:
            count = f"{len(self.problems)} problems: " if len(self.problems) > 1 else ""
            message = f"{source}: {count}" + "; ".join(self.problems)
        super().__init__(message)


class UnreadableFile(ValueError):
    """A file that is missing, a folder, not UTF-8 text or starts with a byte-order mark."""


@dataclass(frozen=True)
class DriverProfile:
    name: str
    params: RegretParams
    description: str = ""
    extra: dict = field(default_factory=dict, compare=False)  # the [fit] table, if any
    decision: DecisionRule = DecisionRule()  # the [decision] table
    guard: GuardParams = GuardParams()  # the [guard] table


def read_toml_text(path: str | os.PathLike, what: str) -> str:
    """The text of a TOML file; :class:`UnreadableFile` with a plain message if it cannot be read as one.

    ``what`` names the file in the message ("scenario file", "driver profile file").
    """
    path = Path(path)
    if path.is_dir():
        raise UnreadableFile(f"{what} {str(path)!r} is a folder, not a file")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise UnreadableFile(f"{what} {str(path)!r} does not exist") from None
    except OSError as error:
        raise UnreadableFile(f"{what} {str(path)!r} cannot be read: {error.strerror or error}") from None
    if data.startswith(b"\xef\xbb\xbf"):
        raise UnreadableFile(
            f"{what} {str(path)!r} starts with a UTF-8 byte-order mark, which TOML does not allow; "
            "save it as UTF-8 without one"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        raise UnreadableFile(
            f"{what} {str(path)!r} is not UTF-8 text (byte 0x{data[error.start]:02x} at line {line}); "
            "TOML files must be UTF-8"
        ) from None


def builtin_profile_folder():
    return builtin_folder() / "profiles"


def builtin_profile_names() -> list[str]:
    folder = builtin_profile_folder()
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def looks_like_path(text: str) -> bool:
    """Whether a name means a file rather than a built-in name: it ends in .toml or has a folder in it."""
    return text.endswith(".toml") or "/" in text or os.sep in text


def load_profile(profile: str | os.PathLike) -> DriverProfile:
    """A built-in profile by name, or a profile file by path."""
    text = str(profile)
    if isinstance(profile, os.PathLike) or looks_like_path(text) or Path(text).is_file():
        try:
            body = read_toml_text(text, "driver profile file")
        except UnreadableFile as error:
            raise ProfileError(str(error)) from None
        return parse_profile(body, text)
    names = builtin_profile_names()
    if text not in names:
        raise ProfileError(
            f"unknown driver profile {text!r}{_did_you_mean(text, names)}; built-in profiles: {', '.join(names)}; "
            "or give a path to a profile .toml file"
        )
    return parse_profile((builtin_profile_folder() / f"{text}.toml").read_text(encoding="utf-8"), f"{text}.toml")


def regret_problems(regret, path: str = "regret") -> list[str]:
    """Problems of a ``[regret]`` table (``"path.key: what"``): unknown keys, values out of range."""
    if not isinstance(regret, dict):
        return [f"{path}: expected a table of regret parameters ([regret]), got {regret!r}"]
    problems = []
    for key, value in regret.items():
        if key not in REGRET_LIMITS:
            problems.append(
                f"{path}.{key}: unknown key{_did_you_mean(key, REGRET_LIMITS)}; allowed: {', '.join(REGRET_LIMITS)}"
            )
            continue
        unit, largest, _ = REGRET_LIMITS[key]
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not number or not math.isfinite(value) or not 0 <= value <= largest:
            unit = f" ({unit})" if unit else ""
            problems.append(f"{path}.{key}: must be a number >= 0 and <= {largest:g}{unit}, got {value!r}")
    return problems


def decision_problems(decision, path: str = "decision") -> list[str]:
    """Problems of a ``[decision]`` table (``"path.key: what"``): unknown keys, a rule or k not allowed."""
    if not isinstance(decision, dict):
        return [f"{path}: expected a table ([decision]) of rule and k, got {decision!r}"]
    problems = []
    for key, value in decision.items():
        if key not in DECISION_KEYS:
            problems.append(
                f"{path}.{key}: unknown key{_did_you_mean(key, DECISION_KEYS)}; allowed: {', '.join(DECISION_KEYS)}"
            )
        elif key == "rule" and value not in RULES:
            problems.append(f"{path}.rule: must be one of {', '.join(map(repr, RULES))}, got {value!r}")
        elif key == "k":
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not number or not math.isfinite(value) or not 0 < value <= MAX_K:
                problems.append(f"{path}.k: must be a number > 0 and <= {MAX_K:g}, got {value!r}")
    return problems


def guard_problems(guard, path: str = "guard") -> list[str]:
    """Problems of a ``[guard]`` table (``"path.key: what"``): unknown keys, non-boolean switches, bad numbers."""
    if not isinstance(guard, dict):
        return [f"{path}: expected a table ([guard]) of switches and decelerations, got {guard!r}"]
    allowed = (*GUARD_SWITCHES, *GUARD_LIMITS)
    problems = []
    for key, value in guard.items():
        if key in GUARD_SWITCHES:
            if not isinstance(value, bool):
                problems.append(f"{path}.{key}: must be true or false, got {value!r}")
        elif key in GUARD_LIMITS:
            unit, largest, _ = GUARD_LIMITS[key]
            number = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            zero = key in GUARD_MAY_BE_ZERO  # 0 switches the part off
            if not number or not (0 <= value if zero else 0 < value) or value > largest:
                above = ">=" if zero else ">"
                problems.append(f"{path}.{key}: must be a number {above} 0 and <= {largest:g} ({unit}), got {value!r}")
        else:
            problems.append(f"{path}.{key}: unknown key{_did_you_mean(key, allowed)}; allowed: {', '.join(allowed)}")
    return problems


def decision_rule(decision: dict) -> DecisionRule:
    """The rule of a checked ``[decision]`` table, its left-out keys at their defaults."""
    return DecisionRule(decision.get("rule", DEFAULT_RULE), float(decision.get("k", PILOT_K)))


def parse_profile(text: str, source: str) -> DriverProfile:
    """Check a profile's text; raise one :class:`ProfileError` that lists every problem."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ProfileError(f"{source}: not valid TOML: {error}", source=source) from None
    problems = []
    if data.get("schema") != PROFILE_SCHEMA:
        problems.append(f"schema: must be {PROFILE_SCHEMA}, got {data.get('schema', 'nothing')!r}")
    if data.get("kind") != PROFILE_KIND:
        problems.append(f"kind: must be {PROFILE_KIND!r} (a driver profile needs kind = {PROFILE_KIND!r})")
    if not isinstance(data.get("name"), str):
        problems.append(f"name: must be a string, got {data.get('name', 'nothing')!r}")
    if not isinstance(data.get("description", ""), str):
        problems.append(f"description: must be a string, got {data['description']!r}")
    for key in data:
        if key not in TOP_LEVEL:
            hint = f" (did you mean 'regret.{key}'?)" if key in REGRET_LIMITS else _did_you_mean(key, TOP_LEVEL)
            problems.append(f"{key}: unknown key{hint}; allowed at the top: {', '.join(TOP_LEVEL)}")
    for table in EXTRA_TABLES:
        if table in data and not isinstance(data[table], dict):
            problems.append(f"{table}: expected a table ([{table}]), got {data[table]!r}")
    regret = data.get("regret", {})
    problems += regret_problems(regret)
    decision = data.get("decision", {})
    problems += decision_problems(decision)
    guard = data.get("guard", {})
    problems += guard_problems(guard)
    if problems:
        from mixed_traffic.scenarios.lines import key_lines, line_of

        lines = key_lines(text)
        located = [line_of(problem.split(":", 1)[0], lines) for problem in problems]
        raise ProfileError(source=source, problems=problems, lines=located)
    params = RegretParams(**{k: float(v) for k, v in regret.items()})
    extra = {k: data[k] for k in EXTRA_TABLES if k in data}
    guard = GuardParams(**{k: v if k in GUARD_SWITCHES else float(v) for k, v in guard.items()})
    return DriverProfile(data["name"], params, data.get("description", ""), extra, decision_rule(decision), guard)


def profile_toml(profile: DriverProfile) -> str:
    """The TOML text of a profile (without its extra tables)."""
    lines = [
        f"schema = {PROFILE_SCHEMA}",
        f'kind = "{PROFILE_KIND}"',
        f"name = {_quote(profile.name)}",
        f"description = {_quote(profile.description)}",
        "",
        "[regret]",
    ]
    lines += [f"{f.name} = {getattr(profile.params, f.name)!r}" for f in dataclasses.fields(RegretParams)]
    lines += ["", "[decision]", f"rule = {_quote(profile.decision.rule)}", f"k = {profile.decision.k!r}"]
    if profile.guard != GuardParams():  # the default guard goes without saying
        values = [(f.name, getattr(profile.guard, f.name)) for f in dataclasses.fields(GuardParams)]
        lines += ["", "[guard]"] + [f"{k} = {str(v).lower() if isinstance(v, bool) else repr(v)}" for k, v in values]
    return "\n".join(lines) + "\n"


def save_profile(profile: DriverProfile, path: str | os.PathLike, extra_toml: str = "") -> None:
    """Write a profile atomically (a temporary file, then a rename); ``extra_toml`` is appended."""
    atomic_write_text(path, profile_toml(profile) + (("\n" + extra_toml) if extra_toml else ""))


def _did_you_mean(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
