"""Wheel-rail contact: Hertz contact patch and Polach creep force.

Hertz (normal problem, exact elliptic-integral solution, Johnson 1985 eq. 3.69):

.. math::

    A = \\tfrac12 (1/R_{w,x} + 1/R_{r,x}), \\quad B = \\tfrac12 (1/R_{w,y} + 1/R_{r,y}),
    \\quad 1/E^* = (1-\\nu_1^2)/E_1 + (1-\\nu_2^2)/E_2

    \\frac{B}{A} = \\frac{E(e)/(1-e^2) - K(e)}{K(e) - E(e)}, \\quad
    a^3 = \\frac{3 N (K(e) - E(e))}{2\\pi A E^* e^2}, \\quad b = a\\sqrt{1 - e^2}

where the semi-axis a lies along the direction of the *smaller* relative curvature.  Here
the longitudinal curvature is the wheel's (rail straight), the lateral one the rail
crown's (conical tread), so for the usual geometry ``B > A``: ``a`` is longitudinal.

Polach (2005), longitudinal creep only, per wheel:

.. math::

    s = w / V, \\quad \\mu = \\mu_0 \\big((1-A_p) e^{-B_p |w|} + A_p\\big),
    \\quad \\varepsilon = \\frac{G \\pi a b c_{11}}{4 Q \\mu} s

    F = \\frac{2 Q \\mu}{\\pi}\\Big(\\frac{k_A \\varepsilon}{1 + (k_A \\varepsilon)^2}
        + \\arctan(k_S \\varepsilon)\\Big)

with w the slip velocity [m/s], V the vehicle speed (floored smoothly at ``V_min``),
Q the wheel load [N], a, b the contact semi-axes [m], G the shear modulus [Pa].
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from symtrain.components.base import Param, positive

# catalogue data (data/catalogue/adhesion.yaml): one Polach set per condition, and the contact
ADHESION_PARAMS = (
    Param("kA", "ratio", "Polach k_A: reduction of the initial creep slope"),
    Param("kS", "ratio", "Polach k_S: reduction beyond the adhesion limit"),
    Param("mu0", "ratio", "maximum friction coefficient mu_0"),
    Param("A", "ratio", "Polach A: ratio of the friction at infinite slip to mu_0"),
    Param("B", "slowness", "Polach B: exponential decrease of friction with slip velocity"),
)
CONTACT_PARAMS = (
    positive("youngs_modulus", "pressure", "E of wheel and rail"),
    Param("poisson_ratio", "ratio", "nu of wheel and rail", maximum=0.5),
    positive("shear_modulus", "pressure", "G of wheel and rail"),
    positive("rail_crown_radius", "length", "lateral radius of the rail head"),
    positive("creep_speed_floor", "speed", "smooth floor of the speed in the creepage"),
)


@dataclass(frozen=True)
class Contact:
    """Hertz contact patch: semi-axes a (longitudinal), b [m] and peak pressure p0 [Pa]."""

    a: float
    b: float
    p0: float


def hertz(N: float, wheel_radius: float, rail_crown_radius: float, E: float = 210e9,
          nu: float = 0.3, wheel_profile_radius: float = math.inf) -> Contact:
    """Hertz contact of a wheel on a rail (identical elastic materials).

    Parameters
    ----------
    N : float
        Normal load on the wheel [N].
    wheel_radius : float
        Rolling radius [m] (longitudinal curvature of the wheel).
    rail_crown_radius : float
        Rail head crown radius [m] (lateral curvature of the rail).
    E, nu : float
        Young's modulus [Pa] and Poisson ratio of both bodies.
    wheel_profile_radius : float
        Lateral radius of the wheel tread [m]; ``inf`` for a conical tread.
    """
    A = 0.5 * (1.0 / wheel_radius)
    B = 0.5 * (1.0 / rail_crown_radius + (0.0 if math.isinf(wheel_profile_radius)
                                           else 1.0 / wheel_profile_radius))
    E_star = E / (2.0 * (1.0 - nu * nu))
    swap = A > B
    if swap:
        A, B = B, A
    ratio = B / A
    if abs(ratio - 1.0) < 1e-12:
        a = (3.0 * N * (1.0 / (A + B)) / (4.0 * E_star)) ** (1.0 / 3.0)
        # R_eff = 1/(A+B) ... circular: a = (3 N R / 4 E*)^(1/3) with 1/R = 2A = A + B
        b = a
    else:
        from scipy.optimize import brentq           # at use: scipy.optimize takes 0.6 s to import
        from scipy.special import ellipe, ellipk

        def g(e):
            m = e * e
            K, Ee = ellipk(m), ellipe(m)
            return (Ee / (1 - m) - K) / (K - Ee) - ratio
        e = brentq(g, 1e-3, 1 - 1e-14)
        m = e * e
        K, Ee = ellipk(m), ellipe(m)
        a = (3.0 * N * (K - Ee) / (2.0 * math.pi * A * E_star * m)) ** (1.0 / 3.0)
        b = a * math.sqrt(1 - m)
    if swap:
        a, b = b, a
    return Contact(a=a, b=b, p0=3.0 * N / (2.0 * math.pi * a * b))


def kalker_c11(a_over_b: float) -> float:
    """Kalker coefficient c11 (nu = 0.25) by linear interpolation of Kalker's table.

    Table rows as reproduced in physics.md section 3.2 ([L], verify against Kalker).
    """
    ab = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
    c_ab = [3.31, 3.37, 3.44, 3.53, 3.62, 3.72, 3.81, 3.91, 4.01, 4.12]
    ba = [1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1]
    c_ba = [4.12, 4.22, 4.36, 4.54, 4.78, 5.10, 5.57, 6.34, 7.78, 11.7]
    import numpy as np
    if a_over_b <= 1.0:
        return float(np.interp(a_over_b, ab, c_ab))
    return float(np.interp(1.0 / a_over_b, ba[::-1], c_ba[::-1]))


def polach_force(law, w, V, Q, a, b, c11, G, mu0, A_p, B_p, kA, kS, V_min):
    """Longitudinal Polach creep force of one wheel [N] (symbolic or numeric)."""
    V_eff = ca.sqrt(V * V + V_min * V_min)
    s = w / V_eff
    mu = mu0 * ((1 - A_p) * ca.exp(-B_p * law.absv(w, 1e-6)) + A_p)
    eps = G * math.pi * a * b * c11 / (4 * Q * mu) * s
    return 2 * Q * mu / math.pi * (kA * eps / (1 + (kA * eps) ** 2) + ca.atan(kS * eps))
