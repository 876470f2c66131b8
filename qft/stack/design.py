"""``qft design --auto`` for a stack cascade: the gains within their documented ranges, against the exact bounds.

The cascade has three or four gains.  The rate-controller output is linear
in a common factor ``k`` of the rate gains (``P, I, D = k (1, r_I, r_D)``, FF
scaled alike), so for each *shape* ``(angle P, r_I, r_D)`` the loop is
``k C_1(w) P(w)`` and the admissible ``k`` follows exactly from the bounds:
at every enforced frequency the forbidden ``|L0|`` intervals at the loop's
own phase (:func:`qft.bounds.forbidden_at_own_phase`) divided by
``|C_1 P0|``; their union's complement, intersected with the ``k`` that
keep every gain in its documented range, is the admissible set.  The
search:

1. a log grid over the shapes (angle P over its range, ``r_I`` and ``r_D``
   over the ratios the ranges allow), each with its exact admissible set;
   the cost is the feedback's high-frequency gain ``k max |C_1|`` above
   the design band (gyro noise to torque) at the smallest admissible ``k``
   (kept a margin inside its piece);
2. a pattern refinement around the best shapes;
3. the best candidates verified in order by the full firmware-loop check
   (multirate stability of every plant, the dense grid); the first that
   passes is the design.  The setpoint path (ArduPilot's ATC_INPUT_TC, or a
   first-order ``setpoint_prefilter: auto`` outside the stack) is then chosen
   by a scan for the best tracking margin.

The frequencies enforced are the design frequencies and (``dense``) a dense
grid a decade beyond them for every spec but tracking (tracking over the
design band), with every weight lowered by ``margin_db`` (for peaks between
grid points).  The search honours its time budget; a budget spent before any
candidate passes is a :class:`qft.errors.DesignNotFoundError` with the best
shape's worst violation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..bounds import forbidden_at_own_phase, hull_vertices
from ..check import check_design, dense_grid
from ..errors import DesignNotFoundError, SpecError
from ..spectypes import TRACKING
from .spec import SETPOINT

if TYPE_CHECKING:
    from collections.abc import Callable

    from ..spec import Problem
    from .spec import StackSpec

__all__ = ["StackDesign", "design_stack", "corridor_margin_db"]

#: weight margin (dB) of the search, the gain kept inside an admissible piece (dB)
SEARCH_MARGIN_DB = 0.2
GAIN_MARGIN_DB = 0.5


@dataclass(frozen=True)
class StackDesign:
    """The designed stack: its spec (every parameter set), the check report and the search's record."""

    stack: Any
    report: Any
    evaluations: int
    elapsed_s: float
    lines: tuple[str, ...]


def _names(stack: StackSpec):
    from .params import resolve

    angle, p, i, d = (resolve(n, stack.axis) for n in stack.module.DESIGNED)
    return angle, p, i, d


class _Bounds:
    """The enforced frequencies of each spec with the plants, weights and tracking hulls."""

    def __init__(self, problem: Problem, dense: bool, margin_db: float):
        w = problem.frequencies
        extra = dense_grid(problem, 300, 1.0) if dense else np.zeros(0)
        band = np.geomspace(w.min(), w.max(), 40)
        self.groups = []
        for spec in problem.specs:
            omega = w[spec.applies(w)]
            if dense and spec.frequencies is None:
                omega = np.union1d(omega, band if spec.type == TRACKING else extra)
            if omega.size == 0:
                continue
            P = problem.plant.freqresp(omega)
            W = spec.limit(omega)
            if spec.type != TRACKING:
                W = W * 10 ** (-margin_db / 20)
            hulls = [hull_vertices(1.0 / (P[:, j] / P[0, j])) for j in range(omega.size)] \
                if spec.type == TRACKING else None
            self.groups.append((spec, omega, P, W, hulls))
        self.omega = np.unique(np.concatenate([g[1] for g in self.groups]))

    def forbidden_k(self, c1: Callable[[np.ndarray], np.ndarray]):
        """Forbidden gain-factor intervals ``(lo, hi)`` of the unit loop ``c1`` (every spec together)."""
        los, his = [], []
        for spec, omega, P, W, hulls in self.groups:
            g = c1(omega) * P[0]
            seg, lo, hi = forbidden_at_own_phase(spec.type, P, P[0], W, np.angle(g), hulls)
            mag = np.abs(g)[seg]
            los.append(lo / mag)
            his.append(hi / mag)
        return np.concatenate(los), np.concatenate(his)


def _admissible(lo, hi, k_lo, k_hi):
    """Pieces of ``[k_lo, k_hi]`` outside every open interval ``(lo_i, hi_i)``."""
    order = np.argsort(lo)
    lo, hi = lo[order], hi[order]
    pieces, start = [], k_lo
    for a, b in zip(lo, hi):
        if b <= start:
            continue
        if a > start:
            pieces.append((start, min(a, k_hi)))
        start = max(start, b)
        if start >= k_hi:
            break
    if start < k_hi:
        pieces.append((start, k_hi))
    return [(a, b) for a, b in pieces if b > a]


def design_stack(problem: Problem, stack: StackSpec, time_budget_s: float = 30.0, dense: bool = True,
                 seed: int = 0, points: int = 1000, progress: Callable[[float], Any] | None = None) -> StackDesign:
    """Choose the free gains of ``stack`` (and its setpoint shaping) so that every spec passes.

    Raises
    ------
    qft.errors.SpecError
        When the free parameters are not a set the search handles (P, I and D
        are designed together; the angle P and the setpoint shaping may be free).
    qft.errors.DesignNotFoundError
        When no candidate passed within the budget.
    """
    t0 = time.perf_counter()
    deadline = t0 + time_budget_s
    tick = progress or (lambda f: None)
    angle, pn, i_n, dn = _names(stack)
    rate = {pn, i_n, dn}
    free = set(stack.free)
    if free & rate and not rate <= free:
        raise SpecError(f"stack.parameters: the automatic design chooses {pn}, {i_n} and {dn} together: set all "
                        "three to auto or give all three")
    shaping = {"ATC_INPUT_TC"} & free
    unknown = free - rate - {angle} - shaping - {SETPOINT}
    if unknown:
        raise SpecError(f"stack.parameters: the automatic design cannot choose {', '.join(sorted(unknown))}")
    rng = np.random.default_rng(seed)
    bounds = _Bounds(problem, dense, SEARCH_MARGIN_DB)
    par = stack.param
    a_lo, a_hi = (par(angle).lo, par(angle).hi) if angle in free else (stack.values[angle],) * 2
    a_lo = max(a_lo, 0.5)
    p_rng, i_rng, d_rng = (par(pn).lo, par(pn).hi), (par(i_n).lo, par(i_n).hi), (par(dn).lo, par(dn).hi)
    if rate <= free:
        # the PI zero r_I (rad/s) and the D time r_D (s) the ranges allow, within [1e-2, 1e2] rad/s and [1e-4, 1] s
        ri_vals = np.geomspace(max(max(i_rng[0], 1e-6) / p_rng[1], 1e-2), min(i_rng[1] / p_rng[0], 1e2), 20)
        rd_vals = np.r_[0.0, np.geomspace(max(1e-4, d_rng[0] / p_rng[1]), min(d_rng[1] / p_rng[0], 1.0), 15)] \
            if d_rng[0] == 0 else np.geomspace(d_rng[0] / p_rng[1], min(d_rng[1] / p_rng[0], 1.0), 16)
    else:
        ri_vals = np.array([stack.values[i_n] / stack.values[pn]])
        rd_vals = np.array([stack.values[dn] / stack.values[pn]])
    ka_vals = np.geomspace(a_lo, a_hi, 12) if a_hi > a_lo else np.array([a_lo])
    w_hi = np.geomspace(problem.frequencies.max(), math.pi * _rate_hz(stack) * 0.999, 40)
    evaluations = 0

    base = stack.with_setpoint(None) if SETPOINT in stack.free else stack
    base = base.with_values({n: base.param(n).default for n in shaping})
    # the loop is linear in (P, I, D) for a given angle P: three basis responses per angle P
    grid = np.union1d(bounds.omega, w_hi)
    hi_idx = np.searchsorted(grid, w_hi)
    cache: dict[float, tuple] = {}

    def basis(ka):
        if ka not in cache:
            cache[ka] = tuple(base.with_values({angle: ka, pn: a, i_n: b, dn: c}).loop().controller_response(grid)
                              for a, b, c in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
        return cache[ka]

    def evaluate(ka, ri, rd):
        """(cost, piece starts, unit noise) of a shape: the high-frequency gain at the smallest admissible k."""
        nonlocal evaluations
        evaluations += 1
        try:
            cp, ci, cd = basis(ka)
        except (SpecError, ValueError):
            return math.inf, (), math.inf
        resp = cp + ri * ci + rd * cd
        lo, hi = bounds.forbidden_k(lambda w: resp[np.searchsorted(grid, w)])
        k_lo, k_hi = p_rng
        if ri > 0:
            k_lo, k_hi = max(k_lo, i_rng[0] / ri), min(k_hi, i_rng[1] / ri)
        if rd > 0:
            k_lo, k_hi = max(k_lo, d_rng[0] / rd), min(k_hi, d_rng[1] / rd)
        elif d_rng[0] > 0:
            return math.inf, (), math.inf
        if not rate <= free:
            k_lo = k_hi = stack.values[pn]
        pieces = _admissible(lo, hi, k_lo * (1 - 1e-12), k_hi * (1 + 1e-12)) if k_hi >= k_lo else []
        f = 10 ** (GAIN_MARGIN_DB / 20)
        usable = [(a * f, b / f) for a, b in pieces if b / f >= a * f]
        if k_lo == k_hi and pieces:
            usable = [(k_lo, k_lo)]
        # graded infeasibility: how far (in dB of k) the range is from any admissible piece
        if not usable:
            return math.inf, (), _gap_db(lo, hi, k_lo, k_hi)
        noise = float(np.abs(resp[hi_idx]).max())
        # every piece's lowest gain (a conditionally stable loop may need a higher piece than the first)
        return noise * usable[0][0], tuple(a for a, _ in usable), noise

    # 1. the grid
    cands = []
    total = ka_vals.size * ri_vals.size * rd_vals.size
    n = 0
    for ka in ka_vals:
        for ri in ri_vals:
            for rd in rd_vals:
                n += 1
                if time.perf_counter() > deadline - 0.3 * time_budget_s:
                    break
                cost, ks, extra = evaluate(ka, ri, rd)
                cands.append((cost, extra, ka, ri, rd, ks))
                tick(0.6 * n / total)
    cands.sort(key=lambda c: c[0])
    # 2. pattern refinement around the best feasible shapes
    best = [c for c in cands if math.isfinite(c[0])][:4]
    step = np.array([0.15, 0.3, 0.3])
    for it in range(6):
        if time.perf_counter() > deadline - 0.25 * time_budget_s or not best:
            break
        new = []
        for c in best:
            x = np.log([c[2], max(c[3], 1e-12), max(c[4], 1e-12)])
            for _ in range(6):
                y = x + rng.normal(size=3) * step
                ka = float(np.clip(np.exp(y[0]), a_lo, a_hi))
                ri = float(np.exp(y[1])) if rate <= free else c[3]
                rd = float(np.exp(y[2])) if (rate <= free and c[4] > 0) else c[4]
                cost, ks, extra = evaluate(ka, ri, rd)
                new.append((cost, extra, ka, ri, rd, ks))
        best = sorted(best + [c for c in new if math.isfinite(c[0])], key=lambda c: c[0])[:4]
        step = step * 0.7
        tick(0.6 + 0.1 * (it + 1) / 6)
    feasible = sorted({(c[0], c[2], c[3], c[4], c[5], c[1]) for c in cands + best if math.isfinite(c[0])})
    # 3. verify in order with the full firmware-loop check
    tried = 0
    screened = 0
    last = None
    queue = []
    for _cost, ka, ri, rd, ks, unit_noise in feasible:
        for k in ks:
            queue.append((unit_noise * k, ka, ri, rd, k))
    queue.sort()
    check_s = 0.0                              # the last verification's duration: one more must fit the budget
    for _cost, ka, ri, rd, k in queue:
        if time.perf_counter() + check_s > deadline or tried >= 12:
            break
        vals = {angle: ka, pn: k, i_n: k * ri, dn: k * rd}
        if not rate <= free:
            vals = {angle: ka}
        # screen: the nominal plant's multirate loop must be stable (meeting the M-circle bounds on
        # the wrong side of the critical point is not stability)
        screened += 1
        nominal = base.with_values(vals).loop()
        if float(np.abs(np.linalg.eigvals(nominal.lifted(problem.plant, 0))).max()) >= 1.0:
            continue
        tried += 1
        cand = _shape_setpoint(problem, stack.with_values(vals), shaping, deadline)
        t_check = time.perf_counter()
        report = check_design(problem, cand.loop(), points)
        check_s = time.perf_counter() - t_check
        last = report
        tick(0.7 + 0.3 * tried / 12)
        if report.passed:
            elapsed = time.perf_counter() - t0
            chosen = ", ".join(f"{n} = {cand.values[n]:.6g}" for n in sorted(free - {SETPOINT}))
            lines = (f"stack design ({stack.name}): {chosen}"
                     + (f"; setpoint prefilter {cand.setpoint_prefilter}" if cand.setpoint_prefilter else ""),
                     f"  {evaluations} shapes evaluated with the exact admissible rate-gain factor, {screened} "
                     f"screened for nominal stability, {tried} verified by the firmware-loop check, {elapsed:.1f} s")
            return StackDesign(cand, report, evaluations, elapsed, lines)
    elapsed = time.perf_counter() - t0
    if last is not None:
        worst = min(last.specs, key=lambda s: s.worst.margin_db)
        why = (f"the best shape misses {worst.label} by {-worst.worst.margin_db:.3g} dB at "
               f"{worst.worst.omega:.4g} rad/s" if worst.worst.margin_db < 0 else
               "the best shape leaves a plant unstable")
    elif screened:
        why = f"all {screened} admissible gains tried leave the nominal plant unstable"
    elif cands:
        c = min(cands, key=lambda c: c[1])
        why = f"no shape has an admissible rate gain within the ranges (closest {c[1]:.3g} dB away)"
    else:
        why = "the budget ended before any shape was evaluated"
    raise DesignNotFoundError(f"the search found no design in {elapsed:.1f} s ({evaluations} shapes, {screened} "
                              f"screened for nominal stability, {tried} verified); {why}")


def _gap_db(lo, hi, k_lo, k_hi) -> float:
    """dB from ``[k_lo, k_hi]`` to the nearest gain outside every forbidden interval (a graded infeasibility)."""
    if k_hi < k_lo:
        return 20 * math.log10(k_lo / k_hi) if k_hi > 0 else math.inf
    pieces = _admissible(lo, hi, 1e-12, 1e12)
    best = math.inf
    for a, b in pieces:
        if b < k_lo:
            best = min(best, 20 * math.log10(k_lo / b))
        elif a > k_hi:
            best = min(best, 20 * math.log10(a / k_hi))
        else:
            best = 0.0
    return best


def _rate_hz(stack) -> float:
    return float(stack.values.get("SCHED_LOOP_RATE", stack.values.get("IMU_GYRO_RATEMAX", 400.0)))


def corridor_margin_db(problem, ft: np.ndarray, w: np.ndarray) -> float:
    """The smallest margin (dB) of ``TL <= |F T| <= TU`` of every tracking spec, ``|F T|`` of shape (plants, w).

    ``inf`` without a tracking spec; ``-inf`` when ``|F T|`` is not finite somewhere.
    """
    out = math.inf
    with np.errstate(all="ignore"):
        for s in problem.specs:
            if s.type == TRACKING:
                tu, tl = np.abs(s.upper.freqresp(w)), np.abs(s.lower.freqresp(w))
                m = float(np.min(20 * np.log10(np.minimum(tu / ft, ft / tl))))
                out = min(out, -math.inf if math.isnan(m) else m)
    return out


def _tracking_margin_db(problem, loop, w) -> float:
    """:func:`corridor_margin_db` of a loop form: ``|F T|`` from its loop and its setpoint path."""
    L = loop.open_loop(problem.plant, w)
    with np.errstate(all="ignore"):
        ft = np.abs(loop.prefilter_response(w))[None, :] * np.abs(L / (1 + L))
    return corridor_margin_db(problem, ft, w)


def _shape_setpoint(problem, cand, shaping, deadline):
    """The setpoint path: ATC_INPUT_TC by a scan for the best tracking margin, then (``setpoint_prefilter:
    auto``) an extra filter on the setpoint synthesized for the firmware loop's own tracking response."""
    from ..shaping import ShapingError, synthesize_prefilter

    has_tracking = any(s.type == TRACKING for s in problem.specs)
    auto_pre = SETPOINT in cand.free
    if not has_tracking:
        return cand.with_setpoint(None) if auto_pre else cand
    f = problem.frequencies
    w = np.geomspace(f.min(), f.max(), 400)
    base = cand.with_setpoint(None) if auto_pre else cand
    best, best_m = base, -math.inf
    if shaping:
        best = None
        for tc in np.r_[0.0, np.geomspace(0.005, 1.0, 40)]:
            if time.perf_counter() > deadline and best is not None:
                break
            c = base.with_values({"ATC_INPUT_TC": float(tc)})
            m = _tracking_margin_db(problem, c.loop(), w)
            if best is None or m > best_m:
                best, best_m = c, m
    else:
        best_m = _tracking_margin_db(problem, best.loop(), w)
    assert best is not None
    if auto_pre and best_m < 0:
        # the synthesis fits |F|^2 on the band; each candidate is verified here and the best kept
        loop = best.loop()
        fits: list = []
        for nd in ((2, 2), (3, 3), (2, 3), (4, 4)):
            if time.perf_counter() > deadline and fits:
                break
            try:
                F, _ = synthesize_prefilter(problem, loop, *nd)
            except ShapingError:
                continue
            if F.rational().relative_degree < 0:
                continue                # not realizable on the setpoint
            c = best.with_setpoint(F)
            fits.append((_tracking_margin_db(problem, c.loop(), w), c))
        if fits:
            m, c = max(fits, key=lambda mc: mc[0])
            if m > best_m:
                best = c
    return best
