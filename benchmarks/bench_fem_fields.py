"""Finite-element mode fields against the exact ones at e = 0 (the concentric ring):
``OPENBLAS_NUM_THREADS=1 python benchmarks/bench_fem_fields.py [--size 200] [--refine 0.5 0.75 1]``.

For each case and refine: the FE mode labelled n nearest the exact root (``fields=True``, mesh sized
for n), both members of a pair against the exact cos / sin members on the same size x size grid;
the relative L2 misfit over the points where both are defined after the least-squares complex
factor c (and |c - 1|: the normalisation), the solve time and the time of the first field (it
includes locating the grid points in the mesh; later fields on the same grid reuse that).  Prints
Markdown rows."""

from __future__ import annotations

import argparse
import time

import numpy as np

from solver.fem import fem_modes
from solver.fields import mode_shape
from solver.modes import find_modes
from solver.params import PAPER
from solver.stack import paper

CASES = (("both", 2), ("outer", 3), ("outer", 0))
QUANTITIES = ("velocity_x", "displacement", "vorticity", "pressure")


def misfit(fe, ex) -> tuple[float, complex]:
    """(relative L2 misfit after the least-squares complex factor, the factor)."""
    ok = np.isfinite(fe.values) & np.isfinite(ex.values) & (fe.region == ex.region)
    f, e = fe.values[ok], ex.values[ok]
    c = np.vdot(f, e) / np.vdot(f, f)
    return float(np.linalg.norm(c * f - e) / np.linalg.norm(e)), complex(c)


def row(case: str, n: int, refine: float, size: int) -> str:
    st = paper(PAPER, case, "rigid")
    exact = find_modes(st, n, 1).modes[0]
    t0 = time.perf_counter()
    result = fem_modes(st, count=2, target=exact.Omega, refine=refine, n_hint=n, fields=True)
    solve = time.perf_counter() - t0
    pos = min((i for i, m in enumerate(result.modes) if m.n == n),
              key=lambda i: abs(result.modes[i].Omega - exact.Omega))
    shape = mode_shape(st, exact)
    t1 = time.perf_counter()
    result.field(pos, QUANTITIES[0], size)
    first = time.perf_counter() - t1
    cells, worst_c = [], 0.0
    for q in QUANTITIES:
        errs = []
        for member in result.members(pos):
            fe = result.field(pos, q, size, member=member)
            if q == "pressure" and n == 0 and member == "sin":
                continue                           # torsion: p = 0 (the exact one is round-off)
            ex = shape.grid(q, size, member=member if n else "cos")
            rel, c = misfit(fe, ex)
            errs.append(rel)
            worst_c = max(worst_c, abs(c - 1))
        cells.append(f"{max(errs):.1e}" if errs else "-")
    members = "+".join(result.members(pos))
    return (f"| {case} | {n} | {members} | {refine:g} | {result.dof} | {solve:.1f} | {first:.2f} | "
            + " | ".join(cells) + f" | {worst_c:.1e} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=200)
    ap.add_argument("--refine", type=float, nargs="+", default=[0.5, 0.75, 1.0])
    args = ap.parse_args()
    print(f"| case | n | members | refine | DOF | solve s | first field s | {' | '.join(QUANTITIES)} "
          "| max abs(c-1) |")
    print("|---" * (8 + len(QUANTITIES)) + "|")
    for case, n in CASES:
        for refine in args.refine:
            print(row(case, n, refine, args.size), flush=True)


if __name__ == "__main__":
    main()
