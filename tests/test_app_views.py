"""The views' Bokeh models in process (no server, no browser): tap selection, colour keys, legends,
the field's colours and the sweep's overlaid runs."""

from __future__ import annotations

import pytest

pytest.importorskip("panel")

from bokeh.models import ColorBar  # noqa: E402

from solver.modes import find_modes  # noqa: E402
from solver.params import PAPER  # noqa: E402


@pytest.fixture(scope="module")
def spectrum():
    """Both fluids, rigid vessel: 3 roots of each n = 0..7."""
    return {n: find_modes(PAPER, "both", "rigid", n, 3, high_precision=False) for n in range(8)}


def test_a_tap_on_overlapping_markers_selects_the_one_on_top(spectrum):
    from app.views.complex_plane import ComplexPlaneView

    chosen = []
    view = ComplexPlaneView(lambda n, i: chosen.append((n, i)))
    view.update(dict(reversed(spectrum.items())), "nondim", None)   # whatever order the dict has
    ns = list(view.source.data["n"])
    assert ns == sorted(ns)                                          # higher n drawn later: on top
    hit = [ns.index(1), ns.index(7)]       # BokehJS reports hits in no particular order
    view.source.selected.indices = hit
    assert chosen == [(7, 0)]
    view.source.selected.indices = hit[::-1]
    assert chosen == [(7, 0), (7, 0)]


def test_the_complex_plane_has_a_colour_key_for_n(spectrum):
    from app.views.complex_plane import ComplexPlaneView

    view = ComplexPlaneView(lambda n, i: None)
    view.update(spectrum, "nondim", None)
    bar = view.fig.select_one(ColorBar)
    assert bar is not None and bar.title == "n" and bar.color_mapper is view.mapper
    assert bar.ticker.min_interval == 1
    assert (view.mapper.low, view.mapper.high) == (0, 7)


def test_the_spectrum_legend_is_below_the_plot(spectrum):
    from app.views.spectrum import SpectrumView

    view = SpectrumView(lambda n, i: None)
    view.update("both", "rigid", PAPER, {"both": spectrum}, "nondim", (2, 0))
    legend = view.fig.legend[0]
    assert legend in view.fig.below and legend not in view.fig.right + view.fig.center
    assert legend.orientation == "horizontal" and legend.ncols == 2 and legend.click_policy == "hide"
