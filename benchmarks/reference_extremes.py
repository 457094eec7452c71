"""Every coupler's max/min force and their times for the reference train, to check that a
change leaves the results unchanged.

    python benchmarks/reference_extremes.py out.json     # then compare two such files

Cases: the bundled start manoeuvre, and emergency braking from 30 km/h with the
empirical, offline and coupled brake.  Only the package's top-level API is used, so the
same script runs on older checkouts (``PYTHONPATH=<checkout>``).
"""
import copy
import json
import sys

import yaml

from symtrain import DEFAULT_TRAIN, Simulator, parse


def cases():
    ref = yaml.safe_load(DEFAULT_TRAIN.read_text())
    out = {"start": ref}
    for bm in ("empirical", "offline", "coupled"):
        d = copy.deepcopy(ref)
        d["manoeuvre"] = {"kind": "emergency_brake", "initial_speed": "30 km/h"}
        d["brake"] = {"model": bm}
        d["simulation"] = dict(d.get("simulation", {}), duration="40 s")
        out["brake_" + bm] = d
    return out


def main(path):
    res = {}
    for k, d in cases().items():
        tr, cat = parse(copy.deepcopy(d))
        r = Simulator(tr, cat).run()
        res[k] = {"ext": r.ext.tolist(), "v_end": r["v"][-1].tolist(), "F_end": r["F"][-1].tolist()}
        print(f"{k:16s} max tension {r.max_tension.max() / 1e3:9.3f} kN  max compression "
              f"{r.max_compression.max() / 1e3:9.3f} kN")
    with open(path, "w") as fh:
        json.dump(res, fh)


if __name__ == "__main__":
    main(sys.argv[1])
