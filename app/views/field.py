"""Mode view (paper Figs 5-13): a field over the cross-section with the deformed ring and vessel,
velocity arrows and streamlines; phase slider and player for an oscillatory mode, decay view for an
overdamped one."""

from __future__ import annotations

import io
import math
from collections.abc import Callable

import numpy as np
import panel as pn
from bokeh.models import (
    ColorBar,
    ColumnDataSource,
    CustomJSTickFormatter,
    Image,
    Line,
    LinearColorMapper,
    MultiLine,
    Scatter,
    Segment,
    Title,
)
from bokeh.palettes import Viridis256
from bokeh.plotting import figure

from solver.fields import Quantity

from ..widgets import checkbox
from .common import COMPACT_JS, SIGNED, LiveHTML, add_glyph, button_group_stylesheet, color_range, image_data

#: streamline colour on each colour map: white vanishes in RdBu's pale middle, dark in Viridis' dark end
STREAM_COLORS = {"signed": "#222222", "magnitude": "white"}


class FieldView:
    """The field of the selected mode; its controls are made from the state's parameters
    (``quantity``, ``arrows``, ``streamlines``, ``member``: in the URL), the phase slider feeds
    ``state.phase`` on release."""

    def __init__(self, quantities: dict[str, Quantity], on_change: Callable[[], None], state) -> None:
        self.quantities = quantities
        self.state = state
        self.quantity = pn.widgets.Select.from_param(
            state.param.quantity, name="field", options={q.label: k for k, q in quantities.items()},
            width=220,
        )
        self.arrows = checkbox(state, "arrows", "velocity arrows")
        self.stream = checkbox(state, "streamlines", "streamlines")
        # the degenerate pair (n >= 1, the paper's Fig. 9): the same mode turned by pi / 2n
        self.member = pn.widgets.RadioButtonGroup.from_param(
            state.param.member, name="member", options={"cos nθ member": "cos", "sin nθ member": "sin"},
            css_classes=["md-pair"], visible=False, stylesheets=[button_group_stylesheet()],
        )
        self.phase = pn.widgets.FloatSlider(
            name="phase ωt (rad)", start=0, end=2 * math.pi, step=math.pi / 12, value=0.0, width=260
        )
        self.player = pn.widgets.Player(
            name="play",
            start=0,
            end=23,
            value=0,
            interval=400,
            loop_policy="loop",
            width=260,
            show_loop_controls=False,
            visible=False,
        )
        self.player.param.watch(lambda e: setattr(self.phase, "value", e.new * math.pi / 12), "value")
        # the decay view's time is the state's (URL ``decay``), set on release
        self.decay = pn.widgets.FloatSlider(
            name="time t/τ (decay view)", start=0, end=3, step=0.1, value=state.decay, width=260,
            visible=False,
        )
        self.decay.param.watch(lambda e: setattr(state, "decay", e.new), "value_throttled")
        state.param.watch(lambda e: setattr(self.decay, "value", e.new), "decay")
        state.param.watch(lambda e: pn.state.execute(self._redraw_decay, schedule=True), "decay")
        state.param.watch(lambda *e: on_change(), ["quantity", "arrows", "streamlines", "member"])
        self.phase.param.watch(lambda e: on_change(), "value_throttled")
        self.phase.param.watch(lambda e: on_change() if self.player.visible else None, "value")
        self.fig = figure(
            name="md-field-figure",
            height=520,
            width=560,   # scaled down to the width there is (a narrow window), never up
            sizing_mode="scale_width",
            max_width=560,
            min_border_right=24,
            match_aspect=True,
            tools="pan,wheel_zoom,box_zoom,reset,save",
            x_axis_label="x (µm)",
            y_axis_label="y (µm)",
            title=Title(text="Mode field"),
        )
        self.fig.toolbar.logo = None
        self.image = ColumnDataSource({"image": [], "x": [], "y": [], "dw": [], "dh": []})
        self.mapper = LinearColorMapper(palette=Viridis256, nan_color=(0, 0, 0, 0))
        add_glyph(self.fig, Image(image="image", x="x", y="y", dw="dw", dh="dh", color_mapper=self.mapper),
                  self.image)
        # below the plot: room for the title (quantity and unit) and the tick labels at any width
        self.colorbar = ColorBar(color_mapper=self.mapper, orientation="horizontal", height=12, padding=8,
                                 label_standoff=4, title_standoff=4, title_text_font_size="10pt",
                                 title_text_font_style="normal",
                                 # fixed: BokehJS does not redraw the labels of a new formatter
                                 formatter=CustomJSTickFormatter(code=COMPACT_JS))
        self.fig.add_layout(self.colorbar, "below")
        self.lines = ColumnDataSource({"xs": [], "ys": [], "color": []})
        add_glyph(self.fig, MultiLine(xs="xs", ys="ys", line_color="color", line_width=2.5), self.lines)
        self.stream_src = ColumnDataSource({"x": np.zeros(0, np.float32), "y": np.zeros(0, np.float32)},
                                           name="md-streamlines")
        self.stream_line = Line(x="x", y="y", line_color=STREAM_COLORS["magnitude"], line_width=1,
                                line_alpha=0.8)
        add_glyph(self.fig, self.stream_line, self.stream_src)
        self.arrow_src = ColumnDataSource({"x0": [], "y0": [], "x1": [], "y1": []})
        add_glyph(self.fig, Segment(x0="x0", y0="y0", x1="x1", y1="y1", line_color="black", line_width=1.2),
                  self.arrow_src)
        add_glyph(self.fig, Scatter(x="x1", y="y1", size=3, fill_color="black", line_color="black"),
                  self.arrow_src)
        self.caption = LiveHTML(
            "", styles={"font-size": "0.85em"}, sizing_mode="stretch_width", css_classes=["md-field-caption"]
        )
        self.download = pn.widgets.FileDownload(
            callback=self._npz, filename="microdisk-field.npz", label="Download field (NPZ)", width=200
        )
        self._data: dict | None = None
        plot = pn.Column(pn.pane.Bokeh(self.fig, sizing_mode="stretch_width", max_width=560), self.caption,
                         sizing_mode="stretch_width", min_width=300, max_width=560)
        if state.present:  # a projector: the few controls a lecture needs, in one row above the plot
            self.fig.height = 400
            self.panel = pn.Column(pn.Row(self.quantity, self.member, self.player), plot,
                                   sizing_mode="stretch_width", css_classes=["md-field"])
            return
        controls = pn.Column(self.quantity, self.member, self.arrows, self.stream, self.phase, self.player,
                             self.decay, self.download, width=280)
        # the plot goes under the controls where the window is too narrow for both side by side
        self.panel = pn.FlexBox(controls, plot, flex_wrap="wrap", align_items="flex-start",
                                sizing_mode="stretch_width", css_classes=["md-field"])

    def request(self) -> tuple[str, float, bool, bool, str]:
        st = self.state
        return st.quantity, float(self.phase.value), st.arrows, st.streamlines, st.member

    def set_mode(self, mode) -> None:
        """The pair toggle exists for n >= 1 (n = 0 is not degenerate)."""
        self.member.visible = mode.n >= 1
        if mode.n == 0:
            self.state.member = "cos"

    def update(self, data: dict, mode) -> None:
        """Draw :func:`app.tasks.field_data`'s ``data`` of ``mode``; its streamlines too if they are in
        it (else :meth:`set_streamlines` draws them)."""
        self._data = data
        if data.get("stream_xy") is not None:
            self.set_streamlines(data["stream_xy"])
        self.player.visible = data["oscillates"]
        self.phase.visible = data["oscillates"]
        self.decay.visible = not data["oscillates"]
        self._draw(data, 1.0 if data["oscillates"] else math.exp(-self.state.decay))
        q = self.quantities.get(data["quantity"])
        label, unit = (q.label, q.unit) if q else (data["quantity"], "")
        self.colorbar.title = f"{label} ({unit})" if unit else label
        if data["oscillates"]:
            text = (
                f"{label} ({unit}) at phase ωt = {data['phase']:.2f} rad; ring displacement drawn "
                f"0.1 a1 at its largest (1 nm amplitude)."
            )
        else:
            tau = 1 / mode.omega.imag if mode.omega.imag > 0 else math.inf
            text = (
                f"{label} ({unit}). <b>Overdamped mode</b>: ω is purely imaginary, the pattern does not "
                f"oscillate, it keeps its shape and decays as exp(−t/τ), τ = {tau:.4g} s. Use the time "
                f"slider to see the decay (fixed colour scale). No phase to animate."
            )
        member = " (sin nθ member: the cos member turned by π/2n, same colour scale)" \
            if data.get("member") == "sin" else ""
        self.caption.object = (f"n = {mode.n}, root {mode.index}{member}, |ω| a1²/ν = {mode.abs_nd:.6g}. "
                               + text)

    def set_streamlines(self, xy: tuple[np.ndarray, np.ndarray] | None) -> None:
        """The streamlines drawn (x, y in µm, NaN-separated), or none."""
        empty = np.zeros(0, np.float32)
        sx, sy = xy if xy is not None else (empty, empty)
        self.stream_src.data = {"x": sx, "y": sy}

    def _redraw_decay(self) -> None:
        if self._data is not None and not self._data["oscillates"]:
            self._draw(self._data, math.exp(-self.state.decay))

    def _draw(self, data: dict, factor: float) -> None:
        v = data["values"]
        finite = v[np.isfinite(v)]
        q = data["quantity"]
        if finite.size:
            # the pair's members share the cos member's colour scale
            color_range(self.mapper, q, data.get("scale") or np.max(np.abs(finite)))
        self.stream_line.line_color = STREAM_COLORS["signed" if q in SIGNED else "magnitude"]
        self.image.data = image_data(data["x"], data["y"], v * factor)
        xs, ys, colors = [], [], []
        primary = set(data.get("primary", ()))   # the first solid's surfaces (the paper's ring)
        for name, (ox, oy) in data["outlines"].items():
            xs.append(np.asarray(ox) * 1e6)
            ys.append(np.asarray(oy) * 1e6)
            colors.append("#d62728" if name in primary else "#444444")
        self.lines.data = {"xs": xs, "ys": ys, "color": colors}
        if data["arrows"] is not None:
            ax, ay, u, w = data["arrows"]
            X, Y = np.meshgrid(ax * 1e6, ay * 1e6)
            ok = np.isfinite(u) & np.isfinite(w)
            mag = np.hypot(np.where(ok, u, 0), np.where(ok, w, 0))
            scale = (ax[1] - ax[0]) * 1e6 * 0.9 / (mag.max() or 1.0) * factor
            ok &= mag > 1e-3 * (mag.max() or 1.0)
            self.arrow_src.data = {
                "x0": X[ok],
                "y0": Y[ok],
                "x1": X[ok] + u[ok] * scale,
                "y1": Y[ok] + w[ok] * scale,
            }
        else:
            self.arrow_src.data = {"x0": [], "y0": [], "x1": [], "y1": []}

    def _npz(self) -> io.BytesIO:
        """The field as drawn: ``values`` at the picture's time (an overdamped mode's decay view:
        times exp(-t/tau), ``t_over_tau``), in single precision (display data: ~7 digits;
        ``python -m solver field`` writes double precision)."""
        buf = io.BytesIO()
        d = self._data or {}
        t_over_tau = 0.0 if d.get("oscillates", True) else float(self.state.decay)
        values = np.asarray(d.get("values", []), np.float32)
        np.savez_compressed(
            buf,
            x=d.get("x", []),
            y=d.get("y", []),
            values=values * np.float32(math.exp(-t_over_tau)),
            precision="float32 display data (~7 significant digits); python -m solver field writes float64",
            t_over_tau=t_over_tau,
            region=d.get("region", []),
            quantity=d.get("quantity", ""),
            phase=d.get("phase", 0.0),
            member=d.get("member", "cos"),
            n=d.get("n", -1),
            index=d.get("index", -1),
            omega=np.complex128(d.get("omega", np.nan)),
            omega_nd=np.complex128(d.get("omega_nd", np.nan)),
            configuration=d.get("configuration", "{}"),
        )
        buf.seek(0)
        return buf
