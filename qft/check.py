"""Verdicts on a candidate controller (and prefilter).

Three independent checks:

1. the nominal loop at each design frequency against the bounds, recomputed
   exactly at the loop's own phase (never interpolated from a phase grid);
2. every plant's closed loop on a dense log grid, refined around the worst
   peaks, for every spec;
3. closed-loop stability of every plant of the set (roots of
   ``num(C P) + den(C P)``; a dead time is replaced by a Pade approximant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .bounds import forbidden_intervals, union
from .errors import SpecError

__all__ = ["Report", "LoopController", "check_design", "closed_loop_values", "continuous_controller",
           "dense_grid", "stability", "rolloff_cost"]

PADE_ORDER = 8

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
    L = C * P
    with np.errstate(divide="ignore", invalid="ignore"):
        if spec_type == "stability":
            return np.abs(L / (1 + L))
        if spec_type == "output_disturbance":
            return np.abs(1 / (1 + L))
        if spec_type == "input_disturbance":
            return np.abs(P / (1 + L))
        if spec_type == "control_effort":
            return np.abs(C / (1 + L))
    raise ValueError(spec_type)


@dataclass(frozen=True)
class LoopController:
    """What the checker needs of a controller.

    ``freqresp(omega)`` is its frequency response (a sampled-data controller
    includes its hold), ``stability(problem)`` the closed-loop stability of
    every plant (a dict as :func:`stability` returns).
    """

    description: str
    freqresp: object
    stability: object
    expression: object = None


def continuous_controller(expr):
    """A continuous controller given by an expression in ``s``."""
    return LoopController(str(expr), expr.freqresp, lambda problem: stability(problem, expr), expr)


def high_frequency_gain(expr):
    """``(lim s^r C(s), r)`` for ``s -> inf``, ``r`` the relative degree (den minus num degree)."""
    r = expr.rational()
    return float(r.num[0] / r.den[0]), int(r.relative_degree)


def _violation_db(problem, controller, spec, omega):
    """Excess over the limit in dB, ``(n_plants, n_omega)``, with values and limits."""
    if spec.type == "tracking" and problem.prefilter is None:
        return _spread_violation(problem, controller, spec, omega)
    P = problem.plant.freqresp(omega)
    C = controller.freqresp(omega)[None, :]
    if spec.type != "tracking":
        value = closed_loop_values(spec.type, P, C)
        limit = np.abs(spec.weight.freqresp(omega))[None, :]
        return _db(value / limit), value, np.broadcast_to(limit, value.shape)
    T = closed_loop_values("stability", P, C)
    tl = np.abs(spec.lower.freqresp(omega))[None, :]
    tu = np.abs(spec.upper.freqresp(omega))[None, :]
    FT = np.abs(problem.prefilter.freqresp(omega))[None, :] * T
    over, under = _db(FT / tu), _db(tl / FT)
    limit = np.where(over >= under, tu, tl)
    return np.maximum(over, under), FT, limit


def _spread_violation(problem, controller, spec, omega):
    """``max|T| / min|T|`` over plants against ``|TU| / |TL|``, shaped ``(1, n_omega)``."""
    T = closed_loop_values("stability", problem.plant.freqresp(omega), controller.freqresp(omega)[None, :])
    ratio = T.max(axis=0) / T.min(axis=0)
    limit = spec.limit(omega)
    return _db(ratio / limit)[None, :], ratio[None, :], limit[None, :]


def _worst_on_grid(fn, omega, rounds=3, peaks=8, refine_points=48):
    """Worst entry of ``fn(omega)[0]`` over plants and a refined grid.

    The grid is refined ``rounds`` times around the ``peaks`` highest local
    maxima (over plants) of the violation curve.
    """
    grid = np.asarray(omega, dtype=float)
    viol, value, limit = fn(grid)
    viol = np.nan_to_num(viol, nan=np.inf)
    for _ in range(rounds):
        curve = viol.max(axis=0)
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
        v2, val2, lim2 = fn(extra)
        grid = np.r_[grid, extra]
        order = np.argsort(grid)
        grid = grid[order]
        viol = np.c_[viol, np.nan_to_num(v2, nan=np.inf)][:, order]
        value = np.c_[value, val2][:, order]
        limit = np.c_[limit, lim2][:, order]
    i, j = np.unravel_index(np.argmax(viol), viol.shape)
    return dict(violation_db=float(viol[i, j]), plant=int(i), omega=float(grid[j]),
                value=float(value[i, j]), limit=float(limit[i, j]), n_points=int(grid.size))


def _margin_at(l, lo, hi):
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


def stability(problem, controller_expr):
    """Closed-loop stability of every plant with a continuous controller.

    Returns a dict with ``passed``, ``nominal_stable``, ``unstable_plants``
    (parameter values and the largest pole real part) and the method used.
    """
    import control

    plant, C = problem.plant, controller_expr.rational()
    unstable, nominal_stable, worst = [], True, -math.inf
    pade = False
    for i in range(plant.n_plants):
        L = C * plant.rational(i)
        num, den = L.num, L.den
        if L.delay > 0:
            pade = True
            pn, pd = control.pade(L.delay, PADE_ORDER)
            num, den = np.polymul(num, pn), np.polymul(den, pd)
        poles = np.roots(np.polyadd(num, den))
        re = float(poles.real.max()) if poles.size else -math.inf
        worst = max(worst, re)
        tol = 1e-9 * max(1.0, float(np.abs(poles).max()) if poles.size else 1.0)
        if not re < -tol:
            unstable.append({"parameters": plant.parameters_of(i), "max_pole_real": re})
            if i == 0:
                nominal_stable = False
    method = "roots of num(CP) + den(CP)" + (f", dead time by Pade order {PADE_ORDER}" if pade else "")
    return {"passed": not unstable, "nominal_stable": nominal_stable, "unstable_plants": unstable,
            "n_plants": plant.n_plants, "max_pole_real": worst, "method": method}


@dataclass
class Report:
    """The checker's verdict; :meth:`to_dict` gives the JSON report."""

    passed: bool
    specs: list
    stability: dict
    design_frequencies: list
    dense: dict
    controller: str
    prefilter: str | None
    warnings: list = field(default_factory=list)
    hf_gain: float | None = None
    relative_degree: int | None = None

    def to_dict(self):
        def clean(x):
            if isinstance(x, float) and not math.isfinite(x):
                return None
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, list):
                return [clean(v) for v in x]
            return x

        return clean({
            "passed": self.passed,
            "controller": {"expression": self.controller, "hf_gain": self.hf_gain,
                           "hf_gain_db": None if not self.hf_gain else 20 * math.log10(abs(self.hf_gain)),
                           "relative_degree": self.relative_degree},
            "prefilter": None if self.prefilter is None else {"expression": self.prefilter},
            "specs": self.specs,
            "stability": self.stability,
            "design_frequencies": self.design_frequencies,
            "dense_grid": self.dense,
            "warnings": self.warnings,
        })

    def to_text(self):
        out = [f"controller: {self.controller}"]
        if self.hf_gain is not None:
            out.append(f"            high-frequency gain lim s^{self.relative_degree} C(s) = {self.hf_gain:.6g}"
                       f" ({20 * math.log10(abs(self.hf_gain)):.2f} dB), relative degree {self.relative_degree}")
        if self.prefilter:
            out.append(f"prefilter:  {self.prefilter}")
        out.append("")
        out.append("1. nominal loop at the design frequencies (margin to the nearest forbidden edge, dB)")
        head = "   omega rad/s  |L0| dB  phase deg  " + "  ".join(f"{s['label']:>18}" for s in self.specs)
        out.append(head + "   all")
        for k, row in enumerate(self.design_frequencies):
            cells = []
            for s in self.specs:
                m = s["design_frequencies"][k]["margin_db"]
                cells.append(f"{'-':>18}" if m is None and not s["design_frequencies"][k]["applies"]
                             else f"{_fmt(m):>18}")
            out.append(f"   {row['omega']:>11g}  {row['mag_db']:>7.2f}  {row['phase_deg']:>9.2f}  "
                       + "  ".join(cells) + f"   {_fmt(row['margin_db'])} {'ok' if row['passed'] else 'FAIL'}")
        out.append("")
        d = self.dense
        out.append(f"2. every plant on a dense grid ({d['points']} points, {d['omega_min']:g} to "
                   f"{d['omega_max']:g} rad/s, refined at peaks)")
        for s in self.specs:
            w = s["worst"]
            where = ", ".join(f"{k}={v:.6g}" for k, v in w["parameters"].items())
            out.append(f"   {s['label']:<20} {'ok  ' if s['dense_passed'] else 'FAIL'} worst {w['value']:.4g}"
                       f" vs limit {w['limit']:.4g} (margin {w['margin_db']:+.2f} dB) at omega="
                       f"{w['omega']:.4g} rad/s [{where}] ({w['kind']})")
            if "spread" in s and s.get("prefilter_used"):
                sp = s["spread"]
                out.append(f"   {'':<20}      spread max|T|/min|T| margin {sp['margin_db']:+.2f} dB at "
                           f"omega={sp['omega']:.4g} rad/s")
        out.append("")
        st = self.stability
        out.append(f"3. closed-loop stability of all {st['n_plants']} plants: "
                   + ("ok" if st["passed"] else f"FAIL ({len(st['unstable_plants'])} unstable)")
                   + f"; nominal {'stable' if st['nominal_stable'] else 'UNSTABLE'}; "
                   f"largest pole real part {st['max_pole_real']:.4g} ({st['method']})")
        for u in st["unstable_plants"][:10]:
            out.append(f"   unstable: {u['parameters']} max Re(pole) = {u['max_pole_real']:.4g}")
        for w in self.warnings:
            out.append(f"warning: {w}")
        out.append("")
        out.append("verdict: " + ("PASS" if self.passed else "FAIL: " + "; ".join(self._failures())))
        return "\n".join(out)

    def _failures(self):
        fails = []
        for s in self.specs:
            bad = [d for d in s["design_frequencies"] if d["applies"] and not d["passed"]]
            if bad:
                at = ", ".join(f"{d['omega']:g}" for d in bad)
                fails.append(f"{s['label']} bounds at omega = {at}")
            if not s["dense_passed"]:
                w = s["worst"]
                fails.append(f"{s['label']} dense grid by {-w['margin_db']:.2f} dB at {w['omega']:.4g} rad/s")
        if not self.stability["passed"]:
            fails.append(f"{len(self.stability['unstable_plants'])} unstable plants")
        return fails


def _fmt(m):
    return "none" if m is None or m == math.inf else f"{m:+.2f}"


def check_design(problem, points=1000, decades=1.0, controller=None):
    """Check a controller (and ``problem.prefilter``) against every spec.

    Parameters
    ----------
    problem : qft.spec.Problem
        Must have a controller.
    points : int
        Dense grid size before refinement (>= 1000 recommended).
    decades : float
        How far beyond the design frequencies the dense grid reaches, in decades.
    controller : LoopController, optional
        Default: the problem's controller with its realization roll-off, if any.

    Returns
    -------
    Report
    """
    if controller is None:
        if problem.controller is None:
            raise SpecError("controller: no controller to check; give one in the spec or with --controller")
        controller = continuous_controller(problem.realized_controller)
    omega = problem.frequencies
    P = problem.plant.freqresp(omega)
    P0 = P[0]
    L0 = controller.freqresp(omega) * P0
    mag = np.abs(L0)
    phase = np.angle(L0)
    phase_deg = np.degrees(phase)
    phase_deg = np.where(phase_deg > 0, phase_deg - 360.0, phase_deg)

    specs = []
    per_freq_intervals = [[] for _ in omega]
    for spec in problem.specs:
        rows = []
        applies = spec.applies(omega)
        for j, w in enumerate(omega):
            if not applies[j]:
                rows.append({"omega": float(w), "applies": False, "margin_db": None, "passed": True})
                continue
            flat = forbidden_intervals(spec.type, P[:, j], P0[j], float(spec.limit(w)), [phase[j]])
            per_freq_intervals[j].append(flat)
            _, lo, hi = flat
            m = _margin_at(mag[j], lo, hi)
            rows.append({"omega": float(w), "applies": True, "margin_db": m, "passed": m >= -EQUALITY_TOL_DB})
        entry = {"type": spec.type, "label": spec.label, "design_frequencies": rows,
                 "bounds_passed": all(r["passed"] for r in rows)}
        if spec.frequencies is None and spec.type != "tracking":
            grid = dense_grid(problem, points, decades)
        else:
            # a spec restricted to some design frequencies, and tracking, hold
            # over the span of their frequencies: TL has relative degree 2
            # (eq. 18a) while any proper loop's |F T| falls faster, so no
            # realizable design meets TL far above the band it is designed for
            f = np.asarray(spec.frequencies if spec.frequencies is not None else problem.frequencies)
            grid = np.union1d(np.geomspace(f.min(), f.max(), int(points)), f) if f.size > 1 else f
        w = _worst_on_grid(lambda g: _violation_db(problem, controller, spec, g), grid)
        kind = spec.type
        if spec.type == "tracking":
            kind = "prefilter envelope TL <= |F T| <= TU" if problem.prefilter is not None \
                else "spread max|T|/min|T| <= |TU|/|TL| (no prefilter given)"
            sp = _worst_on_grid(lambda g: _spread_violation(problem, controller, spec, g), grid)
            entry["spread"] = {"value": sp["value"], "limit": sp["limit"], "margin_db": -sp["violation_db"],
                               "omega": sp["omega"], "passed": sp["violation_db"] <= EQUALITY_TOL_DB}
            entry["prefilter_used"] = problem.prefilter is not None
        entry["worst"] = {"value": w["value"], "limit": w["limit"], "margin_db": -w["violation_db"],
                          "omega": w["omega"], "parameters": problem.plant.parameters_of(w["plant"]),
                          "kind": kind}
        entry["dense_passed"] = w["violation_db"] <= EQUALITY_TOL_DB
        entry["passed"] = entry["bounds_passed"] and entry["dense_passed"]
        specs.append(entry)

    design = []
    for j, w in enumerate(omega):
        if per_freq_intervals[j]:
            _, lo, hi = union(*per_freq_intervals[j])
            m = _margin_at(mag[j], lo, hi)
        else:
            m = math.inf
        design.append({"omega": float(w), "mag_db": float(_db(mag[j])), "phase_deg": float(phase_deg[j]),
                       "margin_db": m, "passed": m >= -EQUALITY_TOL_DB})

    st = controller.stability(problem)
    warnings = []
    if problem.prefilter is not None:
        dc = _dc_gain(problem.prefilter)
        if dc is not None and abs(dc - 1.0) > 1e-6:
            warnings.append(f"the prefilter's DC gain is {dc:.6g}, not 1: the tracked output "
                            f"settles at {dc:.6g} times the reference")
    if any(s.type == "tracking" for s in problem.specs) and problem.prefilter is None:
        warnings.append("no prefilter: tracking is judged on the closed-loop spread only")
    grid = dense_grid(problem, points, decades)
    dense = {"points": int(grid.size), "omega_min": float(grid.min()), "omega_max": float(grid.max()),
             "refined": "3 rounds around the 8 highest peaks",
             "tracking_span": "tracking is checked over the span of its design frequencies"}
    passed = all(s["passed"] for s in specs) and st["passed"] and all(d["passed"] for d in design)
    hf = high_frequency_gain(controller.expression) if controller.expression is not None else (None, None)
    return Report(passed, specs, st, design, dense, controller.description,
                  None if problem.prefilter is None else str(problem.prefilter), warnings, *hf)


def _dc_gain(expr):
    try:
        r = expr.rational()
    except SpecError:
        return None
    num, den = r.num, r.den
    if den[-1] == 0:
        return None
    return float(num[-1] / den[-1])


def rolloff_cost(ideal, realized):
    """What the realization costs: margins (dB) of the ideal and realized controllers.

    Returns a dict with, per spec, the dense-grid worst margins and their
    difference, and the smallest design-frequency margins and their difference
    (positive cost = the realized controller has less margin).
    """
    def smallest(report):
        vals = [d["margin_db"] for d in report.design_frequencies]
        return min(vals) if vals else math.inf

    out = {"ideal_passed": ideal.passed, "realized_passed": realized.passed,
           "design_margin_db": {"ideal": smallest(ideal), "realized": smallest(realized),
                                "cost": smallest(ideal) - smallest(realized)},
           "specs": []}
    for a, b in zip(ideal.specs, realized.specs):
        out["specs"].append({"label": a["label"], "ideal_margin_db": a["worst"]["margin_db"],
                             "realized_margin_db": b["worst"]["margin_db"],
                             "cost_db": a["worst"]["margin_db"] - b["worst"]["margin_db"]})
    return out


def check_problem(problem, points=1000, decades=1.0):
    """Check the problem's (realized) controller.

    Returns ``(report, cost)``: with a realization roll-off, ``cost`` compares
    the ideal and the realized controller (:func:`rolloff_cost`), else None.
    """
    report = check_design(problem, points, decades)
    if problem.realization is None or problem.realization.rolloff == "none":
        return report, None
    ideal = check_design(problem, points, decades, continuous_controller(problem.controller))
    cost = rolloff_cost(ideal, report)
    cost["realization"] = problem.realization.to_dict()
    return report, cost


def cost_text(cost):
    """Lines describing what the roll-off costs."""
    r = cost["realization"]
    d = cost["design_margin_db"]
    lines = [f"realization: {r['rolloff']} roll-off at {r['wf_rad_s']:g} rad/s, R(s) = {r['filter']}",
             f"  ideal controller {'passes' if cost['ideal_passed'] else 'fails'}, realized "
             f"{'passes' if cost['realized_passed'] else 'fails'}; smallest design-frequency margin "
             f"{_fmt(d['ideal'])} -> {_fmt(d['realized'])} dB"]
    for s in cost["specs"]:
        lines.append(f"  {s['label']:<20} dense-grid margin {s['ideal_margin_db']:+.2f} -> "
                     f"{s['realized_margin_db']:+.2f} dB (roll-off costs {s['cost_db']:+.2f} dB)")
    return lines


def time_validation(problem, duration_s=None, points=2000):
    """Step responses of ``F T`` for every plant against the steps of TL and TU.

    Uses the realized controller and the prefilter (python-control).  Returns
    a dict: ``passed`` (every response inside the envelope), ``worst_excursion``
    (largest distance outside, in units of the step), where and for which
    plant, the time grid and responses (for plotting), and the step response
    of the plant-input disturbance ``P/(1+L)`` of every plant.
    """
    import control

    tracking = [s for s in problem.specs if s.type == "tracking"]
    if not tracking:
        raise SpecError("specs: time-domain validation needs a tracking spec (TL, TU)")
    if problem.controller is None or problem.prefilter is None:
        raise SpecError("controller/prefilter: time-domain validation needs both")
    spec = tracking[0]

    def tf(expr):
        r = expr.rational()
        if r.delay:
            raise SpecError(f"{expr}: a dead time is not supported in the time-domain validation")
        return control.tf(r.num, r.den)

    tl, tu = tf(spec.lower), tf(spec.upper)
    if duration_s is None:
        poles = np.r_[tl.poles(), tu.poles()]
        slow = np.abs(poles.real[poles.real < 0]).min() if np.any(poles.real < 0) else 1.0
        duration_s = 8.0 / slow
    t = np.linspace(0.0, duration_s, points)
    C, F = tf(problem.realized_controller), tf(problem.prefilter)
    lo = control.step_response(tl, t).outputs
    up = control.step_response(tu, t).outputs
    ys, ds = [], []
    for i in range(problem.plant.n_plants):
        r = problem.plant.rational(i)
        P = control.tf(r.num, r.den)
        L = C * P
        ys.append(control.step_response(F * control.feedback(L, 1), t).outputs)
        ds.append(control.step_response(control.feedback(P, C), t).outputs)
    Y = np.array(ys)
    exc = np.maximum(Y - up, lo - Y)
    i, j = np.unravel_index(np.argmax(exc), exc.shape)
    worst = float(exc[i, j])
    return {"passed": bool(worst <= 1e-9), "worst_excursion": worst, "at_time_s": float(t[j]),
            "parameters": problem.plant.parameters_of(int(i)), "cases_outside": int((exc.max(axis=1) > 1e-9).sum()),
            "n_plants": problem.plant.n_plants, "disturbance_peak": float(np.abs(np.array(ds)).max()),
            "t": t, "responses": Y, "lower": lo, "upper": up, "disturbance": np.array(ds)}
