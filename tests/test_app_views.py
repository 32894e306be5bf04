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


def sweep_view():
    """A sweep view without an explorer: the services it reads before a run (its settings are the
    state's)."""
    from types import SimpleNamespace

    from app.state import ExplorerState
    from app.views.context import Services
    from app.views.sweep import SweepView

    jobs = SimpleNamespace(running=lambda name: False)
    return SweepView(Services(jobs, None, SimpleNamespace(sweep_points_max=200), None, ExplorerState(),
                              lambda: None))


def context(mode):
    from app.views.context import ModeContext

    return ModeContext(PAPER, "both", "rigid", mode, "nondim")


def fake_run(view, spectrum, name: str, n: int, log: bool = True, units: str = "nondim") -> None:
    """A finished sweep of ``name`` following root 0 of ``n`` (its points: the roots of n = 0..7)."""
    from solver.sweep import SweepPoint

    ctx = context(spectrum[n].modes[0])
    points = [SweepPoint(1e-6 * (k + 1), ms.modes[0], True) for k, ms in spectrum.items()]
    view._apply((ctx, name, [p.value for p in points], units, log), points)


def test_the_sweep_info_names_the_chosen_quantity(spectrum):
    view = sweep_view()
    ctx = context(spectrum[2].modes[0])
    view.context_changed(ctx)
    assert "fluid gap" in view.info.object and "vessel thickness kept" in view.info.object
    view.name.value = "eta"
    view.context_changed(ctx)
    text = view.info.object
    assert "viscosity of both fluids" in text and "eta = " in text
    assert "gap" not in text and "E2/E1" not in text


def test_a_sweeps_summary_stays_until_the_selection_changes(spectrum):
    """A spectrum arriving after the run (more n, a refined root) keeps "k of m points"; another root
    or other parameters bring back the description."""
    view = sweep_view()
    fake_run(view, spectrum, "gap", 2)
    assert view.info.object.startswith("8 of 8 points")
    ctx = context(spectrum[2].modes[0])
    view.context_changed(ctx)
    assert view.info.object.startswith("8 of 8 points")
    view.context_changed(context(spectrum[3].modes[0]))
    assert "Follows root index 0 of n = 3" in view.info.object
    view.context_changed(ctx)
    assert view.info.object.startswith("8 of 8 points")


def test_an_impossible_sweep_range_is_named_not_run(spectrum):
    """A log sweep from 0 (or equal ends) is refused with the rule, in md-status; nothing runs
    (it used to turn linear silently)."""
    from dataclasses import replace
    from types import SimpleNamespace

    view = sweep_view()
    said = {}
    ran = []
    def status(key, message="", level="info"):
        said[key] = (message, level)

    view.services = replace(
        view.services, status=SimpleNamespace(set=status),
        jobs=SimpleNamespace(running=lambda name: False, run=lambda *a: ran.append(a)))
    view.context_changed(context(spectrum[2].modes[0]))
    st = view.settings
    st.lo, st.hi, st.log = 0.0, 1e-5, True
    view.start()
    message, level = said["sweep"]
    assert level == "error" and "logarithmic sweep of gap needs positive ends" in message
    assert "untick log" in message
    st.lo = st.hi
    view.start()
    assert "two different finite numbers" in said["sweep"][0] and not ran
    st.lo, st.hi, st.log = 1e-6, 1e-5, False
    view.start()
    assert said["sweep"][0] == "" and len(ran) == 1


def test_sweep_runs_are_overlaid_until_cleared_or_another_quantity(spectrum):
    from bokeh.models import Line

    view = sweep_view()
    fake_run(view, spectrum, "gap", 2)
    fake_run(view, spectrum, "gap", 3)
    fig = view.fig
    assert view.plot.object is fig
    assert legend_labels(fig) == ["n = 2, root 0, gap", "n = 3, root 0, gap"]
    colors = [r.glyph.line_color for r in fig.renderers if isinstance(r.glyph, Line)]
    assert len(colors) == 2 and colors[0] != colors[1]
    fake_run(view, spectrum, "gap", 2)                # the same root again: its own entry
    assert legend_labels(view.fig)[-1] == "n = 2, root 0, gap (run 3)"
    fake_run(view, spectrum, "gap", 2, log=False)     # another axis type: a new figure
    assert view.fig.xaxis[0].__class__.__name__ == "LinearAxis"
    assert legend_labels(view.fig) == ["n = 2, root 0, gap"]
    fake_run(view, spectrum, "E2/E1", 2, log=False)   # another quantity: a new figure
    assert legend_labels(view.fig) == ["n = 2, root 0, E2/E1"]
    view.clear_runs()
    assert not legend_labels(view.fig) and view.plot.object is view.fig


def legend_labels(fig) -> list[str]:
    return [item.label["value"] for legend in fig.legend for item in legend.items]


@pytest.mark.parametrize("quantity, color", [("pressure", "#222222"), ("speed", "white")])
def test_field_streamlines_contrast_with_the_colour_map_and_the_colour_bar_has_a_title(spectrum, quantity,
                                                                                       color):
    from app import tasks
    from app.views.common import button_group_stylesheet
    from app.views.field import FieldView
    from solver.fields import QUANTITIES

    mode = spectrum[2].modes[0]
    from app.state import ExplorerState

    view = FieldView(QUANTITIES, lambda: None, ExplorerState())
    data = tasks.field_data(PAPER, "both", "rigid", mode, quantity, 0.0, True, True, 40, None)
    view.update(data, mode)
    assert view.stream_line.line_color == color
    q = QUANTITIES[quantity]
    assert view.colorbar.title == f"{q.label} ({q.unit})"
    assert view.colorbar in view.fig.below            # room for its title and labels at any width
    assert view.fig.sizing_mode == "scale_width"      # narrows with the window, keeps its aspect
    assert button_group_stylesheet() in view.member.stylesheets   # the chosen member is filled


def test_field_download_is_the_field_as_drawn_and_says_its_precision(spectrum):
    """The field view's NPZ: an overdamped mode's decay view at t/tau = 2 is the t = 0 field times
    exp(-2), as the picture; the file says its time and that its values are single precision."""
    import io
    import math

    import numpy as np

    from app import tasks
    from app.state import ExplorerState
    from app.views.field import FieldView
    from solver.fields import QUANTITIES, mode_shape

    mode = spectrum[2].modes[0]
    assert mode.kind == "overdamped"
    state = ExplorerState()
    view = FieldView(QUANTITIES, lambda: None, state)
    data = tasks.field_data(PAPER, "both", "rigid", mode, "vorticity", 0.0, False, False, 40, None)
    view.update(data, mode)
    state.decay = 2.0
    z = np.load(io.BytesIO(view._npz().getvalue()))
    assert float(z["t_over_tau"]) == 2.0 and "float32" in str(z["precision"])
    exact = mode_shape(PAPER, "both", "rigid", mode).grid("vorticity", 40, float(z["phase"])).values
    inside = np.isfinite(exact)
    assert np.array_equal(inside, np.isfinite(z["values"]))
    scale = np.abs(exact[inside]).max()
    assert np.abs(z["values"][inside] - exact[inside] * math.exp(-2.0)).max() < 1e-6 * scale
    state.decay = 0.0
    assert float(np.load(io.BytesIO(view._npz().getvalue()))["t_over_tau"]) == 0.0
