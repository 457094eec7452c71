"""Emergency-braking max tension of a validation population with each load device.

    python benchmarks/bench_load_device.py [--trains 50] [--brake offline]

The population of ``examples/study_small.yaml`` (the paper's rule), emergency brake from
30 km/h, the wagons' load device set to ``changeover`` (1.6 / 3.8 bar at 35 t gross),
``proportional`` (empty to loaded setting with the payload) or ``none`` (always loaded);
also with the locomotives' own air brake off, and (brake routes with the pipe solved)
electro-pneumatic: every distributor commanded at once over the data line, so no braking
wave runs along the pipe.  Prints the max tension over the trains (mean, min, max) for
each choice, side by side.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from symtrain.input.catalogue import Catalogue
from symtrain.input.config import parse
from symtrain.simulation.simulator import Simulator
from symtrain.studies.population import generate_population
from symtrain.studies.study import load_spec, train_dict

ROOT = Path(__file__).resolve().parent.parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--trains", type=int, default=50)
    ap.add_argument("--brake", default="offline")
    args = ap.parse_args()
    spec = load_spec(ROOT / "examples" / "study_small.yaml")
    pop = generate_population(spec.rule, args.trains, spec.seed, Catalogue())
    cases = [("changeover", True, False), ("proportional", True, False), ("none", True, False),
             ("changeover", False, False)]
    if args.brake != "empirical":
        cases.append(("changeover", True, True))
    out = {}
    t0 = time.perf_counter()
    for device, loco_brake, ep in cases:
        peaks, comp = [], []
        for row in pop:
            d = train_dict(row, "emergency_brake", {"coupler": "uic_screw"}, spec.simulation)
            d["vehicle_types"] = {"Sgmmns_x": {"base": "Sgmmns", "params": {"load_device": device}}}
            for v in d["train"]["consist"]:
                if v["type"] == "Sgmmns":
                    v["type"] = "Sgmmns_x"
            d["brake"] = {"model": args.brake, "locomotive_air_brake": loco_brake, "electro_pneumatic": ep}
            tr, cat = parse(d, f"<train {row.train_id}>")
            r = Simulator(tr, cat).run()
            peaks.append(r.max_tension.max() / 1e3)
            comp.append(r.max_compression.max() / 1e3)
        out[(device, loco_brake, ep)] = (np.array(peaks), np.array(comp))
    print(f"{args.trains} trains, emergency brake from 30 km/h, brake model {args.brake}, "
          f"{time.perf_counter() - t0:.0f} s")
    print(f"{'load device':14s} {'loco air brake':>14s} {'EP':>5s} {'max tension kN: mean':>22s} {'min':>7s} {'max':>7s}"
          f" {'max compression kN: mean':>26s}")
    for (device, lb, ep), (p, c) in out.items():
        print(f"{device:14s} {str(lb):>14s} {str(ep):>5s} {p.mean():22.1f} {p.min():7.1f} {p.max():7.1f} {c.mean():26.1f}")


if __name__ == "__main__":
    main()
