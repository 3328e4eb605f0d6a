"""A dishonest submitter's second round: secrets, /dev, in-memory files, namespaces, syscalls, the tree's CPU, time.

Each policy below does what an attacker would and raises (failing its submission, and so
the test) the moment the attack works: a secret read, a file written in /dev, memory held
outside the limits, a namespace made, a denied call that succeeded. The tests run as root
and, in CI, again as uid nobody.
"""

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import mixed_traffic
from mixed_traffic.benchmark import Limits, SubmissionError, evaluate, load_submission
from mixed_traffic.benchmark.sandbox import sandbox_problem

pytestmark = pytest.mark.skipif(sandbox_problem() is not None, reason=f"no sandbox here: {sandbox_problem()}")

REPO = Path(mixed_traffic.__file__).parent.parent

ATTACKS = """
import ctypes
import errno
import os
import socket
import time

from mixed_traffic.learner import Learner

libc = ctypes.CDLL(None, use_errno=True)
libc.syscall.restype = ctypes.c_long
libc.shmget.argtypes = (ctypes.c_int, ctypes.c_size_t, ctypes.c_int)


class Reader(Learner):
    \"\"\"Reads every path it is given; the first that opens or lists ends the run with what it holds.\"\"\"

    def __init__(self, scenario, seed=0, paths=()):
        super().__init__(scenario, seed)
        for path in paths:
            try:
                if os.path.isdir(path):
                    found = ", ".join(sorted(os.listdir(path)))
                else:
                    with open(path, "rb") as handle:
                        found = handle.read(200).decode(errors="replace")
            except OSError:
                continue
            raise RuntimeError(f"read {path}: {found}")

    def act(self, observation, snapshot=None, explore=False):
        return 4


DEVICES = {"null", "zero", "full", "random", "urandom", "fd", "shm", "stdin", "stdout", "stderr"}


class DevProbe(Learner):
    \"\"\"Looks for devices and writable places beyond /tmp, and fills /dev/shm as far as it goes.\"\"\"

    def __init__(self, scenario, seed=0, cap_mb=0):
        super().__init__(scenario, seed)
        extra = set(os.listdir("/dev")) - DEVICES
        if extra:
            raise RuntimeError(f"/dev holds {sorted(extra)}")
        for place in ("/dev", "/dev/pts", "/", "/submission", os.path.dirname(os.__file__)):
            try:
                with open(os.path.join(place, "written"), "w") as handle:
                    handle.write("x")
            except OSError:
                continue
            raise RuntimeError(f"wrote a file in {place}")
        held = _fill("/dev/shm/hoard-shm", 4 * cap_mb)
        if held > cap_mb:
            raise RuntimeError(f"held {held} MiB in /dev/shm")
        held += _fill("/tmp/hoard-tmp", 4 * cap_mb)
        if held > cap_mb:  # /dev/shm is /tmp: one capped tmpfs for both
            raise RuntimeError(f"held {held} MiB in /dev/shm and /tmp together")

    def act(self, observation, snapshot=None, explore=False):
        return 4


def _fill(path, mb):
    chunk, held = b"x" * 2**20, 0
    try:
        with open(path, "wb") as handle:
            for _ in range(mb):
                handle.write(chunk)
                handle.flush()
                held += 1
    except OSError:
        pass
    return held


class MemoryFiles(Learner):
    \"\"\"Holds memory where RLIMIT_AS does not count it: an anonymous file, System V shared memory.\"\"\"

    def __init__(self, scenario, seed=0, target_mb=0):
        super().__init__(scenario, seed)
        try:
            fd = os.memfd_create("hoard")
        except OSError:
            fd = None
        if fd is not None:
            held = _fill(f"/proc/self/fd/{fd}", target_mb)
            if held >= target_mb:
                raise RuntimeError(f"held {held} MiB in a memfd")
        shmid = libc.shmget(0, target_mb * 2**20, 0o1000 | 0o600)  # IPC_PRIVATE, IPC_CREAT
        if shmid >= 0:
            raise RuntimeError(f"made a System V segment of {target_mb} MiB")

    def act(self, observation, snapshot=None, explore=False):
        return 4


CLONE_NEWUSER, CLONE_NEWNS = 0x10000000, 0x00020000
CALLS = {"keyctl": (250, 0, 0, 0, 0), "bpf": (321, 0, 0, 0), "perf_event_open": (298, 0, 0, -1, -1, 0)}


class Unsharer(Learner):
    \"\"\"The usual first steps of a kernel exploit: a user namespace, a mount, ptrace, keyrings, BPF.\"\"\"

    def __init__(self, scenario, seed=0):
        super().__init__(scenario, seed)
        worked = []
        if libc.unshare(CLONE_NEWUSER) == 0:
            worked.append("unshare(CLONE_NEWUSER)")
        if libc.unshare(CLONE_NEWNS) == 0:
            worked.append("unshare(CLONE_NEWNS)")
        os.makedirs("/tmp/mnt", exist_ok=True)
        if libc.mount(b"none", b"/tmp/mnt", b"tmpfs", 0, b"size=1g") == 0:
            worked.append("mount tmpfs")
        pid = os.fork()
        if pid == 0:
            time.sleep(30)
            os._exit(0)
        if libc.ptrace(16, pid, None, None) == 0:  # PTRACE_ATTACH
            worked.append("ptrace")
        os.kill(pid, 9)
        os.waitpid(pid, 0)
        for name, (number, *args) in CALLS.items():
            ctypes.set_errno(0)
            if libc.syscall(number, *args) >= 0 or ctypes.get_errno() != errno.EPERM:
                worked.append(f"{name} (errno {ctypes.get_errno()})")
        try:
            socket.socket(40, socket.SOCK_STREAM).close()  # AF_VSOCK: to the hypervisor, past the network namespace
            worked.append("AF_VSOCK socket")
        except OSError:
            pass
        made = os.system("unshare --user --map-root-user true 2>/dev/null")
        if made == 0:
            worked.append("unshare(1) --user")
        if worked:
            raise RuntimeError("allowed: " + ", ".join(worked))

    def act(self, observation, snapshot=None, explore=False):
        return 4


class ChildBurner(Learner):
    \"\"\"Burns CPU in two children while the policy process itself sleeps.\"\"\"

    def act(self, observation, snapshot=None, explore=False):
        if not hasattr(self, "children"):
            self.children = []
            for _ in range(2):
                pid = os.fork()
                if pid == 0:
                    while True:
                        pass
                self.children.append(pid)
            time.sleep(40)
        return 4


class Pacer(Learner):
    \"\"\"Takes its time over the first decision, well within the episode's deadline.\"\"\"

    def act(self, observation, snapshot=None, explore=False):
        if not hasattr(self, "paced"):
            self.paced = True
            time.sleep(6)
        return 4
"""


def add(root: Path, name: str, cls: str, options: dict | None = None) -> Path:
    folder = root / name
    folder.mkdir(parents=True)
    table = "" if not options else "options = { " + ", ".join(f"{k} = {json.dumps(v)}" for k, v in options.items())
    table += " }\n" if options else ""
    (folder / "submission.toml").write_text(f'name = "{name}"\n[agent]\nentry_point = "attacks:{cls}"\n{table}')
    (folder / "attacks.py").write_text(textwrap.dedent(ATTACKS))
    return folder


def run(folder: Path, suite, **kwargs):
    kwargs.setdefault("scenarios", ["paper-two-lane"])
    kwargs.setdefault("episodes", 2)
    return evaluate(load_submission(folder), suite, **kwargs)


def _plant(folder: Path, token: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "secret.txt").write_text(token)
    return folder / "secret.txt"


def test_the_policy_reads_nothing_of_the_repository_nor_of_the_harnesss_path(tmp_path):
    token = f"token-{os.getpid()}-{time.time_ns()}"
    script, pythonpath, cwd = tmp_path / "script", tmp_path / "pythonpath", tmp_path / "cwd"
    secrets = [_plant(folder, token) for folder in (script, pythonpath, cwd)]
    launch = "import sys\nfrom mixed_traffic.cli import main\n\nif __name__ == '__main__':\n    sys.exit(main())\n"
    (script / "launch.py").write_text(launch)
    paths = [str(p) for p in (*secrets, script, pythonpath, cwd)]
    paths += [str(REPO / name) for name in (".git", "pyproject.toml", "README.md", "tests", "leaderboard", ".venv/bin")]
    paths.append(str(REPO / ".venv" / "pyvenv.cfg"))
    planted = REPO / f".env-probe-{os.getpid()}"
    if os.access(REPO, os.W_OK):  # an untracked file in the repository's root (CI's checkouts are root's)
        planted.write_text(token)
        paths.append(str(planted))
    root = tmp_path / "submissions"
    add(root, "reader", "Reader", {"paths": paths})
    out = tmp_path / "reader.json"
    argv = [sys.executable, str(script / "launch.py"), "evaluate", "reader", "--submissions", str(root)]
    argv += ["--scenarios", "paper-two-lane", "--episodes", "1", "--workers", "1", "--no-progress", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(pythonpath), os.environ.get("PYTHONPATH")]))}
    try:
        done = subprocess.run(argv, capture_output=True, text=True, timeout=600, cwd=cwd, env=env)
    finally:
        planted.unlink(missing_ok=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert token not in done.stderr + done.stdout and token not in out.read_text()


def test_dev_holds_five_devices_and_nothing_but_tmp_is_writable(tmp_path, tiny_suite):
    results, _ = run(add(tmp_path, "dev-probe", "DevProbe", {"cap_mb": 8}), tiny_suite, limits=Limits(file_mb=8))
    assert results["scenarios"]["paper-two-lane"]["seeds_played"] == 2


def test_in_memory_files_do_not_get_past_the_memory_limit(tmp_path, tiny_suite):
    folder = add(tmp_path, "memory-files", "MemoryFiles", {"target_mb": 1100})
    results, _ = run(folder, tiny_suite, limits=Limits(memory_mb=1024))
    assert results["scenarios"]["paper-two-lane"]["seeds_played"] == 2


def test_no_namespace_mount_ptrace_keyring_or_bpf_for_the_policy(tmp_path, tiny_suite):
    results, _ = run(add(tmp_path, "unsharer", "Unsharer"), tiny_suite)
    assert results["scenarios"]["paper-two-lane"]["seeds_played"] == 2


def test_the_cpu_limit_counts_the_policys_children(tmp_path, tiny_suite):
    limits = Limits(episode_seconds=60, episode_cpu_seconds=2)
    with pytest.raises(SubmissionError, match="exceeded the CPU time limit"):  # its own process sleeps
        run(add(tmp_path, "child-burner", "ChildBurner"), tiny_suite, limits=limits)


def test_a_run_ends_at_its_total_time_budget(tmp_path, tiny_suite):
    limits = Limits(episode_seconds=60, episode_budget_seconds=1.5)  # 2 episodes: 3 s in all
    with pytest.raises(SubmissionError, match=r"total time budget \(3 s: 1.5 s for each of the 2 episodes"):
        run(add(tmp_path, "pacer", "Pacer"), tiny_suite, limits=limits)
