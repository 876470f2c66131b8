"""Certify a design over the continuous parameter box, not only its grid.

The checker (:mod:`qft.check`) judges the plants of the parameter *grid*; a
controller that notches a flexible mode exactly at the grid's mode
frequencies passes there while plants between grid points violate the spec.
:func:`certify_box` decides a weight spec ``|quantity| <= W`` for **every**
plant of the box ``[lo_1, hi_1] x ... x [lo_n, hi_n]`` (the parameters'
ranges) and every frequency of a span, by branch and bound over
(parameter box x frequency interval):

- each region gets a rigorous upper bound of ``|quantity| / |W|`` from disc
  enclosures (:mod:`qft.certify.interval`, outward rounded).  The quantity is
  written as ``|A| / |Z|`` with a single sum ``Z`` whose terms are enclosed
  without division where possible: ``|T| = 1/|1 + 1/L|``, ``|S| = 1/|1 + L|``,
  ``|P S| = 1/|1/P + C|``, ``|C S| = 1/|1/C + P|`` (``1/P`` and ``1/C`` by
  pushing the reciprocal down the expression tree), so the bound is
  ``|A|max / (|W|min |Z|min)``;
- a region whose bound is ``<= 1`` is proved; otherwise its centre is
  evaluated in floating point, and a centre that violates the spec (beyond
  :data:`qft.check.EQUALITY_TOL_DB`) is a counterexample, checked again by
  direct evaluation (``Expression.evaluate``) before it is reported;
- an unresolved region is split in two along the dimension (a parameter, or
  ``w`` at its geometric midpoint) whose two halves have the smallest worst
  bound (every dimension is tried, in one vectorized evaluation); the
  regions with the largest bounds are processed first.

Frequency span: the checker's dense span by default (a decade beyond the
design frequencies; a spec restricted to some design frequencies, and
tracking, over the band of its frequencies).  For a spec over all
frequencies the ends are *closed* by a tail argument when it holds: on
``[Omega, inf)`` and ``(0, omega0]`` every magnitude is bounded by a power law
``lo w^q <= |G(j w)| <= hi w^q`` over the whole box (from interval
coefficients of numerator and denominator, :func:`qft.certify.interval.power_law`),
which bounds ``|W| |Z|`` from below by ``c1 w^e1 - c2 w^e2``, monotone on the
tail; the span is widened a decade at a time (up to 6) until both tails
hold, and ``whole_axis`` says whether they did.

:func:`certify_box_stability` proves closed-loop stability of every plant of
the box by the zero-exclusion principle (see its docstring).

What is rigorous: the enclosures (disc arithmetic with outward rounding),
the tails, the zero-exclusion argument, so ``proved`` is a proof (up to bugs)
over the stated span.  What is heuristic: where the counterexample search
looks (region centres and the grid) and the order and split choices, so an
``inconclusive`` verdict says nothing either way beyond its two numbers: the
margin proved over the whole span (a lower bound) and the worst margin found
(an upper bound of the true worst margin).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..check import EQUALITY_TOL_DB, closed_loop_values, dense_grid
from ..loop import continuous_stability
from ..plant import Plant
from ..report import json_clean
from ..spectypes import TRACKING
from .corridor import CorridorBound
from .interval import (
    Disc,
    PowerLaw,
    UnsupportedExpressionError,
    enclose,
    power_law,
    rational_enclosure,
)

__all__ = ["Counterexample", "SpecVerdict", "BoxVerdict", "GridBandVerdict", "certify_box", "certify_box_stability",
           "certify_grid_band", "STATUSES"]

STATUSES = ("proved", "refuted", "inconclusive")
#: a point violates the spec when value/limit exceeds this (the checker's equality tolerance)
_VIOLATION_RATIO = 10.0 ** (EQUALITY_TOL_DB / 20.0)
_TAIL_DECADES = 6
_INITIAL_W_INTERVALS = 64
_BATCH_REGIONS = 256


def _db(x: float) -> float:
    if x <= 0:
        return -math.inf
    return 20.0 * math.log10(x) if math.isfinite(x) else math.inf


@dataclass(frozen=True)
class Counterexample:
    """A plant of the box (and a frequency) that violates a spec, re-checked by direct evaluation.

    ``value`` and ``limit`` are the closed-loop quantity and its limit (plain
    ratios) at ``omega`` (rad/s); for a stability counterexample ``omega`` is
    None, ``value`` the largest closed-loop pole real part (1/s) and ``limit`` 0.
    """

    parameters: dict
    omega: float | None
    value: float
    limit: float
    quantity: str

    @property
    def violation_db(self) -> float:
        if self.omega is None:
            return math.inf
        return _db(self.value / self.limit)

    def to_dict(self) -> dict:
        return json_clean({"parameters": dict(self.parameters), "omega": self.omega, "value": self.value,
                           "limit": self.limit, "quantity": self.quantity, "violation_db": self.violation_db})


@dataclass(frozen=True)
class SpecVerdict:
    """The verdict on one spec over the box.

    Attributes
    ----------
    status : str
        ``proved``, ``refuted`` or ``inconclusive`` (time budget spent, or an
        expression the enclosures do not cover).
    proven_margin_db : float
        A margin (dB) proved for every region still open: the spec holds with
        at least this margin everywhere not yet proved (``-inf``: no bound;
        ``inf`` when proved, then every region met the spec).
    worst_margin_db : float
        The smallest margin (dB) found at a point (negative when refuted).
    omega_span : tuple of float
        The frequency span of the branch and bound (rad/s).
    whole_axis : bool
        Both tails beyond the span were closed: the verdict covers every
        frequency in ``(0, inf)``.
    """

    label: str
    type: str
    status: str
    counterexample: Counterexample | None
    proven_margin_db: float
    worst_margin_db: float
    omega_span: tuple[float, float]
    whole_axis: bool
    boxes_explored: int
    elapsed_s: float
    method: str

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["counterexample"] = None if self.counterexample is None else self.counterexample.to_dict()
        return json_clean(d)


@dataclass(frozen=True)
class BoxVerdict:
    """The verdict of :func:`certify_box` / :func:`certify_box_stability`: one :class:`SpecVerdict` per spec.

    ``status`` is ``refuted`` when any spec is refuted, ``proved`` when every
    spec is, else ``inconclusive``.
    """

    status: str
    specs: tuple[SpecVerdict, ...]
    boxes_explored: int
    elapsed_s: float
    method: str
    notes: tuple[str, ...] = field(default=())

    @property
    def counterexample(self) -> Counterexample | None:
        """The first refuted spec's counterexample (None when nothing is refuted)."""
        for s in self.specs:
            if s.counterexample is not None:
                return s.counterexample
        return None

    def spec(self, label: str) -> SpecVerdict:
        for s in self.specs:
            if s.label == label:
                return s
        raise KeyError(label)

    def to_dict(self) -> dict:
        return json_clean({"status": self.status, "specs": [s.to_dict() for s in self.specs],
                           "boxes_explored": self.boxes_explored, "elapsed_s": self.elapsed_s,
                           "method": self.method, "notes": list(self.notes)})


def _overall(statuses) -> str:
    statuses = list(statuses)
    if "refuted" in statuses:
        return "refuted"
    if statuses and all(s == "proved" for s in statuses):
        return "proved"
    return "inconclusive"


# --- the closed-loop quantities -------------------------------------------------------
_ONE = PowerLaw(0, 1.0, 1.0)


class _Model:
    """One spec as ``|A| / |Z|`` against its limit: region bounds, point values and tails."""

    def __init__(self, problem, loop, spec):
        self.plant = problem.plant
        self.names = self.plant.names
        self.P = self.plant.expression
        self.C = loop.controller
        self.F = getattr(loop, "prefilter", None)
        self.spec = spec
        self.type = spec.type
        self.quantity = {"stability": "|L/(1+L)|", "output_disturbance": "|1/(1+L)|",
                         "input_disturbance": "|P/(1+L)|", "control_effort": "|C/(1+L)|",
                         TRACKING: "TL <= |F L/(1+L)| <= TU"}[spec.type]

    def _z(self, env, senv):
        t = self.type
        if t in ("stability", TRACKING):
            return 1.0 + enclose(self.C, None, None, invert=True, env=senv) * enclose(self.P, None, None, True, env)
        if t == "output_disturbance":
            return 1.0 + enclose(self.C, None, None, env=senv) * enclose(self.P, None, None, env=env)
        if t == "input_disturbance":
            return enclose(self.P, None, None, True, env) + enclose(self.C, None, None, env=senv)
        return enclose(self.C, None, None, True, senv) + enclose(self.P, None, None, env=env)

    def upper_ratio(self, plo, phi, wlo, whi):
        """Rigorous upper bounds of ``value / limit`` over regions (arrays ``(N, n)``, ``(N,)``)."""
        env = {n: Disc.real_interval(plo[:, i], phi[:, i]) for i, n in enumerate(self.names)}
        s = Disc.imag_interval(wlo, whi)
        env["s"] = s
        senv = {"s": s}
        Z = self._z(env, senv)
        with np.errstate(all="ignore"):
            if self.type != TRACKING:
                W = enclose(self.spec.weight, None, None, env=senv)
                den = W.abs_lower() * Z.abs_lower() / (1 + 4 * np.finfo(float).eps)
                out = np.where(den > 0, 1.0 / den * (1 + 4 * np.finfo(float).eps), np.inf)
            else:
                assert self.F is not None           # tracking without a prefilter is not modelled
                Fd = enclose(self.F, None, None, env=senv)
                TU = enclose(self.spec.upper, None, None, env=senv)
                TL = enclose(self.spec.lower, None, None, env=senv)
                g = 1 + 4 * np.finfo(float).eps
                den = TU.abs_lower() * Z.abs_lower() / g
                over = np.where(den > 0, Fd.abs_upper() / den * g, np.inf)
                fl = Fd.abs_lower() / g
                under = np.where(fl > 0, TL.abs_upper() * Z.abs_upper() / fl * g, np.inf)
                out = np.maximum(over, under)
        return np.nan_to_num(np.asarray(out, dtype=float), nan=np.inf, posinf=np.inf)

    def point(self, p, w):
        """``(ratio, value, limit)`` at parameter points ``p`` ``(N, n)`` and frequencies ``w`` ``(N,)`` (floats)."""
        env = {n: p[:, i] for i, n in enumerate(self.names)}
        with np.errstate(all="ignore"):
            P = np.asarray(self.P.evaluate(1j * w, env))
            C = np.asarray(self.C.freqresp(w))
            if self.type != TRACKING:
                value = closed_loop_values(self.type, P, C)
                limit = np.abs(self.spec.weight.freqresp(w)) * np.ones_like(value)
                ratio = value / limit
            else:
                assert self.F is not None
                value = np.abs(self.F.freqresp(w)) * closed_loop_values("stability", P, C)
                tu, tl = np.abs(self.spec.upper.freqresp(w)), np.abs(self.spec.lower.freqresp(w))
                over, under = value / tu, tl / value
                ratio = np.maximum(over, under)
                limit = np.where(over >= under, tu, tl)
        return np.nan_to_num(ratio, nan=np.inf, posinf=np.inf), value, limit

    # -- tails ----------------------------------------------------------------------
    def _laws(self, box, w_end, high):
        laws = {"P": power_law(rational_enclosure(self.P, box), w_end, high),
                "C": power_law(rational_enclosure(self.C, {}), w_end, high),
                "W": power_law(rational_enclosure(self.spec.weight, {}), w_end, high)}
        P, C = laws["P"], laws["C"]
        X, Y = {"stability": (_ONE, (C * P).inverse()), "output_disturbance": (_ONE, C * P),
                "input_disturbance": (P.inverse(), C), "control_effort": (C.inverse(), P)}[self.type]
        return laws["W"], X, Y

    def tail_ratio(self, box, w_end, high) -> float:
        """Upper bound of ``value / limit`` on ``[w_end, inf)`` (``high``) or ``(0, w_end]``; inf if none."""
        try:
            W, X, Y = self._laws(box, w_end, high)
        except UnsupportedExpressionError:
            return math.inf
        lower = _sum_lower(W, X, Y, w_end, high)
        return math.inf if lower <= 0 else float(np.nextafter(1.0 / lower * (1 + 4e-16), math.inf))


def _sum_lower(WA: PowerLaw, X: PowerLaw, Y: PowerLaw, w_end: float, high: bool) -> float:
    """Lower bound of ``|WA| |X + Y|`` on a tail from power laws (0 when none is proved).

    ``|WA||X + Y| >= c1 w^e1 - c2 w^e2`` with ``X`` or ``Y`` dominant; on
    ``[w_end, inf)`` this is non-decreasing when ``e1 >= 0`` and ``e2 <= e1``
    (on ``(0, w_end]`` non-increasing when ``e1 <= 0`` and ``e2 >= e1``), so
    its value at ``w_end`` bounds the whole tail once it is positive.
    """
    best = 0.0
    for D, O in ((X, Y), (Y, X)):
        if not (math.isfinite(O.hi) and math.isfinite(WA.hi)):
            continue
        e1, e2 = WA.q + D.q, WA.q + O.q
        ok = (e1 >= 0 and e2 <= e1) if high else (e1 <= 0 and e2 >= e1)
        if not ok:
            continue
        with np.errstate(all="ignore"):
            a = WA.lo * D.lo * w_end ** e1 * (1 - 1e-14)
            b = WA.hi * O.hi * w_end ** e2 * (1 + 1e-14)
        if math.isfinite(a) and math.isfinite(b):
            best = max(best, float(np.nextafter(a - b, -math.inf)) * (1 - 1e-14))
    return best


# --- branch and bound ----------------------------------------------------------------
@dataclass
class _Result:
    status: str
    worst_ratio: float
    worst_point: tuple | None
    open_ratio: float
    explored: int


def _wmid(wlo, whi):
    """Split point of frequency intervals: the geometric midpoint, or ``whi/8`` for ``[0, whi]``."""
    return np.where(wlo > 0, np.sqrt(wlo * whi), whi / 8.0)


def _bnb(upper, point, lo, hi, w_span, deadline, on_batch=None) -> _Result:
    """Branch and bound of ``upper`` over box x frequency regions; ``point`` searches for counterexamples."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    n = lo.size
    dims = [i for i in range(n) if hi[i] > lo[i]] + [n]        # n: the frequency
    if w_span[0] > 0:
        edges = np.geomspace(w_span[0], w_span[1], _INITIAL_W_INTERVALS + 1)
        edges[0], edges[-1] = w_span
    else:           # down to w = 0: [0, w1] and a log grid above
        edges = np.r_[0.0, np.geomspace(w_span[1] * 1e-6, w_span[1], _INITIAL_W_INTERVALS)]
    m = edges.size - 1
    PL, PH = np.tile(lo, (m, 1)), np.tile(hi, (m, 1))
    WL, WH = edges[:-1].copy(), edges[1:].copy()
    UB = upper(PL, PH, WL, WH)
    explored = m
    worst_ratio, worst_point = -math.inf, None
    keep = UB > 1.0
    PL, PH, WL, WH, UB = PL[keep], PH[keep], WL[keep], WH[keep], UB[keep]
    while UB.size:
        if time.perf_counter() > deadline:
            return _Result("inconclusive", worst_ratio, worst_point, float(UB.max()), explored)
        k = min(_BATCH_REGIONS, UB.size)
        sel = np.argpartition(-UB, k - 1)[:k] if k < UB.size else np.arange(UB.size)
        rest = np.ones(UB.size, bool)
        rest[sel] = False
        bl, bh, bwl, bwh, bub = PL[sel], PH[sel], WL[sel], WH[sel], UB[sel]
        PL, PH, WL, WH, UB = PL[rest], PH[rest], WL[rest], WH[rest], UB[rest]
        # counterexample search at the centres
        pc, wc = 0.5 * (bl + bh), _wmid(bwl, bwh)
        ratio, _, _ = point(pc, wc)
        j = int(np.argmax(ratio))
        if ratio[j] > worst_ratio:
            worst_ratio, worst_point = float(ratio[j]), (pc[j].copy(), float(wc[j]))
        if worst_ratio > _VIOLATION_RATIO:
            return _Result("refuted", worst_ratio, worst_point, float(max(bub.max(), UB.max(initial=0))), explored)
        if on_batch is not None:
            found = on_batch(pc, wc, bub)
            if found is not None:
                return _Result("refuted", math.inf, found, math.inf, explored)
        # the split dimension: the one whose width alone gives the largest bound
        # (every other dimension collapsed to the centre; one vectorized evaluation)
        nd = len(dims)
        sl, sh = np.tile(pc, (nd, 1)), np.tile(pc, (nd, 1))
        swl, swh = np.tile(wc, nd), np.tile(wc, nd)
        for i, d in enumerate(dims):
            rows = slice(i * k, (i + 1) * k)
            if d < n:
                sl[rows, d], sh[rows, d] = bl[:, d], bh[:, d]
            else:
                swl[rows], swh[rows] = bwl, bwh
        alone = upper(sl, sh, swl, swh).reshape(nd, k)
        explored += alone.size
        # relative widths break ties (and choose among dimensions that alone are unbounded)
        width = np.array([(bh[:, d] - bl[:, d]) / np.maximum(np.abs(bh[:, d] + bl[:, d]) / 2, 1e-300)
                          if d < n else (bwh - bwl) / (0.5 * (bwh + bwl)) for d in dims])
        inf = ~np.isfinite(alone)
        best = np.argmax(np.where(inf, -np.inf, alone + 1e-12 * width * np.abs(np.where(inf, 0, alone))), axis=0)
        any_inf = inf.any(axis=0)
        best[any_inf] = np.argmax(np.where(inf, width, -1.0)[:, any_inf], axis=0)
        cols = np.arange(k)
        dim = np.asarray(dims)[best]
        a_lo, a_hi, b_lo, b_hi = bl.copy(), bh.copy(), bl.copy(), bh.copy()
        a_wl, a_wh, b_wl, b_wh = bwl.copy(), bwh.copy(), bwl.copy(), bwh.copy()
        on_p = dim < n
        r, dd = cols[on_p], dim[on_p]
        mid = 0.5 * (bl[r, dd] + bh[r, dd])
        a_hi[r, dd] = mid
        b_lo[r, dd] = mid
        on_w = ~on_p
        wmid = _wmid(bwl[on_w], bwh[on_w])
        a_wh[on_w] = wmid
        b_wl[on_w] = wmid
        cl, ch = np.concatenate([a_lo, b_lo]), np.concatenate([a_hi, b_hi])
        cwl, cwh = np.concatenate([a_wl, b_wl]), np.concatenate([a_wh, b_wh])
        u = np.minimum(upper(cl, ch, cwl, cwh), np.tile(bub, 2))
        explored += u.size
        keep = u > 1.0
        PL, PH = np.concatenate([PL, cl[keep]]), np.concatenate([PH, ch[keep]])
        WL, WH = np.concatenate([WL, cwl[keep]]), np.concatenate([WH, cwh[keep]])
        UB = np.concatenate([UB, u[keep]])
    return _Result("proved", worst_ratio, worst_point, 0.0, explored)


def _bounded_to_zero(upper, lo, hi, w_lo) -> bool:
    """Is the region bound finite on box x [0, w_lo] (then the B&B can start at w = 0)?"""
    return bool(np.isfinite(upper(lo[None, :], hi[None, :], np.zeros(1), np.array([float(w_lo)])))[0])


def _box(plant: Plant) -> dict:
    return {p.name: (float(min(p.lo, p.hi)), float(max(p.lo, p.hi))) for p in plant.parameters}


def _default_span(problem, spec, points=1000, decades=1.0):
    if spec.frequencies is None and spec.type != TRACKING:
        g = dense_grid(problem, points, decades)
        return (float(g.min()), float(g.max())), True
    f = np.asarray(spec.frequencies if spec.frequencies is not None else problem.frequencies, dtype=float)
    return (float(f.min()), float(f.max())), False


def _grid_search(model, problem, span):
    """The old check at the grid plants on a log grid of the span: the worst ``(ratio, p, w)``."""
    values = problem.plant.values
    inside = problem.frequencies[(problem.frequencies >= span[0]) & (problem.frequencies <= span[1])]
    w = np.union1d(np.geomspace(max(span[0], span[1] * 1e-6), span[1], 400), inside)
    if span[0] == 0:
        w = np.r_[0.0, w]
    p = np.repeat(values, w.size, axis=0)
    ww = np.tile(w, values.shape[0])
    ratio, _, _ = model.point(p, ww)
    j = int(np.argmax(ratio))
    return float(ratio[j]), p[j], float(ww[j])


def _counterexample(model, p, w) -> Counterexample | None:
    """Re-evaluate a candidate directly (one point, :meth:`Expression.evaluate`); None if it does not violate."""
    env = {n: float(p[i]) for i, n in enumerate(model.names)}
    P = complex(model.P.evaluate(1j * w, env))
    C = complex(model.C.freqresp(w))
    if model.type != TRACKING:
        value = float(closed_loop_values(model.type, np.array([P]), np.array([C]))[0])
        limit = float(abs(complex(model.spec.weight.freqresp(w))))
        bad = value > limit * _VIOLATION_RATIO
    else:
        value = float(abs(complex(model.F.freqresp(w))) * abs(C * P / (1 + C * P)))
        tu, tl = abs(complex(model.spec.upper.freqresp(w))), abs(complex(model.spec.lower.freqresp(w)))
        limit = tu if value / tu >= tl / value else tl
        bad = value > tu * _VIOLATION_RATIO or value * _VIOLATION_RATIO < tl
    if not (bad or not math.isfinite(value)):
        return None
    return Counterexample(env, float(w), value, limit, model.quantity)


def _upper_bound(model, problem, loop, spec):
    """The region bound: the disc enclosure, and for tracking the smaller of it and the corridor polynomials.

    The corridor bound (:class:`qft.certify.corridor.CorridorBound`) cancels
    the common DC value of ``|F T|``, ``TU`` and ``TL`` symbolically, so the
    low end of the band, where the corridor closes, is proved; both bounds are
    rigorous, so their minimum is.
    """
    if spec.type != TRACKING:
        return model.upper_ratio
    try:
        corridor = CorridorBound(problem.plant, loop.controller, loop.prefilter, spec.upper, spec.lower)
    except UnsupportedExpressionError:
        return model.upper_ratio

    def upper(plo, phi, wlo, whi):
        return np.minimum(model.upper_ratio(plo, phi, wlo, whi), corridor.upper_ratio(plo, phi, wlo, whi))

    return upper


def _certify_spec(problem, loop, spec, budget_s, omega_span) -> SpecVerdict:
    t0 = time.perf_counter()
    deadline = t0 + budget_s
    model = _Model(problem, loop, spec)
    box = _box(problem.plant)
    lo = np.array([box[n][0] for n in model.names])
    hi = np.array([box[n][1] for n in model.names])

    def verdict(status, ce, proven, worst, span, whole, explored, method):
        return SpecVerdict(spec.label, spec.type, status, ce, proven, worst, (float(span[0]), float(span[1])),
                           whole, explored, time.perf_counter() - t0, method)

    if spec.type == TRACKING and model.F is None:
        span, _ = _default_span(problem, spec)
        return verdict("inconclusive", None, -math.inf, math.nan, span, False, 0,
                       "tracking without a prefilter is a spread over plant pairs: not certified over the box")
    if omega_span is not None:
        span, whole, tails = (float(omega_span[0]), float(omega_span[1])), False, "span given"
    else:
        span, all_freq = _default_span(problem, spec)
        whole, tails = False, "tails not closed (only the span is certified)"
        if all_freq:
            w_lo, w_hi = span
            hi_end = next((w_hi * 10.0 ** k for k in range(_TAIL_DECADES + 1)
                           if model.tail_ratio(box, w_hi * 10.0 ** k, True) <= 1.0), None)
            lo_end = next((w_lo / 10.0 ** k for k in range(_TAIL_DECADES + 1)
                           if model.tail_ratio(box, w_lo / 10.0 ** k, False) <= 1.0), None)
            if lo_end is None and _bounded_to_zero(model.upper_ratio, lo, hi, w_lo):
                lo_end = 0.0            # enclosed down to w = 0 (no pole at s = 0)
            span = (lo_end if lo_end is not None else w_lo, hi_end if hi_end is not None else w_hi)
            whole = lo_end is not None and hi_end is not None
            tails = ("tails (0, {:.3g}] and [{:.3g}, inf) closed by power-law bounds".format(*span)
                     if whole and span[0] > 0 else
                     "enclosed down to w = 0, tail [{1:.3g}, inf) closed by power-law bounds".format(*span)
                     if whole else
                     f"tails: low {'closed' if lo_end is not None else 'not closed'}, "
                     f"high {'closed' if hi_end is not None else 'not closed'}")
    method = (f"branch and bound over box x [{span[0]:.3g}, {span[1]:.3g}] rad/s, disc arithmetic "
              f"(outward rounded), quantity {model.quantity} as |A|/|Z|; {tails}")
    try:
        # the grid (old check) first: a grid plant that violates is a counterexample at once
        g_ratio, g_p, g_w = _grid_search(model, problem, span)
        if g_ratio > _VIOLATION_RATIO:
            ce = _counterexample(model, g_p, g_w)
            if ce is not None:
                return verdict("refuted", ce, -math.inf, -_db(g_ratio), span, whole, 0, method + "; a grid plant")
        res = _bnb(_upper_bound(model, problem, loop, spec), model.point, lo, hi, span, deadline)
    except UnsupportedExpressionError as exc:
        return verdict("inconclusive", None, -math.inf, math.nan, span, whole, 0, f"not enclosed: {exc}")
    worst = max(g_ratio, res.worst_ratio)
    if res.status == "refuted" and res.worst_point is not None:
        ce = _counterexample(model, *res.worst_point)
        if ce is not None:
            return verdict("refuted", ce, -_db(res.open_ratio), -_db(res.worst_ratio), span, whole,
                           res.explored, method)
        res = dataclasses.replace(res, status="inconclusive")
    proven = math.inf if res.status == "proved" else -_db(res.open_ratio)
    return verdict(res.status, None, proven, -_db(worst), span, whole, res.explored, method)


@dataclass(frozen=True)
class GridBandVerdict:
    """One spec decided for every *grid* plant on its band (:func:`certify_grid_band`).

    ``status`` is ``proved`` (every plant proved on the band), ``refuted``
    (a plant and frequency that violate, re-checked directly) or
    ``inconclusive`` (some plant not decided within the budget, or an
    expression the enclosures do not cover).  ``worst_margin_db`` is the
    smallest margin found at a point (a log grid of the band and the branch
    and bound's centres), at ``omega`` for ``plant`` (an index of the grid).
    """

    status: str
    worst_margin_db: float
    omega: float
    plant: int
    span: tuple[float, float]
    method: str


def certify_grid_band(problem, loop, spec, budget_per_plant_s: float = 2.0) -> GridBandVerdict:
    """Decide a spec for each grid plant on its band by branch and bound over frequency intervals.

    The band is the checker's: the span of the spec's design frequencies
    (tracking; a spec restricted to some design frequencies).  Each plant is
    a degenerate parameter box, so this is the rigorous per-plant check of a
    band (disc enclosures; for tracking also the corridor polynomials, which
    cover a dead time ``exp(-tau s)``) where no polynomial sign test applies.
    """
    model = _Model(problem, loop, spec)
    span, _ = _default_span(problem, spec)
    method = (f"branch and bound over frequency intervals of [{span[0]:.3g}, {span[1]:.3g}] rad/s for each grid "
              f"plant, disc arithmetic (outward rounded), exact dead time; quantity {model.quantity}")
    if spec.type == TRACKING and model.F is None:
        return GridBandVerdict("inconclusive", math.nan, math.nan, 0, span,
                               "tracking without a prefilter is a spread over plant pairs: not certified here")
    try:
        upper = _upper_bound(model, problem, loop, spec)
        g_ratio, g_p, g_w = _grid_search(model, problem, span)
        values = problem.plant.values
        worst = (g_ratio, int(np.flatnonzero(np.all(values == g_p, axis=1))[0]), g_w)
        undecided, refuted = 0, None
        for i, v in enumerate(values):
            res = _bnb(upper, model.point, v, v, span, time.perf_counter() + budget_per_plant_s)
            if res.worst_point is not None and res.worst_ratio > worst[0]:
                worst = (res.worst_ratio, i, res.worst_point[1])
            if res.status == "refuted" and res.worst_point is not None and refuted is None:
                if _counterexample(model, v, res.worst_point[1]) is not None:
                    refuted = i
            if res.status != "proved":
                undecided += 1
    except UnsupportedExpressionError as exc:
        return GridBandVerdict("inconclusive", math.nan, math.nan, 0, span, f"not enclosed: {exc}")
    if worst[0] > _VIOLATION_RATIO:
        # a violation re-checked directly (the grid search's, or a plant's branch and bound's)
        if refuted is not None or _counterexample(model, values[worst[1]], worst[2]) is not None:
            return GridBandVerdict("refuted", -_db(worst[0]), float(worst[2]), worst[1], span, method)
    status = "proved" if not undecided else "inconclusive"
    if undecided:
        method = f"{undecided} plants not decided within {budget_per_plant_s:g} s each: " + method
    return GridBandVerdict(status, -_db(worst[0]), float(worst[2]), worst[1], span, method)


def certify_box(problem, loop, spec_labels=None, time_budget_s: float = 10.0, omega_span=None) -> BoxVerdict:
    """Decide the weight specs for every plant of the parameter box (branch and bound).

    Parameters
    ----------
    problem : qft.spec.Problem
        The plant (its parameters' ``lo``/``hi`` are the box), frequencies and specs.
    loop : qft.loop.ContinuousLoop
        The fixed design: ``loop.controller`` (and ``loop.prefilter`` for tracking) as expressions.
    spec_labels : iterable of str, optional
        The specs to certify (default all).
    time_budget_s : float
        Wall-clock budget in s for all the specs together (each spec gets an
        equal share of what is left when it starts).
    omega_span : (float, float), optional
        Certify on this frequency span (rad/s) instead of the checker's dense
        span closed by tails.

    Returns
    -------
    BoxVerdict
        ``refuted`` with a :class:`Counterexample` (a plant of the box, a
        frequency, the value and the limit), ``proved``, or ``inconclusive``
        with the margin proved and the worst margin found.

    Example
    -------
    >>> problem, design = qft.load("specs/pitch_handshaped.yaml")              # doctest: +SKIP
    >>> certify_box(problem, design.loop(), ["stability"]).status               # doctest: +SKIP
    'proved'
    """
    t0 = time.perf_counter()
    if not hasattr(loop, "controller"):
        raise TypeError(f"certify_box needs a continuous loop with a controller expression, "
                        f"got {type(loop).__name__}")
    specs = list(problem.specs) if spec_labels is None else [problem.spec(lbl) for lbl in spec_labels]
    out = []
    for i, spec in enumerate(specs):
        left = max(time_budget_s - (time.perf_counter() - t0), 0.0)
        out.append(_certify_spec(problem, loop, spec, left / (len(specs) - i), omega_span))
    elapsed = time.perf_counter() - t0
    return BoxVerdict(_overall(s.status for s in out), tuple(out), sum(s.boxes_explored for s in out), elapsed,
                      "branch and bound over parameter box x frequency, disc enclosures")


# --- stability -----------------------------------------------------------------------
def _stability_score(P, C, names, plo, phi, wlo, whi):
    env = {n: Disc.real_interval(plo[:, i], phi[:, i]) for i, n in enumerate(names)}
    s = Disc.imag_interval(wlo, whi)
    env["s"] = s
    senv = {"s": s}
    out = np.full(wlo.shape, np.inf)
    with np.errstate(all="ignore"):
        for Z in (1.0 + enclose(C, None, None, env=senv) * enclose(P, None, None, env=env),
                  1.0 + enclose(C, None, None, True, senv) * enclose(P, None, None, True, env)):
            a = np.abs(Z.centre)
            score = np.where(Z.bounded & (a > 0), Z.radius / np.where(a > 0, a, 1.0) * (1 + 8e-16), np.inf)
            out = np.minimum(out, np.nan_to_num(score, nan=np.inf, posinf=np.inf))
    return out


def certify_box_stability(problem, loop, time_budget_s: float = 10.0) -> BoxVerdict:
    """Closed-loop stability of every plant of the parameter box, by the zero-exclusion principle.

    The characteristic polynomial ``p(s) = Nc Np + Dc Dp`` (the checker's:
    numerator plus denominator of ``C P`` as :meth:`qft.expr.Expression.rational`
    builds them, no cancellation) has coefficients continuous in the
    parameters over the box, which is connected.  The family is stable when

    1. one member is stable: the nominal (:func:`qft.loop.continuous_stability`;
       the grid plants are tested too, and an unstable one refutes);
    2. the degree is constant: the interval of the leading coefficient of ``p``
       over the box (:func:`qft.certify.interval.rational_enclosure`) excludes 0;
    3. ``0`` is outside the value set ``p(j w, box)`` for every ``w >= 0``:
       at ``w = 0`` the constant coefficient's interval excludes 0; on
       ``(0, omega0]`` and ``[Omega, inf)`` power-law bounds of ``|L|`` over the
       box give ``|1 + L| > 0`` (or ``|1 + 1/L| > 0``) with finite bounds; on
       ``[omega0, Omega]`` branch and bound over (box x w interval) with
       disc enclosures of ``1 + L`` or ``1 + 1/L``.  A bounded enclosure of
       ``L`` implies ``Dc Dp != 0`` there (every divisor of the expression tree
       was enclosed away from 0), so ``0 not in 1 + L`` gives ``p != 0``;
       likewise ``1/L`` and ``Nc Np``.

    With a dead time the characteristic function is the quasi-polynomial
    ``Dc Dp + Nc Np e^{-s tau}``; when the rational part of the loop is
    strictly proper over the whole box (retarded type: ``deg num < deg den``,
    the leading coefficient of ``den`` away from 0), its roots in any right
    half-plane stay bounded and move continuously with the parameters, so the
    same argument holds with condition 2 replaced by that one (the enclosures
    carry ``|e^{-j w tau}| = 1`` and the exact phase).  Neutral and advanced
    loops are left inconclusive.

    Returns
    -------
    BoxVerdict
        One :class:`SpecVerdict` labelled ``closed-loop stability``; refuted
        with an unstable plant (``Counterexample.omega`` None, ``value`` the
        largest pole real part), proved, or inconclusive (budget spent).
    """
    t0 = time.perf_counter()
    deadline = t0 + time_budget_s
    plant, C = problem.plant, loop.controller
    box = _box(plant)
    names = plant.names
    lo = np.array([box[n][0] for n in names])
    hi = np.array([box[n][1] for n in names])
    grid = dense_grid(problem)
    span = (float(grid.min()), float(grid.max()))
    label, kind = "closed-loop stability", "zero-exclusion"

    def verdict(status, ce, explored, method, whole=True, worst=math.nan):
        sv = SpecVerdict(label, kind, status, ce, math.inf if status == "proved" else -math.inf, worst,
                         (float(span[0]), float(span[1])), whole, explored, time.perf_counter() - t0, method)
        return BoxVerdict(status, (sv,), explored, time.perf_counter() - t0, "zero-exclusion principle")

    def unstable_of(values) -> Counterexample | None:
        st = continuous_stability(Plant(plant.expression, plant.parameters, values), C)
        if st.unstable_plants:
            u = st.unstable_plants[0]
            return Counterexample(dict(u.parameters), None, float(u.max_pole_real), 0.0,
                                  "max closed-loop pole real part")
        return None

    # 1. one member stable, and the grid (the old check)
    ce = unstable_of(plant.values)
    if ce is not None:
        return verdict("refuted", ce, 0, "an unstable plant of the grid")
    try:
        Pr, Cr = rational_enclosure(plant.expression, box), rational_enclosure(C, {})
    except UnsupportedExpressionError as exc:
        return verdict("inconclusive", None, 0, f"not enclosed: {exc}", False)
    L = Cr * Pr
    delay = Pr.delay or Cr.delay
    p = (L.num + L.den).trim()
    if delay:
        # 2'. retarded type over the whole box: deg num < deg den and den's leading coefficient excludes 0,
        #     so no root can enter Re s >= 0 from infinity and roots move continuously with the parameters
        num, den = L.num.trim(), L.den.trim()
        if not (num.degree < den.degree and den.excludes_zero(den.degree)):
            return verdict("inconclusive", None, 0, "a dead time with a loop that is not strictly proper over the "
                           "whole box (neutral or advanced type): the zero-exclusion test does not apply", False)
    elif not p.excludes_zero(p.degree):
        # 2. constant degree
        return verdict("inconclusive", None, 0, "the leading coefficient's interval holds 0: the degree may "
                       "drop inside the box", False)
    # 3a. w = 0 (e^0 = 1: the same test with a dead time)
    if not p.excludes_zero(0):
        return verdict("inconclusive", None, 0, "the constant coefficient's interval holds 0 (a pole at s = 0 "
                       "for some plant?)", False)

    # 3b. tails
    def tail_ok(w_end, high):
        law = power_law(L, w_end, high)
        return _sum_lower(_ONE, _ONE, law, w_end, high) > 0 or _sum_lower(_ONE, _ONE, law.inverse(), w_end, high) > 0

    hi_end = next((span[1] * 10.0 ** k for k in range(_TAIL_DECADES + 1) if tail_ok(span[1] * 10.0 ** k, True)), None)
    lo_end = next((span[0] / 10.0 ** k for k in range(_TAIL_DECADES + 1) if tail_ok(span[0] / 10.0 ** k, False)), None)
    def score(plo, phi, wlo, whi):
        return _stability_score(plant.expression, C, names, plo, phi, wlo, whi)

    if lo_end is None and _bounded_to_zero(score, lo, hi, span[0]):
        lo_end = 0.0                    # enclosed down to w = 0 (no pole at s = 0)
    whole = hi_end is not None and lo_end is not None
    span = (span[0] if lo_end is None else lo_end, span[1] if hi_end is None else hi_end)
    method = ("zero-exclusion: nominal stable, "
              + ("a dead time with a strictly proper rational part over the box (retarded type), " if delay else
                 f"degree {p.degree} constant, ")
              + "p(0) != 0, "
              + ("tails NOT closed, " if not whole else "enclosed down to w = 0 and high tail closed by a power "
                 "law, " if span[0] == 0 else "tails closed by power laws, ")
              + f"branch and bound of 0 notin 1+L or 1+1/L on [{span[0]:.3g}, {span[1]:.3g}] rad/s")

    def no_point(pc, wc):
        z = np.zeros(wc.shape)
        return z, z, z

    tested = [0]

    def roots_of_centres(pc, wc, bub):
        # heuristic counterexample search: the centre plants of the least resolved regions
        if tested[0] > 4000:
            return None
        order = np.argsort(-bub)[:16]
        tested[0] += order.size
        found = unstable_of(pc[order])
        return None if found is None else (found, None)

    res = _bnb(score, no_point, lo, hi, span, deadline, roots_of_centres)
    if res.status == "refuted" and res.worst_point is not None:
        return verdict("refuted", res.worst_point[0], res.explored, method + "; an unstable plant inside the box",
                       whole)
    if res.status == "proved" and not whole:
        return verdict("inconclusive", None, res.explored, method, whole)
    return verdict(res.status, None, res.explored, method, whole)
