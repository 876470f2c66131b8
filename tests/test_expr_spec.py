"""Expression parser and spec validation."""

import copy

import control
import numpy as np
import pytest

from qft.errors import ExpressionError, SpecError
from qft.expr import Expression
from qft.spec import implied_margins, parse_spec


def test_first_order_lag_hand_case():
    # 1/(tau s + 1) at omega = 1/tau: -3.01 dB, -45 deg
    h = Expression.parse("1/(tau*s + 1)").freqresp(0.5, {"tau": 2.0})
    assert 20 * np.log10(abs(h)) == pytest.approx(-3.0103, abs=1e-4)
    assert np.degrees(np.angle(h)) == pytest.approx(-45.0, abs=1e-12)


@pytest.mark.parametrize("text,num,den", [
    ("0.052*s^2 + 1.3*s + 5.2 + 2.6/s", [0.052, 1.3, 5.2, 2.6], [1, 0]),
    ("(100*s + 7500)/((s + 5)*(s + 20))", [100, 7500], [1, 25, 100]),
    ("1/(2*s**2*(0.1*s + 1))", [1], [0.2, 2, 0, 0]),
    ("-(s - 1)^2/(s + 3)^-1", [-1, -1, 5, -3], [1]),
])
def test_rational_matches_python_control(text, num, den):
    e = Expression.parse(text)
    r = e.rational()
    w = np.logspace(-2, 3, 50)
    want = control.tf(num, den)(1j * w)
    np.testing.assert_allclose(e.freqresp(w), want, rtol=1e-12)
    np.testing.assert_allclose(np.polyval(r.num, 1j * w) / np.polyval(r.den, 1j * w), want, rtol=1e-12)


def test_precedence_and_power_associativity():
    e = Expression.parse("-2^2 + 2^3^2 - 8/2/2")
    assert complex(e.evaluate(0)).real == -4 + 512 - 2


def test_delay_evaluates_and_converts():
    e = Expression.parse("k*exp(-tau*s)/(s + 1)")
    h = e.freqresp(2.0, {"k": 3.0, "tau": 0.25})
    assert abs(h) == pytest.approx(3 / np.sqrt(5))
    assert np.angle(h) == pytest.approx(-0.5 - np.arctan(2.0))
    assert e.rational({"k": 3.0, "tau": 0.25}).delay == 0.25


@pytest.mark.parametrize("bad", [
    "__import__('os').system('echo hi')", "2s", "sin(s)", "s +", "(s + 1", "s; 1", "s @ 2",
    "lambda: 1", "", "1e", "s[0]",
])
def test_whitelist_rejects(bad):
    with pytest.raises(ExpressionError):
        Expression.parse(bad)


def test_unknown_names_are_listed():
    with pytest.raises(ExpressionError, match="unknown name.*Jyy.*valid names: Iyy, s"):
        Expression.parse("1/(Jyy*s^2)", allowed_names=["Iyy"])


def test_implied_margins():
    gm, pm = implied_margins(1.2)
    assert gm == pytest.approx(20 * np.log10(2.2 / 1.2))
    assert pm == pytest.approx(np.degrees(2 * np.arcsin(1 / 2.4)))


GOOD = {
    "qft": 1,
    "name": "t",
    "plant": {"expression": "1/(Iyy*s^2*(km*s + 1))",
              "parameters": {"Iyy": {"nominal": 12.3e-3, "range": ["-25%", "+25%"], "points": 6},
                             "km": {"nominal": 0.1, "range": [0.075, 0.125], "points": 6}}},
    "frequencies": [0.01, 1, 10],
    "specs": [{"type": "stability", "weight": 1.2},
              {"type": "tracking", "lower": "1/(s + 1)", "upper": "2/(s + 1)"},
              {"type": "input_disturbance", "weight": "1.2", "frequencies": [1, 10]}],
    "controller": "1 + 1/s",
    "prefilter": "1",
}


def test_good_spec_and_plant_set():
    p = parse_spec(copy.deepcopy(GOOD))
    assert p.plant.n_plants == 37       # 6 x 6 grid + nominal
    np.testing.assert_allclose(p.plant.values[0], [12.3e-3, 0.1])
    np.testing.assert_allclose(np.unique(p.plant.values[1:, 0]), np.linspace(0.75, 1.25, 6) * 12.3e-3)
    assert [s.label for s in p.specs] == ["stability", "tracking", "input_disturbance"]
    assert list(p.specs[2].applies(p.frequencies)) == [False, True, True]


def test_log_spacing_and_nominal_in_grid():
    spec = copy.deepcopy(GOOD)
    spec["plant"]["parameters"]["Iyy"] = {"nominal": 1.0, "range": [0.1, 10], "points": 3, "spacing": "log"}
    spec["plant"]["parameters"]["km"]["points"] = 5    # 0.075 ... 0.125 holds 0.1
    p = parse_spec(spec)
    assert p.plant.n_plants == 3 * 5   # the nominal is a grid point: not repeated
    np.testing.assert_allclose(np.unique(p.plant.values[:, 0]), [0.1, 1.0, 10.0])


def mutate(path, value):
    spec = copy.deepcopy(GOOD)
    node = spec
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return spec


@pytest.mark.parametrize("path,value,where", [
    (("qft",), 2, "qft"),
    (("qft",), KeyError, "qft"),
    (("colour",), "red", "colour: unknown key"),
    (("plant", "expression"), "1/(Iyy*s^2*(km*s + 1)", "plant.expression"),
    (("plant", "expression"), "1/(Ixx*s^2)", "plant.expression"),
    (("plant", "expression"), "__import__('os')", "plant.expression"),
    (("plant", "parameters", "Iyy", "range"), ["-25", "+25%"], "plant.parameters.Iyy.range[0]"),
    (("plant", "parameters", "Iyy", "range"), [1, 2], "plant.parameters.Iyy.nominal"),
    (("plant", "parameters", "Iyy", "points"), 0, "plant.parameters.Iyy.points"),
    (("plant", "parameters", "Iyy", "spacing"), "cubic", "plant.parameters.Iyy.spacing"),
    (("plant", "parameters", "Iyy", "tolerance"), 1, "plant.parameters.Iyy.tolerance"),
    (("plant", "parameters", "s"), {"nominal": 1}, "plant.parameters.s"),
    (("frequencies",), [1, -2], "frequencies[1]"),
    (("frequencies",), "1, 2", "frequencies"),
    (("specs", 0, "type"), "robustness", "specs[0].type"),
    (("specs", 0, "weight"), KeyError, "specs[0].weight"),
    (("specs", 0, "weight"), "1.2*x", "specs[0].weight"),
    (("specs", 0, "weight"), 0, "specs[0].weight"),
    (("specs", 0, "gain"), 2, "specs[0].gain"),
    (("specs", 1, "upper"), "0.5/(s + 1)", "specs[1]: upper lies below lower"),
    (("specs", 1, "lower"), KeyError, "specs[1].lower"),
    (("specs", 2, "frequencies"), [1, 3], "specs[2].frequencies"),
    (("controller",), "Kp*s", "controller"),
    (("prefilter",), "1/(s+", "prefilter"),
    (("specs",), [], "specs"),
])
def test_malformed_specs_name_the_key(path, value, where):
    with pytest.raises(SpecError) as info:
        parse_spec(mutate(path, value))
    assert any(p.startswith(where) or where in p for p in info.value.problems), info.value.problems


def test_every_problem_reported_at_once():
    spec = mutate(("qft",), 3)
    spec["frequencies"] = [1, -1]
    spec["specs"][0]["type"] = "nope"
    spec["controller"] = "2s"
    with pytest.raises(SpecError) as info:
        parse_spec(spec)
    text = "\n".join(info.value.problems)
    for key in ("qft", "frequencies[1]", "specs[0].type", "controller"):
        assert key in text


# --- the spec's plant validation: only the rows the batch walk cannot prove go through the per-plant walk ----
def _scalar_failures(e, values, names):
    out = []
    for i, row in enumerate(values):
        try:
            e.rational({k: float(v) for k, v in zip(names, row)})
        except ExpressionError:
            out.append(i)
    return out


# expressions and parameter values placed on (and a few ulps either side of) every refusal of the walk:
# a non-finite parameter, a division by zero, 0^-1, exp() overflow, a non-integer exponent, the largest
# coefficient (1e100), an intermediate overflow, an exact cancellation, the degree limit
_EDGE_CASES = [
    ("k/(s*(s + a))", {"k": [1.0, np.inf, np.nan, 2.0], "a": [2.0, 0.0, 1.0, -0.0]}),
    ("1/(a*s + b)", {"a": [0.0, 1.0, 0.0, -0.0], "b": [0.0, 0.0, 1.0, 0.0]}),
    ("(a - 1)^-1*s/(s + 1)", {"a": [1.0, np.nextafter(1.0, 2.0), 2.0, 0.0]}),
    ("exp(a)/(s + 1)", {"a": [709.78, 709.79, 1.0, -1e4, 709.782712893384, 709.7827128933841]}),
    ("1/(s + 1)^a", {"a": [2.0, 2.5, 64.0, 65.0, -3.0, np.nextafter(2.0, 3.0)]}),
    ("k*1e99*s/(s + 1)", {"k": [1.0, 10.0, np.nextafter(10.0, 0.0), np.nextafter(10.0, 20.0), 9.999999999, 11.0]}),
    ("(k*1e200*s + 1)*(k*1e200*s + 1)/(s + 1)", {"k": [1e-200, 1.0, 1e-150, 1e-50]}),
    ("(a*s - b*s + 1)/(s^2 + c*s + 1)", {"a": [1.0, 1.0, 0.3, 0.1 + 0.2], "b": [1.0, 0.5, 0.1 + 0.2, 0.3],
                                         "c": [1.0, 0.0, 2.0, 1e-300]}),
    ("(a*s^60 + 1)*s^60*s^60*(b*s^30 + 1)/(s + 1)", {"a": [1.0, 0.0, 1.0, 0.0], "b": [1.0, 1.0, 0.0, 0.0]}),
    ("1/(Iyy*s^2*(km*s + 1)*(s/wg + 1)*(s^2/wb^2 + 2*zb*s/wb + 1))",
     {"Iyy": [0.012, 1e-160, 0.0], "km": [0.1, 0.0, 0.1], "wg": [126.0, 0.0, 1e300], "wb": [1e3, 1e3, 1e-300],
      "zb": [0.05, 0.0, 0.05]}),
]


@pytest.mark.parametrize("text,params", _EDGE_CASES)
def test_rows_to_validate_holds_every_row_the_walk_refuses(text, params):
    """Oracle: the per-plant walk on every row (the old validation); each row it refuses must be returned."""
    from qft.batchrational import rows_to_validate

    e = Expression.parse(text)
    names = tuple(params)
    rng = np.random.default_rng(3)
    cols = [np.asarray(params[k], dtype=float) for k in names]
    # every combination of the listed values (each column's values mixed with the others')
    grids = np.meshgrid(*cols, indexing="ij")
    values = np.stack([g.ravel() for g in grids], axis=1)
    values = np.r_[values, values[rng.permutation(values.shape[0])]]
    failures = _scalar_failures(e, values, names)
    rows = rows_to_validate(e, values, names)
    assert rows is not None
    assert set(failures) <= set(rows.tolist()), (text, sorted(set(failures) - set(rows.tolist())))
    assert failures or "a*s - b*s" in text, "each case but the cancellation one has a refused row"


def test_rows_to_validate_is_empty_on_ordinary_families_and_declines_on_dead_times():
    """Benign families prove every row (so the validation is fast, not vacuous); a dead time declines."""
    from qft.batchrational import rows_to_validate

    rng = np.random.default_rng(5)
    v = rng.uniform(0.5, 2.0, size=(500, 5))
    e = Expression.parse("1/(Iyy*s^2*(km*s + 1)*(s/wg + 1)*(s^2/wb^2 + 2*zb*s/wb + 1))")
    assert rows_to_validate(e, v * [0.0123, 0.1, 126, 1000, 0.05], ("Iyy", "km", "wg", "wb", "zb")).size == 0
    e2 = Expression.parse("k*(s/z + 1)^2/((s + p)*(s^2 + 2*zeta*wn*s + wn^2))")
    assert rows_to_validate(e2, v, ("k", "z", "p", "zeta", "wn")).size == 0
    assert rows_to_validate(Expression.parse("k*exp(-tau*s)/(s + 1)"), v[:, :2], ("k", "tau")) is None


@pytest.mark.parametrize("seed", range(3))
def test_rows_to_validate_random_families_against_the_walk(seed):
    """Random coefficients spread over 600 decades (many rows overflow, underflow or pass 1e100)."""
    from qft.batchrational import rows_to_validate

    rng = np.random.default_rng(seed)
    e = Expression.parse("(a*s + b)^2/((c*s^2 + d*s + 1)*(s + a/c))")
    values = 10.0 ** rng.uniform(-300, 300, size=(400, 4)) * rng.choice([-1.0, 1.0], size=(400, 4))
    values[::7, 0] = values[::7, 2]                    # a = c: exact cancellations
    failures = _scalar_failures(e, values, ("a", "b", "c", "d"))
    rows = rows_to_validate(e, values, ("a", "b", "c", "d"))
    assert rows is not None and set(failures) <= set(rows.tolist())
    assert failures and rows.size < values.shape[0]


def test_spec_validation_reports_the_first_refused_plant_as_before():
    """The same first error (row order) as the walk over every plant: a coefficient above 1e100 at k = 3."""
    data = {"qft": 1, "name": "v", "frequencies": [1.0],
            "plant": {"expression": "k*4e99*s/(s + 1)", "parameters": {"k": {"nominal": 0.1, "range": [0.1, 3.0],
                                                                            "points": 30}}},
            "specs": [{"type": "stability", "weight": 1.2}]}
    with pytest.raises(SpecError) as exc:
        parse_spec(data)
    e = Expression.parse("k*4e99*s/(s + 1)")
    ks = np.r_[np.linspace(0.1, 3.0, 30), 0.1]
    first = _scalar_failures(e, ks[:, None], ("k",))[0]
    assert f"k = {ks[first]:.6g}" in str(exc.value) and "above 1e+100" in str(exc.value)
