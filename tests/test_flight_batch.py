"""The batched flight (qft.flight.batch) against the reference loop, its numpy fallback, Monte-Carlo, CLI input."""

import copy
import json
import os

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SPECS

from qft.flight import batch, load_flight_spec
from qft.flight.fuzzy import FuzzyPD
from qft.flight.metrics import case_distributions, distribution
from qft.flight.model import family, sample_family
from qft.flight.run import _exported_filters, fly_many
from qft_cli.main import cli

FLIGHT = os.path.join(SPECS, "quadrotor.yaml")
#: Every state of every case over the whole flight (m, m/s, rad, rad/s; rotor speeds ~1000 rad/s).
STATE_TOL = 1e-9
#: Every configuration the simulator flies, attitude loops of both kinds (exported filters, firmware).
RUNS = [("qft", "fuzzy"), ("ardupilot", "ardupilot"), ("px4", "fuzzy")]


@pytest.fixture(scope="module")
def short():
    fl = copy.deepcopy(load_flight_spec(FLIGHT))
    fl["family"] = {"inertia_points": 2, "km_points": 1, "spread": 0.25}
    _, export = _exported_filters(fl["_design_path"], 400.0, "tustin")
    return fl, export


def _fly(fl, export, scenario, duration, batched, runs=RUNS):
    fl = copy.deepcopy(fl)
    fl["scenarios"].setdefault(scenario, {})["duration_s"] = duration
    return fly_many(fl, scenario, export, runs, batched=batched, state_every=1)


def _square_equal(fl, export, duration):
    ref = _fly(fl, export, "square", duration, batched=False)
    new = _fly(fl, export, "square", duration, batched=True)
    for run in RUNS:
        a, b = ref[run][0], new[run][0]
        assert a["state"].shape == b["state"].shape == (2, int(round(duration / 5e-4)), 16)
        assert np.max(np.abs(a["state"] - b["state"])) <= STATE_TOL, run
        for key in ("t", "x", "roll", "pitch_d", "U1", "U3"):
            assert np.max(np.abs(a[key] - b[key])) <= STATE_TOL, (run, key)
        for axis, row in ref[run][1]["summary"].items():                 # the metrics follow
            assert new[run][1]["summary"][axis] == pytest.approx(row, rel=1e-6, abs=1e-12), (run, axis)


@pytest.mark.skipif(not batch.HAVE_NUMBA, reason="numba not installed (the fast extra)")
def test_batched_equals_the_reference_loop_in_every_state(short):
    # the square (position mode, three configurations in one run), every RK4 step of 0.6 s
    _square_equal(*short, 0.6)


@pytest.mark.slow
@pytest.mark.skipif(not batch.HAVE_NUMBA, reason="numba not installed (the fast extra)")
def test_batched_equals_the_reference_loop_over_a_longer_square(short):
    # 4 s: the first side's acceleration, every RK4 step
    _square_equal(*short, 4.0)


@pytest.mark.skipif(not batch.HAVE_NUMBA, reason="numba not installed (the fast extra)")
def test_batched_step_and_disturbance_equal_the_reference(short):
    # attitude mode (the steps) and a body torque disturbance; the pendulum is released at 0.5 s
    fl, export = short
    fl = copy.deepcopy(fl)
    fl["scenarios"]["step"] = {"amplitudes_deg": [5, 25], "t_step_s": 0.1, "duration_s": 0.4}
    fl["scenarios"]["disturbance"] = {"duration_s": 0.5, "release_s": 0.1, "altitude_m": 5.0}
    for scenario, runs in (("step", [("qft", "fuzzy")]), ("disturbance", [("ardupilot", "ardupilot")])):
        ref = fly_many(fl, scenario, export, runs, batched=False, state_every=1)
        new = fly_many(fl, scenario, export, runs, batched=True, state_every=1)
        for run in runs:
            assert np.max(np.abs(ref[run][0]["state"] - new[run][0]["state"])) <= STATE_TOL, (scenario, run)
        assert ref[runs[0]][1]["scenario"] == new[runs[0]][1]["scenario"]


def test_numpy_fallback_equals_the_compiled_kernel(short, monkeypatch):
    # the fallback alone when numba is absent; against the compiled kernel when it is there
    fl, export = short
    if batch.HAVE_NUMBA:
        fast = _fly(fl, export, "square", 0.3, batched=True)
    monkeypatch.setitem(batch._USE, "numba", False)
    slow = _fly(fl, export, "square", 0.3, batched=True)
    ref = _fly(fl, export, "square", 0.3, batched=False)
    for run in RUNS:
        assert np.max(np.abs(slow[run][0]["state"] - ref[run][0]["state"])) <= STATE_TOL, run
        if batch.HAVE_NUMBA:
            assert np.max(np.abs(slow[run][0]["state"] - fast[run][0]["state"])) <= STATE_TOL, run


def test_fuzzy_eval_matches_the_fuzzy_controller(monkeypatch):
    f = FuzzyPD(3.0, 1.0, 15.0)
    rng = np.random.default_rng(3)
    e, d = rng.uniform(-8, 8, 1500), rng.uniform(-3, 3, 1500)     # enough rows for the threaded path
    e[:3], d[:3] = [0.0, -6.0, 6.0], [0.5, -1.0, 1.0]         # the worked example's point and both shoulders
    want = f(e, d)
    np.testing.assert_allclose(batch.fuzzy_eval(f, e, d), want, rtol=0, atol=1e-12 * f.output_step)
    if batch.HAVE_NUMBA:
        monkeypatch.setenv("QFT_THREADS", "1")
        one = batch.fuzzy_eval(f, e, d)
        monkeypatch.setenv("QFT_THREADS", "2")
        np.testing.assert_array_equal(batch.fuzzy_eval(f, e, d), one)
    monkeypatch.setitem(batch._USE, "numba", False)
    np.testing.assert_array_equal(batch.fuzzy_eval(f, e, d), want)


def test_active_sections_skips_identities_and_marks_zero_outputs():
    # hand case: one row, roll axis; slot 0 = [identity, real section], slot 1 has a zero section
    b = np.zeros((1, 2, 6, 2, 3))
    a = np.zeros((1, 2, 6, 2, 3))
    b[..., 0] = a[..., 0] = 1.0                       # every section an identity ...
    b[0, 0, 0, 1] = [0.5, 0.25, 0.0]                  # ... but the second of slot 0
    a[0, 0, 0, 1] = [1.0, -0.5, 0.0]
    b[0, 0, 1, 0] = 0.0                               # slot 1: a zero section first
    ns = batch.active_sections(b, a)
    assert ns.shape == (1, 2, 6)
    assert ns[0, 0, 0] == 1 and ns[0, 0, 1] == -1
    assert np.all(ns[0, 0, 2:] == 0) and np.all(ns[0, 1] == 0)
    np.testing.assert_array_equal(b[0, 0, 0, 0], [0.5, 0.25, 0.0])     # the acting section moved first
    np.testing.assert_array_equal(a[0, 0, 0, 0], [1.0, -0.5, 0.0])
    np.testing.assert_array_equal(b[0, 0, 0, 1], [1.0, 0.0, 0.0])


def test_use_numba_refuses_without_numba(monkeypatch):
    monkeypatch.setattr(batch, "HAVE_NUMBA", False)
    with pytest.raises(RuntimeError, match="numba is not installed"):
        batch.use_numba(True)


def test_sample_family_is_seeded_and_inside_the_box():
    v = load_flight_spec(FLIGHT)["vehicle"]
    a, ca = sample_family(v, 500, np.random.default_rng(7), 0.25)
    b, cb = sample_family(v, 500, np.random.default_rng(7), 0.25)
    c, _ = sample_family(v, 500, np.random.default_rng(8), 0.25)
    assert ca == cb and not np.array_equal(a.km, c.km)
    grid, _ = family(v, 2, 2, 0.25)                            # the box's corners
    assert np.all(a.km >= grid.km.min()) and np.all(a.km <= grid.km.max())
    assert np.all(a.I >= grid.I.min(axis=0)) and np.all(a.I <= grid.I.max(axis=0))
    s = np.array([x["inertia_scale"] for x in ca])
    assert abs(s.mean() - 1.0) < 0.03 and s.min() < 0.77 and s.max() > 1.23   # uniform over 0.75 .. 1.25
    with pytest.raises(ValueError, match="n: expected a positive whole number"):
        sample_family(v, 0, np.random.default_rng(0))


def test_distribution_hand_case():
    d = distribution([4.0, 1.0, 3.0, 2.0])
    assert d == pytest.approx({"mean": 2.5, "worst": 4.0, "p5": 1.15, "p50": 2.5, "p95": 3.85}, abs=1e-12)
    m = {"cases": [{"peak_deg": 1.0, "attenuation_s": 0.5}, {"peak_deg": 3.0, "attenuation_s": 0.7}]}
    out = case_distributions("disturbance", m)
    assert out["peak_deg"]["worst"] == 3.0 and out["attenuation_s"]["mean"] == pytest.approx(0.6)


@pytest.mark.parametrize("args, option", [
    (["--cases", "0"], "--cases"), (["--cases", "x"], "--cases"), (["--cases", "100000"], "--cases"),
    (["--cases", "3", "--seed", "-1"], "--seed"), (["--cases", "3", "--seed", "1.5"], "--seed"),
    (["--seed", "4"], "--seed"),
])
def test_cli_bad_cases_and_seed_exit_2_naming_the_option(tmp_path, args, option):
    res = CliRunner().invoke(cli, ["simulate", FLIGHT, "--scenario", "disturbance", "--out", str(tmp_path / "o"),
                                   *args])
    assert res.exit_code == 2, res.output
    assert option in res.output
    assert not (tmp_path / "o").exists()


def test_cli_chirp_refuses_monte_carlo(tmp_path):
    res = CliRunner().invoke(cli, ["simulate", FLIGHT, "--scenario", "chirp", "--cases", "3", "--out",
                                   str(tmp_path / "o")])
    assert res.exit_code == 2 and "--cases" in res.output


@pytest.mark.slow
def test_cli_monte_carlo_reports_the_distribution(tmp_path):
    spec = tmp_path / "flight.yaml"
    from pathlib import Path

    text = Path(FLIGHT).read_text().replace("design: pitch_handshaped.yaml",
                                       f"design: {os.path.join(SPECS, 'pitch_handshaped.yaml')}")
    spec.write_text(text.replace("disturbance: {duration_s: 6.0, release_s: 2.0", "disturbance: {duration_s: 2.0, "
                                                                                 "release_s: 0.5"))
    res = CliRunner().invoke(cli, ["simulate", str(spec), "--scenario", "disturbance", "--cases", "5", "--seed", "3",
                                   "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    mc = m["monte_carlo"]
    assert mc["cases"] == 5 and mc["seed"] == 3 and len(m["cases"]) == 5
    d = mc["distribution"]["qft attitude + fuzzy position"]["peak_deg"]
    assert d["worst"] == pytest.approx(max(c["peak_deg"] for c in m["cases"]))
    assert d["p5"] <= d["p50"] <= d["p95"] <= d["worst"]
    assert "Monte-Carlo: 5 cases" in res.output and "peak_deg mean" in res.output


@pytest.mark.skipif(not batch.HAVE_NUMBA, reason="numba not installed (the fast extra)")
def test_threads_do_not_change_the_result(short):
    from qft.flight.run import _cases, _controllers
    from qft.flight.scenarios import scenario_from_spec

    fl, export = short
    fl = copy.deepcopy(fl)
    fl["family"] = {"inertia_points": 2, "km_points": 2, "spread": 0.25}
    fl["scenarios"]["square"]["duration_s"] = 0.2
    veh, _, _ = _cases(fl, "square", None)

    def groups():
        return [batch.Group(veh, *_controllers(fl, veh.n, export, a, p, None, compiled=True),
                            scenario_from_spec("square", fl["scenarios"])) for a, p in RUNS]
    one, two = batch.run_batched(groups(), threads=1), batch.run_batched(groups(), threads=2)
    for h1, h2 in zip(one, two):
        for key in h1:
            np.testing.assert_array_equal(h1[key], h2[key])


@pytest.mark.skipif(not batch.HAVE_NUMBA, reason="numba not installed (the fast extra)")
def test_a_stack_designs_firmware_loop_with_a_delay_equals_the_reference():
    # the setpoint prefilter, the acceleration feed-forward (PX4) and a 2-tick delay line
    from dataclasses import replace

    from qft.flight.run import _cases, _controllers, run_scenario
    from qft.flight.scenarios import scenario_from_spec
    from qft.spec import load
    from qft.stack.stepper import FirmwareStepper

    fl = copy.deepcopy(load_flight_spec(os.path.join(SPECS, "quadrotor_px4.yaml")))
    fl["family"] = {"inertia_points": 2, "km_points": 1, "spread": 0.25}
    fl["scenarios"]["step"] = {"amplitudes_deg": [10], "t_step_s": 0.05, "duration_s": 0.3}
    _, export = _exported_filters(fl["_design_path"], 400.0, "tustin")
    stack = load(fl["_design_path"])[1].stack
    veh, _, amps = _cases(fl, "step", None)

    def configured():
        att, pos = _controllers(fl, veh.n, export, "qft", "fuzzy", stack, compiled=True)
        for ax, s in att.axes.items():
            att.axes[ax] = FirmwareStepper(replace(s.loop, delay_samples=2), veh.n)
        return att, pos
    att, pos = configured()
    assert att.axes["pitch"].setpoint is not None and att.axes["pitch"].accel is not None
    ref = run_scenario("step", veh, att, pos, scenario_from_spec("step", fl["scenarios"], amps), state_every=1)
    att, pos = configured()
    new = batch.run_batched([batch.Group(veh, att, pos, scenario_from_spec("step", fl["scenarios"], amps))],
                            state_every=1)[0]
    assert np.max(np.abs(ref["state"] - new["state"])) <= STATE_TOL
    assert np.max(np.abs(ref["U3"])) > 0
