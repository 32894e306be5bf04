"""Table 2 (rigid vessel, lowest root of each n) and the elastic vessel by the finite-element solver
against the exact Bessel solver, and a mesh-convergence table: ``OPENBLAS_NUM_THREADS=1 python
benchmarks/bench_fem.py [table|elastic|convergence] [--refine K]``.  Prints Markdown rows (FE, exact,
relative error, DOF, seconds)."""

from __future__ import annotations

import argparse
import math
import time

from solver.fem import fem_modes
from solver.modes import find_modes
from solver.params import PAPER
from solver.reference import TABLE2


def one(case: str, n: int, refine: float = 1.0,
        vessel: str = "rigid") -> tuple[complex, complex, float, int, float, float, int]:
    """(FE root, exact root, relative error, DOF, wall s, CPU s, triangles) of the lowest root of n."""
    exact = find_modes(PAPER, case, vessel, n, 1).modes[0].Omega
    # the target: the paper's printed value for the rigid vessel (what a user without the exact
    # solver would give), the exact root for the elastic one (the paper prints none)
    printed = TABLE2[case][n] if vessel == "rigid" else abs(exact)
    target = printed if case == "vacuum" else 1j * printed
    t0, c0 = time.perf_counter(), time.process_time()
    result = fem_modes(PAPER, case, vessel, count=1, target=target, refine=refine, n_hint=n)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    mode = min((m for m in result.modes if m.n == n), key=lambda m: abs(m.Omega - exact))
    rel = abs(mode.Omega - exact) / abs(exact)
    return mode.Omega, exact, rel, result.dof, seconds, cpu, result.elements


def _fmt(z: complex) -> str:
    return f"{z.real:.8g}" if abs(z.imag) < 1e-9 * abs(z) else f"{z.imag:.8g}j"


def table(refine: float) -> None:
    print("| case | n | FE | exact | rel. err | DOF | wall s | CPU s |")
    print("|---|---|---|---|---|---|---|---|")
    for case in ("vacuum", "outer", "both"):
        for n in range(11):
            fe, exact, rel, dof, s, cpu, _ = one(case, n, refine)
            print(f"| {case} | {n} | {_fmt(fe)} | {_fmt(exact)} | {rel:.1e} | {dof} | {s:.1f} | {cpu:.1f} |",
                  flush=True)


def elastic(refine: float) -> None:
    """Both fluids, elastic vessel (no printed reference: against the exact solver)."""
    print("| n | FE | exact | rel. err | DOF | wall s | CPU s |")
    print("|---|---|---|---|---|---|---|")
    for n in range(11):
        fe, exact, rel, dof, s, cpu, _ = one("both", n, refine, "elastic")
        print(f"| {n} | {_fmt(fe)} | {_fmt(exact)} | {rel:.1e} | {dof} | {s:.1f} | {cpu:.1f} |", flush=True)


def convergence() -> None:
    print("| case, n | refine | triangles | DOF | wall s | CPU s | rel. error | rate |")
    print("|---|---|---|---|---|---|---|---|")
    for case, n in (("vacuum", 10), ("outer", 2), ("outer", 10), ("both", 10)):
        prev = None
        for refine in (0.5, 0.7):
            _, _, rel, dof, s, cpu, triangles = one(case, n, refine)
            rate = "" if prev is None else f"{math.log(prev[0] / rel) / math.log(refine / prev[1]):.2f}"
            print(f"| {case}, {n} | {refine} | {triangles} | {dof} | {s:.1f} | {cpu:.1f} | {rel:.2e} "
                  f"| {rate} |", flush=True)
            prev = (rel, refine)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("what", nargs="?", default="table", choices=("table", "elastic", "convergence"))
    ap.add_argument("--refine", type=float, default=1.0)
    args = ap.parse_args()
    {"table": lambda: table(args.refine), "elastic": lambda: elastic(args.refine),
     "convergence": convergence}[args.what]()
