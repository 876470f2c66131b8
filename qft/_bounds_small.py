"""The plant-wise bound of a small template: every frequency and phase in one dense pass.

For a spec ``|(A + B L0)/(C + D L0)| <= W`` each plant row gives the
quadratic ``a l^2 + b l + c`` of :mod:`qft.bounds`.  The rows with ``a > 0``
and ``c > 0`` (a disc of the ``L0`` plane off the origin) forbid a hole
``lo < l < hi`` exactly where ``b < -2 sqrt(a c)``; these holes are most of a
small family's bound (pitch stability: 41,774 of them on 3,610 segments).
Here they are computed in the layout ``(frequency, phase, plant)`` and unioned
per segment by two row-wise sorts (:func:`qft._bounds_union.union_rows`, the
lemma in that module), instead of one global sort of all holes.  The other rows
(``(0, x)`` and ``(y, inf)`` pieces) go through :func:`qft.bounds._pieces`
unchanged.  Every endpoint comes from the formulas of :func:`qft.bounds._pieces`
on the same numbers (``b = 2 (Re K cos psi - Im K sin psi)``, the same root
expressions), and the union is exact, so the intervals are bit for bit those
of ``_assemble(*spec_pieces(..., prune=False))`` (a test checks it).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plantwise_intervals"]

#: The dense layout is used while ``segments x (plants + 2)`` is at most this many times the number of
#: holes plus segments (each slot of the row-wise sorts is then mostly a hole, not padding); otherwise the
#: holes are sorted globally.  A cost rule, not a size threshold.
DENSE_FILL_FACTOR = 4

#: Frequencies are processed in chunks of about this many values per dense array (128 kB of float64, the
#: usual allocator threshold for serving an array from its heap): the temporaries then stay in the cache and
#: in the allocator's free lists (large short-lived arrays cost a page fault per 4 kB each time the
#: allocator hands them back to the system).  A cost rule on memory, not on the problem.
CHUNK_VALUES = 16384

#: Disc rows are evaluated only on the rays meeting their disc when those cover less than this fraction of
#: the dense rows x phases (:func:`_sparse_candidates`).
SPARSE_FRACTION = 0.25


def plantwise_intervals(spec_type, P, P0, W, psi):
    """Exact forbidden intervals ``(segment, lo, hi)`` of a plant-wise spec on a phase grid.

    Parameters
    ----------
    spec_type : str
        A plant-wise spec type of :data:`qft.spectypes.SPEC_TABLE` (not tracking).
    P : np.ndarray of complex, shape (n_plants, n_freqs)
        Plant responses.
    P0 : np.ndarray of complex, shape (n_freqs,)
        The nominal plant's response per frequency.
    W : np.ndarray of float, shape (n_freqs,)
        The bound per frequency (a ratio).
    psi : np.ndarray of float, shape (m,)
        Phases of L0 in radians.

    Returns
    -------
    segment, lo, hi : np.ndarray
        Disjoint intervals ``lo < |L0| < hi`` (ratios), segment
        ``freq * m + phase``, sorted by segment then ``lo``: those of
        ``_assemble(*spec_pieces(spec_type, P, P0, W, psi, prune=False))``.

    Example
    -------
    >>> seg, lo, hi = plantwise_intervals("stability", np.ones((1, 1), complex), np.ones(1, complex),
    ...                                   np.array([1.2]), np.array([np.pi]))
    >>> seg.tolist(), [round(float(x), 6) for x in (lo[0], hi[0])]
    ([0], [0.545455, 6.0])
    """
    from .bounds import _pieces
    from .spectypes import SPEC_TABLE

    kind = SPEC_TABLE.get(spec_type)
    if kind is None or kind.coefficients is None:
        raise ValueError(f"unknown spec type {spec_type!r}")
    n, G = P.shape
    m = psi.size
    r = P / P0[None, :]
    # (G, n): frequency major, the order of spec_pieces' rows
    A, B, C, D = (np.ascontiguousarray(np.broadcast_to(x, P.shape).T) for x in kind.coefficients(P, P0[None, :], r))
    W2 = (np.asarray(W, dtype=float) ** 2)[:, None]
    a = W2 * np.abs(D) ** 2 - np.abs(B) ** 2
    c = W2 * np.abs(C) ** 2 - np.abs(A) ** 2
    K = W2 * np.conj(C) * D - np.conj(A) * B
    disc_rows = (a > 0) & (c > 0)
    # the other rows: (0, x) and (y, inf) pieces, by the dense engine itself
    g_o, i_o = np.nonzero(~disc_rows)
    if g_o.size:
        low, high, _ = _pieces(A[g_o, i_o], B[g_o, i_o], C[g_o, i_o], D[g_o, i_o], np.asarray(W, float)[g_o],
                               psi, g_o, G)
    else:
        low, high = np.zeros(G * m), np.full(G * m, np.inf)
    # the disc rows' holes, in the layout (G, m, n), a few frequencies at a time
    cos, sin = np.cos(psi), np.sin(psi)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        thr = np.where(disc_rows, -2.0 * np.sqrt(a * c), -np.inf)                    # (G, n)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        sparse = _sparse_candidates(K, a, c, thr, psi)
    if sparse is not None:                             # few candidate pairs: one pass over every frequency
        return _disc_chunk(K, a, c, thr, psi, cos, sin, low, high, 0, sparse)
    step = max(1, CHUNK_VALUES // (m * (n + 2)))
    out = [_disc_chunk(K[g0:g0 + step], a[g0:g0 + step], c[g0:g0 + step], thr[g0:g0 + step], psi, cos, sin,
                       low[g0 * m:(g0 + step) * m], high[g0 * m:(g0 + step) * m], g0 * m)
           for g0 in range(0, G, step)]
    return tuple(np.concatenate(x) for x in zip(*out))


def _sparse_candidates(K, a, c, thr, psi):
    """``(row, phase)`` pairs whose ray meets the row's disc, or None when the dense evaluation is cheaper.

    A disc row (``a > 0``, ``c > 0``, centre ``z = -conj(K)/a``, squared radius
    ``R^2 = (|K|^2 - a c)/a^2``) has a hole on the ray at ``psi`` only if the
    ray meets the open disc, i.e. within ``arg z +- asin(R/|z|)``:
    :func:`qft.raycells.disc_rays` (widened by its margin, so a superset; the
    exact test ``b < -2 sqrt(a c)`` is then applied to these pairs only).  Used
    when those arcs cover less than a quarter of the dense ``rows x phases``
    (a cost rule: the pairs cost a few gathers each, the dense array one
    product per entry).
    """
    from .raycells import disc_rays

    disc = np.flatnonzero(np.isfinite(thr.ravel()))
    m = psi.size
    if disc.size == 0:
        return None
    aa, cc, KK = a.ravel()[disc], c.ravel()[disc], K.ravel()[disc]
    R2 = (np.abs(KK) ** 2 - aa * cc) / aa ** 2
    z = -np.conj(KK) / aa
    ok = np.isfinite(R2) & np.isfinite(z)
    if not ok.all():
        return None
    half = np.where(np.abs(z) ** 2 > R2, np.arcsin(np.minimum(np.sqrt(np.maximum(R2, 0.0)) / np.abs(z), 1.0)),
                    np.pi)
    if (np.minimum(half / np.pi, 1.0).sum() * m + 2.0 * disc.size) >= SPARSE_FRACTION * thr.size * m:
        return None
    site, ph = disc_rays(z, np.maximum(R2, 0.0), psi)
    return disc[site], ph


def _disc_chunk(K, a, c, thr, psi, cos, sin, low, high, seg0, sparse=None):
    """The union of one chunk of frequencies: :func:`plantwise_intervals` on ``K, a, c, thr`` ``(g, n)``.

    ``sparse``: the chunk's :func:`_sparse_candidates` when already known.
    """
    from ._bounds_union import layout, union_rows
    from .bounds import _assemble

    G, n = K.shape
    m = cos.size
    if not np.isfinite(thr).any():                     # no disc rows here: only the (0, x), (y, inf) pieces
        from .bounds import _merge

        seg = np.arange(G * m)
        seg, lo, hi = _merge(np.r_[seg, seg], np.r_[np.zeros(G * m), high], np.r_[low, np.full(G * m, np.inf)])
        return seg + seg0, lo, hi
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if sparse is None:
            sparse = _sparse_candidates(K, a, c, thr, psi)
        if sparse is not None:
            # few (row, phase) pairs can hold a hole: b on those only (the same value as in the dense array)
            row, ph = sparse
            g = row // n
            Kr = K.ravel()[row]
            b = 2.0 * (Kr.real * cos[ph] - Kr.imag * sin[ph])
            h = np.flatnonzero(b < thr.ravel()[row])
            row, ph, bb = row[h], ph[h], b[h]
            idx = (g[h] * m + ph) * n + row % n
            order = np.argsort(idx)
            idx, row, bb = idx[order], row[order], bb[order]
        else:
            b = 2.0 * (K.real[:, None, :] * cos[None, :, None] - K.imag[:, None, :] * sin[None, :, None])
            idx = np.flatnonzero(b < thr[:, None, :])                                     # (g, phase, plant)
            row = (idx // (m * n)) * n + idx % n
            bb = b.ravel()[idx]
        aa, cc = a.ravel()[row], c.ravel()[row]
        q = 0.5 * (np.sqrt(bb * bb - 4.0 * aa * cc) - bb)      # b < 0: no cancellation
        x1, x2 = q / aa, cc / q
        lo, hi = np.minimum(x1, x2), np.maximum(x1, x2)
    n_seg = G * m
    if n_seg * (n + 2) > DENSE_FILL_FACTOR * (idx.size + n_seg) or np.isnan(low).any() or np.isnan(high).any() \
            or (idx.size and not lo.min() >= 0):
        seg, lo, hi = _assemble(low, high, (idx // n, lo, hi))
    else:
        L, H = layout(n_seg, n, low, high)
        pos = idx + (idx // n) * 2 + 1                 # (segment, plant) -> column 1 + plant of a row of n + 2
        L.ravel()[pos] = lo
        H.ravel()[pos] = hi
        seg, lo, hi = union_rows(L, H)
    return seg + seg0, lo, hi
