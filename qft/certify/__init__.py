"""Certified verdicts beyond the checker's grid (see :mod:`qft.certify.axis`)."""

from .axis import MAX_SPREAD_PAIRS, AxisVerdict, SignResult, certify_discrete, certify_whole_axis, sign_on_interval

__all__ = ["AxisVerdict", "certify_whole_axis", "certify_discrete", "sign_on_interval", "SignResult",
           "MAX_SPREAD_PAIRS"]
