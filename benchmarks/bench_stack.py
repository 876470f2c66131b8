"""Benchmark: `qft design --auto` for the flight-stack cascades (qft.stack.design), per stack.

Run from the repository root:  python benchmarks/bench_stack.py

For each shipped stack spec (specs/pitch_ardupilot.yaml, specs/pitch_px4.yaml) the free gains
(angle P, rate P, I, D, and ArduPilot's ATC_INPUT_TC, the setpoint prefilter) are set back to
`auto` and designed again with a 30 s budget; printed: the time, the shapes evaluated, the
verdict of the firmware-loop check, and as the baseline measured in the same run the time of
one full firmware-loop check of the shipped design (the unit of the search's verification).
Target: <= 30 s per stack on 2 cores.
"""

from __future__ import annotations

import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import qft  # noqa: E402
from qft.check import check_design  # noqa: E402
from qft.stack.design import design_stack  # noqa: E402
from qft.stack.params import resolve  # noqa: E402
from qft.stack.spec import SETPOINT  # noqa: E402

TARGET_S = 30.0


def main():
    print(f"{'stack':<10} {'check s':>8} {'design s':>9} {'ratio':>6} {'shapes':>7} {'verdict':>8}  target")
    for name in ("ardupilot", "px4"):
        problem, design = qft.load(os.path.join(ROOT, "specs", f"pitch_{name}.yaml"))
        st = design.stack
        t = time.perf_counter()
        check_design(problem, st.loop())
        t_check = time.perf_counter() - t
        free = tuple(resolve(n, st.axis) for n in st.module.DESIGNED) + \
            (("ATC_INPUT_TC",) if name == "ardupilot" else ()) + (SETPOINT,)
        auto = type(st)(st.name, st.axis, st.frame, st.max_thrust_n, st.arm_length_m, st.values, free, None,
                        st.imu_raw_rate_hz)
        t = time.perf_counter()
        d = design_stack(problem, auto, TARGET_S)
        t_design = time.perf_counter() - t
        verdict = "PASS" if d.report.passed else "FAIL"
        met = "met" if t_design <= TARGET_S * 1.02 else "NOT met"
        print(f"{name:<10} {t_check:8.2f} {t_design:9.2f} {t_design / t_check:6.1f} {d.evaluations:7d} "
              f"{verdict:>8}  <= {TARGET_S:g} s {met}")


if __name__ == "__main__":
    main()
