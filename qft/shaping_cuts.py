"""Coarse-to-fine loop shaping for large plant families: a cutting-plane loop over plants and frequencies.

A family of thousands of plants (five uncertain parameters at six points each: 7777 plants) is
searched on a reduced family, then every candidate is verified on the whole one:

1. the reduced family: the nominal, the plants that are vertices of the templates' convex hulls on
   a grid over the checker's span, and the parameter box's corners (:func:`reduced_rows`);
2. :func:`qft.shaping.design_controller` searches the reduced family (its candidates are checked
   by the full checker on that family);
3. the best shape gets its exact least admissible stabilizing gain on the whole family and the
   full checker (:func:`qft.check.check_design`) judges it there;
4. when a candidate fails, on the reduced family or the whole one, the plants that violate most at
   its gain (and the unstable ones) join the reduced family, and the frequencies where the checker
   found it failing join the enforced grid; the search continues from its best shapes.

A design is returned only after the full checker passed it on the whole family, so the loop's
answer is the checker's.  The time budget covers every round and the verification (each check is
abandoned at the budget plus ``max(2 %, 0.5 s)``, :func:`qft.forkjobs.call_before`).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from .bounds import hull_vertices
from .errors import DesignNotFoundError

__all__ = ["COARSE_MIN_PLANTS", "reduced_rows", "plant_cuts", "frequency_cuts", "design_coarse_to_fine"]

_DEBUG = bool(__import__("os").environ.get("QFT_CUTS_DEBUG"))

#: Families of more plants than this are searched coarse-to-fine by default.
COARSE_MIN_PLANTS = 2000

#: Points of the reduced search's dense grid (the checker's span); the frequencies where candidates fail
#: are added to it round by round.
COARSE_DENSE_POINTS = 100

#: Share of the search time the first round may use (later rounds start from its best shapes).
FIRST_ROUND_SHARE = 0.8

#: At most this many plants join the reduced family per round.
CUTS_PER_ROUND = 12


def reduced_rows(problem, n_max=128, dense_points=100):
    """Row indices of the reduced family: the nominal, the templates' hull vertices, the parameter box's corners.

    The hull vertices are those of every template on the design frequencies and a dense grid of
    ``dense_points`` over the checker's span (a decade beyond them).  They decide tracking's
    maximizing side exactly (:mod:`qft.bounds`); for the other specs each plant forbids its own disc
    of the ``L0`` plane and the union is not decided by the hull vertices alone (an interior plant
    with a larger disc can poke out), so they are a start: the cuts add the plants a candidate fails.
    The corners are the grid rows whose every parameter sits at an end of its range.  At most
    ``n_max`` rows: the vertices of the most templates first, then the corners.  Returns ascending
    indices, row 0 (the nominal) included.
    """
    from .check import dense_grid

    plant = problem.plant
    vals = np.asarray(plant.values, dtype=float)
    corners = np.zeros(0, dtype=np.intp)
    if vals.ndim == 2 and vals.shape[1] and not np.isnan(vals).any():
        at_end = (vals == vals.min(axis=0)) | (vals == vals.max(axis=0))
        corners = np.flatnonzero(np.all(at_end, axis=1))
    w = np.union1d(problem.frequencies, dense_grid(problem, dense_points, 1.0))
    P = plant.freqresp(w)
    count = np.zeros(plant.n_plants, dtype=np.intp)
    for j in range(w.size):
        col = P[:, j]
        if np.all(np.isfinite(col)):
            count[hull_vertices(col)] += 1
    hull = np.flatnonzero(count)
    hull = hull[np.argsort(-count[hull], kind="stable")]
    order = [0] + [int(i) for i in hull] + [int(i) for i in corners]
    out = list(dict.fromkeys(order))[:n_max]
    return np.array(sorted(out), dtype=np.intp)


def plant_cuts(pre, shape_realized, k, exclude, n_max=CUTS_PER_ROUND, omega_out=None):
    """Plants of ``pre`` (a :class:`qft.shaping._Problem` of the whole family) the loop ``k * shape`` fails most.

    Per enforced spec, the plants whose worst violation over the enforced frequencies
    (``20 log10(value / W)`` > 0; tracking: the plants setting ``max|T|`` and ``min|T|`` where the
    spread exceeds the corridor) is largest, and the plants it leaves unstable; ``exclude`` rows
    (already in the reduced family) are skipped.  At most ``n_max`` rows, the worst of each spec and
    the unstable ones first.  A guide for the next round, not a verdict.  ``omega_out`` (spec label ->
    list of rad/s), when given, receives each spec's frequency of worst violation (when violated).

    Returns
    -------
    np.ndarray
        Row indices, ascending.
    """
    from .spectypes import SPEC_TABLE

    exclude = set(int(i) for i in exclude)
    per_spec: list[list[int]] = []
    for spec, omega, P, W, _ in pre.groups:
        C = k * shape_realized.freqresp(omega)[None, :]
        with np.errstate(all="ignore"):
            if spec.type == "tracking":
                L = C * P
                T = np.abs(L / (1 + L))
                over = 20 * np.log10(T.max(axis=0) / T.min(axis=0) / W)
                bad = np.argsort(-over)
                if omega_out is not None and over.size and over[bad[0]] > 0:
                    omega_out.setdefault(spec.label, []).append(float(omega[bad[0]]))
                rows: list[int] = []
                for j in bad[:8]:
                    if not over[j] > 0:
                        break
                    rows += [int(np.argmax(T[:, j])), int(np.argmin(T[:, j]))]
            else:
                value = SPEC_TABLE[spec.type].value
                assert value is not None
                v2 = 20 * np.log10(value(P, C) / W[None, :])
                v2 = np.where(np.isfinite(v2), v2, 400.0)
                v = v2.max(axis=1)
                if omega_out is not None and v.size and v.max() > 0:
                    omega_out.setdefault(spec.label, []).append(float(omega[int(np.argmax(v2.max(axis=0)))]))
                order = np.argsort(-v)
                rows = [int(i) for i in order[:4 * n_max] if v[i] > 0]
        per_spec.append([i for i in dict.fromkeys(rows) if i not in exclude])
    real = shape_realized.rational()
    unstable = [i for i in _unstable_rows(pre, k * real.num, real.den) if i not in exclude]
    per_spec.append(unstable)
    out: list[int] = []
    depth = 0
    while len(out) < n_max and any(depth < len(r) for r in per_spec):
        for r in per_spec:
            if depth < len(r) and r[depth] not in out and len(out) < n_max:
                out.append(r[depth])
        depth += 1
    return np.array(sorted(out), dtype=np.intp)


def _unstable_rows(pre, num, den):
    """Rows of ``pre``'s model plants that ``num/den`` leaves unstable (a degree drop counts), worst first."""
    if pre.Np.shape[0] == 0:
        return []
    polys = pre._closed_loop_polys(num, den)
    deg = polys.shape[1] - 1
    drop = polys[:, 0] == 0
    score = np.where(drop, np.inf, -np.inf)
    ok = np.flatnonzero(~drop)
    if deg > 0 and ok.size:
        for s in range(0, ok.size, 4096):
            r = ok[s:s + 4096]
            mats = np.zeros((r.size, deg, deg))
            mats[:, 0, :] = -polys[r, 1:] / polys[r, :1]
            mats[:, 1:, :-1] = np.eye(deg - 1)
            ev = np.linalg.eigvals(mats)
            with np.errstate(all="ignore"):
                score[r] = (ev.real / np.maximum(np.abs(ev), 1e-300)).max(axis=1)
    bad = np.flatnonzero(score >= -1e-9)
    return [int(i) for i in bad[np.argsort(-score[bad])]]


def frequency_cuts(report, extra):
    """Add to ``extra`` (spec label -> list of rad/s) the frequencies where ``report`` finds its specs failing.

    The dense grid's worst point of a spec that fails there, the tracking spread's worst point when
    the spread fails, and the whole-axis certificate's worst point when it refutes the spec.
    Returns how many frequencies were new.
    """
    added = 0
    for s in report.specs:
        ws = []
        if not s.dense_passed:
            ws.append(s.worst.omega)
        if s.spread is not None and not s.spread.passed:
            ws.append(s.spread.omega)
        if s.whole_axis is not None and s.whole_axis.certified and not s.whole_axis.passed:
            ws.append(s.whole_axis.omega)
        have = extra.setdefault(s.label, [])
        for w in ws:
            if w is not None and math.isfinite(w) and w > 0 and all(abs(w / h - 1) > 1e-9 for h in have):
                have.append(float(w))
                added += 1
    return added


def _merge_omegas(extra, more):
    """Add ``more``'s frequencies (spec label -> rad/s) to ``extra``; how many were new."""
    added = 0
    for label, ws in more.items():
        have = extra.setdefault(label, [])
        for w in ws:
            if math.isfinite(w) and w > 0 and all(abs(w / h - 1) > 1e-9 for h in have):
                have.append(float(w))
                added += 1
    return added


def _worst_rows(problem, report):
    """Rows of the family holding the report's worst plants (matched on their parameter values)."""
    vals = np.asarray(problem.plant.values, dtype=float)
    names = problem.plant.names
    out = []
    for s in report.specs:
        if s.passed or not s.worst.parameters:
            continue
        want = np.array([s.worst.parameters.get(nm, np.nan) for nm in names], dtype=float)
        hit = np.flatnonzero(np.all(np.isclose(vals, want[None, :], rtol=1e-9, atol=0.0), axis=1))
        out += [int(i) for i in hit[:1]]
    for u in getattr(report.stability, "unstable_plants", ())[:4]:
        params = getattr(u, "parameters", None)
        if params:
            want = np.array([params.get(nm, np.nan) for nm in names], dtype=float)
            hit = np.flatnonzero(np.all(np.isclose(vals, want[None, :], rtol=1e-9, atol=0.0), axis=1))
            out += [int(i) for i in hit[:1]]
    return out


def design_coarse_to_fine(problem, design, structure, time_budget_s=30.0, seed=0, margin_db=0.05,
                          spec_margin_db=0.2, progress=None, points=1000, tracking_share=None, posing="dense",
                          t0=None, maxiter=60, popsize=12):
    """:func:`qft.shaping.design_controller` on a reduced family, verified on the whole one (cutting planes).

    See the module docstring.  Takes :func:`qft.shaping.design_controller`'s arguments (``posing`` a
    name of :data:`qft.shaping.POSINGS`); ``t0`` is the ``time.perf_counter()`` the budget counts from.
    Returns a :class:`qft.shaping.ControllerDesign` whose report is the full check of the whole family,
    or raises :class:`qft.errors.DesignNotFoundError` (what the last round found, and how many rounds
    and plants it took).
    """
    from . import shaping as sh

    t0 = time.perf_counter() if t0 is None else t0
    hard_deadline = t0 + time_budget_s + max(0.02 * time_budget_s, 0.5) - 0.05
    posing_name, dense, dense_tracking, dense_types = sh._posing_of(posing, True, True)
    share = sh.default_tracking_share(design, posing_name) if tracking_share is None else tracking_share
    rows = reduced_rows(problem, dense_points=COARSE_DENSE_POINTS)
    extra: dict = {}
    warm: list = []
    rounds, evaluations, n_starts = 0, 0, 0
    last_msg = "no round ran"
    # the whole family's check: how long one takes (a guide for the reserve kept for it)
    # (samples of 64 and 1024 plants extrapolated: an overestimate where the checker is sublinear in the
    # plant count, capped; replaced by the measured time after the first verification)
    check_s = min(sh._check_time_estimate(problem, structure, design, points, sizes=(64, 1024),
                                          cap_s=0.1 * time_budget_s), 0.2 * time_budget_s)
    cut = False

    def left():
        return t0 + time_budget_s - time.perf_counter()

    def pre_whole():
        pre = sh._Problem(problem, dense, dense_points=COARSE_DENSE_POINTS, tracking_share=share,
                          dense_tracking=dense_tracking,
                          spec_margin_db=spec_margin_db, realization=design.realization, dense_types=dense_types,
                          extra_omega=extra)
        if structure.gain_range != (0.0, math.inf):
            pre.gain_range = structure.gain_range
        if structure.hf_gain_range != (0.0, math.inf):
            pre.hf_range = structure.hf_gain_range
        return pre

    while True:
        reserve = 2.0 * check_s + 1.0
        budget = left() - reserve
        if budget < max(1.0, 0.25 * left()):
            if left() < 2.0 or (rounds and not warm):
                cut = True
                break
            budget = left() - 0.5       # a last round: a candidate it finds is verified in what is left
        if rounds == 0:
            budget *= FIRST_ROUND_SHARE     # the first round: room left for rounds with the cuts it finds
        rounds += 1
        if _DEBUG:
            print(f"[c2f] round {rounds} at {time.perf_counter() - t0:.1f} s: budget {budget:.1f} s, "
                  f"check {check_s:.1f} s, {rows.size} plants, extra {sum(len(v) for v in extra.values())}",
                  flush=True)
        sub = replace(problem, plant=problem.plant.select(rows))
        failures: list = []
        best: list = []
        found = None
        try:
            found = sh.design_controller(sub, design, structure, time_budget_s=budget, seed=seed + rounds - 1,
                                         margin_db=margin_db, spec_margin_db=spec_margin_db, maxiter=maxiter,
                                         popsize=popsize, points=points, tracking_share=share, posing=posing_name,
                                         starts=warm, extra_omega=extra, failures=failures, coarse=False,
                                         best_shapes=best, dense_points=COARSE_DENSE_POINTS)
        except DesignNotFoundError as exc:
            last_msg = str(exc)
        if progress:
            progress(min(1.0, (time.perf_counter() - t0) / time_budget_s))
        warm = [np.asarray(x, dtype=float) for x in best]
        new_rows: list[int] = []
        n_freq = 0
        for _x, _k, rep in failures[:3]:
            n_freq += frequency_cuts(rep, extra)
        if found is not None:
            evaluations += found.evaluations
            n_starts += found.starts
            x = np.log10(np.asarray(found.free_values, dtype=float))
            warm = [x] + warm
            pre = pre_whole()
            fails_full: list = []
            t_ver = time.perf_counter()
            ver = sh.verify_candidates(problem, design, structure, pre, [x], margin_db, posing_name, points,
                                       t0 + time_budget_s, check_s, None, hard_deadline=hard_deadline,
                                       failures=fails_full)
            check_s = time.perf_counter() - t_ver
            if ver.result is not None:
                xr, k, m, expr, realized, report = ver.result
                hf, rd = sh.high_frequency_gain(realized)
                if progress:
                    progress(1.0)
                return sh.ControllerDesign(structure, tuple(float(v) for v in 10 ** np.asarray(xr)), float(k),
                                           expr, realized, hf, rd, report, evaluations,
                                           time.perf_counter() - t0, sh._mode_text(posing_name), m, posing_name,
                                           spec_margin_db, cut or found.cut_by_budget or ver.cut, n_starts)
            if ver.cut:
                cut = True
                last_msg = (f"the design found on {rows.size} plants was still being verified on all "
                            f"{problem.plant.n_plants} when the budget ran out")
                break
            if _DEBUG:
                print(f"[c2f] whole family refused {len(fails_full)}: " + "; ".join(
                    f"k={k:.4g} " + ",".join(f"{sp.label}:{sp.worst.margin_db:+.3f}@{sp.worst.omega:.4g}"
                                               for sp in rep.specs if not sp.passed)
                    + ("" if rep.stability.passed else f" unstable {len(rep.stability.unstable_plants)}")
                    for _, k, rep in fails_full[:3]), flush=True)
            for _, _k, rep in fails_full[:2]:
                n_freq += frequency_cuts(rep, extra)
                new_rows += _worst_rows(problem, rep)
            # the plants the shape fails at its reduced-family gain (or at the gain the whole family refused)
            k_at = fails_full[0][1] if fails_full else found.gain
            w_cut: dict = {}
            new_rows += plant_cuts(pre, sh._realize(design.realization, structure.expression(found.free_values, 1.0)),
                                   k_at, rows, omega_out=w_cut).tolist()
            n_freq += _merge_omegas(extra, w_cut)
            last_msg = (f"the design found on {rows.size} plants (gain {found.gain:.4g}) fails on the whole family "
                        f"of {problem.plant.n_plants}")
        elif failures:
            # the reduced family refused its candidates: also add the whole family's plants they fail
            pre = pre_whole()
            x, k, _ = failures[0]
            shape = sh._realize(design.realization, structure.expression(tuple(10 ** np.asarray(x)), 1.0))
            w_cut = {}
            new_rows += plant_cuts(pre, shape, k, rows, omega_out=w_cut).tolist()
            n_freq += _merge_omegas(extra, w_cut)
        new = np.setdiff1d(np.asarray(new_rows, dtype=np.intp), rows)
        if new.size == 0 and n_freq == 0:
            if found is None:
                continue         # no cut to add: search on from the best shapes (a new seed)
        rows = np.union1d(rows, new[:CUTS_PER_ROUND]).astype(np.intp)
    msg = (f"{last_msg}; coarse-to-fine over {rounds} round(s), the reduced family ended at {rows.size} of "
           f"{problem.plant.n_plants} plants")
    if cut and "time budget" not in msg:
        msg += f"; the time budget of {time_budget_s:g} s cut the search short"
    raise DesignNotFoundError(msg)
