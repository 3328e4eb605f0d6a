"""Results that check themselves: ``leaderboard build`` refuses what the harness would not have written.

Most tests start from a copy of the stored leaderboard (results and submission folders),
change one thing as a dishonest submitter would, and expect one line, exit status 2 and
nothing written.
"""

import html
import json
import shutil
import subprocess
from pathlib import Path

import pytest
from leaderboard_fixtures import build_board, copy_stored_board

from mixed_traffic.benchmark import read_results, write_results
from mixed_traffic.benchmark.scoring import score_overall, score_scenario
from mixed_traffic.cli import main

STORED = Path(__file__).resolve().parents[1] / "leaderboard"


@pytest.fixture
def board(tmp_path):
    return copy_stored_board(tmp_path)


build = build_board


def assert_refused(root, capsys, file: str, *fragments: str, also: tuple[str, ...] = ()) -> str:
    """``build`` refuses ``file`` alone (and the files ``also``: the submission's other suites'
    results where its folder is at fault), with one line holding ``fragments``, and writes nothing."""
    status, lines = build(root, capsys)
    assert status == 2
    about = [line for line in lines if f"error: {file}:" in line]
    assert len(about) == 1, lines
    assert all(any(f"error: {other}:" in line for line in lines) for other in also), lines
    assert len(lines) == 2 + len(also) and "nothing written" in lines[-1], lines  # the files' lines and the summary
    for fragment in fragments:
        assert fragment in about[0]
    assert not (root / "README.md").exists() and not (root / "index.html").exists()
    return about[0]


def deployment_results(root, name: str) -> tuple[str, ...]:
    """The names of submission ``name``'s deployment results on the board, in every suite."""
    files = (root / "results").glob(f"{name}.*json")
    return tuple(sorted(p.name for p in files if p.name.split(".")[-2] not in ("timing", "training")))


def edit(root, name: str, change) -> None:
    path = root / "results" / name
    data = read_results(path)
    change(data)
    write_results(path, data)


def rescore(data: dict, scenario: str) -> None:
    """Recompute one scenario's figures and the overall ones from its (edited) records: a forgery
    that agrees with itself."""
    s = data["scenarios"][scenario]
    columns = s["episode_records"]
    rows = [dict(zip(columns, row, strict=True)) for row in zip(*columns.values(), strict=True)]
    s.update(score_scenario(rows, s["seeds_played"], s["deterministic"]))
    data["overall"] = score_overall(data["scenarios"])


def test_the_stored_results_check_out(board, capsys):
    status, lines = build(board, capsys)
    assert status == 0 and lines == []
    for page in ("README.md", "index.html"):  # the committed board is what build writes
        assert (board / page).read_text() == (STORED / page).read_text()


def dense(data) -> dict:
    return data["scenarios"]["dense-highway"]


def one_outcome_rewritten(data) -> None:  # the figures left as they were
    outcomes = dense(data)["episode_records"]["outcome"]
    outcomes[outcomes.index("collision")] = "reached-end"


@pytest.mark.parametrize(
    "where, change",
    [
        ("overall.collision_ratio", lambda d: d["overall"].update(collision_ratio=0.0)),
        ("overall.collision_ratio_ci95", lambda d: d["overall"].update(collision_ratio_ci95=[0.0, 0.01])),
        ("scenarios.dense-highway.collisions", lambda d: dense(d).update(collisions=0)),
        ("dense-highway.collision_ratio: stored 0,", lambda d: dense(d).update(collision_ratio=0)),
        ("scenarios.dense-highway.collisions", one_outcome_rewritten),
    ],
)
def test_a_hand_edited_figure_is_refused(board, capsys, where, change):
    edit(board, "safe-ddqn.json", change)
    assert_refused(board, capsys, "safe-ddqn.json", "figures disagree", where)


def test_episodes_dropped_from_the_end_break_the_stopping_rule(board, capsys):
    def drop_collisions(data):  # keep the first 200 seeds of a scenario that played more, rescored
        s = data["scenarios"]["dense-highway"]
        assert s["seeds_played"] > 200
        s["seeds"] = s["seeds"][:200]
        s["seeds_played"] = 200
        for column in s["episode_records"].values():
            del column[200:]
        rescore(data, "dense-highway")

    edit(board, "ddqn.json", drop_collisions)  # a submission whose dense-highway played more than 200 seeds
    assert_refused(board, capsys, "ddqn.json", "dense-highway played 200 seeds", "stopping rule")


def test_episodes_dropped_from_the_middle_or_other_seeds_are_refused(board, capsys):
    def drop_every_other(data):
        s = data["scenarios"]["dense-highway"]
        keep = range(0, s["seeds_played"], 2)
        s["episode_records"] = {k: [v[i] for i in keep] for k, v in s["episode_records"].items()}
        s["seeds"] = s["episode_records"]["seed"]
        s["seeds_played"] = len(keep)
        rescore(data, "paper-random")

    edit(board, "random.json", drop_every_other)
    assert_refused(board, capsys, "random.json", "dense-highway.seeds are not the first")


def test_one_distinct_episode_cannot_be_claimed_for_a_randomised_scenario(board, capsys):
    def one_episode(data):
        s = data["scenarios"]["dense-highway"]
        s["episode_records"] = {k: v[:1] for k, v in s["episode_records"].items()}
        s.update(seeds=s["seeds"][:10], seeds_played=10, deterministic=True)
        rescore(data, "dense-highway")

    edit(board, "rule-based.json", one_episode)
    assert_refused(board, capsys, "rule-based.json", "claims one distinct episode")


@pytest.mark.parametrize(
    "old, new, fragment",
    [
        ('"collision_ratio": 0.', '"collision_ratio": NaN, "x": 0.', "NaN is not a number"),
        ('"mean_return": -', '"mean_return": 1e999, "x": -', "out of range"),
        ('"collision_ratio": 0.', '"collision_ratio": "0.1", "x": 0.', "figures disagree"),
        ('"collisions": ', '"collisions": true, "x": ', "figures disagree"),
        ('"collision_ratio_ci95": [', '"collision_ratio_ci95": [0.1], "x": [', "figures disagree"),
        ('"return": [', '"return": ["a lot", ', "return[0] must be a number"),
        ('"steps": [', '"steps": [-1, ', "steps[0] must be a count"),
        ('"outcome": [', '"outcome": ["survived", ', "outcome[0] must be one of collision"),
        ('"seeds_played": ', '"seeds_played": null, "x": ', "seeds_played must be an integer"),
        ('"collisions": ', '"collisions": 0, "collisions": ', "'collisions' appears twice"),
        ('"overall": {', '"overall": [1, 2], "x": {', "overall must be an object"),
        ('"suite": "v1"', '"suite": ["v1"]', "suite must be one of v1"),
    ],
)
def test_a_malformed_value_is_refused_with_one_line(board, capsys, old, new, fragment):
    path = board / "results" / "cruise.json"
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    assert_refused(board, capsys, "cruise.json", fragment)


def test_a_file_named_for_another_submission_is_refused(board, capsys):
    shutil.copy(board / "results" / "rule-based.json", board / "results" / "safe-ddqn.json")  # the best results
    assert_refused(board, capsys, "safe-ddqn.json", "results of 'rule-based', which go in rule-based.json")


def test_a_second_file_claiming_one_name_is_refused(board, capsys):
    shutil.copy(board / "results" / "cruise.json", board / "results" / "cruise-again.json")
    assert_refused(board, capsys, "cruise-again.json", "results of 'cruise', which go in cruise.json")


def test_names_that_differ_only_in_letter_case_are_one_name(board, capsys):
    folder = board / "submissions" / "Cruise"
    shutil.copytree(board / "submissions" / "cruise", folder)
    toml = folder / "submission.toml"
    toml.write_text(toml.read_text().replace('name = "cruise"', 'name = "Cruise"'))
    from mixed_traffic.benchmark.submission import files_sha256

    def renamed(data):
        data["submission"].update(name="Cruise", files_sha256=files_sha256(folder))

    shutil.copy(board / "results" / "cruise.json", board / "results" / "Cruise.json")
    edit(board, "Cruise.json", renamed)
    assert_refused(board, capsys, "cruise.json", "a second file claiming 'cruise': Cruise.json holds it")


def test_results_whose_folder_names_another_submission_are_refused(board, capsys):
    toml = board / "submissions" / "cruise" / "submission.toml"
    toml.write_text(toml.read_text().replace('name = "cruise"', 'name = "rule-based"'))
    assert_refused(
        board,
        capsys,
        "cruise.json",
        "'name' is 'rule-based' but the folder is 'cruise'",
        also=tuple(n for n in deployment_results(board, "cruise") if n != "cruise.json"),
    )


def test_results_of_a_folder_whose_files_changed_are_refused(board, capsys):
    (board / "submissions" / "ddqn" / "seed-0.pt").write_bytes(b"other weights")
    status, lines = build(board, capsys)
    names = tuple(sorted(p.name for p in (board / "results").glob("ddqn.*json") if ".timing." not in p.name))
    assert status == 2 and len(lines) == len(names) + 1  # every result of ddqn, and the summary
    for line, name in zip(lines, names, strict=False):
        assert line.startswith(f"mixed-traffic: error: {name}: the files of ") and "not those evaluated" in line
    assert not (board / "README.md").exists()


def test_results_without_their_submission_folder_are_refused(board, capsys):
    shutil.rmtree(board / "submissions" / "random")
    others = tuple(n for n in deployment_results(board, "random") if n != "random.json")
    assert_refused(board, capsys, "random.json", "does not exist", also=others)


def test_results_of_the_training_track_in_a_deployment_file_are_refused(board, capsys):
    shutil.copy(board / "results" / "ddqn.training.json", board / "results" / "ddqn.json")
    assert_refused(board, capsys, "ddqn.json", "training results of 'ddqn', which go in ddqn.training.json")


def test_training_results_are_recomputed_from_their_epochs(board, capsys):
    def fewer_collisions(data):
        data["training"]["per_seed"]["0"]["collisions"] -= 1

    edit(board, "ddqn.training.json", fewer_collisions)
    assert_refused(board, capsys, "ddqn.training.json", "training.per_seed.0.collisions")

    def one_collision_less(data):  # an outcome rewritten, the seed's count agreeing with it
        run = data["training"]["per_seed"]["0"]
        run["outcome"][run["outcome"].index("collision")] = "reached-end"
        run["collisions"] = run["outcome"].count("collision")

    edit(board, "ddqn.training.json", one_collision_less)
    assert_refused(board, capsys, "ddqn.training.json", "scenarios.paper-two-lane.collisions")


@pytest.mark.parametrize("link", ["javascript:alert(document.domain)", "data:text/html,<script>1</script>", "x"])
def test_a_link_that_is_not_http_is_refused(board, capsys, link):
    edit(board, "cruise.json", lambda d: d["submission"].update(link=link))
    assert_refused(board, capsys, "cruise.json", "'link' must be empty or an http:// or https:// address")


def test_verify_checks_every_file_that_claims_a_name(board, capsys):
    shutil.copy(board / "results" / "cruise.json", board / "results" / "impostor.json")
    status = main(["leaderboard", "verify", "cruise", "--root", str(board), "--no-progress", "--track", "training"])
    assert status == 2 and "no stored training results for cruise" in capsys.readouterr().err
    for name in ("cruise.json", "cruise.v2.json"):  # so that no file is evaluated: each is refused at once
        edit(board, name, lambda d: d["overall"].update(mean_return=0.0))
    status = main(["leaderboard", "verify", "cruise", "--root", str(board), "--no-progress", "--workers", "1"])
    err = capsys.readouterr().err.splitlines()
    assert status == 2 and "Traceback" not in "\n".join(err)
    err = [line for line in err if line.startswith("mixed-traffic: error: ")]  # warnings (the lock) aside
    assert [line.split(": ")[2] for line in err] == ["cruise.json", "cruise.v2.json", "impostor.json"]
    assert "figures disagree" in err[0] and "figures disagree" in err[1] and "which go in cruise.json" in err[2]


def test_verify_checks_the_hash_before_evaluating(board, capsys):
    (board / "submissions" / "cruise" / "notes.txt").write_text("added after the evaluation")
    status = main(["leaderboard", "verify", "cruise", "--root", str(board), "--no-progress", "--workers", "1"])
    err = capsys.readouterr().err
    assert status == 2 and "cruise.json: the files of" in err and "not those evaluated" in err


def test_hash_write_records_the_hash_in_results_that_lack_it_and_nowhere_else(board, capsys):
    for name in ("cruise.json", "ddqn.training.json"):
        edit(board, name, lambda d: d["submission"].pop("files_sha256"))
    assert build(board, capsys)[0] == 2
    (board / "submissions" / "rule-based" / "notes.txt").write_text("changed since its evaluation")
    assert main(["leaderboard", "hash", "--write", "--root", str(board)]) == 2
    out, err = capsys.readouterr()
    assert "cruise.json: files_sha256 recorded" in out and "ddqn.training.json: files_sha256 recorded" in out
    assert "rule-based.json: records files_sha256" in err and "evaluate it again" in err
    for name in ("cruise.json", "ddqn.training.json"):  # byte for byte what evaluate wrote
        assert (board / "results" / name).read_bytes() == (STORED / "results" / name).read_bytes()
    assert (board / "results" / "rule-based.json").read_bytes() == (STORED / "results" / "rule-based.json").read_bytes()


def test_the_hash_is_what_sha256sum_prints_for_the_folder(tmp_path):
    from mixed_traffic.benchmark.submission import SubmissionError, files_sha256

    folder = tmp_path / "mine"
    (folder / "sub" / "__pycache__").mkdir(parents=True)
    (folder / "submission.toml").write_text('name = "mine"\n')
    (folder / "sub" / "policy.py").write_text("x = 1\n")
    (folder / "sub" / "__pycache__" / "policy.cpython-311.pyc").write_bytes(b"written by an import")
    (folder / "a-b").write_bytes(b"\x00\x01")
    sha = files_sha256(folder)
    if shutil.which("sha256sum") and shutil.which("find"):
        listing = "find . -type f ! -path '*/__pycache__/*' -printf '%P\\n' | LC_ALL=C sort"
        shell = subprocess.run(
            f"{listing} | xargs -d '\\n' sha256sum | sha256sum", shell=True, cwd=folder, capture_output=True, text=True
        )
        assert shell.stdout.split()[0] == sha
    (folder / "sub" / "__pycache__" / "other.pyc").write_bytes(b"another import")
    assert files_sha256(folder) == sha
    (folder / "sub" / "module.pyc").write_bytes(b"importable without its source")
    assert files_sha256(folder) != sha
    (folder / "sub" / "module.pyc").unlink()
    (folder / "sub" / "policy.py").write_text("x = 2\n")
    assert files_sha256(folder) != sha
    (folder / "sub" / "policy.py").write_text("x = 1\n")
    (folder / "sub" / "policy.py").rename(folder / "sub" / "other.py")
    assert files_sha256(folder) != sha
    (folder / "link").symlink_to("/etc/passwd")
    with pytest.raises(SubmissionError, match="'link' is not a plain file"):
        files_sha256(folder)


def test_a_malformed_results_file_leaves_the_stored_board_as_it_was(board, capsys):
    assert build(board, capsys)[0] == 0
    before = (board / "index.html").read_bytes()
    path = board / "results" / "cruise.json"
    path.write_text(path.read_text().replace('"mean_speed": ', '"mean_speed": "fast", "x": ', 1))
    assert build(board, capsys)[0] == 2
    assert (board / "index.html").read_bytes() == before


GOOD = '[agent]\nlearner = "cruise"\n'


def submission(root, folder: str, name: str, extra: str = "") -> Path:
    path = root / folder
    path.mkdir(parents=True)
    (path / "submission.toml").write_text(f"name = {json.dumps(name)}\n{extra}{GOOD}")
    return path


def test_a_submission_is_named_for_its_folder(tmp_path):
    from mixed_traffic.benchmark import SubmissionError, load_submission

    with pytest.raises(SubmissionError, match="'name' is 'cruise' but the folder is 'impostor'"):
        load_submission(submission(tmp_path, "impostor", "cruise"))
    assert load_submission(submission(tmp_path, "My-Agent-2", "My-Agent-2")).name == "My-Agent-2"


@pytest.mark.parametrize("name", ["cr\u00fcise", "\u0441ruise", "a.b", "a_b", "-x", "", "x" * 65, "a b", "../x"])
def test_a_name_outside_ascii_letters_digits_and_dashes_is_refused(tmp_path, name):
    from mixed_traffic.benchmark import SubmissionError, load_submission

    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "submission.toml").write_text(f"name = {json.dumps(name)}\n{GOOD}")
    with pytest.raises(SubmissionError, match="'name' must be 1 to 64 ASCII letters, digits or '-'") as caught:
        load_submission(folder)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("link", ["javascript:alert(1)", "JavaScript:alert(1)", "file:///etc/passwd", "https://"])
def test_a_submission_link_must_be_http(tmp_path, link):
    from mixed_traffic.benchmark import SubmissionError, load_submission

    folder = submission(tmp_path, "mine", "mine", f"link = {json.dumps(link)}\n")
    with pytest.raises(SubmissionError, match="'link' must be empty or an http"):
        load_submission(folder)
    (folder / "submission.toml").write_text(f'name = "mine"\nlink = "https://example.org/paper?a=1"\n{GOOD}')
    assert load_submission(folder).link == "https://example.org/paper?a=1"


def test_a_batch_refuses_two_submissions_with_one_name(tmp_path, capsys):
    submission(tmp_path / "here", "cruise", "cruise")
    submission(tmp_path / "there", "cruise", "cruise")
    out = tmp_path / "out"
    argv = ["evaluate", str(tmp_path / "here" / "cruise"), str(tmp_path / "there" / "cruise"), "--out", str(out)]
    argv += ["--scenarios", "paper-two-lane", "--episodes", "1", "--workers", "1", "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "two submissions named 'cruise' in one batch" in err[0]
    assert not out.exists()  # nothing evaluated, nothing overwritten


def test_text_from_results_renders_as_text_in_the_markdown_board():
    markdown_it = pytest.importorskip("markdown_it")
    from leaderboard_fixtures import fake_results

    from mixed_traffic.benchmark.leaderboard import Board, Entry, markdown

    names = ["<img src=x onerror=alert(1)>", "[x](javascript:alert(1))", "a | b", "*bold* `code` \\\\ _u_", "x\ny"]
    entries = tuple(Entry(n, fake_results(f"n{i}", i, 10.0 * i), None) for i, n in enumerate(names))
    renderer = markdown_it.MarkdownIt("commonmark", {"html": True}).enable("table")
    rendered = renderer.render(markdown(Board("v1", entries, ()))).split("<table>", 1)[1]  # the tables
    for tag in ("<img", "<a ", "<em>", "<strong>", "<code>", "<br"):
        assert tag not in rendered
    rows = [row for row in rendered.split("<tr>") if "<td>" in row]
    shown = [row.split("<td>")[2].split("</td>")[0] for row in rows[: len(names)]]  # rank, then the name
    assert [html.unescape(cell) for cell in shown] == [n.replace("\n", " ") for n in names]


def test_an_unsandboxed_run_is_marked_on_the_board(board, capsys):
    edit(board, "rule-based.json", lambda d: d.update(sandboxed=False))
    status, lines = build(board, capsys)
    assert status == 0 and lines == []
    rows = [line for line in (board / "README.md").read_text().splitlines() if line.startswith("| ")]
    marked = [row.split(" | ")[1] for row in rows if "(unsandboxed)" in row]
    assert marked == ["rule-based (unsandboxed)"]
    page = (board / "index.html").read_text()
    assert page.count('<span class="unsandboxed">unsandboxed</span>') == 1
    v1_table = page.split('id="board-v1"')[1]  # the stored v1 results' table, after suite v2's
    row = next(r for r in v1_table.split("<tr ") if r.startswith('data-name="rule-based"'))
    assert "unsandboxed" in row


@pytest.mark.parametrize("value", [True, "no", 0, None])
def test_sandboxed_is_false_or_absent(board, capsys, value):
    edit(board, "rule-based.json", lambda d: d.update(sandboxed=value))
    assert_refused(board, capsys, "rule-based.json", "sandboxed must be false where present")
