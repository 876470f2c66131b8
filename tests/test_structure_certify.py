"""The certified structure search (qft.certify.structure): lower bounds, proofs of infeasibility, the CLI.

Oracles: the hand-solved one-zero lead problem of tests/test_search.py (least high-frequency gain
0.01 with the zero on its upper limit) and a problem no controller can meet: a static plant with
``|1/(1 + L)| <= 0.5`` and ``|C/(1 + L)| <= 0.4`` at 1 rad/s needs ``|1 + C| >= 2`` and
``|C| <= 0.4 |1 + C| <= 0.4 (1 + |C|)``, i.e. ``|C| <= 2/3`` and so ``|1 + C| <= 5/3 < 2``.
Enclosures are checked against point evaluations (a brute-force sample of the box).

A pure gain on ``P = 1/(s (s + 1)^2)``, hand-solved: ``L(j0.5) = 1.6 K e^{-j 143.13 deg}``, so
``|1/(1 + L(j0.5))| <= W_S`` needs ``K >= K_S(W_S)`` (``K_S(0.5) ~ 1.7``); ``L(j1) = -K/2``, so
``|L/(1 + L)|(j1) <= 1.3`` holds for ``K <= 2/2.3 * 1.3 = 1.1304`` or ``K >= 8.667``, and the
closed loop ``s^3 + 2 s^2 + s + K`` is stable only for ``K < 2``.  With ``W_S = 0.5`` no gain passes
(the bounds forbid ``(0, 1.7)`` and ``(1.1304, 8.667)``, the interval Routh test ``[2, inf)``); with
``W_S = 0.86`` the gains ``[~1.12, 1.1304]`` pass: near the edge, 1 % wide.

Soundness oracle: QFTbx's own controllers pass qft's check (benchmarks/literature/README.md, the
oracle table pinned by tests/test_literature.py): at the design frequencies on all 27 problems, and
densely on acc90, dcm-T33, acc90-extended, msf-extended and maglev-lower-extended; the prover must
never discard them.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import LEAD, qftbx_designs

from qft.certify.structure import _element_polar, box_excluded, certify_structure
from qft.certify.structure_rows import proof_rows
from qft.errors import QFTError
from qft.expr import Expression
from qft.shaping import design_controller
from qft.spec import parse
from qft_cli.main import cli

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
    assert c.lower_bound <= 0.01 * 1.0001 <= c.upper_bound * 1.0002   # the hand optimum K/z = 0.01 inside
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
    # lifted behind the option (an experiment): a sound answer, the lower bound below the design
    c = certify_structure(problem, design, time_budget_s=2.0, posing="design-frequencies", max_parameters=5,
                          search_share=0.5)
    assert c.status in ("optimal", "inconclusive") and c.design is not None
    assert all(s.bounds_passed for s in c.design.report.specs)            # at the design frequencies
    assert c.lower_bound <= c.upper_bound * (1 + 1e-9)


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


def _gain_only(w_s):
    return {"qft": 1, "name": "pure gain, lead needed", "plant": {"expression": "1/(s*(s + 1)^2)"},
            "frequencies": [0.5, 1],
            "specs": [{"type": "output_disturbance", "weight": w_s, "frequencies": [0.5]},
                      {"type": "stability", "weight": 1.3, "frequencies": [1]}],
            "controller": [{"gain": "auto"}]}


def test_a_pure_gain_where_phase_lead_is_needed_is_proved_infeasible():
    problem, design = parse(_gain_only(0.5))
    c = certify_structure(problem, design, time_budget_s=5.0, posing="design-frequencies")
    assert c.status == "infeasible" and c.design is None and math.isinf(c.lower_bound)
    assert "no controller of this structure exists" in c.text()
    # every gain: the bounds below 8.667, the interval Routh test beyond 2
    for k, want in ((0.5, True), (1.0, True), (1.5, True), (5.0, True), (20.0, True), (1e6, True)):
        assert box_excluded(problem, design, [], k, "design-frequencies") is want


def test_a_feasible_pure_gain_near_the_edge_is_never_called_infeasible():
    problem, design = parse(_gain_only(0.86))
    for k in (1.125, 1.13):            # inside the hand-solved [~1.12, 1.1304]
        assert not box_excluded(problem, design, [], k, "design-frequencies")
    assert box_excluded(problem, design, [], 1.14, "design-frequencies")   # just past the stability bound
    c = certify_structure(problem, design, time_budget_s=5.0, posing="design-frequencies")
    assert c.status != "infeasible" and c.design is not None and c.design.report.passed
    assert 1.11 <= c.lower_bound <= c.upper_bound <= 1.1305


def test_a_tiny_budget_gives_an_inconclusive_answer_with_its_gap_and_is_honoured():
    data = dict(LEAD, controller=[{"gain": "auto"}, {"real_zero": {"free": [1, 100]}},
                                  {"real_pole": {"free": [100, 1000]}}])
    problem, design = parse(data)
    t = time.perf_counter()
    # a relative gap of 1e-12 cannot close in 0.4 s however warm the caches (1e-6 sometimes did: "optimal")
    c = certify_structure(problem, design, time_budget_s=0.4, posing="design-frequencies", tolerance=1e-12)
    elapsed = time.perf_counter() - t
    assert c.status == "inconclusive" and c.open_boxes > 0 and c.open_box is not None
    assert elapsed <= 0.4 + 0.5
    assert c.lower_bound > 0 and (c.gap is None or c.gap > 0) and "inconclusive" in c.text()


def test_qftbx_designs_that_pass_are_never_discarded():
    for name, problem, design, values, gain in qftbx_designs({"toolbox-2", "dcm-k", "fopdt", "unstable", "maglev-upper",
                                                       "acc90-extended", "dcm-T33", "msf-extended"}):
        assert not box_excluded(problem, design, values, gain, "design-frequencies", rel=1e-6), name
        if name in ("acc90-extended", "dcm-T33", "msf-extended"):       # these pass the dense check too
            assert not box_excluded(problem, design, values, gain, "dense"), name


def test_proof_rows_are_at_the_checkers_frequencies_without_margins():
    from qft.check import _spec_grid

    problem, _ = parse(dict(LEAD, frequencies=[1, 10]))
    r = proof_rows(problem, "dense", pool_points=7)
    grid = _spec_grid(problem, problem.specs[0], 1000, 1.0)
    assert np.all(np.isin(r.omega_all, grid)) and np.all(np.isin([1.0, 10.0], r.omega_all))
    spec, omega, P, W, _, every = r.groups[0]
    assert np.allclose(W, 0.5 * 10 ** (2e-6 / 20), rtol=1e-12, atol=0)      # no margin, the tolerance added
    assert every.tolist() == np.isin(omega, [1.0, 10.0]).tolist()
    assert proof_rows(problem, "design-frequencies").omega_all.tolist() == [1.0, 10.0]


def test_relative_magnitude_enclosures_hold_every_sampled_point():
    from qft.certify.structure import _Enclosure
    from qft.controller import Element, Free, Structure

    st = Structure((Element("gain", ("auto",)), Element("real_zero", (Free(0.1, 100.0),)),
                    Element("lead_lag", (Free(1.0, 30.0), Free(2.0, 500.0))), Element("integrator", (1,)),
                    Element("complex_pole", (Free(1.0, 10.0), Free(0.2, 0.8)))))
    omega = np.geomspace(0.01, 1000, 41)
    enc = _Enclosure(st, None, omega)
    rng = np.random.default_rng(0)
    base, span = np.log10([0.1, 1, 2, 1, 0.2]), np.log10([1000, 30, 250, 10, 4])
    for _ in range(40):
        lo = base + rng.random(5) * span * 0.6
        hi = lo + rng.random(5) * 0.5
        w_star = 10 ** rng.uniform(-2, 3)
        r_lo, r_hi, s_lo, s_hi = enc.relative(lo, hi, w_star)
        for _ in range(10):
            e = st.expression(tuple(10 ** (lo + rng.random(5) * (hi - lo))), 1.0)
            m, ms = np.log(np.abs(e.freqresp(omega))), float(np.log(np.abs(e.freqresp(np.array([w_star]))[0])))
            assert np.all(m - ms >= r_lo) and np.all(m - ms <= r_hi) and s_lo <= ms <= s_hi
    # the relative ranges are exact for real zeros and poles: the corners reach both ends
    st2 = Structure((Element("gain", ("auto",)), Element("real_zero", (Free(1.0, 10.0),))))
    r_lo, r_hi, _, _ = _Enclosure(st2, None, np.array([100.0])).relative(np.array([0.0]), np.array([1.0]), 0.5)
    ends = [0.5 * (np.log1p((100 / z) ** 2) - np.log1p((0.5 / z) ** 2)) for z in (1.0, 10.0)]
    assert r_lo[0] == pytest.approx(min(ends), abs=1e-9) and r_hi[0] == pytest.approx(max(ends), abs=1e-9)


def test_cut_frequencies_are_checker_grid_points_where_a_controller_fails():
    from qft.certify.structure_rows import worst_grid_points
    from qft.check import _spec_grid

    problem, _ = parse(dict(LEAD, frequencies=[1, 10]))
    grid = _spec_grid(problem, problem.specs[0], 1000, 1.0)
    # |1/(1 + L)| <= 0.5 with C = 0.5: |1 + 0.5 g/(1 + j w/100)| < 2 everywhere, worst at high frequency
    worst = worst_grid_points(problem, "dense", Expression.parse("0.5"))
    assert set(worst) == {problem.specs[0].label} and np.all(np.isin(worst[problem.specs[0].label], grid))
    assert worst_grid_points(problem, "dense", Expression.parse("100")) == {}       # |S| <= 1/99: passes
    assert worst_grid_points(problem, "design-frequencies", Expression.parse("0.5")) == {}
    off = float(grid[10]) * 1.0001                                                  # not a grid point: dropped
    r = proof_rows(problem, "dense", pool_points=7, extra={problem.specs[0].label: [float(grid[500]), off]})
    assert float(grid[500]) in r.omega_all and off not in r.omega_all
