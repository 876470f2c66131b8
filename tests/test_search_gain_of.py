"""A range on the controller's high-frequency gain: ``gain: {auto: [lo, hi], of: high_frequency}`` (issue 11).

QFTbx bounds ``k`` of ``k prod(s + z)/prod(s + p)``, i.e. ``lim s^r C(s)``; qft's gain element is the
DC-normalized gain, so for ``C = K (s/z + 1)`` the range on ``k = K/z`` is a different gain-element
range for every zero ``z``.

Oracle (solved by hand, as in ``test_search.py``): ``P = g/(s/100 + 1)``, ``g in [1, 1.2]``,
``|1/(1 + L)| <= 0.5`` at 1 rad/s; unbounded, the least ``K/z`` is 0.01 (``K = 1``, ``z = 100``).
With ``K/z >= 0.03`` the least is 0.03 exactly (any ``z >= 34`` admits ``K = 0.03 z >= 1``); with
``K/z <= 0.005`` nothing is admissible.
"""

from __future__ import annotations

import pytest

from qft.autodesign import auto_design, range_limits
from qft.controller import AutoRange
from qft.errors import DesignNotFoundError, SpecError
from qft.shaping import design_controller
from qft.spec import parse

LEAD = {
    "qft": 1, "name": "one-zero lead",
    "plant": {"expression": "g/(s/100 + 1)", "parameters": {"g": {"nominal": 1, "range": [1, 1.2], "points": 2}}},
    "frequencies": [1],
    "specs": [{"type": "output_disturbance", "weight": 0.5}],
}


def _lead(gain):
    return parse(dict(LEAD, controller=[{"gain": gain}, {"real_zero": {"free": [1, 100]}}]))


def test_the_key_parses_and_bad_values_name_the_key_and_the_choices():
    _, design = _lead({"auto": [0.03, 1.0], "of": "high_frequency"})
    st = design.controller_structure
    assert st.elements[0].values[0] == AutoRange(0.03, 1.0, "high_frequency")
    assert st.hf_gain_range == (0.03, 1.0) and st.gain_range == (0.0, float("inf")) and st.auto_gain
    _, design = _lead({"auto": [0.03, 1.0], "of": "gain"})
    assert design.controller_structure.gain_range == (0.03, 1.0)
    with pytest.raises(SpecError, match=r"controller\[0\]\.gain\.of: expected one of gain, high_frequency"):
        _lead({"auto": [0.03, 1.0], "of": "k"})
    with pytest.raises(SpecError, match=r"controller\[0\]\.gain\.off: unknown key; did you mean 'of'"):
        _lead({"auto": [0.03, 1.0], "off": "gain"})
    with pytest.raises(SpecError, match="read by YAML as a boolean"):
        _lead({"auto": [0.03, 1.0], True: "high_frequency"})          # what YAML makes of `on: ...`
    with pytest.raises(SpecError, match=r"controller\[0\]\.gain\.auto: gain range"):
        _lead({"auto": [1.0, 0.03], "of": "high_frequency"})


def test_a_floor_on_the_high_frequency_gain_is_met_exactly_and_flagged():
    problem, design = _lead({"auto": [0.03, 1.0], "of": "high_frequency"})
    d = design_controller(problem, design, time_budget_s=10.0, seed=1, posing="design-frequencies",
                          margin_db=0.0, spec_margin_db=0.0)
    assert d.report.passed
    assert abs(d.hf_gain) == pytest.approx(0.03, rel=1e-6)        # the floor, not the unbounded 0.01
    assert d.free_values[0] >= 0.03 ** -1 * 1.0 - 1e-6            # z >= 1/0.03: K = 0.03 z >= 1
    lim = [r for r in range_limits(d.structure, d.free_values, d.gain) if r["key"] == "controller[0].gain"]
    assert lim and lim[0]["end"] == "lower" and lim[0]["of"] == "high_frequency"
    assert lim[0]["value"] == pytest.approx(0.03, rel=1e-6)
    # the same range on the gain element is another problem: K >= 0.03 leaves the optimum at 0.01
    problem, design = _lead({"auto": [0.03, 1.0]})
    d2 = design_controller(problem, design, time_budget_s=10.0, seed=1, posing="design-frequencies",
                           margin_db=0.0, spec_margin_db=0.0)
    assert abs(d2.hf_gain) == pytest.approx(0.01, rel=2e-3)


def test_a_ceiling_below_the_optimum_finds_nothing_and_certified_refuses_it():
    problem, design = _lead({"auto": [1e-4, 0.005], "of": "high_frequency"})
    with pytest.raises(DesignNotFoundError, match="does not prove"):
        design_controller(problem, design, time_budget_s=3.0, posing="design-frequencies",
                          margin_db=0.0, spec_margin_db=0.0)
    with pytest.raises(SpecError, match="certified search does not take a range on the high-frequency gain"):
        auto_design(problem, design, time_budget_s=3.0, search="certified")
