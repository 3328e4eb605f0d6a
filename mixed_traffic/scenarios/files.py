"""Where the built-in scenario and driver-profile files live."""

from importlib import resources
from pathlib import Path


def builtin_folder():
    """The built-in scenarios: the source tree's ``scenarios/``, or its copy in an installed wheel."""
    source_tree = Path(__file__).resolve().parents[2] / "scenarios"
    if (source_tree / "paper-two-lane.toml").is_file():
        return source_tree
    return resources.files("mixed_traffic._scenarios")
