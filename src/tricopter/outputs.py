"""Output directories: checked before the work starts, written atomically, never lost.

:func:`check_output_dir` tells, without creating anything, whether results can be written to a
directory (it exists and takes a file, or can be created); commands call it before flying, so a
bad ``--out`` costs nothing. If writing still fails afterwards (the disk filled, permissions
changed), :func:`save_with_fallback` writes the finished results to a new temporary directory and
says where, so a run that took an hour is not thrown away.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from .errors import OutputError, ValidationIssue

__all__ = ["check_output_dir", "jsonable", "save_with_fallback", "write_bytes_atomic", "write_text_atomic"]

T = TypeVar("T")


def _reason(exc: OSError) -> str:
    if exc.errno in (errno.EACCES, errno.EPERM):
        return "permission denied"
    if exc.errno == errno.EROFS:
        return "read-only file system"
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    return exc.strerror or str(exc)


def _probe(directory: Path) -> str | None:
    """Why a new file cannot be made in the existing directory ``directory`` (None if it can)."""
    try:
        fd, name = tempfile.mkstemp(prefix=".tricopter-probe-", dir=directory)
    except OSError as exc:
        return _reason(exc)
    os.close(fd)
    os.unlink(name)
    return None


def check_output_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """The directory ``path`` if results can be written there; creates nothing.

    Parameters
    ----------
    path : str or path
        The directory asked for (it may not exist yet).
    option : str
        How the user named it, for the message (``--out``).

    Raises
    ------
    OutputError
        Naming ``option``, the path and the reason: empty, an existing file, a file where a parent
        directory must be, no permission, a read-only file system.
    """
    text = os.fspath(path)
    if not text.strip():
        raise OutputError(ValidationIssue(option, f"must name a directory, got {text!r}"))
    if "\x00" in text:
        raise OutputError(ValidationIssue(option, f"must be a usable path, got {text!r} (it holds a NUL character)"))
    try:
        return _check_output_dir(Path(text), text, option)
    except OSError as exc:  # a name too long, a symlink loop, an I/O error while looking
        raise OutputError(ValidationIssue(option, f"cannot use {text}: {_reason(exc)}")) from None


def _check_output_dir(p: Path, text: str, option: str) -> Path:
    if p.exists() and not p.is_dir():
        raise OutputError(ValidationIssue(option, f"{text} is an existing file, not a directory"))
    if p.is_dir():
        why = _probe(p)
        if why:
            raise OutputError(ValidationIssue(option, f"cannot write in {text}: {why}"))
        return p
    parent = p.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(ValidationIssue(option, f"cannot create {text}: {parent} is a file, not a directory"))
    why = _probe(parent)
    if why:
        raise OutputError(ValidationIssue(option, f"cannot create {text} in {parent}: {why}"))
    return p


def save_with_fallback(write: Callable[[Path], T], out: Path, label: str) -> tuple[Path, T, str | None]:
    """``write(out)``, or, if that fails with an OSError, ``write`` into a new temporary directory.

    Returns
    -------
    directory : Path
        Where the results are.
    value
        What ``write`` returned.
    problem : str or None
        Why ``out`` could not be used (None when it was).
    """
    try:
        return out, write(out), None
    except OSError as exc:
        problem = f"cannot write to {out}: {_reason(exc)}"
    fallback = Path(tempfile.mkdtemp(prefix=f"tricopter-{label}-"))
    return fallback, write(fallback), problem


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename: readers (and a resumed
    run after a crash) see the old file or the new one, never a part."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp's 0600 would hide results from others
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_text_atomic(path: Path, text: str) -> None:
    """:func:`write_bytes_atomic` of UTF-8 text."""
    write_bytes_atomic(path, text.encode("utf-8"))


def jsonable(value: Any) -> Any:
    """Turn numpy scalars/arrays and non-finite floats into JSON-safe values (NaN -> null)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if np.isfinite(f) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
