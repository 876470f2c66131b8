"""Automatic loop shaping and prefilter synthesis.

Controller: for a structure with an ``auto`` gain and free shape parameters
(zeros, poles, damping...), the shape fixes the loop phase at every
frequency, so the admissible gains are an exact union of intervals: the
bounds recomputed at the loop's own phase (:func:`qft.bounds.forbidden_at_own_phase`),
divided by the shape's magnitude.  The smallest admissible gain that
stabilizes every plant is exact for that shape; an outer global search
(scipy's differential evolution, seeded, then Nelder-Mead) looks for the
shape with the least high-frequency gain.  Bounds are enforced at the design
frequencies and, in the default ``dense`` mode, also on a grid reaching a
decade beyond them for every spec but tracking, so that the design passes
the dense check between design frequencies.  Families of thousands of
plants are searched coarse-to-fine on a reduced family with cuts
(:mod:`qft.shaping_cuts`); shapes without an admissible stabilizing gain
are graded by :mod:`qft.shaping_grade`.

Prefilter: with the loop fixed, ``F`` (unit DC gain elements) is chosen to
put ``|F T|`` of every plant as centred as possible in the tracking corridor
on a dense grid: it maximizes the worst normalized position
``min(p, 1 - p)``, ``p = log(|F T| / TL) / log(TU / TL)``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .bounds import _merge, forbidden_at_own_phase, hull_vertices
from .check import check_design, dense_grid
from .errors import DesignNotFoundError, QFTError
from .loop import PADE_ORDER, ContinuousLoop, Design, high_frequency_gain

if TYPE_CHECKING:
    from collections.abc import Callable

    from .controller import Structure
    from .expr import Expression
    from .realize import Realization
    from .report import Report
    from .spec import Problem

__all__ = ["ShapingError", "ControllerDesign", "design_controller", "design_prefilter", "admissible_gains"]


#: Objective value of a shape not evaluated because the time budget is spent
#: (above every evaluated value: 1e3 + coverage marks shapes with no admissible gain).
OVER_BUDGET = 1e6


class ShapingError(QFTError):
    """No design was found, or the structure cannot be searched.

    Parameters
    ----------
    message : str
        What was searched and why it failed (the spec key, e.g. ``controller:``
        or ``prefilter:``, and the blocking specs and frequencies in rad/s).
    """


def _pad_same(num, den):
    """Two coefficient arrays ``(n, p)``, ``(n, q)`` left-padded with zeros to a common width."""
    ln = max(num.shape[1], den.shape[1])

    def pad(a):
        return np.c_[np.zeros((a.shape[0], ln - a.shape[1])), a] if a.shape[1] < ln else a
    return pad(num), pad(den)


def _realize(realization, expr):
    return realization.apply(expr) if realization is not None else expr


#: Up to this many plants the search's copy keeps every plant at the design frequencies; a larger family
#: (e.g. five parameters at 6 points, 7777 plants) is searched there too on the faces and template hulls,
#: and every candidate gets its exact gain on the whole family before the full check.
LIGHT_ALL_PLANTS_MAX = 2000


class _Problem:
    """Everything precomputed for fast gain solving."""

    def __init__(self, problem, dense=True, dense_points=300, tracking_points=40, tracking_share=1.0,
                 dense_tracking=True, spec_margin_db=0.0, realization=None, dense_types=None, extra_omega=None):
        self.problem = problem
        self.realization = realization
        self.memo: dict = {}            # shape text -> [realized shape, its rational form]: each computed once
        self.gain_range: tuple[float, float] | None = None    # a bounded auto gain's [lo, hi]
        # a range on the controller's high-frequency gain |lim s^r C(s)| (gain: {auto: .., on: high_frequency})
        self.hf_range: tuple[float, float] | None = None
        self.hf_unit: dict = {}         # shape text -> |lim s^r shape(s)| of the unit-gain ideal shape
        w = problem.frequencies
        self.groups = []
        # measured members (FRD): the dense grids stay inside the band every member covers, and their
        # stability is a Nyquist count on their data (:meth:`stable`)
        self.measured = problem.plant.measured_members()
        band_lo, band_hi = 0.0, math.inf
        for _, data in self.measured:
            band_lo, band_hi = max(band_lo, data.band[0]), min(band_hi, data.band[1])
        if dense:
            # the checker's dense grid (a decade beyond the design frequencies) and, since its whole-axis
            # certificate judges every frequency, a coarse tail three decades further up: a cheap shape's
            # crossover can sit past the dense grid (dcm-ka-w5's and maglev-upper's dense candidates met every
            # bound on it and failed the whole-axis stability margin above it)
            extra = np.union1d(dense_grid(problem, dense_points, 1.0),
                               np.geomspace(w.max() * 10, w.max() * 1e4, 41)[1:])
            band = np.geomspace(w.min(), w.max(), tracking_points)
        for spec in problem.specs:
            omega = w[spec.applies(w)]
            if dense and (dense_tracking or spec.type != "tracking") and \
                    (dense_types is None or spec.type in dense_types):
                # as in the checker: tracking and a spec listing its frequencies hold over the span of
                # their frequencies, the others a decade beyond the design frequencies
                if spec.frequencies is None and spec.type != "tracking":
                    omega = np.union1d(omega, extra)
                elif spec.frequencies is None:
                    omega = np.union1d(omega, band)
                elif omega.size > 1:
                    omega = np.union1d(omega, np.geomspace(omega.min(), omega.max(),
                                                           tracking_points if spec.type == "tracking" else 100))
            if extra_omega and extra_omega.get(spec.label) is not None:
                # frequencies where a candidate failed the checker (qft.shaping_cuts): enforced from now on
                more = np.asarray(extra_omega[spec.label], dtype=float)
                if spec.frequencies is not None:
                    f = np.asarray(spec.frequencies, dtype=float)
                    more = more[(more >= f.min()) & (more <= f.max())]
                omega = np.union1d(omega, more)
            if self.measured:
                omega = omega[(omega >= band_lo) & (omega <= band_hi)]
            if omega.size == 0:
                continue
            P = problem.plant.freqresp(omega)
            W = spec.limit(omega)
            if spec.type == "tracking":
                # the loop's spread may use only part of the corridor (in dB): the rest is
                # left for a prefilter of low order to fit in
                W = W ** tracking_share
            else:
                # closed-loop margin kept below every weight (for the hold and delay of a
                # sampled implementation, and for peaks between grid points)
                W = W * 10 ** (-spec_margin_db / 20)
            hulls = [hull_vertices(1.0 / (P[:, j] / P[0, j])) for j in range(omega.size)] \
                if spec.type == "tracking" else None
            self.groups.append((spec, omega, P, W, hulls))
        self.omega_all = np.unique(np.concatenate([g[1] for g in self.groups]))
        # plant polynomials for the stability test, padded to common lengths
        br = problem.plant.batch_rational() if not self.measured else None
        if br is not None and not np.any(br.delay):
            self.Np, self.Dp = _pad_same(br.num, br.den)      # every plant at once (same coefficients)
            return
        polys = []
        measured_rows = {i for i, _ in self.measured}
        for i in range(problem.plant.n_plants):
            if i in measured_rows:
                continue
            r = problem.plant.rational(i)
            if r.delay:
                import control

                pn, pd = control.pade(r.delay, PADE_ORDER)
                polys.append((np.polymul(r.num, pn), np.polymul(r.den, pd)))
            else:
                polys.append((r.num, r.den))
        if not polys:                                          # measured members only
            self.Np, self.Dp = np.zeros((0, 1)), np.zeros((0, 1))
            return
        ln = max(max(n.size for n, _ in polys), max(d.size for _, d in polys))
        self.Np = np.array([np.r_[np.zeros(ln - n.size), n] for n, _ in polys])
        self.Dp = np.array([np.r_[np.zeros(ln - d.size), d] for _, d in polys])

    def guide_plants(self, gi):
        """The plants of group ``gi`` that guide the graded infeasibility (:meth:`_guide_index`; the
        nominal first): a guide for the search, not a verdict."""
        cache = self.__dict__.setdefault("_guide", {})
        if gi not in cache:
            cache[gi] = self.groups[gi][2][self._guide_index(gi, 96)]
        return cache[gi]

    def guide_columns(self, gi, n_max=64):
        """Frequencies of group ``gi`` that guide the graded infeasibility: the design frequencies and
        an even subset of a dense grid (at most ``n_max`` in all)."""
        cache = self.__dict__.setdefault("_guide_cols", {})
        if gi not in cache:
            omega = self.groups[gi][1]
            if omega.size <= n_max:
                cache[gi] = np.arange(omega.size)
            else:
                design = np.flatnonzero(np.isin(omega, self.problem.frequencies))
                even = np.linspace(0, omega.size - 1, max(8, n_max - design.size)).astype(int)
                cache[gi] = np.unique(np.r_[design, even])
        return cache[gi]

    def light(self, max_plants=400):
        """A copy for the search: on a dense grid, every spec but tracking on the template hulls' plants
        and the parameter box's faces (at most ``max_plants``); tracking, the groups at the design
        frequencies only (up to :data:`LIGHT_ALL_PLANTS_MAX` plants; beyond, they too on the faces and
        hulls) and the stability test keep every plant.
        Candidates are then verified on the full problem."""
        if self.problem.plant.n_plants <= max_plants:
            return self
        import copy

        out = copy.copy(self)
        out.groups = []
        n_design = self.problem.frequencies.size
        for gi, (spec, omega, P, W, hulls) in enumerate(self.groups):
            if P.shape[0] <= LIGHT_ALL_PLANTS_MAX and (spec.type == "tracking" or omega.size <= 2 * n_design):
                # design frequencies: every plant; tracking: every plant (its engine prunes to the
                # hull pairs itself; a subset's recomputed hulls gave other bounds)
                out.groups.append((spec, omega, P, W, hulls))
                continue
            sub = P[self._guide_index(gi)]
            # beyond LIGHT_ALL_PLANTS_MAX plants tracking too is searched on the subset (its own hulls): a
            # guide only, every candidate's gain is recomputed on the whole family before the full check
            sub_hulls = [hull_vertices(1.0 / (sub[:, j] / sub[0, j])) for j in range(omega.size)] \
                if spec.type == "tracking" else None
            out.groups.append((spec, omega, sub, W, sub_hulls))
        out.__dict__["_guide"] = {}
        out.__dict__["_guide_cols"] = {}
        return out

    def _guide_index(self, gi, n_max=400):
        """The nominal, the plants on the parameter box's faces (the template boundary is usually their
        image) and the template hulls' vertices, at most ``n_max`` (thinned evenly, faces first)."""
        spec, omega, P, W, _ = self.groups[gi]
        if P.shape[0] <= n_max:
            return np.arange(P.shape[0])
        vals = np.asarray(self.problem.plant.values, dtype=float)
        faces = np.zeros(1, dtype=np.intp)
        if vals.ndim == 2 and vals.shape[1] and vals.shape[0] == P.shape[0]:     # not on a thinned copy
            edge = np.any((vals == vals.min(axis=0)) | (vals == vals.max(axis=0)), axis=1)
            faces = np.unique(np.r_[0, np.flatnonzero(edge)])
        if faces.size >= n_max:
            return np.unique(np.r_[0, faces[np.linspace(0, faces.size - 1, n_max - 1).astype(int)]])
        hull = np.setdiff1d(np.unique(np.concatenate([hull_vertices(P[:, j]) for j in range(omega.size)])), faces)
        room = n_max - faces.size
        if hull.size > room:
            hull = hull[np.linspace(0, hull.size - 1, room).astype(int)]
        return np.unique(np.r_[faces, hull])

    def unstable_count(self, num, den):
        """How many model plants ``den Dp + num Np`` leaves with a root in the closed right half-plane
        (a degree drop counts as unstable), in one batched eigenvalue computation."""
        n = self.Np.shape[0]
        if n == 0:
            return 0
        polys = self._closed_loop_polys(num, den)
        drop = polys[:, 0] == 0
        deg = polys.shape[1] - 1
        if deg == 0:
            return int(drop.sum())
        ok = ~drop
        mats = np.zeros((int(ok.sum()), deg, deg))
        mats[:, 0, :] = -polys[ok, 1:] / polys[ok, :1]
        mats[:, 1:, :-1] = np.eye(deg - 1)
        ev = np.linalg.eigvals(mats)
        bad = np.any(ev.real >= -1e-9 * np.maximum(1.0, np.abs(ev)), axis=1)
        return int(drop.sum() + bad.sum())

    def _stable_rows(self, num, den, rows):
        save = self.Np, self.Dp
        try:
            self.Np, self.Dp = self.Np[rows], self.Dp[rows]
            return self._stable_models(num, den)
        finally:
            self.Np, self.Dp = save

    def stable(self, num, den):
        """Is the loop of controller ``num/den`` stable for every plant?

        Models: ``den Dp + num Np`` has all roots in the open left half-plane.  Measured members: the
        Nyquist count on their data (:func:`qft.frd.nyquist_on_data`, its stated assumptions); a member
        without a stated unstable-pole count, or a count that is not decided, is not counted stable.
        """
        if self.Np.shape[0] and not self._stable_models(num, den):
            return False
        return self._stable_measured(num, den) if self.measured else True

    def _stable_measured(self, num, den) -> bool:
        from .check import _controller_poles
        from .expr import Rational
        from .frd import nyquist_on_data

        num, den = np.atleast_1d(np.asarray(num, float)), np.atleast_1d(np.asarray(den, float))
        rhp, integ, axis = _controller_poles(Rational(num, den))
        if axis:
            return False
        for _, data in self.measured:
            if data.unstable_poles is None:
                return False
            s = 1j * data.omega
            with np.errstate(all="ignore"):
                C = np.polyval(num, s) / np.polyval(den, s)
            if not np.all(np.isfinite(C)) or nyquist_on_data(data, C, rhp, integ).status != "stable":
                return False
        return True

    def instability(self, num, den, n_rows=16):
        """A graded instability of the loop of ``num/den``: ``max Re(p)/|p|`` over the closed-loop poles ``p`` of
        the nominal and ``n_rows - 1`` spread model plants, clipped below at 0 (0: that sample is stable; 1: a
        real pole in the right half-plane).  A guide for the search, not a verdict."""
        n = self.Np.shape[0]
        if n == 0:
            return 0.0
        rows = np.unique(np.r_[0, np.linspace(0, n - 1, min(n, n_rows)).astype(int)])
        ev = self._closed_loop_poles(num, den, rows)
        if ev is None:
            return 1.0
        if ev.size == 0:
            return 0.0
        with np.errstate(all="ignore"):
            r = ev.real / np.maximum(np.abs(ev), 1e-300)
        return float(np.clip(np.nanmax(r), 0.0, 1.0))

    def _closed_loop_poles(self, num, den, rows):
        """The roots of ``den Dp + num Np`` for the model plants ``rows``; None on a degree drop."""
        save = self.Np, self.Dp
        try:
            self.Np, self.Dp = self.Np[rows], self.Dp[rows]
            polys = self._closed_loop_polys(num, den)
        finally:
            self.Np, self.Dp = save
        if np.any(polys[:, 0] == 0):
            return None
        deg = polys.shape[1] - 1
        if deg == 0:
            return np.zeros(0)
        mats = np.zeros((polys.shape[0], deg, deg))
        mats[:, 0, :] = -polys[:, 1:] / polys[:, :1]
        mats[:, 1:, :-1] = np.eye(deg - 1)
        return np.linalg.eigvals(mats).ravel()

    def _closed_loop_polys(self, num, den):
        """``den Dp + num Np`` of every model plant, leading zero columns dropped: one Toeplitz product."""
        num, den = np.atleast_1d(num), np.atleast_1d(den)
        lc = max(num.size, den.size)
        num, den = np.r_[np.zeros(lc - num.size), num], np.r_[np.zeros(lc - den.size), den]
        L = self.Np.shape[1]
        M = np.zeros((lc + L - 1, L))
        Mn = np.zeros((lc + L - 1, L))
        for j in range(L):
            M[j:j + lc, j] = den
            Mn[j:j + lc, j] = num
        polys = self.Dp @ M.T + self.Np @ Mn.T
        lead = np.argmax(np.abs(polys).max(axis=0) > 0)
        return polys[:, lead:]

    def _stable_models(self, num, den):
        """Do ``den Dp + num Np`` have all roots in the open left half-plane, for every model plant?"""
        polys = self._closed_loop_polys(num, den)              # (n_plants, degree + 1)
        if np.any(polys[:, 0] == 0):
            return False                                       # a degree drop for some plant
        deg = polys.shape[1] - 1
        if deg == 0:
            return True
        mats = np.zeros((polys.shape[0], deg, deg))
        mats[:, 0, :] = -polys[:, 1:] / polys[:, :1]
        mats[:, 1:, :-1] = np.eye(deg - 1)
        ev = np.linalg.eigvals(mats)
        return bool(np.all(ev.real < -1e-9 * np.maximum(1.0, np.abs(ev))))


def admissible_gains(problem: Problem, shape_expr: Expression, margin_db: float = 0.0, dense: bool = True,
                     realization: Realization | None = None, _pre: _Problem | None = None,
                     coverage: list[float] | None = None,
                     gain_range: tuple[float, float] | None = None,
                     depth: list[float] | None = None,
                     forbidden: list | None = None) -> list[tuple[float, float]]:
    """Exact admissible gains ``k`` of ``k * shape`` (realized) as a list of intervals.

    Each spec's forbidden ``|L0|`` at the loop's own phase, at every
    enforced frequency, divided by ``|shape(j w) P0(j w)|``; the complement of
    their union in ``(0, inf)``, each piece shrunk by ``margin_db`` at both
    ends (pieces narrower than that are dropped).

    Parameters
    ----------
    problem : qft.spec.Problem
        Plant set, design frequencies (rad/s) and specs.
    shape_expr : qft.expr.Expression
        The loop shape ``shape(s)`` (the controller at unit gain).
    margin_db : float
        Shrink of each admissible piece at both ends, in dB of the gain.
    dense : bool
        Also enforce every spec but tracking on a grid a decade beyond the
        design frequencies (and tracking over the design band); else at
        the design frequencies only.
    realization : qft.realize.Realization, optional
        Roll-off applied to the shape before evaluation.
    _pre : optional
        Precomputed problem data (internal; overrides ``dense`` and
        ``realization``).
    coverage : list of float, optional
        When given, the fewest forbidding intervals at any gain (a graded
        infeasibility) is appended to it.
    gain_range : (float, float), optional
        The allowed gains ``[lo, hi]`` (a ``gain: {auto: [lo, hi]}``): the
        pieces are intersected with it (after the margin shrink).
    depth : list of float, optional
        When given, :func:`_forbidden_depth_db` of the forbidden intervals
        (widened by the margin, with the gain range's outside) is appended:
        0 when some gain is admissible, else how deep in dB (of the gain) the
        least-forbidden gain sits inside the interval that forbids it most.
    forbidden : list, optional
        When given, ``(lo, hi)`` arrays of every forbidden gain interval
        (widened by the margin, the gain range's outside included) are
        appended (for :func:`qft.shaping_grade.depth_over_db`).

    Returns
    -------
    list of (float, float)
        Admissible open intervals ``(lo, hi)`` of the gain ``k`` (a plain
        factor; ``hi`` may be ``inf``), ascending.  Stability is not
        tested here.

    Example
    -------
    A static plant ``P = 1`` and ``|1/(1 + L)| <= 0.5`` at 1 rad/s:
    ``|1 + k| >= 2`` admits ``k >= 1``; a 6.02 dB margin doubles the edge:

    >>> import numpy as np
    >>> from qft.expr import Expression
    >>> from qft.plant import Plant
    >>> from qft.spec import Problem, Spec
    >>> p = Problem("static", Plant.from_parameters(Expression.parse("1"), []), np.array([1.0]),
    ...             (Spec("output_disturbance", "od", weight=Expression.parse("0.5")),))
    >>> admissible_gains(p, Expression.parse("1"), dense=False)
    [(1.0, inf)]
    >>> admissible_gains(p, Expression.parse("1"), margin_db=20 * np.log10(2), dense=False)
    [(2.0, inf)]
    >>> admissible_gains(p, Expression.parse("1"), dense=False, gain_range=(0.5, 3.0))
    [(1.0, 3.0)]
    """
    pre = _pre or _Problem(problem, dense, realization=realization)
    shape = _realized(pre, shape_expr)[0]
    los, his = [], []
    for spec, omega, P, W, hulls in pre.groups:
        g = shape.freqresp(omega) * P[0]
        seg, lo, hi = forbidden_at_own_phase(spec.type, P, P[0], W, np.angle(g), hulls)
        mag = np.abs(g)[seg]
        los.append(lo / mag)
        his.append(hi / mag)
    lo, hi = np.concatenate(los), np.concatenate(his)
    if coverage is not None:
        coverage.append(_fewest_forbidding(lo, hi))
    _, lo, hi = _merge(np.zeros(lo.size, dtype=np.intp), lo, hi)
    # complement in (0, inf)
    starts = np.r_[0.0, hi]
    ends = np.r_[lo, np.inf]
    f = 10 ** (margin_db / 20)
    starts, ends = starts * f, ends / f
    gain_range = gain_range if gain_range is not None else _shape_gain_range(pre, shape_expr)
    if gain_range is not None:
        starts, ends = np.maximum(starts, gain_range[0]), np.minimum(ends, gain_range[1])
    keep = (ends > starts) & (ends > 0)
    if forbidden is not None or (depth is not None and not keep.any()):
        flo, fhi = np.concatenate(los) / f, np.concatenate(his) * f
        if gain_range is not None:
            flo, fhi = np.r_[flo, 0.0, gain_range[1]], np.r_[fhi, gain_range[0], np.inf]
        if forbidden is not None:
            forbidden.append((flo, fhi))
    if depth is not None:
        depth.append(0.0 if keep.any() else _forbidden_depth_db(flo, fhi))
    return [(float(a), float(b)) for a, b in zip(starts[keep], ends[keep])]


def _forbidden_depth_db(lo, hi, n_grid=256):
    """``min over k > 0`` of ``max_i`` the depth of ``k`` inside the forbidden interval ``(lo_i, hi_i)``, in dB.

    The depth of ``k`` in ``(lo, hi)`` is ``min(log(k/lo), log(hi/k))`` (0 outside it; an end at 0 or inf
    is infinitely far).  0 when some gain lies outside every interval; ``inf`` when one interval is all of
    ``(0, inf)`` (some plant allows no gain: no graded answer here).  Exact for the intervals given (every
    plant and frequency of the posing, unlike the sampled :func:`infeasibility_db`): the least worst
    depth over a log grid of the intervals' span, refined by golden-section search around the best point
    (the envelope is piecewise linear in ``log k``).
    """
    keep = hi > lo
    lo, hi = lo[keep], hi[keep]
    if lo.size == 0:
        return 0.0
    if np.any((lo <= 0) & ~np.isfinite(hi)):
        return math.inf
    with np.errstate(divide="ignore"):
        llo, lhi = np.log(lo), np.log(hi)
    ends = np.r_[llo[np.isfinite(llo)], lhi[np.isfinite(lhi)]]
    a, b = float(ends.min()), float(ends.max())

    def env(x):
        x = np.atleast_1d(x)[:, None]
        d = np.minimum(x - llo[None, :], lhi[None, :] - x)
        return np.maximum(d, 0.0).max(axis=1)

    xs = np.linspace(a, b, n_grid) if b > a else np.array([a])
    v = env(xs)
    i = int(np.argmin(v))
    best = float(v[i])
    if best > 0 and xs.size > 2:
        u, w = xs[max(i - 1, 0)], xs[min(i + 1, xs.size - 1)]
        g = (math.sqrt(5) - 1) / 2
        for _ in range(30):
            c, e = w - g * (w - u), u + g * (w - u)
            vc, ve = env(np.array([c, e]))
            best = min(best, float(vc), float(ve))
            if vc < ve:
                w = e
            else:
                u = c
    return 20 / math.log(10) * best


def _shape_gain_range(pre, shape_expr):
    """The gains ``k`` of ``k * shape`` allowed by the structure's ranges, or None when unbounded.

    A range on the gain element (``pre.gain_range``) applies as is; a range on
    the controller's high-frequency gain (``pre.hf_range``) is divided by the
    unit shape's ``|lim s^r shape(s)|`` (the ideal shape, without roll-off), so
    it is exact for every shape.
    """
    rng = pre.gain_range
    if pre.hf_range is None:
        return rng
    u = pre.hf_unit.get(shape_expr.text)
    if u is None:
        r = shape_expr.rational()
        u = pre.hf_unit[shape_expr.text] = abs(float(r.num[0] / r.den[0]))
    lo, hi = pre.hf_range[0] / u, pre.hf_range[1] / u
    if rng is not None:
        lo, hi = max(lo, rng[0]), min(hi, rng[1])
    return lo, hi


def _fewest_forbidding(lo, hi):
    """Fewest intervals ``(lo, hi)`` covering any one point of ``(0, inf)`` (open intervals).

    Each (spec, frequency) forbids disjoint intervals, so this counts the
    constraints that the best gain still violates: a graded infeasibility.
    """
    keep = hi > lo
    lo, hi = lo[keep], hi[keep]
    if lo.size == 0:
        return 0.0
    pos = np.r_[lo, hi]
    step = np.r_[np.ones(lo.size), -np.ones(hi.size)]
    order = np.lexsort((step, pos))            # at a tie, closing (-1) before opening (+1)
    pos, count = pos[order], np.cumsum(step[order])
    gaps = pos[1:] > pos[:-1]
    best = count[:-1][gaps].min() if gaps.any() else count[-1]
    if pos[0] > 0:
        best = 0.0
    if np.isfinite(pos[-1]):
        best = min(best, count[-1])
    return float(best)


@dataclass(frozen=True)
class ControllerDesign:
    """An automatically designed controller, verified by the full checker.

    Parameters
    ----------
    structure : qft.controller.Structure
        The searched element structure.
    free_values : tuple of float
        Values of its free parameters, in ``structure.free`` order (rad/s
        for frequencies, ratios for dampings).
    gain : float
        The solved ``auto`` gain (controller units).
    expression : qft.expr.Expression
        The ideal controller.
    realized : qft.expr.Expression
        The controller with the realization roll-off.
    hf_gain : float
        ``lim s^r C(s)`` of the realized controller, ``s -> inf``.
    relative_degree : int
        ``r``, the realized controller's relative degree.
    report : qft.report.Report
        The full check of the realized controller.
    evaluations : int
        Shapes evaluated by the search.
    elapsed_s : float
        Search time in s.
    mode : str
        ``"dense"`` or ``"design frequencies only"``.
    margin_db : float
        The gain margin in dB kept inside the admissible piece.
    posing : str
        ``design-frequencies``, ``stability-dense`` or ``dense``: where the
        bounds were enforced.
    spec_margin_db : float
        The weight margin (dB every weight but tracking was lowered by).
    cut_by_budget : bool
        The time budget stopped the search before it converged (the result
        may then differ from run to run).
    starts : int
        Starting shapes evaluated (classical constructions and low-discrepancy points).
    """

    structure: Structure
    free_values: tuple
    gain: float
    expression: Expression            # ideal controller
    realized: Expression
    hf_gain: float
    relative_degree: int
    report: Report
    evaluations: int
    elapsed_s: float
    mode: str
    margin_db: float
    posing: str = "dense"
    spec_margin_db: float = 0.2
    cut_by_budget: bool = False
    starts: int = 0

    def to_yaml(self) -> list[dict]:
        """The designed controller as a spec element list (the ``controller`` key).

        Returns
        -------
        list of dict
            The structure with its free values and gain filled in.
        """
        return self.structure.instantiate(self.free_values, self.gain).to_yaml()


def _realized(pre, shape_expr):
    """``[realized shape, its rational form or None]`` of ``shape_expr``, built once per shape and search."""
    hit = pre.memo.get(shape_expr.text)
    if hit is None:
        if len(pre.memo) > 20_000:
            pre.memo.clear()
        hit = pre.memo[shape_expr.text] = [_realize(pre.realization, shape_expr), None]
    return hit


def _realized_rational(pre, shape_expr):
    hit = _realized(pre, shape_expr)
    if hit[1] is None:
        hit[1] = hit[0].rational()
    return hit[1]


def _solve_gain(pre, problem, shape_expr, margin_db, coverage=None, pieces_out=None, depth=None, forbidden=None):
    pieces = admissible_gains(problem, shape_expr, margin_db, _pre=pre, coverage=coverage, depth=depth,
                              forbidden=forbidden)
    if pieces_out is not None:
        pieces_out.extend(pieces)
    real = _realized_rational(pre, shape_expr)
    for a, b in pieces[:6]:
        k = a if a > 0 else None
        if k is None:
            continue
        if pre.stable(k * real.num, real.den):
            return k
        # the stabilizing set may start inside the piece: try its geometric middle
        if np.isfinite(b):
            mid = math.sqrt(a * b)
            if pre.stable(mid * real.num, real.den):
                return mid
    return None


#: The posings of ``qft design --auto``: where the bounds are enforced (QFTbx calls
#: ``stability-dense`` its "extended" posing).
POSINGS = ("design-frequencies", "stability-dense", "dense")


class _BudgetSpentError(Exception):
    """Raised inside an objective when the search's share of the time budget is spent."""


def default_tracking_share(design, posing_name):
    """The share (in dB) of the tracking corridor the loop's spread may use when none is asked.

    0.8 when a prefilter will be designed (room for a low-order prefilter), else 0.97 in the dense posing
    (the loop's spread is judged on the checker's dense grid: 3 % of the corridor is kept as a margin, as
    the weight margin does for the other specs) and 1 in the others.
    """
    designs_prefilter = bool(design.prefilter_synthesis or (design.prefilter_structure is not None
                                                            and not design.prefilter_structure.is_fixed))
    return 0.8 if designs_prefilter else (0.97 if posing_name == "dense" else 1.0)


def _posing_of(posing, dense, dense_tracking):
    """``(posing name, dense, dense_tracking, dense_types)`` from the posing or the legacy flags."""
    if posing is None:
        if not dense:
            return "design-frequencies", False, False, None
        return ("dense", True, True, None) if dense_tracking else \
            ("dense (tracking at the design frequencies)", True, False, None)
    if posing not in POSINGS:
        raise ShapingError(f"posing: expected one of {', '.join(POSINGS)}, got {posing!r}")
    if posing == "design-frequencies":
        return posing, False, False, None
    if posing == "stability-dense":
        return posing, True, False, {"stability"}
    return posing, True, True, None


def _violation_db(pre, shape_expr, ks):
    """Worst bound violation in dB (``20 log10(value / W)``, > 0 = violated) for each gain of ``ks``.

    Every enforced (spec, frequency) of the posing, the worst plant (for
    tracking, the spread ``max|T| / min|T|`` against ``|TU|/|TL|``), at
    ``k * shape``; returns ``(worst (n_k,), where)``, ``where[i]`` the
    ``(spec label, omega)`` of the worst point of gain ``ks[i]``.
    """
    from .spectypes import SPEC_TABLE

    shape = _realized(pre, shape_expr)[0]
    ks = np.asarray(ks, dtype=float)
    worst = np.full(ks.size, -np.inf)
    where: list = [None] * ks.size
    for gi, (spec, omega, P, W, _) in enumerate(pre.groups):
        cols = pre.guide_columns(gi)
        P, omega, W = pre.guide_plants(gi)[:, cols], omega[cols], W[cols]
        g = shape.freqresp(omega)
        step = max(1, int(2e6 // max(1, P.size)))          # memory: gains per chunk
        for i0 in range(0, ks.size, step):
            k = ks[i0:i0 + step]
            C = k[:, None, None] * g[None, None, :]
            with np.errstate(all="ignore"):
                if spec.type == "tracking":
                    L = C * P[None]
                    T = np.abs(L / (1 + L))
                    val = T.max(axis=1) / T.min(axis=1)
                else:
                    value = SPEC_TABLE[spec.type].value
                    assert value is not None
                    val = value(P[None], C).max(axis=1)
                v = 20 * np.log10(val / W[None, :])
            v = np.where(np.isfinite(v), v, 400.0)          # a singular closed loop: far from admissible
            j = np.argmax(v, axis=1)
            vm = v[np.arange(k.size), j]
            better = vm > worst[i0:i0 + step]
            for n in np.flatnonzero(better):
                where[i0 + n] = (spec.label, float(omega[j[n]]))
            worst[i0:i0 + step] = np.maximum(worst[i0:i0 + step], vm)
    return worst, where


def infeasibility_db(pre, shape_expr, gain_range=None):
    """Graded infeasibility of a shape: ``min over k`` of the worst bound violation, in dB.

    The gain ``k`` is scanned on a log grid around the gains putting
    ``|L0| = 1`` at the enforced frequencies (two decades beyond either
    end), within ``gain_range``, then refined by golden-section search
    around the best grid gain.  0 or less: some gain meets every enforced
    bound (stability is not judged here).  A guide for the search: it is
    evaluated on the template hulls' plants (:meth:`_Problem.guide_plants`)
    and at most 64 frequencies per spec (the design frequencies kept).

    Returns
    -------
    violation_db : float
        The least worst violation over ``k`` (dB of the spec's quantity).
    k : float
        The gain reaching it.
    where : tuple
        ``(spec label, omega in rad/s)`` of that gain's worst point.
    """
    if gain_range is None:
        gain_range = _shape_gain_range(pre, shape_expr) or (0.0, math.inf)
    shape = _realized(pre, shape_expr)[0]
    w = pre.omega_all
    with np.errstate(all="ignore"):
        unit = 1.0 / np.abs(shape.freqresp(w) * pre.problem.plant.freqresp(w)[0])
    unit = unit[np.isfinite(unit) & (unit > 0)]
    lo_k, hi_k = (float(unit.min()) / 100, float(unit.max()) * 100) if unit.size else (1e-6, 1e6)
    lo_k, hi_k = max(lo_k, gain_range[0], 1e-300), min(hi_k, gain_range[1])
    if not hi_k > lo_k:
        lo_k = hi_k = max(gain_range[0], min(gain_range[1], lo_k))
    n = 1 if hi_k == lo_k else int(min(48, max(16, 4 * math.log10(hi_k / lo_k))))
    ks = np.geomspace(lo_k, hi_k, n)
    v, where = _violation_db(pre, shape_expr, ks)
    i = int(np.argmin(v))
    best_v, best_k, best_w = float(v[i]), float(ks[i]), where[i]
    if n > 2 and best_v > 0:
        a, b = math.log(ks[max(i - 1, 0)]), math.log(ks[min(i + 1, n - 1)])
        g = (math.sqrt(5) - 1) / 2
        for _ in range(12):
            c, d = b - g * (b - a), a + g * (b - a)
            (vc, vd), wh = _violation_db(pre, shape_expr, [math.exp(c), math.exp(d)])
            for val, x, loc in ((vc, c, wh[0]), (vd, d, wh[1])):
                if val < best_v:
                    best_v, best_k, best_w = float(val), math.exp(x), loc
            if vc < vd:
                b = d
            else:
                a = c
    return best_v, best_k, best_w


def _stabilizing_pieces(pre, real, pieces, margin_db):
    """The least gain of ``pieces`` that stabilizes every plant, from the exact crossing gains."""
    from .guidance import _crossing_gains

    rows = np.arange(pre.Np.shape[0])
    if rows.size > 16:
        # the crossing gains of the nominal and 15 spread plants place the candidates; every candidate
        # is then tested on every plant (pre.stable), so nothing unstable is returned
        rows = np.unique(np.r_[0, np.linspace(0, rows.size - 1, 15).astype(int)])
    nums = [np.polymul(real.num, pre.Np[i]) for i in rows]
    dens = [np.polymul(real.den, pre.Dp[i]) for i in rows]
    cuts = np.unique(np.concatenate([_crossing_gains(n, d) for n, d in zip(nums, dens)] + [np.zeros(0)]))
    cuts = cuts[np.isfinite(cuts) & (cuts > 0)]
    edges = np.r_[0.0, cuts, math.inf]
    f = 10 ** (max(margin_db, 0.01) / 20)
    tests = 0
    for a, b in pieces:
        for s0, s1 in zip(edges[:-1], edges[1:]):
            lo, hi = max(a, s0), min(b, s1)
            if not hi > lo or lo <= 0:
                continue
            k = lo if s0 < a else lo * f
            if not k < hi:
                k = math.sqrt(lo * hi) if math.isfinite(hi) else 2 * lo
            # the subset's segment is stable for the subset only if its middle is: test that first
            mid = math.sqrt(lo * hi) if math.isfinite(hi) else 2 * lo
            if rows.size < pre.Np.shape[0] and not pre._stable_rows(mid * real.num, real.den, rows):
                continue
            tests += 1
            if pre.stable(k * real.num, real.den):
                return k
            if tests >= 8:
                return None
    return None


#: Grades of shapes without an admissible stabilizing gain (all above 1e3, below :data:`OVER_BUDGET`): a shape
#: some gain of which stabilizes the search's plants is graded ``1e3 +`` its depth over those gains (dB);
#: a shape no gain of which stabilizes them ``1e3 + UNSTABILIZABLE +`` its depth over every gain ``+`` a graded
#: instability in [0, 1].
UNSTABILIZABLE = 1.0


def _grade_unsolved(p, shape, pieces, forbidden, m, hf_of):
    """The objective of a shape whose quick gain solve found no admissible stabilizing gain.

    The exact stabilizing gains of the search's plants (:func:`qft.shaping_grade.stabilizing_set`,
    the nominal and 15 spread ones) first: an admissible piece meeting them gives candidate gains tested on every
    plant (the least that stabilizes them all is the shape's gain: ``log10`` of its high-frequency
    gain is returned).  Otherwise the shape is graded ``1e3 +`` the least depth (dB) of a stabilizing
    gain inside the forbidden intervals (:func:`qft.shaping_grade.depth_over_db`): continuous,
    never flat, and it does not reward shapes whose near-admissible gains destabilize the loop (when
    some (spec, frequency) forbids every gain, :func:`infeasibility_db` over the stabilizing gains'
    span instead).  With no stabilizing gain at all: ``1e3 +`` :data:`UNSTABILIZABLE` ``+`` the depth
    over every gain (:func:`_forbidden_depth_db`) ``+`` the least instability
    (:meth:`_Problem.instability`, in [0, 1]) over a few gains.
    """
    from .shaping_grade import depth_over_db, least_stabilizing, stabilizing_set

    real = _realized_rational(p, shape)
    allowed = stabilizing_set(p.Np, p.Dp, real.num, real.den, n_rows=16) if p.Np.shape[0] else [(0.0, math.inf)]
    if allowed and pieces:
        for n, k in enumerate(least_stabilizing(pieces, allowed, m)):
            if n >= 8:
                break
            if p.stable(k * real.num, real.den):
                return math.log10(hf_of(shape, k))
    if allowed:
        d_s, k_s = depth_over_db(forbidden[0], forbidden[1], allowed)
        if math.isfinite(d_s):
            # 0 here: an admissible gain stabilizes the sampled plants but not every plant
            return 1e3 + max(d_s, 0.01)
        # some (spec, frequency) forbids every gain: the sampled closed-loop measure, over the
        # stabilizing gains' span
        rng = _shape_gain_range(p, shape) or (0.0, math.inf)
        rng = (max(rng[0], allowed[0][0]), min(rng[1], allowed[-1][1]))
        if rng[1] > rng[0]:
            v, _, _ = infeasibility_db(p, shape, rng)
            return 1e3 + (v if v > 0 else 0.5)
    # no gain stabilizes the plants (or one (spec, frequency) forbids every stabilizing gain): graded by the
    # bounds over every gain, behind every shape some gain of which stabilizes, plus how unstable it is
    d_all = _forbidden_depth_db(forbidden[0], forbidden[1])
    if not math.isfinite(d_all):
        v, _, _ = infeasibility_db(p, shape)
        d_all = v if v > 0 else 0.5
    gains = [10.0 ** e for e in range(-4, 7, 2)]
    worst = min((p.instability(g * real.num, real.den) for g in gains), default=1.0)
    return 1e3 + UNSTABILIZABLE + d_all + worst


#: Decades of high-frequency gain charged per dB that a closed admissible window below a shape's gain is from
#: opening (:func:`_window_surrogate`).
WINDOW_DB_WEIGHT = 1.0


def _window_surrogate(p, shape, k1, forbidden, hf_of, weight=WINDOW_DB_WEIGHT):
    """A lower objective for a shape whose admissible gain ``k1`` sits above a nearly open window.

    QFT optima often sit on admissible gain windows a thousandth of a dB wide, on a thin ridge of the
    shape space: off the ridge the window closes and the least admissible gain jumps to the next piece,
    so the objective is discontinuous there and a search never finds the ridge.  Below ``k1`` every gain
    is forbidden; the depth (dB) of the bottom of the envelope's lowest valley below ``k1``, over the
    gains that stabilize the search's plants (:func:`qft.shaping_grade.nearest_window_below`), is how
    far that window is from opening.  Returns ``log10(hf(k_w)) + weight * depth`` (inf when there is
    no such gain): continuous where the window closes (the depth goes to 0 as the window's own value
    is reached), so the search can follow the ridge.  A guide only: candidates are ranked and verified
    by their true gains.
    """
    from .shaping_grade import nearest_window_below, stabilizing_set

    real = _realized_rational(p, shape)
    allowed = stabilizing_set(p.Np, p.Dp, real.num, real.den, n_rows=16) if p.Np.shape[0] else [(0.0, math.inf)]
    below = [(a, min(b, k1)) for a, b in allowed if a < k1]
    if not below:
        return math.inf
    d, kw = nearest_window_below(forbidden[0], forbidden[1], below, k1)
    if not (0 < d < math.inf) or not kw > 0:
        return math.inf
    return math.log10(hf_of(shape, kw)) + weight * d


def _grade_unsolved_any_gain(p, shape, pieces, forbidden, m, hf_of):
    """The objective of a shape without a quick admissible stabilizing gain, graded over every gain.

    The least stabilizing gain of the admissible pieces from the exact crossing gains
    (:func:`_stabilizing_pieces`) first; else ``1e3 +`` the forbidden depth over every gain
    (:func:`_forbidden_depth_db`) when no gain is admissible, ``1e3 + 0.5 + 0.5 x`` the least instability
    of the admissible gains when some are but none stabilizes, and :func:`infeasibility_db` when one
    (spec, frequency) forbids every gain.
    """
    real = _realized_rational(p, shape)
    if pieces:
        k = _stabilizing_pieces(p, real, pieces, m)
        if k is not None:
            return math.log10(hf_of(shape, k))
        gains = [a * 10 ** (m / 20) for a, _ in pieces[:3] if a > 0] + \
            [math.sqrt(a * b) for a, b in pieces[:3] if a > 0 and math.isfinite(b)] + \
            [2 * a for a, b in pieces[:1] if a > 0 and not math.isfinite(b)]
        worst = min((p.instability(g * real.num, real.den) for g in gains), default=1.0)
        return 1e3 + 0.5 + 0.5 * worst
    d = _forbidden_depth_db(forbidden[0], forbidden[1])
    if 0 < d < math.inf:
        return 1e3 + d
    v, _, _ = infeasibility_db(p, shape)
    return 1e3 + (v if v > 0 else 0.5)


def _corner_kind(kind, field):
    """How a classical construction places a field: ``zero``, ``pole``, ``zeta``, or a PID term."""
    if (kind, field) in {("real_zero", "w"), ("lead_lag", "zero"), ("complex_zero", "wn"), ("notch", "wn")}:
        return "zero"
    if (kind, field) in {("real_pole", "w"), ("lead_lag", "pole"), ("complex_pole", "wn")}:
        return "pole"
    if field.startswith("zeta"):
        return field
    return f"{kind}.{field}"


def classical_starts(structure, omegas, ratios=(3.0, 10.0, 30.0)) -> list[np.ndarray]:
    """Starting points (log10 of the free values) from classical loop-shaping constructions.

    For each candidate crossover ``wc`` (the design frequencies and their
    geometric midpoints) and each ratio ``a``: a lead (zeros at
    ``wc/sqrt(a)``, poles at ``wc sqrt(a)``), a lag (poles a further factor
    ``a`` below the zeros), and PID/PIDD^2 terms from the crossover
    (``ki = kp wc/5``, ``kd = kp/wc``); several zeros or poles are spread
    by factors of 3 around their place, and also placed together (optima of
    two-pole structures often have nearly coincident poles); dampings at 0.7 (a notch's zero
    damping 0.1); every value is clipped to its range.
    """
    free = structure.free
    if not free:
        return []
    lo = np.array([math.log10(f.lo) for _, _, f in free])
    hi = np.array([math.log10(f.hi) for _, _, f in free])
    kinds = []
    for i, j, _ in free:
        e = structure.elements[i]
        from .controller import ELEMENTS

        kinds.append(_corner_kind(e.kind, ELEMENTS[e.kind][j]))
    nz, npl = kinds.count("zero"), kinds.count("pole")
    w = np.sort(np.asarray(omegas, dtype=float))
    cands = np.unique(np.r_[w, np.sqrt(w[1:] * w[:-1])])
    out = []
    for wc in cands:
        for a in ratios:
            for variant, spread in (("lead", 3.0), ("lag", 3.0), ("lead", 1.0), ("lag", 1.0)):
                if spread == 1.0 and nz < 2 and npl < 2:
                    continue                   # coincident corners: only with several zeros or poles
                x, iz, ip = [], 0, 0
                for kd in kinds:
                    if kd == "zero":
                        v = wc / math.sqrt(a) * spread ** (-(iz - (nz - 1) / 2))
                        iz += 1
                    elif kd == "pole":
                        base = wc * math.sqrt(a) if variant == "lead" else wc / (a * math.sqrt(a))
                        v = base * spread ** (ip - (npl - 1) / 2)
                        ip += 1
                    elif kd == "zeta_zero":
                        v = 0.1
                    elif kd.startswith("zeta"):
                        v = 0.7
                    elif kd in ("pid.ki",):
                        v = wc / 5
                    elif kd in ("pid.kd", "pidd2.k2"):
                        v = 1 / wc if kd == "pid.kd" else 1 / wc ** 2
                    elif kd == "pidd2.k0":
                        v = wc / 4
                    elif kd == "pidd2.ki":
                        v = wc ** 2 / 40
                    else:
                        v = 1.0
                    x.append(math.log10(v))
                out.append(np.clip(np.array(x), lo, hi))
    uniq: dict = {}
    for x in out:
        uniq.setdefault(tuple(np.round(x, 9)), x)
    return list(uniq.values())


#: A full check (with the whole-axis certificate) against the dense-grid check alone: about 1.7-2.2 on the
#: pitch problem and the 625-plant literature problems; the samples are timed without the whole-axis step,
#: whose cost on a subset of plants can be far from its cost on the family.
WHOLE_AXIS_FACTOR = 2.2


def _check_time_estimate(problem, structure, design, points, sizes=(16, 64), cap_s=math.inf, controller=None):
    """Seconds one full check of a loop of this structure should take.

    A warm-up check of two plants (it pays the one-off imports and caches, which
    must not be scaled), then a timed dense-grid check of the whole family when
    it has at most ``sizes[1]`` plants, else of two evenly spread samples of
    ``sizes`` plants, extrapolated affinely in the plant count (the checker has
    per-frequency costs that do not grow with the family), never below the
    larger sample's time; times :data:`WHOLE_AXIS_FACTOR` for the whole-axis
    step.  Each check is abandoned after ``cap_s`` (:func:`_check_before`): the
    estimate is then ``cap_s``.  A guide for the reserve: the verification's
    checks are themselves abandoned at the hard deadline.  ``controller``
    (the ideal controller, an expression) is the loop timed; default the
    structure at the geometric middles of its ranges and unit gain.
    """
    from dataclasses import replace

    n = problem.plant.n_plants
    free = structure.free
    try:
        mid = controller if controller is not None else \
            structure.expression(tuple(math.sqrt(f.lo * f.hi) for _, _, f in free), 1.0) if free else \
            structure.expression((), 1.0)
        loop = ContinuousLoop(_realize(design.realization, mid))

        def timed(m):
            rows = np.unique(np.r_[0, np.linspace(0, n - 1, min(n, m)).astype(int)])
            sub = replace(problem, plant=problem.plant.select(rows)) if rows.size < n else problem
            t = time.perf_counter()
            done = _check_before(sub, loop, points, t + cap_s, whole_axis=False)
            elapsed = time.perf_counter() - t
            return (elapsed if done is not None else math.inf), rows.size

        t_w, n_w = timed(2)
        if not math.isfinite(t_w):
            return cap_s
        if n <= sizes[1]:
            t_n, _ = timed(n)
            return WHOLE_AXIS_FACTOR * t_n if math.isfinite(t_n) else cap_s
        (t_a, n_a) = timed(sizes[0])
        (t_b, n_b) = timed(sizes[1])
        if not math.isfinite(t_a) or not math.isfinite(t_b):
            return cap_s
        slope = max(0.0, (t_b - t_a) / max(1, n_b - n_a), 0.25 * t_b / n_b)
        return WHOLE_AXIS_FACTOR * max(t_b, t_b + slope * (n - n_b))
    except (QFTError, ValueError, ArithmeticError):
        return 0.0


def _check_before(problem, loop, points, deadline, whole_axis=True):
    """``check_design(problem, loop, points, whole_axis)``, abandoned at ``deadline`` (``time.perf_counter()``).

    Where ``os.fork`` is available (Linux, and ``QFT_JOBS`` is not 1) the check runs in a forked
    child (:func:`qft.forkjobs.call_before`) that the parent kills when the deadline passes
    (None is returned).  Elsewhere, or when the child fails for any other reason, the check runs
    in this process, uninterruptibly.  The report is the same either way (the child computes it
    from the same inherited data).
    """
    from .forkjobs import call_before

    return call_before(lambda: check_design(problem, loop, points, whole_axis=whole_axis), deadline)


def _low_discrepancy(d, n, seed):
    """``n`` points of ``[0, 1)^d``: the R_d (generalized golden ratio) sequence with a seeded random shift.

    Used instead of scipy's Sobol generator, whose module (scipy.stats) takes seconds to import.
    """
    phi = 2.0
    for _ in range(40):
        phi = (1 + phi) ** (1 / (d + 1))
    alpha = (1 / phi) ** np.arange(1, d + 1)
    shift = np.random.default_rng(seed).random(d)
    return (shift[None, :] + np.arange(1, n + 1)[:, None] * alpha[None, :]) % 1.0


def design_controller(problem: Problem, design: Design, structure: Structure | None = None, time_budget_s: float = 30.0,
                      seed: int = 0, margin_db: float = 0.05, dense: bool = True,
                      dense_tracking: bool = True, spec_margin_db: float = 0.2,
                      maxiter: int = 60, popsize: int = 12, progress: Callable[[float], Any] | None = None,
                      points: int = 1000, tracking_share: float | None = None,
                      posing: str | None = None, starts: list | None = None, extra_omega: dict | None = None,
                      failures: list | None = None, coarse: bool | None = None,
                      best_shapes: list | None = None, dense_points: int = 300,
                      window_weight: float | None = None) -> ControllerDesign:
    """Search the structure's free parameters for the least high-frequency gain.

    ``margin_db`` keeps the gain that far (dB of |L0|) inside its admissible
    piece; ``spec_margin_db`` lowers every weight but tracking by that much,
    so that the closed loops keep a margin (for a sampled implementation's
    hold and delay, and between grid points).

    The search: every shape gets its exact least admissible stabilizing gain
    (:func:`admissible_gains`, the exact crossing gains when the quick
    stability test fails).  A shape with none is graded, never by a flat
    penalty: by the depth over every gain (:func:`_grade_unsolved_any_gain`),
    and, when no starting shape is feasible, until some shape is, by the
    least depth (dB) of a gain that stabilizes the search's plants inside the
    forbidden gain intervals (:func:`_grade_unsolved`: shapes whose
    near-admissible gains destabilize the loop are not rewarded).  A feasible shape whose admissible
    window below its gain is closed by a few hundredths of a dB is ranked by
    :func:`_window_surrogate` (QFT optima often sit on windows 0.001 dB wide,
    on thin ridges of the shape space), its true gain kept for the
    candidates.  Starting shapes are classical
    constructions (:func:`classical_starts`) and low-discrepancy points; differential
    evolution starts from the best of them; then Nelder-Mead on the
    log-parameters refines the best distinct shapes, with continuation
    (margins relaxed to 0 until the shape is feasible, then the asked
    margins).  The time budget covers search and verification.  A family of
    more than :data:`qft.shaping_cuts.COARSE_MIN_PLANTS` plants is searched
    coarse-to-fine (:func:`qft.shaping_cuts.design_coarse_to_fine`).

    Returns a :class:`ControllerDesign` whose controller passes
    :func:`qft.check.check_design` in the posing's sense, or raises
    :class:`qft.errors.DesignNotFoundError` saying how long the search ran
    and what the best shape misses (spec, omega, dB).  Deterministic for a
    given ``seed`` unless the time budget cuts the search short (then
    ``cut_by_budget`` is set).

    Parameters
    ----------
    problem : qft.spec.Problem
        Plant set, design frequencies (rad/s) and specs.
    design : qft.loop.Design
        Supplies the realization and, by default, the structure (and tells
        whether a prefilter will be designed).
    structure : qft.controller.Structure, optional
        Elements with an ``auto`` gain and free parameters; default
        ``design.controller_structure``.
    time_budget_s : float
        Time budget in s for search and verification.
    seed : int
        Seed of the low-discrepancy starts and the differential evolution.
    margin_db : float
        Gain margin in dB kept inside the admissible piece (raised by up to
        0.4 dB when the full check fails).
    dense : bool
        Enforce the bounds on a dense grid as well as at the design
        frequencies (ignored when ``posing`` is given).
    dense_tracking : bool
        In dense mode, enforce tracking over the design band as well.
    spec_margin_db : float
        dB by which every weight but tracking is lowered.
    maxiter, popsize : int
        Differential-evolution iterations and population size factor.
    progress : callable, optional
        Called with the fraction done, in [0, 1].
    points : int
        Dense-grid points of the verifying check.
    tracking_share : float, optional
        Exponent applied to the tracking ratio ``|TU|/|TL|`` (its share in
        dB the loop's spread may use); default 0.8 when a prefilter will be
        designed, else 1 (0.97 in the dense posing, where the checker judges
        the spread on its dense grid).
    posing : str, optional
        One of :data:`POSINGS`: ``design-frequencies`` (every bound at the
        design frequencies only), ``stability-dense`` (the stability bound
        also on the dense grid, the others at the design frequencies: QFTbx's
        "extended" posing), ``dense`` (every spec densely, tracking over the
        design band).

    Returns
    -------
    ControllerDesign
        The cheapest verified design found.

    Raises
    ------
    ShapingError
        When the structure has no ``auto`` gain.
    qft.errors.DesignNotFoundError
        When the search ends without a design that passes the check.

    Example
    -------
    A static plant ``P = 1`` with ``|1/(1 + L)| <= 0.5`` needs ``k >= 1``:

    >>> import numpy as np
    >>> from qft.controller import Element, Structure
    >>> from qft.expr import Expression
    >>> from qft.plant import Plant
    >>> from qft.spec import Problem, Spec
    >>> p = Problem("static", Plant.from_parameters(Expression.parse("1"), []), np.array([1.0]),
    ...             (Spec("output_disturbance", "od", weight=Expression.parse("0.5")),))
    >>> st = Structure((Element("gain", ("auto",)),))
    >>> d = design_controller(p, Design(controller_structure=st), margin_db=0.0, spec_margin_db=0.0)
    >>> d.gain, d.to_yaml(), d.report.passed
    (1.0, [{'gain': 1.0}], True)
    """
    t0 = time.perf_counter()            # the budget counts everything from here, scipy's import included
    from scipy.optimize import differential_evolution, minimize

    structure = structure or design.controller_structure
    if structure is None or not structure.auto_gain:
        raise ShapingError("controller: automatic design needs a controller given as elements with "
                           "'gain: auto' (and free parameters {free: [lo, hi]})")
    posing_name, dense, dense_tracking, dense_types = _posing_of(posing, dense, dense_tracking)
    free = structure.free
    window_weight = WINDOW_DB_WEIGHT if window_weight is None else float(window_weight)
    from .shaping_cuts import COARSE_MIN_PLANTS, design_coarse_to_fine

    if coarse is None:
        coarse = problem.plant.n_plants > COARSE_MIN_PLANTS and not problem.plant.has_measured
    if coarse and free and posing_name in POSINGS:
        return design_coarse_to_fine(problem, design, structure, time_budget_s=time_budget_s, seed=seed,
                                     margin_db=margin_db, spec_margin_db=spec_margin_db, progress=progress,
                                     points=points, tracking_share=tracking_share, posing=posing_name, t0=t0,
                                     maxiter=maxiter, popsize=popsize)
    if tracking_share is None:
        tracking_share = default_tracking_share(design, posing_name)

    def make_pre(m_spec, dense=dense, dense_tracking=dense_tracking, dense_types=dense_types):
        pre = _Problem(problem, dense, dense_points=dense_points, tracking_share=tracking_share,
                       dense_tracking=dense_tracking, spec_margin_db=m_spec, realization=design.realization,
                       dense_types=dense_types, extra_omega=extra_omega)
        if structure.gain_range != (0.0, math.inf):
            pre.gain_range = structure.gain_range
        if structure.hf_gain_range != (0.0, math.inf):
            pre.hf_range = structure.hf_gain_range
        return pre

    pre_full = make_pre(spec_margin_db)
    pre = pre_full.light() if free else pre_full        # the search's copy; candidates verified on pre_full
    relax = margin_db > 0 or spec_margin_db > 0
    pre_relaxed = make_pre(0.0).light() if relax and free else pre
    if relax and free:
        pre_relaxed.memo = pre.memo         # the same realized shapes
    # continuation over the posings: the design-frequencies problem (margins 0) is far cheaper per shape
    # and its feasible region is larger; its best shapes start the denser posing's search
    stages = []
    if free and dense:
        stages.append(make_pre(0.0, False, False, None).light())
        if posing_name == "dense":
            stages.append(make_pre(0.0, True, False, {"stability"}).light())
        for st_pre in stages:
            st_pre.memo = pre.memo
    bounds = [(math.log10(f.lo), math.log10(f.hi)) for _, _, f in free]
    lo_b, hi_b = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
    count = [0]
    cut = [False]
    caches: dict[int, dict] = {id(pre): {}, id(pre_relaxed): {}}
    for st_pre in stages:
        caches[id(st_pre)] = {}
    best_infeasible: list = [math.inf, None]         # least violation seen, and its shape
    feasible_seen: dict = {}                         # id(stage) -> a shape with an admissible stabilizing gain seen
    stab_grade = [False]                             # set when no start is feasible (see evaluate)
    true_vals: dict = {id(p): {} for p in [pre, pre_relaxed, *stages]}   # key -> true value where a surrogate ranks it

    # the verification's share of the budget: a fifth (the first candidate's screen and full check, and
    # the explanation's check when nothing passes); later candidates are verified only while a check
    # as long as the first one still fits
    check_s = _check_time_estimate(problem, structure, design, points, cap_s=0.08 * time_budget_s)
    # the first candidate's check (one full check; a screen without the whole-axis step in the
    # design-frequencies posing), with slack for the estimate's error; the verification is abandoned at
    # the hard deadline (the budget plus most of the allowed overrun, max(2 %, 0.5 s))
    def reserve_of(c_s):
        return min(0.6 * time_budget_s, max(0.05 * time_budget_s, (2.0 if dense else 1.2) * c_s + 0.3))

    search_end = t0 + time_budget_s - reserve_of(check_s)
    # the estimate above times a loop of mid-range values, often unstable (whose check can be several times
    # slower than a candidate's); it is measured again once, on the first feasible shape at its gain
    timed_again = [not free]
    hard_deadline = t0 + time_budget_s + max(0.02 * time_budget_s, 0.5) - 0.05

    def clip(x):
        return np.clip(np.asarray(x, dtype=float), lo_b, hi_b)

    def shape_of(x):
        return structure.expression(tuple(10 ** clip(x)), 1.0)

    def hf_of(shape, k):
        real = _realized_rational(pre, shape)           # lim s^r C(s) of the realized shape
        return k * abs(float(real.num[0] / real.den[0]))

    def evaluate(x, p=pre, strict=True):
        """log10 of the least verified-admissible hf gain, or 1e3 + the graded infeasibility in dB."""
        nonlocal search_end, check_s
        x = clip(x)
        key = tuple(np.round(x, 12))
        cache = caches[id(p)]
        if key in cache:
            return cache[key]
        if time.perf_counter() > search_end:
            cut[0] = True
            raise _BudgetSpentError
        count[0] += 1
        shape = shape_of(x)
        m = margin_db if p is pre else 0.0
        pieces: list = []
        forb: list = []
        k = _solve_gain(p, problem, shape, m, pieces_out=pieces, forbidden=forb)
        if k is not None:
            val = math.log10(hf_of(shape, k))
            if window_weight > 0:
                # a closed admissible window below the shape's gain, nearly open: the search is drawn to it
                # (the true value is kept for the candidates' ranking)
                sv = _window_surrogate(p, shape, k, forb[0], hf_of, window_weight)
                if sv < val:
                    true_vals[id(p)][key] = val
                    val = sv
        elif feasible_seen.get(id(p)) or not stab_grade[0]:
            # a feasible shape is known, or the starts are being graded: the cheaper grade over every gain
            # (what the search was tuned with on problems with feasible starts)
            val = _grade_unsolved_any_gain(p, shape, pieces, forb[0], m, hf_of)
        else:
            # no start was feasible and no shape since: the grade over the stabilizing gains (it does not
            # reward shapes whose near-admissible gains destabilize the loop)
            val = _grade_unsolved(p, shape, pieces, forb[0], m, hf_of)
        if val < 1e3:
            feasible_seen[id(p)] = True
            if not timed_again[0] and k is not None:
                timed_again[0] = True
                c_new = _check_time_estimate(problem, structure, design, points, cap_s=0.08 * time_budget_s,
                                             controller=structure.expression(tuple(10 ** x), k))
                if c_new > 0:
                    check_s = c_new
                    search_end = t0 + time_budget_s - reserve_of(check_s)
        if val >= 1e3 and p is pre and val < best_infeasible[0]:
            best_infeasible[0], best_infeasible[1] = val, x
        cache[key] = val
        return val


    def safe(fun):
        def f(x):
            try:
                return fun(x)
            except _BudgetSpentError:
                return OVER_BUDGET
        return f

    def left():
        return search_end - time.perf_counter()

    def report_progress():
        if progress:
            progress(min(1.0, (time.perf_counter() - t0) / time_budget_s))

    n_starts = 0
    if free:
        d = len(free)
        warm = [clip(x) for x in (starts or [])]
        starts = warm + classical_starts(structure, problem.frequencies)
        n_sobol = max(16, 8 * d)
        sob = _low_discrepancy(d, 1 << max(4, math.ceil(math.log2(n_sobol))), seed)
        starts += [lo_b + u * (hi_b - lo_b) for u in sob]
        scored = []
        # the starts on the target posing first (a share of the time when a continuation could follow)
        cap_end = time.perf_counter() + (0.3 * max(0.0, left()) if stages else math.inf)
        try:
            for x in starts:
                if time.perf_counter() > cap_end:
                    break
                scored.append((evaluate(x), tuple(clip(x))))
                n_starts += 1
        except _BudgetSpentError:
            pass
        rest = starts[n_starts:]
        if scored and not any(v < 1e3 for v, _ in scored):
            # no start has an admissible stabilizing gain: from now on the shapes without one are graded over
            # the stabilizing gains; the starts are graded again when the search returns to them
            stab_grade[0] = True
            caches[id(pre)] = {}
        if stages and left() > 0 and not any(v < 1e3 for v, _ in scored):
            # no start meets the target's bounds: continuation from the cheaper posings
            cont = _continuation_starts(stages, starts, evaluate, caches, bounds, clip, left, seed, popsize,
                                        maxiter, minimize, differential_evolution)
            # its last step: from the denser stage's best shapes to the target posing (relaxed margins first
            # when the shape does not meet them yet)
            step_end = time.perf_counter() + 0.45 * max(0.0, left())
            reached = []
            for x in cont[:2]:
                if time.perf_counter() > step_end:
                    break
                try:
                    if evaluate(x) >= 1e3 and relax:
                        x, _ = _local(lambda z: evaluate(z, pre_relaxed), clip(x), bounds, minimize, 30 * d, step_end)
                    xs, fs = _local(evaluate, clip(x), bounds, minimize, 40 * d, step_end)
                    if fs < 1e3:
                        reached.append(clip(xs))
                except _BudgetSpentError:
                    break
            rest = reached + cont + rest
        try:
            for x in rest:
                scored.append((evaluate(x), tuple(clip(x))))
                n_starts += 1
        except _BudgetSpentError:
            pass
        report_progress()
        scored.sort()
        res_x = np.array(scored[0][1]) if scored else (lo_b + hi_b) / 2
        res_f = scored[0][0] if scored else OVER_BUDGET

        n_pop = max(5, popsize * d)
        rounds = 3
        for rnd in range(rounds):
            if left() <= 0:
                cut[0] = True
                break
            # differential evolution from the best distinct shapes so far (population popsize * d),
            # the rest of the population fresh low-discrepancy points; a new seed per round
            ranked = sorted(((v, k) for k, v in caches[id(pre)].items()), key=lambda t: t[0])
            pool: list = []
            for _, k in ranked:
                if all(np.max(np.abs(np.array(k) - q)) > 0.05 for q in pool):
                    pool.append(np.array(k))
                if len(pool) >= n_pop // 2 if rnd else len(pool) >= n_pop:
                    break
            fresh = _low_discrepancy(d, max(1, n_pop - len(pool)), seed + 1000 * (rnd + 1))
            pool += [lo_b + u * (hi_b - lo_b) for u in fresh[:max(0, n_pop - len(pool))]]
            init = np.array(pool[:n_pop])
            if init.shape[0] < 5:
                init = np.r_[init, [lo_b + u * (hi_b - lo_b) for u in sob[:5 - init.shape[0]]]]
            de_end = time.perf_counter() + 0.6 * max(0.0, left()) / (rounds - rnd)

            def callback(xk, convergence=0.0, de_end=de_end):
                report_progress()
                if time.perf_counter() > de_end:
                    cut[0] = True
                    return True
                return False

            res = differential_evolution(safe(evaluate), bounds, seed=seed + rnd, maxiter=maxiter, init=init,
                                         polish=False, tol=1e-4, atol=1e-6, callback=callback, updating="deferred")
            if rnd and not res.fun < res_f - 1e-6:
                break                  # a fresh round found nothing better: converged
            if res.fun < res_f:
                res_x, res_f = clip(res.x), res.fun
            # local refinement from the best distinct shapes, with continuation on the margins
            ranked = sorted(((v, k) for k, v in caches[id(pre)].items()), key=lambda t: t[0])
            seeds, seen = [np.array(res_x)], [np.round(clip(res_x), 3)]
            for _, k in ranked:
                if all(np.max(np.abs(np.array(k) - q)) > 0.15 for q in seen):
                    seeds.append(np.array(k))
                    seen.append(np.array(k))
                if len(seeds) >= 5:
                    break
            for x in seeds:
                if left() <= 0:
                    cut[0] = True
                    break
                try:
                    if evaluate(x) >= 1e3 and relax:
                        x = minimize(lambda z: evaluate(z, pre_relaxed), clip(x), method="Nelder-Mead", bounds=bounds,
                                     options={"maxfev": 200, "xatol": 1e-4, "fatol": 1e-6}).x
                    loc = minimize(evaluate, clip(x), method="Nelder-Mead", bounds=bounds,
                                   options={"maxfev": 300, "xatol": 1e-5, "fatol": 1e-7})
                    if loc.fun < res_f:
                        res_x, res_f = clip(loc.x), loc.fun
                except _BudgetSpentError:
                    break
                report_progress()
        tv = true_vals[id(pre)]
        ranked = sorted(((tv.get(k, v), k) for k, v in caches[id(pre)].items()), key=lambda t: t[0])
        if ranked and tv.get(tuple(np.round(clip(res_x), 12))) is not None:
            res_x = np.array(ranked[0][1])      # the best shape's window is closed: the best true value first
        # the best shape first, then the next best distinct ones (near the optimum the
        # admissible gain piece can be too narrow to survive a larger margin)
        candidates = [np.array(res_x)] + [np.array(k) for v, k in ranked[:60:3] if v < 1e3]
        if best_shapes is not None:
            kept: list = []
            for _, k in ranked:
                if all(np.max(np.abs(np.array(k) - q)) > 0.05 for q in kept):
                    kept.append(np.array(k))
                if len(kept) >= 8:
                    break
            best_shapes.extend(kept)
    else:
        candidates = [np.zeros(0)]
    # verify with the full checker, raising the margin if a peak slips between grid points
    best_val = min(true_vals[id(pre)].get(k, v) for k, v in caches[id(pre)].items()) if caches[id(pre)] else None
    if best_val is not None and pre is not pre_full:
        best_val += math.log10(2.0)      # the search's copy holds fewer plants: its gains can be lower
    found = verify_candidates(problem, design, structure, pre_full, [clip(x) if free else x for x in candidates],
                              margin_db, posing_name, points, t0 + time_budget_s, check_s, best_val,
                              hard_deadline=hard_deadline, failures=failures)
    if found.result is None and not found.cut and best_val is not None and best_val < 1e3:
        # every candidate's exact gain was far above the search's: verify the best few at any cost
        again = verify_candidates(problem, design, structure, pre_full,
                                  [clip(x) if free else x for x in candidates[:5]], margin_db, posing_name, points,
                                  t0 + time_budget_s, check_s, None, hard_deadline=hard_deadline,
                                  failures=failures)
        found = _Verified(again.result, again.cut, again.failed or found.failed)
    if found.cut:
        cut[0] = True
    if found.result is not None:
        x, k, m, expr, realized, report = found.result
        hf, rd = high_frequency_gain(realized)
        if progress:
            progress(1.0)
        return ControllerDesign(structure, tuple(float(v) for v in 10 ** np.asarray(x)), float(k), expr,
                                realized, hf, rd, report, count[0], time.perf_counter() - t0,
                                _mode_text(posing_name), m, posing_name, spec_margin_db, cut[0], n_starts)
    x_best = candidates[0] if candidates and (best_val is not None and best_val < 1e3) else \
        (best_infeasible[1] if best_infeasible[1] is not None else (candidates[0] if candidates else None))
    elapsed = time.perf_counter() - t0
    # the explanation on the whole family, or on the search's copy when the family is too large to explain
    # within the budget's slack
    pre_why = pre_full if problem.plant.n_plants <= LIGHT_ALL_PLANTS_MAX else pre
    msg = _why(pre_why, problem, design, x_best, shape_of if free else (lambda x: structure.expression((), 1.0)),
               points, count[0], elapsed)
    if found.failed is not None:
        k_f, rep = found.failed
        what = []
        for sp in rep.specs:
            if sp.passed:
                continue
            if sp.spread is not None and not sp.spread.passed:
                what.append(f"{sp.label} spread by {-sp.spread.margin_db:.2f} dB at {sp.spread.omega:.4g} rad/s")
            elif sp.worst.margin_db < 0:
                what.append(f"{sp.label} by {-sp.worst.margin_db:.2f} dB at {sp.worst.omega:.4g} rad/s")
            else:
                what.append(f"{sp.label} (beyond the grid: the whole-axis certificate)")
        if not rep.stability.passed:
            what.append(f"{len(rep.stability.unstable_plants)} of {rep.stability.n_plants} plants unstable")
        if what:
            msg += f"; the best candidate (gain {k_f:.4g}) fails the full check: " + ", ".join(what)
    if cut[0]:
        msg += f"; the time budget of {time_budget_s:g} s cut the search short"
    raise DesignNotFoundError(msg)


def _continuation_starts(stages, starts, evaluate, caches, bounds, clip, left, seed, popsize, maxiter, minimize,
                         differential_evolution, share=0.25):
    """Starting shapes for a dense posing from the cheaper posings of ``stages`` (least dense first).

    The first stage (the bounds at the design frequencies only, no margins) is
    searched by differential evolution from ``starts`` within ``share`` of the
    time left; its best distinct feasible shapes then go through Nelder-Mead on
    each further stage in turn (e.g. the stability margin dense), and the shapes
    reached (each stage's best first) are returned for the target posing.  Uses
    ``evaluate(x, stage)`` (a shape's exact least admissible gain on that stage,
    or its graded infeasibility) and the cache it keeps per stage, ``caches[id(stage)]``.
    """
    stage_end = time.perf_counter() + share * max(0.0, left())

    def f0(x):
        if time.perf_counter() > stage_end:
            raise _BudgetSpentError
        return evaluate(x, stages[0])

    def safe0(x):
        try:
            return f0(x)
        except _BudgetSpentError:
            return OVER_BUDGET

    d = len(bounds)
    scored = []
    try:
        for x in starts:
            scored.append((f0(x), tuple(clip(x))))
    except _BudgetSpentError:
        pass
    scored.sort()
    n_pop = max(5, popsize * d)
    pool: list = []
    for _, x in scored:
        if all(np.max(np.abs(np.array(x) - q)) > 0.05 for q in pool):
            pool.append(np.array(x))
        if len(pool) >= n_pop:
            break
    if len(pool) >= 5 and time.perf_counter() < stage_end:
        try:
            differential_evolution(safe0, bounds, seed=seed, maxiter=maxiter, init=np.array(pool), polish=False,
                                   tol=1e-4, atol=1e-6, updating="deferred",
                                   callback=lambda xk, convergence=0.0: time.perf_counter() > stage_end)
        except _BudgetSpentError:
            pass
    out: list = []
    seeds: list = []
    for st_i, st_pre in enumerate(stages):
        if st_i == 0:
            # the cheaper stage's cache holds every shape it evaluated: its best distinct feasible ones
            cache = [(v, np.array(k)) for k, v in caches[id(st_pre)].items() if v < 1e3]
            cache.sort(key=lambda t: t[0])
            for _, x in cache:
                if all(np.max(np.abs(x - q)) > 0.1 for q in seeds):
                    seeds.append(x)
                if len(seeds) >= 4:
                    break
        else:
            moved = []
            nm_end = time.perf_counter() + 0.5 * share * max(0.0, left())
            for x in seeds[:2]:
                if time.perf_counter() > nm_end:
                    break
                best_x, best_f = _local(lambda z, p=st_pre: evaluate(z, p), clip(x), bounds, minimize, 40 * d,
                                        nm_end)
                if best_f < 1e3:
                    moved.append(clip(best_x))
            seeds = moved + seeds
        out = list(seeds) + out
    return out


def _local(fun, x0, bounds, minimize, maxfev, end):
    """Nelder-Mead on ``fun`` from ``x0`` until ``maxfev`` evaluations or the time ``end``: ``(best x, best f)``
    of every point it evaluated (so a cut run still returns its progress)."""
    best = [np.asarray(x0, dtype=float), math.inf]

    def f(z):
        if time.perf_counter() > end:
            raise _BudgetSpentError
        v = fun(z)
        if v < best[1]:
            best[0], best[1] = np.array(z, dtype=float), v
        return v

    try:
        minimize(f, x0, method="Nelder-Mead", bounds=bounds, options={"maxfev": maxfev, "xatol": 1e-4, "fatol": 1e-6})
    except _BudgetSpentError:
        pass
    return best[0], best[1]


def _mode_text(posing_name):
    return "dense" if posing_name == "dense" else \
        "design frequencies only" if posing_name == "design-frequencies" else posing_name


@dataclass(frozen=True)
class _Verified:
    result: tuple | None      # (log10 free values, gain, gain margin dB, expression, realized, report)
    cut: bool                 # the deadline stopped the verification
    failed: tuple | None = None   # (gain, report) of the first candidate the checker refused


def verify_candidates(problem, design, structure, pre, candidates, margin_db, posing_name, points, deadline,
                      check_s=0.0, best_val=None, hard_deadline=None, failures=None) -> _Verified:
    """The first candidate shape (log10 free values) whose least admissible gain passes the checker.

    Each candidate gets its exact least admissible stabilizing gain at the
    gain margin, then at margins raised by up to 0.4 dB when a peak slips
    between grid points; a candidate whose gain is more than 1.5 x the best
    objective ``best_val`` (log10) is skipped.  Only the first candidate is
    verified past ``deadline`` (a ``time.perf_counter()`` value, less the
    ``check_s`` one check is expected to take, raised to the longest check
    seen); with ``hard_deadline`` every check is abandoned when it passes
    (:func:`_check_before`) and the result says the budget cut it.  The first
    check in a dense posing is the full one (no screen first: it is the one
    the reserve was sized for).  ``failures``, when given, receives
    ``(x, gain, report)`` of every refused candidate.
    """
    dense = posing_name != "design-frequencies"
    free = structure.free
    failed = None
    n_checks = 0
    for n_tried, x in enumerate(candidates):
        if n_tried and time.perf_counter() + check_s > deadline:
            return _Verified(None, True, failed)   # the best candidate is always verified; the others within budget
        shape = structure.expression(tuple(10 ** np.asarray(x)), 1.0) if free else structure.expression((), 1.0)
        hf_unit = abs(high_frequency_gain(_realize(design.realization, shape))[0])
        for m in (margin_db, margin_db + 0.05, margin_db + 0.1, margin_db + 0.2, margin_db + 0.4):
            if (n_tried or m != margin_db) and time.perf_counter() + check_s > deadline:
                return _Verified(None, True, failed)
            pieces: list = []
            k = _solve_gain(pre, problem, shape, m, pieces_out=pieces)
            if k is None:
                k = _stabilizing_pieces(pre, _realized_rational(pre, shape), pieces, m) if pieces else None
            if k is None or (best_val is not None and best_val < 1e3
                             and math.log10(k * hf_unit) > best_val + math.log10(1.5)):
                break           # the cheap piece vanished: a far costlier gain is no answer
            expr = structure.expression(tuple(10 ** np.asarray(x)), k)
            realized = _realize(design.realization, expr)
            # screen on the dense grid (fast), then verify the accepted candidate beyond the grid too
            t_check = time.perf_counter()
            loop = ContinuousLoop(realized)
            stop = math.inf if hard_deadline is None else hard_deadline
            if dense and n_checks == 0:
                report = _check_before(problem, loop, points, stop)
                ok = report is not None and _acceptable(report, posing_name)
            else:
                report = _check_before(problem, loop, points, stop, whole_axis=False)
                ok = report is not None and _acceptable(report, posing_name)
                if ok and dense:
                    report = _check_before(problem, loop, points, stop)
                    ok = report is not None and _acceptable(report, posing_name)
            n_checks += 1
            if report is None:
                return _Verified(None, True, failed)     # the hard deadline passed during the check
            if ok:
                return _Verified((x, k, m, expr, realized, report), False)
            check_s = max(check_s, time.perf_counter() - t_check)     # what the next one is expected to take
            failed = failed or (k, report)
            if failures is not None:
                failures.append((np.asarray(x, dtype=float), k, report))
    return _Verified(None, False, failed)


def _acceptable(report, posing: str) -> bool:
    """Does a candidate's report meet what the posing asks?

    ``dense``: every spec but tracking passes (design frequencies, dense
    grid and, when the report has it, the whole-axis certificate), tracking's
    bounds and spread (before any prefilter); ``dense (tracking at the design
    frequencies)``: the same without the spread; ``stability-dense``: the
    stability spec densely, the others at the design frequencies;
    ``design-frequencies``: the bounds at the design frequencies and
    closed-loop stability only.
    """
    if not report.stability.passed:
        return False
    for s in report.specs:
        if not s.bounds_passed:
            return False
        if s.type == "tracking":
            if posing == "dense" and s.spread is not None and not s.spread.passed:
                return False
        elif posing.startswith("dense") or (posing == "stability-dense" and s.type == "stability"):
            if not (s.dense_passed and s.whole_axis_passed):
                return False
    return True


def _why(pre, problem, design, x, shape_of, points, evaluations, elapsed_s):
    """What the search found: how long it ran, and what the best shape misses (never "infeasible").

    For the best shape: the specs and frequencies where no gain is admissible,
    and the check of that shape at one representative gain (the start of its
    lowest admissible gain piece, else the gain putting ``|L0| = 1`` at the
    middle design frequency): the spec it misses most, by how many dB, where.
    """
    head = f"the search found no design in {elapsed_s:.1f} s ({evaluations} shapes)"
    if x is None:
        return head + "; no shape was evaluated"
    ideal = shape_of(x)
    shape = _realize(pre.realization, ideal)
    blocked = []
    for spec, omega, P, W, hulls in pre.groups:
        g = shape.freqresp(omega) * P[0]
        seg, lo, hi = forbidden_at_own_phase(spec.type, P, P[0], W, np.angle(g), hulls)
        full = seg[(lo == 0) & np.isinf(hi)]
        if full.size:
            blocked.append(f"{spec.label} at omega = {', '.join(f'{w:g}' for w in omega[np.unique(full)][:6])} rad/s")
    pieces = admissible_gains(problem, ideal, 0.0, _pre=pre)
    if pieces and pieces[0][0] > 0:
        k, how = pieces[0][0] * 10 ** (0.05 / 20), "at the lowest admissible gain"
    else:
        w_mid = float(np.sqrt(problem.frequencies.min() * problem.frequencies.max()))
        k = 1.0 / float(abs(shape.freqresp(w_mid) * problem.plant.freqresp(w_mid)[0, 0]))
        how = f"at the gain putting |L0| = 1 at {w_mid:.3g} rad/s"
    # the enforced bounds and the closed-loop stability of every plant at that gain (no full check here:
    # on a large family it can take longer than the whole search)
    v_at, where_at = _violation_db(pre, ideal, [k])
    misses = [(-float(v_at[0]), where_at[0][0], where_at[0][1])] if where_at[0] is not None and v_at[0] > 0 else []
    real = _realized_rational(pre, ideal)
    n_unstable = pre.unstable_count(k * real.num, real.den) if pre.Np.shape[0] <= 2000 else None
    parts, issues = [head], []
    v_db, k_v, loc = infeasibility_db(pre, ideal)
    if loc is not None and v_db > 0:
        parts.append(f"the best shape's least worst bound violation (over its gain, at k = {k_v:.4g}) is "
                     f"{loc[0]} by {v_db:.2f} dB at omega = {loc[1]:.4g} rad/s")
    if misses:
        m, label, w = misses[0]
        issues.append(f"misses {label} by {-m:.2f} dB at {w:.4g} rad/s" if m < 0 else
                      f"fails {label} (worst grid margin {m:+.2f} dB at {w:.4g} rad/s)")
    if n_unstable:
        issues.append(f"leaves {n_unstable} of {pre.Np.shape[0]} plants unstable")
    if issues:
        parts.append(f"the best shape {how} " + " and ".join(issues))
    if blocked:
        parts.append("no gain is admissible for " + "; ".join(blocked))
    parts.append("(this does not prove the structure infeasible: try a longer --time-budget, another --seed "
                 "or wider free ranges)")
    return "; ".join(parts)


def _scaled(expr, k):
    from .expr import Expression

    return Expression.parse(f"{k!r}*({expr.text})")


def _corridor(problem, controller_expr, points):
    """Grid over the tracking band and the logs of min|T|, max|T| (over plants), |TL|, |TU|."""
    tracking = [s for s in problem.specs if s.type == "tracking"]
    if not tracking:
        raise ShapingError("prefilter: there is no tracking spec to design a prefilter for")
    spec = tracking[0]
    f = np.asarray(spec.frequencies if spec.frequencies is not None else problem.frequencies)
    w = np.union1d(np.geomspace(f.min(), f.max(), points), f)
    if hasattr(controller_expr, "open_loop"):
        # a loop form (qft.loop.Loop): T of its loop times its own setpoint path (a flight stack's)
        L = controller_expr.open_loop(problem.plant, w)
        base = controller_expr.prefilter_response(w)
        T = np.abs(L / (1 + L)) * (1.0 if base is None else np.abs(base)[None, :])
    else:
        P = problem.plant.freqresp(w)
        C = controller_expr.freqresp(w)[None, :]
        T = np.abs(C * P / (1 + C * P))
    return (w, f, np.log(T.min(axis=0)), np.log(T.max(axis=0)), np.log(np.abs(spec.lower.freqresp(w))),
            np.log(np.abs(spec.upper.freqresp(w))))


def design_prefilter(problem: Problem, controller_expr: Expression, structure: Structure, time_budget_s: float = 10.0,
                     seed: int = 0, points: int = 600, maxiter: int = 80,
                     popsize: int = 15) -> tuple[Expression, tuple[float, ...], float, float]:
    """Prefilter elements (unit DC gain) centring ``|F T|`` in the tracking corridor.

    Returns ``(expression, free_values, worst_normalized, worst_margin_db)``.

    Parameters
    ----------
    problem : qft.spec.Problem
        Must hold a tracking spec (the first one is used).
    controller_expr : qft.expr.Expression
        The (realized) controller; ``T = C P / (1 + C P)``.
    structure : qft.controller.Structure
        Unit-DC-gain elements, possibly with free parameters (no ``auto`` gain).
    time_budget_s : float
        Search time budget in s (differential evolution stops after it).
    seed : int
        Seed of the differential evolution.
    points : int
        Grid points over the tracking band.
    maxiter, popsize : int
        Differential-evolution iterations and population size factor.

    Returns
    -------
    expression : qft.expr.Expression
        The prefilter ``F``.
    free_values : tuple of float
        Values of the free parameters, in ``structure.free`` order.
    worst_normalized : float
        Worst ``min(p, 1 - p)``, ``p = log(|F T| / TL) / log(TU / TL)``,
        over plants and frequencies where the corridor is open (0.5 =
        centred, negative = outside).
    worst_margin_db : float
        Smallest distance in dB of any ``|F T|`` inside the corridor
        (negative: outside).

    Raises
    ------
    ShapingError
        Without a tracking spec, or for a structure with an ``auto`` gain.

    Example
    -------
    A lone real pole at 20 rad/s does not fit the pitch corridor:

    >>> import qft
    >>> from qft.controller import Element, Structure
    >>> p, d = qft.load("specs/pitch_auto.yaml")
    >>> pole = Structure((Element("real_pole", (20.0,)),))
    >>> F, vals, pos, margin_db = design_prefilter(p, d.realized_controller, pole)
    >>> str(F), vals, margin_db < 0
    ('1/(s/20.0 + 1)', (), True)
    """
    from scipy.optimize import differential_evolution, minimize

    w, f, tmin, tmax, ltl, ltu = _corridor(problem, controller_expr, points)
    width = ltu - ltl
    # the corridor is open everywhere but at DC; where it is narrow (low frequency) the
    # normalized position measures the curvature of |F T| against that of TL and TU
    use = width > 1e-10
    target = np.minimum(math.log(10 ** (0.05 / 20)), 0.25 * width)
    free = structure.free
    if structure.auto_gain:
        raise ShapingError("prefilter: use unit-DC-gain elements (no gain: auto); F(0) = 1 is imposed")
    t0 = time.perf_counter()

    def log_f(x):
        return np.log(np.abs(structure.expression(tuple(10 ** np.asarray(x))).freqresp(w)))

    def position(x, lf=None):
        lf = log_f(x) if lf is None else lf
        lo = (lf + tmin - ltl)[use] / width[use]
        hi = (lf + tmax - ltl)[use] / width[use]
        return np.minimum(lo, 1 - hi)

    def objective(x):
        # centring where the corridor is open; a hard penalty for leaving it anywhere
        # (where it closes, at low frequency, the margin is ~0 and only its sign matters)
        lf = log_f(x)
        margin = np.minimum(lf + tmin - ltl, ltu - lf - tmax)
        # where the corridor is open, aim for at least 0.05 dB inside it
        short = np.maximum(0.0, np.where(use, target, 0.0) - margin).max()
        return -float(position(x, lf).min()) + 1e3 * short

    if free:
        bounds = [(math.log10(v.lo), math.log10(v.hi)) for _, _, v in free]
        res = differential_evolution(objective, bounds, seed=seed, maxiter=maxiter, popsize=popsize, init="sobol",
                                     polish=False, tol=1e-9,
                                     callback=lambda xk, convergence=0.0: time.perf_counter() - t0 > time_budget_s)
        loc = minimize(objective, res.x, method="Nelder-Mead", bounds=bounds, options={"maxfev": 600, "xatol": 1e-6})
        x = loc.x if loc.fun <= res.fun else res.x
    else:
        x = np.zeros(0)
    expr = structure.expression(tuple(10 ** np.asarray(x)))
    lf = np.log(np.abs(expr.freqresp(w)))
    margin_db = 20 / math.log(10) * float(np.minimum(lf + tmin - ltl, ltu - lf - tmax).min())
    return expr, tuple(10 ** np.asarray(x)), float(position(x).min()), margin_db


def _lp_window(nn, nd, u, a, b, u_extra):
    """Coefficients ``n_1.., d_1..`` of ``N(u) = 1 + sum n_k u^k``, ``D(u) = 1 + sum d_k u^k`` with
    ``exp(2a) <= N/D <= exp(2b)`` on the grid ``u`` and ``N, D > 0`` on ``u_extra``; None if infeasible."""
    from scipy.optimize import linprog

    ea, eb = np.expm1(2 * a), np.expm1(2 * b)
    kmax = max(nn, nd)
    U = np.stack([u ** k for k in range(1, kmax + 1)], 1)
    Ue = np.stack([u_extra ** k for k in range(1, kmax + 1)], 1)
    Un, Ud = U[:, :nn], U[:, :nd]
    # N - D - ea D >= 0  and  eb D - (N - D) >= 0, written in the coefficients (no cancellation at u -> 0)
    A = np.vstack([np.hstack([-Un, (1 + ea)[:, None] * Ud]),
                   np.hstack([Un, -(1 + eb)[:, None] * Ud]),
                   np.hstack([-Ue[:, :nn], np.zeros((u_extra.size, nd))]),
                   np.hstack([np.zeros((u_extra.size, nn)), -Ue[:, :nd]])])
    rhs = np.r_[-ea, eb, np.full(2 * u_extra.size, 1.0 - 1e-3)]
    scale = np.maximum(np.abs(A).max(axis=1), 1e-300)
    res = linprog(np.zeros(nn + nd), A_ub=A / scale[:, None], b_ub=rhs / scale,
                  bounds=[(None, None)] * (nn + nd), method="highs")
    return res.x if res.status == 0 else None


def _spectral_factor(coeffs_u, w_ref):
    """Stable minimum-phase polynomial ``q(s)`` with ``|q(jw)|^2 = 1 + sum c_k (w/w_ref)^(2k)``, ``q(0) = 1``."""
    c = np.r_[1.0, coeffs_u]                       # ascending powers of u
    # u = -s^2 / w_ref^2: polynomial in s, descending
    poly_s = np.zeros(2 * (c.size - 1) + 1)
    for k, ck in enumerate(c):
        poly_s[-(2 * k + 1)] += ck * (-1.0) ** k / w_ref ** (2 * k)
    roots = np.roots(np.trim_zeros(poly_s, "f"))
    left = roots[roots.real < 0]
    q = np.real(np.poly(left))
    return q / q[-1]


def synthesize_prefilter(problem: Problem, controller_expr: Expression, num_degree: int = 2, den_degree: int = 3,
                         points: int = 800, w_ref: float | None = None,
                         extra_degrees: int = 0) -> tuple[Expression, float]:
    """A prefilter ``F`` (``F(0) = 1``, stable, minimum phase) centring ``|F T|`` in the corridor.

    ``|F(j w)|^2 = N(w^2)/D(w^2)`` is linear in the coefficients of ``N`` and
    ``D``, so "every plant's ``|F T|`` inside ``[TL, TU]`` shrunk by a fraction
    ``t`` of the free window" is a linear feasibility problem: bisection on
    ``t`` (scipy's HiGHS LP) gives the most centred ``F`` of those degrees,
    and spectral factorization gives ``F`` itself.

    With ``extra_degrees``, both degrees are raised by up to that much when
    the asked ones admit no fit.  Returns ``(expression, t)``: ``t`` in
    (0, 1] is how much of the free window is kept on each side (0 = touching
    an edge).

    Parameters
    ----------
    problem : qft.spec.Problem
        Must hold a tracking spec (the first one is used).
    controller_expr : qft.expr.Expression or qft.loop.Loop
        The (realized) controller; ``T = C P / (1 + C P)``.  A loop form (a
        flight stack's firmware loop) gives its own ``T`` times its setpoint
        path's response: ``F`` is then the extra filter on the setpoint.
    num_degree, den_degree : int
        Degrees of ``N`` and ``D`` in ``w^2`` (so of ``F``'s numerator and
        denominator in ``s``).
    points : int
        Grid points over the tracking band.
    w_ref : float, optional
        Frequency scaling of the polynomials in rad/s; default the geometric
        mean of the band's ends.
    extra_degrees : int
        How far both degrees may be raised when the asked ones admit no fit.

    Returns
    -------
    expression : qft.expr.Expression
        ``F`` as a ratio of polynomials in ``s``, ``F(0) = 1``.
    t : float
        The kept share of the free window on each side.

    Raises
    ------
    ShapingError
        When the loop's spread exceeds the corridor, or no ``|F|^2`` of
        the tried degrees fits.

    Example
    -------
    >>> import qft
    >>> p, d = qft.load("specs/pitch_auto.yaml")
    >>> F, t = synthesize_prefilter(p, d.realized_controller, 2, 3)
    >>> round(abs(complex(F.freqresp(0.0))), 12), 0 < t <= 1
    (1.0, True)
    """
    w, f, tmin, tmax, ltl, ltu = _corridor(problem, controller_expr, points)
    lo, hi = ltl - tmin, ltu - tmax
    if np.any(hi < lo):
        k = int(np.argmax(lo - hi))
        raise ShapingError(f"prefilter: the loop's spread max|T|/min|T| exceeds the corridor TU/TL at "
                           f"omega = {w[k]:.4g} rad/s: no prefilter can fit (redesign the loop)")
    w_ref = w_ref or float(np.sqrt(f.min() * f.max()))
    u = (w / w_ref) ** 2
    u_extra = np.geomspace(1e-6 * u.min(), 1e6 * u.max(), 300)
    tried = []
    for extra in range(extra_degrees + 1):
        nn, nd = num_degree + extra, den_degree + extra
        tried.append(f"{nn}/{nd}")
        x = _lp_window(nn, nd, u, lo, hi, u_extra)
        if x is not None:
            num_degree, den_degree = nn, nd
            break
    else:
        raise ShapingError(f"prefilter: no |F|^2 of degrees {', '.join(tried)} (numerator/denominator, in w^2) "
                           "fits the corridor")
    # where the free window is wide, also ask for up to 1 dB (a quarter of the window) on each
    # side, so that the prefilter is not left touching an edge where there is room
    room = np.minimum(math.log(10 ** (1 / 20)), (hi - lo) / 4)
    floor = room if _lp_window(num_degree, den_degree, u, lo + room, hi - room, u_extra) is not None else 0 * room
    best, t_lo, t_hi = x, 0.0, 1.0
    for _ in range(16):
        t = 0.5 * (t_lo + t_hi)
        shrink = np.maximum(t * (hi - lo) / 2, floor)
        x = _lp_window(num_degree, den_degree, u, lo + shrink, hi - shrink, u_extra)
        if x is None:
            t_hi = t
        else:
            t_lo, best = t, x
    num = _spectral_factor(best[:num_degree], w_ref)
    den = _spectral_factor(best[num_degree:], w_ref)
    from .expr import Expression

    return Expression.parse(f"({_poly_text(num)})/({_poly_text(den)})"), t_lo


def _poly_text(c):
    """``c`` (descending) as text in ``s``."""
    n = len(c) - 1
    terms = [f"{float(v)!r}" + ("" if n - k == 0 else "*s" if n - k == 1 else f"*s^{n - k}")
             for k, v in enumerate(c)]
    return " + ".join(terms)
