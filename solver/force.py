"""Fluid force on a rigidly oscillating ring: added mass and damping versus frequency.

The outer fluid annulus [a2, a3] is driven by a rigid translation of the ring's outer surface,
x(t) = X exp(j omega t) e_x (the n = 1 motion u_r = X cos(theta), u_theta = -X sin(theta)), with
no slip at a rigid vessel r = a3 (or a traction-free surface there, ``outer='free'``).  The force
per unit length on the ring is written with the hydrodynamic function H (Stokes 1851, Stuart
1963, Sader 1998):

    F = m_f omega^2 H X,    m_f = rho_f2 pi a2^2,    H = C_m - j C_v,

so C_m is the added-mass coefficient (1 for inviscid unbounded fluid) and C_v >= 0 the damping
coefficient (F = m_f C_m omega^2 X - j omega (m_f C_v omega) X).  For an unbounded fluid
H = 1 + 4 K_1(lam) / (lam K_0(lam)), lam = sqrt(j Sk), Sk = omega a2^2 / nu2.
"""

from __future__ import annotations

import math

import numpy as np

from . import media
from .layers import layer_block
from .params import Parameters


def hydrodynamic_function(params: Parameters, omega, outer: str = "rigid") -> np.ndarray:
    """H(omega) = C_m - j C_v of the outer fluid on the ring translating rigidly (n = 1).

    ``omega`` in rad/s (array, real or complex); geometry a2 (ring), a3 (vessel) and the outer
    fluid rho_f2, eta2, c2 of ``params``.
    """
    if outer not in ("rigid", "free"):
        raise ValueError(f"outer must be 'rigid' or 'free' (got {outer!r})")
    omega = np.atleast_1d(np.asarray(omega, dtype=complex))
    length = params.a2
    fluid = media.Fluid(params.rho_f2, params.eta2, params.c2)
    stress = params.rho_f2 * float(np.max(np.abs(omega))) ** 2 * length**2 or 1.0
    st = media.state(fluid, omega, length, stress)
    r_out = params.a3 / length
    vals, _ = layer_block(1, st, np.array([1.0, r_out]), 1.0, r_out, regular=False)
    # rows: (U, V) = (1, -1) at r = 1 (unit displacement X = a2), zero (or traction) at r_out
    P = omega.shape[0]
    A = np.zeros((P, 4, 4), complex)
    A[:, 0:2, :] = vals[:, 0, 0:2, :]
    A[:, 2:4, :] = vals[:, 1, 0:2, :] if outer == "rigid" else vals[:, 1, 2:4, :]
    scale = np.abs(A).max(axis=1, keepdims=True)
    A = A / scale
    rhs = np.zeros((P, 4), complex)
    rhs[:, 0], rhs[:, 1] = 1.0, -1.0
    coef = np.linalg.solve(A, rhs[..., None])[..., 0] / scale[:, 0, :]
    traction = np.einsum("pqc,pc->pq", vals[:, 0, 2:4, :], coef)   # (S, T) at r = a2
    # F_x = integral (S cos^2 - T sin^2) a2 dtheta = pi a2 (S - T), displacement X = a2
    force = math.pi * length * (traction[:, 0] - traction[:, 1]) * stress
    X = length
    m_f = params.rho_f2 * math.pi * params.a2**2
    return force / (m_f * omega**2 * X)


def stokes_stuart(sk) -> np.ndarray:
    """H = 1 + 4 K1(lam)/(lam K0(lam)), lam = sqrt(j Sk): rigid cylinder in unbounded fluid."""
    from scipy.special import kv

    lam = np.sqrt(1j * np.asarray(sk, dtype=complex))
    return 1 + 4 * kv(1, lam) / (lam * kv(0, lam))
