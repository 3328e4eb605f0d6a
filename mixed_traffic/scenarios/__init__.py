"""Scenarios: TOML files -> :class:`Scenario` (see ``docs/scenarios.md``).

| module            | what                                                               |
|-------------------|--------------------------------------------------------------------|
| ``keys``          | the format: every key, its type, default, range, unit, doc         |
| ``parse``         | TOML -> a checked template, every problem collected                |
| ``lines``         | the line of a key path in the file's text, for messages            |
| ``check``         | physical sense (lanes, positions, overlaps, speeds) for every draw |
| ``distributions`` | ``{uniform = [a, b]}`` and ``{choice = [...]}``                    |
| ``build``         | template + generator -> one episode's ``Scenario``                 |
| ``reference``     | the JSON Schema and the docs' key reference, from ``keys``         |
| ``library``       | built-in names, paths, ``load_scenario``                           |
"""

from mixed_traffic.scenarios.keys import SCHEMA_VERSION
from mixed_traffic.scenarios.library import (
    builtin_descriptions,
    builtin_folder,
    builtin_names,
    load_scenario,
    load_template,
)
from mixed_traffic.scenarios.model import (
    EgoSpec,
    InflowSpec,
    MVSpec,
    Problem,
    RewardConfig,
    SafetyConfig,
    Scenario,
    ScenarioError,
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
