"""Driving strategy with in-train force limits: the problem, its transcription, playback.

**Problem** (:class:`DrivingProblem`, a description only): a train, a horizon ``T`` [s]
split into ``intervals`` of piecewise-constant commands, one command per locomotive
group (``groups="single"``: every locomotive; ``"distributed"``: the lead group — the lead
and its wired multiple units — and each radio-remote locomotive separately), and

.. math::

    \\min_U \\; w_E \\frac{E}{E_{ref}} - w_v \\frac{v_{lead}(T)}{v_{ref}}
          + w_u \\sum_k |U_k|^2 + w_{du} \\sum_k |U_k - U_{k-1}|^2

    E = \\int_0^T \\sum_l F_{dem,l}\\, v_l \\, dt \\quad \\text{(traction energy at the rims minus what the ED brake recovers)}

subject to, at **every integration step** (not only at the interval boundaries):
``-C_max <= F_c(t) <= T_max`` for every coupler, ``v_lead <= v_lim(x_lead)`` (the track's
line speed), ``|U_k - U_{k-1}| <= rate_max * dt_k``, ``-1 <= U <= 1``, and optionally the
head ``distance`` metres on at ``T`` and the train at rest (``stop``).  The tractive and
ED-brake effort curves (power limit) are part of the model; the wheel–rail creep law
bounds the effort by adhesion.

**Transcription** (:func:`single_shooting`): the train's dynamics are stable (dissipative,
no unstable modes), so the commands are the only decision variables and the trajectory
is one simulation of the smooth model.  The path constraints are aggregated per interval
by a log-sum-exp (Kreisselmeier–Steinhauser) over all steps and couplers,

.. math:: g_k = \\frac{1}{\\rho} \\log \\sum_{j \\in k} \\sum_c e^{\\rho (F_{jc}/T_{max} - 1)} \\le 0

which is *conservative*: :math:`g_k \\ge \\max_{j,c} F_{jc}/T_{max} - 1`, so ``g_k <= 0``
guarantees the limit at every step (the margin is at most :math:`\\log(n_k)/\\rho`).  The
horizon function (all intervals, steps looped with ``mapaccum``, never unrolled) and its
Jacobian are generated C, compiled through the same cache as the simulator, and given to
IPOPT (limited-memory Hessian).  The initial guess comes from a simulation of the PID
driver of the train file's manoeuvre.

**Playback** (:func:`playback`): the optimal commands through the compiled stepping
library with the *exact* laws, giving the forces, energy and arrival the plan promises.

The OCP plans the command each group *applies*; a radio-remote group's command must be
sent its radio delay earlier.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from symtrain.codegen.cache import Bundle, CompilerMissing, compile_bundle
from symtrain.components.locomotive import MAX_STABLE_STEP
from symtrain.model import model_for, pack
from symtrain.ocp.sensitivity import smooth_train

E_REF = 1e8     # [J] energy scale of the objective (~28 kWh)
V_REF = 10.0    # [m/s]


def group_matrix(tr, groups: str) -> tuple[np.ndarray, list]:
    """(n_locos x n_groups) 0/1 matrix and the locomotive names of each group: ``"single"``
    (every locomotive) or ``"distributed"`` (the lead group — the lead and its wired
    multiple units — and each radio-remote locomotive separately)."""
    locos = tr.locos
    if groups == "single":
        sets = [list(range(len(locos)))]
    elif groups == "distributed":
        lead = [j for j, i in enumerate(locos) if tr.vehicles[i].role != "remote"]
        sets = [lead] + [[j] for j, i in enumerate(locos) if tr.vehicles[i].role == "remote"]
    else:
        raise ValueError("groups must be 'single' or 'distributed'")
    G = np.zeros((len(locos), len(sets)))
    for g, js in enumerate(sets):
        G[js, g] = 1.0
    return G, [[tr.vehicles[locos[j]].name for j in js] for js in sets]


@dataclass
class DrivingSolution:
    t: np.ndarray            # interval boundaries [s]
    u: np.ndarray            # (intervals, groups) command per interval
    groups: list             # locomotive names per group
    v_lead: np.ndarray       # lead speed at the boundaries [m/s] (plan, smooth model)
    x_lead: np.ndarray       # lead position at the boundaries [m]
    F_max: np.ndarray        # largest tension within each interval [N] (plan)
    F_min: np.ndarray        # largest compression (negative) within each interval [N]
    energy: float            # [J] traction at the rims minus ED brake recovery (plan)
    success: bool
    status: str
    objective: float
    iterations: int
    solve_seconds: float     # IPOPT, compiled functions loaded
    setup_seconds: float     # building + compiling (or loading) the NLP functions, the guess


@dataclass
class DrivingProblem:
    """Optimal commands of ``train`` over ``horizon`` seconds (see the module docstring).

    Parameters
    ----------
    train, catalogue
        The train (rebuilt with every law smooth for the optimisation).
    horizon : float
        [s]
    intervals, steps : int
        Control intervals and fixed steps per interval (step = horizon / (intervals steps)).
    tension_max, compression_max : float
        In-train force limits [N] (compression as a positive number).
    distance : float or None
        The head must be this far on at the horizon [m].
    stop : bool
        The lead locomotive must be at rest at the horizon.
    groups : "single" or "distributed"
    w_energy, w_speed, w_u, w_du : float
        Weights of the energy (per E_REF), of the final lead speed (per 10 m/s; a reward),
        of the commands and of their changes.
    rate_max : float or None
        Command rate limit [1/s].
    rho : float
        Log-sum-exp sharpness of the path constraints.
    """

    train: object
    catalogue: object
    horizon: float
    intervals: int = 20
    steps: int = 50
    tension_max: float = 400e3
    compression_max: float = 400e3
    distance: float | None = None
    stop: bool = False
    groups: str = "single"
    w_energy: float = 0.0
    w_speed: float = 1.0
    w_u: float = 1e-3
    w_du: float = 1e-2
    rate_max: float | None = None
    rho: float = 400.0

    @property
    def step(self) -> float:
        return self.horizon / (self.intervals * self.steps)

    def smooth_train(self):
        return smooth_train(self.train)

    def group_matrix(self) -> tuple[np.ndarray, list]:
        return group_matrix(self.train, self.groups)

    def __post_init__(self):
        if not self.train.couplers or not self.train.locos:
            raise ValueError(f"{self.train.source}: a driving problem needs a locomotive and at least one "
                             "coupler (in-train forces to limit)")

    def solve(self, ipopt: dict | None = None, guess=None) -> DrivingSolution:
        return single_shooting(self, ipopt, guess)


def _horizon_function(prob: DrivingProblem, model, G):
    """``H(U[nG x N], P, S0) -> (g[3 x N], S_end, E)``: the whole horizon, two nested
    ``mapaccum`` loops (steps within an interval, intervals), KS path sums per interval."""
    nS, nG, N, M, h = model.states.size, G.shape[1], prob.intervals, prob.steps, prob.step
    rho = prob.rho
    X = ca.MX.sym("X", nS + 2)                   # state, time, energy
    Uk, P = ca.MX.sym("U", nG), ca.MX.sym("P", model.params.size)
    Sg = ca.MX.sym("sums", 6)                     # (shift, sum) of each KS sum of the interval
    S, t, E = X[:nS], X[nS], X[nS + 1]
    u = ca.mtimes(ca.DM(G), Uk) if model.nL else ca.MX(0, 1)
    zero_F = ca.MX.zeros(model.N)
    r = model.step_io(S=S, P=P, t=t, h=h, u=u, u_del=u, F_ext=zero_F)
    y = model.output_io(S=S, P=P, t=t, u=u, u_del=u, F_ext=zero_F)["y"]
    ob = model.outputs
    F = r["F"]
    v = ob.sym(y, "v")
    pb = {n: model.params.sym(P, n) for n in ("selT", "lead", "limits")}
    v_l = ca.mtimes(pb["selT"], v) if model.nL else ca.MX(0, 1)
    power = ca.dot(ob.sym(y, "F_dem"), v_l) if model.nL else 0
    x_lead, v_lead = ca.dot(pb["lead"], ob.sym(y, "x")), ca.dot(pb["lead"], v)
    cap = model.structure.tables.limits
    lim = pb["limits"]
    v_lim = ca.dot(lim[cap:], ca.if_else(x_lead - lim[:cap] > 0, 1, 0))   # exact: data steps
    # log-sum-exp accumulated with a running shift (m, s) per constraint, so no exp overflows
    # whatever the violation: LSE = m + log(s) does not depend on the shift
    terms = [rho * (F / prob.tension_max - 1), rho * (-F / prob.compression_max - 1),
             rho * (v_lead / v_lim - 1)]
    new = []
    for j, x in enumerate(terms):
        m, sm = Sg[2 * j], Sg[2 * j + 1]
        m2 = ca.fmax(m, ca.mmax(x)) if x.numel() else m
        new += [m2, sm * ca.exp(m - m2) + (ca.sum1(ca.exp(x - m2)) if x.numel() else 0)]
    inner = ca.Function("ocp_step", [ca.vertcat(X, Sg), Uk, P],
                        [ca.vertcat(r["S_next"], t + h, E + h * power, *new)])
    inner_acc = inner.mapaccum("ocp_interval_steps", M)
    Xo = ca.MX.sym("Xo", nS + 2)
    end = inner_acc(ca.vertcat(Xo, ca.DM([-1e3, 0, -1e3, 0, -1e3, 0])), Uk, P)[:, -1]
    tail = end[nS + 2:]
    g = ca.vertcat(*[(tail[2 * j] + ca.log(tail[2 * j + 1])) / rho for j in range(3)])   # <= 0 at every step
    outer = ca.Function("ocp_interval", [Xo, Uk, P], [end[:nS + 2], g])
    outer_acc = outer.mapaccum("ocp_horizon", N)
    U, S0 = ca.MX.sym("U", nG, N), ca.MX.sym("S0", nS)
    Xs, gs = outer_acc(ca.vertcat(S0, 0, 0), U, P)
    Xe = Xs[:, -1]
    return ca.Function("ocp_H", [U, P, S0], [gs, Xe[:nS], Xe[nS + 1], Xs],
                       ["U", "P", "S0"], ["g", "S_end", "E", "X_nodes"])


def _compiled(H: ca.Function):
    """H and its Jacobian with respect to the commands U, as generated C through the cache
    (the CasADi VM Functions when there is no compiler).  Only d/dU is generated: the data
    (P, S0) are constants of the NLP, and their derivatives would multiply the code."""
    U, P, S0 = (ca.MX.sym(n, H.sparsity_in(i)) for i, n in enumerate(H.name_in()))
    out = H(U, P, S0)
    # forward mode, one direction per command (2.4x cheaper here than ca.jacobian's choice);
    # P and S0 get structurally zero seeds, so nothing is propagated for them
    nU = H.numel_in(0)
    # the directions in two halves, one per core (the machine has two)
    half = (nU + 1) // 2
    fwd = H.forward(half)
    E = ca.MX.sym("E", nU, half)                      # seeds of one half (columns: directions)
    seeds = [ca.reshape(E, H.size1_in(0), H.size2_in(0) * half), ca.MX(H.size1_in(1), half),
             ca.MX(H.size1_in(2), half)]
    d = fwd(U, P, S0, *out, *seeds)
    part = ca.Function("ocp_dH_half", [U, P, S0, E], [ca.reshape(d[i], H.numel_out(i), half) for i in range(3)])
    both = part.map(2, "thread", 2)
    eye = np.zeros((nU, 2 * half))
    eye[:, :nU] = np.eye(nU)
    r = both(U, P, S0, ca.DM(eye))
    dH = ca.Function("ocp_dH", [U, P, S0], [r[i][:, :nU] for i in range(3)], ["U", "P", "S0"], ["dg", "dS_end", "dE"])
    try:
        lib = compile_bundle(Bundle("driving problem", (("H", H), ("dH", dH))))
    except CompilerMissing:
        return H, dH
    return lib.external("H"), lib.external("dH")


class _Shooting(ca.Callback):
    """The NLP's view of the horizon: U -> (g, S_end, E), with the compiled Jacobian."""

    def __init__(self, H, dH, P, S0):
        ca.Callback.__init__(self)
        self.H, self.dH, self.P, self.S0 = H, dH, ca.DM(P), ca.DM(S0)
        self.shapes_in = [H.sparsity_in(0)]
        self.shapes_out = [H.sparsity_out(i) for i in range(3)]
        self._keep = []
        self.construct("shooting", {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 3

    def get_sparsity_in(self, i):
        return self.shapes_in[i]

    def get_sparsity_out(self, i):
        return self.shapes_out[i]

    def eval(self, arg):
        r = self.H(arg[0], self.P, self.S0)
        return [r[0], r[1], r[2]]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        f = _ShootingJacobian(name, self, inames, onames, opts)
        self._keep.append(f)
        return f


class _ShootingJacobian(ca.Callback):
    """dH/dU of :class:`_Shooting`, remembering the last point: IPOPT asks for the
    objective gradient and the constraint Jacobian at the same commands, and one
    evaluation of the compiled forward derivatives serves both."""

    def __init__(self, name, parent, inames, onames, opts):
        ca.Callback.__init__(self)
        self.parent, self.inames, self.onames = parent, inames, onames
        self._last = (None, None)
        self.construct(name, opts)

    def get_n_in(self):
        return 1 + len(self.parent.shapes_out)

    def get_n_out(self):
        return len(self.parent.shapes_out)

    def get_name_in(self, i):
        return self.inames[i]

    def get_name_out(self, i):
        return self.onames[i]

    def get_sparsity_in(self, i):
        return self.parent.shapes_in[0] if i == 0 else self.parent.shapes_out[i - 1]

    def get_sparsity_out(self, i):
        nU = self.parent.shapes_in[0].numel()
        return ca.Sparsity.dense(self.parent.shapes_out[i].numel(), nU)

    def eval(self, arg):
        U = np.array(arg[0])
        key, val = self._last
        if key is None or not np.array_equal(key, U):
            val = list(self.parent.dH(arg[0], self.parent.P, self.parent.S0))
            self._last = (U.copy(), val)
        return val


def _guess(prob: DrivingProblem, tr, cat, nG) -> np.ndarray:
    """Per-interval mean of the PID driver's command of the train file's manoeuvre, scaled
    down if that run breaks the force limits (a moving, roughly feasible start: from a
    standstill the smooth stiction leaves little gradient at zero effort)."""
    from symtrain.simulation.simulator import Simulator
    sim = replace(tr.simulation, duration=prob.horizon, step=prob.step, output_step=prob.step,
                  outputs=())          # every output (the command among them)
    res = Simulator(replace(tr, simulation=sim), cat).run()
    u = res["u"][:, 0]
    n = len(u) - 1
    idx = np.minimum((np.arange(n) * prob.intervals) // max(n, 1), prob.intervals - 1)
    per = np.array([u[:-1][idx == k].mean() if np.any(idx == k) else 0.0 for k in range(prob.intervals)])
    over = max(res.max_tension.max() / prob.tension_max, res.max_compression.max() / prob.compression_max)
    if over > 0.9:
        per = per * 0.9 / over
    return np.tile(per, (nG, 1))


def single_shooting(prob: DrivingProblem, ipopt: dict | None = None, guess=None) -> DrivingSolution:
    t_setup = time.perf_counter()
    tr = prob.smooth_train()
    if tr.locos and prob.step > MAX_STABLE_STEP:
        raise ValueError(f"step {prob.step * 1e3:.1f} ms: with locomotives the slip splitting needs "
                         f"<= {MAX_STABLE_STEP * 1e3:.0f} ms; raise `steps` or lower `intervals`")
    model = model_for(tr.structure())
    S0, P0 = pack(model, tr, prob.catalogue)
    G, names = prob.group_matrix()
    nG, N, nS = G.shape[1], prob.intervals, model.states.size
    Hc, dHc = _compiled(_horizon_function(prob, model, G))
    shooting = _Shooting(Hc, dHc, P0, S0)
    U = ca.MX.sym("U", nG, N)
    g_path, S_end, E = shooting(U)
    lead = int(tr.lead)
    xo, vo = model.states.blocks["x"].offset + lead, model.states.blocks["v"].offset + lead
    dU = U[:, 1:] - U[:, :-1]
    f = (prob.w_energy * E / E_REF - prob.w_speed * S_end[vo] / V_REF
         + prob.w_u * ca.sumsqr(U) + prob.w_du * ca.sumsqr(dU))
    g, lbg, ubg = [ca.vec(g_path)], [-np.inf] * (3 * N), [0.0] * (3 * N)
    if prob.distance is not None:
        g.append((S_end[xo] - S0[xo] - prob.distance) / 100.0)
        lbg.append(0.0)
        ubg.append(0.0)
    if prob.stop:
        g.append(S_end[vo])
        lbg.append(-1e-3)
        ubg.append(1e-3)
    if prob.rate_max is not None and N > 1:
        dt = prob.horizon / N
        g.append(ca.vec(dU))
        lbg += [-prob.rate_max * dt] * (nG * (N - 1))
        ubg += [prob.rate_max * dt] * (nG * (N - 1))
    nlp = {"x": ca.vec(U), "f": f, "g": ca.vertcat(*g)}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": 200, "ipopt.tol": 1e-6,
            "ipopt.mu_strategy": "adaptive", "ipopt.limited_memory_max_history": 20,
            # the log-sum-exp path constraints are sharp: accept 1e-4 (relative to the limits)
            "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_constr_viol_tol": 1e-4, "ipopt.acceptable_iter": 5}
    opts.update(ipopt or {})
    solver = ca.nlpsol("driving", "ipopt", nlp, opts)
    U0 = _guess(prob, tr, prob.catalogue, nG) if guess is None else np.broadcast_to(guess, (nG, N))
    setup = time.perf_counter() - t_setup
    t0 = time.perf_counter()
    r = solver(x0=np.ravel(U0, order="F"), lbx=-1, ubx=1, lbg=lbg, ubg=ubg)
    wall = time.perf_counter() - t0
    st = solver.stats()
    Uv = np.array(r["x"]).reshape(nG, N, order="F")
    # the plan at the nodes and its force envelope per interval (smooth model, every step)
    Xn = np.array(Hc(Uv, P0, S0)[3])
    env = _envelope(prob, model, tr, Uv, G, P0, S0)
    return DrivingSolution(np.linspace(0, prob.horizon, N + 1), Uv.T, names,
                           np.concatenate([[S0[vo]], Xn[vo, :]]), np.concatenate([[S0[xo]], Xn[xo, :]]),
                           env[0], env[1], float(Xn[nS + 1, -1]), bool(st.get("success", False)),
                           str(st.get("return_status")), float(r["f"]), int(st.get("iter_count", -1)), wall, setup)


def _envelope(prob, model, tr, U, G, P, S0):
    """Largest tension and compression within each interval (plan, smooth model)."""
    out = playback(prob, U, G, exact=False)
    n = prob.steps
    F = out["F"][:-1].reshape(prob.intervals, n, -1)
    return F.max(axis=(1, 2)), F.min(axis=(1, 2))


def playback(prob: DrivingProblem, U, G=None, exact: bool = True) -> dict:
    """The commands ``U`` (groups x intervals) through the compiled stepping library:
    ``exact`` laws (the verification) or the smooth ones (the plan).  Returns per step the
    coupler forces, the lead position and speed, and the energy."""
    tr = prob.train if exact else prob.smooth_train()
    if G is None:
        G, _ = prob.group_matrix()
    U = np.asarray(U, dtype=float).reshape(G.shape[1], prob.intervals)
    ul = np.repeat(G @ U, prob.steps, axis=1)              # each interval's command, every step
    return play_commands(tr, prob.catalogue, prob.step, np.hstack([ul, ul[:, -1:]]))


def rim_energy(dt, F_dem, v_l, recovery: float = 1.0) -> dict:
    """Energy at the locomotives' rims of a run: ``dt`` [s] per sample (a number or one per
    sample), ``F_dem`` and ``v_l`` (samples x locomotives) [N, m/s].  ``traction`` [J] (the
    positive power), ``braking`` [J] (the ED brake's, as a positive number) and ``energy`` =
    traction - ``recovery`` x braking."""
    P = np.asarray(F_dem, dtype=float) * np.asarray(v_l, dtype=float)      # (samples, locomotives)
    dt = np.asarray(dt, dtype=float)
    dt = dt[:, None] if dt.ndim else dt
    trac, brk = float(np.sum(np.maximum(P, 0.0) * dt)), float(np.sum(np.maximum(-P, 0.0) * dt))
    return {"traction": trac, "braking": brk, "energy": trac - recovery * brk}


def play_commands(train, catalogue, step: float, ul, recovery: float = 1.0) -> dict:
    """Locomotive commands ``ul`` (locomotives x (steps + 1): one column per step, then the
    end) through the compiled stepping library, no radio delay: per step the coupler
    forces [N], the lead's position [m] and speed [m/s]; the energy at the rims [J]
    (:func:`rim_energy`: ``energy`` with ``recovery`` of the ED brake's energy returned,
    ``energy_traction``, ``energy_braking``)."""
    from symtrain.codegen.stepper import Stepper
    from symtrain.simulation.simulator import stepper_of
    model = model_for(train.structure())
    st = Stepper(stepper_of(model))
    S0, P = pack(model, train, catalogue)
    st.init(S0, P, 0.0, step, 0)
    ob = model.outputs.blocks
    lead, locos = int(train.lead), list(train.locos)
    ul = np.asarray(ul, dtype=float).reshape(model.nL, -1)
    n = ul.shape[1] - 1
    # the outputs kept per step: every coupler force, the lead's position and speed, each
    # locomotive's demanded force and its speed (the energy at the rims)
    cols = {"F": np.arange(ob["F"].size), "x": [lead], "v": [lead] + locos, "F_dem": np.arange(ob["F_dem"].size)}
    idx = np.concatenate([ob[k].offset + np.asarray(c, dtype=np.int64) for k, c in cols.items()])
    u = ul.T if model.nL else np.zeros((n + 1, 1))
    Y = st.play(u, idx)                       # the whole run in C: no host call per step
    nC = ob["F"].size
    F, x, v = Y[:, :nC], Y[:, nC], Y[:, nC + 1]
    v_l, F_dem = Y[:, nC + 2:nC + 2 + len(locos)], Y[:, nC + 2 + len(locos):]
    E = (rim_energy(step, F_dem[:-1], v_l[:-1], recovery) if model.nL
         else {"traction": 0.0, "braking": 0.0, "energy": 0.0})
    return {"F": F, "x_lead": x, "v_lead": v, "energy": E["energy"], "energy_traction": E["traction"],
            "energy_braking": E["braking"]}


__all__ = ["DrivingProblem", "DrivingSolution", "single_shooting", "playback", "play_commands", "group_matrix",
           "rim_energy"]
