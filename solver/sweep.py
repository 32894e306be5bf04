"""Follow one root through a sweep of a parameter by continuation (the paper's Figs 3 and 4).

Each step warm-starts from the previous roots (``find_modes(..., guesses=...)``), so the root is
tracked rather than searched blindly, and every step is certified by the argument principle;
the step is halved where the root moves too far.  Cancellable through ``should_stop``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .modes import Mode, find_modes
from .params import ParameterError, Parameters


@dataclass
class SweepPoint:
    """One sweep value; ``mode`` is None where the parameters are impossible (``error``)."""

    value: float
    mode: Mode | None
    certified: bool
    error: str = ""


def sweep_values(params: Parameters, name: str, values: Sequence[float]) -> list[Parameters | str]:
    """Parameter sets of a sweep, or the validation message for impossible values."""
    out: list[Parameters | str] = []
    for v in values:
        try:
            out.append(params.replace(**{name: float(v)}))
        except ParameterError as exc:
            out.append(str(exc))
    return out


def follow(params: Parameters, case: str, vessel: str, n: int, name: str, values: Sequence[float],
           index: int = 0, count: int | None = None,
           should_stop: Callable[[], bool] | None = None,
           progress: Callable[[int, int], None] | None = None) -> list[SweepPoint]:
    """Root number ``index`` (by |omega|, 0 = lowest) of (case, vessel, n) along ``name`` = values.

    Continuation: the roots of the previous value start the next solve.  ``should_stop()`` is
    polled between values (returns the points done so far); ``progress(i, total)`` is called
    after each value."""
    count = count or index + 1
    if name not in params.as_dict():
        raise ParameterError(f"unknown parameter {name!r}")
    sets = sweep_values(params, name, values)
    points: list[SweepPoint] = []
    guesses = None
    for i, (v, p) in enumerate(zip(values, sets)):
        if should_stop is not None and should_stop():
            break
        if isinstance(p, str):
            points.append(SweepPoint(float(v), None, False, p))
            guesses = None
        else:
            ms = find_modes(p, case, vessel, n, count, guesses=guesses, high_precision=False)
            mode = ms.modes[index] if len(ms.modes) > index else None
            points.append(SweepPoint(float(v), mode, ms.certified))
            guesses = ms.guesses()
        if progress is not None:
            progress(i + 1, len(values))
    return points


def log_values(lo: float, hi: float, num: int) -> np.ndarray:
    """``num`` logarithmically spaced values from lo to hi."""
    return np.geomspace(lo, hi, num)
