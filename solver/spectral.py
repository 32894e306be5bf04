"""Chebyshev-collocation spectrum of the in-plane modes: an independent check of the Bessel solver.

No Bessel function and no root finder: every layer is collocated in r on its own Chebyshev grid
(Fourier mode n in theta: u_r = U(r) cos n theta, u_theta = V(r) sin n theta, pressure and
sigma_rr ~ cos n theta, sigma_rtheta ~ sin n theta) and the whole spectrum comes at once from one
generalised eigenproblem.

Equations (Laplace variable s = j omega, time factor exp(j omega t) = exp(s t)).  With
q = (U + n V)/r, e = U' + q and the stress amplitudes Srr, Srt as unknowns:

    Srr = -P + (lam + 2 mu) U' + lam q,        Srt = mu (V' - (V + n U)/r),
    Srr' + n Srt/r + 2 mu (U' - q)/r = rho s^k U,
    Srt' - n Stt/r + 2 Srt/r = rho s^k V,      Stt = -P + lam U' + (lam + 2 mu) q,

which is -rho omega^2 u = div sigma, sigma = lam (div u) I + mu (grad u + grad u^T), written as a
first-order system (no second-derivative matrices, whose N^4 entries cost ~3 digits here).

* solid, displacement (U, V), k = 2, P = 0: lam = E nu/((1+nu)(1-2nu)), mu = E/(2(1+nu));
* fluid, velocity v = s u (U, V) and pressure P = -rho c^2 div u, k = 1: lam = -(2/3) eta,
  mu = eta, and e + s P/(rho c^2) = 0.  This is the brief's lam = rho c^2 - (2/3) j omega eta,
  mu = j omega eta divided through by s: the same nonzero eigenvalues, but rho c^2 only enters
  as 1/(rho c^2) (well scaled) and c = inf (incompressible) is exact.  P is collocated on the
  interior nodes (degree N-2: the P_N - P_{N-2} pair, free of spurious pressure modes).

Interfaces: velocity (s U_solid = v_fluid) and Srr, Srt continuous; Srr = Srt = 0 on a free
surface; v = 0 on the rigid wall.  The fluid core [0, a1] is collocated on the diameter
[-a1, a1] with an even number of points (none at r = 0) and folded with the parity of the mode,
U, V(-r) = (-1)^(n+1) U, V(r) and Srr, Srt, P(-r) = (-1)^n (...)(r) (Trefethen, "Spectral
methods in MATLAB", ch. 11): the regular solution, no condition at the centre.

The collocation matrix T(s) = K + s C + s^2 M is real: it is equilibrated (Ruiz), s is scaled
by sqrt(|K|/|M|) (Fan, Lin & Van Dooren), the pencil linearised with y = s x on the solid U, V
only and solved by real QZ (scipy.linalg.eig), so overdamped roots
come out exactly on the imaginary omega axis and oscillatory ones as exact pairs
(omega, -conj omega).  Nondimensional: lengths by a1, time by T = a1^2 rho_f2/eta2
(``params.time_scale``, so omega T is the paper's Omega), stresses by eta2/T.

Zero frequency: s = 0 eigenvalues are static states (a rigid translation, n = 1, or rotation,
n = 0, of each solid, the static response to a uniform pressure in each fluid for n = 0) plus,
for a free system (vacuum, elastic vessel), the double root of the rigid-body motion of the
whole.  Their number is known in closed form; they are moved exactly to s T = 1 (a growing,
unphysical place) by a rank-d transformation of the pencil instead of being filtered by size,
so genuine small roots are kept: a 0.1 um gap's Omega = 7.5e-7 is found, converged to 1e-8.

Filtering: infinite eigenvalues dropped; a root is reported only if it agrees to RTOL = 1e-5
(relative) with an eigenvalue of a second discretisation with ``points + 4`` points; growing
eigenvalues (Im omega < 0) dropped.

Known limitations:

* resolution: ``points`` per layer must resolve the mode.  The default 24 gives ~1e-8 for the
  paper's parameters up to n = 10 and ~1e-6 at n = 20; higher n need more (about
  points >= n + 12: the modes crowd into a layer of width ~a1/n at the interfaces, and at
  n = 50 the default misses the lowest root).  An unresolved root is missing,
  not wrong: the lowest converged roots are then not the lowest roots, which is why
  :func:`collocation_roots` and :func:`count_roots_in_disk` warn (RuntimeWarning) when an
  unconverged eigenvalue lies below the roots returned or inside the disk;
* round-off: relative accuracy ~1e-10 (ring alone) to ~1e-7 (thin stiff elastic vessel).  Roots
  below ~1e-9/T (a 10 nm gap) carry a relative round-off ~1e-4 and fail the convergence test.
  For extreme stiffness contrasts, E / (eta2/T) ~ 1e9 (the silicon-in-water preset), n >= 2 is
  still ~1e-9, but the n = 0, 1 modes that move a solid as a rigid body are only good to ~1e-4
  and are dropped (with the warning);
* a double eigenvalue is reported only if both members converge to RTOL;
* cost O((4 * points * layers)^3), two discretisations per call (cached): at 24 points about
  20 ms (vacuum), 0.1 s (outer), 0.3 s (both), 0.3-0.4 s (outer + elastic vessel), 0.7-0.9 s
  (both + elastic vessel; n = 0, 1 are the slower, deflation SVDs included).  BLAS runs
  single-threaded inside this module (multithreaded OpenBLAS on a loaded 2-core machine was
  up to 10x slower on these < 1000 matrices).
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .params import Parameters, check_n
from .stack import Stack, configuration, inertial_scales
from .threads import single_threaded_blas

#: Relative agreement between the two resolutions for an eigenvalue to count as converged.
RTOL = 1e-5
_EXTRA = 4          # points added for the second resolution
_GROW_TOL = 1e-8    # Re s <= _GROW_TOL |s|: not growing (round-off of undamped modes ~1e-11)
_INF_TOL = 1e-13    # |beta| <= _INF_TOL |alpha|: infinite eigenvalue
_SWEEPS = 5         # Ruiz equilibration sweeps
_SIGMA = 1.0        # where the zero eigenvalues are moved (s T > 0: growing, never physical)
_NULL_CHECK = 1e-12  # exact null vectors of the equilibrated K have singular values ~1e-17


@dataclass(frozen=True)
class _Layer:
    """One homogeneous layer, nondimensional (lengths a1, time T, stresses eta2/T)."""

    solid: bool
    r_in: float              # 0 for the core
    r_out: float
    lam: float               # solid: lam; fluid: -(2/3) eta
    mu: float                # solid: mu; fluid: eta
    rho: float
    inv_kappa: float = 0.0   # fluid: (eta2/T) / (rho c^2), 0 for c = inf


def _layers(stack: Stack) -> list[_Layer]:
    """The layers nondimensional: lengths by L, time by T = L^2 / nu (``stack.time_scale``),
    densities by rho_ref (the outermost fluid's, else the first layer's), stresses by
    rho_ref L^2 / T^2 (for the paper: eta2 / T)."""
    L, T, rho_ref, S = inertial_scales(stack)
    out = []
    for layer, (r_in, r_out) in zip(stack.layers, stack.bounds):
        if layer.is_fluid:
            eta_t = layer.eta / (S * T)
            inv_kappa = 0.0 if math.isinf(layer.c) else S / (layer.rho * layer.c**2)
            out.append(_Layer(False, r_in / L, r_out / L, -2.0 / 3.0 * eta_t, eta_t,
                              layer.rho / rho_ref, inv_kappa))
        else:
            lam, mu = layer.material.lame
            out.append(_Layer(True, r_in / L, r_out / L, lam / S, mu / S, layer.rho / rho_ref))
    return out


# ---------------------------------------------------------------------------------------------
# barycentric differentiation and interpolation
# ---------------------------------------------------------------------------------------------

def _chebyshev(m: int) -> np.ndarray:
    """The m+1 Chebyshev-Gauss-Lobatto points in [-1, 1], increasing, exactly symmetric."""
    return np.sin(np.pi * (2 * np.arange(m + 1) - m) / (2 * m))


def _weights(x: np.ndarray) -> np.ndarray:
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    w = 1.0 / np.prod(2.0 * diff, axis=1)        # 2 = 4/length of [-1, 1]: products stay O(N)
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
    """Values at the points y (none of them a node) of the polynomial interpolant on the nodes x."""
    A = _weights(x)[None, :] / (y[:, None] - x[None, :])
    return A / A.sum(axis=1, keepdims=True)


# ---------------------------------------------------------------------------------------------
# one layer: coefficients of s^0, s^1, s^2, and the boundary functionals
# ---------------------------------------------------------------------------------------------

@dataclass
class _Block:
    nv: int                                  # nodes of U, V, Srr, Srt (each)
    npr: int                                 # pressure nodes (0 for a solid)
    eqs: list[np.ndarray]                    # [K, C, M] of the layer
    bnd: dict[str, dict[str, tuple[int, np.ndarray]]]   # end -> quantity -> (power of s, row)

    @property
    def size(self) -> int:
        return 4 * self.nv + self.npr


def _block(layer: _Layer, n: int, points: int) -> _Block:
    """Unknowns [U, V, Srr, Srt, P]; rows [Srr, Srt definitions, r and theta momentum, div]."""
    core = layer.r_in == 0.0
    if core:                                 # the diameter, 2 points - 1 odd: no node at r = 0
        x = _chebyshev(2 * points - 1)
        r, jac = layer.r_out * x, 1.0 / layer.r_out
    else:
        x = _chebyshev(points - 1)
        half = (layer.r_out - layer.r_in) / 2
        r, jac = layer.r_in + half * (x + 1), 1.0 / half
    nv = r.size
    npr = 0 if layer.solid else nv - 2
    D = jac * _diffmat(x)
    R = np.diag(1.0 / r)
    eye = np.eye(nv)
    lam, mu = layer.lam, layer.mu
    c1 = lam + 2 * mu
    size = 4 * nv + npr
    K, C, M = (np.zeros((size, size)) for _ in range(3))
    iu, iv, irr, irt = (slice(k * nv, (k + 1) * nv) for k in range(4))
    ip = slice(4 * nv, size)
    K[iu, iu] = c1 * D + lam * R             # Srr = -P + (lam + 2 mu) U' + lam q
    K[iu, iv] = lam * n * R
    K[iu, irr] = -eye
    K[iv, iu] = -mu * n * R                  # Srt = mu (V' - (V + n U)/r)
    K[iv, iv] = mu * (D - R)
    K[iv, irt] = -eye
    K[irr, iu] = 2 * mu * R @ (D - R)        # Srr' + n Srt/r + 2 mu (U' - q)/r - rho s^k U
    K[irr, iv] = -2 * mu * n * R @ R
    K[irr, irr] = D
    K[irr, irt] = n * R
    K[irt, iu] = -n * R @ (lam * D + c1 * R)  # Srt' - n Stt/r + 2 Srt/r - rho s^k V
    K[irt, iv] = -c1 * n * n * R @ R
    K[irt, irt] = D + 2 * R
    inertia = M if layer.solid else C
    inertia[irr, iu] = -layer.rho * eye
    inertia[irt, iv] = -layer.rho * eye
    if not layer.solid:
        Ipv = _interpmat(x[1:-1], x[[0, -1]])
        P_at_v = np.zeros((nv, npr))         # pressure (degree N-2) at the velocity nodes
        P_at_v[1:-1] = np.eye(npr)
        P_at_v[[0, -1]] = Ipv
        K[iu, ip] = -P_at_v
        K[irt, ip] = n * R @ P_at_v
        K[ip, iu] = (D + R)[1:-1]            # e + s P / (rho c^2) = 0 on the interior nodes
        K[ip, iv] = (n * R)[1:-1]
        C[ip, ip] = layer.inv_kappa * np.eye(npr)

    def functionals(b: int) -> dict[str, tuple[int, np.ndarray]]:
        rows = np.zeros((4, size))
        rows[np.arange(4), np.arange(4) * nv + b] = 1.0
        vel = 1 if layer.solid else 0        # velocity = s U for a solid, U for a fluid
        # "du", "dv": a solid's displacement (its contact with a solid or with the rigid wall)
        return {"u": (vel, rows[0]), "v": (vel, rows[1]), "srr": (0, rows[2]), "srt": (0, rows[3]),
                "du": (0, rows[0]), "dv": (0, rows[1])}

    bnd = {"out": functionals(nv - 1)}
    if not core:
        bnd["in"] = functionals(0)
    eqs = [K, C, M]
    if core:                                 # keep r > 0, fold the columns of r < 0 by parity
        keep = np.arange(points, nv)
        keep_p = np.arange(points - 1, nv - 2)
        pressure = [] if layer.solid else [4 * nv + keep_p]
        pressure_m = [] if layer.solid else [4 * nv + nv - 3 - keep_p]
        idx = np.concatenate([k * nv + keep for k in range(4)] + pressure)
        idx_m = np.concatenate([k * nv + nv - 1 - keep for k in range(4)] + pressure_m)
        odd_n = n % 2 == 1
        s_uv, s_stress = (1.0, -1.0) if odd_n else (-1.0, 1.0)
        sign = np.concatenate([np.full(2 * points, s_uv),
                               np.full(idx.size - 2 * points, s_stress)])

        def fold(A: np.ndarray) -> np.ndarray:
            return A[..., idx] + sign * A[..., idx_m]

        eqs = [fold(A[idx]) for A in eqs]
        bnd = {end: {k: (pw, fold(row)) for k, (pw, row) in f.items()} for end, f in bnd.items()}
        nv, npr = points, 0 if layer.solid else points - 1
    return _Block(nv, npr, eqs, bnd)


# ---------------------------------------------------------------------------------------------
# assembly, zero-frequency deflation, eigenvalues
# ---------------------------------------------------------------------------------------------

def _assemble(layers: list[_Layer], n: int, points: int, outer: str) -> list[np.ndarray]:
    """Equilibrated [K, C, M] of the whole system, boundary and interface rows included."""
    blocks = [_block(layer, n, points) for layer in layers]
    offsets = [0]
    for b in blocks:
        offsets.append(offsets[-1] + b.size)
    mats = [np.zeros((offsets[-1], offsets[-1])) for _ in range(3)]
    for b, off in zip(blocks, offsets):
        for A, Ab in zip(mats, b.eqs):
            A[off:off + b.size, off:off + b.size] = Ab

    def momentum_rows(i: int, end: str) -> tuple[int, int]:
        """The r and theta momentum rows at an end node, replaced by the boundary conditions."""
        b, off = blocks[i], offsets[i]
        node = b.nv - 1 if end == "out" else 0
        return off + 2 * b.nv + node, off + 3 * b.nv + node

    def set_rows(i: int, end: str, names: tuple[str, str], other: tuple[int, str] | None) -> None:
        for row, name in zip(momentum_rows(i, end), names):
            for A in mats:
                A[row] = 0.0
            terms = [(i, end, 1.0)] + ([(other[0], other[1], -1.0)] if other else [])
            for j, e, sign in terms:
                power, vec = blocks[j].bnd[e][name]
                mats[power][row, offsets[j]:offsets[j] + vec.size] += sign * vec

    last = len(blocks) - 1
    for i in range(last):                    # interfaces: velocity on one side, traction on the other
        kinematic = ("du", "dv") if layers[i].solid and layers[i + 1].solid else ("u", "v")
        set_rows(i, "out", kinematic, (i + 1, "in"))
        set_rows(i + 1, "in", ("srr", "srt"), (i, "out"))
    if "in" in blocks[0].bnd:                # vacuum inside the ring: traction-free
        set_rows(0, "in", ("srr", "srt"), None)
    if outer == "free":                      # traction-free outer surface
        set_rows(last, "out", ("srr", "srt"), None)
    else:                                    # rigid wall: no slip
        set_rows(last, "out", ("du", "dv") if layers[last].solid else ("u", "v"), None)
    return _equilibrate(mats)


def _equilibrate(mats: list[np.ndarray]) -> list[np.ndarray]:
    """Row and column scaling (Ruiz) of the pencil, then rows to max |entry| = 1."""
    for _ in range(_SWEEPS):
        big = np.max([np.abs(A) for A in mats], axis=0)
        r = 1.0 / np.sqrt(big.max(axis=1))
        c = 1.0 / np.sqrt(big.max(axis=0))
        mats = [A * r[:, None] * c[None, :] for A in mats]
    r = 1.0 / np.max([np.abs(A).max(axis=1) for A in mats], axis=0)
    return [A * r[:, None] for A in mats]


def _runs(solid: list[bool]) -> list[tuple[bool, int, int]]:
    """Maximal runs of adjacent layers of one medium: (solid, first index, last index)."""
    runs: list[tuple[bool, int, int]] = []
    for i, s in enumerate(solid):
        if runs and runs[-1][0] == s:
            runs[-1] = (s, runs[-1][1], i)
        else:
            runs.append((s, i, i))
    return runs


def _zero_structure(layers: list[_Layer], n: int, outer: str) -> list[int]:
    """Sizes of the successive null spaces deflated at s = 0 (the partial multiplicities).

    At s = 0 the fluid velocity vanishes on every solid and on a rigid wall, so null(K) is made
    of static states: a rigid translation (n = 1) or rotation (n = 0) of each solid body (a run
    of adjacent solid layers) not held by the rigid wall; for n = 0 the response to a uniform
    pressure in each fluid region (a run of adjacent fluid layers) without a free surface; and
    the rigid motion of a fluid region bounded only by free surfaces (or the centre).  A free
    system with a solid adds the whole rigid-body motion as a Jordan chain (the double root
    omega^2 = 0).  For n >= 2 K is nonsingular."""
    if n >= 2:
        return []
    runs = _runs([layer.solid for layer in layers])
    bore = layers[0].r_in > 0
    d = 0
    for k, (solid, first, _) in enumerate(runs):
        free_inside = first == 0 and bore
        free_outside = k == len(runs) - 1 and outer == "free"
        if solid:
            d += 0 if (k == len(runs) - 1 and outer == "rigid") else 1
        elif len(runs) == 1 and free_outside:   # a free fluid: its rigid motion
            d += 1
        elif n == 0 and not (free_inside or free_outside):
            d += 1
    steps = [d] if d else []
    if outer == "free" and any(layer.solid for layer in layers):
        steps.append(1)
    return steps


#: at most this many links of a Jordan chain at s = 0 (a free system's rigid motion has two)
_MAX_STEPS = 3
#: a null space is accepted when the next singular value is this much above the null ones
_NULL_GAP = 1e-8


def _deflate_zero(mats: list[np.ndarray], steps: list[int] | None,
                  sigma: float) -> tuple[list[np.ndarray], list[int]]:
    """Move the s = 0 eigenvalues exactly to s = sigma: T(s) -> T(s) ((I - P) + P (s - sigma)/s).

    P = Z Z^T projects onto null(K) (its ``d`` smallest right singular vectors).  K Z = 0 makes
    the product the polynomial (K (I-P) - sigma C P) + s (C - sigma M P) + s^2 M, of determinant
    det T ((s - sigma)/s)^d: the other eigenvalues are untouched and, as |s/(s - sigma)| <= 1
    for Re s <= 0 < sigma, no worse conditioned.  One step per link of the Jordan chains, of the
    sizes ``steps`` (:func:`_zero_structure`); ``steps`` None detects them (the singular values
    below ``_NULL_CHECK``, separated by ``_NULL_GAP`` from the rest: reliable for moderate
    stiffness contrasts only, used by the tests to check :func:`_zero_structure`).  Returns the
    deflated [K, C, M] and the steps done.
    """
    K, C, M = mats
    done: list[int] = []
    for step in range(_MAX_STEPS if steps is None else len(steps)):
        _, sv, vh = scipy.linalg.svd(K)
        if steps is None:   # detect: the singular values below _NULL_CHECK, separated from the rest
            d = int(np.count_nonzero(sv <= _NULL_CHECK * sv[0]))
            if d == 0 or d < sv.size and sv[-d - 1] <= sv[-d] / _NULL_GAP:
                break
        else:
            d = steps[step]
            if sv[-d] > _NULL_CHECK * sv[0]:     # not the null space expected: leave the pencil alone
                warnings.warn(f"zero-frequency deflation skipped: singular value {sv[-d] / sv[0]:.1e} "
                              "(relative) where an exact null vector was expected", RuntimeWarning,
                              stacklevel=4)
                break
        Z = vh[-d:].T
        # The null vectors live on a few layers' unknowns: recompute them on that support so
        # that round-off does not spread the correction over every column.
        supp = np.flatnonzero(np.abs(Z).max(axis=1) > 1e-8 * np.abs(Z).max())
        if supp.size >= d:
            _, sv_s, vh_s = scipy.linalg.svd(K[:, supp], full_matrices=False)
            if sv_s[-d] <= 10 * sv[-d] + 1e-15 * sv[0]:
                Z = np.zeros_like(Z)
                Z[supp] = vh_s[-d:].T
        P = Z @ Z.T
        K, C = K - K @ P - sigma * C @ P, C - sigma * M @ P
        done.append(d)
    return [K, C, M], done




@functools.lru_cache(maxsize=128)
def _s_eigenvalues(stack: Stack, n: int, points: int) -> tuple[np.ndarray, int]:
    """Finite nonzero eigenvalues s T (nondimensional, s = j omega) and the number of zero ones."""
    with single_threaded_blas():
        return _s_eigenvalues_uncached(stack, n, points)


def _s_eigenvalues_uncached(stack: Stack, n: int, points: int) -> tuple[np.ndarray, int]:
    layers = _layers(stack)
    steps = _zero_structure(layers, n, stack.outer_boundary)
    (K, C, M), steps = _deflate_zero(_assemble(layers, n, points, stack.outer_boundary), steps, _SIGMA)
    norm_M = np.linalg.norm(M)
    # eigenvalue scaling s = gamma s' (without a solid the pencil is linear: K + s C)
    gamma = math.sqrt(np.linalg.norm(K) / norm_M) if norm_M else np.linalg.norm(K) / np.linalg.norm(C)
    C, M = gamma * C, gamma**2 * M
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
    s = gamma * alpha[finite] / beta[finite]
    zeros = sum(steps)
    if zeros:                                            # the deflation's copies of sigma
        s = np.delete(s, np.argsort(np.abs(s - _SIGMA))[:zeros])
    s.setflags(write=False)
    return s, zeros


def _check(config, args: tuple, names: tuple[str, ...], defaults: tuple, keywords: dict) -> tuple:
    """(stack, n, the other arguments) of a public call (see :func:`solver.stack.configuration`)."""
    stack, rest, _, _ = configuration(config, args, names, defaults, keywords)
    n = check_n(rest[0])
    points = rest[-1]
    if not _is_int(points) or points < 8:
        raise ValueError(f"points must be an integer >= 8 (got {points!r})")
    return (stack, n, *rest[1:-1], int(points))


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _converged(stack: Stack, n: int, points: int) -> tuple[np.ndarray, np.ndarray]:
    """(converged non-growing, unconverged) eigenvalues s T at ``points``, checked at points + 4."""
    s1, _ = _s_eigenvalues(stack, n, points)
    s2, _ = _s_eigenvalues(stack, n, points + _EXTRA)
    if s1.size == 0 or s2.size == 0:
        return s1[:0], s1
    dist = np.abs(s1[:, None] - s2[None, :]).min(axis=1)
    ok = dist <= RTOL * np.abs(s1)
    return s1[ok & (s1.real <= _GROW_TOL * np.abs(s1))], s1[~ok]


def _warn_unconverged(bad: np.ndarray, limit: float, where: str, points: int) -> None:
    below = bad[np.abs(bad) < limit]
    if below.size:
        warnings.warn(f"{below.size} unconverged eigenvalue(s) {where} (lowest |Omega| = "
                      f"{np.abs(below).min():.4g}); the result may miss roots, increase points "
                      f"(now {points})", RuntimeWarning, stacklevel=3)


def collocation_eigenvalues(config: Stack | Parameters, *args, **keywords) -> np.ndarray:
    """``collocation_eigenvalues(stack, n, points=24)`` or ``(params, case, vessel, n,
    points=24)``: all finite eigenvalues omega (rad/s, complex) of the collocation pencil,
    ``points`` per layer.

    Unfiltered (unresolved ones included); the zero-frequency eigenvalues (static states and
    rigid-body motions) are returned as exact zeros.
    """
    stack, n, points = _check(config, args, ("n", "points"), (24,), keywords)
    s, zeros = _s_eigenvalues(stack, n, points)
    return np.concatenate([np.zeros(zeros, complex), -1j * s / stack.time_scale])


def collocation_roots(config: Stack | Parameters, *args, **keywords) -> list[complex]:
    """``collocation_roots(stack, n, count=3, points=24)`` or ``(params, case, vessel, n,
    count=3, points=24)``: the ``count`` lowest-|omega| converged physical roots omega (rad/s),
    sorted by |omega|.

    Of each pair (omega, -conj omega) the one with Re omega >= 0 is listed once; Im omega >= 0
    up to round-off (decaying modes); zero-frequency and unconverged eigenvalues are excluded.
    """
    stack, n, count, points = _check(config, args, ("n", "count", "points"), (3, 24), keywords)
    if not _is_int(count) or count < 0:
        raise ValueError(f"count must be a non-negative integer (got {count!r})")
    good, bad = _converged(stack, n, points)
    good = good[good.imag >= 0.0]            # Re omega = Im s (real s come out exactly real)
    good = good[np.argsort(np.abs(good), kind="stable")][:count]
    if good.size < count:
        warnings.warn(f"only {good.size} of the {count} roots asked for are converged; increase "
                      f"points (now {points})", RuntimeWarning, stacklevel=2)
    elif count > 0:
        _warn_unconverged(bad, np.abs(good[-1]), "below the roots returned", points)
    return [complex(-1j * x / stack.time_scale) for x in good]


def count_roots_in_disk(config: Stack | Parameters, *args, **keywords) -> int:
    """``count_roots_in_disk(stack, n, radius_omega, points=24)`` or ``(params, case, vessel, n,
    radius_omega, points=24)``: the number of converged physical roots with |omega| <
    radius_omega (rad/s), both members of pairs."""
    stack, n, radius_omega, points = _check(config, args, ("n", "radius_omega", "points"), (24,), keywords)
    good, bad = _converged(stack, n, points)
    radius = float(radius_omega) * stack.time_scale
    _warn_unconverged(bad, radius, "inside the disk", points)
    return int(np.count_nonzero(np.abs(good) < radius))
