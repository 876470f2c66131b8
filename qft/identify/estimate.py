"""Indirect closed-loop frequency-response estimation from a chirp experiment.

The vehicle flies closed-loop while a chirp ``r`` is injected into the loop (at the
actuator command, as ArduPilot's SYSID mode does with ``SID_AXIS`` 10/11, or at the rate
set point).  The plant is the path from the actuator command ``u`` (the controller output
with the injection included) to the body rate or angle ``y``.  Feedback makes ``u``
correlated with every disturbance and sensor noise in the loop, so the *direct* estimate
``S_uy / S_uu`` is biased (towards ``-1/C`` where the noise dominates).  The *indirect*
estimate uses only cross spectra with ``r``, which is uncorrelated with the noise:

    P = G_yr / G_ur = (S_ry / S_rr) / (S_ru / S_rr) = S_ry / S_ru

(``scipy.signal.csd(x, y)`` is ``E[conj(X) Y]``, so ``S_ry = csd(r, y)``).  Its coherence is
reported for both legs, ``gamma^2_ry`` and ``gamma^2_ru``; a point is trusted when the
smaller one reaches the threshold.

Welch settings (the rule, :func:`welch_settings`): a Hann window, linear detrend per segment
(a slow loop drifts); the record is extended by half a segment of its end values at both
ends, so that every sample is at the centre of some window (a chirp's lowest frequencies are
at its start, where an unextended record's first window has no weight: 10 deg of phase error
at the low edge, measured), and the overlap (>= 50 %) is spread so that the segments reach
the end (:func:`tiling_overlap`: scipy drops the samples after the last whole segment); the
segment holds at least :data:`PERIODS_AT_LOW_EDGE` periods of the band's low edge (so that
the lowest kept frequency is at least that many bins above DC, clear of the Hann main
lobe of +-2 bins), rounded up to a power of two, but at most half the record (at least
three overlapping segments, so the coherence means something).  When the record is too
short for the low edge, the low edge is raised to ``PERIODS_AT_LOW_EDGE`` bins and the
result says so.

Units: omega in rad/s, responses complex.  qft's pitch plant is torque -> angle,
``P(s) = (1/Iyy) / (s^2 (km s + 1))``; a measured rate gives the angle response as
``rate / (j omega)`` (``output='angle'``), and a measured angle gives the rate response as
``j omega angle`` (``output='rate'``).

Hold correction: the logged actuator command is a sample held for one loop period ``T``
(a zero-order hold), so the sampled-data response from the logged ``u[k]`` to the sampled
``y[k]`` is ``P(j omega) H(j omega)`` plus aliases, with
``H = (1 - exp(-j omega T)) / (j omega T)`` (a delay of ``T/2`` and a sinc).  The plants qft
designs for are continuous (the realization and export add their own hold), so by default
the estimate is divided by ``H`` with ``T`` the record's sample period
(``hold_s=0`` keeps the sampled-data response).  The aliases are negligible for a plant
rolling off as ``1/s^3`` far below the Nyquist frequency: the exact zero-order-hold
discretization of the pitch plant at 400 Hz differs from ``P H`` by 7e-7 (relative) at
60 rad/s.

Frequency smoothing: the spectra of the Welch bins within +-:data:`SMOOTHING` of each output
frequency (:data:`POINTS_PER_DECADE` per decade, at least one bin each) are summed before the
ratio and the coherences, so that the dense bins at high frequency add averages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SpecError

__all__ = ["ChirpRecord", "FrequencyResponseEstimate", "WelchSettings", "estimate_frf", "welch_settings",
           "chirp_band", "zoh_response", "FRD_HEADER", "PERIODS_AT_LOW_EDGE", "MEASURED", "OUTPUTS"]

#: Header of an identified plant's CSV: the measured-plant (FRD) member format of a spec.
FRD_HEADER = ("omega_rad_s", "mag_db", "phase_deg", "coherence")
#: Periods of the band's low edge in one Welch segment (the segment-length rule).
PERIODS_AT_LOW_EDGE = 5
#: Least number of Welch segments (50 % overlap): the segment is at most half the record.
MIN_SEGMENTS = 3
#: What may be measured, and what the estimate may be of.
MEASURED = ("rate", "angle")
OUTPUTS = ("angle", "rate")
#: Sample times may deviate this much (relative) from the median step before the record is
#: resampled onto a uniform grid (linear interpolation, applied to every signal alike).
UNIFORM_TOLERANCE = 0.01
#: Fewest samples of a record (a 2 s chirp at 50 Hz).
MIN_SAMPLES = 100
#: Frequency smoothing: the cross spectra of the Welch bins within +-5 % of each output frequency
#: are summed before the ratio (more averages where the bins are dense, i.e. at high frequency;
#: the bias for a plant rolling off as 1/s^3 is ~6 var(d omega / omega) = 0.5 %, 0.04 dB).
SMOOTHING = 0.05
#: Output points per decade when smoothing: 24 puts the +-5 % windows side by side.
POINTS_PER_DECADE = 24.0


def _frozen(a, dtype=float) -> np.ndarray:
    a = np.array(a, dtype=dtype)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class ChirpRecord:
    """The time series of one axis of a chirp experiment, uniformly sampled.

    Attributes
    ----------
    time_s : ndarray, shape (n,)
        Sample times (s), increasing, uniform.
    injection : ndarray, shape (n,)
        The injected signal ``r`` (its unit does not matter: it cancels in ``S_ry / S_ru``).
    actuator : ndarray, shape (n,)
        The actuator command ``u`` with the injection included (``actuator_unit``).
    rate_rad_s, angle_rad : ndarray or None
        Body rate (rad/s) and angle (rad) of the axis; at least one is given.
    actuator_unit : str
        ``'N m'`` (a torque: the plant is then qft's torque -> angle plant) or the firmware's
        normalized command (``'normalized'``: scale it by the full-scale torque).
    source : str
        Where the record came from (file and reader), for the summary.
    notes : tuple of str
        What the reader did (resampling, interpolation of a second message onto the first).
    """

    time_s: np.ndarray
    injection: np.ndarray
    actuator: np.ndarray
    rate_rad_s: np.ndarray | None = None
    angle_rad: np.ndarray | None = None
    actuator_unit: str = "N m"
    source: str = ""
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        for name in ("time_s", "injection", "actuator", "rate_rad_s", "angle_rad"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _frozen(v))
        n = self.time_s.size
        for name in ("injection", "actuator", "rate_rad_s", "angle_rad"):
            v = getattr(self, name)
            if v is not None and v.shape != (n,):
                raise SpecError(f"{self.source or 'record'}: {name} has {v.size} samples, time_s has {n}")
        if self.rate_rad_s is None and self.angle_rad is None:
            raise SpecError(f"{self.source or 'record'}: neither a rate nor an angle signal")
        for name in ("time_s", "injection", "actuator", "rate_rad_s", "angle_rad"):
            v = getattr(self, name)
            if v is not None and not np.all(np.isfinite(v)):
                k = int(np.argmax(~np.isfinite(v)))
                raise SpecError(f"{self.source or 'record'}: {name}[{k}] is {v[k]!r} (every sample must be finite)")

    @property
    def fs_hz(self) -> float:
        """Sample rate (Hz) from the median step."""
        return 1.0 / float(np.median(np.diff(self.time_s)))

    @classmethod
    def uniform(cls, time_s, injection, actuator, rate_rad_s=None, angle_rad=None, *, actuator_unit="N m",
                source="", notes=()) -> ChirpRecord:
        """A record from possibly jittered samples: resampled onto a uniform grid when needed.

        The times must increase strictly; when a step deviates more than
        :data:`UNIFORM_TOLERANCE` from the median step, every signal is linearly interpolated
        onto the uniform grid of the median step (the same interpolation for all, so it cancels
        in ``S_ry / S_ru`` to first order) and a note says so.
        """
        t = np.asarray(time_s, dtype=float)
        where = source or "record"
        if t.size < MIN_SAMPLES:
            raise SpecError(f"{where}: {t.size} samples; at least {MIN_SAMPLES} are needed")
        dt = np.diff(t)
        if not np.all(np.isfinite(t)) or np.any(dt <= 0):
            k = int(np.argmax(~(dt > 0))) if np.any(dt <= 0) else int(np.argmax(~np.isfinite(t)))
            raise SpecError(f"{where}: sample times must increase strictly (sample {k + 1}: {t[k + 1]!r} after "
                            f"{t[k]!r})")
        step = float(np.median(dt))
        signals = {"injection": injection, "actuator": actuator, "rate_rad_s": rate_rad_s, "angle_rad": angle_rad}
        out = {k: (None if v is None else np.asarray(v, dtype=float)) for k, v in signals.items()}
        notes = tuple(notes)
        if np.max(np.abs(dt / step - 1.0)) > UNIFORM_TOLERANCE:
            grid = t[0] + step * np.arange(int(math.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
            out = {k: (None if v is None else np.interp(grid, t, v)) for k, v in out.items()}
            notes += (f"sample steps vary by up to {100 * np.max(np.abs(dt / step - 1.0)):.3g} %: resampled onto a "
                      f"uniform {1 / step:.6g} Hz grid (linear interpolation of every signal)",)
            t = grid
        r, u = out["injection"], out["actuator"]
        assert r is not None and u is not None, "injection and actuator are given"
        return cls(t, r, u, out["rate_rad_s"], out["angle_rad"], actuator_unit, source, notes)


@dataclass(frozen=True)
class WelchSettings:
    """Welch estimator settings (what was used, for the record).

    Attributes
    ----------
    fs_hz : float
        Sample rate (Hz).
    nperseg, noverlap : int
        Segment length and overlap (samples).
    window : str
        Window name (``'hann'``).
    n_segments : int
        Number of segments averaged.
    resolution_rad_s : float
        Bin spacing (rad/s).
    rule : str
        The segment-length rule in words.
    smoothing : float
        Relative half-width of the frequency smoothing (0: none).
    points_per_decade : float
        Output points per decade when smoothing.
    """

    fs_hz: float
    nperseg: int
    noverlap: int
    window: str
    n_segments: int
    resolution_rad_s: float
    rule: str
    smoothing: float = 0.0
    points_per_decade: float = 0.0


@dataclass(frozen=True)
class FrequencyResponseEstimate:
    """An identified frequency response (read-only arrays, one entry per kept Welch bin).

    Attributes
    ----------
    omega_rad_s : ndarray, shape (m,)
        Frequencies (rad/s), increasing, inside ``band_rad_s``.
    response : ndarray of complex, shape (m,)
        The plant's response from the actuator command to ``output`` (hold-corrected unless
        ``hold_s == 0``).
    coherence : ndarray, shape (m,)
        ``min(coherence_ry, coherence_ru)``: what a point is judged by.
    coherence_ry, coherence_ru : ndarray, shape (m,)
        Magnitude-squared coherence of the injection with the measured output and with the
        actuator command.
    direct : ndarray of complex, shape (m,)
        The direct estimate ``S_uy / S_uu`` (same output and hold conversion), biased in closed
        loop: kept for diagnosis only.
    band_rad_s : (float, float)
        The band the estimate is restricted to (rad/s).
    band_source : str
        Where the band came from (``'--band'``, the injection's instantaneous frequency, a log's
        chirp settings).
    measured : str
        The signal used: ``'rate'`` or ``'angle'``.
    output : str
        What the response is to: ``'angle'`` or ``'rate'``.
    signals : dict
        The names of ``r``, ``u``, ``y`` in the source.
    actuator_unit : str
        Unit of the actuator command (the response is per unit of it).
    hold_s : float
        Hold period divided out (s); 0 for none.
    settings : WelchSettings
    notes : tuple of str
        Notes of the reader and the estimator.
    """

    omega_rad_s: np.ndarray
    response: np.ndarray
    coherence: np.ndarray
    coherence_ry: np.ndarray
    coherence_ru: np.ndarray
    direct: np.ndarray
    band_rad_s: tuple[float, float]
    band_source: str
    measured: str
    output: str
    signals: dict = field(default_factory=dict)
    actuator_unit: str = "N m"
    hold_s: float = 0.0
    settings: WelchSettings | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        for name in ("omega_rad_s", "coherence", "coherence_ry", "coherence_ru"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        for name in ("response", "direct"):
            object.__setattr__(self, name, _frozen(getattr(self, name), complex))

    def mask(self, min_coherence: float) -> np.ndarray:
        """Boolean mask of the points whose coherence (both legs) is at least ``min_coherence``."""
        return self.coherence >= min_coherence

    def frd_rows(self, min_coherence: float = 0.0) -> list[tuple[float, float, float, float]]:
        """Rows of the FRD member CSV (:data:`FRD_HEADER`): the points with coherence >= ``min_coherence``.

        The phase is unwrapped over the kept points (a continuous curve, starting within
        (-360, 0] deg for a plant with a double integrator, i.e. its principal value).
        """
        keep = self.mask(min_coherence)
        w, g, c = self.omega_rad_s[keep], self.response[keep], self.coherence[keep]
        if w.size == 0:
            return []
        phase = np.unwrap(np.angle(g))
        phase -= 2 * np.pi * math.ceil(phase[0] / (2 * np.pi))      # the first point in (-360, 0] deg
        mag_db = 20 * np.log10(np.abs(g))
        return [(float(a), float(b), float(np.degrees(p)), float(q)) for a, b, p, q in zip(w, mag_db, phase, c)]

    def summary(self, min_coherence: float) -> list[str]:
        """Lines for the user: source signals, band, points kept, Welch settings, notes."""
        s = self.settings
        n_ok = int(np.count_nonzero(self.mask(min_coherence)))
        sig = self.signals
        lines = [f"plant: u = {sig.get('u', 'u')} -> {self.output}, per {self.actuator_unit} (indirect "
                 f"S_ry / S_ru; y = {sig.get('y', 'y')}, the {self.measured}; r = {sig.get('r', 'r')})",
                 f"band {self.band_rad_s[0]:.4g} .. {self.band_rad_s[1]:.4g} rad/s ({self.band_source}); "
                 f"{n_ok} of {self.omega_rad_s.size} points with coherence >= {min_coherence:g}"]
        if n_ok:
            ok = self.omega_rad_s[self.mask(min_coherence)]
            lines.append(f"coherent points span {ok[0]:.4g} .. {ok[-1]:.4g} rad/s")
        if s is not None:
            lines.append(f"Welch: {s.window} window, {s.nperseg} samples per segment ({s.nperseg / s.fs_hz:.4g} s) at "
                         f"{s.fs_hz:.6g} Hz, {s.noverlap} overlap, {s.n_segments} segments, resolution "
                         f"{s.resolution_rad_s:.4g} rad/s")
            lines.append(f"rule: {s.rule}")
        hold = (f"divided by the zero-order hold of {self.hold_s:.6g} s" if self.hold_s
                else "none (the sampled-data response)")
        lines.append(f"hold correction: {hold}")
        lines += [f"note: {n}" for n in self.notes]
        return lines


def _frequency_groups(wb, lo, hi, smoothing, points_per_decade) -> list[tuple[int, int]]:
    """Index ranges ``[a, b)`` of the Welch bins (frequencies ``wb``, rad/s) averaged into each output point.

    Without smoothing, every bin in ``[lo, hi]`` is one point.  With it, the centres are
    log-spaced (``points_per_decade``) over ``[lo, hi]``; a centre takes the bins within
    ``+-smoothing`` of it (at least its nearest bin) that the previous centre did not take.
    """
    inside = np.nonzero((wb >= lo) & (wb <= hi))[0]
    if inside.size == 0:
        return []
    if not smoothing:
        return [(int(k), int(k) + 1) for k in inside]
    n = max(int(math.floor(math.log10(hi / lo) * points_per_decade)) + 1, 1)
    centres = lo * (hi / lo) ** (np.arange(n) / max(n - 1, 1))
    out: list[tuple[int, int]] = []
    first, last = int(inside[0]), int(inside[-1])
    for c in centres:
        a = max(int(np.searchsorted(wb, c * (1 - smoothing), "left")), first)
        b = min(int(np.searchsorted(wb, c * (1 + smoothing), "right")), last + 1)
        if b <= a:
            k = int(np.clip(np.argmin(np.abs(wb - c)), first, last))
            a, b = k, k + 1
        if out and a < out[-1][1]:              # overlapping the last window: take the bins after it
            a = out[-1][1]
        if b > a:
            out.append((a, b))
    return out


def zoh_response(omega, hold_s: float) -> np.ndarray:
    """Frequency response of a zero-order hold of ``hold_s`` seconds, ``(1 - e^{-j w T}) / (j w T)``.

    Example
    -------
    >>> h = zoh_response([np.pi / 0.01], 0.01)   # at half the sample rate: |H| = 2/pi, -90 deg
    >>> round(float(abs(h[0])), 4), round(float(np.degrees(np.angle(h[0]))), 1)
    (0.6366, -90.0)
    """
    x = np.asarray(omega, dtype=float) * hold_s
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.where(x == 0, 1.0 + 0j, (1 - np.exp(-1j * x)) / (1j * np.where(x == 0, 1.0, x)))
    return h


def chirp_band(time_s, injection) -> tuple[float, float]:
    """The band (rad/s) a chirp covers, from the spacing of the injection's zero crossings.

    Each half period between successive zero crossings gives its mean frequency ``pi / dt``;
    the band runs from the lowest to the highest of those, over the half periods whose peak
    reaches a tenth of the injection's peak (a fade-in's or fade-out's small wiggles are left
    out).  A half period's mean frequency lies inside the sweep, so the band is never wider
    than the sweep.

    Example
    -------
    >>> t = np.arange(0, 20, 0.002)
    >>> w0, w1, T = 2.0, 40.0, 20.0
    >>> r = np.sin(w0 * T / np.log(w1 / w0) * (np.exp(t / T * np.log(w1 / w0)) - 1))
    >>> lo, hi = chirp_band(t, r)
    >>> bool(2.0 < lo < 3.0 and 39 < hi < 40.0)   # the sweep passes 2 rad/s in its first half period
    True
    """
    t = np.asarray(time_s, dtype=float)
    r = np.asarray(injection, dtype=float)
    peak = np.max(np.abs(r)) if r.size else 0.0
    if not peak > 0:
        raise SpecError("injection: the injected signal is zero everywhere (no chirp in the record)")
    s = np.sign(r)
    k = np.nonzero(s[:-1] * s[1:] < 0)[0]
    if k.size < 4:
        raise SpecError("injection: fewer than four zero crossings: not a chirp (give --band LO HI)")
    # linear interpolation of each crossing instant
    tc = t[k] - r[k] * (t[k + 1] - t[k]) / (r[k + 1] - r[k])
    w = np.pi / np.diff(tc)
    big = np.array([np.max(np.abs(r[a:b + 2])) >= 0.1 * peak for a, b in zip(k[:-1], k[1:])])
    if not np.any(big):
        raise SpecError("injection: no half period reaches a tenth of the peak: not a chirp (give --band LO HI)")
    return float(np.min(w[big])), float(np.max(w[big]))


def welch_settings(n: int, fs_hz: float, omega_lo: float) -> tuple[int, int, float]:
    """The segment-length rule: ``(nperseg, noverlap, lowest usable omega)``.

    ``nperseg`` is the power of two at or above ``PERIODS_AT_LOW_EDGE`` periods of
    ``omega_lo``, but at most ``n / 2`` (rounded down to a power of two) so that at least
    :data:`MIN_SEGMENTS` half-overlapping segments are averaged; the overlap is
    :func:`tiling_overlap`.  The lowest
    usable frequency is ``PERIODS_AT_LOW_EDGE`` bins.

    Example
    -------
    >>> nper, nover, lo = welch_settings(28000, 400.0, 2.0)  # 5 periods of 2 rad/s = 15.7 s -> 8192 (20.5 s)
    >>> nper, nover, round(lo, 4)
    (8192, 4231, 1.534)
    """
    want = PERIODS_AT_LOW_EDGE * 2 * np.pi / omega_lo * fs_hz
    nper = 2 ** int(math.ceil(math.log2(max(want, 16))))
    cap = 2 ** int(math.floor(math.log2(max(n // 2, 16))))
    nper = min(nper, cap)
    return nper, tiling_overlap(n, nper), PERIODS_AT_LOW_EDGE * 2 * np.pi * fs_hz / nper


def tiling_overlap(n: int, nperseg: int) -> int:
    """The overlap (>= 50 %) whose segments reach the end of an ``n``-sample record.

    scipy drops the samples after the last whole segment; a chirp's top frequencies are at the
    end of the record, so the segments are spread to cover it (at most ``n_segments - 2``
    samples, a few milliseconds, are left over).

    Example
    -------
    >>> tiling_overlap(12000, 4096)     # 5 segments 1976 samples apart: the last ends at sample 12000
    2120
    """
    if n <= nperseg:
        return 0
    n_seg = max(MIN_SEGMENTS, int(math.ceil(2 * (n - nperseg) / nperseg)) + 1)
    step = (n - nperseg) // (n_seg - 1)
    return nperseg - step


def estimate_frf(record: ChirpRecord, *, output: str = "angle", measured: str | None = None,
                 band_rad_s: tuple[float, float] | None = None, band_source: str | None = None,
                 nperseg: int | None = None, hold_s: float | None = None, smoothing: float = SMOOTHING,
                 points_per_decade: float = POINTS_PER_DECADE,
                 signals: dict | None = None) -> FrequencyResponseEstimate:
    """Estimate the plant ``u -> y`` indirectly, ``P = S_ry / S_ru``, over the chirp's band.

    Parameters
    ----------
    record : ChirpRecord
        The experiment (uniformly sampled).
    output : {'angle', 'rate'}
        What the response is to (qft's pitch plant is to the angle).
    measured : {'rate', 'angle'}, optional
        The signal used; default the rate when the record has one, else the angle.
    band_rad_s : (float, float), optional
        Frequency band (rad/s); default the injection's band (:func:`chirp_band`).
    band_source : str, optional
        How to name the band in the summary (default ``'--band'`` when given).
    nperseg : int, optional
        Welch segment length (samples); default :func:`welch_settings`.
    hold_s : float, optional
        Zero-order hold divided out (s); default the record's sample period; 0 for none.
    smoothing : float
        Relative half-width of the frequency smoothing (default :data:`SMOOTHING`); 0 keeps
        every Welch bin in the band as a point.
    points_per_decade : float
        Output points per decade when smoothing (default :data:`POINTS_PER_DECADE`).
    signals : dict, optional
        Names of ``r``, ``u`` and of the ``rate`` and ``angle`` signals in the source (for the
        summary; ``y`` is the measured one's).

    Returns
    -------
    FrequencyResponseEstimate

    Raises
    ------
    SpecError
        Unknown ``output``/``measured``, a signal missing, a band outside (0, Nyquist), or no
        Welch bin inside the band.

    Example
    -------
    >>> from scipy import signal
    >>> fs = 200.0; t = np.arange(0, 60, 1 / fs)
    >>> r = signal.chirp(t, 0.2, 60, 10, method="logarithmic") * signal.windows.tukey(t.size, 0.05)
    >>> y = signal.lfilter([0.1], [1, -0.9], r)                   # u = r, a first-order lag
    >>> est = estimate_frf(ChirpRecord(t, r, r, rate_rad_s=y), output="rate", hold_s=0, band_rad_s=(2, 50))
    >>> z = np.exp(1j * est.omega_rad_s / fs)
    >>> bool(np.max(np.abs(est.response / (0.1 * z / (z - 0.9)) - 1)) < 0.02)
    True
    """
    from scipy import signal as sps

    if output not in OUTPUTS:
        raise SpecError(f"--output: expected one of {', '.join(OUTPUTS)}, got {output!r}")
    if measured is None:
        measured = "rate" if record.rate_rad_s is not None else "angle"
    if measured not in MEASURED:
        raise SpecError(f"--measured: expected one of {', '.join(MEASURED)}, got {measured!r}")
    y = record.rate_rad_s if measured == "rate" else record.angle_rad
    if y is None:
        raise SpecError(f"{record.source or 'record'}: no {measured} signal "
                        f"({'rate_rad_s' if measured == 'rate' else 'angle_rad'}) to estimate from")
    fs = record.fs_hz
    steps = np.diff(record.time_s)
    if steps.size and np.max(np.abs(steps * fs - 1.0)) > UNIFORM_TOLERANCE:
        raise SpecError(f"{record.source or 'record'}: the samples are not uniform (steps vary by more than "
                        f"{100 * UNIFORM_TOLERANCE:g} %): build the record with ChirpRecord.uniform")
    nyq = np.pi * fs
    notes = list(record.notes)
    if band_rad_s is None:
        band = chirp_band(record.time_s, record.injection)
        source = band_source or "the injection's zero crossings"
    else:
        band = (float(band_rad_s[0]), float(band_rad_s[1]))
        source = band_source or "--band"
    lo, hi = band
    if not (0 < lo < hi):
        raise SpecError(f"--band: expected 0 < LO < HI (rad/s), got {lo!r} {hi!r}")
    if lo >= nyq:
        raise SpecError(f"--band: {lo:g} rad/s is at or above the Nyquist frequency of the record "
                        f"({nyq:.6g} rad/s at {fs:.6g} Hz)")
    if hi > nyq:
        notes.append(f"band cut at the Nyquist frequency {nyq:.6g} rad/s")
        hi = nyq
    n = record.time_s.size
    if nperseg is None:
        nper, nover, usable = welch_settings(n, fs, lo)
        rule = (f"Hann, overlap >= 50 % (segments tile the record); segment >= {PERIODS_AT_LOW_EDGE} periods of "
                f"the low edge {lo:.4g} rad/s (power of two), at most half the record")
    else:
        if not (16 <= nperseg <= n):
            raise SpecError(f"nperseg: expected 16 .. {n} samples, got {nperseg!r}")
        nper = int(nperseg)
        nover, usable = tiling_overlap(n, nper), PERIODS_AT_LOW_EDGE * 2 * np.pi * fs / nper
        rule = "Hann, overlap >= 50 % (segments tile the record); segment length given"
    if usable > lo:
        notes.append(f"the record ({n / fs:.4g} s) is too short for {PERIODS_AT_LOW_EDGE} periods of {lo:.4g} rad/s "
                     f"in a segment: the low edge is raised to {usable:.4g} rad/s")
        lo = usable
    if lo >= hi:
        raise SpecError(f"{record.source or 'record'}: the record ({n / fs:.4g} s) is too short for the band "
                        f"(its low edge would be {lo:.4g} rad/s, above the high edge {hi:.4g} rad/s)")
    hold = 1.0 / fs if hold_s is None else float(hold_s)
    if not (math.isfinite(hold) and hold >= 0):
        raise SpecError(f"hold_s: expected a finite number >= 0, got {hold_s!r}")
    if not (0 <= smoothing < 0.5):
        raise SpecError(f"smoothing: expected 0 <= smoothing < 0.5, got {smoothing!r}")
    # half a segment of each end value before and after the record: every sample is then at the
    # centre of some Hann window (a chirp's lowest frequencies are at its start, where the first
    # window of an unpadded record has no weight); the overlap tiles the padded record
    pad = nper // 2
    r, u, y = (np.pad(v, pad, mode="edge") for v in (record.injection, record.actuator, y))
    n_padded = r.size
    nover = tiling_overlap(n_padded, nper)
    kw = dict(fs=fs, window="hann", nperseg=nper, noverlap=nover, detrend="linear")   # drifts of a slow loop
    f, s_ry = sps.csd(r, y, **kw)
    _, s_ru = sps.csd(r, u, **kw)
    _, s_uy = sps.csd(u, y, **kw)
    _, s_rr = sps.welch(r, **kw)
    _, s_uu = sps.welch(u, **kw)
    _, s_yy = sps.welch(y, **kw)
    wb = 2 * np.pi * f
    # the output conversion and the hold correction act on y's spectra bin by bin (before any averaging)
    conv = np.ones(wb.size, dtype=complex)
    if measured == "rate" and output == "angle":
        conv[1:] = 1 / (1j * wb[1:])
    elif measured == "angle" and output == "rate":
        conv = 1j * wb
    if hold:
        conv = conv / zoh_response(wb, hold)
    s_ry, s_uy = s_ry * conv, s_uy * conv
    s_yy = s_yy * np.abs(conv) ** 2
    groups = _frequency_groups(wb, lo, hi, smoothing, points_per_decade)
    if not groups:
        raise SpecError(f"{record.source or 'record'}: no frequency bin in the band {lo:.4g} .. {hi:.4g} rad/s "
                        f"(resolution {2 * np.pi * fs / nper:.4g} rad/s)")
    w = np.array([wb[a:b].mean() for a, b in groups])

    def total(x):
        return np.array([x[a:b].sum() for a, b in groups])
    Sry, Sru, Suy, Srr, Suu, Syy = (total(x) for x in (s_ry, s_ru, s_uy, s_rr, s_uu, s_yy))
    with np.errstate(divide="ignore", invalid="ignore"):
        g = Sry / Sru
        gd = Suy / Suu
        # <= 1 by Cauchy-Schwarz; clipped against rounding (the FRD reader refuses values above 1)
        c_ry = np.clip(np.nan_to_num(np.abs(Sry) ** 2 / (Srr * Syy)), 0.0, 1.0)
        c_ru = np.clip(np.nan_to_num(np.abs(Sru) ** 2 / (Srr * Suu)), 0.0, 1.0)
    n_seg = 1 + (n_padded - nper) // max(nper - nover, 1)
    if smoothing:
        rule += (f"; spectra summed over +-{100 * smoothing:g} % in frequency around {points_per_decade:g} points "
                 "per decade (at least one bin each)")
    settings = WelchSettings(fs, nper, nover, "hann", n_seg, 2 * np.pi * fs / nper, rule, smoothing,
                             points_per_decade)
    names = {"r": "injection", "u": "actuator", "y": "rate_rad_s" if measured == "rate" else "angle_rad"}
    sig = dict(signals or {})
    if measured in sig:
        names["y"] = sig[measured]
    names.update({k: v for k, v in sig.items() if k not in MEASURED})
    return FrequencyResponseEstimate(w, g, np.minimum(c_ry, c_ru), c_ry, c_ru, gd, (float(lo), float(hi)), source,
                                     measured, output, names, record.actuator_unit, hold, settings, tuple(notes))
