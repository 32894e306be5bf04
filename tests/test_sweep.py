"""Continuation of a root along a parameter (the paper's Figs 3 and 4)."""

import math

import numpy as np
import pytest

from solver.modes import find_modes
from solver.params import PAPER, ParameterError
from solver.sweep import current_value, follow


def test_gap_sweep_keeps_vessel_thickness_and_matches_direct_solves():
    gaps = np.linspace(2e-6, 9.5e-6, 6)
    pts = follow(PAPER, "both", "elastic", 2, "gap", gaps)
    assert all(p.certified and p.mode is not None for p in pts)
    # a narrow gap lowers the frequency (the paper's Fig. 3)
    assert all(a.mode.abs_nd < b.mode.abs_nd for a, b in zip(pts[:-1], pts[1:], strict=True))
    p = PAPER.replace(a3=PAPER.a2 + gaps[2], a4=PAPER.a2 + gaps[2] + (PAPER.a4 - PAPER.a3))
    direct = find_modes(p, "both", "elastic", 2, 1, high_precision=False).modes[0]
    assert pts[2].mode.Omega == pytest.approx(direct.Omega, rel=1e-11)


def test_modulus_ratio_sweep_tends_to_rigid_vessel():
    """Fig. 4: a stiffer vessel converges to the rigid-vessel value of Table 2."""
    pts = follow(PAPER, "both", "elastic", 2, "E2/E1", [10.0, 100.0, 1e4])
    rigid = find_modes(PAPER, "both", "rigid", 2, 1, high_precision=False).modes[0].abs_nd
    errs = [abs(p.mode.abs_nd - rigid) for p in pts]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-2 * rigid


def test_impossible_values_are_reported_not_raised():
    pts = follow(PAPER, "both", "rigid", 2, "a3", [12e-6, 16e-6])
    assert pts[0].mode is not None and pts[1].mode is None and "a4 must be greater than a3" in pts[1].error
    with pytest.raises(ParameterError, match="unknown sweep quantity"):
        follow(PAPER, "both", "rigid", 2, "E3", [1.0])
    assert current_value(PAPER, "gap") == pytest.approx(9.5e-6)


def test_cancellation():
    calls = []
    pts = follow(PAPER, "both", "rigid", 2, "eta", [0.01, 0.02, 0.03], should_stop=lambda: len(calls) >= 1,
                 progress=lambda i, total: calls.append(i))
    assert len(pts) == 1


def test_axis_values_spacing_and_the_rules_it_names():
    """One helper makes every sweep and map axis: geometric or even spacing, and a ValueError
    that names the axis and the rule for a range that cannot be one."""
    from solver.sweep import axis_values

    assert np.allclose(axis_values(1.0, 100.0, 3, True), [1.0, 10.0, 100.0])
    assert np.allclose(axis_values(-1.0, 1.0, 3, False), [-1.0, 0.0, 1.0])
    for args, rule in [((0.0, 1.0, 3, True), "logarithmic gap sweep needs positive ends"),
                       ((1.0, 1.0, 3, False), "two different finite numbers"),
                       ((1.0, math.inf, 3, False), "two different finite numbers"),
                       ((1.0, 2.0, 1, False), "at least 2 points")]:
        with pytest.raises(ValueError, match=rule):
            axis_values(*args, what="gap sweep")
