"""The explorer's declarative state: sidebar values in display units, selection, URL round trip."""

from __future__ import annotations

import math
from urllib.parse import urlencode

import param

from solver.fields import QUANTITIES
from solver.params import CASES, N_MAX, PRESETS, VESSELS, ParameterError, Parameters, names

from .configs import STACKS, compact, is_json, parse
from .limits import DEFAULT, Limits
from .units import SLIDERS, SPEC

#: the field view's quantities (the solver's registry); the URL's ``quantity`` takes these names
QUANTITY_NAMES = tuple(QUANTITIES)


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


def from_query(state: ExplorerState, args: dict[str, str], limits: Limits = DEFAULT) -> list[str]:
    """Set ``state`` from URL query values (command-line names); returns one message per value that
    was invalid (that value keeps its default) or beyond the server's ``limits`` (clamped)."""
    messages: list[str] = []
    updates: dict = {}
    preset = args.get("preset", "paper")
    if preset not in PRESETS:
        messages.append(f"URL: preset must be one of {', '.join(PRESETS)} (got {preset!r}); using paper")
        preset = "paper"
    updates["preset"] = preset
    for key, allowed in (
        ("case", CASES),
        ("vessel", VESSELS),
        ("units", ("nondim", "Hz", "rad/s")),
        ("quantity", QUANTITY_NAMES),
    ):
        if key in args:
            if args[key] in allowed:
                updates[key] = args[key]
            else:
                messages.append(
                    f"URL: {key} must be one of {', '.join(allowed)} (got {args[key]!r}); "
                    f"using {getattr(state, key)}"
                )
    for key, attr, limit in (
        ("n", "n", "n_max"),
        ("index", "index", "index_max"),
        ("nmin", "n_min", "n_max"),
        ("nmax", "n_max", "n_max"),
        ("count", "count", "count_max"),
    ):
        if key in args:
            lo = 1 if key == "count" else 0
            try:
                x = _parse_float(args[key])
                if not (math.isfinite(x) and x.is_integer() and x >= lo):
                    raise ValueError
                v = int(x)   # beyond the server's limit: clamped below
            except (ValueError, ParameterError):
                messages.append(
                    f"URL: {key} must be an integer of at least {lo} (got {args[key]!r}); "
                    f"using the default {getattr(state, attr)}"
                )
                continue
            v, clamped = limits.clamp(limit, v, f"URL: {key}")
            if clamped:
                messages.append(clamped)
            updates[attr] = v
    if "stack" in args:
        text = args["stack"]
        try:
            if is_json(text):
                updates["stack"] = compact(parse(text))
            elif text in STACKS:
                updates["stack"] = text
            else:
                raise ParameterError(f"stack must be one of {', '.join(STACKS)} or a stack as JSON "
                                     f"(got {text[:40]!r})")
        except ParameterError as exc:
            messages.append(f"URL: {exc}; using the paper's case")
    if "phase" in args:
        try:
            ph = _parse_float(args["phase"])
            if not 0.0 <= ph <= 2 * math.pi:
                raise ValueError
            updates["phase"] = ph
        except ValueError:
            messages.append(f"URL: phase must be a number from 0 to 2 pi rad (got {args['phase']!r}); "
                            "using 0")
    if "overlay" in args:
        updates["overlay"] = args["overlay"] in ("1", "true", "True", "yes")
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
    updates.update(slider_values(p))
    state.param.update(**updates)
    if state.index >= state.count:
        state.count = min(state.index + 1, limits.count_max)
    unknown = sorted(
        set(args)
        - set(names())
        - {"preset", "case", "vessel", "stack", "units", "quantity", "phase", "n", "index", "nmin", "nmax",
           "count", "overlay"}
    )
    if unknown:
        messages.append(f"URL: unknown key(s) ignored: {', '.join(unknown)}")
    return messages


def to_query(state: ExplorerState) -> str:
    """The query string that restores ``state`` (parameters that differ from the preset only)."""
    q: dict[str, str] = {}
    if state.preset != "paper":
        q["preset"] = state.preset
    q.update(case=state.case, vessel=state.vessel, n=str(state.n), index=str(state.index))
    if state.stack:
        q["stack"] = state.stack
    if state.units != "nondim":
        q["units"] = state.units
    if (state.n_min, state.n_max) != (0, 10):
        q.update(nmin=str(state.n_min), nmax=str(state.n_max))
    if state.count != 3:
        q["count"] = str(state.count)
    if state.overlay:
        q["overlay"] = "1"
    if state.quantity != "speed":
        q["quantity"] = state.quantity
    if state.phase != 0.0:
        q["phase"] = f"{state.phase:.6g}"
    try:
        p = state.parameters()
    except ParameterError:
        return "?" + urlencode(q)
    base = PRESETS[state.preset]
    for key in names():
        v, b = getattr(p, key), getattr(base, key)
        if not math.isclose(v, b, rel_tol=1e-9):
            q[key] = f"{v:.12g}"   # 12 digits: a reload gives the same |omega| to every digit shown
    return "?" + urlencode(q)


__all__ = ["ExplorerState", "from_query", "to_query", "apply_parameters", "slider_values", "SLIDERS"]
