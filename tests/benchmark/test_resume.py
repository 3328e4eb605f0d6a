"""A killed evaluation resumes from its journal and gives the very results of an uninterrupted run."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from mixed_traffic.benchmark.journal import journal_path
from mixed_traffic.benchmark.results import read_results

SUBMISSIONS = Path(__file__).resolve().parents[2] / "leaderboard" / "submissions"
# one worker: the two scenarios' tasks play side by side (lockstep), their records journalled as each episode ends
RUN = ["--scenarios", "paper-random", "dense-highway", "--episodes", "24", "--workers", "1", "--unsandboxed"]


def lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def evaluate(out: Path, *extra: str, kill_at: int | None = None) -> int | None:
    """Run ``evaluate random``; with ``kill_at``, SIGKILL it and its workers once its journal holds
    that many lines (the header and the records), wherever the run then is."""
    command = [sys.executable, "-m", "mixed_traffic.cli", "evaluate", "random", *RUN, "--no-progress"]
    command += ["--submissions", str(SUBMISSIONS), "--out", str(out), *extra]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 300
    while process.poll() is None and time.monotonic() < deadline:
        if kill_at is not None and lines(journal_path(out)) >= kill_at:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
            return None
        time.sleep(0.02)
    return process.wait(timeout=1)


def test_a_run_killed_at_random_moments_resumes_to_the_uninterrupted_results(tmp_path):
    whole = tmp_path / "whole.json"
    assert evaluate(whole) == 0 and not journal_path(whole).exists()
    resumed = tmp_path / "resumed.json"
    records = 2 * 24  # the two scenarios' episodes, all distinct with a random policy
    kill_at = sorted(random.Random(7).sample(range(2, records), 3))  # journal lines: the header, then records
    assert evaluate(resumed, kill_at=kill_at[0]) is None and lines(journal_path(resumed)) >= kill_at[0]
    for at in kill_at[1:]:
        assert evaluate(resumed, "--resume", kill_at=at) is None
    assert evaluate(resumed, "--resume") == 0
    assert read_results(resumed) == read_results(whole)
    alone = tmp_path / "alone.json"  # and both are the results of one task at a time
    assert evaluate(alone, "--lockstep", "1") == 0 and read_results(alone) == read_results(whole)
    assert not journal_path(resumed).exists()


def test_resume_refuses_another_runs_journal_and_a_fresh_run_keeps_an_unfinished_one(tmp_path):
    out = tmp_path / "r.json"
    assert evaluate(out, kill_at=5) is None
    journal = journal_path(out).read_bytes()
    done = subprocess.run(
        [sys.executable, "-m", "mixed_traffic.cli", "evaluate", "random", *RUN, "--no-progress"]
        + ["--submissions", str(SUBMISSIONS), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and "--resume continues it" in done.stderr and done.stderr.count("\n") == 1
    other = subprocess.run(
        [sys.executable, "-m", "mixed_traffic.cli", "evaluate", "random", *RUN[:-3], "--episodes", "12"]
        + ["--unsandboxed", "--workers", "1", "--no-progress", "--resume"]
        + ["--submissions", str(SUBMISSIONS), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert other.returncode == 2 and "journal of another run" in other.stderr and "episodes" in other.stderr
    assert journal_path(out).read_bytes() == journal  # nothing lost
