"""One browser session: the state, its views and the background jobs that connect them."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import panel as pn

from solver.params import PRESETS, ParameterError, Parameters

from . import compute
from .jobs import APPLY_WAIT, LatestJob, foreground, yield_to_foreground
from .sidebar import build_sidebar
from .state import ExplorerState, apply_parameters, from_query, to_query
from .trace import trace
from .views.complex_plane import ComplexPlaneView
from .views.readout import ReadoutView, StatusView
from .views.roots import RootsView
from .views.spectrum import SpectrumView

try:
    from solver import fields as _fields
except ImportError:  # the field module is optional: the views say so
    _fields = None

SPECTRUM_INPUTS = [
    "case",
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
DISCRETE = ["case", "vessel", "n_min", "n_max", "count", "overlay", "eta_linked", "incompressible"]
TAB_FIELD, TAB_3D, TAB_SWEEP, TAB_ROOTS = 0, 1, 2, 3


@dataclass(frozen=True)
class SpectrumRequest:
    params: Parameters
    case: str
    vessel: str
    ns: tuple[int, ...]
    count: int
    cases: tuple[str, ...]
    live: bool
    partial: bool = False  # the quick first phase (lowest roots only) of a committed request


def _inputs(req: SpectrumRequest) -> tuple:
    return req.params, req.case, req.vessel, req.ns


def _supersedes(new: SpectrumRequest, running: SpectrumRequest) -> bool:
    """A committed request for the inputs of a running live one (a key press sends the value, then
    the release) only extends it: the live lowest roots finish and are shown first."""
    same = _inputs(new) == _inputs(running)
    return not (running.live and not new.live and same and new.count >= running.count)


class Explorer:
    """Builds the page for one session (``Explorer().page``)."""

    def __init__(self, args: dict[str, str] | None = None, gl_message: str | None = None) -> None:
        self.state = ExplorerState()
        self.status = StatusView()
        self.readout = ReadoutView()
        self.spectrum = SpectrumView(self.select)
        self.plane = ComplexPlaneView(self.select)
        self.roots = RootsView()
        self.spectra: dict[str, dict] = {}
        self.shown: SpectrumRequest | None = None
        self.spec_job = LatestJob(
            self._spectrum_work, self._spectrum_apply, self._failed("spectrum"), supersedes=_supersedes
        )
        self._field_key: Any = None
        self._shapes: dict = {}
        self._roots_args: tuple | None = None
        self._queued: str | None = None  # 'live' | 'committed': a spectrum request waiting for the next tick
        self._flush_scheduled = False
        self._url_dirty = False
        from .views import extras

        self.extras = extras.Extras(self, _fields, gl_message)
        messages = from_query(self.state, args or {})
        for i, m in enumerate(messages):
            self.status.set(f"url{i}", m, "error")
        self.tabs = pn.Tabs(
            ("Mode field", self.extras.field_panel),
            ("3-D", self.extras.three_d_panel),
            ("Sweep", self.extras.sweep_panel),
            ("Roots table", self.roots.panel),
            dynamic=False,
            sizing_mode="stretch_width",
        )
        self.tabs.param.watch(self._tab_changed, "active")
        st = self.state
        st.param.watch(self._live, [p for p in SPECTRUM_INPUTS if p not in DISCRETE])
        st.param.watch(self._committed, DISCRETE)
        st.param.watch(self._committed, "commit")
        st.param.watch(self._preset, "preset")
        st.param.watch(self._selection, ["n", "index"])
        st.param.watch(lambda e: self._redraw(), "units")
        st.param.watch(lambda e: self.extras.refresh(), "quantity")
        self.sidebar = build_sidebar(st)
        self.main = [
            pn.Column(self.readout.panel, self.status.panel, sizing_mode="stretch_width"),
            pn.Row(self.spectrum.panel, self.plane.panel, sizing_mode="stretch_width"),
            self.tabs,
        ]
        self.request_spectrum(live=False)
        if messages:
            pn.state.onload(self.update_url)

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
        p = self.params()
        if p is None:
            if self._url_dirty:
                self.update_url()
            return
        st = self.state
        ns = tuple(sorted(set(st.ns()) | {st.n}))
        count = max(1, st.index + 1) if live else max(st.count, st.index + 1)
        cases = ("vacuum", "outer", "both") if (st.overlay and not live) else (st.case,)
        self.spec_job.submit(SpectrumRequest(p, st.case, st.vessel, ns, count, cases, live))
        self.status.set("busy", "computing roots…")

    def _spectrum_work(self, req: SpectrumRequest, stale) -> None:
        """The lowest roots first, in the foreground (applied before anything else may run), then the
        higher roots and the overlaid cases in the background.  Applies its results itself."""
        need = max(1, self.state.index + 1)
        lowest = req.count if req.live else min(need, req.count)
        final = req.live or (lowest >= req.count and len(req.cases) == 1)
        with foreground():
            t0 = time.perf_counter()
            quick = compute.spectrum(req.params, req.case, req.vessel, req.ns, lowest, stale)
            trace(f"lowest roots ({'live' if req.live else 'committed'}): "
                  f"{1e3 * (time.perf_counter() - t0):.0f} ms" + (" (superseded)" if quick is None else ""))
            if quick is None:
                return None
            first = req if final else replace(req, count=lowest, cases=(req.case,), partial=True)
            self.spec_job._schedule(self._spectrum_apply, first, {req.case: quick}).wait(APPLY_WAIT)
            if not req.live:  # submits the field job (foreground) before background work may start
                self.spec_job._schedule(self._after_apply).wait(APPLY_WAIT)
        if final:
            return None

        def later() -> bool:  # background: let the field of the new mode go first
            yield_to_foreground()
            return stale()

        out = {}
        for case in req.cases:
            res = compute.spectrum(
                req.params, case, req.vessel, req.ns, req.count if case == req.case else 1, later
            )
            if res is None:
                return None  # superseded by newer input
            out[case] = res
        self.spec_job._schedule(self._spectrum_apply, req, out)
        self.spec_job._schedule(self._after_apply)
        return None

    def _spectrum_apply(self, req: SpectrumRequest, spectra: dict) -> None:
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
        if not self.spec_job.stale() and not req.partial:
            self.status.set("busy")
        notes = [f"n={n}: {note}" for n, ms in spectra[req.case].items() for note in ms.notes]
        uncertified = [n for n, ms in spectra[req.case].items() if not ms.certified]
        if uncertified:
            notes.append(f"roots not certified for n = {', '.join(map(str, uncertified))}")
        self.status.set("solver", "; ".join(notes), "warning")
        self._redraw()

    def _after_apply(self) -> None:
        """After a committed spectrum has gone to the browser (a separate tick, so the field job does
        not compete with sending the spectrum): the visible extra view and the URL."""
        self.extras.refresh()
        if self._url_dirty:
            self.update_url()

    def _redraw(self) -> None:
        req = self.shown
        if req is None:
            return
        st = self.state
        sel = (st.n, st.index)
        main = {n: ms for n, ms in self.spectra.get(req.case, {}).items() if n in st.ns() or n == st.n}
        self.spectrum.update(
            req.case, req.vessel, req.params, {**self.spectra, req.case: main}, st.units, sel
        )
        self.plane.update(main, st.units, sel)
        self._roots_args = (req.params, req.case, req.vessel, main)
        if self.tabs.active == TAB_ROOTS:
            self.roots.update(*self._roots_args)
        else:
            self.roots.stale = True
        self.readout.update(self.selected_mode(), self._selected_certified())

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
    def _tab_changed(self, event) -> None:
        if event.new == TAB_ROOTS and self.roots.stale and self._roots_args is not None:
            self.roots.update(*self._roots_args)
        self.extras.refresh()

    def select(self, n: int, index: int) -> None:
        self.state.param.update(n=n, index=index)

    def _live(self, *events) -> None:
        trace(f"live input {[e.name for e in events]}")
        self._queue_spectrum(live=True)

    def _committed(self, *events) -> None:
        trace(f"committed input {[e.name for e in events]}")
        self._url_dirty = True  # written once the lowest roots are shown (not on the critical path)
        self._queue_spectrum(live=False)

    def _queue_spectrum(self, live: bool) -> None:
        """The requests of one burst of browser events (a key press sends value and value_throttled)
        become one submission on the next tick: no solve competes with the event loop for the GIL
        while it still handles the burst, and no live solve is started only to be superseded."""
        self._queued = "committed" if (not live or self._queued == "committed") else "live"
        if not self._flush_scheduled:
            self._flush_scheduled = True
            self.spec_job._schedule(self._flush_spectrum)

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
        if not have:
            self.request_spectrum(live=False)
        else:
            self._redraw()
            self.extras.refresh()
        self.update_url()

    def update_url(self) -> None:
        self._url_dirty = False
        try:
            if pn.state.location is not None:
                pn.state.location.search = to_query(self.state)
        except Exception:  # noqa: BLE001 - no location outside a server
            pass

    def _failed(self, source: str):
        def fail(req, message: str) -> None:
            self.status.set("busy")
            self.status.set(source, f"{source} failed: {message}", "error")

        return fail

    # ---- mode shapes (shared by the field and 3-D views) ---------------------------------------
    def shape(self, params: Parameters, case: str, vessel: str, mode):
        key = (params, case, vessel, mode.n, mode.index, mode.Omega)
        if key not in self._shapes:
            if len(self._shapes) > 16:
                self._shapes.clear()
            self._shapes[key] = _fields.mode_shape(params, case, vessel, mode)
        return self._shapes[key]
