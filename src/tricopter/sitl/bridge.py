"""The bridge: ArduPilot's servo frames step the TRUE vehicle, its state goes back, in lockstep.

One frame (:mod:`tricopter.sitl.protocol`) is one physics step of ``1 / frame_rate``: the PWM
becomes the plant's command (:func:`~tricopter.sitl.pwm.command_from_pwm_into`), the loop's own
period (:func:`~tricopter.sim.loop.fly_period`: disturbances, wind, RK4 sub-steps, ground
contact, termination, the log) flies it, and :func:`sitl_frame_into` writes what ArduPilot reads,
in its frames (world north-east-down from the home point, body forward-right-down):

- ``gyro``: the body rates at the end of the step, ``(p, -q, -r)`` of ours (FLU to FRD);
- ``accel_body``: the mean specific force over the step, ``R(q_mid)^T ((v1 - v0) / T - g_W)``
  (FRD; ``q_mid`` the attitude half-way through it: the flight sensors' IMU,
  :func:`~tricopter.rotation.specific_force_body_core`): what an IMU measures (at rest
  ``[0, 0, -g]``), never the acceleration;
- ``position`` and ``velocity``: ours (ENU) as north ``y``, east ``x``, down ``-z``;
- ``quaternion``: body FRD to NED, ``q_NED_ENU (x) q_WB (x) q_FLU_FRD``;
- ``timestamp``: the physics time, one step per frame.

The peer can send anything. :class:`Bridge` answers a repeated frame count with the same reply
without stepping; steps over missed frames (holding the new command) when the count jumps ahead
by at most ``max_frame_jump``, and after a longer gap steps that one frame and goes on from its
count (a ``resync``: such a gap is lost datagrams or another sender, never ArduPilot restarting);
answers a count behind the last one with the last reply (``stale``: a late datagram) unless it is
a restart's, at most :data:`RESTART_COUNT` (ArduPilot starts counting again from 0), which starts
a new segment of the log from the initial state; keeps each segment's first frame rate as its
physics step (the interface leaves the step to the physics, and ArduPilot takes its clock from the
replies' timestamps), counting the frames whose rate changed; counts and ignores datagrams that
are not frames; and ends cleanly when no frame has come for ``timeout_s`` (``wait_s`` before the
first one: ``peer_timeout``, however much else arrives), when interrupted, or when the physics
ends the run (``ground_impact``, ``attitude_limit``, a non-finite state).

Memory and saving stay bounded whatever the peer does: at most :data:`MAX_SEGMENTS` segments are
kept (when another starts, the shortest finished one, the oldest of equals, is dropped and counted),
and a segment's log grows in chunks from a few hundred rows.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..params import new_records
from ..rotation import quat_midpoint_core, quat_mul_core, specific_force_body_core
from ..sim.loop import GOING_ON, LOG_ROW, REASONS, final_row, fly_period
from ..sim.results import SimResult
from ..sim.sitl_table import SitlConfig
from ..state import P_W, Q_WB, V_W, W_B
from .protocol import FRAME_16, FRAME_32, MAGIC_16, MAGIC_32, format_reply
from .pwm import command_from_pwm_into

__all__ = [
    "BASE_PORT",
    "MAX_SEGMENTS",
    "OUT_SIZE",
    "RESTART_COUNT",
    "Bridge",
    "BridgeStats",
    "free_instance",
    "sitl_frame_into",
]

BASE_PORT = 9002
"""ArduPilot sends instance ``N``'s frames to UDP ``9002 + 10 N``."""
OUT_SIZE = 17
"""``[t, gyro (3), accel (3), position (3), velocity (3), quaternion (4)]``."""
_P, _V, _Q, _W = P_W.start, V_W.start, Q_WB.start, W_B.start
_H = math.sqrt(0.5)
_FIRST_CHUNK_ROWS = 256
_CHUNK_ROWS = 20_000
RESTART_COUNT = 10
"""A frame count behind the last one and at most this is a restart of ArduPilot (which counts from
0 again); a larger one is a late datagram."""
MAX_SEGMENTS = 16
"""Segments kept (and saved): when another starts, the shortest finished one (the oldest of equals)
is dropped, so that a peer restarting on every other frame costs bounded memory and saving."""


def free_instance(address: str = "127.0.0.1", first: int = 50, last: int = 200) -> int:
    """An instance ``N`` in ``[first, last)`` whose UDP port ``9002 + 10 N`` is free now."""
    for n in range(first, last):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind((address, BASE_PORT + 10 * n))
            return n
        except OSError:
            continue
        finally:
            s.close()
    raise OSError(f"no free UDP port for instances {first}-{last - 1} on {address}")


@nb.njit(cache=True, error_model="numpy")
def sitl_frame_into(runs, sps, pwm, sig, k, stride, log, sig_log, row, home, out):
    """Fly frame ``k`` of ``runs[0]`` with ArduPilot's ``pwm`` (µs) and write its reply values
    into ``out`` (:data:`OUT_SIZE`, the module docstring's frames; position from ``home``, W).
    The run and the :data:`~tricopter.sitl.pwm.SITL` record come as one-element arrays
    (``runs``, ``sps``): a record argument costs numba tens of microseconds to type per call, an
    array well under one.

    Returns
    -------
    reason : int
        -1 while the run goes on, else an index of :data:`~tricopter.sim.loop.REASONS`.
    t_end : float
    row : int
    """
    run, sp = runs[0], sps[0]
    command_from_pwm_into(sp, pwm, run.u)
    for i in range(sig.shape[0]):
        sig[i] = pwm[i]
    for i in range(3):
        out[10 + i] = run.x[_V + i]  # the velocity and attitude before the step (scratch)
    for i in range(4):
        out[13 + i] = run.x[_Q + i]
    reason, t_end, row = fly_period(run, sig, k, stride, log, sig_log, row)
    x = run.x
    T = run.t_ctrl_s
    w, qx, qy, qz = x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3]
    mw, mx, my, mz = quat_midpoint_core(out[13], out[14], out[15], out[16], w, qx, qy, qz)
    bx, by, bz = specific_force_body_core(
        mw,
        mx,
        my,
        mz,
        (x[_V] - out[10]) / T,
        (x[_V + 1] - out[11]) / T,
        (x[_V + 2] - out[12]) / T,
        run.vehicle.gravity_mps2,
    )  # FLU; fmt: skip
    out[0] = t_end
    out[1], out[2], out[3] = x[_W], -x[_W + 1], -x[_W + 2]
    out[4], out[5], out[6] = bx, -by, -bz
    out[7], out[8], out[9] = x[_P + 1] - home[1], x[_P] - home[0], -(x[_P + 2] - home[2])
    out[10], out[11], out[12] = x[_V + 1], x[_V], -x[_V + 2]
    # q_NED_FRD = q_NED_ENU (x) q_WB (x) q_FLU_FRD, q_NED_ENU = [0, 1/sqrt2, 1/sqrt2, 0], q_FLU_FRD = [0, 1, 0, 0]
    a0, a1, a2, a3 = quat_mul_core(0.0, _H, _H, 0.0, w, qx, qy, qz)
    out[13], out[14], out[15], out[16] = quat_mul_core(a0, a1, a2, a3, 0.0, 1.0, 0.0, 0.0)
    if out[13] < 0.0:  # the same rotation with w >= 0
        for i in range(13, 17):
            out[i] = -out[i]
    for i in range(OUT_SIZE):  # ArduPilot's scanner has no NaN (the run has ended on it anyway)
        if not math.isfinite(out[i]):
            out[i] = 0.0
    return reason, t_end, row


@dataclass
class BridgeStats:
    """What the peer did: frames stepped, duplicates answered, late frames (``stale``), frames
    missed and stepped over, gaps too long to step (``resyncs``), restarts, frames whose rate
    changed from the one before, datagrams that were not frames (by reason), segments of the log
    started and dropped (with their frames)."""

    frames: int = 0
    duplicates: int = 0
    stale: int = 0
    missed: int = 0
    resyncs: int = 0
    restarts: int = 0
    rate_changes: int = 0
    segments_started: int = 0
    segments_dropped: int = 0
    frames_dropped: int = 0
    not_frames: dict[str, int] = field(default_factory=dict)
    send_errors: int = 0
    first_frame_wall_s: float | None = None
    last_frame_wall_s: float | None = None
    sim_time_s: float = 0.0

    def as_dict(self) -> dict:
        wall = (
            self.last_frame_wall_s - self.first_frame_wall_s
            if self.first_frame_wall_s is not None and self.last_frame_wall_s is not None
            else 0.0
        )
        return {
            "frames": self.frames,
            "duplicates": self.duplicates,
            "stale": self.stale,
            "missed": self.missed,
            "resyncs": self.resyncs,
            "restarts": self.restarts,
            "rate_changes": self.rate_changes,
            "segments_started": self.segments_started,
            "segments_dropped": self.segments_dropped,
            "frames_dropped": self.frames_dropped,
            "not_frames": dict(self.not_frames),
            "send_errors": self.send_errors,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": wall,
            "real_time_factor": self.sim_time_s / wall if wall > 0 else None,
        }


class _Segment:
    """One stretch of physics from the initial state (a new one on every peer restart), the
    ``number``-th the bridge started, stepping ``1 / rate_hz``."""

    def __init__(self, make_run, rate_hz: int, log_rate_hz: float, n_signals: int, number: int):
        self.number = number
        packed = make_run(rate_hz)
        self.runs = np.zeros(1, dtype=packed.dtype).view(np.recarray)
        self.runs[0] = packed
        self.run = self.runs[0]  # a view: what the compiled step changes
        self.runs_nd = self.runs.view(np.ndarray)  # numba types a plain array faster than a recarray
        self.rate_hz = rate_hz
        self.stride = max(1, round(rate_hz / log_rate_hz))
        self.k = 0
        self.last_count: int | None = None
        self.reply = b""
        self.reason = GOING_ON
        self.t_end = 0.0
        self.n_signals = n_signals
        self.sig = np.zeros(n_signals)  # this segment's last PWM (for its final row)
        self.result: SimResult | None = None
        self.chunks: list[tuple[np.ndarray, np.ndarray]] = []
        self._new_chunk(_FIRST_CHUNK_ROWS)

    def _new_chunk(self, rows: int) -> None:
        self.log = new_records(LOG_ROW, rows).view(np.ndarray)
        self.sig_log = np.zeros((rows, self.n_signals))
        self.row = 0
        self.full = rows - 2  # at this row the next period's and a final row might not fit
        self.chunks.append((self.log, self.sig_log))

    def room(self) -> None:
        """A new chunk when the next row might not fit (two rows: a period's and a final one);
        chunks grow fourfold up to ``_CHUNK_ROWS`` (a short segment costs little memory)."""
        if self.row >= self.full:
            self.chunks[-1] = (self.log[: self.row], self.sig_log[: self.row])
            self._new_chunk(min(4 * self.log.shape[0], _CHUNK_ROWS))

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        self.chunks[-1] = (self.log[: self.row], self.sig_log[: self.row])
        logs = [c[0] for c in self.chunks]
        sigs = [c[1] for c in self.chunks]
        return np.concatenate(logs), np.concatenate(sigs)


class Bridge:
    """Serve ArduPilot's JSON interface with a packed truth plant (see the module docstring).

    Parameters
    ----------
    make_run : callable
        ``make_run(frame_rate_hz) -> RUN record`` at the initial state (the scenario's TRUE
        vehicle, disturbances and wind; its own random streams), for every new segment.
    sitl : SitlConfig
    sitl_record : numpy.record
        :data:`~tricopter.sitl.pwm.SITL` of ``sitl`` for the vehicle.
    home_m : array_like, shape (3,)
        The position (W) reported as ArduPilot's home (the initial position).
    address : str
    instance : int
        ArduPilot's ``-I``: the bridge listens on UDP ``9002 + 10 instance``.
    n_channels : int
        PWM channels logged (``pwm1_us`` ...).
    """

    def __init__(self, make_run, sitl: SitlConfig, sitl_record, home_m, address: str = "127.0.0.1", instance: int = 0,
                 n_channels: int = 16):  # fmt: skip
        self.make_run = make_run
        self.sitl = sitl
        self.sps = np.zeros(1, dtype=sitl_record.dtype).view(np.recarray)
        self.sps[0] = sitl_record
        self.sps = self.sps.view(np.ndarray)
        self.home = np.asarray(home_m, dtype=float)
        self.address, self.port = address, BASE_PORT + 10 * instance
        self.signal_names = tuple(f"pwm{i + 1}_us" for i in range(n_channels))
        self.stats = BridgeStats()
        self.segments: list[_Segment] = []
        self.last_rate_hz: int | None = None
        self.termination = "interrupted"
        self.out = np.zeros(OUT_SIZE)
        self.pwm = np.zeros(32)
        self.sig = np.zeros(n_channels)
        self.sock: socket.socket | None = None

    def warm_up(self) -> None:
        """Compile (or load) the frame step before any peer waits for it: one frame on a scratch
        segment, forgotten with its counts."""
        self.handle(FRAME_16.pack(MAGIC_16, 1000, 1, *([0] * 16)))
        self.segments.clear()
        self.stats = BridgeStats()
        self.last_rate_hz = None

    # -- the socket -----------------------------------------------------------------------
    def open(self) -> tuple[str, int]:
        """Bind the UDP socket (raises OSError with the reason when the port cannot be had)."""
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((self.address, self.port))
        return self.sock.getsockname()

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    # -- one datagram -----------------------------------------------------------------------
    def _not_frame(self, why: str) -> None:
        self.stats.not_frames[why] = self.stats.not_frames.get(why, 0) + 1

    def handle(self, data: bytes) -> bytes | None:
        """The reply to one datagram (``None``: not a frame, nothing to send), stepping the
        physics as the frame count says."""
        n = len(data)
        if n == FRAME_16.size:
            magic, channels = MAGIC_16, 16
        elif n == FRAME_32.size:
            magic, channels = MAGIC_32, 32
        else:
            self._not_frame("size")
            return None
        if int.from_bytes(data[0:2], "little") != magic:
            self._not_frame("magic")
            return None
        rate = int.from_bytes(data[2:4], "little")
        count = int.from_bytes(data[4:8], "little")
        if rate == 0:
            self._not_frame("frame_rate_0")
            return None
        seg = self.segments[-1] if self.segments else None
        if seg is not None and seg.reason != GOING_ON:
            return seg.reply  # the physics has ended: the last state, unchanged
        jump = 1
        if seg is not None and seg.last_count is not None:
            if count == seg.last_count:
                self.stats.duplicates += 1
                return seg.reply
            jump = (count - seg.last_count) & 0xFFFFFFFF  # the count wraps at 2^32
            if jump > 0x7FFFFFFF:  # behind the last frame
                if count > RESTART_COUNT:  # a late or reordered datagram: not a frame to fly
                    self.stats.stale += 1
                    return seg.reply
                self.stats.restarts += 1  # ArduPilot restarted: its count starts again near 0
                seg = None
            elif jump > self.sitl.max_frame_jump:  # not ArduPilot restarting: step this frame, go on
                self.stats.resyncs += 1
                jump = 1
        if rate != self.last_rate_hz:
            if self.last_rate_hz is not None:
                self.stats.rate_changes += 1  # the segment keeps its step (the module docstring)
            self.last_rate_hz = rate
        if seg is None:
            seg = self._new_segment(rate)
            jump = 1
        pwm = self.pwm
        pwm[:channels] = np.frombuffer(data, dtype="<u2", count=channels, offset=8)
        pwm[channels:] = 0.0
        self.stats.missed += jump - 1
        for _ in range(jump):
            seg.room()
            seg.reason, seg.t_end, seg.row = sitl_frame_into(
                seg.runs_nd, self.sps, pwm, self.sig, seg.k, seg.stride, seg.log, seg.sig_log, seg.row, self.home,
                self.out,
            )  # fmt: skip
            seg.k += 1
            seg.sig[:] = self.sig
            self.stats.frames += 1
            if seg.reason != GOING_ON:
                seg.room()
                seg.row = final_row(seg.run, self.sig, seg.reason, seg.t_end, seg.stride, seg.log, seg.sig_log, seg.row)
                break
        seg.last_count = count
        self.stats.sim_time_s = seg.t_end
        seg.reply = format_reply(self.out)
        return seg.reply

    def _new_segment(self, rate_hz: int) -> _Segment:
        """A segment from the initial state, after dropping the shortest finished one (the oldest
        of equals) when :data:`MAX_SEGMENTS` are kept already."""
        if len(self.segments) >= MAX_SEGMENTS:
            i = min(range(len(self.segments)), key=lambda j: (self.segments[j].k, j))
            gone = self.segments.pop(i)
            self.stats.segments_dropped += 1
            self.stats.frames_dropped += gone.k
        self.stats.segments_started += 1
        seg = _Segment(self.make_run, rate_hz, self.sitl.log_rate_hz, len(self.sig), self.stats.segments_started)
        self.segments.append(seg)
        return seg

    # -- the loop ---------------------------------------------------------------------------
    def serve(
        self,
        stop: Callable[[], bool] | None = None,
        progress: Callable[[BridgeStats], None] | None = None,
        max_frames: int | None = None,
    ) -> str:
        """Answer frames until no frame has come for ``timeout_s`` (``wait_s`` before the first;
        datagrams that are not frames do not count), ``stop()`` turns true, the physics ends the
        run, or ``max_frames`` have been stepped; returns the termination reason."""
        sock = self.sock
        if sock is None:
            raise RuntimeError("Bridge.serve: open() the socket first")
        sock.settimeout(0.2)
        started = time.monotonic()
        last_frame = None
        last_report = started
        recv, send, handle, monotonic = sock.recvfrom, sock.sendto, self.handle, time.monotonic
        wait_s, timeout_s = self.sitl.wait_s, self.sitl.timeout_s

        def silent(now: float) -> bool:
            return now - started > wait_s if last_frame is None else now - last_frame > timeout_s

        n = 0
        while True:
            n += 1
            if n % 256 == 0 or last_frame is None:  # the slow checks, not every frame
                if stop is not None and stop():
                    self.termination = "interrupted"
                    break
                now = monotonic()
                if progress is not None and now - last_report >= 2.0:
                    progress(self.stats)
                    last_report = now
                if silent(now):  # only datagrams that are not frames for too long
                    self.termination = "peer_timeout"
                    break
            try:
                data, peer = recv(4096)
            except TimeoutError:
                if stop is not None and stop():
                    self.termination = "interrupted"
                    break
                if silent(monotonic()):
                    self.termination = "peer_timeout"
                    break
                continue
            except OSError:  # e.g. ICMP port unreachable from a vanished peer, or the socket closed
                if self.sock is None or sock.fileno() < 0:
                    self.termination = "interrupted"
                    break
                continue
            reply = handle(data)
            if reply is None:
                if last_frame is not None and silent(monotonic()):
                    self.termination = "peer_timeout"
                    break
                continue
            last_frame = monotonic()
            if self.stats.first_frame_wall_s is None:
                self.stats.first_frame_wall_s = last_frame
            self.stats.last_frame_wall_s = last_frame
            try:
                send(reply, peer)
            except OSError:
                self.stats.send_errors += 1
            if self.segments[-1].reason != GOING_ON:
                self.termination = REASONS[self.segments[-1].reason]
                break
            if max_frames is not None and self.stats.frames >= max_frames:
                self.termination = "completed"
                break
        return self.termination

    def results(self) -> list[SimResult]:
        """Each segment's :class:`SimResult` (the last one ending with the bridge's termination);
        a segment is closed with its final row once, so calling this again gives the same."""
        from ..sim.simulator import result_from_log

        out = []
        for i, seg in enumerate(self.segments):
            if seg.result is None:
                last = i == len(self.segments) - 1
                if seg.reason == GOING_ON:  # a segment the peer left (restart) or the bridge's end
                    seg.room()
                    t_end = seg.k * seg.run.t_ctrl_s
                    seg.row = final_row(seg.run, seg.sig, REASONS.index("completed"), t_end, seg.stride, seg.log,
                                        seg.sig_log, seg.row)  # fmt: skip
                    reason = self.termination if last else "peer_restart"
                else:
                    reason, t_end = REASONS[seg.reason], seg.t_end
                log, sig_log = seg.rows()
                seg.result = result_from_log(seg.run, log, sig_log, self.signal_names, reason, t_end)
            out.append(seg.result)
        return out
