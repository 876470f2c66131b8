"""Flight-stack cascades (qft.stack): the spec block, the firmware models against hand-derived cases,
the mixer and allocator scaling against an independent pseudo-inverse, the shipped stack designs
(check, export, parameter files) and the gain search."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import SPECS

import qft
from qft.check import check_design
from qft.errors import SpecError
from qft.stack import ardupilot, px4
from qft.stack.params import validate
from qft_cli.main import cli

AP = os.path.join(SPECS, "pitch_ardupilot.yaml")
PX = os.path.join(SPECS, "pitch_px4.yaml")


def _spec_with(tmp_path, stack_block, drop=()):
    with open(os.path.join(SPECS, "pitch_ardupilot.yaml"), encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    data["stack"] = stack_block
    for k in drop:
        data.pop(k, None)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("block, message", [
    ({"name": "ardupilot", "parameters": {"ATC_RAT_PIT_PP": 0.1}}, "did you mean ATC_RAT_PIT_P"),
    ({"name": "ardupilot", "parameters": {"ATC_RAT_PIT_P": 0.9}}, "ATC_RAT_PIT_P = 0.9 outside its documented "
                                                                   "range [0.01, 0.5]"),
    ({"name": "px4", "parameters": {"IMU_GYRO_RATEMAX": 500}}, "not one of its documented values"),
    ({"name": "ardupilot", "parameters": {"ATC_RAT_PIT_FLTD": "auto"}}, "'auto' is allowed for"),
    ({"name": "betaflight"}, "stack.name"),
    ({"name": "ardupilot", "imu_raw_rate_hz": 2000}, "px4 only"),
    ({"name": "ardupilot", "parameters": {"ATC_RAT_PIT_P": 10 ** 400}}, "expected a finite number"),
    ({"name": "px4", "imu_raw_rate_hz": 300}, "below IMU_GYRO_RATEMAX"),
    ({"name": "ardupilot", "setpoint_prefilter": "1/(s - 1)"}, "unstable"),
    ({"name": "ardupilot", "setpoint_prefilter": "s"}, "improper"),
    ({"name": "ardupilot", "setpoint_prefilter": "exp(-s)/(s + 1)"}, "dead time"),
])
def test_bad_stack_blocks_exit_2_naming_the_parameter(tmp_path, block, message):
    res = CliRunner().invoke(cli, ["check", _spec_with(tmp_path, block)])
    assert res.exit_code == 2, res.output
    assert message in res.output and "Traceback" not in res.output


def test_a_stack_needs_a_vehicle_and_no_controller(tmp_path):
    res = CliRunner().invoke(cli, ["check", _spec_with(tmp_path, {"name": "px4"}, drop=("vehicle",))])
    assert res.exit_code == 2 and "needs a vehicle block" in res.output
    with open(os.path.join(SPECS, "pitch_handshaped.yaml"), encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    data["stack"] = {"name": "px4"}
    path = tmp_path / "both.yaml"
    path.write_text(yaml.safe_dump(data))
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 2 and "no controller, prefilter or realization" in res.output


# --- mixer and allocator ------------------------------------------------------------------------
def _quad(frame, arm):
    """Rotor positions (x forward, y right) of a quad X or plus."""
    angles = np.radians([45, 135, 225, 315] if frame == "x" else [0, 90, 180, 270])
    return np.c_[arm * np.cos(angles), arm * np.sin(angles)]


@pytest.mark.parametrize("frame", ["x", "plus"])
def test_torque_per_unit_command_matches_an_independent_allocation(frame):
    T, arm = 6.0, 0.25
    pos = _quad(frame, arm)
    # ArduPilot: pitch factor cos(angle) normalized so the largest is 0.5; thrust change 0.5 T per unit
    pf = np.cos(np.arctan2(pos[:, 1], pos[:, 0]))
    pf = 0.5 * pf / np.abs(pf).max()
    ap = float(np.sum(pf * T * pos[:, 0]))
    assert ardupilot.torque_per_unit_nm(frame, T, arm) == pytest.approx(ap, rel=1e-12)
    # PX4: pseudo-inverse of the effectiveness (roll, pitch, thrust), pitch column scaled by
    # sqrt(max(|col_roll|^2, |col_pitch|^2) / (n/2))
    B = np.vstack([-pos[:, 1], pos[:, 0], np.ones(4)])        # per unit thrust of each rotor
    mix = np.linalg.pinv(B)
    scale = math.sqrt(max(np.sum(mix[:, 0] ** 2), np.sum(mix[:, 1] ** 2)) / 2)
    du = mix[:, 1] / scale                                     # motor commands for a unit pitch command
    px = float(np.sum(du * T * pos[:, 0]))
    assert px4.torque_per_unit_nm(frame, T, arm) == pytest.approx(px, rel=1e-12)


# --- the firmware models against hand-derived cases ------------------------------------------
def test_px4_channels_hand_case():
    # K (P + I dt z^-1/(1 - z^-1)) on the rate error, -K D on the acceleration, the rate setpoint a loop late
    vals = validate(px4.PARAMS, "pitch", {"MC_PITCH_P": 5.0, "MC_PITCHRATE_P": 0.2, "MC_PITCHRATE_I": 0.4,
                                          "MC_PITCHRATE_D": 0.01, "MC_PITCHRATE_K": 2.0}, "t")
    loop = px4.build_loop(vals, "pitch", "x", 6.0, 0.25)
    w = np.array([0.7, 7.0, 70.0])
    dt = 1 / 400
    zi = np.exp(-1j * w * dt)
    pi = 2.0 * (0.2 + 0.4 * dt * zi / (1 - zi))
    kr, kt, kq, ka = loop.controller.channels(w)
    np.testing.assert_allclose(kr, pi * zi * 5.0, rtol=1e-12)
    np.testing.assert_allclose(kt, -pi * zi * 5.0, rtol=1e-12)
    np.testing.assert_allclose(kq, -pi, rtol=1e-12)
    np.testing.assert_allclose(ka, -2.0 * 0.01, rtol=1e-12)


def test_ardupilot_channels_hand_case():
    # AC_PID on the error: (Kp + Ki dt/(1 - z^-1) + Kd LPF_D (1 - z^-1)/dt); FLTT on the target, a loop late;
    # with ATC_RATE_FF_ENAB = 0 the setpoint path is Ka on the angle error
    vals = validate(ardupilot.PARAMS, "pitch", {"ATC_ANG_PIT_P": 5.0, "ATC_RAT_PIT_P": 0.1, "ATC_RAT_PIT_I": 0.2,
                                                "ATC_RAT_PIT_D": 0.004, "ATC_RATE_FF_ENAB": 0}, "t")
    loop = ardupilot.build_loop(vals, "pitch", "x", 6.0, 0.25)
    w = np.array([0.7, 7.0, 70.0])
    dt = 1 / 400

    def lpf(fc):
        a = dt / (dt + 1 / (2 * math.pi * fc))
        zi = np.exp(-1j * w * dt)
        return a / (1 - (1 - a) * zi)

    zi = np.exp(-1j * w * dt)
    pid = 0.1 + 0.2 * dt / (1 - zi) + 0.004 * lpf(20.0) * (1 - zi) / dt
    kr, kt, kq, _ = loop.controller.channels(w)
    np.testing.assert_allclose(kq, -pid, rtol=1e-10)
    np.testing.assert_allclose(kt, -5.0 * pid * lpf(20.0) * zi, rtol=1e-10)
    np.testing.assert_allclose(kr, 5.0 * pid * lpf(20.0) * zi, rtol=1e-10)


def test_default_ardupilot_gyro_path_is_the_20_hz_biquad_at_1_khz():
    vals = validate(ardupilot.PARAMS, "pitch", {}, "t")
    loop = ardupilot.build_loop(vals, "pitch", "x", 6.0, 0.25)
    assert loop.gyro.dt == pytest.approx(1e-3) and loop.dt == pytest.approx(1 / 400)
    gq, _ = loop.gyro.responses(np.array([2 * math.pi * 20.0]))
    assert 20 * math.log10(abs(gq[0])) == pytest.approx(-3.01, abs=0.01)
    p, q, stale = loop.schedule()
    assert (p, q) == (5, 2) and stale == pytest.approx((0.0, 0.0005))     # 2.5 gyro samples per tick


# --- the shipped stack designs ---------------------------------------------------------------
@pytest.mark.parametrize("path, stack", [(AP, "ardupilot"), (PX, "px4")])
def test_shipped_stack_designs_pass_and_export_complete_files(tmp_path, path, stack):
    res = CliRunner().invoke(cli, ["check", path, "--points", "300"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "out"
    res = CliRunner(env={"SOURCE_DATE_EPOCH": "1765497600"}).invoke(
        cli, ["export", path, "--out", str(out), "--target", f"yaml,c,{stack}"])
    assert res.exit_code == 0, res.output
    problem, design = qft.load(path)
    name = os.path.splitext(os.path.basename(path))[0]
    if stack == "ardupilot":
        rows = [l.split(",") for l in (out / f"{name}.param").read_text().splitlines() if not l.startswith("#")]
        got = {k: float(v) for k, v in rows}
    else:
        rows = [l.split("\t") for l in (out / f"{name}.params").read_text().splitlines() if not l.startswith("#")]
        got = {r[2]: float(r[3]) for r in rows}
    table = ardupilot.PARAMS if stack == "ardupilot" else px4.PARAMS
    assert set(got) == {p.named(a) for a in ("roll", "pitch") for p in table}
    for k, v in design.stack.values.items():
        assert got[k] == pytest.approx(v, rel=1e-8), k                  # the file is the design
    # the parameters re-read make the same loop, and it passes
    again = design.stack.with_values({k: got[k] for k in design.stack.values})
    assert check_design(problem, again.loop(), 300).passed
    header = (out / f"{name}_setpoint.h").read_text()
    assert "setpoint_sos" in header and "double" in header            # ill-conditioned in float32: double


def test_setpoint_header_compiles_and_runs(tmp_path):
    import shutil
    import subprocess

    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    out = tmp_path / "out"
    assert CliRunner().invoke(cli, ["export", AP, "--out", str(out), "--target", "c,ardupilot"]).exit_code == 0
    prog = tmp_path / "main.c"
    prog.write_text('#include <stdio.h>\n#include "pitch_ardupilot_setpoint.h"\nint main(void) {\n'
                    '    qft_pitch_ardupilot_setpoint_state s = {0};\n    double y = 0;\n'
                    '    for (int k = 0; k < (int)QFT_PITCH_ARDUPILOT_SETPOINT_RATE_HZ * 600; ++k)\n'
                    '        y = qft_pitch_ardupilot_setpoint_step(&s, 1.0);\n'
                    '    printf("%.9f\\n", y);\n    return 0;\n}\n')
    exe = tmp_path / "main"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-O2", "-I", str(out), str(prog), "-o", str(exe)],
                   check=True, capture_output=True)
    y = float(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout)
    assert y == pytest.approx(1.0, abs=1e-6)                           # the DC gain after 600 s of a unit step


def test_search_re_finds_a_passing_angle_gain_quickly():
    # only the angle P free, the rate gains of the shipped design: a passing design comes back
    from qft.stack.design import design_stack

    problem, design = qft.load(AP)
    st = design.stack
    free = type(st)(st.name, st.axis, st.frame, st.max_thrust_n, st.arm_length_m, st.values, ("ATC_ANG_PIT_P",),
                    st.setpoint_prefilter)
    d = design_stack(problem, free, time_budget_s=20.0, points=300)
    assert d.report.passed and 3.0 <= d.stack.values["ATC_ANG_PIT_P"] <= 12.0


def test_search_refuses_a_partial_rate_gain_set():
    from qft.stack.design import design_stack

    problem, design = qft.load(AP)
    st = design.stack
    partial = type(st)(st.name, st.axis, st.frame, st.max_thrust_n, st.arm_length_m, st.values, ("ATC_RAT_PIT_P",))
    with pytest.raises(SpecError, match="together"):
        design_stack(problem, partial, 5.0)


def test_export_writes_the_parameter_file_asked_for_and_vehicle_id_only_for_px4(tmp_path):
    runner = CliRunner()
    res = runner.invoke(cli, ["export", AP, "--out", str(tmp_path / "y"), "--target", "yaml", "--points", "200"])
    assert res.exit_code in (0, 1), res.output
    assert sorted(f for f in os.listdir(tmp_path / "y") if not f.startswith(".")) == \
        ["pitch_ardupilot.qftexport.json", "pitch_ardupilot.qftexport.yaml"]
    res = runner.invoke(cli, ["export", AP, "--out", str(tmp_path / "v"), "--vehicle-id", "7"])
    assert res.exit_code == 2 and "--vehicle-id" in res.output, res.output
    assert not (tmp_path / "v").exists()


# --- the motors' thrust curve at hover ------------------------------------------------------
@pytest.mark.parametrize("fw, motor, hover", [(0.65, 1.0, 0.3), (0.65, 0.0, 0.5), (0.0, 1.0, 0.25), (-0.5, 0.8, 0.6)])
def test_hover_gain_is_the_slope_of_real_thrust_against_commanded_thrust(fw, motor, hover):
    """Oracle: real thrust f_m(f_fw^-1(t)) by root finding (scipy brentq), differentiated numerically at hover."""
    from scipy.optimize import brentq

    from qft.stack.thrust import hover_gain

    def f(x, e):
        return (1 - e) * x + e * x * x

    x_h = brentq(lambda x: f(x, motor) - hover, 0.0, 1.0, xtol=1e-15)
    t_cmd = f(x_h, fw)                                      # what the firmware commands at hover

    def real(t):
        return f(brentq(lambda x: f(x, fw) - t, 0.0, 1.0, xtol=1e-15), motor)

    h = 1e-6
    slope = (real(t_cmd + h) - real(t_cmd - h)) / (2 * h)
    assert hover_gain(fw, motor, hover) == pytest.approx(slope, rel=1e-6)


def test_the_motors_curve_sets_the_firmware_loop_gain_and_is_written_down(tmp_path):
    base = qft.load(AP)[1].stack
    assert base is not None
    with open(AP, encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    data["vehicle"].update({"thrust_curve_expo": 1.0, "hover_thrust_fraction": 0.3})
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    stack = qft.load(str(path))[1].stack
    g = stack.loop().torque_per_unit_nm / base.loop().torque_per_unit_nm
    from qft.stack.thrust import hover_gain

    assert g == pytest.approx(hover_gain(0.65, 1.0, 0.3), rel=1e-12) and g > 1.03
    assert any("loop gain x1.0315" in a for a in stack.loop().assumptions)
    # both keys or neither; the range named
    for upd, key in (({"thrust_curve_expo": 1.0}, "vehicle.hover_thrust_fraction"),
                     ({"thrust_curve_expo": 3.0, "hover_thrust_fraction": 0.3}, "vehicle.thrust_curve_expo"),
                     ({"thrust_curve_expo": 0.5, "hover_thrust_fraction": 1.5}, "vehicle.hover_thrust_fraction")):
        bad = yaml.safe_load(path.read_text())
        for k in ("thrust_curve_expo", "hover_thrust_fraction"):
            bad["vehicle"].pop(k, None)
        bad["vehicle"].update(upd)
        p2 = tmp_path / "bad.yaml"
        p2.write_text(yaml.safe_dump(bad))
        with pytest.raises(SpecError) as exc:
            qft.load(str(p2))
        assert key in str(exc.value)


def test_a_stack_export_refuses_method_and_prewarp(tmp_path):
    for args, key in ((["--method", "zoh"], "--method"), (["--prewarp", "5000"], "--prewarp")):
        res = CliRunner().invoke(cli, ["export", AP, "--out", str(tmp_path / "o"), *args])
        assert res.exit_code == 2 and key in res.output, res.output
        assert not (tmp_path / "o").exists()
