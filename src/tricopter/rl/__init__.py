"""Gymnasium environments on the compiled plant (the optional extra ``tricopter[rl]``).

* :mod:`tricopter.rl.kernels`: the compiled agent step of N vehicles (action modes, observation,
  reward), no Gymnasium;
* :mod:`tricopter.rl.core`: :class:`~tricopter.rl.core.VehicleBatch`, N vehicles of a scenario
  with their resets and domain randomisation, stepped on all cores;
* :mod:`tricopter.rl.hover`: ``tricopter/Hover-v0`` and ``tricopter/Track-v0``
  (:class:`~tricopter.rl.hover.HoverEnv`, :class:`~tricopter.rl.hover.TrackEnv`);
* :mod:`tricopter.rl.vector`: the ``gymnasium.vector.VectorEnv`` of N of them;
* :mod:`tricopter.rl.sb3`: Stable-Baselines3's ``VecEnv`` (needs ``tricopter[sb3]``);
* :mod:`tricopter.rl.checks`: what they all refuse (the Gymnasium API's arguments), checked in one
  place;
* :mod:`tricopter.rl.registration`: registered with Gymnasium as soon as both ``tricopter`` and
  ``gymnasium`` are imported, in either order, without importing Gymnasium for those who do not
  use it; :mod:`tricopter.rl.render`: the ``rgb_array`` picture.
"""

__all__: list[str] = []
