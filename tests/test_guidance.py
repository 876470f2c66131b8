"""Guidance (needed_db, allowed_db, admissible gain, dense hints) against independent oracles."""

import math
import os

import numpy as np
import pytest
from conftest import SPECS
from oracle import violation

import qft
from qft.check import check_design
from qft.expr import Expression
from qft.guidance import (
    admissible_gain,
    allowed_db,
    guidance_at,
    intersect_intervals,
    needed_db,
    stabilizing_gains,
)
from qft.loop import ContinuousLoop

PITCH = os.path.join(SPECS, "pitch.yaml")


def _scaled(loop, k):
    return ContinuousLoop(Expression.parse(f"{k!r}*({loop.controller})"), loop.prefilter)


def test_hand_case_first_order_template():
    # one plant, |L/(1+L)| <= 1.2 at L0 = -1: forbidden 6/11 < l < 6 (-5.26 to 15.56 dB)
    g = guidance_at("stability", [1.0], 1.0, 1.2, -1.0)
    assert g.allowed_db[0][1] == pytest.approx(20 * math.log10(6 / 11), abs=1e-12)
    assert g.allowed_db[1][0] == pytest.approx(20 * math.log10(6.0), abs=1e-12)
    assert g.needed_db == pytest.approx(20 * math.log10(6 / 11), abs=1e-9)
    assert g.other_db == pytest.approx(20 * math.log10(6.0), abs=1e-9)
    assert needed_db(-10.0, g.allowed_db) == 0.0
    assert needed_db(0.0, []) is None
    assert allowed_db([0.0], [math.inf]) == ()


@pytest.fixture(scope="module")
def pitch():
    problem, design = qft.load(PITCH)
    return problem, design.loop(), check_design(problem, design.loop(), points=300, whole_axis=False)


def test_needed_db_reaches_the_allowed_edge(pitch):
    """Re-check with the gain changed by needed_db: that frequency passes (just beyond) and fails (just short)."""
    problem, loop, report = pitch
    d = report.to_dict()
    row = d["design_frequencies"][5]
    assert row["omega"] == 20.0 and row["passed"] is False
    assert row["needed_db"] == pytest.approx(3.61, abs=0.005)        # the figure for eq. 20
    checked = 0
    for s, spec in zip(report.specs, problem.specs):
        for r in s.design_frequencies:
            if not r.applies or r.passed or r.needed_db is None:
                continue
            w = r.omega
            P = problem.plant.freqresp(np.array([w]))[:, 0]
            L0 = complex(loop.controller_response(np.array([w]))[0] * P[0])
            W = float(spec.limit(w))
            for eps, ok in ((1e-3, True), (-1e-3, False)):
                k = 10 ** ((r.needed_db + eps * math.copysign(1.0, r.needed_db)) / 20)
                v = violation(spec.type, P, P[0], W, abs(L0) * k, np.angle(L0))[0]
                assert (v <= 1e-12) == ok, (spec.label, w, eps, v)
            checked += 1
    assert checked >= 1
    # the allowed intervals hold the current |L0| exactly when the row passes
    for row in d["design_frequencies"]:
        inside = any((a is None or a <= row["mag_db"]) and (b is None or row["mag_db"] <= b)
                     for a, b in row["allowed_db"])
        assert inside == (row["needed_db"] == 0.0)


def test_allowed_db_against_the_brute_force_scan(pitch):
    problem, loop, _ = pitch
    w = 20.0
    spec = problem.spec("stability")
    P = problem.plant.freqresp(np.array([w]))[:, 0]
    L0 = complex(loop.controller_response(np.array([w]))[0] * P[0])
    g = guidance_at("stability", P, P[0], float(spec.limit(w)), L0)
    db = np.linspace(-40, 40, 8001)
    ok = violation("stability", P, P[0], float(spec.limit(w)), 10 ** (db / 20), np.angle(L0)) <= 0
    mine = np.array([any(a <= x <= b for a, b in g.allowed_db) for x in db])
    edge = np.array([min(abs(x - e) for iv in g.allowed_db for e in iv if math.isfinite(e)) for x in db])
    assert np.all((mine == ok) | (edge < 0.02))


def _oracle_admissible(problem, loop, k):
    """Every spec at every design frequency (closed loops evaluated directly) and every plant stable (np.roots)."""
    omega = problem.frequencies
    P = problem.plant.freqresp(omega)
    C = k * loop.controller_response(omega)
    L = C[None, :] * P
    for spec in problem.specs:
        m = spec.applies(omega)
        W = spec.limit(omega)
        T = np.abs(L / (1 + L))
        if spec.type == "stability":
            q = T.max(axis=0)
        elif spec.type == "input_disturbance":
            q = np.abs(P / (1 + L)).max(axis=0)
        elif spec.type == "tracking":
            q = T.max(axis=0) / T.min(axis=0)
        else:
            raise AssertionError(spec.type)
        if np.any((q > W * (1 + 1e-9)) & m):
            return False
    Cr = loop.controller.rational()
    for i in range(problem.plant.n_plants):
        r = problem.plant.rational(i)
        poles = np.roots(np.polyadd(k * np.polymul(Cr.num, r.num), np.polymul(Cr.den, r.den)))
        if np.any(poles.real >= -1e-9):
            return False
    return True


@pytest.mark.parametrize("name", ["pitch.yaml", "pitch_handshaped.yaml"])
def test_admissible_gain_against_a_scan(name):
    problem, design = qft.load(os.path.join(SPECS, name))
    loop = design.loop()
    g = admissible_gain(problem, loop)
    assert g.intervals is not None and g.reason is None
    ks = np.geomspace(1e-3, 1e3, 97)
    for k in ks:
        mine = any(a <= k <= b for a, b in g.intervals)
        near = any(abs(math.log10(k / e)) < 2e-3 for iv in g.intervals for e in iv if 0 < e < math.inf)
        if not near:
            assert mine == _oracle_admissible(problem, loop, k), k
    report = check_design(problem, loop, points=200, whole_axis=False)
    design_ok = all(r.passed for r in report.design_frequencies) and report.stability.passed
    assert g.contains_current == design_ok


def test_stabilizing_gains_hand_cases():
    P = Expression.parse("1/(s*(s + 1)*(s + 2))").rational()
    (a, b), = stabilizing_gains([P], Expression.parse("1").rational())
    assert a == 0.0 and b == pytest.approx(6.0, rel=1e-12)
    # conditionally stable: (s + 1)^2/(s^3) ... unstable for small k, stable above a crossing gain
    Q = Expression.parse("(s + 1)^2/s^3").rational()
    iv = stabilizing_gains([Q], Expression.parse("1").rational())
    for k in np.geomspace(1e-2, 1e2, 81):
        poles = np.roots(np.polyadd(k * Q.num, Q.den))
        ok = bool(np.all(poles.real < -1e-9))
        near = any(abs(math.log10(k / e)) < 1e-3 for v in iv for e in v if 0 < e < math.inf)
        if not near:
            assert any(lo < k < hi for lo, hi in iv) == ok, k


def test_dead_time_gives_a_reason(tmp_path):
    from conftest import write_spec

    def mutate(d):
        d["plant"]["expression"] = "exp(-0.01*s)/(Iyy*s^2*(km*s + 1))"
    problem, design = qft.load(write_spec(tmp_path, mutate))
    g = admissible_gain(problem, design.loop())
    assert g.intervals is None and "dead time" in g.reason
    assert g.to_dict()["intervals"] is None


def test_intersect_intervals():
    assert intersect_intervals([(0.0, math.inf)], [(1.0, 2.0), (3.0, math.inf)]) == [(1.0, 2.0), (3.0, math.inf)]
    assert intersect_intervals([(0.0, 1.0)], [(2.0, 3.0)]) == []


def test_dense_hint_meets_the_spec_at_that_frequency(pitch):
    """Raise |L0| by the stability hint at the worst frequency: every plant meets |T| <= W there."""
    problem, loop, report = pitch
    s = report.spec("stability")
    assert not s.dense_passed and s.worst.needed_db is not None
    assert ("raise" if s.worst.needed_db > 0 else "lower") in s.worst.hint
    w = s.worst.omega
    P = problem.plant.freqresp(np.array([w]))[:, 0]
    for eps, ok in ((1e-3, True), (-1e-3, False)):
        k = 10 ** ((s.worst.needed_db + eps * math.copysign(1.0, s.worst.needed_db)) / 20)
        L = k * loop.controller_response(np.array([w]))[0] * P
        assert (np.abs(L / (1 + L)).max() <= 1.2) == ok
    # tracking with the prefilter: lower |F| by the hint, every |F T| inside [TL, TU] there
    t = report.spec("tracking")
    assert t.worst.needed_db == pytest.approx(t.worst.margin_db, abs=1e-6) and "|F|" in t.worst.hint
    text = report.to_text()
    assert "raise |L0| by 3.61 dB" in text and "admissible gain factors" in text


def test_stabilizing_gains_of_a_vanishing_controller_do_not_crash():
    """A gain of 1e-200 on the sampled pitch loop: coefficient ratios beyond float range (guidance only)."""
    from qft_cli.main import run

    assert run(["check", "specs/pitch_sampled.yaml", "--points", "200", "--controller", "1e-200"]) == 1


def _same_intervals(a, b, rel=1e-12):
    """Two unions of gain intervals equal up to the rounding of their crossing gains (``rel``)."""
    assert len(a) == len(b), (a, b)
    for (a0, a1), (b0, b1) in zip(a, b):
        for x, y in ((a0, b0), (a1, b1)):
            assert x == y or abs(x - y) <= rel * max(abs(x), abs(y)), (a, b)


@pytest.mark.parametrize("name", ["pitch.yaml", "flexible_mode.yaml", "roll.yaml", "pitch_sampled.yaml"])
def test_batched_stabilizing_gains_equal_the_family_test(name):
    """The per-plant pieces in one eigenvalue call give the reference path's set (one family test per piece)."""
    from qft.expr import Rational
    from qft.guidance import _stabilizing_gains_reference

    problem, design = qft.load(os.path.join(SPECS, name))
    C = design.loop().controller.rational()
    plants = [problem.plant.rational(i) for i in range(problem.plant.n_plants)]
    for k in (1e-3, 0.1, 1.0, 10.0, 1e3):         # gains that put the family on either side of its crossings
        Ck = Rational(k * np.asarray(C.num), C.den, 0.0)
        _same_intervals(stabilizing_gains(plants, Ck), _stabilizing_gains_reference(plants, Ck))


def test_batched_stabilizing_gains_with_degree_drops_and_conditional_stability():
    """Plants of different degrees (a leading coefficient 0 for some), a conditionally stable member."""
    from qft.guidance import _stabilizing_gains_reference

    exprs = ["1/(s*(s + 1)*(s + 2))", "1/(s*(s + 1))", "(s + 1)^2/s^3", "(s + 3)/((s + 1)*(s - 1))",
             "1/((s + 1)*(s^2 + 0.2*s + 4))", "(s + 10)/(s^2*(s + 0.5))", "(1 - 0.1*s)/(s*(s + 2))"]
    one = Expression.parse("1").rational()
    plants = [Expression.parse(e).rational() for e in exprs]
    for i in range(len(plants)):
        for j in range(i, len(plants)):
            fam = plants[i:j + 1]
            _same_intervals(stabilizing_gains(fam, one), _stabilizing_gains_reference(fam, one))
    # against root scans of every member
    iv = stabilizing_gains(plants[:2] + plants[4:5], one)
    for k in np.geomspace(1e-2, 1e2, 61):
        ok = all(np.all(np.roots(np.polyadd(k * P.num, P.den)).real < -1e-9) for P in plants[:2] + plants[4:5])
        near = any(abs(math.log10(k / e)) < 1e-3 for v in iv for e in v if 0 < e < math.inf)
        if not near:
            assert any(lo < k < hi for lo, hi in iv) == ok, k


def test_admissible_gain_batched_equals_the_per_plant_path():
    """The checker's path (the plant set's batched rational form) against the per-plant rationals and the
    reference stabilizing set, on the pitch family refined to 10 x 10 (101 plants)."""
    import dataclasses

    from qft.guidance import _stabilizing_gains_reference, design_frequency_gains
    from qft.plant import Plant

    problem, design = qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    params = tuple(dataclasses.replace(q, points=10) for q in problem.plant.parameters)
    problem = dataclasses.replace(problem, plant=Plant.from_parameters(problem.plant.expression, params))
    loop = design.loop()
    g = admissible_gain(problem, loop)
    plants = [problem.plant.rational(i) for i in range(problem.plant.n_plants)]
    ref = intersect_intervals(design_frequency_gains(problem, loop),
                              _stabilizing_gains_reference(plants, loop.controller.rational()))
    assert g.intervals is not None and len(ref) >= 1
    _same_intervals(list(g.intervals), ref)


def test_admissible_gain_is_reported_above_a_thousand_plants():
    """The report's guidance field at 1090 plants (33 x 33 + nominal): computed, and k = 1 inside it for
    the passing hand-shaped design."""
    import dataclasses

    from qft.plant import Plant

    problem, design = qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    params = tuple(dataclasses.replace(q, points=33) for q in problem.plant.parameters)
    problem = dataclasses.replace(problem, plant=Plant.from_parameters(problem.plant.expression, params))
    rep = check_design(problem, design.loop(), points=200, whole_axis=False)
    d = rep.to_dict()["controller"]
    assert problem.plant.n_plants > 1000
    assert d["admissible_gain"] is not None, d
    assert rep.passed and any(a <= 1.0 <= (math.inf if b is None else b) for a, b in d["admissible_gain"])


def test_stabilizing_gains_within_a_window_equal_the_full_set_there():
    """Restricting the tested pieces to those meeting [lo, hi] (the admissible gain's design-frequency hull):
    the same set inside [lo, hi] as testing every piece, windows placed on and between crossing gains;
    and the pitch_5param corner family's admissible gain equals the full set intersected with its
    design-frequency set (also for gains that leave it empty or far from 1)."""
    import dataclasses

    from qft.batchrational import polymul_rows
    from qft.guidance import _stabilizing_gains_rows, design_frequency_gains
    from qft.plant import Plant

    problem, design = qft.load(os.path.join(SPECS, "pitch_5param.yaml"))
    params = tuple(dataclasses.replace(q, points=2) for q in problem.plant.parameters)
    problem = dataclasses.replace(problem, plant=Plant.from_parameters(problem.plant.expression, params))
    C0 = ("(s/10.332+1)*(s/2.1596+1)*(s/0.92396+1)/s*(s^2/453.44^2 + 2*5.569*s/453.44 + 1)"
          "/(s^2/453.44^2 + 2*0.457*s/453.44 + 1)/(s/93.006+1)")
    br = problem.plant.batch_rational()
    for gain in ("0.5986", "0.05", "3.0"):
        loop = design.with_filters(controller=f"{gain}*{C0}").loop()
        C = loop.controller.rational()
        n = br.num.shape[0]
        N = polymul_rows(np.broadcast_to(C.num, (n, C.num.size)), br.num)
        D = polymul_rows(np.broadcast_to(C.den, (n, C.den.size)), br.den)
        N = np.c_[np.zeros((n, D.shape[1] - N.shape[1])), N]
        full = _stabilizing_gains_rows(N, D)
        edges = sorted({e for iv in full for e in iv if 0 < e < math.inf})
        assert edges                                   # the family has crossing gains to place windows on
        windows = [(edges[0], edges[-1]), (edges[0] * 0.9, edges[0] * 1.1), (0.0, edges[0] / 2),
                   (edges[-1] * 2, math.inf), (edges[0], edges[0])]
        for w in windows:
            part = _stabilizing_gains_rows(N, D, w)
            assert intersect_intervals(part, [w]) == intersect_intervals(full, [w]), (gain, w)
        df = design_frequency_gains(problem, loop)
        assert admissible_gain(problem, loop).intervals == tuple(intersect_intervals(df, full))
