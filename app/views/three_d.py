"""3-D view: deformed ring and vessel extruded, coloured by displacement, with a fluid slice coloured by
vorticity; rendered off screen by PyVista on a compute worker (:mod:`app.render3d`) into a PNG."""

from __future__ import annotations

import io
import math
import time
from typing import Any

import panel as pn

from .. import tasks
from ..engine import BACKGROUND, work_key
from ..render3d import SIZE
from ..trace import trace
from .common import LiveHTML
from .context import ModeContext, Services

FRAMES = 24  # phase steps per period, as the field view's player


class ThreeDView:
    def __init__(self, services: Services, fields_module: Any, gl_message: str | None) -> None:
        self.services = services
        self.message = gl_message or (None if fields_module is not None else "solver.fields is not available")
        self.image = pn.pane.PNG(None, width=SIZE[0], height=SIZE[1])
        self.caption = LiveHTML(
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
        self.field: Any = None  # the field view, whose phase this view follows (attach_phase)

    def attach_phase(self, field) -> None:
        """Follow the field view's phase (its slider and player), and drive it from this player."""
        self.field = field
        self.player.param.watch(lambda e: setattr(field.player, "value", e.new), "value")
        field.player.param.watch(lambda e: setattr(self.player, "value", e.new), "value")
        self.player.param.watch(lambda e: self._follow(e.new), "value")

    def _follow(self, step: int) -> None:
        if self.field is not None:
            self.field.phase.value = step * 2 * math.pi / FRAMES
        self.services.refresh()

    def refresh(self, ctx: ModeContext) -> None:
        if self.message:
            return
        mode = ctx.mode
        self.player.visible = mode.kind != "overdamped"
        phase = float(self.field.phase.value) if self.field is not None and self.player.visible else 0.0
        params, case, vessel = ctx.params, ctx.case, ctx.vessel
        key = work_key("frame", params, case, vessel, mode.n, mode.index, mode.Omega, round(phase, 9))
        if key == self._key:
            return
        self._key = key
        cached = self.services.engine.cached(key)
        if cached is not None:  # rendered before (a looping player replays from the engine's cache)
            self._apply(ctx, phase, key, cached)
            return
        self.services.status.set("3d", "rendering 3-D view…")
        self.services.jobs.run("3d", self._work, ctx, phase, key)

    async def _work(self, ctx: ModeContext, phase: float, key: str) -> None:
        """One frame, rendered on the engine (background work)."""
        gen = self.services.jobs.current("3d")
        params, case, vessel, mode = ctx.params, ctx.case, ctx.vessel, ctx.mode
        t0 = time.perf_counter()
        png = await self.services.engine.compute(key, tasks.render_frame, params, case, vessel, mode, phase,
                                           self.services.limits.time_limit_s, priority=BACKGROUND)
        trace(f"3-D frame: {1e3 * (time.perf_counter() - t0):.0f} ms")
        self.services.jobs.apply("3d", gen, self._apply, ctx, phase, key, png)

    def _apply(self, ctx: ModeContext, phase: float, key: str, png: bytes) -> None:
        if key != self._key:  # a newer frame was asked for meanwhile
            return
        self._png_bytes = png
        self.image.object = png
        mode = ctx.mode
        when = f" at phase ωt = {phase:.2f} rad" if mode.kind != "overdamped" else " (overdamped: no phase)"
        self.caption.object = (
            f"n = {mode.n}, root {mode.index}{when}: ring coloured by |u| (deformation drawn "
            f"0.1 a1 at its largest), fluid slice by vorticity (blue/red), vessel grey."
        )
        self.services.status.set("3d")

    def _png(self) -> io.BytesIO:
        return io.BytesIO(self._png_bytes)
