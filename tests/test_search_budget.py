"""The search's budget and its exact graded measure (issue 11): the forbidden depth, the interruptible check,
the budget honoured on a tiny budget (generous tolerance: not a timing target), reproducibility in the dense posing.

Oracles: hand-computed forbidden intervals; the in-process check (the interruptible one must give the same
report); the LEAD problem of ``test_search.py`` (least ``K/z`` = 0.01 at ``z = 100``).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from conftest import LEAD

import qft
from qft.check import check_design
from qft.loop import ContinuousLoop
from qft.shaping import _check_before, _forbidden_depth_db, admissible_gains, design_controller
from qft.spec import parse


def test_forbidden_depth_by_hand():
    # (0, 10) and (5, inf) cover every gain; in (5, 10) the depth is min(log(k/5), log(10/k)) of the deeper
    # one, least at k = sqrt(50): log(sqrt(2)) = 3.0103 dB; outside (5, 10) it is larger
    assert _forbidden_depth_db(np.array([0.0, 5.0]), np.array([10.0, np.inf])) == \
        pytest.approx(20 * math.log10(math.sqrt(2)), abs=1e-6)
    assert _forbidden_depth_db(np.array([1.0]), np.array([100.0])) == 0.0          # gains outside are free
    assert _forbidden_depth_db(np.array([0.0]), np.array([np.inf])) == math.inf     # nothing to grade
    # three overlapping intervals: the middle crossing of (0, 4) and (2, 8) is at sqrt(8): log(sqrt 2) deep in
    # each, but (1, 100) forbids it by log(sqrt 8) more: the least worst is where (2, 8) and (1, 100)... brute force
    lo, hi = np.array([0.0, 2.0, 1.0]), np.array([4.0, 8.0, 100.0])
    ks = np.exp(np.linspace(math.log(1e-3), math.log(1e4), 200001))
    with np.errstate(divide="ignore"):
        d = np.maximum(np.minimum(np.log(ks[:, None] / lo[None]), np.log(hi[None] / ks[:, None])), 0).max(axis=1)
    assert _forbidden_depth_db(lo, hi) == pytest.approx(20 / math.log(10) * d.min(), abs=1e-4)


def test_the_depth_is_zero_exactly_when_a_gain_is_admissible():
    problem, design = parse(LEAD)
    st = design.controller_structure
    for z, expect_free in ((100.0, True),):
        depth: list = []
        pieces = admissible_gains(problem, st.expression((z,), 1.0), 0.0, dense=False, depth=depth)
        assert bool(pieces) == expect_free and (depth[0] == 0.0) == expect_free
    # a ceiling below the least admissible gain (K ~ 1): forbidden, graded by how far the ceiling is
    depth = []
    assert admissible_gains(problem, st.expression((100.0,), 1.0), 0.0, dense=False, gain_range=(1e-3, 0.5),
                            depth=depth) == []
    deeper: list = []
    admissible_gains(problem, st.expression((100.0,), 1.0), 0.0, dense=False, gain_range=(1e-3, 0.25), depth=deeper)
    assert 0 < depth[0] < deeper[0] < math.inf


def test_the_interruptible_check_gives_the_same_report_or_none_past_its_deadline():
    problem, design = qft.load("specs/pitch_auto.yaml")
    loop = design.loop()
    here = check_design(problem, loop, 400)
    there = _check_before(problem, loop, 400, time.perf_counter() + 120.0)
    assert there.passed == here.passed
    assert [s.worst.margin_db for s in there.specs] == [s.worst.margin_db for s in here.specs]
    t = time.perf_counter()
    assert _check_before(problem, loop, 400, t + 0.002) is None
    assert time.perf_counter() - t < 1.0                      # abandoned, not waited for
    assert _check_before(problem, ContinuousLoop(design.realized_controller), 400, t - 1.0) is None


def test_a_tiny_budget_is_honoured_and_the_dense_posing_is_reproducible():
    problem, design = qft.load("benchmarks/literature/toolbox-2.yaml")
    budget = 2.0
    t = time.perf_counter()
    try:
        design_controller(problem, design, time_budget_s=budget, seed=0, posing="dense")
    except qft.errors.DesignNotFoundError as exc:
        assert "time budget" in str(exc)
    # the allowed overrun is max(2 %, 0.5 s); the tolerance here is generous (a loaded CI machine)
    assert time.perf_counter() - t < budget + 0.5 + 2.0
    problem, design = parse(LEAD)
    runs = [design_controller(problem, design, time_budget_s=20.0, seed=3, posing="dense") for _ in range(2)]
    assert not runs[0].cut_by_budget and runs[0].report.passed
    assert runs[0].free_values == runs[1].free_values and runs[0].gain == runs[1].gain
