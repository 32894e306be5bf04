"""Maps of two parameters: frequency, damping ratio or Q of the selected root over a grid of two
sweepable quantities (e.g. gap x E2/E1, a1 x eta), by continuation along rows
(:mod:`solver.maps`).  Column 0 is one engine task; then every row is its own task, so the rows
run in parallel on every worker of the engine (a cluster, when one is configured)."""

from __future__ import annotations

import asyncio
import io

import numpy as np
import panel as pn
from bokeh.models import ColorBar, ColumnDataSource, HoverTool, LinearColorMapper, LogColorMapper, Quad
from bokeh.palettes import Viridis256
from bokeh.plotting import figure

from solver.maps import QUANTITIES, assemble
from solver.params import CASES, DESCRIPTIONS
from solver.sweep import DERIVED, SweepPoint
from solver.sweep import axis_values as sweep_axis

from .. import tasks
from ..engine import BACKGROUND, work_key
from ..state import MapSettings
from ..units import si, si_formatter
from ..widgets import checkbox
from .common import LiveHTML
from .context import ModeContext, Services
from .sweep import CHOICES, default_range, unit_of

#: quantities that span decades: a log colour scale
LOG_QUANTITIES = {"natural_frequency", "damped_frequency", "abs_nd", "quality_factor"}


def axis_values(settings: MapSettings, which: str) -> tuple[str, np.ndarray, bool]:
    """(name, values, log) of axis 'x' or 'y' of ``settings``; ValueError for an impossible range."""
    name, num, log = (getattr(settings, f"{which}{k}") for k in ("", "_points", "_log"))
    lo, hi = getattr(settings, f"{which}_from"), getattr(settings, f"{which}_to")
    try:
        return name, sweep_axis(lo, hi, num, log, f"{which} axis ({name})"), log
    except ValueError as exc:
        raise ValueError(f"{exc}{'; untick log for an evenly spaced one' if log else ''}") from None


def _edges(values: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around grid values (geometric midpoints on a log axis)."""
    v = np.log(values) if log else np.asarray(values, float)
    if len(v) == 1:
        mid = np.array([v[0] - 0.5, v[0] + 0.5])
    else:
        inner = 0.5 * (v[1:] + v[:-1])
        mid = np.concatenate([[2 * v[0] - inner[0]], inner, [2 * v[-1] - inner[-1]]])
    return np.exp(mid) if log else mid


def axis_label(name: str) -> str:
    return DERIVED[name][1] if name in DERIVED else DESCRIPTIONS.get(name, name)


class MapView:
    def __init__(self, services: Services) -> None:
        self.services = services
        self.ctx: ModeContext | None = None       # the selected mode the map is made for
        self.settings = s = services.state.map    # bounded by the server's limits (state.apply_limits)
        labels = {v: k for k, v in CHOICES.items()}
        w = {
            "x": pn.widgets.Select.from_param(s.param.x, name="columns (x)", options=CHOICES, width=240),
            "y": pn.widgets.Select.from_param(s.param.y, name="rows (y)", options=CHOICES, width=240),
            "quantity": pn.widgets.Select.from_param(
                s.param.quantity, name="map of", options={v[0]: k for k, v in QUANTITIES.items()}, width=240),
        }
        for which in ("x", "y"):
            for end in ("from", "to"):
                w[f"{which}_{end}"] = pn.widgets.FloatInput.from_param(s.param[f"{which}_{end}"], name=end,
                                                                       width=110)
            w[f"{which}_points"] = pn.widgets.IntInput.from_param(s.param[f"{which}_points"], name="points",
                                                                  width=80)
            w[f"{which}_log"] = checkbox(s, f"{which}_log", "log", margin=(28, 5, 5, 5))
        for key, widget in w.items():
            widget.css_classes = [f"md-map-{key.replace('_', '-')}"]
        self.widgets = w
        self._labels = labels
        s.param.watch(lambda *events: [self._axis_defaults(e.name) for e in events], ["x", "y"])
        s.param.watch(lambda e: self._redraw(), "quantity")
        self.run = pn.widgets.Button(name="Run map", button_type="primary", width=110,
                                     css_classes=["md-map-run"])
        self.stop = pn.widgets.Button(name="Cancel", button_type="warning", width=90, disabled=True,
                                      css_classes=["md-map-cancel"])
        self.run.on_click(lambda e: pn.state.execute(self.start, schedule=True))
        self.stop.on_click(lambda e: pn.state.execute(self.cancel, schedule=True))
        self.progress = pn.indicators.Progress(value=0, max=100, width=240, visible=False)
        self.info = LiveHTML("", styles={"font-size": "0.85em"}, css_classes=["md-map-info"])
        self.csv = pn.widgets.FileDownload(callback=self._csv, filename="microdisk-map.csv",
                                           label="Download map (CSV)", width=170, disabled=True)
        self.npz = pn.widgets.FileDownload(callback=self._npz, filename="microdisk-map.npz",
                                           label="Download map (NPZ)", width=170, disabled=True)
        self.result = None
        self._result_for: tuple | None = None   # ModeContext.selection() of the result
        self._summary = ""                      # the info line of the result
        self._shown: tuple | None = None   # (x log, y log) of the result drawn
        self.plot = pn.pane.Bokeh(sizing_mode="stretch_width")
        self.panel = pn.Column(
            pn.Row(w["x"], w["x_from"], w["x_to"], w["x_points"], w["x_log"]),
            pn.Row(w["y"], w["y_from"], w["y_to"], w["y_points"], w["y_log"]),
            pn.Row(w["quantity"], self.run, self.stop, self.progress),
            self.info,
            self.plot,
            pn.Row(self.csv, self.npz),
            sizing_mode="stretch_width",
            css_classes=["md-map"],
        )
        self._defaults_done = False

    # ---- settings ------------------------------------------------------------------------------
    def _axis_defaults(self, which: str) -> None:
        """A new quantity on an axis: its default range (from the current parameters) and spacing."""
        if self.ctx is None:
            return
        lo, hi, log = default_range(self.ctx.params, getattr(self.settings, which))
        self.settings.param.update(**{f"{which}_from": float(f"{lo:.4g}"), f"{which}_to": float(f"{hi:.4g}"),
                                      f"{which}_log": log})
        unit = unit_of(getattr(self.settings, which))
        self.widgets[f"{which}_from"].name = f"from ({unit})" if unit else "from"
        self.widgets[f"{which}_to"].name = f"to ({unit})" if unit else "to"

    def context_changed(self, ctx: ModeContext) -> None:
        self.ctx = ctx
        if not self._defaults_done:   # first visit: ranges from the parameters (unless the URL set them)
            self._defaults_done = True
            s = self.settings
            for which in ("x", "y"):
                keys = [f"{which}{k}" for k in ("", "_from", "_to", "_log")]
                if all(getattr(s, k) == s.param[k].default for k in keys):
                    self._axis_defaults(which)
        if self.services.jobs.running("map"):
            return
        if self.result is not None and self._result_for == ctx.selection():
            self.info.object = self._summary   # a later spectrum of the same parameters: the result stands
            return
        s = self.settings
        earlier = " The map shown is of earlier parameters." if self.result is not None else ""
        self.info.object = (
            f"Root {ctx.mode.index} of n = {ctx.mode.n} ({ctx.case}, {ctx.vessel} vessel) over "
            f"{self._labels.get(s.x, s.x)} × {self._labels.get(s.y, s.y)}, every other parameter as in the "
            "sidebar; press Run. Column 0 is followed along the rows, then each row from its first point "
            "(continuation), rows in parallel on the server's workers." + earlier
        )

    # ---- computing -----------------------------------------------------------------------------
    def start(self) -> None:
        ctx = self.ctx
        if ctx is None:
            return
        try:
            xn, xs, xlog = axis_values(self.settings, "x")
            yn, ys, ylog = axis_values(self.settings, "y")
            if xn == yn:
                raise ValueError(f"the two axes must be different quantities (both are {xn})")
            if ctx.case not in CASES:
                raise ValueError("the map follows the paper's configurations (vacuum, outer, both): "
                                 "choose one of them instead of a stack")
        except ValueError as exc:
            self.services.status.set("map", str(exc), "error")
            return
        points = len(xs) * len(ys)
        limit = self.services.limits.map_points_max
        if points > limit:
            self.services.status.set("map", f"a map of {len(xs)} × {len(ys)} = {points} points is above this "
                               f"server's limit of {limit} (the server's --max-map-points option raises it)",
                               "error")
            return
        self.services.status.set("map")
        self.progress.visible, self.progress.value = True, 0
        self.stop.disabled, self.run.disabled = False, True
        self.services.jobs.run("map", self._work, (ctx, xn, tuple(xs), xlog, yn, tuple(ys), ylog))

    def cancel(self) -> None:
        self.services.jobs.cancel("map")
        self.services.status.set("map", "map cancelled", "warning")
        self._done()

    async def _work(self, req) -> None:
        """Column 0, then every row as its own task (BACKGROUND - row: a big map never stalls
        another session's first roots); the progress bar counts rows."""
        ctx, xn, xs, xlog, yn, ys, ylog = req
        params, case, vessel, mode = ctx.params, ctx.case, ctx.vessel, ctx.mode
        jobs, engine, limit = self.services.jobs, self.services.engine, self.services.limits.time_limit_s
        gen = jobs.current("map")
        n, index = mode.n, mode.index
        key = work_key("map-column", params, case, vessel, n, index, xn, xs[0], yn, ys)
        try:
            column = await engine.compute(key, tasks.map_column, params, xn, xs[0], yn, ys, case, vessel, n,
                                          index, limit, priority=BACKGROUND)
        except Exception as exc:  # noqa: BLE001 - e.g. the axes are not independent: said on the page
            jobs.apply("map", gen, self._failed, str(exc) or type(exc).__name__)
            return
        rows: list[list | None] = [None] * len(ys)

        async def row(i: int) -> None:
            start, guesses = column[i]
            k = work_key("map-row", params, case, vessel, n, index, xn, xs[1:], yn, ys[i], guesses)
            try:
                rest = await engine.compute(k, tasks.map_row, params, xn, xs[1:], yn, ys[i], case, vessel, n,
                                            index, guesses, limit, priority=BACKGROUND - 1 - i)
            except Exception as exc:  # noqa: BLE001 - e.g. the time limit: the row says why
                rest = [SweepPoint(float(v), None, False, str(exc) or type(exc).__name__) for v in xs[1:]]
            rows[i] = [start, *rest]

        done = 0
        for task in asyncio.as_completed([row(i) for i in range(len(ys))]):
            await task
            done += 1
            jobs.apply("map", gen, setattr, self.progress, "value", int(100 * done / len(ys)))
        result = assemble(xn, xs, yn, ys, case, vessel, n, index, rows)
        jobs.apply("map", gen, self._apply, result, (xlog, ylog), ctx.selection())

    def _failed(self, message: str) -> None:
        self.services.status.set("map", f"map: {message}", "error")
        self._done()

    def _apply(self, result, logs: tuple[bool, bool], selection: tuple) -> None:
        self.result, self._shown, self._result_for = result, logs, selection
        missing = len(result.errors)
        text = f"{result.shape[0]} × {result.shape[1]} points, root {result.index} of n = {result.n}"
        if missing:
            text += f"; {missing} without a root (grey): {sorted(set(result.errors.values()))[0]}"
        self.info.object = self._summary = text
        self.csv.disabled = self.npz.disabled = False
        self._redraw()
        self._done()

    def _done(self) -> None:
        self.progress.visible = False
        self.stop.disabled, self.run.disabled = True, False

    # ---- drawing -------------------------------------------------------------------------------
    def _redraw(self) -> None:
        """The map as coloured cells (one per grid point, edges halfway between points), with a
        colour bar and hover; a new figure per result (Bokeh cannot switch log/linear axes)."""
        m = self.result
        if m is None:
            return
        q = self.settings.quantity
        label, unit, _ = QUANTITIES[q]
        v = m.values(q)
        xlog, ylog = self._shown
        xe, ye = _edges(m.x, xlog), _edges(m.y, ylog)
        X, Y = np.meshgrid(np.arange(len(m.x)), np.arange(len(m.y)))
        finite = v[np.isfinite(v)]
        log = bool(q in LOG_QUANTITIES and finite.size and finite.min() > 0
                   and finite.max() > 20 * finite.min())
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        if hi <= lo:
            lo, hi = lo - 0.5 * abs(lo or 1), hi + 0.5 * abs(hi or 1)
        mapper = (LogColorMapper if log else LinearColorMapper)(palette=Viridis256, low=lo, high=hi,
                                                                nan_color="#cccccc")
        shown = np.where(np.isfinite(v), v, np.nan)
        xu, yu = unit_of(m.x_name), unit_of(m.y_name)
        source = ColumnDataSource({
            "left": xe[X.ravel()], "right": xe[X.ravel() + 1],
            "bottom": ye[Y.ravel()], "top": ye[Y.ravel() + 1],
            "value": shown.ravel(),
            "xs": [si(x, xu) if xu else f"{x:.5g}" for x in m.x[X.ravel()]],
            "ys": [si(y, yu) if yu else f"{y:.5g}" for y in m.y[Y.ravel()]],
            "vs": [(si(a, unit) if unit else f"{a:.5g}") if np.isfinite(a) else
                   m.errors.get((i, j), "no root") for a, i, j in zip(v.ravel(), Y.ravel(), X.ravel())],
            "kind": ["certified" if c else "not certified" for c in m.certified.ravel()],
        })
        fig = figure(height=420, sizing_mode="stretch_width", x_axis_type="log" if xlog else "linear",
                     y_axis_type="log" if ylog else "linear", tools="pan,wheel_zoom,box_zoom,reset,save",
                     title=f"{label} of root {m.index}, n = {m.n} ({m.case}, {m.vessel} vessel)",
                     x_axis_label=axis_label(m.x_name), y_axis_label=axis_label(m.y_name),
                     x_range=(float(xe[0]), float(xe[-1])), y_range=(float(ye[0]), float(ye[-1])))
        fig.toolbar.logo = None
        if xu:
            fig.xaxis.formatter = si_formatter(xu)
        if yu:
            fig.yaxis.formatter = si_formatter(yu)
        renderer = fig.add_glyph(source, Quad(left="left", right="right", bottom="bottom", top="top",
                                              fill_color={"field": "value", "transform": mapper},
                                              line_color=None))
        fig.add_tools(HoverTool(renderers=[renderer], tooltips=[
            (m.x_name, "@xs"), (m.y_name, "@ys"), (label, "@vs"), ("root", "@kind")]))
        bar = ColorBar(color_mapper=mapper, width=14, title=f"{label}{f' ({unit})' if unit else ''}",
                       title_standoff=8, padding=8)
        if unit:
            bar.formatter = si_formatter(unit)
        fig.add_layout(bar, "right")
        self.plot.object = fig

    # ---- downloads -----------------------------------------------------------------------------
    def _csv(self) -> io.StringIO:
        return io.StringIO(self.result.to_csv() if self.result is not None else "")

    def _npz(self) -> io.BytesIO:
        buf = io.BytesIO()
        if self.result is not None:
            np.savez_compressed(buf, **self.result.arrays())
        buf.seek(0)
        return buf
