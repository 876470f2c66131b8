"""What ``qft identify`` computes: read a log, estimate the plant, the FRD member's rows (no files).

The readers are chosen by ``fmt`` (default by the file's extension: ``.csv``, ``.bin``/``.log``
DataFlash, ``.ulg`` ulog); pymavlink and pyulog are imported only by their readers.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace

import numpy as np

from ..errors import SpecError
from .estimate import FRD_HEADER, ChirpRecord, FrequencyResponseEstimate, estimate_frf

__all__ = ["identify", "IdentifyResult", "FORMATS", "AXES", "read_log", "format_from_extension"]

FORMATS = ("csv", "dataflash", "ulog")
AXES = ("pitch", "roll")
_EXTENSIONS = {".csv": "csv", ".bin": "dataflash", ".log": "dataflash", ".ulg": "ulog"}


@dataclass(frozen=True)
class IdentifyResult:
    """An identification: the record read, the estimate, the rows of the FRD member CSV, the summary.

    Attributes
    ----------
    record : ChirpRecord
    estimate : FrequencyResponseEstimate
    min_coherence : float
        The threshold of the rows.
    rows : tuple of tuple
        ``(omega_rad_s, mag_db, phase_deg, coherence)`` of the points at or above the threshold.
    lines : tuple of str
        The summary to print.
    """

    record: ChirpRecord
    estimate: FrequencyResponseEstimate
    min_coherence: float
    rows: tuple
    lines: tuple[str, ...]

    @property
    def header(self) -> tuple[str, ...]:
        """:data:`~qft.identify.estimate.FRD_HEADER`."""
        return FRD_HEADER


def format_from_extension(path) -> str:
    """``'csv'``, ``'dataflash'`` or ``'ulog'`` from the extension of ``path`` (``--format`` otherwise)."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in _EXTENSIONS:
        raise SpecError(f"--format: cannot tell the format of {os.fspath(path)!r} from its extension "
                        f"(.csv, .bin, .log, .ulg); give --format {'|'.join(FORMATS)}")
    return _EXTENSIONS[ext]


def read_log(path, fmt: str | None = None, axis: str = "pitch") -> tuple[ChirpRecord, dict, tuple | None, str]:
    """Read one axis of a chirp experiment: ``(record, signal names, band from the log or None, band source)``."""
    if axis not in AXES:
        raise SpecError(f"--axis: expected one of {', '.join(AXES)}, got {axis!r}")
    fmt = format_from_extension(path) if fmt is None else fmt
    if fmt not in FORMATS:
        raise SpecError(f"--format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    if fmt == "csv":
        from .csv import read_chirp_csv

        return read_chirp_csv(path), {}, None, ""
    if fmt == "dataflash":
        from .dataflash import read_dataflash

        log = read_dataflash(path, axis)
    else:
        from .ulog import read_ulog

        log = read_ulog(path, axis)
    return log.record, log.signals, log.band_rad_s, log.band_source


def identify(path, axis: str = "pitch", fmt: str | None = None, output: str = "angle", measured: str | None = None,
             band_rad_s: tuple[float, float] | None = None, min_coherence: float = 0.9,
             actuator_scale: float = 1.0, hold_s: float | None = None) -> IdentifyResult:
    """Everything ``qft identify`` computes.

    Parameters
    ----------
    path : str or path-like
        The log (CSV, DataFlash ``.bin`` or ulog ``.ulg``).
    axis : {'pitch', 'roll'}
        The axis (the CSV holds one axis; the logs hold all).
    fmt : {'csv', 'dataflash', 'ulog'}, optional
        Default by extension.
    output : {'angle', 'rate'}
        The plant's output (qft's pitch plant: torque -> angle).
    measured : {'rate', 'angle'}, optional
        The signal estimated from (default the rate when the log has one).
    band_rad_s : (float, float), optional
        Band (rad/s); default the log's chirp settings (SIDS) or the injection's zero crossings.
    min_coherence : float
        Points below it (either leg) are left out of the rows (0 keeps every point).
    actuator_scale : float
        N m per unit of the log's actuator command (a firmware's normalized output times its
        full-scale torque); the response is divided by it.
    hold_s : float, optional
        Zero-order hold divided out (s); default the record's sample period; 0 for none.

    Returns
    -------
    IdentifyResult
    """
    if not (math.isfinite(min_coherence) and 0 <= min_coherence <= 1):
        raise SpecError(f"--min-coherence: expected a number in [0, 1], got {min_coherence!r}")
    if not (math.isfinite(actuator_scale) and actuator_scale > 0):
        raise SpecError(f"--actuator-scale: expected a finite number > 0, got {actuator_scale!r}")
    record, names, log_band, log_band_source = read_log(path, fmt, axis)
    if actuator_scale != 1.0:
        unit = "N m" if record.actuator_unit != "N m" else "N m (scaled)"
        record = replace(record, actuator=record.actuator * actuator_scale, actuator_unit=unit,
                         notes=record.notes + (f"actuator command multiplied by --actuator-scale {actuator_scale:g}",))
    band, source = (band_rad_s, "--band") if band_rad_s is not None else (log_band, log_band_source or None)
    est = estimate_frf(record, output=output, measured=measured, band_rad_s=band, band_source=source, hold_s=hold_s,
                       signals=names)
    rows = est.frd_rows(min_coherence)
    if not rows:
        best = int(np.argmax(est.coherence))
        raise SpecError(f"--min-coherence: no point of the estimate reaches {min_coherence:g} (the best is "
                        f"{est.coherence[best]:.3g} at {est.omega_rad_s[best]:.4g} rad/s); lower it, or fly a longer "
                        "or stronger chirp")
    lines = [f"{os.fspath(path)}: {record.time_s.size} samples at {record.fs_hz:.6g} Hz "
             f"({record.time_s[-1] - record.time_s[0]:.4g} s), axis {axis}"]
    lines += est.summary(min_coherence)
    if record.actuator_unit != "N m":
        lines.append(f"warning: the actuator command is {record.actuator_unit}: the response is per unit of it; "
                     "give --actuator-scale (N m per unit) for qft's torque -> angle plant")
    return IdentifyResult(record, est, float(min_coherence), tuple(rows), tuple(lines))
