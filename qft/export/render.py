"""Renderers of the exported files: C header, ArduPilot .param, PX4 QGroundControl .params."""

from __future__ import annotations

import datetime as _dt
import os
import re

__all__ = ["c_header", "ardupilot_param_text", "px4_params_text", "export_date", "slug"]


def slug(text):
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_").lower() or "qft"


def _fmt(x):
    return f"{x:.9g}"


def _cf(x):
    """A C float literal (always with a decimal point or exponent)."""
    t = f"{float(x):.9g}"
    if not any(ch in t for ch in ".en"):
        t += ".0"
    return t + "f"


def export_date():
    """UTC date of the export; ``SOURCE_DATE_EPOCH`` makes it reproducible."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    when = (_dt.datetime.fromtimestamp(int(epoch), _dt.timezone.utc) if epoch and epoch.isdigit()
            else _dt.datetime.now(_dt.timezone.utc))
    return when.strftime("%Y-%m-%dT%H:%M:%SZ")


def c_header(name, title, fs_hz, controller, prefilter, torque_limit_nm, test_in, test_out, test_pf_out=None):
    """Text of a C header with the SOS of the controller (and prefilter) and a test vector."""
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
               f"static const float qft_{low}_{tag}_sos[{n}][5] = {{"]
        for row in d.sos:
            out.append("    {" + ", ".join(_cf(row[k]) for k in (0, 1, 2, 4, 5)) + "},")
        out.append("};")
        out.append(f"/* {tag} for CMSIS-DSP arm_biquad_cascade_df2T_f32: {{b0, b1, b2, -a1, -a2}} per stage */")
        out.append(f"static const float qft_{low}_{tag}_cmsis[{5 * n}] = {{")
        for row in d.sos:
            out.append("    " + ", ".join(_cf(v) for v in (row[0], row[1], row[2], -row[4], -row[5])) + ",")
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
    lines += ["", "/* One step of a DF2T cascade; state holds 2 floats per stage, zeroed at start. */",
              f"static inline float qft_{low}_sos_step(const float (*sos)[5], float *state, int stages, float x)",
              "{", "    for (int i = 0; i < stages; ++i) {",
              "        const float *c = sos[i];", "        float *s = state + 2 * i;",
              "        float y = c[0] * x + s[0];", "        s[0] = c[1] * x - c[3] * y + s[1];",
              "        s[1] = c[2] * x - c[4] * y;", "        x = y;", "    }", "    return x;", "}", "",
              f"#endif /* QFT_{up}_H */", ""]
    return "\n".join(lines)


def ardupilot_param_text(name, params, notes):
    lines = [f"# {name}: ArduPilot parameters exported by qft", *[f"# {n}" for n in notes]]
    lines += [f"{k},{_fmt(v)}" for k, v in params]
    return "\n".join(lines) + "\n"


def px4_params_text(name, params, notes):
    lines = [f"# Onboard parameters for Vehicle 1 ({name}, exported by qft)", *[f"# {n}" for n in notes],
             "#", "# Vehicle-Id Component-Id Name Value Type"]
    lines += [f"1\t1\t{k}\t{v:.9g}\t9" for k, v in params]
    return "\n".join(lines) + "\n"
