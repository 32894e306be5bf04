"""Finite-element spectrum of the in-plane modes on a 2D mesh (scikit-fem): concentric, eccentric
or elliptic rings.

An independent check of the Bessel solver (:mod:`solver.modes`) for the concentric stacks, and the
first model of geometries without rotational symmetry: the ring (and the fluid inside it) shifted
off the vessel's centre, or squeezed into an ellipse.  Needs the optional extra ``fem``
(``pip install scikit-fem``).

Equations (time factor exp(j omega t), Laplace variable s = j omega; Im omega > 0 decays):

* solid, displacement u:  rho s^2 u = div sigma,  sigma = lam (div u) I + 2 mu eps(u),
  lam = E nu/((1+nu)(1-2nu)), mu = E/(2(1+nu)) (plane strain);
* fluid, velocity v and pressure p (linearised compressible Navier-Stokes):
  rho s v = div(-p I + eta (grad v + grad v^T) - (2/3) eta (div v) I),
  div v + s p/(rho c^2) = 0 (c = inf: incompressible, exact).

One velocity field w is continuous over the whole mesh (w = v in a fluid, w = s u in a solid), so
the kinematic interface condition v = s u holds by construction and the traction continuity is
natural (the interface terms of the two weak forms cancel).  The solid displacement u is kept as
a second unknown on the solid nodes (the linearisation of spectral.py: y = s x on the solid only),
which makes the pencil linear with no spurious zero-frequency fluid modes:

    rho s (w, phi) + eta a_v(w, phi) - (p, div phi) + a_e(u, phi) = 0       (all of w's test functions)
    -(div w, q) - s (p, q)/(rho c^2) = 0                                   (fluid pressure tests)
    (w, psi) - s (u, psi) = 0                                              (solid nodes)

with a_e(u, phi) = lam (div u)(div phi) + 2 mu eps(u):eps(phi) on the solids and
a_v(w, phi) = 2 eps(w):eps(phi) - (2/3)(div w)(div phi) on the fluids.  Written A x = s B x, it
is solved by shift-invert Arnoldi (scipy.sparse.linalg.eigs on (A - sigma B)^-1 B, one sparse LU)
near the target.  Rigid wall: w = u = 0 (no slip); free surface and bore: natural (no traction).

Discretisation: isoparametric P2 triangles (curved edges on the circles), w and u in P2, p in P1
continuous in each fluid layer (Taylor-Hood: no locking at rho c^2 / (eta omega) ~ 1e6, no spurious
pressure modes).  Eigenvalue error O(h^4) (twice the energy-norm order 2).  The mesh is a
structured polar grid per layer (radial nodes clustered at the interfaces, where the viscous
boundary layers sqrt(2 nu/|omega|) and the ring's bending stresses are; the fluid core's angular
count halves towards the centre, which is a fan), with alternating diagonals: it has the mirror
symmetries x -> -x, y -> -y and the rotations by 4 pi/m, so a +-n pair is exactly degenerate on the
concentric mesh and the spectra at +-e coincide.

Nondimensional as spectral.py: lengths by L = ``stack.length`` (a1), time by T = ``stack.time_scale``
(Omega = omega T, the paper's omega a1^2/nu), densities by the outermost fluid's, stresses by
rho L^2/T^2 (eta2/T for the paper).

Geometry (paper's stacks: fluid core or bore, the ring = the first solid, then a fluid, then the
vessel):

* ``eccentricity`` e/gap in (-1, 1): the ring and everything inside it shifted by e along x; the
  fluid layer just outside the ring is mapped smoothly (on each radial line the shift decays
  linearly to 0 at the layer's outer circle); outer layers unmoved.  gap = that fluid layer's
  thickness.  Needs a fluid layer outside the first solid.
* ``ellipticity`` b/a > 0: the ring and everything inside it mapped by (x, y) -> (x / sqrt(b/a),
  y sqrt(b/a)) (area-preserving: semi-axes a = r / sqrt(b/a), b = r sqrt(b/a) of every circle),
  the next fluid layer blended as above.

Modes: an eigenvector's circumferential number is read from the velocity on every circle of
vertices (r, theta of the reference grid, i.e. about the ring's own centre): FFT of w_r and
w_theta, energy per |n| weighted by r dr; ``n`` is the dominant one and ``n_purity`` its share.
Eigenvalues with |Omega| < ZERO_TOL (rigid-body and static states, s = 0) are dropped, and so are
growing ones (Im Omega < 0) and the mirror -conj(Omega) of an oscillatory root (Re Omega < 0);
a +-n pair equal to round-off is one mode with ``multiplicity`` 2.

Limitations: resolution is fixed by ``refine`` (no error estimate: ``error_estimate`` is None,
``certified`` False); modes of |n| beyond ~ m/8 (m angular cells, 96 refine) are not resolved;
the eccentric mesh map assumes the stack's first solid has a fluid layer outside it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .params import Parameters
from .stack import Stack, configuration

#: |Omega| below this: a static (s = 0) state, dropped
ZERO_TOL = 1e-3
#: quadrature order (exact for P2 x P2 on affine triangles)
INTORDER = 4
#: relative distance below which two roots of the same |n| are one degenerate pair
PAIR_RTOL = 1e-7
#: base angular cells (times ``refine``, rounded up to a multiple of 16)
N_THETA = 96
#: base radial elements: through a solid per 0.1 L of thickness (min 2), fluid annulus per L
#: of thickness (min 6), fluid core per L of radius (min 6)
SOLID_PER_TENTH = 3
FLUID_PER_L = 6
CORE_PER_L = 8


class FemError(ValueError):
    """Bad input to the finite-element solver; the message names the parameter."""


# ---------------------------------------------------------------------------------------------
# physics: the media, nondimensional
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Medium:
    """One layer, nondimensional: a solid (rho, lam, mu) or a fluid (rho, eta, 1/(rho c^2))."""

    solid: bool
    r_in: float
    r_out: float
    rho: float
    lam: float = 0.0
    mu: float = 0.0
    eta: float = 0.0
    inv_kappa: float = 0.0


def media(stack: Stack) -> list[Medium]:
    """The layers in units L (length), T (time), rho_ref (the outermost fluid's density, else the
    first layer's) and S = rho_ref L^2/T^2 (stress)."""
    L, T = stack.length, stack.time_scale
    fluids = stack.indices("fluid")
    rho_ref = stack.layers[fluids[-1] if fluids else 0].rho
    S = rho_ref * L**2 / T**2
    out = []
    for layer, (r_in, r_out) in zip(stack.layers, stack.bounds):
        if layer.is_fluid:
            inv_kappa = 0.0 if math.isinf(layer.c) else S / (layer.rho * layer.c**2)
            out.append(Medium(False, r_in / L, r_out / L, layer.rho / rho_ref,
                              eta=layer.eta / (S * T), inv_kappa=inv_kappa))
        else:
            lam, mu = layer.material.lame
            out.append(Medium(True, r_in / L, r_out / L, layer.rho / rho_ref, lam=lam / S, mu=mu / S))
    return out


def _forms():
    """The bilinear forms (scikit-fem), built lazily so that importing this module needs no skfem."""
    from skfem import BilinearForm
    from skfem.helpers import ddot, div, dot, sym_grad

    @BilinearForm
    def mass(u, v, w):                       # (u, v)
        return dot(u, v)

    @BilinearForm
    def elastic(u, v, w):                    # lam div u div v + 2 mu eps(u):eps(v)
        return w["lam"] * div(u) * div(v) + 2.0 * w["mu"] * ddot(sym_grad(u), sym_grad(v))

    @BilinearForm
    def divergence(u, q, w):                 # (q, div u): rows pressure, columns velocity
        return div(u) * q

    @BilinearForm
    def pmass(p, q, w):
        return p * q

    return mass, elastic, divergence, pmass


# ---------------------------------------------------------------------------------------------
# geometry: structured polar mesh, eccentric / elliptic map
# ---------------------------------------------------------------------------------------------

@dataclass
class Grid:
    """The reference polar mesh: vertex (r, theta), triangles (3, nt) and their layer, and the
    circles of vertices (start index, count, radius) for the labelling."""

    r: np.ndarray
    theta: np.ndarray
    t: np.ndarray
    layer: np.ndarray
    circles: list[tuple[int, int, float]] = field(default_factory=list)


def _angular_count(refine: float) -> int:
    return 16 * math.ceil(N_THETA * refine / 16)


def _radii(mediums: list[Medium], refine: float) -> list[np.ndarray]:
    """Radial nodes of each layer (both ends included, the core's without r = 0)."""
    out = []
    for m in mediums:
        width = m.r_out - m.r_in
        if m.solid:
            k = max(2, math.ceil(SOLID_PER_TENTH * width / 0.1 * refine))
            x = np.linspace(0.0, 1.0, k + 1)
            out.append(m.r_in + width * x)
        elif m.r_in == 0.0:
            k = max(6, math.ceil(CORE_PER_L * width * refine))
            x = np.sin(0.5 * np.pi * np.arange(1, k + 1) / k)    # clustered at r_out
            out.append(width * x)
        else:
            k = max(6, math.ceil(FLUID_PER_L * width * refine))
            x = 0.5 * (1.0 - np.cos(np.pi * np.arange(k + 1) / k))   # clustered at both ends
            out.append(m.r_in + width * x)
    return out


def polar_grid(mediums: list[Medium], refine: float) -> Grid:
    """Rings of vertices, quads between equal rings split by alternating diagonals, 1:2 transition
    cells where the core's angular count halves, a fan at the centre."""
    m_out = _angular_count(refine)
    layer_radii = _radii(mediums, refine)
    radii, cell_layer = [layer_radii[0][0]], []
    for i, rs in enumerate(layer_radii):
        for r in rs[1:]:
            radii.append(r)
            cell_layer.append(i)
    radii = np.array(radii)
    core = mediums[0].r_in == 0.0
    counts = [m_out] * len(radii)
    if core:                                  # halve inwards where the arc r dtheta gets short
        j = 0
        top = mediums[0].r_out
        for i in range(len(layer_radii[0]) - 1, -1, -1):
            want = int(math.floor(math.log2(top / radii[i]))) if radii[i] > 0 else 99
            while j < want and (m_out >> (j + 1)) >= 16 and (m_out >> (j + 1)) % 4 == 0:
                j += 1
            counts[i] = m_out >> j
    r_list, th_list, circles, start = [], [], [], 0
    if core:
        r_list.append(np.zeros(1))
        th_list.append(np.zeros(1))
        start = 1
    for rad, m in zip(radii, counts):
        r_list.append(np.full(m, rad))
        th_list.append(2 * np.pi * np.arange(m) / m)
        circles.append((start, m, float(rad)))
        start += m
    tris, lay = [], []
    if core:                                  # centre fan to the first circle
        s0, m0, _ = circles[0]
        k = np.arange(m0)
        tris.append(np.stack([np.zeros(m0, int), s0 + k, s0 + (k + 1) % m0]))
        lay.append(np.zeros(m0, int))
    for i in range(len(circles) - 1):
        (sa, ma, _), (sb, mb, _) = circles[i], circles[i + 1]
        layer = cell_layer[i] if not core else cell_layer[i]
        k = np.arange(ma)
        if ma == mb:
            a0, a1, b0, b1 = sa + k, sa + (k + 1) % ma, sb + k, sb + (k + 1) % mb
            odd = (i + k) % 2 == 1
            t1 = np.where(odd, [a0, a1, b1], [a0, a1, b0])
            t2 = np.where(odd, [a0, b1, b0], [a1, b1, b0])
            tris += [t1, t2]
            lay += [np.full(ma, layer)] * 2
        elif mb == 2 * ma:
            c0, c1 = sa + k, sa + (k + 1) % ma
            f0, f1, f2 = sb + 2 * k, sb + 2 * k + 1, sb + (2 * k + 2) % mb
            tris += [np.stack([c0, f1, f0]), np.stack([c0, c1, f1]), np.stack([c1, f2, f1])]
            lay += [np.full(ma, layer)] * 3
        else:                                  # pragma: no cover - construction guarantees it
            raise AssertionError("angular counts must be equal or double")
    return Grid(np.concatenate(r_list), np.concatenate(th_list), np.concatenate(tris, axis=1),
                np.concatenate(lay), circles)


def _check_geometry(mediums: list[Medium], eccentricity: float, ellipticity: float) -> int | None:
    """Validate; the index of the fluid layer that absorbs the shift/squeeze (None: none needed)."""
    for name, value in (("eccentricity", eccentricity), ("ellipticity", ellipticity)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise FemError(f"{name} must be a finite number (got {value!r})")
    if ellipticity <= 0:
        raise FemError(f"ellipticity b/a must be positive (got {ellipticity:g})")
    ring = next((i for i, m in enumerate(mediums) if m.solid), None)
    outer = ring + 1 if ring is not None and ring + 1 < len(mediums) else None
    if outer is not None and mediums[outer].solid:
        outer = None
    if eccentricity == 0.0 and ellipticity == 1.0:
        return outer
    if eccentricity != 0.0 and outer is None:
        raise FemError("eccentricity needs a fluid layer outside the ring (got a stack without one)")
    if not -1.0 < eccentricity < 1.0:
        raise FemError(f"eccentricity e/gap must lie in (-1, 1) (got {eccentricity:g}): the ring "
                       "would touch the vessel")
    if outer is not None:
        a2, a3 = mediums[outer].r_in, mediums[outer].r_out
        q = math.sqrt(ellipticity)
        reach = a2 * max(q, 1 / q) + abs(eccentricity) * (a3 - a2)
        if reach >= a3:
            raise FemError(f"ellipticity {ellipticity:g} with eccentricity {eccentricity:g}: the ring "
                           f"reaches r = {reach:.4g} L, beyond the vessel's {a3:.4g} L")
    return outer


def geometry_map(x: np.ndarray, y: np.ndarray, r: np.ndarray, mediums: list[Medium],
                 eccentricity: float, ellipticity: float, outer: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Physical coordinates of reference points (x, y) at reference radius r (the eccentric /
    elliptic map of the module docstring; identity at e = 0, b/a = 1)."""
    if eccentricity == 0.0 and ellipticity == 1.0:
        return x, y
    q = math.sqrt(ellipticity)
    if outer is None:                          # no outer fluid: squeeze everything
        return x / q, y * q
    a2, a3 = mediums[outer].r_in, mediums[outer].r_out
    shift = eccentricity * (a3 - a2)
    weight = np.clip((a3 - r) / (a3 - a2), 0.0, 1.0)
    weight = np.where(r <= a2, 1.0, weight)
    # inside a2: the affine map; in the fluid: x + w(r) (F(x_a2) - x_a2) on the same radial line
    scale = np.where(r <= a2, 1.0, a2 / np.maximum(r, 1e-300))
    xs, ys = x * scale, y * scale              # the point on the circle a2 (or the point itself)
    dx = xs / q + shift - xs
    dy = ys * q - ys
    return x + weight * dx, y + weight * dy


@dataclass
class Mesh:
    """The scikit-fem mesh and the reference grid it came from."""

    skfem: object
    grid: Grid
    mediums: list[Medium]
    rigid: bool = True           # the outer boundary: no slip (else traction-free)


def build_mesh(mediums: list[Medium], refine: float = 1.0, eccentricity: float = 0.0,
               ellipticity: float = 1.0, rigid: bool = True) -> Mesh:
    """Isoparametric P2 mesh (skfem.MeshTri2): edge midpoints placed at the mean (r, theta) of their
    ends, then everything mapped by :func:`geometry_map`, so the circles are curved edges."""
    from skfem import MeshTri, MeshTri2

    outer = _check_geometry(mediums, eccentricity, ellipticity)
    g = polar_grid(mediums, refine)
    xv, yv = g.r * np.cos(g.theta), g.r * np.sin(g.theta)
    lin = MeshTri(np.vstack([xv, yv]), g.t, validate=False)
    a, b = lin.facets
    ta, tb = g.theta[a], g.theta[b]
    ta = np.where(g.r[a] == 0.0, tb, ta)
    tb = np.where(g.r[b] == 0.0, ta, tb)
    dth = np.angle(np.exp(1j * (tb - ta)))
    rm, thm = 0.5 * (g.r[a] + g.r[b]), ta + 0.5 * dth
    rr = np.concatenate([g.r, rm])
    xx = np.concatenate([xv, rm * np.cos(thm)])
    yy = np.concatenate([yv, rm * np.sin(thm)])
    X, Y = geometry_map(xx, yy, rr, mediums, eccentricity, ellipticity, outer)
    mesh = MeshTri2(np.vstack([X, Y]), g.t, validate=False)
    if not np.array_equal(mesh.facets, lin.facets):     # pragma: no cover - skfem internals
        raise AssertionError("facet order of MeshTri2 differs from MeshTri")
    return Mesh(mesh, g, mediums, rigid)


# ---------------------------------------------------------------------------------------------
# assembly: the linear pencil A x = s B x
# ---------------------------------------------------------------------------------------------

@dataclass
class Pencil:
    A: sp.csc_matrix
    B: sp.csc_matrix
    nw: int                      # velocity unknowns (free dofs of w) come first
    w_dofs: np.ndarray           # their global P2 dof numbers
    nodal: np.ndarray            # (2, n_vertices) global dof of w_x, w_y at each vertex
    n_global: int                # P2 vector dofs of the whole mesh
    size: int
    xy: np.ndarray               # (2, size) location of every unknown (for the ordering)


def assemble(mesh: Mesh) -> Pencil:
    """The pencil of the module docstring on the mesh (rigid wall: w = u = 0 there)."""
    from skfem import Basis, ElementTriP1, ElementTriP2, ElementVector, asm

    mass, elastic, divergence, pmass = _forms()
    m = mesh.skfem
    ev, ep = ElementVector(ElementTriP2()), ElementTriP1()
    full = Basis(m, ev, intorder=INTORDER)
    N = full.N
    nv = int(m.t.max()) + 1
    Kw = sp.csr_matrix((N, N))
    Mw = sp.csr_matrix((N, N))
    Ks = sp.csr_matrix((N, N))
    Ms = sp.csr_matrix((N, N))
    Bd = sp.csr_matrix((nv, N))
    Mp = sp.csr_matrix((nv, nv))
    solid_dofs, fluid_vertices = [], []
    for i, med in enumerate(mesh.mediums):
        elems = np.nonzero(mesh.grid.layer == i)[0]
        if elems.size == 0:
            continue
        bu = Basis(m, ev, elements=elems, intorder=INTORDER)
        Mw = Mw + med.rho * asm(mass, bu)
        if med.solid:
            Ks = Ks + asm(elastic, bu, lam=med.lam, mu=med.mu)
            Ms = Ms + asm(mass, bu)
            solid_dofs.append(np.unique(bu.element_dofs))
        else:
            Kw = Kw + asm(elastic, bu, lam=-2.0 / 3.0 * med.eta, mu=med.eta)
            bp = Basis(m, ep, elements=elems, intorder=INTORDER)
            Bd = Bd + asm(divergence, bu, bp)
            if med.inv_kappa:
                Mp = Mp + med.inv_kappa * asm(pmass, bp)
            fluid_vertices.append(np.unique(m.t[:, elems]))
    boundary = m.boundary_facets()
    r_wall = mesh.mediums[-1].r_out             # the outermost circle is never mapped
    ends = np.hypot(*m.doflocs[:, m.facets[:, boundary]])      # (2 ends, facets) radii
    wall = boundary[(ends > r_wall * (1 - 1e-9)).all(axis=0)]
    fixed = full.get_dofs(wall).all() if mesh.rigid else np.zeros(0, int)
    w_dofs = np.setdiff1d(np.arange(N), fixed)
    u_dofs = np.setdiff1d(np.unique(np.concatenate(solid_dofs)) if solid_dofs else np.zeros(0, int), fixed)
    p_dofs = np.unique(np.concatenate(fluid_vertices)) if fluid_vertices else np.zeros(0, int)
    W, P, U = (sp.csr_matrix((np.ones(d.size), (np.arange(d.size), d)), shape=(d.size, n))
               for d, n in ((w_dofs, N), (p_dofs, nv), (u_dofs, N)))
    Bwp = P @ Bd @ W.T                           # (q, div w)
    A = sp.bmat([[W @ Kw @ W.T, -Bwp.T, W @ Ks @ U.T],
                 [-Bwp, None, None],
                 [U @ Ms @ W.T, None, None]], format="csc")
    Bm = sp.bmat([[-(W @ Mw @ W.T), None, None],
                  [None, P @ Mp @ P.T, None],
                  [None, None, U @ Ms @ U.T]], format="csc")
    size = A.shape[0]
    A = A + sp.csc_matrix((size, size))          # make sure the shapes/blocks are complete
    xy = np.hstack([full.doflocs[:, w_dofs], m.doflocs[:, p_dofs], full.doflocs[:, u_dofs]])
    return Pencil(A.tocsc(), Bm.tocsc(), w_dofs.size, w_dofs, full.nodal_dofs, N, size, xy)


# ---------------------------------------------------------------------------------------------
# eigen-solve and labelling
# ---------------------------------------------------------------------------------------------

def shift_invert(pencil: Pencil, sigma: complex, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k eigenvalues s of A x = s B x nearest sigma and their vectors (one sparse LU)."""
    real = abs(complex(sigma).imag) == 0.0
    dtype = float if real else complex
    shifted = (pencil.A - (sigma.real if real else sigma) * pencil.B).astype(dtype).tocsc()
    lu = spla.splu(shifted, permc_spec="COLAMD")
    B = pencil.B.astype(dtype)
    op = spla.LinearOperator(shifted.shape, matvec=lambda x: lu.solve(B @ x), dtype=dtype)
    k = min(k, pencil.size - 2)
    ncv = min(pencil.size - 1, max(2 * k + 1, 20))
    theta, vecs = spla.eigs(op, k=k, which="LM", ncv=ncv, tol=1e-12, maxiter=2000)
    return sigma + 1.0 / theta, vecs


def label(mesh: Mesh, pencil: Pencil, vec: np.ndarray) -> tuple[int, float]:
    """(dominant |n|, its share of the r dr-weighted circumferential energy) of the velocity."""
    g = mesh.grid
    w = np.zeros(pencil.n_global, dtype=complex)
    w[pencil.w_dofs] = vec[:pencil.nw]
    wx, wy = w[pencil.nodal[0]], w[pencil.nodal[1]]
    energy = np.zeros(max(c[1] for c in g.circles) // 2 + 1)
    radii = np.array([c[2] for c in g.circles])
    dr = np.gradient(radii) if radii.size > 1 else np.ones(1)
    for (start, count, rad), d in zip(g.circles, dr):
        th = g.theta[start:start + count]
        x, y = wx[start:start + count], wy[start:start + count]
        wr = x * np.cos(th) + y * np.sin(th)
        wt = -x * np.sin(th) + y * np.cos(th)
        spec = (np.abs(np.fft.fft(wr)) ** 2 + np.abs(np.fft.fft(wt)) ** 2) / count**2
        k = np.arange(count)
        nabs = np.minimum(k, count - k)
        energy[:count // 2 + 1] += np.bincount(nabs, weights=spec, minlength=count // 2 + 1) * rad * abs(d)
    total = energy.sum()
    if total == 0:
        return 0, 0.0
    n = int(np.argmax(energy))
    return n, float(energy[n] / total)


# ---------------------------------------------------------------------------------------------
# the public API
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FemMode:
    """One finite-element eigenfrequency.  ``Omega`` = omega L^2/nu (nondimensional), ``omega``
    rad/s, ``n`` the dominant circumferential number, ``n_purity`` its energy share (1: pure),
    ``multiplicity`` 2 for a degenerate +-n pair."""

    n: int
    index: int
    Omega: complex
    omega: complex
    kind: str
    damping_ratio: float
    n_purity: float
    multiplicity: int
    residual: float

    @property
    def abs_nd(self) -> float:
        return abs(self.Omega)

    @property
    def frequency_hz(self) -> float:
        return self.omega.real / (2 * math.pi)

    def as_dict(self) -> dict:
        """The fields of :meth:`solver.modes.Mode.as_dict` plus n_purity and multiplicity."""
        return {"n": self.n, "index": self.index,
                "omega_re": self.omega.real, "omega_im": self.omega.imag,
                "omega_nd_re": self.Omega.real, "omega_nd_im": self.Omega.imag,
                "abs_nd": self.abs_nd, "frequency_hz": self.frequency_hz,
                "kind": self.kind, "damping_ratio": self.damping_ratio,
                "residual": self.residual, "certified": False, "error_estimate": None,
                "precision": "fem-P2", "omega_nd_digits": "",
                "n_purity": self.n_purity, "multiplicity": self.multiplicity}


@dataclass
class FemResult:
    """Modes nearest the target (sorted by |Omega - target|, or by |Omega| without a target)."""

    modes: list[FemMode]
    dof: int
    elements: int
    timing_s: float
    target: complex | None
    case: str
    vessel: str
    eccentricity: float
    ellipticity: float
    refine: float

    def with_n(self, n: int) -> list[FemMode]:
        return [m for m in self.modes if m.n == n]


def _kind(Omega: complex) -> str:
    a = abs(Omega)
    if abs(Omega.real) <= 1e-7 * a:
        return "overdamped"
    if abs(Omega.imag) <= 1e-7 * a:
        return "undamped"
    return "oscillatory"


def _check_options(count: int, target, refine: float) -> None:
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= 200:
        raise FemError(f"count must be an integer between 1 and 200 (got {count!r})")
    if isinstance(refine, bool) or not isinstance(refine, (int, float)) or not 0.25 <= refine <= 8:
        raise FemError(f"refine must be a number between 0.25 and 8 (got {refine!r})")
    if target is not None:
        try:
            z = complex(target)
        except (TypeError, ValueError):
            raise FemError(f"target must be a complex number (got {target!r})") from None
        if not (math.isfinite(z.real) and math.isfinite(z.imag)):
            raise FemError(f"target must be finite (got {target!r})")
        if z.imag < 0:
            raise FemError(f"target must have Im Omega >= 0 (a decaying mode; got {target!r})")


def fem_modes(config: Stack | Parameters, *args, count: int = 6, target: complex | None = None,
              refine: float = 1.0, eccentricity: float = 0.0, ellipticity: float = 1.0) -> FemResult:
    """The ``count`` modes nearest ``target`` (nondimensional Omega = omega T; None: the lowest
    |Omega|) of a stack, ``fem_modes(stack, ...)``, or of the paper's configurations,
    ``fem_modes(params, case, vessel, ...)``.  See the module docstring for the model, the
    geometry options (``eccentricity`` e/gap, ``ellipticity`` b/a) and the labelling.  ``refine``
    scales the element counts per direction (element size ~ 1/refine)."""
    stack, _, case, vessel = configuration(config, args, ())
    _check_options(count, target, refine)
    t0 = time.perf_counter()
    mediums = media(stack)
    mesh = build_mesh(mediums, refine, float(eccentricity), float(ellipticity),
                      stack.outer_boundary == "rigid")
    pencil = assemble(mesh)
    # s = j Omega; without a target shift just right of 0 (no physical root has Re s > 0)
    sigma = 1j * complex(target) if target is not None else 0.05
    if target is not None and complex(target).real == 0.0:
        sigma = complex(-complex(target).imag, 0.0)            # overdamped target: real arithmetic
    statics = 3 * len(stack.indices("solid")) + len(stack.indices("fluid")) + 3
    k = 2 * count + 6 + (statics if target is None else 2)
    s, vecs = shift_invert(pencil, complex(sigma), k)
    Omega = -1j * s
    keep = [i for i in range(s.size)
            if abs(Omega[i]) > ZERO_TOL and Omega[i].imag >= -1e-8 * abs(Omega[i])
            and Omega[i].real >= -1e-8 * abs(Omega[i])]
    found = []
    for i in keep:
        n, purity = label(mesh, pencil, vecs[:, i])
        x = vecs[:, i]
        res = np.linalg.norm(pencil.A @ x - s[i] * (pencil.B @ x)) / np.linalg.norm(x)
        found.append([complex(Omega[i]), n, purity, 1, float(res)])
    found.sort(key=lambda f: abs(f[0]))
    merged: list[list] = []
    for f in found:                                           # a +-n pair: one mode, multiplicity 2
        twin = next((g for g in merged if g[1] == f[1] and g[3] == 1
                     and abs(g[0] - f[0]) <= PAIR_RTOL * abs(f[0])), None)
        if twin is not None and f[1] > 0:
            twin[3] = 2
        else:
            merged.append(f)
    ref = complex(target) if target is not None else 0.0
    merged.sort(key=lambda f: abs(f[0] - ref))
    merged = merged[:count]
    T = stack.time_scale
    modes, seen = [], {}
    for f in sorted(merged, key=lambda f: (f[1], abs(f[0]))):
        Om = f[0]
        idx = seen.get(f[1], 0)
        seen[f[1]] = idx + 1
        modes.append(FemMode(f[1], idx, Om, Om / T, _kind(Om), Om.imag / abs(Om), f[2], f[3], f[4]))
    modes.sort(key=lambda m: abs(m.Omega - ref))
    return FemResult(modes, pencil.size, mesh.skfem.t.shape[1], time.perf_counter() - t0,
                     None if target is None else complex(target), case, vessel,
                     float(eccentricity), float(ellipticity), float(refine))
