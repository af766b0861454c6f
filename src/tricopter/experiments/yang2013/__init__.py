"""Reproduction of Yang, Cui & Yu (2013): hover model, PID study and the printed LQG compensators.

The reading followed here is ``docs/yang2013-notes.md`` (the shared notes): §2 for the model and
the transfer functions, §3 for the PID study and §4 for the LQG compensators and the
*inverted-gain hypothesis* (the authors' ``B`` matrix had ``m`` and ``I`` in the numerator).

Pieces, in the order of the issue, and the module of each:

1. **Linear models** (:mod:`.models`). :func:`virtual_input_model` linearizes the package's
   nonlinear plant at the level hover of the ``yang2013`` vehicle and keeps the paper's 12 states
   and four *virtual* inputs (thrust and body torques per arm). :func:`ten_state_model` is the
   same model in the paper's 10-state layout, :func:`analytic_model` /
   :func:`analytic_ten_state_model` are typed from notes §2 only so that the tests can compare
   the two, and :func:`channel_plants` gives the diagonal transfer functions
   (``z/u1 = 0.1852/s²`` ...). :func:`linearize_report` (:mod:`.model_report`) feeds the
   ``tricopter linearize`` command.
2. **PID** (:mod:`.studies`). :func:`pid_study`: P(1), PI(1,1), PID(1,1,1) and a
   pole-placement PID tuned for 2 s (2 %) settling (:func:`tuned_pid_gains`, in
   :mod:`tricopter.control.pid_design`, which the ``pid`` kind's defaults use too), each closed
   with unity feedback and measured with ``control.step_info``
   (:mod:`tricopter.control.loop_metrics`).
3. **LQG** (:mod:`.compensators`, :mod:`.lqg`, :mod:`.recovery`, :mod:`.studies`).
   :func:`recover_lqg` inverts the printed compensators (:data:`PRINTED_COMPENSATORS`) into LQR
   and Kalman gains and then into weights (:func:`gains_from_compensator`,
   :func:`weights_from_gains`), re-derives the compensators with ``control.lqr`` /
   ``control.lqe`` (:func:`lqg_design`) and shows (:func:`physical_inverse`) that on the physical
   gains ``l/I`` and ``1/m`` the attitude compensators need a negative weight.
   :func:`redesign_lqg` is a correct 2 s design on the physical plants; :func:`lqg_study` runs
   all of it on every channel.
4. :func:`run_reproduction` (:mod:`.reproduce`) writes ``metrics.json``, ``metrics.md``
   (:mod:`.report`) and the figures.

Every study runs on the paper's numbers (linear drag ``K = 0``); the drag only enters the linear
models of part 1. The modules import one way, in the order :mod:`.polynomials`, :mod:`.models`,
:mod:`.model_report`, :mod:`.compensators`, :mod:`.lqg`,
:mod:`.recovery`, :mod:`.studies`, :mod:`.report`, :mod:`.reproduce` (each only from earlier
ones); every name is re-exported here, so ``yang2013.<name>`` is the place to import from.
"""

from __future__ import annotations

from ...control.loop_metrics import LoopMetrics, LoopStatus, loop_metrics, step_and_impulse
from ...control.pid_design import PidGains, pid_controller, tuned_pid_gains
from .compensators import PRINTED_COMPENSATORS, ZpkForm, compensator_errors
from .lqg import (
    LqgDesign,
    integrator_plant,
    lqg_compensator,
    lqg_design,
    one_dof_loop,
    redesign_lqg,
    state_reference_loop,
)
from .lqg import _redesign_at as _redesign_at
from .model_report import format_linearize_report, linearize_report
from .models import (
    CHANNELS,
    TEN_STATE_NAMES,
    VIRTUAL_INPUT_NAMES,
    Channel,
    analytic_model,
    analytic_ten_state_model,
    channel_gains,
    channel_plants,
    ten_state_model,
    virtual_input_model,
)
from .models import HOVER_STATE_NAMES as HOVER_STATE_NAMES
from .models import N_HOVER_STATES as N_HOVER_STATES
from .recovery import (
    GainSolution,
    Recovery,
    best_psd_fit,
    gains_from_compensator,
    physical_inverse,
    recover_lqg,
    weights_from_gains,
)
from .report import NOTES_LQG, NOTES_PID, PAPER, metrics_markdown
from .reproduce import run_reproduction
from .studies import LQG_LOOPS, PID_VARIANTS, LqgChannel, PidLoop, lqg_study, pid_study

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
