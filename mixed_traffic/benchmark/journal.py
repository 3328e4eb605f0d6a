"""An evaluation's journal: every episode record, appended as it arrives, so that a killed run
resumes where it stood (``evaluate --resume``) and gives the very results an uninterrupted one
would have given.

``NAME.partial.jsonl`` lies beside the results file. Its first line says which run it is
(the submission's files, the suite, the track, the seeds' key, the narrowing, the format and
the commit); each further line is one record. A resumed run takes a task's records from the
journal only where every one of its seeds is there (a task's learner carries state from one
episode to the next, so a task is replayed whole or not at all), and plays the rest. A line
cut short by the kill is left out. The journal is removed once the results are written.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from mixed_traffic.common.fileio import describe

JOURNAL_FORMAT = 1


class JournalError(ValueError):
    """A journal that belongs to another run, or one that cannot be read or written."""


def journal_path(results: str | os.PathLike) -> Path:
    """Where the journal of the results file ``results`` goes: ``NAME.partial.jsonl`` beside ``NAME.json``."""
    results = Path(results)
    return results.with_name(results.name.removesuffix(".json") + ".partial.jsonl")


class Journal:
    def __init__(self, path: str | os.PathLike, run: dict, resume: bool):
        self.path = Path(path)
        self.records: dict[int, dict] = {}
        header = {"journal": JOURNAL_FORMAT, **run}
        if self.path.exists():
            if not resume:
                raise JournalError(
                    f"{self.path} holds the records of an unfinished run: --resume continues it, or remove it"
                )
            self._read(header)
        elif resume:
            raise JournalError(f"nothing to resume: {self.path} does not exist")
        try:
            self.handle = open(self.path, "a", encoding="utf-8")
            if not self.path.stat().st_size:
                self._write(header)
        except OSError as error:
            raise JournalError(f"cannot write {self.path}: {describe(error)}") from None

    def _read(self, header: dict) -> None:
        try:
            lines = self.path.read_text(encoding="utf-8").split("\n")
        except (OSError, UnicodeDecodeError) as error:
            raise JournalError(f"cannot read {self.path}: {error}") from None
        complete = lines[:-1]  # the part after the last newline is a line the kill cut short
        try:
            stored = json.loads(complete[0]) if complete else None
        except json.JSONDecodeError:
            stored = None
        if stored != header:
            differs = [k for k in header if not isinstance(stored, dict) or stored.get(k) != header[k]]
            raise JournalError(
                f"{self.path} is the journal of another run (its {', '.join(differs) or 'format'} "
                "differs): remove it, or resume with the settings it was made with"
            )
        for number, line in enumerate(complete[1:], start=2):
            try:
                record = json.loads(line)
                self.records[record["seed"]] = record
            except (json.JSONDecodeError, KeyError, TypeError):
                raise JournalError(f"{self.path}: line {number} is not a record; remove the file") from None
        with open(self.path, "r+", encoding="utf-8") as handle:  # drop the cut line before appending
            handle.truncate(sum(len(line.encode()) + 1 for line in complete))

    def _write(self, value: dict) -> None:
        self.handle.write(json.dumps(value, separators=(",", ":"), allow_nan=False) + "\n")
        self.handle.flush()

    def cached(self, seeds) -> list[dict] | None:
        """The records of a task's ``seeds``, if every one of them is in the journal."""
        if all(seed in self.records for seed in seeds):
            return [self.records[seed] for seed in seeds]
        return None

    def add(self, record: dict) -> None:
        try:
            self._write(record)
        except OSError as error:
            raise JournalError(f"cannot write {self.path}: {describe(error)}") from None

    def finish(self) -> None:
        """The run's results are written: the journal has served."""
        self.handle.close()
        self.path.unlink(missing_ok=True)

    def close(self) -> None:
        self.handle.close()
