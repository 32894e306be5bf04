"""The 3-D scene of a mode, rendered off screen by PyVista into PNG bytes (runs on a compute worker;
no Panel here): the deformed solids extruded (the first, the paper's ring, coloured by
displacement; the others translucent), the fluid layers as a slice coloured by vorticity, the
rigid wall as a translucent cylinder."""

from __future__ import annotations

import io
import threading
from typing import Any

import numpy as np

_LOCK = threading.Lock()  # VTK is not thread-safe: one plotter per process, used under this lock
_PLOTTER: Any = None
SIZE = (760, 520)  # px


def _plotter():
    global _PLOTTER
    if _PLOTTER is None:
        import pyvista as pv

        pv.OFF_SCREEN = True
        _PLOTTER = pv.Plotter(off_screen=True, window_size=SIZE)
    return _PLOTTER


def _band(
    shape,
    r_in: float,
    r_out: float,
    quantity: str,
    height: float,
    phase: float,
    nr: int,
    nt: int,
    z_layers: int,
    displace: bool,
):
    """A structured grid over r_in..r_out (m), extruded to ``height``, in µm, coloured by ``quantity``."""
    import pyvista as pv

    r = np.linspace(r_in, r_out, nr)
    t = np.linspace(0, 2 * np.pi, nt)
    R, T = np.meshgrid(r, t, indexing="ij")
    x, y = R * np.cos(T), R * np.sin(T)
    values = np.nan_to_num(shape.at_points(x, y, quantity, phase))
    if displace:
        x, y = shape.displaced(x, y, 0.1, phase)
    z = np.linspace(0, height, z_layers)
    X = np.repeat(x[..., None], z_layers, axis=2) * 1e6
    Y = np.repeat(y[..., None], z_layers, axis=2) * 1e6
    Z = np.broadcast_to(z, X.shape) * 1e6
    grid = pv.StructuredGrid(X, Y, Z)
    grid.point_data[quantity] = np.repeat(values[..., None], z_layers, axis=2).ravel(order="F")
    return grid


def render_png(shape, phase: float) -> bytes:
    """The scene of ``shape`` at ``phase`` as PNG bytes."""
    from PIL import Image

    ph = phase if shape.oscillates else 0.0
    bounds = [(a, b) for _, a, b in shape.boundaries()]
    solids = shape.indices("solid")
    height = 1.2 * (bounds[solids[0]][1] if solids else shape.outer_radius)
    # the first solid (the paper's ring) coloured by |u|, the other solids translucent grey
    structure = [
        _band(shape, max(bounds[i][0], 1e-3 * bounds[i][1]), bounds[i][1], "displacement", height, ph,
              4 if k == 0 else 3, 180, 6 if k == 0 else 4, True)
        for k, i in enumerate(solids)
    ]
    fluids = [
        _band(shape, max(a, 1e-3 * b), b, "vorticity", 0.0, ph, 40, 180, 1, False)
        for a, b in (bounds[i] for i in shape.indices("fluid"))
    ]
    with _LOCK:
        p = _plotter()
        p.clear()
        p.set_background("white")
        for k, band in enumerate(structure):
            if k == 0:
                p.add_mesh(
                    band,
                    scalars="displacement",
                    cmap="plasma",
                    show_edges=False,
                    scalar_bar_args={
                        "title": "|u| (m)",
                        "vertical": True,
                        "position_x": 0.8,
                        "width": 0.08,
                        "fmt": "%.2g",
                    },
                )
            else:
                p.add_mesh(band, color="#999999", opacity=0.35)
        for f in fluids:
            p.add_mesh(f, scalars="vorticity", cmap="RdBu_r", opacity=0.9, show_scalar_bar=False)
        if shape.stack.outer == "rigid":
            import pyvista as pv

            r3 = shape.outer_radius * 1e6
            wall = pv.Cylinder(
                center=(0, 0, height * 5e5),
                direction=(0, 0, 1),
                radius=r3,
                height=height * 1e6,
                resolution=120,
                capping=False,
            )
            p.add_mesh(wall, color="#888888", opacity=0.25)
        p.camera_position = "iso"
        p.camera.zoom(1.3)
        p.render()  # otherwise screenshot() returns the previous frame
        img = p.screenshot(return_img=True)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()
