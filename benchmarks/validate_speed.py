"""How long ``scenarios validate`` takes on files with many MVs: ``python benchmarks/validate_speed.py``.

Bar: 10,000 MVs validate in under 2 s, whether they are valid (each lane's MVs 10 m
apart) or all overlapping (every MV at one spot of one lane: one problem each, cut to
the first few and a count of the rest). The sizes double from 1,000, so the times show
how the check grows (n log n: a little more than double at each step; quadratic: four
times). Each time is the best of ``--repeat`` runs of the whole command, reading the
file included, its output to a buffer.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

from mixed_traffic.cli import main as cli

BAR = 2.0  # [s] for 10,000 MVs
LANES = 4
SPACING = 10.0  # [m] between MVs of a lane in the valid file


def scenario(n: int, overlapping: bool) -> str:
    per_lane = -(-n // LANES)
    length = 100.0 + per_lane * SPACING
    lines = [
        "schema = 2",
        f'name = "{n}-mvs"',
        "[road]",
        f"length = {length}",
        f"lanes = {LANES}",
        "[ego]",
        "lane = 0",
        "x = 10.0",
        "speed = 10.0",
    ]
    for i in range(n):
        lane, k = (0, 0) if overlapping else (i % LANES, i // LANES)
        x = 50.0 if overlapping else 50.0 + k * SPACING
        lines += ["[[mvs]]", f"lane = {lane}", f"x = {x}", "speed = 10.0", "best_speed = 12.0"]
    return "\n".join(lines) + "\n"


def timed(path: Path, repeat: int) -> tuple[float, int, str]:
    """(best seconds, exit status, last line of output) of ``mixed-traffic scenarios validate path``."""
    best, status, out = float("inf"), 0, ""
    for _ in range(repeat):
        buffer = io.StringIO()
        start = time.perf_counter()
        with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
            status = cli(["scenarios", "validate", str(path)])
        best = min(best, time.perf_counter() - start)
        out = buffer.getvalue()
    lines = out.strip().splitlines()
    return best, status, f"{len(lines)} lines, last: {lines[-2 if len(lines) > 1 else -1][:90]}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--largest", type=int, default=16000, help="the doubling sizes stop here")
    args = parser.parse_args()
    failed = False
    with tempfile.TemporaryDirectory() as folder:
        for overlapping in (False, True):
            kind = "overlapping" if overlapping else "valid"
            sizes = sorted({10000, *(1000 * 2**k for k in range(8) if 1000 * 2**k <= args.largest)})
            for n in sizes:
                path = Path(folder) / f"{kind}-{n}.toml"
                path.write_text(scenario(n, overlapping))
                seconds, status, out = timed(path, args.repeat)
                verdict = ""
                if n == 10000:
                    verdict = "  ok" if seconds < BAR else f"  OVER the {BAR:g} s bar"
                    failed |= seconds >= BAR
                print(f"{kind:>11} {n:>6} MVs: {seconds:6.3f} s, exit {status}{verdict}  ({out})")
    raise SystemExit(1 if failed else 0)


if __name__ == "__main__":
    main()
