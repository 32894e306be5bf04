"""Sweeps (paper Figs 3, 4): the selected root followed through a parameter range by continuation.

Besides every parameter, the solver's derived quantities (:data:`solver.sweep.DERIVED`) can be swept:
the fluid gap with the vessel thickness kept (Fig. 3), the modulus ratio E2/E1 (Fig. 4), the ring
thickness and the viscosity of both fluids.  Each choice has a default range and axis type (log for
positive quantities spanning decades, linear for Poisson ratios and radii).

Runs are overlaid, as in the paper's figures: each run adds a coloured line with a legend entry to the
figure, until "Clear runs" or a run of another quantity, axis type or frequency unit (Bokeh cannot
switch an axis between log and linear in place)."""

from __future__ import annotations

import math

import panel as pn
from bokeh.models import ColumnDataSource, HoverTool, Line, Scatter, Title
from bokeh.palettes import Category10_10
from bokeh.plotting import figure

from solver.params import DESCRIPTIONS, names
from solver.sweep import DERIVED, SweepPoint, axis_values, current_value, sweep_values
from solver.sweep import unit_of as solver_unit_of

from .. import tasks
from ..engine import BACKGROUND, work_key
from ..units import magnitude, si, si_formatter
from ..widgets import checkbox
from .common import FrequencyAxis, LiveHTML, add_glyph
from .context import ModeContext, Services

#: the select's options: the paper's sweeps first, then the other derived quantities, then parameters
CHOICES = {
    "gap a3 − a2, vessel thickness kept (Fig. 3)": "gap",
    "E2/E1, E1 kept (Fig. 4)": "E2/E1",
    "ring thickness a2 − a1": "ring_thickness",
    "viscosity η of both fluids": "eta",
    **{f"{n}: {DESCRIPTIONS.get(n, n)}": n for n in names()},
}


def quantity_label(name: str) -> str:
    """The axis title of a sweep of ``name``: the derived quantity's label (which says what it keeps)
    or the parameter's description."""
    return DERIVED[name][1] if name in DERIVED else DESCRIPTIONS.get(name, name)


def unit_of(name: str) -> str:
    """:func:`solver.sweep.unit_of` as displayed (Pa·s, kg/m³)."""
    unit = solver_unit_of(name)
    return {"Pa s": "Pa·s", "kg/m^3": "kg/m³"}.get(unit, unit)


def default_range(params, name: str) -> tuple[float, float, bool]:
    """(from, to, log axis) for sweeping ``name`` from ``params``."""
    if name == "gap":
        return 0.02 * params.a1, 3.0 * params.a1, True
    if name == "E2/E1":
        return 1.0, 1e3, True
    radii = {"a1": (0.5 * params.a1, 0.95 * params.a2), "a2": (1.02 * params.a1, 0.98 * params.a3),
             "a3": (1.05 * params.a2, 0.98 * params.a4), "a4": (1.02 * params.a3, 3.0 * params.a3)}
    if name in radii:
        return (*radii[name], False)
    v = current_value(params, name)
    if name in ("poisson1", "poisson2"):
        return max(-0.95, v - 0.5), 0.49, False
    if math.isfinite(v) and v > 0:
        span = 100.0 if name in ("eta", "eta1", "eta2") else 10.0
        return v / span, v * span, True
    return 100.0, 5000.0, True  # e.g. an incompressible fluid's sound speed (c = inf)


def run_rows(points: list[SweepPoint], name: str, units: str) -> dict:
    """Source columns of the solved ``points`` of a sweep of ``name``: value, |ω| in ``units``, and
    their display strings (with SI prefixes) for the hover tool."""
    unit, yunit = unit_of(name), {"Hz": "Hz", "rad/s": "rad/s"}.get(units)
    ys = [magnitude(p.mode, units) for p in points]
    return {
        "x": [p.value for p in points],
        "y": ys,
        "xs": [si(p.value, unit) if unit else f"{p.value:.5g}" for p in points],
        "ys": [si(y, yunit) if yunit else f"{y:.5g}" for y in ys],
        "zeta": [p.mode.damping_ratio for p in points],
        "kind": [p.mode.kind for p in points],
    }


class SweepView:
    def __init__(self, services: Services) -> None:
        self.services = services
        self.ctx: ModeContext | None = None      # the selected mode the sweep follows
        self.settings = st = services.state.sweep   # in the URL: sweep, sweep_from, sweep_to, ...
        st.param["points"].bounds = (3, services.limits.sweep_points_max)
        self.name = pn.widgets.Select.from_param(st.param.quantity, name="quantity", options=CHOICES,
                                                 width=260, css_classes=["md-sweep-quantity"])
        self.lo = pn.widgets.FloatInput.from_param(st.param.lo, name="from (SI)", width=120,
                                                   css_classes=["md-sweep-from"])
        self.hi = pn.widgets.FloatInput.from_param(st.param.hi, name="to (SI)", width=120,
                                                   css_classes=["md-sweep-to"])
        self.num = pn.widgets.IntInput.from_param(st.param.points, name="points", width=90,
                                                  css_classes=["md-sweep-points"])
        self.log = checkbox(st, "log", "log scale", margin=(28, 5, 5, 5))
        self.run = pn.widgets.Button(name="Run sweep", button_type="primary", width=120)
        self.stop = pn.widgets.Button(name="Cancel", button_type="warning", width=100, disabled=True)
        self.clear = pn.widgets.Button(name="Clear runs", width=110)
        self.progress = pn.indicators.Progress(value=0, max=100, width=300, visible=False)
        self.info = LiveHTML("", styles={"font-size": "0.85em"}, css_classes=["md-sweep-info"])
        st.param.watch(lambda e: self.set_defaults(), "quantity")
        self.run.on_click(lambda e: pn.state.execute(self.start, schedule=True))  # under the doc lock
        self.stop.on_click(lambda e: pn.state.execute(self.cancel, schedule=True))
        self.clear.on_click(lambda e: pn.state.execute(self.clear_runs, schedule=True))
        self._defaults_done = False
        self.key = (True, "gap", "nondim")   # (log x axis, quantity, frequency unit) of the figure
        self.runs: list[tuple[str, dict]] = []   # (legend label, source columns) of the runs drawn
        self._summary: tuple = (None, "")   # (ModeContext.selection(), info line) of the last run
        self.plot = pn.pane.Bokeh(sizing_mode="stretch_width")
        self._draw_runs()
        self.panel = pn.Column(
            pn.Row(self.name, self.lo, self.hi, self.num, self.log),
            pn.Row(self.run, self.stop, self.clear, self.progress),
            self.info,
            self.plot,
            sizing_mode="stretch_width",
            css_classes=["md-sweep"],
        )

    @staticmethod
    def _figure(log_x: bool, name: str, units: str):
        """An empty figure for sweeps of ``name`` with |ω| in ``units``."""
        fig = figure(
            height=400,
            sizing_mode="stretch_width",
            x_axis_type="log" if log_x else "linear",
            y_axis_type="log",
            tools="pan,wheel_zoom,box_zoom,reset,save,hover",
            title=Title(text=f"Sweep of {name}"),
            x_axis_label=quantity_label(name),
        )
        fig.toolbar.logo = None
        if unit_of(name):
            fig.xaxis.formatter = si_formatter(unit_of(name))
        FrequencyAxis(fig.yaxis[0], log=True).set(units)
        fig.select_one(HoverTool).tooltips = [
            ("run", "@run"),
            ("value", "@xs"),
            ("|ω|", "@ys"),
            ("damping", "@zeta"),
            ("kind", "@kind"),
        ]
        return fig

    def clear_runs(self) -> None:
        """An empty figure for the same quantity (the runs drawn so far are dropped)."""
        self.runs = []
        self._draw_runs()

    def _add_run(self, label: str, data: dict) -> None:
        """One more run with a legend entry ``label``, drawn with the earlier ones."""
        if any(lab == label for lab, _ in self.runs):   # the same root again (another range or parameters)
            label = f"{label} (run {len(self.runs) + 1})"
        self.runs.append((label, {**data, "run": [label] * len(data["x"])}))
        self._draw_runs()

    def _draw_runs(self) -> None:
        """A new figure with every run as a line with markers, each in its colour.  (A new figure: a
        legend added to a figure on the page fails in BokehJS, 'cannot find a view for Legend', and
        the rest of that update is lost.)"""
        self.fig = self._figure(*self.key)
        if not self.runs:   # an empty line: a figure without renderers is an invalid Bokeh document
            add_glyph(self.fig, Line(x="x", y="y"), ColumnDataSource({"x": [], "y": []}))
        for k, (label, data) in enumerate(self.runs):
            color = Category10_10[k % len(Category10_10)]
            source = ColumnDataSource(data)
            add_glyph(self.fig, Line(x="x", y="y", line_width=2, line_color=color), source, legend=label)
            add_glyph(self.fig, Scatter(x="x", y="y", size=6, fill_color=color, line_color=color), source,
                      legend=label)
        self.plot.object = self.fig

    def set_defaults(self) -> None:
        """Range and axis type for the chosen quantity, from the current parameters."""
        if self.ctx is None:
            return
        st = self.settings
        lo, hi, log = default_range(self.ctx.params, st.quantity)
        st.param.update(lo=float(f"{lo:.4g}"), hi=float(f"{hi:.4g}"), log=log)
        self._label_range()

    def _label_range(self) -> None:
        unit = unit_of(self.settings.quantity)
        self.lo.name, self.hi.name = (f"from ({unit})", f"to ({unit})") if unit else ("from", "to")

    def context_changed(self, ctx: ModeContext) -> None:
        self.ctx = ctx
        if not self._defaults_done:  # first visit: ranges from the parameters (unless the URL set them)
            self._defaults_done = True
            st = self.settings
            if all(getattr(st, k) == st.param[k].default for k in ("quantity", "lo", "hi", "log")):
                self.set_defaults()
            self._label_range()
        if self.services.jobs.running("sweep"):
            return
        if self._summary[0] == ctx.selection():
            self.info.object = self._summary[1]   # a later spectrum of the same parameters: the run stands
            return
        name = self.settings.quantity
        now = current_value(ctx.params, name)
        self.info.object = (
            f"Follows root index {ctx.mode.index} of n = {ctx.mode.n} ({ctx.case}, {ctx.vessel} vessel) "
            f"through {quantity_label(name)} from its current value {name} = {si(now, unit_of(name))}; the "
            "other parameters stay as in the sidebar. Press Run; each run adds a line."
        )

    def start(self) -> None:
        ctx, st = self.ctx, self.settings
        if ctx is None:
            return
        log = bool(st.log)
        try:
            values = axis_values(float(st.lo), float(st.hi), int(st.points), log, f"sweep of {st.quantity}")
        except ValueError as exc:
            hint = "; untick log for an evenly spaced one" if log else ""
            self.services.status.set("sweep", f"{exc}{hint}", "error")
            return
        self.services.status.set("sweep")
        self.progress.visible, self.progress.value = True, 0
        self.stop.disabled, self.run.disabled = False, True
        self.services.jobs.run("sweep", self._work, (ctx, st.quantity, values, ctx.units, log))

    def cancel(self) -> None:
        self.services.jobs.cancel("sweep")
        self.services.status.set("sweep", "sweep cancelled")
        self._done()

    async def _work(self, req) -> None:
        """Continuation, one point at a time on the engine (background work: the i-th point of a
        sweep gets priority BACKGROUND - i, so a long sweep never stalls another session's start)."""
        ctx, name, values, units, log = req
        params, case, vessel, mode = ctx.params, ctx.case, ctx.vessel, ctx.mode
        services = self.services
        jobs, engine, limit = services.jobs, services.engine, services.limits.time_limit_s
        gen = jobs.current("sweep")
        points, guesses = [], None
        for i, (v, p) in enumerate(zip(values, sweep_values(params, name, values))):
            key = work_key("sweep", p, float(v), case, vessel, mode.n, mode.index)
            try:
                point, guesses = await engine.compute(key, tasks.sweep_point, p, float(v), case, vessel,
                                                      mode.n, mode.index, guesses, limit,
                                                      priority=BACKGROUND - i)
            except Exception as exc:  # noqa: BLE001 - e.g. the time limit: this point is reported
                point, guesses = SweepPoint(float(v), None, False, str(exc) or type(exc).__name__), None
            points.append(point)
            jobs.apply("sweep", gen, setattr, self.progress, "value", int(100 * (i + 1) / len(values)))
        jobs.apply("sweep", gen, self._apply, req, points)

    def _apply(self, req, points: list) -> None:
        ctx, name, values, units, log = req
        good = [p for p in points if p.mode is not None]
        if (log, name, units) != self.key:
            self.key, self.runs = (log, name, units), []
        if good:
            self._add_run(f"n = {ctx.mode.n}, root {ctx.mode.index}, {name}", run_rows(good, name, units))
        bad = [p for p in points if p.mode is None]
        msg = f"{len(good)} of {len(values)} points"
        if bad:
            msg += f"; {len(bad)} impossible: {bad[0].error}"
        if len(points) < len(values):
            msg += " (cancelled)"
        self.info.object, self._summary = msg, (ctx.selection(), msg)
        self._done()

    def _done(self) -> None:
        self.progress.visible = False
        self.stop.disabled, self.run.disabled = True, False
