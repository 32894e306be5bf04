"""A configuration as data: concentric layers from the centre outward, and their presets.

A :class:`Stack` is an ordered tuple of :class:`Layer` s, each a ``fluid`` (density ``rho``
kg/m^3, viscosity ``eta`` Pa s, speed of sound ``c`` m/s, ``inf``: incompressible) or a ``solid``
(density ``rho``, Young's modulus ``E`` Pa, Poisson ratio ``poisson``, plane strain) between the
previous layer's outer radius (or ``inner_radius``) and its own ``outer_radius`` (m).

* ``inner_radius`` = 0: the first layer contains the centre (regular at r = 0); > 0: vacuum inside
  and a traction-free bore.
* ``outer_boundary``: ``rigid`` (no slip: u = 0) or ``free`` (traction-free).

At every interface u_r, u_theta, sigma_rr and sigma_rtheta are continuous (paper Eqs. 18-19).
The nondimensional frequency is Omega = omega L^2 / nu_reference, with L the inner radius (or the
first layer's outer radius when the first layer holds the centre) and nu_reference the outermost
fluid's eta / rho (1e-6 m^2/s without a fluid), unless given: the paper's configurations are
:func:`paper` stacks, scaled as the paper is (L = a1, nu = eta2 / rho_f2, also in vacuum).

JSON (:func:`from_dict`, :meth:`Stack.as_dict`)::

    {"inner_radius": 0,
     "layers": [{"medium": "fluid", "outer_radius": 5e-6, "rho": 1000, "eta": 0.01, "c": 1500},
                {"medium": "solid", "outer_radius": 5.5e-6, "rho": 1200, "E": 2e6, "poisson": 0.4}],
     "outer_boundary": "rigid"}

No numerics here: the description, its validation and the presets.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from typing import Any

from . import media
from .params import PAPER, ParameterError, Parameters, check_case

MEDIA = ("fluid", "solid")
OUTER_BOUNDARIES = ("rigid", "free")
#: the material keys of each medium, SI units
MATERIAL_KEYS = {"fluid": ("rho", "eta", "c"), "solid": ("rho", "E", "poisson")}
UNITS = {"outer_radius": "m", "inner_radius": "m", "rho": "kg/m^3", "eta": "Pa s", "c": "m/s",
         "E": "Pa", "poisson": "", "nu_reference": "m^2/s"}
#: kinematic viscosity of the time scale of a stack without a fluid (m^2/s)
NU_WITHOUT_FLUID = 1e-6
#: more layers than this are refused (the determinant has 4 columns a layer)
MAX_LAYERS = 16


class StackError(ParameterError):
    """A stack that is not physical; the message names the layer (by index) and the rule."""


@dataclass(frozen=True)
class Layer:
    """One homogeneous layer: ``medium`` 'fluid' or 'solid', ``outer_radius`` (m), the material
    (see the module docstring) and a ``label`` shown in displays (never used to find a layer)."""

    medium: str
    outer_radius: float
    rho: float
    eta: float | None = None
    c: float | None = None
    E: float | None = None
    poisson: float | None = None
    label: str = ""

    @classmethod
    def fluid(cls, outer_radius: float, rho: float, eta: float, c: float = math.inf,
              label: str = "") -> Layer:
        return cls("fluid", float(outer_radius), float(rho), eta=float(eta), c=float(c), label=label)

    @classmethod
    def solid(cls, outer_radius: float, rho: float, E: float, poisson: float, label: str = "") -> Layer:
        return cls("solid", float(outer_radius), float(rho), E=float(E), poisson=float(poisson),
                   label=label)

    @property
    def is_fluid(self) -> bool:
        return self.medium == "fluid"

    @property
    def material(self) -> media.Medium:
        """The medium of :mod:`solver.media` (SI)."""
        if self.is_fluid:
            return media.Fluid(self.rho, self.eta, self.c)
        return media.Solid(self.rho, self.E, self.poisson)

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"medium": self.medium, "outer_radius": self.outer_radius}
        for key in MATERIAL_KEYS[self.medium]:
            value = getattr(self, key)
            d[key] = "inf" if math.isinf(value) else value
        if self.label:
            d["label"] = self.label
        return d


@dataclass(frozen=True)
class Stack:
    """Concentric layers from the centre outward (see the module docstring)."""

    layers: tuple[Layer, ...]
    inner_radius: float = 0.0
    outer_boundary: str = "rigid"
    nu_reference: float | None = None
    name: str = field(default="custom", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "layers", tuple(self.layers))
        validate(self)

    # ---- geometry --------------------------------------------------------------------------
    def radii(self, i: int) -> tuple[float, float]:
        """(inner, outer) radius of layer i (m)."""
        inner = self.inner_radius if i == 0 else self.layers[i - 1].outer_radius
        return inner, self.layers[i].outer_radius

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return [self.radii(i) for i in range(len(self.layers))]

    @property
    def outer_radius(self) -> float:
        return self.layers[-1].outer_radius

    def labels(self) -> list[str]:
        """A display name per layer: its label, or '<medium> <index>'."""
        return [layer.label or f"{layer.medium} {i}" for i, layer in enumerate(self.layers)]

    def indices(self, medium: str) -> list[int]:
        """Indices of the layers of ``medium`` ('fluid' or 'solid')."""
        return [i for i, layer in enumerate(self.layers) if layer.medium == medium]

    # ---- scales ----------------------------------------------------------------------------
    @property
    def length(self) -> float:
        """L (m): the inner radius, or the first layer's outer radius if it holds the centre."""
        return self.inner_radius if self.inner_radius > 0 else self.layers[0].outer_radius

    @property
    def nu(self) -> float:
        """nu_reference (m^2/s): given, or the outermost fluid's eta/rho, or 1e-6 without fluid."""
        if self.nu_reference is not None:
            return self.nu_reference
        fluids = self.indices("fluid")
        if not fluids:
            return NU_WITHOUT_FLUID
        last = self.layers[fluids[-1]]
        return last.eta / last.rho

    @property
    def time_scale(self) -> float:
        """L^2 / nu (s): omega times this is the nondimensional Omega."""
        return self.length**2 / self.nu

    def nu_source(self) -> str:
        if self.nu_reference is not None:
            return "given"
        fluids = self.indices("fluid")
        return f"layer {fluids[-1]} (outermost fluid)" if fluids else "no fluid: 1e-6 m^2/s"

    # ---- data ------------------------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"inner_radius": self.inner_radius,
                             "layers": [layer.as_dict() for layer in self.layers],
                             "outer_boundary": self.outer_boundary}
        if self.nu_reference is not None:
            d["nu_reference"] = self.nu_reference
        return d

    def to_json(self, **kw) -> str:
        return json.dumps(self.as_dict(), **kw)

    def replace_layer(self, i: int, **changes: Any) -> Stack:
        """A copy with layer i's fields changed (validated)."""
        layers = list(self.layers)
        layers[i] = replace(layers[i], **changes)
        return replace(self, layers=tuple(layers))

    def replace(self, **changes: Any) -> Stack:
        """A copy with fields changed (validated), as :func:`dataclasses.replace`."""
        return replace(self, **changes)

    @property
    def first_solid(self) -> Layer | None:
        """The innermost solid layer (the paper's ring), or None in a stack of fluids only."""
        return next((layer for layer in self.layers if not layer.is_fluid), None)


# ---------------------------------------------------------------------------------------------
# validation and parsing
# ---------------------------------------------------------------------------------------------

def _number(where: str, key: str, value: Any, allow_inf: bool = False) -> float:
    if isinstance(value, str) and value.strip().lower() in ("inf", "infinity") and allow_inf:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StackError(f"{where}: {key} must be a number (got {value!r})")
    value = float(value)
    if math.isnan(value):
        raise StackError(f"{where}: {key} must be a number (got NaN)")
    if math.isinf(value) and not (allow_inf and value > 0):
        raise StackError(f"{where}: {key} must be finite (got {value})")
    return value


def validate(stack: Stack) -> None:
    """Raise :class:`StackError` naming the layer and the rule broken; None otherwise."""
    if not stack.layers:
        raise StackError("stack: it needs at least one layer (got none)")
    if len(stack.layers) > MAX_LAYERS:
        raise StackError(f"stack: at most {MAX_LAYERS} layers (got {len(stack.layers)})")
    inner = _number("stack", "inner_radius", stack.inner_radius)
    if inner < 0:
        raise StackError(f"stack: inner_radius must be >= 0 (got {inner:g} m)")
    if stack.outer_boundary not in OUTER_BOUNDARIES:
        raise StackError(f"stack: outer_boundary must be one of {', '.join(OUTER_BOUNDARIES)} "
                         f"(got {stack.outer_boundary!r})")
    if stack.nu_reference is not None:
        nu = _number("stack", "nu_reference", stack.nu_reference)
        if nu <= 0:
            raise StackError(f"stack: nu_reference must be positive (got {nu:g} m^2/s)")
    previous = inner
    for i, layer in enumerate(stack.layers):
        where = f"layer {i}"
        if not isinstance(layer, Layer):
            raise StackError(f"{where}: must be a Layer (got {type(layer).__name__})")
        if layer.medium not in MEDIA:
            raise StackError(f"{where}: medium must be 'fluid' or 'solid' (got {layer.medium!r})")
        r = _number(where, "outer_radius", layer.outer_radius)
        if not r > previous:
            what = "inner_radius" if i == 0 else f"layer {i - 1}'s outer_radius"
            raise StackError(f"{where}: radii must increase: outer_radius {r:.6g} m must exceed "
                             f"{what} {previous:.6g} m")
        previous = r
        for key in MATERIAL_KEYS[layer.medium]:
            value = getattr(layer, key)
            if value is None:
                raise StackError(f"{where}: a {layer.medium} needs {key} ({UNITS[key] or '-'})")
            value = _number(where, key, value, allow_inf=key == "c")
            if key == "poisson":
                if not -1.0 < value < 0.5:
                    raise StackError(f"{where}: poisson must lie in (-1, 0.5) (got {value:g})")
            elif value <= 0:
                raise StackError(f"{where}: {key} must be positive (got {value:g} {UNITS[key]})".rstrip())
        other = MATERIAL_KEYS["solid" if layer.is_fluid else "fluid"]
        for key in set(other) - set(MATERIAL_KEYS[layer.medium]):
            if getattr(layer, key) is not None:
                raise StackError(f"{where}: a {layer.medium} has no {key}")


_TOP_KEYS = {"inner_radius", "layers", "outer_boundary", "nu_reference", "name"}


def from_dict(data: Any) -> Stack:
    """A :class:`Stack` from its JSON form (see the module docstring); :class:`StackError` names
    the layer and the rule for any bad entry (unknown keys included)."""
    if not isinstance(data, dict):
        raise StackError(f"stack: must be a JSON object (got {type(data).__name__})")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise StackError(f"stack: unknown key {sorted(unknown)[0]!r}; known: {', '.join(sorted(_TOP_KEYS))}")
    raw = data.get("layers")
    if not isinstance(raw, list) or not raw:
        raise StackError("stack: 'layers' must be a non-empty list of layers")
    layers = []
    for i, entry in enumerate(raw):
        where = f"layer {i}"
        if not isinstance(entry, dict):
            raise StackError(f"{where}: must be a JSON object (got {type(entry).__name__})")
        medium = entry.get("medium")
        if medium not in MEDIA:
            raise StackError(f"{where}: medium must be 'fluid' or 'solid' (got {medium!r})")
        allowed = {"medium", "outer_radius", "label", *MATERIAL_KEYS[medium]}
        unknown = set(entry) - allowed
        if unknown:
            raise StackError(f"{where}: unknown key {sorted(unknown)[0]!r} for a {medium}; "
                             f"known: {', '.join(sorted(allowed))}")
        for key in ("outer_radius", *MATERIAL_KEYS[medium]):
            if key not in entry:
                raise StackError(f"{where}: a {medium} needs {key} ({UNITS[key] or '-'})")
        values = {key: _number(where, key, entry[key], allow_inf=key == "c")
                  for key in ("outer_radius", *MATERIAL_KEYS[medium])}
        label = entry.get("label", "")
        if not isinstance(label, str):
            raise StackError(f"{where}: label must be a string")
        layers.append(Layer(medium=medium, label=label, **values))
    inner = _number("stack", "inner_radius", data.get("inner_radius", 0.0))
    nu = data.get("nu_reference")
    nu = None if nu is None else _number("stack", "nu_reference", nu)
    name = data.get("name", "custom")
    return Stack(tuple(layers), inner, data.get("outer_boundary", "rigid"), nu, str(name))


def from_json(text: str) -> Stack:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise StackError(f"stack: not valid JSON ({exc.msg} at line {exc.lineno}, "
                         f"column {exc.colno})") from None
    return from_dict(data)


def load(path: str) -> Stack:
    """A stack from a JSON file."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as exc:
        raise StackError(f"stack: cannot read {path} ({exc.strerror})") from None
    return from_json(text)


# ---------------------------------------------------------------------------------------------
# presets
# ---------------------------------------------------------------------------------------------

def paper(params: Parameters = PAPER, case: str = "both", vessel: str = "rigid") -> Stack:
    """One of the paper's six configurations (Fig. 1): ``case`` vacuum / outer / both, ``vessel``
    rigid / elastic, scaled as the paper is (L = a1, nu = eta2 / rho_f2)."""
    check_case(case, vessel)
    p = params
    layers = []
    if case == "both":
        layers.append(Layer.fluid(p.a1, p.rho_f1, p.eta1, p.c1, label="inner fluid"))
    layers.append(Layer.solid(p.a2, p.rho_s1, p.E1, p.poisson1, label="ring"))
    boundary = "free"
    if case != "vacuum":
        layers.append(Layer.fluid(p.a3, p.rho_f2, p.eta2, p.c2, label="outer fluid"))
        if vessel == "elastic":
            layers.append(Layer.solid(p.a4, p.rho_s2, p.E2, p.poisson2, label="vessel"))
        else:
            boundary = "rigid"
    return Stack(tuple(layers), 0.0 if case == "both" else p.a1, boundary, p.nu2,
                 name=f"{case}/{vessel}" if case != "vacuum" else "vacuum")


def _examples(p: Parameters) -> dict[str, Stack]:
    gold = {"rho": 19300.0, "E": 79e9, "poisson": 0.42}
    fluid1 = (p.rho_f1, p.eta1, p.c1)
    fluid2 = (p.rho_f2, p.eta2, p.c2)
    return {
        # the paper's ring with a 50 nm gold film on its outer face, fluid inside and out
        "coated-ring": Stack((Layer.fluid(p.a1, *fluid1, label="inner fluid"),
                              Layer.solid(p.a2, p.rho_s1, p.E1, p.poisson1, label="ring"),
                              Layer.solid(p.a2 + 50e-9, gold["rho"], gold["E"], gold["poisson"],
                                          label="coating"),
                              Layer.fluid(p.a3, *fluid2, label="outer fluid")),
                             0.0, "rigid", name="coated-ring"),
        # the paper's elastic vessel lined inside with a soft polymer, free outside
        "two-layer-vessel": Stack((Layer.fluid(p.a1, *fluid1, label="inner fluid"),
                                   Layer.solid(p.a2, p.rho_s1, p.E1, p.poisson1, label="ring"),
                                   Layer.fluid(p.a3, *fluid2, label="outer fluid"),
                                   Layer.solid(p.a3 + 0.5e-6, p.rho_s1, p.E1, p.poisson1, label="liner"),
                                   Layer.solid(p.a4 + 0.5e-6, p.rho_s2, p.E2, p.poisson2, label="vessel")),
                                  0.0, "free", name="two-layer-vessel"),
        # a ring holding a fluid drop, nothing outside (no surface tension: free surface)
        "drop": Stack((Layer.fluid(p.a1, *fluid1, label="drop"),
                       Layer.solid(p.a2, p.rho_s1, p.E1, p.poisson1, label="ring")),
                      0.0, "free", name="drop"),
        # a solid elastic core in the paper's fluid and rigid vessel
        "solid-core": Stack((Layer.solid(p.a2, p.rho_s1, p.E1, p.poisson1, label="core"),
                             Layer.fluid(p.a3, *fluid2, label="outer fluid")),
                            0.0, "rigid", name="solid-core"),
        # the paper's fluid in its elastic vessel, no ring
        "vessel-only": Stack((Layer.fluid(p.a3, *fluid2, label="fluid"),
                              Layer.solid(p.a4, p.rho_s2, p.E2, p.poisson2, label="vessel")),
                             0.0, "free", name="vessel-only"),
    }


#: names of the presets besides the paper's ('<case>/<vessel>', e.g. 'both/rigid', or 'vacuum')
EXAMPLES = ("coated-ring", "two-layer-vessel", "drop", "solid-core", "vessel-only")


def preset(name: str, params: Parameters = PAPER) -> Stack:
    """A named stack built on ``params`` (Table 1 by default): 'vacuum', '<case>/<vessel>'
    (outer or both, rigid or elastic: the paper's) or one of :data:`EXAMPLES`."""
    if name == "vacuum":
        return paper(params, "vacuum", "rigid")
    if "/" in name:
        case, vessel = name.split("/", 1)
        return paper(params, case, vessel)
    examples = _examples(params)
    if name not in examples:
        raise StackError(f"preset must be one of vacuum, outer/rigid, outer/elastic, both/rigid, "
                         f"both/elastic, {', '.join(EXAMPLES)} (got {name!r})")
    return examples[name]


def inertial_scales(stack: Stack) -> tuple[float, float, float, float]:
    """(L m, T s, rho_ref kg/m^3, S Pa) that make the discretised methods' matrices O(1): the
    stack's length and time scales, the outermost fluid's density (else the first layer's) and
    S = rho_ref L^2 / T^2 (for the paper: eta2 / T)."""
    L, T = stack.length, stack.time_scale
    fluids = stack.indices("fluid")
    rho_ref = stack.layers[fluids[-1] if fluids else 0].rho
    return L, T, rho_ref, rho_ref * L**2 / T**2


def configuration(config: Stack | Parameters, args: tuple, names: tuple[str, ...],
                  defaults: tuple = (), keywords: dict | None = None) -> tuple[Stack, tuple, str, str]:
    """The arguments of an API call made as ``f(stack, *rest)`` or, for the paper's
    configurations, ``f(params, case, vessel, *rest)``: (stack, the values of ``names`` from
    ``rest``, then ``keywords`` (None: not given), then the trailing ``defaults``, case label,
    vessel label).  A stack is labelled by its name and outer boundary."""
    if isinstance(config, Stack):
        rest, case, vessel = tuple(args), config.name, config.outer_boundary
    elif isinstance(config, Parameters):
        if len(args) < 2:
            raise TypeError("with Parameters give the case and the vessel: f(params, case, vessel, ...)")
        case, vessel, rest = args[0], args[1], tuple(args[2:])
        config = paper(config, case, vessel)
    else:
        raise TypeError(f"expected a Stack or Parameters (got {type(config).__name__})")
    if len(rest) > len(names):
        raise TypeError(f"too many arguments: expected {', '.join(names)}")
    given = {k: v for k, v in (keywords or {}).items() if v is not None}
    unknown = set(given) - set(names)
    if unknown:
        raise TypeError(f"unexpected keyword argument {sorted(unknown)[0]!r}")
    values = list(rest)
    for i in range(len(rest), len(names)):
        if names[i] in given:
            values.append(given.pop(names[i]))
        elif i >= len(names) - len(defaults):
            values.append(defaults[i - (len(names) - len(defaults))])
        else:
            raise TypeError(f"missing argument {names[i]!r}")
    if given:
        raise TypeError(f"{sorted(given)[0]!r} given twice")
    return config, tuple(values), case, vessel


def topology(stack: Stack) -> tuple:
    """What fixes the zeros of D at Omega = 0: the media in order, which fluids are
    incompressible, the bore and the outer boundary (hashable)."""
    return (stack.inner_radius > 0, stack.outer_boundary,
            tuple((layer.medium, layer.is_fluid and math.isinf(layer.c)) for layer in stack.layers))


def canonical(key: tuple) -> Stack:
    """A well-conditioned stack of the given :func:`topology`: its zeros at Omega = 0 are those of
    every stack of that topology.  Layers 1 um thick (radii 1, 2, 3 ... um past a 1 um bore),
    Table 1's fluid, solids of Table 1's density and Poisson ratio with E = 200 MPa (stiff enough
    that the slow overdamped roots of thin soft bodies lie above 1e-5 of the frequency scale, the
    n = 2, 3 roots of an 8-layer stack included; 2 MPa put them at 1e-4)."""
    bore, boundary, media_ = key
    p = PAPER
    layers, r = [], 1e-6 * (2 if bore else 1)
    for medium, incompressible in media_:
        if medium == "fluid":
            layers.append(Layer.fluid(r, p.rho_f2, p.eta2, math.inf if incompressible else p.c2))
        else:
            layers.append(Layer.solid(r, p.rho_s1, 2e8, p.poisson1))
        r += 1e-6
    return Stack(tuple(layers), 1e-6 if bore else 0.0, boundary, p.nu2, name="canonical")
