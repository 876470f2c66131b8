"""ArduCopter's mixer and AC_PID's integrator in flight (qft.flight.mixer, qft.stack.firmware.Windup)."""

import copy
import os

import numpy as np
import pytest
from conftest import SPECS

from qft.flight import batch, load_flight_spec, mixer
from qft.flight.model import G
from qft.flight.run import _exported_filters, fly_many
from qft.stack.filters import integrator, parallel, series
from qft.stack.stepper import FirmwareStepper, sqrt_controller, windup_step
from qft.vehicle import Vehicle

FLIGHT = os.path.join(SPECS, "quadrotor.yaml")
KT, KQ, L, M, WMAX = 1.5e-6, 2.5e-8, 0.26, 1.26, 2030.0


def _plus_minv():
    mat = np.array([[KT] * 4, [0, KT * L, 0, -KT * L], [-KT * L, 0, KT * L, 0], [-KQ, KQ, -KQ, KQ]])
    return np.linalg.inv(mat)[None]


def _mix(U):
    p, f = mixer.mixer_parameters(_plus_minv(), np.array([KT]), np.array([M]), WMAX, G)
    w2 = np.zeros(4)
    lim = mixer.ardupilot_mix(*map(float, U), p[0], f[0], w2)
    thrust = KT * w2                                   # N per motor
    return thrust, lim, p[0]


def _delivered(thrust):
    return (thrust.sum(), L * (thrust[1] - thrust[3]), L * (thrust[2] - thrust[0]),
            KQ / KT * (-thrust[0] + thrust[1] - thrust[2] + thrust[3]))


def test_unit_torques_are_the_firmware_torque_per_unit():
    # plus frame: a unit pitch command is T_max l of torque (qft.stack.ardupilot.torque_per_unit_nm);
    # a unit yaw command gives each motor +-0.5 T_max: 2 T_max kQ/kT of torque
    _, _, p = _mix([M * G, 0, 0, 0])
    tmax = KT * WMAX ** 2
    assert p[0] == pytest.approx(tmax * L, rel=1e-12) and p[1] == pytest.approx(tmax * L, rel=1e-12)
    assert p[2] == pytest.approx(2 * tmax * KQ / KT, rel=1e-12)
    assert p[4] == pytest.approx(M * G / (4 * tmax), rel=1e-12)


def test_inside_the_range_the_mixer_delivers_every_command_exactly():
    U = [M * G, 0.05, -0.08, 0.004]
    thrust, lim, _ = _mix(U)
    assert lim == 0.0
    np.testing.assert_allclose(_delivered(thrust), U, rtol=0, atol=1e-12)


def test_a_pitch_command_beyond_the_range_scales_attitude_and_sets_the_limit():
    tmax = KT * WMAX ** 2
    U = [M * G, 0.0, 1.5 * tmax * L, 0.0]                 # pitch 1.5: motors would need a span of 1.5
    thrust, lim, _ = _mix(U)
    assert lim == 1.0
    frac = thrust / tmax
    # the pair would span 1.5; rpy_scale = min(1/1.5, throttle_avg_max/0.75) with throttle_avg_max the
    # hover throttle (just under 0.5 here): one motor off, the other at twice the hover throttle
    hover = M * G / (4 * tmax)
    assert hover < 0.5
    assert frac[0] == pytest.approx(0.0, abs=1e-15) and frac[2] == pytest.approx(2 * hover, abs=1e-14)
    assert _delivered(thrust)[2] == pytest.approx(2 * hover * tmax * L, rel=1e-12)


def test_attitude_comes_before_throttle_at_high_throttle():
    # throttle 0.9 and a pitch command of 0.4: pitch kept whole, throttle lowered until it fits
    tmax = KT * WMAX ** 2
    U = [4 * 0.9 * tmax, 0.0, 0.4 * tmax * L, 0.0]
    thrust, lim, _ = _mix(U)
    assert lim == 0.0
    s, _, pitch, _ = _delivered(thrust)
    assert pitch == pytest.approx(0.4 * tmax * L, rel=1e-12)
    assert np.max(thrust / tmax) == pytest.approx(1.0, abs=1e-15)
    assert s < U[0]
    # the motors' linear clamp (the other mixer) would lose pitch instead
    w2_lin = np.clip(_plus_minv()[0] @ np.array(U), 0.0, WMAX ** 2)
    assert _delivered(KT * w2_lin)[2] < 0.9 * pitch


def test_yaw_is_cut_to_the_room_left_but_keeps_its_headroom():
    tmax = KT * WMAX ** 2
    unit_yaw = 2 * tmax * KQ / KT
    U = [M * G, 0.0, 0.9 * tmax * L, 0.6 * unit_yaw]       # pitch leaves little room for yaw
    thrust, lim, _ = _mix(U)
    _, _, pitch, yaw = _delivered(thrust)
    # the room left for yaw is 0.1, below MOT_YAW_HEADROOM: yaw is cut to 0.2, then roll, pitch and
    # yaw are scaled together to fit the throttle (so their ratio is 0.2 : 0.9)
    assert lim == 1.0
    assert (yaw / unit_yaw) / (pitch / (tmax * L)) == pytest.approx(mixer.YAW_HEADROOM / 0.9, rel=1e-12)


def test_random_commands_stay_in_range_and_keep_the_roll_pitch_ratio():
    rng = np.random.default_rng(3)
    tmax = KT * WMAX ** 2
    for _ in range(300):
        U = [4 * tmax * rng.uniform(0.05, 0.95), *(rng.normal(0, 0.6, 2) * tmax * L), 0.0]
        thrust, lim, _ = _mix(U)
        frac = thrust / tmax
        assert np.all(frac >= 0) and np.all(frac <= 1)
        _, r, p, _ = _delivered(thrust)
        # roll and pitch are scaled together (never one clipped alone)
        assert r * U[2] == pytest.approx(p * U[1], rel=1e-9, abs=1e-15)
        if lim == 0.0:
            assert (r, p) == pytest.approx((U[1], U[2]), rel=1e-9, abs=1e-15)
        else:
            assert abs(p) <= abs(U[2]) * (1 + 1e-12)


def test_windup_step_is_ac_pid_update_i():
    I = np.array([0.0, 0.3, 0.3, -0.3, 0.49])
    e = np.array([1.0, 1.0, -1.0, -1.0, 1.0])
    lim = np.array([False, True, True, True, False])
    out = windup_step(I, e, 0.05, 0.5, lim)
    # free; frozen (would grow); shrinks; frozen (would grow negative); clamped at IMAX
    np.testing.assert_allclose(out, [0.05, 0.3, 0.25, -0.3, 0.5], rtol=0, atol=1e-15)


def test_the_split_integrator_equals_the_linear_error_path_while_no_limit_acts():
    # the ArduPilot loop with its Windup against the same loop stepped with the linear error path
    from dataclasses import replace

    from qft.stack.ardupilot import PARAMS, build_loop
    from qft.stack.params import validate

    loop = build_loop(validate(PARAMS, "pitch", {"ATC_RAT_PIT_FLTE": 10.0}, "t"), "pitch", "plus", 6.2, 0.26)
    w = loop.controller.windup
    assert w is not None
    # the documented identity of the split
    ref_path = series(parallel(w.rest, integrator(w.ki, 1 / loop.dt)), w.error_filter)
    om = np.linspace(1, 1000, 50)
    np.testing.assert_allclose(ref_path.freqresp(om), loop.controller.error_path.freqresp(om), rtol=1e-12)
    lin = replace(loop, controller=replace(loop.controller, windup=None))
    a, b = FirmwareStepper(loop, 3), FirmwareStepper(lin, 3)
    rng = np.random.default_rng(0)
    for k in range(800):
        q = rng.normal(0, 0.05, 3)
        for s in (a, b):
            s.sample_gyro(q)
            s.sample_gyro(q)
        ref = np.full(3, 0.05 * (k > 10))
        th = rng.normal(0, 0.01, 3)
        ua, ub = a.tick(ref, th), b.tick(ref, th)
        np.testing.assert_allclose(ua, ub, rtol=0, atol=1e-12)
    assert np.max(np.abs(a.integral)) < w.imax          # the clamp never acted


def _weak(thrust_ratio, amplitudes_deg, attitude):
    fl = copy.deepcopy(load_flight_spec(FLIGHT))
    fl["family"] = {"inertia_points": 2, "km_points": 1, "spread": 0.25}
    v = fl["vehicle"]
    hover = np.sqrt(v.mass_kg * G / (4 * v.kT))
    fl["vehicle"] = Vehicle.for_flight(v.mass_kg, v.arm_length_m, v.kT, v.kQ, v.Ixx, v.Iyy, v.Izz, v.km,
                                       float(hover * np.sqrt(thrust_ratio)), v.frame)
    fl["scenarios"]["step"] = {"amplitudes_deg": list(amplitudes_deg), "t_step_s": 0.05, "duration_s": 0.6}
    fl["baseline"]["attitude"] = dict(fl["baseline"]["attitude"], **attitude)
    _, export = _exported_filters(fl["_design_path"], 400.0, "tustin")
    return fl, export


@pytest.mark.parametrize("case", ["saturating", "shaped"])
def test_large_steps_are_the_same_in_the_reference_loop_and_both_kernels(case, monkeypatch):
    # saturating: motors with 1.25x the hover thrust and no acceleration limit (ATC_ACCEL_P_MAX 0), so
    # the mixer limits and the integrators freeze; shaped: the default limit on 40 and 60 degree steps,
    # the shaping and the angle P beyond their linear regions (the square-root branches)
    if case == "saturating":
        fl, export = _weak(1.25, (25, 40), {"ATC_ACCEL_P_MAX": 0.0})
    else:
        fl, export = _weak(1.1, (40, 60), {})
    runs = [("ardupilot", "fuzzy"), ("qft", "fuzzy")]
    hits, errors = [], []
    real_mix = mixer.ardupilot_mix_rows

    def counting(*args):
        out = real_mix(*args)
        hits.append(int(out[1].sum()))
        return out
    from qft.stack import stepper
    real_sqrt = stepper.sqrt_controller

    def spying(error, p, limit, dt):
        if limit > 0:
            errors.append(float(np.max(np.abs(error)) - limit / (p * p)))
        return real_sqrt(error, p, limit, dt)
    monkeypatch.setattr(mixer, "ardupilot_mix_rows", counting)
    monkeypatch.setattr(stepper, "sqrt_controller", spying)
    ref = fly_many(fl, "step", export, runs, batched=False, state_every=1)
    monkeypatch.setattr(mixer, "ardupilot_mix_rows", real_mix)
    monkeypatch.setattr(stepper, "sqrt_controller", real_sqrt)
    if case == "saturating":
        assert sum(hits) > 5                       # the limit acted on several ticks
    else:
        assert max(errors) > 0.1                   # the square-root branch ran
    kernels = [True] if batch.HAVE_NUMBA else []
    kernels.append(False)
    for use in kernels:
        monkeypatch.setitem(batch._USE, "numba", use)
        new = fly_many(fl, "step", export, runs, batched=True, state_every=1)
        for run in runs:
            d = np.max(np.abs(ref[run][0]["state"] - new[run][0]["state"]))
            assert d <= 1e-9, (use, run, d)


def test_sqrt_controller_hand_values_and_linear_region():
    # p e inside limit/p^2; beyond it the rate that decelerates at `limit` to the linear region's edge
    p, lim = 4.5, 9.6
    ld = lim / p ** 2
    e = np.array([0.0, 0.5 * ld, ld, 2 * ld, -3 * ld])
    out = sqrt_controller(e, p, lim, 0.0)
    np.testing.assert_allclose(out[:3], p * e[:3], rtol=1e-15)
    # continuous at the edge, and v^2 = 2 lim (e - ld/2): the braking distance from v at `lim` plus ld/2
    np.testing.assert_allclose(out[3] ** 2, 2 * lim * (2 * ld - ld / 2), rtol=1e-14)
    np.testing.assert_allclose(out[4], -np.sqrt(2 * lim * (3 * ld - ld / 2)), rtol=1e-14)
    # clamped to |e|/dt
    assert sqrt_controller(np.array([1e-3]), 4.5, 9.6, 1.0)[0] == pytest.approx(1e-3, rel=1e-15)


def test_the_shaping_equals_the_linear_shaper_in_its_linear_region():
    from dataclasses import replace

    from qft.stack.ardupilot import PARAMS, build_loop
    from qft.stack.params import validate

    loop = build_loop(validate(PARAMS, "pitch", {}, "t"), "pitch", "plus", 6.2, 0.26)
    assert loop.controller.shaping is not None
    lin = replace(loop, controller=replace(loop.controller, shaping=None, windup=None))
    a, b = FirmwareStepper(loop, 2), FirmwareStepper(lin, 2)
    rng = np.random.default_rng(1)
    for k in range(600):
        q = rng.normal(0, 0.02, 2)
        for s in (a, b):
            s.sample_gyro(q)
            s.sample_gyro(q)
        # a set point whose rate target changes by less than ATC_ACCEL_P_MAX dt (0.048 rad/s) a tick:
        # a step of more than 0.0072 rad (0.41 deg) is already slew-limited by the firmware
        ref = np.array([0.05, -0.03]) * np.sin(2 * np.pi * 0.5 * k * loop.dt)
        th = rng.normal(0, 0.01, 2)
        np.testing.assert_allclose(a.tick(ref, th), b.tick(ref, th), rtol=0, atol=1e-12)
    # a step of 0.05 rad: the firmware ramps the rate target, the linear shaper jumps
    a2, b2 = FirmwareStepper(loop, 1), FirmwareStepper(lin, 1)
    for s in (a2, b2):
        s.sample_gyro(np.zeros(1))
    step = np.array([0.05])
    ua, ub = [a2.tick(step, np.zeros(1))[0] for _ in range(2)], [b2.tick(step, np.zeros(1))[0] for _ in range(2)]
    assert ua[0] == ub[0] == 0.0                    # the rate command reaches the PID one loop late
    assert 0 < ua[1] < 0.5 * ub[1]
