"""The house rules: stage imports flow one way, kernel identity is what is compiled, a bad
cache entry is rebuilt, and a new coupler kind is added from outside the package."""
import ast
import json
import math
import pathlib
import shutil

import casadi as ca
import numpy as np
import pytest
import yaml

import symtrain
from symtrain.codegen import cache
from symtrain.codegen.cache import Bundle
from symtrain.codegen.kernel import RUNNER, Kernel
from symtrain.components import COUPLERS, Coupler, Param, register_coupler
from symtrain.components.base import positive, vector
from symtrain.components.coupler import BufferScrewCoupler
from symtrain.core.options import Backend, CompileOptions
from symtrain.components.vehicle import Vehicle
from symtrain.model import Model, model_for, pack
from symtrain.simulation.simulator import Simulator, loop_of

from conftest import requires_cc
from factories import NO_RESISTANCE, build, train_dict

PKG = pathlib.Path(symtrain.__file__).parent
# each stage may import only from the stages before it (codegen knows no train: core only)
ALLOWED = {
    "core": set(),
    "components": {"core"},
    "input": {"core", "components"},
    "codegen": {"core"},
    "model": {"core", "components", "input"},
    "simulation": {"core", "components", "input", "model", "codegen"},
    "ocp": {"core", "components", "input", "model", "codegen", "simulation"},
    "studies": {"core", "components", "input", "model", "codegen", "simulation"},
}


def _imports(path: pathlib.Path):
    """(module imported, inside a function?) for every symtrain import of a file."""
    tree = ast.parse(path.read_text())
    found = []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    raise AssertionError(f"{path}: relative import (use absolute symtrain.* imports)")
                if child.module and child.module.split(".")[0] == "symtrain":
                    found.append((child.module, in_function))
            elif isinstance(child, ast.Import):
                found.extend((a.name, in_function) for a in child.names if a.name.split(".")[0] == "symtrain")
            visit(child, inner)
    visit(tree, False)
    return found


def test_stage_imports_flow_one_way():
    seen = set()
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).parts
        if len(rel) == 1:       # symtrain/__init__.py and cli.py sit above every stage
            continue
        stage = rel[0]
        assert stage in ALLOWED, f"{path}: not in a stage package"
        seen.add(stage)
        for mod, in_function in _imports(path):
            parts = mod.split(".")
            target = parts[1] if len(parts) > 1 else ""
            assert target in ALLOWED, f"{path}: imports {mod}, which is not a stage"
            assert target == stage or target in ALLOWED[stage], f"{path}: {stage} may not import {mod}"
            assert not in_function or target != stage, f"{path}: in-function import of {mod}"
    assert seen == set(ALLOWED)


def test_every_stage_says_its_role():
    for stage in ALLOWED:
        doc = ast.get_docstring(ast.parse((PKG / stage / "__init__.py").read_text()))
        assert doc and len(doc) > 40, stage


# ----------------------------------------------------------------- kernel identity
SMALL = train_dict([{"type": "E402B", "role": "lead"}, {"type": "Sgmmns", "payload": "50 %", "count": 3}],
                   manoeuvre={"kind": "start", "acceleration": "0.1 m/s2"},
                   simulation={"step": "5 ms", "duration": "0.5 s", "output_step": "50 ms"})


def _key(model, options=CompileOptions()):
    return loop_of(model).bundle.key(options)


def test_key_changes_with_the_code_of_a_law(monkeypatch):
    train, _ = build(SMALL)
    st = train.structure()
    base = _key(Model(st))
    assert _key(Model(st)) == base            # deterministic: same code, same key
    original = BufferScrewCoupler.function.__func__

    def stiffer(cls, law):                    # an edit of the law's code: 1 % more spring
        f = original(cls, law)
        d, dd, s, p = (ca.SX.sym(n, f.sparsity_in(i)) for i, n in enumerate(f.name_in()))
        F, sd = f(d, dd, s, p)
        return ca.Function(f.name(), [d, dd, s, p], [1.01 * F, sd], f.name_in(), f.name_out())
    monkeypatch.setattr(BufferScrewCoupler, "function", classmethod(stiffer))
    assert _key(Model(st)) != base


def test_key_changes_with_the_loop_source_and_flags(tmp_path):
    spec = loop_of(model_for(build(SMALL)[0].structure()))
    base = spec.bundle.key(CompileOptions())
    edited = tmp_path / "runner.c"
    edited.write_text(RUNNER.read_text() + "\n/* an edit */\n")
    b = spec.bundle
    other = Bundle(b.label, b.functions, (edited,), b.header, b.header_name, b.exports)
    assert other.key(CompileOptions()) != base
    assert b.key(CompileOptions(flags=CompileOptions().flags + ("-O3",))) != base


def test_key_ignores_runtime_data():
    a, _ = build(SMALL)
    heavier = yaml.safe_load(yaml.safe_dump(SMALL))
    heavier["train"]["consist"][1]["payload"] = "95 %"
    heavier["coupler_types"] = {"stiff": {"base": "uic_screw", "params": {"buffer_stiffness": "3 MN/m"}}}
    heavier["train"]["coupler"] = "stiff"
    b, _ = build(heavier)
    assert _key(Model(a.structure())) == _key(Model(b.structure()))


# ----------------------------------------------------------------- corrupt cache entries
def _fresh_kernel(train):
    cache._LOADED.clear()                      # as a new process would
    return Kernel(loop_of(model_for(train.structure())), laws=False)     # the entry built below


def _entry_built_elsewhere(train):
    """Build a cache entry as another process would, without mapping it into this one (a
    library mapped here and then damaged in place would fault this process, not test it)."""
    bundle = loop_of(model_for(train.structure())).bundle
    key = bundle.key(CompileOptions())
    folder = cache.cache_dir() / key[:24]
    cache.cache_dir().mkdir(parents=True, exist_ok=True)
    cache._build(bundle, key, folder, CompileOptions())
    info = __import__("json").loads((folder / "manifest.json").read_text())
    return folder / info["library"], folder


def _corrupt_and_reload(fresh_cache, capfd, damage):
    train, cat = build(SMALL)
    reference = Simulator(train, cat, backend=Backend.VM).run()
    so, folder = _entry_built_elsewhere(train)
    damage(so, folder)
    capfd.readouterr()
    k2 = _fresh_kernel(train)
    err = capfd.readouterr().err.strip().splitlines()
    assert k2.compiled_now, "a bad entry must be rebuilt"
    assert len(err) == 1 and "removing and rebuilding" in err[0] and "Traceback" not in err[0], err
    again = Simulator(train, cat).run()
    assert again.compiled and np.allclose(again.ext, reference.ext, rtol=1e-12, atol=1e-6)
    return err[0]


@requires_cc
def test_truncated_library_is_rebuilt(fresh_cache, capfd):
    def half(so, _):
        data = so.read_bytes()
        so.write_bytes(data[:len(data) // 2])
    assert "corrupt" in _corrupt_and_reload(fresh_cache, capfd, half)


@requires_cc
def test_garbage_library_is_rebuilt(fresh_cache, capfd):
    assert "corrupt" in _corrupt_and_reload(fresh_cache, capfd, lambda so, _: so.write_bytes(b"\x7fELF garbage" * 100))


@requires_cc
def test_unloadable_library_with_matching_manifest_is_rebuilt(fresh_cache, capfd):
    """Even a manifest that agrees with the file does not save a library that cannot load."""
    import hashlib
    import json

    def forge(so, folder):
        data = b"not a shared object" * 50
        so.write_bytes(data)
        man = json.loads((folder / "manifest.json").read_text())
        man.update(sha256=hashlib.sha256(data).hexdigest(), size=len(data))
        (folder / "manifest.json").write_text(json.dumps(man))
    assert "does not load" in _corrupt_and_reload(fresh_cache, capfd, forge)


@requires_cc
def test_foreign_library_is_rebuilt(fresh_cache, capfd):
    """Another structure's entry (library and manifest) copied over this key's entry."""
    other = yaml.safe_load(yaml.safe_dump(SMALL))
    other["train"]["consist"][1]["count"] = 5
    _, other_folder = _entry_built_elsewhere(build(other)[0])

    def replace_with_foreign(so, folder):
        shutil.rmtree(folder)
        shutil.copytree(other_folder, folder)
    assert "another key" in _corrupt_and_reload(fresh_cache, capfd, replace_with_foreign)


@requires_cc
def test_foreign_library_under_this_manifest_is_rebuilt(fresh_cache, capfd):
    other = yaml.safe_load(yaml.safe_dump(SMALL))
    other["train"]["consist"][1]["count"] = 6
    other_so, _ = _entry_built_elsewhere(build(other)[0])
    assert "corrupt" in _corrupt_and_reload(fresh_cache, capfd, lambda so, _: shutil.copy(other_so, so))


# ----------------------------------------------------------------- a coupler from outside
class LinearCoupler(Coupler):
    """Linear spring-damper with free play g:  F = k y + c y' for |delta| > g, y = delta -+ g."""

    KIND = "linear_test"
    PARAMS = (positive("stiffness", "stiffness", "k"), Param("damping", "damping", "c"),
              Param("slack", "length", "g: total free play"))
    RUNTIME = ("k", "c", "g")
    STATES = ()

    @classmethod
    def pack(cls, phys):
        return vector(cls.RUNTIME, {"k": phys["stiffness"], "c": phys["damping"], "g": phys["slack"]})

    @classmethod
    def function(cls, law):
        delta, ddelta, s, p = ca.SX.sym("delta"), ca.SX.sym("ddelta"), ca.SX.sym("s", 0), ca.SX.sym("p", 3)
        k, c, g = p[0], p[1], p[2]
        y = law.ramp(delta - g) - law.ramp(-delta - g)
        engaged = law.step(delta - g) + law.step(-delta - g)
        F = k * y + c * ddelta * engaged
        return ca.Function(cls.KIND, [delta, ddelta, s, p], [F, ca.SX(0, 1)],
                           ["delta", "ddelta", "s", "p"], ["F", "s_dot"])


def _two_masses(folder, kind: str, params: dict, duration: str) -> None:
    """``folder/train.yaml``: two free masses (the front one at 1 m/s) joined by a coupler
    type ``spring`` of ``kind`` with ``params``, from a catalogue folder ``folder/cat``."""
    (folder / "cat").mkdir()
    (folder / "cat" / "couplers.yaml").write_text(yaml.safe_dump({"spring": {"kind": kind, "params": {
        k: {"value": v, "source": "test"} for k, v in params.items()}}}))
    d = train_dict([{"type": "Free", "payload": "50 %", "speed": "1 m/s"}, {"type": "Free", "payload": "50 %"}],
                   vehicle_types={"Free": {"base": "Sgmmns", "params": dict(NO_RESISTANCE)}}, coupler="spring",
                   simulation={"step": "1 ms", "duration": duration, "output_step": "1 ms"})
    d["catalogue"] = ["cat"]
    (folder / "train.yaml").write_text(yaml.safe_dump(d))


@requires_cc
def test_add_a_coupler_kind_from_outside(tmp_path, monkeypatch):
    """docs/developing.md, 'Adding a coupler': a class, register_coupler, catalogue data."""
    monkeypatch.setitem(COUPLERS, LinearCoupler.KIND, LinearCoupler)   # undone after the test
    register_coupler(LinearCoupler)
    _two_masses(tmp_path, "linear_test", {"stiffness": "10 MN/m", "damping": "0 kN.s/m", "slack": "0 mm"}, "1 s")
    train, cat = symtrain.load(tmp_path / "train.yaml")
    assert train.couplers[0].kind == "linear_test"
    res = Simulator(train, cat).run()
    # two free masses, the front one at 1 m/s: tension peak v0 sqrt(k mu), half period pi sqrt(mu/k)
    model = model_for(train.structure())
    veh = model.params.unpack(pack(model, train, cat)[1], "veh").reshape(2, len(Vehicle.RUNTIME))
    m_eq = 1.0 / veh[:, Vehicle.RUNTIME.index("inv_m_eq")]
    mu = m_eq[0] * m_eq[1] / (m_eq[0] + m_eq[1])
    k = 10e6
    assert res.max_tension.max() == pytest.approx(1.0 * math.sqrt(k * mu), rel=2e-3)
    assert res.ext[0, 1] == pytest.approx(0.5 * math.pi * math.sqrt(mu / k), abs=2e-3)
    # the coupler's force is its law at the recorded deflections
    assert np.allclose(res["F"][:, 0], k * res["delta"][:, 0], rtol=1e-9, atol=1e-3)


_PLUGIN = '''
import casadi as ca
from symtrain.components.base import Coupler, Param, positive, register_coupler, vector


@register_coupler
class PluginSpring(Coupler):
    """F = k delta (both ways, no play)."""
    KIND = "plugin_spring"
    PARAMS = (positive("stiffness", "stiffness", "k"),)
    RUNTIME = ("k",)
    STATES = ()

    @classmethod
    def pack(cls, phys):
        return vector(cls.RUNTIME, {"k": phys["stiffness"]})

    @classmethod
    def function(cls, law):
        d, dd, s, p = ca.SX.sym("delta"), ca.SX.sym("ddelta"), ca.SX.sym("s", 0), ca.SX.sym("p", 1)
        return ca.Function(cls.KIND, [d, dd, s, p], [p[0] * d, ca.SX(0, 1)], ["delta", "ddelta", "s", "p"],
                           [OUT, "s_dot"])
'''


@requires_cc
@pytest.mark.parametrize("out_name", ["F", "force"])
def test_a_plugins_coupler_reaches_the_command_line(out_name, tmp_path):
    """An installed package's entry point (group symtrain.plugins) registers a coupler kind:
    `symtrain check` and `run` accept a train file using it (they refused the kind); a law
    whose output is misnamed is refused in one line naming the class and the expected names
    (it was a bare KeyError 'F')."""
    import subprocess
    import sys
    site = tmp_path / "site"
    (site / "myplug-0.1.dist-info").mkdir(parents=True)
    (site / "myplug.py").write_text(_PLUGIN.replace("OUT", repr(out_name)))
    (site / "myplug-0.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: myplug\nVersion: 0.1\n")
    (site / "myplug-0.1.dist-info" / "entry_points.txt").write_text("[symtrain.plugins]\nmyplug = myplug\n")
    _two_masses(tmp_path, "plugin_spring", {"stiffness": "10 MN/m"}, "0.5 s")
    env = {**__import__("os").environ, "PYTHONPATH": str(site)}

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "symtrain.cli", *args], cwd=tmp_path, env=env,
                              capture_output=True, text=True)
    assert cli("check", "train.yaml").returncode == 0
    p = cli("run", "train.yaml", "--no-plots", "--json")
    if out_name == "F":
        assert p.returncode == 0, p.stderr
        assert json.loads(p.stdout)["max_tension"]["force_kN"] > 0
    else:
        err = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(err) == 1, p.stderr
        assert "myplug.PluginSpring.function" in err[0] and "['F', 's_dot']" in err[0], err
