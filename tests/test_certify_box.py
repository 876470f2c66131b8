"""Certification over the continuous parameter box (qft.certify.interval, qft.certify.box).

Oracles: the enclosures against dense and random point evaluations
(``Expression.evaluate``, ``Expression.rational``); a hand-computed first-order
case (``|T| = k/|jw + a + k|``, largest ``2/3`` at ``w = 0``, ``k = 2``, ``a = 1``);
counterexamples re-evaluated directly and unstable plants confirmed by
closed-loop roots (``qft.loop.continuous_stability``).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import qft
from qft.certify.box import BoxVerdict, certify_box, certify_box_stability
from qft.certify.interval import Disc, enclose, power_law, rational_enclosure
from qft.check import check_design, closed_loop_values
from qft.expr import Expression
from qft.loop import ContinuousLoop, continuous_stability
from qft.plant import Parameter, Plant
from qft.spec import Problem, Spec

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PITCH = os.path.join(ROOT, "specs", "pitch_handshaped.yaml")
FLEX = os.path.join(ROOT, "specs", "flexible_mode.yaml")
#: the gain-stabilized design for the flexible-mode plant (the spec file's comment)
FLEX_ROBUST = "0.015*(s/0.5 + 1)/(s/10 + 1)/(s/30 + 1)^2"

# --- disc arithmetic -------------------------------------------------------------------
finite = st.floats(-1e3, 1e3, allow_nan=False)
radius = st.floats(0, 10, allow_nan=False)


def _disc_and_point(c_re, c_im, r, u, v):
    """A disc and a point of it (``(u, v)`` in the unit square mapped into the disc)."""
    d = Disc(np.array(complex(c_re, c_im)), np.array(r))
    rho, phi = math.sqrt(u) * r * (1 - 1e-9), 2 * math.pi * v
    return d, complex(c_re, c_im) + rho * complex(math.cos(phi), math.sin(phi))


unit = st.floats(0, 1)


@settings(max_examples=300, deadline=None)
@given(finite, finite, radius, unit, unit, finite, finite, radius, unit, unit, st.integers(-4, 5))
def test_disc_operations_contain_the_exact_results(a, b, r1, u1, v1, c, d, r2, u2, v2, n):
    x, px = _disc_and_point(a, b, r1, u1, v1)
    y, py = _disc_and_point(c, d, r2, u2, v2)
    assume(bool(x.contains(px)) and bool(y.contains(py)))     # a point rounded out of its disc is no test
    assert (x + y).contains(px + py)
    assert (x - y).contains(px - py)
    assert (x * y).contains(px * py)
    if abs(py) > 0:
        inv = y.inverse()
        assert not inv.bounded or inv.contains(1 / py)
        q = x / y
        assert not q.bounded or q.contains(px / py)
    if px != 0 or n >= 0:
        p = x.power(n)
        assert not p.bounded or p.contains(px ** n)
    if abs(a) < 50 and abs(b) < 50 and r1 < 5:
        assert x.exp().contains(np.exp(px))


def test_division_by_a_disc_holding_zero_is_unbounded():
    d = Disc.real_interval(-1.0, 2.0)
    assert not bool(d.inverse().bounded)
    assert float(d.inverse().abs_upper()) == math.inf
    assert float(Disc.point(1.0).__truediv__(d).abs_lower()) == 0.0


def test_real_interval_disc_holds_the_segment_with_outward_rounding():
    d = Disc.real_interval(0.1, 0.3)
    for x in np.linspace(0.1, 0.3, 101):
        assert d.contains(x)
    # the ends survive a rounding of the centre
    assert d.contains(np.nextafter(0.1, 1)) and d.contains(0.3)


# --- enclosures of expressions over boxes ------------------------------------------------
EXPRESSIONS = [
    ("1/(Iyy*s^2*(km*s + 1))", {"Iyy": (0.005, 0.02), "km": (0.05, 0.2)}),
    ("k/(J*s^2) * (wn^2)/(s^2 + 2*zeta*wn*s + wn^2)",
     {"k": (0.5, 2.0), "J": (0.005, 0.02), "wn": (10.0, 80.0), "zeta": (0.01, 0.3)}),
    ("k*exp(-tau*s)/(T*s + 1)", {"k": (1.0, 3.0), "tau": (0.0, 0.5), "T": (0.1, 2.0)}),
    ("(a*s - 1)^3/(s + b)^-2 - a/(s^2 + b*s + 4) + 2", {"a": (-1.0, 2.0), "b": (0.5, 3.0)}),
]


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(range(len(EXPRESSIONS))), st.lists(unit, min_size=10, max_size=10),
       st.floats(-2, 2.5), st.floats(0, 0.5), st.booleans())
def test_enclosure_contains_random_points_of_random_sub_boxes(which, fr, log_w, log_span, invert):
    text, outer = EXPRESSIONS[which]
    expr = Expression.parse(text)
    names = sorted(outer)
    box = {}
    for i, n in enumerate(names):
        lo, hi = outer[n]
        a, b = sorted((lo + fr[2 * i] * (hi - lo), lo + fr[2 * i + 1] * (hi - lo)))
        box[n] = (a, b)
    w_lo = 10.0 ** log_w
    w_hi = w_lo * 10.0 ** log_span
    d = enclose(expr, box, (w_lo, w_hi), invert=invert)
    rng = np.random.default_rng(abs(hash((which, tuple(fr), log_w))) % 2 ** 32)
    env = {n: rng.uniform(*box[n], 200) for n in names}
    env_c = {n: np.r_[env[n], [box[n][0], box[n][1]]] for n in names}   # and two corners
    w = np.r_[rng.uniform(w_lo, w_hi, 200), [w_lo, w_hi]]
    with np.errstate(all="ignore"):
        v = np.asarray(expr.evaluate(1j * w, env_c))
        v = 1 / v if invert else v
    ok = np.isfinite(v)
    if d.bounded:
        assert np.all(d.contains(v[ok]))


def test_pitch_plant_enclosure_contains_a_dense_sample():
    expr = Expression.parse("1/(Iyy*s^2*(km*s + 1))")
    box = {"Iyy": (0.009225, 0.015375), "km": (0.075, 0.125)}
    I, K = np.meshgrid(np.linspace(*box["Iyy"], 40), np.linspace(*box["km"], 40), indexing="ij")
    for w_lo, w_hi in [(0.01, 0.02), (1.0, 1.5), (8.0, 9.0), (100.0, 400.0)]:
        tight = w_hi / w_lo < 2
        w = np.linspace(w_lo, w_hi, 25)
        v = expr.evaluate(1j * w[None, None, :], {"Iyy": I[..., None], "km": K[..., None]})
        d = enclose(expr, box, (w_lo, w_hi))
        assert d.bounded and np.all(d.contains(v))
        # and not uselessly wide: the radius is within 3x of the sample's spread
        assert not tight or float(d.radius) <= 3.0 * float(np.abs(v - d.centre).max())


def test_rational_enclosure_holds_the_rational_form_of_every_sampled_plant():
    text, box = EXPRESSIONS[1]
    expr = Expression.parse(text)
    r = rational_enclosure(expr, box)
    rng = np.random.default_rng(7)
    for _ in range(200):
        env = {n: rng.uniform(*box[n]) for n in box}
        exact = expr.rational(env)
        for poly, coeffs in ((r.num, exact.num[::-1]), (r.den, exact.den[::-1])):
            assert coeffs.size <= poly.lo.size
            assert np.all(poly.lo[: coeffs.size] <= coeffs) and np.all(coeffs <= poly.hi[: coeffs.size])


@pytest.mark.parametrize("high", [True, False])
def test_power_law_tails_bound_sampled_magnitudes(high):
    text, box = EXPRESSIONS[1]
    expr = Expression.parse(text)
    w_end = 2000.0 if high else 0.05
    law = power_law(rational_enclosure(expr, box), w_end, high)
    assert law.q == (-4 if high else -2)
    rng = np.random.default_rng(3)
    env = {n: rng.uniform(*box[n], (300, 1)) for n in box}
    w = np.geomspace(w_end, w_end * 1e3, 50) if high else np.geomspace(w_end * 1e-3, w_end, 50)
    m = np.abs(expr.freqresp(w[None, :], env))
    assert np.all(m <= law.hi * w ** law.q) and np.all(m >= law.lo * w ** law.q)
    assert law.lo > 0


# --- a hand-computed case ---------------------------------------------------------------------
def _first_order_problem(weight):
    """``P = k/(s + a)``, ``k, a`` in [1, 2], ``C = 1``: ``|T| = k/|jw + a + k|``, largest 2/3 (w = 0, k = 2, a = 1)."""
    expr = Expression.parse("k/(s + a)")
    plant = Plant.from_parameters(expr, [Parameter("k", 1.5, 1.0, 2.0, 2), Parameter("a", 1.5, 1.0, 2.0, 2)])
    spec = Spec("stability", "T", weight=Expression.parse(repr(weight)))
    return Problem("first order", plant, np.array([0.1, 1.0, 10.0]), (spec,)), ContinuousLoop(Expression.parse("1"))


def test_hand_case_proved_above_two_thirds_over_the_whole_axis():
    problem, loop = _first_order_problem(0.67)
    v = certify_box(problem, loop, time_budget_s=5.0)
    assert v.status == "proved", v
    s = v.specs[0]
    assert s.whole_axis and s.omega_span[0] <= 0.01 and s.omega_span[1] >= 100.0
    assert s.worst_margin_db == pytest.approx(20 * math.log10(0.67 / (2 / 3)), abs=2e-3)


def test_hand_case_refuted_below_two_thirds_with_the_corner_plant():
    problem, loop = _first_order_problem(0.66)
    v = certify_box(problem, loop, time_budget_s=5.0)
    assert v.status == "refuted"
    ce = v.counterexample
    assert ce is not None and ce.value > ce.limit == pytest.approx(0.66)
    assert ce.parameters["k"] > 1.9 and ce.parameters["a"] < 1.1
    k, a = ce.parameters["k"], ce.parameters["a"]
    assert ce.value == pytest.approx(k / abs(1j * ce.omega + a + k), rel=1e-12)


def test_hand_case_stability_proved_and_refuted():
    problem, loop = _first_order_problem(1.0)
    assert certify_box_stability(problem, loop, 5.0).status == "proved"
    # C = -1.5: the closed-loop pole -(a - 1.5 k) is unstable for part of the box, not at every grid corner
    plant = Plant.from_parameters(problem.plant.expression,
                                  [Parameter("k", 0.5, 0.2, 0.8, 2), Parameter("a", 1.5, 1.0, 2.0, 2)])
    problem2 = Problem("first order", plant, problem.frequencies, problem.specs)
    v = certify_box_stability(problem2, ContinuousLoop(Expression.parse("-1.5")), 5.0)
    assert v.status == "refuted"
    ce = v.counterexample
    assert ce is not None and ce.omega is None and ce.value >= 0
    assert 1.5 * ce.parameters["k"] >= ce.parameters["a"]


# --- the shipped pitch design ------------------------------------------------------------
def test_pitch_handshaped_stability_and_input_disturbance_proved_over_the_box():
    problem, design = qft.load(PITCH)
    loop = design.loop()
    v = certify_box(problem, loop, ["stability", "input_disturbance"], time_budget_s=10.0)
    assert isinstance(v, BoxVerdict)
    assert v.status == "proved", v
    for s in v.specs:
        assert s.whole_axis and s.proven_margin_db == math.inf
    # the worst point found agrees with the grid check (the worst plant is a grid corner)
    report = check_design(problem, loop)
    for s in v.specs:
        grid = next(r for r in report.specs if r.label == s.label).worst.margin_db
        assert s.worst_margin_db == pytest.approx(grid, abs=0.01)
    json.dumps(v.to_dict())
    st_v = certify_box_stability(problem, loop, 10.0)
    assert st_v.status == "proved", st_v.specs[0].method


def test_pitch_handshaped_tracking_proved_over_the_box_although_the_corridor_closes_at_dc():
    # TL(0) = TU(0) = 1 and F(0) T(0) = 1: the corridor closes at DC, margin 3e-9 dB at 0.01 rad/s;
    # the corridor polynomials cancel the DC value symbolically, so the band is proved
    problem, design = qft.load(PITCH)
    v = certify_box(problem, design.loop(), ["tracking"], time_budget_s=10.0)
    s = v.specs[0]
    assert s.status == "proved", s
    assert s.omega_span == (0.01, 400.0) and not s.whole_axis      # tracking: its band only
    assert 0 < s.worst_margin_db < 1e-6


def _random_regions(problem, rng, n, w_lo, w_hi):
    box = {p.name: (min(p.lo, p.hi), max(p.lo, p.hi)) for p in problem.plant.parameters}
    names = problem.plant.names
    lo = np.array([box[k][0] for k in names])
    hi = np.array([box[k][1] for k in names])
    u = rng.random((n, 2, lo.size))
    plo = lo + (hi - lo) * u.min(axis=1)
    phi = lo + (hi - lo) * u.max(axis=1) ** rng.uniform(0.2, 8, (n, lo.size))
    phi = np.maximum(phi, plo)
    lw = rng.uniform(math.log10(w_lo), math.log10(w_hi), (n, 2))
    lw.sort(axis=1)
    lw[:, 1] = lw[:, 0] + (lw[:, 1] - lw[:, 0]) * rng.random(n) ** 3
    return plo, phi, 10 ** lw[:, 0], 10 ** lw[:, 1]


@pytest.mark.parametrize("spec_file", ["pitch_handshaped.yaml", "pitch_auto.yaml", "toolbox_ex2_auto.yaml"])
def test_corridor_bound_is_above_every_sampled_point_of_its_region(spec_file):
    # oracle: direct floating evaluation of max(|F T|/|TU|, |TL|/|F T|) at random points of random regions

    problem, design = qft.load(os.path.join(ROOT, "specs", spec_file))
    loop = design.loop()
    f = problem.frequencies
    _assert_corridor_bound_above_points(problem, loop, np.random.default_rng(7), 400, f.min() / 10, f.max())


def _assert_corridor_bound_above_points(problem, loop, rng, n, w_lo, w_hi, min_degenerate=0):
    """The oracle: direct evaluation at 20 random points of each of ``n`` random regions never exceeds
    the corridor bound, and degenerate regions give the point value to rounding."""
    from qft.certify.box import _Model
    from qft.certify.corridor import CorridorBound

    spec = problem.spec("tracking")
    bound = CorridorBound(problem.plant, loop.controller, loop.prefilter, spec.upper, spec.lower)
    model = _Model(problem, loop, spec)
    plo, phi, wlo, whi = _random_regions(problem, rng, n, w_lo, w_hi)
    ub = bound.upper_ratio(plo, phi, wlo, whi)
    assert np.isfinite(ub).sum() > 100                    # the bound is informative on many regions
    for _ in range(20):
        p = plo + (phi - plo) * rng.random(plo.shape)
        w = wlo * (whi / wlo) ** rng.random(wlo.size)
        ratio, _, _ = model.point(p, w)
        assert np.all(ratio <= ub * (1 + 1e-12)), float(np.max(ratio / ub))
    p = 0.5 * (plo + phi)
    ub0 = bound.upper_ratio(p, p, wlo, wlo)
    ratio, _, _ = model.point(p, wlo)
    ok = np.isfinite(ub0)
    assert ok.sum() > min_degenerate and np.allclose(ub0[ok], ratio[ok], rtol=1e-6)


def _pitch_with_delay(tmp_path, tau):
    """pitch_handshaped with an uncertain dead time exp(-tau s), tau = nominal +-50 %."""
    with open(PITCH, encoding="utf-8") as fh:
        text = fh.read()
    text = text.replace('expression: "1/(Iyy*s^2*(km*s + 1))"', 'expression: "exp(-tau*s)/(Iyy*s^2*(km*s + 1))"')
    text = text.replace('    km:  {nominal: 0.1,     range: ["-25%", "+25%"], points: 6}',
                        '    km:  {nominal: 0.1,     range: ["-25%", "+25%"], points: 6}\n'
                        f'    tau: {{nominal: {tau}, range: ["-50%", "+50%"], points: 2}}')
    assert "tau:" in text and "exp(-tau*s)" in text
    path = tmp_path / f"pitch_delay_{tau}.yaml"
    path.write_text(text)
    return qft.load(str(path))


def test_corridor_bound_with_an_uncertain_dead_time_is_above_every_sampled_point(tmp_path):
    problem, design = _pitch_with_delay(tmp_path, 0.01)
    _assert_corridor_bound_above_points(problem, design.loop(), np.random.default_rng(11), 600, 0.001, 400.0,
                                        min_degenerate=100)


def test_interval_cos_and_sin_contain_every_sampled_value():
    from qft.certify.corridor import _cos, _sin

    rng = np.random.default_rng(3)
    x = rng.uniform(0, 60, (2, 20000)) * rng.random((1, 20000)) ** 2
    lo, hi = x.min(axis=0), x.max(axis=0)
    cl, ch = _cos(lo, hi)
    sl, sh = _sin(lo, hi)
    t = np.linspace(lo, hi, 41)
    assert np.all(np.cos(t) >= cl) and np.all(np.cos(t) <= ch)
    assert np.all(np.sin(t) >= sl) and np.all(np.sin(t) <= sh)
    # tight where no extremum lies inside
    lo, hi = np.array([0.1, 2.0]), np.array([0.2, 3.0])
    assert np.allclose(_cos(lo, hi), (np.cos(hi), np.cos(lo)), atol=1e-14)
    s_lo, s_hi = _sin(np.array([0.1]), np.array([0.2]))
    assert abs(s_lo[0] - np.sin(0.1)) < 1e-14 and abs(s_hi[0] - np.sin(0.2)) < 1e-14


def test_tracking_with_a_dead_time_proved_over_the_box_and_on_the_band_of_each_grid_plant(tmp_path):
    problem, design = _pitch_with_delay(tmp_path, 0.0005)
    loop = design.loop()
    v = certify_box(problem, loop, ["tracking"], time_budget_s=20.0)
    assert v.specs[0].status == "proved", v.specs[0]
    report = check_design(problem, loop, points=300)
    wa = report.spec("tracking").whole_axis
    assert wa.certified and wa.passed and wa.span == (0.01, 400.0) and "each grid plant" in wa.method
    # a longer dead time: the band check refutes with a grid plant, as the dense grid does
    problem, design = _pitch_with_delay(tmp_path, 0.01)
    report = check_design(problem, design.loop(), points=300)
    r = report.spec("tracking")
    assert r.whole_axis.certified and not r.whole_axis.passed and r.whole_axis.margin_db < -1
    assert not r.passed


def test_box_stability_with_a_dead_time_proved_and_confirmed_by_nyquist_on_random_plants(tmp_path):
    # retarded type (strictly proper rational part): zero exclusion applies; oracle: the exact Nyquist
    # count (qft.loop.continuous_stability) on random plants of the box
    problem, design = _pitch_with_delay(tmp_path, 0.002)
    loop = design.loop()
    v = certify_box_stability(problem, loop, 20.0)
    assert v.status == "proved", v.specs[0].method
    assert "retarded type" in v.specs[0].method
    rng = np.random.default_rng(5)
    lo = np.array([min(p.lo, p.hi) for p in problem.plant.parameters])
    hi = np.array([max(p.lo, p.hi) for p in problem.plant.parameters])
    values = lo + (hi - lo) * rng.random((40, lo.size))
    st = continuous_stability(Plant(problem.plant.expression, problem.plant.parameters, values), loop.controller)
    assert st.passed and {r.how for r in st.plants} == {"Nyquist count, exact dead time"}
    # a longer dead time: refuted with a plant the Nyquist count confirms unstable
    problem, design = _pitch_with_delay(tmp_path, 0.01)
    v = certify_box_stability(problem, design.loop(), 20.0)
    assert v.status == "refuted"
    ce = v.specs[0].counterexample
    one = np.array([[ce.parameters[n] for n in problem.plant.names]])
    assert not continuous_stability(Plant(problem.plant.expression, problem.plant.parameters, one),
                                    design.loop().controller).passed


def test_corridor_refutes_a_prefilter_with_the_wrong_dc_gain():
    # F(0) = 1.001 puts |F T| above TU(0) = 1 at the band's low end for every plant: refuted near 0.01 rad/s
    problem, design = qft.load(PITCH)
    loop = design.with_filters(
        prefilter="1.001*(s/100 + 1)*(s/400 + 1)/((s/6 + 1)*(s/10 + 1))").loop()
    v = certify_box(problem, loop, ["tracking"], time_budget_s=10.0)
    s = v.specs[0]
    assert s.status == "refuted" and s.counterexample is not None
    assert s.counterexample.omega < 0.1 and s.counterexample.value > s.counterexample.limit


# --- the flexible mode -------------------------------------------------------------------------
def _grid_rows(problem):
    return {tuple(np.round(r, 12)) for r in problem.plant.values}


def _ratio_at(problem, loop, params, omega):
    P = complex(problem.plant.expression.freqresp(omega, params))
    C = complex(loop.controller.freqresp(omega))
    return float(closed_loop_values("stability", np.array([P]), np.array([C]))[0])


def test_flexible_mode_notches_pass_the_grid_and_are_refuted_between_grid_points():
    problem, design = qft.load(FLEX)
    loop = design.loop()
    assert check_design(problem, loop).passed            # the old grid check: PASS
    v = certify_box(problem, loop, time_budget_s=20.0)
    assert v.status == "refuted"
    ce = v.counterexample
    assert ce is not None
    names = problem.plant.names
    row = tuple(round(ce.parameters[n], 12) for n in names)
    assert row not in _grid_rows(problem)
    assert ce.parameters["wn"] not in (40.0, 50.0, 60.0)
    for p in problem.plant.parameters:
        assert p.lo <= ce.parameters[p.name] <= p.hi
    # direct evaluation of the counterexample
    value = _ratio_at(problem, loop, ce.parameters, ce.omega)
    assert value == pytest.approx(ce.value, rel=1e-12)
    assert value > 1.5 == pytest.approx(ce.limit)


@pytest.mark.slow
def test_flexible_mode_notches_have_unstable_plants_between_grid_points():
    problem, design = qft.load(FLEX)
    loop = design.loop()
    assert continuous_stability(problem.plant, loop.controller).passed     # every grid plant stable
    v = certify_box_stability(problem, loop, 20.0)
    assert v.status == "refuted"
    ce = v.counterexample
    assert ce is not None and ce.omega is None
    one = Plant(problem.plant.expression, problem.plant.parameters,
                np.array([[ce.parameters[n] for n in problem.plant.names]]))
    st_ce = continuous_stability(one, loop.controller)
    assert not st_ce.passed and st_ce.max_pole_real > 0


@pytest.mark.slow
def test_flexible_mode_gain_stabilized_design_proved_with_margin():
    problem, design = qft.load(FLEX)
    loop = design.with_filters(controller=FLEX_ROBUST).loop()
    v = certify_box(problem, loop, time_budget_s=60.0)
    assert v.status == "proved", v
    s = v.specs[0]
    assert s.whole_axis and s.worst_margin_db >= 0.5
    assert certify_box_stability(problem, loop, 60.0).status == "proved"
    # a dense random sample of the box agrees
    rng = np.random.default_rng(11)
    env = {p.name: rng.uniform(p.lo, p.hi, (1000, 1)) for p in problem.plant.parameters}
    w = np.geomspace(0.05, 1000, 2000)[None, :]
    P = problem.plant.expression.evaluate(1j * w, env)
    C = loop.controller.freqresp(w)
    assert np.abs(C * P / (1 + C * P)).max() <= 1.5


def test_unknown_spec_label_and_a_non_continuous_loop_are_refused():
    problem, design = qft.load(PITCH)
    with pytest.raises(KeyError):
        certify_box(problem, design.loop(), ["nope"])
    with pytest.raises(TypeError):
        certify_box(problem, object())
