"""python-control interop (qft.interop): round trips against the expression path."""

from __future__ import annotations

import os

import control
import numpy as np
import pytest
from conftest import SPECS

import qft
from qft.check import check_design
from qft.errors import SpecError
from qft.interop import design_from_control, expression_of, loop_to_control, plant_to_control, to_control

W = np.geomspace(0.01, 1000, 60)


def test_controller_round_trip_is_exact_and_checks_the_same():
    problem, design = qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    C = loop_to_control(design, "ideal")
    np.testing.assert_allclose(C(1j * W), design.controller.freqresp(W), rtol=1e-12)
    back = design_from_control(controller=C, prefilter=loop_to_control(design, "prefilter"), design=design)
    np.testing.assert_allclose(back.controller.freqresp(W), design.controller.freqresp(W), rtol=1e-12)
    a, b = check_design(problem, design.loop(), 300), check_design(problem, back.loop(), 300)
    assert a.passed == b.passed and [s.worst.margin_db for s in a.specs] == pytest.approx(
        [s.worst.margin_db for s in b.specs], abs=1e-9)


def test_realized_discrete_and_two_dof_forms():
    problem, design = qft.load(os.path.join(SPECS, "pitch_handshaped.yaml"))
    R = loop_to_control(design, "realized")
    np.testing.assert_allclose(R(1j * W), design.realized_controller.freqresp(W), rtol=1e-10)
    D = loop_to_control(design, "discrete", fs_hz=400.0)
    from qft.export.discretize import discretize

    d = discretize(design.realized_controller, 400.0, "tustin")
    w = W[W < 1000]
    np.testing.assert_allclose(D(np.exp(1j * w / 400.0)), d.freqresp(w), rtol=1e-8)
    two = loop_to_control(design, "two_dof")
    assert two.ninputs == 2 and two.noutputs == 1
    H = np.array([two(1j * x)[0] for x in W[:10]])          # (1 x 2) per frequency
    CF = design.realized_controller.freqresp(W[:10]) * design.prefilter.freqresp(W[:10])
    np.testing.assert_allclose(H[:, 0], CF, rtol=1e-8)
    np.testing.assert_allclose(H[:, 1], -design.realized_controller.freqresp(W[:10]), rtol=1e-8)


def test_worst_plant_as_a_control_object():
    problem, design = qft.load(os.path.join(SPECS, "pitch.yaml"))
    rep = check_design(problem, design.loop(), 300)
    worst = rep.spec("stability").worst
    P = plant_to_control(problem.plant, worst.parameters)
    Iyy, km = worst.parameters["Iyy"], worst.parameters["km"]
    s = 1j * W
    np.testing.assert_allclose(P(s), 1 / (Iyy * s ** 2 * (km * s + 1)), rtol=1e-12)
    # and its closed loop with the controller has the checker's worst |T| at the worst frequency
    C = loop_to_control(design, "realized")
    T = control.feedback(C * P, 1)
    assert abs(T(1j * worst.omega)) == pytest.approx(worst.value, rel=1e-9)


def test_dead_time_needs_an_explicit_pade_order_and_warns():
    e = qft.Expression.parse("exp(-0.01*s)/(s + 1)")
    with pytest.raises(SpecError, match="pade_order"):
        to_control(e)
    with pytest.warns(UserWarning, match="Pade"):
        sys = to_control(e, pade_order=6)
    assert abs(sys(1j * 1.0) - e.freqresp(1.0)) < 1e-9


def test_bad_control_objects_are_refused():
    with pytest.raises(SpecError, match="continuous"):
        expression_of(control.tf([1.0], [1.0, 0.5], 0.01))
    with pytest.raises(SpecError, match="TransferFunction"):
        expression_of("1/s")
