"""The interactive viewer in a real headless browser (Chromium from Debian's packages).

The page is loaded with a virtual-time budget; the test reads the DOM that Chromium dumps (the
viewer's script marks ``<body>`` once plotly has built its WebGL scene, and records any
JavaScript error), the console messages Chromium logs on stderr, and a screenshot, in which the
robot's leg colours must appear.  Skipped only when no Chromium is installed AND ``CI`` is unset;
under CI (.ci/run installs ``chromium``) it always runs.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from kamambare_ocp.viewer import COLOURS, ERROR_HOOK, write_viewer

ROOT = Path(__file__).resolve().parents[1]
CONSOLE_ERROR = re.compile(r"CONSOLE.*(Uncaught|Error|error)")


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI"):
        pytest.fail("chromium not found under CI (.ci/run installs it)")
    pytest.skip("chromium not installed (apt-get install -y chromium)")


def _load(page: Path, tmp: Path, shot: Path) -> tuple[str, str]:
    """Load ``page``; returns (dumped DOM, stderr log) and writes the screenshot ``shot``."""
    cmd = [
        _chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp / 'profile'}",
        "--enable-unsafe-swiftshader",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=20000",
        "--window-size=1000,750",
        f"--screenshot={shot}",
        "--dump-dom",
        page.resolve().as_uri(),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)
    return out.stdout, out.stderr


def _body(dom: str) -> str:
    m = re.search(r"<body[^>]*>", dom)
    assert m, "no <body> in the dumped DOM"
    return m.group(0)


def test_viewer_renders_the_robot_in_chromium(tmp_path: Path) -> None:
    page = write_viewer(ROOT / "results" / "leg_on_air", tmp_path / "animation.html")
    shot = tmp_path / "viewer.png"
    dom, log = _load(page, tmp_path, shot)
    body = _body(dom)
    assert 'data-robot-rendered="yes"' in body, body
    assert "data-errors" not in body, body
    assert int(re.search(r'data-frames="(\d+)"', body).group(1)) > 10
    assert int(re.search(r'data-canvases="(\d+)"', body).group(1)) >= 1
    errors = [ln for ln in log.splitlines() if CONSOLE_ERROR.search(ln)]
    assert not errors, errors
    # the screenshot shows the robot: pixels of the clinging (blue) and swinging (orange) legs
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    for role in ("clinging", "swinging"):
        rgb = np.array([int(COLOURS[role][i : i + 2], 16) for i in (1, 3, 5)])
        close = np.abs(img - rgb).sum(axis=2) < 40
        assert close.sum() > 200, f"{role} legs not visible in {shot}"
    print(f"screenshot: {shot}")


def test_a_broken_page_is_caught(tmp_path: Path) -> None:
    """The checks above can fail: a page with a script error is reported."""
    page = tmp_path / "broken.html"
    page.write_text(
        f"<html><head>{ERROR_HOOK}</head><body><script>notAFunction();</script></body></html>"
    )
    dom, log = _load(page, tmp_path, tmp_path / "broken.png")
    assert "data-errors" in _body(dom) and "notAFunction" in _body(dom)
    assert any(CONSOLE_ERROR.search(ln) for ln in log.splitlines())
