"""3-D view: deformed ring and vessel extruded, coloured by displacement, with a fluid slice coloured by
vorticity; rendered off screen by PyVista into a PNG (server side)."""

from __future__ import annotations

import io
import math
import threading
from collections import OrderedDict
from typing import Any

import numpy as np
import panel as pn

from ..jobs import RENDER_POOL, LatestJob

_LOCK = threading.Lock()  # VTK is not thread-safe: one plotter per process, used under this lock
_PLOTTER: Any = None
SIZE = (760, 520)
FRAMES = 24  # phase steps per period, as the field view's player
CACHE_FRAMES = 2 * FRAMES  # rendered PNGs kept per session (a looping player replays from here)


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
    bounds = {name: (a, b) for name, a, b in shape.boundaries()}
    a1, a2 = bounds["ring"]
    height = 1.2 * a2
    ring = _band(shape, a1, a2, "displacement", height, ph, 4, 180, 6, True)
    fluids = [
        _band(shape, max(a, 1e-3 * b), b, "vorticity", 0.0, ph, 40, 180, 1, False)
        for name, (a, b) in bounds.items()
        if "fluid" in name
    ]
    with _LOCK:
        p = _plotter()
        p.clear()
        p.set_background("white")
        p.add_mesh(
            ring,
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
        for f in fluids:
            p.add_mesh(f, scalars="vorticity", cmap="RdBu_r", opacity=0.9, show_scalar_bar=False)
        if "vessel" in bounds:
            a3, a4 = bounds["vessel"]
            p.add_mesh(
                _band(shape, a3, a4, "displacement", height, ph, 3, 180, 4, True),
                color="#999999",
                opacity=0.35,
            )
        else:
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


class ThreeDView:
    def __init__(self, explorer: Any, fields_module: Any, gl_message: str | None) -> None:
        self.ex = explorer
        self.message = gl_message or (None if fields_module is not None else "solver.fields is not available")
        self.image = pn.pane.PNG(None, width=SIZE[0], height=SIZE[1])
        self.caption = pn.pane.HTML(
            "<b>3-D view disabled:</b> " + self.message if self.message else "", css_classes=["md-3d-caption"]
        )
        self.download = pn.widgets.FileDownload(
            callback=self._png, filename="microdisk-3d.png", label="Download PNG", width=160
        )
        # the phase player of the 3-D tab; it moves the field view's player (one phase for both views)
        self.player = pn.widgets.Player(
            name="phase ωt",
            start=0,
            end=FRAMES - 1,
            value=0,
            interval=700,  # a frame renders in ~0.4 s; superseded frames are dropped
            loop_policy="loop",
            width=260,
            show_loop_controls=False,
            visible=False,
            css_classes=["md-3d-player"],
        )
        self.panel = pn.Column(
            self.caption, self.player, self.image, self.download, css_classes=["md-3d"]
        )
        self._png_bytes = b""
        self._key: Any = None
        self._frames: OrderedDict[tuple, bytes] = OrderedDict()
        self.field: Any = None  # the field view, whose phase this view follows (attach_phase)
        self.job = LatestJob(self._work, self._apply, self._fail, pool=RENDER_POOL)

    def attach_phase(self, field) -> None:
        """Follow the field view's phase (its slider and player), and drive it from this player."""
        self.field = field
        self.player.param.watch(lambda e: setattr(field.player, "value", e.new), "value")
        field.player.param.watch(lambda e: setattr(self.player, "value", e.new), "value")
        self.player.param.watch(lambda e: self._follow(e.new), "value")

    def _follow(self, step: int) -> None:
        if self.field is not None:
            self.field.phase.value = step * 2 * math.pi / FRAMES
        self.ex.extras.refresh()

    def refresh(self, ctx) -> None:
        if self.message:
            return
        mode = ctx[3]
        self.player.visible = mode.kind != "overdamped"
        phase = float(self.field.phase.value) if self.field is not None and self.player.visible else 0.0
        key = (*ctx[:3], mode.n, mode.index, mode.Omega, round(phase, 9))
        if key == self._key:
            return
        self._key = key
        if key in self._frames:  # rendered before: no job
            self._frames.move_to_end(key)
            self._apply(((ctx, phase), key), self._frames[key])
            return
        self.ex.status.set("3d", "rendering 3-D view…")
        self.job.submit(((ctx, phase), key))

    def _work(self, req, stale) -> bytes:
        ((params, case, vessel, mode), phase), _ = req
        return render_png(self.ex.shape(params, case, vessel, mode), phase)

    def _apply(self, req, png: bytes) -> None:
        (ctx, phase), key = req
        self._frames[key] = png
        while len(self._frames) > CACHE_FRAMES:
            self._frames.popitem(last=False)
        if key != self._key:  # a newer frame was asked for meanwhile: keep this one for later
            return
        self._png_bytes = png
        self.image.object = png
        mode = ctx[3]
        when = f" at phase ωt = {phase:.2f} rad" if mode.kind != "overdamped" else " (overdamped: no phase)"
        self.caption.object = (
            f"n = {mode.n}, root {mode.index}{when}: ring coloured by |u| (deformation drawn "
            f"0.1 a1 at its largest), fluid slice by vorticity (blue/red), vessel grey."
        )
        self.ex.status.set("3d")

    def _fail(self, req, message: str) -> None:
        self.ex.status.set("3d", f"3-D view failed: {message}", "error")

    def _png(self) -> io.BytesIO:
        return io.BytesIO(self._png_bytes)
