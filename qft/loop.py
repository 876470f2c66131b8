"""The design and the loop: what every consumer (checker, chart, shaping, export, flight) evaluates.

- :class:`Design`: a candidate controller, prefilter and realization, kept
  apart from the :class:`qft.spec.Problem` (plant set, frequencies, specs).
- :class:`Loop`: one closed-loop form of a design.  Every form answers the
  same questions: the controller's (effective) frequency response on any
  grid, the prefilter's, the open loop of every plant, closed-loop stability
  of every plant, the high-frequency gain.  :class:`ContinuousLoop` is the
  continuous form; the sampled-data and firmware-cascade forms live with the
  discretization in :mod:`qft.export` and subclass :class:`Loop`.

The Nichols chart and the checker take the same loop object, so the chart
draws exactly the loop that is judged (by default the *realized* loop: the
controller with its roll-off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ExpressionError, SpecError
from .expr import Expression
from .report import PlantStability, Stability, UnstablePlant

if TYPE_CHECKING:
    from .plant import Plant
    from .realize import Realization

__all__ = ["Design", "Loop", "ContinuousLoop", "PADE_ORDER", "continuous_stability", "high_frequency_gain"]

#: Order of the Pade approximant of a dead time where one is only a model for
#: a search (the automatic design's fast stability screen, the flight and
#: export state-space models): order 8 keeps the phase error below 1e-3 deg up
#: to omega tau = 6.  No verdict of the checker rests on it: stability with a
#: dead time is decided by the exact Nyquist count (qft.certify.nyquist).
PADE_ORDER = 8

#: A closed-loop pole counts as stable when its real part is below
#: -STABILITY_REL_TOL * max(1, |largest pole|): root-finding noise on a pole at
#: the origin is ~1e-12 relative.
STABILITY_REL_TOL = 1e-9


def high_frequency_gain(expr: Expression) -> tuple[float, int]:
    """``(lim s^r C(s), r)`` for ``s -> inf``, ``r`` the relative degree (den minus num degree)."""
    r = expr.rational()
    return float(r.num[0] / r.den[0]), int(r.relative_degree)


class _PlantSet:
    """The ``problem.plant`` view that :func:`qft.certify.nyquist.family_delay_stability` reads."""

    def __init__(self, plant: Plant):
        self.plant = plant


def continuous_stability(plant: Plant, controller: Expression) -> Stability:
    """Closed-loop stability of every plant with a continuous controller, decided exactly.

    - Rational loops: the roots of ``num(C P) + den(C P)`` (``np.roots``, which
      also give the largest pole real part), cross-checked by an exact
      Routh-Hurwitz count of the right-half-plane roots on the exact rational
      coefficients (:func:`qft.certify.nyquist.family_delay_stability`); where
      the two disagree the exact count decides and the method says so.
    - A dead time: the Nyquist criterion on the exact frequency response with
      a proven tail (:mod:`qft.certify.nyquist`); a Pade approximant never
      decides (it only seeds the root search for ``max_pole_real``).
    - Large rational families (from :data:`qft.routh.BATCH_STABILITY_MIN`
      plants, one degree, proper): the same two tests batched
      (:func:`qft.routh.family_stability`): companion eigenvalues for the roots,
      the exact count by the Routh array in rigorous interval arithmetic, and
      the exact rational count above for any plant the intervals leave open.
    """
    from .certify.nyquist import family_delay_stability
    from .routh import BATCH_STABILITY_MIN, family_stability

    C = controller.rational()
    if plant.n_plants >= BATCH_STABILITY_MIN:
        # one batch of one degree, no dead time, proper: the same verdicts and records, batched
        fast = family_stability(plant, C, STABILITY_REL_TOL)
        if fast is not None:
            return fast
    rationals = [plant.rational(i) for i in range(plant.n_plants)]
    improper = any((C * r).relative_degree < 0 for r in rationals)
    if C.delay > 0 or any(r.delay > 0 for r in rationals):
        if improper:
            # D(s) + N(s) e^{-s tau} with deg N > deg D is of advanced type: infinitely many roots with Re s > 0
            return Stability(False, False, tuple(UnstablePlant(plant.parameters_of(i), math.inf)
                                                 for i in range(plant.n_plants)), plant.n_plants, math.inf,
                             "an improper loop with a dead time (advanced type): unstable",
                             plants=tuple(PlantStability(plant.parameters_of(i), False, "advanced-type loop",
                                                         "improper with a dead time: infinitely many roots in "
                                                         "Re s > 0", math.inf) for i in range(plant.n_plants)))
        return family_delay_stability(_PlantSet(plant), C)
    unstable, nominal_stable, worst, pole_re = [], True, -math.inf, []
    unstable_idx: set[int] = set()
    for i, r in enumerate(rationals):
        L = C * r
        poles = np.roots(np.polyadd(L.num, L.den))
        re = float(poles.real.max()) if poles.size else -math.inf
        pole_re.append(re)
        worst = max(worst, re)
        tol = STABILITY_REL_TOL * max(1.0, float(np.abs(poles).max()) if poles.size else 1.0)
        if not re < -tol:
            unstable.append(UnstablePlant(plant.parameters_of(i), re))
            unstable_idx.add(i)
            if i == 0:
                nominal_stable = False
    method = "roots of num(CP) + den(CP), cross-checked by an exact Routh-Hurwitz count"
    if improper:
        # the exact count is written for proper loops; the closed-loop polynomial is still num + den
        records = tuple(PlantStability(plant.parameters_of(i), i not in unstable_idx, "closed-loop roots (np.roots)",
                                       "an improper loop: no exact cross-check", re)
                        for i, re in enumerate(pole_re))
        return Stability(not unstable, nominal_stable, tuple(unstable), plant.n_plants, worst,
                         "roots of num(CP) + den(CP) (an improper loop: no exact cross-check)", plants=records)
    exact = family_delay_stability(_PlantSet(plant), C)
    records = tuple(replace(rec, how=rec.how + ", roots cross-check",
                                        detail=f"{rec.detail}; rightmost root (np.roots) {re:.6g}",
                                        max_pole_real=re)
                    for rec, re in zip(exact.plants, pole_re))
    same = {tuple(sorted(u.parameters.items())) for u in unstable} == \
        {tuple(sorted(u.parameters.items())) for u in exact.unstable_plants}
    if not same:
        # the exact count decides; the float roots only estimate the pole real parts
        return Stability(exact.passed, exact.nominal_stable, exact.unstable_plants, plant.n_plants, worst,
                         method + " (the float roots disagreed: the exact count decides)", plants=records)
    return Stability(not unstable, nominal_stable, tuple(unstable), plant.n_plants, worst, method, plants=records)


class Loop:
    """One closed-loop form of a design (abstract).

    Subclasses define :meth:`controller_response`, :meth:`prefilter_response`
    and :meth:`stability`; ``kind`` names the form (``continuous``,
    ``sampled-data``, ``ardupilot cascade`` ...), ``description`` the
    controller as a report prints it.
    """

    kind: str = "loop"
    description: str = ""
    prefilter_text: str | None = None

    def controller_response(self, omega: np.ndarray) -> np.ndarray:
        """The controller's effective response at ``omega`` (rad/s), shape ``(n,)``.

        A sampled-data controller includes its zero-order hold, so that
        ``controller_response * P`` is the loop the plant sees.
        """
        raise NotImplementedError

    def prefilter_response(self, omega: np.ndarray) -> np.ndarray | None:
        """The prefilter's response at ``omega`` (rad/s), or None without a prefilter."""
        raise NotImplementedError

    @property
    def has_prefilter(self) -> bool:
        return self.prefilter_text is not None

    def open_loop(self, plant: Plant, omega: np.ndarray) -> np.ndarray:
        """``L = C P`` of every plant, ``(n_plants, n)``."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        return self.controller_response(omega)[None, :] * plant.freqresp(omega)

    def stability(self, plant: Plant) -> Stability:
        """Closed-loop stability of every plant of ``plant``."""
        raise NotImplementedError

    def hf_gain(self) -> tuple[float | None, int | None]:
        """``(lim s^r C(s), r)`` when the controller is a continuous rational function, else ``(None, None)``."""
        return None, None

    def prefilter_dc_gain(self) -> float | None:
        """``|F(0)|`` when finite, else None (also None without a prefilter)."""
        if not self.has_prefilter:
            return None
        f = self.prefilter_response(np.zeros(1))
        if f is None:
            return None
        with np.errstate(all="ignore"):
            v = complex(f[0])
        return float(v.real) if math.isfinite(v.real) and abs(v.imag) < 1e-12 else None


class ContinuousLoop(Loop):
    """The continuous loop of a controller expression (and an optional prefilter expression).

    Example
    -------
    >>> loop = ContinuousLoop(Expression.parse("2/s"))
    >>> abs(loop.controller_response(np.array([2.0]))[0])
    1.0
    """

    kind = "continuous"

    def __init__(self, controller: Expression, prefilter: Expression | None = None,
                 description: str | None = None):
        self.controller = controller
        self.prefilter = prefilter
        self.description = description if description is not None else str(controller)
        self.prefilter_text = None if prefilter is None else str(prefilter)

    def controller_response(self, omega: np.ndarray) -> np.ndarray:
        return np.asarray(self.controller.freqresp(np.asarray(omega, dtype=float)))

    def prefilter_response(self, omega: np.ndarray) -> np.ndarray | None:
        if self.prefilter is None:
            return None
        return np.asarray(self.prefilter.freqresp(np.asarray(omega, dtype=float)))

    def stability(self, plant: Plant) -> Stability:
        return continuous_stability(plant, self.controller)

    def hf_gain(self) -> tuple[float | None, int | None]:
        try:
            return high_frequency_gain(self.controller)
        except ExpressionError:
            return None, None

    def prefilter_dc_gain(self) -> float | None:
        if self.prefilter is None:
            return None
        try:
            r = self.prefilter.rational()
        except SpecError:
            return None
        if r.den[-1] == 0:
            return None
        return float(r.num[-1] / r.den[-1])


@dataclass(frozen=True)
class Design:
    """A candidate design: controller, prefilter and realization (roll-off).

    ``controller_structure`` / ``prefilter_structure`` hold element lists with
    free parameters (for :mod:`qft.shaping`); ``prefilter_synthesis`` the
    asked degrees of a prefilter to synthesize.  A design with free
    parameters has no loop until it is designed.
    """

    controller: Expression | None = None
    prefilter: Expression | None = None
    realization: Realization | None = None
    controller_structure: Any = None
    prefilter_structure: Any = None
    prefilter_synthesis: tuple[int, int] | None = None
    stack: Any = None          # a qft.stack.spec.StackSpec: the flight stack's cascade is the controller

    @property
    def realized_controller(self) -> Expression | None:
        """The controller with the realization roll-off (the one that is checked and exported)."""
        if self.controller is None or self.realization is None:
            return self.controller
        return self.realization.apply(self.controller)

    @property
    def has_rolloff(self) -> bool:
        return self.realization is not None and self.realization.rolloff != "none"

    def require_controller(self) -> Expression:
        """The (ideal) controller, or a :class:`SpecError` that says what is missing.

        A stack design (``stack``) has no controller expression: use :meth:`require_loop`.
        """
        if self.stack is not None:
            raise SpecError("controller: this design is a flight-stack cascade (stack:), not a controller "
                            "expression")
        if self.controller is None:
            if self.controller_structure is not None:
                raise SpecError("controller: the controller has free parameters or an auto gain: "
                                "run qft design --auto")
            raise SpecError("controller: no controller to check; give one in the spec or with --controller")
        return self.controller

    def require_loop(self) -> None:
        """A :class:`SpecError` unless the design has a loop to check (a controller, or a complete stack)."""
        if self.stack is not None:
            self.stack.loop()          # raises while gains are still 'auto'
            return
        self.require_controller()

    def loop(self) -> Loop:
        """The realized loop: the continuous loop (controller with roll-off, prefilter), or the stack's."""
        if self.stack is not None:
            return self.stack.loop()
        self.require_controller()
        realized = self.realized_controller
        assert realized is not None
        return ContinuousLoop(realized, self.prefilter)

    def ideal_loop(self) -> ContinuousLoop:
        """The continuous loop of the controller without its roll-off."""
        return ContinuousLoop(self.require_controller(), self.prefilter)

    def with_filters(self, controller: str | None = None, prefilter: str | None = None) -> Design:
        """This design with controller and/or prefilter replaced by expression text.

        Raises :class:`SpecError` naming ``--controller`` / ``--prefilter``.
        """
        problems, changes = [], {}
        for key, text in (("controller", controller), ("prefilter", prefilter)):
            if text is None:
                continue
            try:
                expr = Expression.parse(text, allowed_names=())
                expr.rational()
                changes[key] = expr
            except ExpressionError as exc:
                problems.append(f"--{key}: {exc}")
        if problems:
            raise SpecError(problems)
        if "controller" in changes:
            changes["controller_structure"] = None
        if "prefilter" in changes:
            changes["prefilter_structure"] = None
            changes["prefilter_synthesis"] = None
        return replace(self, **changes)
