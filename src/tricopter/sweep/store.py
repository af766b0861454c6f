"""A sweep's directory on disk: finished chunks, their checks, the plan of what is left, the lock.

Every chunk of runs is written at once, atomically, to ``DIR/chunks/<controller>/<start>-<stop>.parquet``
with the sweep's fingerprint, controller and run range in the Parquet metadata. On every start
each finished chunk is checked against its plan (readable, the same sweep, exactly its runs with
the factors and seeds that ``(seed, run)`` gives); a chunk that fails is moved aside as
``*.damaged``, said so, and its runs are flown again, and the temporary files of a killed sweep
are removed (:func:`remove_stale_temporaries`). One process at a time works in a directory:
:func:`sweep_lock` takes an exclusive lock that the kernel releases when its holder dies, so a
lock left by a killed sweep never blocks the next one.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..errors import OutputError, ScenarioError, ValidationIssue
from ..outputs import remove_dead_temporaries, write_bytes_atomic, write_text_atomic
from ..sim.batch import sample_runs
from ..sim.online_metrics import metric_columns

__all__ = [
    "MANIFEST",
    "Chunk",
    "check_layout",
    "check_manifest",
    "finished_chunks",
    "plan",
    "read_chunk",
    "remove_stale_temporaries",
    "sweep_lock",
    "write_chunk",
]

MANIFEST = "sweep.json"
LOCK_FILE = ".lock"
CHUNKS = "chunks"
DAMAGED = ".damaged"
_META_KEY = b"tricopter.sweep.chunk"

Notify = Callable[[str], None]


@dataclass(frozen=True)
class Chunk:
    """Runs ``start <= run < stop`` of one controller: the unit that is flown and saved."""

    controller: str
    start: int
    stop: int

    @property
    def n_runs(self) -> int:
        return self.stop - self.start

    def path(self, out: Path) -> Path:
        return out / CHUNKS / self.controller / f"{self.start:08d}-{self.stop:08d}.parquet"


def write_chunk(out: Path, chunk: Chunk, rows: pd.DataFrame, fingerprint: str) -> Path:
    """Save a finished chunk atomically, its plan (fingerprint, controller, runs) in the metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(rows, preserve_index=False)
    meta = {"fingerprint": fingerprint, "controller": chunk.controller, "start": chunk.start, "stop": chunk.stop}
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), _META_KEY: json.dumps(meta).encode()})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    path = chunk.path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(path, sink.getvalue().to_pybytes())
    return path


def read_chunk(path: Path, chunk: Chunk, spec, fingerprint: str) -> tuple[pd.DataFrame | None, str | None]:
    """The rows of a finished chunk file, or ``(None, why it is not the chunk its plan says)``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, ValueError, pa.ArrowException) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return None, f"not a readable Parquet file ({first})"
    raw = (table.schema.metadata or {}).get(_META_KEY)
    try:
        meta = json.loads(raw) if raw is not None else None
    except ValueError:
        meta = None
    if not isinstance(meta, dict):
        return None, "has no sweep metadata (not written by this version of tricopter)"
    if meta.get("fingerprint") != fingerprint:
        return None, f"belongs to another sweep (fingerprint {meta.get('fingerprint')}, this one {fingerprint})"
    if (meta.get("controller"), meta.get("start"), meta.get("stop")) != (chunk.controller, chunk.start, chunk.stop):
        said = f"{meta.get('controller')} runs {meta.get('start')}..{meta.get('stop')}"
        return None, f"holds {said}, not what its name says"
    rows = table.to_pandas()
    needed = ["controller", "run", "seed", "termination", "t_end_s", "error", *metric_columns(spec.metrics)]
    needed += [f"f_{u.name}" for u in spec.uncertain]
    missing = [c for c in needed if c not in rows.columns]
    if missing:
        return None, f"lacks the columns {missing[:5]}"
    expected = list(range(chunk.start, chunk.stop))
    if rows["run"].tolist() != expected:
        return None, f"holds {len(rows)} of its {chunk.n_runs} runs (or others)"
    if not (rows["controller"] == chunk.controller).all():
        return None, f"holds rows of another controller than {chunk.controller}"
    plan_rows = sample_runs(spec.uncertain, spec.seed, expected)
    for col in plan_rows.columns:
        if rows[col].tolist() != plan_rows[col].tolist():
            return None, f"its {col} column differs from the sweep's plan"
    return rows, None


def _parse_name(path: Path, controller: str) -> Chunk | None:
    try:
        a, b = (int(v) for v in path.stem.split("-"))
    except ValueError:
        return None
    return Chunk(controller, a, b) if 0 <= a < b else None


def _move_aside(path: Path) -> Path:
    target = path.with_name(path.name + DAMAGED)
    os.replace(path, target)
    return target


def finished_chunks(out: Path, spec, fingerprint: str, notify: Notify) -> dict[str, list[Chunk]]:
    """The finished, checked chunks of every controller of ``spec``, sorted by run.

    A chunk file that is damaged (truncated, emptied, rows lost), from another sweep, misnamed or
    overlapping another is moved aside as ``*.damaged`` and reported through ``notify``; its runs
    are then planned again."""
    found: dict[str, list[Chunk]] = {}
    for kind in spec.controllers:
        kept: list[Chunk] = []
        for path in sorted((out / CHUNKS / kind).glob("*.parquet")):
            chunk = _parse_name(path, kind)
            why = None
            if chunk is None:
                why = "its name is not <start>-<stop>.parquet"
            elif kept and chunk.start < kept[-1].stop:
                why = f"overlaps the chunk of runs {kept[-1].start}..{kept[-1].stop - 1}"
            else:
                _, why = read_chunk(path, chunk, spec, fingerprint)
            if why is None:
                kept.append(chunk)
            else:
                target = _move_aside(path)
                notify(f"chunk {path.relative_to(out)} {why}: moved it to {target.name}, flying its runs again")
        found[kind] = kept
    return found


def plan(finished: dict[str, list[Chunk]], spec) -> Iterator[Chunk]:
    """The chunks still to fly, lazily (memory does not grow with ``n_runs``): the gaps between the
    finished chunks of each controller, cut into ``chunk_size`` runs at most."""
    for kind in spec.controllers:
        pos = 0
        for c in [*finished.get(kind, []), Chunk(kind, spec.n_runs, sys.maxsize)]:
            end = min(c.start, spec.n_runs)
            for start in range(pos, end, spec.chunk_size):
                yield Chunk(kind, start, min(end, start + spec.chunk_size))
            pos = max(pos, c.stop)
            if pos >= spec.n_runs:
                break


def runs_saved(finished: dict[str, list[Chunk]], n_runs: int) -> int:
    """Runs below ``n_runs`` that the finished chunks hold."""
    return sum(max(0, min(c.stop, n_runs) - c.start) for chunks in finished.values() for c in chunks)


def remove_stale_temporaries(out: Path) -> list[Path]:
    """Delete the half-written temporary files a killed sweep left: in ``DIR`` and every
    ``DIR/chunks/<controller>`` (where every ``*.tmp`` file is the sweep's), each one that no live
    writer holds (:func:`tricopter.outputs.remove_dead_temporaries`: its ``flock``, or its pid
    where the file system has no locks). Directories and symbolic links of such names are not the
    sweep's and are left alone. Returns the paths removed."""
    removed = remove_dead_temporaries(out)
    chunks = out / CHUNKS
    if chunks.is_dir() and not chunks.is_symlink():
        for kind in sorted(chunks.iterdir()):
            if kind.is_dir() and not kind.is_symlink():
                removed += remove_dead_temporaries(kind, owned=True)
    return removed


def check_layout(out: Path, files: list[str], controllers: tuple[str, ...]) -> None:
    """Refuse, before anything is written, an output directory where a name the sweep writes is
    taken by something of another kind: a directory where it writes a file (``sweep.json``,
    ``runs.parquet``, the figures, ``.lock``), a file where it keeps its chunks, or a symbolic link
    for the lock.

    Raises
    ------
    OutputError
        Naming the path, what is there and what the sweep needs.
    """

    def refuse(path: Path, what: str, needed: str) -> OutputError:
        return OutputError(
            ValidationIssue(
                "--out", f"{path} is {what} where the sweep keeps {needed}; remove it or choose another directory"
            )
        )

    if not out.is_dir():
        return
    lock = out / LOCK_FILE
    if lock.is_symlink():
        raise refuse(lock, "a symbolic link", "its lock (a plain file)")
    for name in (LOCK_FILE, MANIFEST, *files):
        path = out / name
        if os.path.lexists(path) and not path.is_file():
            raise refuse(path, "a directory" if path.is_dir() else "not a regular file", "a file")
    for path in (out / CHUNKS, *(out / CHUNKS / kind for kind in controllers)):
        if os.path.lexists(path) and not path.is_dir():
            raise refuse(path, "a file", "a directory of chunks")


def check_manifest(out: Path, spec, fingerprint: str, restart: bool, notify: Notify) -> None:
    """Refuse a directory that holds another sweep (unless ``restart``); write ``sweep.json``."""
    from .._version import __version__

    manifest = out / MANIFEST
    if manifest.is_file() and not restart:
        try:
            old = json.loads(manifest.read_bytes().decode("utf-8"))
            if not isinstance(old, dict):
                raise ValueError("not a JSON object")
        except (ValueError, RecursionError):
            notify(f"{manifest} is damaged; writing it again (each chunk is checked on its own)")
            old = {"fingerprint": fingerprint}
        if old.get("fingerprint") != fingerprint:
            raise ScenarioError(
                [
                    ValidationIssue(
                        "--out",
                        f"{out} holds a different sweep ({old.get('source')}); "
                        "choose another directory or pass --restart to discard it",
                    )
                ]
            )
    if restart:
        for f in out.glob(f"{CHUNKS}/*/*.parquet*"):
            f.unlink()
    content = {"fingerprint": fingerprint, "source": spec.source, "version": __version__, "sweep": spec.table}
    write_text_atomic(manifest, json.dumps(content, indent=2, default=str) + "\n")


def _describe(holder: dict) -> str:
    started = holder.get("started")
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started)) if isinstance(started, (int, float)) else "?"
    return f"pid {holder.get('pid')} on {holder.get('host')}, since {when}: {holder.get('command')}"


@contextlib.contextmanager
def sweep_lock(out: Path, notify: Notify, what: str = "sweep") -> Iterator[None]:
    """Hold ``DIR/.lock`` exclusively for the life of the context (``what``: the work, for messages).

    The lock is an ``flock``: the kernel drops it when the holding process ends in any way, so a
    killed sweep never leaves a lock that blocks the next. A second process is refused with the
    holder's pid, host, start time and command line.

    Raises
    ------
    OutputError
        When another process holds the lock.
    """
    import fcntl

    path = out / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            raise OutputError(
                ValidationIssue(
                    "--out",
                    f"{out} is in use by another {what} ({_describe(holder)}); "
                    "wait for it to finish or choose another directory",
                )
            ) from None
        except OSError as exc:  # a file system without locks: go on, but say so
            notify(f"cannot lock {path} ({exc.strerror}); make sure no other {what} writes to {out}")
        previous = _read_holder(fd)
        if previous:
            notify(f"{out} was left by a {what} that stopped without finishing ({_describe(previous)}); resuming it")
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time(), "command": " ".join(sys.argv)}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        try:
            yield
        finally:
            os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # closing releases the flock


def _read_holder(fd: int) -> dict:
    try:
        data = os.pread(fd, 4096, 0)
        holder = json.loads(data) if data else {}
    except (OSError, ValueError):
        holder = {"pid": "?", "host": "?", "command": "unknown"}
    return holder if isinstance(holder, dict) else {}
