"""Chart geometry of the shaper (no Bokeh, no matplotlib): bound polylines, forbidden quads, M-circles.

Bounds come from :class:`qft.bounds.Bounds` (exact forbidden ``|L0|``
intervals per phase of the grid); their edges are linked into polylines
phase by phase.  An edge is a lower end of a forbidden interval ("stay
below") or an upper end ("stay above"); edges at neighbouring phases within
:data:`LINK_DB` join one polyline.
"""

from __future__ import annotations

import math

import numpy as np

from ..bounds import Bounds, forbidden_intervals

__all__ = ["bound_polylines", "forbidden_quads", "m_circles", "LINK_DB", "CLIP_DB"]

#: Largest dB jump between neighbouring phases that still joins one polyline.
LINK_DB = 8.0
#: Ends of an open forbidden interval are drawn at this many dB (the chart clips them).
CLIP_DB = 400.0


def bound_polylines(bounds: Bounds, label: str, omega_index: int) -> tuple[list[list[float]], list[list[float]],
                                                                           list[str]]:
    """Edges of the forbidden region of one spec (or ``"all"``) at one design frequency.

    Returns
    -------
    xs, ys : list of list of float
        Polylines in (phase deg, dB).
    kinds : list of str
        ``"above"`` (an upper edge: the loop must stay above it) or ``"below"``.

    Example
    -------
    >>> from qft.spec import load_spec
    >>> from qft.bounds import compute_bounds
    >>> b = compute_bounds(load_spec("specs/pitch.yaml"), phase_step_deg=5.0)
    >>> xs, ys, kinds = bound_polylines(b, "all", 5)
    >>> len(xs) > 0 and set(kinds) <= {"above", "below"}
    True
    """
    ph, lo, hi = bounds.select(label, omega_index)
    step = float(bounds.phase_deg[1] - bounds.phase_deg[0]) if bounds.phase_deg.size > 1 else 1.0
    xs: list[list[float]] = []
    ys: list[list[float]] = []
    kinds: list[str] = []
    for kind, vals in (("above", hi), ("below", lo)):
        fin = np.isfinite(vals)
        p, v = ph[fin], vals[fin]
        order = np.lexsort((v, p))
        p, v = p[order], v[order]
        active: list[int] = []                    # indices into xs of lines ending at the previous phase
        last_phase = None
        for phase in np.unique(p):
            here = v[p == phase]
            cont = last_phase is not None and abs(phase - last_phase - step) < 1e-9
            free = list(active) if cont else []
            new_active = []
            for y in here:
                best, dist = None, LINK_DB
                for li in free:
                    d = abs(ys[li][-1] - y)
                    if d < dist:
                        best, dist = li, d
                if best is None:
                    xs.append([float(phase)])
                    ys.append([float(y)])
                    kinds.append(kind)
                    new_active.append(len(xs) - 1)
                else:
                    xs[best].append(float(phase))
                    ys[best].append(float(y))
                    free.remove(best)
                    new_active.append(best)
            active, last_phase = new_active, phase
    return xs, ys, kinds


def forbidden_quads(bounds: Bounds, label: str, omega_index: int) -> dict[str, np.ndarray]:
    """The forbidden region of one spec at one frequency as quads (one per phase and interval), dB clipped."""
    ph, lo, hi = bounds.select(label, omega_index)
    step = float(bounds.phase_deg[1] - bounds.phase_deg[0]) if bounds.phase_deg.size > 1 else 1.0
    return {"left": ph - step / 2, "right": ph + step / 2,
            "bottom": np.clip(lo, -CLIP_DB, CLIP_DB), "top": np.clip(hi, -CLIP_DB, CLIP_DB)}


def m_circles(levels_db=(-12.0, -6.0, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0, 12.0),
              phase_step_deg: float = 0.5) -> list[tuple[float, list[float], list[float]]]:
    """Closed-loop ``|T| = |L/(1+L)|`` contours on the Nichols chart: ``[(level_db, xs, ys)]``.

    Each contour is the edge of the stability bound of a single plant with
    ``W = 10^(level/20)`` (:func:`qft.bounds.forbidden_intervals`), so the
    chart's M-circles are the bound engine's exact solution.

    Example
    -------
    The 0 dB contour (``|T| = 1``) is ``|L| = 1/(2 cos psi)``: -6.02 dB at -360 deg:

    >>> lvl, xs, ys = [c for c in m_circles(phase_step_deg=5.0) if c[0] == 0.0][0]
    >>> round(min(ys), 2)
    -6.02
    """
    psi_deg = np.arange(-360.0, 0.0 + 1e-9, phase_step_deg)
    out = []
    for level in levels_db:
        W = 10 ** (level / 20)
        seg, lo, hi = forbidden_intervals("stability", [1.0], 1.0, W, np.radians(psi_deg))
        with np.errstate(divide="ignore"):
            lo_db, hi_db = 20 * np.log10(lo), 20 * np.log10(hi)
        # one closed curve: lower edges left to right, upper edges back (|T| > W is the inside for W > 1)
        pts_lo = [(psi_deg[s], y) for s, y in zip(seg, lo_db) if math.isfinite(y)]
        pts_hi = [(psi_deg[s], y) for s, y in zip(seg, hi_db) if math.isfinite(y)]
        pts = pts_lo + pts_hi[::-1] if W > 1 else pts_lo + [(math.nan, math.nan)] + pts_hi
        if not pts:
            continue
        xs = [float(p[0]) for p in pts]
        ys = [float(p[1]) for p in pts]
        out.append((float(level), xs, ys))
    return out
