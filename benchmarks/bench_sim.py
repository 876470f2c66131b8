"""Benchmark: the square scenario, 36 cases, the whole flight, QFT-fuzzy.

Run from the repository root:  python benchmarks/bench_sim.py

Prints the wall time of one flight (target <= 60 s), the plant steps per
second (cases x RK4 steps / s), and, as the baseline measured in the same
run, the time of one case alone, so that the ratio shows what flying the
family at once (arrays over cases) buys.
"""

import copy
import os
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from qft.export import run_export  # noqa: E402
from qft.flight import RK4_STEP_S, fly, load_flight_spec  # noqa: E402
from qft.spec import load  # noqa: E402


def main():
    flight = load_flight_spec(os.path.join(ROOT, "specs", "quadrotor.yaml"))
    problem, design = load(flight["_design_path"])
    export = run_export(problem, design, 400.0, targets=("yaml",), points=300).data
    duration = flight["scenarios"]["square"]["duration_s"]
    t = time.perf_counter()
    hist, _ = fly(flight, "square", export)
    wall = time.perf_counter() - t
    n = hist["x"].shape[0]
    steps = duration / RK4_STEP_S
    one = copy.deepcopy(flight)
    one["family"] = {"inertia_points": 1, "km_points": 1, "spread": 0.0}
    t = time.perf_counter()
    fly(one, "square", export)
    wall_one = time.perf_counter() - t
    print(f"square scenario, {n} cases, {duration:g} s of flight, RK4 at 0.5 ms ({steps:.0f} steps)")
    print(f"wall time {wall:.1f} s (target <= 60 s: {'met' if wall <= 60 else 'NOT met'}); "
          f"{n * steps / wall:,.0f} case-steps per second")
    print(f"one case alone: {wall_one:.1f} s; {n} cases looped would take ~{n * wall_one:.0f} s: "
          f"vectorized / looped = {wall / (n * wall_one):.3f}")


if __name__ == "__main__":
    main()
