"""Reproduction of Yang, Cui & Yu (2013): hover model, PID study and the printed LQG compensators.

The reading followed here is ``docs/yang2013-notes.md`` (the shared notes): §2 for the model and
the transfer functions, §3 for the PID study and §4 for the LQG compensators and the
*inverted-gain hypothesis* (the authors' ``B`` matrix had ``m`` and ``I`` in the numerator).

Pieces, in the order of the issue:

1. **Linear models.** :func:`virtual_input_model` linearizes the package's nonlinear plant at the
   level hover of the ``yang2013`` vehicle and keeps the paper's 12 states and four *virtual*
   inputs (thrust and body torques per arm). :func:`ten_state_model` is the same model in the
   paper's 10-state layout, :func:`analytic_model` / :func:`analytic_ten_state_model` are typed
   from notes §2 only so that the tests can compare the two, and :func:`channel_plants` gives
   the diagonal transfer functions (``z/u1 = 0.1852/s²`` ...). :func:`linearize_report` feeds the
   ``tricopter linearize`` command.
2. **PID.** :func:`pid_study`: P(1), PI(1,1), PID(1,1,1) and a pole-placement PID tuned for 2 s
   (2 %) settling, each closed with unity feedback and measured with ``control.step_info``.
3. **LQG.** :func:`recover_lqg` inverts the printed compensators into LQR and Kalman gains and
   then into weights (:func:`gains_from_compensator`, :func:`weights_from_gains`), re-derives the
   compensators with ``control.lqr`` / ``control.lqe`` and shows (:func:`physical_inverse`) that on
   the physical gains ``l/I`` and ``1/m`` the attitude compensators need a negative weight.
   :func:`redesign_lqg` is a correct 2 s design on the physical plants.
4. :func:`run_reproduction` writes ``metrics.json``, ``metrics.md`` and the figures.

Every study runs on the paper's numbers (linear drag ``K = 0``); the drag only enters the linear
models of part 1.
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import control
import numpy as np
from numpy.polynomial import Polynomial
from scipy.optimize import least_squares, minimize

from ..dynamics.linearize import EULER_STATE_NAMES, EulerLayout, linearize
from ..dynamics.plant import Mount
from ..errors import TricopterError
from ..params import VehicleParams, load_vehicle

__all__ = [
    "CHANNELS",
    "LQG_LOOPS",
    "NOTES_LQG",
    "NOTES_PID",
    "PAPER",
    "PID_VARIANTS",
    "PRINTED_COMPENSATORS",
    "TEN_STATE_NAMES",
    "VIRTUAL_INPUT_NAMES",
    "Channel",
    "GainSolution",
    "LoopMetrics",
    "LoopStatus",
    "LqgChannel",
    "LqgDesign",
    "PidGains",
    "PidLoop",
    "Recovery",
    "ZpkForm",
    "analytic_model",
    "analytic_ten_state_model",
    "best_psd_fit",
    "channel_gains",
    "channel_plants",
    "compensator_errors",
    "format_linearize_report",
    "gains_from_compensator",
    "integrator_plant",
    "linearize_report",
    "loop_metrics",
    "lqg_compensator",
    "lqg_design",
    "lqg_study",
    "metrics_markdown",
    "one_dof_loop",
    "physical_inverse",
    "pid_controller",
    "pid_study",
    "recover_lqg",
    "redesign_lqg",
    "run_reproduction",
    "state_reference_loop",
    "step_and_impulse",
    "ten_state_model",
    "tuned_pid_gains",
    "virtual_input_model",
    "weights_from_gains",
]

# --- 1. linear models ----------------------------------------------------------------------------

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


def _trim_poly(c: np.ndarray, rel: float = 1e-9) -> np.ndarray:
    c = np.atleast_1d(np.asarray(c, dtype=float))
    tol = rel * max(np.abs(c).max(), 1e-300)
    c = np.where(np.abs(c) < tol, 0.0, c)
    nz = np.flatnonzero(c)
    return c[nz[0] :] if nz.size else np.zeros(1)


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


def _poly_str(c: Sequence[float], var: str = "s") -> str:
    terms = []
    n = len(c) - 1
    for i, a in enumerate(c):
        if a == 0.0:
            continue
        p = n - i
        mono = "" if p == 0 else (var if p == 1 else f"{var}^{p}")
        coeff = f"{abs(a):.4g}"
        if mono and coeff == "1":
            coeff = ""
        body = f"{coeff} {mono}".strip() if coeff and mono else (coeff or mono)
        sign = "-" if a < 0 else "+"
        terms.append((sign, body))
    if not terms:
        return "0"
    text = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, body in terms[1:]:
        text += f" {sign} {body}"
    return text


def _tf_str(tf: control.TransferFunction) -> str:
    num, den = _poly_str(tf.num[0][0]), _poly_str(tf.den[0][0])
    wrap = (lambda t: f"({t})") if (" " in den) else (lambda t: t)
    return f"{num}/{wrap(den)}"


def _ss_dict(sys: control.StateSpace) -> dict[str, Any]:
    return {
        "states": list(sys.state_labels),
        "inputs": list(sys.input_labels),
        "outputs": list(sys.output_labels),
        "A": sys.A.tolist(),
        "B": sys.B.tolist(),
        "C": sys.C.tolist(),
        "D": sys.D.tolist(),
    }


def linearize_report(params: VehicleParams, K: float | None = None) -> dict[str, Any]:
    """Data of ``tricopter linearize``: the 12- and 10-state hover models and the channel plants.

    Parameters
    ----------
    params : VehicleParams
        The vehicle.
    K : float, optional
        Linear drag (N s/m); ``None`` keeps the vehicle's own.

    Returns
    -------
    dict
        ``vehicle``, ``drag_K_Nspm``, ``model`` and ``ten_state`` (each with ``states``,
        ``inputs``, ``outputs``, ``A``, ``B``, ``C``, ``D`` as nested lists) and
        ``transfer_functions``: channel → ``{"input", "output", "num", "den", "text"}``.
    """
    p = _with_drag(params, K)
    sys = virtual_input_model(p)
    tfs = channel_plants(p)
    return {
        "vehicle": params.name,
        "drag_K_Nspm": list(p.drag.linear_Nspm),
        "model": _ss_dict(sys),
        "ten_state": _ss_dict(_to_ten_state(sys)),
        "transfer_functions": {
            name: {
                "input": VIRTUAL_INPUT_NAMES[CHANNELS[name].input_index],
                "output": HOVER_STATE_NAMES[CHANNELS[name].output_index],
                "num": tf.num[0][0].tolist(),
                "den": tf.den[0][0].tolist(),
                "text": _tf_str(tf),
            }
            for name, tf in tfs.items()
        },
    }


def _matrix_str(name: str, M: Sequence[Sequence[float]], rows: Sequence[str], cols: Sequence[str]) -> list[str]:
    width = 9
    lines = [f"{name} ({len(M)}x{len(M[0]) if M else 0}), columns: {', '.join(cols)}"]
    for r, row in zip(rows, M, strict=True):
        cells = "".join(f"{v:>{width}.4g}" if v != 0.0 else f"{'0':>{width}}" for v in row)
        lines.append(f"  {cells}   {r}")
    return lines


def format_linearize_report(report: dict[str, Any]) -> str:
    """Human-readable text of :func:`linearize_report`.

    Parameters
    ----------
    report : dict
        The output of :func:`linearize_report`.

    Returns
    -------
    str
    """
    lines = [
        f"Hover model of {report['vehicle']} (level hover, linear drag K = {report['drag_K_Nspm']} N s/m)",
        "",
    ]
    for key, title in (("model", "12-state model"), ("ten_state", "10-state model (paper eq. 14 layout)")):
        m = report[key]
        lines.append(f"{title}: states {', '.join(m['states'])}")
        lines.append(f"inputs {', '.join(m['inputs'])}; outputs {', '.join(m['outputs'])}")
        for mat, rows, cols in (
            ("A", m["states"], m["states"]),
            ("B", m["states"], m["inputs"]),
            ("C", m["outputs"], m["states"]),
            ("D", m["outputs"], m["inputs"]),
        ):
            lines += _matrix_str(mat, m[mat], rows, cols)
        lines.append("")
    lines.append("Transfer functions:")
    for name, tf in report["transfer_functions"].items():
        lines.append(f"  {CHANNELS[name].label:>6}  ({tf['output']} / {tf['input']}) = {tf['text']}")
    return "\n".join(lines)


# --- loop metrics -------------------------------------------------------------------------------


class LoopStatus(enum.StrEnum):
    """Stability of a closed loop from its poles."""

    STABLE = "stable"
    UNDAMPED = "undamped"  # poles on the imaginary axis, none to the right
    UNSTABLE = "unstable"


@dataclass(frozen=True)
class LoopMetrics:
    """Step and impulse metrics of a closed loop (``None`` where it is not asymptotically stable).

    Attributes
    ----------
    status : LoopStatus
    rise_s : float or None
        10-90 % rise time (s).
    overshoot_pct : float or None
        Percent overshoot of the step response.
    settling_s : float or None
        2 % settling time (s).
    peak : float or None
        Peak of the unit step response.
    impulse_peak_abs : float or None
        Largest absolute value of the impulse response.
    poles : tuple of complex
        Closed-loop poles.
    """

    status: LoopStatus
    rise_s: float | None
    overshoot_pct: float | None
    settling_s: float | None
    peak: float | None
    impulse_peak_abs: float | None
    poles: tuple[complex, ...] = field(repr=False)

    @property
    def stable(self) -> bool:
        """Asymptotically stable (all poles in the open left half plane)."""
        return self.status is LoopStatus.STABLE

    def to_dict(self) -> dict[str, Any]:
        """The ``metrics.json`` form: ``stable``, ``status`` and the four step metrics (and impulse)."""
        return {
            "stable": self.stable,
            "status": self.status.value,
            "rise_s": self.rise_s,
            "overshoot_pct": self.overshoot_pct,
            "settling_s": self.settling_s,
            "peak": self.peak,
            "impulse_peak_abs": self.impulse_peak_abs,
        }


def _status(poles: np.ndarray) -> LoopStatus:
    tol = 1e-8 * max(1.0, float(np.abs(poles).max()) if poles.size else 1.0)
    re = poles.real
    if np.any(re > tol):
        return LoopStatus.UNSTABLE
    if np.any(re >= -tol):
        return LoopStatus.UNDAMPED
    return LoopStatus.STABLE


def _time_grid(poles: np.ndarray, t_final_s: float | None = None) -> np.ndarray:
    """Grid for the metrics: ten slowest time constants long, 1 ms apart (at most 40001 points).

    ``control.forced_response`` steps in Python, so the grid is kept to what the metrics need.
    """
    if t_final_s is None:
        sigma = float(np.min(-poles.real)) if poles.size else 1.0
        t_final_s = float(np.clip(10.0 / sigma, 5.0, 2000.0))
    n = int(np.clip(round(t_final_s / 1e-3), 2001, 40001))
    return np.linspace(0.0, t_final_s, n)


def loop_metrics(sys: control.LTI, t_final_s: float | None = None) -> LoopMetrics:
    """Classify a closed loop by its poles and measure its unit step (2 % settling) and impulse.

    Parameters
    ----------
    sys : control.LTI
        SISO closed loop from the reference to the output.
    t_final_s : float, optional
        Simulation length; ten times the slowest time constant when omitted.

    Returns
    -------
    LoopMetrics
    """
    poles = np.asarray(control.poles(sys))
    status = _status(poles)
    if status is not LoopStatus.STABLE:
        return LoopMetrics(status, None, None, None, None, None, tuple(poles))
    t = _time_grid(poles, t_final_s)
    step, impulse = step_and_impulse(sys, t)
    info = control.step_info(step, timepts=t, final_output=float(control.dcgain(sys)), SettlingTimeThreshold=0.02)
    return LoopMetrics(
        status,
        float(info["RiseTime"]),
        float(info["Overshoot"]),
        float(info["SettlingTime"]),
        float(info["Peak"]),
        float(np.max(np.abs(impulse))),
        tuple(poles),
    )


def step_and_impulse(sys: control.LTI, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit step and impulse responses of a strictly proper SISO system from one simulation.

    With ``D = 0`` the impulse response ``C e^{At} B`` is the step response of the output
    ``C A x + C B u``, so both come from one ``control.step_response`` of the system with the
    outputs ``[C; C A]`` and feedthrough ``[0; C B]``.

    Parameters
    ----------
    sys : control.LTI
        SISO, strictly proper.
    t : numpy.ndarray, shape (n,)
        Time grid (s), starting at 0.

    Returns
    -------
    tuple of numpy.ndarray
        Step and impulse responses, each shape ``(n,)``.
    """
    ss = control.ss(sys)
    if np.any(ss.D):
        raise ValueError("step_and_impulse needs a strictly proper system (D = 0)")
    aug = control.StateSpace(ss.A, ss.B, np.vstack([ss.C, ss.C @ ss.A]), np.vstack([ss.D, ss.C @ ss.B]))
    y = control.step_response(aug, timepts=t).outputs
    return np.ravel(y[0]), np.ravel(y[1])


# --- 2. PID ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PidGains:
    """Parallel PID gains; the derivative filter is ``Tf = kd / (N kp)``.

    Attributes
    ----------
    kp, ki, kd : float
        Proportional, integral and derivative gains.
    filter_ratio : float
        ``N`` of the derivative filter (10 as in notes §3).
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    filter_ratio: float = 10.0

    @property
    def tf_s(self) -> float:
        """Derivative filter time constant (s); zero without derivative action."""
        return self.kd / (self.filter_ratio * self.kp) if self.kd else 0.0


def pid_controller(gains: PidGains) -> control.TransferFunction:
    """``C(s) = kp + ki/s + kd s/(Tf s + 1)`` over the common denominator.

    Parameters
    ----------
    gains : PidGains

    Returns
    -------
    control.TransferFunction
    """
    kp, ki, kd, tf = gains.kp, gains.ki, gains.kd, gains.tf_s
    if kd:
        return control.tf([kp * tf + kd, kp + ki * tf, ki], [tf, 1.0, 0.0])
    if ki:
        return control.tf([kp, ki], [1.0, 0.0])
    return control.tf([kp], [1.0])


@cache
def _unit_pid_settling_s(filter_ratio: float) -> float:
    """2 % settling of the tuned PID loop on 1/s² with ``w = 1``; it scales as ``1/w`` for any ``b``."""
    g = PidGains(1.9, 0.5, 2.3, filter_ratio)
    loop = control.feedback(pid_controller(g) * control.tf([1.0], [1.0, 0.0, 0.0]), 1)
    return loop_metrics(loop, t_final_s=40.0).settling_s


def tuned_pid_gains(b: float, order: int, settling_s: float = 2.0, filter_ratio: float = 10.0) -> PidGains:
    """PID for ``settling_s`` (2 %) on ``b/s²``, or a P for it on ``b/s``.

    On ``b/s²`` the ideal PID places the closed-loop poles at ``(s + w/2)(s² + 1.8 w s + w²)``:
    ``kp = 1.9 w²/b``, ``ki = 0.5 w³/b``, ``kd = 2.3 w/b``. With the filter ``Tf = kd/(N kp)`` the
    loop is a function of ``s/w`` only, so its settling time is exactly ``ts(w=1)/w`` and ``w`` is
    solved in one step. On ``b/s`` the plant already integrates, so a P with the pole at
    ``ln(50)/settling_s`` is the whole design (no offset, no overshoot, 2 % at ``settling_s``).

    Parameters
    ----------
    b : float
        Plant gain.
    order : int
        1 for ``b/s``, 2 for ``b/s²``.
    settling_s : float
        Target 2 % settling time (s).
    filter_ratio : float
        ``N`` of the derivative filter.

    Returns
    -------
    PidGains
    """
    if order == 1:
        return PidGains(math.log(50.0) / (settling_s * b), 0.0, 0.0, filter_ratio)
    w = _unit_pid_settling_s(filter_ratio) / settling_s
    return PidGains(1.9 * w**2 / b, 0.5 * w**3 / b, 2.3 * w / b, filter_ratio)


@dataclass(frozen=True)
class PidLoop:
    """A PID variant on one channel, closed with unity feedback.

    Attributes
    ----------
    gains : PidGains
    closed_loop : control.TransferFunction
    metrics : LoopMetrics
    """

    gains: PidGains
    closed_loop: control.TransferFunction
    metrics: LoopMetrics


PID_VARIANTS: tuple[str, ...] = ("P", "PI", "PID_unit", "PID_tuned")
_UNIT_GAINS = {"P": PidGains(1.0), "PI": PidGains(1.0, 1.0), "PID_unit": PidGains(1.0, 1.0, 1.0)}


def pid_study(params: VehicleParams | None = None, settling_s: float = 2.0) -> dict[str, dict[str, PidLoop]]:
    """P(1), PI(1,1), PID(1,1,1) and the tuned PID on every channel plant (K = 0), notes §3.

    Parameters
    ----------
    params : VehicleParams, optional
        The vehicle; the ``yang2013`` preset when omitted.
    settling_s : float
        Settling target of the tuned PID (s).

    Returns
    -------
    dict
        channel → variant (``P``, ``PI``, ``PID_unit``, ``PID_tuned``) → :class:`PidLoop`.
    """
    params = load_vehicle("yang2013") if params is None else params
    plants = channel_plants(params, K=0.0)
    gains = channel_gains(params)
    out: dict[str, dict[str, PidLoop]] = {}
    for name, G in plants.items():
        variants = dict(_UNIT_GAINS)
        variants["PID_tuned"] = tuned_pid_gains(gains[name], CHANNELS[name].order, settling_s)
        out[name] = {}
        for variant, g in variants.items():
            T = control.feedback(pid_controller(g) * G, 1)
            out[name][variant] = PidLoop(g, T, loop_metrics(T))
    return out


# --- 3. LQG ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ZpkForm:
    """A SISO transfer function as MATLAB prints it: ``gain · Π(s − z) / Π(s − p)``.

    Attributes
    ----------
    gain : float
    zeros : tuple of complex
    poles : tuple of complex
    """

    gain: float
    zeros: tuple[complex, ...]
    poles: tuple[complex, ...]

    @classmethod
    def from_lti(cls, sys: control.LTI) -> ZpkForm:
        """The zpk form of a SISO system (leading coefficients give the gain)."""
        tf = control.tf(sys)
        num, den = _trim_poly(tf.num[0][0]), _trim_poly(tf.den[0][0])
        return cls(float(num[0] / den[0]), _sorted_roots(num), _sorted_roots(den))

    def to_tf(self) -> control.TransferFunction:
        """As a python-control transfer function."""
        num = self.gain * np.real(np.poly(self.zeros)) if self.zeros else np.array([self.gain])
        return control.tf(num, np.real(np.poly(self.poles)))

    def to_dict(self) -> dict[str, Any]:
        """``{"gain", "zeros", "poles"}``; real zeros as numbers, complex ones and all poles as ``[re, im]``."""
        return {
            "gain": self.gain,
            "zeros": [float(z.real) if z.imag == 0.0 else [float(z.real), float(z.imag)] for z in self.zeros],
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
        }

    def text(self) -> str:
        """MATLAB-like text, e.g. ``73.12 (s+0.5279) / (s^2 + 9.77 s + 46.25)``."""
        num = "".join(f"(s{-z.real:+.4g})" for z in self.zeros)
        den = _poly_str(np.real(np.poly(self.poles)))
        return f"{self.gain:.4g} {num} / ({den})".replace("  ", " ")


def _sorted_roots(c: np.ndarray) -> tuple[complex, ...]:
    r = np.roots(c) if len(c) > 1 else np.array([], dtype=complex)
    r = np.array([complex(x.real, 0.0) if abs(x.imag) <= 1e-9 * max(1.0, abs(x)) else complex(x) for x in r])
    return tuple(sorted(r, key=lambda z: (round(z.real, 9), -z.imag)))


def _pair(re: float, im: float) -> tuple[complex, complex]:
    return (complex(re, im), complex(re, -im))


# The printed compensators (paper Sec. 6); the pole pair is printed as one root (notes §1).
PRINTED_COMPENSATORS: dict[str, ZpkForm] = {
    "zdot": ZpkForm(66.53, (), (-173.0 + 0j,)),
    "phi": ZpkForm(73.12, (-0.5279 + 0j,), _pair(-4.885, 4.731)),
    "psi": ZpkForm(74.16, (-0.5217 + 0j,), _pair(-4.583, 4.426)),
}
PRINTED_COMPENSATORS["theta"] = PRINTED_COMPENSATORS["phi"]
PRINTED_COMPENSATORS["z"] = PRINTED_COMPENSATORS["zdot"]  # the paper's "Z channel": designed on ż


def compensator_errors(got: ZpkForm, ref: ZpkForm) -> dict[str, float]:
    """Relative differences (%) in gain, zeros and pole real and imaginary parts.

    Parameters
    ----------
    got, ref : ZpkForm
        Same number of zeros and poles, sorted the same way.

    Returns
    -------
    dict
        ``gain_pct``, ``zeros_pct``, ``poles_re_pct``, ``poles_im_pct`` (largest over the roots; the
        imaginary part relative to the reference's) and ``max_pct``.
    """
    if len(got.zeros) != len(ref.zeros) or len(got.poles) != len(ref.poles):
        raise ValueError(f"different structure: {got} vs {ref}")

    def rel(a, b):
        return 100.0 * abs(a - b) / abs(b) if b != 0.0 else (0.0 if a == 0.0 else math.inf)

    gz = [rel(a.real, b.real) for a, b in zip(got.zeros, ref.zeros, strict=True)]
    pr = [rel(a.real, b.real) for a, b in zip(got.poles, ref.poles, strict=True)]
    pi = [rel(abs(a.imag), abs(b.imag)) for a, b in zip(got.poles, ref.poles, strict=True) if b.imag != 0.0]
    out = {
        "gain_pct": rel(got.gain, ref.gain),
        "zeros_pct": max(gz, default=0.0),
        "poles_re_pct": max(pr, default=0.0),
        "poles_im_pct": max(pi, default=0.0),
    }
    out["max_pct"] = max(out.values())
    return out


def integrator_plant(b: float, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of ``b/s`` (``x = [rate]``) or ``b/s²`` (``x = [angle, rate]``, ``B = [0, b]``).

    Parameters
    ----------
    b : float
        Plant gain.
    order : int
        1 or 2.

    Returns
    -------
    tuple of numpy.ndarray
        ``A`` (order, order), ``B`` (order, 1), ``C`` (1, order).
    """
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order}")
    A = np.diag(np.ones(order - 1), 1)
    B = np.zeros((order, 1))
    B[-1, 0] = b
    C = np.zeros((1, order))
    C[0, 0] = 1.0
    return A, B, C


def lqg_compensator(A: np.ndarray, B: np.ndarray, C: np.ndarray, k: np.ndarray, L: np.ndarray) -> control.StateSpace:
    """Steady-state LQG regulator ``K(s) = k (sI − A + Bk + LC)⁻¹ L`` (``u = −K(s) y``).

    For ``b/s²`` this is ``[(k1 l1 + k2 l2) s + k1 l2] / [s² + (l1 + b k2) s + (b k1 + l2 + b k2 l1)]``;
    for ``b/s`` it is ``k L / (s + b k + L)`` (notes §4).

    Parameters
    ----------
    A, B, C : numpy.ndarray
        Plant.
    k : numpy.ndarray, shape (1, n)
        LQR gain.
    L : numpy.ndarray, shape (n, 1)
        Kalman gain.

    Returns
    -------
    control.StateSpace
    """
    k = np.atleast_2d(k)
    L = np.reshape(L, (-1, 1))
    return control.StateSpace(A - B @ k - L @ C, L, k, np.zeros((1, 1)))


@dataclass(frozen=True)
class LqgDesign:
    """An LQG design on ``b/s`` or ``b/s²`` (``R = V = 1``, so the weights are ``Q/R`` and ``W/V``).

    Attributes
    ----------
    b : float
        Plant gain the design was made for.
    order : int
        1 or 2.
    q : tuple of float
        Diagonal of ``Q/R``.
    w : tuple of float
        Diagonal of ``W/V`` (process noise intensity through ``G``).
    noise_input : bool
        ``G = B`` (noise at the plant input) instead of ``G = I``.
    k : numpy.ndarray, shape (1, order)
        LQR gain from ``control.lqr``.
    L : numpy.ndarray, shape (order, 1)
        Kalman gain from ``control.lqe``.
    """

    b: float
    order: int
    q: tuple[float, ...]
    w: tuple[float, ...]
    noise_input: bool
    k: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)

    @property
    def plant(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C)`` of the design plant."""
        return integrator_plant(self.b, self.order)

    @property
    def compensator(self) -> control.StateSpace:
        """``K(s)`` of :func:`lqg_compensator`."""
        A, B, C = self.plant
        return lqg_compensator(A, B, C, self.k, self.L)

    @property
    def zpk(self) -> ZpkForm:
        """``K(s)`` in zpk form."""
        return ZpkForm.from_lti(self.compensator)


def lqg_design(b: float, order: int, q: Sequence[float], w: Sequence[float], noise_input: bool = False) -> LqgDesign:
    """LQR (``control.lqr``) plus Kalman filter (``control.lqe``) on ``b/s`` or ``b/s²``.

    Parameters
    ----------
    b : float
        Plant gain.
    order : int
        1 or 2.
    q : sequence of float
        Diagonal of ``Q`` (``R = 1``).
    w : sequence of float
        Diagonal of the process noise intensity ``W`` (``V = 1``); ``len(w) == order`` for
        ``G = I``, one value for ``G = B``.
    noise_input : bool
        Process noise at the plant input, ``G = B``.

    Returns
    -------
    LqgDesign
    """
    A, B, C = integrator_plant(b, order)
    k, _, _ = control.lqr(A, B, np.diag(np.asarray(q, dtype=float)), np.eye(1))
    G = B if noise_input else np.eye(order)
    L, _, _ = control.lqe(A, G, C, np.diag(np.asarray(w, dtype=float)), np.eye(1))
    return LqgDesign(
        float(b), order, tuple(map(float, q)), tuple(map(float, w)), noise_input, np.asarray(k), np.asarray(L)
    )


@dataclass(frozen=True)
class GainSolution:
    """One real solution ``(k, L)`` of ``K(s) = printed`` and the diagonal weights it implies.

    Attributes
    ----------
    k : tuple of float
        LQR gain.
    L : tuple of float
        Kalman gain.
    q : tuple of float
        Implied ``diag(Q/R)``.
    w : tuple of float
        Implied ``diag(W/V)`` (``G = I``).
    """

    k: tuple[float, ...]
    L: tuple[float, ...]
    q: tuple[float, ...]
    w: tuple[float, ...]

    @property
    def stabilizing(self) -> bool:
        """Regulator and estimator both stable (all gains positive on an integrator chain)."""
        return bool(min(self.k) > 0.0 and min(self.L) > 0.0)

    @property
    def admissible(self) -> bool:
        """A genuine LQG design: stabilizing with positive-semidefinite weights."""
        scale = max(map(abs, (*self.q, *self.w)))
        return bool(self.stabilizing and min(*self.q, *self.w) >= -1e-9 * scale)

    @property
    def min_weight(self) -> float:
        """The smallest implied weight (negative: not an LQG design)."""
        return min(*self.q, *self.w)

    def regulator_faster(self, b: float) -> bool:
        """The regulator poles are faster (larger natural frequency) than the estimator's."""
        if len(self.k) == 1:
            return bool(b * self.k[0] > self.L[0])
        return bool(b * self.k[0] > self.L[1])


def weights_from_gains(k: Sequence[float], L: Sequence[float], b: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Diagonal weights (``R = V = 1``, ``G = I``) whose LQR/Kalman gains are ``k`` and ``L``.

    The Riccati equations of an integrator chain have closed-form solutions. On ``b/s²`` with
    ``Q = diag(q1, q2)``: ``k1 = √q1``, ``k2 = √(q2 + 2 k1/b)``; the dual for the filter with
    ``W = diag(w1, w2)``: ``l2 = √w2``, ``l1 = √(w1 + 2 l2)``. Hence
    ``q = (k1², k2² − 2 k1/b)`` and ``w = (l1² − 2 l2, l2²)``. On ``b/s``: ``k = √q``, ``L = √w``.
    A negative entry means no positive-semidefinite diagonal weight gives these gains.

    Parameters
    ----------
    k : sequence of float
        LQR gain.
    L : sequence of float
        Kalman gain.
    b : float
        Plant gain.

    Returns
    -------
    tuple
        ``(q, w)``.
    """
    if len(k) == 1:
        return (k[0] ** 2,), (L[0] ** 2,)
    k1, k2 = k
    l1, l2 = L
    return (k1**2, k2**2 - 2.0 * k1 / b), (l1**2 - 2.0 * l2, l2**2)


def _zpk_coefficients(zpk: ZpkForm) -> tuple[float, float, np.ndarray]:
    """``(gain, gain·Π(−z), monic denominator)`` of a printed compensator."""
    num0 = zpk.gain * float(np.real(np.prod([-z for z in zpk.zeros]))) if zpk.zeros else zpk.gain
    return zpk.gain, num0, np.real(np.poly(zpk.poles))


def gains_from_compensator(zpk: ZpkForm, b: float) -> list[GainSolution]:
    """Every real ``(k, L)`` whose LQG regulator on the integrator chain ``b/s^n`` equals ``zpk``.

    On ``b/s`` (``zpk = g/(s + d)``): ``k L = g`` and ``b k + L = d``, so ``b k² − d k + g = 0``.
    On ``b/s²`` (``zpk = (g s + g z)/(s² + d1 s + d0)``) the coefficients of :func:`lqg_compensator`
    give ``k1 l1 + k2 l2 = g``, ``k1 l2 = g z``, ``l1 + b k2 = d1``, ``b k1 + l2 + b k2 l1 = d0``.
    Eliminating ``l2 = g z/k1``, ``l1 = d1 − b k2`` and ``k2 = k1 (g − k1 d1)/(g z − b k1²)``
    leaves one polynomial of degree 6 in ``k1``; its real roots are the solutions.

    Parameters
    ----------
    zpk : ZpkForm
        A first-order compensator without zeros, or a second-order one with one zero.
    b : float
        Plant gain.

    Returns
    -------
    list of GainSolution
        With the weights of :func:`weights_from_gains`.
    """
    g, gz, den = _zpk_coefficients(zpk)
    sols: list[tuple[tuple[float, ...], tuple[float, ...]]] = []
    if len(zpk.poles) == 1 and not zpk.zeros:
        d = den[1]
        for r in np.roots([b, -d, g]):
            if abs(r.imag) <= 1e-9 * abs(r):
                kk = float(r.real)
                sols.append(((kk,), (d - b * kk,)))
    elif len(zpk.poles) == 2 and len(zpk.zeros) == 1:
        d1, d0 = den[1], den[2]
        k1 = Polynomial([0.0, 1.0])
        N = k1 * (g - k1 * d1)
        M = gz - b * k1**2
        poly = b * k1**2 * M**2 + gz * M**2 + b * k1 * N * (d1 * M - b * N) - d0 * k1 * M**2
        for r in poly.roots():
            if abs(r.imag) > 1e-7 * max(abs(r), 1.0) or abs(r) < 1e-12:
                continue
            a = float(r.real)
            k2 = a * (g - a * d1) / (gz - b * a**2)
            sols.append(((a, k2), (d1 - b * k2, gz / a)))
    else:
        raise ValueError(f"not an LQG regulator of an integrator chain: {zpk}")
    out = []
    for k, L in sols:
        q, w = weights_from_gains(k, L, b)
        out.append(GainSolution(k, L, q, w))
    return sorted(out, key=lambda s: s.k[0])


@dataclass(frozen=True)
class Recovery:
    """The printed compensator of one channel, inverted on the inverted-gain plant and re-derived.

    Attributes
    ----------
    channel : str
    b : float
        Design gain (the inverted one: ``m``, ``I/l``).
    solutions : tuple of GainSolution
        All real inverse solutions.
    chosen : GainSolution
        The authors' design (see :func:`recover_lqg`).
    design : LqgDesign
        ``control.lqr``/``control.lqe`` re-run with the chosen weights.
    errors : dict
        :func:`compensator_errors` of the re-derived compensator against the printed one.
    """

    channel: str
    b: float
    solutions: tuple[GainSolution, ...]
    chosen: GainSolution
    design: LqgDesign
    errors: dict[str, float]


@cache
def recover_lqg(channel: str, b: float) -> Recovery:
    """Recover the weights behind the printed compensator of ``channel`` for the design gain ``b``.

    The printed coefficients are solved for ``(k, L)`` (:func:`gains_from_compensator`), the
    weights back-solved (:func:`weights_from_gains`), and ``control.lqr``/``control.lqe`` re-run
    with them to re-derive the compensator. On the inverted gains each channel has two admissible
    solutions, which differ by swapping the regulator and the estimator poles (the closed-loop
    poles are the same). The one chosen has the regulator faster than the estimator, the same
    convention in all channels; it is the one in which φ and ψ share one Kalman filter and every
    channel has ``Q/R ≈ 1000`` (1053, 1059, 1002), which is how a designer would have set them.

    Parameters
    ----------
    channel : str
        ``zdot``, ``phi``, ``theta`` or ``psi`` (``z`` is the ``zdot`` design).
    b : float
        Design gain.

    Returns
    -------
    Recovery

    Raises
    ------
    TricopterError
        If no admissible solution has the regulator faster than the estimator.
    """
    printed = PRINTED_COMPENSATORS[channel]
    order = 1 if len(printed.poles) == 1 else 2
    sols = gains_from_compensator(printed, b)
    picks = [s for s in sols if s.admissible and s.regulator_faster(b)]
    if not picks:
        raise TricopterError(f"no admissible LQG design reproduces the {channel} compensator with b = {b:g}")
    chosen = picks[0]
    design = lqg_design(b, order, chosen.q, chosen.w)
    return Recovery(channel, b, tuple(sols), chosen, design, compensator_errors(design.zpk, printed))


def physical_inverse(channel: str, b: float) -> list[GainSolution]:
    """All ``(k, L)`` that reproduce the printed ``channel`` compensator on the physical gain ``b``.

    For φ, θ and ψ on ``l/I`` every solution has a negative weight (``admissible`` is False for
    all), so no positive-semidefinite diagonal LQG made them; the Z compensator on ``1/m`` does
    have admissible solutions, but each puts a closed-loop pole at ``−0.071`` (55 s settling).

    Parameters
    ----------
    channel : str
        A key of :data:`PRINTED_COMPENSATORS`.
    b : float
        Physical plant gain.

    Returns
    -------
    list of GainSolution
    """
    return gains_from_compensator(PRINTED_COMPENSATORS[channel], b)


def _closed_form_gains(q: Sequence[float], w: Sequence[float], b: float) -> tuple[np.ndarray, np.ndarray]:
    if len(q) == 1:
        return np.array([[math.sqrt(q[0])]]), np.array([[math.sqrt(w[0])]])
    k1 = math.sqrt(q[0])
    k2 = math.sqrt(q[1] + 2.0 * k1 / b)
    l2 = math.sqrt(w[1])
    l1 = math.sqrt(w[0] + 2.0 * l2)
    return np.array([[k1, k2]]), np.array([[l1], [l2]])


def _analytic_zpk(k: np.ndarray, L: np.ndarray, b: float) -> ZpkForm:
    """Zpk of :func:`lqg_compensator` from its closed-form coefficients (fast path of the fit)."""
    if k.size == 1:
        return ZpkForm(float(k[0] * L[0]), (), (complex(-(b * k[0] + L[0])),))
    (k1, k2), (l1, l2) = k, L
    gain = float(k1 * l1 + k2 * l2)
    d1, d0 = l1 + b * k2, b * k1 + l2 + b * k2 * l1
    disc = d1 * d1 / 4.0 - d0
    if disc < 0.0:
        poles = _pair(-d1 / 2.0, math.sqrt(-disc))
    else:
        poles = tuple(
            sorted((complex(-d1 / 2.0 - math.sqrt(disc)), complex(-d1 / 2.0 + math.sqrt(disc))), key=lambda z: z.real)
        )
    return ZpkForm(gain, (complex(-k1 * l2 / gain),), poles)


@cache
def best_psd_fit(channel: str, b: float) -> tuple[LqgDesign, dict[str, float]]:
    """The positive-semidefinite diagonal LQG on ``b`` closest to the printed compensator.

    Minimizes the largest relative error of gain, zero and pole parts (:func:`compensator_errors`)
    over weights ``p²`` (so they stay ≥ 0): least squares started from each exact inverse solution
    with its negative weight clipped, then a Nelder-Mead polish of the maximum.

    Parameters
    ----------
    channel : str
        A key of :data:`PRINTED_COMPENSATORS`.
    b : float
        Plant gain.

    Returns
    -------
    tuple
        The fitted :class:`LqgDesign` (re-run through ``control.lqr``/``control.lqe``) and its
        :func:`compensator_errors`.
    """
    printed = PRINTED_COMPENSATORS[channel]
    order = 1 if len(printed.poles) == 1 else 2

    def split(p):
        sq = np.square(p)
        return sq[:order], sq[order:]

    def residual(p):
        q, w = split(p)
        k, L = _closed_form_gains(q, w, b)
        z = _analytic_zpk(k.ravel(), L.ravel(), b)
        if len(z.poles) != len(printed.poles) or len(z.zeros) != len(printed.zeros):
            return np.full(4, 1e3)
        err = compensator_errors(z, printed)
        return np.array([err["gain_pct"], err["zeros_pct"], err["poles_re_pct"], err["poles_im_pct"]])

    def worst(p):
        return float(np.max(np.abs(residual(p))))

    best: np.ndarray | None = None
    for s in gains_from_compensator(printed, b):
        if not s.stabilizing:
            continue
        p0 = np.sqrt(np.clip([*s.q, *s.w], 1e-6, None))
        p1 = least_squares(residual, p0, x_scale="jac").x
        p2 = minimize(worst, p1, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-10, "maxiter": 4000}).x
        p_best = p2 if worst(p2) < worst(p1) else p1
        if best is None or worst(p_best) < worst(best):
            best = p_best
    if best is None:
        raise TricopterError(f"no stabilizing inverse solution to start the {channel} fit from")
    q, w = split(best)
    design = lqg_design(b, order, q, w)
    return design, compensator_errors(design.zpk, printed)


@cache
def _unit_redesign_settling_s(order: int, estimator_ratio: float) -> float:
    """2 % settling of the 2-DOF redesign at ``ωc = 1``, ``b = 1``; it scales as ``1/ωc``."""
    d = _redesign_at(1.0, order, 1.0, estimator_ratio)
    return loop_metrics(state_reference_loop(d), t_final_s=60.0).settling_s


def _redesign_at(b: float, order: int, wc: float, estimator_ratio: float) -> LqgDesign:
    we = estimator_ratio * wc
    if order == 1:  # regulator pole b k = wc; estimator pole L = b sqrt(w) = we
        return lqg_design(b, 1, [(wc / b) ** 2], [(we / b) ** 2], noise_input=True)
    # Q = diag(q, 0): k1 = sqrt(q), b k2 = sqrt(2 b k1) -> Butterworth at wc² = b k1;
    # G = B: l2 = b sqrt(w), l1 = sqrt(2 l2) -> Butterworth at we² = l2
    return lqg_design(b, 2, [(wc**2 / b) ** 2, 0.0], [(we**2 / b) ** 2], noise_input=True)


def redesign_lqg(b: float, order: int, settling_s: float = 2.0, estimator_ratio: float = 2.5) -> LqgDesign:
    """A correct LQG on the physical plant ``b/s^order`` for ``settling_s`` (2 %) settling.

    ``Q = diag(q, 0)`` (``q`` alone on ``b/s``) puts the regulator poles on a Butterworth pattern
    at ``ωc``; the Kalman filter takes its noise at the plant input (``G = B``), which puts the
    estimator poles on a Butterworth pattern at ``estimator_ratio·ωc``. The 2-DOF state reference
    loop (:func:`state_reference_loop`) is then ``ωc``-scaled, so ``ωc = ts(ωc = 1)/settling_s``.

    Parameters
    ----------
    b : float
        Physical plant gain.
    order : int
        1 or 2.
    settling_s : float
        Target 2 % settling time of the 2-DOF loop (s).
    estimator_ratio : float
        Estimator bandwidth over the regulator's.

    Returns
    -------
    LqgDesign
    """
    wc = _unit_redesign_settling_s(order, estimator_ratio) / settling_s
    return _redesign_at(b, order, wc, estimator_ratio)


def one_dof_loop(G: control.LTI, K: control.LTI) -> control.LTI:
    """Unity feedback ``T = G K / (1 + G K)`` (the compensator in the error path).

    Parameters
    ----------
    G : control.LTI
        Plant.
    K : control.LTI
        Compensator.

    Returns
    -------
    control.LTI
    """
    return control.feedback(control.series(K, G), 1)


def state_reference_loop(design: LqgDesign, b: float | None = None) -> control.StateSpace:
    """2-DOF loop ``u = −k (x̂ − [r, 0])`` with the observer fed the applied input.

    States ``[x, x̂]``; input ``r``; output ``y``. The estimation error is not excited by ``r``, so
    the step response is the regulator's alone.

    Parameters
    ----------
    design : LqgDesign
        Gains and the model of the observer.
    b : float, optional
        Gain of the true plant; the design's when omitted.

    Returns
    -------
    control.StateSpace
    """
    A, Bd, C = design.plant
    Bp = integrator_plant(design.b if b is None else b, design.order)[1]
    k, L = design.k, design.L
    n = A.shape[0]
    kr = k[:, :1]  # k · [r, 0]ᵀ
    Acl = np.block([[A, -Bp @ k], [L @ C, A - Bd @ k - L @ C]])
    Bcl = np.vstack([Bp @ kr, Bd @ kr])
    Ccl = np.hstack([C, np.zeros((1, n))])
    return control.StateSpace(Acl, Bcl, Ccl, np.zeros((1, 1)))


@dataclass(frozen=True)
class LqgChannel:
    """The LQG results of one channel.

    Attributes
    ----------
    printed : ZpkForm
    recovery : Recovery
        Inversion on the inverted-gain plant.
    physical_solutions : list of GainSolution
        Inversion on the physical gain.
    physical_fit : tuple
        ``(LqgDesign, errors)`` of :func:`best_psd_fit` on the physical gain.
    redesign : LqgDesign
    loops : dict
        ``printed_on_physical``, ``as_designed``, ``redesign`` (2-DOF), ``redesign_1dof`` →
        closed loop.
    metrics : dict
        Same keys → :class:`LoopMetrics`.
    """

    printed: ZpkForm
    recovery: Recovery
    physical_solutions: list[GainSolution]
    physical_fit: tuple[LqgDesign, dict[str, float]]
    redesign: LqgDesign
    loops: dict[str, control.LTI]
    metrics: dict[str, LoopMetrics]


def lqg_study(params: VehicleParams | None = None, settling_s: float = 2.0) -> dict[str, LqgChannel]:
    """Notes §4 on every channel: recovery, physical inverse, redesign and the closed loops.

    Design gains: physical ``b`` from :func:`channel_gains`, inverted ``1/b`` (``m``, ``I/l``).
    The printed Z compensator is a ``ż`` design; for the ``z`` channel it is also applied to the
    position plant ``1/(m s²)`` (``printed_on_physical``), its ``as_designed`` loop is the ``ż``
    one, and its redesign is a position design.

    Parameters
    ----------
    params : VehicleParams, optional
        The vehicle; the ``yang2013`` preset when omitted.
    settling_s : float
        Settling target of the redesign (s).

    Returns
    -------
    dict of str to LqgChannel
    """
    params = load_vehicle("yang2013") if params is None else params
    gains = channel_gains(params)
    plants = channel_plants(params, K=0.0)
    out: dict[str, LqgChannel] = {}
    for name, ch in CHANNELS.items():
        design_name = "zdot" if name == "z" else name
        b_phys = gains[design_name]
        printed = PRINTED_COMPENSATORS[name]
        recovery = recover_lqg(design_name, 1.0 / b_phys)
        redesign = redesign_lqg(gains[name], ch.order, settling_s)
        K_printed = printed.to_tf()
        as_designed_plant = control.tf([1.0 / b_phys], [1.0, 0.0] + [0.0] * (CHANNELS[design_name].order - 1))
        loops = {
            "printed_on_physical": one_dof_loop(plants[name], K_printed),
            "as_designed": one_dof_loop(as_designed_plant, K_printed),
            "redesign": state_reference_loop(redesign),
            "redesign_1dof": one_dof_loop(plants[name], redesign.compensator),
        }
        out[name] = LqgChannel(
            printed=printed,
            recovery=recovery,
            physical_solutions=physical_inverse(design_name, b_phys),
            physical_fit=best_psd_fit(design_name, b_phys),
            redesign=redesign,
            loops=loops,
            metrics={k: loop_metrics(v) for k, v in loops.items()},
        )
    return out


# --- 4. reproduction -------------------------------------------------------------------------------

# What the paper states (Sec. 5-7), for the report beside our numbers.
PAPER: dict[str, str] = {
    "model": "G(s) = C(sI − A)⁻¹B with m = 5.4 kg, l = 1 m, Ix = Iy = 0.92, Iz = 0.78 (eqs. 13-15; the printed "
    "transfer functions are lost in the text)",
    "pid": "PID with gain k = 1, t = 0-100 s: the oscillation settles in about 80-100 s; long settling, many "
    "oscillations, large overshoot (Sec. 7; Figs. 8-11: Z with k = 1 over 0-2.5 s, φ/θ P, PI, PID over 0-18 s)",
    "lqg": "the controlled curves stay within 1.5 and balance in about 2 s (Sec. 7; Figs. 14-19)",
    "z": "Z channel compensator 66.53/(S+173) (Figs. 14-15)",
    "phi": "φ and θ compensator 73.12(S+0.5279)/(S+4.885+4.731i) (Figs. 16-17)",
    "theta": "φ and θ compensator 73.12(S+0.5279)/(S+4.885+4.731i) (Figs. 16-17)",
    "psi": "ψ compensator 74.16(S+0.5217)/(S+4.583+4.426i) (Figs. 18-19)",
}
PAPER["zdot"] = PAPER["z"]

# Notes §3 table: (rise_s, overshoot_pct, settling_s) or a status word.
NOTES_PID: dict[str, dict[str, Any]] = {
    "z": {"P": "undamped", "PI": "unstable", "PID_unit": "unstable", "PID_tuned": (0.25, 25.9, 2.00)},
    "phi": {"P": "undamped", "PI": "unstable", "PID_unit": (0.69, 65.8, 71.2), "PID_tuned": (0.25, 25.9, 2.00)},
    "theta": {"P": "undamped", "PI": "unstable", "PID_unit": (0.69, 65.8, 71.2), "PID_tuned": (0.25, 25.9, 2.00)},
    "psi": {"P": "undamped", "PI": "unstable", "PID_unit": (0.62, 59.1, 31.4), "PID_tuned": (0.25, 25.9, 2.00)},
    "zdot": {
        "P": (11.9, 0.0, 21.1),
        "PI": (2.5, 55.0, 38.7),
        "PID_unit": (3.1, 48.0, 42.3),
        "PID_tuned": (1.10, 0.0, 1.96),
    },
}
# Notes §4 table: (rise_s, overshoot_pct, settling_s) of the printed compensators.
NOTES_LQG: dict[str, dict[str, Any]] = {
    "zdot": {"as_designed": (1.05, 0.0, 1.87), "printed_on_physical": (30.8, 0.0, 54.9)},
    "z": {"printed_on_physical": "unstable (±0.27i)"},
    "phi": {"as_designed": (0.64, 24.5, 5.20), "printed_on_physical": (0.55, 24.0, 4.95)},
    "theta": {"as_designed": (0.64, 24.5, 5.20), "printed_on_physical": (0.55, 24.0, 4.95)},
    "psi": {"as_designed": (0.65, 25.4, 5.23), "printed_on_physical": (0.43, 32.1, 4.55)},
}
LQG_LOOPS: tuple[str, ...] = ("printed_on_physical", "as_designed", "redesign", "redesign_1dof")


def _gain_solution_dict(s: GainSolution) -> dict[str, Any]:
    return {
        "k": list(s.k),
        "L": list(s.L),
        "Q_over_R": list(s.q),
        "W_over_V": list(s.w),
        "admissible": s.admissible,
        "min_weight": s.min_weight,
    }


def _metrics_dict(pid: dict[str, dict[str, PidLoop]], lqg: dict[str, LqgChannel]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "pid": {
            ch: {
                v: {**loop.metrics.to_dict(), "gains": [loop.gains.kp, loop.gains.ki, loop.gains.kd]}
                for v, loop in d.items()
            }
            for ch, d in pid.items()
        },
        "lqg": {ch: {k: m.to_dict() for k, m in r.metrics.items()} for ch, r in lqg.items()},
        "compensators": {},
        "lqg_weights": {},
    }
    for ch, r in lqg.items():
        out["compensators"][ch] = {
            "printed": r.printed.to_dict(),
            "recovered": r.recovery.design.zpk.to_dict(),
            "redesign": r.redesign.zpk.to_dict(),
            "recovered_error_pct": r.recovery.errors,
        }
        fit_design, fit_err = r.physical_fit
        out["lqg_weights"][ch] = {
            "design_gain_b": r.recovery.b,
            "recovered": {**_gain_solution_dict(r.recovery.chosen)},
            "inverse_solutions": [_gain_solution_dict(s) for s in r.recovery.solutions],
            "physical_gain_b": 1.0 / r.recovery.b,
            "physical_solutions": [_gain_solution_dict(s) for s in r.physical_solutions],
            "physical_admissible": bool(any(s.admissible for s in r.physical_solutions)),
            "physical_best_psd_fit": {
                "Q_over_R": list(fit_design.q),
                "W_over_V": list(fit_design.w),
                "error_pct": fit_err,
            },
            "redesign": {
                "Q_over_R": list(r.redesign.q),
                "W_over_V_input_noise": list(r.redesign.w),
                "k": r.redesign.k.ravel().tolist(),
                "L": r.redesign.L.ravel().tolist(),
                "regulator_wc_radps": _regulator_wc(r.redesign),
            },
        }
    return out


def _regulator_wc(d: LqgDesign) -> float:
    return float(d.b * d.k[0, 0] if d.order == 1 else math.sqrt(d.b * d.k[0, 0]))


def _fmt(v: Any, spec: str = ".3g") -> str:
    return "—" if v is None else format(v, spec)


def _metric_cells(m: dict[str, Any]) -> str:
    if not m["stable"]:
        return f"{m['status']} | | |"
    return (
        f"{_fmt(m['rise_s'], '#.3g')} s | {_fmt(m['overshoot_pct'], '.3g')} % | "
        f"{_fmt(m['settling_s'], '#.3g')} s | {_fmt(m['peak'], '#.3g')}"
    )


def _notes_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, str):
        return v
    return f"{v[0]:g} s / {v[1]:g} % / {v[2]:g} s"


def metrics_markdown(metrics: dict[str, Any], plants: dict[str, control.TransferFunction]) -> str:
    """``metrics.md``: our numbers beside the paper's statements and the notes' tables.

    Parameters
    ----------
    metrics : dict
        The ``metrics.json`` content.
    plants : dict
        :func:`channel_plants` of the vehicle.

    Returns
    -------
    str
    """
    lines = [
        "# Yang, Cui & Yu (2013): reproduction",
        "",
        "Reading: docs/yang2013-notes.md. Closed loops are unity feedback unless marked 2-DOF; settling is 2 %.",
        "",
        "## Linear model (linearized from the nonlinear plant, level hover, K = 0)",
        "",
        f"Paper: {PAPER['model']}.",
        "",
        "| channel | ours | notes §2 |",
        "|---|---|---|",
    ]
    expected = {"z": "0.1852/s²", "zdot": "0.1852/s", "phi": "1.087/s²", "theta": "1.087/s²", "psi": "1.282/s²"}
    for ch, tf in plants.items():
        lines.append(f"| {CHANNELS[ch].label} | {_tf_str(tf)} | {expected[ch]} |")
    lines += [
        "",
        "## PID (parallel form, derivative filter Tf = Kd/(10 Kp))",
        "",
        f"Paper: {PAPER['pid']}.",
        "",
        "| channel | variant | gains (Kp, Ki, Kd) | rise | overshoot | settling | peak | notes §3 (tr / OS / ts) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ch, d in metrics["pid"].items():
        for v, m in d.items():
            g = ", ".join(f"{x:.3g}" for x in m["gains"])
            lines.append(f"| {ch} | {v} | {g} | {_metric_cells(m)} | {_notes_cell(NOTES_PID[ch].get(v))} |")
    lines += [
        "",
        "## LQG compensators",
        "",
        "Recovered = weights back-solved from the printed coefficients on the inverted gains (b = m, I/l), then",
        "re-derived with control.lqr / control.lqe. Physical = the same inversion on b = 1/m, l/I.",
        "",
        "| channel | paper | printed | recovered | max error | Q/R | W/V | physical: admissible? "
        "least negative weight | best PSD fit on physical (max error) | redesign |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ch, c in metrics["compensators"].items():
        w = metrics["lqg_weights"][ch]
        rec = w["recovered"]
        min_phys = max(s["min_weight"] for s in w["physical_solutions"])
        fit = w["physical_best_psd_fit"]
        lines.append(
            f"| {ch} | {PAPER[ch]} | {_zpk_text(c['printed'])} | {_zpk_text(c['recovered'])} | "
            f"{c['recovered_error_pct']['max_pct']:.2g} % | {_vec(rec['Q_over_R'])} | {_vec(rec['W_over_V'])} | "
            f"{'yes' if w['physical_admissible'] else 'no'}, {min_phys:.3g} | "
            f"{fit['error_pct']['max_pct']:.2g} % | {_zpk_text(c['redesign'])} |"
        )
    lines += [
        "",
        "## LQG closed loops",
        "",
        f"Paper: {PAPER['lqg']}. printed_on_physical: printed compensator on the physical plant; as_designed: on the",
        "inverted-gain plant it was designed for (z: the ż loop on m/s); redesign: 2-DOF state reference on the",
        "physical plant; redesign_1dof: the same compensator in the error path.",
        "",
        "| channel | loop | rise | overshoot | settling | peak | max abs impulse | notes §4 (tr / OS / ts) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ch, d in metrics["lqg"].items():
        for loop, m in d.items():
            imp = _fmt(m["impulse_peak_abs"])
            lines.append(
                f"| {ch} | {loop} | {_metric_cells(m)} | {imp} | {_notes_cell(NOTES_LQG.get(ch, {}).get(loop))} |"
            )
    lines += ["", "## Findings", "", *_findings(metrics), ""]
    return "\n".join(lines)


def _findings(metrics: dict[str, Any]) -> list[str]:
    w, c, lqg = metrics["lqg_weights"], metrics["compensators"], metrics["lqg"]
    worst = max(c[ch]["recovered_error_pct"]["max_pct"] for ch in ("zdot", "phi", "psi"))
    q1 = ", ".join(f"{w[ch]['recovered']['Q_over_R'][0]:.4g}" for ch in ("zdot", "phi", "psi"))
    w_phi, w_psi = np.array(w["phi"]["recovered"]["W_over_V"]), np.array(w["psi"]["recovered"]["W_over_V"])
    shared = 100.0 * float(np.max(np.abs(w_phi - w_psi) / np.abs(w_phi)))

    def least_negative(ch):
        return max(s["min_weight"] for s in w[ch]["physical_solutions"])

    red, one = lqg["phi"]["redesign"], lqg["phi"]["redesign_1dof"]
    return [
        f"- Inverted gains (b = m, I/l): every printed compensator is an LQG design with positive weights, "
        f"re-derived by control.lqr/lqe to {worst:.1g} %. Q/R(1,1) = {q1} (ż, φ, ψ); the φ and ψ Kalman "
        f"filters agree to {shared:.2g} % (W/V = {_vec(w_phi)}).",
        f"- Physical gains (b = 1/m, l/I): φ/θ need a weight of {least_negative('phi'):.3g} (closest "
        f"positive-weight fit {w['phi']['physical_best_psd_fit']['error_pct']['max_pct']:.2g} %), ψ "
        f"{least_negative('psi'):.3g} (closest fit {w['psi']['physical_best_psd_fit']['error_pct']['max_pct']:.2g} %)."
        f" Z admits positive weights, but the printed compensator then settles in "
        f"{_fmt(lqg['zdot']['printed_on_physical']['settling_s'], '#.3g')} s on ż and is "
        f"{lqg['z']['printed_on_physical']['status']} on z.",
        "- Redesign on the physical plants: the 2-DOF state-reference loop settles in "
        f"{_fmt(red['settling_s'], '#.3g')} s "
        f"with {_fmt(red['overshoot_pct'], '.2g')} % overshoot; the same compensator in the error path settles in "
        f"{_fmt(one['settling_s'], '#.3g')} s with {_fmt(one['overshoot_pct'], '.3g')} %.",
    ]


def _vec(v: Sequence[float]) -> str:
    return "diag(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def _zpk_text(d: dict[str, Any]) -> str:
    zeros = [complex(*z) if isinstance(z, list) else complex(z) for z in d["zeros"]]
    poles = [complex(re, im) for re, im in d["poles"]]
    return ZpkForm(d["gain"], tuple(zeros), tuple(poles)).text()


def _responses(pid: dict[str, dict[str, PidLoop]], lqg: dict[str, LqgChannel]) -> dict[str, Any]:
    """Time responses for the figures (long windows for the unit gains, short for the tuned loops)."""
    t_unit = np.linspace(0.0, 100.0, 20001)
    t_fast = np.linspace(0.0, 5.0, 2001)
    t_lqg = np.linspace(0.0, 10.0, 4001)
    data: dict[str, Any] = {"pid": {}, "lqg": {}}
    for ch, d in pid.items():
        data["pid"][ch] = {
            v: (t, control.step_response(loop.closed_loop, timepts=t).outputs)
            for v, loop in d.items()
            for t in [t_fast if v == "PID_tuned" else t_unit]
        }
    for ch, r in lqg.items():
        data["lqg"][ch] = {}
        for loop, sys in r.loops.items():
            step, impulse = step_and_impulse(sys, t_lqg)
            data["lqg"][ch][loop] = {"step": step, "impulse": impulse}
        data["lqg"][ch]["t"] = t_lqg
    return data


def run_reproduction(out_dir: str | Path, params: VehicleParams | None = None, figures: bool = True) -> dict[str, Any]:
    """Run the whole reproduction and write ``metrics.json``, ``metrics.md`` and the figures.

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
    params : VehicleParams, optional
        The vehicle; the ``yang2013`` preset when omitted (the studies use K = 0).
    figures : bool
        Also draw the figures (P/PI/PID steps per channel; LQG step and impulse per channel).

    Returns
    -------
    dict
        The ``metrics.json`` content: ``pid`` → channel → variant → metrics, ``lqg`` → channel →
        loop → metrics, ``compensators`` → channel → ``printed``/``recovered``/``redesign``,
        ``lqg_weights`` and ``figures`` (file names).
    """
    params = load_vehicle("yang2013") if params is None else params
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pid = pid_study(params)
    lqg = lqg_study(params)
    metrics = _metrics_dict(pid, lqg)
    metrics["figures"] = []
    if figures:
        from ..analysis.yang_plots import yang_figures

        paths = yang_figures(_responses(pid, lqg), out)
        metrics["figures"] = [p.name for p in paths]
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False), encoding="utf-8")
    (out / "metrics.md").write_text(metrics_markdown(metrics, channel_plants(params, K=0.0)), encoding="utf-8")
    return metrics
