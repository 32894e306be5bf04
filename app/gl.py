"""Probe off-screen OpenGL rendering in a subprocess (VTK segfaults instead of raising)."""

from __future__ import annotations

import os
import subprocess
import sys

PROBE = """
import pyvista as pv
pv.OFF_SCREEN = True
p = pv.Plotter(off_screen=True, window_size=(64, 64))
p.add_mesh(pv.Sphere())
img = p.screenshot(return_img=True)
assert img.shape[0] == 64
print("ok")
"""


def probe(timeout: float = 60.0) -> str | None:
    """None when PyVista renders off screen; otherwise the reason the 3-D view is disabled."""
    env = dict(os.environ)
    env.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        r = subprocess.run(
            [sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=timeout, env=env
        )
    except subprocess.TimeoutExpired:
        return "off-screen rendering probe timed out"
    except OSError as exc:
        return f"off-screen rendering probe failed: {exc}"
    if r.returncode == 0 and "ok" in r.stdout:
        return None
    tail = (r.stderr.strip().splitlines() or [f"exit status {r.returncode}"])[-1]
    return f"off-screen OpenGL rendering does not work here ({tail[:200]})"
