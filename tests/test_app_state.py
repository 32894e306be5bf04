"""In-process tests of the explorer's state and its URL (no server, no browser)."""

from __future__ import annotations

import math
from urllib.parse import parse_qsl

import param
import pytest

pytest.importorskip("panel")

from app.limits import Limits  # noqa: E402
from app.state import URL_FIELDS, ExplorerState, from_query, to_query  # noqa: E402


def _owner(st, path):
    return getattr(st, path) if path else st


def _other_value(p: param.Parameter, current):
    """A valid value of ``p`` that differs from ``current``."""
    if isinstance(p, param.Boolean):
        return not current
    if isinstance(p, param.ListSelector):
        return [o for o in p.objects if o not in current][:2]
    if isinstance(p, param.Selector):
        return next(o for o in p.objects if o != current)
    lo, hi = p.bounds or (None, None)
    if isinstance(p, param.Integer):
        return current + 1 if hi is None or current + 1 <= hi else current - 1
    if lo is not None and hi is not None:
        return lo + 0.37 * (hi - lo)
    return current * 1.5 + 1e-7


def _query(st) -> dict[str, str]:
    return dict(parse_qsl(to_query(st)[1:]))


@pytest.mark.parametrize("key", sorted(URL_FIELDS))
def test_every_url_field_round_trips(key):
    path, attr = URL_FIELDS[key]
    st = ExplorerState()
    owner = _owner(st, path)
    value = _other_value(owner.param[attr], getattr(owner, attr))
    owner.param.update(**{attr: value})
    if key == "index":
        st.count = max(st.count, value + 1)
    query = _query(st)
    assert key in query
    again = ExplorerState()
    assert from_query(again, query) == []
    got = getattr(_owner(again, path), attr)
    assert got == pytest.approx(value) if isinstance(value, float) else got == value
    assert _query(again) == query


BAD = {param.Boolean: "maybe", param.Selector: "bogus", param.Integer: "1.5", param.Number: "abc"}


@pytest.mark.parametrize("key", sorted(URL_FIELDS))
def test_an_invalid_url_value_keeps_the_default_and_says_why(key):
    path, attr = URL_FIELDS[key]
    st = ExplorerState()
    owner = _owner(st, path)
    p = owner.param[attr]
    bad = next(v for cls, v in BAD.items() if isinstance(p, cls))
    messages = from_query(st, {key: bad})
    assert getattr(owner, attr) == p.default
    assert len(messages) == 1 and messages[0].startswith(f"URL: {key} must be ") and repr(bad) in messages[0]


def test_a_url_radius_on_a_sliders_bound_up_to_rounding_is_taken():
    """a3 = 5.6e-6 past the default a2 = 5.5e-6 is a gap of 0.0999999999999999 um: on the gap
    slider's bound 0.1 up to rounding, taken as the bound (the slider refused it with a traceback)."""
    st = ExplorerState()
    assert from_query(st, {"a3": "5.6e-6", "a4": "6.1e-6"}) == []
    assert st.gap_um == 0.1
    assert st.vessel_um == pytest.approx(0.5)
    assert st.parameters().a3 == pytest.approx(5.6e-6, rel=1e-12)


def test_out_of_bounds_values_are_refused_by_the_parameters_bounds():
    st = ExplorerState()
    messages = from_query(st, {"map_x_points": "500", "phase": "-1", "sweep_points": "2"})
    assert st.map.x_points == 12 and st.phase == 0.0 and st.sweep.points == 25
    text = " ".join(messages)
    assert "map_x_points must be an integer from 2 to 60" in text
    assert "phase must be a number from 0 to 2 pi rad" in text
    assert "sweep_points must be an integer of at least 3" in text


def test_server_limits_bound_the_map():
    st = ExplorerState()
    st.apply_limits(Limits(map_points_max=100))
    assert st.map.param["x_points"].bounds == (2, 50)
    assert from_query(st, {"map_y_points": "51"}, Limits(map_points_max=100))


def test_physical_parameters_round_trip_to_twelve_digits():
    st = ExplorerState()
    from_query(st, {"a3": "1.23456789012e-05", "eta2": "0.00213", "tab": "profiles", "member": "sin"})
    q = _query(st)
    assert q["a3"] == "1.23456789012e-05" and q["eta2"] == "0.00213"
    again = ExplorerState()
    from_query(again, q)
    assert math.isclose(again.parameters().a3, 1.23456789012e-05, rel_tol=1e-12)
    assert (again.tab, again.member) == ("profiles", "sin")


def test_the_theme_key_is_the_templates_not_unknown():
    assert from_query(ExplorerState(), {"theme": "dark"}) == []


def test_url_messages_clear_at_the_users_first_change_and_the_tab_comes_from_the_url(monkeypatch):
    from tests.test_app_session import GatedEngine, explorer, run

    async def main():
        import asyncio

        engine = GatedEngine()
        engine.release()
        ex, onload = explorer(engine, {"n": "abc", "tab": "profiles", "arrows": "0"}, monkeypatch)
        assert ex.tabs.active == 4 and ex.extras._profiles is None          # its tab is shown, and
        assert ex.extras.field.arrows.value == []                           # unticked
        onload[0]()
        for _ in range(200):                                                # its view is built once
            if ex.extras._profiles is not None:                             # the first spectrum is
                break                                                       # shown
            await asyncio.sleep(0.05)
        assert ex.extras._profiles is not None and ex.shown is not None
        assert "n must be an integer" in ex.status.panel.object             # still shown after connecting
        ex.extras.field.quantity.value = "pressure"                          # the user's first change
        assert "n must be an integer" not in ex.status.panel.object
        assert ex.state.quantity == "pressure"
        ex.tabs.active = 5                                                   # a click on the Map tab
        assert ex.state.tab == "map" and ex.extras._map is not None
        ex._destroyed(None)

    run(main)
