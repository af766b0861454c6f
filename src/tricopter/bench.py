"""``tricopter bench``: measured speed of the simulator (never asserted in a test).

One step is one 2 ms control period of the jin2017 experiment (``scenarios/jin2017_experiment.toml``):
sensors with noise, the controller's update, the disturbances, and the truth plant (actuator lags
and limits) integrated by RK4 over 2 ms in two 1 ms steps, plus the online metrics.

Keys of ``--json``: ``single_steps_per_s`` (controller -> steps/s with the loop compiled),
``flight_sensors_steps_per_s`` (adaptive_st on the flight sensors through each estimator:
``none``, ``complementary``, ``eskf`` (at its default 100 Hz), ``eskf_at_imu_rate`` (500 Hz),
and ``eskf_position_loop_circle``: cascaded_pid under the position loop flying
``scenarios/circle_eskf.toml``; 2 plant steps each) and ``eskf_share_of_a_step`` (and
``..._at_imu_rate``), ``setup_and_collection`` (microseconds per vehicle of a batch besides
flying, and of sampling its factors), ``worker_scaling`` (one worker against every core, the
best of three alternated runs each),
``python_controller_steps_per_s`` (a Python object of the Controller protocol, called once per
period: a constant command, which shows what the plant side costs, and the compiled kinds wrapped
in plain Python), ``batched_vehicle_steps_per_s`` (N -> vehicle-steps/s of
:func:`~tricopter.sim.batch.simulate_batch` with sampled vehicles, including each vehicle's
setup), ``monte_carlo_1000x200s_wall_s``,
``rl_env_steps_per_s_100hz`` (the Gymnasium environments, :func:`_rl_env_steps_per_s`),
``peak_memory_mb_n10000``, ``compile_s``, ``cached_start_s``, and ``flop_per_step_estimate`` /
``fraction_of_peak``. ``--quick`` shortens every measurement (and extrapolates the Monte Carlo
from 40 runs, saying so).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FLOP_PER_STEP", "peak_rss_mb", "run_bench"]

_CONTROLLERS = ("adaptive_st", "hinf", "pid", "lqg", "cascaded_pid")

FLOP_PER_STEP: dict[str, int] = {
    # counted from the kernels' source; a transcendental (sin, cos, atan2, asin, sqrt, exp, pow)
    # is counted as 20 FLOP, a normal draw (ziggurat) as 10
    "plant derivative x 8 (two RK4 steps, 4 stages each)": 8 * 200,
    "RK4 stage and combination arithmetic x 2": 2 * 220,
    "controller update (adaptive_st incl. Phi^-1, actuator inverse, adaptation)": 450,
    "sensors: Euler angles, 2 Gauss-Markov drifts, 12 white noises (18 normal draws)": 320,
    "disturbances, reference, saturation, termination checks": 80,
    "online metrics (4 windows x 4 channels, 2 events)": 150,
}
"""An estimate of floating-point operations per control step (about 3000)."""


def _experiment_scenario(controller: str, duration_s: float | None = None, estimator: str | None = None):
    from .experiments.jin2017 import _default_scenario_path, experiment_table, shorten
    from .sim.scenario import scenario_from_table

    table = experiment_table(controller)
    if duration_s is not None:
        shorten(table, duration_s)
    if estimator is not None:  # the flight sensors (mocap) and this estimator ("eskf@500": its filter rate)
        kind, _, rate = estimator.partition("@")
        table["sensors"] = {"kind": "flight"}
        table["estimator"] = {"kind": kind, **({"filter_rate_hz": float(rate)} if rate else {})}
    return scenario_from_table(table, base_dir=_default_scenario_path().parent)


def _packed(s, controller, seed: int = 1):
    from .sim.run import initial_state
    from .sim.scenario import build_disturbances
    from .sim.simulator import pack_run, run_streams

    disturbances = build_disturbances(s.disturbance_specs)
    streams, _ = run_streams(np.random.default_rng(seed), len(disturbances.members))
    return pack_run(
        s.vehicle, s.sensors, disturbances, s.reference, initial_state(s), s.sim, streams,
        mount=s.mount, limits=s.limits, signal_names=tuple(controller.signal_names), estimator=s.estimator,
        trajectory=s.trajectory, position_gains=s.position_gains, nominal_model=s.controller_model,
    )  # fmt: skip


def _single_compiled(controller: str, duration_s: float, repeats: int = 2, estimator: str | None = None) -> float:
    """Best steps/s of one vehicle over the experiment with the loop compiled (no trajectory kept);
    with ``estimator``, on the flight sensors through it."""
    return _best_steps_per_s(_experiment_scenario(controller, duration_s, estimator), repeats)


def _single_file(path: Path, repeats: int = 2) -> float:
    """Best control steps/s of one vehicle flying a shipped scenario with the loop compiled."""
    from .sim.scenario import load_scenario

    return _best_steps_per_s(load_scenario(path), repeats)


def _best_steps_per_s(s, repeats: int) -> float:
    """Best control steps/s of scenario ``s`` flown whole with the loop compiled (nothing logged)."""
    from .params import new_records
    from .sim.kernels import advance_for
    from .sim.loop import LOG_ROW
    from .sim.run import build_controller

    ctrl = build_controller(s)
    advance = advance_for(ctrl)
    best = 0.0
    for _ in range(repeats + 1):  # the first call loads the compiled code
        run = _packed(s, ctrl)
        ctrl.reset()
        sig = np.zeros(len(ctrl.signal_names))
        log, sig_log = new_records(LOG_ROW, 1), np.zeros((1, sig.size))
        n = int(run.n_ctrl)
        t0 = time.perf_counter()
        advance(run, ctrl.params, ctrl.state, sig, 0, n, n, 0, log, sig_log, 0)
        best = max(best, n / (time.perf_counter() - t0))
    return best


class _Hold:
    """The cheapest Python controller: the hover command, held (what the plant side costs)."""

    signal_names: tuple[str, ...] = ()

    def __init__(self, command: np.ndarray, rate_hz: float):
        self.command, self.rate_hz = command, rate_hz

    def reset(self, rng) -> None:
        pass

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        return self.command

    def signals(self) -> np.ndarray:
        return np.zeros(0)


class _Wrapped:
    """A compiled kind called through the Python protocol, as a user's own controller would be."""

    def __init__(self, inner):
        self.inner, self.rate_hz, self.signal_names = inner, inner.rate_hz, inner.signal_names

    def reset(self, rng) -> None:
        self.inner.reset(rng)

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        return self.inner.update(t_s, y, ref)

    def signals(self) -> np.ndarray:
        return self.inner.signals()


def _python_controllers(duration_s: float) -> dict[str, float]:
    """Steps/s of Python objects of the Controller protocol, called once per period."""
    from .dynamics.trim import trim
    from .sim.run import build_controller, run_scenario

    out = {}
    s = _experiment_scenario("adaptive_st", duration_s)
    op = trim(s.vehicle, s.mount)
    for name, ctrl in (
        ("hold_hover_command", _Hold(op.command, s.sim.control_rate_hz)),
        ("adaptive_st_wrapped", _Wrapped(build_controller(s))),
        ("cascaded_pid_wrapped", _Wrapped(build_controller(_experiment_scenario("cascaded_pid", duration_s)))),
    ):
        run_scenario(s, controller=ctrl)  # loads the compiled plant side
        t0 = time.perf_counter()
        run_scenario(s, controller=ctrl, stride=10**9)
        out[name] = duration_s * s.sim.control_rate_hz / (time.perf_counter() - t0)
    return out


def _robustness_uncertain():
    from .sweep import load_sweep

    path = Path(__file__).resolve().parents[2] / "sweeps" / "jin2017_robustness.toml"
    if path.is_file():
        return load_sweep(path).uncertain
    from .sim.batch import Uncertain

    return (Uncertain("thrust_coeff", "uniform", low=0.7, high=1.3), Uncertain("mass", "uniform", low=0.8, high=1.2))


def _batched(n: int, duration_s: float, workers: int | None = None) -> dict[str, float]:
    """Vehicle-steps/s of a batch of ``n`` sampled vehicles flying ``duration_s`` each."""
    from .sim.batch import sample_runs, simulate_batch

    s = _experiment_scenario("adaptive_st", duration_s)
    runs = sample_runs(_robustness_uncertain(), 1, range(n))
    simulate_batch(s, runs.iloc[:2], workers=workers)  # loads the compiled code
    t0 = time.perf_counter()
    out = simulate_batch(s, runs, workers=workers)
    wall = time.perf_counter() - t0
    steps = float(np.sum(np.round(out.rows["t_end_s"].to_numpy() * s.sim.control_rate_hz)))
    return {"vehicle_steps_per_s": steps / wall, "wall_s": wall, "steps": steps}


def _setup_and_collection(n: int) -> dict[str, float]:
    """Microseconds per vehicle of what a batch does besides flying: a batch of ``n`` vehicles
    flying one control period (set-up: factors, checks, trim, streams, resets; the flight's one
    step; the rows), and the sampling of their factors and seeds (:func:`sample_runs`)."""
    from .sim.batch import sample_runs, simulate_batch

    s = _experiment_scenario("adaptive_st", 1.0 / 500.0)
    uncertain = _robustness_uncertain()
    sample_runs(uncertain, 1, range(2))
    t0 = time.perf_counter()
    runs = sample_runs(uncertain, 1, range(n))
    sampling = time.perf_counter() - t0
    simulate_batch(s, runs.iloc[:2], workers=1)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        simulate_batch(s, runs, workers=1)
        best = min(best, time.perf_counter() - t0)
    return {"batch_us_per_vehicle": 1e6 * best / n, "sampling_us_per_run": 1e6 * sampling / n}


def _worker_scaling(n: int, duration_s: float, pairs: int = 3) -> dict[str, float]:
    """Vehicle-steps/s of one batch on one worker and on every usable core, the best of ``pairs``
    alternated runs each, and their ratio. On a shared machine a run on every core has no idle
    core to absorb another process, while a one-worker run has: single pairs understate the
    scaling (one to two tenths at 2 cores), the best of each does not."""
    from ._threads import usable_cores

    cores = usable_cores()
    one = every = 0.0
    for _ in range(pairs):
        one = max(one, _batched(n, duration_s, workers=1)["vehicle_steps_per_s"])
        every = max(every, _batched(n, duration_s, workers=cores)["vehicle_steps_per_s"])
    return {"workers": cores, "one_worker": one, "all_workers": every, "ratio": every / one}


def _monte_carlo(n_runs: int) -> float:
    """Wall seconds of ``n_runs`` full 200 s experiments (adaptive_st, sampled vehicles)."""
    return _batched(n_runs, 200.0)["wall_s"]


def _child(code: str, env: dict[str, str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env)
    return time.perf_counter() - t0, proc.stdout.strip()


_FIRST_RUN = (
    "from tricopter.bench import _experiment_scenario;from tricopter.sim.run import run_scenario;"
    "run_scenario(_experiment_scenario('{kind}', 0.01))"
)


def _compile_and_cached_start() -> tuple[float, float]:
    """(seconds for a process with an empty cache to compile and run, the same with the cache)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "TRICOPTER_CACHE_DIR": cache}
        env.pop("NUMBA_CACHE_DIR", None)
        code = _FIRST_RUN.format(kind="adaptive_st")
        cold, _ = _child(code, env)
        warm, _ = _child(code, env)
    return cold, warm


def peak_rss_mb() -> float:
    """This process's peak resident memory (MB) since it started its program: Linux's ``VmHWM``.
    ``getrusage``'s ``ru_maxrss`` survives ``exec``, so a child started from a large parent
    reports the parent's size; elsewhere it is the fallback."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _peak_memory_mb(n: int, duration_s: float) -> float:
    """Peak resident memory (MB) of a process flying a batch of ``n`` vehicles for ``duration_s``.
    A child that compiles peaks at about 660 MB for the compiler alone (270 MB with the cache), so
    a first child flies two vehicles (and fills the cache) before the measured one starts."""
    _child("from tricopter.bench import _batched;_batched(2, 0.002);print(0)", dict(os.environ))
    code = f"from tricopter.bench import _batched, peak_rss_mb;_batched({n}, {duration_s});print(peak_rss_mb())"
    _, out = _child(code, dict(os.environ))
    return float(out.splitlines()[-1])


def _machine_peak_gflops() -> dict[str, Any]:
    cores = os.cpu_count() or 1
    mhz, flags = None, ""
    try:
        text = Path("/proc/cpuinfo").read_text()
        for line in text.splitlines():
            if line.startswith("cpu MHz") and mhz is None:
                mhz = float(line.split(":")[1])
            if line.startswith("flags") and not flags:
                flags = line
    except OSError:
        pass
    per_cycle = 32 if " avx512f" in flags else 16 if " fma" in flags else 8  # double precision, FMA counted as 2
    ghz = (mhz or 2500.0) / 1000.0
    return {"cores": cores, "ghz": ghz, "dp_flop_per_cycle_per_core": per_cycle, "peak_gflops": cores * ghz * per_cycle}


def _sitl_frames_per_s(n_frames: int) -> dict[str, float]:
    """Frames/s of the ArduPilot bridge alone on ``scenarios/sitl_tri.toml`` hovering at 1 kHz:
    ``in_process`` (parse, step, reply: :meth:`~tricopter.sitl.bridge.Bridge.handle`) and
    ``loopback`` (a peer in another process sending each frame over UDP and waiting for its reply,
    as ArduPilot does in lockstep)."""
    import struct

    from .sitl.serve import load_sitl_scenario

    path = Path(__file__).resolve().parents[2] / "scenarios" / "sitl_tri.toml"
    if not path.is_file():
        return {}
    from .sitl.bridge import free_instance
    from .sitl.serve import bridge_for

    scenario = load_sitl_scenario(path)
    pwm = [1600, 1600, 0, 1600, 0, 0, 1450] + [0] * 9
    frames = [struct.pack("<HHI16H", 18458, 1000, i, *pwm) for i in range(1, n_frames + 2)]
    bridge = bridge_for(scenario)
    bridge.handle(frames[0])  # compile
    t0 = time.perf_counter()
    for f in frames[1:]:
        bridge.handle(f)
    in_process = n_frames / (time.perf_counter() - t0)
    code = (
        "import socket,struct,sys,time\n"
        "s=socket.socket(socket.AF_INET,socket.SOCK_DGRAM);s.settimeout(5);a=('127.0.0.1',int(sys.argv[1]))\n"
        f"pwm={pwm!r};n={n_frames}\n"
        "fs=[struct.pack('<HHI16H',18458,1000,i,*pwm) for i in range(1,n+2)]\n"
        "s.sendto(fs[0],a);s.recvfrom(4096);t=time.perf_counter()\n"
        "for f in fs[1:]:\n s.sendto(f,a);s.recvfrom(4096)\n"
        "print(n/(time.perf_counter()-t))\n"
    )
    bridge = bridge_for(scenario, instance=free_instance())
    bridge.open()
    peer = subprocess.Popen([sys.executable, "-c", code, str(bridge.port)], stdout=subprocess.PIPE, text=True)
    bridge.serve(max_frames=n_frames + 1)
    bridge.close()
    loopback = float(peer.communicate(timeout=120)[0].strip() or "nan")
    return {"in_process": in_process, "loopback": loopback}


def _rl_env_steps_per_s(seconds: float) -> dict[str, Any]:
    """Env-steps/s of the RL environments at 100 Hz (5 control periods of 2 ms, 10 plant steps
    each), attitude mode, zero actions (the wind blows the vehicles away and they are reset,
    resets included): the single ``HoverEnv`` and the vector env at N = 1, 64, 1024, 8192, on
    ``scenarios/rl/hover.toml`` (flight sensors through the ESKF) and ``hover_direct.toml`` (their
    direct readings). Empty without Gymnasium."""
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        return {}
    from .rl.core import DEFAULT_SCENARIO
    from .rl.hover import HoverEnv
    from .rl.vector import VectorHoverEnv

    def rate(step, n: int) -> float:
        step()  # compiled and warm
        done, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            step()
            done += n
        return done / (time.perf_counter() - t0)

    out: dict[str, Any] = {}
    for name, path in (("eskf", DEFAULT_SCENARIO), ("direct", DEFAULT_SCENARIO.with_name("hover_direct.toml"))):
        env = HoverEnv(path, action_mode="attitude")
        env.reset(seed=0)
        zero = np.zeros(4, dtype=np.float32)

        def single(env=env, zero=zero):
            _, _, term, trunc, _ = env.step(zero)
            if term or trunc:
                env.reset()

        per = {"single_env": rate(single, 1)}
        for n in (1, 64, 1024, 8192):
            venv = VectorHoverEnv(n, path, action_mode="attitude")
            venv.reset(seed=0)
            zeros = np.zeros((n, 4), dtype=np.float32)
            per[str(n)] = rate(lambda venv=venv, zeros=zeros: venv.step(zeros), n)
            venv.close()
        out[name] = per
    return out


def _identify_log(duration_s: float) -> dict[str, float]:
    """Wall seconds to identify the jin2017 vehicle from a ``duration_s`` flight of
    ``scenarios/sysid_doublets.toml`` (its steps beyond the end left out), starting from
    ``scenarios/vehicles/jin2017_guess.toml``: reading the run directory and the fit; and the
    largest error of b, J_xx, J_yy, J_zz and the motor time constant (%)."""

    from .identify import identify, read_log
    from .identify.fit import UNKNOWNS
    from .params import load_vehicle, read_toml
    from .sim.run import run_scenario
    from .sim.scenario import scenario_from_table

    root = Path(__file__).resolve().parents[2] / "scenarios"
    table = read_toml(root / "sysid_doublets.toml")
    table["duration_s"] = duration_s
    table["reference"]["steps"] = [st for st in table["reference"]["steps"] if st["time_s"] < duration_s]
    result = run_scenario(scenario_from_table(table, base_dir=root))
    start = load_vehicle(root / "vehicles" / "jin2017_guess.toml")
    truth = load_vehicle("jin2017")
    with tempfile.TemporaryDirectory() as tmp:
        result.save(tmp)
        t0 = time.perf_counter()
        ident = identify(read_log(tmp), start)
        wall = time.perf_counter() - t0
    worst = max(
        abs(ident.estimate(u.name).value / u.get(truth) - 1.0)
        for u in UNKNOWNS
        if u.name in ("b", "J_xx", "J_yy", "J_zz", "tau_motor")
    )
    return {
        "log_s": duration_s,
        "wall_s": wall,
        "worst_error_pct": 100.0 * worst,
        "flights_of_the_log": ident.evaluations,
    }


def run_bench(quick: bool = False) -> dict[str, Any]:
    """Measure and return the benchmark figures (see the module docstring)."""
    import numba

    single_s = 20.0 if quick else 200.0
    single = {c: _single_compiled(c, single_s) for c in _CONTROLLERS}
    python = _python_controllers(2.0 if quick else 20.0)
    estimators = ("none", "complementary", "eskf", "eskf@500")
    flight = {
        e.replace("@500", "_at_imu_rate"): _single_compiled("adaptive_st", single_s, estimator=e) for e in estimators
    }
    circle = Path(__file__).resolve().parents[2] / "scenarios" / "circle_eskf.toml"
    if circle.is_file():
        flight["eskf_position_loop_circle"] = _single_file(circle)
    sizes = {1: 200.0, 100: 20.0, 1000: 2.0, 10000: 1.0}
    if quick:
        sizes = {1: 20.0, 100: 2.0, 1000: 0.4, 10000: 0.1}
    batched = {str(n): _batched(n, d) for n, d in sizes.items()}
    setup = _setup_and_collection(500 if quick else 5000)
    scaling = _worker_scaling(500 if quick else 1000, 1.0 if quick else 2.0)
    sitl = _sitl_frames_per_s(20_000 if quick else 100_000)
    rl = _rl_env_steps_per_s(0.5 if quick else 3.0)
    mc_runs = 40 if quick else 1000
    mc = _monte_carlo(mc_runs) * (1000 / mc_runs)
    peak_mb = _peak_memory_mb(10000, 0.1 if quick else 1.0)
    ident = _identify_log(20.0 if quick else 60.0)
    compile_s, cached_s = _compile_and_cached_start()
    machine = _machine_peak_gflops()
    flop = sum(FLOP_PER_STEP.values())
    best_batched = max(b["vehicle_steps_per_s"] for b in batched.values())
    return {
        "scenario": "scenarios/jin2017_experiment.toml (500 Hz control, RK4 2 x 1 ms, test-bed noise)",
        "quick": quick,
        "numba": numba.__version__,
        "single_steps_per_s": single,
        "python_controller_steps_per_s": python,
        "flight_sensors_steps_per_s": flight,
        "eskf_share_of_a_step": 1.0 - flight["eskf"] / flight["none"],
        "eskf_share_of_a_step_at_imu_rate": 1.0 - flight["eskf_at_imu_rate"] / flight["none"],
        "setup_and_collection": setup,
        "worker_scaling": scaling,
        "batched_vehicle_steps_per_s": {n: b["vehicle_steps_per_s"] for n, b in batched.items()},
        "batched_detail": batched,
        "sitl_bridge_frames_per_s": sitl,
        "rl_env_steps_per_s_100hz": rl,
        "monte_carlo_1000x200s_wall_s": mc,
        "monte_carlo_measured_runs": mc_runs,
        "peak_memory_mb_n10000": peak_mb,
        "identify": ident,
        "compile_s": compile_s,
        "cached_start_s": cached_s,
        "flop_per_step_estimate": flop,
        "flop_breakdown": FLOP_PER_STEP,
        "machine": machine,
        "fraction_of_peak": best_batched * flop / (machine["peak_gflops"] * 1e9),
        "targets": {
            "single_adaptive_st_steps_per_s": 1_000_000,
            "batched_vehicle_steps_per_s": 3_500_000,
            "monte_carlo_1000x200s_wall_s": 30.0,
            "peak_memory_mb_n10000": 400.0,
            "batch_us_per_vehicle": 20.0,
            "worker_scaling_ratio": 1.9,
            "eskf_share_of_a_step": 0.2,
            "flight_sensors_eskf_steps_per_s": 800_000,
            "cached_start_s": 2.0,
            "sitl_bridge_frames_per_s": 20_000,
            "rl_env_steps_per_s_100hz_eskf_n1024": 200_000,
            "rl_env_steps_per_s_100hz_direct_n1024": 400_000,
            "identify_60s_log_wall_s": 60.0,
        },
    }


def format_bench(result: dict[str, Any]) -> str:
    """The human-readable report of :func:`run_bench`."""
    lines = [f"tricopter bench ({'quick' if result['quick'] else 'full'}; {result['scenario']})"]
    lines.append("single vehicle, the loop compiled:")
    for c, v in result["single_steps_per_s"].items():
        lines.append(f"  {c:<13} {v:12,.0f} steps/s")
    lines.append("a Python controller through the protocol loop (called once per period):")
    for c, v in result["python_controller_steps_per_s"].items():
        lines.append(f"  {c:<21} {v:12,.0f} steps/s")
    lines.append("adaptive_st on the flight sensors (mocap), by estimator (steps of 2 ms = 2 plant steps):")
    for e, v in result["flight_sensors_steps_per_s"].items():
        lines.append(f"  {e:<13} {v:12,.0f} steps/s ({2 * v:,.0f} plant steps/s)")
    lines.append(
        f"  the ESKF's share of a step: {100 * result['eskf_share_of_a_step']:.0f} % at its default rate, "
        f"{100 * result['eskf_share_of_a_step_at_imu_rate']:.0f} % at the IMU rate"
    )
    lines.append("batched (adaptive_st, sampled vehicles, all cores, setup included):")
    for n, v in result["batched_vehicle_steps_per_s"].items():
        lines.append(f"  N = {n:>5}     {v:12,.0f} vehicle-steps/s")
    sc = result["worker_scaling"]
    lines.append(
        f"  {sc['workers']} workers / 1: {sc['ratio']:.2f}x ({sc['all_workers']:,.0f} / {sc['one_worker']:,.0f})"
    )
    su = result["setup_and_collection"]
    lines.append(
        f"  per vehicle besides flying: {su['batch_us_per_vehicle']:.1f} us (set-up, one step, its row); "
        f"sampling its factors {su['sampling_us_per_run']:.2f} us"
    )
    for k, v in result.get("sitl_bridge_frames_per_s", {}).items():
        lines.append(f"ArduPilot bridge alone ({k}): {v:12,.0f} frames/s")
    for name, per in result.get("rl_env_steps_per_s_100hz", {}).items():
        sizes = ", ".join(f"N={n} {v:,.0f}" for n, v in per.items() if n != "single_env")
        lines.append(f"RL env-steps/s at 100 Hz ({name}): single env {per['single_env']:,.0f}; vector {sizes}")
    extra = "" if result["monte_carlo_measured_runs"] == 1000 else f" (from {result['monte_carlo_measured_runs']} runs)"
    lines.append(f"Monte Carlo 1000 x 200 s: {result['monte_carlo_1000x200s_wall_s']:.1f} s{extra}")
    lines.append(f"peak memory at N = 10000: {result['peak_memory_mb_n10000']:.0f} MB")
    ident = result.get("identify")
    if ident:
        lines.append(
            f"identify a {ident['log_s']:.0f} s log (sysid_doublets, from jin2017_guess): {ident['wall_s']:.1f} s, "
            f"{ident['flights_of_the_log']} flights of the log, worst of b, J, tau_motor "
            f"{ident['worst_error_pct']:.2f} %"
        )
    lines.append(
        f"first run with empty cache {result['compile_s']:.1f} s; cached start {result['cached_start_s']:.2f} s"
    )
    m = result["machine"]
    lines.append(
        f"~{result['flop_per_step_estimate']} FLOP/step: {100 * result['fraction_of_peak']:.2f} % of the "
        f"{m['peak_gflops']:.0f} GFLOP/s peak ({m['cores']} cores x {m['ghz']:.2f} GHz x "
        f"{m['dp_flop_per_cycle_per_core']})"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    print(json.dumps(run_bench(quick="--quick" in sys.argv), indent=2))
