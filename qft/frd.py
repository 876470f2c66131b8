"""Measured frequency responses (FRD): one member of a plant family known only at its measured frequencies.

A measured member is a table ``omega_rad_s, mag_db, phase_deg[, coherence]``
(a CSV file, arrays, or a ``control.FrequencyResponseData``).  It has no model:

- **Interpolation rule.**  Between two measured frequencies the response is
  interpolated *linearly in log omega*, separately for the magnitude in dB and
  the unwrapped phase (degrees); at a measured frequency it is the measured
  value.  The phase is unwrapped along frequency (:func:`numpy.unwrap`), which
  assumes the measured phase moves by less than 180 deg between neighbouring
  samples.  Outside the measured band ``[omega[0], omega[-1]]`` nothing is
  extrapolated: asking for it raises :class:`FrdBandError` (a
  :class:`~qft.errors.SpecError`: bad input, exit 2).
- **Coherence.**  Where the file gives a coherence, a design frequency whose
  bracketing samples have a coherence below :data:`COHERENCE_WARN` is flagged
  (the smaller of the two bracketing values is taken).
- **Error bound of the rule.**  For a smooth response the error of linear
  interpolation is at most ``h^2/8 max|f''|`` with ``h`` the log-frequency
  step (natural log) and ``f`` the dB or phase curve as a function of
  ``ln omega``.  A first-order lag has ``max|d^2 dB / d(ln omega)^2| = 4.34 dB``
  and ``max|d^2 phase / d(ln omega)^2| = 14.3 deg``; integrators and dead-time-
  free gains add nothing (their dB is linear, their phase constant in
  ``ln omega``).  So 50 samples per decade (``h = 0.046``) keep the error of
  each lag below 1.2e-3 dB and 3.8e-3 deg (asserted in ``tests/test_frd.py``).
  A dead time ``e^{-s tau}`` has phase ``-omega tau``, exponential in
  ``ln omega``: sample it densely (its error grows as ``(omega tau) h^2/8``).

CSV format: UTF-8 text, a header line exactly ``omega_rad_s,mag_db,phase_deg``
or ``omega_rad_s,mag_db,phase_deg,coherence``, then one row per frequency:
omega in rad/s (positive, strictly increasing), the magnitude in dB, the phase
in degrees (wrapped or not), the coherence in ``[0, 1]``.  Empty lines and
lines starting with ``#`` are skipped.  Every problem is reported with the
file, line and column.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._arrays import readonly
from .errors import SpecError

__all__ = ["MeasuredResponse", "FrdBandError", "COHERENCE_WARN", "FRD_COLUMNS", "FRD_MAX_BYTES", "DataNyquist",
           "nyquist_on_data",
           "FRD_MAX_ROWS", "read_frd_csv", "write_frd_csv"]

#: A design frequency whose bracketing samples have a coherence below this is flagged (a warning).
COHERENCE_WARN = 0.9
#: The required columns of an FRD CSV file (``coherence`` may follow).
FRD_COLUMNS = ("omega_rad_s", "mag_db", "phase_deg")
#: Size limit of one FRD CSV file (a few thousand rows are ~100 kB).
FRD_MAX_BYTES = 8 * 1024 * 1024
#: Rows of one FRD file.
FRD_MAX_ROWS = 100_000
#: Problems reported per file before the rest are summarized.
_MAX_PROBLEMS = 20


class FrdBandError(SpecError):
    """A frequency outside a measured member's band was asked for (nothing is extrapolated)."""


@dataclass(frozen=True)
class MeasuredResponse:
    """One measured member: the response at ``omega`` (rad/s), its magnitude in dB and unwrapped phase in deg.

    Parameters
    ----------
    name : str
        How reports name the member (the file name as written in the spec).
    omega : np.ndarray
        Measured frequencies in rad/s, positive and strictly increasing, ``(n,)``.
    mag_db : np.ndarray
        Magnitude ``20 log10 |P|`` in dB at ``omega``, ``(n,)``.
    phase_deg : np.ndarray
        Phase in degrees, unwrapped along ``omega``, ``(n,)``.
    coherence : np.ndarray or None
        Coherence in ``[0, 1]`` at ``omega`` (None when not measured).
    unstable_poles : int or None
        The stated number of the member's open-loop poles with ``Re s > 0``
        (an assumption: the data cannot show it); None = not stated, its
        closed-loop stability is then assumed, not checked.

    Example
    -------
    A first-order lag ``1/(s + 1)`` sampled at three frequencies, read back at ``omega = 1``:

    >>> w = np.array([0.1, 1.0, 10.0])
    >>> m = MeasuredResponse.from_response("lag", w, 1 / (1j * w + 1))
    >>> h = m.response(1.0)[0]
    >>> round(float(20 * np.log10(abs(h))), 2), round(float(np.degrees(np.angle(h))), 2)
    (-3.01, -45.0)
    """

    name: str
    omega: np.ndarray
    mag_db: np.ndarray
    phase_deg: np.ndarray
    coherence: np.ndarray | None = None
    unstable_poles: int | None = None

    @classmethod
    def from_arrays(cls, name: str, omega, mag_db, phase_deg, coherence=None,
                    unstable_poles: int | None = None) -> MeasuredResponse:
        """Validated arrays (omega rad/s increasing, dB, deg, optional coherence); the phase is unwrapped.

        Raises
        ------
        SpecError
            Naming ``name``: non-finite values, omega not positive and
            strictly increasing, fewer than 2 samples, coherence outside [0, 1].
        """
        w = np.asarray(omega, dtype=float).ravel()
        m = np.asarray(mag_db, dtype=float).ravel()
        p = np.asarray(phase_deg, dtype=float).ravel()
        c = None if coherence is None else np.asarray(coherence, dtype=float).ravel()
        problems = []
        if not (w.size == m.size == p.size) or (c is not None and c.size != w.size):
            problems.append(f"{name}: omega, mag_db, phase_deg (and coherence) must have the same length")
        elif w.size < 2:
            problems.append(f"{name}: at least 2 measured frequencies are needed, got {w.size}")
        else:
            for label, a in (("omega_rad_s", w), ("mag_db", m), ("phase_deg", p)) + \
                    ((("coherence", c),) if c is not None else ()):
                if not np.all(np.isfinite(a)):
                    k = int(np.flatnonzero(~np.isfinite(a))[0])
                    problems.append(f"{name}: {label}[{k}] = {a[k]!r} is not a finite number")
            if not problems:
                if w[0] <= 0:
                    problems.append(f"{name}: omega_rad_s must be positive, got {w[0]!r}")
                d = np.flatnonzero(np.diff(w) <= 0)
                if d.size:
                    k = int(d[0]) + 1
                    problems.append(f"{name}: omega_rad_s must be strictly increasing: omega[{k}] = {w[k]!r} "
                                    f"after {w[k - 1]!r}")
                if c is not None and (np.any(c < 0) or np.any(c > 1)):
                    k = int(np.flatnonzero((c < 0) | (c > 1))[0])
                    problems.append(f"{name}: coherence[{k}] = {c[k]!r} is outside [0, 1]")
        if unstable_poles is not None and (isinstance(unstable_poles, bool) or not isinstance(unstable_poles, int)
                                           or unstable_poles < 0):
            problems.append(f"{name}: unstable_poles must be a non-negative integer, got {unstable_poles!r}")
        if problems:
            raise SpecError(problems)
        p = np.degrees(np.unwrap(np.radians(p)))
        return cls(name, readonly(w), readonly(m), readonly(p), None if c is None else readonly(c), unstable_poles)

    @classmethod
    def from_response(cls, name: str, omega, response, coherence=None,
                      unstable_poles: int | None = None) -> MeasuredResponse:
        """From complex responses ``P(j omega)`` (``omega`` in rad/s)."""
        h = np.asarray(response, dtype=complex).ravel()
        if np.any(h == 0) or not np.all(np.isfinite(h)):
            raise SpecError(f"{name}: the response must be finite and non-zero at every measured frequency")
        return cls.from_arrays(name, omega, 20 * np.log10(np.abs(h)), np.degrees(np.unwrap(np.angle(h))),
                               coherence, unstable_poles)

    @classmethod
    def from_control(cls, frd: Any, name: str = "frd", unstable_poles: int | None = None) -> MeasuredResponse:
        """From a SISO ``control.FrequencyResponseData`` (its ``omega`` in rad/s)."""
        import control

        if not isinstance(frd, control.FrequencyResponseData):
            raise SpecError(f"{name}: expected a control.FrequencyResponseData, got {type(frd).__name__}")
        if frd.ninputs != 1 or frd.noutputs != 1:
            raise SpecError(f"{name}: expected a SISO response, got {frd.noutputs} x {frd.ninputs}")
        w = np.asarray(frd.omega, dtype=float)
        resp = frd.frdata if hasattr(frd, "frdata") else frd.fresp
        h = np.asarray(resp, dtype=complex).reshape(-1)[:w.size]
        order = np.argsort(w)
        return cls.from_response(name, w[order], h[order], unstable_poles=unstable_poles)

    @classmethod
    def from_csv(cls, path, name: str | None = None, unstable_poles: int | None = None) -> MeasuredResponse:
        """Read an FRD CSV file (format in the module docstring); :class:`SpecError` with file, line, column."""
        return read_frd_csv(path, name, unstable_poles)

    @property
    def band(self) -> tuple[float, float]:
        """The measured band ``(omega_min, omega_max)`` in rad/s."""
        return float(self.omega[0]), float(self.omega[-1])

    @property
    def n_points(self) -> int:
        return int(self.omega.size)

    def values(self) -> np.ndarray:
        """The measured responses ``P(j omega)`` at :attr:`omega`, complex ``(n,)``."""
        return 10 ** (self.mag_db / 20) * np.exp(1j * np.radians(self.phase_deg))

    def outside(self, omega) -> np.ndarray:
        """Mask of the frequencies (rad/s) outside the measured band (a relative tolerance of 1e-12)."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        lo, hi = self.band
        return (w < lo * (1 - 1e-12)) | (w > hi * (1 + 1e-12)) | ~np.isfinite(w)

    def response(self, omega, what: str = "") -> np.ndarray:
        """``P(j omega)`` by the interpolation rule (linear in log omega of dB and unwrapped phase), ``(m,)``.

        Raises
        ------
        FrdBandError
            When a frequency lies outside the measured band (``what`` says who asked).
        """
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        bad = self.outside(w)
        if bad.any():
            lo, hi = self.band
            at = ", ".join(f"{x:g}" for x in w[bad][:5]) + (" ..." if bad.sum() > 5 else "")
            raise FrdBandError(f"{what + ': ' if what else ''}omega = {at} rad/s is outside the measured band "
                               f"{lo:g} to {hi:g} rad/s of the measured member {self.name} (measured "
                               "responses are never extrapolated)")
        x = np.log(np.clip(w, self.omega[0], self.omega[-1]))
        lx = np.log(self.omega)
        mag = np.interp(x, lx, self.mag_db)
        ph = np.interp(x, lx, self.phase_deg)
        return 10 ** (mag / 20) * np.exp(1j * np.radians(ph))

    def coherence_at(self, omega) -> np.ndarray | None:
        """The smaller coherence of the two samples bracketing each ``omega`` (None without coherence)."""
        if self.coherence is None:
            return None
        w = np.clip(np.atleast_1d(np.asarray(omega, dtype=float)), self.omega[0], self.omega[-1])
        k = np.clip(np.searchsorted(self.omega, w, side="left"), 0, self.omega.size - 1)
        exact = np.isclose(self.omega[k], w, rtol=1e-12, atol=0)
        below = np.clip(k - 1, 0, None)
        return np.where(exact, self.coherence[k], np.minimum(self.coherence[k], self.coherence[below]))

    def low_coherence(self, omega) -> list[tuple[float, float]]:
        """``(omega, coherence)`` of each frequency where the coherence is below :data:`COHERENCE_WARN`."""
        c = self.coherence_at(omega)
        if c is None:
            return []
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        return [(float(a), float(b)) for a, b in zip(w, c) if b < COHERENCE_WARN]


def _float(text: str) -> float | None:
    if "_" in text:
        return None                      # Python's float() reads 2_0 as 20; a CSV number has no underscore
    try:
        v = float(text)
    except ValueError:
        return None
    return v


#: |mag_db| and |phase_deg| above these are refused (10^50 of gain; a phase whose float rounding is a degree).
MAG_DB_LIMIT = 1000.0
PHASE_DEG_LIMIT = 1.0e12


def read_frd_csv(path, name: str | None = None, unstable_poles: int | None = None) -> MeasuredResponse:
    """Read and validate one FRD CSV file (header ``omega_rad_s,mag_db,phase_deg[,coherence]``).

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    name : str, optional
        How reports name the member (default: the path as given).
    unstable_poles : int, optional
        The stated open-loop right-half-plane pole count of the member.

    Returns
    -------
    MeasuredResponse

    Raises
    ------
    SpecError
        Every problem at once, as ``FILE:LINE: column COL: message`` (a
        wrong header, a field that is not a finite number, NaN, omega not
        positive or not strictly increasing, a coherence outside [0, 1]).
    """
    from .yamlsafe import read_text_capped

    label = name if name is not None else os.fspath(path)
    text = read_text_capped(path, "FRD file", FRD_MAX_BYTES)
    problems: list[str] = []
    rows: list[list[float]] = []
    header = None
    last_omega, last_line = -math.inf, 0
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(",")]
        if header is None:
            header = tuple(fields)
            if header not in (FRD_COLUMNS, FRD_COLUMNS + ("coherence",)):
                problems.append(f"{label}:{lineno}: the header must be exactly {','.join(FRD_COLUMNS)} "
                                f"(optionally ,coherence), got {line[:120]!r}")
                break
            continue
        if len(rows) >= FRD_MAX_ROWS:
            problems.append(f"{label}:{lineno}: more than {FRD_MAX_ROWS} rows (the limit)")
            break
        if len(fields) != len(header):
            problems.append(f"{label}:{lineno}: expected {len(header)} fields ({','.join(header)}), got "
                            f"{len(fields)}")
            continue
        vals = []
        for col, (cname, f) in enumerate(zip(header, fields), start=1):
            v = _float(f)
            if v is None or not math.isfinite(v):
                what = "NaN" if v is not None and v != v else "not a finite number" if v is not None else \
                    "not a number"
                problems.append(f"{label}:{lineno}: column {col} ({cname}): {f[:40]!r} is {what}")
                vals.append(math.nan)
                continue
            if cname == "omega_rad_s" and v <= 0:
                problems.append(f"{label}:{lineno}: column {col} (omega_rad_s): {f!r} is not positive")
            if cname == "mag_db" and abs(v) > MAG_DB_LIMIT:
                problems.append(f"{label}:{lineno}: column {col} (mag_db): {f[:40]!r} is beyond +-{MAG_DB_LIMIT:g} dB "
                                "(no measured response is that large or small)")
            if cname == "phase_deg" and abs(v) > PHASE_DEG_LIMIT:
                problems.append(f"{label}:{lineno}: column {col} (phase_deg): {f[:40]!r} is beyond "
                                f"+-{PHASE_DEG_LIMIT:g} deg (its rounding would move the phase by degrees)")
            if cname == "coherence" and not 0 <= v <= 1:
                problems.append(f"{label}:{lineno}: column {col} (coherence): {f!r} is outside [0, 1]")
            vals.append(v)
        w = vals[0]
        if math.isfinite(w):
            if w <= last_omega:
                problems.append(f"{label}:{lineno}: column 1 (omega_rad_s): {w:g} rad/s is not above "
                                f"{last_omega:g} on line {last_line}: omega must be strictly increasing")
            last_omega, last_line = w, lineno
        rows.append(vals)
        if len(problems) >= _MAX_PROBLEMS:
            problems.append(f"{label}: more problems not listed")
            break
    if header is None:
        problems.append(f"{label}:1: empty file: expected the header {','.join(FRD_COLUMNS)}")
    elif not problems and len(rows) < 2:
        problems.append(f"{label}: at least 2 data rows are needed, got {len(rows)}")
    if problems:
        raise SpecError(problems)
    a = np.array(rows, dtype=float)
    assert header is not None
    coh = a[:, 3] if len(header) == 4 else None
    return MeasuredResponse.from_arrays(label, a[:, 0], a[:, 1], a[:, 2], coh, unstable_poles)


def write_frd_csv(path, omega, response, coherence=None) -> None:
    """Write complex responses at ``omega`` (rad/s) as an FRD CSV file (17 significant digits, atomic)."""
    from .io import write_text

    h = np.asarray(response, dtype=complex).ravel()
    w = np.asarray(omega, dtype=float).ravel()
    mag = 20 * np.log10(np.abs(h))
    ph = np.degrees(np.unwrap(np.angle(h)))
    head = ",".join(FRD_COLUMNS) + (",coherence" if coherence is not None else "")
    lines = [head]
    for k in range(w.size):
        row = f"{w[k]:.17g},{mag[k]:.17g},{ph[k]:.17g}"
        if coherence is not None:
            row += f",{float(np.asarray(coherence).ravel()[k]):.17g}"
        lines.append(row)
    write_text(path, "\n".join(lines) + "\n")


#: The plant's integrator count at the bottom of a measured band is read from the magnitude slope there; a
#: slope farther than this (dB/decade) from a multiple of -20 leaves it undecided.
SLOPE_TOL_DB_DEC = 6.0
#: Between neighbouring samples the phase of ``1 + L`` may move at most this much (deg) for the polyline
#: through the samples to stand for the measured curve in the encirclement count.
MAX_STEP_DEG = 60.0


@dataclass(frozen=True)
class DataNyquist:
    """The Nyquist count of one measured member's loop on its data (:func:`nyquist_on_data`).

    ``status``: ``stable``, ``unstable`` or ``not decided`` (an assumption
    fails on the data); ``detail`` the evidence (``Z = P + N_cw``);
    ``assumptions`` what the count rests on, in words.
    """

    status: str
    detail: str
    assumptions: tuple[str, ...]
    z: int | None = None


def _winding(z: np.ndarray) -> float:
    """Counter-clockwise turns of the closed polyline ``z`` (first point = last) around 0."""
    return float(np.sum(np.angle(z[1:] / z[:-1])) / (2 * np.pi))


def nyquist_on_data(data: MeasuredResponse, C: np.ndarray, controller_rhp: int, controller_integrators: int,
                    ) -> DataNyquist:
    """Closed-loop stability of ``L = C P`` from the measured ``P``: ``Z = P_ol + N_cw`` on the data.

    Parameters
    ----------
    data : MeasuredResponse
        The member; ``data.unstable_poles`` is the stated right-half-plane
        pole count of the plant (required).
    C : np.ndarray
        The controller's response at ``data.omega``, complex ``(n,)``.
    controller_rhp, controller_integrators : int
        The controller's poles with ``Re s > 0`` and at ``s = 0`` (exact, from its model).

    Returns
    -------
    DataNyquist

    Notes
    -----
    The closed contour (``omega`` from ``-inf`` to ``inf``, indented right of
    ``s = 0``) is built from the data and three stated assumptions: (1) *above
    the band* ``|L(j omega)| < 1`` (checked at the top sample), so ``1 + L``
    stays in the right half-plane there and the curve closes to the origin;
    (2) *below the band* the loop is on its low-frequency asymptote
    ``L(j omega) = L(j omega_lo) (omega_lo / omega)^k``, ``k`` = the
    controller's integrators plus the plant's, the latter read from the
    measured magnitude slope at the bottom of the band (``-20 k`` dB/decade,
    within :data:`SLOPE_TOL_DB_DEC`); the indentation then maps to an arc at
    infinity of about ``k pi`` clockwise; with ``k = 0`` the curve closes
    through the real axis at ``|L(j omega_lo)|``; (3) *between samples* the
    curve is the straight segment (the phase of ``1 + L`` moves at most
    :data:`MAX_STEP_DEG` between samples, checked).  The winding of the
    closed polyline about ``-1`` is then exact: ``N_cw`` = its clockwise turns.
    """
    if data.unstable_poles is None:
        raise ValueError("nyquist_on_data: the member's unstable-pole count is not stated")
    w = data.omega
    L = np.asarray(C, dtype=complex) * data.values()
    lo, hi = data.band
    assumptions = [f"the plant has {data.unstable_poles} open-loop poles with Re s > 0 (stated in the spec)",
                   f"above {hi:g} rad/s (the top of the band) |L| < 1 (measured there: |L| = {abs(L[-1]):.3g})"]
    if not np.all(np.isfinite(L)):
        return DataNyquist("not decided", "the loop is infinite at a measured frequency", tuple(assumptions))
    if abs(L[-1]) >= 1:
        return DataNyquist("not decided", f"|L| = {abs(L[-1]):.3g} >= 1 at the top of the band ({hi:g} rad/s): "
                                          "the loop has not rolled off; measure higher", tuple(assumptions))
    # the plant's integrators from the magnitude slope over the lowest 0.3 decade (at least two samples)
    j = max(1, int(np.searchsorted(w, lo * 10 ** 0.3)))
    j = min(j, w.size - 1)
    slope = float((data.mag_db[j] - data.mag_db[0]) / np.log10(w[j] / w[0]))
    kp = int(round(-slope / 20))
    k = kp + controller_integrators
    assumptions.append(f"below {lo:g} rad/s the loop follows its asymptote L(j w_lo) (w_lo/w)^{k} (the plant's "
                       f"{kp} integrators from the slope {slope:.1f} dB/decade at the band's bottom, the "
                       f"controller's {controller_integrators})")
    assumptions.append("between neighbouring samples the loop moves along a straight segment")
    if abs(slope + 20 * kp) > SLOPE_TOL_DB_DEC:
        return DataNyquist("not decided", f"the magnitude slope {slope:.1f} dB/decade at the bottom of the band is "
                                          "not near a multiple of -20: the low-frequency asymptote is unknown; "
                                          "measure lower", tuple(assumptions))
    one = 1 + L
    steps = np.degrees(np.abs(np.angle(one[1:] / one[:-1])))
    if steps.size and steps.max() > MAX_STEP_DEG:
        at = float(w[int(np.argmax(steps)) + 1])
        return DataNyquist("not decided", f"the phase of 1 + L moves {steps.max():.0f} deg between samples near "
                                          f"{at:.4g} rad/s: the data are too sparse there", tuple(assumptions))
    if np.min(np.abs(one) / (1 + np.abs(L))) < 1e-9:
        return DataNyquist("not decided", "1 + L ~ 0 at a measured frequency (marginal)", tuple(assumptions))
    Llo = L[0]
    alpha = float(np.angle(Llo))
    if k > 0:
        R = 1e6 * max(1.0, float(np.abs(L).max()))
        # the arc from the direction of conj(L_lo) clockwise by delta ~ k pi to the direction of L_lo
        m = np.round((k * np.pi + 2 * alpha) / (2 * np.pi))
        delta = -2 * alpha + 2 * np.pi * m
        t = np.linspace(0.0, 1.0, 64 * k + 2)
        arc = R * np.exp(1j * (-alpha - delta * t))
        pos = np.r_[L, 0.0]
    elif k == 0:
        beta = 0.0 if np.cos(alpha) >= 0 else np.pi
        a = float(np.angle(np.exp(1j * (alpha - beta))))
        t = np.linspace(0.0, 1.0, 66)
        arc = abs(Llo) * np.exp(1j * (beta - a + 2 * a * t))
        if beta == np.pi and abs(abs(Llo) - 1) < 1e-9:
            return DataNyquist("not decided", "the low-frequency closure passes through -1", tuple(assumptions))
        pos = np.r_[L, 0.0]
    else:
        if abs(Llo) >= 1:
            return DataNyquist("not decided", f"a loop with {-k} zeros at s = 0 but |L| = {abs(Llo):.3g} >= 1 at "
                                              "the bottom of the band", tuple(assumptions))
        arc = np.zeros(1, dtype=complex)
        pos = np.r_[L, 0.0]
    neg = np.conj(pos[::-1])                       # 0 -> conj(L_hi) -> ... -> conj(L_lo)
    curve = np.r_[arc, pos, neg, arc[:1]]
    turns = _winding(1 + curve)
    n_ccw = int(round(turns))
    if abs(turns - n_ccw) > 1e-6:
        return DataNyquist("not decided", f"the closed curve winds {turns:.3f} times (not an integer)",
                           tuple(assumptions))
    n_cw = -n_ccw
    p_ol = data.unstable_poles + controller_rhp
    z = p_ol + n_cw
    detail = (f"Z = P + N_cw = {p_ol} + {n_cw} = {z} (P: {data.unstable_poles} stated for the plant, "
              f"{controller_rhp} of the controller)")
    if z < 0:
        return DataNyquist("not decided", detail + ": negative, so a stated count or an assumption is wrong",
                           tuple(assumptions), z)
    return DataNyquist("stable" if z == 0 else "unstable", detail, tuple(assumptions), z)
