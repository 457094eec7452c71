"""Compiled kernel: equals the VM, content-addressed cache, parallel safety, prefixes."""
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from symtrain.codegen import cache
from symtrain.codegen.kernel import Kernel
from symtrain.core.options import Backend, CompileOptions, Smoothing
from symtrain.model import model_for, pack
from symtrain.simulation.simulator import Simulator, loop_of

from conftest import requires_cc
from factories import build, train_dict

pytestmark = requires_cc

CONSIST = [{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "80 %", "count": 3},
           {"type": "E402B", "role": "remote", "radio_delay": "20 ms"}, {"type": "Sgmmns", "payload": "10 %"}]
START = {"kind": "start", "acceleration": "0.1 m/s2"}


def kernel_key(structure, options):
    """The cache key of a structure's train kernel (a hash of its generated code)."""
    return loop_of(model_for(structure)).bundle.key(options)


def kernel(train, laws: bool = False):
    """The train's kernel: CasADi's scalar step (``laws``: the one-train lane kernel)."""
    return Kernel(loop_of(model_for(train.structure())), laws=laws)


def small(**kw):
    sim = kw.pop("simulation", {"step": "5 ms", "duration": "1 s", "output_step": "5 ms"})
    return train_dict(kw.pop("consist", CONSIST), manoeuvre=kw.pop("manoeuvre", START), simulation=sim, **kw)


def test_compiled_equals_vm():
    d = small(coupler="uic_screw", manoeuvre={"kind": "custom", "profile": [
        {"t": "0 s", "command": 0}, {"t": "0.1 s", "command": 0.8}]},
        simulation={"step": "5 ms", "duration": "1 s", "output_step": "5 ms"})
    d["train"]["couplers"] = {2: "dac", 3: "uic_static"}
    train, cat = build(d)
    a = Simulator(train, cat, backend=Backend.COMPILED).run()
    b = Simulator(train, cat, backend=Backend.VM).run()
    assert a.compiled and not b.compiled
    for name in a.data:
        scale = max(np.max(np.abs(b[name])), 1e-300)
        assert np.max(np.abs(a[name] - b[name])) <= 1e-12 * scale, name
    assert np.allclose(a.ext, b.ext, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("weights", [(1.0, 0.0), (0.5 / 20e3, 0.5 / 5e3)])
def test_a_bound_stops_the_run_at_the_step_it_is_reached(weights):
    """``bound = (w_t, w_c, T0, C0, J)``: the run stops after the first step whose coupler
    forces bring w_t max(T0, max tension) + w_c max(C0, max compression) to J (an
    optimiser's candidate that can no longer win), the same step compiled and in the VM,
    with the forces so far; found here by hand from the complete run's records (every
    step's forces)."""
    d = small(coupler="uic_screw", manoeuvre={"kind": "custom", "profile": [
        {"t": "0 s", "command": 0}, {"t": "0.1 s", "command": 0.8}]},
        simulation={"step": "5 ms", "duration": "1 s", "output_step": "5 ms"})
    train, cat = build(d)
    sim = Simulator(train, cat)
    full = sim.run()
    F = full["F"][:-1]                        # the forces of steps 0 .. n-1 (records at their start)
    T0, C0 = 1e3, 2e3                         # forces of "earlier manoeuvres"
    score = (weights[0] * np.maximum(T0, np.maximum.accumulate(F.max(axis=1)))
             + weights[1] * np.maximum(C0, np.maximum.accumulate((-F).max(axis=1))))
    J = 0.5 * (score[0] + score[-1])
    k = int(np.argmax(score >= J))
    assert 0 < k < len(F) - 1
    for backend in (Backend.COMPILED, Backend.VM):
        r = Simulator(train, cat, backend=backend).run(bound=(*weights, T0, C0, J))
        assert r.meta["bound_reached"] and r.steps == k + 1, backend
        assert r.ext[:, 0].max() == pytest.approx(F[:k + 1].max(), rel=1e-12)
        assert -r.ext[:, 2].min() == pytest.approx((-F[:k + 1]).max(), rel=1e-12)
    never = sim.run(bound=(*weights, T0, C0, np.inf))
    assert "bound_reached" not in never.meta and never.steps == full.steps
    with pytest.raises(ValueError, match="bound"):
        sim.run(bound=(-1.0, 0.0, 0.0, 0.0, 1.0))


def test_radio_delay_is_exact():
    # command steps to 0.5 at t = 0.2 s; the remote locomotive follows exactly 20 ms later
    d = small(manoeuvre={"kind": "custom", "profile": [{"t": "0 s", "command": 0}, {"t": "0.2 s", "command": 0},
                                                        {"t": "0.201 s", "command": 0.5}]},
              simulation={"step": "1 ms", "duration": "0.4 s", "output_step": "1 ms"})
    res = Simulator(*build(d)).run()
    lead_on = res.t[np.nonzero(res["F_dem"][:, 0] > 0)[0][0]]
    remote_on = res.t[np.nonzero(res["F_dem"][:, 1] > 0)[0][0]]
    assert remote_on - lead_on == pytest.approx(0.020, abs=1e-9)


@pytest.mark.parametrize("laws", [False, True])
def test_cache_miss_then_hit(fresh_cache, laws):
    train, cat = build(small())
    k1 = kernel(train, laws)
    assert k1.compiled_now and k1.library.path.exists()
    manifest = json.loads((k1.folder / "manifest.json").read_text())
    assert manifest["key"] == k1.key and manifest["casadi"] == ca.__version__
    cache._LOADED.clear()                          # as a new process would
    k2 = kernel(train, laws)
    assert not k2.compiled_now and k2.key == k1.key
    assert not any(p.name.startswith("tmp-") for p in fresh_cache.iterdir())


def test_runtime_data_does_not_change_the_kernel():
    a, _ = build(small())
    moved = [dict(CONSIST[0]), {"type": "Sgmmns", "payload": "20 %"},
             {"type": "E402B", "role": "remote", "radio_delay": "20 ms"},
             {"type": "Sgmmns", "payload": "95 %", "count": 3}]
    heavier = dict(small(consist=moved))
    heavier["coupler_types"] = {"stiff": {"base": "uic_screw", "params": {"buffer_stiffness": "3 MN/m"}}}
    heavier["train"]["coupler"] = "stiff"
    b, _ = build(heavier)
    assert a.structure() == b.structure()
    assert kernel_key(a.structure(), CompileOptions()) == kernel_key(b.structure(), CompileOptions())


def test_structure_changes_the_kernel():
    a, _ = build(small())
    base = kernel_key(a.structure(), CompileOptions())
    for st in (dataclasses.replace(a.structure(), scheme="heun"),
               dataclasses.replace(a.structure(), smoothing=Smoothing(enabled=True)),
               dataclasses.replace(a.structure(), couplers=("dac",) + a.structure().couplers[1:])):
        assert kernel_key(st, CompileOptions()) != base
    assert kernel_key(a.structure(), CompileOptions(flags=("-O3", "-fPIC", "-shared"))) != base


def test_population_reuses_one_compiled_kernel(fresh_cache):
    before = cache.builds()
    results = []
    for payload in ("10 %", "50 %", "90 %"):
        consist = [dict(CONSIST[0]), {"type": "Sgmmns", "payload": payload, "count": 3},
                   dict(CONSIST[2]), {"type": "Sgmmns", "payload": "10 %"}]
        sim = Simulator(*build(small(consist=consist)))
        results.append(sim.run().max_tension.max())
    assert cache.builds() - before == 1
    assert len(set(results)) == 3           # the data did reach the kernel


@pytest.mark.parametrize("laws", [False, True])
def test_exported_symbols_are_prefixed(fresh_cache, laws):
    train, _ = build(small())
    k = kernel(train, laws)
    out = subprocess.run(["nm", "-D", "--defined-only", str(k.library.path)],
                         capture_output=True, text=True, check=True).stdout
    names = [line.split()[-1] for line in out.splitlines() if line.strip()]
    exported = [n for n in names if not n.startswith("_")]
    assert k.library.prefix + ("run_batch" if laws else "run") in exported
    assert all(n.startswith(k.library.prefix) for n in exported), exported


_BUILD = """
import sys
sys.path.insert(0, {tests!r})
from factories import build, train_dict
from test_codegen import kernel, small
train, _ = build(small())
k = kernel(train)
print(int(k.compiled_now))
"""


def test_parallel_builds_compile_once(fresh_cache):
    env = dict(os.environ, SYMTRAIN_CACHE=str(fresh_cache))
    code = _BUILD.format(tests=str(Path(__file__).parent))
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(3)]
    outs = [p.communicate(timeout=300)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert sorted(outs) == ["0", "0", "1"]           # one built, the others waited and loaded
    assert [p.name for p in fresh_cache.iterdir() if p.is_dir()] == [next(
        p.name for p in fresh_cache.iterdir() if p.is_dir())]


def test_missing_compiler_falls_back_to_vm_with_warning(fresh_cache):
    train, cat = build(small(simulation={"step": "5 ms", "duration": "0.05 s", "output_step": "5 ms"}))
    with pytest.warns(RuntimeWarning, match="falling back to the CasADi VM"):
        sim = Simulator(train, cat, options=CompileOptions(compiler="no-such-cc"))
    res = sim.run()
    assert not res.compiled and res.steps == 10


def test_sensitivity_matches_finite_differences():
    """d S_next / d P by CasADi AD through the step == central differences (smooth model)."""
    d = small(simulation={"step": "5 ms", "duration": "1 s", "output_step": "5 ms", "smoothing": True})
    train, cat = build(d)
    model = model_for(train.structure())
    S, P = pack(model, train, cat)
    S = S.copy()
    S[model.states.blocks["v"].slice()] = np.linspace(2.0, 2.1, model.N)
    # couplers 30 mm into their buffers, away from the contact point, where the smooth
    # Heaviside (width 0.1 mm) is too steep for finite differences
    gap = model.params.unpack(P, "gap0")
    S[model.states.blocks["x"].slice()] = -np.concatenate([[0.0], np.cumsum(gap - 0.03)])
    f = model.step
    Pm = ca.MX.sym("P", P.size)
    J = ca.Function("J", [Pm], [ca.jacobian(f(S=S, P=Pm, t=1.0, h=0.005, u_del=0.3)["S_next"], Pm)])(P).full()
    from symtrain.components.coupler import BufferScrewCoupler
    from symtrain.components.vehicle import Vehicle
    veh, cp = model.params.blocks["veh"], model.params.blocks["cp_uic_screw"]
    nv, nc = len(Vehicle.RUNTIME), len(BufferScrewCoupler.RUNTIME)
    picks = [veh.offset + 2 * nv + Vehicle.RUNTIME.index("inv_m_eq"),
             veh.offset + 2 * nv + Vehicle.RUNTIME.index("m"),
             veh.offset + 1 * nv + Vehicle.RUNTIME.index("B_run"),
             cp.offset + 1 * nc + BufferScrewCoupler.RUNTIME.index("k_s"),
             cp.offset + 0 * nc + BufferScrewCoupler.RUNTIME.index("dk2"),
             cp.offset + 2 * nc + BufferScrewCoupler.RUNTIME.index("F_p")]
    checked = 0
    for j in picks:
        eps = 1e-4 * abs(P[j])   # smooth model: truncation ~1e-8, above the roundoff of x ~ 1e3 m
        Pp, Pn = P.copy(), P.copy()
        Pp[j] += eps
        Pn[j] -= eps
        fd = (np.array(f(S=S, P=Pp, t=1.0, h=0.005, u_del=0.3)["S_next"]).ravel()
              - np.array(f(S=S, P=Pn, t=1.0, h=0.005, u_del=0.3)["S_next"]).ravel()) / (2 * eps)
        scale = np.max(np.abs(J[:, j]))
        if scale == 0:
            continue
        bad = np.argmax(np.abs(J[:, j] - fd))
        # central differences carry ~1e-4 relative error here (roundoff of states ~1e3 m
        # against tiny parameter effects); a wrong derivative is off by O(1)
        assert np.max(np.abs(J[:, j] - fd)) < 1e-3 * scale, (j, bad, J[bad, j], fd[bad])
        checked += 1
    assert checked >= 4


def test_coupled_brake_kernel_does_not_depend_on_the_step():
    """The train step is data even with the pneumatics in the kernel (same substep count)."""
    trains = []
    for step in ("5 ms", "4 ms"):
        d = small(simulation={"step": step, "duration": "1 s"})
        d["brake"] = {"model": "coupled"}
        trains.append(build(d)[0])
    a, b = trains
    assert a.structure().pneumatic is not None
    assert a.structure() == b.structure()


def test_smoothing_selectable_per_component():
    d = small()
    d["simulation"]["smoothing"] = ["coupler"]
    train, _ = build(d)
    m = model_for(train.structure())
    assert m.laws["coupler"].smooth and not m.laws["vehicle"].smooth and not m.laws["locomotive"].smooth
    assert kernel_key(train.structure(), CompileOptions()) != kernel_key(build(small())[0].structure(), CompileOptions())
    d["simulation"]["smoothing"] = ["wheels"]
    from symtrain.core.errors import InputError
    with pytest.raises(InputError, match="simulation.smoothing"):
        build(d)


@pytest.mark.skipif(__import__("shutil").which("make") is None, reason="no make")
def test_standalone_export_builds_and_matches(tmp_path):
    from symtrain.simulation.export import export
    d = small(simulation={"step": "5 ms", "duration": "2 s", "output_step": "0.1 s"})
    train, cat = build(d)
    folder = export(train, cat, tmp_path)
    assert {"symtrain_kernel.h", "symtrain_loop.h", "runner.c", "main.c", "Makefile", "S0.bin", "P.bin", "layout.json"} <= \
        {p.name for p in folder.iterdir()}
    subprocess.run(["make", "-s"], cwd=folder, check=True, capture_output=True)
    out = subprocess.run(["./run", "2"], cwd=folder, check=True, capture_output=True, text=True).stdout
    got = dict(line.split()[:2] for line in out.splitlines())
    res = Simulator(train, cat).run()
    assert float(got["max_tension_N"]) == pytest.approx(res.max_tension.max(), rel=1e-9)
    assert float(got["max_compression_N"]) == pytest.approx(res.max_compression.max(), rel=1e-9)


@pytest.mark.skipif(__import__("shutil").which("make") is None, reason="no make")
def test_standalone_export_carries_the_offline_brake_series(tmp_path):
    from symtrain.simulation.export import export
    d = small(manoeuvre={"kind": "emergency_brake", "initial_speed": "30 km/h"},
              simulation={"step": "5 ms", "duration": "6 s", "output_step": "0.1 s"})
    d["brake"] = {"model": "offline"}
    train, cat = build(d)
    folder = export(train, cat, tmp_path)
    assert (folder / "series.bin").exists()
    subprocess.run(["make", "-s"], cwd=folder, check=True, capture_output=True)
    out = subprocess.run(["./run", "6"], cwd=folder, check=True, capture_output=True, text=True).stdout
    got = dict(line.split()[:2] for line in out.splitlines())
    res = Simulator(train, cat).run()
    assert res.max_compression.max() > 2e3          # the brakes did apply (3.6 kN; 0 without them)
    assert float(got["max_compression_N"]) == pytest.approx(res.max_compression.max(), rel=1e-9)
    assert float(got["max_tension_N"]) == pytest.approx(res.max_tension.max(), rel=1e-9, abs=1e-6)


def test_remote_with_zero_radio_delay_follows_the_lead_at_once():
    """A radio-remote locomotive with a 0 s delay takes the lead's command in the same step
    (it used to get no command at all: the delay line has no zero-length form)."""
    consist = [{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "50 %", "count": 3},
               {"type": "E402B", "role": "remote", "radio_delay": "0 s"}]
    d = small(consist=consist, manoeuvre={"kind": "custom", "profile": [{"t": "0 s", "command": 0},
                                                                        {"t": "0.1 s", "command": 0.5}]},
              simulation={"step": "5 ms", "duration": "0.5 s", "output_step": "5 ms"})
    res = Simulator(*build(d)).run()
    assert res["F_dem"][-1, 1] > 0
    assert np.allclose(res["F_dem"][:, 1], res["F_dem"][:, 0], rtol=1e-9, atol=1e-6)


def test_trimmed_stage_functions_equal_the_full_ones():
    """A component Function cut to the parameter rows it reads gives the same outputs as the
    full one for any values of the rows it dropped (which it then provably ignores)."""
    from symtrain.components import COUPLERS
    from symtrain.components._law import Law
    from symtrain.components.vehicle import Vehicle
    from symtrain.model.tables import trimmed
    rng = np.random.default_rng(3)
    law = Law(Smoothing(enabled=True, width=1e-4))
    cut = 0
    for f in (Vehicle.function(law), Vehicle.slow(law, 8, 4), COUPLERS["uic_screw"].function(law),
              COUPLERS["dac"].function(law), COUPLERS["uic_screw"].projection(law)):
        g, rows = trimmed(f)
        cut += len(rows) < f.size1_in("p")
        args = [rng.uniform(0.5, 2.0, f.sparsity_in(i).shape) for i in range(f.n_in())]
        ip = f.index_in("p")
        other = [a.copy() for a in args]
        other[ip][[i for i in range(f.size1_in("p")) if i not in rows]] = 7.0
        short = list(args)
        short[ip] = args[ip][rows]
        for a, b, c in zip(f.call(args), f.call(other), g.call(short)):
            assert np.array_equal(np.array(a), np.array(c)) and np.array_equal(np.array(b), np.array(c))
    assert cut >= 2          # the vehicle stage reads 3 of its 26 rows, the projection 8 of 20


def test_a_lane_kernel_that_does_not_compile_falls_back_to_the_scalar_step(fresh_cache, monkeypatch):
    """(a compiler without GCC's vector extensions): a warning, then CasADi's scalar step."""
    import symtrain.codegen.kernel as kmod

    tried = []

    def refuse(*_a, **_k):
        tried.append(1)
        raise cache.BuildError("batched train kernel: C compilation failed (cc ...):\nerror: vector_size")
    monkeypatch.setattr(kmod, "BatchKernel", refuse)
    monkeypatch.setattr(kmod, "_LANES_REFUSED", set())      # (the refusal is remembered per process)
    train, cat = build(small())
    with pytest.warns(RuntimeWarning, match="lane kernel did not compile"):
        sim = Simulator(train, cat)
    assert sim.kernel.lanes is None and not sim.kernel.laws
    res = sim.run()
    assert res.meta["kernel"] == kernel_key(train.structure(), CompileOptions())[:16]
    again = Simulator(train, cat)                          # not tried again, no second warning
    assert tried == [1] and again.kernel.lanes is None and again.kernel.key == sim.kernel.key
    monkeypatch.undo()
    assert np.array_equal(res.ext, Simulator(train, cat).run().ext)


def test_a_lock_timeout_is_not_taken_for_a_compiler_refusal(fresh_cache, monkeypatch):
    import symtrain.codegen.kernel as kmod

    def busy(*_a, **_k):
        raise cache.BuildTimeout("waited 600 s for ...: another process is still building this kernel")
    monkeypatch.setattr(kmod, "BatchKernel", busy)
    monkeypatch.setattr(kmod, "_LANES_REFUSED", set())
    train, cat = build(small())
    with pytest.raises(cache.BuildTimeout):
        Simulator(train, cat)
    assert not kmod._LANES_REFUSED


@pytest.mark.parametrize("laws", [False, True])
def test_a_lazy_kernel_names_what_it_will_run(fresh_cache, laws):
    """The key before the build (the run's ``meta["kernel"]`` of a lazy simulator) is the
    built library's; the cache entry holds no object files."""
    train, _ = build(small())
    k = Kernel(loop_of(model_for(train.structure())), eager=False, laws=laws)
    before = k.key
    k._build()
    assert k.key == before == k.library.key
    assert not list(k.folder.glob("*.o"))
    manifest = json.loads((k.folder / "manifest.json").read_text())
    units = len(list(k.folder.glob("*.c")))                  # (4 with the laws, 2 without)
    assert units == (4 if laws else 2) and len(manifest["compile"]) == units
