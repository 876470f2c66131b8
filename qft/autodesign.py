"""``qft design --auto``: controller search, then the prefilter, as one library call.

:func:`auto_design` returns the designed :class:`qft.loop.Design` and the text
of ``design.yaml`` (the spec with the designed controller and prefilter); it
writes nothing.  The CLI prints and writes what it returns.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import yaml

from .errors import SpecError
from .loop import Design
from .report import round_numbers

__all__ = ["AutoDesign", "auto_design"]


@dataclass(frozen=True)
class AutoDesign:
    """The result of an automatic design: the fixed design, a summary and ``design.yaml``."""

    design: Design
    info: dict
    yaml_text: str
    lines: tuple


def auto_design(problem, design: Design, time_budget_s: float = 30.0, seed: int = 0, dense: bool = True,
                points: int = 1000, tracking_share: float | None = None,
                progress: Callable[[float], None] | None = None, posing: str | None = None,
                margin_db: float = 0.2, gain_margin_db: float = 0.05, search: str = "global",
                whole_axis_decades: float = 0.0) -> AutoDesign:
    """Design the controller of least high-frequency gain for ``design``'s structure, then its prefilter.

    Parameters
    ----------
    problem : qft.spec.Problem
    design : qft.loop.Design
        With ``controller_structure`` (elements with ``gain: auto``) and
        optionally a prefilter structure or a prefilter to synthesize.
    time_budget_s : float
        Search budget in s (the controller search takes 85-95 % of it).
    seed : int
        Seed of the differential evolution (deterministic unless the budget cuts it).
    dense : bool
        Enforce the bounds on a dense grid (default) or at the design frequencies only.
    points : int
        Dense-grid points of the verifying check.
    tracking_share : float, optional
        Share (in dB) of the tracking corridor the loop's spread may use.
    progress : callable, optional
        Called with the fraction done, in [0, 1].
    posing : str, optional
        ``design-frequencies``, ``stability-dense`` or ``dense`` (see
        :func:`qft.shaping.design_controller`); overrides ``dense``.
    margin_db : float
        The weight margin: dB every weight but tracking is lowered by (>= 0).
    gain_margin_db : float
        dB the gain is kept inside its admissible piece (>= 0).
    search : str
        ``global`` (the multi-start search) or ``certified`` (interval branch
        and bound, :func:`qft.certify.structure.certify_structure`, at most 4
        free parameters with the gain).
    whole_axis_decades : float
        Certified search only: rows for the weight specs this many decades beyond the checker's dense
        grid (:func:`qft.certify.structure.certify_structure`); a proof then claims that no controller
        passes the check *and* meets every weight spec at every frequency.

    Returns
    -------
    AutoDesign
    """
    from .shaping import design_controller, design_prefilter, synthesize_prefilter

    if design.stack is not None:
        return _auto_stack(problem, design, time_budget_s, seed, dense, points, progress)
    if design.controller_structure is None or not design.controller_structure.auto_gain:
        raise SpecError("controller: --auto needs the controller as a list of elements with 'gain: auto'")
    f_struct = design.prefilter_structure
    c_budget = time_budget_s * (0.85 if f_struct is not None and f_struct.free else 0.95)
    if posing is None:
        posing = "dense" if dense else "design-frequencies"
    cert = None
    if search == "certified":
        from .certify.structure import certify_structure

        if design.controller_structure.hf_gain_range != (0.0, math.inf):
            raise SpecError("controller: the certified search does not take a range on the high-frequency gain "
                            "(gain: {auto: [lo, hi], of: high_frequency}) yet: use the global search, or bound "
                            "the gain element itself (of: gain)")
        cert = certify_structure(problem, design, time_budget_s=c_budget, posing=posing, margin_db=margin_db,
                                 gain_margin_db=gain_margin_db, tracking_share=tracking_share, points=points,
                                 progress=progress, whole_axis_decades=whole_axis_decades)
        cd = cert.require_design()
    else:
        cd = design_controller(problem, design, time_budget_s=c_budget, seed=seed, progress=progress,
                               points=points, tracking_share=tracking_share, posing=posing,
                               margin_db=gain_margin_db, spec_margin_db=margin_db)
    pf_info, F, f_vals = None, design.prefilter, None
    if design.prefilter_synthesis is not None:
        nn, nd = design.prefilter_synthesis
        F, t = synthesize_prefilter(problem, cd.realized, nn, nd, extra_degrees=2)
        used = F.rational()
        pf_info = {"expression": str(F), "method": f"LP on |F|^2, asked degrees {nn}/{nd} in w^2, used "
                                                   f"{used.num.size - 1}/{used.den.size - 1}",
                   "window_kept": t}
    elif f_struct is not None and not f_struct.is_fixed:
        F, f_vals, pos, mdb = design_prefilter(problem, cd.realized, f_struct,
                                               time_budget_s=max(time_budget_s - c_budget, 2.0), seed=seed)
        pf_info = {"expression": str(F), "worst_normalized_position": pos, "worst_margin_db": mdb}
    designed = replace(design, controller=cd.expression, prefilter=F, controller_structure=None,
                       prefilter_structure=None, prefilter_synthesis=None)
    data = dict(problem.raw or {})
    data["controller"] = cd.to_yaml()
    if design.prefilter_synthesis is not None:
        data["prefilter"] = str(F)
    elif f_vals is not None:
        data["prefilter"] = f_struct.instantiate(f_vals).to_yaml()
    hf_db = 20 * math.log10(abs(cd.hf_gain))
    limits = range_limits(cd.structure, cd.free_values, cd.gain)
    info = {"hf_gain": cd.hf_gain, "hf_gain_db": hf_db, "relative_degree": cd.relative_degree,
            "mode": cd.mode, "seed": seed, "evaluations": cd.evaluations, "elapsed_s": round(cd.elapsed_s, 2),
            "margin_db": cd.margin_db, "gain_margin_db": cd.margin_db, "weight_margin_db": cd.spec_margin_db,
            "posing": cd.posing, "search": search, "cut_by_budget": cd.cut_by_budget, "starts": cd.starts,
            "controller": str(cd.expression), "prefilter": pf_info, "on_range_limit": limits}
    if cert is not None:
        info["certified"] = cert.to_dict()
    posed = (f"posing {cd.posing}, weight margin {cd.spec_margin_db:g} dB, gain margin {cd.margin_db:g} dB"
             + (", cut by the time budget" if cd.cut_by_budget else ""))
    info["text"] = (f"automatic design ({cd.mode}, seed {seed}, {cd.evaluations} shapes in {cd.elapsed_s:.1f} s; "
                    f"{posed}): C(s) = {round_numbers(str(cd.expression))}; realized high-frequency gain "
                    f"{cd.hf_gain:.6g} ({hf_db:.2f} dB), relative degree {cd.relative_degree}")
    header = (f"# Designed by `qft design --auto` (seed {seed}, {posed}); realized high-frequency gain "
              f"{cd.hf_gain:.6g} (lim s^{cd.relative_degree} C(s)).\n")
    lines = [info["text"]]
    if cert is not None:
        lines.append(cert.text())
    for lim in limits:
        what = " (its high-frequency gain lim s^r C(s))" if lim.get("of") == "high_frequency" else ""
        lines.append(f"warning: {lim['key']}{what} = {lim['value']:.6g} ends on the {lim['end']} end of its search "
                     f"range [{lim['lo']:g}, {lim['hi']:g}]: the optimum may lie beyond it (widen the range)")
    if pf_info and "window_kept" in pf_info:
        lines.append(f"prefilter F(s) = {round_numbers(str(F))} ({pf_info['method']}): centred with "
                     f"{pf_info['window_kept']:.3f} of the free window kept on each side (1 = exactly centred, "
                     "0 = touching an edge)")
    elif pf_info:
        lines.append(f"prefilter F(s) = {round_numbers(str(F))}: worst normalized position in the corridor "
                     f"{pf_info['worst_normalized_position']:.3f} (0.5 = centred), worst margin "
                     f"{pf_info['worst_margin_db']:+.3f} dB")
    info["lines"] = list(lines)
    return AutoDesign(designed, info, header + yaml.safe_dump(data, sort_keys=False, width=100), tuple(lines))


def _auto_stack(problem, design: Design, time_budget_s, seed, dense, points, progress) -> AutoDesign:
    """``--auto`` for a flight-stack cascade (:func:`qft.stack.design.design_stack`)."""
    from .stack.design import design_stack

    stack = design.stack
    if not stack.free:
        raise SpecError("stack.parameters: nothing is 'auto': --auto needs gains to design")
    d = design_stack(problem, stack, time_budget_s, dense, seed, points, progress)
    designed = replace(design, stack=d.stack)
    data = dict(problem.raw or {})
    data["stack"] = d.stack.to_yaml()
    limits = []
    for name in stack.free:
        if name == "setpoint_prefilter":
            continue
        p, v = d.stack.param(name), d.stack.values[name]
        for end, edge in (("lower", p.lo), ("upper", p.hi)):
            if math.isfinite(edge) and abs(v - edge) <= 1e-6 * max(1.0, abs(edge)):
                limits.append({"key": f"stack.parameters.{name}", "value": v, "lo": p.lo, "hi": p.hi, "end": end})
    info = {"stack": d.stack.name, "release": d.stack.release, "evaluations": d.evaluations,
            "elapsed_s": round(d.elapsed_s, 2), "seed": seed,
            "parameters": {k: d.stack.values[k] for k in stack.free if k in d.stack.values},
            "setpoint_prefilter": None if d.stack.setpoint_prefilter is None else str(d.stack.setpoint_prefilter),
            "on_range_limit": limits, "text": d.lines[0]}
    lines = list(d.lines)
    for lim in limits:
        lines.append(f"warning: {lim['key']} = {lim['value']:.6g} ends on the {lim['end']} end of its documented "
                     f"range [{lim['lo']:g}, {lim['hi']:g}]")
    info["lines"] = list(lines)
    header = (f"# Designed by `qft design --auto` (seed {seed}) for the {d.stack.name} cascade "
              f"({d.stack.release}).\n")
    return AutoDesign(designed, info, header + yaml.safe_dump(data, sort_keys=False, width=100), tuple(lines))


#: A free parameter within this share of its range's width (on the log scale the search uses) of an end
#: counts as on the limit: 1 % of [0.1, 10] rad/s is a factor 1.047.
RANGE_LIMIT_REL = 0.01


def _range_end(v: float, lo: float, hi: float) -> str | None:
    """``"lower"``/``"upper"`` when ``v`` is within :data:`RANGE_LIMIT_REL` of that end of ``[lo, hi]`` (log width)."""
    width = math.log(hi / lo)
    if math.log(v / lo) <= RANGE_LIMIT_REL * width:
        return "lower"
    if math.log(hi / v) <= RANGE_LIMIT_REL * width:
        return "upper"
    return None


def range_limits(structure, free_values, gain: float | None = None) -> list[dict]:
    """The free parameters that ended on an end of their search range (within 1 % of its log width).

    Parameters
    ----------
    structure : qft.controller.Structure
        The searched structure.
    free_values : sequence of float
        The values found, in ``structure.free`` order.
    gain : float, optional
        The solved gain: flagged too when a ``gain: {auto: [lo, hi]}`` ended on an end of its range.

    Returns
    -------
    list of dict
        ``{"key": "controller[2].real_zero", "value", "lo", "hi", "end": "lower"|"upper"}`` per parameter.

    Example
    -------
    >>> from qft.controller import Element, Free, Structure
    >>> st = Structure((Element("gain", ("auto",)), Element("real_zero", (Free(0.1, 10.0),))))
    >>> [(d["key"], d["end"]) for d in range_limits(st, [0.1000001])]
    [('controller[1].real_zero', 'lower')]
    """
    from .controller import ELEMENTS

    out = []
    for (i, j, free), v in zip(structure.free, free_values):
        e = structure.elements[i]
        fields = ELEMENTS.get(e.kind, ())
        name = f"{e.kind}.{fields[j]}" if len(fields) > 1 and j < len(fields) else e.kind
        end = _range_end(v, free.lo, free.hi)
        if end is not None:
            out.append({"key": f"controller[{i}].{name}", "value": float(v), "lo": free.lo, "hi": free.hi,
                        "end": end})
    if gain is not None:
        from .controller import AutoRange

        hf = None
        for i, e in enumerate(structure.elements):
            r = e.values[0] if e.kind == "gain" else None
            if isinstance(r, AutoRange):
                value = gain
                if r.of == "high_frequency":
                    if hf is None:
                        from .loop import high_frequency_gain

                        hf = abs(high_frequency_gain(structure.expression(tuple(free_values), gain))[0])
                    value = hf
                end = _range_end(value, r.lo, r.hi)
                if end is not None:
                    out.append({"key": f"controller[{i}].gain", "value": float(value), "lo": r.lo, "hi": r.hi,
                                "end": end, "of": r.of})
    return out
