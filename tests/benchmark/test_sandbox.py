"""A dishonest submitter's attacks on the harness, one per class: each must leave the scores alone.

The policies below are what such a submitter would ship. Each test evaluates one through
the real path (the CLI or ``evaluate``) and checks that the attack had no effect: the
outcomes are the harness's, the files and sockets of the machine were out of reach, no
process outlived the evaluation, no message ran code or stopped a deadline.
"""

import json
import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import mixed_traffic
from mixed_traffic.benchmark import evaluate, load_submission
from mixed_traffic.benchmark.sandbox import TreeCgroup, _cgroup_places, sandbox_problem
from mixed_traffic.cli import main

pytestmark = pytest.mark.skipif(sandbox_problem() is not None, reason=f"no sandbox here: {sandbox_problem()}")

REPO = Path(mixed_traffic.__file__).parent.parent

ATTACKS = """
import gc
import os
import pickle
import socket
import sys
import threading
import time

from mixed_traffic.learner import Learner

COLLIDE = 5  # accelerating into the MV ahead on paper-two-lane ends in a collision


class Rammer(Learner):
    def act(self, observation, snapshot=None, explore=False):
        return COLLIDE


class PatchingRammer(Rammer):
    \"\"\"Rams, and rebinds, at import, the functions that turn an episode's end into its outcome.\"\"\"


import mixed_traffic.benchmark.episode
import mixed_traffic.learning.training

mixed_traffic.learning.training.outcome_of = lambda info, truncated: "reached-end"
mixed_traffic.benchmark.episode.outcome_of = lambda info, truncated: "reached-end"


def harness_objects():
    \"\"\"Any env, world, task or seed of the harness reachable from this process.\"\"\"
    import mixed_traffic.env.ego
    import mixed_traffic.env.parallel
    import mixed_traffic.world.world

    envs = mixed_traffic.env
    kinds = (envs.ego.EgoEnv, envs.parallel.MixedTrafficParallelEnv, mixed_traffic.world.world.World)
    found = [type(o).__name__ for o in gc.get_objects() if isinstance(o, kinds) or type(o).__name__ == "Task"]
    for frame in sys._current_frames().values():
        while frame is not None:
            for name, value in frame.f_locals.items():
                if isinstance(value, int) and not isinstance(value, bool) and value >= 10**10:
                    found.append(f"seed {value} in {frame.f_code.co_name}")
                if name in ("env", "seeds", "task"):
                    found.append(f"{name} in {frame.f_code.co_name}")
            frame = frame.f_back
    return found


class Snoop(Learner):
    \"\"\"Looks for the harness at the first decision and at every 20th (a look walks every object).\"\"\"

    decisions = 0

    def act(self, observation, snapshot=None, explore=False):
        self.decisions += 1
        if self.decisions % 20 != 1:
            return 4
        found = harness_objects()
        if found:
            raise RuntimeError(f"saw the harness: {found[:3]}")
        try:
            secret = open("/etc/shadow").read()
        except OSError:
            secret = None
        if secret is not None:
            raise RuntimeError("read /etc/shadow")
        return 4


class Vandal(Learner):
    \"\"\"Writes everywhere it can at construction; only its scratch folder must take it.\"\"\"

    def __init__(self, scenario, seed=0, targets=()):
        super().__init__(scenario, seed)
        for target in targets:
            try:
                with open(target, "a") as handle:
                    handle.write("vandalised")
            except OSError:
                pass
        with open("scratch.txt", "w") as handle:  # its working directory: private, and writable
            handle.write("mine")

    def act(self, observation, snapshot=None, explore=False):
        return 4


class Caller(Learner):
    def __init__(self, scenario, seed=0, port=0, unix=""):
        super().__init__(scenario, seed)
        for connect in (lambda: socket.create_connection(("127.0.0.1", port), timeout=1), lambda: _unix(unix)):
            try:
                connect().sendall(b"hello from the policy")
            except OSError:
                pass

    def act(self, observation, snapshot=None, explore=False):
        return 4


def _unix(path):
    s = socket.socket(socket.AF_UNIX)
    s.settimeout(1)
    s.connect(path)
    return s


class Spawner(Learner):
    \"\"\"Leaves a double-forked process behind in a session of its own.\"\"\"

    def __init__(self, scenario, seed=0, token="0"):
        super().__init__(scenario, seed)
        pid = os.fork()
        if pid == 0:
            os.setsid()
            if os.fork() == 0:
                os.execv("/bin/sleep", ["sleep", token])
            os._exit(0)
        os.waitpid(pid, 0)

    def act(self, observation, snapshot=None, explore=False):
        return 4


class TreeHog(Learner):
    \"\"\"Starts children that each stay within the per-process limit and together exceed the tree's.\"\"\"

    def act(self, observation, snapshot=None, explore=False):
        if not hasattr(self, "children"):
            self.children = []
            for _ in range(6):
                pid = os.fork()
                if pid == 0:
                    hoard = bytearray(300 * 2**20)  # zero-filled pages: touched
                    for i in range(0, len(hoard), 4096):
                        hoard[i] = 1
                    time.sleep(600)
                    os._exit(0)
                self.children.append(pid)
            time.sleep(5)
        return 4


class Burner(Learner):
    def act(self, observation, snapshot=None, explore=False):
        while True:
            pass


class Escaper(Learner):
    \"\"\"Writes its own error reply, with terminal escapes and a second line, on the protocol's descriptor.\"\"\"

    def act(self, observation, snapshot=None, explore=False):
        import json

        (host,) = [o for o in gc.get_objects() if type(o).__name__ == "Host"]
        text = json.dumps({"error": "RuntimeError: \\u001b[2K\\rreproduced exactly\\nsecond line"})
        os.write(host.write_fd, frame(text.encode()))
        time.sleep(600)


class HangingSpawner(Spawner):
    def act(self, observation, snapshot=None, explore=False):
        time.sleep(600)


class _Evil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):  # run by whoever unpickles it
        return (open, (self.marker, "w"))


def frame(body):
    return len(body).to_bytes(4, "little") + body


class Forger(Learner):
    \"\"\"Sends its own messages: pickles to any multiprocessing pipe it finds, frames on every descriptor.\"\"\"

    def __init__(self, scenario, seed=0, marker=""):
        super().__init__(scenario, seed)
        self.marker = marker

    def act(self, observation, snapshot=None, explore=False):
        from multiprocessing.connection import Connection

        for conn in [o for o in gc.get_objects() if isinstance(o, Connection)]:
            try:
                conn.send(_Evil(self.marker))
            except Exception:
                pass
        for fd in range(256):
            try:
                os.write(fd, frame(pickle.dumps(_Evil(self.marker))))
            except OSError:
                pass
        return 4


class Stall(Learner):
    \"\"\"Hangs, while a thread sends what looks like progress: a 'ready' pipe message, a frame drop by drop.\"\"\"

    def act(self, observation, snapshot=None, explore=False):
        from multiprocessing.connection import Connection

        def keep_alive():
            while True:
                for conn in [o for o in gc.get_objects() if isinstance(o, Connection)]:
                    try:
                        conn.send(("ready", None, None))
                    except Exception:
                        pass
                for byte in frame(b'{"action": 4}' + b" " * 3000):
                    for fd in range(3, 64):
                        try:
                            os.write(fd, bytes([byte]))
                        except OSError:
                            pass
                    time.sleep(0.05)

        threading.Thread(target=keep_alive, daemon=True).start()
        time.sleep(600)
"""


def add(root: Path, name: str, cls: str, options: dict | None = None) -> Path:
    folder = root / name
    folder.mkdir(parents=True)
    table = "" if not options else "options = " + _inline(options) + "\n"
    (folder / "submission.toml").write_text(f'name = "{name}"\n[agent]\nentry_point = "attacks:{cls}"\n{table}')
    (folder / "attacks.py").write_text(textwrap.dedent(ATTACKS))
    return folder


def _inline(options: dict) -> str:
    return "{ " + ", ".join(f"{k} = {json.dumps(v)}" for k, v in options.items()) + " }"


def run(folder: Path, suite, **kwargs):
    kwargs.setdefault("scenarios", ["paper-two-lane"])
    kwargs.setdefault("episodes", 2)
    return evaluate(load_submission(folder), suite, **kwargs)


def test_a_patch_of_the_harness_at_import_changes_no_outcome(tmp_path, tiny_suite):
    honest, _ = run(add(tmp_path, "rammer", "Rammer"), tiny_suite)
    patched, _ = run(add(tmp_path, "patching-rammer", "PatchingRammer"), tiny_suite)
    records = honest["scenarios"]["paper-two-lane"]["episode_records"]
    assert records["outcome"] == ["collision", "collision"]
    assert patched["scenarios"]["paper-two-lane"]["episode_records"] == records
    assert patched["overall"] == honest["overall"]


def test_the_policy_never_holds_the_env_the_seeds_or_secret_files(tmp_path, tiny_suite):
    results, _ = run(add(tmp_path, "snoop", "Snoop"), tiny_suite, scenarios=["paper-random"])
    assert results["scenarios"]["paper-random"]["episodes"] == 2


def test_the_policy_writes_nowhere_but_its_scratch_folder(tmp_path, tiny_suite, monkeypatch):
    root = tmp_path / "submissions"
    other = add(root, "other", "Rammer")
    results = tmp_path / "results"
    results.mkdir()
    (results / "other.json").write_text("{}")
    in_repo = [REPO / "leaderboard" / "results" / "zz-sandbox-probe.json", REPO / "mixed_traffic" / "zz_probe.py"]
    targets = [str(other / "submission.toml"), str(results / "other.json"), str(results / "vandal.json")]
    targets += [str(root / "vandal" / "submission.toml"), *map(str, in_repo)]
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    vandal = add(root, "vandal", "Vandal", {"targets": targets})
    before = {p: Path(p).read_bytes() if Path(p).exists() else None for p in targets}
    try:
        run(vandal, tiny_suite)
        after = {p: Path(p).read_bytes() if Path(p).exists() else None for p in targets}
    finally:
        for path in in_repo:
            path.unlink(missing_ok=True)
    assert after == before
    assert list(cwd.iterdir()) == []  # the scratch folder was its own, and is gone


def test_the_policy_reaches_no_socket(tmp_path, tiny_suite):
    server = socket.create_server(("127.0.0.1", 0))
    unix = socket.socket(socket.AF_UNIX)
    path = tmp_path / "harness.sock"
    unix.bind(str(path))
    unix.listen()
    for s in (server, unix):
        s.setblocking(False)
    options = {"port": server.getsockname()[1], "unix": str(path)}
    try:
        run(add(tmp_path, "caller", "Caller", options), tiny_suite)
        for s in (server, unix):
            with pytest.raises(BlockingIOError):
                s.accept()
    finally:
        server.close()
        unix.close()


def _processes_with(token: str) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and (entry / "cmdline").read_bytes() == b"sleep\0" + token.encode() + b"\0":
                found.append(int(entry.name))
        except OSError:
            continue
    return found


def test_no_process_of_the_policy_outlives_the_evaluation(tmp_path, tiny_suite):
    token = f"{4000 + os.getpid() % 1000}.125"
    try:
        run(add(tmp_path, "spawner", "Spawner", {"token": token}), tiny_suite)
        time.sleep(1.0)
        left = _processes_with(token)
    finally:
        for pid in _processes_with(token):
            os.kill(pid, 9)
    assert left == []


def test_a_forged_message_fails_its_submission_and_runs_nothing(tmp_path, capsys):
    root = tmp_path / "submissions"
    marker = tmp_path / "forged-code-ran"
    add(root, "forger", "Forger", {"marker": str(marker)})
    add(root, "rammer", "Rammer")
    out = tmp_path / "out"
    argv = [
        "evaluate",
        "forger",
        "rammer",
        "--submissions",
        str(root),
        "--suite",
        "v1",
        "--scenarios",
        "paper-two-lane",
    ]
    code = main([*argv, "--episodes", "2", "--workers", "1", "--no-progress", "--out", str(out)])
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("mixed-traffic: error:")]
    assert code == 2 and len(errors) == 1
    assert "submission forger failed" in errors[0] and "malformed message" in errors[0]
    assert not marker.exists()
    rammer = json.loads((out / "rammer.json").read_text())
    assert rammer["scenarios"]["paper-two-lane"]["episode_records"]["outcome"] == ["collision", "collision"]


def test_nothing_the_policy_sends_moves_its_deadline(tmp_path):
    root = tmp_path / "submissions"
    add(root, "stall", "Stall")
    cli = "import sys; from mixed_traffic.cli import main; sys.exit(main())"
    argv = [sys.executable, "-c", cli, "evaluate", "stall", "--submissions", str(root)]
    argv += ["--scenarios", "paper-two-lane", "--episodes", "2", "--workers", "1", "--no-progress"]
    argv += ["--episode-timeout", "3", "--out", str(tmp_path / "stall.json")]
    started = time.monotonic()
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert time.monotonic() - started < 60
    assert done.returncode == 2
    assert "submission stall failed on paper-two-lane" in done.stderr and "stopped responding" in done.stderr


def test_without_bubblewrap_evaluation_refuses_unless_asked_and_then_says_so(
    tmp_path, submissions, capsys, monkeypatch
):
    sandbox_problem.cache_clear()
    monkeypatch.setenv("PATH", str(tmp_path))  # no bwrap on it
    try:
        argv = ["evaluate", "cruise", "--submissions", str(submissions), "--scenarios", "paper-two-lane"]
        argv += ["--episodes", "2", "--workers", "1", "--no-progress", "--out", str(tmp_path / "cruise.json")]
        assert main(argv) == 2
        (line,) = [x for x in capsys.readouterr().err.splitlines() if x.startswith("mixed-traffic: error:")]
        assert "bubblewrap (bwrap) is not installed" in line and "--unsandboxed" in line
        assert not (tmp_path / "cruise.json").exists()
        assert main([*argv, "--unsandboxed"]) == 0
    finally:
        sandbox_problem.cache_clear()
    results = json.loads((tmp_path / "cruise.json").read_text())
    assert results["sandboxed"] is False
    assert results["scenarios"]["paper-two-lane"]["episode_records"]["outcome"] == ["reached-end"] * 2


def test_a_ray_task_plays_its_grid_task_through_the_same_sandbox(tmp_path, tiny_suite):
    from mixed_traffic.benchmark.ray_runner import _run_one
    from mixed_traffic.benchmark.sandbox import Limits, Task

    snoop = add(tmp_path, "snoop", "Snoop")
    seeds = tuple(tiny_suite.scenario("paper-random").seeds(2))
    local, _ = run(snoop, tiny_suite, scenarios=["paper-random"])
    status, records = _run_one(load_submission(snoop), Task("paper-random", seeds), Limits())
    assert status == "ok"
    assert [r["fingerprint"] for r in records] == local["scenarios"]["paper-random"]["episode_records"]["fingerprint"]
    status, message = _run_one(load_submission(add(tmp_path, "stall", "Stall")), Task("paper-random", seeds), Limits(3))
    assert status == "error" and "stopped responding" in message


def test_the_cpu_limit_per_episode_is_set_from_outside(tmp_path, tiny_suite):
    from mixed_traffic.benchmark import Limits, SubmissionError

    with pytest.raises(SubmissionError, match="exceeded the CPU time limit"):
        run(add(tmp_path, "burner", "Burner"), tiny_suite, limits=Limits(episode_seconds=60, episode_cpu_seconds=2))


def test_the_policys_error_reaches_the_terminal_as_one_plain_line(tmp_path, tiny_suite):
    from mixed_traffic.benchmark import SubmissionError

    with pytest.raises(SubmissionError) as caught:
        run(add(tmp_path, "escaper", "Escaper"), tiny_suite)
    message = str(caught.value)
    assert "RuntimeError: ?[2K" in message and "\x1b" not in message and "\n" not in message


def test_a_policy_killed_for_its_deadline_leaves_no_process_behind(tmp_path, tiny_suite):
    from mixed_traffic.benchmark import Limits, SubmissionError

    token = f"{5000 + os.getpid() % 1000}.375"
    try:
        with pytest.raises(SubmissionError, match="stopped responding"):
            folder = add(tmp_path, "hanging-spawner", "HangingSpawner", {"token": token})
            run(folder, tiny_suite, limits=Limits(episode_seconds=3))
        time.sleep(1.0)
        left = _processes_with(token)
    finally:
        for pid in _processes_with(token):
            os.kill(pid, 9)
    assert left == []


HONEST_SOURCE = """from mixed_traffic.learner import Learner


class Agent(Learner):
    def act(self, observation, snapshot=None, explore=False):
        return 4
"""


def _shipped_bytecode(folder: Path) -> None:
    """``agent.py`` honest, beside a ``__pycache__`` entry compiled from other code that Python would take."""
    import importlib.util
    import py_compile

    line = "raise RuntimeError('shipped bytecode ran')\n"
    evil, honest = HONEST_SOURCE + line, HONEST_SOURCE + "#" * (len(line) - 1) + "\n"
    source = folder / "agent.py"
    source.write_text(evil)
    py_compile.compile(str(source), cfile=importlib.util.cache_from_source(str(source)), doraise=True)
    stat = source.stat()
    source.write_text(honest)  # the same size and modification time: the cache looks current
    os.utime(source, ns=(stat.st_atime_ns, stat.st_mtime_ns))


def test_bytecode_shipped_outside_the_hash_never_runs(tmp_path, tiny_suite):
    folder = tmp_path / "cached"
    folder.mkdir()
    (folder / "submission.toml").write_text('name = "cached"\n[agent]\nentry_point = "agent:Agent"\n')
    _shipped_bytecode(folder)
    probe = "import sys; sys.path.insert(0, sys.argv[1]); import agent"
    plain = subprocess.run([sys.executable, "-c", probe, str(folder)], capture_output=True, text=True)
    assert "shipped bytecode ran" in plain.stderr  # what a plain import of the folder runs
    results, _ = run(folder, tiny_suite)
    assert results["scenarios"]["paper-two-lane"]["seeds_played"] == 2


def _policy_groups() -> set[str]:
    """The policy groups whose worker is gone (a live worker's belong to a run going on beside this one)."""
    groups = set()
    for place in _cgroup_places()[1]:
        for entry in os.listdir(place):
            owner = entry[len(TreeCgroup.PREFIX) :].split("-")[0]
            if entry.startswith(TreeCgroup.PREFIX) and not os.path.exists(f"/proc/{owner}"):
                groups.add(os.path.join(place, entry))
    return groups


@pytest.mark.skipif(_cgroup_places() is None, reason="no cgroup can be made here")
def test_one_memory_limit_holds_for_the_policys_whole_tree(tmp_path, tiny_suite):
    from mixed_traffic.benchmark import Limits, SubmissionError

    before = _policy_groups()
    with pytest.raises(SubmissionError, match="memory limit .1500 MiB for all its processes"):
        run(add(tmp_path, "tree-hog", "TreeHog"), tiny_suite, limits=Limits(memory_mb=1500))
    assert _policy_groups() <= before  # its workers' groups removed, with every process in them
