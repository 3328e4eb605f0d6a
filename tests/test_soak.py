import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mixed_traffic.env.ego import EgoEnv

# benchmarks/ is not a package: load the script by its path
_spec = importlib.util.spec_from_file_location("benchmarks_soak", Path(__file__).parents[1] / "benchmarks" / "soak.py")
soak_module = sys.modules["benchmarks_soak"] = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(soak_module)
soak = soak_module.soak


def test_short_soak_on_dense_traffic_stays_clean():
    # 20 s episodes instead of 60: more resets to check, in less time
    result = soak(20_000, "dense-highway", seed=1, progress=False, time_limit=20.0)
    assert result.ok, result.summary()
    assert result.decisions == 20_000 and result.episodes > 100
    assert result.bodies_at_reset == (25, 25) and result.shapes_at_reset == (27, 27)  # 24 MVs + ego, 2 edge walls
    assert result.most_live_spaces == 1
    assert result.rss_growth < 0.05


# Run in a fresh interpreter: in the test process, memory freed by earlier tests takes the
# leaked allocations without resident memory growing.
RESET_LOOP = """
import gc, os, mixed_traffic

def resident_bytes():
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

env = mixed_traffic.ego_env("paper-two-lane")
for seed in range(300):  # warm-up: caches, allocator pools
    env.reset(seed=seed)
    env.step(4)
gc.collect()
before = resident_bytes()
for seed in range(2000):
    env.reset(seed=seed)
    env.step(4)
gc.collect()
print((resident_bytes() - before) / 2000)
"""


def test_resets_do_not_grow_resident_memory():
    out = subprocess.run([sys.executable, "-c", RESET_LOOP], capture_output=True, text=True, check=True).stdout
    assert float(out) < 200, f"resident memory grew {float(out):.0f} bytes a reset"


def test_soak_reports_a_non_finite_observation(monkeypatch):
    step = EgoEnv.step

    def nan_at_decision_50(self, action):
        observation, *rest = step(self, action)
        if self.parallel.decisions == 50:
            observation = observation.copy()
            observation[3] = np.nan
        return observation, *rest

    monkeypatch.setattr(EgoEnv, "step", nan_at_decision_50)
    result = soak(300, "paper-two-lane", progress=False)
    assert not result.ok
    assert any("non-finite" in failure for failure in result.failures)


def test_soak_reports_pymunk_objects_that_outlive_their_episode(monkeypatch):
    kept = []
    reset = EgoEnv.reset

    def keep_old_worlds(self, **kwargs):
        if hasattr(self.parallel, "world"):
            kept.append(self.parallel.world.space)  # a space kept beyond its episode (the env closes its world)
        return reset(self, **kwargs)

    monkeypatch.setattr(EgoEnv, "reset", keep_old_worlds)
    result = soak(2_000, "paper-two-lane", progress=False)
    assert any("outlive their episode" in failure for failure in result.failures), result.summary()


def test_soak_command_prints_a_summary_and_exits_0_when_clean(capsys):
    assert soak_module.main(["--decisions", "300", "--scenario", "paper-two-lane", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "300 decisions" in out and "all checks passed" in out


@pytest.mark.parametrize(("kwargs", "message"), [({"decisions": 0}, "decisions"), ({"warmup": 1.0}, "warmup")])
def test_soak_rejects_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        soak(**{"decisions": 100, **kwargs}, progress=False)
