"""Scenarios: the stable import path. The code lives in :mod:`mixed_traffic.scenarios`.

A scenario is a TOML file (format: ``docs/scenarios.md``). Built-in ones live in the
repository's ``scenarios/`` folder and ship inside the package as
``mixed_traffic._scenarios``; ``load_scenario`` takes a built-in name
(``"paper-two-lane"``) or a path to a ``.toml`` file.
"""

from mixed_traffic.scenarios import (
    SCHEMA_VERSION,
    EgoSpec,
    InflowSpec,
    MVSpec,
    Problem,
    RewardConfig,
    SafetyConfig,
    Scenario,
    ScenarioError,
    builtin_descriptions,
    builtin_folder,
    builtin_names,
    load_scenario,
    load_template,
)

__all__ = [
    "SCHEMA_VERSION",
    "EgoSpec",
    "InflowSpec",
    "MVSpec",
    "Problem",
    "RewardConfig",
    "SafetyConfig",
    "Scenario",
    "ScenarioError",
    "builtin_descriptions",
    "builtin_folder",
    "builtin_names",
    "load_scenario",
    "load_template",
]
