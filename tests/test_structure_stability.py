"""Zero exclusion (qft.certify.structure_stability) and the whole-axis claim of the certified structure search.

Oracles: the roots of sampled members of an interval family (numpy's eigenvalue roots: a member
proved unstable must have a root with a positive real part); ``check_design`` at random points of
boxes the prover discards (each must fail); the hand-solved resonance of ``L = k/(s (1 + s/p))``:
``wn = sqrt(k p)``, ``zeta = sqrt(p/k)/2``, so with ``|S(j1)| <= 0.01`` (``k >= ~100``) and
``p <= 50``, ``|T|`` peaks above 1.2 near ``wn >= 70`` rad/s, beyond the checker's dense grid (0.1 to
10 rad/s): only the rows beyond the grid (``whole_axis_decades``) prove that no controller meets
the specs, and the checker's whole-axis certificate refutes every sampled one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import qft.certify.structure as structure_mod
from qft.certify.structure import _routh_unstable, box_excluded, certify_structure
from qft.certify.structure_stability import zero_exclusion_unstable
from qft.check import check_design
from qft.loop import ContinuousLoop
from qft.spec import parse


def _point(c):
    return _routh_unstable(c, c)


def _family(rng, degree, unstable):
    """Descending coefficients of a random real polynomial (a right-half-plane root when ``unstable``), +- a width."""
    roots = []
    while len(roots) < degree:
        re, im = -10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-1, 1)
        if len(roots) + 2 <= degree and rng.random() < 0.5:
            roots += [complex(re, im), complex(re, -im)]
        else:
            roots.append(complex(re, 0.0))
    if unstable:
        roots[-1] = complex(10 ** rng.uniform(-1, 0.5), 0.0)          # one real root in the right half plane
    c = np.real(np.poly(roots)) * 10 ** rng.uniform(-2, 2)
    rel = 10 ** rng.uniform(-4, -0.7)
    return c - rel * np.abs(c), c + rel * np.abs(c)


def test_zero_exclusion_claims_only_families_whose_sampled_members_are_all_unstable():
    rng = np.random.default_rng(3)
    proved = refused_stable = 0
    for trial in range(300):
        lo, hi = _family(rng, int(rng.integers(2, 7)), unstable=trial % 3 != 0)
        if not zero_exclusion_unstable(lo, hi, _point):
            continue
        proved += 1
        members = [lo + rng.random(lo.size) * (hi - lo) for _ in range(40)]
        members += [np.where(rng.random(lo.size) < 0.5, lo, hi) for _ in range(20)]     # vertices
        for c in members:
            r = np.roots(c)
            assert np.max(r.real) > 1e-9 * max(1.0, float(np.max(np.abs(r)))), (lo, hi, c)
    assert proved >= 60                       # the test is exercised (most unstable families are proved)
    # a family holding a Hurwitz polynomial is never claimed
    for _ in range(100):
        lo, hi = _family(rng, int(rng.integers(2, 7)), unstable=False)
        refused_stable += not zero_exclusion_unstable(lo, hi, _point)
    assert refused_stable == 100


def test_zero_exclusion_needs_a_fixed_degree_and_no_root_at_zero():
    # (s - 1)(s + 2) but the leading coefficient's interval holds 0: a root may come from infinity
    assert not zero_exclusion_unstable(np.array([-0.1, 1.0, -2.0]), np.array([1.0, 1.0, -2.0]), _point)
    assert not zero_exclusion_unstable(np.array([1.0, 1.0, -2.0]), np.array([1.0, 1.0, 0.5]), _point)
    # s^2 - 0.01 s + 1 (unstable, a lightly damped pair) widened until it holds s^2 + 1: refused
    assert zero_exclusion_unstable(np.array([1.0, -0.011, 1.0]), np.array([1.0, -0.009, 1.0]), _point)
    assert not zero_exclusion_unstable(np.array([1.0, -0.011, 1.0]), np.array([1.0, 0.001, 1.0]), _point)


LEAD_LAG = {"qft": 1, "name": "lead-lag on a motor", "plant": {"expression": "1/(s*(s + 1))"},
            "frequencies": [0.5, 2],
            "specs": [{"type": "stability", "weight": 1.3},
                      {"type": "output_disturbance", "weight": 1.0, "frequencies": [0.5]}],
            "controller": [{"gain": {"auto": [0.1, 1000]}}, {"real_zero": {"free": [0.1, 100]}},
                           {"real_pole": {"free": [0.1, 100]}}, {"real_pole": {"free": [0.1, 100]}}]}


def test_random_points_of_discarded_boxes_all_fail_the_checker():
    """The independent check of every exclusion (rows, interval Routh, zero exclusion) on a small problem."""
    problem, design = parse(LEAD_LAG)
    st = design.controller_structure
    rng = np.random.default_rng(1)
    boxes = [(10 ** rng.uniform(-1, 2, 3), 10 ** rng.uniform(-1, 3), 10 ** rng.uniform(-2, -0.3)) for _ in range(40)]
    excluded = [box_excluded(problem, design, list(v), k, "dense", rel=r) for v, k, r in boxes]
    real = structure_mod.zero_exclusion_unstable
    try:
        structure_mod.zero_exclusion_unstable = lambda *a, **kw: False
        routh_only = [box_excluded(problem, design, list(v), k, "dense", rel=r) for v, k, r in boxes]
    finally:
        structure_mod.zero_exclusion_unstable = real
    assert sum(routh_only) < sum(excluded) < len(boxes)     # zero exclusion discards boxes the Routh test keeps
    assert all(e for e, e0 in zip(excluded, routh_only) if e0)
    passed = 0
    for (v, k, r), ex in zip(boxes, excluded):
        for _ in range(2):
            vals = tuple(float(x) for x in v * (1 + r) ** rng.uniform(-1, 1, 3))
            rep = check_design(problem, ContinuousLoop(st.expression(vals, float(k * (1 + r) ** rng.uniform(-1, 1)))))
            passed += rep.passed
            assert not (ex and rep.passed), (v, k, r)
    assert passed > 0                                       # points that pass exist and were never discarded


def _resonance(p_hi):
    return {"qft": 1, "name": "resonance beyond the grid", "plant": {"expression": "1/s"}, "frequencies": [1],
            "specs": [{"type": "output_disturbance", "weight": 0.01, "frequencies": [1]},
                      {"type": "stability", "weight": 1.2}],
            "controller": [{"gain": {"auto": [1, 10000]}}, {"real_pole": {"free": [1, p_hi]}}]}


def test_rows_beyond_the_grid_prove_no_controller_meets_the_specs_and_sampled_points_all_fail():
    problem, design = parse(_resonance(50))
    plain = certify_structure(problem, design, time_budget_s=1.5, posing="dense", search_share=0.0)
    assert plain.status != "infeasible" and not plain.whole_axis_rows     # the grid alone cannot tell
    c = certify_structure(problem, design, time_budget_s=5.0, posing="dense", whole_axis_decades=2.0,
                          search_share=0.0)
    assert c.status == "infeasible" and c.whole_axis_rows and math.isinf(c.lower_bound)
    assert "meets every weight spec at every frequency" in c.text() and "at every frequency" in c.claim
    assert c.to_dict()["whole_axis_rows"] is True
    rng = np.random.default_rng(0)
    st = design.controller_structure
    beyond = 0
    for _ in range(16):
        p, k = float(10 ** rng.uniform(0, math.log10(50))), float(10 ** rng.uniform(0, 4))
        rep = check_design(problem, ContinuousLoop(st.expression((p,), k)))
        assert not rep.passed
        if all(s.bounds_passed and s.dense_passed for s in rep.specs) and rep.stability.passed:
            # passes on the grid: the whole-axis certificate refutes the stability margin beyond it
            wa = {s.label: s.whole_axis for s in rep.specs}["stability"]
            assert wa is not None and wa.certified and not wa.passed and wa.omega > 10
            beyond += 1
    assert beyond >= 3


@pytest.mark.parametrize("p_hi", [1000])
def test_rows_beyond_the_grid_never_discard_a_controller_that_meets_the_specs(p_hi):
    problem, design = parse(_resonance(p_hi))
    st = design.controller_structure
    rng = np.random.default_rng(2)
    kept = 0
    for _ in range(30):
        p, k = float(10 ** rng.uniform(0, 3)), float(10 ** rng.uniform(2, 3.2))
        rep = check_design(problem, ContinuousLoop(st.expression((p,), k)))
        if rep.passed and rep.evidence.whole_axis:
            kept += 1
            assert not box_excluded(problem, design, [p], k, "dense", whole_axis_decades=2.0)
            assert not box_excluded(problem, design, [p], k, "dense", rel=1e-3, whole_axis_decades=2.0)
    assert kept >= 3
    c = certify_structure(problem, design, time_budget_s=3.0, posing="dense", whole_axis_decades=2.0)
    assert c.design is not None and c.design.report.passed and c.design.report.evidence.whole_axis
    assert c.lower_bound <= c.upper_bound * (1 + 1e-9) and c.status != "infeasible"


def _complement_loop(lo, hi, k_lo, k_hi):
    """The sweep the vectorized complement replaced (the reference: the same pieces)."""
    out, cur, i, n = [], k_lo, 0, lo.size
    while cur <= k_hi:
        while i < n and lo[i] < cur and hi[i] <= cur:
            i += 1
        if i < n and lo[i] < cur:
            reach = hi[i]
            while i < n and lo[i] < reach:
                reach = max(reach, hi[i])
                i += 1
            cur = reach
            continue
        nxt = lo[i] if i < n else math.inf
        end = min(nxt, k_hi)
        if end >= cur:
            out.append((cur, end))
        if i >= n or nxt > k_hi:
            break
        reach = hi[i]
        while i < n and lo[i] < reach:
            reach = max(reach, hi[i])
            i += 1
        cur = reach
    return [(x, y) for x, y in out if y >= x]


def test_the_allowed_gain_pieces_equal_the_reference_sweep():
    from qft.certify.structure import _complement

    rng = np.random.default_rng(5)
    for trial in range(3000):
        n = int(rng.integers(0, 12))
        grid = trial % 2 == 0                      # integer ends: touching and equal ends, ties in lo
        lo = rng.integers(-10, 10, n).astype(float) if grid else rng.uniform(-10, 10, n)
        hi = lo + (rng.integers(1, 6, n) if grid else rng.exponential(2.0, n))
        if n and rng.random() < 0.2:
            lo[0], hi[int(rng.integers(n))] = -np.inf, np.inf
        order = np.argsort(lo, kind="stable")
        lo, hi = lo[order], hi[order]
        k_lo, k_hi = sorted(rng.integers(-12, 12, 2).astype(float) if grid else rng.uniform(-12, 12, 2))
        want = [(float(a), float(b)) for a, b in _complement_loop(lo, hi, k_lo, k_hi)]
        assert _complement(lo, hi, k_lo, k_hi) == want


def test_the_window_middle_is_a_design_only_when_the_checker_passes_it():
    from qft.certify.structure import _setup, _window_middle

    problem, design = parse(_resonance(1000))
    st = design.controller_structure
    bounder = _setup(problem, design, st, "dense", 120, 4, whole_axis_decades=2.0)[0]
    d = _window_middle(problem, design, st, bounder, np.log10([500.0]), "dense", 1000, math.inf, 0.0)
    assert d is not None and d.report.passed
    k0 = math.exp(bounder.least_gain(np.log10([500.0]), np.log10([500.0]), [(math.log(100), math.log(1e4))]))
    assert d.gain >= k0 * (1 - 1e-9)                      # inside the window the rows allow, above its start
    # p = 20: the rows allow gains (the dense grid reaches 10 rad/s) but the resonance at sqrt(k p) fails
    plain = _setup(problem, design, st, "dense", 120, 4)[0]
    assert math.isfinite(plain.lower(np.log10([20.0]), np.log10([20.0])))    # the grid's rows allow it
    assert _window_middle(problem, design, st, plain, np.log10([20.0]), "dense", 1000, math.inf, 0.0) is None
