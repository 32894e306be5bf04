"""Chebyshev-collocation spectrum of the in-plane modes: an independent check of the Bessel solver.

Method (no Bessel function, no root finder).  Every layer is collocated in r on its own
Chebyshev-Gauss-Lobatto grid (Fourier mode n in theta: u_r = U(r) cos n theta,
u_theta = V(r) sin n theta, p = P(r) cos n theta), and the whole spectrum is obtained at once
from one generalised eigenproblem.  With the Laplace variable s = j omega (time factor
exp(j omega t) = exp(s t)) the unknowns and equations are

* solid (displacement U, V; plane strain lam = E nu/((1+nu)(1-2nu)), mu = E/(2(1+nu))):
      (lam+2mu) e' - mu n W/r - rho s^2 U = 0,   -(lam+2mu) n e/r + mu W' - rho s^2 V = 0;
* fluid (velocity v = s u, components U, V, and pressure P = -rho c^2 div u; Stokes'
  hypothesis sigma = -P I - (2/3) eta (div v) I + eta (grad v + grad v^T)):
      -P' + (4/3) eta e' - eta n W/r - rho s U = 0,
      n P/r - (4/3) eta n e/r + eta W' - rho s V = 0,     e + s P/(rho c^2) = 0,

with e = U' + U/r + n V/r and W = V' + V/r + n U/r.  This is the displacement form
-rho omega^2 u = div sigma of the brief, lam = rho c^2 - (2/3) j omega eta, mu = j omega eta,
rewritten in (v, P): the same nonzero eigenvalues, but the fluid's infinite family of
omega = 0 "frozen" divergence-free displacements is divided out, the stiff bulk modulus
rho c^2 only enters as 1/(rho c^2) (well scaled), and c = inf (incompressible) is exact.
Pressure lives on the interior nodes (degree N-2, the spurious-mode-free P_N - P_{N-2} pair).

Interfaces: velocity (s U_solid = v_fluid) and traction sigma_rr = -P + lam e + 2 mu U',
sigma_rtheta = mu (V' - V/r - n U/r) continuous; traction-free at a free surface; v = 0 at a
rigid wall.  The fluid core [0, a1] is collocated on the diameter [-a1, a1] (Trefethen,
"Spectral methods in MATLAB", ch. 11) with an even number of points (none at r = 0) and
folded with the parity of the mode: U, V(-r) = (-1)^(n+1) U, V(r), P(-r) = (-1)^n P(r).

All coefficients are real polynomials in s of degree <= 2: T(s) = K + s C + s^2 M, linearised
with y = s x on the solid unknowns only and solved by real QZ (scipy.linalg.eig), so purely
imaginary omega come out exactly imaginary and oscillatory pairs (omega, -conj omega) exactly
paired.  Nondimensional: lengths by a1, time by T = a1^2 rho_f2/eta2 (``params.time_scale``,
so omega T is the paper's Omega), stresses by eta2/T; every row is equilibrated.

Filtering: infinite eigenvalues (singular B) are dropped; a root is kept only if it agrees to
a relative ``rtol`` with an eigenvalue of a second discretisation with more points (this
removes the unresolved part of the spectrum and the round-off cloud of the zero-frequency
rigid-body modes, whose position is noise); growing roots (Im omega < 0) are dropped.

Known limitations:

* a root is reported only if it is converged at ``points`` per layer: high roots, roots of a
  very thin layer with extreme property contrasts, or boundary layers thinner than about
  (layer width)/points are missing rather than wrong;
* exactly zero-frequency rigid-body modes (vacuum or elastic vessel, n = 0, 1) are never
  reported; a genuine root smaller than ~1e-6 of the time-scale rate 1/T cannot be told from
  their round-off and may be dropped too;
* the convergence test pairs each eigenvalue with its nearest neighbour at the higher
  resolution: an exactly or nearly (to rtol) degenerate pair is reported only if both members
  converge;
* cost is O((points * layers)^3): about 10 ms to 0.1 s per call at 24 points.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .params import Parameters, check_case, check_n

#: Relative agreement between the two resolutions for an eigenvalue to count as converged.
RTOL = 1e-5
_EXTRA = 4          # points added for the second resolution
_INF_TOL = 1e-13    # |beta| / |alpha| below this: infinite eigenvalue
_SWEEPS = 5         # Ruiz sweeps
_SIGMA = 1.0        # where the deflation moves the zero eigenvalues (s T > 0: unphysical, growing)


@dataclass(frozen=True)
class _Layer:
    """One homogeneous layer, nondimensional (lengths a1, time T, stress eta2/T)."""

    solid: bool
    r_in: float          # 0 for the core
    r_out: float
    lam: float           # solid: lam; fluid: -(2/3) eta (velocity form)
    mu: float            # solid: mu; fluid: eta
    rho: float
    inv_kappa: float = 0.0   # fluid: stress / (rho c^2), 0 for c = inf


def _layers(params: Parameters, case: str, vessel: str) -> list[_Layer]:
    check_case(case, vessel)
    p = params
    L, T = p.a1, p.time_scale
    S = p.eta2 / T                       # stress scale, Pa
    rho_ref = p.rho_f2                   # = S T^2 / L^2

    def solid(r_in: float, r_out: float, E: float, nu: float, rho: float) -> _Layer:
        lam = E * nu / ((1 + nu) * (1 - 2 * nu))
        mu = E / (2 * (1 + nu))
        return _Layer(True, r_in / L, r_out / L, lam / S, mu / S, rho / rho_ref)

    def fluid(r_in: float, r_out: float, rho: float, eta: float, c: float) -> _Layer:
        eta_t = eta / (S * T)
        inv_kappa = 0.0 if math.isinf(c) else S / (rho * c**2)
        return _Layer(False, r_in / L, r_out / L, -2.0 / 3.0 * eta_t, eta_t, rho / rho_ref, inv_kappa)

    layers = []
    if case == "both":
        layers.append(fluid(0.0, p.a1, p.rho_f1, p.eta1, p.c1))
    layers.append(solid(p.a1, p.a2, p.E1, p.poisson1, p.rho_s1))
    if case in ("outer", "both"):
        layers.append(fluid(p.a2, p.a3, p.rho_f2, p.eta2, p.c2))
        if vessel == "elastic":
            layers.append(solid(p.a3, p.a4, p.E2, p.poisson2, p.rho_s2))
    return layers


# ---------------------------------------------------------------------------------------------
# barycentric differentiation / interpolation on arbitrary nodes
# ---------------------------------------------------------------------------------------------

def _weights(x: np.ndarray) -> np.ndarray:
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    scale = 4.0 / (x.max() - x.min())   # keeps the products O(1)
    w = 1.0 / np.prod(diff * scale, axis=1)
    return w / np.abs(w).max()


def _diffmat(x: np.ndarray) -> np.ndarray:
    w = _weights(x)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    D = (w[None, :] / w[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


def _interpmat(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Matrix of the polynomial interpolant on nodes x evaluated at points y."""
    w = _weights(x)
    diff = y[:, None] - x[None, :]
    exact = np.isclose(diff, 0.0, rtol=0.0, atol=1e-14 * np.abs(x).max())
    diff[exact] = 1.0
    A = w[None, :] / diff
    A /= A.sum(axis=1, keepdims=True)
    rows = exact.any(axis=1)
    A[rows] = exact[rows].astype(float)
    return A


# ---------------------------------------------------------------------------------------------
# one layer: interior equations and boundary functionals, coefficients of s^0, s^1, s^2
# ---------------------------------------------------------------------------------------------

@dataclass
class _Block:
    nv: int                                  # displacement / velocity nodes
    npr: int                                 # pressure nodes (0 for a solid)
    eqs: list[np.ndarray]                    # [K, C, M]
    bnd: dict[str, dict[str, tuple[int, np.ndarray]]]   # end -> name -> (power of s, row)

    @property
    def size(self) -> int:
        return 4 * self.nv + self.npr


def _block(layer: _Layer, n: int, points: int) -> _Block:
    """Unknowns [U, V, Srr, Srt, P]; rows [Srr def, Srt def, r-momentum, theta-momentum, div]."""
    core = layer.r_in == 0.0
    if core:
        m = 2 * points - 1                   # odd: no node at r = 0
        x = -np.cos(np.pi * np.arange(m + 1) / m)
        r = layer.r_out * x
    else:
        m = points - 1
        x = -np.cos(np.pi * np.arange(m + 1) / m)
        r = layer.r_in + (layer.r_out - layer.r_in) * (x + 1) / 2
    nv = r.size
    rp = r[1:-1]
    npr = 0 if layer.solid else rp.size
    D = _diffmat(r)
    R = np.diag(1.0 / r)
    eye = np.eye(nv)
    lam, mu = layer.lam, layer.mu
    c1 = lam + 2 * mu
    size = 4 * nv + npr
    K, C, M = (np.zeros((size, size)) for _ in range(3))
    iu, iv, irr, irt = (slice(k * nv, (k + 1) * nv) for k in range(4))
    ip = slice(4 * nv, size)
    # Srr = -P + (lam+2mu) U' + lam q,  q = (U + n V)/r
    K[iu, iu] = c1 * D + lam * R
    K[iu, iv] = lam * n * R
    K[iu, irr] = -eye
    # Srt = mu (V' - (V + n U)/r)
    K[iv, iu] = -mu * n * R
    K[iv, iv] = mu * (D - R)
    K[iv, irt] = -eye
    # r: Srr' + n Srt/r + (Srr - Stt)/r - rho s^k U = 0,  Srr - Stt = 2 mu (U' - q)
    K[irr, iu] = 2 * mu * R @ (D - R)
    K[irr, iv] = -2 * mu * n * R @ R
    K[irr, irr] = D
    K[irr, irt] = n * R
    # theta: Srt' - n Stt/r + 2 Srt/r - rho s^k V = 0,  Stt = -P + lam U' + (lam+2mu) q
    K[irt, iu] = -n * R @ (lam * D + c1 * R)
    K[irt, iv] = -n * R @ (c1 * n * R)
    K[irt, irt] = D + 2 * R
    inertia = M if layer.solid else C
    inertia[irr, iu] = -layer.rho * eye
    inertia[irt, iv] = -layer.rho * eye
    if not layer.solid:
        Ipv = _interpmat(rp, r)
        K[iu, ip] = -Ipv
        K[irt, ip] = n * R @ Ipv
        K[ip, iu] = (D + R)[1:-1]
        K[ip, iv] = (n * R)[1:-1]
        C[ip, ip] = layer.inv_kappa * np.eye(npr)

    def functionals(b: int) -> dict[str, tuple[int, np.ndarray]]:
        rows = np.zeros((4, size))
        rows[np.arange(4), np.arange(4) * nv + b] = 1.0
        vel_power = 1 if layer.solid else 0
        return {"u": (vel_power, rows[0]), "v": (vel_power, rows[1]), "srr": (0, rows[2]),
                "srt": (0, rows[3])}

    bnd = {"out": functionals(nv - 1)}
    if not core:
        bnd["in"] = functionals(0)
    eqs = [K, C, M]
    if core:
        keep = np.arange(points, nv)                 # r > 0
        mirror = nv - 1 - keep                       # node of -r
        keep_p = np.arange(points - 1, nv - 2)       # pressure nodes with r > 0
        mirror_p = nv - 3 - keep_p
        idx = np.concatenate([k * nv + keep for k in range(4)] + [4 * nv + keep_p])
        idx_m = np.concatenate([k * nv + mirror for k in range(4)] + [4 * nv + mirror_p])
        su, ss = (-1.0) ** (n + 1), (-1.0) ** n      # parity of U, V and of Srr, Srt, P
        sign = np.concatenate([np.full(2 * points, su), np.full(2 * points + points - 1, ss)])

        def fold(A: np.ndarray) -> np.ndarray:
            return A[..., idx] + sign * A[..., idx_m]

        eqs = [fold(A[idx]) for A in eqs]
        bnd = {end: {k: (pw, fold(row)) for k, (pw, row) in f.items()} for end, f in bnd.items()}
        nv, npr = points, points - 1
    return _Block(nv, npr, eqs, bnd)


# ---------------------------------------------------------------------------------------------
# assembly and eigenvalues
# ---------------------------------------------------------------------------------------------

def _assemble(params: Parameters, case: str, vessel: str, n: int, points: int) -> list[np.ndarray]:
    layers = _layers(params, case, vessel)
    blocks = [_block(layer, n, points) for layer in layers]
    offsets = np.cumsum([0] + [b.size for b in blocks])
    total = int(offsets[-1])
    mats = [np.zeros((total, total)) for _ in range(3)]
    for b, off in zip(blocks, offsets):
        for A, Ab in zip(mats, b.eqs):
            A[off:off + b.size, off:off + b.size] = Ab

    def set_row(row: int, terms: list[tuple[int, float, int, np.ndarray]]) -> None:
        for A in mats:
            A[row] = 0.0
        for power, sign, off, vec in terms:
            mats[power][row, off:off + vec.size] += sign * vec

    def bc_rows(i: int, end: str) -> tuple[int, int]:
        b, off = blocks[i], int(offsets[i])
        node = b.nv - 1 if end == "out" else 0
        return off + 2 * b.nv + node, off + 3 * b.nv + node

    def term(i: int, end: str, name: str, sign: float = 1.0) -> tuple[int, float, int, np.ndarray]:
        power, vec = blocks[i].bnd[end][name]
        return power, sign, int(offsets[i]), vec

    last = len(blocks) - 1
    for i in range(last):                            # interfaces
        ru, rv = bc_rows(i, "out")
        set_row(ru, [term(i, "out", "u"), term(i + 1, "in", "u", -1.0)])
        set_row(rv, [term(i, "out", "v"), term(i + 1, "in", "v", -1.0)])
        ru, rv = bc_rows(i + 1, "in")
        set_row(ru, [term(i, "out", "srr"), term(i + 1, "in", "srr", -1.0)])
        set_row(rv, [term(i, "out", "srt"), term(i + 1, "in", "srt", -1.0)])
    if "in" in blocks[0].bnd:                        # vacuum inside the ring
        ru, rv = bc_rows(0, "in")
        set_row(ru, [term(0, "in", "srr")])
        set_row(rv, [term(0, "in", "srt")])
    ru, rv = bc_rows(last, "out")
    if layers[last].solid:                           # traction-free outer surface
        set_row(ru, [term(last, "out", "srr")])
        set_row(rv, [term(last, "out", "srt")])
    else:                                            # rigid wall: no slip
        set_row(ru, [term(last, "out", "u")])
        set_row(rv, [term(last, "out", "v")])
    return _equilibrate(mats)


def _equilibrate(mats: list[np.ndarray]) -> list[np.ndarray]:
    """Diagonal row and column scaling (Ruiz) of the pencil: max |entry| of every row and column ~ 1."""
    mats = [A.copy() for A in mats]
    for _ in range(_SWEEPS):
        big = np.max([np.abs(A) for A in mats], axis=0)
        r = 1.0 / np.sqrt(big.max(axis=1))
        c = 1.0 / np.sqrt(big.max(axis=0))
        mats = [A * r[:, None] * c[None, :] for A in mats]
    big = np.max([np.abs(A) for A in mats], axis=0)
    r = 1.0 / big.max(axis=1)
    return [A * r[:, None] for A in mats]


def _zero_structure(layers: list[_Layer], n: int) -> list[int]:
    """Number of s = 0 eigenvalues deflated at each step (the partial multiplicities).

    At s = 0 the fluid velocity vanishes (no slip on every solid and on the rigid wall), so the
    null vectors of K are static states of each solid layer on its own: a rigid translation
    (n = 1) or rotation (n = 0) per solid, plus for n = 0 the static response to a uniform
    pressure in each fluid.  A free system (vacuum, elastic vessel) has in addition the
    rigid-body motion of the whole as a Jordan chain (double root omega^2 = 0).  For n >= 2 K is
    nonsingular.
    """
    solids = sum(layer.solid for layer in layers)
    fluids = len(layers) - solids
    if n >= 2:
        return []
    steps = [solids + (fluids if n == 0 else 0)]
    if layers[-1].solid:                     # traction-free outer surface: free system
        steps.append(1)
    return steps


def _deflate_zero(K: np.ndarray, C: np.ndarray, M: np.ndarray, steps: list[int],
                  sigma: float) -> list[np.ndarray]:
    """Move the s = 0 eigenvalues exactly to s = sigma: T(s) -> T(s) ((I - P) + P (s - sigma)/s).

    P = Z Z^T projects onto null(K) (the ``steps[i]`` smallest right singular vectors).
    K Z = 0 makes the product the polynomial (K (I-P) - sigma C P) + s (C - sigma M P) + s^2 M,
    whose determinant is that of T times ((s - sigma)/s)^dim(Z): the other eigenvalues are
    untouched and, as |s/(s - sigma)| <= 1 for Re s <= 0 < sigma, not worse conditioned.  One
    step per link of the Jordan chains (the double root of a free rigid-body motion).
    """
    for d in steps:
        _, sv, vh = scipy.linalg.svd(K)
        Z = vh[-d:].T
        # The null vectors live on a few layers' unknowns: recompute them on that support, so
        # that round-off does not spread the correction over every column.
        supp = np.flatnonzero(np.abs(Z).max(axis=1) > 1e-8 * np.abs(Z).max())
        if supp.size >= d:
            _, sv_s, vh_s = scipy.linalg.svd(K[:, supp], full_matrices=False)
            if sv_s[-1] <= 10 * sv[-1] + 1e-15 * sv[0]:
                Z = np.zeros_like(Z)
                Z[supp] = vh_s[-d:].T
        P = Z @ Z.T
        K, C = K - K @ P - sigma * C @ P, C - sigma * M @ P
    return [K, C, M]


@functools.lru_cache(maxsize=64)
def _s_eigenvalues(params: Parameters, case: str, vessel: str, n: int,
                   points: int) -> tuple[np.ndarray, int]:
    """Finite nonzero eigenvalues s T (nondimensional, s = j omega) and the number of zero ones."""
    K, C, M = _assemble(params, case, vessel, n, points)
    steps = _zero_structure(_layers(params, case, vessel), n)
    K, C, M = _deflate_zero(K, C, M, steps, _SIGMA)
    zeros = sum(steps)
    sel = np.flatnonzero(np.abs(M).max(axis=0) > 0)      # inertia acts on the solid U, V only
    size, k = K.shape[0], sel.size
    # unknowns [x, y = s x_sel]:  K x + s (C x + M_sel y) = 0,  y - s x_sel = 0
    A = np.zeros((size + k, size + k))
    B = np.zeros_like(A)
    A[:size, :size] = K
    A[size:, size:] = np.eye(k)
    B[:size, :size] = -C
    B[:size, size:] = -M[:, sel]
    B[size + np.arange(k), sel] = 1.0
    alpha, beta = scipy.linalg.eig(A, B, right=False, homogeneous_eigvals=True)
    finite = np.abs(beta) > _INF_TOL * np.abs(alpha)
    s = alpha[finite] / beta[finite]
    if zeros:                                            # the deflation's copies of sigma
        s = np.delete(s, np.argsort(np.abs(s - _SIGMA))[:zeros])
    s.setflags(write=False)
    return s, zeros


def _check(params: Parameters, case: str, vessel: str, n: int, points: int) -> int:
    if not isinstance(params, Parameters):
        raise TypeError(f"params must be a Parameters instance (got {type(params).__name__})")
    check_case(case, vessel)
    n = check_n(n)
    if isinstance(points, bool) or not isinstance(points, int) or points < 8:
        raise ValueError(f"points must be an integer >= 8 (got {points!r})")
    return n


def collocation_eigenvalues(params: Parameters, case: str, vessel: str, n: int,
                            points: int = 24) -> np.ndarray:
    """All finite eigenvalues omega (rad/s, complex) of the collocation pencil, ``points`` per layer.

    Zero-frequency eigenvalues (rigid-body motions, static states) are returned as exact zeros;
    no convergence filtering (see :func:`collocation_roots`).
    """
    n = _check(params, case, vessel, n, points)
    s, zeros = _s_eigenvalues(params, case, vessel, n, points)
    return np.concatenate([np.zeros(zeros, complex), -1j * s / params.time_scale])


def _converged(params: Parameters, case: str, vessel: str, n: int, points: int) -> np.ndarray:
    """Nonzero, non-growing eigenvalues s T at ``points`` that agree (RTOL) with ``points`` + 4."""
    s1, _ = _s_eigenvalues(params, case, vessel, n, points)
    s2, _ = _s_eigenvalues(params, case, vessel, n, points + _EXTRA)
    if s1.size == 0 or s2.size == 0:
        return s1[:0]
    dist = np.abs(s1[:, None] - s2[None, :]).min(axis=1)
    keep = (dist <= RTOL * np.abs(s1)) & (s1.real <= RTOL * np.abs(s1))
    return s1[keep]


def collocation_roots(params: Parameters, case: str, vessel: str, n: int, count: int = 3,
                      points: int = 24) -> list[complex]:
    """The ``count`` lowest-|omega| converged physical roots omega (rad/s), sorted by |omega|.

    Of each pair (omega, -conj omega) only the one with Re omega >= 0 is listed; Im omega >= 0
    up to round-off (decaying modes); zero-frequency and unconverged eigenvalues are excluded.
    """
    n = _check(params, case, vessel, n, points)
    s = _converged(params, case, vessel, n, points)
    s = s[s.imag >= 0.0]                          # Re omega = Im s; real s come out exactly real
    s = s[np.argsort(np.abs(s), kind="stable")][:count]
    return [complex(-1j * x / params.time_scale) for x in s]


def count_roots_in_disk(params: Parameters, case: str, vessel: str, n: int, radius_omega: float,
                        points: int = 24) -> int:
    """Number of converged physical roots with |omega| < radius_omega (rad/s), both members of pairs."""
    n = _check(params, case, vessel, n, points)
    s = _converged(params, case, vessel, n, points)
    return int(np.count_nonzero(np.abs(s) < radius_omega * params.time_scale))
