"""A stack of concentric layers and its boundary rows -> the matrix M(omega, n) and log det M.

The paper's configurations (Eqs. 18-22) are stacks between a centre condition and an outer one:

* ``vacuum``: ring [a1, a2], traction-free at a1 and a2;
* ``outer``: ring, then fluid 2 in [a2, a3]; traction-free at a1 (vacuum inside);
* ``both``: fluid 1 in [0, a1] (regular at r = 0), ring, fluid 2;
* vessel ``rigid``: no slip at a3; ``elastic``: vessel [a3, a4], traction-free at a4.

At every interface (u_r, u_theta, sigma_rr, sigma_rtheta) are continuous: with the fluid in
displacement, the kinematic condition v = j omega u (Eq. 18) and the stress condition (Eq. 19)
are both plain continuity.  Lengths are scaled by a1, stresses by the ring's shear modulus.

Every column and row is equilibrated by a power of two (exact) that is tracked exactly, so the
returned log-determinant is that of one fixed analytic function D(omega) of the layer basis in
:mod:`solver.layers` (finite at omega = 0, no branch cut): its zeros are the eigenfrequencies and
its winding number counts them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import budget, media
from .layers import (
    SERIES_LOG_GRID,
    basis_centre,
    compiled,
    layer_block,
    series_block_plan,
    series_limit,
    series_weight_codes,
)
from .params import Parameters
from .stack import Stack, paper
from .transfer import LOW_DEGREE, transfer_block, transfer_columns, transfer_plan, uses_transfer


@dataclass(frozen=True)
class Layer:
    """One homogeneous layer of a :class:`Model`; radii nondimensional (over the length scale),
    r_in = 0 for a layer that holds the centre.  ``name``: for display only; ``free_outside``:
    the layer's outer surface is the stack's traction-free outer boundary."""

    name: str
    medium: media.Medium
    r_in: float
    r_out: float
    free_outside: bool = False

    @property
    def regular(self) -> bool:
        return self.r_in == 0.0

    @property
    def ncols(self) -> int:
        return 2 if self.regular else 4

    def transfer(self, n: int) -> bool:
        """Whether this layer's basis at n is the transfer basis of :mod:`solver.transfer`
        rather than the Bessel basis of :mod:`solver.layers`: a thin solid annulus
        (:func:`solver.transfer.uses_transfer`) with a free outer surface, the paper's elastic
        vessel.  There the Bessel basis lost digits (roots to 1e-12..5e-11, the transfer basis
        1e-14..1e-12).  A thin ring between two fluids keeps the Bessel basis: its roots are
        good to ~1e-13 already, and the transfer basis measured 30x worse on the slow
        squeeze-film root of a 0.1 um gap (tests/test_numerics.py, "gap 2% of a1")."""
        return self.free_outside and uses_transfer(self.medium, self.r_in, self.r_out, n)


@dataclass(frozen=True)
class Model:
    """A :class:`solver.stack.Stack` nondimensional: layers from the centre outwards with the
    inner (``centre``/``free``) and outer (``free``/``rigid``) conditions, and the scales:
    length (m), stress (Pa), time (s)."""

    layers: tuple[Layer, ...]
    inner: str
    outer: str
    length: float
    stress: float
    time_scale: float

    @property
    def size(self) -> int:
        return sum(layer.ncols for layer in self.layers)

    def omega(self, Omega):
        """Physical angular frequency (rad/s) of the nondimensional Omega = omega L^2 / nu."""
        return np.asarray(Omega) / self.time_scale


def stress_scale(stack: Stack) -> float:
    """Pa: the first solid's shear modulus (the paper's ring), else the viscous stress
    eta nu / L^2 of the outermost fluid."""
    solid = stack.first_solid
    if solid is not None:
        return solid.material.lame[1]
    fluid = stack.layers[stack.indices("fluid")[-1]]
    return fluid.eta / stack.time_scale


def model(stack: Stack) -> Model:
    """The nondimensional model of a stack description."""
    L = stack.length
    labels = stack.labels()
    last = len(stack.layers) - 1
    free = stack.outer_boundary == "free"
    layers = tuple(Layer(labels[i], layer.material, r_in / L, r_out / L, free and i == last)
                   for i, (layer, (r_in, r_out)) in enumerate(zip(stack.layers, stack.bounds)))
    inner = "free" if stack.inner_radius > 0 else "centre"
    return Model(layers, inner, stack.outer_boundary, L, stress_scale(stack), stack.time_scale)


def build_stack(p: Parameters, case: str, vessel: str) -> Model:
    """The model of the paper's configuration (case, vessel) for parameters ``p``."""
    return model(paper(p, case, vessel))


_U, _V, _S, _T = range(4)


def placements(stack: Model) -> list[tuple[int, int, int, int, slice, float]]:
    """Where each layer's rows go in M: (row, col, layer, radius position 0/-1, quantities, sign).

    Rows: traction-free inner surface (2), continuity at each interface (4), the outer
    condition (2: no slip or traction-free).  Columns: each layer's basis in order."""
    out = []
    row = col = 0
    if stack.inner == "free":
        out.append((row, 0, 0, 0, slice(_S, _T + 1), 1.0))
        row += 2
    for i in range(len(stack.layers) - 1):
        ci = stack.layers[i].ncols
        out.append((row, col, i, -1, slice(_U, _T + 1), 1.0))
        out.append((row, col + ci, i + 1, 0, slice(_U, _T + 1), -1.0))
        row += 4
        col += ci
    last = len(stack.layers) - 1
    rows = slice(_U, _V + 1) if stack.outer == "rigid" else slice(_S, _T + 1)
    out.append((row, col, last, -1, rows, 1.0))
    assert row + 2 == stack.size == col + stack.layers[last].ncols
    return out


def layer_radii(layer: Layer) -> np.ndarray:
    """The radii at which a layer meets its neighbours (nondimensional)."""
    return np.array([layer.r_out]) if layer.regular else np.array([layer.r_in, layer.r_out])


def basis_columns(layer: Layer, n: int, st: media.MediumState, r: np.ndarray, magnitudes: bool = False,
                  wide: bool = False):
    """A layer's basis columns at radii r: :func:`solver.layers.layer_block` (vals, logscale[,
    magnitudes]), or for a transfer layer (:meth:`Layer.transfer`) Phi(r) with Phi(r_in) the
    initial basis and log-scales 0 (:func:`solver.transfer.transfer_block` at r_in and r_out,
    :func:`solver.transfer.transfer_columns` elsewhere).  ``wide``: the series over its wide
    range (:func:`solver.layers.series_limit`)."""
    if layer.transfer(n):
        ends = r.size == 2 and r[0] == layer.r_in and r[1] == layer.r_out
        if magnitudes and not ends:
            raise ValueError("the transfer basis has term magnitudes at r_in and r_out only")
        out = (transfer_block(n, st, layer.r_in, layer.r_out, magnitudes) if ends
               else transfer_columns(n, st, layer.r_in, r))
        vals = out[0] if magnitudes else out
        logs = np.zeros((vals.shape[0], 4), complex)
        return (vals, logs, out[1]) if magnitudes else (vals, logs)
    return layer_block(n, st, r, layer.r_in, layer.r_out, layer.regular, magnitudes, wide)


def assemble(stack: Model, n: int, Omega, magnitudes: bool = False, wide: bool = False):
    """M for each Omega (array, nondimensional frequency): returns (M, logscale) with
    D(Omega) = det(M) * exp(logscale); M has shape (P, N, N), equilibrated.  With ``magnitudes``
    also |M|~, scaled alike: the sum of the magnitudes of the terms that make each entry, so that
    eps |M|~ bounds the rounding error of the entries (a running error bound, Higham, Accuracy
    and Stability of Numerical Algorithms, Sec. 3.3).  ``wide``: the series over its wide range
    (:func:`solver.layers.series_limit`: ~1e-10, for a circle that counts and locates roots)."""
    out = _assemble(stack, n, Omega, magnitudes, wide)
    return (out[0], out[1], out[3]) if magnitudes else out[:2]


def _assemble(stack: Model, n: int, Omega, magnitudes: bool = False, wide: bool = False):
    """(equilibrated M, logscale, column scales[, term magnitudes]): the basis coefficients of a
    null vector x of the equilibrated M are x / column scales."""
    return assembler(stack, n)(Omega, magnitudes, wide)


@lru_cache(maxsize=64)
def _places(regular: tuple[bool, ...], inner: str, outer: str) -> list[tuple[np.ndarray, ...]]:
    """Where each layer's block entries go in the flattened M, for a stack of this structure
    (which layers hold the centre, the inner and outer conditions; see :func:`placements`):
    per layer (src, dst, sign): entry src of its block (flattened (R, 4, C)) goes to entry dst
    of M times sign (+-1)."""
    layers = tuple(Layer("", None, 0.0 if r else 1.0, 2.0) for r in regular)
    stack = Model(layers, inner, outer, 1.0, 1.0, 1.0)
    index: list[tuple[list, list, list]] = [([], [], []) for _ in layers]
    for row, col, i, pos, quantities, sign in placements(stack):
        R, C = len(layer_radii(layers[i])), layers[i].ncols
        src, dst, signs = index[i]
        for q in range(quantities.start, quantities.stop):
            for c in range(C):
                src.append(((pos % R) * 4 + q) * C + c)
                dst.append((row + q - quantities.start) * stack.size + col + c)
                signs.append(sign)
    return [(np.array(src, dtype=np.int64), np.array(dst, dtype=np.int64), np.array(signs, dtype=float))
            for src, dst, signs in index]


@lru_cache(maxsize=64)
def assembler(stack: Model, n: int) -> Assembler:
    """The (cached) :class:`Assembler` of a model and circumferential number n."""
    return Assembler(stack, n)


_NO_MAGNITUDES = np.empty((1, 1))
#: the row of rho omega^2 in a batch's medium fields (:class:`solver.media.MediumState`'s order)
_RHO_OM2 = media.MediumState._fields.index("rho_om2")


@lru_cache(maxsize=256)
def _layer_setup(layer: Layer, n: int, length: float, stress: float) -> tuple:
    """What an :class:`Assembler` needs of one layer at n, cached: a slider that moves one radius
    builds a new model at each step whose other layers are the same.  (transfer layer?, the
    radii of its rows (shared: not to be written), r_max^2, its series weights' codes, its medium's constants
    for the compiled state)."""
    radii = layer_radii(layer)
    return (layer.transfer(n), radii, float(radii.max()) ** 2, series_weight_codes(n, layer.regular),
            media.state_constants(layer.medium, length, stress))


class Assembler:
    """M(Omega) of one model and n in a few array operations.

    A layer summed from its power series (all of a batch's |ks r_out|^2 below
    :func:`solver.layers.series_limit`) gives its entries of M as one product ``features @ B``
    (:func:`solver.layers.series_block_plan`), placed (which entries, which sign) as they are
    written, in one compiled loop.  A layer evaluated from Bessel functions
    (:func:`solver.layers.layer_block`) or in the transfer basis (:mod:`solver.transfer`) is
    placed by index.  A layer's series plan is built when a batch first needs it (never for a
    transfer layer, nor for one whose batches are all beyond the series: a slider that moves a
    radius builds a new assembler at every step)."""

    def __init__(self, stack: Model, n: int):
        self.stack, self.n, self.N = stack, n, stack.size
        self.limit, self.wide_limit = series_limit(n), series_limit(n, wide=True)
        self._plans: list = [None] * len(stack.layers)   # per layer: its series plan, or None
        #: per layer: (src, dst, sign), :func:`_places`
        self.places = _places(tuple(layer.regular for layer in stack.layers), stack.inner, stack.outer)
        #: per layer: whether it is a transfer layer, the radii of its rows, r_max^2, the codes of
        #: its series weights and its medium's constants (:func:`_layer_setup`)
        self.transfer, self.radii, self.r_max2, self.weight_codes, self.constants = map(list, zip(
            *(_layer_setup(layer, n, stack.length, stack.stress) for layer in stack.layers)))
        #: the columns of transfer layers keep their scale: O(1) by construction, and one of
        #: them can hold a single nonzero entry (n = 0, a free inner surface: the column of U or
        #: V at r_in reaches only the rows at r_out), whose own scale would divide out a root
        self.unscaled = np.repeat(np.array(self.transfer, dtype=bool),
                                  [layer.ncols for layer in stack.layers])
        #: per transfer layer: its low-degree polynomial plan (:func:`solver.transfer.transfer_block`'s
        #: first way), built at the first batch (its constants are those of any frequency)
        self._low_plans: list = [None] * len(stack.layers)

    def plan(self, i: int):
        """The series plan of layer i (built on first use, shared through
        :func:`solver.layers.series_block_plan`'s cache)."""
        plan = self._plans[i]
        if plan is None:
            layer = self.stack.layers[i]
            plan = self._plans[i] = series_block_plan(
                self.n, layer.regular, tuple(float(v) for v in self.radii[i]),
                basis_centre(layer.r_in, layer.r_out))
        return plan

    def _transfer_entries(self, i: int, fields: np.ndarray, M: np.ndarray, mags: np.ndarray | None) -> bool:
        """Place transfer layer i's block from its low-degree plan where that plan suffices at
        every point of the batch (the usual case; then True): the first way of
        :func:`solver.transfer.transfer_block`, the same bits, without its Python steps."""
        plan = self._low_plans[i]
        if plan is None:
            layer = self.stack.layers[i]
            plan = self._low_plans[i] = transfer_plan(self.n, media.MediumState(*fields), layer.r_in,
                                                      layer.r_out, LOW_DEGREE)
        magnitudes = mags is not None
        vals, block_mags, beyond = compiled().transfer_polynomial_block(
            fields[_RHO_OM2], plan.flat, plan.flat_abs, plan.top, plan.basis, magnitudes)
        if beyond.any():
            return False
        src, dst, sign = self.places[i]
        P = vals.shape[0]
        M[:, dst] = sign * vals.reshape(P, -1)[:, src]
        if magnitudes:
            mags[:, dst] = block_mags.reshape(P, -1)[:, src]
        return True

    def log_det(self, Omega, wide: bool = False) -> np.ndarray:
        """:func:`log_det` of this model and n (a caller that evaluates many batches keeps the
        assembler: :func:`assembler`'s cache hashes the model at every call)."""
        budget.check()
        M, logscale, _ = self(Omega, wide=wide)
        sign, logabs = np.linalg.slogdet(M)
        if sign.all():   # the usual case, without np.errstate's cost (~5 us a call); + 0j turns a
            # sign's imaginary -0 into +0 (the branch of log on the negative real axis)
            return logabs + np.log(sign + 0j) + logscale
        with np.errstate(divide="ignore"):
            return logabs + np.log(sign + 0j) + logscale

    def __call__(self, Omega, magnitudes: bool = False, wide: bool = False):
        stack, N = self.stack, self.N
        limit = self.wide_limit if wide else self.limit
        Omega = np.atleast_1d(np.asarray(Omega, dtype=complex))
        omega = stack.omega(Omega)
        P = Omega.shape[0]
        logscale = np.zeros(P, complex)
        M = np.zeros((P, N * N), complex)
        mags = np.zeros((P, N * N)) if magnitudes else None
        kernels = compiled()
        for i, layer in enumerate(stack.layers):
            fields = np.empty((9, P), complex)     # media.state, compiled: its MediumState's rows
            src, dst, sign = self.places[i]
            if self.transfer[i]:
                kernels.medium_state(omega, *self.constants[i], fields)
                if P and self._transfer_entries(i, fields, M, mags):
                    continue
            else:
                codes = self.weight_codes[i]
                y, w = np.empty((P, 2), complex), np.empty((P, codes.shape[0]), complex)
                y_p, y_s, ip, i_s = kernels.series_layer_inputs(omega, *self.constants[i], fields,
                                                                self.r_max2[i], codes, y, w, *SERIES_LOG_GRID)
                # a series layer: max |ks r_out|^2 (r_max = r_out) below the limit (and, in the
                # standard range, |kp| <= 1.75 |ks| inside 0.7 of the singular radius; the wide
                # range tests kp too: a circle beyond that radius is evaluated, then rejected)
                if y_s <= limit and (not wide or y_p <= limit):
                    # features @ B placed, in a compiled loop without forming the features
                    plan = self.plan(i)
                    top, rows, weight, source, power = plan.layout_at(ip, i_s)
                    unit = plan.unit
                    kernels.series_entries(y, w, weight, source, power, top, rows, unit.row_ptr,
                                           unit.nz_qc, plan.values, 4 * plan.C, src, sign, dst, M,
                                           magnitudes, plan.magnitudes,
                                           mags if magnitudes else _NO_MAGNITUDES)
                    continue
            out = basis_columns(layer, self.n, media.MediumState(*fields), self.radii[i], magnitudes, wide)
            size = math.prod(out[0].shape[1:])   # (P, R, 4, C) flattened, P may be 0
            M[:, dst] = sign * out[0].reshape(P, size)[:, src]
            logscale += out[1].sum(axis=1)
            if magnitudes:
                mags[:, dst] = out[2].reshape(P, size)[:, src]
        # exact positive equilibration by powers of two: columns, then rows
        cs, rs = np.empty((P, N)), np.empty((P, N))
        logscale += kernels.equilibrate(M, N, self.unscaled, cs, rs)
        M = M.reshape(P, N, N)
        if magnitudes:
            mags = mags.reshape(P, N, N) / (cs[:, None, :] * rs[:, :, None])
            return M, logscale, cs, mags
        return M, logscale, cs


def null_vector(stack: Model, n: int, Omega: complex) -> tuple[list[np.ndarray], float]:
    """Coefficients of the mode at a root Omega in each layer's basis (:func:`basis_columns`),
    from the right singular vector of the smallest singular value; returns
    (coefficients per layer, sigma_min / sigma_max)."""
    M, _, cs = _assemble(stack, n, np.array([Omega]))
    _, s, vh = np.linalg.svd(M[0])
    x = vh[-1].conj() / cs[0]
    out, col = [], 0
    for layer in stack.layers:
        out.append(x[col:col + layer.ncols])
        col += layer.ncols
    return out, float(s[-1] / s[0])


def log_det(stack: Model, n: int, Omega, wide: bool = False) -> np.ndarray:
    """log D(Omega) (complex, defined up to 2 pi j); -inf real part where M is exactly singular.
    ``wide``: the series over its wide range (~1e-10 relative, :func:`solver.layers.series_limit`),
    for a circle that counts and locates roots.  Raises :class:`solver.budget.ComputationTimeout`
    past the caller's time limit."""
    return assembler(stack, n).log_det(Omega, wide)
