"""The stacks beyond the paper's configurations against the independent references: prints, per
preset and n, the largest relative difference of the three lowest roots from the mpmath
determinant at 30 digits (and the largest error estimate), from the Chebyshev collocation, and
both methods' root counts in the disk.  Run with ``PYTHONPATH=. python benchmarks/check_stacks.py``."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time  # noqa: E402
import warnings  # noqa: E402

from solver import spectral, system  # noqa: E402
from solver import stack as st  # noqa: E402
from solver.modes import _count_with_mirrors, find_modes  # noqa: E402
from solver.mp import polish_root_mp  # noqa: E402

POINTS = {"coated-ring": 24}   # the 50 nm coating: at 32 points round-off leaves its n = 2 root unconverged


def main() -> None:
    print(f"{'stack':17s} {'n':>2} {'time s':>7} {'|z - z_mp|/|z|':>15} {'max estimate':>13} "
          f"{'|z - z_col|/|z|':>16} {'count':>5} {'col':>4}")
    for name in st.EXAMPLES:
        stack = st.preset(name)
        model = system.model(stack)
        for n in (0, 1, 2, 3):
            t = time.perf_counter()
            ms = find_modes(stack, n, 3, high_precision=False)
            seconds = time.perf_counter() - t
            refs = [complex(polish_root_mp(model, n, m.Omega, 30, want=14)[0]) for m in ms.modes]
            mp_err = max(abs(r - m.Omega) / abs(m.Omega) for r, m in zip(refs, ms.modes))
            estimate = max(m.error_estimate for m in ms.modes)
            points = POINTS.get(name, 32)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                col = [c * stack.time_scale for c in spectral.collocation_roots(stack, n, 3, points)]
                radius = 1.01 * abs(ms.modes[-1].Omega)
                col_count = spectral.count_roots_in_disk(stack, n, radius / stack.time_scale, points)
            col_err = max(min(abs(c - m.Omega) for c in col) / abs(m.Omega) for m in ms.modes)
            count = _count_with_mirrors([z for z in ms.roots if abs(z) < radius])
            print(f"{name:17s} {n:2d} {seconds:7.3f} {mp_err:15.1e} {estimate:13.1e} "
                  f"{col_err:16.1e} {count:5d} {col_count:4d}")


if __name__ == "__main__":
    main()
