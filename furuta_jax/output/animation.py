"""Animations of recorded runs: the arm and pendulum in 3D, several runs side by side (GIF or MP4).

:func:`animate` draws one 3D panel per labelled :class:`~furuta_jax.sim.result.SimResult` with the
time, torque u and sliding variable sigma written in it, and below them u(t) and sigma(t) of
every run up to the current time. :func:`arm_and_pendulum` is the geometry it draws.
Figures are standalone (no pyplot); GIFs are written with Pillow, MP4 with ffmpeg.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Mapping

import numpy as np

from furuta_jax.output.figure import figure, label, symbol, torque_limit_lines
from furuta_jax.model.params import FurutaParams
from furuta_jax.sim.result import SimResult
from furuta_jax.status import STATUS_NAMES

__all__ = ["ANIMATION_FORMATS", "MAX_PANELS", "MAX_FRAMES", "MAX_GIF_BYTES", "animate", "arm_and_pendulum", "check_output",
           "frame_times", "frame_count", "frame_pixels", "check_memory"]

ANIMATION_FORMATS = (".gif", ".mp4")
"""Suffixes :func:`animate` writes: ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg)."""
MAX_PANELS = 6
"""Most runs one animation shows side by side."""
MAX_FRAMES = 10_000
"""Most frames of one animation (duration x fps / speed)."""
MAX_GIF_BYTES = 4 * 2**30
"""Most memory (bytes) the frames of one GIF may take (one byte per pixel and frame)."""


def arm_and_pendulum(params: FurutaParams, z) -> tuple[np.ndarray, np.ndarray]:
    """Where the arm ends and the pendulum ends (m), each of shape (..., 3), for states ``z`` (..., 4).

    The base is at the origin, z up. The arm of length l1 turns in the horizontal plane:
    joint = l1 (cos phi1, sin phi1, 0). The pendulum, a rod of length 2 l2 (l2: joint to centre of
    mass), swings in the plane normal to the arm; phi2 = 0 is upright and phi2 > 0 leans along
    the arm's direction of positive rotation t = (-sin phi1, cos phi1, 0):
    tip = joint + 2 l2 (sin phi2 t + cos phi2 e_z). This is the geometry of the model's
    inertia matrix D(q) and potential m2 g l2 cos(phi2) (:mod:`furuta_jax.model.dynamics`; tested).
    """
    z = np.asarray(z, dtype=float)
    phi1, phi2 = z[..., 0], z[..., 2]
    l1, l2 = float(np.asarray(params.l1)), float(np.asarray(params.l2))
    c1, s1 = np.cos(phi1), np.sin(phi1)
    joint = np.stack([l1 * c1, l1 * s1, np.zeros_like(phi1)], axis=-1)
    lean = 2.0 * l2 * np.sin(phi2)
    tip = joint + np.stack([-lean * s1, lean * c1, 2.0 * l2 * np.cos(phi2)], axis=-1)
    return joint, tip


def frame_count(duration: float, fps: int, speed: float = 1.0) -> int:
    """``floor(duration fps / speed) + 1``, the frames of :func:`frame_times`, computed without
    allocating them (``MAX_FRAMES + 1`` where it is larger or not finite)."""
    n = duration * fps / speed
    if not (math.isfinite(n) and n <= MAX_FRAMES):
        return MAX_FRAMES + 1
    return int(math.floor(n + 1e-9)) + 1


def frame_times(duration: float, fps: int, speed: float = 1.0) -> np.ndarray:
    """Simulation times (s) of the frames: every ``speed / fps`` s from 0 to ``duration``, both ends
    included where they fall on the grid; ``floor(duration fps / speed) + 1`` frames (``ValueError``
    above ``MAX_FRAMES``, before anything is allocated)."""
    n = frame_count(duration, fps, speed)
    if n > MAX_FRAMES:
        raise ValueError(f"the animation would have more than {MAX_FRAMES} frames: lower fps, raise speed or shorten the runs")
    return np.arange(n) * (speed / fps)


def frame_pixels(panels: int, dpi: int) -> tuple[int, int]:
    """(width, height) in pixels of a frame with ``panels`` runs side by side at ``dpi`` (even, for H.264)."""
    return tuple(2 * round(s * dpi / 2) for s in (3.3 * panels + 0.8, 5.6))


def check_memory(n_frames: int, panels: int, dpi: int, suffix: str) -> None:
    """Raise ``ValueError`` where a GIF's frames would need more than ``MAX_GIF_BYTES`` of memory
    (a GIF is assembled in memory, one byte per pixel and frame; an MP4 is streamed to ffmpeg)."""
    width, height = frame_pixels(panels, dpi)
    need = n_frames * width * height
    if suffix == ".gif" and need > MAX_GIF_BYTES:
        raise ValueError(f"{n_frames} frames of {width} x {height} pixels need {need / 2**30:.1f} GiB of memory for a GIF, "
                         f"at most {MAX_GIF_BYTES / 2**30:g} GiB: lower the dpi or fps, raise speed, shorten the runs "
                         f"or write .mp4")


class _Run:
    """One labelled, recorded run as NumPy arrays, cut at its event (the state is frozen there)."""

    def __init__(self, name: str, result: SimResult):
        if not isinstance(result, SimResult):
            raise ValueError(f"results[{name!r}] must be a SimResult; got {type(result).__name__}")
        tr = result.trajectory
        if tr is None:
            raise ValueError(f"results[{name!r}] has no trajectory: simulate with SimConfig(save_every=N) "
                             f"to record one")
        t = np.asarray(tr.t, dtype=float)
        if t.ndim != 1 or np.ndim(result.status) != 0:
            raise ValueError(f"results[{name!r}] is a batch (trajectory t of shape {t.shape}); pass one run, e.g. "
                             f"jax.tree_util.tree_map(lambda a: a[i], result)")
        self.name = name
        self.status = STATUS_NAMES[int(result.status)]
        t_event = float(result.t_event)
        self.t_event = t_event if math.isfinite(t_event) else None
        self.t_end = float(t[-1])  # the recording's end; the animation runs to it, this run frozen after its event
        keep = t <= (t_event if self.t_event is not None else np.inf)
        keep[0] = True
        self.t = t[keep]
        self.z = np.asarray(tr.z, dtype=float)[keep]
        self.u = np.asarray(tr.u, dtype=float)[keep]
        self.sigma = np.asarray(tr.sigma, dtype=float)[keep]

    def index(self, t: float) -> int:
        """The last sample at or before ``t`` (the event's, after it)."""
        return int(np.clip(np.searchsorted(self.t, t + 1e-9, side="right") - 1, 0, len(self.t) - 1))

    def title(self) -> str:
        if self.t_event is None:
            return f"{self.name}: {self.status}"
        return f"{self.name}: {self.status} at t = {self.t_event:.3g} s"


def _check(results, path, fps, dpi, speed) -> tuple[list[_Run], Path, str]:
    if not isinstance(results, Mapping) or not results:
        raise ValueError("results must be a non-empty mapping {label: SimResult}")
    if len(results) > MAX_PANELS:
        raise ValueError(f"results: at most {MAX_PANELS} runs side by side; got {len(results)}")
    if isinstance(fps, bool) or not isinstance(fps, int) or not 1 <= fps <= 100:
        raise ValueError(f"fps must be an integer from 1 to 100 (frames per second); got {fps!r}")
    if isinstance(dpi, bool) or not isinstance(dpi, int) or not 10 <= dpi <= 600:
        raise ValueError(f"dpi must be an integer from 10 to 600 (dots per inch); got {dpi!r}")
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a finite number > 0 (simulated seconds per second of video); got {speed!r}")
    path, suffix = check_output(path)
    runs = [_Run(str(name), r) for name, r in results.items()]
    return runs, path, suffix


def check_output(path: str | os.PathLike, *, what: str = "path") -> tuple[Path, str]:
    """``(Path(path), suffix)`` if :func:`animate` can write ``path`` (.gif, or .mp4 with ffmpeg on
    PATH); ``ValueError`` naming ``what`` otherwise."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in ANIMATION_FORMATS:
        raise ValueError(f"{what} must end in {' or '.join(ANIMATION_FORMATS)} (GIF or MP4); got {str(path)!r}")
    if suffix == ".mp4":
        from matplotlib.animation import writers

        if not writers.is_available("ffmpeg"):
            raise ValueError(f"{what}: writing {path.name} (MP4) needs ffmpeg, which was not found on PATH; "
                             f"install ffmpeg or write a .gif")
    return path, suffix


def _limits(values: list[np.ndarray]) -> tuple[float, float]:
    finite = np.concatenate([v[np.isfinite(v)] for v in values] + [np.zeros(1)])
    lo, hi = float(np.min(finite)), float(np.max(finite))
    pad = 0.08 * (hi - lo) if hi > lo else 1.0
    return lo - pad, hi + pad


_READOUT = (("phi1", "rad", "+.2f"), ("phi2", "rad", "+.2f"), ("u", "N m", "+.3f"), ("sigma", "", "+.3f"))


class _Scene:
    """The figure, drawn once, and the animated artists blitted onto it frame by frame."""

    def __init__(self, runs: list[_Run], params: FurutaParams, colors: list[str], dpi: int, trace_s: float,
                 subtitle: str | None = None, u_max: float | None = None):
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        k = len(runs)
        self.fig = figure(figsize=(3.3 * k + 0.8, 5.6))
        width, height = frame_pixels(k, dpi)
        self.fig.set_size_inches(width / dpi, height / dpi)
        self.fig.set_dpi(dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        grid = self.fig.add_gridspec(2, 1, height_ratios=(3.0, 1.35), hspace=0.12,
                                     left=0.09, right=0.98, top=0.875 if subtitle else 0.93, bottom=0.1)
        top, bottom = grid[0].subgridspec(1, k, wspace=0.02), grid[1].subgridspec(1, 2, wspace=0.3)
        self.runs, self.trace_s = runs, trace_s
        l1, l2 = float(np.asarray(params.l1)), float(np.asarray(params.l2))
        reach = math.hypot(l1, 2.0 * l2)  # farthest the tip gets from the base's axis
        self.animated, self.panels = [], []
        for j, (run, color) in enumerate(zip(runs, colors)):
            ax = self.fig.add_subplot(top[0, j], projection="3d")
            ax.set_xlim(-reach, reach)
            ax.set_ylim(-reach, reach)
            ax.set_zlim(-2.0 * l2, 2.0 * l2)
            ax.set_box_aspect((reach, reach, 2.0 * l2), zoom=1.35)
            ax.view_init(elev=22, azim=-55)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_zticks([])
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                axis.set_pane_color((0.96, 0.96, 0.96, 1.0))
            ax.set_title(run.title(), fontsize=9, color=color)
            circle = np.linspace(0, 2 * np.pi, 60)
            ax.plot(l1 * np.cos(circle), l1 * np.sin(circle), 0 * circle, color="0.75", lw=0.6, ls=":")
            ax.plot([0, 0], [0, 0], [-1.2 * l2, 0], color="0.35", lw=3)  # the base's shaft
            arm, = ax.plot([], [], [], color="0.25", lw=3, solid_capstyle="round")
            pend, = ax.plot([], [], [], color=color, lw=2.5, solid_capstyle="round")
            trace, = ax.plot([], [], [], color=color, lw=0.7, alpha=0.5)
            values = []
            for row, (name, _unit, _fmt) in enumerate(_READOUT):  # symbols static, numbers animated
                y = 0.97 - 0.075 * row
                ax.text2D(0.02, y, symbol(name) + " =", transform=ax.transAxes, fontsize=8, va="top")
                values.append(ax.text2D(0.13, y, "", transform=ax.transAxes, fontsize=8, va="top"))
            joint, tip = arm_and_pendulum(params, run.z)
            self.panels.append((arm, pend, trace, values, joint, tip))
            self.animated += [arm, pend, trace, *values]
        self.u_ax, self.s_ax = self.fig.add_subplot(bottom[0, 0]), self.fig.add_subplot(bottom[0, 1])
        t_end = max(r.t_end for r in runs)
        limited = u_max is not None and math.isfinite(float(u_max))
        for ax, name in ((self.u_ax, "u"), (self.s_ax, "sigma")):
            ax.set_xlim(0.0, max(t_end, 1e-9))
            bounds = [np.array([-float(u_max), float(u_max)])] if limited and name == "u" else []
            ax.set_ylim(*_limits([getattr(r, name) for r in runs] + bounds))
            ax.set_xlabel(label("t"), fontsize=8)
            ax.set_ylabel(label(name), fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        self.curves = []
        for run, color in zip(runs, colors):
            self.u_ax.plot([], [], color=color, lw=1.0, label=run.name)  # legend entry (static)
            self.curves.append((self.u_ax.plot([], [], color=color, lw=1.0)[0], self.s_ax.plot([], [], color=color, lw=1.0)[0]))
        torque_limit_lines(self.u_ax, u_max, lw=0.8)
        self.u_ax.legend(fontsize=7, loc="upper right")
        self.cursors = [ax.axvline(0.0, color="0.4", lw=0.8, ls="--") for ax in (self.u_ax, self.s_ax)]
        self.clock = self.fig.text(0.5, 0.985, "", ha="center", va="top", fontsize=10)
        if subtitle:  # the run's settings (furuta_jax.output.figure.run_subtitle), static
            self.subtitle = self.fig.text(0.5, 0.95, subtitle, ha="center", va="top", fontsize=7, color="0.25", wrap=True)
        self.animated += [line for pair in self.curves for line in pair] + self.cursors + [self.clock]
        for artist in self.animated:
            artist.set_animated(True)
        self.canvas.draw()  # everything static, once; also sets the 3D projections the lines use
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def frame(self, t: float) -> np.ndarray:
        """The RGBA image (height, width, 4) uint8 at simulation time ``t`` (s)."""
        self.canvas.restore_region(self.background)
        self.clock.set_text(f"t = {t:6.2f} s")
        for run, (arm, pend, trace, values, joint, tip), (u_line, s_line) in zip(self.runs, self.panels, self.curves):
            i = run.index(t)
            j, p = joint[i], tip[i]
            arm.set_data_3d([0.0, j[0]], [0.0, j[1]], [0.0, j[2]])
            pend.set_data_3d([j[0], p[0]], [j[1], p[1]], [j[2], p[2]])
            start = run.index(t - self.trace_s)
            trace.set_data_3d(tip[start : i + 1, 0], tip[start : i + 1, 1], tip[start : i + 1, 2])
            numbers = (run.z[i, 0], run.z[i, 2], run.u[i], run.sigma[i])
            for text, (_name, unit, fmt), x in zip(values, _READOUT, numbers):
                text.set_text(f"{x:{fmt}} {unit}".rstrip())
            u_line.set_data(run.t[: i + 1], run.u[: i + 1])
            s_line.set_data(run.t[: i + 1], run.sigma[: i + 1])
        for cursor in self.cursors:
            cursor.set_xdata([t, t])
        for artist in self.animated:
            self.fig.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba()).copy()


def _write_gif(frames, path: Path, fps: int) -> None:
    from PIL import Image

    # Each frame is quantized as it is drawn: only the 1-byte-per-pixel images are kept (check_memory).
    images = [Image.fromarray(f).convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT) for f in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0,
                   optimize=True)


def _write_mp4(frames, path: Path, fps: int, size: tuple[int, int]) -> None:
    import subprocess

    from matplotlib import animation as mpl_animation

    from furuta_jax._internal import interrupts

    command = [mpl_animation.FFMpegWriter.bin_path(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
               "-s", f"{size[0]}x{size[1]}", "-r", str(fps), "-i", "-", "-vcodec", "h264", "-pix_fmt", "yuv420p",
               "-f", "mp4", str(path)]
    proc = subprocess.Popen(command, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    interrupts.child(proc.pid)  # killed on Ctrl-C / SIGTERM, before its temporary file is removed
    try:
        for f in frames:
            proc.stdin.write(f.tobytes())
        _, err = proc.communicate()
    finally:
        interrupts.child(None)
    if proc.returncode != 0:
        raise OSError(f"ffmpeg could not write {path.name}: {err.decode(errors='replace').strip()[-300:]}")


def animate(results: Mapping[str, SimResult], path: str | os.PathLike, *, params: FurutaParams, fps: int = 25,
            dpi: int = 80, speed: float = 1.0, trace_s: float = 1.0, subtitle: str | None = None,
            u_max: float | None = None) -> Path:
    """Write an animation of recorded runs side by side and return its path.

    Args:
        results: ``{label: SimResult}``, one unbatched run each, recorded (``SimConfig(save_every=N)``;
            a sampling interval of at most speed / fps s shows every frame's state). At most
            :data:`MAX_PANELS`. A run with an event (diverged, ...) stays frozen at its event.
        path: ``.gif`` (written with Pillow) or ``.mp4`` (needs ffmpeg); written atomically.
        params: the simulated plant, whose l1 and l2 (m) set the drawn lengths.
        fps: frames per second of the video, 1 to 100. dpi: resolution, 10 to 600 dots per inch
            (the frame is about 3.3 k + 0.8 by 5.6 inches for k runs).
        speed: simulated seconds per second of video (> 0; 1: real time).
        trace_s: how many simulated seconds of the pendulum tip's path are drawn behind it (>= 0).
        subtitle: a line of run settings under the clock (``None``: none), e.g.
            :func:`furuta_jax.output.figure.run_subtitle` of the run's rig.
        u_max: the runs' torque limit (N m), drawn as dashed lines on the torque panel (``None``: none).

    Returns:
        ``Path(path)``; it has ``floor(T fps / speed) + 1`` frames, T the last recorded time (s)
        of the longest recording.

    Raises:
        ValueError: a run without a trajectory, a batch, a bad option, another suffix, or .mp4
            without ffmpeg.
    """
    from furuta_jax.output.io import atomic_path

    runs, path, suffix = _check(results, path, fps, dpi, speed)
    if isinstance(trace_s, bool) or not isinstance(trace_s, (int, float)) or not (math.isfinite(trace_s) and trace_s >= 0):
        raise ValueError(f"trace_s must be a finite number >= 0 (s); got {trace_s!r}")
    times = frame_times(max(r.t_end for r in runs), fps, speed)
    check_memory(len(times), len(runs), dpi, suffix)
    if subtitle is not None and not isinstance(subtitle, str):
        raise ValueError(f"subtitle must be a string or None; got {type(subtitle).__name__}")
    if u_max is not None and (isinstance(u_max, bool) or not isinstance(u_max, (int, float)) or not u_max > 0):
        raise ValueError(f"u_max must be a number > 0 (N m) or None; got {u_max!r}")
    scene = _Scene(runs, params, [f"C{i}" for i in (0, 3, 2, 1, 4, 5)][: len(runs)], dpi, float(trace_s),
                   subtitle, u_max)
    frames = (scene.frame(float(t)) for t in times)
    with atomic_path(path) as tmp:
        if suffix == ".gif":
            _write_gif(frames, tmp, fps)
        else:
            width, height = scene.canvas.get_width_height()
            _write_mp4(frames, tmp, fps, (width, height))
    return path
