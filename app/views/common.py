"""Shared helpers of the views: rows of mode data for Bokeh sources."""

from __future__ import annotations

import math

import numpy as np
import panel as pn
from bokeh.core.properties import value
from bokeh.models import BasicTickFormatter, Legend, LegendItem, LogTickFormatter
from bokeh.palettes import RdBu11, Viridis256

from solver.fields import QUANTITIES
from solver.modes import Mode

from ..style import BUTTON_GROUP_CSS
from ..units import FREQUENCY_UNITS, complex_in, magnitude, si, si_formatter


class LiveHTML(pn.pane.HTML):
    """An HTML pane for text that changes often (readout, status, captions): an update sends only
    the new text.  Panel's own update re-sends the pane's stylesheets as new models, and every new
    model makes Bokeh walk the session's whole model graph (about 400 models) once more."""

    def _update(self, ref, model) -> None:
        model.update(text=self._get_properties(model.document)["text"])


#: signed fields get a diverging colour map: all but the magnitudes (the solver's nonlinear ones)
SIGNED = {name for name, q in QUANTITIES.items() if q.signed}
#: colour-bar labels of any magnitude in a few characters ('0', '0.25', '120', '4.0e-6')
COMPACT_JS = """
const a = Math.abs(tick);
if (a === 0) return '0';
return a >= 1e-2 && a < 1e4 ? String(+tick.toPrecision(3)) : tick.toExponential(1);
"""


def color_range(mapper, quantity: str, high: float) -> None:
    """A field's colour map on ``mapper``: diverging over [-high, high] for a signed quantity,
    Viridis over [0, high] for a magnitude (the field view, the finite-element pair)."""
    high = float(high) or 1.0
    if quantity in SIGNED:
        mapper.palette, mapper.low, mapper.high = RdBu11[::-1], -high, high
    else:
        mapper.palette, mapper.low, mapper.high = Viridis256, 0.0, high


def image_data(x: np.ndarray, y: np.ndarray, values: np.ndarray) -> dict:
    """The source data of a Bokeh ``Image`` drawing ``values[i, j]`` at (x[j], y[i]) (x, y in m; the
    plot in µm, float32: half the bytes of float64)."""
    x, y = np.asarray(x) * 1e6, np.asarray(y) * 1e6
    return {"image": [np.asarray(values, np.float32)], "x": [x[0]], "y": [y[0]], "dw": [x[-1] - x[0]],
            "dh": [y[-1] - y[0]]}


def button_group_stylesheet() -> str:
    """The stylesheet for a RadioButtonGroup's ``stylesheets`` (e.g. the sidebar's case, vessel and
    units groups): the chosen button filled with the accent colour, white text.  Panel applies a
    widget's stylesheets inside its shadow DOM, where the template's CSS does not reach."""
    return BUTTON_GROUP_CSS


def add_glyph(fig, glyph, source, legend: str | None = None, selectable: bool = False):
    """Draw ``glyph`` (a Bokeh glyph model) from ``source`` on ``fig``; return the renderer.

    ``figure.line`` and ``figure.scatter`` build three glyph models per renderer (the glyph, its
    non-selection and its muted copy); here BokehJS derives those from "auto", so a new page builds
    fewer models.  ``selectable``: a tap selection does not dim the other points.  ``legend``: the
    label of an entry of the figure's legend (created on first use by :func:`new_legend`; renderers
    with the same label share one entry)."""
    renderer = fig.add_glyph(source, glyph, nonselection_glyph=glyph if selectable else "auto")
    if legend is not None:
        if not fig.legend:
            fig.add_layout(new_legend(), "below")
        box = fig.legend[0]
        item = next((i for i in box.items if i.label == value(legend)), None)
        if item is None:
            box.items.append(LegendItem(label=value(legend), renderers=[renderer]))
        else:
            item.renderers.append(renderer)
    return renderer


def new_legend(columns: int = 2) -> Legend:
    """A legend for below the plot, where it covers no data: entries in ``columns`` columns (a
    row of 2 entries fits a 400 px wide figure; BokehJS does not wrap a horizontal legend to the
    width), small text, a click on an entry hides its glyphs."""
    return Legend(orientation="horizontal", ncols=columns, click_policy="hide", label_text_font_size="9pt",
                  label_height=14, glyph_height=14, padding=4, spacing=8, margin=4, border_line_alpha=0)


#: axis titles: the unit is in the tick labels for the dimensional choices
AXIS_LABELS = {"nondim": "|ω| a1²/ν", "Hz": "frequency |ω|/2π", "rad/s": "angular frequency |ω|"}
TICK_UNITS = {"Hz": "Hz", "rad/s": "rad/s"}

TOOLTIPS = [
    ("n, index", "@n, @index"),
    ("ω", "@omega"),
    ("ω a1²/ν", "@Omega_nd"),
    ("|ω| a1²/ν", "@abs_nd{0.00000}"),
    ("frequency", "@freq"),
    ("decay time", "@decay"),
    ("damping ratio", "@damping{0.0000}"),
    ("kind", "@kind"),
]


def mode_row(mode: Mode, units: str) -> dict:
    """One source row for ``mode`` (display strings for the hover tool)."""
    z = complex_in(mode, units)
    return {
        "n": mode.n,
        "index": mode.index,
        "y": magnitude(mode, units),
        "re": z.real,
        "im": z.imag,
        "omega": f"{mode.omega.real:.5g} + {mode.omega.imag:.5g}j rad/s",
        "Omega_nd": f"{mode.Omega.real:.5g} + {mode.Omega.imag:.5g}j",
        "abs_nd": mode.abs_nd,
        "freq": si(mode.frequency_hz, "Hz") if mode.kind != "overdamped" else "0 (overdamped)",
        "decay": si(mode.decay_time, "s") if math.isfinite(mode.decay_time) else "∞ (undamped)",
        "damping": mode.damping_ratio,
        "kind": mode.kind,
    }


def empty_rows() -> dict:
    return {
        k: []
        for k in (
            "n",
            "index",
            "y",
            "re",
            "im",
            "omega",
            "Omega_nd",
            "abs_nd",
            "freq",
            "decay",
            "damping",
            "kind",
        )
    }


def rows(modes: list[Mode], units: str) -> dict:
    out = empty_rows()
    for m in modes:
        for k, v in mode_row(m, units).items():
            out[k].append(v)
    return out


def axis_label(units: str) -> str:
    return AXIS_LABELS.get(units, FREQUENCY_UNITS[units])


def tick_formatter(units: str, log: bool):
    """The tick formatter of a frequency axis in ``units`` (SI prefixes for Hz and rad/s)."""
    if units in TICK_UNITS:
        return si_formatter(TICK_UNITS[units])
    return LogTickFormatter() if log else BasicTickFormatter()


class FrequencyAxis:
    """Keeps one axis' title and tick formatter in step with the frequency unit (new models only
    when the unit changes)."""

    def __init__(self, axis, log: bool, label=axis_label) -> None:
        self.axis, self.log, self.label, self.units = axis, log, label, None

    def set(self, units: str) -> None:
        if units != self.units:
            self.units = units
            self.axis.axis_label = self.label(units)
            self.axis.formatter = tick_formatter(units, self.log)
