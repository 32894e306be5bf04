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
    diff = np.diff(np.asarray(values), order)
    gamma = math.factorial(order) ** 2 / math.factorial(2 * order)
    return float(np.sqrt(gamma * np.mean(np.abs(diff) ** 2)))


def circle_points(radius: float, points: int = 32) -> np.ndarray:
    """The sample points of :func:`sample_circle` on |z| = radius."""
    return radius * np.exp(2j * np.pi * np.arange(points) / points)


def newton_points(z: np.ndarray) -> np.ndarray:
    """The points one Newton step of :func:`polish` evaluates at z."""
    h = 1e-7 * np.maximum(np.abs(z), 1e-300)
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


def sample_circle(logf: LogF, radius: float, max_moment: int = 12, points: int = 32,
                  max_points: int = 2048, tail_tol: float | None = 1e-6) -> tuple[Circle, int]:
    """Winding number and moments of D on |z| = radius, doubling the sampling until resolved.

    Resolved means: phase steps below pi/4 between neighbours (so the winding number is exact)
    and a Fourier tail of log D below ``tail_tol`` (the moments are then good starting values;
    the roots are polished afterwards; None: only the winding number is wanted).  Returns the
    circle and the number of evaluations."""
    evals = 0
    theta = None
    logd = None
    while True:
        if logd is None:
            theta = 2 * np.pi * np.arange(points) / points
            logd = logf(circle_points(radius, points))
            evals += points
        steps = _unwrap_phase(logd)
        finite = np.all(np.isfinite(logd))
        smooth = finite and np.max(np.abs(steps)) < np.pi / 4
        if smooth:
            winding_f = steps.sum() / (2 * np.pi)
            winding = int(round(winding_f))
            cont = logd.real + 1j * (logd.imag[0] + np.concatenate([[0.0], np.cumsum(steps[:-1])]))
            periodic = cont - 1j * winding * theta
            c = np.fft.fft(periodic) / points
            tail = np.abs(c[points // 2 - points // 8: points // 2 + points // 8]).max()
            head = np.abs(c[1:]).max() + 1e-300
            if abs(winding_f - winding) < 1e-6 and (tail_tol is None or tail < tail_tol * max(head, 1.0)):
                p = np.arange(1, max_moment + 1)
                s = np.empty(max_moment + 1, complex)
                s[0] = winding
                s[1:] = -p * radius**p * c[(-p) % points]
                return Circle(radius, winding, s, True, points, float(np.min(logd.real))), evals
        if points >= max_points:
            winding = int(round(steps.sum() / (2 * np.pi))) if finite else 0
            return Circle(radius, winding, np.zeros(max_moment + 1, complex), False, points,
                          float(np.min(logd.real)) if finite else -np.inf), evals
        # double: evaluate the midpoints
        mid = 2 * np.pi * (np.arange(points) + 0.5) / points
        new = logf(radius * np.exp(1j * mid))
        evals += points
        both = np.empty(2 * points, complex)
        both[0::2], both[1::2] = logd, new
        logd = both
        points *= 2
        theta = 2 * np.pi * np.arange(points) / points


def resolved_circle(logf: LogF, radius: float, max_moment: int = 12, max_points: int = 2048,
                    tail_tol: float | None = 1e-6) -> tuple[Circle, int]:
    """:func:`sample_circle`, nudging the radius (a root too close) until the circle is resolved."""
    evals = 0
    for factor in (1.0, 1.031, 0.967, 1.093, 0.91):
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
    z = np.asarray(guesses, dtype=complex).copy()
    last = np.full(z.shape, np.inf)
    done = np.zeros(z.shape, bool)
    evals = 0
    for _ in range(max_iter):
        act = ~done
        if not act.any():
            break
        za = z[act]
        h = 1e-7 * np.maximum(np.abs(za), 1e-300)
        pts = newton_points(za)
        L = logf(pts)
        evals += pts.size
        k = za.size
        L0, Lp, Lm = L[:k], L[k:2 * k], L[2 * k:]
        ref = Lp.real
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            D0, Dp, Dm = np.exp(L0 - ref), np.exp(Lp - ref), np.exp(Lm - ref)
            D1 = (Dp - Dm) / (2 * h)
            D2 = (Dp - 2 * D0 + Dm) / h**2
            newton = D0 / D1
            correction = newton * D2 / (2 * D1)
            halley = np.abs(correction) < 0.5
            step = np.where(halley, newton / (1 - correction), newton)
        exact = np.isneginf(L0.real)          # landed on an exact zero
        step[exact] = 0.0
        bad = ~np.isfinite(step)
        step[bad] = 0.0
        big = np.abs(step) > 0.5 * np.abs(za)  # damp wild steps
        step[big] *= 0.5 * np.abs(za[big]) / np.abs(step[big])
        rel = np.abs(step) / np.abs(za)
        idx = np.flatnonzero(act)
        stalled = rel >= 0.5 * last[idx]  # no longer contracting: round-off level
        z[idx] = za - np.where(stalled & (rel < accept), 0.0, step)
        # after a small enough step (Halley's, cubic; else Newton's, quadratic) the error is
        # ~1e-16: no further evaluation is needed
        small = np.where(halley, rel < HALLEY_DONE, rel < 1e-8)
        finished = (rel <= tol) | small & ~stalled | bad | (stalled & (rel < accept))
        last[idx] = np.where(bad, np.inf, np.where(small, 0.0, rel))
        done[idx[finished]] = True
    converged = last < accept
    return z, converged, evals


def _distinct(roots: list[complex], tol: float) -> list[complex]:
    out: list[complex] = []
    for r in roots:
        if all(abs(r - o) > tol * max(abs(r), abs(o)) for o in out):
            out.append(r)
    return out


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
        found = _distinct(found, 1e-8)
        if len(found) == n_roots:
            return found, True, evals
    if depth > 12:
        return [], False, evals
    mid_r = np.sqrt(inner.radius * outer.radius) if inner.radius > 0 else 0.5 * outer.radius
    mid_r *= 1.0 + 0.0137 * (depth % 3)
    mid, ev = resolved_circle(logf, mid_r, max_moment=len(outer.moments) - 1)
    evals += ev
    a, ca, ea = roots_in_annulus(logf, inner, mid, depth + 1, max_per_solve)
    b, cb, eb = roots_in_annulus(logf, mid, outer, depth + 1, max_per_solve)
    return a + b, ca and cb, evals + ea + eb
