"""Certified complex roots of an analytic function given by its logarithm.

The function D(z) is supplied as ``logf(z_array) -> log D`` (complex, up to 2 pi j), analytic in
the disk searched.  Roots are counted by the argument principle on circles |z| = R centred at the
origin, located from the contour moments s_p = (1/2 pi j) \\oint z^p D'/D dz (Delves-Lyness, via
the FFT of log D on the circle), and polished by batched Halley iterations on D.  An annulus
whose count and polished roots disagree is split until they agree; the result says whether the
count certifies it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

LogF = Callable[[np.ndarray], np.ndarray]


class BatchedLogF:
    """A log D with a memo, so that independent evaluations can be fetched in one batch:
    ``prefetch(points)`` evaluates them together, later calls reuse the stored values."""

    def __init__(self, logf: LogF):
        self.logf = logf
        self.memo: dict[complex, complex] = {}
        self.calls = 0

    def prefetch(self, points: np.ndarray) -> None:
        points = np.asarray(points, dtype=complex)
        values = self.logf(points)
        self.calls += 1
        self.memo.update(zip(points.tolist(), values.tolist()))

    def __call__(self, z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=complex)
        if not self.memo:   # the first batch (a circle): nothing to look up
            values = self.logf(z)
            self.calls += 1
            self.memo.update(zip(z.tolist(), values.tolist()))
            return values
        keys = z.tolist()
        missing = [k for k in keys if k not in self.memo]
        if missing:
            self.prefetch(np.array(missing))
        return np.array([self.memo[k] for k in keys], dtype=complex)


def noise_level(values: np.ndarray, order: int = 4) -> float:
    """Standard deviation of the rounding noise in ``values``, samples of a smooth function on an
    equally spaced stencil: sigma^2 = gamma_k mean |Delta^k f|^2 with gamma_k = (k!)^2 / (2k)!
    (the k-th difference of smooth data is negligible on a small stencil, that of independent
    noise has variance sigma^2 / gamma_k; Moré and Wild, SIAM J. Sci. Comput. 33, 2011)."""
    diff = np.asarray(values)
    for _ in range(order):    # np.diff(values, order) and np.mean below, without their overhead
        diff = diff[1:] - diff[:-1]
    gamma = math.factorial(order) ** 2 / math.factorial(2 * order)
    return float(np.sqrt(gamma * (np.add.reduce(np.abs(diff) ** 2) / diff.size)))


def circle_points(radius: float, points: int = 32) -> np.ndarray:
    """The sample points of :func:`sample_circle` on |z| = radius."""
    return radius * _unit_circle(points)


@lru_cache(maxsize=32)
def _unit_circle(points: int) -> np.ndarray:
    """exp(2 pi j k / points), k = 0 .. points - 1 (read-only: shared by every circle)."""
    ring = np.exp(2j * np.pi * np.arange(points) / points)
    ring.flags.writeable = False
    return ring


def newton_step(size: np.ndarray) -> np.ndarray:
    """The step h of :func:`polish`'s central differences at points of modulus ``size``."""
    return 1e-7 * np.maximum(size, 1e-300)


def newton_points(z: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
    """The points one Newton step of :func:`polish` evaluates at z (``h``: its
    :func:`newton_step`, if already computed)."""
    if h is None:
        h = newton_step(np.abs(z))
    return np.concatenate([z, z + h, z - h])


@dataclass
class Circle:
    """log D sampled on |z| = R: winding number and contour moments."""

    radius: float
    winding: int
    moments: np.ndarray          # s_0 .. s_P (s_0 = winding)
    resolved: bool
    points: int
    min_log_abs: float


@dataclass
class RootSet:
    """Roots found in the disk |z| < radius, with the argument-principle count."""

    roots: list[complex]
    radius: float
    count: int                   # winding(radius) - zeros at the origin
    origin_zeros: int
    certified: bool
    evaluations: int = 0
    notes: list[str] = field(default_factory=list)


def _unwrap_phase(logd: np.ndarray) -> np.ndarray:
    ph = logd.imag
    d = np.diff(np.concatenate([ph, ph[:1]]))
    return (d + np.pi) % (2 * np.pi) - np.pi


def circle_statistics(logd: np.ndarray, radius: float, max_moment: int = 12):
    """NumPy reference of :func:`solver.kernels.circle_statistics` (``tests/test_kernels.py``):
    (status, winding, winding as a float, tail, head, min Re log D, moments) of log D at N equally
    spaced points of |z| = radius; status 1 where every phase step is below pi/4, 0 where one is
    not, -1 where a value is not finite (then the rest is 0 and -inf)."""
    points = logd.shape[0]
    moments = np.zeros(max_moment + 1, complex)
    if not np.isfinite(logd).all():
        return -1, 0, 0.0, 0.0, 0.0, -np.inf, moments
    steps = _unwrap_phase(logd)
    winding_f = steps.sum() / (2 * np.pi)
    winding = int(round(winding_f))
    if not np.abs(steps).max() < np.pi / 4:
        return 0, winding, winding_f, 0.0, 0.0, float(logd.real.min()), moments
    theta = 2 * np.pi * np.arange(points) / points
    cont = logd.real + 1j * (logd.imag[0] + np.concatenate([[0.0], np.cumsum(steps[:-1])]))
    c = np.fft.fft(cont - 1j * winding * theta) / points
    tail = np.abs(c[points // 2 - points // 8: points // 2 + points // 8]).max()
    p = np.arange(1, max_moment + 1)
    moments[0] = winding
    moments[1:] = -p * radius**p * c[(-p) % points]
    return 1, winding, winding_f, float(tail), float(np.abs(c[1:]).max()), float(logd.real.min()), moments


def sample_circle(logf: LogF, radius: float, max_moment: int = 12, points: int = 32,
                  max_points: int = 2048, tail_tol: float | None = 1e-6) -> tuple[Circle, int]:
    """Winding number and moments of D on |z| = radius, doubling the sampling until resolved.

    Resolved means: phase steps below pi/4 between neighbours (so the winding number is exact)
    and a Fourier tail of log D below ``tail_tol`` (the moments are then good starting values;
    the roots are polished afterwards; None: only the winding number is wanted).  Returns the
    circle and the number of evaluations.  The statistics of each pass are one compiled call
    (:func:`solver.kernels.circle_statistics`, reference :func:`circle_statistics`)."""
    from . import kernels

    evals = points
    logd = logf(circle_points(radius, points))
    while True:
        moments = np.empty(max_moment + 1, complex)
        status, winding, winding_f, tail, head, min_re = kernels.circle_statistics(
            np.ascontiguousarray(logd, dtype=complex), radius, max_moment, moments)
        if (status == 1 and abs(winding_f - winding) < 1e-6
                and (tail_tol is None or tail < tail_tol * max(head + 1e-300, 1.0))):
            return Circle(radius, winding, moments, True, points, min_re), evals
        if points >= max_points:
            return Circle(radius, winding, np.zeros(max_moment + 1, complex), False, points, min_re), evals
        # double: evaluate the midpoints
        mid = 2 * np.pi * (np.arange(points) + 0.5) / points
        new = logf(radius * np.exp(1j * mid))
        evals += points
        both = np.empty(2 * points, complex)
        both[0::2], both[1::2] = logd, new
        logd = both
        points *= 2


#: a circle's radius times these, in turn, until it is resolved (a root too close to it)
_NUDGE_FACTORS = (1.0, 1.031, 0.967, 1.093, 0.91)


def resolved_circle(logf: LogF, radius: float, max_moment: int = 12, max_points: int = 2048,
                    tail_tol: float | None = 1e-6) -> tuple[Circle, int]:
    """:func:`sample_circle`, nudging the radius (a root too close) until the circle is resolved."""
    evals = 0
    for factor in _NUDGE_FACTORS:
        circle, ev = sample_circle(logf, radius * factor, max_moment, max_points=max_points,
                                   tail_tol=tail_tol)
        evals += ev
        if circle.resolved:
            break
    return circle, evals


def newton_sums_to_roots(s: np.ndarray, count: int) -> np.ndarray:
    """Roots of the monic polynomial whose power sums are s_1..s_count (Newton's identities)."""
    if count == 0:
        return np.zeros(0, complex)
    if count == 1:   # z - s_1: what np.roots returns for it, without its eigenvalue solver
        return np.array([complex(s[1])])
    e = np.zeros(count + 1, complex)
    e[0] = 1.0
    for k in range(1, count + 1):
        acc = 0j
        for i in range(1, k + 1):
            acc += (-1) ** (i - 1) * e[k - i] * s[i]
        e[k] = acc / k
    coeffs = np.array([(-1) ** k * e[k] for k in range(count + 1)])
    return np.roots(coeffs)


#: Halley's method converges cubically: after a step of this relative size the error is about
#: (step)^3 times the root's conditioning constant, plus (step)^2 times the ~1 % error of the
#: central second difference D'': ~1e-16
HALLEY_DONE = 1e-7


def polish(logf: LogF, guesses: np.ndarray, tol: float = 4e-15, max_iter: int = 30,
           accept: float = 1e-10):
    """Batched Halley iteration on D from ``guesses`` (central differences for D' and D'').

    One evaluation of z, z + h, z - h per step; the step is Halley's, z - 2 D D' / (2 D'^2 -
    D D''), or Newton's where the Halley correction is large (far from a root).  Iterates until
    the step is below ``tol`` relative (or stalls at round-off); a root counts as converged when
    its last step was below ``accept`` relative.  Returns (roots, converged, evaluations)."""
    from . import kernels

    z = np.asarray(guesses, dtype=complex).copy()
    last = np.full(z.shape, np.inf)
    done = np.zeros(z.shape, bool)
    evals = 0
    for _ in range(max_iter):
        idx = np.flatnonzero(~done)
        if not idx.size:
            break
        za = z[idx]
        size = np.abs(za)
        h = newton_step(size)
        L = np.ascontiguousarray(logf(newton_points(za, h)), dtype=complex)
        evals += 3 * idx.size
        kernels.halley_update(z, last, done, idx, L, size, h, tol, accept, HALLEY_DONE)
    converged = last < accept
    return z, converged, evals


def _halley_update(z, last, done, idx, L, size, h, tol, accept, halley_done=HALLEY_DONE) -> None:
    """NumPy reference of :func:`solver.kernels.halley_update`: one step of :func:`polish` for
    the roots z[idx] (``tests/test_kernels.py``)."""
    k = idx.size
    za = z[idx]
    ref = L[k:2 * k].real
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        D0, Dp, Dm = np.exp(L.reshape(3, k) - ref)     # at z, z + h, z - h
        D1 = (Dp - Dm) / (2 * h)
        D2 = (Dp - 2 * D0 + Dm) / h**2
        newton = D0 / D1
        correction = newton * D2 / (2 * D1)
        halley = np.abs(correction) < 0.5
        step = np.where(halley, newton / (1 - correction), newton)
    step[L[:k].real == -np.inf] = 0.0          # landed on an exact zero
    bad = ~np.isfinite(step)
    step[bad] = 0.0
    step_size = np.abs(step)
    big = step_size > 0.5 * size   # damp wild steps
    if big.any():
        step[big] *= 0.5 * size[big] / step_size[big]
        step_size = np.abs(step)
    rel = step_size / size
    stalled = rel >= 0.5 * last[idx]  # no longer contracting: round-off level
    kept = stalled & (rel < accept)
    z[idx] = za - np.where(kept, 0.0, step)
    # after a small enough step (Halley's, cubic; else Newton's, quadratic) the error is
    # ~1e-16: no further evaluation is needed
    small = np.where(halley, rel < halley_done, rel < 1e-8)
    finished = (rel <= tol) | small & ~stalled | bad | kept
    last[idx] = np.where(bad, np.inf, np.where(small, 0.0, rel))
    done[idx[finished]] = True


def distinct(roots: list[complex], tol: float) -> list[complex]:
    """``roots`` without those within relative ``tol`` of an earlier one."""
    out: list[complex] = []
    for r in roots:
        if all(abs(r - o) > tol * max(abs(r), abs(o)) for o in out):
            out.append(r)
    return out


def roots_on_ray(logf: LogF, direction: complex, r_in: float, r_out: float,
                 points: int = 64) -> tuple[list[complex], int]:
    """Zeros of D on the ray z = direction t, r_in < t < r_out, where D is a constant phase
    times a real function (the imaginary axis of a damped problem, the real axis of an undamped
    one): sign changes of the rotated D on a log grid of ``points``, each polished from the
    linear interpolation inside its bracket and kept if it converges inside the annulus.  The
    phase is that of the largest |D| on the grid; a bracket counts only where the rotated D is
    real to 1e-3 at both ends (else its sign is round-off).  Returns (roots, evaluations).
    For the roots that the moments of two circles do not locate: a valley of |D| along the
    axis makes the circles near such a root hard to resolve (stress seed 905, sample 300)."""
    t = r_in * (r_out / r_in) ** ((np.arange(points) + 0.5) / points)
    logd = logf(direction * t)
    finite = np.isfinite(logd)
    if not finite.any():
        return [], points
    ref = logd[finite][np.argmax(logd[finite].real)]
    angle = np.where(finite, logd.imag - ref.imag, 0.0)
    real = finite & (np.abs(np.sin(angle)) <= 1e-3)
    sign = np.sign(np.cos(angle))
    size = np.where(finite, np.exp(np.minimum(logd.real - ref.real, 0.0)), 0.0)
    guesses = []
    for i in np.flatnonzero(real[:-1] & real[1:] & (sign[:-1] * sign[1:] < 0)):
        fa, fb = size[i], size[i + 1]
        u = fa / (fa + fb) if fa + fb > 0 else 0.5
        guesses.append(direction * (t[i] + u * (t[i + 1] - t[i])))
    if not guesses:
        return [], points
    z, conv, ev = polish(logf, np.array(guesses))
    found = [complex(v) for v, c in zip(z, conv) if c and np.isfinite(v) and r_in <= abs(v) < r_out]
    return distinct(found, 1e-8), points + ev


#: radii of the circle that splits an annulus r_in < |z| < r_out, tried in turn until one is
#: resolved: the geometric mean times :data:`_NUDGE_FACTORS` (a root too close to it), then
#: these fractions of the annulus in log |z|; only those strictly inside the annulus
_SPLIT_FRACTIONS = (0.3, 0.7, 0.15, 0.85)


def _splitting_circle(logf: LogF, r_in: float, r_out: float, depth: int,
                      max_moment: int) -> tuple[Circle | None, int]:
    """A circle strictly between radii ``r_in`` and ``r_out``, resolved if one of the first five
    candidates inside is (else the last one tried; None for an annulus too thin for any), and the
    evaluations spent.  A circle outside the annulus would hand the same roots to both halves."""
    if r_in > 0:
        centre = math.sqrt(r_in * r_out) * (1.0 + 0.0137 * (depth % 3))
        radii = [centre * f for f in _NUDGE_FACTORS] + [r_in * (r_out / r_in) ** t for t in _SPLIT_FRACTIONS]
    else:
        radii = [0.5 * r_out * (1.0 + 0.0137 * (depth % 3)) * f for f in _NUDGE_FACTORS]
    inside = [r for r in radii if r_in < r < r_out][:len(_NUDGE_FACTORS)]
    evals = 0
    circle = None
    for radius in inside:
        circle, ev = sample_circle(logf, radius, max_moment, max_points=2048, tail_tol=1e-6)
        evals += ev
        if circle.resolved:
            break
    return circle, evals


def roots_in_annulus(logf: LogF, inner: Circle, outer: Circle, depth: int = 0,
                     max_per_solve: int = 6) -> tuple[list[complex], bool, int]:
    """Roots with inner.radius <= |z| < outer.radius; returns (roots, certified, evaluations)."""
    n_roots = outer.winding - inner.winding
    evals = 0
    if n_roots == 0:
        return [], True, 0
    if n_roots < 0:
        return [], False, 0
    if n_roots <= max_per_solve and inner.resolved and outer.resolved:
        s = outer.moments - inner.moments
        # centre the moments on a point inside the annulus to improve conditioning
        guesses = newton_sums_to_roots(s, n_roots)
        z, conv, ev = polish(logf, guesses)
        evals += ev
        found = [complex(v) for v, c in zip(z, conv)
                 if c and inner.radius <= abs(v) < outer.radius and np.isfinite(v)]
        found = distinct(found, 1e-8)
        if len(found) == n_roots:
            return found, True, evals
    if depth > 12:
        return [], False, evals
    mid, ev = _splitting_circle(logf, inner.radius, outer.radius, depth, len(outer.moments) - 1)
    evals += ev
    if mid is None:
        return [], False, evals
    a, ca, ea = roots_in_annulus(logf, inner, mid, depth + 1, max_per_solve)
    b, cb, eb = roots_in_annulus(logf, mid, outer, depth + 1, max_per_solve)
    return a + b, ca and cb, evals + ea + eb
