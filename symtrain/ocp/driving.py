"""Driving strategy with in-train force limits: the problem, its transcription, playback.

**Problem** (:class:`DrivingProblem`, a description only): a train, a horizon ``T`` [s]
split into ``intervals`` of piecewise-constant commands, one command per locomotive
group (``groups="single"``: every locomotive; ``"distributed"``: the lead group — the lead
and its wired multiple units — and each radio-remote locomotive separately), and

.. math::

    \\min_U \\; w_E \\frac{E}{E_{ref}} - w_v \\frac{\\bar v(T)}{v_{ref}}
          + w_u \\sum_k |U_k|^2 + w_{du} \\sum_k |U_k - U_{k-1}|^2

    E = \\int_0^T \\sum_l F_{dem,l}\\, v_l \\, dt \\quad \\text{(traction energy at the rims minus what the ED brake recovers)}

with :math:`\\bar v = \\sum_i m_i v_i / \\sum_i m_i` the train's speed (the lead's own speed at one
instant carries its oscillation against the train: over a 10 s start of the reference train
that objective found a plan 9 % slower than an interval-by-interval search, in 67
iterations against 11)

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
horizon runs in C (:mod:`symtrain.codegen.shooting`: the step of the train, the energy and
the KS sums as one generated step of an augmented state, looped over steps and intervals
by ``shooting.c``); its Jacobian with respect to the commands is one forward (tangent)
sweep per block of command directions, the blocks in two threads, and a block whose
commands start late runs the plain step until then.  Structure only is compiled: the
horizon, the intervals and the steps are arguments of the sweep.  IPOPT gets the values
and the Jacobian (limited-memory Hessian); without a C compiler the same pieces run as
CasADi ``mapaccum`` Functions (:func:`horizon_function`, also the tests' reference).  The
force limits are data too (appended to the parameters: a new limit reuses the kernel).  The
initial guess is the largest constant command whose plan keeps every path constraint
within 90 % of its limit (bisection on the sweep; with ``stop``, the PID driver's run of the
train file's manoeuvre).  The plan's laws are smoothed over :data:`PLAN_SMOOTHING` (1 mm for
a gap), wider than the sensitivities' 0.1 mm: a contact then opens and closes over more than
one step's travel, so the sampled map is smooth at the optimiser's scale (its derivatives
equal differences of the sweep at 1e-3 ... 1e-6 of the command) and the plan's forces stay
within ~0.1 % of the exact laws' on the reference start.

**Playback** (:func:`playback`): the optimal commands through the compiled stepping
library with the *exact* laws, giving the forces, energy and arrival the plan promises.

The OCP plans the command each group *applies*; a radio-remote group's command must be
sent its radio delay earlier.
"""
from __future__ import annotations

import contextlib
import enum
import os
import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from symtrain.codegen.cache import CompilerMissing
from symtrain.ocp.driving_result import DrivingSolution
from symtrain.codegen.shooting import BLOCK
from symtrain.components.locomotive import MAX_STABLE_STEP, Driver
from symtrain.components.vehicle import Vehicle
from symtrain.core import limits
from symtrain.model import model_for, pack
from symtrain.ocp.sensitivity import smooth_train

E_REF = 1e8     # [J] energy scale of the objective (~28 kWh)
V_REF = 10.0    # [m/s]
# [m for gaps] the plan's smoothing: a contact must open or close over more than one step's
# travel (closing speeds of ~0.07 m/s x 15 ms), or the sampled map is smooth only below
# the optimiser's scale (with 1e-4 the start's derivatives are off by -70 ... +30 % from
# differences at 1e-4 ... 1e-6 of the command; see docs/optimal-control.md)
PLAN_SMOOTHING = 1e-3
MAX_PLAN_SMOOTHING = 1e-2
GUESS_MARGIN = 0.9      # the initial guess keeps every path constraint within this share of its limit
GUESS_BISECTIONS = 8


class Groups(str, enum.Enum):
    """Which locomotives share one command of a plan."""
    SINGLE = "single"              # every locomotive
    DISTRIBUTED = "distributed"    # the lead group (the lead and its wired multiple units), each radio remote

    def __str__(self) -> str:
        return self.value


def groups_of(value) -> Groups:
    """``value`` (a :class:`Groups` or its text) as Groups; ValueError naming the choices."""
    try:
        return Groups(value)
    except ValueError:
        raise ValueError(f"groups must be one of {', '.join(g.value for g in Groups)}, got {value!r}") from None


def group_matrix(tr, groups) -> tuple[np.ndarray, list]:
    """(n_locos x n_groups) 0/1 matrix and the locomotive names of each group
    (:class:`Groups`)."""
    locos = tr.locos
    if groups_of(groups) is Groups.SINGLE:
        sets = [list(range(len(locos)))]
    else:
        lead = [j for j, i in enumerate(locos) if tr.vehicles[i].role != "remote"]
        sets = [lead] + [[j] for j, i in enumerate(locos) if tr.vehicles[i].role == "remote"]
    G = np.zeros((len(locos), len(sets)))
    for g, js in enumerate(sets):
        G[js, g] = 1.0
    return G, [[tr.vehicles[locos[j]].name for j in js] for js in sets]


@dataclass
class DrivingProblem:
    """Optimal commands of ``train`` over ``horizon`` seconds (see the module docstring).

    Parameters
    ----------
    train, catalogue
        The train (rebuilt with every law smooth for the optimisation).
    horizon : float
        [s]
    tension_max, compression_max : float
        In-train force limits [N] (compression as a positive number).
    distance : float or None
        The head must be this far on at the horizon [m].
    stop : bool
        The lead locomotive must be at rest at the horizon.
    groups : "single" or "distributed"
    w_energy, w_speed, w_u, w_du : float
        Weights of the energy (per E_REF), of the train's final speed (its vehicles' mean
        speed weighted by mass, per 10 m/s; a reward), of the commands and of their changes.
    rate_max : float or None
        Command rate limit [1/s].

    How it is solved — control intervals, steps, the path constraints' sharpness, the
    plan's smoothing, IPOPT's options — is the method's: :class:`SingleShooting`.
    """

    train: object
    catalogue: object
    horizon: float
    tension_max: float = 400e3
    compression_max: float = 400e3
    distance: float | None = None
    stop: bool = False
    groups: Groups = Groups.SINGLE
    w_energy: float = 0.0
    w_speed: float = 1.0
    w_u: float = 1e-3
    w_du: float = 1e-2
    rate_max: float | None = None

    def group_matrix(self) -> tuple[np.ndarray, list]:
        return group_matrix(self.train, self.groups)

    def __post_init__(self):
        object.__setattr__(self, "groups", groups_of(self.groups))
        if not self.train.couplers or not self.train.locos:
            raise ValueError(f"{self.train.source}: a driving problem needs a locomotive and at least one "
                             "coupler (in-train forces to limit)")
        for name, low in (("horizon", 0.0), ("tension_max", 0.0), ("compression_max", 0.0)):
            x = getattr(self, name)
            if not (np.isfinite(x) and x > low):
                raise ValueError(f"{name} {x!r}: expected a finite number > 0")
        for name in ("w_energy", "w_speed", "w_u", "w_du"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} {getattr(self, name)!r}: expected a finite number >= 0")
        if self.distance is not None and not (np.isfinite(self.distance) and self.distance >= 0):
            raise ValueError(f"distance {self.distance!r}: expected a finite length >= 0")
        if self.rate_max is not None and not (np.isfinite(self.rate_max) and self.rate_max > 0):
            raise ValueError(f"rate_max {self.rate_max!r}: expected a finite rate > 0")

    def solve(self, method: "SingleShooting | None" = None, guess=None) -> DrivingSolution:
        """The plan by ``method`` (default :class:`SingleShooting`) with its exact playback
        and the problem's and the method's figures."""
        m = (method or SingleShooting()).for_problem(self)
        sol = single_shooting(self, m, guess)
        return replace(sol, exact=playback(self, m, sol.u.T), problem=self.record(m))

    def record(self, method: "SingleShooting") -> dict:
        """The problem's figures a result keeps (plain data, SI), and the settings of the
        ``method`` that solved it (with the step they make on this horizon)."""
        return {"train": self.train.name, "horizon_s": float(self.horizon), "step_s": float(method.step(self)),
                "method": method.record(),
                "tension_max_N": float(self.tension_max),
                "compression_max_N": float(self.compression_max),
                "distance_m": None if self.distance is None else float(self.distance), "stop": bool(self.stop),
                "groups": self.groups.value, "w_energy": float(self.w_energy), "w_speed": float(self.w_speed)}


@dataclass(frozen=True)
class SingleShooting:
    """The horizon problem's method (:func:`single_shooting`): ``intervals`` control
    intervals of ``steps`` fixed steps each (step = horizon / (intervals steps)), the path
    constraints a log-sum-exp of sharpness ``rho`` per interval, the plan's laws smooth over
    ``smoothing`` (:class:`~symtrain.core.options.Smoothing`, metres for a gap; default
    :data:`PLAN_SMOOTHING`), IPOPT with ``ipopt``'s options over the defaults."""

    intervals: int = 20
    steps: int = 50
    rho: float = 400.0
    smoothing: float = PLAN_SMOOTHING
    ipopt: dict | None = None

    def __post_init__(self):
        if int(self.intervals) != self.intervals or int(self.steps) != self.steps or self.intervals < 1 or self.steps < 1:
            raise ValueError(f"intervals {self.intervals!r}, steps {self.steps!r}: expected whole numbers >= 1")
        if not (np.isfinite(self.rho) and self.rho > 0):
            raise ValueError(f"rho {self.rho!r}: expected a finite number > 0")
        if not (np.isfinite(self.smoothing) and 0 < self.smoothing <= MAX_PLAN_SMOOTHING):
            raise ValueError(f"smoothing {self.smoothing!r}: expected a width in (0, {MAX_PLAN_SMOOTHING:g}] m")

    def step(self, prob: DrivingProblem) -> float:
        """[s] the fixed step on ``prob``'s horizon."""
        return prob.horizon / (self.intervals * self.steps)

    def smooth_train(self, prob: DrivingProblem):
        """``prob``'s train with the plan's smooth laws."""
        return smooth_train(prob.train, self.smoothing)

    def for_problem(self, prob: DrivingProblem) -> "SingleShooting":
        """These settings checked against ``prob`` (the step, the playback's size)."""
        h = self.step(prob)
        if h > MAX_STABLE_STEP:
            raise ValueError(f"step {h * 1e3:.1f} ms: with locomotives the slip splitting needs "
                             f"<= {MAX_STABLE_STEP * 1e3:.0f} ms; raise `steps` or lower `intervals`")
        n = self.intervals * self.steps
        if n > limits.MAX_STEPS or n * len(prob.train.couplers) * 8 > limits.MAX_RECORD_BYTES:
            raise ValueError(f"horizon {prob.horizon:g} s: {n:.3g} steps of {h * 1e3:.3g} ms, "
                             f"{n * len(prob.train.couplers) * 8 / 2 ** 30:.3g} GiB of coupler forces to play back; "
                             f"at most {limits.MAX_RECORD_BYTES / 2 ** 30:g} GiB")
        return self

    def record(self) -> dict:
        return {"intervals": int(self.intervals), "steps": int(self.steps), "rho": float(self.rho),
                "smoothing_m": float(self.smoothing), "ipopt": dict(self.ipopt or {})}


KS_START = -1e3     # the log-sum-exp running shift at an interval's start (any value below the terms)
KS_SUMS = 3         # path constraints aggregated per interval: tension, compression, line speed
LIMIT_DATA = ("tension_max", "compression_max")     # runtime data of the horizon's step, after P


def horizon_functions(prob: DrivingProblem, m: SingleShooting, model, G) -> tuple[ca.Function, ca.Function]:
    """The horizon's two pieces, written once (the compiled sweep and the VM reference
    :func:`horizon_function` both use them), over the augmented state
    ``X = (S, t, E, (m_i, s_i) for the KS sums)``:

    * ``step(X, U, P, h) -> X_next``: one fixed step of the train under the group commands
      ``U`` (the locomotives take ``G U``), the time, the energy ``E += h sum_l F_dem,l v_l``
      and the log-sum-exp sums of the path constraints accumulated with a running shift
      ``(m, s)`` (no exp overflows whatever the violation: ``m + log s`` does not depend on
      the shift);
    * ``node(X) -> (X_start, y)``: at an interval's end, ``y = (m_i + log s_i) / rho``
      (``<= 0`` guarantees the limit at every step of the interval) and the next start with
      the sums reset."""
    nS, nG, rho = model.states.size, G.shape[1], m.rho
    nX = nS + 2 + 2 * KS_SUMS
    X, Uk, h = ca.MX.sym("X", nX), ca.MX.sym("U", nG), ca.MX.sym("h")
    Pa = ca.MX.sym("P", model.params.size + len(LIMIT_DATA))      # the model's parameters, then the limits
    P, T_max, C_max = Pa[:model.params.size], Pa[model.params.size], Pa[model.params.size + 1]
    S, t, E, Sg = X[:nS], X[nS], X[nS + 1], X[nS + 2:]
    u = ca.mtimes(ca.DM(G), Uk) if model.nL else ca.MX(0, 1)
    r = model.step_plan(S=S, P=P, t=t, h=h, u=u)
    F = r["F"]
    v, x = model.states.sym(S, "v"), model.states.sym(S, "x")
    pb = {n: model.params.sym(P, n) for n in ("selT", "lead", "limits")}
    v_l = ca.mtimes(pb["selT"], v) if model.nL else ca.MX(0, 1)
    power = ca.dot(r["F_dem"], v_l) if model.nL else 0
    x_lead, v_lead = ca.dot(pb["lead"], x), ca.dot(pb["lead"], v)
    lim = Driver.LIMITS.split(pb["limits"], model.structure.tables.limits)
    v_lim = ca.dot(lim["dv_limit"], ca.if_else(x_lead - lim["s_limit"] > 0, 1, 0))   # exact: data steps
    terms = [rho * (F / T_max - 1), rho * (-F / C_max - 1),
             rho * (v_lead / v_lim - 1)]
    new = []
    for j, x in enumerate(terms):
        m, sm = Sg[2 * j], Sg[2 * j + 1]
        m2 = ca.fmax(m, ca.mmax(x)) if x.numel() else m
        new += [m2, sm * ca.exp(m - m2) + (ca.sum1(ca.exp(x - m2)) if x.numel() else 0)]
    step = ca.Function("ocp_step", [X, Uk, Pa, h], [ca.vertcat(r["S_next"], t + h, E + h * power, *new)],
                       ["X", "U", "P", "h"], ["X_next"])
    Xe = ca.MX.sym("X", nX)
    g = ca.vertcat(*[(Xe[nS + 2 + 2 * j] + ca.log(Xe[nS + 3 + 2 * j])) / rho for j in range(KS_SUMS)])
    node = ca.Function("ocp_node", [Xe], [ca.vertcat(Xe[:nS + 2], ca.DM(ks_start())), g], ["X"], ["X_start", "y"])
    return step, node


def horizon_data(prob: DrivingProblem, P) -> np.ndarray:
    """The parameters of :func:`horizon_functions`' step: the model's ``P``, then the limits."""
    return np.concatenate([np.ravel(np.asarray(P, float)), [getattr(prob, n) for n in LIMIT_DATA]])


def ks_start() -> np.ndarray:
    """The KS sums' (shift, sum) at an interval's start."""
    return np.array([KS_START, 0.0] * KS_SUMS)


def horizon_function(prob: DrivingProblem, m: SingleShooting, model, G) -> ca.Function:
    """``H(U[nG x N], P, S0) -> (g[3 x N], S_end, E, X_nodes)`` (``P``: :func:`horizon_data`): the whole horizon in
    CasADi (two nested ``mapaccum`` loops over :func:`horizon_functions`' pieces): the
    reference the compiled sweep is tested against, and the path without a compiler."""
    step, node = horizon_functions(prob, m, model, G)
    nS, nG, N, M = model.states.size, G.shape[1], m.intervals, m.steps
    Xo, Uk, P = ca.MX.sym("Xo", step.size1_in("X")), ca.MX.sym("U", nG), ca.MX.sym("P", step.size1_in("P"))
    hh = ca.MX(m.step(prob))
    inner = ca.Function("ocp_step_h", [Xo, Uk, P], [step(Xo, Uk, P, hh)])
    end = inner.mapaccum("ocp_interval_steps", M)(Xo, Uk, P)[:, -1]
    nx = node(end)
    outer = ca.Function("ocp_interval", [Xo, Uk, P], [nx[0], nx[1], end])
    outer_acc = outer.mapaccum("ocp_horizon", N, [0], [0])
    U, S0 = ca.MX.sym("U", nG, N), ca.MX.sym("S0", nS)
    _, gs, Xs = outer_acc(ca.vertcat(S0, 0, 0, ca.DM(ks_start())), U, P)
    Xe = Xs[:, -1]
    return ca.Function("ocp_H", [U, P, S0], [gs, Xe[:nS], Xe[nS + 1], Xs[:nS + 2, :]],
                       ["U", "P", "S0"], ["g", "S_end", "E", "X_nodes"])


class Horizon:
    """The horizon of ``prob`` evaluated by the compiled shooting sweep (values, and the
    Jacobian with respect to the commands in one tangent sweep per block of directions);
    the last point is remembered, so IPOPT's objective, constraints, gradient and Jacobian
    at one point cost one primal and one tangent sweep."""

    def __init__(self, prob: DrivingProblem, m: SingleShooting, model, G, P, S0):
        from symtrain.codegen.shooting import ShootingSpec, ShootingSweep
        step, node = horizon_functions(prob, m, model, G)
        nU, workers = G.shape[1] * m.intervals, min(2, os.cpu_count() or 1)
        # blocks of directions for the worker threads (the nominal step is recomputed per block)
        width = min(BLOCK, -(-nU // workers))
        self.sweep = ShootingSweep(ShootingSpec(step, node, directions=width, link=model.links), workers=workers)
        self.nS, self.nG, self.N, self.M, self.h = model.states.size, G.shape[1], m.intervals, m.steps, m.step(prob)
        self.P = horizon_data(prob, P)
        self.X0 = np.concatenate([np.ravel(np.asarray(S0, float)), [0.0, 0.0], ks_start()])
        nU = self.nG * self.N
        seeds = np.zeros((nU, self.N, self.nG))      # direction k nG + g: command g of interval k
        for k in range(self.N):
            for g in range(self.nG):
                seeds[k * self.nG + g, k, g] = 1.0
        self.seeds = seeds
        self._val = (None, None)
        self._jac = (None, None)
        self.sweeps = {"primal": 0, "tangent": 0, "seconds": 0.0}
        self.interrupted = False

    def _commands(self, U) -> np.ndarray:
        return np.asarray(U, float).reshape(self.nG, self.N, order="F").T     # (N, nG)

    def values(self, U) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """(g[3 x N], S_end, E, X_nodes[nS + 2 x N]) at the commands U (nG x N)."""
        key = np.ravel(np.asarray(U, float), order="F")
        if self._val[0] is None or not np.array_equal(self._val[0], key):
            hit = self._jac[0] is not None and np.array_equal(self._jac[0], key)
            shot = self._jac[1] if hit else self._run(U, None)
            self._val = (key.copy(), shot)
        shot = self._val[1]
        return shot.Y.T, shot.X[-1, :self.nS], float(shot.X[-1, self.nS + 1]), shot.X[:, :self.nS + 2].T

    def jacobian(self, U) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """d vec(g), d S_end, d E with respect to vec(U) (column-major, like CasADi's)."""
        key = np.ravel(np.asarray(U, float), order="F")
        if self._jac[0] is None or not np.array_equal(self._jac[0], key):
            self._jac = (key.copy(), self._run(U, self.seeds))
        sh = self._jac[1]
        dg = sh.dY.transpose(0, 2, 1).reshape(KS_SUMS * self.N, -1)
        return dg, sh.dX[-1, :, :self.nS].T, sh.dX[-1, :, self.nS + 1][None, :]

    @contextlib.contextmanager
    def guard(self):
        """Around every evaluation IPOPT asks for: Ctrl-C (during a sweep or between them)
        is remembered, since CasADi turns it into a failed evaluation and IPOPT goes on;
        every later evaluation fails at once and :func:`single_shooting` re-raises it."""
        if self.interrupted:
            raise KeyboardInterrupt
        try:
            yield
        except KeyboardInterrupt:
            self.interrupted = True
            raise

    def _run(self, U, seeds):
        shot = self.sweep.run(self.X0, self._commands(U), self.P, self.h, self.M, seeds)
        self.sweeps["primal" if seeds is None else "tangent"] += 1
        self.sweeps["seconds"] += shot.wall
        return shot


class _Shooting(ca.Callback):
    """The NLP's view of the horizon: U -> (g, S_end, E), with the Jacobian (compiled
    sweep, :class:`Horizon`; or the CasADi Functions without a compiler)."""

    def __init__(self, horizon):
        ca.Callback.__init__(self)
        self.horizon = horizon
        nG, N, nS = horizon.nG, horizon.N, horizon.nS
        self.shapes_in = [ca.Sparsity.dense(nG, N)]
        self.shapes_out = [ca.Sparsity.dense(KS_SUMS, N), ca.Sparsity.dense(nS, 1), ca.Sparsity.dense(1, 1)]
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
        with self.horizon.guard():
            g, S_end, E, _ = self.horizon.values(np.array(arg[0]))
        return [ca.DM(g), ca.DM(S_end), ca.DM(E)]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        f = _ShootingJacobian(name, self, inames, onames, opts)
        self._keep.append(f)
        return f


class _ShootingJacobian(ca.Callback):
    """dH/dU of :class:`_Shooting` (the horizon remembers its last point: IPOPT asks for
    the objective gradient and the constraint Jacobian at the same commands)."""

    def __init__(self, name, parent, inames, onames, opts):
        ca.Callback.__init__(self)
        self.parent, self.inames, self.onames = parent, inames, onames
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
        with self.parent.horizon.guard():
            return [ca.DM(m) for m in self.parent.horizon.jacobian(np.array(arg[0]))]


class _VMHorizon:
    """:class:`Horizon`'s interface over the CasADi Functions (no C compiler)."""

    def __init__(self, prob, m: SingleShooting, model, G, P, S0):
        self.H = horizon_function(prob, m, model, G)
        self.dH = self.H.jacobian()
        self.P, self.S0 = ca.DM(horizon_data(prob, P)), ca.DM(S0)
        self.nS, self.nG, self.N = model.states.size, G.shape[1], m.intervals
        self.interrupted = False

    guard = Horizon.guard

    def values(self, U):
        r = self.H(U, self.P, self.S0)
        return r[0].full(), r[1].full().ravel(), float(r[2]), r[3].full()

    def jacobian(self, U):
        ins = {"U": U, "P": self.P, "S0": self.S0}
        out = self.H.call(ins)
        d = self.dH.call(dict(ins, **{f"out_{k}": v for k, v in out.items()}))
        return [d[f"jac_{k}_U"].full() for k in ("g", "S_end", "E")]


def _check_guess_size(prob: DrivingProblem, m: SingleShooting, model) -> None:
    """The PID guess records every output at every step: refused before it allocates."""
    n = m.intervals * m.steps + 2
    if n * model.outputs.size * 8 > limits.MAX_RECORD_BYTES:
        raise ValueError(f"horizon {prob.horizon:g} s: the guess's run would record "
                         f"{n * model.outputs.size * 8 / 2 ** 30:.3g} GiB; at most {limits.MAX_RECORD_BYTES / 2 ** 30:g} GiB")


def _guess(prob: DrivingProblem, m: SingleShooting, tr, cat, nG) -> np.ndarray:
    """Per-interval mean of the PID driver's command of the train file's manoeuvre, scaled
    down if that run breaks the force limits (a moving, roughly feasible start: from a
    standstill the smooth stiction leaves little gradient at zero effort)."""
    from symtrain.simulation.simulator import Simulator
    sim = replace(tr.simulation, duration=prob.horizon, step=m.step(prob), output_step=m.step(prob),
                  outputs=())          # every output (the command among them)
    res = Simulator(replace(tr, simulation=sim), cat).run()
    u = res["u"][:, 0]
    n = len(u) - 1
    idx = np.minimum((np.arange(n) * m.intervals) // max(n, 1), m.intervals - 1)
    per = np.array([u[:-1][idx == k].mean() if np.any(idx == k) else 0.0 for k in range(m.intervals)])
    over = max(res.max_tension.max() / prob.tension_max, res.max_compression.max() / prob.compression_max)
    if over > 0.9:
        per = per * 0.9 / over
    return np.tile(per, (nG, 1))


def _constant_guess(horizon, nG: int, N: int) -> np.ndarray:
    """The largest constant command (every group, every interval) whose plan keeps every
    path constraint within :data:`GUESS_MARGIN` of its limit, by bisection on the plan's own
    sweep: a moving start that meets the limits (from a standstill the smooth stiction
    gives little gradient at small efforts, and the PID driver's scaled run may not move)."""
    def ok(c):
        return float(np.max(horizon.values(np.full((nG, N), c))[0])) <= GUESS_MARGIN - 1.0
    if ok(1.0):
        return np.ones((nG, N))
    lo, hi = 0.0, 1.0
    for _ in range(GUESS_BISECTIONS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return np.full((nG, N), lo)


def single_shooting(prob: DrivingProblem, method: SingleShooting | None = None, guess=None) -> DrivingSolution:
    """The plan of ``prob`` by single shooting (``method``'s settings; the module docstring)."""
    t_setup = time.perf_counter()
    sm = (method or SingleShooting()).for_problem(prob)
    tr = sm.smooth_train(prob)
    model = model_for(tr.structure())
    if guess is None and prob.stop:
        _check_guess_size(prob, sm, model)
    S0, P0 = pack(model, tr, prob.catalogue)
    G, names = prob.group_matrix()
    nG, N, nS = G.shape[1], sm.intervals, model.states.size
    try:
        horizon = Horizon(prob, sm, model, G, P0, S0)
    except CompilerMissing:
        horizon = _VMHorizon(prob, sm, model, G, P0, S0)
    shooting = _Shooting(horizon)
    U = ca.MX.sym("U", nG, N)
    g_path, S_end, E = shooting(U)
    lead = int(tr.lead)
    xo, vo = model.states.blocks["x"].offset + lead, model.states.blocks["v"].offset + lead
    dU = U[:, 1:] - U[:, :-1]
    vb = model.states.blocks["v"]
    pv = model.params.blocks["veh"]
    m = model.params.unpack(np.ravel(P0), "veh").reshape(pv.rows, pv.cols, order="F")[Vehicle.RUNTIME.index("m")]
    v_train = ca.dot(ca.DM(m / m.sum()), S_end[vb.offset:vb.offset + vb.size])   # the train's mean speed
    f = (prob.w_energy * E / E_REF - prob.w_speed * v_train / V_REF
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
    opts.update(sm.ipopt or {})
    solver = ca.nlpsol("driving", "ipopt", nlp, opts)
    if guess is not None:
        U0 = np.broadcast_to(guess, (nG, N))
    elif prob.stop:             # to rest at the horizon: the PID driver's run of the manoeuvre
        U0 = _guess(prob, sm, tr, prob.catalogue, nG)
    else:
        U0 = _constant_guess(horizon, nG, N)
    setup = time.perf_counter() - t_setup
    t0 = time.perf_counter()
    from symtrain.codegen.entry import without_interrupt_report
    with without_interrupt_report():
        r = solver(x0=np.ravel(U0, order="F"), lbx=-1, ubx=1, lbg=lbg, ubg=ubg)
    if horizon.interrupted:
        raise KeyboardInterrupt
    wall = time.perf_counter() - t0
    st = solver.stats()
    Uv = np.array(r["x"]).reshape(nG, N, order="F")
    # the plan at the nodes and its force envelope per interval (smooth model, every step)
    Xn = horizon.values(Uv)[3]
    env = _envelope(prob, sm, Uv, G)
    return DrivingSolution(np.linspace(0, prob.horizon, N + 1), Uv.T, names,
                           np.concatenate([[S0[vo]], Xn[vo, :]]), np.concatenate([[S0[xo]], Xn[xo, :]]),
                           env[0], env[1], float(Xn[nS + 1, -1]), bool(st.get("success", False)),
                           str(st.get("return_status")), float(r["f"]), int(st.get("iter_count", -1)), wall, setup)


def _envelope(prob, m: SingleShooting, U, G):
    """Largest tension and compression within each interval (plan, smooth model)."""
    out = playback(prob, m, U, G, exact=False)
    n = m.steps
    F = out["F"][:-1].reshape(m.intervals, n, -1)
    return F.max(axis=(1, 2)), F.min(axis=(1, 2))


def playback(prob: DrivingProblem, m: SingleShooting, U, G=None, exact: bool = True) -> dict:
    """The commands ``U`` (groups x ``m.intervals``) through the compiled stepping library
    at ``m``'s step: ``exact`` laws (the verification) or the plan's smooth ones.  Returns
    per step the coupler forces, the lead position and speed, and the energy."""
    tr = prob.train if exact else m.smooth_train(prob)
    if G is None:
        G, _ = prob.group_matrix()
    U = np.asarray(U, dtype=float).reshape(G.shape[1], m.intervals)
    ul = np.repeat(G @ U, m.steps, axis=1)              # each interval's command, every step
    return play_commands(tr, prob.catalogue, m.step(prob), np.hstack([ul, ul[:, -1:]]))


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


def play_commands(train, catalogue, step: float, ul, recovery: float = 1.0, S0=None) -> dict:
    """Locomotive commands ``ul`` (locomotives x (steps + 1): one column per step, then the
    end) through the compiled stepping library, no radio delay: per step the coupler
    forces [N], the lead's position [m] and speed [m/s]; the energy at the rims [J]
    (:func:`rim_energy`: ``energy`` with ``recovery`` of the ED brake's energy returned,
    ``energy_traction``, ``energy_braking``); from the state ``S0`` if given (else the
    train's packed initial state); ``S_end``, the state after the last step."""
    from symtrain.codegen.stepper import Stepper
    from symtrain.simulation.simulator import stepper_of
    model = model_for(train.structure())
    st = Stepper(stepper_of(model))
    S_packed, P = pack(model, train, catalogue)
    st.init(S_packed if S0 is None else np.asarray(S0, dtype=float), P, 0.0, step, 0)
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
            "energy_braking": E["braking"], "S_end": st.state()}


__all__ = ["DrivingProblem", "SingleShooting", "DrivingSolution", "single_shooting", "playback", "play_commands", "group_matrix",
           "rim_energy"]
