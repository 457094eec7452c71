"""FMI 2.0 Co-Simulation FMU: fmpy validates and simulates it; driven with the simulator's
driver commands it gives the simulator's coupler forces; a payload set as an FMU parameter
changes the result as the simulator does, with no rebuild."""
import copy
import dataclasses
import os
import shutil

import numpy as np
import pytest
import yaml

from symtrain import DEFAULT_TRAIN, Simulator, parse
from symtrain.simulation.export import export_fmu

from conftest import requires_cc

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

pytestmark = requires_cc

REF = yaml.safe_load(DEFAULT_TRAIN.read_text())


def reference(duration="12 s"):
    d = copy.deepcopy(REF)
    d["simulation"].update(duration=duration, output_step=d["simulation"]["step"])
    return parse(d)


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    train, cat = reference()
    path = export_fmu(train, cat, tmp_path_factory.mktemp("fmu"))
    return train, cat, path


def drive(path, train, res, payload=None):
    """Step the FMU with the driver commands of ``res``; return the coupler forces per record."""
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(str(path))
    try:
        f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="t")
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        if payload:
            f.setReal([vr[f"payload.{n}"] for n in payload], list(payload.values()))
        f.exitInitializationMode()
        names = [f"F.{a.name}-{b.name}" for a, b in zip(train.vehicles, train.vehicles[1:])]
        u_vr = [vr[f"u.{train.vehicles[i].name}"] for i in train.locos]
        F_vr = [vr[n] for n in names]
        h = train.simulation.step
        out = []
        for k in range(len(res.t)):
            f.setReal(u_vr, [float(res["u"][k, 0])] * len(u_vr))
            out.append(f.getReal(F_vr))
            if k + 1 < len(res.t):
                f.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        assert f.getInteger([vr["status"]]) == [0]
        f.terminate()
        f.freeInstance()
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)
    return np.array(out)


def test_fmpy_validates_and_simulates_the_fmu(fmu):
    train, _, path = fmu
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path), validate=True)
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["F.loco1-loco2"] == "N" and units["v.loco1"] == "m/s" and units["payload.wagon001"] == "kg"
    causal = {v.name: v.causality for v in md.modelVariables}
    assert causal["u.loco3"] == "input" and causal["payload.wagon001"] == "parameter" and causal["x.loco1"] == "output"
    # full traction from t = 0 through fmpy's own simulation loop: the train moves forward
    signals = np.array([(0.0, 1.0, 1.0, 1.0), (2.0, 1.0, 1.0, 1.0)],
                       dtype=[("time", float), ("u.loco1", float), ("u.loco2", float), ("u.loco3", float)])
    r = fmpy.simulate_fmu(str(path), stop_time=2.0, step_size=train.simulation.step,
                          output_interval=train.simulation.step, input=signals, output=["v.loco1", "status"])
    assert r["v.loco1"][-1] > 0.05 and np.all(r["status"] == 0)


def test_fmu_driven_with_the_driver_commands_equals_the_simulator(fmu):
    train, cat, path = fmu
    res = Simulator(train, cat).run()
    F = drive(path, train, res)
    assert np.max(np.abs(F - res["F"])) <= 1e-9 * np.max(np.abs(res["F"]))


def test_payload_as_fmu_parameter_changes_the_result_like_the_simulator(fmu):
    train, cat, path = fmu
    mtime = os.stat(path).st_mtime_ns
    k = next(i for i, v in enumerate(train.vehicles) if not v.is_loco and v.payload > 30e3)
    heavy = dict(train.vehicles[k].type.params)["capacity"]
    vehicles = list(train.vehicles)
    vehicles[k] = dataclasses.replace(vehicles[k], payload=heavy)
    changed = dataclasses.replace(train, vehicles=tuple(vehicles))
    res = Simulator(changed, cat).run()
    base = Simulator(train, cat).run()
    assert np.max(np.abs(res["F"] - base["F"])) > 1e3     # the change matters (4 kN here)
    F = drive(path, changed, res, payload={train.vehicles[k].name: heavy})
    assert np.max(np.abs(F - res["F"])) <= 1e-9 * np.max(np.abs(res["F"]))
    assert os.stat(path).st_mtime_ns == mtime                            # no rebuild


def test_a_brake_input_beyond_the_event_table_and_a_nan_time_are_refused_with_a_reason(fmu, capsys):
    """A brake reduction ramped step by step (what fmpy's interpolated inputs do) changes
    more often than the brake's event table holds; the FMU says so in its log (it said
    "bad input value").  doStep at a NaN time is an error (it returned OK)."""
    train, cat, path = fmu
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    h = train.simulation.step
    unzipped = fmpy.extract(str(path))
    try:
        for case in ("ramp", "nan"):
            f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=case)
            f.instantiate()
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.exitInitializationMode()
            with pytest.raises(Exception):
                if case == "ramp":
                    for k in range(200):
                        f.setReal([vr["brake_reduction"]], [1e3 * (k + 1)])
                        f.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
                else:
                    f.doStep(currentCommunicationPoint=float("nan"), communicationStepSize=h)
            f.freeInstance()
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)
    out = capsys.readouterr().out
    assert "event table" in out and "must be finite" in out, out[-500:]


@pytest.mark.parametrize("seed", [0, 1])
def test_a_fuzzed_input_sequence_never_crashes_and_every_refusal_says_why(fmu, seed):
    """3000 steps of random inputs through fmpy (commands beyond [-1, 1], a brake reduction
    changing every step, external forces, payloads and delays at initialisation; 3 % of the
    values NaN, infinite, negated or 1e9 times larger; odd communication steps): the FMU
    never crashes (the child's exit), every error comes with its reason in the log, every
    output after an OK step is finite, and most steps run."""
    import hostile
    r = hostile.fuzz_fmu(fmu[2], seed=seed, steps=3000)
    assert r["crash"] is None, r
    assert r["errors_without_reason"] == 0 and r["nonfinite_after_ok"] == 0, r
    assert r["errors"] > 0 and r["steps_ok"] > 1000, r          # hostile values met, and refused
