"""The compiled path (numba): the same physics, sensors, disturbances and controllers on the same
flat layouts as the readable code, fused into one simulation kernel (:mod:`.sim`), with single
runs (:func:`simulate_fast`, ``backend = "numba"``) and batches (:func:`simulate_batch`).

Compiled code is cached on disk so a second process starts fast. Numba's own cache checks only
the source file of each function, not the files of the functions it calls, so a changed callee
could silently run stale code; the cache directory is therefore keyed by a hash of every source
file of the package and the numba version: ``$TRICOPTER_CACHE_DIR`` (or ``$NUMBA_CACHE_DIR``, or
``~/.cache/tricopter``) ``/numba-<hash>``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _configure_cache() -> str:
    import numba
    from numba.core import config

    pkg = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256(numba.__version__.encode())
    for f in sorted(pkg.rglob("*.py")):
        digest.update(str(f.relative_to(pkg)).encode())
        digest.update(f.read_bytes())
    leaf = f"numba-{digest.hexdigest()[:16]}"
    current = os.environ.get("NUMBA_CACHE_DIR", "")
    if Path(current).name == leaf:
        path = current  # a child process of one that set it up
    else:
        base = os.environ.get("TRICOPTER_CACHE_DIR") or current or str(Path.home() / ".cache" / "tricopter")
        path = str(Path(base) / leaf)
        try:
            Path(path).mkdir(parents=True, exist_ok=True)
            probe = Path(path) / f".probe-{os.getpid()}"
            probe.touch()
            probe.unlink()
        except OSError:  # no writable home (some CI runners): a per-user temporary directory
            import tempfile

            path = str(Path(tempfile.gettempdir()) / f"tricopter-{os.getuid()}" / leaf)
    config.CACHE_DIR = path
    os.environ["NUMBA_CACHE_DIR"] = path  # numba re-reads its configuration from the environment
    return path


CACHE_DIR = _configure_cache()

from .batch import BatchResult, Uncertain, apply_factors, sample_runs, simulate_batch  # noqa: E402
from .online_metrics import MetricSpec, metrics_from_result  # noqa: E402
from .params import PARAM_NAMES, PARAM_SIZE, pack_vehicle  # noqa: E402
from .plant import derivatives_fast, rk4_step_fast  # noqa: E402
from .run import simulate_fast  # noqa: E402

__all__ = [
    "CACHE_DIR",
    "PARAM_NAMES",
    "PARAM_SIZE",
    "BatchResult",
    "MetricSpec",
    "Uncertain",
    "apply_factors",
    "derivatives_fast",
    "metrics_from_result",
    "pack_vehicle",
    "rk4_step_fast",
    "sample_runs",
    "simulate_batch",
    "simulate_fast",
]
