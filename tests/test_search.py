"""The automatic loop-shaping search (issue 11): bounded gains, posings, graded infeasibility, the CLI options.

Oracles: problems solved by hand.  ``P = g/(s/100 + 1)`` (g in [1, 1.2]) at 1 rad/s with
``|1/(1 + L)| <= 0.5`` and ``C = K (s/z + 1)``: the high-frequency gain is ``K/z``; the loop
phase at 1 rad/s is nearly 0, so ``|1 + L| >= 2`` needs ``K |P| |1 + j/z| >= 1``, i.e.
``K ~ 1`` and the cheapest shape puts ``z`` at its upper limit 100: ``K/z ~ 0.01``.
A static plant with ``|1/(1 + k)| <= 0.5`` needs ``k >= 1`` (the gain range clips it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import LEAD

from qft.controller import AutoRange, Element, Structure
from qft.errors import DesignNotFoundError, SpecError
from qft.expr import Expression
from qft.loop import Design
from qft.plant import Plant
from qft.shaping import (
    POSINGS,
    _Problem,
    admissible_gains,
    classical_starts,
    design_controller,
    infeasibility_db,
)
from qft.spec import Problem, Spec, parse
from qft_cli.main import cli


def _static(weight=0.5):
    return Problem("static", Plant.from_parameters(Expression.parse("1"), []), np.array([1.0]),
                   (Spec("output_disturbance", "od", weight=Expression.parse(str(weight))),))


def _lead_optimum():
    # K/z with z = 100: the least K with |1 + K g (1 + j/100)/(1 + j/100)| >= 2 for g in {1, 1.2} is K = 1
    return 1.0 / 100


# ------------------------------------------------------------------ bounded auto gain
def test_bounded_auto_gain_parses_and_bad_ranges_name_the_key():
    data = dict(LEAD, controller=[{"gain": {"auto": [0.5, 20]}}, {"real_zero": 10}])
    _, design = parse(data)
    assert design.controller_structure.gain_range == (0.5, 20.0) and design.controller_structure.auto_gain
    for bad in ([20, 0.5], [0, 1], [1, ".inf"], "x", [1, 2, 3]):
        raw = yaml.safe_load(yaml.safe_dump(dict(LEAD, controller=[{"gain": {"auto": bad}}]))) if bad != [1, ".inf"] \
            else yaml.safe_load("qft: 1\nname: x\nplant: {expression: '1/s'}\nfrequencies: [1]\n"
                                "specs: [{type: stability, weight: 1.2}]\ncontroller: [{gain: {auto: [1, .inf]}}]\n")
        with pytest.raises(SpecError, match=r"controller\[0\]\.gain\.auto"):
            parse(raw)


@pytest.mark.parametrize("rng, expected", [((0.2, 3.0), 1.0), ((2.0, 5.0), 2.0)])
def test_the_gain_solver_honours_the_range(rng, expected):
    st = Structure((Element("gain", (AutoRange(*rng),)),))
    d = design_controller(_static(), Design(controller_structure=st), margin_db=0.0, spec_margin_db=0.0,
                          time_budget_s=5.0)
    assert d.gain == pytest.approx(expected, rel=1e-9) and d.report.passed
    assert admissible_gains(_static(), Expression.parse("1"), dense=False, gain_range=rng)[0][0] == \
        pytest.approx(expected)


def test_a_range_with_no_admissible_gain_finds_nothing():
    st = Structure((Element("gain", (AutoRange(0.1, 0.5),)),))
    with pytest.raises(DesignNotFoundError, match="does not prove"):
        design_controller(_static(), Design(controller_structure=st), margin_db=0.0, spec_margin_db=0.0,
                          time_budget_s=3.0)


# ------------------------------------------------------------------ graded measure, starts
def test_infeasibility_is_graded_and_zero_where_a_gain_is_admissible():
    p = _static()
    pre = _Problem(p, dense=False)
    v, k, where = infeasibility_db(pre, Expression.parse("1"))
    assert v <= 1e-9 and where[0] == "od"
    # od |1/(1 + k)| <= 0.5 with k <= 0.5: the least worst violation is at k = 0.5: 20 log10((1/1.5)/0.5) dB
    v, k, _ = infeasibility_db(pre, Expression.parse("1"), gain_range=(0.1, 0.5))
    assert v == pytest.approx(20 * math.log10((1 / 1.5) / 0.5), abs=1e-6) and k == pytest.approx(0.5)
    v2, _, _ = infeasibility_db(pre, Expression.parse("1"), gain_range=(0.1, 0.25))
    assert v2 > v > 0                      # farther from feasible, more dB: not a flat penalty


def test_classical_starts_place_leads_and_lags_within_the_ranges():
    _, design = parse(dict(LEAD, controller=[{"gain": "auto"}, {"lead_lag": {"zero": {"free": [0.1, 10]},
                                                                            "pole": {"free": [1, 1000]}}}]))
    st = design.controller_structure
    xs = classical_starts(st, [1.0, 10.0])
    assert xs and all(-1 <= x[0] <= 1 and 0 <= x[1] <= 3 for x in xs)
    assert any(x[1] > x[0] for x in xs) and any(x[1] < x[0] + 0.5 for x in xs)    # leads and lags


# ------------------------------------------------------------------ known optimum, reproducibility
def test_lead_problem_reaches_the_hand_optimum_and_flags_the_range_limit():
    from qft.autodesign import auto_design, range_limits

    problem, design = parse(LEAD)
    d = design_controller(problem, design, time_budget_s=10.0, seed=1, posing="design-frequencies",
                          margin_db=0.0, spec_margin_db=0.0)
    assert d.report.passed and not d.cut_by_budget
    assert d.hf_gain == pytest.approx(_lead_optimum(), rel=2e-3)
    assert [r["key"] for r in range_limits(d.structure, d.free_values)] == ["controller[1].real_zero"]
    again = design_controller(problem, design, time_budget_s=10.0, seed=1, posing="design-frequencies",
                              margin_db=0.0, spec_margin_db=0.0)
    assert again.free_values == d.free_values and again.gain == d.gain          # converged: reproducible
    ad = auto_design(problem, design, time_budget_s=10.0, seed=1, posing="design-frequencies", margin_db=0.0,
                     gain_margin_db=0.0)
    assert ad.info["posing"] == "design-frequencies" and ad.info["weight_margin_db"] == 0.0
    assert "posing design-frequencies, weight margin 0 dB, gain margin 0 dB" in ad.lines[0]
    assert any("ends on the upper end" in line for line in ad.lines)


def test_posings_are_validated():
    assert POSINGS == ("design-frequencies", "stability-dense", "dense")
    problem, design = parse(LEAD)
    from qft.shaping import ShapingError

    with pytest.raises(ShapingError, match="posing"):
        design_controller(problem, design, posing="everywhere")


# ------------------------------------------------------------------ CLI
def _spec(tmp_path, data, name="s.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("extra, option", [
    (["--margin-db", "-1"], "--margin-db"),
    (["--margin-db", "nan"], "--margin-db"),
    (["--gain-margin-db", "inf"], "--gain-margin-db"),
    (["--posing", "everywhere"], "--posing"),
    (["--search", "exhaustive"], "--search"),
    (["--design-frequencies-only", "--posing", "dense"], "--design-frequencies-only"),
    (["--whole-axis-decades", "-1", "--certified"], "--whole-axis-decades"),
    (["--whole-axis-decades", "2"], "--whole-axis-decades"),          # only with the certified search
])
def test_cli_bad_options_exit_2_naming_the_option(tmp_path, extra, option):
    res = CliRunner().invoke(cli, ["design", _spec(tmp_path, LEAD), "--auto", "--out", str(tmp_path / "o"), *extra])
    assert res.exit_code == 2, res.output
    assert option in res.output


def test_cli_posing_and_margins_reach_the_summary(tmp_path):
    import json

    out = tmp_path / "o"
    res = CliRunner().invoke(cli, ["design", _spec(tmp_path, LEAD), "--auto", "--posing", "design-frequencies",
                                   "--margin-db", "0", "--gain-margin-db", "0", "--time-budget", "10",
                                   "--out", str(out)])
    assert res.exit_code == 0, res.output
    auto = json.loads((out / "summary.json").read_text())["auto"]
    assert auto["posing"] == "design-frequencies" and auto["weight_margin_db"] == 0 and auto["gain_margin_db"] == 0
    assert auto["on_range_limit"][0]["key"] == "controller[1].real_zero"
    assert "posing design-frequencies" in (out / "summary.txt").read_text()


def test_cli_no_design_exits_1_with_the_worst_violation(tmp_path):
    data = dict(LEAD, controller=[{"gain": {"auto": [0.01, 0.3]}}, {"real_zero": {"free": [1, 100]}}])
    res = CliRunner().invoke(cli, ["design", _spec(tmp_path, data), "--auto", "--posing", "design-frequencies",
                                   "--time-budget", "5", "--out", str(tmp_path / "o")])
    assert res.exit_code == 1, res.output
    assert "least worst bound violation" in res.output and "output_disturbance by" in res.output
    assert "rad/s" in res.output
    assert "no controller of this structure exists" not in res.output


def test_cli_whole_axis_decades_reaches_the_certified_search(tmp_path):
    import json

    out = tmp_path / "o"
    res = CliRunner().invoke(cli, ["design", _spec(tmp_path, LEAD), "--auto", "--certified", "--whole-axis-decades",
                                   "1", "--time-budget", "4", "--out", str(out)])
    assert res.exit_code in (0, 1), res.output
    assert "beyond the checker's dense grid" in res.output
    if res.exit_code == 0:
        cert = json.loads((out / "summary.json").read_text())["auto"]["certified"]
        assert cert["whole_axis_rows"] is True
