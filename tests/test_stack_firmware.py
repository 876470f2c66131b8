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
from qft.stack.filters import difference, gain, integrator, lowpass1p, lowpass2p, series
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


def _plant(expr="1/(J*s^2*(tau*s + 1))", J=0.0123, tau=0.1):
    return Plant.from_parameters(Expression.parse(expr),
                                 [Parameter("J", J, J, J, 1), Parameter("tau", tau, tau, tau, 1)])


def test_single_rate_pure_gain_loop_poles_match_python_control():
    import control

    plant = _plant()
    dt, k = 1 / 400, 0.05
    ctrl = RateController(dt, gain(0.0, dt), gain(-k, dt), gain(0.0, dt))       # u = -k theta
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
    """The firmware's update order, sample by sample: returns the plant state at every tick."""
    from qft.export.loops import _plant_ss

    sys = _plant_ss(plant, 0, with_rate=True)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    n = A.shape[0]
    Tg = loop.gyro.dt
    N = int(round(loop.controller.dt / Tg))
    M = expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * Tg)
    Phi, Gam = M[:n, :n], M[:n, n:]
    rate = series(*loop.gyro.rate_filters) if loop.gyro.rate_filters else gain(1.0, Tg)
    acc = loop.gyro._accel()
    hist_q = []
    chans = loop.controller.channels()
    ins = {1: [], 2: [], 3: []}
    outs = {1: [], 2: [], 3: []}

    def lfilt(f, xs, ys):
        # y[k] = sum b_i x[k-i] - sum a_i y[k-i]
        b, a = f.b, f.a
        y = sum(b[i] * xs[-1 - i] for i in range(len(b)) if len(xs) > i)
        y -= sum(a[i] * ys[-i] for i in range(1, len(a)) if len(ys) >= i)
        return y

    x = np.array(x0, float)
    qf_in, qf_out, af_out = [], [], []
    held = 0.0
    states = [x.copy()]
    delayed = [0.0] * loop.delay_samples
    for _ in range(ticks):
        # tick: gyro sample, filters, controller
        q = float(C[1] @ x)
        hist_q.append(q)
        qf_in.append(q)
        qf = lfilt(rate, qf_in, qf_out)
        qf_out.append(qf)
        af = lfilt(acc, qf_in, af_out) if acc is not None else 0.0
        af_out.append(af)
        theta = float(C[0] @ x)
        u = 0.0
        for j, val in ((1, theta), (2, qf), (3, af)):
            ins[j].append(val)
            yj = lfilt(chans[j], ins[j], outs[j])
            outs[j].append(yj)
            u += yj
        if loop.delay_samples:
            delayed.append(u)
            held = delayed.pop(0)
        else:
            held = u
        for k in range(N):
            x = Phi @ x + Gam[:, 0] * loop.torque_per_unit_nm * held
            if k < N - 1:
                q = float(C[1] @ x)
                qf_in.append(q)
                qf_out.append(lfilt(rate, qf_in, qf_out))
                af_out.append(lfilt(acc, qf_in, af_out) if acc is not None else 0.0)
        states.append(x.copy())
    return np.array(states)


@pytest.mark.parametrize("delay", [0, 1])
def test_lifted_matrix_equals_a_step_by_step_simulation_of_the_multirate_loop(delay):
    plant = _plant()
    fs_g, fs_r = 2000.0, 400.0
    dt = 1 / fs_r
    gyro = GyroPath(1 / fs_g, (lowpass2p(80.0, fs_g),), (lowpass2p(60.0, fs_g),))
    ctrl = RateController(dt, gain(0.0, dt), series(gain(-0.3, dt), integrator(0.5, fs_r)),
                          series(gain(-0.02, dt), lowpass1p(40.0, fs_r)), gain(-0.0005, dt))
    loop = FirmwareLoop("test", gyro, ctrl, 1.0, delay_samples=delay)
    M = loop.lifted(plant, 0)
    sim = _simulate(loop, plant, [0.0, 0.0, 0.01], 60)
    # iterate the lifted map from the same initial state (filters and controller at rest)
    X = np.zeros(M.shape[0])
    X[:3] = [0.0, 0.0, 0.01]
    from qft.export.loops import _plant_ss

    n_p = np.asarray(_plant_ss(plant, 0, with_rate=True).A).shape[0]
    got = [X[:n_p].copy()]
    for _ in range(60):
        X = M @ X
        got.append(X[:n_p].copy())
    assert np.allclose(np.array(got), sim, rtol=1e-9, atol=1e-12 * np.abs(sim).max())
