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


@requires_cc
def test_composition_optimisation_never_worse_than_baseline():
    consist = [{"type": "E402B", "role": "lead"}] + \
        [{"type": "Sgmmns", "payload": p} for p in ("100 %", "0 %", "100 %", "0 %", "100 %", "0 %")] + \
        [{"type": "E402B", "role": "remote", "radio_delay": "1 s"}]
    prob = Composition(consist, objective="J2", manoeuvres=("start",), simulation={"duration": "15 s"})
    res = prob.run(size=6, iterations=3, patience=3, seed=0, workers=2)
    assert res.best_fitness <= res.baseline_fitness == pytest.approx(1.0)
    arranged = prob.arrange(res.best)
    assert arranged[0]["role"] == "lead" and sorted(map(str, arranged)) == sorted(map(str, consist))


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
                        "--out", str(tmp_path / "best.yaml")], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "baseline 1" in p.stdout
    chk = subprocess.run([sys.executable, "-m", "symtrain.cli", "check", str(tmp_path / "best.yaml")],
                         capture_output=True, text=True)
    assert chk.returncode == 0 and "8 vehicles" in chk.stdout
