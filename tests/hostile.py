"""A corpus of hostile input files and the harness that runs the command line on them.

Every case is a file's bytes (train or study) and a command.  :func:`attempt` runs the
command line in a forked child inside a private sandbox, so that a traceback, a signal,
a hang or a write outside the output folder can all be seen, and classifies the outcome:

* ``error``  exit 2, one message that names the file (and field)  - clean
* ``stop``   exit 3, a simulation stop with time and place         - clean
* ``ok``     exit 0 and, for ``run``, a complete result folder     - clean
* ``traceback``, ``signal``, ``hang``, ``outside`` (a write outside the output folder or a
  deletion of a file symtrain did not write), ``bad-exit`` (any other exit)  - defects

The corpus is built from a small valid train (and study) by mutating every field with
hostile values, plus the reproductions of issue 8.  ``expect`` marks cases whose input is
nonsense: they must end in ``error`` (a clean run of nonsense is a defect too).
"""
from __future__ import annotations

import copy
import io
import math
import os
import re
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

CLEAN = ("error", "stop", "ok")

BASE = {
    "name": "hostile",
    "vehicle_types": {"heavy": {"base": "Sgmmns", "params": {"tare": {"value": "25 t", "source": "test"}}}},
    "coupler_types": {"stiff": {"base": "uic_screw", "params": {"buffer_stiffness": "2 MN/m"}}},
    "train": {"consist": [{"type": "E402B", "role": "lead"},
                          {"type": "Sgmmns", "payload": "50 %", "count": 2},
                          {"type": "heavy", "payload": "10 %", "brake_mode": "P"},
                          {"type": "E402B", "role": "remote", "radio_delay": "0.5 s"}],
              "coupler": "uic_screw", "couplers": {0: "stiff"}, "brake_mode": "G", "initial_gaps": {1: "2 mm"}},
    "track": {"gradient": [{"from": "0 m", "value": "2 ‰"}],
              "curves": [{"from": "100 m", "to": "300 m", "radius": "600 m"}],
              "speed_limits": [{"from": "0 m", "value": "80 km/h"}]},
    "adhesion": "dry",
    "manoeuvre": {"kind": "start", "acceleration": "0.1 m/s2", "max_speed": "60 km/h",
                  "driver": {"kp": "0.3 1/s", "ki": "0.02 1/s2", "kd": 0.5, "tf": "2 s"}},
    "simulation": {"scheme": "rk4", "step": "5 ms", "duration": "1 s", "output_step": "0.1 s",
                   "outputs": ["F", "v"], "smoothing": False, "stop_when_stopped": False},
    "brake": {"model": "empirical"},
}

STUDY = {
    "name": "hostile-study",
    "population": {"size": 1, "seed": 1, "locomotive": "E402B", "wagons": {"Sgmmns": 1.0},
                   "max_mass": "300 t", "max_length": "80 m", "payload_min": "0 %",
                   "payload_max": "100 %", "head_locomotives": 1, "rear_locomotives": 0,
                   "radio_delay": "1 s"},
    "manoeuvres": ["start"],
    "variants": {"detailed": {"coupler": "uic_screw"}, "simple": {"coupler": "uic_static_buffers"}},
    "simulation": {"duration": "0.5 s", "output_step": "0.1 s"},
    "compare": ["simple", "detailed"],
}

# values a careless or hostile user puts anywhere
HOSTILE = [None, True, False, -1, 0, 1.7, 10 ** 20, float("inf"), float("nan"), "", "abc",
           "1e999 s", "-5 m", "0 s", [], {}, [1], {"x": 1}, "../../victim", "\u00e9\u20ac\U0001F682"]


@dataclass(frozen=True)
class Case:
    label: str
    data: bytes
    kind: str = "train"          # train | study | export (a train file exported as C) | command
    expect: str | None = None    # "error": nonsense that must be refused
    args: tuple = ()             # extra arguments of the last command; kind "command": the whole argv
    files: tuple = ()            # (name, bytes) written beside the train file (loops, series)


def dump(tree) -> bytes:
    return yaml.safe_dump(tree, sort_keys=False, allow_unicode=True).encode("utf-8")


def _paths(tree, prefix=()):
    """Every (path) of a nested dict/list, leaves and inner nodes."""
    yield prefix
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _paths(v, prefix + (i,))


def _set(tree, path, value):
    t = copy.deepcopy(tree)
    node = t
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return t


def _drop(tree, path):
    t = copy.deepcopy(tree)
    node = t
    for p in path[:-1]:
        node = node[p]
    del node[path[-1]]
    return t


# a study run is slower: fewer values for its fields
HOSTILE_STUDY = [None, True, -1, 1.7, 10 ** 20, float("inf"), "", "abc", [], {"x": 1}, "../../victim"]


def mutations(base, kind, values=HOSTILE):
    out = []
    for path in _paths(base):
        if not path:
            continue
        label = ".".join(map(str, path))
        for v in values:
            out.append(Case(f"{kind}:{label}={v!r}"[:120], dump(_set(base, path, v)), kind))
        out.append(Case(f"{kind}:{label} removed", dump(_drop(base, path)), kind))
    return out


def _text(s: str, kind="train", expect=None, label=None) -> Case:
    return Case(label or f"{kind}:{s[:60]!r}", s.encode("utf-8"), kind, expect)


def reproductions():
    """The reproductions of issue 8, one case each (``@SANDBOX@`` = the case's sandbox)."""
    b = BASE
    cases = [
        Case("name ../../victim", dump(_set(b, ("name",), "../../victim"))),
        Case("name absolute", dump(_set(b, ("name",), "@SANDBOX@/abs"))),
        Case("name empty", dump(_set(b, ("name",), ""))),
        Case("name dot", dump(_set(b, ("name",), "."))),
        Case("name dotdot", dump(_set(b, ("name",), ".."))),
        Case("name null", dump(_set(b, ("name",), None)), expect="error"),
        Case("name C comment injection",
             dump(_set(b, ("name",), "x */ __attribute__((constructor)) void f(void){} /*"))),
        Case("tiny step, odd output step",
             dump(_set(_set(b, ("simulation", "step"), "1.6263032587281642e-19 s"),
                       ("simulation", "output_step"), "2.99999999999983 s")), expect="error"),
        Case("step 1e-300 s", dump(_set(b, ("simulation", "step"), "1e-300 s")), expect="error"),
        Case("duration 1e9 s", dump(_set(b, ("simulation", "duration"), "1e9 s")), expect="error"),
        Case("duration inf", dump(_set(b, ("simulation", "duration"), "1e999 s")), expect="error"),
        Case("step inf", dump(_set(b, ("simulation", "step"), "1e999 s")), expect="error"),
        Case("output_step inf", dump(_set(b, ("simulation", "output_step"), "1e999 s")), expect="error"),
        Case("radio delay inf", dump(_set(b, ("train", "consist", 3, "radio_delay"), "1e999 s")), expect="error"),
        Case("ep_delay inf", dump(_set(_set(b, ("brake",), {"model": "offline", "electro_pneumatic": True,
                                                             "ep_delay": "1e999 s"}),
                                       ("simulation", "duration"), "0.5 s")), expect="error"),
        Case("count 1e20", dump(_set(b, ("train", "consist", 1, "count"), 10 ** 20)), expect="error"),
        Case("count 1e6", dump(_set(b, ("train", "consist", 1, "count"), 10 ** 6)), expect="error"),
        Case("count true", dump(_set(b, ("train", "consist", 1, "count"), True)), expect="error"),
        Case("count 2.0", dump(_set(b, ("train", "consist", 1, "count"), 2.0)), expect="error"),
        Case("one locomotive", dump(_set(_drop(b, ("train", "couplers")), ("train", "consist"),
                                         [{"type": "E402B", "role": "lead"}]))),
        Case("one wagon", dump(_set(_set(_drop(b, ("train", "couplers")), ("train", "consist"), [{"type": "Sgmmns"}]),
                                    ("manoeuvre",), {"kind": "emergency_brake", "initial_speed": "30 km/h"}))),
        Case("two remotes, two delays",
             dump(_set(b, ("train", "consist"), b["train"]["consist"] + [
                 {"type": "E402B", "role": "remote", "radio_delay": "1.5 s"}]))),
        Case("initial speed above max speed",
             dump(_set(b, ("manoeuvre",), {"kind": "start", "initial_speed": "200 km/h",
                                           "max_speed": "50 km/h"})), expect="error"),
        Case("start without locomotive",
             dump(_set(b, ("train", "consist"), [{"type": "Sgmmns", "count": 3}])), expect="error"),
        Case("manoeuvre.duration ignored",
             dump(_set(b, ("manoeuvre", "duration"), "30 s")), expect="error"),
        Case("emergency brake from 0 km/h",
             dump(_set(b, ("manoeuvre",), {"kind": "emergency_brake", "initial_speed": "0 km/h"})),
             expect="error"),
        Case("type list", dump(_set(b, ("train", "consist", 1, "type"), ["Sgmmns"])), expect="error"),
        Case("vehicle_types list", dump(_set(b, ("vehicle_types",), [1, 2])), expect="error"),
        Case("vehicle_types base list",
             dump(_set(b, ("vehicle_types",), {"heavy": {"base": [1]}})), expect="error"),
        Case("couplers bool key", b"name: x\n" + dump({k: v for k, v in b.items() if k != "name"}).replace(
            b"coupler: uic_screw", b"coupler: uic_screw\n  couplers: {true: dac}"), expect="error"),
        Case("step 500 ms, output_step 0.1 s", dump(_set(b, ("simulation", "step"), "500 ms")), expect="error"),
        Case("step 500 ms, default output_step",
             dump(_drop(_set(b, ("simulation", "step"), "500 ms"), ("simulation", "output_step")))),
        Case("pressure_plot_times bad", dump(_set(b, ("simulation", "pressure_plot_times"), ["-1 s"])),
             expect="error"),
        _text("name: a\nname: b\n" + dump({k: v for k, v in b.items() if k != "name"}).decode(),
              expect="error", label="duplicate key"),
        _text("a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
              "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
              "e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]\nf: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]\n"
              "g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]\nh: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]\n",
              expect="error", label="alias bomb"),
        _text("name: " + "[" * 5000 + "]" * 5000 + "\n", expect="error", label="deep nesting"),
        Case("latin-1", dump(_set(b, ("name",), "caf\u00e9")).decode("utf-8").encode("latin-1", errors="replace"), expect="error"),
        Case("utf-16", dump(b).decode("utf-8").encode("utf-16"), expect="error"),
        Case("binary garbage", bytes(range(256)) * 4, expect="error"),
        Case("empty file", b"", expect="error"),
        Case("profile 3000 points", dump(_set(b, ("manoeuvre",), {
            "kind": "custom", "profile": [{"t": f"{0.01 * k:.2f} s", "command": 0.5} for k in range(3000)]})),
            expect="error"),
        Case("profile zero points", dump(_set(b, ("manoeuvre",), {"kind": "custom", "profile": []})),
             expect="error"),
        Case("negative payload", dump(_set(b, ("train", "consist", 1, "payload"), "-10 %")), expect="error"),
        Case("speed limits unsorted", dump(_set(b, ("track", "speed_limits"), [
            {"from": "500 m", "value": "40 km/h"}, {"from": "0 m", "value": "80 km/h"}])), expect="error"),
        Case("gradient from negative", dump(_set(b, ("track", "gradient"), [{"from": "-5 m", "value": "1 ‰"}]))),
        Case("offline brake export", dump(_set(b, ("brake",), {"model": "offline"}))),
    ]
    # the fields of issue 13: external pressure series, braking from a running state, tables
    brk = {"kind": "emergency_brake", "initial_speed": "30 km/h"}
    cases += [
        Case("series file missing", dump(_set(_set(b, ("manoeuvre",), brk), ("brake",), {"model": "series", "file": "none.csv"})), expect="error"),
        Case("series file is a folder", dump(_set(_set(b, ("manoeuvre",), brk), ("brake",), {"model": "series", "file": "."})), expect="error"),
        Case("series file is a device", dump(_set(_set(b, ("manoeuvre",), brk), ("brake",), {"model": "series", "file": "/dev/zero"})), expect="error"),
        Case("series file is not CSV", dump(_set(_set(b, ("manoeuvre",), brk), ("brake",), {"model": "series", "file": "train.yaml"})), expect="error"),
        Case("series file null", dump(_set(_set(b, ("manoeuvre",), brk), ("brake",), {"model": "series", "file": None})), expect="error"),
        Case("file without series", dump(_set(b, ("brake",), {"model": "offline", "file": "x.csv"})), expect="error"),
        Case("initial_state bad", dump(_set(b, ("manoeuvre",), {**brk, "initial_state": "running"})), expect="error"),
        Case("settle without steady", dump(_set(b, ("manoeuvre",), {**brk, "settle": "10 s"})), expect="error"),
        Case("settle 1e9 s", dump(_set(b, ("manoeuvre",), {**brk, "initial_state": "steady", "settle": "1e9 s"})), expect="error"),
        Case("braking from a steady run", dump(_set(b, ("manoeuvre",), {**brk, "initial_state": "steady", "settle": "5 s"}))),
        Case("traction curve not a list", dump(_set(b, ("vehicle_types", "heavy"), {"base": "E402B", "params": {"traction_curve": "300 kN"}})), expect="error"),
        Case("traction curve 100 points", dump(_set(b, ("vehicle_types", "heavy"), {"base": "E402B", "params": {
            "traction_curve": [[f"{k} km/h", "100 kN"] for k in range(100)]}})), expect="error"),
        Case("traction curve inf", dump(_set(b, ("vehicle_types", "heavy"), {"base": "E402B", "params": {
            "traction_curve": [["0 km/h", "1e999 kN"], ["10 km/h", "1 kN"]]}})), expect="error"),
        Case("driver tf 0", dump(_set(b, ("manoeuvre", "driver", "tf"), "0 s")), expect="error"),
        Case("driver kd true", dump(_set(b, ("manoeuvre", "driver", "kd"), True)), expect="error"),
    ]
    # exports: the name never forms a path or reaches C unescaped; --out never replaces a
    # folder symtrain did not write
    cases += [
        Case("export name traversal", dump(_set(b, ("name",), "../../victim")), "export"),
        Case("export name absolute", dump(_set(b, ("name",), "@SANDBOX@/abs")), "export"),
        Case("export name C injection",
             dump(_set(b, ("name",), "x */ __attribute__((constructor)) void f(void){} /*")), "export"),
        Case("export offline brake", dump(_set(b, ("brake",), {"model": "offline"})), "export"),
        Case("run --out a folder not ours", dump(b), "train", "error", ("--out", "symtrain-out/precious")),
        Case("run --out the output root", dump(b), "train", "error", ("--out", "symtrain-out")),
        Case("run --out a file", dump(b), "train", "error", ("--out", "train.yaml")),
    ]
    # study reproductions
    s = STUDY
    cases += [
        Case("study name traversal", dump(_set(s, ("name",), "../../victim")), "study"),
        Case("study head_locomotives two", dump(_set(s, ("population", "head_locomotives"), "two")), "study", "error"),
        Case("study head_locomotives 1.7", dump(_set(s, ("population", "head_locomotives"), 1.7)), "study", "error"),
        Case("study head_locomotives -2", dump(_set(s, ("population", "head_locomotives"), -2)), "study", "error"),
        Case("study middle abc", dump(_set(s, ("population", "middle"), ["abc"])), "study", "error"),
        Case("study middle 5.0", dump(_set(s, ("population", "middle"), [5.0])), "study", "error"),
        Case("study population list", dump(_set(s, ("population",), [1, 2])), "study", "error"),
        Case("study payload_choice empty", dump(_set(s, ("population", "payload_choice"), [])), "study", "error"),
        Case("study payload min > max", dump(_set(_set(s, ("population", "payload_min"), "90 %"),
                                                 ("population", "payload_max"), "10 %")), "study", "error"),
        Case("study locomotive Sgmmns", dump(_set(s, ("population", "locomotive"), "Sgmmns")), "study", "error"),
        Case("study size 1e9", dump(_set(s, ("population", "size"), 10 ** 9)), "study", "error"),
        Case("study bad variant", dump(_set(s, ("variants", "simple", "brake"), {"model": "nonsense"})), "study", "error"),
        Case("study bad simulation", dump(_set(s, ("simulation", "step"), "abc")), "study", "error"),
        Case("study duplicate key", b"name: a\n" + dump(s), "study", "error"),
    ]
    return cases


# ---- issue 23: the commands and inputs built since issue 8 -------------------------------
# every flag of rig, drive (horizon and route), sensitivity, optimise and export --target fmu
# mutated on a valid, fast command; the measured loops (rig --fit) and the external pressure
# series (CSV and npz) mutated as files.

def _loop_csv(rows=None) -> bytes:
    """A measured loop of a screw coupler's draw gear: loading 5 MN/m to 50 mm, unloading
    at 60 % of that force (no times: quasi-static)."""
    if rows is None:
        d = [k * 1e-3 for k in range(51)] + [k * 1e-3 for k in range(50, -1, -1)]
        F = [5e6 * x for x in d[:51]] + [3e6 * x for x in d[51:]]
        rows = [(f"{a:.6g}", f"{b:.6g}") for a, b in zip(d, F)]
    return ("deflection_m,force_N\n" + "".join(",".join(r) + "\n" for r in rows)).encode()


SERIES_TRAIN = _set(_set(BASE, ("manoeuvre",), {"kind": "emergency_brake", "initial_speed": "30 km/h"}),
                    ("brake",), {"model": "series", "file": "p.csv"})
VEHICLES = ("loco1", "wagon001", "wagon002", "wagon003", "loco2")     # BASE's vehicle names


def _series_csv(t_end=2.0, p="3.8", head=None, n=21) -> bytes:
    head = head or ["t [s]"] + [f"p_bc.{v} [bar]" for v in VEHICLES]
    rows = [[f"{t_end * k / (n - 1):.6g}"] + [p if k else "0"] * (len(head) - 1) for k in range(n)]
    return (", ".join(head) + "\n" + "".join(", ".join(r) + "\n" for r in rows)).encode()


def _npz(**arrays) -> bytes:
    import numpy as np
    b = io.BytesIO()
    np.savez(b, **arrays)
    return b.getvalue()


def _npz_header_bomb() -> bytes:
    """An npz whose p_bc header promises 125e6 x 5 doubles (5 GB) on a few bytes."""
    import zipfile
    import numpy as np
    b = io.BytesIO()
    with zipfile.ZipFile(b, "w") as z:
        for name, shape in (("t", (125_000_000,)), ("p_bc", (125_000_000, 5))):
            h = io.BytesIO()
            np.lib.format.write_array_header_1_0(h, {"descr": "<f8", "fortran_order": False, "shape": shape})
            z.writestr(name + ".npy", h.getvalue() + b"\0" * 64)
    return b.getvalue()


# hostile values of a flag: a quantity in unit {u}, a plain number, a file or folder, a name
Q_VALUES = ("nan {u}", "inf {u}", "-1 {u}", "0 {u}", "1e20 {u}", "1e-300 {u}", "abc", "", "5 kg", "1e999")
N_VALUES = ("nan", "inf", "-1", "0", "1e20", "1e-300", "abc", "", "1e999", "2.5")
P_VALUES = ("", ".", "..", "/dev/zero", "../../victim", "@SANDBOX@/victim", "symtrain-out/precious",
            "symtrain-out/precious/thesis.tex", "train.yaml", "x" * 300, "a\x1b[2Jb", "symtrain-out")
S_VALUES = ("", "abc", "../../victim", "a\x1b[2Jb", "x" * 300, "nul\x00l")
ALWAYS_NONSENSE = {"nan {u}", "inf {u}", "1e20 {u}", "abc", "", "5 kg", "5 m", "1e999", "nan", "inf", "1e20"}


def _flag_values(kind, positive):
    """The (value, expect) pairs of a flag of ``kind`` ('q:<unit>', 'n', 'p', 's')."""
    if kind.startswith("q:"):
        u = kind[2:]
        values = [("5 m" if v == "5 kg" and u in ("t", "kg") else v) for v in Q_VALUES]   # the wrong unit
        return [(v.format(u=u), "error" if v in ALWAYS_NONSENSE or (positive and v in ("-1 {u}", "0 {u}"))
                 else None) for v in values]
    if kind == "n":
        return [(v, "error" if v in ALWAYS_NONSENSE or (positive and v in ("-1", "0")) else None) for v in N_VALUES]
    return [(v, None) for v in (P_VALUES if kind == "p" else S_VALUES)]


def _with(argv, flag, value, at=0):
    """``argv`` with ``flag``'s value (its ``at``-th one) replaced, or the flag appended."""
    argv = list(argv)
    if flag in argv:
        argv[argv.index(flag) + 1 + at] = value
    else:
        argv += [flag, value]
    return argv


RIG = ["rig", "--coupler", "uic_screw", "--amplitude", "20 mm", "--rate", "20 mm/s"]
DRIVE = ["drive", "{f}", "--horizon", "2 s", "--intervals", "2"]
ROUTE = ["drive", "{f}", "--distance", "300 m", "--arrival", "120 s"]
STUDY_FILE = (("study.yaml", b""),)      # filled in command_cases (the STUDY dump)

# (label, base argv, files, [(flag, value kind, > 0 required, which of its values)])
COMMANDS = (
    ("rig cycle", RIG, (), [("--amplitude", "q:mm", False, 0), ("--start", "q:mm", False, 0),
                            ("--rate", "q:mm/s", True, 0), ("--cycles", "n", True, 0), ("--step", "q:ms", True, 0),
                            ("--coupler", "s", False, 0), ("--out", "p", False, 0)]),
    ("rig sine", RIG[:5] + ["--history", "sine", "--frequency", "1 Hz"], (),
     [("--frequency", "q:Hz", True, 0), ("--cycles", "n", True, 0)]),
    ("rig ramp", RIG[:3] + ["--history", "ramp", "--amplitude", "-40 mm", "--rate", "20 mm/s"], (),
     [("--amplitude", "q:mm", False, 0), ("--rate", "q:mm/s", True, 0)]),
    ("rig impact", ["rig", "--coupler", "uic_screw", "--impact", "--duration", "1 s"], (),
     [("--mass", "q:t", True, 0), ("--speed", "q:km/h", True, 0), ("--other-mass", "q:t", True, 0),
      ("--duration", "q:s", True, 0), ("--step", "q:ms", True, 0)]),
    ("rig fit", ["rig", "--coupler", "uic_screw", "--fit", "loop.csv"], (("loop.csv", _loop_csv()),),
     [("--fit", "p", False, 0), ("--params", "s", False, 0)]),
    ("drive horizon", DRIVE, (), [("--horizon", "q:s", True, 0), ("--intervals", "n", True, 0),
                                  ("--tension-max", "q:kN", True, 0), ("--compression-max", "q:kN", True, 0),
                                  ("--distance", "q:m", True, 0), ("--out", "p", False, 0)]),
    ("drive route", ROUTE, (), [("--distance", "q:m", True, 0), ("--arrival", "q:s", True, 0),
                                ("--tension-max", "q:kN", True, 0), ("--time-weight", "n", False, 0),
                                ("--recovery", "n", False, 0), ("--out", "p", False, 0)]),
    ("drive window", ROUTE + ["--window", "150 m", "40 s", "90 s"], (),
     [("--window", "q:m", False, 0), ("--window", "q:s", False, 1), ("--window", "q:s", True, 2)]),
    ("drive stop", ROUTE + ["--stop-at", "150 m", "50 s", "60 s"], (),
     [("--stop-at", "q:m", True, 0), ("--stop-at", "q:s", True, 1), ("--stop-at", "q:s", True, 2)]),
    ("sensitivity", ["sensitivity", "{f}"], (), [("--scale", "q:kg", True, 0), ("--rel-scale", "n", True, 0),
                                                ("--top", "n", True, 0), ("--out", "p", False, 0),
                                                ("--wrt", "s", False, 0)]),
    ("sensitivity smooth", ["sensitivity", "{f}", "--method", "smooth"], (), [("--rho", "n", True, 0)]),
    ("optimise", ["optimise", "{f}", "--population", "2", "--iterations", "1", "--workers", "1",
                  "--out", "best.yaml"], (),
     [("--population", "n", True, 0), ("--iterations", "n", True, 0), ("--seed", "n", False, 0),
      ("--workers", "n", True, 0), ("--out", "p", False, 0), ("--preset", "s", False, 0),
      ("--results", "p", False, 0)]),
    ("optimise study", ["optimise", "--study", "study.yaml", "--trains", "1", "--population", "2",
                        "--iterations", "1", "--workers", "1"], STUDY_FILE,
     [("--trains", "n", True, 0), ("--study", "p", False, 0), ("--scheduler", "s", False, 0)]),
    ("export fmu", ["export", "{f}", "--target", "fmu", "--out", "generated"], (), [("--out", "p", False, 0)]),
)


def command_cases() -> list[Case]:
    """Every flag of the newer commands mutated with hostile values (``expect`` "error"
    where the value is nonsense for that flag), and the commands' valid bases."""
    study = (("study.yaml", dump(STUDY)),)
    base = dump(BASE)
    out = []
    for label, argv, files, flags in COMMANDS:
        files = study if files is STUDY_FILE else files
        out.append(Case(f"{label}: base", base, "command", None, tuple(argv), files))
        for flag, kind, positive, at in flags:
            for value, expect in _flag_values(kind, positive):
                out.append(Case(f"{label}: {flag}[{at}]={value!r}"[:120], base, "command", expect,
                                tuple(_with(argv, flag, value, at)), files))
    return out


def file_cases() -> list[Case]:
    """The measured loop (rig --fit) and the external pressure series mutated as files;
    all nonsense except where said."""
    import numpy as np
    fit = ("rig", "--coupler", "uic_screw", "--fit", "loop.csv")
    loops = {
        "empty": b"", "header only": b"deflection_m,force_N\n", "one row": b"deflection_m,force_N\n0,0\n",
        "binary": bytes(range(256)) * 8, "nan": _loop_csv([("0", "0"), ("nan", "1"), ("0.01", "2")]),
        "inf": _loop_csv([("0", "0"), ("0.005", "inf"), ("0.01", "2")]),
        "no force column": b"deflection_m,F\n0,0\n0.01,1\n0.02,2\n",
        "duplicate column": b"deflection_m,force_N,force_N\n0,0,0\n0.01,1,1\n0.02,2,2\n",
        "200 kB field": b"deflection_m,force_N\n" + b"1" * 200_000 + b",2\n0,0\n",
        "ragged": b"deflection_m,force_N\n0,0\n0.01\n0.02,2,3\n",
        "times decrease": b"t_s,deflection_m,force_N\n1,0,0\n0.5,0.01,1e4\n0.2,0.02,2e4\n",
        "all zero": _loop_csv([("0", "0")] * 50),
        "forces 1e20": _loop_csv([(f"{k * 1e-3:g}", f"{k * 1e20:g}") for k in range(50)]),
        "deflection 1e6 m": _loop_csv([(f"{k * 1e6:g}", f"{k * 1e3:g}") for k in range(50)]),
        "semicolons": _loop_csv().replace(b",", b";"),
        "utf-16": _loop_csv().decode().encode("utf-16"),
    }
    out = [Case(f"loop: {k}", dump(BASE), "command", "error", fit, (("loop.csv", v),)) for k, v in loops.items()]
    run = ("run", "{f}", "--no-plots")
    head = ["t [s]"] + [f"p_bc.{v} [bar]" for v in VEHICLES]
    series = {
        "empty": (b"", "error"), "binary": (bytes(range(256)) * 8, "error"),
        "header only": ((", ".join(head) + "\n").encode(), "error"),
        "nan pressure": (_series_csv(p="nan"), "error"), "inf pressure": (_series_csv(p="inf"), "error"),
        "1e20 bar": (_series_csv(p="1e20"), "error"), "-5 bar": (_series_csv(p="-5"), "error"),
        "too short": (_series_csv(t_end=0.5), "error"),
        "missing vehicle": (_series_csv(head=head[:-1]), "error"),
        "unknown vehicle": (_series_csv(head=head + ["p_bc.nobody [bar]"]), "error"),
        "duplicate column": (_series_csv(head=head + [head[1]]), "error"),
        "mass unit": (_series_csv(head=head[:1] + [h.replace("bar", "kg") for h in head[1:]]), "error"),
        "no unit": (_series_csv(head=head[:1] + [h.split(" ")[0] for h in head[1:]]), "error"),
        "times decrease": (_series_csv().replace(b"\n0.1, ", b"\n-7, ", 1), "error"),
        "200 kB field": ((", ".join(head) + "\n" + "1" * 200_000 + "\n").encode(), "error"),
        "1e9 s long": (_series_csv(t_end=1e9), None), "ms and kPa": (_series_csv(head=["t [ms]"] + [
            h.replace("bar", "kPa") for h in head[1:]], t_end=2000, p="380"), None),
        "valid": (_series_csv(), None),
    }
    for k, (v, expect) in series.items():
        out.append(Case(f"series csv: {k}", dump(SERIES_TRAIN), "command", expect, run, (("p.csv", v),)))
    npz_train = dump(_set(SERIES_TRAIN, ("brake", "file"), "p.npz"))
    t = np.linspace(0, 2, 21)
    p = np.full((21, 5), 3.8e5)
    npzs = {
        "header bomb": (_npz_header_bomb(), "error"),
        "structured": (_npz(t=t, p_bc=np.zeros(21, dtype=[("a", "f8"), ("b", "f8")])), "error"),
        "object": (b"", "error"),          # filled below: needs pickle to read
        "truncated": (_npz(t=t, p_bc=p)[:200], "error"),
        "npy renamed": (b"", "error"),
        "wrong columns": (_npz(t=t, p_bc=p[:, :3]), "error"),
        "t 2-D": (_npz(t=t[:, None], p_bc=p), "error"),
        "nan": (_npz(t=t, p_bc=np.full((21, 5), np.nan)), "error"),
        "int8 times": (_npz(t=np.arange(21, dtype=np.int8), p_bc=p), None),
        "valid": (_npz(t=t, p_bc=p), None),
    }
    b = io.BytesIO()
    np.save(b, p)
    npzs["npy renamed"] = (b.getvalue(), "error")
    b = io.BytesIO()
    np.savez(b, t=t, p_bc=np.array([{"x": 1}] * 21, dtype=object))
    npzs["object"] = (b.getvalue(), "error")
    for k, (v, expect) in npzs.items():
        out.append(Case(f"series npz: {k}", npz_train, "command", expect, run, (("p.npz", v),)))
    return out


def corpus(full: bool = True) -> list[Case]:
    """The fixed corpus: the reproductions, then every field of the base train and study
    mutated with every hostile value (``full``)."""
    cases = reproductions()
    if full:
        cases += mutations(BASE, "train") + mutations(STUDY, "study", HOSTILE_STUDY)
    return cases


@dataclass
class Outcome:
    kind: str
    code: int | None
    stdout: str
    stderr: str
    detail: str = ""
    peak_mib: float = 0.0      # the child's peak resident memory (its parent's pages included)


def _snapshot(root: Path) -> dict:
    out = {}
    for dirpath, dirnames, files in os.walk(root):
        for f in files + [d for d in dirnames if os.path.islink(os.path.join(dirpath, d))]:
            p = Path(dirpath) / f
            try:
                st = p.lstat()
                out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
            except OSError:
                pass
    return out


def prepare(case: Case, sandbox: Path) -> Path:
    """Write the case's file into a fresh sandbox with the decoys it must not touch."""
    (sandbox / "work" / "symtrain-out" / "precious").mkdir(parents=True)
    (sandbox / "work" / "symtrain-out" / "precious" / "thesis.tex").write_text("mine\n")
    (sandbox / "work" / "symtrain-studies").mkdir()
    (sandbox / "victim").mkdir()
    (sandbox / "victim" / "thesis.tex").write_text("mine\n")
    f = sandbox / "work" / ("study.yaml" if case.kind == "study" else "train.yaml")
    f.write_bytes(case.data.replace(b"@SANDBOX@", str(sandbox).encode()))
    for name, data in case.files:
        (sandbox / "work" / name).write_bytes(data)
    return f


OUTPUT_ROOTS = ("work/symtrain-out/", "work/symtrain-studies/", "work/generated/")


def _preload():
    """Import the command line's modules once in the parent: every forked child starts warm."""
    import symtrain.cli  # noqa: F401
    import symtrain.input.config  # noqa: F401
    import symtrain.simulation.simulator  # noqa: F401
    import symtrain.studies.study  # noqa: F401


def _out_root(argv, sandbox: Path) -> tuple:
    """The output paths the command was given (``--out``, ``--results``), relative to the
    sandbox (a folder's contents or the file itself): a new file there is the user's request."""
    roots = ()
    for flag in OUTPUT_FLAGS:
        if flag not in argv[:-1]:
            continue
        target = (sandbox / "work" / argv[argv.index(flag) + 1]).resolve()
        try:
            rel = str(target.relative_to(sandbox.resolve()))
        except ValueError:
            continue
        roots += (rel + "/", rel) if rel != "." else ("",)     # the sandbox itself: a new file anywhere in it
    return roots


OUTPUT_FLAGS = ("--out", "--results")


def attempt(argv: list[str], sandbox: Path, timeout: float = 120.0) -> Outcome:
    """Run ``symtrain <argv>`` in a forked child with cwd ``sandbox/work``; classify it."""
    _preload()
    before = _snapshot(sandbox)
    so, se = sandbox / ".stdout", sandbox / ".stderr"
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:   # child: behave like the console script
        code = 1
        try:
            os.setpgid(0, 0)
            fo = os.open(so, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            fe = os.open(se, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            os.dup2(fo, 1)
            os.dup2(fe, 2)
            sys.stdout = io.TextIOWrapper(os.fdopen(1, "wb", closefd=False), line_buffering=True)
            sys.stderr = io.TextIOWrapper(os.fdopen(2, "wb", closefd=False), line_buffering=True)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            os.chdir(sandbox / "work")
            from symtrain.cli import main
            code = main(argv)
            code = 0 if code is None else code
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            if not isinstance(e.code, int) and e.code is not None:
                print(e.code, file=sys.stderr)
        except BaseException:
            import traceback
            traceback.print_exc()
            code = 1
        finally:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            finally:
                os._exit(code)
    t0 = time.monotonic()
    status = None
    while time.monotonic() - t0 < timeout:
        r, status, usage = os.wait4(pid, os.WNOHANG)
        if r:
            break
        time.sleep(0.01)
    else:
        os.killpg(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        return Outcome("hang", None, "", "", f"no exit within {timeout:g} s")
    try:
        os.killpg(pid, signal.SIGKILL)     # anything it left behind
    except ProcessLookupError:
        pass
    out = so.read_text(errors="replace")
    err = se.read_text(errors="replace")
    so.unlink()
    se.unlink()
    peak = usage.ru_maxrss / 1024.0
    after = _snapshot(sandbox)
    changed = {p for p in set(before) | set(after) if before.get(p) != after.get(p)}
    roots = OUTPUT_ROOTS + _out_root(argv, sandbox)
    # a file that was there (the user's: decoys, inputs) changed or gone, or a new file
    # outside the output roots and the --out the user named
    outside = sorted(p for p in changed if (p in before and (not p.startswith(OUTPUT_ROOTS) or "/precious/" in p))
                     or (p not in before and not p.startswith(roots)))
    if outside:
        return Outcome("outside", None, out, err, f"changed outside the output folder: {outside[:5]}")
    if os.WIFSIGNALED(status):
        return Outcome("signal", -os.WTERMSIG(status), out, err, f"signal {os.WTERMSIG(status)}")
    code = os.WEXITSTATUS(status)
    if "Traceback (most recent call last)" in err:
        return Outcome("traceback", code, out, err, err.strip().splitlines()[-1][:200])
    kind = {0: "ok", 2: "error", 3: "stop"}.get(code, "bad-exit")
    raw = re.search(r"[\x00-\x08\x0b-\x1f\x7f]", out + err)
    if raw:
        kind, detail = "bad-exit", f"a raw control character {raw.group(0)!r} printed"
    elif kind == "error" and not err.strip().startswith("error:"):
        kind, detail = "bad-exit", "exit 2 without an error line"
    elif kind == "error" and len([x for x in err.strip().splitlines() if not x.startswith("warning:")]) > 1:
        kind, detail = "bad-exit", f"an error in several lines, not one: {err.strip()[:200]!r}"
    else:
        detail = err.strip().splitlines()[-1][:200] if err.strip() else ""
    return Outcome(kind, code, out, err, detail, peak)


_ABSURD = re.compile(r"(?<![\w.])(nan|[-+]?inf(inity)?)(?!\w)|\d[eE]\+?([3-9]\d|\d{3,})\b", re.IGNORECASE)


def absurd(text: str, argv=()) -> str | None:
    """A printed non-finite or astronomically large number (the user's own arguments, e.g. a
    folder named 'inf', taken out first): a result that must not have been given."""
    for a in sorted(argv, key=len, reverse=True):
        if len(a) > 1:
            text = text.replace(a, "")
    m = _ABSURD.search(text)
    return m.group(0) if m else None


def start_study(folder: Path, stderr=None):
    """Start ``symtrain study`` (2 workers, 24 runs) in its own session in ``folder`` and wait
    until its first row is on disk; returns (process, rows folder)."""
    import subprocess
    spec = yaml.safe_load(yaml.safe_dump(STUDY))
    spec["population"]["size"] = 12
    spec["simulation"] = {"duration": "6 s", "output_step": "0.5 s"}
    (folder / "study.yaml").write_text(yaml.safe_dump(spec))
    proc = subprocess.Popen([sys.executable, "-m", "symtrain.cli", "study", "study.yaml", "--workers", "2",
                             "--no-progress"], cwd=folder, stderr=stderr, text=True, start_new_session=True)
    rows = folder / "symtrain-studies" / "hostile-study" / "rows"
    t0 = time.monotonic()
    while not (rows.exists() and any(rows.glob("*.json"))) and time.monotonic() - t0 < 120:
        time.sleep(0.02)
    return proc, rows


def alive(pgid: int) -> list[str]:
    """Processes of group ``pgid`` still running (zombies are dead: only not yet reaped)."""
    import subprocess
    out = subprocess.run(["ps", "-o", "pid=,stat=", "-g", str(pgid)], capture_output=True, text=True).stdout
    return [line.split()[0] for line in out.splitlines() if line.split() and "Z" not in line.split()[1]]


# the other commands, tried on the train reproductions by ``hostile_corpus.py --others``
OTHERS = (["optimise", "{f}", "--population", "2", "--iterations", "1", "--workers", "1"],
          ["sensitivity", "{f}"],
          ["drive", "{f}", "--horizon", "1 s", "--intervals", "2"])


def commands(case: Case, file: Path) -> list[list[str]]:
    if case.kind == "command":
        return [[a.replace("{f}", file.name).replace("@SANDBOX@", str(file.parent.parent)) for a in case.args]]
    if case.kind == "study":
        return [["study", str(file.name), "--no-progress", "--workers", "1", *case.args]]
    if case.kind == "export":
        return [["check", file.name], ["export", file.name, "--out", "generated", *case.args]]
    return [["check", file.name], ["run", file.name, "--no-plots", *case.args]]


def judge(case: Case, sandbox: Path, timeout: float = 120.0, others: bool = False) -> tuple[str, Outcome]:
    """Run a case's commands (``run`` only after a clean ``check``); the worst outcome.
    ``others``: also the other commands (:data:`OTHERS`) on a train file that checks."""
    file = prepare(case, sandbox)
    last = None
    argvs = commands(case, file)
    if others and case.kind == "train":
        argvs = argvs[:1] + [[a.format(f=file.name) for a in cmd] for cmd in OTHERS]
        case = Case(case.label, case.data, case.kind, None if case.args else case.expect)   # --out: run only
    for argv in argvs:
        o = attempt(argv, sandbox, timeout)
        last = o
        if o.kind not in CLEAN:
            return o.kind, o
        if case.expect == "error" and o.kind == "ok" and argv[0] != "check":
            return "nonsense-ok", o
        if o.kind != "ok" and argv[0] == "check":
            break
    if case.expect == "error" and last.kind == "ok":
        return "nonsense-ok", last
    if case.kind == "command" and last.kind == "ok":
        bad = absurd(last.stdout, argvs[-1])
        if bad:
            return "nonsense-ok", Outcome("ok", 0, last.stdout, last.stderr, f"printed {bad!r}", last.peak_mib)
    return last.kind, last


# ---- the FMU driven with a fuzzed input sequence through fmpy (issue 23) -----------------

def _fuzz_fmu_child(path: str, seed: int, steps: int, conn) -> None:
    """In a forked child (a crash is seen as its exit status): instances of the FMU at
    ``path`` stepped with random inputs, hostile ones among them; sends the counts back."""
    import contextlib
    import random

    import fmpy
    from fmpy.fmi2 import FMU2Slave
    rng = random.Random(seed)
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    by = {c: [v.valueReference for v in md.modelVariables if v.causality == c] for c in ("input", "output", "parameter")}
    h = float(md.defaultExperiment.stepSize) if md.defaultExperiment and md.defaultExperiment.stepSize else 0.01
    unzipped = fmpy.extract(path)
    log = io.StringIO()
    stats = {"calls": 0, "ok": 0, "errors": 0, "errors_without_reason": 0, "nonfinite_after_ok": 0,
             "instances": 0, "steps_ok": 0, "reasons": {}}

    def hostile(x):
        return rng.choice([float("nan"), float("inf"), -float("inf"), -1e30, 1e30, -x, 1e9 * x]) if rng.random() < 0.03 else x

    def call(fn, *a):
        stats["calls"] += 1
        mark = log.tell()
        try:
            out = fn(*a)
            stats["ok"] += 1
            return True, out
        except Exception:                 # fmpy raises on fmi2Error / fmi2Fatal
            stats["errors"] += 1
            said = [x for x in log.getvalue()[mark:].splitlines() if x.startswith(("[ERROR]", "[FATAL]"))]
            if not said:
                stats["errors_without_reason"] += 1
            for x in said:
                key = re.sub(r"[-+]?\d[\d.e+-]*", "#", x)[:90]
                stats["reasons"][key] = stats["reasons"].get(key, 0) + 1
            return False, None
    try:
        with contextlib.redirect_stdout(log):
            k = 0
            while k < steps:
                f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=f"fuzz{stats['instances']}")
                stats["instances"] += 1
                f.instantiate(loggingOn=True)
                k += 1                           # an instance that fails at once counts as a step too
                alive = call(lambda: f.setupExperiment(startTime=0.0))[0] and call(f.enterInitializationMode)[0]
                if alive and by["parameter"] and rng.random() < 0.5:
                    ps = rng.sample(by["parameter"], min(3, len(by["parameter"])))
                    names = {v.valueReference: v.name for v in md.modelVariables}
                    alive = call(f.setReal, ps, [hostile(rng.uniform(0.0, 3.0) if names[r] == "radio_delay"
                                                         else rng.uniform(0.0, 6e4)) for r in ps])[0]
                alive = alive and call(f.exitInitializationMode)[0]
                t, brake = 0.0, 0.0
                while alive and k < steps:
                    ins = [r for r in by["input"] if rng.random() < 0.5]
                    vals = []
                    for r in ins:
                        if r == vr.get("brake_reduction"):
                            brake = min(max(brake + rng.uniform(-2e3, 2e3), 0.0), 1.5e5)   # changes every step
                            vals.append(hostile(brake))
                        elif r == vr.get("emergency"):
                            vals.append(hostile(rng.choice([0.0, 0.0, 0.0, 1.0, 0.5])))
                        elif md.modelVariables[[v.valueReference for v in md.modelVariables].index(r)].name.startswith("u."):
                            vals.append(hostile(rng.uniform(-1.2, 1.2)))
                        else:
                            vals.append(hostile(rng.uniform(-5e4, 5e4)))
                    if ins and not call(f.setReal, ins, vals)[0]:
                        break
                    dt = hostile(h) if rng.random() < 0.97 else rng.choice([0.0, -h, 3 * h])
                    ok, _ = call(f.doStep, t, dt)
                    k += 1
                    if not ok:
                        break
                    t += dt
                    stats["steps_ok"] += 1
                    got, y = call(f.getReal, by["output"])
                    if got and not all(map(math.isfinite, y)):
                        stats["nonfinite_after_ok"] += 1
                with contextlib.suppress(Exception):
                    f.terminate()
                f.freeInstance()
    finally:
        import shutil
        shutil.rmtree(unzipped, ignore_errors=True)
    conn.send(stats)
    conn.close()


def fuzz_fmu(path, seed: int = 0, steps: int = 3000, timeout: float = 300.0) -> dict:
    """Drive the FMU at ``path`` with a fuzzed input sequence in a forked child: counts of
    calls, OK, errors (and errors the log gave no reason for), finite outputs, and the
    child's exit (``crash``: a signal, None when it ended cleanly)."""
    import multiprocessing
    ctx = multiprocessing.get_context("fork")
    a, b = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_fuzz_fmu_child, args=(str(path), seed, steps, b))
    p.start()
    stats = a.recv() if a.poll(timeout) else {}
    p.join(10)
    stats["crash"] = None if p.exitcode == 0 else p.exitcode
    return stats
