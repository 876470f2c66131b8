"""The motors' thrust curve at hover: the loop-gain factor a mismatched thrust linearization leaves.

Both stacks command *thrust* and invert a thrust curve at the output, so that the mixer's
commands are linear in thrust:

- ArduCopter: ``thrust = (1 - e) x + e x^2`` (x the throttle ratio between MOT_SPIN_MIN and
  MOT_SPIN_MAX, ``e`` = MOT_THST_EXPO, default 0.65), inverted by
  ``Thrust_Linearization::apply_thrust_curve_and_volt_scaling``
  (libraries/AP_Motors/AP_Motors_Thrust_Linearization.cpp, read at commit 090d76a4);
- PX4: the same form with ``e`` = THR_MDL_FAC (the model here needs THR_MDL_FAC = 0: linear).

When the motors' own curve has another exponent ``e_m`` (the vehicle block's
``thrust_curve_expo``), a small thrust command around hover moves the real thrust by

    ``g = f_m'(x_h) / f_fw'(x_h)``,  ``f'(x) = (1 - e) + 2 e x``,

at the throttle ratio ``x_h`` where the motors give the hover thrust (``f_m(x_h) = t_h``, the
vehicle block's ``hover_thrust_fraction``): the firmware's inverse has slope ``1/f_fw'`` there,
the motors ``f_m'``.  The torque of a unit command is multiplied by ``g``: it sets the loop gain.
Without ``thrust_curve_expo`` the motors are taken to match the firmware's curve (``g = 1``), and
the loop's assumptions say so.  Battery voltage compensation is off (MOT_BAT_VOLT_MAX = 0) and
the spin range is the motors' own (both curves on the same throttle ratio).
"""

from __future__ import annotations

import math

__all__ = ["curve", "throttle_for", "hover_gain", "motors_gain"]


def curve(x: float, expo: float) -> float:
    """Normalized thrust ``(1 - e) x + e x^2`` of throttle ratio ``x`` (both in [0, 1])."""
    return (1.0 - expo) * x + expo * x * x


def throttle_for(thrust: float, expo: float) -> float:
    """The throttle ratio giving normalized ``thrust``: ArduPilot's ``apply_thrust_curve`` (lift_max = 1).

    Example
    -------
    >>> round(throttle_for(curve(0.4, 0.65), 0.65), 12)
    0.4
    """
    if expo == 0.0:
        return thrust
    return ((expo - 1.0) + math.sqrt((1.0 - expo) ** 2 + 4.0 * expo * thrust)) / (2.0 * expo)


def hover_gain(firmware_expo: float, motor_expo: float, hover_thrust_fraction: float) -> float:
    """Real thrust per unit of commanded thrust around hover (1 when the curves match).

    Parameters
    ----------
    firmware_expo : float
        The curve the firmware inverts (MOT_THST_EXPO; THR_MDL_FAC for PX4).
    motor_expo : float
        The motors' own curve exponent.
    hover_thrust_fraction : float
        Hover thrust per motor as a fraction of its maximum thrust, in (0, 1).

    Example
    -------
    Motors with a quadratic curve (thrust proportional to speed squared, speed proportional to
    the command) behind ArduCopter's default 0.65, hovering at 30 % thrust:

    >>> round(hover_gain(0.65, 1.0, 0.3), 4)
    1.0315
    >>> hover_gain(0.65, 0.65, 0.3)
    1.0
    """
    x = throttle_for(hover_thrust_fraction, motor_expo)
    slope_m = (1.0 - motor_expo) + 2.0 * motor_expo * x
    slope_fw = (1.0 - firmware_expo) + 2.0 * firmware_expo * x
    return slope_m / slope_fw


def motors_gain(firmware_expo: float, motors, name: str) -> tuple[float, str]:
    """``(loop-gain factor at hover, the assumption's text)`` of the motors' curve against the firmware's."""
    if motors is None:
        return 1.0, f"thrust linear in the command ({name} = {firmware_expo:g} matches the motors' curve)"
    motor_expo, hover = motors
    g = hover_gain(firmware_expo, motor_expo, hover)
    return g, (f"motors' thrust curve expo {motor_expo:g} against {name} = {firmware_expo:g}, hovering at "
               f"{hover:g} of full thrust: the loop gain x{g:.4f} there (battery compensation off)")
