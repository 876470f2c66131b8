"""YAML spec file -> validated, frozen :class:`Problem`.

The whole file is validated before any work starts and every problem is
reported at once, each with its key path (``specs[2].upper``).  Unknown keys
are errors.  Expressions go through the whitelist parser of :mod:`qft.expr`.
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, field

import numpy as np
import yaml

from .errors import ExpressionError, SpecError
from .expr import Expression
from .controller import parse_elements
from .loop import Design
from .plant import Parameter, Plant
from .spectypes import SPEC_TYPES
from .realize import FRAMES, ROLLOFFS, Realization, Vehicle

__all__ = ["Spec", "Problem", "load", "load_spec", "parse", "parse_spec", "SPEC_TYPES", "implied_margins"]

SPEC_VERSION = 1
_TOP_KEYS = {"qft", "name", "plant", "frequencies", "specs", "controller", "prefilter", "description",
             "realization", "vehicle"}
_REALIZATION_KEYS = {"rolloff", "wf_rad_s"}
_VEHICLE_KEYS = {"axis", "frame", "arm_length_m", "kT", "kQ", "max_motor_speed_rad_s", "max_thrust_n", "imax"}
_PLANT_KEYS = {"expression", "parameters"}
_PARAM_KEYS = {"nominal", "range", "points", "spacing"}
_RESERVED = {"s", "exp"}
_PERCENT = re.compile(r"^\s*([+-]?\d+(?:\.\d*)?|[+-]?\.\d+)\s*%\s*$")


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
            return np.abs(self.upper.freqresp(omega)) / np.abs(self.lower.freqresp(omega))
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
    raw: dict = field(default=None, repr=False, compare=False)
    vehicle: Vehicle | None = None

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
            if key not in allowed:
                where = f"{path}.{key}" if path else str(key)
                self.add(where, f"unknown key; valid keys: {', '.join(sorted(allowed))}")


def _number(value, path, col, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        col.add(path, f"expected a finite number, got {value!r}")
        return None
    if positive and value <= 0:
        col.add(path, f"must be > 0, got {value!r}")
        return None
    return float(value)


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


def _range_end(value, nominal, path, col):
    if isinstance(value, str):
        m = _PERCENT.match(value)
        if not m:
            col.add(path, f"expected a number or a percentage such as '-25%', got {value!r}")
            return None
        return nominal * (1.0 + float(m.group(1)) / 100.0) if nominal is not None else None
    return _number(value, path, col)


def _parameter(name, body, path, col):
    if not isinstance(body, dict):
        col.add(path, f"expected a mapping with nominal, range, points; got {body!r}")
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
            col.add(f"{path}.range", f"expected [lo, hi], got {rng!r}")
        else:
            lo = _range_end(rng[0], nominal, f"{path}.range[0]", col)
            hi = _range_end(rng[1], nominal, f"{path}.range[1]", col)
            if lo is not None and hi is not None and lo > hi:
                col.add(f"{path}.range", f"lower end {lo:g} exceeds upper end {hi:g}")
            if (lo is not None and hi is not None and nominal is not None
                    and not (lo <= nominal <= hi)):
                col.add(f"{path}.nominal", f"{nominal:g} lies outside range [{lo:g}, {hi:g}]")
    points = body.get("points", 1 if rng is None else 2)
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        col.add(f"{path}.points", f"expected a whole number >= 1, got {points!r}")
        points = None
    spacing = body.get("spacing", "linear")
    if spacing not in ("linear", "log"):
        col.add(f"{path}.spacing", f"expected 'linear' or 'log', got {spacing!r}")
    elif spacing == "log" and lo is not None and lo <= 0:
        col.add(f"{path}.spacing", "log spacing needs a range above 0")
    if None in (nominal, lo, hi, points):
        return None
    return Parameter(name, nominal, lo, hi, points, spacing)


def _frequency_list(value, path, col):
    if not isinstance(value, list) or not value:
        col.add(path, f"expected a non-empty list of frequencies in rad/s, got {value!r}")
        return None
    out = [_number(v, f"{path}[{i}]", col, positive=True) for i, v in enumerate(value)]
    if None in out:
        return None
    if len(set(out)) != len(out):
        col.add(path, "frequencies repeat")
        return None
    return tuple(sorted(out))


def _spec_item(item, index, counts, freqs, col):
    path = f"specs[{index}]"
    if not isinstance(item, dict):
        col.add(path, f"expected a mapping with a type, got {item!r}")
        return None
    kind = item.get("type")
    if kind not in SPEC_TYPES:
        col.add(f"{path}.type", f"expected one of {', '.join(SPEC_TYPES)}; got {kind!r}")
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
                col.add(f"{path}.frequencies", f"{extra} are not design frequencies {list(freqs)}")
    if kind == "tracking":
        lower = _expression(item.get("lower"), f"{path}.lower", col)
        upper = _expression(item.get("upper"), f"{path}.upper", col)
        if lower is None or upper is None:
            return None
        if freqs is not None:
            check_at = np.asarray(sub or freqs)
            spec = Spec(kind, label, lower=lower, upper=upper, frequencies=sub)
            ratio = spec.limit(check_at)
            if not np.all(np.isfinite(ratio)):
                col.add(path, "lower or upper is infinite or zero at a design frequency")
            elif np.any(ratio < 1.0):
                bad = check_at[ratio < 1.0]
                col.add(path, f"upper lies below lower at omega = {[float(w) for w in bad]} rad/s")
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
            col.add(f"prefilter.synthesize.{key}", f"expected a whole number from 0 to 8, got {v!r}")
            return None
        out.append(v)
    if out[0] > out[1]:
        col.add("prefilter.synthesize", "numerator_degree must not exceed denominator_degree (a proper F)")
        return None
    return tuple(out)


def _realization(body, col):
    if not isinstance(body, dict):
        col.add("realization", f"expected a mapping with rolloff and wf_rad_s, got {body!r}")
        return None
    col.unknown("realization", body, _REALIZATION_KEYS)
    rolloff = body.get("rolloff", "double_pole")
    if rolloff not in ROLLOFFS:
        col.add("realization.rolloff", f"expected one of {', '.join(ROLLOFFS)}; got {rolloff!r}")
        return None
    wf = None
    if rolloff != "none":
        if "wf_rad_s" not in body:
            col.add("realization.wf_rad_s", "missing")
            return None
        wf = _number(body["wf_rad_s"], "realization.wf_rad_s", col, positive=True)
        if wf is None:
            return None
    return Realization(rolloff, wf)


def _vehicle(body, col):
    if not isinstance(body, dict):
        col.add("vehicle", f"expected a mapping, got {body!r}")
        return None
    col.unknown("vehicle", body, _VEHICLE_KEYS)
    ok = True
    axis = body.get("axis", "pitch")
    if axis not in ("pitch", "roll"):
        col.add("vehicle.axis", f"expected 'pitch' or 'roll', got {axis!r}")
        ok = False
    frame = body.get("frame", "x")
    if frame not in FRAMES:
        col.add("vehicle.frame", f"expected one of {', '.join(FRAMES)}; got {frame!r}")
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
        col.add("vehicle.imax", f"must be in (0, 1] (a fraction of full-scale output), got {imax!r}")
        ok = False
    has_speed, has_thrust = "max_motor_speed_rad_s" in body, "max_thrust_n" in body
    if has_speed == has_thrust:
        col.add("vehicle", "give exactly one of max_motor_speed_rad_s and max_thrust_n")
        return None
    if has_speed:
        w = _number(body["max_motor_speed_rad_s"], "vehicle.max_motor_speed_rad_s", col, positive=True)
        thrust = None if w is None or vals.get("kT") is None else vals["kT"] * w * w
    else:
        thrust = _number(body["max_thrust_n"], "vehicle.max_thrust_n", col, positive=True)
    if not ok or thrust is None or kq is None or imax is None:
        return None
    return Vehicle(axis, frame, vals["arm_length_m"], vals["kT"], kq, thrust, imax)


def parse(data, source=None, text=None):
    """Validate a spec already loaded from YAML (a dict); return ``(Problem, Design)``."""
    col = _Collector()
    if not isinstance(data, dict):
        raise SpecError(f"the spec must be a mapping of keys, got {type(data).__name__}")
    col.unknown("", data, _TOP_KEYS)
    version = data.get("qft")
    if version != SPEC_VERSION:
        col.add("qft", f"expected spec format version {SPEC_VERSION}, got {version!r}")
    name = data.get("name", "unnamed")
    if not isinstance(name, str):
        col.add("name", f"expected a string, got {name!r}")

    plant = None
    body = data.get("plant")
    if not isinstance(body, dict):
        col.add("plant", "missing or not a mapping with expression and parameters")
    else:
        col.unknown("plant", body, _PLANT_KEYS)
        params_body = body.get("parameters", {}) or {}
        params = []
        if not isinstance(params_body, dict):
            col.add("plant.parameters", "expected a mapping of parameter names")
            params_body = {}
        for pname, pbody in params_body.items():
            ppath = f"plant.parameters.{pname}"
            if not isinstance(pname, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z_0-9]*", pname):
                col.add(ppath, "a parameter name must be an identifier")
                continue
            if pname in _RESERVED:
                col.add(ppath, f"{pname!r} is reserved")
                continue
            p = _parameter(pname, pbody, ppath, col)
            if p is not None:
                params.append(p)
        expr = _expression(body.get("expression"), "plant.expression", col, allowed=list(params_body))
        if expr is not None and len(params) == len(params_body):
            unused = sorted(set(params_body) - set(expr.names))
            if unused:
                col.add("plant.parameters", f"{', '.join(unused)} not used in plant.expression")
            plant = Plant.from_parameters(expr, params)

    freqs = None
    if "frequencies" not in data:
        col.add("frequencies", "missing")
    else:
        freqs = _frequency_list(data["frequencies"], "frequencies", col)

    specs = []
    items = data.get("specs")
    if not isinstance(items, list) or not items:
        col.add("specs", "expected a non-empty list of specs")
    else:
        counts = {}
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

    if plant is not None:
        try:
            for i in range(plant.n_plants):
                plant.rational(i)
        except ExpressionError as exc:
            col.add("plant.expression", f"{exc} (at {plant.parameters_of(i)})")
    if plant is not None and freqs is not None and not col.problems:
        p = plant.freqresp(np.asarray(freqs))
        if not np.all(np.isfinite(p)) or np.any(p == 0):
            col.add("plant.expression", "the plant is zero or infinite at a design frequency")

    if col.problems:
        raise SpecError(col.problems)
    sha = hashlib.sha256(text.encode()).hexdigest() if text is not None else None
    problem = Problem(name, plant, np.asarray(freqs), tuple(specs), source, sha, data, vehicle)
    return problem, Design(controller, prefilter, realization, c_struct, f_struct, f_synth)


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
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise SpecError(f"{path}: cannot read spec file: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SpecError(f"{path}: not valid YAML: {exc}") from None
    return parse(data, source=str(path), text=text)


def load_spec(path):
    """Read and validate a spec file; its :class:`Problem` (see :func:`load` for the design too)."""
    return load(path)[0]
