"""Flight controllers, vectorized over cases.

- :class:`SOSBank`: the exported second-order sections run as the C header does (DF2T).
- :func:`qft_attitude`: roll and pitch by the *exported discrete* QFT prefilter and controller.
- :class:`Cascade` / :func:`cascade_attitude`: the ArduCopter-style attitude cascade (angle P,
  rate PID with filtered D), the firmware's default gains scaled by the full-scale torque.
- :func:`fuzzy_position` (section 4.2) and :func:`cascade_position` (ArduCopter-style).

An attitude step is a callable ``(ref_roll, ref_pitch, roll, pitch, p, q) -> [U2, U3]``
(rad, rad/s in; N m out); a position controller is a callable
``(x, ref, altitude_only=False) -> (roll_ref, pitch_ref, U1)`` (rad, rad, N).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from ..cascade import Cascade
from ..vehicle import Vehicle
from .fuzzy import FuzzyPD
from .model import G

__all__ = ["SOSBank", "CascadeController", "qft_attitude", "cascade_attitude", "ardupilot_gains", "fuzzy_position",
           "cascade_position"]

AttitudeStep = Callable[..., list]


class SOSBank:
    """A DF2T second-order-section filter run on many channels at once (as the C header does).

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
        ``[b0, b1, b2, 1, a1, a2]`` per section (scipy's layout).
    channels : int
        Number of independent channels (cases).
    """

    def __init__(self, sos, channels: int):
        self.sos = np.asarray(sos, dtype=float)
        self.state = np.zeros((channels, self.sos.shape[0], 2))

    def step(self, x: np.ndarray) -> np.ndarray:
        """Filter one sample per channel; returns the ``(channels,)`` outputs."""
        x = np.asarray(x, dtype=float).copy()
        for i, (b0, b1, b2, _, a1, a2) in enumerate(self.sos):
            s = self.state[:, i]
            y = b0 * x + s[:, 0]
            s[:, 0] = b1 * x - a1 * y + s[:, 1]
            s[:, 1] = b2 * x - a2 * y
            x = y
        return x


class CascadeController:
    """ArduCopter-style attitude cascade of one axis, stepped at the loop rate for ``n`` cases at once.

    Angle P, rate PID with a first-order low-pass on the D term (D on the rate error), as
    ``AC_PID`` runs it; the gains are one :class:`qft.cascade.Cascade` (torque units).

    Parameters
    ----------
    gains : qft.cascade.Cascade
        ``Ka`` (1/s), ``Kp, Ki, Kd`` (N m per rad/s, per rad, per rad/s^2).
    d_filter_hz : float
        First-order low-pass on the D term (Hz).
    dt : float
        Loop period (s).
    n : int
        Number of cases.
    """

    def __init__(self, gains: Cascade, d_filter_hz: float, dt: float, n: int):
        self.gains, self.d_filter_hz, self.dt, self.n = gains, float(d_filter_hz), float(dt), int(n)
        self.integ = np.zeros(self.n)
        self.d_state = np.zeros(self.n)
        self.last = np.zeros(self.n)

    def step(self, angle_error: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """Torque (N m) for an angle error (rad) and a body rate (rad/s), one per case."""
        g = self.gains
        err = g.Ka * angle_error - rate
        self.integ += g.Ki * err * self.dt
        alpha = self.dt / (self.dt + 1.0 / (2 * math.pi * self.d_filter_hz))
        self.d_state += alpha * ((err - self.last) / self.dt - self.d_state)
        self.last = err
        return g.Kp * err + self.integ + g.Kd * self.d_state


def qft_attitude(export_data: Mapping, n: int) -> AttitudeStep:
    """Roll and pitch by the exported discrete prefilter and controller (one bank per axis).

    Parameters
    ----------
    export_data : mapping
        The export's data (``["discrete"]["controller"]["sos"]`` and ``["discrete"]["prefilter"]``,
        ``None`` without a prefilter), sampled at the attitude rate.
    n : int
        Number of cases.

    Returns
    -------
    callable
        ``step(ref_roll, ref_pitch, roll, pitch, p, q) -> [U2, U3]`` (rad in, N m out).
    """
    c = np.asarray(export_data["discrete"]["controller"]["sos"])
    f = export_data["discrete"]["prefilter"]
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


def ardupilot_gains(vehicle: Vehicle, baseline: Mapping) -> tuple[Cascade, float]:
    """ArduCopter's normalized attitude gains in torque units (times the full-scale torque).

    Parameters
    ----------
    vehicle : Vehicle
        Gives :attr:`~qft.vehicle.Vehicle.torque_full_scale_nm` (N m).
    baseline : mapping
        ``ATC_ANG_PIT_P`` (1/s), ``ATC_RAT_PIT_P``/``_I``/``_D`` (normalized), ``ATC_RAT_PIT_FLTD`` (Hz).

    Returns
    -------
    (Cascade, float)
        The gains in torque units and the D-filter frequency (Hz).
    """
    b = baseline
    return (Cascade.from_normalized(b["ATC_ANG_PIT_P"], b["ATC_RAT_PIT_P"], b["ATC_RAT_PIT_I"], b["ATC_RAT_PIT_D"],
                                    vehicle.torque_full_scale_nm), float(b["ATC_RAT_PIT_FLTD"]))


def cascade_attitude(gains: tuple[Cascade, float], dt: float, n: int) -> AttitudeStep:
    """Roll and pitch by one :class:`CascadeController` each (``gains`` from :func:`ardupilot_gains`, ``dt`` in s)."""
    banks = {ax: CascadeController(gains[0], gains[1], dt, n) for ax in ("roll", "pitch")}

    def step(ref_roll, ref_pitch, roll, pitch, p, q):
        return [banks["roll"].step(ref_roll - roll, p), banks["pitch"].step(ref_pitch - pitch, q)]
    return step


def fuzzy_position(fx: FuzzyPD, fy: FuzzyPD, fz: FuzzyPD, mass: float) -> Callable:
    """Three fuzzy PD controllers: X -> pitch, Y -> roll (degrees), Z -> thrust correction (N).

    Parameters
    ----------
    fx, fy : FuzzyPD
        X and Y controllers (error in m, rate in m/s, output in deg).
    fz : FuzzyPD
        Altitude controller (output in N).
    mass : float
        Nominal mass (kg) for the hover thrust feed-forward.

    Returns
    -------
    callable
        ``ctrl(x, ref, altitude_only=False) -> (roll_ref_rad, pitch_ref_rad, U1_n)``.
    """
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


def cascade_position(mass: float, pos_p: float = 1.0, vel_p: float = 2.0, z_pos_p: float = 1.0,
                     z_vel_p: float = 5.0, max_tilt_deg: float = 30.0) -> Callable:
    """ArduCopter-style position loop: position P -> velocity target -> acceleration -> lean angles.

    Parameters
    ----------
    mass : float
        Nominal mass (kg).
    pos_p, z_pos_p : float
        Horizontal and vertical position P (1/s).
    vel_p, z_vel_p : float
        Horizontal and vertical velocity P (1/s).
    max_tilt_deg : float
        Lean-angle limit (deg).

    Returns
    -------
    callable
        ``ctrl(x, ref, altitude_only=False) -> (roll_ref_rad, pitch_ref_rad, U1_n)``.
    """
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
