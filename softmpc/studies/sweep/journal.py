"""The journal: every finished row appended at once, so an interrupted study resumes.

``journal.jsonl`` in the output folder holds one JSON object per line: first a header
with the study's fingerprint (:meth:`~softmpc.studies.sweep.study.Study.fingerprint`),
then one row per finished point, in completion order, flushed as soon as it arrives.
"""

from __future__ import annotations

import json
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from softmpc.errors import ConfigError, OutputExistsError

if TYPE_CHECKING:
    from softmpc.studies.sweep.study import Study

__all__ = ["JOURNAL_NAME", "open_journal", "read_journal"]

JOURNAL_NAME = "journal.jsonl"
"""File name of the journal (one JSON object per finished point) in the output folder."""


def read_journal(path: str | PathLike[str], study: Study) -> dict[int, dict[str, Any]]:
    """Rows recorded in a journal, by point index.

    A trailing partial line (the process was killed while writing) is ignored.

    Raises:
        ConfigError: the file is not a journal, or was written for a different study.
    """
    p = Path(path)
    rows: dict[int, dict[str, Any]] = {}
    with p.open(encoding="utf-8") as fh:
        lines = fh.read().split("\n")
    header, *body = lines
    try:
        fingerprint = json.loads(header)["study"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{p}: not a sweep journal (bad first line)") from exc
    if fingerprint != study.fingerprint():
        raise ConfigError(
            f"{p} was written by a different study (fingerprint {fingerprint[:12]}, this "
            f"study {study.fingerprint()[:12]}); use another --out or start over with --force"
        )
    for line in body:
        if not line:
            continue
        try:
            row = json.loads(line)
        except ValueError:
            continue  # only the last line can be partial: it was not flushed in full
        rows.setdefault(int(row["index"]), row)
    return rows


def open_journal(
    path: Path, study: Study, *, resume: bool, force: bool
) -> tuple[TextIO, dict[int, dict[str, Any]]]:
    """Open the journal for appending.

    Args:
        path: the journal file.
        study: the study it records.
        resume: continue an existing journal of this study.
        force: start over, discarding an existing journal.

    Returns:
        (the open file, the rows already recorded by index).

    Raises:
        OutputExistsError: a journal exists and neither resume nor force was given.
        ConfigError: resume with a journal of a different study.
    """
    if path.exists() and resume:
        done = read_journal(path, study)
        with path.open("rb+") as raw:  # drop a partial last line before appending
            raw.truncate(raw.read().rfind(b"\n") + 1)
        return path.open("a", encoding="utf-8"), done
    if path.exists() and not force:
        raise OutputExistsError(
            f"{path} exists: pass --resume to continue that sweep or --force to start over"
        )
    fh = path.open("w", encoding="utf-8")
    header = {"study": study.fingerprint(), "name": study.name, "n_points": study.n_points}
    fh.write(json.dumps(header) + "\n")
    fh.flush()
    return fh, {}
