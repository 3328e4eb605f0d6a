"""Running a submission: trusted worker processes with the env, the policy in a sandbox apart.

Two kinds of process, and only one of them runs submitted code:

- **Trusted workers** (forked from a ``forkserver`` that has imported the harness and
  nothing of the submission's) build the env, step it, decide every episode's outcome and
  write its record, and report to the harness over ``multiprocessing`` pipes.
- **The policy process** of each worker (:class:`PolicyProcess`, running
  :mod:`~mixed_traffic.benchmark.policy_host`) imports the submission and answers, per
  decision, the ego's observation and the traffic snapshot with one action, in the
  data-only messages of :mod:`~mixed_traffic.benchmark.protocol`. It runs under
  bubblewrap (``bwrap``): no network, a read-only view of only what it must import
  (:func:`policy_paths`: the interpreter, the standard library, the environment's
  site-packages, the package's folders) and the submission's files, a private capped
  ``/tmp`` as its working directory (``/dev/shm`` too), a read-only ``/dev`` of five
  devices, its own pid namespace (every process it starts dies with it), a seccomp filter
  (:mod:`~mixed_traffic.benchmark.syscalls`), and limits on address space, processes, file
  size and open files that every process it starts inherits, and, where a cgroup can be
  made (:class:`TreeCgroup`), one limit on the memory and the processes of the whole tree.
  Run as root, it gives up root for a uid of its own first; not root, it runs in a user
  namespace in which it can make no other. The submission's ``__pycache__`` folders are
  not copied in: bytecode outside the submission's hash never runs.

The worker holds the deadlines: a wall clock per episode (learner construction included)
and a CPU-time limit per episode for the policy's whole tree, which it reads about once a
second while it waits, each charged per episode where a worker plays several tasks side by
side (:mod:`~mixed_traffic.benchmark.lockstep`); the pool holds the run's total budget. Nothing the policy sends
moves them. An exception in the submission, an
invalid action or message, a policy process that dies (segfault, ``os._exit``, a limit)
or one that stops replying is a :class:`SubmissionError`: the workers and their policy
processes are killed, the harness carries on.

``sandboxed=False`` runs the policy process without bubblewrap (the same protocol and
limits, but the filesystem, network and processes of the machine are within its reach);
results then say ``"sandboxed": false``.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import math
import multiprocessing
import os
import select
import shutil
import signal
import site
import stat
import subprocess
import sys
import sysconfig
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

import mixed_traffic
from mixed_traffic.benchmark import protocol, syscalls
from mixed_traffic.benchmark.submission import (
    HASH_SKIPPED,
    Submission,
    SubmissionError,
    files_sha256,
)

# The policy host, from the very source tree this harness runs (not whichever one sys.path would find),
# with the harness's site-packages and nothing else of its sys.path
_HOST = (
    "import site, sys; [site.addsitedir(p) for p in {sites!r}]; sys.path.insert(0, {root!r}); "
    "from mixed_traffic.benchmark.policy_host import main; main()"
)
PACKAGE_PARTS = ("mixed_traffic", "mixed_traffic.agents")  # what the policy imports, beside the scenario files
GRACE_SECONDS = 30.0  # [s] the harness waits this much longer on a worker than the worker on its policy
SANDBOX_SUBMISSION = "/submission"  # where the policy process sees the submission's files


class SandboxUnavailable(RuntimeError):
    """Sandboxed evaluation asked for, but bubblewrap is missing or cannot start here."""


class PolicyError(RuntimeError):
    """The policy process failed: its own error, a bad message, a death or a deadline; ``slot``:
    the lockstep slot it is known to concern, else None."""

    def __init__(self, message: str, slot: int | None = None):
        super().__init__(message)
        self.slot = slot


@dataclass(frozen=True)
class Limits:
    episode_seconds: float = 120.0  # [s] wall clock per episode (or training epoch), learner construction included
    startup_seconds: float = 300.0  # [s] wall clock for a policy process to start and import the harness
    memory_mb: int = 4096  # [MiB] address space of each process of the policy, and memory of all of them together
    episode_cpu_seconds: int = 120  # [s] CPU time of the policy's tree (its children included) per episode
    processes: int = 64  # processes and threads the policy may run at once
    file_mb: int = 64  # [MiB] largest file the policy may write, and the size of its /tmp (and /dev/shm)
    episode_budget_seconds: float = 10.0  # [s] wall clock per episode the run may play, on average
    planned_episodes: int | None = None  # the most episodes the run may play (the suite's size); None: no budget

    @property
    def total_seconds(self) -> float:
        """[s] the wall clock of the submission's whole run, from its first policy process ready."""
        return math.inf if self.planned_episodes is None else self.planned_episodes * self.episode_budget_seconds


@dataclass(frozen=True)
class Task:
    """Play ``seeds`` of ``scenario``: greedy (deployment), or training epochs of one learner seed."""

    scenario: str
    seeds: tuple[int, ...]  # env seeds, one episode each
    training_seed: int | None = None  # training track: one learner trained over all the seeds, exploring
    learner_seed: int | None = None  # deployment: the learner's seed (None: the first env seed, results format 1)
    first_episode: int | None = None  # deployment: the index of the first seed in its scenario (format 2),
    # which picks the checkpoint of each episode; None: the env seed does (format 1)
    held_out: bool = False  # the seeds are secret: failures name episodes, not seeds

    def where(self) -> str:
        """The task's place in a message: its seeds, or for held-out seeds its episodes' indices."""
        if self.held_out:
            first = self.first_episode or 0
            kind = "epochs" if self.training_seed is not None else "episodes"
            return f"{kind} {first}..{first + len(self.seeds) - 1}"
        return f"seeds {self.seeds[0]}..{self.seeds[-1]}"


class TreeCgroup:
    """A control group for the policy process and everything it starts: one memory and process limit for all.

    Per-process limits (``RLIMIT_AS``, ``RLIMIT_NPROC``) bound each process; a cgroup bounds
    their sum. It needs a cgroup this process may create and write: root in a container, or a
    delegated cgroup (cgroup v2 with the memory and pids controllers, or v1's ``memory`` and
    ``pids`` hierarchies). :meth:`create` returns None where there is none; the per-process
    limits then hold alone (``docs/benchmark.md``).
    """

    PREFIX = "mixed-traffic-policy-"
    _made = 0

    def __init__(self, folders: list[str], v2: bool):
        self.folders, self.v2 = folders, v2

    @classmethod
    def create(cls, memory_mb: int, processes: int) -> TreeCgroup | None:
        cls._made += 1
        name = f"{cls.PREFIX}{os.getpid()}-{cls._made}"
        places = _cgroup_places()
        if places is None:
            return None
        v2, parents = places
        folders = []
        try:
            for parent in parents:
                _remove_stale(parent)
                folder = os.path.join(parent, name)
                os.mkdir(folder)
                folders.append(folder)
            group = cls(folders, v2)
            group._limit(memory_mb * 2**20, processes)
            return group
        except OSError:
            cls(folders, v2).remove()
            return None

    def _limit(self, memory: int, processes: int) -> None:
        files = {name: os.path.join(folder, name) for folder in self.folders for name in os.listdir(folder)}
        settings = [("memory.max", memory), ("memory.swap.max", 0), ("memory.oom.group", 1)]
        settings = settings if self.v2 else [("memory.limit_in_bytes", memory)]
        settings += [("memory.memsw.limit_in_bytes", memory)]  # v1: swap counted in the same limit
        settings += [("pids.max", processes)] if processes else []
        for key, value in settings:
            if key in files:
                with open(files[key], "w") as handle:
                    handle.write(str(value))
            elif key in ("memory.max", "memory.limit_in_bytes"):
                raise OSError(f"no {key}")

    def wrap(self, argv: list[str]) -> list[str]:
        """``argv`` run inside the group from its first instruction (no fork escapes the move)."""
        procs = [os.path.join(folder, "cgroup.procs") for folder in self.folders]
        script = 'for f in "$@"; do [ "$f" = -- ] && break; echo $$ > "$f" || exit 111; shift; done; shift; exec "$@"'
        return ["/bin/sh", "-c", script, "sh", *procs, "--", *argv]

    def cpu_seconds(self) -> float | None:
        """[s] CPU time of every process the group has held (cgroup v2 ``cpu.stat``, v1 ``cpuacct.usage``),
        or None where the group counts none."""
        for folder in self.folders:
            try:
                if self.v2:
                    with open(os.path.join(folder, "cpu.stat")) as handle:
                        fields = dict(line.split()[:2] for line in handle if len(line.split()) >= 2)
                    return int(fields["usage_usec"]) / 1e6
                if os.path.exists(os.path.join(folder, "cpuacct.usage")):
                    with open(os.path.join(folder, "cpuacct.usage")) as handle:
                        return int(handle.read()) / 1e9
            except (OSError, ValueError, KeyError):
                continue
        return None

    def out_of_memory(self) -> bool:
        """Whether the kernel killed a process of the group for its memory limit."""
        for folder in self.folders:
            for name in ("memory.events", "memory.oom_control"):
                try:
                    with open(os.path.join(folder, name)) as handle:
                        fields = dict(line.split()[:2] for line in handle if len(line.split()) >= 2)
                except OSError:
                    continue
                if int(fields.get("oom_kill", "0")) > 0:
                    return True
        return False

    def remove(self) -> None:
        """Kill whatever is left in the group, then remove it."""
        for folder in self.folders:
            for _ in range(50):
                pids = _read_pids(folder)
                if not pids:
                    break
                for pid in pids:
                    try:
                        os.kill(pid, 9)
                    except (ProcessLookupError, PermissionError):
                        pass
                time.sleep(0.02)
            try:
                os.rmdir(folder)
            except OSError:
                pass


def _read_pids(folder: str) -> list[int]:
    try:
        with open(os.path.join(folder, "cgroup.procs")) as handle:
            return [int(line) for line in handle if line.strip()]
    except (OSError, ValueError):
        return []


def _remove_stale(parent: str) -> None:
    """Empty groups a killed worker left behind (their worker's pid no longer runs)."""
    for entry in os.listdir(parent):
        if entry.startswith(TreeCgroup.PREFIX):
            owner = entry[len(TreeCgroup.PREFIX) :].split("-")[0]
            if owner.isdigit() and not os.path.exists(f"/proc/{owner}") and not _read_pids(os.path.join(parent, entry)):
                try:
                    os.rmdir(os.path.join(parent, entry))
                except OSError:
                    pass


@functools.cache
def _cgroup_places() -> tuple[bool, list[str]] | None:
    """(cgroup v2?, the folders to make a policy's group in), or None where no group can be made here."""
    try:
        with open("/proc/self/mountinfo") as handle:
            mounts = [line.split() for line in handle]
        with open("/proc/self/cgroup") as handle:
            own = [line.rstrip("\n").split(":", 2) for line in handle]
    except OSError:
        return None
    for fields in mounts:  # cgroup v2 with both controllers delegated to this process's group
        dash = fields.index("-")
        if fields[dash + 1] == "cgroup2":
            path = next((p for h, c, p in own if h == "0"), None)
            folder = os.path.join(fields[4], (path or "/").lstrip("/"))
            try:
                with open(os.path.join(folder, "cgroup.subtree_control")) as handle:
                    enabled = handle.read().split()
            except OSError:
                continue
            if {"memory", "pids"} <= set(enabled) and os.access(folder, os.W_OK):
                return True, [folder]
    folders = []
    for controller in ("memory", "pids"):  # cgroup v1: one hierarchy per controller
        path = next((p for h, c, p in own if controller in c.split(",")), None)
        mount = next((f[4] for f in mounts if f[f.index("-") + 1] == "cgroup" and controller in f[-1].split(",")), None)
        if path is None or mount is None:
            return None
        folder = os.path.join(mount, path.lstrip("/"))
        if not os.access(folder, os.W_OK):
            return None
        folders.append(folder)
    path = next((p for h, c, p in own if "cpuacct" in c.split(",")), None)  # optional: the tree's CPU time
    mount = next((f[4] for f in mounts if f[f.index("-") + 1] == "cgroup" and "cpuacct" in f[-1].split(",")), None)
    if path is not None and mount is not None and os.access(os.path.join(mount, path.lstrip("/")), os.W_OK):
        folders.append(os.path.join(mount, path.lstrip("/")))
    return False, list(dict.fromkeys(folders))


@functools.cache
def sandbox_problem() -> str | None:
    """Why the policy cannot be sandboxed here (one line), or None when bubblewrap works."""
    bwrap = shutil.which("bwrap")
    if bwrap is None:
        return "bubblewrap (bwrap) is not installed (Debian/Ubuntu: apt-get install bubblewrap)"
    try:
        seccomp = syscalls.filter_fd()
    except syscalls.FilterUnavailable as error:
        return str(error)
    argv = [bwrap, *_namespaces(), "--seccomp", str(seccomp), "--ro-bind", "/", "/", "--proc", "/proc", "--"]
    try:
        done = subprocess.run([*argv, "/bin/true"], capture_output=True, text=True, timeout=30, pass_fds=(seccomp,))
    except (OSError, subprocess.SubprocessError) as error:
        return f"bubblewrap (bwrap) cannot start: {error}"
    finally:
        os.close(seccomp)
    if done.returncode != 0:
        reason = (done.stderr.strip().splitlines() or [f"exit code {done.returncode}"])[-1]
        return f"bubblewrap (bwrap) cannot create its namespaces here: {reason[:200]}"
    return None


@functools.cache
def sandbox_warning() -> str | None:
    """What the sandbox lacks here that it has elsewhere (one line), or None."""
    if os.geteuid() != 0 and not _disables_userns():
        return (
            "this bubblewrap has no --disable-userns (0.8 or newer has it): the policy's seccomp filter "
            "alone keeps it from making user namespaces"
        )
    return None


@functools.cache
def _disables_userns() -> bool:
    try:
        done = subprocess.run([shutil.which("bwrap") or "bwrap", "--help"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return False
    return "--disable-userns" in done.stdout + done.stderr


def _namespaces() -> list[str]:
    if os.geteuid() == 0:  # root: no user namespace, so that the policy can run as a uid of its own
        return ["--unshare-ipc", "--unshare-pid", "--unshare-net", "--unshare-uts", "--unshare-cgroup-try"]
    # not root: a user namespace of its own, in which no further one can be made
    return ["--unshare-all", "--unshare-user", *(["--disable-userns"] if _disables_userns() else [])]


def _package_folders() -> list[str]:
    """The folders of the package's parts the policy imports (the learners' and scenarios' included)."""
    from mixed_traffic.scenarios.files import builtin_folder

    folders = [str(builtin_folder())]
    for name in PACKAGE_PARTS:
        folders += list(importlib.util.find_spec(name).submodule_search_locations or ())
    return folders


def _site_folders() -> list[str]:
    """The site-packages of the harness's environment that are on its path (third-party libraries)."""
    return [p for p in site.getsitepackages() if p in sys.path and os.path.isdir(p)]


def _interpreter() -> str:
    return os.path.realpath(sys.executable)


def policy_paths() -> list[str]:
    """What the policy process sees of this machine, read-only, beside the system's (:data:`SYSTEM_PATHS`):
    the interpreter, its shared library, the standard library, the environment's site-packages and
    the package's folders. Nothing else of the harness's ``sys.path`` (the script's folder, the
    working directory, ``PYTHONPATH``), of the repository (``.git``, ``.venv`` beyond its
    site-packages, untracked files, run folders) or of the harness's home."""
    paths = [_interpreter(), os.path.dirname(os.__file__), *_site_folders(), *_package_folders()]
    if sysconfig.get_config_var("Py_ENABLE_SHARED"):
        library = os.path.join(sysconfig.get_config_var("LIBDIR") or "", sysconfig.get_config_var("INSTSONAME") or "")
        paths.append(library)
    paths += [os.path.realpath(p) for p in paths]
    return sorted({p for p in paths if os.path.exists(p)})


SYSTEM_PATHS = ("/usr", "/etc/ld.so.cache", "/etc/ld.so.conf", "/etc/ld.so.conf.d", "/etc/alternatives")
SYSTEM_PATHS += ("/etc/localtime", "/etc/passwd", "/etc/group")
DEVICES = ("null", "zero", "full", "random", "urandom")  # the whole of its /dev, with /dev/fd and /dev/std*


def _bind_arguments(paths: list[str]) -> list[str]:
    """``--ro-bind`` for each path not inside another, its missing parents made traversable (0755)."""
    args, bound, made = [], [], {"/", "/tmp", "/dev"}
    for path in sorted(set(SYSTEM_PATHS) | set(paths)):
        if not os.path.exists(path) or any(path == b or path.startswith(b.rstrip("/") + "/") for b in bound):
            continue
        parents = Path(path).parents
        for parent in reversed([str(p) for p in parents]):
            if parent not in made:
                args += ["--perms", "0755", "--dir", parent]
                made.add(parent)
        args += ["--ro-bind", path, path]
        bound.append(path)
    for link in ("/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
        if os.path.islink(link):
            args += ["--symlink", os.readlink(link), link]
        elif os.path.isdir(link):
            args += ["--ro-bind", link, link]
    return args


def _dev_arguments() -> list[str]:
    """A read-only ``/dev`` of a few devices; ``/dev/shm`` is ``/tmp`` (one capped tmpfs for both)."""
    args = ["--tmpfs", "/dev"]
    for name in DEVICES:
        args += ["--dev-bind", f"/dev/{name}", f"/dev/{name}"]
    args += ["--symlink", "/proc/self/fd", "/dev/fd", "--symlink", "/tmp", "/dev/shm"]
    for number, name in enumerate(("stdin", "stdout", "stderr")):
        args += ["--symlink", f"/proc/self/fd/{number}", f"/dev/{name}"]
    return [*args, "--remount-ro", "/dev"]


def sandbox_command(host: list[str], submission: str, limits: Limits, info_fd: int, seccomp_fd: int) -> list[str]:
    """The ``bwrap`` command line that runs ``host`` (a command) in the policy's sandbox."""
    env = {"PATH": "/usr/bin:/bin", "HOME": "/tmp", "TMPDIR": "/tmp", "LANG": "C.UTF-8", "OMP_NUM_THREADS": "1"}
    args = [shutil.which("bwrap") or "bwrap", *_namespaces(), "--die-with-parent", "--new-session", "--as-pid-1"]
    args += ["--cap-drop", "ALL"]
    if os.geteuid() == 0:
        args += ["--cap-add", "CAP_SETUID", "--cap-add", "CAP_SETGID"]  # to give up root, at once
    args += ["--hostname", "sandbox", "--clearenv", "--info-fd", str(info_fd), "--seccomp", str(seccomp_fd)]
    for key, value in env.items():
        args += ["--setenv", key, value]
    # /tmp first: a package installed under /tmp is bound over it, not hidden by it
    args += ["--perms", "1777", "--size", str(limits.file_mb * 2**20), "--tmpfs", "/tmp"]
    args += _bind_arguments(policy_paths())
    args += ["--ro-bind", submission, SANDBOX_SUBMISSION, "--proc", "/proc", *_dev_arguments()]
    args += ["--remount-ro", "/", "--chdir", "/tmp"]  # the root's folders, made for the binds, take no files
    return [*args, "--", *host]


def stage_submission(submission: Submission) -> str:
    """A world-readable copy of the submission's files, checked against the hash it was loaded with.

    Files are copied as streams, each opened without following a link; links are copied as
    links and then refused, as is a copy whose files differ from those hashed when the folder
    was loaded (the folder changed in between). ``__pycache__`` folders are left behind: they
    are outside the submission's hash (:func:`~mixed_traffic.benchmark.submission.files_sha256`),
    so bytecode shipped there must not run in place of the sources the hash covers.
    """
    folder = submission.folder
    staged = tempfile.mkdtemp(prefix="mixed-traffic-submission-")
    target = os.path.join(staged, "files")
    try:
        ignore = shutil.ignore_patterns(*HASH_SKIPPED)
        shutil.copytree(folder, target, symlinks=True, ignore=ignore, copy_function=_copy_plain_file)
        if files_sha256(target, max_bytes=2**62) != submission.files_sha256:
            raise SubmissionError(f"the files of {folder} changed since it was loaded: evaluate it again")
    except (OSError, shutil.Error, SubmissionError) as error:
        shutil.rmtree(staged, ignore_errors=True)
        if isinstance(error, SubmissionError):
            raise SubmissionError(str(error).replace(target, folder)) from None
        reason = str(error).strip().splitlines()[0][:200] if str(error).strip() else type(error).__name__
        raise SubmissionError(f"cannot copy the files of {folder} for its policy process: {reason}") from None
    for root, _, files in os.walk(staged):
        os.chmod(root, 0o755)
        for name in files:
            os.chmod(os.path.join(root, name), 0o644)
    return target


def _copy_plain_file(source: str, target: str) -> None:
    fd = os.open(source, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    with os.fdopen(fd, "rb") as reading:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(f"{source} is not a plain file")
        with open(target, "wb") as writing:
            shutil.copyfileobj(reading, writing, 2**20)


class PolicyProcess:
    """The submission's policy in its own (sandboxed) process; every reply checked, deadlines kept here."""

    def __init__(self, staged: str, limits: Limits, sandboxed: bool = True):
        self.limits = limits
        self.deadline = time.monotonic() + limits.startup_seconds
        self.window = limits.startup_seconds
        to_host, self._to_host = os.pipe()
        self._from_host, from_host = os.pipe()
        info_read, info_write = os.pipe()
        os.set_blocking(self._to_host, False)
        code = _HOST.format(sites=_site_folders(), root=str(Path(mixed_traffic.__file__).parent.parent))
        host = [_interpreter(), "-I", "-S", "-c", code]
        host += ["--read-fd", str(to_host), "--write-fd", str(from_host)]
        # unsandboxed, a process count would be the user's whole count (and root has none)
        processes = limits.processes if sandboxed else 0
        host += ["--memory-mb", str(limits.memory_mb), "--processes", str(processes)]
        host += ["--file-mb", str(limits.file_mb)]
        self._scratch, self._closed, self.pid = None, False, None
        self._cpu_start, self._cpu_checked = 0.0, time.monotonic()
        self.check: Callable[[], None] = self._check_cpu  # about once a second while it runs
        passed = [to_host, from_host, info_write]  # the child's ends, closed here once it has them
        if sandboxed:
            if os.geteuid() == 0:
                host += ["--uid", str(100_000 + os.getpid())]  # a uid of its own: its process count is its own
            passed.append(syscalls.filter_fd())
            host += ["--submission", SANDBOX_SUBMISSION]
            argv = sandbox_command(host, staged, limits, info_write, passed[-1])
            cwd, env = "/", {}
        else:
            self._scratch = tempfile.mkdtemp(prefix="mixed-traffic-policy-")
            argv, cwd = [*host, "--submission", staged], self._scratch
            env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": self._scratch, "OMP_NUM_THREADS": "1"}
        self.cgroup = TreeCgroup.create(limits.memory_mb, processes)
        if self.cgroup is not None:
            argv = self.cgroup.wrap(argv)
        try:
            self.process = subprocess.Popen(
                argv,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                pass_fds=passed,
                cwd=cwd,
                env=env,
                start_new_session=True,
            )
        except OSError as error:
            for fd in (*passed, info_read, self._to_host, self._from_host):
                os.close(fd)
            if self.cgroup is not None:
                self.cgroup.remove()
            raise PolicyError(f"its policy process could not start: {error}") from None
        finally:
            if hasattr(self, "process"):
                for fd in passed:
                    os.close(fd)
        self._buffer = bytearray()
        try:
            self.pid = self.process.pid if not sandboxed else self._sandbox_pid(info_read)
            self.request(None, "ok")  # the host's hello, once it has imported the harness
        except BaseException:
            self.close()
            raise
        finally:
            os.close(info_read)

    def _sandbox_pid(self, fd: int) -> int | None:
        """The policy process's pid as bubblewrap reports it (``--info-fd``)."""
        data = b""
        while time.monotonic() < self.deadline:
            ready, _, _ = select.select([fd], [], [], max(0.0, self.deadline - time.monotonic()))
            chunk = os.read(fd, 4096) if ready else b""
            if not chunk:
                break
            data += chunk
            try:
                return int(json.loads(data)["child-pid"])
            except (ValueError, KeyError, TypeError):
                continue
        return None

    def start_episode(self) -> None:
        """A new episode's deadline, and its CPU time counted from now."""
        self.deadline, self.window = time.monotonic() + self.limits.episode_seconds, self.limits.episode_seconds
        self._cpu_start, self._cpu_checked = self.cpu_seconds(), time.monotonic()

    def _check_cpu(self) -> None:
        """Kill it once it has spent more than its CPU time this episode, or once the kernel has killed
        any process of its tree for the memory limit (checked about once a second)."""
        if self.cgroup is not None and self.cgroup.out_of_memory():
            raise PolicyError(
                f"its policy process exceeded the memory limit ({self.limits.memory_mb} MiB for all its processes)"
            )
        if self.cpu_seconds() - self._cpu_start > self.limits.episode_cpu_seconds:
            raise PolicyError(
                f"its policy process exceeded the CPU time limit ({self.limits.episode_cpu_seconds} s in an episode)"
            )

    def cpu_seconds(self) -> float:
        """[s] CPU time the policy process and every process it started have used: its control
        group's count where it has one with CPU accounting, else the sum over its process tree."""
        counted = self.cgroup.cpu_seconds() if self.cgroup is not None else None
        if counted is not None:
            return counted
        return 0.0 if self.pid is None else tree_cpu_seconds(self.pid)

    def request(self, message: bytes | None, expected: str, count: int = 1):
        """Send ``message`` (a frame), return the value of the reply ``{expected: value}`` (``count`` actions)."""
        if message is not None:
            if len(message) > protocol.MAX_REQUEST:
                raise PolicyError(f"a request of {len(message)} bytes is too large for the protocol")
            try:
                written = os.write(self._to_host, message)
            except (BlockingIOError, BrokenPipeError):
                written = -1
            if written != len(message):
                raise PolicyError(self._death() if self.process.poll() is not None else "it stopped reading requests")
        body = self._reply()
        try:
            value = protocol.parse_reply(body, expected, count)
        except protocol.ProtocolError as error:
            raise PolicyError(str(error)) from None
        if isinstance(value, protocol.PolicyFailure):
            line = "".join(c if c.isprintable() else "?" for c in value.strip()[:400])  # no terminal escapes
            raise PolicyError(line or "it reported an empty error", value.slot)
        return value

    def _reply(self) -> bytes:
        while True:
            if len(self._buffer) >= 4:
                size = int.from_bytes(self._buffer[:4], "little")
                if size > protocol.MAX_REPLY:
                    raise PolicyError(f"it sent a malformed message ({size} bytes; at most {protocol.MAX_REPLY})")
                if len(self._buffer) >= 4 + size:
                    body = bytes(self._buffer[4 : 4 + size])
                    del self._buffer[: 4 + size]
                    if time.monotonic() - self._cpu_checked > 1.0:
                        self._cpu_checked = time.monotonic()
                        self.check()
                    return body
            left = self.deadline - time.monotonic()
            if left <= 0:
                raise PolicyError(f"it stopped responding (no reply within {self.window:g} s)")
            if not select.select([self._from_host], [], [], min(left, 1.0))[0]:
                self._cpu_checked = time.monotonic()
                self.check()
                continue
            chunk = os.read(self._from_host, 65536)
            if not chunk:
                raise PolicyError(self._death())
            self._buffer += chunk

    def _death(self) -> str:
        try:
            code = self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            return "its policy process closed its pipe"
        signal = -code if code < 0 else code - 128 if code > 128 else 0
        if self.cgroup is not None and self.cgroup.out_of_memory():
            return f"its policy process exceeded the memory limit ({self.limits.memory_mb} MiB for all its processes)"
        if signal == 24:  # SIGXCPU
            return "its policy process exceeded the CPU time limit"
        if signal:
            return f"its policy process was killed by signal {signal}"
        return f"its policy process exited unexpectedly (exit code {code})"

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            os.write(self._to_host, protocol.frame(b"Q"))
        except OSError:
            pass
        try:
            self.process.wait(timeout=1)
        except subprocess.TimeoutExpired:
            pass
        targets = [(os.killpg, self.process.pid)]  # bwrap and, unsandboxed, whatever the policy started
        if self.pid is not None and self.pid != self.process.pid and self.process.poll() is None:
            targets.insert(0, (os.kill, self.pid))  # while bwrap lives, its child's pid is its child's
        for kill, pid in targets:
            try:  # the policy process first: pid 1 of its namespace, all of the namespace goes with it
                kill(pid, 9)
            except (ProcessLookupError, PermissionError):
                pass
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        if self.cgroup is not None:
            self.cgroup.remove()  # and with it anything of the tree still running
        for fd in (self._to_host, self._from_host):
            try:
                os.close(fd)
            except OSError:
                pass
        if self._scratch:
            shutil.rmtree(self._scratch, ignore_errors=True)


def tree_cpu_seconds(root: int) -> float:
    """[s] CPU time of process ``root`` and of all its descendants, living or not yet reaped, with
    what those that were reaped had used (``/proc/PID/stat``: utime, stime, cutime, cstime). In the
    sandbox's pid namespace every orphan is adopted by the policy process, so none leaves the tree."""
    children: dict[int, list[int]] = {}
    ticks: dict[int, int] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", "rb") as handle:
                fields = handle.read().rsplit(b")", 1)[1].split()
            ticks[int(entry.name)] = sum(int(f) for f in fields[11:15])
            children.setdefault(int(fields[1]), []).append(int(entry.name))
        except (OSError, ValueError, IndexError):
            continue
    total, todo, seen = 0, [root], set()
    while todo:
        pid = todo.pop()
        if pid not in seen:
            seen.add(pid)
            total += ticks.get(pid, 0)
            todo += children.get(pid, [])
    return total / os.sysconf("SC_CLK_TCK")


def _terminated(signum, frame) -> None:
    raise SystemExit(1)  # so that the policy process is closed on the way out


def _worker_main(conn, submission: Submission, limits: Limits, staged: str, sandboxed: bool, lockstep: int) -> None:
    from mixed_traffic.benchmark.lockstep import TaskFailed, play

    signal.signal(signal.SIGTERM, _terminated)
    try:
        process = PolicyProcess(staged, limits, sandboxed)
    except PolicyError as error:
        conn.send(("error", None, str(error)))
        return
    try:
        conn.send(("ready", None, None))
        play(conn, submission, limits, process, lockstep)
    except TaskFailed as failure:
        conn.send(("error", failure.task_id, failure.message))
    finally:
        process.close()


class _Worker:
    def __init__(self, context, submission: Submission, limits: Limits, staged: str, sandboxed: bool, lockstep: int):
        self.conn, child = context.Pipe()
        args = (child, submission, limits, staged, sandboxed, lockstep)
        self.process = context.Process(target=_worker_main, args=args, daemon=True)
        self.process.start()
        child.close()
        self.task_ids: set[int] = set()  # the tasks it plays, one a slot
        self.ready = False
        self.deadline = time.monotonic() + limits.startup_seconds + GRACE_SECONDS

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.terminate()  # its policy process dies with it (bwrap --die-with-parent)
            self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=10)
        self.conn.close()

    def death(self) -> str:
        self.process.join(timeout=5)
        return f"its worker exited unexpectedly (exit code {self.process.exitcode})"


def _context():
    """Workers fork from a clean server process that has imported the harness (fast, thread-safe)."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["mixed_traffic.benchmark.sandbox", "mixed_traffic"])
    return context


class SandboxPool:
    """``workers`` trusted workers, each with its policy process, for one submission; a context manager.

    Each worker plays up to ``lockstep`` tasks side by side (:mod:`~mixed_traffic.benchmark.lockstep`)
    and keeps its policy process from one task to the next."""

    def __init__(
        self,
        submission: Submission,
        workers: int = 1,
        limits: Limits = Limits(),
        sandboxed: bool = True,
        lockstep: int = 1,
    ):
        if not 1 <= lockstep <= protocol.MAX_SLOTS:
            raise ValueError(f"lockstep must be 1 to {protocol.MAX_SLOTS}, got {lockstep}")
        if sandboxed and sandbox_problem():
            raise SandboxUnavailable(
                f"cannot sandbox the submission's policy: {sandbox_problem()}; "
                "or pass --unsandboxed to run without a sandbox (its results say so)"
            )
        self.submission, self.limits, self.lockstep = submission, limits, lockstep
        self.context = _context()
        self.staged = stage_submission(submission)
        args = (self.context, submission, limits, self.staged, sandboxed, lockstep)
        self.workers = [_Worker(*args) for _ in range(max(1, workers))]
        self.cpu_seconds = 0.0  # [s] CPU time the workers and their policies spent on tasks
        self.budget_end = math.inf  # the run's total wall clock ends here, counted from the first ready worker
        self.ready_at = math.nan  # [s, monotonic] when the first worker was ready

    def __enter__(self) -> SandboxPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for worker in self.workers:
            try:
                if worker.process.is_alive() and worker.ready:
                    worker.conn.send(None)
            except OSError:
                pass
            worker.process.join(timeout=3)
            worker.kill()
        self.workers = []
        if self.staged:
            shutil.rmtree(os.path.dirname(self.staged), ignore_errors=True)
            self.staged = None

    def run(self, tasks: list[Task], on_record: Callable[[Any], None] = lambda record: None) -> list[list[dict]]:
        """Every task's records, in task order; the first failure raises :class:`SubmissionError`."""
        results: list[list[dict]] = [[] for _ in tasks]
        queue = list(range(len(tasks)))[::-1]
        running = 0
        try:
            while queue or running:
                while queue and (free := [w for w in self.workers if w.ready and len(w.task_ids) < self.lockstep]):
                    for worker in free[: len(queue)]:  # one each in turn: the tasks spread over the workers
                        task_id = queue.pop()
                        worker.task_ids.add(task_id)
                        worker.conn.send((task_id, tasks[task_id]))
                        worker.deadline = time.monotonic() + self._patience
                        running += 1
                running -= self._collect(tasks, results, on_record)
        except SubmissionError:
            self.close()
            raise
        return results

    @property
    def _patience(self) -> float:
        """[s] how long a busy worker may go without a word: each of its slots' episodes its limit."""
        return self.lockstep * self.limits.episode_seconds + GRACE_SECONDS

    def _collect(self, tasks, results, on_record) -> int:
        """Handle what the workers sent; return how many tasks finished."""
        finished = 0
        timeout = max(0.0, min(self.budget_end, *(w.deadline for w in self.workers)) - time.monotonic())
        ready = wait([w.conn for w in self.workers], timeout=min(timeout, 60.0))
        if time.monotonic() > self.budget_end:
            busy = next((w for w in self.workers if w.task_ids), self.workers[0])
            limits = self.limits
            self._fail(
                busy,
                tasks,
                f"it ran past its total time budget ({limits.total_seconds:g} s: {limits.episode_budget_seconds:g} s "
                f"for each of the {limits.planned_episodes} episodes the run may play)",
            )
        for worker in self.workers:
            if worker.conn not in ready:
                if time.monotonic() > worker.deadline:
                    self._fail(worker, tasks, "its worker stopped responding")
                continue
            try:
                kind, task_id, payload = worker.conn.recv()
            except (EOFError, OSError):
                self._fail(worker, tasks, worker.death())
            if kind == "ready":
                worker.ready, worker.deadline = True, math.inf  # idle: no deadline until it has a task
                if self.budget_end == math.inf:
                    self.ready_at = time.monotonic()
                    self.budget_end = self.ready_at + self.limits.total_seconds
            elif kind == "record":
                results[task_id].append(payload)
                worker.deadline = time.monotonic() + self._patience
                on_record(payload)
            elif kind == "done":
                worker.task_ids.discard(task_id)
                worker.deadline = time.monotonic() + self._patience if worker.task_ids else math.inf
                self.cpu_seconds += payload
                finished += 1
            else:
                self._fail(worker, tasks, payload, task_id)
        return finished

    def _fail(self, worker: _Worker, tasks, reason: str, task_id: int | None = None):
        where = ""
        if task_id is None and worker.task_ids:
            task_id = min(worker.task_ids)
        if task_id is not None:
            task = tasks[task_id]
            where = f" on {task.scenario} ({task.where()})"
        raise SubmissionError(f"submission {self.submission.name} failed{where}: {reason}")
