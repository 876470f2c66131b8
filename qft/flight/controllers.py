"""Flight controllers, vectorized over cases.

- :class:`SOSBank`: the exported second-order sections run as the C header does (DF2T).
- :func:`qft_attitude`: roll and pitch by the *exported discrete* QFT prefilter and controller.
- :class:`FirmwareAttitude`: a flight stack's attitude loop as its firmware runs it
  (:mod:`qft.stack`: gyro and D-term filters at the raw gyro rate, the loop rate, the setpoint
  path, the mixer), a stack design's or a stack's baseline (:func:`stack_baseline`).
- :func:`fuzzy_position` (section 4.2) and :func:`cascade_position` (ArduCopter-style).

An attitude step is a callable ``(ref_roll, ref_pitch, roll, pitch, p, q) -> [U2, U3]``
(rad, rad/s in; N m out); a position controller is a callable
``(x, ref, altitude_only=False) -> (roll_ref, pitch_ref, U1)`` (rad, rad, N).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from ..vehicle import Vehicle
from .fuzzy import FuzzyPD
from .model import G

__all__ = ["SOSBank", "QFTAttitude", "qft_attitude", "FirmwareAttitude", "RatedAttitude", "stack_baseline",
           "fuzzy_position", "cascade_position"]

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


class QFTAttitude:
    """Roll and pitch by the exported discrete prefilter and controller (one bank per axis); see :func:`qft_attitude`.

    Attributes
    ----------
    controller_sos, prefilter_sos : ndarray, shape (n_sections, 6)
        The exported sections (``prefilter_sos`` ``None`` without a prefilter), read by the batched flight.
    """

    def __init__(self, controller_sos, prefilter_sos, n: int):
        self.controller_sos = np.asarray(controller_sos, dtype=float)
        self.prefilter_sos = None if prefilter_sos is None else np.asarray(prefilter_sos, dtype=float)
        self.banks = {ax: (SOSBank(self.controller_sos, n),
                           None if self.prefilter_sos is None else SOSBank(self.prefilter_sos, n))
                      for ax in ("roll", "pitch")}

    def __call__(self, ref_roll, ref_pitch, roll, pitch, p, q):
        out = []
        for ax, ref, y in (("roll", ref_roll, roll), ("pitch", ref_pitch, pitch)):
            C, F = self.banks[ax]
            r = ref if F is None else F.step(ref)
            out.append(C.step(r - y))
        return out


def qft_attitude(export_data: Mapping, n: int) -> QFTAttitude:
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
    QFTAttitude
        ``step(ref_roll, ref_pitch, roll, pitch, p, q) -> [U2, U3]`` (rad in, N m out).
    """
    f = export_data["discrete"]["prefilter"]
    return QFTAttitude(export_data["discrete"]["controller"]["sos"], None if f is None else f["sos"], n)


def fuzzy_position(fx: FuzzyPD | Callable, fy: FuzzyPD | Callable, fz: FuzzyPD | Callable, mass: float) -> Callable:
    """Three fuzzy PD controllers: X -> pitch, Y -> roll (degrees), Z -> thrust correction (N).

    Parameters
    ----------
    fx, fy : FuzzyPD or callable
        X and Y controllers (error in m, rate in m/s, output in deg); a callable with
        :meth:`FuzzyPD.__call__`'s signature (e.g. :class:`qft.flight.batch.CompiledFuzzy`) is accepted.
    fz : FuzzyPD or callable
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


class FirmwareAttitude:
    """Roll and pitch by a flight stack's firmware loop (:class:`qft.stack.stepper.FirmwareStepper` per axis).

    Called like every attitude step at its :attr:`rate_hz`; :meth:`sample_gyro` is called by the
    simulation at every raw gyro sample (:attr:`gyro_hz`), so the gyro and D-term filters run at
    the rate the firmware runs them.
    """

    def __init__(self, stack, n: int):
        from ..stack.stepper import FirmwareStepper

        self.stack = stack
        self.axes = {ax: FirmwareStepper(stack.on_axis(ax).loop(), n) for ax in ("roll", "pitch")}
        self.rate_hz = self.axes["pitch"].rate_hz
        self.gyro_hz = self.axes["pitch"].gyro_hz
        #: the motor mixer the stack runs in flight: ``ardupilot`` (:mod:`qft.flight.mixer`, which sets
        #: :attr:`limit`) or ``linear`` (the vehicle's matrix, each motor clamped: PX4's allocator is
        #: not modelled)
        self.mixer = "ardupilot" if stack.name == "ardupilot" else "linear"
        #: the mixer's roll/pitch limit flag of the previous output, per case (read by the rate PIDs)
        self.limit = np.zeros(n, dtype=bool)

    def sample_gyro(self, p, q) -> None:
        self.axes["roll"].sample_gyro(p)
        self.axes["pitch"].sample_gyro(q)

    def __call__(self, ref_roll, ref_pitch, roll, pitch, p, q):
        lim = self.limit
        return [self.axes["roll"].tick(ref_roll, roll, lim), self.axes["pitch"].tick(ref_pitch, pitch, lim)]


class RatedAttitude:
    """An attitude step function run at ``rate_hz`` (the exported filters' sample rate)."""

    def __init__(self, step: AttitudeStep, rate_hz: float):
        self.step, self.rate_hz = step, float(rate_hz)

    def __call__(self, *args):
        return self.step(*args)


def stack_baseline(name: str, vehicle: Vehicle, gains: Mapping | None = None):
    """The stack's firmware loop (shipped defaults; ArduPilot's pitch gains from ``gains``) on ``vehicle``."""
    from ..stack.params import validate
    from ..stack.spec import STACKS, StackSpec

    module = STACKS[name]
    over = {k: float(v) for k, v in (gains or {}).items()}
    values = validate(module.PARAMS, "pitch", over, f"baseline.attitude ({name})")
    return StackSpec(name, "pitch", vehicle.frame, vehicle.max_thrust_n, vehicle.arm_length_m, values)
