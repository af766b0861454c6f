"""A controller of your own in plain Python: the four members of the Controller protocol.

It flies against the same compiled plant, sensors and disturbances as the shipped kinds; the
simulator calls ``update`` once per control period. This one holds attitude and altitude with PD
loops on the measured errors and turns the efforts into rotor speeds and tilt with the package's
mixer (``tricopter.control.channels.ChannelMixer``), using only its nominal model.

    python docs/examples/python_controller.py
"""

from __future__ import annotations

import numpy as np

from tricopter.allocation import MixerModel
from tricopter.control.channels import ChannelMixer, channel_errors
from tricopter.params import VehicleParams


class AttitudePD:
    """PD on roll, pitch, yaw and altitude errors, through the mixer."""

    signal_names = ("effort_roll_Nm", "effort_pitch_Nm", "effort_yaw_Nm", "effort_alt_N")

    def __init__(self, model: VehicleParams, rate_hz: float, wn_radps: float = 12.0, zeta: float = 0.9):
        self.rate_hz = rate_hz
        self.mixer = ChannelMixer(model, MixerModel.from_vehicle(model))
        # accelerations to efforts with the nominal inertia and mass
        self.scale = np.array([*np.diag(model.J), model.mass_kg])
        self.kp, self.kd = wn_radps**2, 2.0 * zeta * wn_radps
        self._effort = np.zeros(4)

    def reset(self, rng: np.random.Generator) -> None:
        self._effort[:] = 0.0

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        e = channel_errors(y, ref)
        self._effort = self.scale * (self.kp * e.error + self.kd * e.error_rate + e.ref_acc)
        command, _, _ = self.mixer.command(self._effort, y)
        return command

    def signals(self) -> np.ndarray:
        return self._effort.copy()


if __name__ == "__main__":
    from pathlib import Path

    from tricopter.sim import load_scenario, run_scenario

    scenario = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "hover_pid.toml")
    controller = AttitudePD(scenario.controller_model, scenario.sim.control_rate_hz)
    result = run_scenario(scenario, controller=controller)
    print(result.termination, result.metrics["tracking"])
