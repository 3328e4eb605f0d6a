"""Results files: deterministic bytes (lists of numbers and words on one line), written atomically."""

from __future__ import annotations

import json
import os
from pathlib import Path

from mixed_traffic.fileio import atomic_write


def dumps(value, indent: int = 0) -> str:
    """JSON with nested objects indented and lists of scalars kept on one line."""
    pad = "  " * (indent + 1)
    if isinstance(value, dict) and value:
        items = [f"{pad}{json.dumps(str(k))}: {dumps(v, indent + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * indent + "}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) and v for v in value):
        return "[\n" + ",\n".join(pad + dumps(v, indent + 1) for v in value) + "\n" + "  " * indent + "]"
    return json.dumps(value, separators=(", ", ": "), allow_nan=False)


def write_results(path: str | os.PathLike, results: dict) -> None:
    text = dumps(results) + "\n"
    atomic_write(path, lambda handle: handle.write(text.encode()))


def read_results(path: str | os.PathLike) -> dict:
    return json.loads(Path(path).read_text(encoding="utf-8"))


def timing_path(path: str | os.PathLike) -> Path:
    """Where a results file's wall times go: ``NAME.timing.json`` beside ``NAME.json``."""
    path = Path(path)
    return path.with_name(path.stem + ".timing.json")
