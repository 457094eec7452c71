"""The GNA's presets against hand-worked cases: the paper's stopping rule, its population
size rule (reconstructed), its neighbourhood; the study file's ``optimise`` section; and the
statistics of a stored sample recomputed from its rows."""
import json

import numpy as np
import pytest
from conftest import requires_cc

from symtrain.core.errors import InputError
from symtrain.studies.gna import PRESETS, GnaSettings, Neighbourhood, Preset, gna, paper_population_size


def _scripted(best_per_iteration, size):
    """An ``evaluate_many`` whose first batch scores 10 for every candidate and whose k-th
    batch scores ``best_per_iteration[k-1]`` for its first candidate and 100 for the rest."""
    calls = []

    def many(orders, worse_than):
        calls.append(len(orders))
        if len(calls) == 1:
            return [10.0] * len(orders)
        k = len(calls) - 2
        best = best_per_iteration[k] if k < len(best_per_iteration) else 100.0
        return [best] + [100.0] * (len(orders) - 1)
    return many, calls


@pytest.mark.parametrize("bests, patience, stop_at, history", [
    # 10 -> 9 (-10 %) -> 8.9995 (-0.0056 %, below 0.01 %): the paper stops at iteration 2
    ([9.0, 8.9995, 1.0], 1, 2, [10.0, 9.0, 8.9995]),
    # -0.02 % is an improvement; then no candidate better (100): stop at iteration 3
    ([9.0, 9.0 * (1 - 2e-4), 100.0], 1, 3, [10.0, 9.0, 9.0 * (1 - 2e-4), 9.0 * (1 - 2e-4)]),
    # symtrain's patience 5: the same small step is one of five quiet iterations in a row
    ([9.0, 8.9995, 100.0, 100.0, 100.0, 100.0], 5, 6, [10.0, 9.0] + [8.9995] * 5),
])
def test_stopping_rule_by_hand(bests, patience, stop_at, history):
    many, calls = _scripted(bests, 6)
    res = gna(None, 5, np.random.default_rng(0), size=6, iterations=100, tol=1e-4, patience=patience,
              evaluate_many=many)
    assert res.iterations == stop_at
    assert res.history == pytest.approx(history, rel=0, abs=1e-15)
    assert calls == [6] + [6] * stop_at          # Z first, then Z/2 random + Z/2 neighbours per iteration
    assert res.evaluations == 6 * (1 + stop_at)


def test_stopping_rule_hits_the_iteration_limit():
    # an improvement of 1 % every iteration never converges: 100 iterations, the paper's limit
    bests = [10.0 * 0.99 ** k for k in range(1, 200)]
    many, _ = _scripted(bests, 4)
    res = gna(None, 5, np.random.default_rng(0), size=4, iterations=100, tol=1e-4, patience=1, evaluate_many=many)
    assert res.iterations == 100 and res.best_fitness == pytest.approx(10.0 * 0.99 ** 100)


@pytest.mark.parametrize("movable, z", [(2, 2), (7, 8), (8, 8), (56, 56), (57, 58), (1, 2)])
def test_paper_population_size_by_hand(movable, z):
    assert paper_population_size(movable) == z
    assert GnaSettings.of("paper").population_size(movable) == z
    assert GnaSettings.of("symtrain").population_size(movable) == 20
    assert GnaSettings.of("symtrain", size=7).population_size(movable) == 6    # made even, as the GNA does


def test_the_presets():
    paper, own = PRESETS[Preset.PAPER], PRESETS[Preset.SYMTRAIN]
    assert (paper.size, paper.iterations, paper.tol, paper.patience, paper.neighbourhood, paper.seed_baseline) == \
        (None, 100, 1e-4, 1, Neighbourhood.SWAP_TWO, False)
    assert (own.size, own.patience, own.neighbourhood, own.seed_baseline) == (20, 5, Neighbourhood.SWAP_OR_MOVE, True)
    assert GnaSettings.of("paper", patience=3, size=None).patience == 3
    assert json.loads(json.dumps(paper.record()))["neighbourhood"] == "swap_two"


def test_unseeded_first_population_is_the_random_draw():
    seen = []

    def many(orders, worse_than):
        seen.append([list(map(int, o)) for o in orders])
        return [float(np.dot(o, np.arange(len(o)))) for o in orders]
    gna(None, 6, np.random.default_rng(4), size=4, iterations=1, patience=1, evaluate_many=many)
    rng = np.random.default_rng(4)
    assert seen[0] == [list(map(int, rng.permutation(6))) for _ in range(4)]
    seen.clear()
    gna(None, 6, np.random.default_rng(4), size=4, iterations=1, patience=1, evaluate_many=many,
        baseline=list(range(6)))
    assert seen[0][0] == list(range(6))


def _composition(fix_rear=False):
    from test_optimise import CONSIST, _file
    from symtrain.studies.optimise import Composition
    return Composition(_file(CONSIST), objective="J1", fix_rear=fix_rear)


def test_paper_neighbourhood_swaps_two_vehicles_locomotives_included():
    prob = _composition()            # lead + 6 wagons + a remote locomotive: 7 placed vehicles
    assert prob.n == 7 and prob.locos == [6]
    rng = np.random.default_rng(0)
    pairs = set()
    base = list(range(prob.n))
    for _ in range(2000):
        o = prob.neighbour(base, rng, Neighbourhood.SWAP_TWO)
        diff = [k for k in range(prob.n) if o[k] != base[k]]
        assert len(diff) == 2 and o[diff[0]] == base[diff[1]] and o[diff[1]] == base[diff[0]]
        pairs.add(tuple(diff))
    assert len(pairs) == 7 * 6 // 2          # every pair, the locomotive's included
    # symtrain's: the locomotive moves (a shift, not a swap) or two wagons swap
    o = [prob.neighbour(base, np.random.default_rng(s), Neighbourhood.SWAP_OR_MOVE, 5) for s in range(200)]
    assert all(sorted(x) == base for x in o)
    moved = [x for x in o if x.index(6) != 6]
    assert moved and all(x[:x.index(6)] + x[x.index(6) + 1:] == base[:6] for x in moved)   # a shift


def test_optimise_section_of_a_study_file():
    from symtrain.studies.study import parse_spec
    base = {"name": "t", "population": {"size": 2, "max_mass": "600 t", "max_length": "150 m"},
            "manoeuvres": ["start"]}
    assert parse_spec(base).optimise == PRESETS[Preset.SYMTRAIN]
    spec = parse_spec({**base, "optimise": {"preset": "paper"}})
    assert spec.optimise == PRESETS[Preset.PAPER]
    spec = parse_spec({**base, "optimise": {"preset": "paper", "population": 30, "tolerance": "0.1 %",
                                            "patience": 2, "seed": 3}})
    assert (spec.optimise.size, spec.optimise.tol, spec.optimise.patience, spec.optimise.seed) == (30, 1e-3, 2, 3)
    assert spec.optimise.neighbourhood is Neighbourhood.SWAP_TWO and spec.optimise.preset is Preset.PAPER
    assert parse_spec({**base, "optimise": {"population": "paper"}}).optimise.size is None
    for bad, path in (({"preset": "fast"}, "optimise.preset"), ({"population": 1}, "optimise.population"),
                      ({"population": "all"}, "optimise.population"), ({"population": 10 ** 9}, "optimise.population"),
                      ({"iterations": 2.5}, "optimise.iterations"), ({"tolerance": "5 m"}, "optimise.tolerance"),
                      ({"neighbourhood": "shuffle"}, "optimise.neighbourhood"), ({"seed_baseline": "no"},
                                                                                   "optimise.seed_baseline"),
                      ({"zed": 3}, "optimise.zed"), ({"patience": 0}, "optimise.patience")):
        with pytest.raises(InputError) as err:
            parse_spec({**base, "optimise": bad}, "study.yaml")
        assert err.value.path == path and "study.yaml" in str(err.value)
    with pytest.raises(InputError) as err:
        parse_spec({**base, "optimise": [1]}, "study.yaml")
    assert err.value.path == "optimise"


def test_a_folders_rows_are_those_its_last_run_names(tmp_path):
    """rows/ may keep row files the last run did not use (an older code's key, a train
    beyond a smaller run): load_rows (and so an export) returns the rows stats.json names."""
    from symtrain.studies.population_optimise import export_rows, load_rows, statistics
    rows = tmp_path / "rows"
    rows.mkdir()
    row = {"ltf_before_kN": 400.0, "ltf_after_kN": 170.0, "lcf_before_kN": 200.0, "lcf_after_kN": 150.0,
           "iterations": 10, "evaluations": 500, "n_vehicles": 50, "wall_s": 1.0}
    for i, key in ((0, "new"), (1, "old"), (2, "new")):
        (rows / f"{i:05d}.json").write_text(json.dumps({**row, "train_id": i, "key": key, "ltf_after_kN": 160.0 + i}))
    (tmp_path / "stats.json").write_text(json.dumps({"rows": [[0, "new"], [1, "new"]]}))   # train 1 not recomputed yet
    assert [(r["train_id"], r["key"]) for r in load_rows(tmp_path)] == [(0, "new")]
    out = tmp_path / "stored"
    out.mkdir()
    export_rows(tmp_path, out)
    assert [r["train_id"] for r in load_rows(out)] == [0]
    assert statistics(load_rows(out))["trains"] == 1
    (tmp_path / "stats.json").unlink()                # a folder without a finished run: every file
    assert len(load_rows(tmp_path)) == 3


def test_stored_samples_recompute_from_their_rows():
    """Every sample kept in docs/results with its rows: its stats.json is the statistics of
    those rows (nothing in the figures or the tutorial's table comes from elsewhere)."""
    from pathlib import Path
    from symtrain.studies.population_optimise import ROWS_FILE, load_rows, statistics
    root = Path(__file__).resolve().parents[1] / "docs" / "results"
    samples = [p.parent for p in root.glob(f"*/{ROWS_FILE}")]
    assert samples                                  # the paper preset's samples keep their rows
    # and no sample is stored without them (its statistics could not be recomputed)
    assert sorted(p.parent for p in root.glob("sample*/stats.json")) == sorted(samples)
    for folder in samples:
        stored = json.loads((folder / "stats.json").read_text())
        again = statistics(load_rows(folder))
        for key, value in again.items():
            assert stored[key] == pytest.approx(value, rel=1e-12), (folder.name, key)


@requires_cc
def test_paper_preset_through_the_cli_and_its_statistics_from_the_rows(tmp_path, monkeypatch):
    """``symtrain optimise --study ... --preset paper``: every train searched with Z by the
    paper's rule (one candidate per vehicle placed) and the paper's stopping rule; the stored
    statistics are those of the rows, also after the rows are exported to one file."""
    import yaml
    from symtrain.cli import main
    from symtrain.studies.population_optimise import export_rows, load_rows, statistics
    monkeypatch.chdir(tmp_path)
    study = {"name": "tiny", "population": {"size": 2, "seed": 2, "max_mass": "600 t", "max_length": "150 m",
                                            "head_locomotives": 1, "rear_locomotives": 1},
             "manoeuvres": ["start"], "simulation": {"duration": "10 s"}, "optimise": {"preset": "symtrain"}}
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(study))
    assert main(["optimise", "--study", "study.yaml", "--objective", "J1", "--preset", "paper", "--iterations", "3",
                 "--workers", "2", "--out", "o", "--json"]) == 0
    stats = json.loads((tmp_path / "o" / "stats.json").read_text())
    assert stats["gna"]["preset"] == "paper" and stats["gna"]["patience"] == 1 and stats["gna"]["size"] is None
    rows = load_rows(tmp_path / "o")
    assert len(rows) == 2
    for r in rows:
        placed = r["n_vehicles"] - 1
        assert r["population_size"] == placed + placed % 2
        h = r["history"]
        # the paper's rule: every iteration but the last improved the best by more than 0.01 %
        assert all(a - b > 1e-4 * a for a, b in zip(h[:-2], h[1:-1]))
        assert r["iterations"] == 3 or h[-2] - h[-1] <= 1e-4 * h[-2]
        assert r["vehicles_before"][0] == "E402B" and len(r["payload_before_t"]) == r["n_vehicles"]
    again = statistics(rows)
    for key, value in again.items():
        assert stats[key] == pytest.approx(value, rel=1e-12)
    (tmp_path / "stored").mkdir()
    export_rows(tmp_path / "o", tmp_path / "stored")
    assert load_rows(tmp_path / "stored") == rows
