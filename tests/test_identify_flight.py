"""The simulator's closed-loop chirp experiment, and identification on it against the true plant it realizes."""

from __future__ import annotations

import numpy as np
import pytest

from qft.flight.run import _exported_filters, chirp_table, chirp_true_plant, fly_chirp
from qft.flight.scenarios import CHIRP_COLUMNS, chirp_waveform
from qft.flight.spec import load_flight_spec
from qft.identify import ChirpRecord, estimate_frf, zoh_response
from qft_cli.main import run

FLIGHT = "specs/quadrotor.yaml"


@pytest.fixture(scope="module")
def flight():
    """The flight spec and its design's export (the exported filters at 400 Hz: a few seconds)."""
    f = load_flight_spec(FLIGHT)
    exp = f.get("export", {})
    return f, _exported_filters(f["_design_path"], exp.get("rate_hz", 400.0), exp.get("method", "tustin"))[1]


def _pd_filters(kp=0.3, kd=0.1, fs=400.0):
    """A discrete PD on the angle error as export data (no export run): u = kp e + kd (e[k] - e[k-1]) fs."""
    return {"discrete": {"controller": {"sos": [[kp + kd * fs, -kd * fs, 0.0, 1.0, 0.0, 0.0]]}, "prefilter": None}}


def test_chirp_waveform_is_ardupilots():
    """Two cycles at the start frequency, then the log sweep; raised-cosine fades; zero outside."""
    t = np.arange(0, 12, 1e-3)
    r = chirp_waveform(t, 4.0, 40.0, 2.0, 10.0, 1.0, 0.3)
    assert r[0] == 0.0 and np.all(r[t > 10.0] == 0.0) and np.max(np.abs(r)) <= 0.3 + 1e-12
    lead = (t > 2.0) & (t < 4 * np.pi / 4.0)       # after the fade-in, inside the lead-in
    np.testing.assert_allclose(r[lead], 0.3 * np.sin(4.0 * t[lead] - 4.0 * 4 * np.pi / 4.0), atol=1e-12)
    with pytest.raises(ValueError, match="lead-in"):
        chirp_waveform(t, 1.0, 40.0, 1.0, 10.0, 1.0)


def test_short_chirp_flight_logs_the_columns_reproducibly():
    f, export_data = load_flight_spec(FLIGHT), _pd_filters()
    kw = dict(omega_start=20.0, omega_stop=60.0, t_record=0.8, t_fade_in=0.1, t_fade_out=0.1, t_start=0.05,
              t_settle=0.05)
    h1, info = fly_chirp(f, export_data, (1.2,), rng=np.random.default_rng(5), **kw)
    h2, _ = fly_chirp(f, export_data, (1.2,), rng=np.random.default_rng(5), **kw)
    h3, _ = fly_chirp(f, export_data, (1.2,), rng=np.random.default_rng(6), **kw)
    t = h1["chirp_time_s"][0]
    assert np.allclose(np.diff(t), 1 / 400.0)                       # one row per attitude tick
    np.testing.assert_allclose(h1["chirp_injection"][0], chirp_waveform(t - 0.05, 20.0, 60.0, 0.1, 0.8, 0.1, 0.05))
    np.testing.assert_array_equal(h1["chirp_rate_rad_s"], h2["chirp_rate_rad_s"])
    assert not np.array_equal(h1["chirp_rate_rad_s"], h3["chirp_rate_rad_s"])
    header, rows = chirp_table(h1, 0)
    assert header == CHIRP_COLUMNS == ("time_s", "injection", "actuator", "rate_rad_s", "angle_rad")
    assert len(rows) == t.size and len(rows[0]) == 5
    assert info["cases"][0]["true_plant"] == "1/(0.01476*s^2*(0.1*s + 1))"


def test_true_plant_and_hold():
    P, d = chirp_true_plant({"mass_kg": 1.26, "arm_length_m": 0.26, "kT": 1.5e-6, "kQ": 2.5e-8, "Ixx": 0.0123,
                             "Iyy": 0.0123, "Izz": 0.023, "km": 0.1, "max_motor_speed_rad_s": 2030})
    w = np.array([10.0])                          # 1/(I s^2 (km s + 1)) at 1/km: -3.01 dB and -45 deg of lag
    g = P(w)[0] * 0.0123 * (1j * w[0]) ** 2
    assert abs(20 * np.log10(abs(g)) + 3.0103) < 1e-3 and abs(np.degrees(np.angle(g)) + 45) < 1e-9
    h = zoh_response(w, 1 / 400.0)[0]             # the 400 Hz hold: half a period of delay
    assert abs(np.degrees(np.angle(h)) + np.degrees(10 / 800.0)) < 1e-9


@pytest.mark.slow
def test_identified_response_matches_the_true_plant(flight, capsys):
    """The acceptance figures: within 1 dB and 5 deg wherever coherence >= 0.9 (the default chirp, seed 0)."""
    f, export_data = flight
    scales = (0.8, 1.0, 1.2)
    hist, _ = fly_chirp(f, export_data, scales, rng=np.random.default_rng(0))
    report = []
    for i, k in enumerate(scales):
        rec = ChirpRecord.uniform(*(hist[f"chirp_{c}"][i] for c in CHIRP_COLUMNS))
        est = estimate_frf(rec, output="angle", measured="rate")
        P, _ = chirp_true_plant(f["vehicle"], k)
        ok = est.mask(0.9)
        q = est.response[ok] / P(est.omega_rad_s[ok])
        db, deg = np.max(np.abs(20 * np.log10(np.abs(q)))), np.max(np.abs(np.degrees(np.angle(q))))
        w = est.omega_rad_s[ok]
        report.append((f"inertia x{k}: {ok.sum()} of {ok.size} points, {w[0]:.3g} .. {w[-1]:.3g} rad/s, "
                       f"worst {db:.3f} dB {deg:.2f} deg", ok.sum() >= 0.8 * ok.size and w[0] < 5.0 and w[-1] > 50.0,
                       db < 1.0 and deg < 5.0))
    with capsys.disabled():
        print("\n" + "\n".join(line for line, _, _ in report))
    assert all(band for _, band, _ in report), report
    assert all(acc for _, _, acc in report), report


@pytest.mark.slow
def test_cli_simulate_chirp_then_identify(tmp_path):
    out = tmp_path / "sim"
    assert run(["simulate", FLIGHT, "--scenario", "chirp", "--out", str(out)]) == 0
    text = (out / "chirp.csv").read_text()
    assert text.startswith("time_s,injection,actuator,rate_rad_s,angle_rad\n")
    assert (out / "chirp.png").exists() and (out / "metrics.json").exists()
    assert run(["identify", str(out / "chirp.csv"), "--axis", "pitch", "--out", str(tmp_path / "plant.csv")]) == 0
    assert (tmp_path / "plant.csv").read_text().startswith("omega_rad_s,mag_db,phase_deg,coherence\n")
