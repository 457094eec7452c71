"""Command line: ``symtrain run [train.yaml] [--json] [--out DIR]``."""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import enum

from symtrain.core import limits
from symtrain.core.errors import ComponentError, InputError, SimulationError
from symtrain.core.files import NotOurs, plain
from symtrain.core.options import Backend


class Refused(Exception):
    """A command's refusal of its arguments (the message names the flag): exit 2, one line."""


class Exit(enum.IntEnum):
    """The command line's exit codes (README)."""
    DONE = 0
    INPUT = 2          # bad input: one line naming the file (or flag) and what was expected
    STOPPED = 3        # a run stopped (time and place)
    SYSTEM = 4         # the machine refused: a full disk, a read-only or forbidden output, a failed build
    INTERRUPTED = 130  # Ctrl-C (what was finished is kept)


def _print_summary(s: dict, out: Path | None) -> None:
    def peak(p):
        if p["coupler"] is None:
            return "   (no coupler: a single vehicle)"
        return f"{p['force_kN']:8.1f} kN  at coupler {p['coupler']:3d} ({p['between']}), t = {p['time_s']:.2f} s"
    lines = [
        f"train {s['train']}: {s['vehicles']} vehicle{'s' if s['vehicles'] != 1 else ''}, {s['simulated_s']:.1f} s simulated "
        f"in {s['steps']} steps of {s['step_s'] * 1e3:g} ms",
        f"  max tension     {peak(s['max_tension'])}",
        f"  max compression {peak(s['max_compression'])}",
        f"  final speed     {s['final_speed_kmh']:8.2f} km/h (head), distance {s['distance_m']:.1f} m",
        f"  run time        {s['run_time_s']:8.3f} s, real-time factor {s['real_time_factor']:.0f}x "
        f"({'compiled C' if s['compiled'] else 'CasADi VM'}; setup {s['setup_s']:.2f} s)",
    ]
    if s["over_breaking_load"]:
        lines.append(f"  WARNING: breaking load exceeded at {', '.join(s['over_breaking_load'])}")
    if out is not None:
        lines.append(f"  results in {out}")
    print(_printable("\n".join(lines)))


def _emit(args, text: str, data: dict) -> None:
    """A command's report: its text, or with ``--json`` the same facts as JSON."""
    if getattr(args, "json", False):
        print(json.dumps(plain(data, finite_only=True), indent=1, default=str))
    else:
        print(_printable(text))


LONG_RUN_STEPS = 200_000   # a run this long (a few seconds or more) shows a progress bar on a terminal


def cmd_run(args) -> int:
    from symtrain.input.config import DEFAULT_TRAIN, load
    from symtrain.simulation.simulator import Simulator

    path = Path(args.train) if args.train else DEFAULT_TRAIN
    train, cat = load(path)
    t0 = time.perf_counter()
    sim = Simulator(train, cat, backend=Backend(args.backend) if args.backend else None)
    setup = time.perf_counter() - t0
    steps = int(round(train.simulation.duration / train.simulation.step))
    bar = None
    if sys.stderr.isatty() and not args.json and steps >= LONG_RUN_STEPS:
        from tqdm import tqdm
        bar = tqdm(total=steps, desc=train.name, unit="step", unit_scale=True, leave=False)
    try:
        res = sim.run(progress=(lambda done: bar.update(done - bar.n)) if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    res.meta["setup_s"] = setup
    out = None
    if not args.no_save:
        # the train's name is a label, never a path: reduced to a safe folder name
        from symtrain.simulation.export import slug
        out = Path(args.out) if args.out else Path("symtrain-out") / slug(train.name)
        res.save(out, plots=not args.no_plots)
    s = res.summary()
    if args.json:
        s["results"] = str(out) if out else None
        print(json.dumps(plain(s, finite_only=True), indent=1))
    else:
        _print_summary(s, out)
    return Exit.DONE


def cmd_study(args) -> int:
    from symtrain.simulation.export import slug
    from symtrain.studies.study import StudyInterrupted, load_spec, run_study
    spec = load_spec(args.study)
    out = Path(args.out) if args.out else Path("symtrain-studies") / slug(spec.name)
    try:
        rep = run_study(spec, out, scheduler=args.scheduler, workers=args.workers,
                        progress=not args.no_progress, retry_failed=args.retry_failed)
    except StudyInterrupted as err:
        print(_printable(err), file=sys.stderr)
        return Exit.INTERRUPTED
    extra = "".join([f", {rep.stale} re-run (input or code changed)" if rep.stale else "",
                     f", {rep.retried} retried after a worker died" if rep.retried else ""])
    _emit(args, f"study {spec.name}: {rep.runs} runs ({rep.ran_now} now, {rep.skipped} already done{extra}), "
                f"{rep.failed} failed{' (--retry-failed runs them again)' if rep.failed else ''}, "
                f"{rep.compilations} kernel compilations, {rep.wall:.1f} s; results in {out}",
          {"study": spec.name, "runs": rep.runs, "ran_now": rep.ran_now, "skipped": rep.skipped,
           "stale": rep.stale, "retried": rep.retried, "failed": rep.failed,
           "compilations": rep.compilations, "wall_s": rep.wall, "results": str(out)})
    return Exit.DONE


def _optimise_population(args) -> int:
    from symtrain.simulation.export import slug
    from symtrain.studies.gna import GnaSettings
    from symtrain.studies.population_optimise import optimise_population
    from symtrain.studies.study import load_spec
    spec = load_spec(args.study)
    name = f"{slug(spec.name)}-optimise-{args.objective}{'-rear' if args.fix_rear else ''}"
    out = Path(args.out) if args.out else Path("symtrain-studies") / name
    n = min(args.trains or spec.size, spec.size)
    done = [0]

    def on_train(r):
        done[0] += 1
        if not args.json:
            print(f"  train {r['train_id']:5d}: LTF {r['ltf_before_kN']:.0f} -> {r['ltf_after_kN']:.0f} kN, "
                  f"LCF {r['lcf_before_kN']:.0f} -> {r['lcf_after_kN']:.0f} kN, {r['iterations']} iterations, "
                  f"{r['wall_s']:.0f} s  ({done[0]}/{n})", flush=True)
    method = _gna_method(args, spec.optimise)
    st = optimise_population(spec, out, objective=args.objective, fix_rear=args.fix_rear, trains=n, gna=method,
                             workers=args.workers, on_train=on_train, scheduler=args.scheduler)
    lt, lc, it = st["ltf"], st["lcf"], st["iterations"]

    def fmt(e):
        import math
        m, sd = e.get("mean_pct", math.nan), e.get("std_pct", math.nan)
        if not (math.isfinite(m) and math.isfinite(sd)):
            return "no relative change (a baseline of 0 kN)"
        p1, p2 = e.get("t_test_p", math.nan), e.get("wilcoxon_p", math.nan)
        tests = (f"t-test p {p1:.2g}, Wilcoxon p {p2:.2g}" if math.isfinite(p1) and math.isfinite(p2)
                 else "too few trains or no spread for the tests")
        return f"{m:+.1f} % +- {sd:.1f} ({tests})"
    _emit(args, f"{spec.name}, {args.objective}{', rear locomotive fixed' if args.fix_rear else ''}, "
                f"GNA preset {method.preset.value}{'' if method == GnaSettings.of(method.preset) else ' (changed)'}, "
                f"{st['trains']} trains: max LTF {fmt(lt)}; max LCF {fmt(lc)}; iterations {it['mean']:.1f} +- "
                f"{it['std']:.1f}; {st['wall_s_per_train']:.0f} s per train; results in {out}", {**st, "results": str(out)})
    return Exit.DONE


def cmd_optimise(args) -> int:
    if args.study:
        if args.results:
            raise InputError("<command line>", "--results", "is one train's result folder; a study's is --out")
        return _optimise_population(args)
    if args.scheduler:
        raise InputError("<command line>", "--scheduler", "distributes a population: use it with --study")
    from symtrain.input.config import DEFAULT_TRAIN
    from symtrain.input.reader import read_yaml
    from symtrain.studies.optimise import Composition
    from symtrain.core.files import check_replaceable_file, write_replaced_file
    path = Path(args.train) if args.train else DEFAULT_TRAIN
    raw = read_yaml(path)
    if args.out:
        check_replaceable_file(args.out)        # before the optimisation: a user's file is never replaced
    if args.results:
        from symtrain.core.files import check_replaceable
        check_replaceable(args.results)         # and a folder symtrain did not write is refused before it
    try:
        prob = Composition(raw, str(path), objective=args.objective, fix_rear=args.fix_rear,
                           manoeuvres=tuple(args.manoeuvres) if args.manoeuvres else None)
    except ValueError as err:
        raise Refused(err) from None
    bar = None
    if sys.stderr.isatty() and not args.json:
        from tqdm import tqdm
        bar = tqdm(desc=f"optimise {args.objective}", unit="candidate")

    def progress(done, best, evals):
        if bar is not None:
            bar.n = evals
            bar.set_postfix(best=f"{best:.4g}")
            bar.refresh()
    try:
        method = _gna_method(args)
        res = prob.solve(method, workers=args.workers, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    text = res.report()
    if args.results:
        res.save(args.results)
        text += f"\nsummary, history, optimised train and figure in {args.results}"
    _emit(args, text, res.summary())
    if args.out:
        write_replaced_file(args.out, res.train_file())
        if not args.json:
            print(_printable(f"optimised train written to {args.out}"))
    return Exit.DONE


def cmd_export(args) -> int:
    from symtrain.input.config import DEFAULT_TRAIN, load
    from symtrain.simulation import export as ex
    train, cat = load(Path(args.train) if args.train else DEFAULT_TRAIN)
    if args.target == "run":
        folder = ex.export(train, cat, args.out)
        _emit(args, f"standalone kernel of {train.name} in {folder} (make && ./run {train.simulation.duration:g})",
              {"train": train.name, "target": "run", "path": str(folder)})
    elif args.target == "lib":
        folder = ex.export_library(train, cat, args.out)
        _emit(args, f"stepping library of {train.name} in {folder} (make && ./replay; make check: sanitizers)",
              {"train": train.name, "target": "lib", "path": str(folder)})
    else:
        from symtrain.codegen.fmu import FmuError
        try:
            path = ex.export_fmu(train, cat, args.out)
        except FmuError as err:
            raise Refused(err) from None
        _emit(args, f"FMI 2.0 co-simulation FMU of {train.name}: {path}",
              {"train": train.name, "target": "fmu", "path": str(path)})
    return Exit.DONE


def _sensitivity_method(args):
    """The method and intervals of ``symtrain sensitivity``, checked before anything runs."""
    import math

    from symtrain.input.units import UnitError, parse_quantity
    from symtrain.ocp.sensitivity import Method
    try:
        scale = parse_quantity(args.scale, "mass")
    except UnitError as err:
        raise InputError("--scale", "", f"{err} (e.g. \"100 kg\")") from None
    if not (math.isfinite(scale) and scale > 0):
        raise InputError("--scale", "", f"need a payload interval > 0 kg, got {args.scale!r}")
    if not (math.isfinite(args.rel_scale) and 0 < args.rel_scale < 1):
        raise InputError("--rel-scale", "", f"need a share of the value in (0, 1), got {args.rel_scale!r}")
    if args.rho is not None and not (math.isfinite(args.rho) and 0 < args.rho <= limits.MAX_SHARPNESS):
        raise InputError("--rho", "", f"need a sharpness > 0, at most {limits.MAX_SHARPNESS:g}, got {args.rho!r}")
    if args.out:
        from symtrain.core.files import check_replaceable
        check_replaceable(args.out)
    return Method(args.method), scale


def _sensitivity_forward(args, train, cat, method, scale) -> int:
    """``sensitivity --wrt``: every run output and its derivatives with respect to the named
    parameters."""
    from symtrain.ocp.sensitivity import tangents
    try:
        tg = tangents(train, cat, args.wrt, method, scale=scale, rel_scale=args.rel_scale, rho=args.rho)
    except ValueError as err:
        raise InputError(train.source, "--wrt", str(err)) from None
    text = tg.report()
    if args.out:
        tg.save(args.out)
        text += f"\n  values and figure in {args.out}"
    _emit(args, text, tg.summary())
    return Exit.DONE


def cmd_sensitivity(args) -> int:
    from symtrain.input.config import DEFAULT_TRAIN, load
    from symtrain.ocp.sensitivity import Method, sensitivity
    method, scale = _sensitivity_method(args)
    train, cat = load(Path(args.train) if args.train else DEFAULT_TRAIN)
    cap = max((v.type.params["capacity"] for v in train.vehicles if not v.is_loco), default=0.0)
    if method is Method.SCALE and not args.wrt and cap > 0 and scale > cap:
        raise InputError("--scale", "", f"{args.scale}: wider than any wagon's payload range "
                                        f"(the largest capacity is {cap / 1e3:g} t)")
    if args.wrt:
        return _sensitivity_forward(args, train, cat, method, scale)
    bar = None
    if sys.stderr.isatty() and not args.json and method is Method.SCALE:
        from tqdm import tqdm
        bar = tqdm(desc=f"{train.name}: probes", unit="run", leave=False)

    def progress(done, total):
        bar.total = total
        bar.update(done - bar.n)
    try:
        s = sensitivity(train, cat, args.quantity, method, scale=scale, rho=args.rho,
                        progress=progress if bar is not None else None)
    except ValueError as err:
        raise InputError(train.source, "", str(err)) from None
    finally:
        if bar is not None:
            bar.close()
    text = s.report(args.top)
    if args.out:
        s.save(args.out)
        text += f"\n  plot and values in {args.out}"
    _emit(args, text, s.summary())
    return Exit.DONE


def _flag_quantity(flag: str, text, dimension: str, above: float | None = 0.0, strict: bool = True,
                   at_most: float | None = None) -> float:
    """``text`` read as a finite quantity of ``dimension``, ``> above`` (``>=`` unless
    ``strict``; ``above`` None: any) and at most ``at_most`` [SI] (said in the user's unit);
    a mistake names the flag."""
    import math

    from symtrain.input.units import UnitError, in_unit, parse_quantity
    try:
        x = parse_quantity(text, dimension)
    except UnitError as err:
        raise UnitError(f"{flag}: {err}") from None
    if not math.isfinite(x) or (above is not None and (x <= above if strict else x < above)):
        bound = "" if above is None else f" {'>' if strict else '>='} {above:g}"
        raise UnitError(f"{flag} {text!r}: expected a finite {dimension}{bound}")
    if at_most is not None and x > at_most:
        raise UnitError(f"{flag} {text!r}: at most {in_unit(at_most, text, dimension)}")
    return x


def _drive_route(args, train, cat) -> int:
    """``drive --arrival``: the least-energy run to a stop ``--distance`` on at the arrival
    time over the train file's track (symtrain.ocp.route), checked by exact playback."""
    from symtrain.input.units import UnitError, parse_quantity
    from symtrain.ocp.route import QuasiStaticCorrection, RouteProblem, quasi_static
    from symtrain.simulation.export import slug
    try:
        T = _flag_quantity("--arrival", args.arrival, "time")
        if args.distance is None:
            raise UnitError("--distance: the route's stop (e.g. '5 km') is needed with --arrival")
        L = _flag_quantity("--distance", args.distance, "length")
        lim_t = _flag_quantity("--tension-max", args.tension_max, "force", at_most=limits.MAX_FORCE_LIMIT)
        lim_c = _flag_quantity("--compression-max", args.compression_max, "force", at_most=limits.MAX_FORCE_LIMIT)
        for flag, value, ok, what in (("--time-weight", args.time_weight, 0 <= args.time_weight <= 1e3,
                                       "a number from 0 to 1000"),
                                      ("--recovery", args.recovery, 0 <= args.recovery <= 1, "a share from 0 to 1")):
            if not ok:
                raise UnitError(f"{flag} {value!r}: expected {what}")

        def points(flag, given):
            out = []
            for j, (x, a, b) in enumerate(given or (), 1):
                try:
                    out.append((parse_quantity(x, "length"), parse_quantity(a, "time"), parse_quantity(b, "time")))
                except UnitError as err:
                    raise UnitError(f"{flag} (the {j}. one): {err}") from None
            return tuple(out)
        windows, stops = points("--window", args.window), points("--stop-at", args.stop_at)
        prob = RouteProblem(train, cat, distance=L, arrival=T, tension_max=lim_t, compression_max=lim_c,
                            groups=args.groups, time_weight=args.time_weight, air_brake=args.air_brake,
                            recovery=args.recovery, windows=windows, stops=stops)
        method = QuasiStaticCorrection().for_problem(prob)      # its checks too, before the output folder
    except (UnitError, ValueError) as err:
        raise Refused(err) from None
    from symtrain.core.files import check_replaceable
    # checked before the solve: a folder symtrain did not write is refused at once
    out = check_replaceable(Path(args.out) if args.out else Path("symtrain-out") / f"{slug(train.name)}-route")

    def log(row):
        # the rounds' rows (the planner also logs IPOPT's timings, not shown)
        if not getattr(args, "json", False) and sys.stderr.isatty() and "round" in row:
            leg = f"leg {row['leg']}, " if "leg" in row else ""
            print(f"  {leg}round {row['round']}: {row['status']}, plan max tension {row['plan_tension_N'] / 1e3:.1f} kN, "
                  f"exact {row['exact_tension_N'] / 1e3:.1f} kN", file=sys.stderr)
    try:
        sol = quasi_static(prob, log=log, method=method)
    except ValueError as err:        # e.g. no timetable the PID guess can follow
        raise Refused(err) from None
    sol.save(out)
    _emit(args, sol.report() + f"\n  commands, trajectory, rounds and plot in {out}",
          {**sol.summary(), "results": str(out)})
    return Exit.DONE if sol.success else Exit.STOPPED


def cmd_drive(args) -> int:
    import numpy as np

    from symtrain.input.config import DEFAULT_TRAIN, load
    from symtrain.input.units import UnitError
    from symtrain.ocp import DrivingProblem, SingleShooting
    train, cat = load(Path(args.train) if args.train else DEFAULT_TRAIN)
    if args.arrival is not None:
        return _drive_route(args, train, cat)
    route_only = [flag for flag, on in (("--air-brake", args.air_brake), ("--time-weight", args.time_weight != 0.0),
                                        ("--recovery", args.recovery != 1.0), ("--window", bool(args.window)),
                                        ("--stop-at", bool(args.stop_at))) if on]
    if route_only:
        raise Refused(f"{', '.join(route_only)}: route mode only (give --arrival and --distance)")
    try:
        T = _flag_quantity("--horizon", args.horizon, "time")
        lim_t = _flag_quantity("--tension-max", args.tension_max, "force", at_most=limits.MAX_FORCE_LIMIT)
        lim_c = _flag_quantity("--compression-max", args.compression_max, "force", at_most=limits.MAX_FORCE_LIMIT)
        dist = _flag_quantity("--distance", args.distance, "length", strict=False) if args.distance is not None else None
    except UnitError as err:
        raise Refused(err) from None
    steps = max(1, int(np.ceil(T / (args.intervals * 0.015))))
    try:
        prob = DrivingProblem(train, cat, horizon=T, tension_max=lim_t, compression_max=lim_c, distance=dist,
                              stop=args.stop, groups=args.groups, w_energy=1.0 if args.objective == "energy" else 0.0,
                              w_speed=1.0 if args.objective == "speed" else 0.0)
        method = SingleShooting(intervals=args.intervals, steps=steps).for_problem(prob)
    except ValueError as err:
        raise Refused(err) from None
    from symtrain.core.files import check_replaceable
    from symtrain.simulation.export import slug
    # checked before the solve: a folder symtrain did not write is refused at once
    out = check_replaceable(Path(args.out) if args.out else Path("symtrain-out") / f"{slug(train.name)}-drive")
    try:
        sol = prob.solve(method)
    except ValueError as err:
        raise Refused(err) from None
    if not sol.moved:       # IPOPT may stop at the smooth model's stationary point at rest
        print("warning: the solver's command leaves the train where it was (a stationary point of the "
              "smooth model at rest, not a useful driving strategy); see docs/optimal-control.md",
              file=sys.stderr)
    sol.save(out)
    _emit(args, sol.report() + f"\n  commands, trajectory and plot in {out}", {**sol.summary(), "results": str(out)})
    return Exit.DONE if sol.success else Exit.STOPPED


def cmd_rig(args) -> int:
    """One coupling on the test rig: a prescribed deflection (cycle, sine, ramp) or an impact."""
    import numpy as np

    from symtrain.input.catalogue import Catalogue
    from symtrain.input.config import load
    from symtrain.input.units import UnitError, parse_quantity
    from symtrain.simulation import rig
    from symtrain.simulation.export import slug
    cat = load(Path(args.train))[1] if args.train else Catalogue.bundled()
    if args.coupler not in cat.couplers:
        raise Refused(f"--coupler: unknown coupler type {args.coupler!r}; known: {', '.join(sorted(cat.couplers))}")
    entry = cat.couplers[args.coupler]
    from symtrain.core.files import check_replaceable
    # checked before the run: a folder symtrain did not write is refused at once
    out = check_replaceable(Path(args.out) if args.out else
                            Path("symtrain-out") / f"rig-{slug(args.coupler)}{'-fit' if args.fit else ''}")
    if args.fit:
        return _rig_fit(args, entry, out)
    try:
        step = _flag_quantity("--step", args.step, "time") if args.step is not None else None
        if args.impact:
            m = _flag_quantity("--mass", args.mass, "mass")
            v = _flag_quantity("--speed", args.speed, "speed")
            m2 = _flag_quantity("--other-mass", args.other_mass, "mass") if args.other_mass is not None else None
            res = rig.impact(entry, m, v, m2, step=step or 1e-4, exact=not args.smooth,
                             duration=parse_quantity(args.duration, "time"))
        else:
            A = parse_quantity(args.amplitude, "length")
            start = parse_quantity(args.start, "length")
            if args.history == "cycle":
                rate = parse_quantity(args.rate, "speed")
                hist = rig.cycle(A, rate, args.cycles, start)
            elif args.history == "sine":
                hist = rig.sine(A, parse_quantity(args.frequency, "rate"), args.cycles, start)
            else:
                rate = parse_quantity(args.rate, "speed")
                hist = rig.ramp(start + A, rate, start)
            if step is None:       # 0.1 mm of deflection per step, at most 1 ms
                top = np.max(np.abs(np.diff(hist[1]) / np.diff(hist[0])))
                step = min(1e-3, 1e-4 / max(top, 1e-9))
            res = rig.drive(entry, hist, step=step, exact=not args.smooth)
            if not res.input_energy > 0:
                raise ValueError(f"--amplitude {args.amplitude} from --start {args.start}: the coupling carries no "
                                 "force over this history (inside its slack): nothing to measure")
    except (UnitError, ValueError) as err:
        raise Refused(err) from None
    res.save(out)
    _emit(args, res.report() + f"\n  history, summary and plot in {out}", dict(res.summary(), results=str(out)))
    return Exit.DONE


def _rig_fit(args, entry, out) -> int:
    """``rig --fit loop.csv``: the coupler type's parameters fitted to a measured loop."""
    from symtrain.simulation import rig
    names = [n.strip() for n in args.params.split(",")] if args.params else None
    try:
        t, d, F = rig.read_loop(args.fit)
        res = rig.fit(entry, t, d, F, names, source=args.fit)
    except OSError as err:
        raise Refused(f"{args.fit}: {err.strerror}")
    except ValueError as err:       # the file's own (they name it) or the fit's (e.g. scipy's)
        msg = str(err)
        raise Refused(f"{msg if msg.startswith(str(args.fit)) else f'--fit {args.fit}: {msg}'}")
    res.save(out)
    _emit(args, res.report() + f"\n  coupler_types entry and summary in {out}", dict(res.summary(), results=str(out)))
    return Exit.DONE


def cmd_check(args) -> int:
    from symtrain.input.config import load
    train, _ = load(args.train)
    st = train.structure()
    _emit(args, f"{args.train}: ok ({len(train.vehicles)} vehicles, {st.n_locos} locomotives, "
                f"{train.mass / 1e3:.0f} t, {train.length:.0f} m)",
          {"file": str(args.train), "ok": True, "vehicles": len(train.vehicles), "locomotives": st.n_locos,
           "mass_t": train.mass / 1e3, "length_m": train.length})
    return Exit.DONE


def _integer(text: str, minimum: int) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}") from None
    if n < minimum:
        raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {n}")
    return n


def _positive(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _integer(text, 1)


def _count(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _integer(text, 0)


def _gna_population(text: str):
    """argparse type: the GNA population size Z, 2 .. MAX_GNA_POPULATION, or ``paper`` (the
    paper's rule, reconstructed: one candidate per vehicle placed)."""
    from symtrain.core.limits import MAX_GNA_POPULATION
    if text == "paper":
        return text
    n = _integer(text, 2)
    if n > MAX_GNA_POPULATION:
        raise argparse.ArgumentTypeError(f"at most {MAX_GNA_POPULATION} candidates, got {n}")
    return n


def _gna_iterations(text: str) -> int:
    """argparse type: GNA iterations, 1 .. MAX_GNA_ITERATIONS."""
    from symtrain.core.limits import MAX_GNA_ITERATIONS
    n = _positive(text)
    if n > MAX_GNA_ITERATIONS:
        raise argparse.ArgumentTypeError(f"at most {MAX_GNA_ITERATIONS} iterations, got {n}")
    return n


def _gna_method(args, base=None):
    """The GNA settings of the command line: ``--preset`` (else ``base``, the study file's,
    else the symtrain preset) with ``--population``, ``--iterations``, ``--seed``."""
    from dataclasses import replace
    from symtrain.studies.gna import GnaSettings
    method = GnaSettings.of(args.preset) if args.preset else (base or GnaSettings())
    over = {k: v for k, v in (("iterations", args.iterations), ("seed", args.seed)) if v is not None}
    if args.population is not None:
        over["size"] = None if args.population == "paper" else args.population
    return replace(method, **over)


def _workers(text: str) -> int:
    """argparse type: a worker count, 1 .. MAX_WORKERS."""
    from symtrain.core.limits import MAX_WORKERS
    n = _positive(text)
    if n > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"at most {MAX_WORKERS} workers, got {n}")
    return n


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {_printable(message)}", file=sys.stderr if file is None else file)


def _printable(msg) -> str:
    """``msg`` with control characters escaped (a file name can carry a terminal's escape
    sequences); line breaks kept."""
    import unicodedata
    return "".join(c if c in "\n\t" or unicodedata.category(c) not in ("Cc", "Cs") else ascii(c)[1:-1]
                   for c in str(msg))


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in the house form: one line naming the flag (the usage is
    one ``--help`` away), exit 2 like every input error."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {_printable(message)} (see {self.prog} --help)\n")


def _add_run(sub) -> None:
    """The ``run`` command's arguments."""
    r = sub.add_parser("run", help="simulate a train file (default: the bundled reference train)")
    r.add_argument("train", nargs="?", help="YAML train file")
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    r.add_argument("--out", help="result folder (default symtrain-out/<train name>)")
    r.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    r.add_argument("--no-save", action="store_true", help="print the summary only")
    r.add_argument("--backend", choices=tuple(b.value for b in Backend), help="override the file's backend")
    r.set_defaults(fn=cmd_run)


def _add_study(sub) -> None:
    """The ``study`` command's arguments."""
    st = sub.add_parser("study", help="run (or resume) a population study")
    st.add_argument("study", help="YAML study file")
    st.add_argument("--out", help="study folder (default symtrain-studies/<name>)")
    st.add_argument("--scheduler", help="Dask scheduler address; default: a local process pool")
    st.add_argument("--workers", type=_workers, help="local pool size (default: all cores)")
    st.add_argument("--no-progress", action="store_true")
    st.add_argument("--retry-failed", action="store_true", help="run the failed rows again")
    st.set_defaults(fn=cmd_study)
    st.add_argument("--json", action="store_true", help="print the report as JSON")


def _add_optimise(sub) -> None:
    """The ``optimise`` command's arguments."""
    op = sub.add_parser("optimise", help="reorder wagons and place locomotives to reduce in-train forces (GNA)")
    op.add_argument("train", nargs="?", help="YAML train file (default: the reference train)")
    op.add_argument("--objective", choices=("J1", "J2"), default="J2",
                    help="J1: max tension; J2: tension and compression vs the baseline")
    op.add_argument("--manoeuvres", nargs="+", choices=("start", "emergency_brake", "service_brake"),
                    help="score these standard manoeuvres on the file's train (default: the file's own manoeuvre)")
    op.add_argument("--preset", choices=("symtrain", "paper"),
                    help="GNA settings: symtrain (default; Z = 20, baseline seeded, patience 5, locomotive moves) or "
                         "paper (the paper's stopping rule and neighbourhood, Z by its rule reconstructed); with "
                         "--study it replaces the study file's optimise section")
    op.add_argument("--population", type=_gna_population, help="GNA population size Z (or 'paper': one per vehicle placed)")
    op.add_argument("--iterations", type=_gna_iterations, help="at most this many GNA iterations (default 100)")
    op.add_argument("--fix-rear", action="store_true", help="keep the last locomotive at the tail")
    op.add_argument("--seed", type=_count, help="GNA seed (default 0)")
    op.add_argument("--workers", type=_workers)
    op.add_argument("--out", help="write the optimised train as a YAML file (with --study: the result folder)")
    op.add_argument("--results", help="result folder of one train's optimisation: summary, history, the optimised "
                                      "train file and the figure")
    op.add_argument("--study", help="optimise every train of this study file's population instead")
    op.add_argument("--trains", type=_positive, help="with --study: only the first N trains")
    op.add_argument("--scheduler", help="with --study: a Dask scheduler address (tcp://host:8786); every "
                                        "train is one task on the cluster")
    op.set_defaults(fn=cmd_optimise)
    op.add_argument("--json", action="store_true", help="print the report as JSON")


def _add_export(sub) -> None:
    """The ``export`` command's arguments."""
    ex = sub.add_parser("export", help="write a standalone C bundle of a train (real-time targets)")
    ex.add_argument("train", nargs="?", help="YAML train file (default: the reference train)")
    ex.add_argument("--out", default="generated", help="parent folder (default: generated/)")
    ex.add_argument("--target", choices=("run", "lib", "fmu"), default="run",
                    help="run: whole-manoeuvre C bundle; lib: stepping library (real-time/HiL) with an "
                         "example host; fmu: FMI 2.0 co-simulation FMU")
    ex.set_defaults(fn=cmd_export)
    ex.add_argument("--json", action="store_true", help="print the report as JSON")


def _add_sensitivity(sub) -> None:
    """The ``sensitivity`` command's arguments."""
    se = sub.add_parser("sensitivity", help="derivatives of the peak coupler force with respect to every payload "
                                             "(of the simulator's response over +- --scale); --wrt: of every run "
                                             "output with respect to a few parameters")
    se.add_argument("train", nargs="?", help="YAML train file (default: the reference train)")
    se.add_argument("--quantity", choices=("max_tension", "max_compression"), default="max_tension")
    se.add_argument("--method", choices=("scale", "local", "smooth"), default="scale",
                    help="scale (default): the simulator's response averaged over +- --scale (2 runs per "
                         "parameter); local: the exact map at the point (adjoint / forward mode; rugged); "
                         "smooth: the smooth model (optimisation)")
    se.add_argument("--scale", default="100 kg", help="payload interval half-width for --method scale")
    se.add_argument("--rel-scale", type=float, default=0.01,
                    help="the same for a runtime entry named in --wrt, as a share of its value")
    se.add_argument("--rho", type=float, default=None, help="smooth: log-sum-exp sharpness (on F / 100 kN; 200)")
    se.add_argument("--top", type=_positive, default=8)
    se.add_argument("--out", help="folder for the plot and the values (JSON)")
    se.add_argument("--wrt", nargs="+", metavar="NAME",
                    help="forward mode instead: every run output (peaks, final speed, distance) differentiated "
                         "with respect to these parameters (payload:<vehicle> or <block>.<entry>[<instance>])")
    se.set_defaults(fn=cmd_sensitivity)
    se.add_argument("--json", action="store_true", help="print the report as JSON")


def _add_drive(sub) -> None:
    """The ``drive`` command's arguments."""
    dr = sub.add_parser("drive", help="optimal commands under in-train force limits (smooth model, IPOPT)")
    dr.add_argument("train", nargs="?", help="YAML train file (default: the reference train)")
    dr.add_argument("--horizon", default="20 s")
    dr.add_argument("--intervals", type=_positive, default=5)
    dr.add_argument("--tension-max", default="150 kN")
    dr.add_argument("--compression-max", default="300 kN")
    dr.add_argument("--distance", help="the head must be this far on at the horizon (e.g. '500 m'); with "
                    "--arrival: the stop")
    dr.add_argument("--arrival", help="route mode: stop --distance on at this time (e.g. '600 s'), least "
                    "energy over the file's track, quasi-static plan checked by exact playback")
    dr.add_argument("--time-weight", type=float, default=0.0,
                    help="route mode: objective energy/100 MJ + this x (run time / --arrival); > 0 frees the "
                         "run time, --arrival is then the latest arrival (0, default: least energy, on time)")
    dr.add_argument("--air-brake", action="store_true",
                    help="route mode: the driver's brake valve is a decision too (service applications, "
                         "one level per knot interval), beside traction and the ED brake")
    dr.add_argument("--recovery", type=float, default=1.0,
                    help="route mode: share of the ED brake's energy at the rims counted as returned (0 .. 1, "
                         "default 1); the energy is traction minus this x ED braking")
    dr.add_argument("--window", nargs=3, action="append", metavar=("POSITION", "EARLIEST", "LATEST"),
                    help="route mode: a timetable point, the head passes POSITION (from its start) between "
                         "EARLIEST and LATEST (e.g. --window '2 km' '150 s' '200 s'); repeatable")
    dr.add_argument("--stop-at", nargs=3, action="append", metavar=("POSITION", "ARRIVAL", "DEPARTURE"),
                    help="route mode: an intermediate stop, the head stands at POSITION (from its start) from "
                         "ARRIVAL to DEPARTURE (e.g. --stop-at '2.5 km' '300 s' '360 s'); repeatable, in order")
    dr.add_argument("--stop", action="store_true", help="at rest at the horizon")
    dr.add_argument("--groups", choices=("single", "distributed"), default="single")
    dr.add_argument("--objective", choices=("speed", "energy"), default="speed")
    dr.add_argument("--out", help="result folder (default symtrain-out/<name>-drive; route mode <name>-route)")
    dr.set_defaults(fn=cmd_drive)
    dr.add_argument("--json", action="store_true", help="print the report as JSON")


def _add_check(sub) -> None:
    """The ``check`` command's arguments."""
    c = sub.add_parser("check", help="validate a train file without simulating")
    c.add_argument("train")
    c.set_defaults(fn=cmd_check)
    c.add_argument("--json", action="store_true", help="print the report as JSON")


def _add_rig(sub) -> None:
    """The ``rig`` command's arguments."""
    rg = sub.add_parser("rig", help="coupler test rig: prescribed deflection (cycle, sine, ramp) or impact")
    rg.add_argument("train", nargs="?", help="train file whose coupler types to use (default: the catalogue)")
    rg.add_argument("--coupler", required=True, help="coupler type name (catalogue or the file's coupler_types)")
    rg.add_argument("--history", choices=("cycle", "sine", "ramp"), default="cycle")
    rg.add_argument("--amplitude", default="80 mm", help="> 0 tension, < 0 compression (buffers)")
    rg.add_argument("--start", default="0 mm", help="deflection the history starts from")
    rg.add_argument("--rate", default="1 mm/s", help="cycle and ramp")
    rg.add_argument("--frequency", default="1 Hz", help="sine")
    rg.add_argument("--cycles", type=_positive, default=1)
    rg.add_argument("--impact", action="store_true", help="impact test instead of a deflection history")
    rg.add_argument("--mass", default="80 t", help="impact: the striking wagon")
    rg.add_argument("--speed", default="5 km/h", help="impact: approach speed")
    rg.add_argument("--other-mass", help="impact: the struck wagon (default: a fixed wall)")
    rg.add_argument("--duration", default="2 s", help="impact: simulated time")
    rg.add_argument("--step", help="fixed step (default: 0.1 mm of deflection per step, at most 1 ms; impact 0.1 ms)")
    rg.add_argument("--smooth", action="store_true", help="the smooth variant of the laws (gradients)")
    rg.add_argument("--fit", help="CSV of a measured loop (deflection_m, force_N[, t_s]): fit the type's parameters")
    rg.add_argument("--params", help="with --fit: comma-separated parameter names (default: the gear's curve "
                    "and friction ratio)")
    rg.add_argument("--out", help="result folder (default symtrain-out/rig-<coupler>)")
    rg.set_defaults(fn=cmd_rig)
    rg.add_argument("--json", action="store_true", help="print the report as JSON")


def parser() -> argparse.ArgumentParser:
    """The command line: one ``_add_<command>`` per command."""
    from symtrain import __version__
    ap = _Parser(prog="symtrain", description="Longitudinal dynamics of freight trains")
    ap.add_argument("--version", action="version", version=f"symtrain {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    for add in (_add_run, _add_study, _add_optimise, _add_export, _add_sensitivity, _add_drive, _add_check, _add_rig):
        add(sub)
    return ap


def main(argv=None) -> int:
    code = _main(argv)
    if code == Exit.INTERRUPTED and argv is None:
        # the command line's process is ending: a second Ctrl-C (a terminal's repeat, or
        # ``timeout`` signalling the process and its group) must not break the process
        # pool's join at exit into an "Exception ignored ... KeyboardInterrupt" traceback
        import signal
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


def _main(argv) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    warnings.showwarning = _one_line_warning
    from symtrain.components.base import load_plugins
    try:
        load_plugins()                 # installed packages' components (entry points), before any file is read
    except ComponentError as err:
        print(f"error: {_printable(err)}", file=sys.stderr)
        return Exit.INPUT
    import signal

    from symtrain.codegen.entry import INTERRUPTED, record_and_raise
    INTERRUPTED.clear()
    before = signal.getsignal(signal.SIGINT)
    if before is signal.default_int_handler:
        signal.signal(signal.SIGINT, record_and_raise)      # Ctrl-C as ever, and remembered
    try:
        code = args.fn(args)
    except Exception as err:                 # not SystemExit
        return _failed(err, INTERRUPTED.is_set())
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return Exit.INTERRUPTED
    finally:
        if before is signal.default_int_handler:
            signal.signal(signal.SIGINT, before)
    if INTERRUPTED.is_set() and code != Exit.INTERRUPTED:   # a layer below swallowed it and finished
        print("interrupted (the results were complete and are kept)", file=sys.stderr)
        return Exit.INTERRUPTED                 # (a command that said it was interrupted has said so)
    return code


def _failed(err: Exception, interrupted: bool) -> int:
    """The exit code and the one line for a command's failure ``err``; an unknown kind is
    re-raised (a bug: its traceback is wanted)."""
    from symtrain.codegen.cache import BuildError
    if interrupted:                           # what a Ctrl-C became on its way up
        print("interrupted", file=sys.stderr)
        return Exit.INTERRUPTED
    if isinstance(err, BrokenPipeError):
        # the reader went away (``symtrain run | head -1``): nothing more to say to it
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return Exit.DONE
    if isinstance(err, (InputError, NotOurs, Refused, ComponentError)):
        print(f"error: {_printable(err)}", file=sys.stderr)
        return Exit.INPUT
    if isinstance(err, SimulationError):
        print(f"error: {_printable(err)}", file=sys.stderr)
        return Exit.STOPPED
    if isinstance(err, OSError):
        # the output folders are written atomically: a failure leaves nothing half-written
        print(f"error: {_system_reason(err)}", file=sys.stderr)
        return Exit.SYSTEM
    if isinstance(err, BuildError):
        last = str(err).strip().splitlines()[-1] if str(err).strip() else repr(err)
        print(f"error: the C build failed: {_printable(last)}", file=sys.stderr)
        return Exit.SYSTEM
    raise err


def _system_reason(err: OSError) -> str:
    """One line for an OSError: what could not be done to which file, and why."""
    import errno
    what = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "disk quota exceeded",
            errno.EROFS: "a read-only file system", errno.EACCES: "permission denied",
            errno.EPERM: "operation not permitted", errno.EFBIG: "file too large"}.get(err.errno, err.strerror or str(err))
    path = Path(err.filename) if isinstance(err.filename, str) else None
    if path is not None and path.name.startswith(".") and (".tmp-" in path.name or ".old-" in path.name):
        path = path.parent                    # our private temporary beside the result: name its folder
    where = f" ({path})" if path is not None else ""
    return _printable(f"the system refused{where}: {what} (no result folder or file is left half-written)")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
