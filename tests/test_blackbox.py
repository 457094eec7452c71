"""Black-box components: an existing law delivered as a compiled C function (CasADi's
external-function interface) gives the built-in law's results, in the simulator, the
stepping library and the FMU."""
import copy
import subprocess

import casadi as ca
import numpy as np
import pytest
import yaml

from symtrain import DEFAULT_TRAIN, Simulator, parse
from symtrain.codegen.stepper import Stepper
from symtrain.components import COUPLERS
from symtrain.components._law import Law
from symtrain.components.blackbox import external_coupler
from symtrain.components.coupler import BufferScrewCoupler
from symtrain.core.options import Smoothing
from symtrain.model import model_for, pack
from symtrain.simulation.simulator import stepper_of

from conftest import requires_cc

pytestmark = requires_cc


@pytest.fixture
def supplier_library(tmp_path, monkeypatch):
    """The UIC coupler law as a supplier would deliver it: C from CasADi, compiled alone."""
    f = BufferScrewCoupler.function(Law(Smoothing()))
    ins = [ca.SX.sym(n, f.sparsity_in(i)) for i, n in enumerate(f.name_in())]
    g = ca.Function("supplier_uic_law", ins, f(*ins), f.name_in(), f.name_out())
    cg = ca.CodeGenerator("supplier_uic_law.c", {"with_header": True})
    cg.add(g)
    cg.generate(str(tmp_path) + "/")
    lib = tmp_path / "libsupplier_uic.so"
    subprocess.run(["cc", "-O2", "-fPIC", "-shared", "-o", str(lib), str(tmp_path / "supplier_uic_law.c"), "-lm"],
                   check=True)
    monkeypatch.setitem(COUPLERS, "uic_blackbox", None)     # removed again after the test
    external_coupler("uic_blackbox", "supplier_uic_law", lib, like=BufferScrewCoupler)
    return lib


def trains(tmp_path):
    d = yaml.safe_load(DEFAULT_TRAIN.read_text())
    d["simulation"].update(duration="15 s", output_step="5 ms")
    cat = tmp_path / "cat"
    cat.mkdir(exist_ok=True)
    built_in = yaml.safe_load((DEFAULT_TRAIN.parent.parent / "catalogue" / "couplers.yaml").read_text())["uic_screw"]
    (cat / "couplers.yaml").write_text(yaml.safe_dump({"uic_supplier": {**built_in, "kind": "uic_blackbox"}}))
    bb = copy.deepcopy(d)
    bb["catalogue"] = [str(cat)]
    bb["train"]["coupler"] = "uic_supplier"
    return parse(d), parse(bb, str(tmp_path / "train.yaml"))


def test_black_box_law_equals_the_built_in_one(supplier_library, tmp_path):
    (train, cat), (train_bb, cat_bb) = trains(tmp_path)
    assert {c.kind for c in train_bb.couplers} == {"uic_blackbox"}
    a = Simulator(train, cat).run()
    b = Simulator(train_bb, cat_bb).run()
    assert b.compiled and a.meta["kernel"] != b.meta["kernel"]
    scale = np.max(np.abs(a["F"]))
    assert np.max(np.abs(a["F"] - b["F"])) <= 1e-12 * scale
    assert np.allclose(a.ext, b.ext, rtol=1e-12, atol=1e-12 * scale)


def test_black_box_is_linked_into_the_stepping_library(supplier_library, tmp_path):
    (train, cat), (train_bb, cat_bb) = trains(tmp_path)
    res = Simulator(train, cat).run()
    model = model_for(train_bb.structure())
    st = Stepper(stepper_of(model))
    S0, P = pack(model, train_bb, cat_bb)
    st.init(S0, P, 0.0, train.simulation.step, int(round(1.0 / train.simulation.step)))
    Fb = model.outputs.blocks["F"]
    err = 0.0
    for k in range(len(res.t)):
        st.set_command(res["u"][k, 0])
        err = max(err, np.max(np.abs(st.outputs()[Fb.slice()] - res["F"][k])))
        if k + 1 < len(res.t):
            assert st.step() == 0
    assert err <= 1e-12 * np.max(np.abs(res["F"]))


def test_black_box_travels_inside_the_fmu(supplier_library, tmp_path):
    fmpy = pytest.importorskip("fmpy")
    from fmpy.validation import validate_fmu
    from symtrain.simulation.export import export_fmu
    _, (train_bb, cat_bb) = trains(tmp_path)
    path = export_fmu(train_bb, cat_bb, tmp_path / "fmu")
    import zipfile
    assert "binaries/linux64/libsupplier_uic.so" in zipfile.ZipFile(path).namelist()
    assert validate_fmu(str(path)) == []
    signals = np.array([(0.0, 1.0, 1.0, 1.0), (1.0, 1.0, 1.0, 1.0)],
                       dtype=[("time", float), ("u.loco1", float), ("u.loco2", float), ("u.loco3", float)])
    r = fmpy.simulate_fmu(str(path), stop_time=1.0, step_size=5e-3, output_interval=5e-3, input=signals,
                          output=["F.loco1-loco2", "status"])
    assert np.all(r["status"] == 0) and np.max(np.abs(r["F.loco1-loco2"])) > 1e3
