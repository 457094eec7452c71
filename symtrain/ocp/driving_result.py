"""The result of a horizon problem (:meth:`symtrain.ocp.driving.DrivingProblem.solve`): the
plan on the smooth model, its playback with the exact laws and the problem's figures, with
``summary()``, ``report()``, ``plot()``, ``save(folder)`` and ``DrivingSolution.load(folder)``.

A saved folder holds ``commands.csv`` (the command of each group per interval),
``trajectory.npz`` (the exact playback per step and the plan per interval, SI),
``summary.json`` (the figures and the problem) and ``drive.png``.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symtrain.core.saved import SavedResult, finish_figure, run_arrays

_PLAN = ("t", "u", "v_lead", "x_lead", "F_max", "F_min")


@dataclass(repr=False)
class DrivingSolution(SavedResult):
    FIGURE = "drive.png"
    SCALARS = ("energy", "success", "status", "objective", "iterations", "solve_seconds", "setup_seconds")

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
    exact: dict = field(default_factory=dict)     # the commands' playback with the exact laws (per step)
    problem: dict = field(default_factory=dict)   # the problem's figures (DrivingProblem.record), plain data

    @property
    def moved(self) -> bool:
        """Whether the exact run moves the train (IPOPT may stop at the smooth model's
        stationary point at rest: no useful strategy)."""
        ex = self.exact
        return bool(abs(ex["x_lead"][-1] - ex["x_lead"][0]) > 0.01 or abs(ex["v_lead"][-1] - ex["v_lead"][0]) > 0.01)

    def summary(self) -> dict:
        """The figures of the plan and of its exact playback (SI, JSON-ready)."""
        ex = self.exact
        return {"train": self.problem.get("train"), "status": self.status, "success": bool(self.success),
                "moved": self.moved, "iterations": self.iterations, "solve_s": self.solve_seconds,
                "plan_max_tension_N": float(self.F_max.max()), "exact_max_tension_N": float(ex["F"].max()),
                "exact_max_compression_N": float(-ex["F"].min()), "energy_J": float(ex["energy"])}

    def report(self) -> str:
        """The summary as text, in the user's units."""
        ex = self.exact
        return "\n".join([
            f"{self.problem.get('train')}: {self.status} after {self.iterations} iterations "
            f"({self.solve_seconds:.1f} s solve, {self.setup_seconds:.1f} s set-up)",
            f"  plan:  max tension {self.F_max.max() / 1e3:.1f} kN, max compression {-self.F_min.min() / 1e3:.1f} kN, "
            f"energy {self.energy / 1e6:.2f} MJ",
            f"  exact: max tension {ex['F'].max() / 1e3:.1f} kN, max compression {-ex['F'].min() / 1e3:.1f} kN, "
            f"energy {ex['energy'] / 1e6:.2f} MJ, distance {ex['x_lead'][-1] - ex['x_lead'][0]:.1f} m, "
            f"final speed {ex['v_lead'][-1] * 3.6:.1f} km/h"])

    def _t_steps(self) -> np.ndarray:
        return np.arange(len(self.exact["x_lead"])) * self.problem["step_s"]

    def plot(self, path) -> Path:
        """``drive.png``: the exact force envelope against the limits, the commands."""
        from symtrain.simulation.plots import _pyplot
        ex, pr = self.exact, self.problem
        plt = _pyplot()
        t = self._t_steps()
        fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        ax[0].fill_between(t, ex["F"].min(axis=1) / 1e3, ex["F"].max(axis=1) / 1e3, alpha=0.4, label="envelope (exact)")
        ax[0].axhline(pr["tension_max_N"] / 1e3, color="r", lw=0.8, label="limits")
        ax[0].axhline(-pr["compression_max_N"] / 1e3, color="r", lw=0.8)
        ax[0].set_ylabel("coupler force [kN]")
        ax[0].legend()
        for g, name in enumerate(self.groups):
            ax[1].step(self.t, np.append(self.u[:, g], self.u[-1, g]), where="post", label="+".join(name))
        ax[1].set_ylabel("command")
        ax[1].set_xlabel("time [s]")
        ax[1].legend()
        return finish_figure(plt, fig, path)

    def _files(self, tmp: Path) -> None:
        with open(tmp / "commands.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t_from_s", "t_to_s"] + ["+".join(g) for g in self.groups])
            for k in range(len(self.u)):
                w.writerow([f"{self.t[k]:.6g}", f"{self.t[k + 1]:.6g}"] + [f"{u:.6f}" for u in self.u[k]])
        ex = self.exact
        arrays = {"t": self._t_steps(), "F": ex["F"], "x_lead": ex["x_lead"], "v_lead": ex["v_lead"]}
        arrays.update({f"exact_{k}": np.asarray(v) for k, v in ex.items()})
        arrays.update({f"plan_{k}": getattr(self, k) for k in _PLAN})
        np.savez_compressed(tmp / "trajectory.npz", **arrays)

    def _record(self) -> dict:
        return {**super()._record(), "groups": [list(g) for g in self.groups], "problem": self.problem}

    @classmethod
    def _from_saved(cls, folder: Path, rec: dict, arrays: dict) -> "DrivingSolution":
        return cls(groups=[list(g) for g in rec["groups"]], exact=run_arrays(arrays, "exact_"), problem=rec["problem"],
                   **{k: arrays[f"plan_{k}"] for k in _PLAN}, **{k: rec[k] for k in cls.SCALARS})


__all__ = ["DrivingSolution"]
