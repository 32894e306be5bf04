"""High-precision reference: the same boundary-value determinant in mpmath.

Independent of the double-precision basis of :mod:`solver.layers`: plain J_n and Y_n of mpmath
(no series, no scaling, no Hankel switch), so cancellation and exponential growth are simply
absorbed by the working precision.  Its determinant differs from the double-precision D(omega) by
a nonzero factor away from omega = 0, so the zeros are the same.  About 100x slower than numpy:
used to polish roots whose double-precision error estimate is too large, and as the truth in
tests, the stress test and the benchmarks.
"""

from __future__ import annotations

import mpmath as mp

from . import budget, media
from .system import Stack, layer_radii, placements

DEFAULT_DIGITS = 34


def _medium(medium: media.Medium, omega, stack: Stack):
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


def _columns(n: int, layer, omega, stack: Stack, r):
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


def matrix_mp(stack: Stack, n: int, Omega) -> mp.matrix:
    """M(Omega) in mpmath at the current precision (columns scaled to unit max entry)."""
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
        scale = max(abs(M[i, j]) for i in range(N))
        if scale:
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


def det_mp(stack: Stack, n: int, Omega, digits: int = DEFAULT_DIGITS):
    """det M(Omega) at ``digits`` significant digits (an mpc)."""
    with mp.workdps(digits):
        return _det(matrix_mp(stack, n, Omega))


def polish_root_mp(stack: Stack, n: int, z: complex, digits: int | None = None,
                   on_axis: bool | None = None, want: int = 16, max_digits: int = 160):
    """Refine a root ``z`` (nondimensional) with the mpmath determinant.

    Runs at ``digits``, then at more digits (+10, +30, +60, ...) until two successive runs agree
    to ``want`` significant digits (the determinant can lose many digits to cancellation: thin
    gaps, large n).  Returns (root as complex, agreeing digits), or (None, 0) when the iteration
    does not converge.  Roots on the imaginary axis (``on_axis``, default: Re z == 0) are refined
    as real functions on the axis."""
    digits = digits or DEFAULT_DIGITS
    on_axis = (z.real == 0) if on_axis is None else on_axis
    previous = None
    agree = 0
    dps = digits
    step = 10
    while dps <= max_digits:
        # every precision starts from the double-precision root: a run started at the previous
        # root can stop at once when its determinant is still noise, and "agree" falsely
        root = _polish_once(stack, n, z, dps, on_axis)
        if root is None:            # not enough digits for the cancellation here: more
            previous, agree = None, 0
            dps += step
            step *= 2
            continue
        if previous is not None:
            with mp.workdps(dps):
                diff = abs(root - previous) / abs(root)
                agree = int(min(dps - 10, -mp.log10(diff) if diff > 0 else dps - 10))
            if agree >= want:
                break
        previous = root
        dps += step
        step *= 2
    if root is None and previous is None:
        return None, 0
    return complex(root if agree >= want or previous is None else previous), agree


def _polish_once(stack: Stack, n: int, z, dps: int, on_axis: bool):
    """Secant iteration on det M at ``dps`` digits from z (complex or mpc); None if it fails."""
    with mp.workdps(dps):
        try:
            delta = mp.mpf(10) ** -8      # second point of the secant / bracket half-width
            z = mp.mpc(z)
            if on_axis:
                # D is a constant phase times a real function on the imaginary axis: bracket the
                # root (a sign change) and refine it inside the bracket, so it cannot jump
                t = mp.im(z)
                d0 = _det(matrix_mp(stack, n, mp.mpc(0, t * (1 + mp.mpf(10) ** -3))))
                phase = mp.conj(d0) / abs(d0)

                def f(s):
                    return mp.re(phase * _det(matrix_mp(stack, n, mp.mpc(0, s))))
                width = delta
                while width < mp.mpf(10) ** -2:
                    a, b = t * (1 - width), t * (1 + width)
                    fa, fb = f(a), f(b)
                    if fa * fb <= 0:
                        s = mp.findroot(f, (a, b), solver="anderson")
                        return mp.mpc(0, s) if a <= s <= b else None
                    width *= 100
                return None

            def g(w):
                return _det(matrix_mp(stack, n, w))
            root = mp.findroot(g, (z, z * (1 + delta)), solver="secant")
            return root if abs(root - z) <= mp.mpf(10) ** -5 * abs(z) else None
        except (ValueError, ZeroDivisionError):
            return None
