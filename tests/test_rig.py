"""The coupler test rig (symtrain.simulation.rig) against hand-derived cases."""
import numpy as np
import pytest

from symtrain.input.catalogue import Catalogue
from symtrain.simulation import rig

CAT = Catalogue.bundled()


def linear(k=5e6, c=0.0, slack=0.0):
    e = CAT.couplers["linear"]
    from dataclasses import replace
    from types import MappingProxyType
    return replace(e, params=MappingProxyType(dict(e.params, stiffness=k, damping=c, slack=slack)))


@pytest.mark.parametrize("other", [80e3, None])
def test_impact_of_two_masses_through_a_spring(other):
    """Undamped spring k, masses m and m2 (or a wall): peak force v sqrt(k m_red), contact
    for half a period pi sqrt(m_red / k), separation at the approach speed."""
    k, m, v = 5e6, 20e3, 2.0
    r = rig.impact(linear(k), m, v, other, step=1e-4, duration=1.0)
    m_red = m if other is None else m * other / (m + other)
    assert r.peak_force == pytest.approx(v * np.sqrt(k * m_red), rel=1e-5)
    assert r.contact_time == pytest.approx(np.pi * np.sqrt(m_red / k), abs=2e-4)
    assert r.restitution == pytest.approx(1.0, abs=1e-4)
    assert abs(r.absorbed) < 1e-4 * 0.5 * m_red * v * v


def test_damper_dissipates_pi_c_omega_amplitude_squared_per_cycle():
    """F = k delta + c ddelta through delta = A sin(w t): the spring returns what it takes,
    the damper dissipates pi c w A^2 per cycle."""
    k, c, A, f = 5e6, 2e5, 0.01, 2.0
    r = rig.drive(linear(k, c), rig.sine(A, f, cycles=2, points_per_cycle=2000), step=2.5e-4)
    assert r.dissipated == pytest.approx(2 * np.pi * c * (2 * np.pi * f) * A * A, rel=2e-3)


def test_spring_cycle_takes_half_k_a_squared_and_returns_it():
    k, A = 5e6, 0.05
    r = rig.drive(linear(k), rig.cycle(A, 1e-2), step=1e-2)
    assert r.input_energy == pytest.approx(0.5 * k * A * A, rel=1e-9)
    assert r.dissipated == pytest.approx(0.0, abs=1e-6 * r.input_energy)
    assert r.specified is None                       # no catalogue loop for a linear coupler


@pytest.mark.parametrize("name,amplitude", [("uic_screw", 0.08), ("dac", 0.05)])
@pytest.mark.parametrize("rate", [1e-3, 0.1])
def test_quasi_static_loop_is_the_catalogue_loop_at_every_rate(name, amplitude, rate):
    """Issue 9: with the stick-slip friction element the draw gear (UIC) and the draft
    gears (DAC) dissipate the specified loop area and take the specified input energy within
    1 %, at 1 mm/s as at 100 mm/s (the regularised sign they replace gave 2 % (UIC) and 10 %
    (DAC) of the loop at 1 mm/s)."""
    # 0.01 mm per step at 1 mm/s: the exact element's energies are the same at 1 ms and 10 ms
    # steps (measured: -0.26 % / -0.75 % of the loop either way), at a tenth of the cost
    r = rig.drive(CAT.couplers[name], rig.cycle(amplitude, rate), step=1e-2 if rate < 1e-2 else 1e-3)
    sp = r.specified
    assert r.input_energy == pytest.approx(sp["input_J"], rel=0.01)
    assert r.dissipated == pytest.approx(sp["dissipated_J"], rel=0.01)
    # the smooth variant (gradients: the same element, clips smoothed over 1 kN, so it slides
    # ~0.5 kN below the limit): measured 6 % (UIC) and 1 % (DAC) less loop at 1 mm/s
    if rate == 1e-3:
        smooth = rig.drive(CAT.couplers[name], rig.cycle(amplitude, rate), step=1e-3, exact=False)
        assert smooth.dissipated == pytest.approx(r.dissipated, rel=0.08)
        assert smooth.dissipated < r.dissipated
        assert smooth.input_energy == pytest.approx(r.input_energy, rel=0.03)


@pytest.mark.parametrize("name,hold", [("uic_screw", 0.05), ("dac", 0.03)])
def test_draft_gear_holds_a_steady_deflection_without_creep(name, hold):
    """Stretched to a deflection and held: the force stays on the loading branch (the
    friction element sticks), no relaxation towards the mean curve."""
    t = np.array([0.0, hold / 0.01, hold / 0.01 + 100.0])
    r = rig.drive(CAT.couplers[name], (t, np.array([0.0, hold, hold])), step=1e-3)
    held = r.F[r.t > t[1] + 1.0]
    assert np.ptp(held) <= 1e-9 * held.max()
    assert held[-1] == pytest.approx((1 + r.specified["beta"]) * r.mean[-1], rel=0.02)


@pytest.mark.parametrize("name,true", [
    ("uic_screw", {"drawgear_preload": 30e3, "drawgear_stiffness": 5.5e6, "drawgear_hysteresis": 0.27}),
    ("dac", {"draftgear_preload": 40e3, "draftgear_stiffness_initial": 6e6, "draftgear_stiffness_final": 18e6,
             "unloading_ratio": 0.5})])
def test_fit_recovers_the_parameters_of_a_measured_loop(name, true, tmp_path):
    """A loop 'measured' on the rig with other parameters (exact law, written as the rig's
    CSV), fitted from the catalogue values by least squares on the smooth law's gradients:
    the parameters come back within 3 % and the residual is a fraction of a per cent."""
    from dataclasses import replace
    from types import MappingProxyType
    e = CAT.couplers[name]
    meas = rig.drive(replace(e, params=MappingProxyType({**e.params, **true})), rig.cycle(0.05, 0.01), step=5e-3)
    path = tmp_path / "loop.csv"
    path.write_text("t_s,deflection_m,force_N\n" + "".join(f"{a:.17g},{b:.17g},{c:.17g}\n" for a, b, c in
                                                             zip(meas.t, meas.delta, meas.F)))
    t, d, F = rig.read_loop(path)
    r = rig.fit(e, t, d, F)
    assert r.rms_start > 0.05 * r.peak and r.rms < 0.005 * r.peak
    for k, v in true.items():
        assert r.values[k] == pytest.approx(v, rel=0.03), k


@pytest.mark.parametrize("argv, says", [
    (["--amplitude", "2 mm"], "no force"),                              # inside the slack: nothing to measure
    (["--history", "sine", "--cycles", "10000000"], "cycles"),          # refused before 30 GiB are allocated
    (["--rate", "1e300 m/s"], "rate"),
    (["--amplitude", "5 m"], "amplitude"),
    (["--impact", "--duration", "20 ms"], "still in contact"),          # a cut-off impact is no result
    (["--fit", "/dev/zero"], "not a regular file"),                     # read until the OOM killer, before
])
def test_rig_refuses_nonsense_in_one_line_before_writing(argv, says, capsys, tmp_path):
    from symtrain.cli import main
    assert main(["rig", "--coupler", "uic_screw", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0] and "Traceback" not in err[0], err
    assert not (tmp_path / "out").exists()


def test_rig_fit_refuses_malformed_loops_and_a_users_folder(capsys, tmp_path):
    from symtrain.cli import main
    big, dup = tmp_path / "big.csv", tmp_path / "dup.csv"
    big.write_text("deflection_m,force_N\n" + "1" * 200_000 + ",2\n1,2\n")         # a 200 kB field
    dup.write_text("deflection_m,force_N,force_N\n0,1,2\n0.001,2,3\n0.002,3,4\n")  # which force_N?
    for path, says in ((big, "not a CSV table"), (dup, "more than once")):
        assert main(["rig", "--coupler", "uic_screw", "--fit", str(path), "--out", str(tmp_path / "o")]) == 2
        assert says in capsys.readouterr().err
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep")
    assert main(["rig", "--coupler", "uic_screw", "--out", str(user)]) == 2      # refused before the run
    assert "not written by symtrain" in capsys.readouterr().err
    assert [p.name for p in user.iterdir()] == ["notes.txt"]


def test_a_hysteresis_above_one_is_refused():
    """beta > 1 makes the draw gear's unloading branch push: refused like any out-of-range value."""
    from symtrain.components.coupler import BufferScrewCoupler
    beta = next(p for p in BufferScrewCoupler.PARAMS if p.name == "drawgear_hysteresis")
    assert beta.check(0.6) is None and beta.check(1.0) is None
    assert "must be <=" in beta.check(207.96)


def test_ctrl_c_stops_the_rig_at_once(tmp_path):
    """SIGINT during a long loop (8 million steps; ~0.5 s to stop, measured): exit 130, nothing
    written (before, the run went on to its end, wrote its results and exited 0)."""
    import signal
    import subprocess
    import sys
    import time
    run = "import sys; from symtrain.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", run, "rig", "--coupler", "uic_screw", "--cycles", "60",
                             "--out", str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    time.sleep(4.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


def test_rig_results_save_plot_and_load_back(tmp_path):
    """A loop and an impact save their folders (history, trajectory, summary, figure) and
    load back with the same arrays, summary and report (the house pattern of core/saved.py)."""
    loop = rig.drive(CAT.couplers["uic_screw"], rig.cycle(0.02, 0.02), step=1e-3)
    hit = rig.impact(CAT.couplers["uic_screw"], 80e3, 5 / 3.6, duration=1.0)
    for res, fig in ((loop, "loop.png"), (hit, "impact.png")):
        folder = res.save(tmp_path / fig)
        assert sorted(p.name for p in folder.iterdir()) == [".symtrain", "history.csv", fig, "summary.json",
                                                            "trajectory.npz"]
        back = type(res).load(folder)
        for name in ("t", "delta", "ddelta", "F"):
            assert np.array_equal(getattr(back, name), getattr(res, name)), name
        assert back.summary() == res.summary() and back.report() == res.report()
        assert len(repr(back).splitlines()) == 1 and len(repr(back)) < 300


def test_a_fit_saves_plots_and_loads_back(tmp_path):
    """rig --fit in the house pattern: the fit's folder holds the fitted type as a
    coupler_types entry (its values, printed to 6 digits, read back to the fit's), the
    measured history and the fitted law through it, the summary and the figure; it loads
    back with the same arrays, summary, report and entry."""
    import yaml

    from symtrain.input.units import parse_quantity
    e = CAT.couplers["uic_screw"]
    meas = rig.drive(e, rig.cycle(0.04, 0.02), step=1e-2)
    F = meas.F * 1.1 + 2e3                                  # "measured": stiffer, offset
    res = rig.fit(e, meas.t, meas.delta, F, source="loop.csv")
    folder = res.save(tmp_path / "fit")
    assert sorted(p.name for p in folder.iterdir()) == [".symtrain", "coupler_types.yaml", "fit.png",
                                                        "summary.json", "trajectory.npz"]
    back = rig.FitResult.load(folder)
    for name in ("t", "delta", "F_meas"):
        assert np.array_equal(getattr(back, name), getattr(res, name)), name
    assert back.summary() == res.summary() and back.report() == res.report()
    assert dict(back.entry.params) == dict(res.entry.params) and back.kind == "uic_screw"
    assert repr(back).startswith("FitResult(uic_screw: fitted to loop.csv") and "\n" not in repr(back)
    entry = yaml.safe_load((folder / "coupler_types.yaml").read_text())["uic_screw_fitted"]
    assert entry["base"] == "uic_screw"
    dims = {p.name: p.dimension for p in rig.COUPLERS["uic_screw"].PARAMS}
    for k, v in res.values.items():
        got = entry["params"][k]
        assert (got if dims[k] == "ratio" else parse_quantity(got, dims[k])) == pytest.approx(v, rel=1e-5), k   # printed to 6 digits
    with np.load(folder / "trajectory.npz") as z:
        assert np.sqrt(np.mean((z["F_fitted"][1:] - z["F_meas"][1:]) ** 2)) == res.rms_exact
    # the exact law's residual is reported beside the smooth one the fit minimised: near it, not it
    assert res.rms_exact == pytest.approx(res.rms, rel=0.2) and res.rms_exact != res.rms
