"""The explorer's units of work, run on the compute engine's worker processes (no Panel here).

Every function is pure in its arguments (the engine caches results by them), takes the server's
time limit (s) and returns plain picklable data: a :class:`~solver.modes.ModeSet`, the arrays a view
draws, or PNG bytes.  Mode shapes are kept in a small per-worker cache, so the phases of one mode
(the field's player, the 3-D frames) do not rebuild the null vector."""

from __future__ import annotations

import json
import threading
import time
from collections import OrderedDict

import numpy as np

from solver.budget import time_limit
from solver.modes import Mode, ModeSet, find_modes, refine_mode
from solver.params import CASES, Parameters
from solver.stack import paper
from solver.sweep import SweepPoint, follow_step

from .configs import configuration, description
from .engine import roomy_heap
from .trace import trace

FIELD_SIZE = 160  # px: the field view's grid (size x size)
FEM_FIELD_SIZE = 120  # the finite-element tab's pair fields (size x size each)
ARROW_SIZE = 21
STREAM_DENSITY, STREAM_GRID = 1.0, 100  # VTK stream tracer: ~40 ms
SHAPES_KEPT = 8

_shapes: OrderedDict[tuple, object] = OrderedDict()
_shapes_lock = threading.Lock()


def preload() -> None:
    """Once per worker process, at its start (the engine's worker plugin): import what the units of
    work use and run one small solve and field (~0.5 s).  VTK's stream tracer alone is ~50 MB
    (~0.1 s to import), and the first solve and field leave another ~25 MB allocated for good (not
    traced further): the first student's field would pay for them, and a worker's memory at rest
    now includes them."""
    from solver.params import PRESETS

    try:
        import vtkmodules.util.numpy_support  # noqa: F401
        import vtkmodules.vtkFiltersFlowPaths  # noqa: F401
    except ImportError:  # streamlines fall back to matplotlib
        pass
    params = PRESETS["paper"]
    mode = solve_modes(params, "both", "rigid", 2, 1, None, None).modes[0]
    field_data(params, "both", "rigid", mode, "pressure", 0.0, True, True, 48, None)
    rest()


def rest() -> None:
    """An idle worker's memory back to the system: the cached mode shapes dropped, garbage
    collected, freed heap returned (``malloc_trim``)."""
    from .engine import release_memory

    with _shapes_lock:
        _shapes.clear()
    release_memory()


def solve_modes(params: Parameters, case: str, vessel: str, n: int, count: int,
                guesses: list[complex] | None, seconds: float | None) -> ModeSet:
    """The ``count`` lowest certified roots of (case, vessel, n) in double precision (a plot needs
    no mpmath polish), warm-started from ``guesses`` (nondimensional) when given."""
    with time_limit(seconds):
        return find_modes(*configuration(params, case, vessel), n, count, guesses=guesses,
                          high_precision=False)


def solve_modes_many(params: Parameters, case: str, vessel: str, ns: tuple[int, ...], count: int,
                     guesses: list[list[complex] | None], seconds: float | None) -> list:
    """:func:`solve_modes` for several n in one task (one scheduler round trip instead of one per
    n); an n that fails gives its exception in its place, the others are still solved."""
    out: list = []
    t0 = time.perf_counter()
    for n, g in zip(ns, guesses):
        try:
            out.append(solve_modes(params, case, vessel, n, count, g, seconds))
        except Exception as exc:  # noqa: BLE001 - returned to the caller, per n
            out.append(exc)
    trace(f"  modes on the worker: n={','.join(map(str, ns))} count={count} "
          f"{1e3 * (time.perf_counter() - t0):.1f} ms")
    return out


def mode_shape(params: Parameters, case: str, vessel: str, mode: Mode):
    """The solver's :class:`~solver.fields.ModeShape`, cached per worker (the cache is shared by
    the worker's task thread and its fast lane's thread: changed under a lock)."""
    from solver import fields

    key = (params, case, vessel, mode.n, mode.index, mode.Omega)
    with _shapes_lock:
        shape = _shapes.get(key)
        if shape is not None:
            _shapes.move_to_end(key)
            return shape
    shape = fields.mode_shape(*configuration(params, case, vessel), mode)
    with _shapes_lock:
        _shapes[key] = shape
        while len(_shapes) > SHAPES_KEPT:
            _shapes.popitem(last=False)
    return shape


def polyline(lines: list[np.ndarray], stride: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Polylines (N, 2) in m -> one NaN-separated x, y pair in µm (float32, every ``stride``-th point
    and the ends): one binary buffer per coordinate instead of hundreds of lists."""
    parts = []
    gap = np.full((1, 2), np.nan)
    for s in lines:
        s = np.asarray(s, float)
        if len(s) < 2:
            continue
        keep = s[::stride] if (len(s) - 1) % stride == 0 else np.vstack([s[::stride], s[-1:]])
        parts += [keep, gap]
    if not parts:
        return np.zeros(0, np.float32), np.zeros(0, np.float32)
    xy = (np.vstack(parts[:-1]) * 1e6).astype(np.float32)
    return xy[:, 0], xy[:, 1]


def field_data(params: Parameters, case: str, vessel: str, mode: Mode, quantity: str, phase: float,
               arrows: bool, stream: bool, size: int, seconds: float | None, member: str = "cos") -> dict:
    """Everything the field view draws: ``quantity`` on a ``size`` x ``size`` grid (m, real at phase
    ``phase`` rad), outlines, optional velocity arrows and streamlines (µm, float32); ``member``
    'sin': the other member of the degenerate pair, on the colour scale of the cos member
    (``scale``: the largest |value| of the cos member's grid)."""
    with time_limit(seconds), roomy_heap():
        t0 = time.perf_counter()
        shape = mode_shape(params, case, vessel, mode)
        t1 = time.perf_counter()
        ph = _drawn_phase(shape, phase)
        g = shape.grid(quantity, size, ph, member=member)
        reference = g if member == "cos" else shape.grid(quantity, size, ph)
        finite = np.abs(reference.values[np.isfinite(reference.values)])
        out = {
            "scale": float(finite.max()) if finite.size else 1.0,
            "n": mode.n,
            "index": mode.index,
            "omega": complex(mode.omega),
            "omega_nd": complex(mode.Omega),
            "configuration": json.dumps(description(params, case, vessel), default=str),
            "member": member,
            "x": g.x,
            "y": g.y,
            "values": np.asarray(g.values, np.float32),  # display data: half the bytes to ship and keep
            "region": np.asarray(g.region, np.int8),
            "outlines": shape.outlines(0.1, ph, member=member),
            "primary": [label for label, i, _ in shape.surfaces() if i in shape.indices("solid")[:1]],
            "oscillates": shape.oscillates,
            "quantity": quantity,
            "phase": ph,
            "arrows": None,
            "stream_xy": None,    # not asked for (stream_data computes them on their own)
            "worker": worker_address(),   # where the mode shape is cached (for stream_data)
        }
        if arrows:
            gx = shape.grid("velocity_x", ARROW_SIZE, ph, member=member)
            gy = shape.grid("velocity_y", ARROW_SIZE, ph, member=member)
            out["arrows"] = (gx.x, gx.y, np.asarray(gx.values, float), np.asarray(gy.values, float))
        t2 = time.perf_counter()
        if stream:
            out["stream_xy"] = _stream_xy(shape, ph, member)
        trace(f"  field on the worker: shape {1e3 * (t1 - t0):.0f} ms, grid and arrows "
              f"{1e3 * (t2 - t1):.0f} ms, streamlines {1e3 * (time.perf_counter() - t2):.0f} ms")
    return out


def worker_address() -> str | None:
    """The address of the Dask worker running this unit of work (None outside a worker)."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


def stream_data(params: Parameters, case: str, vessel: str, mode: Mode, phase: float, seconds: float | None,
                member: str = "cos") -> tuple[np.ndarray, np.ndarray]:
    """The streamlines of :func:`field_data` alone (x, y in µm, float32, NaN-separated): the field view
    shows the field first and draws these when they arrive (they cost ~2/3 of the field's time)."""
    with time_limit(seconds), roomy_heap():
        t0 = time.perf_counter()
        shape = mode_shape(params, case, vessel, mode)
        xy = _stream_xy(shape, _drawn_phase(shape, phase), member)
        trace(f"  streamlines on the worker: {1e3 * (time.perf_counter() - t0):.0f} ms")
    return xy


def _drawn_phase(shape, phase: float) -> float:
    """The phase (rad) a field is drawn at: ``phase`` for an oscillating mode, 0 for an overdamped one."""
    return phase if shape.oscillates else 0.0


def _stream_xy(shape, phase: float, member: str) -> tuple[np.ndarray, np.ndarray]:
    from solver.fields import streamlines

    return polyline(streamlines(shape, phase, density=STREAM_DENSITY, size=STREAM_GRID, member=member))


def profile_data(params: Parameters, case: str, vessel: str, mode: Mode, quantities: tuple[str, ...],
                 theta: float, phase: float | None, seconds: float | None) -> dict:
    """The radial profiles of ``quantities`` at ``theta`` (rad): real at ``phase`` (rad) or the
    complex amplitude (``phase`` None), every layer on its own radii (µm), the interfaces and the
    continuity readout (:meth:`solver.fields.ModeShape.continuity`)."""
    from solver.fields import QUANTITIES

    with time_limit(seconds):
        shape = mode_shape(params, case, vessel, mode)
        prof = shape.profile(list(quantities), theta, 64, phase if shape.oscillates or phase is None else 0.0)
        bounds = shape.boundaries()
        return {
            "r": prof["r"] * 1e6,
            "layer": prof["layer"],
            "values": {q: prof[q] for q in quantities},
            "units": {q: QUANTITIES[q].unit for q in quantities},
            "labels": {q: QUANTITIES[q].label for q in quantities},
            "interfaces": [b * 1e6 for _, _, b in bounds[:-1]],
            "layers": [name for name, _, _ in bounds],
            "continuity": shape.continuity(),
            "complex": phase is None,
        }


def render_frame(params: Parameters, case: str, vessel: str, mode: Mode, phase: float,
                 seconds: float | None) -> bytes:
    """The 3-D scene of ``mode`` at ``phase`` (rad) as PNG bytes (off-screen PyVista on the worker)."""
    from .render3d import render_png

    with time_limit(seconds):
        shape = mode_shape(params, case, vessel, mode)
    return render_png(shape, phase)


def sweep_point(params: Parameters | str, value: float, case: str, vessel: str, n: int, index: int,
                guesses: list[complex] | None, seconds: float | None) -> tuple[SweepPoint, list[complex]]:
    """One step of a continuation sweep (:func:`solver.sweep.follow_step`): the point and the
    guesses for the next step."""
    _paper_case(case, "sweep")
    with time_limit(seconds):
        return follow_step(params, value, case, vessel, n, index, guesses)


def _paper_case(case: str, what: str) -> None:
    if case not in CASES:
        raise ValueError(f"the {what} follows the paper's configurations (vacuum, outer, both): "
                         "choose one of them instead of a stack")


def map_column(params: Parameters, x_name: str, x0: float, y_name: str, ys: tuple[float, ...], case: str,
               vessel: str, n: int, index: int, seconds: float | None) -> list:
    """Column 0 of a map of two parameters (:func:`solver.maps.first_column`): each row's first
    point and the guesses its row starts from; ``seconds`` bounds the whole column."""
    from solver.maps import first_column

    _paper_case(case, "map")
    with time_limit(seconds):
        return first_column(params, x_name, x0, y_name, ys, case, vessel, n, index)


def map_row(params: Parameters, x_name: str, xs: tuple[float, ...], y_name: str, y: float, case: str,
            vessel: str, n: int, index: int, guesses: list[complex] | None, seconds: float | None) -> list:
    """One row of a map (:func:`solver.maps.map_row`, continuation from ``guesses``); ``seconds``
    bounds the whole row."""
    from solver.maps import map_row as follow_row

    _paper_case(case, "map")
    with time_limit(seconds):
        return follow_row(params, x_name, xs, y_name, y, case, vessel, n, index, guesses)


def fem_modes(params: Parameters, case: str, vessel: str, count: int, target: complex, n: int, refine: float,
              eccentricity: float, ellipticity: float, seconds: float | None,
              quantities: tuple[str, ...] = (), size: int = FEM_FIELD_SIZE) -> dict:
    """The finite-element modes nearest ``target`` (nondimensional) of (case, vessel) or a stack
    (:func:`solver.fem.fem_modes`), on a mesh sized for circumferential number ``n``, for a ring at
    ``eccentricity`` e/gap and ``ellipticity`` b/a; ``seconds`` bounds it.  ImportError when the
    ``fem`` extra is not installed.

    Returns {'result': the FemResult without its mesh and eigenvectors, 'pair': the members of the
    pair of n nearest ``target`` (:func:`fem_pair`) with ``quantities`` sampled on ``size`` x ``size``
    points (none without ``quantities``)}: small arrays, never the eigenvectors."""
    from solver.fem import fem_modes as solve

    with time_limit(seconds):
        config = configuration(params, case, vessel)
        result = solve(*config, count=count, target=target, refine=refine, eccentricity=eccentricity,
                       ellipticity=ellipticity, n_hint=n, fields=bool(quantities))
        stack = paper(*config) if len(config) == 3 else config[0]
        solids = stack.indices("solid")
        ring = stack.labels()[solids[0]] if solids else None
        pair = fem_pair(result, n, target, quantities, size, ring) if quantities else []
    return {"result": result.without_fields(), "pair": pair}


def fem_pair(result, n: int, target: complex, quantities: tuple[str, ...], size: int,
             ring: str | None = None) -> list[dict]:
    """The two members of the finite-element pair of n nearest ``target``: a degenerate mode's cos
    and sin members, or the two split modes of n nearest it (one of each parity when there are).
    Each: {'member', 'Omega' (nondimensional), 'omega' (rad/s), 'kind', 'x', 'y' (m), 'region'
    (int8), 'fields' {quantity: the real field at phase 0, float32}, 'outlines' (m), 'primary'
    (the names of the outlines of the layer labelled ``ring``, the paper's ring)}."""
    same = sorted((i for i, m in enumerate(result.modes) if m.n == n),
                  key=lambda i: abs(result.modes[i].Omega - target))
    if not same:
        return []
    chosen = [(same[0], member) for member in result.members(same[0])]
    if len(chosen) == 1 and len(same) > 1:
        other = next((i for i in same[1:] if result.members(i) != result.members(same[0])), same[1])
        chosen.append((other, result.members(other)[0]))
    out = []
    for pos, member in sorted(chosen, key=lambda c: abs(result.modes[c[0]].Omega)):
        mode = result.modes[pos]
        grids = {q: result.field(pos, q, size, 0.0, member) for q in quantities}
        first = next(iter(grids.values()))
        outlines = result.outlines(pos, member)
        out.append({"member": member, "Omega": complex(mode.Omega), "omega": complex(mode.omega),
                    "kind": mode.kind, "x": first.x, "y": first.y,
                    "region": np.asarray(first.region, np.int8),
                    "fields": {q: np.asarray(g.values, np.float32) for q, g in grids.items()},
                    "outlines": outlines, "primary": [k for k in outlines if k.rsplit(" ", 1)[0] == ring]})
    return out


def refine(params: Parameters, case: str, vessel: str, mode: Mode, seconds: float | None) -> Mode:
    """``mode`` polished with the mpmath determinant (the readout refines a root shown in double
    precision whose error estimate is above what a table needs)."""
    with time_limit(seconds):
        return refine_mode(*configuration(params, case, vessel), mode)
