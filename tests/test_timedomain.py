"""Time-domain validation: the exact dead-time simulation, the window from the slowest pole, dipoles."""

import os

import numpy as np
import pytest
from conftest import SPECS, write_spec

import qft
from qft.expr import Expression
from qft.timedomain import closed_loop_poles, simulate_delay_loop, slow_dipoles, time_validation


def _r(text):
    return Expression.parse(text).rational()


def test_delay_loop_against_a_high_order_pade_and_the_hand_case():
    import control

    C, P = _r("2*(s + 1)/s"), _r("exp(-0.2*s)/((s + 1)*(0.5*s + 1))")
    t = np.arange(0.0, 12.0 + 1e-9, 0.002)
    y = simulate_delay_loop(C, P, t)
    # hand case: nothing reaches the output before the dead time
    assert np.all(y[t < 0.2 - 1e-12] == 0.0)
    # oracle: python-control with a Pade approximant of order 12 (accurate to ~1e-6 here)
    num, den = control.pade(0.2, 12)
    Pp = control.tf(P.num, P.den) * control.tf(num, den)
    yo = control.step_response(control.feedback(control.tf(C.num, C.den) * Pp, 1), t).outputs
    assert np.max(np.abs(y - yo)) < 2e-4          # first-order hold of the delayed input: O(dt^2)
    # the disturbance path: y = P/(1 + C P) d
    yd = simulate_delay_loop(C, P, t, r=0.0, d=1.0)
    yo = control.step_response(control.feedback(Pp, control.tf(C.num, C.den)), t).outputs
    assert np.max(np.abs(yd - yo)) < 2e-4


def test_delay_loop_with_a_biproper_controller_converges_at_second_order():
    # a reference step makes u jump through a biproper C (high-frequency gain 5000): the jump is held
    import control

    C = _r("2*(s/6 + 1)^2*(s + 1)/s/(s/300 + 1)^2")
    P = _r("exp(-0.01*s)/(0.0123*s^2*(0.1*s + 1))")
    num, den = control.pade(0.01, 6)
    L = control.tf(C.num, C.den) * control.tf(P.num, P.den) * control.tf(num, den)
    errs = []
    for dt in (2e-4, 1e-4):
        t = np.arange(0.0, 1.0, dt)
        yo = control.step_response(control.feedback(L, 1), t).outputs
        errs.append(np.max(np.abs(simulate_delay_loop(C, P, t) - yo)))
    assert errs[1] < 5e-3 and errs[0] / errs[1] > 3.0         # O(dt^2): halving dt quarters the error


def test_delay_plant_family_is_simulated_with_its_dead_time(tmp_path):
    def mutate(d):
        d["plant"]["expression"] = "exp(-0.005*s)/(Iyy*s^2*(km*s + 1))"
        d["plant"]["parameters"]["Iyy"]["points"] = 2
        d["plant"]["parameters"]["km"]["points"] = 2
    problem, design = qft.load(write_spec(tmp_path, mutate))
    tv = time_validation(problem, design, points=400)
    assert tv.delay_s == pytest.approx(0.005)
    assert "dead time 0.005 s simulated exactly" in "\n".join(tv.lines())
    # the first 5 ms of every response are exactly zero
    assert np.all(tv.responses[:, tv.t < 0.005 - 1e-12] == 0.0)


def test_window_from_the_slowest_closed_loop_pole_and_dipoles():
    problem, design = qft.load(os.path.join(SPECS, "pitch_auto.yaml"))
    tv = time_validation(problem, design, points=300)
    C = design.realized_controller.rational()
    slow = min(abs(p.real) for i in range(problem.plant.n_plants)
               for p in closed_loop_poles(problem.plant.rational(i), C))
    F = design.prefilter.rational()
    slow = min(slow, min(abs(p.real) for p in np.roots(F.den)))
    assert tv.duration_s == pytest.approx(8 / slow, rel=1e-6)      # >> the 4 s of the TL/TU poles
    assert tv.duration_s > 100
    assert any(d.where == "prefilter" for d in tv.dipoles)
    assert tv.to_dict()["duration_s"] == tv.duration_s


def test_slow_dipoles_hand_case():
    d = slow_dipoles(np.array([-0.1 + 0j, -5.0]), np.array([-0.12 + 0j]), "prefilter", 1.0)
    assert len(d) == 1 and d[0].time_constant_s == pytest.approx(10.0)
    assert d[0].residue == pytest.approx(abs(1 - 0.1 / 0.12))
    assert slow_dipoles(np.array([-0.1]), np.array([-1.0]), "prefilter", 1.0) == []
