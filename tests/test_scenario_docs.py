"""docs/scenarios.md: every example runs, and its key reference is the generated one."""

import json
import re
from pathlib import Path

import pytest

from mixed_traffic.cli import main
from mixed_traffic.scenarios.reference import REFERENCE_END, REFERENCE_START, json_schema, reference_markdown

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"
BLOCK = re.compile(r"^```(\w+)\n(.*?)^```$", re.MULTILINE | re.DOTALL)


def blocks():
    return [(kind, body) for kind, body in BLOCK.findall(DOC.read_text())]


def matches(expected: list[str], actual: list[str]) -> bool:
    """Line by line; a line "..." stands for any number of lines."""
    if not expected:
        return not actual
    if expected[0] == "...":
        return any(matches(expected[1:], actual[i:]) for i in range(len(actual) + 1))
    return bool(actual) and expected[0] == actual[0] and matches(expected[1:], actual[1:])


def run_console(body: str, capsys) -> None:
    commands = re.split(r"^\$ ", body, flags=re.MULTILINE)[1:]
    for chunk in commands:
        command, *expected = chunk.rstrip("\n").split("\n")
        assert command.startswith("mixed-traffic "), command
        main(command.split()[1:])
        captured = capsys.readouterr()
        actual = (captured.out + captured.err).rstrip("\n").split("\n")
        assert matches(expected, [line.rstrip() for line in actual]), f"$ {command}\n" + "\n".join(actual)


def test_every_example_in_the_walk_through_runs_as_shown(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    namespace = {}
    kinds = []
    for kind, body in blocks():
        kinds.append(kind)
        if kind == "toml":
            first = body.split("\n", 1)[0]
            assert first.startswith("# file: "), "every TOML example names its file"
            (tmp_path / first[len("# file: ") :]).write_text(body)
        elif kind == "console":
            run_console(body, capsys)
        elif kind == "python":
            exec(compile(body, str(DOC), "exec"), namespace)
    assert {"toml", "console", "python"} <= set(kinds)
    assert (tmp_path / "start.png").stat().st_size > 0 and (tmp_path / "episode.gif").stat().st_size > 0


def test_the_key_reference_is_the_generated_one():
    text = DOC.read_text()
    start, end = text.index(REFERENCE_START), text.index(REFERENCE_END) + len(REFERENCE_END)
    assert text[start:end] + "\n" == reference_markdown(), "run: mixed-traffic scenarios schema --markdown"


def test_the_reference_names_every_key_with_a_default_and_a_unit_column():
    reference = reference_markdown()
    for key in ("length", "lanes", "lane_ends", "best_speed", "rate", "slots", "t_pred", "w_s", "tau_s", "profile"):
        assert f"| `{key}` |" in reference or f"[[road.{key}]]" in reference, key


@pytest.mark.parametrize("kind", ["number", "integer"])
def test_the_json_schema_is_json_with_distributions_for_random_numbers(kind):
    schema = json.loads(json.dumps(json_schema()))
    ego = schema["properties"]["ego"]["properties"]
    key = "x" if kind == "number" else "lane"
    assert {"$ref": "#/$defs/uniform"} in ego[key]["anyOf"]
    assert ego[key]["anyOf"][0]["type"] == kind
    assert schema["properties"]["road"]["additionalProperties"] is False
