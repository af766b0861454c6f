"""Registering the environments with Gymnasium when it is imported, in whichever order.

``import tricopter`` must stay light (the command line starts with it), so Gymnasium is not
imported for it: :func:`install` registers at once if Gymnasium is already imported, and otherwise
puts a finder on ``sys.meta_path`` that registers right after Gymnasium's own import finishes.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys

__all__ = ["ENV_IDS", "VECTOR_ENTRY_POINTS", "install", "register_envs"]

ENV_IDS = {"tricopter/Hover-v0": "tricopter.rl.hover:HoverEnv", "tricopter/Track-v0": "tricopter.rl.hover:TrackEnv"}
VECTOR_ENTRY_POINTS = {
    "tricopter/Hover-v0": "tricopter.rl.vector:VectorHoverEnv",
    "tricopter/Track-v0": "tricopter.rl.vector:VectorTrackEnv",
}
"""What ``gymnasium.make_vec(id, num_envs, vectorization_mode="vector_entry_point")`` builds:
every sub-environment in one compiled call (the default ``"sync"`` / ``"async"`` modes wrap N
single environments instead)."""


def register_envs() -> None:
    """Register every environment (idempotent)."""
    import gymnasium

    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, vector_entry_point=VECTOR_ENTRY_POINTS[env_id])


class _AfterGymnasium(importlib.abc.MetaPathFinder):
    """Finds ``gymnasium`` once, and wraps its loader so that the registration follows it."""

    def find_spec(self, name, path, target=None):
        if name != "gymnasium":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def exec_then_register(module):
            exec_module(module)
            register_envs()

        spec.loader.exec_module = exec_then_register
        return spec


def install() -> None:
    """Register now if Gymnasium is imported, else as soon as it is (nothing without it)."""
    if "gymnasium" in sys.modules:
        register_envs()
    elif not any(isinstance(f, _AfterGymnasium) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterGymnasium())
