"""Fuzzy controller, nonlinear model, flight scenarios and time-domain validation."""

import copy
import math
import os

import control
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SPECS

from qft.export import run_export
from qft.flight import fly, load_flight_spec
from qft.flight.controllers import SOSBank
from qft.flight.fuzzy import RULES, FuzzyPD, memberships
from qft.flight.metrics import error_average_deviation, mse
from qft.flight.model import derivatives, family, rotation
from qft.flight.scenarios import pendulum_torque
from qft.spec import load
from qft.timedomain import time_validation
from qft_cli.main import cli

FLIGHT = os.path.join(SPECS, "quadrotor.yaml")


def test_fuzzy_worked_example_of_section_4_2():
    # error 0 m, rate 0.5 m/s: rule 1 (ZR, ZR -> ZR) and rule 2 (ZR, PB -> PS) fire at 0.5 each
    f = FuzzyPD(error_step=2.0, rate_step=1.0, output_step=10.0)
    w = f.rule_strengths(np.array([0.0]), np.array([0.5]))[0]
    fired = {(r, e): w[r, e] for r in range(3) for e in range(5) if w[r, e] > 0}
    assert fired == {(1, 2): 0.5, (2, 2): 0.5}
    assert RULES[1, 2] == 2 and RULES[2, 2] == 3          # ZR and PS
    # centre of area of ZR and PS clipped at 0.5: a plateau from -w/2 to 3w/2, symmetric: CoA = w/2
    assert float(f(np.array([0.0]), np.array([0.5]))[0]) == pytest.approx(5.0, abs=1e-9)


def test_fuzzy_is_odd_and_saturates():
    f = FuzzyPD(2.0, 1.0, 10.0)
    e, r = np.linspace(-5, 5, 21), np.linspace(-2, 2, 21)
    np.testing.assert_allclose(f(e, r), -f(-e, -r), atol=1e-9)
    assert abs(f(np.array([100.0]), np.array([100.0]))[0] - 20.0) < 1e-9
    mu = memberships(np.array([-9.0, 0.7]), 1.0, 5)
    np.testing.assert_allclose(mu.sum(axis=1), 1.0)


def test_rotation_and_hover_equilibrium():
    R = rotation(np.array([0.3]), np.array([-0.2]), np.array([1.1]))[0]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    veh = {"mass_kg": 1.26, "arm_length_m": 0.26, "kT": 1.5e-6, "kQ": 2.5e-8, "Ixx": 12.3e-3, "Iyy": 12.3e-3,
           "Izz": 23e-3, "km": 0.1, "max_motor_speed_rad_s": 2030}
    v, cases = family(veh)
    assert v.n == 36 and len(cases) == 36
    x = np.zeros((v.n, 16))
    om = math.sqrt(1.26 * 9.81 / (4 * 1.5e-6))
    x[:, 12:] = om
    d = derivatives(v, x, np.full((v.n, 4), om), np.zeros((v.n, 3)))
    np.testing.assert_allclose(d, 0.0, atol=1e-9)
    # a pitch torque: q' = tau / Iyy, and the mixer of eq. 9 reproduces U from rotor speeds
    U = np.array([1.26 * 9.81, 0.01, 0.02, 0.003])
    om2 = np.linalg.solve(v.mixer()[0], U)
    np.testing.assert_allclose(v.mixer()[0] @ om2, U, rtol=1e-12)
    x[:, 12:] = np.sqrt(om2)
    d = derivatives(v, x, np.sqrt(np.tile(om2, (v.n, 1))), np.zeros((v.n, 3)))
    np.testing.assert_allclose(d[:, 10], 0.02 / v.I[:, 1], rtol=1e-9)
    np.testing.assert_allclose(d[:, 9], 0.01 / v.I[:, 0], rtol=1e-9)


def test_sos_bank_matches_scipy():
    from scipy.signal import sosfilt

    sos = np.array([[0.5, 0.2, 0.1, 1.0, -0.5, 0.06], [1.0, -0.3, 0.0, 1.0, -1.0, 0.0]])
    x = np.random.default_rng(0).normal(size=(3, 50))
    bank = SOSBank(sos, 3)
    y = np.stack([bank.step(x[:, k]) for k in range(50)], axis=1)
    np.testing.assert_allclose(y, sosfilt(sos, x, axis=1), rtol=1e-12)


def test_metrics_hand_case():
    d, a = np.array([[1.0, 2.0, 3.0]]), np.array([[1.0, 1.0, 1.0]])
    assert mse(d, a)[0] == pytest.approx(5 / 3)
    assert error_average_deviation(d, a)[0] == pytest.approx((1 + 0 + 1) / 3)


def test_pendulum_torque_hangs_at_its_weight():
    # once the swing has damped out the string pulls with the mass's weight at the arm tip
    assert pendulum_torque(2.0 + 9.9, hang_s=10.0) == pytest.approx(-0.1 * 9.81 * 0.26, rel=1e-3)
    # released from the rotor plane, the swing pulls hardest at the bottom: 3 m g for an undamped pendulum
    peak = min(pendulum_torque(2.0 + t, damping=0.0) for t in np.linspace(0, 1, 2001))
    assert peak == pytest.approx(-3 * 0.1 * 9.81 * 0.26, rel=1e-2)
    assert pendulum_torque(1.0) == 0.0 and pendulum_torque(10.0) == 0.0


@pytest.fixture(scope="module")
def small_flight():
    fl = load_flight_spec(FLIGHT)
    fl = copy.deepcopy(fl)
    fl["family"] = {"inertia_points": 2, "km_points": 2, "spread": 0.25}
    problem, design = load(fl["_design_path"])
    export = run_export(problem, design, 400.0, targets=("yaml",), points=200).data
    return fl, design, export


def test_step_scenario_follows_the_commanded_angle(small_flight):
    fl, design, export = small_flight
    fl = copy.deepcopy(fl)
    fl["scenarios"]["step"] = {"amplitudes_deg": [10], "t_step_s": 0.2, "duration_s": 2.5}
    hist, m = fly(fl, "step", export)
    final = np.degrees(hist["pitch"][:, -1])
    np.testing.assert_allclose(final, 10.0, atol=0.05)
    # the linear closed loop (continuous design) predicts the same response closely
    t = m["_t"]
    keep = (t >= 0) & (t < 2.0)
    y = m["_y"][:, keep][0]
    C, F = design.realized_controller.rational(), design.prefilter.rational()
    P = control.tf([1.0], [12.3e-3 * 0.75 * 0.075, 12.3e-3 * 0.75, 0, 0])
    lin = control.step_response(control.tf(F.num, F.den) * control.feedback(control.tf(C.num, C.den) * P, 1),
                                t[keep]).outputs
    assert np.max(np.abs(y - lin)) < 0.05


@pytest.mark.slow
def test_disturbance_and_square_scenarios_run(small_flight):
    fl, _, export = small_flight
    fl = copy.deepcopy(fl)
    fl["scenarios"]["square"]["duration_s"] = 6.0
    _, m = fly(fl, "disturbance", export)
    assert 0 < m["summary"]["peak_deg_max"] < 30
    hist, m = fly(fl, "square", export)
    assert hist["x"].shape[0] == 4 and hist["x"][:, -1].max() > 3.0      # it moved along the first side
    assert set(m["summary"]) == {"x_m", "y_m", "z_m", "roll_deg", "pitch_deg"}


def test_flight_spec_errors_name_the_key(tmp_path):
    import yaml

    with open(FLIGHT) as fh:
        data = yaml.safe_load(fh)
    data["vehicle"]["kT"] = -1
    data["colour"] = 1
    data["design"] = "missing.yaml"
    path = tmp_path / "f.yaml"
    path.write_text(yaml.safe_dump(data))
    res = CliRunner().invoke(cli, ["simulate", str(path), "--scenario", "step", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    for key in ("vehicle.kT", "colour", "design"):
        assert key in res.output
    assert not (tmp_path / "o").exists()


def test_time_validation_against_python_control():
    p, d = load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    r = time_validation(p, d, duration_s=3.0, points=600)
    # independent: the nominal plant's response by python-control, and the envelope
    C, F = d.realized_controller.rational(), d.prefilter.rational()
    P = control.tf([1.0], [12.3e-3 * 0.1, 12.3e-3, 0, 0])
    y = control.step_response(control.tf(F.num, F.den) * control.feedback(control.tf(C.num, C.den) * P, 1),
                              r.t).outputs
    np.testing.assert_allclose(r.responses[0], y, atol=1e-9)
    exc = np.maximum(r.responses - r.upper, r.lower - r.responses).max()
    assert r.worst_excursion == pytest.approx(exc) and r.passed == (exc <= 1e-9)


def test_cli_check_time(tmp_path):
    res = CliRunner().invoke(cli, ["check", os.path.join(SPECS, "pitch_handshaped.yaml"), "--time", str(tmp_path)])
    assert "time domain:" in res.output
    assert (tmp_path / "step_envelope.png").exists() and (tmp_path / "time.json").exists()
    assert res.exit_code == (0 if "time domain: PASS" in res.output else 1)


def test_cli_design_time(tmp_path):
    res = CliRunner().invoke(cli, ["design", os.path.join(SPECS, "pitch_handshaped.yaml"), "--out", str(tmp_path),
                                   "--time"])
    assert (tmp_path / "time" / "step_envelope.png").exists()
    summary = __import__("json").loads((tmp_path / "summary.json").read_text())
    assert res.exit_code == (0 if summary["check"]["passed"] and summary["time"]["passed"] else 1)


@pytest.mark.slow
def test_wind_force_moves_a_vehicle_without_position_hold(small_flight):
    from qft.flight.model import derivatives
    from qft.flight.model import family as fam
    from qft.flight.scenarios import wind_force

    f = wind_force((1.0, 0.0, 0.0), (0.0, 2.0, 0.0), gust_start_s=1.0, gust_duration_s=2.0)
    np.testing.assert_allclose(f(0.0, 2)[0], [1, 0, 0])
    np.testing.assert_allclose(f(2.0, 2)[0], [1, 2, 0])          # gust peak at mid-duration
    veh = {"mass_kg": 1.26, "arm_length_m": 0.26, "kT": 1.5e-6, "kQ": 2.5e-8, "Ixx": 12.3e-3, "Iyy": 12.3e-3,
           "Izz": 23e-3, "km": 0.1, "max_motor_speed_rad_s": 2030}
    v, _ = fam(veh, 1, 1, 0.0)
    x = np.zeros((1, 16))
    x[:, 12:] = math.sqrt(1.26 * 9.81 / (4 * 1.5e-6))
    d = derivatives(v, x, x[:, 12:], np.zeros((1, 3)), f(0.0, 1))
    assert d[0, 3] == pytest.approx(1.0 / 1.26)
    # in the square flight with wind, the position loop holds the track
    fl, _, export = small_flight
    fl = copy.deepcopy(fl)
    fl["scenarios"]["square"]["duration_s"] = 4.0
    fl["scenarios"]["wind"] = {"constant_n": [0.0, 1.0, 0.0], "gust_n": [0.0, 0.0, 0.0]}
    hist, _ = fly(fl, "square", export)
    assert np.abs(hist["y"][:, -1]).max() < 1.0


@pytest.mark.slow
def test_cli_simulate_writes_metrics_and_figures(tmp_path):
    import json

    import yaml

    with open(FLIGHT) as fh:
        data = yaml.safe_load(fh)
    data["design"] = os.path.join(SPECS, data["design"])
    data["family"] = {"inertia_points": 1, "km_points": 2, "spread": 0.25}
    data["scenarios"]["disturbance"]["duration_s"] = 4.0
    data["scenarios"]["step"] = {"amplitudes_deg": [5], "t_step_s": 0.2, "duration_s": 1.5}
    path = tmp_path / "flight.yaml"
    path.write_text(yaml.safe_dump(data))
    res = CliRunner().invoke(cli, ["simulate", str(path), "--scenario", "disturbance", "--out", str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "d" / "metrics.json").read_text())
    assert len(m["cases"]) == 2 and m["summary"]["peak_deg_max"] > 0
    assert (tmp_path / "d" / "disturbance_pitch.png").exists() and (tmp_path / "d" / "metrics.csv").exists()
    res = CliRunner().invoke(cli, ["simulate", str(path), "--scenario", "step", "--out", str(tmp_path / "s")])
    m = json.loads((tmp_path / "s" / "metrics.json").read_text())
    assert res.exit_code == (0 if m["summary"]["passed"] else 1)
    assert (tmp_path / "s" / "step_envelope.png").exists()


def test_stack_designs_fly_on_their_firmware_loops(tmp_path):
    # the ardupilot stack design flown with its filters at the raw gyro rate; the px4 baseline alike
    import yaml

    from qft.flight.run import run_simulation

    for spec, attitude in (("quadrotor_ardupilot.yaml", "qft"), ("quadrotor.yaml", "px4")):
        with open(os.path.join(SPECS, spec), encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
        data["design"] = os.path.join(SPECS, data["design"])
        data["family"] = {"inertia_points": 1, "km_points": 1, "spread": 0.0}
        data["scenarios"]["disturbance"]["duration_s"] = 3.0
        path = tmp_path / spec
        path.write_text(yaml.safe_dump(data))
        r = run_simulation(str(path), "disturbance", attitude=attitude)
        pitch = r.history["pitch"][0]
        assert np.all(np.isfinite(pitch)) and np.abs(pitch).max() < np.radians(30), spec
        assert r.metrics["summary"]["attenuation_s_max"] < 2.0, spec          # the loop settles: it is stable
