"""3D animation of a saved motion (a stage, a cycle or any directory of ordered phases).

Frames are drawn with matplotlib on an Agg canvas (no pyplot: the global backend is untouched)
from a :class:`kamambare_ocp.scene.Scene`: the surface plane at its inclination with the gravity
arrow, the footholds, the platform outline (the four hips of the robot description), every leg
as its links and joints (clinging legs solid blue, swinging legs solid orange, locked legs
dashed grey), the gripper-tip paths traced so far and a caption with the phase, the time, the
electrical energy so far and the playback speed (holds are played faster,
:func:`kamambare_ocp.scene.default_timing`).  The drawing frame is {O} turned so that gravity
points down (:meth:`Scene.world_rotation`).

The output is chosen by the file suffix: ``.gif`` (Pillow) or ``.mp4`` (H.264 through the ffmpeg
binary of imageio-ffmpeg).
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from .errors import InputError
from .scene import (
    CLINGING,
    LEGS,
    LOCKED,
    SWINGING,
    FrameRef,
    Scene,
    Timing,
    caption,
    default_timing,
    frame_schedule,
    load_scene,
    phase_geometry,
    scene_bounds,
    surface_corners,
)

VIEWS = ("iso", "front", "side", "top")
SUFFIXES = (".gif", ".mp4")
#: How each role of a leg is drawn: colour, line style, line width, marker.
LEG_STYLE = {
    CLINGING: {"color": "#1f4e9c", "linestyle": "-", "linewidth": 2.4, "marker": "o"},
    SWINGING: {"color": "#e07b00", "linestyle": "-", "linewidth": 2.4, "marker": "o"},
    LOCKED: {"color": "#7f7f7f", "linestyle": "--", "linewidth": 1.6, "marker": "s"},
}


def view_angles(scene: Scene, view: str) -> tuple[float, float]:
    """Matplotlib ``(elev, azim)`` (deg) of a named view.

    ``front`` looks at the surface along its normal, ``side`` along the surface's x axis,
    ``top`` down against gravity, ``iso`` from the normal side, to the right and above.
    """
    if view not in VIEWS:
        raise InputError("--view", f"unknown view {view!r}; use one of {', '.join(VIEWS)}")
    W = scene.world_rotation()
    n = W @ np.array([0.0, 0.0, 1.0])
    x = W @ np.array([1.0, 0.0, 0.0])
    d = {
        "front": n,
        "side": x + 0.05 * n,
        "top": np.array([0.0, 0.0, 1.0]) + 1e-3 * n,
        "iso": n + 0.7 * x + 0.6 * np.array([0.0, 0.0, 1.0]),
    }[view]
    d = d / np.linalg.norm(d)
    return math.degrees(math.asin(np.clip(d[2], -1, 1))), math.degrees(math.atan2(d[1], d[0]))


# ------------------------------------------------------------------------------ drawing
class Renderer:
    """One matplotlib figure whose artists are updated frame after frame.

    Parameters
    ----------
    scene
        What to draw.
    view
        One of :data:`VIEWS`.
    width
        Image width, px (the height is 3/4 of it, both rounded to a multiple of 16).
    """

    def __init__(self, scene: Scene, view: str = "iso", width: int = 480) -> None:
        if width < 160:
            raise InputError("--width", f"{width} px is too small (at least 160)")
        self.scene = scene
        self.elev, self.azim = view_angles(scene, view)
        self.geoms = [phase_geometry(scene, i) for i in range(len(scene.phases))]
        w = int(16 * round(width / 16))
        h = int(16 * round(0.75 * width / 16))
        self.size = (w, h)
        dpi = 100
        self.fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        FigureCanvasAgg(self.fig)  # no pyplot: the global backend is never touched
        self.ax = self.fig.add_axes((0.0, 0.08, 1.0, 0.86), projection="3d")
        self._static()
        self._dynamic()

    def _static(self) -> None:
        ax, sc = self.ax, self.scene
        lo, hi = scene_bounds(sc, self.geoms)
        surf = surface_corners(sc, lo, hi)
        ax.add_collection3d(
            Poly3DCollection([surf], facecolor="#c8b89a", edgecolor="#8a7a5a", alpha=0.35)
        )
        lo = np.minimum(lo, surf.min(axis=0))
        hi = np.maximum(hi, surf.max(axis=0))
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(hi - lo))
        ax.view_init(elev=self.elev, azim=self.azim)
        g_len = 0.25 * float(np.max(hi - lo))
        base = np.array([lo[0], lo[1], hi[2]]) + 0.08 * (hi - lo)
        ax.quiver(*base, 0, 0, -g_len, color="#2a7f2a", linewidth=2, arrow_length_ratio=0.25)
        ax.text(*(base + np.array([0, 0, 0.02])), "g", color="#2a7f2a", fontsize=8)
        for name in ("x", "y", "z"):
            getattr(ax, f"set_{name}label")(
                {"x": "x (m)", "y": "y (m)", "z": "up (m)"}[name], fontsize=6, labelpad=-8
            )
        ax.tick_params(labelsize=5, pad=-2)
        incl = sc.robot.surface.inclination_deg
        self.fig.text(
            0.01,
            0.985,
            f"{sc.title}: surface inclined {incl:.0f} deg, gravity {sc.robot.surface.gravity:g}"
            " m/s^2 (green arrow)\nlegs: clinging blue, swinging orange, locked grey dashed;"
            " gripper paths red",
            fontsize=5.5,
            va="top",
        )

    def _dynamic(self) -> None:
        ax = self.ax
        self.leg_lines = {leg: ax.plot([], [], [], markersize=3)[0] for leg in LEGS}
        self.tip_paths = {
            leg: ax.plot([], [], [], color="#d62728", linewidth=0.8, alpha=0.8)[0] for leg in LEGS
        }
        self.centre_path = ax.plot([], [], [], color="#444444", linewidth=0.8, linestyle=":")[0]
        self.outline = ax.plot([], [], [], color="#222222", linewidth=1.6)[0]
        self.body = Poly3DCollection([np.zeros((4, 3))], facecolor="#6b8fb3", alpha=0.5)
        ax.add_collection3d(self.body)
        self.feet = ax.plot([], [], [], linestyle="none", marker="x", color="k", markersize=5)[0]
        self.text = self.fig.text(0.01, 0.01, "", fontsize=6, va="bottom", family="monospace")

    def draw(self, ref: FrameRef) -> None:
        """Update every artist to frame ``ref``."""
        sc, g = self.scene, self.geoms[ref.phase]
        ph = sc.phases[ref.phase]
        k = ref.k
        for leg in LEGS:
            pts = g.legs[k, leg - 1]
            line = self.leg_lines[leg]
            line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
            line.set(**LEG_STYLE[ph.roles[leg]])
            path = np.vstack(
                [gg.legs[:, leg - 1, 4] for gg in self.geoms[: ref.phase]]
                + [g.legs[: k + 1, leg - 1, 4]]
            )
            self.tip_paths[leg].set_data_3d(path[:, 0], path[:, 1], path[:, 2])
        c = np.vstack([gg.centre for gg in self.geoms[: ref.phase]] + [g.centre[: k + 1]])
        self.centre_path.set_data_3d(c[:, 0], c[:, 1], c[:, 2])
        o = np.vstack([g.outline[k], g.outline[k][:1]])
        self.outline.set_data_3d(o[:, 0], o[:, 1], o[:, 2])
        self.body.set_verts([g.outline[k]])
        W = sc.world_rotation()
        f = np.array(list(ph.footholds.values())).reshape(-1, 3) @ W.T
        self.feet.set_data_3d(f[:, 0], f[:, 1], f[:, 2])
        self.text.set_text(caption(sc, ref).replace(" | t", "\nt", 1))

    def rgb(self) -> np.ndarray:
        """The current picture, ``(H, W, 3)`` uint8."""
        self.fig.canvas.draw()
        buf = np.asarray(self.fig.canvas.buffer_rgba())
        return np.array(buf[:, :, :3])

    def close(self) -> None:
        """Free the figure's artists."""
        self.fig.clear()


# ------------------------------------------------------------------------------ writers
def _write_gif(path: Path, frames: Iterable[np.ndarray], fps: float) -> None:
    from PIL import Image

    images = [
        Image.fromarray(f).quantize(colors=128, method=Image.Quantize.FASTOCTREE) for f in frames
    ]
    images[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=max(20, int(round(1000.0 / fps))),
        loop=0,
        optimize=True,
    )


def _write_mp4(path: Path, frames: Iterable[np.ndarray], fps: float, size: tuple[int, int]) -> None:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(path),
        size,
        fps=fps,
        codec="libx264",
        pix_fmt_in="rgb24",
        pix_fmt_out="yuv420p",
        output_params=["-f", "mp4"],
        macro_block_size=16,
    )
    writer.send(None)
    for f in frames:
        writer.send(np.ascontiguousarray(f))
    writer.close()


def check_output(out: Path) -> str:
    """The output kind (``".gif"`` or ``".mp4"``) from the suffix; :class:`InputError` else."""
    suffix = out.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError("--out", f"{out.name}: unknown suffix; use .gif or .mp4")
    return suffix


def _progress(frames: list[FrameRef], show: bool) -> Iterable[FrameRef]:
    from tqdm import tqdm

    return tqdm(frames, desc="animation frames", unit="frame", disable=not show, file=sys.stderr)


def render_frames(
    scene: Scene,
    frames: list[FrameRef],
    *,
    view: str = "iso",
    width: int = 480,
    progress: bool = False,
    sink: Callable[[np.ndarray], None],
) -> tuple[int, int]:
    """Draw ``frames`` and hand each picture to ``sink``; returns the image size ``(W, H)``."""
    r = Renderer(scene, view, width)
    try:
        for ref in _progress(frames, progress):
            r.draw(ref)
            sink(r.rgb())
    finally:
        r.close()
    return r.size


def animate(
    directory: str | Path,
    out: str | Path | None = None,
    *,
    fps: float = 10.0,
    speed: float | None = None,
    hold_speed: float | None = None,
    view: str = "iso",
    width: int = 480,
    progress: bool = False,
) -> Path:
    """Write the animation of a results directory; returns its path.

    Parameters
    ----------
    directory
        A stage result or a directory of ordered phase results (see :mod:`kamambare_ocp.scene`).
    out
        ``.gif`` or ``.mp4`` file (default ``<directory>/animation.gif``).
    fps
        Frames per second of the animation.
    speed, hold_speed
        Seconds of motion played per second while the robot moves and while it holds still
        (defaults: :func:`kamambare_ocp.scene.default_timing`).
    view
        One of :data:`VIEWS`.
    width
        Image width, px.
    progress
        Show a progress bar on stderr.
    """
    for name, v in (("--fps", fps), ("--speed", speed), ("--hold-speed", hold_speed)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise InputError(name, f"{v} must be a positive number")
    target = Path(out) if out is not None else Path(directory) / "animation.gif"
    kind = check_output(target)
    if view not in VIEWS:
        raise InputError("--view", f"unknown view {view!r}; use one of {', '.join(VIEWS)}")
    scene = load_scene(directory)
    timing: Timing = default_timing(scene, fps, speed, hold_speed)
    frames = frame_schedule(scene, timing)
    pictures: list[np.ndarray] = []
    size = render_frames(
        scene, frames, view=view, width=width, progress=progress, sink=pictures.append
    )
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=".tmp-anim-", suffix=kind, dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        if kind == ".gif":
            _write_gif(tmp, pictures, fps)
        else:
            _write_mp4(tmp, pictures, fps, size)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


def _check_time(scene: Scene, at: float | None) -> None:
    """Refuse a still-frame time outside the scene's clock (:class:`InputError` on ``--at``)."""
    if at is not None and not (math.isfinite(at) and 0.0 <= at <= scene.duration):
        raise InputError("--at", f"{at} s is outside the result's 0 .. {scene.duration:g} s")


def check_still_time(directory: str | Path, at: float | None) -> None:
    """Check ``at`` (s) against the duration of the result in ``directory`` before any work."""
    _check_time(load_scene(directory), at)


def still(
    directory: str | Path,
    out: str | Path,
    *,
    at: float | None = None,
    view: str = "iso",
    width: int = 640,
) -> Path:
    """One frame of the animation as a PNG: the frame nearest to time ``at`` (s on the scene's
    clock; default the middle of the motion)."""
    scene = load_scene(directory)
    _check_time(scene, at)
    frames = frame_schedule(scene, default_timing(scene))
    t = np.array([scene.phases[f.phase].t0 + scene.phases[f.phase].time[f.k] for f in frames])
    ref = frames[int(np.argmin(np.abs(t - (0.5 * scene.duration if at is None else at))))]
    r = Renderer(scene, view, width)
    try:
        r.draw(ref)
        r.fig.savefig(out, dpi=100)
    finally:
        r.close()
    return Path(out)


__all__ = [
    "LEG_STYLE",
    "VIEWS",
    "Renderer",
    "animate",
    "check_output",
    "check_still_time",
    "render_frames",
    "still",
    "view_angles",
]
