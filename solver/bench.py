"""Run time against error for every method: ``python -m solver bench --out DIR``.

For representative cases (Table 2 entries, a thin gap, water, an elastic vessel, n = 20), each
method and setting — the production solver, the production solver with forced high precision,
the Chebyshev collocation at several resolutions, the mpmath determinant at several precisions —
is timed per root and compared with a 50-digit reference (the mpmath determinant, run until two
precisions agree to 40 digits).  Writes ``bench.csv``, ``bench.txt`` and ``pareto.png``.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

from .modes import find_modes
from .mp import _polish_once, polish_root_mp
from .params import PAPER, preset
from .reference import TABLE2
from .spectral import collocation_roots
from .system import build_stack

CASES = [
    ("Table 2 vacuum n=2", PAPER, "vacuum", "rigid", 2),
    ("Table 2 outer n=3", PAPER, "outer", "rigid", 3),
    ("Table 2 both n=2", PAPER, "both", "rigid", 2),
    ("thin gap 0.5 um", PAPER.replace(a3=6e-6, a4=6.5e-6), "both", "rigid", 2),
    ("water, elastic vessel", preset("water"), "both", "elastic", 2),
    ("elastic vessel n=3", PAPER, "both", "elastic", 3),
    ("n = 20", PAPER, "both", "rigid", 20),
]
#: the cases also solved by finite elements (solver.fem, when scikit-fem is installed), and the meshes
FEM_CASES = ("Table 2 vacuum n=2", "Table 2 outer n=3", "Table 2 both n=2", "elastic vessel n=3")
FEM_REFINE = (0.5, 0.75, 1.0)
#: The paper's finite-element solution (COMSOL): 454,919 DOF, 6.176 min for 11 eigenvalues.
COMSOL_SECONDS_PER_ROOT = 6.176 * 60 / 11


def _timed(fn, repeat: int = 3):
    best, out = math.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def run(out: Path | None = None, collocation_points=(12, 16, 24, 32, 40), mp_digits=(20, 30, 50)):
    rows = []
    for label, p, case, vessel, n in CASES:
        ms = find_modes(p, case, vessel, n, 1, high_precision=False)
        z0 = ms.modes[0].Omega
        stack = build_stack(p, case, vessel)
        ref, agree = polish_root_mp(stack, n, z0, 50, want=40, max_digits=400)

        def err(z, ref=ref):
            return abs(z - ref) / abs(ref) if z is not None else math.nan

        t, res = _timed(lambda p=p, case=case, vessel=vessel, n=n:
                        find_modes(p, case, vessel, n, 1, high_precision=False), 3)
        rows.append((label, "production (cold, double)", "", t, err(res.modes[0].Omega)))
        guesses = ms.guesses()
        t, res = _timed(lambda p=p, case=case, vessel=vessel, n=n, g=guesses:
                        find_modes(p, case, vessel, n, 1, guesses=g, high_precision=False), 5)
        rows.append((label, "production (warm start)", "", t, err(res.modes[0].Omega)))
        t, res = _timed(lambda p=p, case=case, vessel=vessel, n=n:
                        find_modes(p, case, vessel, n, 1, high_precision=True, digits=30), 1)
        rows.append((label, "production + mpmath polish", "30 digits", t, err(res.modes[0].Omega)))
        tau = stack.time_scale
        for N in collocation_points:
            try:
                t, roots = _timed(lambda p=p, case=case, vessel=vessel, n=n, N=N:
                                  collocation_roots(p, case, vessel, n, count=3, points=N), 1)
                z = min((w * tau for w in roots), key=lambda w, ref=ref: abs(w - complex(ref)), default=None)
            except Exception:   # noqa: BLE001 - an unconverged resolution is a data point
                t, z = math.nan, None
            rows.append((label, "Chebyshev collocation", f"N={N}", t, err(z)))
        for d in mp_digits:
            t, z = _timed(lambda stack=stack, n=n, d=d, z0=z0:
                          _polish_once(stack, n, z0, d, z0.real == 0), 1)
            z = complex(z) if z is not None else None
            rows.append((label, "mpmath determinant", f"{d} digits", t, err(z)))
        if label in FEM_CASES:
            rows.extend(_fem_rows(label, p, case, vessel, n, z0, err))
        rows.append((label, "reference", f"{agree} agreeing digits", math.nan, 0.0))
    # Table 2 as a whole
    t_cold, sets = _timed(lambda: [find_modes(PAPER, c, "rigid", n, 1, high_precision=False)
                                   for c, d in TABLE2.items() for n in d], 3)
    t_warm, _ = _timed(lambda: [find_modes(PAPER, s.case, "rigid", s.n, 1, guesses=s.guesses(),
                                           high_precision=False) for s in sets], 3)
    table = [("Table 2, 33 roots", "production (cold)", "", t_cold, math.nan),
             ("Table 2, 33 roots", "production (warm start)", "", t_warm, math.nan),
             ("Table 2, 11 roots", "paper's FEM (COMSOL, 454,919 DOF)", "", 6.176 * 60, math.nan)]
    text = format_table(rows, table)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "bench.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["case", "method", "setting", "seconds_per_root", "relative_error"])
            w.writerows(rows + table)
        (out / "bench.txt").write_text(text)
        pareto_plot(rows, out / "pareto.png")
    return rows, table, text


def _fem_rows(label, p, case, vessel, n, z0, err) -> list[tuple]:
    """Finite elements (solver.fem) at the meshes FEM_REFINE sized for n, aimed at the root z0: the
    time of one call (mesh, assembly, factorisation, Arnoldi) and the error of its mode of this n
    nearest z0; none without scikit-fem."""
    try:
        import skfem  # noqa: F401

        from .fem import fem_modes
    except ImportError:
        return []
    out = []
    for refine in FEM_REFINE:
        t, res = _timed(lambda k=refine: fem_modes(p, case, vessel, count=1, target=z0, refine=k,
                                                   n_hint=n), 1)
        same = [m.Omega for m in res.modes if m.n == n]
        z = min(same, key=lambda w: abs(w - z0), default=None)
        out.append((label, "finite elements (P2/P1)", f"refine {refine:g}, {res.dof} DOF", t, err(z)))
    return out


def format_table(rows, table) -> str:
    lines = [f"{'case':24s} {'method':32s} {'setting':22s} {'time/root':>12s} {'rel. error':>11s}"]
    for label, method, setting, t, e in rows + table:
        ts = f"{t * 1e3:9.2f} ms" if math.isfinite(t) else "-"
        es = f"{e:11.1e}" if math.isfinite(e) else "-"
        lines.append(f"{label:24s} {method:32s} {setting:22s} {ts:>12s} {es:>11s}")
    lines.append(f"paper's FEM for context: {COMSOL_SECONDS_PER_ROOT:.1f} s per eigenvalue "
                 "(6.176 min for 11, 454,919 DOF), accuracy not stated")
    return "\n".join(lines) + "\n"


def pareto_plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 5), dpi=110)
    ax = fig.add_subplot()
    markers = {"production (cold, double)": "o", "production (warm start)": "s",
               "production + mpmath polish": "D", "Chebyshev collocation": "^", "mpmath determinant": "v",
               "finite elements (P2/P1)": "P"}
    for method, marker in markers.items():
        pts = [(t, max(e, 1e-17)) for _, m, _, t, e in rows
               if m == method and math.isfinite(t) and math.isfinite(e)]
        if pts:
            ax.scatter(*zip(*pts), marker=marker, label=method, alpha=0.8)
    ax.axvline(COMSOL_SECONDS_PER_ROOT, color="grey", ls="--")
    ax.text(COMSOL_SECONDS_PER_ROOT, 1e-3, " paper's FEM\n (per eigenvalue)", color="grey", fontsize=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time per root [s] (one core)")
    ax.set_ylabel("relative error vs 50-digit reference (1e-17 = exact in double)")
    ax.set_title("Run time against error, 7 representative cases")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(True, which="both", alpha=0.3)
    fig.savefig(path)
