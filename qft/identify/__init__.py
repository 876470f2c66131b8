"""Identification from flight data: the plant's frequency response from a closed-loop chirp.

- :mod:`~qft.identify.estimate`: the indirect estimate ``P = G_yr / G_ur`` (Welch cross
  spectra, coherence of both legs), :class:`ChirpRecord`, :class:`FrequencyResponseEstimate`;
- :mod:`~qft.identify.csv`: the documented CSV of time series;
- :mod:`~qft.identify.dataflash`: ArduPilot DataFlash ``.bin`` logs (SIDS, SIDD, RATE; needs pymavlink);
- :mod:`~qft.identify.ulog`: PX4 ulog files (needs pyulog);
- :mod:`~qft.identify.run`: :func:`identify` (what ``qft identify`` computes);
- :mod:`~qft.identify.plotting`: the Bode figure with coherence (matplotlib imported there).

See ``docs/identify.md``.
"""

from .estimate import (
    FRD_HEADER,
    ChirpRecord,
    FrequencyResponseEstimate,
    WelchSettings,
    chirp_band,
    estimate_frf,
    welch_settings,
    zoh_response,
)

__all__ = ["ChirpRecord", "FrequencyResponseEstimate", "WelchSettings", "estimate_frf", "chirp_band",
           "welch_settings", "zoh_response", "FRD_HEADER"]
