"""What results record of their making, the lock, and matrix products that do not depend on the CPU."""

import hashlib
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement

from mixed_traffic.common import provenance

ROOT = Path(__file__).resolve().parents[1]


def test_the_lock_pins_every_dependency_inside_the_declared_ranges():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["test"]]
    pins = provenance.lock_pins()
    for requirement in declared:
        name = provenance._normalise(requirement.name)
        assert name in pins, f"{requirement.name} is not in requirements/lock.txt"
        assert requirement.specifier.contains(pins[name], prereleases=True), (
            f"lock {name}=={pins[name]} not in {requirement}"
        )


def test_the_lock_hash_covers_its_pins_and_not_its_comments(monkeypatch):
    text = "# a header\nnumpy==2.0.0\n    # via something\ntorch==2.13.0\n"
    monkeypatch.setattr(provenance, "lock_text", lambda: text)
    provenance.lock_pins.cache_clear()
    try:
        first = provenance.lock_sha256()
        assert first == hashlib.sha256(b"numpy==2.0.0\ntorch==2.13.0\n").hexdigest()
        monkeypatch.setattr(
            provenance, "lock_text", lambda: "# another header\n" + text.replace("    # via something\n", "")
        )
        provenance.lock_pins.cache_clear()
        assert provenance.lock_sha256() == first
        monkeypatch.setattr(provenance, "lock_text", lambda: text.replace("2.0.0", "2.0.1"))
        provenance.lock_pins.cache_clear()
        assert provenance.lock_sha256() != first
    finally:
        provenance.lock_pins.cache_clear()


def test_differences_from_the_lock_are_named_and_local_labels_are_not_differences(monkeypatch):
    installed = {"numpy": "2.4.6", "torch": "2.13.0+cpu", "pymunk": "7.4.0"}
    monkeypatch.setattr(provenance, "installed_version", installed.get)
    monkeypatch.setattr(provenance, "lock_pins", lambda: {"numpy": "2.3.0", "torch": "2.13.0", "pymunk": "7.4.0"})
    assert provenance.lock_differences(("numpy", "torch", "pymunk")) == {
        "numpy": {"locked": "2.3.0", "installed": "2.4.6"}
    }


def test_the_environment_names_versions_cpu_torch_settings_and_the_lock():
    record = provenance.environment()
    assert record["packages"]["pymunk"] == provenance.installed_version("pymunk")
    assert record["packages"]["torch"] == provenance.installed_version("torch")
    assert record["lock_sha256"] == provenance.lock_sha256() and len(record["lock_sha256"]) == 64
    assert record["cpu"] and record["python"] == ".".join(map(str, sys.version_info[:3]))
    assert {"threads", "cpu_capability", "mkl", "env"} <= set(record["torch"])


FINGERPRINT = """
import hashlib, os, sys
{before}
import torch
g = torch.Generator().manual_seed(0)
x, w1, w2 = torch.randn(256, 12, generator=g), torch.randn(64, 12, generator=g), torch.randn(64, 64, generator=g)
h = torch.relu(torch.nn.functional.linear(x, w1))
out = torch.nn.functional.linear(h, w2)
print(os.environ.get("MKL_CBWR"), hashlib.sha256(out.numpy().tobytes() + (h.T @ out).numpy().tobytes()).hexdigest())
"""


def _fingerprint(before: str, **env) -> tuple[str, str]:
    import os

    environ = {k: v for k, v in os.environ.items() if k not in ("MKL_CBWR", "MKL_ENABLE_INSTRUCTIONS")} | env
    code = FINGERPRINT.format(before=before)
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=environ, timeout=120, check=True
    )
    cbwr, digest = done.stdout.split()
    return cbwr, digest


def test_the_learner_module_chooses_mkls_compatible_branch_unless_the_user_chose():
    assert _fingerprint("import mixed_traffic.learner")[0] == "COMPATIBLE"
    assert _fingerprint("import mixed_traffic.learner", MKL_CBWR="AUTO")[0] == "AUTO"


def _intel_with_avx512() -> bool:
    """MKL picks its code by instruction set on Intel CPUs only; on others it takes one path."""
    try:
        cpuinfo = Path("/proc/cpuinfo").read_text()
        flags = cpuinfo.split("flags", 1)[1].splitlines()[0]
    except (OSError, IndexError):
        return False
    return "GenuineIntel" in cpuinfo and " avx512f " in f" {flags} "


@pytest.mark.skipif(
    not _intel_with_avx512(), reason="needs an Intel CPU with AVX-512, where MKL has two code paths to compare"
)
def test_matrix_products_give_the_same_bits_on_avx2_and_avx512_code():
    """MKL restricted to AVX2 stands for an older or another vendor's CPU."""
    learner = "import mixed_traffic.learner"
    wide, narrow = (_fingerprint(learner, MKL_ENABLE_INSTRUCTIONS=isa)[1] for isa in ("AVX512", "AVX2"))
    assert wide == narrow
    # The check can fail: MKL's own choice (AUTO) gives other bits on the two.
    auto = [_fingerprint(learner, MKL_CBWR="AUTO", MKL_ENABLE_INSTRUCTIONS=isa)[1] for isa in ("AVX512", "AVX2")]
    assert auto[0] != auto[1]


def test_same_bits_tells_a_copied_run_from_one_that_parts(tmp_path):
    """benchmarks/same_bits.py: a copy is the same bits; one changed return makes the runs part."""
    import shutil

    stored = ROOT / "docs/results/ablation/paper-two-lane/safe-ddqn/seed-0"
    copy = tmp_path / "copy"
    shutil.copytree(stored, copy)
    script = [sys.executable, str(ROOT / "benchmarks/same_bits.py"), str(copy), str(stored)]
    same = subprocess.run(script, capture_output=True, text=True, timeout=60)
    assert same.returncode == 0 and "the same bits" in same.stdout

    lines = (copy / "epochs.jsonl").read_text(encoding="utf-8").splitlines()
    lines[7] = json.dumps(json.loads(lines[7]) | {"return": json.loads(lines[7])["return"] + 1.0})
    (copy / "epochs.jsonl").write_text("\n".join(lines) + "\n", encoding="utf-8")
    parted = subprocess.run(script, capture_output=True, text=True, timeout=60)
    assert parted.returncode == 1 and "first at record 7 (epoch 7)" in parted.stdout

    not_a_run = subprocess.run([*script[:2], str(tmp_path), str(stored)], capture_output=True, text=True, timeout=60)
    assert not_a_run.returncode == 2 and "not a run folder" in not_a_run.stderr and "Traceback" not in not_a_run.stderr
