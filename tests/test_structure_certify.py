"""The certified structure search (qft.certify.structure): lower bounds, proofs of infeasibility, the CLI.

Oracles: the hand-solved one-zero lead problem of tests/test_search.py (least high-frequency gain
0.01 with the zero on its upper limit) and a problem no controller can meet: a static plant with
``|1/(1 + L)| <= 0.5`` and ``|C/(1 + L)| <= 0.4`` at 1 rad/s needs ``|1 + C| >= 2`` and
``|C| <= 0.4 |1 + C| <= 0.4 (1 + |C|)``, i.e. ``|C| <= 2/3`` and so ``|1 + C| <= 5/3 < 2``.
Enclosures are checked against point evaluations (a brute-force sample of the box).
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from cli.main import cli
from qft.certify.structure import _element_polar, certify_structure
from qft.errors import QFTError
from qft.expr import Expression
from qft.shaping import design_controller
from qft.spec import parse
from tests.test_search import LEAD

INFEASIBLE = {
    "qft": 1, "name": "no controller meets both",
    "plant": {"expression": "1"},
    "frequencies": [1],
    "specs": [{"type": "output_disturbance", "weight": 0.5}, {"type": "control_effort", "weight": 0.4}],
    "controller": [{"gain": "auto"}, {"lead_lag": {"zero": {"free": [0.1, 10]}, "pole": {"free": [0.1, 10]}}}],
}


@pytest.mark.parametrize("kind, box, text", [
    ("real_zero", [(0.5, 3.0)], "(s/{0} + 1)"),
    ("real_pole", [(0.5, 3.0)], "1/(s/{0} + 1)"),
    ("complex_zero", [(0.5, 3.0), (0.1, 0.9)], "(s^2/{0}^2 + 2*{1}*s/{0} + 1)"),
    ("complex_pole", [(0.5, 3.0), (0.2, 0.7)], "1/(s^2/{0}^2 + 2*{1}*s/{0} + 1)"),
    ("pid", [(0.5, 2.0), (0.1, 1.0), (0.01, 0.5)], "({0} + {1}/s + {2}*s)"),
])
def test_element_enclosures_hold_every_sampled_point(kind, box, text):
    omega = np.array([0.1, 0.7, 1.0, 2.0, 9.0])
    m_lo, m_hi, p_lo, p_hi = _element_polar(kind, box, omega)
    rng = np.random.default_rng(4)
    for _ in range(60):
        vals = [lo * (hi / lo) ** rng.random() for lo, hi in box]
        h = Expression.parse(text.format(*map(repr, vals))).freqresp(omega)
        assert np.all(np.log(np.abs(h)) >= m_lo - 1e-12) and np.all(np.log(np.abs(h)) <= m_hi + 1e-12)
        ph = np.angle(h)
        # the phase interval, modulo 2 pi
        inside = ((ph - p_lo) % (2 * np.pi)) <= (p_hi - p_lo) + 1e-12
        assert np.all(inside | (p_hi - p_lo >= 2 * np.pi))


def test_lower_bound_is_below_every_found_design_and_near_the_hand_optimum():
    problem, design = parse(LEAD)
    c = certify_structure(problem, design, time_budget_s=8.0, posing="design-frequencies", tolerance=0.01)
    assert c.status == "optimal" and c.design is not None and c.design.report.passed
    assert c.lower_bound <= c.upper_bound <= 1.0101 * c.lower_bound
    assert c.lower_bound <= 0.01 * 1.0001            # the hand optimum K/z = 0.01 (K = 1, z = 100)
    for seed in (0, 1, 2):
        d = design_controller(problem, design, time_budget_s=6.0, seed=seed, posing="design-frequencies",
                              margin_db=0.0, spec_margin_db=0.0)
        assert d.hf_gain >= c.lower_bound * (1 - 1e-9)
    assert "optimal within" in c.text() and c.to_dict()["status"] == "optimal"


def test_an_infeasible_structure_is_proved_infeasible():
    problem, design = parse(INFEASIBLE)
    c = certify_structure(problem, design, time_budget_s=10.0, posing="design-frequencies", search_share=0.2)
    assert c.status == "infeasible" and c.design is None and c.open_boxes == 0
    assert "no controller of this structure exists" in c.text()


def test_too_many_parameters_are_refused():
    data = dict(LEAD, controller=[{"gain": "auto"}] + [{"real_zero": {"free": [1, 10]}}] * 2 +
                [{"real_pole": {"free": [10, 100]}}] * 2)
    problem, design = parse(data)
    with pytest.raises(QFTError, match="at most 4"):
        certify_structure(problem, design, time_budget_s=2.0)


@pytest.mark.slow
def test_cli_certified_infeasible_exits_1_and_says_so(tmp_path):
    path = tmp_path / "inf.yaml"
    path.write_text(yaml.safe_dump(INFEASIBLE))
    res = CliRunner().invoke(cli, ["design", str(path), "--auto", "--certified", "--posing", "design-frequencies",
                                   "--margin-db", "0", "--gain-margin-db", "0", "--time-budget", "10",
                                   "--out", str(tmp_path / "o")])
    assert res.exit_code == 1, res.output
    assert "no controller of this structure exists" in res.output
    # the global search never claims it
    res = CliRunner().invoke(cli, ["design", str(path), "--auto", "--posing", "design-frequencies",
                                   "--time-budget", "4", "--out", str(tmp_path / "o2")])
    assert res.exit_code == 1 and "no controller of this structure exists" not in res.output
