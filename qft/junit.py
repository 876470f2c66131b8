"""A check report as JUnit XML, for CI systems that display test results (``qft check --junit FILE``).

One ``<testsuite>`` per spec file; one ``<testcase>`` per spec and check section:

- ``<label>: design frequencies``: the exact bounds at every design frequency
  the spec applies at (the failing frequencies and the needed dB in the message);
- ``<label>: dense grid``: every plant on the dense grid (the worst point: value,
  limit, margin, omega, plant);
- ``<label>: beyond the grid``: the whole-axis certificate (or the band for
  tracking); ``<skipped>`` when the loop form has no certificate;
- ``closed-loop stability``: every plant (the unstable ones named);
- ``time domain`` and ``parameter box certificate`` when they ran.

A failing section is a ``<failure>`` whose ``message`` gives the worst point;
``<system-out>`` holds the report's evidence line.  Written with
:mod:`xml.etree.ElementTree` (escaping included); the XML follows the common
JUnit schema (testsuites/testsuite/testcase with failure/skipped).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

__all__ = ["junit_xml"]


def _case(suite, classname: str, name: str, failure: str | None = None, skipped: str | None = None,
          seconds: float = 0.0):
    case = ET.SubElement(suite, "testcase", {"classname": classname, "name": name, "time": f"{seconds:.3f}"})
    if failure is not None:
        f = ET.SubElement(case, "failure", {"message": failure, "type": "SpecFailure"})
        f.text = failure
    elif skipped is not None:
        ET.SubElement(case, "skipped", {"message": skipped})
    return case


def _params(d: dict) -> str:
    return ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in d.items())


def junit_xml(report, spec_name: str, suite_name: str = "qft check", time_validation: Any = None,
              certificate: Any = None, elapsed_s: float = 0.0) -> str:
    """The JUnit XML text of a :class:`qft.report.Report` (and the optional time validation and box certificate).

    Example
    -------
    >>> import qft
    >>> from qft.check import check_design
    >>> problem, design = qft.load("specs/pitch.yaml")
    >>> text = junit_xml(check_design(problem, design.loop(), 200), "pitch.yaml")
    >>> 'failures="' in text and "stability: dense grid" in text
    True
    """
    root = ET.Element("testsuites", {"name": suite_name})
    suite = ET.SubElement(root, "testsuite", {"name": spec_name})
    cls = spec_name
    for s in report.specs:
        bad = [r for r in s.design_frequencies if r.applies and not r.passed]
        msg = None
        if bad:
            worst = min(bad, key=lambda r: r.margin_db if r.margin_db is not None else -math.inf)
            msg = (f"{s.label}: bounds violated at omega = {', '.join(f'{r.omega:g}' for r in bad)} rad/s; "
                   f"worst {worst.margin_db:+.2f} dB at {worst.omega:g} rad/s"
                   + (f" (needed {worst.needed_db:+.2f} dB of |L0|)" if getattr(worst, "needed_db", None) is not None
                      else ""))
        _case(suite, cls, f"{s.label}: design frequencies", msg)
        w = s.worst
        msg = None
        if not s.dense_passed:
            msg = (f"{s.label}: worst {w.value:.4g} vs limit {w.limit:.4g} (margin {w.margin_db:+.2f} dB) at "
                   f"omega = {w.omega:.4g} rad/s for [{w.where}]")
        _case(suite, cls, f"{s.label}: dense grid", msg)
        wa = s.whole_axis
        if wa is None or not wa.certified:
            _case(suite, cls, f"{s.label}: beyond the grid", skipped=(wa.method if wa is not None else
                                                                     "no certificate for this loop form"))
        else:
            msg = None if wa.passed else (f"{s.label}: {wa.margin_db:+.2f} dB at omega = {wa.omega:.4g} rad/s for "
                                          f"[{_params(wa.parameters)}] ({wa.method})")
            _case(suite, cls, f"{s.label}: beyond the grid", msg)
    st = report.stability
    msg = None
    if not st.passed:
        names = "; ".join(f"[{getattr(u, 'member', None) or _params(u.parameters)}]" for u in st.unstable_plants[:5])
        msg = (f"{len(st.unstable_plants)} of {st.n_plants} plants unstable ({st.method}): {names}"
               + (" ..." if len(st.unstable_plants) > 5 else ""))
    _case(suite, cls, "closed-loop stability", msg)
    if time_validation is not None:
        _case(suite, cls, "time domain", None if time_validation.passed else "; ".join(time_validation.lines()))
    if certificate is not None:
        _case(suite, cls, "parameter box certificate", None if certificate.proved else "; ".join(certificate.lines()))
    cases = suite.findall("testcase")
    suite.set("tests", str(len(cases)))
    suite.set("failures", str(sum(1 for c in cases if c.find("failure") is not None)))
    suite.set("skipped", str(sum(1 for c in cases if c.find("skipped") is not None)))
    suite.set("errors", "0")
    suite.set("time", f"{elapsed_s:.3f}")
    out = ET.SubElement(suite, "system-out")
    out.text = report.evidence.line() if report.evidence is not None else ""
    for k in ("tests", "failures", "skipped", "errors", "time"):
        root.set(k, suite.get(k, "0"))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
