"""Benchmark: the engineer's daily loop, cold, against a baseline measured in the same run.

Run from the repository root:  python benchmarks/bench_startup.py [--repeats N]

Prints, in one run (each a median over N fresh processes, so every figure is *cold*: a new
interpreter, every import paid; the OS file cache is warm, as it is at a desk):

- baseline: ``python -c pass`` and ``python -c "import numpy"`` (the floor every command pays);
- ``qft --help``;
- ``qft check specs/pitch.yaml`` (target 0.4 s) and what its imports alone cost;
- ``qft design specs/pitch.yaml --out DIR`` (one combined chart; target 1.5 s) and with
  ``--charts all`` (the per-spec charts too);
- the warm re-check of ``qft check --watch`` (the check in an already running process: target 0.2 s);
- a breakdown of one cold design: imports, templates + bounds, check, charts (rendering and saving).

Ratios are against ``python -c "import numpy"`` of the same run.  Nothing here asserts: tests assert
correctness, this reports speed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PITCH = os.path.join(ROOT, "specs", "pitch.yaml")
QFT = [sys.executable, "-m", "qft_cli.main"]           # the `qft` entry point, without the shim

TARGET_CHECK_S = 0.4
TARGET_DESIGN_S = 1.5
TARGET_WATCH_S = 0.2


#: The environment of every timed process.  Python writes and reuses ``__pycache__`` bytecode by
#: default (and ``pip install`` compiles it), so that is what an engineer's cold start pays; a
#: sandbox that sets ``PYTHONDONTWRITEBYTECODE`` recompiles every qft module on every start
#: (reported separately with ``--no-bytecode``).
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def cold(argv, repeats, cwd=ROOT, ok=(0, 1)):
    """Median wall time (s) of ``argv`` in a fresh process (after one untimed run that fills the bytecode cache).

    A run whose exit code is not in ``ok`` stops the benchmark: a command that fails at once
    would otherwise be timed as a fast one.
    """
    def once():
        r = subprocess.run(argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False, env=ENV)
        if r.returncode not in ok:
            raise SystemExit(f"{' '.join(argv)} exited {r.returncode}: {r.stderr.decode(errors='replace')[-500:]}")

    once()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        once()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def breakdown(out_dir):
    """One design's stages, timed in a fresh process (imports included)."""
    code = f"""
import time, json
t0 = time.perf_counter()
import matplotlib
matplotlib.use("Agg")
import qft
from qft.pipeline import run_design
from qft.plotting import nichols_figures, plot_templates
t1 = time.perf_counter()
problem, design = qft.load({PITCH!r})
run = run_design(problem, design)
t2 = time.perf_counter()
figs = {{"templates": plot_templates(run.templates).figure}}
figs.update(nichols_figures(problem, run.bounds, design.loop(), "combined", run.report))
t3 = time.perf_counter()
for name, fig in figs.items():
    fig.savefig({out_dir!r} + "/" + name + ".png")
t4 = time.perf_counter()
from qft.check import check_problem
t5 = time.perf_counter()
check_problem(problem, design)
t6 = time.perf_counter()
print(json.dumps(dict(imports=t1 - t0, compute=t2 - t1, draw=t3 - t2, save=t4 - t3, warm_check=t6 - t5)))
"""
    import json

    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True, env=ENV)
    return json.loads(out.stdout.strip().splitlines()[-1])


def import_cost(repeats):
    code = ("import qft_cli.main, qft.check, qft.spec")
    return cold([sys.executable, "-c", code], repeats)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-bytecode", action="store_true",
                    help="time with PYTHONDONTWRITEBYTECODE=1 (every qft module compiled at every start)")
    args = ap.parse_args()
    if args.no_bytecode:
        ENV["PYTHONDONTWRITEBYTECODE"] = "1"
    n = args.repeats
    tmp = tempfile.mkdtemp(prefix="qft-bench-")
    try:
        base = cold([sys.executable, "-c", "pass"], n)
        base_np = cold([sys.executable, "-c", "import numpy"], n)
        t_help = cold(QFT + ["--help"], n)
        t_imports = import_cost(n)
        t_check = cold(QFT + ["check", PITCH], n)
        t_design = cold(QFT + ["design", PITCH, "--out", os.path.join(tmp, "d")], n)
        t_design_all = cold(QFT + ["design", PITCH, "--out", os.path.join(tmp, "a"), "--charts", "all"], max(1, n // 2))
        os.makedirs(os.path.join(tmp, "b"), exist_ok=True)
        parts = [breakdown(os.path.join(tmp, "b")) for _ in range(max(1, n // 2))]
        part = {k: statistics.median(p[k] for p in parts) for k in parts[0]}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    def row(name, t, target=None):
        tgt = "" if target is None else f"   target {target:.2f} s: {'met' if t <= target else 'NOT met'} " \
                                        f"(x{t / target:.2f})"
        print(f"{name:<48} {t:7.3f} s   x{t / base_np:5.2f} of 'import numpy'{tgt}")

    cache = "no bytecode cache (every module compiled)" if args.no_bytecode else "bytecode cached, as after pip install"
    print(f"cold, median of {n} fresh processes, {cache} (2-core machine figures in the README)")
    row("python -c pass", base)
    row("python -c 'import numpy'  (baseline)", base_np)
    row("qft --help", t_help)
    row("imports of qft check (qft_cli.main, qft.check)", t_imports)
    row("qft check specs/pitch.yaml", t_check, TARGET_CHECK_S)
    row("qft design specs/pitch.yaml --out DIR", t_design, TARGET_DESIGN_S)
    row("qft design ... --charts all", t_design_all)
    row("warm re-check (qft check --watch, one save)", part["warm_check"], TARGET_WATCH_S)
    print("one cold design, by stage: " + ", ".join(f"{k} {v:.3f} s" for k, v in part.items() if k != "warm_check"))


if __name__ == "__main__":
    main()
