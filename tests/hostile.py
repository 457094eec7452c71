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
import os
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
    kind: str = "train"          # train | study | export (a train file exported as C)
    expect: str | None = None    # "error": nonsense that must be refused
    args: tuple = ()             # extra arguments of the last command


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
    return f


OUTPUT_ROOTS = ("work/symtrain-out/", "work/symtrain-studies/", "work/generated/")


def _preload():
    """Import the command line's modules once in the parent: every forked child starts warm."""
    import symtrain.cli  # noqa: F401
    import symtrain.input.config  # noqa: F401
    import symtrain.simulation.simulator  # noqa: F401
    import symtrain.studies.study  # noqa: F401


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
        r, status = os.waitpid(pid, os.WNOHANG)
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
    after = _snapshot(sandbox)
    changed = {p for p in set(before) | set(after) if before.get(p) != after.get(p)}
    outside = sorted(p for p in changed if not p.startswith(OUTPUT_ROOTS) or "/precious/" in p)
    if outside:
        return Outcome("outside", None, out, err, f"changed outside the output folder: {outside[:5]}")
    if os.WIFSIGNALED(status):
        return Outcome("signal", -os.WTERMSIG(status), out, err, f"signal {os.WTERMSIG(status)}")
    code = os.WEXITSTATUS(status)
    if "Traceback (most recent call last)" in err:
        return Outcome("traceback", code, out, err, err.strip().splitlines()[-1][:200])
    kind = {0: "ok", 2: "error", 3: "stop"}.get(code, "bad-exit")
    if kind == "error" and not err.strip().startswith("error:"):
        kind, detail = "bad-exit", "exit 2 without an error line"
    else:
        detail = err.strip().splitlines()[-1][:200] if err.strip() else ""
    return Outcome(kind, code, out, err, detail)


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
    return last.kind, last
