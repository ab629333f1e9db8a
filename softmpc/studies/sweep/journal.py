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

from softmpc.errors import ConfigError, InvalidParameterError, OutputExistsError
from softmpc.studies.sweep.point import STATUS_FAILED, STATUS_OK

if TYPE_CHECKING:
    from softmpc.studies.sweep.study import Study

__all__ = ["JOURNAL_NAME", "check_journal", "open_journal", "read_journal"]

JOURNAL_NAME = "journal.jsonl"
"""File name of the journal (one JSON object per finished point) in the output folder."""

_REMEDY = "use another --out, or start over with --force"


def read_journal(path: str | PathLike[str], study: Study) -> dict[int, dict[str, Any]]:
    """Rows recorded in a journal, by point index.

    A trailing partial line (the process was killed while writing) is ignored.

    Raises:
        ConfigError: the file cannot be read, is not a journal (not UTF-8 text, a bad
            header), was written for a different study, or holds a line that is not a row
            of this study (not a JSON object, an index out of range, another controller,
            an unknown status) before its last line.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the journal: {exc.strerror or exc}") from exc
    try:
        lines = data.decode("utf-8").split("\n")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not a sweep journal (not UTF-8 text); {_REMEDY}") from exc
    header, *body = lines
    try:
        fingerprint = json.loads(header)["study"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{p}: not a sweep journal (bad first line); {_REMEDY}") from exc
    if not isinstance(fingerprint, str):
        raise ConfigError(f"{p}: not a sweep journal (bad first line); {_REMEDY}")
    if fingerprint != study.fingerprint():
        raise ConfigError(
            f"{p} was written by a different study (fingerprint {fingerprint[:12]}, this "
            f"study {study.fingerprint()[:12]}); {_REMEDY}"
        )
    rows: dict[int, dict[str, Any]] = {}
    last = len(body) - 1
    for number, line in enumerate(body):
        if not line:
            continue
        row, problem = _row(line, study)
        if problem:
            if number == last:
                continue  # only the last line can be partial: it was not flushed in full
            raise ConfigError(
                f"{p}, line {number + 2}: {problem}; the journal is damaged: {_REMEDY}"
            )
        assert row is not None  # _row returns a row or a problem
        rows.setdefault(int(row["index"]), row)
    return rows


def _row(line: str, study: Study) -> tuple[dict[str, Any] | None, str]:
    """(the row of one journal line, "") or (None, what is wrong with it)."""
    try:
        row = json.loads(line)
    except ValueError:
        return None, "not JSON"
    if not isinstance(row, dict):
        return None, f"not a row (a JSON {type(row).__name__})"
    index = row.get("index")
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < study.n_points:
        return None, f"index must be an integer in [0, {study.n_points}), got {index!r}"
    controller = study.controllers[index % len(study.controllers)]  # controllers innermost
    if row.get("controller") != controller:
        return None, f"point {index} is run by {controller!r}, got {row.get('controller')!r}"
    if row.get("status") not in (STATUS_OK, STATUS_FAILED):
        return None, f"status must be {STATUS_OK!r} or {STATUS_FAILED!r}, got {row.get('status')!r}"
    return row, ""


def check_journal(
    path: Path, study: Study, *, resume: bool, force: bool
) -> dict[int, dict[str, Any]]:
    """What an existing journal allows, before any work: the rows to resume from.

    Args:
        path: the journal file.
        study: the study it records.
        resume: continue an existing journal of this study.
        force: start over, discarding an existing journal.

    Returns:
        The rows already recorded, by index (empty unless resuming).

    Raises:
        OutputExistsError: a journal exists and neither resume nor force was given.
        ConfigError: resume with a journal that is damaged or of a different study.
        InvalidParameterError: the journal's path is a folder.
    """
    if path.is_dir():
        raise InvalidParameterError(f"the journal {path} is a folder, expected a file")
    if not path.exists():
        return {}
    if resume:
        return read_journal(path, study)
    if not force:
        raise OutputExistsError(
            f"{path} exists: pass --resume to continue that sweep or --force to start over"
        )
    return {}


def open_journal(path: Path, study: Study, *, resume: bool) -> TextIO:
    """Open the journal for appending (after :func:`check_journal`).

    Args:
        path: the journal file; its folder is created.
        study: the study it records.
        resume: append to the existing journal (its partial last line dropped); else
            start a new one with the study's header.

    Raises:
        InvalidParameterError: the journal cannot be written.
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if resume and path.exists():
            with path.open("rb+") as raw:  # drop a partial last line before appending
                raw.truncate(raw.read().rfind(b"\n") + 1)
            return path.open("a", encoding="utf-8")
        fh = path.open("w", encoding="utf-8")
    except OSError as exc:
        raise InvalidParameterError(
            f"cannot write the journal {path}: {exc.strerror or exc}"
        ) from exc
    header = {"study": study.fingerprint(), "name": study.name, "n_points": study.n_points}
    fh.write(json.dumps(header) + "\n")
    fh.flush()
    return fh
