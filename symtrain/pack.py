"""Runtime data of one train: the parameter vector P and the initial state S0.

This is the only place where catalogue parameters become the runtime vectors that the
kernel receives.  Nothing here changes the generated C.
"""
from __future__ import annotations

import math

import numpy as np

from .catalogue import Catalogue, max_cylinder_pressure
from .components.adhesion import hertz, kalker_c11
from .components.brake import signal_delays
from .components.coupler import COUPLERS
from .components.locomotive import N_AXLES, Locomotive
from .components.vehicle import BLOCK_LAWS, G, Vehicle
from .model import Model
from .options import BrakeModel
from .train import Train

RHO_AIR = 1.225  # [kg/m^3]


def curve_resistance(radius: float, law: str) -> float:
    """Specific curve resistance [-] (N/kN / 1000): Röckl (default) or Italian 800/R."""
    if law == "fs800":
        return 0.8 / radius
    if radius >= 300.0:
        return 0.650 / (radius - 55.0)
    return 0.500 / (radius - 30.0)


def vehicle_vector(train: Train, cat: Catalogue, delays: np.ndarray, dist: np.ndarray) -> np.ndarray:
    br = cat.brake
    mode = "emergency" if train.manoeuvre.emergency else "service"
    cols = []
    for k, veh in enumerate(train.vehicles):
        p = veh.type.params
        m = veh.mass
        if veh.is_loco:
            lam, cda = p["rotating_mass_factor"], p["drag_area_loaded"]
        else:
            phi = veh.payload / p["capacity"] if p["capacity"] > 0 else 0.0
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
            p_max=max_cylinder_pressure(veh),
            K_d=br["distributor_gain"],
            inv_tau_fill=3.0 / br[f"fill_time_{veh.brake_mode}"],         # 95 % in t95
            inv_tau_rel=math.log(3.8 / 0.4) / br[f"release_time_{veh.brake_mode}"],
            t_signal=delays[k],
            inv_tau_bp=1.0 / (br[f"bp_tau0_{mode}"] + br[f"bp_tau_per_m_{mode}"] * dist[k]),
            has_brake=1.0,
            w_ext=0.0 if train.brake.model is BrakeModel.EMPIRICAL else 1.0)
        cols.append([d[n] for n in Vehicle.RUNTIME])
    return np.array(cols).T


def loco_vector(train: Train, cat: Catalogue) -> np.ndarray:
    adh, con = cat.adhesion[train.adhesion], cat.contact
    cols = []
    for i in train.locos:
        veh = train.vehicles[i]
        p = veh.type.params
        r = p["wheel_diameter"] / 2
        Q = p["mass"] * G / (2 * p["axles"])
        c = hertz(Q, r, con["rail_crown_radius"], con["youngs_modulus"], con["poisson_ratio"])
        d = dict(r=r, J_eq=p["wheelset_inertia"] + p["gear_ratio"] ** 2 * p["rotor_inertia"],
                 m_eq=p["mass"] * (1 + p["rotating_mass_factor"]), Q=Q,
                 F_max=p["max_tractive_effort"], P_max=p["traction_power"],
                 F_ed=p["ed_brake_effort"], P_ed=p["ed_brake_power"],
                 v_ed1=p["ed_fade_low"], v_ed2=p["ed_fade_high"], a=c.a, b=c.b,
                 c11=kalker_c11(c.a / c.b), G=con["shear_modulus"], mu0=adh["mu0"],
                 A_p=adh["A"], B_p=adh["B"], kA=adh["kA"], kS=adh["kS"],
                 V_min=con["creep_speed_floor"], remote=1.0 if veh.role == "remote" else 0.0)
        cols.append([d[n] for n in Locomotive.RUNTIME])
    return np.array(cols).T.reshape(len(Locomotive.RUNTIME), len(train.locos))


def track_table(train: Train, cap: int) -> np.ndarray:
    tr = train.track
    sec = sorted(tr.gradient)
    s_i, d_i = [-1e9], [sec[0][1]]
    for (s0, g0), (s1, g1) in zip(sec, sec[1:]):
        s_i.append(s1)
        d_i.append(g1 - g0)
    s_c, d_c = [], []
    for a, b, R in tr.curves:
        w = curve_resistance(R, tr.curve_law)
        s_c += [a, b]
        d_c += [w, -w]
    for arr_s, arr_d, what in ((s_i, d_i, "gradient"), (s_c, d_c, "curve")):
        if len(arr_s) > cap:
            raise ValueError(f"track {what} table has {len(arr_s)} entries, capacity {cap}")
        arr_s += [0.0] * (cap - len(arr_s))
        arr_d += [0.0] * (cap - len(arr_d))
    return np.array(s_i + d_i + s_c + d_c)


NO_LIMIT = 1e3  # [m/s]: no speed limit


def limit_table(train: Train, cap: int) -> np.ndarray:
    """Section starts and changes of the line speed limit (first entry from -inf)."""
    sec = sorted(train.track.speed_limits) or [(0.0, NO_LIMIT)]
    s, d = [-1e9], [sec[0][1]]
    for (s0, v0), (s1, v1) in zip(sec, sec[1:]):
        s.append(s1)
        d.append(v1 - v0)
    if len(s) > cap:
        raise ValueError(f"{len(s)} speed-limit sections, capacity {cap}")
    return np.array(s + [0.0] * (cap - len(s)) + d + [0.0] * (cap - len(d)))


def step_table(times, columns, cap: int, what: str) -> np.ndarray:
    """Times and per-column *changes* of piecewise-constant commands, padded to ``cap``.

    The kernels evaluate ``sum_j change_j H(t - t_j)``, so each column holds the jump at
    each event; padding entries have zero change.
    """
    if len(times) > cap:
        raise ValueError(f"{len(times)} {what}, capacity {cap}")
    pad = [0.0] * (cap - len(times))
    out = list(times) + pad
    for col in columns:
        col = list(col)
        out += [b - a for a, b in zip([0.0] + col[:-1], col)] + pad
    return np.array(out)


def brake_table(train: Train, cap: int) -> np.ndarray:
    ev = sorted(train.manoeuvre.brake_events)
    return step_table([t for t, _ in ev], [[r for _, r in ev]], cap, "brake events")


def loco_selection(train: Train) -> np.ndarray:
    """0/1 matrix (vehicles x locomotives) placing the locomotives: runtime data."""
    sel = np.zeros((len(train.vehicles), len(train.locos)))
    for j, i in enumerate(train.locos):
        sel[i, j] = 1.0
    return sel


def profile_table(train: Train, cap: int, scale: float) -> np.ndarray:
    """(t, v_ref, u_ff) columns.  In speed-tracking mode each segment of v_ref gets the
    feed-forward ``scale * dv_ref/dt``, held constant over the segment (points doubled at
    the joints 1 ms apart so the interpolation does not blend slopes)."""
    pr = sorted(train.manoeuvre.profile)
    if train.manoeuvre.pid:
        out = []
        for (t0, v0, _), (t1, v1, _) in zip(pr, pr[1:]):
            ff = scale * (v1 - v0) / (t1 - t0) if t1 > t0 else 0.0
            out += [(t0, v0, ff), (max(t0, t1 - 1e-3), v0 + (v1 - v0) * max(0.0, 1 - 1e-3 / max(t1 - t0, 1e-3)), ff)]
        out.append((pr[-1][0], pr[-1][1], 0.0))
        pr = out
    if len(pr) > cap:
        raise ValueError(f"{len(pr)} profile points, capacity {cap}")
    pr = pr + [pr[-1]] * (cap - len(pr))
    a = np.array(pr, dtype=float)
    return np.concatenate([a[:, 0], a[:, 1], a[:, 2]])


def initial_positions(train: Train) -> np.ndarray:
    """Vehicle centre positions at t = 0 [m]: couplings at rest deflection."""
    x = np.zeros(len(train.vehicles))
    x[0] = train.track.head_position - train.vehicles[0].length / 2
    for i, c in enumerate(train.couplers):
        d0 = COUPLERS[c.kind].rest_deflection(dict(c.params))
        x[i + 1] = x[i] - 0.5 * (train.vehicles[i].length + train.vehicles[i + 1].length) - d0
    return x


def pack(model: Model, train: Train, cat: Catalogue) -> tuple[np.ndarray, np.ndarray]:
    """(S0, P) for ``train`` on ``model`` (whose structure must match)."""
    if train.structure() != model.structure:
        raise ValueError("train structure does not match the model")
    N, nL = len(train.vehicles), len(train.locos)
    off = train.centre_offsets()
    m = train.manoeuvre
    speed = "emergency" if m.emergency else "service"
    sources = [(off[train.lead], 0.0)] + [(off[i], train.vehicles[i].radio_delay)
                                          for i in train.locos if train.vehicles[i].role == "remote"]
    delays = signal_delays(off, sources, cat.brake[f"signal_speed_{speed}"])
    dist = signal_delays(off, [(s, 0.0) for s, _ in sources], 1.0)
    sel = loco_selection(train)
    lead = np.zeros(N)
    lead[train.lead] = 1.0
    tc = train.tables
    veh = vehicle_vector(train, cat, delays, dist)
    locos = loco_vector(train, cat)
    F_tot = float(np.sum(locos[Locomotive.RUNTIME.index("F_max"), :])) if nL else 1.0
    scale = float(np.sum(1.0 / veh[Vehicle.RUNTIME.index("inv_m_eq"), :])) / F_tot
    L = np.array([v.length for v in train.vehicles])
    values = {"veh": veh, "loco": locos,
              "sel": sel, "selT": sel.T, "lead": lead, "gap0": 0.5 * (L[:-1] + L[1:]), "track": track_table(train, tc.track),
              "brake": brake_table(train, tc.brake_events),
              "driver": np.array([1.0 if m.pid else 0.0, m.kp, m.ki, scale]),
              "profile": profile_table(train, tc.profile, scale),
              "limits": limit_table(train, tc.limits),
              "p_bc_ext": np.zeros(N), "p_bp_ext": np.zeros(N)}
    S_pneu = None
    if model.pneu is not None:
        from .pneumatic import pack_pneumatics
        S_pneu, values["pneu"] = pack_pneumatics(model.pneu, train, cat)
    for k in model.kinds:
        idx = model.groups[k]
        values[f"cp_{k}"] = np.array([COUPLERS[k].pack(dict(train.couplers[i].params)) for i in idx]).T
    P = model.params.pack(values)
    v0 = [m.initial_speed if v.initial_speed is None else v.initial_speed for v in train.vehicles]
    S = {"x": initial_positions(train), "v": np.array(v0), "p_bc": np.zeros(N), "bp_drop": np.zeros(N),
         "slip": np.zeros((N_AXLES, nL)), "I": np.zeros(1)}
    for k in model.kinds:
        b = model.states.blocks.get(f"cs_{k}")
        if b is not None:
            S[f"cs_{k}"] = np.zeros((b.rows, b.cols))
    if S_pneu is not None:
        S["pneu"] = S_pneu
    return model.states.pack(S), P


__all__ = ["pack", "curve_resistance", "initial_positions", "loco_selection", "step_table"]
