"""Dump every coupler's max/min force and their times for the reference train (start, and
emergency braking with the empirical, offline and coupled brake) to a JSON file, to check
that a refactoring leaves the results unchanged:  python benchmarks/reference_extremes.py out.json"""
import sys, json, copy, numpy as np, yaml
out = sys.argv[1]
try:
    from symtrain.config import DEFAULT_TRAIN, parse
except ImportError:
    from symtrain.input.config import DEFAULT_TRAIN, parse
from symtrain import Simulator
ref = yaml.safe_load(DEFAULT_TRAIN.read_text())
cases = {"start": ref}
for bm in ("empirical", "offline", "coupled"):
    d = copy.deepcopy(ref)
    d["manoeuvre"] = {"kind": "emergency_brake", "initial_speed": "30 km/h"}
    d["brake"] = {"model": bm}
    d["simulation"] = dict(d.get("simulation", {}), duration="40 s")
    cases["brake_" + bm] = d
res = {}
for k, d in cases.items():
    tr, cat = parse(copy.deepcopy(d))
    r = Simulator(tr, cat).run()
    res[k] = {"ext": r.ext.tolist(), "v_end": r["v"][-1].tolist(), "F_end": r["F"][-1].tolist()}
    print(k, r.max_tension.max(), r.max_compression.max())
json.dump(res, open(out, "w"))
