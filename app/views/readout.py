"""The selected mode's numbers (``md-readout``) and the message area (``md-status``)."""

from __future__ import annotations

import html
import math
from collections.abc import Callable

from solver.modes import Mode

from ..units import fmt_complex, si
from .common import LiveHTML

#: a 'computing…' message shows once its work has taken BUSY_AFTER_S (s): sent at once, the
#: spectrum's went out ahead of a key press's roots (~0.1 s later) and the page laid it out first
BUSY_AFTER_S = 0.15


def readout_html(mode: Mode | None, certified: bool = True) -> str:
    if mode is None:
        return "<span>No mode selected (computing…)</span>"
    parts = [
        f"<b>n = {mode.n}</b>, index {mode.index} ({mode.kind})",
        f"ω a1²/ν = {fmt_complex(mode.Omega, 6)}",
        f"|ω| a1²/ν = <b class='md-abs-nd'>{mode.abs_nd:.6g}</b>",
        f"ω = {fmt_complex(mode.omega, 6)} rad/s",
    ]
    if mode.kind == "overdamped":
        parts.append("no oscillation (overdamped)")
    else:
        parts.append(f"f = {si(mode.frequency_hz, 'Hz')}")
    parts.append(f"decay time {si(mode.decay_time, 's')}" if math.isfinite(mode.decay_time) else "undamped")
    parts.append(f"damping ratio {mode.damping_ratio:.4g}")
    if mode.precision.startswith("mp"):
        parts.append(f"<span class='md-precision' title='{html.escape(mode.digits)}'>error ≤ "
                     f"{mode.error_estimate:.0e} (mpmath, {mode.precision[2:]} digits)</span>")
    else:
        parts.append(f"<span class='md-precision'>error ≤ {mode.error_estimate:.0e}</span>")
    if not certified:
        parts.append("<span style='color:#b00'>not certified</span>")
    return " · ".join(parts)


class ReadoutView:
    def __init__(self) -> None:
        self.panel = LiveHTML(
            readout_html(None),
            css_classes=["md-readout"],
            sizing_mode="stretch_width",
            styles={
                "font-size": "1.05em",
                "padding": "4px 8px",
                "background": "rgba(31, 119, 180, 0.08)",  # a tint of the accent: light and dark themes
                "border-radius": "4px",
                # two lines whatever the digits: a readout whose height changed with its text made
                # the browser lay out (and repaint) the whole page at each update of a drag
                "min-height": "3.4em",
            },
        )

    def update(self, mode: Mode | None, certified: bool = True) -> None:
        self.panel.object = readout_html(mode, certified)


class StatusView:
    """Messages by source; errors in red, never a traceback."""

    def __init__(self) -> None:
        self.messages: dict[str, tuple[str, str]] = {}
        self.panel = LiveHTML(
            "<span>ready</span>",
            css_classes=["md-status"],
            sizing_mode="stretch_width",
            styles={"font-size": "0.9em", "padding": "2px 8px"},
        )

    def set_later(self, jobs, source: str, text: str, still: Callable[[], bool]) -> None:
        """``set(source, text)`` BUSY_AFTER_S from now (``jobs``: the session's
        :class:`app.jobs.SessionJobs`), if the work is ``still()`` pending then."""
        jobs.apply_later(BUSY_AFTER_S, lambda: self.set(source, text) if still() else None)

    def set(self, source: str, text: str = "", level: str = "info") -> None:
        if text:
            self.messages[source] = (text, level)
        else:
            self.messages.pop(source, None)
        self._render()

    def _render(self) -> None:
        colors = {"info": "inherit", "warning": "#c77c00", "error": "#d62728"}  # legible on light and dark
        items = [
            f"<div class='md-msg md-{lvl}' style='color:{colors[lvl]}'>{html.escape(t)}</div>"
            for t, lvl in self.messages.values()
        ]
        self.panel.object = "".join(items) or "<span>ready</span>"
