"""The checker against independent evaluations (python-control, hand cases)."""

import os

import control
import numpy as np
import pytest
from conftest import SPECS

import qft
from qft.check import check_design
from qft.spec import parse


def spec_dict(expression, params, freqs, specs, controller, prefilter=None):
    d = {"qft": 1, "name": "t", "plant": {"expression": expression, "parameters": params},
         "frequencies": freqs, "specs": specs, "controller": controller}
    if prefilter:
        d["prefilter"] = prefilter
    return d


def test_design_frequency_margin_sign_matches_direct_evaluation():
    # eq. 20 on the pitch problem: at each design frequency the margin is
    # negative exactly where some plant's |L/(1+L)| exceeds W there
    p, design = qft.load(os.path.join(SPECS, "pitch.yaml"))
    r = check_design(p, design, points=200).to_dict()
    stab = next(s for s in r["specs"] if s["type"] == "stability")
    P = p.plant.freqresp(p.frequencies)
    C = design.controller.freqresp(p.frequencies)
    T = np.abs(C * P / (1 + C * P)).max(axis=0)
    for row, t in zip(stab["design_frequencies"], T):
        assert row["passed"] == (t <= 1.2), (row, t)
    assert not stab["design_frequencies"][5]["passed"]       # 20 rad/s


def test_dense_grid_worst_matches_python_control():
    p, design = qft.load(os.path.join(SPECS, "pitch.yaml"))
    r = check_design(p, design, points=1000)
    stab = r.spec("stability").to_dict()
    C = control.tf([0.052, 1.3, 5.2, 2.6], [1, 0])
    w = np.geomspace(1, 100, 200001)
    worst = 0.0
    for Iyy, km in p.plant.values:
        T = control.feedback(C * control.tf([1], [Iyy * km, Iyy, 0, 0]), 1)
        worst = max(worst, np.abs(T(1j * w)).max())
    assert stab["worst"]["value"] == pytest.approx(worst, rel=1e-6)
    assert stab["worst"]["margin_db"] == pytest.approx(20 * np.log10(1.2 / worst), abs=1e-5)


def test_violation_between_design_frequencies_is_caught():
    # a resonant plant whose peak lies between the design frequencies 0.1 and 10
    d = spec_dict("k/(s^2 + 0.2*s + 1)", {"k": {"nominal": 1, "range": [1, 1.2], "points": 2}},
                  [0.1, 10], [{"type": "stability", "weight": 1.5}], "0.5")
    r = check_design(*parse(d))
    assert all(x.passed for x in r.design_frequencies)       # fine at 0.1 and 10
    worst = r.specs[0].worst.to_dict()
    assert not r.passed and worst["margin_db"] < 0
    assert 0.5 < worst["omega"] < 2.0
    # independent: |L/(1 + L)| on a fine grid
    w = np.geomspace(0.5, 2, 100001)
    s = 1j * w
    vals = [np.abs(0.5 * k / (s ** 2 + 0.2 * s + 1 + 0.5 * k)).max() for k in (1.0, 1.2)]
    assert worst["value"] == pytest.approx(max(vals), rel=1e-6)


def test_stability_of_every_plant_against_python_control():
    # a gain that destabilizes the high-gain plants but not the nominal
    d = spec_dict("k/(s*(s + 1)*(s + 2))", {"k": {"nominal": 1, "range": [1, 8], "points": 8}},
                  [1], [{"type": "stability", "weight": 10}], "0.75")
    p, design = parse(d)
    r = check_design(p, design)
    unstable = sorted(u.parameters["k"] for u in r.stability.unstable_plants)
    want = sorted(k for (k,) in p.plant.values
                  if np.any(control.feedback(0.75 * control.tf([k], [1, 3, 2, 0]), 1).poles().real >= 0))
    assert unstable == want and unstable == [8.0]    # 0.75 k < 6 is the Routh limit
    assert r.stability.nominal_stable and not r.stability.passed and not r.passed


@pytest.mark.parametrize("gain,stable", [(2.0, True), (2.4, False)])
def test_delay_plant_stability_hand_case(gain, stable):
    # K e^{-s}/(s + 1): critical gain sqrt(1 + w^2) = 2.262 at w + atan(w) = pi
    d = spec_dict("exp(-s)/(s + 1)", {}, [1], [{"type": "stability", "weight": 100}], str(gain))
    r = check_design(*parse(d))
    assert r.stability.passed is stable
    assert "Pade" in r.stability.method


def test_tracking_envelope_and_prefilter_dc_warning():
    p, design = qft.load(os.path.join(SPECS, "pitch.yaml"))
    r = check_design(p, design, points=200)
    tr = r.spec("tracking").to_dict()
    assert not tr["passed"] and tr["worst"]["margin_db"] < -30      # eq. 21 has F(0) = 75
    assert any("DC gain is 75" in w for w in r.warnings)
    # independent: |F T| / |TU| for every plant at the reported omega
    w = tr["worst"]["omega"]
    s = 1j * w
    F = (100 * s + 7500) / ((s + 5) * (s + 20))
    C = 0.052 * s ** 2 + 1.3 * s + 5.2 + 2.6 / s
    tu = abs((100 * s + 200) / ((s + 2) * (s ** 2 + 20 * s + 100)))
    ft = max(abs(F * C / (Iyy * s ** 2 * (km * s + 1)) / (1 + C / (Iyy * s ** 2 * (km * s + 1))))
             for Iyy, km in p.plant.values)
    assert tr["worst"]["margin_db"] == pytest.approx(20 * np.log10(tu / ft), abs=1e-9)


def test_handshaped_pitch_design_passes_and_report_fields():
    d = check_design(*qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))).to_dict()
    assert d["passed"] is True and d["report_version"] == 4
    assert {"passed", "specs", "stability", "design_frequencies"} <= set(d)
    for s in d["specs"]:
        assert {"type", "passed", "worst", "design_frequencies"} <= set(s)
        assert {"value", "limit", "margin_db", "omega", "parameters"} <= set(s["worst"])
        for row in s["design_frequencies"]:
            assert {"omega", "margin_db", "passed"} <= set(row)
    assert d["stability"]["passed"] and d["stability"]["unstable_plants"] == []
    # per plant: how stability was decided (report_version 3)
    per = d["stability"]["per_plant"]
    assert len(per) == d["stability"]["n_plants"] == 37
    assert all(r["stable"] and r["how"].startswith("exact root count") and r["max_pole_real"] < 0 for r in per)


def test_per_plant_stability_records_name_the_method_and_the_unstable_plants():
    # a dead time: each plant by the Nyquist count; a gain too high: the unstable plants are marked
    p, design = qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    from qft.loop import continuous_stability

    st = continuous_stability(p.plant, qft.Expression.parse("2*(s/6 + 1)^2*(s + 1)/s*exp(-0.004*s)"))
    assert {r.how for r in st.plants} == {"Nyquist count, exact dead time"} and all(r.stable for r in st.plants)
    st = continuous_stability(p.plant, qft.Expression.parse("2*(s/6 + 1)^2*(s + 1)/s*exp(-0.05*s)"))
    marked = {tuple(sorted(r.parameters.items())) for r in st.plants if not r.stable}
    assert marked == {tuple(sorted(u.parameters.items())) for u in st.unstable_plants} and marked


def test_override_controller():
    p, design = qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    r = check_design(p, design.with_filters(controller="0.5"), points=100)
    assert not r.passed and not r.stability.passed    # P with a double integrator and a gain


def test_chart_draws_the_checked_realized_loop():
    # the Nichols chart's loop is the loop the checker judges: the realized controller
    from qft.plotting import plot_nichols

    p, design = qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    b = qft.compute_bounds(p, phase_step_deg=5.0)
    ax = plot_nichols(p, b, design)
    line = next(ln for ln in ax.get_lines() if str(ln.get_label()).startswith("nominal loop"))
    w = np.geomspace(p.frequencies.min() / 10, p.frequencies.max() * 10, 2000)
    w = np.union1d(w, p.frequencies)
    j = np.searchsorted(w, 200.0)
    want = 20 * np.log10(abs(design.realized_controller.freqresp(w[j]) * p.plant.freqresp(w[j])[0, 0]))
    ideal = 20 * np.log10(abs(design.controller.freqresp(w[j]) * p.plant.freqresp(w[j])[0, 0]))
    assert line.get_ydata()[j] == pytest.approx(want, abs=1e-9)
    assert abs(want - ideal) > 1.0        # the roll-off matters here: drawing the ideal loop would be wrong


def test_an_unstable_prefilter_fails_the_check():
    # the tracking corridor judges |F| only: an unstable F (a right-half-plane pole) must fail on its own
    p, design = qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    bad = design.with_filters(prefilter="(s + 1)/(s - 1)*(s/100 + 1)*(s/400 + 1)/((s/6 + 1)*(s/10 + 1))")
    r = check_design(p, bad.loop(), points=300)
    assert not r.passed and any("unstable" in f for f in r.failures())
    assert check_design(p, design.loop(), points=300).passed


def test_an_unrealizable_prefilter_is_named_in_the_report():
    import qft
    from qft.check import check_design

    problem, design = qft.load("specs/pitch_handshaped.yaml")
    rep = check_design(problem, design.with_filters(prefilter="(s/5 + 1)"), points=200, whole_axis=False)
    assert any("prefilter (s/5 + 1) is improper" in w for w in rep.warnings)
    rep = check_design(problem, design.with_filters(prefilter="exp(-0.01*s)/(s/5 + 1)"), points=200, whole_axis=False)
    assert any("has a dead time of 0.01 s" in w for w in rep.warnings)
    rep = check_design(problem, design, points=200, whole_axis=False)
    assert not any("improper" in w or "dead time" in w for w in rep.warnings)
