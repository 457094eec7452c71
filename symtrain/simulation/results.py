"""Results of one run: arrays by name, per-coupler extremes, summary, files and plots.

Saved format (``Result.save(folder)``):

* ``results.npz`` - ``t`` [s] and one array per output name, shape (n_records, n), SI;
  ``ext_max``, ``ext_t_max``, ``ext_min``, ``ext_t_min`` per coupler (from every step,
  not only the records);
* ``summary.json`` - :meth:`Result.summary`;
* ``*.png`` - plots, when requested.

The folder is written under a temporary name and renamed into place, so a failed or
interrupted save never leaves half-written results, and an existing result folder is
only replaced by a complete one.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symtrain.codegen.entry import Status
from symtrain.core.files import replaced_folder
from symtrain.core.outputs import ALWAYS_KEPT, UNITS
from symtrain.simulation import plots as _plots



@dataclass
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

    @classmethod
    def from_run(cls, tr, model, out, h, kernel, P):
        keep = set(tr.simulation.outputs or model.outputs.blocks) | set(ALWAYS_KEPT)
        data = {n: out.Y[:, model.outputs.blocks[n].slice()] for n in model.outputs.blocks if n in keep}
        names = [v.name for v in tr.vehicles]
        coup = [f"{names[i]}-{names[i + 1]}" for i in range(len(names) - 1)]
        brk = np.array([c.params.get("breaking_load", np.nan) for c in tr.couplers])
        return cls(tr.name, names, coup, out.T, data, out.ext, brk, out.wall,
                   out.steps * h, out.steps, h, out.status is Status.STOPPED,
                   kernel.backend.value == "compiled",
                   {"kernel": kernel.key[:16], "compiled_now": kernel.compiled_now,
                    "source": tr.source, "scheme": tr.simulation.scheme,
                    "braking": bool(tr.manoeuvre.brake_events),
                    "pressure_plot_times": list(tr.simulation.pressure_plot_times)})

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @staticmethod
    def unit(name: str) -> str:
        """SI unit of a recorded quantity (see :data:`symtrain.core.outputs.OUTPUTS`)."""
        return UNITS[name]

    @property
    def max_tension(self) -> np.ndarray:
        return np.maximum(self.ext[:, 0], 0.0)

    @property
    def max_compression(self) -> np.ndarray:
        """Largest compressive force per coupler, as a positive number [N]."""
        return np.maximum(-self.ext[:, 2], 0.0)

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
            "max_tension": self._peak(self.max_tension, 1),
            "max_compression": self._peak(self.max_compression, 3),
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
                          "t_max_tension_s": float(self.ext[i, 1]),
                          "max_compression_kN": float(self.max_compression[i] / 1e3),
                          "t_max_compression_s": float(self.ext[i, 3])}
                         for i in range(len(self.couplers))],
            **self.meta,
        }
        if self.meta.get("braking"):
            s["brake_application_s"] = [None if np.isnan(a) else float(a) for a in self.application_times()]
            s["stopping_distance_m"] = s["distance_m"] if self.stopped_early else None
        return s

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
            np.savez_compressed(tmp / "results.npz", t=self.t, ext_max=self.ext[:, 0],
                                ext_t_max=self.ext[:, 1], ext_min=self.ext[:, 2],
                                ext_t_min=self.ext[:, 3], vehicles=np.array(self.vehicles),
                                couplers=np.array(self.couplers), **self.data)
            (tmp / "summary.json").write_text(json.dumps(self.summary(), indent=1))
            if plots:
                _plots.plot_all(self, tmp)
        return folder


def load_result(folder) -> dict:
    """Read a saved result folder: (arrays, summary)."""
    folder = Path(folder)
    with np.load(folder / "results.npz") as z:
        arrays = {k: z[k] for k in z.files}
    return {"arrays": arrays, "summary": json.loads((folder / "summary.json").read_text())}
