"""Sweeps (paper Figs 3, 4): the selected root followed through a parameter range by continuation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, HoverTool
from bokeh.plotting import figure

from solver.params import names
from solver.sweep import follow

from ..jobs import LatestJob
from ..units import magnitude

CHOICES = {"gap a3 (m)": "a3", "E2/E1 via E2 (Pa)": "E2", **{n: n for n in names()}}


class SweepView:
    def __init__(self, explorer: Any) -> None:
        self.ex = explorer
        self.name = pn.widgets.Select(name="parameter", options=CHOICES, value="a3", width=200)
        self.lo = pn.widgets.FloatInput(name="from (SI)", value=5.8e-6, width=120)
        self.hi = pn.widgets.FloatInput(name="to (SI)", value=14.7e-6, width=120)
        self.num = pn.widgets.IntInput(name="points", value=25, start=3, end=200, width=90)
        self.log = pn.widgets.Checkbox(name="log spacing", value=True)
        self.run = pn.widgets.Button(name="Run sweep", button_type="primary", width=120)
        self.stop = pn.widgets.Button(name="Cancel", button_type="warning", width=100, disabled=True)
        self.progress = pn.indicators.Progress(value=0, max=100, width=300, visible=False)
        self.info = pn.pane.HTML("", styles={"font-size": "0.85em"}, css_classes=["md-sweep-info"])
        self.name.param.watch(self._defaults, "value")
        self.run.on_click(lambda e: pn.state.execute(self.start, schedule=True))  # under the doc lock
        self.stop.on_click(lambda e: pn.state.execute(self.cancel, schedule=True))
        self.fig = figure(
            height=360,
            sizing_mode="stretch_width",
            x_axis_type="log",
            y_axis_type="log",
            tools="pan,wheel_zoom,box_zoom,reset,save,hover",
            title="Sweep",
        )
        self.fig.toolbar.logo = None
        self.source = ColumnDataSource({"x": [], "y": [], "zeta": [], "kind": []})
        self.fig.line("x", "y", source=self.source, line_width=2)
        self.fig.scatter("x", "y", source=self.source, size=6)
        self.fig.select_one(HoverTool).tooltips = [
            ("value", "@x"),
            ("|ω|", "@y"),
            ("damping", "@zeta"),
            ("kind", "@kind"),
        ]
        self.job = LatestJob(self._work, self._apply, self._fail)
        self.panel = pn.Column(
            pn.Row(self.name, self.lo, self.hi, self.num, self.log),
            pn.Row(self.run, self.stop, self.progress),
            self.info,
            self.fig,
            sizing_mode="stretch_width",
            css_classes=["md-sweep"],
        )

    def _defaults(self, event) -> None:
        ctx = self.ex.extras.context() if hasattr(self.ex, "extras") else None
        if ctx is None:
            return
        v = getattr(ctx[0], event.new)
        if event.new == "a3":
            self.lo.value, self.hi.value = ctx[0].a2 * 1.05, ctx[0].a4 * 0.98
        elif math.isfinite(v) and v > 0:
            self.lo.value, self.hi.value = v / 10, v * 10
        else:
            self.lo.value, self.hi.value = v - 0.2, v + 0.05

    def context_changed(self, ctx) -> None:
        self.info.object = (
            f"Follows root index {ctx[3].index} of n = {ctx[3].n} ({ctx[1]}, {ctx[2]} vessel) "
            f"from the current parameters; press Run. Only the chosen parameter changes (a gap sweep "
            f"moves a3 with a4 fixed, so a3 < a4)."
        )

    def start(self) -> None:
        ctx = self.ex.extras.context()
        if ctx is None:
            return
        lo, hi, num = float(self.lo.value), float(self.hi.value), int(self.num.value)
        if self.log.value and lo > 0 and hi > 0:
            values = np.geomspace(lo, hi, num)
        else:
            values = np.linspace(lo, hi, num)
        self.progress.visible, self.progress.value = True, 0
        self.stop.disabled, self.run.disabled = False, True
        self.source.data = {"x": [], "y": [], "zeta": [], "kind": []}
        self.job.submit((ctx, self.name.value, values, self.ex.state.units))

    def cancel(self) -> None:
        self.job.cancel()
        self.ex.status.set("sweep", "sweep cancelled")

    def _work(self, req, stale) -> list:
        (params, case, vessel, mode), name, values, units = req

        def progress(i: int, total: int) -> None:
            self.job._schedule(lambda: setattr(self.progress, "value", int(100 * i / total)))

        return follow(
            params, case, vessel, mode.n, name, values, index=mode.index, should_stop=stale, progress=progress
        )

    def _apply(self, req, points: list) -> None:
        units = req[3]
        good = [p for p in points if p.mode is not None]
        self.source.data = {
            "x": [p.value for p in good],
            "y": [magnitude(p.mode, units) for p in good],
            "zeta": [p.mode.damping_ratio for p in good],
            "kind": [p.mode.kind for p in good],
        }
        bad = [p for p in points if p.mode is None]
        msg = f"{len(good)} of {len(req[2])} points"
        if bad:
            msg += f"; {len(bad)} impossible: {bad[0].error}"
        if len(points) < len(req[2]):
            msg += " (cancelled)"
        self.info.object = msg
        self.fig.title.text = f"Sweep of {req[1]}: root {req[0][3].index} of n = {req[0][3].n}"
        self.fig.xaxis.axis_label = req[1]
        self.fig.yaxis.axis_label = {"nondim": "|ω| a1²/ν", "Hz": "|ω|/2π (Hz)", "rad/s": "|ω| (rad/s)"}[
            units
        ]
        self._done()

    def _fail(self, req, message: str) -> None:
        self.ex.status.set("sweep", f"sweep failed: {message}", "error")
        self._done()

    def _done(self) -> None:
        self.progress.visible = False
        self.stop.disabled, self.run.disabled = True, False
