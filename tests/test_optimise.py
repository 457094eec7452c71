"""Global Neighbourhood Algorithm: on a permutation problem with a known optimum, and on a
train composition (one kernel, never worse than the baseline)."""
import numpy as np
import pytest

from symtrain.studies.optimise import Composition, gna

from conftest import requires_cc


def test_gna_sorts_a_permutation():
    # minimise the number of inversions: the optimum is the identity (fitness 0)
    target = np.arange(9)

    def inversions(o):
        o = np.asarray(o)
        return float(sum((o[i] > o[j]) for i in range(len(o)) for j in range(i + 1, len(o))))
    res = gna(inversions, 9, np.random.default_rng(3), size=20, iterations=300, patience=60)
    assert res.best_fitness == 0.0 and list(res.best) == list(target)
    assert all(a >= b for a, b in zip(res.history, res.history[1:]))      # elitist: never worse


def test_gna_is_reproducible():
    f = lambda o: float(np.dot(o, np.arange(len(o))))  # noqa: E731
    a = gna(f, 7, np.random.default_rng(1), iterations=20)
    b = gna(f, 7, np.random.default_rng(1), iterations=20)
    assert a.best == b.best and a.history == b.history


def _file(consist, manoeuvre=None, track=None, **kw):
    from factories import train_dict
    d = train_dict(consist, manoeuvre=manoeuvre or {"kind": "start"}, track=track,
                   simulation={"step": "5 ms", "duration": "15 s", "output_step": "0.5 s"}, **kw)
    return d


CONSIST = [{"type": "E402B", "role": "lead"}] + \
    [{"type": "Sgmmns", "payload": p} for p in ("100 %", "0 %", "100 %", "0 %", "100 %", "0 %")] + \
    [{"type": "E402B", "role": "remote", "radio_delay": "1 s"}]


@requires_cc
def test_composition_optimisation_never_worse_than_baseline():
    prob = Composition(_file(CONSIST), objective="J2")
    res = prob.run(size=6, iterations=3, patience=3, seed=0, workers=2)
    assert res.best_fitness <= res.baseline_fitness == pytest.approx(1.0)
    best = prob.arrange(res.best)
    assert best.vehicles[0].role == "lead"
    assert sorted(v.name for v in best.vehicles) == sorted(v.name for v in prob.train.vehicles)


@requires_cc
@pytest.mark.parametrize("objective", ["J1", "J2"])
def test_dropping_hopeless_candidates_changes_nothing_but_the_work(objective):
    """A candidate whose forces so far already make it no better than the population's
    worst is not simulated further (its run stops at that step, its other manoeuvres are
    not run): the search (every population, the best, its forces) is the one that
    simulates every candidate completely, with fewer simulations."""
    prob = Composition(_file(CONSIST), objective=objective, manoeuvres=("start", "emergency_brake"), duration="20 s")
    kw = dict(size=8, iterations=8, patience=8, seed=2, workers=1)
    full, lean = prob.run(drop=False, **kw), prob.run(drop=True, **kw)
    assert full.abandoned == 0 and lean.abandoned > 0
    assert lean.best == full.best and lean.history == full.history and lean.iterations == full.iterations
    assert lean.best_forces == full.best_forces and lean.evaluations == full.evaluations


@requires_cc
def test_optimise_scores_the_file_itself():
    """The candidates are the file's train: its track, manoeuvre and custom types.  The
    baseline J1 equals a plain run of the file, and a steeper track (another scenario)
    scores differently."""
    from symtrain.input.config import parse
    from symtrain.simulation.simulator import Simulator
    types = {"Heavy": {"base": "Sgmmns", "params": {"tare": "30 t"}}}
    consist = CONSIST[:3] + [{"type": "Heavy", "payload": "50 %"}] + CONSIST[3:]
    level = _file(consist, vehicle_types=types)
    uphill = _file(consist, vehicle_types=types, track={"gradient": [{"from": "-2000 m", "value": "12 ‰"}]})
    scores = {}
    for name, d in (("level", level), ("uphill", uphill)):
        prob = Composition(d, objective="J1")
        res = prob.run(size=4, iterations=1, patience=1, seed=0, workers=1)
        train, cat = parse(d, "<t>")
        direct = Simulator(train, cat).run().max_tension.max()
        assert res.baseline_fitness == pytest.approx(direct, rel=1e-12)
        scores[name] = res.baseline_fitness
    assert scores["uphill"] > 1.2 * scores["level"]
    # a custom brake manoeuvre of the file is scored as written
    brake = _file(consist, vehicle_types=types, manoeuvre={"kind": "emergency_brake", "initial_speed": "40 km/h"})
    prob = Composition(brake, objective="J1")
    train, cat = parse(brake, "<t>")
    assert prob.run(size=2, iterations=1, patience=1, workers=1).baseline_fitness == pytest.approx(
        Simulator(train, cat).run().max_tension.max(), rel=1e-12)


def test_moved_locomotives_follow_the_operating_rule():
    prob = Composition(_file(CONSIST[:1] + [{"type": "E402B", "role": "multiple"}] + CONSIST[1:-1]
                             + [{"type": "E402B", "role": "remote", "radio_delay": "2 s"}]))
    n = prob.n                                  # body: multiple loco, 6 wagons, remote loco
    mid = [1, 2, 3, 0, 4, 5, 6, 7]              # the wired locomotive to the middle
    t = prob.arrange(mid)
    roles = {v.name: (v.role, v.radio_delay) for v in t.vehicles if v.is_loco}
    assert roles["loco2"] == ("remote", 2.0)    # away from the head: radio-remote, the train's delay
    front = [7] + list(range(7))                # the rear locomotive right behind the lead
    t = prob.arrange(front)
    roles = {v.name: (v.role, v.radio_delay) for v in t.vehicles if v.is_loco}
    assert roles["loco3"] == ("multiple", 0.0) and roles["loco2"] == ("multiple", 0.0)
    assert n == 8


@requires_cc
def test_cli_optimise_writes_a_valid_train(tmp_path):
    import subprocess
    import sys
    import yaml
    from factories import train_dict
    d = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "100 %", "count": 3},
                    {"type": "Sgmmns", "payload": "0 %", "count": 3}, {"type": "E402B", "role": "remote"}],
                   manoeuvre={"kind": "start"})
    f = tmp_path / "t.yaml"
    f.write_text(yaml.safe_dump(d))
    p = subprocess.run([sys.executable, "-m", "symtrain.cli", "optimise", str(f), "--population", "4",
                        "--iterations", "1", "--manoeuvres", "emergency_brake", "--workers", "1",
                        "--out", str(tmp_path / "best.yaml"), "--results", str(tmp_path / "res")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "baseline 1" in p.stdout
    # the result folder (the house pattern) loads back: the same report, the same train file
    from symtrain.studies.composition_result import CompositionResult
    assert sorted(q.name for q in (tmp_path / "res").iterdir()) == [".symtrain", "optimise.png", "summary.json",
                                                                    "train.yaml", "trajectory.npz"]
    back = CompositionResult.load(tmp_path / "res")
    assert back.report() in p.stdout
    assert len(repr(back).splitlines()) == 1 and len(repr(back)) < 300
    assert back.train_file() == (tmp_path / "res" / "train.yaml").read_text()
    assert (tmp_path / "best.yaml").read_text().endswith(back.train_file())      # after symtrain's header line
    assert back.summary()["population_size"] == 4 and len(back.search.history) == back.search.iterations + 1
    assert sorted(back.mass_after) == pytest.approx(sorted(back.mass_before))     # the same vehicles, rearranged
    assert back.search.best_fitness <= back.search.baseline_fitness
    chk = subprocess.run([sys.executable, "-m", "symtrain.cli", "check", str(tmp_path / "best.yaml")],
                         capture_output=True, text=True)
    assert chk.returncode == 0 and "8 vehicles" in chk.stdout


@requires_cc
def test_population_optimisation_resumes_and_reports_statistics(tmp_path):
    """Every train of a study population optimised (J1 never above the baseline), a row per
    train keyed by its inputs (a rerun reuses them), the statistics and the figure."""
    import json
    from symtrain.studies.population_optimise import GnaSettings, optimise_population
    from symtrain.studies.study import parse_spec
    spec = parse_spec({"name": "tiny", "population": {"size": 3, "seed": 2, "max_mass": "600 t",
                                                      "max_length": "150 m", "head_locomotives": 1,
                                                      "rear_locomotives": 1},
                       "manoeuvres": ["start"], "simulation": {"duration": "15 s"}})
    g = GnaSettings(size=4, iterations=2, patience=2)
    seen = []
    st = optimise_population(spec, tmp_path / "o", "J1", trains=3, gna=g, workers=2, on_train=seen.append)
    assert len(seen) == 3 and st["trains"] == 3
    rows = [json.loads(p.read_text()) for p in sorted((tmp_path / "o" / "rows").glob("*.json"))]
    assert all(r["ltf_after_kN"] <= r["ltf_before_kN"] * (1 + 1e-12) for r in rows)
    assert all(sorted(r["payload_after_t"]) == pytest.approx(sorted(r["payload_before_t"])) for r in rows)
    assert st["ltf"]["n"] == 3 and "mean_pct" in st["ltf"] and st["iterations"]["mean"] >= 1
    assert (tmp_path / "o" / "population_optimisation.png").exists() and (tmp_path / "o" / "time_histories.png").exists()
    again = []
    optimise_population(spec, tmp_path / "o", "J1", trains=3, gna=g, workers=2, on_train=again.append)
    assert again == []                                   # nothing recomputed
    changed = []
    optimise_population(spec, tmp_path / "o", "J1", trains=1, gna=GnaSettings(size=4, iterations=1),
                        workers=2, on_train=changed.append)
    assert len(changed) == 1                             # another GNA setting: recomputed


def test_population_optimisation_on_dask_equals_the_local_one(tmp_path):
    """Every train one task on a Dask cluster: the same rows as the local run (the GNA is
    seeded and the simulations deterministic), written as the tasks finish."""
    import json
    distributed = pytest.importorskip("distributed")
    from symtrain.studies.population_optimise import GnaSettings, optimise_population
    from symtrain.studies.study import parse_spec
    spec = parse_spec({"name": "tiny", "population": {"size": 2, "seed": 5, "max_mass": "500 t",
                                                      "max_length": "120 m", "head_locomotives": 1,
                                                      "rear_locomotives": 1},
                       "manoeuvres": ["start"], "simulation": {"duration": "10 s"}})
    g = GnaSettings(size=4, iterations=2, patience=2)
    local = optimise_population(spec, tmp_path / "local", "J2", trains=2, gna=g, workers=2)
    seen = []
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        dask = optimise_population(spec, tmp_path / "dask", "J2", trains=2, gna=g, client=client,
                                   on_train=seen.append)
    assert len(seen) == 2
    for name in ("00000.json", "00001.json"):
        a, b = (json.loads((tmp_path / d / "rows" / name).read_text()) for d in ("local", "dask"))
        for k in ("fitness_after", "ltf_after_kN", "lcf_after_kN", "order", "iterations", "evaluations"):
            assert a[k] == b[k], k
    assert dask["ltf"]["mean_pct"] == pytest.approx(local["ltf"]["mean_pct"], abs=1e-12)
