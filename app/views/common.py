"""Shared helpers of the views: rows of mode data for Bokeh sources."""

from __future__ import annotations

import math

from solver.modes import Mode

from ..units import FREQUENCY_UNITS, complex_in, magnitude, si

TOOLTIPS = [
    ("n, index", "@n, @index"),
    ("ω", "@omega"),
    ("ω a1²/ν", "@Omega_nd"),
    ("|ω| a1²/ν", "@abs_nd{0.00000}"),
    ("frequency", "@freq"),
    ("decay time", "@decay"),
    ("damping ratio", "@damping{0.0000}"),
    ("kind", "@kind"),
]


def mode_row(mode: Mode, units: str) -> dict:
    """One source row for ``mode`` (display strings for the hover tool)."""
    z = complex_in(mode, units)
    return {
        "n": mode.n,
        "index": mode.index,
        "y": magnitude(mode, units),
        "re": z.real,
        "im": z.imag,
        "omega": f"{mode.omega.real:.5g} + {mode.omega.imag:.5g}j rad/s",
        "Omega_nd": f"{mode.Omega.real:.5g} + {mode.Omega.imag:.5g}j",
        "abs_nd": mode.abs_nd,
        "freq": si(mode.frequency_hz, "Hz") if mode.kind != "overdamped" else "0 (overdamped)",
        "decay": si(mode.decay_time, "s") if math.isfinite(mode.decay_time) else "∞ (undamped)",
        "damping": mode.damping_ratio,
        "kind": mode.kind,
    }


def empty_rows() -> dict:
    return {
        k: []
        for k in (
            "n",
            "index",
            "y",
            "re",
            "im",
            "omega",
            "Omega_nd",
            "abs_nd",
            "freq",
            "decay",
            "damping",
            "kind",
        )
    }


def rows(modes: list[Mode], units: str) -> dict:
    out = empty_rows()
    for m in modes:
        for k, v in mode_row(m, units).items():
            out[k].append(v)
    return out


def axis_label(units: str) -> str:
    return FREQUENCY_UNITS[units]
