"""Speed of the exact solver against the targets of the speed issue, on one core.

Prints a table (time, target, certified); run with ``python benchmarks/bench_solver.py``.  BLAS
is pinned to one thread.  Every time is the best of several runs (the machine is a shared VM:
single runs vary by up to 1.5x).  Targets: cold Table 2 <= 150 ms; an elastic-vessel spectrum
n = 0..10 x 3 roots <= 0.3 s cold, paper and water; a warm-started root <= 1 ms.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import time  # noqa: E402

import numpy as np  # noqa: E402

from solver import system  # noqa: E402
from solver.modes import find_modes  # noqa: E402
from solver.mp import det_mp  # noqa: E402
from solver.params import PAPER, PRESETS  # noqa: E402
from solver.reference import TABLE2  # noqa: E402


def best(fn, repeat=5):
    times = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def table2(params, guesses=None):
    sets = {}
    for case, entries in TABLE2.items():
        for n in entries:
            g = guesses[case, n].guesses() if guesses else None
            sets[case, n] = find_modes(params, case, "rigid", n, 1, guesses=g, high_precision=False)
    return sets


def spectrum(params, tol):
    """The elastic-vessel spectrum n = 0..10, 3 roots each, cold (as the explorer's first view)."""
    sets = [find_modes(params, "both", "elastic", n, 3, tol=tol) for n in range(11)]
    polished = sum(m.precision != "double" for s in sets for m in s.modes)
    return sets, polished


def main():
    rows = []
    find_modes(PAPER, "both", "rigid", 2, 1)   # imports, caches
    t_cold, cold = best(lambda: table2(PAPER), 7)
    rows.append(("Table 2, 33 roots, cold search", t_cold, all(s.certified for s in cold.values()), 0.150))
    t_same, warm = best(lambda: table2(PAPER, cold))
    rows.append(("Table 2 warm (guesses: previous solve)", t_same,
                 all(s.certified for s in warm.values()), None))
    near = PAPER.replace(a3=PAPER.a3 * 0.99, eta2=PAPER.eta2 * 1.01)
    t_near, warm2 = best(lambda: table2(near, cold))
    rows.append(("Table 2 warm after a 1% change of a3, eta2", t_near,
                 all(s.certified for s in warm2.values()), None))
    for name, params in (("paper", PAPER), ("water", PRESETS["water"])):
        for tol, what in ((1e-6, "plot, tol 1e-6"), (1e-11, "table, tol 1e-11")):
            t_spec, (sets, polished) = best(lambda p=params, t=tol: spectrum(p, t), 3)
            rows.append((f"elastic spectrum n=0..10 x 3, {name}, {what} ({polished} mpmath)", t_spec,
                         all(s.certified for s in sets), 0.3))
    # a slider: a3 dragged in 0.2 % steps, each root warm-started from the previous one; the
    # median step of a drag, best of 3 drags (as every time here, the best of several runs)
    for case, vessel, n in (("both", "rigid", 2), ("both", "elastic", 2), ("outer", "rigid", 5)):
        medians, ok = [], True
        for _ in range(3):
            prev = find_modes(PAPER, case, vessel, n, 1, high_precision=False)
            times = []
            for k in range(30):
                p = PAPER.replace(a3=PAPER.a3 * (1 - 0.002 * (k + 1)))
                t = time.perf_counter()
                prev = find_modes(p, case, vessel, n, 1, guesses=prev.guesses(), high_precision=False)
                times.append(time.perf_counter() - t)
                ok &= prev.certified
            medians.append(float(np.median(times)))
        rows.append((f"one warm-started root ({case}/{vessel} n={n}), median of 30 steps",
                     min(medians), ok, 0.001))
    stack = system.build_stack(PAPER, "both", "elastic")
    z1 = np.array([0.03j])
    t1, _ = best(lambda: system.log_det(stack, 2, z1), 50)
    rows.append(("log det M, 14x14, one frequency (numpy)", t1, True, None))
    z64 = 3 * np.exp(2j * np.pi * np.arange(64) / 64)
    t64, _ = best(lambda: system.log_det(stack, 2, z64), 20)
    rows.append(("log det M, per frequency in a batch of 64", t64 / 64, True, None))
    tmp, _ = best(lambda: det_mp(stack, 2, 0.03j, 30), 3)
    rows.append(("det M in mpmath, 30 digits, one frequency", tmp, True, None))
    print(f"{'what':72s} {'time':>12s} {'target':>10s}  {'met':4s} certified")
    for label, t, ok, target in rows:
        unit = f"{t * 1e3:9.3f} ms"
        goal = f"{target * 1e3:.0f} ms" if target else ""
        met = "" if target is None else ("yes" if t <= target else "NO")
        print(f"{label:72s} {unit:>12s} {goal:>10s}  {met:4s} {'yes' if ok else 'NO'}")
    print(f"mpmath / numpy per determinant: {tmp / t1:.0f}x")


if __name__ == "__main__":
    main()
