"""Linear hover models of Yang, Cui & Yu (2013), linearized from the nonlinear plant, and the channel plants.

Notes §2 (``docs/yang2013-notes.md``). :func:`virtual_input_model` linearizes the package's
nonlinear plant at the level hover of the ``yang2013`` vehicle and keeps the paper's 12 states and
four *virtual* inputs (thrust and body torques per arm). :func:`ten_state_model` is the same
model in the paper's 10-state layout, :func:`analytic_model` / :func:`analytic_ten_state_model`
are typed from notes §2 only so that the tests can compare the two, and :func:`channel_plants`
gives the diagonal transfer functions (``z/u1 = 0.1852/s²`` ...); :func:`channel_gains` their
gains ``b``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ...dynamics.linearize import EULER_STATE_NAMES, EulerLayout, linearize
from ...dynamics.plant import Mount
from ...errors import TricopterError
from ...params import VehicleParams
from .polynomials import _trim_poly

__all__ = [
    "CHANNELS",
    "HOVER_STATE_NAMES",
    "N_HOVER_STATES",
    "TEN_STATE_NAMES",
    "VIRTUAL_INPUT_NAMES",
    "Channel",
    "analytic_model",
    "analytic_ten_state_model",
    "channel_gains",
    "channel_plants",
    "ten_state_model",
    "virtual_input_model",
]

_L = EulerLayout
N_HOVER_STATES = _L.EULER_RATE.stop  # [p_W, euler, v_W, euler_rates]: the paper's 12 states
HOVER_STATE_NAMES: tuple[str, ...] = EULER_STATE_NAMES[:N_HOVER_STATES]
VIRTUAL_INPUT_NAMES: tuple[str, ...] = (
    "u1_thrust_N",
    "u2_roll_torque_per_arm_N",
    "u3_pitch_torque_per_arm_N",
    "u4_yaw_torque_per_arm_N",
)
_I_Z = _L.P_W.start + 2
_I_VZ = _L.V_W.start + 2
_EULER_IDX = tuple(range(_L.EULER.start, _L.EULER.stop))
_OUTPUT_IDX = (_I_Z, *_EULER_IDX)  # Y = (z, roll, pitch, yaw), paper eq. 13
# X10 = [v_W, euler_rates, z, euler]: the paper's eq. 14 layout; x and y feed nothing and are dropped
_TEN_STATE_IDX = (*range(_L.V_W.start, _L.V_W.stop), *range(_L.EULER_RATE.start, _L.EULER_RATE.stop), *_OUTPUT_IDX)
TEN_STATE_NAMES: tuple[str, ...] = tuple(HOVER_STATE_NAMES[i] for i in _TEN_STATE_IDX)
_WRENCH_INPUTS = ("dist_force_B_z_N", "dist_torque_B_x_Nm", "dist_torque_B_y_Nm", "dist_torque_B_z_Nm")
_CLEAN_REL = 1e-9  # central-difference noise in the Jacobian is ~1e-10 of its largest entry


@dataclass(frozen=True)
class Channel:
    """One decoupled channel of the hover model.

    Attributes
    ----------
    name : str
        Key in the results (``z``, ``zdot``, ``phi``, ``theta``, ``psi``).
    input_index : int
        Virtual input (0 = u1 ... 3 = u4).
    output_index : int
        Index of the measured state in the 12-state layout.
    order : int
        Number of integrators from input to output (2: position or angle, 1: velocity).
    label : str
        Plot label.
    """

    name: str
    input_index: int
    output_index: int
    order: int
    label: str


CHANNELS: dict[str, Channel] = {
    "z": Channel("z", 0, _I_Z, 2, "z/u1"),
    "zdot": Channel("zdot", 0, _I_VZ, 1, "ż/u1"),
    "phi": Channel("phi", 1, _EULER_IDX[0], 2, "φ/u2"),
    "theta": Channel("theta", 2, _EULER_IDX[1], 2, "θ/u3"),
    "psi": Channel("psi", 3, _EULER_IDX[2], 2, "ψ/u4"),
}


def _with_drag(params: VehicleParams, K: float | None) -> VehicleParams:
    """Level-hover version of ``params`` with the paper's isotropic linear drag ``K`` (N s/m).

    The quadratic drag ``c |v| v`` has zero slope at hover, but a central difference of step
    ``h`` sees ``c h`` (1e-7 here), so it is switched off: the Jacobian is then exact, not noisy.
    """
    changes: dict[str, Any] = {"effects.tail_side_force": False, "drag.quadratic_Ns2pm2": [0.0, 0.0, 0.0]}
    if K is not None:
        changes["drag.linear_Nspm"] = [float(K)] * 3
    return params.replace(**changes)


def _clean(M: np.ndarray) -> np.ndarray:
    """Zero the finite-difference noise (entries below ``1e-9`` of the largest one)."""
    M = np.array(M, dtype=float)
    scale = np.abs(M).max() if M.size else 0.0
    M[np.abs(M) < _CLEAN_REL * max(scale, 1.0)] = 0.0
    return M


def _selector(rows: Sequence[int], n: int) -> np.ndarray:
    C = np.zeros((len(rows), n))
    C[np.arange(len(rows)), list(rows)] = 1.0
    return C


def virtual_input_model(params: VehicleParams, K: float | None = None, mount: Mount = Mount.FREE) -> control.StateSpace:
    """The paper's 12-state hover model, linearized from the package's nonlinear plant.

    States ``X = [x, y, z, φ, θ, ψ, ẋ, ẏ, ż, φ̇, θ̇, ψ̇]`` (world position, Z-Y-X Euler angles, world
    velocity, Euler rates); inputs the virtual inputs of notes §2: ``u1`` = total thrust along
    ``B_z`` (N) and ``u2..u4`` = roll, pitch and yaw torque divided by the reference arm
    ``l = l2_lateral_m`` (N); outputs ``Y = (z, φ, θ, ψ)`` as in the paper's eq. 13.

    The model is :func:`~tricopter.dynamics.linearize.linearize` with disturbance inputs, at the
    level hover trim (the tail side force is switched off, otherwise the free hover trims at a
    small roll angle). Its disturbance force along ``B_z`` and its disturbance torques (times
    ``l``) are exactly the paper's thrust and torque inputs. They act on the rigid body directly,
    bypassing the rotors and the tail servo, so the actuator states (rotor speeds and tilt) are
    neither excited nor needed: they are dropped, and the 12 rigid-body states are exact.

    Parameters
    ----------
    params : VehicleParams
        The vehicle (``yang2013`` for the paper's numbers).
    K : float, optional
        The paper's linear drag coefficient (N s/m), set on all three body axes. ``None`` keeps the
        vehicle's own ``drag.linear_Nspm``.
    mount : Mount
        Passed to the trim and the linearization.

    Returns
    -------
    control.StateSpace
        12 states, 4 inputs, 4 outputs, ``D = 0``; finite-difference noise below ``1e-9`` of the
        largest entry is set to zero.
    """
    p = _with_drag(params, K)
    full = linearize(p, mount=mount, disturbance_inputs=True)
    arm = p.geometry.l2_lateral_m
    labels = list(full.input_labels)
    cols = [labels.index(name) for name in _WRENCH_INPUTS]
    scale = np.array([1.0, arm, arm, arm])
    hs = slice(0, N_HOVER_STATES)
    A = _clean(full.A[hs, hs])
    B = _clean(full.B[hs][:, cols] * scale)
    C = _selector(_OUTPUT_IDX, N_HOVER_STATES)
    return control.StateSpace(
        A,
        B,
        C,
        np.zeros((C.shape[0], B.shape[1])),
        states=list(HOVER_STATE_NAMES),
        inputs=list(VIRTUAL_INPUT_NAMES),
        outputs=[HOVER_STATE_NAMES[i] for i in _OUTPUT_IDX],
    )


def _to_ten_state(sys12: control.StateSpace) -> control.StateSpace:
    idx = list(_TEN_STATE_IDX)
    dropped = [i for i in range(N_HOVER_STATES) if i not in idx]
    if np.any(sys12.A[:, dropped]):
        raise TricopterError("x and y feed back into the dynamics; the 10-state reduction would not be exact")
    A = sys12.A[np.ix_(idx, idx)]
    B = sys12.B[idx]
    C = _selector(range(len(idx) - len(_OUTPUT_IDX), len(idx)), len(idx))  # C = [0 | I4]
    return control.StateSpace(
        A,
        B,
        C,
        np.zeros((C.shape[0], B.shape[1])),
        states=list(TEN_STATE_NAMES),
        inputs=list(VIRTUAL_INPUT_NAMES),
        outputs=[HOVER_STATE_NAMES[i] for i in _OUTPUT_IDX],
    )


def ten_state_model(params: VehicleParams, K: float | None = None, mount: Mount = Mount.FREE) -> control.StateSpace:
    """The hover model in the paper's 10-state layout ``X10 = [ẋ, ẏ, ż, φ̇, θ̇, ψ̇, z, φ, θ, ψ]``.

    A permutation and reduction of :func:`virtual_input_model`: ``x`` and ``y`` are dropped
    because no other state depends on them and ``C`` does not see them, so the transfer matrix is
    unchanged. ``C = [0 | I4]`` as in the paper's eq. 14 (with the integrator ones of ``A``
    restored, see notes §1).

    Parameters
    ----------
    params : VehicleParams
        The vehicle.
    K : float, optional
        Linear drag (N s/m); ``None`` keeps the vehicle's own.
    mount : Mount
        Passed to the linearization.

    Returns
    -------
    control.StateSpace
        10 states, 4 inputs, outputs ``(z, φ, θ, ψ)``.
    """
    return _to_ten_state(virtual_input_model(params, K, mount))


def analytic_model(m: float, l: float, Ix: float, Iy: float, Iz: float, g: float, K: float = 0.0) -> control.StateSpace:
    """The 12-state hover model typed from notes §2 (for the tests' comparison only).

    ``A``: identity block positions → rates, ``A(ẋ, θ) = g``, ``A(ẏ, φ) = −g``, ``−K/m`` on the
    three velocities; ``B(ż, u1) = 1/m``, ``B(φ̇, u2) = l/Ix``, ``B(θ̇, u3) = l/Iy``,
    ``B(ψ̇, u4) = l/Iz``; ``C`` picks ``(z, φ, θ, ψ)``.

    Parameters
    ----------
    m : float
        Mass (kg).
    l : float
        Reference arm of the torque inputs (m).
    Ix, Iy, Iz : float
        Principal moments of inertia (kg m²).
    g : float
        Gravity (m/s²).
    K : float
        Linear drag (N s/m).

    Returns
    -------
    control.StateSpace
    """
    n = 12
    A = np.zeros((n, n))
    A[0:6, 6:12] = np.eye(6)
    A[6, 4] = g
    A[7, 3] = -g
    A[6, 6] = A[7, 7] = A[8, 8] = -K / m
    B = np.zeros((n, 4))
    B[8, 0] = 1.0 / m
    B[9, 1] = l / Ix
    B[10, 2] = l / Iy
    B[11, 3] = l / Iz
    C = np.zeros((4, n))
    C[0, 2] = C[1, 3] = C[2, 4] = C[3, 5] = 1.0
    return control.StateSpace(A, B, C, np.zeros((4, 4)))


def analytic_ten_state_model(
    m: float, l: float, Ix: float, Iy: float, Iz: float, g: float, K: float = 0.0
) -> control.StateSpace:
    """The paper's eq. 14 with its typos fixed (notes §1), typed for the tests' comparison only.

    ``X10 = [ẋ, ẏ, ż, φ̇, θ̇, ψ̇, z, φ, θ, ψ]``: the integrator ones at (7,3), (8,4), (9,5), (10,6)
    (1-based) restored, ``ẍ = gθ``, ``ÿ = −gφ`` and the drag ``−K/m`` in ``A``; only ``ż`` gets
    ``u1/m`` in ``B``; ``C = [0 | I4]``.

    Parameters
    ----------
    m : float
        Mass (kg).
    l : float
        Reference arm (m).
    Ix, Iy, Iz : float
        Principal moments of inertia (kg m²).
    g : float
        Gravity (m/s²).
    K : float
        Linear drag (N s/m).

    Returns
    -------
    control.StateSpace
    """
    A = np.zeros((10, 10))
    A[6, 2] = A[7, 3] = A[8, 4] = A[9, 5] = 1.0
    A[0, 8] = g
    A[1, 7] = -g
    A[0, 0] = A[1, 1] = A[2, 2] = -K / m
    B = np.zeros((10, 4))
    B[2, 0] = 1.0 / m
    B[3, 1] = l / Ix
    B[4, 2] = l / Iy
    B[5, 3] = l / Iz
    C = np.hstack([np.zeros((4, 6)), np.eye(4)])
    return control.StateSpace(A, B, C, np.zeros((4, 4)))


def _siso_tf(num: np.ndarray, den: np.ndarray) -> control.TransferFunction:
    num, den = _trim_poly(num), _trim_poly(den)
    return control.tf(num / den[0], den / den[0])


def channel_plants(params: VehicleParams, K: float | None = None) -> dict[str, control.TransferFunction]:
    """The diagonal transfer functions of the hover model, from the linearized model.

    Each channel is the SISO path of :func:`virtual_input_model` (``ż`` read from the state),
    reduced with ``control.minreal``. For the ``yang2013`` preset: ``z/u1 = 0.1852/s²``,
    ``ż/u1 = 0.1852/s``, ``φ/u2 = θ/u3 = 1.087/s²``, ``ψ/u4 = 1.282/s²``; with drag ``K``,
    ``z/u1 = 1/(s (m s + K))`` and ``ż/u1 = 1/(m s + K)``.

    Parameters
    ----------
    params : VehicleParams
        The vehicle.
    K : float, optional
        Linear drag (N s/m); ``None`` keeps the vehicle's own (zero in the preset).

    Returns
    -------
    dict of str to control.TransferFunction
        Keyed by :data:`CHANNELS`; monic denominators.
    """
    sys = virtual_input_model(params, K)
    out: dict[str, control.TransferFunction] = {}
    for name, ch in CHANNELS.items():
        siso = control.StateSpace(
            sys.A, sys.B[:, [ch.input_index]], _selector([ch.output_index], N_HOVER_STATES), np.zeros((1, 1))
        )
        reduced = control.minreal(siso, verbose=False)
        tf = control.tf(reduced)
        out[name] = _siso_tf(tf.num[0][0], tf.den[0][0])
    return out


def channel_gains(params: VehicleParams) -> dict[str, float]:
    """The high-frequency gains ``b`` of the pure-integrator channels ``b/s`` and ``b/s²`` (K = 0).

    Parameters
    ----------
    params : VehicleParams
        The vehicle.

    Returns
    -------
    dict of str to float
        ``b`` per channel (``1/m`` for ``z`` and ``zdot``, ``l/I`` for the angles).

    Raises
    ------
    TricopterError
        If a channel is not a pure chain of integrators.
    """
    gains = {}
    for name, tf in channel_plants(params, K=0.0).items():
        num, den = tf.num[0][0], tf.den[0][0]
        order = CHANNELS[name].order
        if len(num) != 1 or len(den) != order + 1 or np.any(den[1:] != 0.0):
            raise TricopterError(f"channel {name} is not b/s^{order}: num {num}, den {den}")
        gains[name] = float(num[0] / den[0])
    return gains
