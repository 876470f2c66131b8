"""Nonlinear quadrotor flight simulation (thesis chapter 3 and section 5.1).

- Rigid body, eq. 1-3 (Z-X-Y Euler angles, body rates to Euler rates), rotor
  thrust and torque eq. 4, first-order motors with time constant ``km``
  (``dOmega/dt = (Omega_d - Omega)/km``, as eq. 14a uses ``km``), the mixer of
  eq. 9 inverted, motor speed limits.
- Fixed-step RK4 at 0.5 ms (the thesis's 1 ms cannot hold a 400 Hz loop);
  attitude loop at 400 Hz running the *exported*
  discrete controller and prefilter (second-order sections from
  :mod:`qft.export`); position loop at 100 Hz (fuzzy, section 4.2, or an
  ArduCopter-style cascade); yaw by a PD loop.
- Every case of the uncertainty family runs at once (arrays over cases).

Sign conventions (the thesis's equations disagree in places, see README):
torques are eq. 2b's, ``[l (T2 - T4), l (T3 - T1), -Q1 + Q2 - Q3 + Q4]``, and
the mixer is eq. 9 with its yaw row matched to eq. 2b.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np


__all__ = ["Vehicle6DOF", "SOSBank", "family", "run_scenario", "SCENARIOS", "mse", "error_average_deviation",
           "fuzzy_position", "cascade_position", "step_scenario", "disturbance_scenario", "square_scenario",
           "wind_force"]

G = 9.81
SCENARIOS = ("step", "disturbance", "square")


@dataclass(frozen=True)
class Vehicle6DOF:
    """Per-case parameters (arrays of shape ``(n,)``) of the nonlinear model."""

    m: np.ndarray
    l: np.ndarray
    kT: np.ndarray
    kQ: np.ndarray
    I: np.ndarray            # (n, 3): Ixx, Iyy, Izz
    km: np.ndarray           # motor time constant, s
    omega_max: float

    @property
    def n(self):
        return self.m.size

    def mixer(self):
        """``(n, 4, 4)``: ``[U1, U2, U3, U4] = M @ Omega^2`` (eq. 9, yaw row as eq. 2b)."""
        kT, kQ, l = self.kT, self.kQ, self.l
        z = np.zeros_like(kT)
        M = np.stack([np.stack([kT, kT, kT, kT], -1),
                      np.stack([z, kT * l, z, -kT * l], -1),
                      np.stack([-kT * l, z, kT * l, z], -1),
                      np.stack([-kQ, kQ, -kQ, kQ], -1)], -2)
        return M


def family(vehicle_spec, inertia_points=6, km_points=6, spread=0.25):
    """The 36 cases of Table 2: inertias (together) and km over +-25 %, 6 points each."""
    v = vehicle_spec
    si = np.linspace(1 - spread, 1 + spread, inertia_points)
    sk = np.linspace(1 - spread, 1 + spread, km_points)
    S, K = np.meshgrid(si, sk, indexing="ij")
    S, K = S.ravel(), K.ravel()
    n = S.size
    I = np.stack([v["Ixx"] * S, v["Iyy"] * S, v["Izz"] * S], -1)
    return Vehicle6DOF(np.full(n, v["mass_kg"]), np.full(n, v["arm_length_m"]), np.full(n, v["kT"]),
                       np.full(n, v["kQ"]), I, v["km"] * K, float(v["max_motor_speed_rad_s"])), \
        [{"inertia_scale": float(a), "km": float(v["km"] * b)} for a, b in zip(S, K)]


def rotation(phi, theta, psi):
    """R(z, psi) R(x, phi) R(y, theta), eq. 1: ``(n, 3, 3)``."""
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack([
        np.stack([cp * ct - sf * sp * st, -cf * sp, cp * st + ct * sf * sp], -1),
        np.stack([ct * sp + cp * sf * st, cf * cp, sp * st - cp * ct * sf], -1),
        np.stack([-cf * st, sf, cf * ct], -1)], -2)


def derivatives(v, x, omega_d, torque_dist, force_dist=None):
    """State derivative; ``x`` is ``(n, 16)``: position, velocity, Euler angles, body rates, rotor speeds."""
    vel = x[:, 3:6]
    phi, theta, psi = x[:, 6], x[:, 7], x[:, 8]
    w = x[:, 9:12]
    Om = x[:, 12:16]
    T = v.kT[:, None] * Om ** 2
    Q = v.kQ[:, None] * Om ** 2
    R = rotation(phi, theta, psi)
    acc = R[:, :, 2] * (T.sum(axis=1) / v.m)[:, None]
    acc[:, 2] -= G
    if force_dist is not None:
        acc = acc + force_dist / v.m[:, None]
    tau = np.stack([v.l * (T[:, 1] - T[:, 3]), v.l * (T[:, 2] - T[:, 0]),
                    -Q[:, 0] + Q[:, 1] - Q[:, 2] + Q[:, 3]], -1) + torque_dist
    Iw = v.I * w
    wdot = (tau - np.cross(w, Iw)) / v.I
    # eq. 3: [p, q, r] = E [phi', theta', psi']  ->  Euler rates
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    E = np.stack([np.stack([ct, np.zeros_like(ct), -cf * st], -1),
                  np.stack([np.zeros_like(ct), np.ones_like(ct), sf], -1),
                  np.stack([st, np.zeros_like(ct), cf * ct], -1)], -2)
    eul = np.linalg.solve(E, w[:, :, None])[:, :, 0]
    Omdot = (omega_d - Om) / v.km[:, None]
    return np.concatenate([vel, acc, eul, wdot, Omdot], axis=1)


def rk4(v, x, dt, omega_d, dist, force=None):
    k1 = derivatives(v, x, omega_d, dist, force)
    k2 = derivatives(v, x + 0.5 * dt * k1, omega_d, dist, force)
    k3 = derivatives(v, x + 0.5 * dt * k2, omega_d, dist, force)
    k4 = derivatives(v, x + dt * k3, omega_d, dist, force)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


class SOSBank:
    """A DF2T second-order-section filter run on many channels at once (as the C header does)."""

    def __init__(self, sos, channels):
        self.sos = np.asarray(sos, dtype=float)
        self.state = np.zeros((channels, self.sos.shape[0], 2))

    def step(self, x):
        x = np.asarray(x, dtype=float).copy()
        for i, (b0, b1, b2, _, a1, a2) in enumerate(self.sos):
            s = self.state[:, i]
            y = b0 * x + s[:, 0]
            s[:, 0] = b1 * x - a1 * y + s[:, 1]
            s[:, 1] = b2 * x - a2 * y
            x = y
        return x


@dataclass
class Cascade:
    """ArduCopter-style attitude cascade: angle P, rate PID with filtered D (torque units)."""

    Ka: float
    Kp: float
    Ki: float
    Kd: float
    d_filter_hz: float
    dt: float
    n: int
    integ: np.ndarray = field(default=None)
    d_state: np.ndarray = field(default=None)
    last: np.ndarray = field(default=None)

    def __post_init__(self):
        self.integ = np.zeros(self.n)
        self.d_state = np.zeros(self.n)
        self.last = np.zeros(self.n)

    def step(self, angle_error, rate):
        err = self.Ka * angle_error - rate
        self.integ += self.Ki * err * self.dt
        alpha = self.dt / (self.dt + 1.0 / (2 * math.pi * self.d_filter_hz))
        self.d_state += alpha * ((err - self.last) / self.dt - self.d_state)
        self.last = err
        return self.Kp * err + self.integ + self.Kd * self.d_state


def mse(desired, actual):
    """eq. 22a, per case: ``mean((d - a)^2)`` over time (axis -1)."""
    return np.mean((np.asarray(desired) - np.asarray(actual)) ** 2, axis=-1)


def error_average_deviation(desired, actual):
    """eq. 22b, per case: ``mean(|e - mean(e)|)`` with ``e = d - a``."""
    e = np.asarray(desired) - np.asarray(actual)
    return np.mean(np.abs(e - e.mean(axis=-1, keepdims=True)), axis=-1)


def _attitude_qft(problem_export, n):
    """Roll and pitch: exported discrete prefilter and controller at 400 Hz (one bank each axis)."""
    c = np.asarray(problem_export["discrete"]["controller"]["sos"])
    f = problem_export["discrete"]["prefilter"]
    fsos = None if f is None else np.asarray(f["sos"])
    banks = {ax: (SOSBank(c, n), None if fsos is None else SOSBank(fsos, n)) for ax in ("roll", "pitch")}

    def step(ref_roll, ref_pitch, roll, pitch, p, q):
        out = []
        for ax, ref, y in (("roll", ref_roll, roll), ("pitch", ref_pitch, pitch)):
            C, F = banks[ax]
            r = ref if F is None else F.step(ref)
            out.append(C.step(r - y))
        return out
    return step


def _attitude_cascade(cas, dt, n):
    banks = {ax: Cascade(cas["Ka"], cas["Kp"], cas["Ki"], cas["Kd"], cas["d_filter_hz"], dt, n)
             for ax in ("roll", "pitch")}

    def step(ref_roll, ref_pitch, roll, pitch, p, q):
        return [banks["roll"].step(ref_roll - roll, p), banks["pitch"].step(ref_pitch - pitch, q)]
    return step


def run_scenario(name, vehicle, att_step, pos_ctrl, scenario, progress=None):
    """Fly ``scenario`` for every case; returns time histories (dict of arrays ``(n, steps)``)."""
    v = vehicle
    n = v.n
    # RK4 step: 0.5 ms.  The thesis's 1 ms step cannot hold a 400 Hz loop (2.5 ms is not a
    # multiple of 1 ms); sampling alternately 2 and 3 ms apart distorts the high-gain
    # controller (0.22 of a step response, measured).  0.5 ms divides 2.5 ms and 10 ms.
    dt = scenario.get("dt_s", 5e-4)
    # each loop runs at the first plant step at or after each of its ticks (exact when the
    # step divides the loop period, as the default does)
    att_hz, pos_every = 400.0, int(round(1 / (100 * dt)))
    last_tick = -1
    Minv = np.linalg.inv(v.mixer())
    x = np.zeros((n, 16))
    x[:, 2] = scenario.get("altitude_m", 5.0)
    x[:, 12:16] = np.sqrt(v.m * G / (4 * v.kT))[:, None]
    duration = scenario["duration_s"]
    steps = int(round(duration / dt))
    rec_every = int(round(0.01 / dt))
    keys = ("t", "x", "y", "z", "xd", "yd", "zd", "roll", "pitch", "yaw", "roll_d", "pitch_d", "U1", "U2", "U3", "U4")
    hist = {k: [] for k in keys}
    roll_d = np.zeros(n)
    pitch_d = np.zeros(n)
    U = np.zeros((n, 4))
    U[:, 0] = v.m * G
    target = scenario["target"]                      # callable (t, state) -> (xd, yd, zd, vxd, vyd, vzd, roll_ref, pitch_ref)
    disturbance = scenario.get("disturbance", lambda t, n: np.zeros((n, 3)))
    wind = scenario.get("wind")
    kp_yaw, kd_yaw = 25.0, 10.0          # yaw PD, rad/s^2 per rad and per rad/s (times Izz)
    ref = target(0.0, x)
    for k in range(steps):
        t = k * dt
        if k % pos_every == 0:
            ref = target(t, x)
            if ref["mode"] == "position":
                roll_d, pitch_d, U1 = pos_ctrl(x, ref)
            else:
                roll_d, pitch_d = ref["roll_ref"], ref["pitch_ref"]
                U1 = pos_ctrl(x, ref, altitude_only=True)[2]
            U[:, 0] = U1
        tick = int(math.floor(t * att_hz + 1e-9))
        if tick > last_tick:
            last_tick = tick
            u2, u3 = att_step(roll_d, pitch_d, x[:, 6], x[:, 7], x[:, 9], x[:, 10])
            U[:, 1], U[:, 2] = u2, u3
            U[:, 3] = v.I[:, 2] * (kp_yaw * (0.0 - x[:, 8]) - kd_yaw * x[:, 11])
            om_d = np.sqrt(np.clip(np.einsum("nij,nj->ni", Minv, U), 0.0, v.omega_max ** 2))
        x = rk4(v, x, dt, om_d, disturbance(t, n), None if wind is None else wind(t, n))
        if k % rec_every == 0:
            vals = (np.full(n, t), x[:, 0], x[:, 1], x[:, 2], ref["xd"], ref["yd"], ref["zd"], x[:, 6], x[:, 7],
                    x[:, 8], roll_d, pitch_d, U[:, 0], U[:, 1], U[:, 2], U[:, 3])
            for key, val in zip(keys, vals):
                hist[key].append(np.broadcast_to(np.asarray(val, dtype=float), (n,)).copy())
        if progress and k % 2000 == 0:
            progress(k / steps)
    if progress:
        progress(1.0)
    return {k: np.stack(vv, axis=1) for k, vv in hist.items()}


def fuzzy_position(fx, fy, fz, mass):
    """Three fuzzy PD controllers: X -> pitch, Y -> roll (degrees), Z -> thrust correction (N)."""
    def ctrl(x, ref, altitude_only=False):
        ez, dez = x[:, 2] - ref["zd"], x[:, 5] - ref["vzd"]
        tilt = np.cos(x[:, 6]) * np.cos(x[:, 7])
        U1 = mass * G / np.maximum(tilt, 0.5) - fz(ez, dez)
        if altitude_only:
            return None, None, U1
        ex, dex = x[:, 0] - ref["xd"], x[:, 3] - ref["vxd"]
        ey, dey = x[:, 1] - ref["yd"], x[:, 4] - ref["vyd"]
        # theta > 0 accelerates +X, phi > 0 accelerates -Y (eq. 1 with psi = 0)
        return np.radians(fy(ey, dey)), -np.radians(fx(ex, dex)), U1
    return ctrl


def cascade_position(mass, pos_p=1.0, vel_p=2.0, z_pos_p=1.0, z_vel_p=5.0, max_tilt_deg=30.0):
    """ArduCopter-style position loop: position P -> velocity target -> acceleration -> lean angles."""
    lim = math.radians(max_tilt_deg)

    def ctrl(x, ref, altitude_only=False):
        vz_t = ref["vzd"] + z_pos_p * (ref["zd"] - x[:, 2])
        az = z_vel_p * (vz_t - x[:, 5])
        tilt = np.cos(x[:, 6]) * np.cos(x[:, 7])
        U1 = mass * (G + az) / np.maximum(tilt, 0.5)
        if altitude_only:
            return None, None, U1
        vx_t = ref["vxd"] + pos_p * (ref["xd"] - x[:, 0])
        vy_t = ref["vyd"] + pos_p * (ref["yd"] - x[:, 1])
        ax, ay = vel_p * (vx_t - x[:, 3]), vel_p * (vy_t - x[:, 4])
        return np.clip(-np.arctan(ay / G), -lim, lim), np.clip(np.arctan(ax / G), -lim, lim), U1
    return ctrl


def _hold(altitude, n, roll_ref=0.0, pitch_ref=0.0):
    z = np.zeros(n)
    return {"mode": "attitude", "xd": z, "yd": z, "zd": np.full(n, altitude), "vxd": z, "vyd": z, "vzd": z,
            "roll_ref": np.broadcast_to(roll_ref, (n,)).astype(float),
            "pitch_ref": np.broadcast_to(pitch_ref, (n,)).astype(float)}


def step_scenario(amplitudes_rad, t_step=0.5, duration=3.5, altitude=5.0):
    """Pitch steps (one amplitude per case) at ``t_step`` with the attitude loop alone, altitude held."""
    amps = np.asarray(amplitudes_rad, dtype=float)

    def target(t, x):
        return _hold(altitude, x.shape[0], pitch_ref=amps if t >= t_step else 0.0)
    return {"duration_s": duration, "altitude_m": altitude, "target": target, "t_step": t_step}


@functools.lru_cache(maxsize=8)
def _pendulum_force(hang_s, remove_s, mass, length, damping):
    ts = np.arange(0.0, hang_s + remove_s + 1e-9, 1e-4)
    beta, dbeta, out = 0.0, 0.0, []
    for _ in ts:
        ddb = (G / length) * math.cos(beta) - damping * dbeta
        dbeta += ddb * 1e-4
        beta += dbeta * 1e-4
        tension = mass * (G * math.sin(beta) + length * dbeta ** 2)
        out.append(tension * math.sin(beta))
    force = np.array(out)
    fade = np.clip(1.0 - (ts - hang_s) / remove_s, 0.0, 1.0)
    return ts, force * np.where(ts <= hang_s, 1.0, fade)


def pendulum_torque(t, t_release=2.0, hang_s=1.0, remove_s=1.0, mass=0.1, length=0.63, arm=0.26, damping=2.0):
    """Pitch torque (N m) of a mass released from the rotor plane under rotor 3 on a string.

    The mass swings down as a damped pendulum (released horizontally); the
    string's pull on the arm tip, ``T sin(beta)`` vertically, acts at rotor 3
    (lever ``arm``; eq. 2b gives rotor 3 a positive pitch lever, so a downward
    pull is a negative torque).  After hanging ``hang_s`` the force is removed
    linearly over ``remove_s``.  Solved once on a fine grid; returns the torque at ``t``.
    """
    ts, force = _pendulum_force(hang_s, remove_s, mass, length, damping)
    tt = t - t_release
    return 0.0 if tt < 0 or tt > ts[-1] else -arm * float(np.interp(tt, ts, force))


def disturbance_scenario(duration=6.0, altitude=5.0, t_release=2.0):
    """Hover with the attitude loop; the 100 g pendulum of section 5.3 released at ``t_release``."""
    def dist(t, n):
        d = np.zeros((n, 3))
        d[:, 1] = pendulum_torque(t, t_release)
        return d

    def target(t, x):
        return _hold(altitude, x.shape[0])
    return {"duration_s": duration, "altitude_m": altitude, "target": target, "disturbance": dist,
            "t_release": t_release}


def square_scenario(waypoints, speed=2.5, reach_m=0.3, altitude=5.0, duration=40.0):
    """A moving set point at ``speed`` along ``waypoints`` ``[(x, y, slow), ...]`` at ``altitude``.

    It stops at a slow waypoint until every case is within ``reach_m``, and
    passes fast waypoints without stopping (section 5.2.1).
    """
    pts = [(0.0, 0.0, True)] + [(float(a), float(b), bool(c)) for a, b, c in waypoints]
    state = {"seg": 0, "s": 0.0, "t": 0.0, "done": False}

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


def wind_force(constant_n=(0.0, 0.0, 0.0), gust_n=(0.0, 0.0, 0.0), gust_start_s=10.0, gust_duration_s=3.0):
    """World-frame wind force (N): a constant part plus a (1 - cos) gust, the same on every case."""
    c, g = np.asarray(constant_n, dtype=float), np.asarray(gust_n, dtype=float)

    def force(t, n):
        tau = (t - gust_start_s) / gust_duration_s
        shape = 0.5 * (1 - math.cos(2 * math.pi * tau)) if 0.0 <= tau <= 1.0 else 0.0
        return np.broadcast_to(c + shape * g, (n, 3))
    return force
