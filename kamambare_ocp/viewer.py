"""Interactive 3D viewer: one self-contained ``animation.html`` (plotly.js embedded).

The page holds the same frames as the animation (:func:`kamambare_ocp.scene.frame_schedule`):
orbit and zoom with the mouse, scrub the time with the slider, play and pause with the buttons.
Static traces (surface, gravity arrow) are drawn once; each frame updates the legs, the platform,
the tip paths so far and the footholds.  A small script on the page records whether plotly built
its WebGL scene (``data-robot-rendered`` on ``<body>``) and any JavaScript error
(``data-errors``), which the browser test reads.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import InputError
from .scene import (
    CLINGING,
    LEGS,
    LOCKED,
    SWINGING,
    FrameRef,
    Scene,
    caption,
    default_timing,
    frame_schedule,
    load_scene,
    phase_geometry,
    scene_bounds,
    surface_corners,
)

COLOURS = {CLINGING: "#1f4e9c", SWINGING: "#e07b00", LOCKED: "#7f7f7f"}
DASH = {CLINGING: "solid", SWINGING: "solid", LOCKED: "dash"}

#: Runs after plotly has drawn the figure: marks the page for the headless-browser test.
POST_SCRIPT = """
(function () {
  var gd = document.getElementById('{plot_id}');
  var body = document.body;
  var canvases = gd.querySelectorAll('canvas').length;
  var scene = gd._fullLayout && gd._fullLayout.scene && gd._fullLayout.scene._scene;
  var gl = scene && scene.glplot && scene.glplot.gl;
  body.setAttribute('data-canvases', String(canvases));
  body.setAttribute('data-traces', String(gd.data.length));
  body.setAttribute('data-frames', String((gd._transitionData._frames || []).length));
  body.setAttribute('data-robot-rendered', (canvases > 0 && gl) ? 'yes' : 'no');
})();
"""

#: Records JavaScript errors before plotly runs.
ERROR_HOOK = (
    "<script>window.addEventListener('error', function (e) {"
    "var b = document.body || document.documentElement;"
    "b.setAttribute('data-errors', (b.getAttribute('data-errors') || '') + e.message + ';');"
    "});</script>"
)


#: Coordinates are written to the page to 0.1 mm (drawing precision, not the model's).
DECIMALS = 4


def _line(pts: np.ndarray, **kw) -> dict:  # noqa: ANN003
    pts = np.round(np.asarray(pts, float), DECIMALS)
    return {
        "type": "scatter3d",
        "x": pts[:, 0].tolist(),
        "y": pts[:, 1].tolist(),
        "z": pts[:, 2].tolist(),
        **kw,
    }


def _frame_traces(scene: Scene, geoms: list, ref: FrameRef) -> list[dict]:
    """The moving traces of one frame: 4 legs, 4 tip paths, platform outline, footholds."""
    ph = scene.phases[ref.phase]
    g = geoms[ref.phase]
    k = ref.k
    out = []
    for leg in LEGS:
        role = ph.roles[leg]
        out.append(
            _line(
                g.legs[k, leg - 1],
                mode="lines+markers",
                name=f"leg {leg} ({role})",
                line={"color": COLOURS[role], "width": 7, "dash": DASH[role]},
                marker={"size": 4, "color": COLOURS[role]},
            )
        )
    for leg in LEGS:
        path = np.vstack(
            [gg.legs[:, leg - 1, 4] for gg in geoms[: ref.phase]] + [g.legs[: k + 1, leg - 1, 4]]
        )
        out.append(
            _line(
                path[::2] if len(path) > 400 else path,
                mode="lines",
                name=f"tip path {leg}",
                line={"color": "#d62728", "width": 2},
                showlegend=False,
            )
        )
    o = np.vstack([g.outline[k], g.outline[k][:1]])
    out.append(
        _line(
            o,
            mode="lines",
            name="platform",
            surfaceaxis=-1,
            line={"color": "#222222", "width": 6},
        )
    )
    W = scene.world_rotation()
    f = np.array(list(ph.footholds.values())).reshape(-1, 3) @ W.T
    out.append(
        _line(
            f,
            mode="markers",
            name="footholds",
            marker={"symbol": "diamond", "size": 5, "color": "black"},
        )
    )
    return out


def _static_traces(scene: Scene, lo: np.ndarray, hi: np.ndarray) -> list[dict]:
    s = surface_corners(scene, lo, hi)
    surface = {
        "type": "mesh3d",
        "x": s[:, 0].tolist(),
        "y": s[:, 1].tolist(),
        "z": s[:, 2].tolist(),
        "i": [0, 0],
        "j": [1, 2],
        "k": [2, 3],
        "color": "#c8b89a",
        "opacity": 0.45,
        "name": f"surface ({scene.robot.surface.inclination_deg:.0f} deg)",
        "showlegend": True,
        "hoverinfo": "name",
    }
    base = np.array([lo[0], lo[1], hi[2]])
    L = 0.25 * float(np.max(hi - lo))
    arrow = _line(
        np.array([base, base - [0, 0, L]]),
        mode="lines",
        name=f"gravity {scene.robot.surface.gravity:g} m/s^2",
        line={"color": "#2a7f2a", "width": 6},
    )
    cone = {
        "type": "cone",
        "x": [base[0]],
        "y": [base[1]],
        "z": [base[2] - L],
        "u": [0],
        "v": [0],
        "w": [-0.3 * L],
        "anchor": "tip",
        "showscale": False,
        "colorscale": [[0, "#2a7f2a"], [1, "#2a7f2a"]],
        "sizemode": "absolute",
        "sizeref": 0.3 * L,
        "name": "gravity",
        "showlegend": False,
    }
    return [surface, arrow, cone]


def build_figure(scene: Scene, frames: list[FrameRef], frame_ms: float) -> dict:
    """The plotly figure (as a dict) with one plotly frame per drawn frame."""
    geoms = [phase_geometry(scene, i) for i in range(len(scene.phases))]
    lo, hi = scene_bounds(scene, geoms)
    surf = surface_corners(scene, lo, hi)
    lo, hi = np.minimum(lo, surf.min(axis=0)), np.maximum(hi, surf.max(axis=0))
    static = _static_traces(scene, lo, hi)
    first = _frame_traces(scene, geoms, frames[0])
    moving = list(range(len(static), len(static) + len(first)))
    pl_frames, steps = [], []
    for n, ref in enumerate(frames):
        name = str(n)
        pl_frames.append(
            {
                "name": name,
                "data": _frame_traces(scene, geoms, ref),
                "traces": moving,
                "layout": {"title": {"text": caption(scene, ref)}},
            }
        )
        ph = scene.phases[ref.phase]
        steps.append(
            {
                "method": "animate",
                "label": f"{ph.t0 + ph.time[ref.k]:.1f}",
                "args": [[name], {"mode": "immediate", "frame": {"duration": 0, "redraw": True}}],
            }
        )
    span = hi - lo
    play = {"frame": {"duration": frame_ms, "redraw": True}, "fromcurrent": True}
    layout = {
        "title": {"text": caption(scene, frames[0]), "font": {"size": 12}},
        "scene": {
            "xaxis": {"title": {"text": "x (m)"}, "range": [lo[0], hi[0]]},
            "yaxis": {"title": {"text": "y (m)"}, "range": [lo[1], hi[1]]},
            "zaxis": {"title": {"text": "up (m)"}, "range": [lo[2], hi[2]]},
            "aspectmode": "manual",
            "aspectratio": dict(zip("xyz", (span / span.max()).tolist(), strict=True)),
            "camera": {"eye": {"x": 1.2, "y": -1.6, "z": 0.9}},
        },
        "legend": {"x": 0.0, "y": 1.0},
        "margin": {"l": 0, "r": 0, "t": 40, "b": 0},
        "updatemenus": [
            {
                "type": "buttons",
                "direction": "left",
                "x": 0.02,
                "y": 0.02,
                "xanchor": "left",
                "yanchor": "bottom",
                "buttons": [
                    {"label": "play", "method": "animate", "args": [None, play]},
                    {
                        "label": "pause",
                        "method": "animate",
                        "args": [[None], {"mode": "immediate", "frame": {"duration": 0}}],
                    },
                ],
            }
        ],
        "sliders": [
            {
                "active": 0,
                "x": 0.15,
                "len": 0.83,
                "y": 0.02,
                "currentvalue": {"prefix": "t = ", "suffix": " s"},
                "steps": steps,
            }
        ],
    }
    return {"data": static + first, "layout": layout, "frames": pl_frames}


def write_viewer(
    directory: str | Path,
    out: str | Path | None = None,
    *,
    fps: float = 10.0,
    speed: float | None = None,
    hold_speed: float | None = None,
) -> Path:
    """Write ``animation.html`` (default ``<directory>/animation.html``); returns its path."""
    import plotly.graph_objects as go
    import plotly.io as pio

    target = Path(out) if out is not None else Path(directory) / "animation.html"
    if target.suffix.lower() not in (".html", ".htm"):
        raise InputError("--html", f"{target.name}: the viewer is an .html file")
    scene = load_scene(directory)
    frames = frame_schedule(scene, default_timing(scene, fps, speed, hold_speed))
    fig = go.Figure(build_figure(scene, frames, 1000.0 / fps))
    html = pio.to_html(
        fig,
        include_plotlyjs=True,
        full_html=True,
        auto_play=False,
        post_script=POST_SCRIPT,
        default_width="100%",
        default_height="95vh",
        div_id="kamambare-viewer",  # a fixed id: the same result gives the same file
    )
    html = html.replace("<head>", "<head>" + ERROR_HOOK, 1)
    html = html.replace("<head>", f"<head><title>{scene.title}: Kamambare I</title>", 1)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-viewer-", suffix=".html", dir=target.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(html)
    os.replace(tmp, target)
    return target


__all__ = ["build_figure", "write_viewer"]
