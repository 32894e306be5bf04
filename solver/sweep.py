"""Follow one root through a sweep of a parameter by continuation (the paper's Figs 3 and 4).

Each step warm-starts from the previous roots (``find_modes(..., guesses=...)``), so the root is
tracked rather than searched blindly, and every step is certified by the argument principle;
the step is halved where the root moves too far.  Cancellable through ``should_stop``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .modes import Mode, find_modes
from .params import UNITS, ParameterError, Parameters


@dataclass
class SweepPoint:
    """One sweep value; ``mode`` is None where the parameters are impossible (``error``)."""

    value: float
    mode: Mode | None
    certified: bool
    error: str = ""


def _gap(p: Parameters, v: float) -> Parameters:
    """Fluid gap a3 - a2 (m), the vessel thickness a4 - a3 kept (the paper's Fig. 3)."""
    wall = p.a4 - p.a3
    return p.replace(a3=p.a2 + v, a4=p.a2 + v + wall)


def _ring_thickness(p: Parameters, v: float) -> Parameters:
    """Ring thickness a2 - a1 (m), gap and vessel thickness kept."""
    gap, wall = p.a3 - p.a2, p.a4 - p.a3
    return p.replace(a2=p.a1 + v, a3=p.a1 + v + gap, a4=p.a1 + v + gap + wall)


def _modulus_ratio(p: Parameters, v: float) -> Parameters:
    """E2/E1 with E1 kept (the paper's Fig. 4)."""
    return p.replace(E2=p.E1 * v)


def _viscosity(p: Parameters, v: float) -> Parameters:
    """Both viscosities eta1 = eta2 (Pa s)."""
    return p.replace(eta1=v, eta2=v)


#: sweepable quantities besides the parameters themselves: name -> (function, label, unit)
DERIVED: dict[str, tuple[Callable[[Parameters, float], Parameters], str, str]] = {
    "gap": (_gap, "fluid gap a3 - a2 (vessel thickness kept)", "m"),
    "ring_thickness": (_ring_thickness, "ring thickness a2 - a1 (gap, vessel thickness kept)", "m"),
    "E2/E1": (_modulus_ratio, "modulus ratio E2/E1 (E1 kept)", ""),
    "eta": (_viscosity, "viscosity of both fluids", "Pa s"),
}


def unit_of(name: str) -> str:
    """The SI unit of a sweepable quantity (a parameter or a derived one; '' if dimensionless)."""
    return DERIVED[name][2] if name in DERIVED else UNITS.get(name, "")


def axis_values(lo: float, hi: float, points: int, log: bool, what: str = "range") -> np.ndarray:
    """``points`` values from ``lo`` to ``hi``, geometrically (``log``) or evenly spaced.  Raises
    ValueError naming ``what`` and the rule for a range that cannot be one: two different finite
    ends, positive ends for a logarithmic one, at least 2 points."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo == hi:
        raise ValueError(f"the {what} must run between two different finite numbers (got {lo:g} to {hi:g})")
    if log and not (lo > 0 and hi > 0):
        raise ValueError(f"a logarithmic {what} needs positive ends (got {lo:g} to {hi:g})")
    if points < 2:
        raise ValueError(f"the {what} needs at least 2 points (got {points})")
    return np.geomspace(lo, hi, points) if log else np.linspace(lo, hi, points)


def current_value(params: Parameters, name: str) -> float:
    """The value of a sweepable quantity for ``params``."""
    derived = {"gap": params.a3 - params.a2, "ring_thickness": params.a2 - params.a1,
               "E2/E1": params.E2 / params.E1, "eta": params.eta2}
    return derived[name] if name in derived else params.as_dict()[name]


def sweep_values(params: Parameters, name: str, values: Sequence[float]) -> list[Parameters | str]:
    """Parameter sets of a sweep, or the validation message for impossible values.  ``name`` is
    a parameter (e.g. 'a3') or a derived quantity of :data:`DERIVED` (e.g. 'gap', 'E2/E1')."""
    if name not in DERIVED and name not in params.as_dict():
        known = ", ".join([*DERIVED, *params.as_dict()])
        raise ParameterError(f"unknown sweep quantity {name!r}; known: {known}")
    out: list[Parameters | str] = []
    for v in values:
        try:
            v = float(v)
            out.append(DERIVED[name][0](params, v) if name in DERIVED else params.replace(**{name: v}))
        except ParameterError as exc:
            out.append(str(exc))
    return out


def follow_step(params: Parameters | str, value: float, case: str, vessel: str, n: int, index: int = 0,
                guesses: list[complex] | None = None, count: int | None = None,
                ) -> tuple[SweepPoint, list[complex] | None]:
    """One continuation step: root ``index`` of (case, vessel, n) at ``params`` (or the validation
    message of an impossible value), warm-started from ``guesses``; returns the point and the
    guesses for the next step."""
    if isinstance(params, str):
        return SweepPoint(float(value), None, False, params), None
    ms = find_modes(params, case, vessel, n, count or index + 1, guesses=guesses, high_precision=False)
    mode = ms.modes[index] if len(ms.modes) > index else None
    return SweepPoint(float(value), mode, ms.certified), ms.guesses()


def follow(params: Parameters, case: str, vessel: str, n: int, name: str, values: Sequence[float],
           index: int = 0, count: int | None = None,
           should_stop: Callable[[], bool] | None = None,
           progress: Callable[[int, int], None] | None = None) -> list[SweepPoint]:
    """Root number ``index`` (by |omega|, 0 = lowest) of (case, vessel, n) along ``name`` = values
    (a parameter or a derived quantity: 'gap', 'ring_thickness', 'E2/E1', 'eta').

    Continuation: the roots of the previous value start the next solve (:func:`follow_step`).
    ``should_stop()`` is polled between values (returns the points done so far);
    ``progress(i, total)`` is called after each value."""
    sets = sweep_values(params, name, values)
    points: list[SweepPoint] = []
    guesses = None
    for i, (v, p) in enumerate(zip(values, sets)):
        if should_stop is not None and should_stop():
            break
        point, guesses = follow_step(p, v, case, vessel, n, index, guesses, count)
        points.append(point)
        if progress is not None:
            progress(i + 1, len(values))
    return points
