"""The radial basis of one homogeneous layer: (u_r, u_theta, sigma_rr, sigma_rtheta) columns.

Potentials (paper Eqs. 9, 15): u = grad phi + curl(psi e_z) with phi = f(r) cos(n theta),
psi = g(r) sin(n theta), f and g cylinder functions of kp r and ks r.  Then u_r = U cos(n theta),
u_theta = V sin(n theta), sigma_rr = S cos(n theta), sigma_rtheta = T sin(n theta), with

    phi:  U = f',  V = -n f/r,  S = lam lap f + 2 mu f'',  T = 2 mu n (f/r^2 - f'/r)
    psi:  U = n g/r,  V = -g',  S = 2 mu n (g'/r - g/r^2),  T = mu (g'/r - g'' - n^2 g/r^2)

and lam lap f = -lam kp^2 f.  The basis functions are normalised to be entire in k^2:

    Jt_n(k; r) = J_n(k r) 2^n n! / k^n              = r^n (1 + O(k^2 r^2)),
    Yt_n(k; r) = -pi k^n/(2^n (n-1)!) [Y_n(k r) - (2/pi) ln(k r_c) J_n(k r)]
                                                    = r^-n (1 + O(k^2 r^2))     (n >= 1),
    Yt_0(k; r) = (pi/2) [Y_0(k r) - (2/pi) ln(k r_c) J_0(k r)] = ln(r/(2 r_c)) + O(k^2 r^2).

At low frequency the phi and psi columns of the same kind coincide to leading order (both are
the potential flow grad(r^n cos n theta)); the layer basis therefore uses the differences

    D_J = (psi[Jt(ks)] - phi[Jt(kp)]) / ks^2,   D_Y = (psi[Yt(ks)] + phi[Yt(kp)]) / ks^2,

summed term by term from the power series with the cancelling leading terms removed, which
tend to the Stokes / elastostatic solutions as omega -> 0.  For n = 0 the regular columns are
phi[Jt_0(kp)]/(rho omega^2) and psi[Jt_0(ks)]/ks^2 instead.  The determinant built from this
basis is an analytic, single-valued function of omega (no branch cut, finite at omega = 0).

Three equivalent evaluations, chosen per layer and frequency, with the exact factors between
them carried in a complex log-scale per column:

* series: |ks r_out|^2 <= 4(n+1): all four columns from the power series (no cancellation);
* direct: SciPy's exponentially scaled Bessel functions, columns phi[Jt(kp)], psi[Jt(ks)],
  phi[Yt(kp)], psi[Yt(ks)]; det_series = det_direct / ks^4 (n >= 1).  Evaluated in one compiled
  loop (:func:`solver.kernels.direct_block`); :func:`_direct_block`, in NumPy, is its reference
  and gives the term magnitudes of the error bound;
* hankel: for a wavenumber with |Im k| r_out > 1 in an annulus, (Jt, Yt) -> (Jt, H) with H
  the Hankel function decaying outwards and det(Jt, Yt) = gamma (-+j) det(Jt, H), so the
  decaying solution is kept (Jt and H stay independent at small and at large |k r|).
"""

from __future__ import annotations

import math
from functools import lru_cache

import mpmath as mp
import numpy as np
from scipy import special

from .media import MediumState, sub_state

_KERNELS = None


def compiled():
    """:mod:`solver.kernels`, imported on first use: numba and the machine code cost ~80 MB in
    each process, which a process that never assembles M (the explorer's server, whose workers
    compute) need not pay."""
    global _KERNELS
    if _KERNELS is None:
        from . import kernels

        _KERNELS = kernels
    return _KERNELS


SERIES_TERMS = 30
HANKEL_LIMIT = 1.0  # |Im k| r_out above which an annulus uses a Hankel function


def series_limit(n: int, wide: bool = False) -> float:
    """|k r|^2 below which a layer is summed from the power series: 4 (n + 1), where the series
    keeps the accuracy of the Bessel functions (the error estimate is calibrated on it).

    ``wide``: 8 (n + 1), for an evaluation that needs ~1e-10 relative only, a warm circle's count
    and moments (:func:`solver.system.log_det`).  On 1,564 circles of the stress sampler within
    0.7 of the singular radius (radii 0.7 |z_1| to 3 |z_last|), log D with the wide series agreed
    with the standard evaluation to 9.5e-12 (median 0) and every winding number was the same;
    with 12 (n + 1), to 8.8e-10.  The series then replaces ~8 Bessel calls a point on the circle
    of a root at |k r|^2 near the standard limit (outer fluid, n = 5: 0.5 of the warm root's
    time)."""
    return (8.0 if wide else 4.0) * (n + 1)


# ---------------------------------------------------------------------------------------------
# power series of Jt_n and Yt_n: f, f', f'' at radii r for squared wavenumbers x = k^2
# ---------------------------------------------------------------------------------------------

def _monomial_tables(powers: np.ndarray, r: np.ndarray, log_r: np.ndarray | None):
    """r^p (times log_r if given) and its first two r-derivatives; shapes (M, R)."""
    p = powers[:, None]
    rr = r[None, :]
    t0 = rr**p
    t1 = p * rr ** (p - 1)
    t2 = p * (p - 1) * rr ** (p - 2)
    if log_r is not None:
        L = log_r[None, :]
        t0, t1, t2 = t0 * L, t1 * L + rr ** (p - 1), t2 * L + (2 * p - 1) * rr ** (p - 2)
    return t0, t1, t2


@lru_cache(maxsize=512)
def _series_coefficients(n: int, kind: str, rest: bool):
    """The terms of the series of Jt_n or Yt_n (``rest``: the leading term removed and divided
    by x): f(r) = sum_m c_m x^e_m [r^p_m (log(r / 2 r_c))^l_m]; returns (c, e, p, l) arrays.

    The coefficients are summed at 40 digits and rounded once (a double-precision recurrence
    carried up to ~2 m rounding errors into the m-th, a smooth error of the matrix entries that
    no noise measurement sees)."""
    terms = SERIES_TERMS
    shift = 1 if rest else 0
    with mp.workdps(40):
        quarter = mp.mpf(1) / 4
        if kind == "J":
            c = [mp.mpf(1)]
            for i in range(1, terms):
                c.append(-c[-1] * quarter / (i * (n + i)))
            m = np.arange(shift, terms)
            return (np.array([float(v) for v in c[shift:]]), m - shift, (n + 2 * m).astype(float),
                    np.zeros(m.size, bool))
        mm = np.arange(terms)
        b = [mp.mpf(1) if n == 0 else -2 / (mp.factorial(n - 1) * mp.factorial(n) * mp.mpf(4) ** n)]
        for i in range(1, terms):
            b.append(-b[-1] * quarter / (i * (n + i)))
        # digamma(k + 1) = H_k - gamma (harmonic numbers, summed here)
        harmonic = [mp.mpf(0)]
        for k in range(1, n + terms):
            harmonic.append(harmonic[-1] + mp.mpf(1) / k)
        psi = [h - mp.euler for h in harmonic]
        if n:
            d = [-b[i] * (psi[i] + psi[n + i]) / 2 for i in range(terms)]
        else:
            d = [-b[i] * psi[i] for i in range(terms)]
        b_d, d_d = np.array([float(v) for v in b]), np.array([float(v) for v in d])
        powers = (2 * mm + n).astype(float)
        coef, expo, pw, logs = [b_d, d_d], [mm + n - shift, mm + n - shift], [powers, powers], \
            [np.ones(terms, bool), np.zeros(terms, bool)]
        if n >= 1:
            c = [mp.mpf(1)]
            for i in range(1, n):
                c.append(c[-1] * quarter / (i * (n - i)))
            m1 = np.arange(shift, n)
            if len(m1):
                coef.append(np.array([float(v) for v in c[shift:]]))
                expo.append(m1 - shift)
                pw.append((2 * m1 - n).astype(float))
                logs.append(np.zeros(m1.size, bool))
    return (np.concatenate(coef), np.concatenate(expo).astype(int), np.concatenate(pw),
            np.concatenate(logs))


def _series_table(n: int, kind: str, rest: bool, radii: tuple[float, ...], r_c: float):
    """Coefficients c_m, powers e_m of x = k^2 and monomial tables of the series of Jt_n or Yt_n:
    f(r) = sum_m c_m x^e_m T0[m, r] (T1, T2: first and second r-derivatives)."""
    c, e, p, with_log = _series_coefficients(n, kind, rest)
    r = np.array(radii)
    t0, t1, t2 = _monomial_tables(p, r, None)
    if with_log.any():
        L = np.log(r / (2 * r_c))[None, :]
        rr = r[None, :]
        pl = p[with_log, None]
        t0[with_log], t1[with_log], t2[with_log] = (
            t0[with_log] * L, t1[with_log] * L + rr ** (pl - 1),
            t2[with_log] * L + (2 * pl - 1) * rr ** (pl - 2))
    return c, e, np.stack([t0, t1, t2])


@lru_cache(maxsize=1024)
def _series_plan(n: int, which: tuple, r: tuple[float, ...], r_c: float):
    """The series of ``which`` as one matrix A: f = sum_e y^e A[e] (y = x r_max^2, in rho = r / r_max).

    Row e of A holds, for every (function, derivative, radius), the sum of c_m T[m] over the
    terms m with x-exponent e, so a sum over P frequencies is one (P, top+1) @ (top+1, 3RW)
    product of the powers of y with A.  Built in one compiled loop
    (:func:`solver.kernels.series_monomial_plan`; a Bessel layer whose compressional wave is
    summed from the series needs a new one at every step of a slider that moves a radius), the
    same numbers as :func:`_series_plan_reference`."""
    r_max = max(r)
    rho = np.array([v / r_max for v in r])
    c, e, p, with_log, func = _series_terms(n, which)
    f0 = [r_max ** ((n if kind == "J" else -n) + (2 if rest else 0)) for kind, rest in which]
    scale = np.array([[f / r_max**d for d in range(3)] for f in f0])
    top = int(e.max())
    A = np.zeros((top + 1, 3 * len(r) * len(which)))
    with np.errstate(divide="ignore"):
        log_rho = np.log(rho / (2 * (r_c / r_max)))
    compiled().series_monomial_plan(c, e, p, with_log, func, rho, log_rho, scale, A)
    return top, r_max, A


@lru_cache(maxsize=256)
def _series_terms(n: int, which: tuple):
    """The terms of the series of ``which`` (:func:`_series_coefficients`) one after the other:
    (c, e, p, with_log, function index)."""
    terms = [_series_coefficients(n, kind, rest) for kind, rest in which]
    c, e, p, with_log = (np.concatenate([t[i] for t in terms]) for i in range(4))
    func = np.concatenate([np.full(t[0].size, j, dtype=np.int64) for j, t in enumerate(terms)])
    return c, e.astype(np.int64), p, with_log, func


def _series_plan_reference(n: int, which: tuple, r: tuple[float, ...], r_c: float):
    """NumPy reference of :func:`_series_plan` (``tests/test_kernels.py``)."""
    r_max = max(r)
    rho = tuple(v / r_max for v in r)
    tables = [_series_table(n, kind, rest, rho, r_c / r_max) for kind, rest in which]
    R = len(r)
    top = int(max(t[1].max() for t in tables))
    A = np.zeros((top + 1, 3 * R * len(which)))
    for j, ((kind, rest), (c, e, tab)) in enumerate(zip(which, tables)):
        f0 = r_max ** ((n if kind == "J" else -n) + (2 if rest else 0))
        for d in range(3):
            cols = slice((3 * j + d) * R, (3 * j + d + 1) * R)
            np.add.at(A[:, cols], e, c[:, None] * tab[d] * (f0 / r_max**d))
    return top, r_max, A


def _series(n: int, x: np.ndarray, r: tuple[float, ...], which, r_c: float = 1.0,
            magnitudes: bool = False):
    """Sum the series of each (kind, rest) in ``which`` at squared wavenumbers x, radii r.

    Summed in rho = r / r_max and y = x r_max^2 (no overflow of r^p for large r), all tables in
    one product.  Returns a list of (f, f', f'') of shape (P, R); with ``magnitudes``, of
    (f, f', f'', and the sums of the magnitudes of their terms)."""
    top, r_max, A = _series_plan(n, tuple(which), r, r_c)
    y = x * r_max**2
    powers = np.empty((y.shape[0], top + 1), complex)
    powers[:, 0] = 1.0
    if top:
        powers[:, 1:] = np.cumprod(np.broadcast_to(y[:, None], (y.shape[0], top)), axis=1)
    res = powers @ A
    R = len(r)
    res = res.reshape(y.shape[0], len(which), 3, R)
    if not magnitudes:
        return [(res[:, j, 0], res[:, j, 1], res[:, j, 2]) for j in range(len(which))]
    mag = (np.abs(powers) @ np.abs(A)).reshape(y.shape[0], len(which), 3, R)
    return [(res[:, j, 0], res[:, j, 1], res[:, j, 2], mag[:, j, 0], mag[:, j, 1], mag[:, j, 2])
            for j in range(len(which))]


def series_J(n: int, x: np.ndarray, r, rest: bool = False, magnitudes: bool = False):
    """Jt_n (or, with ``rest``, (Jt_n - r^n)/x) and two r-derivatives; shapes (P, R) (with
    ``magnitudes``, also the sums of the magnitudes of their terms)."""
    return _series(n, x, tuple(float(v) for v in r), [("J", rest)], magnitudes=magnitudes)[0]


def series_Y(n: int, x: np.ndarray, r, r_c: float, rest: bool = False, magnitudes: bool = False):
    """Yt_n (or (Yt_n - r^-n)/x, n >= 1) and two r-derivatives; shapes (P, R) (with
    ``magnitudes``, also the sums of the magnitudes of their terms)."""
    return _series(n, x, tuple(float(v) for v in r), [("Y", rest)], r_c, magnitudes)[0]


# ---------------------------------------------------------------------------------------------
# direct evaluation with SciPy's exponentially scaled functions
# ---------------------------------------------------------------------------------------------

def _pair(n: int, kind: str, z: np.ndarray, j_pair: tuple | None = None):
    """Exponentially scaled Z_n(z), Z_(n+1)(z) and the magnitudes of the terms each is made of.

    Y (scaled as J, by exp(-|Im z|)) is Y = j (H2 - J) for Im z <= 0 and -j (H1 - J) for Im z > 0,
    from the Hankel function that does not grow and J (``j_pair``: jve(n, z), jve(n + 1, z) if
    already computed): AMOS's Y costs ~3x its H2 at the fluid's arg z = -45 deg, and J is needed
    beside Y anyway.  Its rounding is eps (|H| + |J|), the magnitudes returned."""
    if kind != "Y":
        fn = {"J": special.jve, "H1": special.hankel1e, "H2": special.hankel2e}[kind]
        zn, zn1 = fn(n, z), fn(n + 1, z)
        return zn, zn1, np.abs(zn), np.abs(zn1)
    j0, j1 = j_pair if j_pair is not None else (special.jve(n, z), special.jve(n + 1, z))
    lower = z.imag <= 0
    out = []
    for order, j in ((n, j0), (n + 1, j1)):
        h = np.empty_like(z)
        h[lower] = special.hankel2e(order, z[lower])
        h[~lower] = special.hankel1e(order, z[~lower])
        # hankel2e = H2 exp(jz), hankel1e = H1 exp(-jz): rescaled by exp(-|Im z|) as jve
        h = h * np.exp(np.where(lower, -1j * z.real + 2 * z.imag, 1j * z.real - 2 * z.imag))
        out.append((np.where(lower, 1j, -1j) * (h - j), np.abs(h) + np.abs(j)))
    return out[0][0], out[1][0], out[0][1], out[1][1]


def _cylinder(n: int, kind: str, k: np.ndarray, r: np.ndarray, r_ref: np.ndarray,
              j_pair: tuple | None = None):
    """Z_n(k r) and Z_n'(k r) (d/dr) times exp(-s(k) r_ref) for Z = J, Y, H1, H2, where
    s = |Im k| (J, Y), jk (H1), -jk (H2); returns values (P, R), the exponent s*r_ref (P,), the
    magnitudes of the terms of the values and of the derivatives, and the unscaled pair
    (Z_n, Z_(n+1))(k r) of :func:`_pair` (``j_pair``: that of J, for Y)."""
    kk = k[:, None]
    z = kk * r[None, :]
    if kind in ("J", "Y"):
        expo = np.abs(kk.imag)
    elif kind == "H1":
        expo = 1j * kk
    else:
        expo = -1j * kk
    scale = np.exp(expo * (r[None, :] - r_ref[:, None]))
    zn, zn1, m0, m1 = _pair(n, kind, z, j_pair)
    val = zn * scale
    der = kk * (n / z * zn - zn1) * scale
    val_mag = m0 * np.abs(scale)
    der_mag = np.abs(kk) * (n / np.abs(z) * m0 + m1) * np.abs(scale)
    return val, der, (expo[:, 0] * r_ref), val_mag, der_mag, (zn, zn1)


def direct_potential(n: int, kind: str, k: np.ndarray, r: np.ndarray, r_c: float, r_ref: np.ndarray,
                     magnitudes: bool = False, j_cylinder: tuple | None = None):
    """f, f', f'' of Jt_n (kind 'J'), Yt_n ('Y'), H1 or H2 ('H1', 'H2', unnormalised) at k r,
    scaled by exp(-logscale); returns (f, f1, f2, logscale), with ``magnitudes`` followed by the
    sums of the magnitudes of the terms of f, f1, f2 (each Bessel value one term).
    ``j_cylinder``: ``_cylinder(n, "J", k, r, r_ref)`` if already computed (J and Y need it)."""
    if kind in ("J", "Y") and j_cylinder is None:
        j_cylinder = _cylinder(n, "J", k, r, r_ref)
    if kind == "Y":
        jv, jd, _, jv_mag, jd_mag, j_pair = j_cylinder
        yv, yd, lg, yv_mag, yd_mag, _ = _cylinder(n, "Y", k, r, r_ref, j_pair)
        shift = (2 / np.pi) * np.log(k * r_c)[:, None]
        f, f1 = yv - shift * jv, yd - shift * jd
        f_mag = yv_mag + np.abs(shift) * jv_mag
        f1_mag = yd_mag + np.abs(shift) * jd_mag
        lg = lg + _log_gamma(n, k)
    else:
        f, f1, lg, f_mag, f1_mag, _ = j_cylinder if kind == "J" else _cylinder(n, kind, k, r, r_ref)
        if kind == "J":
            lg = lg + n * math.log(2) + math.lgamma(n + 1) - n * np.log(k)
    rr = r[None, :]
    f2 = -f1 / rr + (n**2 / rr**2 - (k**2)[:, None]) * f
    if not magnitudes:
        return f, f1, f2, lg
    f2_mag = f1_mag / rr + (n**2 / rr**2 + np.abs(k**2)[:, None]) * f_mag
    return f, f1, f2, lg, f_mag, f1_mag, f2_mag


# ---------------------------------------------------------------------------------------------
# rows of a column from a potential
# ---------------------------------------------------------------------------------------------

def phi_rows(n: int, f, f1, f2, lam_lap, mu, r):
    """(U, V, S, T) of phi = f cos(n theta); ``lam_lap`` = lam * lap f; shape (P, R, 4)."""
    rr = r[None, :]
    mu = mu[:, None]
    return np.stack([f1, -n * f / rr, lam_lap + 2 * mu * f2, 2 * mu * n * (f / rr**2 - f1 / rr)], axis=-1)


def psi_rows(n: int, g, g1, g2, mu, r):
    """(U, V, S, T) of psi = g sin(n theta); shape (P, R, 4)."""
    rr = r[None, :]
    mu = mu[:, None]
    return np.stack([n * g / rr, -g1, 2 * mu * n * (g1 / rr - g / rr**2),
                     mu * (g1 / rr - g2 - n**2 * g / rr**2)], axis=-1)


# ---------------------------------------------------------------------------------------------
# the layer block
# ---------------------------------------------------------------------------------------------

# The series block is linear in a few frequency-dependent weights of the medium, each times a
# power series in kp^2 or ks^2: column c = sum over terms  sign * weight(omega) * op[series].
# The row operators (rows U, V, S, T at each radius, from f, f', f''; see phi_rows, psi_rows):
#   phi/1: U = f', V = -n f/r      phi/mu: S = 2 f'', T = 2n (f/r^2 - f'/r)      phi/lam: S = -f
#   psi/1: U = n g/r, V = -g'      psi/mu: S = 2n (g'/r - g/r^2), T = g'/r - g'' - n^2 g/r^2
# and the terms of each column (weight, wavenumber, series (kind, rest), operator, sign):
_J, _JR, _Y, _YR = ("J", False), ("J", True), ("Y", False), ("Y", True)
_COLUMNS_N = {   # n >= 1: phi[Jt], psi[Jt] - phi[Jt] over ks^2, phi[Yt], psi[Yt] + phi[Yt] over ks^2
    0: [("1", "p", _J, "phi1", 1), ("mu", "p", _J, "phimu", 1), ("lam_kp2", "p", _J, "philam", 1)],
    1: [("1", "s", _JR, "psi1", 1), ("mu", "s", _JR, "psimu", 1), ("q", "p", _JR, "phi1", -1),
        ("q_mu", "p", _JR, "phimu", -1), ("lam_q", "p", _J, "philam", -1)],
    2: [("1", "p", _Y, "phi1", 1), ("mu", "p", _Y, "phimu", 1), ("lam_kp2", "p", _Y, "philam", 1)],
    3: [("1", "s", _YR, "psi1", 1), ("mu", "s", _YR, "psimu", 1), ("q", "p", _YR, "phi1", 1),
        ("q_mu", "p", _YR, "phimu", 1), ("lam_q", "p", _Y, "philam", 1)],
}
_COLUMNS_0 = {   # n = 0: phi[Jt] over rho omega^2, psi[Jt] over ks^2, phi[Yt], psi[Yt]
    0: [("inv_M", "p", _JR, "phi1", 1), ("inv_M_mu", "p", _JR, "phimu", 1),
        ("lam_over_M", "p", _J, "philam", 1)],
    1: [("1", "s", _JR, "psi1", 1), ("mu", "s", _JR, "psimu", 1)],
    2: [("1", "p", _Y, "phi1", 1), ("mu", "p", _Y, "phimu", 1), ("lam_kp2", "p", _Y, "philam", 1)],
    3: [("1", "s", _Y, "psi1", 1), ("mu", "s", _Y, "psimu", 1)],
}


@lru_cache(maxsize=1024)
def _row_operator_magnitudes(n: int, op: str, r: tuple[float, ...]) -> np.ndarray:
    """|:func:`_row_operator`|: (f, f', f'') magnitudes at R radii -> the sums of the magnitudes of
    the terms of rows U, V, S, T, (3R, 4R)."""
    return np.abs(_row_operator(n, op, np.array(r)))


def _rows_magnitudes(n: int, ops: tuple[str, ...], weights, f, f1, f2, r) -> np.ndarray:
    """Sums of the magnitudes of the terms of the rows sum_i weights[i] op_i[f] (weights (P,),
    f, f1, f2 magnitudes (P, R)); shape (P, R, 4) as :func:`phi_rows`."""
    P, R = f.shape
    inputs = np.stack([f, f1, f2], axis=1).reshape(P, 3 * R)      # (f, f', f'') x radius
    total = sum(np.abs(w)[:, None] * (inputs @ _row_operator_magnitudes(n, op, tuple(r)))
                for op, w in zip(ops, weights))
    return total.reshape(P, R, 4)


def _row_operator(n: int, op: str, r: np.ndarray) -> np.ndarray:
    """The operator ``op`` as a (3R, 4R) matrix: (f, f', f'') at R radii -> rows U, V, S, T,
    read off :func:`phi_rows` / :func:`psi_rows` (linear in f, f', f'', lam lap f and mu) applied
    to unit inputs."""
    R = len(r)
    unit = np.eye(3 * R).reshape(3 * R, 3, R)            # row k: (f, f', f'') = e_k
    f, f1, f2 = unit[:, 0], unit[:, 1], unit[:, 2]
    zero, one = np.zeros(3 * R), np.ones(3 * R)
    if op.startswith("phi"):
        base = phi_rows(n, f, f1, f2, 0 * f, zero, r)
        full = {"phi1": base,
                "phimu": phi_rows(n, f, f1, f2, 0 * f, one, r) - base,
                "philam": phi_rows(n, f, f1, f2, -f, zero, r) - base}[op]
    else:
        base = psi_rows(n, f, f1, f2, zero, r)
        full = {"psi1": base, "psimu": psi_rows(n, f, f1, f2, one, r) - base}[op]
    return full.reshape(3 * R, 4 * R)


#: a series term is dropped when it is below this fraction of its entry's largest term
SERIES_TOL = 1e-20
#: a coefficient of the plan below this fraction of the sum of the magnitudes it was computed from
#: is rounding left over from an exact cancellation and is set to 0 (e.g. the y^0 term of the shear
#: stress of a rigid rotation, n = 0: g'/r - g'' = 2 - 2; kept, its rounding times a stiff
#: vessel's modulus swamped the inertial term and moved a root by 5e-7, stress seed 905 sample 85)
CANCELLED = 8 * np.finfo(float).eps
#: grid in ln|y| of how many powers a batch needs (rounded up to the grid)
_LOG_STEP = 0.25
_LOG_MIN = -80.0
#: (ln |y| at grid index 0, grid step), for :func:`solver.kernels.series_layer_inputs`
SERIES_LOG_GRID = (_LOG_MIN, _LOG_STEP)


#: power of r of each series (kind, rest): Jt_n ~ r^n, (Jt_n - r^n)/x ~ r^(n+2), Yt_n ~ r^-n, ...
def _series_degree(n: int, which: tuple[str, bool]) -> int:
    kind, rest = which
    return (n if kind == "J" else -n) + (2 if rest else 0)


#: how many r-derivatives each row operator takes off the degree, per row U, V, S, T
_OPERATOR_DEGREE = {"phi1": (1, 1, 0, 0), "phimu": (0, 0, 2, 2), "philam": (0, 0, 0, 0),
                    "psi1": (1, 1, 0, 0), "psimu": (0, 0, 2, 2)}


def _unit_tables(n: int, which: tuple[str, bool]):
    """The series of ``which`` at r = 1 as (A_free, A_log), each (top + 1, 3): f, f', f'' =
    sum_e x^e (A_free[e] + l A_log[e]) with l = log(r / 2 r_c) (r = 1: every power of r is 1)."""
    c, e, p, with_log = _series_coefficients(n, *which)
    top = int(e.max())
    free, log = np.zeros((top + 1, 3)), np.zeros((top + 1, 3))
    plain = ~with_log
    # d^k/dr^k r^p at r = 1: 1, p, p(p - 1); of r^p l: (1, p, p(p - 1)) l + (0, 1, 2p - 1)
    for d, poly in enumerate((np.ones_like(p), p, p * (p - 1))):
        np.add.at(free[:, d], e[plain], c[plain] * poly[plain])
        np.add.at(log[:, d], e[with_log], c[with_log] * poly[with_log])
    for d, poly in ((1, np.ones_like(p)), (2, 2 * p - 1)):
        np.add.at(free[:, d], e[with_log], c[with_log] * poly[with_log])
    return free, log


class _UnitPlan:
    """The series block of one layer at a single radius r = 1, free of the radii: for each group
    (weight, source) of terms, coefficients (alpha, beta) of shape (powers, 4, C) with the
    block's entries sum_e x^e r^(2e + t) (alpha[e] + l beta[e]) at any radius r (l = log(r /
    2 r_c)), and the degrees t (4, C).  Every term of one entry has the same degree in r (the
    series are r^q times a series in x r^2 and the row operators lower the degree by the number of
    derivatives), so a layer's plan at any radii is these coefficients scaled.  Coefficients that
    cancel exactly (below ``CANCELLED`` times the magnitudes they come from) are 0."""

    def __init__(self, n: int, regular: bool):
        columns = _COLUMNS_N if n >= 1 else _COLUMNS_0
        C = 2 if regular else 4
        one = np.array([1.0])
        parts: dict[tuple[str, str], list] = {}
        for c in range(C):
            for weight, src, which, op, sign in columns[c]:
                operator = _row_operator(n, op, one)          # (3, 4), exact small integers
                free, log = _unit_tables(n, which)
                degree = _series_degree(n, which) - np.array(_OPERATOR_DEGREE[op])
                parts.setdefault((weight, src), []).append(
                    (c, sign * (free @ operator), sign * (log @ operator),
                     np.abs(free) @ np.abs(operator), np.abs(log) @ np.abs(operator), degree))
        self.C = C
        self.groups = []
        for (weight, src), terms in parts.items():
            size = max(t[1].shape[0] for t in terms)
            alpha, beta = np.zeros((size, 4, C)), np.zeros((size, 4, C))
            mag_alpha, mag_beta = np.zeros((size, 4, C)), np.zeros((size, 4, C))
            degree = np.zeros((4, C))
            for c, a, b, ma, mb, t in terms:
                k = a.shape[0]
                alpha[:k, :, c] += a
                beta[:k, :, c] += b
                mag_alpha[:k, :, c] += ma
                mag_beta[:k, :, c] += mb
                degree[:, c] = t
            for values, mags in ((alpha, mag_alpha), (beta, mag_beta)):
                cancelled = np.abs(values) <= CANCELLED * mags
                values[cancelled] = 0.0
                mags[cancelled] = 0.0
            self.groups.append((weight, src, alpha, beta, mag_alpha, mag_beta, degree))
        # the groups' rows stacked (group-major), for a plan at any radii in a few array operations
        sizes = [g[2].shape[0] for g in self.groups]
        self.group_of_row = np.repeat(np.arange(len(sizes)), sizes)
        self.power_of_row = np.concatenate([np.arange(k) for k in sizes])
        self.alpha, self.beta, self.mag_alpha, self.mag_beta = (
            np.concatenate([g[i] for g in self.groups]) for i in (2, 3, 4, 5))
        self.degree = np.stack([g[6] for g in self.groups])                         # (groups, 4, C)
        #: the flat indices (row, 4, C) of the coefficients not 0 (about a fifth; a plan stores only
        #: these), row by row: each one's row, its (q, c) as q C + c, where each row's coefficients
        #: begin (``row_ptr``), and each one's group and power
        self.nonzero = np.flatnonzero((self.alpha != 0) | (self.beta != 0) | (self.mag_alpha != 0)
                                      | (self.mag_beta != 0))
        self.nz_row = self.nonzero // (4 * C)
        self.nz_qc = self.nonzero % (4 * C)
        self.row_ptr = np.searchsorted(self.nz_row, np.arange(self.power_of_row.size + 1)).astype(np.int64)
        self.nz_group = self.group_of_row[self.nz_row]
        self.nz_power = self.power_of_row[self.nz_row]
        self.weights = list(dict.fromkeys(g[0] for g in self.groups))
        #: per group: its weight's index in ``weights`` and its source (0: y_p, 1: y_s)
        self.weight_of_group = np.array([self.weights.index(g[0]) for g in self.groups])
        self.source_of_group = np.array([int(g[1] == "s") for g in self.groups])
        self.from_p = self.source_of_group == 0
        #: each weight as the product of two fields of MediumState (their indices; -1: a factor 1),
        #: for the compiled :func:`solver.kernels.series_inputs`
        index = {name: k for k, name in enumerate(MediumState._fields)}
        pairs = {"1": (-1, -1), "q_mu": (index["q"], index["mu"]), "inv_M_mu": (index["inv_M"], index["mu"])}
        self.weight_codes = np.array([pairs.get(name, (index.get(name, -1), -1)) for name in self.weights],
                                     dtype=np.int64).reshape(-1, 2)


@lru_cache(maxsize=256)
def _unit_plan(n: int, regular: bool) -> _UnitPlan:
    return _UnitPlan(n, regular)


def series_weight_codes(n: int, regular: bool) -> np.ndarray:
    """The weights of a core's (``regular``) or an annulus's series plan at n as codes (W, 2) for
    :func:`solver.kernels.series_inputs` (:class:`_UnitPlan`); free of the radii."""
    return _unit_plan(n, regular).weight_codes


class _SeriesBlockPlan:
    """The series block of one layer (n, regular, radii) as one product:
    vals = [w_g(omega) * y_src^e]_(g, e) @ B, vals flattened as (R, 4, C), y = x r_max^2.

    B is the radius-free :class:`_UnitPlan` scaled to the radii: B[e] at radius r_i is
    rho_i^(2e) r_i^t (alpha[e] + l_i beta[e]), rho_i = r_i / r_max, l_i = log(r_i / 2 r_c) (one
    compiled loop, :func:`solver.kernels.series_plan_tables`: a slider that moves a radius builds a
    new plan at every step).  Only its coefficients that are not 0 are stored, row by row (the
    unit plan's ``nonzero``, about a fifth: a plan is ~40 kB instead of ~200 kB, which a new
    radius's plan also had to fault in from fresh memory); :meth:`tables` gives B dense.  Only
    the powers that matter for the batch's largest |y| are used: for each group, the number of
    powers needed at ln max|y| (rounded up to a grid of step ``_LOG_STEP``) is worked out on first
    use and cached with the indices of the rows of B it selects (the compiled loop makes those rows
    dense for each batch)."""

    def __init__(self, n: int, regular: bool, r: tuple[float, ...], r_c: float):
        unit = _unit_plan(n, regular)
        rr = np.array(r)
        self.r_max = max(r)
        self.R, self.C = len(r), unit.C
        self.unit = unit
        #: per coefficient not 0 (unit.nonzero) and radius: its value, the sum of the magnitudes of
        #: the products it was computed from, and log |value| (-inf where 0)
        shape = (unit.nonzero.size, self.R)
        self.values, self.magnitudes, self.log_values = np.empty(shape), np.empty(shape), np.empty(shape)
        compiled().series_plan_tables(rr, rr / self.r_max, np.log(rr / (2 * r_c)), unit.alpha, unit.beta,
                                      unit.mag_alpha, unit.mag_beta, unit.degree, unit.group_of_row,
                                      unit.power_of_row, unit.nonzero, self.values, self.magnitudes,
                                      self.log_values)
        #: the distinct weights w_g of the groups, and their codes (:class:`_UnitPlan`)
        self.weights, self.weight_codes = unit.weights, unit.weight_codes
        self._cache: dict[tuple[int, int], tuple] = {}

    def _needed(self, log_y_p: float, log_y_s: float) -> np.ndarray:
        """For each group, the powers y^0 .. y^(k-1) whose terms matter at |y| = exp(log_y): for
        every entry, the terms above SERIES_TOL times that entry's largest term (an entry may be
        many orders below the others of its group, e.g. the log part of Yt_n at large n);
        compiled (:func:`solver.kernels.series_powers_needed`, reference :func:`_powers_needed`)."""
        unit = self.unit
        needed = np.empty(len(unit.groups), dtype=np.int64)
        compiled().series_powers_needed(self.log_values, unit.nz_group, unit.nz_power, unit.nz_qc,
                                        4 * self.C, unit.from_p, log_y_p, log_y_s, math.log(SERIES_TOL),
                                        needed)
        return needed

    def tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """B (rows, R 4 C) and its magnitudes dense, and the log sizes (groups, powers, R 4 C) of
        :func:`_plan_tables` (0 and -inf where a coefficient is 0): for the NumPy reference."""
        unit, K4 = self.unit, 4 * self.C
        B, B_abs = self.dense_rows(np.arange(unit.power_of_row.size))
        log_sizes = np.full((len(unit.groups), int(unit.power_of_row.max()) + 1, self.R * K4), -np.inf)
        for i in range(self.R):
            log_sizes[unit.nz_group, unit.nz_power, i * K4 + unit.nz_qc] = self.log_values[:, i]
        return B, B_abs, log_sizes

    def _layout(self, ip: int, i_s: int):
        """For grid indices (ip, i_s): the number of powers (top), the rows of B, and for each
        feature its weight (index into ``weights``), source (0: y_p, 1: y_s) and power."""
        key = (ip, i_s)
        if key not in self._cache:
            # one compiled call (a new plan, at every step of a slider that moves a radius, needs
            # ~3 layouts: its circle's, its polish's and its finalize's batch); the NumPy form:
            # rows = flatnonzero(power_of_row < needed[group_of_row]), the features those rows'
            unit = self.unit
            top, rows, weight, source, power = compiled().series_layout(
                self.log_values, unit.nz_group, unit.nz_power, unit.nz_qc, 4 * self.C, unit.from_p,
                _LOG_MIN + ip * _LOG_STEP, _LOG_MIN + i_s * _LOG_STEP, math.log(SERIES_TOL),
                unit.group_of_row, unit.power_of_row, unit.weight_of_group, unit.source_of_group)
            self._cache[key] = top, rows, (weight, source, power)
        return self._cache[key]

    @staticmethod
    def _grid_index(y_max: float) -> int:
        """ln max|y| rounded up to the grid (at least ``_LOG_MIN``): the compiled one, which
        :func:`solver.kernels.series_layer_inputs` uses too."""
        return compiled()._grid_index(y_max, *SERIES_LOG_GRID)

    def arguments(self, st: MediumState) -> tuple[np.ndarray, np.ndarray]:
        """y = (kp^2, ks^2) r_max^2, shape (P, 2), and max |y| of each column."""
        y = np.empty((st.kp2.shape[0], 2), complex)
        y[:, 0] = st.kp2
        y[:, 1] = st.ks2
        y *= self.r_max**2
        return y, (np.abs(y).max(axis=0) if y.shape[0] else np.zeros(2))

    def terms(self, st: MediumState, arguments: tuple[np.ndarray, np.ndarray] | None = None):
        """What the features are made of: y (P, 2), the weights w (P, W), the layout (grid
        indices of ln max|y|), the number of powers ``top`` and per feature its weight (index
        into w), source (0: y_p, 1: y_s) and power.  ``arguments``: :meth:`arguments` of ``st`` if
        already computed."""
        y, y_max = self.arguments(st) if arguments is None else arguments
        layout = self.layout(y_max)
        top, _, (weight, source, power) = self._layout(*layout)
        w = np.empty((y.shape[0], len(self.weights)), complex)
        for j, name in enumerate(self.weights):
            w[:, j] = _weight(st, name)
        return y, w, layout, top, weight, source, power

    def layout(self, y_max) -> tuple[int, int]:
        """The layout of a batch with max |y| of each source ``y_max`` (:meth:`arguments`): the
        grid indices of ln max|y|."""
        return self._grid_index(float(y_max[0])), self._grid_index(float(y_max[1]))

    def layout_for(self, y_max) -> tuple:
        """For max |y| of each source (:meth:`arguments`): the number of powers ``top``, the rows
        of B and per feature its weight, source and power (those of :meth:`layout`)."""
        return self.layout_at(*self.layout(y_max))

    def layout_at(self, ip: int, i_s: int) -> tuple:
        """:meth:`layout_for` from the grid indices of ln max|y| (:meth:`layout`; also given by
        :func:`solver.kernels.series_layer_inputs`)."""
        top, rows, (weight, source, power) = self._layout(ip, i_s)
        return top, rows, weight, source, power

    def features(self, st: MediumState, arguments: tuple[np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, tuple[int, int]]:
        """The weighted powers [w_g(omega) y_src^e] (P, F) the block is ``features @
        coefficients(layout)`` of, and the layout (grid indices of ln max|y|) they belong to.
        ``arguments``: :meth:`arguments` of ``st`` if already computed."""
        y, w, layout, top, weight, source, power = self.terms(st, arguments)
        # y^0 .. y^(top-1) of both sources by repeated multiplication
        pw = np.empty((y.shape[0], 2, top), complex)
        pw[:, :, 0] = 1.0
        pw[:, :, 1:] = y[:, :, None]
        np.multiply.accumulate(pw, axis=2, out=pw)
        return w[:, weight] * pw[:, source, power], layout

    def coefficients(self, layout: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """The rows of B for ``layout`` (F, R 4 C) and the sums of the magnitudes each was computed
        from (its own rounding, plan time, up to 8 eps of these sums, counts as terms)."""
        _, rows, _ = self._layout(*layout)
        return self.dense_rows(rows)

    def dense_rows(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``rows`` (sorted) of B and of its magnitudes, dense (len(rows), R 4 C): the same as
        those rows of :meth:`tables`, built from the nonzero coefficients of those rows only."""
        unit, K4 = self.unit, 4 * self.C
        at = np.full(unit.power_of_row.size, -1, dtype=np.int64)
        at[rows] = np.arange(rows.size)
        position = at[unit.nz_row]
        kept = np.flatnonzero(position >= 0)
        B, B_abs = np.zeros((rows.size, self.R, K4)), np.zeros((rows.size, self.R, K4))
        B[position[kept], :, unit.nz_qc[kept]] = self.values[kept]
        B_abs[position[kept], :, unit.nz_qc[kept]] = self.magnitudes[kept]
        return B.reshape(rows.size, self.R * K4), B_abs.reshape(rows.size, self.R * K4)

    def block(self, st: MediumState, magnitudes: bool = False):
        """The block (P, R, 4, C); with ``magnitudes`` also the sums of the magnitudes of the
        terms of each entry (its rounding error is about eps times that)."""
        features, layout = self.features(st)
        Bk, absB = self.coefficients(layout)
        shape = (features.shape[0], self.R, 4, self.C)
        vals = (features.real @ Bk + 1j * (features.imag @ Bk)).reshape(shape)
        if not magnitudes:
            return vals
        return vals, ((np.abs(features.real) + np.abs(features.imag)) @ absB).reshape(shape)


def _plan_tables(unit: _UnitPlan, r: tuple[float, ...], r_c: float):
    """NumPy reference of :func:`solver.kernels.series_plan_tables` (``tests/test_kernels.py``):
    (B, B_magnitudes, log_sizes) of a plan at radii r, B[e] at r_i = rho_i^(2e) r_i^t (alpha[e] +
    l_i beta[e])."""
    rr = np.array(r)
    rho, ell, e = rr / max(r), np.log(rr / (2 * r_c)), unit.power_of_row
    r_degree = (rr[None, :, None, None] ** unit.degree[:, None])[unit.group_of_row]   # r^t per group
    scale = (rho[None, :] ** (2 * e)[:, None])[:, :, None, None] * r_degree
    B = (scale * (unit.alpha[:, None] + ell[None, :, None, None] * unit.beta[:, None])).reshape(e.size, -1)
    mag = scale * (unit.mag_alpha[:, None] + np.abs(ell)[None, :, None, None] * unit.mag_beta[:, None])
    log_sizes = np.full((len(unit.groups), int(e.max()) + 1, B.shape[1]), -np.inf)
    with np.errstate(divide="ignore"):
        log_sizes[unit.group_of_row, e] = np.log(np.abs(B))
    return B, mag.reshape(e.size, -1), log_sizes


def _powers_needed(log_sizes: np.ndarray, from_p: np.ndarray, log_y_p: float, log_y_s: float) -> np.ndarray:
    """NumPy reference of :func:`solver.kernels.series_powers_needed`."""
    log_y = np.where(from_p, log_y_p, log_y_s)[:, None, None]
    with np.errstate(invalid="ignore"):
        terms = log_sizes + np.arange(log_sizes.shape[1])[None, :, None] * log_y
        keep = terms > terms.max(axis=1, keepdims=True) + math.log(SERIES_TOL)
    rows = keep.any(axis=2)                                     # (groups, powers)
    last = rows.shape[1] - np.argmax(rows[:, ::-1], axis=1)
    return np.where(rows.any(axis=1), last, 1)


@lru_cache(maxsize=1024)
def series_block_plan(n: int, regular: bool, r: tuple[float, ...], r_c: float) -> _SeriesBlockPlan:
    """The series plan of a layer (cached): n, regular core or annulus, the radii at which the
    block is wanted and the radius r_c of the logarithm's scale (:func:`basis_centre`)."""
    return _SeriesBlockPlan(n, regular, r, r_c)


def basis_centre(r_in: float, r_out: float) -> float:
    """r_c of the basis Yt_n (ln(r / 2 r_c) terms): half the inner radius of an annulus, half the
    outer one of a core."""
    return 0.5 * (r_in if r_in > 0 else r_out)


def _weight(st: MediumState, name: str) -> np.ndarray | float:
    if name == "1":
        return 1.0
    if name == "q_mu":
        return st.q * st.mu
    if name == "inv_M_mu":
        return st.inv_M * st.mu
    return getattr(st, name)


def _series_block(n, st: MediumState, r, r_c, regular, magnitudes=False):
    """The layer block from the power series (|ks r|^2 small): one product (see
    :class:`_SeriesBlockPlan`); the log-scales are 0.  With ``magnitudes``: (vals, logs, sums of
    the magnitudes of each entry's terms)."""
    out = series_block_plan(n, regular, tuple(float(v) for v in r), r_c).block(st, magnitudes)
    vals = out[0] if magnitudes else out
    logs = np.zeros((vals.shape[0], vals.shape[-1]), dtype=complex)
    return (vals, logs, out[1]) if magnitudes else (vals, logs)


def _log_gamma(n: int, k: np.ndarray) -> np.ndarray:
    """log of the normalisation gamma of Yt_n = gamma (Y_n - (2/pi) ln(k r_c) J_n)."""
    if n == 0:
        return np.full(k.shape, math.log(np.pi / 2), complex)
    return math.log(np.pi) + 1j * np.pi + n * np.log(k) - n * math.log(2) - math.lgamma(n)


def _potential_pair(n, k2, r, r_c, r_in, r_out, regular, magnitudes=False):
    """Regular and (annulus) singular potentials for one wavenumber: [(f, f1, f2, logscale)],
    with ``magnitudes`` [(f, f1, f2, logscale, |f|~, |f1|~, |f2|~)] (sums of term magnitudes).

    Regular: Jt_n from the series or SciPy.  Singular: Yt_n from the series or SciPy, or, when
    |Im k| r_out > HANKEL_LIMIT (J and Y both grow outwards), the Hankel function that decays
    outwards, H = H1 (Im k > 0) or H2, with det(Jt, Yt) = gamma (-+j) det(Jt, H)."""
    P = k2.shape[0]
    k = np.sqrt(k2)
    small = np.abs(k2) * r_out**2 <= series_limit(n)
    hankel = (~small) & (np.abs(k.imag) * r_out > HANKEL_LIMIT)
    if small.all():   # e.g. the compressional wave of a fluid: the series alone
        out = []
        for name in ("J",) if regular else ("J", "Y"):
            ser = (series_J(n, k2, r, magnitudes=magnitudes) if name == "J"
                   else series_Y(n, k2, r, r_c, magnitudes=magnitudes))
            out.append((*ser[:3], np.zeros(P, complex), *ser[3:]))
        return out
    parts = 3 if magnitudes else 0
    out = []
    j_direct = ~small
    # J at the points evaluated directly, shared by Jt and Yt (both at r_ref = r_out)
    j_cylinder = _cylinder(n, "J", k[j_direct], r, np.full(j_direct.sum(), r_out)) if j_direct.any() else None
    for name in ("J",) if regular else ("J", "Y"):
        fs = [np.zeros((P, len(r)), complex) for _ in range(3)]
        mags = [np.zeros((P, len(r))) for _ in range(parts)]
        lg = np.zeros(P, complex)
        if small.any():
            s = (series_J(n, k2[small], r, magnitudes=magnitudes) if name == "J"
                 else series_Y(n, k2[small], r, r_c, magnitudes=magnitudes))
            for dst, src in zip(fs + mags, s):
                dst[small] = src
        direct = ~small if name == "J" else ~small & ~hankel
        if direct.any():
            sub = direct[j_direct]
            shared = tuple(a[sub] for a in j_cylinder[:5]) + (tuple(a[sub] for a in j_cylinder[5]),)
            d = direct_potential(n, name, k[direct], r, r_c, np.full(direct.sum(), r_out), magnitudes, shared)
            lg[direct] = d[3]
            for dst, src in zip(fs + mags, d[:3] + d[4:]):
                dst[direct] = src
        if name == "Y" and hankel.any():
            kh = k[hankel]
            up = kh.imag > 0
            for hname, sel, sign in (("H1", up, -1j), ("H2", ~up, 1j)):
                if sel.any():
                    idx = np.flatnonzero(hankel)[sel]
                    d = direct_potential(n, hname, kh[sel], r, r_c, np.full(sel.sum(), r_in), magnitudes)
                    for dst, src in zip(fs + mags, d[:3] + d[4:]):
                        dst[idx] = src
                    lg[idx] = d[3] + _log_gamma(n, kh[sel]) + np.log(sign)
        out.append((*fs, lg, *mags))
    return out


_ORDERS = np.arange(2)   # orders n, n + 1 of one Bessel call


def _bessel_pairs(fn, n: int, k: np.ndarray, r: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """fn(n, k r), fn(n + 1, k r) at the points ``rows`` (bool, P), shape (P, R, 2), C order
    (zeros elsewhere; all points in one call when every point is wanted)."""
    if rows.all():
        return fn(n + _ORDERS, (k[:, None] * r[None, :])[..., None])
    out = np.zeros((k.shape[0], r.shape[0], 2), complex)
    out[rows] = fn(n + _ORDERS, (k[rows, None] * r[None, :])[..., None])
    return out


@lru_cache(maxsize=1024)
def _series_plan_abs(n: int, which: tuple, r: tuple[float, ...], r_c: float) -> np.ndarray:
    """|A| of :func:`_series_plan` (the magnitudes of its coefficients)."""
    return np.abs(_series_plan(n, which, r, r_c)[2])


def _compiled_direct_block(n, st: MediumState, r, r_c, r_in, r_out, regular, magnitudes=False,
                           limit: float | None = None):
    """:func:`_direct_block` in one compiled loop (:func:`solver.kernels.direct_block`): here
    only the Bessel functions, one SciPy call per function and wavenumber (orders n and n + 1
    together), at the points not summed from the series (|k r_out|^2 above ``limit``, default
    :func:`series_limit`).  Returns (vals, logs), with ``magnitudes`` (vals, logs, magnitudes) as
    the reference."""
    limit = series_limit(n) if limit is None else limit
    which, radii = (_J,) if regular else (_J, _Y), tuple(r.tolist())
    inputs = []
    summed = False   # any point summed from the series (else its plan, new for new radii, is not built)
    for k2 in (st.kp2, st.ks2):
        k = np.sqrt(k2)
        direct = np.abs(k2) * (r_out**2) > limit
        summed |= not direct.all()
        if not direct.any():
            inputs += [k, _NO_PAIRS, _NO_PAIRS]
            continue
        # hankel2e(z) = conj(hankel1e(conj z)): one call, conjugated in the kernel where Im k <= 0
        inputs += [k, _bessel_pairs(special.jve, n, k, r, direct),
                   _NO_PAIRS if regular else
                   _bessel_pairs(special.hankel1e, n, np.where(k.imag > 0, k, k.conj()), r, direct)]
    kp, j_p, h_p, ks, j_s, h_s = inputs
    if summed:
        _, r_max, series = _series_plan(n, which, radii, r_c)
        series_abs = _series_plan_abs(n, which, radii, r_c) if magnitudes else _NO_SERIES
    else:
        r_max, series, series_abs = max(radii), _NO_SERIES, _NO_SERIES
    log_j = complex(n * math.log(2) + math.lgamma(n + 1))   # of Jt_n (direct_potential), but n log k
    log_y = _log_y_constant(n)   # of Yt_n, but n log k
    vals, logs, mags = compiled().direct_block(
        n, r, r_c, r_in, r_out, regular, st.kp2, st.ks2, kp, ks, st.mu, st.lam_kp2, st.rho_om2, j_p, h_p,
        j_s, h_s, float(limit), series, r_max, log_j, log_y, HANKEL_LIMIT, magnitudes,
        np.ascontiguousarray(series_abs))
    return (vals, logs, mags) if magnitudes else (vals, logs)


@lru_cache(maxsize=256)
def _log_y_constant(n: int) -> complex:
    """The constant part of the log-normalisation of Yt_n (:func:`_log_gamma` at k = 1)."""
    return complex(_log_gamma(n, np.ones(1, complex))[0])


_NO_PAIRS = np.zeros((0, 0, 2), complex)   # Bessel values of a wavenumber summed from the series
_NO_SERIES = np.zeros((1, 0))              # the series plan of a block with every point direct


def _direct_block(n, st: MediumState, r, r_c, r_in, r_out, regular, magnitudes=False):
    """Columns phi[Jt(kp)], psi[Jt(ks)] (, phi[Yt(kp)], psi[Yt(ks)]) with log-scales that make the
    determinant equal to that of the series basis; with ``magnitudes`` also the sums of the
    magnitudes of each entry's terms."""
    mu = st.mu
    P_pot = _potential_pair(n, st.kp2, r, r_c, r_in, r_out, regular, magnitudes)
    S_pot = _potential_pair(n, st.ks2, r, r_c, r_in, r_out, regular, magnitudes)
    cols, logs, mags = [], [], []
    one = np.ones_like(st.lam_kp2)
    for j in range(len(P_pot)):
        f, f1, f2, lg = P_pot[j][:4]
        cols.append(phi_rows(n, f, f1, f2, -st.lam_kp2[:, None] * f, mu, r))
        logs.append(lg)
        if magnitudes:
            mags.append(_rows_magnitudes(n, ("phi1", "phimu", "philam"), (one, mu, st.lam_kp2),
                                         *P_pot[j][4:], r))
        g, g1, g2, lg = S_pot[j][:4]
        cols.append(psi_rows(n, g, g1, g2, mu, r))
        logs.append(lg)
        if magnitudes:
            mags.append(_rows_magnitudes(n, ("psi1", "psimu"), (one, mu), *S_pot[j][4:], r))
    vals = np.stack(cols, axis=-1)
    logs = np.stack(logs, axis=-1)
    # normalisation to the series basis
    if n >= 1:
        logs[:, 1] -= np.log(st.ks2)
        if not regular:
            logs[:, 3] -= np.log(st.ks2)
    else:
        logs[:, 0] -= np.log(st.rho_om2)
        logs[:, 1] -= np.log(st.ks2)
    return (vals, logs, np.stack(mags, axis=-1)) if magnitudes else (vals, logs)


def _bessel_block(n, st: MediumState, r, r_c, r_in, r_out, regular, magnitudes=False, limit=None):
    """The Bessel-function block, compiled (:func:`_direct_block` is its NumPy reference)."""
    return _compiled_direct_block(n, st, r, r_c, r_in, r_out, regular, magnitudes, limit)


def layer_block(n: int, st: MediumState, r: np.ndarray, r_in: float, r_out: float, regular: bool,
                magnitudes: bool = False, wide: bool = False):
    """Basis columns of one layer at radii ``r`` (nondimensional).

    Returns ``vals`` of shape (P, R, 4, C) (rows U, V, S, T at each radius; C = 2 regular core,
    4 annulus) and ``logscale`` (P, C): column c is exp(logscale[:, c]) * vals[..., c].  With
    ``magnitudes``, also the sum of the magnitudes of the terms of each entry, shaped as ``vals``
    (each Bessel-function value one term): a running bound of its rounding error, in units of
    eps.  ``wide``: the series over the wide range of :func:`series_limit` (~1e-10).
    """
    r = np.asarray(r, dtype=float)
    r_c = basis_centre(r_in, r_out)
    limit = series_limit(n, wide)
    small = np.abs(st.ks2) * r_out**2 <= limit
    if wide:   # (the standard range needs no test of kp: there |kp| <= 1.75 |ks|, Assembler)
        small &= np.abs(st.kp2) * r_out**2 <= limit
    if small.all():
        return _series_block(n, st, r, r_c, regular, magnitudes)
    if not small.any():
        return _bessel_block(n, st, r, r_c, r_in, r_out, regular, magnitudes, limit)
    P = st.ks2.shape[0]
    C = 2 if regular else 4
    vals = np.zeros((P, len(r), 4, C), complex)
    logs = np.zeros((P, C), complex)
    mags = np.zeros((P, len(r), 4, C))
    series = _series_block(n, sub_state(st, small), r, r_c, regular, magnitudes)
    direct = _bessel_block(n, sub_state(st, ~small), r, r_c, r_in, r_out, regular, magnitudes, limit)
    vals[small], logs[small] = series[:2]
    vals[~small], logs[~small] = direct[:2]
    if not magnitudes:
        return vals, logs
    mags[small], mags[~small] = series[2], direct[2]
    return vals, logs, mags
