"""Typed, frozen results of the checker.

The objects here are the model; :meth:`Report.to_dict` renders the documented
JSON (the same field names as version 0.1, plus ``report_version``).  Nothing
in this module computes a verdict: :mod:`qft.check` does, and builds these.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

__all__ = ["WholeAxis", "Evidence", "REPORT_VERSION", "UnstablePlant", "Stability", "FrequencyMargin",
           "WorstPoint", "Spread", "direction_text", "round_numbers", "SpecResult", "PlantStability",
           "DesignFrequencyRow", "DenseGrid", "Report", "MeasuredNote",
           "json_clean"]

#: Version of the JSON rendering; 2 added ``report_version`` itself, the loop
#: ``kind`` and ``evidence`` (fields of version 1 are unchanged); 3 added
#: ``stability.per_plant`` (how each plant's stability was decided).
REPORT_VERSION = 4
#: 4 added the guidance: ``needed_db``, ``other_db``, ``allowed_db`` per design
#: frequency (each spec's and the combined row), ``worst.needed_db`` and ``worst.hint``
#: of the dense grid, and ``controller.admissible_gain``.  Families with measured members
#: (FRD) add, within version 4, ``measured[]`` and ``member`` on worst points and stability records.


def json_clean(x: Any) -> Any:
    """``x`` with non-finite floats as None (JSON has no inf/NaN), tuples as lists."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: json_clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_clean(v) for v in x]
    return x


@dataclass(frozen=True)
class UnstablePlant:
    """One plant whose closed loop is not stable."""

    parameters: dict
    max_pole_real: float
    max_pole_abs: float | None = None   # sampled-data loops: largest |z|
    member: str | None = None           # a measured member (FRD): its name (it has no parameters)

    def to_dict(self) -> dict:
        d: dict = {"parameters": dict(self.parameters), "max_pole_real": self.max_pole_real}
        if self.max_pole_abs is not None:
            d["max_pole_abs"] = self.max_pole_abs
        if self.member is not None:
            d["member"] = self.member
        return d


@dataclass(frozen=True)
class PlantStability:
    """How closed-loop stability of one plant was established.

    ``how`` is the method's short name (``exact root count``, ``Nyquist``,
    ``eigenvalues``, ``not decided`` ...), ``detail`` its evidence (``Z = P + N_cw =
    0 + 0``, ``max |z| = 0.98``); ``max_pole_real`` the rightmost closed-loop
    pole's real part (1/s) where it was computed.
    """

    parameters: dict
    stable: bool
    how: str
    detail: str
    max_pole_real: float
    member: str | None = None           # a measured member (FRD): its name

    def to_dict(self) -> dict:
        d = {"parameters": dict(self.parameters), "stable": self.stable, "how": self.how,
             "detail": self.detail, "max_pole_real": self.max_pole_real}
        if self.member is not None:
            d["member"] = self.member
        return json_clean(d)


@dataclass(frozen=True)
class Stability:
    """Closed-loop stability of every plant of the set (``plants``: one record per plant, how it was decided)."""

    passed: bool
    nominal_stable: bool
    unstable_plants: tuple[UnstablePlant, ...]
    n_plants: int
    max_pole_real: float
    method: str
    max_pole_abs: float | None = None
    plants: tuple[PlantStability, ...] = ()

    def to_dict(self) -> dict:
        d: dict = {"passed": self.passed, "nominal_stable": self.nominal_stable,
                   "unstable_plants": [u.to_dict() for u in self.unstable_plants], "n_plants": self.n_plants,
                   "max_pole_real": self.max_pole_real, "method": self.method}
        if self.max_pole_abs is not None:
            d["max_pole_abs"] = self.max_pole_abs
        d["per_plant"] = [p.to_dict() for p in self.plants]
        return d


@dataclass(frozen=True)
class FrequencyMargin:
    """One spec at one design frequency: margin of ``|L0|`` to the nearest forbidden edge."""

    omega: float
    applies: bool
    margin_db: float | None     # None: the spec does not apply here; inf: nothing forbidden
    passed: bool
    needed_db: float | None = None      # signed change of |L0| (dB) to the nearest allowed magnitude; 0 = allowed
    other_db: float | None = None       # the change in the other direction, if any
    allowed_db: tuple[tuple[float, float], ...] = ()   # allowed |L0| intervals (dB) at the loop's phase

    def to_dict(self) -> dict:
        return {"omega": self.omega, "applies": self.applies, "margin_db": self.margin_db, "passed": self.passed,
                "needed_db": self.needed_db, "other_db": self.other_db,
                "allowed_db": [list(iv) for iv in self.allowed_db]}


@dataclass(frozen=True)
class WorstPoint:
    """The dense-grid worst case of one spec over every plant."""

    value: float
    limit: float
    margin_db: float
    omega: float
    parameters: dict
    kind: str
    needed_db: float | None = None     # change of |L0| (or |F|, see hint) at omega meeting the spec for every plant
    hint: str | None = None            # the same in words ("raise |L0| by 1.20 dB at 17.35 rad/s")
    member: str | None = None          # the worst plant is this explicit member (an FRD file, ``system[2]``)

    def to_dict(self) -> dict:
        d = {"value": self.value, "limit": self.limit, "margin_db": self.margin_db, "omega": self.omega,
             "parameters": dict(self.parameters), "kind": self.kind, "needed_db": self.needed_db,
             "hint": self.hint}
        if self.member is not None:
            d["member"] = self.member
        return d

    @property
    def where(self) -> str:
        """The worst plant in words: its parameter values, or the measured member's name."""
        if self.member is not None:
            return self.member
        return ", ".join(f"{k}={v:.6g}" for k, v in self.parameters.items())


@dataclass(frozen=True)
class Spread:
    """Tracking: ``max|T| / min|T|`` against ``|TU| / |TL|`` on the dense grid."""

    value: float
    limit: float
    margin_db: float
    omega: float
    passed: bool

    def to_dict(self) -> dict:
        return {"value": self.value, "limit": self.limit, "margin_db": self.margin_db, "omega": self.omega,
                "passed": self.passed}


@dataclass(frozen=True)
class WholeAxis:
    """One spec decided beyond the dense grid: on the whole axis (tracking: on its band).

    ``certified`` False means the certificate could not decide (the spec is
    then judged on the dense grid only, and the evidence says so); ``passed``
    is the certificate's verdict (met, or met with equality within
    :data:`qft.check.EQUALITY_TOL_DB`).
    """

    passed: bool
    certified: bool
    equality: bool
    margin_db: float
    omega: float
    parameters: dict
    span: tuple[float, float]
    method: str

    def to_dict(self) -> dict:
        return {"passed": self.passed, "certified": self.certified, "equality": self.equality,
                "margin_db": self.margin_db, "omega": self.omega, "parameters": dict(self.parameters),
                "span": list(self.span), "method": self.method}


@dataclass(frozen=True)
class SpecResult:
    """Everything the checker found for one spec."""

    type: str
    label: str
    design_frequencies: tuple[FrequencyMargin, ...]
    bounds_passed: bool
    worst: WorstPoint
    dense_passed: bool
    spread: Spread | None = None
    prefilter_used: bool | None = None
    whole_axis: WholeAxis | None = None

    @property
    def whole_axis_passed(self) -> bool:
        """The whole-axis certificate does not refute the spec (True when there is none or it is undecided)."""
        return self.whole_axis is None or not self.whole_axis.certified or self.whole_axis.passed

    @property
    def passed(self) -> bool:
        return self.bounds_passed and self.dense_passed and self.whole_axis_passed

    @property
    def smallest_design_margin_db(self) -> float | None:
        vals = [r.margin_db for r in self.design_frequencies if r.margin_db is not None]
        return min(vals) if vals else None

    def to_dict(self) -> dict:
        d: dict = {"type": self.type, "label": self.label,
                   "design_frequencies": [r.to_dict() for r in self.design_frequencies],
                   "bounds_passed": self.bounds_passed}
        if self.spread is not None:
            d["spread"] = self.spread.to_dict()
            d["prefilter_used"] = self.prefilter_used
        d.update({"worst": self.worst.to_dict(), "dense_passed": self.dense_passed,
                  "whole_axis": None if self.whole_axis is None else self.whole_axis.to_dict(),
                  "passed": self.passed})
        return d


@dataclass(frozen=True)
class DesignFrequencyRow:
    """The nominal loop at one design frequency against every spec together."""

    omega: float
    mag_db: float
    phase_deg: float
    margin_db: float
    passed: bool
    needed_db: float | None = None      # every spec together: the signed change of |L0| (dB); 0 = allowed
    other_db: float | None = None
    allowed_db: tuple[tuple[float, float], ...] = ()

    def to_dict(self) -> dict:
        return {"omega": self.omega, "mag_db": self.mag_db, "phase_deg": self.phase_deg,
                "margin_db": self.margin_db, "passed": self.passed, "needed_db": self.needed_db,
                "other_db": self.other_db, "allowed_db": [list(iv) for iv in self.allowed_db]}


@dataclass(frozen=True)
class DenseGrid:
    """The dense grid the closed loops were evaluated on."""

    points: int
    omega_min: float
    omega_max: float
    refined: str = "3 rounds around the 8 highest peaks"
    tracking_span: str = "tracking is checked over the span of its design frequencies"

    def to_dict(self) -> dict:
        return {"points": self.points, "omega_min": self.omega_min, "omega_max": self.omega_max,
                "refined": self.refined, "tracking_span": self.tracking_span}


@dataclass(frozen=True)
class Evidence:
    """What a verdict rests on: the frequency span, tail argument, stability method, parameter coverage."""

    frequency: str            # how the frequency axis was covered
    omega_min: float          # rad/s; 0 for the whole axis
    omega_max: float          # rad/s; inf for the whole axis
    whole_axis: bool          # every spec decided on (0, inf) (tracking: on its band), not on a grid
    tail: str | None          # the argument that closes the span at its ends, if any
    stability: str            # how closed-loop stability was established
    parameters: str           # the plant set covered: the grid, or the continuous box
    box_certified: bool       # proved for every plant of the continuous parameter box

    def to_dict(self) -> dict:
        return {"frequency": self.frequency, "omega_min": self.omega_min, "omega_max": self.omega_max,
                "whole_axis": self.whole_axis, "tail": self.tail, "stability": self.stability,
                "parameters": self.parameters, "box_certified": self.box_certified}

    def line(self) -> str:
        where = "the whole frequency axis" if self.whole_axis else \
            f"the frequency span {self.omega_min:g} to {self.omega_max:g} rad/s"
        who = "every plant of the parameter box" if self.box_certified else self.parameters
        return f"evidence: judged on {where} ({self.frequency}) for {who}; stability: {self.stability}"


_LONG_NUMBER = re.compile(r"(?<![\w.])\d+\.\d{7,}(?:[eE][+-]?\d+)?")


def round_numbers(text: str, digits: int = 6) -> str:
    """``text`` with long decimal numbers rounded to ``digits`` significant digits (for reading, not for files).

    >>> round_numbers("0.08548997428562037*s + 1.0")
    '0.08549*s + 1.0'
    """
    return _LONG_NUMBER.sub(lambda m: f"{float(m.group()):.{digits}g}", text)


def _gain_db(gain: float) -> str:
    return f"{20 * math.log10(abs(gain)):.2f}" if gain else "-inf"


def _fmt(m: float | None) -> str:
    return "none" if m is None or m == math.inf else f"{m:+.2f}"


def direction_text(needed: float | None, other: float | None = None, what: str = "|L0|") -> str:
    """``"raise |L0| by 3.61 dB (or lower it by 8.20 dB)"``, ``"allowed"`` (``needed_db`` 0), or "no ... allowed".

    >>> direction_text(-4.357, 8.02)
    'lower |L0| by 4.36 dB (or raise it by 8.02 dB)'
    """
    if needed is None:
        return f"no {what} is allowed at this phase (change the phase)"
    if needed == 0.0:
        return "allowed"
    text = f"{'raise' if needed > 0 else 'lower'} {what} by {abs(needed):.2f} dB"
    if other is not None:
        text += f" (or {'raise' if other > 0 else 'lower'} it by {abs(other):.2f} dB)"
    return text


@dataclass(frozen=True)
class MeasuredNote:
    """What a verdict says about one measured member (FRD): where it holds and on what stability basis.

    ``stability`` is ``checked`` (a Nyquist count on the data under the stated
    assumptions), ``assumed`` (no unstable-pole count given: assumed, not
    checked) or ``not decided`` (the count's assumptions do not hold on the data).
    """

    name: str
    omega_min: float
    omega_max: float
    n_points: int
    stability: str
    stability_detail: str
    assumptions: tuple[str, ...] = ()
    low_coherence: tuple[tuple[float, float], ...] = ()     # (design omega rad/s, coherence) below the threshold

    def to_dict(self) -> dict:
        return {"name": self.name, "omega_min": self.omega_min, "omega_max": self.omega_max,
                "n_points": self.n_points,
                "verdict_holds": f"at the {self.n_points} measured frequencies {self.omega_min:g} to "
                                 f"{self.omega_max:g} rad/s only",
                "stability": self.stability, "stability_detail": self.stability_detail,
                "assumptions": list(self.assumptions), "low_coherence": [list(x) for x in self.low_coherence]}

    def lines(self) -> list[str]:
        out = [f"   {self.name}: the verdict holds at its {self.n_points} measured frequencies "
               f"({self.omega_min:g} to {self.omega_max:g} rad/s) only; stability {self.stability} "
               f"({self.stability_detail})"]
        out += [f"      assumption: {a}" for a in self.assumptions]
        return out


@dataclass(frozen=True)
class Report:
    """The checker's verdict on one loop; :meth:`to_dict` gives the JSON report."""

    passed: bool
    specs: tuple[SpecResult, ...]
    stability: Stability
    design_frequencies: tuple[DesignFrequencyRow, ...]
    dense: DenseGrid
    controller: str
    prefilter: str | None
    loop_kind: str = "continuous"
    warnings: tuple[str, ...] = field(default_factory=tuple)
    hf_gain: float | None = None
    relative_degree: int | None = None
    evidence: Evidence | None = None
    admissible_gain: Any = None        # a qft.guidance.GainSet (kept untyped here: this module computes nothing)
    measured: tuple[MeasuredNote, ...] = ()   # one note per measured member (FRD) of the family

    def spec(self, label: str) -> SpecResult:
        """The result of the spec labelled ``label`` (``tracking``, ``stability#2`` ...)."""
        for s in self.specs:
            if s.label == label:
                return s
        raise KeyError(label)

    @property
    def smallest_design_margin_db(self) -> float:
        vals = [d.margin_db for d in self.design_frequencies]
        return min(vals) if vals else math.inf

    def to_dict(self) -> dict:
        return json_clean({
            "report_version": REPORT_VERSION,
            "passed": self.passed,
            "loop": {"kind": self.loop_kind},
            "controller": {"expression": self.controller, "hf_gain": self.hf_gain,
                           "hf_gain_db": None if not self.hf_gain else 20 * math.log10(abs(self.hf_gain)),
                           "relative_degree": self.relative_degree,
                           "admissible_gain": None if self.admissible_gain is None or
                           self.admissible_gain.intervals is None else
                           [list(iv) for iv in self.admissible_gain.intervals],
                           "admissible_gain_reason": None if self.admissible_gain is None else
                           self.admissible_gain.reason},
            "prefilter": None if self.prefilter is None else {"expression": self.prefilter},
            "specs": [s.to_dict() for s in self.specs],
            "stability": self.stability.to_dict(),
            "design_frequencies": [d.to_dict() for d in self.design_frequencies],
            "dense_grid": self.dense.to_dict(),
            "warnings": list(self.warnings),
            "evidence": None if self.evidence is None else self.evidence.to_dict(),
            **({"measured": [m.to_dict() for m in self.measured]} if self.measured else {}),
        })

    def to_text(self, final: bool = True) -> str:
        """The text report; ``final=False`` ends with ``frequency domain: ...`` (more checks follow, and one
        ``overall:`` line after them says the verdict)."""
        out = [f"controller: {round_numbers(self.controller)}"]
        if self.hf_gain is not None:
            out.append(f"            high-frequency gain lim s^{self.relative_degree} C(s) = {self.hf_gain:.6g}"
                       f" ({_gain_db(self.hf_gain)} dB), relative degree {self.relative_degree}")
        if self.prefilter:
            out.append(f"prefilter:  {round_numbers(self.prefilter)}")
        out.append("")
        out.append("1. nominal loop at the design frequencies (margin to the nearest forbidden edge, dB)")
        head = "   omega rad/s  |L0| dB  phase deg  " + "  ".join(f"{s.label:>18}" for s in self.specs)
        out.append(head + "   all")
        for k, row in enumerate(self.design_frequencies):
            cells = []
            for s in self.specs:
                r = s.design_frequencies[k]
                cells.append(f"{'-':>18}" if r.margin_db is None and not r.applies else f"{_fmt(r.margin_db):>18}")
            out.append(f"   {row.omega:>11g}  {row.mag_db:>7.2f}  {row.phase_deg:>9.2f}  "
                       + "  ".join(cells) + f"   {_fmt(row.margin_db)} {'ok' if row.passed else 'FAIL'}")
        out += self.guidance_lines()
        out.append("")
        d = self.dense
        if d.refined.startswith("none: each measured member"):
            out.append(f"2. every measured member at its measured frequencies ({d.points} points, {d.omega_min:g} "
                       f"to {d.omega_max:g} rad/s)")
        else:
            out.append(f"2. every plant on a dense grid ({d.points} points, {d.omega_min:g} to "
                       f"{d.omega_max:g} rad/s, refined at peaks)")
        for s in self.specs:
            w = s.worst
            where = w.where
            out.append(f"   {s.label:<20} {'ok  ' if s.dense_passed else 'FAIL'} worst {w.value:.4g}"
                       f" vs limit {w.limit:.4g} (margin {w.margin_db:+.2f} dB) at omega="
                       f"{w.omega:.4g} rad/s [{where}] ({w.kind})")
            if not s.dense_passed and w.hint:
                out.append(f"   {'':<20}      to meet it there: {w.hint}")
            if s.spread is not None and s.prefilter_used:
                out.append(f"   {'':<20}      spread max|T|/min|T| margin {s.spread.margin_db:+.2f} dB at "
                           f"omega={s.spread.omega:.4g} rad/s")
            a = s.whole_axis
            if a is not None:
                span = "whole axis" if a.span[0] == 0 and a.span[1] == math.inf else \
                    f"band {a.span[0]:g} to {a.span[1]:g} rad/s"
                if not a.certified:
                    out.append(f"   {'':<20} -    {span}: not certified ({a.method})")
                else:
                    where = ", ".join(f"{k}={v:.6g}" for k, v in a.parameters.items())
                    verdict = ("met with equality" if a.equality and a.passed else "ok  " if a.passed else "FAIL")
                    out.append(f"   {'':<20} {verdict} {span}: worst margin {a.margin_db:+.2f} dB at omega="
                               f"{a.omega:.4g} rad/s [{where}] ({a.method})")
        out.append("")
        st = self.stability
        out.append(f"3. closed-loop stability of all {st.n_plants} plants: "
                   + ("ok" if st.passed else f"FAIL ({len(st.unstable_plants)} unstable)")
                   + f"; nominal {'stable' if st.nominal_stable else 'UNSTABLE'}; "
                   f"largest pole real part {st.max_pole_real:.4g} ({st.method})")
        for u in st.unstable_plants[:10]:
            out.append(f"   unstable: measured {u.member}" if u.member is not None else
                       f"   unstable: {u.parameters} max Re(pole) = {u.max_pole_real:.4g}")
        if self.measured:
            out.append("measured members (FRD):")
            for m in self.measured:
                out += m.lines()
        for text in self.warnings:
            out.append(f"warning: {text}")
        if self.evidence is not None:
            out.append(self.evidence.line())
        out.append("")
        out.append(("verdict: " if final else "frequency domain: ")
                   + ("PASS" if self.passed else "FAIL: " + "; ".join(self.failures())))
        return "\n".join(out)

    def guidance_lines(self) -> list[str]:
        """What to change at the design frequencies, and the admissible gain factors on this controller."""
        out = []
        for k, row in enumerate(self.design_frequencies):
            if row.passed:
                continue
            what = [f"all specs: {direction_text(row.needed_db, row.other_db)}"]
            for s in self.specs:
                r = s.design_frequencies[k]
                if r.applies and not r.passed:
                    what.append(f"{s.label}: {direction_text(r.needed_db, r.other_db)}")
            out.append(f"   at {row.omega:g} rad/s " + "; ".join(what))
        if self.admissible_gain is not None:
            out.append("   " + self.admissible_gain.text())
        return out

    def failures(self) -> list[str]:
        """One line per failed item (empty when the design passes)."""
        fails = []
        for s in self.specs:
            bad = [d for d in s.design_frequencies if d.applies and not d.passed]
            if bad:
                at = ", ".join(f"{d.omega:g}" for d in bad)
                fails.append(f"{s.label} bounds at omega = {at}")
            if not s.dense_passed:
                fails.append(f"{s.label} dense grid by {-s.worst.margin_db:.2f} dB at {s.worst.omega:.4g} rad/s")
            if not s.whole_axis_passed and s.whole_axis is not None:
                fails.append(f"{s.label} beyond the grid by {-s.whole_axis.margin_db:.2f} dB at "
                             f"{s.whole_axis.omega:.4g} rad/s")
        if not self.stability.passed:
            fails.append(f"{len(self.stability.unstable_plants)} unstable plants")
        fails += [w[len("FAIL: "):] for w in self.warnings if w.startswith("FAIL: ")]
        return fails
