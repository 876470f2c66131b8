"""Certified verdicts with an exact dead time (qft.certify.nyquist, qft.certify.delay).

Oracles: hand cases (critical gains from the phase condition), an exact
polynomial root count, a time simulation with an exact delay buffer, Newton
roots of the exact characteristic function, and dense frequency evaluation.
"""

import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from qft.certify.delay import certify_delay_spec
from qft.certify.nyquist import (
    characteristic_roots,
    delay_stability,
    family_delay_stability,
    rhp_root_count,
)
from qft.expr import Rational
from qft.loop import ContinuousLoop
from qft.spec import parse


def pade_stable(problem, controller, order=8):
    """The old checker's test, kept as an oracle of what Pade gets wrong: roots with exp replaced by Pade."""
    C = controller.rational()
    pn, pd = control.pade(1.0, order)
    for i in range(problem.plant.n_plants):
        L = C * problem.plant.rational(i)
        num, den = L.num, L.den
        if L.delay:
            pn, pd = control.pade(L.delay, order)
            num, den = np.polymul(num, pn), np.polymul(den, pd)
        if np.roots(np.polyadd(num, den)).real.max() >= 0:
            return False
    return True


def spec_dict(expression, params, freqs, specs, controller):
    return {"qft": 1, "name": "t", "plant": {"expression": expression, "parameters": params},
            "frequencies": freqs, "specs": specs, "controller": controller}


# the resonant loop of (b): K e^{-s} wr^2 / ((s + 1)(s^2 + 2 zeta wr s + wr^2)), wr tau = 31.5
WR, ZETA, TAU = 31.5, 0.005, 1.0
RES_DEN = np.polymul([1.0, 1.0], [1.0, 2 * ZETA * WR, WR ** 2])
RES_EXPR = f"k*{WR ** 2}*exp(-s)/((s + 1)*(s^2 + {2 * ZETA * WR}*s + {WR ** 2}))"


def newton_roots(num, den, tau, seeds, iters=100):
    """Independent Newton on D(s) + N(s) e^{-s tau}; converged, distinct roots."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    dn, dd = np.polyder(num), np.polyder(den)
    z = np.asarray(seeds, complex)
    with np.errstate(all="ignore"):        # seeds far left overflow e^{-s tau}; they are dropped
        for _ in range(iters):
            e = np.exp(-tau * z)
            f = np.polyval(den, z) + np.polyval(num, z) * e
            df = np.polyval(dd, z) + (np.polyval(dn, z) - tau * np.polyval(num, z)) * e
            z = z - f / df
        f = np.polyval(den, z) + np.polyval(num, z) * np.exp(-tau * z)
        ok = np.isfinite(z) & (np.abs(f) < 1e-8 * (1 + np.abs(np.polyval(den, z))))
    out = []
    for s in z[ok]:
        if all(abs(s - t) > 1e-6 for t in out):
            out.append(s)
    return np.array(out)


def simulate_delay_loop(num, den, tau, t_end, h, rng):
    """Unity feedback u(t) = -y(t) around N/D with the input delayed by exactly tau (RK4, ring buffer).

    The step divides tau, so the delayed input at step points is a stored
    value; at half steps it is the 4-point cubic interpolation of the buffer.
    Returns (t, y) sampled every step.
    """
    ss = control.tf2ss(control.tf(num, den))
    A, B, C = np.asarray(ss.A), np.asarray(ss.B)[:, 0], np.asarray(ss.C)[0]
    m = round(tau / h)
    assert abs(m * h - tau) < 1e-12
    n = round(t_end / h)
    x = rng.normal(size=A.shape[0])
    y = np.zeros(n + m + 3)          # y[k + m] = y(k h); y = 0 for t < 0 (the ring of delayed values)
    out = np.empty(n)

    def u_del(k, half):              # -y(k h - tau) or -y((k + 1/2) h - tau)
        j = k                        # index of y(k h - tau) in the buffer
        if not half:
            return -y[j]
        y0, y1, y2, y3 = (y[j - 1] if j >= 1 else 0.0), y[j], y[j + 1], y[j + 2]
        return -(-y0 + 9 * y1 + 9 * y2 - y3) / 16

    for k in range(n):
        y[k + m] = C @ x
        out[k] = y[k + m]
        u0, uh, u1 = u_del(k, False), u_del(k, True), u_del(k + 1, False)
        k1 = A @ x + B * u0
        k2 = A @ (x + 0.5 * h * k1) + B * uh
        k3 = A @ (x + 0.5 * h * k2) + B * uh
        k4 = A @ (x + h * k3) + B * u1
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.arange(n) * h, out


# ---------------------------------------------------------------------------------------------
# exact open-loop RHP count
# ---------------------------------------------------------------------------------------------

def test_rhp_count_exact_hand_cases():
    assert rhp_root_count([1.0, -1.0, 0.0, 0.0]) == (1, 2)                    # 1, 0, 0
    assert rhp_root_count(np.poly([1, -1, 2j, -2j, -3]).real) == (1, 2)        # pairs +-1 and +-2j
    assert rhp_root_count(np.poly([1 + 1j, 1 - 1j, -1 + 1j, -1 - 1j]).real) == (2, 0)
    assert rhp_root_count([1.0, 0.0, 4.0]) == (0, 2)


def test_rhp_count_against_numpy_roots():
    rng = np.random.default_rng(1)
    for _ in range(300):
        p = np.round(rng.normal(size=int(rng.integers(2, 8))), 1)
        if p[0] == 0:
            continue
        r = np.roots(p)
        if np.any(np.abs(r.real) < 1e-6):
            continue
        assert rhp_root_count(p) == (int(np.sum(r.real > 0)), 0), p


def test_nyquist_count_equals_exact_polynomial_count_without_delay():
    # the winding machinery (tau = 0 forced through it) against the exact count of D + N
    rng = np.random.default_rng(7)
    n = 0
    for _ in range(300):
        nd = int(rng.integers(1, 6))
        den = np.round(np.concatenate([[1.0], rng.normal(size=nd)]), 2)
        if rng.random() < 0.3:
            den = np.polymul(den, [1.0, 0.0])
        num = rng.normal(size=int(rng.integers(1, nd + 1))) * 3
        exact = delay_stability(num, den, 0.0)
        if exact.method.startswith("marginal"):
            continue
        wind = delay_stability(num, den, 0.0, method="nyquist")
        assert (wind.stable, wind.n_unstable) == (exact.stable, exact.n_unstable), (num, den)
        n += 1
    assert n > 250


# ---------------------------------------------------------------------------------------------
# (a) K e^{-s}/(s + 1): critical gain 2.262
# ---------------------------------------------------------------------------------------------

def test_first_order_lag_with_delay_hand_case():
    w = brentq(lambda w: w + math.atan(w) - math.pi, 1, 3)
    kc = math.hypot(1, w)
    assert kc == pytest.approx(2.262, abs=1e-3)
    for K, stable in ((2.0, True), (kc * 0.999, True), (kc * 1.001, False), (2.4, False)):
        r = delay_stability([K], [1.0, 1.0], 1.0)
        assert r.stable is stable, (K, r)
        assert r.n_unstable == (0 if stable else 2)       # one complex pair crosses
        assert r.method.startswith("nyquist")


@pytest.mark.parametrize("gain,stable", [(2.0, True), (2.4, False)])
def test_family_matches_hand_case_and_report_fields(gain, stable):
    p, design = parse(spec_dict("exp(-s)/(s + 1)", {}, [1], [{"type": "stability", "weight": 100}], str(gain)))
    s = family_delay_stability(p, design.controller.rational())
    checker = ContinuousLoop(design.controller).stability(p.plant)      # the checker uses the certificate
    assert s.passed is stable and s.nominal_stable is stable and checker == s
    assert pade_stable(p, design.controller) is stable                # Pade is right at omega tau ~ 2
    assert s.n_plants == 1 and "Nyquist" in s.method


# ---------------------------------------------------------------------------------------------
# (b) a resonance at omega tau ~ 31.5: Pade says stable, the loop is unstable
# ---------------------------------------------------------------------------------------------

def resonant_problem():
    return parse(spec_dict(RES_EXPR, {"k": {"nominal": 0.5, "range": [0.3, 0.5], "points": 3}},
                           [0.1, 1], [{"type": "stability", "weight": 2}], "1"))


def test_resonance_far_above_band_pade_passes_certified_fails():
    p, design = resonant_problem()
    assert pade_stable(p, design.controller)                        # Pade order 8: the wrong PASS
    checker = ContinuousLoop(design.controller).stability(p.plant)
    assert not checker.passed and "Nyquist" in checker.method        # the checker now: unstable
    cert = family_delay_stability(p, design.controller.rational())
    assert not cert.passed and not cert.nominal_stable
    assert sorted(u.parameters["k"] for u in cert.unstable_plants) == [0.4, 0.5]
    nominal = next(u for u in cert.unstable_plants if u.parameters["k"] == 0.5)
    assert nominal.max_pole_real == pytest.approx(0.0744, abs=1e-3)
    r = delay_stability([0.5 * WR ** 2], RES_DEN, TAU)
    assert r.n_unstable == 2 and r.open_loop_rhp == 0 and r.encirclements == 2


def test_resonance_newton_from_pade_roots_finds_the_unstable_pair():
    num = [0.5 * WR ** 2]
    pn, pd = control.pade(TAU, 8)
    seeds = np.roots(np.polyadd(np.polymul(RES_DEN, pd), np.polymul(num, pn)))
    assert seeds.real.max() < 0                                        # Pade: all in the LHP
    roots = newton_roots(num, RES_DEN, TAU, seeds)
    rhp = roots[roots.real > 0]
    assert rhp.size == 2                                               # the pair, refined from a Pade root
    assert rhp.real == pytest.approx([0.0744, 0.0744], abs=1e-3)
    assert np.abs(rhp.imag) == pytest.approx([31.49, 31.49], abs=0.05)
    # the module's own Newton search agrees
    ours = characteristic_roots(num, RES_DEN, TAU)
    assert ours[0].real == pytest.approx(rhp[0].real, rel=1e-9)


@pytest.mark.slow
def test_resonance_time_simulation_with_exact_delay_grows_and_stable_twin_decays():
    rng = np.random.default_rng(3)
    h, t_end = TAU / 500, 60.0

    def envelope(k):
        t, y = simulate_delay_loop([k * WR ** 2], RES_DEN, TAU, t_end, h, rng)
        early = np.abs(y[(t > 5) & (t < 15)]).max()
        late = np.abs(y[t > 50]).max()
        return late / early

    assert envelope(0.5) > 20          # growth ~ e^{0.074 * 40} = 19: unstable, as certified
    assert delay_stability([0.3 * WR ** 2], RES_DEN, TAU).stable
    assert envelope(0.3) < 0.9         # the k = 0.3 twin decays (slowly: Re = -0.0067)


def test_pade_false_alarm_the_other_way():
    # wr = 28: Pade order 8 puts a root in the RHP, the exact loop is stable
    wr = 28.0
    den = np.polymul([1.0, 1.0], [1.0, 2 * ZETA * wr, wr ** 2])
    num = [0.5 * wr ** 2]
    pn, pd = control.pade(TAU, 8)
    assert np.roots(np.polyadd(np.polymul(den, pd), np.polymul(num, pn))).real.max() > 0
    r = delay_stability(num, den, TAU)
    assert r.stable and r.n_unstable == 0
    assert characteristic_roots(num, den, TAU)[0].real < 0


# ---------------------------------------------------------------------------------------------
# (c) marginal, (d) integrators, (e) open-loop unstable
# ---------------------------------------------------------------------------------------------

def test_marginal_root_on_the_axis_is_not_stable():
    # e^{-s pi/2}/s: 1 + L(j) = 1 + e^{-j pi/2}/j = 0, a closed-loop pair at +-j
    r = delay_stability([1.0], [1.0, 0.0], math.pi / 2)
    assert not r.stable and r.method.startswith("marginal")
    assert r.marginal_omega == pytest.approx(1.0, abs=1e-9)
    # the first-order lag exactly at its critical gain
    w = brentq(lambda w: w + math.atan(w) - math.pi, 1, 3, xtol=1e-15)
    r = delay_stability([math.hypot(1, w)], [1.0, 1.0], 1.0)
    assert not r.stable and r.method.startswith("marginal")
    assert r.marginal_omega == pytest.approx(w, rel=1e-6)
    # a common imaginary-axis factor of N and D
    r = delay_stability([1.0, 0.0, 1.0], np.polymul([1.0, 0.0, 1.0], [1.0, 2.0]), 0.3)
    assert not r.stable and r.method.startswith("marginal")


@pytest.mark.parametrize("k_tau,stable", [(1.5, True), (1.56, True), (1.58, False), (3.0, False)])
def test_integrator_with_delay(k_tau, stable):
    # K e^{-s tau}/s is stable iff K tau < pi/2
    r = delay_stability([k_tau / 0.5], [1.0, 0.0], 0.5)
    assert r.stable is stable and r.axis_poles == 1
    assert r.n_unstable == (0 if stable else 2)


def test_integrator_and_lag_and_double_integrator_with_delay():
    # K e^{-s}/(s (s + 1)): critical at w + atan w = pi/2, K = w sqrt(1 + w^2)
    w = brentq(lambda w: w + math.atan(w) - math.pi / 2, 0.1, 1.5)
    kc = w * math.hypot(1, w)
    assert delay_stability([0.99 * kc], [1.0, 1.0, 0.0], 1.0).stable
    assert not delay_stability([1.01 * kc], [1.0, 1.0, 0.0], 1.0).stable
    # PD on a double integrator with a small delay: stable; a larger delay destroys it
    num, den = [2.0, 1.0], [1.0, 0.0, 0.0]
    for tau in (0.1, 1.5):
        r = delay_stability(num, den, tau)
        roots = characteristic_roots(num, den, tau,
                                     seeds=(np.linspace(-1, 2, 16)[:, None] + 1j * np.linspace(-5, 5, 41)).ravel())
        assert r.axis_poles == 2
        assert r.n_unstable == int(np.sum(roots.real > 1e-9)), (tau, roots[:3])
    assert delay_stability(num, den, 0.1).stable and not delay_stability(num, den, 1.5).stable


@pytest.mark.parametrize("K,z", [(0.8, 1), (2.0, 0), (3.0, 2)])
def test_open_loop_unstable_plant_with_delay(K, z):
    # K e^{-s/2}/(s - 1): P = 1; stable for 1 < K < sqrt(1 + w^2), w/2 = atan(w) (2.536)
    w = brentq(lambda w: 0.5 * w - math.atan(w), 1, 4)
    assert math.hypot(1, w) == pytest.approx(2.536, abs=1e-3)
    r = delay_stability([K], [1.0, -1.0], 0.5)
    assert r.open_loop_rhp == 1 and r.n_unstable == z and r.stable is (z == 0)
    # Pade is accurate at omega tau ~ 1: the independent roots agree
    pn, pd = control.pade(0.5, 8)
    pade = np.roots(np.polyadd(np.polymul([1.0, -1.0], pd), np.polymul([K], pn)))
    assert int(np.sum(pade.real > 0)) == z


def test_random_delay_loops_against_newton_roots():
    rng = np.random.default_rng(11)
    n = 0
    for _ in range(60):
        nd = int(rng.integers(1, 5))
        den = np.round(np.concatenate([[1.0], rng.normal(size=nd) * 2]), 2)
        if rng.random() < 0.3:
            den = np.polymul(den, [1.0, 0.0])
        num = rng.normal(size=int(rng.integers(1, nd + 1))) * 2
        tau = float(rng.uniform(0.05, 3.0))
        r = delay_stability(num, den, tau)
        if r.n_unstable < 0:
            continue
        R = 3 * (1 + max(float(np.abs(np.roots(den)).max()), 1.0))
        grid = np.linspace(-0.5, R, 20)[:, None] + 1j * np.linspace(-3 * R, 3 * R, 101)
        roots = newton_roots(num, den, tau, grid.ravel(), iters=80)
        assert r.n_unstable == int(np.sum(roots.real > 1e-9)), (num, den, tau)
        n += 1
    assert n > 50


def test_neutral_and_improper_loops():
    r = delay_stability([2.0, 1.0], [1.0, 1.0], 0.1)          # |N/D| -> 2 at infinity
    assert not r.stable and r.method.startswith("neutral")
    r = delay_stability([1.0, 1.0], [1.0, 1.0], 0.1)          # |N/D| -> 1
    assert not r.stable and r.method.startswith("undecidable")
    assert delay_stability([0.5, 1.0], [1.0, 3.0], 0.1).stable   # biproper, |N/D| -> 0.5
    with pytest.raises(ValueError, match="improper"):
        delay_stability([1.0, 0.0, 0.0], [1.0, 1.0], 0.1)
    with pytest.raises(ValueError, match="valid choices"):
        delay_stability([1.0], [1.0, 1.0], 0.1, method="pade")


# ---------------------------------------------------------------------------------------------
# (f) magnitude: a |T| peak far above the dense grid
# ---------------------------------------------------------------------------------------------

HI_WR, HI_ZETA, HI_TAU, HI_K = 300.0, 0.002, 0.02, 0.7
HI_P = Rational(np.array([HI_WR ** 2]), np.polymul([1.0, 1.0], [1.0, 2 * HI_ZETA * HI_WR, HI_WR ** 2]), HI_TAU)
HI_C = Rational(np.array([HI_K, HI_K]), np.array([1.0, 0.0]))   # K (s + 1)/s


def dense_peak(quantity, lo=1e-3, hi=1e4, points=60001):
    """Max of quantity(w) on a log grid, refined by a bounded search around the best points."""
    w = np.geomspace(lo, hi, points)
    v = quantity(w)
    best = (float(v.max()), float(w[v.argmax()]))
    for i in np.argsort(v)[-5:]:
        a, b = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
        res = minimize_scalar(lambda x: -float(quantity(np.array([x]))[0]), bounds=(a, b), method="bounded",
                              options={"xatol": 1e-12})
        best = max(best, (-float(res.fun), float(res.x)))
    return best


def hi_quantities(w):
    s = 1j * w
    P = np.polyval(HI_P.num, s) / np.polyval(HI_P.den, s) * np.exp(-s * HI_TAU)
    C = np.polyval(HI_C.num, s) / np.polyval(HI_C.den, s)
    L = C * P
    return {"stability": np.abs(L / (1 + L)), "output_disturbance": np.abs(1 / (1 + L)),
            "input_disturbance": np.abs(P / (1 + L)), "control_effort": np.abs(C / (1 + L))}


def test_peak_far_above_dense_grid_checker_passes_certified_fails():
    from qft.check import check_design

    expr = (f"{HI_WR ** 2}*exp(-{HI_TAU}*s)/((s + 1)*(s^2 + {2 * HI_ZETA * HI_WR}*s + {HI_WR ** 2}))")
    p, design = parse(spec_dict(expr, {}, [0.1, 1, 10], [{"type": "stability", "weight": 1.2}],
                                f"{HI_K}*(s + 1)/s"))
    rep = check_design(p, design, whole_axis=False)
    assert rep.spec("stability").passed                       # the dense grid alone passes: it ends at 100 rad/s
    full = check_design(p, design)                            # with the delay certificate: FAIL near 300 rad/s
    assert not full.passed and full.spec("stability").dense_passed and not full.spec("stability").passed
    assert 299 < full.spec("stability").whole_axis.omega < 301
    assert family_delay_stability(p, design.controller.rational()).passed
    v = certify_delay_spec(p.plant.rational(0), design.controller.rational(), "stability", Rational.const(1.2))
    assert v.status == "failed" and not v.passed
    peak, w_peak = dense_peak(lambda w: hi_quantities(w)["stability"])
    assert 299 < v.omega < 301 and w_peak == pytest.approx(v.omega, rel=1e-6)
    assert v.value == pytest.approx(peak, rel=1e-7) and v.value > 1.2
    assert v.span == (0.0, math.inf)


@pytest.mark.parametrize("spec_type", ["stability", "output_disturbance", "input_disturbance", "control_effort"])
def test_whole_axis_verdict_brackets_the_dense_peak(spec_type):
    peak, w_peak = dense_peak(lambda w: hi_quantities(w)[spec_type])
    above = certify_delay_spec(HI_P, HI_C, spec_type, Rational.const(peak * 1.001))
    assert above.status == "passed" and above.bound <= 1.0
    assert above.value == pytest.approx(peak, rel=1e-6)      # its worst evaluated point is the peak
    below = certify_delay_spec(HI_P, HI_C, spec_type, Rational.const(peak * 0.999))
    assert below.status == "failed" and below.value > peak * 0.999
    assert below.value <= peak * (1 + 1e-9)


def test_frequency_dependent_weight_and_tail_counterexample():
    # |S| <= |2 s/(s + 1)| fails at low frequency only if the loop has no integrator; with one it
    # is decided on the whole axis; W = 0.5/(s + 1) for |T| fails in the tail (W rolls off faster)
    W = Rational(np.array([2.0, 0.0]), np.array([1.0, 1.0]))
    v = certify_delay_spec(HI_P, HI_C, "output_disturbance", W)
    peak, _ = dense_peak(lambda w: hi_quantities(w)["output_disturbance"] / np.abs(2j * w / (1j * w + 1)))
    assert (v.status == "passed") is (peak <= 1.0)
    fast = Rational(np.array([1.0e4]), np.array([1.0, 3.0e3, 1.0e8]))   # a roll-off below |T|'s
    v = certify_delay_spec(HI_P, HI_C, "stability", fast)
    assert v.status == "failed" and v.value > v.limit


def test_budget_gives_inconclusive_with_a_bound():
    v = certify_delay_spec(HI_P, HI_C, "stability", Rational.const(1.3251), budget_s=0.0)
    assert v.status == "inconclusive" and v.bound >= 1.0 and "budget" in v.method
    with pytest.raises(ValueError, match="valid choices"):
        certify_delay_spec(HI_P, HI_C, "tracking", Rational.const(1.0))
