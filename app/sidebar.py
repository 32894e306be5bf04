"""Sidebar widgets bound to :class:`app.state.ExplorerState` (live ``value``; release -> commit)."""

from __future__ import annotations

import panel as pn
from bokeh.models import CustomJSTickFormatter

from solver.params import PRESET_NOTES, PRESETS

from .limits import DEFAULT, Limits
from .state import ExplorerState
from .units import SPEC

_LOG_JS = """
const v = Math.pow(10, tick);
const p = [[1e9, 'G'], [1e6, 'M'], [1e3, 'k'], [1, ''], [1e-3, 'm'], [1e-6, 'µ'], [1e-9, 'n']];
for (const [f, s] of p) { if (v >= f * 0.9995) return (v / f).toPrecision(3) + ' ' + s + UNIT; }
return v.toExponential(2) + ' ' + UNIT;
"""


def _formatter(attr: str) -> CustomJSTickFormatter:
    s = SPEC[attr]
    if s.log:
        return CustomJSTickFormatter(code=_LOG_JS.replace("UNIT", repr(s.unit)))
    digits = 2 if s.step < 1 else 0
    return CustomJSTickFormatter(code=f"return tick.toFixed({digits}) + ' {s.unit}';")


class FastSlider(pn.widgets.FloatSlider):
    """Panel waits 50 ms for further browser changes before it processes one (``_debounce``): a third
    of the spectrum's latency budget.  The explorer drops superseded work itself, so no wait."""

    _debounce = 0


def slider(state: ExplorerState, attr: str) -> pn.widgets.FloatSlider:
    """A slider for ``state.attr``: value changes live, release triggers ``state.commit``."""
    s = SPEC[attr]
    w = FastSlider(
        name=s.label,
        start=s.start,
        end=s.end,
        step=s.step,
        value=getattr(state, attr),
        format=_formatter(attr),
        sizing_mode="stretch_width",
        css_classes=[f"md-slider-{attr}"],
    )
    w.param.watch(lambda e: setattr(state, attr, e.new), "value")
    w.param.watch(lambda e: state.param.trigger("commit"), "value_throttled")
    state.param.watch(lambda e: setattr(w, "value", e.new), attr)
    return w


def _bind(state: ExplorerState, attr: str, widget):
    widget.param.watch(lambda e: setattr(state, attr, e.new), "value")
    state.param.watch(lambda e: setattr(widget, "value", e.new), attr)
    return widget


def build_sidebar(state: ExplorerState, limits: Limits = DEFAULT) -> list:
    """The sidebar's objects (integer ranges bounded by the server's ``limits``)."""
    preset = _bind(
        state,
        "preset",
        pn.widgets.Select(
            name="preset", options=list(PRESETS), value=state.preset, css_classes=["md-preset"]
        ),
    )
    note = pn.pane.HTML(PRESET_NOTES.get(state.preset, ""), styles={"font-size": "0.8em"})
    state.param.watch(lambda e: setattr(note, "object", PRESET_NOTES.get(e.new, "")), "preset")
    case = _bind(
        state,
        "case",
        pn.widgets.RadioButtonGroup(
            name="case",
            options={"vacuum": "vacuum", "outer fluid": "outer", "both fluids": "both"},
            value=state.case,
            css_classes=["md-case"],
        ),
    )
    vessel = _bind(
        state,
        "vessel",
        pn.widgets.RadioButtonGroup(
            name="vessel",
            options={"rigid vessel": "rigid", "elastic vessel": "elastic"},
            value=state.vessel,
            css_classes=["md-vessel"],
        ),
    )
    units = _bind(
        state,
        "units",
        pn.widgets.RadioButtonGroup(
            name="units",
            options={"ω a1²/ν": "nondim", "Hz": "Hz", "rad/s": "rad/s"},
            value=state.units,
            css_classes=["md-units"],
        ),
    )
    nrange = pn.widgets.IntRangeSlider(
        name="range of n", start=0, end=limits.n_max, value=(state.n_min, state.n_max),
        sizing_mode="stretch_width",
    )
    nrange.param.watch(lambda e: state.param.update(n_min=e.new[0], n_max=e.new[1]), "value_throttled")
    state.param.watch(lambda e: setattr(nrange, "value", (state.n_min, state.n_max)), ["n_min", "n_max"])
    n = _bind(state, "n", pn.widgets.IntInput(name="selected n", start=0, end=limits.n_max, value=state.n,
                                              width=100))
    index = _bind(state, "index", pn.widgets.IntInput(name="root index", start=0, end=limits.index_max,
                                                      value=state.index, width=100))
    count = _bind(
        state,
        "count",
        pn.widgets.IntSlider(
            name="roots per n", start=1, end=limits.count_max, value=state.count, sizing_mode="stretch_width"
        ),
    )
    overlay = _bind(
        state, "overlay", pn.widgets.Checkbox(name="overlay the other cases", value=state.overlay)
    )
    linked = _bind(
        state, "eta_linked", pn.widgets.Checkbox(name="same viscosity in both fluids", value=state.eta_linked)
    )
    incompressible = _bind(
        state,
        "incompressible",
        pn.widgets.Checkbox(name="incompressible (c = ∞)", value=state.incompressible),
    )
    s = {a: slider(state, a) for a in SPEC}

    def _enable(*_):
        s["log_eta1"].disabled = state.eta_linked
        s["c1"].disabled = s["c2"].disabled = state.incompressible

    state.param.watch(_enable, ["eta_linked", "incompressible"])
    _enable()
    geometry = pn.Card(
        s["a1_um"], s["ring_um"], s["gap_um"], s["vessel_um"], title="Geometry", sizing_mode="stretch_width"
    )
    solids = pn.Card(
        s["log_E1"],
        s["log_E2"],
        s["rho_s1"],
        s["rho_s2"],
        s["poisson1"],
        s["poisson2"],
        title="Ring and vessel",
        sizing_mode="stretch_width",
    )
    fluids = pn.Card(
        linked,
        s["log_eta2"],
        s["log_eta1"],
        s["rho_f1"],
        s["rho_f2"],
        incompressible,
        s["c1"],
        s["c2"],
        title="Fluids",
        sizing_mode="stretch_width",
    )
    return [
        preset,
        note,
        case,
        vessel,
        pn.pane.HTML("<small>frequency unit</small>"),
        units,
        nrange,
        pn.Row(n, index),
        count,
        overlay,
        geometry,
        solids,
        fluids,
    ]
