"""Mode shapes verified against the interface conditions and the governing equations.

(The paper checks these only by eye, Figs 5-7.)"""

import subprocess
import sys

import numpy as np
import pytest

from solver import media
from solver.fields import QUANTITIES, mode_shape, streamlines
from solver.modes import find_modes
from solver.params import PAPER, preset

CONFIGS = [
    ("both", "rigid", 2, PAPER, 0),
    ("both", "elastic", 3, PAPER, 0),
    ("outer", "rigid", 2, PAPER, 0),
    ("both", "elastic", 2, preset("water"), 0),     # an oscillatory mode
    ("both", "rigid", 1, PAPER, 1),                 # the oscillatory pair 8.008 + 5.132j
    ("vacuum", "rigid", 3, PAPER, 0),
    ("both", "rigid", 0, PAPER, 0),
]
IDS = [f"{c}-{v}-n{n}-{'water' if p is not PAPER else 'paper'}-{i}" for c, v, n, p, i in CONFIGS]


@pytest.fixture(scope="module", params=CONFIGS, ids=IDS)
def shape(request):
    case, vessel, n, p, index = request.param
    ms = find_modes(p, case, vessel, n, index + 1, high_precision=False)
    return mode_shape(p, case, vessel, ms.modes[index])


def _scale(sh, key):
    """Scale of a field: displacement (U, V) or traction (S, T) over the whole cross-section."""
    r = np.concatenate([np.linspace(a + 1e-3 * (b - a), b, 40) for _, a, b in sh.boundaries()])
    d = sh.radial(r)
    pair = ("U", "V") if key in "UV" else ("S", "T")
    return max(np.nanmax(np.abs(d[k])) for k in pair)


def test_normalisation(shape):
    i = shape.indices("solid")[0]          # the ring
    _, a, b = shape.boundaries()[i]
    d = shape.radial(np.linspace(a, b, 200), layer=i)
    if shape.n != 0 or np.abs(d["U"]).max() > 1e-8 * np.abs(d["V"]).max():
        assert np.abs(d["U"]).max() == pytest.approx(shape.amplitude, rel=1e-3)
    assert shape.residual < 1e-12


def test_interface_continuity(shape):
    """u (so v = j omega u in the fluid), sigma_rr and sigma_rtheta continuous, <= 1e-9 of scale."""
    b = shape.boundaries()
    for i, ((left, _, r), (right, r2, _)) in enumerate(zip(b[:-1], b[1:], strict=True)):
        assert r == r2
        L = shape.radial(np.array([r]), layer=i)
        R = shape.radial(np.array([r]), layer=i + 1)
        for key in "UVST":
            assert abs(L[key][0] - R[key][0]) <= 1e-9 * _scale(shape, key), (left, right, key)


def test_boundary_conditions(shape):
    _, _, r_out = shape.boundaries()[-1]
    d = shape.radial(np.array([r_out]), layer=len(shape.boundaries()) - 1)
    if shape.stack.outer == "rigid":      # no slip at the rigid wall
        assert abs(d["U"][0]) <= 1e-9 * _scale(shape, "U") and abs(d["V"][0]) <= 1e-9 * _scale(shape, "V")
    else:                                  # traction-free outer surface
        assert abs(d["S"][0]) <= 1e-9 * _scale(shape, "S") and abs(d["T"][0]) <= 1e-9 * _scale(shape, "T")
    if shape.stack.inner == "free":       # traction-free inner surface of the ring (vacuum inside)
        _, r_in, _ = shape.boundaries()[0]
        d = shape.radial(np.array([r_in]), layer=0)
        assert abs(d["S"][0]) <= 1e-9 * _scale(shape, "S") and abs(d["T"][0]) <= 1e-9 * _scale(shape, "T")


def _lame(medium, omega):
    if isinstance(medium, media.Solid):
        lam, mu = medium.lame
        return lam + 2 * mu, mu
    mu = 1j * omega * medium.eta
    return medium.rho * medium.c**2 + 4 / 3 * mu, mu


def test_momentum_equation_residual(shape):
    """(lam+2mu) e' - mu n W/r + rho w^2 U = 0 and -(lam+2mu) n e/r + mu W' + rho w^2 V = 0 in every
    layer, with e' and W' by a 4th-order central difference of the exact fields."""
    w = shape.omega
    n = shape.n
    for i, (layer, (name, a, b)) in enumerate(zip(shape.stack.layers, shape.boundaries(), strict=True)):
        M, mu = _lame(layer.medium, w)
        rho = layer.medium.rho
        r = np.linspace(a + 0.2 * (b - a), b - 0.2 * (b - a), 5)
        h = 1e-3 * (b - a)
        st = [shape.radial(r + k * h, layer=i) for k in (-2, -1, 0, 1, 2)]

        def deriv(key, st=st, h=h):
            return (st[0][key] - 8 * st[1][key] + 8 * st[3][key] - st[4][key]) / (12 * h)

        d = st[2]
        t1 = (M * deriv("e"), mu * n * d["W"] / r, rho * w**2 * d["U"])
        t2 = (M * n * d["e"] / r, mu * deriv("W"), rho * w**2 * d["V"])
        res1 = t1[0] - t1[1] + t1[2]
        res2 = -t2[0] + t2[1] + t2[2]
        size = max(np.abs(np.array(t1)).max(), np.abs(np.array(t2)).max())
        assert np.abs(res1).max() <= 1e-6 * size, name
        assert np.abs(res2).max() <= 1e-6 * size, name


def test_symmetry_in_theta(shape):
    """u_r, sigma_rr, p even in theta (cos n theta); u_theta, vorticity odd (sin n theta), except at
    n = 0, where they are the torsion's, uniform in theta."""
    r = np.array([0.5, 1.02, 1.05, 1.5, 2.5, 3.05]) * PAPER.a1
    r = r[r < shape.outer_radius]
    th = np.array([0.3, 1.1, 2.0])
    x, y = np.multiply.outer(r, np.cos(th)), np.multiply.outer(r, np.sin(th))
    odd = -1 if shape.n else 1
    for q, parity in (("displacement_r", 1), ("stress_rr", 1), ("displacement_theta", odd),
                      ("vorticity", odd)):
        a = shape.at_points(x, y, q)
        b = shape.at_points(x, -y, q)
        ok = ~np.isnan(a)
        assert np.allclose(a[ok], parity * b[ok], rtol=1e-10, atol=1e-12 * np.nanmax(np.abs(a)))


def test_grid_interpolation_matches_exact(shape):
    g = shape.grid("velocity_x", 61)
    X, Y = np.meshgrid(g.x, g.y)
    exact = shape.at_points(X, Y, "velocity_x")
    ok = ~np.isnan(exact)
    assert np.array_equal(ok, ~np.isnan(g.values))
    assert np.abs(g.values[ok] - exact[ok]).max() <= 1e-8 * np.abs(exact[ok]).max()


def test_a_grids_shared_rows_and_angles_give_every_quantity_as_a_fresh_shape_does():
    """The rows interpolated on a grid and its angular factors are kept per grid and shared by every
    quantity, phase and member drawn on it: in any order, each grid equals a fresh shape's (to
    rounding: a row interpolated with others or alone goes through a matrix product of another
    width)."""
    ms = find_modes(preset("water"), "both", "elastic", 3, 1, high_precision=False)
    order = ["speed", "pressure", "velocity_x", "vorticity", "velocity_y", "von_mises", "stress_rr"]
    shared = mode_shape(preset("water"), "both", "elastic", ms.modes[0])
    for member in ("cos", "sin"):
        for phase in (0.0, 0.9):
            for q in order:
                fresh = mode_shape(preset("water"), "both", "elastic", ms.modes[0])
                a = shared.grid(q, 37, phase, member=member).values
                b = fresh.grid(q, 37, phase, member=member).values
                assert np.array_equal(np.isnan(a), np.isnan(b))
                ok = ~np.isnan(a)
                assert np.abs(a[ok] - b[ok]).max() <= 1e-14 * np.abs(b[ok]).max(), (q, member, phase)


def test_barycentric_interpolation_at_and_between_its_nodes():
    """A point on a node takes the node's value (the formula's 1/0 there), others interpolate a
    polynomial of degree < N exactly, complex values included."""
    from solver.fields import _bary_weights, _cheb_nodes, _interpolate

    nodes = _cheb_nodes(0.5, 2.0, 12)
    values = np.stack([nodes**5 - 3j * nodes**2, 1 + 0 * nodes], axis=1)
    x = np.concatenate([nodes[[0, 4, 11]], np.linspace(0.5, 2.0, 9)])
    out = _interpolate(nodes, _bary_weights(12), values, x)
    assert np.isfinite(out).all()
    assert np.allclose(out[:, 0], x**5 - 3j * x**2, rtol=1e-13, atol=1e-13)
    assert np.allclose(out[:, 1], 1.0, rtol=1e-14)
    assert np.array_equal(out[:3, 0], values[[0, 4, 11], 0])


def test_overdamped_has_no_phase_and_is_real():
    ms = find_modes(PAPER, "both", "rigid", 2, 1, high_precision=False)
    sh = mode_shape(PAPER, "both", "rigid", ms.modes[0])
    assert not sh.oscillates
    amp = sh.grid("displacement_x", 41).values
    assert np.nanmax(np.abs(amp.imag)) <= 1e-9 * np.nanmax(np.abs(amp.real))
    with pytest.raises(ValueError, match="no phase"):
        sh.grid("vorticity", 41, phase=1.0)


def test_all_quantities_and_streamlines():
    ms = find_modes(preset("water"), "both", "elastic", 2, 1, high_precision=False)
    sh = mode_shape(preset("water"), "both", "elastic", ms.modes[0])
    assert sh.oscillates
    for q in QUANTITIES:
        g = sh.grid(q, 41, phase=0.7)
        assert np.isrealobj(g.values) and np.isfinite(g.values[g.region >= 0]).any(), q
    lines = streamlines(sh, phase=0.3)
    assert len(lines) > 10 and all(line.shape[1] == 2 and len(line) >= 2 for line in lines)
    outlines = sh.outlines(0.1)
    assert {"ring inner", "ring outer", "vessel inner", "vessel outer"} <= set(outlines)


def test_field_cli(tmp_path):
    out = tmp_path / "f.npz"
    proc = subprocess.run([sys.executable, "-m", "solver", "field", "--case", "both", "--vessel", "rigid",
                           "--n", "2", "--index", "0", "--quantity", "vorticity", "--grid", "50",
                           "--out", str(out), "--png"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = np.load(out)
    assert set(data.files) >= {"x", "y", "region", "omega", "vorticity"}
    assert data["vorticity"].shape == (50, 50) and np.iscomplexobj(data["vorticity"])
    assert np.isnan(data["vorticity"][data["region"] < 0]).all()
    assert (tmp_path / "f.png").stat().st_size > 1000
    bad = subprocess.run([sys.executable, "-m", "solver", "field", "--quantity", "nope"],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "quantity must be one of" in bad.stderr


def test_the_sin_member_of_the_degenerate_pair_is_the_mode_turned_by_pi_over_2n():
    """Fig. 9: the sin n theta member at theta equals the cos member at theta - pi/2n (scalars);
    n = 0 has none."""
    from solver.fields import mode_shape
    from solver.modes import find_modes
    from solver.params import PAPER

    for n in (1, 2, 3):
        mode = find_modes(PAPER, "both", "rigid", n, 1).modes[0]
        sh = mode_shape(PAPER, "both", "rigid", mode)
        th = np.linspace(0, 2 * np.pi, 11)
        for r, q in ((0.5, "pressure"), (1.05, "stress_rr"), (2.0, "vorticity"), (2.0, "stream_function")):
            rr = np.full(th.size, r)
            region = sh._region(rr)
            a = sh._field(q, rr, th - np.pi / (2 * n), region, True, 0.0)
            b = sh._field(q, rr, th, region, True, 0.0, "sin")
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(a).max()), (n, q)
    zero = mode_shape(PAPER, "both", "rigid", find_modes(PAPER, "both", "rigid", 0, 1).modes[0])
    with pytest.raises(ValueError, match="no sin member"):
        zero.grid("vorticity", 8, member="sin")


def test_an_n0_torsional_mode_has_its_azimuthal_velocity():
    """The lowest n = 0 root with fluid is torsion (U = 0): u_theta = V(r), uniform in theta (the
    angular factor sin 0 theta would erase it); velocity_r is zero, the vorticity is not."""
    from solver.fields import mode_shape
    from solver.modes import find_modes
    from solver.params import PAPER

    mode = find_modes(PAPER, "outer", "rigid", 0, 1).modes[0]
    sh = mode_shape(PAPER, "outer", "rigid", mode)
    th = np.linspace(0, 2 * np.pi, 9)
    r = np.full(th.size, 1.05)                               # in the ring
    vt = sh._field("velocity_theta", r, th, sh._region(r), True, None)
    vr = sh._field("velocity_r", r, th, sh._region(r), True, None)
    V = sh.radial(np.array([1.05 * sh.stack.length]))["V"][0]
    assert np.allclose(vt, 1j * sh.omega * V, rtol=1e-12) and abs(V) > 0.5e-9
    assert np.abs(vr).max() < 1e-9 * np.abs(vt).max()
    assert np.nanmax(np.abs(sh.grid("vorticity", 40).values)) > 0


def test_the_field_path_builds_only_the_series_rows_it_uses(monkeypatch):
    """A mode shape and its grid use the rows of the sparse series plans they need
    (``dense_rows``), never the whole plan densified with its log sizes (``tables()``, the NumPy
    reference: 1.5 ms a call, which once made the explorer's field 2.5x slower)."""
    from solver import layers

    def whole_plan(self):
        raise AssertionError("the field path densified a whole series plan")

    monkeypatch.setattr(layers._SeriesBlockPlan, "tables", whole_plan)
    p = PAPER.replace(a3=PAPER.a3 * 1.013)   # radii of their own: new plans
    mode = find_modes(p, "both", "rigid", 2, 1).modes[0]
    shape = mode_shape(p, "both", "rigid", mode)
    assert np.isfinite(shape.grid("speed", 40, 0.0).values).any()
    assert np.isfinite(shape.radial(np.array([0.5 * p.a1]))["U"]).all()
