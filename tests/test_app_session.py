"""In-process tests of the explorer's sessions, jobs, limits and compute engine (no browser).

The session tests use a stand-in engine whose computations wait until the test releases them, so
the life cycle is checked step by step: no work before the browser connects, superseded and
destroyed sessions cancel their work, late results never reach a document.  The engine tests run a
real one-worker Dask LocalCluster."""

from __future__ import annotations

import asyncio
import time

import pytest

pn = pytest.importorskip("panel")
pytest.importorskip("distributed")

from app.engine import BACKGROUND, FOREGROUND, Engine, ResultCache, work_key  # noqa: E402
from app.jobs import SessionJobs  # noqa: E402
from app.limits import Limits  # noqa: E402
from app.session import LIVE, Explorer  # noqa: E402
from app.state import ExplorerState, from_query  # noqa: E402
from solver.modes import find_modes  # noqa: E402
from solver.params import PRESETS  # noqa: E402


class GatedEngine:
    """Stands in for :class:`app.engine.Engine`: each computation waits for ``release()``."""

    def __init__(self) -> None:
        self.limits = Limits()
        self.calls: list[tuple] = []
        self.cancelled = 0
        self.gate = asyncio.Event()

    def release(self) -> None:
        self.gate.set()

    def cached(self, key):
        return None

    def cached_modes(self, params, case, vessel, n, count):
        return None

    def session_ended(self) -> None:
        self.ended = True

    async def modes(self, params, case, vessel, n, count, priority, guesses=None):
        self.calls.append((n, count, priority))
        try:
            await self.gate.wait()
        except asyncio.CancelledError:
            self.cancelled += 1
            raise
        return find_modes(params, case, vessel, n, count, high_precision=False)

    def worker_count(self) -> int:
        return 2

    async def modes_many(self, params, case, vessel, ns, count, priority, guesses=None, tasks=None):
        results = await asyncio.gather(*(self.modes(params, case, vessel, n, count, priority) for n in ns),
                                       return_exceptions=True)
        return dict(zip(ns, results))

    async def compute(self, key, fn, *args, priority=BACKGROUND, worker=None):
        self.calls.append((key, priority))
        try:
            await self.gate.wait()
        except asyncio.CancelledError:
            self.cancelled += 1
            raise
        return fn(*args)


def explorer(engine, args=None, monkeypatch=None) -> tuple[Explorer, list]:
    """An Explorer whose onload callback is captured (as on a server before the browser connects)."""
    onload: list = []
    monkeypatch.setattr(pn.state, "onload", lambda cb, threaded=False: onload.append(cb))
    ex = Explorer({"nmin": "0", "nmax": "3", **(args or {})}, "3-D disabled in tests", engine=engine)
    return ex, onload


def run(main) -> None:
    """``asyncio.run(main())`` on a thread of its own: pytest-playwright's sync API keeps an event
    loop running on the main thread once a browser test has run."""
    import threading

    failure: list[BaseException] = []

    def target() -> None:
        try:
            asyncio.run(main())
        except BaseException as exc:  # noqa: BLE001 - re-raised in the test's thread
            failure.append(exc)

    t = threading.Thread(target=target)
    t.start()
    t.join(300)
    if failure:
        raise failure[0]
    assert not t.is_alive(), "test coroutine did not finish"


async def shown_page(engine, monkeypatch, args=None) -> Explorer:
    """An explorer whose browser has connected and whose first spectrum, every phase, is shown."""
    ex, onload = explorer(engine, args, monkeypatch=monkeypatch)
    onload[0]()
    for _ in range(300):
        await asyncio.sleep(0.01)
        if ex.shown is not None and not ex.shown.partial and not ex.jobs.running("spectrum"):
            break
    return ex


async def settle(steps: int = 20) -> None:
    for _ in range(steps):
        await asyncio.sleep(0)


def test_no_work_before_the_browser_connects(monkeypatch):
    async def main():
        engine = GatedEngine()
        ex, onload = explorer(engine, monkeypatch=monkeypatch)
        await settle()
        assert engine.calls == [] and not ex.jobs.running("spectrum")   # page built, dormant
        ex.attached()                       # a browser opened its websocket
        await settle()
        assert engine.calls == [(2, 1, FOREGROUND)]   # the selected n's lowest root alone ...
        assert ex.jobs.running("spectrum")  # ... and the spectrum's request is waiting
        onload[0]()                         # the browser rendered the page
        await settle()
        assert {c[0] for c in engine.calls} == {0, 1, 2, 3}
        assert all(c[2] == FOREGROUND for c in engine.calls)
        engine.release()
        for _ in range(200):
            await asyncio.sleep(0.01)
            if ex.shown is not None and not ex.shown.partial:
                break
        assert ex.selected_mode() is not None
        assert abs(ex.selected_mode().abs_nd - 0.0406665) < 1e-6  # Table 2, both fluids, n = 2
        assert "0.0406665" in ex.readout.panel.object

    run(main)


def test_cached_roots_are_in_the_first_document(monkeypatch):
    """When the engine's cache holds the page's lowest roots (the default page, for every student
    after the first), the readout and the spectrum are drawn when the browser opens the page's
    websocket, before it pulls the document; the job started on connection goes on from there.
    Before, the page is dormant: nothing drawn (a spare page may still take a URL's values)."""

    class CachedEngine(GatedEngine):
        def __init__(self) -> None:
            super().__init__()
            self.store = {n: find_modes(PRESETS["paper"], "both", "rigid", n, 1, high_precision=False)
                          for n in range(4)}

        def cached_modes(self, params, case, vessel, n, count):
            default = abs(params.eta2 / PRESETS["paper"].eta2 - 1) < 1e-9
            return self.store.get(n) if default and (case, vessel, count) == ("both", "rigid", 1) else None

    async def main():
        engine = CachedEngine()
        ex, onload = explorer(engine, monkeypatch=monkeypatch)
        assert ex.shown is None and "0.0406665" not in ex.readout.panel.object   # dormant
        ex.attached()
        assert "0.0406665" in ex.readout.panel.object        # before any computation or connection
        assert ex.shown is not None and ex.shown.partial and engine.calls == []
        onload[0]()
        engine.release()
        for _ in range(200):
            await asyncio.sleep(0.01)
            if not ex.shown.partial:
                break
        assert not ex.shown.partial and ex.shown.count == 3  # the higher roots followed
        ex, _ = explorer(engine, {"eta2": "0.007"}, monkeypatch)   # not in the cache: drawn later
        ex.attached()
        assert ex.shown is None and "0.0406665" not in ex.readout.panel.object

    run(main)


def test_a_page_without_cached_roots_shows_its_selected_root_while_it_renders(monkeypatch):
    """A page whose roots the cache does not hold (its own URL): when a browser opens its
    websocket, the selected n's lowest root is solved alone and shown, readout included, before
    the page has rendered (Panel's onload); the whole spectrum follows once it has."""

    async def main():
        engine = GatedEngine()
        ex, onload = explorer(engine, {"n": "3"}, monkeypatch)
        ex.attached()
        await settle()
        assert engine.calls == [(3, 1, FOREGROUND)]
        engine.release()
        for _ in range(200):
            await asyncio.sleep(0.01)
            if ex.shown is not None:
                break
        assert ex.shown.partial and ex.shown.ns == (3,)
        assert not ex.jobs.is_connected                       # the page has not rendered yet
        assert abs(ex.selected_mode().abs_nd - 0.2354) < 1e-4  # Table 2, both fluids, n = 3
        assert "0.2354" in ex.readout.panel.object
        onload[0]()
        for _ in range(300):
            await asyncio.sleep(0.01)
            if not ex.shown.partial and not ex.jobs.running("spectrum"):
                break
        assert ex.shown.ns == (0, 1, 2, 3) and ex.shown.count == 3
        assert set(ex.spectra["both"]) == {0, 1, 2, 3}
        # a session that ends before its first root arrives gives it up
        engine2 = GatedEngine()
        ex2, _ = explorer(engine2, {"eta2": "0.004"}, monkeypatch)
        ex2.attached()
        await settle()
        ex2._destroyed(None)
        await settle()
        assert engine2.cancelled == 1
        engine2.release()
        await settle()
        assert ex2.shown is None

    run(main)


def test_destroyed_session_cancels_its_jobs_and_drops_late_results(monkeypatch):
    async def main():
        engine = GatedEngine()
        ex, onload = explorer(engine, monkeypatch=monkeypatch)
        onload[0]()
        await settle()
        assert len(engine.calls) == 4
        ex._destroyed(None)                 # tab closed while the roots are computed
        await settle()
        assert engine.cancelled == 4        # every waiting computation was given up
        assert engine.ended                 # the engine gives the session's memory back
        engine.release()
        await settle()
        assert ex.shown is None and ex.spectra == {}
        ex.request_spectrum(live=False)     # a late event of the dead session: ignored
        await settle()
        assert len(engine.calls) == 4

    run(main)


def test_computing_roots_is_said_only_while_the_spectrum_job_runs(monkeypatch):
    """'computing roots…' is set BUSY_AFTER_S after a request (at once without a server session,
    as here) only if that request's job still runs: a spectrum shown sooner never announces it."""
    async def main():
        engine = GatedEngine()
        ex, onload = explorer(engine, monkeypatch=monkeypatch)
        onload[0]()
        await settle()
        assert "computing roots…" in ex.status.messages.get("busy", ("",))[0]   # gated: still running
        engine.release()
        for _ in range(300):
            await asyncio.sleep(0.01)
            if ex.shown is not None and not ex.shown.partial and not ex.jobs.running("spectrum"):
                break
        assert "busy" not in ex.status.messages
        gen = ex.jobs.current("spectrum")   # its timer after the job ended: nothing said
        ex.status.set_later(ex.jobs, "busy", "computing roots…", lambda: ex._spectrum_running(gen))
        await settle()
        assert "busy" not in ex.status.messages

    run(main)


def test_late_result_of_a_superseded_job_is_not_applied():
    async def main():
        jobs = SessionJobs()
        jobs.connected()
        applied = []
        gate = asyncio.Event()

        async def work(tag):
            gen = jobs.current("spectrum")
            await gate.wait()
            jobs.apply("spectrum", gen, applied.append, tag)

        jobs.run("spectrum", work, "old")
        await settle()
        gen_old = jobs.current("spectrum")
        jobs.run("spectrum", work, "new")   # newer input supersedes the running job
        await settle()
        gate.set()
        await settle()
        assert applied == ["new"]
        # a result computed for an old generation is dropped even if it arrives by another path
        jobs.apply("spectrum", gen_old, applied.append, "stale")
        assert applied == ["new"]
        jobs.close()
        jobs.apply("spectrum", None, applied.append, "after close")
        assert applied == ["new"]

    run(main)


def test_job_errors_reach_the_page_not_the_log(caplog):
    async def main():
        jobs = SessionJobs()
        messages = []
        jobs.on_error = lambda name, message: messages.append((name, message))
        jobs.connected()

        async def broken():
            raise ValueError("a2 must be greater than a1")

        jobs.run("field", broken)
        await settle()
        assert messages == [("field", "ValueError: a2 must be greater than a1")]
        assert "Traceback" not in "".join(r.getMessage() for r in caplog.records if r.levelname != "INFO")

    run(main)


def test_page_models_pass_bokehs_integrity_checks_and_hidden_tabs_are_built_when_shown(monkeypatch):
    """The server skips Bokeh's per-session document validation (BOKEH_VALIDATE_DOC=false): the
    page is checked here instead, with every tab built."""
    from bokeh.core.validation.check import check_integrity
    from bokeh.document import Document

    from app.__main__ import create_app

    async def main():
        monkeypatch.setattr(pn.state, "onload", lambda cb, threaded=False: None)
        doc = Document()
        token = pn.state._curdoc.set(doc)
        try:
            create_app(GatedEngine(), Limits(), "3-D disabled in tests")
            ex = next(e for e in LIVE if e.jobs.doc is doc)
            assert ex.roots is None and ex.extras._sweep is None  # hidden tabs: not built yet
            ex.attached()   # a browser opened the page
            before = len(doc.models)
            for tab in range(1, len(ex.tabs)):
                ex.tabs.active = tab
            assert ex.roots is not None and ex.extras._sweep is not None and ex.extras._profiles is not None
            assert len(doc.models) > before
            report = check_integrity(list(doc.models))
            assert report.error == [] and report.warning == []
        finally:
            pn.state._curdoc.reset(token)

    run(main)


def _page_json(monkeypatch, args: dict[str, str], validated: bool) -> str:
    """The page's document as JSON, with model ids and generated names replaced by their order."""
    import json
    import re

    text = json.dumps(_built_page(monkeypatch, args, validated, lambda doc: doc.to_json(deferred=False)),
                      sort_keys=True, default=str)
    ids: dict[str, str] = {}

    def renumber(m: re.Match) -> str:
        return f'{m.group(1)}{ids.setdefault(m.group(2), len(ids))}"'

    text = re.sub(r'("id": "|"__ref:)(p\d+)"', renumber, text)
    return re.sub(r'"name": "([A-Za-z]+)[-0-9]+"', r'"name": "\1#"', text)


def _built_page(monkeypatch, args: dict[str, str], validated: bool, read, adopt: dict[str, str] | None = None,
                opened: bool = False):
    """``read(doc)`` of the page built for ``args``; ``adopt``: a page then given these URL
    values (a spare page, app.spare); ``opened``: then opened by a browser (Explorer.attached)."""
    from bokeh.core.property.validation import validate
    from bokeh.document import Document

    from app.__main__ import build_page

    monkeypatch.setattr(pn.state, "onload", lambda cb, threaded=False: None)
    out: list = []

    async def main():
        doc = Document()
        token = pn.state._curdoc.set(doc)
        try:
            with validate(validated):
                build_page(args, GatedEngine(), Limits(), "3-D disabled in tests")
                ex = next(e for e in LIVE if e.jobs.doc is doc)
                if adopt is not None:
                    assert ex.adopt(adopt)
                if opened:
                    ex.attached()
            out.append(read(doc))
        finally:
            pn.state._curdoc.reset(token)

    run(main)
    return out[0]


def _page_values(doc) -> list:
    """Every model of ``doc``, in the order met from its roots: its type and the value of every
    property, defaults included (a property set back to its default is the same page), models
    as their order, generated names without their number."""
    import re

    from bokeh.core.property.descriptors import UnsetValueError
    from bokeh.model import Model

    order: dict[str, int] = {}
    rows: list = []

    def value(v):
        if isinstance(v, Model):
            return ("model", visit(v))
        if isinstance(v, dict):
            return {k: value(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [value(x) for x in v]
        if isinstance(v, str):   # a generated name, a model's id in a tag
            return re.sub(r"^([A-Za-z]+)[-0-9]+$", r"\1#", re.sub(r"^__ref:p\d+$", "__ref:#", v))
        return repr(v)

    def visit(model) -> int:
        if model.id in order:
            return order[model.id]
        order[model.id] = len(order)
        row: dict = {"type": type(model).__name__}
        rows.append(row)
        for name in sorted(model.properties()):
            try:
                row[name] = value(getattr(model, name)) if name != "id" else None
            except UnsetValueError:   # a value the browser computes (a plot's inner size)
                pass
        return order[model.id]

    for root in doc.roots:
        visit(root)
    return rows


@pytest.mark.parametrize("args", [{}, {"case": "outer", "vessel": "elastic", "n": "3", "unit": "Hz"}])
def test_page_is_the_same_without_property_validation(monkeypatch, args):
    """The server builds pages with Bokeh's property validation off (``create_app``).  Bokeh
    converts a value (a title string into a ``Title``...) only when validation rejects it, so a
    value that needed a conversion would silently differ: the two pages must be identical."""
    with_validation = _page_json(monkeypatch, args, True)
    assert '"name": "Title"' in with_validation
    assert _page_json(monkeypatch, args, False) == with_validation


ADOPTED_URLS = [
    {"eta2": "0.002"},
    {"preset": "water", "n": "3", "index": "1", "units": "Hz"},
    {"case": "outer", "vessel": "elastic", "count": "5", "nmin": "2", "nmax": "14", "overlay": "1"},
    {"tab": "roots", "quantity": "vorticity", "phase": "1.5", "arrows": "0", "member": "sin"},
    {"tab": "sweep", "sweep": "eta2", "sweep_points": "12", "map_x": "a1", "profiles_theta": "0.5"},
    {"tab": "map", "map_quantity": "quality_factor", "case": "vacuum"},
    {"preset": "glycerol", "rho_f1": "1100", "eta2": "banana", "n": "99999", "colour": "red"},
    {"a1": "1e-3", "a2": "1e-4"},                         # impossible radii: the page says so
    {"decay": "1.5", "phase": "1.5", "nmin": "1"},
]


@pytest.mark.parametrize("args", ADOPTED_URLS)
def test_a_spare_page_that_takes_a_url_is_the_page_built_for_it(monkeypatch, args):
    """A spare page (the default page, dormant) that takes a URL's values (Explorer.adopt) is,
    model for model and value for value, the page built for that URL: its widgets, tabs, status
    messages and views; and so once opened by the browser (Explorer.attached)."""
    def page(built_for, **kw):
        return _built_page(monkeypatch, built_for, False, _page_values, **kw)

    built = page(args)
    assert page({}, adopt=args) == built
    assert page({}, adopt=args, opened=True) == page(args, opened=True)

    def view_sliders(doc):   # the field view's sliders, not in the document before it is complete
        field = next(e for e in LIVE if e.jobs.doc is doc).extras.field
        return [(w.value, w.value_throttled) for w in (field.phase, field.decay)]

    sliders = _built_page(monkeypatch, args, False, view_sliders)
    assert _built_page(monkeypatch, {}, False, view_sliders, adopt=args) == sliders
    assert all(value == released for value, released in sliders)   # a release anywhere is a change


def test_a_spare_page_takes_no_url_of_another_layout_theme_or_stack_and_none_once_opened(monkeypatch):
    """The layout (presentation), the theme and a stack's layer editor are chosen when a page is
    built: a spare page refuses such a URL, unchanged; an opened page takes none."""
    monkeypatch.setattr(pn.state, "onload", lambda cb, threaded=False: None)

    async def main():
        from bokeh.document import Document

        from app.__main__ import build_page

        doc = Document()
        token = pn.state._curdoc.set(doc)
        try:
            build_page({}, GatedEngine(), Limits(), "3-D disabled in tests")
            ex = next(e for e in LIVE if e.jobs.doc is doc)
            assert not ex.adopt({"present": "1", "eta2": "0.002"})
            assert not ex.adopt({"theme": "dark"})
            assert not ex.adopt({"stack": "coated-ring", "tab": "map"})
            assert ex.state.eta_linked and abs(ex.state.log_eta2 + 2) < 1e-12 and not ex.state.present
            assert ex.state.tab == "field" and not ex.state.stack
            ex.attached()
            assert not ex.adopt({"eta2": "0.002"})
        finally:
            pn.state._curdoc.reset(token)

    run(main)


def test_url_values_beyond_the_limits_are_clamped_with_a_message():
    limits = Limits(n_max=40, count_max=6)
    st = ExplorerState()
    st.apply_limits(limits)
    messages = from_query(st, {"nmin": "0", "nmax": "200", "count": "60", "n": "200", "index": "5"}, limits)
    assert (st.n_min, st.n_max, st.n, st.count, st.index) == (0, 40, 40, 6, 5)
    text = " ".join(messages)
    assert "nmax = 200 is above this server's limit of 40" in text and "--max-n" in text
    assert "count = 60 is above this server's limit of 6" in text
    with pytest.raises(ValueError):  # the widgets cannot go beyond either
        st.n_max = 41
    bad = from_query(ExplorerState(), {"n": "-3", "count": "0"}, limits)
    assert any("n must be an integer of at least 0" in m for m in bad)
    assert any("count must be an integer of at least 1" in m for m in bad)


def test_limits_are_validated_and_settable():
    assert Limits(n_max=80, time_limit_s=120).n_max == 80
    with pytest.raises(ValueError, match="time_limit_s must be positive"):
        Limits(time_limit_s=0)
    from app.__main__ import parser

    a = parser().parse_args(["--max-n", "60", "--time-limit", "90", "--max-sweep-points", "400"])
    assert (a.n_max, a.time_limit_s, a.sweep_points_max) == (60, 90.0, 400)


def test_result_cache_bounds_and_expiry():
    cache = ResultCache(small=3, budget=300_000, idle=0.05)
    for i in range(5):
        cache.put(f"s{i}", i)
    assert "s0" not in cache and "s1" not in cache and cache.get("s4") == 4
    big = b"x" * 100_000
    for i in range(4):
        cache.put(f"b{i}", big)
    assert cache.large_bytes <= 300_000 and "b0" not in cache
    time.sleep(0.06)
    assert cache.expire() == 3 and cache.large_bytes == 0


@pytest.fixture(scope="module")
def engine():
    eng = Engine(workers=1)
    eng.start()
    yield eng
    eng.cluster.close()


async def _settled(engine, timeout: float = 5.0) -> None:
    """Until the engine has released every finished computation (RELEASE_DELAY after its last
    request), so that nothing of this test is left in flight for the next one."""
    for _ in range(int(timeout / 0.02)):
        if engine.pending() == 0:
            return
        await asyncio.sleep(0.02)


async def _close(engine) -> None:
    await _settled(engine)
    await engine.client.close()
    engine.client = engine._connecting = None


def test_engine_runs_a_task_on_the_worker_asked_for_or_on_another(engine):
    """``compute(..., worker=address)``: the streamlines go to the worker whose caches hold the field's
    mode shape (the address a field task reports); an address that is gone does not block the task."""
    from app import tasks

    async def main():
        await engine.connect()
        here = await engine.compute("where-1", tasks.worker_address, priority=FOREGROUND)
        assert here is not None and here.startswith("tcp://")
        again = await engine.compute("where-2", tasks.worker_address, priority=FOREGROUND, worker=here)
        assert again == here
        gone = await asyncio.wait_for(engine.compute("where-3", tasks.worker_address, priority=FOREGROUND,
                                                     worker="tcp://127.0.0.1:9"), 30)
        assert gone == here                  # the only worker there is
        assert tasks.worker_address() is None   # outside a worker
        await _close(engine)

    run(main)


def test_a_first_request_for_fewer_roots_is_warm_started_from_more(engine):
    """The default page's roots are solved 3 per n at start-up and a page's first request asks for
    1: any session's last certified solve with more roots is the warm start (it was a cold search)."""
    async def main():
        ns = [4, 6]
        assert all(engine.shared_guesses("outer", "elastic", n, 1) is None for n in ns)
        p = PRESETS["paper"].replace(eta2=0.0131)
        more = await engine.modes_many(p, "outer", "elastic", ns, 3, FOREGROUND)
        assert all(engine.shared_guesses("outer", "elastic", n, 1) == more[n].guesses() for n in ns)
        q = p.replace(eta2=0.01311)
        out = await engine.modes_many(q, "outer", "elastic", ns, 1, FOREGROUND)
        for n in ns:
            cold = find_modes(q, "outer", "elastic", n, 1, high_precision=False)
            assert out[n].certified and out[n].evaluations < cold.evaluations / 10   # a circle, a polish
            z, ref = out[n].modes[0].Omega, cold.modes[0].Omega
            assert abs(z - ref) <= 1e-12 * abs(ref)
        await _close(engine)

    run(main)


def test_engine_solves_many_n_in_one_task_per_worker_and_caches_each(engine):
    async def main():
        p = PRESETS["paper"].replace(eta2=0.0123)   # nothing cached
        before = engine.submitted
        out = await engine.modes_many(p, "both", "rigid", [0, 1, 2, 3], 1, FOREGROUND)
        assert engine.submitted == before + engine.worker_count()  # not one task per n
        assert sorted(out) == [0, 1, 2, 3] and all(ms.certified for ms in out.values())
        for n in range(4):   # the same roots as one n at a time, each cached on its own
            assert engine.cached_modes(p, "both", "rigid", n, 1) is out[n]
            ref = find_modes(p, "both", "rigid", n, 1, high_precision=False)
            assert abs(out[n].modes[0].Omega - ref.modes[0].Omega) <= 1e-12 * abs(ref.modes[0].Omega)
        n = engine.submitted
        again = await engine.modes_many(p, "both", "rigid", [2, 3], 1, FOREGROUND)
        assert engine.submitted == n and again[2] is out[2]
        await _close(engine)

    run(main)


def test_engine_shares_one_computation_between_sessions(engine):
    async def main():
        key = work_key("test-share", time.time())
        before = engine.submitted
        a, b = await asyncio.gather(engine.compute(key, time.sleep, 0.2),
                                    engine.compute(key, time.sleep, 0.2))
        assert engine.submitted == before + 1  # two sessions, one computation
        assert a is None and b is None
        p = PRESETS["paper"]
        ms1, ms2 = await asyncio.gather(engine.modes(p, "both", "rigid", 2, 1, FOREGROUND),
                                        engine.modes(p, "both", "rigid", 2, 1, FOREGROUND))
        assert ms1 is ms2 and abs(ms1.modes[0].abs_nd - 0.0406665) < 1e-6
        n = engine.submitted
        await engine.modes(p, "both", "rigid", 2, 1, FOREGROUND)  # cached: no new computation
        assert engine.submitted == n
        await _settled(engine)
        assert engine.pending() == 0
        await _close(engine)

    run(main)


def test_engine_runs_foreground_before_queued_background_and_drops_unwanted_work(engine):
    async def main():
        tag = time.time()
        try:
            # connected, and the worker past its start-up, before the timing starts (the client of
            # the previous test is closed: reconnecting took > 0.2 s and the 'busy' task came last)
            await engine.compute(work_key("ready", tag), time.time)
            busy = asyncio.ensure_future(engine.compute(work_key("busy", tag), time.sleep, 0.6))
            await asyncio.sleep(0.2)  # the only worker is busy
            background = [asyncio.ensure_future(engine.compute(work_key("bg", tag, i), time.time,
                                                               priority=BACKGROUND - i)) for i in range(3)]
            await asyncio.sleep(0.05)
            foreground = asyncio.ensure_future(engine.compute(work_key("fg", tag), time.time,
                                                              priority=FOREGROUND))
            unwanted = asyncio.ensure_future(engine.compute(work_key("gone", tag), time.sleep, 5.0))
            await asyncio.sleep(0.05)
            unwanted.cancel()  # its session went away while it was queued
            t_fg = await foreground
            t_bg = await asyncio.gather(*background)
            await busy
            assert t_fg < min(t_bg)
            assert t_bg == sorted(t_bg)  # ranked background: first units first
            await asyncio.sleep(0.3)
            assert engine.pending() == 0  # nothing held once nobody waits
            started = time.time()
            await engine.compute(work_key("after", tag), time.time)
            assert time.time() - started < 2.0  # the cancelled 5 s task never ran
        finally:
            await _close(engine)   # a failure here must not leave a broken client to the next test

    run(main)


def test_engine_recomputes_a_key_given_up_moments_ago(engine):
    """A request superseded and asked for again right after its future was released (every
    session stepping a slider to the same value) gets its result: no reused Dask key is lost."""
    async def main():
        tag = time.time()
        for i in range(4):
            key = work_key("again", tag, i)
            first = asyncio.ensure_future(engine.compute(key, time.sleep, 0.3))
            await asyncio.sleep(0.1)
            first.cancel()
            await asyncio.sleep(0.06 + 0.02 * i)  # around the release delay
            assert await asyncio.wait_for(engine.compute(key, time.sleep, 0.3), 10) is None
        await asyncio.sleep(0.2)
        await _close(engine)

    run(main)


def test_engine_survives_requests_cancelled_while_results_arrive(engine):
    """Requests shared by several sessions and cancelled at any moment, also while Dask gathers
    their results: later requests still get theirs."""
    import random

    async def main():
        rng = random.Random(3)
        tag = time.time()
        for round_ in range(12):
            keys = [work_key("race", tag, round_, i) for i in range(16)]
            waiters = [asyncio.ensure_future(engine.compute(k, bytes, 400_000 + i, priority=FOREGROUND))
                       for i, k in enumerate(keys) for _ in range(3)]  # three sessions per result
            await asyncio.sleep(0.02 + rng.random() * 0.1)
            for w in rng.sample(waiters, len(waiters) // 2):
                w.cancel()
            await asyncio.gather(*waiters, return_exceptions=True)
        fresh = [engine.compute(work_key("after-race", tag, i), bytes, i) for i in range(12)]
        assert await asyncio.wait_for(asyncio.gather(*fresh), 20) == [bytes(i) for i in range(12)]
        await asyncio.sleep(0.2)
        await _close(engine)

    run(main)


def _fail(message: str):
    raise ValueError(message)


class _LostLane:
    """Stands in for a lane whose worker has gone: every call fails in Dask, not in the work."""

    def run(self, fn, args):
        async def lost():
            raise OSError("connection to the worker closed")
        return lost()


def test_foreground_work_takes_the_fast_lane_beside_a_busy_worker(engine):
    """A foreground unit of work goes to an idle lane (a Dask actor, client to worker) and runs at
    once beside a background task holding the worker's only thread, instead of after it; the work's
    own exceptions come through as they are; a busy lane sends the next one through the scheduler."""
    async def main():
        tag = time.time()
        try:
            await engine.connect()
            assert engine.lanes() == 1   # the one worker
            busy = asyncio.ensure_future(engine.compute(work_key("busy", tag), time.sleep, 1.0))
            await asyncio.sleep(0.3)      # the worker's thread is taken
            calls = engine.lane_calls
            started = time.perf_counter()
            p = PRESETS["paper"].replace(eta2=0.01234)
            ms = await engine.modes(p, "both", "rigid", 2, 1, FOREGROUND)
            assert time.perf_counter() - started < 0.5 and not busy.done()   # did not wait for it
            assert engine.lane_calls == calls + 1
            ref = find_modes(p, "both", "rigid", 2, 1, high_precision=False)
            assert abs(ms.modes[0].Omega - ref.modes[0].Omega) <= 1e-12 * abs(ref.modes[0].Omega)
            assert engine.cached_modes(p, "both", "rigid", 2, 1) is ms
            with pytest.raises(ValueError, match="not a number"):
                await engine.compute(work_key("fails", tag), _fail, "not a number", priority=FOREGROUND)
            # background work never takes a lane
            calls = engine.lane_calls
            await engine.compute(work_key("bg", tag), time.time, priority=BACKGROUND)
            assert engine.lane_calls == calls
            # a lane busy: through the scheduler (queued behind the busy task)
            slow = asyncio.ensure_future(engine.compute(work_key("slow", tag), time.sleep, 0.4,
                                                        priority=FOREGROUND))
            await asyncio.sleep(0.05)
            calls, submitted = engine.lane_calls, engine.submitted
            assert await engine.compute(work_key("queued", tag), time.time, priority=FOREGROUND) > 0
            assert engine.lane_calls == calls and engine.submitted == submitted + 1
            await asyncio.gather(slow, busy)
        finally:
            await _close(engine)

    run(main)


def test_a_lost_lane_falls_back_to_the_scheduler_and_is_reopened(engine):
    """A lane whose worker is gone (the call itself fails) does not fail the work: it goes through
    the scheduler, the lane is closed, and the housekeeping opens a new one."""
    async def main():
        tag = time.time()
        try:
            await engine.connect()
            (address, lane), = engine._lanes.items()
            lane.actor = _LostLane()
            assert await engine.compute(work_key("after-loss", tag), abs, -3, priority=FOREGROUND) == 3
            assert engine.lanes() == 0
            engine.housekeeping()
            for _ in range(100):
                if engine.lanes():
                    break
                await asyncio.sleep(0.05)
            assert list(engine._lanes) == [address]
            calls = engine.lane_calls
            assert await engine.compute(work_key("reopened", tag), abs, -4, priority=FOREGROUND) == 4
            assert engine.lane_calls == calls + 1
        finally:
            await _close(engine)

    run(main)


def test_selected_root_is_refined_in_the_background_when_its_estimate_needs_it(monkeypatch):
    """Both fluids, elastic vessel 0.5 um thick past a 0.1 um gap, n = 2: the lowest root (the slow
    squeeze-film mode, Omega = 7.2e-7 j) has a double-precision estimate of ~2e-10, above what a
    table needs; it is shown at once and then replaced by its mpmath polish."""
    async def main():
        engine = GatedEngine()
        gap = {"vessel": "elastic", "nmin": "2", "nmax": "2", "a3": "5.6e-6", "a4": "6.1e-6"}
        ex, onload = explorer(engine, gap, monkeypatch)
        onload[0]()
        engine.release()
        for _ in range(3000):
            await asyncio.sleep(0.01)
            m = ex.selected_mode()
            if m is not None and m.precision.startswith("mp"):
                break
        m = ex.selected_mode()
        assert m.precision.startswith("mp") and m.error_estimate < 1e-15
        refine_calls = [c for c in engine.calls if isinstance(c[0], str) and c[0].startswith("refine")]
        assert len(refine_calls) == 1 and refine_calls[0][1] == BACKGROUND
        assert "mpmath" in ex.readout.panel.object
        assert "refine" not in ex.status.messages   # the progress message is gone

    run(main)


def test_a_drag_shows_intermediate_spectra(monkeypatch):
    """A slider drag: the live solve in flight is not cancelled by the next position; it is shown,
    then the newest position is solved (the ones in between are skipped)."""

    class StepEngine(GatedEngine):
        """Every computation at one position (the ring radius a1) waits for that position's event."""

        def __init__(self):
            super().__init__()
            self.steps: list[tuple[float, asyncio.Event]] = []

        def position(self, params) -> asyncio.Event:
            for a1, event in self.steps:
                if a1 == params.a1:
                    return event
            self.steps.append((params.a1, asyncio.Event()))
            return self.steps[-1][1]

        async def modes(self, params, case, vessel, n, count, priority, guesses=None):
            try:
                await self.position(params).wait()
            except asyncio.CancelledError:
                self.cancelled += 1
                raise
            return find_modes(params, case, vessel, n, count, high_precision=False)

        async def modes_many(self, params, case, vessel, ns, count, priority, guesses=None, tasks=None):
            try:
                await self.position(params).wait()
            except asyncio.CancelledError:
                self.cancelled += 1
                raise
            return {n: find_modes(params, case, vessel, n, count, high_precision=False) for n in ns}

    async def main():
        engine = StepEngine()
        ex, onload = explorer(engine, monkeypatch=monkeypatch)
        onload[0]()
        await settle()
        engine.steps[-1][1].set()                       # the page's first spectrum
        for _ in range(200):
            await asyncio.sleep(0.01)
            if ex.shown is not None and not ex.shown.partial and not ex.jobs.running("spectrum"):
                break
        first = len(engine.steps)
        ex.state.a1_um = 5.1                            # a drag: the first position cancels the page's
        await settle()                                  # background roots ...
        cancelled = engine.cancelled
        for a1 in (5.2, 5.3):                           # ... the next two, one tick apart, cancel nothing
            ex.state.a1_um = a1
            await settle()
        assert len(engine.steps) == first + 1 and engine.cancelled == cancelled  # 5.1 still in flight
        engine.steps[-1][1].set()
        for _ in range(200):
            await asyncio.sleep(0.01)
            if len(engine.steps) == first + 2:
                break
        assert ex.shown.live and ex.shown.params.a1 == pytest.approx(5.1e-6)  # shown ...
        assert engine.steps[-1][0] == pytest.approx(5.3e-6)                  # ... then the newest
        engine.steps[-1][1].set()
        for _ in range(200):
            await asyncio.sleep(0.01)
            if ex.shown.params.a1 == pytest.approx(5.3e-6):
                break
        assert ex.shown.params.a1 == pytest.approx(5.3e-6) and engine.cancelled == cancelled
        ex._destroyed(None)

    run(main)


def test_a_key_press_is_solved_once(monkeypatch):
    """A key press on a slider sends its value, then its release ~30 ms later: the live solve of the
    value is the committed request's first phase, which follows it in the same job (nothing is
    cancelled, no root is solved twice)."""

    class Caching(GatedEngine):
        """Caches root sets per (a1, n, count), as the engine does."""

        def __init__(self):
            super().__init__()
            self.solved: list[tuple[float, int, int]] = []
            self.live_groups = 0
            self.cache: dict = {}

        async def modes_many(self, params, case, vessel, ns, count, priority, guesses=None, tasks=None):
            self.live_groups += tasks == 1               # the drag's groups ask for one task each
            out = {}
            for n in ns:
                key = (params.a1, n, count)
                if key not in self.cache:
                    await asyncio.sleep(0.02)
                    self.solved.append(key)
                    self.cache[key] = find_modes(params, case, vessel, n, count, high_precision=False)
                out[n] = self.cache[key]
            return out

    async def main():
        engine = Caching()
        engine.release()
        ex = await shown_page(engine, monkeypatch)
        cancelled = engine.cancelled
        ex.state.a1_um = 5.1                            # the value ...
        await asyncio.sleep(0.03)
        ex.state.param.trigger("commit")                # ... and the release of one key press
        for _ in range(300):
            await asyncio.sleep(0.01)
            if (ex.shown.params.a1 == pytest.approx(5.1e-6) and not ex.shown.live
                    and not ex.jobs.running("spectrum")):
                break
        assert ex.shown.params.a1 == pytest.approx(5.1e-6) and not ex.shown.live  # committed, shown
        assert engine.live_groups > 0 and engine.cancelled == cancelled
        at = [key for key in engine.solved if key[0] == pytest.approx(5.1e-6) and key[2] == 1]
        assert len(at) == len(set(at)) == len(ex.shown.ns)   # every n once
        ex._destroyed(None)

    run(main)


def test_a_drag_redraws_each_group_as_it_is_solved(monkeypatch):
    """During a drag the n are solved in groups, each one task at a time: the spectrum is redrawn
    as soon as one group has the new position's roots, the other n keeping the previous ones."""

    class Groups(GatedEngine):
        def __init__(self):
            super().__init__()
            self.groups: dict[tuple[int, ...], asyncio.Event] = {}
            self.tasks: list[int | None] = []

        async def modes_many(self, params, case, vessel, ns, count, priority, guesses=None, tasks=None):
            if abs(params.a1 - 5.2e-6) < 1e-12:        # the drag's position: one gate per group
                self.tasks.append(tasks)
                await self.groups.setdefault(tuple(ns), asyncio.Event()).wait()
            return {n: find_modes(params, case, vessel, n, count, high_precision=False) for n in ns}

    async def main():
        engine = Groups()
        engine.release()
        ex = await shown_page(engine, monkeypatch)
        before = dict(ex.spectra[ex.shown.case])
        ns = sorted(before)
        PAPER_A1 = ex.shown.params.a1
        ex.state.a1_um = 5.2                            # a live position
        for _ in range(100):
            await asyncio.sleep(0.01)
            if len(engine.groups) == 1 + min(len(ns) - 1, 4):
                break
        groups = sorted(engine.groups)                  # the selected n, then two per worker, one task each
        assert sorted(n for g in groups for n in g) == ns and len(groups) == 1 + min(len(ns) - 1, 4)
        assert (ex.state.n,) in groups
        assert set(engine.tasks) == {1}
        selected = (ex.state.n,)
        other = next(g for g in groups if ex.state.n not in g)
        engine.groups[other].set()                      # one group is solved
        for _ in range(100):
            await asyncio.sleep(0.01)
            if ex.spectra[ex.shown.case][other[0]] is not before[other[0]]:
                break
        shown = ex.spectra[ex.shown.case]
        assert all(shown[n] is not before[n] for n in other)            # the new position's roots
        assert shown[other[0]].modes[0].Omega != before[other[0]].modes[0].Omega
        assert all(shown[n] is before[n] for g in groups if g != other for n in g)  # the previous ones
        # the position shown is the selected n's (the readout and the field use it with its roots)
        assert ex.shown.params.a1 == pytest.approx(PAPER_A1)
        engine.groups[selected].set()
        for _ in range(100):
            await asyncio.sleep(0.01)
            if ex.shown.params.a1 == pytest.approx(5.2e-6):
                break
        assert ex.shown.params.a1 == pytest.approx(5.2e-6)
        groups = [g for g in groups if g not in (selected, other)]
        for g in groups:
            engine.groups[g].set()
        for _ in range(200):
            await asyncio.sleep(0.01)
            if all(ex.spectra[ex.shown.case][n] is not before[n] for n in ns):
                break
        assert all(ex.spectra[ex.shown.case][n] is not before[n] for n in ns)
        ex._destroyed(None)

    run(main)


def test_a_drag_solves_the_selected_n_before_the_others(monkeypatch):
    """The selected n's live solve gets the workers to itself: the other n are submitted once it
    is solved (and the field job it may start), or LIVE_HEAD_START_S later if it is slow."""
    from app import session

    class Order(GatedEngine):
        def __init__(self):
            super().__init__()
            self.submitted: list[tuple[tuple[int, ...], float]] = []
            self.fields: list[tuple[str, float]] = []      # (task, time done)
            self.head = asyncio.Event()

        async def compute(self, key, fn, *args, priority=BACKGROUND, worker=None):
            await asyncio.sleep(0.1)                        # a field takes a while on a worker
            out = await super().compute(key, fn, *args, priority=priority, worker=worker)
            self.fields.append((fn.__name__, time.perf_counter()))
            return out

        async def modes_many(self, params, case, vessel, ns, count, priority, guesses=None, tasks=None):
            if params.a1 > 5.15e-6:                     # the test's positions
                self.submitted.append((tuple(ns), time.perf_counter()))
                if len(ns) == 1:
                    await self.head.wait()
            return {n: find_modes(params, case, vessel, n, count, high_precision=False) for n in ns}

    async def main():
        engine = Order()
        engine.release()
        ex = await shown_page(engine, monkeypatch)
        ex.state.a1_um = 5.2                            # a live position
        for _ in range(500):   # under load the submission can take a while
            await asyncio.sleep(0.01)
            if engine.submitted:
                break
        await asyncio.sleep(0.05)
        assert [g for g, _ in engine.submitted] == [(ex.state.n,)]     # the selected n alone
        t = time.perf_counter()
        engine.head.set()
        for _ in range(500):   # under load a solve can take a while
            await asyncio.sleep(0.01)
            if len(engine.submitted) > 1:
                break
        assert len(engine.submitted) > 1
        assert engine.submitted[1][1] - t < 0.5 * session.LIVE_HEAD_START_S   # at once, not on time-out
        for _ in range(500):   # that drag's job done: its other n solved (under load, a while)
            await asyncio.sleep(0.01)
            if not ex.jobs.running("spectrum"):
                break
        # a slow selected n holds the others back at most LIVE_HEAD_START_S
        engine.head.clear()
        engine.submitted.clear()
        ex.state.a1_um = 5.1
        ex.state.a1_um = 5.2
        for _ in range(500):   # under load a solve can take a while
            await asyncio.sleep(0.01)
            if len(engine.submitted) > 1:
                break
        assert len(engine.submitted) > 1
        assert engine.submitted[1][1] - engine.submitted[0][1] >= 0.9 * session.LIVE_HEAD_START_S
        engine.head.set()
        # a key press (its value, then its release there): the selected mode's field before the others
        await asyncio.sleep(0.3)
        engine.submitted.clear()
        engine.head.clear()
        ex.state.a1_um = 5.25
        await asyncio.sleep(0.03)
        ex.state.param.trigger("commit")               # released before the selected n is solved
        await asyncio.sleep(0.02)
        engine.head.set()
        for _ in range(300):
            await asyncio.sleep(0.01)
            if len(engine.submitted) > 1:
                break
        field = [t for name, t in engine.fields if t > engine.submitted[0][1]]
        assert field and len(engine.submitted) > 1
        assert field[0] <= engine.submitted[1][1]          # the field was done before the others began
        ex._destroyed(None)

    run(main)



def test_a_drag_position_that_arrives_as_a_live_job_ends_is_solved_for_every_n(monkeypatch):
    """A live job whose selected n is solved while the other n are still running: a new position
    that arrives then is picked up by the others' solves in flight, and once they end the job
    solves it for the selected n too (it used to end there: the selected n kept the previous
    position until the next input)."""

    class Others(GatedEngine):
        def __init__(self):
            super().__init__()
            self.others = asyncio.Event()
            self.selected = None
            self.solved: list[tuple[tuple[int, ...], float]] = []   # (ns, a1) of each live solve

        async def modes_many(self, params, case, vessel, ns, count, priority, guesses=None, tasks=None):
            if params.a1 > 5.15e-6 and self.selected not in ns:
                await self.others.wait()
            if params.a1 > 5.15e-6:
                self.solved.append((tuple(ns), params.a1))
            return {n: find_modes(params, case, vessel, n, count, high_precision=False) for n in ns}

    async def main():
        engine = Others()
        engine.release()
        ex = await shown_page(engine, monkeypatch)
        selected = engine.selected = ex.state.n
        ex.state.a1_um = 5.2                             # a live position
        for _ in range(500):
            await asyncio.sleep(0.01)
            if ((selected,), 5.2e-6) in [(g, round(a, 12)) for g, a in engine.solved]:
                break
        await asyncio.sleep(0.3)                          # the others wait at the gate
        ex.state.a1_um = 5.3                              # the next position, the job still running
        await asyncio.sleep(0.05)
        engine.others.set()
        for _ in range(500):
            await asyncio.sleep(0.01)
            if any(selected in g and round(a, 12) == 5.3e-6 for g, a in engine.solved):
                break
        assert any(selected in g and round(a, 12) == 5.3e-6 for g, a in engine.solved), engine.solved
        for _ in range(300):
            await asyncio.sleep(0.01)
            if not ex.jobs.running("spectrum"):
                break
        assert ex.shown.params.a1 == pytest.approx(5.3e-6)
        ex._destroyed(None)

    run(main)

def test_the_field_is_shown_before_its_streamlines(monkeypatch):
    """The field view in two steps: the field, then its streamlines (their own task).  A new mode's
    field clears the old mode's streamlines at once; another quantity keeps them (not recomputed);
    another phase keeps them until the new ones arrive."""
    import param

    from app import tasks

    class StreamGate(GatedEngine):
        def __init__(self):
            super().__init__()
            self.streams = asyncio.Event()
            self.release()

        async def compute(self, key, fn, *args, priority=BACKGROUND, worker=None):
            self.calls.append((fn.__name__, priority))
            if fn is tasks.stream_data:
                await self.streams.wait()
            return fn(*args)

    async def until(condition, steps=500):
        for _ in range(steps):
            if condition():
                return
            await asyncio.sleep(0.01)
        raise AssertionError("condition not reached")

    async def main():
        engine = StreamGate()
        ex = await shown_page(engine, monkeypatch, {"n": "1", "index": "1"})   # an oscillating mode
        field = ex.extras.field
        lines = lambda: len(field.stream_src.data["x"])  # noqa: E731
        streams = lambda: [c for c in engine.calls if c[0] == "stream_data"]  # noqa: E731
        await until(lambda: field._data is not None and streams())
        assert lines() == 0 and str(ex.selected_mode().n) in field.caption.object   # field first
        assert streams()[0][1] == FOREGROUND
        engine.streams.set()
        await until(lambda: lines() > 0)
        drawn = field.stream_src.data["x"]
        engine.streams.clear()
        before = len(streams())
        ex.state.quantity = "vorticity"                     # same mode and phase: kept, not recomputed
        await until(lambda: field._data["quantity"] == "vorticity")
        await settle()
        assert len(streams()) == before and field.stream_src.data["x"] is drawn
        field.phase.value = 1.0                             # same mode, another phase (released)
        with param.edit_constant(field.phase):
            field.phase.value_throttled = 1.0
        await until(lambda: field._data["phase"] == 1.0 and len(streams()) > before)
        assert field.stream_src.data["x"] is drawn          # the old ones until the new arrive
        engine.streams.set()
        await until(lambda: field.stream_src.data["x"] is not drawn)
        assert lines() > 0
        engine.streams.clear()
        ex.state.n = 2                                      # another mode: cleared with its field
        await until(lambda: field._data["n"] == 2)
        assert lines() == 0
        engine.streams.set()
        await until(lambda: lines() > 0)
        ex.jobs.close()

    run(main)


def test_the_complex_plane_and_the_field_join_the_page_after_its_first_spectrum(monkeypatch):
    """A new session's first page holds the readout, the spectrum and the sidebar; the complex
    plane and the visible tab's view (~40 % of the page's models) follow its first spectrum, or
    come when the solves fail as well."""

    class FailingEngine(GatedEngine):
        async def modes(self, *args, **kwargs):
            raise RuntimeError("no workers")

    async def main():
        engine = GatedEngine()
        ex, onload = explorer(engine, {}, monkeypatch)
        field_slot = ex._tab_slots["field"]
        assert ex.plane.panel not in ex._plane_slot.objects and field_slot.objects == [ex._waiting]
        onload[0]()
        await asyncio.sleep(0.1)
        assert not ex._page_complete                                   # the solves wait at the gate
        engine.release()
        for _ in range(200):
            if ex._page_complete:
                break
            await asyncio.sleep(0.05)
        assert ex.shown is not None
        assert ex._plane_slot.objects == [ex.plane.panel] and field_slot.objects == [ex.extras.panel("field")]
        ex._destroyed(None)

        ex, onload = explorer(FailingEngine(), {}, monkeypatch)
        onload[0]()
        for _ in range(100):
            if ex._page_complete:
                break
            await asyncio.sleep(0.05)
        assert ex._plane_slot.objects == [ex.plane.panel] and "no workers" in ex.status.panel.object
        ex._destroyed(None)

    run(main)


def test_deferred_page_work_runs_one_session_at_a_time_with_pauses_between():
    """Thirty pages completing at once held the event loop ~4.5 s in one stretch and a key press
    in any session waited behind them (light classroom step p95 2.2 s): the deferred work of all
    sessions goes through one queue, one item per tick with a pause after it, so other callbacks
    run in between; a closed session's item is skipped and a failing one does not stop the queue."""
    from bokeh.document import Document

    import app.jobs as jobs_module

    class Doc(Document):  # a server document: next-tick callbacks on the running loop
        session_context = object()

        def add_next_tick_callback(self, cb):
            asyncio.get_running_loop().call_soon(cb)

    async def main():
        loop = asyncio.get_running_loop()
        ran: list[tuple[str, float]] = []
        others: list[float] = []

        def item(label):
            def fn():
                if label == "fails":
                    raise RuntimeError("a view failed")
                t = time.perf_counter()
                while time.perf_counter() - t < 0.05:   # ~a third of a page's views on the loop
                    pass
                ran.append((label, t))
            return fn

        sessions = [SessionJobs(Doc()) for _ in range(5)]
        for jobs, label in zip(sessions, ("a", "fails", "closed", "b", "c")):
            jobs.apply_deferred("page", item(label))
        sessions[2].close()

        async def key_presses():   # another session's input, every 10 ms
            for _ in range(40):
                others.append(time.perf_counter())
                await asyncio.sleep(0.01)

        await asyncio.gather(key_presses(), asyncio.sleep(0.7))
        assert [label for label, _ in ran] == ["a", "b", "c"]
        starts = [t for _, t in ran]
        assert all(b - a >= 0.05 + jobs_module.DEFERRED_PAUSE * 0.9 for a, b in zip(starts, starts[1:]))
        # the other session's callbacks ran between the items, never waiting for more than one
        # (three items back to back would hold them 0.15 s)
        assert max(b - a for a, b in zip(others, others[1:])) < 0.05 + 0.04
        assert loop.is_running()

    run(main)


def test_deferred_page_work_waits_while_sessions_have_input(monkeypatch):
    """While any session receives inputs (30 students stepping a slider), the queue holds the
    remaining pages back (they cost the loop ~150 ms each and every step would wait behind one),
    and completes them once inputs pause, or after DEFERRED_MAX_WAIT at the latest."""
    from bokeh.document import Document

    import app.jobs as jobs_module

    monkeypatch.setattr(jobs_module, "DEFERRED_QUIET", 0.15)

    class Doc(Document):
        session_context = object()

        def add_next_tick_callback(self, cb):
            asyncio.get_running_loop().call_soon(cb)

    async def main():
        ran: list[float] = []
        jobs = SessionJobs(Doc())
        jobs_module.note_input()
        jobs.apply_deferred("page", lambda: ran.append(time.perf_counter()))
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 0.4:   # inputs every 50 ms for 0.4 s
            jobs_module.note_input()
            last = time.perf_counter()
            await asyncio.sleep(0.05)
        assert ran == []
        await asyncio.sleep(0.4)
        assert len(ran) == 1 and ran[0] - last >= 0.15 * 0.9

        monkeypatch.setattr(jobs_module, "DEFERRED_MAX_WAIT", 0.2)
        jobs.apply_deferred("page", lambda: ran.append(time.perf_counter()))
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 0.5:   # inputs that never pause
            jobs_module.note_input()
            await asyncio.sleep(0.02)
        assert len(ran) == 2 and 0.2 * 0.9 <= ran[1] - t0 < 0.45

    run(main)


ROOMY_PROBE = """
import resource, numpy as np
from app.engine import roomy_heap

def faults(repeat=20):
    def step():   # two 400 kB arrays at once (above glibc's 128 kB mmap threshold), then freed
        a = np.empty(51200)
        a[:] = 1.0
        b = 2 * a
        del a, b
    step()
    start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(repeat):
        step()
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start

outside = faults()
with roomy_heap():
    inside = faults()
after = faults()
print(outside, inside, after)
"""


@pytest.mark.parametrize("dask_env", [True, False])
def test_a_field_task_reuses_its_heap_in_a_worker_and_nothing_changes_elsewhere(dask_env):
    """Dask's MALLOC_TRIM_THRESHOLD_ makes every array above 128 kB a fresh mmap, page-faulted in on
    each use; inside roomy_heap() (the field tasks) such arrays come from the heap and are reused,
    and the thresholds are back when it ends.  Without that variable (not a Dask worker) it does
    nothing."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    if dask_env:
        env["MALLOC_TRIM_THRESHOLD_"] = "65536"
    out = subprocess.run([sys.executable, "-c", ROOMY_PROBE], env=env, capture_output=True, text=True,
                         check=True, cwd=os.path.dirname(os.path.dirname(__file__)))
    outside, inside, after = map(int, out.stdout.split())
    # 20 steps of 2 arrays of 100 pages each
    if dask_env:
        assert outside > 2000 and after > 2000   # each array a fresh mmap, before and after
        assert inside < 100                      # reused from the heap, not faulted in again
    else:   # no change: as glibc's own thresholds do it (this pattern is trimmed and regrown)
        assert abs(inside - outside) < 0.2 * max(outside, 100)


def test_a_websocket_takes_the_spare_page_with_its_urls_query_values():
    """app.spare hands its page only to a websocket, with the query values of its page (carried in
    the token), or of a Bokeh client's own URL where the token has none (as Bokeh reads them)."""
    from bokeh.util.token import generate_jwt_token, generate_session_id

    from app.spare import _page_payload

    class Request:
        def __init__(self, path: str, arguments: dict) -> None:
            self.path, self.arguments, self.cookies, self.headers = path, arguments, {}, {}

    def token(**payload) -> str:
        return generate_jwt_token(generate_session_id(), extra_payload=payload)

    def values(request, token):
        found = _page_payload(request, token)
        return None if found is None else found[1]

    assert values(Request("/ws", {}), token(arguments={})) == {}
    assert values(Request("/ws", {}), token()) == {}
    assert values(Request("/ws", {"bokeh-session-id": [b"x"]}), token()) == {}
    assert values(Request("/ws", {}), token(arguments={"n": [b"3"]})) == {"n": "3"}
    assert values(Request("/ws", {}), token(arguments={"n": ["2", "3"]})) == {"n": "3"}   # the last
    assert values(Request("/ws", {"eta2": [b"0.002"]}), token()) == {"eta2": "0.002"}
    assert values(Request("/", {}), token()) is None   # a GET's session
    assert values(Request("/ws", {}), None) is None
    assert values(None, token()) is None


def test_a_spare_page_that_failed_to_take_a_url_is_discarded():
    """Should taking a URL's values raise, the half-changed spare is never handed over: it is
    dropped (Bokeh's path builds the page), its document destroyed and its session hooks run (Panel
    then forgets its views), as Bokeh discards a session."""
    from bokeh.document import Document
    from bokeh.models import Div
    from tornado.ioloop import IOLoop

    from app.spare import SparePage

    destroyed: list = []

    class Application:
        async def on_session_destroyed(self, session_context) -> None:
            destroyed.append(session_context)

    class Context:
        _application = Application()

        async def create_session_if_needed(self, *args):
            raise AssertionError("not called here")

    class Broken:
        def adopt(self, args):
            raise RuntimeError("a view failed")

    async def main():
        page = SparePage(Context(), io_loop=IOLoop.current())
        doc, session_context = Document(), object()
        doc.add_root(Div(text="the spare page"))
        page.spare = (doc, session_context, Broken())
        assert page._adopted({}) is True          # the default URL: nothing to take
        assert not page._adopted({"eta2": "0.002"})
        assert page.spare is None
        for _ in range(20):
            await asyncio.sleep(0.01)
        assert destroyed == [session_context] and not hasattr(doc, "_roots")

    run(main)


def test_the_spare_page_is_built_once_at_a_time():
    """A spare page's build awaits Panel's session hooks: a second build asked for meanwhile (the
    start-up's and the idle timer's) does nothing, so no built page is thrown away."""
    from app.spare import SparePage

    class Application:
        built = 0

        async def on_session_created(self, session_context) -> None:
            await asyncio.sleep(0.05)

        def initialize_document(self, doc) -> None:
            Application.built += 1

    class Context:
        _sessions: dict = {}
        _pending_sessions: dict = {}
        server_context = None
        _logout_url = None
        _application = Application()

        async def create_session_if_needed(self, *args):
            raise AssertionError("not called here")

    async def main():
        page = SparePage(Context(), io_loop=None)
        assert await asyncio.gather(page.build(), page.try_build(), page.build()) == [None, True, None]
        assert Application.built == 1 and page.built == 1 and page.spare is not None
        await page.build()   # one is ready: nothing more
        assert Application.built == 1

    run(main)
