"""Ray cells of many small power diagrams, the post-processing of every diagram in one batch.

:func:`qft.raycells.ray_cells_many` calls :func:`qft.raycells._hull_rows` once
per diagram, a few dozen numpy calls on arrays of a few dozen facets each:
with ten diagrams of 37 sites that overhead is most of its time.  Here each
diagram still gets its own Qhull call on the lifted points of ``_hull_rows``
(the same translation to the centroid, scale and lift, computed for all
diagrams at once: sums by ``reduceat``, so the centroid may differ in its last
bits, a different similarity transform for conditioning, the same diagram),
and everything after it (cell vertices, unbounded edges, per-site arcs, the
origin's cell) runs once on the facets of all diagrams together.  Every step
is elementwise per facet or per site, or a min/max over one site's rows in
the same order, so the ``(site, phase)`` pairs are those of
``ray_cells_many`` (a test compares them on random diagrams) and keep its
soundness argument (every owner of a point of the ray is kept; the margins
of :mod:`qft.raycells` cover rounding).
"""

from __future__ import annotations

import numpy as np

from .raycells import ANGLE_MARGIN_RAD, _arc_pairs, _site_arcs

__all__ = ["ray_cells_flat", "ray_cell_intervals"]


def _cell_arcs_batch(groups):
    """:func:`qft.raycells._cell_arcs`: ``(mid, half, full, offset)`` per site of every group.

    The translation ``t`` (centroid), scale and lift of each group are those of
    :func:`qft.raycells._hull_rows`, computed for all groups at once (sums by
    ``reduceat``, so ``t`` may differ from ``z.mean()`` in the last bits: a
    different similarity transform for Qhull's conditioning, the same diagram).
    """
    from scipy.spatial import ConvexHull, QhullError

    sizes = np.array([z.size for z, _ in groups], dtype=np.intp)
    offset = np.r_[0, np.cumsum(sizes)]
    n = int(offset[-1])
    mid, half, full = np.zeros(n), np.full(n, -1.0), np.zeros(n, dtype=bool)
    if n == 0:
        return mid, half, full, offset
    z_all = np.concatenate([z for z, _ in groups])
    r2_all = np.concatenate([r2 for _, r2 in groups])
    nz = np.flatnonzero(sizes)
    starts = offset[:-1][nz]
    gid = np.repeat(np.arange(len(groups)), sizes)
    t_g = np.zeros(len(groups), dtype=complex)
    t_g[nz] = np.add.reduceat(z_all, starts) / sizes[nz]
    dz = z_all - t_g[gid]
    adz = np.abs(dz)
    s_g = np.zeros(len(groups))
    s_g[nz] = np.maximum.reduceat(adz, starts)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u_all = dz / s_g[gid]
        lift = np.abs(u_all) ** 2 - r2_all / s_g[gid] ** 2
        lm = np.zeros(len(groups))
        lm[nz] = np.add.reduceat(lift, starts) / sizes[nz]
        lift = lift - lm[gid]
        bad = np.zeros(len(groups), dtype=bool)
        bad[nz] = np.logical_or.reduceat(~np.isfinite(lift), starts)
    pts = np.c_[u_all.real, u_all.imag, lift]
    usable = (sizes >= 4) & np.isfinite(s_g) & (s_g != 0.0) & ~bad
    eqs, simps, nbs, fgroup, used = [], [], [], [], []
    n_facets = 0
    for gi in range(len(groups)):
        hull = None
        if usable[gi]:
            try:
                hull = ConvexHull(pts[offset[gi]:offset[gi + 1]])
            except (QhullError, ValueError):
                hull = None
        if hull is None or not (hull.equations[:, 2] < 0).any():
            full[offset[gi]:offset[gi + 1]] = True
            continue
        eqs.append(hull.equations)
        simps.append(hull.simplices + offset[gi])
        nbs.append(hull.neighbors + n_facets)
        n_facets += hull.equations.shape[0]
        fgroup.append(np.full(hull.equations.shape[0], gi, dtype=np.intp))
        used.append(gi)
    if not used:
        return mid, half, full, offset
    eq, simp, nb = np.concatenate(eqs), np.concatenate(simps), np.concatenate(nbs)
    fg = np.concatenate(fgroup)                                     # facet -> group
    lower = eq[:, 2] < 0
    fl = np.flatnonzero(lower)
    e = eq[fl]
    tf, sf_scale = t_g[fg[fl]], s_g[fg[fl]]
    vert = tf + sf_scale * ((-e[:, 0] - 1j * e[:, 1]) / (2.0 * e[:, 2]))
    sf = simp[fl]
    nb_low = ~lower[nb[fl]]
    f_idx = np.flatnonzero(nb_low)
    j_idx = f_idx % 3
    f_idx = f_idx // 3
    s = sf[f_idx]
    rng = np.arange(f_idx.size)
    a, b, o = s[rng, (j_idx + 1) % 3], s[rng, (j_idx + 2) % 3], s[rng, j_idx]
    ua, ub, uo = u_all[a], u_all[b], u_all[o]
    nrm = -1j * (ub - ua)
    flip = (nrm.real * (uo - ua).real + nrm.imag * (uo - ua).imag) > 0
    nang = np.angle(np.where(flip, -nrm, nrm))
    site = np.concatenate([sf.ravel(), a, b])
    ang = np.concatenate([np.repeat(np.angle(vert), 3), nang, nang])
    near = np.concatenate([np.repeat(np.abs(vert) <= 1e-9 * (np.abs(tf) + sf_scale), 3),
                           np.zeros(2 * a.size, bool)])
    # the cell holding the origin (smallest power there; ties kept): every direction
    az = np.abs(z_all)
    p0 = az ** 2 - r2_all
    ug = np.zeros(len(groups), dtype=bool)
    ug[used] = True
    p_min, z_max, r_max = (np.zeros(len(groups)) for _ in range(3))
    p_min[nz] = np.minimum.reduceat(p0, starts)
    z_max[nz] = np.maximum.reduceat(az, starts)
    r_max[nz] = np.maximum.reduceat(np.abs(r2_all), starts)
    tol = p_min + 2e-14 * (z_max ** 2 + r_max + 1e-300)             # ~100 roundings
    full |= ug[gid] & (p0 <= tol[gid])
    _site_arcs(site, ang, near, mid, half, full)
    return mid, half, full, offset


def ray_cells_flat(groups, psi):
    """The pairs of :func:`qft.raycells.ray_cells_many`, flat: ``(group, site, phase)`` index arrays.

    ``site`` is the index within its group's diagram.  The same pairs as
    ``ray_cells_many`` (in another order).

    Example
    -------
    >>> z = np.array([10 + 0.1 * (x + 1j * y) for x in range(-2, 3) for y in range(-2, 3)])
    >>> g, s, p = ray_cells_flat([(z, np.zeros(25)), (z[:3], np.zeros(3))], np.array([0.5]))
    >>> np.bincount(g).tolist()
    [7, 3]
    """
    psi = np.asarray(psi, dtype=float)
    groups = [(np.asarray(z, dtype=complex), np.asarray(r2, dtype=float)) for z, r2 in groups]
    mid, half, full, offset = _cell_arcs_batch(groups)
    site, phase = _arc_pairs(mid, half, full, psi)
    group = np.searchsorted(offset, site, side="right") - 1
    return group, site - offset[group], phase


def ray_cell_intervals(groups, psi):
    """The pairs of :func:`ray_cells_flat` as runs of phases: ``(group, site, start, stop), order``.

    Site ``site`` of ``group`` meets the rays ``psi[order[start:stop]]`` of
    each of its runs (one or two per site, the second where its arc wraps
    past angle 0; all of ``range(m)`` for a site kept at every phase), with
    ``order`` the phases sorted by angle mod 2 pi: the runs of
    :func:`qft.raycells._arc_pairs`, by the same searches, not expanded.

    Example
    -------
    >>> z = np.array([10 + 0.1 * (x + 1j * y) for x in range(-2, 3) for y in range(-2, 3)])
    >>> (g, s, a, b), order = ray_cell_intervals([(z, np.zeros(25))], np.array([0.5]))
    >>> int((b - a).sum())
    7
    """
    psi = np.asarray(psi, dtype=float)
    groups = [(np.asarray(z, dtype=complex), np.asarray(r2, dtype=float)) for z, r2 in groups]
    mid, half, full, offset = _cell_arcs_batch(groups)
    m = psi.size
    pm = psi % (2.0 * np.pi)
    order = np.argsort(pm, kind="stable")
    ps = pm[order]
    idx = np.flatnonzero((half >= 0) & ~full)
    lo = (mid[idx] - half[idx] - ANGLE_MARGIN_RAD) % (2.0 * np.pi)
    hi = lo + (2.0 * half[idx] + 2.0 * ANGLE_MARGIN_RAD)
    s1, e1 = np.searchsorted(ps, lo, "left"), np.searchsorted(ps, np.minimum(hi, 2.0 * np.pi), "right")
    e2 = np.where(hi > 2.0 * np.pi, np.searchsorted(ps, hi - 2.0 * np.pi, "right"), 0)
    fidx = np.flatnonzero(full)
    site = np.concatenate([idx, idx, fidx])
    start = np.concatenate([s1, np.zeros_like(e2), np.zeros(fidx.size, dtype=np.intp)])
    stop = np.concatenate([np.maximum(e1, s1), e2, np.full(fidx.size, m, dtype=np.intp)])
    run = stop > start
    site, start, stop = site[run], start[run], stop[run]
    group = np.searchsorted(offset, site, side="right") - 1
    return (group, site - offset[group], start, stop), order
