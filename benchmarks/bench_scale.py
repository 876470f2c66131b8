"""Benchmark: templates, bounds and the check at 37 ... 10^4 plants, against the naive paths.

Run from the repository root:  python benchmarks/bench_scale.py [--quick] [--baseline]

The pitch problem (specs/pitch_handshaped.yaml: its plant, specs and design)
with the parameter grid refined to n x n points (+ the nominal): 37, 401,
2501 and 10001 plants; then specs/pitch_5param.yaml (7777 plants, five
parameters; a search spec, checked with the hand-shaped design's loop).  Each size runs in a fresh subprocess, which reports its peak
resident memory.  Columns (s):

- templates: ``compute_templates``;
- bounds: ``compute_bounds`` (all specs, 1 deg), pruned (the default);
- bounds naive: ``compute_bounds(prune=False)``, every plant at every phase,
  the baseline measured in the same run (checked identical);
- dense: the checker's own work without the whole-axis certificate -- the
  dense grid of every spec with its refinement, stability of every plant and
  the design-frequency rows (``check_design(whole_axis=False)`` with the
  report's ``admissible_gain`` guidance field timed apart, see ``guidance``);
- dense naive: the same with the per-plant paths (expression evaluation of
  every plant on the whole grid and its refinement, per-plant rational forms
  and roots with the exact Fraction count), up to 2501 plants;
- guidance: ``qft.guidance.admissible_gain`` (the report's exact admissible
  gain set, part of every ``check_design``: every plant's stabilizing pieces in
  one batched eigenvalue call);
- guidance naive: the previous path of the same set (one family test between
  consecutive crossing gains of all plants, ``_stabilizing_gains_reference``),
  up to 401 plants, checked equal;
- axis: the certified whole-axis check (``qft.certify.axis.certify_whole_axis``:
  the error-bounded float screen, Sturm for the rest);
- axis exact: the same with every test by Sturm (``SCREEN_MIN_PLANTS`` raised),
  up to 401 plants, checked to give the same verdicts;
- full check: ``check_design`` with everything (dense, whole axis, guidance).

Then a second table: specs/pitch_5param.yaml with the richer controller that passes it (three zeros,
a second-order lead and a real pole: ``RICH`` below), as ``qft check`` runs it: the realized loop (the
spec's double-pole roll-off) and the ideal, improper one (which fails the dense tracking spread).
Columns: the spec's load (with the plant validation), the old validation (the per-plant rational walk
over every plant, the previous path, same run), and per loop the dense part
(``check_design(whole_axis=False)``), the whole-axis certificate and the full ``check_design``; with
``--baseline`` also the whole-axis certificate of the session-19 module (``git show
caa97d6:qft/certify/axis.py``, the previous path: about a minute for the ideal loop at load 1, whose
float screen proved none of its tests), checked to give the same verdicts.

The machine's ``uptime`` load is printed before and after the table.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CHILD = r'''
import dataclasses, json, resource, sys, time
import numpy as np
sys.path.insert(0, ROOT)
import qft
import qft.check as qc
import qft.routh as rt
from qft.plant import Plant

path, points, naive_check, axis = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1", sys.argv[4] == "1"
problem, design = qft.load(path)
if design.controller is None:
    # a search spec (gain: auto): check it with the hand-shaped pitch design's loop instead
    design = qft.load(ROOT + "/specs/pitch_handshaped.yaml")[1]
if points:
    params = tuple(dataclasses.replace(q, points=points) for q in problem.plant.parameters)
    problem = dataclasses.replace(problem, plant=Plant.from_parameters(problem.plant.expression, params))
out = {"plants": problem.plant.n_plants}

def clock(fn, repeat=1):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter(); r = fn(); best = min(best, time.perf_counter() - t)
    return best, r

qft.compute_bounds(problem, 5.0)                                    # imports, warm-up
small = problem.plant.n_plants < 100
out["templates"], tpl = clock(lambda: qft.compute_templates(problem), 21 if small else 3)
out["bounds"], b1 = clock(lambda: qft.compute_bounds(problem, 1.0, templates=tpl), 21 if small else 1)
out["bounds_naive"], b0 = clock(lambda: qft.compute_bounds(problem, 1.0, templates=tpl, prune=False),
                                11 if small else 1)
same = b0.lo_db.size == b1.lo_db.size and all(np.array_equal(getattr(b0, f), getattr(b1, f))
                                              for f in ("label_index", "omega_index", "phase_index"))
for f in ("lo_db", "hi_db"):
    x, y = getattr(b0, f), getattr(b1, f)
    same = same and bool(np.all((x == y) | (np.abs(x - y) < 1e-9)))
out["bounds_identical"] = bool(same)
out["rss_after_bounds_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
if design.controller is not None:
    loop = design.loop()
    guidance = qc.admissible_gain
    spent = []
    def timed(*a):
        t = time.perf_counter(); r = guidance(*a); spent.append(time.perf_counter() - t); return r
    def dense_only(*a):
        spent.append(0.0); return None
    qc.admissible_gain = dense_only
    qc.check_design(problem, loop, whole_axis=False)                 # warm-up
    t, rep = clock(lambda: qc.check_design(problem, loop, whole_axis=False))
    out["dense"], out["passed"] = t, bool(rep.passed)
    if naive_check:
        qc.FAST_DENSE_MIN_PLANTS, rt.BATCH_STABILITY_MIN = 10 ** 9, 10 ** 9
        t, rep0 = clock(lambda: qc.check_design(problem, loop, whole_axis=False))
        out["dense_naive"], out["same_verdict"] = t, bool(rep0.passed == rep.passed)
        qc.FAST_DENSE_MIN_PLANTS, rt.BATCH_STABILITY_MIN = 256, 64
    t = time.perf_counter(); g = guidance(problem, loop); out["guidance"] = time.perf_counter() - t
    if problem.plant.n_plants <= 401:
        import qft.guidance as gd
        t = time.perf_counter()
        plants = [problem.plant.rational(i) for i in range(problem.plant.n_plants)]
        ref = gd.intersect_intervals(gd.design_frequency_gains(problem, loop),
                                     gd._stabilizing_gains_reference(plants, loop.controller.rational()))
        out["guidance_naive"] = time.perf_counter() - t
        out["guidance_same"] = len(ref) == len(g.intervals) and all(
            abs(a - b) <= 1e-9 * max(abs(a), abs(b)) or a == b for x, y in zip(ref, g.intervals) for a, b in zip(x, y))
    qc.admissible_gain = guidance
    import qft.certify.axis as ax
    t = time.perf_counter()
    v = ax.certify_whole_axis(problem, loop, max_spread_pairs=qc.CHECK_SPREAD_PAIRS)
    out["axis"], out["axis_passed"] = time.perf_counter() - t, bool(all(x.passed for x in v))
    out["rss_after_axis_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if axis:
        ax.SCREEN_MIN_PLANTS, keep = 10 ** 9, ax.SCREEN_MIN_PLANTS
        t = time.perf_counter()
        v0 = ax.certify_whole_axis(problem, loop, max_spread_pairs=qc.CHECK_SPREAD_PAIRS)
        out["axis_exact"] = time.perf_counter() - t
        ax.SCREEN_MIN_PLANTS = keep
        out["axis_same"] = all((a.passed, a.equality) == (b.passed, b.equality) for a, b in zip(v, v0))
    t = time.perf_counter(); rep = qc.check_design(problem, loop); out["full_check"] = time.perf_counter() - t
    out["full_passed"] = bool(rep.passed)
out["rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(out))
'''


RICH = ("0.5986*(s/10.332+1)*(s/2.1596+1)*(s/0.92396+1)/s*(s^2/453.44^2 + 2*5.569*s/453.44 + 1)"
        "/(s^2/453.44^2 + 2*0.457*s/453.44 + 1)/(s/93.006+1)")

CHILD_RICH = r"""
import importlib.util, json, subprocess, sys, time
sys.path.insert(0, ROOT)
import qft
import qft.check as qc
import qft.certify.axis as ax
import qft.expr as qe

path, controller, baseline = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
out = {}
t = time.perf_counter(); problem, design = qft.load(path); out["load"] = time.perf_counter() - t
plant = problem.plant
qe._RATIONAL_CACHE.clear()
t = time.perf_counter()
for i in range(plant.n_plants):
    plant.rational(i)
out["validate_old"] = time.perf_counter() - t
design = design.with_filters(controller=controller)
old = None
if baseline:
    src = subprocess.run(["git", "show", "caa97d6:qft/certify/axis.py"], capture_output=True, text=True, cwd=ROOT,
                         check=True).stdout
    spec = importlib.util.spec_from_loader("qft.certify._axis_s19", loader=None)
    old = importlib.util.module_from_spec(spec)
    old.__package__ = "qft.certify"
    sys.modules[spec.name] = old
    exec(compile(src, "axis_s19.py", "exec"), old.__dict__)
qc.check_design(problem, design.loop(), whole_axis=False)              # warm-up
for name, loop in (("realized", design.loop()), ("ideal", design.ideal_loop())):
    r = {}
    t = time.perf_counter(); rep = qc.check_design(problem, loop, whole_axis=False); r["dense"] = time.perf_counter() - t
    r["dense_passed"] = bool(rep.passed)
    t = time.perf_counter()
    v = ax.certify_whole_axis(problem, loop, max_spread_pairs=qc.CHECK_SPREAD_PAIRS)
    r["axis"] = time.perf_counter() - t
    r["axis"] , r["axis_verdicts"] = r["axis"], [(x.label, x.passed, x.certified) for x in v]
    if old is not None:
        t = time.perf_counter()
        v0 = old.certify_whole_axis(problem, loop, max_spread_pairs=qc.CHECK_SPREAD_PAIRS)
        r["axis_old"] = time.perf_counter() - t
        r["axis_same"] = all((a.passed, a.equality, a.certified, a.worst_plant) == (b.passed, b.equality, b.certified,
                                                                                   b.worst_plant)
                             for a, b in zip(v, v0))
    t = time.perf_counter(); rep = qc.check_design(problem, loop); r["full"] = time.perf_counter() - t
    r["passed"] = bool(rep.passed)
    out[name] = r
print(json.dumps(out))
"""


def run_rich(baseline):
    code = "ROOT = " + repr(ROOT) + "\n" + CHILD_RICH
    res = subprocess.run([sys.executable, "-c", code, os.path.join(ROOT, "specs", "pitch_5param.yaml"), RICH,
                          str(int(baseline))], capture_output=True, text=True, cwd=ROOT, check=False)
    if res.returncode != 0:
        return {"error": res.stderr.strip().splitlines()[-1] if res.stderr.strip() else f"exit {res.returncode}"}
    return json.loads(res.stdout.strip().splitlines()[-1])


def run(path, points, naive_check, axis):
    code = "ROOT = " + repr(ROOT) + "\n" + CHILD
    res = subprocess.run([sys.executable, "-c", code, path, str(points), str(int(naive_check)), str(int(axis))],
                         capture_output=True, text=True, cwd=ROOT, check=False)
    if res.returncode != 0:
        return {"error": res.stderr.strip().splitlines()[-1] if res.stderr.strip() else f"exit {res.returncode}"}
    return json.loads(res.stdout.strip().splitlines()[-1])


def fmt(x):
    if x is None:
        return "-"
    return f"{x * 1e3:.1f} ms" if x < 1 else f"{x:.2f} s"


def load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def main():
    quick = "--quick" in sys.argv
    print("uptime before:", load())
    gate = os.path.join(ROOT, "specs", "pitch_handshaped.yaml")
    cases = [(gate, 6), (gate, 20), (gate, 50), (gate, 100)]
    if quick:
        cases = cases[:3]
    rows = []
    for path, pts in cases:
        rows.append(("pitch", run(path, pts, naive_check=pts <= 50, axis=pts <= 20)))
    rows.append(("pitch_5param", run(os.path.join(ROOT, "specs", "pitch_5param.yaml"), 0, False, False)))
    head = ("| problem | plants | templates | bounds | bounds naive | ratio | identical | dense check | "
            "dense naive | ratio | guidance | guidance naive | same | whole axis | axis exact | same | full check | "
            "peak RSS |")
    print(head)
    print("|" + "---|" * (head.count("|") - 1))

    def ratio(a, b):
        return "-" if a is None or b is None else f"{b / a:.1f} x"

    for name, r in rows:
        if "error" in r:
            print(f"| {name} | error: {r['error']} |")
            continue
        print(f"| {name} | {r['plants']} | {fmt(r['templates'])} | {fmt(r['bounds'])} | {fmt(r['bounds_naive'])} | "
              f"{ratio(r['bounds'], r['bounds_naive'])} | {r['bounds_identical']} | {fmt(r.get('dense'))} | "
              f"{fmt(r.get('dense_naive'))} | {ratio(r.get('dense'), r.get('dense_naive'))} | "
              f"{fmt(r.get('guidance'))} | {fmt(r.get('guidance_naive'))} | {r.get('guidance_same', '-')} | "
              f"{fmt(r.get('axis'))} | {fmt(r.get('axis_exact'))} | {r.get('axis_same', '-')} | "
              f"{fmt(r.get('full_check'))} | {r['rss_mb']:.0f} MB |")
    print("targets: bounds 37 plants <= 10 ms, 2501 <= 0.3 s, 10001 <= 1 s; dense check 10^4 <= 1 s; "
          "whole axis 10^4 <= 3 s; guidance at 10^4 about 1 s; peak memory 10^4 <= 1 GB")
    print("uptime between:", load())
    r = run_rich("--baseline" in sys.argv)
    print()
    print("pitch_5param (7777 plants) with the richer controller C = " + RICH)
    if "error" in r:
        print(f"error: {r['error']}")
    else:
        print(f"spec load with validation {fmt(r['load'])}; the old validation (per-plant walk) alone "
              f"{fmt(r['validate_old'])}")
        print("| loop | dense check | dense verdict | whole axis | whole axis (session 19) | same | full check_design | "
              "verdict |")
        print("|---|---|---|---|---|---|---|---|")
        for name in ("realized", "ideal"):
            x = r[name]
            print(f"| {name} | {fmt(x['dense'])} | {'PASS' if x['dense_passed'] else 'FAIL'} | {fmt(x['axis'])} | "
                  f"{fmt(x.get('axis_old'))} | {x.get('axis_same', '-')} | {fmt(x['full'])} | "
                  f"{'PASS' if x['passed'] else 'FAIL'} |")
        print("(qft check runs both loops: the realized one's verdict is the design's, the ideal one's the "
              "roll-off cost)")
    print("uptime after:", load())


if __name__ == "__main__":
    main()
