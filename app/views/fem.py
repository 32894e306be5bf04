"""The finite-element tab (``md-fem``): the selected mode checked by an independent method, and the
geometries the Bessel solution cannot do (an eccentric or elliptic ring: the split pair).

Both runs are one engine task each (:func:`app.tasks.fem_modes`, background priority, the
server's time limit), cancellable; the result is a table of the finite-element modes nearest the
selected root, with their dominant circumferential number, its share of the energy and the
difference from the exact root.
"""

from __future__ import annotations

import html
import io
import json

import panel as pn

from solver.modes import Mode

from .. import tasks
from ..engine import BACKGROUND, work_key
from ..state import FEM_MESHES
from ..units import fmt_complex, per_radian
from .common import LiveHTML
from .context import ModeContext, Services

#: finite-element modes computed per run (nearest the selected root)
COUNT = 6
#: a finite-element run may take this many times the server's time limit of one computation
TIME_LIMIT_FACTOR = 4.0


def _unit_label(units: str) -> str:
    return {"nondim": "ω a1²/ν", "Hz": "Hz", "rad/s": "rad/s"}[units]


class FemView:
    def __init__(self, services: Services) -> None:
        self.services = services
        self.ctx: ModeContext | None = None
        self.settings = s = services.state.fem
        self.widgets = {
            "mesh": pn.widgets.Select.from_param(s.param.mesh, name="mesh", width=110),
            "eccentricity": pn.widgets.FloatSlider.from_param(
                s.param.eccentricity, name="eccentricity e / gap", width=220),
            "ellipticity": pn.widgets.FloatSlider.from_param(
                s.param.ellipticity, name="ellipticity b / a", width=220),
        }
        for key, widget in self.widgets.items():
            widget.css_classes = [f"md-fem-{key}"]
        self.verify = pn.widgets.Button(name="Verify this mode", button_type="primary", width=150,
                                        css_classes=["md-fem-verify"])
        self.run = pn.widgets.Button(name="Run geometry", button_type="primary", width=130,
                                     css_classes=["md-fem-run"])
        self.stop = pn.widgets.Button(name="Cancel", button_type="warning", width=90, disabled=True,
                                      css_classes=["md-fem-cancel"])
        self.verify.on_click(lambda e: pn.state.execute(lambda: self.start(verify=True), schedule=True))
        self.run.on_click(lambda e: pn.state.execute(lambda: self.start(verify=False), schedule=True))
        self.stop.on_click(lambda e: pn.state.execute(self.cancel, schedule=True))
        self.spinner = pn.indicators.LoadingSpinner(value=False, size=24, visible=False)
        self.info = LiveHTML("", styles={"font-size": "0.85em"}, css_classes=["md-fem-info"])
        self.result_html = LiveHTML("", css_classes=["md-fem-result"])
        self.download = pn.widgets.FileDownload(callback=self._json, filename="microdisk-fem.json",
                                                label="Download (JSON)", width=150, disabled=True)
        self.result = None          # (request, FemResult) of the last run shown
        self.panel = pn.Column(
            self.info,
            pn.Row(self.widgets["mesh"], self.verify),
            pn.Row(self.widgets["eccentricity"], self.widgets["ellipticity"], self.run, self.stop,
                   self.spinner),
            self.result_html,
            self.download,
            sizing_mode="stretch_width",
            css_classes=["md-fem"],
        )

    def context_changed(self, ctx: ModeContext) -> None:
        self.ctx = ctx
        if self.services.jobs.running("fem"):
            return
        m = ctx.mode
        self.info.object = (
            f"Finite elements (scikit-fem, P2/P1 Taylor-Hood, no Fourier separation) for root {m.index} of "
            f"n = {m.n} ({ctx.case}, {ctx.vessel} vessel). <b>Verify</b> solves the concentric geometry "
            "and compares with the exact root; <b>Run geometry</b> moves the ring off centre (e / gap) or "
            "squeezes it (b / a): the cos and sin members of a pair then split. A run takes seconds (coarse) "
            "to a minute (fine) on the server"
            + (f", at most {self._time_limit():.0f} s." if self._time_limit() else ".")
        )

    # ---- computing -----------------------------------------------------------------------------
    def start(self, verify: bool) -> None:
        ctx = self.ctx
        if ctx is None:
            return
        s = self.settings
        e, b = (0.0, 1.0) if verify else (float(s.eccentricity), float(s.ellipticity))
        req = (ctx, verify, e, b, FEM_MESHES[s.mesh])
        self.services.status.set("fem", "finite elements running on the server…")
        self.spinner.visible = self.spinner.value = True
        self.stop.disabled, self.run.disabled, self.verify.disabled = False, True, True
        self.services.jobs.run("fem", self._work, req)

    def cancel(self) -> None:
        self.services.jobs.cancel("fem")
        self.services.status.set("fem", "finite elements cancelled", "warning")
        self._done()

    async def _work(self, req) -> None:
        ctx, verify, e, b, refine = req
        jobs, engine = self.services.jobs, self.services.engine
        gen = jobs.current("fem")
        m = ctx.mode
        key = work_key("fem", ctx.params, ctx.case, ctx.vessel, m.Omega, m.n, e, b, refine, COUNT)
        try:
            result = await engine.compute(key, tasks.fem_modes, ctx.params, ctx.case, ctx.vessel, COUNT,
                                          m.Omega, m.n, refine, e, b, self._time_limit(), priority=BACKGROUND)
        except ImportError:
            jobs.apply("fem", gen, self._failed, "the finite elements need the optional extra: "
                       "pip install 'microdisk[fem]' (scikit-fem)")
            return
        except Exception as exc:  # noqa: BLE001 - a bad geometry or the time limit: said on the page
            jobs.apply("fem", gen, self._failed, str(exc) or type(exc).__name__)
            return
        jobs.apply("fem", gen, self._apply, req, result)

    def _time_limit(self) -> float | None:
        limit = self.services.limits.time_limit_s
        return None if limit is None else TIME_LIMIT_FACTOR * limit

    def _failed(self, message: str) -> None:
        self.services.status.set("fem", f"finite elements: {message}", "error")
        self._done()

    def _done(self) -> None:
        self.spinner.visible = self.spinner.value = False
        self.stop.disabled, self.run.disabled, self.verify.disabled = True, False, False

    # ---- showing -------------------------------------------------------------------------------
    def _apply(self, req, result) -> None:
        self.result = (req, result)
        self.services.status.set("fem")
        self.result_html.object = report(req, result)
        self.download.disabled = False
        self._done()

    def _json(self):
        if self.result is None:
            return io.StringIO("{}")
        (ctx, verify, e, b, refine), result = self.result
        data = {"exact": ctx.mode.as_dict(), "verify": verify, "eccentricity": e, "ellipticity": b,
                "refine": refine, "dof": result.dof, "elements": result.elements, "timing_s": result.timing_s,
                "modes": [m.as_dict() for m in result.modes]}
        return io.StringIO(json.dumps(data, indent=1, default=str))


def nearest_of_n(result, mode: Mode) -> list:
    """The finite-element modes of the exact mode's n, nearest it first."""
    return sorted(result.with_n(mode.n), key=lambda f: abs(f.Omega - mode.Omega))


def report(req, result) -> str:
    """The HTML of a finite-element run: the comparison with the exact root (concentric) or the
    split pair (eccentric, elliptic), then every mode found."""
    ctx, verify, e, b, _ = req
    mode = ctx.mode
    factor = per_radian(ctx.units, abs(mode.Omega) / abs(mode.omega))   # time scale T = Omega / omega
    unit = html.escape(_unit_label(ctx.units))

    def show(z: complex, digits: int = 7, with_unit: bool = True) -> str:
        return f"{fmt_complex(z * factor, digits)} {unit}" if with_unit else fmt_complex(z * factor, digits)

    same = nearest_of_n(result, mode)
    head = f"{result.elements} elements, {result.dof} unknowns, {result.timing_s:.1f} s"
    if verify and same:
        diff = abs(same[0].Omega - mode.Omega) / abs(mode.Omega)
        line = (f"<b>n = {mode.n}</b>: finite elements {show(same[0].Omega)}, exact {show(mode.Omega)}: "
                f"relative difference <b class='md-fem-diff'>{diff:.2e}</b>")
    elif not same:
        line = f"no finite-element mode of n = {mode.n} among the {len(result.modes)} nearest the root"
    elif len(same) >= 2 and same[0].multiplicity == 1:
        lo, hi = sorted(same[:2], key=lambda f: abs(f.Omega))
        split = abs(hi.Omega - lo.Omega) / abs(mode.Omega)
        moved = abs(0.5 * (lo.Omega + hi.Omega) - mode.Omega) / abs(mode.Omega)
        line = (f"<b>n = {mode.n} pair at e / gap = {e:g}, b / a = {b:g}</b>: {show(lo.Omega, 6)} and "
                f"{show(hi.Omega, 6)}, split <b class='md-fem-split'>{split:.3e}</b> of |ω|; their mean "
                f"{moved:.2e} from the concentric exact root")
    else:
        line = (f"n = {mode.n}: {show(same[0].Omega, 6)}, multiplicity {same[0].multiplicity} "
                "(the pair has not split)")
    rows = "".join(
        f"<tr><td>{f.n}</td><td>{f.n_purity:.3f}</td><td>{f.multiplicity}</td>"
        f"<td>{show(f.Omega, 7, False)}</td><td>{abs(f.Omega) * factor:.6g}</td><td>{f.kind}</td></tr>"
        for f in result.modes)
    table = ("<table class='md-fem-table' style='font-size:0.85em'><tr><th>n</th><th>n purity</th>"
             f"<th>multiplicity</th><th>ω ({unit})</th><th>|ω|</th><th>kind</th></tr>{rows}</table>")
    return f"<p>{line} ({head})</p>{table}"
