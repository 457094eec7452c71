"""Results by name, saved atomically, summary and CLI output."""
import json
import subprocess
import sys

import numpy as np
import pytest

from symtrain.simulation.results import load_result

from factories import run, train_dict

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


def test_save_is_atomic_and_loads_back(tmp_path):
    res = run(D)
    out = res.save(tmp_path / "run1")
    got = load_result(out)
    assert np.array_equal(got["arrays"]["F"], res["F"])
    assert got["summary"]["vehicles"] == 5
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
