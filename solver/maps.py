"""Maps of two parameters: one root of (case, vessel, n) over a grid of two sweepable quantities.

Continuation, as in :mod:`solver.sweep`: column 0 (the first x value) is followed along y, then
every row is followed along x from its column-0 root.  Once column 0 is known the rows are
independent, so a caller may run them in parallel (:func:`map_row`; the explorer runs one row per
engine task).  Each point is a certified root or says why not (an impossible parameter set, a lost
root).  The quantities drawn from a root are :data:`QUANTITIES`.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .modes import Mode
from .params import ParameterError, Parameters
from .sweep import SweepPoint, current_value, follow_step, sweep_values, unit_of

#: what a map shows of a root: key -> (label, unit, value of a Mode)
QUANTITIES: dict[str, tuple[str, str, Callable[[Mode], float]]] = {
    "natural_frequency": ("natural frequency |ω|/2π", "Hz", lambda m: abs(m.omega) / (2 * math.pi)),
    "damped_frequency": ("damped frequency Re ω/2π", "Hz", lambda m: m.frequency_hz),
    "damping_ratio": ("damping ratio ζ = Im ω/|ω|", "", lambda m: m.damping_ratio),
    "quality_factor": ("quality factor Q = Re ω/(2 Im ω)", "", lambda m: m.quality_factor),
    "abs_nd": ("|ω| a1²/ν", "", lambda m: m.abs_nd),
}

#: at most this many points in one map (rows x columns)
POINTS_MAX = 4096


@dataclass
class ParameterMap:
    """Root ``index`` of (case, vessel, n) at every (x, y) of a grid: ``omega`` (rad/s) and
    ``Omega`` (omega a1²/nu) have shape (len(y), len(x)), NaN where a point has no root, whose
    reason is in ``errors[(row, column)]``."""

    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    case: str
    vessel: str
    n: int
    index: int
    omega: np.ndarray
    Omega: np.ndarray
    certified: np.ndarray
    values_of: dict[str, np.ndarray] = field(default_factory=dict)
    errors: dict[tuple[int, int], str] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return self.omega.shape

    def values(self, quantity: str) -> np.ndarray:
        """``quantity`` (a key of :data:`QUANTITIES`) on the grid, NaN where there is no root."""
        if quantity not in QUANTITIES:
            raise ValueError(f"unknown map quantity {quantity!r}; known: {', '.join(QUANTITIES)}")
        return self.values_of[quantity]

    def arrays(self) -> dict[str, np.ndarray]:
        """Everything as arrays (for ``np.savez``): the axes, omega, Omega, every quantity and
        ``certified``; the names and the configuration as 0-d strings."""
        return {"x": self.x, "y": self.y, "x_name": np.array(self.x_name), "y_name": np.array(self.y_name),
                "case": np.array(self.case), "vessel": np.array(self.vessel), "n": np.array(self.n),
                "index": np.array(self.index), "omega": self.omega, "omega_nd": self.Omega,
                "certified": self.certified, **self.values_of}

    def to_csv(self) -> str:
        """One line per grid point: x, y, omega, Omega, every quantity, certified, error; each
        column's SI unit in its header (``gap [m]``, ``omega_re [rad/s]``; none: dimensionless)."""
        out = io.StringIO()

        def header(name: str, unit: str) -> str:
            return f"{name} [{unit}]" if unit else name
        cols = [header(self.x_name, unit_of(self.x_name)), header(self.y_name, unit_of(self.y_name)),
                "omega_re [rad/s]", "omega_im [rad/s]", "omega_nd_re", "omega_nd_im",
                *(header(q, QUANTITIES[q][1]) for q in QUANTITIES), "certified", "error"]
        out.write(",".join(cols) + "\n")
        for i, yv in enumerate(self.y):
            for j, xv in enumerate(self.x):
                w, W = self.omega[i, j], self.Omega[i, j]
                qs = [f"{self.values_of[q][i, j]:.12g}" for q in QUANTITIES]
                err = self.errors.get((i, j), "").replace('"', "'")
                out.write(",".join([f"{xv:.12g}", f"{yv:.12g}", f"{w.real:.15g}", f"{w.imag:.15g}",
                                    f"{W.real:.15g}", f"{W.imag:.15g}", *qs,
                                    str(bool(self.certified[i, j])), f'"{err}"']) + "\n")
        return out.getvalue()


def _check_independent(params: Parameters, x_name: str, y_name: str) -> None:
    """Refuse axes where setting x changes y (e.g. x = 'gap' moves a3), tried near ``params``."""
    sweep_values(params, x_name, [])  # an unknown name fails here, with the known ones
    sweep_values(params, y_name, [])
    y0, x0 = current_value(params, y_name), current_value(params, x_name)
    moved = [p for p in sweep_values(params, y_name, [y0 * 1.01 if y0 else 0.01]) if not isinstance(p, str)]
    for p in moved:
        y1 = current_value(p, y_name)
        q = sweep_values(p, x_name, [x0 * 0.99 if x0 else 0.01])[0]
        now = None if isinstance(q, str) else current_value(q, y_name)
        if now is not None and not math.isclose(now, y1, rel_tol=1e-9, abs_tol=1e-300):
            raise ParameterError(f"{x_name} (columns) and {y_name} (rows) are not independent: setting "
                                 f"{x_name} changes {y_name}; swap the axes or choose another pair")


def grid_parameters(params: Parameters, x_name: str, xs: Sequence[float], y_name: str, y: float,
                    ) -> list[Parameters | str]:
    """The parameter sets of one row (``y_name`` = y, ``x_name`` = each of xs), or the validation
    message of an impossible point.  ``y_name`` is applied first."""
    if x_name == y_name:
        raise ParameterError(f"a map needs two different quantities (both are {x_name!r})")
    _check_independent(params, x_name, y_name)
    row = sweep_values(params, y_name, [y])[0]
    if isinstance(row, str):
        return [row] * len(xs)
    out = sweep_values(row, x_name, xs)
    for v, p in zip(xs, out):
        now = None if isinstance(p, str) else current_value(p, y_name)
        if now is not None and not math.isclose(now, y, rel_tol=1e-9, abs_tol=1e-300):
            raise ParameterError(f"{x_name} (columns) and {y_name} (rows) are not independent: setting "
                                 f"{x_name} = {v:g} changes {y_name} from {y:g} to {now:g}; swap the axes "
                                 "or choose another pair")
    return out


def map_row(params: Parameters, x_name: str, xs: Sequence[float], y_name: str, y: float, case: str,
            vessel: str, n: int, index: int = 0, guesses: list[complex] | None = None,
            step: Callable[[], None] | None = None) -> list[SweepPoint]:
    """Root ``index`` along one row (``y_name`` = y), by continuation from ``guesses`` (the roots
    of the row's first point, or None); ``step()`` runs before each point (a time limit, a
    cancellation check)."""
    points = []
    for v, p in zip(xs, grid_parameters(params, x_name, xs, y_name, y)):
        if step is not None:
            step()
        point, guesses = follow_step(p, float(v), case, vessel, n, index, guesses)
        points.append(point)
    return points


def first_column(params: Parameters, x_name: str, x0: float, y_name: str, ys: Sequence[float],
                 case: str, vessel: str, n: int, index: int = 0,
                 step: Callable[[], None] | None = None) -> list[tuple[SweepPoint, list[complex] | None]]:
    """Column 0 (``x_name`` = x0) followed along y: each point and the guesses that start its row."""
    out, guesses = [], None
    for yv in ys:
        if step is not None:
            step()
        p = grid_parameters(params, x_name, [x0], y_name, float(yv))[0]
        point, guesses = follow_step(p, float(x0), case, vessel, n, index, guesses)
        out.append((point, guesses))
        guesses = guesses if point.mode is not None else None
    return out


def assemble(x_name: str, xs: Sequence[float], y_name: str, ys: Sequence[float], case: str, vessel: str,
             n: int, index: int, rows: Sequence[Sequence[SweepPoint | None]]) -> ParameterMap:
    """The map of computed rows (a missing row or point: no root, 'not computed')."""
    shape = (len(ys), len(xs))
    omega = np.full(shape, np.nan + 1j * np.nan)
    Omega = omega.copy()
    certified = np.zeros(shape, bool)
    values = {q: np.full(shape, np.nan) for q in QUANTITIES}
    errors: dict[tuple[int, int], str] = {}
    for i in range(shape[0]):
        row = rows[i] if i < len(rows) and rows[i] is not None else []
        for j in range(shape[1]):
            pt = row[j] if j < len(row) else None
            if pt is None or pt.mode is None:
                errors[(i, j)] = pt.error if pt is not None and pt.error else (
                    "no root found" if pt is not None else "not computed")
                continue
            omega[i, j], Omega[i, j], certified[i, j] = pt.mode.omega, pt.mode.Omega, pt.certified
            for q, (_, _, value) in QUANTITIES.items():
                values[q][i, j] = value(pt.mode)
    return ParameterMap(x_name, y_name, np.asarray(xs, float), np.asarray(ys, float), case, vessel, n,
                        index, omega, Omega, certified, values, errors)


def parameter_map(params: Parameters, x_name: str, xs: Sequence[float], y_name: str, ys: Sequence[float],
                  case: str, vessel: str, n: int, index: int = 0,
                  should_stop: Callable[[], bool] | None = None,
                  progress: Callable[[int, int], None] | None = None) -> ParameterMap:
    """Root ``index`` (0 = lowest |omega|) of (case, vessel, n) over the grid ``x_name`` = xs by
    ``y_name`` = ys (parameters or derived quantities of :mod:`solver.sweep`, e.g. 'gap', 'E2/E1'),
    serially.  ``should_stop()`` is polled between rows (the rows not done are 'not computed');
    ``progress(rows done, rows)`` is called after each row."""
    if len(xs) * len(ys) > POINTS_MAX:
        raise ParameterError(f"a map has at most {POINTS_MAX} points (asked {len(xs)} x {len(ys)})")
    grid_parameters(params, x_name, xs[:1], y_name, float(ys[0]))  # unknown names fail here
    column = first_column(params, x_name, float(xs[0]), y_name, ys, case, vessel, n, index)
    rows: list[list[SweepPoint] | None] = []
    for i, (yv, (start, guesses)) in enumerate(zip(ys, column)):
        if should_stop is not None and should_stop():
            break
        rest = map_row(params, x_name, xs[1:], y_name, float(yv), case, vessel, n, index, guesses)
        rows.append([start, *rest])
        if progress is not None:
            progress(i + 1, len(ys))
    return assemble(x_name, xs, y_name, ys, case, vessel, n, index, rows)
