"""What the board shows: labels of the plot that do not overlap, and ranking figures that do not
read the same for rows ranked apart."""

import re

from leaderboard_fixtures import write_board

from mixed_traffic.benchmark.leaderboard import build
from mixed_traffic.benchmark.leaderboard.board import _fmt, column_decimals
from mixed_traffic.benchmark.leaderboard.page import LABEL_CHAR, LABEL_HEIGHT

LABEL = re.compile(r'<text x="([\d.-]+)" y="([\d.-]+)" font-size="12"(?: text-anchor="(\w+)")?>([^<]+)</text>')


def label_boxes(svg: str) -> dict[str, tuple[float, float, float, float]]:
    boxes = {}
    for x, y, anchor, name in LABEL.findall(svg):
        x, y, width = float(x), float(y), LABEL_CHAR * len(name)
        left = x - width if anchor == "end" else x
        boxes[name] = (left, y - LABEL_HEIGHT + 3, left + width, y + 3)
    return boxes


def test_labels_of_points_that_nearly_coincide_do_not_overlap(tmp_path):
    # guards: every label stood at the same offset from its point, so close points' labels overlapped
    entries = [("alpha", 1, 100.0), ("beta", 1, 101.0), ("gamma", 1, 102.0), ("delta", 1, 103.0), ("far", 8, -900.0)]
    write_board(tmp_path, entries)
    build(tmp_path)
    svg = re.search(r'<svg id="plot".*?</svg>', (tmp_path / "index.html").read_text(), re.DOTALL).group(0)
    boxes = label_boxes(svg)
    assert set(boxes) == {name for name, *_ in entries}
    names = sorted(boxes)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            p, q = boxes[a], boxes[b]
            assert p[2] <= q[0] or q[2] <= p[0] or p[3] <= q[1] or q[3] <= p[1], f"{a} and {b} overlap"


def test_figures_that_differ_get_the_decimals_that_tell_them_apart():
    # guards: two rows ranked apart both read 0.4%
    assert column_decimals([0.0042, 0.0044, 0.5], "pct") == 1
    assert [_fmt(v, "pct", 1) for v in (0.0042, 0.0044)] == ["0.42%", "0.44%"]
    assert column_decimals([0.004, 0.004, 0.3], "pct") == 0  # a true tie stays a tie
    assert column_decimals([0.812341, 0.812344], "score") == 2  # at most two more
    assert column_decimals([0.8123, 0.8124, None], "score") == 1
