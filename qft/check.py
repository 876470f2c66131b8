"""Verdicts on a candidate controller (and prefilter).

Three independent checks:

1. the nominal loop at each design frequency against the bounds, recomputed
   exactly at the loop's own phase (never interpolated from a phase grid);
2. every plant's closed loop on a dense log grid, refined around the worst
   peaks, for every spec;
3. closed-loop stability of every plant of the set (roots of
   ``num(C P) + den(C P)``; a dead time is replaced by a Pade approximant).

Measured members (FRD, :mod:`qft.frd`) enter (1) by interpolation at the
design frequencies, (2) at their own measured frequencies only (no refinement,
no extrapolation), (3) by a Nyquist count on their data when their open-loop
right-half-plane pole count is stated (:func:`qft.frd.nyquist_on_data`), else
"assumed, not checked"; the report's ``measured`` notes say so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .bounds import forbidden_intervals, union
from .errors import SpecError
from .frd import COHERENCE_WARN
from .guidance import admissible_gain, dense_hint, guidance_from_intervals
from .limits import check_check_work
from .loop import ContinuousLoop, Design, Loop, high_frequency_gain
from .report import (
    DenseGrid,
    DesignFrequencyRow,
    Evidence,
    FrequencyMargin,
    MeasuredNote,
    PlantStability,
    Report,
    SpecResult,
    Spread,
    Stability,
    UnstablePlant,
    WholeAxis,
    WorstPoint,
    json_clean,
)
from .spectypes import SPEC_TABLE, TRACKING

__all__ = ["Report", "check_design", "check_problem", "closed_loop_values", "dense_grid",
           "rolloff_cost", "RolloffCost", "as_loop", "high_frequency_gain", "EQUALITY_TOL_DB"]

#: Margins within this many dB of zero count as equality.  Tracking corridors
#: close at DC (TL(0) = TU(0) = 1): a loop with integral action and F(0) = 1
#: sits on both edges there, and rounding alone decides the sign of its
#: ~1e-12 dB margin.  No verdict in this module is looser than this.
EQUALITY_TOL_DB = 1e-6


def dense_grid(problem, points=1000, decades=1.0):
    """Log-spaced grid a ``decades`` beyond the design frequencies each side (rad/s)."""
    w = problem.frequencies
    grid = np.geomspace(w.min() / 10 ** decades, w.max() * 10 ** decades, int(points))
    return np.union1d(grid, w)


def _db(x):
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(x)


def closed_loop_values(spec_type, P, C):
    """``|quantity|`` of a weight spec for plants ``P`` and controller ``C`` (complex arrays)."""
    kind = SPEC_TABLE.get(spec_type)
    if kind is None or kind.value is None:
        raise ValueError(spec_type)
    return kind.value(P, C)


def as_loop(design_or_loop) -> Loop:
    """A :class:`Loop` from a loop (returned as is) or a :class:`Design` (its realized loop)."""
    if isinstance(design_or_loop, Loop):
        return design_or_loop
    if isinstance(design_or_loop, Design):
        return design_or_loop.loop()
    raise TypeError(f"expected a qft.loop.Design or Loop, got {type(design_or_loop).__name__}")


def _violation_db(problem, loop, spec, omega):
    """Excess over the limit in dB, ``(n_plants, n_omega)``, with values and limits."""
    if spec.type == TRACKING and not loop.has_prefilter:
        return _spread_violation(problem, loop, spec, omega)
    P = problem.plant.freqresp(omega)
    C = loop.controller_response(omega)[None, :]
    if spec.type != TRACKING:
        value = closed_loop_values(spec.type, P, C)
        limit = np.abs(spec.weight.freqresp(omega))[None, :]
        return _db(value / limit), value, np.broadcast_to(limit, value.shape)
    T = closed_loop_values("stability", P, C)
    tl = np.abs(spec.lower.freqresp(omega))[None, :]
    tu = np.abs(spec.upper.freqresp(omega))[None, :]
    FT = np.abs(loop.prefilter_response(omega))[None, :] * T
    over, under = _db(FT / tu), _db(tl / FT)
    limit = np.where(over >= under, tu, tl)
    return np.maximum(over, under), FT, limit


def _spread_violation(problem, loop, spec, omega):
    """``max|T| / min|T|`` over plants against ``|TU| / |TL|``, shaped ``(1, n_omega)``."""
    T = closed_loop_values("stability", problem.plant.freqresp(omega), loop.controller_response(omega)[None, :])
    ratio = T.max(axis=0) / T.min(axis=0)
    limit = spec.limit(omega)
    return _db(ratio / limit)[None, :], ratio[None, :], limit[None, :]


#: Plants x frequencies of one block of the dense evaluation: the grid is
#: evaluated in frequency blocks of about this many values and reduced over the
#: plants at once, so memory stays ~50 MB whatever the plant count.
DENSE_BLOCK_VALUES = 262_144


def _columns(problem, loop, spec, omega, spread=False, rows=None, top=False):
    """Per frequency of ``omega``: worst violation (dB) over the plants, its plant, value and limit.

    The same quantities as :func:`_violation_db` (or :func:`_spread_violation`
    with ``spread``), reduced over the plants block by block: ``(viol_db,
    plant, value, limit)``, each ``(n_omega,)``.  The maximum is taken on the
    ratio value/limit (dB is monotone in it), NaN counting as infinite, the
    first plant winning a tie as in a row-major ``argmax``.  Large rational
    families (:data:`FAST_DENSE_MIN_PLANTS`) also return, per frequency, the
    :data:`REFINE_PLANTS` worst plants (with ``top``; True without it, None
    for the generic path), and evaluate only the plants ``rows`` when given
    (the refinement).
    """
    omega = np.asarray(omega, dtype=float)
    n = problem.plant.n_plants
    step = max(1, DENSE_BLOCK_VALUES // max(n, 1))
    out = np.empty(omega.size), np.zeros(omega.size, dtype=np.intp), np.empty(omega.size), np.empty(omega.size)
    br = problem.plant.batch_rational() if n >= FAST_DENSE_MIN_PLANTS else None
    if br is not None and not np.any(br.delay) and (spec.type in _SQUARED or spec.type == TRACKING):
        if rows is not None:
            from .batchrational import BatchRational

            br = BatchRational(br.num[rows], br.den[rows], br.delay[rows])
            step = max(1, DENSE_BLOCK_VALUES // max(rows.size, 1))
        res = _columns_rational(br, loop, spec, omega, spread, step, out, top)
        if rows is not None:
            res = (res[0], rows[res[1]], res[2], res[3], rows[res[4]] if top else res[4])
        return res
    for j0 in range(0, omega.size, step):
        w = omega[j0:j0 + step]
        P = problem.plant.freqresp(w)
        C = loop.controller_response(w)[None, :]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if spread or (spec.type == TRACKING and not loop.has_prefilter):
                T = closed_loop_values("stability", P, C)
                value = (T.max(axis=0) / T.min(axis=0))[None, :]
                limit = spec.limit(w)[None, :]
                ratio = value / limit
            elif spec.type != TRACKING:
                value = closed_loop_values(spec.type, P, C)
                limit = np.abs(spec.weight.freqresp(w))[None, :]
                ratio = value / limit
            else:
                T = closed_loop_values("stability", P, C)
                tl = np.abs(spec.lower.freqresp(w))[None, :]
                tu = np.abs(spec.upper.freqresp(w))[None, :]
                value = np.abs(loop.prefilter_response(w))[None, :] * T
                over, under = value / tu, tl / value
                ratio = np.maximum(over, under)
                limit = np.where(over >= under, tu, tl)
        ratio = np.nan_to_num(ratio, nan=np.inf, posinf=np.inf)
        i = np.argmax(ratio, axis=0)
        col = np.arange(w.size)
        sl = slice(j0, j0 + w.size)
        out[0][sl] = _db(ratio[i, col])
        out[1][sl] = i
        out[2][sl] = np.broadcast_to(value, ratio.shape)[i, col]
        out[3][sl] = np.broadcast_to(limit, ratio.shape)[i, col]
    return (*out, None)


#: Plant sets from this size on evaluate the dense grid from the batched rational form
#: (:func:`_columns_rational`); smaller ones through the expression evaluator.
FAST_DENSE_MIN_PLANTS = 256

#: ``|quantity|^2`` of the weight specs as ``|a|^2 / |D + C N|^2`` with ``P = N/D``: what ``a`` is.
_SQUARED = {"stability": "CN", "output_disturbance": "D", "input_disturbance": "N", "control_effort": "CD"}


def _columns_rational(br, loop, spec, omega, spread, step, out, want_top=False):
    """:func:`_columns` from the plants' rational form ``P = N/D`` (one job of :func:`_columns_jobs`)."""
    res = _columns_jobs(br, loop, [(spec, spread, want_top)], omega, step)[0]
    for k in range(4):
        out[k][:] = res[k]
    return (*out, res[4])


def _columns_jobs(br, loop, jobs, omega, step):
    """:func:`_columns` of several ``(spec, spread, want_top)`` jobs on one grid, in one pass over it.

    ``1 + C P = (D + C N)/D``, so ``|T| = |C N|/|D + C N|``, ``|S| = |D|/|D + C N|``,
    ``|P S| = |N|/|D + C N|``, ``|C S| = |C D|/|D + C N|``: the real and
    imaginary parts of ``N(jw)`` and ``D(jw)`` come from two real matrix
    products each (even and odd powers of ``w``), are formed once per block
    for every job, and the reduction over the plants is on squared ratios
    (monotone in dB).  The same quantities as the expression evaluator to
    rounding.
    """
    n = br.num.shape[0]
    kk = min(REFINE_PLANTS, n)
    outs = [(np.empty(omega.size), np.zeros(omega.size, dtype=np.intp), np.empty(omega.size),
             np.empty(omega.size), np.zeros((omega.size, kk), dtype=np.intp)) for _ in jobs]

    def parts(c, w):
        deg = c.shape[1] - 1
        k = np.arange(deg, -1, -1)                                  # power of s of each column
        with np.errstate(over="ignore", invalid="ignore"):
            pw = w[None, :] ** k[:, None] * np.where(k % 4 < 2, 1.0, -1.0)[:, None]   # Re/Im of (jw)^k
        ev, od = k % 2 == 0, k % 2 == 1
        zero = np.zeros((c.shape[0], w.size))
        re = np.ascontiguousarray(c[:, ev]) @ np.ascontiguousarray(pw[ev]) if ev.any() else zero
        im = np.ascontiguousarray(c[:, od]) @ np.ascontiguousarray(pw[od]) if od.any() else zero
        return re, im

    for j0 in range(0, omega.size, step):
        w = omega[j0:j0 + step]
        C = loop.controller_response(w)
        cr, ci = C.real[None, :], C.imag[None, :]
        col = np.arange(w.size)
        sl = slice(j0, j0 + w.size)
        with np.errstate(all="ignore"):
            Nr, Ni = parts(br.num, w)
            Dr, Di = parts(br.den, w)
            CNr, CNi = cr * Nr - ci * Ni, cr * Ni + ci * Nr
            den2 = (Dr + CNr) ** 2 + (Di + CNi) ** 2                # |D + C N|^2
            T2 = None
            for (spec, spread, want_top), out in zip(jobs, outs):
                if spread or spec.type == TRACKING:
                    if T2 is None:
                        T2 = (CNr ** 2 + CNi ** 2) / den2
                    if spread or not loop.has_prefilter:
                        value = np.sqrt(T2.max(axis=0) / T2.min(axis=0))[None, :]
                        limit = spec.limit(w)[None, :]
                        r2 = (value / limit) ** 2
                    else:
                        F2 = (np.abs(loop.prefilter_response(w)) ** 2)[None, :]
                        tl2 = (np.abs(spec.lower.freqresp(w)) ** 2)[None, :]
                        tu2 = (np.abs(spec.upper.freqresp(w)) ** 2)[None, :]
                        over, under = F2 * T2 / tu2, tl2 / (F2 * T2)
                        r2 = np.maximum(over, under)
                else:
                    kind = _SQUARED[spec.type]
                    if kind == "CN":
                        a2 = CNr ** 2 + CNi ** 2
                    elif kind == "D":
                        a2 = Dr ** 2 + Di ** 2
                    elif kind == "N":
                        a2 = Nr ** 2 + Ni ** 2
                    else:
                        a2 = (np.abs(C) ** 2)[None, :] * (Dr ** 2 + Di ** 2)
                    lim = np.abs(spec.weight.freqresp(w))[None, :]
                    r2 = a2 / den2 / lim ** 2
                r2 = np.nan_to_num(r2, nan=np.inf, posinf=np.inf)
                i = np.argmax(r2, axis=0)
                if want_top:
                    out[4][sl] = (np.argpartition(-r2, kk - 1, axis=0)[:kk] if kk < r2.shape[0]
                                  else np.broadcast_to(np.arange(r2.shape[0])[:, None], r2.shape)).T
                out[0][sl] = 0.5 * _db(r2[i, col])
                out[1][sl] = i
                if spread or spec.type == TRACKING:
                    if spread or not loop.has_prefilter:
                        out[2][sl], out[3][sl] = value[0], limit[0]
                    else:
                        ft2 = (F2 * T2)[i, col]
                        out[2][sl] = np.sqrt(ft2)
                        o, u = ft2 / tu2[0], tl2[0] / ft2
                        out[3][sl] = np.sqrt(np.where(o >= u, tu2[0], tl2[0]))
                else:
                    out[2][sl] = np.sqrt(a2[i, col] / den2[i, col])
                    out[3][sl] = lim[0]
    res: list[tuple] = []
    for (spec, spread, want_top), out in zip(jobs, outs):
        if spread or (spec.type == TRACKING and not loop.has_prefilter):
            res.append((*out[:4], None))       # the spread is over every plant: refined over every plant
        else:
            res.append((*out[:4], out[4] if want_top else True))
    return res


def _spec_grid(problem, spec, points, decades):
    """The dense grid of one spec (rad/s): a decade beyond the design frequencies, or its band."""
    if spec.frequencies is None and spec.type != TRACKING:
        return dense_grid(problem, points, decades)
    # a spec restricted to some design frequencies, and tracking, hold
    # over the span of their frequencies: TL has relative degree 2
    # (eq. 18a) while any proper loop's |F T| falls faster, so no
    # realizable design meets TL far above the band it is designed for
    f = np.asarray(spec.frequencies if spec.frequencies is not None else problem.frequencies)
    return np.union1d(np.geomspace(f.min(), f.max(), int(points)), f) if f.size > 1 else f


def _shared_bases(problem, loop, points, decades):
    """``{(label, spread): columns}`` of every spec on its grid, specs sharing a grid in one pass.

    Only for large rational families (:data:`FAST_DENSE_MIN_PLANTS`); else empty
    (each spec evaluates its own grid).  The same numbers as :func:`_columns`.
    """
    n = problem.plant.n_plants
    br = problem.plant.batch_rational() if n >= FAST_DENSE_MIN_PLANTS else None
    if br is None or np.any(br.delay):
        return {}
    groups: dict = {}
    for spec in problem.specs:
        if spec.type not in _SQUARED and spec.type != TRACKING:
            continue
        grid = _spec_grid(problem, spec, points, decades)
        key = grid.tobytes()
        groups.setdefault(key, (grid, []))[1].append((spec, False))
        if spec.type == TRACKING and loop.has_prefilter:
            groups[key][1].append((spec, True))
    step = max(1, DENSE_BLOCK_VALUES // max(n, 1))
    out = {}
    for grid, jobs in groups.values():
        res = _columns_jobs(br, loop, [(s, sp, False) for s, sp in jobs], grid, step)
        for (s, sp), r in zip(jobs, res):
            out[(s.label, sp)] = r
            if s.type == TRACKING and not loop.has_prefilter:
                out[(s.label, True)] = r          # without a prefilter both are the spread: one computation
    return out


#: The refinement of a large rational family evaluates, around each peak, only
#: the plants among the worst this many at the peak's grid neighbours.
REFINE_PLANTS = 16


def _worst_on_grid(fn, omega, rounds=3, peaks=8, refine_points=48, first=None):
    """Worst entry over plants and a refined grid; ``fn(grid)`` gives :func:`_columns` of a grid.

    The grid is refined ``rounds`` times around the ``peaks`` highest local
    maxima (over plants) of the violation curve.  Only the per-frequency
    worst plant is kept, so memory does not grow with the plant count.
    """
    grid = np.asarray(omega, dtype=float)
    curve, plant, value, limit, top = fn(grid) if first is None else first     # first: fn(grid) computed already
    for _ in range(rounds):
        if curve.size < 3:
            break
        interior = np.flatnonzero((curve[1:-1] >= curve[:-2]) & (curve[1:-1] >= curve[2:])) + 1
        cand = np.r_[interior, 0, curve.size - 1]
        cand = cand[np.argsort(-curve[cand])][:peaks]
        new = [np.geomspace(grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)], refine_points)
               for i in cand]
        extra = np.setdiff1d(np.concatenate(new), grid)
        if extra.size == 0:
            break
        if top is None:
            c2, p2, v2, l2, _ = fn(extra)
        else:
            # only near the worst: the plants among the worst at the peaks' grid neighbours
            near = np.unique(np.clip(np.r_[cand - 1, cand, cand + 1], 0, grid.size - 1))
            rows = np.unique(fn(grid[near], None, True)[4].ravel())
            c2, p2, v2, l2, _ = fn(extra, rows)
        grid = np.r_[grid, extra]
        order = np.argsort(grid)
        grid = grid[order]
        curve, plant = np.r_[curve, c2][order], np.r_[plant, p2][order]
        value, limit = np.r_[value, v2][order], np.r_[limit, l2][order]
    # the row-major argmax of the full (plants, grid) array: the largest value, then the first plant, then omega
    top = np.flatnonzero(curve == curve.max())
    j = int(top[np.lexsort((top, plant[top]))[0]])
    return dict(violation_db=float(curve[j]), plant=int(plant[j]), omega=float(grid[j]),
                value=float(value[j]), limit=float(limit[j]), n_points=int(grid.size))


def margin_at(l, lo, hi):
    """Signed distance (dB) of ``l`` from the forbidden intervals; ``inf`` if none."""
    if lo.size == 0:
        return math.inf
    inside = (lo < l) & (l < hi)
    with np.errstate(divide="ignore"):
        if inside.any():
            k = np.flatnonzero(inside)[0]
            return -float(min(_db(l / lo[k]), _db(hi[k] / l)))
        d = np.where(hi <= l, _db(l / hi), _db(lo / l))
    return float(d.min())


#: Wall-time budget (s) of the branch and bound that decides one weight spec of
#: one plant with a dead time over the whole axis; past it the certificate is
#: "inconclusive" and the spec is judged on the dense grid (the evidence says so).
DELAY_CERTIFY_BUDGET_S = 2.0


#: Tracking without a prefilter (the loop's spread max|T|/min|T|) is certified
#: pairwise (every ordered plant pair, one Sturm test each) only up to this many
#: pairs in the checker: 37 plants make 1332 pairs, ~10 s.  Above it the spread
#: stays judged on its band's dense grid and the evidence says "not certified".
#: (With a prefilter, tracking is certified per plant at any size.)
CHECK_SPREAD_PAIRS = 400


def _has_delay(problem, loop) -> bool:
    exprs = [loop.controller] + ([loop.prefilter] if loop.prefilter is not None else [])
    exprs += [e for s in problem.specs for e in (s.weight, s.lower, s.upper) if e is not None]
    if any(e.rational().delay > 0 for e in exprs):
        return True
    return _has_delay_plants(problem)


def _has_delay_plants(problem) -> bool:
    br = problem.plant.batch_rational() if hasattr(problem.plant, "batch_rational") else None
    if br is not None:
        # every plant's dead time at once (the same as plant.rational(i).delay: 9 s at 10^4 plants one by one)
        return bool(np.any(br.delay > 0))
    return any(problem.plant.rational(i).delay > 0 for i in range(problem.plant.n_plants))


def _whole(problem, v) -> WholeAxis:
    """A :class:`WholeAxis` from a :class:`qft.certify.axis.AxisVerdict` (equality within the tolerance)."""
    ok = v.passed or (v.certified and v.worst_margin_db >= -EQUALITY_TOL_DB)
    return WholeAxis(ok, v.certified, v.equality or (ok and not v.passed), v.worst_margin_db, v.worst_omega,
                     problem.plant.parameters_of(v.worst_plant), v.span, v.method)


def _whole_axis(problem, loop) -> tuple[dict, str, str | None]:
    """Each spec decided beyond the dense grid: ``({label: WholeAxis}, how, tail)``.

    Rational continuous loops: the exact polynomial sign test on (0, inf)
    (:mod:`qft.certify.axis`; tracking on its band).  A dead time: the
    rigorous interval bound with a proven tail (:mod:`qft.certify.delay`) for
    every weight spec and plant; tracking (and a spec on some design
    frequencies) with a dead time on its band, each grid plant by branch and
    bound (:func:`qft.certify.box.certify_grid_band`).
    Other loop forms (sampled-data, firmware cascades) are judged on the
    dense grid only.
    """
    try:
        if getattr(loop, "kind", None) == "sampled-data" and not _has_delay_plants(problem):
            from .certify.axis import certify_discrete

            d = loop.controller
            out = {v.label: _whole(problem, v) for v in certify_discrete(problem, d.num, d.den, d.dt)}
            return out, ("exact polynomial sign test in cos(wT) on [0, pi/T] for the discrete equivalent "
                         "(zero-order-hold plant at the sample instants), with the dense grid of the hybrid "
                         "response"), "none needed on [0, pi/T]: the discrete equivalent is periodic in w"
        if not isinstance(loop, ContinuousLoop):
            return {}, "dense grid only (this loop form has no whole-axis certificate)", None
        return _whole_axis_continuous(problem, loop)
    except (OverflowError, ZeroDivisionError, FloatingPointError, ValueError) as exc:
        # numbers beyond what the exact test can represent (e.g. a weight of 1e-200): say so, never a crash
        note = f"not certified ({type(exc).__name__}: {exc})"
        return ({s.label: WholeAxis(False, False, False, math.nan, math.nan, {}, (0.0, math.inf), note)
                 for s in problem.specs}, note, None)


def _whole_axis_continuous(problem, loop) -> tuple[dict, str, str | None]:
    if not _has_delay(problem, loop):
        from .certify.axis import certify_whole_axis

        out = {v.label: _whole(problem, v)
               for v in certify_whole_axis(problem, loop, max_spread_pairs=CHECK_SPREAD_PAIRS)}
        return out, "exact polynomial sign test on the whole axis (tracking on its band)", \
            "none needed: the sign test covers w -> 0 and w -> inf exactly"
    from .certify.box import certify_grid_band
    from .certify.delay import DELAY_SPEC_TYPES, certify_delay_spec

    C = loop.controller.rational()
    out = {}
    for spec in problem.specs:
        if spec.type not in DELAY_SPEC_TYPES or spec.frequencies is not None:
            if problem.plant.members:
                # the branch and bound bounds the plant expression over its grid; listed members have none
                note = "not certified: listed plants (python-control systems) with a dead time on a band"
                out[spec.label] = WholeAxis(False, False, False, math.nan, math.nan, {}, (0.0, math.inf), note)
                continue
            # tracking, or a spec on some design frequencies: on its band, each grid plant by branch and bound
            g = certify_grid_band(problem, loop, spec, DELAY_CERTIFY_BUDGET_S)
            certified = g.status != "inconclusive"
            ok = g.status == "proved"
            out[spec.label] = WholeAxis(ok, certified, False, g.worst_margin_db, g.omega,
                                        problem.plant.parameters_of(g.plant) if certified else {}, g.span,
                                        g.method if certified else f"not certified: {g.method}")
            continue
        W = spec.weight.rational()
        verdicts = [(certify_delay_spec(problem.plant.rational(i), C, spec.type, W,
                                        budget_s=DELAY_CERTIFY_BUDGET_S), i) for i in range(problem.plant.n_plants)]
        failed = [(v, i) for v, i in verdicts if v.status == "failed"]
        undecided = [(v, i) for v, i in verdicts if v.status == "inconclusive"]
        dv, i = min(failed or undecided or verdicts, key=lambda vi: vi[0].margin_db)
        certified = bool(failed) or not undecided
        method = dv.method if certified else f"{len(undecided)} plants inconclusive within the budget: {dv.method}"
        out[spec.label] = WholeAxis(not failed and certified, certified, False, dv.margin_db, dv.omega,
                                    problem.plant.parameters_of(i), (float(dv.span[0]), float(dv.span[1])), method)
    return out, "rigorous interval bounds with a dead time, closed by a proven tail (tracking on its band)", \
        "above Omega every plant has |R| <= eps, so the closed-loop quantities are bounded there"


#: above this many plants the report's admissible-gain guidance is not computed (its batched
#: stability test, one eigenvalue problem per plant and piece between that plant's crossing gains,
#: takes ~0.5 s and ~100 MB at 10^4 plants and grows linearly)
ADMISSIBLE_GAIN_MAX_PLANTS = 100_000


def _admissible_gain(problem, loop):
    if problem.plant.n_plants > ADMISSIBLE_GAIN_MAX_PLANTS:
        from .guidance import GainSet

        return GainSet(None, f"not computed for {problem.plant.n_plants} plants (above "
                             f"{ADMISSIBLE_GAIN_MAX_PLANTS}: its batched stability test grows too large)")
    return admissible_gain(problem, loop)


def _unstable_prefilter(loop) -> str | None:
    """A failure text when the loop's prefilter expression has a pole with ``Re >= 0`` (its output diverges).

    The tracking check judges ``|F|`` only, blind to an unstable ``F``; the
    reference path must be stable for the tracked output to exist.
    """
    expr = getattr(loop, "prefilter", None)
    if expr is None or not hasattr(expr, "rational"):
        return None
    r = expr.rational()
    poles = np.roots(r.den) if r.den.size > 1 else np.zeros(0)
    bad = poles[poles.real >= -1e-12 * np.maximum(1.0, np.abs(poles))]
    if bad.size:
        return (f"FAIL: the prefilter {expr} is unstable (poles {', '.join(f'{p:.4g}' for p in bad)}): "
                "the reference response diverges whatever its gain")
    return None


def _unrealizable_prefilter(loop) -> str | None:
    """A warning when the prefilter is improper or has a dead time: judged here, refused by ``qft export``."""
    expr = getattr(loop, "prefilter", None)
    if expr is None or not hasattr(expr, "rational"):
        return None
    r = expr.rational()
    why = []
    if np.flatnonzero(r.num).size and r.num.size - np.flatnonzero(r.num)[0] > r.den.size - np.flatnonzero(r.den)[0]:
        why.append("is improper (numerator degree above the denominator's)")
    if r.delay:
        why.append(f"has a dead time of {r.delay:g} s")
    if not why:
        return None
    return (f"the prefilter {expr} {' and '.join(why)}: the tracking verdict is for that ideal filter; "
            "no processor runs it, and qft export refuses it")


def check_design(problem, design, points: int = 1000, decades: float = 1.0, whole_axis: bool = True) -> Report:
    """Check a design (or one loop form of it) against every spec of ``problem``.

    Parameters
    ----------
    problem : qft.spec.Problem
        Plant set, design frequencies and specs.
    design : qft.loop.Design or qft.loop.Loop
        A :class:`~qft.loop.Design` is checked as its realized continuous loop
        (the controller with its roll-off); any :class:`~qft.loop.Loop`
        (sampled-data, firmware cascade) is checked as it is.
    points : int
        Dense grid size before refinement (>= 1000 recommended).
    decades : float
        How far beyond the design frequencies the dense grid reaches, in decades.
    whole_axis : bool
        Also decide every spec beyond the dense grid (default): exactly on
        the whole axis for rational loops, by rigorous bounds with a dead
        time.  A spec the certificate refutes fails even where the dense
        grid passed it.  False: the dense grid only (the automatic design's
        fast screen; the evidence says so).

    Returns
    -------
    Report
        Typed, frozen; ``report.to_dict()`` is the documented JSON.

    Example
    -------
    >>> problem, design = qft.load("specs/pitch.yaml")      # doctest: +SKIP
    >>> check_design(problem, design).passed                 # doctest: +SKIP
    False
    """
    check_check_work(problem, points)     # refuse a problem too big for memory
    loop = as_loop(design)
    measured = problem.plant.measured_members()
    if measured and not isinstance(loop, ContinuousLoop):
        raise SpecError(f"plant.frd: a family with measured members is checked in its continuous loop only; the "
                        f"{loop.kind} loop form needs every plant's model (its stability and hybrid response)")
    mprob, mrows = _model_problem(problem)
    omega = problem.frequencies
    P = problem.plant.freqresp(omega)
    P0 = P[0]
    C0 = loop.controller_response(omega)
    bad = ~np.isfinite(C0)
    if bad.any():
        # like a plant pole at a design frequency (refused by the spec): the bounds are not defined there
        raise SpecError(f"controller (or --controller): infinite at the design frequency omega = "
                        f"{', '.join(f'{w:g}' for w in omega[bad])} rad/s (a pole on the imaginary axis there): "
                        "move the pole or the design frequency")
    L0 = C0 * P0
    mag = np.abs(L0)
    phase = np.angle(L0)
    phase_deg = np.degrees(phase)
    phase_deg = np.where(phase_deg > 0, phase_deg - 360.0, phase_deg)

    certs: dict
    if mprob is None:
        certs, how, tail = {}, "measured members only: each at its measured frequencies", None
    else:
        certs, how, tail = _whole_axis(mprob, loop) if whole_axis else ({}, "dense grid only (not asked)", None)
    if measured:
        certs = {k: replace(v, method=v.method + "; the measured members are judged at their measured "
                                                 "frequencies only") for k, v in certs.items()}
    specs = []
    per_freq_intervals: list[list] = [[] for _ in omega]
    bases = _shared_bases(mprob, loop, points, decades) if mprob is not None else {}   # large families: one pass
    for spec in problem.specs:
        rows = []
        applies = spec.applies(omega)
        for j, w in enumerate(omega):
            if not applies[j]:
                rows.append(FrequencyMargin(float(w), False, None, True))
                continue
            flat = forbidden_intervals(spec.type, P[:, j], P0[j], float(spec.limit(w)), [phase[j]])
            per_freq_intervals[j].append(flat)
            _, lo, hi = flat
            m = margin_at(mag[j], lo, hi)
            g = guidance_from_intervals(float(_db(mag[j])), lo, hi)
            rows.append(FrequencyMargin(float(w), True, m, m >= -EQUALITY_TOL_DB, g.needed_db, g.other_db,
                                        g.allowed_db))
        grid = _spec_grid(problem, spec, points, decades)
        w = _dense_worst(problem, mprob, mrows, loop, spec, grid, False, bases)
        kind = spec.type
        spread, used = None, None
        if spec.type == TRACKING:
            used = loop.has_prefilter
            kind = "prefilter envelope TL <= |F T| <= TU" if used \
                else "spread max|T|/min|T| <= |TU|/|TL| (no prefilter given)"
            # without a prefilter the tracking spec is judged on the spread itself: the same computation
            sp = _dense_worst(problem, mprob, mrows, loop, spec, grid, True, bases) if used else w
            spread = Spread(sp["value"], sp["limit"], -sp["violation_db"], sp["omega"],
                            sp["violation_db"] <= EQUALITY_TOL_DB)
        needed, hint = (None, None) if w["violation_db"] <= EQUALITY_TOL_DB else \
            dense_hint(problem if not measured else replace(problem, plant=problem.plant.covering([w["omega"]])),
                       loop, spec, w["omega"])
        worst = WorstPoint(w["value"], w["limit"], -w["violation_db"], w["omega"],
                           problem.plant.parameters_of(w["plant"]), kind, needed, hint, _member_label(problem,
                                                                                                      w["plant"]))
        specs.append(SpecResult(spec.type, spec.label, tuple(rows), all(r.passed for r in rows), worst,
                                w["violation_db"] <= EQUALITY_TOL_DB, spread, used, certs.get(spec.label)))

    rows_all = []
    for j, w in enumerate(omega):
        if per_freq_intervals[j]:
            _, lo, hi = union(*per_freq_intervals[j])
            m = margin_at(mag[j], lo, hi)
        else:
            lo = hi = np.zeros(0)
            m = math.inf
        g = guidance_from_intervals(float(_db(mag[j])), lo, hi)
        rows_all.append(DesignFrequencyRow(float(w), float(_db(mag[j])), float(phase_deg[j]), m,
                                           m >= -EQUALITY_TOL_DB, g.needed_db, g.other_db, g.allowed_db))

    notes: tuple[MeasuredNote, ...] = ()
    if measured:
        st, notes = _stability_with_measured(problem, mprob, loop)
    else:
        st = loop.stability(problem.plant)
    warnings = [f"{m.name}: coherence {c:.3g} < {COHERENCE_WARN:g} at the design frequency {w:g} rad/s (the "
                "measured response is unreliable there)" for m in notes for w, c in m.low_coherence]
    warnings += [f"{m.name}: closed-loop stability assumed, not checked (give plant.frd_unstable_poles, or "
                 "unstable_poles for the file, for a Nyquist count on the data)" for m in notes
                 if m.stability == "assumed"]
    if loop.has_prefilter:
        dc = loop.prefilter_dc_gain()
        if dc is not None and abs(dc - 1.0) > 1e-6:
            warnings.append(f"the prefilter's DC gain is {dc:.6g}, not 1: the tracked output "
                            f"settles at {dc:.6g} times the reference")
    if any(s.type == TRACKING for s in problem.specs) and not loop.has_prefilter:
        warnings.append("no prefilter: tracking is judged on the closed-loop spread only")
    unstable_prefilter = _unstable_prefilter(loop)
    if unstable_prefilter:
        warnings.append(unstable_prefilter)
    unrealizable = _unrealizable_prefilter(loop)
    if unrealizable:
        warnings.append(unrealizable)
    grid = dense_grid(problem, points, decades)
    dense = DenseGrid(int(grid.size), float(grid.min()), float(grid.max()))
    if mprob is None:             # measured members only: their own frequencies are the grid
        dense = DenseGrid(int(sum(m.n_points for m in notes)), float(min(m.omega_min for m in notes)),
                          float(max(m.omega_max for m in notes)), "none: each measured member at its measured "
                          "frequencies")
    impl = getattr(problem, "implementation", None)
    if impl is not None:
        from .implementation import w_plane_note

        warnings.append(w_plane_note(impl, float(problem.frequencies.max())))
    passed = (all(s.passed for s in specs) and st.passed and all(d.passed for d in rows_all)
              and not unstable_prefilter)
    hf, rd = loop.hf_gain()
    all_axis = bool(certs) and all(c.certified for c in certs.values()) and len(certs) == len(specs) \
        and not measured
    if all_axis:
        evidence = Evidence(how, 0.0, math.inf, True, tail, st.method, _grid_text(problem), False)
    else:
        undecided = [label for label, c in certs.items() if not c.certified]
        note = f"; {how}" + (f" (not certified: {', '.join(undecided)})" if undecided else "")
        frequency = (f"dense log grid of {dense.points} points refined at the peaks; tracking on its band"
                     + (note if certs else f"; {how}")) if mprob is not None else ""
        if measured:
            frequency += (("; " if frequency else "") + "measured members (FRD) at their measured frequencies only: "
                          + ", ".join(f"{m.name} {m.omega_min:g} to {m.omega_max:g} rad/s ({m.n_points} points)"
                                      for m in notes))
        evidence = Evidence(frequency, dense.omega_min, dense.omega_max, False, tail,
                            st.method, _grid_text(problem), False)
    if measured:
        from .guidance import GainSet

        gain = GainSet(None, "not computed: measured members (FRD) have no model for the stabilizing gains")
    else:
        gain = _admissible_gain(problem, loop)
    return Report(passed, tuple(specs), st, tuple(rows_all), dense, loop.description, loop.prefilter_text,
                  loop.kind if impl is None else "sampled-data (w-plane)", tuple(warnings), hf, rd, evidence, gain,
                  notes)


def _grid_text(problem) -> str:
    """The plant set covered, e.g. ``the grid of 37 plants (Iyy: 6 x km: 6 points + nominal)``."""
    impl = getattr(problem, "implementation", None)
    if impl is not None and problem.continuous is not None:
        return (_grid_text(problem.continuous) + f", each as its exact zero-order-hold equivalent at "
                f"{impl.rate_hz:g} Hz (w-plane)")
    plant = problem.plant
    parts = " x ".join(f"{p.name}: {p.points}" for p in plant.parameters)
    n_meas = len(plant.measured_rows)
    if plant.members and plant.n_grid == 0 and n_meas == len(plant.members):
        return f"the {n_meas} measured members (FRD)"
    text = f"the grid of {plant.n_plants - n_meas} plants" + (f" ({parts} points + nominal)" if parts else "")
    if plant.members and plant.n_grid == 0:
        text = f"the {plant.n_plants - n_meas} listed plants"
    return text + (f" and {n_meas} measured members (FRD)" if n_meas else "")


def _model_problem(problem):
    """``(problem with the family's models only, their rows in the full family)``; ``(None, None)`` if none."""
    plant = problem.plant
    if not plant.has_measured:
        return problem, None
    part = plant.model_part()
    if part is None:
        return None, None
    return replace(problem, plant=part[0]), part[1]


def _member_label(problem, row: int) -> str | None:
    m = problem.plant.member_of(row)
    return m.label if m is not None and (m.measured or not problem.plant.parameters) else None


def _dense_worst(problem, mprob, mrows, loop, spec, grid, spread, bases):
    """The dense-grid worst case of ``spec`` over the family: the models on ``grid`` (refined), each measured
    member at its own measured frequencies within the grid's span (no refinement, no extrapolation).

    The spread (tracking without a prefilter, or ``spread``) compares every plant at common frequencies: with
    measured members, at the grid points and measured frequencies inside every measured band (the members
    interpolated by the FRD rule there).  ``plant`` of the result is the row in the full family.
    """
    plant = problem.plant
    spreadlike = spread or (spec.type == TRACKING and not loop.has_prefilter)
    results = []
    if mprob is not None and not (spreadlike and plant.has_measured):
        w = _worst_on_grid(lambda g, rows=None, top=False: _columns(mprob, loop, spec, g, spread, rows, top), grid,
                           first=bases.get((spec.label, spread)))
        if mrows is not None:
            w["plant"] = int(mrows[w["plant"]])
        results.append(w)
    lo, hi = float(grid.min()), float(grid.max())
    if spreadlike and plant.has_measured:
        bands = [d.band for _, d in plant.measured_members()]
        blo, bhi = max(lo, max(b[0] for b in bands)), min(hi, min(b[1] for b in bands))
        pts = np.union1d(grid, np.concatenate([d.omega for _, d in plant.measured_members()]))
        pts = pts[(pts >= blo) & (pts <= bhi)]
        if pts.size:
            c, p, v, lim, _ = _columns(problem, loop, spec, pts, spread)
            results.append(_pick(c, p, v, lim, pts))
        if mprob is not None:
            # the models' own spread on the whole grid too (refined): the common band may be narrower
            w = _worst_on_grid(lambda g, rows=None, top=False: _columns(mprob, loop, spec, g, spread, rows, top), grid)
            if mrows is not None:
                w["plant"] = int(mrows[w["plant"]])
            results.append(w)
    else:
        from .plant import Plant

        for row, data in plant.measured_members():
            pts = data.omega[(data.omega >= lo * (1 - 1e-12)) & (data.omega <= hi * (1 + 1e-12))]
            if spec.frequencies is not None or spec.type == TRACKING:
                # a spec on some design frequencies (or tracking's band): at least its design frequencies
                pts = np.union1d(pts, grid[~data.outside(grid)] if grid.size <= 2 else np.zeros(0))
            if pts.size == 0:
                continue
            one = replace(problem, plant=Plant.from_systems([data]))
            c, _, v, lim, _ = _columns(one, loop, spec, pts, False)
            w = _pick(c, np.zeros(pts.size, dtype=np.intp), v, lim, pts)
            w["plant"] = row
            results.append(w)
    if not results:
        raise SpecError(f"{spec.label}: no member of the family is defined on its frequencies {lo:g} to {hi:g} rad/s")
    return max(results, key=lambda r: r["violation_db"])


def _pick(curve, plant, value, limit, grid) -> dict:
    j = int(np.argmax(curve))
    return dict(violation_db=float(curve[j]), plant=int(plant[j]), omega=float(grid[j]), value=float(value[j]),
                limit=float(limit[j]), n_points=int(grid.size))


def _controller_poles(C) -> tuple[int, int, int]:
    """``(right-half-plane poles, poles at s = 0, other imaginary-axis poles)`` of the controller's rational form."""
    num, den = np.trim_zeros(np.asarray(C.num, float), "f"), np.trim_zeros(np.asarray(C.den, float), "f")
    zn = len(num) - len(np.trim_zeros(num, "b"))
    zd = len(den) - len(np.trim_zeros(den, "b"))
    k = zd - min(zn, zd)
    rest = np.roots(np.trim_zeros(den, "b")) if len(np.trim_zeros(den, "b")) > 1 else np.zeros(0)
    tol = 1e-9 * max(1.0, float(np.abs(rest).max()) if rest.size else 1.0)
    return int(np.sum(rest.real > tol)), k, int(np.sum(np.abs(rest.real) <= tol))


def _stability_with_measured(problem, mprob, loop) -> tuple[Stability, tuple[MeasuredNote, ...]]:
    """Stability of the models (as :meth:`Loop.stability`) and of each measured member by a Nyquist count on
    its data under stated assumptions (:func:`qft.frd.nyquist_on_data`), or "assumed, not checked"."""
    from .frd import nyquist_on_data

    plant = problem.plant
    base = loop.stability(mprob.plant) if mprob is not None else None
    C = loop.controller.rational()
    rhp, integ, axis = _controller_poles(C)
    records = list(base.plants) if base is not None else []
    unstable = list(base.unstable_plants) if base is not None else []
    notes = []
    m0 = plant.member_of(0)
    nominal_stable = True if (m0 is not None and m0.measured) or base is None else base.nominal_stable
    undecided = 0
    assumptions: tuple[str, ...]
    for row, data in plant.measured_members():
        low = tuple(data.low_coherence(problem.frequencies))
        if data.unstable_poles is None:
            status, detail, assumptions, stable = "assumed", "assumed, not checked: no unstable-pole count given", \
                (), True
        elif axis:
            status, detail, assumptions, stable = "not decided", ("the controller has poles on the imaginary axis "
                                                                   "besides s = 0"), (), False
        else:
            r = nyquist_on_data(data, loop.controller_response(data.omega), rhp, integ)
            status = "checked" if r.status in ("stable", "unstable") else "not decided"
            stable = r.status == "stable"
            detail = (f"Nyquist count on the data: {r.status}; {r.detail}" if status == "checked"
                      else f"Nyquist count on the data not decided: {r.detail}")
            assumptions = r.assumptions
        undecided += status == "not decided"
        records.append(PlantStability({}, stable, {"checked": "Nyquist count on measured data",
                                                   "assumed": "assumed, not checked",
                                                   "not decided": "not decided"}[status], detail, math.nan,
                                      data.name))
        if not stable:
            unstable.append(UnstablePlant({}, math.nan, None, data.name))
            if row == 0:
                nominal_stable = False
        lo, hi = data.band
        notes.append(MeasuredNote(data.name, lo, hi, data.n_points, status, detail, assumptions, low))
    methods = ([base.method] if base is not None else []) + [
        "measured members: a Nyquist count on the data under stated assumptions, or assumed (see measured)"]
    st = Stability(not unstable, nominal_stable, tuple(unstable), plant.n_plants,
                   base.max_pole_real if base is not None else math.nan, "; ".join(methods),
                   base.max_pole_abs if base is not None else None, tuple(records))
    return st, tuple(notes)


@dataclass(frozen=True)
class SpecCost:
    """What the roll-off costs one spec on the dense grid (positive = less margin when realized)."""

    label: str
    ideal_margin_db: float
    realized_margin_db: float

    @property
    def cost_db(self) -> float:
        return self.ideal_margin_db - self.realized_margin_db


@dataclass(frozen=True)
class RolloffCost:
    """The ideal and the realized controller compared (:func:`rolloff_cost`)."""

    ideal_passed: bool
    realized_passed: bool
    ideal_design_margin_db: float
    realized_design_margin_db: float
    specs: tuple[SpecCost, ...]
    realization: dict | None = None

    def to_dict(self) -> dict:
        d = {"ideal_passed": self.ideal_passed, "realized_passed": self.realized_passed,
             "design_margin_db": {"ideal": self.ideal_design_margin_db, "realized": self.realized_design_margin_db,
                                  "cost": self.ideal_design_margin_db - self.realized_design_margin_db},
             "specs": [{"label": s.label, "ideal_margin_db": s.ideal_margin_db,
                        "realized_margin_db": s.realized_margin_db, "cost_db": s.cost_db} for s in self.specs]}
        if self.realization is not None:
            d["realization"] = self.realization
        return json_clean(d)

    def lines(self) -> list[str]:
        """Lines describing what the roll-off costs."""
        out = []
        if self.realization is not None:
            r = self.realization
            out.append(f"realization: {r['rolloff']} roll-off at {r['wf_rad_s']:g} rad/s, R(s) = {r['filter']}")
        out.append(f"  ideal controller {'passes' if self.ideal_passed else 'fails'}, realized "
                   f"{'passes' if self.realized_passed else 'fails'}; smallest design-frequency margin "
                   f"{_fmt(self.ideal_design_margin_db)} -> {_fmt(self.realized_design_margin_db)} dB")
        for s in self.specs:
            out.append(f"  {s.label:<20} dense-grid margin {s.ideal_margin_db:+.2f} -> "
                       f"{s.realized_margin_db:+.2f} dB (roll-off costs {s.cost_db:+.2f} dB)")
        return out


def _fmt(m):
    return "none" if m is None or m == math.inf else f"{m:+.2f}"


def rolloff_cost(ideal: Report, realized: Report, realization: dict | None = None) -> RolloffCost:
    """What the realization costs: margins (dB) of the ideal and realized controllers."""
    return RolloffCost(ideal.passed, realized.passed, ideal.smallest_design_margin_db,
                       realized.smallest_design_margin_db,
                       tuple(SpecCost(a.label, a.worst.margin_db, b.worst.margin_db)
                             for a, b in zip(ideal.specs, realized.specs)), realization)


def check_problem(problem, design: Design, points: int = 1000,
                  decades: float = 1.0) -> tuple[Report, RolloffCost | None]:
    """Check the design's realized loop; with a roll-off, also what it costs against the ideal one.

    Returns ``(report, cost)``; ``cost`` is None without a realization roll-off.
    """
    report = check_design(problem, design.loop(), points, decades)
    if not design.has_rolloff:
        return report, None
    ideal = check_design(problem, design.ideal_loop(), points, decades)
    assert design.realization is not None          # has_rolloff
    return report, rolloff_cost(ideal, report, design.realization.to_dict())
