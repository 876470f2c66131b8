"""The small-family fast paths of the bound engine against the unpruned engine and brute force.

- ``qft._bounds_cells.ray_cells_flat``: the same (site, phase) pairs as
  ``qft.raycells.ray_cells_many``, and every sampled owner of a ray point kept;
  its farthest-point use: every sampled farthest site kept.
- ``qft._bounds_track.tracking_pieces_small``: the tracking bound of several
  frequencies at once equals the unpruned engine and all pairs of plants.
- ``qft._bounds_union.assemble_dense``: the same intervals as ``_assemble``.
- ``compute_bounds`` on random small families of every spec type: the default
  engine equals ``prune=False`` and the brute-force oracle at sampled phases.
"""

import dataclasses

import numpy as np
import pytest
from oracle import brute_force_intervals

from qft._bounds_cells import ray_cell_intervals, ray_cells_flat
from qft._bounds_track import tracking_pieces_small
from qft._bounds_union import assemble_dense
from qft.bounds import _assemble, _pieces, compute_bounds, hull_vertices, phase_grid, spec_pieces
from qft.raycells import ray_cells_many
from qft.spec import parse_spec
from qft.spectypes import SPEC_TABLE

SPEC_TYPES = tuple(SPEC_TABLE)


def assert_same(a, b, rtol=1e-9):
    seg_a, lo_a, hi_a = a
    seg_b, lo_b, hi_b = b
    np.testing.assert_array_equal(seg_a, seg_b)
    for x, y in ((lo_a, lo_b), (hi_a, hi_b)):
        np.testing.assert_array_equal(np.isinf(x), np.isinf(y))
        f = np.isfinite(x)
        np.testing.assert_allclose(x[f], y[f], rtol=rtol, atol=0)


def random_groups(rng, count):
    groups = []
    for _ in range(count):
        n = int(rng.integers(1, 40))
        z = rng.standard_normal(n) + 1j * rng.standard_normal(n) + rng.choice([0, 2, 5]) * np.exp(2j * rng.random())
        r2 = (rng.random(n) * rng.choice([0.0, 0.3, 1.5])) ** 2
        groups.append((z, r2))
    return groups


def test_ray_cells_flat_equals_ray_cells_many():
    rng = np.random.default_rng(11)
    psi = np.radians(phase_grid(2.0))
    for _ in range(20):
        groups = random_groups(rng, int(rng.integers(1, 8)))
        g, s, p = ray_cells_flat(groups, psi)
        for gi, (site, phase) in enumerate(ray_cells_many(groups, psi)):
            want = set(zip(site.tolist(), phase.tolist()))
            got = set(zip(s[g == gi].tolist(), p[g == gi].tolist()))
            assert got == want


def test_ray_cell_intervals_expand_to_the_same_pairs():
    rng = np.random.default_rng(14)
    for step in (1.0, 2.0, 7.5):
        psi = np.radians(phase_grid(step))
        for _ in range(10):
            groups = random_groups(rng, int(rng.integers(1, 6)))
            g, s, p = ray_cells_flat(groups, psi)
            (g2, s2, a, b), order = ray_cell_intervals(groups, psi)
            rep = b - a
            pos = np.repeat(a, rep) + np.arange(rep.sum()) - np.repeat(np.cumsum(rep) - rep, rep)
            got = sorted(zip(np.repeat(g2, rep).tolist(), np.repeat(s2, rep).tolist(), order[pos].tolist()))
            assert got == sorted(zip(g.tolist(), s.tolist(), p.tolist()))


def test_ray_cells_flat_keeps_every_sampled_owner():
    rng = np.random.default_rng(12)
    psi = np.radians(np.linspace(-360, 0, 73))
    l = np.geomspace(1e-3, 1e3, 3000)
    groups = random_groups(rng, 12)
    g, s, p = ray_cells_flat(groups, psi)
    for gi, (z, r2) in enumerate(groups):
        got = set(zip(s[g == gi].tolist(), p[g == gi].tolist()))
        for j, ph in enumerate(psi):
            x = l * np.exp(1j * ph)
            owners = np.unique((np.abs(x[:, None] - z[None, :]) ** 2 - r2[None, :]).argmin(axis=1))
            assert all((int(i), j) in got for i in owners)


def test_farthest_point_cells_keep_every_sampled_farthest_site():
    # the tracking engine's k side: the power diagram of 2t - z with weights 2|z - t|^2
    rng = np.random.default_rng(13)
    psi = np.radians(np.linspace(-360, 0, 181))
    l = np.geomspace(1e-4, 1e4, 4000)
    pruned = 0
    for _ in range(20):
        n = int(rng.integers(3, 30))
        q = rng.choice([1.0, 0.3 - 2j, 5.0]) + rng.choice([0.01, 0.3, 2.0]) * (rng.standard_normal(n)
                                                                             + 1j * rng.standard_normal(n))
        k = hull_vertices(q)
        z = -q[k]
        t = z.mean()
        g, s, p = ray_cells_flat([(2.0 * t - z, 2.0 * np.abs(z - t) ** 2)], psi)
        got = set(zip(s.tolist(), p.tolist()))
        pruned += len(got) < 0.7 * k.size * psi.size
        for j, ph in enumerate(psi):
            x = l * np.exp(1j * ph)
            d = np.abs(x[:, None] - z[None, :])
            far = np.unique(d.argmax(axis=1))
            assert all((int(i), j) in got for i in far), (n, j)
    assert pruned >= 10                                     # the diagrams do drop sites (not all kept everywhere)


def cloud(rng, n, centre, spread):
    q = centre + spread * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    q[0] = centre
    return 1.0 / q


def all_pairs_tracking(P, W, psi):
    """Every ordered pair (i, k) of plants at every phase, no pruning."""
    r = P / P[0]
    ri, rk = np.repeat(r, r.size), np.tile(r, r.size)
    return _assemble(*_pieces(ri, ri * rk, rk, ri * rk, W, psi, np.zeros(ri.size, dtype=int), 1))


@pytest.mark.parametrize("n", [4, 9, 25, 63])
def test_tracking_small_equals_unpruned_and_all_pairs_over_frequencies(n):
    rng = np.random.default_rng(n)
    psi = np.radians(phase_grid(3.0))
    m = psi.size
    G = 4
    P = np.stack([cloud(rng, n, c, s) for c, s in ((1.0, 0.3), (0.5 - 0.8j, 0.05), (-2.0 + 0.1j, 1.0),
                                                   (1.0, 1e-3))], axis=1)
    W = np.array([1.0, 1.05, 2.0, 8.0])
    small = _assemble(*tracking_pieces_small(P, P[0], W, psi))
    unpruned = _assemble(*spec_pieces("tracking", P, P[0], W, psi, prune=False))
    assert_same(small, unpruned)
    for g in range(G):
        seg, lo, hi = small
        sel = seg // m == g
        assert_same((seg[sel] % m, lo[sel], hi[sel]), all_pairs_tracking(P[:, g], W[g], psi))


def test_tracking_small_with_interior_points_on_the_rays_of_minus_L0():
    # interior points of the template placed on the rays -L0 of grid phases: there the plant nearest -L0
    # is an interior one, and only the Voronoi argument may drop the others
    rng = np.random.default_rng(21)
    psi = np.radians(phase_grid(5.0))
    for n in (15, 40):
        q = 1.0 + 0.4 * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
        for j, p in enumerate(psi[::7][: n // 3]):
            q[1 + j] = (0.85 + 0.02 * j) * np.exp(1j * (p + np.pi))
        q[0] = 1.0
        P = (1.0 / q)[:, None]
        for W in (1.02, 1.5, 4.0):
            small = _assemble(*tracking_pieces_small(P, P[0], np.array([W]), psi))
            assert_same(small, all_pairs_tracking(P[:, 0], W, psi))


def test_assemble_dense_equals_assemble_on_random_intervals():
    rng = np.random.default_rng(31)
    tried = 0
    for _ in range(1500):
        n = int(rng.integers(1, 30))
        N = int(rng.integers(0, 200))
        digits = int(rng.integers(0, 3))                        # coarse values: many ties and touching ends
        a, b = np.round(rng.random(N) * 10, digits), np.round(rng.random(N) * 10, digits)
        ph = rng.integers(0, n, N)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        low = np.where(rng.random(n) < 0.5, 0.0, np.round(rng.random(n) * 10, digits))
        high = np.where(rng.random(n) < 0.5, np.inf, np.round(rng.random(n) * 15, digits))
        got = assemble_dense(low, high, (ph, lo, hi))
        if got is None:
            continue
        tried += 1
        want = _assemble(low, high, (ph, lo, hi))
        for x, y in zip(want, got):
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y)
    assert tried > 1000


def random_problem(rng, spec_type, n_side):
    # a two-parameter family (n_side^2 plants) with gain and lag spread, 4 design frequencies
    if spec_type == "tracking":
        spec = {"type": "tracking", "lower": "(7.5*s + 750)/((s + 7.5)*(s^2 + 20*s + 100))",
                "upper": "(100*s + 200)/((s + 2)*(s^2 + 20*s + 100))"}
    else:
        spec = {"type": spec_type, "weight": float(rng.choice([0.6, 1.2, 3.0]))}
    text = {
        "qft": 1, "name": "random",
        "plant": {"expression": "k*exp(-tau*s)/(s*(s/a + 1))",
                  "parameters": {"k": {"nominal": 2.0, "range": [1.0, float(rng.uniform(2, 6))], "points": n_side},
                                 "a": {"nominal": 3.0, "range": [float(rng.uniform(1, 3)), 6.0], "points": n_side},
                                 "tau": {"nominal": 0.02, "range": [0.02, 0.02], "points": 1}}},
        "frequencies": [0.3, 1.0, 4.0, 15.0],
        "specs": [spec],
    }
    return parse_spec(text)


@pytest.mark.parametrize("spec_type", SPEC_TYPES)
def test_compute_bounds_small_families_equal_unpruned_and_brute_force(spec_type):
    rng = np.random.default_rng(sum(map(ord, spec_type)))
    for n_side in (3, 6):
        problem = random_problem(rng, spec_type, n_side)
        b0 = compute_bounds(problem, 2.0)
        b1 = compute_bounds(problem, 2.0, prune=False)
        for name in ("label_index", "omega_index", "phase_index"):
            np.testing.assert_array_equal(getattr(b0, name), getattr(b1, name))
        for name in ("lo_db", "hi_db"):
            x, y = getattr(b0, name), getattr(b1, name)
            np.testing.assert_array_equal(np.isinf(x), np.isinf(y))
            np.testing.assert_allclose(x[np.isfinite(x)], y[np.isfinite(y)], rtol=0, atol=1e-9 * 20)
        # brute force at a few phases of each frequency
        from qft.templates import compute_templates

        tpl = compute_templates(problem)
        spec = problem.specs[0]
        for j, omega in enumerate(tpl.omega):
            W = float(spec.limit(np.array([omega]))[0])
            for p_idx in rng.choice(b0.phase_deg.size, size=2, replace=False):
                sel = (b0.label_index == 0) & (b0.omega_index == j) & (b0.phase_index == p_idx)
                want = brute_force_intervals(spec.type, tpl.values[:, j], tpl.nominal[j], W,
                                             np.radians(b0.phase_deg[p_idx]), step_db=0.01)
                got = list(zip(b0.lo_db[sel], b0.hi_db[sel]))
                edges = np.array([e for iv in got for e in iv if np.isfinite(e)])
                for iv in want:
                    for e in iv:
                        if np.isfinite(e):
                            assert edges.size and np.min(np.abs(edges - e)) < 1e-6, (spec_type, j, p_idx, got, want)
                assert len(want) <= len(got)


def test_pitch_default_engine_is_bitwise_the_unpruned_one():
    from qft.spec import load_spec

    problem = load_spec("specs/pitch.yaml")
    b0, b1 = compute_bounds(problem, 1.0), compute_bounds(problem, 1.0, prune=False)
    for f in dataclasses.fields(b0):
        x, y = getattr(b0, f.name), getattr(b1, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)


PLANTWISE = tuple(t for t in SPEC_TYPES if t != "tracking")


@pytest.mark.parametrize("route", ["default", "dense", "sparse"])
@pytest.mark.parametrize("spec_type", PLANTWISE)
def test_plantwise_intervals_bitwise_equal_to_the_reference_engine(monkeypatch, spec_type, route):
    # every row class: W < 1 and W = 1 give a <= 0 rows, small W rows with c <= 0, discs off the origin;
    # the disc rows on every phase (dense) or on the rays meeting their disc only (sparse)
    import qft._bounds_small as bs
    from qft._bounds_small import plantwise_intervals

    if route != "default":
        monkeypatch.setattr(bs, "SPARSE_FRACTION", 0.0 if route == "dense" else 1e9)

    rng = np.random.default_rng(sum(map(ord, spec_type)) + 7)
    psi = np.radians(phase_grid(2.0))
    for n in (1, 5, 30):
        P = np.stack([cloud(rng, n, c, s) for c, s in ((1.0, 0.3), (0.5 - 0.8j, 0.05), (-2.0 + 0.1j, 1.0),
                                                       (3.0, 1e-3), (0.2j, 0.5))], axis=1)
        P0 = P[0] * np.array([1.0, 1.1, 0.9 - 0.1j, 1.0, 2.0])
        for W in (np.array([0.5, 1.0, 1.2, 3.0, 0.05]), np.array([2.0, 0.9, 1.0, 1.5, 1.2])):
            got = plantwise_intervals(spec_type, P, P0, W, psi)
            want = _assemble(*spec_pieces(spec_type, P, P0, W, psi, prune=False))
            for x, y in zip(got, want):
                assert x.dtype == y.dtype
                np.testing.assert_array_equal(x, y)


def test_rows_pieces_equals_sparse_pieces_on_every_row_class():
    from qft._bounds_track import _pair_table, _rows_pieces
    from qft.bounds import _sparse_pieces

    rng = np.random.default_rng(41)
    psi = np.radians(phase_grid(5.0))
    m = psi.size
    n_pairs, n_seg = 60, 3 * m
    a_p = rng.choice([-1.0, 0.0, 1.0], n_pairs) * rng.random(n_pairs)
    c_p = rng.choice([-1.0, 0.0, 1.0], n_pairs) * rng.random(n_pairs)
    K_p = rng.standard_normal(n_pairs) + 1j * rng.standard_normal(n_pairs)
    pair = rng.integers(0, n_pairs, 5000)
    seg = rng.integers(0, n_seg, 5000)
    ph = seg % m
    got = _rows_pieces(_pair_table(a_p, c_p, K_p), pair, seg, ph, psi, n_seg)
    want = _sparse_pieces(a_p[pair], c_p[pair], K_p[pair], psi[ph], seg, n_seg)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert_same(_assemble(*got), _assemble(*want), rtol=1e-12)


@pytest.mark.parametrize("chunk", [1, 1000])
def test_chunked_small_paths_equal_unchunked(monkeypatch, chunk):
    # the chunks (frequencies of the plant-wise union, rows of tracking) combine by max, min and union
    import qft._bounds_small as bs
    import qft._bounds_track as bt

    rng = np.random.default_rng(51)
    psi = np.radians(phase_grid(4.0))
    P = np.stack([cloud(rng, 20, c, s) for c, s in ((1.0, 0.3), (0.5 - 0.8j, 0.05), (-2.0 + 0.1j, 1.0))], axis=1)
    W = np.array([1.2, 2.0, 1.05])
    whole = [bs.plantwise_intervals("stability", P, P[0], W, psi),
             _assemble(*bt.tracking_pieces_small(P, P[0], W, psi))]
    monkeypatch.setattr(bs, "CHUNK_VALUES", chunk)
    monkeypatch.setattr(bt, "CHUNK_ROWS", chunk)
    parts = [bs.plantwise_intervals("stability", P, P[0], W, psi),
             _assemble(*bt.tracking_pieces_small(P, P[0], W, psi))]
    for a, b in zip(whole, parts):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
