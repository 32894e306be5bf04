"""Calibration of the solver's error estimate on a stress run: estimate against true error.

    python benchmarks/plot_calibration.py STRESS.csv docs/figures/estimate-calibration.png

Reads the rows of ``python -m solver stress`` (each double-precision root, its ``error_estimate``
and its ``true_error`` against the mpmath reference), prints the quantiles of estimate / true
error (true errors below 2 eps are the double's own rounding and are set to 2 eps), and plots
the estimate against the true error with the line estimate = true error: a point below the line
is an estimate that promises more than the root has."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from solver.stress import load_rows

EPS = float(np.finfo(float).eps)


def main(csv: str, png: str | None = None) -> None:
    rows = [r for r in load_rows(Path(csv)) if r.index >= 0 and not r.exception]
    finite = [r for r in rows if math.isfinite(r.true_error) and math.isfinite(r.error_estimate)]
    true = np.array([max(r.true_error, 2 * EPS) for r in finite])
    est = np.array([r.error_estimate for r in finite])
    flagged = np.array([r.flagged for r in finite])
    ratio = est / true
    print(f"{len(rows)} roots, {len(finite)} with a reference ({len(rows) - len(finite)} without)")
    print("estimate / true error, quantiles:")
    for q in (0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0):
        print(f"  {q:5.2f}  {np.quantile(ratio, q):9.3g}")
    below = ratio < 1
    print(f"estimate below the true error: {below.sum()} roots ({(below & ~flagged).sum()} of them not "
          f"flagged); by more than 10x: {(ratio < 0.1).sum()}")
    if png is None:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    ax.loglog(true[~flagged], est[~flagged], ".", ms=3, alpha=0.5, label="certified, not flagged")
    ax.loglog(true[flagged], est[flagged], "x", ms=4, alpha=0.7, label="flagged")
    lo, hi = min(true.min(), est.min()), max(true.max(), est.max())
    ax.loglog([lo, hi], [lo, hi], "k-", lw=1, label="estimate = true error")
    ax.loglog([lo, hi], [10 * lo, 10 * hi], "k:", lw=1, label="10 x true error")
    ax.set_xlabel("true relative error (mpmath reference; 2 eps floor)")
    ax.set_ylabel("error estimate")
    ax.set_title(f"Error estimate on {len(finite)} stress roots (median ratio {np.median(ratio):.3g})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    print(f"-> {png}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
