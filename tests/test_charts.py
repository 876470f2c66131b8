"""Charts inspected through their artists: bounds are lines, labels do not overlap, failing points are marked."""

import itertools
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import SPECS

import qft
from qft.chartgeom import PALETTE, bound_polylines, clipped_bounds, default_view, label_anchors, m_circles

PITCH = os.path.join(SPECS, "pitch.yaml")
GATE = os.path.join(SPECS, "pitch_handshaped.yaml")


@pytest.fixture(scope="module")
def pitch():
    problem, design = qft.load(PITCH)
    return problem, design, qft.compute_bounds(problem, phase_step_deg=2.0)


def _texts(ax, gid):
    return [t for t in ax.texts if t.get_gid() == gid]


def test_bounds_are_connected_lines_solid_above_dashed_below(pitch):
    from qft.plotting import plot_nichols

    problem, design, b = pitch
    ax = plot_nichols(problem, b, design)
    above = [ln for ln in ax.get_lines() if ln.get_gid() == "bound-above"]
    below = [ln for ln in ax.get_lines() if ln.get_gid() == "bound-below"]
    assert above and below
    assert all(ln.get_linestyle() == "-" for ln in above) and all(ln.get_linestyle() == "--" for ln in below)
    assert all(len(ln.get_xdata()) >= 2 and ln.get_marker() in ("None", None, "") for ln in above + below)
    # no shading on the combined chart
    assert not [c for c in ax.collections if c.get_gid() == "forbidden-shade"]
    # ten frequencies, ten distinct palette colours
    colours = {ln.get_color() for ln in above + below}
    assert colours <= set(PALETTE) and len(colours) == 10


def test_polylines_trace_the_exact_edges(pitch):
    # every vertex of a polyline is an end of a forbidden interval at that phase (or a closing segment's end)
    _, _, b = pitch
    ph, lo, hi = b.select("all", 5)
    lines = bound_polylines(ph, lo, hi, 5)
    ends = {(float(p), float(x)) for p, x in zip(ph, lo) if np.isfinite(x)} | \
        {(float(p), float(x)) for p, x in zip(ph, hi) if np.isfinite(x)}
    for line in lines:
        for p, m in zip(line.phase_deg, line.mag_db):
            assert (float(p), float(m)) in ends
    # every finite edge is on some polyline (nothing dropped)
    on = {(float(p), float(m)) for line in lines for p, m in zip(line.phase_deg, line.mag_db)}
    assert len(ends - on) <= 0.02 * len(ends)


def test_labels_do_not_overlap_in_the_rendered_chart(pitch):
    from qft.plotting import plot_nichols

    problem, design, b = pitch
    for label in ("all", "stability", "tracking"):
        ax = plot_nichols(problem, b, design, label=label)
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        canvas = FigureCanvasAgg(ax.figure)
        canvas.draw()
        r = canvas.get_renderer()
        from matplotlib.text import Text

        # the text boxes themselves (an Annotation's own extent includes its leader line)
        boxes = [Text.get_window_extent(t, r) for t in _texts(ax, "bound-label") + _texts(ax, "bound-clipped")]
        assert len(boxes) >= 5
        for a, c in itertools.combinations(boxes, 2):
            assert not a.overlaps(c), label


def test_failing_point_is_ringed_with_its_needed_db(pitch):
    from qft.plotting import plot_nichols

    problem, design, b = pitch
    ax = plot_nichols(problem, b, design)
    rings = [ln for ln in ax.get_lines() if ln.get_gid() == "fail-ring"]
    assert len(rings) == 1 and rings[0].get_markeredgecolor() == "red"
    L0 = design.loop().controller_response(np.array([20.0]))[0] * problem.plant.freqresp(np.array([20.0]))[0, 0]
    assert rings[0].get_ydata()[0] == pytest.approx(20 * np.log10(abs(L0)), abs=1e-9)
    assert [t.get_text() for t in _texts(ax, "fail-needed")] == ["+3.61 dB"]
    # omega beside every loop marker in view, and the title names spec, controller and verdict
    assert {t.get_text() for t in _texts(ax, "loop-omega")} >= {"5", "10", "20", "50", "100", "200", "400"}
    title = ax.get_title()
    assert "all specs" in title and "FAIL" in title and "C(s) = 0.052" in title


def test_default_view_frames_the_crossover_and_marks_clipped_bounds(pitch):
    from qft.plotting import plot_nichols

    problem, design, b = pitch
    ax = plot_nichols(problem, b, design)
    lo, hi = ax.get_ylim()
    assert -45 <= lo < -20 and 20 < hi <= 50           # not -30 ... 175 dB
    clipped = {t.get_text().split()[0] for t in _texts(ax, "bound-clipped")}
    assert {"0.01", "0.06"} <= clipped                   # the low-frequency bounds, marked at the top edge
    ax = plot_nichols(problem, b, design, ylim=(-60.0, 180.0), xlim=(-270.0, -90.0))
    assert ax.get_ylim() == (-60.0, 180.0) and ax.get_xlim() == (-270.0, -90.0)


def test_m_circles_are_labelled_and_exact():
    # |T| = M on the contour: T = L/(1+L) evaluated back from the drawn points
    for c in m_circles([6.0, 1.0, -3.0]):
        for ph, mag in c.branches:
            L = 10 ** (mag / 20) * np.exp(1j * np.radians(ph))
            assert np.allclose(20 * np.log10(np.abs(L / (1 + L))), c.m_db, atol=1e-9)
    from qft.plotting import plot_nichols

    problem, design = qft.load(GATE)
    ax = plot_nichols(problem, qft.compute_bounds(problem, 5.0), design)
    assert any(t.get_text() == "|T| 6 dB" for t in _texts(ax, "m-circle-label"))


def test_label_anchors_and_view_helpers():
    from qft.chartgeom import Polyline

    lines = [Polyline(j, "above", np.array([-200.0, -160.0]), np.array([5.0 + 0.1 * j] * 2)) for j in range(6)]
    anchors = label_anchors(lines, [str(j) for j in range(6)], (-360.0, 0.0), (-20.0, 20.0))
    boxes = [a.box(360 / 110, 40 / 42) for a in anchors]
    assert len(anchors) == 6
    for a, c in itertools.combinations(boxes, 2):
        assert not (a[0] < c[2] and c[0] < a[2] and a[1] < c[3] and c[1] < a[3])
    assert default_view([-180.0], [100.0])[1][1] <= 50     # a loop point far above is clipped to +-30 dB
    assert clipped_bounds([Polyline(0, "below", np.array([-1.0, 0.0]), np.array([-90.0, -80.0]))],
                          (-20.0, 20.0))[0].edge == "bottom"


def test_templates_chart_has_outlines_labels_and_hollow_nominal():
    from qft.plotting import plot_templates

    problem, _ = qft.load(PITCH)
    ax = plot_templates(qft.compute_templates(problem))
    assert len([ln for ln in ax.get_lines() if ln.get_gid() == "template-outline"]) == 10
    nominal = [ln for ln in ax.get_lines() if ln.get_gid() == "nominal"]
    assert len(nominal) == 10 and all(ln.get_markerfacecolor() == "none" for ln in nominal)
    assert sorted(t.get_text() for t in _texts(ax, "omega-label")) == sorted(
        f"{w:g}" for w in problem.frequencies)


def test_time_charts_mark_the_worst_excursion(tmp_path):
    from conftest import write_spec

    from qft.plotting import time_figures
    from qft.timedomain import time_validation

    def mutate(d):
        for p in d["plant"]["parameters"].values():
            p["points"] = 2
    problem, design = qft.load(write_spec(tmp_path, mutate))
    tv = time_validation(problem, design, points=400)
    fig = time_figures(tv)["step_envelope"]
    ax = fig.axes[0]
    ring = [ln for ln in ax.get_lines() if ln.get_gid() == "worst-excursion"]
    assert len(ring) == 1 and ring[0].get_xdata()[0] == pytest.approx(tv.at_time_s, rel=0.05)
    assert all(a.get_xlabel() == "time (s)" and "(" in a.get_ylabel() for a in fig.axes)


def test_chart_geometry_does_not_import_matplotlib():
    code = ("import sys, qft.chartgeom, qft.guidance\n"
            "print(sorted(m for m in ('matplotlib', 'control') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_import_qft_is_light():
    code = ("import sys, qft\nproblem, design = qft.load('specs/pitch.yaml')\n"
            "print(sorted(m for m in ('matplotlib', 'control') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=os.path.dirname(SPECS))
    assert out.stdout.strip() == "[]"
