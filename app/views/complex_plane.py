"""Roots in the complex omega plane (Re: oscillation, Im: decay rate); tap selects a root.

Markers of several n can lie on top of each other (e.g. the overdamped roots on the imaginary axis):
they are drawn in order of (n, index), so the last one drawn (the highest n) is on top, and a tap that
hits several selects the one on top."""

from __future__ import annotations

from collections.abc import Callable

import panel as pn
from bokeh.models import (
    BasicTicker,
    ColorBar,
    ColumnDataSource,
    HoverTool,
    LinearColorMapper,
    Scatter,
    TapTool,
    Title,
)
from bokeh.palettes import Turbo256
from bokeh.plotting import figure

from solver.modes import ModeSet

from .common import TOOLTIPS, FrequencyAxis, add_glyph, empty_rows, rows

LABELS = {
    "nondim": ("Re ω a1²/ν", "Im ω a1²/ν"),
    "Hz": ("Re ω/2π", "Im ω/2π"),  # the unit (with SI prefix) is in the tick labels
    "rad/s": ("Re ω", "Im ω"),
}


#: px: the figure's height (330 for the plot, 40 for the colour key below it)
HEIGHT = 370


class ComplexPlaneView:
    def __init__(self, on_select: Callable[[int, int], None]) -> None:
        self.on_select = on_select
        self.fig = figure(
            name="md-complex-plane-figure",  # found by name in the browser's paint timings
            height=HEIGHT,
            sizing_mode="stretch_width",
            tools="pan,wheel_zoom,box_zoom,reset,save,tap",
            title=Title(text="Roots in the complex ω plane (Im ω > 0 decays)"),
        )
        self.fig.toolbar.logo = None
        self.source = ColumnDataSource(empty_rows())
        self.mapper = LinearColorMapper(palette=Turbo256, low=0, high=10)
        r = add_glyph(self.fig, Scatter(x="re", y="im", size=10, line_color="black",
                                        fill_color={"field": "n", "transform": self.mapper}),
                      self.source, selectable=True)
        # the colour key of n, below the plot: beside it, it took a third of a narrow figure's width
        key = ColorBar(color_mapper=self.mapper, title="n", orientation="horizontal", height=10, padding=4,
                       title_standoff=2, ticker=BasicTicker(min_interval=1))
        self.fig.add_layout(key, "below")
        self.selected = ColumnDataSource({"re": [], "im": []})
        add_glyph(self.fig, Scatter(x="re", y="im", size=20, fill_alpha=0, line_color="red", line_width=3),
                  self.selected)
        self.fig.add_tools(HoverTool(renderers=[r], tooltips=TOOLTIPS))
        self.fig.select_one(TapTool).renderers = [r]
        self.source.selected.on_change("indices", self._tapped)
        self.axes = (
            FrequencyAxis(self.fig.xaxis[0], log=False, label=lambda u: LABELS[u][0]),
            FrequencyAxis(self.fig.yaxis[0], log=False, label=lambda u: LABELS[u][1]),
        )
        for ax in self.axes:
            ax.set("nondim")
        self.panel = pn.pane.Bokeh(self.fig, sizing_mode="stretch_width", css_classes=["md-complex-plane"])

    def _tapped(self, attr, old, new) -> None:
        """A tap on overlapping markers gives all their indices: the largest is the marker on top."""
        if new:
            i = max(new)
            self.source.selected.indices = []
            self.on_select(int(self.source.data["n"][i]), int(self.source.data["index"][i]))

    def update(self, main: dict[int, ModeSet], units: str, selected: tuple[int, int] | None) -> None:
        modes = sorted((m for ms in main.values() for m in ms.modes), key=lambda m: (m.n, m.index))
        data = rows(modes, units)
        self.source.data = data
        if main:
            self.mapper.low, self.mapper.high = min(main), max(max(main), min(main) + 1)
        for ax in self.axes:
            ax.set(units)
        sel = [i for i, m in enumerate(modes) if selected and (m.n, m.index) == selected]
        self.selected.data = (
            {"re": [data["re"][sel[0]]], "im": [data["im"][sel[0]]]} if sel else {"re": [], "im": []}
        )
