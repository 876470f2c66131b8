"""Flight-log readers: an ArduPilot DataFlash log and a PX4 ulog written here byte by byte, read back.

The DataFlash layout (ArduPilot ``libraries/AP_Logger``): every record is ``0xA3 0x95 <msg id>`` and
the packed little-endian fields; FMT records (id 128, ``BBnNZ``: type, length, name[4],
format[16], columns[64]) define the others.  The ulog layout (PX4 ``ulog`` file format): a
16-byte header (``ULog`` magic, version, start time), then messages ``uint16 size, uint8 type``:
``B`` flag bits, ``F`` formats, ``A`` subscriptions, ``D`` data.
"""

from __future__ import annotations

import struct
import sys

import numpy as np
import pytest
from identify_data import closed_loop, plant

from qft.errors import SpecError
from qft.identify.run import identify, read_log
from qft_cli.main import run

pytest.importorskip("pymavlink")
pyulog = pytest.importorskip("pyulog")

FULL_SCALE_NM = 1.56          # the thesis vehicle's torque of a normalized output of 1 (plus frame)
_STRUCT = {"Q": "Q", "B": "B", "f": "f", "n": "4s", "N": "16s", "Z": "64s"}


def _df_fmt(mid, name, fmt, cols):
    length = 3 + struct.calcsize("<" + "".join(_STRUCT[c] for c in fmt))
    return struct.pack("<BBBBB4s16s64s", 0xA3, 0x95, 128, mid, length, name.encode(), fmt.encode(), cols.encode())


def _df_rec(mid, fmt, *vals):
    return struct.pack("<BBB" + "".join(_STRUCT[c] for c in fmt), 0xA3, 0x95, mid, *vals)


SIDS = (200, "SIDS", "QBfffffff", "TimeUS,Ax,Mag,FSt,FSp,TFin,TC,TR,TFout")
SIDD = (201, "SIDD", "Qfffffffff", "TimeUS,Time,Targ,F,Gx,Gy,Gz,Ax,Ay,Az")
RATE = (202, "RATE", "Qfffffffffffff", "TimeUS,RDes,R,ROut,PDes,P,POut,YDes,Y,YOut,ADes,A,AOut,AOutSlew")
ATT = (203, "ATT", "QffffffB", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF")


@pytest.fixture(scope="module")
def experiment():
    """One 44 s chirp at 200 Hz (pymavlink parses ~10^5 records a second: kept small)."""
    return closed_loop(fs=200.0, rate_noise=1e-3, angle_noise=1e-4, disturbance=0.002, seed=7)


@pytest.fixture(scope="module")
def short():
    return tuple(v[:400] for v in closed_loop(fs=200.0, duration=2.0, w0=20.0, w1=60.0))


def _write_bin(path, experiment, rate=True, axis_code=11):
    t, r, u, y, ang = experiment
    out = bytearray(_df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"))
    for mid, name, fmt, cols in (SIDS, SIDD, RATE, ATT):
        out += _df_fmt(mid, name, fmt, cols)
    t0 = 100_000_000
    out += _df_rec(SIDS[0], SIDS[2], t0 - 1000, axis_code, 0.05 / FULL_SCALE_NM, 2 / (2 * np.pi), 60 / (2 * np.pi),
                   1.0, 0.0, 41.0, 1.0)
    for k in range(t.size):
        us = t0 + int(round(t[k] * 1e6))
        out += _df_rec(SIDD[0], SIDD[2], us, t[k], r[k] / FULL_SCALE_NM, 0.0, 0.0, np.degrees(y[k]), 0.0, 0.0, 0.0,
                       -9.81)
        if rate:                 # the rate controller's record, 100 us after the gyro sample
            out += _df_rec(RATE[0], RATE[2], us + 100, 0.0, 0.0, 0.0, 0.0, np.degrees(y[k]), u[k] / FULL_SCALE_NM,
                           0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0)
        out += _df_rec(ATT[0], ATT[2], us, 0.0, 0.0, 0.0, np.degrees(ang[k]), 0.0, 0.0, 0)
    path.write_bytes(bytes(out))
    return str(path)


def _check(rows, tol_db=1.0, tol_deg=5.0):
    vals = np.array(rows)
    g = 10 ** (vals[:, 1] / 20) * np.exp(1j * np.radians(vals[:, 2]))
    q = g / plant(vals[:, 0])
    assert np.max(np.abs(20 * np.log10(np.abs(q)))) < tol_db
    assert np.max(np.abs(np.degrees(np.angle(q)))) < tol_deg


def test_dataflash_round_trip(tmp_path, experiment):
    log = _write_bin(tmp_path / "sysid.bin", experiment)
    record, names, band, source = read_log(log, None, "pitch")
    assert names["r"] == "SIDD.Targ" and names["u"] == "RATE.POut" and names["rate"] == "SIDD.Gy"
    assert record.actuator_unit == "normalized" and record.angle_rad is not None
    assert band == pytest.approx((2.0, 60.0), rel=1e-6) and source.startswith("SIDS")
    # the first SIDD sample is before the first RATE record (100 us later): dropped
    np.testing.assert_allclose(record.rate_rad_s[:50], experiment[3][1:51], atol=1e-5)   # deg/s -> rad/s, float32
    res = identify(log, "pitch", actuator_scale=FULL_SCALE_NM)
    assert any("SID_AXIS 11 (mixer pitch)" in line for line in res.lines)
    _check(res.rows)
    # without the scale the response is per normalized unit, and the summary says so
    out = tmp_path / "plant.csv"
    assert run(["identify", log, "--axis", "pitch", "--out", str(out)]) == 0
    body = out.read_text()
    assert body.startswith("omega_rad_s,mag_db,phase_deg,coherence\n")
    first = [float(c) for c in body.splitlines()[1].split(",")]
    assert first[1] == pytest.approx(res.rows[0][1] + 20 * np.log10(FULL_SCALE_NM), abs=1e-6)


def test_dataflash_without_rate_refuses_the_indirect_estimate(tmp_path, short, capsys):
    log = _write_bin(tmp_path / "norate.bin", short, rate=False)
    with pytest.raises(SpecError, match=r"G_yr.*never the plant.*RATE\.POut"):
        read_log(log, "dataflash", "pitch")
    assert run(["identify", log, "--out", str(tmp_path / "p.csv")]) == 2
    assert "RATE.POut" in capsys.readouterr().err
    with pytest.raises(SpecError, match="excites pitch, not --axis roll"):
        read_log(_write_bin(tmp_path / "pitch.bin", short), "dataflash", "roll")


def test_missing_pymavlink_is_a_clear_message(tmp_path, monkeypatch, short):
    log = _write_bin(tmp_path / "x.bin", short)
    monkeypatch.setitem(sys.modules, "pymavlink", None)
    with pytest.raises(SpecError, match=r"needs pymavlink: pip install 'qft-toolkit\[identify\]'"):
        read_log(log, None, "pitch")
    monkeypatch.setitem(sys.modules, "pyulog", None)
    with pytest.raises(SpecError, match=r"needs pyulog: pip install 'qft-toolkit\[identify\]'"):
        read_log(str(tmp_path / "any.ulg"), None, "pitch")


# ---------------------------------------------------------------- ulog

def _ulog_msg(kind, payload):
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def _write_ulog(path, experiment, torque=True):
    t, r, u, y, ang = experiment
    topics = [("vehicle_angular_velocity", "xyz", y), ("autotune_attitude_control_status", "rate_sp", r)]
    if torque:
        topics.append(("vehicle_torque_setpoint", "xyz", u / FULL_SCALE_NM))
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))
    out += _ulog_msg("B", bytes(16) + bytes(24))
    for name, field, _ in topics:
        out += _ulog_msg("F", f"{name}:uint64_t timestamp;float[3] {field};".encode())
    for mid, (name, _, _) in enumerate(topics):
        out += _ulog_msg("A", struct.pack("<BH", 0, mid) + name.encode())
    t0 = 50_000_000
    for k in range(t.size):
        for mid, (_, _, sig) in enumerate(topics):
            us = t0 + int(round(t[k] * 1e6)) + 50 * mid
            out += _ulog_msg("D", struct.pack("<HQfff", mid, us, 0.0, float(sig[k]), 0.0))
    path.write_bytes(bytes(out))
    return str(path)


def test_ulog_round_trip(tmp_path, experiment):
    log = _write_ulog(tmp_path / "autotune.ulg", experiment)
    record, names, band, _ = read_log(log, None, "pitch")
    assert names["u"] == "vehicle_torque_setpoint.xyz[1]" and band is None
    assert names["r"] == "autotune_attitude_control_status.rate_sp[1]"
    res = identify(log, "pitch", actuator_scale=FULL_SCALE_NM, band_rad_s=(2.5, 55.0))
    _check(res.rows)
    with pytest.raises(SpecError, match="neither vehicle_torque_setpoint nor actuator_controls_0"):
        read_log(_write_ulog(tmp_path / "notorque.ulg", experiment, torque=False), "ulog", "pitch")
