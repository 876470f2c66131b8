"""The pruned bound engine against the unpruned one and against all-pairs brute force.

Every test compares intervals: the pruned engine (power-diagram ray cells,
Voronoi cells of the plant nearest -L0, deep sites with the gap test) must
give the same forbidden intervals as every row evaluated at every phase.
"""

import dataclasses

import numpy as np
import pytest

from qft.bounds import _assemble, _pieces, compute_bounds, phase_grid, spec_pieces
from qft.plant import Plant
from qft.raycells import covered_beyond, ray_cells
from qft.spec import load_spec

SPEC_TYPES = ("stability", "output_disturbance", "input_disturbance", "control_effort", "tracking")


def intervals(spec_type, P, W, psi, prune):
    P = np.asarray(P, dtype=complex)
    return _assemble(*spec_pieces(spec_type, P[:, None], [P[0]], [W], psi, prune=prune))


def assert_same(a, b, rtol=1e-9):
    seg_a, lo_a, hi_a = a
    seg_b, lo_b, hi_b = b
    np.testing.assert_array_equal(seg_a, seg_b)
    for x, y in ((lo_a, lo_b), (hi_a, hi_b)):
        np.testing.assert_array_equal(np.isinf(x), np.isinf(y))
        f = np.isfinite(x)
        np.testing.assert_allclose(x[f], y[f], rtol=rtol, atol=0)


def all_pairs_tracking(P, W, psi):
    """Brute force: every ordered pair (i, k) of plants at every phase, no pruning of either side."""
    r = P / P[0]
    ri, rk = np.repeat(r, r.size), np.tile(r, r.size)
    return _assemble(*_pieces(ri, ri * rk, rk, ri * rk, W, psi, np.zeros(ri.size, dtype=int), 1))


def cloud(rng, n, centre=1.0, spread=0.3, kind="random"):
    """Plant responses P with P0/P a cloud of ``n`` points around ``centre``; P[0] is the nominal (q = 1)."""
    if kind == "grid":
        side = int(np.ceil(np.sqrt(n)))
        x, y = np.meshgrid(np.linspace(-1, 1, side), np.linspace(-1, 1, side))
        q = centre + spread * (x + 0.7j * y).ravel()[:n]
    elif kind == "sliver":
        q = centre * (1 + spread * rng.uniform(-1, 1, n) + 1e-4j * rng.uniform(-1, 1, n))
    else:
        q = centre + spread * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    q[0] = 1.0
    return 1.0 / q             # P0 = 1 at row 0, so q = P0/P = 1/P


@pytest.mark.parametrize("spec_type", SPEC_TYPES)
@pytest.mark.parametrize("kind,n", [("random", 20), ("grid", 36), ("random", 150), ("grid", 400), ("sliver", 300)])
def test_pruned_equals_unpruned_on_clouds(spec_type, kind, n):
    rng = np.random.default_rng(hash((spec_type, kind, n)) % 2**32)
    psi = np.radians(phase_grid(2.0))
    for centre in (1.0, 0.5 - 0.8j):
        P = cloud(rng, n, centre, kind=kind)
        for W in (0.8, 1.2, 3.0):
            assert_same(intervals(spec_type, P, W, psi, True), intervals(spec_type, P, W, psi, False))


@pytest.mark.parametrize("n", [12, 40, 90])
def test_tracking_pruned_equals_all_pairs_with_interior_points_near_minus_L0(n):
    # a template whose interior points lie on the rays -L0 = l e^{j(psi + pi)} of the phase grid: the plant
    # nearest -L0 is an interior one there, and only the Voronoi cell argument may drop the others
    rng = np.random.default_rng(n)
    psi = np.radians(phase_grid(5.0))
    q = 1.0 + 0.4 * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    # interior points placed exactly on grid rays (x = -L0 on the ray at psi has angle psi + pi)
    for j, p in enumerate(psi[::9][: n // 3]):
        q[1 + j] = (0.9 + 0.02 * j) * np.exp(1j * (p + np.pi)) * abs(q[1 + j]) / max(abs(q[1 + j]), 1e-9)
    q[0] = 1.0
    P = 1.0 / q
    for W in (1.05, 1.5, 4.0):
        brute = all_pairs_tracking(P, W, psi)
        assert_same(intervals("tracking", P, W, psi, True), brute)
        assert_same(intervals("tracking", P, W, psi, False), brute)


def test_tracking_nearest_point_criterion_on_a_dense_grid_with_deep_sites():
    # 30 x 30 grid (deep interior sites dropped, the gap test refills) against all pairs at a coarse phase grid
    rng = np.random.default_rng(5)
    psi = np.radians(phase_grid(10.0))
    P = cloud(rng, 400, 1.0, 0.2, kind="grid")
    for W in (1.1, 2.0):
        assert_same(intervals("tracking", P, W, psi, True), all_pairs_tracking(P, W, psi))


def scaled(path, points):
    p = load_spec(path)
    params = tuple(dataclasses.replace(q, points=points) for q in p.plant.parameters)
    return dataclasses.replace(p, plant=Plant.from_parameters(p.plant.expression, params))


def assert_same_bounds(b0, b1, rtol=1e-9):
    for name in ("label_index", "omega_index", "phase_index"):
        np.testing.assert_array_equal(getattr(b0, name), getattr(b1, name))
    for name in ("lo_db", "hi_db"):
        x, y = getattr(b0, name), getattr(b1, name)
        np.testing.assert_array_equal(np.isinf(x), np.isinf(y))
        f = np.isfinite(x)
        np.testing.assert_allclose(x[f], y[f], atol=1e-9 * 20, rtol=0)     # dB


@pytest.mark.parametrize("path,points", [("specs/pitch.yaml", 6), ("specs/pitch.yaml", 25),
                                         ("specs/toolbox_ex2.yaml", None), ("specs/flexible_mode.yaml", None)])
def test_compute_bounds_pruned_equals_unpruned(path, points):
    problem = load_spec(path) if points is None else scaled(path, points)
    assert_same_bounds(compute_bounds(problem, 2.0, prune=True), compute_bounds(problem, 2.0, prune=False))


@pytest.mark.slow
def test_compute_bounds_pruned_equals_unpruned_2501_plants():
    problem = scaled("specs/pitch.yaml", 50)
    assert_same_bounds(compute_bounds(problem, 1.0, prune=True), compute_bounds(problem, 1.0, prune=False))


def test_ray_cells_contain_every_sampled_owner():
    # the nearest (least power) site of dense samples along each ray is always among the kept pairs
    rng = np.random.default_rng(3)
    psi = np.radians(np.linspace(-360, 0, 73))
    l = np.geomspace(1e-3, 1e3, 4000)
    for _ in range(15):
        n = int(rng.integers(4, 50))
        z = rng.standard_normal(n) + 1j * rng.standard_normal(n) + rng.choice([0, 1, 3]) * (1 + 1j)
        r2 = (rng.random(n) * rng.choice([0.0, 0.5, 2.0])) ** 2
        got = set(zip(*(x.tolist() for x in ray_cells(z, r2, psi))))
        for j, p in enumerate(psi):
            x = l * np.exp(1j * p)
            owners = np.unique((np.abs(x[:, None] - z[None, :]) ** 2 - r2[None, :]).argmin(axis=1))
            assert all((int(i), j) in got for i in owners)


def test_covered_beyond_is_sound():
    # a cell proved inside its disc: no sampled point at or beyond the radius has that site as least power
    rng = np.random.default_rng(4)
    th = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    proved = 0
    for _ in range(60):
        n = int(rng.integers(5, 60))
        z = rng.standard_normal(n) + 1j * rng.standard_normal(n)
        r2 = (rng.random(n) * rng.choice([0.0, 0.5, 2.0])) ** 2
        radius = rng.random(n) * 2
        inside = covered_beyond(z, r2, radius)
        proved += int(inside.sum())
        for i in np.flatnonzero(inside):
            for t in (1.0, 1.7, 10.0):
                x = z[i] + radius[i] * t * np.exp(1j * th)
                pw = np.abs(x[:, None] - z[None, :]) ** 2 - r2[None, :]
                assert np.all(pw[:, i] > np.delete(pw, i, axis=1).min(axis=1))
    assert proved > 50


@pytest.mark.slow
def test_pitch_5param_pruned_equals_unpruned():
    # five parameters, 7777 plants: clusters of nearly coincident template points at low frequency
    problem = load_spec("specs/pitch_5param.yaml")
    assert problem.plant.n_plants == 7777
    assert_same_bounds(compute_bounds(problem, 5.0, prune=True), compute_bounds(problem, 5.0, prune=False))
