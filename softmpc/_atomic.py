"""Atomic output: files and folders appear complete or not at all, and are checked first.

Everything softmpc writes goes first to a temporary name next to its destination (same
file system, so the final move is an atomic rename) and is moved into place only when it
is complete. An interrupted or failed run leaves the destination as it was. An existing
destination is replaced only when ``force`` is true, and only once the new one is complete.

Before any work, :func:`check_outputs` refuses what could not be written as asked, or
would destroy something: an output that is the working folder or a folder above it, an
existing output of the other kind (a file where a folder is asked for), one that exists
without ``force``, one whose folder cannot be created or written or whose name is too long
(probed with a temporary file, removed at once), two outputs naming the same path (or one
below another's path), and an output that is, or contains, one of the inputs.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Literal

from softmpc.errors import InvalidParameterError, OutputExistsError

__all__ = ["Output", "check_output", "check_outputs", "staged_directory", "staged_file"]

OutputKind = Literal["file", "folder"]
"""What an output is: one file, or a folder of files."""


@dataclass(frozen=True)
class Output:
    """An output a command or study will write.

    Attributes:
        path: where it goes.
        kind: ``"file"`` or ``"folder"``.
        label: how messages name it (``"--out"``, ``"output folder"``).
        replace: True for an output written whole and moved into place (an existing one
            is replaced only with ``force``); False for a folder written into, file by
            file (it may exist: its files are the command's business, e.g. a sweep's
            journal).
    """

    path: Path
    kind: OutputKind
    label: str
    replace: bool = True


def _resolved(path: Path) -> Path:
    return Path(os.path.realpath(path))


def _nearest_existing(path: Path) -> Path:
    """``path`` or the nearest of its parents that exists (the root exists)."""
    absolute = Path(os.path.abspath(path))
    return next(p for p in (absolute, *absolute.parents) if os.path.lexists(p))


def _check_destination(target: Path, kind: OutputKind, force: bool, label: str) -> None:
    """The checks of :func:`check_output` that need no write: the working folder, the
    kind of an existing destination, and an existing one without ``force``."""
    if kind == "folder" and Path.cwd().resolve().is_relative_to(_resolved(target)):
        raise InvalidParameterError(
            f"{label} {str(target)!r} is the working folder or a folder above it; replacing "
            "it would pull the working folder away: name a new folder for the output"
        )
    if os.path.lexists(target):
        mode = os.stat(target).st_mode if target.exists() else 0
        if not (stat.S_ISDIR(mode) if kind == "folder" else stat.S_ISREG(mode)):
            raise InvalidParameterError(
                f"{label} {target} exists and is {_kind_of(mode)}, expected a {kind}"
            )
        if not force:
            raise OutputExistsError(f"{label} {target} exists already; refusing to overwrite it")


def _kind_of(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISREG(mode):
        return "a file"
    return "not a regular file or folder"


_STAGING_EXTRA = len(".") + len(".partial-") + 8
"""How much longer than its destination's name the temporary name of a staged output is
(``.NAME.partial-XXXXXXXX`` and the suffix)."""


def _probe(folder: Path, target: Path, label: str) -> None:
    """The output can be written below ``folder``, the nearest existing folder above it:
    every missing name fits the file system (with the staging name's extra length), and a
    temporary file can be created in ``folder`` (removed at once)."""
    if not folder.is_dir():
        raise InvalidParameterError(f"cannot write {label} {target}: {folder} is not a folder")
    try:
        limit = int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        limit = 255
    missing = Path(os.path.abspath(target)).relative_to(os.path.abspath(folder)).parts
    for k, part in enumerate(missing):
        extra = _STAGING_EXTRA + len(os.fsencode(target.suffix)) if k == len(missing) - 1 else 0
        if len(os.fsencode(part)) + extra > limit:
            raise InvalidParameterError(
                f"cannot write {label} {target}: the name {part[:24]!r}... is "
                f"{len(os.fsencode(part))} bytes, the file system takes at most {limit - extra}"
            )
    try:
        fd, name = tempfile.mkstemp(prefix=".softmpc-probe-", dir=folder)
    except OSError as exc:
        raise _not_writable(target, exc, label) from exc
    os.close(fd)
    os.unlink(name)


def check_output(
    dest: str | PathLike[str],
    *,
    kind: OutputKind,
    force: bool = False,
    label: str | None = None,
    replace: bool = True,
) -> Path:
    """Refuse, before any work, an output that cannot be written as asked.

    Args:
        dest: the file or folder to write.
        kind: ``"file"`` or ``"folder"``.
        force: an existing ``dest`` may be replaced.
        label: how the message names the output (default ``"output file"`` or
            ``"output folder"``).
        replace: as :attr:`Output.replace` (False: an existing folder is written into).

    Returns:
        ``dest`` as a Path.

    Raises:
        InvalidParameterError: ``dest`` is the working folder or above it (a folder to
            replace), exists as the other kind (or is not a regular file), or its folder
            cannot be created or written.
        OutputExistsError: ``dest`` exists, is to be replaced, and ``force`` is false.
    """
    target = Path(dest)
    name = label or f"output {kind}"
    if replace:
        _check_destination(target, kind, force, name)
        _probe(_nearest_existing(target.parent), target, name)
    elif os.path.lexists(target):
        if not target.is_dir():
            raise InvalidParameterError(
                f"{name} {target} exists and is not a folder, expected a folder to write into"
            )
        _probe(target, target, name)
    else:
        _probe(_nearest_existing(target.parent), target, name)
    return target


def _inside(inner: Path, outer: Path) -> bool:
    return inner == outer or inner.is_relative_to(outer)


def check_outputs(
    outputs: Sequence[Output],
    *,
    force: bool = False,
    inputs: Sequence[tuple[str, Path]] = (),
) -> None:
    """:func:`check_output` for each of several outputs, and how they relate.

    Args:
        outputs: what will be written.
        force: existing outputs may be replaced.
        inputs: (label, path) of what will be read (``("--arm", Path("arm.toml"))``);
            those that do not exist are not compared.

    Raises:
        InvalidParameterError: an output is, or (a folder) contains, an input; two outputs
            name the same path, or one lies below another's path; or any refusal of
            :func:`check_output`.
        OutputExistsError: as :func:`check_output`.
    """
    real = [_resolved(o.path) for o in outputs]
    for output, out_path in zip(outputs, real, strict=True):
        for label, path in inputs:
            if not os.path.lexists(path):
                continue
            in_path = _resolved(path)
            if in_path == out_path or (output.kind == "folder" and _inside(in_path, out_path)):
                verb = "is" if in_path == out_path else "contains"
                raise InvalidParameterError(
                    f"{output.label} {output.path} {verb} the input {label} {path}; writing "
                    "the output there would lose it: write the output elsewhere"
                )
    for (a, real_a), (b, real_b) in itertools.combinations(zip(outputs, real, strict=True), 2):
        if real_a == real_b:
            raise InvalidParameterError(
                f"{a.label} and {b.label} both name {a.path}: give each output its own path"
            )
        for (outer, real_outer), (inner, real_inner) in (
            ((a, real_a), (b, real_b)),
            ((b, real_b), (a, real_a)),
        ):
            if _inside(real_inner, real_outer):
                raise InvalidParameterError(
                    f"{inner.label} {inner.path} is inside {outer.label} {outer.path}, which "
                    f"the command writes (a {outer.kind}): give it a path outside it"
                )
    for output in outputs:
        check_output(
            output.path, kind=output.kind, force=force, label=output.label, replace=output.replace
        )


def _not_writable(dest: Path, exc: OSError, label: str = "output") -> InvalidParameterError:
    reason = exc.strerror or str(exc)
    return InvalidParameterError(f"cannot write {label} {dest}: {reason}")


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
            it exists and is not a folder, or it is the working folder or above it.
    """
    target = Path(dest)
    _check_destination(target, "folder", force, "output folder")
    parent = _parent(target)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=parent))
    except OSError as exc:
        raise _not_writable(target, exc) from exc
    try:
        yield tmp
        tmp.chmod(_umask_mode(0o777))
        if target.exists():
            _check_destination(target, "folder", force, "output folder")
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
        InvalidParameterError: ``dest`` cannot be written, or it exists and is not a
            regular file (a folder, a device).
    """
    target = Path(dest)
    _check_destination(target, "file", force, "output file")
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
