"""Any concentric stack as data: the description, its checks, and the new configurations against
the independent references (the mpmath determinant at 30 digits, the Chebyshev collocation)."""

import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import solver
from solver import spectral, system
from solver import stack as st
from solver.modes import _count_with_mirrors, find_modes
from solver.mp import polish_root_mp
from solver.params import PAPER

ROOT = Path(__file__).resolve().parents[1]
WATER = {"rho": 1000.0, "eta": 0.01, "c": 1500.0}
RING = {"rho": 1200.0, "E": 2e6, "poisson": 0.4}

#: the issue's schema example: the paper's both-fluids / rigid-vessel configuration
PAPER_JSON = {"inner_radius": 0,
              "layers": [{"medium": "fluid", "outer_radius": 5e-6, **WATER},
                         {"medium": "solid", "outer_radius": 5.5e-6, **RING},
                         {"medium": "fluid", "outer_radius": 15e-6, **WATER}],
              "outer_boundary": "rigid"}


def test_the_public_api_exports_what_a_script_needs():
    stack = solver.preset("coated-ring")
    ms = solver.find_modes(stack, 2, 1)
    shape = solver.mode_shape(stack, ms.modes[0])
    assert isinstance(stack, solver.Stack) and isinstance(stack.layers[0], solver.Layer)
    assert ms.certified and np.isfinite(shape.grid("vorticity", 16).values).any()


@pytest.mark.parametrize("name", ["vacuum", "outer/rigid", "outer/elastic", "both/rigid", "both/elastic",
                                  *st.EXAMPLES])
def test_json_round_trip(name):
    s = st.preset(name)
    again = st.from_json(s.to_json())
    assert again == s
    assert st.from_dict(json.loads(json.dumps(s.as_dict()))).as_dict() == s.as_dict()


def test_incompressible_fluid_is_written_inf():
    s = st.from_dict({"layers": [{"medium": "fluid", "outer_radius": 1e-6, "rho": 1, "eta": 1, "c": "inf"}]})
    assert math.isinf(s.layers[0].c) and s.as_dict()["layers"][0]["c"] == "inf"


@pytest.mark.parametrize("data, message", [
    ({"layers": []}, "non-empty list"),
    ({}, "non-empty list"),
    ({"layers": [{"medium": "fluid", "outer_radius": 5e-6, **WATER},
                 {"medium": "solid", "outer_radius": 5e-6, **RING}]}, "layer 1: radii must increase"),
    ({"inner_radius": 6e-6, "layers": [{"medium": "solid", "outer_radius": 5e-6, **RING}]},
     "layer 0: radii must increase"),
    ({"layers": [{"medium": "solid", "outer_radius": 5e-6, **{**RING, "poisson": 0.5}}]},
     "layer 0: poisson must lie in (-1, 0.5)"),
    ({"layers": [{"medium": "solid", "outer_radius": 5e-6, **{**RING, "poisson": -1.0}}]},
     "layer 0: poisson must lie in (-1, 0.5)"),
    ({"layers": [{"medium": "fluid", "outer_radius": 5e-6, **{**WATER, "eta": -1}}]},
     "layer 0: eta must be positive"),
    ({"layers": [{"medium": "fluid", "outer_radius": 5e-6, **{**WATER, "rho": float("nan")}}]},
     "layer 0: rho must be a number (got NaN)"),
    ({"layers": [{"medium": "fluid", "outer_radius": 5e-6, **WATER},
                 {"medium": "gel", "outer_radius": 6e-6}]}, "layer 1: medium must be 'fluid' or 'solid'"),
    ({"layers": [{"medium": "fluid", "outer_radius": 5e-6, **WATER, "E": 1.0}]}, "layer 0: unknown key 'E'"),
    ({"layers": [{"medium": "solid", "outer_radius": 5e-6, "rho": 1.0, "E": 1.0}]},
     "layer 0: a solid needs poisson"),
    ({"layers": [{"medium": "fluid", "outer_radius": 5e-6, **WATER}], "outer": "rigid"},
     "unknown key 'outer'"),
    ({"layers": [{"medium": "fluid", "outer_radius": 5e-6, **WATER}], "outer_boundary": "open"},
     "outer_boundary must be one of rigid, free"),
    ({"layers": [{"medium": "fluid", "outer_radius": 5e-6, **WATER}], "inner_radius": -1.0},
     "inner_radius must be >= 0"),
])
def test_a_bad_stack_names_the_layer_and_the_rule(data, message):
    with pytest.raises(st.StackError) as info:
        st.from_dict(data)
    assert message in str(info.value)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "solver", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)


def test_cli_modes_and_field_read_a_stack_file(tmp_path):
    out = _cli("modes", "--stack", str(ROOT / "examples" / "coated-ring.json"), "--n", "2", "--count", "2",
               "--json", "--tol", "1e-6")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["stack"]["layers"][2]["label"] == "coating"
    assert data["nu_reference"] == pytest.approx(1e-5) and "outermost fluid" in data["nu_source"]
    assert data["certified"] and len(data["modes"]) == 2
    assert {"omega_re", "omega_im", "omega_nd_re", "error_estimate", "certified"} <= set(data["modes"][0])
    npz = tmp_path / "f.npz"
    out = _cli("field", "--stack", str(ROOT / "examples" / "drop.json"), "--n", "2", "--quantity", "pressure",
               "--grid", "24", "--out", str(npz))
    assert out.returncode == 0, out.stderr
    f = np.load(npz)
    assert f["pressure"].shape == (24, 24) and int(f["n"]) == 2
    assert json.loads(str(f["configuration"]))["stack"]["outer_boundary"] == "free"


def test_cli_bad_stack_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"layers": [{"medium": "fluid", "outer_radius": 5e-6, **WATER},
                                          {"medium": "solid", "outer_radius": 4e-6, **RING}]}))
    out = _cli("modes", "--stack", str(bad), "--n", "2")
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "layer 1: radii must increase" in out.stderr


def test_a_stack_without_fluid_reports_its_reference_viscosity():
    s = st.Stack((st.Layer.solid(5e-6, **RING),), 0.0, "free")
    assert s.nu == st.NU_WITHOUT_FLUID and "no fluid" in s.nu_source()


@pytest.mark.parametrize("n", [0, 2, 5])
def test_the_paper_configuration_written_as_json_gives_the_paper_roots(n):
    """The issue's schema example is both/rigid: the same roots as the paper's path to 1e-12."""
    new = find_modes(st.from_dict(PAPER_JSON), n, 3)
    old = find_modes(PAPER, "both", "rigid", n, 3)
    for a, b in zip(new.modes, old.modes):
        assert abs(a.Omega - b.Omega) <= 1e-12 * abs(b.Omega)


def test_vacuum_as_a_stack_keeps_omega_and_rescales_omega_nd():
    """Without a fluid the stack's nu is 1e-6 m^2/s; the paper scales the vacuum column by its
    outer fluid's 1e-5: the same omega (rad/s), Omega ten times larger."""
    bare = st.Stack((st.Layer.solid(PAPER.a2, PAPER.rho_s1, PAPER.E1, PAPER.poisson1),), PAPER.a1, "free")
    a = find_modes(bare, 2, 2)
    b = find_modes(PAPER, "vacuum", "rigid", 2, 2)
    for x, y in zip(a.modes, b.modes):
        assert abs(x.omega - y.omega) <= 1e-12 * abs(y.omega)
        assert x.Omega == pytest.approx(10 * y.Omega, rel=1e-12)


#: the collocation resolves the 50 nm coating at 24 points per layer (at 32 and 48 round-off
#: leaves its lowest n = 2 root unconverged)
_POINTS = {"coated-ring": 24}


@pytest.mark.parametrize("name", st.EXAMPLES)
@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_new_configurations_against_mpmath_and_the_collocation_count(name, n):
    stack = st.preset(name)
    ms = find_modes(stack, n, 3, high_precision=False)
    assert ms.certified and len(ms.modes) == 3
    model = system.model(stack)
    for m in ms.modes:
        ref, agree = polish_root_mp(model, n, m.Omega, 30, want=14)
        assert ref is not None and agree >= 12
        assert abs(ref - m.Omega) <= max(m.error_estimate, 1e-15) * abs(m.Omega)
    radius = 1.01 * abs(ms.modes[-1].Omega)
    bessel = _count_with_mirrors([z for z in ms.roots if abs(z) < radius])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        count = spectral.count_roots_in_disk(stack, n, radius / stack.time_scale, _POINTS.get(name, 32))
    assert count == bessel


@pytest.mark.parametrize("name", ["vacuum", "outer/rigid", "outer/elastic", "both/rigid", "both/elastic",
                                  *st.EXAMPLES])
@pytest.mark.parametrize("n", [0, 1, 2])
def test_zero_frequency_structure_rule_matches_the_null_space(name, n):
    """The closed-form partial multiplicities at s = 0 (static states of each solid body and
    fluid region, a free system's rigid motion) equal the numerically detected null spaces."""
    stack = st.preset(name)
    layers = spectral._layers(stack)
    rule = spectral._zero_structure(layers, n, stack.outer_boundary)
    _, detected = spectral._deflate_zero(spectral._assemble(layers, n, 24, stack.outer_boundary), None, 1.0)
    assert rule == detected


@pytest.mark.parametrize("n", [0, 1, 2])
def test_mode_shapes_are_continuous_at_every_interface_of_a_five_layer_stack(n):
    stack = st.preset("two-layer-vessel")
    assert len(stack.layers) == 5
    ms = find_modes(stack, n, 2)
    for mode in ms.modes:
        shape = solver.mode_shape(stack, mode)
        for i in range(4):
            r = stack.layers[i].outer_radius
            a, b = shape.radial(np.array([r]), layer=i), shape.radial(np.array([r]), layer=i + 1)
            u_scale = max(np.abs(a["U"][0]), np.abs(a["V"][0]), np.abs(b["U"][0]), 1e-3 * shape.amplitude)
            s_scale = max(np.abs(a["S"][0]), np.abs(a["T"][0]), np.abs(b["S"][0]), np.abs(b["T"][0]), 1e-30)
            for key, scale in (("U", u_scale), ("V", u_scale), ("S", s_scale), ("T", s_scale)):
                assert abs(a[key][0] - b[key][0]) <= 1e-7 * scale, (i, key)


@pytest.mark.parametrize("name", st.EXAMPLES)
def test_every_quantity_of_every_new_configuration(name):
    stack = st.preset(name)
    mode = find_modes(stack, 2, 1).modes[0]
    shape = solver.mode_shape(stack, mode)
    for q, spec in solver.QUANTITIES.items():
        g = shape.grid(q, 24, phase=0.0)
        inside = np.isin(g.region, {"all": range(len(stack.layers)), "fluid": stack.indices("fluid"),
                                    "solid": stack.indices("solid")}[spec.where])
        assert np.isfinite(g.values[inside]).all(), q
        assert np.isnan(g.values[~inside]).all(), q
    outlines = shape.outlines()
    labels = stack.labels()
    assert {f"{labels[i]} outer" for i in stack.indices("solid")} <= set(outlines)
    assert f"{labels[-1]} outer" in outlines if stack.outer_boundary == "free" else "vessel wall" in outlines


def test_the_quantity_registry_carries_what_the_explorer_needs():
    for name, q in solver.QUANTITIES.items():
        assert q.name == name and q.label and q.where in ("all", "fluid", "solid") and q.needs
        assert q.signed == q.linear
    assert not solver.QUANTITIES["speed"].signed and solver.QUANTITIES["vorticity"].signed


def _eight_layers() -> st.Stack:
    layers, r = [], 2e-6
    for i in range(8):
        r += 1e-6 if i % 2 == 0 else 0.4e-6
        layers.append(st.Layer.fluid(r, **WATER) if i % 2 == 0 else
                      st.Layer.solid(r, 1200.0, 2e6 * (1 + i), 0.4))
    return st.Stack(tuple(layers), 0.0, "rigid")


@pytest.mark.parametrize("n", [0, 2, 3])
def test_eight_layers_four_rings_in_fluid(n):
    """Four soft rings separated by fluid: the n >= 2 roots are slow (1e-4 of the lowest n = 0
    one) and still certified, right to their estimate against mpmath, and counted alike by the
    collocation."""
    stack = _eight_layers()
    ms = find_modes(stack, n, 3, high_precision=False)
    assert ms.certified and len(ms.modes) == 3
    model = system.model(stack)
    for m in ms.modes:
        ref, _ = polish_root_mp(model, n, m.Omega, 30, want=14)
        assert abs(ref - m.Omega) <= m.error_estimate * abs(m.Omega)
    radius = 1.01 * abs(ms.modes[-1].Omega)
    assert spectral.count_roots_in_disk(stack, n, radius / stack.time_scale, 24) == \
        _count_with_mirrors([z for z in ms.roots if abs(z) < radius])


def test_a_stack_whose_determinant_vanishes_identically_is_refused_with_a_reason():
    sealed = st.Stack((st.Layer.fluid(5e-6, 1000.0, 0.01),), 0.0, "rigid")   # incompressible, rigid wall
    with pytest.raises(ValueError, match="undetermined uniform pressure"):
        find_modes(sealed, 0, 1)
    assert find_modes(sealed, 1, 1).certified


def test_the_fluid_force_reads_any_stack():
    """The hydrodynamic function of the paper's ring equals that of its stack; an annulus split
    in two identical fluid layers, and the outer fluid of the coated ring (the force on the
    ring-and-coating body), follow from the same stack code."""
    from solver.force import hydrodynamic_function

    omega = np.array([1e4, 1e6, 1e8])
    paper_h = hydrodynamic_function(PAPER, omega)
    ring = st.Stack((st.Layer.solid(PAPER.a2, **RING), st.Layer.fluid(PAPER.a3, **WATER)), PAPER.a1, "rigid")
    split = st.Stack((st.Layer.solid(PAPER.a2, **RING), st.Layer.fluid(8e-6, **WATER),
                      st.Layer.fluid(PAPER.a3, **WATER)), PAPER.a1, "rigid")
    assert np.allclose(hydrodynamic_function(ring, omega), paper_h, rtol=1e-12)
    assert np.allclose(hydrodynamic_function(split, omega), paper_h, rtol=1e-9)
    coated = st.preset("coated-ring")
    outer = st.Stack((st.Layer.solid(coated.layers[2].outer_radius, **RING),
                      st.Layer.fluid(PAPER.a3, **WATER)), PAPER.a1, "rigid")
    assert np.allclose(hydrodynamic_function(coated, omega), hydrodynamic_function(outer, omega), rtol=1e-12)
    with pytest.raises(ValueError, match="no solid"):
        hydrodynamic_function(st.Stack((st.Layer.fluid(5e-6, **WATER),), 0.0, "rigid"), omega)
