"""Eigenfrequencies of one configuration and circumferential number n: the public solver API.

``find_modes(stack, n, count)`` (or ``find_modes(params, case, vessel, n, count)`` for the paper's
configurations) returns the ``count`` lowest-|omega| physical
roots of det M(omega) = 0 (Im omega >= 0, zero-frequency roots excluded, each pair omega,
-conj(omega) once, with Re omega >= 0), each certified by the argument principle: the number of
zeros of the analytic determinant D (:mod:`solver.system`) in the disk searched equals the
number of roots found there.  Roots on the imaginary axis (overdamped) are refined on the axis,
where D is real, so their real part is exactly zero; in vacuum roots are real likewise.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from typing import overload

import numpy as np

from . import media, system
from . import roots as rootfind
from .params import Parameters, check_n
from .stack import Stack, canonical, configuration, topology
from .threads import single_threaded

EPS = np.finfo(float).eps
#: relative error above which a double-precision root is polished in high precision
HIGH_PRECISION_THRESHOLD = 1e-11


@dataclass(frozen=True)
class Mode:
    """One eigenfrequency.  ``Omega`` = omega a1^2/nu (nu = eta2/rho_f2), ``omega`` in rad/s
    (time factor exp(j omega t): Im omega > 0 decays)."""

    n: int
    index: int
    Omega: complex
    omega: complex
    kind: str                 # 'oscillatory' | 'overdamped' | 'undamped'
    damping_ratio: float      # Im omega / |omega|
    residual: float           # smallest / largest singular value of the equilibrated M
    certified: bool
    error_estimate: float     # estimated relative error of omega
    precision: str            # 'double' or 'mp<digits>'
    digits: str = ""          # after an mpmath polish: the root to all its agreeing digits

    @property
    def abs_nd(self) -> float:
        """|omega| a1^2 / nu, the quantity of the paper's Table 2."""
        return abs(self.Omega)

    @property
    def frequency_hz(self) -> float:
        """Re omega / 2 pi (Hz); 0 for an overdamped mode."""
        return self.omega.real / (2 * math.pi)

    @property
    def decay_time(self) -> float:
        """1 / Im omega (s); inf for an undamped mode."""
        return math.inf if self.omega.imag <= 0 else 1.0 / self.omega.imag

    @property
    def quality_factor(self) -> float:
        """Re omega / (2 Im omega); 0 for an overdamped mode, inf undamped."""
        if self.omega.imag <= 0:
            return math.inf
        return self.omega.real / (2 * self.omega.imag)

    def as_dict(self) -> dict:
        return {"n": self.n, "index": self.index,
                "omega_re": self.omega.real, "omega_im": self.omega.imag,
                "omega_nd_re": self.Omega.real, "omega_nd_im": self.Omega.imag,
                "abs_nd": self.abs_nd, "frequency_hz": self.frequency_hz,
                "kind": self.kind, "damping_ratio": self.damping_ratio,
                "residual": self.residual, "certified": self.certified,
                "error_estimate": self.error_estimate, "precision": self.precision,
                "omega_nd_digits": self.digits}


@dataclass
class ModeSet:
    """The roots of one (case, vessel, n) with the certificate of completeness."""

    n: int
    case: str
    vessel: str
    modes: list[Mode]
    search_radius: float          # nondimensional radius of the disk searched
    roots_in_disk: int            # argument-principle count (both members of each pair)
    certified: bool
    evaluations: int
    seconds: float
    notes: list[str] = field(default_factory=list)
    roots: list[complex] = field(default_factory=list)   # every root (Re >= 0) in the disk

    def guesses(self) -> list[complex]:
        """Starting values for a nearby parameter set (``find_modes(..., guesses=...)``)."""
        return list(self.roots)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["modes"] = [m.as_dict() for m in self.modes]
        d["roots"] = [[z.real, z.imag] for z in self.roots]
        return d


def omega_scale(stack: Stack) -> float:
    """A nondimensional frequency scale: the first solid's shear-wave frequency sqrt(mu/rho)/L
    (the paper's ring); 1 (the viscous scale nu/L^2) without a solid."""
    solid = stack.first_solid
    if solid is None:
        return 1.0
    return math.sqrt(solid.material.lame[1] / solid.rho) / stack.length * stack.time_scale


#: half-widths (relative) of the brackets that test for a root on an axis
_SNAP_WIDTHS = (1e-9, 1e-7, 1e-5, 1e-3)
#: a candidate whose offset from the axis is below this fraction of |z| is on it (round-off)
_AXIS_ROUNDOFF = 1e-12
#: a root with |Re| (|Im| in vacuum) below this fraction of |z| is a candidate for the axis
_AXIS_RTOL = 1e-5


#: the error estimate (:func:`_error_estimate`) is the largest of ENTRIES_FACTOR x the running
#: bound of the entries' rounding, NOISE_FACTOR x the measured noise of D and ERROR_FLOOR:
#: calibrated on stress seed 905 against mpmath references (2,000 samples, 1,992 roots: every
#: ratio estimate / max(true error, eps) >= 1.32, median 9.57, with the 16-point stencil;
#: docs/validation.md section 7)
ENTRIES_FACTOR = 1.25
NOISE_FACTOR = 8.0
ERROR_FLOOR = 4 * EPS
#: relative spacing and offsets of the stencil along which the noise of D is measured: 16 points
#: (13 fourth differences).  With 8 (5 differences) the measured sigma scattered by ~2x from one
#: rounding pattern to the next: compiling the Bessel block's magnitudes (the same entries to
#: rounding) moved one estimate of seed 905 (sample 1057) below its true error, 1.6e-15
NOISE_STEP = 1e-7
_NOISE_OFFSETS = np.arange(16) - 7.5


def _error_estimate(z: complex, x: np.ndarray, y: np.ndarray, sens: float, log_d: np.ndarray,
                    magnitudes: np.ndarray) -> float:
    """Estimated relative error of the double-precision root z: the larger of two first-order
    root shifts, relative to |z|, times their factors, between ERROR_FLOOR and 1.

    * entries: each entry of M in error by up to eps times the sum of the magnitudes of the terms
      it is made of (``magnitudes``, :func:`solver.system.assemble`) moves the root by
      eps |y|^T |M|~ |x| / |y^H M' x| (x, y the singular vectors of the smallest singular value,
      ``sens`` = |y^H M' x|): a running bound, sharp where the entries are computed to rounding
      (most roots) and large where a series cancels;
    * noise: the rounding noise of D measured on a stencil of 16 points around z (``log_d``,
      :func:`solver.roots.noise_level`), over |D'|: it catches the noise of Bessel functions at
      large arguments and of the LU factorisation, which the first misses.

    The first is a bound (a sum of worst cases, typically 5x the true error); the second is the
    standard deviation of a noise whose draw at the root can be 3-4x it (a complex Gaussian
    exceeds 3.5 sigma once in 2 x 10^5).

    (A normwise bound, eps ||M|| / sens, was the floor once: entries of the series with a
    cancelled leading term carried rounding far above their size, stress seed 905 samples 85,
    495, 764, with errors to 5e-7.  The plan now cancels those exactly
    (:data:`solver.layers.CANCELLED`), and the normwise bound overestimated the error there by
    1e5-1e10.)"""
    entries = EPS * float(np.abs(y) @ magnitudes @ np.abs(x)) / max(sens, 1e-300)
    d = np.exp(log_d - log_d.real.max())
    mid = d.size // 2
    slope = abs(d[mid] - d[mid - 1]) / (NOISE_STEP * abs(z))
    noise = rootfind.noise_level(d) / slope if slope > 0 else math.inf
    err = max(ENTRIES_FACTOR * entries, NOISE_FACTOR * noise) / abs(z)
    return float(min(max(err, ERROR_FLOOR), 1.0))


def _mirrored(found: list[complex]) -> list[complex]:
    """The distinct roots with Re >= 0 (a root and its mirror -conj(z) are one), by |z|."""
    return sorted(rootfind.distinct([complex(abs(z.real), z.imag) for z in found], 1e-8), key=abs)


def _onto_axis(z: complex, d: complex) -> complex:
    """z projected onto the axis of direction d (1j imaginary, 1.0 real)."""
    return complex(0.0, z.imag) if d == 1j else complex(z.real, 0.0)


def _finalize(stack: system.Model, n: int, found: list[complex], count: int, vacuum: bool):
    """Snap axis roots, keep Re >= 0, and estimate the quality of the ``count`` lowest: one batch.

    Quality: residual = smallest / largest singular value of M, and the relative error
    estimate of :func:`_error_estimate`.  D is real on the imaginary axis (and in vacuum on the
    real axis), so a sign change of D across a bracket on the axis, wider than ten times the
    error estimate, proves the root lies on the axis exactly.  Returns (roots, [(residual,
    error)], notes)."""
    mirrored = _mirrored(found)
    chosen = np.array(mirrored[:count], dtype=complex)
    roots = list(mirrored)
    axis = []   # (index, t, axis direction): the candidates whose bracket is evaluated
    for i, z in enumerate(mirrored):
        if abs(z.real) < _AXIS_RTOL * abs(z):
            t, d = z.imag, 1j
        elif vacuum and abs(z.imag) < _AXIS_RTOL * abs(z):
            t, d = z.real, 1.0
        else:
            continue
        if abs(z.real if d == 1j else z.imag) < _AXIS_ROUNDOFF * abs(z):
            # the axis to round-off (Halley's and Newton's steps keep a root of a function real
            # on the axis on it): no bracket needed (the usual case)
            roots[i] = _onto_axis(z, d)
        else:
            axis.append((i, t, d))
    snap_pts = [t * (1 + s * w) * d for _, t, d in axis for w in _SNAP_WIDTHS for s in (-1, 1)]
    stencil = (chosen[:, None] * (1 + NOISE_STEP * _NOISE_OFFSETS[None, :])).ravel()
    pts = np.concatenate([chosen, stencil, np.array(snap_pts, dtype=complex)])
    # the magnitudes are needed at the k roots only, but one batch for all points costs ~0.1 ms
    # against ~0.4-0.6 ms for a second assembly
    M, logscale, magnitudes = system.assemble(stack, n, pts, magnitudes=True)
    k = chosen.size
    m = _NOISE_OFFSETS.size
    quality = []
    # the stencils' and the snap brackets' determinants in one call (each matrix on its own)
    sign_all, logabs = np.linalg.slogdet(M[k:]) if k else (None, None)
    if k:
        sign = sign_all[:k * m]
        log_d = (logabs[:k * m] + np.log(sign) + logscale[k:k + k * m]).reshape(k, m)
    # M' at a root: the central difference of the stencil's two middle points, z (1 -+ NOISE_STEP / 2)
    mid = k + m // 2
    for i in range(k):
        u, s, vh = np.linalg.svd(M[i])
        x, y = vh[-1].conj(), u[:, -1]
        slope = (M[mid + i * m] - M[mid + i * m - 1]) / (NOISE_STEP * chosen[i])
        sens = abs(y.conj() @ slope @ x)
        err = _error_estimate(chosen[i], x, y, sens, log_d[i], magnitudes[i])
        quality.append((float(s[-1] / s[0]), err))
    snap_from = k + k * m
    if axis:
        sign = sign_all[k * m:]
        cos = np.cos(np.angle(sign) + logscale[snap_from:].imag).reshape(len(axis), len(_SNAP_WIDTHS), 2)
        for j, (i, _, d) in enumerate(axis):
            err = quality[i][1] if i < k else 0.0
            w = next((m for m, width in enumerate(_SNAP_WIDTHS) if width >= 10 * err), None)
            alone = w is not None and not any(
                abs(other - mirrored[i]) <= 2 * _SNAP_WIDTHS[w] * abs(mirrored[i])
                for m, other in enumerate(mirrored) if m != i)
            z = mirrored[i]
            if alone and cos[j, w, 0] * cos[j, w, 1] < 0:   # a sign change across the bracket proves it
                roots[i] = _onto_axis(z, d)
    notes = []
    for z in found:
        if z.real < 0 and not any(abs(-z.conjugate() - w) <= 1e-7 * abs(w) for w in found):
            notes.append(f"root {z:.6g} has no mirror -conj at {-z.conjugate():.6g}")
    return roots, quality, notes


def _circles_near_origin(logf, scale: float):
    """Circles of radius 1e-16 .. 1e-3 of ``scale`` around Omega = 0, sampled in one batch."""
    points = 16
    radii = scale * 10.0 ** np.arange(-16, -2, dtype=float)
    ring = np.exp(2j * np.pi * np.arange(points) / points)
    batch = rootfind.BatchedLogF(logf)
    batch.prefetch((radii[:, None] * ring[None, :]).ravel())
    circles = []
    evals = radii.size * points
    for r in radii:
        c, ev = rootfind.sample_circle(batch, r, points=points, max_points=64)
        evals += ev - points
        circles.append(c)
    return circles, evals


class DegenerateStack(ValueError):
    """D(Omega) vanishes identically for this stack and n (e.g. n = 0 of an incompressible fluid
    sealed by rigid walls: its uniform pressure is undetermined)."""


@lru_cache(maxsize=256)
def structural_origin_zeros(key: tuple, n: int) -> int:
    """Order of the zero of D at Omega = 0 (rigid-body and static modes, and a factor omega per
    traction row that only a fluid carries: a free fluid surface, a fluid-fluid interface): a
    property of the stack's :func:`solver.stack.topology` ``key``, not of the values.  Measured
    once on a well-conditioned stack of that topology (:func:`solver.stack.canonical`): the
    winding number of circles of 1e-6 .. 1e-3 of the frequency scale, the smallest two
    successive decades that agree (a slower genuine root of the canonical stack lies above
    them; smaller circles are blurred by round-off: a double zero, the rigid translation of a
    free assembly, splits into two at ~sqrt(eps))."""
    stack = canonical(key)
    model = system.model(stack)
    scale = omega_scale(stack)
    windings = {}
    for k in (-6, -5, -4, -3):
        c, _ = rootfind.sample_circle(lambda z: system.log_det(model, n, z), scale * 10.0**k,
                                      points=32, max_points=512)
        windings[k] = c.winding if c.resolved else None
    for k in (-6, -5, -4):
        if windings[k] is not None and windings[k] == windings[k + 1]:
            return windings[k]
    if all(w is None for w in windings.values()):
        raise DegenerateStack(f"n = {n}: the determinant of this stack vanishes identically (an "
                              "incompressible fluid sealed by rigid walls has an undetermined uniform "
                              "pressure at n = 0): give the fluid a finite speed of sound")
    raise RuntimeError(f"zero-frequency multiplicity of the topology {key} n={n} not established")


def _origin_circle(logf, scale: float, zeros: int):
    """The circle around Omega = 0 holding only the ``zeros`` zero-frequency zeros of D.

    Genuine roots can be tiny (1e-10 of the ring's frequency scale and below: slow viscous or
    compressible relaxations), so the smallest resolved circle (of 1e-16 .. 1e-3 of the scale)
    whose winding equals the structural multiplicity is taken; smaller circles may be blurred
    by round-off (a multiple zero at 0 splits into a cluster of radius ~ eps^(1/m), so for m >= 2
    genuine roots below ~1e-6 of the scale are out of reach).

    Returns (circle, certified, evaluations, hidden).  When no such circle exists (D is
    round-off near 0, e.g. in a very thin layer), the circle is the smallest resolved one whose
    winding is at least ``zeros``, not certified, and ``hidden`` = its winding - ``zeros`` is
    the number of genuine roots inside it that double precision cannot locate."""
    # usually no genuine root lies below 1e-3 of the scale: one circle there proves it
    top, evals = rootfind.sample_circle(logf, 1e-3 * scale, points=16, max_points=64, tail_tol=None)
    if top.resolved and top.winding == zeros:
        top.moments[:] = 0.0
        top.moments[0] = zeros
        return top, True, evals, 0
    circles, ev = _circles_near_origin(logf, scale)
    evals += ev
    # round-off splits an m-fold zero into a cluster of radius ~ eps^(1/m): stay outside it
    floor = scale * (1e3 * EPS) ** (1.0 / min(zeros, 2)) if zeros else 0.0
    for c1, c2 in zip(circles[:-1], circles[1:]):
        if c1.radius < floor:
            continue
        if c1.resolved and c1.winding == zeros and (not c2.resolved or c2.winding >= zeros):
            c1.moments[1:] = 0.0   # zeros at the origin contribute nothing to s_p, p >= 1
            return c1, True, evals, 0
    for i, c in enumerate(circles):
        later = [d.winding for d in circles[i:] if d.resolved]
        if c.radius >= floor and c.resolved and c.winding >= zeros and min(later) == c.winding:
            return c, False, evals, c.winding - zeros
    return circles[-1], False, evals, 0


#: decades below a circle's radius searched for the roots inside it that double precision hides
_HIDDEN_DECADES = 12
#: at most this many roots in an annulus are looked for on the imaginary axis in mpmath: the
#: round-off zone near Omega = 0 holds a few overdamped roots (1-3 in the stress samples), and a
#: scan costs ~30 s - 2 min per precision at 100+ points (stress seed 905, sample 300: an annulus
#: of 88 roots, mostly oscillatory, that double precision did not all locate, took 41 min)
_HIDDEN_MAX_ROOTS = 6


def _hidden_axis_roots(stack: system.Model, n: int, radius: float, expected: int,
                       decades: int = _HIDDEN_DECADES) -> list[complex] | None:
    """The ``expected`` roots of D inside |Omega| < ``radius`` that double precision cannot
    resolve (a circle's winding counts them), located on the imaginary axis with the mpmath
    determinant: sign changes on a log grid down to 10^-decades of the radius, at rising precision
    (30 .. 340 digits) until two precisions give the same roots to 8 digits.  None when they
    are not all on the axis (two precisions agree on fewer or more) or not found.  Work: at most
    six scans of ``8 decades`` mpmath determinants."""
    from .mp import axis_roots_mp, polish_root_mp

    previous = None
    for dps in (30, 40, 60, 100, 180, 340):
        ts = axis_roots_mp(stack, n, radius * 10.0**-decades, radius, dps, points=8 * decades)
        roots = sorted(float(t) for t in ts)
        agree = (previous is not None and len(roots) == len(previous)
                 and all(abs(a - b) <= 1e-8 * abs(a) for a, b in zip(roots, previous)))
        if agree and len(roots) != expected:
            # two precisions give the same roots on the axis, not as many as the winding
            # counts: the others are not on the axis (higher precision would not change that)
            return None
        if agree:
            # and each is a zero of D that the secant iteration converges to from there (a
            # bracket's findroot alone stops where the grid puts it, at every precision)
            confirmed = []
            for t in roots:
                w, agree = polish_root_mp(stack, n, complex(0.0, t), dps, want=8, max_digits=340,
                                          tol_digits=14)
                if w is None or agree < 6 or abs(w - 1j * t) > 1e-6 * t:
                    return None
                confirmed.append(complex(0.0, w.imag))
            return confirmed
        previous = roots
    return None


#: a root near Omega = 0 whose double-precision error estimate is below this is a resolved zero
#: of D, not round-off (a round-off zero has no sensitivity): the mpmath check is skipped
NEAR_ORIGIN_TRUSTED = 1e-8


def _check_near_origin(stack: system.Model, n: int, roots: list[complex], scale: float,
                       quality: list[tuple[float, float]]):
    """Roots with Im omega < 0, and the reported roots (``quality``: their (residual, error
    estimate)) within 1e-3 of the frequency scale whose estimate exceeds ``NEAR_ORIGIN_TRUSTED``,
    checked with the independent mpmath determinant (double-precision D is round-off close to its
    zeros at Omega = 0).  Genuine tiny roots can need 100-300 digits: the precision rises to 340.
    Returns (refuted, unconfirmed, corrected): no mpmath run at any precision finds a root near a
    refuted one (a round-off zero: dropped); an unconfirmed one is found, but two runs do not
    agree to 6 digits (kept, not certified); ``corrected`` maps a root on the imaginary axis to
    the mpmath root found within a factor 100 of it when the double-precision one is off."""
    from .mp import confirm_axis_root_mp, polish_root_mp

    refuted, unconfirmed, corrected = [], [], {}
    for i, z in enumerate(roots):
        near = abs(z) < 1e-3 * scale and i < len(quality) and quality[i][1] > NEAR_ORIGIN_TRUSTED
        if near or z.imag < 0:
            w, agree = polish_root_mp(stack, n, z, 30, want=8, max_digits=340, tol_digits=14)
            if w is not None and abs(w - z) <= 1e-6 * abs(z) and agree >= 6:
                continue
            if z.real == 0 and z.imag > 0:
                # the double-precision root may be far off here (D is round-off): look for a sign
                # change of D on the axis within a factor 100, at rising precision
                t, agree = confirm_axis_root_mp(stack, n, z.imag)
                if t is not None and agree >= 6:
                    corrected[z] = complex(0.0, t)
                    continue
                w = None if t is None else complex(0.0, t)
            if w is None or abs(w - z) > 1e-2 * abs(z):
                refuted.append(z)
            else:
                unconfirmed.append(z)
    return refuted, unconfirmed, corrected


def _relocate_near_origin(stack: system.Model, n: int, roots: list[complex], refuted: list[complex],
                          scale: float) -> list[complex] | None:
    """Roots on the imaginary axis below 1e-3 of the frequency scale, down to 1e-16 of it, found
    in mpmath (:func:`_hidden_axis_roots`), that stand for the ``refuted`` ones: as many as were
    refuted besides the axis roots already known there, or None."""
    top = 1e-3 * scale
    known = [z for z in roots if z not in refuted and z.real == 0 and 0 < z.imag < top]
    found = _hidden_axis_roots(stack, n, top, len(refuted) + len(known), decades=13)
    if found is None:
        return None
    new = [w for w in found if not any(abs(w - z) <= 1e-6 * abs(z) for z in known)]
    return new if len(new) == len(refuted) else None


def _count_with_mirrors(zs: list[complex], axis_rtol: float = 0.0) -> int:
    """Roots in the disk that ``zs`` (Re >= 0) stand for: 1 for one on the imaginary axis (|Re z| <=
    axis_rtol |z|; exactly 0 once snapped), 2 for a root and its mirror -conj(z)."""
    return sum(1 if abs(z.real) <= axis_rtol * abs(z) else 2 for z in zs)


@overload
def find_modes(config: Stack, n: int, count: int = 3, *, guesses: list[complex] | None = None,
               high_precision: bool | None = None, digits: int | None = None,
               tol: float = HIGH_PRECISION_THRESHOLD) -> ModeSet: ...


@overload
def find_modes(config: Parameters, case: str, vessel: str, n: int, count: int = 3, *,
               guesses: list[complex] | None = None, high_precision: bool | None = None,
               digits: int | None = None, tol: float = HIGH_PRECISION_THRESHOLD) -> ModeSet: ...


@single_threaded
def find_modes(config, *args, n=None, count=None, guesses=None, high_precision=None, digits=None,
               tol=HIGH_PRECISION_THRESHOLD):
    """The ``count`` lowest-|omega| physical eigenfrequencies of a stack and circumferential
    number n: ``find_modes(stack, n, count=3)``, or for the paper's configurations
    ``find_modes(params, case, vessel, n, count=3)`` (= ``find_modes(stack.paper(params, case,
    vessel), n, count)``).

    ``guesses`` (nondimensional roots with Re >= 0, e.g. ``previous.guesses()`` from a nearby
    parameter set) warm-start the search: they are polished and certified by one circle; if the
    count disagrees the cold search (expanding circles from the origin) runs.
    ``tol``: the relative error wanted (a plot needs ~1e-6, a table 1e-10).  A root whose
    double-precision error estimate exceeds it is polished with the mpmath determinant at
    ``digits`` (default 34); ``high_precision`` forces (True) or forbids (False) the polish.
    """
    t_start = time.perf_counter()
    description, (n, count), case, vessel = configuration(config, args, ("n", "count"), (3,),
                                                          {"n": n, "count": count})
    n = check_n(n)
    if not isinstance(count, int) or count < 1:
        raise ValueError(f"count must be a positive integer (got {count!r})")
    if not (isinstance(tol, (int, float)) and 0 < tol < 1):
        raise ValueError(f"tol must be a relative error between 0 and 1 (got {tol!r})")
    stack = system.model(description)
    vacuum = not description.indices("fluid")   # undamped: the roots are real

    assembler = system.assembler(stack, n)

    def logf(z):
        return assembler.log_det(z)

    def counting_logf(z):   # a warm circle's: its count and moments need ~1e-10 only
        return assembler.log_det(z, wide=True)

    scale = omega_scale(description)
    key = (topology(description), n)
    notes: list[str] = []
    result = None
    limit = 0.7 * singular_radius(stack)
    if guesses:
        zeros = structural_origin_zeros(*key)
        warm = _warm(logf, counting_logf, guesses, count, zeros)
        if warm is not None and warm[1] < limit:
            found, radius, in_disk, evals = warm
            positive, quality, more = _finalize(stack, n, found, count, vacuum)
            if not more and in_disk > _count_with_mirrors(positive) and positive:
                # the circle holds roots beyond the guesses: locate them in the annulus between
                # the largest root and the circle, then check the count again
                extra, ev = _roots_beyond(logf, positive, radius, zeros)
                evals += ev
                if extra:
                    positive, quality, more = _finalize(stack, n, positive + extra, count, vacuum)
            if not more and _count_with_mirrors(positive) == in_disk:
                result = positive, quality, True, radius, in_disk, evals, [], math.inf
    if result is None:
        found, certified, radius, in_disk, evals, more, complete_to = _cold(
            logf, scale, count, key, limit,
            hidden_roots=lambda radius, k, decades=_HIDDEN_DECADES: _hidden_axis_roots(
                stack, n, radius, k, decades),
            axis=1.0 if vacuum else 1j)
        positive, quality, more2 = _finalize(stack, n, found, count, vacuum)
        certified &= not more2 and _count_with_mirrors(positive) == in_disk
        if more2:
            complete_to = 0.0
        result = positive, quality, certified, radius, in_disk, evals, more + more2, complete_to
    positive, quality, certified, radius, in_disk, evals, more, complete_to = result
    notes += more
    refuted, unconfirmed, corrected = _check_near_origin(stack, n, positive, scale, quality)
    if corrected:
        notes.append("root(s) near Omega = 0 located by the mpmath determinant on the imaginary axis "
                     "(double precision is round-off there): "
                     + ", ".join(f"{z.imag:.3g}j -> {w.imag:.6g}j" for z, w in corrected.items()))
        positive = sorted((corrected.get(z, z) for z in positive), key=abs)
        positive, quality, _ = _finalize(stack, n, positive, count, vacuum)
    if refuted:
        # a round-off zero of D near 0 that the winding counts may stand for a genuine root on
        # the imaginary axis that double precision misplaces: look for it there in mpmath
        relocated = _relocate_near_origin(stack, n, positive, refuted, scale)
        if relocated is not None:
            notes.append("root(s) near Omega = 0 misplaced by the double-precision determinant "
                         "(round-off there) located on the imaginary axis by the mpmath determinant: "
                         + ", ".join(f"{w.imag:.6g}j" for w in relocated))
            positive = sorted([z for z in positive if z not in refuted] + relocated, key=abs)
            positive, quality, _ = _finalize(stack, n, positive, count, vacuum)
            refuted = []
    if refuted:
        certified = False
        notes.append(f"{len(refuted)} zero(s) of the double-precision determinant near Omega = 0 "
                     f"({', '.join(f'{z:.3g}' for z in refuted)}) not found by the mpmath "
                     "determinant up to 340 digits: round-off, dropped; the count is not certified")
        positive = [z for z in positive if z not in refuted]
        positive, quality, _ = _finalize(stack, n, positive, count, vacuum)
        complete_to = 0.0
    if unconfirmed:
        certified = False
        complete_to = 0.0
        notes.append(f"{len(unconfirmed)} root(s) near Omega = 0 "
                     f"({', '.join(f'{z:.3g}' for z in unconfirmed)}) not confirmed to 6 digits by the "
                     "mpmath determinant up to 340 digits: kept, not certified")
    lower = [z for z in positive if z.imag < -1e-9 * abs(z)]
    if lower:
        certified = False
        notes.append(f"{len(lower)} root(s) with Im omega < 0 (growing): check the parameters")
        complete_to = 0.0
    chosen = positive[:count]
    modes = []
    for i, (z, (residual, err)) in enumerate(zip(chosen, quality)):
        precision, text = "double", ""
        want_hp = high_precision if high_precision is not None else err > tol
        if want_hp:
            polished = _polish_mp(stack, n, z, err, digits)
            if polished is None:
                notes.append(f"high-precision polish of root {i} did not improve it; kept double")
            else:
                z, err, precision, text = polished
        modes.append(_mode(stack, n, i, z, residual, certified or abs(z) < complete_to, err,
                           precision, text))
    if len(modes) < count:
        certified = False
        notes.append(f"only {len(modes)} of {count} roots found")
    return ModeSet(n=n, case=case, vessel=vessel, modes=modes, search_radius=radius,
                   roots_in_disk=in_disk, certified=certified, evaluations=evals,
                   seconds=time.perf_counter() - t_start, notes=notes, roots=positive)


def _kind(z: complex) -> str:
    if z.real == 0 and z.imag > 0:
        return "overdamped"
    return "undamped" if z.imag == 0 else "oscillatory"


def _mode(stack: system.Model, n: int, index: int, z: complex, residual: float, certified: bool,
          err: float, precision: str, text: str = "") -> Mode:
    omega = complex(stack.omega(z))
    return Mode(n=n, index=index, Omega=z, omega=omega, kind=_kind(z),
                damping_ratio=omega.imag / abs(omega), residual=residual, certified=certified,
                error_estimate=err, precision=precision, digits=text)


def _polish_mp(stack: system.Model, n: int, z: complex, err: float, digits: int | None):
    """The mpmath polish of root z (double-precision error estimate ``err``): (root, error
    estimate, 'mp<digits>', all agreeing digits as text), or None when it does not improve z."""
    import mpmath

    from .mp import digits_text, polish_root_mp

    z_mp, agree = polish_root_mp(stack, n, z, digits, as_mp=True)
    z_hp = None if z_mp is None else complex(z_mp)
    if z_hp is None or abs(z_hp - z) > 1e-6 * abs(z) or 10.0 ** (-agree) >= err:
        return None
    if z.real == 0 or abs(z_hp.real) < 10.0 ** (2 - agree) * abs(z_hp):
        # on the imaginary axis, at the root's own precision (``1j * z_mp.imag`` rounded it to
        # mpmath's working precision, 53 bits: the digits shown past the 16th were a double's)
        with mpmath.workdps(agree + 10):
            z_mp = mpmath.mpc(0, z_mp.imag)
        z_hp = complex(0.0, z_hp.imag)
    # Omega is a double: rounded to 1e-16 at best
    return z_hp, max(10.0 ** (-agree), EPS), f"mp{agree}", digits_text(z_mp, agree)


@single_threaded
def refine_mode(config: Stack | Parameters, *args, **keywords) -> Mode:
    """``refine_mode(stack, mode, digits=None)`` or ``refine_mode(params, case, vessel, mode,
    digits=None)``: ``mode`` polished with the mpmath determinant (as ``find_modes(...,
    high_precision=True)`` does): for a root found in double precision and shown at once, refined
    later.  Returns ``mode`` itself when the polish does not improve it."""
    description, (mode, digits), _, _ = configuration(config, args, ("mode", "digits"), (None,), keywords)
    stack = system.model(description)
    polished = _polish_mp(stack, mode.n, mode.Omega, mode.error_estimate, digits)
    if polished is None:
        return mode
    z, err, precision, text = polished
    return _mode(stack, mode.n, mode.index, z, mode.residual, mode.certified, err, precision, text)


def singular_radius(stack: system.Model) -> float:
    """|Omega| of the nearest essential singularity of D: where a fluid's longitudinal modulus
    rho c^2 + (4/3) j omega eta vanishes, omega = 3 j rho c^2 / (4 eta), kp -> infinity and
    compressional roots accumulate.  The argument principle holds only inside this radius."""
    fluids = [layer.medium for layer in stack.layers if isinstance(layer.medium, media.Fluid)]
    radii = [3 * f.rho * f.c**2 / (4 * f.eta) * stack.time_scale for f in fluids if math.isfinite(f.c)]
    return min(radii, default=math.inf)


#: first samples of each circle of the cold search, and the Fourier tail that resolves it: the
#: moments then give roots to ~1e-4, which Halley's method polishes in two steps
_CIRCLE_POINTS = 48
_CIRCLE_TAIL = 1e-4
#: a circle not resolved by _CIRCLE_MAX samples (a root close to it) is replaced by one of
#: radius R x _NUDGES[i], the first that resolves.  Overdamped roots on the imaginary axis are
#: spaced by ratios ~1.5 (squared Bessel zeros), so steps of 1.5 and 2.25 often met the next root
#: 7-8 % from the circle; 1.25 / 0.8 / 1.6 with up to 192 samples need 2.7x fewer evaluations
#: for the water spectrum (18,913 -> 7,024; paper and water, both vessels, Table 2: 67,650 ->
#: 36,305), the same roots
_CIRCLE_MAX = 192
_NUDGES = (1.25, 0.8, 1.6)
#: ratio of the radii of successive circles of the cold search
_GROWTH = 4.0


def _cold(logf, scale: float, count: int, key, limit: float = math.inf, hidden_roots=None,
          axis: complex = 1j):
    """Expanding circles from the origin until ``count`` roots (Re >= 0) are found, within
    ``limit`` (nondimensional radius).  ``hidden_roots(radius, count, decades)``: locates the
    roots in the ``decades`` below ``radius`` that double precision cannot (or returns None).
    ``axis``: the direction on which D has a constant phase (1j damped, 1 undamped).  Returns (roots,
    certified, radius, count in the disk, evaluations, notes, radius below which every root is
    located even when not all are)."""
    notes: list[str] = []
    zeros = structural_origin_zeros(*key)
    origin, certified, evals, hidden = _origin_circle(logf, scale, zeros)
    found: list[complex] = []
    located = None
    if hidden and hidden_roots is not None:
        located = hidden_roots(origin.radius, hidden)
        if located is not None:
            found.extend(located)
            certified = True
            notes.append(f"{hidden} root(s) inside |Omega| = {origin.radius:.3g}, where the double-precision "
                         "determinant is round-off, located on the imaginary axis by the mpmath determinant")
    complete_to = math.inf if certified else 0.0   # every root below this radius is located
    if not certified:
        notes.append("no circle around Omega = 0 resolves the zero-frequency zeros")
    inner = origin
    R = max(4 * inner.radius, 1e-3 * scale)   # tiny roots below: found by splitting the annulus
    skipped = 0
    for _ in range(80):
        R = min(R, limit)
        outer, ev = rootfind.sample_circle(logf, R, points=_CIRCLE_POINTS, max_points=_CIRCLE_MAX,
                                           tail_tol=_CIRCLE_TAIL)
        evals += ev
        if not outer.resolved and R > 1e-3 * scale:
            # most often a root close to the circle: step past it
            for factor in _NUDGES:
                if R * factor > limit or R * factor <= 1.05 * inner.radius:
                    continue
                outer, ev = rootfind.sample_circle(logf, R * factor, points=_CIRCLE_POINTS,
                                                   max_points=_CIRCLE_MAX, tail_tol=_CIRCLE_TAIL)
                evals += ev
                if outer.resolved:
                    R *= factor
                    break
        if not outer.resolved and R > 1e-3 * scale:
            outer, ev = rootfind.resolved_circle(logf, R)
            evals += ev
            # too many roots, or a root too close, for one circle (near the singular radius,
            # where compressional roots accumulate): a circle between the last one and R
            tries = 0
            while not outer.resolved and tries < 6 and R > 1.2 * inner.radius:
                R = math.sqrt(R * inner.radius)
                outer, ev = rootfind.resolved_circle(logf, R)
                evals += ev
                tries += 1
        if not outer.resolved:
            # round-off can make a band of small circles unresolvable (e.g. near rigid-body
            # zeros): step over it; the winding of the next resolved circle still counts all
            skipped += 1
            if skipped > 10 or R >= limit:
                certified = False
                complete_to = min(complete_to, inner.radius)
                notes.append(f"circle |Omega| = {R:.3g} could not be resolved")
                break
            R *= 4.0
            continue
        skipped = 0
        new, cert, ev = rootfind.roots_in_annulus(logf, inner, outer)
        evals += ev
        k = outer.winding - inner.winding
        if not cert:
            # a root the moments did not locate may sit in a valley of |D| along the axis
            on_axis, ev = rootfind.roots_on_ray(logf, axis, inner.radius, outer.radius,
                                                points=max(64, 8 * k))
            evals += ev
            merged = rootfind.distinct(new + on_axis, 1e-8)
            if len(merged) == k:
                new, cert = merged, True
        if not cert and hidden_roots is not None and R <= 1e-2 * scale and k <= _HIDDEN_MAX_ROOTS:
            # close to Omega = 0 double precision may resolve the circles (the count) and not the
            # roots between them (D is round-off there): they lie on the imaginary axis
            decades = max(1, math.ceil(math.log10(outer.radius / inner.radius)))
            mp_roots = hidden_roots(outer.radius, k, decades)
            if mp_roots is not None and all(abs(w) >= inner.radius for w in mp_roots):
                new, cert = mp_roots, True
                notes.append(f"{k} root(s) in {inner.radius:.3g} <= |Omega| < {R:.3g}, where the "
                             "double-precision determinant is round-off, located on the imaginary "
                             "axis by the mpmath determinant")
        if not cert:
            certified = False
            complete_to = min(complete_to, inner.radius)
            notes.append(f"roots in {inner.radius:.3g} <= |Omega| < {R:.3g} not all located")
        found.extend(new)
        inner = outer
        if sum(1 for z in found if z.real >= -1e-9 * abs(z)) >= count:
            break
        if R >= limit:
            certified = False
            complete_to = min(complete_to, inner.radius)
            notes.append(f"search stopped at |Omega| = {R:.4g}: the fluid's longitudinal modulus "
                         "rho c^2 + (4/3) j omega eta vanishes at omega = 3j rho c^2/(4 eta) "
                         f"(|Omega| = {limit / 0.7:.4g}), where compressional roots accumulate; "
                         "roots beyond are not certified")
            break
        R *= _GROWTH
    in_disk = inner.winding - origin.winding + (len(located) if located else 0)
    return found, certified, inner.radius, in_disk, evals, notes, complete_to


def _roots_beyond(logf, known: list[complex], radius: float, origin_zeros: int):
    """Roots in max|known| < |Omega| < radius, provided the disk up to just beyond the known
    roots holds exactly them (argument principle); returns (roots, evaluations)."""
    r1 = 1.1 * max(abs(z) for z in known)
    if r1 >= radius:
        return [], 0
    inner, ev1 = rootfind.resolved_circle(logf, r1)
    outer, ev2 = rootfind.resolved_circle(logf, radius)
    evals = ev1 + ev2
    if not (inner.resolved and outer.resolved) or inner.winding - origin_zeros != _count_with_mirrors(known):
        return [], evals
    new, ok, ev = rootfind.roots_in_annulus(logf, inner, outer)
    return (new if ok else []), evals + ev


#: at most this many roots inside the warm-start circle are located from its moments
_WARM_MOMENT_ROOTS = 6
#: samples on the warm-start circle: its moments locate a root at |z| = R / 1.5 to ~1.5^-31 / 31 =
#: 1e-7, so one Halley step (error ~ step^3) finishes it
_WARM_POINTS = 32


def _moment_starts(circle, inside: int) -> np.ndarray:
    """The ``inside`` roots located from a circle's contour moments, those with Re >= 0 (to
    round-off): starting values one polishing step from the roots."""
    located = rootfind.newton_sums_to_roots(circle.moments, inside)
    return located[located.real >= -1e-6 * np.abs(located)]


def _warm(logf, counting_logf, guesses: list[complex], count: int, origin_zeros: int):
    """Polish ``guesses`` and count the roots inside one circle (argument principle).

    ``counting_logf``: log D for the circle, whose count and moments need ~1e-10 only (the roots
    are polished on ``logf``): :func:`solver.system.log_det` with the wide series.  Returns
    (roots, radius, count in the disk, evaluations), or None when the polish fails; the caller
    compares the count with the roots found."""
    g = np.array(sorted(guesses, key=abs), dtype=complex)
    mags = np.abs(g)
    R = 1.5 * mags[-1] if len(mags) <= count else math.sqrt(mags[count - 1] * mags[count])
    # only the guesses inside the circle matter (a root that moved in is caught by the count)
    g = g[: max(count, int(np.sum(mags < R)))]
    # the circle alone in the first batch: the guesses' own polish (below) is needed only where
    # the circle's moments do not locate the roots
    batch = rootfind.BatchedLogF(logf)
    circles = rootfind.BatchedLogF(counting_logf)
    z, conv = None, None
    evals = 0
    circle, _ = rootfind.sample_circle(circles, R, points=_WARM_POINTS, max_points=_WARM_POINTS,
                                       tail_tol=None)
    inside = circle.winding - origin_zeros if circle.resolved else 0
    if 0 < inside <= _WARM_MOMENT_ROOTS:
        # the circle's moments locate the roots inside it far better than the previous
        # parameters' roots do (see _WARM_POINTS): one polishing step instead of four
        start = _moment_starts(circle, inside)
        if start.size >= count:   # (its points are not needed again: not memoised)
            z, conv, evals = rootfind.polish(batch.logf, start)
    if z is None or not conv.all() or len(rootfind.distinct([complex(v) for v in z], 1e-8)) < count:
        z, conv, ev = rootfind.polish(batch, g)
        evals += ev
    if not conv.all():
        return None
    found = [w for w in rootfind.distinct([complex(v) for v in z], 1e-8) if abs(w) < R]
    if len(found) < count:
        return None
    ev = 0
    if not circle.resolved:     # only the count is needed: a nearby radius where it is resolved
        circle, ev = rootfind.resolved_circle(circles, R, tail_tol=None)
    if not circle.resolved:
        return None
    inside = circle.winding - origin_zeros
    if _count_with_mirrors(_mirrored(found), axis_rtol=_AXIS_RTOL) < inside <= _WARM_MOMENT_ROOTS:
        # roots moved into the disk below the tracked ones (the overdamped fluid roots descend
        # as a gap widens): the circle's moments locate them all, one more polish finishes them
        z, conv, ev2 = rootfind.polish(batch, _moment_starts(circle, inside))
        ev += ev2
        if conv.all():
            found = [w for w in rootfind.distinct(found + [complex(v) for v in z], 1e-8)
                     if abs(w) < circle.radius]
    return found, circle.radius, inside, evals + ev
