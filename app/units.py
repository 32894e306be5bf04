"""Display units: SI prefixes, the frequency-unit toggle and the sidebar's slider specifications."""

from __future__ import annotations

import math
from dataclasses import dataclass

from solver.modes import Mode

#: the SI prefixes shown, largest first (the one table: :func:`si` and the Bokeh tick formatters)
PREFIXES: tuple[tuple[float, str], ...] = (
    (1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"),
    (1e-12, "p"),
)

FREQUENCY_UNITS = {"Hz": "|ω|/2π (Hz)", "rad/s": "|ω| (rad/s)", "nondim": "|ω| a1²/ν"}


def si(value: float, unit: str, digits: int = 4) -> str:
    """``value`` with an SI prefix, e.g. si(2e6, 'Pa') -> '2 MPa'."""
    if value == 0 or not math.isfinite(value):
        return f"{value:.{digits}g} {unit}".strip()
    for factor, prefix in PREFIXES:
        if abs(value) >= factor * 0.9995:
            return f"{value / factor:.{digits}g} {prefix}{unit}".strip()
    return f"{value:.{digits}g} {unit}".strip()


def per_radian(units: str, time_scale: float) -> float:
    """The factor from a nondimensional omega a1²/nu to ``units`` ('nondim', 'rad/s' or 'Hz'):
    1, 1/T or 1/(2 pi T) with T = a1²/nu the time scale (s).  The one unit conversion."""
    if units == "nondim":
        return 1.0
    return 1.0 / time_scale / (2 * math.pi if units == "Hz" else 1.0)


def complex_in(mode: Mode, units: str) -> complex:
    """omega of ``mode`` in the chosen unit (Hz: omega/2 pi)."""
    if units == "nondim":
        return mode.Omega
    return mode.omega * per_radian(units, 1.0)


def magnitude(mode: Mode, units: str) -> float:
    """|omega| of ``mode`` in the chosen frequency unit."""
    return abs(complex_in(mode, units))


def fmt_complex(z: complex, digits: int = 5) -> str:
    sign = "+" if z.imag >= 0 else "−"
    return f"{z.real:.{digits}g} {sign} {abs(z.imag):.{digits}g}j"


@dataclass(frozen=True)
class SliderSpec:
    """One sidebar slider: the state attribute, its label, unit and range in display units.

    ``log``: the slider moves log10 of the SI value; otherwise SI = value * ``scale``."""

    attr: str
    label: str
    unit: str
    start: float
    end: float
    step: float
    scale: float = 1.0
    log: bool = False
    help: str = ""     # the symbol in plain words (the slider's tooltip)


SLIDERS: tuple[SliderSpec, ...] = (
    SliderSpec("a1_um", "a1, ring inner radius", "µm", 0.5, 50.0, 0.1, 1e-6,
               help="a1: the radius of the hole inside the ring, filled with the inner fluid."),
    SliderSpec("ring_um", "ring thickness a2 − a1", "µm", 0.05, 10.0, 0.05, 1e-6,
               help="a2 − a1: how thick the elastic ring is; a2 is its outer radius."),
    SliderSpec("gap_um", "gap a3 − a2", "µm", 0.1, 100.0, 0.1, 1e-6,
               help="a3 − a2: the width of the outer fluid layer between the ring and the vessel wall."),
    SliderSpec("vessel_um", "vessel thickness a4 − a3", "µm", 0.05, 20.0, 0.05, 1e-6,
               help="a4 − a3: how thick the vessel wall is (it matters for the elastic vessel only)."),
    SliderSpec("log_E1", "E1, ring Young's modulus", "Pa", 4.0, 12.0, 0.02, log=True,
               help="E1: the ring's stiffness (Young's modulus, plane strain). Stiffer rings ring faster."),
    SliderSpec("log_E2", "E2, vessel Young's modulus", "Pa", 4.0, 12.0, 0.02, log=True,
               help="E2: the vessel wall's stiffness; a very stiff vessel behaves as a rigid one."),
    SliderSpec("rho_s1", "ρs1, ring density", "kg/m³", 100.0, 20000.0, 10.0,
               help="ρs1: the mass per volume of the ring's material."),
    SliderSpec("rho_s2", "ρs2, vessel density", "kg/m³", 100.0, 20000.0, 10.0,
               help="ρs2: the mass per volume of the vessel wall."),
    SliderSpec("poisson1", "ν1, ring Poisson ratio", "", -0.95, 0.49, 0.01,
               help="ν1: how much the ring's material thins when stretched (Poisson's ratio, below 0.5)."),
    SliderSpec("poisson2", "ν2, vessel Poisson ratio", "", -0.95, 0.49, 0.01,
               help="ν2: Poisson's ratio of the vessel wall."),
    SliderSpec("rho_f1", "ρf1, inner fluid density", "kg/m³", 0.5, 3000.0, 0.5,
               help="ρf1: the density of the fluid inside the ring."),
    SliderSpec("rho_f2", "ρf2, outer fluid density", "kg/m³", 0.5, 3000.0, 0.5,
               help="ρf2: the density of the fluid between the ring and the vessel."),
    SliderSpec("log_eta1", "η1, inner fluid viscosity", "Pa·s", -6.0, 1.0, 0.02, log=True,
               help="η1: the viscosity of the inner fluid; water is 1 mPa·s, glycerol about 1 Pa·s."),
    SliderSpec("log_eta2", "η2, outer fluid viscosity", "Pa·s", -6.0, 1.0, 0.02, log=True,
               help="η2: the viscosity of the outer fluid; it sets the viscous time a1²/ν that scales ω."),
    SliderSpec("c1", "c1, inner sound speed", "m/s", 100.0, 5000.0, 10.0,
               help="c1: the speed of sound in the inner fluid (1500 m/s in water); ∞: incompressible."),
    SliderSpec("c2", "c2, outer sound speed", "m/s", 100.0, 5000.0, 10.0,
               help="c2: the speed of sound in the outer fluid."),
)

SPEC = {s.attr: s for s in SLIDERS}


def _prefix_js(value: str, unit: str, trim: bool = True) -> str:
    """JavaScript that formats ``value`` (an expression) to 3 digits with an SI prefix from
    :data:`PREFIXES`; ``trim``: without trailing zeros ('2 mPa·s', axis ticks), else '2.00 mPa·s'."""
    table = ", ".join(f"[{f:g}, '{p}']" for f, p in PREFIXES)
    plus = "+" if trim else ""
    return f"""
const v = {value};
if (v === 0) return '0';
const a = Math.abs(v);
for (const [f, s] of [{table}]) {{
  if (a >= f * 0.9995) return {plus}(v / f).toPrecision(3) + ' ' + s + {unit!r};
}}
return v.toExponential(2) + ' ' + {unit!r};
"""


def si_formatter(unit: str):
    """Bokeh ticks with an SI prefix and ``unit`` (e.g. '12.5 kHz', '20 µm'), as :func:`si`."""
    from bokeh.models import CustomJSTickFormatter

    return CustomJSTickFormatter(code=_prefix_js("tick", unit))


def log_formatter(unit: str):
    """Bokeh ticks for a slider that moves log10 of the SI value: the SI value with a prefix."""
    from bokeh.models import CustomJSTickFormatter

    return CustomJSTickFormatter(code=_prefix_js("Math.pow(10, tick)", unit, trim=False))
