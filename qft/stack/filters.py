"""The discrete filters flight stacks run, with their exact coefficients (one class: a biquad section).

Every filter here is a difference equation at its own sample rate, given by
``b`` and ``a`` coefficients (``a[0] = 1``) in powers of ``z^-1``:

- :func:`lowpass2p`: the second-order Butterworth low-pass of ArduPilot's
  ``LowPassFilter2p`` / ``DigitalBiquadFilter::compute_params``
  (libraries/Filter/LowPassFilter2p.cpp) and PX4's ``math::LowPassFilter2p``
  (src/lib/mathlib/math/filter/LowPassFilter2p.hpp): ``ohm = tan(pi fc/fs)``,
  ``c = 1 + 2 cos(pi/4) ohm + ohm^2``, ``b0 = ohm^2/c``, ``b1 = 2 b0``, ``b2 = b0``,
  ``a1 = 2 (ohm^2 - 1)/c``, ``a2 = (1 - 2 cos(pi/4) ohm + ohm^2)/c``;
  a cutoff of 0 (or at/above Nyquist) disables it (unit gain), as both stacks do;
- :func:`lowpass1p`: ArduPilot's first-order ``LowPassFilter`` used by AC_PID
  (``calc_lowpass_alpha_dt``: ``alpha = dt/(dt + 1/(2 pi fc))``,
  ``y += alpha (x - y)``); 0 disables it;
- :func:`difference`: ``(1 - z^-1)/T``, the backward difference both stacks
  use for a derivative.

A :class:`Filter` evaluates its response at ``z = e^{j w T}`` and gives its
state-space realization (for the exact multirate stability test of
:mod:`qft.stack.firmware`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Filter", "lowpass2p", "lowpass1p", "difference", "gain", "integrator", "series", "parallel",
           "unit_delay"]


@dataclass(frozen=True)
class Filter:
    """``H(z) = (b0 + b1 z^-1 + ...)/(1 + a1 z^-1 + ...)`` at sample period ``dt`` (s)."""

    b: tuple[float, ...]
    a: tuple[float, ...]
    dt: float
    label: str = ""

    def freqresp(self, omega) -> np.ndarray:
        """``H(e^{j w dt})`` at ``omega`` (rad/s)."""
        zi = np.exp(-1j * np.asarray(omega, dtype=float) * self.dt)
        num = np.polyval(np.asarray(self.b, float)[::-1], zi)
        den = np.polyval(np.asarray(self.a, float)[::-1], zi)
        with np.errstate(divide="ignore", invalid="ignore"):
            return num / den          # inf at a pole on the unit circle (an integrator at w = 0)

    @property
    def dc_gain(self) -> float:
        return float(sum(self.b) / sum(self.a))

    def ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A state-space realization ``x+ = A x + B u``, ``y = C x + D u`` (controllable canonical form)."""
        n = max(len(self.a), len(self.b)) - 1
        a = np.zeros(n + 1)
        b = np.zeros(n + 1)
        a[: len(self.a)] = self.a
        b[: len(self.b)] = self.b
        a, b = a / a[0], b / a[0]
        if n == 0:
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[b[0]]])
        A = np.zeros((n, n))
        A[0, :] = -a[1:]
        A[1:, :-1] = np.eye(n - 1)
        B = np.zeros((n, 1))
        B[0, 0] = 1.0
        C = (b[1:] - b[0] * a[1:])[None, :]
        D = np.array([[b[0]]])
        return A, B, C, D


def series(*filters: Filter, label: str = "") -> Filter:
    """The product of filters at the same sample period."""
    dt = filters[0].dt
    if any(abs(f.dt - dt) > 1e-15 * dt for f in filters):
        raise ValueError("series: filters at different sample rates")
    b, a = np.array([1.0]), np.array([1.0])
    for f in filters:
        b = np.convolve(b, f.b)
        a = np.convolve(a, f.a)
    return Filter(tuple(float(x) for x in b), tuple(float(x) for x in a), dt,
                  label or " * ".join(f.label for f in filters))


def parallel(*filters: Filter, label: str = "") -> Filter:
    """The sum of filters at the same sample period (over the product of their denominators)."""
    dt = filters[0].dt
    if any(abs(f.dt - dt) > 1e-15 * dt for f in filters):
        raise ValueError("parallel: filters at different sample rates")
    den = np.array([1.0])
    for f in filters:
        den = np.convolve(den, f.a)
    num = np.zeros(1)
    for i, f in enumerate(filters):
        term = np.asarray(f.b, float)
        for j, g in enumerate(filters):
            if j != i:
                term = np.convolve(term, g.a)
        n = max(num.size, term.size)
        num = np.pad(num, (0, n - num.size)) + np.pad(term, (0, n - term.size))
    return Filter(tuple(float(x) for x in num), tuple(float(x) for x in den), dt,
                  label or " + ".join(f.label for f in filters))


def unit_delay(dt: float, label: str = "one sample") -> Filter:
    """``z^-1``."""
    return Filter((0.0, 1.0), (1.0,), dt, label)


def gain(k: float, dt: float) -> Filter:
    return Filter((float(k),), (1.0,), dt, f"{k:g}")


def lowpass2p(cutoff_hz: float, sample_hz: float, label: str = "") -> Filter:
    """Second-order Butterworth low-pass (ArduPilot ``LowPassFilter2p``, PX4 ``math::LowPassFilter2p``).

    Example
    -------
    Unit DC gain, and -3.01 dB at the cutoff (the bilinear map prewarps it):

    >>> f = lowpass2p(20.0, 400.0)
    >>> round(f.dc_gain, 12), round(20 * math.log10(abs(complex(f.freqresp(2 * math.pi * 20.0)))), 2)
    (1.0, -3.01)
    """
    dt = 1.0 / sample_hz
    name = label or f"2-pole low-pass {cutoff_hz:g} Hz at {sample_hz:g} Hz"
    if cutoff_hz <= 0 or cutoff_hz >= 0.5 * sample_hz:
        return Filter((1.0,), (1.0,), dt, name + " (disabled)")
    ohm = math.tan(math.pi * cutoff_hz / sample_hz)
    c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    a1 = 2.0 * (ohm * ohm - 1.0) / c
    a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c
    return Filter((b0, 2.0 * b0, b0), (1.0, a1, a2), dt, name)


def lowpass1p(cutoff_hz: float, sample_hz: float, label: str = "") -> Filter:
    """First-order low-pass ``y += alpha (x - y)``, ``alpha = dt/(dt + 1/(2 pi fc))`` (ArduPilot AC_PID)."""
    dt = 1.0 / sample_hz
    name = label or f"1-pole low-pass {cutoff_hz:g} Hz at {sample_hz:g} Hz"
    if cutoff_hz <= 0:
        return Filter((1.0,), (1.0,), dt, name + " (disabled)")
    alpha = dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))
    return Filter((alpha,), (1.0, alpha - 1.0), dt, name)


def difference(sample_hz: float, label: str = "") -> Filter:
    """Backward difference ``(x[k] - x[k-1]) / dt``."""
    dt = 1.0 / sample_hz
    return Filter((1.0 / dt, -1.0 / dt), (1.0,), dt, label or f"difference at {sample_hz:g} Hz")


def integrator(ki: float, sample_hz: float, delayed: bool = False, label: str = "") -> Filter:
    """Forward-Euler integral ``ki dt / (1 - z^-1)``, or ``ki dt z^-1/(1 - z^-1)`` when updated after the output."""
    dt = 1.0 / sample_hz
    b = (0.0, ki * dt) if delayed else (ki * dt,)
    return Filter(b, (1.0, -1.0), dt, label or f"integral x {ki:g}")
