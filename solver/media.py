"""One medium's complex Lamé constants and wavenumbers at angular frequency omega.

Every layer is written in displacement u (for a fluid, velocity v = j*omega*u, time factor
exp(j*omega*t)) as a (visco)elastic medium, sigma = lam (div u) I + mu (grad u + grad u^T):

* solid, plane strain:  lam = E nu / ((1+nu)(1-2nu)),  mu = E / (2(1+nu));
* viscous compressible fluid (the paper's Eq. 1 with Stokes' hypothesis and Eq. 5,
  p = -rho c^2 div u):  lam = rho c^2 - (2/3) j omega eta,  mu = j omega eta.

Momentum  -rho omega^2 u = div sigma  splits into Helmholtz equations for the potentials with
the compressional and shear wavenumbers (paper Eqs. 6-7 and 14)

    kp^2 = rho omega^2 / (lam + 2 mu),     ks^2 = rho omega^2 / mu,

which for a fluid are kp^2 = omega^2 / (c^2 + (4/3) j omega nu) and ks^2 = -j omega / nu (the
paper's beta_i and alpha/sqrt(nu_i)).  The incompressible limit c = inf is exact (kp = 0,
lam kp^2 = rho omega^2): nothing here divides by c.

All returned quantities are nondimensional: lengths by ``length`` (m), stresses by ``stress``
(Pa).  ``omega`` may be a numpy array (rad/s, complex).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class Solid:
    """Linear elastic solid in plane strain: density rho (kg/m^3), Young's modulus E (Pa), Poisson nu."""

    rho: float
    E: float
    poisson: float

    @property
    def lame(self) -> tuple[float, float]:
        nu = self.poisson
        return self.E * nu / ((1 + nu) * (1 - 2 * nu)), self.E / (2 * (1 + nu))


@dataclass(frozen=True)
class Fluid:
    """Newtonian viscous compressible fluid: density rho (kg/m^3), viscosity eta (Pa s),
    speed of sound c (m/s, inf: incompressible)."""

    rho: float
    eta: float
    c: float


Medium = Solid | Fluid


class MediumState(NamedTuple):
    """A medium at a set of frequencies, nondimensional (arrays broadcast with omega); a named
    tuple, cheaper to build than a frozen dataclass (one per layer in every assembly).

    Attributes: ``kp2``, ``ks2``: squared wavenumbers times length^2; ``mu``: shear modulus
    / stress; ``lam_kp2``: lam kp^2 length^2 / stress (= rho omega^2 lam/(lam+2mu), finite for
    c = inf); ``q``: kp^2/ks^2 = mu/(lam+2mu); ``lam_q``: lam q / stress; ``inv_M``:
    stress/(lam+2mu); ``lam_over_M``: lam/(lam+2mu); ``rho_om2``: rho omega^2 length^2/stress.
    """

    kp2: np.ndarray
    ks2: np.ndarray
    mu: np.ndarray
    lam_kp2: np.ndarray
    q: np.ndarray
    lam_q: np.ndarray
    inv_M: np.ndarray
    lam_over_M: np.ndarray
    rho_om2: np.ndarray


def state(medium: Medium, omega: np.ndarray, length: float, stress: float) -> MediumState:
    """Nondimensional Lamé constants and wavenumbers of ``medium`` at ``omega`` (rad/s)."""
    omega = np.asarray(omega, dtype=complex)
    rho_om2 = medium.rho * omega**2 * length**2 / stress
    if isinstance(medium, Solid):
        lam, mu = medium.lame
        M = lam + 2 * mu
        mu_arr = np.full_like(omega, mu / stress)
        inv_M = np.full_like(omega, stress / M)
        lam_over_M = np.full_like(omega, lam / M)
    else:
        mu = 1j * omega * medium.eta
        mu_arr = mu / stress
        if math.isinf(medium.c):
            inv_M = np.zeros_like(omega)
            lam_over_M = np.ones_like(omega)
        else:
            rc2 = medium.rho * medium.c**2
            M = rc2 + (4.0 / 3.0) * mu
            inv_M = stress / M
            lam_over_M = (rc2 - (2.0 / 3.0) * mu) / M
    kp2 = rho_om2 * inv_M
    q = mu_arr * inv_M
    if isinstance(medium, Fluid):
        ks2 = -1j * omega * medium.rho / medium.eta * length**2   # exact, no 0/0 at omega = 0
    else:
        ks2 = rho_om2 / mu_arr
    return MediumState(kp2=kp2, ks2=ks2, mu=mu_arr, lam_kp2=rho_om2 * lam_over_M, q=q,
                       lam_q=mu_arr * lam_over_M, inv_M=inv_M, lam_over_M=lam_over_M,
                       rho_om2=rho_om2)


def sub_state(st: MediumState, index) -> MediumState:
    """``st`` at the frequencies ``index`` (a mask or indices) only."""
    return MediumState(*(field[index] for field in st))


def state_constants(medium: Medium, length: float, stress: float) -> tuple:
    """The frequency-independent constants of :func:`state`, for its compiled loop
    :func:`solver.kernels.medium_state` (the arguments after ``omega``): solid?, rho length^2 /
    stress, then for a solid mu / stress, stress / (lam + 2 mu), lam / (lam + 2 mu), for a fluid
    eta / stress, rho c^2 / stress, compressible?, rho length^2 / eta."""
    rho_c = medium.rho * length**2 / stress
    if isinstance(medium, Solid):
        lam, mu = medium.lame
        M = lam + 2 * mu
        return True, rho_c, mu / stress, stress / M, lam / M, 0.0, 0.0, False, 0.0
    compressible = not math.isinf(medium.c)
    rc2 = medium.rho * medium.c**2 / stress if compressible else 0.0
    return (False, rho_c, 0.0, 0.0, 0.0, medium.eta / stress, rc2, compressible,
            medium.rho / medium.eta * length**2)
