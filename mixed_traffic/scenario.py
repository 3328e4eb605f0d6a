"""Scenarios: the stable import path. The code lives in :mod:`mixed_traffic.scenarios`.

A scenario is a TOML file (format: ``docs/scenarios.md``). Built-in ones live in the
repository's ``scenarios/`` folder and ship inside the package as
``mixed_traffic._scenarios``; ``load_scenario`` takes a built-in name
(``"paper-two-lane"``) or a path to a ``.toml`` file.
"""

from mixed_traffic.scenarios import *  # noqa: F403  (the same names, one list of them)
from mixed_traffic.scenarios import __all__  # noqa: F401
