"""`leaderboard verify` says which lock it runs under and warns where versions or locks differ."""

import json

from mixed_traffic.commands import leaderboard
from mixed_traffic.common import provenance


def test_the_lock_line_names_the_lock_and_no_warning_when_versions_agree(monkeypatch):
    monkeypatch.setattr(provenance, "lock_differences", lambda: {})
    (line,) = leaderboard._lock_lines()
    assert line == f"verifying under the lock requirements/lock.txt (sha256 {provenance.lock_sha256()[:12]})"


def test_installed_versions_that_differ_from_the_lock_are_named(monkeypatch):
    monkeypatch.setattr(provenance, "lock_differences", lambda: {"numpy": {"locked": "2.4.6", "installed": "2.5.0"}})
    line = leaderboard._lock_lines()[1]
    assert "warning: installed versions differ from the lock: numpy 2.5.0 (lock: 2.4.6)" in line


def test_a_results_file_made_under_another_lock_or_none_is_named(tmp_path, capsys):
    same, other, old = (tmp_path / f"{n}.json" for n in ("same", "other", "old"))
    same.write_text(json.dumps({"environment": {"lock_sha256": provenance.lock_sha256()}}))
    other.write_text(json.dumps({"environment": {"lock_sha256": "ab" * 32}}))
    old.write_text(json.dumps({"format": 1}))
    for path in (same, other, old):
        leaderboard._warn_about_lock(path)
    err = capsys.readouterr().err
    assert "same.json" not in err
    assert "other.json was made under another lock (sha256 abababababab)" in err
    assert "old.json records no lock" in err
