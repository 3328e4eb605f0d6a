"""Driver profiles: a named set of regret parameters in a small TOML file.

::

    schema = 1
    kind = "driver-profile"
    name = "pilot-subject"
    description = "The paper's Table I subject (one pilot driver, 83.33% accuracy)."

    [regret]
    sigma1 = 10.1795
    sigma2 = 0.1130
    sigma3 = 0.5108
    eta1 = 152.5796
    beta1 = 9.9170
    beta2 = 2.3812
    tau_s = 3.5193

Built-in profiles live in the repository's ``scenarios/profiles/`` (shipped with the
package); :func:`load_profile` takes a built-in name or a path. ``[regret]`` may leave
out fields: they default to the Table I driver's. Extra tables (``[fit]``, say, written
by ``mixed-traffic drivers fit``) are kept in :attr:`DriverProfile.extra` and ignored.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.fileio import atomic_write_text

PROFILE_SCHEMA = 1
PROFILE_KIND = "driver-profile"


class ProfileError(ValueError):
    """A profile that cannot be loaded; the message names the file and the key."""


@dataclass(frozen=True)
class DriverProfile:
    name: str
    params: RegretParams
    description: str = ""
    extra: dict = field(default_factory=dict, compare=False)  # tables other than [regret]


def builtin_profile_folder():
    from mixed_traffic.scenario import builtin_folder

    return builtin_folder() / "profiles"


def builtin_profile_names() -> list[str]:
    folder = builtin_profile_folder()
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_profile(profile: str | os.PathLike) -> DriverProfile:
    """A built-in profile by name, or a profile file by path."""
    text = str(profile)
    if text.endswith(".toml") or Path(text).is_file():
        path = Path(text)
        if not path.is_file():
            raise ProfileError(f"driver profile file {text!r} does not exist")
        return parse_profile(path.read_text(encoding="utf-8"), str(path))
    names = builtin_profile_names()
    if text not in names:
        raise ProfileError(f"unknown driver profile {text!r}; built-in profiles: {', '.join(names)}; or give a path")
    return parse_profile((builtin_profile_folder() / f"{text}.toml").read_text(encoding="utf-8"), f"{text}.toml")


def parse_profile(text: str, source: str) -> DriverProfile:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ProfileError(f"{source}: not valid TOML: {error}") from None
    if data.get("schema") != PROFILE_SCHEMA or data.get("kind") != PROFILE_KIND:
        raise ProfileError(f"{source}: a driver profile needs schema = {PROFILE_SCHEMA} and kind = {PROFILE_KIND!r}")
    if not isinstance(data.get("name"), str):
        raise ProfileError(f"{source}: name must be a string")
    regret = data.get("regret", {})
    allowed = [f.name for f in dataclasses.fields(RegretParams)]
    problems = [f"regret.{k}: unknown key; allowed: {', '.join(allowed)}" for k in regret if k not in allowed]
    for key, value in regret.items():
        if key in allowed and (
            isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0 or not math.isfinite(value)
        ):
            problems.append(f"regret.{key}: must be a finite number >= 0, got {value!r}")
    if problems:
        raise ProfileError(f"{source}: " + "; ".join(problems))
    params = RegretParams(**{k: float(v) for k, v in regret.items()})
    extra = {k: v for k, v in data.items() if k not in ("schema", "kind", "name", "description", "regret")}
    return DriverProfile(data["name"], params, str(data.get("description", "")), extra)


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
    return "\n".join(lines) + "\n"


def save_profile(profile: DriverProfile, path: str | os.PathLike, extra_toml: str = "") -> None:
    """Write a profile atomically (a temporary file, then a rename); ``extra_toml`` is appended."""
    atomic_write_text(path, profile_toml(profile) + (("\n" + extra_toml) if extra_toml else ""))


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
