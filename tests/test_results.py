"""Results by name, saved atomically, summary and CLI output."""
import json
import subprocess
import sys

import numpy as np
import pytest

from symtrain.simulation.results import load_result

from factories import build, run, train_dict
from symtrain.simulation.simulator import Simulator

D = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "60 %", "count": 4}],
               manoeuvre={"kind": "start", "acceleration": "0.2 m/s2"},
               simulation={"step": "5 ms", "duration": "5 s", "output_step": "0.1 s"})


def test_arrays_by_name_and_extremes():
    res = run(D)
    n = len(res.t)
    assert res["v"].shape == (n, 5) and res["F"].shape == (n, 4) and res["slip"].shape == (n, 4)
    assert res.t[-1] == pytest.approx(5.0)
    # extremes are tracked at every step, so they bound the recorded samples
    assert np.all(res.max_tension >= res["F"].max(axis=0) - 1e-9)
    assert np.all(-res.max_compression <= np.minimum(res["F"].min(axis=0), 0) + 1e-9)
    s = res.summary()
    assert s["max_tension"]["force_kN"] == pytest.approx(res.max_tension.max() / 1e3)
    assert len(s["couplers"]) == 4 and s["real_time_factor"] > 0
    assert "\n" not in repr(res) and len(repr(res)) < 300 and "5 vehicles" in repr(res)   # not every array


def test_save_is_atomic_and_loads_back(tmp_path):
    res = run(D)
    out = res.save(tmp_path / "run1")
    got = load_result(out)
    assert np.array_equal(got["F"], res["F"])
    assert got.summary()["vehicles"] == 5
    assert {p.name for p in out.iterdir()} >= {"results.npz", "summary.json", "coupler_forces.png",
                                               "extremes.png", "speed.png"}
    # saving again replaces the folder whole; no temporary folders remain
    res.save(tmp_path / "run1", plots=False)
    assert [p.name for p in tmp_path.iterdir()] == ["run1"]
    assert not (tmp_path / "run1" / "speed.png").exists()


def test_failed_save_leaves_previous_results(tmp_path, monkeypatch):
    res = run(D)
    res.save(tmp_path / "r", plots=False)
    import symtrain.simulation.plots
    monkeypatch.setattr(symtrain.simulation.plots, "plot_all", lambda *a: (_ for _ in ()).throw(RuntimeError("disk full")))
    with pytest.raises(RuntimeError):
        res.save(tmp_path / "r", plots=True)
    assert (tmp_path / "r" / "results.npz").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["r"]


def test_cli_json(tmp_path):
    import yaml
    f = tmp_path / "t.yaml"
    f.write_text(yaml.safe_dump(D))
    p = subprocess.run([sys.executable, "-m", "symtrain.cli", "run", str(f), "--json", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["vehicles"] == 5 and len(s["couplers"]) == 4
    assert {"max_tension_kN", "t_max_tension_s", "max_compression_kN", "t_max_compression_s"} <= set(s["couplers"][0])
    assert (tmp_path / "o" / "summary.json").exists()


def test_names_are_labels_and_foreign_folders_are_never_replaced(tmp_path):
    """A train name that looks like a path stays inside symtrain-out/, and an output folder
    symtrain did not write is refused (exit 2) with its files untouched."""
    import yaml
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "thesis.tex").write_text("precious")
    work = tmp_path / "work"
    work.mkdir()
    d = dict(D, name="../victim")
    (work / "t.yaml").write_text(yaml.safe_dump(d))
    p = subprocess.run([sys.executable, "-m", "symtrain.cli", "run", "t.yaml", "--no-plots"], cwd=work,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (work / "symtrain-out" / "victim" / "summary.json").exists()
    p = subprocess.run([sys.executable, "-m", "symtrain.cli", "run", "t.yaml", "--no-plots", "--out", str(victim)],
                       cwd=work, capture_output=True, text=True)
    assert p.returncode == 2 and "not written by symtrain" in p.stderr and "Traceback" not in p.stderr
    assert (victim / "thesis.tex").read_text() == "precious" and len(list(victim.iterdir())) == 1
    # its own folder is replaced as before
    p = subprocess.run([sys.executable, "-m", "symtrain.cli", "run", "t.yaml", "--no-plots"], cwd=work,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr


def test_results_describe_themselves(tmp_path):
    """Units and coordinates travel with the data; load_result gives back a Result; a
    wrong name suggests the right one; one sign convention (F signed, compression
    quantities as magnitudes); the stopping distance without stop_when_stopped."""
    from symtrain.simulation.results import load_result
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "50 %", "count": 4}],
                   manoeuvre={"kind": "emergency_brake", "initial_speed": "20 km/h"},
                   simulation={"step": "5 ms", "duration": "40 s", "output_step": "0.1 s"})
    tr, cat = build(d)
    res = Simulator(tr, cat).run()
    assert res.unit("F") == "N" and res.coords("F") == ("coupler", res.couplers)
    assert res.coords("v") == ("vehicle", res.vehicles) and res.locomotives == ["loco1"]
    L = [v.length for v in tr.vehicles]
    assert res.coupler_position_m == pytest.approx(np.cumsum(L)[:-1])
    assert res.vehicle_position_m[0] == pytest.approx(L[0] / 2)
    with pytest.raises(KeyError, match="did you mean v_ref"):
        res["vref"]
    # F is signed; max_compression is a magnitude of the same events
    # (the extremes come from every step, the records every 0.1 s: they bound them)
    assert res.max_compression.max() >= -res["F"].min() - 1e-6 and res["F"].min() < 0
    assert (res.max_compression >= 0).all()
    s = res.summary()
    assert s["max_compression"]["force_kN"] == pytest.approx(res.max_compression.max() / 1e3)
    assert not tr.simulation.stop_when_stopped and s["stopping_distance_m"] is not None
    still = np.argmax(np.all(np.abs(res["v"]) < 0.01, axis=1))
    assert s["stopping_distance_m"] == pytest.approx(res["x"][still, 0] - res["x"][0, 0])
    res.save(tmp_path / "r", plots=True)
    back = load_result(tmp_path / "r")
    assert type(back) is type(res) and back.couplers == res.couplers and back.locomotives == res.locomotives
    assert np.array_equal(back["F"], res["F"]) and np.array_equal(back.ext, res.ext[:len(res.couplers)])
    assert back.summary()["max_tension"] == s["max_tension"]


def test_every_command_speaks_json_and_has_a_version(tmp_path):
    import yaml as _yaml
    f = tmp_path / "t.yaml"
    f.write_text(_yaml.safe_dump(D))
    run_cli = lambda *a: subprocess.run([sys.executable, "-m", "symtrain.cli", *a], cwd=tmp_path,
                                        capture_output=True, text=True)
    v = run_cli("--version")
    assert v.returncode == 0 and v.stdout.startswith("symtrain ")
    chk = run_cli("check", "t.yaml", "--json")
    assert chk.returncode == 0 and json.loads(chk.stdout)["vehicles"] == 5
    exp = run_cli("export", "t.yaml", "--json", "--out", "gen")
    assert exp.returncode == 0 and (tmp_path / json.loads(exp.stdout)["path"]).is_dir()


def test_dataframe_and_xarray_hold_the_same_numbers_with_units_and_coordinates():
    """``to_dataframe`` (long table) and ``to_xarray`` (labelled arrays) carry exactly the
    recorded arrays, each with its unit and its vehicles / couplers (the [frames] extra)."""
    pytest.importorskip("pandas")
    pytest.importorskip("xarray")
    res = run(D)
    df = res.to_dataframe()
    F = df[df.quantity == "F"]
    assert set(F.unit) == {"N"} and list(F.item.unique()) == res.couplers
    got = F.pivot(index="t_s", columns="item", values="value")[res.couplers].to_numpy()
    assert np.array_equal(got, res["F"])
    ds = res.to_xarray()
    assert ds["v"].attrs["units"] == "m/s" and list(ds["v"].dims) == ["t", "vehicle"]
    assert np.array_equal(ds["v"].values, res["v"]) and list(ds["vehicle"].values) == res.vehicles
    assert np.array_equal(ds["coupler_position"].values, res.coupler_position_m)
