"""The edges of the parameter space where the solver once was silently wrong (issue 9): each case
is checked against a reference computed along a different path than the one the solver takes."""

import mpmath as mp
import numpy as np
import pytest

from solver import system
from solver.modes import find_modes
from solver.mp import _polish_once, axis_roots_mp, matrix_mp, polish_root_mp
from solver.params import N_MAX, PAPER, ParameterError, check_n
from solver.stress import random_case


def _reference_on_axis(stack, n, t, dps):
    """A root j t of D refined at ``dps`` digits by mpmath's own secant on the imaginary part, with
    D normalised at the start (independent of the solver's bracketing in relative coordinates)."""
    with mp.workdps(dps):
        d0 = mp.det(matrix_mp(stack, n, mp.mpc(0, mp.mpf(t) * 1.001)))

        def f(s):
            return mp.re(mp.det(matrix_mp(stack, n, mp.mpc(0, s))) * mp.conj(d0) / abs(d0) ** 2)
        return mp.findroot(f, (mp.mpf(t), mp.mpf(t) * (1 + mp.mpf(10) ** -6)), solver="secant")


def test_high_precision_above_150_digits_keeps_the_oscillatory_root():
    """``--precision 155`` once printed the root 16.523 + 11.783j as 11.783j, 'overdamped':
    the polish ran once below its 160-digit cap, 'agreed' with nothing and snapped to the axis."""
    stack = system.build_stack(PAPER, "both", "rigid")
    z = complex(16.523001523014637, 11.783337907805603)
    w, agree = polish_root_mp(stack, 2, z, 155, as_mp=True)
    assert agree >= 16
    with mp.workdps(40):
        ref = mp.findroot(lambda v: mp.det(matrix_mp(stack, 2, v)), mp.mpc(z), solver="muller")
        assert abs(w - ref) / abs(ref) < mp.mpf(10) ** -30
    assert abs(complex(w).real - 16.523001523) < 1e-8


def test_polished_digits_of_a_root_on_the_imaginary_axis_are_its_own():
    """``--precision 40``, both/rigid n = 2: the overdamped roots were printed to 30 digits
    ('mp30'), but the digits past the 16th were those of the double nearest the root (the axis
    root was rebuilt as ``1j * imag`` at mpmath's working precision, 53 bits)."""
    stack = system.build_stack(PAPER, "both", "rigid")
    ms = find_modes(PAPER, "both", "rigid", 2, 2, high_precision=True, digits=40)
    for m in ms.modes:
        assert m.kind == "overdamped" and m.precision.startswith("mp")
        agree = int(m.precision[2:])
        assert agree >= 28
        with mp.workdps(60):
            shown = mp.mpf(m.digits.split("+")[1].rstrip("j"))
            ref = _reference_on_axis(stack, 2, m.Omega.imag, 60)
            assert abs(shown - ref) / ref < mp.mpf(10) ** (2 - agree)


def test_tiny_root_error_estimate_is_not_a_false_precision_claim():
    """Gap a3 = a2 (1 + 1e-3): the lowest root (1.3e-10) was reported 'mp24' with a true error of
    7e-12 (mpmath's findroot, unscaled, stopped on |D| < tol after one step at 44 and 64 digits)."""
    p = PAPER.replace(a3=5.5055e-6)
    ms = find_modes(p, "both", "rigid", 2, 1)
    m = ms.modes[0]
    stack = system.build_stack(p, "both", "rigid")
    ref = _reference_on_axis(stack, 2, m.Omega.imag, 200)
    true_error = float(abs(ref - m.Omega.imag) / ref)
    assert true_error <= m.error_estimate
    assert true_error < 1e-15
    # the polish at 34 and 44 digits does not pretend: it fails, and 64 digits find the root
    assert _polish_once(stack, 2, m.Omega, 34, True) is None


def test_genuine_root_near_zero_of_a_thin_vessel_is_kept():
    """Vessel a4 = a3 (1 + 1e-6): double precision is round-off below |Omega| ~ 1e-8 and puts the
    slowest root anywhere there (9e-14 j, 48 times off, or -2.2e-13 j, depending on the order of
    the sums); it was thrown away as round-off.  A root the winding counts there is looked for on
    the imaginary axis in mpmath instead (13 decades, rising precision) and kept."""
    p = PAPER.replace(a4=PAPER.a3 * (1 + 1e-6))
    ms = find_modes(p, "both", "elastic", 2, 3)
    assert len(ms.modes) == 3
    assert ms.modes[0].kind == "overdamped" and ms.modes[0].Omega.imag < 1e-13
    stack = system.build_stack(p, "both", "elastic")
    ref = _reference_on_axis(stack, 2, ms.modes[0].Omega.imag, 200)
    assert float(abs(ref - ms.modes[0].Omega.imag) / ref) <= max(ms.modes[0].error_estimate, 1e-12)
    # and D changes sign across it at 200 digits
    assert len(axis_roots_mp(stack, 2, float(ref) / 2, float(ref) * 2, 200, points=8)) == 1


def test_a_round_off_crossing_of_the_mpmath_determinant_is_not_taken_for_a_hidden_root():
    """Stress seed 907, sample 9 (both/elastic n = 1, thin layers): double precision is round-off
    below |Omega| = 8e-9 and the circle there counts one root.  The mpmath axis scan once found a
    sign change of D at 2.5388e-9 j at every precision, because D there is j times a real
    function and the scan took the phase from a round-off value.  Now the scan takes the phase
    where |D| is largest and trusts only real brackets, and (since the bracket's findroot no
    longer returns the bracket's end, see the test below) the hidden root is located where it
    is: 3.10622e-9 j, as the independent Chebyshev collocation (3.10622e-9 j) has it, with D
    changing sign across it at 60 and 240 digits."""
    from solver.spectral import collocation_roots

    rng = np.random.default_rng(907)
    p, case, vessel, n = [random_case(rng) for _ in range(10)][9]
    ms = find_modes(p, case, vessel, n, 2, high_precision=False)
    stack = system.build_stack(p, case, vessel)
    for m in ms.modes:
        if m.certified and abs(m.Omega) > 1e-8:
            w, agree = polish_root_mp(stack, n, m.Omega, 30)
            assert w is not None and agree >= 10
            assert abs(w - m.Omega) <= max(m.error_estimate, 1e-13) * abs(w)
    tiny = ms.modes[0].Omega
    assert ms.certified and tiny.real == 0
    assert not any(abs(m.Omega.imag - 2.5388e-9) < 1e-12 for m in ms.modes)
    colloc = min(collocation_roots(p, case, vessel, n, count=2), key=abs) * p.time_scale
    assert abs(colloc.imag - tiny.imag) <= 1e-6 * tiny.imag
    for dps in (60, 240):
        below, above = (_det_on_axis(stack, n, tiny.imag * f, dps) for f in (0.99, 1.01))
        # D is j times a real function on the axis here: its imaginary part changes sign
        assert mp.im(below) * mp.im(above) < 0 and abs(mp.re(below)) < 1e-20 * abs(mp.im(below))


def test_a_cancelled_series_term_leaves_no_rounding_behind():
    """Stress seed 905, sample 85 (outer/elastic n = 0: a 1 % ring of E = 87 kPa in a 100 GPa
    vessel).  The y^0 term of the shear stress of the vessel's rigid rotation cancels exactly
    (g'/r - g'' = 2 - 2); its rounding, times the vessel's modulus, once swamped the inertial term
    and moved the double-precision root by 1.2e-7 while the estimate said 1.5e-10.  The plan now
    drops it (:data:`solver.layers.CANCELLED`): the double-precision root is right, and its
    estimate is at round-off and above its true error."""
    rng = np.random.default_rng(905)
    p, case, vessel, n = [random_case(rng) for _ in range(86)][85]
    stack = system.build_stack(p, case, vessel)
    double = find_modes(p, case, vessel, n, 1, high_precision=False).modes[0]
    ref = float(_reference_on_axis(stack, n, double.Omega.imag, 40))
    error = abs(double.Omega.imag - ref) / ref
    assert error <= 1e-14
    assert double.error_estimate >= error and double.error_estimate < 1e-13
    # the error grew with the vessel's modulus: 10x stiffer, still right
    stiff = p.replace(E2=10 * p.E2)
    root = find_modes(stiff, case, vessel, n, 1, high_precision=False).modes[0].Omega
    ref = float(_reference_on_axis(system.build_stack(stiff, case, vessel), n, root.imag, 40))
    assert abs(root.imag - ref) <= 1e-14 * ref


def test_series_truncation_keeps_the_terms_of_small_entries():
    """Stress seed 905, sample 611 (outer/elastic n = 12): the series block dropped powers whose
    terms were below 1e-20 of the largest term of their group, but an entry (the log part of
    Yt_12) was many orders below the others: the root moved by 1.4e-8 with an estimate of 9e-14.
    The criterion is now per entry.  Also: an empty batch of frequencies is a valid call."""
    rng = np.random.default_rng(905)
    p, case, vessel, n = [random_case(rng) for _ in range(612)][611]
    m = find_modes(p, case, vessel, n, 1, high_precision=False).modes[0]
    stack = system.build_stack(p, case, vessel)
    ref, agree = polish_root_mp(stack, n, m.Omega, 30)
    assert agree >= 15
    assert abs(ref - m.Omega) <= max(m.error_estimate, 1e-13) * abs(ref)
    assert system.log_det(stack, n, np.zeros(0, complex)).shape == (0,)


def test_many_roots_per_n_are_found_and_the_lower_ones_certified():
    """``--count 50`` (both/elastic, n = 7) returned 28 roots: the circle at 0.7 times the singular
    radius, where compressional roots accumulate, could not be resolved.  Circles in between now
    are, and roots below the first unlocated annulus stay certified one by one."""
    ms = find_modes(PAPER, "both", "elastic", 7, 50)
    assert len(ms.modes) == 50
    certified = [m for m in ms.modes if m.certified]
    assert len(certified) >= 30
    assert all(m.certified for m in ms.modes[: len(certified)])  # a prefix of the spectrum


def test_n_beyond_the_verified_range_is_refused_with_the_rule():
    assert check_n(N_MAX) == N_MAX
    with pytest.raises(ParameterError, match=f"at most {N_MAX}"):
        check_n(N_MAX + 1)
    ms = find_modes(PAPER, "both", "rigid", N_MAX, 1)
    assert ms.certified and len(ms.modes) == 1


def test_a_hidden_root_bracket_is_refined_not_returned_at_its_end():
    """Stress seed 905, sample 1069 (outer/elastic n = 1: a soft, thin, free vessel): an
    overdamped root at Omega = 5.454e-6j, inside the circle where double precision is round-off.
    The mpmath axis scan brackets it, but the bracket's function once took two arguments with
    defaults, so ``mp.findroot`` read the second starting point as the bracket's end and returned
    that end unverified: the root was dropped and the count disagreed with the collocation."""
    from solver.spectral import collocation_roots

    rng = np.random.default_rng(905)
    p, case, vessel, n = [random_case(rng) for _ in range(1070)][1069]
    stack = system.build_stack(p, case, vessel)
    ts = axis_roots_mp(stack, n, 4e-6, 7e-6, 60, points=4)
    assert len(ts) == 1
    # the independent Chebyshev collocation (omega in rad/s) has the same root
    tiny = min(collocation_roots(p, case, vessel, n, count=2), key=abs) * p.time_scale
    assert abs(tiny.real) < 1e-9 * abs(tiny)
    assert abs(float(ts[0]) - tiny.imag) <= 1e-6 * tiny.imag
    assert abs(_det_on_axis(stack, n, ts[0], 60)) < 1e-30 * abs(_det_on_axis(stack, n, 4e-6, 60))


def _det_on_axis(stack, n, t, dps):
    with mp.workdps(dps):
        return mp.det(matrix_mp(stack, n, mp.mpc(0, t)))


def test_a_root_in_a_valley_of_the_determinant_along_the_axis_is_located_in_bounded_work():
    """Stress seed 905, sample 300 (outer/elastic n = 4: a 100 GPa ring in a 38 kPa vessel, 3 %
    thick): the first circle holds 89 roots.  One, 4217.85j, sits in a valley of |D| along the
    imaginary axis (log |D| is 200 below its neighbours'), so the circles next to it are not
    resolved and the moments of the annulus never located it; the split circle could even fall
    outside its annulus.  The mpmath axis scan then ran over 88 roots at rising precision:
    41 minutes.  Now the split circles stay inside their annulus and a sign-change scan of D on the
    axis finds the root; the search is certified in a bounded number of evaluations."""
    rng = np.random.default_rng(905)
    p, case, vessel, n = [random_case(rng) for _ in range(301)][300]
    ms = find_modes(p, case, vessel, n, 1)
    # the disk's winding counts a complex root and its mirror -conj(z) apart
    assert ms.certified and ms.roots_in_disk == 89
    assert sum(1 if z.real == 0 else 2 for z in ms.roots) == 89
    assert ms.evaluations < 200_000
    stack = system.build_stack(p, case, vessel)
    valley = min(ms.roots, key=lambda z: abs(z - 4217.85j))
    assert valley.real == 0
    ref = float(_reference_on_axis(stack, n, valley.imag, 40))
    assert abs(valley.imag - ref) <= 1e-11 * ref
    lowest = ms.modes[0]
    ref = float(_reference_on_axis(stack, n, lowest.Omega.imag, 40))
    assert abs(lowest.Omega.imag - ref) / ref <= lowest.error_estimate


def test_the_circle_splitting_an_annulus_lies_inside_it():
    """Where no candidate circle is resolved, the one returned still lies strictly inside the
    annulus (once it fell outside, at the nudge 1.031, and handed the same roots to both halves);
    an annulus too thin for any candidate gives None."""
    from solver.roots import _splitting_circle

    rng = np.random.default_rng(0)

    def noise(z):  # a determinant no circle resolves: its phase jumps between neighbours
        return rng.normal(size=np.shape(z)) + 1j * rng.uniform(-np.pi, np.pi, size=np.shape(z))

    for r_in, r_out in ((4230.0, 4448.0), (1.0, 1.0001), (0.0, 3.0), (1e-3, 10.0)):
        circle, evals = _splitting_circle(noise, r_in, r_out, 0, 6)
        assert circle is not None and not circle.resolved and evals > 0
        assert r_in < circle.radius < r_out
    assert _splitting_circle(noise, 1.0, np.nextafter(1.0, 2.0), 0, 6)[0] is None
