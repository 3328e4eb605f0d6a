"""Training runs against the faults a user's machine throws at them: killed processes, a
second trainer, cut or broken record files, changed settings, signals, full and read-only
disks, missing files."""

import errno
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from test_training import SHORT

from mixed_traffic.cli import main
from mixed_traffic.learning.training import Run, RunConfig, RunError, read_jsonl, train

CLI = [sys.executable, "-m", "mixed_traffic.cli"]
SETTINGS = {"seed": 0, "eval_every": 2, "eval_episodes": 1}


@pytest.fixture
def short(write_scenario):
    return write_scenario(SHORT, "short.toml")


def strip(records):
    return [{k: v for k, v in r.items() if k not in ("seconds", "wall_time")} for r in records]


def same_records(folder, straight):
    for name in ("epochs.jsonl", "evals.jsonl"):
        assert strip(read_jsonl(folder / name)) == strip(read_jsonl(straight / name)), name


def train_cli(short, folder, *extra, epochs=4):
    argv = ["train", "--agent", "ddqn", "--scenario", short, "--epochs", str(epochs), "--out", str(folder)]
    return main([*argv, "--eval-every", "2", "--eval-episodes", "1", "--no-progress", *extra])


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def killed_at(monkeypatch, epochs_done: int):
    """Make the next run die (as a kill would: no checkpoint) when ``epochs_done`` epochs are done."""
    played = Run._one_round

    def round_or_death(self, bar):
        if self.loop["epochs_done"] == epochs_done:
            raise KeyboardInterrupt
        played(self, bar)

    monkeypatch.setattr(Run, "_one_round", round_or_death)
    return lambda: monkeypatch.setattr(Run, "_one_round", played)


def wait_for(condition, seconds: float, what: str):
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


# A run killed before its first checkpoint, or whose checkpoint was deleted


def test_resume_of_a_run_killed_before_its_first_checkpoint_trains_it_again_from_epoch_0(tmp_path, short, monkeypatch):
    folder, settings = tmp_path / "run", {**SETTINGS, "scenario": short, "checkpoint_seconds": 1e9}
    revive = killed_at(monkeypatch, 1)
    with pytest.raises(KeyboardInterrupt):
        train(folder, "ddqn", epochs=4, **{**settings, "eval_every": 4})
    revive()
    assert not (folder / "checkpoint.pt").exists() and len(read_jsonl(folder / "epochs.jsonl")) == 1
    with pytest.raises(RunError, match="already holds a run"):
        train(folder, "ddqn", epochs=4, **{**settings, "eval_every": 4})
    train(folder, "ddqn", epochs=4, resume=True, **{**settings, "eval_every": 4})
    train(tmp_path / "straight", "ddqn", epochs=4, **{**settings, "eval_every": 4})
    same_records(folder, tmp_path / "straight")


def test_a_corrupted_checkpoint_deleted_as_the_error_says_trains_the_run_again(tmp_path, short, capsys):
    folder = tmp_path / "run"
    assert train_cli(short, folder) == 0
    (folder / "checkpoint.pt").write_bytes((folder / "checkpoint.pt").read_bytes()[:100])
    capsys.readouterr()
    assert train_cli(short, folder, "--resume") == 2
    line = one_line(capsys)
    assert "truncated or corrupted" in line and "delete checkpoint.pt and resume with --resume" in line
    (folder / "checkpoint.pt").unlink()
    assert train_cli(short, folder, "--resume") == 0
    assert train_cli(short, tmp_path / "straight") == 0
    same_records(folder, tmp_path / "straight")


def test_a_folder_cleared_by_hand_is_not_appended_to(tmp_path, short):
    folder, settings = tmp_path / "run", {**SETTINGS, "scenario": short}
    train(folder, "ddqn", epochs=4, **settings)
    for name in ("checkpoint.pt", "epochs.jsonl"):  # evals.jsonl, run.json... forgotten
        (folder / name).unlink()
    with pytest.raises(RunError, match="evals.jsonl"):
        train(folder, "ddqn", epochs=4, **settings)
    train(folder, "ddqn", epochs=4, resume=True, **settings)
    train(tmp_path / "straight", "ddqn", epochs=4, **settings)
    same_records(folder, tmp_path / "straight")


# Record files that do not match the checkpoint


def test_a_record_file_cut_short_of_the_checkpoint_is_refused_not_glued_to(tmp_path, short, capsys):
    folder = tmp_path / "run"
    assert train_cli(short, folder) == 0
    epochs = folder / "epochs.jsonl"
    cut = epochs.read_bytes()[:-40]  # half a line, that the checkpoint had seen whole
    epochs.write_bytes(cut)
    capsys.readouterr()
    assert train_cli(short, folder, "--resume", epochs=6) == 2
    line = one_line(capsys)
    assert str(epochs) in line and "does not match checkpoint.pt" in line
    assert epochs.read_bytes() == cut


def test_a_missing_evaluation_file_the_checkpoint_has_seen_is_refused(tmp_path, short):
    folder = tmp_path / "run"
    train(folder, "ddqn", epochs=4, scenario=short, **SETTINGS)
    (folder / "evals.jsonl").unlink()
    with pytest.raises(RunError, match="evals.jsonl does not match checkpoint.pt"):
        train(folder, "ddqn", epochs=6, scenario=short, resume=True, **SETTINGS)


def test_a_record_file_with_other_records_than_the_checkpoint_saw_is_refused(tmp_path, short):
    folder = tmp_path / "run"
    train(folder, "ddqn", epochs=4, scenario=short, **SETTINGS)
    epochs = folder / "epochs.jsonl"
    first, *rest = epochs.read_text().splitlines(keepends=True)
    two = '{"epoch": 0}\n' + '{"pad": "' + "x" * (len(first) - 25) + '"}\n'  # as many bytes as the first line
    assert len(two) == len(first)
    epochs.write_text(two + "".join(rest))
    with pytest.raises(RunError, match="holds 5 records where the checkpoint has seen 4"):
        train(folder, "ddqn", epochs=6, scenario=short, resume=True, **SETTINGS)


def test_a_checkpoint_from_before_the_record_counts_resumes_twice(tmp_path, short):
    import torch

    folder = tmp_path / "run"
    train(folder, "ddqn", epochs=4, scenario=short, **SETTINGS)
    saved = torch.load(folder / "checkpoint.pt", weights_only=True)
    del saved["loop"]["lines"]
    torch.save(saved, folder / "checkpoint.pt")
    train(folder, "ddqn", epochs=6, scenario=short, resume=True, **SETTINGS)
    train(folder, "ddqn", epochs=8, scenario=short, resume=True, **SETTINGS)
    assert [r["epoch"] for r in read_jsonl(folder / "epochs.jsonl")] == list(range(8))


# Settings on resume


@pytest.mark.parametrize(
    "changed",
    [{"eval_every": 4}, {"eval_episodes": 2}, {"threads": 2}, {"options": {"epsilon_decay_epochs": 7}}],
)
def test_resume_refuses_a_setting_that_shapes_the_records(tmp_path, short, changed):
    folder = tmp_path / "run"
    train(folder, "ddqn", epochs=4, scenario=short, **SETTINGS)
    asked = json.loads((folder / "run.json").read_text())
    ((key, value),) = changed.items()
    with pytest.raises(RunError, match=f"{key} = {asked[key]!r}, not {value!r}"):
        train(folder, "ddqn", epochs=6, scenario=short, resume=True, **{**SETTINGS, **changed})
    assert json.loads((folder / "run.json").read_text()) == asked


def test_resume_takes_more_epochs_not_fewer_and_run_and_summary_agree(tmp_path, short, capsys):
    folder = tmp_path / "run"
    assert train_cli(short, folder, epochs=4) == 0
    capsys.readouterr()
    assert train_cli(short, folder, "--resume", epochs=2) == 2
    assert "may keep or grow" in one_line(capsys)
    assert json.loads((folder / "run.json").read_text())["epochs"] == 4
    train(folder, "ddqn", epochs=6, scenario=short, resume=True, checkpoint_seconds=0, **SETTINGS)
    run, summary = (json.loads((folder / name).read_text()) for name in ("run.json", "summary.json"))
    assert run["epochs"] == summary["epochs"] == 6
    assert run["checkpoint_seconds"] == 0  # not a setting of the records: taken
    assert len(read_jsonl(folder / "epochs.jsonl")) == 6


def test_a_run_records_its_environment_and_a_resume_elsewhere_only_warns(tmp_path, short, caplog):
    from mixed_traffic.common import provenance

    folder = tmp_path / "run"
    summary = train(folder, "ddqn", epochs=2, scenario=short, **SETTINGS)
    run = json.loads((folder / "run.json").read_text())
    assert run["environment"]["packages"] == provenance.environment()["packages"] == summary["environment"]["packages"]
    run["environment"]["cpu"] = "another processor"
    (folder / "run.json").write_text(json.dumps(run))
    with caplog.at_level("WARNING", logger="mixed_traffic.learning.training"):
        train(folder, "ddqn", epochs=4, scenario=short, resume=True, **SETTINGS)
    assert any("cpu: 'another processor'" in r.getMessage() for r in caplog.records)
    assert json.loads((folder / "run.json").read_text())["environment"]["cpu"] == "another processor"


# Missing files, full and read-only disks, stale temporaries


def test_resume_without_run_json_is_one_line_naming_it(tmp_path, short, capsys):
    folder = tmp_path / "run"
    assert train_cli(short, folder) == 0
    (folder / "run.json").unlink()
    capsys.readouterr()
    assert train_cli(short, folder, "--resume") == 2
    line = one_line(capsys)
    assert str(folder / "run.json") in line and "missing" in line


def test_a_full_disk_under_the_checkpoint_is_one_line_naming_it(tmp_path, short, monkeypatch, capsys):
    """Every write of the checkpoint's temporary goes to /dev/full: the kernel's ENOSPC, through torch.save."""
    real = tempfile.mkstemp

    def onto_dev_full(*args, **kwargs):
        fd, name = real(*args, **kwargs)
        if ".checkpoint.pt." in name:
            os.close(fd)
            fd = os.open("/dev/full", os.O_WRONLY)
        return fd, name

    monkeypatch.setattr(tempfile, "mkstemp", onto_dev_full)
    folder = tmp_path / "run"
    assert train_cli(short, folder) == 2
    line = one_line(capsys)
    assert str(folder / "checkpoint.pt") in line and os.strerror(errno.ENOSPC) in line
    assert not list(folder.glob(".*.tmp"))
    monkeypatch.setattr(tempfile, "mkstemp", real)
    assert train_cli(short, folder, "--resume") == 0  # once there is room: no checkpoint, so from epoch 0


@pytest.fixture
def mounted(tmp_path):
    """A tmpfs of the given options at a fresh folder (root only), unmounted afterwards."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    points = []

    def mount(options: str) -> Path:
        point = tmp_path / f"mount{len(points)}"
        point.mkdir()
        if subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(point)]).returncode:
            pytest.skip("cannot mount a tmpfs here")
        points.append(point)
        return point

    yield mount
    for point in points:
        subprocess.run(["umount", "-l", str(point)])


@pytest.mark.parametrize("agent", ["ddqn", "safe-ddqn"])
def test_a_really_full_disk_is_one_line_naming_the_file(mounted, short, capsys, agent):
    folder = mounted("size=40k") / "run"
    code = main(
        ["train", "--agent", agent, "--scenario", short, "--epochs", "3", "--out", str(folder), "--no-progress"]
    )
    line = one_line(capsys)
    assert code == 2 and str(folder) in line and "No space left on device (the disk is full)" in line
    assert not list(folder.glob(".*.tmp"))


def test_a_read_only_out_folder_is_one_line_naming_it(tmp_path, short, capsys):
    if os.geteuid() == 0:
        point = tmp_path / "ro"
        point.mkdir()
        if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro", "tmpfs", str(point)]).returncode:
            pytest.skip("cannot mount a read-only tmpfs here")
    else:
        point = tmp_path / "ro"
        point.mkdir(mode=0o500)
    try:
        assert train_cli(short, point / "run") == 2
        line = one_line(capsys)
        assert str(point / "run") in line
        assert os.strerror(errno.EROFS) in line or os.strerror(errno.EACCES) in line
    finally:
        if os.geteuid() == 0:
            subprocess.run(["umount", "-l", str(point)])


def test_temporaries_left_by_killed_writes_are_removed_at_the_next_start(tmp_path, short):
    folder = tmp_path / "run"
    train(folder, "ddqn", epochs=2, scenario=short, **SETTINGS)
    left = [folder / ".checkpoint.pt.k3j_x9.tmp", folder / ".model.pt.0a1b2c.tmp"]
    for path in left:
        path.write_bytes(b"half a file")
    train(folder, "ddqn", epochs=4, scenario=short, resume=True, **SETTINGS)
    assert not any(path.exists() for path in left)


# Signals


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_saves_a_checkpoint_at_the_next_round_and_exits_with_one_line(tmp_path, short, signum):
    folder = tmp_path / "run"
    argv = ["train", "--agent", "ddqn", "--scenario", short, "--epochs", "400", "--out", str(folder)]
    argv += ["--eval-every", "200", "--eval-episodes", "1", "--no-progress"]
    process = subprocess.Popen([*CLI, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(
            lambda: len(read_jsonl(folder / "epochs.jsonl")) >= 3 if (folder / "epochs.jsonl").exists() else False,
            120,
            "3 epochs",
        )
        process.send_signal(signum)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 128 + signum
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"stopped by {signal.Signals(signum).name}" in lines[0], err
    # the checkpoint has seen every record written: nothing is played again
    from mixed_traffic.learner import read_checkpoint

    done = read_checkpoint(folder / "checkpoint.pt")["loop"]["epochs_done"]
    assert done == len(read_jsonl(folder / "epochs.jsonl")) >= 3
    assert f"after epoch {done} of 400" in lines[0]


# Two trainers, and workers whose parent dies


def test_a_second_trainer_in_a_folder_is_refused_naming_the_first(tmp_path, short, capsys):
    folder = tmp_path / "run"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\n"
            "from mixed_traffic.learning.training import Run, RunConfig\n"
            f"run = Run({str(folder)!r}, RunConfig(agent='random', scenario={short!r}, epochs=5))\n"
            "print('ready', flush=True)\n"
            "time.sleep(120)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "ready"
        code = main(
            ["train", "--agent", "random", "--scenario", short, "--epochs", "5", "--out", str(folder), "--resume"]
        )
        line = one_line(capsys)
        assert code == 2 and f"in use by process {holder.pid}" in line
    finally:
        holder.kill()
        holder.wait()
    # the kernel released the lock with the killed holder: the folder can be used at once
    assert (
        main(
            [
                "train",
                "--agent",
                "random",
                "--scenario",
                short,
                "--epochs",
                "5",
                "--out",
                str(folder),
                "--resume",
                "--no-progress",
            ]
        )
        == 0
    )


def _children(pid: int) -> list[int]:
    """Live children of ``pid`` with its command line (forked workers, not exec'd helpers)."""
    cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
                if int(stat.rsplit(")", 1)[1].split()[1]) == pid and (entry / "cmdline").read_bytes() == cmdline:
                    found.append(int(entry.name))
            except (OSError, ValueError, IndexError):
                pass
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal is Linux's")
def test_workers_of_reproduce_die_when_its_process_is_killed(tmp_path, short):
    out = tmp_path / "out"
    plan = (
        f"Plan(epochs=100_000, seeds=(0,), scenario={short!r}, eval_every=50, eval_episodes=1, epsilon_decay_epochs=2,"
        " variants=('safe-ddqn', 'ddqn'))"
    )
    parent = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "from mixed_traffic.learning.reproduce import Plan, reproduce\n"
            f"reproduce({str(out)!r}, {plan}, workers=2)\n",
        ]
    )
    folders = [out / agent / "seed-0" for agent in ("safe-ddqn", "ddqn")]
    workers = []
    try:
        wait_for(
            lambda: all((f / "epochs.jsonl").is_file() and read_jsonl(f / "epochs.jsonl") for f in folders),
            120,
            "both runs",
        )
        workers = _children(parent.pid)
        assert len(workers) == 2
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        wait_for(lambda: not any(_alive(pid) for pid in workers), 10, "the workers to die")
    finally:
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    # a rerun can take the folders over at once, and their records resume
    for agent, folder in zip(("safe-ddqn", "ddqn"), folders, strict=True):
        config = RunConfig(
            agent=agent,
            scenario=short,
            epochs=100_000,
            eval_every=50,
            eval_episodes=1,
            options={"epsilon_decay_epochs": 2},
        )
        Run(folder, config, resume=True).close()


def test_sigterm_to_reproduce_stops_every_run_at_a_checkpoint_with_one_line(tmp_path):
    out = tmp_path / "out"
    argv = [*CLI, "reproduce", "--out", str(out), "--epochs", "3000", "--seeds", "0", "--workers", "2", "--no-progress"]
    argv += ["--variants", "table4"]  # SafeRL and ConvRL, one worker each
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    folders = [out / agent / "seed-0" for agent in ("safe-ddqn", "ddqn")]
    workers = []
    try:
        wait_for(
            lambda: all((f / "epochs.jsonl").is_file() and read_jsonl(f / "epochs.jsonl") for f in folders),
            180,
            "both runs",
        )
        workers = _children(process.pid)
        process.send_signal(signal.SIGTERM)  # to the main process alone, as a scheduler would
        _, err = process.communicate(timeout=120)
    finally:
        process.kill()
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert process.returncode == 128 + signal.SIGTERM
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "keeps its last checkpoint" in lines[0], err
    assert not any(_alive(pid) for pid in workers)
    from mixed_traffic.learner import read_checkpoint

    for folder in folders:  # each run saved what it had done: nothing is played again
        done = read_checkpoint(folder / "checkpoint.pt")["loop"]["epochs_done"]
        assert done == len(read_jsonl(folder / "epochs.jsonl")) >= 1
