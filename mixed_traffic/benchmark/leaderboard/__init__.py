"""The leaderboard: ``leaderboard/results/*.json`` -> ``README.md`` and ``index.html``; verification.

:mod:`.board` reads and checks the results files and writes the board's markdown;
:mod:`.page` renders the static HTML page from a board; :func:`build` writes both.
"""

from __future__ import annotations

from pathlib import Path

from mixed_traffic.benchmark.leaderboard.board import (
    Board,
    Entry,
    Refused,
    check_file,
    claimed_name,
    compared,
    escape,
    escape_markdown,
    identity_problem,
    is_timing,
    load_board,
    markdown,
    read_checked,
    results_filename,
    safe_link,
    stored_results,
    suite_of,
    verify_one,
)
from mixed_traffic.benchmark.leaderboard.page import page
from mixed_traffic.common.fileio import atomic_write

__all__ = [
    "Board",
    "Entry",
    "Refused",
    "build",
    "check_file",
    "claimed_name",
    "compared",
    "escape",
    "escape_markdown",
    "identity_problem",
    "is_timing",
    "load_board",
    "markdown",
    "page",
    "read_checked",
    "results_filename",
    "safe_link",
    "stored_results",
    "suite_of",
    "verify_one",
]


def build(root: str | Path = "leaderboard") -> Board:
    """Write ``README.md`` and ``index.html`` under ``root``; return the board. Raises
    :class:`Refused`, writing nothing, if a results file does not check out."""
    board = load_board(root)
    if board.refused:
        raise Refused(board.refused)
    root = Path(root)
    atomic_write(root / "README.md", lambda h: h.write(markdown(board).encode()))
    atomic_write(root / "index.html", lambda h: h.write(page(board).encode()))
    return board
