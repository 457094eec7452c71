"""Run stage: simulate one train with a compiled kernel and return a :class:`Result`."""
from __future__ import annotations

import time
from functools import lru_cache

import numpy as np

from .catalogue import Catalogue
from .codegen.kernel import ST_NONFINITE, ST_OK, ST_RUNAWAY, ST_STOPPED, Kernel
from .components.locomotive import N_AXLES
from .errors import SimulationError
from .model import Model
from .options import Backend, BrakeModel, CompileOptions, Structure
from .pneumatic import solve_offline
from .pack import pack
from .results import Result
from .train import Train


@lru_cache(maxsize=32)
def model_for(structure: Structure) -> Model:
    """One Model per structure per process (Models are immutable)."""
    return Model(structure)


_KERNELS: dict = {}


def kernel_for(structure: Structure, backend: Backend = Backend.COMPILED,
               options: CompileOptions = CompileOptions()) -> Kernel:
    key = (structure, backend, options)
    k = _KERNELS.get(key)
    if k is None:
        k = _KERNELS[key] = Kernel(model_for(structure), backend, options)
    return k


class Simulator:
    """Simulate a :class:`Train`.

    Parameters
    ----------
    train : Train
    catalogue : Catalogue
        The catalogue the train was resolved with (brake and adhesion data).
    backend : Backend, optional
        Defaults to the train file's choice.
    options : CompileOptions
    """

    def __init__(self, train: Train, catalogue: Catalogue, backend: Backend | None = None,
                 options: CompileOptions = CompileOptions()):
        self.train, self.catalogue = train, catalogue
        backend = backend or Backend(train.simulation.backend)
        t0 = time.perf_counter()
        self.kernel = kernel_for(train.structure(), backend, options)
        self.setup_seconds = time.perf_counter() - t0
        self.model = self.kernel.model

    def run(self, duration: float | None = None, step: float | None = None,
            output_step: float | None = None) -> Result:
        tr, sim = self.train, self.train.simulation
        h = step or sim.step
        T = duration or sim.duration
        stride = max(1, int(round((output_step or sim.output_step) / h)))
        nsteps = int(round(T / h))
        delays = {v.radio_delay for v in tr.vehicles if v.role == "remote"}
        if len(delays) > 1:
            raise ValueError("all remote locomotives must share one radio delay (one delay line)")
        delay = int(round(delays.pop() / h)) if delays else 0
        S0, P = pack(self.model, tr, self.catalogue)
        v_stop = 0.01 if sim.stop_when_stopped else 0.0
        series, pneu_wall = None, 0.0
        if tr.brake.model is BrakeModel.OFFLINE:
            # the paper's route: solve the brake pipe first, feed the cylinder pressures in
            bs = solve_offline(tr, self.catalogue, tr.brake.pneumatic, duration=T + 1.0,
                               compiled=self.kernel.backend is Backend.COMPILED)
            dts = bs.t[1] - bs.t[0]
            series = (0.0, dts, np.hstack([bs.p_bc, bs.p_bp]))
            pneu_wall = bs.wall
        out = self.kernel.run(S0, P, 0.0, h, nsteps, stride, delay, v_stop=v_stop, series=series)
        if out.status not in (ST_OK, ST_STOPPED):
            raise SimulationError(self._describe_failure(out, h))
        res = Result.from_run(tr, self.model, out, h, self.kernel, P)
        res.meta["brake_model"] = tr.brake.model.value
        if series is not None:
            res.meta["pneumatic_solve_s"] = pneu_wall
        return res

    def _describe_failure(self, out, h) -> str:
        t = out.bad_step * h
        m, tr = self.model, self.train
        nS = m.states.size
        kind = {ST_NONFINITE: "non-finite value", ST_RUNAWAY: "runaway coupler force"}.get(out.status, f"status {out.status}")
        if out.bad_index >= nS:
            c = out.bad_index - nS
            what = f"coupler {c} ({tr.vehicles[c].name}-{tr.vehicles[c + 1].name}), force"
        else:
            what = state_name(m, tr, out.bad_index)
        return f"{tr.source}: simulation stopped at t = {t:.4f} s: {kind} in {what}"


def state_name(m: Model, tr: Train, i: int) -> str:
    for b in m.states.blocks.values():
        if b.offset <= i < b.offset + b.size:
            j = i - b.offset
            if b.name in ("x", "v", "p_bc"):
                return f"{tr.vehicles[j].name}, {b.name}"
            if b.name == "slip":
                loco = tr.vehicles[tr.locos[j // N_AXLES]].name
                return f"{loco}, wheelset {j % N_AXLES + 1} slip"
            if b.name.startswith("cs_"):
                kind = b.name[3:]
                c = m.groups[kind][j // b.rows]
                return f"coupler {c} ({tr.vehicles[c].name}-{tr.vehicles[c + 1].name}), state {j % b.rows}"
            return b.name
    return f"state {i}"
