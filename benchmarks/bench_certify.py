"""Benchmark: certification over the continuous parameter box against the grid check.

Run from the repository root:  python benchmarks/bench_certify.py

Prints, in one run (median of repeats), the time of
- the old grid check (``qft.check.check_design``: every grid plant on the
  dense grid, closed-loop roots of every grid plant), the baseline;
- ``certify_box`` (every weight spec but tracking) plus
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


def main(repeats=3):
    check_design(*qft.load(os.path.join(ROOT, "specs", "pitch_handshaped.yaml")))   # warm-up (imports)
    rows = []
    problem, design = qft.load(os.path.join(ROOT, "specs", "pitch_handshaped.yaml"))
    loop = design.loop()
    labels = [s.label for s in problem.specs if s.type != "tracking"]
    t_grid, _ = median_time(lambda: check_design(problem, loop), repeats)
    t_cert, (v, s) = median_time(lambda: certify_all(problem, loop, labels, TARGET_PITCH_S), repeats)
    rows.append(("pitch_handshaped " + "+".join(labels) + " + stability", t_grid, t_cert,
                 f"{v.status}/{s.status}", TARGET_PITCH_S))

    problem, design = qft.load(os.path.join(ROOT, "specs", "flexible_mode.yaml"))
    notched = design.loop()
    t_grid, report = median_time(lambda: check_design(problem, notched), repeats)
    t_cert, (v, s) = median_time(lambda: certify_all(problem, notched, None, TARGET_FLEX_PROOF_S), repeats)
    rows.append((f"flexible_mode notched (grid {'PASS' if report.passed else 'FAIL'})", t_grid, t_cert,
                 f"{v.status}/{s.status}", None))
    robust = design.with_filters(controller=FLEX_ROBUST).loop()
    t_grid, _ = median_time(lambda: check_design(problem, robust), repeats)
    t_cert, (v, s) = median_time(lambda: certify_all(problem, robust, None, TARGET_FLEX_PROOF_S), repeats)
    rows.append(("flexible_mode gain-stabilized", t_grid, t_cert, f"{v.status}/{s.status}", TARGET_FLEX_PROOF_S))

    print(f"{'case':<58} {'grid check s':>12} {'certify s':>10} {'ratio':>7} {'verdict':>22}  target")
    for name, tg, tc, verdict, target in rows:
        tgt = "" if target is None else f"<= {target:g} s {'ok' if tc <= target else 'MISSED'}"
        print(f"{name:<58} {tg:12.3f} {tc:10.3f} {tc / tg:7.2f} {verdict:>22}  {tgt}")


if __name__ == "__main__":
    main()
