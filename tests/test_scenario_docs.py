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


def conforms(value, schema, root) -> bool:
    """A small JSON Schema check: the keywords json_schema() uses."""
    if "$ref" in schema:
        return conforms(value, root["$defs"][schema["$ref"].split("/")[-1]], root)
    if "anyOf" in schema:
        return any(conforms(value, option, root) for option in schema["anyOf"])
    if "enum" in schema:
        return value in schema["enum"]
    kind = schema.get("type")
    types = {"object": dict, "array": list, "string": str, "boolean": bool, "number": (int, float), "integer": int}
    if kind and (not isinstance(value, types[kind]) or (kind in ("number", "integer") and isinstance(value, bool))):
        return False
    if "minimum" in schema and value < schema["minimum"]:
        return False
    if "exclusiveMinimum" in schema and value <= schema["exclusiveMinimum"]:
        return False
    if kind == "array":
        if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", len(value)):
            return False
        return all(conforms(v, schema.get("items", {}), root) for v in value)
    if kind == "object":
        properties = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        if any(key not in value for key in schema.get("required", [])):
            return False
        for key, v in value.items():
            if key in properties:
                if not conforms(v, properties[key], root):
                    return False
            elif extra is False or (isinstance(extra, dict) and not conforms(v, extra, root)):
                return False
    return True


def test_the_library_conforms_to_the_json_schema_and_a_typo_does_not():
    import tomllib

    from mixed_traffic.scenarios import builtin_folder, builtin_names

    schema = json_schema()
    for name in builtin_names():
        data = tomllib.loads((builtin_folder() / f"{name}.toml").read_text())
        assert conforms(data, schema, schema), name
    for path in sorted(Path(str(builtin_folder())).glob("v*/*.toml")):  # the suites' own copies too
        assert conforms(tomllib.loads(path.read_text()), schema, schema), path
    data["road"]["lanse"] = 2
    assert not conforms(data, schema, schema)
    data["road"].pop("lanse")
    data["ego"]["x"] = {"uniform": [1.0]}
    assert not conforms(data, schema, schema)
