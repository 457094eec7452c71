"""Locomotive: traction and electric-brake curves, four wheelsets with Polach creep,
the virtual driver (PID) and the semi-implicit slip update.

Wheelset j (slip velocity :math:`w_j = r\\omega_j - v` as state, see below):

.. math::

    J_{eq}\\dot\\omega_j = r (F_{dem}/n_{ax} - F_{x,j}), \\qquad
    F_{x,j} = 2 F_{Polach}(w_j, v, Q), \\qquad
    m_{eq}\\dot v = \\sum_j F_{x,j} + F_{rest}

so :math:`\\dot w_j = (r^2/J_{eq})(F_{dem}/n_{ax} - F_{x,j}) - \\dot v`.  ``J_eq`` is the
wheelset plus gear-reflected motor inertia (:math:`J_{ws} + i_g^2 J_{rotor}`), ``F_dem``
the tractive (or, negative, electric braking) effort demanded at the wheel rims:

.. math::

    F_{dem} = u^+ \\min(F_{max}, P/|v|) - u^- \\min(F_{ED}, P_{ED}/|v|)\\,
              \\mathrm{clip}\\big((|v| - v_1)/(v_2 - v_1), 0, 1\\big)

or, where the locomotive type gives measured curves (``traction_curve``, ``ed_brake_curve``:
``[speed, force]`` pairs, at most 16, linear between them, held beyond the last),
:math:`F_{dem} = u^+ T(|v|) - u^- E(|v|)` with the tables in place of the idealised laws
(the ED table includes its fade).  Axle-load redistribution by the pitch of the body
under traction or braking is not modelled: the four wheelsets share the static load
(``Q``), since a longitudinal model has no pitch degree of freedom; its effect on the
adhesion limit (a few per cent per axle) is within the spread of the Polach data.

**Stiffness.**  The creep law's slope :math:`\\partial F_x/\\partial w \\sim G a b c_{11}/V`
makes the slip mode very fast at low speed (rate ~1e4 1/s below 1 m/s for the E.402B),
far beyond any explicit step that suits the coupler dynamics.  The slip states are
therefore advanced by a **linearly implicit Euler step** per locomotive, holding the
other forces on the body (``F_rest``) and the speed frozen, with the exact 4x4 Jacobian
including the body coupling (:math:`-\\sum_k \\partial F_{x,k}/\\partial w / m_{eq}`).
This is L-stable for the slip mode.  The rest of the train (positions, speeds, couplers,
brakes) is then advanced by the explicit scheme with the slips frozen (Lie splitting;
see :mod:`symtrain.model`).  Step-convergence of the maximum coupler forces is tested.
"""
from __future__ import annotations

import casadi as ca

from symtrain.components._law import Law
from symtrain.components.adhesion import hertz, kalker_c11, polach_force
from symtrain.components.base import CURVE_POINTS, Component, Param, State, positive, vector
from symtrain.components.vehicle import COMMON_PARAMS, G
from symtrain.core.layout import Column, Table

N_AXLES = 4
# Largest step [s] at which the creep/body splitting is stable: a locomotive + 2 wagons
# case blows up at 20 ms and runs at 15 ms (measured).  The input check warns above it;
# the optimal-control transcription refuses steps above it.
MAX_STABLE_STEP = 15e-3

LOCOMOTIVE_PARAMS = COMMON_PARAMS + (
    positive("mass", "mass", "service mass"),
    Param("gear_ratio", "ratio", "motor-to-axle gear ratio i_g"),
    positive("wheelset_inertia", "inertia", "J_ws of one wheelset"),
    Param("rotor_inertia", "inertia", "J_rotor of one traction motor"),
    Param("rotating_mass_factor", "ratio", "lambda of the body (m_eq = m (1 + lambda))"),
    positive("max_tractive_effort", "force", "F_max: starting tractive effort at the rims"),
    positive("traction_power", "power", "P: traction power at the rims"),
    Param("ed_brake_effort", "force", "F_ED: max electric brake effort"),
    Param("ed_brake_power", "power", "P_ED: electric brake power"),
    Param("ed_fade_low", "speed", "v_1: electric brake zero below"),
    Param("ed_fade_high", "speed", "v_2: electric brake full above"),
    Param("traction_curve", "curve:speed:force", "measured tractive effort at the rims per speed "
          "(replaces min(F_max, P/v); held beyond its last speed)", optional=True),
    Param("ed_brake_curve", "curve:speed:force", "measured electric-brake effort per speed, fade "
          "included (replaces min(F_ED, P_ED/v) x fade)", optional=True),
)


class Locomotive(Component):
    KIND = "locomotive"
    PARAMS = LOCOMOTIVE_PARAMS
    STATES = tuple(State(f"slip{j + 1}", "m/s", 0.1, f"slip velocity of wheelset {j + 1}")
                   for j in range(N_AXLES))
    RUNTIME = (
        "r",        # wheel radius [m]
        "J_eq",     # wheelset + reflected motor inertia per axle [kg m^2]
        "m_eq",     # body equivalent mass (without the axles' rotation) [kg]
        "Q",        # static wheel load [N]
        "F_max",    # max tractive effort [N]
        "P_max",    # traction power at the rim [W]
        "F_ed",     # max electric brake effort [N]
        "P_ed",     # electric brake power [W]
        "v_ed1",    # ED brake fade: zero below [m/s]
        "v_ed2",    # ED brake fade: full above [m/s]
        "a", "b",   # Hertz semi-axes [m]
        "c11",      # Kalker coefficient [-]
        "G",        # shear modulus [Pa]
        "mu0", "A_p", "B_p", "kA", "kS",   # Polach parameters
        "V_min",    # creepage speed floor [m/s]
        "remote",   # 1 = takes the radio-delayed command, 0 = the lead's current one
        "w_tr", "w_ed",    # 1 = the traction / ED brake effort comes from its table
    ) + tuple(f"tr_{c}{k}" for c in "vF" for k in range(CURVE_POINTS)) \
      + tuple(f"ed_{c}{k}" for c in "vF" for k in range(CURVE_POINTS))

    @classmethod
    def pack(cls, params, adhesion: dict, contact: dict, remote: bool):
        """Runtime vector of one locomotive: type ``params``, the adhesion set (Polach) and
        the contact data; the Hertz patch is solved here from the static wheel load."""
        p, con = params, contact
        r = p["wheel_diameter"] / 2
        Q = p["mass"] * G / (2 * p["axles"])
        c = hertz(Q, r, con["rail_crown_radius"], con["youngs_modulus"], con["poisson_ratio"])
        d = dict(r=r, J_eq=p["wheelset_inertia"] + p["gear_ratio"] ** 2 * p["rotor_inertia"],
                 m_eq=p["mass"] * (1 + p["rotating_mass_factor"]), Q=Q,
                 F_max=p["max_tractive_effort"], P_max=p["traction_power"],
                 F_ed=p["ed_brake_effort"], P_ed=p["ed_brake_power"],
                 v_ed1=p["ed_fade_low"], v_ed2=p["ed_fade_high"], a=c.a, b=c.b,
                 c11=kalker_c11(c.a / c.b), G=con["shear_modulus"], mu0=adhesion["mu0"],
                 A_p=adhesion["A"], B_p=adhesion["B"], kA=adhesion["kA"], kS=adhesion["kS"],
                 V_min=con["creep_speed_floor"], remote=1.0 if remote else 0.0)
        for key, name in (("tr", "traction_curve"), ("ed", "ed_brake_curve")):
            curve = p.get(name)
            d[f"w_{key}"] = 0.0 if curve is None else 1.0
            pts = list(curve or ((0.0, 0.0), (1.0, 0.0)))
            pts += [pts[-1]] * (CURVE_POINTS - len(pts))          # padding repeats the last knot
            for k, (x, y) in enumerate(pts):
                d[f"{key}_v{k}"], d[f"{key}_F{k}"] = x, y
        return vector(cls.RUNTIME, d)

    @classmethod
    def _syms(cls):
        p = ca.SX.sym("p", len(cls.RUNTIME))
        return p, dict(zip(cls.RUNTIME, ca.vertsplit(p)))

    @staticmethod
    def demand(law: Law, u, v, q):
        """Demanded rim effort [N] for command ``u`` in [-1, 1] at speed ``v``."""
        av = law.absv(v, 1e-3)
        F_tr = law.fmin(q["F_max"], q["P_max"] / ca.fmax(av, 1e-3), 1e2)
        F_eb = law.fmin(q["F_ed"], q["P_ed"] / ca.fmax(av, 1e-3), 1e2)
        fade = law.clip01((av - q["v_ed1"]) / (q["v_ed2"] - q["v_ed1"]))

        def table(key):
            xs = ca.vertcat(*[q[f"{key}_v{k}"] for k in range(CURVE_POINTS)])
            ys = ca.vertcat(*[q[f"{key}_F{k}"] for k in range(CURVE_POINTS)])
            return pwl_time(law, av, xs, ys, CURVE_POINTS)
        F_tr = q["w_tr"] * table("tr") + (1 - q["w_tr"]) * F_tr
        F_eb = q["w_ed"] * table("ed") + (1 - q["w_ed"]) * F_eb * fade
        return law.ramp(u, 1e-3) * F_tr - law.ramp(-u, 1e-3) * F_eb

    @staticmethod
    def axle_force(law: Law, w, v, q):
        """Creep force of one axle (two wheels) [N]."""
        return 2 * polach_force(law, w, v, q["Q"], q["a"], q["b"], q["c11"], q["G"], q["mu0"],
                                q["A_p"], q["B_p"], q["kA"], q["kS"], q["V_min"])

    @classmethod
    def creep_function(cls, law: Law) -> ca.Function:
        """``creep(w[4], v, p) -> F_sum [N]``: total creep force on the body."""
        w, v = ca.SX.sym("w", N_AXLES), ca.SX.sym("v")
        p, q = cls._syms()
        F = sum(cls.axle_force(law, w[j], v, q) for j in range(N_AXLES))
        return ca.Function("loco_creep", [w, v, p], [F], ["w", "v", "p"], ["F"])

    @classmethod
    def slip_function(cls, law: Law) -> ca.Function:
        """``slip(w[4], v, F_rest, u, h, p) -> (w_next[4], F_dem)``: linearly implicit Euler."""
        w, v = ca.SX.sym("w", N_AXLES), ca.SX.sym("v")
        F_rest, u, h = ca.SX.sym("F_rest"), ca.SX.sym("u"), ca.SX.sym("h")
        p, q = cls._syms()
        F_dem = cls.demand(law, u, v, q)
        Fx = ca.vertcat(*[cls.axle_force(law, w[j], v, q) for j in range(N_AXLES)])
        vdot = (ca.sum1(Fx) + F_rest) / q["m_eq"]
        f = q["r"] ** 2 / q["J_eq"] * (F_dem / N_AXLES - Fx) - vdot
        J = ca.jacobian(f, w)
        dw = ca.solve(ca.SX.eye(N_AXLES) - h * J, h * f)
        return ca.Function("loco_slip", [w, v, F_rest, u, h, p], [w + dw, F_dem],
                           ["w", "v", "F_rest", "u", "h", "p"], ["w_next", "F_dem"])


class Driver:
    """Virtual driver: PID on the lead locomotive's speed, or a command schedule.

    .. math::

        e = v_{ref}(t) - v_{lead}, \\quad
        u = \\mathrm{clip}\\big(\\sigma (K_p e + K_i I - K_d \\hat a) + u_{ff}(t), -1, 1\\big)

        \\hat a = (v_{lead} - v_m) / T_f, \\quad \\dot v_m = (v_{lead} - v_m) / T_f

    :math:`\\sigma = \\sum m_{eq} / \\sum F_{max}` [s^2/m] turns an acceleration demand into a
    command, so the gains ``K_p`` [1/s], ``K_i`` [1/s^2] and ``K_d`` [-] set the closed-loop
    dynamics (:math:`(1 + K_d) s^2 + K_p s + K_i` for a rigid train) whatever its mass; in
    speed-tracking mode ``u_ff`` is the feed-forward :math:`\\sigma \\dot v_{ref}`.
    The derivative acts on the *measured* speed, not on the error (no kick when the
    reference changes), through a first-order filter of time constant ``T_f`` [s]:
    :math:`\\hat a` is the filtered acceleration of the lead locomotive, so the coupler
    oscillations the lead feels are not fed back at full gain.  ``v_m`` (the filtered speed)
    and ``I`` (the integral of ``e``) are advanced once per step, ``v_m`` exactly
    (:math:`1 - e^{-h/T_f}`): a digital controller at the step rate, as on a real-time
    target.  ``I`` is frozen while ``u`` is saturated in the direction of ``e``
    (anti-windup).  With weight ``w_pid = 0`` the command is the schedule ``u_ff(t)`` alone
    (traction/brake command given directly).  Both ``v_ref`` and ``u_ff`` are
    piecewise-linear tables of time (runtime data).

    Default gains (``K_p = 0.3 /s``, ``K_i = 0.02 /s^2``, ``K_d = 0.5``, ``T_f = 2 s``; the
    Kp/Ki pair of the physics notes, section 7) track the start manoeuvre's 0.1 m/s^2 ramp
    on the reference train without a limit cycle (see ``tests/test_physics.py``); the
    earlier PI gains 0.9 /s, 0.25 /s^2 excited the train's elastic modes (command swinging
    0.04 - 0.96 with a 27 s period).
    """

    RUNTIME = ("w_pid", "Kp", "Ki", "Kd", "Tf", "scale")
    STATES = (State("I", "m", 1.0, "integral of the speed error"),
              State("v_m", "m/s", 10.0, "the driver's filtered measurement of the lead speed"))
    # the schedule, piecewise linear in time (pwl_time): padded by repeating the last point,
    # so the padding adds zero-length segments that contribute nothing
    PROFILE = Table("profile", (
        Column("t", "s", "time of the point (non-decreasing)", pad="last"),
        Column("v_ref", "m/s", "reference speed of the PID", pad="last"),
        Column("u_ff", "-", "feed-forward command (speed tracking: scale * dv_ref/dt; "
                           "else the command itself)", pad="last")),
        overflow="{n} profile points, capacity {cap}")
    # the line speed limit at the lead vehicle, as steps at section starts (first entry:
    # the limit from -1e9 m); unused entries are zeros (a change of nothing)
    LIMITS = Table("limits", (
        Column("s_limit", "m", "start of a speed-limit section"),
        Column("dv_limit", "m/s", "change of the limit at s_limit")),
        overflow="{n} speed-limit sections, capacity {cap}")

    @classmethod
    def pack(cls, pid: bool, kp: float, ki: float, kd: float, tf: float, scale: float):
        """``scale`` [s^2/m]: sum of equivalent masses over sum of max tractive efforts."""
        return vector(cls.RUNTIME, dict(w_pid=1.0 if pid else 0.0, Kp=kp, Ki=ki, Kd=kd, Tf=tf, scale=scale))

    @staticmethod
    def function(law: Law, cap: int, limit_cap: int) -> ca.Function:
        """``driver(v_lead, x_lead, t, I, v_m, h, p, profile, limits) -> (u, I_next, v_m_next, v_target)``.

        ``profile``: :attr:`PROFILE` of capacity ``cap``; ``limits``: :attr:`LIMITS` of
        capacity ``limit_cap``, the line speed limits along the track for the lead
        vehicle's position, section starts ``s_k`` [m] and the change of the limit
        ``dv_k`` [m/s] (first entry: the limit from -inf).  The target is
        ``min(v_ref(t), v_lim(x_lead))``; the feed-forward is dropped where the limit
        governs.  (No braking curves: a lower limit ahead is not anticipated.)
        """
        v_lead, x_lead = ca.SX.sym("v_lead"), ca.SX.sym("x_lead")
        t, I, v_m, h = ca.SX.sym("t"), ca.SX.sym("I"), ca.SX.sym("v_m"), ca.SX.sym("h")
        p = ca.SX.sym("p", len(Driver.RUNTIME))
        prof, lim = Driver.PROFILE.sym(cap), Driver.LIMITS.sym(limit_cap)
        q = dict(zip(Driver.RUNTIME, ca.vertsplit(p)))
        c, cl = Driver.PROFILE.split(prof, cap), Driver.LIMITS.split(lim, limit_cap)
        tt, vr, uf = c["t"], c["v_ref"], c["u_ff"]
        v_ref = pwl_time(law, t, tt, vr, cap)
        v_lim = ca.dot(cl["dv_limit"], law.step(x_lead - cl["s_limit"], 1e-2))
        governs = law.step(v_ref - v_lim, 1e-3)
        v_target = law.fmin(v_ref, v_lim, 1e-3)
        u_ff = pwl_time(law, t, tt, uf, cap) * (1 - q["w_pid"] * governs)
        e = v_target - v_lead
        a_meas = (v_lead - v_m) / q["Tf"]
        raw = q["w_pid"] * q["scale"] * (q["Kp"] * e + q["Ki"] * I - q["Kd"] * a_meas) + u_ff
        u = law.fmin(law.ramp(raw + 1, 1e-3) - 1, 1, 1e-3)
        if law.smooth:      # the same switch, differentiable (gradients through the driver)
            sat = (law.step(raw - 1, 1e-3) * law.step(e, 1e-3)
                   + law.step(-raw - 1, 1e-3) * law.step(-e, 1e-3))
        else:
            sat = ca.if_else(ca.logic_or(ca.logic_and(raw > 1, e > 0), ca.logic_and(raw < -1, e < 0)), 1, 0)
        I_next = I + h * e * (1 - sat) * q["w_pid"]
        v_m_next = v_m + (1 - ca.exp(-h / q["Tf"])) * (v_lead - v_m)
        return ca.Function("driver", [v_lead, x_lead, t, I, v_m, h, p, prof, lim],
                           [u, I_next, v_m_next, v_target],
                           ["v_lead", "x_lead", "t", "I", "v_m", "h", "p", "profile", "limits"],
                           ["u", "I_next", "v_m_next", "v_target"])


def pwl_time(law: Law, t, tt, yy, cap):
    """Piecewise-linear interpolation in time, held constant outside the table.

    ``tt`` must be non-decreasing; padding repeats the last point (zero-length segments
    contribute nothing).  Written as a sum of clipped ramps so it has no branches.
    """
    out = yy[0]
    for k in range(cap - 1):
        span = tt[k + 1] - tt[k]
        frac = ca.if_else(span > 0, law.clip01((t - tt[k]) / ca.fmax(span, 1e-12)), 0)
        out = out + (yy[k + 1] - yy[k]) * frac
    return out
