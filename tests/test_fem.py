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


# ---- fields (fem_modes(..., fields=True)) ---------------------------------------------------------

def _fe_and_exact(case, n, refine, size=120):
    """The finite-element result (fields kept) near the exact root of (case, n), the position of
    the FE mode labelled n nearest it, and the exact mode shape."""
    from solver.fields import mode_shape

    st = paper(PAPER, case, "rigid")
    exact = find_modes(st, n, 1).modes[0]
    result = fem_modes(st, count=2, target=exact.Omega, refine=refine, n_hint=n, fields=True)
    pos = min((i for i, m in enumerate(result.modes) if m.n == n), key=lambda i: abs(result.modes[i].Omega
                                                                                      - exact.Omega))
    return result, pos, mode_shape(st, exact)


def _misfit(fe, ex):
    """(relative L2 misfit after the least-squares complex factor, that factor) over the points
    where both grids are defined."""
    ok = np.isfinite(fe.values) & np.isfinite(ex.values) & (fe.region == ex.region)
    f, e = fe.values[ok], ex.values[ok]
    c = np.vdot(f, e) / np.vdot(f, f)
    return float(np.linalg.norm(c * f - e) / np.linalg.norm(e)), complex(c)


@pytest.fixture(scope="module")
def outer3():
    return _fe_and_exact("outer", 3, 0.5)


#: measured at refine 0.5 (outer n = 3, 120 x 120 grid): velocity and displacement 8.3e-4, vorticity
#: 6.8e-3, pressure 1.1e-2, dilatation 3.9e-2 (the ring's, a P2 gradient 1e-5 the size of the others);
#: the tolerances are ~2x that
FIELD_TOL = {"velocity_x": 2e-3, "velocity_y": 2e-3, "velocity_r": 2e-3, "displacement_theta": 2e-3,
             "speed": 2e-3, "displacement": 2e-3, "vorticity": 1.5e-2, "pressure": 2.5e-2,
             "dilatation": 8e-2}


@pytest.mark.parametrize("quantity", sorted(FIELD_TOL))
def test_fields_match_the_exact_shapes_at_zero_eccentricity(outer3, quantity):
    """Both members of the degenerate n = 3 pair against the exact cos and sin members, in the
    same normalisation (the least-squares factor is 1 to the root's error, ~5e-4)."""
    result, pos, shape = outer3
    assert result.modes[pos].member == "pair" and result.members(pos) == ["cos", "sin"]
    for member in ("cos", "sin"):
        fe = result.field(pos, quantity, 120, member=member)
        ex = shape.grid(quantity, 120, member=member)
        assert np.array_equal(fe.x, ex.x) and np.array_equal(fe.y, ex.y) and fe.quantity == quantity
        rel, c = _misfit(fe, ex)
        assert 1e-6 < rel < FIELD_TOL[quantity], (member, rel)
        assert abs(c - 1) < FIELD_TOL[quantity], (member, c)     # the same normalisation
        assert np.array_equal(np.isnan(fe.values), np.isnan(ex.values))


def test_field_errors_converge_under_refinement(outer3):
    """Velocity O(h^3) and vorticity O(h^2) (P2 and its gradient): refine 0.5 -> 0.75 must cut them
    by more than (1.5)^2.5 and (1.5)^1.5."""
    fine = _fe_and_exact("outer", 3, 0.75)
    errors = {}
    for label, (result, pos, shape) in (("coarse", outer3), ("fine", fine)):
        errors[label] = [_misfit(result.field(pos, q, 120), shape.grid(q, 120))[0]
                         for q in ("velocity_x", "vorticity")]
    assert errors["coarse"][0] / errors["fine"][0] > 1.5**2.5, errors
    assert errors["coarse"][1] / errors["fine"][1] > 1.5**1.5, errors


def test_pair_members_are_mirror_even_and_odd_and_the_regions_follow_the_contract(outer3):
    result, pos, _ = outer3
    for member, sign in (("cos", 1), ("sin", -1)):
        p = result.field(pos, "pressure", 80, member=member).values
        vx = result.field(pos, "velocity_x", 80, member=member).values
        vy = result.field(pos, "velocity_y", 80, member=member).values
        for v, s in ((p, sign), (vx, sign), (vy, -sign)):       # rows are y: y -> -y flips them
            ok = np.isfinite(v) & np.isfinite(v[::-1])
            assert np.allclose(v[ok], s * v[::-1][ok], atol=1e-9 * np.nanmax(np.abs(v)))
    g = result.field(pos, "pressure", 80)
    fluid = np.isin(g.region, [i for i, lay in enumerate(paper(PAPER, "outer").layers) if lay.is_fluid])
    assert fluid.any() and np.array_equal(np.isfinite(g.values), fluid)       # P1 pressure: fluid only
    for q in ("vorticity", "displacement"):
        v = result.field(pos, q, 80).values
        assert np.array_equal(np.isfinite(v), g.region >= 0)                  # every layer, NaN outside
    assert (g.region[0, 0], g.region[40, 40]) == (-1, -1)   # a corner, and the vacuum inside the ring
    real = result.field(pos, "vorticity", 80, phase=0.0).values
    assert np.isrealobj(real) and np.allclose(real, result.field(pos, "vorticity", 80).values.real,
                                              equal_nan=True)


@pytest.mark.parametrize("case, member, quantities", [
    ("outer", "sin", ("velocity_x", "vorticity")),   # the lowest n = 0 root with fluid: torsion (y-odd)
    ("vacuum", "cos", ("displacement_x", "velocity_y")),       # breathing (y-even)
])
def test_n0_mode_is_one_member_and_matches_the_exact_field(case, member, quantities):
    result, pos, shape = _fe_and_exact(case, 0, 0.5)
    mode = result.modes[pos]
    assert mode.multiplicity == 1 and mode.member == member and result.members(pos) == [member]
    for q in quantities:
        rel, c = _misfit(result.field(pos, q, 100), shape.grid(q, 100))
        assert rel < (1.5e-2 if q == "vorticity" else 2e-3) and abs(c - 1) < 3e-3, (q, rel, c)


def test_eccentric_pair_members_are_even_and_odd_and_differ():
    """outer / rigid, n = 2, ring shifted by 0.4 of the gap: two roots, one y-even, one y-odd, with
    different fields; the ring (region 1) is centred at x = 0.4 gap."""
    st = paper(PAPER, "outer", "rigid")
    result = fem_modes(st, count=3, target=0.0599j, refine=0.5, n_hint=2, eccentricity=0.4, fields=True)
    pair = [i for i, m in enumerate(result.modes) if m.n == 2]
    assert len(pair) == 2 and {result.modes[i].member for i in pair} == {"cos", "sin"}
    assert result.modes[pair[0]].Omega != result.modes[pair[1]].Omega
    fields = [result.field(i, "pressure", 80).values for i in pair]
    rel, _ = _misfit(result.field(pair[0], "pressure", 80), result.field(pair[1], "pressure", 80))
    assert rel > 0.5                              # not the same field up to a factor
    for i, v in zip(pair, fields):
        sign = 1 if result.modes[i].member == "cos" else -1
        ok = np.isfinite(v) & np.isfinite(v[::-1])
        assert np.allclose(v[ok], sign * v[::-1][ok], atol=1e-9 * np.nanmax(np.abs(v)))
    g = result.field(pair[0], "displacement", 80)
    X = np.broadcast_to(g.x, g.region.shape)
    ring = g.region == st.indices("solid")[0]
    a2, a3 = st.bounds[st.indices("solid")[0] + 1]             # the fluid outside the ring
    gap = a3 - a2
    assert X[ring].mean() == pytest.approx(0.4 * gap, rel=0.05)


def test_field_input_is_checked(outer3):
    result, pos, _ = outer3
    same = result.field(result.modes[pos], "pressure", 16, member="sin").values     # a mode or its position
    assert np.array_equal(same, result.field(pos, "pressure", 16, member="sin").values, equal_nan=True)
    with pytest.raises(FemError, match="quantity"):
        result.field(pos, "stress_rr")
    with pytest.raises(FemError, match="member"):
        result.field(pos, "pressure", member="tan")
    with pytest.raises(FemError, match="mode"):
        result.field(len(result.modes), "pressure")
    with pytest.raises(FemError, match="size"):
        result.field(pos, "pressure", size=4)
    with pytest.raises(FemError, match="phase"):
        result.field(pos, "pressure", phase=1.0)                 # overdamped: no phase
    with pytest.raises(FemError, match="fields=True"):
        result.without_fields().field(pos, "pressure")


def test_cli_field_fem_writes_the_npz_contract(tmp_path, capsys):
    out = tmp_path / "fe.npz"
    assert main(["field", "--fem", "--case", "outer", "--n", "2", "--eccentricity", "0.3", "--refine", "0.5",
                 "--member", "sin", "--quantity", "vorticity", "--grid", "60", "--out", str(out)]) == 0
    assert "sin member" in capsys.readouterr().out
    data = np.load(out)
    for key in ("x", "y", "region", "omega", "n", "omega_nd", "configuration", "vorticity", "dof",
                "eccentricity", "ellipticity", "refine", "member", "n_purity"):
        assert key in data.files, key
    assert data["vorticity"].shape == (60, 60) and int(data["n"]) == 2 and str(data["member"]) == "sin"
    assert float(data["eccentricity"]) == 0.3 and int(data["dof"]) > 0 and 0.5 < float(data["n_purity"]) <= 1
    assert json.loads(str(data["configuration"]))["case"] == "outer"
    assert np.isnan(data["vorticity"][0, 0]) and np.isfinite(data["vorticity"]).sum() > 1000


@pytest.mark.parametrize("argv, words", [
    (["--quantity", "stress_rr"], "not available with --fem"),
    (["--eccentricity", "2"], "eccentricity"),
    (["--case", "vacuum", "--n", "0", "--member", "sin", "--refine", "0.25"],    # breathing: cos only
     "no finite-element mode labelled n=0 with a sin member"),
])
def test_cli_field_fem_bad_input_is_one_line(capsys, tmp_path, argv, words):
    base = ["field", "--fem", "--case", "outer", "--n", "2", "--refine", "0.5",
            "--out", str(tmp_path / "x.npz")]
    assert main(base + argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err


def test_cli_field_geometry_needs_fem(capsys):
    assert main(["field", "--case", "outer", "--eccentricity", "0.2"]) == 2
    assert "--eccentricity needs --fem" in capsys.readouterr().err
