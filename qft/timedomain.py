"""Time-domain validation: step responses of ``F T`` of every plant against the TL/TU steps.

Uses the realized continuous loop of a design (python-control), and the
plant-input disturbance step ``P/(1+L)`` of every plant.  QFT's frequency-
domain specs do not imply the time-domain envelope; this check says whether
the design also meets it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SpecError
from .loop import Design

__all__ = ["TimeValidation", "time_validation", "ENVELOPE_TOL"]

#: A response counts as inside the step envelope up to this distance (of the
#: step): the simulation's own rounding.
ENVELOPE_TOL = 1e-9


@dataclass(frozen=True)
class TimeValidation:
    """Step responses of the family against the TL/TU step envelope."""

    passed: bool
    worst_excursion: float
    at_time_s: float
    parameters: dict
    cases_outside: int
    n_plants: int
    disturbance_peak: float
    t: np.ndarray
    responses: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    disturbance: np.ndarray

    def to_dict(self) -> dict:
        """The JSON summary (no time series)."""
        return {"passed": self.passed, "worst_excursion": self.worst_excursion, "at_time_s": self.at_time_s,
                "parameters": dict(self.parameters), "cases_outside": self.cases_outside,
                "n_plants": self.n_plants, "disturbance_peak": self.disturbance_peak}

    def line(self) -> str:
        return (f"time domain: {'PASS' if self.passed else 'FAIL'}: worst excursion outside the TL/TU step "
                f"envelope {self.worst_excursion:.4g} at t = {self.at_time_s:.3g} s ({self.cases_outside} of "
                f"{self.n_plants} plants outside); disturbance step peak {self.disturbance_peak:.4g}")


def time_validation(problem, design: Design, duration_s: float | None = None, points: int = 2000) -> TimeValidation:
    """Step responses of ``F T`` for every plant against the steps of TL and TU.

    Parameters
    ----------
    problem : qft.spec.Problem
    design : qft.loop.Design
        Needs a controller and a prefilter; the realized controller is used.
    duration_s : float, optional
        Simulated time in s (default 8 time constants of the slowest TL/TU pole).
    points : int
        Time samples.

    Returns
    -------
    TimeValidation
    """
    import control

    tracking = [s for s in problem.specs if s.type == "tracking"]
    if not tracking:
        raise SpecError("specs: time-domain validation needs a tracking spec (TL, TU)")
    if design.controller is None or design.prefilter is None:
        raise SpecError("controller/prefilter: time-domain validation needs both")
    spec = tracking[0]

    def tf(expr):
        r = expr.rational()
        if r.delay:
            raise SpecError(f"{expr}: a dead time is not supported in the time-domain validation")
        return control.tf(r.num, r.den)

    tl, tu = tf(spec.lower), tf(spec.upper)
    if duration_s is None:
        poles = np.r_[tl.poles(), tu.poles()]
        slow = np.abs(poles.real[poles.real < 0]).min() if np.any(poles.real < 0) else 1.0
        duration_s = 8.0 / slow
    t = np.linspace(0.0, duration_s, points)
    C, F = tf(design.realized_controller), tf(design.prefilter)
    lo = control.step_response(tl, t).outputs
    up = control.step_response(tu, t).outputs
    ys, ds = [], []
    for i in range(problem.plant.n_plants):
        r = problem.plant.rational(i)
        if r.delay:
            raise SpecError("plant.expression: a dead time is not supported in the time-domain validation")
        P = control.tf(r.num, r.den)
        L = C * P
        ys.append(control.step_response(F * control.feedback(L, 1), t).outputs)
        ds.append(control.step_response(control.feedback(P, C), t).outputs)
    Y = np.array(ys)
    exc = np.maximum(Y - up, lo - Y)
    i, j = (int(x) for x in np.unravel_index(np.argmax(exc), exc.shape))
    worst = float(exc[i, j])
    D = np.array(ds)
    return TimeValidation(bool(worst <= ENVELOPE_TOL), worst, float(t[j]), problem.plant.parameters_of(int(i)),
                          int((exc.max(axis=1) > ENVELOPE_TOL).sum()), problem.plant.n_plants,
                          float(np.abs(D).max()), t, Y, lo, up, D)
