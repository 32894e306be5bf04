"""Fluid force on a rigidly oscillating ring: added mass and damping versus frequency.

The outer fluid annulus [a2, a3] (or, for a stack, every layer outside its first solid body) is
driven by a rigid translation of the ring's outer surface,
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
from .stack import Layer, Stack


def _outside_the_ring(params: Parameters, outer: str) -> Stack:
    """The paper's ring and its outer fluid annulus [a2, a3], rigid or free at a3."""
    p = params
    return Stack((Layer.solid(p.a2, p.rho_s1, p.E1, p.poisson1, label="ring"),
                  Layer.fluid(p.a3, p.rho_f2, p.eta2, p.c2, label="outer fluid")), p.a1, outer)


def hydrodynamic_function(config: Parameters | Stack, omega, outer: str = "rigid") -> np.ndarray:
    """H(omega) = C_m - j C_v of the layers outside a body translating rigidly (n = 1).

    ``config``: :class:`Parameters` (the paper's ring in its outer fluid annulus, a rigid vessel or
    a traction-free surface at a3, ``outer``), or a :class:`Stack`: its first solid body (the
    first run of adjacent solid layers) moves rigidly, loaded by every layer outside it up to the
    stack's own outer boundary; m_f = rho pi R^2 with R the body's outer radius and rho the
    density of the layer next to it.  ``omega`` in rad/s (array, real or complex).
    """
    if isinstance(config, Parameters):
        if outer not in ("rigid", "free"):
            raise ValueError(f"outer must be 'rigid' or 'free' (got {outer!r})")
        config = _outside_the_ring(config, outer)
    solids = config.indices("solid")
    if not solids:
        raise ValueError("the stack has no solid layer to translate")
    body = solids[0]
    while body + 1 < len(config.layers) and not config.layers[body + 1].is_fluid:
        body += 1
    outside = list(range(body + 1, len(config.layers)))
    if not outside:
        raise ValueError("nothing lies outside the stack's first solid body")
    omega = np.atleast_1d(np.asarray(omega, dtype=complex))
    length = config.layers[body].outer_radius                # R, the body's outer radius
    rho = config.layers[outside[0]].rho
    stress = rho * float(np.max(np.abs(omega))) ** 2 * length**2 or 1.0
    blocks = []
    for i in outside:
        r_in, r_out = (r / length for r in config.radii(i))
        st = media.state(config.layers[i].material, omega, length, stress)
        blocks.append(layer_block(1, st, np.array([r_in, r_out]), r_in, r_out, regular=False)[0])
    # unknowns: 4 basis coefficients per layer outside; rows: (U, V) = (1, -1) at r = R (unit
    # displacement X = R), continuity of (U, V, S, T) at each interface, the outer condition
    m, P = len(blocks), omega.shape[0]
    A = np.zeros((P, 4 * m, 4 * m), complex)
    A[:, 0:2, 0:4] = blocks[0][:, 0, 0:2, :]
    for k in range(m - 1):
        A[:, 2 + 4 * k:6 + 4 * k, 4 * k:4 * k + 4] = blocks[k][:, 1, :, :]
        A[:, 2 + 4 * k:6 + 4 * k, 4 * k + 4:4 * k + 8] = -blocks[k + 1][:, 0, :, :]
    rows = slice(0, 2) if config.outer_boundary == "rigid" else slice(2, 4)
    A[:, -2:, -4:] = blocks[-1][:, 1, rows, :]
    scale = np.abs(A).max(axis=1, keepdims=True)
    rhs = np.zeros((P, 4 * m), complex)
    rhs[:, 0], rhs[:, 1] = 1.0, -1.0
    coef = np.linalg.solve(A / scale, rhs[..., None])[..., 0] / scale[:, 0, :]
    traction = np.einsum("pqc,pc->pq", blocks[0][:, 0, 2:4, :], coef[:, :4])   # (S, T) at r = R
    # F_x = integral (S cos^2 - T sin^2) R dtheta = pi R (S - T), displacement X = R
    force = math.pi * length * (traction[:, 0] - traction[:, 1]) * stress
    m_f = rho * math.pi * length**2
    return force / (m_f * omega**2 * length)


def stokes_stuart(sk) -> np.ndarray:
    """H = 1 + 4 K1(lam)/(lam K0(lam)), lam = sqrt(j Sk): rigid cylinder in unbounded fluid."""
    from scipy.special import kv

    lam = np.sqrt(1j * np.asarray(sk, dtype=complex))
    return 1 + 4 * kv(1, lam) / (lam * kv(0, lam))
