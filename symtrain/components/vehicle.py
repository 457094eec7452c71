"""One vehicle body: longitudinal equation, resistances, track, tread brake.

Every vehicle (wagon or locomotive) uses this component; a locomotive adds the
wheel-rail creep force of its wheelsets as the external force ``F_ext``.

.. math::

    m_{eq} \\dot v = F_{c,front} - F_{c,rear} + F_{ext} - R_{run}(v) - m g\\, i(x)
                     - m g\\, w_c(x) \\operatorname{sgn}(v) - F_B(v, p_{bc})

with, in SI units:

* running resistance (Davis) :math:`R_{run} = (A + R_{start}(1 - |v|/v_m)^+)\\,\\mathrm{sgn}(v) + B v + C v|v|` [N];
* gradient :math:`i(x)` [-] averaged over the vehicle length (sections of constant
  gradient, so the average is exact: each section step contributes the fraction of the
  vehicle that lies beyond it);
* curve resistance :math:`w_c(x)` [-] (N/kN / 1000), per section, averaged the same way
  (the law, Röckl or 800/R, is applied when the track table is built);
* tread brake :math:`F_B = \\mu(K_b, V) K\\,\\mathrm{sgn}(v)`, block force
  :math:`K = \\eta i_{rig} (p_{bc} A_{cyl} - F_{ret})^+` [N], K_b = K / n_blocks, and the
  block friction law blended by the runtime weight ``w_ci`` between cast iron
  (Karwatzki, K_b in kN, V in km/h) and composite (K blocks, K_b in tonne-force):

  .. math::

      \\mu_{ci} = 0.6 \\frac{1.6 K_b + 100}{8 K_b + 100}\\frac{V + 100}{5V + 100},\\quad
      \\mu_{k} = 0.44 \\frac{K_b' + 20}{4K_b' + 20}\\frac{V + 150}{2V + 150}

* brake-cylinder pressure (empirical, :mod:`symtrain.components.brake`): first-order
  filling towards the distributor target with fill/release time constants.

The Coulomb-type terms (A, starting resistance, curve, brake) are set-valued at v = 0
(stiction); :meth:`Vehicle.function` resolves them implicitly over the step.
"""
from __future__ import annotations

import casadi as ca

import math

from symtrain.components._law import Law
from symtrain.components.base import Component, Param, State, positive, vector
from symtrain.components.brake import (BRAKE_EVENTS, LOAD_DEVICES, commanded_drop, distributor_target,
                                       load_device_pressure)
from symtrain.core.layout import Column, Table

G = 9.80665  # standard gravity [m/s^2]
RHO_AIR = 1.225  # [kg/m^3] air density for the Davis C term
STICTION_SMOOTHING = 100.0  # [N] width of the smooth Coulomb clip (smooth variant only)
BLOCK_TYPES = ("cast_iron", "composite")

# parameters of every vehicle type (wagons and locomotives), catalogue names and meaning
COMMON_PARAMS = (
    positive("length", "length", "length over buffers"),
    positive("axles", "ratio", "number of axles"),
    positive("wheel_diameter", "length", "wheel diameter"),
    Param("davis_a", "ratio", "Davis A: rolling resistance per unit weight"),
    Param("davis_a_axle", "force", "Davis A: resistance per axle"),
    Param("davis_b", "slowness", "Davis B per unit weight (B_run = davis_b m g)"),
    Param("drag_area_loaded", "area", "C_d A of the loaded vehicle (Davis C = rho C_d A / 2)"),
    Param("drag_area_empty", "area", "C_d A of the empty vehicle"),
    Param("start_resistance", "ratio", "extra starting resistance per unit weight at v = 0"),
    positive("start_speed", "speed", "speed where the starting resistance has vanished"),
    Param("capacity", "mass", "payload capacity (0: none)"),
    Param("brake_cylinder_area", "area", "brake-cylinder piston area"),
    Param("brake_return_spring", "force", "brake-cylinder return-spring force"),
    Param("brake_rigging_ratio", "ratio", "brake rigging ratio i_rig"),
    Param("brake_rigging_efficiency", "ratio", "brake rigging efficiency eta", maximum=1.0),
    positive("brake_blocks", "ratio", "number of brake blocks"),
    Param("brake_block_type", "choice", "block friction law", choices=BLOCK_TYPES),
    Param("bc_max_loaded", "pressure", "max cylinder pressure, loaded setting (gauge)"),
    Param("bc_max_empty", "pressure", "max cylinder pressure, empty setting (gauge)"),
    Param("empty_loaded_threshold", "mass", "gross mass above which the changeover is 'loaded'"),
    Param("load_device", "choice", "empty/loaded device (see brake.load_device_pressure)", choices=LOAD_DEVICES),
)
WAGON_PARAMS = COMMON_PARAMS + (
    positive("tare", "mass", "empty mass"),
    Param("rotating_mass_factor_loaded", "ratio", "lambda of the loaded wagon (m_eq = m (1 + lambda))"),
    Param("rotating_mass_factor_empty", "ratio", "lambda of the empty wagon"),
)


class Vehicle(Component):
    """The body of every vehicle: see the module docstring.  ``PARAMS`` are a wagon's;
    a locomotive type has :data:`symtrain.components.locomotive.LOCOMOTIVE_PARAMS`."""

    KIND = "vehicle"
    PARAMS = WAGON_PARAMS
    # integrated by the scheme at every stage
    STATES = (State("x", "m", 100.0, "centre position"), State("v", "m/s", 10.0, "speed"))
    # advanced once per step (zero-order hold of the slow inputs)
    SLOW_STATES = (State("p_bc", "Pa", 1e5, "empirical brake-cylinder gauge pressure"),
                   State("bp_drop", "Pa", 1e5, "brake-pipe reduction seen by the distributor"))
    # the track along the line, read by track_averages: piecewise-constant gradient and
    # curve resistance as steps at section starts (first gradient entry from -1e9 m);
    # unused entries are zeros (a change of nothing)
    TRACK = Table("track", (
        Column("s_grade", "m", "start of a gradient section", group="gradient"),
        Column("d_grade", "-", "change of gradient at s_grade", group="gradient"),
        Column("s_curve", "m", "start or end of a curve", group="curve"),
        Column("d_curve", "-", "change of specific curve resistance at s_curve", group="curve")),
        overflow="track {group} table has {n} entries, capacity {cap}")
    # Reciprocals are stored instead of the quantities: divisions are the costliest
    # operations left in a law that is evaluated for every vehicle at every stage.
    RUNTIME = (
        "m",          # mass [kg] (tare + payload)
        "inv_m_eq",   # 1 / (m (1 + lambda)) [1/kg]
        "inv_L",      # 1 / length over buffers [1/m]
        "A_run",      # Davis A [N]
        "B_run",      # Davis B [N s/m]
        "C_run",      # Davis C [N s^2/m^2]
        "R_start",    # extra starting resistance at v = 0 [N]
        "inv_v_start",  # 1 / speed where starting resistance vanishes [s/m]
        "A_cyl",      # brake-cylinder area [m^2]
        "F_ret",      # return-spring force [N]
        "rig",        # rigging ratio x efficiency [-]
        "kb",         # block force [kN] per N of total block force (1 / (1000 n_blocks))
        "mu0", "bl_a", "bl_b", "bl_c", "bl_g", "bl_e",  # block friction law (see brake_force)
        "p_max",      # max brake-cylinder pressure (load device) [Pa]
        "K_d",        # distributor gain dp_bc/dp_bp [-]
        "inv_tau_fill",  # 1 / BC filling time constant [1/s]
        "inv_tau_rel",   # 1 / BC release time constant [1/s]
        "t_signal",   # brake signal arrival delay [s]
        "inv_tau_bp",    # 1 / local brake-pipe time constant [1/s]
        "has_brake",  # 1 if the vehicle brakes pneumatically
        "w_ext",      # 1: cylinder pressure from the pneumatic model (offline series or coupled)
    )

    @classmethod
    def pack(cls, params, payload: float, is_loco: bool, brake: dict, brake_mode: str,
             emergency: bool, t_signal: float, source_distance: float, external_brake: bool,
             has_brake: bool = True):
        """Runtime vector of one vehicle from its type ``params`` (SI), its payload [kg],
        the catalogue brake data, its brake mode (G/P), the signal arrival delay [s] and
        the pipe distance to the nearest brake source [m]."""
        p = params
        m = p["mass"] if is_loco else p["tare"] + payload
        if is_loco:
            lam, cda = p["rotating_mass_factor"], p["drag_area_loaded"]
        else:
            phi = payload / p["capacity"] if p["capacity"] > 0 else 0.0
            lam = p["rotating_mass_factor_empty"] + phi * (p["rotating_mass_factor_loaded"] - p["rotating_mass_factor_empty"])
            cda = p["drag_area_empty"] + phi * (p["drag_area_loaded"] - p["drag_area_empty"])
        d = dict(
            m=m, inv_m_eq=1.0 / (m * (1 + lam)), inv_L=1.0 / p["length"],
            A_run=p["davis_a"] * m * G + p["davis_a_axle"] * p["axles"],
            B_run=p["davis_b"] * m * G, C_run=0.5 * RHO_AIR * cda,
            R_start=p["start_resistance"] * m * G, inv_v_start=1.0 / p["start_speed"],
            A_cyl=p["brake_cylinder_area"], F_ret=p["brake_return_spring"],
            rig=p["brake_rigging_ratio"] * p["brake_rigging_efficiency"],
            kb=1.0 / (1e3 * p["brake_blocks"]), **BLOCK_LAWS[p["brake_block_type"]],
            p_max=load_device_pressure(p, payload, m),
            K_d=brake["distributor_gain"],
            inv_tau_fill=3.0 / brake[f"fill_time_{brake_mode}"],         # 95 % in t95
            inv_tau_rel=math.log(3.8 / 0.4) / brake[f"release_time_{brake_mode}"],
            has_brake=1.0 if has_brake else 0.0, w_ext=1.0 if external_brake else 0.0,
            **cls.signal(brake, emergency, t_signal, source_distance))
        return vector(cls.RUNTIME, d)

    SIGNAL = ("t_signal", "inv_tau_bp")    # the entries that depend on the vehicle's place

    @staticmethod
    def signal(brake: dict, emergency: bool, t_signal, source_distance) -> dict:
        """The runtime entries :attr:`SIGNAL` of :meth:`pack`: the brake signal's arrival
        delay [s] and the local brake pipe's rate [1/s] at the pipe distance [m] to the
        nearest brake source (numbers or arrays, one entry per vehicle)."""
        mode = "emergency" if emergency else "service"
        return dict(t_signal=t_signal,
                    inv_tau_bp=1.0 / (brake[f"bp_tau0_{mode}"] + brake[f"bp_tau_per_m_{mode}"] * source_distance))

    @classmethod
    def slow(cls, law: Law, track_cap: int, brake_cap: int) -> ca.Function:
        """Per-vehicle slow quantities, evaluated once per step (zero-order hold).

        ``slow(x, v, p_bc, bp_drop, p_bc_ext, p, t, h, track, brake) ->
        (F_grade, F_coulomb, F_B, p_bc_next, bp_drop_next, p_bc_used)``

        * ``F_grade`` [N]: gradient force averaged over the vehicle;
        * ``F_coulomb`` [N]: magnitude of the Coulomb-type resistances (Davis A, starting
          resistance, curve resistance, tread brake), applied per stage as an implicit
          friction force (:meth:`function`), so stiction is resolved at every stage;
        * ``F_B`` [N]: brake-force magnitude (an output), from the empirical cylinder
          pressure ``p_bc`` or, with ``w_ext = 1``, from ``p_bc_ext`` (pneumatic model);
        * brake-pipe reduction and brake-cylinder pressure advanced over the step by the
          trapezoidal rule of their first-order laws (time constants >= 0.5 s).

        Why: these quantities change over seconds (brake) or metres (track), a step is a
        few milliseconds and centimetres, while evaluating the tables and the block law
        at every stage was most of the cost of a step.  The step-convergence test covers
        the zero-order hold.
        """
        x, v, pbc, drop = ca.SX.sym("x"), ca.SX.sym("v"), ca.SX.sym("p_bc"), ca.SX.sym("bp_drop")
        pbc_ext = ca.SX.sym("p_bc_ext")
        t, h = ca.SX.sym("t"), ca.SX.sym("h")
        p = ca.SX.sym("p", len(cls.RUNTIME))
        track = cls.TRACK.sym(track_cap)
        brake = BRAKE_EVENTS.sym(brake_cap)
        q = dict(zip(cls.RUNTIME, ca.vertsplit(p)))
        grade, curve = track_averages(law, x, q["inv_L"], track, track_cap)
        start = q["R_start"] * law.ramp(1 - law.absv(v) * q["inv_v_start"])
        pbc_used = q["w_ext"] * pbc_ext + (1 - q["w_ext"]) * pbc
        F_B = brake_force(law, pbc_used, v, q)
        F_coul = q["A_run"] + start + q["m"] * G * curve + F_B
        drop_cmd = commanded_drop(law, t, q["t_signal"], brake, brake_cap)
        drop_next = drop + _trapezoid(drop_cmd - drop, q["inv_tau_bp"], h)
        target = distributor_target(law, drop, q)
        up = law.step(target - pbc, 1e2)  # 1 mbar switch between filling and release
        rate = up * q["inv_tau_fill"] + (1 - up) * q["inv_tau_rel"]
        pbc_next = pbc + _trapezoid(target - pbc, rate, h)
        return ca.Function("vehicle_slow", [x, v, pbc, drop, pbc_ext, p, t, h, track, brake],
                           [q["m"] * G * grade, F_coul, F_B, pbc_next, drop_next, pbc_used],
                           ["x", "v", "p_bc", "bp_drop", "p_bc_ext", "p", "t", "h", "track", "brake"],
                           ["F_grade", "F_coulomb", "F_B", "p_bc_next", "bp_drop_next", "p_bc_used"])

    @classmethod
    def resisted(cls, law: Law) -> ca.Function:
        """The speed-dependent running resistance (Davis B and C terms), the one definition
        the simulator (:meth:`function`) and the route plan's quasi-static train both call.

        ``resisted(F, v, p) -> F_net``: a force ``F`` [N] net of the resistance,

        .. math:: F_{net} = F - B v - C v |v|

        with ``B`` = ``B_run`` [N s/m] (``davis_b`` m g) and ``C`` = ``C_run`` [N s^2/m^2]
        (half the air density times the drag area).  The Coulomb-type terms (Davis A,
        starting, curve and block forces) are :meth:`slow`'s ``F_coulomb``: they need the
        implicit treatment of :meth:`function`.  (Written as "net of" so that the
        simulator's arithmetic is the same operation for operation as before the law was
        shared.)
        """
        F, v = ca.SX.sym("F"), ca.SX.sym("v")
        p = ca.SX.sym("p", len(cls.RUNTIME))
        q = dict(zip(cls.RUNTIME, ca.vertsplit(p)))
        return ca.Function("vehicle_resisted", [F, v, p], [F - q["B_run"] * v - q["C_run"] * v * law.absv(v)],
                           ["F", "v", "p"], ["F_net"])

    @classmethod
    def function(cls, law: Law) -> ca.Function:
        """Per-vehicle dynamics, evaluated at every stage.

        ``vehicle(v, F_front, F_rear, F_ext, p, h, F_grade, F_coulomb) -> (F_rest, a)``

        Coulomb-type resistances (Davis A, starting resistance, curve, tread brake; their
        magnitude ``F_coulomb`` from :meth:`slow`) are treated **implicitly**, as in
        backward Euler for set-valued friction: the friction force is the one that would
        stop the vehicle within the step, saturated at its magnitude,

        .. math::

            F_o = F_{front} - F_{rear} + F_{ext} - B v - C v|v| - F_{grade}, \\qquad
            F_c = \\mathrm{clip}\\big(m_{eq} v / h + F_o,\\; -F_{coulomb},\\; F_{coulomb}\\big)

            a = (F_o - F_c) / m_{eq}

        Sliding (``|m v/h + F_o| > F_coulomb``) gives the Coulomb law ``F_c = F_coulomb
        sign``; sticking holds a braked or resting vehicle exactly still against the
        coupler and gradient forces instead of letting it creep, and the stuck speed decays
        by a factor 3/8 per RK4 step (stable for any step).  ``F_rest = F_o - F_ext - F_c``.
        """
        v = ca.SX.sym("v")
        Ff, Fr, Fx = ca.SX.sym("F_front"), ca.SX.sym("F_rear"), ca.SX.sym("F_ext")
        p = ca.SX.sym("p", len(cls.RUNTIME))
        h = ca.SX.sym("h")
        F_grade, F_coul = ca.SX.sym("F_grade"), ca.SX.sym("F_coulomb")
        q = dict(zip(cls.RUNTIME, ca.vertsplit(p)))
        F_o = cls.resisted(law)(F=Ff - Fr + Fx, v=v, p=p)["F_net"] - F_grade
        z = v / (q["inv_m_eq"] * h) + F_o
        # smooth variant: a 100 N transition, so a stuck vehicle's breakaway has a gradient
        # (an optimiser starting from standstill sees that more effort moves the train)
        F_c = z - law.ramp(z - F_coul, STICTION_SMOOTHING) + law.ramp(-F_coul - z, STICTION_SMOOTHING)
        a = (F_o - F_c) * q["inv_m_eq"]
        return ca.Function("vehicle", [v, Ff, Fr, Fx, p, h, F_grade, F_coul], [F_o - Fx - F_c, a],
                           ["v", "F_front", "F_rear", "F_ext", "p", "h", "F_grade", "F_coulomb"],
                           ["F_rest", "a"])


def _trapezoid(e, rate, h):
    """Increment of y over h for y' = rate * e (e = target - y, rate constant): the
    trapezoidal rule h rate e / (1 + h rate / 2), A-stable and second order."""
    return h * rate * e / (1 + 0.5 * h * rate)


def brake_force(law: Law, pbc, v, q):
    """Magnitude of the tread-brake retarding force [N].

    Both block laws of the module docstring have the form

    .. math:: \\mu = \\mu_0 \\frac{a K_b + b}{c K_b + b} \\frac{V + g}{e V + g}

    with K_b in kN and V in km/h: cast iron (Karwatzki) a = 1.6, b = 100, c = 8,
    g = 100, e = 5, mu0 = 0.6; composite (K_b' = K_b/9.81 tf) a = 1/9.81, b = 20,
    c = 4/9.81, g = 150, e = 2, mu0 = 0.44 (:data:`BLOCK_LAWS`), so one expression with
    runtime coefficients serves every vehicle.
    """
    K = q["rig"] * law.ramp(pbc * q["A_cyl"] - q["F_ret"])
    Kb = K * q["kb"]
    V = law.absv(v) * 3.6
    mu = (q["mu0"] * (q["bl_a"] * Kb + q["bl_b"]) * (V + q["bl_g"])
          / ((q["bl_c"] * Kb + q["bl_b"]) * (q["bl_e"] * V + q["bl_g"])))
    return mu * K


BLOCK_LAWS = {
    "cast_iron": dict(mu0=0.6, bl_a=1.6, bl_b=100.0, bl_c=8.0, bl_g=100.0, bl_e=5.0),
    "composite": dict(mu0=0.44, bl_a=1 / 9.81, bl_b=20.0, bl_c=4 / 9.81, bl_g=150.0, bl_e=2.0),
}


def track_averages(law: Law, x, inv_L, track, cap):
    """Gradient and curve resistance averaged over the vehicle [-].

    ``track`` is :attr:`Vehicle.TRACK` of capacity ``cap``: section starts ``s_k`` [m]
    with the *change* of gradient ``di_k`` [-] at that point, and starts with the change
    of specific curve resistance ``dw_k`` [-].  Unused entries have a zero change.  A vehicle with centre x
    and length L covers ``[x - L/2, x + L/2]``; the fraction beyond ``s_k`` is
    ``clip((x + L/2 - s_k)/L, 0, 1)``, so the average of a piecewise-constant profile is
    exact.
    """
    c = Vehicle.TRACK.split(track, cap)
    s_i, d_i, s_c, d_c = c["s_grade"], c["d_grade"], c["s_curve"], c["d_curve"]
    front = x + 0.5 / inv_L
    grade = ca.dot(d_i, law.clip01((front - s_i) * inv_L))
    curve = ca.dot(d_c, law.clip01((front - s_c) * inv_L))
    return grade, curve
