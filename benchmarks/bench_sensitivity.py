"""Cost and accuracy of the adjoint gradient, measured side by side in one run.

    python benchmarks/bench_sensitivity.py [train.yaml]   # default: the bundled reference train

For the train file's manoeuvre on the smooth model: the wall time of one simulation
(compiled, best of 3), of the adjoint gradient of the smooth max tension with respect to
every payload (forward run with tape + reverse sweep + chain rule through the packing,
best of 3), their ratio, and the gradient against central differences (1 kg steps) for a
few wagons; the sweep with the tape in segments (checkpoints); then forward mode (every output along 1 and 4 payloads, best of 3) in
simulations of the same run.
"""
from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symtrain import DEFAULT_TRAIN, Simulator, parse  # noqa: E402
from symtrain.ocp.sensitivity import PayloadGradient, sensitivity, smooth_peak, smooth_train, tangents  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("train", nargs="?", default=str(DEFAULT_TRAIN))
    args = ap.parse_args()
    tr, cat = parse(copy.deepcopy(yaml.safe_load(Path(args.train).read_text())), args.train)
    sim = Simulator(smooth_train(tr), cat)
    runs = [sim.run() for _ in range(3)]
    t_sim = min(r.wall for r in runs)
    sens = [sensitivity(tr, cat) for _ in range(3)]
    s = min(sens, key=lambda x: x.wall)
    n_pay = sum(not v.is_loco for v in tr.vehicles)
    print(f"adjoint gradient, {tr.name}: {len(tr.vehicles)} vehicles, {runs[0].steps} steps of "
          f"{tr.simulation.step * 1e3:g} ms, smooth model, one core\n")
    print(f"   one simulation            {t_sim:8.3f} s")
    print(f"   gradient to all {n_pay} payloads {s.wall:8.3f} s   (and to all {s.dJ_dP.size} runtime parameters)")
    print(f"   ratio                     {s.wall / t_sim:8.2f} simulations")
    print(f"   smooth max tension {s.value / 1e3:.2f} kN, exact {s.exact / 1e3:.2f} kN "
          f"(bound on the difference {s.gap_bound / 1e3:.2f} kN)\n")
    print(f"   {'wagon':<10}{'adjoint [N/kg]':>16}{'central diff.':>16}{'rel. error':>12}")
    pay = np.array([v.payload for v in tr.vehicles])
    wag = [i for i, v in enumerate(tr.vehicles) if not v.is_loco]
    for k in (wag[0], wag[len(wag) // 2], wag[-1]):
        pp, pm = pay.copy(), pay.copy()
        pp[k] += 1.0
        pm[k] -= 1.0
        fd = (smooth_peak(tr, cat, payload=pp) - smooth_peak(tr, cat, payload=pm)) / 2.0
        print(f"   {tr.vehicles[k].name:<10}{s.dJ_dpayload[k]:>16.6f}{fd:>16.6f}"
              f"{abs(s.dJ_dpayload[k] - fd) / max(abs(fd), 1e-12):>12.2e}")
    pg = PayloadGradient(tr, cat)
    K = int(np.ceil(np.sqrt(pg.n)))
    t_seg = min(pg.adj.gradient(pg.S0, pg.P0, 0.0, pg.h, pg.n, pg.delay, segment=K).wall for _ in range(3))
    print(f"\n   the tape in segments of {K} steps (checkpoints; a run too long for the whole tape): "
          f"{t_seg:.3f} s, {t_seg / t_sim:.2f} simulations (sweep only)")
    print("\n   forward mode (peaks, final speed, distance along each direction):")
    for nd in (1, 4):
        wrt = [f"payload:{tr.vehicles[i].name}" for i in wag[:nd]]
        t = min(tangents(tr, cat, wrt).wall for _ in range(3))
        print(f"   {nd} payload(s) {t:8.3f} s   {t / t_sim:6.2f} simulations")


if __name__ == "__main__":
    main()
