"""Units, catalogue and YAML input: values in SI, and bad input named precisely."""
import subprocess
import sys

import pytest

from symtrain.input.catalogue import Catalogue
from symtrain.input.config import DEFAULT_TRAIN, load, parse
from symtrain.core.errors import InputError
from symtrain.input.units import UnitError, parse_quantity

from factories import build, train_dict


@pytest.mark.parametrize("text,dim,si", [
    ("280 kN", "force", 280e3), ("30 km/h", "speed", 30 / 3.6), ("5 bar", "pressure", 5e5),
    ("2.5 ‰", "ratio", 2.5e-3), ("80 %", "ratio", 0.8), ("13.6 m", "length", 13.6),
    ("105 mm", "length", 0.105), ("89 t", "mass", 89e3), ("6000 kW", "power", 6e6),
    ("0.1 m/s2", "acceleration", 0.1), (0.3, "ratio", 0.3), ("1e-3 s/m", "slowness", 1e-3),
])
def test_quantities_to_si(text, dim, si):
    assert parse_quantity(text, dim) == pytest.approx(si, rel=1e-12)


@pytest.mark.parametrize("text,dim", [("280", "force"), (280, "force"), ("280 kg", "force"),
                                      ("fast", "speed"), ("3 furlong", "length"), (True, "ratio")])
def test_bad_quantities(text, dim):
    with pytest.raises(UnitError):
        parse_quantity(text, dim)


def test_catalogue_values_and_sources():
    cat = Catalogue()
    e402 = cat.vehicles["E402B"]
    assert e402.params["max_tractive_effort"] == 280e3
    assert e402.params["traction_power"] == 6e6
    assert "[V]" in e402.sources["mass"]
    sg = cat.vehicles["Sgmmns"]
    assert sg.params["tare"] + sg.params["capacity"] == pytest.approx(90e3)
    assert cat.couplers["uic_screw"].params["breaking_load"] == 850e3
    # every catalogue value carries a source tag
    for entry in list(cat.vehicles.values()) + list(cat.couplers.values()):
        assert all(entry.sources[k] for k, v in entry.params.items() if v is not None), entry.name


def test_reference_train_follows_the_paper_rule():
    train, cat = load(DEFAULT_TRAIN)
    kinds = [v.type.name for v in train.vehicles]
    assert kinds[:2] == ["E402B", "E402B"] and kinds[-1] == "E402B"
    assert kinds.count("E402B") == 3
    assert [v.role for v in train.vehicles if v.is_loco] == ["lead", "multiple", "remote"]
    assert train.mass <= 3200e3 and train.length <= 1500.0
    # adding one more (fully loaded or empty) wagon would break a limit
    sg = cat.vehicles["Sgmmns"].params
    assert train.mass + sg["tare"] + sg["capacity"] > 3200e3 or train.length + sg["length"] > 1500
    # the same seed gives the same consist
    again, _ = load(DEFAULT_TRAIN)
    assert [v.payload for v in again.vehicles] == [v.payload for v in train.vehicles]


def _err(d):
    with pytest.raises(InputError) as info:
        build(d, file="my_train.yaml")
    return str(info.value)


LEAD = {"type": "E402B", "role": "lead"}


def test_unknown_vehicle_type():
    msg = _err(train_dict([LEAD, {"type": "Habbins", "payload": "50 %"}]))
    assert msg.startswith("my_train.yaml: train.consist[1].type:") and "Habbins" in msg and "Sgmmns" in msg


def test_payload_over_capacity():
    msg = _err(train_dict([LEAD, {"type": "Sgmmns", "payload": "130 %"}]))
    assert "train.consist[1].payload" in msg and "<= 1" in msg


def test_negative_mass():
    d = train_dict([LEAD, {"type": "Heavy"}], vehicle_types={"Heavy": {"base": "Sgmmns", "params": {"tare": "-5 t"}}})
    msg = _err(d)
    assert "vehicle_types.Heavy.params.tare" in msg and "positive" in msg


def test_missing_field():
    d = train_dict([LEAD, {"type": "Sgmmns"}])
    del d["manoeuvre"]
    assert "manoeuvre: missing required field" in _err(d)


def test_unknown_key():
    d = train_dict([LEAD, {"type": "Sgmmns"}])
    d["simulation"]["stepsize"] = "1 ms"
    msg = _err(d)
    assert "simulation.stepsize: unknown key" in msg and "step" in msg


def test_wrong_unit_names_the_field():
    d = train_dict([LEAD, {"type": "Sgmmns"}])
    d["simulation"]["step"] = "5 kN"
    msg = _err(d)
    assert "simulation.step" in msg and "time" in msg


def test_needs_exactly_one_lead():
    msg = _err(train_dict([{"type": "E402B", "role": "remote"}, {"type": "Sgmmns"}]))
    assert "role: lead" in msg


def test_cli_reports_bad_input_without_traceback(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("train:\n  consist:\n    - {type: E402B, role: lead}\n    - {type: Sgmmns, payload: 130 %}\n"
                 "manoeuvre: {kind: start}\n")
    p = subprocess.run([sys.executable, "-m", "symtrain.cli", "run", str(f)], capture_output=True, text=True)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert f"{f}: train.consist[1].payload" in p.stderr


def test_check_command_validates_without_compiling(tmp_path):
    p = subprocess.run([sys.executable, "-m", "symtrain.cli", "check", str(DEFAULT_TRAIN)],
                       capture_output=True, text=True)
    assert p.returncode == 0 and "ok (" in p.stdout


def test_parse_is_pure_data():
    train, _ = parse(train_dict([LEAD, {"type": "Sgmmns", "payload": "40 %", "count": 3}]))
    assert len(train.vehicles) == 4
    assert train.vehicles[2].payload == pytest.approx(0.4 * 74.5e3)
    assert train.structure().couplers == ("uic_screw",) * 3


def test_large_step_with_locomotives_warns():
    d = train_dict([LEAD, {"type": "Sgmmns"}])
    d["simulation"]["step"] = "20 ms"
    with pytest.warns(RuntimeWarning, match="creep splitting is unstable"):
        build(d)


def test_python_builder_validates_like_yaml_and_round_trips(tmp_path):
    import yaml as _yaml
    from symtrain.input.builder import TrainBuilder
    b = (TrainBuilder("built").locomotive("E402B").wagons("Sgmmns", payload="80 %", count=5)
         .locomotive("E402B", role="remote", radio_delay="1 s").coupler("uic_screw").coupler("dac", at=2)
         .manoeuvre(kind="start", acceleration="0.1 m/s2").simulation(duration="10 s"))
    b.set_payload(3, "30 %")
    train, cat = b.build()
    cap = train.vehicles[1].type.params["capacity"]
    assert [v.payload for v in train.vehicles] == pytest.approx([0] + [0.8 * cap] * 2 + [0.3 * cap] + [0.8 * cap] * 2 + [0])
    assert train.couplers[2].name == "dac"
    # round trip: the YAML reads back to the same train
    f = tmp_path / "built.yaml"
    f.write_text(b.to_yaml())
    again, _ = parse(_yaml.safe_load(f.read_text()), "<builder>")
    assert again == train
    # what YAML refuses, the builder refuses with the same message
    bad = TrainBuilder("x").locomotive().wagons(payload="130 %")
    with pytest.raises(InputError, match=r"train.consist\[1\].payload: must be <= 100 %"):
        bad.build()
    with pytest.raises(InputError, match="expected an integer"):
        TrainBuilder("x").locomotive().wagons(count=2.5).build()


def test_new_payloads_run_on_the_same_kernel():
    from symtrain.codegen.cache import builds
    from symtrain.input.builder import TrainBuilder
    from symtrain.simulation.simulator import Simulator
    train, cat = (TrainBuilder("p").locomotive().wagons(payload="50 %", count=4)
                  .manoeuvre(kind="start").simulation(duration="5 s")).build()
    sim = Simulator(train, cat)
    a = sim.run()
    n = builds()
    heavy = train.with_payloads([0] + [v.type.params["capacity"] for v in train.vehicles[1:]])
    b = sim.run(train=heavy)
    assert builds() == n and b.max_tension.max() > a.max_tension.max()
    with pytest.raises(ValueError, match="outside"):
        train.with_payloads([0, -1, 0, 0, 0])
