"""Exact whole-axis certificates (qft.certify.axis) against hand cases and independent dense evaluations.

The independent oracle never forms a polynomial: it evaluates the closed-loop
quantity with the checker's own frequency responses (``Plant.freqresp``,
``Expression.freqresp``, ``qft.check.closed_loop_values``) on >= 20 000 log
points over ``1e-6 w_min .. 1e6 w_max`` and refines around the lowest margins.
"""

import math
import os
from fractions import Fraction

import numpy as np
import pytest
from conftest import SPECS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qft
from qft.certify import certify_discrete, certify_whole_axis, sign_on_interval
from qft.check import EQUALITY_TOL_DB, check_design, closed_loop_values
from qft.spec import parse


def _flat(intervals):
    return [x for iv in intervals for x in iv]


def _problem(plant, controller, specs, frequencies=(0.1, 1.0, 10.0), parameters=None, prefilter=None):
    data = {"qft": 1, "name": "certify test", "plant": {"expression": plant}, "frequencies": list(frequencies),
            "specs": specs, "controller": controller}
    if parameters:
        data["plant"]["parameters"] = parameters
    if prefilter:
        data["prefilter"] = prefilter
    return parse(data)


def _margins(problem, loop, spec, omega):
    """Margins (dB) of every plant at ``omega``: (n_plants, n) (the checker's evaluation, no polynomials)."""
    P = problem.plant.freqresp(omega)
    C = loop.controller_response(omega)[None, :]
    with np.errstate(all="ignore"):
        if spec.type != "tracking":
            value = closed_loop_values(spec.type, P, C)
            return 20 * np.log10(np.abs(spec.weight.freqresp(omega))[None, :] / value)
        FT = np.abs(loop.prefilter_response(omega))[None, :] * closed_loop_values("stability", P, C)
        up = 20 * np.log10(np.abs(spec.upper.freqresp(omega))[None, :] / FT)
        lo = 20 * np.log10(FT / np.abs(spec.lower.freqresp(omega))[None, :])
        return np.minimum(up, lo)


def dense_worst(problem, loop, spec, span=None, points=20000, extra=()):
    """Independent worst margin ``(margin_db, omega, plant)``: dense log grid + 3 rounds of local refinement."""
    w = problem.frequencies
    lo, hi = span if span is not None else (1e-6 * w.min(), 1e6 * w.max())
    grid = np.union1d(np.geomspace(lo, hi, points), np.asarray(extra, dtype=float))
    grid = grid[(grid >= lo) & (grid <= hi)]
    coarse = np.nan_to_num(np.concatenate([_margins(problem, loop, spec, g)
                                           for g in np.array_split(grid, max(1, grid.size // 2000))], axis=1),
                           nan=-np.inf)
    floor = coarse.min()
    best = (math.inf, None, None)
    for r in np.flatnonzero(coarse.min(axis=1) <= floor + 0.1):   # the plants near the worst
        for j in {int(np.argmin(coarse[r])), *np.argsort(coarse[r])[:3].tolist()}:
            a, b = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
            for _ in range(3):
                fine = np.geomspace(a, b, 401)
                mm = _margins(problem, loop, spec, fine)[r]
                k = int(np.argmin(mm))
                a, b = fine[max(k - 1, 0)], fine[min(k + 1, fine.size - 1)]
            if mm[k] < best[0]:
                best = (float(mm[k]), float(fine[k]), int(r))
    return best


# --------------------------------------------------------------------------
# (0) the exact sign test itself
def test_sign_on_interval_hand_cases():
    r = sign_on_interval([1, -2, 1], Fraction(0), None)           # (x - 1)^2: touches at 1
    assert r.nonnegative and not r.negative and r.touching == pytest.approx((1.0,), rel=1e-12)
    r = sign_on_interval([2, -3, 1], Fraction(0), None)           # (x - 1)(x - 2): negative between
    assert not r.nonnegative and _flat(r.negative) == pytest.approx([1.0, 2.0], rel=1e-12)
    r = sign_on_interval([0, 0, 1], Fraction(0), None)            # x^2: a root at the open end only
    assert r.nonnegative and r.touching == (0.0,)
    r = sign_on_interval([-1, 0, 1], Fraction(2), Fraction(3))    # x^2 - 1 > 0 on [2, 3]
    assert r.nonnegative and not r.touching
    r = sign_on_interval([1, 0, -1], Fraction(0), None)           # 1 - x^2: the tail is negative
    assert not r.nonnegative and r.negative[-1][1] == math.inf
    r = sign_on_interval([0], Fraction(0), None)
    assert r.nonnegative and r.zero
    # two roots 2^-40 apart (a tiny violation): found, not missed
    e = Fraction(1, 1 << 40)
    a, b = 1 - e, 1 + e                                           # (x - a)(x - b), scaled to integers
    den = (a.denominator * b.denominator)
    p = [int(a * b * den), int(-(a + b) * den), den]
    r = sign_on_interval(p, Fraction(0), None)
    assert not r.nonnegative and list(r.negative[0]) == pytest.approx([1.0, 1.0], abs=1e-11)


# --------------------------------------------------------------------------
# (1) the hand case L = k / (s (s + 1)): max|T| = k / sqrt(k - 1/4) at w = sqrt(k - 1/2)
@pytest.mark.parametrize("k", [0.8, 2.0, 5.0])
@pytest.mark.parametrize("W", [1.1, 1.6, 3.0])
def test_hand_case_second_order(k, W):
    problem, design = _problem(f"{k}/(s*(s + 1))", "1", [{"type": "stability", "weight": W}])
    (v,) = certify_whole_axis(problem, design.loop())
    peak = k / math.sqrt(k - 0.25)
    assert v.passed == (peak <= W)
    assert v.worst_value == pytest.approx(peak, rel=1e-9)
    assert v.worst_omega == pytest.approx(math.sqrt(k - 0.5), rel=1e-5)
    assert v.worst_margin_db == pytest.approx(20 * math.log10(W / peak), abs=1e-9)
    assert v.certified and not v.equality and v.span == (0.0, math.inf)
    if peak > W:          # |T|^2 = W^2: W^2 x^2 + W^2 (1 - 2k) x + W^2 k^2 - k^2 = 0
        a, b, c = W ** 2, W ** 2 * (1 - 2 * k), W ** 2 * k ** 2 - k ** 2
        disc = math.sqrt(b * b - 4 * a * c)
        x1, x2 = (-b - disc) / (2 * a), (-b + disc) / (2 * a)
        assert _flat(v.violations) == pytest.approx([math.sqrt(max(x1, 0.0)), math.sqrt(x2)], rel=1e-9)
    else:
        assert v.violations == ()


def test_hand_case_equality_at_a_touching_peak():
    # k = 5/4: max|T| = 5/4 exactly at w^2 = 3/4; W = 5/4 makes q = W^2 (x - 3/4)^2 (a double root)
    problem, design = _problem("1.25/(s*(s + 1))", "1", [{"type": "stability", "weight": 1.25}])
    (v,) = certify_whole_axis(problem, design.loop())
    assert v.passed and v.equality
    assert v.worst_margin_db == 0.0
    assert v.worst_omega == pytest.approx(math.sqrt(0.75), rel=1e-9)
    # a hair lower and it fails, on a tiny interval around the touching point
    problem, design = _problem("1.25/(s*(s + 1))", "1", [{"type": "stability", "weight": 1.2499999}])
    (v,) = certify_whole_axis(problem, design.loop())
    assert not v.passed and not v.equality
    (a, b), = v.violations
    assert a < math.sqrt(0.75) < b and b - a < 1e-2


# --------------------------------------------------------------------------
# (2) a lightly damped closed-loop pair 1000x above the top design frequency
ZETA, WN = 2e-4, 1e4


def _resonant_problem():
    plant = f"k*{WN ** 2:g}/(s^2 + {2 * ZETA * WN:g}*s + {WN ** 2:g})"
    return _problem(plant, "2.5/s", [{"type": "stability", "weight": 1.2}], frequencies=(0.1, 1.0, 5.0, 10.0),
                    parameters={"k": {"nominal": 1.0, "range": [1.0, 1.5], "points": 3}})


def test_resonance_above_the_grid_fails_where_the_dense_check_passes():
    problem, design = _resonant_problem()
    loop = design.loop()
    dense_only = check_design(problem, loop, whole_axis=False)
    assert dense_only.specs[0].passed and dense_only.passed   # the dense grid alone: PASS (it ends at 100 rad/s)
    report = check_design(problem, loop)                      # the checker with the certificate: FAIL
    assert not report.passed and report.specs[0].dense_passed and not report.specs[0].passed
    assert "beyond the grid" in report.to_text() and report.specs[0].whole_axis.certified
    (v,) = certify_whole_axis(problem, loop)
    assert report.specs[0].whole_axis.margin_db == pytest.approx(v.worst_margin_db)
    assert not v.passed and v.certified
    fine = np.linspace(WN * (1 - 0.01), WN * (1 + 0.01), int(0.02 * WN / (ZETA * WN / 50)) + 1)
    m, w, plant = dense_worst(problem, loop, problem.specs[0], extra=fine)
    assert m < -10.0                                          # |T| peaks far above 1.2
    assert v.worst_margin_db == pytest.approx(m, abs=0.01)
    assert v.worst_omega == pytest.approx(w, rel=ZETA / 10)
    assert v.worst_plant == plant
    # the violation interval brackets the peak, and the dense grid agrees at its ends
    (a, b), = v.violations
    assert a < w < b and b / a < 1.05
    ends = _margins(problem, loop, problem.specs[0], np.array([a * (1 - 1e-6), a * (1 + 1e-6),
                                                               b * (1 - 1e-6), b * (1 + 1e-6)]))[plant]
    assert ends[0] > 0 > ends[1] and ends[2] < 0 < ends[3]


# --------------------------------------------------------------------------
# (3) every shipped rational spec
SHIPPED = ["pitch.yaml", "pitch_handshaped.yaml", "pitch_auto.yaml", "toolbox_ex2_auto.yaml"]


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_specs_agree_with_a_wide_dense_evaluation(name):
    problem, design = qft.load(os.path.join(SPECS, name))
    loop = design.loop()
    verdicts = certify_whole_axis(problem, loop)
    report = check_design(problem, loop)
    for v, spec, res in zip(verdicts, problem.specs, report.specs):
        assert v.label == spec.label and v.certified
        span = None if v.span == (0.0, math.inf) else v.span
        m, w, plant = dense_worst(problem, loop, spec, span=span)
        assert v.worst_margin_db == pytest.approx(m, abs=0.01), spec.label
        assert v.passed == (m >= -EQUALITY_TOL_DB) or abs(m) < 1e-6
        # the dense check is right here (no resonance beyond its grid): the verdicts agree
        assert v.passed == res.passed, spec.label
        assert v.worst_margin_db == pytest.approx(res.worst.margin_db, abs=0.01)


def test_thesis_pitch_stability_fails_at_17_rad_s():
    problem, design = qft.load(os.path.join(SPECS, "pitch.yaml"))
    v = certify_whole_axis(problem, design.loop(), specs=["stability"])[0]
    assert not v.passed
    assert v.worst_value == pytest.approx(1.268, abs=5e-4)
    assert v.worst_omega == pytest.approx(17.35, abs=5e-3)


def test_pitch_handshaped_time(record_property):
    import time
    problem, design = qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    loop = design.loop()
    certify_whole_axis(problem, loop)                       # warm imports
    t0 = time.perf_counter()
    verdicts = certify_whole_axis(problem, loop)
    elapsed = time.perf_counter() - t0
    record_property("certify_pitch_handshaped_s", elapsed)
    assert all(v.passed for v in verdicts)
    assert elapsed < 3.0


# --------------------------------------------------------------------------
# (4) property: random stable second/third-order loops
@st.composite
def loops(draw):
    third = draw(st.booleans())
    a = draw(st.floats(0.05, 20.0))
    k = draw(st.floats(0.05, 50.0))
    if third:
        wn = draw(st.floats(0.1, 100.0))
        z = draw(st.floats(0.01, 1.5))
        plant = f"{k!r}/((s + {a!r})*(s^2 + {2 * z * wn!r}*s + {wn * wn!r}))"
        den = np.polymul([1.0, a], [1.0, 2 * z * wn, wn * wn])
    else:
        b = draw(st.floats(0.0, 20.0))
        plant = f"{k!r}/((s + {a!r})*(s + {b!r}))"
        den = np.polymul([1.0, a], [1.0, b])
    kind = draw(st.sampled_from(["stability", "output_disturbance", "input_disturbance", "control_effort"]))
    W = draw(st.floats(0.05, 5.0))
    return plant, den, k, kind, W


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(loops())
def test_property_certificate_matches_a_very_dense_evaluation(case):
    plant, den, k, kind, W = case
    char = np.polyadd(den, [k])
    if not np.all(np.roots(char).real < -1e-9):
        return                                              # only stable closed loops
    problem, design = _problem(plant, "1", [{"type": kind, "weight": W}])
    (v,) = certify_whole_axis(problem, design.loop())
    poles = np.abs(np.r_[np.roots(char), np.roots(den)])
    m, w, _ = dense_worst(problem, design.loop(), problem.specs[0], points=50000, extra=poles)
    if abs(m) > 0.05:
        assert v.passed == (m > 0)
    assert v.worst_margin_db == pytest.approx(m, abs=0.01)


# --------------------------------------------------------------------------
# (5) W < 1, a rational weight, integrating and unstable plants, equality at DC
def test_weight_below_one_fails_at_dc():
    # L = 0.2/(s(s+1)): |T| falls monotonically from 1 at DC; W = 0.9 fails on (0, w1), worst at DC
    problem, design = _problem("0.2/(s*(s + 1))", "1", [{"type": "stability", "weight": 0.9}])
    (v,) = certify_whole_axis(problem, design.loop())
    assert not v.passed
    assert v.worst_omega == 0.0 and v.worst_margin_db == pytest.approx(20 * math.log10(0.9), abs=1e-9)
    # |T|^2 = 0.04 / ((0.2 - x)^2 + x) = 0.81 -> x1
    x1 = (-(1 - 0.4) + math.sqrt(0.36 - 4 * (0.04 - 0.04 / 0.81))) / 2
    (a, b), = v.violations
    assert a == 0.0 and b == pytest.approx(math.sqrt(x1), rel=1e-9)


def test_output_disturbance_weight_below_one_fails_at_the_tail():
    # |S| -> 1 at high frequency: W = 0.5 fails on (w1, inf)
    problem, design = _problem("0.2/(s*(s + 1))", "1", [{"type": "output_disturbance", "weight": 0.5}])
    (v,) = certify_whole_axis(problem, design.loop())
    assert not v.passed and v.violations[-1][1] == math.inf
    m, w, _ = dense_worst(problem, design.loop(), problem.specs[0])
    assert v.worst_margin_db == pytest.approx(m, abs=0.01)


def test_rational_weight():
    # W(s) = 1.2 (s/50 + 1)/(s/5 + 1): falls a decade from 5 to 50 rad/s
    spec = {"type": "stability", "weight": "1.2*(s/50 + 1)/(s/5 + 1)"}
    for k in (1.0, 30.0):
        problem, design = _problem(f"{k}/(s*(s + 1))", "1", [spec])
        (v,) = certify_whole_axis(problem, design.loop())
        m, w, _ = dense_worst(problem, design.loop(), problem.specs[0])
        assert v.passed == (m > 0)
        assert v.worst_margin_db == pytest.approx(m, abs=0.01)
        assert v.worst_omega == pytest.approx(w, rel=1e-3)


def test_integrating_plant_every_weight_spec():
    specs = [{"type": t, "weight": 1.3}
             for t in ("stability", "output_disturbance", "input_disturbance", "control_effort")]
    problem, design = _problem("k/(s*(s + 2))", "3*(s + 1)/(s/20 + 1)", specs,
                               parameters={"k": {"nominal": 1.0, "range": [0.5, 2.0], "points": 4}})
    for v, spec in zip(certify_whole_axis(problem, design.loop()), problem.specs):
        m, w, plant = dense_worst(problem, design.loop(), spec)
        assert v.passed == (m > 0), spec.label
        assert v.worst_margin_db == pytest.approx(m, abs=0.01), spec.label


def test_unstable_open_loop_plant():
    # P = 1/(s - 1), C = 3: T = 3/(s + 2), max |T| = 1.5 at DC
    for W, ok in ((1.6, True), (1.4, False)):
        problem, design = _problem("1/(s - 1)", "3", [{"type": "stability", "weight": W}])
        (v,) = certify_whole_axis(problem, design.loop())
        assert v.passed is ok and v.worst_omega == 0.0
        assert v.worst_value == pytest.approx(1.5, rel=1e-9)
        if not ok:
            assert _flat(v.violations) == pytest.approx([0.0, math.sqrt(9 / W ** 2 - 4)], rel=1e-9)


def test_improper_controller_tail():
    # C = s + 1 with P = 1/(s(s+1)) gives L = 1/s; C = (s + 1)^2 makes |C S| grow without bound
    problem, design = _problem("1/(s*(s + 1))", "(s + 1)^2", [{"type": "control_effort", "weight": 100.0}])
    (v,) = certify_whole_axis(problem, design.loop())
    assert not v.passed and v.worst_omega == math.inf and v.worst_margin_db == -math.inf
    assert v.violations[-1][1] == math.inf


def test_equality_at_dc_stability_weight_one():
    # L = 1/s: T = 1/(s + 1), |T(0)| = 1 = W: met with equality at DC, nowhere exceeded
    problem, design = _problem("1/s", "1", [{"type": "stability", "weight": 1.0}])
    (v,) = certify_whole_axis(problem, design.loop())
    assert v.passed and v.equality and v.worst_omega == 0.0 and v.worst_margin_db == 0.0


def test_equality_at_dc_for_tracking():
    # T = 1/(s + 1), F = 1; TL = 1/(s + 1)^2 <= |T| <= TU = 1/(s/2 + 1): the corridor closes at DC
    spec = {"type": "tracking", "lower": "1/(s + 1)^2", "upper": "1/(s/2 + 1)"}
    problem, design = _problem("1/s", "1", [spec], prefilter="1")
    (v,) = certify_whole_axis(problem, design.loop(), tracking_band=False)
    assert v.passed and v.equality and v.worst_omega == 0.0 and v.span == (0.0, math.inf)
    (v,) = certify_whole_axis(problem, design.loop())       # on the band [0.1, 10]: a positive margin
    assert v.passed and not v.equality and v.span == (0.1, 10.0)
    m, w, _ = dense_worst(problem, design.loop(), problem.specs[0], span=v.span)
    assert v.worst_margin_db == pytest.approx(m, abs=0.01)


def test_tracking_spread_without_prefilter():
    spec = {"type": "tracking", "lower": "1/(s/0.5 + 1)^2", "upper": "1/(s/4 + 1)"}
    problem, design = _problem("k/(s*(s + 1))", "2", [spec],
                               parameters={"k": {"nominal": 1.0, "range": [0.8, 1.2], "points": 3}})
    (v,) = certify_whole_axis(problem, design.loop())
    assert v.certified and "6 ordered plant pairs" in v.method
    report = check_design(problem, design.loop())
    assert v.passed == report.specs[0].spread.passed
    assert v.worst_margin_db == pytest.approx(report.specs[0].spread.margin_db, abs=0.01)
    (v,) = certify_whole_axis(problem, design.loop(), max_spread_pairs=4)
    assert not v.certified and not v.passed and "skipped" in v.method


def test_dead_time_is_refused():
    problem, design = _problem("exp(-0.1*s)/(s + 1)", "1", [{"type": "stability", "weight": 1.2}])
    with pytest.raises(ValueError, match="dead time"):
        certify_whole_axis(problem, design.loop())


# --------------------------------------------------------------------------
# discrete loops
def test_discrete_against_a_dense_evaluation():
    import control

    problem, _ = _problem("k/(s*(s + 1))", "1", [{"type": "stability", "weight": 1.3},
                                                  {"type": "output_disturbance", "weight": 2.0},
                                                  {"type": "stability", "weight": "1/(s + 1)"}],
                          parameters={"k": {"nominal": 1.0, "range": [0.5, 2.0], "points": 3}})
    dt = 0.1
    Cd = ([1.0, -0.9], [1.0, -0.5])                          # a discrete lead
    verdicts = certify_discrete(problem, *Cd, dt)
    w = np.linspace(1e-6, math.pi / dt, 200001)
    z = np.exp(1j * w * dt)
    for v in verdicts[:2]:
        assert v.certified and v.span == (0.0, math.pi / dt)
        worst = math.inf
        for i in range(problem.plant.n_plants):
            P = problem.plant.rational(i)
            Pd = control.sample_system(control.tf(P.num, P.den), dt, "zoh")
            L = np.polyval(Cd[0], z) / np.polyval(Cd[1], z) * Pd(z)
            q = np.abs(L / (1 + L)) if v.type == "stability" else np.abs(1 / (1 + L))
            W = 1.3 if v.type == "stability" else 2.0
            worst = min(worst, float(np.min(20 * np.log10(W / q))))
        assert v.worst_margin_db == pytest.approx(worst, abs=0.01)
        assert v.passed == (worst > 0)
    assert not verdicts[2].certified and not verdicts[2].passed


def test_batched_zoom_equals_one_test_at_a_time():
    """The batched refinement of a spec's tests finds the same float worst points as refining each test alone."""
    import qft
    import qft.certify.axis as ax
    from qft.check import _whole_axis

    seen = []
    batched = ax._zoom_many

    def both(evs, cands, ms, **kw):
        many = batched(evs, cands, ms, **kw)
        one = [ax._zoom(e, c, m) for e, c, m in zip(evs, cands, ms)]
        seen.append((many, one))
        return many

    problem, design = qft.load("specs/pitch.yaml")
    ax._zoom_many = both
    try:
        _whole_axis(problem, design.loop())
    finally:
        ax._zoom_many = batched
    assert seen, "no spec refined more than one test: the comparison did not run"
    for many, one in seen:
        for (m1, w1), (m2, w2) in zip(many, one):
            assert abs(m1 - m2) <= 1e-6 and abs(w1 - w2) <= 1e-5 * w2
