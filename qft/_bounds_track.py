"""The pruned tracking bound of a small template, every frequency in one batch.

:func:`qft.bounds._pruned_pieces` evaluates, frequency by frequency, the
tracking rows ``(i, k)`` that can matter at each phase (its docstring has the
proof): ``i`` over the plants whose Voronoi cell (sites ``-q``, ``q = P0/P``)
meets the ray ``L0 = l e^{j psi}``, ``k`` over the hull vertices of ``q`` on
the upper envelope of ``|q_k + L0|^2 - l^2`` (lines in ``l``) there.  Below
:data:`qft.bounds.DEEP_MIN_SITES` plants no site is deep, and the cost is a few
dozen numpy calls per frequency on small arrays.  Here:

- both sides come from one batch of diagrams (:func:`qft._bounds_cells.ray_cells_flat`):
  the Voronoi diagram of the ``-q_i`` as before, and for the ``k`` side the
  *farthest-point* diagram of the ``-q_k``: ``k`` attains
  ``max_k |q_k + L0| = max_k |L0 - (-q_k)|`` on the ray for some ``l > 0`` iff
  its farthest-point cell meets the ray, which is exactly "line ``k`` on the
  upper envelope for some ``l > 0``".  The farthest-point diagram of points
  ``z`` is the power diagram of ``2t - z`` with weights ``2 |z - t|^2`` (any
  ``t``): ``|x - (2t - z)|^2 - 2|z - t|^2 = 2|x - t|^2 - |x - z|^2``, and the
  first term is common to all sites.  The cells' arcs carry the margins of
  :mod:`qft.raycells` (a degenerate diagram keeps every ``k`` at every
  phase), so the kept ``k`` include every maximizer; extra ``k`` only add
  pairs whose forbidden set lies inside the bound.
- each cell meets the rays of one or two runs of consecutive phases (sorted by
  angle), so the rows of a pair ``(i, k)`` are the phases of the overlap of
  ``i``'s runs with ``k``'s runs: the same rows as joining the two lists of
  ``(site, phase)`` by phase, without expanding either;
- the coefficients ``a, c, K`` depend on the pair ``(i, k)`` and the
  frequency, not on the phase: they are computed once per pair, by the same
  formulas as :func:`qft.bounds.spec_coefficients`, and gathered per row;
- every row of every frequency is evaluated by one call of
  :func:`qft.bounds._sparse_pieces` (the same root formulas as the dense engine).

The rows are those of the per-frequency engine except where the slack of
:func:`qft.bounds._upper_envelope_mask` and the margins of the cells keep
different near-ties (pairs that forbid the same set up to rounding): the
tests compare the bounds with the unpruned engine and all-pairs brute force.
"""

from __future__ import annotations

import numpy as np

__all__ = ["tracking_pieces_small"]

#: Rows per chunk of the evaluation (a few hundred kB per temporary array; see
#: :data:`qft._bounds_small.CHUNK_VALUES`).
CHUNK_ROWS = 16384


def tracking_pieces_small(P, P0, W, psi, hulls=None):
    """``(low, high, holes)`` of the tracking spec on a phase grid, the rows of every frequency at once.

    Parameters
    ----------
    P : np.ndarray of complex, shape (n_plants, n_freqs)
        Plant responses, fewer than :data:`qft.bounds.DEEP_MIN_SITES` plants.
    P0 : np.ndarray of complex, shape (n_freqs,)
        The nominal plant's response per frequency.
    W : np.ndarray of float, shape (n_freqs,)
        ``|TU|/|TL|`` per frequency (a ratio).
    psi : np.ndarray of float, shape (m,)
        Phases of L0 in radians.
    hulls : sequence of np.ndarray, optional
        Hull vertices of ``P0/P`` per frequency.

    Returns
    -------
    low, high, holes
        As :func:`qft.bounds.spec_pieces` (segments ``freq * m + phase``).
    """
    from ._bounds_cells import ray_cell_intervals
    from .bounds import _cat_holes, hull_vertices

    n, G = P.shape
    m = psi.size
    R = P / P0[None, :]
    Q = 1.0 / R
    ks, firsts = [], []
    for g in range(G):
        q = Q[:, g]
        ks.append(hull_vertices(q) if hulls is None else np.asarray(hulls[g]))
        firsts.append(np.unique(q, return_index=True)[1])
    # the farthest-point cells of the sites -q_k (k over the hull vertices) met by each ray: the k on the
    # upper envelope there; the farthest-point diagram of z is the power diagram of 2t - z with weights
    # 2|z - t|^2 (t the centroid: power |x - (2t - z)|^2 - 2|z - t|^2 = 2|x - t|^2 - |x - z|^2 + const)
    far = []
    for g, k in enumerate(ks):
        z = -Q[k, g]
        t = z.mean()
        far.append((2.0 * t - z, 2.0 * np.abs(z - t) ** 2))
    # with the Voronoi cells of the (distinct) sites -q met by each ray, one batch of diagrams, as runs of
    # phases (positions in the phases sorted by angle)
    (ga, sa, ra, rb), order = ray_cell_intervals(
        [(-Q[f, g], np.zeros(f.size)) for g, f in enumerate(firsts)] + far, psi)
    vor = ga < G
    fpad = np.zeros((G, max(f.size for f in firsts)), dtype=np.intp)
    for g, f in enumerate(firsts):
        fpad[g, :f.size] = f
    gv, iv, av, bv = ga[vor], fpad[ga[vor], sa[vor]], ra[vor], rb[vor]          # Voronoi runs: plant i
    gf, hf, af, bf = ga[~vor] - G, sa[~vor], ra[~vor], rb[~vor]                  # farthest runs: hull slot
    sizes = np.array([k.size for k in ks])
    H = int(sizes.max())
    kpad = np.array([np.r_[k, np.full(H - k.size, k[0])] for k in ks], dtype=np.intp)   # (G, H)
    # every Voronoi run with every farthest run of its frequency: the overlap of two runs of sorted
    # positions is a run; its phases are those where i may be nearest and k farthest, the rows (i, k, phase)
    fo = np.argsort(gf, kind="stable")
    gf, hf, af, bf = gf[fo], hf[fo], af[fo], bf[fo]
    nf = np.bincount(gf, minlength=G)
    f0 = np.cumsum(nf) - nf
    rep = nf[gv]
    vj = np.repeat(np.arange(gv.size), rep)
    fj = np.repeat(f0[gv], rep) + np.arange(vj.size) - np.repeat(np.cumsum(rep) - rep, rep)
    o_a, o_b = np.maximum(av[vj], af[fj]), np.minimum(bv[vj], bf[fj])
    live = np.flatnonzero(o_b > o_a)
    vj, fj, o_a, o_b = vj[live], fj[live], o_a[live], o_b[live]
    run_pair = (gv[vj] * n + iv[vj]) * H + hf[fj]
    run_seg0 = gv[vj] * m
    # the coefficients of every pair (g, i, k), k over the hull vertices: they do not depend on the phase
    ri = R.T[:, :, None]                                                # (G, n, 1)
    kr = np.take_along_axis(R.T, kpad, axis=1)[:, None, :]             # (G, 1, H)
    W2 = np.array([float(w) ** 2 for w in W])[:, None, None]
    Bv = ri * kr                        # A = ri, B = D = ri rk, C = rk
    a_p = (W2 * np.abs(Bv) ** 2 - np.abs(Bv) ** 2).ravel()
    c_p = (W2 * np.abs(kr) ** 2 - np.abs(ri) ** 2).ravel()
    K_p = (W2 * np.conj(kr) * Bv - np.conj(ri) * Bv).ravel()
    # the rows of every run, in chunks of about CHUNK_ROWS rows (the temporaries stay in the cache and the
    # allocator's free lists); max, min and union combine the chunks
    length = o_b - o_a
    ends = np.cumsum(length)
    cuts = np.r_[0, np.searchsorted(ends, np.arange(CHUNK_ROWS, int(ends[-1]) if ends.size else 0, CHUNK_ROWS)),
                 length.size]
    tab = _pair_table(a_p, c_p, K_p)
    low, high, holes = np.zeros(G * m), np.full(G * m, np.inf), []
    for v0, v1 in zip(cuts[:-1], cuts[1:]):
        if v1 <= v0:
            continue
        rep = length[v0:v1]
        pair = np.repeat(run_pair[v0:v1], rep)
        ph = order[np.repeat(o_a[v0:v1], rep) + np.arange(pair.size) - np.repeat(np.cumsum(rep) - rep, rep)]
        seg = np.repeat(run_seg0[v0:v1], rep) + ph
        lo_, hi_, h = _rows_pieces(tab, pair, seg, ph, psi, G * m)
        np.maximum(low, lo_, out=low)
        np.minimum(high, hi_, out=high)
        holes.append(h)
    return low, high, _cat_holes(holes)


def _pair_table(a_p, c_p, K_p):
    """What the rows of :func:`_rows_pieces` need that depends on the pair only."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # 1: a > 0, c > 0 (a hole where b < -2 sqrt(a c)); 2: a > 0, c <= 0 (a (0, x) piece); 3: the rest
        # (a <= 0 or NaN: _sparse_pieces); 0: a > 0 with c NaN (nothing, as in _sparse_pieces)
        cls = np.where(a_p > 0, np.where(c_p > 0, 1, np.where(c_p <= 0, 2, 0)), 3).astype(np.int8)
        thr = np.where(cls == 1, -2.0 * np.sqrt(np.where(cls == 1, a_p * c_p, 0.0)), -np.inf)
        four_ac = 4.0 * a_p * c_p                   # the same product, in the same order, as per row
    return dict(a=a_p, c=c_p, K=K_p, Kr=np.ascontiguousarray(K_p.real), Ki=np.ascontiguousarray(K_p.imag),
                cls=cls, thr=thr, four_ac=four_ac, two=cls == 2, has_two=bool((cls == 2).any()),
                has_rest=bool((cls == 3).any()))


def _rows_pieces(tab, pair, seg, ph, psi, n_seg):
    """:func:`qft.bounds._sparse_pieces` of rows that share per-pair coefficients: row ``j`` is pair ``pair[j]``.

    The same case split and root formulas, with what depends on the pair only
    (:func:`_pair_table`: the class by the signs of ``a`` and ``c``, the hole
    threshold ``-2 sqrt(a c)``, ``4 a c``) computed once per pair, and
    ``cos``/``sin`` of the phase grid gathered per row (the dense engine's
    values).  Rows of the rare classes (``a <= 0``) go through
    ``_sparse_pieces`` itself.
    """
    from .bounds import _cat_holes, _sparse_pieces

    low, high = np.zeros(n_seg), np.full(n_seg, np.inf)
    holes = []
    cos, sin = np.cos(psi), np.sin(psi)
    a_p, c_p = tab["a"], tab["c"]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        b = 2.0 * (tab["Kr"][pair] * cos[ph] - tab["Ki"][pair] * sin[ph])
        h = np.flatnonzero(b < tab["thr"][pair])
        if h.size:
            ph_ = pair[h]
            bb, aa, cc = b[h], a_p[ph_], c_p[ph_]
            q = 0.5 * (np.sqrt(bb * bb - tab["four_ac"][ph_]) - bb)      # b < 0: no cancellation
            x1, x2 = q / aa, cc / q
            holes.append((seg[h], np.minimum(x1, x2), np.maximum(x1, x2)))
        if tab["has_two"]:
            two = np.flatnonzero(tab["two"][pair])
            if two.size:
                pt = pair[two]
                bb, aa, cc = b[two], a_p[pt], c_p[pt]
                q = -0.5 * (bb + np.copysign(np.sqrt(np.maximum(bb * bb - tab["four_ac"][pt], 0.0)), bb))
                np.maximum.at(low, seg[two], np.nan_to_num(np.fmax(q / aa, cc / q), nan=0.0))
        if tab["has_rest"]:
            rest = np.flatnonzero(tab["cls"][pair] == 3)
            if rest.size:
                pr3 = pair[rest]
                lo_, hi_, h3 = _sparse_pieces(a_p[pr3], c_p[pr3], tab["K"][pr3], psi[ph[rest]], seg[rest], n_seg)
                np.maximum(low, lo_, out=low)
                np.minimum(high, hi_, out=high)
                holes.append(h3)
    return low, high, _cat_holes(holes)
