"""Population studies: every train x manoeuvre x model variant, in parallel, resumable.

``symtrain study study.yaml [--scheduler ADDRESS] [--workers N]``

* The population is drawn once (:mod:`symtrain.studies.population`) and saved as
  ``population.csv``; each run rebuilds its train from its row.
* Runs go to a local process pool, or to a Dask distributed cluster when a scheduler
  address is given.  A worker keeps its kernels in memory and all workers share the
  on-disk kernel cache, so each structure is compiled once.
* The client writes each finished run as its own file ``rows/<run id>.json`` the moment it
  arrives (atomic rename), so a killed worker or an interrupted study loses no finished
  run; re-running the study skips the runs that have a row.  A run that fails is recorded
  with its error (``status: error``) and the study goes on.
* ``results.csv`` (one row per run) is rebuilt from the row files at the end, then the
  model comparison (:func:`compare`) and its figures.
"""
from __future__ import annotations

import copy
import csv
import json
import os
import tempfile
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from symtrain.input.catalogue import Catalogue
from symtrain.core.errors import InputError
from symtrain.studies.population import Rule, generate_population, load_population, save_population
from symtrain.input.units import UnitError, parse_quantity

MANOEUVRES = {
    "start": {"kind": "start", "acceleration": "0.1 m/s2"},
    "emergency_brake": {"kind": "emergency_brake", "initial_speed": "30 km/h"},
    "service_brake": {"kind": "service_brake", "initial_speed": "30 km/h"},
}
DURATIONS = {"start": "60 s", "emergency_brake": "90 s", "service_brake": "120 s"}
ROW_FIELDS = ("run_id", "train_id", "manoeuvre", "variant", "status", "n_vehicles",
              "max_tension_kN", "tension_coupler", "tension_time_s",
              "max_compression_kN", "compression_coupler", "compression_time_s",
              "stopping_distance_m", "final_speed_kmh", "run_time_s", "error")


@dataclass(frozen=True)
class StudySpec:
    name: str
    rule: Rule
    size: int
    seed: int
    manoeuvres: tuple
    variants: dict                       # name -> overrides {coupler, brake}
    simulation: dict = field(default_factory=dict)
    compare: tuple = ()
    source: str = "<study>"


def load_spec(path) -> StudySpec:
    file = Path(path)
    try:
        raw = yaml.safe_load(file.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as err:
        raise InputError(file, "", f"cannot read the study file: {err}") from None
    return parse_spec(raw, file)


def parse_spec(raw, file="<study>") -> StudySpec:
    if not isinstance(raw, dict):
        raise InputError(file, "", "expected a mapping")
    allowed = {"name", "population", "manoeuvres", "variants", "simulation", "compare"}
    for k in raw:
        if k not in allowed:
            raise InputError(file, k, f"unknown key; expected one of {', '.join(sorted(allowed))}")
    pop = raw.get("population") or {}
    pallowed = {"size", "seed", "locomotive", "wagons", "max_mass", "max_length", "payload_min",
                "payload_max", "payload_choice", "head_locomotives", "rear_locomotives", "middle", "radio_delay"}
    for k in pop:
        if k not in pallowed:
            raise InputError(file, f"population.{k}", f"unknown key; expected one of {', '.join(sorted(pallowed))}")

    def q(key, dim, default):
        try:
            return parse_quantity(pop.get(key, default), dim)
        except UnitError as err:
            raise InputError(file, f"population.{key}", str(err)) from None
    size, seed = pop.get("size", 50), pop.get("seed", 0)
    for key, val in (("size", size), ("seed", seed)):
        if not isinstance(val, int) or val < (1 if key == "size" else 0):
            raise InputError(file, f"population.{key}", f"expected a {'positive' if key == 'size' else 'non-negative'} integer, got {val!r}")
    wagons = pop.get("wagons", {"Sgmmns": 1.0})
    if isinstance(wagons, str):
        wagons = {wagons: 1.0}
    payload = ("uniform", q("payload_min", "ratio", 0.0), q("payload_max", "ratio", 1.0))
    if "payload_choice" in pop:
        payload = ("choice", tuple(parse_quantity(v, "ratio") for v in pop["payload_choice"]))
    rule = Rule(locomotive=pop.get("locomotive", "E402B"), wagons=tuple(wagons.items()),
                max_mass=q("max_mass", "mass", "3200 t"), max_length=q("max_length", "length", "1500 m"),
                payload=payload, head_locomotives=int(pop.get("head_locomotives", 2)),
                rear_locomotives=int(pop.get("rear_locomotives", 1)),
                middle=tuple(float(x) for x in pop.get("middle", ())),
                radio_delay=q("radio_delay", "time", "1 s"))
    cat = Catalogue()
    for key, name in [("locomotive", rule.locomotive)] + [("wagons", n) for n, _ in rule.wagons]:
        if name not in cat.vehicles:
            raise InputError(file, f"population.{key}", f"unknown vehicle type {name!r}")
    mans = tuple(raw.get("manoeuvres", ["start", "emergency_brake"]))
    for k, m in enumerate(mans):
        if m not in MANOEUVRES:
            raise InputError(file, f"manoeuvres[{k}]", f"expected one of {', '.join(MANOEUVRES)}, got {m!r}")
    variants = raw.get("variants") or {"detailed": {"coupler": "uic_screw"}}
    for name, v in variants.items():
        for k in v:
            if k not in ("coupler", "brake"):
                raise InputError(file, f"variants.{name}.{k}", "expected coupler or brake")
        if v.get("coupler", "uic_screw") not in cat.couplers:
            raise InputError(file, f"variants.{name}.coupler", f"unknown coupler {v.get('coupler')!r}")
    compare = tuple(raw.get("compare", ()))
    if compare and (len(compare) != 2 or any(c not in variants for c in compare)):
        raise InputError(file, "compare", "expected two variant names")
    return StudySpec(str(raw.get("name", Path(str(file)).stem)), rule, size, seed, mans, dict(variants),
                     dict(raw.get("simulation") or {}), compare, str(file))


def run_id(train_id: int, manoeuvre: str, variant: str) -> str:
    return f"{train_id:05d}-{manoeuvre}-{variant}"


def run_dict(consist: list, manoeuvre: str, variant: dict, simulation: dict, name: str = "run",
             output_step: str = "0.5 s") -> dict:
    """The YAML input of one standard run (what a user could write to repeat it alone)."""
    sim = {"step": "5 ms", "duration": DURATIONS[manoeuvre], "output_step": output_step}
    sim.update(simulation)
    if manoeuvre != "start":
        sim["stop_when_stopped"] = True
    d = {"name": name, "train": {"consist": consist, "coupler": variant.get("coupler", "uic_screw")},
         "manoeuvre": copy.deepcopy(MANOEUVRES[manoeuvre]), "simulation": sim}
    if "brake" in variant:
        d["brake"] = copy.deepcopy(variant["brake"])
    return d


def train_dict(row, manoeuvre: str, variant: dict, simulation: dict) -> dict:
    """The YAML input of one study run."""
    return run_dict(row.consist(), manoeuvre, variant, simulation, name=f"train{row.train_id:05d}")


def run_one(task) -> dict:
    """Simulate one run; never raises (a failure is a row with its error)."""
    from symtrain.codegen.cache import builds
    from symtrain.input.config import parse
    from symtrain.simulation.simulator import Simulator
    rid, row, manoeuvre, vname, variant, simulation = task
    out = {"run_id": rid, "train_id": row.train_id, "manoeuvre": manoeuvre, "variant": vname,
           "n_vehicles": row.n_vehicles}
    t0 = time.perf_counter()
    builds_before = builds()
    try:
        train, cat = parse(train_dict(row, manoeuvre, variant, simulation), f"<{rid}>")
        res = Simulator(train, cat).run()
        s = res.summary()
        out.update(status="ok", max_tension_kN=s["max_tension"]["force_kN"],
                   tension_coupler=s["max_tension"]["coupler"], tension_time_s=s["max_tension"]["time_s"],
                   max_compression_kN=s["max_compression"]["force_kN"],
                   compression_coupler=s["max_compression"]["coupler"],
                   compression_time_s=s["max_compression"]["time_s"],
                   stopping_distance_m=s.get("stopping_distance_m"), final_speed_kmh=s["final_speed_kmh"],
                   error="")
    except Exception as err:  # recorded, the study goes on
        out.update(status="error", error=f"{type(err).__name__}: {err}"[:2000],
                   traceback=traceback.format_exc()[-4000:])
    out["run_time_s"] = time.perf_counter() - t0
    out["compiled"] = builds() - builds_before
    out["worker_pid"] = os.getpid()
    return out


def _write_row(folder: Path, row: dict) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".row-", dir=folder)
    with os.fdopen(fd, "w") as fh:
        json.dump(row, fh)
    os.replace(tmp, folder / f"{row['run_id']}.json")


def _done(folder: Path) -> set:
    return {p.stem for p in folder.glob("*.json")}


@dataclass
class StudyReport:
    """What one call of :func:`run_study` did: ``runs`` in the study, ``ran_now`` in this
    call, ``skipped`` found finished, ``failed`` rows with an error, ``compilations`` of
    kernels by the workers, ``wall`` seconds."""

    folder: Path
    runs: int
    ran_now: int
    skipped: int
    failed: int
    compilations: int
    wall: float


def run_study(spec: StudySpec, out, *, scheduler: str | None = None, workers: int | None = None,
              progress: bool = True, max_runs: int | None = None, client=None,
              on_row=None) -> StudyReport:
    """Run (or resume) a study into folder ``out``.

    ``scheduler``: a Dask scheduler address (``tcp://host:8786``); ``client``: an existing
    ``distributed.Client``; neither: a local process pool of ``workers`` processes.
    ``max_runs`` stops after that many new runs (used to test interruption); ``on_row`` is
    called with each finished row after it is on disk.
    """
    out = Path(out)
    rows_dir = out / "rows"
    rows_dir.mkdir(parents=True, exist_ok=True)
    pop_file = out / "population.csv"
    if pop_file.exists():
        population = load_population(pop_file)
    else:
        population = generate_population(spec.rule, spec.size, spec.seed, Catalogue())
        save_population(population, pop_file)
    (out / "study.json").write_text(json.dumps({"name": spec.name, "source": spec.source,
                                                "size": spec.size, "seed": spec.seed,
                                                "manoeuvres": spec.manoeuvres,
                                                "variants": spec.variants}, indent=1))
    tasks = [(run_id(r.train_id, m, v), r, m, v, spec.variants[v], spec.simulation)
             for r in population for m in spec.manoeuvres for v in spec.variants]
    done = _done(rows_dir)
    todo = [t for t in tasks if t[0] not in done]
    already = len(tasks) - len(todo)
    # similar structures next to each other: a worker then reuses its in-memory kernel
    todo.sort(key=lambda t: (t[1].n_vehicles, t[4].get("coupler", ""), t[2], t[0]))
    if max_runs is not None:
        todo = todo[:max_runs]
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(tasks), initial=already, desc=spec.name, unit="run")
    failed = compilations = 0

    def take(row):
        nonlocal failed, compilations
        _write_row(rows_dir, row)
        failed += row["status"] != "ok"
        compilations += row.get("compiled", 0)
        if bar is not None:
            bar.update(1)
        if on_row is not None:
            on_row(row)

    own_client = None
    try:
        if client is not None or scheduler is not None:
            from distributed import Client, as_completed as d_completed
            if client is None:
                client = own_client = Client(scheduler)
            futures = client.map(run_one, todo, pure=False)
            for fut in d_completed(futures):
                take(fut.result())
        else:
            n = workers or os.cpu_count() or 1
            with ProcessPoolExecutor(max_workers=n) as pool:
                for fut in as_completed([pool.submit(run_one, t) for t in todo]):
                    take(fut.result())
    finally:
        if bar is not None:
            bar.close()
        if own_client is not None:
            own_client.close()
    wall = time.perf_counter() - t0
    complete = len(_done(rows_dir)) == len(tasks)
    if complete:
        write_table(out)
        if spec.compare:
            comparison = compare(out, *spec.compare)
            (out / "comparison.json").write_text(json.dumps(comparison, indent=1))
            plot_comparison(out, *spec.compare)
    return StudyReport(out, len(tasks), len(todo), already, failed, compilations, wall)


def read_rows(out) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((Path(out) / "rows").glob("*.json"))]


def write_table(out) -> Path:
    """``results.csv``: one row per run, sorted by run id (atomic)."""
    out = Path(out)
    rows = read_rows(out)
    fd, tmp = tempfile.mkstemp(prefix=".results-", dir=out)
    with os.fdopen(fd, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=ROW_FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in ROW_FIELDS})
    os.replace(tmp, out / "results.csv")
    return out / "results.csv"


def _paired(rows, manoeuvre: str, a: str, b: str, key: str):
    """Arrays of ``key`` for variant ``a`` and reference ``b`` over the trains run by both."""
    by = {(r["train_id"], r["variant"]): r for r in rows if r["manoeuvre"] == manoeuvre}
    ids = sorted({t for t, v in by if v == a} & {t for t, v in by if v == b})
    return np.array([by[(t, a)][key] for t in ids]), np.array([by[(t, b)][key] for t in ids])


def compare(out, a: str, b: str) -> dict:
    """Paper's statistics of variant ``a`` against reference ``b``, per manoeuvre.

    Non-dimensional difference per train: ``(F_a - F_b) / F_b`` of the train's max tension
    (LTF) and max compression (LCF); trains whose reference force is below 5 kN are left out
    (braking LTFs are near zero).  Reported: mean (signed), mean absolute, RMS, n.
    """
    rows = [r for r in read_rows(out) if r["status"] == "ok"]
    res = {}
    for m in sorted({r["manoeuvre"] for r in rows}):
        stats = {}
        for key, label in (("max_tension_kN", "LTF"), ("max_compression_kN", "LCF")):
            fa, fb = _paired(rows, m, a, b, key)
            ok = fb > 5.0
            d = (fa[ok] - fb[ok]) / fb[ok]
            stats[label] = {"n": int(ok.sum()), "mean": float(d.mean()) if d.size else None,
                            "mean_abs": float(np.abs(d).mean()) if d.size else None,
                            "rms": float(np.sqrt(np.mean(d ** 2))) if d.size else None}
        res[m] = stats
    return {"variant": a, "reference": b, "manoeuvres": res}


def plot_comparison(out, a: str, b: str) -> None:
    """Fig. 7 (scatter of max LTF/LCF, a against b) and Fig. 8 (box plots of the differences)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = Path(out)
    rows = [r for r in read_rows(out) if r["status"] == "ok"]
    mans = sorted({r["manoeuvre"] for r in rows})
    fig, axes = plt.subplots(1, len(mans), figsize=(5 * len(mans), 4.5), squeeze=False)
    diffs, labels = [], []
    for ax, m in zip(axes[0], mans):
        for key, lab, mk in (("max_tension_kN", "LTF", "o"), ("max_compression_kN", "LCF", "s")):
            fa, fb = _paired(rows, m, a, b, key)
            ax.scatter(fb, fa, s=12, marker=mk, facecolors="none", edgecolors="C0" if lab == "LTF" else "C3", label=lab)
            ok = fb > 5.0
            diffs.append(100 * (fa[ok] - fb[ok]) / fb[ok])
            labels.append(f"{m}\n{lab}")
        lim = ax.get_xlim()[1]
        ax.plot([0, lim], [0, lim], "k--", lw=0.8)
        ax.set_xlabel(f"max force, {b} [kN]")
        ax.set_ylabel(f"max force, {a} [kN]")
        ax.set_title(m)
        ax.legend()
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig7_scatter.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(2.2 * len(labels) + 2, 4.5))
    ax.boxplot(diffs)
    ax.set_xticks(range(1, len(labels) + 1), labels)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_ylabel(f"({a} - {b}) / {b} [%]")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig8_box.png", dpi=110)
    plt.close(fig)
