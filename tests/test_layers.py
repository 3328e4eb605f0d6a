"""The package's layers (docs/architecture.md): each imports only the layers below it, and no
module imports itself back through others when it is imported.

For the layers every import counts, inside functions and under ``TYPE_CHECKING`` too. For the
cycles, the imports a module runs when it is imported (those at its top level): inside a
layer a function may import a sibling when it runs (``Scenario.draw`` calls the builder,
which makes Scenarios)."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

DOC = ROOT / "docs" / "architecture.md"


def documented_rule() -> dict[str, set[str]]:
    """layer -> the layers it may import, from the table in docs/architecture.md."""
    rows = re.findall(r"^\| (\w+) \| (.+?) \| (.+?) \|$", DOC.read_text(encoding="utf-8"), re.MULTILINE)
    layers = [layer for layer, _, _ in rows if layer != "layer"]
    rule = {}
    for layer, _, allowed in rows:
        if layer == "layer":
            continue
        if allowed == "nothing of the package":
            rule[layer] = set()
        elif allowed.startswith("every layer but "):
            rule[layer] = set(layers) - {layer, *allowed.removeprefix("every layer but ").split(", ")}
        else:
            rule[layer] = set(allowed.split(", "))
    return rule


ALLOWED = documented_rule()
TOP_LEVEL = {  # the modules at the package's top: its public entry points
    "mixed_traffic": "api",
    "mixed_traffic.regret": "drivers",  # the regret model's stable names
    "mixed_traffic.safety": "safety",
    "mixed_traffic.learner": "learner",
    "mixed_traffic.cli": "commands",
    "mixed_traffic._gymnasium_hook": "common",  # imports nothing of the package
}


def modules() -> dict[str, Path]:
    found = {}
    for path in sorted((ROOT / "mixed_traffic").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    for path in sorted((ROOT / "agents").glob("*.py")):
        name = "mixed_traffic.agents" + ("" if path.stem == "__init__" else f".{path.stem}")
        found[name] = path
    return found


def layer_of(module: str) -> str:
    if module in TOP_LEVEL:
        return TOP_LEVEL[module]
    return module.split(".")[1]


def _top_level(tree: ast.Module):
    """The statements that run when the module is imported, ``if TYPE_CHECKING:`` blocks left out."""
    for node in tree.body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        yield node
        if isinstance(node, (ast.If, ast.Try)):  # their bodies run too
            for child in ast.walk(node):
                if child is not node and isinstance(child, (ast.Import, ast.ImportFrom)):
                    yield child


def imports_of(module: str, path: Path, known, at_import: bool = False) -> set[str]:
    """The package's modules that ``module`` imports (``from pkg import name`` counts the
    submodule where ``name`` is one, else the package): every import, or with ``at_import``
    those run when the module is imported."""
    found = set()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    tree = ast.parse(path.read_text(), str(path))
    for node in _top_level(tree) if at_import else ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


MODULES = modules()
GRAPH = {name: imports_of(name, path, MODULES) for name, path in MODULES.items()}
AT_IMPORT = {name: imports_of(name, path, MODULES, at_import=True) for name, path in MODULES.items()}


def test_the_documented_rule_names_only_layers_and_each_top_level_module_where_it_lives():
    assert len(ALLOWED) >= 10
    for layer, allowed in ALLOWED.items():
        assert allowed <= set(ALLOWED), f"{layer} may import unknown layers {allowed - set(ALLOWED)}"
    text = DOC.read_text(encoding="utf-8")
    for module, layer in TOP_LEVEL.items():
        path = "mixed_traffic/__init__.py" if module == "mixed_traffic" else module.replace(".", "/") + ".py"
        assert re.search(rf"^\| {layer} \| [^|]*`{re.escape(path)}`", text, re.MULTILINE), (module, layer)


def test_every_module_is_in_a_layer_and_the_top_level_holds_only_the_entry_points():
    for name in GRAPH:
        assert layer_of(name) in ALLOWED, f"{name}: in no layer; layers: {', '.join(ALLOWED)}"
    top = {name for name in GRAPH if name.count(".") == 1 and not (ROOT / Path(*name.split("."))).is_dir()}
    assert top - {"mixed_traffic.agents"} == set(TOP_LEVEL) - {"mixed_traffic"}


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_a_module_imports_only_its_own_layer_and_those_below(module):
    layer = layer_of(module)
    wrong = {other for other in GRAPH[module] if layer_of(other) not in ALLOWED[layer] | {layer}}
    assert not wrong, f"{module} ({layer}) imports {', '.join(f'{w} ({layer_of(w)})' for w in sorted(wrong))}"


def test_no_import_cycles():
    # importing a submodule runs its packages' __init__ first: the graph has those edges as written
    state, stack = {}, []

    def visit(name):
        state[name] = "open"
        stack.append(name)
        for other in sorted(AT_IMPORT[name]):
            if state.get(other) == "open":
                cycle = stack[stack.index(other) :] + [other]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if other not in state:
                visit(other)
        stack.pop()
        state[name] = "done"

    for name in sorted(AT_IMPORT):
        if name not in state:
            visit(name)


def test_the_package_installs_no_top_level_module_but_its_own():
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert {p.split(".")[0] for p in config["packages"]} == {"mixed_traffic"}
    assert config["package-dir"]["mixed_traffic.agents"] == "agents"
