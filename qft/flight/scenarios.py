"""Flight scenarios (thesis section 5): pitch steps, the pendulum disturbance, the square, wind;
and the system-identification chirp (:func:`chirp_scenario`, not a thesis scenario).

A scenario is a dict read by :func:`qft.flight.run.run_scenario`: ``duration_s``,
``altitude_m`` (initial hover altitude), ``target`` (a callable ``(t, x) -> ref``
with ``mode`` ``'attitude'`` or ``'position'``), optionally ``disturbance``
(``(t, n) -> (n, 3)`` body torque, N m), ``wind`` (``(t, n) -> (n, 3)`` world force, N),
``dt_s`` (the RK4 step), and for a chirp experiment ``injection`` (``t -> torque``, N m,
added to the actuator command of ``injection_axis`` at every attitude tick), ``sensor``
(``(angles, rates) -> (angles, rates)``, the measured ``(n, 2)`` roll/pitch signals the
controller sees and the log records) and ``log_chirp`` (record the experiment at the loop rate).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .model import G

__all__ = ["SCENARIOS", "FLIGHTS", "step_scenario", "disturbance_scenario", "square_scenario", "square_waypoints",
           "pendulum_torque", "wind_force", "scenario_from_spec", "chirp_scenario", "chirp_waveform", "GyroNoise",
           "CHIRP_COLUMNS"]

#: The scenarios a flight spec may configure (``scenarios.wind`` is an option of them, not one).
SCENARIOS = ("step", "disturbance", "square")
#: Every scenario ``qft simulate`` flies: the spec's, and the identification chirp (configured by
#: :func:`chirp_scenario`'s defaults; not a spec block).
FLIGHTS = SCENARIOS + ("chirp",)
#: Columns of the chirp experiment's CSV (what :mod:`qft.identify.csv` reads).
CHIRP_COLUMNS = ("time_s", "injection", "actuator", "rate_rad_s", "angle_rad")

#: Time step (s) of the pendulum's own fine integration (semi-implicit Euler), far below the RK4 step.
_PENDULUM_DT_S = 1e-4


def _hold(altitude, n, roll_ref=0.0, pitch_ref=0.0):
    z = np.zeros(n)
    return {"mode": "attitude", "xd": z, "yd": z, "zd": np.full(n, altitude), "vxd": z, "vyd": z, "vzd": z,
            "roll_ref": np.broadcast_to(roll_ref, (n,)).astype(float),
            "pitch_ref": np.broadcast_to(pitch_ref, (n,)).astype(float)}


def step_scenario(amplitudes_rad, t_step: float = 0.5, duration: float = 3.5, altitude: float = 5.0) -> dict:
    """Pitch steps (one amplitude per case) at ``t_step`` with the attitude loop alone, altitude held.

    Parameters
    ----------
    amplitudes_rad : array_like, shape (n,)
        Step amplitude of each case (rad).
    t_step : float
        Time of the step (s).
    duration : float
        Length of the flight (s).
    altitude : float
        Hover altitude (m).

    Returns
    -------
    dict
        The scenario (with ``t_step`` for the metrics).
    """
    amps = np.asarray(amplitudes_rad, dtype=float)

    def target(t, x):
        return _hold(altitude, x.shape[0], pitch_ref=amps if t >= t_step else 0.0)
    return {"duration_s": duration, "altitude_m": altitude, "target": target, "t_step": t_step}


@functools.lru_cache(maxsize=8)
def _pendulum_force(hang_s, remove_s, mass, length, damping):
    ts = np.arange(0.0, hang_s + remove_s + 1e-9, _PENDULUM_DT_S)
    beta, dbeta, out = 0.0, 0.0, []
    for _ in ts:
        ddb = (G / length) * math.cos(beta) - damping * dbeta
        dbeta += ddb * _PENDULUM_DT_S
        beta += dbeta * _PENDULUM_DT_S
        tension = mass * (G * math.sin(beta) + length * dbeta ** 2)
        out.append(tension * math.sin(beta))
    force = np.array(out)
    fade = np.clip(1.0 - (ts - hang_s) / remove_s, 0.0, 1.0)
    return ts, force * np.where(ts <= hang_s, 1.0, fade)


def pendulum_torque(t: float, t_release: float = 2.0, hang_s: float = 1.0, remove_s: float = 1.0,
                    mass: float = 0.1, length: float = 0.63, arm: float = 0.26, damping: float = 2.0) -> float:
    """Pitch torque (N m) of a mass released from the rotor plane under rotor 3 on a string.

    The mass swings down as a damped pendulum (released horizontally); the
    string's pull on the arm tip, ``T sin(beta)`` vertically, acts at rotor 3
    (lever ``arm``; eq. 2b gives rotor 3 a positive pitch lever, so a downward
    pull is a negative torque).  After hanging ``hang_s`` the force is removed
    linearly over ``remove_s``.  Solved once on a fine grid; returns the torque at ``t``.

    Parameters
    ----------
    t, t_release, hang_s, remove_s : float
        Time, release time, hanging time and removal time (s).
    mass, length, arm : float
        Mass (kg), string length (m), lever of rotor 3 (m).
    damping : float
        Damping of the swing (1/s).

    Returns
    -------
    float
        Pitch torque (N m).
    """
    ts, force = _pendulum_force(hang_s, remove_s, mass, length, damping)
    tt = t - t_release
    return 0.0 if tt < 0 or tt > ts[-1] else -arm * float(np.interp(tt, ts, force))


def disturbance_scenario(duration: float = 6.0, altitude: float = 5.0, t_release: float = 2.0) -> dict:
    """Hover with the attitude loop; the 100 g pendulum of section 5.3 released at ``t_release`` (s).

    ``duration`` in s, ``altitude`` in m; returns the scenario (with ``t_release`` for the metrics).
    """
    def dist(t, n):
        d = np.zeros((n, 3))
        d[:, 1] = pendulum_torque(t, t_release)
        return d

    def target(t, x):
        return _hold(altitude, x.shape[0])
    return {"duration_s": duration, "altitude_m": altitude, "target": target, "disturbance": dist,
            "t_release": t_release}


def square_waypoints(side: float) -> list[tuple[float, float, bool]]:
    """The square of side ``side`` (m): slow corners, fast side midpoints, back to the origin."""
    h = side / 2
    return [(h, 0, False), (side, 0, True), (side, h, False), (side, side, True),
            (h, side, False), (0, side, True), (0, h, False), (0, 0, True)]


def square_scenario(waypoints: Sequence, speed: float = 2.5, reach_m: float = 0.3, altitude: float = 5.0,
                    duration: float = 40.0) -> dict:
    """A moving set point at ``speed`` (m/s) along ``waypoints`` ``[(x_m, y_m, slow), ...]`` at ``altitude`` (m).

    It stops at a slow waypoint until every case is within ``reach_m`` (m), and
    passes fast waypoints without stopping (section 5.2.1).  The target keeps
    state: build a new scenario for each flight.
    """
    pts = [(0.0, 0.0, True)] + [(float(a), float(b), bool(c)) for a, b, c in waypoints]
    state: dict[str, Any] = {"seg": 0, "s": 0.0, "t": 0.0, "done": False}

    def target(t, x):
        n = x.shape[0]
        dt = t - state["t"]
        state["t"] = t
        seg = state["seg"]
        if seg < len(pts) - 1:
            (x0, y0, _), (x1, y1, slow) = pts[seg], pts[seg + 1]
            length = math.hypot(x1 - x0, y1 - y0)
            state["s"] = min(length, state["s"] + speed * dt)
            if state["s"] >= length:
                reached = np.all(np.hypot(x[:, 0] - x1, x[:, 1] - y1) < reach_m)
                if (not slow or reached) and seg + 1 < len(pts) - 1:
                    # on to the next segment, carrying the distance travelled past the waypoint
                    state["seg"], state["s"] = seg + 1, 0.0
                    (x0, y0, _), (x1, y1, slow) = pts[seg + 1], pts[seg + 2]
                    length = math.hypot(x1 - x0, y1 - y0)
                elif not slow or reached:
                    state["seg"] = seg + 1
            u = (state["s"] / length) if length else 1.0
            xd, yd = x0 + u * (x1 - x0), y0 + u * (y1 - y0)
            moving = state["s"] < length
            vx = speed * (x1 - x0) / length if moving and length else 0.0
            vy = speed * (y1 - y0) / length if moving and length else 0.0
        else:
            xd, yd, vx, vy = pts[-1][0], pts[-1][1], 0.0, 0.0
        z = np.zeros(n)
        return {"mode": "position", "xd": np.full(n, xd), "yd": np.full(n, yd), "zd": np.full(n, altitude),
                "vxd": np.full(n, vx), "vyd": np.full(n, vy), "vzd": z, "roll_ref": z, "pitch_ref": z}
    return {"duration_s": duration, "altitude_m": altitude, "target": target}


def wind_force(constant_n=(0.0, 0.0, 0.0), gust_n=(0.0, 0.0, 0.0), gust_start_s: float = 10.0,
               gust_duration_s: float = 3.0) -> Callable:
    """World-frame wind force (N): a constant part plus a (1 - cos) gust, the same on every case.

    Parameters
    ----------
    constant_n, gust_n : array_like, shape (3,)
        Constant force and gust peak (N, world X, Y, Z).
    gust_start_s, gust_duration_s : float
        Start and length of the gust (s).

    Returns
    -------
    callable
        ``force(t, n) -> (n, 3)`` (N).
    """
    c, g = np.asarray(constant_n, dtype=float), np.asarray(gust_n, dtype=float)

    def force(t, n):
        tau = (t - gust_start_s) / gust_duration_s
        shape = 0.5 * (1 - math.cos(2 * math.pi * tau)) if 0.0 <= tau <= 1.0 else 0.0
        return np.broadcast_to(c + shape * g, (n, 3))
    return force


def scenario_from_spec(name: str, scenarios: Mapping, amplitudes_rad=None) -> dict:
    """The scenario ``name`` configured by a flight spec's ``scenarios`` block (defaults where absent).

    Parameters
    ----------
    name : str
        One of :data:`SCENARIOS`.
    scenarios : mapping
        The flight spec's ``scenarios`` block (``wind`` included).
    amplitudes_rad : array_like, optional
        For ``step``: the amplitude of each case (rad).

    Returns
    -------
    dict
        The scenario, with ``wind`` when the spec's wind applies to it.
    """
    cfg = scenarios.get(name, {})
    if name == "step":
        sc = step_scenario(amplitudes_rad, cfg.get("t_step_s", 0.5), cfg.get("duration_s", 3.5))
    elif name == "disturbance":
        sc = disturbance_scenario(cfg.get("duration_s", 6.0), cfg.get("altitude_m", 5.0), cfg.get("release_s", 2.0))
    else:
        sc = square_scenario(square_waypoints(cfg.get("side_m", 10.0)), cfg.get("speed_m_s", 2.5),
                             cfg.get("reach_m", 0.3), cfg.get("altitude_m", 5.0), cfg.get("duration_s", 45.0))
    w = scenarios.get("wind")
    if w and name in w.get("applies_to", ["square"]):
        sc["wind"] = wind_force(w.get("constant_n", (0, 0, 0)), w.get("gust_n", (0, 0, 0)),
                                w.get("gust_start_s", 10.0), w.get("gust_duration_s", 3.0))
    return sc


# ---------------------------------------------------------------- system identification chirp

def chirp_waveform(t, omega_start: float, omega_stop: float, t_fade_in: float, t_record: float,
                   t_fade_out: float, magnitude: float = 1.0) -> np.ndarray:
    """ArduPilot's SYSID chirp (``ModeSystemId::waveform``), in rad/s: lead-in, log sweep, fades.

    Two full cycles at ``omega_start`` (``time_const_freq = 2 / f_start``), then a logarithmic
    sweep to ``omega_stop`` ending at ``t_record``; a raised-cosine fade-in over ``t_fade_in``
    and fade-out over the last ``t_fade_out`` of ``t_record``; zero before 0 and after
    ``t_record``.  Source: ArduPilot ``ArduCopter/mode_systemid.cpp`` at commit
    00f3ec237e2db3f269db47af51b47d85eddb4419 (``waveform()``).

    Parameters
    ----------
    t : array_like
        Time since the start of the injection (s).
    omega_start, omega_stop : float
        Sweep start and stop frequencies (rad/s).
    t_fade_in, t_record, t_fade_out : float
        Fade-in time, total sweep length (lead-in included), fade-out time (s).
    magnitude : float
        Amplitude.

    Returns
    -------
    ndarray
        The waveform at ``t``.

    Example
    -------
    >>> t = np.linspace(0, 40, 40001)
    >>> r = chirp_waveform(t, 2.0, 60.0, 3.0, 36.0, 1.0, 0.5)
    >>> float(np.max(np.abs(r))) <= 0.5, float(r[-1])
    (True, 0.0)
    """
    t = np.asarray(t, dtype=float)
    t_const = 2 * 2 * np.pi / omega_start
    if not t_record > t_const:
        raise ValueError(f"t_record ({t_record:g} s) must exceed the lead-in of two cycles ({t_const:g} s)")
    B = math.log(omega_stop / omega_start)
    window = np.where(t <= 0, 0.0,
                      np.where(t <= t_fade_in, 0.5 - 0.5 * np.cos(np.pi * t / max(t_fade_in, 1e-12)),
                               np.where(t <= t_record - t_fade_out, 1.0,
                                        np.where(t <= t_record,
                                                 0.5 - 0.5 * np.cos(np.pi * (t - (t_record - t_fade_out))
                                                                    / max(t_fade_out, 1e-12) + np.pi), 0.0))))
    sweep = omega_start * (t_record - t_const) / B * (np.exp(B * (t - t_const) / (t_record - t_const)) - 1)
    phase = np.where(t <= t_const, omega_start * t - omega_start * t_const, sweep)
    return np.where((t <= 0) | (t > t_record), 0.0, window * magnitude * np.sin(phase))


class GyroNoise:
    """Measured roll/pitch rates and angles: white gyro noise and the attitude estimate's drift.

    Each attitude tick adds independent normal noise of standard deviation ``gyro_rad_s`` to
    the body rates; the angle the controller sees (and the log records) carries the gyro noise
    integrated through a complementary filter of time constant ``tau_s``
    (``e[k+1] = exp(-T/tau) e[k] + T n[k]``).  Seeded by a :class:`numpy.random.Generator`.

    Parameters
    ----------
    gyro_rad_s : float
        Standard deviation of the gyro noise per sample (rad/s).
    rng : numpy.random.Generator
        The noise source.
    period_s : float
        The attitude tick (s).
    tau_s : float
        Complementary-filter time constant of the angle estimate (s).
    """

    def __init__(self, gyro_rad_s: float, rng: np.random.Generator, period_s: float, tau_s: float = 1.0):
        self.sigma, self.rng, self.T = float(gyro_rad_s), rng, float(period_s)
        self.a = math.exp(-self.T / tau_s)
        self.drift: np.ndarray | None = None

    def __call__(self, angles: np.ndarray, rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        noise = self.sigma * self.rng.standard_normal(rates.shape)
        if self.drift is None:
            self.drift = np.zeros(rates.shape)
        out = angles + self.drift
        self.drift = self.a * self.drift + self.T * noise
        return out, rates + noise


def chirp_scenario(axis: str = "pitch", amplitude_nm: float = 0.05, omega_start: float = 2.0,
                   omega_stop: float = 60.0, t_fade_in: float = 3.0, t_record: float = 36.0,
                   t_fade_out: float = 1.0, t_start: float = 0.5, t_settle: float = 1.0,
                   gyro_noise_rad_s: float = 1e-3, rng: np.random.Generator | None = None,
                   altitude: float = 5.0, dt_s: float = 1.25e-3, attitude_rate_hz: float = 400.0) -> dict:
    """Hover with the attitude loop closed; a chirp torque injected at the actuator command of ``axis``.

    Like ArduPilot's SYSID mode with ``SID_AXIS`` = 10/11 (mixer roll/pitch): the torque
    :func:`chirp_waveform` is added to the controller's output at every attitude tick (held
    until the next one); the gyro and the angle estimate are noisy (:class:`GyroNoise`).  The
    run records, at every attitude tick, the columns :data:`CHIRP_COLUMNS`.

    Parameters
    ----------
    axis : {'pitch', 'roll'}
        The excited axis.
    amplitude_nm : float
        Chirp torque amplitude (N m).
    omega_start, omega_stop : float
        Sweep band (rad/s).
    t_fade_in, t_record, t_fade_out : float
        As :func:`chirp_waveform` (s).
    t_start, t_settle : float
        Hover before the injection and after it (s): the record keeps the responses' tails.
    gyro_noise_rad_s : float
        Gyro noise per sample (rad/s); 0 for none.
    rng : numpy.random.Generator, optional
        Noise source (default ``numpy.random.default_rng(0)``).
    altitude : float
        Hover altitude (m).
    dt_s : float
        RK4 step (s); 1.25 ms divides the 2.5 ms attitude tick and the 10 ms position tick, and
        its RK4 error is below 1e-6 relative at the sweep's top (``(omega dt)^5 / 120``).
    attitude_rate_hz : float
        The attitude loop rate the noise is drawn at (Hz).

    Returns
    -------
    dict
        The scenario (with ``chirp`` settings for the record).
    """
    if axis not in ("pitch", "roll"):
        raise ValueError(f"axis: expected 'pitch' or 'roll', got {axis!r}")
    rng = np.random.default_rng(0) if rng is None else rng
    settings = {"axis": axis, "amplitude_nm": amplitude_nm, "omega_start_rad_s": omega_start,
                "omega_stop_rad_s": omega_stop, "t_fade_in_s": t_fade_in, "t_record_s": t_record,
                "t_fade_out_s": t_fade_out, "t_start_s": t_start, "t_settle_s": t_settle,
                "gyro_noise_rad_s": gyro_noise_rad_s, "dt_s": dt_s, "injection_point": "actuator command (torque)"}

    def injection(t):
        return float(chirp_waveform(t - t_start, omega_start, omega_stop, t_fade_in, t_record, t_fade_out,
                                    amplitude_nm))

    def target(t, x):
        return _hold(altitude, x.shape[0])
    sc = {"duration_s": t_start + t_record + t_settle, "altitude_m": altitude, "target": target, "dt_s": dt_s,
          "injection": injection, "injection_axis": axis, "log_chirp": True, "chirp": settings}
    if gyro_noise_rad_s > 0:
        sc["sensor"] = GyroNoise(gyro_noise_rad_s, rng, 1.0 / attitude_rate_hz)
    return sc
