"""Maps of two parameters (solver.maps, the CLI's ``map`` and the explorer's Map tab, in process)."""

from __future__ import annotations

import asyncio
import io

import numpy as np
import pytest

from solver.maps import QUANTITIES, grid_parameters, parameter_map
from solver.modes import find_modes
from solver.params import PAPER, ParameterError
from solver.sweep import follow

GAPS = np.geomspace(2e-6, 15e-6, 4)
RATIOS = np.geomspace(3.0, 300.0, 3)


@pytest.fixture(scope="module")
def gap_ratio_map():
    return parameter_map(PAPER, "gap", GAPS, "E2/E1", RATIOS, "both", "elastic", 2, 0)


def test_every_point_equals_a_direct_solve(gap_ratio_map):
    m = gap_ratio_map
    assert m.shape == (3, 4) and m.certified.all() and not m.errors
    for i, j in [(0, 0), (1, 2), (2, 3)]:
        p = PAPER.replace(E2=PAPER.E1 * RATIOS[i])
        p = p.replace(a3=p.a2 + GAPS[j], a4=p.a2 + GAPS[j] + (PAPER.a4 - PAPER.a3))
        direct = find_modes(p, "both", "elastic", 2, 1, high_precision=False).modes[0]
        assert m.Omega[i, j] == pytest.approx(direct.Omega, rel=1e-10)
        f = abs(direct.omega) / (2 * np.pi)
        assert m.values("natural_frequency")[i, j] == pytest.approx(f, rel=1e-10)
        assert m.values("damping_ratio")[i, j] == pytest.approx(direct.damping_ratio, rel=1e-10, abs=1e-14)


def test_a_row_is_the_sweep_of_its_quantity(gap_ratio_map):
    """A row of the map is a one-parameter sweep (Fig. 3) at that row's E2/E1."""
    row = follow(PAPER.replace(E2=PAPER.E1 * RATIOS[1]), "both", "elastic", 2, "gap", GAPS)
    assert np.allclose(gap_ratio_map.Omega[1], [p.mode.Omega for p in row], rtol=1e-10)
    # a stiffer vessel raises the frequency at every gap (Fig. 4)
    f = gap_ratio_map.values("natural_frequency")
    assert (np.diff(f, axis=0) > 0).all()


def test_csv_and_arrays_carry_every_point(gap_ratio_map):
    text = gap_ratio_map.to_csv()
    lines = text.strip().splitlines()
    assert len(lines) == 1 + 12
    assert lines[0].startswith("gap [m],E2/E1,omega_re [rad/s],omega_im [rad/s],omega_nd_re")
    assert "natural_frequency [Hz]" in lines[0] and "damping_ratio," in lines[0]
    arrays = gap_ratio_map.arrays()
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    back = np.load(buf)
    assert back["omega_nd"].shape == (3, 4) and str(back["x_name"]) == "gap" and int(back["n"]) == 2
    assert set(QUANTITIES) <= set(back.files)


def test_impossible_points_are_reported_and_dependent_axes_refused():
    m = parameter_map(PAPER, "E2/E1", [10.0, 100.0], "a3", [12e-6, 16e-6], "both", "rigid", 2, 0)
    assert np.isfinite(m.Omega[0]).all() and not np.isfinite(m.Omega[1]).any()
    assert "a4 must be greater than a3" in m.errors[(1, 0)]
    with pytest.raises(ParameterError, match="not independent"):
        grid_parameters(PAPER, "gap", [1e-6], "a3", 1e-5)   # the gap moves a3
    with pytest.raises(ParameterError, match="two different"):
        grid_parameters(PAPER, "gap", [1e-6], "gap", 1e-6)
    with pytest.raises(ParameterError, match="unknown sweep quantity"):
        parameter_map(PAPER, "E3", [1.0, 2.0], "gap", [1e-6, 2e-6], "both", "rigid", 2, 0)


def test_cli_map(tmp_path, capsys):
    from solver.__main__ import main

    csv, npz = tmp_path / "m.csv", tmp_path / "m.npz"
    assert main(["map", "--x", "gap:2e-6:15e-6:3", "--y", "eta:1e-3:1e-2:2", "--case", "both",
                 "--vessel", "rigid", "--scheduler", "none", "--csv", str(csv), "--npz", str(npz)]) == 0
    out = capsys.readouterr().out
    assert "natural frequency" in out and "eta \\ gap" in out
    assert len(csv.read_text().splitlines()) == 7 and np.load(npz)["omega"].shape == (2, 3)
    for bad, message in [(["--x", "gap:0:1e-5:3"], "logarithmic axis needs positive"),
                         (["--x", "gap:1e-6:1e-5"], "NAME:FROM:TO:POINTS"),
                         (["--x", "gap:1e-6:1e-5:500"], "POINTS must be between"),
                         (["--x", "a3:1e-5:2e-5:3:lin"], "not independent")]:
        assert main(["map", *bad, "--y", "gap:1e-6:2e-6:2", "--scheduler", "none"]) == 2
        assert message in capsys.readouterr().err


def test_map_tab_in_process(monkeypatch):
    """The Map tab: settings from param, the rows on the engine, the image, hover, downloads."""
    pytest.importorskip("panel")
    from app.state import to_query
    from tests.test_app_session import GatedEngine, explorer, run

    async def main():
        engine = GatedEngine()
        engine.release()
        ex, onload = explorer(engine, monkeypatch=monkeypatch)
        onload[0]()
        for _ in range(300):
            await asyncio.sleep(0.01)
            if ex.shown is not None and not ex.shown.partial:
                break
        ex.state.tab = "map"
        assert ex.tabs.active == 5 and "tab=map" in to_query(ex.state)
        view = ex.extras.map
        s = view.settings
        assert (s.x, s.y) == ("gap", "E2/E1") and s.x_log
        s.param.update(x_points=3, y_points=2, x_from=2e-6, x_to=15e-6, y_from=3.0, y_to=300.0)
        s.y = "gap"                                     # the same quantity on both axes: refused
        view.start()
        assert "different quantities" in ex.status.panel.object
        s.y = "eta"
        assert s.y_from == pytest.approx(1e-4) and s.y_log     # the default range of eta, 100x around
        s.param.update(y_from=1e-3, y_to=1e-2)
        view.start()
        for _ in range(500):
            await asyncio.sleep(0.01)
            if view.result is not None:
                break
        m = view.result
        assert m is not None and m.shape == (2, 3) and m.certified.all()
        assert not view.run.disabled and not view.csv.disabled
        wall = PAPER.a4 - PAPER.a3
        p = PAPER.replace(a3=PAPER.a2 + 2e-6, a4=PAPER.a2 + 2e-6 + wall, eta1=1e-2, eta2=1e-2)
        direct = find_modes(p, "both", "rigid", 2, 1, high_precision=False).modes[0]
        assert m.Omega[1, 0] == pytest.approx(direct.Omega, rel=1e-10)
        fig = view.plot.object
        assert fig is not None and len(fig.renderers[0].data_source.data["value"]) == 6
        assert "2 × 3 points" in view.info.object
        ctx = ex.extras.context()
        view.context_changed(ctx)       # a later spectrum of the same parameters (e.g. more n arriving)
        assert "2 × 3 points" in view.info.object           # keeps the result's summary
        view.context_changed(ctx._replace(params=ctx.params.replace(eta1=2e-3)))
        assert "press Run" in view.info.object and "earlier parameters" in view.info.object
        view.context_changed(ctx)
        assert "2 × 3 points" in view.info.object
        assert view._csv().getvalue().count("\n") == 7
        s.quantity = "damping_ratio"                      # redrawn from the result, no new computation
        assert view.plot.object is not fig
        calls = len(engine.calls)
        s.param.update(x_points=40, y_points=40)          # 1600 > the default limit of 900
        view.start()
        assert "above this server&#x27;s limit of 900" in ex.status.panel.object
        assert len(engine.calls) == calls
        ex._destroyed(None)

    run(main)
