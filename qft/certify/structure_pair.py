"""Exact enclosure of a real zero-pole pair in ratio coordinates, for the certified structure search.

A real zero ``z`` and a real pole ``p`` of a structure give the factor
``(1 + s/z) / (1 + s/p)``.  When the two nearly cancel, an axis-aligned box
in ``(log z, log p)`` covering the near-cancelling band is wide in both
coordinates, so its enclosure (exact per element) is loose for every point
near the diagonal.  Branching instead on ``(p, r)`` with ``z = r p`` makes
the boxes thin across the band; this module encloses the pair over such a
box.

Proof sketch (exact ranges).  At ``s = j w`` put ``u = w / p > 0``.  The
pair's log-magnitude and phase are

- ``M(u, r) = (1/2) ln(1 + u^2/r^2) - (1/2) ln(1 + u^2)``,
- ``Phi(u, r) = atan(u/r) - atan(u) = atan(u (1 - r) / (r + u^2))`` (both
  angles lie in ``[0, pi/2)``, so their difference lies in ``(-pi/2, pi/2)``
  where ``atan(tan(.))`` is the identity).

``dM/dr = -(u^2/r^3) / (1 + u^2/r^2) <= 0`` and ``dPhi/dr = -u / (r^2 +
u^2) <= 0``: for every ``u`` both are largest at ``r_lo`` and least at
``r_hi``.  At fixed ``r``, ``dM/du = u (1 - r^2) / ((r^2 + u^2)(1 + u^2))``
has one sign, so ``M``'s extremes over ``u`` are at the interval's ends;
``dPhi/du = (1 - r)(r - u^2) / ((r^2 + u^2)(1 + u^2))`` changes sign only at
``u = sqrt(r)``, so ``Phi``'s extremes over ``u`` are among the ends and
``sqrt(r)`` clipped to the interval.  Hence ``max M = max(M(u_lo, r_lo),
M(u_hi, r_lo))``, ``min M = min(M(u_lo, r_hi), M(u_hi, r_hi))`` and the same
for ``Phi`` with the clipped critical point added: the exact ranges over the
box (the box in ``(p, r)``, whatever part of it lies outside the structure's
ranges: a superset, so every exclusion stays sound).  Each value is computed
in a form without cancellation (``log1p`` of ``x = u^2 (1 - r^2) / (r^2
(1 + u^2))`` where ``|x| < 1/2``, else the log of ``1 + x`` as one quotient;
the ``atan`` above), and the ranges are
widened outward by ``1e-12`` relative plus ``1e-15`` absolute, far above the
few ulps of these short expressions.
"""

from __future__ import annotations

import numpy as np

__all__ = ["pair_polar", "pair_magnitude", "pair_phase"]


def pair_magnitude(u, r):
    """``ln |(1 + j u / r) / (1 + j u)|`` (u = w / p, r = z / p), without cancellation near r = 1."""
    u2 = u * u
    x = u2 * (1 - r) * (1 + r) / (r * r * (1 + u2))
    # log1p near r = 1 (x small); the plain quotient's log where 1 + x is far from 1 (log1p loses digits
    # there as 1 + x nears 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = np.log((r * r + u2) / (r * r * (1 + u2)))
    return 0.5 * np.where(np.abs(x) < 0.5, np.log1p(x), direct)


def pair_phase(u, r):
    """``arg((1 + j u / r) / (1 + j u))`` = ``atan(u (1 - r) / (r + u^2))``."""
    return np.arctan(u * (1 - r) / (r + u * u))


def pair_polar(p_lo, p_hi, r_lo, r_hi, omega):
    """(log-magnitude lo, hi, phase lo, hi) of ``(1 + s/z)/(1 + s/p)``, ``z = r p``, over the box, at each omega.

    ``p`` in ``[p_lo, p_hi]``, ``r`` in ``[r_lo, r_hi]`` (all positive); see
    the module docstring for why the ranges are exact (then widened outward).

    Example
    -------
    >>> import numpy as np
    >>> m_lo, m_hi, f_lo, f_hi = pair_polar(1.0, 1.0, 1.0, 1.0, np.array([0.5, 3.0]))
    >>> bool(np.all(np.abs(m_lo) < 1e-12) and np.all(np.abs(f_hi) < 1e-12))
    True
    """
    omega = np.asarray(omega, dtype=float)
    u_lo, u_hi = omega / p_hi, omega / p_lo
    m_a = np.maximum(pair_magnitude(u_lo, r_lo), pair_magnitude(u_hi, r_lo))
    m_b = np.minimum(pair_magnitude(u_lo, r_hi), pair_magnitude(u_hi, r_hi))
    c_lo = np.clip(np.sqrt(r_lo), u_lo, u_hi)
    c_hi = np.clip(np.sqrt(r_hi), u_lo, u_hi)
    f_a = np.maximum.reduce([pair_phase(u_lo, r_lo), pair_phase(u_hi, r_lo), pair_phase(c_lo, r_lo)])
    f_b = np.minimum.reduce([pair_phase(u_lo, r_hi), pair_phase(u_hi, r_hi), pair_phase(c_hi, r_hi)])
    pm = 1e-12 * (np.abs(m_a) + np.abs(m_b)) + 1e-15
    pf = 1e-12 * (np.abs(f_a) + np.abs(f_b)) + 1e-15
    return m_b - pm, m_a + pm, f_b - pf, f_a + pf
