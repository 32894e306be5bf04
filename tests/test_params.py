"""Parameter validation: every impossible input gets a message naming the parameter and the rule."""

import math

import pytest

from solver.params import PAPER, PRESETS, ParameterError, check_case, check_n, preset


@pytest.mark.parametrize(("changes", "message"), [
    ({"a2": 4e-6}, "a2 must be greater than a1 (got a2=4e-06 m, a1=5e-06 m)"),
    ({"a3": 5e-6}, "a3 must be greater than a2"),
    ({"a4": 14e-6}, "a4 must be greater than a3"),
    ({"E1": 0.0}, "E1 must be positive"),
    ({"E2": -1.0}, "E2 must be positive"),
    ({"rho_f1": -5.0}, "rho_f1 must be positive"),
    ({"rho_s2": 0.0}, "rho_s2 must be positive"),
    ({"eta2": 0.0}, "eta2 must be positive"),
    ({"c1": -1.0}, "c1 must be positive"),
    ({"poisson1": 0.5}, "poisson1 must lie in (-1, 0.5)"),
    ({"poisson2": -1.0}, "poisson2 must lie in (-1, 0.5)"),
    ({"E1": math.nan}, "E1 must be a number (got NaN)"),
    ({"a1": math.inf}, "a1 must be finite"),
    ({"eta1": -math.inf}, "eta1 must be finite"),
])
def test_impossible_inputs(changes, message):
    with pytest.raises(ParameterError) as err:
        PAPER.replace(**changes)
    assert message in str(err.value)


def test_incompressible_is_allowed():
    assert math.isinf(PAPER.replace(c1=math.inf, c2=math.inf).c2)


def test_unknown_parameter_and_preset():
    with pytest.raises(ParameterError, match="unknown parameter 'E3'"):
        PAPER.replace(E3=1.0)
    with pytest.raises(ParameterError, match="preset must be one of"):
        preset("honey")


def test_case_and_n():
    with pytest.raises(ParameterError, match="case must be one of"):
        check_case("inner", "rigid")
    with pytest.raises(ParameterError, match="vessel must be one of"):
        check_case("both", "soft")
    with pytest.raises(ParameterError, match="n must be a non-negative integer"):
        check_n(-1)
    with pytest.raises(ParameterError, match="n must be a non-negative integer"):
        check_n(2.5)
    assert check_n(3.0) == 3


def test_presets_are_valid_and_paper_uses_2MPa():
    assert PAPER.E1 == 2e6 and PAPER.c1 == PAPER.c2 == 1500.0
    assert set(PRESETS) >= {"paper", "water", "glycerol"}
    assert PRESETS["water"].eta2 == pytest.approx(1.0e-3, rel=0.01)
