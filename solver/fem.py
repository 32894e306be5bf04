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
near the target.  The LU (SuperLU) is taken in a nested-dissection order computed here from the
mesh (recursive median cuts in the grid's index coordinates, pressures last in every piece, rows
and columns scaled to unit maxima, a diagonal pivot kept unless below 1 % of its column): about
15 % less fill and half the factorisation time of SuperLU's own COLAMD order on these thin annuli
(outer n = 6, 103k unknowns: fill 7.3e7 -> 6.4e7, 12.2 s -> 6.1 s + 1.2 s ordering).
Rigid wall: w = u = 0 (no slip); free surface and bore: natural (no traction).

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

Resolution: ``refine`` scales every element count.  Without ``n_hint`` the mesh has 96 refine
angular cells; with ``n_hint`` = n (the circumferential number wanted) it has 20 (n + 8) refine
(the eigenvalue error of mode n goes like ((n + 8)/m)^4: the thin ring's bending needs angular
resolution even at n = 2), 12 elements per 0.1 L through the solids, 9 per L across the outer
fluid and 12 per L in the core: every Table 2 root within 1e-4 at refine 1 (docs/fem.md).

Fields (``fem_modes(..., fields=True)``, :meth:`FemResult.field`): the quantities of
:data:`FIELD_QUANTITIES` on the Cartesian grid of :meth:`solver.fields.ModeShape.grid` (same names,
SI units, regions, NaN outside a quantity's layers, and the same normalisation: the first solid's
largest radial displacement is the amplitude, real and positive at theta = 0, or pi/2n for the sin
member).  Every mesh is mirror-symmetric in y, so the reflection R (:class:`Mirror`) commutes with
the pencil: a degenerate pair's eigenspace is split into its R-even ('cos', u_r ~ cos n theta) and
R-odd ('sin') members, and a split mode (eccentric along x, elliptic) is labelled by its parity
(``FemMode.member``).  The sample points are located in the curved elements by Newton's method on
the isoparametric map; the values and gradients are the P2 / P1 functions there (vorticity = the
curl of the P2 velocity, O(h^2); velocity O(h^3); measured against the exact fields in docs/fem.md).

Limitations: no error estimate (``error_estimate`` is None, ``certified`` False); modes of |n|
beyond ~ m/8 (m angular cells) are not resolved;
the eccentric mesh map assumes the stack's first solid has a fluid layer outside it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import budget
from .params import Parameters
from .stack import Stack, configuration, inertial_scales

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
#: with a known circumferential number n (``n_hint``): angular cells ANGULAR_PER_N (n + ANGULAR_SHIFT)
#: refine, radial elements per 0.1 L of solid / per L of fluid annulus / per L of core
ANGULAR_PER_N = 20
ANGULAR_SHIFT = 8
SOLID_PER_TENTH_N = 12
FLUID_PER_L_N = 9
CORE_PER_L_N = 12
#: nested dissection: pieces of at most this many unknowns are not cut further; SuperLU's
#: threshold for keeping the diagonal pivot (small: keep the fill-reducing order)
ND_LEAF = 64
PIVOT_THRESHOLD = 0.01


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
    L, T, rho_ref, S = inertial_scales(stack)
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


def _angular_count(refine: float, n_hint: int | None = None) -> int:
    """Angular cells: N_THETA refine, or with a known circumferential number n the count
    ANGULAR_PER_N (n + ANGULAR_SHIFT) refine (the error of mode n grows like ((n + 8)/m)^4);
    a multiple of 16 either way (the mirror symmetries and the core's halvings)."""
    if n_hint is None:
        return 16 * math.ceil(N_THETA * refine / 16)
    return 16 * max(2, math.ceil(ANGULAR_PER_N * (n_hint + ANGULAR_SHIFT) * refine / 16))


def _radii(mediums: list[Medium], refine: float, n_hint: int | None = None) -> list[np.ndarray]:
    """Radial nodes of each layer (both ends included, the core's without r = 0).  With a known
    circumferential number n the counts ``*_N`` (more elements through the thin ring)."""
    out = []
    for m in mediums:
        width = m.r_out - m.r_in
        if m.solid:
            per = SOLID_PER_TENTH if n_hint is None else SOLID_PER_TENTH_N
            k = max(2, math.ceil(per * width / 0.1 * refine))
            x = np.linspace(0.0, 1.0, k + 1)
            out.append(m.r_in + width * x)
        elif m.r_in == 0.0:
            per = CORE_PER_L if n_hint is None else CORE_PER_L_N
            k = max(6, math.ceil(per * width * refine))
            x = np.sin(0.5 * np.pi * np.arange(1, k + 1) / k)    # clustered at r_out
            out.append(width * x)
        else:
            per = FLUID_PER_L if n_hint is None else FLUID_PER_L_N
            k = max(6, math.ceil(per * width * refine))
            x = 0.5 * (1.0 - np.cos(np.pi * np.arange(k + 1) / k))   # clustered at both ends
            out.append(m.r_in + width * x)
    return out


def polar_grid(mediums: list[Medium], refine: float, n_hint: int | None = None) -> Grid:
    """Rings of vertices, quads between equal rings split by alternating diagonals, 1:2 transition
    cells where the core's angular count halves, a fan at the centre."""
    m_out = _angular_count(refine, n_hint)
    layer_radii = _radii(mediums, refine, n_hint)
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
    ref_r: np.ndarray | None = None       # reference (r, theta) of every P2 point: vertices,
    ref_theta: np.ndarray | None = None   # then edge midpoints (for the ordering)
    eccentricity: float = 0.0
    ellipticity: float = 1.0


def build_mesh(mediums: list[Medium], refine: float = 1.0, eccentricity: float = 0.0,
               ellipticity: float = 1.0, rigid: bool = True, n_hint: int | None = None) -> Mesh:
    """Isoparametric P2 mesh (skfem.MeshTri2): edge midpoints placed at the mean (r, theta) of their
    ends, then everything mapped by :func:`geometry_map`, so the circles are curved edges."""
    from skfem import MeshTri, MeshTri2

    outer = _check_geometry(mediums, eccentricity, ellipticity)
    g = polar_grid(mediums, refine, n_hint)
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
    return Mesh(mesh, g, mediums, rigid, rr, np.concatenate([g.theta, thm]), eccentricity, ellipticity)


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
    xy: np.ndarray               # (2, size) location of every unknown
    logical: np.ndarray          # (2, size) its place on the reference grid (for the ordering)
    n_pressure: int              # pressure unknowns (after the velocities)
    p_dofs: np.ndarray           # their vertices
    dof_point: np.ndarray        # (n_global,) the P2 point of every vector dof (vertex k, or nv + facet)
    dof_comp: np.ndarray         # (n_global,) its component (0: x, 1: y)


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
    node, comp = dof_points(full, nv)
    points = np.concatenate([node[w_dofs], p_dofs, node[u_dofs]])
    logical = _logical(mesh, points)
    return Pencil(A.tocsc(), Bm.tocsc(), w_dofs.size, w_dofs, full.nodal_dofs, N, size, xy, logical,
                  p_dofs.size, p_dofs, node, comp)


def dof_points(basis, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """(P2 point, component) of every dof of a vector P2 basis: point k < nv is vertex k, nv + f the
    midpoint of facet f (the order of ``MeshTri2.doflocs``); component 0 is x, 1 is y."""
    node = np.empty(basis.N, int)
    comp = np.empty(basis.N, int)
    for c in range(2):
        node[basis.nodal_dofs[c]] = np.arange(nv)
        node[basis.facet_dofs[c]] = nv + np.arange(basis.facet_dofs.shape[1])
        comp[basis.nodal_dofs[c]] = comp[basis.facet_dofs[c]] = c
    return node, comp


def _logical(mesh: Mesh, points: np.ndarray) -> np.ndarray:
    """Coordinates of P2 points on which the mesh is about uniform: the circle of points number i
    (inside out) at radius R0 + i, R0 = (points on the outer circle)/(2 pi), at its reference angle.
    The nested dissection cuts in these coordinates, i.e. by counts of unknowns, not by length."""
    radii, ring = np.unique(np.round(mesh.ref_r, 12), return_inverse=True)
    outer = np.count_nonzero(ring == radii.size - 1)
    R = outer / (2 * np.pi) + ring[points]
    th = mesh.ref_theta[points]
    return np.vstack([R * np.cos(th), R * np.sin(th)])


def nested_dissection(matrix: sp.spmatrix, coords: np.ndarray, late: np.ndarray | None = None,
                      leaf: int = ND_LEAF) -> np.ndarray:
    """A fill-reducing symmetric ordering: recursive bisection of the unknowns at the median of
    their principal axis (``coords``), each cut's vertex separator (the unknowns of one side coupled
    to the other) numbered after both halves; inside each piece the ``late`` unknowns (the
    pressures, whose diagonal is ~0) last.  Returns the permutation (new -> old)."""
    late = np.zeros(matrix.shape[0], bool) if late is None else late
    G = (abs(matrix) + abs(matrix).T).tocsr()
    G.data[:] = 1.0
    order: list[np.ndarray] = []
    pending: list[tuple[np.ndarray, bool]] = [(np.arange(matrix.shape[0]), False)]
    while pending:                              # post-order without recursion
        idx, split = pending.pop()
        if split or idx.size <= leaf:
            order.append(idx[np.argsort(late[idx], kind="stable")])
            continue
        c = coords[:, idx] - coords[:, idx].mean(axis=1, keepdims=True)
        axis = np.linalg.eigh(c @ c.T)[1][:, -1]
        proj = axis @ c
        left = proj <= np.median(proj)
        if left.all() or not left.any():
            order.append(idx[np.argsort(late[idx], kind="stable")])
            continue
        touch = (G[idx][:, idx] @ (~left).astype(float)) > 0
        sep = left & touch
        pending += [(idx[sep], True), (idx[~left], False), (idx[left & ~sep], False)]
    return np.concatenate(order)


# ---------------------------------------------------------------------------------------------
# eigen-solve and labelling
# ---------------------------------------------------------------------------------------------

def shift_invert(pencil: Pencil, sigma: complex, k: int,
                 ncv: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The k eigenvalues s of A x = s B x nearest sigma and their vectors: one sparse LU of
    A - sigma B, symmetrically scaled (unit row maxima) and in the nested-dissection order of
    :func:`nested_dissection` (pressures last in each piece), SuperLU pivoting only when a
    diagonal pivot is below PIVOT_THRESHOLD of its column."""
    real = abs(complex(sigma).imag) == 0.0
    dtype = float if real else complex
    shifted = (pencil.A - (sigma.real if real else sigma) * pencil.B).astype(dtype).tocsc()
    late = np.zeros(pencil.size, bool)
    late[pencil.nw:pencil.nw + pencil.n_pressure] = True
    perm = nested_dissection(shifted, pencil.logical, late)
    d = 1.0 / np.sqrt(abs(shifted).tocsr().max(axis=1).toarray().ravel())
    scaled = (sp.diags(d) @ shifted @ sp.diags(d)).tocsc()
    budget.check()
    lu = spla.splu(scaled[perm][:, perm].tocsc(), permc_spec="NATURAL",
                   diag_pivot_thresh=PIVOT_THRESHOLD, options={"SymmetricMode": True})
    budget.check()
    B = pencil.B.astype(dtype).tocsr()

    def matvec(x):
        budget.check()
        y = np.empty(pencil.size, dtype=dtype)
        y[perm] = lu.solve((d * (B @ x))[perm])
        return d * y

    op = spla.LinearOperator(shifted.shape, matvec=matvec, dtype=dtype)
    k = min(k, pencil.size - 2)
    ncv = min(pencil.size - 1, max(2 * k + 1, 20) if ncv is None else ncv)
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
    ``multiplicity`` 2 for a degenerate +-n pair.  ``member``: the symmetry of the eigenvector under
    the mirror y -> -y (:class:`Mirror`): 'cos' (y-even, u_r ~ cos n theta), 'sin' (y-odd), 'pair'
    (a degenerate pair: both members) or 'mixed' (neither: a lone member of an unmerged pair)."""

    n: int
    index: int
    Omega: complex
    omega: complex
    kind: str
    damping_ratio: float
    n_purity: float
    multiplicity: int
    residual: float
    member: str = ""

    @property
    def abs_nd(self) -> float:
        return abs(self.Omega)

    @property
    def frequency_hz(self) -> float:
        return self.omega.real / (2 * math.pi)

    def as_dict(self) -> dict:
        """The fields of :meth:`solver.modes.Mode.as_dict` plus n_purity, multiplicity and member."""
        return {"n": self.n, "index": self.index,
                "omega_re": self.omega.real, "omega_im": self.omega.imag,
                "omega_nd_re": self.Omega.real, "omega_nd_im": self.Omega.imag,
                "abs_nd": self.abs_nd, "frequency_hz": self.frequency_hz,
                "kind": self.kind, "damping_ratio": self.damping_ratio,
                "residual": self.residual, "certified": False, "error_estimate": None,
                "precision": "fem-P2", "omega_nd_digits": "",
                "n_purity": self.n_purity, "multiplicity": self.multiplicity, "member": self.member}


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
    shapes: list[list[FemShape]] | None = field(default=None, repr=False)
    space: FieldSpace | None = field(default=None, repr=False)

    def with_n(self, n: int) -> list[FemMode]:
        return [m for m in self.modes if m.n == n]

    def without_fields(self) -> FemResult:
        """The same result without the mesh and the eigenvectors (small, e.g. to send)."""
        return replace(self, shapes=None, space=None)

    def position(self, mode: FemMode | int) -> int:
        """The index in ``modes`` of a mode given as itself or as its index."""
        if isinstance(mode, FemMode):
            for i, m in enumerate(self.modes):
                if m is mode or m == mode:
                    return i
            raise FemError(f"mode must be one of this result's modes (got n={mode.n}, "
                           f"Omega={mode.Omega:.6g})")
        count = len(self.modes)
        if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)) or not 0 <= mode < count:
            raise FemError(f"mode must be a FemMode of this result or a position 0..{count - 1} "
                           f"(got {mode!r})")
        return int(mode)

    def members(self, mode: FemMode | int) -> list[str]:
        """The members whose fields are kept: ['cos', 'sin'] for a degenerate pair, else the mode's
        own ('cos', 'sin' or 'mixed')."""
        return [sh.member for sh in self._shapes(mode)]

    def _shapes(self, mode: FemMode | int) -> list[FemShape]:
        if self.shapes is None or self.space is None:
            raise FemError("fields were not kept: call fem_modes(..., fields=True)")
        return self.shapes[self.position(mode)]

    def shape(self, mode: FemMode | int, member: str | None = None) -> FemShape:
        """One member of a mode (None: the first, 'cos' for a pair)."""
        shapes = self._shapes(mode)
        if member is None:
            return shapes[0]
        names = [sh.member for sh in shapes]
        if member not in names:
            raise FemError(f"member must be one of {', '.join(names)} for this mode (got {member!r})")
        return shapes[names.index(member)]

    def field(self, mode: FemMode | int, quantity: str, size: int = 200, phase: float | None = None,
              member: str | None = None, amplitude: float | None = None):
        """``quantity`` of a mode (a FemMode of ``modes`` or its position) on a size x size grid over
        the vessel, a :class:`solver.fields.Grid` with the exact shapes' contract (x, y in m,
        region = layer index or -1, values NaN outside the quantity's layers, SI units for
        ``amplitude`` m, default :data:`solver.fields.AMPLITUDE`): see :func:`sample`.  ``member``
        'cos' / 'sin' picks one member of a degenerate pair."""
        from .fields import AMPLITUDE

        if quantity not in FIELD_QUANTITIES:
            raise FemError(f"quantity must be one of {', '.join(FIELD_QUANTITIES)} (got {quantity!r})")
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 8 <= size <= 2000:
            raise FemError(f"size must be an integer between 8 and 2000 (got {size!r})")
        fem_mode = self.modes[self.position(mode)]
        if phase is not None:
            if not math.isfinite(phase):
                raise FemError(f"phase must be a finite number of radians (got {phase!r})")
            if fem_mode.kind == "overdamped" and phase != 0.0:
                raise FemError("phase: an overdamped mode does not oscillate: it has no phase (use phase 0)")
        A = AMPLITUDE if amplitude is None else float(amplitude)
        if not A > 0:
            raise FemError(f"amplitude must be positive (got {amplitude!r})")
        return sample(self.space, self.shape(mode, member), quantity, int(size), phase, A)

    def outlines(self, mode: FemMode | int, member: str | None = None, scale: float = 0.1,
                 phase: float = 0.0) -> dict[str, tuple]:
        """The deformed surfaces of the solids and the vessel wall (m): :func:`outlines`."""
        return outlines(self.space, self.shape(mode, member), scale, phase)


def _kind(Omega: complex) -> str:
    a = abs(Omega)
    if abs(Omega.real) <= 1e-7 * a:
        return "overdamped"
    if abs(Omega.imag) <= 1e-7 * a:
        return "undamped"
    return "oscillatory"


def _check_options(count: int, target, refine: float, n_hint: int | None = None) -> None:
    if n_hint is not None and (isinstance(n_hint, bool) or not isinstance(n_hint, (int, np.integer))
                               or not 0 <= n_hint <= 200):
        raise FemError(f"n_hint must be None or an integer between 0 and 200 (got {n_hint!r})")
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
              refine: float = 1.0, eccentricity: float = 0.0, ellipticity: float = 1.0,
              n_hint: int | None = None, fields: bool = False) -> FemResult:
    """The ``count`` modes nearest ``target`` (nondimensional Omega = omega T; None: the lowest
    |Omega|) of a stack, ``fem_modes(stack, ...)``, or of the paper's configurations,
    ``fem_modes(params, case, vessel, ...)``.  See the module docstring for the model, the
    geometry options (``eccentricity`` e/gap, ``ellipticity`` b/a) and the labelling.  ``refine``
    scales the element counts per direction (element size ~ 1/refine).  ``n_hint``: the
    circumferential number wanted, if known; the mesh is then sized for it (angular cells
    ANGULAR_PER_N (n + ANGULAR_SHIFT) refine, more elements through the ring), which at refine 1
    puts every Table 2 root within 1e-4 (docs/fem.md).  Under :func:`solver.budget.time_limit`
    the run stops with ComputationTimeout between phases (mesh, assembly, LU, Arnoldi steps).
    ``fields``: keep the mesh and the normalised eigenvectors of the modes returned, for
    :meth:`FemResult.field` (a degenerate pair as its cos and sin members)."""
    stack, _, case, vessel = configuration(config, args, ())
    _check_options(count, target, refine, n_hint)
    t0 = time.perf_counter()
    budget.check()
    mediums = media(stack)
    mesh = build_mesh(mediums, refine, float(eccentricity), float(ellipticity),
                      stack.outer_boundary == "rigid", n_hint)
    budget.check()                                            # phase boundaries: a time limit
    pencil = assemble(mesh)                                   # stops the run between phases
    budget.check()
    # s = j Omega; without a target shift just right of 0 (no physical root has Re s > 0)
    sigma = 1j * complex(target) if target is not None else 0.05
    if target is not None and complex(target).real == 0.0:
        sigma = complex(-complex(target).imag, 0.0)            # overdamped target: real arithmetic
    statics = 3 * len(stack.indices("solid")) + len(stack.indices("fluid")) + 3
    # a target: the 2 count roots nearest it (a +-n pair is two); more would cost Arnoldi steps on
    # roots further out (measured: 9 solves for k = 2, ~50 for k = 4 at the same shift)
    k = 2 * count if target is not None else 2 * count + 6 + statics
    s, vecs = shift_invert(pencil, complex(sigma), k, ncv=None if target is None else max(2 * k + 4, 8))
    budget.check()
    Omega = -1j * s
    keep = [i for i in range(s.size)
            if abs(Omega[i]) > ZERO_TOL and Omega[i].imag >= -1e-8 * abs(Omega[i])
            and Omega[i].real >= -1e-8 * abs(Omega[i])]
    found = []
    for i in keep:
        budget.check()
        n, purity = label(mesh, pencil, vecs[:, i])
        x = vecs[:, i]
        res = np.linalg.norm(pencil.A @ x - s[i] * (pencil.B @ x)) / np.linalg.norm(x)
        found.append([complex(Omega[i]), n, purity, 1, float(res), [i]])
    found.sort(key=lambda f: abs(f[0]))
    merged: list[list] = []
    for f in found:                                           # a +-n pair: one mode, multiplicity 2
        twin = next((g for g in merged if g[1] == f[1] and g[3] == 1
                     and abs(g[0] - f[0]) <= PAIR_RTOL * abs(f[0])), None)
        if twin is not None and f[1] > 0:
            twin[3] = 2
            twin[5] += f[5]
        else:
            merged.append(f)
    ref = complex(target) if target is not None else 0.0
    merged.sort(key=lambda f: abs(f[0] - ref))
    merged = merged[:count]
    T = stack.time_scale
    mirror = mirror_map(mesh, pencil)
    space = field_space(stack, mesh, pencil) if fields else None
    out, seen = [], {}
    for f in sorted(merged, key=lambda f: (f[1], abs(f[0]))):
        budget.check()
        Om = f[0]
        idx = seen.get(f[1], 0)
        seen[f[1]] = idx + 1
        vectors = [global_fields(pencil, vecs[:, i]) for i in f[5]]
        members = split_members(mirror, vectors) if fields or len(vectors) == 1 else []
        name = "pair" if len(vectors) == 2 else members[0][0]
        mode = FemMode(f[1], idx, Om, Om / T, _kind(Om), Om.imag / abs(Om), f[2], f[3], f[4], name)
        shapes = [normalise(space, mem, f[1], 1j * Om, w, p) for mem, w, p in members] if fields else None
        out.append((mode, shapes))
    out.sort(key=lambda ms: abs(ms[0].Omega - ref))
    return FemResult([m for m, _ in out], pencil.size, mesh.skfem.t.shape[1], time.perf_counter() - t0,
                     None if target is None else complex(target), case, vessel,
                     float(eccentricity), float(ellipticity), float(refine),
                     [sh for _, sh in out] if fields else None, space)


# ---------------------------------------------------------------------------------------------
# fields of the modes (fem_modes(..., fields=True))
# ---------------------------------------------------------------------------------------------

#: the quantities of :data:`solver.fields.QUANTITIES` the finite elements give: same names, SI
#: units, layers (NaN elsewhere) and normalisation as the exact mode shapes
FIELD_QUANTITIES = ("velocity_x", "velocity_y", "velocity_r", "velocity_theta", "speed",
                    "displacement_x", "displacement_y", "displacement_r", "displacement_theta",
                    "displacement", "vorticity", "dilatation", "pressure")
#: a single eigenvector whose mirror parity is within this of +-1 is a cos (y-even) or sin (y-odd)
#: member; otherwise 'mixed' (a lone member of a pair that did not merge)
PARITY_TOL = 1e-3
#: the phase reference: among the points whose |u_r| is within this fraction of the largest, the
#: one nearest the member's angle (0 for cos, pi/2n for sin), as the exact shapes have it
REFERENCE_RTOL = 1e-2
#: candidates (nearest element centres) tried per sample point, then the wider second round
LOCATE_CANDIDATES = (8, 32)
#: Newton steps of the inverse isoparametric map (the P2 triangles are nearly affine)
NEWTON_STEPS = 6


@dataclass
class Mirror:
    """The reflection y -> -y on the finite-element functions, (R w)(x, y) = (w_x, -w_y)(x, -y) and
    (R p)(x, y) = p(x, -y), as a signed permutation of the global P2 velocity dofs and of the
    vertices.  The polar mesh and its eccentric (along x) and elliptic maps are mirror-symmetric, so
    R commutes with the pencil: a cos n theta member is R-even, a sin n theta member R-odd."""

    dof: np.ndarray
    sign: np.ndarray
    vertex: np.ndarray

    def velocity(self, w: np.ndarray) -> np.ndarray:
        """R applied to global velocity dof vectors (N,) or (N, k)."""
        return self.sign.reshape(-1, *(1,) * (w.ndim - 1)) * w[self.dof]

    def pressure(self, p: np.ndarray) -> np.ndarray:
        return p[self.vertex]


def dof_table(pencil: Pencil, points: int) -> np.ndarray:
    """(2, points): the global dof of w_x and w_y at every P2 point."""
    table = np.full((2, points), -1, int)
    table[pencil.dof_comp, pencil.dof_point] = np.arange(pencil.n_global)
    return table


def mirror_map(mesh: Mesh, pencil: Pencil) -> Mirror:
    """The :class:`Mirror` of the mesh's P2 points (matched to 1e-9 of the domain's size)."""
    from scipy.spatial import cKDTree

    pts = mesh.skfem.doflocs
    dist, image = cKDTree(pts.T).query(np.vstack([pts[0], -pts[1]]).T)
    if dist.max() > 1e-9 * np.abs(pts).max():       # pragma: no cover - construction guarantees it
        raise AssertionError(f"the mesh is not mirror-symmetric in y (a point misses by {dist.max():.2g})")
    table = dof_table(pencil, pts.shape[1])
    dof = table[pencil.dof_comp, image[pencil.dof_point]]
    nv = pencil.nodal.shape[1]
    return Mirror(dof, np.where(pencil.dof_comp == 0, 1.0, -1.0), image[:nv])


def global_fields(pencil: Pencil, vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w on every P2 vector dof, p on every vertex) of an eigenvector (zero where fixed / solid)."""
    w = np.zeros(pencil.n_global, dtype=complex)
    w[pencil.w_dofs] = vec[:pencil.nw]
    p = np.zeros(pencil.nodal.shape[1], dtype=complex)
    p[pencil.p_dofs] = vec[pencil.nw:pencil.nw + pencil.n_pressure]
    return w, p


def parity(mirror: Mirror, w: np.ndarray) -> float:
    """Re <w, R w> / <w, w>: +1 for a y-even (cos) velocity field, -1 for a y-odd (sin) one."""
    return float(np.vdot(w, mirror.velocity(w)).real / np.vdot(w, w).real)


def member_of(par: float) -> str:
    """'cos', 'sin' or 'mixed' from a :func:`parity`."""
    return "cos" if par > 1 - PARITY_TOL else "sin" if par < -1 + PARITY_TOL else "mixed"


def split_members(mirror: Mirror, fields: list[tuple[np.ndarray, np.ndarray]]) \
        -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The canonical members (name, w, p) of one mode's eigenvectors: a single one labelled by its
    parity and projected on it (the eigensolver's error of the other parity, ~1e-6 of a split pair,
    dropped); a degenerate pair's 2-D eigenspace projected on its y-even part ('cos', u_r ~ cos n
    theta) and its y-odd part ('sin'), each the dominant direction of the projected pair (the
    eigenspace is R-invariant, so both projections are eigenvectors)."""
    if len(fields) == 1:
        w, p = fields[0]
        name = member_of(parity(mirror, w))
        if name == "mixed":
            return [(name, w, p)]
        sign = 1.0 if name == "cos" else -1.0
        return [(name, 0.5 * (w + sign * mirror.velocity(w)), 0.5 * (p + sign * mirror.pressure(p)))]
    W = np.stack([f[0] for f in fields], axis=1)
    P = np.stack([f[1] for f in fields], axis=1)
    out = []
    for name, sign in (("cos", 1.0), ("sin", -1.0)):
        Wp = 0.5 * (W + sign * mirror.velocity(W))
        Pp = 0.5 * (P + sign * mirror.pressure(P))
        c = np.linalg.eigh(Wp.conj().T @ Wp)[1][:, -1]
        out.append((name, Wp @ c, Pp @ c))
    return out


@dataclass(frozen=True)
class FemShape:
    """One member of a finite-element mode, nondimensional (velocity w by L/T, pressure by S, in
    units of the displacement amplitude over L) and normalised: the first solid's largest radial
    displacement |u_r| (u = w/s, radial about the ring's centre) is 1, and u_r is real and positive
    at the reference point (:data:`REFERENCE_RTOL`).  ``s`` = j Omega."""

    member: str
    s: complex
    w: np.ndarray
    p: np.ndarray


@dataclass
class FieldSpace:
    """What sampling the modes' fields needs, kept by ``fem_modes(..., fields=True)``: the mesh, the
    P2 velocity and P1 pressure bases on the whole mesh, the dof table, the ring's P2 points and
    centre (nondimensional), the layers, the scales (L m, T s, S Pa) and the sampling operators of
    each grid size asked for (cached)."""

    mesh: Mesh
    velocity: object
    pressure: object
    table: np.ndarray
    ring_points: np.ndarray
    centre: tuple[float, float]
    fluid: tuple[int, ...]
    labels: tuple[str, ...]
    scales: tuple[float, float, float]
    rigid: bool
    outer_radius: float          # the vessel's radius (m): the outermost circle is never mapped
    operators: dict = field(default_factory=dict, repr=False)


def field_space(stack: Stack, mesh: Mesh, pencil: Pencil) -> FieldSpace:
    """The :class:`FieldSpace` of an assembled mesh."""
    from skfem import Basis, ElementTriP1, ElementTriP2, ElementVector

    m = mesh.skfem
    velocity = Basis(m, ElementVector(ElementTriP2()), intorder=1)
    pressure = Basis(m, ElementTriP1(), intorder=1)
    solids = [i for i, med in enumerate(mesh.mediums) if med.solid]
    elems = np.nonzero(mesh.grid.layer == solids[0])[0] if solids else np.arange(m.t.shape[1])
    ring = np.unique(np.concatenate([m.t[:, elems].ravel(), m.nvertices + m.t2f[:, elems].ravel()]))
    outer = _check_geometry(mesh.mediums, mesh.eccentricity, mesh.ellipticity)
    cx, cy = geometry_map(np.zeros(1), np.zeros(1), np.zeros(1), mesh.mediums, mesh.eccentricity,
                          mesh.ellipticity, outer)
    L, T, _, S = inertial_scales(stack)
    return FieldSpace(mesh, velocity, pressure, dof_table(pencil, m.doflocs.shape[1]), ring,
                      (float(cx[0]), float(cy[0])), tuple(stack.indices("fluid")), tuple(stack.labels()),
                      (L, T, S), mesh.rigid, stack.outer_radius)


def normalise(space: FieldSpace, member: str, n: int, s: complex, w: np.ndarray,
              p: np.ndarray) -> FemShape:
    """The member scaled as :mod:`solver.fields` scales a mode: the first solid's largest |u_r| is 1
    (without radial motion, n = 0 torsion: the largest |u_theta|), real and positive at the point
    of near-largest |u_r| nearest the member's angle (0, or pi/2n for sin: the exact sin member is
    the cos member turned by pi/2n)."""
    pts = space.ring_points
    x, y = space.mesh.skfem.doflocs[:, pts] - np.array(space.centre)[:, None]
    th = np.arctan2(y, x)
    ux, uy = w[space.table[0, pts]] / s, w[space.table[1, pts]] / s
    ur = ux * np.cos(th) + uy * np.sin(th)
    if np.abs(ur).max() <= 1e-6 * np.abs(np.hypot(np.abs(ux), np.abs(uy))).max():
        ur = -ux * np.sin(th) + uy * np.cos(th)
    mag = np.abs(ur)
    top = mag.max()
    angle = math.pi / (2 * n) if member == "sin" and n > 0 else 0.0
    near = np.nonzero(mag >= (1 - REFERENCE_RTOL) * top)[0]
    ref = near[np.argmin(np.abs(np.angle(np.exp(1j * (th[near] - angle)))))]
    factor = np.conj(ur[ref]) / abs(ur[ref]) / top
    return FemShape(member, complex(s), w * factor, p * factor)


def locate(basis, points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(element, reference coordinates (2, P)) of points (2, P) of the mesh (nondimensional);
    element -1 for a point outside it (beyond ``radius`` or between a curved edge and its circle).
    The candidates are the elements with the nearest centres (:data:`LOCATE_CANDIDATES`); each is
    tried by Newton's method on its isoparametric map."""
    from scipy.spatial import cKDTree

    m, mapping = basis.mesh, basis.mapping
    cells = np.full(points.shape[1], -1)
    ref = np.zeros(points.shape)
    todo = np.nonzero(np.hypot(*points) <= radius * (1 + 1e-12))[0]
    nodes = m.doflocs[:, np.vstack([m.t, m.nvertices + m.t2f])]          # (2, 6, elements)
    centres = nodes.mean(axis=1)
    reach = 1.01 * np.hypot(*(nodes - centres[:, None])).max(axis=0)     # no point of it is further
    tree = cKDTree(centres.T)
    tried = 0
    for k in LOCATE_CANDIDATES:
        k = min(k, m.t.shape[1])
        if todo.size == 0 or k <= tried:
            break
        dist, cand = (a.reshape(todo.size, k) for a in tree.query(points[:, todo].T, k))
        for j in range(tried, k):
            near = np.nonzero(dist[:, j] <= reach[cand[:, j]])[0]
            if near.size == 0:
                continue
            c = cand[near, j]
            target = points[:, todo[near]][:, :, None]
            X = np.full((2, near.size, 1), 1.0 / 3.0)
            with np.errstate(all="ignore"):
                for _ in range(NEWTON_STEPS):
                    step = target - mapping.F(X, tind=c)
                    X = X + np.einsum("ijkl,jkl->ikl", mapping.invDF(X, tind=c), step)
                miss = np.abs(mapping.F(X, tind=c) - target).max(axis=0)[:, 0]
            a, b = X[0, :, 0], X[1, :, 0]
            ok = (a >= -1e-9) & (b >= -1e-9) & (a + b <= 1 + 1e-9) & (miss < 1e-9 * radius)
            cells[todo[near[ok]]] = c[ok]
            ref[:, todo[near[ok]]] = X[:, ok, 0]
            left = np.ones(todo.size, bool)
            left[near[ok]] = False
            todo, dist, cand = todo[left], dist[left], cand[left]
        tried = k
    return cells, ref


def _probe(basis, cells: np.ndarray, ref: np.ndarray, parts: dict) -> dict[str, sp.csr_matrix]:
    """Sparse operators (points x dofs) that evaluate the parts of a finite-element function at the
    located points: ``parts`` name -> (component or None, None or derivative direction)."""
    inside = np.nonzero(cells >= 0)[0]
    X = ref[:, inside][:, :, None]
    rows = {k: [] for k in parts}
    cols = {k: [] for k in parts}
    data = {k: [] for k in parts}
    for j in range(basis.Nbfun):
        phi = basis.elem.gbasis(basis.mapping, X, j, tind=cells[inside])[0]
        dofs = basis.element_dofs[j, cells[inside]]
        for name, (comp, d) in parts.items():
            arr = np.array(phi) if d is None else np.array(phi.grad)
            arr = arr if comp is None else arr[comp]
            arr = arr if d is None else arr[d]
            rows[name].append(inside)
            cols[name].append(dofs)
            data[name].append(arr[:, 0])
    shape = (cells.size, basis.N)
    return {k: sp.csr_matrix((np.concatenate(data[k]), (np.concatenate(rows[k]), np.concatenate(cols[k]))),
                             shape=shape) for k in parts}


def sampling(space: FieldSpace, size: int) -> dict:
    """The grid of ``size`` x ``size`` points over [-R, R]^2 (R the vessel's radius): x (m, 1-D),
    region (layer index, -1 outside; values[i, j] at (x[j], y[i]) as :meth:`ModeShape.grid`),
    and the sparse operators giving w, its gradient and p there (cached per size)."""
    if size not in space.operators:
        L = space.scales[0]
        x = np.linspace(-space.outer_radius, space.outer_radius, size)
        X, Y = np.meshgrid(x / L, x / L)
        pts = np.vstack([X.ravel(), Y.ravel()])
        cells, ref = locate(space.velocity, pts, space.mesh.mediums[-1].r_out)
        ops = _probe(space.velocity, cells, ref, {
            "wx": (0, None), "wy": (1, None), "wx_x": (0, 0), "wx_y": (0, 1), "wy_x": (1, 0), "wy_y": (1, 1)})
        ops.update(_probe(space.pressure, cells, ref, {"p": (None, None)}))
        region = np.where(cells >= 0, space.mesh.grid.layer[np.maximum(cells, 0)], -1)
        space.operators[size] = {"x": x, "region": region, "theta": np.arctan2(Y, X).ravel(), **ops}
    return space.operators[size]


def sample(space: FieldSpace, shape: FemShape, quantity: str, size: int, phase: float | None,
           amplitude: float):
    """``quantity`` (a name of :data:`FIELD_QUANTITIES`) of one member on the Cartesian grid of
    :func:`sampling`, as a :class:`solver.fields.Grid` in SI units for ``amplitude`` (m, the first
    solid's largest radial displacement): the complex amplitude (``phase`` None) or the real field
    Re[a exp(j phase)]; a magnitude (speed, displacement) is always a real field (phase 0 if None).

    From the nondimensional member (lengths by L, time by T, stresses by S, u = w/s): velocity
    w A/T (m/s), displacement u A (m; w/s in the fluids too, v = j omega u as the exact shapes
    have it), vorticity (curl w)_z A/(T L) (1/s), pressure p S A/L (Pa), dilatation (div u) A/L in
    the solids and -p/(rho c^2) in the fluids (the continuity equation, which Taylor-Hood satisfies
    against P1 only: the pointwise div of the P2 velocity there is discretisation error, 1e4 times
    the true ~1e-9 of the paper's water); velocity_r / velocity_theta are about the origin (the
    vessel's centre)."""
    from .fields import QUANTITIES, Grid

    ops = sampling(space, size)
    L, T, S = space.scales
    A = float(amplitude)
    s = shape.s
    w = shape.w
    q = QUANTITIES[quantity]
    c, sn = np.cos(ops["theta"]), np.sin(ops["theta"])

    def vector(scale: float, component: str) -> np.ndarray:
        vx, vy = (ops["wx"] @ w) * scale, (ops["wy"] @ w) * scale
        return {"x": vx, "y": vy, "r": vx * c + vy * sn, "theta": -vx * sn + vy * c}[component]

    def real(a: np.ndarray) -> np.ndarray:
        return a if phase is None else (a * np.exp(1j * phase)).real

    kind, _, comp = quantity.partition("_")
    scale = {"velocity": A / T, "speed": A / T, "displacement": A / s}.get(kind)
    if quantity in ("speed", "displacement"):
        turn = np.exp(1j * (0.0 if phase is None else phase))
        value = np.hypot((vector(scale, "x") * turn).real, (vector(scale, "y") * turn).real)
    elif kind in ("velocity", "displacement"):
        value = real(vector(scale, comp))
    elif quantity == "vorticity":
        value = real((ops["wy_x"] @ w - ops["wx_y"] @ w) * A / (T * L))
    elif quantity == "dilatation":          # fluids: -p/(rho c^2), the continuity equation's
        inv_kappa = np.array([med.inv_kappa for med in space.mesh.mediums])[np.maximum(ops["region"], 0)]
        value = np.where(np.isin(ops["region"], space.fluid), -inv_kappa * (ops["p"] @ shape.p),
                         (ops["wx_x"] @ w + ops["wy_y"] @ w) / s)
        value = real(value * A / L)
    else:                                                      # pressure
        value = real((ops["p"] @ shape.p) * S * A / L)
    region = ops["region"]
    fluid = np.isin(region, space.fluid)
    mask = {"fluid": fluid, "solid": (region >= 0) & ~fluid, "all": region >= 0}[q.where]
    values = np.where(mask, value, np.nan).reshape(size, size)
    x = ops["x"]
    return Grid(x, x.copy(), region.reshape(size, size), values, quantity, phase)


def outlines(space: FieldSpace, shape: FemShape, scale: float = 0.1, phase: float = 0.0) -> dict[str, tuple]:
    """The surfaces of the solids, deformed (x, y in m): the mesh's circles of vertices on every
    boundary of a solid (an interface of two solids once), moved by the displacement drawn
    ``scale`` L at its largest (the member's normalisation makes that |u_r| = 1); the rigid wall
    undeformed as 'vessel wall'.  The names are the layers' labels + ' inner' / ' outer' (as
    :meth:`solver.fields.ModeShape.outlines`)."""
    m, g = space.mesh.skfem, space.mesh.grid
    L = space.scales[0]
    radii = {round(c[2], 12): c for c in g.circles}
    meds = space.mesh.mediums
    out = {}
    for i, med in enumerate(meds):
        if not med.solid:
            continue
        sides = [("outer", med.r_out)]
        if med.r_in > 0 and not (i > 0 and meds[i - 1].solid):
            sides.insert(0, ("inner", med.r_in))
        for side, r in sides:
            start, count, _ = radii[round(r, 12)]
            idx = np.arange(start, start + count)
            u = np.vstack([shape.w[space.table[c, idx]] for c in range(2)]) / shape.s
            xy = m.doflocs[:, idx] + scale * (u * np.exp(1j * phase)).real
            xy = np.hstack([xy, xy[:, :1]]) * L
            out[f"{space.labels[i]} {side}"] = (xy[0], xy[1])
    if space.rigid:
        start, count, _ = g.circles[-1]
        xy = m.doflocs[:, list(range(start, start + count)) + [start]] * L
        out["vessel wall"] = (xy[0], xy[1])
    return out
