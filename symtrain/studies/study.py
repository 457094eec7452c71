"""Population studies: every train x manoeuvre x model variant, in parallel, resumable.

``symtrain study study.yaml [--scheduler ADDRESS] [--workers N]``

* The population is drawn once (:mod:`symtrain.studies.population`) and saved as
  ``population.csv``; each run rebuilds its train from its row.
* Runs go to a local process pool, or to a Dask distributed cluster when a scheduler
  address is given.  A worker keeps its kernels in memory and all workers share the
  on-disk kernel cache, so each structure is compiled once.
* The client writes each finished run as its own file ``rows/<run id>.json`` the moment it
  arrives (atomic rename), so an interrupted study loses no finished run.  A row carries
  the key of its run (:func:`run_key`: the run's complete input and the code identity);
  re-running the study skips exactly the rows with the current key and re-runs the others,
  so a changed ``simulation`` or variant is never mixed with old rows.  A run that fails is
  recorded with its error (``status: error``) and the study goes on; ``--retry-failed``
  runs those again.  A run whose worker process dies is run again on a new pool (up to
  ``MAX_ATTEMPTS``); workers die with the client; Ctrl-C stops them at once.
* ``results.csv`` (one row per run) is rebuilt from the row files at the end, then the
  model comparison (:func:`compare`) and its figures.
"""
from __future__ import annotations

import copy
import csv
import hashlib
import json
import os
import signal
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np

from symtrain.core.errors import InputError
from symtrain.core.files import MARKER, NotOurs
from symtrain.core.process import die_with_parent
from symtrain.core.limits import (MAX_COMMAND_DELAY, MAX_GNA_ITERATIONS, MAX_GNA_POPULATION, MAX_STUDY_RUNS,
                                  MAX_VEHICLES)
from symtrain.input.catalogue import Catalogue
from symtrain.input.config import Node, parse
from symtrain.input.generate import PayloadDraw, PayloadRule, room_problem
from symtrain.input.reader import read_yaml
from symtrain.studies.gna import PRESETS, GnaSettings, Neighbourhood, Preset
from symtrain.studies.population import Rule, generate_population, load_population, save_population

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
    optimise: GnaSettings = GnaSettings()   # the composition optimiser's settings (``optimise:``)


def load_spec(path) -> StudySpec:
    file = Path(path)
    return parse_spec(read_yaml(file, "study file"), file)


POPULATION_KEYS = ("size", "seed", "locomotive", "wagons", "max_mass", "max_length", "payload_min",
                   "payload_max", "payload_choice", "head_locomotives", "rear_locomotives", "middle",
                   "radio_delay")


def parse_spec(raw, file="<study>") -> StudySpec:
    """Validate a study file completely, before any run: the population rule, and every
    variant and the simulation settings by reading the input of a probe run with them."""
    top = Node(file, "", raw, ("name", "population", "manoeuvres", "variants", "simulation", "compare", "brake",
                               "optimise"))
    name = top.string("name") if top.has("name") else Path(str(file)).stem
    pop = Node(file, "population", top.section("population"), POPULATION_KEYS)
    size = pop.integer("size", 50, minimum=1, maximum=MAX_STUDY_RUNS)
    seed = pop.integer("seed", 0, minimum=0, maximum=2 ** 63 - 1)
    cat = Catalogue()
    wagons = pop.get("wagons", {"Sgmmns": 1.0})
    if isinstance(wagons, str):
        wagons = {wagons: 1.0}
    w = Node(file, "population.wagons", wagons, tuple(k for k, v in cat.vehicles.items() if v.kind == "wagon"))
    shares = tuple((k, w.qty(k, "ratio", minimum=0.0, strict_min=True)) for k in wagons)
    if not shares:
        raise InputError(file, "population.wagons", "expected at least one wagon type")
    loco = pop.string("locomotive", "E402B")
    if loco not in cat.vehicles or cat.vehicles[loco].kind != "locomotive":
        known = ", ".join(k for k, v in cat.vehicles.items() if v.kind == "locomotive")
        raise InputError(file, "population.locomotive", f"expected a locomotive type ({known}), got {loco!r}")
    pmin = pop.qty("payload_min", "ratio", 0.0, minimum=0.0, maximum=1.0)
    pmax = pop.qty("payload_max", "ratio", 1.0, minimum=pmin, maximum=1.0, what=" (payload_min)")
    payload = PayloadRule(PayloadDraw.UNIFORM, low=pmin, high=pmax)
    if pop.has("payload_choice"):
        choices = pop.qtys("payload_choice", "ratio", minimum=0.0, maximum=1.0)
        if not choices:
            raise InputError(file, "population.payload_choice", "expected at least one payload")
        payload = PayloadRule(PayloadDraw.CHOICE, choices=tuple(choices))
    rule = Rule(locomotive=loco, wagons=shares,
                max_mass=pop.qty("max_mass", "mass", "3200 t", minimum=0.0, strict_min=True),
                max_length=pop.qty("max_length", "length", "1500 m", minimum=0.0, strict_min=True),
                payload=payload,
                head_locomotives=pop.integer("head_locomotives", 2, minimum=1, maximum=MAX_VEHICLES),
                rear_locomotives=pop.integer("rear_locomotives", 1, minimum=0, maximum=MAX_VEHICLES),
                middle=pop.qtys("middle", "ratio", minimum=0.0, maximum=1.0),
                radio_delay=pop.qty("radio_delay", "time", "1 s", minimum=0.0, maximum=MAX_COMMAND_DELAY))
    problem = room_problem(rule.max_length, min(cat.vehicles[k].params["length"] for k, _ in shares))
    if problem:
        raise InputError(file, "population.max_length", problem)
    mans = top.listof("manoeuvres", ["start", "emergency_brake"])
    for k, man in enumerate(mans):
        if not isinstance(man, str) or man not in MANOEUVRES:
            raise InputError(file, f"manoeuvres[{k}]", f"expected one of {', '.join(MANOEUVRES)}, got {man!r}")
    if not mans or len(set(mans)) != len(mans):
        raise InputError(file, "manoeuvres", "expected one or more different manoeuvres")
    variants = top.mapping("variants") or {"detailed": {"coupler": "uic_screw"}}
    brake = top.mapping("brake")      # the brake route of every variant that names none
    inherited = set()
    for vname, v in list(variants.items()):
        Node(file, f"variants.{vname}", v, ("coupler", "brake"))
        if brake and "brake" not in v:
            variants[vname] = {**v, "brake": dict(brake)}
            inherited.add(vname)
    simulation = top.mapping("simulation")
    compare = tuple(top.listof("compare"))
    if compare and (len(compare) != 2 or len(set(map(str, compare))) != 2
                    or any(not isinstance(c, str) or c not in variants for c in compare)):
        raise InputError(file, "compare", f"expected two different variant names of {', '.join(variants)}")
    runs = size * len(mans) * len(variants)
    if runs > MAX_STUDY_RUNS:
        raise InputError(file, "population.size", f"{runs} runs; a study has at most {MAX_STUDY_RUNS}")
    spec = StudySpec(name, rule, size, seed, tuple(mans), dict(variants), dict(simulation), compare, str(file),
                     optimise_settings(file, top.section("optimise")))
    _probe(spec, file, inherited)
    return spec


OPTIMISE_KEYS = ("preset", "population", "iterations", "tolerance", "patience", "neighbourhood", "move",
                 "seed_baseline", "seed")


def optimise_settings(file, raw) -> GnaSettings:
    """The study file's ``optimise:`` section: a preset (``symtrain``, the default, or
    ``paper``) and any of its settings changed (:class:`~symtrain.studies.gna.GnaSettings`)."""
    node = Node(file, "optimise", raw, OPTIMISE_KEYS)
    preset = Preset(node.choice("preset", [p.value for p in Preset], Preset.SYMTRAIN.value))
    base = PRESETS[preset]
    over = {}
    if node.has("population"):
        if node.get("population") == "paper":
            over["size"] = None
        else:
            over["size"] = node.integer("population", 20, minimum=2, maximum=MAX_GNA_POPULATION)
    if node.has("iterations"):
        over["iterations"] = node.integer("iterations", 100, minimum=1, maximum=MAX_GNA_ITERATIONS)
    if node.has("tolerance"):
        over["tol"] = node.qty("tolerance", "ratio", minimum=0.0, maximum=1.0)
    if node.has("patience"):
        over["patience"] = node.integer("patience", 1, minimum=1, maximum=MAX_GNA_ITERATIONS)
    if node.has("neighbourhood"):
        over["neighbourhood"] = Neighbourhood(node.choice("neighbourhood", [n.value for n in Neighbourhood], None))
    if node.has("move"):
        over["move"] = node.integer("move", 5, minimum=1, maximum=MAX_VEHICLES)
    if node.has("seed_baseline"):
        over["seed_baseline"] = node.boolean("seed_baseline", True)
    if node.has("seed"):
        over["seed"] = node.integer("seed", 0, minimum=0, maximum=2 ** 63 - 1)
    return replace(base, **over)


def _probe(spec: StudySpec, file, inherited=frozenset()) -> None:
    """Read the input of one run per variant and manoeuvre with a two-vehicle train: every
    setting the runs will use is checked now, with the study file's field names."""
    wagon = spec.rule.wagons[0][0]
    consist = [{"type": spec.rule.locomotive, "role": "lead"}, {"type": wagon}]
    where = {"train.coupler": "coupler", "brake": "brake"}
    for vname, variant in spec.variants.items():
        for man in spec.manoeuvres:
            try:
                parse(run_dict(consist, man, variant, spec.simulation), file)
            except InputError as err:
                path = err.path
                if path.startswith("simulation"):
                    mapped = path
                else:
                    head = next((k for k in where if path == k or path.startswith(k + ".")), None)
                    mapped = f"variants.{vname}.{where[head]}{path[len(head):]}" if head else f"variants.{vname}"
                    if head == "brake" and vname in inherited:     # the study's own brake section
                        mapped = path
                raise InputError(file, mapped, err.message) from None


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


class Task(NamedTuple):
    """One run of a study (what a worker receives; a tuple, so it pickles to any pool)."""
    run_id: str
    row: object              # the population's train (PopulationRow)
    manoeuvre: str
    variant: str             # its name
    settings: dict           # the variant's settings
    simulation: dict         # the study's simulation settings
    key: str                 # the run's input + code identity (run_key)


def run_one(task: Task) -> dict:
    """Simulate one run; never raises (a failure is a row with its error)."""
    from symtrain.codegen.cache import builds
    from symtrain.simulation.simulator import Simulator
    rid, row, manoeuvre, vname, variant, simulation, key = task
    out = {"run_id": rid, "key": key, "train_id": row.train_id, "manoeuvre": manoeuvre, "variant": vname,
           "n_vehicles": row.n_vehicles}
    t0 = time.perf_counter()
    builds_before = builds()
    try:
        train, cat = parse(train_dict(row, manoeuvre, variant, simulation), f"<{rid}>")
        out.update(_row(task, Simulator(train, cat, laws=STUDY_LAWS).run()))
    except Exception as err:  # recorded, the study goes on
        out.update(status="error", error=f"{type(err).__name__}: {err}"[:2000],
                   traceback=traceback.format_exc()[-4000:])
    out["run_time_s"] = time.perf_counter() - t0
    out["compiled"] = builds() - builds_before
    out["worker_pid"] = os.getpid()
    return out


def write_json(folder: Path, name: str, data: dict) -> None:
    """``folder/name`` as JSON, atomically (a reader never sees half a file)."""
    from symtrain.core.files import atomic_file
    with atomic_file(folder / name) as fh:
        json.dump(data, fh, indent=1)


def _write_row(folder: Path, row: dict) -> None:
    write_json(folder, f"{row['run_id']}.json", row)


@lru_cache(maxsize=1)
def code_identity() -> str:
    """Digest of the code that computes a row: symtrain's sources and data, and CasADi."""
    import casadi
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256(casadi.__version__.encode())
    for f in sorted(root.rglob("*")):
        if f.suffix in (".py", ".c", ".h", ".yaml") and "__pycache__" not in f.parts:
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def run_key(run_input: dict) -> str:
    """What determines a row: the complete input of its run and the code identity."""
    text = json.dumps(run_input, sort_keys=True, default=str)
    return hashlib.sha256((text + code_identity()).encode()).hexdigest()[:32]


def population_digest(spec: StudySpec) -> str:
    """The population's identity (its rule, size and seed), which a study folder keeps: a
    folder resumes only the population it drew."""
    rule = {**asdict(spec.rule), "payload": spec.rule.payload.record()}
    return hashlib.sha256(json.dumps({"rule": rule, "size": spec.size, "seed": spec.seed},
                                     sort_keys=True, default=str).encode()).hexdigest()[:32]


def _current(folder: Path, keys: dict, retry_failed: bool = False) -> set:
    """Run ids whose row was computed from exactly the current input and code."""
    done = set()
    for rid, key in keys.items():
        p = folder / f"{rid}.json"
        try:
            row = json.loads(p.read_text())
        except (OSError, ValueError):
            continue
        if row.get("key") == key and not (retry_failed and row.get("status") != "ok"):
            done.add(rid)
    return done


@dataclass
class StudyReport:
    """What one call of :func:`run_study` did: ``runs`` in the study, ``ran_now`` in this
    call, ``skipped`` found finished (same input, same code), ``stale`` rows found from an
    older input or code (re-run), ``failed`` rows of the study with an error (all of them,
    not only this call's), ``retried`` runs whose worker died and that ran again,
    ``compilations`` of kernels by the workers, ``wall`` seconds."""

    folder: Path
    runs: int
    ran_now: int
    skipped: int
    failed: int
    compilations: int
    wall: float
    stale: int = 0
    retried: int = 0


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C: the workers are stopped; every finished row is on disk."""

    def __init__(self, finished: int, total: int, folder: Path):
        self.finished, self.total, self.folder = finished, total, folder
        super().__init__(f"interrupted: {finished} of {total} runs are finished and kept in {folder}; "
                         "run the same command again to resume")


MAX_ATTEMPTS = 3    # a run whose worker process dies this often is recorded as failed


def claim(out: Path) -> None:
    """A study (or population optimisation) folder is symtrain's: new, or written by
    symtrain before (its marker); its ``rows`` folder exists afterwards."""
    if out.exists() and (not out.is_dir() or (any(out.iterdir()) and not (out / MARKER).is_file())):
        raise NotOurs(f"{out} exists and was not written by symtrain; not writing into it "
                      "(choose another --out folder)")
    (out / "rows").mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("a symtrain study folder\n")


def folder_population(spec: StudySpec, out: Path, meta_file: Path) -> list:
    """The population of ``spec`` in folder ``out``: drawn once into ``population.csv``; a
    folder whose population (recorded in ``meta_file``) differs is refused."""
    pop_file = out / "population.csv"
    if not pop_file.exists():
        population = generate_population(spec.rule, spec.size, spec.seed, Catalogue())
        save_population(population, pop_file)
        return population
    try:
        old = json.loads(meta_file.read_text()).get("population")
    except (OSError, ValueError):
        old = None
    if old != population_digest(spec):
        raise InputError(spec.source, "population",
                         f"differs from the population already drawn in {pop_file} (size, seed or rule "
                         "changed); its trains cannot be mixed with new ones: choose another --out folder")
    return load_population(pop_file)


GROUP_MAX = 16      # runs per batch of one structure (a few lane fills; workers share the rest)
# A study's runs of one structure that do not fill a batch are few, so their kernel's build
# is most of their cost: CasADi's scalar step (two C units, ~1.5 s of CPU) rather than the
# one-train lane kernel (four units, ~5 s: bench_study_compare.py, study_small cold 0.48 of
# 2ebe051 with it, 0.32 without; warm 0.15 and 0.19).  The same forces to the bit either way.
STUDY_LAWS = False
JOB_MAX = 2 * GROUP_MAX   # runs per job of a worker: both manoeuvres' batches of a structure; a
                          # job's rows are written when it ends, so Ctrl-C loses at most this many


def _row(task: Task, res) -> dict:
    """A study row from the result of its run."""
    rid, row, manoeuvre, vname, _, _, key = task
    s = res.summary()
    return {"run_id": rid, "key": key, "train_id": row.train_id, "manoeuvre": manoeuvre, "variant": vname,
            "n_vehicles": row.n_vehicles, "status": "ok", "max_tension_kN": s["max_tension"]["force_kN"],
            "tension_coupler": s["max_tension"]["coupler"], "tension_time_s": s["max_tension"]["time_s"],
            "max_compression_kN": s["max_compression"]["force_kN"],
            "compression_coupler": s["max_compression"]["coupler"],
            "compression_time_s": s["max_compression"]["time_s"],
            "stopping_distance_m": s.get("stopping_distance_m"), "final_speed_kmh": s["final_speed_kmh"],
            "error": ""}


def run_group(tasks) -> list[dict]:
    """The rows of ``tasks`` (runs of one structure, a job of :func:`jobs_of`), batch by
    batch of :func:`groups_of`: each manoeuvre's runs together.  Never raises."""
    return [row for batch in groups_of(list(tasks)) for row in _run_batch(batch)]


def _run_batch(tasks) -> list[dict]:
    """Simulate runs of one structure and manoeuvre together (the batched kernel's lanes:
    :meth:`~symtrain.simulation.simulator.Simulator.run_many`); the rows are those of
    :func:`run_one` (the same forces, bit for bit), each ``run_time_s`` the batch's time
    shared by simulated steps.  If any run of the batch fails, or the trains turn out to be
    of different structures, each run is done alone by :func:`run_one`, so every failure is
    its own row.  Never raises."""
    tasks = list(tasks)
    if len(tasks) == 1:
        return [run_one(tasks[0])]
    from symtrain.codegen.cache import builds
    from symtrain.simulation.simulator import Simulator
    t0 = time.perf_counter()
    builds_before = builds()
    try:
        parsed = [parse(train_dict(t.row, t.manoeuvre, t.settings, t.simulation), f"<{t.run_id}>") for t in tasks]
        trains = [tr for tr, _ in parsed]
        if len({tr.structure() for tr in trains}) != 1:
            raise ValueError("different structures")
        results = Simulator(*parsed[0], eager=False, laws=STUDY_LAWS).run_many(trains)   # (batched: no scalar kernel)
        rows = [_row(t, r) for t, r in zip(tasks, results)]
    except Exception:           # each run alone: its own error row, or its result
        return [run_one(t) for t in tasks]
    wall = time.perf_counter() - t0
    steps = [max(r.steps, 1) for r in results]
    for row, n in zip(rows, steps):
        row["run_time_s"] = wall * n / sum(steps)
        row["compiled"] = 0
        row["worker_pid"] = os.getpid()
    rows[0]["compiled"] = builds() - builds_before
    return rows


def _runs_of(todo: list, key, size: int) -> list[tuple]:
    """``todo`` cut into tuples of neighbours with one ``key(task)``, at most ``size`` each."""
    out, cur, last = [], [], None
    for t in todo:
        k = key(t)
        if cur and (k != last or len(cur) >= size):
            out.append(tuple(cur))
            cur = []
        cur.append(t)
        last = k
    if cur:
        out.append(tuple(cur))
    return out


def groups_of(todo: list, size: int = GROUP_MAX) -> list[tuple]:
    """``todo`` (sorted so that runs of one structure are neighbours) in groups of runs that
    share the vehicle count, manoeuvre and variant (hence, but for the study's own
    settings, the structure: :func:`run_group` checks it), at most ``size`` each."""
    return _runs_of(todo, lambda t: (t.row.n_vehicles, t.manoeuvre, t.variant), size)


def jobs_of(todo: list, size: int) -> list[tuple]:
    """``todo`` (sorted so that runs of one structure are neighbours) in jobs for the
    workers: the runs of one vehicle count and variant, every manoeuvre (they share the
    structure's kernels), at most ``size`` each.  One job per structure means that workers
    starting together build different kernels: with one job per manoeuvre, two workers
    took the two manoeuvres of one structure, and one waited while the other compiled."""
    return _runs_of(todo, lambda t: (t.row.n_vehicles, t.variant), size)


def _dispatch_order(jobs: list) -> list:
    """``jobs`` in the order they go to the workers: the longest first (the last jobs are
    short); among equal ones the pieces of one structure apart and a variant's vehicle
    counts in turn, so that workers starting together rarely need the same kernels (or one
    vehicle count's off-line brake) at once."""
    pieces: dict = {}
    ranked = []
    for job in jobs:
        t = job[0]
        piece = pieces[t.row.n_vehicles, t.variant] = pieces.get((t.row.n_vehicles, t.variant), -1) + 1
        ranked.append(((-len(job), piece, t.variant, t.row.n_vehicles), job))
    return [job for _, job in sorted(ranked, key=lambda r: r[0])]


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # the parent stops the study, not a worker
    die_with_parent()


def _died(task: Task, attempts: int) -> dict:
    return {"run_id": task.run_id, "key": task.key, "train_id": task.row.train_id, "manoeuvre": task.manoeuvre,
            "variant": task.variant, "n_vehicles": task.row.n_vehicles, "status": "error", "run_time_s": 0.0,
            "error": f"the worker process died while running it ({attempts} attempts)"}


def _run_local(todo, workers, take) -> int:
    """Run ``todo`` (jobs of tasks, :func:`jobs_of`) on a process pool, ``take(row)``
    for each row of a finished job; a job whose worker died is run again (up to
    ``MAX_ATTEMPTS``), on a new pool.  Returns how many runs were retried."""
    attempts: dict = {}
    retried = 0
    pending = list(todo)
    while pending:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), initializer=_worker_init)
        try:
            futures = {pool.submit(run_group, g): g for g in pending}
            pending = []
            for fut in as_completed(futures):
                group = futures[fut]
                if isinstance(fut.exception(), BrokenProcessPool):
                    key = group[0].run_id
                    attempts[key] = attempts.get(key, 0) + 1
                    if attempts[key] >= MAX_ATTEMPTS:
                        for task in group:
                            take(_died(task, attempts[key]))
                    else:
                        pending.append(group)
                        retried += len(group)
                    continue
                for row in fut.result():
                    take(row)
        except BaseException:
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.kill()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    return retried


def dask_map(fn, items, take, source: str, scheduler: str | None, client=None) -> None:
    """``fn`` over ``items`` on a Dask cluster (``client``, or one connected to ``scheduler``
    for the call), ``take(result)`` as each finishes; a task whose worker is lost is retried
    (``MAX_ATTEMPTS``); an error or Ctrl-C cancels the rest."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError(source, "--scheduler", "needs the Dask extra: pip install 'symtrain[dask]'") from None
    own = None
    if client is None:
        try:
            client = own = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as err:
            raise InputError(source, "--scheduler", f"cannot reach the Dask scheduler at {scheduler!r}: {err}") from None
    try:
        futures = client.map(fn, items, pure=False, retries=MAX_ATTEMPTS - 1)
        try:
            for fut in as_completed(futures):
                take(fut.result())
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own is not None:
            own.close()


def run_study(spec: StudySpec, out, *, scheduler: str | None = None, workers: int | None = None,
              progress: bool = True, max_runs: int | None = None, client=None,
              on_row=None, retry_failed: bool = False) -> StudyReport:
    """Run (or resume) a study into folder ``out``.

    ``scheduler``: a Dask scheduler address (``tcp://host:8786``); ``client``: an existing
    ``distributed.Client``; neither: a local process pool of ``workers`` processes.
    A row is reused only if it was computed from the same run input and the same code
    (:func:`run_key`); rows of a changed simulation or variant are re-run; a changed
    population is refused (its trains are drawn once, into ``population.csv``).
    ``retry_failed`` runs the failed rows again.  ``max_runs`` stops after that many new
    runs (used to test interruption); ``on_row`` is called with each finished row after it
    is on disk.  Ctrl-C stops the workers at once and raises :class:`StudyInterrupted`.
    """
    out = Path(out)
    claim(out)
    rows_dir = out / "rows"
    population = folder_population(spec, out, out / "study.json")
    tasks = []
    for r in population:
        for m in spec.manoeuvres:
            for v in spec.variants:
                tasks.append(Task(run_id(r.train_id, m, v), r, m, v, spec.variants[v], spec.simulation,
                                  run_key(train_dict(r, m, spec.variants[v], spec.simulation))))
    keys = {t.run_id: t.key for t in tasks}
    write_json(out, "study.json", {"name": spec.name, "source": spec.source, "size": spec.size, "seed": spec.seed,
                                   "population": population_digest(spec), "manoeuvres": spec.manoeuvres,
                                   "variants": spec.variants, "simulation": spec.simulation,
                                   "code": code_identity(), "runs": keys})
    done = _current(rows_dir, keys, retry_failed)
    present = {p.stem for p in rows_dir.glob("*.json")}
    todo = [t for t in tasks if t.run_id not in done]
    already = len(tasks) - len(todo)
    stale = sum(t.run_id in present for t in todo)
    # similar structures next to each other: a worker then reuses its in-memory kernel
    todo.sort(key=lambda t: (t.row.n_vehicles, t.settings.get("coupler", ""), t.variant, t.manoeuvre, t.run_id))
    if max_runs is not None:
        todo = todo[:max_runs]
    t0 = time.perf_counter()
    bar = None
    if progress and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=len(tasks), initial=already, desc=spec.name, unit="run")
    compilations = 0
    finished = [already]
    retried = 0

    def take(row):
        nonlocal compilations
        _write_row(rows_dir, row)
        finished[0] += 1
        compilations += row.get("compiled", 0)
        if bar is not None:
            bar.update(1)
        if on_row is not None:
            on_row(row)

    try:
        # a job per structure, split where it exceeds a worker's share (so every worker has
        # work) or JOB_MAX
        share = -(-len(todo) // max(1, workers or os.cpu_count() or 1))
        groups = _dispatch_order(jobs_of(todo, max(1, min(JOB_MAX, share))))
        if client is not None or scheduler is not None:
            dask_map(run_group, groups, lambda rows: [take(r) for r in rows], spec.source, scheduler, client)
        elif todo:
            retried = _run_local(groups, workers or os.cpu_count() or 1, take)
    except KeyboardInterrupt:
        raise StudyInterrupted(finished[0], len(tasks), out) from None
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    current = _current(rows_dir, keys)
    rows = read_rows(out)
    failed = sum(r["status"] != "ok" for r in rows)
    if len(current) == len(tasks):
        write_table(out)
        if spec.compare and any(r["status"] == "ok" for r in rows):
            comparison = compare(out, *spec.compare)
            write_json(out, "comparison.json", comparison)
            plot_comparison(out, *spec.compare)
    return StudyReport(out, len(tasks), len(todo), already, failed, compilations, wall, stale, retried)


def read_rows(out) -> list[dict]:
    """The study's current rows: those of its runs computed from the current input and
    code (rows of an older study file or code are left out, never mixed in)."""
    out = Path(out)
    try:
        keys = json.loads((out / "study.json").read_text()).get("runs")
    except (OSError, ValueError):
        keys = None
    rows = []
    for p in sorted((out / "rows").glob("*.json")):
        try:
            row = json.loads(p.read_text())
        except ValueError:
            continue
        if keys is None or keys.get(row.get("run_id")) == row.get("key"):
            rows.append(row)
    return rows


def write_table(out) -> Path:
    """``results.csv``: one row per run, sorted by run id (atomic)."""
    out = Path(out)
    rows = read_rows(out)
    from symtrain.core.files import atomic_file
    with atomic_file(out / "results.csv", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=ROW_FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in ROW_FIELDS})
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
    (the paper's braking LTFs are near zero).  Reported: mean (signed), mean absolute, RMS,
    standard deviation (sample; the paper's Fig. 8 shows mean and standard deviation), n,
    and the range of the reference's forces [kN] (all trains).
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
                            "rms": float(np.sqrt(np.mean(d ** 2))) if d.size else None,
                            "std": float(d.std(ddof=1)) if d.size > 1 else None,
                            "reference_kN": [float(fb.min()), float(fb.max())] if fb.size else None}
        res[m] = stats
    return {"variant": a, "reference": b, "manoeuvres": res}


def plot_comparison(out, a: str, b: str) -> None:
    """Fig. 7 (scatter of max LTF/LCF, a against b) and Fig. 8 (box plots of the differences)."""
    from symtrain.core.files import atomic_file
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
    with atomic_file(out / "fig7_scatter.png", "wb") as fh:
        fig.savefig(fh, dpi=110, format="png")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(2.2 * len(labels) + 2, 4.5))
    ax.boxplot(diffs)
    ax.set_xticks(range(1, len(labels) + 1), labels)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_ylabel(f"({a} - {b}) / {b} [%]")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_file(out / "fig8_box.png", "wb") as fh:
        fig.savefig(fh, dpi=110, format="png")
    plt.close(fig)
