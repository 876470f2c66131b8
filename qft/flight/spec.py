"""Flight spec (``specs/quadrotor.yaml``): safe reading, YAML limits and validation.

Validated like a design spec: every problem is reported at once, each with its
key path (``scenarios.step.amplitudes_deg[1]: expected a finite number, got 'a'``);
unknown keys are rejected at every level.  The file is read without blocking
(a FIFO or device is refused), at most :data:`MAX_SPEC_BYTES`, strictly as
UTF-8; duplicate keys, more than :data:`MAX_ALIASES` alias uses and nesting
deeper than :data:`MAX_DEPTH` are errors.

The reading helpers are private: a shared reader for design specs is being
written elsewhere and the two will be merged.
"""

from __future__ import annotations

import math
import os
import stat

import yaml

from ..errors import SpecError
from ..vehicle import FRAMES, Vehicle
from .scenarios import SCENARIOS

__all__ = ["load_flight_spec", "parse_flight_spec", "MAX_SPEC_BYTES", "MAX_ALIASES", "MAX_DEPTH",
           "EXPORT_METHODS"]

#: Largest spec file read (bytes): a spec is a page of text; more is a mistake or an attack.
MAX_SPEC_BYTES = 1 << 20
#: Most alias uses (``*name``) in one file: enough for sharing blocks, too few for an alias bomb.
MAX_ALIASES = 100
#: Deepest nesting of mappings and sequences: a flight spec is 4 levels deep.
MAX_DEPTH = 50
#: Longest quoted value in a message (characters).
_QUOTE_CHARS = 60

#: Discretization methods of :mod:`qft.export`.
EXPORT_METHODS = ("tustin", "zoh", "matched")
#: Highest export rate (Hz): beyond it no flight controller runs and the filters lose precision.
MAX_RATE_HZ = 100_000.0
#: Longest flight (s): the square takes 45 s; ten minutes of 0.5 ms steps is already 1.2 M steps.
MAX_DURATION_S = 600.0
#: Largest step amplitude (deg): beyond it the Euler angles of eq. 3 approach their singularity.
MAX_AMPLITUDE_DEG = 80.0
#: Family grid points per parameter (each run flies inertia_points x km_points cases).
MAX_POINTS = 50

_TOP = ("qft_flight", "name", "design", "export", "vehicle", "family", "fuzzy", "baseline", "scenarios")
_VEHICLE = ("mass_kg", "arm_length_m", "kT", "kQ", "Ixx", "Iyy", "Izz", "km", "max_motor_speed_rad_s", "frame")
_EXPORT = ("rate_hz", "method")
_FAMILY = ("inertia_points", "km_points", "spread")
_FUZZY_XY = ("error_step_m", "rate_step_m_s", "output_step_deg")
_FUZZY_Z = ("error_step_m", "rate_step_m_s", "output_step_n")
_BASE_ATT_POSITIVE = ("ATC_ANG_PIT_P", "ATC_RAT_PIT_P", "ATC_RAT_PIT_FLTD")
_BASE_ATT_NONNEG = ("ATC_RAT_PIT_I", "ATC_RAT_PIT_D")
_BASE_POS = ("pos_p", "vel_p", "z_pos_p", "z_vel_p", "max_tilt_deg")
_STEP = ("amplitudes_deg", "t_step_s", "duration_s")
_DISTURBANCE = ("duration_s", "release_s", "altitude_m")
_SQUARE = ("side_m", "speed_m_s", "reach_m", "altitude_m", "duration_s")
_WIND = ("constant_n", "gust_n", "gust_start_s", "gust_duration_s", "applies_to")


# ---------------------------------------------------------------- reading (private)

def _quote(value) -> str:
    """``repr(value)`` cut to about :data:`_QUOTE_CHARS` characters."""
    try:
        text = repr(value)
    except RecursionError:          # a self-referencing structure
        text = f"<{type(value).__name__}>"
    return text if len(text) <= _QUOTE_CHARS else text[:_QUOTE_CHARS - 3] + "..."


def _read_spec_bytes(path) -> bytes:
    """The file's bytes: a regular file of at most :data:`MAX_SPEC_BYTES`, opened without blocking."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise SpecError(f"{path}: cannot read spec file: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                    else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                    else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
            raise SpecError(f"{path}: cannot read spec file: {kind}, not a regular file")
        if st.st_size > MAX_SPEC_BYTES:
            raise SpecError(f"{path}: spec file is {st.st_size} bytes; at most {MAX_SPEC_BYTES} are read")
        chunks, total = [], 0
        while total <= MAX_SPEC_BYTES:           # the file may grow after fstat: read with a cap
            chunk = os.read(fd, MAX_SPEC_BYTES + 1 - total)
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > MAX_SPEC_BYTES:
            raise SpecError(f"{path}: spec file is larger than {MAX_SPEC_BYTES} bytes")
        return b"".join(chunks)
    except OSError as exc:
        raise SpecError(f"{path}: cannot read spec file: {exc.strerror}") from None
    finally:
        os.close(fd)


def _decode(raw: bytes, path) -> str:
    """Strict UTF-8 (a UTF-8 byte-order mark is allowed); UTF-16/32 and binary files get a clear message."""
    if raw[:4] in (b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff"):
        raise SpecError(f"{path}: the file is UTF-32 text; save it as UTF-8")
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise SpecError(f"{path}: the file is UTF-16 text; save it as UTF-8")
    if b"\x00" in raw:
        raise SpecError(f"{path}: the file holds NUL bytes (binary or UTF-16 text?); a spec is UTF-8 text")
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    try:
        return raw.decode("utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        raise SpecError(f"{path}: not UTF-8 text (byte {exc.start}: {_quote(raw[exc.start:exc.start + 4])})") \
            from None


class _LimitedLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys and caps alias uses and nesting depth."""

    def __init__(self, stream):
        super().__init__(stream)
        self._aliases = 0
        self._depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                mark = self.peek_event().start_mark
                raise yaml.YAMLError(f"more than {MAX_ALIASES} alias uses (line {mark.line + 1}); "
                                     "a spec does not need them")
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise yaml.YAMLError(f"nested deeper than {MAX_DEPTH} levels (line {mark.line + 1})")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    hash(key)
                except TypeError:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"unhashable mapping key {_quote(key)}", key_node.start_mark) from None
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {_quote(key)} (first on line {seen[key] + 1}, again on line "
                                    f"{key_node.start_mark.line + 1})", key_node.start_mark)
                seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


def _load_yaml(text: str, path):
    loader = _LimitedLoader(text)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        msg = str(exc)
        if len(msg) > 400:
            msg = msg[:397] + "..."
        raise SpecError(f"{path}: not valid YAML: {msg}") from None
    except RecursionError:           # belt and braces: MAX_DEPTH stops nesting long before this
        raise SpecError(f"{path}: not valid YAML: nested too deeply") from None
    finally:
        loader.dispose()


# ---------------------------------------------------------------- validation

class _Collector:
    def __init__(self):
        self.problems: list[str] = []

    def add(self, path, msg):
        self.problems.append(f"{path}: {msg}" if path else msg)

    def mapping(self, body, path, allowed, required=()):
        """``body`` if it is a mapping (unknown and missing keys reported), else ``None``."""
        if not isinstance(body, dict):
            self.add(path, f"expected a mapping, got {_quote(body)}")
            return None
        for key in body:
            if key not in allowed:
                where = f"{path}.{key}" if path else str(key)
                self.add(where if len(where) <= 2 * _QUOTE_CHARS else _quote(where),
                         f"unknown key; valid keys: {', '.join(sorted(allowed))}")
        for key in required:
            if key not in body:
                self.add(f"{path}.{key}" if path else key, "missing")
        return body

    def number(self, value, path, low=None, high=None, low_open=False, high_open=False):
        """A finite number in the given range, or ``None`` (problem reported)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.add(path, f"expected a finite number, got {_quote(value)}")
            return None
        bad_low = low is not None and (value <= low if low_open else value < low)
        bad_high = high is not None and (value >= high if high_open else value > high)
        if bad_low or bad_high:
            if low is not None and high is not None:
                rng = f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
            elif low is not None:
                rng = f"{'>' if low_open else '>='} {low:g}"
            else:
                rng = f"{'<' if high_open else '<='} {high:g}"
            self.add(path, f"must be {rng}, got {_quote(value)}")
            return None
        return value

    def positive(self, value, path, high=None):
        return self.number(value, path, low=0.0, low_open=True, high=high)

    def whole(self, value, path, low, high):
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            self.add(path, f"expected a whole number in [{low}, {high}], got {_quote(value)}")
            return None
        return value

    def choice(self, value, path, choices):
        if not isinstance(value, str) or value not in choices:
            self.add(path, f"expected one of {', '.join(choices)}; got {_quote(value)}")
            return None
        return value

    def vector3(self, value, path):
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            self.add(path, f"expected a list of 3 numbers (N, world X, Y, Z), got {_quote(value)}")
            return
        for k, v in enumerate(value):
            self.number(v, f"{path}[{k}]")


def _design_path(value, base_dir, col):
    if not isinstance(value, str) or not value:
        col.add("design", f"expected the path of a design spec file (a string), got {_quote(value)}")
        return None
    path = os.path.join(base_dir, value)
    try:
        st = os.stat(path)
    except OSError as exc:
        col.add("design", f"no such spec file {_quote(value)} ({exc.strerror})")
        return None
    if not stat.S_ISREG(st.st_mode):
        col.add("design", f"{_quote(value)} is not a regular file")
        return None
    if not os.access(path, os.R_OK):
        col.add("design", f"{_quote(value)} is not readable")
        return None
    return path


def _vehicle(body, col):
    v = col.mapping(body, "vehicle", _VEHICLE, required=[k for k in _VEHICLE if k != "frame"])
    if v is None:
        return None
    ok = all(k in v for k in _VEHICLE if k != "frame")
    for key in _VEHICLE:
        if key != "frame" and key in v:
            ok &= col.positive(v[key], f"vehicle.{key}") is not None
    frame = v.get("frame", "plus")
    ok &= col.choice(frame, "vehicle.frame", FRAMES) is not None
    if not ok:
        return None
    try:
        thrust = float(v["kT"]) * float(v["max_motor_speed_rad_s"]) ** 2
    except OverflowError:
        thrust = math.inf
    if not math.isfinite(thrust) or thrust <= 0:
        col.add("vehicle.max_motor_speed_rad_s", "kT * max_motor_speed_rad_s^2 (the largest thrust, N) is not a "
                                                 "finite number above 0")
        return None
    return Vehicle.for_flight(v["mass_kg"], v["arm_length_m"], v["kT"], v["kQ"], v["Ixx"], v["Iyy"], v["Izz"],
                              v["km"], v["max_motor_speed_rad_s"], frame)


def _fuzzy(body, col):
    f = col.mapping(body, "fuzzy", ("x", "y", "z"), required=("x", "y", "z"))
    if f is None:
        return
    for axis in ("x", "y", "z"):
        if axis not in f:
            continue
        keys = _FUZZY_Z if axis == "z" else _FUZZY_XY
        a = col.mapping(f[axis], f"fuzzy.{axis}", keys, required=keys)
        for key in keys:
            if a is not None and key in a:
                col.positive(a[key], f"fuzzy.{axis}.{key}")


def _baseline(body, col):
    b = col.mapping(body, "baseline", ("attitude", "position"))
    if b is None:
        return
    if "attitude" in b:
        keys = _BASE_ATT_POSITIVE + _BASE_ATT_NONNEG
        a = col.mapping(b["attitude"], "baseline.attitude", keys, required=keys)
        for key in keys:
            if a is not None and key in a:
                if key in _BASE_ATT_POSITIVE:
                    col.positive(a[key], f"baseline.attitude.{key}")
                else:
                    col.number(a[key], f"baseline.attitude.{key}", low=0.0)
    if "position" in b:
        p = col.mapping(b["position"], "baseline.position", _BASE_POS)
        for key in _BASE_POS:
            if p is not None and key in p:
                if key == "max_tilt_deg":
                    col.number(p[key], "baseline.position.max_tilt_deg", 0.0, 90.0, low_open=True, high_open=True)
                else:
                    col.positive(p[key], f"baseline.position.{key}")


def _duration(cfg, path, col):
    if "duration_s" in cfg:
        return col.positive(cfg["duration_s"], f"{path}.duration_s", high=MAX_DURATION_S)
    return None


def _scenarios(body, col):
    sc = col.mapping(body, "scenarios", SCENARIOS + ("wind",))
    if sc is None:
        return
    if "step" in sc:
        s = col.mapping(sc["step"], "scenarios.step", _STEP)
        if s is not None:
            dur = _duration(s, "scenarios.step", col)
            if "amplitudes_deg" in s:
                amps = s["amplitudes_deg"]
                if not isinstance(amps, list) or not amps:
                    col.add("scenarios.step.amplitudes_deg",
                            f"expected a non-empty list of amplitudes in deg, got {_quote(amps)}")
                else:
                    for k, a in enumerate(amps):
                        p = f"scenarios.step.amplitudes_deg[{k}]"
                        if col.number(a, p, -MAX_AMPLITUDE_DEG, MAX_AMPLITUDE_DEG) is not None and a == 0:
                            col.add(p, "must not be 0 (each response is normalized by its amplitude)")
            if "t_step_s" in s:
                t = col.number(s["t_step_s"], "scenarios.step.t_step_s", low=0.0)
                end = dur if dur is not None else (3.5 if "duration_s" not in s else None)
                if t is not None and end is not None and t >= end:
                    col.add("scenarios.step.t_step_s", f"must be before the end of the flight ({end:g} s), got {t!r}")
    if "disturbance" in sc:
        d = col.mapping(sc["disturbance"], "scenarios.disturbance", _DISTURBANCE)
        if d is not None:
            _duration(d, "scenarios.disturbance", col)
            if "release_s" in d:
                col.number(d["release_s"], "scenarios.disturbance.release_s", low=0.0, high=MAX_DURATION_S)
            if "altitude_m" in d:
                col.positive(d["altitude_m"], "scenarios.disturbance.altitude_m")
    if "square" in sc:
        q = col.mapping(sc["square"], "scenarios.square", _SQUARE)
        if q is not None:
            _duration(q, "scenarios.square", col)
            for key in ("side_m", "speed_m_s", "reach_m", "altitude_m"):
                if key in q:
                    col.positive(q[key], f"scenarios.square.{key}")
    if "wind" in sc and sc["wind"] is not None:
        w = col.mapping(sc["wind"], "scenarios.wind", _WIND)
        if w is not None:
            for key in ("constant_n", "gust_n"):
                if key in w:
                    col.vector3(w[key], f"scenarios.wind.{key}")
            if "gust_start_s" in w:
                col.number(w["gust_start_s"], "scenarios.wind.gust_start_s", low=0.0, high=MAX_DURATION_S)
            if "gust_duration_s" in w:
                col.positive(w["gust_duration_s"], "scenarios.wind.gust_duration_s", high=MAX_DURATION_S)
            if "applies_to" in w:
                names = w["applies_to"]
                if not isinstance(names, list):
                    col.add("scenarios.wind.applies_to", f"expected a list of scenario names, got {_quote(names)}")
                else:
                    for k, name in enumerate(names):
                        col.choice(name, f"scenarios.wind.applies_to[{k}]", SCENARIOS)


def parse_flight_spec(data, base_dir: str = ".") -> dict:
    """Validate a flight spec's data (as YAML gives it).

    Parameters
    ----------
    data : object
        The parsed YAML document.
    base_dir : str
        Folder against which ``design`` is resolved (the flight spec's folder).

    Returns
    -------
    dict
        ``data`` with ``vehicle`` parsed into a :class:`~qft.vehicle.Vehicle` and ``_design_path``, the
        design spec's path.

    Raises
    ------
    SpecError
        Listing every problem, each with its key path.
    """
    col = _Collector()
    if col.mapping(data, "", _TOP, required=("qft_flight", "design", "vehicle", "fuzzy", "scenarios")) is None:
        raise SpecError(col.problems)
    version = data.get("qft_flight")
    if "qft_flight" in data and (isinstance(version, bool) or not isinstance(version, int) or version != 1):
        col.add("qft_flight", f"expected flight spec version 1, got {_quote(version)}")
    if "name" in data and not isinstance(data["name"], str):
        col.add("name", f"expected a string, got {_quote(data['name'])}")
    design = _design_path(data["design"], base_dir, col) if "design" in data else None
    if "export" in data:
        e = col.mapping(data["export"], "export", _EXPORT)
        if e is not None:
            if "rate_hz" in e:
                col.positive(e["rate_hz"], "export.rate_hz", high=MAX_RATE_HZ)
            if "method" in e:
                col.choice(e["method"], "export.method", EXPORT_METHODS)
    vehicle = _vehicle(data["vehicle"], col) if "vehicle" in data else None
    if "family" in data:
        f = col.mapping(data["family"], "family", _FAMILY)
        if f is not None:
            for key in ("inertia_points", "km_points"):
                if key in f:
                    col.whole(f[key], f"family.{key}", 1, MAX_POINTS)
            if "spread" in f:
                col.number(f["spread"], "family.spread", 0.0, 0.9, high_open=True)
    if "fuzzy" in data:
        _fuzzy(data["fuzzy"], col)
    if "baseline" in data:
        _baseline(data["baseline"], col)
    if "scenarios" in data:
        _scenarios(data["scenarios"], col)
    if col.problems:
        raise SpecError(col.problems)
    out = dict(data)
    out["vehicle"] = vehicle
    out["_design_path"] = design
    return out


def load_flight_spec(path) -> dict:
    """Read and validate a flight spec; every problem is reported with its key path.

    Parameters
    ----------
    path : str or path-like
        The flight spec (YAML, UTF-8, at most 1 MiB); ``design`` is relative to its folder.

    Returns
    -------
    dict
        The spec's mapping with ``vehicle`` a :class:`~qft.vehicle.Vehicle` and ``_design_path`` the
        design spec's path; the other blocks as written (defaults are applied where they are used).

    Raises
    ------
    SpecError
        The file cannot be read safely, is not valid YAML, or the spec is invalid (every problem listed).

    Example
    -------
    >>> flight = load_flight_spec("specs/quadrotor.yaml")    # doctest: +SKIP
    >>> flight["vehicle"].frame                               # doctest: +SKIP
    'plus'
    """
    text = _decode(_read_spec_bytes(path), path)
    data = _load_yaml(text, path)
    return parse_flight_spec(data, os.path.dirname(os.path.abspath(path)))
