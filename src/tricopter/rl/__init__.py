"""Gymnasium environments on the compiled plant (the optional extra ``tricopter[rl]``).

``tricopter/Hover-v0`` (:class:`tricopter.rl.hover.HoverEnv`) is registered with Gymnasium as soon
as both ``tricopter`` and ``gymnasium`` are imported, in either order, without importing
Gymnasium for those who do not use it (:mod:`tricopter.rl.registration`).
"""

__all__: list[str] = []
