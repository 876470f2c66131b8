"""Benchmark: exact bounds against the brute-force oracle, and CLI start-up.

Run from the repository root:  python benchmarks/bench_bounds.py

Prints, in one run:
- the time of ``compute_bounds`` on the pitch spec (all specs, 1 deg phase
  step: 10 frequencies x 361 phases x 3 specs), median of repeats, and of
  the unpruned engine (``prune=False``) on the same work;
- the time of the brute-force oracle (dense magnitude scan + bisection,
  tests/oracle.py) on the same work, measured on a sample of phases and
  scaled to all 361 (the full oracle run takes minutes), and the ratio;
- the time of ``qft --help`` (subprocess, median of repeats).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests"))

from oracle import brute_force_intervals  # noqa: E402

import qft  # noqa: E402

TARGET_BOUNDS_S = 0.010
TARGET_HELP_S = 0.3


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def main():
    print("uptime before:", load())
    problem = qft.load_spec(os.path.join(ROOT, "specs", "pitch.yaml"))
    tpl = qft.compute_templates(problem)
    qft.compute_bounds(problem, 1.0, templates=tpl)  # warm-up
    t_bounds = median_time(lambda: qft.compute_bounds(problem, 1.0, templates=tpl), 21)
    t_with_templates = median_time(lambda: qft.compute_bounds(problem, 1.0), 11)
    t_unpruned = median_time(lambda: qft.compute_bounds(problem, 1.0, templates=tpl, prune=False), 11)

    phases = np.linspace(-360, 0, 361)
    sample = phases[::36]          # 11 of 361 phases
    t = time.perf_counter()
    for j, omega in enumerate(tpl.omega):
        P = tpl.values[:, j]
        for spec in problem.specs:
            W = float(spec.limit(omega))
            for psi in sample:
                brute_force_intervals(spec.type, P, P[0], W, np.radians(psi), step_db=0.01)
    t_oracle = (time.perf_counter() - t) * phases.size / sample.size

    cmd = [sys.executable, "-c", "from qft_cli.main import main; import sys; sys.argv=['qft','--help']; main()"]
    subprocess.run(cmd, capture_output=True, check=False)
    t_help = median_time(lambda: subprocess.run(cmd, capture_output=True, check=False), 7)
    t_python = median_time(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True), 7)

    n = 0
    b = qft.compute_bounds(problem, 1.0, templates=tpl)
    n = b.lo_db.size
    print("pitch spec: 37 plants x 10 frequencies x 361 phases x 3 specs (stability, tracking, input_disturbance)")
    print(f"compute_bounds (templates given)     : {t_bounds * 1e3:8.2f} ms   ({n} forbidden intervals)")
    print(f"compute_bounds (including templates) : {t_with_templates * 1e3:8.2f} ms")
    print(f"compute_bounds(prune=False), same run: {t_unpruned * 1e3:8.2f} ms   (ratio pruned/unpruned "
          f"{t_bounds / t_unpruned:.2f})")
    print(f"brute-force oracle, same work        : {t_oracle:8.2f} s    (measured on {sample.size} of 361 phases, scaled)")
    print(f"speed-up exact / oracle              : {t_oracle / t_bounds:8.0f} x")
    print(f"target <= {TARGET_BOUNDS_S * 1e3:.0f} ms                       : {'met' if t_bounds <= TARGET_BOUNDS_S else 'NOT met'}"
          f" (ratio to target {t_bounds / TARGET_BOUNDS_S:.2f})")
    print(f"qft --help                           : {t_help * 1e3:8.1f} ms   (bare python start-up {t_python * 1e3:.1f} ms,"
          f" ratio {t_help / t_python:.2f}); target <= {TARGET_HELP_S * 1e3:.0f} ms: "
          f"{'met' if t_help <= TARGET_HELP_S else 'NOT met'}")
    print("uptime after:", load())


if __name__ == "__main__":
    main()
