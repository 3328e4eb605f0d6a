"""Malformed submission folders and results files: each refused with one line, the rest going on.

The trusted side reads what a submitter shipped: a folder's files, its checkpoints, the
results files on the board. Nothing there may stop a batch or a build, follow a link, block
on a pipe, or take memory or time in proportion to what the submitter chose to ship.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from leaderboard_fixtures import build_board, copy_stored_board

from mixed_traffic.benchmark import results
from mixed_traffic.benchmark.results import ResultsError, read_results
from mixed_traffic.benchmark.submission import SubmissionError, load_submission
from mixed_traffic.cli import main

STORED = Path(__file__).resolve().parents[2] / "leaderboard"
CRUISE = '[agent]\nlearner = "cruise"\n'


def _folder(root: Path, name: str, agent: str = CRUISE) -> Path:
    folder = root / name
    folder.mkdir(parents=True)
    (folder / "submission.toml").write_text(f'name = "{name}"\n{agent}')
    return folder


def _malformed(root: Path) -> list[str]:
    """A folder of each kind of malformation; their names."""
    names = []

    def add(name, agent=CRUISE):
        names.append(name)
        return _folder(root, name, agent)

    (add("toml-link") / "submission.toml").unlink()
    (root / "toml-link" / "submission.toml").symlink_to("/proc/self/mem")
    (add("toml-fifo") / "submission.toml").unlink()
    os.mkfifo(root / "toml-fifo" / "submission.toml")
    add("nul-checkpoint", '[agent]\nlearner = "cruise"\ncheckpoint = "model\\u0000.pt"\n')
    add("long-checkpoint", f'[agent]\nlearner = "cruise"\ncheckpoint = "{"x" * 303}"\n')
    (add("file-link") / "data").symlink_to("/etc/passwd")
    (add("folder-link") / "lib").symlink_to("/usr/lib")
    os.mkfifo(add("fifo") / "pipe")
    with open(add("huge") / "weights.pt", "wb") as handle:
        handle.truncate(2 * 2**30)  # sparse: 2 GiB that take no disk
    deep = add("deep-path")
    for _ in range(6):
        deep = deep / ("d" * 200)
    deep.mkdir(parents=True)
    add("folder-itself").rename(root / "elsewhere")
    (root / "folder-itself").symlink_to(root / "elsewhere")
    if os.geteuid() != 0:  # root reads any file
        (add("unreadable") / "secret.py").write_text("x = 1\n")
        (root / "unreadable" / "secret.py").chmod(0)
    return names


def test_every_malformed_folder_is_one_line_and_the_batch_goes_on(tmp_path, capsys):
    root = tmp_path / "submissions"
    bad = _malformed(root)
    _folder(root, "cruise")
    argv = ["evaluate", *bad, "cruise", "--submissions", str(root), "--scenarios", "paper-two-lane"]
    started = time.monotonic()
    code = main([*argv, "--episodes", "1", "--workers", "1", "--no-progress", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    errors = [line for line in err.splitlines() if line.startswith("mixed-traffic: error:")]
    assert len(errors) == len(bad), errors
    for name, line in zip(bad, errors, strict=True):
        assert name in line, (name, line)
    (written,) = [p for p in (tmp_path / "out").glob("cruise*.json") if not p.name.endswith(".timing.json")]
    assert json.loads(written.read_text())["submission"]["name"] == "cruise"
    assert time.monotonic() - started < 300  # no pipe blocked it, no 2 GiB was read


def test_a_folder_over_the_size_cap_is_refused_and_the_flag_moves_the_cap(tmp_path, capsys):
    folder = _folder(tmp_path, "heavy", '[agent]\nlearner = "cruise"\ncheckpoint = "model.pt"\n')
    (folder / "model.pt").write_bytes(b"w" * (3 * 2**20))
    with pytest.raises(SubmissionError, match="hold more than 2 MiB"):
        load_submission(folder, max_bytes=2 * 2**20)
    assert load_submission(folder, max_bytes=4 * 2**20).checkpoint == "model.pt"
    argv = ["evaluate", str(folder), "--submission-mb", "2", "--no-progress", "--out", str(tmp_path / "r.json")]
    assert main(argv) == 2
    (line,) = [x for x in capsys.readouterr().err.splitlines() if x.startswith("mixed-traffic: error:")]
    assert "hold more than 2 MiB" in line
    assert main([*argv[:2], "--submission-mb", "0", *argv[4:]]) == 2
    assert "--submission-mb: must be a whole number of at least 1" in capsys.readouterr().err


MEASURE = """
import os, resource, shutil, sys
from mixed_traffic.benchmark.sandbox import stage_submission
from mixed_traffic.benchmark.submission import load_submission
submission = load_submission(sys.argv[1])
described = submission.describe()
staged = stage_submission(submission)
size = os.path.getsize(os.path.join(staged, "model.pt"))
shutil.rmtree(os.path.dirname(staged))
print(described["agent"]["checkpoint_sha256"], size, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024)
"""


def _peak_mb(tmp_path, name: str, size: int) -> int:
    """Peak RSS [MiB] of loading, describing and staging a submission with a checkpoint of ``size`` bytes."""
    import hashlib

    folder = _folder(tmp_path, name, '[agent]\nlearner = "cruise"\ncheckpoint = "model.pt"\n')
    with open(folder / "model.pt", "wb") as handle:
        handle.truncate(size)  # sparse: no disk until staged
    done = subprocess.run([sys.executable, "-c", MEASURE, str(folder)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    sha, staged, peak = done.stdout.split()
    with open(folder / "model.pt", "rb") as handle:
        assert sha == hashlib.file_digest(handle, "sha256").hexdigest() and int(staged) == size
    return int(peak)


def test_a_large_checkpoint_is_hashed_and_staged_as_a_stream(tmp_path):
    small, large = _peak_mb(tmp_path, "small", 2**20), _peak_mb(tmp_path, "large", 400 * 2**20)
    assert large - small < 100  # read whole, the checkpoint alone would add 400 MiB


def test_a_results_file_with_many_keys_reads_in_linear_time(tmp_path):
    path = tmp_path / "many.json"
    path.write_text(json.dumps({"submission": {f"k{i}": i for i in range(60_000)}}))
    started = time.monotonic()
    assert len(read_results(path)["submission"]) == 60_000
    assert time.monotonic() - started < 5  # each key against all the others: over a minute
    path.write_text('{"a": 1, "b": {"c": 2, "c": 3}}')
    with pytest.raises(ResultsError, match="key 'c' appears twice"):
        read_results(path)


@pytest.fixture
def board(tmp_path):
    return copy_stored_board(tmp_path)


_build = build_board


def test_build_refuses_an_oversized_or_special_results_file_with_one_line(board):
    huge = board / "results" / "cruise.json"
    huge.write_text(huge.read_text() + " " * results.MAX_RESULTS_BYTES)
    (board / "results" / "random.json").unlink()
    os.mkfifo(board / "results" / "random.json")  # a reader that opens it waits for a writer that never comes
    cli = "import sys; from mixed_traffic.cli import main; sys.exit(main())"
    argv = [sys.executable, "-c", cli, "leaderboard", "build", "--root", str(board)]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    lines = done.stderr.splitlines()
    assert done.returncode == 2 and "Traceback" not in done.stderr and "nothing written" in lines[-1]
    assert any("cruise.json" in line and "over 32 MiB" in line for line in lines), lines
    assert any("random.json" in line and "not a plain file" in line for line in lines), lines
    assert not (board / "README.md").exists()


@pytest.mark.parametrize(
    "change",
    ["toml-link", "nul-checkpoint", "long-checkpoint", "file-link"],
)
def test_build_refuses_the_results_of_a_malformed_folder_with_one_line(board, capsys, change):
    folder = board / "submissions" / "random"
    toml = folder / "submission.toml"
    if change == "toml-link":
        toml.unlink()
        toml.symlink_to("/proc/self/mem")
    elif change == "file-link":
        (folder / "data").symlink_to("/etc/passwd")
    else:
        name = "model\\u0000.pt" if change == "nul-checkpoint" else "x" * 303
        toml.write_text(toml.read_text() + f'checkpoint = "{name}"\n')
    status, lines = _build(board, capsys)
    assert status == 2 and "nothing written" in lines[-1]
    about = [line for line in lines if "error: random" in line]
    assert about and all("its submission folder does not check out" in line for line in about), lines
