"""Discretization of a continuous controller or prefilter: transfer function in z and SOS."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ExportError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..expr import Expression

__all__ = ["METHODS", "Discrete", "discretize", "verification"]

METHODS = ("tustin", "zoh", "matched")


def _tf(rational):
    import control

    if rational.delay:
        raise ExportError("a controller or prefilter with a dead time cannot be exported")
    return control.tf(rational.num, rational.den)


@dataclass(frozen=True)
class Discrete:
    """A discrete filter: transfer function in z (descending powers) and SOS.

    Parameters
    ----------
    num, den : np.ndarray
        Coefficients of ``num(z) / den(z)``, highest power first
        (:func:`discretize` normalizes ``den[0]`` to 1).
    sos : np.ndarray
        Second-order sections ``(n_sections, 6)``, rows ``b0 b1 b2 a0 a1 a2``
        (scipy layout).
    dt : float
        Sample period in s (``1 / fs_hz``).

    Example
    -------
    A one-sample delay ``z^-1`` at 100 Hz is -90 deg at a quarter of the
    sample rate (omega = 50 pi rad/s):

    >>> d = Discrete(np.array([1.0]), np.array([1.0, 0.0]), np.array([[0.0, 1.0, 0.0, 1.0, 0.0, 0.0]]), 0.01)
    >>> round(float(np.degrees(np.angle(d.freqresp(50 * np.pi)))), 6)
    -90.0
    """

    num: np.ndarray
    den: np.ndarray
    sos: np.ndarray
    dt: float

    def freqresp(self, omega: ArrayLike) -> np.ndarray:
        """Response at ``exp(j omega dt)``.

        Parameters
        ----------
        omega : array_like of float
            Frequencies in rad/s.

        Returns
        -------
        np.ndarray
            Complex ``num(z) / den(z)`` at ``z = exp(j omega dt)``, the shape
            of ``omega``.

        Example
        -------
        >>> d = Discrete(np.array([0.5]), np.array([1.0, -0.5]), np.zeros((1, 6)), 1.0)
        >>> complex(d.freqresp(0.0))          # DC gain 0.5 / (1 - 0.5)
        (1+0j)
        """
        z = np.exp(1j * np.asarray(omega, dtype=float) * self.dt)
        return np.polyval(self.num, z) / np.polyval(self.den, z)

    def sos_freqresp(self, omega: ArrayLike) -> np.ndarray:
        """Response of the second-order sections at ``exp(j omega dt)`` (scipy ``sosfreqz``).

        Parameters
        ----------
        omega : array_like of float
            Frequencies in rad/s.

        Returns
        -------
        np.ndarray
            Complex response of the cascade :attr:`sos`, one value per frequency.

        Example
        -------
        >>> d = Discrete(np.array([1.0]), np.array([1.0, 0.0]), np.array([[0.0, 1.0, 0.0, 1.0, 0.0, 0.0]]), 0.01)
        >>> bool(np.allclose(d.sos_freqresp([1.0, 50 * np.pi]), d.freqresp([1.0, 50 * np.pi])))
        True
        """
        from scipy.signal import sosfreqz

        return sosfreqz(self.sos, worN=np.asarray(omega, dtype=float) * self.dt)[1]

    def to_dict(self) -> dict:
        """The filter as plain lists (for the export YAML/JSON).

        Returns
        -------
        dict
            ``num_z``, ``den_z`` (descending powers of z), ``sos`` (rows
            ``b0 b1 b2 a0 a1 a2``) and ``sos_layout`` (a description).
        """
        return {"num_z": [float(x) for x in self.num], "den_z": [float(x) for x in self.den],
                "sos": [[float(x) for x in row] for row in self.sos],
                "sos_layout": "b0 b1 b2 a0 a1 a2 per section (scipy; y = b.x - a1 y1 - a2 y2)"}


def _tustin(r, dt: float, prewarp_rad_s: float | None, expr) -> Discrete:
    """Tustin's map applied to the roots: ``s - c`` becomes ``(K - c)(z - (K + c)/(K - c)) / (z + 1)``.

    Each pole and zero maps exactly (an integrator to ``z = 1``), the relative degree leaves zeros
    at ``z = -1``, and the sections are built from the mapped roots: no polynomial in ``z`` is
    ever factored, so a high-order filter at a high rate (poles clustered near ``z = 1``) keeps
    its accuracy.  ``num``/``den`` (for the record) are the products of the sections' roots.
    """
    from scipy.signal import zpk2sos

    k = 2.0 / dt if prewarp_rad_s is None else prewarp_rad_s / math.tan(prewarp_rad_s * dt / 2)
    num = np.trim_zeros(np.asarray(r.num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(r.den, dtype=float), "f")
    zc = np.roots(num) if num.size > 1 else np.zeros(0, dtype=complex)
    pc = np.roots(den) if den.size > 1 else np.zeros(0, dtype=complex)
    if np.any(np.isclose(zc, k, rtol=1e-12)) or np.any(np.isclose(pc, k, rtol=1e-12)):
        raise ExportError(f"{expr}: a root at s = {k:g} (= 2/T) maps to z = infinity under Tustin at this rate")
    gain = num[0] / den[0] * np.prod(k - zc) / np.prod(k - pc)
    zd = np.r_[(k + zc) / (k - zc), -np.ones(pc.size - zc.size)]
    pd = (k + pc) / (k - pc)
    gain = float(np.real(gain))
    sos = zpk2sos(zd, pd, gain) if pd.size else np.array([[gain, 0, 0, 1, 0, 0]])
    num_z = np.real(gain * np.poly(zd)) if zd.size else np.array([gain])
    den_z = np.real(np.poly(pd)) if pd.size else np.array([1.0])
    return Discrete(num_z, den_z, np.asarray(sos, dtype=float), dt)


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


def discretize(expr: Expression, fs_hz: float, method: str = "tustin", prewarp_rad_s: float | None = None) -> Discrete:
    """The continuous controller ``expr`` at ``fs_hz`` as a :class:`Discrete`.

    ``method``: ``tustin`` (with optional ``prewarp_rad_s``), ``zoh`` or
    ``matched`` (python-control ``sample_system``).  The controller must be
    proper: add a ``realization`` roll-off to an improper PIDD^2.

    Parameters
    ----------
    expr : qft.expr.Expression
        A proper rational controller or prefilter in ``s`` (no dead time).
    fs_hz : float
        Sample rate in Hz.
    method : str
        One of :data:`METHODS`.
    prewarp_rad_s : float, optional
        Tustin prewarp frequency in rad/s, between 0 and the Nyquist
        frequency ``pi fs_hz``.

    Returns
    -------
    Discrete
        Normalized (``den[0] = 1``) transfer function in z and its SOS, whose
        response is checked against the transfer function (tustin: against
        the exact frequency warping) to 1e-6 on 400 points up to 0.95 Nyquist.

    Raises
    ------
    qft.errors.ExportError
        For an unknown method, an improper controller, a dead time, a
        prewarp out of range or with another method, or a failed
        discretization.

    Example
    -------
    Tustin at 2 Hz (T = 0.5 s) maps ``1/(s + 1)`` to ``0.2 (z + 1)/(z - 0.6)``;
    a zero-order hold at ``T = ln 2`` s to ``0.5/(z - 0.5)``, whose SOS
    keeps the one-sample delay as a ``z^-1`` section:

    >>> from qft.expr import Expression
    >>> d = discretize(Expression.parse("1/(s + 1)"), 2.0)
    >>> np.round(d.num, 12).tolist(), d.den.tolist(), d.dt
    ([0.2, 0.2], [1.0, -0.6], 0.5)
    >>> d = discretize(Expression.parse("1/(s + 1)"), 1 / math.log(2), "zoh")
    >>> d.num.tolist(), d.den.tolist(), d.sos.tolist()
    ([0.5], [1.0, -0.5], [[0.5, 0.0, 0.0, 1.0, -0.5, 0.0], [0.0, 1.0, 0.0, 1.0, 0.0, 0.0]])
    """
    import control

    if method not in METHODS:
        raise ExportError(f"--method: expected one of {', '.join(METHODS)}, got {method!r}")
    r = expr.rational()
    if r.delay:
        raise ExportError(f"{expr}: a controller or prefilter with a dead time cannot be exported as a discrete "
                          "filter (the dead time is the plant's)")
    if not np.any(r.num):
        raise ExportError(f"{expr}: a zero controller or prefilter has nothing to export")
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
    def close(d):
        return np.allclose(d.sos_freqresp(w), want, rtol=1e-6, atol=1e-12 * np.abs(want).max())

    if method == "tustin" and not close(d):
        # the z-polynomials lost the clustered roots (a high-order filter at a high rate): map the
        # continuous roots themselves
        d = _tustin(r, dt, prewarp_rad_s, expr)
    if not close(d):
        raise ExportError("the second-order sections do not reproduce the discretized filter to 1e-6 "
                          f"(a badly conditioned filter of order {r.den.size - 1}?)")
    return d


def verification(d: Discrete, expr: Expression, up_to_rad_s: float, omega_map=None) -> dict:
    """Largest gain (%) and phase (deg) error of ``d`` against ``expr`` up to ``up_to_rad_s``.

    Parameters
    ----------
    d : Discrete
        The discrete filter.
    expr : qft.expr.Expression
        The continuous filter it implements.
    up_to_rad_s : float
        Highest frequency compared, in rad/s (2000 log-spaced points from
        ``min(0.01, up_to_rad_s / 100)`` rad/s).
    omega_map : callable, optional
        Where ``expr`` is evaluated for the filter's ``omega`` (default the same ``omega``; a
        w-plane design compares ``d(e^{j omega T})`` with ``expr(j nu(omega))``).

    Returns
    -------
    dict
        ``up_to_rad_s`` (rad/s), ``max_gain_error_pct`` (``| |d|/|expr| - 1 |``
        in %), ``max_phase_error_deg`` (deg) and ``at_rad_s``: the
        frequencies (rad/s) of both maxima.

    Example
    -------
    >>> from qft.expr import Expression
    >>> e = Expression.parse("1/(s + 1)")
    >>> v = verification(discretize(e, 100.0), e, 10.0)
    >>> round(v["max_gain_error_pct"], 3), round(v["max_phase_error_deg"], 4), v["at_rad_s"]
    (0.083, 0.0047, {'gain': 10.0, 'phase': 10.0})
    """
    w = np.geomspace(min(1e-2, up_to_rad_s / 100), up_to_rad_s, 2000)
    hc, hd = expr.freqresp(w if omega_map is None else omega_map(w)), d.freqresp(w)
    gain = np.abs(np.abs(hd) / np.abs(hc) - 1.0) * 100
    phase = np.degrees(np.abs(np.angle(hd / hc)))
    return {"up_to_rad_s": float(up_to_rad_s), "max_gain_error_pct": float(gain.max()),
            "max_phase_error_deg": float(phase.max()),
            "at_rad_s": {"gain": float(w[np.argmax(gain)]), "phase": float(w[np.argmax(phase)])}}
