"""Exact per-segment unions of open intervals by two independent sorts (no sort of pairs).

The bound engine ends every spec with the union, per segment (frequency x
phase), of a few open intervals ``(lo, hi)``.  :func:`qft.bounds._merge`
sorts the pairs by ``(segment, lo)`` and carries a running maximum of
``hi``.  Here the ``lo`` and the ``hi`` of one segment are sorted *separately*
(a row-wise sort of a small dense array, far cheaper than a global sort of
pairs), which is enough:

Lemma.  Let ``L_0 <= L_1 <= ...`` and ``H_0 <= H_1 <= ...`` be the sorted
lower and upper ends of ``N`` intervals with ``lo <= hi`` each.  In the
``lo``-sorted sweep of :func:`qft.bounds._merge` (a new component starts at
``lo_{j+1}`` iff ``lo_{j+1} > max(hi_0 .. hi_j)``) a component ends after the
``j``-th interval iff ``L_{j+1} > H_j``.

Proof.  If ``L_{j+1} > M = max(hi_0 .. hi_j)`` then the ``j + 1`` intervals
of the sweep so far have every ``hi <= M`` and every other interval has
``hi >= lo >= L_{j+1} > M``, so they hold the ``j + 1`` smallest upper ends
and ``H_j = M < L_{j+1}``.  Conversely if ``L_{j+1} > H_j`` exactly ``j + 1``
intervals have ``lo <= H_j`` (``L`` is sorted) and the ``j + 1`` intervals
with ``hi <= H_j`` are among them (``lo <= hi``), so they are the same
intervals, the first ``j + 1`` of the sweep, and ``M = H_j < L_{j+1}``.  The
``c``-th component therefore runs from ``L`` at the ``c``-th start to ``H`` at
the ``c``-th end: the same components and the same endpoint values as the
sweep, bit for bit.

Empty intervals ``(x, x)`` (the padding and the absent ``(0, low)`` /
``(high, inf)`` pieces) never bridge a gap (merging already joins touching
intervals); a component that comes out empty is dropped, as
:func:`qft.bounds._merge` drops empty input.
"""

from __future__ import annotations

import numpy as np

__all__ = ["assemble_dense", "union_rows"]

#: The dense layout is used while ``segments x (widest segment + 2)`` is at most this many times the
#: number of intervals (plus the segments): a cost rule (a row-wise sort of mostly padding loses to one
#: global sort of the intervals), not a size threshold.
DENSE_FILL_FACTOR = 4


def assemble_dense(low, high, holes):
    """:func:`qft.bounds._assemble` by row-wise sorts: the same intervals, or None when not worth it.

    The general entry point of :func:`union_rows` (holes in any order, slots
    found by a radix sort of the segments).  The engine itself fills the
    layout directly (:func:`qft._bounds_small.plantwise_intervals`, where a
    hole's slot is its plant); for the scattered holes of tracking one global
    sort measured faster, so this is used by the tests of the lemma.

    Parameters
    ----------
    low, high : np.ndarray of float, shape (n_seg,)
        Per segment, the forbidden ``(0, low)`` and ``(high, inf)`` (ratios).
    holes : (np.ndarray, np.ndarray, np.ndarray)
        ``(segment, lo, hi)`` of forbidden holes, in any order.

    Returns
    -------
    (segment, lo, hi) or None
        Disjoint intervals sorted by segment then ``lo`` (exactly those of
        :func:`qft.bounds._assemble`), or None when the dense layout would cost
        more than a global sort (very uneven segments, more than 32767
        segments) or an input is NaN; the caller then uses the sort.

    Example
    -------
    >>> seg, lo, hi = assemble_dense(np.array([1.0, 0.0]), np.array([np.inf, 5.0]),
    ...                              (np.array([0, 0, 1]), np.array([0.5, 2.0, 1.0]), np.array([1.5, 3.0, 2.0])))
    >>> seg.tolist(), lo.tolist(), hi.tolist()
    ([0, 0, 1, 1], [0.0, 2.0, 1.0, 5.0], [1.5, 3.0, 2.0, inf])
    """
    ph, lo, hi = holes
    n = low.size
    if n == 0 or n > np.iinfo(np.int16).max:
        return None
    if ph.size:
        keep = (hi > low[ph]) & (lo < high[ph]) & (hi > lo)
        ph, lo, hi = ph[keep], lo[keep], hi[keep]
    counts = np.bincount(ph, minlength=n)
    w = int(counts.max()) if ph.size else 0
    if n * (w + 2) > DENSE_FILL_FACTOR * (ph.size + n) or np.isnan(low).any() or np.isnan(high).any() \
            or (ph.size and lo.min() < 0):
        return None
    L, H = layout(n, w, low, high)
    if ph.size:
        order = np.argsort(ph.astype(np.int16), kind="stable")      # radix sort: groups the segments
        ps = ph[order]
        slot = np.arange(ps.size) - (np.cumsum(counts) - counts)[ps]
        L.ravel()[ps * (w + 2) + slot + 1] = lo[order]
        H.ravel()[ps * (w + 2) + slot + 1] = hi[order]
    return union_rows(L, H)


def layout(n, w, low, high):
    """``(L, H)``, ``(n, w + 2)`` each, ready for :func:`union_rows` once the holes are written.

    ``L`` row: ``0``, ``w`` hole slots, ``high``; ``H`` row: ``low``, ``w`` hole
    slots, ``inf``; empty slots are ``inf`` in both.  Hole ``j`` of a segment
    goes to column ``1 + j`` of both (any slot will do).
    """
    L = np.full((n, w + 2), np.inf)
    H = np.full((n, w + 2), np.inf)
    L[:, 0] = 0.0
    L[:, w + 1] = high
    H[:, 0] = low
    return L, H


def union_rows(L, H):
    """The union per row of the intervals ``(L[:, j], H[:, j])`` laid out by :func:`layout`.

    Each row holds the intervals ``(0, low)``, the holes, ``(high, inf)`` and
    empty ``(inf, inf)`` padding.  The lower ends and the upper ends are
    sorted in place, separately (``L[:, 0] = 0`` and ``H[:, -1] = inf`` are
    already in place): the module docstring's lemma needs nothing more.
    Returns ``(segment, lo, hi)`` as :func:`qft.bounds._assemble`.  No entry
    may be NaN, no ``lo`` negative.
    """
    n, width = L.shape
    L[:, 1:].sort(axis=1)
    H[:, :-1].sort(axis=1)
    end = np.empty((n, width), dtype=bool)
    np.greater(L[:, 1:], H[:, :-1], out=end[:, :-1])
    end[:, -1] = True
    start = np.empty((n, width), dtype=bool)
    start[:, 0] = True
    start[:, 1:] = end[:, :-1]
    si = np.flatnonzero(start)
    ei = np.flatnonzero(end)
    out_lo, out_hi = L.ravel()[si], H.ravel()[ei]
    nonempty = out_hi > out_lo
    return (si[nonempty] // width).astype(np.intp), out_lo[nonempty], out_hi[nonempty]
