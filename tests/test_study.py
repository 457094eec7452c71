"""Population generator and study runner: limits, reproducibility, Dask == local pool,
killed workers and interruptions lose no finished run, failures are recorded."""
import csv
import os
import signal
from pathlib import Path

import pytest

from symtrain.input.catalogue import Catalogue
from symtrain.studies.population import Rule, generate_population, load_population, save_population
from symtrain.studies.study import parse_spec, read_rows, run_study

from conftest import requires_cc

pytestmark = requires_cc

SPEC = {"name": "t", "population": {"size": 3, "seed": 5, "max_mass": "900 t", "max_length": "400 m"},
        "manoeuvres": ["start", "emergency_brake"],
        "variants": {"detailed": {"coupler": "uic_screw"}, "simple": {"coupler": "uic_static_buffers"}},
        "compare": ["detailed", "simple"], "simulation": {"duration": "8 s"}}


def test_generator_limits_and_seed():
    cat = Catalogue()
    rule = Rule(wagons=(("Sgmmns", 1.0),), max_mass=3200e3, max_length=1500.0)
    pop = generate_population(rule, 40, 11, cat)
    sg = cat.vehicles["Sgmmns"].params
    for r in pop:
        assert r.mass_t * 1e3 <= 3200e3 and r.length_m <= 1500.0
        assert all(0.0 <= f <= 1.0 for _, f in r.wagons)
        # the next wagon would break a limit: the train is as long or as heavy as allowed
        assert r.mass_t * 1e3 + sg["tare"] + sg["capacity"] > 3200e3 or r.length_m + sg["length"] > 1500.0 \
            or r.mass_t * 1e3 + sg["tare"] > 3200e3 - sg["capacity"]
        roles = [v.get("role") for v in r.consist() if "role" in v]
        assert roles == ["lead", "multiple", "remote"]
    again = generate_population(rule, 40, 11, cat)
    assert [r.wagons for r in again] == [r.wagons for r in pop]
    assert generate_population(rule, 40, 12, cat)[0].wagons != pop[0].wagons


def test_population_round_trip(tmp_path):
    pop = generate_population(Rule(middle=(0.5,)), 5, 3, Catalogue())
    save_population(pop, tmp_path / "p.csv")
    back = load_population(tmp_path / "p.csv")
    assert [r.consist() for r in back] == [r.consist() for r in pop]
    assert any(v.get("role") == "remote" for v in back[0].consist()[3:-1])   # the middle locomotive


def _table(folder):
    with open(folder / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    return {r["run_id"]: (r["status"], r["max_tension_kN"], r["max_compression_kN"]) for r in rows}


def test_local_study_with_comparison(tmp_path):
    rep = run_study(parse_spec(SPEC), tmp_path / "s", workers=2, progress=False)
    assert rep.runs == 12 and rep.failed == 0
    assert (tmp_path / "s" / "fig7_scatter.png").exists() and (tmp_path / "s" / "fig8_box.png").exists()
    import json
    comp = json.loads((tmp_path / "s" / "comparison.json").read_text())
    assert set(comp["manoeuvres"]) == {"start", "emergency_brake"}
    assert comp["manoeuvres"]["start"]["LTF"]["n"] == 3
    # resuming a finished study runs nothing
    again = run_study(parse_spec(SPEC), tmp_path / "s", workers=2, progress=False)
    assert again.ran_now == 0


def test_interrupted_study_resumes_to_the_same_table(tmp_path):
    spec = parse_spec(SPEC)
    run_study(spec, tmp_path / "full", workers=2, progress=False)
    part = run_study(spec, tmp_path / "part", workers=2, progress=False, max_runs=5)
    assert part.ran_now == 5 and not (tmp_path / "part" / "results.csv").exists()
    rest = run_study(spec, tmp_path / "part", workers=2, progress=False)
    assert rest.ran_now == 7
    assert _table(tmp_path / "part") == _table(tmp_path / "full")


def test_runs_of_one_structure_together_give_the_rows_of_runs_alone(tmp_path):
    from symtrain.studies.study import Task, folder_population, groups_of, run_group, run_key, run_one, train_dict
    spec = parse_spec(dict(SPEC, population={"size": 6, "seed": 5, "max_mass": "900 t", "max_length": "400 m"}))
    pop = folder_population(spec, tmp_path, tmp_path / "study.json")
    v = spec.variants["detailed"]
    tasks = [Task(f"r{r.train_id}", r, "emergency_brake", "detailed", v, spec.simulation,
                  run_key(train_dict(r, "emergency_brake", v, spec.simulation))) for r in pop]
    tasks.sort(key=lambda t: t.row.n_vehicles)
    groups = groups_of(tasks)
    assert any(len(g) > 1 for g in groups)                   # some runs share a structure
    assert [t for g in groups for t in g] == tasks
    fields = ("status", "max_tension_kN", "tension_coupler", "max_compression_kN", "compression_time_s",
              "stopping_distance_m", "final_speed_kmh")
    for g in groups:
        together = run_group(g)
        for t, row in zip(g, together):
            alone = run_one(t)
            assert row["run_id"] == t.run_id and row["status"] == "ok"
            assert {k: row[k] for k in fields} == {k: alone[k] for k in fields}


def test_a_job_is_one_structure_every_manoeuvre_and_its_rows_are_the_runs_alone(tmp_path):
    """jobs_of: every task once, in order, one vehicle count and variant per job, at most
    ``size``; a job spanning both manoeuvres (unsorted too) gives each run's own row."""
    from symtrain.studies.study import Task, folder_population, jobs_of, run_group, run_key, run_one, train_dict
    spec = parse_spec(dict(SPEC, population={"size": 4, "seed": 5, "max_mass": "900 t", "max_length": "400 m"},
                           manoeuvres=["start", "emergency_brake"]))
    pop = folder_population(spec, tmp_path, tmp_path / "study.json")
    v = spec.variants["detailed"]
    tasks = [Task(f"r{r.train_id}-{m}", r, m, "detailed", v, spec.simulation,
                  run_key(train_dict(r, m, v, spec.simulation))) for r in pop for m in spec.manoeuvres]
    tasks.sort(key=lambda t: (t.row.n_vehicles, t.manoeuvre))
    for size in (1, 3, 100):
        jobs = jobs_of(tasks, size)
        assert [t for j in jobs for t in j] == tasks and all(len(j) <= size for j in jobs)
        assert all(len({(t.row.n_vehicles, t.variant) for t in j}) == 1 for j in jobs)
    job = max(jobs_of(tasks, 100), key=len)
    assert len({t.manoeuvre for t in job}) == 2
    fields = ("status", "max_tension_kN", "max_compression_kN", "compression_time_s", "stopping_distance_m")
    for order in (job, job[::-1]):
        rows = run_group(order)
        assert [r["run_id"] for r in rows] == [t.run_id for t in order]
        for t, row in zip(order, rows):
            alone = run_one(t)
            assert row["status"] == "ok" and {k: row[k] for k in fields} == {k: alone[k] for k in fields}


def test_failed_run_is_recorded_and_the_study_goes_on(tmp_path):
    spec = dict(SPEC, variants={"ok": {"coupler": "uic_screw"}}, compare=[], manoeuvres=["start"])
    spec["simulation"] = {"duration": "8 s", "step": "0.3 s", "output_step": "0.3 s"}   # blows up
    rep = run_study(parse_spec(spec), tmp_path / "f", workers=1, progress=False)
    rows = read_rows(tmp_path / "f")
    assert rep.failed == len(rows) == 3
    assert all(r["status"] == "error" and "SimulationError" in r["error"] for r in rows)


def test_dask_cluster_matches_local_pool_and_survives_a_killed_worker(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = parse_spec(SPEC)
    run_study(spec, tmp_path / "local", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        seen = []
        pids = sorted(client.run(os.getpid).values())

        def kill_one(row):
            seen.append(row["run_id"])
            if len(seen) == 3:   # a worker process is killed mid-study (its nanny restarts it)
                os.kill(pids[0], signal.SIGKILL)

        rep = run_study(spec, tmp_path / "dask", client=client, progress=False, on_row=kill_one)
        assert pids[0] not in client.run(os.getpid).values()     # the kill did happen
    assert set(seen) <= {p.stem for p in (tmp_path / "dask" / "rows").glob("*.json")}   # nothing lost
    assert rep.runs == 12
    if not (tmp_path / "dask" / "results.csv").exists():      # the study completes on resume
        run_study(spec, tmp_path / "dask", workers=2, progress=False)
    assert _table(tmp_path / "dask") == _table(tmp_path / "local")


def test_cli_study_on_a_scheduler_address(tmp_path):
    distributed = pytest.importorskip("distributed")
    import subprocess
    import sys
    import yaml
    spec = dict(SPEC, manoeuvres=["emergency_brake"], variants={"detailed": {"coupler": "uic_screw"}}, compare=[])
    f = tmp_path / "study.yaml"
    f.write_text(yaml.safe_dump(spec))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        p = subprocess.run([sys.executable, "-m", "symtrain.cli", "study", str(f), "--out", str(tmp_path / "o"),
                            "--scheduler", cluster.scheduler_address, "--no-progress"],
                           capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "3 runs (3 now, 0 already done), 0 failed" in p.stdout
    assert len(_table(tmp_path / "o")) == 3


def test_a_study_folder_of_an_earlier_version_resumes_its_population():
    """The population digest a study folder keeps does not depend on how the rule is held in
    Python (the payload rule became a class after dec1cef): the digests of the example
    studies are the ones dec1cef wrote (computed there), for the uniform and the choice
    payload rules, so those folders resume instead of being refused."""
    from dataclasses import replace

    from symtrain.input.generate import PayloadDraw, PayloadRule
    from symtrain.studies.study import load_spec, population_digest
    root = Path(__file__).resolve().parents[1] / "examples"
    assert population_digest(load_spec(root / "study_small.yaml")) == "944c32aa309fc03b35eff4ac3bf03c18"
    assert population_digest(load_spec(root / "paper_population_2.yaml")) == "5d01d1024ede3ba524474b10303f3e84"
    spec = load_spec(root / "study_small.yaml")
    choice = replace(spec, rule=replace(spec.rule, payload=PayloadRule(PayloadDraw.CHOICE, choices=(0.0, 1.0))))
    assert choice.rule.payload.record() == ("choice", [0.0, 1.0])       # dec1cef's tuple form
    assert population_digest(choice) != population_digest(spec)
