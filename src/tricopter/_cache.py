"""The disk cache of compiled code, set up before any compiled function is defined.

Compiled code is cached on disk so a second process starts fast. Numba's own cache checks only
the source file of each function, not the files of the functions it calls, so a changed callee
could silently run stale code; the cache directory is therefore keyed by a hash of every source
file of the package and the numba version: ``$TRICOPTER_CACHE_DIR`` (or ``$NUMBA_CACHE_DIR``, or
``~/.cache/tricopter``) ``/numba-<hash>``; directories of other versions unused for 30 days are
removed. Without a writable home the cache goes to a private ``$TMPDIR/tricopter-<uid>``.
``tricopter/__init__.py`` imports this module first.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _numba_version() -> str:
    """numba's version without importing it (``import tricopter`` stays light)."""
    import sys
    from importlib.metadata import PackageNotFoundError, version

    if "numba" in sys.modules:
        return sys.modules["numba"].__version__
    try:
        return version("numba")
    except PackageNotFoundError:
        import numba

        return numba.__version__


def _source_hash() -> str:
    pkg = Path(__file__).resolve().parent
    digest = hashlib.sha256(_numba_version().encode())
    for f in sorted(pkg.rglob("*.py")):
        digest.update(str(f.relative_to(pkg)).encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()[:16]


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.touch()
        probe.unlink()
        return True
    except OSError:
        return False


def _private_temp_dir() -> Path:
    """``$TMPDIR/tricopter-<uid>``, created 0700 and required to be ours and private (the cache
    holds pickled code); a fresh ``mkdtemp`` otherwise."""
    import stat
    import tempfile

    path = Path(tempfile.gettempdir()) / f"tricopter-{os.getuid()}"
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.lstat()
        if stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & 0o077:
            return path
    except OSError:
        pass
    return Path(tempfile.mkdtemp(prefix="tricopter-"))


def _prune(base: Path, keep: str, max_age_days: float = 30.0) -> None:
    """Remove cache directories of other source versions unused for ``max_age_days``."""
    import shutil
    import time

    try:
        for d in base.glob("numba-*"):
            if d.name != keep and time.time() - d.stat().st_mtime > max_age_days * 86400.0:
                shutil.rmtree(d, ignore_errors=True)
    except OSError:
        pass


def _configure_cache(code_hash: str) -> str:
    import sys
    import warnings

    leaf = f"numba-{code_hash}"
    current = os.environ.get("NUMBA_CACHE_DIR", "")
    if Path(current).name == leaf:
        path = Path(current)  # a child process of one that set it up
    else:
        base = Path(os.environ.get("TRICOPTER_CACHE_DIR") or current or Path.home() / ".cache" / "tricopter")
        path = base / leaf
        if _writable(path):
            _prune(base, leaf)
        else:
            fallback = _private_temp_dir() / leaf
            warnings.warn(f"numba cache: {base} is not writable; using {fallback}", stacklevel=3)
            path = fallback
    os.environ["NUMBA_CACHE_DIR"] = str(path)  # read when numba is imported, and on its reloads
    if "numba" in sys.modules:  # imported before tricopter: tell its configuration too
        sys.modules["numba"].core.config.CACHE_DIR = str(path)
    return str(path)


CODE_HASH = _source_hash()
"""Hash of the package's source files and the numba version (keys the cache and sweep resumes)."""
CACHE_DIR = _configure_cache(CODE_HASH)

__all__ = ["CACHE_DIR", "CODE_HASH"]
