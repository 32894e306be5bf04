"""The compiled kernels (:mod:`solver.kernels`) against their NumPy references in
:mod:`solver.layers`, :mod:`solver.media` and :mod:`solver.roots`: the same numbers to rounding, on
every evaluation path."""

import numpy as np
import pytest

from solver import kernels, layers, media, system
from solver import roots as rootfind
from solver.params import PAPER, PRESETS

EPS = np.finfo(float).eps


def _bessel_layers(params, case, vessel, n, scale, rng, points=24):
    """(layer, state at the points whose shear wave is evaluated from Bessel functions) for
    frequencies of modulus ~``scale`` in every direction of the complex plane."""
    stack = system.build_stack(params, case, vessel)
    Omega = scale * rng.uniform(0.5, 2.0, points) * np.exp(2j * np.pi * rng.uniform(0, 1, points))
    omega = stack.omega(Omega)
    for layer in stack.layers:
        st = media.state(layer.medium, omega, stack.length, stack.stress)
        bessel = np.abs(st.ks2) * layer.r_out**2 > layers.series_limit(n)
        if bessel.any():
            yield layer, media.sub_state(st, bessel)


@pytest.mark.parametrize("n", [0, 1, 2, 5, 12, 40])
@pytest.mark.parametrize(("case", "vessel"), [("both", "rigid"), ("outer", "rigid"), ("both", "elastic")])
def test_compiled_bessel_block_equals_the_numpy_reference(case, vessel, n):
    """Every entry within a few eps of the sum of the magnitudes of its terms (the running
    rounding bound of the reference), every log-scale within a few eps of its size: the series,
    direct and Hankel branches (|Omega| from 0.1 to 10^4, fluids and solids, cores and annuli)."""
    rng = np.random.default_rng(n)
    seen = set()
    for params in (PAPER, PRESETS["water"]):
        for scale in (0.1, 1.0, 10.0, 100.0, 1e3, 1e4):
            for layer, st in _bessel_layers(params, case, vessel, n, scale, rng):
                r = system.layer_radii(layer)
                r_c = layers.basis_centre(layer.r_in, layer.r_out)
                ref, ref_logs, mags = layers._direct_block(n, st, r, r_c, layer.r_in, layer.r_out,
                                                           layer.regular, magnitudes=True)
                vals, logs, compiled_mags = layers._compiled_direct_block(
                    n, st, r, r_c, layer.r_in, layer.r_out, layer.regular, magnitudes=True)
                assert vals.shape == ref.shape and logs.shape == ref_logs.shape
                assert np.all(np.abs(vals - ref) <= 16 * EPS * mags + 1e-300)
                # the magnitudes of the error estimate: the reference's, to rounding
                assert np.all(np.abs(compiled_mags - mags) <= 8 * EPS * mags)
                plain = layers._compiled_direct_block(n, st, r, r_c, layer.r_in, layer.r_out, layer.regular)
                assert len(plain) == 2 and np.array_equal(plain[0], vals)
                assert np.all(np.abs(logs - ref_logs) <= 16 * EPS * (np.abs(ref_logs) + 10))
                hankel = np.abs(np.sqrt(st.ks2).imag) * layer.r_out > layers.HANKEL_LIMIT
                seen |= {("hankel", layer.regular)} if hankel.any() else set()
                seen |= {("direct", layer.regular)} if not hankel.all() else set()
    if case == "both":   # the inner fluid: a core
        assert ("direct", True) in seen and ("hankel", True) in seen
    assert ("hankel", False) in seen and ("direct", False) in seen


def test_compiled_bessel_block_with_some_points_from_the_series():
    """A batch whose compressional wavenumber is small at some points and not at others (a
    compressible fluid at high frequency): both branches in one call."""
    stack = system.build_stack(PRESETS["water"].replace(c2=30.0), "both", "rigid")
    layer = stack.layers[-1]
    n = 2
    Omega = np.geomspace(1.0, 1e6, 40) * np.exp(0.3j)
    st = media.state(layer.medium, stack.omega(Omega), stack.length, stack.stress)
    small = np.abs(st.kp2) * layer.r_out**2 <= layers.series_limit(n)
    assert small.any() and not small.all()
    r = system.layer_radii(layer)
    r_c = layers.basis_centre(layer.r_in, layer.r_out)
    ref, ref_logs, mags = layers._direct_block(n, st, r, r_c, layer.r_in, layer.r_out, False, True)
    vals, logs, compiled_mags = layers._compiled_direct_block(n, st, r, r_c, layer.r_in, layer.r_out, False,
                                                              magnitudes=True)
    assert np.all(np.abs(vals - ref) <= 16 * EPS * mags + 1e-300)
    assert np.all(np.abs(logs - ref_logs) <= 16 * EPS * (np.abs(ref_logs) + 10))
    assert np.all(np.abs(compiled_mags - mags) <= 8 * EPS * mags)


@pytest.mark.parametrize("n", [0, 1, 3, 20])
def test_compiled_series_entries_equal_the_features_product(n):
    """The entries of every series layer of the paper's stacks: the compiled loop against
    ``features @ B`` (NumPy, the reference that also gives the magnitudes)."""
    from solver import kernels

    rng = np.random.default_rng(7 + n)
    for case, vessel in (("both", "elastic"), ("outer", "rigid"), ("vacuum", "rigid")):
        stack = system.build_stack(PAPER, case, vessel)
        asm = system.assembler(stack, n)
        for scale in (1e-4, 0.1, 1.0, 3.0):
            Omega = scale * np.exp(2j * np.pi * rng.uniform(0, 1, 17))
            omega = stack.omega(Omega)
            for i, layer in enumerate(stack.layers):
                st = media.state(layer.medium, omega, stack.length, stack.stress)
                plan = asm.plan(i)
                arguments = plan.arguments(st)
                if arguments[1][1] > asm.limit:
                    continue
                F, layout = plan.features(st, arguments)
                B, B_abs = plan.coefficients(layout)
                src, dst, sign = asm.places[i]
                ref = (F.real @ B + 1j * (F.imag @ B))[:, src] * sign
                ref_mags = ((np.abs(F.real) + np.abs(F.imag)) @ B_abs)[:, src]
                y, w, layout2, top, weight, source, power = plan.terms(st, arguments)
                assert layout2 == layout
                top2, rows, *_ = plan.layout_for(arguments[1])
                assert top2 == top
                for magnitudes in (False, True):
                    M = np.zeros((Omega.size, asm.N**2), complex)
                    mags = np.zeros((Omega.size, asm.N**2))
                    kernels.series_entries(y, w, weight, source, power, top, rows, plan.unit.row_ptr,
                                           plan.unit.nz_qc, plan.values, 4 * plan.C, src, sign, dst, M,
                                           magnitudes, plan.magnitudes, mags)
                    F_size = B.shape[0]
                    assert np.all(np.abs(M[:, dst] - ref) <= 4 * F_size * EPS * ref_mags + 1e-300)
                    if magnitudes:
                        assert np.all(np.abs(mags[:, dst] - ref_mags) <= 4 * F_size * EPS * ref_mags)
                    else:
                        assert not mags.any()


@pytest.mark.parametrize("n", [0, 2, 20, 60])
@pytest.mark.parametrize("regular", [True, False])
def test_compiled_series_plan_tables_equal_the_numpy_reference(n, regular):
    """A series plan's coefficients, their magnitudes and log sizes, and the powers a batch needs,
    compiled against the NumPy references, for a core and an annulus of the paper's radii."""
    from solver import layers

    r = (0.8,) if regular else (0.6, 1.3)
    r_c = layers.basis_centre(0.0 if regular else r[0], r[-1])
    plan = layers.series_block_plan(n, regular, r, r_c)
    B, B_abs, log_sizes = layers._plan_tables(plan.unit, r, r_c)
    plan_B, plan_B_abs, plan_log_sizes = plan.tables()
    assert np.all(np.abs(plan_B - B) <= 2 * EPS * np.abs(B))
    assert np.all(np.abs(plan_B_abs - B_abs) <= 2 * EPS * B_abs)
    finite = np.isfinite(log_sizes)
    assert np.array_equal(finite, np.isfinite(plan_log_sizes))
    assert np.all(np.abs(plan_log_sizes[finite] - log_sizes[finite]) <= 1e-13)
    # only the unit plan's nonzero coefficients are stored: the others are 0 in the reference
    assert plan.values.size == plan.unit.nonzero.size * len(r) < B.size / 3
    for log_y_p, log_y_s in ((-80.0, -80.0), (-5.0, -3.0), (0.0, 2.5), (3.0, 4.5)):
        assert np.array_equal(plan._needed(log_y_p, log_y_s),
                              layers._powers_needed(plan_log_sizes, plan.unit.from_p, log_y_p, log_y_s))
    # a batch's layout (its rows of B and their features, one compiled call) from the reference's
    # powers needed
    unit = plan.unit
    for ip, i_s in ((0, 0), (40, 55), (80, 95), (200, 200)):
        log_y = layers._LOG_MIN + np.array([ip, i_s]) * layers._LOG_STEP
        needed = layers._powers_needed(plan_log_sizes, unit.from_p, *log_y)
        rows = np.flatnonzero(unit.power_of_row < needed[unit.group_of_row])
        group = unit.group_of_row[rows]
        top, kept, (weight, source, power) = plan._layout(ip, i_s)
        assert top == needed.max() and np.array_equal(kept, rows)
        assert np.array_equal(weight, unit.weight_of_group[group])
        assert np.array_equal(source, unit.source_of_group[group])
        assert np.array_equal(power, unit.power_of_row[rows])
    # the rows a block at a layout uses (the field path): the same as the dense tables' rows
    for rows in (np.arange(plan_B.shape[0]), np.arange(1, plan_B.shape[0], 3), np.zeros(0, np.int64)):
        dense, dense_abs = plan.dense_rows(rows)
        assert np.array_equal(dense, plan_B[rows]) and np.array_equal(dense_abs, plan_B_abs[rows])


@pytest.mark.parametrize("params", [PAPER, PRESETS["water"], PAPER.replace(c1=float("inf"), c2=float("inf"))])
def test_compiled_medium_state_equals_the_numpy_reference(params):
    """Solids, compressible and incompressible fluids, frequencies in every direction (and 0)."""
    from solver.layers import compiled

    stack = system.build_stack(params, "both", "elastic")
    rng = np.random.default_rng(3)
    Omega = 10.0 ** rng.uniform(-12, 4, 40) * np.exp(2j * np.pi * rng.uniform(0, 1, 40))
    omega = stack.omega(np.concatenate([[0.0], Omega]))
    for layer in stack.layers:
        ref = media.state(layer.medium, omega, stack.length, stack.stress)
        fields = np.empty((9, omega.size), complex)
        constants = media.state_constants(layer.medium, stack.length, stack.stress)
        compiled().medium_state(omega, *constants, fields)
        for name, a, b in zip(ref._fields, ref, media.MediumState(*fields), strict=True):
            assert np.all(np.abs(np.broadcast_to(a, b.shape) - b) <= 4 * EPS * np.abs(a)), name


def test_the_equilibration_is_exact_and_scales_columns_then_rows_below_one():
    """Powers of two only (M times the scales gives M back exactly), the largest entry of every
    row in [1/2, 1), the unscaled columns kept, zero columns and rows left alone."""
    from solver.layers import compiled

    rng = np.random.default_rng(5)
    P, N = 6, 7
    M = rng.standard_normal((P, N, N)) + 1j * rng.standard_normal((P, N, N))
    M *= 10.0 ** rng.uniform(-40, 40, (P, N, N))
    M[0, :, 3] = 0.0
    M[1, 2, :] = 0.0
    unscaled = np.zeros(N, bool)
    unscaled[5] = True
    A = M.reshape(P, N * N).copy()
    cs, rs = np.empty((P, N)), np.empty((P, N))
    logs = compiled().equilibrate(A, N, unscaled, cs, rs)
    A = A.reshape(P, N, N)
    assert np.array_equal(A * cs[:, None, :] * rs[:, :, None], M)
    assert np.all(np.log2(cs) == np.round(np.log2(cs))) and np.all(np.log2(rs) == np.round(np.log2(rs)))
    assert np.all(cs[:, 5] == 1.0) and cs[0, 3] == 1.0 and rs[1, 2] == 1.0
    big = np.maximum(np.abs(A.real), np.abs(A.imag)).max(axis=2)
    assert np.all((big[big > 0] >= 0.5) & (big[big > 0] < 1.0))
    assert np.allclose(logs, np.log(cs).sum(axis=1) + np.log(rs).sum(axis=1), rtol=1e-14)
    # a NaN or infinite entry leaves its column and its row unscaled (the other columns as before)
    before = cs.copy()
    M[2, 4, 1] = complex(np.nan, 0.0)
    M[3, 0, 2] = complex(np.inf, 1.0)
    A = M.reshape(P, N * N).copy()
    compiled().equilibrate(A, N, unscaled, cs, rs)
    assert cs[2, 1] == rs[2, 4] == cs[3, 2] == rs[3, 0] == 1.0
    others = np.ones((P, N), bool)
    others[2, 1] = others[3, 2] = False
    assert np.array_equal(cs[others], before[others])


def test_series_plans_are_built_only_where_a_batch_is_summed_from_its_series():
    """A layer's series plan (new at every new radius: every step of a radius slider) is built
    when a batch first sums that layer from its series: never for the elastic vessel (transfer
    basis), and not for the outer fluid while its batches lie beyond the series."""
    stack = system.build_stack(PAPER, "both", "elastic")
    asm = system.Assembler(stack, 2)
    asm(np.array([0.5j, 1 + 1j]))
    assert asm.transfer == [False, False, False, True]
    assert [p is not None for p in asm._plans] == [True, True, False, False]
    asm(np.array([1e-3j]))
    assert [p is not None for p in asm._plans] == [True, True, True, False]


@pytest.mark.parametrize("points", [16, 32, 48, 64, 256, 2048])
def test_compiled_circle_statistics_equal_the_numpy_reference(points):
    """log D of polynomials with roots inside, on and outside circles: the same status and winding,
    the moments, tail and head to rounding of the largest Fourier coefficient (NumPy's FFT against
    the kernel's radix-2 or direct DFT), and a winding of 0 and -inf for a value not finite."""
    rng = np.random.default_rng(points)
    statuses = set()
    for trial in range(40):
        roots = rng.uniform(0.2, 3.0, 4) * np.exp(2j * np.pi * rng.uniform(0, 1, 4))
        radius = rng.uniform(0.5, 2.5)
        z = rootfind.circle_points(radius, points)
        logd = np.log(np.prod(z[:, None] - roots[None, :], axis=1) * rng.uniform(0.1, 10))
        if trial == 39:
            logd[3] = complex(-np.inf, 0.0)
        ref = rootfind.circle_statistics(logd, radius)
        moments = np.empty(13, complex)
        got = kernels.circle_statistics(logd, radius, 12, moments)
        assert got[0] == ref[0] and got[1] == ref[1]
        statuses.add(ref[0])
        if ref[0] == 1:
            scale = ref[4] + abs(np.log(radius)) + 1
            assert abs(got[2] - ref[2]) <= 1e-12
            assert abs(got[3] - ref[3]) <= 1e-13 * scale and abs(got[4] - ref[4]) <= 1e-13 * scale
            p = np.arange(13)
            assert np.all(np.abs(moments - ref[6]) <= 1e-13 * scale * p * radius**p + 1e-300)
            assert got[5] == ref[5]
        elif ref[0] == -1:
            assert got[5] == -np.inf and got[1] == 0
    assert statuses >= {1, -1}


def test_compiled_halley_update_equals_the_numpy_reference():
    """One polishing step from log D of a quadratic near (1e-12 .. 1e-1 relative) each root, some
    roots done, an exact zero, previous steps that make it stall or accept: the same roots to
    rounding, the same done flags and the same last steps to rounding."""
    rng = np.random.default_rng(7)
    for trial in range(2000):
        k = int(rng.integers(1, 5))
        z = (rng.standard_normal(k) + 1j * rng.standard_normal(k)) * 10.0 ** rng.uniform(-3, 3)
        last = np.where(rng.random(k) < 0.3, rng.uniform(0, 1e-6, k), np.inf)
        done = rng.random(k) < 0.2
        idx = np.flatnonzero(~done)
        if not idx.size:
            continue
        za = z[idx]
        size = np.abs(za)
        h = rootfind.newton_step(size)
        root = za * (1 + 10.0 ** rng.uniform(-12, -1, idx.size) * np.exp(1j * rng.uniform(0, 6, idx.size)))
        pts = rootfind.newton_points(za, h)
        L = np.log((pts - np.tile(root, 3)) * (pts - 3 * np.tile(root, 3) - 1)) + rng.uniform(-5, 5)
        if trial % 50 == 0:
            L[0] = complex(-np.inf, 0.0)
        ref = [z.copy(), last.copy(), done.copy()]
        got = [z.copy(), last.copy(), done.copy()]
        rootfind._halley_update(*ref, idx, L, size, h, 4e-15, 1e-10)
        kernels.halley_update(*got, idx, L, size, h, 4e-15, 1e-10, rootfind.HALLEY_DONE)
        assert np.array_equal(got[2], ref[2])
        assert np.all(np.abs(got[0] - ref[0]) <= 4 * EPS * np.abs(ref[0]))
        finite = np.isfinite(ref[1])
        assert np.array_equal(finite, np.isfinite(got[1]))
        assert np.all(np.abs(got[1][finite] - ref[1][finite]) <= 1e-12 * ref[1][finite] + 1e-300)


@pytest.mark.parametrize("n", [0, 1, 2, 5, 12, 40])
def test_compiled_series_monomial_plan_equals_the_numpy_reference(n):
    """The tables of the J and Y series (plain and with the leading term removed) of cores and
    annuli, thin and thick: the same numbers (the same operations in the same order as
    ``np.add.at``), to the last bit where NumPy's array power is the C library's ``pow``, within
    4 eps with NumPy 2.4.6 (2.1 eps measured), whose power differs from ``pow`` in the last bit of
    some r^p."""
    for which in ((("J", False),), (("J", False), ("Y", False)), (("J", True), ("Y", True))):
        for r in ((1.0, 1.1), (0.3, 0.3, 0.7), (1.1, 3.0), (2.0,)):
            r_c = layers.basis_centre(r[0], r[-1]) if len(r) > 1 else 1.0
            top, r_max, A = layers._series_plan.__wrapped__(n, which, r, r_c)
            ref = layers._series_plan_reference(n, which, r, r_c)
            assert (top, r_max) == ref[:2]
            assert np.all(np.abs(A - ref[2]) <= 4 * EPS * np.abs(ref[2]))


def test_fused_series_layer_inputs_equal_the_separate_kernels():
    """``series_layer_inputs`` gives the fields, y, w and max |y| of ``medium_state`` then
    ``series_inputs`` bit for bit, and the grid indices of ``_SeriesBlockPlan.layout``."""
    rng = np.random.default_rng(11)
    for case, vessel in (("both", "elastic"), ("outer", "rigid"), ("vacuum", "rigid")):
        stack = system.build_stack(PRESETS["water"], case, vessel)
        asm = system.Assembler(stack, 3)
        for scale in (0.0, 1e-6, 1.0, 30.0):
            omega = stack.omega(scale * np.exp(2j * np.pi * rng.uniform(0, 1, 9)))
            for i in range(len(stack.layers)):
                codes = asm.weight_codes[i]
                shapes = ((9, 9), (9, 2), (9, codes.shape[0]))
                ref = [np.empty(shape, complex) for shape in shapes]
                got = [np.empty(shape, complex) for shape in shapes]
                kernels.medium_state(omega, *asm.constants[i], ref[0])
                peak = kernels.series_inputs(ref[0], asm.r_max2[i], codes, ref[1], ref[2])
                y_p, y_s, ip, i_s = kernels.series_layer_inputs(
                    omega, *asm.constants[i], got[0], asm.r_max2[i], codes, got[1], got[2],
                    *layers.SERIES_LOG_GRID)
                assert all(np.array_equal(a, b) for a, b in zip(got, ref))
                assert (y_p, y_s) == tuple(peak)
                grid = layers._SeriesBlockPlan._grid_index
                assert (ip, i_s) == (grid(float(peak[0])), grid(float(peak[1])))
