"""Deferred imports of heavy modules (python-control takes about a second to import).

A run of a scenario that never designs a controller or linearises a model should not pay for
importing them, so that a fresh process (a batch worker, ``tricopter run``) starts fast. The proxy
imports the module on its first attribute access, under a lock (importlib's own LazyLoader is not
thread-safe on Python 3.11: CPython gh-114763), and is never put in ``sys.modules``, so a plain
``import`` elsewhere is unaffected.
"""

from __future__ import annotations

import importlib
import importlib.util
import threading
from types import ModuleType
from typing import Any

__all__ = ["LazyModule", "lazy_import"]


class LazyModule:
    """Stands for module ``name`` and imports it when an attribute is first asked for."""

    def __init__(self, name: str):
        self._name = name
        self._module: ModuleType | None = None
        self._lock = threading.Lock()

    def _load(self) -> ModuleType:
        with self._lock:
            if self._module is None:
                self._module = importlib.import_module(self._name)
        return self._module

    def __getattr__(self, attr: str) -> Any:
        module = self._module if self._module is not None else self._load()
        return getattr(module, attr)

    def __repr__(self) -> str:
        state = "loaded" if self._module is not None else "not loaded yet"
        return f"<lazy module {self._name!r} ({state})>"


def lazy_import(name: str) -> LazyModule:
    """A :class:`LazyModule` for ``name`` (checked to exist now, imported on first use)."""
    if importlib.util.find_spec(name) is None:
        raise ModuleNotFoundError(f"No module named {name!r}")
    return LazyModule(name)
