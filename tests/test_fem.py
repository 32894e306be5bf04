"""Finite-element solver (solver/fem.py) against the exact Bessel solver, its convergence, the
eccentric / elliptic geometry and input validation.  Coarse meshes: the whole file runs in ~30 s."""

from __future__ import annotations

import json
import math

import pytest

pytest.importorskip("skfem")

import numpy as np  # noqa: E402

from solver.__main__ import main  # noqa: E402
from solver.budget import ComputationTimeout, time_limit  # noqa: E402
from solver.fem import FemError, _angular_count, fem_modes, nested_dissection  # noqa: E402
from solver.modes import find_modes  # noqa: E402
from solver.params import PAPER  # noqa: E402
from solver.stack import paper  # noqa: E402


def _nearest(result, n, z):
    candidates = [m for m in result.modes if m.n == n]
    assert candidates, f"no mode labelled n={n} in {[(m.n, m.Omega) for m in result.modes]}"
    return min(candidates, key=lambda m: abs(m.Omega - z))


def _rel(case, n, refine, **kw):
    exact = find_modes(PAPER, case, "rigid", n, 1).modes[0].Omega
    result = fem_modes(PAPER, case, "rigid", count=3, target=exact, refine=refine, **kw)
    return abs(_nearest(result, n, exact).Omega - exact) / abs(exact), result


@pytest.mark.parametrize("case, n, tol", [("vacuum", 2, 1e-3), ("outer", 2, 2e-3), ("both", 3, 2e-3)])
def test_matches_exact_at_zero_eccentricity(case, n, tol):
    rel, result = _rel(case, n, 1.0)
    assert rel < tol
    assert rel > 1e-9            # a discretisation error, not the exact value handed back
    mode = _nearest(result, n, 0)
    assert mode.n_purity > 0.999 and mode.multiplicity == 2
    assert mode.kind == ("undamped" if case == "vacuum" else "overdamped")


def test_lowest_modes_without_target_skip_the_static_states():
    result = fem_modes(PAPER, "vacuum", "rigid", count=3, refine=0.5)
    assert [m.n for m in result.modes] == [2, 3, 4]            # no rigid-body mode at Omega = 0
    assert result.modes[0].Omega.real == pytest.approx(1.557, rel=2e-2)


def test_convergence_rate_of_p2():
    rels = [_rel("vacuum", 3, rf)[0] for rf in (0.75, 1.5)]
    rate = math.log(rels[0] / rels[1]) / math.log(2.0)
    assert 3.0 < rate < 5.5, (rels, rate)                     # O(h^4) eigenvalue error


def test_stack_and_params_give_the_same_modes():
    a = fem_modes(PAPER, "vacuum", "rigid", count=2, target=1.5, refine=0.5)
    b = fem_modes(paper(PAPER, "vacuum", "rigid"), count=2, target=1.5, refine=0.5)
    assert a.modes[0].Omega == pytest.approx(b.modes[0].Omega, rel=1e-10)
    assert a.modes[0].omega == pytest.approx(a.modes[0].Omega / paper(PAPER, "vacuum").time_scale)


def _n2_pair(e):
    result = fem_modes(PAPER, "both", "rigid", count=3, target=0.0407j, refine=0.5, eccentricity=e)
    pair = sorted((m for m in result.modes if m.n == 2), key=lambda m: m.Omega.imag)
    return pair


def test_eccentric_ring_splits_the_n2_pair_symmetrically_in_e():
    (centred,) = _n2_pair(0.0)
    assert centred.multiplicity == 2
    plus, minus = _n2_pair(0.4), _n2_pair(-0.4)
    assert len(plus) == 2 and len(minus) == 2
    split_plus = abs(plus[1].Omega - plus[0].Omega) / abs(plus[0].Omega)
    split_minus = abs(minus[1].Omega - minus[0].Omega) / abs(minus[0].Omega)
    assert split_plus > 1e-6
    assert split_minus == pytest.approx(split_plus, rel=1e-2)
    for a, b in zip(plus, minus):
        assert a.Omega == pytest.approx(b.Omega, rel=1e-7)
    assert abs(plus[0].Omega - centred.Omega) > 1e-3 * abs(centred.Omega)


def test_elliptic_ring_splits_the_n2_pair_at_second_order():
    def pair(b_over_a):
        r = fem_modes(PAPER, "vacuum", "rigid", count=3, target=1.557, refine=0.5, ellipticity=b_over_a)
        return sorted(m.Omega.real for m in r.modes if m.n == 2 for _ in range(m.multiplicity))[:2]

    lo, hi = pair(0.95)
    assert (hi - lo) / lo > 1e-4
    lo2, hi2 = pair(0.975)
    # cos 2 theta couples n = +2 to -2 only through n = 0 or 4: split ~ (1 - b/a)^2
    assert 3.0 < (hi - lo) / (hi2 - lo2) < 5.5


@pytest.mark.parametrize("kw, name", [
    ({"eccentricity": -1.2}, "eccentricity"),
    ({"eccentricity": 1.0}, "eccentricity"),
    ({"eccentricity": float("nan")}, "eccentricity"),
    ({"ellipticity": 0.0}, "ellipticity"),
    ({"ellipticity": 0.05}, "ellipticity"),
    ({"count": 0}, "count"),
    ({"refine": 100}, "refine"),
    ({"target": -1j}, "target"),
    ({"n_hint": -1}, "n_hint"),
    ({"n_hint": 2.5}, "n_hint"),
])
def test_bad_input_names_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        fem_modes(PAPER, "both", "rigid", **kw)


def test_time_limit_stops_the_run():
    with pytest.raises(ComputationTimeout):
        with time_limit(1e-6):
            fem_modes(PAPER, "both", "rigid", count=2, refine=0.5)


def test_n_hint_sizes_the_mesh_for_the_mode():
    assert _angular_count(1.0, 10) > _angular_count(1.0, 2) > _angular_count(1.0, None) / 2
    exact = find_modes(PAPER, "vacuum", "rigid", 8, 1).modes[0].Omega
    plain = fem_modes(PAPER, "vacuum", "rigid", count=1, target=exact, refine=0.5)
    hinted = fem_modes(PAPER, "vacuum", "rigid", count=1, target=exact, refine=0.5, n_hint=8)
    errors = [abs(_nearest(r, 8, exact).Omega - exact) / abs(exact) for r in (plain, hinted)]
    assert errors[1] < errors[0] / 20 and errors[1] < 1e-3, errors


def test_nested_dissection_is_a_permutation_with_separators_last():
    import scipy.sparse as sp
    k = 20                                     # Laplacian of a 2k x k grid, x = index // k
    lap = lambda m: sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m, m))  # noqa: E731
    A = (sp.kron(lap(2 * k), sp.eye(k)) + sp.kron(sp.eye(2 * k), lap(k))).tocsc()
    xy = np.vstack([np.arange(2 * k * k) // k, np.arange(2 * k * k) % k]).astype(float)
    perm = nested_dissection(A, xy, leaf=16)
    assert np.array_equal(np.sort(perm), np.arange(2 * k * k))
    assert (xy[0, perm[-k:]] == k - 1).all()          # the first cut: the middle column, last


def test_eccentricity_needs_an_outer_fluid():
    with pytest.raises(FemError, match="eccentricity"):
        fem_modes(PAPER, "vacuum", "rigid", eccentricity=0.1)


def test_cli_json(capsys):
    assert main(["fem", "--case", "vacuum", "--count", "2", "--refine", "0.5", "--target", "1.5",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    mode = out["modes"][0]
    for key in ("n", "index", "omega_re", "omega_im", "omega_nd_re", "omega_nd_im", "abs_nd", "kind",
                "n_purity", "dof", "timing_s"):
        assert key in mode
    assert mode["n"] == 2 and mode["abs_nd"] == pytest.approx(1.557, rel=2e-2)
    assert out["dof"] == mode["dof"] > 0


@pytest.mark.parametrize("argv, name", [(["--eccentricity", "-3"], "eccentricity"),
                                        (["--ellipticity", "-1"], "ellipticity"),
                                        (["--target", "x"], "target"),
                                        (["--count", "0"], "count")])
def test_cli_bad_input_exits_2(capsys, argv, name):
    assert main(["fem", "--case", "outer", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and name in err


def test_cli_n_sizes_the_mesh_for_that_mode(capsys):
    """``fem --n N`` passes the mode's circumferential number: a finer angular mesh, a better root."""
    from solver.__main__ import main

    exact = find_modes(PAPER, "vacuum", "rigid", 2, 1).modes[0].Omega
    errors = {}
    for extra in ([], ["--n", "2"]):
        assert main(["fem", "--case", "vacuum", "--count", "1", "--target", "1.557", "--refine", "0.5",
                     "--json", *extra]) == 0
        data = json.loads(capsys.readouterr().out)
        mode = next(m for m in data["modes"] if m["n"] == 2)
        errors[bool(extra)] = abs(complex(mode["omega_nd_re"], mode["omega_nd_im"]) - exact) / abs(exact)
    assert errors[True] < errors[False] / 5 and errors[True] < 1e-3
