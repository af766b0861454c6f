"""ArduPilot software-in-the-loop: a real autopilot flies the truth plant over ArduPilot's JSON
physics interface (``docs/sitl.md``).

- :mod:`tricopter.sitl.protocol`: the frames in and the replies out;
- :mod:`tricopter.sitl.pwm`: PWM to the plant's commands (the ``[sitl]`` table itself is read with the
  scenario, :mod:`tricopter.sim.sitl_table`);
- :mod:`tricopter.sitl.bridge`: the lockstep server;
- :mod:`tricopter.sitl.params`: the ArduPilot parameters that match a vehicle;
- :mod:`tricopter.sitl.serve`: ``tricopter sitl``: a scenario served, its flight saved.
"""

__all__: list[str] = []
