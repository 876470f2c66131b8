"""Necessary conditions of passing the checker, for the certified structure search.

:func:`proof_rows` poses, for one posing, a finite set of (spec, frequency,
plant or plant pair) requirements that **every** controller passing
:func:`qft.check.check_design` in that posing must meet.  The certified
search (:mod:`qft.certify.structure`) discards a parameter box only when it
proves that no point of the box meets one of them, so its lower bound and its
claim "no controller of this structure exists" hold for the checker's
verdict itself, not for a relaxed or margined copy of it.

Why each requirement is necessary
---------------------------------
- **Frequencies.** Each frequency used is one the checker evaluates: the
  design frequencies a spec applies at (its bounds verdict), and, where the
  posing judges a spec densely (``dense``: every spec, ``stability-dense``:
  the stability spec), points of the checker's own dense grid of that spec
  (:func:`qft.check._spec_grid` with the checker's default 1000 points and 1
  decade, sub-sampled: any subset of necessary conditions is necessary).
  A design failing at one of them fails the checker, whatever happens
  elsewhere: infeasibility at a finite set of frequencies is a proof.
- **Plants.** The checker judges every sampled plant; the rows use a subset
  (the hull vertices of each template and the nominal; for tracking, the
  ordered pairs of the hull vertices of ``P0/P``): fewer plants, weaker but
  still necessary conditions.
- **Tracking.** The rows ask ``|T_i| / |T_k| <= |TU| / |TL|`` for each pair:
  the spread the checker judges without a prefilter, and implied by the
  prefilter envelope ``TL <= |F T_i| <= TU`` with one ``F`` for every plant.
  No share of the corridor is kept back (the design search's
  ``tracking_share`` is a design choice, not a requirement).
- **Margins and tolerance.** No weight margin; every weight is *raised* by
  twice the checker's equality tolerance (:data:`qft.check.EQUALITY_TOL_DB`),
  and the search shrinks every forbidden magnitude interval by as much, so a
  design the checker passes within its tolerance is never discarded.

Beyond the dense grid (opt-in, ``whole_axis_decades > 0``): a weight spec
without a frequency restriction applies at every frequency ``w > 0``, so rows
at frequencies beyond the checker's grid (weight specs without a frequency
restriction, no dead time in the plants) are necessary conditions of **meeting
the spec** there (within the checker's tolerance, as every row).  They are not
necessary conditions of the checker's verdict as such: the checker decides
beyond its grid by its exact whole-axis test (:func:`qft.check._whole_axis`),
which falls back to the dense grid when its exact arithmetic raises.  A proof
using these rows is therefore about the controllers that pass the check *and*
meet every weight spec at every frequency (unconditionally; see
:attr:`qft.certify.structure.StructureCertificate.claim`).

Measured (FRD) members are judged by the checker at their own frequencies
only; :func:`proof_rows` returns None for such plants (no certified claim).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bounds import hull_vertices
from ..check import EQUALITY_TOL_DB, _has_delay_plants, _spec_grid

__all__ = ["ProofRows", "proof_rows", "TOLERANCE_DB", "DENSE_TYPES"]

#: dB by which every requirement is relaxed: twice the checker's equality tolerance.
TOLERANCE_DB = 2.0 * EQUALITY_TOL_DB

#: The spec types each posing judges on the dense grid (None: every type).
DENSE_TYPES = {"design-frequencies": frozenset(), "stability-dense": frozenset({"stability"}), "dense": None}


@dataclass
class ProofRows:
    """What :class:`qft.certify.structure._Constraints` reads: ``problem``, ``omega_all``, ``groups``.

    ``groups`` holds ``(spec, omega, P, W, hulls, every)`` per spec, as
    :class:`qft.shaping._Problem` does, with the unmargined, tolerance-raised
    limits ``W`` (plain ratios) at checker frequencies ``omega`` (rad/s), and
    ``every[j]``: every plant is a row at ``omega[j]`` (else the template's
    hull vertices and the nominal).
    """

    problem: object
    omega_all: np.ndarray
    groups: list
    posing: str
    pool_points: int


def _subsample(grid: np.ndarray, keep: np.ndarray, n: int) -> np.ndarray:
    """``n`` points of ``grid`` evenly spaced in index (log-spaced for a geometric grid), with ``keep``."""
    if grid.size <= n:
        return np.union1d(grid, keep)
    idx = np.unique(np.round(np.linspace(0, grid.size - 1, n)).astype(int))
    return np.union1d(grid[idx], keep)


def proof_rows(problem, posing: str, pool_points: int = 120, points: int = 1000,
               decades: float = 1.0, all_plants_max: int = 1000, extra: dict | None = None,
               every_frequency: bool = False, whole_axis_decades: float = 0.0,
               whole_axis_points: int = 60) -> ProofRows | None:
    """Necessary conditions of passing the checker in ``posing`` (see the module docstring).

    Parameters
    ----------
    problem : qft.spec.Problem
    posing : str
        ``design-frequencies``, ``stability-dense`` or ``dense``.
    pool_points : int
        Points taken from each densely judged spec's checker grid.
    points, decades : int, float
        The checker's dense grid (:func:`qft.check.check_design`'s defaults).
    all_plants_max : int
        Up to this many plants, every plant is a row at the design
        frequencies (else the hull vertices, as at the other frequencies).
    every_frequency : bool
        Every plant a row at every frequency (not only the design ones).
    extra : dict, optional
        ``{spec label: frequencies}`` added to a densely judged spec: points
        of that spec's checker grid (others are dropped), e.g. where a
        candidate violates it (:func:`worst_grid_points`).
    whole_axis_decades, whole_axis_points : float, int
        When positive: ``whole_axis_points`` log-spaced frequencies on each
        side beyond the dense grid, over that many decades, for weight specs
        without a frequency restriction and plants without a dead time (see
        the module docstring: necessary conditions of meeting the weight
        specs at every frequency).

    Returns
    -------
    ProofRows or None
        None for a plant with measured members.

    Example
    -------
    >>> import numpy as np
    >>> from qft.expr import Expression
    >>> from qft.plant import Plant
    >>> from qft.spec import Problem, Spec
    >>> p = Problem("p", Plant.from_parameters(Expression.parse("1/s"), []), np.array([1.0, 10.0]),
    ...             (Spec("stability", "st", weight=Expression.parse("1.2")),))
    >>> r = proof_rows(p, "dense", pool_points=5)
    >>> r.omega_all.size, float(r.omega_all.min()), float(r.omega_all.max())
    (7, 0.1, 100.0)
    """
    if problem.plant.measured_members():
        return None
    dense_types = DENSE_TYPES[posing]
    w = problem.frequencies
    relax = 10 ** (TOLERANCE_DB / 20)
    groups = []
    for spec in problem.specs:
        omega = w[spec.applies(w)]
        if dense_types is None or spec.type in dense_types:
            grid = np.asarray(_spec_grid(problem, spec, points, decades), dtype=float)
            omega = _subsample(grid, omega, pool_points)
            if whole_axis_decades > 0 and spec.type != "tracking" and spec.frequencies is None and \
                    not _has_delay_plants(problem):
                lo_w, hi_w = float(grid.min()), float(grid.max())
                beyond = np.r_[np.geomspace(lo_w * 10 ** -whole_axis_decades, lo_w, whole_axis_points)[:-1],
                               np.geomspace(hi_w, hi_w * 10 ** whole_axis_decades, whole_axis_points)[1:]]
                omega = np.union1d(omega, beyond)
            if extra and spec.label in extra:
                omega = np.union1d(omega, np.intersect1d(np.asarray(extra[spec.label], dtype=float), grid))
        if omega.size == 0:
            continue
        P = problem.plant.freqresp(omega)
        W = np.asarray(spec.limit(omega), dtype=float) * relax
        ok = np.isfinite(W) & (W > 0)
        omega, P, W = omega[ok], P[:, ok], W[ok]
        if omega.size == 0:
            continue
        hulls = [hull_vertices(1.0 / (P[:, j] / P[0, j])) for j in range(omega.size)] \
            if spec.type == "tracking" else None
        # every plant at the design frequencies (where the optimum is decided); elsewhere each template's
        # hull vertices and the nominal (tracking: the hull vertices' pairs, exact for the spread)
        every = (np.isin(omega, w) | every_frequency) & (P.shape[0] <= all_plants_max)
        groups.append((spec, omega, P, W, hulls, every))
    omega_all = np.unique(np.concatenate([g[1] for g in groups])) if groups else np.zeros(0)
    return ProofRows(problem, omega_all, groups, posing, pool_points)


def worst_grid_points(problem, posing: str, controller, per_spec: int = 2, window: int = 4, points: int = 1000,
                      decades: float = 1.0) -> dict:
    """``{spec label: frequencies}``: the checker-grid points where ``controller`` violates each dense spec most.

    For every spec the posing judges densely, the closed loops of every
    plant on the spec's checker grid (tracking: the spread ``max|T| /
    min|T|``), and up to ``per_spec`` local maxima of the violation above the
    limit, each with ``window`` grid points either side (rad/s, grid
    points).  Used to add, as rows, the frequencies where
    a point the rows allow still fails (a cutting plane: any checker grid
    point is a necessary condition).

    Parameters
    ----------
    problem : qft.spec.Problem
    posing : str
    controller : qft.expr.Expression
        The realized controller.

    Returns
    -------
    dict
    """
    from ..check import closed_loop_values

    dense_types = DENSE_TYPES[posing]
    out: dict = {}
    for spec in problem.specs:
        if not (dense_types is None or spec.type in dense_types):
            continue
        grid = np.asarray(_spec_grid(problem, spec, points, decades), dtype=float)
        P = problem.plant.freqresp(grid)
        C = controller.freqresp(grid)
        W = np.asarray(spec.limit(grid), dtype=float)
        with np.errstate(all="ignore"):
            if spec.type == "tracking":
                T = np.abs(P * C / (1 + P * C))
                v = T.max(axis=0) / T.min(axis=0) / W
            else:
                v = np.max(closed_loop_values(spec.type, P, C), axis=0) / W
        v = np.where(np.isfinite(v), v, np.inf)
        peak = np.flatnonzero((v > 1) & (v >= np.r_[-np.inf, v[:-1]]) & (v >= np.r_[v[1:], -np.inf]))
        if peak.size:
            top = peak[np.argsort(-v[peak])][:per_spec]
            # each peak with its neighbours: a resonance moves a little from one point of a ridge to the next
            near = np.unique(np.clip(top[:, None] + np.arange(-window, window + 1)[None, :], 0, grid.size - 1))
            out[spec.label] = grid[near]
    return out
