import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import pytest  # noqa: E402


@pytest.fixture
def write_scenario(tmp_path):
    """Write a scenario TOML from a string and return its path."""

    def write(text: str, name: str = "custom.toml"):
        path = tmp_path / name
        path.write_text(text)
        return str(path)

    return write
