"""The certified structure search on the QFTbx literature set: design, certified lower bound, or a proof.

For each problem of ``benchmarks/literature/`` (see its README), one
:func:`qft.certify.structure.certify_structure` call in the chosen posing
(default ``dense``, qft's own) with a per-problem wall-time budget, printing
one Markdown row: the posing, the outcome (a design and its high-frequency
gain with the certified lower bound and the gap; ``PROVED INFEASIBLE``; or
``inconclusive`` with the lower bound and the gap), the wall time, and the
overrun over the budget (allowed: max(2 %, 0.5 s)).  The lower bound and a
proof of infeasibility hold for the checker's verdict in that posing
(``qft.certify.structure_rows``), with the gain in the structure's range.

``--oracle`` instead checks, for every problem, that QFTbx's own controller
(``qftbx_results.yaml``: it passes qft's design-frequency check on all 27) is
never excluded by the prover in the design-frequency posing (the point, and a
box 1e-6 around it), and, where it passes qft's full check, never in the
dense posing either (a soundness test of the exclusion, not timed).

Run::

    python benchmarks/bench_certify_structure.py                       # all 27, dense, 60 s each
    python benchmarks/bench_certify_structure.py --budget 20 dcm-k fopdt
    python benchmarks/bench_certify_structure.py --posing design-frequencies toolbox-2
    python benchmarks/bench_certify_structure.py --oracle
    python benchmarks/bench_certify_structure.py --pair 0,1 dcm-k                # zero/pole ratio coordinates
    python benchmarks/bench_certify_structure.py --oracle --pair auto
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from bench_literature import controller_text, problems  # noqa: E402

import qft  # noqa: E402


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} {b:.2f} {c:.2f}"


def _outcome(c) -> str:
    if c.status == "infeasible":
        return "PROVED INFEASIBLE" + (" (no controller passes the check with its weight specs met at every "
                                      "frequency: whole-axis rows)" if c.whole_axis_rows else "")
    gap = c.gap
    gap_text = "inf" if gap is None or math.isinf(gap) else f"{100 * gap:.2f} %"
    if c.design is not None:
        passed = c.design.report.passed
        head = "optimal" if c.status == "optimal" else "design"
        return (f"{head} {c.upper_bound:.6g} (full check {'PASS' if passed else 'FAIL'}), lower bound "
                f"{c.lower_bound:.6g}, gap {gap_text}")
    return f"inconclusive: no design, lower bound {c.lower_bound:.6g}, gap inf"


def run(names, budget, posing, seed, pair=None, proof_points=120, whole_axis_decades=0.0, max_parameters=None):
    from qft.certify.structure import certify_structure
    from qft.errors import QFTError

    chosen = [p for p in problems() if not names or p.name in names]
    print(f"load at start: {_load()}; posing {posing}; budget {budget:g} s per problem; seed {seed}; "
          f"ratio pair {pair}; proof points {proof_points}; whole-axis decades {whole_axis_decades:g}")
    print("| problem | posing | params | result | QFTbx k | time s | overrun s | rows | boxes (open) | "
          "least-bound open box | load |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    worst_over = 0.0
    for p in chosen:
        problem, design = qft.load(str(p.spec))
        st = design.controller_structure
        n_par = len(st.free) + 1 if st is not None else 0
        t = time.perf_counter()
        try:
            c = certify_structure(problem, design, time_budget_s=budget, posing=posing, seed=seed, pair=pair,
                                  proof_points=proof_points, whole_axis_decades=whole_axis_decades,
                                  **({} if max_parameters is None else {"max_parameters": max_parameters}))
        except QFTError as exc:
            print(f"| {p.name} | {posing} | {n_par} | error: {str(exc)[:120]} | {p.qftbx_gain:.6g} | "
                  f"{time.perf_counter() - t:.1f} | - | - | - | - | {_load()} |", flush=True)
            continue
        el = time.perf_counter() - t
        over = el - budget
        worst_over = max(worst_over, over / max(0.02 * budget, 0.5))
        box = "-" if c.open_box is None else \
            "; ".join(f"[{a:.4g}, {b:.4g}]" for a, b in c.open_box)
        print(f"| {p.name} | {c.posing} | {n_par} | {_outcome(c)} | {p.qftbx_gain:.6g} | {el:.1f} | "
              f"{max(0.0, over):.2f} | {c.rows} | {c.boxes} ({c.open_boxes}) | {box} | {_load()} |", flush=True)
    print(f"load at end: {_load()}; worst overrun / allowance (max(2 %, 0.5 s)): {worst_over:.2f} "
          f"({'honoured' if worst_over <= 1 else 'MISSED'})")
    return 0


def oracle(names, pair=None, whole_axis_decades=0.0):
    """QFTbx's controllers are never excluded at the design frequencies (the prover's soundness)."""
    from qft.certify.structure import box_excluded
    from qft.check import check_design
    from qft.expr import Expression
    from qft.loop import ContinuousLoop

    bad = 0
    print("| problem | QFTbx k | excluded (design frequencies)? | excluded with a 1e-6 box? | full check | "
          "excluded (dense)? |")
    print("|---|---|---|---|---|---|")
    for p in problems():
        if names and p.name not in names:
            continue
        problem, design = qft.load(str(p.spec))
        gain = [float(v) for el in p.qftbx_controller for k, v in el.items() if k == "gain"][0]
        values = [float(v) for el in p.qftbx_controller for k, v in el.items() if k != "gain"]
        ex = box_excluded(problem, design, values, gain, "design-frequencies", rel=0.0, pair=pair)
        ex6 = box_excluded(problem, design, values, gain, "design-frequencies", rel=1e-6, pair=pair)
        # where QFTbx's design passes the full check, the dense posing must keep it too
        rep = check_design(problem, ContinuousLoop(Expression.parse(controller_text(p.qftbx_controller))))
        passed = rep.passed
        # with whole-axis rows the claim covers controllers that also meet the specs at every frequency:
        # only those must be kept (a PASS on the dense grid alone may be discarded)
        keep = passed and (whole_axis_decades <= 0 or rep.evidence.whole_axis)
        exd = box_excluded(problem, design, values, gain, "dense", pair=pair,
                           whole_axis_decades=whole_axis_decades) if keep else None
        bad += ex or ex6 or bool(exd)
        dense = "-" if exd is None else ("EXCLUDED: UNSOUND" if exd else "no")
        print(f"| {p.name} | {p.qftbx_gain:.6g} | {'EXCLUDED: UNSOUND' if ex else 'no'} | "
              f"{'EXCLUDED: UNSOUND' if ex6 else 'no'} | {'PASS' if passed else 'FAIL'} | {dense} |", flush=True)
    print("sound on every problem" if not bad else f"UNSOUND on {bad} problem(s)")
    return 1 if bad else 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="problems (default: all 27)")
    ap.add_argument("--budget", type=float, default=60.0, help="wall-time budget per problem, s")
    ap.add_argument("--posing", default="dense", choices=("design-frequencies", "stability-dense", "dense"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--oracle", action="store_true", help="check QFTbx's designs are never excluded")
    ap.add_argument("--pair", default=None,
                    help="branch on a zero-pole pair in ratio coordinates: 'auto' or 'iz,ip' (free indices)")
    ap.add_argument("--proof-points", type=int, default=120, help="checker-grid points per dense spec as rows")
    ap.add_argument("--whole-axis-decades", type=float, default=0.0,
                    help="opt-in rows beyond the dense grid (the claim is then about controllers meeting "
                         "the weight specs at every frequency)")
    ap.add_argument("--max-parameters", type=int, default=None,
                    help="lift the certified mode's parameter limit (an experiment: boxes grow exponentially)")
    args = ap.parse_args(argv)
    pair = None if args.pair is None else "auto" if args.pair == "auto" else tuple(int(v) for v in args.pair.split(","))
    if args.oracle:
        return oracle(args.names, pair, args.whole_axis_decades)
    return run(args.names, args.budget, args.posing, args.seed, pair, args.proof_points, args.whole_axis_decades,
               args.max_parameters)


if __name__ == "__main__":
    sys.exit(main())
