"""SI parameters of the micro-ring / fluid / vessel system, with the paper's names.

Index 1 is the inner fluid and the ring (micro-structure), index 2 the outer fluid and the
vessel.  Radii (El Baroudi & Razafimahery, Fig. 1 and Table 1):

* ``a1`` inner radius of the ring (= radius of the inner fluid core), m
* ``a2`` outer radius of the ring, m
* ``a3`` inner radius of the vessel (outer edge of the fluid annulus), m
* ``a4`` outer radius of the elastic vessel, m

No numerics here: only the data, its validation and the presets.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

CASES = ("vacuum", "outer", "both")
VESSELS = ("rigid", "elastic")

#: Units of every parameter, for messages and displays.
UNITS: dict[str, str] = {
    "a1": "m", "a2": "m", "a3": "m", "a4": "m",
    "rho_f1": "kg/m^3", "rho_f2": "kg/m^3",
    "eta1": "Pa s", "eta2": "Pa s",
    "c1": "m/s", "c2": "m/s",
    "rho_s1": "kg/m^3", "rho_s2": "kg/m^3",
    "E1": "Pa", "E2": "Pa",
    "poisson1": "", "poisson2": "",
}

DESCRIPTIONS: dict[str, str] = {
    "a1": "inner radius of the ring (inner fluid radius)",
    "a2": "outer radius of the ring",
    "a3": "inner radius of the vessel",
    "a4": "outer radius of the vessel",
    "rho_f1": "inner fluid density", "rho_f2": "outer fluid density",
    "eta1": "inner fluid dynamic viscosity", "eta2": "outer fluid dynamic viscosity",
    "c1": "inner fluid speed of sound (inf: incompressible)",
    "c2": "outer fluid speed of sound (inf: incompressible)",
    "rho_s1": "ring density", "rho_s2": "vessel density",
    "E1": "ring Young's modulus", "E2": "vessel Young's modulus",
    "poisson1": "ring Poisson ratio", "poisson2": "vessel Poisson ratio",
}


class ParameterError(ValueError):
    """An input that is physically impossible; the message names the parameter and the rule."""


@dataclass(frozen=True)
class Parameters:
    """Geometry and materials, SI units (see the module docstring for the names)."""

    a1: float = 5e-6
    a2: float = 5.5e-6
    a3: float = 15e-6
    a4: float = 15.5e-6
    rho_f1: float = 1000.0
    rho_f2: float = 1000.0
    eta1: float = 0.01
    eta2: float = 0.01
    c1: float = 1500.0
    c2: float = 1500.0
    rho_s1: float = 1200.0
    rho_s2: float = 1200.0
    E1: float = 2e6
    E2: float = 6e7
    poisson1: float = 0.4
    poisson2: float = 0.4

    def __post_init__(self) -> None:
        validate(self)

    def replace(self, **changes: float) -> Parameters:
        """A copy with some values changed (validated)."""
        unknown = set(changes) - set(names())
        if unknown:
            raise ParameterError(f"unknown parameter {sorted(unknown)[0]!r}; known: {', '.join(names())}")
        return replace(self, **{k: float(v) for k, v in changes.items()})

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def as_json(self) -> dict[str, float | str]:
        """:meth:`as_dict` for a JSON file: an infinite speed of sound (incompressible) as
        ``"inf"``, as a stack's layers write it (strict JSON has no Infinity)."""
        return {k: "inf" if math.isinf(v) else v for k, v in asdict(self).items()}

    @property
    def nu2(self) -> float:
        """Kinematic viscosity of the outer fluid, eta2/rho_f2 (m^2/s): the paper's scale nu."""
        return self.eta2 / self.rho_f2

    @property
    def time_scale(self) -> float:
        """a1^2/nu (s): omega * time_scale is the paper's nondimensional frequency."""
        return self.a1**2 / self.nu2


def names() -> tuple[str, ...]:
    return tuple(f.name for f in fields(Parameters))


def _fmt(value: float) -> str:
    return f"{value:.6g}"


def validate(p: Parameters) -> None:
    """Raise :class:`ParameterError` for any impossible value; return None otherwise."""
    for name in names():
        value = getattr(p, name)
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ParameterError(f"{name} must be a number (got {value!r})")
        if math.isnan(value):
            raise ParameterError(f"{name} must be a number (got NaN)")
        infinite_allowed = name in ("c1", "c2")
        if math.isinf(value) and not (infinite_allowed and value > 0):
            raise ParameterError(f"{name} must be finite (got {value})")
    for name in ("a1", "rho_f1", "rho_f2", "eta1", "eta2", "c1", "c2",
                 "rho_s1", "rho_s2", "E1", "E2"):
        value = getattr(p, name)
        if value <= 0:
            unit = UNITS[name]
            raise ParameterError(f"{name} must be positive (got {name}={_fmt(value)} {unit})".rstrip())
    for lower, upper in (("a1", "a2"), ("a2", "a3"), ("a3", "a4")):
        lo, hi = getattr(p, lower), getattr(p, upper)
        if not hi > lo:
            raise ParameterError(
                f"{upper} must be greater than {lower} (got {upper}={_fmt(hi)} m, {lower}={_fmt(lo)} m)")
    for name in ("poisson1", "poisson2"):
        value = getattr(p, name)
        if not -1.0 < value < 0.5:
            raise ParameterError(f"{name} must lie in (-1, 0.5) (got {name}={_fmt(value)})")


def check_case(case: str, vessel: str) -> None:
    if case not in CASES:
        raise ParameterError(f"case must be one of {', '.join(CASES)} (got {case!r})")
    if vessel not in VESSELS:
        raise ParameterError(f"vessel must be one of {', '.join(VESSELS)} (got {vessel!r})")


#: the largest circumferential number accepted: the double-precision basis is verified against the
#: mpmath determinant up to here (all six configurations, paper and water presets, 3 roots each);
#: beyond n ~ 100 it loses the roots.
N_MAX = 80


def check_n(n: Any) -> int:
    """The circumferential wave number: an integer 0 <= n <= N_MAX (80)."""
    if isinstance(n, bool) or not isinstance(n, (int, float)) or isinstance(n, float) and not n.is_integer():
        raise ParameterError(f"n must be a non-negative integer (got {n!r})")
    n = int(n)
    if n < 0:
        raise ParameterError(f"n must be a non-negative integer (got n={n})")
    if n > N_MAX:
        raise ParameterError(f"n must be at most {N_MAX}, the range the solver is verified on (got n={n})")
    return n


#: The paper's Table 1.  E1 is 2 MPa, not the printed 2e5 Pa: with plane-strain elasticity
#: E1 = 2 MPa reproduces every digit of Table 2's in-vacuum column (2e5 Pa is off by sqrt(10)).
#: The speed of sound is not given in the paper; 1500 m/s (water) changes Table 2 by < 3e-4.
PAPER = Parameters()

WATER_PROPS = {"rho": 998.2, "eta": 1.002e-3, "c": 1482.0}      # 20 C
GLYCEROL_PROPS = {"rho": 1261.0, "eta": 1.41, "c": 1904.0}       # 20 C
AIR_PROPS = {"rho": 1.204, "eta": 1.81e-5, "c": 343.0}           # 20 C, 1 atm


def _fluids(props: dict[str, float]) -> dict[str, float]:
    return {"rho_f1": props["rho"], "rho_f2": props["rho"], "eta1": props["eta"],
            "eta2": props["eta"], "c1": props["c"], "c2": props["c"]}


PRESETS: dict[str, Parameters] = {
    "paper": PAPER,
    "water": PAPER.replace(**_fluids(WATER_PROPS)),
    "glycerol": PAPER.replace(**_fluids(GLYCEROL_PROPS)),
    "air": PAPER.replace(**_fluids(AIR_PROPS)),
    # A stiffer polymer ring (PDMS-like, 2 MPa is the paper's) in a glass-like vessel, in water.
    "silicon-in-water": PAPER.replace(E1=169e9, rho_s1=2329.0, poisson1=0.27,
                                      E2=70e9, rho_s2=2500.0, poisson2=0.22,
                                      **_fluids(WATER_PROPS)),
}

PRESET_NOTES: dict[str, str] = {
    "paper": "Table 1 of El Baroudi & Razafimahery, with E1 = 2 MPa (the printed 2e5 Pa is a "
             "misprint: only 2 MPa reproduces Table 2) and c = 1500 m/s (not given in the paper).",
    "water": "Table 1 geometry and solids, both fluids water at 20 C.",
    "glycerol": "Table 1 geometry and solids, both fluids glycerol at 20 C.",
    "air": "Table 1 geometry and solids, both fluids air at 20 C.",
    "silicon-in-water": "Table 1 geometry, a silicon ring in a glass vessel, water at 20 C.",
}


def preset(name: str) -> Parameters:
    try:
        return PRESETS[name]
    except KeyError:
        raise ParameterError(f"preset must be one of {', '.join(PRESETS)} (got {name!r})") from None
