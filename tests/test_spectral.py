"""Checks of the Chebyshev-collocation spectrum (solver.spectral) against the paper's Table 2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.params import PAPER, ParameterError
from solver.spectral import collocation_eigenvalues, collocation_roots, count_roots_in_disk

T = PAPER.time_scale   # omega * T = the paper's Omega

#: Table 2 (rigid vessel, PAPER preset): |Omega| of the lowest (nonzero) root of each n.
TABLE2 = {
    "vacuum": {2: 1.55707, 3: 4.367, 4: 8.275, 5: 13.188, 0: 21.24064, 1: 29.961, 10: 49.705},
    "outer": {2: 0.060, 3: 0.456, 0: 1.774, 1: 4.655, 10: 20.999},
    "both": {2: 0.040, 3: 0.2354, 0: 1.627, 1: 3.862, 10: 8.322},
}
ENTRIES = [(case, n, value) for case, row in TABLE2.items() for n, value in row.items()]


def lowest(case: str, n: int, vessel: str = "rigid", points: int = 24, params=PAPER) -> complex:
    roots = collocation_roots(params, case, vessel, n, count=1, points=points)
    assert len(roots) == 1
    return roots[0] * params.time_scale


@pytest.mark.parametrize(("case", "n", "value"), ENTRIES)
def test_table2(case: str, n: int, value: float) -> None:
    Om = lowest(case, n)
    assert abs(abs(Om) - value) < 1.5e-3        # printed values are truncated to 3 decimals
    if case == "vacuum":                        # undamped: real omega
        assert abs(Om.imag) < 1e-9 * abs(Om) and Om.real > 0
    else:                                       # overdamped: omega = j sigma, exactly imaginary
        assert abs(Om.real) <= 1e-12 * abs(Om) and Om.imag > 0


def test_vacuum_matches_exact_ring() -> None:
    # 30-digit roots of the plane-strain ring's 4x4 Bessel determinant (mpmath, computed once
    # offline for this test; nothing of the Bessel solver is used).
    exact = {2: 1.55706988031943, 0: 21.2406415747401, 10: 49.7049471556918}
    for n, value in exact.items():
        assert abs(lowest("vacuum", n) - value) < 1e-8 * value


@pytest.mark.parametrize(("case", "n", "value"), ENTRIES)
def test_convergence_in_points(case: str, n: int, value: float) -> None:
    a, b = lowest(case, n, points=20), lowest(case, n, points=28)
    rel = abs(a - b) / abs(b)
    assert rel < (5e-6 if n == 10 else 1e-7)


def test_complex_pair_n1_both() -> None:
    roots = np.array(collocation_roots(PAPER, "both", "rigid", 1, count=3)) * T
    pair = roots[np.abs(roots.real) > 1.0]
    assert len(pair) == 1                       # one member of the pair, Re > 0
    assert abs(pair[0] - (8.008 + 5.132j)) < 1.5e-3
    # the disk |Omega| < 10 holds 3.862j and the pair +-8.008 + 5.132j
    assert count_roots_in_disk(PAPER, "both", "rigid", 1, 10.0 / T) == 3


def test_count_roots_in_disk_vacuum() -> None:
    assert count_roots_in_disk(PAPER, "vacuum", "rigid", 2, 1.0 / T) == 0
    assert count_roots_in_disk(PAPER, "vacuum", "rigid", 2, 10.0 / T) == 2       # +-1.557
    assert count_roots_in_disk(PAPER, "vacuum", "rigid", 2, 100.0 / T) == 4      # and +-47.30


def test_zero_frequency_modes_removed() -> None:
    # vacuum n = 0, 1: rigid rotation / translation, a double root omega^2 = 0
    for n in (0, 1):
        w = collocation_eigenvalues(PAPER, "vacuum", "rigid", n)
        assert np.count_nonzero(w == 0) == 2
        assert np.min(np.abs(w[w != 0])) * T > 20
    assert np.count_nonzero(collocation_eigenvalues(PAPER, "vacuum", "rigid", 2) == 0) == 0
    roots = collocation_roots(PAPER, "outer", "elastic", 0, count=3)
    assert len(roots) == 3 and min(abs(r) for r in roots) * T > 1.0


def test_spectrum_symmetry() -> None:
    w = collocation_eigenvalues(PAPER, "both", "rigid", 1)
    mirrored = -np.conj(w)
    assert np.allclose(np.sort_complex(w), np.sort_complex(mirrored), rtol=0, atol=1e-9 * np.abs(w).max())


def test_elastic_vessel() -> None:
    for case in ("outer", "both"):
        roots = np.array(collocation_roots(PAPER, case, "elastic", 2, count=3)) * T
        assert len(roots) == 3
        assert np.all(roots.imag > 0) and np.all(roots.real >= 0)
        assert abs(roots[0] - lowest(case, 2)) > 1e-3        # the vessel matters
    # a very stiff vessel tends to the rigid wall
    stiff = PAPER.replace(E2=6e11)
    assert abs(lowest("outer", 2, "elastic", params=stiff) - lowest("outer", 2)) < 1e-4 * 0.06


def test_incompressible_limit() -> None:
    inc = PAPER.replace(c1=math.inf, c2=math.inf)
    for case, n in (("outer", 2), ("both", 0), ("both", 10)):
        a, b = lowest(case, n, params=inc), lowest(case, n)
        assert abs(a - b) < 1e-4 * abs(b)


def test_thin_gap_small_root() -> None:
    thin = PAPER.replace(a3=5.6e-6, a4=6.1e-6)                # 0.1 um gap
    a = lowest("both", 2, params=thin)
    b = lowest("both", 2, params=thin, points=32)
    assert 1e-7 < abs(a) < 1e-5 and abs(a - b) < 1e-6 * abs(b)


def test_warns_when_unresolved() -> None:
    with pytest.warns(RuntimeWarning, match="unconverged"):
        collocation_roots(PAPER, "outer", "rigid", 10, count=1, points=16)


def test_input_validation() -> None:
    with pytest.raises(ParameterError):
        collocation_roots(PAPER, "air", "rigid", 2)
    with pytest.raises(ParameterError):
        collocation_roots(PAPER, "outer", "soft", 2)
    with pytest.raises(ParameterError):
        collocation_eigenvalues(PAPER, "outer", "rigid", -1)
    with pytest.raises(ValueError):
        collocation_eigenvalues(PAPER, "outer", "rigid", 2, points=4)
