import os
import stat

import pytest

from mixed_traffic.common.fileio import atomic_write, atomic_write_text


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


def test_a_full_disk_under_torch_save_raises_the_os_error_naming_the_file(tmp_path, monkeypatch):
    import errno
    import tempfile

    import torch

    real = tempfile.mkstemp

    def onto_dev_full(*args, **kwargs):  # the temporary's writes go to /dev/full: ENOSPC from the kernel
        fd, name = real(*args, **kwargs)
        os.close(fd)
        return os.open("/dev/full", os.O_WRONLY), name

    monkeypatch.setattr(tempfile, "mkstemp", onto_dev_full)
    state = {"weights": torch.zeros(10_000)}
    with pytest.raises(OSError) as raised:
        atomic_write(tmp_path / "checkpoint.pt", lambda handle: torch.save(state, handle))
    assert raised.value.errno == errno.ENOSPC and raised.value.filename == str(tmp_path / "checkpoint.pt")
    assert list(tmp_path.iterdir()) == []


def test_a_folder_lock_refuses_a_second_holder_naming_the_first_and_frees_on_release(tmp_path):
    from mixed_traffic.common.fileio import FolderBusy, FolderLock

    first = FolderLock(tmp_path)
    first.acquire()
    with pytest.raises(FolderBusy, match=f"in use by process {os.getpid()}"):
        FolderLock(tmp_path).acquire()
    first.release()
    with FolderLock(tmp_path):
        pass


def test_temporaries_of_atomic_writes_are_found_and_removed(tmp_path):
    from mixed_traffic.common.fileio import remove_temporaries

    (tmp_path / ".checkpoint.pt.abc123.tmp").write_bytes(b"half")
    (tmp_path / "epochs.jsonl").write_text("{}\n")
    assert [p.name for p in remove_temporaries(tmp_path)] == [".checkpoint.pt.abc123.tmp"]
    assert [p.name for p in tmp_path.iterdir()] == ["epochs.jsonl"]
