"""Gradient-based payload distribution: move cargo between wagons to lower a peak force.

The continuous counterpart of the GNA's wagon reordering: the payload of every wagon is a
decision variable within ``[0, capacity]``, the train's total payload is kept (the same
cargo, redistributed), and the objective is the smooth maximum of the coupler force over
couplers and the whole run (:func:`symtrain.ocp.sensitivity.sensitivity`), whose gradient
with respect to all payloads costs one adjoint sweep.  SLSQP (scipy) solves the problem;
the result is re-simulated with the exact (non-smooth) laws.

Problem (:class:`PayloadProblem`, a description) -> method (:class:`GradientPayloads`, its
settings) -> result (:class:`PayloadResult`: summary, report, plot, save and load).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from symtrain.core.saved import SavedResult, finish_figure, labelled
from symtrain.ocp.sensitivity import Method, PayloadGradient


@dataclass(frozen=True)
class PayloadProblem:
    """Move cargo between ``train``'s wagons to lower the peak ``quantity`` (``max_tension``
    or ``max_compression``) of its manoeuvre: the payloads within ``[0, capacity]``, their
    total kept.  A description only (:meth:`solve` takes the method)."""

    train: object
    catalogue: object
    quantity: str = "max_tension"

    def solve(self, method: "GradientPayloads | None" = None) -> "PayloadResult":
        return (method or GradientPayloads()).solve(self)


@dataclass(frozen=True)
class GradientPayloads:
    """SLSQP (scipy) on the smooth peak (log-sum-exp of sharpness ``rho`` on F / ``F_ref``)
    and its adjoint gradient, at most ``max_iterations``; the answer re-simulated with the
    exact laws (the simulator's peak before and after)."""

    rho: float = 200.0
    F_ref: float = 1e5          # [N]
    max_iterations: int = 30

    def solve(self, prob: PayloadProblem) -> "PayloadResult":
        return _slsqp(prob, self)


@dataclass(repr=False)
class PayloadResult(SavedResult):
    """The payloads [kg] per vehicle (locomotives 0) before and after, the smooth peak J
    [N] the method minimised and the simulator's exact peak [N] before and after.  Saved as
    ``summary.json``, ``trajectory.npz`` (the payloads) and ``payloads.png``."""

    FIGURE = "payloads.png"
    SCALARS = ("J_before", "J_after", "exact_before", "exact_after", "gradients", "iterations", "wall", "message",
               "quantity", "vehicles", "method", "train")

    payload: np.ndarray         # [kg] per vehicle after (locomotives 0)
    J_before: float             # smooth peak [N]
    J_after: float
    exact_before: float         # exact peak of the re-simulated run [N]
    exact_after: float
    gradients: int              # adjoint sweeps (forward + backward) used
    iterations: int
    wall: float
    message: str
    payload_before: np.ndarray | None = None   # [kg] per vehicle
    capacity: np.ndarray | None = None         # [kg] per vehicle (locomotives 0)
    quantity: str = "max_tension"
    vehicles: list = ()
    method: dict | None = None                 # the method's settings
    train: str = ""

    @property
    def change(self) -> float:
        """The simulator's peak after over before, minus 1 (nan without a peak before)."""
        return self.exact_after / self.exact_before - 1 if self.exact_before else float("nan")

    def summary(self) -> dict:
        return {"train": self.train, "quantity": self.quantity, "exact_before_N": self.exact_before,
                "exact_after_N": self.exact_after, "change": self.change, "smooth_before_N": self.J_before,
                "smooth_after_N": self.J_after, "gradients": self.gradients, "iterations": self.iterations,
                "message": self.message, "method": self.method,
                "payload_after_kg": {v: float(x) for v, x in zip(self.vehicles, self.payload)}}

    def report(self) -> str:
        q = self.quantity.replace("_", " ")
        moved = np.abs(self.payload - self.payload_before) if self.payload_before is not None else self.payload * 0
        return (f"{self.train}: {q} {self.exact_before / 1e3:.1f} -> {self.exact_after / 1e3:.1f} kN "
                f"({100 * self.change:+.1f} %, the simulator's; the smooth peak minimised "
                f"{self.J_before / 1e3:.1f} -> {self.J_after / 1e3:.1f} kN) after {self.iterations} iterations, "
                f"{self.gradients} adjoint sweeps, {self.wall:.1f} s; {moved.sum() / 2e3:.1f} t of cargo moved "
                f"({self.message})")

    def plot(self, path):
        """Payload per position before and after, with each wagon's capacity."""
        from symtrain.simulation.plots import _pyplot
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(9, 3.8))
        k = np.arange(len(self.payload))
        if self.capacity is not None:
            ax.bar(k, self.capacity / 1e3, color="0.9", label="capacity")
        if self.payload_before is not None:
            ax.step(k, self.payload_before / 1e3, where="mid", color="0.4", label="before")
        ax.step(k, self.payload / 1e3, where="mid", color="C0", label="after")
        labelled(ax, "vehicle (head = 0)", "payload [t]",
                 f"{self.train}: {self.quantity.replace('_', ' ')} {100 * self.change:+.1f} % (exact re-run)")
        return finish_figure(plt, fig, path)

    ARRAYS = ("payload", "payload_before", "capacity")

    @classmethod
    def _from_saved(cls, folder, rec: dict, a: dict) -> "PayloadResult":
        return cls(**cls._saved_arrays(a), **{k: rec[k] for k in cls.SCALARS})


def optimise_payloads(train, catalogue, quantity: str = "max_tension", rho: float = 200.0,
                      F_ref: float = 1e5, max_iterations: int = 30) -> PayloadResult:
    """Redistribute ``train``'s total payload over its wagons to minimise the smooth peak
    ``quantity`` of its manoeuvre (see the module docstring): :class:`PayloadProblem` solved
    by :class:`GradientPayloads`."""
    return PayloadProblem(train, catalogue, quantity).solve(GradientPayloads(rho, F_ref, max_iterations))


def _slsqp(prob: PayloadProblem, method: GradientPayloads) -> PayloadResult:
    from scipy.optimize import minimize

    from symtrain.simulation.simulator import Simulator
    train, catalogue, quantity = prob.train, prob.catalogue, prob.quantity
    rho, F_ref, max_iterations = method.rho, method.F_ref, method.max_iterations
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
    return PayloadResult(payload=best, J_before=J0, J_after=J1, exact_before=exact(p0), exact_after=exact(best),
                         gradients=count[0], iterations=int(res.nit), wall=time.perf_counter() - t0,
                         message=str(res.message), payload_before=p0, capacity=cap, quantity=quantity,
                         vehicles=[v.name for v in grad.train.vehicles], method=dataclasses.asdict(method),
                         train=train.name)


__all__ = ["PayloadProblem", "GradientPayloads", "PayloadResult", "optimise_payloads"]
