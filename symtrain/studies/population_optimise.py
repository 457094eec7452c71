"""Composition optimisation over a population (the paper's case study, Figs. 10-18).

``symtrain optimise --study study.yaml --objective J1 [--fix-rear] [--trains N]``

Every train of the study's population (drawn by its rule, saved as ``population.csv``) is
optimised by the GNA (:class:`~symtrain.studies.optimise.Composition`) over the study's
manoeuvres.  Each finished train is one row file ``rows/<train id>.json`` (atomic), keyed
by the SHA-256 of its consist, the objective, the rear-locomotive rule, the manoeuvres, the
GNA settings and the code identity: a rerun skips exactly the current rows, so an
interrupted optimisation resumes and a changed setting never mixes with old rows.  At the
end: ``stats.json`` (mean and spread of the reductions of max LTF and LCF, paired t-test
and Wilcoxon signed-rank p-values, iterations to converge) and the figures: mass
distribution along the train before/after, locomotive positions after, max LTF/LCF
before/after.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from symtrain.studies.gna import GnaSettings
from symtrain.studies.optimise import Composition, _train_of, arranged
from symtrain.studies.study import (StudySpec, _worker_init, claim, code_identity, dask_map, folder_population,
                                    population_digest, train_dict, write_json)


def _key(raw: dict, objective: str, fix_rear: bool, manoeuvres, gna: GnaSettings) -> str:
    text = json.dumps({"raw": raw, "objective": objective, "fix_rear": fix_rear, "manoeuvres": list(manoeuvres),
                       "gna": gna.record()}, sort_keys=True, default=str)
    return hashlib.sha256((text + code_identity()).encode()).hexdigest()[:32]


def _raw(spec: StudySpec, row) -> dict:
    """The input of one train of the population: the study's first variant (coupler, brake)
    and simulation settings; the optimiser replaces its manoeuvre by the study's."""
    variant = {"coupler": "uic_screw", **spec.variants.get(next(iter(spec.variants)), {})}
    return train_dict(row, spec.manoeuvres[0], variant, spec.simulation)


def optimise_train(raw: dict, train_id: int, key: str, objective: str, fix_rear: bool, manoeuvres,
                   duration, gna: GnaSettings, workers: int | None) -> dict:
    """One train of the population optimised: its row (a plain dict).  Module-level and
    free of the result folder, so a Dask worker can run it (``workers=1``: the candidates
    are evaluated in the worker's own process)."""
    t0 = time.perf_counter()
    prob = Composition(raw, f"<train {train_id}>", objective=objective, fix_rear=fix_rear,
                       manoeuvres=tuple(manoeuvres), duration=duration)
    res = prob.solve(gna, workers=workers).search
    (ltf0, lcf0), (ltf1, lcf1) = res.baseline_forces, res.best_forces
    before, after = prob.train, prob.arrange(res.best)
    return {"train_id": train_id, "key": key, "n_vehicles": len(before.vehicles),
            "ltf_before_kN": ltf0 / 1e3, "ltf_after_kN": ltf1 / 1e3,
            "lcf_before_kN": lcf0 / 1e3, "lcf_after_kN": lcf1 / 1e3,
            "fitness_before": res.baseline_fitness, "fitness_after": res.best_fitness,
            "iterations": res.iterations, "evaluations": res.evaluations, "population_size": res.size,
            "history": res.history,
            "wall_s": time.perf_counter() - t0,
            "vehicles_before": [v.type.name for v in before.vehicles],
            "payload_before_t": [v.payload / 1e3 for v in before.vehicles],
            "payload_after_t": [v.payload / 1e3 for v in after.vehicles],
            "locos_before": [i for i, v in enumerate(before.vehicles) if v.is_loco],
            "locos_after": [i for i, v in enumerate(after.vehicles) if v.is_loco],
            "order": [int(i) for i in res.best]}


def optimise_population(spec: StudySpec, out, objective: str = "J1", fix_rear: bool = False,
                        trains: int | None = None, gna: GnaSettings | None = None, workers: int | None = None,
                        on_train=None, scheduler: str | None = None, client=None) -> dict:
    """Optimise the first ``trains`` trains of ``spec``'s population into folder ``out`` by
    the GNA settings ``gna`` (default: the study file's ``optimise`` section); returns the
    statistics (also written to ``stats.json``).

    Locally, ``workers`` processes optimise as many trains at a time, each GNA in its
    process (its candidates in the batched kernel's lanes: one GNA per core keeps the lanes
    fuller than one GNA spread over the cores); a single train uses the ``workers`` for its
    candidates.  With a Dask ``scheduler`` address (or a ``client``) every
    train is one task on the cluster (its candidates evaluated inside that worker), so a
    cluster of W workers optimises W trains at a time; the rows are written here as the
    tasks finish (a lost worker's train is retried), so an interrupted run resumes.
    """
    gna = gna or spec.optimise
    out = Path(out)
    claim(out)
    rows_dir = out / "rows"
    population = folder_population(spec, out, out / "optimise.json")
    write_json(out, "optimise.json", {"study": spec.name, "population": population_digest(spec),
                                      "objective": objective, "fix_rear": fix_rear,
                                      "manoeuvres": list(spec.manoeuvres), "gna": gna.record()})
    done, todo = {}, []
    for row in population[:trains]:
        raw = _raw(spec, row)
        key = _key(raw, objective, fix_rear, spec.manoeuvres, gna)
        f = rows_dir / f"{row.train_id:05d}.json"
        if f.exists():
            try:
                old = json.loads(f.read_text())
                if old.get("key") == key:
                    done[row.train_id] = old
                    continue
            except ValueError:
                pass
        todo.append((raw, row.train_id, key, objective, fix_rear, tuple(spec.manoeuvres),
                     spec.simulation.get("duration"), gna))

    def take(rec):
        write_json(rows_dir, f"{rec['train_id']:05d}.json", rec)
        done[rec["train_id"]] = rec
        if on_train is not None:
            on_train(rec)

    n_workers = workers or os.cpu_count() or 1
    if todo and (client is not None or scheduler is not None):
        dask_map(_optimise_task, todo, take, spec.source, scheduler, client)
    elif len(todo) > 1 and n_workers > 1:
        pool = ProcessPoolExecutor(max_workers=min(n_workers, len(todo)), initializer=_worker_init)
        try:
            for fut in as_completed([pool.submit(optimise_train, *task, 1) for task in todo]):
                take(fut.result())
        except BaseException:             # Ctrl-C or a failure: the workers stop at once
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.kill()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    else:
        for task in todo:
            take(optimise_train(*task, workers))
    rows = [done[row.train_id] for row in population[:trains] if row.train_id in done]
    stats = statistics(rows)
    stats.update(objective=objective, fix_rear=fix_rear, manoeuvres=list(spec.manoeuvres), gna=gna.record(),
                 rows=[[r["train_id"], r["key"]] for r in rows])      # which row files these are
    write_json(out, "stats.json", stats)
    if rows:
        plot_population(rows, out, objective)
        plot_histories(_raw(spec, population[0]), rows[0], out, spec.manoeuvres, fix_rear,
                       spec.simulation.get("duration"))
    return stats


def _optimise_task(task) -> dict:
    """One train of the population on a Dask worker: its candidates in the worker's process."""
    return optimise_train(*task, 1)


def plot_histories(raw: dict, row: dict, out: Path, manoeuvres, fix_rear: bool, duration=None) -> None:
    """Time histories of one train before and after (paper Fig. 14): the largest tension
    and compression over all couplers at each record, per manoeuvre."""
    from symtrain.simulation.plots import _pyplot
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(manoeuvres), figsize=(7 * len(manoeuvres), 4.2), squeeze=False)
    body = len(row["payload_before_t"]) - (2 if fix_rear else 1)
    for ax, m in zip(axes[0], manoeuvres):
        train, _, sim = _train_of(raw, "<history>", m, duration)
        for label, order in (("before", list(range(body))), ("after", row.get("order"))):
            if order is None:
                continue
            r = sim.run(train=arranged(train, order, fix_rear))
            ax.plot(r.t, r["F"].max(axis=1) / 1e3, label=f"max tension, {label}")
            ax.plot(r.t, r["F"].min(axis=1) / 1e3, ls="--", label=f"max compression (negative), {label}")
        ax.set_title(f"train {row['train_id']}: {m}")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("coupler force [kN] (+ tension)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "time_histories.png", dpi=110)
    plt.close(fig)


ROWS_FILE = "rows.jsonl"     # every row of a sample in one file (docs/results: the stored samples)


def load_rows(folder) -> list[dict]:
    """The rows of an optimisation folder, in train order: its ``rows/`` files, or the
    :data:`ROWS_FILE` a stored sample keeps (:func:`export_rows`).

    A folder's ``rows/`` may also hold rows its last run did not use (another code
    version's, computed again since or not yet; trains beyond a smaller ``trains``): only
    the rows its ``stats.json`` names (train and key) are its rows, so an export never
    mixes in stale ones."""
    folder = Path(folder)
    if (folder / "rows").is_dir():
        rows = [json.loads(p.read_text()) for p in (folder / "rows").glob("*.json")]
        try:
            named = json.loads((folder / "stats.json").read_text()).get("rows")
        except (OSError, ValueError):
            named = None
        if named is not None:
            keep = {(int(i), k) for i, k in named}
            rows = [r for r in rows if (r.get("train_id"), r.get("key")) in keep]
    else:
        rows = [json.loads(line) for line in (folder / ROWS_FILE).read_text().splitlines() if line.strip()]
    return sorted(rows, key=lambda r: r["train_id"])


def export_rows(folder, dest) -> Path:
    """Write the rows of ``folder`` as one :data:`ROWS_FILE` in ``dest`` (a stored sample:
    ``statistics(load_rows(dest))`` is its ``stats.json``)."""
    dest = Path(dest)
    text = "".join(json.dumps(r, sort_keys=True) + "\n" for r in load_rows(folder))
    (dest / ROWS_FILE).write_text(text)
    return dest / ROWS_FILE


def statistics(rows: list[dict]) -> dict:
    """Reductions of max LTF and LCF [%] (mean, std, min, max), paired t-test and Wilcoxon
    signed-rank p-values of before vs after, iterations to converge (mean, std)."""
    from scipy import stats as st
    out = {"trains": len(rows)}
    for key in ("ltf", "lcf"):
        b = np.array([r[f"{key}_before_kN"] for r in rows])
        a = np.array([r[f"{key}_after_kN"] for r in rows])
        ok = b > 1.0
        d = 100 * (a[ok] - b[ok]) / b[ok]
        entry = {"n": int(ok.sum())}
        if d.size:
            entry.update(mean_pct=float(d.mean()), std_pct=float(d.std(ddof=1)) if d.size > 1 else 0.0,
                         min_pct=float(d.min()), max_pct=float(d.max()))
        if d.size >= 2 and np.any(a[ok] != b[ok]):
            entry["t_test_p"] = float(st.ttest_rel(b[ok], a[ok]).pvalue)
            entry["wilcoxon_p"] = float(st.wilcoxon(b[ok], a[ok]).pvalue)
        out[key] = entry
    it = np.array([r["iterations"] for r in rows], dtype=float)
    out["iterations"] = {"mean": float(it.mean()) if it.size else None,
                         "std": float(it.std(ddof=1)) if it.size > 1 else 0.0}
    out["wall_s_per_train"] = float(np.mean([r["wall_s"] for r in rows])) if rows else None
    out["evaluations_per_train"] = float(np.mean([r["evaluations"] for r in rows])) if rows else None
    return out


def plot_population(rows: list[dict], out: Path, objective: str) -> None:
    """Mass distribution along the train before/after (mean payload per tenth of the train),
    locomotive positions after (fraction of the train), max LTF and LCF before/after."""
    from symtrain.simulation.plots import _pyplot
    plt = _pyplot()
    bins = np.linspace(0, 1, 11)

    def profile(key):
        acc = [[] for _ in range(10)]
        for r in rows:
            p = np.array(r[key])
            x = np.linspace(0, 1, len(p), endpoint=False) + 0.5 / len(p)
            for k in range(10):
                m = (x >= bins[k]) & (x < bins[k + 1])
                if m.any():
                    acc[k].append(p[m].mean())
        return np.array([np.mean(a) if a else np.nan for a in acc])
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    c = 0.5 * (bins[1:] + bins[:-1])
    ax[0].plot(c, profile("payload_before_t"), "o-", label="before")
    ax[0].plot(c, profile("payload_after_t"), "s-", label="after")
    ax[0].set_xlabel("position along the train (0 head, 1 tail)")
    ax[0].set_ylabel("mean payload per vehicle [t]")
    ax[0].legend()
    pos = [i / (r["n_vehicles"] - 1) for r in rows for i in r["locos_after"][1:]]
    ax[1].hist(pos, bins=20, range=(0, 1))
    ax[1].set_xlabel("locomotive position after (fraction of the train; lead not shown)")
    ax[1].set_ylabel("locomotives")
    for key, mk in (("ltf", "o"), ("lcf", "s")):
        ax[2].scatter([r[f"{key}_before_kN"] for r in rows], [r[f"{key}_after_kN"] for r in rows],
                      marker=mk, label=key.upper())
    lim = max(max(r["ltf_before_kN"], r["lcf_before_kN"]) for r in rows) * 1.05
    ax[2].plot([0, lim], [0, lim], "k--", lw=0.8)
    ax[2].set_xlabel("max force before [kN]")
    ax[2].set_ylabel(f"max force after ({objective}) [kN]")
    ax[2].legend()
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "population_optimisation.png", dpi=110)
    plt.close(fig)
