"""Classical limits from the literature, reached by the model (values not from our own code)."""

import math

import numpy as np
import pytest
from scipy.special import jn_zeros

from solver.force import hydrodynamic_function, stokes_stuart
from solver.modes import find_modes
from solver.params import PAPER

INCOMPRESSIBLE = float("inf")


@pytest.mark.parametrize(("sk", "cm", "cv"), [(1.0, 3.96801, 4.56657), (100.0, 1.28315, 0.30249)])
def test_stokes_stuart_rigid_cylinder(sk, cm, cv):
    """n = 1 force on a rigid cylinder in unbounded fluid (Stokes 1851; Stuart 1963):
    H = 1 + 4 K1(lam)/(lam K0(lam)), lam = sqrt(j Sk); tabulated C_m, C_v (Sader 1998)."""
    p = PAPER.replace(a3=PAPER.a2 * 1e6, a4=PAPER.a2 * 1.1e6, c2=INCOMPRESSIBLE)
    omega = sk * p.nu2 / p.a2**2
    H = hydrodynamic_function(p, omega)[0]
    assert H.real == pytest.approx(cm, abs=2e-5)
    assert -H.imag == pytest.approx(cv, abs=2e-5)
    assert H == pytest.approx(stokes_stuart(sk), rel=1e-7)


def test_confined_inviscid_added_mass():
    """Thin boundary layer in a rigid confinement: C_m -> (g^2 + 1)/(g^2 - 1), g = a3/a2."""
    p = PAPER.replace(c2=INCOMPRESSIBLE)
    g = p.a3 / p.a2
    H = hydrodynamic_function(p, np.array([1e8, 1e10]) * p.nu2 / p.a2**2)
    limit = (g**2 + 1) / (g**2 - 1)
    assert abs(H[1].real - limit) < 0.15 * abs(H[0].real - limit)   # converging as Sk^-1/2
    assert H[1].real == pytest.approx(limit, rel=2e-4)


def test_squeeze_film_damping():
    """Narrow gap h at low Sk: C_v Sk -> 12 (R/h)^3 (lubrication), correction O(h/R)."""
    errors = []
    for ratio in (0.02, 0.005):
        p = PAPER.replace(a3=PAPER.a2 * (1 + ratio), a4=PAPER.a2 * (1 + ratio) * 1.1, c2=INCOMPRESSIBLE)
        sk = 1e-3
        H = hydrodynamic_function(p, sk * p.nu2 / p.a2**2)[0]
        errors.append(abs(-H.imag * sk / (12 / ratio**3) - 1))
    assert errors[1] < 0.3 * errors[0] and errors[1] < 0.02


@pytest.mark.parametrize("n", [2, 3])
def test_rigid_disk_stokes_eigenmodes(n):
    """A rigid ring turns the inner-fluid roots into the Stokes eigenmodes of a disk with no slip:
    J_{n+1}(k a1) = 0, omega = j nu k^2, i.e. Omega = j (k a1)^2 ((k a1)^2 = 40.706 for n = 2)."""
    p = PAPER.replace(E1=1e16, c1=INCOMPRESSIBLE, c2=INCOMPRESSIBLE)
    target = jn_zeros(n + 1, 1)[0] ** 2
    ms = find_modes(p, "both", "rigid", n, 12, high_precision=False)
    assert ms.certified
    best = min(ms.modes, key=lambda m: abs(m.Omega - 1j * target))
    assert best.kind == "overdamped"
    assert best.Omega.imag == pytest.approx(target, rel=1e-6)


def _thin_ring_omega(p, n):
    """Inextensional ring (Hoppe 1871; Love): omega^2 = E' I n^2 (n^2-1)^2 / (rho A R^4 (n^2+1)),
    plane strain E' = E/(1 - nu^2), I/A = h^2/12, R the mean radius."""
    h = p.a2 - p.a1
    R = 0.5 * (p.a1 + p.a2)
    Ep = p.E1 / (1 - p.poisson1**2)
    return math.sqrt(Ep * h**2 / 12 * n**2 * (n**2 - 1) ** 2 / (p.rho_s1 * R**4 * (n**2 + 1)))


@pytest.mark.parametrize("n", [2, 3, 4])
def test_free_thin_ring_in_vacuum(n):
    """Exact plane-strain ring -> thin-ring flexural frequencies as h/R -> 0 (error O((h/R)^2))."""
    errs = []
    for hr in (0.02, 0.01):
        p = PAPER.replace(a2=PAPER.a1 * (1 + hr))
        w = find_modes(p, "vacuum", "rigid", n, 1).modes[0].omega.real
        errs.append(abs(w / _thin_ring_omega(p, n) - 1))
    assert errs[1] < 1e-3
    assert errs[1] < 0.4 * errs[0]


def test_thin_ring_breathing_mode():
    """n = 0 extensional mode of a thin ring: omega^2 = E'/(rho R^2)."""
    p = PAPER.replace(a2=PAPER.a1 * 1.01)
    R = 0.5 * (p.a1 + p.a2)
    w = find_modes(p, "vacuum", "rigid", 0, 1).modes[0].omega.real
    assert w == pytest.approx(math.sqrt(p.E1 / (1 - p.poisson1**2) / p.rho_s1) / R, rel=2e-4)
