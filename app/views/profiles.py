"""Radial profiles (the paper's Figs 5-7): chosen fields of the selected mode against r at an angle
theta, across every layer, with the interfaces drawn, a continuity readout and a CSV download."""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
import pandas as pd
import panel as pn
from bokeh.models import ColumnDataSource, Span
from bokeh.plotting import figure

from solver.fields import QUANTITIES

from .. import tasks
from ..engine import FOREGROUND, work_key
from ..state import PROFILE_QUANTITIES
from .common import LiveHTML, button_group_stylesheet
from .context import ModeContext, Services

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]


def _segments(r: np.ndarray, layer: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """r, y with a NaN between layers: each layer is its own line (an interface's two sides)."""
    xs, ys = [], []
    for i in np.unique(layer):
        sel = layer == i
        xs += [r[sel], [np.nan]]
        ys += [y[sel], [np.nan]]
    return np.concatenate(xs), np.concatenate(ys)


class ProfilesView:
    def __init__(self, services: Services) -> None:
        self.services = services
        self.settings = st = services.state.profiles    # in the URL: profiles, profiles_theta, ...
        self.quantities = pn.widgets.MultiChoice.from_param(
            st.param.quantities, name="quantities",
            options={QUANTITIES[name].label: name for name in PROFILE_QUANTITIES}, max_items=6,
            sizing_mode="stretch_width", css_classes=["md-profiles-quantities"],
        )
        # theta follows the slider on release (a drag would start a profile per step)
        self.theta = pn.widgets.FloatSlider(name="θ (degrees)", start=0.0, end=180.0, step=1.0,
                                            value=st.theta, width=240, css_classes=["md-profiles-theta"])
        self.theta.param.watch(lambda e: setattr(st, "theta", e.new), "value_throttled")
        st.param.watch(lambda e: setattr(self.theta, "value", e.new), "theta")
        self.show = pn.widgets.RadioButtonGroup.from_param(
            st.param.show, name="show",
            options={"real part at the phase": "real", "magnitude and phase": "complex"},
            css_classes=["md-profiles-show"], stylesheets=[button_group_stylesheet()],
        )
        self.csv = pn.widgets.FileDownload(callback=self._csv, filename="microdisk-profiles.csv",
                                           label="Download profiles (CSV)", width=200)
        self.caption = LiveHTML("", css_classes=["md-profiles-caption"])
        self.table = pn.pane.HTML("", css_classes=["md-profiles-continuity"])
        self.figures = pn.Column(pn.pane.HTML("<i>computing…</i>"), sizing_mode="stretch_width")
        st.param.watch(lambda *e: self.services.refresh(), ["quantities", "show", "theta"])
        self.panel = pn.Column(
            pn.Row(self.quantities, sizing_mode="stretch_width"),
            pn.Row(self.theta, self.show, self.csv),
            self.caption, self.figures, self.table,
            sizing_mode="stretch_width", css_classes=["md-profiles"],
        )
        self._key: Any = None
        self._data: dict | None = None
        self._at: tuple[float, float | None] = (0.0, None)   # the drawn profile's θ and phase ωt (rad)

    def request(self) -> tuple[tuple[str, ...], float, float | None]:
        st = self.settings
        phase = float(self.services.state.phase) if st.show == "real" else None
        return tuple(st.quantities), math.radians(st.theta), phase

    def refresh(self, ctx: ModeContext) -> None:
        quantities, theta, phase = self.request()
        if not quantities:
            self.caption.object = "Choose at least one quantity."
            return
        params, case, vessel, mode = ctx.params, ctx.case, ctx.vessel, ctx.mode
        key = work_key("profiles", params, case, vessel, mode.n, mode.index, mode.Omega, quantities,
                       round(theta, 9), None if phase is None else round(phase, 9))
        if key == self._key:
            return
        self._key = key
        self.services.status.set("profiles", "computing profiles…")
        self.services.jobs.run("profiles", self._work, ctx, (quantities, theta, phase), key)

    async def _work(self, ctx: ModeContext, req, key: str) -> None:
        gen = self.services.jobs.current("profiles")
        params, case, vessel, mode = ctx.params, ctx.case, ctx.vessel, ctx.mode
        data = await self.services.engine.compute(key, tasks.profile_data, params, case, vessel, mode, *req,
                                            self.services.limits.time_limit_s, priority=FOREGROUND)
        self.services.jobs.apply("profiles", gen, self._apply, ctx, req, key, data)

    def _apply(self, ctx: ModeContext, req, key: str, data: dict) -> None:
        if key != self._key:
            return
        self._data = data
        mode = ctx.mode
        quantities, theta, phase = req
        # the CSV's θ and phase ωt (as drawn: an overdamped mode's real shape is at ωt = 0)
        self._at = (theta, None if phase is None else (phase if mode.kind != "overdamped" else 0.0))
        figs = []
        x_range = None
        for k, q in enumerate(quantities):
            v = np.asarray(data["values"][q])
            unit = data["units"][q] or "-"
            parts = [("|" + data["labels"][q] + "|", np.abs(v), unit), ("phase", np.angle(v), "rad")] \
                if data["complex"] else [(data["labels"][q], np.real(v), unit)]
            for label, y, u in parts:
                shared = {"x_range": x_range} if x_range is not None else {}
                f = figure(height=170 if u != "rad" else 110, sizing_mode="stretch_width", **shared,
                           toolbar_location="right", tools="pan,wheel_zoom,box_zoom,reset,save,hover",
                           tooltips=[("r", "@x µm"), (label, "@y")], x_axis_label="r (µm)", y_axis_label=u)
                x_range = f.x_range
                xs, ys = _segments(data["r"], data["layer"], y)
                f.line("x", "y", source=ColumnDataSource({"x": xs, "y": ys}), color=COLORS[k % len(COLORS)],
                       line_width=2)
                for r in data["interfaces"]:
                    f.add_layout(Span(location=r, dimension="height", line_color="#888888",
                                      line_dash="dashed"))
                f.title.text = label
                figs.append(f)
        self.figures.objects = [pn.pane.Bokeh(f, sizing_mode="stretch_width") for f in figs]
        if phase is None:
            where = "complex amplitude"
        elif mode.kind != "overdamped":
            where = f"real part at phase ωt = {phase:.2f} rad"
        else:
            where = "real shape (overdamped)"
        self.caption.object = (f"n = {mode.n}, root {mode.index}: {where}, at θ = "
                               f"{math.degrees(theta):.0f}°; dashed lines: interfaces (each layer is drawn "
                               "up to its own side).")
        rows = "".join(
            f"<tr><td>{c['r'] * 1e6:.4g} µm</td><td>{data['layers'][c['inner']]} | "
            f"{data['layers'][c['outer']]}</td><td>{c['u_r']:.1e}</td><td>{c['u_theta']:.1e}</td><td>{c['sigma_rr']:.1e}</td>"
            f"<td>{c['sigma_rtheta']:.1e}</td></tr>" for c in data["continuity"])
        self.table.object = (
            "<b>Continuity at the interfaces</b> (jump relative to the largest |u| or |σ| of the mode)"
            "<table><tr><th>r</th><th>layers</th><th>u_r</th><th>u_θ</th><th>σ_rr</th><th>σ_rθ</th></tr>"
            f"{rows}</table>" if rows else "")
        self.services.status.set("profiles")

    def _csv(self) -> io.StringIO:
        buf = io.StringIO()
        d = self._data
        if d is not None:
            # each column's unit in its header; the profile's θ and phase ωt in columns of their own
            theta, phase = self._at
            cols = {"r_um": d["r"], "layer": [d["layers"][i] for i in d["layer"]],
                    "theta_deg": math.degrees(theta)}
            if phase is not None:
                cols["phase_omega_t_rad"] = phase
            for q, v in d["values"].items():
                v = np.asarray(v)
                unit = f" [{d['units'][q]}]" if d["units"][q] else ""
                if d["complex"]:
                    cols[f"{q}_abs{unit}"], cols[f"{q}_phase [rad]"] = np.abs(v), np.angle(v)
                else:
                    cols[f"{q}{unit}"] = np.real(v)
            pd.DataFrame(cols).to_csv(buf, index=False)
        buf.seek(0)
        return buf
