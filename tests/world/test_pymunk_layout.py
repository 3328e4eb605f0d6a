"""The world checks at import that pymunk's batch API lays bodies out as it reads them."""

import subprocess
import sys

import pytest

from mixed_traffic.world import world


def test_the_installed_pymunk_passes_the_check():
    world._check_batch_layout()


def test_a_read_in_another_field_order_is_refused_with_the_supported_versions(monkeypatch):
    read = world._Batch.read

    def position_first(self, space):  # what pymunk 7.0 to 7.3 give for angle, position, velocity
        floats = read(self, space)
        if len(floats) % 5 or self.data.fields != world._READ.value:
            return floats
        out = []
        for i in range(0, len(floats), 5):
            angle, x, y, vx, vy = floats[i : i + 5]
            out += [x, y, angle, vx, vy]
        return out

    monkeypatch.setattr(world._Batch, "read", position_first)
    with pytest.raises(world.PymunkVersionError, match=r"needs pymunk >=7\.4,<7\.5 \(installed: [\d.]+\).*read as"):
        world._check_batch_layout()


def test_a_write_in_another_field_order_is_refused(monkeypatch):
    write = world._Batch.write

    def force_first(self, space, values):
        shuffled = []
        for i in range(0, len(values), 5):
            vx, vy, spin, fx, fy = values[i : i + 5]
            shuffled += [fx, fy, spin, vx, vy]
        write(self, space, shuffled)

    monkeypatch.setattr(world._Batch, "write", force_first)
    with pytest.raises(world.PymunkVersionError, match="writing velocity"):
        world._check_batch_layout()


def test_a_pymunk_without_the_batch_module_fails_at_import_with_one_line():
    code = "import sys; import pymunk; sys.modules['pymunk.batch'] = None; import mixed_traffic"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("mixed_traffic.world.world.PymunkVersionError: mixed-traffic needs pymunk >=7.4,<7.5")
    assert "batch API is not there" in last
