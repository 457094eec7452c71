"""Each component against hand calculations (values worked out in the comments)."""
import math

import casadi as ca
import numpy as np
import pytest

from symtrain.input.catalogue import Catalogue
from symtrain.components._law import Law
from symtrain.components.adhesion import hertz, kalker_c11, polach_force
from symtrain.components.coupler import (BufferScrewCoupler, DigitalAutomaticCoupler, ElastomerHookCoupler, LinearCoupler,
                                         StaticBufferCoupler, StaticCoupler,
                                         pwl3_inverse, series_drawgear_table)
from symtrain.components.locomotive import Locomotive
from symtrain.components.vehicle import BLOCK_LAWS, Vehicle, brake_force
from symtrain.core.options import Smoothing
from symtrain.model.pack import curve_resistance

EXACT = Law(Smoothing())
CAT = Catalogue()


def phys(name, **over):
    return {**CAT.couplers[name].params, **over}


def coupler_force(cls, ph, delta, ddelta=0.0, s=None, law=EXACT):
    """Force and state rates; states default to relaxed, a friction element unloaded."""
    f = cls.function(law)
    s = np.array(cls.initial_states(ph, delta), dtype=float) if s is None else s
    F, sd = f(delta, ddelta, s, cls.pack(ph))
    return float(F), np.array(sd).ravel()


def test_buffer_compression_static():
    # 50 mm approach -> 25 mm per buffer (two in series); preload fully built (x > 0.5 mm):
    # F = -2 (F_p + k_s x) = -2 (20 kN + 2.3 MN/m * 0.025 m) = -155 kN
    ph = phys("uic_screw")
    F, _ = coupler_force(BufferScrewCoupler, ph, -0.05)
    assert F == pytest.approx(-155e3, rel=1e-12)
    # beyond the stroke the end stop adds k_end (x - s_max): x = 0.11 -> +1e8 * 0.005
    F, _ = coupler_force(BufferScrewCoupler, ph, -0.22)
    assert F == pytest.approx(-2 * (20e3 + 2.3e6 * 0.11 + 1e8 * 0.005), rel=1e-12)


def test_buffer_preload_builds_up_continuously():
    ph = phys("uic_screw")
    # x = 0.25 mm (half the onset): preload half built
    F, _ = coupler_force(BufferScrewCoupler, ph, -0.0005)
    assert F == pytest.approx(-2 * (10e3 + 2.3e6 * 0.00025), rel=1e-12)
    F0, _ = coupler_force(BufferScrewCoupler, ph, 0.0)
    assert F0 == 0.0


def test_maxwell_elements_and_rate_dependence():
    ph = phys("uic_screw")
    # closing at 0.2 m/s -> each buffer at 0.1 m/s: dF_mj/dt = k_j * 0.1 - F_mj * k_j / c_j
    s = np.array([5e3, 2e3, -0.05])          # Maxwell forces, the draw-gear friction anchor
    _, sd = coupler_force(BufferScrewCoupler, ph, -0.05, -0.2, s)
    assert sd[0] == pytest.approx(5e6 * 0.1 - 5e3 * 5e6 / 1e5, rel=1e-12)
    assert sd[1] == pytest.approx(2e6 * 0.1 - 2e3 * 2e6 / 1e6, rel=1e-12)
    F, _ = coupler_force(BufferScrewCoupler, ph, -0.05, 0.0, s)
    assert F == pytest.approx(-2 * (77.5e3 + 7e3), rel=1e-12)   # Maxwell forces add per buffer


def test_buffer_friction_with_misalignment():
    ph = phys("uic_screw", buffer_misalignment=math.radians(3))
    # fast closing: regularised sign ~ 1 -> F_f = mu tan(phi) (F_p + k_s x) per buffer
    F, _ = coupler_force(BufferScrewCoupler, ph, -0.05, -10.0)
    sgn = 5.0 / math.sqrt(5.0 ** 2 + 0.002 ** 2)
    expect = -2 * 77.5e3 * (1 + 0.2 * math.tan(math.radians(3)) * sgn)
    assert F == pytest.approx(expect, rel=1e-12)


def test_draw_gear_series_law_and_slack():
    ph = phys("uic_screw", drawgear_hysteresis=0.0, drawgear_damping=0.0)
    k1, k2, k3, y1, y2 = series_drawgear_table(20e3, 4e6, 0.06, 5e7, 4e7)
    assert k2 == pytest.approx(1 / (2 / 4e6 + 1 / 4e7))
    # loose coupling, slack 10 mm: no force inside the gap
    assert coupler_force(BufferScrewCoupler, ph, 0.005)[0] == 0.0
    # 10 mm beyond the slack: y = 0.01 > y1 = 0.5 mm -> F = 20 kN + k2 (y - y1)
    F, _ = coupler_force(BufferScrewCoupler, ph, 0.02)
    assert F == pytest.approx(20e3 + k2 * (0.01 - 20e3 / 4e7), rel=1e-12)
    assert pwl3_inverse(F, k1, k2, k3, y1, y2) == pytest.approx(0.01, rel=1e-12)


def test_screw_pretension_self_equilibrated():
    ph = phys("uic_screw", pretension=60e3, drawgear_hysteresis=0.0, drawgear_damping=0.0)
    d0 = BufferScrewCoupler.rest_deflection(ph)
    # buffers carry 60 kN (30 kN per side: x0 = (30 - 20) kN / 2.3 MN/m), draw gear pulls 60 kN
    assert d0 == pytest.approx(-2 * 10e3 / 2.3e6, rel=1e-12)
    F, _ = coupler_force(BufferScrewCoupler, ph, d0)
    assert abs(F) < 1e-6
    # pulled apart beyond the buffer contact, only the draw gear carries force
    F, _ = coupler_force(BufferScrewCoupler, ph, 0.001)
    assert F > 60e3


def test_simple_coupler_matches_static_uic_law():
    for d in (-0.08, -0.03, -0.0002, 0.004, 0.03, 0.09):
        a, _ = coupler_force(BufferScrewCoupler, phys("uic_screw", drawgear_hysteresis=0.0, drawgear_damping=0.0), d)
        b, _ = coupler_force(StaticCoupler, phys("uic_static", drawgear_damping=0.0), d)
        assert a == pytest.approx(b, rel=1e-12, abs=1e-9)


def test_dac_symmetric_with_small_slack():
    ph = phys("dac", damping=0.0)
    for d in (0.004, 0.02, 0.04, 0.07):
        Fp, _ = coupler_force(DigitalAutomaticCoupler, ph, d)
        Fm, _ = coupler_force(DigitalAutomaticCoupler, ph, -d)
        assert Fp == pytest.approx(-Fm, rel=1e-12) and Fp > 0
    assert coupler_force(DigitalAutomaticCoupler, ph, 0.0015)[0] == 0.0   # inside 2 mm play
    # y = 20 mm: F = 30 kN + 5 MN/m * 0.02 (below the 30 mm knee)
    assert coupler_force(DigitalAutomaticCoupler, ph, 0.022)[0] == pytest.approx(130e3, rel=1e-12)
    # unloading is softer than loading (ratio 0.6): the friction element slid from below
    # (anchor behind the deflection) or from above
    load, _ = coupler_force(DigitalAutomaticCoupler, ph, 0.022, 0.0, np.array([0.022 - 0.01]))
    unload, _ = coupler_force(DigitalAutomaticCoupler, ph, 0.022, 0.0, np.array([0.022 + 0.01]))
    assert unload / load == pytest.approx(0.6, rel=1e-12)
    # between, the element sticks: k_t (delta - z), here 1000 MN/m x 10 um = 10 kN
    mid, _ = coupler_force(DigitalAutomaticCoupler, ph, 0.022, 0.0, np.array([0.022 - 1e-5]))
    assert mid == pytest.approx(130e3 + 10e3, rel=1e-9)


@pytest.mark.parametrize("cls,name", [(BufferScrewCoupler, "uic_screw"), (StaticCoupler, "uic_static"), (StaticBufferCoupler, "uic_static_buffers"), (ElastomerHookCoupler, "uic_elastomer_hook"), (LinearCoupler, "linear"),
                                      (DigitalAutomaticCoupler, "dac")])
def test_smooth_variant_converges_to_exact(cls, name):
    ph = phys(name)
    deltas = np.linspace(-0.12, 0.09, 57)
    errs = []
    for w in (1e-4, 1e-5, 1e-6):
        law = Law(Smoothing(enabled=True, width=w))
        errs.append(max(abs(coupler_force(cls, ph, d, 0.01, law=law)[0] - coupler_force(cls, ph, d, 0.01)[0])
                        for d in deltas))
    assert (errs[2] < errs[0] or errs[0] < 1e-6) and errs[2] < 1e3  # N, at 1 um smoothing (or exact already)


def test_hertz_worked_values():
    # physics.md 3.1 (E = 210 GPa, nu = 0.3, rail crown 0.30 m, conical tread)
    c = hertz(110.4e3, 0.46, 0.30)
    assert (c.a * 1e3, c.b * 1e3) == pytest.approx((7.40, 5.57), abs=0.01)
    c = hertz(109.1e3, 0.625, 0.30)
    assert (c.a * 1e3, c.b * 1e3) == pytest.approx((8.55, 5.25), abs=0.01)
    # circular limit: a = (3 N R / (4 E*))^(1/3), R = 0.3 m
    c = hertz(1e5, 0.3, 0.3)
    E_star = 210e9 / (2 * (1 - 0.09))
    assert c.a == pytest.approx((3 * 1e5 * 0.3 / (4 * E_star)) ** (1 / 3), rel=1e-9)
    assert c.p0 == pytest.approx(3 * 1e5 / (2 * math.pi * c.a * c.b))


def test_kalker_table():
    assert kalker_c11(1.0) == pytest.approx(4.12)
    assert kalker_c11(2.0) == pytest.approx(5.10)   # b/a = 0.5
    assert kalker_c11(0.5) == pytest.approx(3.62)


def test_polach_dry_peak():
    # physics.md 3.3: E.402B contact, c11 = 4.5, dry: peak F/Q = 0.464 at w = 0.26 m/s, V = 5 m/s
    c = hertz(109.1e3, 0.625, 0.30)
    w = np.linspace(0.01, 1.5, 3000)
    F = np.array([float(polach_force(EXACT, wi, 5.0, 109.1e3, c.a, c.b, 4.5, 80e9, 0.55, 0.4, 0.6, 1.0, 0.4, 0.0))
                  for wi in w])
    k = np.argmax(F)
    assert F[k] / 109.1e3 == pytest.approx(0.464, abs=0.003)
    assert w[k] == pytest.approx(0.26, abs=0.02)
    # odd in the slip
    assert float(polach_force(EXACT, -0.2, 5.0, 109.1e3, c.a, c.b, 4.5, 80e9, 0.55, 0.4, 0.6, 1.0, 0.4, 0.0)) == \
        pytest.approx(-float(polach_force(EXACT, 0.2, 5.0, 109.1e3, c.a, c.b, 4.5, 80e9, 0.55, 0.4, 0.6, 1.0, 0.4, 0.0)))


def _demand(**over):
    """The demanded rim effort f(u, v) of the catalogue E402B with ``over`` parameters."""
    from symtrain.input.catalogue import Catalogue
    cat = Catalogue.bundled()
    params = {**cat.vehicles["E402B"].params, **over}
    q = dict(zip(Locomotive.RUNTIME, Locomotive.pack(params, cat.adhesion["dry"], cat.contact, False)))
    u, v = ca.SX.sym("u"), ca.SX.sym("v")
    return ca.Function("d", [u, v], [Locomotive.demand(EXACT, u, v, q)])


def test_traction_and_electric_brake_curves():
    # E402B: 280 kN, 6000 kW; ED brake 150 kN, 6000 kW, fading between 3 and 10 km/h
    f = _demand()
    assert float(f(1.0, 100 / 3.6)) == pytest.approx(6e6 / (100 / 3.6))   # 216 kN power limited
    assert float(f(0.5, 50 / 3.6)) == pytest.approx(140e3)                # half of 280 kN
    assert float(f(-1.0, 50 / 3.6)) == pytest.approx(-150e3)
    assert float(f(-1.0, 6.5 / 3.6)) == pytest.approx(-75e3)              # faded half-way
    assert float(f(-1.0, 2 / 3.6)) == 0.0


def test_brake_force_worked_example():
    # physics.md 5.2: 3.8 bar, 16in cylinder, i = 8, eta = 0.85, 16 cast-iron blocks:
    # piston 47.7 kN, block force 324 kN, braking force 98 kN at standstill
    q = dict(rig=8 * 0.85, A_cyl=0.1295, F_ret=1.5e3, kb=1 / (1e3 * 16), **BLOCK_LAWS["cast_iron"])
    p, v = ca.SX.sym("p"), ca.SX.sym("v")
    f = ca.Function("b", [p, v], [brake_force(EXACT, p, v, q)])
    assert float(f(3.8e5, 0.0)) == pytest.approx(98e3, rel=0.01)
    K = (3.8e5 * 0.1295 - 1.5e3) * 6.8
    Kb = K / 16e3
    mu50 = 0.6 * (1.6 * Kb + 100) / (8 * Kb + 100) * (150 / 350)
    assert float(f(3.8e5, 50 / 3.6)) == pytest.approx(mu50 * K, rel=1e-12)
    assert float(f(0.1e5, 3.0)) == 0.0   # below the return spring


def test_curve_resistance_laws():
    assert curve_resistance(400.0, "rockl") == pytest.approx(0.650 / 345)
    assert curve_resistance(250.0, "rockl") == pytest.approx(0.500 / 220)
    assert curve_resistance(400.0, "fs800") == pytest.approx(2e-3)


def test_vehicle_force_balance_by_hand():
    f = Vehicle.function(EXACT)
    q = {n: 0.0 for n in Vehicle.RUNTIME}
    q.update(inv_m_eq=1 / 52e3, B_run=2.0, C_run=0.8)
    p = [q[n] for n in Vehicle.RUNTIME]
    h = 5e-3
    # sliding at 10 m/s: front pulls 30 kN, rear 10 kN, Coulomb 1 kN, grade 2 kN
    F_rest, a = f(10.0, 30e3, 10e3, 0.0, p, h, 2e3, 1e3)
    expect = 30e3 - 10e3 - 1e3 - 20.0 - 80.0 - 2e3
    assert float(F_rest) == pytest.approx(expect, rel=1e-12)
    assert float(a) == pytest.approx(expect / 52e3, rel=1e-12)
    # standing, pushed by 3 kN net, braked with up to 5 kN: friction holds it exactly
    F_rest, a = f(0.0, 3e3, 0.0, 0.0, p, h, 0.0, 5e3)
    assert float(a) == 0.0 and float(F_rest) == 0.0
    # standing, pushed by 8 kN against 5 kN of friction: breaks away with 3 kN
    F_rest, a = f(0.0, 8e3, 0.0, 0.0, p, h, 0.0, 5e3)
    assert float(a) == pytest.approx(3e3 / 52e3, rel=1e-12)
    # creeping at 0.1 mm/s: enough friction to stop it within the step, not to reverse it
    v = 1e-4
    _, a = f(v, 0.0, 0.0, 0.0, p, h, 0.0, 5e3)
    assert v + h * float(a) == pytest.approx(0.0, abs=1e-15)
    # at 1 mm/s the 5 kN are not enough to stop 52 t in 5 ms: plain sliding friction
    _, a = f(1e-3, 0.0, 0.0, 0.0, p, h, 0.0, 5e3)
    assert float(a) == pytest.approx(-(5e3 + 2.0 * 1e-3 + 0.8 * 1e-6) / 52e3, rel=1e-12)


def test_static_buffer_coupler_is_uic_without_buffer_rate_terms():
    """The paper's comparison model: with the buffers' Maxwell elements relaxed (states 0)
    and no plunger friction, the UIC law and the static-buffer law agree at every
    deflection and rate (draw-gear friction element unloaded); and its buffers ignore the rate."""
    uic = phys("uic_screw", drawgear_damping=0.0)
    sb = phys("uic_static_buffers", drawgear_damping=0.0)
    for d in (-0.08, -0.03, -0.0002, 0.004, 0.03, 0.09):
        for dd in (-0.2, 0.0, 0.2):
            a, _ = coupler_force(BufferScrewCoupler, uic, d, dd)
            b, _ = coupler_force(StaticBufferCoupler, sb, d, dd)
            assert a == pytest.approx(b, rel=1e-12, abs=1e-9)
    # in compression the force does not depend on the rate (no Maxwell, no friction)
    assert coupler_force(StaticBufferCoupler, sb, -0.03, 0.5)[0] == coupler_force(StaticBufferCoupler, sb, -0.03, -0.5)[0]
    # in tension the draw-gear hysteresis is kept: loading above unloading by (1 + b)/(1 - b)
    up, down = (coupler_force(StaticBufferCoupler, sb, 0.03, 0.0, np.array([0.03 + dz]))[0] for dz in (-0.01, 0.01))
    b = sb["drawgear_hysteresis"]
    assert up / down == pytest.approx((1 + b) / (1 - b), rel=1e-12)


def test_table_traction_reproduces_its_table():
    """A measured traction curve and ED-brake curve replace the idealised laws: the demand
    passes through every knot, is linear between knots and holds beyond the last."""
    tr = ((0.0, 300e3), (20 / 3.6, 290e3), (60 / 3.6, 250e3), (100 / 3.6, 180e3), (140 / 3.6, 120e3))
    ed = ((0.0, 0.0), (5 / 3.6, 40e3), (15 / 3.6, 160e3), (120 / 3.6, 90e3))
    f = _demand(traction_curve=tr, ed_brake_curve=ed)
    for v, F in tr:
        assert float(f(1.0, v)) == pytest.approx(F, rel=1e-12)
        assert float(f(0.5, v)) == pytest.approx(0.5 * F, rel=1e-12)
    for v, F in ed:
        assert float(f(-1.0, v)) == pytest.approx(-F, rel=1e-12, abs=1e-6)
    v = 40 / 3.6                                     # half-way between two knots
    assert float(f(1.0, v)) == pytest.approx(270e3, rel=1e-12)
    assert float(f(1.0, 200 / 3.6)) == pytest.approx(120e3, rel=1e-12)   # held beyond
    assert float(f(1.0, -60 / 3.6)) == pytest.approx(250e3, rel=1e-12)   # by |v| backwards


def test_curve_parameters_are_validated():
    from symtrain.core.errors import InputError
    from factories import build, train_dict
    for curve, msg in (([["5 km/h", "1 kN"], ["10 km/h", "1 kN"]], "start at 0"),
                       ([["0 km/h", "1 kN"], ["0 km/h", "1 kN"]], "increase"),
                       ([["0 km/h", "-1 kN"], ["10 km/h", "1 kN"]], "not negative"),
                       ([["0 km/h", "1 kN"]], "2 to 16"),
                       ([["0 km/h", "1 kN", "x"]], "pairs"),
                       ([["0 km/h", "1 m"], ["1 km/h", "1 kN"]], "force")):
        d = train_dict([{"type": "T", "role": "lead"}, {"type": "Sgmmns"}],
                       vehicle_types={"T": {"base": "E402B", "params": {"traction_curve": curve}}})
        with pytest.raises(InputError, match=msg):
            build(d)


def test_elastomer_hook_against_hand_calculation():
    """The paper's hook: nonlinear spring in parallel with a nonlinear damper (catalogue
    uic_elastomer_hook; loose coupling with 10 mm slack, so y = delta - 10 mm)."""
    from symtrain.components.coupler import ElastomerHookCoupler as H
    ph = phys("uic_elastomer_hook")
    # y = 40 mm, at rest: F = 20 kN + 3.6 MN/m * 0.04 m * (1 + (40/80)^2) = 20 + 180 = 200 kN
    F, _ = coupler_force(H, ph, 0.050)
    assert F == pytest.approx(200e3, rel=1e-12)
    # progressive: tangent stiffness k_h (1 + 3 y^2 / y_c^2) = 3.6 MN/m * 1.75 = 6.3 MN/m
    k = (coupler_force(H, ph, 0.050 + 1e-6)[0] - coupler_force(H, ph, 0.050 - 1e-6)[0]) / 2e-6
    assert k == pytest.approx(6.3e6, rel=1e-6)
    # degressive damper: F_d = c_h v_c z / (z^2 + eps^2)^((1 - a)/2), z = v / v_c
    for v in (0.01, 0.1, 1.0):
        z, eps2 = v / 0.1, (0.001 / 0.1) ** 2
        Fd = 200e3 * 0.1 * z / (z * z + eps2) ** 0.35
        assert coupler_force(H, ph, 0.050, v)[0] - 200e3 == pytest.approx(Fd, rel=1e-12)
    assert coupler_force(H, ph, 0.050, 1.0)[0] - 200e3 == pytest.approx(20e3 * 10 ** 0.3, rel=1e-3)
    # unloading fast: the elastomer cannot push (force >= 0 on the draw path)
    assert coupler_force(H, ph, 0.012, -5.0)[0] == 0.0
    # within the slack nothing acts; in compression the buffers are the UIC ones
    assert coupler_force(H, ph, 0.005)[0] == 0.0
    uic = phys("uic_screw")
    for d in (-0.03, -0.08):
        assert coupler_force(H, ph, d, 0.1)[0] == pytest.approx(coupler_force(BufferScrewCoupler, uic, d, 0.1)[0])
    # a screw pre-tension: at rest the buffers and the hook balance
    pt = dict(ph, pretension=100e3)
    d0 = H.rest_deflection(pt)
    assert abs(coupler_force(H, pt, d0)[0]) < 1.0
