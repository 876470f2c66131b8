"""Benchmark: flight campaigns, batched (compiled) against the reference loop measured in the same run.

Run from the repository root:  python benchmarks/bench_sim.py [--quick] [--cases N] [--threads T]

1. The square scenario as ``qft simulate --scenario square`` flies it: the three configurations of
   ``SQUARE_RUNS`` x the 36-case grid, 45 s of flight, RK4 at 0.5 ms.  Baseline: the reference loop
   (``batched=False``: numpy over the cases of one configuration, Python per RK4 step, the
   configurations one after the other), the same flights.
2. The Monte-Carlo campaign: ``--cases`` (default 1,000) cases drawn from the parameter box, the
   square, first the asked configuration alone (qft attitude + fuzzy position), then all three
   configurations (what ``qft simulate --cases 1000`` flies).  Target: 1,000 cases <= 60 s.

Prints wall times, case-steps per second and the ratios to the reference (its case-steps per
second, so that campaigns of other sizes compare).  ``--quick`` flies the reference for 5 s of the
square only (its cost is linear in the flight's length) and the Monte-Carlo with 200 cases.
The first batched call compiles the kernel (numba caches it in ``__pycache__``); it is timed
separately and excluded from the figures.
"""

import argparse
import copy
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from qft.flight import (  # noqa: E402
    RK4_STEP_S,
    batch,
    load_flight_spec,
)
from qft.flight.run import SQUARE_RUNS, _exported_filters, fly_many  # noqa: E402


def _timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


_CPU: dict = {}


def _timed_cpu(key, fn):
    """``fn()``, its wall time; the process's CPU time (every thread) is kept under ``key``."""
    c = time.process_time()
    out, wall = _timed(fn)
    _CPU[key] = time.process_time() - c
    return out, wall


def _uptime() -> str:
    """``uptime``'s line (the load of the shared machine), or the load averages without it."""
    import subprocess

    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "load average " + ", ".join(f"{v:.2f}" for v in os.getloadavg())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 5 s reference and 200 Monte-Carlo cases")
    ap.add_argument("--cases", type=int, default=None, help="Monte-Carlo cases (default 1000, quick 200)")
    ap.add_argument("--threads", type=int, default=None, help="threads of the batched run (default: the CPUs)")
    args = ap.parse_args(argv)
    if args.threads is not None:
        os.environ["QFT_THREADS"] = str(args.threads)
    n_mc = args.cases or (200 if args.quick else 1000)
    flight = load_flight_spec(os.path.join(ROOT, "specs", "quadrotor.yaml"))
    _, export = _exported_filters(flight["_design_path"], 400.0, "tustin")
    duration = flight["scenarios"]["square"]["duration_s"]
    steps = duration / RK4_STEP_S
    print(f"numba {'installed' if batch.HAVE_NUMBA else 'NOT installed (numpy fallback)'}; "
          f"threads {batch.default_threads()}")
    print(f"uptime at start: {_uptime()}")

    # compile (or load the cached kernel) on a tiny flight, outside the figures
    tiny = copy.deepcopy(flight)
    tiny["family"] = {"inertia_points": 1, "km_points": 1, "spread": 0.0}
    tiny["scenarios"]["square"]["duration_s"] = 0.05
    _, compile_s = _timed(lambda: fly_many(tiny, "square", export, SQUARE_RUNS))
    print(f"first batched call (compiles or loads the kernel): {compile_s:.1f} s")

    # 1. the three-configuration square of the 36-case grid
    ref_flight = copy.deepcopy(flight)
    ref_duration = 5.0 if args.quick else duration
    ref_flight["scenarios"]["square"]["duration_s"] = ref_duration
    ref, ref_s = _timed(lambda: fly_many(ref_flight, "square", export, SQUARE_RUNS, batched=False))
    n_grid = next(iter(ref.values()))[0]["x"].shape[0]
    rows = n_grid * len(SQUARE_RUNS)
    ref_rate = rows * ref_duration / RK4_STEP_S / ref_s
    ref_full = rows * steps / ref_rate
    new, new_s = _timed(lambda: fly_many(flight, "square", export, SQUARE_RUNS))
    print(f"  (uptime after the square: {_uptime()})")
    new_rate = rows * steps / new_s
    print(f"\nsquare, {len(SQUARE_RUNS)} configurations x {n_grid} cases, {duration:g} s of flight "
          f"({steps:.0f} RK4 steps of 0.5 ms)")
    what = "measured" if ref_duration == duration else f"measured on {ref_duration:g} s, scaled"
    print(f"  reference loop : {ref_full:7.1f} s ({what}), {ref_rate:12,.0f} case-steps/s")
    print(f"  batched        : {new_s:7.1f} s, {new_rate:12,.0f} case-steps/s (target <= 15 s: "
          f"{'met' if new_s <= 15 else 'NOT met'})")
    print(f"  batched / reference = {new_s / ref_full:.4f} (speed-up {ref_full / new_s:.1f}x)")
    if ref_duration == duration:
        # the cases that stay on the square, and apart those that leave it (a diverging flight amplifies
        # rounding: any two orders of the same arithmetic part there)
        stay, left = 0.0, 0.0
        for r in SQUARE_RUNS:
            d = np.max([np.max(np.abs(ref[r][0][k] - new[r][0][k]), axis=1) for k in ("x", "y", "z", "roll", "pitch")],
                       axis=0)
            off = np.array([not np.isfinite(c["x_m_mse"]) or c["x_m_mse"] > 100.0 for c in ref[r][1]["cases"]])
            stay = max(stay, float(d[~off].max()) if (~off).any() else 0.0)
            left = max(left, float(d[off].max()) if off.any() else 0.0)
        print(f"  largest difference of a recorded position or angle over the flight: {stay:.3g} (cases on the "
              f"square), {left:.3g} (cases that leave it)")

    # 2. the Monte-Carlo campaign
    rng = np.random.default_rng(0)
    _, one_s = _timed_cpu("one", lambda: fly_many(flight, "square", export, SQUARE_RUNS[:1],
                                                  monte_carlo=(n_mc, rng)))
    print(f"  (uptime after the first campaign: {_uptime()})")
    rng = np.random.default_rng(0)
    _, all_s = _timed_cpu("all", lambda: fly_many(flight, "square", export, SQUARE_RUNS, monte_carlo=(n_mc, rng)))
    print(f"\nMonte-Carlo square, {n_mc} cases drawn from the parameter box (seed 0)")
    for label, wall, cfgs, key in (("qft + fuzzy alone", one_s, 1, "one"),
                                   (f"all {len(SQUARE_RUNS)} configurations", all_s, len(SQUARE_RUNS), "all")):
        rate = n_mc * cfgs * steps / wall
        target = f"{n_mc * 60 / 1000:g} s" if n_mc != 1000 else "60 s"
        print(f"  {label:24s}: {wall:7.1f} s, {rate:12,.0f} case-steps/s, {rate / ref_rate:6.1f}x the reference's "
              f"rate (target for {n_mc} cases <= {target}: {'met' if wall <= n_mc * 60 / 1000 else 'NOT met'}); "
              f"CPU {_CPU[key]:.1f} s over the threads")
    print(f"\nuptime at the end: {_uptime()} (2-core machine shared with other work)")


if __name__ == "__main__":
    main()
