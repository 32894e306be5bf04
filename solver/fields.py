"""Mode shapes: every field of a mode, reconstructed from the null vector of M(omega).

A mode is u_r = U(r) cos(n theta), u_theta = V(r) sin(n theta), sigma_rr = S cos, sigma_rtheta =
T sin in every layer (paper Eqs. 10-11, 16-17), with (U, V, S, T) from the layer basis of
:mod:`solver.layers` and the null vector of M (at n = 0 the sin factors are 1: a torsional root,
U = S = 0, has u_theta = V(r)).  The other radial amplitudes follow from these four
and the Lamé constants (lengths over a1, stresses over the stack's stress scale):

    e  = div u = (S + 2 mu (U + n V)/r) / (lam + 2 mu)        (times cos n theta)
    U' = e - (U + n V)/r,   lam e = S - 2 mu U'
    W  = curl_z u = T/mu + 2 (n U + V)/r                        (times sin n theta)
    sigma_thetatheta = lam e + 2 mu (U + n V)/r                 (times cos n theta)
    p  = -rho c^2 e = -(lam e + (2/3) mu e)     (fluid; exact also for c = inf)

Normalisation: the first solid's (the paper's ring's) largest radial displacement is
``amplitude`` (m, default 1 nm) and real at theta = 0 (without a solid: the largest of all),
so every field is physical for that amplitude.  The time dependence is
exp(j omega t): the real field at phase omega t = phi is Re[A exp(j phi)].  An overdamped mode
(omega = j sigma) does not oscillate: its shape is real and decays as exp(-sigma t); there is no
phase to animate (``ModeShape.oscillates`` is False).

Grids evaluate the radial amplitudes on Chebyshev nodes of each layer and interpolate them
(barycentric, spectrally accurate) to the radii of the grid; :meth:`ModeShape.at_points` and
:meth:`ModeShape.radial` evaluate the basis exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import media, system
from .params import Parameters
from .stack import Stack, configuration
from .threads import single_threaded


def _sin_factor(n: int, theta: np.ndarray) -> np.ndarray:
    """The angular factor of u_theta, sigma_rtheta and the vorticity: sin n theta, and 1 at n = 0
    (torsion: u_theta = V(r), which sin 0 theta would erase)."""
    return np.sin(n * theta) if n else np.ones_like(np.asarray(theta, dtype=float))


class _Angles:
    """The angular factors at points theta, each computed on first use: cos n(theta - shift),
    sin n(theta - shift) (1 at n = 0, :func:`_sin_factor`), cos theta, sin theta."""

    def __init__(self, n: int, theta: np.ndarray, shift: float) -> None:
        self.n, self.theta, self.shift = n, theta, shift

    @cached_property
    def cos_n(self) -> np.ndarray:
        return np.cos(self.n * (self.theta - self.shift))

    @cached_property
    def sin_n(self) -> np.ndarray:
        return _sin_factor(self.n, self.theta - self.shift)

    @cached_property
    def cos(self) -> np.ndarray:
        return np.cos(self.theta)

    @cached_property
    def sin(self) -> np.ndarray:
        return np.sin(self.theta)


@dataclass(frozen=True)
class Frame:
    """What a quantity is evaluated from: the points (nondimensional r, theta, layer index
    ``region``), the radial amplitudes ``d`` (physical, :meth:`ModeShape.radial` keys) and the
    mode (n, j omega); ``real(a)`` is the real field at the phase asked for (a itself when none).
    ``shift`` (rad): the angular factors are taken at theta - shift (pi / 2n: the sin member of the
    degenerate pair, :data:`MEMBERS`)."""

    shape: ModeShape
    r_nd: np.ndarray
    theta: np.ndarray
    region: np.ndarray
    d: dict[str, np.ndarray]
    phase: float | None
    shift: float = 0.0
    #: the angular factors at theta (:class:`_Angles`; a grid's are shared, :meth:`ModeShape._grid_angles`)
    angles: _Angles | None = None

    @property
    def jw(self) -> complex:
        return 1j * self.shape.omega

    @cached_property
    def _angles(self) -> _Angles:
        return self.angles if self.angles is not None else _Angles(self.shape.n, self.theta, self.shift)

    def cos(self) -> np.ndarray:
        return self._angles.cos_n

    def sin(self) -> np.ndarray:
        """sin n(theta - shift); 1 for n = 0, where the (V, T) amplitudes are the torsion u_theta = V(r)
        (the n = 0 equations decouple: U, S breathe, V, T twist)."""
        return self._angles.sin_n

    def cos_theta(self) -> np.ndarray:
        return self._angles.cos

    def sin_theta(self) -> np.ndarray:
        return self._angles.sin

    def real(self, a):
        return a if self.phase is None else (a * np.exp(1j * self.phase)).real


@dataclass(frozen=True)
class Quantity:
    """One field of a mode: ``name``, display ``label``, SI ``unit``, the layers ``where`` it is
    defined ('all', 'fluid' or 'solid'), the radial amplitudes it ``needs`` and ``evaluate``
    (Frame -> the complex amplitude, or for a quantity that is not ``linear`` in the amplitude
    the real field at the frame's phase)."""

    name: str
    label: str
    unit: str
    where: str
    needs: tuple[str, ...]
    evaluate: Callable[[Frame], np.ndarray]
    linear: bool = True

    @property
    def signed(self) -> bool:
        """A linear quantity changes sign (a diverging colour map); a magnitude does not."""
        return self.linear


def _polar_parts(f: Frame, kind: str):
    k = f.jw if kind == "velocity" else 1.0
    return k * f.d["U"] * f.cos(), k * f.d["V"] * f.sin()


def _component(ur: np.ndarray, ut: np.ndarray, f: Frame, component: str) -> np.ndarray:
    """Component (r, theta, x, y) of the vector of polar components (ur, ut) at the frame's points."""
    if component == "r":
        return ur
    if component == "theta":
        return ut
    c, s = f.cos_theta(), f.sin_theta()
    return ur * c - ut * s if component == "x" else ur * s + ut * c


def _vector(kind: str, component: str) -> Callable[[Frame], np.ndarray]:
    """A component (r, theta, x, y) of the displacement u or the velocity v = j omega u."""
    def evaluate(f: Frame) -> np.ndarray:
        return _component(*_polar_parts(f, kind), f, component)
    return evaluate


def _magnitude(kind: str) -> Callable[[Frame], np.ndarray]:
    """|u| or |v| of the real field at the phase."""
    def evaluate(f: Frame) -> np.ndarray:
        ur, ut = _polar_parts(f, kind)
        return np.hypot(f.real(_component(ur, ut, f, "x")), f.real(_component(ur, ut, f, "y")))
    return evaluate


def _scalar(keys: str, angular: str, times_jw: bool = False):
    """The sum of the radial amplitudes ``keys`` (space-separated) times cos or sin(n theta)
    (times j omega: a rate)."""
    def evaluate(f: Frame) -> np.ndarray:
        value = sum(f.d[k] for k in keys.split()) * (f.cos() if angular == "cos" else f.sin())
        return f.jw * value if times_jw else value
    return evaluate


def _von_mises(f: Frame) -> np.ndarray:
    """Plane strain: sigma_zz = nu (sigma_rr + sigma_thetatheta)."""
    srr, stt, srt = f.real(f.d["S"] * f.cos()), f.real(f.d["Stt"] * f.cos()), f.real(f.d["T"] * f.sin())
    szz = np.zeros_like(srr)
    for i, layer in enumerate(f.shape.stack.layers):
        if not f.shape._is_fluid(i):
            sel = f.region == i
            szz[sel] = layer.medium.poisson * (srr[sel] + stt[sel])
    return np.sqrt(0.5 * ((srr - stt) ** 2 + (stt - szz) ** 2 + (szz - srr) ** 2) + 3 * srt**2)


def _stream(f: Frame) -> np.ndarray:
    return f.shape._stream_function(f.r_nd, f.theta - f.shift, f.d)


def _registry(*quantities: Quantity) -> dict[str, Quantity]:
    return {q.name: q for q in quantities}


#: every field of a mode, by name: a new quantity is one entry here
QUANTITIES: dict[str, Quantity] = _registry(
    *(Quantity(f"velocity_{c}", f"{w} velocity", "m/s", "all", ("U", "V"), _vector("velocity", c))
      for c, w in (("r", "radial"), ("theta", "azimuthal"), ("x", "x"), ("y", "y"))),
    Quantity("speed", "velocity magnitude |v|", "m/s", "all", ("U", "V"), _magnitude("velocity"), False),
    *(Quantity(f"displacement_{c}", f"{w} displacement", "m", "all", ("U", "V"), _vector("displacement", c))
      for c, w in (("r", "radial"), ("theta", "azimuthal"), ("x", "x"), ("y", "y"))),
    Quantity("displacement", "displacement magnitude |u|", "m", "all", ("U", "V"),
             _magnitude("displacement"), False),
    Quantity("vorticity", "vorticity (curl v)_z", "1/s", "all", ("W",), _scalar("W", "sin", True)),
    Quantity("dilatation", "dilatation div u", "", "all", ("e",), _scalar("e", "cos")),
    Quantity("pressure", "pressure", "Pa", "fluid", ("p",), _scalar("p", "cos")),
    Quantity("stream_function", "stream function of the velocity", "m^2/s", "fluid", ("U", "V"), _stream),
    Quantity("stress_rr", "normal stress sigma_rr", "Pa", "all", ("S",), _scalar("S", "cos")),
    Quantity("stress_rtheta", "shear stress sigma_rtheta", "Pa", "all", ("T",), _scalar("T", "sin")),
    Quantity("stress_thetatheta", "hoop stress sigma_thetatheta", "Pa", "all", ("Stt",),
             _scalar("Stt", "cos")),
    Quantity("viscous_stress_rr", "viscous normal stress sigma_rr + p", "Pa", "fluid", ("S", "p"),
             _scalar("S p", "cos")),
    Quantity("viscous_stress_rtheta", "viscous shear stress", "Pa", "fluid", ("T",),
             _scalar("T", "sin")),
    Quantity("von_mises", "von Mises stress (plane strain)", "Pa", "solid", ("S", "Stt", "T"),
             _von_mises, False),
)

#: the default amplitude (m) of a mode shape: the first solid's largest radial displacement
AMPLITUDE = 1e-9

#: the two members of a degenerate pair (n >= 1): u_r ~ cos n theta (the solver's) and the same
#: mode turned by pi / 2n, u_r ~ sin n theta (the paper's Fig. 9)
MEMBERS = ("cos", "sin")

#: quantities that are not linear in the mode amplitude: only defined as a real field
NONLINEAR = {name for name, q in QUANTITIES.items() if not q.linear}


@dataclass
class Grid:
    """A Cartesian grid over the cross-section: x, y (1-D, m), region (layer index, -1 outside),
    values (2-D, NaN outside the quantity's layers), complex amplitude or real at a phase."""

    x: np.ndarray
    y: np.ndarray
    region: np.ndarray
    values: np.ndarray
    quantity: str
    phase: float | None


def _cheb_nodes(a: float, b: float, N: int) -> np.ndarray:
    """First-kind Chebyshev nodes on [a, b] (no endpoints: r = 0 is never evaluated)."""
    j = np.arange(N)
    return 0.5 * (a + b) + 0.5 * (b - a) * np.cos((2 * j + 1) * np.pi / (2 * N))[::-1]


def _bary_weights(N: int) -> np.ndarray:
    j = np.arange(N)[::-1]
    return (-1.0) ** j * np.sin((2 * j + 1) * np.pi / (2 * N))


def _interpolate(nodes: np.ndarray, weights: np.ndarray, values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Barycentric interpolation of values (N, Q) at the ascending nodes to the points x (M,):
    (M, Q).  The weights' products run as real matrix products (complex values as pairs)."""
    values = np.ascontiguousarray(values)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = weights / (x[:, None] - nodes)
        if np.iscomplexobj(values):
            num = (c @ values.view(float)).view(complex)
        else:
            num = c @ values
        out = num / c.sum(axis=1)[:, None]
    # a point on a node (1/0 above): the node's value
    at = np.clip(np.searchsorted(nodes, x), 0, nodes.size - 1)
    hit = nodes[at] == x
    below = np.clip(at - 1, 0, nodes.size - 1)
    hit_below = ~hit & (nodes[below] == x)
    if hit.any() or hit_below.any():
        out[hit] = values[at[hit]]
        out[hit_below] = values[below[hit_below]]
    return out


# radial amplitude rows: U V S T e W lam_e sigma_tt p
_ROWS = ("U", "V", "S", "T", "e", "W", "lam_e", "Stt", "p")

class ModeShape:
    """The fields of one mode (see the module docstring): ``ModeShape(stack, mode,
    amplitude=1e-9)`` or ``ModeShape(params, case, vessel, mode, amplitude=1e-9)``."""

    def __init__(self, config: Stack | Parameters, *args, **keywords):
        description, (mode, amplitude), _, _ = configuration(config, args, ("mode", "amplitude"),
                                                             (AMPLITUDE,), keywords)
        self.description, self.mode = description, mode
        self.n = mode.n
        self.Omega = complex(mode.Omega)
        self.omega = complex(mode.omega)
        self.amplitude = float(amplitude)
        self.stack = system.model(description)
        coefs, self.residual = system.null_vector(self.stack, self.n, self.Omega)
        self._states = [media.state(layer.medium, np.array([self.omega]), self.stack.length,
                                    self.stack.stress) for layer in self.stack.layers]
        self._coefs = coefs
        # normalise: the first solid's (the paper's ring's) largest radial displacement is 1
        # (real, positive); without a solid, the largest over every layer
        solids = self.indices("solid")
        probes = [(i, np.linspace(max(lay.r_in, 1e-3 * lay.r_out), lay.r_out, 33))
                  for i, lay in enumerate(self.stack.layers) if not solids or i == solids[0]]
        U = np.concatenate([self._rows(i, r)[:, 0] for i, r in probes])
        V = np.concatenate([self._rows(i, r)[:, 1] for i, r in probes])
        ref = U[np.argmax(np.abs(U))]
        if abs(ref) < 1e-8 * np.abs(V).max():   # no radial motion (n = 0 torsion): use u_theta
            ref = V[np.argmax(np.abs(V))]
        self._coefs = [c / ref for c in coefs]

    # ---- structure -------------------------------------------------------------------------
    @property
    def oscillates(self) -> bool:
        """False for an overdamped mode (purely imaginary omega): no phase to animate."""
        return self.mode.kind != "overdamped"

    @property
    def layer_names(self) -> list[str]:
        """Display labels of the layers (:meth:`solver.stack.Stack.labels`)."""
        return self.description.labels()

    def indices(self, medium: str) -> list[int]:
        """Indices of the fluid or solid layers."""
        return self.description.indices(medium)

    def boundaries(self) -> list[tuple[str, float, float]]:
        """(layer label, r_in, r_out) in m."""
        return [(label, a, b) for label, (a, b) in zip(self.layer_names, self.description.bounds)]

    @property
    def outer_radius(self) -> float:
        return self.description.outer_radius

    def _is_fluid(self, i: int) -> bool:
        return self.description.layers[i].is_fluid

    # ---- radial amplitudes -----------------------------------------------------------------
    def _rows(self, i: int, r: np.ndarray) -> np.ndarray:
        """(U, V, S, T, e, W, lam_e, Stt, p) of layer i at nondimensional radii r: (R, 9)."""
        layer, st = self.stack.layers[i], self._states[i]
        r = np.maximum(np.asarray(r, dtype=float), 1e-12 * layer.r_out)   # the centre as a limit
        vals, _ = system.basis_columns(layer, self.n, st, r)
        U, V, S, T = np.einsum("rqc,c->qr", vals[0], self._coefs[i])
        n, mu, inv_M = self.n, st.mu[0], st.inv_M[0]
        hoop = (U + n * V) / r
        e = (S + 2 * mu * hoop) * inv_M
        lam_e = S - 2 * mu * (e - hoop)
        W = T / mu + 2 * (n * U + V) / r
        Stt = lam_e + 2 * mu * hoop
        p = -(lam_e + (2.0 / 3.0) * mu * e) if self._is_fluid(i) else np.full_like(U, np.nan)
        return np.stack([U, V, S, T, e, W, lam_e, Stt, p], axis=1)

    def radial(self, r: np.ndarray, layer: int | None = None) -> dict[str, np.ndarray]:
        """Exact radial amplitudes at radii r (m) in physical units for ``amplitude``.

        Keys: U, V (m), S, T, Stt, p (Pa), e (-), W (-: rotation of u), lam_e (Pa).  ``layer``
        (index) forces the layer, e.g. to evaluate both sides of an interface."""
        r = np.atleast_1d(np.asarray(r, dtype=float)) / self.stack.length
        out = np.full((r.size, len(_ROWS)), np.nan, complex)
        if layer is not None:
            out[:] = self._rows(layer, r)
        else:
            region = self._region(r)
            for i in range(len(self.stack.layers)):
                sel = region == i
                if sel.any():
                    out[sel] = self._rows(i, r[sel])
        return self._physical(out)

    def _physical(self, rows: np.ndarray, keys=_ROWS, cols: list[int] | None = None) -> dict[str, np.ndarray]:
        """Rows (points, len(cols)) of the _ROWS ``cols`` (default all) in physical units, by key."""
        A = self.amplitude
        stress = self.stack.stress * A / self.stack.length
        scale = {"U": A, "V": A, "S": stress, "T": stress, "e": A / self.stack.length,
                 "W": A / self.stack.length, "lam_e": stress, "Stt": stress, "p": stress}
        column = {c: j for j, c in enumerate(range(len(_ROWS)) if cols is None else cols)}
        return {k: rows[:, column[_ROWS.index(k)]] * scale[k] for k in keys}

    def _region(self, r_nd: np.ndarray) -> np.ndarray:
        region = np.full(r_nd.shape, -1, int)
        for i, layer in enumerate(self.stack.layers):
            inside = (r_nd >= layer.r_in) & (r_nd <= layer.r_out)
            region[inside & (region < 0)] = i
        return region

    # ---- Chebyshev tables per layer --------------------------------------------------------
    @cached_property
    def _tables(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        out = []
        for i, layer in enumerate(self.stack.layers):
            st = self._states[i]
            h = layer.r_out - layer.r_in
            kmax = max(abs(np.sqrt(st.ks2[0])), abs(np.sqrt(st.kp2[0])))
            N = int(min(600, 40 + 4 * kmax * h + 2 * self.n))
            nodes = _cheb_nodes(layer.r_in, layer.r_out, N)
            out.append((nodes, _bary_weights(N), self._rows(i, nodes)))
        return out

    def _distinct_radii(self, r_nd: np.ndarray, region: np.ndarray) -> list[tuple]:
        """Per layer that holds points: (layer index, the points' positions, each point's index into
        the distinct radii, the distinct radii)."""
        out = []
        for i in range(len(self.stack.layers)):
            where = np.flatnonzero(region == i)
            if where.size:
                ru, inv = np.unique(r_nd[where], return_inverse=True)
                out.append((i, where, inv, ru))
        return out

    def _rows_interp(self, r_nd: np.ndarray, region: np.ndarray, cols: list[int]) -> np.ndarray:
        """The rows ``cols`` (indices into _ROWS) interpolated at r_nd: (points, len(cols))."""
        out = np.full((r_nd.size, len(cols)), np.nan, complex)
        for i, where, inv, ru in self._distinct_radii(r_nd, region):
            nodes, w, vals = self._tables[i]
            out[where] = _interpolate(nodes, w, vals[:, cols], ru)[inv]
        return out

    def _grid_angles(self, key: tuple, shift: float) -> _Angles:
        """The angular factors (:class:`_Angles`) at the points of the cached grid geometry ``key``."""
        cache = self.__dict__.setdefault("_grid_angles_cache", {})
        if (key, shift) not in cache:
            cache[key, shift] = _Angles(self.n, self._grid_geometry(*key)[1], shift)
        return cache[key, shift]

    def _grid_rows(self, key: tuple, cols: list[int]) -> np.ndarray:
        """The rows ``cols`` at the points of the cached grid geometry ``key``
        (:meth:`_grid_geometry`), interpolated at its distinct radii only (a grid's 8-fold
        symmetry: ~1/8 of its points) and kept per row: every quantity, phase and member drawn on
        that grid shares them (a field's two arrow components, a streamline's)."""
        r_nd, _, region, _ = self._grid_geometry(*key)
        cache = self.__dict__.setdefault("_grid_rows_cache", {})
        if key not in cache:
            cache[key] = (self._distinct_radii(r_nd, region), {})
        layers, done = cache[key]
        missing = [c for c in cols if c not in done]
        if missing:
            per_layer = [_interpolate(*self._tables[i][:2], self._tables[i][2][:, missing], ru)
                         for i, _, _, ru in layers]
            for j, c in enumerate(missing):
                done[c] = [rows[:, j] for rows in per_layer]
        out = np.full((r_nd.size, len(cols)), np.nan, complex)
        for j, c in enumerate(cols):
            for (_, where, inv, _), rows in zip(layers, done[c]):
                out[where, j] = rows[inv]
        return out

    # ---- fields ----------------------------------------------------------------------------
    def _shift(self, member: str) -> float:
        """The angle (rad) by which the ``member`` of the degenerate pair is turned."""
        if member not in MEMBERS:
            raise ValueError(f"member must be one of {', '.join(MEMBERS)} (got {member!r})")
        if member == "sin" and self.n == 0:
            raise ValueError("n = 0 is not degenerate: it has no sin member")
        return math.pi / (2 * self.n) if member == "sin" else 0.0

    def _field(self, quantity: str, r_nd: np.ndarray, theta: np.ndarray, region: np.ndarray,
               exact: bool, phase: float | None, member: str = "cos",
               grid: tuple | None = None) -> np.ndarray:
        if quantity not in QUANTITIES:
            raise ValueError(f"quantity must be one of {', '.join(QUANTITIES)} (got {quantity!r})")
        shift = self._shift(member)
        q = QUANTITIES[quantity]
        if not q.linear and phase is None:
            phase = 0.0
        if phase is not None and not self.oscillates and phase != 0.0:
            raise ValueError("an overdamped mode does not oscillate: it has no phase (use phase 0)")
        cols = [_ROWS.index(k) for k in q.needs]
        if exact:
            rows = np.full((r_nd.size, len(cols)), np.nan, complex)
            for i, where, inv, ru in self._distinct_radii(r_nd, region):
                rows[where] = self._rows(i, ru)[:, cols][inv]
        elif grid is not None:
            rows = self._grid_rows(grid, cols)
        else:
            rows = self._rows_interp(r_nd, region, cols)
        angles = self._grid_angles(grid, shift) if grid is not None else None
        frame = Frame(self, r_nd, theta, region, self._physical(rows, q.needs, cols), phase, shift, angles)
        value = q.evaluate(frame)
        if q.linear:
            value = frame.real(value)
        fluid = np.isin(region, self.indices("fluid"))
        mask = {"fluid": fluid, "solid": (region >= 0) & ~fluid, "all": region >= 0}[q.where]
        return np.where(mask, value, np.nan)

    def _stream_function(self, r_nd, theta, d):
        """Psi with v_r = (1/r) dPsi/dtheta, v_theta = -dPsi/dr (exact where div v = 0)."""
        jw = 1j * self.omega
        r = r_nd * self.stack.length
        if self.n >= 1:
            return jw * r * d["U"] / self.n * np.sin(self.n * theta)
        # n = 0: Psi(r) = -int V dr, integrated on the Chebyshev tables of each fluid layer
        out = np.full(r.shape, np.nan, complex)
        offset = 0j
        for i, (nodes, _, vals) in enumerate(self._tables):
            cheb = np.polynomial.chebyshev.Chebyshev.fit(nodes, vals[:, 1], len(nodes) - 1,
                                                         domain=[nodes.min(), nodes.max()])
            integral = cheb.integ(lbnd=self.stack.layers[i].r_in)
            sel = (r_nd >= self.stack.layers[i].r_in) & (r_nd <= self.stack.layers[i].r_out)
            out[sel] = -jw * self.amplitude * self.stack.length * (integral(r_nd[sel]) + offset)
            offset += integral(self.stack.layers[i].r_out)
        return out

    def at_points(self, x: np.ndarray, y: np.ndarray, quantity: str,
                  phase: float | None = None) -> np.ndarray:
        """``quantity`` at points (x, y) (m), evaluated exactly; NaN outside its layers."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        r_nd = np.hypot(x, y).ravel() / self.stack.length
        theta = np.arctan2(y, x).ravel()
        out = self._field(quantity, r_nd, theta, self._region(r_nd), True, phase)
        return out.reshape(x.shape)

    def profile(self, quantities: list[str], theta: float = 0.0, points: int = 64,
                phase: float | None = None) -> dict[str, np.ndarray]:
        """Quantities against r at the angle ``theta`` (rad), evaluated exactly, each layer on its
        own ``points`` radii from its inner to its outer radius (an interface appears twice, once
        from each side: the paper's Figs 5-7).  Returns {'r': radii (m), 'layer': layer index,
        quantity: complex amplitude (``phase`` None) or the real field at ``phase``}; NaN where a
        quantity is not defined."""
        unknown = [q for q in quantities if q not in QUANTITIES]
        if unknown:
            raise ValueError(f"quantity must be one of {', '.join(QUANTITIES)} (got {unknown[0]!r})")
        radii, region = [], []
        for i, layer in enumerate(self.stack.layers):
            a = layer.r_in if layer.r_in > 0 else 1e-6 * layer.r_out   # the centre as a limit
            radii.append(np.linspace(a, layer.r_out, points))
            region.append(np.full(points, i))
        r_nd, region = np.concatenate(radii), np.concatenate(region)
        th = np.full(r_nd.shape, float(theta))
        out = {"r": r_nd * self.stack.length, "layer": region}
        for q in quantities:
            out[q] = self._field(q, r_nd, th, region, True, phase)
        return out

    def continuity(self) -> list[dict]:
        """At each interface, the jumps of u_r, u_theta, sigma_rr and sigma_rtheta between its two
        sides relative to the mode's largest |u| and largest |sigma| (the angular factors are
        common to both sides): {'r' (m), 'inner', 'outer' (layer indices), 'u_r', 'u_theta',
        'sigma_rr', 'sigma_rtheta'}."""
        prof = self.profile(["displacement_r"], 0.0, 33)   # sample points for the scales
        rows = self.radial(prof["r"])
        u_scale = max(np.nanmax(np.abs(rows["U"])), np.nanmax(np.abs(rows["V"])))
        s_scale = max(np.nanmax(np.abs(rows["S"])), np.nanmax(np.abs(rows["T"]))) or 1.0
        out = []
        for i in range(len(self.stack.layers) - 1):
            r = np.array([self.stack.layers[i].r_out * self.stack.length])
            a, b = self.radial(r, layer=i), self.radial(r, layer=i + 1)
            out.append({"r": float(r[0]), "inner": i, "outer": i + 1,
                        "u_r": float(abs(a["U"][0] - b["U"][0]) / u_scale),
                        "u_theta": float(abs(a["V"][0] - b["V"][0]) / u_scale),
                        "sigma_rr": float(abs(a["S"][0] - b["S"][0]) / s_scale),
                        "sigma_rtheta": float(abs(a["T"][0] - b["T"][0]) / s_scale)})
        return out

    def polar(self, quantity: str, nr: int = 100, ntheta: int = 180, phase: float | None = None):
        """(r (m), theta, values[nr_total, ntheta]) on a polar grid, nr radii per layer."""
        rs = np.concatenate([np.linspace(max(a, 1e-9 * b), b, nr) for _, a, b in self.boundaries()])
        th = np.linspace(-np.pi, np.pi, ntheta)
        R, TH = np.meshgrid(rs, th, indexing="ij")
        r_nd = R.ravel() / self.stack.length
        vals = self._field(quantity, r_nd, TH.ravel(), self._region(r_nd), False, phase)
        return rs, th, vals.reshape(R.shape)

    @single_threaded
    def grid(self, quantity: str, size: int = 200, phase: float | None = None,
             extent: float | None = None, member: str = "cos") -> Grid:
        """``quantity`` on a size x size Cartesian grid over [-extent, extent]^2 (default: the
        outer radius): complex amplitude (phase None) or the real field at phase omega t;
        ``member`` 'sin': the other member of the degenerate pair (n >= 1, the paper's Fig. 9)."""
        r_nd, theta, region, x = self._grid_geometry(size, extent)
        vals = self._field(quantity, r_nd, theta, region, False, phase, member, grid=(size, extent))
        return Grid(x, x.copy(), region.reshape(size, size), vals.reshape(size, size), quantity, phase)

    def _grid_geometry(self, size: int, extent: float | None):
        key = (size, extent)
        cache = self.__dict__.setdefault("_geom", {})
        if key not in cache:
            R = extent if extent is not None else self.outer_radius
            x = np.linspace(-R, R, size)
            X, Y = np.meshgrid(x, x)      # values[i, j] at (x[j], y[i])
            r_nd = np.hypot(X, Y).ravel() / self.stack.length
            cache[key] = (r_nd, np.arctan2(Y, X).ravel(), self._region(r_nd), x)
        return cache[key]

    def surfaces(self) -> list[tuple[str, int, int]]:
        """The surfaces that move: (label, layer index, 0 inner / 1 outer): every boundary of a
        solid (an interface of two solids once, as the inner one's outer surface) and each free
        surface of a fluid (a bore, a free outer boundary)."""
        out = []
        last = len(self.stack.layers) - 1
        for i, (label, layer) in enumerate(zip(self.layer_names, self.stack.layers)):
            solid = not self._is_fluid(i)
            after_solid = i > 0 and not self._is_fluid(i - 1)
            if layer.r_in > 0 and (solid and not after_solid or i == 0 and self.stack.inner == "free"):
                out.append((f"{label} inner", i, 0))
            if solid or i == last and self.stack.outer == "free":
                out.append((f"{label} outer", i, 1))
        return out

    def outlines(self, scale: float = 0.1, phase: float = 0.0, points: int = 256,
                 member: str = "cos") -> dict[str, tuple]:
        """Deformed surfaces (:meth:`surfaces`; x, y in m) of the pair's ``member``: the displacement
        is drawn ``scale`` * L at its largest in the first solid; the undeformed rigid wall as
        'vessel wall'."""
        th = np.linspace(0, 2 * np.pi, points)
        shift = self._shift(member)
        L = self.stack.length
        k = scale * L / self.amplitude
        out = {}
        for label, i, side in self.surfaces():
            layer = self.stack.layers[i]
            r0 = layer.r_out if side else layer.r_in
            d = self.radial(np.array([r0 * L]), layer=i)
            ph = np.exp(1j * phase)
            ur = (d["U"][0] * ph).real * np.cos(self.n * (th - shift)) * k
            ut = (d["V"][0] * ph).real * _sin_factor(self.n, th - shift) * k
            rr = r0 * L + ur
            out[label] = (rr * np.cos(th) - ut * np.sin(th), rr * np.sin(th) + ut * np.cos(th))
        if self.stack.outer == "rigid":
            r0 = self.stack.layers[-1].r_out * L
            out["vessel wall"] = (r0 * np.cos(th), r0 * np.sin(th))
        return out

    def displaced(self, x: np.ndarray, y: np.ndarray, scale: float = 0.1, phase: float = 0.0):
        """Points of the solids moved by the displacement (drawn ``scale`` * a1 at its largest);
        fluid points and points outside are returned unchanged."""
        k = scale * self.stack.length / self.amplitude
        ux = self.at_points(x, y, "displacement_x", phase)
        uy = self.at_points(x, y, "displacement_y", phase)
        r_nd = np.hypot(x, y) / self.stack.length
        region = self._region(np.asarray(r_nd).ravel()).reshape(np.shape(x))
        solid = np.isin(region, self.indices("solid"))
        return np.where(solid, x + k * np.nan_to_num(ux), x), np.where(solid, y + k * np.nan_to_num(uy), y)


@single_threaded
def mode_shape(config: Stack | Parameters, *args, **keywords) -> ModeShape:
    """``mode_shape(stack, mode, amplitude=1e-9)`` or ``mode_shape(params, case, vessel, mode,
    amplitude=1e-9)``: the fields of ``mode`` (from :func:`solver.modes.find_modes` with the
    same configuration)."""
    return ModeShape(config, *args, **keywords)


def streamlines(shape: ModeShape, phase: float = 0.0, density: float = 1.0, size: int = 100,
                fluid_only: bool = False, method: str = "auto", member: str = "cos") -> list[np.ndarray]:
    """Streamlines of the instantaneous velocity (real field at ``phase``; the real shape of an
    overdamped mode) as polylines (N, 2) in m.

    ``method``: 'vtk' (VTK's vtkStreamTracer, Runge-Kutta 4-5, seeds on a regular lattice so that
    the closed Stokes eddies are found; no rendering, so no OpenGL), 'matplotlib' (streamplot),
    or 'auto' (VTK when installed)."""
    gx = shape.grid("velocity_x", size, phase, member=member)
    gy = shape.grid("velocity_y", size, phase, member=member)
    mask = gx.region < 0
    if fluid_only:
        mask |= ~np.isin(gx.region, shape.indices("fluid"))
    u = np.where(mask, 0.0, np.nan_to_num(gx.values))
    v = np.where(mask, 0.0, np.nan_to_num(gy.values))
    if method == "auto":
        try:
            import vtkmodules.vtkFiltersFlowPaths  # noqa: F401
            method = "vtk"
        except ImportError:
            method = "matplotlib"
    if method == "vtk":
        return _vtk_streamlines(gx.x, u, v, mask, density, shape.outer_radius)
    if method != "matplotlib":
        raise ValueError(f"method must be 'auto', 'vtk' or 'matplotlib' (got {method!r})")
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    sp = ax.streamplot(gx.x, gx.y, np.ma.array(u, mask=mask), np.ma.array(v, mask=mask), density=density)
    return _join_segments(sp.lines.get_segments())


def _vtk_streamlines(x, u, v, mask, density, radius) -> list[np.ndarray]:
    from vtkmodules.util import numpy_support
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPolyData
    from vtkmodules.vtkFiltersFlowPaths import vtkStreamTracer

    size = x.size
    image = vtkImageData()
    image.SetDimensions(size, size, 1)
    image.SetOrigin(x[0], x[0], 0.0)
    image.SetSpacing(x[1] - x[0], x[1] - x[0], 1.0)
    vec = np.zeros((size * size, 3))
    vec[:, 0], vec[:, 1] = u.ravel(), v.ravel()
    arr = numpy_support.numpy_to_vtk(vec, deep=True)
    arr.SetName("velocity")
    image.GetPointData().SetVectors(arr)
    lattice = np.linspace(x[0], x[-1], int(10 * density) + 2)[1:-1]
    sx, sy = np.meshgrid(lattice, lattice)
    ij = np.clip(((np.stack([sy, sx]) - x[0]) / (x[1] - x[0])).round().astype(int), 0, size - 1)
    keep = ~mask[ij[0], ij[1]]
    points = vtkPoints()
    for a, b in zip(sx[keep], sy[keep]):
        points.InsertNextPoint(a, b, 0.0)
    seeds = vtkPolyData()
    seeds.SetPoints(points)
    tracer = vtkStreamTracer()
    tracer.SetInputData(image)
    tracer.SetSourceData(seeds)
    tracer.SetIntegratorTypeToRungeKutta45()
    tracer.SetIntegrationDirectionToBoth()
    tracer.SetIntegrationStepUnit(2)           # cell lengths
    tracer.SetInitialIntegrationStep(0.5)
    tracer.SetMaximumPropagation(3 * radius)
    tracer.SetMaximumNumberOfSteps(400)
    tracer.SetTerminalSpeed(1e-300)
    tracer.Update()
    out = tracer.GetOutput()
    if out.GetNumberOfPoints() == 0:
        return []
    pts = numpy_support.vtk_to_numpy(out.GetPoints().GetData())[:, :2]
    cells = out.GetLines()
    conn = numpy_support.vtk_to_numpy(cells.GetConnectivityArray())
    offsets = numpy_support.vtk_to_numpy(cells.GetOffsetsArray())
    return [pts[conn[offsets[i]:offsets[i + 1]]] for i in range(len(offsets) - 1)
            if offsets[i + 1] - offsets[i] >= 2]


def _join_segments(segments) -> list[np.ndarray]:
    """Streamlines as polylines; consecutive pieces that share an end point are merged."""
    lines: list[np.ndarray] = []
    for seg in segments:
        seg = np.asarray(seg, dtype=float)
        if len(seg) < 2:
            continue
        if lines and np.allclose(lines[-1][-1], seg[0]):
            lines[-1] = np.vstack([lines[-1], seg[1:]])
        else:
            lines.append(seg)
    return lines
