"""The explorer's declarative state: sidebar values in display units, selection, URL round trip."""

from __future__ import annotations

import math
from urllib.parse import urlencode

import param

from solver.fields import QUANTITIES
from solver.maps import QUANTITIES as MAP_QUANTITIES
from solver.params import CASES, N_MAX, PRESETS, VESSELS, ParameterError, Parameters, names
from solver.sweep import DERIVED

from .configs import STACKS, compact, is_json, parse
from .limits import DEFAULT, Limits
from .units import SLIDERS, SPEC

#: the field view's quantities (the solver's registry); the URL's ``quantity`` takes these names
QUANTITY_NAMES = tuple(QUANTITIES)


#: what a sweep or a map may vary: the derived quantities of solver.sweep, then every parameter
SWEEPABLE = (*DERIVED, *names())
#: the tabs under the spectrum, in their order (their titles: app.views.extras.TAB_TITLES)
TABS = ("field", "3d", "sweep", "roots", "profiles", "map", "fem")


class SweepSettings(param.Parameterized):
    """The sweep of one quantity (the paper's Figs 3, 4)."""

    quantity = param.Selector(default="gap", objects=list(SWEEPABLE), doc="the quantity swept")
    lo = param.Number(0.1e-6, doc="first value (SI)")
    hi = param.Number(15e-6, doc="last value (SI)")
    points = param.Integer(25, bounds=(3, 10000), doc="values swept")
    log = param.Boolean(True, doc="logarithmic spacing")


#: the quantities a radial profile can show (linear in the mode: a jump across an interface means
#: something) and the default ones (the paper's Figs 5-7)
PROFILE_QUANTITIES = tuple(name for name, q in QUANTITIES.items() if q.linear)


class ProfileSettings(param.Parameterized):
    """Radial profiles (the paper's Figs 5-7): which fields, at which angle, real or complex."""

    quantities = param.ListSelector(default=["velocity_r", "velocity_theta", "stress_rr"],
                                    objects=list(PROFILE_QUANTITIES), doc="the fields against r")
    theta = param.Number(20.0, bounds=(0.0, 180.0), doc="the angle θ of the profile (degrees)")
    show = param.Selector(default="real", objects=["real", "complex"],
                          doc="the real part at the phase, or magnitude and phase")


class MapSettings(param.Parameterized):
    """A map of two parameters: the two axes (a sweepable quantity, its range, points, spacing) and
    the quantity drawn (a key of :data:`solver.maps.QUANTITIES`)."""

    x = param.Selector(default="gap", objects=list(SWEEPABLE), doc="the quantity along the columns")
    x_from = param.Number(1e-6, doc="first column value (SI)")
    x_to = param.Number(20e-6, doc="last column value (SI)")
    x_points = param.Integer(12, bounds=(2, 60), doc="columns")
    x_log = param.Boolean(True, doc="logarithmic spacing of the columns")
    y = param.Selector(default="E2/E1", objects=list(SWEEPABLE), doc="the quantity along the rows")
    y_from = param.Number(1.0, doc="first row value (SI)")
    y_to = param.Number(1e3, doc="last row value (SI)")
    y_points = param.Integer(10, bounds=(2, 60), doc="rows")
    y_log = param.Boolean(True, doc="logarithmic spacing of the rows")
    quantity = param.Selector(default="natural_frequency", objects=list(MAP_QUANTITIES), doc="what is drawn")


#: the finite-element meshes offered: name -> solver.fem refine factor (sized for the mode's n: at 1,
#: every Table 2 root to 1e-4 with 30k-160k unknowns)
FEM_MESHES = {"coarse": 0.5, "medium": 0.75, "fine": 1.0}


#: the fields of the finite-element tab's pair (names of solver.fem.FIELD_QUANTITIES)
FEM_QUANTITIES = ("vorticity", "pressure", "speed", "displacement")


class FemSettings(param.Parameterized):
    """The finite-element tab: the ring's geometry beyond concentric circles, the mesh, and the field
    shown for the pair."""

    eccentricity = param.Number(0.0, bounds=(-0.8, 0.8), step=0.05,
                                doc="the ring's offset e from the vessel's centre, as a fraction of the gap")
    ellipticity = param.Number(1.0, bounds=(0.5, 2.0), step=0.05, doc="the ring's semi-axis ratio b/a")
    mesh = param.Selector(default="medium", objects=list(FEM_MESHES), doc="element size")
    quantity = param.Selector(default="vorticity", objects=list(FEM_QUANTITIES),
                              doc="the field drawn for the pair's two members")


def _num(attr: str, default: float) -> param.Number:
    s = SPEC[attr]
    return param.Number(default, bounds=(s.start, s.end), doc=s.label)


class ExplorerState(param.Parameterized):
    """Everything the views depend on.  Radii are edited as thicknesses (so a1 < a2 < a3 < a4 holds
    by construction), moduli and viscosities as log10 of the SI value."""

    preset = param.Selector(default="paper", objects=list(PRESETS))
    case = param.Selector(default="both", objects=list(CASES))
    vessel = param.Selector(default="rigid", objects=list(VESSELS))
    stack = param.String(default="", doc="a stack instead of the paper's case: a preset or compact JSON")
    n_min = param.Integer(0, bounds=(0, N_MAX))
    n_max = param.Integer(10, bounds=(0, N_MAX))
    n = param.Integer(2, bounds=(0, N_MAX), doc="selected circumferential number")
    index = param.Integer(0, bounds=(0, 9), doc="selected root (0 = lowest |omega|)")
    count = param.Integer(3, bounds=(1, 6), doc="roots per n")
    units = param.Selector(default="nondim", objects=["nondim", "Hz", "rad/s"])
    overlay = param.Boolean(False, doc="overlay the other cases on the spectrum")
    eta_linked = param.Boolean(True, doc="one viscosity for both fluids")
    incompressible = param.Boolean(False, doc="c1 = c2 = inf")
    quantity = param.Selector(default="speed", objects=list(QUANTITY_NAMES), doc="the field view's quantity")
    phase = param.Number(0.0, bounds=(0.0, 2 * math.pi))
    arrows = param.Boolean(True, doc="velocity arrows on the field")
    streamlines = param.Boolean(True, doc="streamlines on the field")
    member = param.Selector(default="cos", objects=["cos", "sin"], doc="member of the degenerate pair")
    decay = param.Number(0.0, bounds=(0.0, 3.0), doc="time t/tau of an overdamped mode's decay view")
    tab = param.Selector(default="field", objects=list(TABS), doc="the view under the spectrum")
    present = param.Boolean(False, doc="presentation: larger fonts, sidebar folded, spectrum beside the view")
    theme = param.Selector(default="default", objects=["default", "dark"], doc="the page's colours")
    sweep = param.ClassSelector(class_=SweepSettings, default=SweepSettings(), instantiate=True)
    map = param.ClassSelector(class_=MapSettings, default=MapSettings(), instantiate=True)
    profiles = param.ClassSelector(class_=ProfileSettings, default=ProfileSettings(), instantiate=True)
    fem = param.ClassSelector(class_=FemSettings, default=FemSettings(), instantiate=True)
    commit = param.Event(doc="a slider was released: expensive views update")

    a1_um = _num("a1_um", 5.0)
    ring_um = _num("ring_um", 0.5)
    gap_um = _num("gap_um", 9.5)
    vessel_um = _num("vessel_um", 0.5)
    log_E1 = _num("log_E1", math.log10(2e6))
    log_E2 = _num("log_E2", math.log10(6e7))
    rho_s1 = _num("rho_s1", 1200.0)
    rho_s2 = _num("rho_s2", 1200.0)
    poisson1 = _num("poisson1", 0.4)
    poisson2 = _num("poisson2", 0.4)
    rho_f1 = _num("rho_f1", 1000.0)
    rho_f2 = _num("rho_f2", 1000.0)
    log_eta1 = _num("log_eta1", -2.0)
    log_eta2 = _num("log_eta2", -2.0)
    c1 = _num("c1", 1500.0)
    c2 = _num("c2", 1500.0)

    def parameters(self) -> Parameters:
        """The SI :class:`Parameters` (raises ParameterError for an impossible combination)."""
        a1 = self.a1_um * 1e-6
        a2 = a1 + self.ring_um * 1e-6
        a3 = a2 + self.gap_um * 1e-6
        a4 = a3 + self.vessel_um * 1e-6
        eta2 = 10.0**self.log_eta2
        eta1 = eta2 if self.eta_linked else 10.0**self.log_eta1
        c1, c2 = (math.inf, math.inf) if self.incompressible else (self.c1, self.c2)
        return Parameters(
            a1=a1,
            a2=a2,
            a3=a3,
            a4=a4,
            rho_f1=self.rho_f1,
            rho_f2=self.rho_f2,
            eta1=eta1,
            eta2=eta2,
            c1=c1,
            c2=c2,
            rho_s1=self.rho_s1,
            rho_s2=self.rho_s2,
            E1=10.0**self.log_E1,
            E2=10.0**self.log_E2,
            poisson1=self.poisson1,
            poisson2=self.poisson2,
        )

    def apply_limits(self, limits: Limits) -> None:
        """Bound this session's integers by the server's limits (the widgets follow the bounds)."""
        for name in ("n_min", "n_max", "n"):
            self.param[name].bounds = (0, limits.n_max)
        self.param["index"].bounds = (0, limits.index_max)
        self.param["count"].bounds = (1, limits.count_max)
        points = max(2, min(60, limits.map_points_max // 2))
        for which in ("x", "y"):
            self.map.param[f"{which}_points"].bounds = (2, points)

    @property
    def configuration(self) -> str:
        """The configuration key the solver tasks take: the stack, or the paper's case."""
        return self.stack or self.case

    def ns(self) -> list[int]:
        lo, hi = sorted((self.n_min, self.n_max))
        return list(range(lo, hi + 1))


def slider_values(p: Parameters) -> dict[str, float | bool]:
    """The state attributes that represent ``p``; raises ParameterError when one is out of range."""
    values: dict[str, float | bool] = {
        "a1_um": p.a1 * 1e6,
        "ring_um": (p.a2 - p.a1) * 1e6,
        "gap_um": (p.a3 - p.a2) * 1e6,
        "vessel_um": (p.a4 - p.a3) * 1e6,
        "log_E1": math.log10(p.E1),
        "log_E2": math.log10(p.E2),
        "rho_s1": p.rho_s1,
        "rho_s2": p.rho_s2,
        "poisson1": p.poisson1,
        "poisson2": p.poisson2,
        "rho_f1": p.rho_f1,
        "rho_f2": p.rho_f2,
        "log_eta1": math.log10(p.eta1),
        "log_eta2": math.log10(p.eta2),
    }
    incompressible = math.isinf(p.c1) or math.isinf(p.c2)
    if not incompressible:
        values.update(c1=p.c1, c2=p.c2)
    for attr, v in values.items():
        s = SPEC[attr]
        if not s.start - 1e-9 * abs(s.start) <= v <= s.end + 1e-9 * abs(s.end):
            shown = f"{10**s.start:.3g} to {10**s.end:.3g}" if s.log else f"{s.start:g} to {s.end:g}"
            raise ParameterError(f"{s.label} is outside the explorer's range ({shown} {s.unit})")
        # within 1e-9 of a bound is on it (a URL's a3 = 5.6e-6 past a2 = 5.5e-6 is a gap of
        # 0.0999999999999999 um, which the slider's bound 0.1 would refuse with a traceback)
        values[attr] = min(max(v, s.start), s.end)
    values["incompressible"] = incompressible
    values["eta_linked"] = p.eta1 == p.eta2
    return values


def apply_parameters(state: ExplorerState, p: Parameters) -> None:
    state.param.update(**slider_values(p))


def _parse_float(text: str) -> float:
    v = float(text)
    if math.isnan(v):
        raise ValueError("NaN")
    return v


#: the URL's keys (their names are public: shared links) -> (sub-object of the state or "", attribute)
URL_FIELDS: dict[str, tuple[str, str]] = {
    "case": ("", "case"), "vessel": ("", "vessel"), "units": ("", "units"), "quantity": ("", "quantity"),
    "n": ("", "n"), "index": ("", "index"), "nmin": ("", "n_min"), "nmax": ("", "n_max"),
    "count": ("", "count"), "overlay": ("", "overlay"), "phase": ("", "phase"),
    "arrows": ("", "arrows"), "stream": ("", "streamlines"), "member": ("", "member"), "tab": ("", "tab"),
    "decay": ("", "decay"),
    "present": ("", "present"), "theme": ("", "theme"),
    "sweep": ("sweep", "quantity"), "sweep_from": ("sweep", "lo"), "sweep_to": ("sweep", "hi"),
    "sweep_points": ("sweep", "points"), "sweep_log": ("sweep", "log"),
    **{f"map_{k}": ("map", k) for k in MapSettings.param if k != "name"},
    "profiles": ("profiles", "quantities"), "profiles_theta": ("profiles", "theta"),
    "profiles_show": ("profiles", "show"),
    **{f"fem_{k}": ("fem", k) for k in FemSettings.param if k != "name"},
}
#: integer keys beyond a server limit are clamped (with a message) rather than refused
URL_LIMITS = {"n": "n_max", "index": "index_max", "nmin": "n_max", "nmax": "n_max", "count": "count_max",
              "sweep_points": "sweep_points_max"}
TRUE, FALSE = ("1", "true", "True", "yes", "on"), ("0", "false", "False", "no", "off")


def _owner(state: ExplorerState, path: str) -> param.Parameterized:
    return getattr(state, path) if path else state


def _rule(p: param.Parameter) -> str:
    """What a URL value of parameter ``p`` must be, in words (from its type and bounds)."""
    if isinstance(p, param.Boolean):
        return "0 or 1"
    if isinstance(p, param.ListSelector):
        return "a comma-separated list of " + ", ".join(map(str, p.objects))
    if isinstance(p, param.Selector):
        return "one of " + ", ".join(map(str, p.objects))
    lo, hi = p.bounds or (None, None)
    kind = "an integer" if isinstance(p, param.Integer) else "a number"
    if lo is not None and hi is not None:
        return f"{kind} from {lo:g} to {hi:g}"
    return f"{kind} of at least {lo:g}" if lo is not None else kind


def _coerce(p: param.Parameter, text: str):
    """The value of URL text for parameter ``p`` (ValueError if it is not of the parameter's type;
    the bounds are checked by the parameter itself)."""
    if isinstance(p, param.Boolean):
        if text in TRUE or text in FALSE:
            return text in TRUE
        raise ValueError(text)
    if isinstance(p, param.ListSelector):
        items = [t for t in text.split(",") if t]
        if not items or any(t not in p.objects for t in items):
            raise ValueError(text)
        return items
    if isinstance(p, param.Selector):
        if text not in p.objects:
            raise ValueError(text)
        return text
    if isinstance(p, param.Integer):
        x = _parse_float(text)
        if not (math.isfinite(x) and x.is_integer()):
            raise ValueError(text)
        return int(x)
    if isinstance(p, param.Number):
        x = _parse_float(text)
        if not math.isfinite(x):
            raise ValueError(text)
        return x
    return text


def _set_field(state: ExplorerState, key: str, text: str, limits: Limits) -> list[str]:
    """Set URL field ``key`` from ``text``: [] or the messages (refused: the default stays)."""
    path, attr = URL_FIELDS[key]
    owner = _owner(state, path)
    p = owner.param[attr]
    try:
        value = _coerce(p, text)
        messages = []
        if key in URL_LIMITS and isinstance(value, int) and value >= (p.bounds or (0, 0))[0]:
            value, clamped = limits.clamp(URL_LIMITS[key], value, f"URL: {key}")
            messages = [clamped] if clamped else []
        owner.param.update(**{attr: value})    # the parameter's bounds and objects validate it
        return messages
    except ValueError:
        rule = f"an integer of at least {p.bounds[0]:g}" if key in URL_LIMITS else _rule(p)
        if key == "phase":
            rule = "a number from 0 to 2 pi rad"
        return [f"URL: {key} must be {rule} (got {text[:40]!r}); using the default {getattr(owner, attr)}"]


def query_values(arguments: dict | None) -> dict[str, str]:
    """A request's query arguments (Bokeh's ``{key: [bytes or str, ...]}``) as URL values: the
    last value of each key, decoded."""
    return {k: (v[-1].decode("utf-8", "replace") if isinstance(v[-1], bytes) else str(v[-1]))
            for k, v in (arguments or {}).items() if v}


def from_query(state: ExplorerState, args: dict[str, str], limits: Limits = DEFAULT) -> list[str]:
    """Set ``state`` from URL query values; returns one message per value that was invalid (that
    value keeps its default) or beyond the server's ``limits`` (clamped).  The fields of
    :data:`URL_FIELDS` are read and validated from their parameters' types, bounds and objects;
    the physical parameters are SI values (names as on the command line) relative to the preset."""
    messages: list[str] = []
    preset = args.get("preset", "paper")
    if preset not in PRESETS:
        messages.append(f"URL: preset must be one of {', '.join(PRESETS)} (got {preset!r}); using paper")
        preset = "paper"
    state.preset = preset
    for key in URL_FIELDS:
        if key in args:
            messages += _set_field(state, key, args[key], limits)
    if "stack" in args:
        text = args["stack"]
        try:
            if is_json(text):
                state.stack = compact(parse(text))
            elif text in STACKS:
                state.stack = text
            else:
                raise ParameterError(f"stack must be one of {', '.join(STACKS)} or a stack as JSON "
                                     f"(got {text[:40]!r})")
        except ParameterError as exc:
            messages.append(f"URL: {exc}; using the paper's case")
    messages += _physical_from_query(state, preset, args)
    if state.index >= state.count:
        state.count = min(state.index + 1, limits.count_max)
    unknown = sorted(set(args) - set(names()) - set(URL_FIELDS) - {"preset", "stack"})
    if unknown:
        messages.append(f"URL: unknown key(s) ignored: {', '.join(unknown)}")
    return messages


def _physical_from_query(state: ExplorerState, preset: str, args: dict[str, str]) -> list[str]:
    """The physical parameters of the URL (SI), each checked; a bad one keeps the preset's value."""
    messages: list[str] = []
    base = PRESETS[preset]
    changes: dict[str, float] = {}
    for key in names():
        if key in args:
            try:
                changes[key] = _parse_float(args[key])
            except ValueError:
                messages.append(f"URL: {key} must be a number (got {args[key]!r}); using the default")
    p = base
    try:
        p = base.replace(**changes)
        slider_values(p)
    except ParameterError:
        p = base
        for key, v in changes.items():  # one at a time, to name the culprit
            try:
                candidate = p.replace(**{key: v})
                slider_values(candidate)
                p = candidate
            except ParameterError as exc:
                messages.append(f"URL: {exc}; using the default {key}={getattr(p, key):.6g}")
    state.param.update(**slider_values(p))
    return messages


def copy_state(source: ExplorerState, target: ExplorerState) -> None:
    """Give ``target`` every value of ``source`` (its settings' too), changing only what differs:
    the preset first (a session's preset watcher then sets the preset's values), then the rest in
    one update per object (each watcher called once).  Bounds are not copied: both states must
    have the same limits."""
    if target.preset != source.preset:
        target.preset = source.preset
    for owner, other in _owners(source, target):
        changed = {name: getattr(owner, name) for name, p in owner.param.objects().items()
                   if name not in ("name", "preset") and not isinstance(p, (param.Event, param.ClassSelector))
                   and getattr(owner, name) != getattr(other, name)}
        if changed:
            other.param.update(**changed)


def _owners(source: ExplorerState, target: ExplorerState):
    """(source, target) pairs: the states, then each of their settings objects."""
    yield source, target
    for name, p in source.param.objects().items():
        if isinstance(p, param.ClassSelector):
            yield getattr(source, name), getattr(target, name)


def _serialize(value) -> str:
    if isinstance(value, list):
        return ",".join(map(str, value))
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return f"{value:.12g}"   # 12 digits: a reload gives the same |omega| to every digit shown
    return str(value)


def to_query(state: ExplorerState) -> str:
    """The query string that restores ``state``: every URL field that differs from its default,
    and the physical parameters that differ from the preset (SI)."""
    q: dict[str, str] = {}
    if state.preset != "paper":
        q["preset"] = state.preset
    for key, (path, attr) in URL_FIELDS.items():
        owner = _owner(state, path)
        value = getattr(owner, attr)
        if key in ("case", "vessel", "n", "index") or value != owner.param[attr].default:
            q[key] = _serialize(value)
    if state.stack:
        q["stack"] = state.stack
    try:
        p = state.parameters()
    except ParameterError:
        return "?" + urlencode(q)
    base = PRESETS[state.preset]
    for key in names():
        v, b = getattr(p, key), getattr(base, key)
        if not math.isclose(v, b, rel_tol=1e-9):
            q[key] = _serialize(float(v))
    return "?" + urlencode(q)


__all__ = ["ExplorerState", "query_values", "from_query", "to_query", "copy_state", "apply_parameters",
           "slider_values", "SLIDERS"]
