"""``qft check --certify``: the verdict proved for every plant of the continuous parameter box.

Combines the branch and bound over parameter sub-boxes and frequency
intervals for every spec (:func:`qft.certify.box.certify_box`) with the
zero-exclusion proof of closed-loop stability over the box
(:func:`qft.certify.box.certify_box_stability`).  The result either proves
the design for the whole box, refutes it with a counterexample plant, or
says "inconclusive" with the best proven bound and the worst point found:
under ``--certify`` only a proof is a PASS.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..report import json_clean
from .box import BoxVerdict, certify_box, certify_box_stability

__all__ = ["BoxCertificate", "certify_design", "with_certificate"]

#: Share of the time budget given to the specs (the rest to stability).
SPEC_SHARE = 0.75


@dataclass(frozen=True)
class BoxCertificate:
    """Specs and stability over the parameter box; ``status`` in proved / refuted / inconclusive."""

    specs: BoxVerdict
    stability: BoxVerdict | None
    stability_note: str | None
    elapsed_s: float
    #: why the family is beyond a box certificate (measured members, an explicit list of plants): the status is
    #: then never "proved" (at best "inconclusive"; "refuted" when the parametric part is refuted)
    beyond_box: str | None = None

    @property
    def status(self) -> str:
        parts = [self.specs.status, self.stability.status if self.stability is not None else "inconclusive"]
        if "refuted" in parts:
            return "refuted"
        if self.beyond_box is not None:
            return "inconclusive"
        return "proved" if all(p == "proved" for p in parts) else "inconclusive"

    @property
    def proved(self) -> bool:
        return self.status == "proved"

    def lines(self) -> list[str]:
        out = [f"parameter box certificate: {self.status.upper()} ({self.elapsed_s:.1f} s, "
               f"{self.specs.boxes_explored} boxes)"]
        verdicts = list(self.specs.specs) + (list(self.stability.specs) if self.stability is not None else [])
        for v in verdicts:
            line = f"   {v.label:<24} {v.status}"
            if v.counterexample is not None:
                c = v.counterexample
                where = ", ".join(f"{k}={x:.6g}" for k, x in c.parameters.items())
                at = "" if c.omega is None else f" at omega={c.omega:.4g} rad/s"
                line += f": counterexample [{where}]{at}: {c.quantity} = {c.value:.4g} vs {c.limit:.4g}"
            elif v.status == "proved":
                if v.worst_margin_db == v.worst_margin_db and abs(v.worst_margin_db) != float("inf"):
                    line += f" (worst margin found {v.worst_margin_db:+.2f} dB)"
                line += (" on the whole axis" if v.whole_axis else
                         f" on {v.omega_span[0]:g} to {v.omega_span[1]:g} rad/s only")
            else:
                line += (f": proven margin >= {v.proven_margin_db:+.3g} dB, worst found {v.worst_margin_db:+.3g} dB"
                         if v.worst_margin_db == v.worst_margin_db else "")
            out.append(line)
        if self.stability_note:
            out.append(f"   closed-loop stability: {self.stability_note}")
        if self.beyond_box:
            out.append(f"   not certified: {self.beyond_box}")
        return out

    def to_dict(self) -> dict:
        return json_clean({"status": self.status, "elapsed_s": self.elapsed_s, "specs": self.specs.to_dict(),
                           "stability": None if self.stability is None else self.stability.to_dict(),
                           "stability_note": self.stability_note, "beyond_box": self.beyond_box})


def certify_design(problem, loop, time_budget_s: float = 30.0) -> BoxCertificate:
    """Prove (or refute) every spec and closed-loop stability for the continuous parameter box.

    Parameters
    ----------
    problem : qft.spec.Problem
        Its parameters' ranges ``[lo, hi]`` are the box.
    loop : qft.loop.ContinuousLoop
        The realized continuous loop of the design.
    time_budget_s : float
        Wall-clock budget in s (the specs get :data:`SPEC_SHARE` of it).

    Returns
    -------
    BoxCertificate
    """
    t0 = time.perf_counter()
    plant = problem.plant
    if plant.members:
        # measured members have no model to bound; an explicit list of plants has no parameter box.  The
        # parametric grid's box (when there is one) is still certified, for what it says about those plants
        n_meas = len(plant.measured_rows)
        why = (f"{n_meas} measured members (FRD): a measured response is known at its measured frequencies only, "
               "so no certificate covers it" if n_meas else
               "the sampled-data (implementation:) plants are their exact ZOH equivalents at the grid's points, "
               "a list with no parameter box" if getattr(problem, "implementation", None) is not None else
               "an explicit list of plants (python-control systems) has no parameter box")
        if plant.n_grid > 0 and plant.parameters:
            from dataclasses import replace

            grid = plant.select(list(range(plant.n_grid)))
            inner = certify_design(replace(problem, plant=grid), loop, time_budget_s)
            return BoxCertificate(inner.specs, inner.stability, inner.stability_note, time.perf_counter() - t0,
                                  why + "; the parameter box of the parametric members was certified alone")
        empty = BoxVerdict("inconclusive", (), 0, 0.0, "not run", (why,))
        return BoxCertificate(empty, None, None, time.perf_counter() - t0, why)
    specs = certify_box(problem, loop, time_budget_s=SPEC_SHARE * time_budget_s)
    left = max(time_budget_s - (time.perf_counter() - t0), 0.1 * time_budget_s)
    stability, note = None, None
    try:
        stability = certify_box_stability(problem, loop, time_budget_s=left)
    except ValueError as exc:        # an expression the enclosures do not cover
        note = f"not certified over the box ({exc})"
    return BoxCertificate(specs, stability, note, time.perf_counter() - t0)


def with_certificate(report, cert: BoxCertificate):
    """``report`` whose evidence records the box certificate (``box_certified`` when proved)."""
    from dataclasses import replace

    if report.evidence is None:
        return report
    if cert.proved:
        ev = replace(report.evidence, box_certified=True,
                     parameters="every plant of the continuous parameter box (branch and bound)")
    else:
        ev = replace(report.evidence, parameters=report.evidence.parameters
                     + f" (the parameter box: {cert.status}, see the certificate)")
    return replace(report, evidence=ev)
