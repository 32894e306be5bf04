"""Compiled loops (numba) for the hot paths of the assembly: numerics only, no physics of its own.

Each kernel is the loop form of a NumPy reference that stays in the code: the Bessel layer block
(:func:`solver.layers._direct_block`, which also gives the term magnitudes of the running error
bound) and the entries of a power-series layer (``features @ B`` of
:class:`solver.layers._SeriesBlockPlan`); ``tests/test_kernels.py`` compares them.  (A compiled
LU of log D was tried and removed: on stress sample 969 of seed 905 its rounding moved a root by
7e-14, 35x LAPACK's, smoothly, so that the noise measurement of the error estimate missed it.)  Why
compiled: NumPy spends ~4 us per array operation whatever the size, and at the few dozen points
of a contour's batch the Bessel block alone was ~150 operations (0.5-0.8 ms a call) for a few
microseconds of arithmetic.

Compiled on first use (~5 s for all of them) and cached on disk (beside this file, else in the
user's cache): later processes load the machine code in ~0.1 s (numba's import: ~0.4 s).
"""

from __future__ import annotations

import cmath

import numpy as np
from numba import njit


def _compiled(fn):
    """njit with the machine code cached on disk (beside this file, else in the user's cache or
    NUMBA_CACHE_DIR); compiled in every process where no cache directory is writable."""
    try:
        return njit(cache=True, nogil=True)(fn)
    except RuntimeError:   # numba: "cannot cache function ...: no locator available"
        return njit(nogil=True)(fn)


@_compiled
def _potential(n, k, r, zn, zn1, scale, r_ref_log, log_norm, with_log_k, sign_log_k):
    """f, f', f'' (times exp(-logscale)) of a cylinder function Z_n(k r) at one radius from
    Z_n(k r) and Z_(n+1)(k r) (exponentially scaled by ``scale``), and the log-scale
    r_ref_log + log_norm + sign_log_k n log k (``layers.direct_potential``)."""
    z = k * r
    f = zn * scale
    f1 = k * (n / z * zn - zn1) * scale
    f2 = -f1 / r + (n * n / (r * r) - k * k) * f
    lg = r_ref_log + log_norm
    if with_log_k:
        lg = lg + sign_log_k * n * cmath.log(k)
    return f, f1, f2, lg


@_compiled
def direct_block(n, r, r_c, r_in, r_out, regular, kp2, ks2, kp, ks, mu, lam_kp2, rho_om2,
                 j_p, h_p, j_s, h_s, series_limit, series, r_max, log_j, log_y, hankel_limit):
    """The Bessel layer block of ``layers._direct_block`` (no magnitudes) in one loop.

    Per wavenumber w (p: kp2, s: ks2, and ``kp``, ``ks`` their principal square roots): a point
    with |k2| r_out^2 <= ``series_limit`` is summed from the power series, f = sum_e y^e
    series[e] with y = k2 r_max^2 (``layers._series_plan`` of the J and Y functions, columns
    (function, derivative, radius)); the others from ``j_w`` (P, R, 2) = jve(n, k r), jve(n + 1,
    k r) and ``h_w`` (P, R, 2) = hankel1e(n, k r), hankel1e(n + 1, k r) for Im k > 0, else
    hankel1e at conj(k r), whose conjugate is hankel2e at k r (annulus only; both are read only at
    those points).
    ``log_j``, ``log_y``: the constant parts of the log-normalisation of Jt_n and Yt_n.  Returns
    vals (P, R, 4, C) and logs (P, C)."""
    P = kp2.shape[0]
    R = r.shape[0]
    C = 2 if regular else 4
    funcs = 1 if regular else 2
    vals = np.zeros((P, R, 4, C), np.complex128)
    logs = np.zeros((P, C), np.complex128)
    pot = np.zeros((2, 2, 3, R), np.complex128)        # (wave, function J/Y, f f' f'', radius)
    lgs = np.zeros((2, 2), np.complex128)
    for p in range(P):
        for w in range(2):
            k2 = kp2[p] if w == 0 else ks2[p]
            jv = j_p if w == 0 else j_s
            hv = h_p if w == 0 else h_s
            if abs(k2) * r_out * r_out <= series_limit:
                y = k2 * (r_max * r_max)
                for fn in range(funcs):
                    for d in range(3):
                        for i in range(R):
                            col = (3 * fn + d) * R + i
                            acc = series[0, col] + 0j
                            power = 1.0 + 0j
                            for e in range(1, series.shape[0]):
                                power = power * y
                                acc += power * series[e, col]
                            pot[w, fn, d, i] = acc
                    lgs[w, fn] = 0.0
                continue
            k = kp[p] if w == 0 else ks[p]
            expo = abs(k.imag)
            hankel = expo * r_out > hankel_limit
            up = k.imag > 0
            for i in range(R):
                rr = r[i]
                z = k * rr
                scale = cmath.exp(expo * (rr - r_out) + 0j)
                jn, jn1 = jv[p, i, 0], jv[p, i, 1]
                f, f1, f2, lg = _potential(n, k, rr, jn, jn1, scale, expo * r_out + 0j, log_j, True, -1.0)
                pot[w, 0, 0, i], pot[w, 0, 1, i], pot[w, 0, 2, i] = f, f1, f2
                lgs[w, 0] = lg
                if regular:
                    continue
                hn, hn1 = hv[p, i, 0], hv[p, i, 1]
                if not up:   # hankel2e(z) = conj(hankel1e(conj z)) (real order)
                    hn, hn1 = hn.conjugate(), hn1.conjugate()
                if hankel:
                    # H1 (Im k > 0) or H2, decaying outwards, scaled at r_in
                    e = 1j * k if up else -1j * k
                    sc = cmath.exp(e * (rr - r_in))
                    sign_log = -0.5j * np.pi if up else 0.5j * np.pi
                    g, g1, g2, lg = _potential(n, k, rr, hn, hn1, sc, e * r_in, log_y + sign_log, True, 1.0)
                else:
                    # Y from the Hankel function that does not grow and J, scaled as J
                    if up:
                        back = cmath.exp(1j * z.real - 2 * z.imag)
                        ph = -1j
                    else:
                        back = cmath.exp(-1j * z.real + 2 * z.imag)
                        ph = 1j
                    yn = ph * (hn * back - jn)
                    yn1 = ph * (hn1 * back - jn1)
                    yv, yd, _, lg = _potential(n, k, rr, yn, yn1, scale, expo * r_out + 0j, log_y,
                                               n > 0, 1.0)
                    shift = (2 / np.pi) * cmath.log(k * r_c)
                    g = yv - shift * f
                    g1 = yd - shift * f1
                    g2 = -g1 / rr + (n * n / (rr * rr) - k * k) * g
                pot[w, 1, 0, i], pot[w, 1, 1, i], pot[w, 1, 2, i] = g, g1, g2
                lgs[w, 1] = lg
        m = mu[p]
        for fn in range(funcs):
            for i in range(R):
                rr = r[i]
                f, f1, f2 = pot[0, fn, 0, i], pot[0, fn, 1, i], pot[0, fn, 2, i]
                c = 2 * fn
                vals[p, i, 0, c] = f1
                vals[p, i, 1, c] = -n * f / rr
                vals[p, i, 2, c] = -lam_kp2[p] * f + 2 * m * f2
                vals[p, i, 3, c] = 2 * m * n * (f / (rr * rr) - f1 / rr)
                g, g1, g2 = pot[1, fn, 0, i], pot[1, fn, 1, i], pot[1, fn, 2, i]
                vals[p, i, 0, c + 1] = n * g / rr
                vals[p, i, 1, c + 1] = -g1
                vals[p, i, 2, c + 1] = 2 * m * n * (g1 / rr - g / (rr * rr))
                vals[p, i, 3, c + 1] = m * (g1 / rr - g2 - n * n * g / (rr * rr))
            logs[p, 2 * fn] = lgs[0, fn]
            logs[p, 2 * fn + 1] = lgs[1, fn]
        # normalisation to the series basis
        if n >= 1:
            logs[p, 1] -= cmath.log(ks2[p])
            if not regular:
                logs[p, 3] -= cmath.log(ks2[p])
        else:
            logs[p, 0] -= cmath.log(rho_om2[p])
            logs[p, 1] -= cmath.log(ks2[p])
    return vals, logs


@_compiled
def series_entries(y, w, weight, source, power, top, B, dst, M):
    """M[p, dst] = features[p] @ B for a layer summed from its power series
    (``layers._SeriesBlockPlan``: features[p, f] = w[p, weight[f]] y[p, source[f]]^power[f],
    the powers by repeated multiplication), for every point p.  B (F, E) real; M (P, N * N)."""
    P = y.shape[0]
    F, E = B.shape
    pw = np.empty((2, top), np.complex128)
    re = np.empty(E)
    im = np.empty(E)
    for p in range(P):
        for s in range(2):
            pw[s, 0] = 1.0
            for e in range(1, top):
                pw[s, e] = pw[s, e - 1] * y[p, s]
        re[:] = 0.0
        im[:] = 0.0
        for f in range(F):
            c = w[p, weight[f]] * pw[source[f], power[f]]
            for e in range(E):
                re[e] += c.real * B[f, e]
                im[e] += c.imag * B[f, e]
        for e in range(E):
            M[p, dst[e]] = complex(re[e], im[e])
