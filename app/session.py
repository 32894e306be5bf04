"""One browser session: the state, its views and the background jobs that connect them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import panel as pn

from solver.params import PRESETS, ParameterError, Parameters

from . import compute
from .jobs import LatestJob
from .sidebar import build_sidebar
from .state import ExplorerState, apply_parameters, from_query, to_query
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
        self.spec_job = LatestJob(self._spectrum_work, self._spectrum_apply, self._failed("spectrum"))
        self._field_key: Any = None
        self._shapes: dict = {}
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
        self.tabs.param.watch(lambda e: self.extras.refresh(), "active")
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
            return
        st = self.state
        ns = tuple(sorted(set(st.ns()) | {st.n}))
        count = max(1, st.index + 1) if live else max(st.count, st.index + 1)
        cases = ("vacuum", "outer", "both") if (st.overlay and not live) else (st.case,)
        self.spec_job.submit(SpectrumRequest(p, st.case, st.vessel, ns, count, cases, live))
        self.status.set("busy", "computing roots…")

    def _spectrum_work(self, req: SpectrumRequest, stale) -> dict | None:
        need = max(1, self.state.index + 1)
        if not req.live and req.count > need:  # show the lowest roots first, then the rest
            quick = compute.spectrum(req.params, req.case, req.vessel, req.ns, need, stale)
            if quick is None:
                return None
            first = SpectrumRequest(req.params, req.case, req.vessel, req.ns, need, (req.case,), False, True)
            self.spec_job._schedule(self._spectrum_apply, first, {req.case: quick})
            if stale():
                return None
        out = {}
        for case in req.cases:
            res = compute.spectrum(
                req.params, case, req.vessel, req.ns, req.count if case == req.case else 1, stale
            )
            if res is None:
                return None  # superseded by newer input
            out[case] = res
        return out

    def _spectrum_apply(self, req: SpectrumRequest, spectra: dict) -> None:
        if self.shown is not None and req.live and not self.shown.live and req.params == self.shown.params:
            return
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
        if not req.live:
            self.extras.refresh()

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
        self.roots.update(req.params, req.case, req.vessel, main)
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
    def select(self, n: int, index: int) -> None:
        self.state.param.update(n=n, index=index)

    def _live(self, *events) -> None:
        self.request_spectrum(live=True)

    def _committed(self, *events) -> None:
        self.request_spectrum(live=False)
        self.update_url()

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
