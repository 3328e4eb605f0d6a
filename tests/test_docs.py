"""The documentation: the site builds in strict mode, and every code block in README.md and
docs/*.md is run by a test or marked as what it is.

The convention for fenced code blocks (docs/index.md, "These docs"):

- ``bash``, ``console``: shell examples, shown and not run here; every ``mixed-traffic``
  command in them must name a real command and real options.
- ``text``: output, a listing or a diagram, not run.
- ``toml``, ``json``: data; each block must parse.
- ``python``: executed. The README's blocks are run by tests/test_readme.py, those of
  docs/scenarios.md by tests/test_scenario_docs.py, every other page's here, in order, one
  namespace per page. A block that cannot run in the test suite (it needs a cluster, say)
  is marked by the line ``<!-- not run: the reason -->`` right above it.

A fence with no language, or with another one, fails the test: a reader cannot tell what
it is.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]
SHELL, TEXT, DATA = {"bash", "console"}, {"text"}, {"toml", "json"}
# pages whose python blocks another test runs, each checking that it runs all of them
RUN_ELSEWHERE = {"README.md": "tests/test_readme.py", "docs/scenarios.md": "tests/test_scenario_docs.py"}
NOT_RUN = re.compile(r"^<!-- not run: \S.*-->$")
FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<info>[^`]*)$")
ANCHOR = re.compile(r"\{#([a-z0-9-]+)\}\s*$", re.MULTILINE)


@dataclass(frozen=True)
class Block:
    page: Path
    line: int  # of the opening fence, from 1
    language: str
    body: str
    marked_not_run: bool

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def fenced_blocks(page: Path) -> list[Block]:
    """The fenced code blocks of a Markdown page, with the line each opens on."""
    lines = page.read_text(encoding="utf-8").split("\n")
    blocks, i = [], 0
    while i < len(lines):
        opening = FENCE.match(lines[i])
        if not opening:
            i += 1
            continue
        indent, language = opening["indent"], opening["info"].strip()
        end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"), None)
        assert end is not None, f"{page.relative_to(ROOT)}:{i + 1}: a code block that is never closed"
        body = "\n".join(line[len(indent) :] if line.startswith(indent) else line for line in lines[i + 1 : end])
        above = next((lines[j].strip() for j in range(i - 1, -1, -1) if lines[j].strip()), "")
        blocks.append(Block(page, i + 1, language, body + "\n", bool(NOT_RUN.match(above))))
        i = end + 1
    return blocks


def all_blocks() -> list[Block]:
    return [block for page in PAGES for block in fenced_blocks(page)]


def page_name(page: Path) -> str:
    return str(page.relative_to(ROOT))


# --- the convention -----------------------------------------------------------------


@pytest.mark.parametrize("page", PAGES, ids=page_name)
def test_every_code_block_names_a_language_of_the_convention(page):
    unknown = [
        f"{b.where}: ```{b.language}" for b in fenced_blocks(page) if b.language not in SHELL | TEXT | DATA | {"python"}
    ]
    assert not unknown, "name each block's language: bash or console (shell), text, toml, json or python: " + "; ".join(
        unknown
    )


@pytest.mark.parametrize("page", PAGES, ids=page_name)
def test_every_data_block_parses(page):
    for block in fenced_blocks(page):
        if block.language == "toml":
            tomllib.loads(block.body)
        elif block.language == "json":
            json.loads(block.body)


def test_python_blocks_run_here_or_in_the_test_their_page_names():
    for page, test in RUN_ELSEWHERE.items():
        blocks = [b for b in fenced_blocks(ROOT / page) if b.language == "python"]
        assert blocks, f"{page} has no python block any more: drop it from RUN_ELSEWHERE"
        assert (ROOT / test).read_text(encoding="utf-8").count(Path(page).name) >= 1, f"{test} does not read {page}"
    for block in all_blocks():
        if block.marked_not_run:
            assert block.language == "python", f"{block.where}: only python blocks are marked 'not run'"


def python_pages() -> list[Path]:
    return [
        page
        for page in PAGES
        if page_name(page) not in RUN_ELSEWHERE
        and any(b.language == "python" and not b.marked_not_run for b in fenced_blocks(page))
    ]


@pytest.mark.parametrize("page", python_pages(), ids=page_name)
def test_the_python_blocks_of_a_page_run_in_order(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "__main__"}
    for block in fenced_blocks(page):
        if block.language == "python" and not block.marked_not_run:
            exec(compile(block.body, block.where, "exec"), namespace)


# --- shell examples name real commands ------------------------------------------------


def cli_parser() -> argparse.ArgumentParser:
    from mixed_traffic.cli import build_parser

    return build_parser()


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def options(parser: argparse.ArgumentParser) -> set[str]:
    return {option for action in parser._actions for option in action.option_strings}


def shell_commands(block: Block) -> list[list[str]]:
    """Each ``mixed-traffic ...`` command of a shell block, as words, comments left out."""
    text = block.body.replace("\\\n", " ")
    commands = []
    for line in text.split("\n"):
        line = line.strip()
        if block.language == "console":
            if not line.startswith("$ "):
                continue  # output
            line = line[2:]
        for part in re.split(r"&&|\|", line):
            words = shlex.split(part, comments=True)
            if words[:1] == ["time"]:
                words = words[1:]
            if words[:1] == ["mixed-traffic"]:
                commands.append(words[1:])
    return commands


def unknown_words(words: list[str], parser: argparse.ArgumentParser) -> list[str]:
    """What in ``mixed-traffic WORDS`` the CLI does not know: a command or an option."""
    if not words or words[0].startswith("-"):
        return [w.split("=")[0] for w in words if w.startswith("--") and w.split("=")[0] not in options(parser)]
    commands = subcommands(parser)
    if not commands:  # a leaf: the rest are arguments and options
        return [w.split("=")[0] for w in words if w.startswith("--") and w.split("=")[0] not in options(parser)]
    if words[0] not in commands:
        return [words[0]]
    return unknown_words(words[1:], commands[words[0]])


@pytest.mark.parametrize("page", PAGES, ids=page_name)
def test_every_mixed_traffic_command_is_one_the_cli_knows(page):
    parser = cli_parser()
    wrong = []
    for block in fenced_blocks(page):
        if block.language in SHELL:
            for words in shell_commands(block):
                unknown = unknown_words(words, parser)
                if unknown:
                    wrong.append(f"{block.where}: mixed-traffic {' '.join(words)}: {unknown}")
    assert not wrong, "\n".join(wrong)


def test_the_command_check_catches_a_misspelt_command_and_option():
    parser = cli_parser()
    assert unknown_words(["reproduce", "--quick", "--out", "x"], parser) == []
    assert unknown_words(["reproduse"], parser) == ["reproduse"]
    assert unknown_words(["scenarios", "list", "--colour"], parser) == ["--colour"]
    block = Block(ROOT / "README.md", 1, "bash", "a && mixed-traffic train --agent x \\\n  --epoch 3  # c\n", False)
    assert unknown_words(shell_commands(block)[0], parser) == ["--epoch"]


# --- references into the model --------------------------------------------------------

MODEL_REFERENCE = re.compile(r"model\.md#([a-z0-9-]+)")


def test_every_reference_to_a_section_of_the_model_names_an_anchor_it_has():
    anchors = set(ANCHOR.findall((DOCS / "model.md").read_text(encoding="utf-8")))
    assert {"regret-model", "supervisor", "learner", "experiment", "decisions"} <= anchors
    code = [*ROOT.glob("mixed_traffic/**/*.py"), *ROOT.glob("agents/**/*.py"), *ROOT.glob("scenarios/**/*.toml")]
    sources = [*PAGES, *code]
    wrong = [
        f"{path.relative_to(ROOT)}: model.md#{anchor}"
        for path in sources
        for anchor in MODEL_REFERENCE.findall(path.read_text(encoding="utf-8"))
        if anchor not in anchors
    ]
    assert not wrong, "no such section in docs/model.md: " + "; ".join(wrong)


# --- the site -------------------------------------------------------------------------


def build(config: Path, site: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(config), "--site-dir", str(site)],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    for module in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
        pytest.importorskip(module, reason="the docs extra is not installed: pip install -e '.[docs]'")
    site = tmp_path_factory.mktemp("site")
    result = build(ROOT / "mkdocs.yml", site)
    assert result.returncode == 0, result.stdout + result.stderr
    return site


def test_the_site_builds_in_strict_mode_with_every_page_and_the_api(site):
    for page in sorted(DOCS.glob("*.md")):
        out = site / ("index.html" if page.stem == "index" else f"{page.stem}/index.html")
        assert out.stat().st_size > 0, f"{page.name} was not built"
    api = (site / "api" / "index.html").read_text(encoding="utf-8")
    for name in (
        "mixed_traffic.parallel_env",
        "mixed_traffic.ego_env",
        "mixed_traffic.vector_env",
        "mixed_traffic.regret.net_advantage",
        "mixed_traffic.regret.fit",
        "mixed_traffic.safety.SafetySupervisor.check",
        "mixed_traffic.learner.Learner.act",
        "mixed_traffic.load_scenario",
    ):
        assert f'id="{name}"' in api, f"the API reference lacks {name}"
    model = (site / "model" / "index.html").read_text(encoding="utf-8")
    for anchor in ANCHOR.findall((DOCS / "model.md").read_text(encoding="utf-8")):
        assert f'id="{anchor}"' in model


def test_a_broken_link_fails_the_strict_build(site, tmp_path):
    # A copy of the docs with one link to an anchor that does not exist.
    docs = tmp_path / "docs"
    subprocess.run(["cp", "-r", str(DOCS), str(docs)], check=True)
    (docs / "index.md").write_text(
        (DOCS / "index.md").read_text(encoding="utf-8") + "\nSee [nothing](model.md#no-such-section).\n",
        encoding="utf-8",
    )
    config = tmp_path / "mkdocs.yml"
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8").replace("paths: [.]", f"paths: [{ROOT}]")
    config.write_text(text, encoding="utf-8")
    result = build(config, tmp_path / "site")
    assert result.returncode != 0
    assert "no-such-section" in result.stdout + result.stderr


def test_no_code_or_page_cites_a_document_outside_the_project():
    needle = "SPEC" + " §"
    paths = [*ROOT.glob("mixed_traffic/**/*.py"), *ROOT.glob("agents/**/*.py"), *ROOT.glob("tests/**/*.py")]
    paths += [*ROOT.glob("scenarios/**/*.toml"), *ROOT.glob("benchmarks/*.py"), *ROOT.glob("docs/*.md")]
    paths += [ROOT / "README.md"]
    hits = [f"{p}:{i}" for p in paths for i, line in enumerate(p.read_text().splitlines(), 1) if needle in line]
    assert not hits, hits


def test_the_site_needs_no_network_and_its_math_is_mathml(site):
    # guards: the site loaded MathJax (and fonts) from a CDN, so offline the model page showed raw TeX
    external = re.compile(r"<(?:script|link)[^>]+(?:src|href)=\"https?://")
    for page in site.rglob("*.html"):
        assert not external.search(page.read_text(encoding="utf-8")), f"{page} loads from the network"
    model = (site / "model" / "index.html").read_text(encoding="utf-8")
    assert model.count("<math") >= 100 and 'class="arithmatex"' not in model and "\\(" not in model
