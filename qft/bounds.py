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


def _lexi(real, imag):
    """Complex keys ``real + j imag`` (numpy orders complex numbers lexicographically)."""
    z = np.empty(np.shape(real), dtype=complex)
    z.real, z.imag = real, imag
    return z


def _roots(a, b, c):
    """Both real roots of ``a x^2 + b x + c`` (``disc >= 0``), cancellation-free, ordered."""
    q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0)), b))
    x1, x2 = q / a, c / q
    return np.fmin(x1, x2), np.fmax(x1, x2)


def _pieces(A, B, C, D, W, psi):
    """Forbidden intervals of ``l = |L0|`` for one spec at one frequency.

    Returns ``low`` and ``high`` (per phase: every row's forbidden ``(0, x)``
    merge into ``(0, low)``, every ``(y, inf)`` into ``(high, inf)``) and the
    holes ``(phase_index, lo, hi)`` with ``0 < lo < hi < inf``.

    Rows split by the signs of ``a`` and ``c``, which do not depend on the phase:

    - ``a > 0, c > 0``: both roots have the sign of ``-b``: a hole where
      ``b < -2 sqrt(a c)`` (only those phases are evaluated);
    - ``a > 0, c <= 0``: ``(0, r2)``;
    - ``a < 0``: allowed ``[r1, r2]`` with real roots, else nothing allowed;
    - ``a = 0``: ``b l + c >= 0``.
    """
    W2 = float(W) ** 2
    a = W2 * np.abs(D) ** 2 - np.abs(B) ** 2
    c = W2 * np.abs(C) ** 2 - np.abs(A) ** 2
    K = W2 * np.conj(C) * D - np.conj(A) * B
    cos, sin = np.cos(psi), np.sin(psi)
    m = psi.size
    low, high = np.zeros(m), np.full(m, np.inf)
    holes = (np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0))

    def rows_b(rows):
        k = K[rows]
        return a[rows][:, None], 2.0 * (np.outer(k.real, cos) - np.outer(k.imag, sin)), c[rows][:, None]

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rows = (a > 0) & (c > 0)
        if rows.any():
            ar, b, cr = rows_b(rows)
            i, k = np.nonzero(b < -2.0 * np.sqrt(ar * cr))
            r1, r2 = _roots(ar[i, 0], b[i, k], cr[i, 0])
            holes = (k, r1, r2)
        rows = (a > 0) & (c <= 0)
        if rows.any():
            ar, b, cr = rows_b(rows)
            _, r2 = _roots(ar, b, cr)
            low = np.fmax(low, r2.max(axis=0, initial=0.0))
        rows = a < 0
        if rows.any():
            ar, b, cr = rows_b(rows)
            two = b * b - 4.0 * ar * cr > 0
            r1, r2 = _roots(ar, b, cr)
            low = np.maximum(low, np.where(two, np.maximum(r1, 0.0), np.inf).max(axis=0))
            high = np.minimum(high, np.where(two, np.maximum(r2, 0.0), np.inf).min(axis=0))
        rows = a == 0
        if rows.any():
            _, b, cr = rows_b(rows)
            root = np.maximum(-cr / b, 0.0)
            low = np.maximum(low, np.where(b > 0, root, np.where((b == 0) & (cr < 0), np.inf, 0.0)).max(axis=0))
            high = np.minimum(high, np.where(b < 0, root, np.inf).min(axis=0))
    return low, high, holes


def _merge(ph, lo, hi):
    """Union of intervals per phase: sorted, disjoint ``(phase_index, lo, hi)``.

    Exact: one sort on the lexicographic keys ``(phase, lo)`` and a running
    lexicographic maximum of ``(phase, hi)``; no endpoint is rounded.
    """
    keep = hi > lo
    ph, lo, hi = ph[keep], lo[keep], hi[keep]
    if lo.size == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0)
    order = np.argsort(_lexi(ph, lo), kind="stable")
    ph, lo, hi = ph[order], lo[order], hi[order]
    run = np.maximum.accumulate(_lexi(ph, hi))
    start = np.ones(ph.size, dtype=bool)
    start[1:] = (ph[1:] != ph[:-1]) | (lo[1:] > run[:-1].imag)
    first = np.flatnonzero(start)
    last = np.r_[first[1:], ph.size] - 1
    return ph[first], lo[first], run[last].imag


def _assemble(low, high, holes):
    idx = np.arange(low.size)
    ph = np.concatenate([idx, holes[0], idx])
    lo = np.concatenate([np.zeros(low.size), holes[1], high])
    hi = np.concatenate([low, holes[2], np.full(low.size, np.inf)])
    return _merge(ph, lo, hi)


def union(*flat):
    """Exact union of several ``(phase_index, lo, hi)`` interval lists."""
    return _merge(*(np.concatenate(x) for x in zip(*flat)))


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
    return _assemble(*_pieces(A, B, C, D, W, np.atleast_1d(np.asarray(psi, dtype=float))))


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
            parts.append((len(labels) - 1, j) + union(*per_freq))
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
