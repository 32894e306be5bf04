"""High-precision reference: the same boundary-value determinant in mpmath.

Independent of the double-precision basis of :mod:`solver.layers`: plain J_n and Y_n of mpmath
(no series, no scaling, no Hankel switch), so cancellation and exponential growth are simply
absorbed by the working precision.  Its determinant differs from the double-precision D(omega) by
a nonzero factor away from omega = 0, so the zeros are the same.  About 100x slower than numpy:
used to polish roots whose double-precision error estimate is too large, and as the truth in
tests, the stress test and the benchmarks.  mpmath does its integer arithmetic in GMP when gmpy2
is installed (a dependency): a 30-digit determinant 37.7 -> 25.7 ms, the elastic spectra at
table precision 4.7 -> 2.3-2.6 s (docs/bench_solver.txt), the determinants bitwise the same (54 of
them at 50 digits compared, three configurations, both presets).
"""

from __future__ import annotations

import mpmath as mp

from . import budget, media
from .system import Model, layer_radii, placements

DEFAULT_DIGITS = 34


def _medium(medium: media.Medium, omega, stack: Model):
    """(kp^2, ks^2, mu, lam kp^2, lam/M) nondimensional, in mpmath."""
    L, S = mp.mpf(stack.length), mp.mpf(stack.stress)
    rho = mp.mpf(medium.rho)
    rho_om2 = rho * omega**2 * L**2 / S
    if isinstance(medium, media.Solid):
        lam, mu = (mp.mpf(v) for v in medium.lame)
        M = lam + 2 * mu
        return rho_om2 * S / M, rho_om2 * S / mu, mu / S, rho_om2 * lam / M, lam / M
    mu = 1j * omega * mp.mpf(medium.eta)
    if mp.isinf(medium.c):
        lam_over_M = mp.mpf(1)
        kp2 = mp.mpc(0)
    else:
        rc2 = rho * mp.mpf(medium.c) ** 2
        M = rc2 + mp.mpf(4) / 3 * mu
        lam_over_M = (rc2 - mp.mpf(2) / 3 * mu) / M
        kp2 = rho_om2 * S / M
    ks2 = -1j * omega * rho / mp.mpf(medium.eta) * L**2
    return kp2, ks2, mu / S, rho_om2 * lam_over_M, lam_over_M


def _potential(n: int, kind: str, k, r):
    """f, f', f'' of Z_n(k r) (J or Y); k = 0 gives the static limits r^n, r^-n (log r, n = 0)."""
    if k == 0:
        if kind == "J":
            return r**n, n * r ** (n - 1), n * (n - 1) * r ** (n - 2)
        if n == 0:
            return mp.log(r), 1 / r, -1 / r**2
        return r ** (-n), -n * r ** (-n - 1), n * (n + 1) * r ** (-n - 2)
    fn = mp.besselj if kind == "J" else mp.bessely
    z = k * r
    if mp.im(z) == 0 and mp.re(z) > 0:
        z = mp.re(z)   # mpmath returns 0 for tiny complex arguments with a zero imaginary part
    zn, zn1 = fn(n, z), fn(n + 1, z)
    f1 = k * (n / z * zn - zn1)
    f2 = -f1 / r + (mp.mpf(n) ** 2 / r**2 - k**2) * zn
    return zn, f1, f2


def _columns(n: int, layer, omega, stack: Model, r):
    kp2, ks2, mu, lam_kp2, lam_over_M = _medium(layer.medium, omega, stack)
    kp, ks = mp.sqrt(kp2), mp.sqrt(ks2)
    cols = []
    kinds = ("J",) if layer.regular else ("J", "Y")
    for kind in kinds:
        if n == 0 and kind == "J" and kp2 == 0:
            cols.append([0, 0, -lam_over_M, 0])      # incompressible n = 0: pressure only
        else:
            f, f1, f2 = _potential(n, kind, kp, r)
            cols.append([f1, -n * f / r, -lam_kp2 * f + 2 * mu * f2, 2 * mu * n * (f / r**2 - f1 / r)])
        g, g1, g2 = _potential(n, kind, ks, r)
        cols.append([n * g / r, -g1, 2 * mu * n * (g1 / r - g / r**2), mu * (g1 / r - g2 - n**2 * g / r**2)])
    return cols   # list of columns, each [U, V, S, T]


def matrix_mp(stack: Model, n: int, Omega) -> mp.matrix:
    """M(Omega) in mpmath at the current precision (columns of two or more nonzero entries
    scaled to unit max entry)."""
    omega = mp.mpc(Omega) / mp.mpf(stack.time_scale)
    N = stack.size
    M = mp.matrix(N, N)
    blocks = []
    for layer in stack.layers:
        blocks.append([_columns(n, layer, omega, stack, mp.mpf(float(r))) for r in layer_radii(layer)])
    for row, col, i, pos, quantities, sign in placements(stack):
        per_radius = blocks[i][pos]
        for c, column in enumerate(per_radius):
            for q, value in enumerate(column[quantities]):
                M[row + q, col + c] = sign * value
    for j in range(N):
        entries = [abs(M[i, j]) for i in range(N)]
        # a column with one nonzero entry (a single layer's n = 0 columns decouple) is left as
        # it is: divided by its own size it would lose its zero
        if sum(1 for e in entries if e) > 1:
            scale = max(entries)
            for i in range(N):
                M[i, j] /= scale
    return M


def _det(M: mp.matrix):
    """mp.det, with 0 for a matrix that has an all-zero column (mpmath's LU fails on it)."""
    budget.check()
    try:
        return mp.det(M)
    except (TypeError, ZeroDivisionError):
        return mp.mpf(0)


def det_mp(stack: Model, n: int, Omega, digits: int = DEFAULT_DIGITS):
    """det M(Omega) at ``digits`` significant digits (an mpc)."""
    with mp.workdps(digits):
        return _det(matrix_mp(stack, n, Omega))


def _agreement(root, previous, previous_dps: int) -> int:
    """Significant digits two runs share (the later at more digits), capped 10 below the
    precision of the earlier run."""
    scale = max(abs(root), abs(previous))
    diff = abs(root - previous) / scale if scale else mp.mpf(0)
    return int(min(previous_dps - 10, -mp.log10(diff) if diff > 0 else previous_dps - 10))


def polish_root_mp(stack: Model, n: int, z: complex, digits: int | None = None,
                   on_axis: bool | None = None, want: int = 16, max_digits: int | None = None,
                   as_mp: bool = False, tol_digits: int | None = None):
    """Refine a root ``z`` (nondimensional) with the mpmath determinant.

    Runs at ``digits`` (default 34), then at more digits (+10, +30, +70, ...) until two successful
    runs agree to ``want`` significant digits (the determinant can lose many digits to
    cancellation: thin gaps, large n, tiny roots).  ``max_digits`` (default ``max(160, digits +
    120)``) bounds the precision; there is always room for at least two runs.  Returns (root as
    complex, agreeing digits): the digits are those two independent runs share, capped 10 below the
    lower run's precision, and 0 when fewer than two runs succeeded (then the root is that of the
    single run, or None when none did); ``as_mp``: the root as an mpmath number (all its digits).
    ``tol_digits``: each run stops at this many digits instead of its full precision (a check that
    needs a few digits costs a few iterations).
    Roots on the imaginary axis (``on_axis``, default:
    Re z == 0) are refined as real functions on the axis."""
    digits = int(digits or DEFAULT_DIGITS)
    if max_digits is None:
        max_digits = max(160, digits + 120)
    max_digits = max(int(max_digits), digits + 10)   # room for two runs
    on_axis = (z.real == 0) if on_axis is None else on_axis
    previous, previous_dps, last = None, 0, None
    agree = 0
    dps, step = digits, 10
    while dps <= max_digits:
        # every precision starts from the double-precision root: a run started at the previous
        # root can stop at once when its determinant is still noise, and "agree" falsely
        root = _polish_once(stack, n, z, dps, on_axis, tol_digits)
        if root is not None:
            last = root
            if previous is not None:
                with mp.workdps(dps):
                    agree = _agreement(root, previous, previous_dps)
                if agree >= want:
                    break
            previous, previous_dps = root, dps
        dps += step
        step *= 2
    if last is None:
        return None, 0
    return (last if as_mp else complex(last)), max(agree, 0)


def digits_text(z, digits: int) -> str:
    """``z`` (mpc) as 're+imj', each part to the digits it has when z has ``digits`` relative."""
    parts = []
    size = abs(z)
    for part in (mp.re(z), mp.im(z)):
        if part == 0 or size == 0:
            parts.append("0")
            continue
        d = max(1, digits + int(mp.floor(mp.log10(abs(part) / size))))
        parts.append(mp.nstr(part, d, min_fixed=-mp.inf, max_fixed=mp.inf) if d < 20 else mp.nstr(part, d))
    im = parts[1]
    return f"{parts[0]}{'' if im.startswith('-') else '+'}{im}j"


def _polish_once(stack: Model, n: int, z, dps: int, on_axis: bool, tol_digits: int | None = None):
    """Secant iteration on det M at ``dps`` digits from z (complex or mpc); None if it fails.

    mpmath's ``findroot`` tests |f| and the step against absolute tolerances, so it runs here on
    O(1) quantities: the unknown is the relative offset u of the root, w = z (1 + u), and D is
    divided by its size 1e-3 away from z.  Unscaled, a tiny root (D ~ 1e-40 there) "converged"
    after one step, the same at 44 and 64 digits, and the two runs falsely agreed."""
    with mp.workdps(dps):
        tol = None if tol_digits is None else mp.mpf(10) ** -min(tol_digits, dps - 5)
        try:
            delta = mp.mpf(10) ** -8      # second point of the secant / bracket half-width
            z = mp.mpc(z)
            if on_axis:
                # D is a constant phase times a real function on the imaginary axis: bracket the
                # root (a sign change) and refine it inside the bracket, so it cannot jump
                t = mp.im(z)
                d0 = _det(matrix_mp(stack, n, mp.mpc(0, t * (1 + mp.mpf(10) ** -3))))
                if d0 == 0:
                    return None
                phase = mp.conj(d0) / abs(d0) ** 2

                def f(u):
                    return mp.re(phase * _det(matrix_mp(stack, n, mp.mpc(0, t * (1 + u)))))
                width = delta
                while width < mp.mpf(10) ** -2:
                    if f(-width) * f(width) <= 0:
                        u = mp.findroot(f, (-width, width), solver="anderson", tol=tol)
                        return mp.mpc(0, t * (1 + u)) if -width <= u <= width else None
                    width *= 100
                return None

            d0 = abs(_det(matrix_mp(stack, n, z * (1 + mp.mpf(10) ** -3))))
            if d0 == 0:
                return None

            def g(u):
                return _det(matrix_mp(stack, n, z * (1 + u))) / d0
            u = mp.findroot(g, (mp.mpc(0), mp.mpc(delta)), solver="secant", tol=tol)
            return z * (1 + u) if abs(u) <= mp.mpf(10) ** -5 else None
        except (ValueError, ZeroDivisionError):
            return None


def _across_bracket(stack: Model, n: int, phase, a, b, scale):
    """The rotated D on the axis as a function of u in [0, 1] across the bracket [a, b], of order
    1.  One argument only: ``mp.findroot`` first calls f(*starting points) to tell a
    multidimensional f, and a closure with default arguments (a=a, b=b, ...) took the second
    starting point as ``a`` and returned the bracket's end unverified (stress seed 905, sample
    1069: a root at 5.454e-6j reported at 4.62e-6j, so the hidden root was dropped)."""
    def f(u):
        t = a + (b - a) * u
        return mp.re(phase * _det(matrix_mp(stack, n, mp.mpc(0, t)))) / scale
    return f


def axis_roots_mp(stack: Model, n: int, t_lo: float, t_hi: float, dps: int, points: int = 48) -> list:
    """Roots j t of D on the imaginary axis with t_lo < t < t_hi, at ``dps`` digits: D is a
    constant phase times a real function there, so its sign changes on a log-spaced grid bracket
    them (independent of any double-precision estimate); each is refined inside its bracket.
    Returns the t values (mpf)."""
    with mp.workdps(dps):
        lo, hi = mp.mpf(t_lo), mp.mpf(t_hi)
        ts = [lo * (hi / lo) ** (mp.mpf(i) / (points - 1)) for i in range(points)]
        dets = [_det(matrix_mp(stack, n, mp.mpc(0, t))) for t in ts]
        # D is a constant phase times a real function on the axis: take the phase where |D| is
        # largest (small |D| may be round-off even here), and trust a sign change only where the
        # rotated D is real at both ends (else it is the round-off of a D that does not vanish)
        big = max(dets, key=abs)
        if big == 0:
            return []
        phase = mp.conj(big) / abs(big)
        rotated = [phase * d for d in dets]
        values = [mp.re(r) for r in rotated]
        # an exact 0 is mpmath's LU failing on a numerically singular matrix (:func:`_det`), not a
        # root: it fell on a grid point, the same at every precision whose LU fails there, so
        # that two precisions "agreed" on it (a thin vessel's slowest root, 1.98e-15j, was
        # confirmed at the grid point 2.19e-15j at 40 and 60 digits)
        real = [r != 0 and abs(mp.im(r)) <= mp.mpf(10) ** -6 * abs(r) for r in rotated]
        found = []
        for a, b, fa, fb, ra, rb in zip(ts[:-1], ts[1:], values[:-1], values[1:], real[:-1], real[1:]):
            if not (ra and rb):
                continue
            if fa * fb < 0:
                f = _across_bracket(stack, n, phase, a, b, max(abs(fa), abs(fb)))
                try:
                    u = mp.findroot(f, (mp.mpf(0), mp.mpf(1)), solver="anderson")
                except (ValueError, ZeroDivisionError):
                    continue
                if 0 <= u <= 1:
                    found.append(a + (b - a) * u)
        return found


def confirm_axis_root_mp(stack: Model, n: int, t: float, want: int = 8, max_digits: int = 340):
    """The root of D on the imaginary axis nearest (in log |t|) to j t, found by
    :func:`axis_roots_mp` in [t/100, 100 t] at rising precision (30, 40, 60, 100, 180, 340 digits)
    until two precisions agree to ``want`` digits.  Returns (t as float, agreeing digits) or
    (None, 0)."""
    previous, previous_dps = None, 0
    dps, step = 30, 10
    best = None
    while dps <= max_digits:
        roots = axis_roots_mp(stack, n, t / 100, t * 100, dps)
        if roots:
            with mp.workdps(dps):
                root = min(roots, key=lambda s: abs(mp.log(s / t)))
                if previous is not None:
                    agree = _agreement(root, previous, previous_dps)
                    best = (float(root), max(agree, 0))
                    if agree >= want:
                        return best
                previous, previous_dps = root, dps
        dps += step
        step *= 2
    return best if best is not None else (None, 0)
