"""The views in a browser where only a browser can tell: the page at narrow widths (the field view,
the spectrum's legend, a phone) and the button groups' stylesheet inside their shadow DOM."""

from __future__ import annotations

import os

import pytest

pytest.importorskip("panel")
pytest.importorskip("playwright")

from test_app import CHROMIUM, free_port, serving, shot, wait_field, wait_readout  # noqa: E402

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="Debian chromium not installed")

ACCENT_RGB = "rgb(31, 119, 180)"


def styled_page():
    """A Fast page like the explorer's (raw_css of app.style) with the spectrum 400 px wide and
    two button groups, one with the explorer's stylesheet."""
    import panel as pn

    from app.__main__ import LOCAL_FONTS, offline_design, serve_styles_locally
    from app.style import PAGE_CSS
    from app.views.common import button_group_stylesheet
    from app.views.spectrum import SpectrumView
    from solver.modes import find_modes
    from solver.params import PAPER

    serve_styles_locally(pn.state.curdoc)
    view = SpectrumView(lambda n, i: None)
    spectra = {c: {n: find_modes(PAPER, c, "rigid", n, 3, high_precision=False) for n in range(11)}
               for c in ("both", "vacuum")}
    view.update("both", "rigid", PAPER, spectra, "nondim", (2, 0))
    options = ["vacuum", "outer fluid", "both fluids"]
    styled = pn.widgets.RadioButtonGroup(options=options, value="both fluids", css_classes=["md-case"],
                                         stylesheets=[button_group_stylesheet()])
    plain = pn.widgets.RadioButtonGroup(options=options, value="both fluids", css_classes=["md-plain"])
    return pn.template.FastListTemplate(
        design=offline_design(), font=LOCAL_FONTS, font_url="", title="microdisk explorer: styles",
        sidebar=[styled, plain], main=[pn.Column(view.panel, width=400)], sidebar_width=330,
        accent="#1f77b4", theme_toggle=False, raw_css=[PAGE_CSS],
    )


@pytest.fixture(scope="module")
def styles_url():
    import socket
    import time

    import panel as pn

    port = free_port()
    thread = pn.serve({"styles": styled_page}, port=port, threaded=True, show=False)
    deadline = time.time() + 60   # the thread binds the port some time after pn.serve returns
    while time.time() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            time.sleep(0.1)
    yield f"http://127.0.0.1:{port}/styles"
    thread.stop()


@pytest.fixture(scope="module")
def explorer_url():
    yield from serving()


#: the plot frame's width in px of the figure named ``name``
FRAME_WIDTH_JS = """
(name) => {
  for (const doc of Bokeh.documents) {
    const fig = doc.get_model_by_name(name);
    const view = fig && Bokeh.index.find_one(fig);
    if (view) return view.frame.bbox.width;
  }
  return null;
}
"""


def test_the_chosen_button_of_a_styled_group_is_filled_with_the_accent(styles_url, page):
    page.goto(styles_url)
    active = page.locator(".md-case .bk-btn.bk-active")
    active.wait_for()
    style = active.evaluate("b => { const s = getComputedStyle(b); return [s.backgroundColor, s.color]; }")
    assert style == [ACCENT_RGB, "rgb(255, 255, 255)"]
    other = page.locator(".md-case .bk-btn", has_text="vacuum")
    assert other.evaluate("b => getComputedStyle(b).backgroundColor") != ACCENT_RGB
    plain = page.locator(".md-plain .bk-btn.bk-active")      # without the stylesheet: Fast's own look
    assert plain.evaluate("b => getComputedStyle(b).backgroundColor") != ACCENT_RGB
    shot(page, "styles-button-groups", page.locator("#sidebar"))


def test_the_spectrum_is_readable_400_px_wide(styles_url, page):
    page.goto(styles_url)
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0")
    page.locator(".md-spectrum canvas").first.wait_for()
    page.wait_for_timeout(500)
    width = page.evaluate(FRAME_WIDTH_JS, "md-spectrum-figure")
    assert width is not None and width > 250, width    # the legend right of it left ~190 px
    shot(page, "styles-spectrum-400px", page.locator(".md-spectrum"))


def test_a_phone_gets_the_whole_width_for_the_main_area(styles_url, page):
    page.set_viewport_size({"width": 420, "height": 800})
    page.goto(styles_url)
    page.locator(".md-spectrum canvas").first.wait_for()
    box = page.locator("#main").bounding_box()
    assert box["width"] > 400, box                      # not 420 - 330 px of sidebar
    shot(page, "styles-phone")


def test_the_field_view_fits_an_800_px_window(explorer_url, page):
    page.set_viewport_size({"width": 800, "height": 600})
    page.goto(explorer_url)
    wait_readout(page, 2)
    wait_field(page)
    page.wait_for_timeout(500)
    main = page.locator("#main").bounding_box()
    canvas = page.locator(".md-field canvas").first.bounding_box()
    assert canvas["x"] + canvas["width"] <= main["x"] + main["width"], (canvas, main)
    page.locator(".md-field").scroll_into_view_if_needed()
    shot(page, "field-800x600", page.locator(".md-field"))


#: the labels of every legend entry drawn on the page (a replaced figure's models can stay in the
#: document, without a view)
LEGEND_LABELS_JS = """
() => {
  const out = [];
  for (const doc of Bokeh.documents)
    for (const m of doc._all_models.values())
      if (m.type === 'Legend' && Bokeh.index.find_one(m) != null)
        for (const item of m.items) out.push(item.label.value);
  return out;
}
"""


def test_two_sweep_runs_are_overlaid_with_a_legend_entry_each(explorer_url, page):
    page.goto(explorer_url)
    wait_readout(page, 2)
    page.get_by_text("Sweep", exact=True).click()
    info = page.locator(".md-sweep-info div").first
    info.wait_for()
    assert "fluid gap" in info.inner_text()
    points = page.locator(".md-sweep input").nth(2)       # from, to, points
    for run in (1, 2):
        points.fill(str(3 + run))
        points.press("Enter")
        page.locator(".md-sweep button", has_text="Run sweep").click()
        page.locator(".md-sweep-info div", has_text=f"of {3 + run} points").wait_for(timeout=90_000)
    page.wait_for_timeout(500)
    labels = [lab for lab in page.evaluate(LEGEND_LABELS_JS) if "gap" in lab]
    assert labels == ["n = 2, root 0, gap", "n = 2, root 0, gap (run 2)"], labels
    shot(page, "sweep-two-runs", page.locator(".md-sweep"))
    page.locator(".md-sweep button", has_text="Clear runs").click()
    deadline = page.evaluate("() => Date.now()") + 10_000
    while [lab for lab in page.evaluate(LEGEND_LABELS_JS) if "gap" in lab]:
        assert page.evaluate("() => Date.now()") < deadline, "the runs were not cleared"
        page.wait_for_timeout(200)
