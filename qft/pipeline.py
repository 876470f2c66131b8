"""``qft design`` as one library call: templates, bounds, check (and time domain), summary.

:func:`run_design` computes; it writes nothing and draws nothing.  The CLI
writes the tables, :func:`qft.plotting.design_figures` draws the charts of the
same loop the checker judged.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .bounds import Bounds, compute_bounds
from .check import RolloffCost, check_problem
from .loop import Design
from .report import Report, json_clean
from .spec import implied_margins
from .templates import TemplateSet, compute_templates
from .timedomain import TimeValidation, time_validation

__all__ = ["DesignRun", "run_design", "bounds_notes", "summary", "overall_line"]


@dataclass(frozen=True)
class DesignRun:
    """Everything ``qft design`` reports.  ``verified`` is False when the time budget ran out first."""

    templates: TemplateSet | None
    bounds: Bounds | None
    report: Report | None
    cost: RolloffCost | None
    time: TimeValidation | None
    notes: tuple
    elapsed_s: float
    steps_done: tuple
    phase_step_deg: float

    @property
    def verified(self) -> bool:
        return self.report is not None

    @property
    def passed(self) -> bool:
        return self.report is not None and self.report.passed and (self.time is None or self.time.passed)


def overall_line(parts: Sequence[tuple[str, bool | str]]) -> str:
    """The one final verdict line over every check that ran, e.g.
    ``overall: FAIL (frequency domain PASS; time domain FAIL)``.

    A part's verdict is True (PASS), False (FAIL) or a word of its own (``"INCONCLUSIVE"``), which
    counts as not passed.

    >>> overall_line([("frequency domain", True), ("time domain", False)])
    'overall: FAIL (frequency domain PASS; time domain FAIL)'
    >>> overall_line([("frequency domain", True), ("parameter box certificate", "INCONCLUSIVE")])
    'overall: FAIL (frequency domain PASS; parameter box certificate INCONCLUSIVE)'
    """
    def word(ok):
        return ok if isinstance(ok, str) else ("PASS" if ok else "FAIL")

    passed = all(ok is True for _, ok in parts)
    return f"overall: {'PASS' if passed else 'FAIL'} (" + "; ".join(f"{name} {word(ok)}" for name, ok in parts) + ")"


def bounds_notes(problem, bounds: Bounds) -> list[str]:
    """Implied margins of constant stability weights and the phases where nothing is allowed."""
    lines = []
    for s in problem.specs:
        if s.type == "stability" and "s" not in s.weight.names:
            w = float(abs(s.weight.freqresp(1.0)))
            gm, pm = implied_margins(w)
            lines.append(f"{s.label}: W = {w:g} implies gain margin >= {gm:.2f} dB and phase margin >= {pm:.2f} deg")
    bad = bounds.infeasible("all")
    by_w: dict = {}
    for w, ph in bad:
        by_w.setdefault(w, []).append(ph)
    for w, phs in by_w.items():
        lines.append(f"no |L0| allowed at omega = {w:g} rad/s for {len(phs)} phase(s) "
                     f"(from {min(phs):g} to {max(phs):g} deg)")
    return lines


def run_design(problem, design: Design, phase_step_deg: float = 1.0, points: int = 1000,
               time_budget_s: float | None = None, with_time: bool = False,
               progress: Callable[[str], None] | None = None) -> DesignRun:
    """Templates, exact bounds, the check of the realized loop (and the time domain).

    Parameters
    ----------
    problem : qft.spec.Problem
    design : qft.loop.Design
        Must have a controller (see :meth:`qft.loop.Design.require_controller`).
    phase_step_deg : float
        Phase grid of the bounds, degrees (divides 360).
    points : int
        Dense-grid points of the check.
    time_budget_s : float, optional
        Stop between steps once this many seconds have passed (the result is then not verified).
    with_time : bool
        Also validate in the time domain.
    progress : callable, optional
        Called with each step's name before it runs.

    Returns
    -------
    DesignRun
    """
    design.require_loop()
    start = time.perf_counter()
    state: dict = {}
    steps = [("templates", lambda: state.__setitem__("tpl", compute_templates(problem))),
             ("bounds", lambda: state.__setitem__("bounds", compute_bounds(problem, phase_step_deg,
                                                                           templates=state["tpl"]))),
             ("check", lambda: state.__setitem__("check", check_problem(problem, design, points=points)))]
    if with_time:
        steps.append(("time", lambda: state.__setitem__("time", time_validation(problem, design))))
    done = []
    for name, fn in steps:
        if time_budget_s is not None and time.perf_counter() - start > time_budget_s:
            break
        if progress:
            progress(name)
        fn()
        done.append(name)
    report, cost = state.get("check", (None, None))
    if with_time and "time" not in state:
        report = None          # the asked time-domain check did not run: not verified
    notes = tuple(bounds_notes(problem, state["bounds"])) if "bounds" in state else ()
    return DesignRun(state.get("tpl"), state.get("bounds"), report, cost, state.get("time"), notes,
                     time.perf_counter() - start, tuple(done), phase_step_deg)


def summary(problem, run: DesignRun, auto_info: dict | None = None) -> tuple[dict, str]:
    """``summary.json`` (a dict) and ``summary.txt`` of a verified run."""
    assert run.report is not None and run.templates is not None
    sampling = {p.name: {"points": p.points, "range": [p.lo, p.hi], "spacing": p.spacing}
                for p in problem.plant.parameters}
    data: dict = {
        "spec": {"name": problem.name, "path": problem.source, "sha256": problem.sha256},
        "plants": int(run.templates.values.shape[0]),
        "template_sampling": sampling,
        "phase_step_deg": run.phase_step_deg,
        "notes": list(run.notes),
        "elapsed_s": round(run.elapsed_s, 3),
        "check": run.report.to_dict(),
        "passed": run.passed,
    }
    extra = []
    if run.cost is not None:
        data["check"]["realization"] = run.cost.to_dict()
        extra += run.cost.lines()
    if run.time is not None:
        data["time"] = run.time.to_dict()
        extra += run.time.lines()
    if auto_info is not None:
        data["auto"] = auto_info
    grid = ", ".join(f"{k}: {v['points']} points" for k, v in sampling.items())
    parts = [("frequency domain", run.report.passed)]
    if run.time is not None:
        parts.append(("time domain", run.time.passed))
    head = [f"qft design: {problem.name}", f"spec: {problem.source} (sha256 {problem.sha256})",
            f"plants: {run.templates.values.shape[0]} ({grid} + nominal); phase step {run.phase_step_deg:g} deg"]
    if auto_info is not None:
        head += ["", *auto_info.get("lines", [auto_info["text"]])]
    text = "\n".join([*head, *run.notes, "", run.report.to_text(final=False), *extra,
                      overall_line(parts), ""])
    return json_clean(data), text
