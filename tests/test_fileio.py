import os
import stat

import pytest

from mixed_traffic.fileio import atomic_write, atomic_write_text


def test_an_atomic_write_gets_the_mode_a_plain_write_would(tmp_path):
    atomic_write_text(tmp_path / "atomic.json", "{}\n")
    (tmp_path / "plain.json").write_text("{}\n")
    mode = lambda name: stat.S_IMODE(os.stat(tmp_path / name).st_mode)  # noqa: E731
    assert mode("atomic.json") == mode("plain.json")
    assert (tmp_path / "atomic.json").read_text() == "{}\n"


def test_a_write_that_fails_leaves_the_old_file_and_no_temporary(tmp_path):
    atomic_write_text(tmp_path / "results.json", "old\n")

    def half_then_fail(handle):
        handle.write(b"ne")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "results.json", half_then_fail)
    assert (tmp_path / "results.json").read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]
