"""Synthetic closed-loop chirp experiments for the identification tests (a known LTI plant, scipy only).

The plant is qft's pitch plant ``1/(I s^2 (km s + 1))`` (torque -> angle), discretized exactly
with a zero-order hold at ``fs``; a PD controller on the noisy angle and rate closes the loop;
the chirp torque ``r`` is added to the controller's output (ArduPilot's mixer injection); an
unmeasured torque disturbance (low-passed white noise) and sensor noise make ``u`` correlated
with the noise, so the direct estimate ``S_uy / S_uu`` is biased while ``S_ry / S_ru`` is not.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

I_KG_M2, KM_S = 0.0123, 0.1
KP, KD = 0.3, 0.1


def plant(omega, inertia=I_KG_M2, km=KM_S):
    s = 1j * np.asarray(omega, dtype=float)
    return 1.0 / (inertia * s ** 2 * (km * s + 1))


def log_chirp(t, w0, w1, T, amp):
    """A log sweep from w0 to w1 rad/s over T s with 1 s raised-cosine fades, zero after T."""
    k = np.log(w1 / w0)
    r = amp * np.sin(w0 * T / k * (np.exp(np.clip(t, 0, T) / T * k) - 1))
    fade = np.clip(np.minimum(t, T - t), 0, 1.0)
    return r * (0.5 - 0.5 * np.cos(np.pi * fade))


def closed_loop(fs=400.0, duration=44.0, w0=2.0, w1=60.0, amp=0.05, rate_noise=0.0, angle_noise=0.0,
                disturbance=0.0, seed=0, closed=True, inertia=I_KG_M2, km=KM_S, repeats=1):
    """Simulate the experiment (``repeats`` chirps of ``duration`` s in a row); returns
    ``t, r, u, rate_measured, angle_measured`` (SI units)."""
    rng = np.random.default_rng(seed)
    A = np.array([[0, 1, 0], [0, 0, 1 / inertia], [0, 0, -1 / km]])
    B = np.array([[0], [0], [1 / km]])
    Ad, Bd, *_ = signal.cont2discrete((A, B, np.eye(3), np.zeros((3, 1))), 1 / fs, "zoh")
    m = int(round(duration * fs))
    n = m * repeats
    t = np.arange(n) / fs
    r = np.tile(log_chirp(t[:m] - 1.0, w0, w1, duration - 3.0, amp), repeats)
    b, a = signal.butter(1, 2.0 / (fs / 2))
    d = signal.lfilter(b, a, rng.standard_normal(n)) * disturbance * np.sqrt(fs / 4.0)
    n_rate = rate_noise * rng.standard_normal(n)
    n_angle = angle_noise * rng.standard_normal(n)
    x = np.zeros(3)
    u = np.zeros(n)
    y_rate = np.zeros(n)
    y_angle = np.zeros(n)
    for k in range(n):
        y_angle[k] = x[0] + n_angle[k]
        y_rate[k] = x[1] + n_rate[k]
        u[k] = r[k] + (-(KP * y_angle[k] + KD * y_rate[k]) if closed else 0.0)
        x = Ad @ x + Bd[:, 0] * (u[k] + d[k])
    return t, r, u, y_rate, y_angle
