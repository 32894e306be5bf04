"""The explorer's configuration keys (plain strings: work keys, URL values, cache keys) and the
solver arguments each stands for.  No Panel here: used by the tasks on the workers too.

A key is one of the paper's cases (``vacuum``, ``outer``, ``both``, with the vessel choice), one of
:data:`STACKS` (a :mod:`solver.stack` preset built on the sliders' parameters and scaled by the
paper's nu = eta2 / rho_f2, like the explorer's axes), or a stack given as compact JSON (uploaded
or in the URL; the sliders do not act on it, its Omega uses its own L and nu)."""

from __future__ import annotations

import json
from functools import lru_cache

from solver import stack
from solver.params import CASES, Parameters

#: the stacks beyond the paper's cases the explorer offers (each has L = a1)
STACKS = ("coated-ring", "two-layer-vessel", "drop")
CASE_LABELS = {"vacuum": "vacuum", "outer": "outer fluid", "both": "both fluids",
               "coated-ring": "coated ring (50 nm gold)", "two-layer-vessel": "two-layer vessel",
               "drop": "drop in a ring"}


def is_json(key: str) -> bool:
    return key.lstrip().startswith("{")


@lru_cache(maxsize=64)
def parse(text: str) -> stack.Stack:
    """A stack from compact JSON (:class:`solver.stack.StackError` names the layer and the rule)."""
    return stack.from_json(text)


def compact(s: stack.Stack) -> str:
    """The key of an uploaded stack: its JSON without spaces."""
    return json.dumps({"name": s.name, **s.as_dict()}, separators=(",", ":"))


def label(key: str) -> str:
    """What the spectrum's title and the exports call a configuration."""
    if is_json(key):
        s = parse(key)
        return f"{s.name if s.name != 'custom' else 'uploaded stack'} ({len(s.layers)} layers)"
    return CASE_LABELS.get(key, key)


def configuration(params: Parameters, case: str, vessel: str) -> tuple:
    """The solver's leading arguments for a configuration key: (params, case, vessel) for the
    paper's cases, else (stack,)."""
    if case in CASES:
        return params, case, vessel
    if is_json(case):
        return (parse(case),)
    if case not in STACKS:
        raise ValueError(f"configuration must be a case ({', '.join(CASES)}), a stack ({', '.join(STACKS)}) "
                         f"or a stack as JSON (got {case!r})")
    return (stack.preset(case, params).replace(nu_reference=params.nu2),)


def description(params: Parameters, case: str, vessel: str) -> dict:
    """The configuration for an export (JSON-safe): the paper's parameters, case and vessel, or the
    stack."""
    if case in CASES:
        return {"parameters": params.as_json(), "case": case, "vessel": vessel}
    s = configuration(params, case, vessel)[0]
    return {"stack": s.as_dict(), "stack_name": s.name, "nu_reference": s.nu, "length_scale": s.length}
