"""The explorer's finite-element tab in process: verify the selected mode, an eccentric ring's split
pair, the URL, the download, a failure said in md-status (no browser: tests/test_app_views_browser.py
drives the page)."""

import asyncio
import json

import numpy as np
import pytest

pytest.importorskip("panel")
pytest.importorskip("skfem")

from bokeh.models import Image  # noqa: E402

from app.state import ExplorerState, from_query, to_query  # noqa: E402
from tests.test_app_session import GatedEngine, explorer, run  # noqa: E402


async def _wait(predicate, steps: int = 3000) -> None:
    for _ in range(steps):
        await asyncio.sleep(0.01)
        if predicate():
            return
    raise AssertionError("timed out")


def test_fem_tab_verifies_the_mode_and_splits_an_eccentric_pair(monkeypatch):
    async def main():
        engine = GatedEngine()
        engine.release()
        ex, onload = explorer(engine, {"n": "2"}, monkeypatch=monkeypatch)
        onload[0]()
        await _wait(lambda: ex.shown is not None and not ex.shown.partial)
        ex.state.tab = "fem"
        view = ex.extras.fem
        await _wait(lambda: view.ctx is not None)
        assert "tab=fem" in to_query(ex.state) and "root 0 of n = 2" in view.info.object
        exact = ex.selected_mode()
        view.settings.mesh = "coarse"
        view.start(verify=True)
        assert view.run.disabled and not view.stop.disabled
        await _wait(lambda: view.result is not None)
        req, result = view.result
        same = [m for m in result.modes if m.n == 2]
        assert same and abs(same[0].Omega - exact.Omega) / abs(exact.Omega) < 3e-2   # coarse: ~1e-2
        assert "relative difference" in view.result_html.object and "md-fem-table" in view.result_html.object
        data = json.loads(view._json().getvalue())
        assert data["verify"] and data["dof"] == result.dof and data["exact"]["n"] == 2
        assert not view.run.disabled and view.stop.disabled
        # an eccentric ring: the n = 2 pair splits (the mesh is the same, only mapped)
        view.settings.eccentricity = 0.4
        view.start(verify=False)
        await _wait(lambda: view.result is not None and not view.result[0][1])
        assert "split" in view.result_html.object and "e / gap = 0.4" in view.result_html.object
        pair = sorted((m for m in view.result[1].modes if m.n == 2), key=lambda m: abs(m.Omega - exact.Omega))
        assert len(pair) >= 2 and pair[0].Omega != pair[1].Omega
        assert "fem_eccentricity=0.4" in to_query(ex.state) and "fem_mesh=coarse" in to_query(ex.state)
        # the split pair's fields: two images side by side on one colour scale, the roots as titles
        panel = view.pair
        assert panel.panel.visible and "md-fem-fields" in panel.panel.css_classes
        assert sorted(m["member"] for m in panel.pair) == ["cos", "sin"]
        assert all(src.data["image"] and src.data["image"][0].shape == (120, 120) for src in panel.images)
        assert panel.images[0].data["image"][0] is not panel.images[1].data["image"][0]
        assert not np.allclose(panel.images[0].data["image"][0], panel.images[1].data["image"][0],
                               equal_nan=True)
        glyphs = [r.glyph for f in panel.figures for r in f.renderers if isinstance(r.glyph, Image)]
        assert len(glyphs) == 2 and glyphs[0].color_mapper is glyphs[1].color_mapper is panel.mapper
        top = max(np.nanmax(np.abs(src.data["image"][0])) for src in panel.images)
        assert panel.mapper.high == pytest.approx(top, rel=1e-6) and panel.mapper.low == -panel.mapper.high
        assert sorted(f.title.text.split(" (")[0] for f in panel.figures) == ["cos", "sin"]
        assert all("ω =" in f.title.text for f in panel.figures)
        calls = len(engine.calls)
        view.settings.quantity = "speed"            # every quantity came with the run: no new task
        assert len(engine.calls) == calls and panel.mapper.low == 0.0
        assert "velocity magnitude" in panel.bars[0].title
        view.start(verify=True)                      # a verification brings no fields: the panel goes
        await _wait(lambda: view.result is not None and view.result[0][1])
        assert not panel.panel.visible
        ex._destroyed(None)

    run(main)


def test_fem_task_returns_the_pair_fields_not_the_eigenvectors():
    """The engine task samples the pair on the worker: small float32 grids per quantity, the
    result without its mesh; the cos and sin members of an eccentric pair are y-even / y-odd."""
    from app.tasks import fem_modes
    from solver.params import PAPER

    out = fem_modes(PAPER, "outer", "rigid", 3, 0.0599j, 2, 0.5, 0.3, 1.0, None, ("pressure", "speed"), 64)
    assert out["result"].space is None and out["result"].shapes is None
    pair = out["pair"]
    assert sorted(m["member"] for m in pair) == ["cos", "sin"] and pair[0]["Omega"] != pair[1]["Omega"]
    for m in pair:
        assert set(m["fields"]) == {"pressure", "speed"}
        p = m["fields"]["pressure"]
        assert p.dtype == np.float32 and p.shape == (64, 64) and m["region"].dtype == np.int8
        sign = 1 if m["member"] == "cos" else -1
        ok = np.isfinite(p) & np.isfinite(p[::-1])
        assert np.allclose(p[ok], sign * p[::-1][ok], atol=1e-6 * np.nanmax(np.abs(p)))
        assert m["primary"] == ["ring inner", "ring outer"] and "vessel wall" in m["outlines"]
    assert fem_modes(PAPER, "outer", "rigid", 3, 0.0599j, 2, 0.5, 0.3, 1.0, None)["pair"] == []


def test_fem_tab_says_why_a_run_failed(monkeypatch):
    """A failing run (here: the engine raises) is said in md-status, the buttons come back."""

    class Failing(GatedEngine):
        async def compute(self, key, fn, *args, priority=0, worker=None):
            if key.startswith("fem-"):
                raise ValueError("eccentricity must be in (-1, 1)")
            return await super().compute(key, fn, *args, priority=priority)

    async def main():
        engine = Failing()
        engine.release()
        ex, onload = explorer(engine, monkeypatch=monkeypatch)
        onload[0]()
        await _wait(lambda: ex.shown is not None and not ex.shown.partial)
        ex.state.tab = "fem"
        view = ex.extras.fem
        await _wait(lambda: view.ctx is not None)
        view.start(verify=True)
        await _wait(lambda: "finite elements: eccentricity" in ex.status.panel.object)
        assert "must be in (-1, 1)" in ex.status.panel.object and not view.run.disabled
        ex._destroyed(None)

    run(main)


def test_fem_settings_round_trip_and_refuse_out_of_range_values():
    state = ExplorerState()
    query = {"fem_eccentricity": "-0.25", "fem_ellipticity": "1.5", "fem_mesh": "fine",
             "fem_quantity": "pressure"}
    assert from_query(state, query) == []
    assert (state.fem.eccentricity, state.fem.ellipticity, state.fem.mesh) == (-0.25, 1.5, "fine")
    assert state.fem.quantity == "pressure"
    fresh = ExplorerState()
    messages = from_query(fresh, {"fem_eccentricity": "0.95", "fem_mesh": "huge"})
    assert len(messages) == 2
    assert "fem_eccentricity must be" in messages[0] and "fem_mesh must be" in messages[1]
    assert (fresh.fem.eccentricity, fresh.fem.mesh) == (0.0, "medium")
