"""Benchmark of the animation of the shipped results (results/leg_on_air, results/pushing_stage).

For each result and image width, one row:

* ``frames``: frames drawn (default timing, 10 fps);
* ``load``: seconds to read the result and evaluate the forward kinematics of every sample;
* ``draw``: seconds drawing every frame (matplotlib, Agg), and ``ms/frame``;
* ``gif``, ``mp4``: seconds encoding the frames (Pillow; H.264 through imageio-ffmpeg), and the
  file sizes (MB);
* ``html``: seconds writing the plotly viewer, and its size (MB);
* ``cpu``: process CPU seconds of the row (wall times suffer on a loaded machine).

Usage::

    python benchmarks/bench_animate.py
    python benchmarks/bench_animate.py --widths 320 480 640
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from kamambare_ocp.animate import _write_gif, _write_mp4, render_frames
from kamambare_ocp.scene import default_timing, frame_schedule, load_scene
from kamambare_ocp.viewer import write_viewer

ROOT = Path(__file__).resolve().parents[1]


def row(name: str, width: int, tmp: Path) -> str:
    c0, t0 = time.process_time(), time.perf_counter()
    scene = load_scene(ROOT / "results" / name)
    frames = frame_schedule(scene, default_timing(scene))
    t1 = time.perf_counter()
    pics: list = []
    size = render_frames(scene, frames, width=width, sink=pics.append)
    t2 = time.perf_counter()
    _write_gif(tmp / "a.gif", pics, 10.0)
    t3 = time.perf_counter()
    _write_mp4(tmp / "a.mp4", pics, 10.0, size)
    t4 = time.perf_counter()
    write_viewer(ROOT / "results" / name, tmp / "a.html")
    t5 = time.perf_counter()
    mb = {k: (tmp / f"a.{k}").stat().st_size / 1e6 for k in ("gif", "mp4", "html")}
    return (
        f"{name:<14} {width:>5} {len(frames):>6} {t1 - t0:>6.2f} {t2 - t1:>6.2f} "
        f"{1e3 * (t2 - t1) / len(frames):>8.1f} {t3 - t2:>5.2f} {mb['gif']:>5.2f} "
        f"{t4 - t3:>5.2f} {mb['mp4']:>5.2f} {t5 - t4:>5.2f} {mb['html']:>5.2f} "
        f"{time.process_time() - c0:>6.1f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--widths", type=int, nargs="+", default=[480])
    ap.add_argument("--results", nargs="+", default=["leg_on_air", "pushing_stage"])
    args = ap.parse_args()
    print(
        f"{'result':<14} {'width':>5} {'frames':>6} {'load':>6} {'draw':>6} {'ms/frame':>8} "
        f"{'gif':>5} {'MB':>5} {'mp4':>5} {'MB':>5} {'html':>5} {'MB':>5} {'cpu':>6}"
    )
    with tempfile.TemporaryDirectory() as d:
        for name in args.results:
            for w in args.widths:
                print(row(name, w, Path(d)), flush=True)


if __name__ == "__main__":
    main()
