"""python-control objects in and out: controllers, prefilters, plants and loops as ``control`` systems.

- :func:`expression_of`: a ``control.TransferFunction`` (continuous, SISO) as a
  :class:`qft.expr.Expression` (its coefficients written with 17 significant
  digits: the round trip is exact in float64), so a controller or prefilter
  held as a python-control object enters a :class:`qft.loop.Design`
  (:func:`design_from_control`);
- :func:`to_control`: an expression (a controller, prefilter, plant member)
  as a ``control.TransferFunction``; a dead time only through an explicit
  Pade order (``pade_order``), with a :class:`UserWarning`;
- :func:`loop_to_control`: a design's loop: the realized (or ideal)
  controller, the prefilter, the discrete controller at a rate (python-control
  ``sample_system``), or the 2-DOF controller as a 2-input ``StateSpace`` from
  ``(r, y)`` to ``u`` (``u = C (F r - y)``);
- :func:`plant_to_control`: one plant of the set (e.g. a report's worst plant:
  its :class:`~qft.report.WorstPoint`, its parameters, its row or a member's
  label); a measured member (FRD) comes back as a
  ``control.FrequencyResponseData`` on its measured frequencies;
- plant families *from* python-control objects: :meth:`qft.plant.Plant.from_systems`
  (a list of systems, ``FrequencyResponseData`` among them) and
  :meth:`qft.plant.Plant.from_callable` (a callable over a parameter grid),
  and :func:`problem_from_control` to put such a family into a problem.

python-control is imported here only (not on ``import qft``).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import SpecError
from .expr import Expression

if TYPE_CHECKING:
    from .loop import Design
    from .plant import Plant

__all__ = ["expression_of", "to_control", "design_from_control", "loop_to_control", "plant_to_control",
           "problem_from_control"]


def _poly_text(c: np.ndarray) -> str:
    c = np.trim_zeros(np.asarray(c, dtype=float), "f")
    if c.size == 0:
        return "0"
    n = c.size - 1
    terms = []
    for k, a in enumerate(c):
        p = n - k
        if a == 0:
            continue
        coef = f"{a:.17g}"
        terms.append(coef if p == 0 else f"{coef}*s" if p == 1 else f"{coef}*s^{p}")
    return " + ".join(terms).replace("+ -", "- ") or "0"


def expression_of(sys: Any, name: str = "controller") -> Expression:
    """A continuous SISO ``control.TransferFunction`` (or ``StateSpace``) as an :class:`Expression`.

    Example
    -------
    >>> import control
    >>> e = expression_of(control.tf([2.0, 1.0], [1.0, 0.0]))
    >>> str(e), complex(e.freqresp(1.0)) == complex(control.tf([2.0, 1.0], [1.0, 0.0])(1j))
    ('(2*s + 1)/(1*s)', True)
    """
    import control

    if isinstance(sys, control.StateSpace):
        sys = control.ss2tf(sys)
    if not isinstance(sys, control.TransferFunction):
        raise SpecError(f"{name}: expected a python-control TransferFunction or StateSpace, got "
                        f"{type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise SpecError(f"{name}: expected a SISO system, got {sys.noutputs} x {sys.ninputs}")
    if sys.dt not in (0, None):
        raise SpecError(f"{name}: expected a continuous system (dt = 0), got dt = {sys.dt}")
    num, den = np.asarray(sys.num[0][0], float), np.asarray(sys.den[0][0], float)
    if not np.all(np.isfinite(num)) or not np.all(np.isfinite(den)) or not np.any(den):
        raise SpecError(f"{name}: coefficients must be finite with a non-zero denominator")
    return Expression.parse(f"({_poly_text(num)})/({_poly_text(den)})", allowed_names=())


def design_from_control(controller: Any = None, prefilter: Any = None, design: Design | None = None) -> Design:
    """A :class:`qft.loop.Design` whose controller and/or prefilter are python-control systems."""
    from dataclasses import replace

    from .loop import Design

    base = design if design is not None else Design()
    changes: dict = {}
    if controller is not None:
        changes.update(controller=expression_of(controller, "controller"), controller_structure=None)
    if prefilter is not None:
        changes.update(prefilter=expression_of(prefilter, "prefilter"), prefilter_structure=None,
                       prefilter_synthesis=None)
    return replace(base, **changes)


def to_control(expr: Expression, pade_order: int | None = None):
    """An expression as a ``control.TransferFunction``; a dead time needs ``pade_order`` (and warns)."""
    import control

    r = expr.rational()
    sys = control.tf(r.num, r.den)
    if r.delay:
        if pade_order is None:
            raise SpecError(f"{expr}: a dead time of {r.delay:g} s has no rational form: give pade_order")
        warnings.warn(f"dead time {r.delay:g} s replaced by a Pade approximant of order {pade_order}",
                      UserWarning, stacklevel=2)
        pn, pd = control.pade(r.delay, pade_order)
        sys = sys * control.tf(pn, pd)
    return sys


def loop_to_control(design: Design, form: str = "realized", fs_hz: float | None = None, method: str = "tustin",
                    pade_order: int | None = None):
    """The design's controller as a python-control system.

    ``form``: ``realized`` (with the roll-off), ``ideal``, ``prefilter``,
    ``discrete`` (the realized controller at ``fs_hz``), or ``two_dof``: a
    ``StateSpace`` with inputs ``(r, y)`` and output ``u = C (F r - y)``.
    """
    import control

    if design.stack is not None:
        raise SpecError("a stack design has no controller transfer function (its loop is the firmware's)")
    if form == "prefilter":
        if design.prefilter is None:
            raise SpecError("prefilter: the design has none")
        return to_control(design.prefilter, pade_order)
    ctrl = design.require_controller() if form == "ideal" else design.realized_controller
    if ctrl is None:
        design.require_controller()
    assert ctrl is not None
    C = to_control(ctrl, pade_order)
    if form in ("realized", "ideal"):
        return C
    if form == "discrete":
        if fs_hz is None or not fs_hz > 0:
            raise SpecError("fs_hz: give the loop rate (Hz) of the discrete controller")
        return control.sample_system(C, 1.0 / fs_hz, method)
    if form == "two_dof":
        F = to_control(design.prefilter, pade_order) if design.prefilter is not None else control.tf([1.0], [1.0])
        # u = C (F r - y): the prefilter's states, then the controller's, driven by the error e = F r - y
        # (one realization of C shared by both inputs: n_F + n_C states, what a processor runs)
        f, c = control.ss(F), control.ss(C)
        nf, nc = f.A.shape[0], c.A.shape[0]
        A = np.block([[f.A, np.zeros((nf, nc))], [c.B @ f.C, c.A]])
        B = np.block([[f.B, np.zeros((nf, 1))], [c.B @ f.D, -c.B]])
        Cm = np.hstack([c.D @ f.C, c.C])
        D = np.hstack([c.D @ f.D, -c.D])
        return control.ss(A, B, Cm, D)
    raise SpecError(f"form: expected realized, ideal, prefilter, discrete or two_dof, got {form!r}")


def plant_to_control(plant: Plant, parameters: Any = 0, pade_order: int | None = None):
    """One plant of the set as a python-control object.

    Parameters
    ----------
    plant : qft.plant.Plant
        The family.
    parameters : int, dict, str or qft.report.WorstPoint
        The plant: its row, its parameter values (a plant off the grid is
        built from the expression), a member's label (``system[2]``, an FRD
        file name), or a report's worst point (``report.spec(...).worst``).
    pade_order : int, optional
        A dead time goes out only through a Pade approximant of this order (with a warning).

    Returns
    -------
    control.TransferFunction or control.FrequencyResponseData
        A model member as a transfer function; a measured member as its
        measured response (on its measured frequencies, nothing more).
    """
    from .report import WorstPoint

    if isinstance(parameters, WorstPoint):
        parameters = parameters.member if parameters.member is not None else parameters.parameters
    if isinstance(parameters, str):
        hits = [i for i in range(plant.n_plants) if (m := plant.member_of(i)) is not None and m.label == parameters]
        if not hits:
            raise SpecError(f"plant: no member labelled {parameters!r}")
        i = hits[0]
    elif isinstance(parameters, (int, np.integer)):
        i = int(parameters)
        if not 0 <= i < plant.n_plants:
            raise SpecError(f"plant: row {i} is not in 0 .. {plant.n_plants - 1}")
    else:
        names = plant.names
        if not names and plant.n_plants > 1:
            raise SpecError("plant: the family has no parameters: name the member by its row or label")
        row = np.array([float(parameters[n]) for n in names])
        hits_a = np.flatnonzero(np.all(np.isclose(plant.values, row[None, :], rtol=1e-12, atol=0), axis=1))
        if hits_a.size == 0:
            if plant.n_grid == 0:
                raise SpecError(f"plant: no member has the parameters {dict(parameters)}")
            from .plant import Plant as PlantSet

            one = PlantSet(plant.expression, plant.parameters, row[None, :])
            return to_control(_expression_at(one, 0), pade_order)
        i = int(hits_a[0])
    m = plant.member_of(i)
    if m is not None and m.data is not None:
        import control

        return control.FrequencyResponseData(m.data.values(), np.asarray(m.data.omega))
    return to_control(_expression_at(plant, i), pade_order)


def problem_from_control(problem, plant: Plant):
    """``problem`` with its plant family replaced by ``plant`` (e.g. :meth:`qft.plant.Plant.from_systems`).

    The design frequencies are checked against the family as a spec's would
    be (finite, non-zero responses; measured bands covering them).
    """
    from dataclasses import replace

    from .plant import Plant as PlantSet

    if not isinstance(plant, PlantSet):
        raise SpecError(f"plant: expected a qft.plant.Plant, got {type(plant).__name__}")
    from .spec import _check_plant, _Collector

    col = _Collector()
    _check_plant(plant, list(problem.frequencies), col)
    if col.problems:
        raise SpecError(col.problems)
    return replace(problem, plant=plant)


def _expression_at(plant, i: int) -> Expression:
    """Plant ``i``'s rational form (with its dead time) as a parameter-free expression."""
    r = plant.rational(i)
    text = f"({_poly_text(r.num)})/({_poly_text(r.den)})"
    if r.delay:
        text += f"*exp(-{r.delay:.17g}*s)"
    return Expression.parse(text, allowed_names=())
