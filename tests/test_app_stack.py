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
