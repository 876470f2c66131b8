"""Identification from flight data: the estimator against known LTI systems, the CSV reader, the CLI."""

from __future__ import annotations

import numpy as np
import pytest
from identify_data import I_KG_M2, closed_loop, plant
from scipy import signal

from qft.errors import SpecError
from qft.identify import ChirpRecord, chirp_band, estimate_frf, welch_settings, zoh_response
from qft.identify.csv import read_chirp_csv
from qft_cli.main import run


def _errors(est, truth, mask):
    q = est.response[mask] / truth[mask]
    return np.max(np.abs(20 * np.log10(np.abs(q)))), np.max(np.abs(np.degrees(np.angle(q))))


def test_first_order_lag_hand_case_and_hold():
    """u -> y a first-order lag 1/(s + 1) sampled with a hold: -3.01 dB / -45 deg at 1 rad/s, after dividing
    out the hold (the sampled-data response is the lag times the hold within 1e-4)."""
    fs = 50.0
    t = np.arange(0, 400, 1 / fs)
    r = signal.chirp(t, 0.02, 400, 3.0, method="logarithmic") * signal.windows.tukey(t.size, 0.05)
    a = np.exp(-1 / fs)                       # the exact zero-order-hold discretization of 1/(s + 1)
    y = signal.lfilter([0.0, 1 - a], [1.0, -a], r)
    rec = ChirpRecord(t, r, r, rate_rad_s=y)
    est = estimate_frf(rec, output="rate", band_rad_s=(0.3, 10.0), smoothing=0)
    k = int(np.argmin(np.abs(est.omega_rad_s - 1.0)))
    w = est.omega_rad_s[k]
    expected = 1 / (1j * w + 1)
    assert abs(w - 1.0) < 0.02
    assert abs(20 * np.log10(abs(est.response[k])) - 20 * np.log10(abs(expected))) < 0.02
    assert abs(np.degrees(np.angle(est.response[k] / expected))) < 0.2
    # at exactly 1 rad/s the lag is -3.0103 dB, -45 deg (the bin is within 2 % of it)
    assert abs(20 * np.log10(abs(1 / (1j + 1))) + 3.0103) < 1e-4
    raw = estimate_frf(rec, output="rate", band_rad_s=(0.3, 10.0), smoothing=0, hold_s=0)
    h = zoh_response(raw.omega_rad_s, 1 / fs)
    np.testing.assert_allclose(raw.response, est.response * h, rtol=1e-12)


def test_open_loop_with_output_noise_matches_the_plant():
    t, r, u, y, _ = closed_loop(closed=False, rate_noise=2e-3, seed=3)
    est = estimate_frf(ChirpRecord(t, r, u, rate_rad_s=y))
    ok = est.coherence >= 0.9
    assert ok.sum() > 0.8 * ok.size
    db, deg = _errors(est, plant(est.omega_rad_s), ok)
    assert db < 1.0 and deg < 5.0, (db, deg)
    # open loop, u = r: the direct estimate is the same estimate
    np.testing.assert_allclose(est.direct, est.response, rtol=1e-9)


def test_closed_loop_indirect_is_unbiased_where_direct_is_biased():
    """A torque disturbance at the plant input, fed back by the loop: u = S r - T d.  Five chirps in a row (23
    Welch segments); the direct S_uy / S_uu is pulled towards -1/C below 10 rad/s (with its own coherence
    gamma^2_uy up to 0.95, it looks trustworthy), the indirect S_ry / S_ru is not."""
    t, r, u, y, ang = closed_loop(repeats=5, rate_noise=1e-3, angle_noise=1e-4, disturbance=0.02, seed=1)
    est = estimate_frf(ChirpRecord(t, r, u, rate_rad_s=y, angle_rad=ang), band_rad_s=(2.5, 55))
    w = est.omega_rad_s
    low = (w > 3.3) & (w < 10)
    truth = plant(w)
    ind, dire = est.response / truth, est.direct / truth
    ind_db, dir_db = 20 * np.log10(np.abs(ind[low])), 20 * np.log10(np.abs(dire[low]))
    ind_deg, dir_deg = np.degrees(np.angle(ind[low])), np.degrees(np.angle(dire[low]))
    assert np.mean(dir_db) < -1.5 and np.min(dir_db) < -3.0, dir_db
    assert np.mean(dir_deg) < -5.0, dir_deg
    assert abs(np.mean(ind_db)) < 0.5 and abs(np.mean(ind_deg)) < 3.0, (ind_db, ind_deg)
    # the direct estimate's own coherence is high there (scipy.signal.coherence of u and y)
    f, cuy = signal.coherence(u, y, fs=400.0, nperseg=est.settings.nperseg)
    assert np.max(np.interp(w[low], 2 * np.pi * f, cuy)) > 0.9


def test_closed_loop_with_noise_meets_the_acceptance_figures():
    t, r, u, y, ang = closed_loop(repeats=5, rate_noise=1e-3, angle_noise=1e-4, disturbance=0.01, seed=1)
    for measured in ("rate", "angle"):
        est = estimate_frf(ChirpRecord(t, r, u, rate_rad_s=y, angle_rad=ang), measured=measured,
                           band_rad_s=(2.5, 55))
        ok = est.coherence >= 0.9
        assert ok.sum() >= 8
        db, deg = _errors(est, plant(est.omega_rad_s), ok)
        assert db < 1.0 and deg < 5.0, (measured, db, deg)


def test_rate_output_and_inertia_scaling():
    t, r, u, y, _ = closed_loop(rate_noise=1e-3, seed=2, inertia=1.2 * I_KG_M2)
    est = estimate_frf(ChirpRecord(t, r, u, rate_rad_s=y), output="rate")
    ok = est.coherence >= 0.9
    truth = plant(est.omega_rad_s, 1.2 * I_KG_M2) * 1j * est.omega_rad_s
    assert _errors(est, truth, ok)[0] < 0.5


def test_band_rule_and_frd_rows():
    t, r, u, y, _ = closed_loop(seed=4)
    lo, hi = chirp_band(t, r)
    assert 2.0 <= lo < 3.0 and 50.0 < hi <= 60.0
    nper, nover, usable = welch_settings(t.size, 400.0, lo)
    assert nper & (nper - 1) == 0 and nover >= nper // 2 and nper <= t.size // 2
    est = estimate_frf(ChirpRecord(t, r, u, rate_rad_s=y))
    rows = est.frd_rows(0.9)
    assert rows and all(len(row) == 4 for row in rows)
    w = [row[0] for row in rows]
    assert w == sorted(w)
    assert -360.0 < rows[0][2] <= 0.0              # the principal phase of a double integrator with a lag
    assert all(0.9 <= row[3] <= 1.0 for row in rows)
    with pytest.raises(SpecError, match="--band"):
        estimate_frf(ChirpRecord(t, r, u, rate_rad_s=y), band_rad_s=(2000, 3000))   # Nyquist: 1257 rad/s
    with pytest.raises(SpecError, match="--output"):
        estimate_frf(ChirpRecord(t, r, u, rate_rad_s=y), output="torque")


# ---------------------------------------------------------------- CSV reader

def _write(tmp_path, text, name="run.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _good_csv(tmp_path, n=600):
    t, r, u, y, ang = closed_loop(duration=n / 400.0 + 0.0, w0=20.0, w1=60.0)
    lines = ["# synthetic", "time_s,injection,actuator,rate_rad_s,angle_rad"]
    lines += [",".join(repr(float(v)) for v in row) for row in zip(t, r, u, y, ang)]
    return _write(tmp_path, "\n".join(lines) + "\n")


def test_csv_reader_reads_and_names_problems(tmp_path):
    rec = read_chirp_csv(_good_csv(tmp_path))
    assert rec.time_s.size == 600 and rec.angle_rad is not None and rec.actuator_unit == "N m"
    bad = _write(tmp_path, "time_s,injection,actuator,rate_rad_s\n0,0,0,0\n0.01,x,0,0\n0.02,0,0\n", "bad.csv")
    with pytest.raises(SpecError) as exc:
        read_chirp_csv(bad)
    probs = exc.value.problems
    assert any("bad.csv:3: column 'injection' (2): expected a finite number, got 'x'" in p for p in probs)
    assert any("bad.csv:4: 3 cells, the header has 4" in p for p in probs)
    with pytest.raises(SpecError, match="unknown column.*'torque'"):
        read_chirp_csv(_write(tmp_path, "time_s,injection,torque,rate_rad_s\n", "h.csv"))
    with pytest.raises(SpecError, match="rate_rad_s or an angle_rad"):
        read_chirp_csv(_write(tmp_path, "time_s,injection,actuator\n", "h2.csv"))
    rows = "\n".join(f"{k / 100},0,0,0" for k in range(200)) + "\n0.5,0,0,0\n"
    with pytest.raises(SpecError, match=r"t.csv:202: column 'time_s' \(1\): times must increase"):
        read_chirp_csv(_write(tmp_path, "time_s,injection,actuator,rate_rad_s\n" + rows, "t.csv"))
    with pytest.raises(SpecError, match="nan"):
        read_chirp_csv(_write(tmp_path, "time_s,injection,actuator,rate_rad_s\n0,nan,0,0\n", "n.csv"))


def test_csv_jittered_times_are_resampled(tmp_path):
    rng = np.random.default_rng(0)
    t = np.arange(1000) / 400 + rng.uniform(-2e-4, 2e-4, 1000)
    rows = "\n".join(f"{a},{np.sin(60 * a)},{np.sin(60 * a)},{np.cos(60 * a)}" for a in t)
    rec = read_chirp_csv(_write(tmp_path, "time_s,injection,actuator,rate_rad_s\n" + rows + "\n", "j.csv"))
    assert any("resampled" in n for n in rec.notes)
    assert np.allclose(np.diff(rec.time_s), np.median(np.diff(t)))


# ---------------------------------------------------------------- CLI

def test_cli_identify_writes_the_frd_member_and_figure(tmp_path, capsys):
    t, r, u, y, ang = closed_loop(rate_noise=1e-3, seed=5)
    lines = ["time_s,injection,actuator,rate_rad_s,angle_rad"]
    lines += [",".join(repr(float(v)) for v in row) for row in zip(t, r, u, y, ang)]
    log = _write(tmp_path, "\n".join(lines) + "\n", "exp.csv")
    out = tmp_path / "id" / "plant.csv"
    assert run(["identify", log, "--axis", "pitch", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "points with coherence >= 0.9" in text and "band" in text
    body = out.read_text().splitlines()
    assert body[0] == "omega_rad_s,mag_db,phase_deg,coherence"
    vals = np.array([[float(c) for c in line.split(",")] for line in body[1:]])
    g = 10 ** (vals[:, 1] / 20) * np.exp(1j * np.radians(vals[:, 2]))
    q = g / plant(vals[:, 0])
    assert np.max(np.abs(20 * np.log10(np.abs(q)))) < 1.0 and np.max(np.abs(np.degrees(np.angle(q)))) < 5.0
    assert (tmp_path / "id" / "plant.png").stat().st_size > 10_000
    # the measured-plant form reads it back as one member
    from qft.frd import MeasuredResponse

    member = MeasuredResponse.from_csv(str(out))
    np.testing.assert_allclose(member.omega, vals[:, 0])
    assert run(["identify", log, "--out", str(tmp_path / "r.csv"), "--output", "rate", "--band", "5", "40",
                "--min-coherence", "0.5"]) == 0


def test_cli_identify_bad_input_exits_2_naming_it(tmp_path, capsys):
    bad = _write(tmp_path, "time_s,injection,actuator,rate_rad_s\n0,0,zz,0\n", "bad.csv")
    out = tmp_path / "o.csv"
    assert run(["identify", bad, "--out", str(out)]) == 2
    assert "column 'actuator' (3)" in capsys.readouterr().err
    assert not out.exists()
    good = _good_csv(tmp_path)
    for args, what in ((["--min-coherence", "1.5"], "--min-coherence"), (["--band", "5", "1"], "--band"),
                       (["--format", "xml"], "--format"), (["--actuator-scale", "-1"], "--actuator-scale"),
                       (["--hold", "nan"], "--hold")):
        assert run(["identify", good, "--out", str(out)] + args) == 2, args
        assert what in capsys.readouterr().err
    assert run(["identify", str(tmp_path / "x.unknown"), "--out", str(out)]) == 2
    assert "--format" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("name", ["qft.identify.estimate", "qft.identify.csv", "qft.identify.plotting",
                                  "qft.flight.scenarios"])
def test_docstring_examples(name):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0, name


def test_csv_with_a_byte_order_mark_reads_like_without(tmp_path):
    good = _good_csv(tmp_path)
    with open(good, "rb") as fh:
        data = fh.read()
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + data)
    a, b = read_chirp_csv(good), read_chirp_csv(bom)
    assert np.array_equal(a.time_s, b.time_s) and np.array_equal(a.rate_rad_s, b.rate_rad_s)
