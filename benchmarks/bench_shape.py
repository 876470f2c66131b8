"""Benchmark: server time of the ``qft shape`` page for the pitch problem.

Run from the repository root:  python benchmarks/bench_shape.py

Prints, in one run (median and worst of repeats), the server time of
- an edit on the page: the model edit, the loop, the guidance (margins,
  needed dB, admissible gain band, stability of every plant, high-frequency
  gain) and every widget and plot source updated (``ShapePage.edit`` on a Bokeh
  document, the websocket excluded): target <= 50 ms;
- the same without Bokeh (``ShapeModel`` edit + ``view``);
- the dense check button (``check_design(..., whole_axis=False)``): target <= 150 ms; the page counts
  the closed loops' stability exactly once the user pauses after an edit (``ShapeModel.exact_stability``),
  so the button usually finds it done; the figure right after an edit includes it;
- the secondary panes drawn on the next tick (prefilter |F T| envelopes, step responses);
- opening the page (model, bounds once, the document built);
with the baseline of the same run: what ``qft check`` computes (``check_problem``, dense grid and
whole-axis certificate), and each figure as a ratio to it.
"""

from __future__ import annotations

import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from bokeh.document import Document  # noqa: E402

from qft.check import check_problem  # noqa: E402
from qft.shape.app import build_document  # noqa: E402
from qft.shape.model import CONTROLLER, ShapeModel  # noqa: E402

SPEC = os.path.join(ROOT, "specs", "pitch.yaml")
TARGET_EDIT_MS = 50.0
TARGET_DENSE_MS = 150.0


def times(fn, repeats):
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(1e3 * (time.perf_counter() - t))
    return statistics.median(out), max(out)


def main(repeats=30):
    model = ShapeModel.from_spec(SPEC)
    t_check = times(lambda: check_problem(model.problem, model.state.design()), 5)

    t0 = time.perf_counter()
    page = build_document(Document(), lambda: ShapeModel.from_spec(SPEC))
    t_open = 1e3 * (time.perf_counter() - t0)
    page.doc = Document()            # secondary panes go to the next tick, as on the server: not timed here
    m = page.model
    gains = iter([2.6 * (1 + 0.001 * k) for k in range(1, 2 * repeats + 2)])
    zeros = iter([4.0 + 0.01 * k for k in range(1, 10 * repeats)])

    t_gain = times(lambda: page.edit("gain", lambda: m.set_field(CONTROLLER, 0, "k", repr(next(gains)))), repeats)
    t_zero = times(lambda: page.edit("zero", lambda: m.set_field(CONTROLLER, 3, "w", repr(next(zeros)))), repeats)
    t_add = times(lambda: (page.edit("add", lambda: m.add_element(CONTROLLER, "real_zero"), True),
                           page.edit("undo", m.undo, True)), repeats // 3)
    bare = ShapeModel(model.problem, model.base_design, source=SPEC, bounds=model.bounds)
    t_model = times(lambda: (bare.set_field(CONTROLLER, 3, "w", repr(next(zeros))), bare.view()), repeats)
    t_dense = times(page.run_dense_check, 10)      # the same state: its exact stability count known (as after a pause)
    t_cold = times(lambda: (m.set_field(CONTROLLER, 3, "w", repr(next(zeros))), page.run_dense_check()), 10)
    page.tabs.active = 3
    t_pref = times(page._draw_prefilter, 5)
    t_step = times(page._draw_step, 5)
    page.tabs.active = 0

    rows = [
        ("edit the gain (page: model, guidance, widgets, plots)", t_gain, TARGET_EDIT_MS),
        ("edit a zero's corner (page)", t_zero, TARGET_EDIT_MS),
        ("add a real zero, then undo it (page, two edits, rows relabelled)", t_add, 2 * TARGET_EDIT_MS),
        ("edit a zero + view, model only (no Bokeh)", t_model, TARGET_EDIT_MS),
        ("dense check button (stability counted while idle)", t_dense, TARGET_DENSE_MS),
        ("an edit, then at once the dense check (stability counted in it)", t_cold, TARGET_DENSE_MS + TARGET_EDIT_MS),
        ("prefilter pane |F T| envelopes (next tick)", t_pref, None),
        ("step pane, 37 step responses (next tick)", t_step, None),
        ("open the page (model, bounds, document)", (t_open, t_open), None),
        ("baseline: qft check computation (check_problem)", (t_check[0], t_check[0]), None),
    ]
    print(f"qft shape, specs/pitch.yaml (37 plants, 10 design frequencies), {os.cpu_count()} cores, "
          f"median and worst of {repeats} edits")
    print(f"{'what':<64} {'median ms':>10} {'worst ms':>9} {'x check':>8}  target")
    for name, (med, worst), target in rows:
        verdict = "" if target is None else f"<= {target:g} ms {'met' if med <= target else 'MISSED'}"
        print(f"{name:<64} {med:10.1f} {worst:9.1f} {med / t_check[0]:8.3f}  {verdict}")


if __name__ == "__main__":
    main()
