"""The route NLP of one problem's structure (:class:`_Transcription`): the trapezoidal
collocation of the quasi-static train over the nodes, its decisions, parameters and
constraints (each one Layout), their bounds, the first guess and IPOPT's solvers."""
from __future__ import annotations

import casadi as ca
import numpy as np

from symtrain.components.vehicle import Vehicle
from symtrain.core.layout import Layout
from symtrain.model.tables import mapped
from symtrain.ocp.route.air import AIR_SETTLED, _air_reduction_function, _air_response_function
from symtrain.ocp.route.nlp import _subset, folded, nlp_functions
from symtrain.ocp.route.problem import (AIR_STEP_WEIGHT, AIR_WEIGHT, E_REF, STOP_SPEED, Hessian, QuasiStaticCorrection,
                                        RouteProblem)
from symtrain.ocp.route.quasistatic import _node_function, data_layout

MAX_ITER = 1000      # IPOPT iterations per round (about 0.02 s each on 54 vehicles in C)
# IPOPT's "acceptable" stop, for a flat energy: with most of the braking energy returned the
# energy hardly depends on when the train brakes, the limited-memory duals never settle to
# 1e-6 and IPOPT wandered along the flat directions (54 vehicles, route_5km, recovery 1: the
# objective within 0.05 % after 50 iterations, 3112 in all, 265 s).  It stops once 10
# iterates in a row are feasible to 1e-4 (the scaled defects and limits) with complementarity
# 1e-4 and the objective changing by < 1e-5 relative: 98 iterations, the same energy
# (benchmarks/bench_eco.py).  The exact playback and the correction rounds judge the plan.
FLAT_STOP = {"acceptable_tol": 0.1, "acceptable_constr_viol_tol": 1e-4, "acceptable_compl_inf_tol": 1e-4,
             "acceptable_obj_change_tol": 1e-5, "acceptable_iter": 10}
T_MIN_FRACTION = 0.3  # with a time weight the run time is free down to this fraction of the arrival
S_SCALE, V_SCALE = 1e3, 10.0    # [m], [m/s]: the NLP's position and speed decisions are per these
P_SCALE = 1e6       # [W] the NLP's traction-power decisions (recovery < 1) are per this


class _Transcription:
    """The NLP of one problem's structure; the vehicle data and the modifiers are its
    parameters, so every correction round reuses it."""

    def __init__(self, prob: RouteProblem, m: QuasiStaticCorrection, model, tr, data):
        self.prob, self.method = prob, m
        G, self.names = prob.group_matrix()
        self.G = G
        nG, N, K, M = G.shape[1], model.N, m.nodes, m.knots
        nC = N - 1
        free = prob.time_weight > 0
        # nodes and knots evenly spaced over the run time T (fixed at the arrival time, or a
        # decision in [T_MIN_FRACTION, 1] x arrival with a time weight): the interpolation
        # weights do not depend on T
        tn, tkn = np.linspace(0, 1, K + 1), np.linspace(0, 1, M)
        W = np.array([_interpolation_row(tkn, tt) for tt in tn])
        self.tn, self.tkn = tn, tkn
        self.W = W
        # the air-brake levels, one per knot interval, and the window of knots whose steps
        # have not settled at a node (the settled ones add up to the window's base level)
        nA = M - 1 if prob.air_brake else 0
        self.window = _air_window(prob, model, data, M) if nA else 0
        # the decision vector (one definition): commands at the knots, air-brake levels,
        # scaled positions and speeds at the nodes, run time / arrival
        # and, when the ED brake returns less than all its energy, each locomotive's traction
        # power at each node (>= 0 and >= its power: its positive part at the optimum, exact
        # where a rounded max(P, 0) made the NLP stiff)
        split = prob.recovery < 1             # the traction power counts apart from the ED brake's
        nL = model.nL if split else 0
        self.x_layout = Layout([("U", nG, M), ("A", nA, 1), ("s", 1, K + 1), ("v", 1, K + 1), ("T", 1, 1),
                                ("Pp", nL, K + 1)])
        fn = folded(_node_function(model, tr, G, bool(nA)), "data", data)
        # what the NLP needs of each node, and what only the report needs (the coupler forces
        # one by one, the brake force), so the oracle and its derivatives carry only the former
        outs = ("a", "g_T", "g_C", "power", "v_lim", "adh_margin") + (("loco_power",) if split else ())
        node = mapped(_subset(fn, outs), "route_nodes", K + 1, ("lim",))
        node_report = mapped(_subset(fn, ("F", "F_air")), "route_report", K + 1, ("lim",))
        U = ca.MX.sym("U", nG, M)
        A = ca.MX.sym("A", nA)
        sn, vn = ca.MX.sym("s", 1, K + 1), ca.MX.sym("v", 1, K + 1)      # scaled decisions
        Tn = ca.MX.sym("T")                                              # run time / arrival
        Pp = ca.MX.sym("Pp", nL, K + 1)                                  # traction power / P_SCALE
        T = prob.arrival * Tn
        s, v = S_SCALE * sn, V_SCALE * vn
        dT, dC = ca.MX.sym("dT", nC, K + 1), ca.MX.sym("dC", nC, K + 1)
        dv, ds = ca.MX.sym("dv", 1, K + 1), ca.MX.sym("ds")
        stop = ca.MX.sym("stop", 1, K + 1)            # 1 at the nodes where the plan is at rest
        s0 = ca.MX.sym("s0")
        # timetable windows: each position [m from the start] and the interpolation of the node
        # positions at its earliest and latest time (data: the structure is their number)
        nw = len(prob.windows)
        win_x, win_lo, win_hi = ca.MX.sym("win_x", nw), ca.MX.sym("win_lo", nw, K + 1), ca.MX.sym("win_hi", nw, K + 1)
        Un = ca.mtimes(U, ca.sparsify(ca.DM(W.T)))          # (nG, K+1); two knots per node
        lim = ca.MX.sym("lim", 3)
        args = {"s": s, "v": v, "U": Un, "dT": dT, "dC": dC, "lim": lim}
        nphi = (self.window, N * (K + 1)) if nA and not free else (0, 1)
        phi_f, phi_r = ca.MX.sym("phi_fill", *nphi), ca.MX.sym("phi_release", *nphi)
        self.phi = {"phi_fill": np.zeros(nphi), "phi_release": np.zeros(nphi)}
        if nA:
            sel, age = _air_selection(tn, tkn, self.window)
            # the vehicles' responses to each node's window of steps, from the steps' ages:
            # numbers when the run time is fixed (NLP parameters: computed once, nothing to
            # differentiate), else functions of T; the reductions they give, linear in the
            # levels but for the application/release split, per node and vehicle
            nW = self.window
            resp = mapped(folded(_air_response_function(data_layout(model), nW), "data", data), "air_responses",
                          K + 1, ())
            if free:
                phi = resp(age=T * ca.DM(age))
                phi_f, phi_r = phi["phi_fill"], phi["phi_release"]
            else:
                self.phi = {name: np.array(r) for name, r in resp(age=prob.arrival * age).items()}
            L = ca.reshape(ca.mtimes(sel, A), nW + 1, K + 1)
            red = mapped(_air_reduction_function(nW, N, prob.catalogue.brake["full_service_reduction"], free),
                         "air_reductions", K + 1, ())
            args["reduction"] = red(A=L, phi_fill=phi_f, phi_release=phi_r)["reduction"]
        qs, report = node(**args), node_report(**args)
        a, pw, F = qs["a"], qs["power"], report["F"]
        h = T / K
        if split:   # traction - recovery x ED brake = recovery x power + (1 - recovery) x traction
            pw = prob.recovery * pw + (1.0 - prob.recovery) * P_SCALE * ca.sum1(Pp)
        defect = ca.vertcat(s[1:] - s[:-1] - 0.5 * h * (v[1:] + v[:-1]),
                            v[1:] - v[:-1] - 0.5 * h * (a[1:] + a[:-1]))
        E = 0.5 * h * (ca.sum2(pw[:-1]) + ca.sum2(pw[1:]))
        dU = U[:, 1:] - U[:, :-1]
        dA = ca.sumsqr(A[1:] - A[:-1]) if nA > 1 else 0.0
        # a correction round stays near the previous round's commands (a proximal term,
        # W_PROX; 0 in the first round): with a flat energy (most of the braking energy
        # returned) the plan otherwise moves between rounds faster than the modifiers follow
        U_prev, w_prox = ca.MX.sym("U_prev", nG, M), ca.MX.sym("w_prox")
        f = (E / E_REF + m.w_du * ca.sumsqr(dU) + AIR_STEP_WEIGHT * dA + w_prox * ca.sumsqr(U - U_prev)
             + prob.time_weight * Tn + AIR_WEIGHT * ca.sum1(A))
        # the constraints (:func:`_constraints`), block by block
        self.g_layout, g_bounds = _constraints(K, M, nG, model.nL, nL, nw)
        gl = self.g_layout
        g = gl.stack({"defect_s": ca.vec(defect[0, :]) / 10.0, "defect_v": ca.vec(defect[1, :]),
                      "tension": qs["g_T"], "compression": qs["g_C"], "speed": v + dv - qs["v_lim"],
                      "adhesion": ca.vec(qs["adh_margin"]) / 1e5, "rate": ca.vec(dU) / (prob.rate_max * T / (M - 1)),
                      "arrival": (s[0, -1] + ds - s0 - prob.distance) / 100.0, "rest": stop * v,
                      "traction": Pp - qs["loco_power"] / P_SCALE if split else ca.MX(nL, K + 1),
                      "win_lo": (ca.mtimes(win_lo, s.T) - s0 - win_x) / 100.0,
                      "win_hi": (ca.mtimes(win_hi, s.T) - s0 - win_x) / 100.0})
        self.lbg = gl.pack({n: np.full(b.size, g_bounds[n][0]) for n, b in gl.blocks.items()})
        self.ubg = gl.pack({n: np.full(b.size, g_bounds[n][1]) for n, b in gl.blocks.items()})
        x = self.x_layout.stack({"U": U, "A": A, "s": sn, "v": vn, "T": Tn, "Pp": Pp})
        # the parameters (one definition): the modifiers, the start position, the limits
        # (tension, compression, log-sum-exp sharpness), the stop mask and, with the air brake
        # and a fixed run time, the vehicles' brake responses (:func:`air_responses`)
        self.p_layout = Layout([("U_prev", nG, M), ("w_prox", 1, 1), ("dT", nC, K + 1), ("dC", nC, K + 1), ("dv", 1, K + 1), ("ds", 1, 1),
                                ("s0", 1, 1), ("lim", 3, 1), ("stop", 1, K + 1),
                                ("phi_fill",) + nphi, ("phi_release",) + nphi,
                                ("win_x", nw, 1), ("win_lo", nw, K + 1), ("win_hi", nw, K + 1)])
        p = self.p_layout.stack({"U_prev": U_prev, "w_prox": w_prox, "dT": dT, "dC": dC, "dv": dv, "ds": ds, "s0": s0, "lim": lim,
                                 "stop": stop,
                                 "phi_fill": phi_f if not free else ca.MX(*nphi),
                                 "phi_release": phi_r if not free else ca.MX(*nphi),
                                 "win_x": win_x, "win_lo": win_lo, "win_hi": win_hi})
        self.shapes = dict(nG=nG, M=M, K=K, nC=nC, N=N)
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": MAX_ITER, "tol": 1e-6, "mu_strategy": "adaptive",
                 "linear_solver": "mumps", "hessian_approximation": m.hessian.value, "limited_memory_max_history": 30}
        ipopt.update(FLAT_STOP)
        # the correction rounds start from the previous round's primal-dual solution: a warm
        # start keeps IPOPT near it instead of pushing it back into the interior
        warm = dict(ipopt, warm_start_init_point="yes", warm_start_bound_push=1e-6,
                    warm_start_slack_bound_push=1e-6, warm_start_mult_bound_push=1e-6, mu_init=1e-5)
        oracle, extra, self.compiled = nlp_functions(x, p, f, g, m.hessian is Hessian.EXACT,
                                                     dense_from=gl.blocks["win_lo"].offset)   # the windows, last
        self.solver = ca.nlpsol("route", "ipopt", oracle, dict(extra, ipopt=ipopt))
        self.warm_solver = ca.nlpsol("route_warm", "ipopt", oracle, dict(extra, ipopt=warm))
        self.evaluate = ca.Function("route_plan", [x, p], [F, F - dC, E, s, v, F + dT, report["F_air"]],
                                    ["x", "p"], ["F_qs", "F_comp", "E", "s", "v", "F_tens", "F_air"])

    def bounds(self, s0: float, v0: float):
        sh, lay = self.shapes, self.x_layout
        free = self.prob.time_weight > 0
        U_lo, U_hi = np.full((sh["nG"], sh["M"]), -1.0), np.full((sh["nG"], sh["M"]), 1.0)
        U_lo[:, 0] = U_hi[:, 0] = 0.0                    # the controller starts at zero
        nA = lay.blocks["A"].size
        s_lo, s_hi = np.full(sh["K"] + 1, -np.inf), np.full(sh["K"] + 1, np.inf)
        v_lo, v_hi = np.zeros(sh["K"] + 1), np.full(sh["K"] + 1, np.inf)
        s_lo[0] = s_hi[0] = s0 / S_SCALE
        v_lo[0] = v_hi[0] = v0 / V_SCALE
        nP = lay.blocks["Pp"].size
        lbx = lay.pack({"U": U_lo, "A": np.zeros(nA), "s": s_lo, "v": v_lo, "T": T_MIN_FRACTION if free else 1.0,
                        "Pp": np.zeros(nP)})
        ubx = lay.pack({"U": U_hi, "A": np.ones(nA), "s": s_hi, "v": v_hi, "T": 1.0, "Pp": np.full(nP, np.inf)})
        return lbx, ubx

    def guess(self, U, s, v) -> np.ndarray:
        """The decision vector of commands ``U`` (groups x knots), node positions and speeds
        [m, m/s], no air brake, the run time at the arrival."""
        return self.x_layout.pack({"U": U, "A": np.zeros(self.x_layout.blocks["A"].size),
                                   "s": s / S_SCALE, "v": v / V_SCALE, "T": 1.0,
                                   "Pp": np.zeros(self.x_layout.blocks["Pp"].size)})

    def window_data(self) -> dict:
        """The timetable windows as NLP parameters: positions, and the rows interpolating the
        node positions linearly in time at each earliest and latest time."""
        K1, T = len(self.tn), self.prob.arrival
        rows = {"win_lo": np.zeros((len(self.prob.windows), K1)), "win_hi": np.zeros((len(self.prob.windows), K1))}
        for j, (_, lo, hi) in enumerate(self.prob.windows):
            for key, t in (("win_lo", lo), ("win_hi", hi)):
                rows[key][j] = _interpolation_row(T * self.tn, t)
        return dict(rows, win_x=np.array([w[0] for w in self.prob.windows]))

    def unpack(self, x):
        """(commands (groups x knots), air-brake levels [x full service], node positions [m],
        node speeds [m/s], run time [s]) of the decision vector ``x``."""
        lay, x = self.x_layout, np.asarray(x).ravel()
        U = lay.unpack(x, "U").reshape(self.shapes["nG"], self.shapes["M"], order="F")
        # the air-brake levels clipped to their bounds (IPOPT relaxes them by ~1e-8)
        return (U, np.clip(lay.unpack(x, "A"), 0.0, 1.0), S_SCALE * lay.unpack(x, "s"), V_SCALE * lay.unpack(x, "v"),
                self.prob.arrival * float(lay.unpack(x, "T")[0]))


def _constraints(K: int, M: int, nG: int, nL: int, nP: int, nw: int):
    """The NLP's constraints g, one definition of their order (their multipliers' too):
    ``(layout, bounds)``, ``bounds`` the ``(lower, upper)`` of each block by name; for ``K``
    segments, ``M`` knots, ``nG`` command groups, ``nL`` locomotives (``nP`` with their
    traction power a decision: recovery < 1) and ``nw`` timetable windows.  Every coupler at
    every node is aggregated per node by a log-sum-exp over the couplers (conservative: >=
    the largest, by at most log(nC)/rho of the limit).  The windows' rows come last: each
    depends on every node position, so they are differentiated apart (:func:`nlp_functions`)."""
    inf, K1 = np.inf, K + 1
    table = [   # name, rows, columns, lower, upper bound, what
        ("defect_s", K, 1, 0.0, 0.0, "trapezoidal defect of the positions per segment [10 m]"),
        ("defect_v", K, 1, 0.0, 0.0, "trapezoidal defect of the speeds per segment [m/s]"),
        ("tension", 1, K1, -inf, 0.0, "per node: log-sum-exp over the couplers of (F + dT) / T_max - 1"),
        ("compression", 1, K1, -inf, 0.0, "per node: log-sum-exp over the couplers of (dC - F) / C_max - 1"),
        ("speed", 1, K1, -inf, 0.0, "per node: v + dv - v_lim [m/s], the line speed along the train"),
        ("adhesion", nL * K1, 1, 0.0, inf, "each locomotive's adhesion limit - |F_dem| [1e5 N], node by node"),
        ("rate", nG * (M - 1), 1, -1.0, 1.0, "each group's command change per rate_max x the knot spacing"),
        ("arrival", 1, 1, 0.0, 0.0, "the last node's position + ds - start - distance [100 m]"),
        ("rest", 1, K1, -inf, STOP_SPEED, "per node: the stop mask x v [m/s] (at rest where it is 1)"),
        ("traction", nP, K1, 0.0, inf, "each locomotive's traction power decision - its power [P_SCALE]"),
        ("win_lo", nw, 1, -inf, 0.0, "each window: the head position at its earliest time - its position [100 m]"),
        ("win_hi", nw, 1, 0.0, inf, "each window: the head position at its latest time - its position [100 m]")]
    return (Layout([(name, r, c, {"doc": doc}) for name, r, c, _, _, doc in table]),
            {name: (lo, hi) for name, _, _, lo, hi, _ in table})


def _interpolation_row(t_nodes, t: float) -> np.ndarray:
    """Weights of the nodes (times ``t_nodes``) that interpolate a node quantity linearly at ``t``
    (the knots' commands at the nodes, the node positions at a window's times)."""
    w = np.zeros(len(t_nodes))
    j = min(max(int(np.searchsorted(t_nodes, t, side="right")) - 1, 0), len(t_nodes) - 2)
    a = (t - t_nodes[j]) / (t_nodes[j + 1] - t_nodes[j])
    w[j], w[j + 1] = 1.0 - a, a
    return w


def _air_window(prob: RouteProblem, model, data, M: int) -> int:
    """How many knots back an air-brake step still matters at a node: the latest signal
    arrival plus :data:`AIR_SETTLED` of the longest brake time constant (pipe, filling,
    release), in knot spacings at the shortest run time."""
    veh = data_layout(model).unpack(data, "veh").reshape(len(Vehicle.RUNTIME), model.N, order="F")
    row = dict(zip(Vehicle.RUNTIME, veh))
    tau = max(float(np.max(1.0 / row[k])) for k in ("inv_tau_bp", "inv_tau_fill", "inv_tau_rel"))
    settle = float(np.max(row["t_signal"])) + AIR_SETTLED * tau
    spacing = (T_MIN_FRACTION if prob.time_weight > 0 else 1.0) * prob.arrival / (M - 1)
    return int(min(M - 1, np.ceil(settle / spacing) + 1))


def _air_selection(tn, tkn, window: int):
    """Per node: which air-brake levels (one per knot interval, constant from its knot on)
    its window sees — a sparse selection ((window + 1) (nodes) x levels; before the first
    knot, level 0) — and each window step's age in run times ((window) x nodes)."""
    M, K1 = len(tkn), len(tn)
    rows, cols = [], []
    age = np.zeros((window, K1))
    for k, tt in enumerate(tn):
        m = min(int(np.searchsorted(tkn, tt, side="right")) - 1, M - 2)
        for i in range(window + 1):
            j = m - window + i
            if j >= 0:
                rows.append(k * (window + 1) + i)
                cols.append(j)
            if i and j >= 0:
                age[i - 1, k] = tt - tkn[j]
    sel = ca.DM(ca.Sparsity.triplet((window + 1) * K1, M - 1, rows, cols), 1.0)
    return sel, age
