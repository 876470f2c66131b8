"""Discretization of a continuous controller or prefilter: transfer function in z and SOS."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ExportError

__all__ = ["METHODS", "Discrete", "discretize", "verification"]

METHODS = ("tustin", "zoh", "matched")


def _tf(rational):
    import control

    if rational.delay:
        raise ExportError("a controller or prefilter with a dead time cannot be exported")
    return control.tf(rational.num, rational.den)


@dataclass(frozen=True)
class Discrete:
    """A discrete filter: transfer function in z (descending powers) and SOS."""

    num: np.ndarray
    den: np.ndarray
    sos: np.ndarray
    dt: float

    def freqresp(self, omega):
        """Response at ``exp(j omega dt)``."""
        z = np.exp(1j * np.asarray(omega, dtype=float) * self.dt)
        return np.polyval(self.num, z) / np.polyval(self.den, z)

    def sos_freqresp(self, omega):
        from scipy.signal import sosfreqz

        return sosfreqz(self.sos, worN=np.asarray(omega, dtype=float) * self.dt)[1]

    def to_dict(self):
        return {"num_z": [float(x) for x in self.num], "den_z": [float(x) for x in self.den],
                "sos": [[float(x) for x in row] for row in self.sos],
                "sos_layout": "b0 b1 b2 a0 a1 a2 per section (scipy; y = b.x - a1 y1 - a2 y2)"}


def _sos(num, den):
    """Second-order sections of ``num(z)/den(z)``, keeping every delay.

    scipy's ``tf2sos``/``zpk2sos`` pad missing zeros at the origin, which
    silently multiplies the filter by ``z^d`` (drops a ``d``-sample delay):
    here the delay goes back in as explicit ``z^-1`` sections, and the result
    is checked against the transfer function.
    """
    from scipy.signal import zpk2sos

    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    delay = den.size - num.size
    if delay < 0:
        raise ExportError("the discrete controller is not causal")
    z, p = np.roots(num), np.roots(den)
    # an integrator maps to z = 1 exactly; root finding leaves it at 1 +- 1e-15
    p = np.where(np.abs(p - 1.0) < 1e-9, 1.0, p)
    k = num[0] / den[0]
    sos = zpk2sos(z, p, k) if p.size else np.array([[k, 0, 0, 1, 0, 0]])
    if delay:
        # zpk2sos added `delay` zeros at z = 0 (factors z / z); undo with z^-1 sections
        sos = np.vstack([sos, np.tile([0.0, 1.0, 0.0, 1.0, 0.0, 0.0], (delay, 1))])
    return sos


def discretize(expr, fs_hz, method="tustin", prewarp_rad_s=None):
    """The continuous controller ``expr`` at ``fs_hz`` as a :class:`Discrete`.

    ``method``: ``tustin`` (with optional ``prewarp_rad_s``), ``zoh`` or
    ``matched`` (python-control ``sample_system``).  The controller must be
    proper: add a ``realization`` roll-off to an improper PIDD^2.
    """
    import control

    if method not in METHODS:
        raise ExportError(f"--method: expected one of {', '.join(METHODS)}, got {method!r}")
    r = expr.rational()
    if r.relative_degree < 0:
        raise ExportError(f"{expr} is improper (relative degree {r.relative_degree}): "
                          "add a realization roll-off (spec key 'realization') before export")
    dt = 1.0 / float(fs_hz)
    if prewarp_rad_s is not None and method != "tustin":
        raise ExportError("--prewarp applies to the tustin method only")
    if prewarp_rad_s is not None and not 0 < prewarp_rad_s < math.pi / dt:
        raise ExportError(f"--prewarp must lie between 0 and the Nyquist frequency {math.pi / dt:.6g} rad/s")
    try:
        sysd = control.sample_system(_tf(r), dt, method, prewarp_frequency=prewarp_rad_s)
    except Exception as exc:   # python-control's matched method fails on integrators
        raise ExportError(f"python-control could not discretize {expr} with method {method!r} "
                          f"({type(exc).__name__}: {exc}); use tustin or zoh") from None
    num, den = np.asarray(sysd.num[0][0], float), np.asarray(sysd.den[0][0], float)
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ExportError(f"python-control's {method} discretization of {expr} is not finite; use tustin or zoh")
    num, den = num / den[0], den / den[0]
    d = Discrete(num, den, _sos(num, den), dt)
    w = np.geomspace(1e-2, 0.95 * math.pi / dt, 400)
    if method == "tustin":
        # exact reference: Tustin maps z = e^{j w T} to s = j (2/T) tan(w T/2), or with a prewarp
        # frequency wp to s = j wp tan(w T/2) / tan(wp T/2)
        k = 2.0 / dt if prewarp_rad_s is None else prewarp_rad_s / math.tan(prewarp_rad_s * dt / 2)
        want = expr.freqresp(k * np.tan(w * dt / 2))
    else:
        want = d.freqresp(w)
    if not np.allclose(d.sos_freqresp(w), want, rtol=1e-6, atol=1e-12 * np.abs(want).max()):
        raise ExportError("the second-order sections do not reproduce the discretized filter to 1e-6 "
                          f"(a badly conditioned {r.den.size - 1}th-order filter?)")
    return d


def verification(d, expr, up_to_rad_s):
    """Largest gain (%) and phase (deg) error of ``d`` against ``expr`` up to ``up_to_rad_s``."""
    w = np.geomspace(min(1e-2, up_to_rad_s / 100), up_to_rad_s, 2000)
    hc, hd = expr.freqresp(w), d.freqresp(w)
    gain = np.abs(np.abs(hd) / np.abs(hc) - 1.0) * 100
    phase = np.degrees(np.abs(np.angle(hd / hc)))
    return {"up_to_rad_s": float(up_to_rad_s), "max_gain_error_pct": float(gain.max()),
            "max_phase_error_deg": float(phase.max()),
            "at_rad_s": {"gain": float(w[np.argmax(gain)]), "phase": float(w[np.argmax(phase)])}}
