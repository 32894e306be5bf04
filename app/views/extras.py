"""The expensive views (field, 3-D, sweep): computed on release, only when their tab is visible."""

from __future__ import annotations

import time
from typing import Any

import panel as pn

from .. import tasks
from ..engine import FOREGROUND, work_key
from ..trace import trace

#: the tabs under the spectrum, in their order
TAB_FIELD, TAB_3D, TAB_SWEEP, TAB_ROOTS, TAB_PROFILES, TAB_MAP = range(6)


class Extras:
    def __init__(self, explorer: Any, fields_module: Any, gl_message: str | None) -> None:
        self.ex = explorer
        self.fields = fields_module
        self._last: dict[str, Any] = {}
        if fields_module is None:
            self.field = None
            self.field_panel = pn.pane.HTML(
                "<b>Field view unavailable:</b> solver.fields is not installed.", css_classes=["md-field"]
            )
        else:
            from .field import FieldView

            self.field = FieldView(fields_module.QUANTITIES, self.refresh)
            self.field_panel = self.field.panel
        self._sweep = None  # built when its tab is first shown
        self._profiles = None
        self._map = None
        from .three_d import ThreeDView

        self.three_d = ThreeDView(explorer, fields_module, gl_message)
        self.three_d_panel = self.three_d.panel
        if self.field is not None:
            self.three_d.attach_phase(self.field)

    @property
    def sweep(self):
        """The sweep view (built on first use)."""
        if self._sweep is None:
            from .sweep import SweepView

            self._sweep = SweepView(self.ex)
        return self._sweep

    @property
    def profiles(self):
        """The radial-profiles view (built on first use)."""
        if self._profiles is None:
            from .profiles import ProfilesView

            self._profiles = ProfilesView(self.ex)
        return self._profiles

    @property
    def map(self):
        """The map of two parameters (built on first use)."""
        if self._map is None:
            from .map import MapView

            self._map = MapView(self.ex)
        return self._map

    def context(self):
        ex = self.ex
        mode = ex.selected_mode()
        if mode is None or ex.shown is None:
            return None
        return ex.shown.params, ex.shown.case, ex.shown.vessel, mode

    def refresh(self) -> None:
        """Recompute what the visible tab shows, if its inputs changed."""
        active = self.ex.tabs.active if hasattr(self.ex, "tabs") else 0
        ctx = self.context()
        if ctx is None:
            return
        if active == TAB_FIELD and self.field is not None:
            self.field.set_mode(ctx[3])
            om = ctx[3].Omega
            key = (*ctx[:3], ctx[3].n, ctx[3].index, f"{om.real:.9g},{om.imag:.9g}", *self.field.request())
            if key != self._last.get("field"):
                self._last["field"] = key
                self.ex.status.set("field", "computing field…")
                trace("field job submitted")
                self.ex.jobs.run("field", self._field_work, (ctx, self.field.request()))
        elif active == TAB_3D:
            self.three_d.refresh(ctx)
        elif active == TAB_SWEEP:
            self.sweep.context_changed(ctx)
        elif active == TAB_PROFILES and self.field is not None:
            self.profiles.refresh(ctx)
        elif active == TAB_MAP:
            self.map.context_changed(ctx)

    async def _field_work(self, req) -> None:
        """The visible field of the selected mode, computed on the engine (foreground)."""
        (params, case, vessel, mode), (quantity, phase, arrows, stream, member) = req
        gen = self.ex.jobs.current("field")
        size = min(tasks.FIELD_SIZE, self.ex.limits.field_grid_max)
        key = work_key("field", params, case, vessel, mode.n, mode.index, mode.Omega, quantity, phase,
                       arrows, stream, size, member)
        t0 = time.perf_counter()
        data = await self.ex.engine.compute(
            key, tasks.field_data, params, case, vessel, mode, quantity, phase, arrows, stream, size,
            self.ex.limits.time_limit_s, member, priority=FOREGROUND,
        )
        trace(f"field: {1e3 * (time.perf_counter() - t0):.0f} ms")
        self.ex.jobs.apply("field", gen, self._field_apply, req, data)

    def _field_apply(self, req, data: dict) -> None:
        self.field.update(data, req[0][3])
        self.ex.status.set("field")
