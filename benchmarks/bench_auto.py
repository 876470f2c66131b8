"""Benchmark: automatic loop shaping against published designs and certified optima.

Run from the repository root:  python benchmarks/bench_auto.py [--pitch]  (about 4 minutes; --pitch: the pitch
problem only, with the 30 s and the 10 s budget)

1. Thesis pitch problem, eq. 20's structure (PIDD^2 with the realization
   roll-off): high-frequency gain against eq. 20 with the same roll-off
   (target: at least 40 % lower), wall time (target <= 30 s).
2. QFT Toolbox example 2, C = K (s + z)/(s + p), against the certified
   minima of interval branch and bound (QFTbx): 568.4 with the bounds at the
   design frequencies only, 1297.9 with the stability margin enforced
   densely (target: within 5 %), wall time (target <= 60 s); then the
   default fully dense design (stability and tracking spread on dense grids)
   and a structure with a complex zero pair.
Each run states its mode, seed, evaluations and whether the full checker
passes the result.

3. ``--literature [NAME ...] [--budget S] [--certify]``: QFTbx's literature set
   (``problems()`` of ``benchmarks/bench_literature.py``), each problem in QFTbx's
   posing (the bounds at the spec's design frequencies, no weight or gain margin)
   and in qft's dense posing (default margins), printing QFTbx's gain, qft's gain
   and their ratio (target <= 1.02), whether the dense design passes the full
   checker, and the time (target <= 60 s per problem).  ``--certify`` runs the
   certified branch and bound (``qft.certify.structure``) where the structure has
   at most 4 parameters and the global search missed a target, and prints its
   lower bound and gap (or its proof of infeasibility).  ``--structure`` adds a
   richer structure (a complex zero pair in place of two real zeros, or an extra
   lead) in both posings and reports whether it lowers the gain.

4. ``--five-param [--budget S] [--seed N]``: ``specs/pitch_5param.yaml`` (7777 plants, issue 12 part 5)
   in the default posing, searched coarse-to-fine (``qft.shaping_cuts``; target: a design within 60 s):
   the outcome, the time and the load.
"""

from __future__ import annotations

import os
import sys
import time

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

import qft  # noqa: E402
from qft.shaping import design_controller  # noqa: E402
from qft.spec import parse  # noqa: E402

EQ20_K2 = 0.052


def tracking_spread(report):
    return report.spec("tracking").spread


def run(label, loaded, **kw):
    t = time.perf_counter()
    d = design_controller(*loaded, **kw)
    elapsed = time.perf_counter() - t
    st = d.report.spec("stability")
    sp = tracking_spread(d.report)
    print(f"{label}: K_hf = {d.hf_gain:.6g} in {elapsed:.1f} s ({d.evaluations} shapes, mode {d.mode}, "
          f"margin {d.margin_db:g} dB)")
    print(f"    C(s) = {d.expression}")
    print(f"    dense stability margin {st.worst.margin_db:+.3f} dB at {st.worst.omega:.4g} rad/s; "
          f"dense tracking spread margin {sp.margin_db:+.3f} dB at {sp.omega:.4g} rad/s "
          f"({'passes' if sp.passed else 'FAILS'})")
    return d, elapsed


def literature(argv):
    """The literature set in QFTbx's posing and the dense posing (see the module docstring)."""
    import argparse
    import math

    from qft.autodesign import auto_design
    from qft.errors import DesignNotFoundError, QFTError

    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    try:
        from bench_literature import problems
    except ImportError:
        print("benchmarks/bench_literature.py is missing: no literature problems")
        return 0
    ap = argparse.ArgumentParser()
    ap.add_argument("--literature", nargs="*", default=[])
    ap.add_argument("--budget", type=float, default=25.0, help="s per posing")
    ap.add_argument("--certify", action="store_true")
    ap.add_argument("--certify-budget", type=float, default=30.0)
    ap.add_argument("--structure", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    chosen = [p for p in problems() if not args.literature or p.name in args.literature]
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}; budget {args.budget:g} s "
          "per posing")
    print("| problem | QFTbx gain | qft gain (QFTbx posing) | ratio | time s | dense | dense gain | time s | note |")
    print("|---|---|---|---|---|---|---|---|---|")
    for p in chosen:
        problem, design = qft.load(str(p.spec))
        row = [p.name, f"{p.qftbx_gain:.6g}"]
        notes = []
        t = time.perf_counter()
        gain_qp = None
        try:
            ad = auto_design(problem, design, time_budget_s=args.budget, seed=args.seed, posing="design-frequencies",
                             margin_db=0.0, gain_margin_db=0.0)
            gain_qp = ad.info["hf_gain"]
            row += [f"{gain_qp:.6g}", f"{gain_qp / p.qftbx_gain:.3f}"]
            if ad.info.get("cut_by_budget"):
                notes.append("QFTbx posing cut by budget")
        except (DesignNotFoundError, QFTError) as exc:
            row += ["none", "-"]
            notes.append(f"QFTbx posing: {str(exc)[:300]}")
        row.append(f"{time.perf_counter() - t:.1f}")
        t = time.perf_counter()
        gain_d = None
        try:
            ad = auto_design(problem, design, time_budget_s=args.budget, seed=args.seed, posing="dense")
            t_dense = time.perf_counter() - t
            gain_d = ad.info["hf_gain"]
            rep = qft.check_design(problem, ad.design)          # the full checker, not timed
            row += ["PASS" if rep.passed else "FAIL", f"{gain_d:.6g}"]
            if ad.info.get("cut_by_budget"):
                notes.append("dense cut by budget")
        except (DesignNotFoundError, QFTError) as exc:
            t_dense = time.perf_counter() - t
            row += ["FAIL", "none"]
            notes.append(f"dense: {str(exc)[:300]}")
        row.append(f"{t_dense:.1f}")
        missed = gain_qp is None or gain_qp > 1.02 * p.qftbx_gain or gain_d is None
        structure = design.controller_structure
        if args.certify and missed and structure is not None and len(structure.free) + 1 <= 4:
            from qft.certify.structure import certify_structure

            for posing, m, gm, miss in (("design-frequencies", 0.0, 0.0, gain_qp is None or
                                         gain_qp > 1.02 * p.qftbx_gain), ("dense", 0.2, 0.05, gain_d is None)):
                if not miss:
                    continue
                try:
                    c = certify_structure(problem, design, time_budget_s=args.certify_budget, posing=posing,
                                          margin_db=m, gain_margin_db=gm, seed=args.seed)
                    notes.append(f"certified {posing}: {c.status}, lower bound {c.lower_bound:.6g}"
                                 + ("" if c.upper_bound is None else f", design {c.upper_bound:.6g}"))
                except QFTError as exc:
                    notes.append(f"certified {posing}: {exc}")
        richer = _richer(p.spec, problem) if args.structure else None
        if richer is not None:
            # the same two posings with the richer structure: the design-frequencies posing can be gamed by
            # lightly damped zeros placed at design frequencies, so the dense posing (full check) is the
            # comparison that means something
            label, loaded = richer
            for posing, base, kw in (("design-frequencies", gain_qp, {"margin_db": 0.0, "gain_margin_db": 0.0}),
                                     ("dense", gain_d, {})):
                t = time.perf_counter()
                try:
                    ad = auto_design(*loaded, time_budget_s=args.budget, seed=args.seed, posing=posing, **kw)
                    g = ad.info["hf_gain"]
                    if base is None:
                        verdict = "a design where the original structure found none"
                    else:
                        verdict = ("lowers" if g < base * (1 - 1e-3) else "does not lower") + \
                            f" the gain ({g / base:.3f} x)"
                    notes.append(f"richer structure ({label}), {posing}: {g:.6g}, {verdict} in "
                                 f"{time.perf_counter() - t:.1f} s")
                except (DesignNotFoundError, QFTError) as exc:
                    notes.append(f"richer structure ({label}), {posing}: no design ({str(exc)[:80]})")
        row.append("; ".join(notes).replace("|", "/"))
        print("| " + " | ".join(row) + " |", flush=True)
        _ = math
    return 0


def _richer(spec_path, problem):
    """The spec with a richer controller structure: the first two free real zeros as one complex pair, else an
    extra lead/lag (zero = pole is the identity).  None when the controller is not an element list.

    Two real zeros ``z1, z2`` in ``[lo, hi]`` are the pair ``wn = sqrt(z1 z2)`` in ``[lo, hi]``,
    ``zeta = (z1 + z2)/(2 wn)`` up to ``(lo + hi)/(2 sqrt(lo hi))`` (158 for [0.01, 1000]): with zeta in
    ``[0.05, that]`` the structure contains the original (an earlier zeta range [0.2, 3] did not: QFTbx's
    dcm-AC optimum has zeros 1.67 and 1000, zeta 12.3)."""
    with open(spec_path) as fh:
        data = yaml.safe_load(fh)
    ctrl = data.get("controller")
    if not isinstance(ctrl, list):
        return None
    zeros = [i for i, e in enumerate(ctrl) if isinstance(e, dict) and isinstance(e.get("real_zero"), dict)]
    w = problem.frequencies
    if len(zeros) >= 2:
        lo = min(ctrl[i]["real_zero"]["free"][0] for i in zeros[:2])
        hi = max(ctrl[i]["real_zero"]["free"][1] for i in zeros[:2])
        new = [e for i, e in enumerate(ctrl) if i not in zeros[:2]]
        zeta_hi = (lo + hi) / (2 * (lo * hi) ** 0.5)
        new.insert(zeros[0], {"complex_zero": {"wn": {"free": [lo, hi]}, "zeta": {"free": [0.05, max(zeta_hi, 1.0)]}}})
        label = "two real zeros -> a complex zero pair"
    else:
        band = [float(w.min()) / 10, float(w.max()) * 10]
        new = list(ctrl) + [{"lead_lag": {"zero": {"free": band}, "pole": {"free": band}}}]
        label = "an extra lead/lag"
    data["controller"] = new
    return label, parse(data, source=str(spec_path))


def five_param(argv):
    """``specs/pitch_5param.yaml`` auto design, coarse-to-fine (see the module docstring)."""
    import argparse

    from qft.errors import DesignNotFoundError

    ap = argparse.ArgumentParser()
    ap.add_argument("--five-param", action="store_true")
    ap.add_argument("--budget", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    loaded = qft.load(os.path.join(ROOT, "specs", "pitch_5param.yaml"))
    print(f"load: {os.getloadavg()[0]:.2f}; budget {args.budget:g} s; {loaded[0].plant.n_plants} plants")
    t = time.perf_counter()
    try:
        d = design_controller(*loaded, time_budget_s=args.budget, seed=args.seed)
        print(f"design: K_hf = {d.hf_gain:.6g}, full check {'PASS' if d.report.passed else 'FAIL'}, "
              f"{d.evaluations} shapes, {time.perf_counter() - t:.1f} s (target <= 60 s)")
    except DesignNotFoundError as exc:
        print(f"no design in {time.perf_counter() - t:.1f} s: {exc}")
    print(f"load after: {os.getloadavg()[0]:.2f}")
    return 0


def main():
    if "--literature" in sys.argv:
        return literature(sys.argv[1:])
    if "--five-param" in sys.argv:
        return five_param(sys.argv[1:])
    pitch = qft.load(os.path.join(ROOT, "specs", "pitch_search.yaml"))
    d, el = run("pitch, PIDD^2 + roll-off at 300 rad/s", pitch, time_budget_s=30.0, seed=1)
    wf = pitch[1].realization.wf_rad_s
    eq20 = EQ20_K2 * wf ** 2
    print(f"    eq. 20 with the same roll-off: K_hf = {eq20:.6g}; automatic / eq. 20 = {d.hf_gain / eq20:.3f} "
          f"({100 * (1 - d.hf_gain / eq20):.1f} % lower; target >= 40 %); time {el:.1f} s (target <= 30 s)")
    d10, el10 = run("pitch, the same with a 10 s budget", pitch, time_budget_s=10.0, seed=1)
    print(f"    10 s budget: K_hf {d10.hf_gain:.6g} / 30 s budget {d.hf_gain:.6g} = {d10.hf_gain / d.hf_gain:.5f}; "
          f"wall time {el10:.1f} s (issue 12 target <= 10 s)")
    if "--pitch" in sys.argv:
        return

    ex2 = qft.load(os.path.join(ROOT, "specs", "toolbox_ex2.yaml"))
    a, el_a = run("toolbox ex. 2, design frequencies only", ex2, time_budget_s=60.0, seed=1, dense=False,
                  margin_db=0.0, spec_margin_db=0.0, tracking_share=1.0)
    print(f"    certified 568.4: ratio {a.hf_gain / 568.4:.4f}")
    b, el_b = run("toolbox ex. 2, stability dense, tracking at the design frequencies", ex2, time_budget_s=60.0,
                  seed=1, dense=True, dense_tracking=False, margin_db=0.02, spec_margin_db=0.0, tracking_share=1.0)
    print(f"    certified 1297.9: ratio {b.hf_gain / 1297.9:.4f}; time {el_b:.1f} s (target <= 60 s)")
    c, el_c = run("toolbox ex. 2, dense stability and tracking spread", ex2, time_budget_s=60.0, seed=1,
                  dense=True, margin_db=0.05, spec_margin_db=0.0, tracking_share=1.0)
    print(f"    vs certified 1297.9: ratio {c.hf_gain / 1297.9:.4f}: the dense tracking spread binds above it")

    with open(os.path.join(ROOT, "specs", "toolbox_ex2.yaml")) as fh:
        data = yaml.safe_load(fh)
    data["controller"] = [{"gain": "auto"}, {"complex_zero": {"wn": {"free": [0.1, 100]}, "zeta": {"free": [0.2, 3]}}},
                          {"real_pole": {"free": [0.1, 10000]}}, {"real_pole": {"free": [0.1, 10000]}}]
    cz = parse(data)
    e, el_e = run("toolbox ex. 2, complex zero pair / two real poles, stability dense", cz, time_budget_s=60.0, seed=1,
                  dense=True, dense_tracking=False, margin_db=0.02, spec_margin_db=0.0, tracking_share=1.0)
    print(f"    vs lead-lag {b.hf_gain:.6g}: ratio {e.hf_gain / b.hf_gain:.4f}")


if __name__ == "__main__":
    sys.exit(main())
