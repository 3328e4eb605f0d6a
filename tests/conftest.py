import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import importlib.util  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture
def write_scenario(tmp_path):
    """Write a scenario TOML from a string and return its path."""

    def write(text: str, name: str = "custom.toml"):
        path = tmp_path / name
        path.write_text(text)
        return str(path)

    return write


@pytest.fixture(scope="module")
def realism():
    """``benchmarks/realism.py``, loaded as a module."""
    spec = importlib.util.spec_from_file_location(
        "realism", Path(__file__).resolve().parents[1] / "benchmarks" / "realism.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
