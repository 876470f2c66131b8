"""YAML spec file -> validated, frozen :class:`Problem`.

The whole file is validated before any work starts and every problem is
reported at once, each with its key path (``specs[2].upper``).  Unknown keys
are errors.  Expressions go through the whitelist parser of :mod:`qft.expr`.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import limits
from .controller import parse_elements
from .errors import ExpressionError, SpecError
from .expr import Expression
from .loop import Design
from .plant import Parameter, Plant
from .realize import ROLLOFFS, Realization
from .spectypes import SPEC_TYPES
from .vehicle import FRAMES, Vehicle
from .yamlsafe import load_yaml, read_text_capped, short

if TYPE_CHECKING:
    from .implementation import Implementation

__all__ = ["Spec", "Problem", "load", "load_spec", "parse", "parse_spec", "SPEC_TYPES", "implied_margins"]

SPEC_VERSION = 1
_TOP_KEYS = {"qft", "name", "plant", "frequencies", "specs", "controller", "prefilter", "description",
             "realization", "vehicle", "stack", "implementation"}
_REALIZATION_KEYS = {"rolloff", "wf_rad_s"}
_VEHICLE_KEYS = {"axis", "frame", "arm_length_m", "kT", "kQ", "max_motor_speed_rad_s", "max_thrust_n", "imax",
                 "thrust_curve_expo", "hover_thrust_fraction"}
_PLANT_KEYS = {"expression", "parameters", "frd", "frd_unstable_poles", "nominal"}
_FRD_ITEM_KEYS = {"file", "unstable_poles"}
_PARAM_KEYS = {"nominal", "range", "points", "spacing"}
_RESERVED = {"s", "exp"}
_PERCENT = re.compile(r"^[ \t]*([+-]?[0-9]+(?:\.[0-9]*)?|[+-]?\.[0-9]+)[ \t]*%[ \t]*$", re.ASCII)
_NUMERIC_TEXT = re.compile(r"^[ \t]*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[ \t]*$", re.ASCII)


@dataclass(frozen=True)
class Spec:
    """One performance spec.

    ``weight`` is the bound ``W`` of ``|quantity| <= W`` (an expression in
    ``s``, its magnitude taken); tracking has ``lower``/``upper`` instead.
    ``frequencies`` is ``None`` for all design frequencies.
    """

    type: str
    label: str
    weight: Expression | None = None
    lower: Expression | None = None
    upper: Expression | None = None
    frequencies: tuple | None = None

    def limit(self, omega):
        """``|W(j omega)|`` (for tracking, ``|TU| / |TL|``), a plain ratio."""
        omega = np.asarray(omega, dtype=float)
        if self.type == "tracking":
            assert self.upper is not None and self.lower is not None
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.abs(self.upper.freqresp(omega)) / np.abs(self.lower.freqresp(omega))
        assert self.weight is not None
        return np.abs(self.weight.freqresp(omega))

    def applies(self, omega):
        """Boolean mask: does the spec apply at these design frequencies?"""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        if self.frequencies is None:
            return np.ones(omega.shape, dtype=bool)
        return np.isin(omega, np.asarray(self.frequencies))


@dataclass(frozen=True)
class Problem:
    """A validated QFT problem: the plant set, design frequencies and specs.

    The candidate design (controller, prefilter, realization) is a separate
    :class:`qft.loop.Design`; :func:`load` returns both.  ``vehicle`` is the
    airframe's actuation (for export), part of the hardware, not of the design.
    """

    name: str
    plant: Plant
    frequencies: np.ndarray
    specs: tuple
    source: str | None = None
    sha256: str | None = None
    raw: dict | None = field(default=None, repr=False, compare=False)
    vehicle: Vehicle | None = None
    #: how the processor runs the loop (``implementation:``); then this problem is the w-plane
    #: problem of :mod:`qft.implementation` and ``continuous`` the problem as written, in ``s``
    implementation: Implementation | None = None
    continuous: Problem | None = field(default=None, repr=False, compare=False)

    def spec(self, label):
        for s in self.specs:
            if s.label == label:
                return s
        raise KeyError(label)


def implied_margins(weight):
    """Gain margin (dB) and phase margin (deg) implied by ``|L/(1+L)| <= W``.

    ``GM = 20 log10(1 + 1/W)``, ``PM = 2 asin(1/(2W))`` (PM is 180 deg for W <= 0.5).

    Example
    -------
    >>> [round(x, 2) for x in implied_margins(1.2)]
    [5.26, 49.25]
    """
    gm = 20.0 * math.log10(1.0 + 1.0 / weight)
    pm = 180.0 if weight <= 0.5 else math.degrees(2.0 * math.asin(1.0 / (2.0 * weight)))
    return gm, pm


class _Collector:
    def __init__(self):
        self.problems = []

    def add(self, path, msg):
        self.problems.append(f"{path}: {msg}" if path else msg)

    def unknown(self, path, mapping, allowed):
        for key in mapping:
            if not isinstance(key, str) or key not in allowed:
                where = f"{path}.{_key(key)}" if path else _key(key)
                near = difflib.get_close_matches(key, sorted(allowed), n=1, cutoff=0.6) \
                    if isinstance(key, str) and len(key) <= 60 else []
                hint = f"did you mean {near[0]!r}? " if near else ""
                self.add(where, f"unknown key; {hint}valid keys: {', '.join(sorted(allowed))}")


#: ``... at position 7 in '1/(s +* 2)'`` in an expression error (see :func:`_with_caret`).
_POSITION = re.compile(r"at position (\d+) in '((?:[^'\\]|\\.)*)'")


def _with_caret(message, text):
    r"""``message`` with the spec line holding the expression and a caret under the error's position.

    >>> print(_with_caret("x: found ')' at position 4 in '1/(s))'", "plant:\n  expression: 1/(s))"))
    x: found ')' at position 4 in '1/(s))'
        line 2:   expression: 1/(s))
                                 ^
    """
    m = _POSITION.search(message)
    if m is None or not text:
        return message
    pos, expr = int(m.group(1)) - 1, m.group(2)
    for n, line in enumerate(text.splitlines(), 1):
        col = line.find(expr)
        if col >= 0 and len(line) <= 200:
            lead = f"    line {n}: "
            return f"{message}\n{lead}{line}\n{' ' * (len(lead) + col + pos)}^"
    return message


def _key(key):
    """A mapping key as it appears in a key path (cut when long, quoted when not a plain name)."""
    if isinstance(key, str) and len(key) <= 60 and re.fullmatch(r"[A-Za-z_][A-Za-z_0-9-]*", key, re.ASCII):
        return key
    return short(key, 40)


def _as_float(value):
    """``float(value)`` for a real number of the YAML data, or None (bool, text, huge int, inf, nan)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        out = float(value)
    except OverflowError:
        return None
    return out if math.isfinite(out) else None


def _number(value, path, col, positive=False, lo=None, hi=None, unit=""):
    out = _as_float(value)
    if out is None:
        hint = ""
        if isinstance(value, str) and _NUMERIC_TEXT.match(value):
            hint = " (text: YAML 1.1 reads an exponent without a decimal point, e.g. 1e3, as text; write 1.0e3)"
        col.add(path, f"expected a finite number, got {short(value)}{hint}")
        return None
    if positive and out <= 0:
        col.add(path, f"must be > 0, got {short(value)}")
        return None
    if (lo is not None and out < lo) or (hi is not None and out > hi):
        col.add(path, f"must be within [{lo:g}, {hi:g}]{unit}, got {short(value)}")
        return None
    return out


def _expression(value, path, col, allowed=()):
    if value is None:
        col.add(path, "missing")
        return None
    try:
        expr = Expression.parse(value, allowed_names=allowed)
        if not allowed:
            expr.rational()   # a rational function with at most a dead time
        return expr
    except ExpressionError as exc:
        col.add(path, str(exc))
        return None
    except RecursionError:      # pragma: no cover - the parser's depth limit prevents it
        col.add(path, "nested too deeply")
        return None


def _range_end(value, nominal, path, col):
    if isinstance(value, str):
        m = _PERCENT.match(value)
        if not m:
            col.add(path, f"expected a number or a percentage such as '-25%', got {short(value)}")
            return None
        if nominal is None:
            return None
        with np.errstate(over="ignore"):
            end = float(np.float64(nominal) * (1.0 + float(m.group(1)) / 100.0))
        if not math.isfinite(end):
            col.add(path, f"{short(value)} of the nominal {nominal:g} overflows to infinity")
            return None
        return end
    return _number(value, path, col)


def _parameter(name, body, path, col):
    if not isinstance(body, dict):
        col.add(path, f"expected a mapping with nominal, range, points; got {short(body)}")
        return None
    col.unknown(path, body, _PARAM_KEYS)
    if "nominal" not in body:
        col.add(f"{path}.nominal", "missing")
        nominal = None
    else:
        nominal = _number(body["nominal"], f"{path}.nominal", col)
    rng = body.get("range")
    lo = hi = nominal
    if rng is not None:
        if not isinstance(rng, list) or len(rng) != 2:
            col.add(f"{path}.range", f"expected [lo, hi], got {short(rng)}")
        else:
            lo = _range_end(rng[0], nominal, f"{path}.range[0]", col)
            hi = _range_end(rng[1], nominal, f"{path}.range[1]", col)
            if lo is not None and hi is not None and lo > hi:
                col.add(f"{path}.range", f"lower end {lo:g} exceeds upper end {hi:g}")
            elif lo is not None and hi is not None and not math.isfinite(hi - lo):
                col.add(f"{path}.range", f"the width of [{lo:g}, {hi:g}] overflows to infinity")
                lo = None
            if (lo is not None and hi is not None and nominal is not None
                    and not (lo <= nominal <= hi)):
                col.add(f"{path}.nominal", f"{nominal:g} lies outside range [{lo:g}, {hi:g}]")
    points = body.get("points", 1 if rng is None else 2)
    cap = limits.MAX_POINTS_PER_PARAMETER
    if isinstance(points, bool) or not isinstance(points, int) or not 1 <= points <= cap:
        hint = ""
        if isinstance(points, str) and _NUMERIC_TEXT.match(points):
            hint = " (text: YAML 1.1 reads 1e9 as text)"
        col.add(f"{path}.points", f"expected a whole number from 1 to {cap} (sample points of one parameter), "
                                  f"got {short(points)}{hint}")
        points = None
    spacing = body.get("spacing", "linear")
    if spacing not in ("linear", "log"):
        col.add(f"{path}.spacing", f"expected 'linear' or 'log', got {short(spacing)}")
        return None
    if spacing == "log" and lo is not None and lo <= 0:
        col.add(f"{path}.spacing", f"log spacing needs a range above 0 (range starts at {lo:g})")
        return None
    if nominal is None or lo is None or hi is None or points is None:
        return None
    return Parameter(name, nominal, lo, hi, points, spacing)


def _frequency_list(value, path, col):
    if not isinstance(value, list) or not value:
        col.add(path, f"expected a non-empty list of frequencies in rad/s, got {short(value)}")
        return None
    if len(value) > limits.MAX_FREQUENCIES:
        col.add(path, f"{len(value)} frequencies; the limit is {limits.MAX_FREQUENCIES} (QFT designs use 5 to 20, "
                      "and every one multiplies the work of the bounds)")
        return None
    out = [_number(v, f"{path}[{i}]", col, positive=True, lo=limits.MIN_OMEGA_RAD_S, hi=limits.MAX_OMEGA_RAD_S,
                   unit=" rad/s") for i, v in enumerate(value)]
    if None in out:
        return None
    if len(set(out)) != len(out):
        col.add(path, "frequencies repeat")
        return None
    return tuple(sorted(out))


def _spec_item(item, index, counts, freqs, col):
    path = f"specs[{index}]"
    if not isinstance(item, dict):
        col.add(path, f"expected a mapping with a type, got {short(item)}")
        return None
    kind = item.get("type")
    if kind not in SPEC_TYPES:
        col.add(f"{path}.type", f"expected one of {', '.join(SPEC_TYPES)}; got {short(kind)}")
        return None
    allowed = {"type", "frequencies", "lower", "upper"} if kind == "tracking" else {"type", "frequencies", "weight"}
    col.unknown(path, item, allowed)
    counts[kind] = counts.get(kind, 0) + 1
    label = kind if counts[kind] == 1 else f"{kind}#{counts[kind]}"
    sub = None
    if "frequencies" in item:
        sub = _frequency_list(item["frequencies"], f"{path}.frequencies", col)
        if sub is not None and freqs is not None:
            extra = sorted(set(sub) - set(freqs))
            if extra:
                col.add(f"{path}.frequencies", f"{short(extra)} are not design frequencies {short(list(freqs))}")
    if kind == "tracking":
        lower = _expression(item.get("lower"), f"{path}.lower", col)
        upper = _expression(item.get("upper"), f"{path}.upper", col)
        if lower is None or upper is None:
            return None
        if freqs is not None:
            check_at = np.asarray(sub or freqs)
            spec = Spec(kind, label, lower=lower, upper=upper, frequencies=sub)
            ratio = spec.limit(check_at)
            if not np.all(np.isfinite(ratio) & (ratio > 0)):
                col.add(path, "lower or upper is infinite or zero at a design frequency")
            elif np.any(ratio < 1.0):
                bad = check_at[ratio < 1.0]
                col.add(path, f"upper lies below lower at omega = {short([float(w) for w in bad])} rad/s")
            return spec
        return Spec(kind, label, lower=lower, upper=upper, frequencies=sub)
    if "weight" not in item:
        col.add(f"{path}.weight", "missing")
        return None
    weight = _expression(item["weight"], f"{path}.weight", col)
    if weight is None:
        return None
    if freqs is not None:
        w = np.abs(weight.freqresp(np.asarray(sub or freqs)))
        if not np.all(np.isfinite(w) & (w > 0)):
            col.add(f"{path}.weight", "must be finite and above 0 at every design frequency")
            return None
    return Spec(kind, label, weight=weight, frequencies=sub)


def _filter(value, key, col):
    """A controller or prefilter: an expression, or a list of elements -> (expression, structure)."""
    if value is None:
        return None, None
    if isinstance(value, list):
        if len(value) > limits.MAX_ELEMENTS:
            col.add(key, f"{len(value)} elements; the limit is {limits.MAX_ELEMENTS}")
            return None, None
        n = len(col.problems)
        structure = parse_elements(value, key, col)
        if len(col.problems) > n:
            return None, None
        if structure.is_fixed:
            try:
                return structure.expression(), structure
            except ExpressionError as exc:
                col.add(key, str(exc))
                return None, None
        return None, structure
    return _expression(value, key, col), None


def _synthesis(body, col):
    """``prefilter: {synthesize: {numerator_degree: 2, denominator_degree: 3}}`` (degrees in w^2)."""
    col.unknown("prefilter", body, {"synthesize"})
    inner = body.get("synthesize")
    if not isinstance(inner, dict):
        col.add("prefilter.synthesize", "expected a mapping with numerator_degree and denominator_degree")
        return None
    col.unknown("prefilter.synthesize", inner, {"numerator_degree", "denominator_degree"})
    out = []
    for key, default in (("numerator_degree", 2), ("denominator_degree", 3)):
        v = inner.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 8:
            col.add(f"prefilter.synthesize.{key}", f"expected a whole number from 0 to 8, got {short(v)}")
            return None
        out.append(v)
    if out[0] > out[1]:
        col.add("prefilter.synthesize", "numerator_degree must not exceed denominator_degree (a proper F)")
        return None
    return tuple(out)


def _realization(body, col):
    if not isinstance(body, dict):
        col.add("realization", f"expected a mapping with rolloff and wf_rad_s, got {short(body)}")
        return None
    col.unknown("realization", body, _REALIZATION_KEYS)
    rolloff = body.get("rolloff", "double_pole")
    if rolloff not in ROLLOFFS:
        col.add("realization.rolloff", f"expected one of {', '.join(ROLLOFFS)}; got {short(rolloff)}")
        return None
    wf = None
    if rolloff != "none":
        if "wf_rad_s" not in body:
            col.add("realization.wf_rad_s", "missing")
            return None
        wf = _number(body["wf_rad_s"], "realization.wf_rad_s", col, positive=True, hi=limits.MAX_OMEGA_RAD_S,
                     lo=limits.MIN_OMEGA_RAD_S, unit=" rad/s")
        if wf is None:
            return None
    return Realization(rolloff, wf)


def _vehicle(body, col):
    if not isinstance(body, dict):
        col.add("vehicle", f"expected a mapping, got {short(body)}")
        return None
    col.unknown("vehicle", body, _VEHICLE_KEYS)
    ok = True
    axis = body.get("axis", "pitch")
    if axis not in ("pitch", "roll"):
        col.add("vehicle.axis", f"expected 'pitch' or 'roll', got {short(axis)}")
        ok = False
    frame = body.get("frame", "x")
    if frame not in FRAMES:
        col.add("vehicle.frame", f"expected one of {', '.join(FRAMES)}; got {short(frame)}")
        ok = False
    vals = {}
    for key in ("arm_length_m", "kT"):
        if key not in body:
            col.add(f"vehicle.{key}", "missing")
            ok = False
        else:
            vals[key] = _number(body[key], f"vehicle.{key}", col, positive=True)
            ok &= vals[key] is not None
    kq = _number(body.get("kQ", 0.0), "vehicle.kQ", col) if "kQ" in body else 0.0
    imax = _number(body.get("imax", 0.5), "vehicle.imax", col, positive=True)
    if imax is not None and imax > 1:
        col.add("vehicle.imax", f"must be in (0, 1] (a fraction of full-scale output), got {short(imax)}")
        ok = False
    has_speed, has_thrust = "max_motor_speed_rad_s" in body, "max_thrust_n" in body
    if has_speed == has_thrust:
        col.add("vehicle", "give exactly one of max_motor_speed_rad_s and max_thrust_n")
        return None
    if has_speed:
        w = _number(body["max_motor_speed_rad_s"], "vehicle.max_motor_speed_rad_s", col, positive=True)
        thrust = None if w is None or vals.get("kT") is None else vals["kT"] * w * w
        if thrust is not None and not math.isfinite(thrust):
            col.add("vehicle.max_motor_speed_rad_s", f"kT * speed^2 overflows to infinity (speed {w:g} rad/s)")
            thrust = None
    else:
        thrust = _number(body["max_thrust_n"], "vehicle.max_thrust_n", col, positive=True)
    expo = hover = None
    if "thrust_curve_expo" in body or "hover_thrust_fraction" in body:
        # the motors' own thrust curve and the hover point (qft/stack/thrust.py): both or neither
        for key in ("thrust_curve_expo", "hover_thrust_fraction"):
            if key not in body:
                col.add(f"vehicle.{key}", "missing: thrust_curve_expo and hover_thrust_fraction go together")
                ok = False
        if "thrust_curve_expo" in body:
            expo = _number(body["thrust_curve_expo"], "vehicle.thrust_curve_expo", col, lo=-1.0, hi=1.0)
            ok &= expo is not None
        if "hover_thrust_fraction" in body:
            hover = _number(body["hover_thrust_fraction"], "vehicle.hover_thrust_fraction", col, positive=True,
                            lo=0.0, hi=0.999)
            ok &= hover is not None
    if not ok or thrust is None or kq is None or imax is None:
        return None
    return Vehicle(axis, frame, vals["arm_length_m"], vals["kT"], kq, thrust, imax, thrust_curve_expo=expo,
                   hover_thrust_fraction=hover)


def parse(data, source=None, text=None):
    """Validate a spec already loaded from YAML (a dict); return ``(Problem, Design)``."""
    col = _Collector()
    if not isinstance(data, dict):
        raise SpecError(f"the spec must be a mapping of keys, got {type(data).__name__}")
    col.unknown("", data, _TOP_KEYS)
    version = data.get("qft")
    # only the integer 1: `qft: true` (a bool, which Python counts as 1) and `qft: 1.0` are refused,
    # so that a later version 1.1 can never be mistaken for this one
    if type(version) is not int or version != SPEC_VERSION:
        col.add("qft", f"expected spec format version {SPEC_VERSION} (the integer), got {short(version)}"
                + (" (a boolean)" if isinstance(version, bool) else ""))
    name = data.get("name", "unnamed")
    if not isinstance(name, str):
        col.add("name", f"expected a string, got {short(name)}")
    elif any(not ch.isprintable() for ch in name):
        col.add("name", "control characters (newlines, escapes) are not allowed in a name: it is printed in "
                        "reports and titles")
    elif len(name) > limits.MAX_NAME_LENGTH:
        col.add("name", f"{len(name)} characters; the limit is {limits.MAX_NAME_LENGTH} (use description: "
                        "for longer text)")

    plant = None
    body = data.get("plant")
    measured = None
    if not isinstance(body, dict):
        col.add("plant", "missing or not a mapping with expression and parameters")
    elif "frd" in body:
        col.unknown("plant", body, _PLANT_KEYS)
        measured = _frd_members(body, source, col)
        if "expression" not in body:
            if "parameters" in body:
                col.add("plant.parameters", "parameters need plant.expression (a measured family has none)")
            if measured is not None:
                plant = Plant.from_systems(measured, nominal=_frd_nominal(body, measured, col))
            body = None
        elif "nominal" in body:
            col.add("plant.nominal", "with plant.expression the nominal is the parametric nominal; "
                                     "plant.nominal names a measured file only for a measured family")
    else:
        col.unknown("plant", body, _PLANT_KEYS - {"frd_unstable_poles", "nominal"})
        for key in ("frd_unstable_poles", "nominal"):
            if key in body:
                col.add(f"plant.{key}", "only with plant.frd (measured members)")
    if isinstance(body, dict):
        params_body = body.get("parameters", {}) or {}
        params = []
        if not isinstance(params_body, dict):
            col.add("plant.parameters", "expected a mapping of parameter names")
            params_body = {}
        if len(params_body) > limits.MAX_PARAMETERS:
            col.add("plant.parameters", f"{len(params_body)} parameters; the limit is {limits.MAX_PARAMETERS}")
            params_body = {}
        for pname, pbody in params_body.items():
            ppath = f"plant.parameters.{_key(pname)}"
            if not isinstance(pname, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z_0-9]*", pname, re.ASCII):
                col.add(ppath, "a parameter name must be an identifier")
                continue
            if pname in _RESERVED:
                col.add(ppath, f"{short(pname)} is reserved")
                continue
            p = _parameter(pname, pbody, ppath, col)
            if p is not None:
                params.append(p)
        names = [n for n in params_body if isinstance(n, str)]
        expr = _expression(body.get("expression"), "plant.expression", col, allowed=names)
        if expr is not None and len(params) == len(params_body):
            unused = sorted(set(params_body) - set(expr.names))
            if unused:
                col.add("plant.parameters", f"{', '.join(unused)} not used in plant.expression")
            n_plants = _plant_count(params)
            if n_plants > limits.MAX_PLANTS:
                grid = " x ".join(f"{p.name} {_distinct(p)}" for p in params)
                col.add("plant.parameters", f"the plant set would have {n_plants:.4g} plants ({grid} + the "
                                            f"nominal); the limit is {limits.MAX_PLANTS}: reduce points")
            else:
                plant = Plant.from_parameters(expr, params)
                if measured is not None:
                    plant = plant.with_measured(measured)
                elif "frd" in body:
                    plant = None      # a measured file failed to load (its problems are listed)

    freqs = None
    if "frequencies" not in data:
        col.add("frequencies", "missing")
    else:
        freqs = _frequency_list(data["frequencies"], "frequencies", col)

    specs = []
    items = data.get("specs")
    if not isinstance(items, list) or not items:
        col.add("specs", "expected a non-empty list of specs")
    elif len(items) > limits.MAX_SPECS:
        col.add("specs", f"{len(items)} specs; the limit is {limits.MAX_SPECS}")
    else:
        counts: dict[str, int] = {}
        for i, item in enumerate(items):
            s = _spec_item(item, i, counts, freqs, col)
            if s is not None:
                specs.append(s)

    controller, c_struct = _filter(data.get("controller"), "controller", col)
    f_synth = None
    if isinstance(data.get("prefilter"), dict):
        prefilter, f_struct, f_synth = None, None, _synthesis(data["prefilter"], col)
    else:
        prefilter, f_struct = _filter(data.get("prefilter"), "prefilter", col)
    realization = _realization(data["realization"], col) if "realization" in data else None
    vehicle = _vehicle(data["vehicle"], col) if "vehicle" in data else None
    stack = None
    if "stack" in data:
        from .stack.spec import parse_stack

        try:
            stack = parse_stack(data["stack"], vehicle,
                                data.get("controller") is not None or "prefilter" in data or "realization" in data)
        except SpecError as exc:
            for msg in exc.problems:
                col.problems.append(msg)

    implementation = None
    if "implementation" in data:
        from .implementation import parse_implementation

        implementation = parse_implementation(data["implementation"], col)
        if stack is not None:
            col.add("implementation", "give either implementation: (a continuous design run at a loop rate) or "
                                      "stack: (the flight stack's own cascade, which models its rates itself)")

    if plant is not None:
        _check_plant(plant, freqs, col)

    if col.problems:
        raise SpecError([_with_caret(p, text) for p in col.problems])
    sha = None
    if text is not None:
        h = hashlib.sha256(text.encode())
        for _, m in plant.measured_members() if plant is not None else []:
            # a measured family's hash covers its data too: a changed CSV is a changed problem
            for a in (m.omega, m.mag_db, m.phase_deg) + ((m.coherence,) if m.coherence is not None else ()):
                h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
        sha = h.hexdigest()
    assert plant is not None          # every way to lose it added a problem
    problem = Problem(name, plant, np.asarray(freqs), tuple(specs), source, sha, data, vehicle)
    if implementation is not None:
        from .implementation import w_problem

        problem = w_problem(problem, implementation)
    return problem, Design(controller, prefilter, realization, c_struct, f_struct, f_synth, stack)


def _frd_members(body, source, col):
    """The measured members of ``plant.frd`` (files relative to the spec file), or None after a problem."""
    import os

    from .frd import MeasuredResponse

    items = body["frd"]
    glob = body.get("frd_unstable_poles")
    ok = True
    if glob is not None and (type(glob) is not int or glob < 0):
        col.add("plant.frd_unstable_poles", f"expected a non-negative integer (the open-loop right-half-plane "
                                            f"pole count of every measured member), got {short(glob)}")
        glob, ok = None, False
    if not isinstance(items, list) or not items:
        col.add("plant.frd", "expected a non-empty list of FRD CSV files (or {file: ..., unstable_poles: n})")
        return None
    if len(items) > limits.MAX_PLANTS:
        col.add("plant.frd", f"{len(items)} files; the limit is {limits.MAX_PLANTS}")
        return None
    base = os.path.dirname(os.path.abspath(source)) if source else os.getcwd()
    out = []
    for k, item in enumerate(items):
        path = f"plant.frd[{k}]"
        poles = glob
        if isinstance(item, dict):
            col.unknown(path, item, _FRD_ITEM_KEYS)
            if "unstable_poles" in item:
                poles = item["unstable_poles"]
                if type(poles) is not int or poles < 0:
                    col.add(f"{path}.unstable_poles", f"expected a non-negative integer, got {short(poles)}")
                    ok = False
                    continue
            item = item.get("file")
        if not isinstance(item, str) or not item.strip():
            col.add(path, f"expected a file name, got {short(item)}")
            ok = False
            continue
        full = item if os.path.isabs(item) else os.path.join(base, item)
        try:
            out.append(MeasuredResponse.from_csv(full, name=item, unstable_poles=poles))
        except SpecError as exc:
            for msg in exc.problems:
                col.add(path, msg)
            ok = False
    names = [m.name for m in out]
    if len(set(names)) != len(names):
        col.add("plant.frd", "a file is listed twice")
        ok = False
    return out if ok else None


def _frd_nominal(body, measured, col) -> int:
    """The index of the nominal measured member (``plant.nominal``: a listed file; default the first)."""
    nominal = body.get("nominal")
    if nominal is None:
        return 0
    names = [m.name for m in measured]
    if nominal not in names:
        col.add("plant.nominal", f"expected one of the listed files ({', '.join(names)}), got {short(nominal)}")
        return 0
    return names.index(nominal)


def _distinct(p):
    return 1 if p.points == 1 or p.lo == p.hi else p.points


def _plant_count(params):
    """Plants of the grid plus the nominal (an upper bound: the nominal may be a grid point)."""
    return math.prod(_distinct(p) for p in params) + 1


def _params_text(plant, row):
    return ", ".join(f"{k} = {v:.6g}" for k, v in plant.parameters_of(row).items()) or "no parameters"


def _check_plant(plant, freqs, col):
    """Every plant is a rational function (with at most a dead time) and finite, non-zero at the design frequencies."""
    measured = set(plant.measured_rows)
    try:
        # only the rows the batch walk could not prove (every row when it declines): the others cannot raise
        for i in plant.rows_to_validate().tolist():
            if i not in measured:
                plant.rational(i)
    except ExpressionError as exc:
        col.add("plant.expression", f"{exc} (at {_params_text(plant, i)})")
        return
    if freqs is None:
        return
    omega = np.asarray(freqs, dtype=float)
    outside = False
    for k, (_, data) in enumerate(plant.measured_members()):
        bad = data.outside(omega)
        if bad.any():
            outside = True
            lo, hi = data.band
            col.add(f"plant.frd[{k}]", f"the design frequencies {', '.join(f'{w:g}' for w in omega[bad])} rad/s lie "
                                       f"outside the measured band {lo:g} to {hi:g} rad/s of {data.name}: measured "
                                       "responses are never extrapolated (measure a wider band, or drop those "
                                       "frequencies)")
    if outside:
        return
    p = plant.freqresp(omega)
    bad = ~np.isfinite(p) | (p == 0)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        what = "zero" if p[i, j] == 0 else "infinite or undefined"
        col.add("plant.expression", f"the plant is {what} at the design frequency omega = {omega[j]:g} rad/s "
                                    f"for {_params_text(plant, i)} ({int(bad.any(axis=1).sum())} of "
                                    f"{plant.n_plants} plants fail)")


def parse_spec(data, source=None, text=None):
    """Validate a spec already loaded from YAML (a dict); return its :class:`Problem` only."""
    return parse(data, source, text)[0]


def load(path):
    """Read and validate a spec file: ``(Problem, Design)``; :class:`SpecError` lists every problem.

    Example
    -------
    >>> problem, design = load("specs/pitch.yaml")   # doctest: +SKIP
    >>> problem.plant.n_plants                       # doctest: +SKIP
    37
    """
    text = read_text_capped(path, "spec file")
    data = load_yaml(text, str(path))
    return parse(data, source=str(path), text=text)


def load_spec(path):
    """Read and validate a spec file; its :class:`Problem` (see :func:`load` for the design too)."""
    return load(path)[0]
