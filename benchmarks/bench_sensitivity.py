"""Sensitivities: what each method answers, against runs of the simulator; and what they cost.
Measured side by side in one run.

    python benchmarks/bench_sensitivity.py [train.yaml] [--scale 100]   # default: the reference train

For every wagon and for the max tension and the max compression of the train file's manoeuvre:

* the tool's default (``symtrain sensitivity``: the scale derivative over +- scale kg, with its
  own verdict smooth / rugged / one-sided);
* the benchmark's own probes, by separate runs of the simulator (what ``symtrain run`` runs):
  the central difference at the tool's scale (the reference); a wagon is *smooth at the
  scale* when the four half-interval slopes (runs at +-scale/2 and +-scale) agree with it
  within 20 %; and the response at +-scale/4 and +-3 scale/4 (points the tool never ran)
  against the tool's straight line, the error as a share of the line's change over the
  interval (|D| scale);
* the local derivative of the exact map (adjoint, argmax seed) and the smooth model's
  adjoint, against the same reference: why neither is the default.

Then the costs in simulations of the same run: the adjoint for all payloads (local, smooth),
the scale derivative (runs), forward mode.
"""
from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symtrain import DEFAULT_TRAIN, Simulator, parse  # noqa: E402
from symtrain.ocp.sensitivity import (PROBE_FRACTIONS, Method, PayloadGradient, Response,  # noqa: E402
                                      sensitivity, tangents)

AGREE = 0.10     # the issue's target: within 10 %


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("train", nargs="?", default=str(DEFAULT_TRAIN))
    ap.add_argument("--scale", type=float, default=100.0, help="kg")
    args = ap.parse_args()
    tr, cat = parse(copy.deepcopy(yaml.safe_load(Path(args.train).read_text())), args.train)
    sim = Simulator(tr, cat)
    runs = [sim.run() for _ in range(3)]
    t_sim = min(r.wall for r in runs)
    base = runs[0]
    f0 = {"max_tension": base.max_tension.max(), "max_compression": base.max_compression.max()}
    wag = [i for i, v in enumerate(tr.vehicles) if not v.is_loco]
    pay = np.array([v.payload for v in tr.vehicles])
    cap = np.array([0.0 if v.is_loco else v.type.params["capacity"] for v in tr.vehicles])
    h = args.scale

    # the benchmark's own probes: +- h and +- h/2 (independent runs of the simulator)
    probe = {}
    for i in wag:
        for d in (-h, -3 * h / 4, -h / 2, -h / 4, h / 4, h / 2, 3 * h / 4, h):
            p = pay.copy()
            p[i] = min(max(p[i] + d, 0.0), cap[i])
            r = sim.run(train=tr.with_payloads(p))
            probe[i, d] = (p[i] - pay[i], {"max_tension": r.max_tension.max(), "max_compression": r.max_compression.max()})

    print(f"sensitivities, {tr.name}: {len(tr.vehicles)} vehicles, {base.steps} steps of "
          f"{tr.simulation.step * 1e3:g} ms; one simulation {t_sim:.3f} s; scale +-{h:g} kg\n")
    for q in ("max_tension", "max_compression"):
        t0 = time.perf_counter()
        s = sensitivity(tr, cat, q, scale=h)
        t_scale = time.perf_counter() - t0
        loc = sensitivity(tr, cat, q, Method.LOCAL)
        smo = sensitivity(tr, cat, q, Method.SMOOTH)
        assert s.value == f0[q], "the reported peak is not the simulator's"
        print(f"{q}: reported {s.value / 1e3:.3f} kN = symtrain run's {f0[q] / 1e3:.3f} kN; "
              f"smooth model {smo.value / 1e3:.3f} kN (its exact max {smo.exact / 1e3:.3f} kN)")
        print(f"   {'wagon':<10}{'tool':>9}{'verdict':>10}{'ref':>9}{'err':>9}{'h/2 ref':>9}{'off-grid':>9}"
              f"{'local':>9}{'err':>7}{'smooth':>9}{'err':>7}{'bench':>8}   [N/kg]")
        stats = {"smooth": 0, "tool_ok": 0, "flag_ok": 0, "local_ok": 0, "smooth_ok": 0, "pred_ok": 0, "n": 0,
                 "flagged": 0, "flagged_not_smooth": 0}
        for i in wag:
            (hm, fm), (hm2, fm2), (hp2, fp2), (hp, fp) = (probe[i, d] for d in (-h, -h / 2, h / 2, h))
            ref = (fp[q] - fm[q]) / (hp - hm) if hp > hm else np.nan
            half = (fp2[q] - fm2[q]) / (hp2 - hm2) if hp2 > hm2 else np.nan
            # the benchmark's smoothness: the half-interval slopes on each side agree with ref
            slopes = [(fp[q] - fp2[q]) / (hp - hp2) if hp > hp2 else np.nan,
                      (fp2[q] - f0[q]) / hp2 if hp2 > 0 else np.nan,
                      (f0[q] - fm2[q]) / -hm2 if hm2 < 0 else np.nan,
                      (fm2[q] - fm[q]) / (hm2 - hm) if hm2 > hm else np.nan]
            ok = [x for x in slopes if np.isfinite(x)]
            smooth = len(ok) == 4 and max(abs(x - ref) for x in ok) <= 0.2 * abs(ref)
            # the tool's line at +-h/4 and +-3h/4 (not among its runs), against the response
            pred = max(abs(probe[i, d][1][q] - f0[q] - s.dJ_dpayload[i] * probe[i, d][0])
                       for d in (-3 * h / 4, -h / 4, h / 4, 3 * h / 4))
            pred_rel = pred / max(abs(ref) * h, 1e-12)
            e = lambda x: abs(x - ref) / abs(ref) if ref else np.inf    # noqa: E731
            stats["n"] += 1
            flagged = s.response[i] is not Response.SMOOTH
            stats["flagged"] += flagged
            stats["flagged_not_smooth"] += flagged and not smooth
            if smooth:
                stats["smooth"] += 1
                stats["tool_ok"] += e(s.dJ_dpayload[i]) <= AGREE
                stats["local_ok"] += e(loc.dJ_dpayload[i]) <= AGREE
                stats["smooth_ok"] += e(smo.dJ_dpayload[i]) <= AGREE
                stats["pred_ok"] += pred_rel <= AGREE
                stats["flag_ok"] += not flagged
            print(f"   {tr.vehicles[i].name:<10}{s.dJ_dpayload[i]:9.4f}{s.response[i].value:>10}{ref:9.4f}"
                  f"{e(s.dJ_dpayload[i]):9.1e}{half:9.4f}{pred_rel:9.1%}{loc.dJ_dpayload[i]:9.4f}{e(loc.dJ_dpayload[i]):7.1%}"
                  f"{smo.dJ_dpayload[i]:9.4f}{e(smo.dJ_dpayload[i]):7.1%}{'smooth' if smooth else 'RUGGED':>8}")
        n = stats["smooth"]
        print(f"\n   {n} of {stats['n']} wagons smooth at +-{h:g} kg by the benchmark's own probes; on them, within "
              f"{AGREE:.0%} of the reference: tool {stats['tool_ok']}/{n}, its line off its grid "
              f"{stats['pred_ok']}/{n} (error / (|D| scale)), local (exact adjoint) {stats['local_ok']}/{n}, "
              f"smooth model {stats['smooth_ok']}/{n}; the tool calls {stats['flag_ok']}/{n} of them smooth")
        print(f"   the tool flags {stats['flagged']} wagons (rugged or one-sided), {stats['flagged_not_smooth']} of them "
              f"rugged by the benchmark too; scale derivative {t_scale:.1f} s = {s.simulations:.0f} runs\n")

    pg_l, pg_s = PayloadGradient(tr, cat), PayloadGradient(tr, cat, method=Method.SMOOTH)
    for name, pg in (("local (exact laws)", pg_l), ("smooth model", pg_s)):
        pg()                              # warm
        w = []
        for _ in range(3):
            t0 = time.perf_counter()
            pg()
            w.append(time.perf_counter() - t0)
        print(f"   adjoint to all {len(wag)} payloads, {name:<20} {min(w):7.3f} s = {min(w) / t_sim:5.2f} simulations")
    print(f"   scale derivative to all {len(wag)} payloads: {s.simulations:.0f} simulations "
          f"({len(PROBE_FRACTIONS)} per wagon and the nominal run)")
    for nd in (1, 4):
        wrt = [f"payload:{tr.vehicles[i].name}" for i in wag[:nd]]
        t = min(tangents(tr, cat, wrt, Method.LOCAL).wall for _ in range(3))
        print(f"   forward mode (local), {nd} payload(s) {t:8.3f} s = {t / t_sim:6.2f} simulations")


if __name__ == "__main__":
    main()
