"""Coarse-to-fine search of a large family (issue 12 part 5, issue 11): the graded measure over the stabilizing
gains, the reduced family, the cuts, and the whole loop on a small five-parameter problem.

Oracles: eigenvalue tests of the closed loops on a gain grid (the stabilizing set); a brute-force grid of the
forbidden depth; the bounds of the whole family (the reduced family's hull vertices must give the same forbidden
intervals at every grid frequency); per-plant violations computed directly (the cuts); ``check_design`` on the
whole family, run again here (the returned design).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from qft.bounds import forbidden_at_own_phase
from qft.check import check_design, dense_grid
from qft.loop import ContinuousLoop
from qft.shaping import _Problem, _realized_rational, design_controller
from qft.shaping_cuts import frequency_cuts, plant_cuts, reduced_rows
from qft.shaping_grade import depth_over_db, least_stabilizing, stabilizing_set
from qft.spec import parse
from qft.yamlsafe import load_yaml

#: Five uncertain parameters (4 x 4 x 4 x 4 x 3 grid + nominal = 769 plants): gain, a lag, a second lag and a
#: lightly damped mode whose peak moves with wb (its worst plants are inside the box, not on its corners).
SMALL = """
qft: 1
name: small five-parameter family
plant:
  expression: "k/(s*(tau*s + 1)*(s/wa + 1)*(s^2/wb^2 + 2*zb*s/wb + 1))"
  parameters:
    k:   {nominal: 2, range: [1, 4], points: 4}
    tau: {nominal: 0.1, range: [0.05, 0.2], points: 4}
    wa:  {nominal: 40, range: [20, 80], points: 4, spacing: log}
    wb:  {nominal: 300, range: [200, 400], points: 4}
    zb:  {nominal: 0.05, range: [0.02, 0.1], points: 3, spacing: log}
frequencies: [0.1, 1, 5, 10, 30]
specs:
  - {type: stability, weight: 2.0}
  - {type: output_disturbance, weight: "2*s/(s + 1)"}
controller:
  - gain: auto
  - real_zero: {free: [0.1, 100]}
  - real_pole: {free: [1, 1000]}
"""


def _small():
    return parse(load_yaml(SMALL, "small"), source="small", text=SMALL)


def _hurwitz(poly):
    return bool(np.all(np.roots(poly).real < 0))


def test_stabilizing_set_matches_eigenvalue_tests_on_a_gain_grid():
    problem, design = _small()
    pre = _Problem(problem, False)
    shape = design.controller_structure.expression((3.0, 30.0), 1.0)
    real = _realized_rational(pre, shape)
    rows = np.arange(pre.Np.shape[0])[:20]
    allowed = stabilizing_set(pre.Np[rows], pre.Dp[rows], real.num, real.den, n_rows=64)
    assert allowed, "some gain stabilizes this lead"
    for k in np.geomspace(1e-3, 1e4, 300):
        inside = any(a < k < b for a, b in allowed)
        near_edge = any(min(abs(math.log(k / e)) for e in (a, b) if 0 < e < math.inf) < 1e-6
                        for a, b in allowed if (0 < a) or math.isfinite(b))
        if near_edge:
            continue
        brute = all(_hurwitz(np.polyadd(np.polymul(real.den, pre.Dp[i]), k * np.polymul(real.num, pre.Np[i])))
                    for i in rows)
        assert inside == brute, k


def test_depth_over_allowed_gains_matches_a_brute_force_grid():
    rng = np.random.default_rng(3)
    for _ in range(20):
        lo = np.exp(rng.uniform(-3, 3, 6))
        hi = lo * np.exp(rng.uniform(0.1, 3, 6))
        lo[0] = 0.0 if rng.random() < 0.5 else lo[0]
        allowed = [(float(np.exp(rng.uniform(-4, 0))), float(np.exp(rng.uniform(0.5, 4))))]
        d, k = depth_over_db(lo, hi, allowed)
        a, b = allowed[0]
        ks = np.geomspace(a * (1 + 1e-12), b * (1 - 1e-12), 50001)
        with np.errstate(divide="ignore"):
            env = np.maximum(np.minimum(np.log(ks[:, None] / lo[None]), np.log(hi[None] / ks[:, None])), 0).max(1)
        assert d == pytest.approx(20 / math.log(10) * env.min(), abs=1e-3)
        assert a <= k <= b
    # nothing allowed: no graded answer; an allowed gain outside every interval: 0
    assert depth_over_db(np.array([1.0]), np.array([2.0]), [])[0] == math.inf
    assert depth_over_db(np.array([1.0]), np.array([2.0]), [(3.0, 4.0)])[0] == 0.0


def test_least_stabilizing_gains_lie_in_both_sets():
    pieces = [(0.5, 2.0), (3.0, math.inf)]
    allowed = [(1.0, 1.0001), (1.5, 4.0)]
    ks = least_stabilizing(pieces, allowed, 0.05)
    assert ks == sorted(ks) and len(ks) == 3
    for k in ks:
        assert any(a <= k <= b for a, b in pieces) and any(a < k < b for a, b in allowed)


def test_the_reduced_family_holds_the_nominal_corners_and_every_hull_vertex():
    problem, _ = _small()
    rows = reduced_rows(problem, n_max=10_000, dense_points=100)
    n = problem.plant.n_plants
    assert rows[0] == 0 and rows.size < n / 4 and np.all(np.diff(rows) > 0)
    vals = np.asarray(problem.plant.values)
    corner = np.all((vals == vals.min(0)) | (vals == vals.max(0)), axis=1)
    assert set(np.flatnonzero(corner)) <= set(rows.tolist())
    w = np.union1d(problem.frequencies, dense_grid(problem, 100, 1.0))
    P = problem.plant.freqresp(w)
    for j in range(w.size):
        # brute force: a plant is a hull vertex iff it lies strictly outside the hull of the others
        from scipy.spatial import ConvexHull

        pts = np.c_[P[:, j].real, P[:, j].imag]
        verts = set(ConvexHull(pts).vertices.tolist())
        assert verts <= set(rows.tolist()), w[j]
    # thinned: the nominal first, at most n_max rows
    few = reduced_rows(problem, n_max=8, dense_points=100)
    assert few.size == 8 and few[0] == 0
    # the reduced family's forbidden gains are a subset of the whole family's (fewer plants forbid less)
    spec = problem.specs[0]
    W = np.abs(spec.limit(w)) * np.ones(w.size)
    psi = np.random.default_rng(0).uniform(-2 * np.pi, 0, w.size)
    seg, lo, hi = forbidden_at_own_phase(spec.type, P, P[0], W, psi)
    seg_r, lo_r, hi_r = forbidden_at_own_phase(spec.type, P[rows], P[0], W, psi)
    for g, a, b in zip(seg_r, lo_r, hi_r):
        m = seg == g
        assert np.any((lo[m] <= a * (1 + 1e-12)) & (hi[m] >= b * (1 - 1e-12))), (g, a, b)


def test_plant_cuts_are_the_worst_violating_plants():
    problem, design = _small()
    pre = _Problem(problem, False)
    st = design.controller_structure
    shape = st.expression((1.0, 100.0), 1.0)
    k = 2.0
    # brute force: each plant's worst violation of each spec at the design frequencies
    from qft.spectypes import SPEC_TABLE

    worst = {}
    for spec, omega, P, W, _ in pre.groups:
        C = k * shape.freqresp(omega)[None, :]
        v = 20 * np.log10(SPEC_TABLE[spec.type].value(P, C) / W[None, :]).max(axis=1)
        worst[spec.label] = v
    got = plant_cuts(pre, shape, k, exclude=[0], n_max=6)
    assert 0 < got.size <= 6 and 0 not in got.tolist()
    for label, v in worst.items():
        v = v.copy()
        v[0] = -np.inf
        if v.max() > 0:
            assert int(np.argmax(v)) in got.tolist(), label
    # the unstable plants of a destabilizing gain are cut too
    real = _realized_rational(pre, shape)
    big = 1e4
    unstable = [i for i in range(1, problem.plant.n_plants)
                if not _hurwitz(np.polyadd(np.polymul(real.den, pre.Dp[i]), big * np.polymul(real.num, pre.Np[i])))]
    if unstable:
        assert set(plant_cuts(pre, shape, big, exclude=[0], n_max=200).tolist()) & set(unstable)


def test_frequency_cuts_take_the_failing_points_of_a_report():
    problem, design = _small()
    st = design.controller_structure
    loop = ContinuousLoop(st.expression((1.0, 100.0), 5.0))
    rep = check_design(problem, loop, 200, whole_axis=False)
    extra: dict = {}
    added = frequency_cuts(rep, extra)
    failing = [s for s in rep.specs if not s.dense_passed]
    assert added == len(failing) > 0
    for s in failing:
        assert s.worst.omega in extra[s.label]
    assert frequency_cuts(rep, extra) == 0          # nothing new the second time


def test_coarse_to_fine_finds_a_design_the_whole_family_passes():
    problem, design = _small()
    d = design_controller(problem, design, time_budget_s=8.0, seed=0, coarse=True)
    assert d.report.passed and d.report.stability.n_plants == problem.plant.n_plants
    # the full checker again, on the whole family, independently of the search
    again = check_design(problem, ContinuousLoop(d.realized))
    assert again.passed
    frees = [f for _, _, f in design.controller_structure.free]
    assert all(f.lo <= v <= f.hi for f, v in zip(frees, d.free_values))


def test_nearest_window_below_matches_a_brute_force_envelope():
    from qft.shaping_grade import envelope_db, nearest_window_below

    rng = np.random.default_rng(5)
    for _ in range(20):
        # a chain of overlapping forbidden intervals up to k1 = 1 (closed windows between them), the top one a
        # decade wide (so that the slope down to k1 ends at one clear peak on any grid)
        ends = np.r_[np.sort(np.exp(rng.uniform(-6, -2.5, 6))), 1.0]
        lo = np.r_[0.0, ends[:-1] * np.exp(-rng.uniform(0.0, 0.05, 6))]
        hi = ends.copy()
        hi[:-1] *= np.exp(rng.uniform(0.0, 0.05, 6))       # each overlaps the next: every gain below 1 is forbidden
        lo[-1] = min(lo[-1], 0.1)
        k1 = float(hi[-1])
        d, k = nearest_window_below(lo, hi, [(0.0, math.inf)], k1)
        ks = np.geomspace(k1 * 1e-10, k1, 400001)
        env = envelope_db(lo, hi, ks)
        # brute force: the slope from k1 down to its first peak is excluded
        j = ks.size - 1
        while j > 0 and env[j - 1] >= env[j]:
            j -= 1
        assert d == pytest.approx(env[:j].min(), abs=2e-3)
        assert 0 < k < ks[j]


def test_the_window_surrogate_is_continuous_where_a_thin_window_closes():
    # a two-piece admissible set whose lower piece closes when a free parameter moves: the surrogate of the
    # closed side tends to the open side's value (QFTbx's maglev-upper-extended shape, design frequencies)
    import qft
    import qft.shaping as sh

    problem, design = qft.load("benchmarks/literature/maglev-upper-extended.yaml")
    st = design.controller_structure
    pre = sh._Problem(problem, False, realization=design.realization)
    pre.hf_range = st.hf_gain_range
    base = np.array([19.663123779296875, 3.18379638671875, 257.819921875, 0.01])

    def values(f):
        v = base.copy()
        v[1] *= f
        shape = st.expression(tuple(v), 1.0)
        real = sh._realized_rational(pre, shape)

        def hf(_, k):
            return k * abs(float(real.num[0] / real.den[0]))

        pieces: list = []
        forb: list = []
        k = sh._solve_gain(pre, problem, shape, 0.0, pieces_out=pieces, forbidden=forb)
        return math.log10(hf(shape, k)), sh._window_surrogate(pre, shape, k, forb[0], hf), len(pieces)

    true_open, _, n_open = values(1.0)
    assert n_open == 2 and 10 ** true_open == pytest.approx(38.4827, rel=1e-4)
    # find where the lower piece closes (bisection on the factor), then compare both sides
    a, b = 1.0, 1.05
    assert values(b)[2] == 1
    for _ in range(30):
        m = 0.5 * (a + b)
        a, b = (m, b) if values(m)[2] == 2 else (a, m)
    v_open, _, _ = values(a)
    v_closed, s_closed, _ = values(b)
    assert v_closed - v_open > 0.2             # the true objective jumps by more than 1.5x
    assert abs(s_closed - v_open) < 0.01       # the surrogate does not
