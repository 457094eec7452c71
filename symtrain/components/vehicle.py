"""One vehicle body: longitudinal equation, resistances, track, tread brake.

Every vehicle (wagon or locomotive) uses this component; a locomotive adds the
wheel-rail creep force of its wheelsets as the external force ``F_ext``.

.. math::

    m_{eq} \\dot v = F_{c,front} - F_{c,rear} + F_{ext} - R_{run}(v) - m g\\, i(x)
                     - m g\\, w_c(x) \\operatorname{sgn}(v) - F_B(v, p_{bc})

with, in SI units:

* running resistance (Davis) :math:`R_{run} = (A + R_{start}(1 - |v|/v_m)^+)\\tanh(v/v_s) + B v + C v|v|` [N];
* gradient :math:`i(x)` [-] averaged over the vehicle length (sections of constant
  gradient, so the average is exact: each section step contributes the fraction of the
  vehicle that lies beyond it);
* curve resistance :math:`w_c(x)` [-] (N/kN / 1000), per section, averaged the same way
  (the law, Röckl or 800/R, is applied when the track table is built);
* tread brake :math:`F_B = \\mu(K_b, V) K\\tanh(v/v_s)`, block force
  :math:`K = \\eta i_{rig} (p_{bc} A_{cyl} - F_{ret})^+` [N], K_b = K / n_blocks, and the
  block friction law blended by the runtime weight ``w_ci`` between cast iron
  (Karwatzki, K_b in kN, V in km/h) and composite (K blocks, K_b in tonne-force):

  .. math::

      \\mu_{ci} = 0.6 \\frac{1.6 K_b + 100}{8 K_b + 100}\\frac{V + 100}{5V + 100},\\quad
      \\mu_{k} = 0.44 \\frac{K_b' + 20}{4K_b' + 20}\\frac{V + 150}{2V + 150}

* brake-cylinder pressure (empirical, :mod:`symtrain.components.brake`): first-order
  filling towards the distributor target with fill/release time constants.

The ``tanh(v/v_s)`` regularisation of Coulomb-type terms (A, brake, curve) stands for
stiction at standstill; ``v_s`` is chosen so that the fixed step stays stable
(``mu K h / (m v_s)`` well below the stability bound of the scheme).
"""
from __future__ import annotations

import casadi as ca

from ._law import Law
from .base import Component
from .brake import brake_target

G = 9.80665  # standard gravity [m/s^2]


class Vehicle(Component):
    KIND = "vehicle"
    STATES = ("x", "v", "p_bc")
    RUNTIME = (
        "m",          # mass [kg] (tare + payload)
        "m_eq",       # m (1 + lambda) for the body [kg]
        "L",          # length over buffers [m]
        "A_run",      # Davis A [N]
        "B_run",      # Davis B [N s/m]
        "C_run",      # Davis C [N s^2/m^2]
        "R_start",    # extra starting resistance at v = 0 [N]
        "v_start",    # speed where starting resistance vanishes [m/s]
        "A_cyl",      # brake-cylinder area [m^2]
        "F_ret",      # return-spring force [N]
        "rig",        # rigging ratio x efficiency [-]
        "n_blocks",   # brake blocks [-]
        "w_ci",       # 1 = cast-iron law, 0 = composite law
        "p_max",      # max brake-cylinder pressure (load device) [Pa]
        "K_d",        # distributor gain dp_bc/dp_bp [-]
        "tau_fill",   # BC filling time constant [s]
        "tau_rel",    # BC release time constant [s]
        "t_signal",   # brake signal arrival delay [s]
        "tau_bp",     # local brake-pipe time constant [s]
        "has_brake",  # 1 if the vehicle brakes pneumatically
    )

    @classmethod
    def function(cls, law: Law, track_cap: int, brake_cap: int) -> ca.Function:
        """Per-vehicle Function.

        Inputs: ``x, v, p_bc`` (states), ``F_front, F_rear, F_ext`` [N], ``p`` (runtime),
        ``t`` [s], ``v_s`` [m/s], ``track`` (gradient/curve section table, shared),
        ``brake`` (brake-pipe command table, shared).

        Outputs: ``F_rest`` (net force except F_ext) [N], ``a`` [m/s^2], ``p_bc_dot`` [Pa/s],
        ``F_B`` [N].
        """
        x, v, pbc = ca.SX.sym("x"), ca.SX.sym("v"), ca.SX.sym("p_bc")
        Ff, Fr, Fx = ca.SX.sym("F_front"), ca.SX.sym("F_rear"), ca.SX.sym("F_ext")
        p = ca.SX.sym("p", len(cls.RUNTIME))
        t, v_s = ca.SX.sym("t"), ca.SX.sym("v_s")
        track = ca.SX.sym("track", 4 * track_cap)
        brake = ca.SX.sym("brake", 2 * brake_cap)
        q = dict(zip(cls.RUNTIME, ca.vertsplit(p)))

        grade, curve = track_averages(law, x, q["L"], track, track_cap)
        sv = ca.tanh(v / v_s)
        start = q["R_start"] * law.ramp(1 - law.absv(v) / q["v_start"])
        R_run = (q["A_run"] + start) * sv + q["B_run"] * v + q["C_run"] * v * law.absv(v)
        F_grade = q["m"] * G * grade
        F_curve = q["m"] * G * curve * sv
        F_B = brake_force(law, pbc, v, q) * sv
        F_rest = Ff - Fr - R_run - F_grade - F_curve - F_B
        a = (F_rest + Fx) / q["m_eq"]

        target = q["has_brake"] * brake_target(law, t, q, brake, brake_cap)
        up = law.step(target - pbc, 1e2)  # 1 mbar switch between filling and release
        pbc_dot = (target - pbc) * (up / q["tau_fill"] + (1 - up) / q["tau_rel"])
        return ca.Function("vehicle", [x, v, pbc, Ff, Fr, Fx, p, t, v_s, track, brake],
                           [F_rest, a, pbc_dot, F_B],
                           ["x", "v", "p_bc", "F_front", "F_rear", "F_ext", "p", "t", "v_s",
                            "track", "brake"], ["F_rest", "a", "p_bc_dot", "F_B"])


def brake_force(law: Law, pbc, v, q):
    """Magnitude of the tread-brake retarding force [N] (see module docstring)."""
    K = q["rig"] * law.ramp(pbc * q["A_cyl"] - q["F_ret"])
    Kb_kN = K / q["n_blocks"] / 1e3
    V = law.absv(v) * 3.6
    mu_ci = 0.6 * (1.6 * Kb_kN + 100) / (8 * Kb_kN + 100) * (V + 100) / (5 * V + 100)
    Kb_tf = K / q["n_blocks"] / (G * 1e3)
    mu_k = 0.44 * (Kb_tf + 20) / (4 * Kb_tf + 20) * (V + 150) / (2 * V + 150)
    mu = q["w_ci"] * mu_ci + (1 - q["w_ci"]) * mu_k
    return mu * K


def track_averages(law: Law, x, L, track, cap):
    """Gradient and curve resistance averaged over the vehicle [-].

    ``track`` holds ``cap`` section starts ``s_k`` [m] with the *change* of gradient
    ``di_k`` [-] at that point, then ``cap`` starts with the change of specific curve
    resistance ``dw_k`` [-].  Unused entries have a zero change.  A vehicle with centre x
    and length L covers ``[x - L/2, x + L/2]``; the fraction beyond ``s_k`` is
    ``clip((x + L/2 - s_k)/L, 0, 1)``, so the average of a piecewise-constant profile is
    exact.
    """
    s_i, d_i = track[0:cap], track[cap:2 * cap]
    s_c, d_c = track[2 * cap:3 * cap], track[3 * cap:4 * cap]
    front = x + L / 2
    grade = ca.dot(d_i, law.clip01((front - s_i) / L))
    curve = ca.dot(d_c, law.clip01((front - s_c) / L))
    return grade, curve
