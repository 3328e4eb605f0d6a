"""Lane-change decision data: one decision situation per row, and what the driver did.

The file format is a CSV with a header line that names at least these columns, in any
order (other columns, ``side`` or ``episode`` say, are allowed and ignored)::

    v_s,v_c,v_f,v_b,d,decision
    5.56,5.56,12.5,12.5,10.0,K
    5.56,5.56,12.5,12.5,30.0,C
    5.56,5.56,12.5,12.5,inf,C

| column     | meaning (docs/model.md#regret-situation)                        | unit |
|------------|-----------------------------------------------------------------|------|
| ``v_s``    | speed of the slower leader in the driver's lane                 | m/s  |
| ``v_c``    | the driver's own speed                                          | m/s  |
| ``v_f``    | speed of the vehicle approaching from behind in the target lane | m/s  |
| ``v_b``    | the driver's best (desired) speed                               | m/s  |
| ``d``      | gap to that vehicle, ``inf`` when nobody approaches             | m    |
| ``decision`` | ``C`` (changed lanes) or ``K`` (kept the lane)                | -    |

Speeds are finite and ``>= 0``; ``d >= 0``. Blank lines are skipped. :func:`read_decisions`
rejects a bad file with the line number and the reason; it parses with numpy's
C parser (``np.loadtxt``), so a million rows take about a second; only a file with an
error is parsed again line by line to name the line.
"""

from __future__ import annotations

import gc
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mixed_traffic.common.fileio import atomic_write_text

COLUMNS = ("v_s", "v_c", "v_f", "v_b", "d", "decision")
NUMERIC = COLUMNS[:-1]
CHANGE, KEEP = "C", "K"


class DecisionDataError(ValueError):
    """A decision file that cannot be read: the message names the file, the line and the reason."""


@dataclass(frozen=True, eq=False)
class DecisionData:
    """Decision situations and what was decided; arrays of one length ``n``."""

    v_s: np.ndarray  # (n,) [m/s] leader's speed
    v_c: np.ndarray  # (n,) [m/s] own speed
    v_f: np.ndarray  # (n,) [m/s] approaching vehicle's speed
    v_b: np.ndarray  # (n,) [m/s] best speed
    d: np.ndarray  # (n,) [m] gap to the approaching vehicle, inf when nobody approaches
    changed: np.ndarray  # (n,) bool, True for C

    def __post_init__(self):
        for name in NUMERIC:
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        object.__setattr__(self, "changed", np.asarray(self.changed, dtype=bool))
        lengths = {len(getattr(self, name)) for name in COLUMNS[:-1] + ("changed",)}
        if len(lengths) != 1:
            raise ValueError(f"DecisionData columns must have one length, got lengths {sorted(lengths)}")

    def __len__(self) -> int:
        return len(self.d)

    @property
    def situations(self) -> tuple[np.ndarray, ...]:
        """(v_s, v_c, v_f, v_b, d): the arguments of ``net_advantage``."""
        return self.v_s, self.v_c, self.v_f, self.v_b, self.d

    def subset(self, index) -> DecisionData:
        """The rows picked by an index array or boolean mask."""
        return DecisionData(*(a[index] for a in self.situations), self.changed[index])

    @staticmethod
    def concatenate(parts: list[DecisionData]) -> DecisionData:
        if not parts:
            return DecisionData(*([np.zeros(0)] * 5), np.zeros(0, dtype=bool))
        columns = [np.concatenate([getattr(p, name) for p in parts]) for name in NUMERIC + ("changed",)]
        return DecisionData(*columns)


def read_decisions(path: str | os.PathLike) -> DecisionData:
    """Read a decision CSV; raises :class:`DecisionDataError` naming the first bad line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a spreadsheet may start the file with a BOM
    except OSError as error:
        raise DecisionDataError(f"{path}: cannot read: {error.strerror or error}") from None
    return parse_decisions(text, str(path))


def parse_decisions(text: str, source: str = "<text>") -> DecisionData:
    """The decisions in a CSV text; ``source`` names it in error messages."""
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise DecisionDataError(f"{source}: line 1: empty file; the header must be {','.join(COLUMNS)}")
    header = [name.strip() for name in lines[0].split(",")]
    missing = [name for name in COLUMNS if name not in header]
    if missing:
        raise DecisionDataError(
            f"{source}: line 1: missing column {', '.join(missing)}; the header must name {','.join(COLUMNS)}"
        )
    where = {name: header.index(name) for name in COLUMNS}
    fast = _parse_clean(text, where)
    if fast is not None:
        return fast
    # Something is wrong: parse again in Python to say which line and why. A million
    # rows make millions of small objects: the cyclic collector would spend most of the
    # time scanning them, and none of them can form a cycle.
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _parse_body(lines, header, source)
    finally:
        if collecting:
            gc.enable()


def _parse_clean(text: str, where: dict[str, int]) -> DecisionData | None:
    """numpy's C parser for a file without errors (a million rows in about a second); None if it has any."""
    dtype = [(name, float) for name in NUMERIC] + [("decision", "U8")]
    try:
        table = np.loadtxt(
            io.StringIO(text),
            delimiter=",",
            skiprows=1,
            usecols=[where[name] for name in COLUMNS],
            dtype=dtype,
            comments=None,
            ndmin=1,
        )
    except ValueError:
        return None
    columns = [table[name] for name in NUMERIC]
    decision = table["decision"]
    finite_speeds = all(np.isfinite(c).all() and (c >= 0).all() for c in columns[:4])
    good_gaps = not np.isnan(columns[4]).any() and (columns[4] >= 0).all()
    known = ((decision == CHANGE) | (decision == KEEP)).all()
    if not (finite_speeds and good_gaps and known):
        return None
    return DecisionData(*columns, decision == CHANGE)


def _parse_body(lines: list[str], header: list[str], source: str) -> DecisionData:
    """The slow, exact parse: raises on the first bad line."""
    numbers = np.arange(2, len(lines) + 1)  # line numbers, 1-based, of the body
    body = lines[1:]
    keep = [i for i, line in enumerate(body) if line.strip()]
    if len(keep) != len(body):
        body, numbers = [body[i] for i in keep], numbers[keep]
    rows = [line.split(",") for line in body]
    widths = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    short = np.flatnonzero(widths < len(header))
    if short.size:
        i = int(short[0])
        raise DecisionDataError(
            f"{source}: line {numbers[i]}: missing column: {widths[i]} values, the header names {len(header)}"
        )
    where = {name: header.index(name) for name in COLUMNS}
    values = {}
    for name in NUMERIC:
        j = where[name]
        cells = [row[j] for row in rows]
        column = _column_floats(cells, name, numbers, source)
        bad = np.isnan(column) | (column < 0) | (np.isinf(column) if name != "d" else False)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            kind = "gap" if name == "d" else "speed"
            need = "a number >= 0 (or inf)" if name == "d" else "a finite number >= 0"
            reason = f"negative {kind}" if column[i] < 0 else f"{name} must be {need}"
            raise DecisionDataError(f"{source}: line {numbers[i]}: {reason}: {name} = {cells[i].strip()}")
        values[name] = column
    j = where["decision"]
    cells = [row[j] for row in rows]
    if not set(cells) <= {CHANGE, KEEP}:
        cells = [cell.strip() for cell in cells]
        unknown = [i for i, cell in enumerate(cells) if cell not in (CHANGE, KEEP)]
        if unknown:
            i = unknown[0]
            raise DecisionDataError(
                f"{source}: line {numbers[i]}: unknown decision {cells[i]!r}; use {CHANGE} (change) or {KEEP} (keep)"
            )
    changed = np.fromiter((cell == CHANGE for cell in cells), dtype=bool, count=len(cells))
    return DecisionData(*(values[name] for name in NUMERIC), changed)


def _column_floats(cells: list[str], name: str, numbers: np.ndarray, source: str) -> np.ndarray:
    """One column as floats; on failure, find the first cell that is not a number."""
    try:
        return np.fromiter(map(float, cells), dtype=float, count=len(cells))
    except ValueError:
        pass
    for i, cell in enumerate(cells):
        try:
            float(cell)
        except ValueError:
            raise DecisionDataError(f"{source}: line {numbers[i]}: non-numeric {name}: {cell.strip()!r}") from None
    raise AssertionError("unreachable: fromiter rejected a column that float() accepts")


def decisions_csv(data: DecisionData, extra: dict[str, np.ndarray] | None = None) -> str:
    """The CSV text of ``data``; ``extra`` adds columns after the six (names -> values)."""
    extra = extra or {}
    header = ",".join(COLUMNS + tuple(extra))
    columns = [[repr(float(x)) for x in getattr(data, name)] for name in NUMERIC]
    columns.append([CHANGE if c else KEEP for c in data.changed])
    columns += [[str(x) for x in values] for values in extra.values()]
    lines = [",".join(cells) for cells in zip(*columns, strict=True)]
    return "\n".join([header, *lines]) + "\n"


def write_decisions(data: DecisionData, path: str | os.PathLike, extra: dict[str, np.ndarray] | None = None) -> None:
    """Write a decision CSV atomically (a temporary file beside it, then a rename)."""
    atomic_write_text(path, decisions_csv(data, extra))
