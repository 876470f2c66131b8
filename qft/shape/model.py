"""The interactive shaper's model: edits -> loop -> guidance, with undo/redo (no Bokeh here).

:class:`ShapeModel` holds the problem (plant set, design frequencies, specs;
bounds computed once), the current controller and prefilter as element lists
and the realization roll-off, and a history of states for undo/redo.  Every
edit returns a new frozen :class:`ShapeState` or raises
:class:`~qft.shape.elements.ShapeEditError` leaving the state unchanged.

:meth:`ShapeModel.view` evaluates a state into a :class:`LoopView`: the
nominal loop on a dense grid, for each design frequency the margin and the
*needed dB* (the signed change of ``|L0|`` reaching the nearest allowed
magnitude at the loop's own phase, 0 when allowed), the admissible gain band
of the current shape (gain factors meeting every design-frequency bound and
keeping every plant stable), the closed-loop stability of every plant and the
high-frequency gain.  The checks (:meth:`ShapeModel.dense_check`,
:meth:`ShapeModel.qft_check`, :meth:`ShapeModel.certify`) call the same
library functions as ``qft check``, and :meth:`ShapeModel.save` writes a spec
that ``qft check`` judges as the page does.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..bounds import compute_bounds, forbidden_at_own_phase, hull_vertices, union
from ..controller import Element
from ..errors import ExpressionError, QFTError, SpecError
from ..expr import Expression
from ..guidance import allowed_db, guidance_from_intervals, intersect_intervals, stabilizing_gains
from ..loop import ContinuousLoop, Design, Loop
from ..plant import Plant
from ..realize import ROLLOFFS, Realization
from .elements import (
    EXPRESSION,
    ShapeEditError,
    default_element,
    factor,
    fields,
    filter_text,
    parse_value,
    primary_frequency_field,
)

if TYPE_CHECKING:
    from ..bounds import Bounds
    from ..report import Report
    from ..spec import Problem

__all__ = ["ShapeState", "DesignRow", "LoopView", "ShapeModel", "margin_db", "max_pole_real", "step_response",
           "CONTROLLER", "PREFILTER"]

CONTROLLER, PREFILTER = "controller", "prefilter"
#: Longest undo history kept (states).
MAX_HISTORY = 500


def _db(x):
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(x)


def margin_db(l: float, lo: np.ndarray, hi: np.ndarray) -> float:
    """Signed distance (dB) of ``|L0| = l`` from the forbidden intervals ``(lo, hi)`` (ratios); inf if none.

    Positive outside every interval (the distance to the nearest edge), negative
    inside one (minus the distance to its nearer edge), as ``qft check`` reports.

    Example
    -------
    >>> round(margin_db(1.0, np.array([2.0]), np.array([4.0])), 2)
    6.02
    """
    from ..check import margin_at

    return margin_at(l, lo, hi)


def _char_polys(num: np.ndarray, den: np.ndarray,
                plants: list[tuple[np.ndarray, np.ndarray]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(D, N) = (den Dp, num Np)`` of every plant, padded to one length per plant (descending)."""
    out = []
    for Np, Dp in plants:
        D, N = np.convolve(den, Dp), np.convolve(num, Np)
        L = max(D.size, N.size)
        out.append((np.r_[np.zeros(L - D.size), D], np.r_[np.zeros(L - N.size), N]))
    return out


def max_pole_real(chars: list[tuple[np.ndarray, np.ndarray]], gains: np.ndarray) -> np.ndarray:
    """Largest real part of the roots of ``D + k N``, ``(n_gains, n_plants)``, batched by degree.

    A plant whose degree drops at some gain is evaluated by ``np.roots`` there.
    """
    gains = np.atleast_1d(np.asarray(gains, float))
    out = np.full((gains.size, len(chars)), -math.inf)
    groups: dict[int, list[int]] = {}
    for i, (D, _) in enumerate(chars):
        groups.setdefault(D.size, []).append(i)
    for size, idx in groups.items():
        D = np.array([chars[i][0] for i in idx])
        N = np.array([chars[i][1] for i in idx])
        polys = D[None, :, :] + gains[:, None, None] * N[None, :, :]          # (g, p, size)
        nz = np.abs(polys) > 0
        first = np.where(nz.any(axis=2), nz.argmax(axis=2), size - 1)
        for f in np.unique(first):
            sel = first == f
            sub = polys[sel][:, f:]
            deg = sub.shape[1] - 1
            if deg <= 0:
                continue
            mats = np.zeros((sub.shape[0], deg, deg))
            mats[:, 0, :] = -sub[:, 1:] / sub[:, :1]
            if deg > 1:
                mats[:, 1:, :-1] = np.eye(deg - 1)
            ev = np.linalg.eigvals(mats).real.max(axis=1)
            gi, pi = np.nonzero(sel)
            out[gi, np.asarray(idx)[pi]] = ev
    return out


def _jw_parts(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real and imaginary parts of ``p(j w)`` as polynomials in ``w`` (descending)."""
    unit = (1j) ** np.arange(p.size - 1, -1, -1)
    return p * unit.real, p * unit.imag


def fast_stabilizing_gains(num: np.ndarray, den: np.ndarray,
                           plants: list[tuple[np.ndarray, np.ndarray]]) -> list[tuple[float, float]]:
    """:func:`qft.guidance.stabilizing_gains` with every test gain of every plant in one batched eigenvalue call.

    The same method (crossing gains where ``Im(D(jw) conj N(jw)) = 0`` or the
    degree drops; one test inside each piece), vectorized so that an edit of
    the page stays within its latency target; the tests check it against
    :func:`qft.guidance.stabilizing_gains`.
    """
    chars = _char_polys(np.asarray(num, float), np.asarray(den, float), plants)
    cuts: list[float] = []
    for D, N in chars:
        if D[0] != 0 and N[0] != 0:
            cuts.append(-D[0] / N[0])
        dr, di = _jw_parts(D)
        nr, ni = _jw_parts(N)
        q: np.ndarray = np.trim_zeros(np.polysub(np.convolve(di, nr), np.convolve(dr, ni)), "f")
        ws = [0.0]
        if q.size > 1:
            ws += [float(r.real) for r in np.roots(q) if abs(r.imag) <= 1e-7 * max(1.0, abs(r)) and r.real > 0]
        for w in ws:
            nv = np.polyval(N, 1j * w)
            if abs(nv) > 0:
                k = complex(-np.polyval(D, 1j * w) / nv)
                if abs(k.imag) <= 1e-6 * max(1.0, abs(k)):
                    cuts.append(k.real)
    ks = np.unique(np.array([k for k in cuts if k > 0 and math.isfinite(k)]))
    edges = np.r_[0.0, ks, math.inf]
    tests = np.array([(1.0 if b == math.inf else b / 2) if a == 0 else (2 * a if b == math.inf else math.sqrt(a * b))
                      for a, b in zip(edges[:-1], edges[1:])])
    stable = np.asarray((max_pole_real(chars, tests) < -1e-9).all(axis=1), dtype=bool)
    ok = [bool(stable[i]) for i in range(stable.size)]
    out: list[tuple[float, float]] = []
    for good, a, b in zip(ok, edges[:-1], edges[1:]):
        if good:
            if out and out[-1][1] == a:
                out[-1] = (out[-1][0], float(b))
            else:
                out.append((float(a), float(b)))
    return out


def step_response(num: np.ndarray, den: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Unit-step response of a proper ``num/den`` at the times ``t_s`` (s), by partial fractions.

    ``y(t) = H(0) + sum_k R_k exp(p_k t) / p_k`` over the simple poles ``p_k``
    (``R_k = num(p_k) / den'(p_k)``); with a repeated pole, or a pole at the
    origin, scipy's state-space step is used instead.

    Example
    -------
    A first-order lag ``1/(s + 1)`` reaches ``1 - 1/e`` at t = 1 s:

    >>> round(float(step_response(np.array([1.0]), np.array([1.0, 1.0]), np.array([1.0]))[0]), 6)
    0.632121
    """
    num, den = np.trim_zeros(np.asarray(num, float), "f"), np.trim_zeros(np.asarray(den, float), "f")
    p = np.roots(den)
    scale = max(1.0, float(np.abs(p).max())) if p.size else 1.0
    gaps = np.abs(p[:, None] - p[None, :]) + np.eye(p.size) * scale if p.size else np.zeros((0, 0))
    if p.size and (np.abs(p).min() < 1e-9 * scale or gaps.min() < 1e-6 * scale):
        from scipy import signal

        return np.asarray(signal.step((num, den), T=t_s)[1])
    h0 = num[-1] / den[-1]
    R = np.polyval(num, p) / np.polyval(np.polyder(den), p)
    with np.errstate(over="ignore", invalid="ignore"):
        y = h0 + (np.exp(np.outer(t_s, p)) @ (R / p)).real
    return np.asarray(y, float)


class SessionPlant(Plant):
    """The plant set of one shaping session: each plant's rational form is derived once.

    The same plants (:class:`qft.plant.Plant`, same values); only
    :meth:`rational` remembers its results, since the plant set never changes
    while the page is open and the checker asks for every plant's rational
    form several times per check.
    """

    @classmethod
    def of(cls, plant: Plant) -> SessionPlant:
        return cls(plant.expression, plant.parameters, plant.values)

    def rational(self, index: int):
        cache = self.__dict__.get("_rationals")
        if cache is None:
            cache = {}
            object.__setattr__(self, "_rationals", cache)
        r = cache.get(index)
        if r is None:
            r = cache[index] = super().rational(index)
        return r


class _KnownStability(ContinuousLoop):
    """A continuous loop whose stability verdict (the checker's own, for this loop) is known already."""

    def __init__(self, loop: ContinuousLoop, stability: Any):
        super().__init__(loop.controller, loop.prefilter, loop.description)
        self._stability = stability

    def stability(self, plant: Plant):
        return self._stability


@dataclass(frozen=True)
class ShapeState:
    """One state of the page: controller and prefilter elements, the roll-off."""

    controller: tuple[Element, ...]
    prefilter: tuple[Element, ...] | None
    realization: Realization | None = None

    def elements(self, target: str) -> tuple[Element, ...]:
        if target == CONTROLLER:
            return self.controller
        if target == PREFILTER:
            return self.prefilter or ()
        raise ShapeEditError(f"unknown target {target!r}: controller or prefilter")

    def with_elements(self, target: str, elems: tuple[Element, ...]) -> ShapeState:
        if target == CONTROLLER:
            return replace(self, controller=tuple(elems))
        return replace(self, prefilter=tuple(elems))

    @property
    def controller_text(self) -> str:
        return filter_text(self.controller)

    @property
    def prefilter_text(self) -> str | None:
        return None if self.prefilter is None else filter_text(self.prefilter)

    def design(self) -> Design:
        """The state as a :class:`qft.loop.Design` (parsed exactly as the saved spec will be)."""
        c = Expression.parse(self.controller_text, allowed_names=())
        f = None if self.prefilter is None else Expression.parse(filter_text(self.prefilter), allowed_names=())
        return Design(c, f, self.realization)


@dataclass(frozen=True)
class DesignRow:
    """Guidance at one design frequency (dB and degrees are the chart's units)."""

    omega: float
    mag_db: float
    phase_deg: float
    margin_db: float
    needed_db: float | None    # qft.guidance.needed_db: 0 when allowed, None when nothing is allowed
    other_db: float | None     # the change the other way (qft.guidance.other_direction_db)
    spec_margins_db: dict
    allowed_db: tuple          # allowed |L0| intervals at the loop's phase, dB


@dataclass(frozen=True)
class LoopView:
    """Everything the page shows for one state (computed by :meth:`ShapeModel.view`)."""

    omega: np.ndarray          # dense grid, rad/s
    phase_deg: np.ndarray      # nominal loop phase on [-360, 0] (nan at wraps)
    mag_db: np.ndarray
    rows: tuple[DesignRow, ...]
    gain_band: tuple           # admissible gain factors (lo, hi) on the current controller
    gain_band_note: str | None
    stable: bool
    n_unstable: int
    n_plants: int
    max_pole_real: float
    hf_gain: float | None
    relative_degree: int | None
    controller_text: str
    realized_text: str
    unstable_plants: tuple = ()    # parameters of (up to 5 of) the unstable plants

    @property
    def design_frequencies_passed(self) -> bool:
        return all(r.margin_db >= -1e-6 for r in self.rows)


def _wrap_deg(phase_deg: np.ndarray) -> np.ndarray:
    """Phase in degrees onto [-360, 0) (as the bounds' phase grid)."""
    return -np.mod(-phase_deg, 360.0)


def _loop_curve(L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(phase_deg, mag_db)`` of a loop on [-360, 0], with nan inserted where the wrapped phase jumps."""
    wrapped = _wrap_deg(np.degrees(np.unwrap(np.angle(L))))
    mag = np.asarray(_db(np.abs(L)), float)
    jump = np.flatnonzero(np.abs(np.diff(wrapped)) > 180.0)
    if jump.size:
        wrapped = np.insert(wrapped, jump + 1, np.nan)
        mag = np.insert(mag, jump + 1, np.nan)
    return wrapped, mag


class ShapeModel:
    """State, history and evaluation of the interactive shaper (see the module docstring).

    Parameters
    ----------
    problem : qft.spec.Problem
    design : qft.loop.Design
        The spec's design: its controller (an expression or fixed elements;
        free elements start at the geometric middle of their ranges and an
        ``auto`` gain at 1) and prefilter.
    source : str, optional
        The spec file (for saving next to it).
    phase_step_deg : float
        Phase grid of the bounds drawn on the chart (degrees).
    dense_points : int
        Points of the dense grid the loop is drawn on.
    bounds : qft.bounds.Bounds, optional
        Bounds computed already (shared by the sessions of one server).

    Example
    -------
    >>> m = ShapeModel.from_spec("specs/pitch.yaml")         # doctest: +SKIP
    >>> m.scale_gain(10 ** (3 / 20)); m.view().rows[5].needed_db   # doctest: +SKIP
    """

    def __init__(self, problem: Problem, design: Design, source: str | None = None,
                 phase_step_deg: float = 1.0, dense_points: int = 500, bounds: Bounds | None = None):
        if not isinstance(problem.plant, SessionPlant):
            problem = replace(problem, plant=SessionPlant.of(problem.plant))
        self.problem = problem
        self.source = source
        self.base_design = design
        self.bounds: Bounds = bounds if bounds is not None else compute_bounds(problem, phase_step_deg=phase_step_deg)
        w = problem.frequencies
        self.omega_dense = np.union1d(np.geomspace(w.min() / 10, w.max() * 10, dense_points), w)
        self._P = problem.plant.freqresp(w)
        self._P0_dense = problem.plant.freqresp(self.omega_dense)[0]
        self._groups = []
        for spec in problem.specs:
            mask = spec.applies(w)
            idx = np.flatnonzero(mask)
            if idx.size == 0:
                continue
            P = self._P[:, idx]
            hulls = [hull_vertices(1.0 / (P[:, j] / P[0, j])) for j in range(idx.size)] \
                if spec.type == "tracking" else None
            self._groups.append((spec, idx, P, np.asarray(spec.limit(w[idx]), float), hulls))
        self._plant_rationals = [problem.plant.rational(i) for i in range(problem.plant.n_plants)]
        self._plant_polys = [(np.asarray(r.num, float), np.asarray(r.den, float), r.delay)
                             for r in self._plant_rationals]
        self._has_delay = any(d for _, _, d in self._plant_polys)
        self.history: list[ShapeState] = [self._initial_state(design)]
        self._coalesce: Any = None
        self._unstable: tuple = ()
        self._exact_stability: dict[ShapeState, Any] = {}
        self.position = 0
        self._views: dict[ShapeState, LoopView] = {}
        self._stab_cache: dict[tuple, list[tuple[float, float]]] = {}
        self._realized_cache: dict[ShapeState, Expression] = {}

    @classmethod
    def from_spec(cls, path: str | os.PathLike[str], **kw: Any) -> ShapeModel:
        """Load ``path`` (``qft.load``) and start from its design."""
        from ..spec import load

        problem, design = load(path)
        return cls(problem, design, source=str(path), **kw)

    # ---------------------------------------------------------------- state
    def _initial_state(self, design: Design) -> ShapeState:
        def elements_of(expr, structure):
            if structure is not None:
                if structure.is_fixed:
                    return tuple(structure.elements)
                mids = [math.sqrt(f.lo * f.hi) for _, _, f in structure.free]
                return tuple(structure.instantiate(mids, 1.0).elements)
            if expr is not None:
                return factor(expr)
            return None

        c = elements_of(design.controller, design.controller_structure)
        if c is None:
            c = (Element("gain", (1.0,)),)
        f = elements_of(design.prefilter, design.prefilter_structure)
        return ShapeState(tuple(c), None if f is None else tuple(f), design.realization)

    @property
    def state(self) -> ShapeState:
        return self.history[self.position]

    def _validate(self, st: ShapeState) -> None:
        """Refuse a state whose controller or prefilter is not a finite rational function at the design frequencies."""
        for target, text in ((CONTROLLER, st.controller_text), (PREFILTER, st.prefilter_text)):
            if text is None:
                continue
            try:
                expr = Expression.parse(text, allowed_names=())
                expr.rational()
            except ExpressionError as exc:
                raise ShapeEditError(f"{target}: {exc}") from None
            v = np.asarray(expr.freqresp(self.problem.frequencies))
            if not np.all(np.isfinite(v)) or np.any(v == 0):
                bad = self.problem.frequencies[~np.isfinite(v) | (v == 0)]
                raise ShapeEditError(f"{target}: infinite or zero at the design frequency omega = "
                                     f"{', '.join(f'{x:g}' for x in bad)} rad/s")

    def push(self, st: ShapeState, coalesce: Any = None) -> ShapeState:
        """Make ``st`` the current state (validated; the redo branch is dropped).

        Consecutive pushes with the same non-None ``coalesce`` key (the steps of
        one slider or drag gesture) replace each other: one undo step in all.
        """
        if st == self.state:
            return st
        self._validate(st)
        if coalesce is not None and coalesce == self._coalesce and self.position == len(self.history) - 1 \
                and self.position > 0:
            self.history[-1] = st
            return st
        self._coalesce = coalesce
        del self.history[self.position + 1:]
        self.history.append(st)
        if len(self.history) > MAX_HISTORY:
            del self.history[0]
        self.position = len(self.history) - 1
        return st

    def undo(self) -> bool:
        self._coalesce = None
        if self.position == 0:
            return False
        self.position -= 1
        return True

    def redo(self) -> bool:
        self._coalesce = None
        if self.position >= len(self.history) - 1:
            return False
        self.position += 1
        return True

    @property
    def can_undo(self) -> bool:
        return self.position > 0

    @property
    def can_redo(self) -> bool:
        return self.position < len(self.history) - 1

    # ---------------------------------------------------------------- edits
    def _elements(self, target: str) -> list[Element]:
        if target == PREFILTER and self.state.prefilter is None:
            return []
        return list(self.state.elements(target))

    def _index(self, elems: list[Element], index: int, target: str) -> None:
        if not 0 <= index < len(elems):
            raise ShapeEditError(f"{target}[{index}]: no such element ({len(elems)} elements)")

    def set_field(self, target: str, index: int, field: str | int, text: str | float,
                  gesture: bool = False) -> ShapeState:
        """Set one field of one element from typed text (whitelist parser) or a number.

        ``gesture``: a step of a slider (consecutive steps on one field are one undo step).
        """
        elems = self._elements(target)
        self._index(elems, index, target)
        e = elems[index]
        names = fields(e.kind)
        j = field if isinstance(field, int) else (names.index(field) if field in names else -1)
        if not 0 <= j < len(names):
            raise ShapeEditError(f"{target}[{index}].{e.kind}: no field {field!r}; fields: {', '.join(names)}")
        value = parse_value(e.kind, names[j], text)
        vals = list(e.values)
        vals[j] = value
        elems[index] = Element(e.kind, tuple(vals))
        return self.push(self.state.with_elements(target, tuple(elems)),
                         coalesce=("slide", target, index, j) if gesture else None)

    def add_element(self, target: str, kind: str, omega_rad_s: float | None = None) -> ShapeState:
        """Append a new element of ``kind`` (corner at ``omega_rad_s``, default the crossover region)."""
        if omega_rad_s is None:
            w = self.problem.frequencies
            omega_rad_s = float(np.sqrt(w.min() * w.max())) if w.size > 1 else float(w[0])
            omega_rad_s = self._crossover() or omega_rad_s
        elems = self._elements(target)
        new = default_element(kind, omega_rad_s)
        if new.kind == "gain" and any(e.kind == "gain" for e in elems):
            raise ShapeEditError(f"{target}: there is a gain element already: edit it")
        elems.append(new)
        if target == PREFILTER and self.state.prefilter is None:
            return self.push(replace(self.state, prefilter=tuple(elems)))
        return self.push(self.state.with_elements(target, tuple(elems)))

    def remove_element(self, target: str, index: int) -> ShapeState:
        elems = self._elements(target)
        self._index(elems, index, target)
        del elems[index]
        if target == CONTROLLER and not elems:
            raise ShapeEditError("controller: the last element cannot be removed (the loop would be open)")
        return self.push(self.state.with_elements(target, tuple(elems)))

    def set_expression(self, target: str, text: str) -> ShapeState:
        """Replace the whole controller or prefilter by a typed expression in ``s``, factored into elements."""
        if target == PREFILTER and not str(text).strip():
            return self.push(replace(self.state, prefilter=None))
        try:
            expr = Expression.parse(str(text), allowed_names=())
            expr.rational()
        except ExpressionError as exc:
            raise ShapeEditError(f"{target}: {exc}") from None
        return self.push(self.state.with_elements(target, factor(expr)))

    def scale_gain(self, factor_: float, target: str = CONTROLLER) -> ShapeState:
        """Multiply the gain element by ``factor_`` (adds a gain element when there is none)."""
        if not (math.isfinite(factor_) and factor_ > 0):
            raise ShapeEditError(f"gain factor must be a finite number > 0, got {factor_!r}")
        elems = self._elements(target)
        for i, e in enumerate(elems):
            if e.kind == "gain":
                elems[i] = Element("gain", (float(e.values[0]) * factor_,))
                break
        else:
            elems.insert(0, Element("gain", (float(factor_),)))
        return self.push(self.state.with_elements(target, tuple(elems)))

    def gain(self, target: str = CONTROLLER) -> float:
        for e in self.state.elements(target):
            if e.kind == "gain":
                return float(e.values[0])
        return 1.0

    def set_realization(self, rolloff: str, wf_rad_s: str | float | None = None) -> ShapeState:
        """Set the realization roll-off (``none`` removes it); ``wf_rad_s`` typed text or a number (rad/s)."""
        if rolloff not in ROLLOFFS:
            raise ShapeEditError(f"realization.rolloff: expected one of {', '.join(ROLLOFFS)}; got {rolloff!r}")
        if rolloff == "none":
            return self.push(replace(self.state, realization=None))
        if wf_rad_s is None or (isinstance(wf_rad_s, str) and not wf_rad_s.strip()):
            cur = self.state.realization
            wf_rad_s = cur.wf_rad_s if cur is not None and cur.wf_rad_s else 10 * float(self.problem.frequencies.max())
        wf = parse_value("real_pole", "w", wf_rad_s)
        return self.push(replace(self.state, realization=Realization(rolloff, float(wf))))

    def move_along_loop(self, target: str, index: int, phase_deg: float, mag_db: float) -> ShapeState:
        """A dragged marker: the element's corner frequency becomes the loop point nearest ``(phase_deg, mag_db)``.

        A gain element moves the whole loop vertically instead: its marker sits at
        :meth:`gain_anchor`, and the gain changes by the vertical drag in dB.
        """
        elems = self._elements(target)
        self._index(elems, index, target)
        e = elems[index]
        view = self.view()
        if e.kind == "gain":
            _, y0 = self.gain_anchor(view)
            return self.scale_gain(10 ** ((mag_db - y0) / 20), target)
        j = primary_frequency_field(e.kind)
        if j is None:
            raise ShapeEditError(f"{target}[{index}].{e.kind}: nothing to drag (type its values)")
        # nearest loop point on the chart, phase and magnitude scaled alike (30 deg ~ 10 dB)
        ph, mag = self._nominal_points(view)
        d = ((ph - phase_deg) / 3.0) ** 2 + (mag - mag_db) ** 2
        d = np.where(np.isfinite(d), d, np.inf)
        w = float(self.omega_dense[int(np.argmin(d))])
        old = float(e.values[j])
        vals = list(e.values)
        vals[j] = w
        if e.kind == "lead_lag":        # keep the zero/pole ratio: the element moves as a whole
            vals[1 - j] = float(e.values[1 - j]) * w / old
        return self.push(self.state.with_elements(target, tuple(elems[:index] + [Element(e.kind, tuple(vals))]
                                                                  + elems[index + 1:])))

    # ------------------------------------------------------------ evaluation
    def _nominal_points(self, view: LoopView) -> tuple[np.ndarray, np.ndarray]:
        """Loop phase (deg, wrapped, no nan inserts) and magnitude (dB) on :attr:`omega_dense`."""
        L = self._loop_dense(self.state)
        return _wrap_deg(np.degrees(np.angle(L))), np.asarray(_db(np.abs(L)), float)

    def _realized(self, st: ShapeState) -> Expression:
        hit = self._realized_cache.get(st)
        if hit is None:
            r = st.design().realized_controller
            assert r is not None
            if len(self._realized_cache) > 64:
                self._realized_cache.clear()
            hit = self._realized_cache[st] = r
        return hit

    def _loop_dense(self, st: ShapeState) -> np.ndarray:
        return np.asarray(self._realized(st).freqresp(self.omega_dense)) * self._P0_dense

    def _crossover(self) -> float | None:
        try:
            L = np.abs(self._loop_dense(self.state))
        except QFTError:
            return None
        k = np.flatnonzero((L[:-1] >= 1) & (L[1:] < 1))
        return float(self.omega_dense[k[-1]]) if k.size else None

    def element_anchor(self, view: LoopView, target: str, index: int) -> tuple[float, float] | None:
        """Where an element's marker sits on the chart: the loop at its corner frequency (deg, dB)."""
        e = self.state.elements(target)[index]
        if e.kind == "gain":
            return self.gain_anchor(view)
        j = primary_frequency_field(e.kind)
        if j is None or target != CONTROLLER:
            return None
        w = float(e.values[j])
        L = complex(self._realized(self.state).freqresp(w) * self.problem.plant.freqresp(w)[0, 0])
        if not (np.isfinite(L) and L != 0):
            return None
        return float(_wrap_deg(np.degrees(np.angle(L)))), float(_db(abs(L)))

    def gain_anchor(self, view: LoopView) -> tuple[float, float]:
        """The gain marker: the loop at the design frequency nearest to 0 dB (deg, dB)."""
        k = int(np.argmin([abs(r.mag_db) for r in view.rows]))
        return view.rows[k].phase_deg, view.rows[k].mag_db

    def view(self, st: ShapeState | None = None) -> LoopView:
        """Evaluate ``st`` (default the current state): loop, guidance, gain band, stability."""
        st = st or self.state
        hit = self._views.get(st)
        if hit is not None:
            return hit
        realized = self._realized(st)
        w = self.problem.frequencies
        C = np.asarray(realized.freqresp(w))
        L0 = C * self._P[0]
        mag, psi = np.abs(L0), np.angle(L0)
        # forbidden |L0| at the loop's own phase, each spec vectorized over its frequencies
        per_spec: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        flats: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for spec, idx, P, W, hulls in self._groups:
            f_seg, f_lo, f_hi = forbidden_at_own_phase(spec.type, P, P[0], W, psi[idx], hulls)
            flat = (idx[f_seg], f_lo, f_hi)
            flats.append(flat)
            per_spec[spec.label] = flat
        seg, lo, hi = union(*flats) if flats else (np.zeros(0, int), np.zeros(0), np.zeros(0))
        rows = []
        for j, omega in enumerate(w):
            m = seg == j
            lo_j, hi_j = lo[m], hi[m]
            spec_m = {}
            for label, (s2, l2, h2) in per_spec.items():
                mm = s2 == j
                if mm.any() or label in per_spec:
                    spec_m[label] = margin_db(mag[j], l2[mm], h2[mm]) if self._applies(label, j) else None
            g = guidance_from_intervals(float(_db(mag[j])), lo_j, hi_j)
            rows.append(DesignRow(float(omega), float(_db(mag[j])), float(_wrap_deg(np.degrees(psi[j]))),
                                  margin_db(mag[j], lo_j, hi_j), g.needed_db, g.other_db, spec_m, g.allowed_db))
        rat = realized.rational()
        band, note = self._gain_band(rat, mag, lo, hi, seg)
        stab = self._stability(rat)
        hf, rd = float(rat.num[0] / rat.den[0]), int(rat.relative_degree)
        ph, mg = _loop_curve(self._loop_dense(st))
        v = LoopView(self.omega_dense, ph, mg, tuple(rows), tuple(band), note, stab[0], stab[1],
                     self.problem.plant.n_plants, stab[2], hf, rd, st.controller_text, realized.text,
                     self._unstable if not stab[0] else ())
        if len(self._views) > 64:
            self._views.clear()
        self._views[st] = v
        return v

    def _applies(self, label: str, j: int) -> bool:
        spec = self.problem.spec(label)
        return bool(spec.applies(self.problem.frequencies)[j])

    def _gain_band(self, r, mag, lo, hi, seg) -> tuple[list[tuple[float, float]], str | None]:
        """Gain factors meeting every design-frequency bound and stabilizing every plant (:mod:`qft.guidance`).

        The design-frequency set is the complement of every forbidden interval
        divided by the loop's magnitude there (the bounds at the loop's own
        phase, as :func:`qft.guidance.design_frequency_gains` computes them).
        """
        mag_s = mag[seg]
        lo_k, hi_k = lo / mag_s, hi / mag_s
        pieces = [(10 ** (a / 20) if math.isfinite(a) else 0.0, 10 ** (b / 20) if math.isfinite(b) else math.inf)
                  for a, b in allowed_db(lo_k, hi_k)]
        pieces = [(a, b) for a, b in pieces if b > a]
        if self._has_delay or r.delay:
            return pieces, "a dead time in the loop: the band is not intersected with the stabilizing gains"
        band = intersect_intervals(pieces, self._stabilizing(r))
        note = None if band else ("no gain of this shape meets every design-frequency bound"
                                  if not pieces else "no gain of this shape both meets the bounds and "
                                                     "stabilizes every plant")
        return band, note

    def _stabilizing(self, r) -> list[tuple[float, float]]:
        """Stabilizing gain factors of the controller ``r``: those of its shape (cached) over its gain."""
        num, den = np.asarray(r.num, float), np.asarray(r.den, float)
        lead = num[np.flatnonzero(num)[0]]
        key = (tuple(num / lead), tuple(den))
        hit = self._stab_cache.get(key)
        if hit is None:
            hit = fast_stabilizing_gains(num / lead, den, [(n, d) for n, d, _ in self._plant_polys])
            if len(self._stab_cache) > 256:
                self._stab_cache.clear()
            self._stab_cache[key] = hit
        return [(a / lead, b / lead) for a, b in hit] if lead > 0 else \
            stabilizing_gains(self._plant_rationals, r)

    def _stability(self, r) -> tuple[bool, int, float]:
        """Closed-loop stability of every plant (float roots; ``qft check`` decides it exactly)."""
        if r.delay or self._has_delay:
            st = ContinuousLoop(self._realized(self.state)).stability(self.problem.plant)
            self._unstable = tuple(u.parameters for u in st.unstable_plants[:5])
            return st.passed, len(st.unstable_plants), float(st.max_pole_real)
        re = max_pole_real(_char_polys(np.asarray(r.num, float), np.asarray(r.den, float),
                                       [(n, d) for n, d, _ in self._plant_polys]), np.ones(1))[0]
        bad = ~(re < -1e-9)
        self._unstable = tuple(self.problem.plant.parameters_of(int(i)) for i in np.flatnonzero(bad)[:5])
        return not bad.any(), int(bad.sum()), float(re.max())

    # ---------------------------------------------------------------- checks
    def loop(self, st: ShapeState | None = None) -> Loop:
        return (st or self.state).design().loop()

    def exact_stability(self, st: ShapeState | None = None):
        """The checker's closed-loop stability of every plant for ``st`` (the exact count), kept per state.

        The page computes it while the user is idle, so that the dense check
        finds it ready; the result is the one the checker would compute.
        """
        st = st or self.state
        hit = self._exact_stability.get(st)
        if hit is None:
            hit = self.loop(st).stability(self.problem.plant)
            if len(self._exact_stability) > 32:
                self._exact_stability.clear()
            self._exact_stability[st] = hit
        return hit

    def dense_check(self, points: int = 1000) -> Report:
        """The dense-grid check (``qft check`` without the whole-axis certificate): fast, for the button.

        The same :func:`qft.check.check_design` on the same loop; its exact
        stability count comes from :meth:`exact_stability` (computed once per state).
        """
        from ..check import check_design

        loop = self.loop()
        assert isinstance(loop, ContinuousLoop)
        return check_design(self.problem, _KnownStability(loop, self.exact_stability()), points, whole_axis=False)

    def qft_check(self, points: int = 1000) -> Report:
        """Exactly what ``qft check`` computes for the current state (dense grid and whole-axis certificate)."""
        from ..check import check_problem

        return check_problem(self.problem, self.state.design(), points)[0]

    def certify(self, budget_s: float = 20.0):
        """``qft check --certify``: the box certificate of the current loop."""
        from ..certify.verdict import certify_design

        return certify_design(self.problem, self.loop(), budget_s)

    def synthesize_prefilter(self, num_degree: int = 2, den_degree: int = 3) -> ShapeState:
        """Replace the prefilter by the LP synthesis of :func:`qft.shaping.synthesize_prefilter`."""
        from ..shaping import synthesize_prefilter

        F, _ = synthesize_prefilter(self.problem, self._realized(self.state), num_degree, den_degree,
                                    extra_degrees=2)
        return self.push(replace(self.state, prefilter=factor(F)))

    def auto_structure(self, spread: float = 10.0) -> Design:
        """The current elements as a ``design --auto`` structure.

        The gain becomes ``auto``; every corner frequency ``v`` is free in ``[v/spread, v*spread]``.
        """
        from ..controller import Free, Structure

        st = self.state
        if any(e.kind == EXPRESSION for e in st.controller):
            raise ShapeEditError("auto: the controller holds an expression element; give it as elements first")
        elems = []
        has_gain = False
        for e in st.controller:
            if e.kind == "gain":
                elems.append(Element("gain", ("auto",)))
                has_gain = True
                continue
            vals = []
            for f, v in zip(fields(e.kind), e.values):
                if f in {"w", "wn", "zero", "pole"}:
                    vals.append(Free(max(float(v) / spread, 1e-6), min(float(v) * spread, 1e9)))
                else:
                    vals.append(v)
            elems.append(Element(e.kind, tuple(vals)))
        if not has_gain:
            elems.insert(0, Element("gain", ("auto",)))
        synth = (2, 3) if any(s.type == "tracking" for s in self.problem.specs) else None
        return Design(None, None, st.realization, Structure(tuple(elems)), None, synth)

    def load_design(self, design: Design) -> ShapeState:
        """Make a designed :class:`~qft.loop.Design` (the auto result) the current state."""
        assert design.controller is not None
        c = factor(design.controller)
        f = None if design.prefilter is None else factor(design.prefilter)
        return self.push(ShapeState(c, f, design.realization))

    # ------------------------------------------------------------------ save
    def spec_data(self) -> dict:
        """The spec mapping with the current controller, prefilter and realization."""
        st = self.state
        data = dict(self.problem.raw or {})

        def render(elems):
            if any(e.kind == EXPRESSION for e in elems):
                return filter_text(elems)
            return [e.to_yaml() for e in elems]

        data["controller"] = render(st.controller)
        if st.prefilter is None:
            data.pop("prefilter", None)
        else:
            data["prefilter"] = render(st.prefilter) if st.prefilter else "1"
        if st.realization is None:
            data.pop("realization", None)
        else:
            wf = st.realization.wf_rad_s
            data["realization"] = {"rolloff": st.realization.rolloff, "wf_rad_s": None if wf is None else float(wf)}
        return data

    def spec_text(self) -> str:
        import yaml

        name = os.path.basename(self.source) if self.source else "the spec"
        header = (f"# Shaped with `qft shape` from {name}: controller, prefilter and realization as on the page.\n")
        return header + yaml.safe_dump(self.spec_data(), sort_keys=False, width=100)

    def save_path(self, name: str | None, out: str | None = None) -> str:
        """Where ``save`` writes: ``out`` if given, else ``name`` (a plain ``.yaml`` file name) in the spec's folder."""
        if out is not None and not name:
            return out
        folder = os.path.dirname(os.path.abspath(self.source)) if self.source else os.getcwd()
        if not name:
            stem = os.path.splitext(os.path.basename(self.source or "spec.yaml"))[0]
            name = f"{stem}_shaped.yaml"
        name = str(name).strip()
        if (os.path.basename(name) != name or name in (".", "..") or name.startswith(".")
                or not name.endswith((".yaml", ".yml")) or any(not ch.isprintable() for ch in name)):
            raise ShapeEditError(f"save: give a plain file name ending in .yaml inside {folder} (no folders), "
                                 f"got {name[:80]!r}")
        return os.path.join(folder, name)

    def save(self, path: str) -> str:
        """Write the spec atomically to ``path``; validated by reading it back as ``qft check`` will."""
        from ..outdir import write_file_atomic
        from ..spec import parse
        from ..yamlsafe import load_yaml

        text = self.spec_text()
        try:
            parse(load_yaml(text, path), source=path, text=text)
        except SpecError as exc:          # pragma: no cover - the page only makes valid states
            raise ShapeEditError(f"save: the spec would not load: {exc}") from None
        write_file_atomic(path, text, option="save")
        return path
