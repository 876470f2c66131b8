"""PX4 ulog files of an attitude-autotune (system-identification) flight (read with pyulog, the ``identify`` extra).

The topics, from PX4's message definitions (the file and commit each was read at):

- ``vehicle_angular_velocity`` (``msg/VehicleAngularVelocity.msg`` @
  25b242bd1de5212457ca9bff5f29c071477c9520): ``timestamp``, ``timestamp_sample`` (us),
  ``xyz[3]`` the bias-corrected body rates (rad/s, FRD): ``y``.
- ``vehicle_torque_setpoint`` (``msg/VehicleTorqueSetpoint.msg`` @
  2d527337b8a3b3ee5d477b52753785d07b0793df): ``xyz[3]`` the torque set point about X, Y, Z
  (normalized), the rate controller's output: ``u``.  Logs before PX4 v1.14 have
  ``actuator_controls_0`` instead, ``control[0..2]`` roll, pitch, yaw (normalized); it is read
  when the torque set point is absent.
- ``autotune_attitude_control_status`` (``msg/AutotuneAttitudeControlStatus.msg`` @
  28f915cb34ef83b49b129b6e52e619bf43beef84): ``rate_sp[3]`` (rad/s), the excitation the
  multicopter attitude controller adds to its rate set point while the autotune is in its
  roll/pitch/yaw states (``mc_att_control``: ``rates_sp += Vector3f(pid_autotune.rate_sp)``): ``r``.
  PX4 has no injection at the actuator; an injection at the rate set point gives the same
  plant ``u -> y`` through ``S_ry / S_ru``.
- ``vehicle_attitude`` (``q[4]``, Hamilton w, x, y, z, FRD to NED), read when the angle is measured.

The streams are logged at different rates; ``r`` and ``y`` (and the angle) are linearly
interpolated onto the torque set point's times (uniform within the tolerance of
:meth:`~qft.identify.estimate.ChirpRecord.uniform`, else resampled).
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import SpecError
from .dataflash import LogData
from .estimate import ChirpRecord

__all__ = ["read_ulog", "require_pyulog", "TOPICS"]

#: The topics read.
TOPICS = ("vehicle_angular_velocity", "vehicle_torque_setpoint", "actuator_controls_0",
          "autotune_attitude_control_status", "vehicle_attitude")


def require_pyulog():
    """Import pyulog's ULog, or explain how to install it (exit 2)."""
    try:
        from pyulog import ULog
    except ImportError:
        raise SpecError("reading ulog files needs pyulog: pip install 'qft-toolkit[identify]'") from None
    return ULog


def read_ulog(path, axis: str = "pitch") -> LogData:
    """Read the identification experiment of ``axis`` from a PX4 ulog (see the module docstring).

    Parameters
    ----------
    path : str or path-like
        The ``.ulg`` file.
    axis : {'pitch', 'roll'}
        The axis (index 1 or 0 of the topics' vectors).

    Returns
    -------
    LogData
        The record (``actuator_unit='normalized'``); no band from the log (the injection's zero
        crossings give it).

    Raises
    ------
    SpecError
        pyulog missing, an unreadable file, a topic missing (the message names it and what is
        then possible).
    """
    ULog = require_pyulog()
    name = os.fspath(path)
    if not os.path.isfile(name):
        raise SpecError(f"{name}: not a regular file")
    try:
        ulog = ULog(name, list(TOPICS), parse_header_only=False)
    except Exception as exc:   # noqa: BLE001 - pyulog raises bare exceptions on a damaged file
        raise SpecError(f"{name}: not a readable ulog ({type(exc).__name__}: {exc})") from None
    data = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    i = 1 if axis == "pitch" else 0
    notes = []
    if "vehicle_angular_velocity" not in data:
        raise SpecError(f"{name}: no vehicle_angular_velocity topic (the body rates)")
    if "vehicle_torque_setpoint" in data:
        u_topic, u_field = "vehicle_torque_setpoint", f"xyz[{i}]"
    elif "actuator_controls_0" in data:
        u_topic, u_field = "actuator_controls_0", f"control[{i}]"
        notes.append("actuator command from actuator_controls_0 (a log before PX4 v1.14)")
    else:
        raise SpecError(f"{name}: neither vehicle_torque_setpoint nor actuator_controls_0: without the actuator "
                        "command the plant cannot be estimated (only the closed-loop response to the injection)")
    if "autotune_attitude_control_status" not in data:
        raise SpecError(f"{name}: no autotune_attitude_control_status topic: the log holds no injected signal "
                        "(fly PX4's attitude autotune with a sine sweep, MC_AT_SYSID_TYPE, or write the CSV of "
                        "qft.identify.csv from your own injection)")
    u_d, r_d, y_d = data[u_topic], data["autotune_attitude_control_status"], data["vehicle_angular_velocity"]
    for topic, d, f in ((u_topic, u_d, u_field), ("autotune_attitude_control_status", r_d, f"rate_sp[{i}]"),
                        ("vehicle_angular_velocity", y_d, f"xyz[{i}]")):
        if f not in d:
            raise SpecError(f"{name}: topic {topic} has no field {f}")
    t = u_d["timestamp"] * 1e-6
    tr, ty = r_d["timestamp"] * 1e-6, y_d["timestamp"] * 1e-6
    lo, hi = max(t[0], tr[0], ty[0]), min(t[-1], tr[-1], ty[-1])
    keep = (t >= lo) & (t <= hi)
    t = t[keep]
    u = np.asarray(u_d[u_field], dtype=float)[keep]
    r = np.interp(t, tr, np.asarray(r_d[f"rate_sp[{i}]"], dtype=float))
    y = np.interp(t, ty, np.asarray(y_d[f"xyz[{i}]"], dtype=float))
    notes.append(f"autotune rate_sp[{i}] and vehicle_angular_velocity xyz[{i}] interpolated onto {u_topic}'s times")
    angle = None
    if "vehicle_attitude" in data and all(f"q[{k}]" in data["vehicle_attitude"] for k in range(4)):
        q = data["vehicle_attitude"]
        w, x, yq, z = (np.asarray(q[f"q[{k}]"], dtype=float) for k in range(4))
        ang = (np.arcsin(np.clip(2 * (w * yq - z * x), -1, 1)) if axis == "pitch"
               else np.arctan2(2 * (w * x + yq * z), 1 - 2 * (x * x + yq * yq)))
        angle = np.interp(t, q["timestamp"] * 1e-6, ang)
    record = ChirpRecord.uniform(t, r, u, y, angle, actuator_unit="normalized", source=f"{name} (ulog)",
                                 notes=tuple(notes))
    signals = {"r": f"autotune_attitude_control_status.rate_sp[{i}]", "u": f"{u_topic}.{u_field}",
               "rate": f"vehicle_angular_velocity.xyz[{i}]", "angle": f"vehicle_attitude.q ({axis})"}
    return LogData(record, signals, None, "")
