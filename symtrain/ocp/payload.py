"""Gradient-based payload distribution: move cargo between wagons to lower a peak force.

The continuous counterpart of the GNA's wagon reordering: the payload of every wagon is a
decision variable within ``[0, capacity]``, the train's total payload is kept (the same
cargo, redistributed), and the objective is the smooth maximum of the coupler force over
couplers and the whole run (:func:`symtrain.ocp.sensitivity.sensitivity`), whose gradient
with respect to all payloads costs one adjoint sweep.  SLSQP (scipy) solves the problem;
the result is re-simulated with the exact (non-smooth) laws.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from symtrain.ocp.sensitivity import Method, PayloadGradient


@dataclass
class PayloadResult:
    payload: np.ndarray         # [kg] per vehicle (locomotives 0)
    J_before: float             # smooth peak [N]
    J_after: float
    exact_before: float         # exact peak of the re-simulated run [N]
    exact_after: float
    gradients: int              # adjoint sweeps (forward + backward) used
    iterations: int
    wall: float
    message: str


def optimise_payloads(train, catalogue, quantity: str = "max_tension", rho: float = 200.0,
                      F_ref: float = 1e5, max_iterations: int = 30) -> PayloadResult:
    """Redistribute ``train``'s total payload over its wagons to minimise the smooth peak
    ``quantity`` of its manoeuvre (see the module docstring)."""
    from scipy.optimize import minimize

    from symtrain.simulation.simulator import Simulator
    t0 = time.perf_counter()
    grad = PayloadGradient(train, catalogue, quantity, rho, F_ref, method=Method.SMOOTH)
    N = grad.model.N
    wag = np.array([not v.is_loco for v in grad.train.vehicles])
    cap = np.array([0.0 if v.is_loco else v.type.params["capacity"] for v in grad.train.vehicles])
    p0 = np.array([v.payload for v in grad.train.vehicles])
    total = p0[wag].sum()
    scale = 1e4                      # kg per unit of the decision variable
    count = [0]
    memo: dict = {}

    def evaluate(z):
        key = z.tobytes()
        if key not in memo:
            p = np.zeros(N)
            p[wag] = z * scale
            g, _, dpay = grad(p)
            count[0] += 1
            memo.clear()
            memo[key] = (g.J / F_ref, dpay[wag] * scale / F_ref)
        return memo[key]

    z0 = p0[wag] / scale
    J0 = evaluate(z0)[0] * F_ref
    res = minimize(lambda z: evaluate(z)[0], z0, jac=lambda z: evaluate(z)[1], method="SLSQP",
                   bounds=[(0.0, c / scale) for c in cap[wag]],
                   constraints=[{"type": "eq", "fun": lambda z: (z.sum() * scale - total) / scale,
                                 "jac": lambda z: np.ones_like(z)}],
                   options={"maxiter": max_iterations, "ftol": 1e-6})
    z = np.clip(res.x, 0.0, cap[wag] / scale)
    J1 = evaluate(z)[0] * F_ref
    best = np.zeros(N)
    best[wag] = z * scale

    def exact(payloads):
        r = Simulator(train.with_payloads(payloads), catalogue).run()
        return float(r.max_tension.max() if quantity == "max_tension" else r.max_compression.max())
    return PayloadResult(best, J0, J1, exact(p0), exact(best), count[0], int(res.nit),
                         time.perf_counter() - t0, str(res.message))


__all__ = ["PayloadResult", "optimise_payloads"]
