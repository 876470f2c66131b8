"""Automatic loop shaping and prefilter synthesis."""

import json
import os

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import SPECS
from oracle import violation

import qft
from qft.bounds import forbidden_at_own_phase, forbidden_intervals
from qft.check import check_design, high_frequency_gain
from qft.controller import parse_elements
from qft.expr import Expression
from qft.loop import ContinuousLoop
from qft.shaping import (
    ShapingError,
    _fewest_forbidding,
    _Problem,
    admissible_gains,
    design_controller,
    synthesize_prefilter,
)
from qft.spec import _Collector, parse
from qft_cli.main import cli

SEARCH = os.path.join(SPECS, "pitch_search.yaml")
AUTO = os.path.join(SPECS, "pitch_auto.yaml")


def test_elements_build_the_expected_transfer_function():
    col = _Collector()
    st = parse_elements([{"gain": 2}, {"integrator": 1}, {"real_zero": 4}, {"real_pole": 100},
                         {"complex_pole": {"wn": 10, "zeta": 0.5}}, {"lead_lag": {"zero": 1, "pole": 10}},
                         {"notch": {"wn": 50, "zeta_zero": 0.05, "zeta_pole": 0.5}},
                         {"pid": {"kp": 1, "ki": 2, "kd": 3}}], "controller", col)
    assert not col.problems
    s = 1j * np.array([0.3, 7.0, 60.0])
    want = (2 / s * (s / 4 + 1) / (s / 100 + 1) / (s ** 2 / 100 + s / 10 + 1) * (s + 1) / (s / 10 + 1)
            * (s ** 2 / 2500 + 0.1 * s / 50 + 1) / (s ** 2 / 2500 + s / 50 + 1) * (1 + 2 / s + 3 * s))
    np.testing.assert_allclose(st.expression().evaluate(s), want, rtol=1e-12)


def test_element_errors_name_the_key():
    col = _Collector()
    parse_elements([{"real_zero": -1}, {"gain": {"free": [2, 1]}}, {"integrator": 1.5},
                    {"complex_zero": {"wn": 3}}, {"nope": 1}, {"real_pole": "auto"}], "controller", col)
    text = "\n".join(col.problems)
    for key in ("controller[0].real_zero", "controller[1].gain", "controller[2].integrator",
                "controller[3].complex_zero.zeta", "controller[4]", "controller[5].real_pole"):
        assert key in text, text


def test_free_structure_needs_auto(tmp_path):
    res = CliRunner().invoke(cli, ["check", SEARCH])
    assert res.exit_code == 2 and "free parameters" in res.output and "--auto" in res.output
    res = CliRunner().invoke(cli, ["design", SEARCH, "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "--auto" in res.output


def test_own_phase_bounds_equal_single_phase_bounds():
    p = qft.load_spec(os.path.join(SPECS, "pitch.yaml"))
    t = qft.compute_templates(p)
    psi = np.random.default_rng(3).uniform(-2 * np.pi, 0, t.omega.size)
    for spec in p.specs:
        W = spec.limit(t.omega)
        g, lo, hi = forbidden_at_own_phase(spec.type, t.values, t.nominal, W, psi)
        for j in range(t.omega.size):
            _, l2, h2 = forbidden_intervals(spec.type, t.values[:, j], t.nominal[j], W[j], [psi[j]])
            np.testing.assert_allclose(lo[g == j], l2, rtol=1e-12)
            np.testing.assert_allclose(hi[g == j], h2, rtol=1e-12)


def test_admissible_gains_against_a_gain_scan():
    # oracle: scan the gain k of k * shape and evaluate every spec directly at every enforced frequency
    p, design = qft.load(SEARCH)
    pre = _Problem(p, dense=False, realization=design.realization)
    shape = design.controller_structure.expression((0.5, 3.0, 12.0), 1.0)
    pieces = admissible_gains(p, shape, 0.0, _pre=pre)
    realized = design.realization.apply(shape)
    ks = np.geomspace(1e-3, 1e3, 4001)
    ok = np.ones(ks.size, dtype=bool)
    for spec, omega, P, W, _ in pre.groups:
        g = realized.freqresp(omega) * P[0]
        for j in range(omega.size):
            v = violation(spec.type, P[:, j], P[0, j], W[j], ks * abs(g[j]), np.angle(g[j]))
            ok &= v <= 1e-12 * max(W[j], 1)
    inside = np.zeros(ks.size, dtype=bool)
    for a, b in pieces:
        inside |= (ks > a) & (ks < b)
    near = np.zeros(ks.size, dtype=bool)
    for a, b in pieces:
        near |= (np.abs(np.log(ks / a)) < 1e-3) | (np.abs(np.log(ks / b)) < 1e-3 if np.isfinite(b) else False)
    assert np.array_equal(inside[~near], ok[~near])


def test_fewest_forbidding():
    assert _fewest_forbidding(np.array([0.0, 1.0, 3.0]), np.array([2.0, 4.0, np.inf])) == 1
    assert _fewest_forbidding(np.array([1.0]), np.array([2.0])) == 0


def test_prefilter_lp_fits_the_corridor():
    p, design = qft.load(AUTO)
    F, t = synthesize_prefilter(p, design.realized_controller, 2, 3)
    assert abs(complex(F.freqresp(0.0)) - 1) < 1e-12 and t > 0
    r = F.rational()
    assert np.all(np.roots(r.den).real < 0) and np.all(np.roots(r.num).real < 0)   # stable, minimum phase
    rep = check_design(p, ContinuousLoop(design.realized_controller, F))
    assert rep.spec("tracking").passed


def test_prefilter_refuses_when_the_spread_exceeds_the_corridor():
    p = qft.load_spec(AUTO)
    weak = Expression.parse("0.1/s")
    with pytest.raises(ShapingError, match="spread"):
        synthesize_prefilter(p, weak, 2, 3)


@pytest.mark.slow
def test_design_controller_small_budget_is_verified():
    # a short search on the pitch problem still returns a design that the checker passes
    p, design = qft.load(SEARCH)
    d = design_controller(p, design, time_budget_s=4.0, seed=2, maxiter=8)
    assert d.report.stability.passed
    hf, rd = high_frequency_gain(d.realized)
    assert hf == pytest.approx(d.hf_gain) and rd == 0
    for z in d.free_values:
        assert 0.1 <= z <= 100


def test_failed_search_says_what_it_found_and_exits_1(tmp_path):
    # no phase lead: the double integrator cannot be stabilized; the search says what the best shape
    # misses, never that the structure is infeasible (it has not proved that), and the CLI exits 1, not 2
    from qft.errors import DesignNotFoundError

    with open(SEARCH) as fh:
        spec = yaml.safe_load(fh)
    spec["controller"] = [{"gain": "auto"}, {"real_pole": {"free": [0.1, 10]}}]
    spec.pop("prefilter")
    expected = (r"the search found no design in [0-9.]+ s \([0-9]+ shapes\); the best shape at .* leaves 37 of 37 "
                r"plants unstable.*does not prove the structure infeasible")
    with pytest.raises(DesignNotFoundError, match=expected):
        design_controller(*parse(spec), time_budget_s=3.0, maxiter=5)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["design", str(path), "--auto", "--time-budget", "3", "--out", str(out)])
    assert res.exit_code == 1, res.output
    assert "no design: the search found no design" in res.output
    assert not out.exists()          # nothing written, not even the folder


@pytest.mark.slow
def test_cli_auto_design(tmp_path):
    out = tmp_path / "auto"
    res = CliRunner().invoke(cli, ["design", SEARCH, "--auto", "--seed", "1", "--time-budget", "30",
                                   "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "realized high-frequency gain" in res.output
    _, designed = parse(yaml.safe_load((out / "design.yaml").read_text()))
    assert designed.controller is not None and designed.prefilter is not None
    summary = json.loads((out / "summary.json").read_text())
    assert summary["check"]["passed"] and summary["auto"]["hf_gain"] > 0
    assert summary["check"]["controller"]["hf_gain"] == pytest.approx(summary["auto"]["hf_gain"])
    assert summary["check"]["controller"]["relative_degree"] == 0
    # at least 40 % below eq. 20's high-frequency gain (0.052 s^2, the same roll-off)
    assert summary["auto"]["hf_gain"] <= 0.6 * 0.052 * 300 ** 2
    # the shipped automatic designs pass the checker; pitch_auto is the CI gate's passing spec
    assert CliRunner().invoke(cli, ["check", AUTO]).exit_code == 0
    assert CliRunner().invoke(cli, ["check", os.path.join(SPECS, "toolbox_ex2_auto.yaml")]).exit_code == 0
