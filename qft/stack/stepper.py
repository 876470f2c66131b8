"""A :class:`qft.stack.firmware.FirmwareLoop` stepped in time, for ``n`` cases at once (the flight simulation).

The same blocks and update order as the loop's lifted model
(:meth:`FirmwareLoop.lifted`): :meth:`FirmwareStepper.sample_gyro` at every
raw gyro sample (filters, and the latched ``q_f``, ``a_f``);
:meth:`FirmwareStepper.tick` at every loop tick (the rate command from the
setpoint and the angle, the target path, the error path, the feed-forwards,
the delay line), returning the torque (N m) held until the next tick.
"""

from __future__ import annotations

import numpy as np

from .filters import Filter, gain, series
from .firmware import FirmwareLoop

__all__ = ["FilterBank", "FirmwareStepper", "sqrt_controller", "windup_step"]


def sqrt_controller(error: np.ndarray, p: float, limit: float, dt: float) -> np.ndarray:
    """ArduPilot's ``sqrt_controller`` (libraries/AP_Math/control.cpp): ``p error`` near 0, a square root beyond.

    Beyond ``limit/p^2`` the rate is ``sqrt(2 limit (|error| - limit/(2 p^2)))`` (the deceleration
    ``limit``); then clamped to ``|error|/dt``.  ``limit`` 0: linear.

    Example
    -------
    >>> sqrt_controller(np.array([0.1, 1.0, -1.0]), 4.5, 9.6, 0.0025).round(4).tolist()
    [0.45, 3.8274, -3.8274]
    """
    e = np.asarray(error, dtype=float)
    if limit > 0.0:
        ld = limit / (p * p)
        rate = np.where(e > ld, np.sqrt(np.maximum(2.0 * limit * (e - ld / 2.0), 0.0)),
                        np.where(e < -ld, -np.sqrt(np.maximum(2.0 * limit * (-e - ld / 2.0), 0.0)), e * p))
    else:
        rate = e * p
    if dt > 0.0:
        bound = np.abs(e) / dt
        rate = np.minimum(np.maximum(rate, -bound), bound)
    return rate


def windup_step(integral: np.ndarray, error: np.ndarray, ki_dt: float, imax: float,
                limit: np.ndarray) -> np.ndarray:
    """``AC_PID::update_i`` for every case: ``I += e ki dt`` unless ``limit`` and it would grow, then clamped.

    ``(e ki) dt`` in the firmware; here ``e (ki dt)`` (the same to rounding).

    Example
    -------
    >>> windup_step(np.array([0.4, 0.4, 0.4]), np.array([1.0, 1.0, -1.0]), 0.2, 0.5,
    ...             np.array([False, True, True])).tolist()
    [0.5, 0.4, 0.2]
    """
    grow = ~limit | ((integral > 0) & (error < 0)) | ((integral < 0) & (error > 0))
    return np.where(grow, np.clip(integral + error * ki_dt, -imax, imax), integral)


class FilterBank:
    """One :class:`~qft.stack.filters.Filter` for ``n`` signals, transposed direct form II."""

    def __init__(self, f: Filter, n: int):
        m = max(len(f.a), len(f.b))
        self.b = np.zeros(m)
        self.a = np.zeros(m)
        self.b[: len(f.b)] = f.b
        self.a[: len(f.a)] = f.a
        self.b, self.a = self.b / self.a[0], self.a / self.a[0]
        self.z = np.zeros((max(m - 1, 0), n))

    def step(self, x: np.ndarray) -> np.ndarray:
        b, a, z = self.b, self.a, self.z
        y = b[0] * x + (z[0] if z.shape[0] else 0.0)
        for i in range(z.shape[0]):
            nxt = z[i + 1] if i + 1 < z.shape[0] else 0.0
            z[i] = b[i + 1] * x - a[i + 1] * y + nxt
        return y


class FirmwareStepper:
    """The firmware loop of one axis for ``n`` cases: gyro samples and loop ticks, torque out.

    Example
    -------
    A pure angle-P loop (no error path, FF 1): the torque is ``-ka theta`` times the torque per unit:

    >>> from qft.stack.firmware import GyroPath, RateController
    >>> dt = 0.0025
    >>> loop = FirmwareLoop("test", GyroPath(dt), RateController(dt, 2.0, gain(0.0, dt), gain(1.0, dt),
    ...                     gain(0.0, dt), ff=1.0), 3.0)
    >>> s = FirmwareStepper(loop, 1)
    >>> s.sample_gyro(np.zeros(1)); float(s.tick(np.zeros(1), np.array([0.1]))[0])
    -0.6000000000000001
    """

    def __init__(self, loop: FirmwareLoop, n: int):
        self.loop = loop
        g = loop.gyro
        self.rate = FilterBank(series(*(g.rate_filters or (gain(1.0, g.dt),))), n)
        acc = g._accel()
        self.accel = None if acc is None else FilterBank(acc, n)
        c = loop.controller
        self.setpoint = None
        if loop.prefilter is not None:
            # the extra setpoint prefilter at the loop rate (Tustin), as the exported header runs it
            from ..export.discretize import discretize

            d = discretize(loop.prefilter, 1.0 / loop.dt, "tustin")
            num = np.r_[np.zeros(len(d.den) - len(d.num)), d.num]
            self.setpoint = FilterBank(Filter(tuple(num), tuple(d.den), loop.dt), n)
        self.shaper = FilterBank(c.shaper, n)
        self.target = FilterBank(c.target, n)
        w = c.windup
        if w is None:
            self.error = FilterBank(c.error_path, n)
            self.rest = None
        else:                      # the integrator apart, clamped and frozen as the firmware runs it
            self.error = FilterBank(w.error_filter, n)
            self.rest = FilterBank(w.rest, n)
        self.integral = np.zeros(n)
        self.theta_t = np.zeros(n)        # the shaping's attitude and rate targets (Shaping)
        self.w_t = np.zeros(n)
        self.q_f = np.zeros(n)
        self.a_f = np.zeros(n)
        self.delayed = [np.zeros(n) for _ in range(loop.delay_samples)]

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.loop.dt

    @property
    def gyro_hz(self) -> float:
        return 1.0 / self.loop.gyro.dt

    def sample_gyro(self, q: np.ndarray) -> None:
        """One raw gyro sample of the body rate ``q`` (rad/s): filters run, the outputs are latched."""
        q = np.asarray(q, dtype=float)
        self.q_f = self.rate.step(q)
        if self.accel is not None:
            self.a_f = self.accel.step(q)

    def _shaped(self, sh, ref: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """The rate command by :class:`~qft.stack.firmware.Shaping`'s laws (and the targets advanced)."""
        dt = self.loop.dt
        if sh.tc > 0.0:
            w = sqrt_controller(ref - self.theta_t, 1.0 / max(sh.tc, 0.01), sh.accel_max, dt)
            if sh.accel_max > 0.0:
                dv = sh.accel_max * dt
                w = np.minimum(np.maximum(w, self.w_t - dv), self.w_t + dv)
            self.w_t = w
            target = self.theta_t
            self.theta_t = target + w * dt
        else:
            target, w = ref, np.zeros_like(ref)
        return sqrt_controller(target - theta, sh.angle_p, sh.angle_accel, dt) + w

    def tick(self, theta_ref: np.ndarray, theta: np.ndarray, limit: np.ndarray | None = None) -> np.ndarray:
        """One loop tick: torque (N m) from the setpoint and the angle (rad) and the latched gyro outputs.

        ``limit`` (bool per case): the mixer saturated at the previous output, so an integrator
        split out by :class:`~qft.stack.firmware.Windup` may only shrink (None: no limit).
        """
        c = self.loop.controller
        ref = np.asarray(theta_ref, dtype=float)
        if self.setpoint is not None:
            ref = self.setpoint.step(ref)
        sh = c.shaping
        if sh is None:
            r = self.shaper.step(ref) - c.ka * np.asarray(theta, dtype=float)
        else:
            r = self._shaped(sh, ref, np.asarray(theta, dtype=float))
        t_f = self.target.step(r)
        e = self.error.step(t_f - self.q_f)
        w = c.windup
        if w is not None and self.rest is not None:
            self.integral = windup_step(self.integral, e, w.ki * self.loop.dt, w.imax,
                                        np.zeros(e.shape, dtype=bool) if limit is None else limit)
            e = self.rest.step(e) + self.integral
        u = e + c.ff * t_f + c.accel * self.a_f
        if self.delayed:
            self.delayed.append(u)
            u = self.delayed.pop(0)
        return self.loop.torque_per_unit_nm * u
