"""The results of :mod:`symtrain.ocp.sensitivity` in the house pattern
(:class:`~symtrain.core.saved.SavedResult`): a peak's derivatives with respect to every
payload and runtime parameter (:class:`Sensitivity`), every run output's with respect to a
few named parameters (:class:`Tangents`); each says ``summary()`` (SI, JSON-ready) and
``report()`` (the command's text), draws itself, saves a folder and loads back.  With them,
the words both use: the methods (:class:`Method`), the verdicts (:class:`Response`), the
outputs and their units."""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from symtrain.core.saved import SavedResult, finish_figure, labelled


class Method(str, enum.Enum):
    """Which derivative (module docstring)."""
    SCALE = "scale"     # of the simulator's response averaged over +- the scale (runs of the exact laws)
    LOCAL = "local"     # of the exact discrete map at the point (adjoint / tangent of the exact laws)
    SMOOTH = "smooth"   # of the smooth variant of every law (optimisation)


class Response(str, enum.Enum):
    """How the simulator's response looks at the scale of a ``scale`` derivative."""
    SMOOTH = "smooth"         # the one-sided differences agree within 2 RUGGED |D|
    RUGGED = "rugged"         # they do not: the derivative at this scale is not a local slope
    ONE_SIDED = "one-sided"   # the parameter sits at a bound (an empty or full wagon): one side only


RUGGED = 0.1             # |D+ - D-| / 2 beyond this share of |D|: rugged at that scale

RUN_OUTPUTS = {
    "max_tension": ("N", "largest coupler tension over couplers and steps"),
    "max_compression": ("N", "largest coupler compression, as a magnitude"),
    "final_speed": ("m/s", "speed of the head at the end of the run"),
    "distance": ("m", "distance run by the head; the stopping distance when the train stands at the end"),
}

TANGENT_OUTPUTS = {
    "max_tension": ("N", "largest coupler tension over couplers and steps (derivative at the argmax)"),
    "max_compression": ("N", "largest coupler compression, as a magnitude (derivative at the argmax)"),
    "smooth_max_tension": ("N", "the log-sum-exp maximum of the adjoint"),
    "smooth_max_compression": ("N", "the same for the compression"),
    "final_speed": ("m/s", "speed of the head at the end of the run"),
    "distance": ("m", "distance run by the head; the stopping distance when the train stands at the end"),
}


PAYLOAD = "payload:"     # a parameter named payload:<vehicle>, per kg


def payload_vehicle(name: str) -> str | None:
    """The vehicle of a parameter named ``payload:<vehicle>``; None for a runtime entry."""
    return name[len(PAYLOAD):] if name.startswith(PAYLOAD) else None


def _finite_or_none(x) -> float | None:
    return float(x) if np.isfinite(x) else None


@dataclass(repr=False)
class Sensitivity(SavedResult):
    """A force peak of ``train``'s manoeuvre and its derivative with respect to every
    vehicle's payload by ``method`` (SI: N, N/kg), and the local derivative with respect to
    every runtime parameter (``dJ_dP``; the smooth model's for :attr:`Method.SMOOTH`).
    Saved as ``summary.json``, ``trajectory.npz`` (the arrays) and ``sensitivity.png``."""

    FIGURE = "sensitivity.png"
    SCALARS = ("quantity", "method", "value", "names", "vehicles", "wall", "setup", "scale", "response", "exact",
               "gap_bound", "simulations", "train", "is_loco")
    ARRAYS = ("dJ_dpayload", "dJ_dP", "one_sided", "local_dpayload", "spread", "P")

    quantity: str
    method: Method
    value: float                 # the peak [N]: the simulator's (scale, local) or the smooth maximum J (smooth)
    dJ_dpayload: np.ndarray      # [N/kg] per vehicle (0 for locomotives), by ``method``
    dJ_dP: np.ndarray            # [N per unit] per runtime parameter, by the adjoint (local or smooth)
    names: list                  # (block, entry, instance) per runtime parameter
    vehicles: list
    wall: float                  # seconds: the runs and the sweep
    setup: float = 0.0           # seconds: building (or loading) the compiled kernels, the maps
    scale: float = 0.0           # [kg] half-width of the payload intervals (scale)
    one_sided: np.ndarray | None = None     # (vehicles, 2): D-, D+ [N/kg] (scale; nan at a bound)
    response: list | None = None            # per vehicle: Response (scale; None for locomotives)
    local_dpayload: np.ndarray | None = None  # [N/kg] the exact map's derivative at the point (scale, local)
    exact: float = float("nan")  # smooth: the exact max over the smooth run [N]
    gap_bound: float = 0.0       # smooth: J - exact <= gap_bound [N]
    simulations: float = 0.0     # cost in simulations of the same run (scale: runs; + the sweep)
    train: str = ""              # the train's name
    spread: np.ndarray | None = None        # [N/kg] scale: largest departure of a half-interval slope from D
    P: np.ndarray | None = None             # the runtime parameters at the point (SI; the smooth model's for smooth)
    is_loco: tuple = ()                     # per vehicle

    def largest(self, n: int = 10) -> list[tuple[str, float]]:
        """The ``n`` runtime parameters with the largest |dJ/dP| (local or smooth)."""
        rows = [(f"{b}.{e}[{i}]", g) for (b, e, i), g in zip(self.names, self.dJ_dP) if g != 0.0]
        return sorted(rows, key=lambda r: -abs(r[1]))[:n]

    def summary(self) -> dict:
        """JSON-ready: the peak, the method and scale, every vehicle's derivative [N/kg] with
        its one-sided differences and verdict."""
        rows = []
        for i, name in enumerate(self.vehicles):
            r = {"vehicle": name, "dJ_dpayload_N_per_kg": float(self.dJ_dpayload[i])}
            if self.one_sided is not None:
                r["one_sided_N_per_kg"] = [_finite_or_none(x) for x in self.one_sided[i]]
                r["response"] = None if self.response[i] is None else self.response[i].value
                r["spread_N_per_kg"] = _finite_or_none(self.spread[i])
            if self.local_dpayload is not None:
                r["local_N_per_kg"] = float(self.local_dpayload[i])
            rows.append(r)
        d = {"train": self.train, "quantity": self.quantity, "method": self.method.value, "value_N": self.value,
             "scale_kg": self.scale, "simulations": self.simulations, "vehicles": rows}
        if self.method is Method.SMOOTH:
            d.update(exact_N=self.exact, gap_bound_N=self.gap_bound)
        return d

    def relative_effects(self) -> np.ndarray:
        """d J / d ln(p) [N] of every runtime parameter (``dJ_dP`` x its value), the
        components' own parameters only (geometry, placement and tables are not physical
        knobs): 0 elsewhere."""
        comp = np.array([b in ("veh", "loco", "driver") or b.startswith("cp_") for b, _, _ in self.names])
        return np.where(comp, self.dJ_dP * self.P, 0.0)

    def report(self, top: int = 10) -> str:
        """What ``symtrain sensitivity`` prints: the peak and what its derivatives are, the
        ``top`` wagons by |dJ/dpayload| (kN per tonne) with their verdicts, and the ``top``
        component parameters by relative effect."""
        q = self.quantity.replace("_", " ")
        if self.method is Method.SMOOTH:
            lines = [f"{self.train}: SMOOTH model (for optimisation; not the simulator's values): smooth {q} "
                     f"{self.value / 1e3:.2f} kN (its exact max {self.exact / 1e3:.2f} kN, smooth - exact <= "
                     f"{self.gap_bound / 1e3:.2f} kN); adjoint {self.wall:.2f} s (+ {self.setup:.2f} s set-up)"]
        elif self.method is Method.LOCAL:
            lines = [f"{self.train}: {q} {self.value / 1e3:.2f} kN (the simulator's); derivatives of the exact map at "
                     f"the point (adjoint, {self.wall:.2f} s + {self.setup:.2f} s set-up): rugged at the scale of a "
                     f"few kg, see --method scale"]
        else:
            lines = [f"{self.train}: {q} {self.value / 1e3:.2f} kN (the simulator's); d/d(payload) over "
                     f"+-{self.scale:g} kg: the response averaged over the interval, {self.simulations:.0f} runs of "
                     f"the exact laws ({self.wall:.1f} s + {self.setup:.1f} s set-up)"]
        wag = [i for i, loco in enumerate(self.is_loco) if not loco]
        lines.append(f"  largest d({q})/d(payload), kN per tonne:")
        for i in sorted(wag, key=lambda i: -abs(self.dJ_dpayload[i]))[:top]:
            row = f"    {self.vehicles[i]:<12} {self.dJ_dpayload[i]:+10.4f}"     # N/kg == kN/t
            if self.method is Method.SCALE:
                m, p = self.one_sided[i]
                row += (f" +- {self.spread[i]:.4f}  {self.response[i].value:<9} one-sided {m:+.4f} / {p:+.4f}  "
                        f"local {self.local_dpayload[i]:+.4f}")
            lines.append(row)
        if self.method is Method.SCALE:
            rugged = [self.vehicles[i] for i in wag if self.response[i] is Response.RUGGED]
            one = [self.vehicles[i] for i in wag if self.response[i] is Response.ONE_SIDED]
            lines.append(f"  rugged at +-{self.scale:g} kg (a half-interval slope departs from the interval's by more "
                         f"than {2 * RUGGED:.0%}: the value is the interval's mean slope, not a local one): "
                         + (", ".join(rugged) if rugged else "none"))
            if one:
                lines.append("  one-sided (empty or full wagon): " + ", ".join(one))
        lines.append("  largest runtime parameters by relative effect d J / d ln(p) [kN] ("
                     + ("smooth model" if self.method is Method.SMOOTH else "local: the exact map at the point") + "):")
        rel = self.relative_effects()
        for j in np.argsort(-np.abs(rel))[:top]:
            b, e, inst = self.names[j]
            lines.append(f"    {b}.{e} [{inst}]".ljust(44) + f"{rel[j] / 1e3:+10.3f}")
        return "\n".join(lines)

    def plot(self, path):
        """Bar chart of the derivative per vehicle (head = 0) [N/kg]: with the scale method
        the one-sided differences as a range, rugged vehicles hatched, the local derivative
        as dots."""
        from symtrain.simulation.plots import _pyplot
        plt = _pyplot()
        n = len(self.vehicles)
        fig, ax = plt.subplots(figsize=(9, 3.8))
        rugged = [r is Response.RUGGED for r in (self.response or [None] * n)]
        ax.bar(range(n), self.dJ_dpayload, color=["C3" if r else "C0" for r in rugged],
               label=f"{self.method.value}" + (f" (+-{self.scale:g} kg)" if self.method is Method.SCALE else ""))
        if self.one_sided is not None:
            ok = np.isfinite(self.one_sided).any(axis=1)        # locomotives: none
            lo, hi = np.nanmin(self.one_sided[ok], axis=1), np.nanmax(self.one_sided[ok], axis=1)
            ax.vlines(np.arange(n)[ok], lo, hi, color="k", lw=1, label="one-sided differences")
        if self.local_dpayload is not None and self.method is Method.SCALE:
            ax.plot(range(n), self.local_dpayload, "k.", ms=3, label="local (exact map at the point)")
        labelled(ax, "vehicle (head = 0); red: rugged at this scale",
                 f"d {self.quantity.replace('_', ' ')} / d payload [N/kg]")
        return finish_figure(plt, fig, path)

    @classmethod
    def _from_saved(cls, folder, rec: dict, a: dict) -> "Sensitivity":
        rec = {k: rec[k] for k in cls.SCALARS}
        rec.update(method=Method(rec["method"]), names=[tuple(n) for n in rec["names"]], is_loco=tuple(rec["is_loco"]),
                   response=None if rec["response"] is None else [None if r is None else Response(r)
                                                                  for r in rec["response"]])
        return cls(**rec, **cls._saved_arrays(a))


@dataclass(repr=False)
class Tangents(SavedResult):
    """Run outputs and their derivatives with respect to a few parameters by ``method``:
    the scale derivative from runs of the simulator, or forward mode
    (:mod:`symtrain.codegen.tangent`) of the exact (local) or the smooth laws.  Saved as
    ``summary.json`` (everything: a few numbers per parameter), ``trajectory.npz`` (the
    derivatives, ``d_<output>``) and ``tangents.png``."""

    FIGURE = "tangents.png"
    SCALARS = ("wrt", "values", "at_rest", "where", "wall", "setup", "method", "intervals", "one_sided", "response",
               "train", "at")

    wrt: list                  # the parameters, as named ("payload:<vehicle>" or "<block>.<entry>[<instance>]")
    values: dict               # output -> value [SI, TANGENT_OUTPUTS]: the simulator's (scale, local)
    derivatives: dict          # output -> [d output / d parameter for each of wrt] by ``method``; per kg for
                               # payloads, per SI unit of the runtime entry otherwise
    at_rest: bool              # every vehicle below STANDSTILL at the end ("distance" is the stopping distance)
    where: dict                # output -> (time [s], coupler name) of the exact peaks
    wall: float                # seconds: the runs and the sweep
    setup: float = 0.0         # seconds: building (or loading) the compiled kernels
    method: Method = Method.LOCAL
    intervals: list = None     # scale: (lo, hi) per parameter: the derivative over [p - lo, p + hi]
    one_sided: dict = None     # scale: output -> [(D-, D+) per parameter] (nan at a bound)
    response: dict = None      # scale: output -> [Response per parameter]
    local: dict = None         # scale: output -> the exact map's derivatives at the point (forward mode)
    train: str = ""            # the train's name
    at: list = None            # the parameters' values at the point (kg for payloads, SI)

    def summary(self) -> dict:
        """JSON-ready, with every output's unit."""
        outs = {}
        for k, val in self.values.items():
            o = {"value": val, "unit": TANGENT_OUTPUTS[k][0], "doc": TANGENT_OUTPUTS[k][1],
                 "derivatives": [float(x) for x in self.derivatives[k]]}
            if self.method is Method.SCALE:
                o["one_sided"] = [[_finite_or_none(x) for x in pair] for pair in self.one_sided[k]]
                o["response"] = [r.value for r in self.response[k]]
                o["local"] = [float(x) for x in self.local[k]]
            outs[k] = o
        per = {w: "kg" if payload_vehicle(w) is not None else "unit of the runtime entry (SI)" for w in self.wrt}
        d = {"train": self.train, "wrt": self.wrt, "per": per, "method": self.method.value, "at_rest": self.at_rest,
             "outputs": outs,
             "where": {k: {"t_s": t, "coupler": c} for k, (t, c) in self.where.items()}}
        if self.method is Method.SCALE:
            d["intervals"] = [list(map(float, iv)) for iv in self.intervals]
        return d

    def report(self) -> str:
        """What ``symtrain sensitivity --wrt`` prints: per parameter, every output with its
        unit and derivative (scale: the verdict, the one-sided and the local derivatives),
        where the peaks are, whether the distance is a stopping distance."""
        per = self.summary()["per"]
        what = {Method.SCALE: "the simulator's response averaged over each interval (runs of the exact laws)",
                Method.LOCAL: "the exact map at the point (forward mode)",
                Method.SMOOTH: "the SMOOTH model (forward mode; not the simulator's values)"}[self.method]
        lines = [f"{self.train}: run outputs and their derivatives, {self.method.value}: {what}; "
                 f"{self.wall:.2f} s (+ {self.setup:.2f} s set-up)"]
        for j, w in enumerate(self.wrt):
            iv = ""
            if self.method is Method.SCALE:
                lo, hi = self.intervals[j]
                iv = f", over -{lo:.4g} .. +{hi:.4g}"
            lines.append(f"  d / d {w}  (per {per[w]}{iv})")
            for k, val in self.values.items():
                unit = TANGENT_OUTPUTS[k][0]
                row = (f"    {k:<24}{val:>14.6g} {unit:<4} {self.derivatives[k][j]:>+14.6g} {unit} per "
                       f"{'kg' if per[w] == 'kg' else 'unit'}")
                if self.method is Method.SCALE:
                    r = self.response[k][j]
                    m, p = self.one_sided[k][j]
                    row += f"  {r.value}" + (f" (one-sided {m:+.4g} / {p:+.4g})" if r is not Response.ONE_SIDED else "")
                    row += f"  local {self.local[k][j]:+.4g}"
                lines.append(row)
        for k, (tt, c) in self.where.items():
            lines.append(f"  {k.replace('_', ' ')} at t = {tt:.3f} s, coupler {c}")
        lines.append("  the train stands at the end: distance = stopping distance" if self.at_rest
                     else "  the train is still moving at the end: distance is not a stopping distance")
        return "\n".join(lines)

    def plot(self, path):
        """Per output, each parameter's effect: the derivative times the parameter's value
        (the change of the output per 100 % of the parameter, in the output's unit; the
        derivative alone where the value is not known)."""
        from symtrain.simulation.plots import _pyplot
        plt = _pyplot()
        keys = list(self.values)
        fig, axes = plt.subplots(len(keys), 1, figsize=(8, 1.2 + 1.1 * len(keys)), squeeze=False)
        at = np.asarray(self.at if self.at is not None else np.ones(len(self.wrt)), dtype=float)
        for ax, k in zip(axes[:, 0], keys):
            ax.barh(range(len(self.wrt)), np.asarray(self.derivatives[k]) * at, color="C0")
            ax.set_yticks(range(len(self.wrt)), self.wrt, fontsize=7)
            ax.set_title(f"{k} [{TANGENT_OUTPUTS[k][0]}] per 100 % of the parameter ({self.method.value})", fontsize=8)
            ax.axvline(0.0, color="k", lw=0.5)
            ax.grid(alpha=0.3)
        return finish_figure(plt, fig, path)

    def _files(self, tmp) -> None:
        arrays = {f"d_{k}": np.asarray(v, dtype=float) for k, v in self.derivatives.items()}
        arrays.update({f"local_{k}": np.asarray(v, dtype=float) for k, v in (self.local or {}).items()})
        np.savez_compressed(tmp / "trajectory.npz", **arrays)

    @classmethod
    def _from_saved(cls, folder, rec: dict, a: dict) -> "Tangents":
        rec = {k: rec[k] for k in cls.SCALARS}
        method = Method(rec["method"])
        resp = rec["response"]
        rec.update(method=method, where={k: tuple(v) for k, v in rec["where"].items()},
                   response=None if resp is None else {k: [Response(r) for r in v] for k, v in resp.items()},
                   one_sided=None if rec["one_sided"] is None else
                   {k: [tuple(x) for x in v] for k, v in rec["one_sided"].items()},
                   intervals=None if rec["intervals"] is None else [tuple(x) for x in rec["intervals"]])
        local = {k[len("local_"):]: v for k, v in a.items() if k.startswith("local_")} or None
        return cls(derivatives={k[2:]: v for k, v in a.items() if k.startswith("d_")}, local=local, **rec)


__all__ = ["Method", "Response", "RUGGED", "RUN_OUTPUTS", "TANGENT_OUTPUTS", "PAYLOAD", "payload_vehicle",
           "Sensitivity", "Tangents"]
