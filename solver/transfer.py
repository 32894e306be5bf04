"""The transfer basis of a thin solid annulus: columns Phi(r) with Phi(r_in) = B (the unit
vectors; at n = 1 the first one is the rigid translation, :func:`initial_basis`).

A thin layer's Bessel basis (:mod:`solver.layers`) carries its physics in the O(h) differences
between its rows at r_in and at r_out = r_in + h: the roots of a stack with the paper's elastic
vessel (h / a3 = 1/30) came out 1e-12..5e-11 in double precision, with error estimates above
1e-11 (docs/validation.md section 8).  The state y = (U, V, S, T) of (u_r, u_theta, sigma_rr,
sigma_rtheta) (amplitudes of cos, sin, cos, sin n theta) obeys a first-order system; its
fundamental matrix Phi(r) with Phi(r_in) = B is the basis used here instead: the rows at r_in
are exact, and Phi(r_out) - B is summed directly, to rounding of its own size.  Correctly rounded
[I; Phi(r_out)] gave the paper's and water's seven worst vessel roots to 1e-14..3e-13 (an oracle
test with a 60-digit Phi; the Bessel basis in production: 2.4e-13..4.7e-11).

The system (plane strain, Lamé lam, mu, time factor exp(j omega t); M = lam + 2 mu,
Theta = sigma_thetatheta amplitude = (lam/M) S + 4 mu (1 - mu/M) (U + n V)/r):

    U' = S/M - (lam/M)(U + n V)/r               (sigma_rr = M U' + lam (U + n V)/r)
    V' = T/mu + (V + n U)/r                     (sigma_rtheta = mu (V' - V/r - n U/r))
    S' = -rho omega^2 U - n T/r - (S - Theta)/r (radial momentum)
    T' = -rho omega^2 V + n Theta/r - 2 T/r     (azimuthal momentum)

i.e. r^2 y' = (P0 + P1 r + P2 r^2) y (:func:`state_matrices`).  With r = r0 (1 + t) the Taylor
coefficients c_k of y in t satisfy (:func:`_step`)

    (k+1) c_(k+1) = (G0 - 2k) c_k + (G1 - (k-1)) c_(k-1) + G2 c_(k-2),
    G0 = P0/r0 + P1 + P2 r0,  G1 = P1 + 2 P2 r0,  G2 = P2 r0,

summed in steps short enough (t <= STEP / max(n + 1, |k r0|)) that the terms decrease from
the first: no cancellation.  For a solid the coefficients do not depend on omega except through
rho omega^2, so Phi is entire in omega and the determinant stays one analytic function; a fluid
(mu = j omega eta: T/mu has a pole at omega = 0) keeps the Bessel basis.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .media import MediumState, Solid, sub_state

#: a solid annulus with h <= THIN r_in and n ln(r_out / r_in) <= GROWTH uses the transfer basis
THIN = 0.25
GROWTH = 2.0
#: largest step in t = (r - r0)/r0, over max(n + 1, |k r0|)
STEP = 0.5
MAX_TERMS = 80
#: degree in x = rho omega^2 of the polynomial plan (:func:`polynomial_plan`)
DEGREE = 30
#: ... and of the plan tried first (:func:`transfer_block`): at the frequencies of the paper's
#: spectra the terms fall below 1e-20 of the sum by degree 3-5, and the plan's cost grows like its
#: degree squared (a slider that moves the vessel's radius builds one at every step: ~0.4 ms at
#: degree 30, ~0.13 ms at degree 7)
LOW_DEGREE = 7


def uses_transfer(medium, r_in: float, r_out: float, n: int) -> bool:
    """Whether a layer may use the transfer basis: a thin solid annulus, where the growth of
    r^(+-n) across it stays small (n ln(r_out/r_in) <= GROWTH).  Depends on the layer and n
    only, not on omega, so that one model's determinant is one analytic function.  The model
    uses it only where the outer surface is free (:meth:`solver.system.Layer.transfer`)."""
    return (isinstance(medium, Solid) and r_in > 0 and r_out - r_in <= THIN * r_in
            and n * math.log(r_out / r_in) <= GROWTH)


def state_matrices(n: int, st: MediumState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """P0, P1, P2 (each (P, 4, 4), nondimensional) of r^2 y' = (P0 + P1 r + P2 r^2) y for the
    state y = (U, V, S, T) at the frequencies of ``st`` (module docstring)."""
    return _state_matrices(n, st.lam_over_M, 4 * st.mu * (1 - st.q), st.inv_M, 1 / st.mu, st.rho_om2)


def _state_matrices(n: int, q_l, w, inv_M, inv_mu, rho_om2):
    """:func:`state_matrices` from lam/M, w = 4 mu (1 - mu/M) (the plane-strain hoop
    stiffness 4 mu (lam + mu)/M), 1/M, 1/mu and rho omega^2, arrays (P,)."""
    P = np.shape(q_l)[0]
    P0 = np.zeros((P, 4, 4), complex)
    P1 = np.zeros((P, 4, 4), complex)
    P2 = np.zeros((P, 4, 4), complex)
    P0[:, 2, 0], P0[:, 2, 1], P0[:, 3, 0], P0[:, 3, 1] = w, n * w, n * w, n * n * w
    P1[:, 0, 0], P1[:, 0, 1] = -q_l, -n * q_l
    P1[:, 1, 0], P1[:, 1, 1] = n, 1.0
    P1[:, 2, 2], P1[:, 2, 3] = q_l - 1, -n
    P1[:, 3, 2], P1[:, 3, 3] = n * q_l, -2.0
    P2[:, 0, 2], P2[:, 1, 3] = inv_M, inv_mu
    P2[:, 2, 0], P2[:, 3, 1] = -rho_om2, -rho_om2
    return P0, P1, P2


@lru_cache(maxsize=256)
def _matrices_at_rest(n: int, q_l: float, w: float, inv_M: float, inv_mu: float):
    """P0, P1, P2 of :func:`_state_matrices` at omega = 0, real (4, 4), cached (a slider that
    moves a radius keeps the layer's material: :class:`_PolynomialPlan` at new radii)."""
    at_rest = (np.array([v]) for v in (q_l, w, inv_M, inv_mu, 0.0))
    return tuple(a[0].real.copy() for a in _state_matrices(n, *at_rest))


def initial_basis(n: int) -> np.ndarray:
    """Phi(r_in) (4, 4): the unit vectors, but at n = 1 the first column is the rigid
    translation (U, V) = (1, -1) (u = e_x): carried exactly, its stresses stay O(omega^2) to
    rounding of their own size (from I, U and V alone strain the layer, and the translation's
    stresses would be differences of O(1) numbers: D near omega = 0 lost to round-off).
    det = 1."""
    basis = np.eye(4)
    if n == 1:
        basis[1, 0] = -1.0
    return basis


def _step(mats, r0: float, c0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The state at r0 (1 + t) (offsets t (T,)) of the solutions with state c0 (P, 4, 4) at r0,
    for the points of ``mats`` (P0, P1, P2): (P, T, 4, 4), in NumPy (the reference of
    :func:`solver.kernels.transfer_columns`)."""
    P0, P1, P2 = mats
    G0 = P0 / r0 + P1 + P2 * r0
    G1 = P1 + 2 * r0 * P2
    G2 = r0 * P2
    eye = np.eye(4)
    P = G0.shape[0]
    c = [c0, np.zeros((P, 4, 4)), np.zeros((P, 4, 4))]
    powers = np.ones_like(t)
    total = np.repeat(c0[:, None], t.size, axis=1).astype(complex)
    t_max = float(np.abs(t).max()) if t.size else 0.0
    small = 0
    for k in range(MAX_TERMS):
        nxt = ((G0 - 2 * k * eye) @ c[0] + (G1 - (k - 1) * eye) @ c[1] + G2 @ c[2]) / (k + 1)
        powers = powers * t
        total += powers[None, :, None, None] * nxt[:, None]
        c = [nxt, c[0], c[1]]
        # the remaining terms: below 1e-18 of the largest entry of the sum in every row
        size = np.abs(nxt).max(axis=2) * t_max ** (k + 1)
        scale = np.abs(total).max(axis=(1, 3))
        small = small + 1 if bool((size <= 1e-18 * scale).all()) else 0
        if small >= 3:
            break
    return total


def _steps(n: int, st: MediumState, r_in: float, r_out: float) -> np.ndarray:
    """The radii of the steps from r_in to r_out (each t <= STEP / max(n + 1, |k r|))."""
    k = max(float(np.sqrt(np.abs(st.ks2)).max(initial=0.0)), float(np.sqrt(np.abs(st.kp2)).max(initial=0.0)))
    t_step = STEP / max(n + 1.0, k * r_out)
    m = max(1, math.ceil((r_out - r_in) / r_in / t_step))
    return np.linspace(r_in, r_out, m + 1)


def transfer_columns_reference(n: int, st: MediumState, r_in: float, r: np.ndarray) -> np.ndarray:
    """:func:`transfer_columns` in NumPy (the reference of the kernel)."""
    r = np.asarray(r, dtype=float)
    mats = state_matrices(n, st)
    P = st.mu.shape[0]
    grid = _steps(n, st, r_in, float(r.max()))
    out = np.zeros((P, r.size, 4, 4), complex)
    phi = np.repeat(initial_basis(n)[None], P, axis=0).astype(complex)
    at = np.clip(np.searchsorted(grid, r, side="right") - 1, 0, grid.size - 2)
    for j in range(grid.size - 1):
        r0 = grid[j]
        sel = np.flatnonzero(at == j)
        vals = _step(mats, r0, phi, np.concatenate([(r[sel] - r0) / r0, [(grid[j + 1] - r0) / r0]]))
        out[:, sel] = vals[:, :-1]
        phi = vals[:, -1]
    return out


class _PolynomialPlan:
    """Phi(r_out) = sum_j x^j A_j, x = rho omega^2 (nondimensional), for one solid annulus and n.

    For a solid only P2 depends on omega, through x: the Taylor coefficients c_k of
    :func:`_step` are polynomials in x, c_k = sum_j c_kj x^j, and (k+1) c_(k+1),j is

        (G0 - 2k) c_k,j + (G1 - (k-1)) c_(k-1),j + G2 c_(k-2),j
          + r0 E (c_k,(j-1) + 2 c_(k-1),(j-1) + c_(k-2),(j-1))

    with G the matrices at x = 0 and E = dP2/dx (-1 at (S, U) and (T, V)).  Summed once per
    layer and n in real arithmetic, step by step (t <= STEP/(n + 1)), the state at a step's end
    starting the next, from :func:`initial_basis`; A_j ~ (k h)^(2j)/(2j)! for a wavenumber k.
    One evaluation is then a polynomial of degree <= DEGREE with (4, 4) coefficients.  ``A``,
    ``absA``: (J, 4, 4), the coefficients and the sums of the magnitudes of their terms."""

    def __init__(self, n: int, q_l: float, w: float, inv_M: float, inv_mu: float, r_in: float,
                 r_out: float, degree: int = DEGREE):
        from .layers import compiled

        J = degree + 1
        E = np.zeros((4, 4))
        E[2, 0] = E[3, 1] = -1.0
        t_step = STEP / (n + 1.0)
        m = max(1, math.ceil((r_out - r_in) / r_in / t_step))
        # (linspace's ends are r_in and r_out exactly)
        grid = np.linspace(r_in, r_out, m + 1) if m > 1 else (r_in, r_out)
        A = np.zeros((J, 4, 4))
        A[0] = self.basis = initial_basis(n)
        absA = np.abs(A)
        P0, P1, P2 = _matrices_at_rest(n, q_l, w, inv_M, inv_mu)
        for j in range(m):
            r0 = grid[j]
            t = (grid[j + 1] - r0) / r0
            G = (P0 / r0 + P1 + P2 * r0, P1 + 2 * r0 * P2, r0 * P2)
            A, absA = compiled().transfer_polynomial_step(*G, r0 * E, t, A, absA, MAX_TERMS + 2 * J)
        self.A, self.absA = A, np.maximum(absA, np.abs(A))
        self.flat = np.ascontiguousarray(A.reshape(J, 16))
        self.flat_abs = np.ascontiguousarray(self.absA.reshape(J, 16))
        self.top = np.abs(A).max(axis=(1, 2))

    @staticmethod
    def _series(G, xE, t: float, c0: np.ndarray, a0: np.ndarray):
        """The state at the end of one step from c0 (J, 4, 4) at its start, as polynomials in x,
        and its term magnitudes from a0 (the NumPy reference of
        :func:`solver.kernels.transfer_polynomial_step`)."""
        eye = np.eye(4)
        J = c0.shape[0]
        c = [c0.copy(), np.zeros((J, 4, 4)), np.zeros((J, 4, 4))]
        a = [a0.copy(), np.zeros((J, 4, 4)), np.zeros((J, 4, 4))]
        total, mags = c0.copy(), a0.copy()
        aG = [np.abs(g) for g in G]
        axE = np.abs(xE)
        power = 1.0
        small = 0
        for k in range(MAX_TERMS + 2 * J):
            g0, g1 = G[0] - 2 * k * eye, G[1] - (k - 1) * eye
            nxt = g0 @ c[0] + g1 @ c[1] + G[2] @ c[2]
            an = np.abs(g0) @ a[0] + np.abs(g1) @ a[1] + aG[2] @ a[2]
            shift = c[0] + 2 * c[1] + c[2]
            nxt[1:] += xE @ shift[:-1]
            an[1:] += axE @ (a[0] + 2 * a[1] + a[2])[:-1]
            nxt /= k + 1
            an /= k + 1
            power *= t
            total += power * nxt
            mags += power * an
            c = [nxt, c[0], c[1]]
            a = [an, a[0], a[1]]
            # every degree's remaining terms below 1e-18 of its sum, in every row
            size = np.abs(nxt).max(axis=2) * power
            scale = np.abs(total).max(axis=2)
            small = small + 1 if bool((size <= 1e-18 * scale).all()) else 0
            if small >= 3:
                break
        return total, mags

    def block(self, x: np.ndarray, magnitudes: bool):
        """[Phi(r_in), Phi(r_out)] at x = rho omega^2 (P,): (P, 2, 4, 4), its term magnitudes
        (P, 2, 4, 4) and a bool mask (P,) of the points where the truncated tail (the degree-DEGREE term)
        exceeds 1e-18 of the sum (:func:`solver.kernels.transfer_polynomial_block`)."""
        from .layers import compiled

        return compiled().transfer_polynomial_block(x, self.flat, self.flat_abs, self.top, self.basis,
                                                    magnitudes)


@lru_cache(maxsize=256)
def polynomial_plan(n: int, q_l: float, w: float, inv_M: float, inv_mu: float, r_in: float,
                    r_out: float, degree: int = DEGREE) -> _PolynomialPlan:
    """The (cached) :class:`_PolynomialPlan` of a solid annulus: lam/M, 4 mu (1 - mu/M), 1/M and
    1/mu nondimensional, radii nondimensional, polynomials of ``degree`` in x."""
    return _PolynomialPlan(n, q_l, w, inv_M, inv_mu, r_in, r_out, degree)


def transfer_plan(n: int, st: MediumState, r_in: float, r_out: float,
                  degree: int = DEGREE) -> _PolynomialPlan:
    """The polynomial plan of the solid whose state is ``st`` (constant but for rho omega^2)."""
    w = 4 * st.mu[0] * (1 - st.q[0])
    return polynomial_plan(n, float(st.lam_over_M[0].real), float(w.real), float(st.inv_M[0].real),
                           float((1 / st.mu[0]).real), float(r_in), float(r_out), degree)


def transfer_block(n: int, st: MediumState, r_in: float, r_out: float, magnitudes: bool = False):
    """The layer block [Phi(r_in), Phi(r_out)] = [I, Phi(r_out)]: (P, 2, 4, 4) and, with
    ``magnitudes``, the sums of the magnitudes of the terms (a running bound of the rounding in
    units of eps, :func:`solver.layers.layer_block`'s convention).  From the layer's polynomial
    plan (:func:`polynomial_plan`) where its degree suffices (first of :data:`LOW_DEGREE`, then
    :data:`DEGREE`), elsewhere from the steps of the compiled Taylor recurrence
    (:func:`solver.kernels.transfer_columns`): the same function to rounding."""
    if st.mu.shape[0] == 0:
        vals = np.zeros((0, 2, 4, 4), complex)
        return (vals, vals.real) if magnitudes else vals
    vals, mags, beyond = transfer_plan(n, st, r_in, r_out, LOW_DEGREE).block(st.rho_om2, magnitudes)
    idx = np.flatnonzero(beyond)   # the points each next way is tried at
    if idx.size:
        v, m, beyond = transfer_plan(n, st, r_in, r_out).block(st.rho_om2[idx], magnitudes)
        vals[idx], mags[idx] = v, m
        idx = idx[beyond]
    if idx.size:
        vals[idx], mags[idx] = _stepped(n, sub_state(st, idx), r_in, np.array([r_in, r_out]), magnitudes)
    return (vals, mags) if magnitudes else vals


def transfer_columns(n: int, st: MediumState, r_in: float, r: np.ndarray) -> np.ndarray:
    """Phi(r) at radii r in [r_in, r_out] (nondimensional): (P, R, 4, 4) with Phi(r_in) = I,
    column c the state (U, V, S, T) of the solution that starts as the unit vector c at r_in
    (the steps of the compiled Taylor recurrence, for the fields inside the layer)."""
    return _stepped(n, st, r_in, np.asarray(r, dtype=float), False)[0]


def _stepped(n: int, st: MediumState, r_in: float, r: np.ndarray, magnitudes: bool):
    from .layers import compiled

    grid = _steps(n, st, r_in, float(r.max()))
    at = np.clip(np.searchsorted(grid, r, side="right") - 1, 0, grid.size - 2)
    return compiled().transfer_columns(n, st.lam_over_M, 4 * st.mu * (1 - st.q), st.inv_M, 1 / st.mu,
                                       st.rho_om2, initial_basis(n) + 0j, grid, r, at, magnitudes,
                                       MAX_TERMS)

