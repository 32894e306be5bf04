"""The transfer basis of a thin solid annulus (:mod:`solver.transfer`) against mpmath's Bessel
functions, its compiled kernels against their NumPy references, and what it is for: the elastic
vessel's roots to table precision without mpmath."""

import mpmath as mp
import numpy as np
import pytest

from solver import media, system, transfer
from solver import roots as rootfind
from solver.layers import compiled
from solver.modes import find_modes, structural_origin_zeros
from solver.mp import _columns, polish_root_mp
from solver.params import PAPER, PRESETS
from solver.stack import paper, topology

EPS = np.finfo(float).eps


def _reference(stack, layer, n, Omega, dps=150):
    """Phi(r_out) = C(r_out) C(r_in)^-1 B from mpmath's plain J_n, Y_n (:mod:`solver.mp`), B the
    initial basis."""
    with mp.workdps(dps):
        omega = mp.mpc(Omega) / mp.mpf(stack.time_scale)
        b = [_columns(n, layer, omega, stack, mp.mpf(float(r))) for r in (layer.r_in, layer.r_out)]
        C_in, C_out = (mp.matrix([[b[i][c][q] for c in range(4)] for q in range(4)]) for i in (0, 1))
        T = C_out * mp.inverse(C_in) * mp.matrix(transfer.initial_basis(n).tolist())
        return np.array([[complex(T[i, j]) for j in range(4)] for i in range(4)])


def _state(stack, layer, Omega):
    return media.state(layer.medium, stack.omega(np.atleast_1d(Omega)), stack.length, stack.stress)


@pytest.mark.parametrize("n", [0, 1, 2, 5, 12])
def test_transfer_block_against_mpmath_bessel_functions(n):
    """Every entry of Phi(r_out) within 4 eps of the sum of the magnitudes of its terms, from
    the polynomial plan (low |k h|) and from the stepped recurrence (the paper's ring and
    vessel, |Omega| from 0.03 to 2e4), and both evaluations agree."""
    stack = system.build_stack(PAPER, "both", "elastic")
    for layer in (stack.layers[1], stack.layers[3]):
        for Omega in (0.03j, 0.5 + 0.7j, 30 + 2j, 3000 + 100j):
            st = _state(stack, layer, Omega)
            ref = _reference(stack, layer, n, Omega)
            vals, mags = transfer.transfer_block(n, st, layer.r_in, layer.r_out, magnitudes=True)
            ends = np.array([layer.r_in, layer.r_out])
            stepped, stepped_mags = transfer._stepped(n, st, layer.r_in, ends, True)
            assert np.all(np.abs(vals[0, 0] - transfer.initial_basis(n)) == 0)
            assert np.all(np.abs(vals[0, 1] - ref) <= 4 * EPS * mags[0, 1] + 1e-300)
            assert np.all(np.abs(stepped[0, 1] - ref) <= 4 * EPS * stepped_mags[0, 1] + 1e-300)


def test_high_frequency_leaves_the_polynomial_for_the_steps():
    """Past the polynomial's degree (|Omega| = 3000 for the ring: many wavelengths' worth of
    terms) the points go to the stepped recurrence, within one call, and still match mpmath."""
    stack = system.build_stack(PAPER, "both", "elastic")
    layer = stack.layers[1]
    Omega = np.array([0.5 + 0.7j, 3000 + 100j])
    st = _state(stack, layer, Omega)
    plan = transfer.transfer_plan(2, st, layer.r_in, layer.r_out)
    assert plan.block(st.rho_om2, False)[2].tolist() == [False, True]
    vals, mags = transfer.transfer_block(2, st, layer.r_in, layer.r_out, magnitudes=True)
    for p, z in enumerate(Omega):
        assert np.all(np.abs(vals[p, 1] - _reference(stack, layer, 2, z)) <= 4 * EPS * mags[p, 1] + 1e-300)


def test_the_low_degree_plan_serves_where_its_terms_fall_off_and_hands_over_elsewhere():
    """The plan tried first (degree ``LOW_DEGREE``) gives the full plan's coefficients to rounding
    for its degrees; at a frequency past it the points go to the degree-30 plan, and past that to
    the steps, within one call, and every point still matches mpmath."""
    stack = system.build_stack(PAPER, "both", "elastic")
    layer = stack.layers[3]
    st = _state(stack, layer, np.array([0.5 + 0.7j]))
    low = transfer.transfer_plan(2, st, layer.r_in, layer.r_out, transfer.LOW_DEGREE)
    full = transfer.transfer_plan(2, st, layer.r_in, layer.r_out)
    J = transfer.LOW_DEGREE + 1
    assert low.A.shape[0] == J
    assert np.all(np.abs(low.A - full.A[:J]) <= 4 * EPS * np.abs(full.A[:J]).max(axis=(1, 2))[:, None, None])
    # one point each: the low plan suffices, the full plan is needed, the steps are needed
    Omega = np.array([0.5 + 0.7j, 800 + 50j, 3e4 + 1e3j])
    st = _state(stack, layer, Omega)
    assert low.block(st.rho_om2, False)[2].tolist() == [False, True, True]
    assert full.block(st.rho_om2, False)[2].tolist() == [False, False, True]
    vals, mags = transfer.transfer_block(2, st, layer.r_in, layer.r_out, magnitudes=True)
    for p, z in enumerate(Omega):
        assert np.all(np.abs(vals[p, 1] - _reference(stack, layer, 2, z)) <= 4 * EPS * mags[p, 1] + 1e-300)


def test_compiled_transfer_kernels_equal_the_numpy_references():
    """The stepped kernel against :func:`solver.transfer.transfer_columns_reference` inside the
    layer (the fields' radii), and the polynomial plan's kernel against its NumPy form."""
    stack = system.build_stack(PRESETS["water"], "both", "elastic")
    layer = stack.layers[3]
    r = np.linspace(layer.r_in, layer.r_out, 7)
    for n in (0, 1, 3, 9):
        st = _state(stack, layer, np.array([0.1j, 2 + 1j, 400 + 30j]))
        kernel = transfer.transfer_columns(n, st, layer.r_in, r)
        ref = transfer.transfer_columns_reference(n, st, layer.r_in, r)
        assert np.max(np.abs(kernel - ref)) <= 64 * EPS * np.max(np.abs(ref))
        assert np.all(kernel[:, 0] == transfer.initial_basis(n))
        plan = transfer.transfer_plan(n, st, layer.r_in, layer.r_out)
        E = np.zeros((4, 4))
        E[2, 0] = E[3, 1] = -1.0
        r0 = layer.r_in
        at_rest = (np.array([v]) for v in (st.lam_over_M[0].real, (4 * st.mu[0] * (1 - st.q[0])).real,
                                            st.inv_M[0].real, (1 / st.mu[0]).real, 0.0))
        P0, P1, P2 = (a[0].real for a in transfer._state_matrices(n, *at_rest))
        G = (P0 / r0 + P1 + P2 * r0, P1 + 2 * r0 * P2, r0 * P2)
        c0 = np.zeros_like(plan.A)
        c0[0] = transfer.initial_basis(n)
        t = (layer.r_out - r0) / r0
        ref_poly, _ = plan._series(G, r0 * E, t, c0, np.abs(c0))
        kern_poly, _ = compiled().transfer_polynomial_step(*G, r0 * E, t, c0, np.abs(c0), 200)
        size = np.abs(ref_poly).max(axis=(1, 2))[:, None, None]
        assert np.all(np.abs(kern_poly - ref_poly) <= 16 * EPS * size)


def test_elastic_vessel_roots_to_table_precision_without_mpmath():
    """The roots whose Bessel-basis estimates were 1e-11..2e-10 (true errors to 4.7e-11, so that
    a table's 1e-11 took ~0.7 s of mpmath each): now double precision, true error <= 1e-12 and
    below the estimate, which is below 1e-11."""
    for params, n in ((PAPER, 2), (PAPER, 3), (PRESETS["water"], 2), (PRESETS["water"], 3)):
        ms = find_modes(params, "both", "elastic", n, 3, tol=1e-11)
        assert ms.certified
        stack = system.build_stack(params, "both", "elastic")
        for m in ms.modes:
            assert m.precision == "double" and m.error_estimate <= 1e-11
            ref, agree = polish_root_mp(stack, n, m.Omega, 40)
            assert agree >= 20
            true_error = abs(ref - m.Omega) / abs(ref)
            assert true_error <= min(m.error_estimate, 1e-12), (params, n, m)


@pytest.mark.parametrize(("case", "vessel"), [("both", "elastic"), ("outer", "elastic"), ("vacuum", "rigid")])
@pytest.mark.parametrize("n", [0, 1, 2])
def test_the_zero_at_omega_zero_keeps_its_order(case, vessel, n):
    """D's winding on circles of 1e-9 .. 1e-6 equals the stack topology's order of the zero at
    0 (measured on the canonical stack): at n = 1 the first column of the basis is the rigid
    translation, carried exactly, or D is round-off below |Omega| ~ 1e-7."""
    model = system.build_stack(PAPER, case, vessel)
    assert any(layer.transfer(n) for layer in model.layers)
    expected = structural_origin_zeros(topology(paper(PAPER, case, vessel)), n)
    for k in (-9, -8, -7, -6):
        circle, _ = rootfind.sample_circle(lambda z: system.log_det(model, n, z), 10.0**k, points=32,
                                           max_points=512)
        assert circle.resolved and circle.winding == expected


def test_a_free_ring_keeps_its_zero_when_a_column_has_one_entry():
    """In vacuum at n = 0 the ring's U and V columns reach only the rows at a2 (free at a1): each
    holds one nonzero entry, a factor of D.  Scaled by its own size, the root was divided out and
    the estimates came out 1e-9..1e-5 for roots good to 1e-16; the transfer columns keep their
    scale."""
    ms = find_modes(PAPER, "vacuum", "rigid", 0, 3, high_precision=False)
    stack = system.build_stack(PAPER, "vacuum", "rigid")
    for m in ms.modes:
        ref, _ = polish_root_mp(stack, 0, m.Omega, 40)
        assert abs(ref - m.Omega) <= m.error_estimate * abs(ref)
        assert m.error_estimate < 1e-13


def test_the_vessel_fields_inside_the_transfer_layer():
    """The mode shape inside the vessel comes from the stepped recurrence: continuous with the
    fluid at a3 and traction-free at a4."""
    from solver.fields import ModeShape

    mode = find_modes(PAPER, "both", "elastic", 2, 1).modes[0]
    shape = ModeShape(PAPER, "both", "elastic", mode)
    inside = len(shape.stack.layers) - 1
    assert shape.stack.layers[inside].transfer(2)
    fluid = shape.radial(np.array([PAPER.a3]), layer=inside - 1)
    vessel = shape.radial(np.array([PAPER.a3, PAPER.a4]), layer=inside)
    scale = {k: np.abs(shape.radial(np.linspace(PAPER.a1, PAPER.a4, 50))[k]).max() for k in "UVST"}
    for key in "UVST":
        assert abs(vessel[key][0] - fluid[key][0]) <= 1e-9 * scale[key]
    assert abs(vessel["S"][1]) <= 1e-9 * scale["S"] and abs(vessel["T"][1]) <= 1e-9 * scale["T"]
