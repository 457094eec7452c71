"""Run stage: simulate one train with a compiled kernel and return a :class:`Result`."""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from symtrain.codegen.kernel import NO_BOUND, Kernel, LoopSpec, Status
from symtrain.codegen.stepper import EventTable, StepperSpec
from symtrain.components.brake import BRAKE_EVENTS
from symtrain.components.pneumatic import COMMANDS
from symtrain.core.errors import SimulationError
from symtrain.core.options import Backend, BrakeModel, CompileOptions
from symtrain.core.outputs import STANDSTILL
from symtrain.input.catalogue import Catalogue
from symtrain.input.train import Train
from symtrain.model import Model, delay_steps, model_for, pack
from symtrain.simulation.brake import OfflineSolve, advance_together
from symtrain.simulation.results import Result


def stepper_of(model: Model) -> StepperSpec:
    """What the stepping library needs of a model: its step_io and output_io Functions and
    where the brake command tables are in the parameters."""
    p = model.params.blocks
    cmd = None
    if model.pneu is not None:
        cmd = EventTable(p["pneu"].offset + model.pneu.params.blocks["cmd"].offset, model.pneu.cap, COMMANDS.names)
    return StepperSpec(model.step_io, model.output_io,
                       brake=EventTable(p["brake"].offset, model.structure.tables.brake_events, BRAKE_EVENTS.names),
                       pneumatic_cmd=cmd, link=model.links)


def loop_of(model: Model) -> LoopSpec:
    """What the compiled time loop needs of a model: its step and output Functions, where
    the speeds are in the state and where the time-series inputs go in the parameters."""
    s, p = model.states.blocks, model.params.blocks
    return LoopSpec(model.step, model.output, v_offset=s["v"].offset, n_vehicles=model.N,
                    series_offset=p["series"].offset, series_size=p["series"].size, link=model.links)


def offline_series(train: Train, catalogue: Catalogue, duration: float, compiled: bool = True,
                   solver: OfflineSolve | None = None):
    """The paper's route for ``brake.model: offline``: the brake pipe solved first, alone;
    returns ((t0, dt, array (K, 2N) of cylinder and pipe gauge pressures), solve seconds),
    or (None, 0) for the other brake models.  ``solver``: the train's :class:`OfflineSolve`
    of an earlier, shorter horizon, continued (the series is the same as solved at once;
    the seconds are those of this call)."""
    if train.brake.model is BrakeModel.SERIES:        # computed by another program
        s = train.brake.series
        return (s.t0, s.dt, s.values), 0.0
    if train.brake.model is not BrakeModel.OFFLINE:
        return None, 0.0
    solver = solver or offline_solver(train, catalogue, compiled)
    before = solver.wall
    bs = solver.until(duration + SERIES_MARGIN)
    return (0.0, bs.t[1] - bs.t[0], np.hstack([bs.p_bc, bs.p_bp])), bs.wall - before


def offline_solver(train: Train, catalogue: Catalogue, compiled: bool = True) -> OfflineSolve | None:
    """The :class:`OfflineSolve` of a train with the offline brake (else None)."""
    if train.brake.model is not BrakeModel.OFFLINE:
        return None
    return OfflineSolve.of(train, catalogue, train.brake.pneumatic, compiled)


SERIES_MARGIN = 1.0        # [s] an off-line series runs this far past the run it feeds
HORIZONS = (1 / 5, 1 / 3)  # of a braking run's duration: the offline brake solved this far first, in turn


def series_horizons(train: Train, duration: float, v_stop: float) -> tuple:
    """How far the offline brake is solved for a run of ``duration``: a run that stops at
    standstill (``v_stop`` > 0) first gets the :data:`HORIZONS` of it in turn (a train
    braking to a stop is usually at rest well before the end; each stage continues the
    solve of the one before), then, if it had not stopped within them, the whole duration
    (the run is repeated at each stage).  Other runs: the whole duration."""
    if train.brake.model is BrakeModel.OFFLINE and v_stop > 0:
        return tuple(f * duration for f in HORIZONS) + (duration,)
    return (duration,)


def covered(out, series, h: float) -> bool:
    """Did run ``out`` (step ``h``) end early (at standstill, at its bound, failing) before
    it read the series past its second-to-last sample?  Then a longer series gives the same
    run, bit for bit: the loop interpolates between the two samples around each step."""
    if series is None:
        return True
    if out.status not in (Status.STOPPED, Status.BOUND, Status.RUNAWAY, Status.NONFINITE):
        return False                            # it ran to the end (or why is unknown): the whole series
    t0s, dts, arr = series
    t_read = out.bad_step * h if out.bad_step >= 0 else (out.T[-1] if len(out.T) else 0.0)
    return t_read <= t0s + (arr.shape[0] - 2) * dts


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
    eager : bool
        Compile (or load) the single-run kernel now (``setup_seconds`` includes it); False:
        at its first run, so trains that all run in the batched kernel (:meth:`run_many`)
        never compile it.
    laws : bool
        Compiled runs evaluate the component laws several instances at a time in SIMD lanes
        (:class:`~symtrain.codegen.kernel.Kernel`'s ``laws``; the same results to the bit);
        False: CasADi's generated scalar step.
    """

    def __init__(self, train: Train, catalogue: Catalogue, backend: Backend | None = None,
                 options: CompileOptions = CompileOptions(), eager: bool = True, laws: bool = True):
        self.train, self.catalogue = train, catalogue
        backend = backend or train.simulation.backend
        t0 = time.perf_counter()
        self.model = model_for(train.structure())
        self.kernel = Kernel(loop_of(self.model), backend, options, eager, laws)
        self.setup_seconds = time.perf_counter() - t0

    def run(self, duration: float | None = None, step: float | None = None,
            output_step: float | None = None, train: Train | None = None, progress=None,
            bound=None, dP=None) -> Result:
        """Run the manoeuvre.  ``train``: another train of the same structure (other
        payloads, stiffnesses, locomotive positions, tables: :meth:`Train.with_payloads`,
        ...) run on this simulator's compiled kernel, without recompiling.  ``progress``:
        optional ``progress(steps_done)`` called during the loop (a progress bar).
        ``bound``: ``(w_t, w_c, T0, C0, J)``, stop once ``w_t max(T0, max tension) + w_c
        max(C0, max compression) >= J`` [N] (:meth:`Kernel.run`): the result then covers
        the run up to that step and ``meta["bound_reached"]`` is True.  ``dP``: a change
        added to the packed runtime vector (a sensitivity probe of one runtime entry)."""
        if train is not None:
            if train.structure() != self.model.structure:
                raise ValueError("that train has another structure (vehicle or locomotive count, coupler "
                                 "kinds, scheme, tables): it needs its own Simulator")
            self.train = train
        tr, sim = self.train, self.train.simulation
        h = step or sim.step
        T = duration or sim.duration
        stride = max(1, int(round((output_step or sim.output_step) / h)))
        nsteps = int(round(T / h))
        delay = delay_steps(tr, h)
        S0, P = pack(self.model, tr, self.catalogue)
        if dP is not None:
            P = P + np.asarray(dP, float)
        if tr.manoeuvre.settle > 0:
            S0 = self.steady_state(h, delay, dP)
        v_stop = STANDSTILL if sim.stop_when_stopped else 0.0
        compiled = self.kernel.backend is Backend.COMPILED
        pneu_wall = 0.0
        solver = offline_solver(tr, self.catalogue, compiled)
        for horizon in series_horizons(tr, T, v_stop):
            series, wall = offline_series(tr, self.catalogue, horizon, compiled, solver)
            pneu_wall += wall
            out = self.kernel.run(S0, P, 0.0, h, nsteps, stride, delay, v_stop=v_stop, series=series,
                                  progress=progress, bound=bound)
            if horizon == T or covered(out, series, h):
                break
        if out.status not in (Status.OK, Status.STOPPED, Status.BOUND):
            raise SimulationError(self._describe_failure(out, h))
        res = Result.from_run(tr, self.model, out, h, self.kernel, P)
        res.meta["brake_model"] = tr.brake.model.value
        if out.status is Status.BOUND:
            res.meta["bound_reached"] = True
        if series is not None:
            res.meta["pneumatic_solve_s"] = pneu_wall
        return res

    @property
    def batch(self):
        """The batched kernel of this structure (:class:`~symtrain.codegen.batch.BatchKernel`,
        compiled on first use), or None where there is none (the VM backend, no compiler, a
        black-box component): :meth:`run_many` then runs the trains one by one."""
        if not hasattr(self, "_batch"):
            self._batch = None
            if self.kernel.backend is Backend.COMPILED:
                from symtrain.codegen.batch import BatchKernel
                from symtrain.codegen.cache import CompilerMissing
                from symtrain.codegen.lanes import LanesUnsupported
                try:
                    self._batch = BatchKernel(self.kernel.spec, self.kernel.options)
                except (LanesUnsupported, CompilerMissing):
                    self._batch = None
        return self._batch

    def run_many(self, trains, duration: float | None = None, step: float | None = None,
                 output_step: float | None = None, bounds=None, progress=None, batch: bool | None = None,
                 dPs=None) -> list[Result]:
        """:meth:`run` for several trains of this structure (``trains``: e.g. candidates of a
        composition optimisation, members of a population), ``K`` at a time in the SIMD
        lanes of :attr:`batch`.  ``bounds``: None, or one ``bound`` (see :meth:`run`) or None
        per train.  Each result is, bit for bit, what ``run(train=...)`` returns for that
        train (its ``wall`` is the batch's time shared by steps); the trains must share the
        step, duration and output step.  Without a batched kernel the trains run one by one.
        ``dPs``: None, or per train None or a change of the packed runtime vector (the
        ``dP`` of :meth:`run`).  ``batch``: True compiles the batched kernel if needed, False never uses it, None
        (default) uses it if this simulator has it already or the call has at least
        :data:`~symtrain.codegen.batch.BUILD_FROM` trains (then its build pays).
        A failed train raises :class:`SimulationError` as :meth:`run` does, naming it."""
        trains = list(trains)
        bounds = [None] * len(trains) if bounds is None else list(bounds)
        dPs = [None] * len(trains) if dPs is None else list(dPs)
        if len(bounds) != len(trains) or len(dPs) != len(trains):
            raise ValueError(f"{len(trains)} trains but {len(bounds)} bounds and {len(dPs)} parameter changes")
        for tr in trains:
            if tr.structure() != self.model.structure:
                raise ValueError("a train of run_many has another structure: it needs its own Simulator")
        if not trains:
            return []
        from symtrain.codegen.batch import BUILD_FROM
        if len(trains) < 2 or batch is False:
            batch = None
        else:
            batch = self.batch if (batch or len(trains) >= BUILD_FROM or hasattr(self, "_batch")) else None
        keyed = {(t.simulation.step, t.simulation.duration, t.simulation.output_step, t.simulation.stop_when_stopped)
                 for t in trains}
        if batch is None or len(keyed) > 1:
            keep = self.train
            try:
                return [self.run(duration, step, output_step, train=t, progress=progress, bound=b, dP=d)
                        for t, b, d in zip(trains, bounds, dPs)]
            finally:
                self.train = keep
        sim = trains[0].simulation
        h = step or sim.step
        T = duration or sim.duration
        stride = max(1, int(round((output_step or sim.output_step) / h)))
        nsteps = int(round(T / h))
        v_stop = STANDSTILL if sim.stop_when_stopped else 0.0
        S0s, Ps, delays, series, walls = [], [], [], [], []
        horizons = [series_horizons(tr, T, v_stop) for tr in trains]
        solvers = [offline_solver(tr, self.catalogue, True) for tr in trains]
        # the off-line solves of the first horizon together, in SIMD lanes (the same series);
        # each train's solve seconds: its share of them
        before = [sv.wall if sv is not None else 0.0 for sv in solvers]
        advance_together([(sv, hz[0] + SERIES_MARGIN) for sv, hz in zip(solvers, horizons) if sv is not None])
        for tr, dP, solver in zip(trains, dPs, solvers):
            delay = delay_steps(tr, h)
            S0, P = pack(self.model, tr, self.catalogue)
            if dP is not None:
                P = P + np.asarray(dP, float)
            if tr.manoeuvre.settle > 0:
                keep = self.train
                self.train = tr
                try:
                    S0 = self.steady_state(h, delay, dP)
                finally:
                    self.train = keep
            s, wall = offline_series(tr, self.catalogue, horizons[len(S0s)][0], True, solver)
            wall = solver.wall - before[len(S0s)] if solver is not None else wall
            S0s.append(S0), Ps.append(P), delays.append(delay), series.append(s), walls.append(wall)
        outs = self._batched(batch, S0s, Ps, delays, series, h, nsteps, stride, v_stop, bounds, progress)
        for stage in range(1, max(map(len, horizons))):
            # not at rest within this horizon: the next one (the solve continued), the run again
            again = [i for i, out in enumerate(outs) if len(horizons[i]) > stage and not covered(out, series[i], h)]
            if not again:
                break
            before = [solvers[i].wall if solvers[i] is not None else 0.0 for i in again]
            advance_together([(solvers[i], horizons[i][stage] + SERIES_MARGIN) for i in again if solvers[i] is not None])
            for i, w0 in zip(again, before):
                series[i], wall = offline_series(trains[i], self.catalogue, horizons[i][stage], True, solvers[i])
                walls[i] += solvers[i].wall - w0 if solvers[i] is not None else wall
            redo = self._batched(batch, [S0s[i] for i in again], [Ps[i] for i in again], [delays[i] for i in again],
                                 [series[i] for i in again], h, nsteps, stride, v_stop, [bounds[i] for i in again],
                                 progress)
            for i, out in zip(again, redo):
                outs[i] = out
        results = []
        for tr, out, P, s, wall in zip(trains, outs, Ps, series, walls):
            if out.status not in (Status.OK, Status.STOPPED, Status.BOUND):
                keep = self.train
                self.train = tr
                try:
                    raise SimulationError(self._describe_failure(out, h))
                finally:
                    self.train = keep
            res = Result.from_run(tr, self.model, out, h, self.kernel, P)
            res.meta["brake_model"] = tr.brake.model.value
            res.meta["lanes"] = batch.width
            if out.status is Status.BOUND:
                res.meta["bound_reached"] = True
            if s is not None:
                res.meta["pneumatic_solve_s"] = wall
            results.append(res)
        return results

    @staticmethod
    def _batched(batch, S0s, Ps, delays, series, h, nsteps, stride, v_stop, bounds, progress):
        """One call of the batched loop (trains whose series share one time grid)."""
        grids = {None if s is None else (s[0], s[1], s[2].shape) for s in series}
        if len(grids) > 1:
            raise ValueError("run_many: the trains' brake-pressure series have different time grids")
        ser = None if series[0] is None else (series[0][0], series[0][1], np.stack([s[2] for s in series]))
        B = np.array([NO_BOUND if b is None else b for b in bounds], dtype=float)
        return batch.run(np.array(S0s), np.array(Ps), 0.0, h, nsteps, stride, np.array(delays), v_stop=v_stop,
                         series=ser, bound=B, progress=progress)

    def steady_state(self, h: float, delay: int, dP=None) -> np.ndarray:
        """The state of the train after running ``manoeuvre.settle`` seconds at its initial
        speed under the PID driver, no brakes (couplers stretched by the running
        resistance as a train arrives at a brake application), moved back so that the
        head is where the manoeuvre starts; the driver's integral and filter restart."""
        tr, m = self.train, self.train.manoeuvre
        v0 = m.initial_speed
        run = replace(tr, manoeuvre=replace(m, pid=True, profile=((0.0, v0, 0.0),), brake_events=(),
                                            emergency=False, electro_pneumatic=False, settle=0.0),
                      brake=replace(tr.brake, model=BrakeModel.EMPIRICAL) if tr.brake.model.fed else tr.brake)
        S0, P = pack(self.model, run, self.catalogue)
        if dP is not None:
            P = P + np.asarray(dP, float)
        n = int(round(m.settle / h))
        out = self.kernel.run(S0, P, 0.0, h, n, max(1, n), delay)
        if out.status is not Status.OK:
            raise SimulationError(f"{tr.source}: the steady run before braking stopped: "
                                  + self._describe_failure(out, h).split(": ", 1)[1])
        st = self.model.states
        S = {k: st.unpack(out.S_final, k).reshape((b.rows, b.cols), order="F") for k, b in st.blocks.items()}
        S["x"] = S["x"] - (S["x"][0, 0] - st.unpack(S0, "x")[0])
        S["I"] = np.zeros_like(S["I"])
        S["v_m"] = np.full_like(S["v_m"], S["v"][tr.lead, 0])
        return st.pack(S)

    def _describe_failure(self, out, h) -> str:
        t = out.bad_step * h
        m, tr = self.model, self.train
        if out.status not in (Status.NONFINITE, Status.RUNAWAY):
            # not a physical blow-up: no state to name
            what = {Status.NOMEM: "the kernel's work memory is too small",
                    Status.EVAL: "a generated function reported an evaluation error",
                    Status.BADARG: "the run arguments disagree with the compiled kernel (sizes or offsets)",
                    Status.TABLE_FULL: "the runtime brake-event table is full"}.get(out.status, out.status.name)
            return f"{tr.source}: simulation stopped at t = {t:.4f} s: {what} (status {int(out.status)})"
        nS = m.states.size
        kind = {Status.NONFINITE: "non-finite value", Status.RUNAWAY: "runaway coupler force"}.get(
            out.status, out.status.name.lower())
        if out.bad_index >= nS:
            c = out.bad_index - nS
            what = f"coupler {c} ({tr.vehicles[c].name}-{tr.vehicles[c + 1].name}), force"
        else:
            what = state_name(m, tr, out.bad_index)
        return f"{tr.source}: simulation stopped at t = {t:.4f} s: {kind} in {what}"


def state_name(m: Model, tr: Train, i: int) -> str:
    """What state ``i`` is, in the train's words (vehicle, coupler or locomotive)."""
    b, row, col = m.states.owner(i)
    if b.per == "vehicle":
        return f"{tr.vehicles[row].name}, {b.name}"
    if b.per == "locomotive":
        return f"{tr.vehicles[tr.locos[col]].name}, wheelset {row + 1} {b.name}"
    if b.per.startswith("coupler:"):
        from symtrain.components import COUPLERS
        kind = b.per.split(":", 1)[1]
        c = m.groups[kind][col]
        return f"coupler {c} ({tr.vehicles[c].name}-{tr.vehicles[c + 1].name}), {COUPLERS[kind].STATES[row].name}"
    return b.name
