"""The sidebar's layer editor: the thickness and material of each layer of the chosen stack.

Shown while a stack (a preset or an uploaded one) is chosen.  A change, on release, writes the
edited stack into ``state.stack`` as compact JSON (so the URL carries it); a thickness change
moves every layer outside it, so the other thicknesses are kept.  An impossible value is named in
the note and changes nothing."""

from __future__ import annotations

import math
from dataclasses import replace

import panel as pn

from solver.params import ParameterError
from solver.stack import Stack

from .configs import compact, configuration
from .state import ExplorerState
from .units import log_formatter

#: (key, label, unit, log10 axis, start, end, step) of the editable properties, SI values
PROPERTIES = {
    "solid": (("E", "Young's modulus E", "Pa", True, 3.0, 12.0, 0.05),
              ("rho", "density ρ", "kg/m³", False, 1.0, 25000.0, 10.0),
              ("poisson", "Poisson ratio", "", False, -0.9, 0.49, 0.01)),
    "fluid": (("eta", "viscosity η", "Pa s", True, -6.0, 1.0, 0.05),
              ("rho", "density ρ", "kg/m³", False, 1.0, 25000.0, 10.0),
              ("c", "speed of sound c", "m/s", False, 100.0, 10000.0, 10.0)),
}
THICKNESS = (-8.0, math.log10(50e-6), 0.01)   # log10 m: 10 nm .. 50 µm


def current_stack(state: ExplorerState) -> Stack | None:
    """The stack the explorer shows, or None (a paper case, or parameters that are impossible)."""
    if not state.stack:
        return None
    try:
        return configuration(state.parameters(), state.stack, state.vessel)[0]
    except (ParameterError, ValueError):
        return None


def edited(stack: Stack, i: int, key: str, value: float) -> Stack:
    """``stack`` with layer i's ``key`` set to ``value`` (SI; 'thickness' in m moves the layers
    outside it); raises :class:`solver.stack.StackError` for an impossible result."""
    if key != "thickness":
        return stack.replace_layer(i, **{key: value}).replace(name=_edited_name(stack))
    inner, outer = stack.radii(i)
    shift = inner + value - outer
    layers = [layer if j < i else replace(layer, outer_radius=layer.outer_radius + shift)
              for j, layer in enumerate(stack.layers)]
    return stack.replace(layers=tuple(layers), name=_edited_name(stack))


def _edited_name(stack: Stack) -> str:
    return stack.name if stack.name.endswith("(edited)") else f"{stack.name} (edited)"


def build_layer_editor(state: ExplorerState) -> pn.Card:
    layer = pn.widgets.Select(name="layer", options={}, sizing_mode="stretch_width", css_classes=["md-layer"])
    thickness = pn.widgets.FloatSlider(name="thickness", start=THICKNESS[0], end=THICKNESS[1],
                                       step=THICKNESS[2], format=log_formatter("m"),
                                       sizing_mode="stretch_width", css_classes=["md-layer-thickness"])

    def caption(label: str, unit: str, log: bool) -> str:
        return label if log or not unit else f"{label} ({unit})"

    # one slider per property ("rho" is shared by both media); log10 sliders show the SI value
    props = {key: pn.widgets.FloatSlider(name=caption(label, unit, log), start=start, end=end, step=step,
                                         sizing_mode="stretch_width", css_classes=[f"md-layer-{key}"],
                                         **({"format": log_formatter(unit)} if log else {}))
             for medium in PROPERTIES.values() for key, label, unit, log, start, end, step in medium}
    note = pn.pane.HTML("", styles={"font-size": "0.8em"})
    card = pn.Card(layer, thickness, *props.values(), note, title="Layers of the stack",
                   sizing_mode="stretch_width", visible=False, css_classes=["md-layers"])
    busy = [False]   # set while the widgets follow the state (their events are not edits)

    def spec(medium: str, key: str):
        return next(p for p in PROPERTIES[medium] if p[0] == key)

    def show(*_) -> None:
        stack = current_stack(state)
        card.visible = stack is not None
        if stack is None:
            return
        busy[0] = True
        try:
            options = {f"{i}: {lab} ({lay.medium})": i
                       for i, (lab, lay) in enumerate(zip(stack.labels(), stack.layers))}
            layer.options = options
            if layer.value not in options.values():
                layer.value = 0
            i = layer.value
            lay = stack.layers[i]
            inner, outer = stack.radii(i)
            thickness.value = min(max(math.log10(outer - inner), THICKNESS[0]), THICKNESS[1])
            keys = [p[0] for p in PROPERTIES[lay.medium]]
            for key, w in props.items():
                w.visible = key in keys
                if w.visible:
                    _, _, _, log, start, end, _ = spec(lay.medium, key)
                    v = getattr(lay, key)
                    v = math.log10(v) if log else (end if math.isinf(v) else v)
                    w.value = min(max(v, start), end)
        finally:
            busy[0] = False

    def edit(key: str, value: float) -> None:
        if busy[0]:
            return
        stack = current_stack(state)
        if stack is None:
            return
        if key == "thickness":
            si = 10.0**value
        else:
            _, _, _, log, _, _, _ = spec(stack.layers[layer.value].medium, key)
            si = 10.0**value if log else value
        try:
            new = edited(stack, layer.value, key, si)
        except ParameterError as exc:
            note.object = f"<span style='color:#b00'>{exc}</span>"
            return
        note.object = "Edited: the paper's sliders no longer act on this stack."
        state.stack = compact(new)

    thickness.param.watch(lambda e: edit("thickness", e.new), "value_throttled")
    for key, w in props.items():
        w.param.watch(lambda e, key=key: edit(key, e.new), "value_throttled")
    layer.param.watch(lambda e: None if busy[0] else show(), "value")
    state.param.watch(show, ["stack", "a1_um", "ring_um", "gap_um", "vessel_um", "log_E1", "log_E2"])
    show()
    return card
