"""Exact bounds against the brute-force oracle, hand cases and invariants."""

import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import brute_force_intervals, violation

from qft.bounds import compute_bounds, forbidden_intervals, hull_vertices, phase_grid
from qft.expr import Expression
from qft.plant import Parameter, Plant
from qft.spec import parse_spec
from qft.templates import compute_templates

PLANTS = {
    "pitch": ("1/(Iyy*s^2*(km*s + 1))",
              [Parameter("Iyy", 12.3e-3, 9.225e-3, 15.375e-3, 6), Parameter("km", 0.1, 0.075, 0.125, 6)]),
    "integrating": ("k*a/(s*(s + a))", [Parameter("k", 1.0, 1.0, 10.0, 5), Parameter("a", 1.0, 1.0, 10.0, 5)]),
    "delay": ("k*exp(-tau*s)/(s + 1)", [Parameter("k", 2.0, 1.0, 4.0, 4), Parameter("tau", 0.2, 0.05, 0.5, 4)]),
}


def template(name, omega):
    expr, params = PLANTS[name]
    plant = Plant.from_parameters(Expression.parse(expr), params)
    return plant.freqresp([omega])[:, 0]


def engine_db(spec_type, P, W, psi_deg):
    _, lo, hi = forbidden_intervals(spec_type, P, P[0], W, np.radians([psi_deg]))
    with np.errstate(divide="ignore"):
        return [(float(a), float(b)) for a, b in zip(20 * np.log10(lo), 20 * np.log10(hi))]


def assert_matches_oracle(spec_type, P, W, psi_deg):
    psi = np.radians(psi_deg)
    got = engine_db(spec_type, P, W, psi_deg)
    want = brute_force_intervals(spec_type, P, P[0], W, psi, step_db=0.01)
    # every edge the scan found is an edge of the exact bound
    got_edges = np.array([e for iv in got for e in iv if np.isfinite(e)])
    for iv in want:
        for e in iv:
            if np.isfinite(e):
                assert got_edges.size and np.min(np.abs(got_edges - e)) < 1e-6, (spec_type, W, psi_deg, got, want)
    # every exact interval is really forbidden, every gap between them really allowed
    for lo, hi in got:
        lo_f = lo if np.isfinite(lo) else (hi - 50 if np.isfinite(hi) else 0.0)
        hi_f = hi if np.isfinite(hi) else lo_f + 50
        mid = 10 ** ((lo_f + hi_f) / 40)
        assert violation(spec_type, P, P[0], W, mid, psi)[0] > -1e-13 * max(W, 1), (spec_type, W, psi_deg, lo, hi)
    for (_, a), (b, _) in zip(got[:-1], got[1:]):
        assert a < b
        mid = 10 ** ((a + b) / 40)
        assert violation(spec_type, P, P[0], W, mid, psi)[0] < 1e-13 * max(W, 1), (spec_type, W, psi_deg, a, b)
    # the same number of pieces wherever the scan can resolve them (pieces and
    # gaps wider than 3 scan steps)
    coarse = [list(got[0])] if got else []
    for lo, hi in got[1:]:
        if lo - coarse[-1][1] < 0.03:
            coarse[-1][1] = hi
        else:
            coarse.append([lo, hi])
    wide = [iv for iv in coarse if iv[1] - iv[0] > 0.03]
    assert len(wide) <= len(want) <= len(got), (got, want)
    return got


CASES = [
    ("pitch", [0.01, 5.0, 20.0, 50.0, 200.0]),
    ("integrating", [0.1, 1.0, 2.0, 15.0]),
    ("delay", [0.5, 2.0, 5.0]),
]
PHASES = [-359.0, -270.0, -200.0, -181.0, -180.0, -150.0, -90.0, -20.0]


@pytest.mark.parametrize("plant,omegas", CASES)
@pytest.mark.parametrize("spec_type,weights", [
    ("stability", [0.7, 1.0, 1.2, 2.5]),
    ("output_disturbance", [0.5, 1.0, 2.0]),
    ("input_disturbance", [0.01, 0.5, 1.2]),
    ("control_effort", [0.3, 5.0]),
    ("tracking", [1.05, 2.0, 10.0]),
])
def test_bounds_match_brute_force(plant, omegas, spec_type, weights):
    rng = np.random.default_rng(zlib.crc32(f"{plant}-{spec_type}".encode()))
    for omega in omegas:
        P = template(plant, omega)
        W = weights[rng.integers(len(weights))] if spec_type != "input_disturbance" \
            else weights[rng.integers(len(weights))] * np.abs(P[0])
        for psi in rng.choice(PHASES, size=3, replace=False):
            assert_matches_oracle(spec_type, P, W, float(psi))


def test_multi_valued_bound_found_and_exact():
    # input disturbance at 50 rad/s on the pitch template forbids several
    # disjoint intervals at some phases; check one such phase fully
    P = template("pitch", 50.0)
    psi_deg = phase_grid(1.0)
    ph, lo, hi = forbidden_intervals("input_disturbance", P, P[0], 1.2, np.radians(psi_deg))
    counts = np.bincount(ph, minlength=psi_deg.size)
    k = int(np.argmax(counts))
    assert counts[k] >= 3
    got = assert_matches_oracle("input_disturbance", P, 1.2, float(psi_deg[k]))
    assert len(got) == counts[k]


def test_bound_above_100_db():
    P = template("pitch", 0.01)
    got = assert_matches_oracle("input_disturbance", P, 1.2, -180.0)
    assert got[-1][1] > 100.0


def test_stability_single_plant_is_the_m_circle():
    # one plant: at -180 deg, |l/(1-l)| <= W forbids W/(W+1) < l < W/(W-1)
    for W in (1.2, 2.0, 3.5):
        got = engine_db("stability", np.array([1.0 + 0j]), W, -180.0)
        np.testing.assert_allclose(got, [(20 * np.log10(W / (W + 1)), 20 * np.log10(W / (W - 1)))],
                                   rtol=0, atol=1e-12)
    # W = 1 (a = 0): allowed l <= 1/2
    got = engine_db("stability", np.array([1.0 + 0j]), 1.0, -180.0)
    assert got[0][0] == pytest.approx(20 * np.log10(0.5), abs=1e-12) and got[0][1] == np.inf


def test_output_disturbance_single_plant_hand_case():
    # |1/(1 - l)| <= W forbids 1 - 1/W < l < 1 + 1/W
    got = engine_db("output_disturbance", np.array([1.0 + 0j]), 2.0, -180.0)
    np.testing.assert_allclose(got, [(20 * np.log10(0.5), 20 * np.log10(1.5))], rtol=0, atol=1e-12)
    # W < 1 at 0 deg: |1/(1 + l)| <= 0.5 forbids l < 1
    got = engine_db("output_disturbance", np.array([1.0 + 0j]), 0.5, 0.0)
    assert len(got) == 1 and got[0][0] == -np.inf and got[0][1] == pytest.approx(0.0, abs=1e-12)


def test_phase_with_nothing_allowed_is_reported():
    spec = {
        "qft": 1, "name": "infeasible",
        "plant": {"expression": "k/(s + 1)", "parameters": {"k": {"nominal": 1, "range": [1, 2], "points": 3}}},
        "frequencies": [1.0],
        "specs": [{"type": "output_disturbance", "weight": 0.05},   # needs |L| > ~26 dB
                  {"type": "control_effort", "weight": 0.5}],  # |C/(1+L)| -> 1/|P| > 0.5: caps |L|
    }
    b = compute_bounds(parse_spec(spec), phase_step_deg=5.0)
    bad = b.infeasible("all")
    assert len(bad) == b.phase_deg.size   # every phase: nothing allowed
    P = template_from(spec, 1.0)
    for psi in (-180.0, -45.0):
        l = np.logspace(-10, 10, 4001)
        v1 = violation("output_disturbance", P, P[0], 0.05, l, np.radians(psi))
        v2 = violation("control_effort", P, P[0], 0.5, l, np.radians(psi))
        assert np.all((v1 > 0) | (v2 > 0))


def template_from(spec, omega):
    return compute_templates(parse_spec(spec), [omega]).values[:, 0]


def test_hull_vertices():
    pts = np.array([0, 1, 1 + 1j, 1j, 0.5 + 0.5j, 0.5, 0.5 + 0j])
    assert sorted(hull_vertices(pts)) == [0, 1, 2, 3]
    assert sorted(hull_vertices(np.array([0, 1, 2, 3]))) == [0, 3]   # collinear
    assert list(hull_vertices(np.array([1 + 1j]))) == [0]


def test_tracking_hull_pruning_equals_all_pairs():
    from qft.bounds import _assemble, _pieces
    for name, omega in (("pitch", 20.0), ("integrating", 2.0), ("delay", 5.0)):
        P = template(name, omega)
        r = P / P[0]
        psi = np.radians(phase_grid(2.0))
        ri, rk = np.repeat(r, r.size), np.tile(r, r.size)
        full = _assemble(*_pieces(ri, ri * rk, rk, ri * rk, 3.0, psi, np.zeros(ri.size, dtype=int), 1))
        pruned = forbidden_intervals("tracking", P, P[0], 3.0, psi)
        for a, b in zip(full, pruned):
            np.testing.assert_allclose(a, b, rtol=1e-12)


def assert_same_bounds(b0, b1, tol_db=1e-6):
    """Same forbidden sets up to rounding: every interval wider than ``tol_db``
    has a twin with edges within ``tol_db``.  (Where a plant's discriminant is
    ~0, rounding alone decides whether a sliver of 1e-7 dB exists.)"""
    assert b0.labels == b1.labels
    for x, y in ((b0, b1), (b1, b0)):
        for k in range(x.lo_db.size):
            if x.hi_db[k] - x.lo_db[k] <= tol_db:
                continue
            m = ((y.label_index == x.label_index[k]) & (y.omega_index == x.omega_index[k])
                 & (y.phase_index == x.phase_index[k]))
            with np.errstate(invalid="ignore"):
                d_lo = np.where(np.isinf(y.lo_db[m]) & np.isinf(x.lo_db[k]), 0, np.abs(y.lo_db[m] - x.lo_db[k]))
                d_hi = np.where(np.isinf(y.hi_db[m]) & np.isinf(x.hi_db[k]), 0, np.abs(y.hi_db[m] - x.hi_db[k]))
            assert np.any((d_lo <= tol_db) & (d_hi <= tol_db)), (k, x.lo_db[k], x.hi_db[k])


PITCH = {
    "qft": 1, "name": "t",
    "plant": {"expression": "g/(Iyy*s^2*(km*s + 1))",
              "parameters": {"Iyy": {"nominal": 0.0123, "range": ["-25%", "+25%"], "points": 3},
                             "km": {"nominal": 0.1, "range": ["-25%", "+25%"], "points": 3},
                             "g": {"nominal": 1.0}}},
    "frequencies": [1, 10, 50],
    "specs": [{"type": "stability", "weight": 1.2},
              {"type": "tracking", "lower": "10/(s + 10)", "upper": "20/(s + 10)"},
              {"type": "output_disturbance", "weight": 2.0}],
}


@settings(max_examples=15, deadline=None)
@given(st.floats(min_value=1e-3, max_value=1e3))
def test_scaling_plant_shifts_templates_and_keeps_relative_bounds(k):
    spec = {**PITCH, "plant": {**PITCH["plant"], "parameters": {**PITCH["plant"]["parameters"],
                                                                 "g": {"nominal": k}}}}
    base, scaled = parse_spec(PITCH), parse_spec(spec)
    t0, t1 = compute_templates(base), compute_templates(scaled)
    np.testing.assert_allclose(t1.mag_db - t0.mag_db, 20 * np.log10(k), atol=1e-9)
    np.testing.assert_allclose(t1.phase_deg, t0.phase_deg, atol=1e-9)
    # r = P/P0 is unchanged, so bounds on L0 of these specs are unchanged
    assert_same_bounds(compute_bounds(base, 5.0), compute_bounds(scaled, 5.0))


@settings(max_examples=10, deadline=None)
@given(st.permutations(list(range(8))))  # 3 x 3 grid holding the nominal: 8 more rows
def test_reordering_plants_leaves_bounds_unchanged(perm):
    import dataclasses
    base = parse_spec(PITCH)
    vals = np.array(base.plant.values)
    rest = vals[1:][np.array(perm)[: vals.shape[0] - 1]]
    shuffled = dataclasses.replace(base, plant=dataclasses.replace(base.plant, values=np.vstack([vals[:1], rest])))
    assert_same_bounds(compute_bounds(base, 5.0), compute_bounds(shuffled, 5.0))


@pytest.mark.parametrize("block", [1, 7, 361, 5000])
def test_blocked_bounds_equal_unblocked(monkeypatch, block):
    # the bound engine evaluates rows in blocks; max / min / union make it exact: same intervals, bit for bit
    import qft.bounds as qb

    problem = parse_spec(PITCH)
    want = qb.compute_bounds(problem, phase_step_deg=5.0)
    monkeypatch.setattr(qb, "BLOCK_VALUES", block)
    got = qb.compute_bounds(problem, phase_step_deg=5.0)
    for name in ("label_index", "omega_index", "phase_index", "lo_db", "hi_db"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    assert want.lo_db.size > 100


def test_hull_vertices_chain_equals_qhull():
    """The Python monotone chain (small sets) and Qhull (large sets) give the same hull."""
    from scipy.spatial import ConvexHull

    import qft.bounds as qb

    rng = np.random.default_rng(7)
    for n in (9, 40, 300, 511):
        pts = rng.normal(size=n) + 1j * rng.normal(size=n)
        pts[:3] = [0, 1, 0.5]                      # three collinear points, one of them inside
        chain = hull_vertices(pts)
        qhull = np.unique(ConvexHull(np.c_[pts.real, pts.imag]).vertices)
        assert chain.tolist() == qhull.tolist()
    assert qb.HULL_QHULL_MIN <= 1024               # large families still take Qhull


@pytest.mark.parametrize("n_seg", [50, 40000])          # 16-bit radix path and the wide-index path
def test_segment_order_sorts_by_segment_then_lo(n_seg):
    from qft.bounds import _lexi, _merge, _segment_order

    rng = np.random.default_rng(7)
    ph = rng.integers(0, n_seg, 5000).astype(np.intp)
    lo = np.round(rng.random(5000) * 20, 1)              # many ties
    hi = lo + rng.random(5000) * 3
    o = _segment_order(ph, lo)
    key = _lexi(ph, lo)[o]
    assert np.all(key[1:] >= key[:-1])
    ref = np.argsort(_lexi(ph, lo), kind="stable")
    a, b = _merge(ph, lo, hi), _merge(ph[ref], lo[ref], hi[ref], presorted=True)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
