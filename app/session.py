"""One browser session: the state, its views and the background jobs that connect them."""

from __future__ import annotations

import asyncio
import time
import weakref
from dataclasses import dataclass, replace

import panel as pn

from solver.budget import ComputationTimeout
from solver.params import PRESETS, ParameterError, Parameters

from . import tasks
from .engine import BACKGROUND, FOREGROUND, Engine, work_key
from .jobs import SessionJobs, note_input
from .limits import Limits
from .sidebar import build_sidebar, settle_sliders
from .state import TABS, ExplorerState, apply_parameters, copy_state, from_query, to_query
from .trace import trace
from .views.complex_plane import HEIGHT as PLANE_HEIGHT
from .views.complex_plane import ComplexPlaneView
from .views.extras import TAB_TITLES
from .views.readout import ReadoutView, StatusView
from .views.roots import RootsView
from .views.spectrum import SpectrumView

try:
    from solver import fields as _fields
except ImportError:  # the field module is optional: the views say so
    _fields = None

SPECTRUM_INPUTS = [
    "case",
    "stack",
    "vessel",
    "n_min",
    "n_max",
    "count",
    "overlay",
    "eta_linked",
    "incompressible",
    "a1_um",
    "ring_um",
    "gap_um",
    "vessel_um",
    "log_E1",
    "log_E2",
    "rho_s1",
    "rho_s2",
    "poisson1",
    "poisson2",
    "rho_f1",
    "rho_f2",
    "log_eta1",
    "log_eta2",
    "c1",
    "c2",
]
DISCRETE = ["case", "stack", "vessel", "n_min", "n_max", "count", "overlay", "eta_linked", "incompressible"]


@dataclass(frozen=True)
class SpectrumRequest:
    params: Parameters
    case: str
    vessel: str
    ns: tuple[int, ...]
    count: int
    cases: tuple[str, ...]
    live: bool
    index: int = 0         # the selected root index when the request was made
    partial: bool = False  # the quick first phase (lowest roots only) of a committed request


def _inputs(req: SpectrumRequest) -> tuple:
    return req.params, req.case, req.vessel, req.ns


def _first_phase(req: SpectrumRequest) -> tuple[SpectrumRequest, bool]:
    """The first phase of a committed request: the roots up to the selected index (at least one
    per n) of its own case, and whether that is the whole request."""
    lowest = min(max(1, req.index + 1), req.count)
    final = lowest >= req.count and len(req.cases) == 1
    return (req if final else replace(req, count=lowest, cases=(req.case,), partial=True)), final


#: the selected root is refined in mpmath, in the background, when its double-precision error
#: estimate is above this (what a table needs; a plot needs far less)
REFINE_ABOVE = 1e-11

#: at most this long (s) a session's background roots wait for its visible field
FIELD_FIRST_S = 2.0

#: during a drag the spectrum is redrawn at most every LIVE_REDRAW_S (s), and the n are solved
#: in this many groups per worker (each one engine task at a time)
LIVE_REDRAW_S = 0.1
LIVE_GROUPS_PER_WORKER = 2
#: and the complex plane at most every LIVE_PLANE_S (s); a drag's solves queue just below the
#: foreground (a field, any session's committed roots go first)
LIVE_PLANE_S = 0.4
#: the complex plane is redrawn PLANE_AFTER_S (s) after the spectrum, in a message of its own, so
#: that the browser paints the spectrum and the readout first (in one frame with them, the plane
#: painted first: 20-50 ms of the spectrum's time after a key press, in the page's paint timings),
#: and after the field the spectrum has started (its paint no longer competes with the field's
#: computation and drawing on the 2 cores), at most PLANE_WAIT_S (s) later
PLANE_AFTER_S = 0.04
PLANE_WAIT_S = 0.6
#: after a committed spectrum, the URL is written URL_AFTER_S (s) later: at once, its message and
#: the browser's reply (its new location, a history entry) came while the field was computed
URL_AFTER_S = 0.4
LIVE_PRIORITY = FOREGROUND - 1
#: the other n of a drag start after the selected n's first solve, or after this long (s)
LIVE_HEAD_START_S = 0.15
#: ... and after the field a release there starts, or this long (s)
LIVE_FIELD_FIRST_S = 0.3

#: the sessions alive in this process (for /health; a closed tab's session leaves once collected)
LIVE: weakref.WeakSet = weakref.WeakSet()


class Explorer:
    """The page of one browser session: its state, views and jobs (``sidebar``, ``main``).

    ``engine`` runs the solver work (shared by every session of the server); ``limits`` bound what
    one request may ask.  The page is dormant until a browser opens its websocket
    (:meth:`attached`): nothing is requested, computed or drawn, so a spare page can still take a
    URL's arguments (:meth:`adopt`).  Its jobs start once the browser has rendered it (Panel's
    onload)."""

    def __init__(self, args: dict[str, str] | None = None, gl_message: str | None = None,
                 engine: Engine | None = None, limits: Limits | None = None) -> None:
        self.engine = engine if engine is not None else Engine()
        LIVE.add(self)
        self.limits = limits or self.engine.limits
        self.jobs = SessionJobs(pn.state.curdoc)
        self.jobs.on_error = self._job_failed
        self.state = ExplorerState()
        self.status = StatusView()
        self.state.apply_limits(self.limits)
        messages = from_query(self.state, args or {}, self.limits)   # before the views: they read it
        self._url_messages: list[str] = []
        self._show_url_messages(messages)
        self.readout = ReadoutView()
        self.spectrum = SpectrumView(self.select)
        self.plane = ComplexPlaneView(self.select)
        self.roots: RootsView | None = None  # built when its tab is first shown
        self.spectra: dict[str, dict] = {}
        self._guesses: dict[tuple, list[complex]] = {}  # (case, vessel, n) -> last certified roots
        self.shown: SpectrumRequest | None = None
        self._roots_args: tuple | None = None
        self._queued: str | None = None  # 'live' | 'committed': a spectrum request waiting for the next tick
        self._flush_scheduled = False
        self._url_dirty = False
        self._started = False  # a browser has opened the page (attached): spectra are requested
        self._refining: str | None = None  # the key of the selected root's mpmath polish
        self._url_settled = False  # the URL has been rewritten from the state once (after connecting)
        self._live_in_flight = False  # the spectrum job running is a live one (a slider is dragged)
        self._plane_drawn = 0.0  # when the complex plane was last redrawn (time.perf_counter)
        self._plane_next: tuple | None = None  # the complex plane's next redraw, waiting (PLANE_AFTER_S)
        self._dragging = False  # live requests since the last committed one (the n shown may be of
        #                         different positions)
        self._live_req: SpectrumRequest | None = None  # the drag's newest position
        self._commit_after_live: SpectrumRequest | None = None  # a release at that position
        self._head_task: asyncio.Task | None = None  # the selected n's first solve (_start_head)
        from .views import extras

        self.extras = extras.Extras(self, _fields, gl_message)
        # the hidden tabs' views are built, and join the page, when first shown: a new session builds
        # and sends about a quarter fewer Bokeh models (page creation runs on the server's event loop).
        # The visible tab's view and the complex plane join it after the first spectrum
        # (_complete_page): the first readout waits for 197 Bokeh models instead of 320
        self._tab_slots = {name: pn.Column(sizing_mode="stretch_width") for name in TABS}
        self._page_complete = False
        self._waiting = pn.pane.HTML("<i>the view of the selected root follows its spectrum…</i>",
                                     styles={"color": "#666"})
        self._show_waiting()
        self.tabs = pn.Tabs(*((TAB_TITLES[name], slot) for name, slot in self._tab_slots.items()),
                            dynamic=False, sizing_mode="stretch_width", active=TABS.index(self.state.tab))
        self.tabs.param.watch(lambda e: setattr(self.state, "tab", TABS[e.new]), "active")
        self.state.param.watch(self._tab_changed, "tab")
        st = self.state
        st.param.watch(self._live, [p for p in SPECTRUM_INPUTS if p not in DISCRETE])
        st.param.watch(self._committed, DISCRETE)
        st.param.watch(self._committed, "commit")
        st.param.watch(self._preset, "preset")
        st.param.watch(self._selection, ["n", "index"])
        st.param.watch(lambda e: self._redraw(), "units")
        self._bind_field(st)
        self._bind_url(st)
        self.sidebar = build_sidebar(st, self.limits)
        top = pn.Column(self.readout.panel, self.status.panel, sizing_mode="stretch_width")
        self._plane_slot: pn.Column | None = None
        if st.present:  # a projector: the spectrum beside the view, the complex plane in none
            self.main = [top, pn.Row(pn.Column(self.spectrum.panel, width=400), self.tabs,
                                     sizing_mode="stretch_width")]
        else:  # side by side where there is room, one under the other in a narrow window
            plots = [pn.Column(min_width=380, sizing_mode="stretch_width",
                               styles={"flex": "1 1 420px"})   # two in a row from 2 x 420 px
                     for _ in range(2)]
            plots[0].objects = [self.spectrum.panel]
            self._plane_slot = plots[1]
            self._plane_slot.objects = [pn.pane.HTML("", height=PLANE_HEIGHT)]
            self.main = [top, pn.FlexBox(*plots, flex_wrap="wrap", sizing_mode="stretch_width"), self.tabs]
        pn.state.onload(self._connected)
        if pn.state.curdoc is not None and pn.state.curdoc.session_context is not None:
            pn.state.on_session_destroyed(self._destroyed)
        self._url_dirty = bool(messages)

    def _bind_field(self, st: ExplorerState) -> None:
        """The field's phase slider is the state's phase (on release; so the URL has it)."""
        field = self.extras.field
        if field is None:
            return
        field.phase.value = st.phase
        settle_sliders([field.phase])   # released there, as a slider built with that value
        field.phase.param.watch(lambda e: setattr(st, "phase", e.new), "value_throttled")
        st.param.watch(lambda e: setattr(field.phase, "value", e.new), "phase")

    def _bind_url(self, st: ExplorerState) -> None:
        """Controls that change no spectrum go to the URL at once (the spectrum's inputs go once
        their roots are shown); the first change by the user clears the URL's messages."""
        st.param.watch(lambda *e: self.update_url(), ["quantity", "phase", "arrows", "streamlines", "member",
                                                     "decay", "tab"])
        for sub in (st.sweep, st.map, st.profiles):
            sub.param.watch(lambda *e: self.update_url(), list(sub.param)[1:])

    # ---- session life cycle ----------------------------------------------------------------------
    def adopt(self, args: dict[str, str]) -> bool:
        """Take a URL's query values before the page is opened (a spare page handed to a browser
        that asked for ``?eta2=…``): the state, and with it every widget and view, as
        ``Explorer(args)`` would have them, the URL's messages included.  False, and nothing
        changed, once opened or where the URL asks for what is chosen when a page is built: another
        layout or theme, or a stack of layers (the sidebar's layer editor is built for it)."""
        target = ExplorerState()
        target.apply_limits(self.limits)
        messages = from_query(target, args, self.limits)
        built_for = ("present", "theme", "stack")
        if self._started or any(getattr(target, k) != getattr(self.state, k) for k in built_for):
            return False
        copy_state(target, self.state)
        field = self.extras.field
        settle_sliders([*self.sidebar, *((field.phase, field.decay) if field is not None else ())])
        self._show_url_messages(messages)
        self._url_dirty = bool(messages)
        self._queued = None   # the watchers' requests: the page's first one is made when opened
        return True

    def _show_url_messages(self, messages: list[str]) -> None:
        """The URL's messages (invalid or clamped values) in the status, instead of any before."""
        for key in self._url_messages:
            self.status.set(key)
        self._url_messages = [f"url{i}" for i in range(len(messages))]
        for key, m in zip(self._url_messages, messages):
            self.status.set(key, m, "error")

    def attached(self, rendered: bool = False) -> None:
        """A browser has opened the page's websocket: its first spectrum is requested, the roots the
        engine's cache holds drawn into the document the browser pulls next (:meth:`_show_cached`),
        else the selected n's solved at once (:meth:`_start_head`); its jobs wait for the page to
        render (:meth:`_connected`; ``rendered``: it has, and they start now)."""
        if self._started:
            return
        self._started = True
        self.request_spectrum(live=False)
        if self.shown is None and not rendered:
            self._start_head()

    def _start_head(self) -> None:
        """A page opened with roots the engine's cache does not hold (its own URL, or the first
        page of a configuration): the selected n's lowest roots are computed at once, alone (one
        solve, a few ms on a worker), and shown with the readout while the browser renders
        the page, instead of after it has rendered and the spectrum job has solved every n.  The
        spectrum job (started on connection) finds that n in the cache and draws the whole
        spectrum as before.  Nothing else is started before the page has rendered: the whole
        first spectrum there competed with the browser for the 2 cores (session twenty)."""
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:   # not on an event loop (a page built in a script)
            return
        p = self.params()
        if p is None or self.jobs.closed:
            return
        st = self.state
        first, _ = _first_phase(SpectrumRequest(p, st.configuration, st.vessel, (st.n,),
                                                max(st.count, st.index + 1), (st.configuration,), False,
                                                index=st.index))
        head = replace(first, partial=True)

        async def solve() -> None:
            t0 = time.perf_counter()
            try:
                ms = await self.engine.modes(p, head.case, head.vessel, st.n, head.count, FOREGROUND,
                                             self._guesses.get((head.case, head.vessel, st.n)))
            except Exception:  # noqa: BLE001 - the spectrum job solves it again and reports it
                return
            trace(f"selected n's roots at the page's opening: {1e3 * (time.perf_counter() - t0):.0f} ms")
            self.jobs.apply("head", None, self._show_head, head, ms)

        self._head_task = loop.create_task(solve())

    def _show_head(self, head: SpectrumRequest, ms) -> None:
        """The selected n's roots from :meth:`_start_head`, unless a spectrum is shown already or
        the page's inputs have changed since."""
        st = self.state
        try:
            same = (st.parameters(), st.configuration, st.vessel, st.n) == (head.params, head.case,
                                                                            head.vessel, head.ns[0])
        except ParameterError:
            same = False
        if self.shown is None and ms.modes and same:
            self._spectrum_apply(head, {head.case: {head.ns[0]: ms}}, {})

    def _connected(self) -> None:
        """The browser has connected (Panel's onload): start the jobs asked for so far."""
        trace("session connected")
        self.attached(rendered=True)   # a page served without the websocket hook (app.spare)
        self.jobs.connected()
        if self._url_dirty:
            self.update_url()
        self._url_settled = True

    def _destroyed(self, session_context) -> None:
        """Tab closed, reload, or a page that never connected: cancel everything of this session."""
        self.jobs.close()
        if self._head_task is not None:
            self._head_task.cancel()
        self.spectra, self._roots_args = {}, None
        self.engine.session_ended()

    # ---- spectrum ------------------------------------------------------------------------------
    def params(self) -> Parameters | None:
        try:
            p = self.state.parameters()
        except ParameterError as exc:
            self.status.set("params", str(exc), "error")
            return None
        self.status.set("params")
        return p

    def request_spectrum(self, live: bool) -> None:
        if not self._started:   # the page's first request is made when a browser opens it
            return
        p = self.params()
        if p is None:
            self._complete_page()   # no spectrum is coming
            if self._url_dirty:
                self.update_url()
            return
        st = self.state
        ns = tuple(sorted(set(st.ns()) | {st.n}))
        count = max(1, st.index + 1) if live else max(st.count, st.index + 1)
        case = st.configuration
        cases = ("vacuum", "outer", "both") if (st.overlay and not live and not st.stack) else (case,)
        req = SpectrumRequest(p, case, st.vessel, ns, count, cases, live, index=st.index)
        self._dragging = live
        live_running = self._live_in_flight and self.jobs.running("spectrum")
        if live:
            self._live_req = req
            self._commit_after_live = None
            if live_running:
                # during a drag the solves in flight finish and are shown; the newest position goes
                # next (cancelling them for each new position showed 0-3 spectra in a 2-s drag)
                return
        elif live_running and _inputs(self._live_req) == _inputs(req):
            # the release of a key press or of a drag at the position being solved: the live
            # solves are the committed request's first phase; it follows them in the same job
            self._commit_after_live = req
            return
        if self.shown is None and not live:
            self._show_cached(req)
        self._live_in_flight = live
        self.jobs.run("spectrum", self._spectrum_work, req)
        gen = self.jobs.current("spectrum")
        self.status.set_later(self.jobs, "busy", "computing roots…", lambda: self._spectrum_running(gen))

    def _spectrum_running(self, gen: int) -> bool:
        """The spectrum job of generation ``gen`` is still running."""
        return self.jobs.current("spectrum") == gen and self.jobs.running("spectrum")

    def _show_cached(self, req: SpectrumRequest) -> None:
        """The page's first roots, readout included, drawn into the document the browser first
        receives when the engine's cache holds them all (the default page, for every student after
        the first): the readout then shows with the page instead of ~0.3 s after it has rendered
        and connected.  The job started on connection finds the same roots and goes on from there
        (field, higher roots)."""
        first, _ = _first_phase(req)
        quick = {}
        for n in req.ns:
            ms = self.engine.cached_modes(req.params, req.case, req.vessel, n, first.count)
            if ms is None:
                return
            quick[n] = ms
        self._spectrum_apply(first, {req.case: quick}, {})

    async def _roots(self, params: Parameters, case: str, vessel: str, ns, count: int,
                     priority: int, ranked: bool, tasks: int | None = None) -> tuple[dict, dict[int, str]]:
        """Root sets for every n (in parallel on the engine) and, per n, why one is missing.
        ``ranked``: one task per n, the i-th at priority - i, so all sessions' first units go first;
        else ``tasks`` tasks (default: one per worker)."""
        if ranked:
            results = await asyncio.gather(
                *(self.engine.modes(params, case, vessel, n, count, priority - i,
                                    self._guesses.get((case, vessel, n)))
                  for i, n in enumerate(ns)),
                return_exceptions=True,
            )
        else:  # foreground: all n in ``tasks`` tasks (default: one per worker)
            many = await self.engine.modes_many(
                params, case, vessel, ns, count, priority,
                {n: self._guesses.get((case, vessel, n)) for n in ns}, tasks=tasks)
            results = [many[n] for n in ns]
        out, errors = {}, {}
        for n, r in zip(ns, results):
            if not isinstance(r, BaseException) and r.certified:
                self._guesses[(case, vessel, n)] = r.guesses()  # this session's next warm start
            if isinstance(r, asyncio.CancelledError):
                raise r
            if isinstance(r, ComputationTimeout):
                errors[n] = str(r)
            elif isinstance(r, BaseException):
                errors[n] = f"{type(r).__name__}: {r}"
            else:
                out[n] = r
        return out, errors

    async def _spectrum_work(self, req: SpectrumRequest) -> None:
        """One spectrum request: a committed one in phases (:meth:`_spectrum_step`), a drag's
        positions by :meth:`_live_work` until it has caught up with the newest."""
        if not req.live:
            await self._spectrum_step(req)
            return
        try:
            # a position that came as the job ended was solved only by the chains still running
            # then (or by none, for another case): the next round solves it for every n
            while not await self._live_work():
                pass
        finally:
            self._live_in_flight = False
        committed, self._commit_after_live = self._commit_after_live, None
        if committed is not None:
            await self._spectrum_step(committed)

    async def _live_work(self) -> bool:
        """A slider drag; True when every n has been solved (or failed) at the newest position.
        The n are split into groups: the selected n alone (the first update of a drag comes after
        one solve), the others interleaved (similar costs), LIVE_GROUPS_PER_WORKER
        groups per worker.  The others start after the selected n's first solve (at most
        LIVE_HEAD_START_S later) and, after a release there, after its field (at most
        LIVE_FIELD_FIRST_S): on this 2-core machine they slowed both (bench_app, key press ->
        field: median 371-376 -> 188-251 ms; the other n ~80 ms later).  Each group, one
        engine task at a time, solves the drag's newest position
        as soon as its previous solve is done.  The spectrum is redrawn whenever a group has new
        roots (at most every LIVE_REDRAW_S), the other n keeping the roots of the position their
        group solved last: updates come every fraction of a full solve, and the n that cost more
        (high n, a cold search after a jump) do not hold the others back.  The release recomputes
        every n at one position (a committed request), or, at the position being solved, follows
        the live solves in the same job."""
        gen = self.jobs.current("spectrum")
        first = self._live_req
        shown = self.shown
        solved: dict[int, object] = {}        # n -> the roots of the position its group solved last
        position: dict[int, SpectrumRequest] = {}    # n -> that position
        if shown is not None and shown.case == first.case and shown.vessel == first.vessel:
            solved = dict(self.spectra.get(shown.case, {}))
            position = dict.fromkeys(solved, shown)
        errors: dict[int, str] = {}
        attempted: dict[int, SpectrumRequest] = {}    # n -> the position its group tried last
        fresh = asyncio.Event()
        field_started = False

        def apply() -> None:
            nonlocal field_started
            # shown: the position of the selected n (its roots, the readout and any field agree)
            newest = self._live_req
            req = position.get(self.state.n, newest)
            spectra = {n: ms for n, ms in solved.items() if n in newest.ns}
            self.jobs.apply("spectrum", gen, self._spectrum_apply, req, {req.case: spectra}, dict(errors))
            committed = self._commit_after_live
            if (not field_started and committed is not None and req is newest
                    and _inputs(newest) == _inputs(committed)):
                # released where the selected n is solved: its field need not wait for the other n
                # (the committed request's own refresh then finds it computed or running)
                field_started = True
                self.jobs.apply("spectrum", gen, self._after_apply)

        async def chain(group: tuple[int, ...]) -> None:
            if head and group != head:
                # the selected n first, alone on the workers: its solve, then its field after a
                # release there, are what the hand waits for; the others follow its first solve
                # (and the field job that solve may start)
                try:
                    await asyncio.wait_for(asyncio.shield(head_done), LIVE_HEAD_START_S)
                except TimeoutError:
                    pass
                await self.jobs.flush()
                if field_started:   # a release where the selected n is solved: its field next
                    await self.jobs.settled("field", LIVE_FIELD_FIRST_S)
            done_for = None
            while True:
                req = self._live_req
                if req is done_for or req.case != first.case or req.vessel != first.vessel:
                    return
                ns = tuple(n for n in group if n in req.ns)
                out, errs = await self._roots(req.params, req.case, req.vessel, ns, req.count, LIVE_PRIORITY,
                                              False, tasks=1)
                for n in ns:
                    errors.pop(n, None)
                solved.update(out)
                position.update(dict.fromkeys(out, req))
                attempted.update(dict.fromkeys(ns, req))
                errors.update(errs)
                done_for = req
                fresh.set()
                if group == head and not head_done.done():
                    head_done.set_result(None)

        async def redraw() -> None:
            while True:
                await fresh.wait()
                fresh.clear()
                apply()
                await asyncio.sleep(LIVE_REDRAW_S)

        selected = self.state.n
        rest = tuple(n for n in first.ns if n != selected)
        n_groups = max(1, min(len(rest), LIVE_GROUPS_PER_WORKER * self.engine.worker_count()))
        groups = [rest[i::n_groups] for i in range(n_groups)]
        head = (selected,) if selected in first.ns else None
        head_done = asyncio.get_running_loop().create_future()
        if head:
            groups.insert(0, head)
        t0 = time.perf_counter()
        drawing = asyncio.ensure_future(redraw())
        try:
            await asyncio.gather(*(chain(g) for g in groups))
            if fresh.is_set():
                apply()
        finally:
            drawing.cancel()
        trace(f"live roots: {1e3 * (time.perf_counter() - t0):.0f} ms")
        newest = self._live_req
        return all(attempted.get(n) is newest for n in newest.ns)

    async def _spectrum_step(self, req: SpectrumRequest) -> None:
        """The lowest roots first (foreground) and shown, then the higher roots and the overlaid
        cases (background)."""
        gen = self.jobs.current("spectrum")
        first, final = _first_phase(req)
        t0 = time.perf_counter()
        quick, errors = await self._roots(req.params, req.case, req.vessel, req.ns, first.count, FOREGROUND,
                                          False)
        trace(f"lowest roots (committed): {1e3 * (time.perf_counter() - t0):.0f} ms")
        self.jobs.apply("spectrum", gen, self._spectrum_apply, first, {req.case: quick}, errors)
        # the field of the selected mode, in the foreground, before background work
        self.jobs.apply("spectrum", gen, self._after_apply)
        if final:
            return
        # the field job starts in that tick: let it take a worker before this session's own
        # background work does (Dask does not preempt a running task; the field waited ~350 ms)
        await self.jobs.flush()
        await self.jobs.settled("field", FIELD_FIRST_S)
        out = {}
        for case in req.cases:
            out[case], errs = await self._roots(
                req.params, case, req.vessel, req.ns, req.count if case == req.case else 1, BACKGROUND, True
            )
            if case == req.case:
                errors = errs
        self.jobs.apply("spectrum", gen, self._spectrum_apply, req, out, errors)
        self.jobs.apply("spectrum", gen, self._after_apply)

    def _spectrum_apply(self, req: SpectrumRequest, spectra: dict, errors: dict[int, str]) -> None:
        shown = self.shown
        if shown is not None and req.live and not shown.live and req.params == shown.params:
            return
        if (
            shown is not None
            and req.partial
            and _inputs(shown) == _inputs(req)
            and shown.count >= req.count
        ):
            return  # the live request already showed these roots
        keep = (
            {
                c: v
                for c, v in self.spectra.items()
                if c != req.case
                and self.shown
                and self.shown.params == req.params
                and self.shown.vessel == req.vessel
            }
            if req.live
            else {}
        )
        self.spectra = {**keep, **spectra}
        self.shown = req
        if not req.partial:
            self.status.set("busy")
        notes = [f"n={n}: {note}" for n, ms in spectra[req.case].items() for note in ms.notes]
        notes += [f"n={n}: {message}" for n, message in sorted(errors.items())]
        uncertified = [n for n, ms in spectra[req.case].items() if not ms.certified]
        if uncertified:
            notes.append(f"roots not certified for n = {', '.join(map(str, uncertified))}")
        self.status.set("solver", "; ".join(notes), "warning")
        self._redraw()

    def _after_apply(self) -> None:
        """After a committed spectrum has gone to the browser (a separate tick, so the field job does
        not compete with sending the spectrum): the visible extra view and the URL."""
        if not self._page_complete:
            # after the field job has started, and after the other sessions' pages (one at a time)
            self.jobs.apply_deferred("page", self._complete_page)
        self.extras.refresh()
        if self._url_dirty:   # the browser's history entry: after the field's work
            self.jobs.apply_later(URL_AFTER_S, self._update_url_if_dirty)

    def _update_url_if_dirty(self) -> None:
        if self._url_dirty:
            self.update_url()

    def _redraw(self) -> None:
        req = self.shown
        if req is None:
            return
        t0 = time.perf_counter()
        st = self.state
        sel = (st.n, st.index)
        main = {n: ms for n, ms in self.spectra.get(req.case, {}).items() if n in st.ns() or n == st.n}
        self.spectrum.update(
            req.case, req.vessel, req.params, {**self.spectra, req.case: main}, st.units, sel
        )
        now = time.perf_counter()
        if not self._dragging or now >= self._plane_drawn + LIVE_PLANE_S:
            # mid-drag the complex plane follows less often than the spectrum: each redraw of a plot
            # costs the browser ~25-50 ms of painting on this machine (a CPU profile of a drag);
            # and it follows the spectrum's own frame (PLANE_AFTER_S; the newest roots then)
            waiting = self._plane_next is not None
            self._plane_next = (main, st.units, sel)
            if not waiting:
                self.jobs.apply_later(PLANE_AFTER_S, self._draw_plane, now + PLANE_WAIT_S)
            self._plane_drawn = now
        self._roots_args = (req.params, req.case, req.vessel, main)
        if self.state.tab == "roots":
            self._roots_view().update(*self._roots_args)
        elif self.roots is not None:
            self.roots.stale = True
        self.readout.update(self.selected_mode(), self._selected_certified())
        self._refine_selected()
        trace(f"spectrum drawn{' (live)' if self._dragging else ''}: "
              f"{1e3 * (time.perf_counter() - t0):.0f} ms")

    def _draw_plane(self, deadline: float) -> None:
        """The complex plane's waiting redraw, once no field is pending (or at ``deadline``)."""
        if self.extras.field_pending and self.jobs.served and time.perf_counter() < deadline:
            self.jobs.apply_later(PLANE_AFTER_S, self._draw_plane, deadline)
            return
        args, self._plane_next = self._plane_next, None
        if args is not None:
            self.plane.update(*args)

    # ---- the selected root in high precision ---------------------------------------------------
    def _refine_selected(self) -> None:
        """Start the background mpmath polish of the selected root if its estimate needs it."""
        req, mode = self.shown, self.selected_mode()
        if (req is None or req.live or req.partial or mode is None or mode.precision != "double"
                or mode.error_estimate <= REFINE_ABOVE):
            return
        key = work_key("refine", req.params, req.case, req.vessel, mode.n, mode.index, mode.Omega)
        if self._refining == key and self.jobs.running("refine"):
            return
        self._refining = key
        self.status.set("refine", f"refining n = {mode.n}, root {mode.index} with the mpmath determinant "
                        f"(double precision: {mode.error_estimate:.0e})…")
        self.jobs.run("refine", self._refine_work, req, mode, key)

    async def _refine_work(self, req: SpectrumRequest, mode, key: str) -> None:
        gen = self.jobs.current("refine")
        try:
            better = await self.engine.compute(key, tasks.refine, req.params, req.case, req.vessel, mode,
                                               self.limits.time_limit_s, priority=BACKGROUND)
        except ComputationTimeout as exc:
            self.jobs.apply("refine", gen, self.status.set, "refine", f"high-precision polish: {exc}",
                            "warning")
            return
        self.jobs.apply("refine", gen, self._refine_apply, req, mode, better)

    def _refine_apply(self, req: SpectrumRequest, old, better) -> None:
        self.status.set("refine")
        ms = self.spectra.get(req.case, {}).get(old.n)
        if self.shown is None or _inputs(self.shown) != _inputs(req) or ms is None:
            return
        if old.index >= len(ms.modes) or ms.modes[old.index] != old:
            return
        modes = list(ms.modes)
        modes[old.index] = better
        self.spectra[req.case][old.n] = replace(ms, modes=modes)  # a copy: the cached set is shared
        if self.selected_mode() is better:
            self.readout.update(better, self._selected_certified())

    def _roots_view(self) -> RootsView:
        if self.roots is None:
            self.roots = RootsView()
            self.roots.stale = True  # nothing drawn yet
        return self.roots

    def selected_mode(self):
        if self.shown is None:
            return None
        ms = self.spectra.get(self.shown.case, {}).get(self.state.n)
        if ms is None or len(ms.modes) <= self.state.index:
            return None
        return ms.modes[self.state.index]

    def _selected_certified(self) -> bool:
        ms = self.spectra.get(self.shown.case, {}).get(self.state.n) if self.shown else None
        return bool(ms and ms.certified)

    # ---- events --------------------------------------------------------------------------------
    def _complete_page(self) -> None:
        """The complex plane and the visible tab's view join the page: after its first spectrum, or
        when none is coming (invalid parameters, a failed solve)."""
        if self._page_complete:
            return
        self._page_complete = True
        if self._plane_slot is not None:
            self._plane_slot.objects = [self.plane.panel]
        self._fill_tab(self.state.tab)

    def _fill_tab(self, tab: str) -> None:
        slot = self._tab_slots[tab]
        if not slot.objects or slot.objects[0] is self._waiting:
            slot.objects = [self._roots_view().panel if tab == "roots" else self.extras.panel(tab)]

    def _show_waiting(self) -> None:
        """The visible tab holds a note until the page is completed (:meth:`_complete_page`)."""
        for name, slot in self._tab_slots.items():
            slot.objects = [self._waiting] if name == self.state.tab else []

    def _tab_changed(self, *_) -> None:
        tab = self.state.tab
        self.tabs.active = TABS.index(tab)
        if not self._started:   # a spare page taking a URL (adopt): completed once opened
            self._show_waiting()
            return
        self._fill_tab(tab)
        if tab == "roots" and self.roots.stale and self._roots_args is not None:
            self.roots.update(*self._roots_args)
        self.extras.refresh()

    def select(self, n: int, index: int) -> None:
        self.state.param.update(n=n, index=index)

    def _live(self, *events) -> None:
        trace(f"live input {[e.name for e in events]}")
        if self._started:   # not a spare page taking a URL (adopt)
            note_input()
        self._queue_spectrum(live=True)

    def _committed(self, *events) -> None:
        trace(f"committed input {[e.name for e in events]}")
        if self._started:
            note_input()
        self._url_dirty = True  # written once the lowest roots are shown (not on the critical path)
        self._queue_spectrum(live=False)

    def _queue_spectrum(self, live: bool) -> None:
        """The requests of one burst of browser events (a key press sends value and value_throttled)
        become one submission on the next tick: no live solve is started only to be superseded."""
        self._queued = "committed" if (not live or self._queued == "committed") else "live"
        if not self._flush_scheduled:
            self._flush_scheduled = True
            self.jobs.apply("queue", None, self._flush_spectrum)

    def _flush_spectrum(self) -> None:
        self._flush_scheduled = False
        kind, self._queued = self._queued, None
        if kind is not None:
            self.request_spectrum(live=kind == "live")

    def _preset(self, event) -> None:
        try:
            apply_parameters(self.state, PRESETS[event.new])
        except ParameterError as exc:
            self.status.set("preset", str(exc), "error")
        self._committed()

    def _selection(self, *events) -> None:
        st = self.state
        have = (
            self.shown
            and st.n in self.spectra.get(self.shown.case, {})
            and len(self.spectra[self.shown.case][st.n].modes) > st.index
        )
        if not have or self._dragging:  # mid-drag the n shown may be of different positions
            self.request_spectrum(live=False)
        else:
            self._redraw()
            self.extras.refresh()
        self.update_url()

    def update_url(self) -> None:
        if not self._started:   # the browser's URL is the page's own until it is opened
            return
        self._url_dirty = False
        if self._url_settled:   # a change by the user: the URL's own messages are history
            for key in self._url_messages:
                self.status.set(key)
            self._url_messages = []
        try:
            if pn.state.location is not None:
                pn.state.location.search = to_query(self.state)
        except Exception:  # noqa: BLE001 - no location outside a server
            pass

    def _job_failed(self, name: str, message: str) -> None:
        """A job raised (reported on the page; the log has the details)."""
        if name == "spectrum":
            self.status.set("busy")
            self._complete_page()
        self.status.set(name, f"{name} failed: {message}", "error")
