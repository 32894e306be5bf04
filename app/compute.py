"""Solver calls with a process-wide cache and warm starts (thread-safe, no Panel here)."""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence

from solver.modes import ModeSet, find_modes
from solver.params import Parameters

from .trace import trace

_LOCK = threading.Lock()
_CACHE: OrderedDict[tuple, ModeSet] = OrderedDict()
_GUESSES: dict[tuple, list[complex]] = {}
CACHE_SIZE = 4000


def _get(key: tuple) -> ModeSet | None:
    with _LOCK:
        ms = _CACHE.get(key)
        if ms is not None:
            _CACHE.move_to_end(key)
        return ms


def modes(params: Parameters, case: str, vessel: str, n: int, count: int) -> ModeSet:
    """The ``count`` lowest roots of (case, vessel, n), cached by parameters, warm-started from the
    last solve of the same configuration."""
    for c in range(count, count + 4):
        ms = _get((params, case, vessel, n, c))
        if ms is not None:
            return ms
    with _LOCK:
        guesses = _GUESSES.get((case, vessel, n, count)) or _GUESSES.get((case, vessel, n, count + 2))
    t0 = time.perf_counter()
    ms = find_modes(params, case, vessel, n, count, guesses=guesses, high_precision=False)
    trace(f"  solve n={n} count={count} guesses={len(guesses or [])} "
          f"{1e3 * (time.perf_counter() - t0):.0f} ms certified={ms.certified}")
    with _LOCK:
        _CACHE[(params, case, vessel, n, count)] = ms
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
        if ms.certified:
            _GUESSES[(case, vessel, n, count)] = ms.guesses()
    return ms


def spectrum(
    params: Parameters,
    case: str,
    vessel: str,
    ns: Sequence[int],
    count: int,
    stale: Callable[[], bool] | None = None,
) -> dict[int, ModeSet] | None:
    """ModeSets for every n; None when ``stale()`` turns True midway (superseded)."""
    out: dict[int, ModeSet] = {}
    for n in ns:
        if stale is not None and stale():
            return None
        out[n] = modes(params, case, vessel, n, count)
    return out
