"""Export: discretization, SOS, C header (compiled with gcc), flight-stack parameters."""

import json
import math
import os
import shutil
import subprocess

import control
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import ROOT, SPECS, write_spec
from scipy.signal import sosfilt, tf2sos

import qft
from qft.check import check_design
from qft.export import Discrete, ExportError, SampledDataLoop, discretize, pidd2_cascade, stack_parameters
from qft.export.discretize import _sos
from qft.expr import Expression
from qft_cli.main import cli

GATE = os.path.join(SPECS, "pitch_handshaped.yaml")
GOLDEN = os.path.join(ROOT, "tests", "data", "golden")
EPOCH = "1765497600"   # the golden files' export date


def test_tustin_hand_case():
    # 1/(s + 1) by Tustin: (T/2)(z + 1)/((1 + T/2) z - (1 - T/2))
    T = 0.01
    d = discretize(Expression.parse("1/(s + 1)"), 1 / T, "tustin")
    np.testing.assert_allclose(d.num, np.array([T / 2, T / 2]) / (1 + T / 2), rtol=1e-12)
    np.testing.assert_allclose(d.den, [1, -(1 - T / 2) / (1 + T / 2)], rtol=1e-12)


def test_prewarp_matches_at_the_prewarp_frequency():
    expr = Expression.parse("100/(s^2 + 10*s + 100)")
    d = discretize(expr, 50.0, "tustin", prewarp_rad_s=60.0)
    assert d.freqresp([60.0])[0] == pytest.approx(complex(expr.freqresp(60.0)), rel=1e-9)


def test_sos_keeps_the_delay_scipy_tf2sos_drops():
    # ZOH of 1/(s + 1): (1 - a)/(z - a) = (1 - a) z^-1 / (1 - a z^-1): one sample of delay
    d = discretize(Expression.parse("1/(s + 1)"), 100.0, "zoh")
    w = np.geomspace(0.1, 300, 50)
    np.testing.assert_allclose(d.sos_freqresp(w), d.freqresp(w), rtol=1e-9)
    naive = tf2sos(d.num, d.den)         # the trap: leading z^-1 lost
    from scipy.signal import sosfreqz
    assert not np.allclose(sosfreqz(naive, worN=w * d.dt)[1], d.freqresp(w), rtol=1e-3)


def test_improper_and_matched_integrator_refused():
    with pytest.raises(ExportError, match="improper"):
        discretize(Expression.parse("0.052*s^2 + 1.3*s + 5.2 + 2.6/s"), 400.0)
    with pytest.raises(ExportError, match="matched"):
        discretize(Expression.parse("(s + 1)/(s*(s/100 + 1))"), 400.0, "matched")


def test_pidd2_factorizations_reproduce_the_controller():
    c = Expression.parse("0.052*s^2 + 1.3*s + 5.2 + 2.6/s")       # eq. 20
    cands = pidd2_cascade(c, "error")
    assert [round(x.Ka, 4) for x in cands] == [20.1635, 4.2535, 0.583]
    for x in cands:   # (s + Ka)(Kd s^2 + Kp s + Ki) == numerator
        np.testing.assert_allclose(np.polymul([1, x.Ka], [x.Kd, x.Kp, x.Ki]), [0.052, 1.3, 5.2, 2.6], rtol=1e-9)
    for x in pidd2_cascade(c, "measurement"):   # (s + Ka)(Kp s + Ki) + Kd s^3 == numerator
        np.testing.assert_allclose(np.polyadd(np.polymul([1, x.Ka], [x.Kp, x.Ki]), [x.Kd, 0, 0, 0]),
                                   [0.052, 1.3, 5.2, 2.6], rtol=1e-9)
    with pytest.raises(ExportError, match="no real negative root"):
        pidd2_cascade(Expression.parse("(s^2 + 2*s + 5)*(s - 1)/s"))  # a cubic always has a real root: here +1
    with pytest.raises(ExportError, match="not a PIDD"):
        pidd2_cascade(Expression.parse("(s + 1)/(s + 2)"))


def test_firmware_loop_equals_design_at_low_frequency():
    # the factorized cascade with the filters pushed out of the way (8 kHz gyro, no gyro filter, 100 Hz D and
    # target filters) is the design's controller at low frequency: the factorization and the mixer scale agree
    p, design = qft.load(GATE)
    w = np.array([0.1, 1.0, 3.0])
    want = design.controller.freqresp(w)
    for stack, fast in (("ardupilot", {"INS_GYRO_FILTER": 0.0, "INS_GYRO_RATE": 3.0, "ATC_RAT_PIT_FLTT": 100.0,
                                       "ATC_RAT_PIT_FLTD": 100.0}),
                        ("px4", {"IMU_GYRO_CUTOFF": 0.0, "IMU_DGYRO_CUTOFF": 0.0})):
        _, spec, _ = stack_parameters(p, design, stack, 400.0)
        fw = spec.with_values(fast).loop()
        np.testing.assert_allclose(fw.controller_response(w), want, rtol=2e-2)


def test_firmware_loop_of_the_handshaped_design_fails_with_the_stack_defaults():
    # the shipped gyro and D filters cost the hand-shaped design its stability margin on both stacks
    p, design = qft.load(GATE)
    for stack in ("ardupilot", "px4"):
        _, spec, _ = stack_parameters(p, design, stack, 400.0)
        r = check_design(p, spec.loop(), points=300)
        assert not r.passed and r.spec("stability").worst.margin_db < -2, stack


def test_sampled_loop_fails_at_a_low_rate():
    p, design = qft.load(GATE)
    d = discretize(design.realized_controller, 40.0, "tustin")
    r = check_design(p, SampledDataLoop(d, None), points=300)
    assert not r.passed


def export(tmp_path, *args, spec=GATE):
    env = {"SOURCE_DATE_EPOCH": EPOCH}
    return CliRunner(env=env).invoke(cli, ["export", spec, "--out", str(tmp_path), *map(str, args)])


def test_export_matches_golden_files(tmp_path):
    # the firmware loops fail (the stacks' default filters): exit 1, the files written with the figures
    res = export(tmp_path, "--target", "yaml,c,ardupilot,px4")
    assert res.exit_code == 1, res.output
    assert "ardupilot firmware loop" in res.output and "FAIL" in res.output
    for name in ("pitch_handshaped.param", "pitch_handshaped.params", "pitch_handshaped_qft.h"):
        with open(os.path.join(GOLDEN, name)) as g, open(tmp_path / name) as f:
            assert f.read() == g.read(), name
    # the YAML holds check figures computed by refined searches: equal to 1e-6 relative
    with open(os.path.join(GOLDEN, "pitch_handshaped.qftexport.yaml")) as g:
        golden = yaml.safe_load(g)
    assert_close(yaml.safe_load((tmp_path / "pitch_handshaped.qftexport.yaml").read_text()), golden)
    data = json.loads((tmp_path / "pitch_handshaped.qftexport.json").read_text())
    assert data == yaml.safe_load((tmp_path / "pitch_handshaped.qftexport.yaml").read_text())


def assert_close(got, want, path="$"):
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), path
        for k in want:
            assert_close(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), path
        for i, (a, b) in enumerate(zip(got, want)):
            assert_close(a, b, f"{path}[{i}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-6, abs=1e-8), path
    else:
        assert got == want, path


def test_param_file_formats(tmp_path):
    assert export(tmp_path, "--target", "ardupilot,px4", "--vehicle-id", "3").exit_code == 1
    ap = [l for l in (tmp_path / "pitch_handshaped.param").read_text().splitlines() if not l.startswith("#")]
    names = [l.split(",")[0] for l in ap]
    from qft.stack import ardupilot, px4

    # every parameter of the model, roll and pitch
    want = {p.named(a) for a in ("roll", "pitch") for p in ardupilot.PARAMS}
    assert set(names) == want and len(names) == len(want)
    assert all(len(l.split(",")) == 2 for l in ap)
    px = [l for l in (tmp_path / "pitch_handshaped.params").read_text().splitlines() if not l.startswith("#")]
    for line in px:
        cols = line.split("\t")
        assert len(cols) == 5 and cols[:2] == ["3", "1"]
        assert cols[4] == ("6" if cols[2] == "IMU_GYRO_RATEMAX" else "9")
    vals = {l.split("\t")[2]: float(l.split("\t")[3]) for l in px}
    assert set(vals) == {p.named(a) for a in ("roll", "pitch") for p in px4.PARAMS}
    # normalized torque gains: design gains / PX4's torque per unit command (2 T_max l, either quad frame)
    p, design = qft.load(GATE)
    cas = pidd2_cascade(design.controller, "measurement")[0]
    unit = px4.torque_per_unit_nm(p.vehicle.frame, p.vehicle.max_thrust_n, p.vehicle.arm_length_m)
    assert unit == pytest.approx(2 * p.vehicle.max_thrust_n * p.vehicle.arm_length_m)
    assert vals["MC_PITCHRATE_P"] == pytest.approx(cas.Kp / unit, rel=1e-8)
    assert vals["MC_PITCH_P"] == pytest.approx(cas.Ka, rel=1e-8)
    assert vals["IMU_DGYRO_CUTOFF"] == pytest.approx(300 / (2 * math.pi), rel=1e-8)      # the roll-off
    assert vals["IMU_GYRO_CUTOFF"] == 40.0                                             # the shipped default


def test_export_round_trip(tmp_path):
    assert export(tmp_path).exit_code == 0
    data = yaml.safe_load((tmp_path / "pitch_handshaped.qftexport.yaml").read_text())
    dt = 1 / data["sample_rate_hz"]
    c = data["discrete"]["controller"]
    reloaded = Discrete(np.array(c["num_z"]), np.array(c["den_z"]), np.array(c["sos"]), dt)
    p, design = qft.load(GATE)
    fresh = discretize(design.realized_controller, data["sample_rate_hz"], data["method"])
    w = np.geomspace(0.01, 1000, 200)
    np.testing.assert_allclose(reloaded.freqresp(w), fresh.freqresp(w), rtol=1e-12)
    np.testing.assert_allclose(reloaded.sos_freqresp(w), fresh.freqresp(w), rtol=1e-9)
    # and python-control's own discrete system agrees
    sysd = control.sample_system(control.tf(*(lambda r: (r.num, r.den))(design.realized_controller.rational())),
                                 dt, "tustin")
    np.testing.assert_allclose(reloaded.freqresp(w), sysd(np.exp(1j * w * dt)), rtol=1e-9)
    assert check_design(p, SampledDataLoop(reloaded, None), points=300).passed


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_c_header_compiles_and_reproduces_the_test_vector(tmp_path):
    assert export(tmp_path, "--target", "c").exit_code == 0
    prog = tmp_path / "main.c"
    prog.write_text(r'''
#include <math.h>
#include <stdio.h>
#include "pitch_handshaped_qft.h"
/* CMSIS-DSP arm_biquad_cascade_df2T_f32 semantics: y = b0 x + d1; d1 = b1 x + a1 y + d2; d2 = b2 x + a2 y */
static float cmsis_step(const float *c, float *d, int stages, float x) {
    for (int i = 0; i < stages; ++i, c += 5, d += 2) {
        float y = c[0] * x + d[0];
        d[0] = c[1] * x + c[3] * y + d[1];
        d[1] = c[2] * x + c[4] * y;
        x = y;
    }
    return x;
}
int main(void) {
    float s1[QFT_PITCH_HANDSHAPED_C_STATE_LEN] = {0}, s2[QFT_PITCH_HANDSHAPED_C_STATE_LEN] = {0};
    double worst = 0.0, full = 1.0;
    for (int k = 0; k < QFT_PITCH_HANDSHAPED_TEST_LEN; ++k)
        if (fabs(qft_pitch_handshaped_test_out[k]) > full) full = fabs(qft_pitch_handshaped_test_out[k]);
    for (int k = 0; k < QFT_PITCH_HANDSHAPED_TEST_LEN; ++k) {
        float x = qft_pitch_handshaped_test_in[k];
        float y1 = qft_pitch_handshaped_sos_step(qft_pitch_handshaped_c_sos, s1, QFT_PITCH_HANDSHAPED_C_STAGES, x);
        float y2 = cmsis_step(qft_pitch_handshaped_c_cmsis, s2, QFT_PITCH_HANDSHAPED_C_STAGES, x);
        float want = qft_pitch_handshaped_test_out[k];
        double e = fmax(fabs(y1 - want), fabs(y2 - want)) / full;   /* float32 vs double, of full scale */
        if (e > worst) worst = e;
    }
    printf("%.3e\n", worst);
    return worst < 1e-4 ? 0 : 1;
}
''')
    exe = tmp_path / "main"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-O2", "-I", str(tmp_path), str(prog), "-o", str(exe),
                    "-lm"], check=True, capture_output=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout
    assert float(out.stdout) < 1e-4


def test_header_test_vector_is_sosfilt_of_the_exported_sos(tmp_path):
    assert export(tmp_path, "--target", "yaml,c").exit_code == 0
    data = yaml.safe_load((tmp_path / "pitch_handshaped.qftexport.yaml").read_text())
    sos = np.array(data["discrete"]["controller"]["sos"])
    text = (tmp_path / "pitch_handshaped_qft.h").read_text()

    def array(name):
        body = text.split(f"{name}[", 1)[1].split("{", 1)[1].split("};", 1)[0]
        return np.array([float(v.strip().rstrip("f")) for v in body.replace("\n", " ").split(",") if v.strip()])

    x, y = array("qft_pitch_handshaped_test_in"), array("qft_pitch_handshaped_test_out")
    np.testing.assert_allclose(y, sosfilt(sos, x), rtol=1e-7, atol=1e-9 * np.abs(y).max())


@pytest.mark.parametrize("mutate,target,message", [
    (lambda d: d.pop("vehicle"), "ardupilot", "no vehicle block"),
    (lambda d: d.update(controller="2*(s^2 + 2*s + 5)*(s - 1)/s"), "ardupilot", "no real negative root"),
    (lambda d: d["vehicle"].update(max_motor_speed_rad_s=600), "ardupilot", "outside its documented range"),
    (lambda d: d["vehicle"].update(max_motor_speed_rad_s=300), "px4", "outside its documented range"),
    (lambda d: d.pop("realization"), "c", "improper"),
    (lambda d: d, "betaflight", "--target"),
])
def test_export_refusals_exit_2_and_write_nothing(tmp_path, mutate, target, message):
    spec = write_spec(tmp_path, mutate)
    out = tmp_path / "out"
    res = export(out, "--target", target, spec=spec)
    assert res.exit_code == 2, res.output
    assert message in res.output and "Traceback" not in res.output
    assert not out.exists()


def test_export_exit_1_when_the_discrete_loop_fails(tmp_path):
    res = export(tmp_path, "--rate", 40)
    assert res.exit_code == 1, res.output
    assert "export FAILS" in res.output
    data = yaml.safe_load((tmp_path / "pitch_handshaped.qftexport.yaml").read_text())
    assert data["verification"]["regressions"]["sampled_data"]


def test_sos_of_higher_order_with_delays():
    # num of lower degree than den by 2: two samples of delay survive
    num, den = np.array([0.5]), np.poly([0.5, 0.2, -0.3])
    sos = _sos(num, den)
    d = Discrete(num, den, sos, 0.01)
    w = np.geomspace(0.1, 300, 40)
    np.testing.assert_allclose(d.sos_freqresp(w), d.freqresp(w), rtol=1e-9)


def test_float32_sections_keep_the_dc_gain_and_the_verdict(tmp_path):
    # plain float32 rounding moves the prefilter's DC gain off 1 (the corridor closes at DC); the header's
    # sections keep it, and the sampled-data loop with exactly those coefficients passes
    from qft.export.run import float32_sections

    p, design = qft.load(GATE)
    df = discretize(design.prefilter, 400.0, "tustin")
    plain = df.sos.astype(np.float32).astype(float)
    kept = float32_sections(df.sos)
    assert np.all(kept.astype(np.float32).astype(float) == kept)              # representable in float32
    dc = lambda sos: float(np.prod(sos[:, :3].sum(axis=1) / sos[:, 3:].sum(axis=1)))  # noqa: E731
    assert abs(dc(plain) - 1) > 1e-5 and abs(dc(kept) - 1) < 1e-7
    assert export(tmp_path, "--target", "yaml,c").exit_code == 0
    data = yaml.safe_load((tmp_path / "pitch_handshaped.qftexport.yaml").read_text())
    assert data["verification"]["float32"]["check"]["passed"] is True
    text = (tmp_path / "pitch_handshaped_qft.h").read_text()
    body = text.split("qft_pitch_handshaped_f_sos[", 1)[1].split("{", 1)[1].split("};", 1)[0]
    rows = np.array([float(v.strip().rstrip("f")) for v in body.replace("{", " ").replace("}", " ").split(",")
                     if v.strip()]).reshape(-1, 5)
    np.testing.assert_allclose(rows[:, :3], kept[:, :3], rtol=1e-8)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_header_control_step_saturates_without_windup(tmp_path):
    assert export(tmp_path, "--target", "c").exit_code == 0
    prog = tmp_path / "aw.c"
    prog.write_text(r'''
#include <math.h>
#include <stdio.h>
#include "pitch_handshaped_qft.h"
int main(void) {
    float s[QFT_PITCH_HANDSHAPED_C_STATE_LEN] = {0}, w[QFT_PITCH_HANDSHAPED_C_STATE_LEN] = {0};
    float umax = 0, smax = 0, wmax = 0;
    for (int k = 0; k < 4000; ++k) {      /* 10 s of a large error */
        float u = qft_pitch_handshaped_control_step(s, 1.0f);
        qft_pitch_handshaped_sos_step(qft_pitch_handshaped_c_sos, w, QFT_PITCH_HANDSHAPED_C_STAGES, 1.0f);
        if (fabsf(u) > umax) umax = fabsf(u);
    }
    for (int i = 0; i < QFT_PITCH_HANDSHAPED_C_STATE_LEN; ++i) {
        if (fabsf(s[i]) > smax) smax = fabsf(s[i]);
        if (fabsf(w[i]) > wmax) wmax = fabsf(w[i]);
    }
    printf("%.9g %.9g %.9g %.9g\n", umax, (double)QFT_PITCH_HANDSHAPED_U_MAX, smax, wmax);
    return 0;
}
''')
    exe = tmp_path / "aw"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-O2", "-I", str(tmp_path), str(prog), "-o", str(exe)],
                   check=True, capture_output=True)
    umax, limit, smax, wmax = map(float, subprocess.run([str(exe)], capture_output=True, text=True,
                                                         check=True).stdout.split())
    # the limited controller never leaves [U_MIN, U_MAX] and its states stay where saturation began;
    # the unlimited cascade's integrator state grew for 10 s
    assert umax <= limit * (1 + 1e-6) and smax * 50 < wmax


def test_tustin_of_a_high_order_filter_at_a_high_rate_maps_the_roots():
    """PX4's 4th-order setpoint prefilter at 2000 Hz: z-polynomials lose its clustered poles, mapped roots do not."""
    import math

    from qft.export.discretize import discretize
    from qft.expr import Expression

    e = Expression.parse("(0.0006881961952771968*s^4 + 0.0637187229943405*s^3 + 0.8634530464767359*s^2"
                         " + 2.440271976399331*s + 1.0)/(1.0668293385459724e-05*s^4 + 0.006580862682125646*s^3"
                         " + 0.12317972855071245*s^2 + 0.7082205341506552*s + 1.0)")
    for fs in (2000.0, 8000.0):
        d = discretize(e, fs, "tustin")
        w = np.geomspace(1e-2, 0.95 * math.pi * fs, 500)
        want = e.freqresp(2 * fs * np.tan(w / (2 * fs)))
        assert np.max(np.abs(d.sos_freqresp(w) / want - 1)) < 1e-7     # float64 sections near z = 1: ~1e-8
        assert abs(d.sos_freqresp([0.0])[0] - 1.0) < 1e-7            # the DC gain kept
