"""Numerical properties of the determinant and the roots: one analytic function whatever the
evaluation path, agreement with an independent mpmath determinant, warm starts, certificates."""

import numpy as np
import pytest

from solver import layers, system
from solver.modes import find_modes
from solver.mp import polish_root_mp
from solver.params import PAPER, preset

CONFIGS = [("vacuum", "rigid"), ("outer", "rigid"), ("both", "rigid"), ("both", "elastic")]


def _logdet_forced(stack, n, Omega, series, hankel, monkeypatch):
    limit = 1e12 if series else 0.0
    monkeypatch.setattr(layers, "series_limit", lambda n, wide=False: limit)
    monkeypatch.setattr(layers, "HANKEL_LIMIT", 0.0 if hankel else 1e12)
    return system.log_det(stack, n, Omega)


@pytest.mark.parametrize(("case", "vessel"), CONFIGS)
@pytest.mark.parametrize("n", [0, 1, 2, 7])
def test_series_direct_and_hankel_paths_agree(case, vessel, n, monkeypatch):
    """The three evaluations of the layer basis give the same D(Omega): the exact factors
    between them are right (relative difference at the level of the direct path's cancellation)."""
    stack = system.build_stack(PAPER, case, vessel)
    low = np.array([0.3 + 0.2j, 2.0 + 1j, 5j, 3.0])
    a = _logdet_forced(stack, n, low, True, False, monkeypatch)
    b = _logdet_forced(stack, n, low, False, False, monkeypatch)
    assert np.max(np.abs(np.exp(a - b) - 1)) < 1e-5
    high = np.array([20 + 5j, 40 + 30j, 60j, 100 + 10j])
    c = _logdet_forced(stack, n, high, False, False, monkeypatch)
    d = _logdet_forced(stack, n, high, False, True, monkeypatch)
    assert np.max(np.abs(np.exp(c - d) - 1)) < 1e-5   # the direct path loses digits here: why Hankel


def test_determinant_is_real_on_the_axes():
    """D is real on the imaginary axis (and in vacuum on the real axis): what proves that the
    overdamped roots are exactly imaginary."""
    for case in ("outer", "both"):
        L = system.log_det(system.build_stack(PAPER, case, "elastic"), 2, 1j * np.linspace(0.01, 30, 50))
        assert np.allclose(np.sin(L.imag), 0, atol=1e-9)
    L = system.log_det(system.build_stack(PAPER, "vacuum", "rigid"), 3, np.linspace(0.1, 50, 50))
    assert np.allclose(np.sin(L.imag), 0, atol=1e-9)


HARD = [
    ("thin gap 0.5 um", "both", "rigid", 2, dict(a3=6e-6, a4=6.5e-6)),
    ("gap 2% of a1", "both", "elastic", 2, dict(a3=5.6e-6, a4=6.1e-6)),
    ("thin ring 1%", "both", "rigid", 3, dict(a2=5.05e-6)),
    ("soft ring 10 kPa", "both", "rigid", 2, dict(E1=1e4)),
    ("stiff ring 100 GPa", "outer", "elastic", 2, dict(E1=1e11, E2=1e11)),
    ("eta 10 Pa s", "both", "rigid", 2, dict(eta1=10.0, eta2=10.0)),
    ("n = 30", "both", "elastic", 30, {}),
]


@pytest.mark.parametrize(("label", "case", "vessel", "n", "changes"), HARD, ids=[h[0] for h in HARD])
def test_double_precision_against_mpmath_30_digits(label, case, vessel, n, changes):
    """>= 10 significant digits in double precision across the slider range (mpmath truth)."""
    p = PAPER.replace(**changes)
    ms = find_modes(p, case, vessel, n, 2, high_precision=False)
    assert ms.certified, ms.notes
    stack = system.build_stack(p, case, vessel)
    for m in ms.modes:
        z, digits = polish_root_mp(stack, n, m.Omega, 30)
        assert digits >= 16
        assert abs(z - m.Omega) <= 1e-10 * abs(z), (m.Omega, z)


def test_water_oscillatory_mode_and_automatic_high_precision():
    """In water the lowest n = 2 mode is underdamped; with the default settings a root whose
    error estimate is large is polished in mpmath and says so."""
    ms = find_modes(preset("water"), "both", "elastic", 2, 1)
    m = ms.modes[0]
    assert m.kind == "oscillatory" and 0 < m.damping_ratio < 1 and m.Omega.real > 0
    thin = find_modes(PAPER.replace(a2=5.05e-6), "both", "rigid", 3, 1)
    assert thin.modes[0].precision.startswith("mp") and thin.modes[0].error_estimate < 1e-15


def test_warm_start_matches_cold():
    p0 = PAPER
    p1 = PAPER.replace(a3=14.5e-6, eta2=0.012)
    base = find_modes(p0, "both", "elastic", 2, 3, high_precision=False)
    warm = find_modes(p1, "both", "elastic", 2, 3, guesses=base.guesses(), high_precision=False)
    cold = find_modes(p1, "both", "elastic", 2, 3, high_precision=False)
    assert warm.certified and cold.certified
    for a, b in zip(warm.modes, cold.modes, strict=True):
        assert a.Omega == pytest.approx(b.Omega, rel=1e-11)


def test_wide_series_evaluates_the_warm_circle_like_the_standard_path():
    """A warm circle is evaluated with the series over its wide range (``series_limit(n, wide=
    True)``, ~1e-10): on circles about the lowest roots, inside 0.7 of the singular radius, D
    agrees with the standard evaluation to 1e-10 at every point (so every winding number and
    moment is the same), and in most configurations some points do take the wider series."""
    import math

    from solver.modes import singular_radius

    differ = 0
    for params in (PAPER, preset("water")):
        for case, vessel in CONFIGS:
            for n in (0, 2, 5, 12):
                stack = system.build_stack(params, case, vessel)
                a = sorted(abs(z) for z in find_modes(params, case, vessel, n, 3, high_precision=False).roots)
                limit = 0.7 * singular_radius(stack)
                radii = [R for R in (0.7 * a[0], 1.5 * a[0], math.sqrt(a[0] * a[1]), 3 * a[-1]) if R < limit]
                assert radii
                took_wide = False
                for R in radii:
                    pts = R * np.exp(2j * np.pi * (np.arange(64) + 0.5) / 64)
                    std = system.log_det(stack, n, pts)
                    wide = system.log_det(stack, n, pts, wide=True)
                    assert np.all(np.abs(np.expm1(wide - std)) <= 1e-10), (case, vessel, n, R)
                    took_wide |= not np.array_equal(wide, std)
                differ += took_wide
    assert differ >= 8     # of 32 (measured 13: the fluids' layers near the standard limit)


def test_warm_start_through_a_widening_gap():
    """A dragged gap slider: each position 70 % wider than the last, warm-started from the previous
    roots.  The overdamped fluid roots descend as the gap widens, so roots move into the warm circle
    below the tracked one: they are located from the circle's moments (before, the count failed and
    the cold search ran), and every result equals the cold search's and is certified."""
    import solver.modes as modes

    cold_runs = []
    real_cold = modes._cold

    def counting_cold(*args, **kwargs):
        cold_runs.append(1)
        return real_cold(*args, **kwargs)

    guesses = {}
    warm_runs = 0
    for gap in 9.5e-6 * 1.7 ** np.arange(5):                 # 9.5 -> 79 um
        p = PAPER.replace(a3=PAPER.a2 + gap, a4=PAPER.a2 + gap + (PAPER.a4 - PAPER.a3))
        for n in (0, 7, 9):
            cold = find_modes(p, "both", "rigid", n, 1, high_precision=False)
            if n in guesses:
                before = len(cold_runs)
                modes._cold = counting_cold
                try:
                    warm = find_modes(p, "both", "rigid", n, 1, guesses=guesses[n], high_precision=False)
                finally:
                    modes._cold = real_cold
                warm_runs += len(cold_runs) == before
                assert warm.certified
                assert warm.modes[0].Omega == pytest.approx(cold.modes[0].Omega, rel=1e-9)
            guesses[n] = cold.guesses()
    assert warm_runs >= 10                                  # of 12: the warm path, not the fallback


def test_bad_warm_start_falls_back_to_cold():
    """Guesses that miss a root fail the count and trigger the full search: never silently wrong."""
    p = PAPER
    ms = find_modes(p, "both", "rigid", 2, 2, guesses=[4.47128j], high_precision=False)
    assert ms.certified
    assert ms.modes[0].abs_nd == pytest.approx(0.0406665, abs=1e-6)


def test_incompressible_limit():
    """c -> inf is a limit, not a division by zero: it matches c = 1e7 m/s."""
    a = find_modes(PAPER.replace(c1=np.inf, c2=np.inf), "both", "rigid", 2, 1, high_precision=False)
    b = find_modes(PAPER.replace(c1=1e7, c2=1e7), "both", "rigid", 2, 1, high_precision=False)
    assert a.modes[0].Omega == pytest.approx(b.modes[0].Omega, rel=1e-8)


def test_search_stops_honestly_at_the_longitudinal_singularity():
    """Very viscous, slow-sound fluid: rho c^2 + (4/3) j omega eta vanishes at a small |omega|, an
    essential singularity of D where compressional roots accumulate.  Roots inside are certified;
    asking for more than exist there is reported, not silently wrong."""
    p = PAPER.replace(a1=1e-6, a2=1.1e-6, a3=2e-6, a4=2.5e-6, c1=100, c2=100, eta1=10, eta2=10,
                      rho_f1=500, rho_f2=500)
    ok = find_modes(p, "both", "rigid", 2, 3, high_precision=False)
    assert ok.certified and len(ok.modes) == 3
    many = find_modes(p, "both", "rigid", 2, 8, high_precision=False)
    assert not many.certified
    assert any("longitudinal modulus" in note for note in many.notes)


def test_series_plan_scaled_from_the_unit_plan_equals_the_series_at_the_radii():
    """The series block's plan at any radii is the radius-free unit plan scaled (every entry is
    homogeneous in r): the block equals the series of Jt_n / Yt_n summed at those radii through
    the row operators, entry by entry, to rounding."""
    from solver import layers, media

    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(0, 25))
        regular = bool(rng.integers(0, 2))
        r = (1.0,) if regular else (1.0, float(1 + rng.uniform(0.01, 2)))
        r_c = 0.5 * r[0]
        medium = media.Fluid(1000.0, 1e-3, 1500.0) if rng.random() < 0.5 else media.Solid(1200.0, 2e6, 0.4)
        omega = np.array([2e3 * (1 + 1j * rng.random())])
        st = media.state(medium, omega, 1e-5, 1e5)
        if np.abs(st.ks2).max() * max(r) ** 2 > layers.series_limit(n):
            continue
        vals, mags = layers.series_block_plan(n, regular, r, r_c).block(st, magnitudes=True)
        direct, logs = layers._direct_block(n, st, np.array(r), r_c, r[0] if not regular else 0.0,
                                            max(r), regular)
        direct = direct * np.exp(logs)[:, None, None, :]
        # the columns both bases share: phi[Jt] (and phi[Yt]); for n = 0 all of them
        same = slice(None) if n == 0 else [0] if regular else [0, 2]
        vals, direct, mags = vals[..., same], direct[..., same], mags[..., same]
        scale = np.abs(direct).max(axis=(1, 2), keepdims=True)
        assert np.all(np.abs(vals - direct) <= 1e-9 * scale + 1e3 * np.finfo(float).eps * mags)


def test_single_threaded_blas_limits_and_restores_the_threads():
    """One BLAS thread inside, the caller's count restored after; a BLAS already at one thread is
    left alone (no limit set, nothing to restore)."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from solver.threads import single_threaded_blas

    def counts():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    for outer in (2, 1):
        with threadpool_limits(limits=outer, user_api="blas"):
            with single_threaded_blas():
                assert counts() == {1}
            assert counts() == {outer}


def test_the_axis_bracket_is_evaluated_only_for_a_root_off_the_axis_beyond_round_off(monkeypatch):
    """An overdamped root that the polish left on the imaginary axis to round-off is snapped
    without the 8 points of its bracket (the finalize batch: the root and its 16-point noise
    stencil); one moved off the axis by 1e-8 of its size gets the bracket, whose sign change
    puts it back on the axis."""
    from solver import modes

    stack = system.build_stack(PAPER, "both", "rigid")
    z = find_modes(PAPER, "both", "rigid", 2, 1).modes[0].Omega
    assert z.real == 0.0 and z.imag > 0
    sizes = []
    assemble = system.assemble

    def counted(stack, n, Omega, magnitudes=False):
        if magnitudes:
            sizes.append(len(Omega))
        return assemble(stack, n, Omega, magnitudes)

    monkeypatch.setattr(system, "assemble", counted)
    roots, quality, _ = modes._finalize(stack, 2, [complex(1e-14 * z.imag, z.imag)], 1, False)
    assert sizes == [1 + 16] and roots == [z]
    roots, quality, _ = modes._finalize(stack, 2, [complex(1e-8 * z.imag, z.imag)], 1, False)
    assert sizes == [17, 1 + 16 + 8] and roots == [z]
    assert quality[0][1] < 1e-10
