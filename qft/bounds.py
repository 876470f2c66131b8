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
from typing import TYPE_CHECKING, Any

import numpy as np

from ._arrays import readonly
from .errors import SpecError
from .limits import check_bounds_work
from .spectypes import SPEC_TABLE, TRACKING
from .templates import compute_templates

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike

    from .spec import Problem
    from .templates import TemplateSet

    #: ``(segment_index, lo, hi)``: disjoint open intervals ``lo < |L0| < hi`` (ratios) per segment.
    Intervals = tuple[np.ndarray, np.ndarray, np.ndarray]

__all__ = ["Bounds", "compute_bounds", "forbidden_intervals", "phase_grid", "spec_coefficients",
           "hull_vertices"]


def phase_grid(phase_step_deg: float = 1.0) -> np.ndarray:
    """Phases of L0 in degrees on [-360, 0], both ends included.

    Parameters
    ----------
    phase_step_deg : float
        Grid spacing in degrees, in (0, 90], dividing 360.

    Returns
    -------
    np.ndarray
        Float array of ``360 / phase_step_deg + 1`` phases in degrees.

    Raises
    ------
    qft.errors.SpecError
        When the step is not finite, outside (0, 90] or does not divide 360.

    Example
    -------
    >>> phase_grid(90).tolist()
    [-360.0, -270.0, -180.0, -90.0, 0.0]
    """
    step = float(phase_step_deg)
    if not np.isfinite(step) or step <= 0 or step > 90:
        raise SpecError(f"phase step must be in (0, 90] degrees, got {phase_step_deg!r}")
    n = 360.0 / step
    if abs(n - round(n)) > 1e-9 * n:
        raise SpecError(f"phase step must divide 360 degrees, got {phase_step_deg!r}")
    return np.linspace(-360.0, 0.0, int(round(n)) + 1)


#: Above this many points :func:`hull_vertices` uses Qhull (scipy) instead of the Python monotone
#: chain.  Below it the chain is faster than importing ``scipy.spatial`` (about 0.2 s cold, most of
#: a small ``qft check``); above it Qhull's speed per call wins.
HULL_QHULL_MIN = 512


def hull_vertices(points: ArrayLike) -> np.ndarray:
    """Indices of the vertices of the convex hull of complex ``points``.

    Andrew's monotone chain (Qhull above :data:`HULL_QHULL_MIN` points);
    collinear and repeated points are dropped, a degenerate hull (a point or
    a segment) returns its one or two extremes.

    Parameters
    ----------
    points : array_like of complex, shape (n,)
        Points of the complex plane (no unit: the bound engine passes ``P0/P``).

    Returns
    -------
    np.ndarray
        Integer indices into ``points`` of the hull's vertices, ascending.

    Example
    -------
    The corners of the unit square, an inner point and an edge midpoint:

    >>> hull_vertices([0, 1, 1 + 1j, 1j, 0.5 + 0.5j, 0.5]).tolist()
    [0, 1, 2, 3]
    """
    pts = np.asarray(points, dtype=complex)
    if pts.size > HULL_QHULL_MIN:
        from scipy.spatial import ConvexHull, QhullError

        try:
            return np.unique(ConvexHull(np.c_[pts.real, pts.imag]).vertices)
        except (QhullError, ValueError):
            pass                                   # collinear or degenerate: the monotone chain below
    order = np.lexsort((pts.imag, pts.real))
    xs, ys = pts.real[order].tolist(), pts.imag[order].tolist()    # Python floats: the same IEEE arithmetic, faster
    if pts.size <= 2:
        return np.unique(order)

    def cross(o, a, b):
        return (xs[a] - xs[o]) * (ys[b] - ys[o]) - (ys[a] - ys[o]) * (xs[b] - xs[o])

    def chain(seq):
        out: list[int] = []
        for idx in seq:
            while len(out) >= 2 and cross(out[-2], out[-1], idx) <= 0:
                out.pop()
            out.append(idx)
        return out

    lower = chain(range(len(order)))
    upper = chain(range(len(order) - 1, -1, -1))
    return np.unique(order[np.array(lower[:-1] + upper[:-1] or [0])])


def spec_coefficients(spec_type: str, P: ArrayLike, P0: complex, W: Any) -> tuple[Any, ...]:
    """``(A, B, C, D, W)`` rows of one spec at one frequency.

    ``P`` holds the plants at this frequency (complex, ``(n_plants,)``),
    ``P0`` the nominal.  For tracking, ``W`` is ``|TU|/|TL|`` and the rows are
    ordered plant pairs.

    Parameters
    ----------
    spec_type : str
        A spec type of :data:`qft.spectypes.SPEC_TABLE` (``stability``,
        ``tracking`` ...).
    P : array_like of complex, shape (n_plants,)
        Plant responses at this frequency.
    P0 : complex
        The nominal plant's response at this frequency.
    W : float or np.ndarray
        The bound as a magnitude ratio (not dB); returned unchanged.

    Returns
    -------
    tuple
        ``(A, B, C, D, W)``: complex coefficient arrays, one row per plant
        (tracking: per ordered pair ``(i, k)``, ``k`` over the hull vertices
        of ``P0/P``), and ``W``.

    Raises
    ------
    ValueError
        For an unknown spec type.

    Example
    -------
    Stability ``|L/(1+L)|``: ``A = 0``, ``B = r``, ``C = 1``, ``D = r``:

    >>> A, B, C, D, W = spec_coefficients("stability", [2.0], 1.0, 1.2)
    >>> [complex(x[0]) for x in (A, B, C, D)], W
    ([0j, (2+0j), (1+0j), (2+0j)], 1.2)
    """
    P = np.asarray(P, dtype=complex)
    r = P / P0
    if spec_type == TRACKING:
        ri, rk = _tracking_pairs(r, hull_vertices(1.0 / r))
        return ri, ri * rk, rk, ri * rk, W
    kind = SPEC_TABLE.get(spec_type)
    if kind is None or kind.coefficients is None:
        raise ValueError(f"unknown spec type {spec_type!r}")
    return (*kind.coefficients(P, P0, r), W)


def _tracking_pairs(r, k):
    """Rows (i, k): i over every plant (major), k over the hull vertices (minor)."""
    return np.repeat(r, k.size), np.tile(r[k], r.size)


def _upper_envelope_mask(q, psi):
    """``(len(q), len(psi))``: may ``|q_k + l e^{j psi}|`` be the largest over k for some l > 0?

    ``|q + l u|^2 = l^2 + l A + B`` with ``A = 2 Re(q conj(u))``, ``B = |q|^2``:
    the common ``l^2`` drops out, so k matters only where its line ``A_k l + B_k``
    is on the upper envelope of the lines for some ``l > 0``.  A pair whose k is
    off the envelope forbids a subset of what the envelope's pairs forbid, so
    skipping it leaves the bound unchanged.  The test keeps ties and carries a
    relative slack of 1e-9, so it can only keep too many lines, never too few.
    """
    A = 2.0 * (np.outer(q.real, np.cos(psi)) + np.outer(q.imag, np.sin(psi)))   # (H, m)
    B = np.abs(q) ** 2
    dA = A[:, None, :] - A[None, :, :]                     # A_k - A_j
    dB = (B[None, :] - B[:, None])[:, :, None]             # B_j - B_k
    with np.errstate(divide="ignore", invalid="ignore"):
        t = dB / dA
    slack = 1e-9 * (np.abs(B).max() + 1.0)
    lower = np.where(dA > 0, t, -np.inf).max(axis=1)
    upper = np.where(dA < 0, t, np.inf).min(axis=1)
    never = ((dA == 0) & (dB > slack)).any(axis=1)
    return ~never & (np.maximum(lower, 0.0) <= upper + slack * (1.0 + np.abs(upper))) & (upper > -slack)


def _upper_envelope_rows(q, psi):
    """:func:`_upper_envelope_mask` of one phase per row: ``q`` ``(G, H)``, ``psi`` ``(G,)`` -> ``(G, H)``.

    The same formulas, the phase of row ``g`` for the lines of row ``g``.
    """
    A = 2.0 * (q.real * np.cos(psi)[:, None] + q.imag * np.sin(psi)[:, None])   # (G, H)
    B = np.abs(q) ** 2
    dA = A[:, :, None] - A[:, None, :]                     # A_k - A_j
    dB = B[:, None, :] - B[:, :, None]                     # B_j - B_k
    with np.errstate(divide="ignore", invalid="ignore"):
        t = dB / dA
    slack = (1e-9 * (np.abs(B).max(axis=1) + 1.0))[:, None]
    lower = np.where(dA > 0, t, -np.inf).max(axis=2)
    upper = np.where(dA < 0, t, np.inf).min(axis=2)
    never = ((dA == 0) & (dB > slack[:, :, None])).any(axis=2)
    return ~never & (np.maximum(lower, 0.0) <= upper + slack * (1.0 + np.abs(upper))) & (upper > -slack)


def _nonzero2(mask):
    """``np.nonzero`` of a 2-D mask, the same row-major pairs, through ``flatnonzero`` (several times faster)."""
    idx = np.flatnonzero(mask)
    i = idx // mask.shape[1]
    return i, idx - i * mask.shape[1]


def _lexi(real, imag):
    """Complex keys ``real + j imag`` (numpy orders complex numbers lexicographically)."""
    z = np.empty(np.shape(real), dtype=complex)
    z.real, z.imag = real, imag
    return z


def _pieces(A, B, C, D, W, psi, group, n_groups, mask=None, row_phase=False):
    """Forbidden intervals of ``l = |L0|`` of many rows over a phase grid.

    Rows belong to groups (design frequencies), ``group`` ascending; ``W`` is
    per row or scalar.  Returns ``low`` and ``high``, shape
    ``(n_groups * n_phases,)`` (per segment ``g * n_phases + phase``, every
    row's forbidden ``(0, x)`` merged into ``(0, low)`` and every ``(y, inf)``
    into ``(high, inf)``), and the holes ``(segment, lo, hi)``,
    ``0 < lo < hi < inf``.  Rows split by the signs of ``a`` and ``c``, which
    do not depend on the phase:

    - ``a > 0, c > 0``: both roots have the sign of ``-b``: a hole where
      ``b < -2 sqrt(a c)`` (roots are computed only there);
    - ``a > 0, c <= 0``: ``(0, r2)``;
    - ``a < 0``: allowed ``[r1, r2]`` with real roots, else nothing allowed;
    - ``a = 0``: ``b l + c >= 0``.

    ``mask`` (rows x phases), when given, marks the rows that can matter at
    each phase; the others are ignored.  With ``row_phase``, ``psi`` holds one
    phase per group (a loop's own phase at each frequency) and there is one
    segment per group.
    """
    W2 = np.asarray(W, dtype=float) ** 2
    a = W2 * np.abs(D) ** 2 - np.abs(B) ** 2
    c = W2 * np.abs(C) ** 2 - np.abs(A) ** 2
    K = W2 * np.conj(C) * D - np.conj(A) * B
    m = 1 if row_phase else psi.size
    cos, sin = np.cos(psi), np.sin(psi)
    low, high = np.zeros((n_groups, m)), np.full((n_groups, m), np.inf)
    holes = (np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0))

    def coefficients(rows):
        k = K[rows]
        if row_phase:
            g = group[rows]
            b = (2.0 * (k.real * cos[g] - k.imag * sin[g]))[:, None]
        else:
            b = 2.0 * (np.outer(k.real, cos) - np.outer(k.imag, sin))
        return a[rows][:, None], b, c[rows][:, None]

    def reduce(values, rows, ufunc, out, neutral):
        if mask is not None:
            values = np.where(mask[rows], values, neutral)
        g = group[rows]
        first = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
        out[g[first]] = ufunc(out[g[first]], ufunc.reduceat(values, first, axis=0))

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rows = np.flatnonzero((a > 0) & (c > 0))
        if rows.size:
            ar, b, cr = coefficients(rows)
            cand = b < -2.0 * np.sqrt(ar * cr)
            if mask is not None:
                cand &= mask[rows]
            i, k = _nonzero2(cand)
            bb, aa, cc = b[i, k], ar[i, 0], cr[i, 0]
            q = 0.5 * (np.sqrt(bb * bb - 4.0 * aa * cc) - bb)      # b < 0: no cancellation
            x1, x2 = q / aa, cc / q
            holes = (group[rows][i] * m + k, np.minimum(x1, x2), np.maximum(x1, x2))
        rows = np.flatnonzero((a > 0) & (c <= 0))
        if rows.size:
            ar, b, cr = coefficients(rows)
            q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(b * b - 4.0 * ar * cr, 0.0)), b))
            r2 = np.nan_to_num(np.fmax(q / ar, cr / q), nan=0.0)
            reduce(r2, rows, np.maximum, low, 0.0)
        rows = np.flatnonzero(a < 0)
        if rows.size:
            ar, b, cr = coefficients(rows)
            disc = b * b - 4.0 * ar * cr
            two = disc > 0
            q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(disc, 0.0)), b))
            x1, x2 = q / ar, cr / q
            r1, r2 = np.fmin(x1, x2), np.fmax(x1, x2)
            reduce(np.where(two, np.maximum(r1, 0.0), np.inf), rows, np.maximum, low, 0.0)
            reduce(np.where(two, np.maximum(r2, 0.0), np.inf), rows, np.minimum, high, np.inf)
        rows = np.flatnonzero(a == 0)
        if rows.size:
            _, b, cr = coefficients(rows)
            root = np.maximum(-cr / b, 0.0)
            reduce(np.where(b > 0, root, np.where((b == 0) & (cr < 0), np.inf, 0.0)), rows, np.maximum, low, 0.0)
            reduce(np.where(b < 0, root, np.inf), rows, np.minimum, high, np.inf)
    return low.ravel(), high.ravel(), holes


def _segment_order(ph, lo):
    """Indices sorting by ``(segment, lo)``: ``lo`` first, then a stable sort by segment.

    The segment sort is a radix sort (numpy's stable sort of 16-bit integers) when the
    segment indices fit, about 3x faster than a comparison sort of the pairs; the order
    within equal ``(segment, lo)`` pairs is immaterial to a union.
    """
    order = np.argsort(lo)
    seg = ph[order]
    if seg.size and 0 <= seg.min() and seg.max() <= np.iinfo(np.int16).max:
        seg = seg.astype(np.int16)
    return order[np.argsort(seg, kind="stable")]


def _merge(ph, lo, hi, presorted=False):
    """Union of intervals per segment: sorted, disjoint ``(segment, lo, hi)``.

    Exact: one sort on the lexicographic keys ``(segment, lo)`` and a running
    lexicographic maximum of ``(segment, hi)``; no endpoint is rounded.
    """
    keep = hi > lo
    ph, lo, hi = ph[keep], lo[keep], hi[keep]
    if lo.size == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0)
    if not presorted:
        order = _segment_order(ph, lo)
        ph, lo, hi = ph[order], lo[order], hi[order]
    run = np.maximum.accumulate(_lexi(ph, hi))
    start = np.ones(ph.size, dtype=bool)
    start[1:] = (ph[1:] != ph[:-1]) | (lo[1:] > run[:-1].imag)
    first = np.flatnonzero(start)
    last = np.r_[first[1:], ph.size] - 1
    return ph[first], lo[first], run[last].imag


def _assemble(low, high, holes):
    """Disjoint intervals from per-segment ``(0, low)``, ``(high, inf)`` and holes.

    Holes inside ``(0, low]`` or ``[high, inf)`` are dropped first, so only
    the holes need sorting; ``(0, low)`` then sorts first in its segment and
    ``(high, inf)`` last.
    """
    ph, lo, hi = holes
    keep = (hi > low[ph]) & (lo < high[ph]) & (hi > lo)
    ph, lo, hi = ph[keep], lo[keep], hi[keep]
    order = _segment_order(ph, lo)                              # by segment, then lo
    ph, lo, hi = ph[order], lo[order], hi[order]
    n = low.size
    counts = np.bincount(ph, minlength=n)
    start = np.r_[0, np.cumsum(counts + 2)[:-1]]               # each segment: low, holes..., high
    out_ph, out_lo, out_hi = np.empty(ph.size + 2 * n, dtype=np.intp), np.empty(ph.size + 2 * n), \
        np.empty(ph.size + 2 * n)
    idx = np.arange(n)
    out_ph[start], out_lo[start], out_hi[start] = idx, 0.0, low
    pos = start[ph] + 1 + (np.arange(ph.size) - np.r_[0, np.cumsum(counts)[:-1]][ph])
    out_ph[pos], out_lo[pos], out_hi[pos] = ph, lo, hi
    end = start + counts + 1
    out_ph[end], out_lo[end], out_hi[end] = idx, high, np.inf
    return _merge(out_ph, out_lo, out_hi, presorted=True)


def union(*flat: Intervals) -> Intervals:
    """Exact union of several ``(phase_index, lo, hi)`` interval lists.

    Parameters
    ----------
    *flat : (np.ndarray, np.ndarray, np.ndarray)
        Interval lists ``(segment_index, lo, hi)``; ``lo``, ``hi`` as
        magnitude ratios of ``|L0|`` (``0``/``inf`` for open ends).

    Returns
    -------
    segment_index, lo, hi : np.ndarray
        Disjoint intervals sorted by segment, then ``lo``; touching or
        overlapping intervals are merged, empty ones dropped.

    Example
    -------
    >>> seg, lo, hi = union((np.array([0]), np.array([1.0]), np.array([3.0])),
    ...                     (np.array([0, 1]), np.array([2.0, 5.0]), np.array([4.0, 6.0])))
    >>> seg.tolist(), lo.tolist(), hi.tolist()
    ([0, 1], [1.0, 5.0], [4.0, 6.0])
    """
    return _merge(*(np.concatenate(x) for x in zip(*flat)))


#: Rows x phases of one block of the bound engine.  Bounds are computed block
#: by block (a block's ``(0, low)``, ``(high, inf)`` and holes combine exactly
#: with the others': max, min and union), so peak memory stays near
#: ``BLOCK_VALUES`` x ~50 bytes (~100 MB) whatever the number of plants.
BLOCK_VALUES = 2_000_000


def _row_blocks(n_rows, n_phases):
    """Contiguous row ranges of at most :data:`BLOCK_VALUES` rows x phases each."""
    step = max(1, BLOCK_VALUES // max(n_phases, 1))
    return [(i, min(i + step, n_rows)) for i in range(0, n_rows, step)]


def spec_pieces(spec_type: str, P: ArrayLike, P0: ArrayLike, W: ArrayLike, psi: ArrayLike, own_phase: bool = False,
                hulls: Sequence[np.ndarray] | None = None, prune: bool = True,
                neighbours: Sequence[np.ndarray] | None = None
                ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    """``(low, high, holes)`` of one spec at several frequencies at once.

    ``P`` is ``(n_plants, n_freqs)`` (or ``(n_plants,)``), ``P0`` and ``W`` one
    value per frequency.  Segments are ``freq_index * len(psi) + phase_index``;
    with ``own_phase``, ``psi`` is one phase per frequency and segments are the
    frequency indices.  ``hulls`` may hold each frequency's hull vertices of
    ``P0/P`` (tracking), when the caller has them already.

    The rows (plants, or plant pairs for tracking) are processed in blocks of
    at most :data:`BLOCK_VALUES` rows x phases.  Exact: the lower ends of the
    forbidden ``(0, x)`` pieces combine by ``max``, the upper ``(y, inf)`` by
    ``min`` and the holes by union, all associative, so the blocking changes
    no endpoint (a test compares blocked and unblocked results).

    Parameters
    ----------
    spec_type : str
        A spec type of :data:`qft.spectypes.SPEC_TABLE`.
    P : array_like of complex, shape (n_plants, n_freqs) or (n_plants,)
        Plant responses; row 0 need not be the nominal (``P0`` is given).
    P0 : array_like of complex, shape (n_freqs,)
        The nominal plant's response at each frequency.
    W : array_like of float, shape (n_freqs,)
        The bound at each frequency, a magnitude ratio (tracking:
        ``|TU|/|TL|``).
    psi : array_like of float
        Phases of L0 in radians: the grid ``(n_phases,)``, or with
        ``own_phase`` one phase per frequency ``(n_freqs,)``.
    own_phase : bool
        Whether ``psi`` holds one phase per frequency.
    hulls : sequence of np.ndarray, optional
        Per frequency, integer indices of the hull vertices of ``P0/P``
        (tracking only; computed when not given).
    prune : bool
        On a phase grid (not ``own_phase``), evaluate each row only on the
        phases where it can matter (:func:`_pruned_pieces`: power-diagram
        cells for the plant-wise specs, the Voronoi cell of the plant nearest
        ``-L0`` and the upper envelope of the farthest for tracking).  The
        result is identical to ``prune=False`` (every row at every phase):
        the dropped rows provably add nothing.
    neighbours : sequence of np.ndarray, optional
        Per frequency, :func:`qft.raycells.neighbours` of ``P0/P`` (shared by
        the specs of one problem; computed when needed and not given).

    Returns
    -------
    low : np.ndarray
        Per segment, every forbidden ``(0, x)`` merged into ``(0, low)``
        (ratio; 0 when none).
    high : np.ndarray
        Per segment, every forbidden ``(y, inf)`` merged into
        ``(high, inf)`` (ratio; inf when none).
    holes : (np.ndarray, np.ndarray, np.ndarray)
        ``(segment_index, lo, hi)``, forbidden ``lo < |L0| < hi`` with
        ``0 < lo < hi < inf``, not merged.

    Example
    -------
    One plant, stability with W = 1.2, at -180 deg: ``|l/(1 - l)| <= 1.2``
    forbids ``6/11 < l < 6``:

    >>> low, high, (seg, lo, hi) = spec_pieces("stability", [1.0], [1.0], [1.2], [np.pi])
    >>> low.tolist(), high.tolist(), [round(float(x), 6) for x in (lo[0], hi[0])]
    ([0.0], [inf], [0.545455, 6.0])
    """
    psi = np.atleast_1d(np.asarray(psi, dtype=float))
    P = np.asarray(P, dtype=complex)
    P = P[:, None] if P.ndim == 1 else P
    n_groups = P.shape[1]
    P0 = np.broadcast_to(np.asarray(P0, dtype=complex), P.shape[1:])
    W = np.broadcast_to(np.asarray(W, dtype=float), P.shape[1:])
    if prune and not own_phase and psi.size >= PRUNE_MIN_PHASES and \
            (spec_type == TRACKING or P.shape[0] >= DEEP_MIN_SITES):
        # (a few plants of a plant-wise spec: evaluating every one everywhere is cheaper than the diagrams)
        return _pruned_pieces(spec_type, P, P0, W, psi, hulls, neighbours)
    if own_phase and P.shape[0] * n_groups * max(len(hulls[0]) if hulls is not None and len(hulls) else 1, 1) \
            <= BLOCK_VALUES:
        return _own_phase_pieces(spec_type, P, P0, W, psi, hulls)
    m = 1 if own_phase else psi.size
    low, high = np.zeros(n_groups * m), np.full(n_groups * m, np.inf)
    holes: list = []
    pending: list = []                        # row batches not yet evaluated: (A, B, C, D, g, mask)
    state = {"pending_values": 0, "held": 0}

    def flush():
        nonlocal low, high
        if not pending:
            return
        A, B, C, D = (np.concatenate([b[k] for b in pending]) for k in range(4))
        group = np.concatenate([np.full(b[0].size, b[4]) for b in pending])
        masks = [b[5] for b in pending]
        mask = None if masks[0] is None else np.concatenate(masks)
        pending.clear()
        state["pending_values"] = 0
        lo_, hi_, h = _pieces(A, B, C, D, W[group], psi, group, n_groups, mask, row_phase=own_phase)
        np.maximum(low, lo_, out=low)
        np.minimum(high, hi_, out=high)
        holes.append(h)
        state["held"] += h[0].size
        if state["held"] > BLOCK_VALUES:        # keep the holes merged (a union), so memory stays bounded
            merged = _merge(*(np.concatenate(x) for x in zip(*holes)))
            holes[:] = [merged]
            state["held"] = merged[0].size

    def add(A, B, C, D, g, mask=None):
        # rows of one frequency; batches of several frequencies are evaluated together (group ascending)
        if state["pending_values"] + A.size * m > BLOCK_VALUES:
            flush()
        pending.append((A, B, C, D, g, mask))
        state["pending_values"] += A.size * m

    for g in range(n_groups):
        if spec_type == TRACKING:
            r = P[:, g] / P0[g]
            q = 1.0 / r
            k = hull_vertices(q) if hulls is None else hulls[g]
            if own_phase:
                # one phase: keep only the k on the upper envelope there (no mask needed)
                k = k[_upper_envelope_mask(q[k], psi[g:g + 1])[:, 0]]
                env = None
            else:
                env = _upper_envelope_mask(q[k], psi)            # (len(k), m)
            # rows: i major, k minor, blocked over i
            for i0, i1 in _row_blocks(r.size, max(k.size, 1) * m):
                ri, rk = np.repeat(r[i0:i1], k.size), np.tile(r[k], i1 - i0)
                add(ri, ri * rk, rk, ri * rk, g, None if env is None else np.tile(env, (i1 - i0, 1)))
        else:
            A, B, C, D, _ = spec_coefficients(spec_type, P[:, g], P0[g], W[g])
            for i0, i1 in _row_blocks(A.size, m):
                add(A[i0:i1], B[i0:i1], C[i0:i1], D[i0:i1], g)
    flush()
    if holes:
        holes_out = tuple(np.concatenate(x) for x in zip(*holes))
    else:
        holes_out = (np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0))
    return low, high, holes_out


def _own_phase_pieces(spec_type, P, P0, W, psi, hulls):
    """:func:`spec_pieces` with ``own_phase`` in one pass (every frequency's rows at once).

    The same rows in the same order as the per-frequency loop of
    :func:`spec_pieces` (so the same endpoints, bit for bit), evaluated by
    one call of :func:`_pieces` instead of one per frequency: the loop
    shaping evaluates this thousands of times on a few hundred frequencies.
    """
    n, G = P.shape
    if spec_type == TRACKING:
        R = P / P0[None, :]
        Q = 1.0 / R
        ks = [hull_vertices(Q[:, g]) if hulls is None else np.asarray(hulls[g]) for g in range(G)]
        H = max(k.size for k in ks)
        # hull vertices of every frequency, padded with copies of the first (a copy changes no envelope)
        kpad = np.array([np.r_[k, np.full(H - k.size, k[0])] for k in ks])          # (G, H)
        valid = np.arange(H)[None, :] < np.array([k.size for k in ks])[:, None]
        env = _upper_envelope_rows(Q[kpad, np.arange(G)[:, None]], psi) & valid    # (G, H)
        gg, hh = _nonzero2(env)                         # group major, then hull order: the loop's order
        kk = kpad[gg, hh]
        cnt = np.bincount(gg, minlength=G)
        # rows (i, k) of group g: i major, k minor
        group = np.repeat(np.arange(G), n * cnt)
        start = np.r_[0, np.cumsum(cnt)[:-1]]
        off = np.arange(group.size) - np.repeat(np.r_[0, np.cumsum(n * cnt)[:-1]], n * cnt)
        i = off // np.maximum(cnt[group], 1)
        kr = kk[start[group] + off % np.maximum(cnt[group], 1)]
        ri, rk = R[i, group], R[kr, group]
        A, B, C, D = ri, ri * rk, rk, ri * rk
    else:
        kind = SPEC_TABLE.get(spec_type)
        if kind is None or kind.coefficients is None:
            raise ValueError(f"unknown spec type {spec_type!r}")
        r = P / P0[None, :]
        A, B, C, D = (np.broadcast_to(x, P.shape).T.ravel() for x in kind.coefficients(P, P0[None, :], r))
        group = np.repeat(np.arange(G), n)
    low, high, holes = _pieces(A, B, C, D, W[group], psi, group, G, None, row_phase=True)
    return low, high, holes


def _cat_holes(holes):
    """``(segment, lo, hi)`` hole arrays of several evaluations, one after the other (none: empty arrays)."""
    if not holes:
        return np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0)
    return tuple(np.concatenate(x) for x in zip(*holes))


def _sparse_pieces(a, c, K, psi, seg, n_seg):
    """:func:`_pieces` for rows that each carry their own phase and segment (1-D arrays).

    The same case split and the same root formulas as :func:`_pieces`, so a
    row gives bit-identical endpoints here and there; ``(0, x)`` pieces are
    merged per segment by ``max``, ``(y, inf)`` by ``min``.
    """
    low, high = np.zeros(n_seg), np.full(n_seg, np.inf)
    b = 2.0 * (K.real * np.cos(psi) - K.imag * np.sin(psi))
    holes = (np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        apos = a > 0
        m1 = apos & (c > 0)
        m1 &= b < -2.0 * np.sqrt(np.where(m1, a * c, 0.0))
        if m1.any():
            bb, aa, cc = b[m1], a[m1], c[m1]
            q = 0.5 * (np.sqrt(bb * bb - 4.0 * aa * cc) - bb)      # b < 0: no cancellation
            x1, x2 = q / aa, cc / q
            holes = (seg[m1], np.minimum(x1, x2), np.maximum(x1, x2))
        m2 = apos & (c <= 0)
        if m2.any():
            bb, aa, cc = b[m2], a[m2], c[m2]
            q = -0.5 * (bb + np.copysign(np.sqrt(np.maximum(bb * bb - 4.0 * aa * cc, 0.0)), bb))
            np.maximum.at(low, seg[m2], np.nan_to_num(np.fmax(q / aa, cc / q), nan=0.0))
        m3 = a < 0
        if m3.any():
            bb, aa, cc, sg = b[m3], a[m3], c[m3], seg[m3]
            disc = bb * bb - 4.0 * aa * cc
            two = disc > 0
            q = -0.5 * (bb + np.copysign(np.sqrt(np.maximum(disc, 0.0)), bb))
            x1, x2 = q / aa, cc / q
            r1, r2 = np.fmin(x1, x2), np.fmax(x1, x2)
            np.maximum.at(low, sg, np.where(two, np.maximum(r1, 0.0), np.inf))
            np.minimum.at(high, sg, np.where(two, np.maximum(r2, 0.0), np.inf))
        m4 = a == 0
        if m4.any():
            bb, cc, sg = b[m4], c[m4], seg[m4]
            root = np.maximum(-cc / bb, 0.0)
            np.maximum.at(low, sg, np.where(bb > 0, root, np.where((bb == 0) & (cc < 0), np.inf, 0.0)))
            np.minimum.at(high, sg, np.where(bb < 0, root, np.inf))
    return low, high, holes


def _expand(rows, phase, m):
    """``(rows, phases)`` of every row at every one of ``m`` phases."""
    return np.repeat(rows, m), np.tile(np.arange(m), rows.size)


def _pruned_pieces(spec_type, P, P0, W, psi, hulls, neighbours=None):
    """``(low, high, holes)`` on a phase grid, each row evaluated only where it can matter.

    Proof sketch, plant-wise specs.  A row with ``a > 0`` forbids the open disc
    ``|L0 + conj(K)/a|^2 < (|K|^2 - a c)/a^2`` of the ``L0`` plane (empty, so
    dropped, when ``|K|^2 <= a c``).  In the power diagram of these discs a
    point lies in the union ``U`` iff it lies in the disc of its own cell's
    owner (the smallest power is negative), so on the ray at ``psi`` only the
    discs whose cell meets the ray are needed (:func:`qft.raycells.ray_cells`).
    Rows with ``a <= 0`` (a disc's complement, a half-plane) are kept at every
    phase.

    Proof sketch, tracking (``|q_k + L0| > delta |q_i + L0|`` forbidden,
    ``q = P0/P``).  The maximizing side: ``max_k |q_k + L0|`` is attained at a
    vertex of the hull of ``{q_k}`` (a convex function on a polytope), and
    along the ray at ``psi`` only the ``k`` on the upper envelope of
    ``|q_k + l e^{j psi}|^2 - l^2`` (lines in ``l``) can attain it
    (:func:`_upper_envelope_mask`).  The minimizing side (the plant nearest
    ``-L0``): with ``x = -L0`` and ``M(x)`` that maximum, ``L0`` is forbidden iff
    ``d(x) = min_i |q_i - x| < M(x)/delta``.  The Voronoi cells ``V_i`` of the
    ``q_i`` partition the plane and ``i`` attains ``d`` on ``V_i``, so the
    forbidden set is ``⋃_i (F_i ∩ V_i)`` with ``F_i`` plant ``i``'s own
    forbidden set: on the ray only the ``i`` whose cell meets it are needed,
    each with its whole ``F_i`` (inside the union).  Interior plants are kept
    exactly where the ray crosses their cell, so ``-L0`` near an interior
    point is decided by that point.  Duplicated ``q_i`` are one site.

    Deep sites (templates with at least :data:`DEEP_MIN_SITES` points).  A
    site whose whole cell lies in the open interior of ``U`` owns no boundary
    point of ``U`` (:func:`qft.raycells.covered_beyond` proves it: a power
    cell inside its own disc; for tracking a Voronoi cell inside
    ``|x - q_i| < M_i/(1 + delta)``, ``M_i = max_k |q_k - q_i|``, where
    ``d(x) < r`` and ``M(x)/delta > (M_i - r)/delta = r``).  Dropping the deep
    sites (and taking the cells of the remaining ones, which only grow) every
    endpoint of ``U`` on a ray is still an endpoint of a kept row, so inside
    each bounded gap of the kept union ``U`` is either empty or the whole gap:
    one point of each such gap is tested against every row (tracking: the
    nearest plant by a k-d tree and the hull vertices) and the gaps found
    forbidden are added.  The result is the unpruned one.
    """
    if spec_type == TRACKING and P.shape[0] < DEEP_MIN_SITES:
        # no deep sites below DEEP_MIN_SITES plants: the same rows, every frequency in one batch
        from ._bounds_track import tracking_pieces_small

        return tracking_pieces_small(P, P0, W, psi, hulls)
    from .raycells import covered_beyond, disc_rays, ray_cells_many
    from .raycells import neighbours as knn

    n_groups, m = P.shape[1], psi.size
    n_seg = n_groups * m
    low, high = np.zeros(n_seg), np.full(n_seg, np.inf)
    holes: list = []
    pending: list = []          # rows of frequencies without deep sites, evaluated together at the end

    def evaluate(a, c, K, seg, n):
        """Pieces of rows (``seg`` = their segment, which fixes the phase) on ``n`` segments."""
        lo_, hi_, hs = np.zeros(n), np.full(n, np.inf), []
        for i0 in range(0, a.size, BLOCK_VALUES):
            sl = slice(i0, i0 + BLOCK_VALUES)
            l1, h1, h = _sparse_pieces(a[sl], c[sl], K[sl], psi[seg[sl] % m], seg[sl], n)
            np.maximum(lo_, l1, out=lo_)
            np.minimum(hi_, h1, out=hi_)
            hs.append(h)
        return lo_, hi_, _cat_holes(hs)

    def gaps(pieces):
        """Bounded gaps ``(phase, lo, hi)`` of the union, ``hi < inf``, and a point inside each."""
        seg, lo, hi = _assemble(*pieces)
        nxt = np.r_[seg[1:], -1]
        inner = (nxt == seg) & np.isfinite(hi)
        g_ph, g_lo, g_hi = seg[inner], hi[inner], np.r_[lo[1:], 0.0][inner]
        first = np.r_[True, seg[1:] != seg[:-1]] & (lo > 0) & np.isfinite(lo)
        g_ph, g_lo, g_hi = np.r_[g_ph, seg[first]], np.r_[g_lo, np.zeros(first.sum())], np.r_[g_hi, lo[first]]
        mid = np.where(g_lo > 0, np.sqrt(g_lo * g_hi), 0.5 * g_hi)
        return g_ph, g_lo, g_hi, mid

    def subset_nb(g, idx):
        """Neighbours among the sites ``idx`` (plant indices), from the template's neighbour graph."""
        nbg = knn(P0[g] / P[:, g]) if neighbours is None else neighbours[g]
        pos = np.full(P.shape[0], -1, dtype=np.intp)
        pos[idx] = np.arange(idx.size)
        return np.where(nbg[idx] >= 0, pos[np.maximum(nbg[idx], 0)], -1)

    def store(g, pieces):
        lo_, hi_, (hs, hl, hh) = pieces
        low[g * m:(g + 1) * m] = lo_
        high[g * m:(g + 1) * m] = hi_
        holes.append((g * m + hs, hl, hh))

    # stage 1: per frequency, the sites (deep ones dropped) and what their rows need
    plan: list = []
    for g in range(n_groups):
        W2 = float(W[g]) ** 2
        if spec_type == TRACKING:
            r = P[:, g] / P0[g]
            q = 1.0 / r
            k = hull_vertices(q) if hulls is None else np.asarray(hulls[g])
            _, first = np.unique(q, return_index=True)
            sites = -q[first]
            deep = np.zeros(first.size, dtype=bool)
            if first.size >= DEEP_MIN_SITES and W[g] > 1:
                Mi = np.abs(q[k][None, :] - q[first][:, None]).max(axis=1)
                deep = covered_beyond(sites, np.zeros(first.size), Mi / (1.0 + float(W[g])) * (1.0 - 1e-9),
                                      nb=subset_nb(g, first))
            kept = np.flatnonzero(~deep)
            plan.append(dict(r=r, q=q, k=k, first=first, sites=sites, deep=deep, kept=kept,
                             diagram=(sites[kept], np.zeros(kept.size))))
            continue
        A, B, C, D, _ = spec_coefficients(spec_type, P[:, g], P0[g], W[g])
        a = W2 * np.abs(D) ** 2 - np.abs(B) ** 2
        c = W2 * np.abs(C) ** 2 - np.abs(A) ** 2
        K = W2 * np.conj(C) * D - np.conj(A) * B
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            R2 = (np.abs(K) ** 2 - a * c) / a ** 2
            zc = -np.conj(K) / a
        disc_mask = (a > 0) & (R2 > 0) & np.isfinite(R2) & np.isfinite(zc)
        empty = (a > 0) & (np.abs(K) ** 2 - a * c <= 0)           # forbids nothing at any phase
        disc = np.flatnonzero(disc_mask)
        other = np.flatnonzero(~disc_mask & ~empty)
        item = dict(a=a, c=c, K=K, other=other, deep_rows=np.zeros(0, dtype=np.intp), live=disc, diagram=None)
        if disc.size:
            _, u = np.unique(np.c_[zc[disc].real, zc[disc].imag, R2[disc]], axis=0, return_index=True)
            disc = disc[np.sort(u)]                               # identical discs: one site
            deep = np.zeros(disc.size, dtype=bool)
            R = np.sqrt(R2[disc])
            if disc.size >= DEEP_MIN_SITES:
                nb = subset_nb(g, disc)
                d1 = np.abs(zc[disc] - zc[disc][np.maximum(nb[:, 0], 0)])
                if np.median(R) > 2.0 * np.median(d1):           # discs large against the spacing: worth it
                    deep = covered_beyond(zc[disc], R2[disc], R, nb=nb)
            live = disc[~deep]
            item.update(deep_rows=disc[deep], live=live)
            with np.errstate(invalid="ignore", divide="ignore"):
                est = np.sum(np.where(np.abs(zc[live]) > R[~deep],
                                      np.arcsin(np.minimum(R[~deep] / np.abs(zc[live]), 1.0)), np.pi)) * m / np.pi
            if est <= 60.0 * live.size + 10.0 * m:                # small discs: each on the rays it meets
                item["pairs"] = disc_rays(zc[live], R2[live], psi)
            else:
                item["diagram"] = (zc[live], R2[live])
        plan.append(item)

    # stage 2: every power / Voronoi diagram of this spec in one batch
    need = [g for g, it in enumerate(plan) if it.get("diagram") is not None]
    for g, pairs in zip(need, ray_cells_many([plan[g]["diagram"] for g in need], psi)):
        plan[g]["pairs"] = pairs

    # stage 3: rows, evaluation, gap test
    for g, it in enumerate(plan):
        W2 = float(W[g]) ** 2
        if spec_type == TRACKING:
            r, q, k = it["r"], it["q"], it["k"]
            site, ph = it["pairs"]
            i = it["first"][it["kept"][site]]
            env = _upper_envelope_mask(q[k], psi)                      # (H, m)
            # every (i, phase) with every envelope k at that phase
            pk, kk = _nonzero2(env.T)                                 # sorted by phase
            cnt = np.bincount(pk, minlength=m)
            start = np.cumsum(cnt) - cnt
            rep = cnt[ph]
            ii, pp = np.repeat(i, rep), np.repeat(ph, rep)
            off = np.arange(ii.size) - np.repeat(np.cumsum(rep) - rep, rep)
            kr = r[k[kk[start[pp] + off]]]
            ri = r[ii]
            Bv = ri * kr                        # A = ri, B = D = ri rk, C = rk
            a = W2 * np.abs(Bv) ** 2 - np.abs(Bv) ** 2
            c = W2 * np.abs(kr) ** 2 - np.abs(ri) ** 2
            K = W2 * np.conj(kr) * Bv - np.conj(ri) * Bv
            if not it["deep"].any():
                pending.append((a, c, K, g * m + pp))
                continue
            from scipy.spatial import cKDTree

            pieces = evaluate(a, c, K, pp, m)
            g_ph, g_lo, g_hi, mid = gaps(pieces)
            if g_ph.size:
                L0 = mid * np.exp(1j * psi[g_ph])
                sites = it["sites"]                                        # -q: |(-q_i) - L0| = |q_i + L0|
                d, _ = cKDTree(np.c_[sites.real, sites.imag]).query(np.c_[L0.real, L0.imag])
                M = np.abs(q[k][None, :] + L0[:, None]).max(axis=1)
                fill = M > float(W[g]) * d
                pieces = (pieces[0], pieces[1], tuple(np.r_[h, f] for h, f in
                                                      zip(pieces[2], (g_ph[fill], g_lo[fill], g_hi[fill]))))
            store(g, pieces)
            continue
        a, c, K = it["a"], it["c"], it["K"]
        rows_l, ph_l = [], []
        if it["live"].size:
            site, ph = it["pairs"]
            rows_l.append(it["live"][site])
            ph_l.append(ph)
        if it["other"].size:
            rows, ph = _expand(it["other"], None, m)
            rows_l.append(rows)
            ph_l.append(ph)
        rows = np.concatenate(rows_l) if rows_l else np.zeros(0, dtype=np.intp)
        ph = np.concatenate(ph_l) if ph_l else np.zeros(0, dtype=np.intp)
        deep_rows = it["deep_rows"]
        if not deep_rows.size:
            pending.append((a[rows], c[rows], K[rows], g * m + ph))
            continue
        pieces = evaluate(a[rows], c[rows], K[rows], ph, m)
        g_ph, g_lo, g_hi, mid = gaps(pieces)
        fill = np.zeros(g_ph.size, dtype=bool)
        ad, cd, Kd = a[deep_rows], c[deep_rows], K[deep_rows]
        step = max(1, BLOCK_VALUES // deep_rows.size)
        for j0 in range(0, g_ph.size, step):
            sl = slice(j0, j0 + step)
            x = mid[sl, None] * np.exp(1j * psi[g_ph[sl]])[:, None]
            val = ad * np.abs(x) ** 2 + 2.0 * (Kd * x).real + cd
            fill[sl] = (val < 0).any(axis=1)
        pieces = (pieces[0], pieces[1], tuple(np.r_[h, f] for h, f in
                                              zip(pieces[2], (g_ph[fill], g_lo[fill], g_hi[fill]))))
        store(g, pieces)
    if pending:
        a_, c_, K_, s_ = (np.concatenate(x) for x in zip(*pending))
        lo_, hi_, h = evaluate(a_, c_, K_, s_, n_seg)
        np.maximum(low, lo_, out=low)
        np.minimum(high, hi_, out=high)
        holes.append(h)
    if holes:
        holes_out = tuple(np.concatenate(x) for x in zip(*holes))
    else:
        holes_out = (np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0))
    return low, high, holes_out


#: Phase grids shorter than this skip the pruning (a diagram per frequency costs more than it saves there).
PRUNE_MIN_PHASES = 16

#: Plant-wise templates with fewer plants take the dense path (:func:`qft._bounds_small.plantwise_intervals`:
#: every plant at every phase, unioned per segment) even when pruning is asked for: its work grows like
#: plants x phases, the pruned path's like its diagrams plus the pairs kept, and in the same runs (1 deg grid)
#: the dense path was 1.2 to 3 times faster at 81 and 197 plants (flexible_mode, pitch refined), even at 401
#: and 1.3 times slower at 625 (toolbox_ex2).  Both give the same bounds (tests).
DENSE_PLANTWISE_MAX_PLANTS = 256

#: Templates with at least this many distinct points drop their deep sites
#: (:func:`_pruned_pieces`); smaller ones skip that test (it costs more than it saves).
DEEP_MIN_SITES = 64


def forbidden_at_own_phase(spec_type: str, P: ArrayLike, P0: ArrayLike, W: ArrayLike, psi: ArrayLike,
                           hulls: Sequence[np.ndarray] | None = None) -> Intervals:
    """Forbidden ``|L0|`` intervals at one phase per frequency: ``(freq_index, lo, hi)``.

    Parameters
    ----------
    spec_type : str
        A spec type of :data:`qft.spectypes.SPEC_TABLE`.
    P : array_like of complex, shape (n_plants, n_freqs)
        Plant responses.
    P0 : array_like of complex, shape (n_freqs,)
        The nominal plant's response at each frequency.
    W : array_like of float, shape (n_freqs,)
        The bound at each frequency, a magnitude ratio.
    psi : array_like of float, shape (n_freqs,)
        The loop's own phase at each frequency, in radians.
    hulls : sequence of np.ndarray, optional
        Hull vertices of ``P0/P`` per frequency (tracking), as in :func:`spec_pieces`.

    Returns
    -------
    freq_index, lo, hi : np.ndarray
        Disjoint open intervals ``lo < |L0| < hi`` (ratios, ``0``/``inf``
        for open ends), sorted by frequency then ``lo``.

    Example
    -------
    >>> seg, lo, hi = forbidden_at_own_phase("stability", [[1.0, 1.0]], [1.0, 1.0], [1.2, 1.2], [np.pi, 0.0])
    >>> seg.tolist(), [round(float(x), 6) for x in (lo[0], hi[0])]
    ([0], [0.545455, 6.0])
    """
    return _assemble(*spec_pieces(spec_type, P, P0, W, np.asarray(psi, dtype=float), own_phase=True, hulls=hulls))


def forbidden_intervals(spec_type: str, P: ArrayLike, P0: complex, W: float, psi: ArrayLike) -> Intervals:
    """Exact forbidden ``|L0|`` intervals (ratios) for one spec at one frequency.

    Parameters
    ----------
    spec_type : str
        A spec type of :data:`qft.spectypes.SPEC_TABLE`.
    P : complex array (n_plants,)
        Template at this frequency; ``P0`` the nominal plant (complex).
    P0 : complex
        The nominal plant's response at this frequency.
    W : float
        The bound, a magnitude ratio (``|TU|/|TL|`` for tracking).
    psi : array (n_phases,)
        Phases of L0 in radians.

    Returns
    -------
    phase_index, lo, hi : arrays
        Disjoint open intervals ``lo < |L0| < hi`` (``0``/``inf`` for open ends),
        sorted by phase then ``lo``.

    Example
    -------
    Robust stability ``|L/(1+L)| <= 1.2`` of one plant: at -180 deg,
    ``l/|1 - l| <= 1.2`` forbids ``6/11 < l < 6`` (-5.26 dB to 15.56 dB);
    at 0 deg ``l/(1 + l) < 1`` always holds:

    >>> ph, lo, hi = forbidden_intervals("stability", [1.0], 1.0, 1.2, np.radians([-180.0, 0.0]))
    >>> ph.tolist(), [round(float(20 * np.log10(x)), 2) for x in (lo[0], hi[0])]
    ([0], [-5.26, 15.56])
    """
    return _assemble(*spec_pieces(spec_type, np.asarray(P)[:, None], [P0], [W], psi))


@dataclass(frozen=True)
class Bounds:
    """Forbidden regions of ``|L0|`` per spec, design frequency and phase.

    The table holds one row per forbidden interval: ``label`` index into
    ``labels``, ``omega_index``, ``phase_index``, and the interval's ends in
    dB (``-inf``/``inf`` for open ends).  ``labels`` ends with ``"all"``, the
    intersection of every spec.

    Parameters
    ----------
    omega : np.ndarray
        Design frequencies in rad/s, ``(n_freqs,)``.
    phase_deg : np.ndarray
        The phase grid of L0 in degrees on [-360, 0], ``(n_phases,)``.
    labels : tuple of str
        Spec labels, then ``"all"``.
    label_index, omega_index, phase_index : np.ndarray
        Integer row indices into ``labels``, ``omega`` and ``phase_deg``.
    lo_db, hi_db : np.ndarray
        Ends of each forbidden interval ``lo_db < 20 log10 |L0| < hi_db``
        in dB.

    Example
    -------
    >>> from qft.spec import load_spec
    >>> b = compute_bounds(load_spec("specs/pitch.yaml"), phase_step_deg=5.0)
    >>> b.labels[-1], b.omega.size, b.phase_deg.size
    ('all', 10, 73)
    """

    omega: np.ndarray
    phase_deg: np.ndarray
    labels: tuple[str, ...]
    label_index: np.ndarray
    omega_index: np.ndarray
    phase_index: np.ndarray
    lo_db: np.ndarray
    hi_db: np.ndarray

    def select(self, label: str = "all", omega_index: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(phase_deg, lo_db, hi_db)`` arrays of one label (and frequency).

        Parameters
        ----------
        label : str
            A spec label or ``"all"`` (the intersection).
        omega_index : int, optional
            Index of one design frequency; default every frequency.

        Returns
        -------
        phase_deg, lo_db, hi_db : np.ndarray
            One entry per forbidden interval: its phase in degrees and its
            ends in dB (``-inf``/``inf`` for open ends).

        Raises
        ------
        ValueError
            For a label not in :attr:`labels`.
        """
        m = self.label_index == self.labels.index(label)
        if omega_index is not None:
            m &= self.omega_index == omega_index
        return self.phase_deg[self.phase_index[m]], self.lo_db[m], self.hi_db[m]

    def infeasible(self, label: str = "all") -> list[tuple[float, float]]:
        """``(omega, phase_deg)`` pairs where no magnitude of L0 is allowed.

        Parameters
        ----------
        label : str
            A spec label or ``"all"``.

        Returns
        -------
        list of (float, float)
            ``(omega in rad/s, phase in degrees)`` of every grid point whose
            forbidden interval is all of ``(-inf, inf)`` dB.
        """
        m = ((self.label_index == self.labels.index(label))
             & np.isneginf(self.lo_db) & np.isposinf(self.hi_db))
        return [(float(self.omega[w]), float(self.phase_deg[p]))
                for w, p in zip(self.omega_index[m], self.phase_index[m])]

    def rows(self) -> list[tuple[str, float, float, float, float]]:
        """CSV rows ``spec, omega, phase_deg, forbidden_lo_db, forbidden_hi_db``.

        Returns
        -------
        list of tuple
            ``(label, omega in rad/s, phase in degrees, lo in dB, hi in dB)``
            per forbidden interval, in table order.
        """
        return [(self.labels[s], float(self.omega[w]), float(self.phase_deg[p]), float(lo), float(hi))
                for s, w, p, lo, hi in zip(self.label_index, self.omega_index, self.phase_index,
                                           self.lo_db, self.hi_db)]


def _parameter_neighbours(values, k=10):
    """The ``k`` nearest other plants of each plant in standardized parameter space, or None."""
    from scipy.spatial import cKDTree

    v = np.asarray(values, dtype=float)
    if v.ndim != 2 or v.shape[1] == 0 or v.shape[0] <= k:
        return None
    sd = v.std(axis=0)
    keep = sd > 0
    if not keep.any():
        return None
    u = (v[:, keep] - v[:, keep].mean(axis=0)) / sd[keep]
    _, nb = cKDTree(u).query(u, k=k + 1)
    return np.asarray(nb, dtype=np.intp)[:, 1:]


def compute_bounds(problem: Problem, phase_step_deg: float = 1.0, templates: TemplateSet | None = None,
                   prune: bool = True) -> Bounds:
    """Exact bounds of every spec of ``problem`` and their intersection ``"all"``.

    Parameters
    ----------
    problem : qft.spec.Problem
        The plant set, design frequencies (rad/s) and specs.
    phase_step_deg : float
        Phase grid spacing in degrees on [-360, 0]; must divide 360.
    templates : qft.templates.TemplateSet, optional
        Precomputed templates at the design frequencies.
    prune : bool
        Evaluate each plant only on the phases where it can matter (default;
        see :func:`spec_pieces`; below :data:`DEEP_MIN_SITES` plants a
        plant-wise spec is unioned per segment by
        :func:`qft._bounds_small.plantwise_intervals` and tracking is built for
        every frequency at once by :func:`qft._bounds_track.tracking_pieces_small`).
        False evaluates every plant (tracking: every plant against every hull
        vertex on the upper envelope) at every phase and unions with one
        global sort: the same bounds, the reference engine of the tests and the
        baseline of ``benchmarks/bench_scale.py`` and ``bench_bounds.py``.

    Returns
    -------
    Bounds
        Forbidden ``|L0|`` intervals in dB per spec, design frequency and
        phase, then the intersection ``"all"``.

    Raises
    ------
    qft.errors.SpecError
        For an invalid phase step, or a problem above the work limit.

    Example
    -------
    >>> from qft.spec import load_spec
    >>> b = compute_bounds(load_spec("specs/pitch.yaml"))
    >>> b.labels
    ('stability', 'tracking', 'input_disturbance', 'all')
    >>> phase_deg, lo_db, hi_db = b.select("all", omega_index=0)
    >>> b.infeasible()
    []
    """
    check_bounds_work(problem, phase_step_deg, templates)     # refuse a problem too big for memory
    phase_deg = phase_grid(phase_step_deg)
    psi = np.radians(phase_deg)
    m = psi.size
    tpl = templates if templates is not None else compute_templates(problem)
    labels = tuple(s.label for s in problem.specs) + ("all",)
    parts, merged = [], []
    nbs: dict[str, np.ndarray | None] = {}

    def shared_neighbours(at):
        # one neighbour graph for every frequency and spec: the nearest plants in (standardized) parameter
        # space, which surround each plant in the template wherever the parameter-to-template map is not
        # degenerate (only large templates use it; any choice of neighbours is sound)
        if tpl.values.shape[0] < DEEP_MIN_SITES:
            return None
        if "param" not in nbs:
            nbs["param"] = _parameter_neighbours(tpl.parameter_values)
        nb = nbs["param"]
        if nb is None:
            from .raycells import neighbours

            return [neighbours(tpl.nominal[j] / tpl.values[:, j]) for j in at]
        return [nb] * at.size

    for s_idx, spec in enumerate(problem.specs):
        at = np.flatnonzero(spec.applies(tpl.omega))
        if at.size == 0:
            continue
        P_at, P0_at, W_at = tpl.values[:, at], tpl.nominal[at], spec.limit(tpl.omega[at])
        if not prune:                       # the reference engine: every row at every phase, one global sort
            low, high, holes = spec_pieces(spec.type, P_at, P0_at, W_at, psi, prune=False)
            seg, lo, hi = _assemble(low, high, holes)
        elif spec.type != TRACKING and (P_at.shape[0] < DENSE_PLANTWISE_MAX_PLANTS or m < PRUNE_MIN_PHASES) \
                and P_at.size * m <= BLOCK_VALUES:
            # a small plant-wise template: the dense rows of the reference engine, unioned per segment
            from ._bounds_small import plantwise_intervals

            seg, lo, hi = plantwise_intervals(spec.type, P_at, P0_at, np.asarray(W_at, dtype=float), psi)
        else:
            seg, lo, hi = _assemble(*spec_pieces(spec.type, P_at, P0_at, W_at, psi, prune=True,
                                                 neighbours=shared_neighbours(at)))
        seg = at[seg // m] * m + seg % m                   # local frequency index -> global (order kept)
        merged.append((seg, lo, hi))
        parts.append((s_idx, seg // m, seg % m, lo, hi))
    if merged:
        seg, lo, hi = union(*merged)       # the intersection of the specs forbids the union
        parts.append((len(labels) - 1, seg // m, seg % m, lo, hi))
    # parts come sorted by label, then (frequency, phase), then lo
    label = np.concatenate([np.full(p[1].size, p[0]) for p in parts]) if parts else np.zeros(0, int)
    w_idx, ph_idx, lo, hi = (np.concatenate([p[k] for p in parts]) if parts else np.zeros(0)
                             for k in (1, 2, 3, 4))
    with np.errstate(divide="ignore"):
        lo_db, hi_db = 20.0 * np.log10(lo), 20.0 * np.log10(hi)
    return Bounds(readonly(tpl.omega), readonly(phase_deg), labels, readonly(label.astype(int)),
                  readonly(w_idx.astype(int)), readonly(ph_idx.astype(int)), readonly(lo_db), readonly(hi_db))
