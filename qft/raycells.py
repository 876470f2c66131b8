"""Which discs (or points) can matter on which ray: power-diagram pruning for the bound engine.

Every plant-wise spec forbids, for each plant, an open disc of the ``L0``
plane (``a |L0|^2 + 2 Re(K L0) + c < 0`` with ``a > 0``: centre
``-conj(K)/a``, squared radius ``(|K|^2 - a c)/a^2``), and the bound at a phase
``psi`` is the union of the discs met by the ray ``L0 = l e^{j psi}``,
``l > 0``.  The **power diagram** of the discs (the cell of disc ``i`` is where
its power ``|x - z_i|^2 - R_i^2`` is the smallest) partitions the plane, and a
point ``x`` lies in the union iff it lies in the disc of *its own cell's*
owner (the smallest power is negative).  So

    union ∩ ray = ⋃_i (disc_i ∩ cell_i ∩ ray) ⊆ ⋃_{i : cell_i meets the ray} (disc_i ∩ ray) ⊆ union ∩ ray,

i.e. only the discs whose cell meets the ray need to be evaluated on it, and
the result is *identical* (the same intervals from the same rows).  Discs whose
cell is empty (covered by the others in the power sense) are never needed.
With all radii zero the power diagram is the Voronoi diagram: the tracking
engine uses it for the plant nearest ``-L0`` (see :mod:`qft.bounds`).

The cells come from the lower convex hull of the lifted points
``(x, y, |z|^2 - R^2)`` (Qhull): each lower facet is a cell vertex, a site is
the owner of a non-empty cell iff it is a vertex of a lower facet, and an edge
of a lower facet that borders a non-lower facet is an unbounded cell edge
(its direction is the outward normal of the sites' hull edge).  A cell not
containing the origin subtends an arc of directions spanned by its vertices'
and its recession directions' angles; the phases inside that arc (widened by
:data:`ANGLE_MARGIN_RAD`, which can only keep more rows) are the ones where the
site is kept.  Anything degenerate (fewer than four sites, collinear sites, a
Qhull error, a cell touching the origin, an arc of nearly pi) keeps the site at
every phase: the pruning can only drop rows that provably add nothing.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ray_cells", "ray_cells_many", "covered_beyond", "neighbours", "disc_rays", "ANGLE_MARGIN_RAD"]

#: Each cell's arc of directions is widened by this much on both sides.
ANGLE_MARGIN_RAD = 1e-7


def _wrap(x):
    """Angles into [-pi, pi)."""
    return (x + np.pi) % (2.0 * np.pi) - np.pi


def _all_pairs(n, m):
    return np.repeat(np.arange(n), m), np.tile(np.arange(m), n)


def _hull_rows(z, r2):
    """Raw cell data of one diagram: ``(site, angle, near)`` rows, or None without a usable diagram."""
    from scipy.spatial import ConvexHull, QhullError

    t = z.mean()
    scale = float(np.abs(z - t).max())
    if z.size < 4 or not np.isfinite(scale) or scale == 0.0:
        return None
    u = (z - t) / scale
    lift = np.abs(u) ** 2 - r2 / scale ** 2
    lift = lift - lift.mean()
    if not np.all(np.isfinite(lift)):
        return None
    try:
        hull = ConvexHull(np.c_[u.real, u.imag, lift])
    except (QhullError, ValueError):
        return None
    eq, simp, nb = hull.equations, hull.simplices, hull.neighbors
    lower = eq[:, 2] < 0
    if not lower.any():
        return None
    fl = np.flatnonzero(lower)
    # the cell vertex of each lower facet z = alpha x + beta y + gamma is (alpha, beta)/2, back in L0 units
    e = eq[fl]
    vert = t + scale * ((-e[:, 0] - 1j * e[:, 1]) / (2.0 * e[:, 2]))
    sf = simp[fl]
    # unbounded edges: a lower facet's edge shared with a non-lower facet
    f_idx, j_idx = np.nonzero(~lower[nb[fl]])             # neighbour j is opposite vertex j
    s = sf[f_idx]
    rng = np.arange(f_idx.size)
    a, b, o = s[rng, (j_idx + 1) % 3], s[rng, (j_idx + 2) % 3], s[rng, j_idx]
    nrm = -1j * (u[b] - u[a])                             # perpendicular to the sites' hull edge
    flip = (nrm.real * (u[o] - u[a]).real + nrm.imag * (u[o] - u[a]).imag) > 0
    nang = np.angle(np.where(flip, -nrm, nrm))            # pointing away from the third site
    site = np.concatenate([sf.ravel(), a, b])
    ang = np.concatenate([np.repeat(np.angle(vert), 3), nang, nang])
    near = np.concatenate([np.repeat(np.abs(vert) <= 1e-9 * (abs(t) + scale), 3), np.zeros(2 * a.size, bool)])
    return site, ang, near


def _cell_arcs(groups):
    """Per site of every group ``(mid, half, full)``: its cell's arc of directions seen from the origin.

    ``groups`` is a list of ``(z, r2)`` diagrams; sites are numbered group
    after group.  ``full`` marks sites kept at every phase (every site of a
    group without a usable diagram); sites with an empty cell get ``half = -1``.
    """
    sizes = np.array([z.size for z, _ in groups], dtype=np.intp)
    offset = np.r_[0, np.cumsum(sizes)]
    n = int(offset[-1])
    mid, half, full = np.zeros(n), np.full(n, -1.0), np.zeros(n, dtype=bool)
    sites, angs, nears = [], [], []
    for gi, (z, r2) in enumerate(groups):
        rows = _hull_rows(z, r2)
        if rows is None:
            full[offset[gi]:offset[gi + 1]] = True
            continue
        sites.append(rows[0] + offset[gi])
        angs.append(rows[1])
        nears.append(rows[2])
        # the cell holding the origin (smallest power there; ties kept): every direction
        p0 = np.abs(z) ** 2 - r2
        full[offset[gi]:offset[gi + 1]] |= p0 <= p0.min() + 2e-14 * (np.abs(z).max() ** 2 + np.abs(r2).max()
                                                                    + 1e-300)     # ~100 roundings
    if sites:
        _site_arcs(np.concatenate(sites), np.concatenate(angs), np.concatenate(nears), mid, half, full)
    return mid, half, full, offset


def _site_arcs(site, ang, near, mid, half, full) -> None:
    """Per site, the arc of directions its cell's points span (``mid`` +- ``half``; ``full``: every direction).

    ``site, ang, near``: one entry per point of a cell (its site, its direction, and whether it
    touches the origin); written into ``mid, half, full`` at the sites that have points.
    """
    order = np.argsort(site, kind="stable")
    site, ang, near = site[order], ang[order], near[order]
    first = np.flatnonzero(np.r_[True, site[1:] != site[:-1]])
    owners = site[first]
    ref = ang[first]
    rel = _wrap(ang - np.repeat(ref, np.diff(np.r_[first, site.size])))
    lo = np.minimum.reduceat(rel, first)
    hi = np.maximum.reduceat(rel, first)
    touch = np.logical_or.reduceat(near, first)
    mid[owners] = ref + 0.5 * (lo + hi)
    half[owners] = 0.5 * (hi - lo)
    full[owners] |= touch | (hi - lo >= np.pi - 1e-6)


def ray_cells_many(groups, psi):
    """:func:`ray_cells` of several diagrams at once: ``[(site, phase), ...]``, one pair of arrays per group.

    Example
    -------
    >>> z = np.array([10 + 0.1 * (x + 1j * y) for x in range(-2, 3) for y in range(-2, 3)])
    >>> [s.size for s, _ in ray_cells_many([(z, np.zeros(25)), (z[:3], np.zeros(3))], np.array([0.5]))]
    [7, 3]
    """
    psi = np.asarray(psi, dtype=float)
    groups = [(np.asarray(z, dtype=complex), np.asarray(r2, dtype=float)) for z, r2 in groups]
    mid, half, full, offset = _cell_arcs(groups)
    site, phase = _arc_pairs(mid, half, full, psi)
    order = np.argsort(site, kind="stable")
    site, phase = site[order], phase[order]
    cut = np.searchsorted(site, offset)
    return [(site[cut[g]:cut[g + 1]] - offset[g], phase[cut[g]:cut[g + 1]]) for g in range(len(groups))]


def ray_cells(z, r2, psi):
    """``(site, phase)`` index pairs: the sites whose power cell meets the ray ``l e^{j psi}``.

    Parameters
    ----------
    z : np.ndarray of complex, shape (n,)
        Disc centres (points of the ``L0`` plane), pairwise distinct or not.
    r2 : np.ndarray of float, shape (n,)
        Squared radii (zeros: the Voronoi diagram of the points).
    psi : np.ndarray of float, shape (m,)
        Ray directions in radians.

    Returns
    -------
    site, phase : np.ndarray of int
        Every pair ``(i, p)`` for which cell ``i`` may meet ray ``p``
        (a superset of the exact pairs: margins and degenerate cases keep
        more).  Without a usable diagram every pair is returned.

    Example
    -------
    A 5 x 5 grid of points around 10 (spacing 0.1): the ray at 0.5 rad
    passes above the grid and meets only the cells of its left column and
    top row (unbounded, they reach out to the ray), 7 of the 25:

    >>> z = np.array([10 + 0.1 * (x + 1j * y) for x in range(-2, 3) for y in range(-2, 3)])
    >>> site, phase = ray_cells(z, np.zeros(25), np.array([0.5]))
    >>> sorted((round(float(z[s].real), 1), round(float(z[s].imag), 1)) for s in site)
    [(9.8, 0.0), (9.8, 0.1), (9.8, 0.2), (9.9, 0.2), (10.0, 0.2), (10.1, 0.2), (10.2, 0.2)]
    """
    return ray_cells_many([(z, r2)], psi)[0]


def covered_beyond(z, r2, radius, nb=None, k=10):
    """Sites whose power cell lies strictly inside the disc ``|x - z_i| < radius_i``.

    Proof sketch.  Write ``x = z_i + t e^{j theta}`` and let ``d_j``,
    ``theta_j`` be the distance and direction of site ``j`` seen from
    ``z_i``.  Site ``j`` has the smaller power at ``x``
    (``|x - z_j|^2 - r2_j < |x - z_i|^2 - r2_i``) iff
    ``cos(theta - theta_j) > nu_j / (2 t d_j)`` with
    ``nu_j = d_j^2 + r2_i - r2_j``.  For every ``t >= radius_i`` that
    threshold is at most ``max(nu_j, 0) / (2 radius_i d_j)``, so ``j`` beats
    ``i`` at every distance ``>= radius_i`` in the directions of the arc
    ``theta_j +- acos(max(nu_j, 0) / (2 radius_i d_j))``.  When the arcs of a
    few nearest sites cover the whole circle of directions, no point at
    distance ``>= radius_i`` belongs to cell ``i``: the closed cell lies in the
    open disc.  Using only some sites makes the test stricter, never looser;
    each arc is narrowed by :data:`ANGLE_MARGIN_RAD`.

    Parameters
    ----------
    z : np.ndarray of complex, shape (n,)
        Pairwise distinct sites.
    r2 : np.ndarray of float, shape (n,)
        Power weights (squared radii; zeros for the Voronoi diagram).
    radius : np.ndarray of float, shape (n,)
        The disc radius to test for each site.
    nb : np.ndarray of int, shape (n, k), optional
        The neighbours taking part in the test (indices into ``z``; ``-1``
        for none); default the ``k`` nearest (:func:`neighbours`).
    k : int
        How many nearest sites take part when ``nb`` is not given.

    Returns
    -------
    np.ndarray of bool, shape (n,)
        True where the cell is proved inside the disc.

    Example
    -------
    The centre of a 3 x 3 grid of points (spacing 1) has the unit square
    around it as its Voronoi cell: inside a disc of radius 0.8, not 0.7:

    >>> g = np.array([x + 1j * y for x in (-1, 0, 1) for y in (-1, 0, 1)])
    >>> inside = [covered_beyond(g, np.zeros(9), np.full(9, r))[4] for r in (0.8, 0.7)]
    >>> [bool(x) for x in inside]
    [True, False]
    """
    z = np.asarray(z, dtype=complex)
    n = z.size
    nb = neighbours(z, k) if nb is None else np.asarray(nb)
    if nb.shape[1] < 3:
        return np.zeros(n, dtype=bool)
    valid_nb = nb >= 0
    nb = np.where(valid_nb, nb, 0)
    dz = z[nb] - z[:, None]
    d = np.abs(dz)
    rad = np.asarray(radius, dtype=float)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.maximum(d * d + r2[:, None] - r2[nb], 0.0) / (2.0 * rad * d)
    ok = np.isfinite(t) & (t < 1.0) & (d > 0) & (rad > 0) & valid_nb
    half = np.where(ok, np.arccos(np.where(ok, t, 0.0)) - ANGLE_MARGIN_RAD, 0.0)
    arc = half > 0
    whole = (half >= np.pi).any(axis=1)
    start = np.where(arc, (np.angle(dz) - half) % (2.0 * np.pi), np.inf)
    order = np.argsort(start, axis=1)
    s = np.take_along_axis(start, order, axis=1)
    e = s + 2.0 * np.take_along_axis(half, order, axis=1)
    e = np.where(np.isfinite(s), e, -np.inf)
    run = np.maximum.accumulate(e, axis=1)
    valid = np.isfinite(s)
    link = ((s[:, 1:] <= run[:, :-1]) | ~valid[:, 1:]).all(axis=1)
    last = run[:, -1]
    return whole | (valid[:, 0] & link & (last >= s[:, 0] + 2.0 * np.pi))


def neighbours(z, k=10):
    """The ``k`` nearest other sites of each site, in whitened coordinates: ``(n, k)`` indices.

    Whitening (principal axes scaled to unit spread) makes a thin template
    (columns of nearly coincident points) look like a grid, so that the
    neighbours surround each point; the choice affects only how much
    :func:`covered_beyond` proves, never its soundness.  ``-1`` pads when
    there are fewer than ``k + 1`` sites.

    Example
    -------
    >>> neighbours(np.array([0, 1, 3, 10]), k=2).tolist()
    [[1, 2], [0, 2], [1, 0], [2, 1]]
    """
    from scipy.spatial import cKDTree

    z = np.asarray(z, dtype=complex)
    n = z.size
    k = int(k)
    if n < 2:
        return np.full((n, k), -1, dtype=np.intp)
    pts = np.c_[z.real, z.imag]
    pts = pts - pts.mean(axis=0)
    evals, evecs = np.linalg.eigh(pts.T @ pts / n)
    scale = np.sqrt(np.maximum(evals, evals.max() * 1e-24) + 1e-300)
    w = (pts @ evecs) / scale
    kk = min(k, n - 1)
    _, nb = cKDTree(w).query(w, k=kk + 1)
    nb = np.asarray(nb, dtype=np.intp).reshape(n, kk + 1)[:, 1:]
    if kk < k:
        nb = np.c_[nb, np.full((n, k - kk), -1, dtype=np.intp)]
    return nb


def disc_rays(z, r2, psi):
    """``(site, phase)`` pairs of the discs that the ray ``l e^{j psi}`` meets (each disc on its own).

    A disc of centre ``z`` and radius ``R < |z|`` is seen from the origin
    within ``arg z +- asin(R/|z|)``; a disc holding the origin meets every
    ray.  A row whose disc misses a ray forbids nothing on it, so this is an
    exact filter (widened by :data:`ANGLE_MARGIN_RAD`), cheaper than the
    power diagram when the discs are small.

    Example
    -------
    >>> site, phase = disc_rays(np.array([10.0 + 0j, -10.0]), np.array([1.0, 1.0]), np.array([0.0, 0.05, 0.2]))
    >>> list(zip(site.tolist(), phase.tolist()))
    [(0, 0), (0, 1)]
    """
    z = np.asarray(z, dtype=complex)
    r2 = np.asarray(r2, dtype=float)
    with np.errstate(invalid="ignore"):
        half = np.where(np.abs(z) ** 2 > r2, np.arcsin(np.minimum(np.sqrt(r2) / np.abs(z), 1.0)), np.pi)
    return _arc_pairs(np.angle(z), half, half >= np.pi / 2 - 1e-6, np.asarray(psi, dtype=float))


def _arc_pairs(mid, half, full, psi):
    """``(site, phase)`` of every site at the phases within ``mid +- half`` (widened); ``full``: every phase."""
    m = psi.size
    pm = psi % (2.0 * np.pi)
    order = np.argsort(pm, kind="stable")
    ps = pm[order]
    keep = (half >= 0) & ~full
    idx = np.flatnonzero(keep)
    lo = (mid[idx] - half[idx] - ANGLE_MARGIN_RAD) % (2.0 * np.pi)
    width = 2.0 * half[idx] + 2.0 * ANGLE_MARGIN_RAD
    hi = lo + width
    s1, e1 = np.searchsorted(ps, lo, "left"), np.searchsorted(ps, np.minimum(hi, 2.0 * np.pi), "right")
    e2 = np.searchsorted(ps, hi - 2.0 * np.pi, "right")          # wrapped part from 0
    c1 = np.maximum(e1 - s1, 0)
    c2 = np.where(hi > 2.0 * np.pi, e2, 0)
    sites, phases = [], []
    for cnt, st in zip((c1, c2), (s1, np.zeros_like(s1))):
        tot = int(cnt.sum())
        off = np.repeat(np.cumsum(cnt) - cnt, cnt)
        sites.append(np.repeat(idx, cnt))
        phases.append(order[np.repeat(st, cnt) + np.arange(tot) - off])
    fidx = np.flatnonzero(full)
    return (np.concatenate([*sites, np.repeat(fidx, m)]),
            np.concatenate([*phases, np.tile(np.arange(m), fidx.size)]))
