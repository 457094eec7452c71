"""UIC pneumatic brake: brake pipe, driver's brake valve, distributors, cylinders.

All pressures are **absolute** [Pa] inside this module (gauge = absolute - p_atm).

Brake pipe (1D isothermal compressible flow on a staggered grid: pressures in cells of
length dx, mass flows q at the faces between cells):

.. math::

    \\frac{V_j}{RT}\\dot p_j = q_{j-1/2} - q_{j+1/2} + \\dot m_{src,j}, \\qquad
    \\dot q = \\frac{A}{dx}(p_j - p_{j+1}) - \\Big(\\frac{f}{2D} + \\frac{K}{2 dx}\\Big)\\frac{q|q|}{\\rho A}

with the hose-coupling loss K at vehicle boundaries, :math:`\\rho = \\bar p / RT`.  The
convective term is neglected (low Mach number except next to an open valve).  One step:
faces first (friction implicit), then cells with the new face flows (symplectic Euler,
stable for c h / dx < 1; mass is conserved to round-off).

Orifices (valves, chokes) follow the ISO 6358 form with critical ratio b = 0.528:

.. math:: \\dot m = A\\, \\frac{p_{up}}{\\sqrt{RT}}\\, \\psi(r),\\quad
          \\psi = 1 \\;(r \\le b),\\quad \\psi = \\sqrt{1 - ((r - b)/(1 - b))^2}\\;(r > b)

regularised near r = 1 (linear laminar end) so the flow has a finite slope at zero
pressure difference.

Driver's brake valve (at the lead locomotive, and at remote locomotives after their radio
delay): the equalising reservoir ER follows ``p_nom - reduction(t)`` at limited rates; a
relay valve charges the pipe from the main reservoir or exhausts it in proportion to
``ER - p_pipe``; an emergency command vents the pipe through a large orifice.

UIC distributor per vehicle, with control reservoir CR, auxiliary reservoir AR and brake
cylinder BC:

* ``d = CR - BP``; an application starts when d exceeds the sensitivity threshold
  (smooth switch ``a``); while released (a = 0) the CR equalises with the pipe through a
  choke (time constant tau_CR), so slow pipe drops (leakage) do not apply the brake;
* BC target (graduable application and release):
  ``p* = a * min(p_max, max(p_fs, K_d d))`` (gauge), p_fs the quick first stage;
* BC fills from the AR through the G or P choke (plus the first-stage area below p_fs)
  and exhausts through the G or P release choke, each gated by ``(p* - BC)``;
* the AR recharges from the pipe through a check valve; during the first stage the
  quick-service chamber vents the pipe locally (faster propagation);
* an emergency accelerator vents the pipe locally when it drops faster than a service
  application can (rate sensed by a choked chamber), so the emergency front is relayed
  from wagon to wagon at 250-300 m/s as UIC 540 requires;
* electro-pneumatic mode (runtime weight ``w_ep``): the distributor acts on the command
  ``reduction(t - t_ep)`` sent over the data line instead of its local pipe pressure.
"""
from __future__ import annotations

import math

import casadi as ca

from symtrain.components._law import Law
from symtrain.components.base import Param, State, vector
from symtrain.core.layout import Column, Table

# catalogue data (data/catalogue/pneumatic.yaml); see the classes for the meaning
PARAMS = (
    Param("pipe_diameter", "length", "pipe diameter"),
    Param("pipe_friction", "ratio", "pipe friction"),
    Param("hose_loss", "ratio", "hose loss"),
    Param("temperature", "temperature", "temperature"),
    Param("bp_nominal", "pressure", "bp nominal"),
    Param("main_reservoir", "pressure", "main reservoir"),
    Param("relay_valve_area", "area", "relay valve area"),
    Param("relay_band", "pressure", "relay band"),
    Param("emergency_valve_area", "area", "emergency valve area"),
    Param("er_rate_application", "pressure_rate", "er rate application"),
    Param("er_rate_release", "pressure_rate", "er rate release"),
    Param("aux_reservoir_volume", "volume", "aux reservoir volume"),
    Param("cylinder_volume", "volume", "cylinder volume"),
    Param("fill_area_G", "area", "fill area G"),
    Param("fill_area_P", "area", "fill area P"),
    Param("release_area_G", "area", "release area G"),
    Param("release_area_P", "area", "release area P"),
    Param("first_stage_area", "area", "first stage area"),
    Param("first_stage_pressure", "pressure", "first stage pressure"),
    Param("quick_service_area", "area", "quick service area"),
    Param("aux_charge_area", "area", "aux charge area"),
    Param("sensitivity_threshold", "pressure", "sensitivity threshold"),
    Param("control_reservoir_tau", "time", "control reservoir tau"),
    Param("distributor_gain", "ratio", "distributor gain"),
    Param("ep_delay", "time", "ep delay"),
    Param("accelerator_area", "area", "accelerator area"),
    Param("accelerator_threshold", "pressure", "accelerator threshold"),
    Param("accelerator_tau", "time", "accelerator tau"),
)

P_ATM = 101325.0    # [Pa]
R_AIR = 287.05      # [J/(kg K)]
B_CRIT = 0.528      # critical pressure ratio of an orifice
ORIFICE_LINEAR = 0.02  # below this fraction of (1 - b) from r = 1 the flow is laminar (linear)


def orifice(law: Law, A, p_up, p_down, sqrt_RT):
    """Mass flow [kg/s] from ``p_up`` to ``p_down`` through effective area ``A`` (>= 0 only;
    zero when p_down >= p_up)."""
    r = p_down / p_up
    x = law.clip01((1 - r) / (1 - B_CRIT))          # 0 at equal pressures, 1 when choked
    e = ORIFICE_LINEAR
    # sqrt(1 - (1 - x)^2) = sqrt(x (2 - x)), with a linear start below x = e
    psi = ca.if_else(x < e, x * math.sqrt(e * (2 - e)) / e, ca.sqrt(x * (2 - x)))
    return A * p_up / sqrt_RT * psi


def flow(law: Law, A, p1, p2, sqrt_RT):
    """Signed mass flow from 1 to 2 [kg/s] through an orifice of area A."""
    return orifice(law, A, p1, p2, sqrt_RT) - orifice(law, A, p2, p1, sqrt_RT)


# the command table of the coupled pneumatics, read by the distributors (EP mode) and the
# brake valves: each event's time and the jumps of the reduction and of the emergency flag
# there (unused entries: no jump)
COMMANDS = Table("cmd", (
    Column("t", "s", "time of the event at the brake source"),
    Column("d_reduction", "Pa", "change of the commanded brake-pipe reduction"),
    Column("d_emergency", "-", "change of the emergency flag (0/1)")),
    overflow="{n} brake events, capacity {cap}")


def table_step(law: Law, t, times, values, cap):
    """Sum of steps ``values_k H(t - times_k)`` (a piecewise-constant command)."""
    return ca.dot(values, law.step(t - times, 1e-3))


class Pipe:
    """Brake-pipe face and cell updates."""

    FACE = ("inv_dx", "loss")   # 1/dx [1/m]; f dx/D + K (hose at vehicle boundaries) [-]
    CELL = ("RT_over_V",)       # RT / V_cell [J/(kg m^3)]

    @staticmethod
    def face_function(law: Law) -> ca.Function:
        """``face(q, p_left, p_right, p, g, h) -> q_next``; g = (A, RT)."""
        q, pl, pr, h = ca.SX.sym("q"), ca.SX.sym("p_left"), ca.SX.sym("p_right"), ca.SX.sym("h")
        p = ca.SX.sym("p", len(Pipe.FACE))
        g = ca.SX.sym("g", 2)
        inv_dx, loss = p[0], p[1]
        A, RT = g[0], g[1]
        rho = 0.5 * (pl + pr) / RT
        drive = A * inv_dx * (pl - pr)
        # friction implicit: q+ = (q + h drive) / (1 + h loss |q| inv_dx / (2 rho A))
        damp = h * loss * inv_dx * law.absv(q, 1e-9) / (2 * rho * A)
        return ca.Function("bp_face", [q, pl, pr, p, g, h], [(q + h * drive) / (1 + damp)],
                           ["q", "p_left", "p_right", "p", "g", "h"], ["q_next"])


class Distributor:
    RUNTIME = ("V_AR", "V_BC", "A_fill", "A_rel", "A_fs", "p_fs", "A_qs", "A_ar", "th",
               "inv_tau_CR", "K_d", "p_max", "w_ep", "t_ep", "has_brake",
               "A_acc", "th_acc", "inv_tau_acc")
    STATES = (State("CR", "Pa", 1e5, "control reservoir (absolute)"), State("AR", "Pa", 1e5, "auxiliary reservoir"),
              State("BC", "Pa", 1e5, "brake cylinder"), State("ACC", "Pa", 1e5, "accelerator chamber"))

    @classmethod
    def pack(cls, d: dict, brake_mode: str, p_max: float, electro_pneumatic: bool, t_ep: float,
             has_brake: bool = True):
        """Runtime vector of one distributor from the pneumatic data ``d`` (:data:`PARAMS`),
        the vehicle's brake mode (G/P), its load-device pressure [Pa] and the EP setting."""
        q = dict(V_AR=d["aux_reservoir_volume"], V_BC=d["cylinder_volume"],
                 A_fill=d[f"fill_area_{brake_mode}"], A_rel=d[f"release_area_{brake_mode}"],
                 A_fs=d["first_stage_area"], p_fs=d["first_stage_pressure"],
                 A_qs=d["quick_service_area"], A_ar=d["aux_charge_area"],
                 th=d["sensitivity_threshold"], inv_tau_CR=1.0 / d["control_reservoir_tau"],
                 K_d=d["distributor_gain"], p_max=p_max, w_ep=1.0 if electro_pneumatic else 0.0,
                 t_ep=t_ep, has_brake=1.0 if has_brake else 0.0, A_acc=d["accelerator_area"], th_acc=d["accelerator_threshold"],
                 inv_tau_acc=1.0 / d["accelerator_tau"])
        return vector(cls.RUNTIME, q)

    @staticmethod
    def function(law: Law, cap: int) -> ca.Function:
        """``dist(p_bp, CR, AR, BC, ACC, p, t, h, g, cmd) -> (CR+, AR+, BC+, ACC+, m_out)``.

        ``m_out`` [kg/s] is the air taken from the pipe (AR charging + quick service);
        ``g = (sqrt(RT), RT)``; ``cmd`` the command table :data:`COMMANDS` (of capacity
        ``cap``), whose times and reductions EP mode follows.
        """
        pbp, CR, AR, BC, ACC = (ca.SX.sym(n) for n in ("p_bp", "CR", "AR", "BC", "ACC"))
        t, h = ca.SX.sym("t"), ca.SX.sym("h")
        p = ca.SX.sym("p", len(Distributor.RUNTIME))
        g = ca.SX.sym("g", 2)
        cmd = COMMANDS.sym(cap)
        c = COMMANDS.split(cmd, cap)
        q = dict(zip(Distributor.RUNTIME, ca.vertsplit(p)))
        sRT, RT = g[0], g[1]
        d_pipe = CR - pbp
        d_ep = table_step(law, t - q["t_ep"], c["t"], c["d_reduction"], cap)
        d = q["w_ep"] * d_ep + (1 - q["w_ep"]) * d_pipe
        a = q["has_brake"] * law.step(d - q["th"], 2e3)          # 0.02 bar switching band
        bc_g = BC - P_ATM
        target = a * law.fmin(q["p_max"], law.ramp(q["K_d"] * d - q["p_fs"]) + q["p_fs"], 1e2)
        band = 5e3                                              # 0.05 bar gate
        g_in = law.clip01((target - bc_g) / band)
        g_out = law.clip01((bc_g - target) / band)
        first = law.clip01((q["p_fs"] - bc_g) / band) * a
        m_in = (q["A_fill"] * g_in + q["A_fs"] * first) * orifice(law, 1.0, AR, BC, sRT)
        m_out = q["A_rel"] * g_out * orifice(law, 1.0, BC, P_ATM, sRT)
        m_ar = q["A_ar"] * orifice(law, 1.0, pbp, AR, sRT)       # check valve: pipe -> AR only
        m_qs = q["A_qs"] * first * orifice(law, 1.0, pbp, P_ATM, sRT)
        # emergency accelerator: a chamber following the pipe through a choke measures the
        # rate of the pipe drop (ACC - p_bp ~ tau_acc * (-dp/dt)); a fast drop opens a local
        # vent, which relays the emergency front along the train
        acc = law.clip01((ACC - pbp - q["th_acc"]) / 2e4)
        m_acc = q["A_acc"] * acc * orifice(law, 1.0, pbp, P_ATM, sRT)
        ACC_next = ACC + h * (pbp - ACC) * q["inv_tau_acc"]
        CR_next = CR + h * (1 - a) * (pbp - CR) * q["inv_tau_CR"]
        AR_next = AR + h * RT / q["V_AR"] * (m_ar - m_in)
        BC_next = BC + h * RT / q["V_BC"] * (m_in - m_out)
        return ca.Function("distributor", [pbp, CR, AR, BC, ACC, p, t, h, g, cmd],
                           [CR_next, AR_next, BC_next, ACC_next, m_ar + m_qs + m_acc],
                           ["p_bp", "CR", "AR", "BC", "ACC", "p", "t", "h", "g", "cmd"],
                           ["CR_next", "AR_next", "BC_next", "ACC_next", "m_out"])


class BrakeValve:
    RUNTIME = ("active", "delay", "A_relay", "band", "A_em", "p_MR", "p_nom", "r_app", "r_rel")
    STATES = (State("ER", "Pa", 1e5, "equalising reservoir (absolute)"),)

    @classmethod
    def pack(cls, d: dict, role: str, radio_delay: float):
        """Runtime vector of the brake valve of one locomotive (active at the lead and at
        radio-remote locomotives, which act after their delay)."""
        q = dict(active=1.0 if role in ("lead", "remote") else 0.0,
                 delay=radio_delay if role == "remote" else 0.0,
                 A_relay=d["relay_valve_area"], band=d["relay_band"], A_em=d["emergency_valve_area"],
                 p_MR=d["main_reservoir"], p_nom=d["bp_nominal"], r_app=d["er_rate_application"],
                 r_rel=d["er_rate_release"])
        return vector(cls.RUNTIME, q)

    @staticmethod
    def function(law: Law, cap: int) -> ca.Function:
        """``valve(p_bp, ER, p, t, h, g, cmd) -> (ER+, m_in)``: air fed into the pipe [kg/s].

        ``cmd``: the command table :data:`COMMANDS` of capacity ``cap`` (times, reductions
        [Pa] and emergency flags of the command events).
        """
        pbp, ER, t, h = ca.SX.sym("p_bp"), ca.SX.sym("ER"), ca.SX.sym("t"), ca.SX.sym("h")
        p = ca.SX.sym("p", len(BrakeValve.RUNTIME))
        g = ca.SX.sym("g", 2)
        cmd = COMMANDS.sym(cap)
        c = COMMANDS.split(cmd, cap)
        q = dict(zip(BrakeValve.RUNTIME, ca.vertsplit(p)))
        sRT = g[0]
        tl = t - q["delay"]
        red = table_step(law, tl, c["t"], c["d_reduction"], cap)
        em = law.clip01(table_step(law, tl, c["t"], c["d_emergency"], cap))
        target = P_ATM + q["p_nom"] - red
        rate = law.fmin(law.ramp((target - ER) * 2.0 + q["r_app"]) - q["r_app"], q["r_rel"])
        ER_next = ER + h * rate * q["active"]
        up = law.clip01((ER - pbp) / q["band"])
        down = law.clip01((pbp - ER) / q["band"])
        # in emergency the feed from the main reservoir is cut off (the valve's emergency
        # position), otherwise the relay valve would refill the pipe it is venting
        m = (q["A_relay"] * (up * (1 - em) * orifice(law, 1.0, P_ATM + q["p_MR"], pbp, sRT)
                             - down * orifice(law, 1.0, pbp, P_ATM, sRT))
             - q["A_em"] * em * orifice(law, 1.0, pbp, P_ATM, sRT))
        return ca.Function("brake_valve", [pbp, ER, p, t, h, g, cmd], [ER_next, m * q["active"]],
                           ["p_bp", "ER", "p", "t", "h", "g", "cmd"], ["ER_next", "m_in"])
