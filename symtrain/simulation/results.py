"""Results of one run: arrays by name, per-coupler extremes, summary, files and plots.

Units and coordinates travel with the data: every array is SI with its unit in
:data:`symtrain.core.outputs.UNITS` (``Result.unit(name)``); the records are along ``t``
[s]; per-vehicle arrays along ``vehicles`` (names, head first) at ``vehicle_position_m``
(centre distance from the head), per-coupler arrays along ``couplers`` ("a-b") at
``coupler_position_m`` (distance of the coupling from the head); ``locomotives`` names the
locomotives.

**One sign convention**: a force is signed, positive in tension and negative in
compression (``F``, ``coupler_F_max``, ``coupler_F_min``, the plots); a quantity whose name
says *compression* (``max_compression``, ``max_compression_kN``) is the magnitude of the
compressive force (>= 0).

Saved format (``Result.save(folder)``):

* ``results.npz`` - ``t`` [s] and one array per output name, shape (n_records, n), SI;
  per coupler (from every step, not only the records) ``coupler_F_max`` and
  ``coupler_F_min`` [N, signed] with their times ``coupler_t_max``, ``coupler_t_min`` [s];
  the coordinates ``vehicles``, ``vehicle_position_m``, ``couplers``,
  ``coupler_position_m``, ``locomotives``; :func:`load_result` reads it back as a
  :class:`Result`;
* ``summary.json`` - :meth:`Result.summary`;
* ``*.png`` - plots, when requested.

The folder is written under a temporary name and renamed into place, so a failed or
interrupted save never leaves half-written results, and an existing result folder is
only replaced by a complete one.
"""
from __future__ import annotations

import difflib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symtrain.codegen.entry import Status
from symtrain.codegen.entry import Ext
from symtrain.core.files import replaced_folder
from symtrain.core.options import Backend
from symtrain.core.outputs import ALWAYS_KEPT, PER, STANDSTILL, UNITS
from symtrain.simulation import plots as _plots



@dataclass(repr=False)
class Result:
    train_name: str
    vehicles: list
    couplers: list          # names "a-b"
    t: np.ndarray
    data: dict
    ext: np.ndarray         # (nC, 4): max, t_max, min, t_min [N, s]
    breaking: np.ndarray    # (nC,) breaking load [N] (nan when not defined)
    wall: float
    sim_time: float
    steps: int
    step: float
    stopped_early: bool
    compiled: bool
    meta: dict = field(default_factory=dict)
    vehicle_position_m: np.ndarray = None    # (n,) centre of each vehicle behind the head [m]
    coupler_position_m: np.ndarray = None    # (n-1,) each coupling behind the head [m]
    locomotives: list = field(default_factory=list)

    def __repr__(self) -> str:
        """One line (the arrays are many megabytes of text): what, how long, which outputs."""
        return (f"Result({self.train_name!r}: {len(self.vehicles)} vehicles, {self.sim_time:g} s in {self.steps} "
                f"steps of {self.step:g} s, {len(self.t)} records of {', '.join(self.data)}"
                f"{', stopped early' if self.stopped_early else ''})")

    @classmethod
    def from_run(cls, tr, model, out, h, kernel, P):
        keep = set(tr.simulation.outputs or model.outputs.blocks) | set(ALWAYS_KEPT)
        data = {n: out.Y[:, model.outputs.blocks[n].slice()] for n in model.outputs.blocks if n in keep}
        names = [v.name for v in tr.vehicles]
        coup = tr.coupler_names
        brk = np.array([c.params.get("breaking_load", np.nan) for c in tr.couplers])
        L = np.array([v.length for v in tr.vehicles])
        return cls(tr.name, names, coup, out.T, data, out.ext, brk, out.wall,
                   out.steps * h, out.steps, h, out.status is Status.STOPPED,
                   kernel.backend is Backend.COMPILED,
                   {"kernel": kernel.key[:16], "compiled_now": kernel.compiled_now,
                    "source": tr.source, "scheme": tr.simulation.scheme,
                    "braking": bool(tr.manoeuvre.brake_events), "pid": bool(tr.manoeuvre.pid),
                    "pressure_plot_times": list(tr.simulation.pressure_plot_times)},
                   tr.centre_offsets(), np.cumsum(L)[:-1], [tr.vehicles[i].name for i in tr.locos])

    def __getitem__(self, name: str) -> np.ndarray:
        """The recorded array ``name`` (records x items, SI); a wrong name says the right ones."""
        try:
            return self.data[name]
        except KeyError:
            near = difflib.get_close_matches(str(name), list(self.data), n=3, cutoff=0.4)
            hint = f"; did you mean {', '.join(near)}?" if near else ""
            raise KeyError(f"no recorded output {name!r}{hint} (recorded: {', '.join(self.data)})") from None

    @property
    def names(self) -> list[str]:
        """The recorded outputs, each with :meth:`unit`."""
        return list(self.data)

    @staticmethod
    def unit(name: str) -> str:
        """SI unit of a recorded quantity (see :data:`symtrain.core.outputs.OUTPUTS`)."""
        return UNITS[name]

    @property
    def max_tension(self) -> np.ndarray:
        return np.maximum(self.ext[:, Ext.F_MAX], 0.0)

    @property
    def max_compression(self) -> np.ndarray:
        """Largest compressive force per coupler, as a positive number [N]."""
        return np.maximum(-self.ext[:, Ext.F_MIN], 0.0)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall if self.wall > 0 else float("inf")

    def _peak(self, forces, time_column) -> dict:
        """The largest of ``forces`` over the couplers (a train of one vehicle has none)."""
        if not self.couplers:
            return {"force_kN": 0.0, "coupler": None, "between": None, "time_s": None}
        i = int(np.argmax(forces))
        return {"force_kN": float(forces[i] / 1e3), "coupler": i, "between": self.couplers[i],
                "time_s": float(self.ext[i, time_column])}

    def summary(self) -> dict:
        v = self.data["v"]
        x = self.data["x"]
        lead_v = v[:, 0]
        s = {
            "train": self.train_name,
            "vehicles": len(self.vehicles),
            "max_tension": self._peak(self.max_tension, Ext.T_MAX),
            "max_compression": self._peak(self.max_compression, Ext.T_MIN),
            "final_speed_kmh": float(lead_v[-1] * 3.6),
            "max_speed_kmh": float(np.max(v) * 3.6),
            "distance_m": float(x[-1, 0] - x[0, 0]),
            "simulated_s": self.sim_time, "steps": self.steps, "step_s": self.step,
            "run_time_s": self.wall, "real_time_factor": self.real_time_factor,
            "compiled": self.compiled, "stopped_early": self.stopped_early,
            "over_breaking_load": [self.couplers[i] for i in range(len(self.couplers))
                                   if self.max_tension[i] > self.breaking[i]],
            "couplers": [{"name": self.couplers[i],
                          "max_tension_kN": float(self.max_tension[i] / 1e3),
                          "t_max_tension_s": float(self.ext[i, Ext.T_MAX]),
                          "max_compression_kN": float(self.max_compression[i] / 1e3),
                          "t_max_compression_s": float(self.ext[i, Ext.T_MIN])}
                         for i in range(len(self.couplers))],
            **self.meta,
        }
        if self.meta.get("braking"):
            s["brake_application_s"] = [None if np.isnan(a) else float(a) for a in self.application_times()]
            s["stopping_distance_m"] = self.stopping_distance()
        s["units"] = {"force_kN": "kN, max_compression as a magnitude", "time_s": "s", "distance_m": "m"}
        return s

    def stopping_distance(self, v_stop: float = STANDSTILL) -> float | None:
        """Distance of the head from the start until the whole train stands still
        (every vehicle below ``v_stop`` m/s) [m]; None if it never does in the run."""
        if self.stopped_early:
            return float(self.data["x"][-1, 0] - self.data["x"][0, 0])
        still = np.all(np.abs(self.data["v"]) < v_stop, axis=1)
        if not still.any():
            return None
        k = int(np.argmax(still))
        return float(self.data["x"][k, 0] - self.data["x"][0, 0])

    def coords(self, name: str) -> tuple[str, list]:
        """(dimension, labels) of the columns of ``name`` (what each output is per, from
        :data:`symtrain.core.outputs.OUTPUTS`): vehicles, couplers, locomotives, wheelsets
        or the train."""
        per = PER[name]
        n = self.data[name].shape[1]
        if per == "vehicle":
            return per, list(self.vehicles)
        if per == "coupler":
            return per, list(self.couplers)
        if per == "locomotive":
            return per, list(self.locomotives)
        if per == "wheelset":
            k = n // max(len(self.locomotives), 1)
            return per, [f"{lo}.wheelset{j + 1}" for lo in self.locomotives for j in range(k)]
        return per, ["train"] * n

    def to_dataframe(self):
        """Every recorded quantity as one long pandas table (time, quantity, item, unit,
        value); needs pandas (``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Result.to_dataframe needs pandas: pip install pandas") from None
        frames = []
        for name, a in self.data.items():
            _, labels = self.coords(name)
            for j, lab in enumerate(labels):
                frames.append(pd.DataFrame({"t_s": self.t, "quantity": name, "item": lab,
                                            "unit": UNITS[name], "value": a[:, j]}))
        return pd.concat(frames, ignore_index=True)

    def to_xarray(self):
        """An xarray Dataset: one variable per output with its unit, coordinates time,
        vehicle (with position), coupler (with position) and locomotive; needs xarray."""
        try:
            import xarray as xr
        except ImportError:
            raise ImportError("Result.to_xarray needs xarray: pip install xarray") from None
        coords = {"t": ("t", self.t, {"units": "s"}),
                  "vehicle": ("vehicle", list(self.vehicles)),
                  "vehicle_position": ("vehicle", self.vehicle_position_m, {"units": "m"}),
                  "coupler": ("coupler", list(self.couplers)),
                  "coupler_position": ("coupler", self.coupler_position_m, {"units": "m"})}
        data = {}
        for name, a in self.data.items():
            dim, labels = self.coords(name)
            if dim in ("vehicle", "coupler"):
                data[name] = (("t", dim), a, {"units": UNITS[name]})
            else:
                data[name] = (("t", f"{name}_item"), a, {"units": UNITS[name]})
                coords[f"{name}_item"] = (f"{name}_item", labels)
        return xr.Dataset(data, coords=coords, attrs={"train": self.train_name, "force_sign": "+ tension"})

    def application_times(self, threshold: float = 0.1e5) -> np.ndarray:
        """First recorded time each brake cylinder exceeds ``threshold`` [Pa] (nan: never)."""
        pbc = self.data["p_bc"]
        above = pbc > threshold
        t = self.t[np.argmax(above, axis=0)].astype(float)
        t[~above.any(axis=0)] = np.nan
        return t

    def save(self, folder, plots: bool = True) -> Path:
        folder = Path(folder)
        with replaced_folder(folder) as tmp:
            nC = len(self.couplers)
            np.savez_compressed(tmp / "results.npz", t=self.t, coupler_F_max=self.ext[:nC, Ext.F_MAX],
                                coupler_t_max=self.ext[:nC, Ext.T_MAX], coupler_F_min=self.ext[:nC, Ext.F_MIN],
                                coupler_t_min=self.ext[:nC, Ext.T_MIN], vehicles=np.array(self.vehicles),
                                couplers=np.array(self.couplers, dtype=str),
                                vehicle_position_m=self.vehicle_position_m,
                                coupler_position_m=self.coupler_position_m,
                                locomotives=np.array(self.locomotives, dtype=str),
                                breaking_N=self.breaking, **self.data)
            (tmp / "summary.json").write_text(json.dumps(self.summary(), indent=1))
            if plots:
                _plots.plot_all(self, tmp)
        return folder


_COORDS = ("t", "coupler_F_max", "coupler_t_max", "coupler_F_min", "coupler_t_min", "vehicles", "couplers",
           "vehicle_position_m", "coupler_position_m", "locomotives", "breaking_N")


def load_result(folder) -> Result:
    """Read a folder written by :meth:`Result.save` back as a :class:`Result`."""
    folder = Path(folder)
    with np.load(folder / "results.npz", allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    s = json.loads((folder / "summary.json").read_text())
    ext = np.column_stack([a["coupler_F_max"], a["coupler_t_max"], a["coupler_F_min"], a["coupler_t_min"]])
    known = {"train", "vehicles", "max_tension", "max_compression", "final_speed_kmh", "max_speed_kmh",
             "distance_m", "simulated_s", "steps", "step_s", "run_time_s", "real_time_factor", "compiled",
             "stopped_early", "over_breaking_load", "couplers", "brake_application_s", "stopping_distance_m",
             "units"}
    return Result(s["train"], [str(v) for v in a["vehicles"]], [str(c) for c in a["couplers"]], a["t"],
                  {k: v for k, v in a.items() if k not in _COORDS}, ext, a["breaking_N"], s["run_time_s"],
                  s["simulated_s"], s["steps"], s["step_s"], s["stopped_early"], s["compiled"],
                  {k: v for k, v in s.items() if k not in known}, a["vehicle_position_m"],
                  a["coupler_position_m"], [str(x) for x in a["locomotives"]])
