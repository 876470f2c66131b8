"""Benchmark: exact bounds against the brute-force oracle, and CLI start-up.

Run from the repository root:  python benchmarks/bench_bounds.py

Prints, in one run:
- the time of ``compute_bounds`` on the pitch spec (all specs, 1 deg phase
  step: 10 frequencies x 361 phases x 3 specs, 37 plants), median of 41
  repeats interleaved with the unpruned reference engine (``prune=False``:
  every row at every phase, one global sort per spec) on the same work, both
  as wall time and as process CPU time (``time.process_time``, less sensitive
  to other processes on the machine), with the ratio and the check that both
  give the same bounds bit for bit;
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


def interleaved(fns, repeats):
    """Median wall and CPU seconds of each function, the functions alternated call by call."""
    wall, cpu = [[] for _ in fns], [[] for _ in fns]
    for _ in range(repeats):
        for j, fn in enumerate(fns):
            t, c = time.perf_counter(), time.process_time()
            fn()
            wall[j].append(time.perf_counter() - t)
            cpu[j].append(time.process_time() - c)
    return [(statistics.median(w), statistics.median(c)) for w, c in zip(wall, cpu)]


def same_bounds(b0, b1) -> bool:
    return all(np.array_equal(getattr(b0, k), getattr(b1, k))
               for k in ("label_index", "omega_index", "phase_index", "lo_db", "hi_db"))


def load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def main():
    print("uptime before:", load())
    problem = qft.load_spec(os.path.join(ROOT, "specs", "pitch.yaml"))
    tpl = qft.compute_templates(problem)
    qft.compute_bounds(problem, 1.0, templates=tpl)  # warm-up
    qft.compute_bounds(problem, 1.0, templates=tpl, prune=False)
    (t_bounds, c_bounds), (t_unpruned, c_unpruned) = interleaved(
        [lambda: qft.compute_bounds(problem, 1.0, templates=tpl),
         lambda: qft.compute_bounds(problem, 1.0, templates=tpl, prune=False)], 41)
    identical = same_bounds(qft.compute_bounds(problem, 1.0, templates=tpl),
                            qft.compute_bounds(problem, 1.0, templates=tpl, prune=False))
    t_with_templates = median_time(lambda: qft.compute_bounds(problem, 1.0), 11)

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

    b = qft.compute_bounds(problem, 1.0, templates=tpl)
    n = b.lo_db.size
    print("pitch spec: 37 plants x 10 frequencies x 361 phases x 3 specs (stability, tracking, input_disturbance)")
    print(f"compute_bounds (templates given)     : {t_bounds * 1e3:8.2f} ms   ({n} forbidden intervals); "
          f"CPU {c_bounds * 1e3:.2f} ms")
    print(f"compute_bounds(prune=False), same run: {t_unpruned * 1e3:8.2f} ms   (ratio default/unpruned "
          f"{t_bounds / t_unpruned:.2f}); CPU {c_unpruned * 1e3:.2f} ms (ratio {c_bounds / c_unpruned:.2f}); "
          f"bit-identical bounds: {identical}")
    print(f"compute_bounds (including templates) : {t_with_templates * 1e3:8.2f} ms")
    print(f"brute-force oracle, same work        : {t_oracle:8.2f} s    (measured on {sample.size} of 361 phases, scaled)")
    print(f"speed-up exact / oracle              : {t_oracle / t_bounds:8.0f} x")
    print(f"target <= {TARGET_BOUNDS_S * 1e3:.0f} ms                       : {'met' if t_bounds <= TARGET_BOUNDS_S else 'NOT met'}"
          f" (ratio to target {t_bounds / TARGET_BOUNDS_S:.2f}; by CPU time "
          f"{'met' if c_bounds <= TARGET_BOUNDS_S else 'NOT met'}, ratio {c_bounds / TARGET_BOUNDS_S:.2f})")
    print(f"qft --help                           : {t_help * 1e3:8.1f} ms   (bare python start-up {t_python * 1e3:.1f} ms,"
          f" ratio {t_help / t_python:.2f}); target <= {TARGET_HELP_S * 1e3:.0f} ms: "
          f"{'met' if t_help <= TARGET_HELP_S else 'NOT met'}")
    print("uptime after:", load())


if __name__ == "__main__":
    main()
