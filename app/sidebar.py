"""Sidebar widgets bound to :class:`app.state.ExplorerState` (live ``value``; release -> commit)."""

from __future__ import annotations

import panel as pn
import param
from bokeh.models import CustomJSTickFormatter, Tooltip
from bokeh.models.dom import HTML

from solver.params import PRESET_NOTES
from solver.stack import StackError

from .configs import CASE_LABELS, STACKS, compact, is_json, label, parse
from .layer_editor import build_layer_editor
from .limits import DEFAULT, Limits
from .state import ExplorerState
from .units import SPEC, log_formatter
from .views.common import LiveHTML, button_group_stylesheet
from .widgets import checkbox

#: what each stack is made of, and which sliders act on it
STACK_NOTES = {
    "coated-ring": "Inner fluid, the ring, a 50 nm gold film (79 GPa, 19.3 g/cm³) on its outer face, "
                   "the outer fluid, a rigid wall at a3. Sliders: a1, ring, gap, ring material, fluids.",
    "two-layer-vessel": "Inner fluid, ring, outer fluid, a 0.5 µm liner of the ring's material, then the "
                        "elastic vessel (free outside). Sliders: every one (the liner follows the ring's).",
    "drop": "A drop of the inner fluid held by the ring, nothing outside (a free surface, no surface "
            "tension). Sliders: a1, ring, ring material, inner fluid.",
}



def _formatter(attr: str) -> CustomJSTickFormatter:
    s = SPEC[attr]
    if s.log:
        return log_formatter(s.unit)
    digits = 2 if s.step < 1 else 0
    return CustomJSTickFormatter(code=f"return tick.toFixed({digits}) + ' {s.unit}';")


class FastSlider(pn.widgets.FloatSlider):
    """Panel waits 50 ms for further browser changes before it processes one (``_debounce``): a third
    of the spectrum's latency budget.  The explorer drops superseded work itself, so no wait."""

    _debounce = 0


def slider(state: ExplorerState, attr: str) -> pn.widgets.FloatSlider:
    """The slider of ``state.attr`` (made from the parameter: its value follows live, both ways);
    the release triggers ``state.commit``."""
    s = SPEC[attr]
    w = FastSlider.from_param(state.param[attr], name=s.label, step=s.step, format=_formatter(attr),
                              sizing_mode="stretch_width", css_classes=[f"md-slider-{attr}"])
    w.param.watch(lambda e: state.param.trigger("commit"), "value_throttled")
    return w


_SLIDERS = (pn.widgets.FloatSlider, pn.widgets.IntSlider, pn.widgets.RangeSlider)


def settle_sliders(objects: list) -> None:
    """Each slider among ``objects`` (and their children) released where it stands
    (``value_throttled = value``), as on a page built with its value: after the state moved them
    before the page was opened (``Explorer.adopt``).  Else a release on the old value would be no
    change, and commit nothing."""
    for obj in objects:
        if isinstance(obj, _SLIDERS) and obj.value_throttled != obj.value:
            with param.edit_constant(obj):
                obj.value_throttled = obj.value
            released = obj._process_param_change({"value": obj.value})["value"]   # the model's form
            for model, _ in obj._models.values():   # the browser's (read-only) property: as it sets it
                model.set_from_json("value_throttled", released)
        settle_sliders(getattr(obj, "objects", []))


def choice(state: ExplorerState, attr: str, options: dict[str, str], description: str):
    """A button group made from ``state.attr`` (``options``: label -> value), the chosen button
    filled (:func:`app.views.common.button_group_stylesheet`), CSS class ``md-<attr>``."""
    return pn.widgets.RadioButtonGroup.from_param(
        state.param[attr], name=attr, options=options, css_classes=[f"md-{attr}"],
        stylesheets=[button_group_stylesheet()], description=description)


def symbols(*attrs: str) -> pn.widgets.TooltipIcon:
    """One '?' per card: what each of its sliders' symbols means, in plain words (one icon, not one
    per slider: every Bokeh model costs page-creation time for every student)."""
    parts = [SPEC[a].help.split(":", 1) for a in attrs]
    text = "<br>".join(f"<b>{symbol}</b>:{words}" for symbol, words in parts)
    return pn.widgets.TooltipIcon(value=Tooltip(content=HTML(text), position="right"), margin=(0, 10),
                                  css_classes=["md-symbols"])


def _lazy_layer_editor(state: ExplorerState) -> pn.Column:
    """The layer editor, built when a stack is first chosen (most pages never need its widgets:
    22 Bokeh models and ~70 ms of page creation)."""
    slot = pn.Column(pn.pane.HTML("", visible=False), sizing_mode="stretch_width")

    def build(*_) -> None:
        if state.stack and len(slot.objects) == 1:
            slot.append(build_layer_editor(state))

    state.param.watch(build, "stack")
    build()
    return slot


def build_sidebar(state: ExplorerState, limits: Limits = DEFAULT) -> list:
    """The sidebar's objects (integer ranges bounded by the server's ``limits``)."""
    preset = pn.widgets.Select.from_param(state.param.preset, name="preset", css_classes=["md-preset"])
    note = LiveHTML(PRESET_NOTES.get(state.preset, ""), styles={"font-size": "0.8em"})
    state.param.watch(lambda e: setattr(note, "object", PRESET_NOTES.get(e.new, "")), "preset")
    case = choice(state, "case", {"vacuum": "vacuum", "outer fluid": "outer", "both fluids": "both"},
                  "Where the fluid is: none (vacuum), only outside the ring (nothing inside), or inside "
                  "and outside.")
    vessel = choice(state, "vessel", {"rigid vessel": "rigid", "elastic vessel": "elastic"},
                    "The wall around the outer fluid: rigid (it cannot move) or elastic (a ring of "
                    "thickness a4 − a3, modulus E2).")
    choices = {"the paper's case (above)": "", **{CASE_LABELS[s]: s for s in STACKS}}

    def _options() -> dict[str, str]:
        extra = {f"uploaded: {label(state.stack)}": state.stack} if is_json(state.stack) else {}
        return {**choices, **extra}

    stacks = pn.widgets.Select(name="or a stack of layers", options=_options(), value=state.stack,
                               css_classes=["md-stack"])
    stacks.param.watch(lambda e: setattr(state, "stack", e.new), "value")
    upload = pn.widgets.FileInput(accept=".json", multiple=False, css_classes=["md-stack-upload"],
                                  sizing_mode="stretch_width")
    stack_note = LiveHTML("", styles={"font-size": "0.8em"})

    def _uploaded(event) -> None:
        try:
            text = event.new.decode("utf-8") if isinstance(event.new, bytes) else str(event.new)
            state.stack = compact(parse(text))
        except (StackError, UnicodeDecodeError) as exc:
            stack_note.object = f"<span style='color:#b00'>upload: {exc}</span>"

    upload.param.watch(_uploaded, "value")

    def _stack_note(*_):
        stacks.options = _options()
        stacks.value = state.stack
        if is_json(state.stack):
            s = parse(state.stack)
            stack_note.object = (f"{label(state.stack)}: Ω = ω L²/ν with L = "
                                 f"{s.length * 1e6:.4g} µm, ν = {s.nu:.4g} m²/s ({s.nu_source()}); "
                                 "the sliders do not act on it.")
        else:
            stack_note.object = STACK_NOTES.get(state.stack, "")
        vessel.disabled = bool(state.stack)

    state.param.watch(_stack_note, "stack")
    _stack_note()
    units = choice(state, "units", {"ω a1²/ν": "nondim", "Hz": "Hz", "rad/s": "rad/s"},
                   "Ω = ω a1²/ν: the frequency made dimensionless with the time a viscous wave needs to "
                   "cross the hole (ν = η/ρ, the kinematic viscosity; the paper's Table 2 unit); or "
                   "|ω|/2π in Hz, or |ω| in rad/s.")
    nrange = pn.widgets.IntRangeSlider(
        name="range of n", start=0, end=limits.n_max, value=(state.n_min, state.n_max),
        sizing_mode="stretch_width",
    )
    nrange.param.watch(lambda e: state.param.update(n_min=e.new[0], n_max=e.new[1]), "value_throttled")
    state.param.watch(lambda *e: setattr(nrange, "value", (state.n_min, state.n_max)), ["n_min", "n_max"])
    n = pn.widgets.IntInput.from_param(
        state.param.n, name="selected n", width=100,
        description="n: the number of waves around the ring (n = 0 breathes, n = 1 moves sideways, "
                    "n = 2 turns the circle into an ellipse, ...).")
    index = pn.widgets.IntInput.from_param(
        state.param.index, name="root index", width=100,
        description="Which root of this n: 0 is the lowest |ω|, 1 the next, ...")
    count = pn.widgets.IntSlider.from_param(state.param.count, name="roots per n",
                                            sizing_mode="stretch_width")
    overlay = checkbox(state, "overlay", "overlay the other cases", css_classes=["md-overlay"])
    linked = checkbox(state, "eta_linked", "same viscosity in both fluids", css_classes=["md-eta-linked"])
    incompressible = checkbox(state, "incompressible", "incompressible (c = ∞)",
                              css_classes=["md-incompressible"])
    s = {a: slider(state, a) for a in SPEC}

    def _enable(*_):
        s["log_eta1"].disabled = state.eta_linked
        s["c1"].disabled = s["c2"].disabled = state.incompressible

    state.param.watch(_enable, ["eta_linked", "incompressible"])
    _enable()
    geometry = pn.Card(
        symbols("a1_um", "ring_um", "gap_um", "vessel_um"),
        s["a1_um"], s["ring_um"], s["gap_um"], s["vessel_um"], title="Geometry", sizing_mode="stretch_width"
    )
    solids = pn.Card(
        symbols("log_E1", "log_E2", "rho_s1", "rho_s2", "poisson1", "poisson2"),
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
        symbols("log_eta1", "log_eta2", "rho_f1", "rho_f2", "c1", "c2"),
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
        stacks,
        pn.pane.HTML("<small>or upload one (JSON)</small>", margin=(0, 10)),
        upload,
        stack_note,
        pn.pane.HTML("<small>frequency unit</small>"),
        units,
        nrange,
        pn.Row(n, index),
        count,
        overlay,
        _lazy_layer_editor(state),
        geometry,
        solids,
        fluids,
    ]
