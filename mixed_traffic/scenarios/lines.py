"""Where a key path (``mvs[2].lane``) is in a TOML file's text: its line number, for messages.

:mod:`tomllib` keeps no positions, so the text is scanned once: table headers
(``[road]``, ``[[mvs]]``, counted per array) and ``key = value`` lines. A path that names
no line of its own (a key inside an inline table, a missing key) gets the line of the
nearest enclosing one: the ``[[mvs]]`` header of ``mvs[2]`` for a missing ``mvs[2].speed``.
"""

from __future__ import annotations

import re

HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
ASSIGNMENT = re.compile(
    r'^\s*((?:[A-Za-z0-9_-]+|"[^"]*"|\'[^\']*\')(?:\s*\.\s*(?:[A-Za-z0-9_-]+|"[^"]*"|\'[^\']*\'))*)\s*='
)


def _dotted(key: str) -> list[str]:
    return [part.strip().strip("\"'") for part in re.findall(r'"[^"]*"|\'[^\']*\'|[^.]+', key)]


def key_lines(text: str) -> dict[str, int]:
    """Every table header's and key's path -> its 1-based line number."""
    lines: dict[str, int] = {}
    counts: dict[str, int] = {}
    prefix = ""
    depth = 0  # open brackets of a value that goes on over several lines
    in_string = False  # inside a multi-line string
    for number, line in enumerate(text.splitlines(), 1):
        quotes = line.count('"""') + line.count("'''")
        if in_string:
            in_string = quotes % 2 == 0
            continue
        if depth == 0:
            header = HEADER.match(line)
            if header and not ASSIGNMENT.match(line):
                parts = _dotted(header.group(2))
                path = ".".join(parts)
                if header.group(1) == "[[":
                    parent = _resolve(parts[:-1], counts)
                    array = f"{parent}.{parts[-1]}" if parent else parts[-1]
                    counts[array] = counts.get(array, -1) + 1
                    prefix = f"{array}[{counts[array]}]"
                    lines.setdefault(array, number)
                else:
                    prefix = _resolve(parts, counts)
                lines.setdefault(prefix, number)
                continue
            assignment = ASSIGNMENT.match(line)
            if assignment:
                path = ".".join([prefix, *_dotted(assignment.group(1))]).strip(".")
                lines.setdefault(path, number)
        code = _code(line)
        depth = max(0, depth + code.count("[") + code.count("{") - code.count("]") - code.count("}"))
        in_string = quotes % 2 == 1
    return lines


def _resolve(parts: list[str], counts: dict[str, int]) -> str:
    """A dotted header's path, each array of tables in it at its latest element (``[mvs.driver]``)."""
    path = ""
    for part in parts:
        path = f"{path}.{part}" if path else part
        if path in counts:
            path = f"{path}[{counts[path]}]"
    return path


def _code(line: str) -> str:
    """The line without its strings and comment (brackets there do not count)."""
    line = re.sub(r'"(?:[^"\\]|\\.)*"|\'[^\']*\'', "", line)
    return line.split("#", 1)[0]


def line_of(path: str, lines: dict[str, int]) -> int | None:
    """The line of ``path`` or of the nearest enclosing table or key that has one."""
    while path:
        if path in lines:
            return lines[path]
        cut = max(path.rfind("."), path.rfind("["))
        path = path[:cut] if cut > 0 else ""
    return None
