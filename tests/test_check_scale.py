"""The batched checker (rational dense evaluation in blocks, refinement near the worst, batched
stability with the interval Routh count) against the per-plant paths it replaces on large sets."""

import dataclasses

import numpy as np
import pytest

import qft
import qft.check as qc
import qft.routh as rt
from qft.certify.nyquist import rhp_root_count
from qft.loop import continuous_stability
from qft.plant import Plant
from qft.routh import companion_roots_real_max, routh_counts


def scaled(path, points, controller=None):
    problem, design = qft.load(path)
    params = tuple(dataclasses.replace(q, points=points) for q in problem.plant.parameters)
    problem = dataclasses.replace(problem, plant=Plant.from_parameters(problem.plant.expression, params))
    return problem, (design if controller is None else design.with_filters(controller=controller))


def test_routh_counts_equal_the_exact_rational_count():
    rng = np.random.default_rng(0)
    decided = 0
    for deg in range(1, 9):
        polys = []
        for _ in range(60):
            re = rng.normal(size=deg) * rng.choice([0.1, 1, 10])
            pairs = re[: deg // 2] + 1j * rng.normal(size=deg // 2) * rng.choice([0, 1])
            roots = np.r_[pairs, np.conj(pairs), re[2 * (deg // 2):]]
            polys.append(np.real(np.poly(roots)) * rng.choice([-1, 1]) * rng.lognormal())
        polys.append(np.poly([1j, -1j, -1.0] + [-2.0] * (deg - 3)) if deg >= 3 else np.poly([-1.0] * deg))
        counts = routh_counts(np.array(polys))
        for p, z in zip(polys, counts):
            exact, axis = rhp_root_count(p)
            if z >= 0:
                decided += 1
                assert z == exact and axis == 0
            else:
                assert True              # undecided rows go to the exact count in family_stability
    assert decided > 400
    # an axis root is never decided by the intervals
    assert routh_counts(np.array([[1.0, 1.0, 1.0, 1.0]]))[0] == -1


def test_companion_roots_match_np_roots():
    rng = np.random.default_rng(1)
    c = rng.normal(size=(50, 6))
    re, mag = companion_roots_real_max(c)
    for row, a, b in zip(c, re, mag):
        r = np.roots(row)
        assert abs(r.real.max() - a) < 1e-9 * max(1, abs(a)) and abs(np.abs(r).max() - b) < 1e-9 * max(1, b)


@pytest.mark.parametrize("path,points,controller", [
    ("specs/pitch_handshaped.yaml", 12, None),
    ("specs/pitch.yaml", 12, None),
    ("specs/pitch_handshaped.yaml", 12, "60*(s/6 + 1)^2*(s + 1)/s/(s/300 + 1)^2"),    # unstable family
    ("specs/toolbox_ex2_auto.yaml", None, None),
    ("specs/pitch.yaml", None, None),                                                   # 37 plants
    ("specs/pitch_handshaped.yaml", 3, "60*(s/6 + 1)^2*(s + 1)/s/(s/300 + 1)^2"),      # 10 plants, unstable
])
def test_batched_stability_equals_per_plant(monkeypatch, path, points, controller):
    if points is None:
        problem, design = qft.load(path)
    else:
        problem, design = scaled(path, points, controller)
    C = design.loop().controller
    fast = continuous_stability(problem.plant, C)
    assert fast.plants[0].how.startswith("exact root count (Routh array")
    monkeypatch.setattr(rt, "BATCH_STABILITY_MIN", 10 ** 9)
    slow = continuous_stability(problem.plant, C)
    assert fast.passed == slow.passed and fast.nominal_stable == slow.nominal_stable
    assert [r.stable for r in fast.plants] == [r.stable for r in slow.plants]
    assert [u.parameters for u in fast.unstable_plants] == [u.parameters for u in slow.unstable_plants]
    assert fast.method == slow.method
    assert abs(fast.max_pole_real - slow.max_pole_real) <= 1e-9 * max(1.0, abs(slow.max_pole_real))


@pytest.mark.parametrize("path,points", [("specs/pitch_handshaped.yaml", 18), ("specs/pitch.yaml", 18)])
def test_rational_dense_columns_equal_the_expression_path(monkeypatch, path, points):
    problem, design = scaled(path, points)             # 325 plants: the rational block path
    loop = design.loop()
    grid = qc.dense_grid(problem)
    for spec in problem.specs:
        for spread in ((False, True) if spec.type == "tracking" else (False,)):
            fast = qc._columns(problem, loop, spec, grid, spread)
            monkeypatch.setattr(qc, "FAST_DENSE_MIN_PLANTS", 10 ** 9)
            slow = qc._columns(problem, loop, spec, grid, spread)
            monkeypatch.undo()
            np.testing.assert_allclose(fast[0], slow[0], atol=1e-9)            # dB
            np.testing.assert_allclose(fast[2], slow[2], rtol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("path,points", [("specs/pitch_handshaped.yaml", 18), ("specs/pitch.yaml", 18)])
def test_large_family_check_same_verdicts(monkeypatch, path, points):
    problem, design = scaled(path, points)
    fast = qc.check_design(problem, design, whole_axis=False)
    monkeypatch.setattr(qc, "FAST_DENSE_MIN_PLANTS", 10 ** 9)
    monkeypatch.setattr(rt, "BATCH_STABILITY_MIN", 10 ** 9)
    slow = qc.check_design(problem, design, whole_axis=False)
    assert fast.passed == slow.passed and fast.stability.passed == slow.stability.passed
    for a, b in zip(fast.specs, slow.specs):
        assert a.passed == b.passed and a.dense_passed == b.dense_passed
        assert abs(a.worst.margin_db - b.worst.margin_db) < 1e-3


@pytest.mark.parametrize("path", ["specs/pitch.yaml", "specs/flexible_mode.yaml", "specs/toolbox_ex2.yaml"])
def test_batch_rational_equals_per_plant_rational(path):
    plant = qft.load(path)[0].plant
    br = plant.batch_rational()
    assert br is not None and br.regular.all()
    for i in range(0, plant.n_plants, max(1, plant.n_plants // 40)):
        r = plant.rational(i)
        np.testing.assert_array_equal(np.trim_zeros(br.num[i], "f"), r.num)
        np.testing.assert_array_equal(np.trim_zeros(br.den[i], "f"), r.den)
        assert br.delay[i] == r.delay


def test_fast_freqresp_equals_the_expression_evaluator(monkeypatch):
    import qft.plant as qp

    problem, _ = scaled("specs/pitch_handshaped.yaml", 30)
    w = np.geomspace(1e-3, 4e3, 300)
    fast = problem.plant.freqresp(w)                       # 901 x 300 values: the rational path
    monkeypatch.setattr(qp, "FAST_FREQRESP_MIN", 10 ** 12)
    slow = problem.plant.freqresp(w)
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=0)
