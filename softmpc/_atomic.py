"""Atomic output: files and folders appear complete or not at all.

Everything softmpc writes goes first to a temporary name next to its destination (same
file system, so the final move is an atomic rename) and is moved into place only when it
is complete. An interrupted or failed run leaves the destination as it was. An existing
destination is replaced only when ``force`` is true, and only once the new one is complete.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from os import PathLike
from pathlib import Path

from softmpc.errors import InvalidParameterError, OutputExistsError

__all__ = ["staged_directory", "staged_file"]


def _refuse_existing(dest: Path, force: bool, kind: str) -> None:
    if dest.exists() and not force:
        raise OutputExistsError(
            f"{kind} {dest} exists already; refusing to overwrite it",
        )


def _not_writable(dest: Path, exc: OSError) -> InvalidParameterError:
    reason = exc.strerror or str(exc)
    return InvalidParameterError(f"cannot write output {dest}: {reason}")


def _parent(dest: Path) -> Path:
    parent = dest.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _not_writable(dest, exc) from exc
    return parent


def _umask_mode(base: int) -> int:
    umask = os.umask(0)
    os.umask(umask)
    return base & ~umask


@contextlib.contextmanager
def staged_directory(dest: str | PathLike[str], *, force: bool = False) -> Iterator[Path]:
    """A temporary folder next to ``dest`` that becomes ``dest`` when the block succeeds.

    Args:
        dest: the folder to create.
        force: replace an existing ``dest`` (only after the new folder is complete).

    Yields:
        The temporary folder to write into.

    Raises:
        OutputExistsError: ``dest`` exists and ``force`` is false (checked before any work).
        InvalidParameterError: ``dest`` cannot be written (e.g. its parent is read-only),
            or it exists and is not a folder.
    """
    target = Path(dest)
    _refuse_existing(target, force, "output folder")
    if target.exists() and not target.is_dir():
        raise InvalidParameterError(f"output folder {target} exists and is not a folder")
    parent = _parent(target)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=parent))
    except OSError as exc:
        raise _not_writable(target, exc) from exc
    try:
        yield tmp
        tmp.chmod(_umask_mode(0o777))
        if target.exists():
            _refuse_existing(target, force, "output folder")
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=parent))
            os.replace(target, old / target.name)
            os.replace(tmp, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, target)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def staged_file(dest: str | PathLike[str], *, force: bool = True) -> Iterator[Path]:
    """A temporary file next to ``dest`` (same suffix) renamed to ``dest`` on success.

    Args:
        dest: the file to write.
        force: replace an existing ``dest``; when false, an existing file is an error.

    Yields:
        The temporary path to write to (an empty file; overwrite it).

    Raises:
        OutputExistsError: ``dest`` exists and ``force`` is false.
        InvalidParameterError: ``dest`` cannot be written.
    """
    target = Path(dest)
    _refuse_existing(target, force, "output file")
    parent = _parent(target)
    try:
        fd, name = tempfile.mkstemp(
            prefix=f".{target.name}.partial-", suffix=target.suffix, dir=parent
        )
    except OSError as exc:
        raise _not_writable(target, exc) from exc
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        tmp.chmod(_umask_mode(0o666))
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
