"""What a result was computed with: package versions, the CPU, torch's settings, the lock.

Every results file (a training run's ``run.json`` and ``summary.json``, a benchmark
results file) records :func:`environment`, so that a figure that does not reproduce can be
traced to what differs. The lock (``requirements/lock.txt``, shipped in the package as
``mixed_traffic._requirements``) pins the exact versions the stored results were made
with; :func:`lock_differences` says which installed versions differ from it.

The lock is written by one command (see ``docs/reproducibility.md``)::

    uv pip compile pyproject.toml --extra test --extra plot --extra render \\
        --python-version 3.11 -o requirements/lock.txt
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
from functools import cache
from importlib import resources
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

# What decides the numbers: the simulation, the learners and the env API.
KEY_PACKAGES = ("mixed-traffic", "numpy", "torch", "pymunk", "gymnasium", "pettingzoo")
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)")


@cache
def lock_text() -> str:
    """The lock file's text: the source tree's ``requirements/lock.txt``, or its copy in an
    installed wheel ('' where neither is there)."""
    source_tree = Path(__file__).resolve().parents[2] / "requirements" / "lock.txt"
    try:
        if source_tree.is_file():
            return source_tree.read_text(encoding="utf-8")
        return resources.files("mixed_traffic._requirements").joinpath("lock.txt").read_text(encoding="utf-8")
    except (ModuleNotFoundError, FileNotFoundError, NotADirectoryError):
        return ""


def lock_sha256() -> str | None:
    """The lock's hash (of its pins only: comments and the command line that wrote it aside)."""
    pins = lock_pins()
    if not pins:
        return None
    canonical = "".join(f"{name}=={pin}\n" for name, pin in sorted(pins.items()))
    return hashlib.sha256(canonical.encode()).hexdigest()


@cache
def lock_pins() -> dict[str, str]:
    """``{normalised package name: version}`` of every ``name==version`` line of the lock."""
    pins = {}
    for line in lock_text().splitlines():
        match = _PIN.match(line.strip())
        if match:
            pins[_normalise(match.group(1))] = match.group(2)
    return pins


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def installed_version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def _public(v: str) -> str:
    """A version without its local label: torch's ``2.13.0+cpu`` is ``2.13.0``."""
    return v.split("+", 1)[0]


def lock_differences(names=KEY_PACKAGES) -> dict[str, dict[str, str | None]]:
    """``{name: {"locked": ..., "installed": ...}}`` for each of ``names`` whose installed
    version differs from the lock (local labels such as ``+cpu`` aside); ``{}``: they agree."""
    pins, differences = lock_pins(), {}
    for name in names:
        locked = pins.get(_normalise(name))
        if locked is None:  # not in the lock (this package itself)
            continue
        installed = installed_version(name)
        if installed is None or _public(installed) != _public(locked):
            differences[name] = {"locked": locked, "installed": installed}
    return differences


@cache
def cpu_model() -> str:
    """The processor's model name, as Linux reports it (the platform's word elsewhere)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def torch_settings() -> dict[str, Any]:
    """The torch settings that can change training's numbers (see docs/reproducibility.md)."""
    import torch

    return {
        "threads": torch.get_num_threads(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "mkl": torch.backends.mkl.is_available(),
        "mkldnn": torch.backends.mkldnn.is_available() and torch.backends.mkldnn.enabled,
        "deterministic_algorithms": torch.are_deterministic_algorithms_enabled(),
        "env": {name: os.environ[name] for name in _TORCH_ENV if name in os.environ},
    }


_TORCH_ENV = ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "MKL_ENABLE_INSTRUCTIONS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def environment(torch_too: bool = True) -> dict[str, Any]:
    """What a results file records of the machine and packages it was computed with."""
    record: dict[str, Any] = {
        "python": platform.python_version(),
        "platform": f"{platform.system()} {platform.machine()}",
        "cpu": cpu_model(),
        "packages": {name: installed_version(name) for name in KEY_PACKAGES},
        "lock_sha256": lock_sha256(),
        "lock_differences": lock_differences(),
    }
    if torch_too:
        record["torch"] = torch_settings()
    return record
