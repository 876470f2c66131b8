"""Certified automatic design for small structures: interval branch and bound.

Over the box of the structure's parameters (log10 of each free value; the
gain is solved per box), every sub-box gets

- an **exclusion test** on necessary conditions of passing the checker in
  the posing (:mod:`qft.certify.structure_rows`: the checker's own
  frequencies, every plant or the templates' hull vertices, no weight margin,
  no tracking share, the checker's 1e-6 dB tolerance given away): at each
  frequency the element responses are enclosed in polar form (a
  log-magnitude and a phase interval; exact for real zeros and poles, whose
  magnitude and phase are monotone in the parameter, so the box's ends give
  the extremes; from rectangles in the complex plane for complex pairs,
  notches and PID terms), so ``L0 = k C(jw) P0(jw)`` lies in ``l in [k e^m0,
  k e^m1]``, ``psi in [psi0, psi1]``; each plant's spec reads ``f(l, psi) =
  a l^2 + 2 Re(z e^{j psi}) l + c >= 0`` (the bound coefficients of
  :mod:`qft.spectypes`; tracking on the ordered pairs of the hull vertices of
  ``P0/P``), and ``max f`` over the phase interval is bounded exactly (the
  cosine's range), which leaves an ``l``-set ``F`` where ``f < 0`` for every
  phase of the box.  A gain ``k`` with ``k e^m`` in ``F`` for every ``m`` of
  the interval fails that requirement at every point of the box;
- a **stability test** on the gains left: the closed-loop characteristic
  polynomial of a few sampled plants, with interval coefficients over the
  box and a gain sub-interval, goes through the interval Routh array; a
  first-column entry of the other sign than the leading coefficient at every
  point proves every member unstable (every interval operation is widened by
  a relative 1e-13, far above the rounding of the short sums involved); where
  that gives no claim, the zero-exclusion test
  (:mod:`qft.certify.structure_stability`: one member proved unstable, no
  member with a root on the imaginary axis, the degree fixed) proves the same
  for the same interval family;
- a **cost lower bound**: ``log10`` of the high-frequency gain is affine in
  the log-parameters (every element's leading coefficient is a monomial), so
  its minimum over the box is at a corner, plus the least gain left.

Proof sketch of "no controller of this structure exists".  A controller
passing the checker meets every necessary condition (every frequency used is
one the checker evaluates and fails at, every plant used is one it judges).
Each discarded box holds only points that fail one: for every gain of the
range, either some row's enclosure lies inside the forbidden set at every
point of the box, or the interval Routh or zero-exclusion test proves a
sampled plant's loop unstable.  The boxes partition the structure's box, so when every box is
discarded and no design was found, no controller of the structure with the
gain in its range passes: the only claim of infeasibility qft makes.  The
enclosures are widened outward (1e-12 relative on log-magnitudes and phases,
the checker's tolerance twice over on every limit, 1e-6 in log10 on a
high-frequency gain range).

Rows beyond the dense grid (``whole_axis_decades``, opt-in).  A weight spec
without a frequency restriction applies at every frequency, so its rows beyond
the checker's dense grid are necessary conditions of *meeting the spec*, not of
the checker's verdict (the checker judges there only through its whole-axis
certificate, which falls back to the grid when its exact arithmetic raises).
The argument above then proves: no controller of the structure passes the
check **and** meets every weight spec at every frequency (within the checker's
1e-6 dB tolerance).  That is unconditional; a check PASS for a controller of
such a structure could only be one resting on the dense grid with the
certificate undecided (the report's evidence says so).  The result's
:attr:`StructureCertificate.claim` and text state which set is meant.

Ratio coordinates (``pair``).  A free real zero ``z`` and real pole ``p``
may be branched on as ``(log p, log r)``, ``r = z/p``: boxes thin across a
nearly cancelling pair, whose factor is enclosed exactly over the box
(:mod:`qft.certify.structure_pair`, with its proof).  Every other test (the
other elements, the Routh test, the relative-gain rows) uses the box of free
values enclosing the ratio box (``log z`` in ``[lo_r + lo_p, hi_r + hi_p]``,
rounded outward, clipped to the structure's ranges; a box with no point in
them holds no controller of the structure and is dropped): a superset, so
each exclusion still holds for every point.  The cost is affine in the new
coordinates too (``log z = log r + log p``).  The boxes still partition the
structure's box (mapped), so the infeasibility argument above is unchanged.

Boxes are processed best-first (least lower bound); the loop stops when the
least open lower bound reaches the incumbent (the cheapest design the global
search, the box centres and a search inside the most promising box found,
verified by the full checker) within ``tolerance``.  The result is the best
design, a **certified lower bound** on the high-frequency gain of any
controller of the structure that passes the checker in the posing, and the
gap.  A plain ``gain: auto`` is searched within [:data:`qft.limits.MIN_FREE`,
:data:`qft.limits.MAX_FREE`]; a range on the high-frequency gain is honoured.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..bounds import hull_vertices
from ..errors import DesignNotFoundError, QFTError
from ..limits import MAX_FREE, MIN_FREE
from ..spectypes import SPEC_TABLE
from .structure_pair import pair_polar
from .structure_rows import TOLERANCE_DB, proof_rows, worst_grid_points
from .structure_stability import zero_exclusion_unstable

__all__ = ["StructureCertificate", "certify_structure", "box_excluded", "MAX_CERTIFIED_PARAMETERS"]

#: Free parameters, the gain included, the branch and bound takes on.
MAX_CERTIFIED_PARAMETERS = 4


@dataclass(frozen=True)
class StructureCertificate:
    """The outcome of :func:`certify_structure`.

    Parameters
    ----------
    status : str
        ``optimal`` (the gap closed to ``tolerance``), ``infeasible`` (every
        box excluded, no design: proved), ``inconclusive`` (the budget ran out
        first; the gap says how far it got).
    design : qft.shaping.ControllerDesign or None
        The best verified design.
    lower_bound : float
        Certified lower bound on the realized high-frequency gain of any
        controller of the structure meeting the posing's bounds (0 when none
        is known).
    upper_bound : float or None
        The design's high-frequency gain.
    boxes : int
        Boxes processed.
    open_boxes : int
        Boxes left when the search stopped.
    elapsed_s : float
        Wall time in s.
    posing : str
    weight_margin_db : float
    gain_box : tuple of float
        The gain range searched.
    tolerance : float
        Relative gap at which the search stops.
    open_box : tuple or None
        ``((lo, hi), ...)`` of the free values (then the gain range) of the
        open box of least lower bound, where the gap lies (None when none is
        left).
    rows : int
        Necessary conditions (plant or plant pair, spec, frequency) the
        exclusion tests used.
    whole_axis_rows : bool
        Rows beyond the checker's dense grid were used (``whole_axis_decades``
        > 0): the lower bound and "no controller exists" then hold for the
        controllers that pass the check **and** meet every weight spec at
        every frequency (within the checker's 1e-6 dB tolerance), see
        :attr:`claim`: unconditionally, whatever the checker's whole-axis
        certificate does.
    """

    status: str
    design: Any
    lower_bound: float
    upper_bound: float | None
    boxes: int
    open_boxes: int
    elapsed_s: float
    posing: str
    weight_margin_db: float
    gain_box: tuple
    tolerance: float
    open_box: tuple | None = None
    rows: int = 0
    whole_axis_rows: bool = False

    @property
    def claim(self) -> str:
        """The set of controllers the lower bound (and an infeasibility proof) is about."""
        if self.whole_axis_rows:
            return ("the controllers of this structure, gain in its range, that pass the check in this posing and "
                    "meet every weight spec at every frequency where it applies (within the checker's 1e-6 dB "
                    "tolerance)")
        return "the controllers of this structure, gain in its range, that pass the check in this posing"

    @property
    def gap(self) -> float | None:
        """``upper / lower - 1`` (None without a design; inf with a zero lower bound)."""
        if self.upper_bound is None:
            return None
        return math.inf if self.lower_bound <= 0 else self.upper_bound / self.lower_bound - 1

    def text(self) -> str:
        """One line: what was proved."""
        where = (f"posing {self.posing}, weight margin {self.weight_margin_db:g} dB, gain in "
                 f"[{self.gain_box[0]:g}, {self.gain_box[1]:g}]")
        if self.whole_axis_rows:
            where += "; weight specs also required beyond the checker's dense grid"
        head = f"certified search ({self.boxes} boxes in {self.elapsed_s:.1f} s; {where})"
        if self.status == "infeasible":
            if self.whole_axis_rows:
                return (f"{head}: no controller of this structure passes the check in this posing and meets "
                        "every weight spec at every frequency (proved: every parameter box excluded at the "
                        "checker's own frequencies and at frequencies beyond its dense grid, where the weight "
                        "specs apply too; a check PASS for a controller of this structure could rest only on the "
                        "dense grid, the whole-axis certificate undecided)")
            return (f"{head}: no controller of this structure exists that passes the check in this posing "
                    "(proved: every parameter box excluded at the checker's own frequencies)")
        lb = f"certified lower bound on the high-frequency gain {self.lower_bound:.6g}"
        if self.whole_axis_rows:
            lb += " (of the controllers passing the check with every weight spec met at every frequency)"
        if self.upper_bound is None:
            return f"{head}: inconclusive: no design found; {lb}; {self.open_boxes} boxes left"
        gap = self.gap
        gap_text = "inf" if gap is None or math.isinf(gap) else f"{100 * gap:.2f} %"
        if self.status == "optimal":
            return f"{head}: optimal within {gap_text}: design {self.upper_bound:.6g}, {lb}"
        return f"{head}: inconclusive: design {self.upper_bound:.6g}, {lb}, gap {gap_text}; " \
               f"{self.open_boxes} boxes left"

    def to_dict(self) -> dict:
        """The JSON rendering."""
        gap = self.gap
        return {"status": self.status, "lower_bound": self.lower_bound, "upper_bound": self.upper_bound,
                "gap": None if gap is None or math.isinf(gap) else gap, "boxes": self.boxes,
                "open_boxes": self.open_boxes, "elapsed_s": round(self.elapsed_s, 2), "posing": self.posing,
                "weight_margin_db": self.weight_margin_db, "gain_box": list(self.gain_box),
                "tolerance": self.tolerance, "open_box": None if self.open_box is None else
                [list(b) for b in self.open_box], "rows": self.rows, "whole_axis_rows": self.whole_axis_rows,
                "claim": self.claim,
                "text": self.text()}

    def require_design(self):
        """The design, else :class:`qft.errors.DesignNotFoundError` with :meth:`text`."""
        if self.design is None:
            raise DesignNotFoundError(self.text())
        return self.design


# ----------------------------------------------------------------- enclosures
def _rect_polar(re_lo, re_hi, im_lo, im_hi):
    """log|q| and arg q ranges of ``q`` in a rectangle (arrays); a rectangle holding 0 gives (-inf, .) and +-pi."""
    cr = np.stack([re_lo, re_hi, re_hi, re_lo])
    ci = np.stack([im_lo, im_lo, im_hi, im_hi])
    mag_hi = 0.5 * np.log((cr ** 2 + ci ** 2).max(axis=0))
    dx = np.maximum(0.0, np.maximum(re_lo, -re_hi))
    dy = np.maximum(0.0, np.maximum(im_lo, -im_hi))
    with np.errstate(divide="ignore"):
        mag_lo = 0.5 * np.log(dx ** 2 + dy ** 2)
    centre = np.arctan2(0.5 * (im_lo + im_hi), 0.5 * (re_lo + re_hi))
    rel = np.angle(np.exp(1j * (np.arctan2(ci, cr) - centre)))
    ph_lo, ph_hi = centre + rel.min(axis=0), centre + rel.max(axis=0)
    holds0 = (re_lo <= 0) & (re_hi >= 0) & (im_lo <= 0) & (im_hi >= 0)
    ph_lo = np.where(holds0, -np.inf, ph_lo)
    ph_hi = np.where(holds0, np.inf, ph_hi)
    return mag_lo, mag_hi, ph_lo, ph_hi


def _quad(u_lo, u_hi, z_lo, z_hi):
    """Rectangle of ``1 - u^2 + 2 j zeta u`` for ``u``, ``zeta`` in intervals (u, zeta > 0)."""
    return 1 - u_hi ** 2, 1 - u_lo ** 2, 2 * z_lo * u_lo, 2 * z_hi * u_hi


def _element_polar(kind, vals, omega):
    """(log-magnitude lo, hi, phase lo, hi) of one element over interval field values, at each omega."""
    one = np.ones_like(omega)
    if kind == "gain":
        lo, hi = vals[0]
        return np.log(lo) * one, np.log(hi) * one, 0 * one, 0 * one
    if kind in ("integrator", "differentiator"):
        n = vals[0][0] * (-1 if kind == "integrator" else 1)
        return n * np.log(omega), n * np.log(omega), n * np.pi / 2 * one, n * np.pi / 2 * one
    if kind in ("real_zero", "real_pole"):
        w_lo, w_hi = vals[0]
        r = _rect_polar(one, one, omega / w_hi, omega / w_lo)
    elif kind == "lead_lag":
        z = _element_polar("real_zero", vals[:1], omega)
        p = _element_polar("real_pole", vals[1:], omega)
        return z[0] + p[0], z[1] + p[1], z[2] + p[2], z[3] + p[3]
    elif kind in ("complex_zero", "complex_pole"):
        (wn_lo, wn_hi), (z_lo, z_hi) = vals
        r = _rect_polar(*_quad(omega / wn_hi, omega / wn_lo, z_lo * one, z_hi * one))
    elif kind == "notch":
        (wn_lo, wn_hi), zz, zp = vals
        a = _element_polar("complex_zero", [(wn_lo, wn_hi), zz], omega)
        b = _element_polar("complex_pole", [(wn_lo, wn_hi), zp], omega)
        return a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]
    elif kind == "pid":
        (kp_lo, kp_hi), (ki_lo, ki_hi), (kd_lo, kd_hi) = vals
        r = _rect_polar(kp_lo * one, kp_hi * one, kd_lo * omega - ki_hi / omega, kd_hi * omega - ki_lo / omega)
    elif kind == "pidd2":
        (k2_lo, k2_hi), (k1_lo, k1_hi), (k0_lo, k0_hi), (ki_lo, ki_hi) = vals
        r = _rect_polar(k0_lo - k2_hi * omega ** 2, k0_hi - k2_lo * omega ** 2,
                        k1_lo * omega - ki_hi / omega, k1_hi * omega - ki_lo / omega)
    else:                                                      # pragma: no cover - every kind is above
        raise QFTError(f"certified search: element {kind!r} has no enclosure")
    if kind in ("real_pole", "complex_pole"):
        return -r[1], -r[0], -r[3], -r[2]
    return r


class _Enclosure:
    """The structure's realized response over a box, in polar form, at fixed frequencies."""

    def __init__(self, structure, realization, omega):
        self.structure = structure
        self.realization = realization
        self.omega = omega
        fixed = 1.0 + 0j
        if realization is not None:
            from ..expr import Expression

            fixed = realization.apply(Expression.parse("1")).freqresp(omega)
        self.fixed_logmag = np.log(np.abs(fixed)) * np.ones_like(omega)
        self.fixed_phase = np.angle(fixed) * np.ones_like(omega)
        self.slots = {(i, j): n for n, (i, j, _) in enumerate(structure.free)}

    def polar(self, box_lo, box_hi, pair=None):
        """(log-mag lo, hi, phase lo, hi) of the shape at unit gain, ``box`` in log10 of the free values.

        ``pair``: ``(zero element, pole element, (p_lo, p_hi), (r_lo, r_hi))``:
        those two elements enclosed jointly over the pole and the ratio
        ``r = z/p`` (:func:`qft.certify.structure_pair.pair_polar`, exact) instead of
        from ``box`` (which must then hold a superset of their values).
        """
        m_lo, m_hi = self.fixed_logmag.copy(), self.fixed_logmag.copy()
        p_lo, p_hi = self.fixed_phase.copy(), self.fixed_phase.copy()
        if pair is not None:
            r = pair_polar(pair[2][0], pair[2][1], pair[3][0], pair[3][1], self.omega)
            m_lo, m_hi, p_lo, p_hi = m_lo + r[0], m_hi + r[1], p_lo + r[2], p_hi + r[3]
        for i, e in enumerate(self.structure.elements):
            if e.kind == "gain" and not isinstance(e.values[0], (int, float)):
                continue                                        # the auto gain is the k coordinate
            if pair is not None and i in (pair[0], pair[1]):
                continue                                        # enclosed jointly above
            vals = []
            for j, v in enumerate(e.values):
                n = self.slots.get((i, j))
                vals.append((10 ** box_lo[n], 10 ** box_hi[n]) if n is not None else (float(v), float(v)))
            if e.kind == "gain" and vals[0][0] < 0:
                vals = [(-vals[0][1], -vals[0][0])]
                p_lo, p_hi = p_lo + np.pi, p_hi + np.pi
            r = _element_polar(e.kind, vals, self.omega)
            m_lo, m_hi, p_lo, p_hi = m_lo + r[0], m_hi + r[1], p_lo + r[2], p_hi + r[3]
        # outward: the libm log/atan2 of each element and the sums err by a few ulps; 1e-12 covers them
        # (a phase of +-inf, an enclosure holding 0, stays infinite)
        with np.errstate(invalid="ignore"):
            pm = 1e-12 * (1.0 + np.abs(m_lo) + np.abs(m_hi))
            pp = 1e-12 * (1.0 + np.abs(p_lo) + np.abs(p_hi))
        return m_lo - pm, m_hi + pm, p_lo - pp, p_hi + pp


    def relative(self, box_lo, box_hi, w_star):
        """Enclosure of ``log|C(jw)| - log|C(j w_star)|`` per frequency, and of ``log|C(j w_star)|``, unit gain.

        For real zeros and poles (and lead/lag, integrators) each element's
        term ``(1/2) ln(1 + w^2/z^2) - (1/2) ln(1 + w_star^2/z^2)`` is
        monotone in ``z`` (its derivative in ``t = 1/z^2`` is
        ``(w^2 - w_star^2) / (2 (1 + w^2 t)(1 + w_star^2 t))``, of one sign), so
        its range over ``[z_lo, z_hi]`` is spanned by the two ends: exact, and
        narrow where both frequencies sit on the same side of the corner.
        Distinct elements have distinct parameters, so the sum of the ranges
        is the range of the sum.  Other elements: the difference of their
        polar enclosures (sound, looser).  Returns ``(r_lo, r_hi, s_lo, s_hi)``.
        """
        w = self.omega
        ws = np.array([float(w_star)])
        r_lo = self.fixed_logmag - self._fixed_at(w_star)
        r_hi = r_lo.copy()
        s_lo = s_hi = float(self._fixed_at(w_star))
        for i, e in enumerate(self.structure.elements):
            if e.kind == "gain":
                continue                                        # a gain cancels (and the auto gain is g)
            vals = []
            for j, v in enumerate(e.values):
                n = self.slots.get((i, j))
                vals.append((10 ** box_lo[n], 10 ** box_hi[n]) if n is not None else (float(v), float(v)))
            st = _element_polar(e.kind, vals, ws)
            s_lo, s_hi = s_lo + float(st[0][0]), s_hi + float(st[1][0])
            if e.kind in ("integrator", "differentiator"):
                d = vals[0][0] * (np.log(w) - np.log(ws[0])) * (-1 if e.kind == "integrator" else 1)
                r_lo, r_hi = r_lo + d, r_hi + d
                continue
            parts = [(vals[0], 1)] if e.kind == "real_zero" else [(vals[0], -1)] if e.kind == "real_pole" \
                else [(vals[0], 1), (vals[1], -1)] if e.kind == "lead_lag" else None
            if parts is None:
                a = _element_polar(e.kind, vals, w)
                r_lo, r_hi = r_lo + a[0] - st[1][0], r_hi + a[1] - st[0][0]
                continue
            for (lo, hi), sign in parts:
                ends = [sign * 0.5 * (np.log1p((w / z) ** 2) - np.log1p((ws[0] / z) ** 2)) for z in (lo, hi)]
                r_lo, r_hi = r_lo + np.minimum(*ends), r_hi + np.maximum(*ends)
        pm = 1e-12 * (1.0 + np.abs(r_lo) + np.abs(r_hi))
        ps = 1e-12 * (1.0 + abs(s_lo) + abs(s_hi))
        return r_lo - pm, r_hi + pm, s_lo - ps, s_hi + ps

    def _fixed_at(self, w_star):
        """``log|fixed(j w_star)|`` of the realization's fixed factor (0 without one)."""
        if self.realization is None:
            return 0.0
        from ..expr import Expression

        return float(np.log(np.abs(self.realization.apply(Expression.parse("1")).freqresp(np.array([w_star])))[0]))



class _Constraints:
    """Every plant's (and tracking pair's) bound coefficients ``a, z, c`` at the enforced frequencies."""

    def __init__(self, pre, shrink_db: float = 0.0):
        #: relative amount each forbidden magnitude interval is shrunk by at both ends (the checker's tolerance)
        self.shrink = 10 ** (shrink_db / 20) - 1 + 1e-9
        blocks = []                          # (omega_index into self.omega, a, z, c) per row
        omega_all = pre.omega_all
        self.omega = omega_all
        self.P0 = pre.problem.plant.freqresp(omega_all)[0]
        for spec, omega, P, W, hulls, *more in pre.groups:
            every = more[0] if more else np.zeros(omega.size, dtype=bool)   # all plants at these frequencies
            idx = np.searchsorted(omega_all, omega)
            for j in range(omega.size):
                p, p0, w = P[:, j], P[0, j], float(W[j])
                r = p / p0
                if spec.type == "tracking":
                    v = hulls[j] if hulls is not None else np.arange(p.size)
                    ri, rk = np.meshgrid(r[v], r[v], indexing="ij")
                    off = ~np.eye(v.size, dtype=bool)
                    ri, rk = ri[off], rk[off]
                    A, B, C, D = ri, ri * rk, rk, ri * rk
                else:
                    # the template's hull vertices (and the nominal): a subset of the plants, so every
                    # exclusion stays sound
                    if not every[j]:
                        keep = np.unique(np.r_[0, hull_vertices(r)])
                        p, r = p[keep], r[keep]
                    coeffs = SPEC_TABLE[spec.type].coefficients
                    assert coeffs is not None
                    A, B, C, D = (np.broadcast_to(np.asarray(x, dtype=complex), r.shape) for x in coeffs(p, p0, r))
                # a and c raised by a bound of their rounding (a difference of two products: 1e-14 of their
                # magnitudes is ~45 units of the last place), and b = 2 |z| cos by twice |z|'s (ez, in
                # gain_pieces): raising a, b, c only allows more
                a = w ** 2 * np.abs(D) ** 2 - np.abs(B) ** 2
                z = w ** 2 * np.conj(C) * D - np.conj(A) * B
                c = w ** 2 * np.abs(C) ** 2 - np.abs(A) ** 2
                a = a + 1e-14 * (w ** 2 * np.abs(D) ** 2 + np.abs(B) ** 2)
                c = c + 1e-14 * (w ** 2 * np.abs(C) ** 2 + np.abs(A) ** 2)
                ez = 1e-14 * (w ** 2 * np.abs(C) * np.abs(D) + np.abs(A) * np.abs(B))
                blocks.append((np.full(a.size, idx[j]), a, z, c, ez))
        if blocks:
            self.row_omega = np.concatenate([b[0] for b in blocks])
            self.a = np.concatenate([b[1] for b in blocks])
            self.z = np.concatenate([b[2] for b in blocks])
            self.c = np.concatenate([b[3] for b in blocks])
            self.ez = np.concatenate([b[4] for b in blocks])
        else:
            self.row_omega, self.a, self.z, self.c = (np.zeros(0, dtype=int), np.zeros(0), np.zeros(0, dtype=complex),
                                                      np.zeros(0))
            self.ez = np.zeros(0)
        self.abs_z = np.abs(self.z)
        self.arg_z = np.angle(self.z)
        self.logmag_p0 = np.log(np.abs(self.P0))
        self.phase_p0 = np.angle(self.P0)

    def gain_pieces(self, lm_lo, lm_hi, ph_lo, ph_hi, k_lo, k_hi) -> list[tuple[float, float]]:
        """The gains ``k`` in ``[k_lo, k_hi]`` not excluded for a box, as ascending pieces (log of k).

        ``lm``: the enclosure of ``log|C P0|`` at unit gain, ``ph`` of its
        phase, per enforced frequency.  For each row, ``f < 0`` for every
        phase of the box on an ``l``-set ``F`` (the roots of the quadratic
        with the cosine at its maximum over the phase interval); ``k`` is
        excluded by that row where ``k |C P0|`` lies in ``F`` for every
        magnitude of the box.  Every end is moved outward by a relative
        1e-9 first, so rounding cannot exclude a feasible gain.
        """
        j = self.row_omega
        t0, t1 = ph_lo[j] + self.arg_z, ph_hi[j] + self.arg_z
        width = t1 - t0
        with np.errstate(invalid="ignore"):
            kk = np.ceil(t0 / (2 * np.pi))
            has_peak = ~np.isfinite(width) | (width >= 2 * np.pi) | (2 * np.pi * kk <= t1)
            cmax = np.where(has_peak, 1.0, np.maximum(np.cos(t0), np.cos(t1)))
        b = 2 * self.abs_z * cmax
        b = b + 2 * self.ez + 1e-12 * (np.abs(b) + np.abs(self.a) + np.abs(self.c))   # rounding: only less forbidden
        a, c = self.a, self.c
        c = c + 1e-12 * (np.abs(self.a) + np.abs(c) + 2 * self.abs_z)
        lo_l, hi_l = [], []                                # forbidden l-intervals (log l), per row
        rows = []
        with np.errstate(all="ignore"):
            disc = b * b - 4 * a * c
            sq = np.sqrt(np.maximum(disc, 0.0))
            q = -0.5 * (b + np.where(b >= 0, sq, -sq))
            r1, r2 = q / a, np.where(q != 0, c / q, 0.0)
            rmin, rmax = np.minimum(r1, r2), np.maximum(r1, r2)
            # a > 0: forbidden between the roots (when real)
            m = (a > 0) & (disc > 0) & (rmax > 0)
            rows.append((np.flatnonzero(m), np.maximum(rmin[m], 0.0), rmax[m]))
            # a < 0: forbidden outside the roots; everywhere without real roots
            m = (a < 0) & (disc > 0)
            rows.append((np.flatnonzero(m), np.zeros(int(m.sum())), np.maximum(rmin[m], 0.0)))
            rows.append((np.flatnonzero(m), np.maximum(rmax[m], 0.0), np.full(int(m.sum()), np.inf)))
            m = (a < 0) & (disc <= 0)
            rows.append((np.flatnonzero(m), np.zeros(int(m.sum())), np.full(int(m.sum()), np.inf)))
            # a = 0: b l + c < 0
            z0 = a == 0
            m = z0 & (b > 0)
            rows.append((np.flatnonzero(m), np.zeros(int(m.sum())), np.maximum(-c[m] / b[m], 0.0)))
            m = z0 & (b < 0)
            rows.append((np.flatnonzero(m), np.maximum(-c[m] / b[m], 0.0), np.full(int(m.sum()), np.inf)))
            m = z0 & (b == 0) & (c < 0)
            rows.append((np.flatnonzero(m), np.zeros(int(m.sum())), np.full(int(m.sum()), np.inf)))
            for idx, l0, l1 in rows:
                if idx.size == 0:
                    continue
                keep = l1 > l0
                idx, l0, l1 = idx[keep], l0[keep], l1[keep]
                jj = j[idx]
                # k excluded iff k e^{lm_lo} >= l0 and k e^{lm_hi} <= l1 (log k)
                klo = np.log(l0 * (1 + self.shrink)) - lm_lo[jj]
                khi = np.log(l1 / (1 + self.shrink)) - lm_hi[jj]
                lo_l.append(klo)
                hi_l.append(khi)
        if not lo_l:
            return [(k_lo, k_hi)]
        lo = np.concatenate(lo_l)
        hi = np.concatenate(hi_l)
        keep = hi > lo
        lo, hi = lo[keep], hi[keep]
        order = np.argsort(lo, kind="stable")
        return _complement(lo[order], hi[order], k_lo, k_hi)


def _complement(lo, hi, k_lo, k_hi) -> list[tuple[float, float]]:
    """``[k_lo, k_hi]`` minus the union of the open intervals ``(lo_i, hi_i)`` (sorted by ``lo``, ``hi > lo``).

    Closed pieces, ascending; two open intervals that only touch leave their common end (a one-point
    piece).  An interval starts a new connected group when it begins at or after every earlier
    interval's end (``lo_i >= max_{j<i} hi_j``): within a group the open intervals overlap, so their
    union is the open interval from the group's first start to its largest end.
    """
    if lo.size == 0:
        return [(k_lo, k_hi)] if k_hi >= k_lo else []
    reach = np.r_[-np.inf, np.maximum.accumulate(hi)[:-1]]
    start = lo >= reach
    first = np.flatnonzero(start)
    g_lo, g_hi = lo[first], np.maximum.reduceat(hi, first)
    a = np.maximum(np.r_[k_lo, g_hi], k_lo)
    b = np.minimum(np.r_[g_lo, k_hi], k_hi)
    ok = b >= a
    return [(float(x), float(y)) for x, y in zip(a[ok], b[ok])]


# ----------------------------------------------------------------- stability (interval Routh)
#: relative slack added to every interval operation of the stability test: each product or short sum of
#: doubles errs by at most a few units of 1.1e-16 of the magnitudes involved; 1e-13 of them is >= 100x that
_SLACK = 1e-13


def _imul(a_lo, a_hi, b_lo, b_hi):
    """Interval product, elementwise, widened outward by :data:`_SLACK` of its magnitude."""
    c = np.stack([a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi])
    lo, hi = c.min(axis=0), c.max(axis=0)
    pad = _SLACK * np.abs(c).max(axis=0) + 1e-300
    return lo - pad, hi + pad


def _ipolymul(a, b):
    """Product of interval polynomials ``(lo, hi)`` (descending coefficients)."""
    (al, ah), (bl, bh) = a, b
    n = al.size + bl.size - 1
    if np.array_equal(al, ah) and not np.array_equal(bl, bh):
        (al, ah), (bl, bh) = b, a
    if np.array_equal(bl, bh):
        # a point factor: each product a_i b_j spans [a_lo b, a_hi b] (b >= 0) or [a_hi b, a_lo b]
        bp, bm = np.maximum(bl, 0.0), np.minimum(bl, 0.0)
        lo = np.convolve(al, bp) + np.convolve(ah, bm)
        hi = np.convolve(ah, bp) + np.convolve(al, bm)
        mag = np.convolve(np.maximum(np.abs(al), np.abs(ah)), np.abs(bl))
        pad = (n + 2) * _SLACK * mag + 1e-300
        return lo - pad, hi + pad
    if np.all(al >= 0) and np.all(bl >= 0):
        # non-negative intervals: the products' ends are the ends' products
        lo, hi = np.convolve(al, bl), np.convolve(ah, bh)
        pad = (n + 2) * _SLACK * hi + 1e-300
        return lo - pad, hi + pad
    lo, hi, mag = np.zeros(n), np.zeros(n), np.zeros(n)
    for i in range(al.size):
        pl, ph = _imul(al[i], ah[i], bl, bh)
        lo[i:i + bl.size] += pl
        hi[i:i + bl.size] += ph
        mag[i:i + bl.size] += np.maximum(np.abs(pl), np.abs(ph))
    pad = n * _SLACK * mag                  # the rounding of the sums
    return lo - pad, hi + pad


def _ipoly(c):
    c = np.asarray(c, dtype=float)
    return c.copy(), c.copy()


def _element_polys(kind, vals):
    """Interval numerator and denominator of one element over interval field values."""
    def iv(lo, hi):
        return np.array([lo]), np.array([hi])

    def cat(*parts):
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    one = _ipoly([1.0])
    if kind == "gain":
        return iv(*vals[0]), one
    if kind in ("integrator", "differentiator"):
        n = int(vals[0][0])
        sn = _ipoly([1.0] + [0.0] * n)
        return (one, sn) if kind == "integrator" else (sn, one)
    if kind in ("real_zero", "real_pole", "lead_lag"):
        def first(w):
            return cat(iv(1 / w[1], 1 / w[0]), iv(1.0, 1.0))
        if kind == "lead_lag":
            return first(vals[0]), first(vals[1])
        return (first(vals[0]), one) if kind == "real_zero" else (one, first(vals[0]))

    def quad(wn, z):
        return cat(iv(1 / wn[1] ** 2, 1 / wn[0] ** 2), iv(2 * z[0] / wn[1], 2 * z[1] / wn[0]), iv(1.0, 1.0))
    if kind == "complex_zero":
        return quad(*vals), one
    if kind == "complex_pole":
        return one, quad(*vals)
    if kind == "notch":
        return quad(vals[0], vals[1]), quad(vals[0], vals[2])
    s1 = _ipoly([1.0, 0.0])
    if kind == "pid":
        return cat(iv(*vals[2]), iv(*vals[0]), iv(*vals[1])), s1
    if kind == "pidd2":
        return cat(*(iv(*v) for v in vals)), s1
    raise QFTError(f"certified search: element {kind!r} has no polynomial enclosure")   # pragma: no cover


def _routh_unstable(lo, hi) -> bool:
    """Is every polynomial with coefficients in ``[lo, hi]`` (descending) proved not Hurwitz?

    Interval Routh array: a first-column entry whose enclosure has the other sign than the leading
    coefficient (every entry before it bounded away from 0) proves a sign change at every point.
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    while lo.size and lo[0] == 0 and hi[0] == 0:
        lo, hi = lo[1:], hi[1:]
    if lo.size < 2:
        return False
    if lo[0] <= 0 <= hi[0]:
        return False
    if hi[0] < 0:
        lo, hi = -hi, -lo
    if np.any(hi < 0):
        return True                      # a coefficient of the other sign at every point
    r0 = [(lo[i], hi[i]) for i in range(0, lo.size, 2)]
    r1 = [(lo[i], hi[i]) for i in range(1, lo.size, 2)]
    for _ in range(lo.size - 2):
        if not r1:
            return False
        p_lo, p_hi = r1[0]
        if p_hi < 0:
            return True
        if p_lo <= 0:
            return False                 # not bounded away from 0: no conclusion
        nxt = []
        for i in range(len(r0) - 1):
            a = r0[i + 1]
            b = r1[i + 1] if i + 1 < len(r1) else (0.0, 0.0)
            # (r1[0] * r0[i+1] - r0[0] * r1[i+1]) / r1[0] = r0[i+1] - r0[0] * r1[i+1] / r1[0]
            q = _imul(np.array(r0[0][0]), np.array(r0[0][1]), np.array(b[0]), np.array(b[1]))
            d_lo, d_hi = min(q[0] / p_lo, q[0] / p_hi), max(q[1] / p_lo, q[1] / p_hi)
            pad = _SLACK * (abs(a[0]) + abs(a[1]) + abs(d_lo) + abs(d_hi)) + 1e-300
            nxt.append((a[0] - d_hi - pad, a[1] - d_lo + pad))
        r0, r1 = r1, nxt
    if r1 and r1[0][1] < 0:
        return True
    return False


def _point_unstable(c) -> bool:
    """The point polynomial ``c`` (descending) proved not Hurwitz (the interval Routh test on ``[c, c]``)."""
    return _routh_unstable(c, c)


class _Stability:
    """Interval closed-loop characteristic polynomials of a few plants over a box and a gain interval."""

    def __init__(self, structure, realization, plant, n_plants=2):
        self.structure = structure
        self.slots = {(i, j): n for n, (i, j, _) in enumerate(structure.free)}
        fixed_num, fixed_den = np.array([1.0]), np.array([1.0])
        if realization is not None:
            from ..expr import Expression

            r = realization.apply(Expression.parse("1")).rational()
            fixed_num, fixed_den = np.asarray(r.num, float), np.asarray(r.den, float)
        self.fixed = (_ipoly(fixed_num), _ipoly(fixed_den))
        self.plants: list = []
        n = plant.n_plants
        for i in sorted(set(np.linspace(0, n - 1, min(n, n_plants)).astype(int)) | {0}):
            r = plant.rational(int(i))
            if getattr(r, "delay", 0):
                self.plants = []         # a dead time: no polynomial test
                return
            self.plants.append((np.asarray(r.num, float), np.asarray(r.den, float)))

    def prepare(self, box_lo, box_hi):
        """The interval polynomials ``(den_C den_P, num_C num_P)`` of each plant over the box."""
        if not self.plants:
            return []
        num, den = self.fixed
        for i, e in enumerate(self.structure.elements):
            vals = []
            for j, v in enumerate(e.values):
                n = self.slots.get((i, j))
                if n is not None:
                    vals.append((10 ** box_lo[n], 10 ** box_hi[n]))
                elif e.kind == "gain" and not isinstance(v, (int, float)):
                    vals.append((1.0, 1.0))                 # the auto gain: the k interval below
                else:
                    vals.append((float(v), float(v)))
            en, ed = _element_polys(e.kind, vals)
            num, den = _ipolymul(num, en), _ipolymul(den, ed)
        out = []
        for pn, pd in self.plants:
            a = _ipolymul(den, _ipoly(pd))
            b = _ipolymul(num, _ipoly(pn))
            n = max(a[0].size, b[0].size)
            out.append([np.r_[np.zeros(n - x.size), x] for x in (a[0], a[1], b[0], b[1])])
        return out

    @staticmethod
    def unstable(prepared, k_lo, k_hi) -> bool:
        """Proved: for every point of the prepared box and gain in [k_lo, k_hi] some plant is unstable.

        Each plant's interval family goes through the interval Routh test, then (where that gives no
        claim) the zero-exclusion test (:func:`qft.certify.structure_stability.zero_exclusion_unstable`:
        one member proved unstable and no member with a root on the imaginary axis).
        """
        fams = []
        for a_lo, a_hi, b_lo, b_hi in prepared:
            kb = _imul(b_lo, b_hi, np.array(k_lo), np.array(k_hi))
            lo, hi = a_lo + kb[0], a_hi + kb[1]
            if _routh_unstable(lo, hi):
                return True
            fams.append((lo, hi))
        return any(zero_exclusion_unstable(lo, hi, _point_unstable) for lo, hi in fams)


def _merged(pieces):
    """Sorted union of intervals ``(a, b)`` as disjoint ascending pieces."""
    out: list = []
    for a, b in sorted(pieces):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _intersect(p, q):
    """Intersection of two lists of disjoint ascending closed intervals."""
    out, i, j = [], 0, 0
    while i < len(p) and j < len(q):
        a, b = max(p[i][0], q[j][0]), min(p[i][1], q[j][1])
        if a <= b:
            out.append((a, b))
        if p[i][1] < q[j][1]:
            i += 1
        else:
            j += 1
    return out


class _Bounder:
    """The exclusion test and cost lower bound of a shape box (log10 of the free values).

    ``lower(blo, bhi)`` is ``min log10 |hf gain|`` over every point of the box
    and every gain in ``[10^k_lo, 10^k_hi]`` (and the high-frequency gain
    range) not excluded, or ``inf`` when the box is proved to hold no design.
    The proof for one box (see :func:`certify_structure`): the gains the
    rows forbid for every point of the box (:meth:`_Constraints.gain_pieces`)
    are removed; the remaining pieces are walked up from the least, a gain
    sub-interval being removed only when the interval Routh test proves a
    sampled plant's closed loop unstable at every point of the box and every
    gain of the sub-interval; the first sub-interval not removed gives the
    least gain, and the least unit-shape high-frequency gain (affine in the
    log-parameters, so at a corner) gives the cost bound.
    """

    step = math.log(10 ** 0.05)                          # gain sub-intervals of the stability test (log)

    def __init__(self, cons, enc, stab, c0, coef, k_lo, k_hi, hf_range, w_stars=(), pair=None, shape_box=None):
        self.cons, self.enc, self.stab = cons, enc, stab
        #: ``(iz, ip, ez, ep)``: free indices and element indices of a real zero and a real pole branched on
        #: in ratio coordinates (box coordinate ``iz`` holds ``log10 (z/p)``; see :meth:`to_x`), or None
        self.pair = pair
        self.shape_box = shape_box
        #: reference frequencies (rad/s) of the relative-gain exclusions (see :meth:`lower`)
        self.w_stars = tuple(w_stars)
        self.c0, self.coef = c0, coef
        self.k_lo, self.k_hi, self.hf_range = k_lo, k_hi, hf_range

    def least_gain(self, blo, bhi, pieces):
        """The least log gain of the pieces not proved destabilizing (interval Routh on a few plants)."""
        prepared = self.stab.prepare(blo, bhi)
        if not prepared:
            return pieces[0][0] if pieces else None
        for a, b in pieces:
            k = a
            for tries in range(40):
                top = min(b, k + self.step * 2.0 ** min(tries, 24))   # widening steps up a long piece
                if not self.stab.unstable(prepared, math.exp(k), math.exp(top)):
                    return k
                if top >= b:
                    break                                # the whole piece destabilizes: the next one
                k = top
            else:
                return k                                 # the test gave up inside the piece: no claim beyond
        return None

    def to_x(self, blo, bhi):
        """The box of log10 free values holding the search box's points, clipped to the structure's; None if empty.

        With a ratio pair, search coordinate ``iz`` is ``log10 r = log10 z - log10 p``,
        so ``log10 z`` spans ``[blo_iz + blo_ip, bhi_iz + bhi_ip]`` (the enclosing box).
        """
        if self.pair is None:
            return blo, bhi
        iz, ip = self.pair[0], self.pair[1]
        xlo, xhi = blo.copy(), bhi.copy()
        # the sums rounded outward (1e-12 in log10 is far above their ulps), so a point on the structure's
        # boundary is never clipped away
        xlo[iz] = blo[iz] + blo[ip] - 1e-12 * (1 + abs(blo[iz]) + abs(blo[ip]))
        xhi[iz] = bhi[iz] + bhi[ip] + 1e-12 * (1 + abs(bhi[iz]) + abs(bhi[ip]))
        if self.shape_box is not None:
            s_lo, s_hi = self.shape_box
            if np.any(xlo > s_hi) or np.any(xhi < s_lo):
                return None                              # no value of the structure's box in this one
            xlo, xhi = np.maximum(xlo, s_lo), np.minimum(xhi, s_hi)
        return xlo, xhi

    def point_x(self, y):
        """Search coordinates of one point to log10 free values."""
        if self.pair is None:
            return y
        x = np.array(y, dtype=float)
        x[self.pair[0]] = y[self.pair[0]] + y[self.pair[1]]
        return x

    def lower(self, blo, bhi, k_box=None):
        """Least log10 cost over the box (inf: the box holds no design); ``k_box``: a log10 gain range."""
        coef, c0, hf_range = self.coef, self.c0, self.hf_range
        xb = self.to_x(blo, bhi)
        if xb is None:
            return math.inf
        xlo, xhi = xb
        u_lo = c0 + float(np.sum(np.minimum(coef[:-1] * blo, coef[:-1] * bhi)))   # log10 |hf| of the unit shape
        u_hi = c0 + float(np.sum(np.maximum(coef[:-1] * blo, coef[:-1] * bhi)))
        # the gains the box may use: the gain box, and a range on the high-frequency gain divided by the
        # unit shape's over the box (a superset of every point's own range: sound)
        k_lo, k_hi = (self.k_lo, self.k_hi) if k_box is None else k_box
        if hf_range is not None:          # 1e-6 outward (log10): the affine form's own check tolerance
            k_lo, k_hi = max(k_lo, hf_range[0] - u_hi - 1e-6), min(k_hi, hf_range[1] - u_lo + 1e-6)
        if k_hi < k_lo:
            return math.inf
        cons = self.cons
        if self.pair is None:
            m_lo, m_hi, p_lo, p_hi = self.enc.polar(blo, bhi)
        else:
            iz, ip, ez, ep = self.pair
            m_lo, m_hi, p_lo, p_hi = self.enc.polar(xlo, xhi, (ez, ep, (10 ** blo[ip], 10 ** bhi[ip]),
                                                              (10 ** blo[iz], 10 ** bhi[iz])))
        ln10 = math.log(10)
        ph_lo, ph_hi = p_lo + cons.phase_p0, p_hi + cons.phase_p0
        pieces = cons.gain_pieces(m_lo + cons.logmag_p0, m_hi + cons.logmag_p0, ph_lo, ph_hi, k_lo * ln10,
                                  k_hi * ln10)
        g_cost = -math.inf
        for w_star in self.w_stars:
            if not pieces:
                break
            # the same rows with the loop gain at w_star, g = ln k + ln|C(j w_star)|, as the unknown: the
            # magnitudes relative to w_star are far narrower over the box (see _Enclosure.relative); a
            # point (x, k) the rows allow has g in the allowed g-pieces, so k in [g_a - s_hi, g_b - s_lo]
            r_lo, r_hi, s_lo, s_hi = self.enc.relative(xlo, xhi, w_star)
            gp = cons.gain_pieces(r_lo + cons.logmag_p0, r_hi + cons.logmag_p0, ph_lo, ph_hi,
                                  k_lo * ln10 + s_lo, k_hi * ln10 + s_hi)
            gp = [(a, b) for a, b in gp if b >= a]
            if gp:
                # log10 hf = log10 k + log10 u >= (g_a - s_hi)/ln10 + u_lo
                g_cost = max(g_cost, (gp[0][0] - s_hi) / ln10 + u_lo)
            pieces = _intersect(pieces, _merged([(a - s_hi, b - s_lo) for a, b in gp]))
        k = self.least_gain(xlo, xhi, [(a, b) for a, b in pieces if math.isfinite(a)]) if pieces else None
        if k is None:
            return math.inf
        cost = max(u_lo + k / ln10, g_cost)
        return cost if hf_range is None else max(cost, hf_range[0])


def _hf_affine(structure, realization, n_free):
    """``log10 hf = c0 + c . x`` (x: log10 free values, then log10 k); None when not affine."""
    from ..loop import high_frequency_gain

    lo = np.array([math.log10(f.lo) for _, _, f in structure.free])
    hi = np.array([math.log10(f.hi) for _, _, f in structure.free])

    def hf(x):
        e = structure.expression(tuple(10 ** x), 1.0)
        e = realization.apply(e) if realization is not None else e
        return math.log10(abs(high_frequency_gain(e)[0]))
    mid = (lo + hi) / 2
    c0m = hf(mid)
    coef = np.zeros(n_free)
    for n in range(n_free):
        x = mid.copy()
        x[n] += 0.5
        coef[n] = (hf(x) - c0m) / 0.5
    c0 = c0m - float(coef @ mid)
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = lo + rng.random(n_free) * (hi - lo)
        if abs(hf(x) - (c0 + coef @ x)) > 1e-6 * max(1.0, abs(hf(x))):
            return None
    return c0, coef


def _ratio_pair(structure, pair):
    """``(iz, ip, ez, ep)`` for ``pair``: None, ``"auto"`` or ``(zero free index, pole free index)``.

    ``auto``: the first free real zero and the free real pole nearest it in
    the structure's order (separate ``real_zero``/``real_pole`` elements with
    one free value each); None when the structure has no such pair.
    """
    if pair is None:
        return None
    free = structure.free
    kinds = [structure.elements[i].kind for i, _, _ in free]
    if pair == "auto":
        zeros = [n for n, k in enumerate(kinds) if k == "real_zero"]
        poles = [n for n, k in enumerate(kinds) if k == "real_pole"]
        if not zeros or not poles:
            return None
        iz = zeros[0]
        ip = min(poles, key=lambda n: abs(n - iz))
    else:
        iz, ip = (int(v) for v in pair)
        if kinds[iz] != "real_zero" or kinds[ip] != "real_pole":
            raise QFTError("certified search: a ratio pair is (a free real_zero's index, a free real_pole's index)")
    return iz, ip, free[iz][0], free[ip][0]


def _setup(problem, design, structure, posing_name, proof_points, stability_plants, pre=None, relative=True,
           extra=None, pair=None, whole_axis_decades=0.0):
    """``(bounder, certified, lo0, hi0)``: the exclusion tests of a structure in a posing, and its log box.

    The rows are necessary conditions of passing the checker in this posing
    (no weight margin, no tracking share, the checker's frequencies and
    tolerance: :func:`qft.certify.structure_rows.proof_rows`), so a lower
    bound and a proof of infeasibility hold for the checker's verdict itself.
    ``certified`` is False for measured members (then ``pre``'s rows serve as
    a guide and nothing is claimed).  With a ratio ``pair``
    (:func:`_ratio_pair`), ``lo0, hi0`` and the cost's coefficients are in the
    search coordinates (the zero's coordinate is ``log10 z/p``).
    """
    free = structure.free
    g_lo, g_hi = structure.gain_range
    g_lo, g_hi = max(g_lo, MIN_FREE), min(g_hi, MAX_FREE)
    # a range on the high-frequency gain |lim s^r C(s)| (log10), where the structure has one; with a
    # realization it is ignored by the exclusions (a superset of the designs: still sound)
    hf_rng = getattr(structure, "hf_gain_range", (0.0, math.inf))
    hf_range = None
    if hf_rng != (0.0, math.inf) and design.realization is None:
        hf_range = (math.log10(max(hf_rng[0], 1e-300)), math.log10(hf_rng[1]) if math.isfinite(hf_rng[1])
                    else math.inf)
    affine = _hf_affine(structure, design.realization, len(free))
    if affine is None:
        raise QFTError("controller: the certified search needs a high-frequency gain that is a monomial of the "
                       "parameters (every element of the language has one; an expression element has not)")
    c0, coef = affine
    coef = np.r_[coef, 1.0]                       # the gain coordinate, log10 k
    rows = proof_rows(problem, posing_name, pool_points=proof_points, extra=extra,
                      whole_axis_decades=whole_axis_decades)
    if rows is None and pre is None:
        raise QFTError("controller: the certified search makes no claim for measured plant members")
    cons = _Constraints(rows if rows is not None else pre, shrink_db=TOLERANCE_DB)
    enc = _Enclosure(structure, design.realization, cons.omega)
    lo0 = np.array([math.log10(f.lo) for _, _, f in free] + [math.log10(g_lo)])
    hi0 = np.array([math.log10(f.hi) for _, _, f in free] + [math.log10(g_hi)])
    stab = _Stability(structure, design.realization, problem.plant, n_plants=stability_plants)
    w = cons.omega
    w_stars = ((float(w.max()),) if relative == "high" else (float(np.sqrt(w.min() * w.max())), float(w.max()))) \
        if w.size and relative else ()
    rp = _ratio_pair(structure, pair)
    shape_box = (lo0[:-1].copy(), hi0[:-1].copy())
    if rp is not None:
        iz, ip = rp[0], rp[1]
        # log10 z = y_iz + y_ip: the cost c . x is (c with c_ip + c_iz) . y, and y_iz spans z's range over p's
        coef = coef.copy()
        coef[ip] += coef[iz]
        lo0, hi0 = lo0.copy(), hi0.copy()
        lo0[iz], hi0[iz] = shape_box[0][iz] - shape_box[1][ip], shape_box[1][iz] - shape_box[0][ip]
    return (_Bounder(cons, enc, stab, c0, coef, lo0[-1], hi0[-1], hf_range, w_stars, rp, shape_box),
            rows is not None, lo0, hi0)


def box_excluded(problem, design, values, gain, posing: str = "design-frequencies", rel: float = 0.0,
                 proof_points: int = 120, stability_plants: int = 4, pair=None,
                 whole_axis_decades: float = 0.0) -> bool:
    """Does the prover discard the box around one controller of the structure?

    The box holds the free ``values`` (in the order of ``structure.free``)
    and the ``gain`` of the gain element, each widened by the relative
    ``rel`` (0: the point itself).  ``True`` claims that no controller of the
    box passes the checker in ``posing``; for a controller that passes, it
    must be ``False`` (the soundness oracle of the tests and of
    ``benchmarks/bench_certify_structure.py --oracle``).  With
    ``whole_axis_decades > 0`` the claim is narrower: no controller of the box
    passes the checker **and** meets every weight spec at every frequency (a
    controller that passes on the dense grid only, its whole-axis
    certificate undecided, may be discarded).  ``pair``: the
    ratio coordinates of :func:`certify_structure` (the box then holds the
    point box, ``log10 z/p`` widened by both sides).

    Example
    -------
    >>> import numpy as np
    >>> from qft.controller import Element, Structure
    >>> from qft.expr import Expression
    >>> from qft.loop import Design
    >>> from qft.plant import Plant
    >>> from qft.spec import Problem, Spec
    >>> p = Problem("static", Plant.from_parameters(Expression.parse("1"), []), np.array([1.0]),
    ...             (Spec("output_disturbance", "od", weight=Expression.parse("0.5")),))
    >>> d = Design(controller_structure=Structure((Element("gain", ("auto",)),)))
    >>> box_excluded(p, d, [], 1.0), box_excluded(p, d, [], 0.9)
    (False, True)
    """
    from ..shaping import _posing_of

    structure = design.controller_structure
    posing_name = _posing_of(posing, True, True)[0]
    bounder, _, _, _ = _setup(problem, design, structure, posing_name, proof_points, stability_plants, pair=pair,
                              whole_axis_decades=whole_axis_decades)
    x = np.log10(np.asarray(values, dtype=float)).reshape(-1)
    d = math.log10(1 + rel) if rel > 0 else 0.0
    kg = math.log10(gain)
    lo, hi = x - d, x + d
    if bounder.pair is not None:
        iz, ip = bounder.pair[0], bounder.pair[1]
        lo[iz], hi[iz] = x[iz] - x[ip] - 2 * d, x[iz] - x[ip] + 2 * d
    return math.isinf(bounder.lower(lo, hi, (kg - d, kg + d)))



def _window_middle(problem, design, structure, bounder, x, posing_name, points, deadline, t0):
    """The controller at shape ``x`` (log10 free values) with the middle gain of its first allowed window, if it passes.

    The window: the first gain piece the rows allow at the point whose start the stability test does not
    discard (:meth:`_Bounder.least_gain`), ended by the piece's end (or 0.1 decade above its start when
    unbounded).  Only a design the full checker passes in the posing is returned (the rows only guide).
    """
    from ..loop import ContinuousLoop, high_frequency_gain
    from ..shaping import ControllerDesign, _acceptable, _check_before, _mode_text

    cons = bounder.cons
    m_lo, m_hi, p_lo, p_hi = bounder.enc.polar(x, x)
    ln10 = math.log(10)
    pieces = cons.gain_pieces(m_lo + cons.logmag_p0, m_hi + cons.logmag_p0, p_lo + cons.phase_p0,
                              p_hi + cons.phase_p0, bounder.k_lo * ln10, bounder.k_hi * ln10)
    pieces = [(a, b) for a, b in pieces if math.isfinite(a)]
    k0 = bounder.least_gain(x, x, pieces) if pieces else None
    if k0 is None:
        return None
    end = next((b for a, b in pieces if a <= k0 <= b), k0)
    end = min(end, k0 + 0.1 * ln10)
    k = math.exp(0.5 * (k0 + end))
    expr = structure.expression(tuple(10 ** np.asarray(x)), k)
    realized = design.realization.apply(expr) if design.realization is not None else expr
    report = _check_before(problem, ContinuousLoop(realized), points, deadline)
    if report is None or not report.passed or not _acceptable(report, posing_name):
        return None
    hf, rd = high_frequency_gain(realized)
    return ControllerDesign(structure, tuple(float(v) for v in 10 ** np.asarray(x)), float(k), expr, realized, hf,
                            rd, report, 0, time.perf_counter() - t0, _mode_text(posing_name), 0.0, posing_name, 0.0,
                            False, 0)


def _weight_specs_whole_axis(report) -> bool:
    """Every weight spec of a check report decided and passed on the whole axis (its whole-axis certificate)."""
    return all(r.whole_axis is not None and r.whole_axis.certified and r.whole_axis.passed
               for r in report.specs if r.type != "tracking")


def _local_search(problem, design, structure, lo, hi, budget_s, seed, gain_margin_db, margin_db, points,
                  tracking_share, posing_name):
    """:func:`qft.shaping.design_controller` with the free ranges narrowed to ``[10^lo, 10^hi]``, or None.

    The design keeps the full structure's values (a narrowed range is a
    sub-box of the structure's, so the design is one of the structure).
    """
    from ..controller import Free, Structure
    from ..shaping import design_controller

    if budget_s < 0.5:
        return None
    elements = list(structure.elements)
    for n, (i, j, _) in enumerate(structure.free):
        vals = list(elements[i].values)
        vals[j] = Free(float(10 ** lo[n]), float(10 ** hi[n]))
        elements[i] = replace(elements[i], values=tuple(vals))
    narrow = Structure(tuple(elements))
    try:
        found = design_controller(problem, design, narrow, time_budget_s=budget_s, seed=seed,
                                  margin_db=gain_margin_db, spec_margin_db=margin_db, points=points,
                                  tracking_share=tracking_share, posing=posing_name)
    except (DesignNotFoundError, QFTError):
        return None
    return replace(found, structure=structure)



def certify_structure(problem, design, structure=None, time_budget_s: float = 30.0, posing: str = "design-frequencies",
                      margin_db: float = 0.0, gain_margin_db: float = 0.0, tracking_share: float | None = None,
                      points: int = 1000, tolerance: float = 0.01, seed: int = 0, search_share: float = 0.3,
                      progress: Callable[[float], Any] | None = None,
                      max_boxes: int = 2_000_000, proof_points: int = 120,
                      stability_plants: int = 4, local_searches: tuple = (0.5, 0.7),
                      local_s: float = 0.08, relative_gain: bool = False,
                      cut_times: tuple = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8), pair=None,
                      whole_axis_decades: float = 0.0,
                      max_parameters: int = MAX_CERTIFIED_PARAMETERS) -> StructureCertificate:
    """Interval branch and bound over the structure's box: the best design and a certified lower bound.

    Parameters
    ----------
    problem : qft.spec.Problem
    design : qft.loop.Design
        Supplies the realization and, by default, the structure.
    structure : qft.controller.Structure, optional
        At most :data:`MAX_CERTIFIED_PARAMETERS` parameters with the gain.
    time_budget_s : float
        Wall-time budget in s (the global search first takes ``search_share``
        of it for an incumbent).
    posing : str
        Where the bounds are enforced (see :func:`qft.shaping.design_controller`).
    margin_db, gain_margin_db : float
        Weight margin (part of the bounds certified) and gain margin (used by
        the designs only) in dB.
    tolerance : float
        Relative gap ``upper/lower - 1`` at which the search stops.
    proof_points : int
        Frequencies taken from each densely judged spec's checker grid for
        the exclusion tests (:func:`qft.certify.structure_rows.proof_rows`).
    stability_plants : int
        Sampled plants whose interval Routh test discards destabilizing gains.
    local_searches, local_s : tuple of float, float
        At these fractions of the budget, while no design is known, the
        global search runs for ``local_s`` of the budget inside the open box
        of least lower bound (when it is at most a decade wide; widened): a
        design where the relaxed problem is feasible (budgets of 20 s or
        more).
    relative_gain : bool
        Also exclude with the loop gain at reference frequencies as the
        unknown (:meth:`_Enclosure.relative`): tighter boxes, 3 row passes.
    cut_times : tuple of float
        Fractions of the budget at which the controller at the centre of the
        open box of least lower bound (with the least gain the rows allow) is
        evaluated on the checker's grids; the grid points where it fails most
        become rows too (:func:`qft.certify.structure_rows.worst_grid_points`).
    pair : None, "auto" or tuple of int
        Branch on a free real zero and real pole as ``(p, r = z/p)``
        (free indices ``(zero, pole)``; ``auto``: :func:`_ratio_pair`): boxes
        thin across a nearly cancelling pair, enclosed exactly
        (:mod:`qft.certify.structure_pair`); every other test works on the
        enclosing box of free values (a superset: sound).
    whole_axis_decades : float
        Opt-in (default 0): rows for weight specs up to this many decades
        beyond the checker's dense grid, which the checker's whole-axis
        certificate judges (:func:`qft.certify.structure_rows.proof_rows`).
        Weight specs apply at every frequency, so these rows are necessary
        conditions of meeting them; a result using them is about the
        controllers that pass the check *and* meet every weight spec at
        every frequency (:attr:`StructureCertificate.claim`), which holds
        whatever the checker's whole-axis certificate does (it may fall back
        to the grid).  ``optimal`` then also needs the design's weight specs
        decided and passed on the whole axis by the checker.

    max_parameters : int
        Free parameters (with the gain) accepted; default
        :data:`MAX_CERTIFIED_PARAMETERS`.  More is allowed (the proof is the
        same) but the boxes needed grow exponentially with the dimension: an
        experiment, not a supported mode.

    Returns
    -------
    StructureCertificate

    Example
    -------
    A static plant ``P = 1`` with ``|1/(1 + L)| <= 0.5``: ``k >= 1`` exactly.

    >>> import numpy as np
    >>> from qft.controller import Element, Structure
    >>> from qft.expr import Expression
    >>> from qft.loop import Design
    >>> from qft.plant import Plant
    >>> from qft.spec import Problem, Spec
    >>> p = Problem("static", Plant.from_parameters(Expression.parse("1"), []), np.array([1.0]),
    ...             (Spec("output_disturbance", "od", weight=Expression.parse("0.5")),))
    >>> c = certify_structure(p, Design(controller_structure=Structure((Element("gain", ("auto",)),))))
    >>> c.status, round(c.upper_bound, 6), c.lower_bound <= c.upper_bound <= 1.01 * c.lower_bound
    ('optimal', 1.0, True)
    """
    from ..loop import high_frequency_gain
    from ..shaping import (
        ControllerDesign,
        _mode_text,
        _posing_of,
        _Problem,
        _realized_rational,
        _solve_gain,
        _stabilizing_pieces,
        admissible_gains,
        design_controller,
        verify_candidates,
    )

    t0 = time.perf_counter()
    structure = structure or design.controller_structure
    if structure is None or not structure.auto_gain:
        raise QFTError("controller: the certified search needs elements with 'gain: auto'")
    free = structure.free
    n_par = len(free) + 1
    if n_par > max_parameters:
        raise QFTError(f"controller: the certified search takes at most {max_parameters} parameters "
                       f"with the gain; this structure has {n_par}")
    posing_name, dense, dense_tracking, dense_types = _posing_of(posing, True, True)
    if tracking_share is None:
        designs_prefilter = bool(design.prefilter_synthesis or (design.prefilter_structure is not None
                                                                and not design.prefilter_structure.is_fixed))
        tracking_share = 0.8 if designs_prefilter else 1.0
    pre = _Problem(problem, dense, tracking_share=tracking_share, dense_tracking=dense_tracking,
                   spec_margin_db=margin_db, realization=design.realization, dense_types=dense_types)
    g_lo, g_hi = structure.gain_range
    g_lo, g_hi = max(g_lo, MIN_FREE), min(g_hi, MAX_FREE)
    if structure.gain_range != (0.0, math.inf):
        pre.gain_range = structure.gain_range
    hf_rng = getattr(structure, "hf_gain_range", (0.0, math.inf))
    if hf_rng != (0.0, math.inf) and hasattr(pre, "hf_range"):
        pre.hf_range = hf_rng
    bounder, certified, lo0, hi0 = _setup(problem, design, structure, posing_name, proof_points, stability_plants,
                                          pre, relative_gain, pair=pair, whole_axis_decades=whole_axis_decades)
    to_x, point_x = bounder.to_x, bounder.point_x
    cons = bounder.cons
    deadline = t0 + time_budget_s
    # an incumbent from the global search (a share of the budget)
    best = None
    best_cost = math.inf
    if search_share > 0 and free:
        try:
            best = design_controller(problem, design, structure, time_budget_s=search_share * time_budget_s,
                                     seed=seed, margin_db=gain_margin_db, spec_margin_db=margin_db,
                                     points=points, tracking_share=tracking_share, posing=posing_name)
            best_cost = math.log10(abs(best.hf_gain))
        except DesignNotFoundError:
            best = None
    if not free and best is None:
        found = verify_candidates(problem, design, structure, pre, [np.zeros(0)], gain_margin_db, posing_name,
                                  points, deadline, 0.0, None)
        if found.result is not None:
            x, k, m, expr, realized, report = found.result
            hf, rd = high_frequency_gain(realized)
            best = ControllerDesign(structure, (), float(k), expr, realized, hf, rd, report, 0,
                                    time.perf_counter() - t0, _mode_text(posing_name), m, posing_name, margin_db,
                                    False, 0)
            best_cost = math.log10(abs(hf))
    lower = bounder.lower

    # candidate shapes from box centres: their least admissible stabilizing gain, verified at the end
    cand: list = []
    cand_s: list = []                   # candidates from sampled points: verified after the box centres
    allowed: list = []                  # (lower bound, x) of sampled points the B&B's own point test allows
    sample_s = [0.0]                    # time spent on their exact least gains
    tried: set = set()

    def try_centre(blo, bhi):
        try_point(point_x(0.5 * (blo + bhi)))

    def sample_points(blo, bhi, n, keep=3):
        # points of a box the B&B's own point test allows (rows and stability: ~10 ms each), each also
        # snapped to the structure's limits it is near (optima often sit on a face of the box, where
        # random points never are); the cheapest few become candidates (their exact least gain)
        d = blo.size
        found = []
        near_lo, near_hi = blo <= lo0[:-1] + 1e-12, bhi >= hi0[:-1] - 1e-12
        for _ in range(n):
            y = blo + cut_rng.random(d) * (bhi - blo)
            variants = [y]
            for i in range(d):
                for flag, lim in ((near_lo, lo0), (near_hi, hi0)):
                    if flag[i]:
                        v = y.copy()
                        v[i] = lim[i]
                        variants.append(v)
            snap = np.where(near_hi, hi0[:-1], np.where(near_lo, lo0[:-1], y))
            if np.any(snap != y):
                variants.append(snap)
            for v in variants:
                c = lower(v, v)
                if math.isfinite(c) and c < best_cost - math.log10(1 + tolerance):
                    found.append((c, tuple(v)))     # allowed, and able to beat the incumbent
        for c, v in sorted(found)[:keep]:
            allowed.append((c, tuple(point_x(np.array(v)))))
            if sample_s[0] <= 0.1 * time_budget_s:        # each exact least gain: 0.1-1 s on a large family
                ts = time.perf_counter()
                try_point(point_x(np.array(v)), cand_s)
                sample_s[0] += time.perf_counter() - ts

    def try_point(x, into=None):
        into = cand if into is None else into
        key = tuple(np.round(x, 4))
        if key in tried or not free:
            return
        tried.add(key)
        shape = structure.expression(tuple(10 ** x), 1.0)
        k = _solve_gain(pre, problem, shape, gain_margin_db)
        if k is None:
            pieces = admissible_gains(problem, shape, gain_margin_db, _pre=pre)
            k = _stabilizing_pieces(pre, _realized_rational(pre, shape), pieces, gain_margin_db) if pieces else None
        if k is not None:
            real = _realized_rational(pre, shape)
            into.append((math.log10(k * abs(float(real.num[0] / real.den[0]))), tuple(x)))

    slo, shi = lo0[:-1], hi0[:-1]                       # the shape box; the gain is solved per box
    lb0 = lower(slo, shi)
    heap: list = [(lb0, 0, slo, shi)] if math.isfinite(lb0) else []
    counter = 1
    boxes = 1
    width0 = np.maximum(shi - slo, 1e-12)
    reserve = 0.15 * time_budget_s                       # the verification's share, kept while there is a candidate
    t_bnb, centre_s = time.perf_counter(), [0.0]
    cut_at = [t0 + f * time_budget_s for f in cut_times]
    extra: dict = {}
    cuts = 0
    cut_rng = np.random.default_rng(seed)
    local_at = [t0 + f * time_budget_s for f in local_searches]
    while heap and boxes < max_boxes:
        now = time.perf_counter()
        pending = any(c < best_cost - 1e-9 for c, _ in cand + cand_s) or (best is None and bool(allowed))
        if now > deadline - (reserve if pending else max(0.02 * time_budget_s, 0.25)):
            break
        if cut_at and now >= cut_at[0] and certified and heap:
            # cutting planes: at the open box of least lower bound, its centre (or a sampled point) with the
            # least gain the rows allow; where that controller fails the checker's grid, those grid points
            # become rows too
            cut_at.pop(0)
            _, _, clo, chi = heap[0]
            if free:
                # candidates near the open box of least lower bound (widened 4x in log, clipped)
                mid, half = 0.5 * (clo + chi), np.maximum(2.0 * (chi - clo), 0.05)
                sample_points(np.maximum(mid - half, lo0[:-1]), np.minimum(mid + half, hi0[:-1]), 12)
            xc = 0.5 * (clo + chi)
            lb_c = lower(xc, xc)
            for _ in range(12):                 # the centre, else sampled points of the box: one the rows allow
                if math.isfinite(lb_c):
                    break
                xc = clo + cut_rng.random(clo.size) * (chi - clo)
                lb_c = lower(xc, xc)
            if math.isfinite(lb_c):
                kc = 10 ** (lb_c - bounder.c0 - float(bounder.coef[:-1] @ xc))
                ce = structure.expression(tuple(10 ** point_x(xc)), kc)
                ce = design.realization.apply(ce) if design.realization is not None else ce
                added = 0
                for label, ws in worst_grid_points(problem, posing_name, ce).items():
                    new_w = [w for w in ws if w not in extra.get(label, ())]
                    extra[label] = tuple(extra.get(label, ())) + tuple(new_w)
                    added += len(new_w)
                if added:
                    bounder = _setup(problem, design, structure, posing_name, proof_points, stability_plants, pre,
                                     relative_gain, extra, pair, whole_axis_decades)[0]
                    cons, lower = bounder.cons, bounder.lower
                    cuts += added
            continue
        if local_at and now >= local_at[0] and free and best is None and time_budget_s >= 20 and \
                float(np.max(heap[0][3] - heap[0][2])) <= 1.0:
            # no design yet: the global search run inside the open box of least lower bound (at most a
            # decade wide, widened 4x in log, clipped to the structure's box), where the relaxed problem
            # is feasible
            local_at.pop(0)
            lb_l, _, llo, lhi = heap[0]
            mid, half = 0.5 * (llo + lhi), np.maximum(2.0 * (lhi - llo), 0.05)
            nlo, nhi = np.maximum(mid - half, lo0[:-1]), np.minimum(mid + half, hi0[:-1])
            sample_points(nlo, nhi, 24)
            xb = to_x(nlo, nhi)
            nlo, nhi = xb if xb is not None else (bounder.shape_box[0], bounder.shape_box[1])
            found_local = _local_search(problem, design, structure, nlo, nhi, min(local_s * time_budget_s,
                                        deadline - reserve - now), seed, gain_margin_db, margin_db, points,
                                        tracking_share, posing_name)
            if found_local is not None and math.log10(abs(found_local.hf_gain)) < best_cost:
                best, best_cost = found_local, math.log10(abs(found_local.hf_gain))
            continue
        lb, _, blo, bhi = heap[0]
        if lb >= best_cost - math.log10(1 + tolerance):
            break                                        # every open box is within tolerance of a design
        heapq.heappop(heap)
        if not free:
            heap.append((lb, counter, blo, bhi))         # nothing to split: the gain set is exact
            break
        if boxes % 64 == 1:
            # box centres as candidates, at most a tenth of the branch and bound's time (each solves the
            # exact admissible gain of one shape: ~0.1-0.3 s in a dense posing)
            if centre_s[0] <= 0.1 * (now - t_bnb):
                tc = time.perf_counter()
                try_centre(blo, bhi)
                centre_s[0] += time.perf_counter() - tc
            if progress:
                progress(min(1.0, (time.perf_counter() - t0) / time_budget_s))
        if not np.max(bhi - blo) > 1e-9:
            heapq.heappush(heap, (lb, counter, blo, bhi))   # cannot split further: stays open
            counter += 1
            break
        # split where the children's lower bounds rise most (ties: the widest side, relative to the box)
        best_split = None
        rel = (bhi - blo) / width0
        for n in np.argsort(-rel)[:2] if len(free) > 1 else [0]:
            if not bhi[n] - blo[n] > 1e-9 or rel[n] < 0.25 * rel.max():
                continue                 # only sides within a factor 4 of the widest: boxes stay round
            mid = 0.5 * (blo[n] + bhi[n])
            kids = []
            for a, b in ((blo[n], mid), (mid, bhi[n])):
                nlo, nhi = blo.copy(), bhi.copy()
                nlo[n], nhi[n] = a, b
                boxes += 1
                kids.append((max(lower(nlo, nhi), lb), nlo, nhi))
            score = min(k[0] for k in kids)
            if best_split is None or score > best_split[0]:
                best_split = (score, kids)
        for lbn, nlo, nhi in best_split[1] if best_split else []:
            if math.isfinite(lbn):
                heapq.heappush(heap, (lbn, counter, nlo, nhi))
                counter += 1
    def adopt(found, best, best_cost):
        """A verified candidate becomes the incumbent when its high-frequency gain is lower."""
        if found.result is not None:
            x, k, m, expr, realized, report = found.result
            hf, rd = high_frequency_gain(realized)
            if math.log10(abs(hf)) < best_cost:
                return (ControllerDesign(structure, tuple(float(v) for v in 10 ** np.asarray(x)), float(k), expr,
                                         realized, hf, rd, report, boxes, time.perf_counter() - t0,
                                         _mode_text(posing_name), m, posing_name, margin_db, False, 0),
                        math.log10(abs(hf)))
        return best, best_cost

    # verify the cheapest box-centre candidates that beat the incumbent
    cand.sort()
    better = [np.array(x) for c, x in cand if c < best_cost - 1e-9][:5]
    if better:
        found = verify_candidates(problem, design, structure, pre, better, gain_margin_db, posing_name, points,
                                  deadline, 0.0, None)
        best, best_cost = adopt(found, best, best_cost)
    # then the sampled points' candidates that beat the incumbent, within the budget (each check abandoned
    # at the budget's allowance)
    cand_s.sort()
    better_s = [np.array(x) for c, x in cand_s if c < best_cost - 1e-9][:3]
    hard = t0 + time_budget_s + max(0.02 * time_budget_s, 0.5) - 0.1
    if better_s and time.perf_counter() < hard - 0.5:
        found = verify_candidates(problem, design, structure, pre, better_s, gain_margin_db, posing_name, points,
                                  hard, 0.0, None, hard_deadline=hard)
        best, best_cost = adopt(found, best, best_cost)
    if best is None and allowed and bounder.pair is None and posing_name != "design-frequencies" and \
            margin_db == 0 and gain_margin_db == 0:
        # no design: the exact least gain fails between grid points, or the search's grid finds no gain (a
        # narrow window, e.g. 0.02 decades): the middle of the gain window the rows allow at the cheapest
        # allowed points, checked by the full checker
        for x in [np.array(v) for _, v in sorted(allowed)[:2]]:
            d_mid = _window_middle(problem, design, structure, bounder, x, posing_name, points,
                                   t0 + time_budget_s + max(0.02 * time_budget_s, 0.5) - 0.1, t0)
            if d_mid is not None:
                best, best_cost = d_mid, math.log10(abs(d_mid.hf_gain))
                break
    lb_open = min((h[0] for h in heap), default=math.inf)
    lb_log = min(lb_open, best_cost)
    lower_bound = 0.0 if not math.isfinite(lb_log) and not heap and best is None else \
        (10 ** lb_log if math.isfinite(lb_log) else 0.0)
    if not certified:
        lower_bound = 0.0                              # measured members: no certified claim
        status = "inconclusive"
    elif not heap and best is None:
        status = "infeasible"
    elif best is not None and lb_log >= best_cost - math.log10(1 + tolerance) - 1e-12 and \
            (whole_axis_decades <= 0 or _weight_specs_whole_axis(best.report)):
        # with rows beyond the grid the bound is about controllers meeting the weight specs at every
        # frequency: the design must be one of them (its whole-axis certificate decided and passed)
        status = "optimal"
    else:
        status = "inconclusive"
    if status == "infeasible":
        lower_bound = math.inf
    open_box = None
    if heap:
        _, _, blo, bhi = min(heap, key=lambda h: h[0])
        xb = to_x(blo, bhi)
        blo, bhi = xb if xb is not None else (blo, bhi)
        open_box = tuple((float(10 ** a), float(10 ** b)) for a, b in zip(blo, bhi))
    return StructureCertificate(status, best, float(lower_bound), None if best is None else float(abs(best.hf_gain)),
                                boxes, len(heap), time.perf_counter() - t0, posing_name, margin_db, (g_lo, g_hi),
                                tolerance, open_box, int(cons.a.size), whole_axis_decades > 0)

