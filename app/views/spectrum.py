"""Spectrum (paper Fig. 2): |omega| of the roots per n; the other cases optionally overlaid."""

from __future__ import annotations

import math
from collections.abc import Callable

import panel as pn
from bokeh.models import ColumnDataSource, HoverTool, Line, Scatter, TapTool, Title
from bokeh.plotting import figure

from solver.modes import ModeSet
from solver.params import PRESETS
from solver.reference import TABLE2

from ..configs import label as config_label
from ..units import per_radian
from .common import TOOLTIPS, FrequencyAxis, LiveHTML, add_glyph, axis_label, empty_rows, rows

CASE_COLORS = {"vacuum": "#7f7f7f", "outer": "#2ca02c", "both": "#1f77b4"}


def same_parameters(a, b) -> bool:
    """Equal up to the rounding of the sidebar's thickness representation."""
    da, db = a.as_dict(), b.as_dict()
    return all(math.isclose(da[k], db[k], rel_tol=1e-9) for k in da)


class SpectrumView:
    """Bokeh figure: lowest root per n (line + large markers), higher roots small; tap selects."""

    def __init__(self, on_select: Callable[[int, int], None]) -> None:
        self.on_select = on_select
        self.fig = figure(
            height=370,  # 330 for the plot, 40 for the legend below it
            sizing_mode="stretch_width",
            y_axis_type="log",
            tools="pan,wheel_zoom,box_zoom,reset,save,tap",
            x_axis_label="n",
            y_axis_label=axis_label("nondim"),
            title=Title(text="Spectrum: roots per n"),
            name="md-spectrum-figure",  # found by name in the browser tests
        )
        self.fig.toolbar.logo = None
        self.overlays = {c: ColumnDataSource(empty_rows()) for c in CASE_COLORS}
        for case, src in self.overlays.items():
            add_glyph(self.fig, Line(x="n", y="y", line_color=CASE_COLORS[case], line_dash="dashed",
                                     line_alpha=0.7), src, legend=f"{config_label(case)} (lowest)")
        self.lowest = ColumnDataSource(empty_rows(), name="md-lowest")  # name: benchmarks/bench_app.py
        self.higher = ColumnDataSource(empty_rows(), name="md-higher")
        self.table2 = ColumnDataSource({"n": [], "y": []})
        self.selected = ColumnDataSource({"n": [], "y": []})
        blue, orange = "#1f77b4", "#ff7f0e"
        self.line = add_glyph(self.fig, Line(x="n", y="y", line_width=2, line_color=blue), self.lowest,
                              legend="lowest root")
        r1 = add_glyph(self.fig, Scatter(x="n", y="y", size=11, fill_color=blue, line_color=blue),
                       self.lowest, legend="lowest root", selectable=True)
        r2 = add_glyph(self.fig, Scatter(x="n", y="y", size=7, fill_color=orange, line_color=orange,
                                         fill_alpha=0.8, line_alpha=0.8),
                       self.higher, legend="higher roots", selectable=True)
        add_glyph(self.fig, Scatter(x="n", y="y", marker="x", size=12, line_width=2, line_color="black"),
                  self.table2, legend="paper Table 2")
        add_glyph(self.fig, Scatter(x="n", y="y", size=20, fill_alpha=0, line_color="red", line_width=3),
                  self.selected, legend="selected")
        self.fig.add_tools(HoverTool(renderers=[r1, r2], tooltips=TOOLTIPS))
        self.fig.select_one(TapTool).renderers = [r1, r2]
        self.items = {item.label["value"]: item for item in self.fig.legend[0].items}
        self.y_axis = FrequencyAxis(self.fig.yaxis[0], log=True)
        self.y_axis.set("nondim")
        for src in (self.lowest, self.higher):
            src.selected.on_change("indices", self._tapped(src))
        self.caption = LiveHTML("", styles={"font-size": "0.85em"}, css_classes=["md-spectrum-caption"])
        self.panel = pn.Column(
            pn.pane.Bokeh(self.fig, sizing_mode="stretch_width"),
            self.caption,
            sizing_mode="stretch_width",
            css_classes=["md-spectrum"],
        )

    def _tapped(self, src: ColumnDataSource):
        def cb(attr, old, new):
            if new:
                i = new[0]
                src.selected.indices = []
                self.on_select(int(src.data["n"][i]), int(src.data["index"][i]))

        return cb

    def update(
        self,
        case: str,
        vessel: str,
        params,
        spectra: dict[str, dict[int, ModeSet]],
        units: str,
        selected: tuple[int, int] | None,
    ) -> None:
        """Redraw from ModeSets per case (``spectra[case][n]``)."""
        main = spectra.get(case, {})
        lowest = [ms.modes[0] for ms in main.values() if ms.modes]
        higher = [m for ms in main.values() for m in ms.modes[1:]]
        self.lowest.data = rows(lowest, units)
        self.higher.data = rows(higher, units)
        for c, src in self.overlays.items():
            other = spectra.get(c) if c != case else None
            src.data = (
                rows([ms.modes[0] for ms in other.values() if ms.modes], units) if other else empty_rows()
            )
        self.y_axis.set(units)
        paper_case = case in CASE_COLORS
        self.fig.title.text = f"Spectrum: {config_label(case)}" + (f", {vessel} vessel" if paper_case else "")
        self.line.glyph.line_color = CASE_COLORS.get(case, "#9467bd")
        notes = []
        if lowest and all(m.kind == "overdamped" for m in lowest):
            notes.append(
                "All lowest roots are <b>overdamped</b> (purely imaginary ω: the motion decays "
                "without oscillating), as in the paper: the plot shows |ω|."
            )
        show_table = paper_case and vessel == "rigid" and same_parameters(params, PRESETS["paper"])
        ref = TABLE2.get(case, {}) if show_table else {}
        scale = per_radian(units, params.time_scale)
        tn = [n for n in sorted(ref) if n in main]
        self.table2.data = {"n": tn, "y": [ref[n] * scale for n in tn]}
        if tn:
            notes.append(
                "× = the paper's Table 2 (printed to 3 decimals). Entry both/n=3 is printed 0.238, "
                "a misprint of 0.2354."
                if case == "both"
                else "× = the paper's Table 2."
            )
        if selected is not None and selected[0] in main and len(main[selected[0]].modes) > selected[1]:
            m = main[selected[0]].modes[selected[1]]
            self.selected.data = {"n": [m.n], "y": [rows([m], units)["y"][0]]}
        else:
            self.selected.data = {"n": [], "y": []}
        self.caption.object = " ".join(notes)
        # legend entries only for what is drawn (no overlay entries without an overlay, etc.)
        shown = {
            "lowest root": bool(lowest),
            "higher roots": bool(higher),
            "paper Table 2": bool(tn),
            "selected": bool(self.selected.data["n"]),
            **{f"{config_label(c)} (lowest)": bool(len(src.data["n"])) for c, src in self.overlays.items()},
        }
        for label, item in self.items.items():
            visible = shown.get(label, True)
            if item.visible != visible:
                item.visible = visible
