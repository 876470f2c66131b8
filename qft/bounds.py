"""Exact QFT bounds on the nominal open loop ``L0 = C P0``.

At one design frequency write ``L0 = l exp(j psi)`` and, for each plant,
``r = P / P0``.  Every standard spec reads ``|(A + B L0) / (C + D L0)| <= W``,
which at a fixed phase ``psi`` is the quadratic inequality

    a l^2 + b l + c >= 0,   a = W^2 |D|^2 - |B|^2,
                            b = 2 Re[(W^2 conj(C) D - conj(A) B) exp(j psi)],
                            c = W^2 |C|^2 - |A|^2.

Its solution set on ``l > 0`` is an interval minus at most one open hole, so
each plant forbids at most three intervals of ``l``; the bound at that phase
is the exact union of every plant's forbidden intervals (several disjoint
intervals where the template makes it so).  No magnitude grid or search
window is involved.

Tracking uses every ordered pair ``(i, k)`` of plants with
``W = |TU| / |TL|`` on ``|T_i| / |T_k| = |q_k + L0| / |q_i + L0|`` with
``q = P0 / P``.  The maximum over ``k`` of ``|q_k + L0|`` is attained at a
vertex of the convex hull of ``{q_k}`` (a convex function on a polytope),
so ``k`` runs over the hull vertices only; ``i`` runs over all plants.  This
pruning is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SpecError
from .templates import compute_templates

__all__ = ["Bounds", "compute_bounds", "forbidden_intervals", "phase_grid", "spec_coefficients",
           "hull_vertices"]


def _readonly(a):
    a = np.array(a)
    a.setflags(write=False)
    return a


def phase_grid(phase_step_deg=1.0):
    """Phases of L0 in degrees on [-360, 0], both ends included."""
    step = float(phase_step_deg)
    if not np.isfinite(step) or step <= 0 or step > 90:
        raise SpecError(f"phase step must be in (0, 90] degrees, got {phase_step_deg!r}")
    n = 360.0 / step
    if abs(n - round(n)) > 1e-9 * n:
        raise SpecError(f"phase step must divide 360 degrees, got {phase_step_deg!r}")
    return np.linspace(-360.0, 0.0, int(round(n)) + 1)


def hull_vertices(points):
    """Indices of the vertices of the convex hull of complex ``points``.

    Andrew's monotone chain; collinear and repeated points are dropped, a
    degenerate hull (a point or a segment) returns its one or two extremes.
    """
    pts = np.asarray(points, dtype=complex)
    order = np.lexsort((pts.imag, pts.real))
    xs, ys = pts.real[order], pts.imag[order]
    if pts.size <= 2:
        return np.unique(order)

    def cross(o, a, b):
        return (xs[a] - xs[o]) * (ys[b] - ys[o]) - (ys[a] - ys[o]) * (xs[b] - xs[o])

    def chain(seq):
        out = []
        for idx in seq:
            while len(out) >= 2 and cross(out[-2], out[-1], idx) <= 0:
                out.pop()
            out.append(idx)
        return out

    lower = chain(range(len(order)))
    upper = chain(range(len(order) - 1, -1, -1))
    return np.unique(order[np.array(lower[:-1] + upper[:-1] or [0])])


def spec_coefficients(spec_type, P, P0, W):
    """``(A, B, C, D, W)`` rows of one spec at one frequency.

    ``P`` holds the plants at this frequency (complex, ``(n_plants,)``),
    ``P0`` the nominal.  For tracking, ``W`` is ``|TU|/|TL|`` and the rows are
    ordered plant pairs.
    """
    P = np.asarray(P, dtype=complex)
    r = P / P0
    one = np.ones_like(r)
    zero = np.zeros_like(r)
    if spec_type == "stability":
        return zero, r, one, r, W
    if spec_type == "output_disturbance":
        return one, zero, one, r, W
    if spec_type == "input_disturbance":
        return P, zero, one, r, W
    if spec_type == "control_effort":
        return zero, one / P0, one, r, W
    if spec_type == "tracking":
        k = hull_vertices(1.0 / r)
        ri = np.repeat(r, k.size)
        rk = np.tile(r[k], r.size)
        return ri, ri * rk, rk, ri * rk, W
    raise ValueError(f"unknown spec type {spec_type!r}")


def _candidates(A, B, C, D, W, psi):
    """Forbidden intervals of ``l`` per row and phase: ``(lo, hi)`` each ``(3, n, m)``.

    Slots: 0 = ``(0, x)``, 1 = a hole ``(x, y)``, 2 = ``(y, inf)``; NaN where absent.
    """
    W2 = float(W) ** 2
    a = (W2 * np.abs(D) ** 2 - np.abs(B) ** 2)[:, None]
    c = (W2 * np.abs(C) ** 2 - np.abs(A) ** 2)[:, None]
    K = W2 * np.conj(C) * D - np.conj(A) * B
    b = 2.0 * (np.outer(K.real, np.cos(psi)) - np.outer(K.imag, np.sin(psi)))
    a, c = np.broadcast_to(a, b.shape), np.broadcast_to(c, b.shape)

    lo = np.full((3,) + b.shape, np.nan)
    hi = np.full((3,) + b.shape, np.nan)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        disc = b * b - 4.0 * a * c
        sq = np.sqrt(np.maximum(disc, 0.0))
        q = -0.5 * (b + np.copysign(sq, b))
        x1, x2 = q / a, c / q
        r1, r2 = np.fmin(x1, x2), np.fmax(x1, x2)
        lin_root = -c / b
    two = disc > 0
    pos, neg, lin = a > 0, a < 0, a == 0

    # a > 0: forbidden between the roots
    m = pos & two & (r2 > 0)
    lo[1][m], hi[1][m] = np.maximum(r1[m], 0.0), r2[m]
    # a < 0: allowed between the roots, nothing allowed without two roots
    m = neg & two & (r1 > 0)
    lo[0][m], hi[0][m] = 0.0, r1[m]
    m = neg & two
    lo[2][m], hi[2][m] = np.maximum(r2[m], 0.0), np.inf
    m = neg & ~two
    lo[0][m], hi[0][m] = 0.0, np.inf
    # a == 0: b l + c >= 0
    m = lin & (b > 0) & (lin_root > 0)
    lo[0][m], hi[0][m] = 0.0, lin_root[m]
    m = lin & (b < 0)
    lo[2][m], hi[2][m] = np.maximum(lin_root[m], 0.0), np.inf
    m = lin & (b == 0) & (c < 0)
    lo[0][m], hi[0][m] = 0.0, np.inf
    return lo, hi


def _merge(phase, lo, hi):
    """Union of intervals per phase: sorted, disjoint ``(phase, lo, hi)``.

    Exact: values are compared through their ranks (integers), so merging
    never mixes up phases and never rounds an endpoint.
    """
    keep = hi > lo  # drops NaN (absent) and empty intervals
    phase, lo, hi = phase[keep], lo[keep], hi[keep]
    if lo.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0), np.zeros(0)
    values, inverse = np.unique(np.concatenate([lo, hi]), return_inverse=True)
    n = np.int64(values.size + 1)
    klo = phase.astype(np.int64) * n + inverse[: lo.size]
    khi = phase.astype(np.int64) * n + inverse[lo.size:]
    order = np.argsort(klo, kind="stable")
    klo, khi = klo[order], khi[order]
    run = np.maximum.accumulate(khi)
    start = np.ones(klo.size, dtype=bool)
    start[1:] = klo[1:] > run[:-1]
    first = np.flatnonzero(start)
    last = np.r_[first[1:], klo.size] - 1
    return (klo[first] // n).astype(int), values[klo[first] % n], values[run[last] % n]


def forbidden_intervals(spec_type, P, P0, W, psi):
    """Exact forbidden ``|L0|`` intervals (ratios) for one spec at one frequency.

    Parameters
    ----------
    spec_type : str
    P : complex array (n_plants,)
        Template at this frequency; ``P0`` the nominal plant (complex).
    W : float
        The bound (``|TU|/|TL|`` for tracking).
    psi : array (n_phases,)
        Phases of L0 in radians.

    Returns
    -------
    phase_index, lo, hi : arrays
        Disjoint open intervals ``lo < |L0| < hi`` (``0``/``inf`` for open ends),
        sorted by phase then ``lo``.
    """
    A, B, C, D, W = spec_coefficients(spec_type, P, P0, W)
    lo, hi = _candidates(A, B, C, D, W, np.asarray(psi, dtype=float))
    phase = np.broadcast_to(np.arange(lo.shape[2]), lo.shape)
    return _merge(phase.ravel(), lo.ravel(), hi.ravel())


@dataclass(frozen=True)
class Bounds:
    """Forbidden regions of ``|L0|`` per spec, design frequency and phase.

    The table holds one row per forbidden interval: ``label`` index into
    ``labels``, ``omega_index``, ``phase_index``, and the interval's ends in
    dB (``-inf``/``inf`` for open ends).  ``labels`` ends with ``"all"``, the
    intersection of every spec.
    """

    omega: np.ndarray
    phase_deg: np.ndarray
    labels: tuple
    label_index: np.ndarray
    omega_index: np.ndarray
    phase_index: np.ndarray
    lo_db: np.ndarray
    hi_db: np.ndarray

    def select(self, label="all", omega_index=None):
        """``(phase_deg, lo_db, hi_db)`` arrays of one label (and frequency)."""
        m = self.label_index == self.labels.index(label)
        if omega_index is not None:
            m &= self.omega_index == omega_index
        return self.phase_deg[self.phase_index[m]], self.lo_db[m], self.hi_db[m]

    def infeasible(self, label="all"):
        """``(omega, phase_deg)`` pairs where no magnitude of L0 is allowed."""
        m = ((self.label_index == self.labels.index(label))
             & np.isneginf(self.lo_db) & np.isposinf(self.hi_db))
        return [(float(self.omega[w]), float(self.phase_deg[p]))
                for w, p in zip(self.omega_index[m], self.phase_index[m])]

    def rows(self):
        """CSV rows ``spec, omega, phase_deg, forbidden_lo_db, forbidden_hi_db``."""
        return [(self.labels[s], float(self.omega[w]), float(self.phase_deg[p]), float(lo), float(hi))
                for s, w, p, lo, hi in zip(self.label_index, self.omega_index, self.phase_index,
                                           self.lo_db, self.hi_db)]


def compute_bounds(problem, phase_step_deg=1.0, templates=None):
    """Exact bounds of every spec of ``problem`` and their intersection ``"all"``.

    Parameters
    ----------
    problem : qft.spec.Problem
    phase_step_deg : float
        Phase grid spacing in degrees on [-360, 0]; must divide 360.
    templates : qft.templates.TemplateSet, optional
        Precomputed templates at the design frequencies.

    Returns
    -------
    Bounds

    Example
    -------
    >>> b = compute_bounds(load_spec("specs/pitch.yaml"))   # doctest: +SKIP
    >>> b.select("all", omega_index=0)                      # doctest: +SKIP
    """
    phase_deg = phase_grid(phase_step_deg)
    psi = np.radians(phase_deg)
    tpl = templates if templates is not None else compute_templates(problem)
    labels = tuple(s.label for s in problem.specs) + ("all",)
    parts = []
    for j, omega in enumerate(tpl.omega):
        P, P0 = tpl.values[:, j], tpl.nominal[j]
        per_freq = []
        for s_idx, spec in enumerate(problem.specs):
            if not spec.applies(omega)[0]:
                continue
            W = float(spec.limit(omega))
            ph, lo, hi = forbidden_intervals(spec.type, P, P0, W, psi)
            parts.append((s_idx, j, ph, lo, hi))
            per_freq.append((ph, lo, hi))
        if per_freq:
            ph, lo, hi = (np.concatenate(x) for x in zip(*per_freq))
            parts.append((len(labels) - 1, j) + _merge(ph, lo, hi))
    cols = [[], [], [], [], []]
    for s_idx, j, ph, lo, hi in parts:
        cols[0].append(np.full(ph.size, s_idx))
        cols[1].append(np.full(ph.size, j))
        cols[2].append(ph)
        cols[3].append(lo)
        cols[4].append(hi)
    cat = [np.concatenate(c) if c else np.zeros(0) for c in cols]
    # sort rows by label, omega, phase, lo for a stable, readable table
    order = np.lexsort((cat[3], cat[2], cat[1], cat[0]))
    with np.errstate(divide="ignore"):
        lo_db, hi_db = 20.0 * np.log10(cat[3][order]), 20.0 * np.log10(cat[4][order])
    return Bounds(_readonly(tpl.omega), _readonly(phase_deg), labels,
                  _readonly(cat[0][order].astype(int)), _readonly(cat[1][order].astype(int)),
                  _readonly(cat[2][order].astype(int)), _readonly(lo_db), _readonly(hi_db))
