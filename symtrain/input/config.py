"""Read the single YAML input file into a :class:`~symtrain.input.train.Train`.

Every check happens here, before anything is built or compiled; each error names the
file, the field path (``train.consist[3].payload``) and what was expected.  The format is
documented in ``docs/input-format.md``.
"""
from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from symtrain.components.locomotive import MAX_STABLE_STEP as MAX_LOCO_STEP, Locomotive
from symtrain.core import limits
from symtrain.core.outputs import NAMES as OUTPUT_NAMES, OUTPUTS
from symtrain.input.catalogue import ADHESION_SETS, Catalogue
from symtrain.core.errors import InputError
from symtrain.core.options import COMPONENT_KINDS, Backend, BrakeModel, PneumaticOptions, Smoothing, TableCapacity
from symtrain.core.schemes import SCHEMES, Scheme
from symtrain.input.train import ROLES, BrakeSettings, Manoeuvre, Simulation, Track, Train, VehicleSpec
from symtrain.input.generate import generate_consist, room_problem
from symtrain.input.reader import read_yaml
from symtrain.input.series import read_series
from symtrain.input.units import UnitError, example as parse_example, in_unit, parse_quantity

DEFAULT_TRAIN = Path(__file__).resolve().parent.parent / "data" / "trains" / "reference.yaml"


MAX_LABEL = 256     # characters of a name (a label, printed and written into generated files)


def label_problem(text: str) -> str | None:
    """What makes ``text`` unfit as a name, or None: control characters (a terminal would
    obey them; NUL breaks the FMU's XML) and unbounded length."""
    import unicodedata
    if len(text) > MAX_LABEL:
        return f"a name of {len(text)} characters; at most {MAX_LABEL}"
    bad = next((c for c in text if unicodedata.category(c) in ("Cc", "Cs") or c in "\u2028\u2029"), None)
    if bad is not None:
        return f"control character {bad!r} in a name (expected printable text)"
    return None


class _Node:
    """A mapping being read: remembers its path and refuses keys nobody asked for."""

    def __init__(self, file, path, raw, allowed):
        if not isinstance(raw, dict):
            raise InputError(file, path or "<top>", f"expected a mapping, got {type(raw).__name__}")
        bad = [k for k in raw if not isinstance(k, str)]
        if bad:
            raise InputError(file, path or "<top>", f"expected names as keys, got {bad[0]!r}")
        unknown = set(raw) - set(allowed)
        if unknown:
            raise InputError(file, _join(path, sorted(map(str, unknown))[0]),
                             f"unknown key; expected one of {', '.join(allowed)}")
        self.file, self.path, self.raw = file, path, raw

    def where(self, key):
        return _join(self.path, key)

    def has(self, key):
        return key in self.raw

    def get(self, key, default=None, *, required=False):
        if key not in self.raw:
            if required:
                raise InputError(self.file, self.where(key), "missing required field")
            return default
        return self.raw[key]

    def qty(self, key, dim, default=None, *, required=False, minimum=None, maximum=None,
            strict_min=False, what=None):
        raw = self.get(key, default, required=required)
        if raw is None:
            if key in self.raw:
                raise InputError(self.file, self.where(key), f"expected a {dim} (e.g. "
                                 f"{parse_example(dim)!r}), got null")
            return None
        if key not in self.raw and isinstance(default, (int, float)):
            val = float(default)            # a default given in SI by the code
        else:
            try:
                val = parse_quantity(raw, dim, where="")
            except UnitError as err:
                raise InputError(self.file, self.where(key), str(err).lstrip(": ")) from None
        if minimum is not None and (val < minimum or (strict_min and val == minimum)):
            raise InputError(self.file, self.where(key), f"must be {'>' if strict_min else '>='} "
                             f"{in_unit(minimum, raw, dim)}{what or ''}, got {raw!r}")
        if maximum is not None and val > maximum:
            raise InputError(self.file, self.where(key),
                             f"must be <= {in_unit(maximum, raw, dim)}{what or ''}, got {raw!r}")
        return val

    def qtys(self, key, dim, default=(), **limits_) -> tuple:
        """A list of quantities (``key[k]`` in messages), each checked as :meth:`qty`."""
        items = self.listof(key, default)
        node = _Node(self.file, self.path, {f"{key}[{k}]": v for k, v in enumerate(items)},
                     tuple(f"{key}[{k}]" for k in range(len(items))))
        return tuple(node.qty(f"{key}[{k}]", dim, required=True, **limits_) for k in range(len(items)))

    def string(self, key, default=None, *, required=False):
        """A name (a label: it never becomes a path)."""
        val = self.get(key, default, required=required)
        if not isinstance(val, str) or not val.strip():
            raise InputError(self.file, self.where(key), f"expected a name (text), got {val!r}")
        bad = label_problem(val)
        if bad:
            raise InputError(self.file, self.where(key), bad)
        return val

    def integer(self, key, default, *, minimum=None, maximum=None):
        """An integer: booleans and floats are refused, not rounded."""
        val = self.get(key, default)
        if isinstance(val, bool) or not isinstance(val, int):
            raise InputError(self.file, self.where(key), f"expected an integer, got {val!r}")
        if minimum is not None and val < minimum:
            raise InputError(self.file, self.where(key), f"must be >= {minimum}, got {val}")
        if maximum is not None and val > maximum:
            raise InputError(self.file, self.where(key), f"must be <= {maximum}, got {val}")
        return val

    def section(self, key):
        """An optional sub-mapping: absent or null is empty; anything else must be a mapping
        (``track: 0`` or ``track: []`` is refused, not read as empty)."""
        val = self.get(key, None)
        return {} if val is None else val

    def mapping(self, key):
        """An optional mapping of user-chosen names (``vehicle_types``, ...)."""
        val = self.get(key, None)
        if val is None:
            return {}
        if not isinstance(val, dict):
            raise InputError(self.file, self.where(key), f"expected a mapping, got {type(val).__name__}")
        return val

    def choice(self, key, options, default):
        val = self.get(key, default)
        if not (val is None or isinstance(val, str)) or val not in options:
            raise InputError(self.file, self.where(key), f"expected one of {', '.join(map(str, options))}, got {val!r}")
        return val

    def boolean(self, key, default):
        val = self.get(key, default)
        if not isinstance(val, bool):
            raise InputError(self.file, self.where(key), f"expected true or false, got {val!r}")
        return val

    def listof(self, key, default=()):
        val = self.get(key, default)
        if not isinstance(val, (list, tuple)):
            raise InputError(self.file, self.where(key), f"expected a list, got {type(val).__name__}")
        return val


MAX_GRADIENT = 0.15   # 150 per mille, beyond the steepest adhesion railways (~ 90-135 per mille)

Node = _Node   # the strict mapping reader, shared with the study file


def _join(path, key):
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def load(path) -> tuple[Train, Catalogue]:
    """Read and validate a YAML train file.  Returns the train and its catalogue."""
    file = Path(path)
    return parse(read_yaml(file, "input file"), file)


def parse(raw, file="<input>") -> tuple[Train, Catalogue]:
    if isinstance(raw, dict) and "population" in raw and "train" not in raw:
        raise InputError(file, "", "this is a study file (it has a population): run it with "
                                   "'symtrain study', or 'symtrain optimise --study'")
    top = _Node(file, "", raw, ("name", "catalogue", "vehicle_types", "coupler_types", "train",
                                "track", "adhesion", "manoeuvre", "simulation", "brake"))
    catalogues = top.listof("catalogue")
    for k, p in enumerate(catalogues):
        if not isinstance(p, str) or not p.strip():
            raise InputError(file, f"catalogue[{k}]", f"expected a folder (text), got {p!r}")
    extra = [(Path(file).parent / p) for p in catalogues]
    cat = Catalogue(extra) if extra else Catalogue.bundled()
    for field_, table, derive in (("vehicle_types", cat.vehicles, cat.derive_vehicle),
                                  ("coupler_types", cat.couplers, cat.derive_coupler)):
        for name, item in top.mapping(field_).items():
            bad = label_problem(name) if isinstance(name, str) else f"expected a name (text), got {name!r}"
            if bad:
                raise InputError(file, f"{field_}.{ascii(name)[1:-1] if isinstance(name, str) else name}", bad)
            n = _Node(file, f"{field_}.{name}", item, ("base", "params"))
            table[name] = derive(n.string("base", required=True), name, n.mapping("params"),
                                 file, n.path)
    tr = _Node(file, "train", top.get("train", required=True),
               ("consist", "generate", "coupler", "couplers", "brake_mode", "initial_gaps"))
    name = top.string("name", Path(str(file)).stem) if top.has("name") else Path(str(file)).stem
    if label_problem(name):
        raise InputError(file, "name", f"the file's name is no label ({label_problem(name)}): give the train a name")
    brake_mode = tr.choice("brake_mode", ("G", "P"), "G")
    if tr.has("consist") == tr.has("generate"):
        raise InputError(file, "train", "give exactly one of 'consist' (a list) or 'generate' (rules)")
    vehicles = _consist(tr, cat, file, brake_mode) if tr.has("consist") else _generate(tr, cat, file, brake_mode)
    if len(vehicles) > limits.MAX_VEHICLES:
        raise InputError(file, "train", f"{len(vehicles)} vehicles; at most {limits.MAX_VEHICLES}")
    remotes = {v.radio_delay for v in vehicles if v.role == "remote"}
    if len(remotes) > 1:
        raise InputError(file, "train", "all remote locomotives must share one radio delay (one radio "
                                        f"channel); found {', '.join(f'{d:g} s' for d in sorted(remotes))}")
    couplers = _couplers(tr, cat, file, len(vehicles))
    gaps = _gaps(tr, file, len(vehicles))
    track = _track(file, top.section("track"))
    adhesion = top.choice("adhesion", ADHESION_SETS, "dry")
    man = _manoeuvre(file, top.get("manoeuvre", required=True), cat)
    if (man.pid or any(c for _, _, c in man.profile)) and not any(v.is_loco for v in vehicles):
        raise InputError(file, "manoeuvre", "a traction manoeuvre (start, a speed or command profile) "
                                            "needs a locomotive in the train")
    sim = _simulation(file, top.section("simulation"), vehicles, remotes)
    brake, ep = _brake(file, top.section("brake"), sim, vehicles)
    if ep:
        man = replace(man, electro_pneumatic=True)
    if any(v.is_loco for v in vehicles) and sim.step > MAX_LOCO_STEP:
        warnings.warn(f"{file}: simulation.step = {sim.step * 1e3:g} ms: with locomotives the "
                      f"wheel-rail creep splitting is unstable above about {MAX_LOCO_STEP * 1e3:g} ms",
                      RuntimeWarning, stacklevel=2)
    tables = table_capacity(track, man)
    try:
        train = Train(name=name, vehicles=tuple(vehicles),
                      couplers=tuple(couplers), track=track, manoeuvre=man, simulation=sim,
                      adhesion=adhesion, source=str(file), tables=tables, brake=brake, initial_gaps=gaps)
    except ValueError as err:
        raise InputError(file, "train", str(err)) from None
    return train, cat


def table_capacity(track, man) -> TableCapacity:
    """The table sizes of a track and a manoeuvre.  They are structure (they shape the
    kernel): rounded up to powers of two so that similar files share a kernel.

    The track table is read by every vehicle at every step (a padding entry costs as
    much as a used one: about 12 instructions per vehicle and step), so its smallest size
    is 2: a straight, level line reads 4 entries, not 16.  Padding entries change nothing
    (zero changes), so a result does not depend on the capacity to the bit.  The
    brake-event table keeps at least 4 entries: the stepper and the FMU add brake commands
    to it at run time (``stepper.c``), and a route plan's rounds differ in their number of
    air-brake steps, which should not each make a new kernel."""
    return TableCapacity(track=_cap(2 * len(track.curves), len(track.gradient) + 1, base=2),
                         profile=_cap(2 * len(man.profile) + 1, base=8),
                         brake_events=_cap(len(man.brake_events), base=4),
                         limits=_cap(len(track.speed_limits), base=4))


def _cap(*n, base=16):
    m = max(n + (base,))
    c = base
    while c < m:
        c *= 2
    return c


def _vehicle(node: _Node, cat, file, name, brake_mode):
    tname = node.string("type", required=True)
    if tname not in cat.vehicles:
        raise InputError(file, node.where("type"), f"unknown vehicle type {tname!r}; known: {', '.join(sorted(cat.vehicles))}")
    entry = cat.vehicles[tname]
    if entry.kind == "locomotive":
        role = node.choice("role", ROLES, "multiple")
        delay = node.qty("radio_delay", "time", 1.0 if role == "remote" else 0.0, minimum=0.0,
                         maximum=limits.MAX_COMMAND_DELAY)
        if node.has("payload"):
            raise InputError(file, node.where("payload"), "a locomotive carries no payload")
        return VehicleSpec(name, entry, 0.0, role, delay, node.choice("brake_mode", ("G", "P"), brake_mode))
    if node.has("role"):
        raise InputError(file, node.where("role"), "only locomotives have a role")
    frac = node.qty("payload", "ratio", 0.0, minimum=0.0, maximum=1.0)
    return VehicleSpec(name, entry, frac * entry.params["capacity"], None, 0.0,
                       node.choice("brake_mode", ("G", "P"), brake_mode))


def _consist(tr: _Node, cat, file, brake_mode):
    items = tr.listof("consist")
    if not items:
        raise InputError(file, "train.consist", "expected at least one vehicle")
    out, nl, nw = [], 0, 0
    for k, item in enumerate(items):
        node = _Node(file, f"train.consist[{k}]", item,
                     ("type", "payload", "role", "radio_delay", "count", "brake_mode", "speed"))
        count = node.integer("count", 1, minimum=1, maximum=limits.MAX_VEHICLES)
        if len(out) + count > limits.MAX_VEHICLES:
            raise InputError(file, node.where("count"), f"the train would have {len(out) + count} vehicles; "
                                                        f"at most {limits.MAX_VEHICLES}")
        for _ in range(count):
            kind = cat.vehicles.get(node.string("type", required=True), None)
            if kind is not None and kind.kind == "locomotive":
                nl += 1
                name = f"loco{nl}"
            else:
                nw += 1
                name = f"wagon{nw:03d}"
            veh = _vehicle(node, cat, file, name, brake_mode)
            if node.has("speed"):
                veh = replace(veh, initial_speed=node.qty("speed", "speed"))
            out.append(veh)
    leads = [v for v in out if v.role == "lead"]
    if any(v.is_loco for v in out) and len(leads) != 1:
        raise InputError(file, "train.consist", f"expected exactly one locomotive with role: lead, found {len(leads)}")
    return out


def _generate(tr: _Node, cat, file, brake_mode):
    """Paper's rule: locomotives at given places, wagons with random payload until the
    train reaches the mass or the length limit."""
    g = _Node(file, "train.generate", tr.get("generate"),
              ("seed", "locomotive", "wagon", "max_mass", "max_length", "payload_min",
               "payload_max", "head_locomotives", "rear_locomotives", "radio_delay"))
    seed = g.integer("seed", 0, minimum=0, maximum=2 ** 63 - 1)
    loco_t, wagon_t = g.string("locomotive", "E402B"), g.string("wagon", "Sgmmns")
    for key, t, kind in (("locomotive", loco_t, "locomotive"), ("wagon", wagon_t, "wagon")):
        if t not in cat.vehicles or cat.vehicles[t].kind != kind:
            raise InputError(file, g.where(key), f"expected a {kind} type from the catalogue, got {t!r}")
    max_mass = g.qty("max_mass", "mass", "3200 t", minimum=0.0, strict_min=True)
    max_len = g.qty("max_length", "length", "1500 m", minimum=0.0, strict_min=True)
    pmin = g.qty("payload_min", "ratio", 0.0, minimum=0.0, maximum=1.0)
    pmax = g.qty("payload_max", "ratio", 1.0, minimum=pmin, maximum=1.0, what=" (payload_min)")
    n_head = g.integer("head_locomotives", 2, minimum=1, maximum=limits.MAX_VEHICLES)
    n_rear = g.integer("rear_locomotives", 1, minimum=0, maximum=limits.MAX_VEHICLES)
    delay = g.qty("radio_delay", "time", "1 s", minimum=0.0, maximum=limits.MAX_COMMAND_DELAY)
    problem = room_problem(max_len, cat.vehicles[wagon_t].params["length"])
    if problem:
        raise InputError(file, g.where("max_length"), problem)
    fr = generate_consist(np.random.default_rng(seed), cat.vehicles[loco_t], cat.vehicles[wagon_t],
                          max_mass, max_len, pmin, pmax, n_head, n_rear)
    out = []
    for j in range(n_head):
        out.append(VehicleSpec(f"loco{j + 1}", cat.vehicles[loco_t], 0.0, "lead" if j == 0 else "multiple", 0.0, brake_mode))
    cap = cat.vehicles[wagon_t].params["capacity"]
    for k, f in enumerate(fr):
        out.append(VehicleSpec(f"wagon{k + 1:03d}", cat.vehicles[wagon_t], f * cap, None, 0.0, brake_mode))
    for j in range(n_rear):
        out.append(VehicleSpec(f"loco{n_head + j + 1}", cat.vehicles[loco_t], 0.0, "remote", delay, brake_mode))
    return out


def _couplers(tr: _Node, cat, file, n):
    default = tr.string("coupler", "uic_screw")
    if default not in cat.couplers:
        raise InputError(file, "train.coupler", f"unknown coupler {default!r}; known: {', '.join(sorted(cat.couplers))}")
    out = [cat.couplers[default]] * (n - 1)
    over = tr.section("couplers")
    if not isinstance(over, dict):
        raise InputError(file, "train.couplers", "expected a mapping {interface index: coupler type}")
    for k, name in over.items():
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < n - 1:
            raise InputError(file, f"train.couplers.{k}", f"expected an interface index 0..{n - 2}")
        if not isinstance(name, str) or name not in cat.couplers:
            raise InputError(file, f"train.couplers.{k}", f"unknown coupler {name!r}")
        out[k] = cat.couplers[name]
    return out


def _gaps(tr: _Node, file, n) -> tuple:
    """``initial_gaps: {interface index: length}``: a coupling starts that much longer than
    at rest (negative: shorter, buffers pressed)."""
    out = [0.0] * max(n - 1, 0)
    raw = tr.section("initial_gaps")
    if not isinstance(raw, dict):
        raise InputError(file, "train.initial_gaps", "expected a mapping {interface index: length}")
    node = _Node(file, "train.initial_gaps", {str(k): v for k, v in raw.items()}, tuple(str(k) for k in range(n - 1)))
    for k in raw:
        out[int(k)] = node.qty(str(k), "length", required=True, minimum=-0.2, maximum=0.2)
    return tuple(out)


def _track(file, raw):
    t = _Node(file, "track", raw, ("head_position", "gradient", "curves", "curve_law", "speed_limits"))
    for key in ("gradient", "curves", "speed_limits"):
        _table_size(t, key, limits.MAX_TRACK_POINTS)
    if t.has("gradient") and not t.listof("gradient"):
        raise InputError(file, t.where("gradient"), "expected at least one {from, value} (omit it for level track)")
    grad = []
    for k, item in enumerate(t.listof("gradient", [{"from": "0 m", "value": "0 ‰"}])):
        n = _Node(file, f"track.gradient[{k}]", item, ("from", "value"))
        grad.append((n.qty("from", "length", required=True),
                     n.qty("value", "ratio", required=True, minimum=-MAX_GRADIENT, maximum=MAX_GRADIENT,
                           what=" (steeper than any adhesion railway)")))
    curves = []
    for k, item in enumerate(t.listof("curves")):
        n = _Node(file, f"track.curves[{k}]", item, ("from", "to", "radius"))
        a, b = n.qty("from", "length", required=True), n.qty("to", "length", required=True)
        if b <= a:
            raise InputError(file, n.where("to"), "must lie beyond 'from'")
        curves.append((a, b, n.qty("radius", "length", required=True, minimum=50.0)))
    speed = []
    for k, item in enumerate(t.listof("speed_limits")):
        n = _Node(file, f"track.speed_limits[{k}]", item, ("from", "value"))
        speed.append((n.qty("from", "length", required=True),
                       n.qty("value", "speed", required=True, minimum=0.0, strict_min=True)))
    _increasing(t, "gradient", [g[0] for g in grad], "from")
    _increasing(t, "curves", [c[0] for c in curves], "from", strict=True)
    for k in range(1, len(curves)):
        if curves[k][0] < curves[k - 1][1]:
            raise InputError(file, f"track.curves[{k}].from", "overlaps the curve before it")
    _increasing(t, "speed_limits", [v[0] for v in speed], "from")
    return Track(gradient=tuple(grad), curves=tuple(curves), speed_limits=tuple(speed),
                 curve_law=t.choice("curve_law", ("rockl", "fs800"), "rockl"),
                 head_position=t.qty("head_position", "length", "0 m"))


def _table_size(node: _Node, key, most):
    """A table is compiled into the kernel: its size is bounded (code size, compile memory)."""
    n = len(node.listof(key))
    if n > most:
        raise InputError(node.file, node.where(key), f"{n} entries; at most {most} "
                                                     "(tables are compiled into the kernel)")


def _increasing(node: _Node, key, values, field_, strict=False):
    for k in range(1, len(values)):
        if values[k] < values[k - 1] or (strict and values[k] == values[k - 1]):
            raise InputError(node.file, f"{node.where(key)}[{k}].{field_}",
                             f"must {'increase' if strict else 'not decrease'} along the list")


# the fields each kind of manoeuvre reads (a field it would ignore is refused)
MANOEUVRE_KEYS = {"start": ("kind", "acceleration", "initial_speed", "max_speed", "driver"),
                  "emergency_brake": ("kind", "initial_speed", "initial_state", "settle"),
                  "service_brake": ("kind", "initial_speed", "initial_state", "settle"),
                  "custom": ("kind", "initial_speed", "driver", "profile", "brake")}


def _manoeuvre(file, raw, cat):
    m = _Node(file, "manoeuvre", raw, ("kind", "acceleration", "initial_speed", "max_speed",
                                        "driver", "profile", "brake", "initial_state", "settle"))
    kind = m.choice("kind", tuple(MANOEUVRE_KEYS), "custom")
    unused = sorted(set(m.raw) - set(MANOEUVRE_KEYS[kind]))
    if unused:
        raise InputError(file, m.where(unused[0]), f"not used by a {kind} manoeuvre (it takes "
                                                   f"{', '.join(MANOEUVRE_KEYS[kind])})")
    drv = _Node(file, "manoeuvre.driver", m.section("driver"), ("kp", "ki", "kd", "tf"))
    kp = drv.qty("kp", "rate", "0.3 1/s", minimum=0.0)
    ki = drv.qty("ki", "rate2", "0.02 1/s2", minimum=0.0)
    kd = drv.qty("kd", "ratio", 0.5, minimum=0.0, maximum=100.0)
    tf = drv.qty("tf", "time", "2 s", minimum=limits.MIN_STEP, maximum=limits.MAX_COMMAND_DELAY)
    gains = dict(kd=kd, tf=tf)
    v0 = m.qty("initial_speed", "speed", "0 km/h", minimum=0.0)
    br = cat.brake
    if kind == "start":
        acc = m.qty("acceleration", "acceleration", "0.1 m/s2", minimum=0.0, strict_min=True)
        vmax = m.qty("max_speed", "speed", "100 km/h", minimum=0.0, strict_min=True)
        if vmax <= v0:
            raise InputError(file, m.where("max_speed"), f"must exceed the initial speed "
                             f"({v0 * 3.6:g} km/h) for a start")
        t_end = (vmax - v0) / acc
        prof = ((0.0, v0, 0.0), (t_end, vmax, 0.0))
        return Manoeuvre(initial_speed=v0, pid=True, kp=kp, ki=ki, profile=prof, brake_events=(), emergency=False,
                         name="start", **gains)
    if kind in ("emergency_brake", "service_brake"):
        v0 = m.qty("initial_speed", "speed", "30 km/h", minimum=0.0, strict_min=True,
                   what=" (a brake manoeuvre starts from a running speed)")
        red = br["emergency_reduction"] if kind == "emergency_brake" else br["full_service_reduction"]
        state = m.choice("initial_state", ("rest", "steady"), "rest")
        if m.has("settle") and state != "steady":
            raise InputError(file, m.where("settle"), "only with initial_state: steady")
        settle = m.qty("settle", "time", "60 s", minimum=1.0, maximum=3600.0) if state == "steady" else 0.0
        return Manoeuvre(initial_speed=v0, pid=False, kp=kp, ki=ki, profile=((0.0, v0, 0.0),),
                         brake_events=((0.0, red),), emergency=kind == "emergency_brake", name=kind, settle=settle,
                         **gains)
    for key in ("profile", "brake"):
        _table_size(m, key, limits.MAX_PROFILE_POINTS)
    if m.has("profile") and not m.listof("profile"):
        raise InputError(file, m.where("profile"), "expected at least one point")
    prof = []
    for k, item in enumerate(m.listof("profile", [{"t": "0 s", "command": 0}])):
        n = _Node(file, f"manoeuvre.profile[{k}]", item, ("t", "speed", "command"))
        if n.has("speed") == n.has("command"):
            raise InputError(file, n.path, "give either 'speed' (tracked by the PID driver) or 'command' (-1..1)")
        prof.append((n.qty("t", "time", required=True, minimum=0.0),
                     n.qty("speed", "speed", 0.0) or 0.0,
                     n.qty("command", "ratio", 0.0, minimum=-1.0, maximum=1.0) or 0.0))
    kinds = {("speed" in it) for it in m.listof("profile", []) if isinstance(it, dict)}
    if len(kinds) > 1:
        raise InputError(file, "manoeuvre.profile", "use 'speed' in every point (PID driver) or 'command' in every point, not both")
    pid = kinds == {True}
    _increasing(m, "profile", [p[0] for p in prof], "t")
    events, emergency = [], False
    for k, item in enumerate(m.listof("brake")):
        n = _Node(file, f"manoeuvre.brake[{k}]", item, ("t", "reduction", "application"))
        t = n.qty("t", "time", required=True, minimum=0.0)
        app = n.choice("application", ("emergency", "full_service", "release", None), None)
        if app is None:
            red = n.qty("reduction", "pressure", required=True, minimum=0.0, maximum=5e5)
        else:
            red = {"emergency": br["emergency_reduction"], "full_service": br["full_service_reduction"], "release": 0.0}[app]
            emergency = emergency or app == "emergency"
        events.append((t, red))
    _increasing(m, "brake", [e[0] for e in events], "t")
    return Manoeuvre(initial_speed=v0, pid=pid, kp=kp, ki=ki, profile=tuple(prof), brake_events=tuple(events),
                     emergency=emergency, name="custom", **gains)


def _brake(file, raw, sim, vehicles):
    b = _Node(file, "brake", raw, ("model", "electro_pneumatic", "cells_per_vehicle", "step", "ep_delay",
                                   "locomotive_air_brake", "file"))
    model = BrakeModel(b.choice("model", tuple(m.value for m in BrakeModel), "empirical"))
    ep = b.boolean("electro_pneumatic", False)
    series = None
    if model is BrakeModel.SERIES:
        rel = b.string("file", required=True)
        series = read_series(Path(file).parent / rel, [v.name for v in vehicles], file, b.where("file"))
        if series.t0 > 0 or series.t_end < sim.duration:
            raise InputError(file, b.where("file"), f"the series covers {series.t0:g} to {series.t_end:g} s; "
                                                    f"the run needs 0 to {sim.duration:g} s")
    elif b.has("file"):
        raise InputError(file, b.where("file"), "only brake.model: series reads a file")
    if ep and model not in (BrakeModel.OFFLINE, BrakeModel.COUPLED):
        raise InputError(file, "brake.electro_pneumatic", "needs brake.model: offline or coupled")
    cells = b.integer("cells_per_vehicle", 1, minimum=1, maximum=16)
    h_p = b.qty("step", "time", "2.5 ms", minimum=limits.MIN_STEP, maximum=limits.MAX_STEP)
    if model is BrakeModel.COUPLED:
        # the pneumatic step must divide the train step
        sub = max(1, int(round(sim.step / h_p)))
        opts = PneumaticOptions(cells_per_vehicle=cells, substeps=sub, step=sim.step / sub)
    else:
        opts = PneumaticOptions(cells_per_vehicle=cells, step=h_p, chunk_steps=max(1, int(round(0.05 / h_p))))
    return BrakeSettings(model=model, pneumatic=opts,
                         ep_delay=b.qty("ep_delay", "time", None, minimum=0.0,
                                        maximum=limits.MAX_COMMAND_DELAY),
                         locomotive_air_brake=b.boolean("locomotive_air_brake", True), series=series), ep


def _smoothing(s: _Node) -> Smoothing:
    """``smoothing: true | false | [coupler, locomotive, ...]`` (the smooth laws, per kind)."""
    val = s.get("smoothing", False)
    if isinstance(val, bool):
        return Smoothing(enabled=val)
    if isinstance(val, list) and all(v in COMPONENT_KINDS for v in val):
        return Smoothing(enabled=bool(val), components=tuple(val))
    raise InputError(s.file, s.where("smoothing"),
                     f"expected true, false or a list of {', '.join(COMPONENT_KINDS)}; got {val!r}")


def _simulation(file, raw, vehicles, remote_delays):
    s = _Node(file, "simulation", raw, ("scheme", "step", "duration", "output_step", "smoothing",
                                         "backend", "stop_when_stopped", "outputs",
                                         "pressure_plot_times"))
    outputs = tuple(s.listof("outputs"))
    for k, name in enumerate(outputs):
        if not isinstance(name, str) or name not in OUTPUT_NAMES:
            raise InputError(file, f"simulation.outputs[{k}]", f"unknown output {name!r}; expected one of {', '.join(OUTPUT_NAMES)}")
    step = s.qty("step", "time", "5 ms", minimum=limits.MIN_STEP, maximum=limits.MAX_STEP)
    out = s.qty("output_step", "time", max(0.1, step), minimum=step,
                what=f" (simulation.step = {s.get('step', '5 ms')})")
    duration = s.qty("duration", "time", "60 s", minimum=0.0, strict_min=True)
    if duration / step > limits.MAX_STEPS:
        raise InputError(file, s.where("duration"), f"{duration / step:.3g} steps of {step * 1e3:g} ms; "
                         f"a run has at most {limits.MAX_STEPS} steps "
                         f"({in_unit(limits.MAX_STEPS * step, s.get('duration'), 'time')} at this step)")
    for d in remote_delays:
        if d / step > limits.MAX_DELAY_STEPS:
            raise InputError(file, s.where("step"), f"the radio delay of {d:g} s is {d / step:.3g} steps; "
                             f"the delay line holds at most {limits.MAX_DELAY_STEPS}")
    record = 8 * _record_width(vehicles)
    records = duration / out + 2
    if records * record > limits.MAX_RECORD_BYTES:
        raise InputError(file, s.where("output_step"),
                         f"{records:.3g} records of {record} bytes = {records * record / 2 ** 30:.3g} GiB; "
                         f"the recorded outputs may take at most {limits.MAX_RECORD_BYTES / 2 ** 30:g} GiB "
                         "(a longer output_step or a shorter duration)")
    times = s.qtys("pressure_plot_times", "time", ["1 s", "2 s", "5 s", "10 s", "20 s"], minimum=0.0)
    return Simulation(scheme=Scheme(s.choice("scheme", tuple(SCHEMES), Scheme.RK4.value)), step=step,
                      duration=duration, output_step=out, smoothing=_smoothing(s),
                      backend=Backend(s.choice("backend", tuple(b.value for b in Backend), Backend.COMPILED.value)),
                      stop_when_stopped=s.boolean("stop_when_stopped", False),
                      outputs=outputs, pressure_plot_times=times)


def _record_width(vehicles) -> int:
    """Values in one output record (the kernel records every output of :data:`OUTPUTS`)."""
    n, nl = len(vehicles), sum(v.is_loco for v in vehicles)
    per = {"vehicle": n, "coupler": n - 1, "locomotive": nl, "wheelset": len(Locomotive.STATES) * nl, "train": 1}
    return sum(per[o.per] for o in OUTPUTS)
