"""The finite-element tab (``md-fem``): the selected mode checked by an independent method, and the
geometries the Bessel solution cannot do (an eccentric or elliptic ring: the split pair).

Both runs are one engine task each (:func:`app.tasks.fem_modes`, background priority, the
server's time limit), cancellable; the result is a table of the finite-element modes nearest the
selected root, with their dominant circumferential number, its share of the energy and the
difference from the exact root.  A geometry run also brings the fields of the pair of the selected
n (sampled on the worker, :func:`app.tasks.fem_pair`): its cos (y-even) and sin (y-odd) members
side by side on one colour scale (``md-fem-fields``), the quantity chosen there (instant: every
offered quantity comes with the run).
"""

from __future__ import annotations

import html
import io
import json

import numpy as np
import panel as pn
from bokeh.models import (
    ColorBar,
    ColumnDataSource,
    CustomJSTickFormatter,
    Image,
    LinearColorMapper,
    MultiLine,
    Title,
)
from bokeh.palettes import Viridis256
from bokeh.plotting import figure

from solver.fields import QUANTITIES
from solver.modes import Mode

from .. import tasks
from ..engine import BACKGROUND, work_key
from ..state import FEM_MESHES, FEM_QUANTITIES
from ..units import fmt_complex, per_radian
from .common import COMPACT_JS, LiveHTML, add_glyph, color_range, image_data
from .context import ModeContext, Services

#: finite-element modes computed per run (nearest the selected root)
COUNT = 6
#: a finite-element run may take this many times the server's time limit of one computation
TIME_LIMIT_FACTOR = 4.0


#: what a member is, for the pair's titles
MEMBER_WORDS = {"cos": "cos (y-even)", "sin": "sin (y-odd)", "mixed": "mixed"}


def _unit_label(units: str) -> str:
    return {"nondim": "ω a1²/ν", "Hz": "Hz", "rad/s": "rad/s"}[units]


def formatter(ctx: ModeContext):
    """(z -> the nondimensional root z in the context's unit, as plain text; the unit's label; the
    factor from nondimensional to that unit)."""
    mode = ctx.mode
    factor = per_radian(ctx.units, abs(mode.Omega) / abs(mode.omega))   # time scale T = Omega / omega
    unit = _unit_label(ctx.units)

    def show(z: complex, digits: int = 7, with_unit: bool = True) -> str:
        text = fmt_complex(z * factor, digits)
        return f"{text} {unit}" if with_unit else text

    return show, unit, factor


class PairFields:
    """The two members of a pair side by side (``md-fem-fields``): one Bokeh image each, one colour
    mapper for both (the same colour scale), the deformed ring drawn over, the root as title."""

    def __init__(self, settings) -> None:
        self.settings = settings
        self.pair: list[dict] = []
        self.titles: list[str] = []
        self.quantity = pn.widgets.Select.from_param(
            settings.param.quantity, name="pair field", width=220, css_classes=["md-fem-quantity"],
            options={QUANTITIES[q].label: q for q in FEM_QUANTITIES})
        self.mapper = LinearColorMapper(palette=Viridis256, nan_color=(0, 0, 0, 0))
        self.figures, self.images, self.lines, self.bars = [], [], [], []
        for _ in range(2):
            fig = figure(height=340, width=320, sizing_mode="scale_width", max_width=360, match_aspect=True,
                         tools="pan,wheel_zoom,reset,save", x_axis_label="x (µm)", y_axis_label="y (µm)",
                         title=Title(text="", text_font_size="10pt"))   # a model: a str title is not
            fig.toolbar.logo = None                                     # converted in every context
            image = ColumnDataSource({"image": [], "x": [], "y": [], "dw": [], "dh": []})
            glyph = Image(image="image", x="x", y="y", dw="dw", dh="dh", color_mapper=self.mapper)
            add_glyph(fig, glyph, image)
            lines = ColumnDataSource({"xs": [], "ys": [], "color": []})
            add_glyph(fig, MultiLine(xs="xs", ys="ys", line_color="color", line_width=2), lines)
            bar = ColorBar(color_mapper=self.mapper, orientation="horizontal", height=10, padding=6,
                           title_text_font_size="9pt", title_text_font_style="normal",
                           formatter=CustomJSTickFormatter(code=COMPACT_JS))
            fig.add_layout(bar, "below")
            self.figures.append(fig)
            self.images.append(image)
            self.lines.append(lines)
            self.bars.append(bar)
        self.caption = LiveHTML("", styles={"font-size": "0.85em"}, css_classes=["md-fem-fields-caption"])
        self.panel = pn.Column(
            self.quantity,
            pn.Row(*(pn.pane.Bokeh(f, sizing_mode="stretch_width", max_width=360) for f in self.figures),
                   sizing_mode="stretch_width"),
            self.caption, visible=False, sizing_mode="stretch_width", css_classes=["md-fem-fields"])
        settings.param.watch(lambda e: self.draw(), "quantity")

    def show(self, pair: list[dict], titles: list[str], caption: str) -> None:
        """Draw ``pair`` (members of :func:`app.tasks.fem_pair`) with their ``titles``; none: hidden."""
        self.pair, self.titles = pair, titles
        self.caption.object = caption
        self.panel.visible = bool(pair)
        self.draw()

    def shared_range(self) -> float:
        """The largest |value| of the quantity over both members: the one colour scale."""
        q = self.settings.quantity
        values = [np.abs(m["fields"][q][np.isfinite(m["fields"][q])]) for m in self.pair]
        return max((float(v.max()) for v in values if v.size), default=1.0)

    def draw(self) -> None:
        if not self.pair:
            return
        q = self.settings.quantity
        color_range(self.mapper, q, self.shared_range())
        info = QUANTITIES[q]
        for k, fig in enumerate(self.figures):
            member = self.pair[k] if k < len(self.pair) else None
            fig.visible = member is not None
            if member is None:
                continue
            self.images[k].data = image_data(member["x"], member["y"], member["fields"][q])
            primary = set(member["primary"])
            outlines = member["outlines"]
            self.lines[k].data = {"xs": [np.asarray(x) * 1e6 for x, _ in outlines.values()],
                                  "ys": [np.asarray(y) * 1e6 for _, y in outlines.values()],
                                  "color": ["#d62728" if name in primary else "#444444" for name in outlines]}
            fig.title.text = self.titles[k]
            self.bars[k].title = f"{info.label} ({info.unit})" if info.unit else info.label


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
        self.pair = PairFields(s)
        self.panel = pn.Column(
            self.info,
            pn.Row(self.widgets["mesh"], self.verify),
            pn.Row(self.widgets["eccentricity"], self.widgets["ellipticity"], self.run, self.stop,
                   self.spinner),
            self.result_html,
            self.pair.panel,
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
            "squeezes it (b / a): the cos and sin members of a pair then split, and their fields are "
            "shown side by side. A run takes seconds (coarse) "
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
        quantities = () if verify else FEM_QUANTITIES        # a geometry run brings the pair's fields
        key = work_key("fem", ctx.params, ctx.case, ctx.vessel, m.Omega, m.n, e, b, refine, COUNT, quantities,
                       tasks.FEM_FIELD_SIZE)
        try:
            result = await engine.compute(key, tasks.fem_modes, ctx.params, ctx.case, ctx.vessel, COUNT,
                                          m.Omega, m.n, refine, e, b, self._time_limit(), quantities,
                                          tasks.FEM_FIELD_SIZE, priority=BACKGROUND)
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
    def _apply(self, req, run: dict) -> None:
        result = run["result"]
        self.result = (req, result)
        self.services.status.set("fem")
        self.result_html.object = report(req, result)
        ctx, verify, e, b, _ = req
        show, unit, _ = formatter(ctx)
        pair = run["pair"]
        titles = [f"{MEMBER_WORDS.get(m['member'], m['member'])}: ω = {show(m['Omega'], 6, False)}"
                  for m in pair]
        caption = (f"n = {ctx.mode.n} at e / gap = {e:g}, b / a = {b:g}, ω in {html.escape(unit)}: the "
                   "pair's members (parity about the x axis, the direction of the shift) on one colour "
                   "scale, real field at phase 0; the ring displacement drawn 0.1 a1 at its largest (1 nm "
                   "amplitude).") if pair else ""
        self.pair.show(pair, titles, caption)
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
    plain, unit, factor = formatter(ctx)
    unit = html.escape(unit)

    def show(z: complex, digits: int = 7, with_unit: bool = True) -> str:
        return html.escape(plain(z, digits, with_unit))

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
        line = (f"<b>n = {mode.n} pair at e / gap = {e:g}, b / a = {b:g}</b>: {show(lo.Omega, 6)} "
                f"({lo.member}) and {show(hi.Omega, 6)} ({hi.member}), split "
                f"<b class='md-fem-split'>{split:.3e}</b> of |ω|; their mean "
                f"{moved:.2e} from the concentric exact root")
    else:
        line = (f"n = {mode.n}: {show(same[0].Omega, 6)}, multiplicity {same[0].multiplicity} "
                "(the pair has not split)")
    rows = "".join(
        f"<tr><td>{f.n}</td><td>{f.n_purity:.3f}</td><td>{f.multiplicity}</td><td>{f.member}</td>"
        f"<td>{show(f.Omega, 7, False)}</td><td>{abs(f.Omega) * factor:.6g}</td><td>{f.kind}</td></tr>"
        for f in result.modes)
    table = ("<table class='md-fem-table' style='font-size:0.85em'><tr><th>n</th><th>n purity</th>"
             f"<th>multiplicity</th><th>member</th><th>ω ({unit})</th><th>|ω|</th><th>kind</th></tr>{rows}"
             "</table>")
    return f"<p>{line} ({head})</p>{table}"
