"""Compiled loops (numba) for the hot paths of the assembly: numerics only, no physics of its own.

Each kernel is the loop form of a NumPy reference that stays in the code: the Bessel layer block
(:func:`solver.layers._direct_block`, which also gives the term magnitudes of the running error
bound), the entries of a power-series layer (``features @ B`` of
:class:`solver.layers._SeriesBlockPlan`; both compared in ``tests/test_kernels.py``) and the
transfer basis of a thin solid layer (the Taylor recurrence of :func:`solver.transfer._step` and
the polynomial plan of :class:`solver.transfer._PolynomialPlan`; ``tests/test_transfer.py``), a
medium's state (:func:`solver.media.state`), the equilibration of M (exact, by powers of two), a
series plan's tables at new radii (:func:`solver.layers._plan_tables`, :func:`solver.layers._powers_needed`:
a slider that moves a radius builds one at every step) and the J/Y series tables of a Bessel
layer (:func:`solver.layers._series_plan_reference`).  Two loops of the root finder too: a
circle's winding number and contour moments (:func:`solver.roots.circle_statistics`; a DFT of
its own instead of NumPy's FFT, so the moments differ in the last bits) and one Halley step of
the polish (:func:`solver.roots._halley_update`; a complex multiply or divide rounds differently
from NumPy's, so the polished roots differ at rounding level: checked by the stress test, not
bit for bit).  (A compiled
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
import math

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
                 j_p, h_p, j_s, h_s, series_limit, series, r_max, log_j, log_y, hankel_limit,
                 magnitudes, series_abs):
    """The Bessel layer block of ``layers._direct_block`` (no magnitudes) in one loop.

    Per wavenumber w (p: kp2, s: ks2, and ``kp``, ``ks`` their principal square roots): a point
    with |k2| r_out^2 <= ``series_limit`` is summed from the power series, f = sum_e y^e
    series[e] with y = k2 r_max^2 (``layers._series_plan`` of the J and Y functions, columns
    (function, derivative, radius)); the others from ``j_w`` (P, R, 2) = jve(n, k r), jve(n + 1,
    k r) and ``h_w`` (P, R, 2) = hankel1e(n, k r), hankel1e(n + 1, k r) for Im k > 0, else
    hankel1e at conj(k r), whose conjugate is hankel2e at k r (annulus only; both are read only at
    those points).
    ``log_j``, ``log_y``: the constant parts of the log-normalisation of Jt_n and Yt_n.  Returns
    vals (P, R, 4, C), logs (P, C) and, with ``magnitudes``, the sums of the magnitudes of each
    entry's terms as the reference computes them (each Bessel value one term, the series' from
    ``series_abs`` = |series|), else an empty (0, R, 4, C) array."""
    P = kp2.shape[0]
    R = r.shape[0]
    C = 2 if regular else 4
    funcs = 1 if regular else 2
    vals = np.zeros((P, R, 4, C), np.complex128)
    logs = np.zeros((P, C), np.complex128)
    mags = np.zeros((P if magnitudes else 0, R, 4, C))
    pot = np.zeros((2, 2, 3, R), np.complex128)        # (wave, function J/Y, f f' f'', radius)
    pm = np.zeros((2, 2, 3, R))                         # their magnitudes
    lgs = np.zeros((2, 2), np.complex128)
    # y^e and |y^e| of a point summed from the series, shared by its columns (the same products,
    # in the same order, as one running power per column)
    powers = np.empty(series.shape[0], np.complex128)
    abs_powers = np.empty(series.shape[0])
    for p in range(P):
        for w in range(2):
            k2 = kp2[p] if w == 0 else ks2[p]
            jv = j_p if w == 0 else j_s
            hv = h_p if w == 0 else h_s
            if abs(k2) * r_out * r_out <= series_limit:
                y = k2 * (r_max * r_max)
                power = 1.0 + 0j
                for e in range(1, series.shape[0]):
                    power = power * y
                    powers[e] = power
                    if magnitudes:
                        abs_powers[e] = abs(power)
                for fn in range(funcs):
                    for d in range(3):
                        for i in range(R):
                            col = (3 * fn + d) * R + i
                            acc = series[0, col] + 0j
                            macc = series_abs[0, col] if magnitudes else 0.0
                            for e in range(1, series.shape[0]):
                                acc += powers[e] * series[e, col]
                                if magnitudes:
                                    macc += abs_powers[e] * series_abs[e, col]
                            pot[w, fn, d, i] = acc
                            pm[w, fn, d, i] = macc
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
                if magnitudes:
                    jm, jm1 = _potential_magnitudes(n, k, rr, abs(jn), abs(jn1), abs(scale))
                    pm[w, 0, 0, i], pm[w, 0, 1, i] = jm, jm1
                    pm[w, 0, 2, i] = _second_magnitude(n, k, rr, jm, jm1)
                if regular:
                    continue
                hn, hn1 = hv[p, i, 0], hv[p, i, 1]
                gm, gm1 = 0.0, 0.0
                if not up:   # hankel2e(z) = conj(hankel1e(conj z)) (real order)
                    hn, hn1 = hn.conjugate(), hn1.conjugate()
                if hankel:
                    # H1 (Im k > 0) or H2, decaying outwards, scaled at r_in
                    e = 1j * k if up else -1j * k
                    sc = cmath.exp(e * (rr - r_in))
                    sign_log = -0.5j * np.pi if up else 0.5j * np.pi
                    g, g1, g2, lg = _potential(n, k, rr, hn, hn1, sc, e * r_in, log_y + sign_log, True, 1.0)
                    if magnitudes:
                        gm, gm1 = _potential_magnitudes(n, k, rr, abs(hn), abs(hn1), abs(sc))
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
                    if magnitudes:
                        # Y = +-j (H back - J): each of its values the sum |H back| + |J|
                        ym, ym1 = _potential_magnitudes(n, k, rr, abs(hn * back) + abs(jn),
                                                        abs(hn1 * back) + abs(jn1), abs(scale))
                        ash = abs(shift)
                        gm = ym + ash * pm[w, 0, 0, i]
                        gm1 = ym1 + ash * pm[w, 0, 1, i]
                pot[w, 1, 0, i], pot[w, 1, 1, i], pot[w, 1, 2, i] = g, g1, g2
                lgs[w, 1] = lg
                if magnitudes:
                    pm[w, 1, 0, i], pm[w, 1, 1, i] = gm, gm1
                    pm[w, 1, 2, i] = _second_magnitude(n, k, rr, gm, gm1)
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
            if magnitudes:
                am, alam = abs(m), abs(lam_kp2[p])
                for i in range(R):
                    rr = r[i]
                    c = 2 * fn
                    f, f1, f2 = pm[0, fn, 0, i], pm[0, fn, 1, i], pm[0, fn, 2, i]
                    mags[p, i, 0, c] = f1
                    mags[p, i, 1, c] = n / rr * f
                    mags[p, i, 2, c] = alam * f + am * 2 * f2
                    mags[p, i, 3, c] = am * (2 * n / (rr * rr) * f + 2 * n / rr * f1)
                    g, g1, g2 = pm[1, fn, 0, i], pm[1, fn, 1, i], pm[1, fn, 2, i]
                    mags[p, i, 0, c + 1] = n / rr * g
                    mags[p, i, 1, c + 1] = g1
                    mags[p, i, 2, c + 1] = am * (2 * n / rr * g1 + 2 * n / (rr * rr) * g)
                    mags[p, i, 3, c + 1] = am * (g1 / rr + g2 + n * n / (rr * rr) * g)
        # normalisation to the series basis
        if n >= 1:
            logs[p, 1] -= cmath.log(ks2[p])
            if not regular:
                logs[p, 3] -= cmath.log(ks2[p])
        else:
            logs[p, 0] -= cmath.log(rho_om2[p])
            logs[p, 1] -= cmath.log(ks2[p])
    return vals, logs, mags


@_compiled
def _potential_magnitudes(n, k, r, zn, zn1, scale):
    """The magnitudes of the terms of f and f' of :func:`_potential` from |Z_n|, |Z_(n+1)| and
    |scale| (``layers._cylinder``): |Z_n| |scale| and |k| (n / |k r| |Z_n| + |Z_(n+1)|) |scale|."""
    return zn * scale, abs(k) * (n / abs(k * r) * zn + zn1) * scale


@_compiled
def _second_magnitude(n, k, r, fm, fm1):
    """That of f'' = -f'/r + (n^2/r^2 - k^2) f (``layers.direct_potential``)."""
    return fm1 / r + (n * n / (r * r) + abs(k * k)) * fm


@_compiled
def series_entries(y, w, weight, source, power, top, rows, row_ptr, nz_qc, values, K4, src, sign, dst,
                   M, magnitudes, value_magnitudes, mags):
    """M[p, dst[k]] = sign[k] (features[p] @ B[rows])[src[k]] (sign +-1) for a layer
    summed from its power series (``layers._SeriesBlockPlan``: features[p, f] = w[p, weight[f]]
    y[p, source[f]]^power[f], the powers by repeated multiplication, and B[rows[f]] its row of
    the plan's table B, stored by row: the coefficients not 0 of row k are ``values[row_ptr[k]:
    row_ptr[k + 1]]`` (R radii each) at entries i K4 + nz_qc), for every point p; src, dst,
    sign: the placement of the layer's entries in M (P, N * N) (``system.Assembler``; a sign flip
    is exact, so placing after the sum gives the bits of summing placed rows).  Each entry sums
    its terms in the order of the features, as the dense product.  With
    ``magnitudes`` also mags[p, dst[k]] = ((|Re features[p]| + |Im features[p]|) @
    B_abs[rows])[src[k]], B_abs stored as ``value_magnitudes``."""
    P = y.shape[0]
    F = rows.shape[0]
    R = values.shape[1]
    K = R * K4
    # the rows used, dense (F, K): the sums below then run over contiguous entries (vectorised;
    # summing the stored coefficients alone, scattered, took twice as long)
    dense = np.zeros((F, K))
    dense_abs = np.zeros((F if magnitudes else 0, K))
    for f in range(F):
        row = rows[f]
        for z in range(row_ptr[row], row_ptr[row + 1]):
            for i in range(R):
                dense[f, i * K4 + nz_qc[z]] = values[z, i]
                if magnitudes:
                    dense_abs[f, i * K4 + nz_qc[z]] = value_magnitudes[z, i]
    pw = np.empty((2, top), np.complex128)
    re = np.empty(K)
    im = np.empty(K)
    mag = np.empty(K)
    for p in range(P):
        for s in range(2):
            pw[s, 0] = 1.0
            for e in range(1, top):
                pw[s, e] = pw[s, e - 1] * y[p, s]
        re[:] = 0.0
        im[:] = 0.0
        mag[:] = 0.0
        for f in range(F):
            c = w[p, weight[f]] * pw[source[f], power[f]]
            cr, ci = c.real, c.imag
            for k in range(K):
                re[k] += cr * dense[f, k]
                im[k] += ci * dense[f, k]
            if magnitudes:
                a = abs(cr) + abs(ci)
                for k in range(K):
                    mag[k] += a * dense_abs[f, k]
        for k in range(dst.shape[0]):
            j = src[k]
            if sign[k] < 0.0:
                M[p, dst[k]] = complex(-re[j], -im[j])
            else:
                M[p, dst[k]] = complex(re[j], im[j])
        if magnitudes:
            for k in range(dst.shape[0]):
                mags[p, dst[k]] = mag[src[k]]


@_compiled
def series_plan_tables(r, rho, ell, alpha, beta, mag_alpha, mag_beta, degree, group_of_row,
                       power_of_row, nonzero, values, magnitudes, log_values):
    """The tables of ``layers._SeriesBlockPlan`` at radii r (R,), stored by coefficient not 0:
    for each flat index (k, q, c) of ``nonzero`` (row k: group g, power e) and radius i, the value
    rho_i^(2e) r_i^t (alpha + l_i beta) with t = degree[g, q, c], l = ``ell``, rho = r / r_max;
    its magnitude, the same with (|l|, ``mag_alpha``, ``mag_beta``); and log |value| (-inf where
    0).  alpha etc. (rows, 4, C); the NumPy reference ``layers._plan_tables`` gives them dense."""
    rows, _, C = alpha.shape
    R = r.shape[0]
    G = degree.shape[0]
    E = 0
    for k in range(rows):
        E = max(E, power_of_row[k] + 1)
    r_degree = np.empty((G, R, 4, C))
    for g in range(G):
        for i in range(R):
            for q in range(4):
                for c in range(C):
                    r_degree[g, i, q, c] = r[i] ** degree[g, q, c]
    rho_power = np.empty((E, R))
    for e in range(E):
        for i in range(R):
            rho_power[e, i] = rho[i] ** float(2 * e)
    for f in range(nonzero.shape[0]):
        flat = nonzero[f]
        k = flat // (4 * C)
        q = (flat // C) % 4
        c = flat % C
        g = group_of_row[k]
        e = power_of_row[k]
        for i in range(R):
            scale = rho_power[e, i] * r_degree[g, i, q, c]
            v = scale * (alpha[k, q, c] + ell[i] * beta[k, q, c])
            values[f, i] = v
            magnitudes[f, i] = scale * (mag_alpha[k, q, c] + abs(ell[i]) * mag_beta[k, q, c])
            log_values[f, i] = math.log(abs(v)) if v != 0.0 else -math.inf


@_compiled
def series_powers_needed(log_values, nz_group, nz_power, nz_qc, K4, from_p, log_y_p, log_y_s, log_tol,
                         needed):
    """For each group g of a series plan, the number of powers y^0 .. y^(k-1) whose terms matter
    at ln |y| = ``log_y_p`` (groups ``from_p``) or ``log_y_s``: for each entry, the terms above
    exp(``log_tol``) times the entry's largest (``layers._SeriesBlockPlan._needed``; reference
    ``layers._powers_needed`` on the dense log sizes); at least 1.  ``log_values`` (nonzero, R):
    log |coefficient| of each coefficient not 0 (group ``nz_group``, power ``nz_power``, entry
    i K4 + ``nz_qc``) at each radius i."""
    nnz, R = log_values.shape
    G = needed.shape[0]
    top = np.full((G, R * K4), -math.inf)
    for z in range(nnz):
        g = nz_group[z]
        log_y = log_y_p if from_p[g] else log_y_s
        for i in range(R):
            j = i * K4 + nz_qc[z]
            t = log_values[z, i] + nz_power[z] * log_y
            if t > top[g, j]:
                top[g, j] = t
    last = np.zeros(G, np.int64)
    for z in range(nnz):
        g = nz_group[z]
        log_y = log_y_p if from_p[g] else log_y_s
        for i in range(R):
            j = i * K4 + nz_qc[z]
            if log_values[z, i] + nz_power[z] * log_y > top[g, j] + log_tol and nz_power[z] + 1 > last[g]:
                last[g] = nz_power[z] + 1
    for g in range(G):
        needed[g] = last[g] if last[g] > 0 else 1


@_compiled
def series_layout(log_values, nz_group, nz_power, nz_qc, K4, from_p, log_y_p, log_y_s, log_tol,
                  group_of_row, power_of_row, weight_of_group, source_of_group):
    """``layers._SeriesBlockPlan._layout`` in one call: the powers each group needs
    (:func:`series_powers_needed`), then the number of powers ``top`` (the largest), the rows of
    B kept (a row's power below its group's need, in order) and per kept row its weight, source
    and power."""
    G = weight_of_group.shape[0]
    needed = np.empty(G, np.int64)
    series_powers_needed(log_values, nz_group, nz_power, nz_qc, K4, from_p, log_y_p, log_y_s, log_tol,
                         needed)
    kept = 0
    for k in range(power_of_row.shape[0]):
        if power_of_row[k] < needed[group_of_row[k]]:
            kept += 1
    rows = np.empty(kept, np.int64)
    weight = np.empty(kept, np.int64)
    source = np.empty(kept, np.int64)
    power = np.empty(kept, np.int64)
    f = 0
    for k in range(power_of_row.shape[0]):
        g = group_of_row[k]
        if power_of_row[k] < needed[g]:
            rows[f] = k
            weight[f] = weight_of_group[g]
            source[f] = source_of_group[g]
            power[f] = power_of_row[k]
            f += 1
    top = 0
    for g in range(G):
        top = max(top, needed[g])
    return top, rows, weight, source, power


@_compiled
def _matmul4(a, b, out):
    for i in range(4):
        for j in range(4):
            acc = 0j
            for m in range(4):
                acc += a[i, m] * b[m, j]
            out[i, j] = acc


@_compiled
def _shift(c, a, nxt, an):
    """The recurrences' registers: (c_k, c_(k-1), c_(k-2)) <- (nxt, c_k, c_(k-1)), a alike."""
    c[2] = c[1]
    c[1] = c[0]
    c[0] = nxt
    a[2] = a[1]
    a[1] = a[0]
    a[0] = an


@_compiled
def _taylor(G, c0, a0, ts, count, max_terms, magnitudes, tot, mtot):
    """One step of ``transfer._step`` from the state c0 (4, 4) at t = 0: tot[e] = the state at
    offsets ts[e] (e < count + 1, the last the step's end, the largest), mtot = the sums of the
    magnitudes of the terms at the end, starting from the magnitudes a0 of c0 (if
    ``magnitudes``)."""
    c = np.zeros((3, 4, 4), np.complex128)
    a = np.zeros((3, 4, 4))
    nxt = np.zeros((4, 4), np.complex128)
    anx = np.zeros((4, 4))
    pw = np.ones(count + 1)
    c[0] = c0
    a[0] = a0
    for e in range(count + 1):
        tot[e] = c0
    mtot[:, :] = a0
    t_end = ts[count]
    small = 0
    for k in range(max_terms):
        for i in range(4):
            for m in range(4):
                acc = 0j
                am = 0.0
                for l in range(4):
                    g0 = G[0, i, l] - (2.0 * k if i == l else 0.0)
                    g1 = G[1, i, l] - ((k - 1.0) if i == l else 0.0)
                    g2 = G[2, i, l]
                    acc += g0 * c[0, l, m] + g1 * c[1, l, m] + g2 * c[2, l, m]
                    if magnitudes:
                        am += abs(g0) * a[0, l, m] + abs(g1) * a[1, l, m] + abs(g2) * a[2, l, m]
                nxt[i, m] = acc / (k + 1)
                anx[i, m] = am / (k + 1)
        for e in range(count + 1):
            pw[e] *= ts[e]
            for i in range(4):
                for m in range(4):
                    tot[e, i, m] += pw[e] * nxt[i, m]
        if magnitudes:
            for i in range(4):
                for m in range(4):
                    mtot[i, m] += abs(pw[count]) * anx[i, m]
        _shift(c, a, nxt, anx)
        converged = True
        for i in range(4):
            size = 0.0
            scale = 0.0
            for m in range(4):
                size = max(size, abs(nxt[i, m]))
                scale = max(scale, abs(tot[count, i, m]))
            if size * abs(t_end) ** (k + 1) > 1e-18 * scale:
                converged = False
        small = small + 1 if converged else 0
        if small >= 3:
            break


@_compiled
def transfer_columns(n, q_l, w, inv_M, inv_mu, rho_om2, basis, grid, r, at, magnitudes, max_terms):
    """The transfer basis Phi(r) (``transfer.transfer_columns_reference``) in one loop: per
    point p the state matrices P0, P1, P2 of ``transfer.state_matrices`` from q_l = lam/M,
    w = 4 mu (1 - mu/M), inv_M, inv_mu, rho_om2; Phi(grid[0]) = ``basis``, then per step
    [grid[j], grid[j+1]] the Taylor recurrence of ``transfer._step`` from the state at grid[j]
    (the state is carried, not multiplied by a step matrix: a rigid motion in ``basis`` stays
    exact at x = 0), at the radii r whose step is ``at``, to 1e-18 of each row.  With
    ``magnitudes``, the term magnitudes of Phi(grid[-1]) (wanted at r = r_in and r_out only):
    sum_j |S_m..S_(j+1)| L_j, L_j the sums of the term magnitudes of step j from |Phi(grid[j])|,
    S_j the step's own matrix.  Returns vals (P, R, 4, 4), mags (P, R, 4, 4)."""
    P = q_l.shape[0]
    R = r.shape[0]
    S = grid.shape[0] - 1
    vals = np.zeros((P, R, 4, 4), np.complex128)
    mags = np.zeros((P, R, 4, 4))
    P0 = np.zeros((4, 4), np.complex128)
    P1 = np.zeros((4, 4), np.complex128)
    P2 = np.zeros((4, 4), np.complex128)
    G = np.zeros((3, 4, 4), np.complex128)
    tot = np.zeros((R + 1, 4, 4), np.complex128)
    unit = np.zeros((1, 4, 4), np.complex128)
    mtot = np.zeros((4, 4))
    local = np.zeros((S, 4, 4))
    steps = np.zeros((S, 4, 4), np.complex128)
    phi = np.zeros((4, 4), np.complex128)
    eye = np.eye(4) + 0j
    zero = np.zeros((4, 4))
    ts = np.zeros(R + 1)
    sel = np.zeros(R + 1, np.int64)
    bwd = np.zeros((4, 4), np.complex128)
    tmp = np.zeros((4, 4), np.complex128)
    for p in range(P):
        P0[:, :] = 0
        P1[:, :] = 0
        P2[:, :] = 0
        ww = w[p]
        ql = q_l[p]
        P0[2, 0], P0[2, 1], P0[3, 0], P0[3, 1] = ww, n * ww, n * ww, n * n * ww
        P1[0, 0], P1[0, 1] = -ql, -n * ql
        P1[1, 0], P1[1, 1] = n, 1.0
        P1[2, 2], P1[2, 3] = ql - 1, -n
        P1[3, 2], P1[3, 3] = n * ql, -2.0
        P2[0, 2], P2[1, 3] = inv_M[p], inv_mu[p]
        P2[2, 0], P2[3, 1] = -rho_om2[p], -rho_om2[p]
        phi[:, :] = basis
        for j in range(S):
            r0 = grid[j]
            for i in range(4):
                for m in range(4):
                    G[0, i, m] = P0[i, m] / r0 + P1[i, m] + P2[i, m] * r0
                    G[1, i, m] = P1[i, m] + 2 * r0 * P2[i, m]
                    G[2, i, m] = r0 * P2[i, m]
            count = 0
            for i in range(R):
                if at[i] == j:
                    sel[count] = i
                    ts[count] = (r[i] - r0) / r0
                    count += 1
            ts[count] = (grid[j + 1] - r0) / r0
            _taylor(G, phi, np.abs(phi), ts, count, max_terms, magnitudes, tot, mtot)
            for e in range(count):
                vals[p, sel[e]] = tot[e]
            phi[:, :] = tot[count]
            if magnitudes:
                local[j] = mtot
                _taylor(G, eye, zero, ts[count:count + 1], 0, max_terms, False, unit, mtot)
                steps[j] = unit[0]
        if magnitudes:
            total = np.zeros((4, 4))
            bwd[:, :] = eye
            for j in range(S - 1, -1, -1):
                for i in range(4):
                    for m in range(4):
                        acc = 0.0
                        for l in range(4):
                            acc += abs(bwd[i, l]) * local[j, l, m]
                        total[i, m] += acc
                _matmul4(bwd, steps[j], tmp)
                bwd[:, :] = tmp
            for i in range(R):
                if r[i] == grid[S]:
                    mags[p, i] = total
                elif r[i] == grid[0]:
                    mags[p, i] = np.abs(basis)
    return vals, mags


@_compiled
def transfer_polynomial_step(G0, G1, G2, xE, t, c0, a0, max_terms):
    """``transfer._PolynomialPlan._series`` in one loop: the state at the end of one step,
    sum_k c_k t^k from the state c0 at its start, as a polynomial in x (J, 4, 4), and its term
    magnitudes from a0 (those of c0); G0, G1, G2, xE real (4, 4)."""
    J = c0.shape[0]
    c = np.zeros((3, J, 4, 4))
    a = np.zeros((3, J, 4, 4))
    nxt = np.zeros((J, 4, 4))
    an = np.zeros((J, 4, 4))
    c[0] = c0
    a[0] = a0
    total = c[0].copy()
    mags = a[0].copy()
    power = 1.0
    small = 0
    # the highest degree j with a nonzero coefficient or magnitude in the registers: degree j of
    # c_(k+1) comes from degrees j and j - 1 of c_k.. c_(k-2), so higher degrees stay exactly 0
    # (A_j starts at k ~ 2j) and are not computed
    active = -1
    for j in range(J):
        for i in range(4):
            for m in range(4):
                if c0[j, i, m] != 0.0 or a0[j, i, m] != 0.0:
                    active = j
    g0 = np.empty((4, 4))
    g1 = np.empty((4, 4))
    abs_g0 = np.empty((4, 4))
    abs_g1 = np.empty((4, 4))
    abs_g2 = np.abs(G2)
    acc = np.empty(4)
    am = np.empty(4)
    for k in range(max_terms):
        # (bound never decreases: the degrees above it are still the zeros they started as, in
        # the registers, the sums and the magnitudes alike, and are skipped)
        bound = min(J - 1, active + 1)
        for i in range(4):
            for l in range(4):
                g0[i, l] = G0[i, l] - (2.0 * k if i == l else 0.0)
                g1[i, l] = G1[i, l] - ((k - 1.0) if i == l else 0.0)
                abs_g0[i, l] = abs(g0[i, l])
                abs_g1[i, l] = abs(g1[i, l])
        # each entry (j, i, m) sums its terms over l in the same order as the plain loop did
        for j in range(bound + 1):
            for i in range(4):
                acc[:] = 0.0
                am[:] = 0.0
                for l in range(4):
                    a0, a1, a2 = g0[i, l], g1[i, l], G2[i, l]
                    b0, b1, b2 = abs_g0[i, l], abs_g1[i, l], abs_g2[i, l]
                    for m in range(4):
                        acc[m] += a0 * c[0, j, l, m] + a1 * c[1, j, l, m] + a2 * c[2, j, l, m]
                        am[m] += b0 * a[0, j, l, m] + b1 * a[1, j, l, m] + b2 * a[2, j, l, m]
                    if j > 0:
                        e = xE[i, l]
                        if e != 0.0:
                            ae = abs(e)
                            for m in range(4):
                                acc[m] += e * (c[0, j - 1, l, m] + 2 * c[1, j - 1, l, m] + c[2, j - 1, l, m])
                                am[m] += ae * (a[0, j - 1, l, m] + 2 * a[1, j - 1, l, m] + a[2, j - 1, l, m])
                for m in range(4):
                    nxt[j, i, m] = acc[m] / (k + 1)
                    an[j, i, m] = am[m] / (k + 1)
        for i in range(4):
            for m in range(4):
                if nxt[bound, i, m] != 0.0 or an[bound, i, m] != 0.0:
                    active = bound
        power *= t
        converged = True
        for j in range(bound + 1):
            for i in range(4):
                size = 0.0
                scale = 0.0
                for m in range(4):
                    total[j, i, m] += power * nxt[j, i, m]
                    mags[j, i, m] += power * an[j, i, m]
                    size = max(size, abs(nxt[j, i, m]) * power)
                    scale = max(scale, abs(total[j, i, m]))
                if size > 1e-18 * scale:
                    converged = False
            # _shift on the degrees up to the bound, inline (on array views it costs ~15 % more)
            for i in range(4):
                for m in range(4):
                    c[2, j, i, m] = c[1, j, i, m]
                    c[1, j, i, m] = c[0, j, i, m]
                    c[0, j, i, m] = nxt[j, i, m]
                    a[2, j, i, m] = a[1, j, i, m]
                    a[1, j, i, m] = a[0, j, i, m]
                    a[0, j, i, m] = an[j, i, m]
        small = small + 1 if converged else 0
        if small >= 3:
            break
    return total, mags


@_compiled
def transfer_polynomial_block(x, flat, flat_abs, top, basis, magnitudes):
    """``transfer._PolynomialPlan.block`` in one loop: vals (P, 2, 4, 4) = [basis, sum_j x^j A_j] at
    r_in and r_out (``flat``: A as (J, 16), ``top[j]`` = max |A_j|), the term magnitudes alike
    (if ``magnitudes``), and per point whether the degree-(J-1) term exceeds 1e-18 of the sum.
    The sum stops at the first degree j >= 2 whose term is below 1e-20 of the sum so far (the
    terms fall like (k h)^(2j)/(2j)! past |k h|)."""
    P = x.shape[0]
    J = flat.shape[0]
    vals = np.zeros((P, 2, 4, 4), np.complex128)
    mags = np.zeros((P, 2, 4, 4))
    beyond = np.zeros(P, np.bool_)
    acc = np.zeros(16, np.complex128)
    am = np.zeros(16)
    for p in range(P):
        acc[:] = 0
        am[:] = 0
        power = 1.0 + 0j
        big = 0.0
        last = True
        for j in range(J):
            a = abs(power)
            for e in range(16):
                acc[e] += power * flat[j, e]
                am[e] += a * flat_abs[j, e]
                big = max(big, am[e])
            if j >= 2 and a * top[j] <= 1e-20 * big:
                last = False
                break
            if j < J - 1:
                power = power * x[p]
        beyond[p] = last and abs(power) * top[J - 1] > 1e-18 * big
        for i in range(4):
            for m in range(4):
                vals[p, 0, i, m] = basis[i, m]
                vals[p, 1, i, m] = acc[4 * i + m]
            if magnitudes:
                for m in range(4):
                    mags[p, 0, i, m] = abs(basis[i, m])
                    mags[p, 1, i, m] = am[4 * i + m]
    return vals, mags, beyond


@_compiled
def medium_state(omega, solid, rho_c, mu_c, inv_M_c, lam_over_M_c, eta_c, rc2_c, compressible, ks_c, out):
    """The loop form of :func:`solver.media.state` at the angular frequencies ``omega`` (P,):
    into ``out`` (9, P) the fields of :class:`solver.media.MediumState` in order (kp2, ks2, mu,
    lam_kp2, q, lam_q, inv_M, lam_over_M, rho_om2), from the constants of
    :func:`solver.media.state_constants`."""
    for p in range(omega.shape[0]):
        w = omega[p]
        rho_om2 = rho_c * (w * w)
        if solid:
            mu = complex(mu_c, 0.0)
            inv_M = complex(inv_M_c, 0.0)
            lam_over_M = complex(lam_over_M_c, 0.0)
            ks2 = rho_om2 / mu_c
        else:
            mu = 1j * w * eta_c
            if compressible:
                M = rc2_c + (4.0 / 3.0) * mu
                inv_M = 1.0 / M
                lam_over_M = (rc2_c - (2.0 / 3.0) * mu) / M
            else:
                inv_M = 0j
                lam_over_M = 1.0 + 0j
            ks2 = -1j * w * ks_c
        out[0, p] = rho_om2 * inv_M
        out[1, p] = ks2
        out[2, p] = mu
        out[3, p] = rho_om2 * lam_over_M
        out[4, p] = mu * inv_M
        out[5, p] = mu * lam_over_M
        out[6, p] = inv_M
        out[7, p] = lam_over_M
        out[8, p] = rho_om2


@_compiled
def _power_of_two(m):
    """The exponent e of m = f 2^e, 1/2 <= f < 1 (0 for m = 0 or not finite)."""
    if m == 0.0 or not math.isfinite(m):
        return 0
    return math.frexp(m)[1]


@_compiled
def _scaled(z, e):
    """z / 2^e, exact (component by component where 2^-e alone would over- or underflow)."""
    if -1000 < e < 1000:
        return z * math.ldexp(1.0, -e)
    return complex(math.ldexp(z.real, -e), math.ldexp(z.imag, -e))


@_compiled
def equilibrate(M, N, unscaled, cs, rs):
    """Scale every N x N matrix of M (P, N N, row-major) in place by powers of two, so exactly:
    each column but the ``unscaled`` ones, then each row, by the 2^e just above its largest entry
    in max(|Re|, |Im|) (its entries end in (-1, 1), the largest at least 1/2).  The scales go to
    ``cs`` and ``rs`` (P, N); returns the log of their product per matrix (P,), the exponents
    summed as integers.  A line with a NaN or infinite entry keeps the scale 1.  (The sweeps run
    over contiguous rows, each column's factor 2^-e computed once.)"""
    P = M.shape[0]
    logs = np.zeros(P)
    top = np.empty(N)
    nan = np.empty(N, np.bool_)
    col = np.empty(N, np.int64)
    factor = np.empty(N)
    for p in range(P):
        total = 0
        top[:] = 0.0
        nan[:] = False
        for i in range(N):            # the columns' largest entries, row by row
            for j in range(N):
                z = M[p, i * N + j]
                a = max(abs(z.real), abs(z.imag))
                if a != a:
                    nan[j] = True
                elif a > top[j]:
                    top[j] = a
        for j in range(N):
            e = 0 if unscaled[j] or nan[j] else _power_of_two(top[j])
            cs[p, j] = math.ldexp(1.0, e)
            col[j] = e
            factor[j] = math.ldexp(1.0, -e)     # used for -1000 < e < 1000 (_scaled)
            total += e
        for i in range(N):            # divide the columns, then scale row i by its largest
            m = 0.0
            bad = False
            for j in range(N):
                z = M[p, i * N + j]
                e = col[j]
                if e != 0:
                    z = z * factor[j] if -1000 < e < 1000 else _scaled(z, e)
                    M[p, i * N + j] = z
                a = max(abs(z.real), abs(z.imag))
                if a != a:
                    bad = True
                elif a > m:
                    m = a
            e = 0 if bad else _power_of_two(m)
            rs[p, i] = math.ldexp(1.0, e)
            if e != 0:
                total += e
                if -1000 < e < 1000:
                    f = math.ldexp(1.0, -e)
                    for j in range(N):
                        M[p, i * N + j] = M[p, i * N + j] * f
                else:
                    for j in range(N):
                        M[p, i * N + j] = _scaled(M[p, i * N + j], e)
        logs[p] = total * math.log(2.0)
    return logs


@_compiled
def series_inputs(fields, r_max2, codes, y, w):
    """The inputs of :func:`series_entries` from a medium's state ``fields`` (9, P, the rows of
    :func:`medium_state`): y (P, 2) = (kp2, ks2) r_max^2 and the weights w (P, W), each the
    product of the fields ``codes`` (W, 2) names (-1: 1), as ``layers._SeriesBlockPlan.terms``;
    returns max |y| of each source (2,)."""
    P = fields.shape[1]
    peak = np.zeros(2)
    for p in range(P):
        for src in range(2):
            v = fields[src, p] * r_max2
            y[p, src] = v
            a = abs(v)
            if a > peak[src]:
                peak[src] = a
        for j in range(codes.shape[0]):
            a, b = codes[j, 0], codes[j, 1]
            v = 1.0 + 0j if a < 0 else fields[a, p]
            if b >= 0:
                v = v * fields[b, p]
            w[p, j] = v
    return peak


@_compiled
def series_layer_inputs(omega, solid, rho_c, mu_c, inv_M_c, lam_over_M_c, eta_c, rc2_c, compressible, ks_c,
                        fields, r_max2, codes, y, w, log_min, log_step):
    """:func:`medium_state` into ``fields``, then :func:`series_inputs`, in one call (each call of a
    compiled function costs a few microseconds whatever it does: a slider's batch has ~10 of
    them per layer), and the grid indices of ln max|y| of ``layers._SeriesBlockPlan.layout``:
    returns (max |y_p|, max |y_s|, index p, index s)."""
    medium_state(omega, solid, rho_c, mu_c, inv_M_c, lam_over_M_c, eta_c, rc2_c, compressible, ks_c, fields)
    peak = series_inputs(fields, r_max2, codes, y, w)
    return peak[0], peak[1], _grid_index(peak[0], log_min, log_step), _grid_index(peak[1], log_min, log_step)


@_compiled
def _grid_index(y_max, log_min, log_step):
    """The grid index of ln y_max (``layers._SeriesBlockPlan.layout``): (ln y_max - log_min) /
    log_step rounded up, at least 0 (0 for y_max <= 0)."""
    if y_max <= 0.0:
        return 0
    return max(int(math.ceil((math.log(y_max) - log_min) / log_step)), 0)


@_compiled
def _dft(x):
    """The discrete Fourier transform sum_j x_j exp(-2 pi j i k / N) (NumPy's sign): radix-2
    (iterative Cooley-Tukey) for N a power of two, else the direct sum."""
    N = x.shape[0]
    if N & (N - 1):
        out = np.empty(N, np.complex128)
        for k in range(N):
            acc = 0j
            for j in range(N):
                acc += x[j] * cmath.exp(complex(0.0, -2 * math.pi * ((j * k) % N) / N))
            out[k] = acc
        return out
    out = x.copy()
    j = 0
    for i in range(1, N):     # bit-reversed order
        bit = N >> 1
        while j & bit:
            j ^= bit
            bit >>= 1
        j |= bit
        if i < j:
            out[i], out[j] = out[j], out[i]
    size = 2
    while size <= N:
        half = size // 2
        for m in range(half):
            w = cmath.exp(complex(0.0, -2 * math.pi * m / size))
            for start in range(0, N, size):
                a = out[start + m]
                b = out[start + m + half] * w
                out[start + m] = a + b
                out[start + m + half] = a - b
        size *= 2
    return out


@_compiled
def circle_statistics(logd, radius, max_moment, moments):
    """The first pass of ``roots.sample_circle`` on log D at N equally spaced points of |z| =
    ``radius`` (its NumPy reference): phase steps wrapped to [-pi, pi), and where they are all
    below pi/4 (status 1; 0: a step too large, -1: a value not finite) the winding number, the
    Fourier coefficients c_k of log D - j winding theta (:func:`_dft`) and from them
    the moments s_p = -p radius^p c_(-p) (into ``moments``, s_0 = winding).  Returns (status,
    winding, winding as a float, tail = max |c_k| for |k - N/2| < N/8, head = max |c_k| k >= 1,
    min Re log D)."""
    N = logd.shape[0]
    steps = np.empty(N)
    min_re = math.inf
    for j in range(N):
        v = logd[j]
        if not (math.isfinite(v.real) and math.isfinite(v.imag)):
            return -1, 0, 0.0, 0.0, 0.0, -math.inf
        if v.real < min_re:
            min_re = v.real
    biggest = 0.0
    total = 0.0
    for j in range(N):
        d = logd[(j + 1) % N].imag - logd[j].imag
        s = (d + math.pi) % (2 * math.pi) - math.pi
        steps[j] = s
        total += s
        if abs(s) > biggest:
            biggest = abs(s)
    winding_f = total / (2 * math.pi)
    winding = int(round(winding_f))
    if not biggest < math.pi / 4:
        return 0, winding, winding_f, 0.0, 0.0, min_re
    # the continuous log D minus j winding theta: periodic on the circle
    periodic = np.empty(N, np.complex128)
    phase = logd[0].imag
    for j in range(N):
        theta = 2 * math.pi * j / N
        periodic[j] = complex(logd[j].real, phase - winding * theta)
        phase += steps[j]
    coeffs = _dft(periodic)
    for k in range(N):
        coeffs[k] /= N
    lo, hi = N // 2 - N // 8, N // 2 + N // 8
    tail = 0.0
    for k in range(lo, hi):
        tail = max(tail, abs(coeffs[k]))
    head = 0.0
    for k in range(1, N):
        head = max(head, abs(coeffs[k]))
    moments[0] = winding
    for p in range(1, max_moment + 1):
        moments[p] = -p * radius**p * coeffs[(-p) % N]
    return 1, winding, winding_f, tail, head, min_re


@_compiled
def halley_update(z, last, done, idx, L, size, h, tol, accept, halley_done):
    """One step of ``roots.polish`` (its NumPy reference, ``roots._halley_update``) for the roots
    z[idx] not yet done, from log D at z, z + h, z - h (``L``, 3k values) with |z| = ``size``:
    Halley's step, or Newton's where the Halley correction is large; damped to half |z|; 0 where z
    is an exact zero or the step is not finite.  Updates z, last (relative step, 0 once small
    enough, inf where bad) and done in place."""
    k = idx.shape[0]
    for i in range(k):
        ref = L[k + i].real
        d0 = cmath.exp(L[i] - ref)
        dp = cmath.exp(L[k + i] - ref)
        dm = cmath.exp(L[2 * k + i] - ref)
        d1 = (dp - dm) / (2 * h[i])
        d2 = (dp - 2 * d0 + dm) / (h[i] * h[i])
        halley = False
        if d1 == 0:                   # NumPy's inf or nan: a bad step (below)
            step = complex(math.nan, math.nan)
        else:
            newton = d0 / d1
            correction = newton * d2 / (2 * d1)
            halley = abs(correction) < 0.5
            step = newton / (1 - correction) if halley else newton
        if L[i].real == -math.inf:    # landed on an exact zero
            step = 0j
        bad = not (math.isfinite(step.real) and math.isfinite(step.imag))
        if bad:
            step = 0j
        step_size = abs(step)
        if step_size > 0.5 * size[i]:   # damp a wild step
            step = step * (0.5 * size[i] / step_size)
            step_size = abs(step)
        rel = step_size / size[i] if size[i] > 0 else (math.inf if step_size > 0 else math.nan)
        j = idx[i]
        stalled = rel >= 0.5 * last[j]   # no longer contracting: round-off level
        kept = stalled and rel < accept
        if not kept:
            z[j] = z[j] - step
        small = rel < halley_done if halley else rel < 1e-8
        if bad:
            last[j] = math.inf
        elif small:
            last[j] = 0.0
        else:
            last[j] = rel
        if rel <= tol or (small and not stalled) or bad or kept:
            done[j] = True


@_compiled
def series_monomial_plan(c, e, p, with_log, func, rho, log_rho, scale, A):
    """The table A of ``layers._series_plan`` (its NumPy reference ``layers._series_plan_reference``):
    for each term m of the series (coefficient c, power e of y, power p of rho, with_log: times
    log(r / 2 r_c) = ``log_rho``) of function ``func[m]``, at each radius rho_i, its value and
    first two rho-derivatives t_d added to A[e_m, (3 func_m + d) R + i] times ``scale[func_m, d]``,
    in the order of the terms (as ``np.add.at``)."""
    R = rho.shape[0]
    for m in range(c.shape[0]):
        pm = p[m]
        j = func[m]
        row = e[m]
        for i in range(R):
            r = rho[i]
            t0 = r**pm
            t1 = pm * r ** (pm - 1)
            t2 = pm * (pm - 1) * r ** (pm - 2)
            if with_log[m]:
                ell = log_rho[i]
                t0, t1, t2 = t0 * ell, t1 * ell + r ** (pm - 1), t2 * ell + (2 * pm - 1) * r ** (pm - 2)
            A[row, 3 * j * R + i] += c[m] * t0 * scale[j, 0]
            A[row, (3 * j + 1) * R + i] += c[m] * t1 * scale[j, 1]
            A[row, (3 * j + 2) * R + i] += c[m] * t2 * scale[j, 2]
