"""The plan's quasi-static train: every vehicle at the same speed, each with its own
resistance, gradient and curve force, the coupler forces those that transmit the common
acceleration (:func:`_node_function`); its runtime data (:func:`data_layout`,
:func:`route_data`) with the locomotives' adhesion limits."""
from __future__ import annotations

import casadi as ca
import numpy as np

from symtrain.components._law import Law
from symtrain.components.brake import BRAKE_EVENTS
from symtrain.components.locomotive import N_AXLES, Locomotive, pwl_time
from symtrain.components.vehicle import Vehicle
from symtrain.core.layout import Layout
from symtrain.core.options import Smoothing
from symtrain.model import model_for, pack
from symtrain.ocp.driving import group_matrix
from symtrain.ocp.route.air import air_distributor
from symtrain.ocp.route.nlp import _ks
from symtrain.ocp.route.track import LIMIT_LEAD, LIMIT_SHARPNESS, _speed_limit
from symtrain.ocp.sensitivity import smooth_train

SPEED_EPS = 0.05     # [m/s] sign(v) smoothing of the Coulomb resistances in the plan
ADH_SPEEDS = np.linspace(0.0, 40.0, 21)     # [m/s] knots of the adhesion-limit table
ADH_SLIPS = np.geomspace(1e-3, 3.0, 60)      # [m/s] slip velocities searched for the peak


def adhesion_limits(model, tr, P) -> np.ndarray:
    """(locomotives x speeds) largest creep force of each locomotive [N] at the speeds
    ``ADH_SPEEDS``: the peak over slip of the same Polach law the simulator uses."""
    law = Law(tr.simulation.smoothing.law_for("locomotive"))
    w, v = ca.SX.sym("w"), ca.SX.sym("v")
    q = ca.SX.sym("q", len(Locomotive.RUNTIME))
    f = ca.Function("axle", [w, v, q], [4 * Locomotive.axle_force(law, w, v, dict(zip(Locomotive.RUNTIME, ca.vertsplit(q))))])
    loco = np.array(model.params.sym(ca.DM(P), "loco"))
    out = np.empty((model.nL, len(ADH_SPEEDS)))
    W, V = np.meshgrid(ADH_SLIPS, ADH_SPEEDS)
    fm = f.map(W.size)
    for l in range(model.nL):
        F = np.array(fm(W.ravel(), V.ravel(), np.tile(loco[:, l:l + 1], (1, W.size)))).reshape(W.shape)
        out[l] = F.max(axis=1)
    return out


def data_layout(model) -> Layout:
    """The runtime data of the plan's node function (one definition): the vehicles' and
    locomotives' runtime blocks, the locomotive placement, the track and speed-limit
    tables, each vehicle's offset behind the head [m] and the adhesion-limit table [N]."""
    P = model.params.blocks
    return Layout([(n, P[n].rows, P[n].cols) for n in ("veh", "loco", "sel", "track", "limits")]
                  + [("off", model.N, 1), ("adh", model.nL, len(ADH_SPEEDS))])


def route_data(model, tr, P, off) -> np.ndarray:
    """The numbers of :func:`data_layout` for the train ``tr`` with runtime vector ``P``."""
    lay = data_layout(model)
    P = np.asarray(P).ravel()
    vals = {n: model.params.unpack(P, n).reshape(lay.blocks[n].rows, lay.blocks[n].cols, order="F")
            for n in ("veh", "loco", "sel", "track", "limits")}
    return lay.pack(dict(vals, off=off, adh=adhesion_limits(model, tr, P)))


def _node_function(model, tr, G, air: bool = False) -> ca.Function:
    """``qs(s, v, U_g, dT, dC, lim, data[, reduction]) -> (a, F[nC], g_T, g_C, power,
    loco_power[nL], v_lim, adh[nL], F_air)`` of the quasi-static train (``power``: at the
    rims, < 0 in ED braking; ``loco_power``: each locomotive's); ``data`` (:func:`data_layout`) holds every
    number of the train and the track (the transcription folds them in: :func:`folded`).
    ``g_T``, ``g_C``: the log-sum-exp over the couplers of the corrected forces against the
    limits ``lim = (T_max, C_max, rho)`` (<= 0).  With ``air``, the brake-pipe reduction
    each distributor has followed (:func:`air_reduction`, (1, N) [Pa]) sets the cylinder
    pressures (:func:`air_distributor`); ``F_air`` [N]: the train's total brake-block force."""
    law = Law(tr.simulation.smoothing.law_for("vehicle"))
    llaw = Law(tr.simulation.smoothing.law_for("locomotive"))
    tc = model.structure.tables
    N, nL = model.N, model.nL
    s, v = ca.SX.sym("s"), ca.SX.sym("v")
    Ug = ca.SX.sym("U", G.shape[1])
    lay = data_layout(model)
    data = ca.SX.sym("data", lay.size)
    pb = {n: lay.sym(data, n) for n in lay.blocks}
    off = pb["off"]
    slow = Vehicle.slow(law, tc.track, tc.brake_events)
    zero = ca.SX.zeros(1, N)
    veh = pb["veh"]
    q = dict(zip(Vehicle.RUNTIME, ca.vertsplit(veh)))     # rows: (1, N) each
    extra_in = []
    if air:
        reduction = ca.SX.sym("reduction", 1, N)
        p_bc = air_distributor(reduction, q)
        extra_in = [reduction]
    else:
        p_bc = zero
    # the cylinder pressures are the plan's (the brake-event table has no effect), whichever
    # model (empirical or pneumatic) the playback takes them from
    sl = slow.map(N, "serial")(x=(s - off).T, v=v * ca.SX.ones(1, N), p_bc=p_bc, bp_drop=zero,
                               p_bc_ext=p_bc, p=veh, t=0, h=1e-3, track=ca.repmat(pb["track"], 1, N),
                               brake=ca.SX.zeros(BRAKE_EVENTS.size(tc.brake_events), N))
    sgn = v / ca.sqrt(v * v + SPEED_EPS ** 2)
    # the Davis B, C terms: the vehicle's own law (exact: the plan's speed is >= 0; with the
    # simulator's |v| the sum is the same number to the last bit)
    running = -Vehicle.resisted(Law(Smoothing())).map(N, "serial")(F=zero, v=v * ca.SX.ones(1, N), p=veh)["F_net"]
    R = (running + sl["F_grade"] + sl["F_coulomb"] * sgn).T
    u_l = ca.mtimes(ca.DM(G), Ug)
    loco = pb["loco"]
    ql = dict(zip(Locomotive.RUNTIME, ca.vertsplit(loco)))       # rows: (1, nL) each
    # the body's equivalent mass, plus the wheelsets' and motors' rotation on a locomotive
    # (it turns with the speed at the quasi-static, creep-free limit)
    m_eq = (1.0 / q["inv_m_eq"]).T + ca.mtimes(pb["sel"], (N_AXLES * ql["J_eq"] / ql["r"] ** 2).T)
    F_dem = ca.vertcat(*[Locomotive.demand(llaw, u_l[l], v, dict(zip(Locomotive.RUNTIME, ca.vertsplit(loco[:, l]))))
                         for l in range(nL)])
    exact = Law(Smoothing())        # the table's knots are numbers: plain linear interpolation
    margin = ca.vertcat(*[pwl_time(exact, v, ca.DM(ADH_SPEEDS), pb["adh"][l, :].T, len(ADH_SPEEDS)) - ca.fabs(F_dem[l])
                          for l in range(nL)])
    P_l = F_dem * v                                # (nL, 1) [W] at the rims, < 0 braking
    T = ca.mtimes(pb["sel"], F_dem)                # (N, 1) tractive force per vehicle
    a = ca.sum1(T - R) / ca.sum1(m_eq)
    net = T - R - m_eq * a
    F = ca.cumsum(net)[:N - 1]
    cap = tc.limits
    # the line speed at the head (seen LIMIT_LEAD early), at every vehicle and at the rear
    # (LIMIT_LEAD late): a restriction shorter than the train holds while any vehicle is in it
    pos = ca.vertcat(s + LIMIT_LEAD, s - off, s - off[N - 1] - LIMIT_LEAD)
    v_lim = -_ks(-_speed_limit(law, pos, pb["limits"], cap), LIMIT_SHARPNESS)
    dT, dC, lim = ca.SX.sym("dT", N - 1), ca.SX.sym("dC", N - 1), ca.SX.sym("lim", 3)
    gT = _ks((F + dT) / lim[0] - 1, lim[2])
    gC = _ks((dC - F) / lim[1] - 1, lim[2])
    return ca.Function("route_node", [s, v, Ug, dT, dC, lim, data] + extra_in,
                       [a, F, gT, gC, ca.sum1(P_l), P_l, v_lim, margin, ca.sum2(sl["F_B"])],
                       ["s", "v", "U", "dT", "dC", "lim", "data"] + (["reduction"] if air else []),
                       ["a", "F", "g_T", "g_C", "power", "loco_power", "v_lim", "adh_margin", "F_air"])


def quasi_static_forces(train, catalogue, s: float, v: float, u, groups: str = "single") -> dict:
    """The quasi-static train at head position ``s`` [m], speed ``v`` [m/s] and group
    commands ``u``: its acceleration ``a`` [m/s^2] and coupler forces ``F`` [N] (tension
    positive), with the train file's data and smooth laws — the plan's model, for checks."""
    tr = smooth_train(train)
    model = model_for(tr.structure())
    S0, P0 = pack(model, tr, catalogue)
    x0 = np.asarray(S0[model.states.blocks["x"].slice()]).ravel()
    G, _ = group_matrix(tr, groups)
    f = _node_function(model, tr, G)
    r = f(s=s, v=v, U=np.atleast_1d(u), dT=0, dC=0, lim=[1, 1, 1], data=route_data(model, tr, P0, x0[int(tr.lead)] - x0))
    return {"a": float(r["a"]), "F": np.array(r["F"]).ravel()}
