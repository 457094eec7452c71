"""Hostile input and faults (issue 8): every case ends in a clean error (exit 2, naming the
file), a clean simulation stop (exit 3) or a correct run; never a traceback, a signal, a
hang or a write outside the output folder.  The whole corpus runs in
``benchmarks/hostile_corpus.py``; here: every reproduction, a fixed sample of the mutation
corpus, and generated input (hypothesis)."""
from __future__ import annotations

import copy
import json
import math
import os
import signal
import subprocess
import time

import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

import hostile
from symtrain.core.errors import InputError
from symtrain.input.config import parse
from symtrain.input.reader import read_yaml

from conftest import requires_cc

REPRO = hostile.reproductions()
SAMPLE = hostile.corpus(full=True)[len(REPRO)::23]
# issue 23: a fixed sample of the newer commands' flag mutations and of the mutated files
COMMANDS = hostile.command_cases()[::29] + hostile.file_cases()[::3]


def _judge(case, tmp_path):
    kind, o = hostile.judge(case, tmp_path, timeout=120)
    assert kind in hostile.CLEAN, f"{case.label}: {kind}: {o.detail}\n{o.stderr[-2000:]}"
    if kind == "error":
        assert ("study" if case.kind == "study" else "train") in o.stderr, o.stderr   # names the file
    if kind == "ok" and case.kind == "train":
        out = [p for p in (tmp_path / "work" / "symtrain-out").iterdir() if p.name != "precious"]
        s = json.loads((out[0] / "summary.json").read_text())
        assert math.isfinite(s["distance_m"]) and math.isfinite(s["max_tension"]["force_kN"])
    return kind, o


@requires_cc
@pytest.mark.parametrize("case", REPRO, ids=[c.label for c in REPRO])
def test_reproductions_are_clean(case, tmp_path):
    _judge(case, tmp_path)


@requires_cc
@pytest.mark.parametrize("case", SAMPLE, ids=[c.label for c in SAMPLE])
def test_mutation_sample_is_clean(case, tmp_path):
    _judge(case, tmp_path)


@requires_cc
@pytest.mark.parametrize("case", COMMANDS, ids=[c.label for c in COMMANDS])
def test_command_sample_is_clean(case, tmp_path):
    """No traceback, signal, hang, write outside, multi-line error or nonsense result (the
    whole 568 cases: benchmarks/hostile_corpus.py --commands)."""
    kind, o = hostile.judge(case, tmp_path, timeout=120)
    assert kind in hostile.CLEAN, f"{case.label}: {kind}: {o.detail}\n{o.stderr[-2000:]}"


def test_messages_name_the_field_and_the_unit(tmp_path):
    def err(tree):
        with pytest.raises(InputError) as e:
            parse(tree, "t.yaml")
        return str(e.value)
    b = hostile.BASE
    assert "simulation.pressure_plot_times[0]" in err(hostile._set(b, ("simulation", "pressure_plot_times"), ["-1 s"]))
    msg = err(hostile._set(b, ("simulation", "output_step"), "1 ms"))
    assert "simulation.output_step" in msg and ">= 5 ms" in msg and "simulation.step" in msg
    assert "<= 1 min" in err(hostile._set(b, ("train", "consist", 3, "radio_delay"), "2 min"))
    assert "train.consist[1].count" in err(hostile._set(b, ("train", "consist", 1, "count"), True))
    assert "expected an integer" in err(hostile._set(b, ("train", "consist", 1, "count"), 2.0))
    assert "finite" in err(hostile._set(b, ("simulation", "duration"), "1e999 s"))
    assert "unknown key" in err(hostile._set(b, ("manoeuvre", "duration"), "30 s"))
    # a step beyond the output memory: refused before anything runs, with the limit
    assert "GiB" in err(hostile._set(hostile._set(b, ("simulation", "duration"), "1e7 s"),
                                     ("simulation", "output_step"), "5 ms"))


def test_strict_yaml(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text("name: a\ntrain: {}\nname: b\n")
    with pytest.raises(InputError, match="line 3: duplicate key 'name' .first given at line 1"):
        read_yaml(f)
    f.write_text("a: &a [1, *a]\n")
    with pytest.raises(InputError, match="recursive alias"):
        read_yaml(f)
    f.write_text("{true: 1}\n")
    with pytest.raises(InputError, match="a key must be a name"):
        read_yaml(f)
    f.write_bytes("name: caf\u00e9\n".encode("latin-1"))
    with pytest.raises(InputError, match="not UTF-8 text .byte 0xe9 at offset 9"):
        read_yaml(f)
    f.write_bytes("\ufeffname: ok\n".encode("utf-8"))
    assert read_yaml(f) == {"name": "ok"}            # a UTF-8 BOM is fine
    f.write_text("a: &a {x: 1, y: 1}\nb: {<<: *a, y: 2}\n")      # merge keys still work
    assert read_yaml(f) == {"a": {"x": 1, "y": 1}, "b": {"x": 1, "y": 2}}


# ---- generated input: every document either parses to a train or gives an InputError ----

_leaf = st.one_of(st.none(), st.booleans(), st.integers(min_value=-2 ** 70, max_value=2 ** 70),
                  st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                  st.sampled_from(["5 ms", "1e999 s", "-3 km/h", "100 %", "E402B", "Sgmmns", "uic_screw",
                                   "lead", "remote", "0 s", "1e-300 s", "60 s", "dac", "uic_static", "offline"]))
_value = st.recursive(_leaf, lambda c: st.one_of(st.lists(c, max_size=3),
                                                 st.dictionaries(st.text(max_size=8), c, max_size=3)),
                      max_leaves=6)
_PATHS = [p for p in hostile._paths(hostile.BASE) if p]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits=st.lists(st.tuples(st.sampled_from(_PATHS), _value), min_size=1, max_size=3))
def test_generated_trains_parse_or_say_why(edits):
    tree = hostile.BASE
    for path, value in edits:
        try:
            tree = hostile._set(tree, path, value)
        except (KeyError, IndexError, TypeError):
            continue        # an earlier edit removed the path
    try:
        train, _ = parse(tree, "gen.yaml")
    except InputError as err:
        assert str(err).startswith("gen.yaml")
        return
    sim = train.simulation
    assert math.isfinite(sim.duration) and sim.step > 0 and sim.duration / sim.step < 2 ** 31
    assert 1 <= len(train.vehicles) <= 1000


@settings(max_examples=300, deadline=None)
@given(text=st.text(max_size=300))
def test_generated_text_reads_or_says_why(text, tmp_path_factory):
    f = tmp_path_factory.mktemp("gen") / "g.yaml"
    f.write_bytes(text.encode("utf-8", errors="replace"))
    try:
        read_yaml(f)
    except InputError as err:
        assert "g.yaml" in str(err)


# ---- studies: stale rows, failed rows, lost workers, Ctrl-C ----

def _spec(**over):
    from symtrain.studies.study import parse_spec
    d = yaml.safe_load(yaml.safe_dump(hostile.STUDY))
    d["variants"] = {"detailed": {"coupler": "uic_screw"}}
    d["compare"] = []
    d["population"]["size"] = 2
    for k, v in over.items():
        d[k] = v
    return parse_spec(d)


@requires_cc
def test_study_never_mixes_stale_rows(tmp_path):
    from symtrain.studies.study import read_rows, run_study
    out = tmp_path / "s"
    first = run_study(_spec(), out, workers=1, progress=False)
    assert first.ran_now == 2 and first.failed == 0
    same = run_study(_spec(), out, workers=1, progress=False)
    assert same.ran_now == 0 and same.skipped == 2
    changed = run_study(_spec(simulation={"duration": "0.3 s", "output_step": "0.1 s"}), out, workers=1,
                        progress=False)
    assert changed.ran_now == 2 and changed.stale == 2          # re-run, not reused
    rows = read_rows(out)
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    with pytest.raises(InputError, match="population"):         # a changed population is refused
        s = _spec()
        run_study(type(s)(**{**s.__dict__, "size": 3}), out, workers=1, progress=False)


@requires_cc
def test_failed_rows_are_counted_and_retried_on_request(tmp_path):
    from symtrain.studies import study
    out = tmp_path / "s"
    spec = _spec()
    real, real_group = study.run_one, study.run_group
    try:
        study.run_one = _failing          # the cause: a broken run (fork: workers see it)
        study.run_group = _failing_group
        rep = study.run_study(spec, out, workers=1, progress=False)
    finally:
        study.run_one, study.run_group = real, real_group
    assert rep.failed == 2 and not (out / "comparison.json").exists()
    again = study.run_study(spec, out, workers=1, progress=False)
    assert again.ran_now == 0 and again.failed == 2             # counted truthfully
    fixed = study.run_study(spec, out, workers=1, progress=False, retry_failed=True)
    assert fixed.ran_now == 2 and fixed.failed == 0


def _failing_group(group):
    return [_failing(t) for t in group]


def _failing(task):
    from symtrain.studies.study import _died
    row = _died(task, 0)
    row["error"] = "RuntimeError: broken for the test"
    return row


@requires_cc
def test_a_killed_worker_is_replaced_and_its_run_retried(tmp_path):
    import multiprocessing
    from symtrain.studies.study import read_rows, run_study
    killed = []

    def kill_one(row):
        if not killed:
            kids = multiprocessing.active_children()
            if kids:
                os.kill(kids[0].pid, signal.SIGKILL)
                killed.append(kids[0].pid)
    spec = _spec(population={**hostile.STUDY["population"], "size": 4})
    rep = run_study(spec, tmp_path / "k", workers=2, progress=False, on_row=kill_one)
    rows = read_rows(tmp_path / "k")
    assert killed and len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert rep.failed == 0


@requires_cc
def test_workers_die_with_a_killed_client(tmp_path):
    proc, rows = hostile.start_study(tmp_path, stderr=subprocess.DEVNULL)
    os.kill(proc.pid, signal.SIGKILL)            # the client only
    proc.wait()
    t0 = time.monotonic()
    while hostile.alive(proc.pid) and time.monotonic() - t0 < 10:
        time.sleep(0.1)
    assert not hostile.alive(proc.pid)


@requires_cc
def test_ctrl_c_stops_a_study_and_keeps_its_rows(tmp_path):
    proc, rows = hostile.start_study(tmp_path, stderr=subprocess.PIPE)
    os.killpg(proc.pid, signal.SIGINT)          # what a terminal's Ctrl-C does
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and "kept in" in err, err
    kept = len(list(rows.glob("*.json")))
    assert 1 <= kept < 24
    time.sleep(0.5)
    left = hostile.alive(proc.pid)
    assert not left, f"processes left behind: {left}"
    for p in rows.glob("*.json"):                # every kept row is complete
        assert json.loads(p.read_text())["status"] == "ok"


def test_unreachable_scheduler_is_an_input_error(tmp_path):
    from symtrain.studies.study import run_study
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        run_study(_spec(), tmp_path / "d", scheduler="tcp://127.0.0.1:9", progress=False)


def test_study_folder_not_ours_is_refused(tmp_path):
    from symtrain.core.files import NotOurs
    from symtrain.studies.study import run_study
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    with pytest.raises(NotOurs):
        run_study(_spec(), tmp_path / "mine", workers=1, progress=False)
    assert os.listdir(tmp_path / "mine") == ["thesis.tex"]


# ---- the kernel cache ----

def test_sweep_removes_only_its_own_old_build_folders(tmp_path):
    from symtrain.codegen import cache
    old = time.time() - 2 * cache.STALE_SECONDS
    ours = tmp_path / "tmp-123-0123abcd-a1b2c3d4"
    foreign = [tmp_path / "tmp-mine", tmp_path / "tmp-data"]
    for d in [ours] + foreign:
        d.mkdir()
        os.utime(d, (old, old))
    cache.sweep_stale(tmp_path)
    assert not ours.exists() and all(d.exists() for d in foreign)


def test_lock_wait_is_bounded(tmp_path):
    import fcntl
    from symtrain.codegen import cache
    with open(tmp_path / "k.lock", "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        pid = os.fork()
        if pid == 0:    # another process: must give up, not hang
            try:
                with cache.locked(tmp_path / "k.lock", timeout=0.3):
                    os._exit(1)
            except cache.BuildError:
                os._exit(0)
            os._exit(2)
        _, status = os.waitpid(pid, 0)
    assert os.WEXITSTATUS(status) == 0


@requires_cc
def test_read_only_cache_builds_privately(fresh_cache, monkeypatch, capsys):
    from symtrain.codegen import cache
    from symtrain.simulation.simulator import Simulator
    real = cache._build_locked

    def refuse(bundle, key, root, options):
        if root == fresh_cache:
            raise PermissionError(13, "Permission denied")
        return real(bundle, key, root, options)
    monkeypatch.setattr(cache, "_build_locked", refuse)
    train, cat = parse(hostile._set(hostile.BASE, ("simulation", "duration"), "0.2 s"), "t.yaml")
    res = Simulator(train, cat).run()
    assert res.compiled and "not writable" in capsys.readouterr().err
    assert not fresh_cache.exists() or not any(fresh_cache.iterdir())


@requires_cc
def test_progress_calls_and_ctrl_c_during_one_long_run(tmp_path):
    """A run reports its progress from inside the C loop; Ctrl-C during a long run stops it
    within a fraction of a second (exit 130, no traceback, no results folder), not after
    the whole run."""
    import copy
    import sys

    import yaml

    from symtrain import DEFAULT_TRAIN, Simulator, parse
    from symtrain.codegen.kernel import PROGRESS_EVERY
    d = yaml.safe_load(DEFAULT_TRAIN.read_text())
    d["simulation"]["duration"] = "30 s"
    train, cat = parse(copy.deepcopy(d))
    seen = []
    res = Simulator(train, cat).run(progress=seen.append)
    n = res.steps
    assert seen == list(range(PROGRESS_EVERY, n + 1, PROGRESS_EVERY))
    d["simulation"]["duration"] = "3 h"                  # ~2 min of C loop on this machine
    f = tmp_path / "long.yaml"
    f.write_text(yaml.safe_dump(d))
    proc = subprocess.Popen([sys.executable, "-m", "symtrain.cli", "run", str(f), "--out", str(tmp_path / "out")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(8)                                        # parsed, compiled (cached) and in the loop
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 5
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


def test_ctrl_c_swallowed_by_a_solver_still_ends_the_block():
    """IPOPT through CasADi turns Ctrl-C into a failed evaluation and goes on (the route plan
    then started its next round, exit 0): remembered_interrupt raises at the block's end."""
    from symtrain.codegen.entry import remembered_interrupt
    with pytest.raises(KeyboardInterrupt):
        with remembered_interrupt() as interrupted:
            try:                                  # the solver's evaluation, interrupted ...
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(1.0)
            except KeyboardInterrupt:
                pass                              # ... and the solver going on
            assert interrupted()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_output_folder_below_a_file_or_with_an_impossible_name_is_refused_first(tmp_path):
    from symtrain.core.files import NotOurs, check_replaceable
    (tmp_path / "afile").write_text("mine")
    with pytest.raises(NotOurs, match="is a file, not a folder"):
        check_replaceable(tmp_path / "afile" / "sub")
    with pytest.raises(NotOurs, match="not a usable output folder"):
        check_replaceable(tmp_path / ("x" * 300))
    assert (tmp_path / "afile").read_text() == "mine"


def test_single_output_files_and_archives_are_replaced_only_if_symtrain_wrote_them(tmp_path):
    """optimise --out FILE and the FMU: a user's file of that name is never overwritten."""
    import zipfile
    from symtrain.core.files import (ARCHIVE_MARKER, NotOurs, check_replaceable_archive, write_replaced_file)
    mine = tmp_path / "notes.txt"
    mine.write_text("mine")
    with pytest.raises(NotOurs):
        write_replaced_file(mine, "name: x\n")
    assert mine.read_text() == "mine"
    ours = write_replaced_file(tmp_path / "best.yaml", "name: x\n")
    write_replaced_file(ours, "name: y\n")                        # ours: replaced
    assert yaml.safe_load(ours.read_text()) == {"name": "y"}
    fmu = tmp_path / "a.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("x", "user's")
    with pytest.raises(NotOurs):
        check_replaceable_archive(fmu)
    with zipfile.ZipFile(fmu, "w") as z:
        z.comment = ARCHIVE_MARKER
    assert check_replaceable_archive(fmu) == fmu


@pytest.mark.parametrize("name", ["bad\x1b[2Jname", "nul\x00name", "x" * 300])
def test_names_with_control_characters_or_unbounded_are_refused(name, tmp_path, capsys):
    """A name is printed and written into generated files (the FMU's XML): control
    characters (a terminal obeys them; NUL breaks the XML) and 300 characters are refused."""
    from symtrain.cli import main
    d = copy.deepcopy(hostile.BASE)
    d["name"] = name
    f = tmp_path / "t.yaml"
    f.write_text(yaml.safe_dump(d, allow_unicode=True))
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert "name" in err and "\x1b" not in err and "\x00" not in err


def _save_into(target, tag):
    from symtrain.core.files import replaced_folder
    for _ in range(30):
        with replaced_folder(target) as tmp:
            (tmp / "who.txt").write_text(tag)


def test_concurrent_writers_of_one_folder_take_turns_and_leave_nothing_behind(tmp_path):
    """Three processes saving into one result folder at once (it gave 'Directory not empty',
    a false 'not ours' and .old-* copies left behind): each succeeds in turn, the folder
    holds one complete result, nothing else is left beside it."""
    import multiprocessing
    target = tmp_path / "out"
    ctx = multiprocessing.get_context("fork")
    procs = [ctx.Process(target=_save_into, args=(target, f"p{k}")) for k in range(3)]   # 30 saves each
    for p in procs:
        p.start()
    for p in procs:
        p.join(30)
    assert [p.exitcode for p in procs] == [0, 0, 0]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out"]
    assert sorted(x.name for x in target.iterdir()) == [".symtrain", "who.txt"]


def test_a_killed_writers_temporary_folders_are_swept_and_nothing_else(tmp_path):
    from symtrain.core.files import replaced_folder
    dead = subprocess.Popen(["true"])
    dead.wait()                                           # a pid that is gone
    left = [tmp_path / f".out.tmp-{dead.pid}-abc", tmp_path / f".out.old-{dead.pid}-def"]
    kept = [tmp_path / f".out.tmp-{os.getppid()}-ghi",    # a live writer's
            tmp_path / ".out.tmp-mine", tmp_path / ".other.tmp-1-x"]   # not ours by name
    for p in left + kept:
        p.mkdir()
    with replaced_folder(tmp_path / "out") as tmp:
        (tmp / "x").write_text("1")
    assert not any(p.exists() for p in left) and all(p.exists() for p in kept)


def _symtrain(args, cwd, limit_bytes=None, timeout=120):
    """``symtrain <args>`` in a fresh process (optionally no file larger than ``limit_bytes``:
    a write past it fails like on a full disk, EFBIG instead of ENOSPC)."""
    import resource
    import sys

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return subprocess.run([sys.executable, "-m", "symtrain.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, preexec_fn=limit if limit_bytes else None)


@requires_cc
def test_a_disk_that_fills_up_gives_one_line_and_leaves_nothing(tmp_path):
    """Every result file larger than 4 kB fails to write (what a full disk does): one line,
    exit 4, no result folder and no temporary left (it was a traceback)."""
    (tmp_path / "train.yaml").write_bytes(hostile.dump(hostile.BASE))
    before = sorted(p.name for p in tmp_path.iterdir())
    for args in (["run", "train.yaml", "--out", "r"], ["rig", "--coupler", "uic_screw", "--out", "g"]):
        p = _symtrain(args, tmp_path, limit_bytes=4096)
        err = p.stderr.strip().splitlines()
        assert p.returncode == 4 and len(err) == 1 and err[0].startswith("error: the system refused"), p.stderr
        assert "file too large" in err[0]
        assert sorted(p.name for p in tmp_path.iterdir()) == before, args


def test_a_read_only_output_is_refused_before_the_work(tmp_path):
    """A read-only file system (mounted here if this machine lets us) is said at once, in one
    line naming the folder, exit 4: the optimiser used to run first and fail at its write."""
    ro = tmp_path / "ro"
    ro.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(ro)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a read-only file system here")
    try:
        (tmp_path / "train.yaml").write_bytes(hostile.dump(hostile.BASE))
        for args in (["optimise", "train.yaml", "--population", "2", "--iterations", "50", "--out", "ro/best.yaml"],
                     ["drive", "train.yaml", "--out", "ro/d"], ["export", "train.yaml", "--target", "fmu", "--out", "ro"]):
            p = _symtrain(args, tmp_path)
            err = p.stderr.strip().splitlines()
            assert p.returncode == 4 and len(err) == 1 and "read-only file system" in err[0] and "(ro)" in err[0], p.stderr
            assert p.stdout == ""                      # refused before the optimisation or the solve reported
    finally:
        subprocess.run(["umount", str(ro)], capture_output=True)


def test_whatever_a_ctrl_c_becomes_on_its_way_up_ends_in_130(monkeypatch, tmp_path, capsys):
    """CasADi turns a Ctrl-C during code generation into RuntimeError('KeyboardInterrupt'),
    a compiler killed with the process group into a failed build, the C loop into an
    INTERRUPTED stop: each was a traceback or exit 1/3; the command line maps them to 130."""
    import symtrain.cli as cli
    from symtrain.codegen.cache import BuildError
    from symtrain.core.errors import SimulationError

    for err in (RuntimeError("KeyboardInterrupt"), BuildError("cc: killed"), SimulationError("INTERRUPTED (status 8)")):
        def fake(args, err=err):
            from symtrain.codegen.entry import INTERRUPTED
            INTERRUPTED.set()                      # what symtrain's handlers record
            raise err
        monkeypatch.setattr(cli, "cmd_check", fake)
        assert cli.main(["check", "x.yaml"]) == 130
        assert capsys.readouterr().err.strip() == "interrupted"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler      # restored


def test_an_interrupted_write_leaves_no_folder_it_made(tmp_path):
    """The output's parent folders made for a write are removed again when the write fails
    (bench_ctrl_c: an interrupted FMU export left its empty 'gen/')."""
    from symtrain.core.files import replaced_folder
    (tmp_path / "keep").mkdir()
    with pytest.raises(KeyboardInterrupt):
        with replaced_folder(tmp_path / "keep" / "a" / "b" / "out"):
            raise KeyboardInterrupt
    assert [p.name for p in tmp_path.iterdir()] == ["keep"] and list((tmp_path / "keep").iterdir()) == []


@requires_cc
def test_a_study_on_a_disk_that_fills_up_keeps_its_rows_and_resumes(tmp_path):
    """The study's figure cannot be written (every file over 4 kB fails, as on a full disk):
    one line, exit 4, no temporary or half file left; the rows already written are kept
    and the next run only finishes the summary (no run again)."""
    (tmp_path / "study.yaml").write_bytes(hostile.dump(hostile.STUDY))
    args = ["study", "study.yaml", "--workers", "1", "--no-progress", "--out", "st"]
    assert _symtrain(args[:-1] + ["warm"], tmp_path).returncode == 0      # its kernels in the cache
    p = _symtrain(args, tmp_path, limit_bytes=4096)
    err = p.stderr.strip().splitlines()
    assert p.returncode == 4 and len(err) == 1 and "file too large" in err[0], p.stderr
    names = sorted(q.name for q in (tmp_path / "st").iterdir())
    assert not any(n.startswith(".") and n != ".symtrain" for n in names), names
    assert "fig8_box.png" not in names and len(list((tmp_path / "st" / "rows").glob("*.json"))) == 2
    p = _symtrain(args, tmp_path)
    assert p.returncode == 0 and "0 now, 2 already done" in p.stdout, p.stdout + p.stderr
