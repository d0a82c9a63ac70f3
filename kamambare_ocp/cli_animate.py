"""The ``animate`` and ``urdf`` commands and the ``--animate`` option of ``solve``/``cycle``.

Kept out of :mod:`kamambare_ocp.cli` so that module stays a list of sub-commands; the heavy
imports (matplotlib, plotly) happen only when a command runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .errors import EXIT_OK


def animate_results(directory: Path, quiet: bool, final: Path | None = None) -> None:
    """``--animate``: write ``animation.gif`` and ``animation.html`` into a results directory.

    ``final``: where ``directory`` will be moved (a result written in a temporary directory
    and swapped into place), for the paths printed.
    """
    from .animate import animate
    from .viewer import write_viewer

    gif = animate(directory, progress=not quiet)
    html = write_viewer(directory)
    where = final if final is not None else directory
    print(f"animation      {where / gif.name}\nviewer         {where / html.name}")


def cmd_animate(args: argparse.Namespace) -> int:
    """Animate a stage, cycle or climb results directory (GIF/MP4, and the HTML viewer)."""
    from .animate import animate, check_output, check_still_time, still
    from .errors import InputError

    if args.out is not None:
        check_output(Path(args.out))
    if args.html and Path(args.html).suffix.lower() not in (".html", ".htm"):
        raise InputError("--html", f"{Path(args.html).name}: the viewer is an .html file")
    if args.still is not None and Path(args.still).suffix.lower() != ".png":
        raise InputError("--still", f"{Path(args.still).name}: a still frame is a .png file")
    if args.still is not None:
        check_still_time(args.results, args.at)
    out = animate(
        args.results,
        args.out,
        fps=args.fps,
        speed=args.speed,
        hold_speed=args.hold_speed,
        view=args.view,
        width=args.width,
        progress=not args.quiet,
    )
    print(out)
    if args.html is not None:
        from .viewer import write_viewer

        html = args.html or str(Path(args.results) / "animation.html")
        print(
            write_viewer(
                args.results, html, fps=args.fps, speed=args.speed, hold_speed=args.hold_speed
            )
        )
    if args.still is not None:
        print(still(args.results, args.still, at=args.at, view=args.view, width=args.width))
    return EXIT_OK


def cmd_urdf(args: argparse.Namespace) -> int:
    """Write the robot description as URDF."""
    from .urdf import write_urdf

    print(write_urdf(args.robot, args.out))
    return EXIT_OK


def add_animation_parsers(sub: Any, epilog: str, fmt: type) -> None:  # noqa: ANN401
    """Add the ``animate`` and ``urdf`` sub-commands to the CLI's subparsers."""
    a = sub.add_parser(
        "animate",
        help="3D animation of a stage, cycle or climb result (GIF/MP4, HTML viewer)",
        epilog=epilog,
        formatter_class=fmt,
    )
    a.add_argument("results", help="a results directory, e.g. results/leg_on_air")
    a.add_argument("--out", help="output .gif or .mp4 (default: <results>/animation.gif)")
    a.add_argument("--fps", type=float, default=10.0, help="frames per second (default 10)")
    a.add_argument("--speed", type=float, help="speed-up of the motion (default: auto)")
    a.add_argument("--hold-speed", type=float, help="speed-up of the holds (default: auto)")
    a.add_argument("--view", default="iso", help="iso (default), front, side or top")
    a.add_argument("--width", type=int, default=480, help="image width, px (default 480)")
    a.add_argument(
        "--html",
        nargs="?",
        const="",
        help="also write the interactive viewer (default file: <results>/animation.html)",
    )
    a.add_argument("--still", help="also write one frame as a PNG (the README's pictures)")
    a.add_argument("--at", type=float, help="time of the still frame, s (default: mid-motion)")
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    a.set_defaults(func=cmd_animate)
    u = sub.add_parser(
        "urdf", help="the robot description as URDF", epilog=epilog, formatter_class=fmt
    )
    u.add_argument("robot", nargs="?", help="robot description YAML (default: the shipped one)")
    u.add_argument("--out", help="output file (default: stdout)")
    u.set_defaults(func=cmd_urdf)


__all__ = ["add_animation_parsers", "animate_results", "cmd_animate", "cmd_urdf"]
