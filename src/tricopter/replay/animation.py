"""The replay as a GIF or an MP4 drawn with matplotlib: :class:`ReplayFigure`.

Left, the vehicle in 3-D (world ENU, z up): the body's three arms, the front rotors' discs
(blue) and the tail rotor's disc (red) turned by the logged tilt, each rotor's thrust as an arrow
along its axis scaled by its force (the length of the vehicle at the vehicle's weight), the path
so far, the trajectory (dashed) when the run had one, and the wind as a green arrow from the
vehicle (0.25 vehicle lengths per m/s), and a disturbance torque (a push, a fan) as a brown arrow
along its axis from the centre of mass (a vehicle length at the weight times the tail arm).
Right, the attitude with the tilt and the altitude, with a cursor at the frame's time. A vehicle
small against its path is drawn larger (the title says how much).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

from .flight import Flight
from .geometry import arrow_scales, disc_B, disc_radius_m, rotor_normals_B, to_world, vehicle_span_m

__all__ = ["ReplayFigure", "ffmpeg_available"]


class _PaletteGifWriter(PillowWriter):
    """Matplotlib's GIF writer, keeping each frame as the palette image the GIF will store (one
    byte a pixel, a third of the RGB frame it would keep until the end): the same file, in a third
    of the memory."""

    def grab_frame(self, **savefig_kwargs):
        super().grab_frame(**savefig_kwargs)
        frame = self._frames[-1]
        if frame.mode == "RGB":  # as Pillow's GIF encoder converts it when it saves
            from PIL import Image

            self._frames[-1] = frame.convert("P", palette=Image.Palette.ADAPTIVE)


def ffmpeg_available() -> bool:
    """Whether matplotlib can write MP4 here (an ``ffmpeg`` on the PATH)."""
    return shutil.which(matplotlib.rcParams["animation.ffmpeg_path"]) is not None


class ReplayFigure:
    """One figure redrawn frame by frame (see the module docstring).

    Parameters
    ----------
    flight : Flight
    size_px : tuple of int
        Width and height of every frame.
    """

    def __init__(self, flight: Flight, size_px: tuple[int, int] = (720, 405)):
        self.flight = f = flight
        g = f.vehicle.geometry
        self.dpi = 90
        self.fig = plt.figure(figsize=(size_px[0] / self.dpi, size_px[1] / self.dpi), dpi=self.dpi)
        grid = self.fig.add_gridspec(2, 2, width_ratios=(1.25, 1.0), left=0.0, right=0.98, bottom=0.11, top=0.9)
        self.ax = self.fig.add_subplot(grid[:, 0], projection="3d")
        self.ax_att = self.fig.add_subplot(grid[0, 1])
        self.ax_alt = self.fig.add_subplot(grid[1, 1], sharex=self.ax_att)
        # the view: the whole window's path, at least four vehicle lengths across
        points = f.path_W_m if f.reference_W_m is None else np.vstack([f.path_W_m, f.reference_W_m])
        lo, hi = points.min(axis=0), points.max(axis=0)
        size = vehicle_span_m(g)
        extent = float(np.max(hi - lo))
        half = 0.5 * max(extent + 2.0 * size, 4.0 * size)
        self.scale = max(1.0, extent / (8.0 * size))
        centre = 0.5 * (lo + hi)
        ax = self.ax
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1.0, 1.0, 1.0))
        ax.set_xlabel("x (m)", labelpad=-8)
        ax.set_ylabel("y (m)", labelpad=-8)
        ax.set_zlabel("z (m)", labelpad=-8)
        ax.tick_params(labelsize=7, pad=-2)
        ax.view_init(elev=22.0, azim=-60.0)
        if f.reference_W_m is not None:
            r = f.reference_W_m
            ax.plot(r[:, 0], r[:, 1], r[:, 2], "--", color="0.55", lw=1.0, label="trajectory")
        (self.trail,) = ax.plot([], [], [], color="C1", lw=1.2, label="path")
        (self.shadow,) = ax.plot([], [], [], color="0.75", lw=1.0)
        self.arms = [ax.plot([], [], [], color="k", lw=2.5)[0] for _ in range(3)]
        self.discs = [ax.plot([], [], [], color="C3" if i == 2 else "C0", lw=1.6)[0] for i in range(3)]
        self.thrusts = [ax.plot([], [], [], color="C4", lw=1.6)[0] for _ in range(3)]
        self.tips = [ax.plot([], [], [], "^", color="C4", ms=4)[0] for _ in range(3)]
        (self.wind,) = ax.plot([], [], [], color="C2", lw=2.0, label="wind")
        (self.torque,) = ax.plot([], [], [], color="C5", lw=2.5, label="disturbance torque")
        ax.legend(loc="upper left", fontsize=7, frameon=False)
        self.title = self.fig.suptitle("", fontsize=9)
        # the time series
        t = f.t_s
        s = f.series
        self.ax_att.plot(t, np.degrees(s["roll_rad"]), lw=1, label="roll")
        self.ax_att.plot(t, np.degrees(s["pitch_rad"]), lw=1, label="pitch")
        self.ax_att.plot(t, np.degrees(s["tilt_rad"]), lw=1, color="C3", label="tail tilt")
        self.ax_att.set_ylabel("deg", fontsize=8)
        self.ax_att.legend(fontsize=7, ncol=3, loc="upper right", frameon=False)
        self.ax_alt.plot(t, s["altitude_m"], lw=1, color="C1", label="altitude")
        self.ax_alt.plot(t, s["altitude_m"] + s["error_altitude_m"], "--", lw=1, color="0.5", label="set point")
        self.ax_alt.set_ylabel("m", fontsize=8)
        self.ax_alt.set_xlabel("t (s)", fontsize=8)
        self.ax_alt.legend(fontsize=7, loc="upper right", frameon=False)
        for a in (self.ax_att, self.ax_alt):
            a.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(5))
            a.tick_params(labelsize=7)
            a.grid(alpha=0.3)
        self.cursors = [a.axvline(t[0], color="k", lw=0.8) for a in (self.ax_att, self.ax_alt)]
        self._hubs = g.rotor_positions_B_m
        self._radius = disc_radius_m(g)
        self._arrows = arrow_scales(f.vehicle)
        self._z_floor = centre[2] - half

    def geometry(self, k: int) -> dict[str, np.ndarray]:
        """The drawn world points of frame ``k``: ``arms`` (3, 2, 3), ``discs`` (3, n, 3),
        ``thrusts`` (3, 2, 3), ``wind`` and ``torque`` (2, 3)."""
        f = self.flight
        p, q = f.p_W_m[k], f.q_WB[k]
        s = self.scale
        normals = rotor_normals_B(float(f.tilt_rad[k]))
        arms, discs, thrusts = [], [], []
        for i in range(3):
            hub = self._hubs[i]
            arms.append(to_world(np.array([[0.0, 0.0, 0.0], hub]), p, q, s))
            discs.append(to_world(disc_B(hub, normals[i], self._radius), p, q, s))
            length = f.thrust_N[k, i] * self._arrows.per_N
            thrusts.append(to_world(np.array([hub, hub + normals[i] * length]), p, q, s))
        wind = np.array([p, p + f.wind_W_mps[k] * self._arrows.per_mps * s])
        torque_B = f.torque_B_Nm[k] * self._arrows.per_Nm
        torque = to_world(np.array([np.zeros(3), torque_B]), p, q, s)
        return {
            "arms": np.array(arms), "discs": np.array(discs), "thrusts": np.array(thrusts), "wind": wind,
            "torque": torque,
        }  # fmt: skip

    def draw(self, k: int) -> list:
        """Update every artist to frame ``k``; returns them."""
        f = self.flight
        geo = self.geometry(k)
        for line, pts in zip(self.arms, geo["arms"], strict=True):
            line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        for line, pts in zip(self.discs, geo["discs"], strict=True):
            line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        for line, tip, pts in zip(self.thrusts, self.tips, geo["thrusts"], strict=True):
            line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
            tip.set_data_3d(pts[1:, 0], pts[1:, 1], pts[1:, 2])
        for line, w in ((self.wind, geo["wind"]), (self.torque, geo["torque"])):
            line.set_data_3d(w[:, 0], w[:, 1], w[:, 2])
        upto = f.path_W_m[: max(1, int(np.searchsorted(f.path_t_s, f.t_s[k] + 1e-9, side="right")))]
        self.trail.set_data_3d(upto[:, 0], upto[:, 1], upto[:, 2])
        self.shadow.set_data_3d(upto[:, 0], upto[:, 1], np.full(len(upto), self._z_floor))
        for c in self.cursors:
            c.set_xdata([f.t_s[k], f.t_s[k]])
        scale = f" (vehicle drawn x{self.scale:.1f})" if self.scale > 1.0 else ""
        speed = "" if f.speed == 1.0 else f", {1 / f.speed:g}x slowed" if f.speed < 1.0 else f", {f.speed:g}x"
        wind = float(np.linalg.norm(f.wind_W_mps[k]))
        self.title.set_text(
            f"{Path(f.source).name}: t = {f.t_s[k]:6.2f} s, altitude {f.p_W_m[k, 2]:.2f} m, "
            f"tail tilt {np.degrees(f.tilt_rad[k]):+5.1f} deg, wind {wind:.1f} m/s{speed}{scale}"
        )
        return [
            *self.arms,
            *self.discs,
            *self.thrusts,
            *self.tips,
            self.wind,
            self.torque,
            self.trail,
            self.shadow,
            self.title,
        ]

    def frame_rgb(self, k: int) -> np.ndarray:
        """Frame ``k`` as an ``(H, W, 3)`` uint8 image."""
        self.draw(k)
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()

    def write(self, path: Path, fmt: str, progress: Callable[[float], None] | None = None) -> Path:
        """Write every frame to ``path`` as ``"gif"`` (Pillow) or ``"mp4"`` (ffmpeg)."""
        if fmt == "mp4":
            writer = FFMpegWriter(fps=self.flight.fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
        else:
            writer = _PaletteGifWriter(fps=self.flight.fps)
        n = self.flight.n_frames

        def update(k):
            if progress is not None:
                progress(k + 1)
            return self.draw(k)

        anim = FuncAnimation(self.fig, update, frames=n, blit=False, repeat=False, cache_frame_data=False)
        anim.save(str(path), writer=writer, dpi=self.dpi)
        return path

    def close(self) -> None:
        plt.close(self.fig)
