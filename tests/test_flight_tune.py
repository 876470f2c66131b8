"""Tuning the position controllers (qft.flight.tune): the optimizer's bookkeeping, seeds, budgets, and an oracle."""

import copy
import os

import numpy as np
import pytest
from conftest import SPECS

from qft.errors import SpecError
from qft.flight import batch, load_flight_spec, tune
from qft.flight.run import _exported_filters

FLIGHT = os.path.join(SPECS, "quadrotor.yaml")
#: A tiny search: 2 x 3 vectors per generation, two generations, 1.5 s of the square.
TINY = tune.TuneSettings(popsize=2, generations=2, seed=3)


@pytest.fixture(scope="module")
def short():
    fl = copy.deepcopy(load_flight_spec(FLIGHT))
    fl["scenarios"]["square"]["duration_s"] = 1.5
    _, export = _exported_filters(fl["_design_path"], 400.0, "tustin")
    return fl, export


def test_objective_hand_case_and_divergence():
    h = {"xd": np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]]), "x": np.array([[1.0, 1.0, 1.0], [np.nan, 0.0, 0.0]]),
         "yd": np.zeros((2, 3)), "y": np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])}
    j = tune.objective(h)
    # row 0: x MSE 5/3, y MSE 1 -> 4/3; row 1: not finite -> the divergence score
    assert j[0] == pytest.approx(0.5 * (5.0 / 3.0 + 1.0), rel=1e-15)
    assert j[1] == tune.DIVERGED


def test_parameters_go_where_the_controllers_read_them(short):
    fl, _ = short
    f2 = tune.with_parameters(fl, "fuzzy", (2.0, 0.5, 12.0))
    assert f2["fuzzy"]["x"]["error_step_m"] == f2["fuzzy"]["y"]["error_step_m"] == 2.0
    assert f2["fuzzy"]["y"]["output_step_deg"] == 12.0 and f2["fuzzy"]["z"] == fl["fuzzy"]["z"]
    assert fl["fuzzy"]["x"]["error_step_m"] == 3.0                       # the original untouched
    c2 = tune.with_parameters(fl, "ardupilot", (0.5, 3.0, 20.0))
    assert c2["baseline"]["position"]["max_tilt_deg"] == 20.0 and c2["baseline"]["position"]["z_vel_p"] == 5.0
    assert tune.start_vector(fl, "ardupilot") == (1.0, 2.0, 30.0)
    with pytest.raises(ValueError, match="expected 3 values"):
        tune.with_parameters(fl, "fuzzy", (1.0, 2.0))
    with pytest.raises(SpecError, match="expected one of fuzzy, ardupilot"):
        tune.start_vector(fl, "pid")


@pytest.mark.slow
@pytest.mark.skipif(not batch.HAVE_NUMBA, reason="numba not installed (the fast extra)")
def test_tuner_never_worse_than_its_start_same_flights_and_reproducible(short):
    fl, export = short
    seen = []
    fz = tune.tune_position(fl, export, "fuzzy", TINY, progress=seen.append)
    cs = tune.tune_position(fl, export, "ardupilot", TINY)
    per_gen = TINY.popsize * 3
    for r in (fz, cs):
        assert r.flights == per_gen * (TINY.generations + 1) and r.generations == TINY.generations
        assert not r.budget_exhausted
        assert r.best_objective <= r.start_objective
        assert list(r.history) == sorted(r.history, reverse=True)        # the best never gets worse
        for lo_hi, v in zip(tune.SPACES[r.position], r.best):
            assert lo_hi[1] * (1 - 1e-12) <= v <= lo_hi[2] * (1 + 1e-12)
    assert fz.flights == cs.flights
    assert [p.flights for p in seen] == [per_gen * (g + 1) for g in range(TINY.generations + 1)]
    # the start's objective and the best's, recomputed apart from the optimizer
    again = tune.evaluate_batched(fl, export, "qft", "fuzzy", np.array([fz.start, fz.best]))
    assert again[0] == pytest.approx(fz.start_objective, rel=1e-12)
    assert again[1] == pytest.approx(fz.best_objective, rel=1e-12)
    # the same seed, the same search
    twin = tune.tune_position(fl, export, "fuzzy", TINY)
    assert (twin.best, twin.best_objective, twin.history, twin.flights) == (fz.best, fz.best_objective, fz.history,
                                                                            fz.flights)
    other = tune.tune_position(fl, export, "fuzzy", tune.TuneSettings(popsize=2, generations=2, seed=4))
    assert other.best != fz.best                                          # the seed matters


@pytest.mark.slow
@pytest.mark.skipif(not batch.HAVE_NUMBA, reason="numba not installed (the fast extra)")
def test_tuned_objective_equals_the_reference_loop(short):
    # oracle: the batched objective of a parameter vector against the per-case reference loop
    fl, export = copy.deepcopy(short[0]), short[1]
    fl["scenarios"]["square"]["duration_s"] = 0.4
    for att, pos, vec in (("qft", "fuzzy", (1.3, 1.5, 17.4)), ("ardupilot", "ardupilot", (1.6, 1.8, 36.0))):
        got = tune.evaluate_batched(fl, export, att, pos, np.array([vec]))[0]
        want = tune.evaluate_reference(fl, export, att, pos, vec)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), (att, pos)


@pytest.mark.skipif(not batch.HAVE_NUMBA, reason="numba not installed (the fast extra)")
def test_budget_stops_before_the_next_generation(short):
    fl, export = short
    s = tune.TuneSettings(popsize=2, generations=3, seed=0, budget_s=0.0)
    r = tune.tune_position(fl, export, "ardupilot", s)
    assert r.budget_exhausted and r.generations == 1 and r.flights == 2 * s.popsize * 3
    assert r.to_dict()["settings"]["budget_s"] == 0.0


@pytest.mark.skipif(not batch.HAVE_NUMBA, reason="numba not installed (the fast extra)")
def test_family_rows_match_the_simulate_comparison(short):
    from qft.flight.run import fly_many

    fl = copy.deepcopy(short[0])
    fl["family"] = {"inertia_points": 2, "km_points": 1, "spread": 0.25}
    rows = tune.fly_family(fl, short[1], [("a", "qft", "fuzzy", None), ("b", "qft", "ardupilot", (1.0, 2.0, 30.0))])
    ref = fly_many(fl, "square", short[1], [("qft", "fuzzy"), ("qft", "ardupilot")])
    for row, run in zip(rows, [("qft", "fuzzy"), ("qft", "ardupilot")]):
        assert row.cases == 2 and row.diverged == 0
        for axis, s in ref[run][1]["summary"].items():    # no corner in 1.5 s: shared and own set points agree
            assert row.mse_mean[axis] == pytest.approx(s["mse_mean"], rel=1e-12, abs=1e-15)


def test_a_case_that_falls_away_has_left_the_square():
    from qft.flight.tune import LEFT_MSE_M2, _left

    x = np.array([0.1, 0.1, 200.0, np.nan, 0.1])
    y = np.array([0.1, 0.1, 0.1, 0.1, 0.1])
    z = np.array([1e-4, 2 * LEFT_MSE_M2, 1e-4, 1e-4, LEFT_MSE_M2])
    assert _left(x, y, z).tolist() == [False, True, True, True, False]
