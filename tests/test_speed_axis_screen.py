"""The whole-axis certificate's error-bounded float screen (qft.certify.axis) against the exact Sturm path.

The screen decides most (plant, spec) tests of a large family by a rigorous float lower bound of the
test polynomial; every other test, and the tests of the lowest margins, still go through the exact
integer sign test.  Here the verdicts of families at and near the edge (margins of +-1e-6 dB, a
plant exactly on the bound) are compared with the exact path (``SCREEN_MIN_PLANTS`` raised so that
nothing is screened), in both directions, and the screen's polynomial test with the exact one.
"""

import math
from fractions import Fraction

import numpy as np
import pytest

import qft.certify.axis as ax
from qft.certify import certify_whole_axis, sign_on_interval
from qft.spec import parse


def _problem(plant, controller, specs, parameters, frequencies=(0.1, 1.0, 10.0), prefilter=None):
    data = {"qft": 1, "name": "screen test", "plant": {"expression": plant, "parameters": parameters},
            "frequencies": list(frequencies), "specs": specs, "controller": controller}
    if prefilter:
        data["prefilter"] = prefilter
    return parse(data)


def _both(problem, loop, **kw):
    """``(screened, exact)`` verdicts: the default path, and every test by Sturm (no screen)."""
    screened = certify_whole_axis(problem, loop, **kw)
    old = ax.SCREEN_MIN_PLANTS
    ax.SCREEN_MIN_PLANTS = 10 ** 9
    try:
        exact = certify_whole_axis(problem, loop, **kw)
    finally:
        ax.SCREEN_MIN_PLANTS = old
    return screened, exact


def _agree(screened, exact, margin_abs=1e-6):
    for s, e in zip(screened, exact):
        assert (s.passed, s.equality, s.certified) == (e.passed, e.equality, e.certified), (s, e)
        assert s.worst_margin_db == pytest.approx(e.worst_margin_db, abs=margin_abs), (s, e)
        if s.passed:
            assert "float screen" in s.method
        if not s.passed:
            assert s.violations and s.worst_margin_db <= 0


# a 9 x 9 family (81 plants, >= SCREEN_MIN_PLANTS) with a resonance that moves with the parameters
PARAMS = {"k": {"nominal": 1.0, "range": [0.7, 1.4], "points": 9},
          "z": {"nominal": 0.8, "range": [0.7, 1.2], "points": 9}}
PLANT = "k*4/(s*(s^2 + 2*z*2*s + 4))"
CONTROLLER = "0.9*(s/0.8 + 1)/(s/20 + 1)"


def _stability_peak():
    """The exact path's worst |T| margin at W = 1 (dB) on the family."""
    problem = _problem(PLANT, CONTROLLER, [{"type": "stability", "weight": 1.0}], PARAMS)[0]
    loop = _problem(PLANT, CONTROLLER, [{"type": "stability", "weight": 1.0}], PARAMS)[1].loop()
    old = ax.SCREEN_MIN_PLANTS
    ax.SCREEN_MIN_PLANTS = 10 ** 9
    try:
        (v,) = certify_whole_axis(problem, loop)
    finally:
        ax.SCREEN_MIN_PLANTS = old
    return v


def test_screen_runs_on_the_family_and_agrees():
    problem, design = _problem(PLANT, CONTROLLER, [{"type": "stability", "weight": 2.5},
                                                  {"type": "input_disturbance", "weight": 1.5},
                                                  {"type": "output_disturbance", "weight": 3.0},
                                                  {"type": "control_effort", "weight": 4.0}], PARAMS)
    assert problem.plant.n_plants >= ax.SCREEN_MIN_PLANTS
    s, e = _both(problem, design.loop())
    _agree(s, e)
    assert any("float screen" in v.method for v in s)


@pytest.mark.parametrize("offset_db", [1e-6, -1e-6, 1e-3, -1e-3])
def test_margin_a_hair_either_side_of_the_bound(offset_db):
    """The weight set to the family's peak |T| times 10^(offset/20): PASS at +1e-6 dB, FAIL at -1e-6 dB, as exact."""
    v = _stability_peak()
    peak = v.worst_value
    W = peak * 10 ** (offset_db / 20)
    problem, design = _problem(PLANT, CONTROLLER, [{"type": "stability", "weight": repr(W)}], PARAMS)
    s, e = _both(problem, design.loop())
    _agree(s, e, margin_abs=1e-7)
    assert s[0].passed == (offset_db > 0)
    assert s[0].worst_plant == e[0].worst_plant == v.worst_plant


def test_a_plant_exactly_on_the_bound_at_dc():
    """|T(0)| = 1 = W for every plant (an integrator): equality at DC, which the screen can never prove."""
    problem, design = _problem(PLANT, CONTROLLER, [{"type": "stability", "weight": 1.0}],
                               {"k": {"nominal": 0.07, "range": [0.05, 0.1], "points": 9},
                                "z": {"nominal": 2.5, "range": [2.0, 3.0], "points": 9}})
    s, e = _both(problem, design.loop())
    _agree(s, e)
    assert s[0].passed and s[0].equality and s[0].worst_omega == 0.0
    assert f"0 of {problem.plant.n_plants} tests proven" in s[0].method


def test_tracking_with_a_prefilter_near_its_corridor():
    """TL <= |F T| <= TU on the band (passes) and on (0, inf) (the corridor closes at DC; |F T| falls
    below TL at the tail: fails)."""
    spec = {"type": "tracking", "lower": "1/(s/0.1 + 1)^2", "upper": "1.5/(s/6 + 1)"}
    problem, design = _problem(PLANT, CONTROLLER, [spec], PARAMS, prefilter="1/(s/3 + 1)")
    verdicts = []
    for band in (True, False):
        s, e = _both(problem, design.loop(), tracking_band=band)
        _agree(s, e)
        verdicts.append(s[0])
    assert verdicts[0].passed and "float screen" in verdicts[0].method
    assert not verdicts[1].passed and verdicts[1].violations[-1][1] == math.inf


def test_failing_family_is_refuted_and_reported_like_the_exact_path():
    """Most plants fail (a weight below the peak): the screen refutes them; the verdict and worst point match."""
    v = _stability_peak()
    W = v.worst_value * 0.8
    problem, design = _problem(PLANT, CONTROLLER, [{"type": "stability", "weight": repr(W)}], PARAMS)
    s, e = _both(problem, design.loop())
    _agree(s, e)
    assert not s[0].passed and s[0].worst_plant == e[0].worst_plant
    flat = [x for iv in s[0].violations for x in iv]
    assert flat == pytest.approx([x for iv in e[0].violations for x in iv], rel=1e-9)


def _fpoly(coeffs):
    return ax._FPoly.exact(np.array([coeffs], dtype=float))


@pytest.mark.parametrize("seed", range(4))
def test_positive_on_never_contradicts_the_exact_sign_test(seed):
    """Random integer polynomials with roots placed near (and inside) the span: a proof agrees with Sturm.

    Built as c + prod (x - r_i)^2 (1 +- ...) so many sit within 1e-9 (relative) of touching zero.
    """
    rng = np.random.default_rng(seed)
    n_proven = n_refuted = 0
    for _ in range(60):
        deg = int(rng.integers(2, 7))
        roots = [Fraction(int(rng.integers(1, 2 ** 20)), 2 ** int(rng.integers(10, 30))) for _ in range(deg // 2)]
        p = [1]
        for r in roots:
            p = ax._mul(p, [r.denominator ** 2 * 0 + r.numerator ** 2, -2 * r.numerator * r.denominator,
                            r.denominator ** 2])            # (den x - num)^2, lowest first
        if deg % 2:
            p = ax._mul(p, [int(rng.integers(1, 2 ** 10)), int(rng.integers(1, 2 ** 10))])
        big = max(abs(c) for c in p)
        shift = int(rng.choice([-1, 1])) * int(rng.integers(0, 3)) * (big >> int(rng.integers(2, 52)))
        p = ax._add(p, [shift])
        if max(abs(c) for c in p).bit_length() > 52:      # keep the coefficients exact in binary64
            continue
        lo = Fraction(0) if rng.random() < 0.5 else Fraction(int(rng.integers(1, 100)), 2 ** 20)
        hi = None if rng.random() < 0.5 else Fraction(int(rng.integers(1, 2 ** 20)), 2 ** 10)
        exact = sign_on_interval(p, lo, hi)
        proven, refuted = ax._positive_on(_fpoly(p), float(lo), math.inf if hi is None else float(hi))
        if proven[0]:
            n_proven += 1
            assert exact.nonnegative and not exact.touching, (p, lo, hi)
        if refuted[0]:
            n_refuted += 1
            assert not exact.nonnegative, (p, lo, hi)
    assert n_proven > 0 and n_refuted > 0


def test_positive_on_hand_cases():
    # (x - 1)^2 + 2^-10: positive; + 2^-40: positive, but too close to touching for the screen (left to
    # Sturm); (x - 1)^2: touching (never proven); (x - 1)^2 - 2^-30: negative near x = 1
    proven, refuted = ax._positive_on(_fpoly([1 + 2 ** -10, -2, 1]), 0.0, math.inf)
    assert proven[0] and not refuted[0]
    proven, refuted = ax._positive_on(_fpoly([1 + 2 ** -40, -2, 1]), 0.0, math.inf)
    assert not proven[0] and not refuted[0]
    proven, refuted = ax._positive_on(_fpoly([1, -2, 1]), 0.0, math.inf)
    assert not proven[0] and not refuted[0]
    proven, refuted = ax._positive_on(_fpoly([1 - 2 ** -30, -2, 1]), 0.0, math.inf)     # negative at x = 1
    assert not proven[0] and refuted[0]
    # negative only outside the span [2, 3]: proven on it; x - 1 on [0, 0.5] refuted, on [1, 2] not proven
    assert ax._positive_on(_fpoly([1 - 2 ** -30, -2, 1]), 2.0, 3.0)[0][0]
    assert ax._positive_on(_fpoly([-1, 1]), 0.0, 0.5)[1][0]
    assert not ax._positive_on(_fpoly([-1, 1]), 1.0, 2.0)[0][0]


def test_float_error_bound_covers_the_exact_product():
    """The running error bound of a product chain against the exact integer product."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        polys = [rng.integers(-2 ** 26, 2 ** 26, size=int(rng.integers(1, 6))) for _ in range(4)]
        f = ax._prod_f([ax._FPoly.exact(p.astype(float)) for p in polys]).abs2_jw()
        exact = ax._abs2_jw(ax._prod([[int(c) for c in p] for p in polys]))
        err = f.error()[0]
        for k, c in enumerate(exact):
            assert abs(Fraction(float(f.v[0, k])) - c) <= Fraction(float(err[k])), k


def test_flexible_mode_family_agrees_and_is_screened():
    """A lightly damped mode at a high frequency (large terms of opposite signs): the centered bound proves it."""
    import os

    from conftest import SPECS

    import qft

    problem, design = qft.load(os.path.join(SPECS, "flexible_mode.yaml"))
    assert problem.plant.n_plants >= ax.SCREEN_MIN_PLANTS
    s, e = _both(problem, design.loop())
    _agree(s, e)
    n_proven = int(s[0].method.split("; ")[-1].split(" of ")[0])
    assert n_proven + ax.SCREEN_WORST >= problem.plant.n_plants


# --- regressions found by review: the screen's premise (exact inputs) and its control flow --------------
def test_a_coefficient_scaled_into_the_subnormal_range_flags_its_row():
    """``s = 2^m sigma`` with ``m < 0`` can push a coefficient below 2^-1022 (bits lost) before the
    pair's normalisation lifts it back: the row is not exact and must not be screened."""
    from fractions import Fraction as Fr

    from qft.certify import axis as ax

    c10 = 1.2345678901234567e-10                             # full mantissa
    den = np.array([c10] + [0.0] * 8 + [1.0, 0.0])           # c10 s^10 + s (highest first)
    fn, fd = ax._float_rows(np.array([1.0, 0.0]), den, -100)
    assert fd.unsafe.all() and fn.unsafe.all()
    # and the float ratio is indeed not the exact one (so a zero error bound would have been false)
    ratio = Fr(float(fd.v[0, 10])) / Fr(float(fd.v[0, 1]))
    assert ratio != Fr(c10) * Fr(2) ** (-100 * 10) / Fr(2) ** -100


def test_lost_bits_family_is_not_a_pass():
    """128 plants whose s^3 coefficients land among subnormals after the scaling: |T(inf)| = 0.50952 > 0.505
    for r = 1; the screened check must FAIL like the all-Sturm path (it said PASS before the fix)."""
    from fractions import Fraction as Fr

    from qft.certify import axis as ax
    from qft.certify import certify_whole_axis
    from qft.spec import parse

    m = -19
    A = float(Fr(214, 10) * Fr(2) ** (-1074 - 3 * m))
    D = float(Fr(206, 10) * Fr(2) ** (-1074 - 3 * m))
    B, E = 2.0 ** -580, 2.0 ** -578
    data = {"qft": 1, "name": "lost bits", "frequencies": [2.0 ** m],
            "plant": {"expression": f"(r*{A!r}*s^3 + (1.1 - r)*k*{B!r})/({D!r}*s^3 + {E!r})",
                      "parameters": {"k": {"nominal": 1.0, "range": [0.5, 1.0], "points": 64},
                                     "r": {"nominal": 0.9, "range": [0.9, 1.0], "points": 2}}},
            "specs": [{"type": "stability", "weight": 0.505}], "controller": "1"}
    problem, design = parse(data)
    assert problem.plant.n_plants >= ax.SCREEN_MIN_PLANTS
    (v,) = certify_whole_axis(problem, design.loop())
    assert v.passed is False
    assert v.worst_margin_db == pytest.approx(20 * np.log10(0.505 / (214 / 420)), abs=1e-6)


def test_refutations_contradicted_by_the_exact_test_leave_nothing_undecided():
    """A float refutation that the exact test contradicts must not let the unproven tests go undecided."""
    import math

    from qft.certify import axis as ax

    n = 40
    V = np.tile(np.array([2.0, 0.0, 1.0]), (n, 1))           # 2 + x^2: provable
    V[30] = [1.0, -2.0, 0.9]                                 # negative near x = 1: refuted by the screen
    V[35] = [1.0, -2.0, 1.0]                                 # (x - 1)^2: touching, neither proven nor refuted
    kinds = [(ax._FPoly.exact(V), ax._FPoly.exact(np.tile([1.0, 0.0, 1.0], (n, 1))),
              ax._FPoly.exact(np.tile([0.5], (n, 1))), True)]
    exact_pass = {i: i != 35 for i in range(n)}             # mocked exact decisions: row 30's refutation is wrong
    decided = []

    def decide(i):
        decided.append(i)
        return {"passed": exact_pass[i], "plant": i}

    results, _, n_refuted = ax._screened_results(kinds, lambda i: [i], decide, 0.0, math.inf,
                                                 np.geomspace(1e-4, 1e4, 50), np.ones((n, 2)))
    assert n_refuted == 1 and 35 in decided
    assert not all(r["passed"] for r in results)


def test_a_root_beyond_the_float_range_is_decided_not_a_crash():
    r = sign_on_interval([2 ** 1100, -1], Fraction(0), None)       # 2^1100 - x: negative beyond 2^1100
    assert r.nonnegative is False and r.n_roots == 1


# --- an improper controller: its padded denominator rows end in structural zeros ------------------------
def test_positive_on_a_row_padded_with_zero_top_coefficients():
    """(x - 1)^2 + 2^-10 with two exactly-zero columns above its degree (a row of a wider family): proven,
    as without the padding (the reversal is about the row's own degree), and still refuted when negative."""
    proven, refuted = ax._positive_on(_fpoly([1 + 2 ** -10, -2, 1, 0, 0]), 0.0, math.inf)
    assert proven[0] and not refuted[0]
    proven, refuted = ax._positive_on(_fpoly([1 - 2 ** -30, -2, 1, 0, 0]), 0.0, math.inf)
    assert not proven[0] and refuted[0]
    # rows of different degrees in one array: each reversed about its own degree
    q = ax._FPoly.exact(np.array([[1 + 2 ** -10, -2, 1, 0], [1.0, 0, 0, 1], [-1.0, 1, 0, 0]]))
    proven, refuted = ax._positive_on(q, 0.0, math.inf)
    assert proven.tolist() == [True, True, False] and refuted.tolist() == [False, False, True]
    assert ax._reversed_rows(q.v, q.v, q.error()).tolist() == [[1, -2, 1 + 2 ** -10, 0], [1, 0, 0, 1],
                                                               [1, -1, 0, 0]]


def test_improper_controller_family_is_screened_and_agrees():
    """An improper controller (the ideal loop of a design with a roll-off, say): its denominator row is
    padded to the numerator's width, so every test polynomial's top float coefficient is an exact 0.
    The screen proved none of these before (every test went to Sturm); now it proves most, and agrees."""
    controller = "0.9*(s/0.8 + 1)*(s/6 + 1)/(s/20 + 1)"              # numerator degree 2, denominator 1
    problem, design = _problem(PLANT, controller, [{"type": "stability", "weight": 2.5},
                                                  {"type": "input_disturbance", "weight": 1.5}], PARAMS)
    s, e = _both(problem, design.loop())
    _agree(s, e)
    for v in s:
        n_proven = int(v.method.split("; ")[-1].split(" of ")[0])
        assert n_proven + ax.SCREEN_WORST >= problem.plant.n_plants, v.method


def test_taylor_shift_and_centered_bound_against_exact_arithmetic():
    """The (coefficients, pieces) layout's Taylor shift against the exact shift (Fractions), and the centered
    lower bound against the exact polynomial's values on its piece (never above the exact minimum)."""
    rng = np.random.default_rng(11)
    d, m = 9, 200
    v = rng.standard_normal((m, d + 1)) * 2.0 ** rng.integers(-8, 8, size=(m, d + 1))
    E = np.abs(v) * 2.0 ** -40
    ta = rng.uniform(0.0, 0.9, m)
    tb = ta + 10.0 ** rng.uniform(-6, -1, m)
    c = 0.5 * ta + 0.5 * tb
    T = ax._taylor_shift(v, c)
    for i in range(0, m, 17):
        exact = [sum(Fraction(float(v[i, k])) * math.comb(k, j) * Fraction(float(c[i])) ** (k - j)
                     for k in range(j, d + 1)) for j in range(d + 1)]
        # the docstring's bound: |T~_j - T*_j| <= gamma_{2d} T_j(|v|)
        gamma = Fraction(2 * d, 2 ** 53 - 2 * d)
        for j in range(d + 1):
            mod = sum(abs(Fraction(float(v[i, k]))) * math.comb(k, j) * Fraction(float(c[i])) ** (k - j)
                      for k in range(j, d + 1))
            assert abs(Fraction(float(T[i, j])) - exact[j]) <= gamma * mod, (i, j)
    lb = ax._centered_lower(v, E, ta, tb)
    assert np.all(lb == ax._centered_lower_t(np.ascontiguousarray(v.T), np.ascontiguousarray(E.T), ta, tb))
    for i in range(m):
        # every exact polynomial within the error bounds E of v stays above lb on the piece: the
        # float coefficients minus the error's value bound it from below
        for x in np.linspace(ta[i], tb[i], 7):
            xq = Fraction(float(x))
            val = sum(Fraction(float(v[i, k])) * xq ** k for k in range(d + 1))
            err = sum(Fraction(float(E[i, k])) * xq ** k for k in range(d + 1))
            assert Fraction(float(lb[i])) <= val - err or not np.isfinite(lb[i]), i


def _pitch5(points, gain):
    """specs/pitch_5param.yaml with ``points`` per parameter and its passing controller's gain set to ``gain``
    (realized with the spec's double-pole roll-off)."""
    import dataclasses
    import os

    from conftest import SPECS

    import qft
    from qft.plant import Plant

    problem, design = qft.load(os.path.join(SPECS, "pitch_5param.yaml"))
    params = tuple(dataclasses.replace(q, points=points) for q in problem.plant.parameters)
    problem = dataclasses.replace(problem, plant=Plant.from_parameters(problem.plant.expression, params),
                                  specs=tuple(s for s in problem.specs if s.type != "tracking"))
    C = (f"{gain}*(s/10.332+1)*(s/2.1596+1)*(s/0.92396+1)/s*(s^2/453.44^2 + 2*5.569*s/453.44 + 1)"
         "/(s^2/453.44^2 + 2*0.457*s/453.44 + 1)/(s/93.006+1)")
    return problem, design.with_filters(controller=C)


@pytest.mark.slow
@pytest.mark.parametrize("gain", [0.75, 0.62, 0.5986])
def test_pitch_5param_like_family_fast_and_exact_agree(gain):
    """3 points per parameter (244 plants): a loop failing |T| <= 1.2 by 2.2 dB (gain 0.75), one failing by
    0.04 dB (0.62), the passing one (0.5986), realized and ideal (improper): the screened path gives the
    verdicts, worst plant and worst frequency of the all-Sturm path, and says how a FAIL was obtained."""
    problem, design = _pitch5(3, gain)
    assert problem.plant.n_plants == 244 >= ax.SCREEN_MIN_PLANTS
    for loop in (design.loop(), design.ideal_loop()):
        s, e = _both(problem, loop)
        _agree(s, e, margin_abs=1e-6)
        for a, b in zip(s, e):
            assert a.worst_plant == b.worst_plant
            assert a.worst_omega == pytest.approx(b.worst_omega, rel=1e-6)
            if not a.passed:
                assert "FAIL confirmed exactly" in a.method and "least refined float margin" in a.method
    realized = certify_whole_axis(problem, design.loop())
    assert realized[0].passed == (gain < 0.6)


def test_pitch_5param_corners_failing_loop_fast_and_exact_agree(monkeypatch):
    """The 33 corner plants (2 points per parameter), screened (``SCREEN_MIN_PLANTS`` lowered) and all-Sturm:
    the loop failing |T| <= 1.2 by 2.2 dB, realized: the same verdict, worst plant, frequency and margin."""
    problem, design = _pitch5(2, 0.75)
    monkeypatch.setattr(ax, "SCREEN_MIN_PLANTS", 16)
    s, e = _both(problem, design.loop())
    _agree(s, e, margin_abs=1e-6)
    assert not s[0].passed and "FAIL confirmed exactly" in s[0].method and "float screen" not in e[0].method
    assert s[0].worst_plant == e[0].worst_plant and s[0].worst_omega == pytest.approx(e[0].worst_omega, rel=1e-6)


def test_a_cancelled_coefficient_whose_modulus_underflows_in_a_product_is_not_a_structural_zero():
    # review finding: B's x^1 coefficient is fl(a b) - fl(c d) = 0 in float but 2^-704 exactly, with a
    # modulus of about 2^-599; in B * B the moduli's product underflows to 0, so the column looked
    # structurally zero, the degree dropped, and q = P - B^2 (negative at large x) was "proven"
    from fractions import Fraction

    from qft.certify import axis as ax

    two = 2.0
    a = b = two ** -300 * (1 + two ** -52)
    c, d, p = two ** -300 * (1 + two ** -51), two ** -300, two ** 300
    X = ax._FPoly.exact([[p, a]]) * ax._FPoly.exact([[b]])
    Y = ax._FPoly.exact([[-p, -c]]) * ax._FPoly.exact([[d]])
    B = X + Y + ax._FPoly.exact([[1.0]])
    P0 = float(B.v[0, 0]) ** 2 * 2.0
    q = ax._FPoly.exact([[P0, 1.0, 0.0]]) - B * B
    proven, _ = ax._positive_on(q, 0.0, np.inf)
    assert not proven[0]
    # the oracle: exact arithmetic says q < 0 at x = 2^1500
    Fa, Fb, Fc, Fd, Fp = map(Fraction, (a, b, c, d, p))
    B0, B1 = Fp * Fb - Fp * Fd + 1, Fa * Fb - Fc * Fd
    x = Fraction(2) ** 1500
    assert (Fraction(P0) - B0 ** 2) + (1 - 2 * B0 * B1) * x - B1 ** 2 * x * x < 0
