"""Finding and loading scenarios: built-in names or paths to ``.toml`` files."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from mixed_traffic.scenarios.build import build
from mixed_traffic.scenarios.files import builtin_folder
from mixed_traffic.scenarios.model import Scenario, ScenarioError, did_you_mean
from mixed_traffic.scenarios.parse import Template, parse
from mixed_traffic.scenarios.profile import UnreadableFile, looks_like_path, read_toml_text


def builtin_names() -> list[str]:
    """Names of the scenarios that ship with the package."""
    return sorted(p.name[: -len(".toml")] for p in builtin_folder().iterdir() if p.name.endswith(".toml"))


def builtin_descriptions() -> list[dict]:
    """``[{"name": ..., "description": ...}]`` of every built-in scenario, read without validating."""
    out = []
    for name in builtin_names():
        try:
            data = tomllib.loads((builtin_folder() / f"{name}.toml").read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError:
            data = {}
        out.append({"name": name, "description": str(data.get("description", ""))})
    return out


def load_template(scenario: str | Path) -> Template:
    """A built-in scenario by name, or a scenario file by path, checked but not drawn."""
    text = str(scenario)
    names = builtin_names()
    builtin = text in names and not isinstance(scenario, os.PathLike) and not Path(text).is_file()
    if not builtin and (isinstance(scenario, os.PathLike) or looks_like_path(text) or Path(text).exists()):
        path = Path(text)
        try:
            body = read_toml_text(path, "scenario file")
        except UnreadableFile as error:
            raise ScenarioError(str(error)) from None
        return parse(body, str(path), path.parent)
    if text not in names:
        raise ScenarioError(
            f"unknown scenario {text!r}{did_you_mean(text, names)}; "
            f"built-in scenarios: {', '.join(names)}; or give a path to a .toml file"
        )
    return parse((builtin_folder() / f"{text}.toml").read_text(encoding="utf-8"), f"{text}.toml")


def load_scenario(scenario: str | Path | Scenario) -> Scenario:
    """A built-in scenario by name, or a scenario file by path.

    A randomised file gives its draw with seed 0; ``scenario.draw(rng)`` gives others
    (the env draws one at every ``reset``).
    """
    if isinstance(scenario, Scenario):
        return scenario
    return build(load_template(scenario))
