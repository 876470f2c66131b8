"""Make the identified pitch plants of ``specs/pitch_measured.yaml`` from simulated chirp flights.

Flies the closed-loop chirp experiment of ``qft simulate --scenario chirp`` (the flight spec's
QFT design as exported filters at 400 Hz, a torque sweep injected at the pitch actuator command,
seeded gyro noise) on three vehicles at once, the nominal inertias scaled by 0.8, 1.0 and 1.2
(light, nominal, heavy payloads), identifies each with ``qft.identify`` (the indirect estimate
from the gyro rate, as ``qft identify`` does) and writes the FRD member CSVs
``specs/data/pitch_measured_{light,nominal,heavy}.csv`` (the points with coherence >= 0.5, see
:data:`MEMBER_COHERENCE`).  Prints, for each, the band and the worst errors against the true
plant the simulator realizes (``chirp_true_plant``) where the coherence is at least 0.9 and over
every point written.  Deterministic for a seed.

    python benchmarks/make_measured.py [--seed N] [--out specs/data] [--figure docs/identify.png]

About 80 s here (62 s of flight, three vehicles in one vectorized run).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from qft.flight.run import _exported_filters, chirp_true_plant, fly_chirp  # noqa: E402
from qft.flight.spec import load_flight_spec  # noqa: E402
from qft.identify import ChirpRecord, estimate_frf  # noqa: E402
from qft.io import csv_text, write_text  # noqa: E402

CASES = (("light", 0.8), ("nominal", 1.0), ("heavy", 1.2))
#: The chirp of the measured members: wider and longer than ``qft simulate``'s default, so that the
#: band covers the design frequencies 5 .. 50 rad/s of specs/pitch_measured.yaml with margin.
CHIRP = dict(amplitude_nm=0.2, omega_start=1.0, omega_stop=80.0, t_fade_in=3.0, t_record=70.0, t_fade_out=1.0)
#: The acceptance threshold: the errors are reported where the coherence reaches it.
MIN_COHERENCE = 0.9
#: The members keep the points down to this coherence: below ~3 rad/s the loop rejects the injection
#: (|S| < 0.05), so the r -> u leg's coherence falls while the estimate stays within 3 deg (printed);
#: the Nyquist count on the data needs the loop's low-frequency phase crossover (~2.2 rad/s) in the band.
MEMBER_COHERENCE = 0.5


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--out", default=os.path.join(ROOT, "specs", "data"))
    ap.add_argument("--flight", default=os.path.join(ROOT, "specs", "quadrotor.yaml"))
    ap.add_argument("--figure", default=None, help="also draw the nominal estimate against the truth (PNG)")
    args = ap.parse_args(argv)
    flight = load_flight_spec(args.flight)
    exp = flight.get("export", {})
    _, export_data = _exported_filters(flight["_design_path"], exp.get("rate_hz", 400.0), exp.get("method", "tustin"))
    t0 = time.perf_counter()
    hist, info = fly_chirp(flight, export_data, [k for _, k in CASES], rng=np.random.default_rng(args.seed), **CHIRP)
    print(f"flew {len(CASES)} vehicles, {hist['chirp_time_s'].shape[1]} samples each, in "
          f"{time.perf_counter() - t0:.1f} s (seed {args.seed})")
    for i, (label, scale) in enumerate(CASES):
        rec = ChirpRecord.uniform(*(hist[f"chirp_{k}"][i] for k in ("time_s", "injection", "actuator", "rate_rad_s",
                                                                     "angle_rad")),
                                  source=f"simulated chirp, inertia x{scale}")
        est = estimate_frf(rec, output="angle", measured="rate")
        P, truth = chirp_true_plant(flight["vehicle"], scale)
        errors = {}
        for c in (MIN_COHERENCE, MEMBER_COHERENCE):
            ok = est.mask(c)
            q = est.response[ok] / P(est.omega_rad_s[ok])
            w = est.omega_rad_s[ok]
            errors[c] = (float(np.max(np.abs(20 * np.log10(np.abs(q))))), float(np.max(np.abs(np.degrees(np.angle(q))))),
                         int(ok.sum()), float(w[0]), float(w[-1]))
        err_db, err_deg = errors[MIN_COHERENCE][:2]
        rows = est.frd_rows(MEMBER_COHERENCE)
        path = os.path.join(args.out, f"pitch_measured_{label}.csv")
        header = (f"# identified by benchmarks/make_measured.py (seed {args.seed}): closed-loop chirp "
                  f"{CHIRP['omega_start']:g}..{CHIRP['omega_stop']:g} rad/s, {CHIRP['amplitude_nm']:g} N m, "
                  f"inertia x{scale:g}; points with coherence >= {MEMBER_COHERENCE:g}\n"
                  f"# true plant (simulator, linearized at hover): {truth['expression']}; worst error where "
                  f"coherence >= {MIN_COHERENCE:g}: {err_db:.3f} dB, {err_deg:.2f} deg; over every point: "
                  f"{errors[MEMBER_COHERENCE][0]:.3f} dB, {errors[MEMBER_COHERENCE][1]:.2f} deg\n")
        write_text(path, header + csv_text(("omega_rad_s", "mag_db", "phase_deg", "coherence"), rows))
        for c, (db, deg, n, lo, hi) in errors.items():
            print(f"{label:8s} x{scale:.1f}: {n} of {est.omega_rad_s.size} points with coherence >= {c:g}, "
                  f"{lo:.3g} .. {hi:.3g} rad/s; worst error {db:.3f} dB, {deg:.2f} deg")
        print(f"   -> {os.path.relpath(path, ROOT)} ({len(rows)} points)")
        if args.figure and label == "nominal":
            from qft.identify.plotting import plot_estimate
            from qft.outdir import atomic_path

            fig = plot_estimate(est, MIN_COHERENCE, truth=P, title="identified pitch plant (simulated chirp, "
                                "nominal vehicle) against the simulator's true plant")
            with atomic_path(args.figure, option="--figure") as tmp:
                fig.savefig(tmp, format="png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
