"""Output directories: checked before the work starts, written atomically, never lost.

:func:`check_output_dir` tells, without creating anything, whether results can be written to a
directory (it exists and takes a file, or can be created); commands call it before flying, so a
bad ``--out`` costs nothing. If writing still fails afterwards (the disk filled, permissions
changed), :func:`save_with_fallback` writes the finished results to a new temporary directory and
says where, so a run that took an hour is not thrown away.

Temporary files: every file is written beside its final name as
``.<name>.~<pid>.<random>.tmp[<suffix>]`` (:func:`temporary_beside`) and renamed into place.
Its writer holds an ``flock`` on it for as long as it writes, which the kernel drops when the
writer dies in any way; :func:`remove_dead_temporaries` removes the temporary files that no
writer holds any more (a writer killed with SIGKILL, a power cut) and leaves those of a live
writer alone, so the next run of a command cleans up after a killed one without harming one
that runs beside it. Where the file system has no locks, the pid in the name decides (a
temporary of a pid that does not run on this machine is dead).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from .errors import OutputError, ValidationIssue

__all__ = [
    "check_output_dir",
    "jsonable",
    "remove_dead_temporaries",
    "save_with_fallback",
    "temporary_beside",
    "write_bytes_atomic",
    "write_text_atomic",
]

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
        with temporary_beside(directory / "tricopter-probe"):
            pass
    except OSError as exc:
        return _reason(exc)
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

    The temporary files a dead writer left in ``out`` are removed first
    (:func:`remove_dead_temporaries`).

    Returns
    -------
    directory : Path
        Where the results are.
    value
        What ``write`` returned.
    problem : str or None
        Why ``out`` could not be used (None when it was).
    """
    remove_dead_temporaries(out)  # what a killed writer left in it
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
    with temporary_beside(path) as (tmp, fd):
        with os.fdopen(os.dup(fd), "wb") as f:  # a duplicate: closing it keeps the lock
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)


_TEMPORARY = re.compile(r"^\..+\.~(?P<pid>[0-9]+)\.[a-z0-9_]{8}\.tmp(\.[A-Za-z0-9]+)?$")
"""A name :func:`temporary_beside` gives."""
_OLDER_TEMPORARY = re.compile(r"^\..+(\.[a-z0-9_]{8}\.tmp|\.(rrd|gif|mp4)\.tmp\.(rrd|gif|mp4))$")
"""The names earlier versions gave (``write_bytes_atomic``'s and the replay's), never locked."""


@contextlib.contextmanager
def temporary_beside(path: str | os.PathLike, suffix: str = "") -> Iterator[tuple[Path, int]]:
    """A new, empty file beside ``path`` to write it through, held for the life of the context.

    Parameters
    ----------
    path : str or path
        The file that will be written (its directory must exist).
    suffix : str
        Added after ``.tmp`` (``".gif"``: writers that choose the format by the name).

    Yields
    ------
    tmp : Path
        ``.<name>.~<pid>.<random>.tmp<suffix>`` in the directory of ``path``, mode ``0666`` less
        the umask; rename it to ``path`` when it is complete.
    fd : int
        An open descriptor of it that holds its ``flock`` (closed on exit; write through it or
        through a duplicate, never close it yourself).

    Raises
    ------
    OSError
        The directory does not take a new file.

    Notes
    -----
    The file is removed on exit unless it was renamed. While the context is open
    :func:`remove_dead_temporaries` leaves it alone, in this process and every other.
    """
    path = Path(path)
    for _ in range(100):
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.~{os.getpid()}.", suffix=f".tmp{suffix}", dir=path.parent)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # a cleaner holds it, about to remove it as a dead writer's
            os.close(fd)
            continue
        except OSError:  # a file system without locks: the pid in the name speaks for the writer
            pass
        if _same_file(name, fd):  # not removed by a cleaner in the instant before the lock
            break
        os.close(fd)
    else:
        raise OSError(errno.EEXIST, "cannot make a temporary file that stays", str(path.parent))
    tmp = Path(name)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp's 0600 would hide results from others
        yield tmp, fd
    finally:
        if _same_file(tmp, fd):
            tmp.unlink(missing_ok=True)
        os.close(fd)


def _same_file(path: str | Path, fd: int) -> bool:
    try:
        a, b = os.lstat(path), os.fstat(fd)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def remove_dead_temporaries(directory: str | os.PathLike, owned: bool = False) -> list[Path]:
    """Remove the temporary files in ``directory`` that no live writer holds; the paths removed.

    A temporary file is one named as :func:`temporary_beside` (or an earlier version) names them;
    with ``owned`` (a directory only tricopter writes in, such as a sweep's chunks), every file
    named ``*.tmp``. Each is removed only when no process holds its ``flock``; on a file system
    without locks, only when the pid in its name runs no more on this machine (a name without a
    pid is then kept). Symbolic links, directories and files that cannot be opened are kept.
    Nothing is raised: a directory that cannot be listed is left as it is.

    Parameters
    ----------
    directory : str or path
    owned : bool
        Whether every ``*.tmp`` file in ``directory`` is tricopter's.
    """
    try:
        names = sorted(os.listdir(directory))
    except OSError:
        return []
    removed = []
    for name in names:
        match = _TEMPORARY.match(name)
        if match is None and not (_OLDER_TEMPORARY.match(name) or (owned and name.endswith(".tmp"))):
            continue
        path = Path(directory) / name
        if _remove_if_dead(path, int(match["pid"]) if match else None):
            removed.append(path)
    return removed


def _remove_if_dead(path: Path, pid: int | None) -> bool:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:  # a symbolic link, gone already, not ours to read
        return False
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # its writer is alive and holds it
            return False
        except OSError:  # no locks here
            if pid is None or _running(pid):
                return False
        if not _same_file(path, fd):
            return False
        path.unlink(missing_ok=True)  # while holding its lock: no writer can have taken it
        return True
    finally:
        os.close(fd)


def _running(pid: int) -> bool:
    """Whether a process ``pid`` runs on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's
        return True
    except (OverflowError, ValueError):
        return False
    return True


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
