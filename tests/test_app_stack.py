"""The explorer's stack choice, in process: the URL round trip and the tasks' configurations."""

import pytest

pytest.importorskip("panel")

from app import tasks  # noqa: E402
from app.state import STACKS, ExplorerState, from_query, to_query  # noqa: E402
from solver.params import PAPER  # noqa: E402


def test_stack_url_round_trip_and_bad_value():
    st = ExplorerState()
    assert from_query(st, {"stack": "drop", "n": "3"}) == []
    assert st.configuration == "drop" and "stack=drop" in to_query(st)
    again = ExplorerState()
    from_query(again, dict(kv.split("=") for kv in to_query(st)[1:].split("&")))
    assert again.configuration == "drop" and again.n == 3
    bad = ExplorerState()
    messages = from_query(bad, {"stack": "sandwich"})
    assert bad.configuration == "both" and any("stack must be one of" in m for m in messages)


@pytest.mark.parametrize("name", STACKS)
def test_every_stack_of_the_explorer_is_solved_drawn_and_scaled_like_the_paper(name):
    ms = tasks.solve_modes(PAPER, name, "rigid", 2, 1, None, 60)
    assert ms.certified
    m = ms.modes[0]
    assert m.Omega == pytest.approx(m.omega * PAPER.time_scale, rel=1e-12)   # the axes' Omega
    data = tasks.field_data(PAPER, name, "rigid", m, "vorticity", 0.0, False, False, 32, 60)
    assert "ring outer" in data["outlines"]


def test_the_sweep_refuses_a_stack_with_a_message():
    with pytest.raises(ValueError, match="paper's configurations"):
        tasks.sweep_point(PAPER, 1e-6, "drop", "rigid", 2, 0, None, 10)
    with pytest.raises(ValueError, match="configuration must be"):
        tasks.configuration(PAPER, "sandwich", "rigid")


def test_a_stack_as_compact_json_in_the_url():
    from app.configs import configuration, label
    from solver import stack

    text = stack.preset("solid-core").to_json(separators=(",", ":"))
    st = ExplorerState()
    assert from_query(st, {"stack": text}) == []
    s = configuration(PAPER, st.configuration, "rigid")[0]
    assert s == stack.preset("solid-core") and "(2 layers)" in label(st.configuration)
    assert "stack=" in to_query(st)
    ms = tasks.solve_modes(PAPER, st.configuration, "rigid", 2, 1, None, 60)
    assert ms.certified
    bad = ExplorerState()
    messages = from_query(bad, {"stack": '{"layers": [{"medium": "fluid", "outer_radius": -1}]}'})
    assert bad.configuration == "both" and any("layer 0" in m for m in messages)


def test_the_field_quantity_and_phase_round_trip_through_the_url(monkeypatch):
    """?quantity=vorticity&phase=1.5 reaches the field view's widgets, and a change of the
    dropdown reaches the URL (the quantity bug of the explorer issue)."""
    pn = pytest.importorskip("panel")
    from bokeh.document import Document
    from test_app_session import GatedEngine, run

    from app.__main__ import build_page
    from app.limits import Limits
    from app.session import LIVE

    monkeypatch.setattr(pn.state, "onload", lambda cb, threaded=False: None)

    async def main():
        doc = Document()
        token = pn.state._curdoc.set(doc)
        try:
            build_page({"quantity": "vorticity", "phase": "1.5"}, GatedEngine(), Limits(),
                       "3-D disabled in tests")
            ex = next(e for e in LIVE if e.jobs.doc is doc)
            field = ex.extras.field
            assert field.quantity.value == "vorticity" and field.phase.value == pytest.approx(1.5)
            field.quantity.value = "pressure"
            assert ex.state.quantity == "pressure" and "quantity=pressure" in to_query(ex.state)
            assert "phase=1.5" in to_query(ex.state)
            ex.jobs.close()   # this page never connects: its session ends here
        finally:
            pn.state._curdoc.reset(token)

    run(main)


def test_a_bad_phase_in_the_url_is_reported():
    st = ExplorerState()
    messages = from_query(st, {"phase": "9"})
    assert st.phase == 0.0 and any("phase must be" in m for m in messages)
