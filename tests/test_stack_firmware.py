"""The firmware loop model (qft.stack.filters, qft.stack.firmware) against independent oracles.

Oracles: scipy.signal.freqz for the filters; python-control's ZOH discretization and
closed-loop poles for a single-rate pure-gain loop; a step-by-step time simulation of the
multirate loop written from the firmware's update order (plant propagated by a matrix
exponential at every gyro sample, filters as difference equations) against the lifted
state-transition matrix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.signal import freqz

from qft.expr import Expression
from qft.plant import Parameter, Plant
from qft.stack.filters import difference, gain, integrator, lowpass1p, lowpass2p, parallel, series
from qft.stack.firmware import FirmwareLoop, GyroPath, RateController


@pytest.mark.parametrize("f", [lowpass2p(20.0, 400.0), lowpass2p(40.0, 1000.0), lowpass1p(20.0, 400.0),
                               difference(400.0), integrator(0.3, 400.0, delayed=True)])
def test_filter_response_matches_freqz(f):
    w = np.geomspace(0.1, math.pi / f.dt * 0.999, 50)
    _, h = freqz(f.b, f.a, worN=w * f.dt)
    assert np.allclose(f.freqresp(w), h, rtol=1e-10, atol=1e-12)


def test_lowpass2p_hand_values():
    # fs/fc = 4: ohm = tan(pi/4) = 1, c = 2 + sqrt(2): b0 = 1/(2 + sqrt 2), a1 = 0, a2 = (2 - sqrt 2)/(2 + sqrt 2)
    f = lowpass2p(100.0, 400.0)
    c = 2 + math.sqrt(2)
    assert f.b == pytest.approx((1 / c, 2 / c, 1 / c)) and f.a == pytest.approx((1.0, 0.0, (2 - math.sqrt(2)) / c))
    assert lowpass2p(0.0, 400.0).b == (1.0,) and lowpass2p(250.0, 400.0).b == (1.0,)   # disabled


def test_filter_state_space_reproduces_the_difference_equation():
    f = series(lowpass2p(30.0, 1000.0), difference(1000.0), lowpass1p(50.0, 1000.0))
    A, B, C, D = f.ss()
    x = np.zeros((A.shape[0], 1))
    u = np.random.default_rng(1).normal(size=200)
    y_ss = []
    for uk in u:
        y_ss.append(float((C @ x + D * uk)[0, 0]))
        x = A @ x + B * uk
    from scipy.signal import lfilter

    assert np.allclose(y_ss, lfilter(f.b, f.a, u), rtol=1e-9, atol=1e-9)


def _controller(dt, fs_r, integral=0.5):
    """A cascade with every block: delay and low-pass on the target, PI + filtered D on the error, FF, D on a_f."""
    from qft.stack.filters import unit_delay

    error = parallel(gain(0.3, dt), integrator(integral, fs_r, delayed=True),
                     series(gain(0.004, dt), difference(fs_r), lowpass1p(40.0, fs_r)))
    return RateController(dt, 2.0, gain(2.0, dt), series(unit_delay(dt), lowpass1p(30.0, fs_r)), error,
                          ff=0.05, accel=-0.0005)


def _plant(expr="1/(J*s^2*(tau*s + 1))", J=0.0123, tau=0.1):
    return Plant.from_parameters(Expression.parse(expr),
                                 [Parameter("J", J, J, J, 1), Parameter("tau", tau, tau, tau, 1)])


def test_single_rate_pure_gain_loop_poles_match_python_control():
    import control

    plant = _plant()
    dt, k = 1 / 400, 0.05
    # u = ff t_f with t_f = -ka theta and no error path: u = -k theta
    ctrl = RateController(dt, k, gain(0.0, dt), gain(1.0, dt), gain(0.0, dt), ff=1.0)
    loop = FirmwareLoop("test", GyroPath(dt), ctrl, 1.0)
    P = control.tf([1.0], np.polymul([0.0123, 0, 0], [0.1, 1]))
    cl = control.feedback(control.sample_system(P, dt, "zoh"), k)
    z_ref = np.sort_complex(np.asarray(cl.poles()))
    ev = np.linalg.eigvals(loop.lifted(plant, 0))
    ev = np.sort_complex(ev[np.abs(ev) > 1e-12])
    assert np.allclose(np.sort(np.abs(ev)), np.sort(np.abs(z_ref)), rtol=1e-7)
    # the hybrid response is -K_theta times the hold
    w = np.array([1.0, 10.0, 100.0])
    x = w * dt
    assert np.allclose(loop.controller_response(w), k * np.exp(-0.5j * x) * np.sinc(x / (2 * math.pi)))


def _simulate(loop, plant, x0, ticks):
    """The firmware's update order, event by event in time: the plant state at every hyperperiod.

    Gyro samples every T_g (filters as difference equations, the output latched), loop
    ticks every T_r (read the latch, run the channels, hold the command), the plant
    propagated exactly between events.
    """
    from fractions import Fraction

    from qft.export.loops import _plant_ss

    sys = _plant_ss(plant, 0, with_rate=True)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    n = A.shape[0]
    Tg, Tr = loop.gyro.dt, loop.controller.dt
    ratio = Fraction(Tr / Tg).limit_denominator(1000)
    p, q = ratio.numerator, ratio.denominator
    rate = series(*loop.gyro.rate_filters) if loop.gyro.rate_filters else gain(1.0, Tg)
    acc = loop.gyro._accel()
    rc = loop.controller

    def lfilt(f, xs, ys):
        b, a = f.b, f.a
        y = sum(b[i] * xs[-1 - i] for i in range(len(b)) if len(xs) > i)
        return y - sum(a[i] * ys[-i] for i in range(1, len(a)) if len(ys) >= i)

    def prop(x, h, u):
        M = expm(np.block([[A, B * loop.torque_per_unit_nm], [np.zeros((1, n + 1))]]) * h)
        return M[:n, :n] @ x + M[:n, n] * u

    x = np.array(x0, float)
    q_in, qf_out, af_out = [], [], []
    r_in, t_out, e_in, e_out = [], [], [], []
    latch = (0.0, 0.0)
    held = 0.0
    delayed = [0.0] * loop.delay_samples
    states = [x.copy()]
    t = 0.0
    for period in range(ticks):
        base = period * q * Tr
        events = sorted([(base + k * Tg, 0) for k in range(p)] + [(base + j * Tr, 1) for j in range(q)])
        for time_, kind in events:
            x = prop(x, time_ - t, held)
            t = time_
            if kind == 0:
                q_in.append(float(C[1] @ x))
                qf_out.append(lfilt(rate, q_in, qf_out))
                af_out.append(lfilt(acc, q_in, af_out) if acc is not None else 0.0)
                latch = (qf_out[-1], af_out[-1])
            else:
                # r = -ka theta; t_f = target(r); e = t_f - q_f; u = error_path(e) + ff t_f + accel a_f
                r_in.append(-rc.ka * float(C[0] @ x))
                t_out.append(lfilt(rc.target, r_in, t_out))
                e_in.append(t_out[-1] - latch[0])
                e_out.append(lfilt(rc.error_path, e_in, e_out))
                u = e_out[-1] + rc.ff * t_out[-1] + rc.accel * latch[1]
                if loop.delay_samples:
                    delayed.append(u)
                    held = delayed.pop(0)
                else:
                    held = u
        x = prop(x, (period + 1) * q * Tr - t, held)
        t = (period + 1) * q * Tr
        states.append(x.copy())
    return np.array(states)


@pytest.mark.parametrize("delay, fs_g", [(0, 2000.0), (1, 2000.0), (0, 1000.0), (2, 1000.0)])
def test_lifted_matrix_equals_a_step_by_step_simulation_of_the_multirate_loop(delay, fs_g):
    # 2000/400: five gyro samples per tick; 1000/400: 2.5, so the ticks read gyro outputs of varying age
    plant = _plant()
    fs_r = 400.0
    dt = 1 / fs_r
    gyro = GyroPath(1 / fs_g, (lowpass2p(80.0, fs_g),), (lowpass2p(60.0, fs_g),))
    ctrl = _controller(dt, fs_r)
    loop = FirmwareLoop("test", gyro, ctrl, 1.0, delay_samples=delay)
    M = loop.lifted(plant, 0)
    sim = _simulate(loop, plant, [0.0, 0.0, 0.01], 40)
    # iterate the lifted map from the same initial state (filters and controller at rest)
    X = np.zeros(M.shape[0])
    X[:3] = [0.0, 0.0, 0.01]
    from qft.export.loops import _plant_ss

    n_p = np.asarray(_plant_ss(plant, 0, with_rate=True).A).shape[0]
    got = [X[:n_p].copy()]
    for _ in range(40):
        X = M @ X
        got.append(X[:n_p].copy())
    assert np.allclose(np.array(got), sim, rtol=1e-9, atol=1e-12 * np.abs(sim).max())


@pytest.mark.parametrize("fs_g", [2000.0, 1000.0])
def test_hybrid_response_is_the_fundamental_of_the_held_command(fs_g):
    # open loop: theta(t) = cos(w t) prescribed; the firmware's held command u(t) (a staircase) has the
    # fundamental -C_y(w)/k_tau e^{j w t}; extracted by exact integration of the staircase over whole periods
    fs_r = 400.0
    dt = 1 / fs_r
    gyro = GyroPath(1 / fs_g, (lowpass2p(80.0, fs_g),), (lowpass2p(60.0, fs_g),))
    ctrl = _controller(dt, fs_r, integral=0.0)
    loop = FirmwareLoop("test", gyro, ctrl, 1.0)
    for w in (3.0, 40.0, 300.0):
        periods = 60
        t_end = periods * 2 * math.pi / w
        tg = np.arange(0.0, t_end + 1.0, gyro.dt)
        qs = -w * np.sin(w * tg)                              # the gyro samples of d/dt cos(w t)
        from scipy.signal import lfilter

        rate = series(*gyro.rate_filters)
        qf = lfilter(rate.b, rate.a, qs)
        af = lfilter(gyro._accel().b, gyro._accel().a, qs)
        ticks = np.arange(0.0, t_end, dt)
        idx = np.floor(ticks / gyro.dt + 1e-9).astype(int)
        th = np.cos(w * ticks)
        t_f = lfilter(ctrl.target.b, ctrl.target.a, -ctrl.ka * th)
        u = lfilter(ctrl.error_path.b, ctrl.error_path.a, t_f - qf[idx]) + ctrl.ff * t_f + ctrl.accel * af[idx]
        # fundamental of the staircase over the last half (transients gone): integral of u e^{-j w t}
        keep = ticks >= t_end / 2
        t0, t1 = ticks[keep], ticks[keep] + dt
        seg = (np.exp(-1j * w * t1) - np.exp(-1j * w * t0)) / (-1j * w)
        span = t1[-1] - t0[0]
        fund = 2 * np.sum(u[keep] * seg) / span
        expect = -loop.controller_response(np.array([w]))[0]
        assert abs(fund - expect) < 2e-3 * abs(expect), (w, fund, expect)


@pytest.mark.parametrize("fs_g, delay", [(2000.0, 0), (1000.0, 1)])
def test_time_stepper_follows_the_lifted_matrix(fs_g, delay):
    # qft.stack.stepper (the flight simulation's firmware loop) against the lifted state-transition matrix
    from qft.export.loops import _plant_ss
    from qft.stack.stepper import FirmwareStepper

    plant = _plant()
    fs_r = 400.0
    dt = 1 / fs_r
    gyro = GyroPath(1 / fs_g, (lowpass2p(80.0, fs_g),), (lowpass2p(60.0, fs_g),))
    loop = FirmwareLoop("test", gyro, _controller(dt, fs_r), 1.0, delay_samples=delay)
    M = loop.lifted(plant, 0)
    sys = _plant_ss(plant, 0, with_rate=True)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    n = A.shape[0]
    x = np.array([0.0, 0.0, 0.01])
    X = np.zeros(M.shape[0])
    X[:n] = x
    stepper = FirmwareStepper(loop, 1)
    p, q, _ = loop.schedule()
    events = sorted([(k * gyro.dt, 0) for k in range(p)] + [(j * dt, 1) for j in range(q)])
    torque, t = 0.0, 0.0
    for period in range(30):
        for time_, kind in events:
            h = period * q * dt + time_ - t
            E = expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * h)
            x = E[:n, :n] @ x + E[:n, n] * torque
            t += h
            if kind == 0:
                stepper.sample_gyro(np.array([float(C[1] @ x)]))
            else:
                torque = float(stepper.tick(np.zeros(1), np.array([float(C[0] @ x)]))[0])
        h = (period + 1) * q * dt - t
        E = expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * h)
        x = E[:n, :n] @ x + E[:n, n] * torque
        t += h
        X = M @ X
        assert np.allclose(x, X[:n], rtol=1e-9, atol=1e-13), period
