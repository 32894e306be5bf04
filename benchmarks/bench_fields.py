"""Speed of the field reconstruction (targets: one quantity on 200x200 <= 20 ms after the root is
known; streamlines <= 100 ms).  Prints a table; BLAS pinned to one thread."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time  # noqa: E402

from solver.fields import mode_shape, streamlines  # noqa: E402
from solver.modes import find_modes  # noqa: E402
from solver.params import PAPER, preset  # noqa: E402


def best(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main():
    print(f"{'configuration':34s} {'null vector':>12s} {'1st grid':>10s} {'next grid':>10s} "
          f"{'exact 200^2':>12s} {'streamlines':>12s}")
    for label, p, case, vessel, n in (("paper both/rigid n=2", PAPER, "both", "rigid", 2),
                                      ("paper both/elastic n=3", PAPER, "both", "elastic", 3),
                                      ("water both/elastic n=2", preset("water"), "both", "elastic", 2),
                                      ("paper both/rigid n=20", PAPER, "both", "rigid", 20)):
        mode = find_modes(p, case, vessel, n, 1, high_precision=False).modes[0]
        t_shape = best(lambda: mode_shape(p, case, vessel, mode))  # noqa: B023
        shape = mode_shape(p, case, vessel, mode)
        t = time.perf_counter()
        shape.grid("vorticity", 200, 0.0)
        t_first = time.perf_counter() - t
        t_next = best(lambda: shape.grid("speed", 200, 0.0))  # noqa: B023
        g = shape.grid("speed", 200)
        import numpy as np

        X, Y = np.meshgrid(g.x, g.y)
        t_exact = best(lambda: shape.at_points(X, Y, "speed"), 1)  # noqa: B023
        streamlines(shape)
        t_stream = best(lambda: streamlines(shape), 3)  # noqa: B023
        print(f"{label:34s} {t_shape * 1e3:9.2f} ms {t_first * 1e3:7.1f} ms {t_next * 1e3:7.1f} ms "
              f"{t_exact * 1e3:9.1f} ms {t_stream * 1e3:9.1f} ms")
    print("1st grid: Chebyshev tables of the layers + grid geometry + one quantity; next grid: one more "
          "quantity; exact: every grid point through the Bessel basis (no interpolation).")


if __name__ == "__main__":
    main()
