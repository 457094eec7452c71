"""Driving a route: from standstill to a stop ``distance`` metres on at a given arrival
time, least energy, in-train force limits along the whole trajectory.

**Problem** (:class:`RouteProblem`, a description only).  The route is the train file's
track: gradients and curves along the distance, line speed limits.  Decisions: one
command per locomotive group (``"distributed"``: the lead group and each radio-remote
locomotive; ``"single"``: one for all), piecewise linear between ``knots`` evenly spaced
in time, so the command rate is a bound on knot differences and the command is
continuous (what a driver's controller or a distributed-power link applies).

.. math::

    \\min_{U, T} \\; \\frac{E}{E_{ref}} + w_{du} \\sum_k |U_{k+1} - U_k|^2 + w_T \\frac{T}{T_{arr}},
    \\qquad E = \\int_0^T \\sum_l F_{dem,l}\\, v \\, dt

(``time_weight`` :math:`w_T = 0`, the default: least energy with the run time :math:`T`
fixed at the arrival time :math:`T_{arr}`; :math:`w_T > 0`: a weighted mix of energy and
time, :math:`T` free in :math:`[0.3, 1]\\, T_{arr}`, the arrival then being the latest)

subject to: the head ``distance`` on and at rest at ``T``; for every coupler and every
collocation node ``-C_max <= F_c <= T_max``; ``v <= v_lim`` at the head and at the rear
(a restriction holds until the whole train has passed it); ``|F_dem,l| <=`` the adhesion
limit of locomotive ``l`` (Polach peak at the current speed); ``|U_{k+1} - U_k| <=
rate_max dt_k``; ``-1 <= U <= 1``; the first knot at 0 (the train stands, the controller
is at zero).  The tractive and ED-brake curves (power limit) are the locomotive's.

**Transcription** (:func:`quasi_static`).  A 5 km route is ~10^5 steps of the coupler
dynamics; one simulation of the reference train takes about a second, its derivatives
with respect to every command tens of seconds, so shooting on the full model cannot give
an answer in minutes.  The route is therefore planned on the train's **quasi-static
model** — every vehicle at the same speed, each vehicle's resistance, gradient and curve
force at its own position along the track (the same component laws as the simulator:
:meth:`Vehicle.slow` for the gradient, curve and Coulomb resistances, the Davis terms, the
locomotive's :meth:`Locomotive.demand`), the coupler forces the algebraic ones that
transmit the common acceleration:

.. math::

    a = \\frac{\\sum_j (T_j - R_j)}{\\sum_j m_{eq,j}}, \\qquad
    F_c = \\sum_{j \\le c} (T_j - R_j - m_{eq,j} a) + \\Delta_{c}(t)

— and corrected by what the **full dynamic model with the exact laws** does with the
plan (modifier adaptation): the plan is played back through the compiled stepping library,
the excess of each coupler's played-back force envelope over its quasi-static force in
the neighbourhood of each node (slack run-out, the draft gears, the oscillations a command
change excites) becomes the modifier :math:`\\Delta_c(t_k)` (tension and compression
separately), likewise the speed and the arrival position, and the NLP is solved again
with these as parameters — until the playback's force peaks and arrival agree with the
plan's within ``tolerance``.  At convergence the played-back exact trajectory is the one
the constraints were imposed on: its peaks are within the limits by construction.  The
collocation is trapezoidal on ``nodes`` segments; the NLP (sparse) is
CasADi's (the node function SX with the train's data folded in, mapped over the nodes),
solved by IPOPT with a limited-memory Hessian by default.

**Verified** by the playback itself (:class:`RouteSolution` reports plan vs. exact), and
compared with the PID driver following a timetable speed profile on the same route
(:func:`pid_reference`).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symtrain.codegen.cache import Bundle, CompilerMissing, compile_bundle
from symtrain.components._law import Law
from symtrain.core import limits
from symtrain.core.layout import Layout
from symtrain.core.options import CompileOptions, Smoothing
from symtrain.components.locomotive import MAX_STABLE_STEP, N_AXLES, Locomotive, pwl_time
from symtrain.components.vehicle import Vehicle
from symtrain.model import model_for, pack
from symtrain.model.tables import mapped
from symtrain.ocp.driving import group_matrix, play_commands
from symtrain.ocp.sensitivity import smooth_train

E_REF = 1e8          # [J] energy scale of the objective (~28 kWh)
SPEED_EPS = 0.05     # [m/s] sign(v) smoothing of the Coulomb resistances in the plan
LIMIT_BLEND = 5.0    # [m] width of the speed-limit steps in the plan
LIMIT_LEAD = 15.0    # [m] the plan sees a restriction this much earlier (and later at the rear)
EXPAND = False       # the NLP as MX over the mapped node function: expanding it to SX took 87 s to build
STOP_SPEED = 0.05    # [m/s] "at rest" at the arrival
MAX_ITER = 1000      # IPOPT iterations per round (about 0.02 s each on 54 vehicles in C)
T_MIN_FRACTION = 0.3  # with a time weight the run time is free down to this fraction of the arrival
S_SCALE, V_SCALE = 1e3, 10.0    # [m], [m/s]: the NLP's position and speed decisions are per these


@dataclass(frozen=True)
class RouteProblem:
    """Least-energy run to a stop ``distance`` [m] on at ``arrival`` [s] (module docstring).

    ``knots``: command knots (piecewise-linear commands); ``nodes``: collocation segments;
    ``rate_max`` [1/s]; ``w_du``: weight of the command changes; ``step``: the playback
    step of the exact model [s]; ``corrections``: at most this many playback/modifier
    rounds; ``tolerance``: relative agreement of plan and playback that ends them; ``rho``: sharpness
    of the log-sum-exp over the couplers (on F / limit); ``hessian``: IPOPT's
    ``"limited-memory"`` (default) or ``"exact"`` (the Lagrangian's Hessian, compiled like
    the other NLP functions: on 10 vehicles 93 iterations and 0.5 s of solve against 231
    and 1.2 s, but its symbolic construction and build grow fast with the train: on 54
    vehicles it had not finished building after 90 s, when it was stopped, while the whole
    limited-memory route solves in about 17 s).
    """

    train: object
    catalogue: object
    distance: float
    arrival: float
    tension_max: float = 400e3
    compression_max: float = 400e3
    groups: str = "distributed"
    knots: int = 24
    nodes: int = 240
    rate_max: float = 0.05
    w_du: float = 1.0
    step: float = 5e-3
    corrections: int = 6
    tolerance: float = 0.02
    rho: float = 400.0
    hessian: str = "limited-memory"
    time_weight: float = 0.0

    def __post_init__(self):
        tr = self.train
        if not tr.couplers or not tr.locos:
            raise ValueError(f"{tr.source}: a route problem needs a locomotive and at least one coupler")
        if self.distance <= 0 or self.arrival <= 0:
            raise ValueError("distance and arrival time must be positive")
        if self.step > MAX_STABLE_STEP:
            raise ValueError(f"playback step {self.step * 1e3:g} ms above the stable {MAX_STABLE_STEP * 1e3:g} ms")
        if not 0.0 <= self.time_weight <= 1e3:
            raise ValueError("time_weight must be between 0 and 1000")
        if self.hessian not in ("limited-memory", "exact"):
            raise ValueError("hessian must be 'limited-memory' or 'exact'")
        if self.knots < 2 or self.nodes < self.knots:
            raise ValueError("need knots >= 2 and nodes >= knots")
        if self.distance / self.arrival * 3.6 > 300:
            raise ValueError(f"{self.distance:g} m in {self.arrival:g} s is not a train run")
        steps = self.arrival / self.step
        record = steps * len(tr.couplers) * 8           # the playback keeps every step's forces
        if steps > limits.MAX_STEPS or record > limits.MAX_RECORD_BYTES:
            raise ValueError(f"arrival {self.arrival:g} s at {self.step * 1e3:g} ms: {steps:.3g} steps, "
                             f"{record / 2 ** 30:.3g} GiB of forces; at most {limits.MAX_RECORD_BYTES / 2 ** 30:g} GiB")

    def group_matrix(self):
        return group_matrix(self.train, self.groups)


@dataclass
class RouteSolution:
    t_knots: np.ndarray        # [s]
    u: np.ndarray              # (knots, groups) commands at the knots (linear between)
    groups: list
    t: np.ndarray              # [s] collocation nodes
    s: np.ndarray              # [m] head position (plan)
    v: np.ndarray              # [m/s] speed (plan)
    F_plan: np.ndarray         # (nodes, couplers) [N] quasi-static + modifier, tension side
    Fc_plan: np.ndarray        # (nodes, couplers) [N] compression side (negative)
    energy_plan: float         # [J]
    playback: dict             # the exact model's run (see playback_route)
    history: list              # per round: plan peaks, playback peaks, IPOPT status, seconds
    success: bool
    status: str
    iterations: int            # IPOPT iterations, all rounds
    solve_seconds: float       # IPOPT, all rounds
    playback_seconds: float    # exact playbacks, all rounds
    setup_seconds: float       # NLP build + PID guess
    limits: tuple = (1.0, 1.0)  # (tension, compression) limits [N]

    @property
    def agreement(self) -> dict:
        """Relative differences of the exact playback from the plan: tension and compression
        peaks (per limit) and the distance run (per distance)."""
        pb, last = self.playback, self.history[-1]
        return {"tension": abs(pb["F"].max() - self.F_plan.max()) / self.limits[0],
                "compression": abs(pb["F"].min() - self.Fc_plan.min()) / self.limits[1],
                "arrival": abs(last["exact_distance_m"] - last["plan_distance_m"]) / last["plan_distance_m"]}


def _speed_limit(law: Law, s, table, cap):
    """Line speed at position ``s`` from the pack's limit table, its steps blended over
    :data:`LIMIT_BLEND` metres by the (smooth) law's Heaviside."""
    starts, changes = table[:cap], table[cap:]
    return ca.dot(changes, law.step(s - starts, LIMIT_BLEND))


def _ks(x, rho):
    """Log-sum-exp of the vector ``x`` with sharpness ``rho``: >= max(x), by at most
    log(n)/rho.  Shifted by the max, which changes neither its value nor its derivative."""
    m = ca.mmax(x)
    return m + ca.log(ca.sum1(ca.exp(rho * (x - m)))) / rho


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


def _node_function(model, tr, G) -> ca.Function:
    """``qs(s, v, U_g, dT, dC, lim, data) -> (a, F[nC], g_T, g_C, power, v_lim, adh[nL])``
    of the quasi-static train; ``data`` (:func:`data_layout`) holds every number of the
    train and the track (the transcription folds them in: :func:`folded`).
    ``g_T``, ``g_C``: the log-sum-exp over the couplers of the corrected forces against the
    limits ``lim = (T_max, C_max, rho)`` (<= 0)."""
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
    # no air brake in the plan: zero cylinder pressure (the brake-event table then has no effect)
    sl = slow.map(N, "serial")(x=(s - off).T, v=v * ca.SX.ones(1, N), p_bc=zero, bp_drop=zero,
                               p_bc_ext=zero, p=veh, t=0, h=1e-3, track=ca.repmat(pb["track"], 1, N),
                               brake=ca.SX.zeros(2 * tc.brake_events, N))
    q = dict(zip(Vehicle.RUNTIME, ca.vertsplit(veh)))     # rows: (1, N) each
    sgn = v / ca.sqrt(v * v + SPEED_EPS ** 2)
    R = (q["B_run"] * v + q["C_run"] * v * ca.fabs(v) + sl["F_grade"] + sl["F_coulomb"] * sgn).T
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
    T = ca.mtimes(pb["sel"], F_dem)                # (N, 1) tractive force per vehicle
    a = ca.sum1(T - R) / ca.sum1(m_eq)
    net = T - R - m_eq * a
    F = ca.cumsum(net)[:N - 1]
    cap = tc.limits
    v_lim = ca.fmin(_speed_limit(law, s + LIMIT_LEAD, pb["limits"], cap),
                    _speed_limit(law, s - off[N - 1] - LIMIT_LEAD, pb["limits"], cap))
    dT, dC, lim = ca.SX.sym("dT", N - 1), ca.SX.sym("dC", N - 1), ca.SX.sym("lim", 3)
    gT = _ks((F + dT) / lim[0] - 1, lim[2])
    gC = _ks((dC - F) / lim[1] - 1, lim[2])
    return ca.Function("route_node", [s, v, Ug, dT, dC, lim, data],
                       [a, F, gT, gC, ca.dot(F_dem, v * ca.SX.ones(nL, 1)), v_lim, margin],
                       ["s", "v", "U", "dT", "dC", "lim", "data"],
                       ["a", "F", "g_T", "g_C", "power", "v_lim", "adh_margin"])


def folded(f: ca.Function, name: str, value) -> ca.Function:
    """The SX Function ``f`` with its input ``name`` fixed to the numbers ``value``: SX
    propagates them, so what they decide is computed once (the padding entries of the
    track tables, the train's constant masses and resistances): the route's node function
    keeps about a third of its operations, in the virtual machine and in C."""
    i = f.index_in(name)
    ins = [ca.SX.sym(n, f.sparsity_in(k)) for k, n in enumerate(f.name_in()) if k != i]
    args = ins[:i] + [ca.DM(value)] + ins[i:]
    names = [n for k, n in enumerate(f.name_in()) if k != i]
    return ca.Function(f.name(), ins, f.call(args), names, list(f.name_out()))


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


def nlp_functions(x, p, f, g, exact_hessian: bool):
    """The NLP's oracle ``(x, p) -> (f, g)`` and the derivatives IPOPT calls (objective
    gradient, constraint Jacobian with its sparsity, with ``exact_hessian`` the Lagrangian's
    Hessian), generated C through the kernel cache (keyed by their code: one build per
    problem structure, the train's numbers are parameters); returns the oracle, the
    ``nlpsol`` options that hand IPOPT the compiled derivatives, and whether they are
    compiled (without a C compiler: CasADi's virtual machine, as before)."""
    fns = [("nlp", ca.Function("nlp", [x, p], [f, g], ["x", "p"], ["f", "g"])),
           ("nlp_grad_f", ca.Function("nlp_grad_f", [x, p], [f, ca.gradient(f, x)], ["x", "p"], ["f", "grad_f_x"])),
           ("nlp_jac_g", ca.Function("nlp_jac_g", [x, p], [g, ca.jacobian(g, x)], ["x", "p"], ["g", "jac_g_x"]))]
    if exact_hessian:
        lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
        H = ca.triu(ca.hessian(lf * f + ca.dot(lg, g), x)[0])
        fns.append(("nlp_hess_l", ca.Function("nlp_hess_l", [x, p, lf, lg], [H], ["x", "p", "lam_f", "lam_g"],
                                              ["hess_gamma_x_x"])))
    base = {"print_time": False}
    try:
        # -O1: evaluated a few hundred times per solve, not per step; -O3 took 2.4x longer
        # to build the 54-vehicle route's functions (33 vs 14 s) for the same solve time
        lib = compile_bundle(Bundle("route NLP", tuple(fns)), CompileOptions().at_level("-O1"))
    except CompilerMissing:
        return fns[0][1], dict(base, expand=EXPAND), False
    ext = {role: lib.external(role) for role, _ in fns}
    opts = {"grad_f": ext["nlp_grad_f"], "jac_g": ext["nlp_jac_g"],
            # the multipliers come from IPOPT; the base class would differentiate the
            # oracle again to recompute them, which a compiled oracle does not offer
            "no_nlp_grad": True, "calc_lam_p": False, "calc_lam_x": False, "calc_f": False, "calc_g": False}
    if exact_hessian:
        opts["hess_lag"] = ext["nlp_hess_l"]
    return ext["nlp"], dict(base, **opts), True


class _Transcription:
    """The NLP of one problem's structure; the vehicle data and the modifiers are its
    parameters, so every correction round reuses it."""

    def __init__(self, prob: RouteProblem, model, tr, data):
        self.prob = prob
        G, self.names = prob.group_matrix()
        self.G = G
        nG, N, K, M = G.shape[1], model.N, prob.nodes, prob.knots
        nC = N - 1
        # nodes and knots evenly spaced over the run time T (fixed at the arrival time, or a
        # decision in [T_MIN_FRACTION, 1] x arrival with a time weight): the interpolation
        # weights do not depend on T
        tn, tkn = np.linspace(0, 1, K + 1), np.linspace(0, 1, M)
        W = np.zeros((K + 1, M))
        for k, tt in enumerate(tn):
            j = min(int(np.searchsorted(tkn, tt, side="right")) - 1, M - 2)
            w = (tt - tkn[j]) / (tkn[j + 1] - tkn[j])
            W[k, j], W[k, j + 1] = 1 - w, w
        self.tn, self.tkn = tn, tkn
        self.W = W
        node = mapped(folded(_node_function(model, tr, G), "data", data), "route_nodes", K + 1, ("lim",))
        U = ca.MX.sym("U", nG, M)
        sn, vn = ca.MX.sym("s", 1, K + 1), ca.MX.sym("v", 1, K + 1)      # scaled decisions
        Tn = ca.MX.sym("T")                                              # run time / arrival
        T = prob.arrival * Tn
        s, v = S_SCALE * sn, V_SCALE * vn
        dT, dC = ca.MX.sym("dT", nC, K + 1), ca.MX.sym("dC", nC, K + 1)
        dv, ds, dvT = ca.MX.sym("dv", 1, K + 1), ca.MX.sym("ds"), ca.MX.sym("dvT")
        s0 = ca.MX.sym("s0")
        Un = ca.mtimes(U, ca.sparsify(ca.DM(W.T)))          # (nG, K+1); two knots per node
        lim = ca.MX.sym("lim", 3)
        a, F, gT, gC, pw, vl, adh = node(s, v, Un, dT, dC, lim)
        h = T / K
        defect = ca.vertcat(s[1:] - s[:-1] - 0.5 * h * (v[1:] + v[:-1]),
                            v[1:] - v[:-1] - 0.5 * h * (a[1:] + a[:-1]))
        E = 0.5 * h * (ca.sum2(pw[:-1]) + ca.sum2(pw[1:]))
        dU = U[:, 1:] - U[:, :-1]
        f = E / E_REF + prob.w_du * ca.sumsqr(dU) + prob.time_weight * Tn
        # every coupler at every node, aggregated per node by a log-sum-exp over the couplers
        # (conservative: >= the largest, by at most log(nC)/rho of the limit)
        g = [ca.vec(defect[0, :]) / 10.0, ca.vec(defect[1, :]),
             ca.vec(gT), ca.vec(gC),
             ca.vec(v + dv - vl), ca.vec(adh) / 1e5, ca.vec(dU) / (prob.rate_max * T / (M - 1)),
             (s[0, -1] + ds - s0 - prob.distance) / 100.0, v[0, -1] + dvT]
        inf = np.inf
        self.lbg = np.concatenate([np.zeros(2 * K), np.full(2 * (K + 1), -inf),
                                   np.full(K + 1, -inf), np.zeros(model.nL * (K + 1)),
                                   np.full(nG * (M - 1), -1.0), [0.0], [0.0]])
        self.ubg = np.concatenate([np.zeros(2 * K), np.zeros(2 * (K + 1)),
                                   np.zeros(K + 1), np.full(model.nL * (K + 1), inf),
                                   np.full(nG * (M - 1), 1.0), [0.0], [STOP_SPEED]])
        ng = [K, K, K + 1, K + 1, K + 1, model.nL * (K + 1), nG * (M - 1), 1, 1]
        assert sum(ng) == len(self.lbg)
        x = ca.vertcat(ca.vec(U), ca.vec(sn), ca.vec(vn), Tn)
        p = ca.vertcat(ca.vec(dT), ca.vec(dC), ca.vec(dv), ds, dvT, s0, lim)
        self.shapes = dict(nG=nG, M=M, K=K, nC=nC, N=N)
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": MAX_ITER, "tol": 1e-6, "mu_strategy": "adaptive",
                 "linear_solver": "mumps", "hessian_approximation": prob.hessian}
        # the correction rounds start from the previous round's primal-dual solution: a warm
        # start keeps IPOPT near it instead of pushing it back into the interior
        warm = dict(ipopt, warm_start_init_point="yes", warm_start_bound_push=1e-6,
                    warm_start_slack_bound_push=1e-6, warm_start_mult_bound_push=1e-6, mu_init=1e-5)
        oracle, extra, self.compiled = nlp_functions(x, p, f, ca.vertcat(*g), prob.hessian == "exact")
        self.solver = ca.nlpsol("route", "ipopt", oracle, dict(extra, ipopt=ipopt))
        self.warm_solver = ca.nlpsol("route_warm", "ipopt", oracle, dict(extra, ipopt=warm))
        self.evaluate = ca.Function("route_plan", [x, p], [F, F - dC, E, s, v, F + dT],
                                    ["x", "p"], ["F_qs", "F_comp", "E", "s", "v", "F_tens"])

    def bounds(self, s0: float, v0: float):
        sh = self.shapes
        nU = sh["nG"] * sh["M"]
        free = self.prob.time_weight > 0
        lbx = np.concatenate([np.full(nU, -1.0), np.full(sh["K"] + 1, -np.inf), np.zeros(sh["K"] + 1),
                              [T_MIN_FRACTION if free else 1.0]])
        ubx = np.concatenate([np.full(nU, 1.0), np.full(sh["K"] + 1, np.inf), np.full(sh["K"] + 1, np.inf), [1.0]])
        lbx[:sh["nG"]] = ubx[:sh["nG"]] = 0.0          # the controller starts at zero
        lbx[nU] = ubx[nU] = s0 / S_SCALE
        lbx[nU + sh["K"] + 1] = ubx[nU + sh["K"] + 1] = v0 / V_SCALE
        return lbx, ubx

    def unpack(self, x):
        sh = self.shapes
        nU = sh["nG"] * sh["M"]
        x = np.asarray(x).ravel()
        U = x[:nU].reshape(sh["nG"], sh["M"], order="F")
        K1 = sh["K"] + 1
        return U, S_SCALE * x[nU:nU + K1], V_SCALE * x[nU + K1:nU + 2 * K1], self.prob.arrival * x[-1]


def playback_route(prob: RouteProblem, t_knots, U, G, train=None, catalogue=None) -> dict:
    """Commands linear between the knots (groups x knots) through the compiled stepping
    library with the exact laws (:func:`symtrain.ocp.driving.play_commands`) until the last
    knot, plus the times [s] and the group commands per step."""
    n = int(round(t_knots[-1] / prob.step))
    t = np.arange(n + 1) * prob.step
    Ut = np.array([np.interp(t, t_knots, U[g]) for g in range(U.shape[0])])   # (groups, steps)
    out = play_commands(train or prob.train, catalogue or prob.catalogue, prob.step, G @ Ut)
    return dict(out, t=t, u=Ut)


def _window_extremes(pb, t_nodes):
    """Per node, the played-back force envelope over the node's neighbourhood (half a
    segment each side): (max, min) arrays (nodes, couplers), and the speed's max."""
    h = t_nodes[1] - t_nodes[0]
    idx = np.clip(np.round((pb["t"] / h)).astype(int), 0, len(t_nodes) - 1)   # nearest node of each step
    K1, nC = len(t_nodes), pb["F"].shape[1]
    Fmax, Fmin, vmax = np.full((K1, nC), -np.inf), np.full((K1, nC), np.inf), np.full(K1, -np.inf)
    np.maximum.at(Fmax, idx, pb["F"])
    np.minimum.at(Fmin, idx, pb["F"])
    np.maximum.at(vmax, idx, pb["v_lead"])
    return Fmax, Fmin, vmax


def pid_reference(prob: RouteProblem, accel: float = 0.1, decel: float = 0.1, extra: float = 60.0):
    """The PID driver of the train file on the same route, following a timetable speed
    profile: accelerate at ``accel``, cruise, brake at ``decel`` to stand at the target at
    the arrival time (the cruising speed solves distance = area); the driver also holds the
    line speed limit at the head.  Runs ``extra`` seconds past the arrival so the train can
    come to rest.  Returns the Result."""
    from symtrain.simulation.simulator import Simulator
    L, T = prob.distance, prob.arrival
    c = 0.5 / accel + 0.5 / decel
    disc = T * T - 4 * c * L
    if disc < 0:
        raise ValueError(f"{L:g} m in {T:g} s needs more than {accel:g}/{decel:g} m/s2")
    vc = (T - np.sqrt(disc)) / (2 * c)
    t1, t2 = vc / accel, T - vc / decel
    prof = ((0.0, 0.0, 0.0), (t1, vc, 0.0), (t2, vc, 0.0), (T, 0.0, 0.0))
    tr = prob.train
    man = dataclasses.replace(tr.manoeuvre, pid=True, profile=prof, brake_events=(), initial_speed=0.0,
                              name="timetable")
    sim = dataclasses.replace(tr.simulation, duration=T + extra, step=prob.step, output_step=max(prob.step, 0.05))
    return Simulator(dataclasses.replace(tr, manoeuvre=man, simulation=sim), prob.catalogue).run()


def quasi_static(prob: RouteProblem, log=None) -> RouteSolution:
    t_setup = time.perf_counter()
    trs = smooth_train(prob.train)
    model = model_for(trs.structure())
    S0, P0 = pack(model, trs, prob.catalogue)
    xb = model.states.blocks["x"]
    x0 = np.asarray(S0[xb.slice()]).ravel()
    lead = int(trs.lead)
    off = x0[lead] - x0
    v0 = 0.0
    tp = _Transcription(prob, model, trs, route_data(model, trs, P0, off))
    sh = tp.shapes
    K1, nC = sh["K"] + 1, sh["nC"]
    # the guess: the PID driver on a timetable profile of the same route
    res = pid_reference(prob)
    tt = res.t
    s_g = np.interp(prob.arrival * tp.tn, tt, res["x"][:, lead])
    v_g = np.interp(prob.arrival * tp.tn, tt, res["v"][:, lead])
    u_g = np.interp(prob.arrival * tp.tkn, tt, res["u"][:, 0])
    U_g = np.tile(np.clip(u_g, -1, 1), (sh["nG"], 1))
    U_g[:, 0] = 0.0
    xg = np.concatenate([U_g.ravel(order="F"), s_g / S_SCALE, v_g / V_SCALE, [1.0]])
    lbx, ubx = tp.bounds(x0[lead], v0)
    mods = dict(dT=np.zeros((nC, K1)), dC=np.zeros((nC, K1)), dv=np.zeros(K1), ds=0.0, dvT=0.0)
    setup = time.perf_counter() - t_setup
    hist, iters, t_solve, t_play = [], 0, 0.0, 0.0
    lam = {}
    sol = None
    for rnd in range(prob.corrections + 1):
        p = np.concatenate([mods["dT"].ravel(order="F"), mods["dC"].ravel(order="F"), mods["dv"],
                            [mods["ds"], mods["dvT"], x0[lead], prob.tension_max, prob.compression_max, prob.rho]])
        t0 = time.perf_counter()
        solver = tp.warm_solver if lam else tp.solver
        r = solver(x0=xg, p=p, lbx=lbx, ubx=ubx, lbg=tp.lbg, ubg=tp.ubg, **lam)
        t_solve += time.perf_counter() - t0
        st = solver.stats()
        if log:
            log({k: round(v, 3) for k, v in st.items() if k.startswith("t_wall")})
        iters += int(st.get("iter_count", 0))
        xg = np.array(r["x"]).ravel()
        lam = {"lam_x0": r["lam_x"], "lam_g0": r["lam_g"]}
        U, s, v, T = tp.unpack(xg)
        t_nodes, t_knots = T * tp.tn, T * tp.tkn
        ev = tp.evaluate(xg, p)
        F_qs, F_comp, E, F_tens = np.array(ev[0]), np.array(ev[1]), float(ev[2]), np.array(ev[5])
        t0 = time.perf_counter()
        pb = playback_route(prob, t_knots, U, tp.G)
        t_play += time.perf_counter() - t0
        Fmax, Fmin, vmax = _window_extremes(pb, t_nodes)
        row = {"round": rnd, "status": str(st.get("return_status")), "iterations": int(st.get("iter_count", 0)),
               "plan_tension_N": float(F_tens.max()), "plan_compression_N": float(F_comp.min()),
               "exact_tension_N": float(pb["F"].max()), "exact_compression_N": float(pb["F"].min()),
               "plan_distance_m": float(s[-1] - s[0] + mods["ds"]),
               "exact_distance_m": float(pb["x_lead"][-1] - pb["x_lead"][0]),
               "exact_final_speed": float(pb["v_lead"][-1]), "plan_energy_J": E, "exact_energy_J": pb["energy"],
               "arrival_s": float(T)}
        hist.append(row)
        if log:
            log(row)
        sol = (U, s, v, F_tens, F_comp, E, pb, st, t_nodes, t_knots)
        ok = st.get("success", False)
        agree = (abs(row["exact_tension_N"] - row["plan_tension_N"]) <= prob.tolerance * prob.tension_max
                 and abs(row["exact_compression_N"] - row["plan_compression_N"]) <= prob.tolerance * prob.compression_max
                 and abs(row["exact_distance_m"] - prob.distance) <= prob.tolerance * prob.distance)
        done = bool(ok and agree)
        if done and rnd > 0:
            break
        # modifiers: what the exact dynamics add to the quasi-static plan around each node
        # (the speed limit takes the window's largest speed; the stop, the final speed)
        mods = dict(dT=Fmax.T - F_qs, dC=F_qs - Fmin.T, dv=vmax - v,
                    ds=float(pb["x_lead"][-1] - pb["x_lead"][0] - (s[-1] - s[0])),
                    dvT=float(pb["v_lead"][-1] - v[-1]))
    U, s, v, F_tens, F_comp, E, pb, st, t_nodes, t_knots = sol
    status = str(st.get("return_status"))
    if st.get("success", False) and not done:
        status += f"; plan and exact playback still differ by more than {100 * prob.tolerance:g} %"
    # success: IPOPT solved the last round *and* the exact playback reproduces it
    return RouteSolution(t_knots, U.T, tp.names, t_nodes, s, v, F_tens.T, F_comp.T, E, pb, hist, done,
                         status, iters, t_solve, t_play, setup,
                         (prob.tension_max, prob.compression_max))


__all__ = ["RouteProblem", "RouteSolution", "quasi_static", "playback_route", "pid_reference", "quasi_static_forces"]
