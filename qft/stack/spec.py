"""The ``stack:`` block of a spec: the flight stack's own cascade as the controller structure.

::

    stack:
      name: ardupilot            # or px4
      parameters:                # any parameter of the model; "auto": chosen by qft design --auto
        ATC_ANG_PIT_P: auto
        ATC_RAT_PIT_P: auto
        ATC_RAT_PIT_I: auto
        ATC_RAT_PIT_D: auto
        ATC_INPUT_TC: auto
      setpoint_prefilter: "1/(0.05*s + 1)"   # optional: realized outside the stack (the C header)
      imu_raw_rate_hz: 1000                  # px4 only: the IMU driver's FIFO rate (hardware-specific)

Every parameter not given keeps the stack's shipped default
(:mod:`qft.stack.ardupilot`, :mod:`qft.stack.px4`); values outside the
documented ranges are refused naming the parameter and its range.  The spec
needs a ``vehicle`` block (frame, arm length, largest thrust: the torque per
unit command) and no ``controller``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from ..errors import ExpressionError, SpecError
from ..expr import Expression
from . import ardupilot, px4
from .params import Param, validate

if TYPE_CHECKING:
    from ..vehicle import Vehicle
    from .firmware import FirmwareLoop

__all__ = ["StackSpec", "parse_stack", "STACKS", "AUTO", "SETPOINT"]

STACKS = {"ardupilot": ardupilot, "px4": px4}
AUTO = "auto"
#: the name of a free setpoint prefilter in ``StackSpec.free``
SETPOINT = "setpoint_prefilter"
_KEYS = {"name", "parameters", "setpoint_prefilter", "imu_raw_rate_hz"}


@dataclass(frozen=True)
class StackSpec:
    """A stack cascade: complete parameter ``values`` (``free`` ones still to design) on a vehicle axis."""

    name: str
    axis: str
    frame: str
    max_thrust_n: float
    arm_length_m: float
    values: dict = field(default_factory=dict)
    free: tuple[str, ...] = ()
    setpoint_prefilter: Expression | None = None
    imu_raw_rate_hz: float = 1000.0
    #: the motors' own thrust curve and the hover thrust fraction (qft.stack.thrust); None: they match
    thrust_curve_expo: float | None = None
    hover_thrust_fraction: float | None = None

    @property
    def module(self):
        return STACKS[self.name]

    @property
    def table(self) -> tuple[Param, ...]:
        return self.module.PARAMS

    @property
    def release(self) -> str:
        return self.module.RELEASE

    @property
    def loop_rate_hz(self) -> float:
        """The rate-loop rate (SCHED_LOOP_RATE, IMU_GYRO_RATEMAX)."""
        return float(self.values.get("SCHED_LOOP_RATE", self.values.get("IMU_GYRO_RATEMAX", 400.0)))

    def param(self, name: str) -> Param:
        return next(p for p in self.table if p.named(self.axis) == name)

    def with_values(self, updates: dict) -> StackSpec:
        """These parameters changed (and no longer free)."""
        values = dict(self.values)
        values.update({k: float(v) for k, v in updates.items()})
        return replace(self, values=values, free=tuple(n for n in self.free if n not in updates))

    def with_setpoint(self, prefilter: Expression | None) -> StackSpec:
        """The extra setpoint prefilter set (None: none), no longer free."""
        return replace(self, setpoint_prefilter=prefilter, free=tuple(n for n in self.free if n != SETPOINT))

    def on_axis(self, axis: str) -> StackSpec:
        """The same parameter values on ``axis`` (a symmetric quad: the design's values for roll and pitch)."""
        if axis == self.axis:
            return self
        values = {p.named(axis): self.values[p.named(self.axis)] for p in self.table}
        return replace(self, axis=axis, values=values)

    def loop(self) -> FirmwareLoop:
        """The firmware loop of these values (every parameter must be set)."""
        if self.free:
            raise SpecError(f"stack: {', '.join(self.free)} still 'auto': run qft design --auto")
        kw: dict = {"imu_raw_rate_hz": self.imu_raw_rate_hz} if self.name == "px4" else {}
        if self.thrust_curve_expo is not None:
            kw["motors"] = (self.thrust_curve_expo, self.hover_thrust_fraction)
        return self.module.build_loop(self.values, self.axis, self.frame, self.max_thrust_n, self.arm_length_m,
                                      self.setpoint_prefilter, **kw)

    def to_yaml(self) -> dict:
        """The ``stack:`` block as a spec file writes it (every parameter explicit)."""
        out: dict = {"name": self.name,
                     "parameters": {k: (AUTO if k in self.free else _round(v)) for k, v in self.values.items()}}
        if SETPOINT in self.free:
            out["setpoint_prefilter"] = AUTO
        elif self.setpoint_prefilter is not None:
            out["setpoint_prefilter"] = str(self.setpoint_prefilter)
        if self.name == "px4":
            out["imu_raw_rate_hz"] = self.imu_raw_rate_hz
        return out


def _round(v: float) -> float:
    return float(f"{v:.6g}")


def parse_stack(body, vehicle: Vehicle | None, has_controller: bool) -> StackSpec:
    """The ``stack:`` block, validated (:class:`SpecError` naming every bad key or value)."""
    problems = []
    if not isinstance(body, dict):
        raise SpecError(f"stack: expected a mapping with name and parameters, got {type(body).__name__}")
    for key in body:
        if key not in _KEYS:
            problems.append(f"stack.{key}: unknown key; valid keys: {', '.join(sorted(_KEYS))}")
    name = body.get("name")
    if name not in STACKS:
        problems.append(f"stack.name: expected one of {', '.join(STACKS)}, got {name!r}")
    if vehicle is None:
        problems.append("stack: needs a vehicle block (frame, arm_length_m, kT and max_motor_speed_rad_s or "
                        "max_thrust_n): the torque per unit command")
    if has_controller:
        problems.append("stack: a stack design has no controller, prefilter or realization key (the setpoint path "
                        "is the stack's own; an extra filter on the setpoint is stack.setpoint_prefilter)")
    params = body.get("parameters", {}) or {}
    if not isinstance(params, dict):
        problems.append(f"stack.parameters: expected a mapping of parameter names to values, got {params!r}")
        params = {}
    prefilter = None
    if body.get("setpoint_prefilter") == AUTO:
        pass
    elif body.get("setpoint_prefilter") is not None:
        try:
            prefilter = Expression.parse(body["setpoint_prefilter"], allowed_names=())
            r = prefilter.rational()
            # it runs on the setpoint at the loop rate: proper, delay-free and stable
            import numpy as np

            poles = np.roots(r.den) if r.den.size > 1 else np.zeros(0)
            if r.delay:
                problems.append("stack.setpoint_prefilter: a dead time cannot run on the setpoint filter")
            elif r.relative_degree < 0:
                problems.append(f"stack.setpoint_prefilter: improper (relative degree {r.relative_degree}): the "
                                "setpoint filter needs at least as many poles as zeros")
            elif np.any(poles.real >= 0):
                problems.append("stack.setpoint_prefilter: unstable (poles "
                                + ", ".join(f"{p:.4g}" for p in poles[poles.real >= 0]) + "): the setpoint response "
                                "would diverge")
        except ExpressionError as exc:
            problems.append(f"stack.setpoint_prefilter: {exc}")
    raw_rate = body.get("imu_raw_rate_hz", 1000.0)
    if "imu_raw_rate_hz" in body and name != "px4":
        problems.append("stack.imu_raw_rate_hz: px4 only (ArduPilot's raw rate is INS_GYRO_RATE)")
    if isinstance(raw_rate, bool) or not isinstance(raw_rate, (int, float)) or not 100 <= raw_rate <= 32000:
        problems.append(f"stack.imu_raw_rate_hz: expected a rate in [100, 32000] Hz, got {str(raw_rate)[:40]}")
    if problems:
        raise SpecError(problems)
    assert vehicle is not None and isinstance(name, str)
    table = STACKS[name].PARAMS
    free = tuple(k for k, v in params.items() if v == AUTO) + \
        ((SETPOINT,) if body.get("setpoint_prefilter") == AUTO else ())
    for k in free:
        known = [p.named(vehicle.axis) for p in table if p.designable]
        if k == SETPOINT:
            continue
        if k not in known:
            problems.append(f"stack.parameters.{k}: 'auto' is allowed for {', '.join(known)} only")
    if problems:
        raise SpecError(problems)
    values = validate(table, vehicle.axis, {k: v for k, v in params.items() if v != AUTO}, "stack.parameters")
    if name == "px4" and float(raw_rate) < values["IMU_GYRO_RATEMAX"]:
        raise SpecError(f"stack.imu_raw_rate_hz: {float(raw_rate):g} Hz is below IMU_GYRO_RATEMAX = "
                        f"{values['IMU_GYRO_RATEMAX']:g} Hz: the gyro is published at most at its raw rate")
    return StackSpec(name, vehicle.axis, vehicle.frame, vehicle.max_thrust_n, vehicle.arm_length_m, values, free,
                     prefilter, float(raw_rate), vehicle.thrust_curve_expo, vehicle.hover_thrust_fraction)
