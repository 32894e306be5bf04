"""The expensive views (field, 3-D, sweep, profiles, map, finite elements): computed on release, only
when their tab is visible."""

from __future__ import annotations

import time
from typing import Any

import panel as pn

from .. import tasks
from ..engine import FOREGROUND, work_key
from ..state import TABS
from ..trace import trace
from .context import ModeContext, Services

#: the tabs under the spectrum (their names are app.state.TABS, the URL's ``tab``): title of each
TAB_TITLES = {"field": "Mode field", "3d": "3-D", "sweep": "Sweep", "roots": "Roots table",
              "profiles": "Profiles", "map": "Map", "fem": "Finite elements"}
assert tuple(TAB_TITLES) == TABS


class Extras:
    def __init__(self, explorer: Any, fields_module: Any, gl_message: str | None) -> None:
        self.ex = explorer
        self.services = Services(explorer.jobs, explorer.engine, explorer.limits, explorer.status,
                                 explorer.state, self.refresh)
        self.fields = fields_module
        self._last: dict[str, Any] = {}
        #: what the field view's streamlines are of: ((params, case, vessel, n, index, Omega, member),
        #: phase), None when it shows none
        self._streamlines: tuple | None = None
        #: a field job submitted whose field has not been drawn yet (the complex plane waits for it)
        self.field_pending = False
        if fields_module is None:
            self.field = None
            self.field_panel = pn.pane.HTML(
                "<b>Field view unavailable:</b> solver.fields is not installed.", css_classes=["md-field"]
            )
        else:
            from .field import FieldView

            self.field = FieldView(fields_module.QUANTITIES, self.refresh, explorer.state)
            self.field_panel = self.field.panel
        self._sweep = None  # built when its tab is first shown
        self._profiles = None
        self._map = None
        self._fem = None
        from .three_d import ThreeDView

        self.three_d = ThreeDView(self.services, fields_module, gl_message)
        self.three_d_panel = self.three_d.panel
        if self.field is not None:
            self.three_d.attach_phase(self.field)

    @property
    def sweep(self):
        """The sweep view (built on first use)."""
        if self._sweep is None:
            from .sweep import SweepView

            self._sweep = SweepView(self.services)
        return self._sweep

    @property
    def profiles(self):
        """The radial-profiles view (built on first use)."""
        if self._profiles is None:
            from .profiles import ProfilesView

            self._profiles = ProfilesView(self.services)
        return self._profiles

    @property
    def map(self):
        """The map of two parameters (built on first use)."""
        if self._map is None:
            from .map import MapView

            self._map = MapView(self.services)
        return self._map

    @property
    def fem(self):
        """The finite-element tab (built on first use)."""
        if self._fem is None:
            from .fem import FemView

            self._fem = FemView(self.services)
        return self._fem

    def context(self) -> ModeContext | None:
        """The selected mode, frozen with what it was solved for (None before the first roots)."""
        ex = self.ex
        mode = ex.selected_mode()
        if mode is None or ex.shown is None:
            return None
        return ModeContext(ex.shown.params, ex.shown.case, ex.shown.vessel, mode, ex.state.units)

    def panel(self, tab: str):
        """The content of ``tab`` (built on first use; the roots table is the explorer's)."""
        return {"field": lambda: self.field_panel, "3d": lambda: self.three_d_panel,
                "sweep": lambda: self.sweep.panel, "profiles": lambda: self.profiles.panel,
                "map": lambda: self.map.panel, "fem": lambda: self.fem.panel}[tab]()

    def refresh(self) -> None:
        """Recompute what the visible tab shows, if its inputs changed."""
        ctx = self.context()
        if ctx is None:
            return
        view = {"field": self._refresh_field, "3d": self.three_d.refresh,
                "sweep": lambda c: self.sweep.context_changed(c),
                "profiles": lambda c: self.profiles.refresh(c) if self.field is not None else None,
                "map": lambda c: self.map.context_changed(c),
                "fem": lambda c: self.fem.context_changed(c)}.get(self.ex.state.tab)
        if view is not None:
            view(ctx)

    def _refresh_field(self, ctx: ModeContext) -> None:
        if self.field is None:
            return
        mode = ctx.mode
        self.field.set_mode(mode)
        om = mode.Omega
        key = (ctx.params, ctx.case, ctx.vessel, mode.n, mode.index, f"{om.real:.9g},{om.imag:.9g}",
               *self.field.request())
        if key != self._last.get("field"):
            self._last["field"] = key
            trace("field job submitted")
            self.field_pending = True
            self.ex.jobs.run("field", self._field_work, (ctx, self.field.request()))
            gen = self.ex.jobs.current("field")
            self.ex.status.set_later(self.ex.jobs, "field", "computing field…",
                                     lambda: self.field_pending and self.ex.jobs.current("field") == gen)

    async def _field_work(self, req) -> None:
        """The visible field of the selected mode, computed on the engine (foreground), in two steps:
        the field (with arrows and outlines), then its streamlines (~2/3 of the time) on the field's
        worker (its mode shape is cached there), so the field is shown without waiting for them.
        Streamlines of another mode are cleared at once; those of the same mode at another phase
        stay until the new ones arrive; the same ones are not recomputed."""
        ctx, (quantity, phase, arrows, stream, member) = req
        params, case, vessel, mode = ctx.params, ctx.case, ctx.vessel, ctx.mode
        gen = self.ex.jobs.current("field")
        size = min(tasks.FIELD_SIZE, self.ex.limits.field_grid_max)
        key = work_key("field", params, case, vessel, mode.n, mode.index, mode.Omega, quantity, phase,
                       arrows, size, member)
        t0 = time.perf_counter()
        try:
            data = await self.ex.engine.compute(
                key, tasks.field_data, params, case, vessel, mode, quantity, phase, arrows, False, size,
                self.ex.limits.time_limit_s, member, priority=FOREGROUND,
            )
        except BaseException:
            if self.ex.jobs.current("field") == gen:   # (a newer job keeps it pending)
                self.field_pending = False
            raise
        trace(f"field: {1e3 * (time.perf_counter() - t0):.0f} ms")
        wanted = ((params, case, vessel, mode.n, mode.index, mode.Omega, member), phase) if stream else None
        shown = self._streamlines
        keep = wanted is not None and shown is not None and shown[0] == wanted[0]   # the same mode
        self.ex.jobs.apply("field", gen, self._field_apply, req, data, keep)
        if wanted is None or wanted == shown:
            return
        t0 = time.perf_counter()
        xy = await self.ex.engine.compute(
            work_key("streamlines", *wanted[0], phase), tasks.stream_data, params, case, vessel, mode, phase,
            self.ex.limits.time_limit_s, member, priority=FOREGROUND, worker=data.get("worker"),
        )
        trace(f"streamlines: {1e3 * (time.perf_counter() - t0):.0f} ms")
        self.ex.jobs.apply("field", gen, self._streamlines_apply, wanted, xy)

    def _streamlines_apply(self, wanted: tuple, xy) -> None:
        self.field.set_streamlines(xy)
        self._streamlines = wanted

    def _field_apply(self, req, data: dict, keep_streamlines: bool) -> None:
        self.field_pending = False
        self.field.update(data, req[0].mode)
        if not keep_streamlines:
            self.field.set_streamlines(None)
            self._streamlines = None
        self.ex.status.set("field")
