"""Flying a sweep: chunks of runs on this machine's cores or on a Dask cluster, resumable.

:func:`run_sweep` checks the output directory and reaches the scheduler before it writes anything,
takes the directory's lock, checks every finished chunk, then flies only what is missing, writing
each chunk atomically the moment it is done: an interrupted sweep (Ctrl-C, SIGTERM, SIGKILL, a
power cut) resumes where it stopped, with the same rows as an uninterrupted one. Run ``i``
depends only on ``(seed, i)``, so the rows do not depend on the chunking, the worker count or
the machine.
"""

from __future__ import annotations

import itertools
import json
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pandas as pd

from .._threads import usable_cores
from ..errors import Interrupted, OutputError, TricopterError, ValidationIssue
from ..outputs import check_output_dir, jsonable, write_text_atomic
from ..sim.batch import sample_runs, simulate_batch
from ..sim.progress import progress_bar
from ..sim.run import check_flyable
from .spec import SweepSpec
from .store import (
    Chunk,
    check_layout,
    check_manifest,
    finished_chunks,
    plan,
    remove_stale_temporaries,
    runs_saved,
    sweep_lock,
    write_chunk,
)
from .summary import collect_rows, summarize, summary_markdown, with_success

__all__ = ["RUNS_FILE", "SUMMARY_JSON", "SUMMARY_MD", "connect_scheduler", "run_chunk", "run_sweep"]

RUNS_FILE = "runs.parquet"
SUMMARY_JSON = "summary.json"
SUMMARY_MD = "summary.md"
CONNECT_TIMEOUT_S = 10.0


def run_chunk(scenario, uncertain, metrics, seed: int, start: int, stop: int, workers: int = 1) -> pd.DataFrame:
    """Rows of runs ``start .. stop - 1`` (the unit of work sent to a Dask worker)."""
    runs = sample_runs(uncertain, seed, range(start, stop))
    return simulate_batch(scenario, runs, metric_spec=metrics, workers=workers).rows


def _remote_chunk(scenario, uncertain, metrics, seed: int, start: int, stop: int) -> tuple[str, pd.DataFrame]:
    """:func:`run_chunk` on a Dask worker (one thread), with the worker's source hash."""
    from .._cache import CODE_HASH

    return CODE_HASH, run_chunk(scenario, uncertain, metrics, seed, start, stop, 1)


def connect_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S):
    """A ``distributed.Client`` of the Dask scheduler at ``address``, or a clear error at once.

    A TCP address is tried with a plain connection first, so that a refused connection or an
    unknown host fails in milliseconds instead of Dask's retrying until its timeout.

    Raises
    ------
    TricopterError
        Naming ``--scheduler``, the address and why it cannot be used.
    """
    from distributed import Client
    from distributed.comm import parse_address, parse_host_port

    def fail(why: str) -> TricopterError:
        return TricopterError(f"--scheduler {address}: {why}")

    try:
        scheme, location = parse_address(address, strict=True)
        if scheme in ("tcp", "tls"):
            host, port = parse_host_port(location)
    except ValueError as exc:
        raise fail(f"not an address like tcp://HOST:PORT ({exc})") from None
    if scheme not in ("tcp", "tls"):
        raise fail(f"the scheme must be tcp:// or tls:// (a Dask scheduler's address), got {scheme}://")
    if scheme in ("tcp", "tls"):
        if not 0 < port < 65536:
            raise fail(f"port must be in [1, 65535], got {port}")
        try:
            with socket.create_connection((host, port), timeout=timeout_s):
                pass
        except socket.gaierror:
            raise fail(f"unknown host {host!r}") from None
        except ConnectionRefusedError:
            raise fail("connection refused (no Dask scheduler listens there)") from None
        except TimeoutError:
            raise fail(f"no answer within {timeout_s:g} s") from None
        except OSError as exc:
            raise fail(f"cannot connect ({exc.strerror or exc})") from None
    try:
        return Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise fail(f"cannot reach the Dask scheduler ({exc})") from None


def _fly_local(spec: SweepSpec, todo: Iterator[Chunk], threads: int, saved: Callable[[Chunk, pd.DataFrame], None]):
    for chunk in todo:
        rows = run_chunk(
            spec.scenarios[chunk.controller], spec.uncertain, spec.metrics, spec.seed, chunk.start, chunk.stop, threads
        )
        saved(chunk, rows)


def _fly_dask(spec: SweepSpec, todo: Iterator[Chunk], client, saved: Callable[[Chunk, pd.DataFrame], None]):
    """Chunks on the cluster, a bounded number in flight (twice its threads) so that a sweep of
    millions of runs does not queue millions of tasks."""
    from distributed import as_completed

    from .._cache import CODE_HASH

    window = max(2, 2 * sum(client.nthreads().values()))
    chunk_of = {}

    def submit(chunk: Chunk):
        args = (spec.scenarios[chunk.controller], spec.uncertain, spec.metrics, spec.seed, chunk.start, chunk.stop)
        future = client.submit(_remote_chunk, *args, pure=False)
        chunk_of[future.key] = chunk
        return future

    running = as_completed([submit(c) for c in itertools.islice(todo, window)])
    for future in running:
        code, rows = future.result()
        if code != CODE_HASH:
            raise TricopterError(
                f"a Dask worker runs other tricopter code (source hash {code}, here {CODE_HASH}); "
                "install the same version on every worker"
            )
        saved(chunk_of.pop(future.key), rows)
        nxt = next(todo, None)
        if nxt is not None:
            running.add(submit(nxt))


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    restart: bool = False,
    show_progress: bool = True,
    max_chunks: int | None = None,
    notify: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run (or resume) a sweep; writes every output and returns the summary.

    Parameters
    ----------
    spec : SweepSpec
    out_dir : path
        Where the outputs and finished chunks go (created).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a Dask scheduler; chunks go to its workers (which need tricopter
        installed). Default: this machine, ``workers`` threads.
    workers : int, optional
        Cores on this machine, one simulation thread each (default: every core this process may
        use).
    restart : bool
        Discard finished chunks of an earlier run in ``out_dir``.
    show_progress : bool
        A progress bar (terminal) or 10 % lines.
    max_chunks : int, optional
        Stop after this many new chunks (for tests of resuming; the outputs are then partial).
    notify : callable, optional
        Told about what was found on disk (damaged chunks, a lock left by a killed sweep);
        default: printed to stderr.

    Raises
    ------
    OutputError
        ``out_dir`` cannot be written, or another process is running a sweep in it.
    ScenarioError
        ``out_dir`` holds a different sweep (and ``restart`` is false).
    TricopterError
        The scheduler cannot be reached (before anything is written).
    Interrupted
        Ctrl-C or SIGTERM: the finished chunks are kept; the same call resumes.
    """
    import sys

    notify = notify or (lambda text: print(f"note: {text}", file=sys.stderr))
    cores = usable_cores()
    if workers is not None and not (isinstance(workers, int) and 1 <= workers <= cores):
        raise TricopterError(
            f"--workers must be an integer in [1, {cores}] (the cores this process may use), got {workers}"
        )
    for scenario in spec.scenarios.values():
        check_flyable(scenario)  # a design that fails does so before anything is written
    out = check_output_dir(out_dir)
    from ..analysis.sweep_plots import figure_names

    check_layout(out, [RUNS_FILE, SUMMARY_JSON, SUMMARY_MD, *figure_names(spec.controllers)], spec.controllers)
    client = connect_scheduler(scheduler) if scheduler else None
    try:
        out.mkdir(parents=True, exist_ok=True)
        with sweep_lock(out, notify):
            return _run_locked(spec, out, client, workers or cores, restart, show_progress, max_chunks, notify)
    except OSError as exc:  # the disk filled, permissions changed: what is saved stays for a resume
        where = f" ({exc.filename})" if exc.filename else ""
        raise OutputError(
            ValidationIssue(
                "--out", f"cannot write in {out}{where}: {exc.strerror or exc}; the chunks saved so far are kept"
            )
        ) from None
    finally:
        if client is not None:
            client.close()


def _run_locked(spec, out, client, threads, restart, show_progress, max_chunks, notify) -> dict[str, Any]:
    fingerprint = spec.fingerprint()
    check_manifest(out, spec, fingerprint, restart, notify)
    left = remove_stale_temporaries(out)
    if left:
        names = ", ".join(str(p.relative_to(out)) for p in left[:3]) + (" ..." if len(left) > 3 else "")
        notify(f"removed {len(left)} temporary file(s) that a killed sweep left ({names})")
    finished = finished_chunks(out, spec, fingerprint, notify)
    total = spec.n_runs * len(spec.controllers)
    done = runs_saved(finished, spec.n_runs)
    report = progress_bar(total, f"sweep {Path(spec.source).stem}", "run") if show_progress else (lambda n: None)
    report(done)
    todo = plan(finished, spec)
    if max_chunks is not None:
        todo = itertools.islice(todo, max_chunks)
    t0 = time.perf_counter()

    def saved(chunk: Chunk, rows: pd.DataFrame) -> None:
        nonlocal done
        rows.insert(0, "controller", chunk.controller)
        write_chunk(out, chunk, rows, fingerprint)
        finished.setdefault(chunk.controller, []).append(chunk)
        done += chunk.n_runs
        report(done)

    try:
        if client is not None:
            _fly_dask(spec, todo, client, saved)
        else:
            _fly_local(spec, todo, threads, saved)
    except KeyboardInterrupt:
        raise Interrupted(
            f"interrupted: {done} of {total} runs saved in {out}; run the same command to resume"
        ) from None
    wall = time.perf_counter() - t0
    for chunks in finished.values():
        chunks.sort(key=lambda c: c.start)
    rows = with_success(collect_rows(out, spec, finished, fingerprint), spec)
    return _write_outputs(out, spec, rows, total, wall)


def _write_outputs(out: Path, spec: SweepSpec, rows: pd.DataFrame, total: int, wall: float) -> dict[str, Any]:
    import io

    from ..outputs import write_bytes_atomic

    buffer = io.BytesIO()
    rows.to_parquet(buffer, index=False)
    write_bytes_atomic(out / RUNS_FILE, buffer.getvalue())
    summary = summarize(rows, spec)
    summary["complete"] = len(rows) == total
    summary["runs_done"] = len(rows)
    summary["runs_total"] = int(total)
    summary["wall_s_this_session"] = round(wall, 3)
    summary = jsonable(summary)
    write_text_atomic(out / SUMMARY_JSON, json.dumps(summary, indent=2, allow_nan=False) + "\n")
    write_text_atomic(out / SUMMARY_MD, summary_markdown(summary, spec))
    if len(rows):
        from ..analysis.sweep_plots import save_sweep_figures

        save_sweep_figures(rows, spec, out)
    return summary
