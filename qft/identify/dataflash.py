"""ArduPilot DataFlash ``.bin`` logs of a SYSID flight (read with pymavlink, the ``identify`` extra).

The messages, from ArduPilot's source (the file and commit each definition was read at):

- ``SIDS`` (system-ID settings, written once when SYSID mode starts), format ``QBfffffff``,
  ``TimeUS,Ax,Mag,FSt,FSp,TFin,TC,TR,TFout``: the excited axis ``SID_AXIS``, the chirp
  magnitude, start and stop frequencies (Hz), fade-in, constant-frequency, record and
  fade-out times (s).  ``ArduCopter/Log.cpp`` @ 05e0137b265f5d9cad0142f7e86d1db75b52b648.
- ``SIDD`` (system-ID data, every logged loop of SYSID mode), format ``Qfffffffff``,
  ``TimeUS,Time,Targ,F,Gx,Gy,Gz,Ax,Ay,Az``: the waveform time (s), the waveform sample ``Targ``
  (the injected signal: deg, deg/s or the 0..1 mixer unit by ``SID_AXIS``), its instantaneous
  frequency (Hz), the IMU delta angle over its delta time in deg/s (``Gx..Gz``: the body rates)
  and delta velocity over delta time in m/s^2 (``Ax..Az``).  ``ArduCopter/Log.cpp`` @ 05e0137b
  and ``libraries/AC_AttitudeControl/LogStructure.h`` @ 0262e56c299fa331afd2cf5bee5b6413a7713901;
  the values written in ``ModeSystemId::log_data`` (``ArduCopter/mode_systemid.cpp`` @
  00f3ec237e2db3f269db47af51b47d85eddb4419: ``degrees(delta_angle / delta_angle_dt)``).
- ``RATE`` (the rate controller), format ``Qfffffffffffff``,
  ``TimeUS,RDes,R,ROut,PDes,P,POut,YDes,Y,YOut,ADes,A,AOut,AOutSlew``: desired and measured
  rates (deg/s) and the normalized outputs ``ROut``/``POut`` = ``_motors.get_roll()+get_roll_ff()``
  (``AC_AttitudeControl_Logging.cpp`` @ 0262e56c); the rate controller sets
  ``_motors.set_pitch(pid + _actuator_sysid.y)`` (``AC_AttitudeControl_Multi.cpp`` @
  0074fbc97028f22b9a4b0e00453fda210c27456b), so for ``SID_AXIS`` 10/11 (mixer roll/pitch) the
  injection is inside ``ROut``/``POut``: that is the actuator command ``u``.  Logged by
  ``Log_Write_Attitude`` from ``log_data``, at the same loops as SIDD.
- ``ATT`` (``TimeUS,DesRoll,Roll,DesPitch,Pitch,...``, deg), read when the angle is measured.

Mapping: ``r`` = SIDD.Targ, ``y`` = SIDD.Gy (pitch) / Gx (roll) in rad/s, ``u`` = RATE.POut /
ROut interpolated onto SIDD's times.  Any injection point gives the plant ``u -> y`` as
``S_ry / S_ru`` (an injection at the angle or rate target, ``SID_AXIS`` 1/2/7/8, enters ``u``
through the controller); the actuator unit is the mixer's normalized command (multiply by the
full-scale torque, ``--actuator-scale``).  SIDD.Gy is the mean rate over the IMU's last delta
interval (about a loop period): it lags the instantaneous rate by half of it, which the
estimate keeps (not corrected).

Without RATE messages (``LOG_BITMASK`` without ATTITUDE_FAST/MED) the log holds only ``r``
and ``y``: the closed-loop response ``G_yr`` (for a mixer injection ``P / (1 + C P)``, the
input-disturbance sensitivity), never the plant; the reader refuses it and says so.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import SpecError
from .estimate import ChirpRecord

__all__ = ["read_dataflash", "LogData", "SID_AXES", "require_pymavlink"]

#: ``SID_AXIS`` values (ArduCopter/mode_systemid.cpp): name and the attitude axis it excites.
SID_AXES = {1: ("input roll angle", "roll"), 2: ("input pitch angle", "pitch"), 3: ("input yaw angle", "yaw"),
            4: ("recovery roll angle", "roll"), 5: ("recovery pitch angle", "pitch"),
            6: ("recovery yaw angle", "yaw"), 7: ("rate roll", "roll"), 8: ("rate pitch", "pitch"),
            9: ("rate yaw", "yaw"), 10: ("mixer roll", "roll"), 11: ("mixer pitch", "pitch"),
            12: ("mixer yaw", "yaw"), 13: ("mixer thrust", "thrust")}
_DEG = np.pi / 180.0


@dataclass(frozen=True)
class LogData:
    """One axis of a flight log's chirp experiment: the record, the source names, the log's band."""

    record: ChirpRecord
    signals: dict
    band_rad_s: tuple[float, float] | None
    band_source: str


def require_pymavlink():
    """Import pymavlink's DFReader, or explain how to install it (exit 2)."""
    try:
        from pymavlink import DFReader
    except ImportError:
        raise SpecError("reading DataFlash logs needs pymavlink: pip install 'qft-toolkit[identify]'") from None
    return DFReader


def _messages(path, types):
    DFReader = require_pymavlink()
    name = os.fspath(path)
    if not os.path.isfile(name):
        raise SpecError(f"{name}: not a regular file")
    try:
        log = DFReader.DFReader_binary(name, zero_time_base=False)
    except Exception as exc:   # noqa: BLE001 - pymavlink raises bare exceptions on a damaged file
        raise SpecError(f"{name}: not a readable DataFlash log ({type(exc).__name__}: {exc})") from None
    out: dict[str, list] = {t: [] for t in types}
    try:
        while True:
            try:
                m = log.recv_match(type=list(types))
            except Exception as exc:   # noqa: BLE001
                raise SpecError(f"{name}: damaged DataFlash log ({type(exc).__name__}: {exc})") from None
            if m is None:
                break
            out[m.get_type()].append(m)
    finally:
        log.close()
    return out


def read_dataflash(path, axis: str = "pitch") -> LogData:
    """Read the chirp experiment of ``axis`` from an ArduPilot DataFlash log (see the module docstring).

    Parameters
    ----------
    path : str or path-like
        The ``.bin`` log.
    axis : {'pitch', 'roll'}
        The axis; SIDS.Ax must excite it when the log has SIDS.

    Returns
    -------
    LogData
        The record (``actuator_unit='normalized'``), SIDS's band (``2 pi FSt .. 2 pi FSp``) when
        present.

    Raises
    ------
    SpecError
        pymavlink missing, no SIDD, SIDS exciting another axis, no RATE (the indirect estimate
        is impossible without the actuator command: the message says what is possible).
    """
    name = os.fspath(path)
    msgs = _messages(name, ("SIDS", "SIDD", "RATE", "ATT"))
    notes: list[str] = []
    sids = msgs["SIDS"]
    t0 = -np.inf
    band = None
    band_source = ""
    if sids:
        s = sids[-1]
        ax_name, ax_of = SID_AXES.get(int(s.Ax), (f"unknown ({s.Ax})", "?"))
        if ax_of != axis:
            raise SpecError(f"{name}: SIDS.Ax = {int(s.Ax)} ({ax_name}) excites {ax_of}, not --axis {axis}")
        t0 = s.TimeUS * 1e-6
        band = (2 * np.pi * float(s.FSt), 2 * np.pi * float(s.FSp))
        band_source = f"SIDS: FSt {float(s.FSt):g} Hz .. FSp {float(s.FSp):g} Hz"
        notes.append(f"SID_AXIS {int(s.Ax)} ({ax_name}), magnitude {float(s.Mag):g}")
        if len(sids) > 1:
            notes.append(f"{len(sids)} SYSID runs in the log: the last one is used")
    else:
        notes.append("no SIDS message: the excited axis is taken to be --axis and the band comes from Targ")
    sidd = [m for m in msgs["SIDD"] if m.TimeUS * 1e-6 >= t0]
    if not sidd:
        raise SpecError(f"{name}: no SIDD message (a SYSID flight mode log has them: SID_AXIS set, mode SYSTEMID)")
    t = np.array([m.TimeUS for m in sidd], dtype=float) * 1e-6
    r = np.array([m.Targ for m in sidd], dtype=float)
    g_field = "Gy" if axis == "pitch" else "Gx"
    y_rate = np.array([getattr(m, g_field) for m in sidd], dtype=float) * _DEG
    rate = [m for m in msgs["RATE"] if t[0] - 0.1 <= m.TimeUS * 1e-6 <= t[-1] + 0.1]
    out_field = "POut" if axis == "pitch" else "ROut"
    if len(rate) < 2:
        raise SpecError(
            f"{name}: SIDD but no RATE messages during the chirp: the log has the injection (SIDD.Targ) and the "
            f"gyro (SIDD.{g_field}) but not the actuator command (RATE.{out_field}). From these only the "
            "closed-loop response from the injection to the rate, G_yr, can be estimated (for a mixer injection "
            "P/(1 + C P), the input sensitivity: it depends on the controller flown), never the plant; the indirect "
            f"estimate P = G_yr / G_ur needs RATE.{out_field}. Log it (LOG_BITMASK with ATTITUDE_FAST, ATTITUDE_MED) "
            "and fly the chirp again")
    tr = np.array([m.TimeUS for m in rate], dtype=float) * 1e-6
    order = np.argsort(tr, kind="stable")
    tr = tr[order]
    u_all = np.array([getattr(m, out_field) for m in rate], dtype=float)[order]
    inside = (t >= tr[0]) & (t <= tr[-1])
    if np.count_nonzero(inside) < t.size:
        notes.append(f"{t.size - np.count_nonzero(inside)} SIDD samples outside RATE's time span dropped")
    t, r, y_rate = t[inside], r[inside], y_rate[inside]
    if t.size < 2:
        raise SpecError(f"{name}: SIDD and RATE do not overlap in time")
    u = np.interp(t, tr, u_all)
    if not (tr.size == t.size and np.allclose(tr, t, rtol=0, atol=1e-6)):
        notes.append(f"RATE.{out_field} linearly interpolated onto SIDD's times")
    angle = None
    att = [m for m in msgs["ATT"] if t[0] - 0.1 <= m.TimeUS * 1e-6 <= t[-1] + 0.1]
    if len(att) >= 2:
        ta = np.array([m.TimeUS for m in att], dtype=float) * 1e-6
        oa = np.argsort(ta, kind="stable")
        angle = np.interp(t, ta[oa], np.array([m.Pitch if axis == "pitch" else m.Roll for m in att],
                                              dtype=float)[oa] * _DEG)
    record = ChirpRecord.uniform(t, r, u, y_rate, angle, actuator_unit="normalized", source=f"{name} (DataFlash)",
                                 notes=tuple(notes))
    signals = {"r": "SIDD.Targ", "u": f"RATE.{out_field}", "rate": f"SIDD.{g_field}",
               "angle": f"ATT.{'Pitch' if axis == 'pitch' else 'Roll'}"}
    return LogData(record, signals, band, band_source)
