"""Plant families from python-control objects: round trips against the expression path, the worst plant and
the 2-DOF controller as control objects."""

import os
import warnings

import numpy as np
import pytest
from conftest import GATE, SPECS

import qft
from qft.errors import SpecError
from qft.interop import loop_to_control, plant_to_control, problem_from_control
from qft.plant import Plant

control = pytest.importorskip("control")

PITCH = os.path.join(SPECS, "pitch.yaml")


def _pitch_tf(Iyy, km):
    """The pitch plant 1/(Iyy s^2 (km s + 1)) written independently of the spec's expression."""
    return control.tf([1.0], [Iyy * km, Iyy, 0.0, 0.0])


def _rel(a, b):
    return float(np.max(np.abs(a - b) / np.abs(b)))


def test_from_systems_gives_the_templates_of_the_expression_path():
    problem = qft.load_spec(PITCH)
    rows = [problem.plant.parameters_of(i) for i in range(problem.plant.n_plants)]
    fam = Plant.from_systems([_pitch_tf(r["Iyy"], r["km"]) for r in rows])
    mine = problem_from_control(problem, fam)
    a, b = qft.compute_templates(problem), qft.compute_templates(mine)
    assert _rel(b.values, a.values) <= 1e-12
    # StateSpace members (realized, then converted back): the same response to rounding of the realization
    ss = Plant.from_systems([control.ss(_pitch_tf(r["Iyy"], r["km"])) for r in rows[:5]])
    assert _rel(ss.freqresp(problem.frequencies), a.values[:5]) <= 1e-9


def test_from_callable_gives_the_grid_and_templates_of_the_expression_path():
    problem, design = qft.load(PITCH)
    fam = Plant.from_callable(_pitch_tf, problem.plant.parameters)
    assert np.array_equal(fam.values, problem.plant.values)
    mine = problem_from_control(problem, fam)
    assert _rel(qft.compute_templates(mine).values, qft.compute_templates(problem).values) <= 1e-12
    b0, b1 = qft.compute_bounds(problem), qft.compute_bounds(mine)
    np.testing.assert_allclose(b1.select("all", 0)[1], b0.select("all", 0)[1], rtol=1e-9)
    r0, r1 = qft.check_design(problem, design), qft.check_design(mine, design)
    assert r1.passed == r0.passed
    for s0, s1 in zip(r0.specs, r1.specs):
        assert s1.worst.margin_db == pytest.approx(s0.worst.margin_db, abs=1e-9)
        assert s1.worst.parameters == pytest.approx(s0.worst.parameters)
    assert r1.stability.passed == r0.stability.passed
    # the mapping form: the Cartesian grid of listed values, the nominal at each list's first value
    small = Plant.from_callable(_pitch_tf, {"Iyy": [12.3e-3, 10e-3], "km": [0.1, 0.08, 0.12]})
    assert small.n_plants == 6 and small.parameters_of(0) == {"Iyy": 12.3e-3, "km": 0.1}


def test_io_delay_matches_the_dead_time_expression():
    from qft.expr import Expression
    from qft.plant import Parameter

    expr = Plant.from_parameters(Expression.parse("k/(s + 1)*exp(-0.02*s)"), [Parameter("k", 1.0, 1.0, 2.0, 2)])
    fam = Plant.from_systems([control.tf([1.0], [1.0, 1.0]), control.tf([2.0], [1.0, 1.0])], io_delay=0.02)
    w = np.geomspace(0.1, 300, 7)
    assert _rel(fam.freqresp(w), expr.freqresp(w)) <= 1e-12
    assert fam.rational(1).delay == 0.02
    with pytest.raises(SpecError, match="io_delay"):
        Plant.from_systems([control.tf([1.0], [1.0, 1.0])], io_delay=[0.1, 0.2])


def test_bad_systems_are_refused():
    with pytest.raises(SpecError, match="continuous"):
        Plant.from_systems([control.tf([1.0], [1.0, 0.5], 0.01)])
    with pytest.raises(SpecError, match="SISO"):
        Plant.from_systems([control.ss(np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)))])
    with pytest.raises(SpecError, match="raised"):
        Plant.from_callable(lambda k: 1 / 0, {"k": [1.0]})


def test_the_worst_plant_comes_back_as_a_control_object():
    problem, design = qft.load(PITCH)
    rows = [problem.plant.parameters_of(i) for i in range(problem.plant.n_plants)]
    systems = [_pitch_tf(r["Iyy"], r["km"]) for r in rows]
    listed = problem_from_control(problem, Plant.from_systems(systems))
    worst = qft.check_design(listed, design).spec("stability").worst
    assert worst.member is not None and worst.member.startswith("system[")
    P = plant_to_control(listed.plant, worst)                   # by the report's worst point
    k = int(worst.member[len("system["):-1])
    w = np.geomspace(0.1, 100, 9)
    assert _rel(P(1j * w), systems[k](1j * w)) <= 1e-12
    # and from the expression path: the worst point's parameters
    worst0 = qft.check_design(problem, design).spec("stability").worst
    P0 = plant_to_control(problem.plant, worst0)
    assert _rel(P0(1j * w), _pitch_tf(worst0.parameters["Iyy"], worst0.parameters["km"])(1j * w)) <= 1e-12


def test_two_dof_state_space_from_r_and_y_to_u():
    _, design = qft.load(GATE)
    K = loop_to_control(design, "two_dof")
    assert isinstance(K, control.StateSpace) and (K.ninputs, K.noutputs) == (2, 1)
    w = np.geomspace(0.1, 500, 11)
    C = design.realized_controller.freqresp(w)
    F = design.prefilter.freqresp(w)
    H = np.array([K(1j * x) for x in w])[:, 0, :]              # (n, 2): from r and from y
    assert _rel(H[:, 0], C * F) <= 1e-8 and _rel(H[:, 1], -C) <= 1e-8
    # one realization of C shared by both inputs: the prefilter's states plus the controller's
    nC = control.ss(loop_to_control(design, "realized")).A.shape[0]
    nF = control.ss(loop_to_control(design, "prefilter")).A.shape[0]
    assert K.A.shape[0] == nC + nF


def test_two_dof_with_a_dead_time_needs_an_explicit_pade_order():
    _, design = qft.load(GATE)
    delayed = design.with_filters(controller=f"({design.realized_controller})*exp(-0.002*s)")
    with pytest.raises(SpecError, match="pade_order"):
        loop_to_control(delayed, "two_dof")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        K = loop_to_control(delayed, "two_dof", pade_order=4)
    assert any("Pade" in str(c.message) for c in caught)
    w = 10.0
    want = complex(delayed.realized_controller.freqresp(np.array([w]))[0])
    assert abs(complex(K(1j * w)[0, 1]) + want) / abs(want) < 1e-6      # Pade(4) at w tau = 0.02


def test_listed_plants_with_a_dead_time_are_never_certified_through_the_grid_expression():
    """The band branch and bound evaluates a grid's expression; a listed family has only its members."""
    problem, design = qft.load(PITCH)
    rows = [problem.plant.parameters_of(i) for i in (0, 5, 30)]
    fam = Plant.from_systems([_pitch_tf(r["Iyy"], r["km"]) for r in rows], io_delay=0.002)
    report = qft.check_design(problem_from_control(problem, fam), design, points=300)
    track = report.spec("tracking").whole_axis
    assert not track.certified and "listed plants" in track.method
    assert report.evidence.whole_axis is False
