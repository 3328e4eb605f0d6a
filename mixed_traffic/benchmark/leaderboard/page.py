"""The leaderboard's static page: one HTML file, its table sortable by a few lines of inline JS.

Every text from a results file is HTML-escaped where it is written, and a link becomes an
``href`` only if it is an http(s) address; the script holds no data.
"""

from __future__ import annotations

from mixed_traffic.benchmark.leaderboard.board import (
    CHECKPOINT_NOTE,
    RATIO_NOTES,
    UNSANDBOXED,
    UNSANDBOXED_NOTE,
    Board,
    Entry,
    _fmt,
    _training_cell,
    escape,
    metric_label,
    other_heading,
    ranking_decimals,
    safe_link,
)

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: right; }
th { background: #f0f0f0; cursor: pointer; user-select: none; }
td.name, th.name { text-align: left; }
th[aria-sort="ascending"]::after { content: " \\25B2"; }
th[aria-sort="descending"]::after { content: " \\25BC"; }
.ci { color: #777; font-size: 0.85em; }
.unsandboxed { color: #b00; font-size: 0.85em; }
"""

SCRIPT = """
document.querySelectorAll("table.sortable").forEach(function (table) {
  table.querySelectorAll("th").forEach(function (th, column) {
    th.addEventListener("click", function () {
      var ascending = th.getAttribute("aria-sort") !== "ascending";
      table.querySelectorAll("th").forEach(function (other) { other.removeAttribute("aria-sort"); });
      th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
      var body = table.tBodies[0];
      var rows = Array.prototype.slice.call(body.rows);
      rows.sort(function (a, b) {
        var x = a.cells[column].dataset.sort, y = b.cells[column].dataset.sort;
        var nx = parseFloat(x), ny = parseFloat(y);
        var order = (isNaN(nx) || isNaN(ny)) ? x.localeCompare(y) : nx - ny;
        return ascending ? order : -order;
      });
      rows.forEach(function (row) { body.appendChild(row); });
    });
  });
});
"""


def _cell(text: str, sort, css: str = "") -> str:
    cls = f' class="{css}"' if css else ""
    return f'<td{cls} data-sort="{escape(sort)}">{text}</td>'


def _row(rank: int, e: Entry, columns, extra: dict[str, int]) -> str:
    o = e.results["overall"]
    link = safe_link(e.results["submission"].get("link"))
    name = f'<a href="{escape(link)}" rel="nofollow noopener">{escape(e.name)}</a>' if link else escape(e.name)
    if not e.sandboxed:
        name += f' <span class="unsandboxed">{UNSANDBOXED}</span>'
    cells = [_cell(str(rank), rank), _cell(name, e.name, "name")]
    for key, _, kind in columns:
        text = escape(_fmt(o.get(key), kind, extra.get(key, 0)))
        if f"{key}_ci95" in o:
            low, high = o[f"{key}_ci95"]
            shown = "score" if kind == "score" else "pct"
            text += f' <span class="ci">[{_fmt(low, shown)}, {_fmt(high, shown)}]</span>'
        cells.append(_cell(text, o.get(key, -1)))
    training = e.training["overall"]["collision_ratio"] if e.training else -1
    cells.append(_cell(escape(_training_cell(e)), training))
    return f'<tr data-name="{escape(e.name)}">' + "".join(cells) + "</tr>"


def _table(board: Board, table_id: str = "board") -> str:
    heads = ["Rank", "Submission", *(h for _, h, _ in board.columns), "Training collisions"]
    th = "".join(f"<th{' class=name' if h == 'Submission' else ''}>{escape(h)}</th>" for h in heads)
    extra = ranking_decimals(board)
    rows = "\n".join(_row(i, e, board.columns, extra) for i, e in enumerate(board.entries, start=1))
    return f'<table id="{table_id}" class="sortable"><thead><tr>{th}</tr></thead><tbody>\n{rows}\n</tbody></table>'


def _ratio_cell(s: dict, key: str) -> str:
    if key not in s:
        return _cell("-", -1)
    kind = "score" if key == "score" else "pct"
    low, high = s[f"{key}_ci95"]
    return _cell(f'{_fmt(s[key], kind)} <span class="ci">[{_fmt(low, kind)}, {_fmt(high, kind)}]</span>', s[key])


def _breakdown(board: Board, level: int = 3) -> str:
    if not board.entries:
        return ""
    parts = []
    failures = board.failures
    scored = board.metric == "score"
    for scenario in board.entries[0].results["scenarios"]:
        rows = []
        for e in board.entries:
            s = e.results["scenarios"][scenario]
            rows.append(
                "<tr>"
                + _cell(escape(e.name), e.name, "name")
                + (_ratio_cell(s, "score") if scored else "")
                + (_ratio_cell(s, "failure_ratio") if failures else "")
                + _ratio_cell(s, "collision_ratio")
                + _cell(_fmt(s["off_road_ratio"], "pct"), s["off_road_ratio"])
                + _cell(_fmt(s["completion_ratio"], "pct"), s["completion_ratio"])
                + _cell(f"{s['mean_return']:.1f}", s["mean_return"])
                + _cell(str(s["episodes"]) + (" (deterministic)" if s["deterministic"] else ""), s["episodes"])
                + "</tr>"
            )
        parts.append(
            f'<h{level}>{escape(scenario)}</h{level}><table class="sortable scenario"><thead><tr>'
            "<th class=name>Submission</th>"
            + ("<th>Driving score</th>" if scored else "")
            + ("<th>Failure ratio</th>" if failures else "")
            + "<th>Collision ratio</th><th>Off-road</th><th>Completion</th><th>Mean return</th>"
            "<th>Distinct episodes</th></tr></thead>"
            "<tbody>" + "".join(rows) + "</tbody></table>"
        )
    return "\n".join(parts)


def _checkpoints(board: Board, level: int = 2) -> str:
    """Submissions that play several checkpoints: each checkpoint's figures."""
    rows = []
    for e in board.entries:
        for checkpoint, o in (e.results.get("per_checkpoint") or {}).items():
            played = o["episodes"] > 0
            rows.append(
                "<tr>"
                + _cell(escape(e.name), e.name, "name")
                + _cell(escape(checkpoint), checkpoint, "name")
                + _cell(str(o["episodes"]), o["episodes"])
                + (_ratio_cell(o, board.metric) if played else _cell("-", -1))
                + _cell(f"{o['mean_return']:.1f}" if played else "-", o.get("mean_return", 0.0))
                + "</tr>"
            )
    if not rows:
        return ""
    return (
        f"\n<h{level}>Per checkpoint</h{level}><p>{escape(CHECKPOINT_NOTE)}</p>"
        '<table class="sortable checkpoints"><thead><tr><th class=name>Submission</th><th class=name>Checkpoint</th>'
        f"<th>Episodes</th><th>{escape(_label(board)).capitalize()}</th><th>Mean return</th></tr></thead>"
        "<tbody>" + "".join(rows) + "</tbody></table>"
    )


def _axes(board: Board) -> tuple[str, str]:
    """The plot's x figure and its label: the failure ratio against the score, else mean return."""
    if board.metric == "score" and board.failures:
        return "failure_ratio", "failure ratio"
    return "mean_return", "mean return"


def _plot(board: Board, width: int = 560, height: int = 360, plot_id: str = "plot") -> str:
    """Inline SVG: y = the board's ranking figure, x = the failure ratio (boards ranked by the score)
    or the mean return, one labelled point per submission."""
    pad = 60
    x_key, x_label = _axes(board)
    overall = [(e.name, e.results["overall"]) for e in board.entries]
    points = [(name, o[x_key], o[board.metric]) for name, o in overall if board.metric in o]
    if not points:
        return ""
    xs = [p[1] for p in points]
    lo, hi = min(xs), max(xs)
    lo, hi = (lo - 1, hi + 1) if hi - lo < 1e-9 else (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))

    def sx(v):
        return pad + (v - lo) / (hi - lo) * (width - 2 * pad)

    def sy(v):
        return height - pad - v * (height - 2 * pad)

    out = [
        f'<svg id="{plot_id}" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" role="img">',
        f'<line x1="{pad}" y1="{height - pad}" x2="{width - pad}" y2="{height - pad}" stroke="#444"/>',
        f'<line x1="{pad}" y1="{pad}" x2="{pad}" y2="{height - pad}" stroke="#444"/>',
        f'<text x="{width / 2}" y="{height - 15}" text-anchor="middle">{x_label}</text>',
        f'<text x="15" y="{height / 2}" transform="rotate(-90 15 {height / 2})" text-anchor="middle">'
        f"{_label(board)}</text>",
    ]
    for v in (0.0, 0.5, 1.0):
        out.append(f'<text x="{pad - 8}" y="{sy(v) + 4:.1f}" text-anchor="end" font-size="11">{v:.1f}</text>')
    for v in (lo, hi):
        shown = f"{100 * v:.0f}%" if x_key == "failure_ratio" else f"{v:.0f}"
        out.append(f'<text x="{sx(v):.1f}" y="{height - pad + 16}" text-anchor="middle" font-size="11">{shown}</text>')
    placed: list[tuple[float, float, float, float]] = []
    for name, x, y in points:
        out.append(
            f'<circle class="point" cx="{sx(x):.1f}" cy="{sy(y):.1f}" r="5" fill="#1f77b4">'
            f"<title>{escape(name)}</title></circle>"
        )
        lx, ly, anchor = _label_place(sx(x), sy(y), name, placed, width)
        out.append(f'<text x="{lx:.1f}" y="{ly:.1f}" font-size="12" text-anchor="{anchor}">{escape(name)}</text>')
    out.append("</svg>")
    return "\n".join(out)


LABEL_CHAR = 7.0  # [px] width of a character of a 12 px label, roughly
LABEL_HEIGHT = 14.0  # [px]


def _label_place(cx: float, cy: float, name: str, placed: list, width: int) -> tuple[float, float, str]:
    """(x, y, text-anchor) of a point's label: above right, below right, above left or below left
    of it, the first whose box overlaps no label placed before; else stacked below the last try.
    ``placed`` gains the chosen box (left, top, right, bottom)."""
    w = LABEL_CHAR * len(name)
    tries = [(cx + 7, cy - 7, "start"), (cx + 7, cy + 17, "start"), (cx - 7, cy - 7, "end"), (cx - 7, cy + 17, "end")]
    tries = [t for t in tries if (t[0] + w <= width if t[2] == "start" else t[0] - w >= 0)] or tries[:1]

    def box(x, y, anchor):
        left = x if anchor == "start" else x - w
        return left, y - LABEL_HEIGHT + 3, left + w, y + 3

    def clear(b):
        return all(b[2] <= p[0] or b[0] >= p[2] or b[3] <= p[1] or b[1] >= p[3] for p in placed)

    chosen = next((t for t in tries if clear(box(*t))), None)
    if chosen is None:
        x, y, anchor = tries[0]
        while not clear(box(x, y, anchor)):
            y += LABEL_HEIGHT
        chosen = (x, y, anchor)
    placed.append(box(*chosen))
    return chosen


def _label(board: Board) -> str:
    return metric_label(board.metric)


def _unsandboxed(board: Board) -> str:
    return "" if all(e.sandboxed for e in board.entries) else f'<p class="unsandboxed">{escape(UNSANDBOXED_NOTE)}</p>'


def _older(board: Board) -> str:
    """An older suite's board: its table, plot and breakdown, ids suffixed with its version."""
    board_id = escape(board.suite) + ("-held-out" if board.held_out else "")
    return f"""<h2 id="suite-{board_id}">{escape(other_heading(board))}</h2>
<p>Suite <b>{escape(board.suite)}</b>, deployment track, {escape(board.seeds)}. {escape(board.ranking_rule)}
{escape(" ".join(RATIO_NOTES[board.metric]))}</p>
{_table(board, f"board-{board_id}")}
{_unsandboxed(board)}
<h3>{escape(_label(board)).capitalize()} against {_axes(board)[1]}</h3>
{_plot(board, plot_id=f"plot-{board_id}")}
<h3>Per scenario</h3>
{_breakdown(board, level=4)}{_checkpoints(board, level=3)}"""


def page(board: Board) -> str:
    skipped = "".join(f"<li>{escape(s)}</li>" for s in board.skipped)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>mixed-traffic leaderboard</title>
<style>{STYLE}</style></head>
<body>
<h1>mixed-traffic leaderboard</h1>
<p>Suite <b>{escape(board.suite)}</b>, deployment track, {escape(board.seeds)}. {escape(board.ranking_rule)}
{escape(" ".join(RATIO_NOTES[board.metric]))}
Click a column heading to sort by it. The protocol: <code>docs/benchmark.md</code>.</p>
{_table(board)}
{_unsandboxed(board)}
<h2>{escape(_label(board)).capitalize()} against {_axes(board)[1]}</h2>
{_plot(board)}
<h2>Per scenario</h2>
{_breakdown(board)}{_checkpoints(board)}
{"".join(_older(other) for other in board.others)}
{f"<h2>Not on the board</h2><ul>{skipped}</ul>" if skipped else ""}
<script>{SCRIPT}</script>
</body></html>
"""
