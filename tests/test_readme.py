"""README.md: the Python examples a newcomer copies run as they are, and do what their comments say."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"
PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```$", re.MULTILINE | re.DOTALL)


def examples() -> list[str]:
    return PYTHON_BLOCK.findall(README.read_text(encoding="utf-8"))


def run(block: str) -> dict:
    namespace = {"__name__": "__main__"}
    exec(compile(block, str(README), "exec"), namespace)
    return namespace


def test_the_env_in_a_few_lines_runs_an_episode_to_its_end(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    block = next(b for b in examples() if "mixed_traffic.ego_env(" in b and "penv" in b)
    namespace = run(block)
    assert namespace["penv"].agents == []  # the while loop ran until the episode ended
    assert namespace["info"]["mvs"]["green"]["decision"] in {"left", "keep", "right"}


def test_the_vector_env_example_batches_four_sub_envs_and_trains_ppo(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    block = next(b for b in examples() if "mixed_traffic.vector_env(" in b)
    namespace = run(block)
    assert namespace["observations"].shape == (4, 12)  # as the example's comment says
    assert namespace["infos"]["speed"].shape == (4,)
    assert namespace["model"].num_timesteps >= 512


def test_every_python_example_is_one_of_those_above():
    assert len(examples()) == 2, "a new README example needs a test here"
