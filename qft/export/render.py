"""Renderers of the exported files: C header, ArduPilot .param, PX4 QGroundControl .params."""

from __future__ import annotations

import datetime as _dt
import os
import re
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy as np

    from .discretize import Discrete

__all__ = ["c_header", "ardupilot_param_text", "px4_params_text", "export_date", "slug"]


def slug(text: str) -> str:
    """``text`` as a lower-case identifier: runs of other characters become ``_``.

    Parameters
    ----------
    text : str
        Any name (a spec name).

    Returns
    -------
    str
        Letters, digits and ``_`` only, no leading or trailing ``_``;
        ``"qft"`` when nothing is left.

    Example
    -------
    >>> slug("Quadrotor pitch (eq. 20)")
    'quadrotor_pitch_eq_20'
    >>> slug("***")
    'qft'
    """
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_").lower() or "qft"


def _fmt(x):
    return f"{x:.9g}"


def _cf(x):
    """A C float literal (always with a decimal point or exponent)."""
    t = f"{float(x):.9g}"
    if not any(ch in t for ch in ".en"):
        t += ".0"
    return t + "f"


def _cd(x):
    """A C double literal (17 significant digits, always with a decimal point or exponent)."""
    t = f"{float(x):.17g}"
    if not any(ch in t for ch in ".en"):
        t += ".0"
    return t


def export_date() -> str:
    """UTC date of the export; ``SOURCE_DATE_EPOCH`` makes it reproducible.

    Returns
    -------
    str
        ISO 8601 UTC time ``YYYY-MM-DDTHH:MM:SSZ``: of ``SOURCE_DATE_EPOCH``
        (seconds since 1970, when set to digits), else now.

    Example
    -------
    >>> import os
    >>> saved = os.environ.get("SOURCE_DATE_EPOCH")
    >>> os.environ["SOURCE_DATE_EPOCH"] = "86400"
    >>> export_date()
    '1970-01-02T00:00:00Z'
    >>> if saved is None:
    ...     del os.environ["SOURCE_DATE_EPOCH"]
    ... else:
    ...     os.environ["SOURCE_DATE_EPOCH"] = saved
    """
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    when = (_dt.datetime.fromtimestamp(int(epoch), _dt.timezone.utc) if epoch and epoch.isdigit()
            else _dt.datetime.now(_dt.timezone.utc))
    return when.strftime("%Y-%m-%dT%H:%M:%SZ")


def c_header(name: str, title: str, fs_hz: float, controller: Discrete, prefilter: Discrete | None,
             torque_limit_nm: float | None, test_in: Sequence[float] | np.ndarray,
             test_out: Sequence[float] | np.ndarray, test_pf_out: Sequence[float] | np.ndarray | None = None,
             ctype: str = "float") -> str:
    """Text of a C header with the SOS of the controller (and prefilter) and a test vector.

    Parameters
    ----------
    name : str
        Base of the macro and array names (through :func:`slug`).
    title : str
        The design's name, in the header comment.
    fs_hz : float
        Loop rate in Hz (``QFT_<NAME>_RATE_HZ``).
    controller : qft.export.discretize.Discrete
        The discrete controller: input angle error in rad, output torque in N m.
    prefilter : qft.export.discretize.Discrete or None
        The discrete prefilter, on the reference.
    torque_limit_nm : float or None
        Full-scale torque in N m (``U_MAX``/``U_MIN`` macros), None for none.
    test_in, test_out : sequence of float
        Test input (rad) and the expected controller output (N m).
    test_pf_out : sequence of float, optional
        The expected prefilter output for ``test_in``.
    ctype : str
        ``"float"`` (default) or ``"double"``: the type of the coefficients, states and step function
        (double where float32 sections are too ill-conditioned to keep the verdict; CMSIS-DSP's
        ``arm_biquad_cascade_df2T_f64`` runs them).

    Returns
    -------
    str
        The header: SOS arrays (DF2T rows ``b0 b1 b2 a1 a2`` and CMSIS-DSP
        rows ``b0 b1 b2 -a1 -a2``), the test vectors as ``float`` literals
        and an inline step function.

    Example
    -------
    >>> import numpy as np
    >>> from qft.export.discretize import Discrete
    >>> gain = Discrete(np.array([2.0]), np.array([1.0]), np.array([[2.0, 0, 0, 1, 0, 0]]), 0.0025)
    >>> text = c_header("pitch", "pitch", 400.0, gain, None, None, [0.1], [0.2])
    >>> "#define QFT_PITCH_RATE_HZ 400.0f" in text, "{2.0f, 0.0f, 0.0f, 0.0f, 0.0f}," in text
    (True, True)
    """
    if ctype not in ("float", "double"):
        raise ValueError(f"ctype: expected float or double, got {ctype!r}")
    lit = _cf if ctype == "float" else _cd
    up = slug(name).upper()
    low = slug(name)
    lines = [f"/* {title}: discrete QFT controller exported by qft. Generated file: do not edit. */",
             f"#ifndef QFT_{up}_H", f"#define QFT_{up}_H", "",
             f"#define QFT_{up}_RATE_HZ {_cf(fs_hz)}",
             "/* Controller: input pitch/roll error e = F(r) - y (rad), output torque (N m). */",
             f"#define QFT_{up}_C_STAGES {controller.sos.shape[0]}",
             f"#define QFT_{up}_C_STATE_LEN {2 * controller.sos.shape[0]}"]
    if torque_limit_nm is not None:
        lines += [f"#define QFT_{up}_U_MAX {_cf(torque_limit_nm)}",
                  f"#define QFT_{up}_U_MIN (-{_cf(torque_limit_nm)})"]
    lines.append("")

    def arrays(tag, d):
        n = d.sos.shape[0]
        out = [f"/* {tag}: {n} sections, direct form II transposed; rows b0 b1 b2 a1 a2 with",
               " * y = b0 x + s1; s1 = b1 x - a1 y + s2; s2 = b2 x - a2 y  (scipy sign convention) */",
               f"static const {ctype} qft_{low}_{tag}_sos[{n}][5] = {{"]
        for row in d.sos:
            out.append("    {" + ", ".join(lit(row[k]) for k in (0, 1, 2, 4, 5)) + "},")
        out.append("};")
        fn = "arm_biquad_cascade_df2T_f32" if ctype == "float" else "arm_biquad_cascade_df2T_f64"
        out.append(f"/* {tag} for CMSIS-DSP {fn}: {{b0, b1, b2, -a1, -a2}} per stage */")
        out.append(f"static const {ctype} qft_{low}_{tag}_cmsis[{5 * n}] = {{")
        for row in d.sos:
            out.append("    " + ", ".join(lit(v) for v in (row[0], row[1], row[2], -row[4], -row[5])) + ",")
        out.append("};")
        return out

    lines += arrays("c", controller)
    if prefilter is not None:
        lines += ["", "/* Prefilter F: applied to the reference r before the error is formed. */",
                  f"#define QFT_{up}_F_STAGES {prefilter.sos.shape[0]}"]
        lines += arrays("f", prefilter)
    lines += ["", "/* Test vector: input and expected controller output (scipy sosfilt, zero initial state). */",
              f"#define QFT_{up}_TEST_LEN {len(test_in)}",
              f"static const float qft_{low}_test_in[{len(test_in)}] = {{"]
    lines += ["    " + ", ".join(_cf(x) for x in test_in[k:k + 6]) + "," for k in range(0, len(test_in), 6)]
    lines += ["};", f"static const float qft_{low}_test_out[{len(test_out)}] = {{"]
    lines += ["    " + ", ".join(_cf(x) for x in test_out[k:k + 6]) + "," for k in range(0, len(test_out), 6)]
    lines.append("};")
    if test_pf_out is not None:
        lines += [f"static const float qft_{low}_test_f_out[{len(test_pf_out)}] = {{"]
        lines += ["    " + ", ".join(_cf(x) for x in test_pf_out[k:k + 6]) + ","
                  for k in range(0, len(test_pf_out), 6)]
        lines.append("};")
    T = ctype
    lines += ["", f"/* One step of a DF2T cascade; state holds 2 {T}s per stage, zeroed at start. */",
              f"static inline {T} qft_{low}_sos_step(const {T} (*sos)[5], {T} *state, int stages, {T} x)",
              "{", "    for (int i = 0; i < stages; ++i) {",
              f"        const {T} *c = sos[i];", f"        {T} *s = state + 2 * i;",
              f"        {T} y = c[0] * x + s[0];", "        s[0] = c[1] * x - c[3] * y + s[1];",
              "        s[1] = c[2] * x - c[4] * y;", "        x = y;", "    }", "    return x;", "}", ""]
    if torque_limit_nm is not None:
        lines += ["/* One controller step, the torque limited to [U_MIN, U_MAX], with anti-windup by conditional",
                  " * integration: while the computed torque is beyond a limit, the states keep their previous",
                  " * values, so the integrator cannot wind up past the limit. */",
                  f"static inline {T} qft_{low}_control_step({T} *state, {T} e)",
                  "{", f"    {T} saved[QFT_{up}_C_STATE_LEN];",
                  f"    for (int i = 0; i < QFT_{up}_C_STATE_LEN; ++i) saved[i] = state[i];",
                  f"    {T} u = qft_{low}_sos_step(qft_{low}_c_sos, state, QFT_{up}_C_STAGES, e);",
                  f"    if (u > QFT_{up}_U_MAX || u < QFT_{up}_U_MIN) {{",
                  f"        for (int i = 0; i < QFT_{up}_C_STATE_LEN; ++i) state[i] = saved[i];",
                  f"        u = u > QFT_{up}_U_MAX ? QFT_{up}_U_MAX : QFT_{up}_U_MIN;", "    }",
                  "    return u;", "}", ""]
    lines += [f"#endif /* QFT_{up}_H */", ""]
    return "\n".join(lines)


def ardupilot_param_text(name: str, params: Sequence[tuple[str, float]], notes: Sequence[str]) -> str:
    """Text of an ArduPilot ``.param`` file: comment lines, then ``NAME,value``.

    Parameters
    ----------
    name : str
        The design's name, in the first comment.
    params : sequence of (str, float)
        Parameter names and values (the stack's units), written with 9
        significant digits.
    notes : sequence of str
        Comment lines.

    Returns
    -------
    str
        The file text, ending with a newline.

    Example
    -------
    >>> print(ardupilot_param_text("pitch", [("ATC_ANG_PIT_P", 6.0)], ["a note"]), end="")
    # pitch: ArduPilot parameters exported by qft
    # a note
    ATC_ANG_PIT_P,6
    """
    lines = [f"# {name}: ArduPilot parameters exported by qft", *[f"# {n}" for n in notes]]
    lines += [f"{k},{_fmt(v)}" for k, v in params]
    return "\n".join(lines) + "\n"


def px4_params_text(name: str, params: Sequence[tuple[str, float]], notes: Sequence[str], vehicle_id: int = 1,
                    int_params: Sequence[str] = ()) -> str:
    """Text of a PX4 QGroundControl ``.params`` file (component 1; type 9 = float, 6 = int32 for ``int_params``).

    Parameters
    ----------
    name : str
        The design's name, in the first comment.
    params : sequence of (str, float)
        Parameter names and values (the stack's units), written with 9
        significant digits.
    notes : sequence of str
        Comment lines.

    Returns
    -------
    str
        The file text: tab-separated ``1 1 NAME value 9`` rows, ending
        with a newline.

    Example
    -------
    >>> px4_params_text("pitch", [("MC_PITCH_P", 2.5)], []).splitlines()[-1].split()
    ['1', '1', 'MC_PITCH_P', '2.5', '9']
    """
    lines = [f"# Onboard parameters for Vehicle {vehicle_id} ({name}, exported by qft)", *[f"# {n}" for n in notes],
             "#", "# Vehicle-Id Component-Id Name Value Type"]
    lines += [f"{vehicle_id}\t1\t{k}\t{int(round(v))}\t6" if k in int_params else
              f"{vehicle_id}\t1\t{k}\t{v:.9g}\t9" for k, v in params]
    return "\n".join(lines) + "\n"
