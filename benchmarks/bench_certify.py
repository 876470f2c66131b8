"""Benchmark: certification over the continuous parameter box against the grid check.

Run from the repository root:  python benchmarks/bench_certify.py

Prints, in one run (median of repeats), the time of
- the old grid check (``qft.check.check_design``: every grid plant on the
  dense grid, closed-loop roots of every grid plant), the baseline;
- ``certify_box`` (every spec, tracking included) plus
  ``certify_box_stability`` on specs/pitch_handshaped.yaml (target <= 10 s);
- the refutation of the notched design of specs/flexible_mode.yaml, and the
  proof of its gain-stabilized design (target <= 60 s);
with each certify time as a ratio to the grid check of the same problem.
"""

from __future__ import annotations

import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import qft  # noqa: E402
from qft.certify.box import certify_box, certify_box_stability  # noqa: E402
from qft.check import check_design  # noqa: E402

TARGET_PITCH_S = 10.0
TARGET_FLEX_PROOF_S = 60.0
FLEX_ROBUST = "0.015*(s/0.5 + 1)/(s/10 + 1)/(s/30 + 1)^2"


def median_time(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def certify_all(problem, loop, labels, budget):
    v = certify_box(problem, loop, labels, time_budget_s=budget)
    s = certify_box_stability(problem, loop, time_budget_s=budget)
    return v, s


def load() -> str:
    import subprocess

    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def main(repeats=3):
    print("uptime before:", load())
    check_design(*qft.load(os.path.join(ROOT, "specs", "pitch_handshaped.yaml")))   # warm-up (imports)
    rows = []

    def measure(name, problem, loop, labels, target):
        t_dense, _ = median_time(lambda: check_design(problem, loop, whole_axis=False), repeats)
        t_axis, report = median_time(lambda: check_design(problem, loop), repeats)
        t_cert, (v, s) = median_time(lambda: certify_all(problem, loop, labels, target or 60.0), repeats)
        grid = "PASS" if report.passed else "FAIL"
        rows.append((f"{name} (whole-axis check {grid})", t_dense, t_axis, t_cert, f"{v.status}/{s.status}", target))

    problem, design = qft.load(os.path.join(ROOT, "specs", "pitch_handshaped.yaml"))
    labels = [s.label for s in problem.specs]
    measure("pitch_handshaped " + "+".join(labels) + " + stability", problem, design.loop(), labels, TARGET_PITCH_S)
    t_track, (v, _) = median_time(lambda: certify_all(problem, design.loop(), ["tracking"], 10.0), repeats)
    problem, design = qft.load(os.path.join(ROOT, "specs", "flexible_mode.yaml"))
    measure("flexible_mode notched", problem, design.loop(), None, None)
    measure("flexible_mode gain-stabilized", problem, design.with_filters(controller=FLEX_ROBUST).loop(), None,
            TARGET_FLEX_PROOF_S)

    print("baseline: the dense-grid check alone (check_design(..., whole_axis=False)), same run, median of "
          f"{repeats}")
    print(f"{'case':<70} {'dense s':>8} {'+axis s':>8} {'axis/dense':>10} {'box s':>7} {'box/dense':>9} "
          f"{'box verdict':>22}  target")
    for name, td, ta, tc, verdict, target in rows:
        tgt = "" if target is None else f"<= {target:g} s {'met' if tc <= target else 'NOT met'}"
        print(f"{name:<70} {td:8.3f} {ta:8.3f} {ta / td:10.2f} {tc:7.3f} {tc / td:9.2f} {verdict:>22}  {tgt}")
    s = v.specs[0]
    print(f"pitch_handshaped tracking alone over the box: {s.status} in {t_track:.3f} s (the corridor closes at "
          f"DC; worst margin found {s.worst_margin_db:.3g} dB on {s.omega_span[0]:g} to {s.omega_span[1]:g} rad/s)")
    print("uptime after:", load())


if __name__ == "__main__":
    main()
