"""``qft export`` of a stack design: the parameter file *is* the design, checked on the firmware loop it sets.

Files (nothing is written here; :func:`qft.export.run.run_export` dispatches):

- ``NAME.param`` (ArduPilot) or ``NAME.params`` (PX4, QGroundControl format,
  int32 parameters typed 6): every parameter the loop model depends on, for
  pitch and roll (roll takes the pitch design: the spec's plant is taken for
  both axes, as for a symmetric quad), yaw left at the stack's defaults;
- ``NAME_setpoint.h``: the extra setpoint prefilter (when the design has one)
  as float32 second-order sections at the loop rate, with its DC gain and
  tracking verdict re-checked after float32 quantization;
- ``NAME.qftexport.yaml`` / ``.json``: the record (release, parameters,
  assumptions, the firmware-loop check, the cost of feedback).

The cost of feedback: gyro noise of a stated density (ICM-42688-P datasheet
figure, 0.0028 deg/s/sqrt(Hz)) through the designed loop to the rate
controller's normalized output, RMS over the raw gyro band (the hybrid
model, aliasing ignored).
"""

from __future__ import annotations

import json
import math
import os
from typing import TYPE_CHECKING

import numpy as np

from ..check import check_design
from ..errors import ExportError
from ..report import json_clean
from .design import corridor_margin_db

if TYPE_CHECKING:
    from ..spec import Problem
    from .firmware import FirmwareLoop
    from .spec import StackSpec

__all__ = ["stack_export", "feedback_noise_rms", "GYRO_NOISE_DENSITY"]

#: gyro noise density in rad/s/sqrt(Hz) (ICM-42688-P: 0.0028 deg/s/sqrt(Hz))
GYRO_NOISE_DENSITY = math.radians(0.0028)

#: parameters PX4 stores as int32 (QGroundControl type 6)
_PX4_INT = ("IMU_GYRO_RATEMAX",)


def feedback_noise_rms(problem: Problem, loop: FirmwareLoop, density: float = GYRO_NOISE_DENSITY) -> float:
    """RMS of the normalized rate-controller output driven by white gyro noise (nominal plant).

    ``u = -(K_q G_q + K_a G_a) n / (1 + L)`` per unit of noise ``n`` on the
    sampled rate, integrated over ``(0, f_raw/2)`` with one-sided density
    ``density`` (rad/s/sqrt(Hz)).
    """
    f_n = 0.5 / loop.gyro.dt
    f = np.linspace(f_n * 1e-5, f_n * 0.999, 20000)
    w = 2 * math.pi * f
    _, _, kq, ka = loop.controller.channels(w)
    gq, ga = loop.gyro.responses(w)
    _, _, stale = loop.schedule()
    age = np.mean([np.exp(-1j * w * a) for a in stale], axis=0)
    L = loop.open_loop(problem.plant, w)[0]
    with np.errstate(all="ignore"):
        h = np.abs((kq * gq + ka * ga) * age / (1 + L))
    h = np.nan_to_num(h)
    return float(density * math.sqrt(np.trapezoid(h ** 2, f)))


def _axis_rows(stack: StackSpec) -> list[tuple[str, float]]:
    """Every parameter of the model for roll and for pitch (the design's values on both), globals once."""
    rows: dict[str, float] = {}
    for axis in ("roll", "pitch"):
        for name, value in stack.on_axis(axis).values.items():
            rows.setdefault(name, float(value))
    return list(rows.items())


def _setpoint_header(name: str, title: str, fs_hz: float, sos: np.ndarray, dc: float, ctype: str) -> str:
    ident = "".join(c if c.isalnum() else "_" for c in name).upper()
    if ctype == "float":
        rows = ",\n".join("    {" + ", ".join(f"{float(np.float32(x)):.9g}f" for x in row) + "}" for row in sos)
    else:
        rows = ",\n".join("    {" + ", ".join(f"{float(x):.17g}" for x in row) + "}" for row in sos)
    return f"""/* {title}: setpoint prefilter exported by qft (apply to the attitude setpoint, rad, at {fs_hz:g} Hz).
 * Second-order sections b0 b1 b2 a0 a1 a2 (a0 = 1), transposed direct form II, {ctype}.
 * DC gain with these coefficients: {dc:.12g}. */
#ifndef QFT_{ident}_SETPOINT_H
#define QFT_{ident}_SETPOINT_H
#define QFT_{ident}_SETPOINT_RATE_HZ {float(fs_hz)!r}f
#define QFT_{ident}_SETPOINT_NSEC {sos.shape[0]}
static const {ctype} qft_{name}_setpoint_sos[{sos.shape[0]}][6] = {{
{rows}
}};
typedef struct {{ {ctype} z[{sos.shape[0]}][2]; }} qft_{name}_setpoint_state;
static inline {ctype} qft_{name}_setpoint_step(qft_{name}_setpoint_state *s, {ctype} x)
{{
    for (int i = 0; i < QFT_{ident}_SETPOINT_NSEC; i++) {{
        const {ctype} *c = qft_{name}_setpoint_sos[i];
        {ctype} y = c[0] * x + s->z[i][0];
        s->z[i][0] = c[1] * x - c[4] * y + s->z[i][1];
        s->z[i][1] = c[2] * x - c[5] * y;
        x = y;
    }}
    return x;
}}
#endif
"""


def stack_export(problem: Problem, stack: StackSpec, fs_hz: float, targets, points: int, name: str,
                 vehicle_id: int = 1, source: str | None = None, version: str = "", date: str = ""):
    """``(files, data, passed, lines, loop, report)`` of a stack design (see the module docstring)."""
    from ..export.discretize import discretize
    from ..export.render import ardupilot_param_text, px4_params_text

    loop_rate = stack.loop_rate_hz
    if abs(fs_hz - loop_rate) > 1e-9 * loop_rate:
        raise ExportError(f"--rate {fs_hz:g} Hz: this design is the {stack.name} cascade at {loop_rate:g} Hz (its "
                          "loop-rate parameter); give --rate " + f"{loop_rate:g} or change the spec")
    other = {"ardupilot", "px4"} - {stack.name}
    bad = [t for t in targets if t in other]
    if bad:
        raise ExportError(f"--target {', '.join(bad)}: this design is the {stack.name} cascade; a {bad[0]} file "
                          f"needs a design of the {bad[0]} cascade (stack: name: {bad[0]})")
    if not isinstance(vehicle_id, int) or isinstance(vehicle_id, bool) or not 1 <= vehicle_id <= 255:
        raise ExportError(f"--vehicle-id: expected an integer in [1, 255], got {vehicle_id!r}")
    loop = stack.loop()
    report = check_design(problem, loop, points)
    rms = feedback_noise_rms(problem, loop)
    rows = _axis_rows(stack)
    notes = [f"Firmware: {stack.release}.",
             f"Designed for the {stack.axis} axis; the other axis gets the same values (the spec's plant taken for "
             "both, a symmetric quad); yaw is left at the stack's defaults.",
             "Every parameter below is one the qft loop model depends on; everything else stays at the stack's "
             "defaults (the model assumes them: notches off, no slew limiting, battery compensation off).",
             *[f"Assumption: {a}." for a in loop.assumptions[1:]],
             f"Firmware-loop check (qft check on this exact loop): {'PASS' if report.passed else 'FAIL'}"
             + "".join(f"; {s.label} {s.worst.margin_db:+.2f} dB" for s in report.specs) + ".",
             f"Cost of feedback: gyro noise {math.degrees(GYRO_NOISE_DENSITY):.4f} deg/s/sqrt(Hz) gives "
             f"{rms:.4g} RMS on the normalized {stack.axis} command ({100 * rms:.3g} % of full scale)."]
    if stack.setpoint_prefilter is not None:
        notes.append(f"Tracking needs the setpoint prefilter F(s) = {stack.setpoint_prefilter} on the attitude "
                     f"setpoint (the file {name}_setpoint.h): the stack has no parameter for it.")
    files: dict[str, str] = {}
    # the parameter file is written when its target is asked (qft export asks for it by default)
    if stack.name == "ardupilot" and "ardupilot" in targets:
        files[f"{name}.param"] = ardupilot_param_text(problem.name, rows, notes)
    elif stack.name == "px4" and "px4" in targets:
        files[f"{name}.params"] = px4_params_text(problem.name, rows, notes, vehicle_id, _PX4_INT)
    lines = [f"{stack.name} firmware loop at {loop_rate:g} Hz ({stack.release}): "
             f"{'PASS' if report.passed else 'FAIL'}" + "".join(f"; {s.label} {s.worst.margin_db:+.2f} dB"
                                                                for s in report.specs),
             f"  cost of feedback: {rms:.4g} RMS normalized {stack.axis} command from gyro noise "
             f"{math.degrees(GYRO_NOISE_DENSITY):.4f} deg/s/sqrt(Hz)"]
    setpoint = None
    passed = report.passed
    if stack.setpoint_prefilter is not None:
        d = discretize(stack.setpoint_prefilter, loop_rate, "tustin")
        from dataclasses import replace

        from scipy.signal import sosfreqz

        w = np.geomspace(problem.frequencies.min(), min(problem.frequencies.max(), 0.99 * math.pi * loop_rate), 400)
        q_loop = replace(loop, prefilter=None)
        L = q_loop.open_loop(problem.plant, w)
        t_abs = np.abs(L / (1 + L))
        base = np.abs(q_loop.prefilter_response(w))

        def verdict(sos):
            """DC gain, largest change from float64 (dB) and the tracking margin with these coefficients."""
            h = sosfreqz(sos, worN=w / loop_rate)[1]
            dc = float(np.real(sosfreqz(sos, worN=[0.0])[1][0]))
            return dc, h, corridor_margin_db(problem, (base * np.abs(h))[None, :] * t_abs, w)

        dc64, h64, m64 = verdict(d.sos)
        sos32 = d.sos.astype(np.float32).astype(float)
        dc32, h32, m32 = verdict(sos32)
        drift_db = float(np.max(np.abs(20 * np.log10(np.abs(h32) / np.abs(h64)))))
        # float32 where it keeps the verdict; else the sections are too ill-conditioned for float32
        # (poles and zeros near z = 1: a slow filter at a fast rate) and the header is double precision
        ok32 = m32 >= -1e-6
        ctype, sos_out, dc_out, m_out = ("float", sos32, dc32, m32) if ok32 else ("double", d.sos, dc64, m64)
        ok = m_out >= -1e-6
        passed = passed and ok
        setpoint = {"continuous": str(stack.setpoint_prefilter), "discrete": d.to_dict(), "c_type": ctype,
                    "float32_dc_gain": dc32, "float32_max_gain_change_db": drift_db,
                    "float32_tracking_margin_db": m32, "tracking_margin_db": m_out, "tracking_passed": ok}
        lines.append(f"  setpoint prefilter at {loop_rate:g} Hz: float32 DC gain {dc32:.9g} (response within "
                     f"{drift_db:.2g} dB of float64), tracking margin {m32:+.3g} dB"
                     + ("" if ok32 else f": ill-conditioned in float32, the header uses double (tracking margin "
                        f"{m64:+.3g} dB)") + f" ({'PASS' if ok else 'FAIL'})")
        if "c" in targets:
            files[f"{name}_setpoint.h"] = _setpoint_header(name, problem.name, loop_rate, sos_out, dc_out, ctype)
    data = json_clean({
        "qft_export": 1,
        "provenance": {"toolkit": f"qft {version}", "spec": os.path.basename(source) if source else None,
                       "spec_sha256": problem.sha256, "date_utc": date},
        "stack": {"name": stack.name, "release": stack.release, "axis": stack.axis, "loop_rate_hz": loop_rate,
                  "parameters": dict(rows), "assumptions": list(loop.assumptions),
                  "torque_per_unit_nm": loop.torque_per_unit_nm,
                  "setpoint_prefilter": setpoint},
        "verification": {"firmware_loop": {
            "passed": report.passed, "specs": {s.label: {"passed": s.passed, "margin_db": s.worst.margin_db}
                                               for s in report.specs},
            "stability": {"passed": report.stability.passed, "max_pole_abs": report.stability.max_pole_abs}}},
        "cost_of_feedback": {"gyro_noise_density_rad_s_per_sqrt_hz": GYRO_NOISE_DENSITY,
                             "command_rms": rms, "band_hz": [0.0, 0.5 / loop.gyro.dt]},
    })
    if "yaml" in targets:
        import yaml

        files[f"{name}.qftexport.yaml"] = yaml.safe_dump(data, sort_keys=False, width=100)
        files[f"{name}.qftexport.json"] = json.dumps(data, indent=2, allow_nan=False) + "\n"
    if not passed:
        lines.append("export FAILS: the firmware loop of these parameters does not meet every spec")
    return files, data, passed, lines, loop, report
