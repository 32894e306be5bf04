"""CSS of the explorer for a lecture hall: a clearly visible choice in the button groups, and a page
a phone can use.

Panel renders each widget inside its own shadow DOM: a stylesheet reaches a widget's buttons only
through the widget's ``stylesheets`` (:data:`BUTTON_GROUP_CSS`, via
:func:`app.views.common.button_group_stylesheet`); the template's ``raw_css`` reaches the page
around the widgets (:data:`PAGE_CSS`)."""

from __future__ import annotations

#: the explorer's accent colour (the template's ``accent``)
ACCENT = "#1f77b4"

#: inside a RadioButtonGroup's shadow root: the chosen button filled with the accent, white bold
#: text; the others white with an accent outline (Fast's design styles them nearly alike)
BUTTON_GROUP_CSS = f"""
.bk-btn-group > .bk-btn.bk-active {{
  background-color: {ACCENT} !important;
  border-color: {ACCENT} !important;
  color: #ffffff !important;
  font-weight: 600;
  box-shadow: inset 0 2px 3px rgba(0, 0, 0, 0.25);
}}
.bk-btn-group > .bk-btn:not(.bk-active) {{
  background-color: #ffffff;
  border: 1px solid #a9c6e0;
  color: #1a4f7a;
}}
.bk-btn-group > .bk-btn:not(.bk-active):hover {{
  background-color: #e8f1f9;
}}
"""

#: the page (FastListTemplate's light DOM), for ``raw_css``.  Below 700 px (a phone; it needs the
#: template's ``meta_viewport="width=device-width, initial-scale=1"``, without which a phone lays the
#: page out 980 px wide and this rule never applies) the sidebar floats over the main area, which
#: keeps the whole width, and the title is shortened with an ellipsis.
PAGE_CSS = """
@media screen and (max-width: 700px) {
  #sidebar {
    position: absolute;
    top: 64px;
    left: 0;
    z-index: 10;
    max-width: 92vw;
    background-color: var(--background-color, #ffffff);
    box-shadow: 2px 0 8px rgba(0, 0, 0, 0.3);
  }
  #main {
    padding: 0 4px;
  }
  .title {
    font-size: 1.1em;
    overflow: hidden;
    text-overflow: ellipsis;
  }
}
"""
