"""The result of a route plan (:func:`symtrain.ocp.route.quasi_static`): the plan, its exact
playback and the problem's figures, with the house's ``summary()``, ``report()``,
``plot()``, ``save(folder)`` and ``RouteSolution.load(folder)``.

A saved folder holds ``commands.csv`` (the commands per group at the knots, linear between;
with the air brake the brake-pipe reduction held from each knot [bar]), ``trajectory.npz``
(the exact playback per step and the plan per node, SI), ``rounds.json`` (per correction
round: plan and exact peaks, IPOPT status), ``summary.json`` (the figures and the problem)
and ``route.png``.
"""
from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symtrain.core.saved import SavedResult, finish_figure, run_arrays



@dataclass(repr=False)
class RouteSolution(SavedResult):
    FIGURE = "route.png"
    SCALARS = ("energy_plan", "success", "status", "iterations", "solve_seconds", "playback_seconds", "setup_seconds")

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
    air: np.ndarray | None = None  # (knots - 1,) air-brake level from each knot on [x full service], if planned
    problem: dict = field(default_factory=dict)   # the problem's figures (route.problem_record), plain data

    @property
    def agreement(self) -> dict:
        """Relative differences of the exact playback from the plan: tension and compression
        peaks (per limit) and the distance run (per distance); and the exact run's largest
        excess over the line speed anywhere along the train (per limit, <= 0: kept)."""
        pb, last = self.playback, self.history[-1]
        return {"tension": abs(pb["F"].max() - self.F_plan.max()) / self.limits[0],
                "compression": abs(pb["F"].min() - self.Fc_plan.min()) / self.limits[1],
                "arrival": abs(last["exact_distance_m"] - last["plan_distance_m"]) / last["plan_distance_m"],
                "speed": last["exact_speed_excess"]}

    def _air_knots(self):
        """The air-brake level at every knot (the last interval's also at the end), or None."""
        return None if self.air is None else np.append(self.air, self.air[-1])

    def summary(self) -> dict:
        """The figures of the plan and of its exact playback (SI, JSON-ready)."""
        pb, last, pr = self.playback, self.history[-1], self.problem
        full_service = pr.get("full_service_reduction_Pa", np.nan)
        return {
            "train": pr.get("train"), "status": self.status, "success": bool(self.success),
            "rounds": len(self.history), "knots": len(self.t_knots), "iterations": self.iterations,
            "setup_s": self.setup_seconds, "solve_s": self.solve_seconds, "playback_s": self.playback_seconds,
            "plan_max_tension_N": last["plan_tension_N"], "plan_max_compression_N": -last["plan_compression_N"],
            "exact_max_tension_N": last["exact_tension_N"], "exact_max_compression_N": -last["exact_compression_N"],
            "exact_distance_m": last["exact_distance_m"], "exact_final_speed_m_s": float(pb["v_lead"][-1]),
            "energy_J": float(pb["energy"]), "traction_energy_J": float(pb["energy_traction"]),
            "ed_brake_energy_J": float(pb["energy_braking"]), "recovery": pr.get("recovery"),
            "plan_energy_J": float(self.energy_plan), "agreement": self.agreement,
            "windows": [{"position_m": x, "earliest_s": lo, "latest_s": hi, "exact_pass_s": t_pass}
                        for (x, lo, hi), t_pass in zip(pr.get("windows", ()), last["exact_window_pass_s"])],
            "stops": [{"position_m": x, "arrival_s": ta, "departure_s": td, "exact_position_m": xs,
                       "exact_departure_speed_m_s": vs}
                      for (x, ta, td), xs, vs in zip(pr.get("stops", ()), last.get("exact_stop_m", ()),
                                                     last.get("exact_stop_departure_speed", ()))],
            "air_brake_max_reduction_Pa": None if self.air is None else float(self.air.max() * full_service)}

    def report(self) -> str:
        """The summary as text, in the user's units."""
        pb, last, ag, pr = self.playback, self.history[-1], self.agreement, self.problem
        lines = [f"{pr.get('train')}: {self.status} after {len(self.history)} rounds, {self.iterations} IPOPT "
                 f"iterations ({self.setup_seconds:.1f} s set-up, {self.solve_seconds:.1f} s solve, "
                 f"{self.playback_seconds:.1f} s playback)",
                 f"  plan:  max tension {last['plan_tension_N'] / 1e3:.1f} kN, max compression "
                 f"{-last['plan_compression_N'] / 1e3:.1f} kN, energy {self.energy_plan / 1e6:.1f} MJ",
                 f"  exact: max tension {last['exact_tension_N'] / 1e3:.1f} kN, max compression "
                 f"{-last['exact_compression_N'] / 1e3:.1f} kN, energy {pb['energy'] / 1e6:.1f} MJ (traction "
                 f"{pb['energy_traction'] / 1e6:.1f}, ED brake {pb['energy_braking'] / 1e6:.1f} MJ), distance "
                 f"{last['exact_distance_m']:.1f} m, final speed {pb['v_lead'][-1] * 3.6:.2f} km/h",
                 f"  agreement: tension {100 * ag['tension']:.2f} %, compression {100 * ag['compression']:.2f} % "
                 f"(of the limits), arrival {100 * ag['arrival']:.3f} %; at rest at {self.t[-1]:.1f} s",
                 f"  line speed along the whole train: at most {100 * (1 + ag['speed']):.1f} % of the limit in force"]
        for (x, lo, hi), t_pass in zip(pr.get("windows", ()), last["exact_window_pass_s"]):
            lines.append(f"  window: {x:.0f} m between {lo:.1f} and {hi:.1f} s, passed at {t_pass:.1f} s (exact)")
        for (x, ta, td), xs, vs in zip(pr.get("stops", ()), last.get("exact_stop_m", ()),
                                       last.get("exact_stop_departure_speed", ())):
            lines.append(f"  stop: {x:.0f} m from {ta:.1f} to {td:.1f} s; the exact head at {xs:.1f} m, "
                         f"{vs * 3.6:.2f} km/h at the departure")
        if self.air is not None:
            lines.append(f"  air brake: up to {self.air.max() * pr['full_service_reduction_Pa'] / 1e5:.2f} bar "
                         f"brake-pipe reduction ({100 * self.air.max():.0f} % of a full-service application)")
        return "\n".join(lines)

    def plot(self, path) -> Path:
        """``route.png``: the exact force envelope against the plan and the limits, the speed
        along the route against the line speed, the commands (and the air brake)."""
        from symtrain.simulation.plots import _pyplot
        pb, pr = self.playback, self.problem
        plt = _pyplot()
        fig, ax = plt.subplots(3, 1, figsize=(9, 8))
        t = pb["t"]
        ax[0].fill_between(t, pb["F"].min(axis=1) / 1e3, pb["F"].max(axis=1) / 1e3, alpha=0.4,
                           label="in-train force envelope (exact)")
        ax[0].plot(self.t, self.F_plan.max(axis=1) / 1e3, "k--", lw=0.8, label="plan (corrected)")
        ax[0].plot(self.t, self.Fc_plan.min(axis=1) / 1e3, "k--", lw=0.8)
        ax[0].axhline(self.limits[0] / 1e3, color="r", lw=0.8, label="limits")
        ax[0].axhline(-self.limits[1] / 1e3, color="r", lw=0.8)
        ax[0].set_xlabel("time [s]")
        ax[0].set_ylabel("coupler force [kN]")
        ax[0].legend(fontsize=8)
        x = pb["x_lead"] - pb["x_lead"][0]
        ax[1].plot(x / 1e3, pb["v_lead"] * 3.6, label="speed (exact)")
        sl = pr.get("speed_limits", [])
        if sl:
            xs = [max(a, 0.0) for a, _ in sl] + [pr["distance_m"]]
            ax[1].step(np.array(xs) / 1e3, [v * 3.6 for _, v in sl] + [sl[-1][1] * 3.6], where="post",
                       color="r", lw=0.8, label="line speed")
        ax[1].set_xlabel("distance [km]")
        ax[1].set_ylabel("speed [km/h]")
        ax[1].legend(fontsize=8)
        for g, name in enumerate(self.groups):
            ax[2].plot(t, pb["u"][g], label="+".join(name))
        if self.air is not None:
            ax[2].step(self.t_knots, -self._air_knots(), where="post", color="k", lw=0.9,
                       label="air brake (- x full service)")
        ax[2].set_xlabel("time [s]")
        ax[2].set_ylabel("command [-]")
        ax[2].legend(fontsize=8)
        return finish_figure(plt, fig, path)

    def _files(self, tmp: Path) -> None:
        with open(tmp / "commands.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            air_knots = self._air_knots()
            air = None if air_knots is None else air_knots * self.problem["full_service_reduction_Pa"] / 1e5
            w.writerow(["t_s"] + ["+".join(g) for g in self.groups] + ([] if air is None else ["air_brake_bar"]))
            for k, t in enumerate(self.t_knots):
                w.writerow([f"{t:.6g}"] + [f"{u:.6f}" for u in self.u[k]] + ([] if air is None else [f"{air[k]:.4f}"]))
        pb = self.playback
        arrays = {"t": pb["t"], "F": pb["F"], "x_lead": pb["x_lead"], "v_lead": pb["v_lead"], "u": pb["u"].T,
                  "plan_t": self.t, "plan_s": self.s, "plan_v": self.v, "plan_F_max": self.F_plan,
                  "plan_F_min": self.Fc_plan, "t_knots": self.t_knots, "u_knots": self.u}
        arrays.update({f"playback_{k}": np.asarray(v) for k, v in pb.items()})
        if self.air is not None:
            arrays["air"] = self.air
        np.savez_compressed(tmp / "trajectory.npz", **arrays)
        (tmp / "rounds.json").write_text(json.dumps(self.history, indent=1))

    def _record(self) -> dict:
        return {**super()._record(), "groups": [list(g) for g in self.groups], "problem": self.problem,
                "limits": list(self.limits)}

    @classmethod
    def _from_saved(cls, folder: Path, rec: dict, a: dict) -> "RouteSolution":
        return cls(t_knots=a["t_knots"], u=a["u_knots"], t=a["plan_t"], s=a["plan_s"], v=a["plan_v"],
                   F_plan=a["plan_F_max"], Fc_plan=a["plan_F_min"], air=a.get("air"),
                   groups=[list(g) for g in rec["groups"]], playback=run_arrays(a, "playback_"),
                   history=json.loads((folder / "rounds.json").read_text()), limits=tuple(rec["limits"]),
                   problem=rec["problem"], **{k: rec[k] for k in cls.SCALARS})


__all__ = ["RouteSolution"]
