"""Widgets bound to a boolean parameter, with a label that can be clicked.

Bokeh's single ``Checkbox`` draws its label as a ``div`` beside the box, so a click on the words
does nothing (a lecturer found it); its ``CheckboxGroup`` wraps each box in a ``<label>``.  A
one-option group therefore serves as the checkbox."""

from __future__ import annotations

import panel as pn
import param


def checkbox(owner: param.Parameterized, attr: str, label: str, **kwargs) -> pn.widgets.CheckBoxGroup:
    """A checkbox for the boolean parameter ``owner.attr`` (both ways), its label clickable."""
    w = pn.widgets.CheckBoxGroup(options=[label], value=[label] if getattr(owner, attr) else [],
                                 inline=True, **kwargs)
    w.param.watch(lambda e: setattr(owner, attr, bool(e.new)), "value")
    owner.param.watch(lambda e: setattr(w, "value", [label] if e.new else []), attr)
    return w
