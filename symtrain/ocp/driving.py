"""Driving strategy with in-train force limits, by direct multiple shooting.

The problem (description) is separate from its transcription (``solve``):

.. math::

    \\min_{u_0..u_{N-1}} \\; -w_v\\, v_{lead}(T) + \\sum_k \\big(w_u u_k^2 + w_{du} (u_k - u_{k-1})^2\\big)

    \\text{s.t.}\\quad X_{k+1} = \\Phi(X_k, u_k), \\quad
    -F_{C,max} \\le F_{c,i}(X_k) \\le F_{T,max} \\;\\forall i, k, \\quad -1 \\le u_k \\le 1

``u`` is the traction (+) / electric-brake (-) command of every locomotive, held over each
of the N intervals; :math:`\\Phi` is ``steps`` fixed steps of the train model
(:attr:`symtrain.model.Model.step_commanded`, the same equations the simulator compiles),
looped with ``mapaccum`` — never unrolled.  The model is built with its smooth variants
(gradients), and the NLP is solved by IPOPT (limited-memory Hessian).  Coupler forces are
constrained at the interval boundaries.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from symtrain.components.locomotive import MAX_STABLE_STEP
from symtrain.core.options import Smoothing
from symtrain.model import model_for, pack


@dataclass
class DrivingSolution:
    t: np.ndarray            # interval boundaries [s]
    u: np.ndarray            # command per interval
    v_lead: np.ndarray       # lead speed at the boundaries [m/s]
    F_max: np.ndarray        # largest tension at each boundary [N]
    F_min: np.ndarray        # largest compression (negative) at each boundary [N]
    success: bool
    status: str
    objective: float


@dataclass
class DrivingProblem:
    """Optimal command of ``train`` over ``horizon`` seconds.

    Parameters
    ----------
    train, catalogue
        The train (its structure is rebuilt with smooth laws).
    horizon : float
        [s]
    intervals : int
        Control intervals N.
    steps : int
        Fixed steps per interval (step = horizon / (intervals * steps)).
    tension_max, compression_max : float
        In-train force limits [N] (compression as a positive number).
    w_speed, w_u, w_du : float
        Weights of the final speed [1/(m/s)], the command and its changes.
    """

    train: object
    catalogue: object
    horizon: float
    intervals: int = 20
    steps: int = 50
    tension_max: float = 400e3
    compression_max: float = 400e3
    w_speed: float = 1.0
    w_u: float = 1e-3
    w_du: float = 1e-2

    def _model(self):
        tr = self.train
        sim = replace(tr.simulation, smoothing=Smoothing(enabled=True, width=1e-4))
        tr = replace(tr, simulation=sim)
        return tr, model_for(tr.structure())

    def solve(self, ipopt: dict | None = None) -> DrivingSolution:
        tr, model = self._model()
        S0, P0 = pack(model, tr, self.catalogue)
        N, M = self.intervals, self.steps
        h = self.horizon / (N * M)
        if tr.locos and h > MAX_STABLE_STEP:
            raise ValueError(f"step {h * 1e3:.1f} ms: with locomotives the slip splitting needs "
                             f"<= {MAX_STABLE_STEP * 1e3:.0f} ms; raise `steps` or lower `intervals`")
        nS = model.states.size
        Xa = ca.MX.sym("Xa", nS + 1)            # state and time: time-dependent inputs fire
        Pm = ca.MX.sym("P", model.params.size)
        u = ca.MX.sym("u")
        step = model.step_commanded(S=Xa[:nS], P=Pm, t=Xa[nS], h=h, u=u)
        g = ca.Function("g", [Xa, Pm, u], [ca.vertcat(step["S_next"], Xa[nS] + h)])
        Phi = g.mapaccum("Phi", M)
        X, tt = ca.MX.sym("X", nS), ca.MX.sym("t")
        forces = ca.Function("forces", [X, Pm, tt],
                             [model.step_commanded(S=X, P=Pm, t=tt, h=h, u=0.0)["F"]])
        lead = int(tr.lead)
        v_off = model.states.blocks["v"].offset + lead
        t_node = [k * M * h for k in range(N + 1)]

        # states are scaled to O(1) by the typical magnitudes the components declare
        # (metres, m/s, kN, bar, ...): IPOPT fails on the raw mix
        D = np.ones(nS)
        for b in model.states.blocks.values():
            D[b.slice()] = b.scale
        opti = ca.Opti()
        Z = opti.variable(model.states.size, N + 1)
        Xs = ca.diag(D) @ Z
        U = opti.variable(N)
        P = opti.parameter(model.params.size)
        opti.set_value(P, P0)
        opti.subject_to(Z[:, 0] == S0 / D)
        J = -self.w_speed * Xs[v_off, N]
        F_scale = max(self.tension_max, self.compression_max)
        for k in range(N):
            nxt = Phi(ca.vertcat(Xs[:, k], t_node[k]), P, U[k])
            opti.subject_to(Z[:, k + 1] == nxt[:nS, -1] / D)
            F = forces(Xs[:, k + 1], P, t_node[k + 1]) / F_scale
            opti.subject_to(opti.bounded(-self.compression_max / F_scale, F, self.tension_max / F_scale))
            J = J + self.w_u * U[k] ** 2
            if k:
                J = J + self.w_du * (U[k] - U[k - 1]) ** 2
        opti.subject_to(opti.bounded(-1, U, 1))
        opti.minimize(J)
        # initial guess: a coasting simulation
        guess = [S0]
        for k in range(N):
            guess.append(np.array(Phi(np.append(guess[-1], t_node[k]), P0, 0.0))[:nS, -1])
        opti.set_initial(Z, np.array(guess).T / D[:, None])
        opti.set_initial(U, 0.0)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": 300,
                "ipopt.tol": 1e-6}
        opts.update(ipopt or {})
        opti.solver("ipopt", opts)
        try:
            sol = opti.solve()
            ok, stats = True, sol.stats()
            val = sol.value
        except RuntimeError:
            ok, stats = False, opti.stats()
            val = opti.debug.value
        Xv, Uv = np.array(val(Xs)), np.array(val(U)).ravel()
        Fs = np.array([np.array(forces(Xv[:, k], P0, t_node[k])).ravel() for k in range(N + 1)])
        return DrivingSolution(np.linspace(0, self.horizon, N + 1), Uv, Xv[v_off, :],
                               Fs.max(axis=1), Fs.min(axis=1), ok and stats.get("success", False),
                               str(stats.get("return_status")), float(val(J)))
