"""Why the off-line brake's end of stop compresses an optimised train harder than the empirical brake.

    python benchmarks/stop_runin.py [--train 2] [--out docs/results/lcf-origin-population-2-J1]

Train ``--train`` of the paper preset's population-2 J1 sample (the arrangement J1 found,
from the stored rows of ``docs/results/sample*-paper-population-2-J1-rear``) is braked
(emergency, 30 km/h, as the optimiser scores it) once with each brake route.  For the
coupler that carries the train's largest compression it writes, over the stop:

* the mean brake-cylinder pressure of the light (payload < 10 t) and the loaded (> 40 t)
  wagons, and their brake force per unit mass;
* the brake force per unit mass of the part of the train ahead of that coupler and of the
  part behind it, and the quasi-static estimate of the compression their difference drives,
  ``M_a M_b / (M_a + M_b) (F_a / M_a - F_b / M_b)`` (resistances and the locomotives'
  dynamic brake left out);
* the force in that coupler.

Output: ``stop_runin.md`` (the table) and ``stop_runin.png`` (the histories).
"""
import argparse
import copy
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lcf_origin import run_input  # noqa: E402

from symtrain import Simulator, parse  # noqa: E402
from symtrain.input.catalogue import Catalogue  # noqa: E402
from symtrain.studies.optimise import arranged  # noqa: E402
from symtrain.studies.population import generate_population  # noqa: E402
from symtrain.studies.population_optimise import _raw, load_rows  # noqa: E402
from symtrain.studies.study import load_spec  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROUTES = ("brake offline", "brake empirical")
LIGHT_T, LOADED_T = 10.0, 40.0       # payload classes [t]
TIMES = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0)


def histories(raw, train, route):
    tr, cat = parse(run_input(raw, train, "emergency_brake", route), "<stop>")
    res = Simulator(tr, cat).run()
    return tr, res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "lcf-origin-population-2-J1")
    a = ap.parse_args(argv)
    spec = load_spec(ROOT / "examples" / "paper_population_2.yaml")
    folder = sorted((ROOT / "docs" / "results").glob("sample*-paper-population-2-J1-rear"),
                    key=lambda p: int(p.name.split("-")[0][len("sample"):]))[-1]
    rows = {r["train_id"]: r for r in load_rows(folder)}
    if a.train not in rows:
        ap.error(f"--train {a.train}: {folder.name} has the trains {min(rows)} to {max(rows)}")
    if a.out.exists() and not a.out.is_dir():
        ap.error(f"--out {a.out}: not a folder")
    row = rows[a.train]
    raw = _raw(spec, generate_population(spec.rule, a.train + 1, spec.seed, Catalogue())[a.train])
    base, _ = parse(copy.deepcopy(raw), "<stop>")
    train = arranged(base, row["order"], True)
    pay = np.array([0.0 if v.is_loco else v.payload / 1e3 for v in train.vehicles])
    wagon = np.array([not v.is_loco for v in train.vehicles])
    light, loaded = wagon & (pay < LIGHT_T), wagon & (pay > LOADED_T)
    runs = {r: histories(raw, train, r) for r in ROUTES}
    # the coupler of the largest compression with the off-line brake (the harder stop)
    F0 = runs[ROUTES[0]][1]["F"]
    k = int(np.argmin(F0.min(axis=0)))
    M = np.array([v.mass for v in train.vehicles])      # [kg] (Vehicle.mass)
    Ma, Mb = M[:k + 1].sum(), M[k + 1:].sum()
    red = Ma * Mb / (Ma + Mb)
    n = len(train.vehicles)
    lines = [f"# The end-of-stop compression of train {a.train} as optimised (J1), both brake routes", "",
             f"From `benchmarks/stop_runin.py` on `{folder.name}` (the arrangement J1 found); emergency brake "
             f"from 30 km/h.  Coupler {k} ({100 * (k + 1) / n:.0f} % of the train) carries the largest "
             f"compression with the off-line brake.  Ahead of it {Ma / 1e3:.0f} t with "
             f"{int((light[:k + 1]).sum())} of the {int(light.sum())} light wagons (payload < {LIGHT_T:g} t), "
             f"behind it {Mb / 1e3:.0f} t.", "",
             "| route | t [s] | p_bc light / loaded [bar] | F_B/m light / loaded [m/s²] | F_B/M ahead / behind [m/s²] "
             "| quasi-static compression [kN] | coupler force [kN] |", "|---" * 7 + "|"]
    series = {}
    for route, (tr, res) in runs.items():
        t, pbc, FB, F = res.t, res["p_bc"], res["F_B"], res["F"]
        spec_f = FB / M
        a_ahead, a_behind = FB[:, :k + 1].sum(axis=1) / Ma, FB[:, k + 1:].sum(axis=1) / Mb
        series[route] = dict(t=t, pl=pbc[:, light].mean(axis=1) / 1e5, pL=pbc[:, loaded].mean(axis=1) / 1e5,
                             aa=a_ahead, ab=a_behind, Fk=-F[:, k] / 1e3, qs=red * (a_ahead - a_behind) / 1e3)
        for tt in TIMES + (t[-1],):
            j = min(int(np.searchsorted(t, tt - 1e-9)), len(t) - 1)
            lines.append(f"| {route.split()[1]} | {t[j]:.1f} | {pbc[j, light].mean() / 1e5:.2f} / "
                         f"{pbc[j, loaded].mean() / 1e5:.2f} | {spec_f[j, light].mean():.2f} / {spec_f[j, loaded].mean():.2f} "
                         f"| {a_ahead[j]:.2f} / {a_behind[j]:.2f} | {red * (a_ahead[j] - a_behind[j]) / 1e3:.0f} "
                         f"| {-F[j, k] / 1e3:.0f} |")
        i = int(np.argmin(F[:, k]))
        lines.append(f"| {route.split()[1]}: largest at coupler {k} | {t[i]:.1f} | | | | | **{-F[i, k] / 1e3:.0f}** |")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "stop_runin.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    for route, s in series.items():
        ls = "-" if route == ROUTES[0] else "--"
        name = route.split()[1]
        ax[0].plot(s["t"], s["pl"], ls, color="C0", label=f"light wagons, {name}")
        ax[0].plot(s["t"], s["pL"], ls, color="C3", label=f"loaded wagons, {name}")
        ax[1].plot(s["t"], s["aa"], ls, color="C2", label=f"ahead of coupler {k}, {name}")
        ax[1].plot(s["t"], s["ab"], ls, color="C1", label=f"behind, {name}")
        ax[2].plot(s["t"], s["Fk"], ls, color="k", label=f"coupler {k}, {name}")
        ax[2].plot(s["t"], s["qs"], ls, color="C4", label=f"quasi-static estimate, {name}")
    ax[0].set(xlabel="t [s]", ylabel="brake-cylinder pressure [bar]", title="cylinders: light and loaded wagons")
    ax[1].set(xlabel="t [s]", ylabel="brake force / mass [m/s²]", title="the two parts of the train")
    ax[2].set(xlabel="t [s]", ylabel="compression [kN]", title=f"coupler {k} ({100 * (k + 1) / n:.0f} %)")
    for x in ax:
        x.grid(alpha=0.3)
        x.legend(fontsize=7)
    fig.suptitle(f"Emergency brake of population 2, train {a.train}, as optimised by J1: off-line (solid) "
                 "and empirical (dashed) brake")
    fig.tight_layout()
    fig.savefig(a.out / "stop_runin.png", dpi=110)


if __name__ == "__main__":
    main()
