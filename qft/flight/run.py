"""Fly a flight spec: the closed-loop time loop, :func:`fly` (one configuration), and
:func:`run_simulation` (what ``qft simulate`` computes) with :func:`render_simulation` (its figures).

Loop timing: the plant is integrated by fixed-step RK4 at :data:`RK4_STEP_S`;
the attitude loop runs at :data:`ATTITUDE_RATE_HZ` (the rate the design is
exported at), the position loop at :data:`POSITION_RATE_HZ`; yaw is held by a PD loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SpecError
from .controllers import (
    FirmwareAttitude,
    RatedAttitude,
    cascade_position,
    fuzzy_position,
    qft_attitude,
    stack_baseline,
)
from .fuzzy import FuzzyPD
from .metrics import PERCENTILES, StepEnvelope, case_distributions, scenario_metrics, step_envelope, step_verdict
from .model import G, Vehicle6DOF, as_vehicle, family, rk4, sample_family
from .scenarios import CHIRP_COLUMNS, FLIGHTS, SCENARIOS, chirp_scenario, scenario_from_spec
from .spec import load_flight_spec

__all__ = ["fly", "fly_many", "fly_chirp", "chirp_true_plant", "run_scenario", "run_simulation", "render_simulation",
           "SimulationResult", "RK4_STEP_S",
           "ATTITUDE_RATE_HZ", "POSITION_RATE_HZ", "ATTITUDE_CHOICES", "POSITION_CHOICES", "SQUARE_RUNS",
           "MAX_MONTE_CARLO_CASES"]

#: RK4 step (s).  The thesis's 1 ms step cannot hold a 400 Hz loop (2.5 ms is not a multiple of
#: 1 ms); sampling alternately 2 and 3 ms apart distorts the high-gain controller (0.22 of a step
#: response, measured).  0.5 ms divides 2.5 ms and 10 ms, and the simulation then matches the
#: discrete linear loop of python-control within 0.0015.
RK4_STEP_S = 5e-4
#: Attitude loop rate (Hz): the exported filters' sample rate (ArduCopter's fast loop, thesis 5.1).
ATTITUDE_RATE_HZ = 400.0
#: Position loop rate (Hz): the thesis's outer loop, a quarter of the attitude rate.
POSITION_RATE_HZ = 100.0
#: History sample period (s): 100 samples per second is finer than any figure or metric needs.
RECORD_PERIOD_S = 0.01
#: Yaw PD (rad/s^2 per rad and per rad/s, times Izz): holds yaw at 0, it is not under study.
YAW_KP, YAW_KD = 25.0, 10.0
#: Progress is reported every this many RK4 steps (1 s of flight).
_PROGRESS_EVERY = 2000

ATTITUDE_CHOICES = ("qft", "ardupilot", "px4")
POSITION_CHOICES = ("fuzzy", "ardupilot")
#: The square scenario flies these (attitude, position) configurations, the first one reported.
SQUARE_RUNS = (("qft", "fuzzy"), ("ardupilot", "ardupilot"), ("qft", "ardupilot"))

_HISTORY_KEYS = ("t", "x", "y", "z", "xd", "yd", "zd", "roll", "pitch", "yaw", "roll_d", "pitch_d",
                 "U1", "U2", "U3", "U4")
#: A chirp experiment's log at the attitude tick (``chirp_<key>`` in the histories; the CSV columns
#: :data:`~qft.flight.scenarios.CHIRP_COLUMNS` in this order): the injected torque (N m), the actuator
#: command with the injection (N m), the measured rate (rad/s) and angle (rad) the controller saw.
_CHIRP_KEYS = ("time_s", "injection", "actuator", "rate_rad_s", "angle_rad")


def run_scenario(name: str, vehicle, att_step: Callable, pos_ctrl: Callable, scenario: Mapping,
                 progress: Callable[[float], None] | None = None, state_every: int = 0) -> dict[str, np.ndarray]:
    """Fly ``scenario`` for every case at once.

    Parameters
    ----------
    name : str
        Scenario name (for the record).
    vehicle : Vehicle6DOF
        The family's per-case arrays.
    att_step : callable
        Attitude step (see :mod:`qft.flight.controllers`), called at :data:`ATTITUDE_RATE_HZ`.
    pos_ctrl : callable
        Position controller, called at :data:`POSITION_RATE_HZ`.
    scenario : mapping
        From :mod:`qft.flight.scenarios` (``dt_s`` overrides :data:`RK4_STEP_S`).
    progress : callable, optional
        Called with the fraction done, in [0, 1].
    state_every : int
        Also record the whole state after every this many RK4 steps (``"state"``, ``(n_cases, n_states, 16)``;
        0: not): what the batched run is tested against.

    Returns
    -------
    dict of ndarray
        Histories ``(n_cases, n_samples)`` every :data:`RECORD_PERIOD_S`: time (s), position and set point
        (m), Euler angles and their set points (rad), U1 (N), U2..U4 (N m); with the scenario's
        ``log_chirp``, also ``chirp_time_s``, ``chirp_injection``, ``chirp_actuator``, ``chirp_rate_rad_s``,
        ``chirp_angle_rad`` at every attitude tick (see :data:`_CHIRP_KEYS`).
    """
    v = vehicle
    n = v.n
    dt = scenario.get("dt_s", RK4_STEP_S)
    # each loop runs at the first plant step at or after each of its ticks (exact when the
    # step divides the loop period, as the default does)
    pos_every = int(round(1 / (POSITION_RATE_HZ * dt)))
    att_rate = float(getattr(att_step, "rate_hz", ATTITUDE_RATE_HZ))
    gyro_hz = getattr(att_step, "gyro_hz", None)
    for what, hz in (("attitude loop", att_rate), ("gyro", gyro_hz)):
        if hz is not None and abs(round(1 / (hz * dt)) * hz * dt - 1) > 1e-9:
            raise SpecError(f"the {what} rate {hz:g} Hz is not a whole number of simulation steps of {dt:g} s "
                            "(the loops run on the steps)")
    last_tick = last_gyro = -1
    Minv = np.linalg.inv(v.mixer())
    ap_mixer = getattr(att_step, "mixer", "linear") == "ardupilot"
    if ap_mixer:
        from .mixer import ardupilot_mix_rows, mixer_parameters

        mix_p, mix_f = mixer_parameters(Minv, v.kT, v.m, v.omega_max, G)
    x = np.zeros((n, 16))
    x[:, 2] = scenario.get("altitude_m", 5.0)
    x[:, 12:16] = np.sqrt(v.m * G / (4 * v.kT))[:, None]
    steps = int(round(scenario["duration_s"] / dt))
    rec_every = int(round(RECORD_PERIOD_S / dt))
    hist: dict[str, list] = {k: [] for k in _HISTORY_KEYS}
    states: list[np.ndarray] = []
    roll_d = np.zeros(n)
    pitch_d = np.zeros(n)
    U = np.zeros((n, 4))
    U[:, 0] = v.m * G
    target = scenario["target"]
    disturbance = scenario.get("disturbance", lambda t, n: np.zeros((n, 3)))
    wind = scenario.get("wind")
    # a chirp experiment: the injected torque, the measured signals, the log at the loop rate
    injection, sensor = scenario.get("injection"), scenario.get("sensor")
    inj_col = {"roll": 1, "pitch": 2}.get(scenario.get("injection_axis", "pitch"), 2)
    chirp_log: dict[str, list] | None = {k: [] for k in _CHIRP_KEYS} if scenario.get("log_chirp") else None
    ref = target(0.0, x)
    for k in range(steps):
        t = k * dt
        if k % pos_every == 0:
            ref = target(t, x)
            if ref["mode"] == "position":
                roll_d, pitch_d, U1 = pos_ctrl(x, ref)
            else:
                roll_d, pitch_d = ref["roll_ref"], ref["pitch_ref"]
                U1 = pos_ctrl(x, ref, altitude_only=True)[2]
            U[:, 0] = U1
        if gyro_hz is not None:
            g = int(math.floor(t * gyro_hz + 1e-9))
            if g > last_gyro:            # a raw gyro sample (before a loop tick at the same instant)
                last_gyro = g
                att_step.sample_gyro(x[:, 9], x[:, 10])  # type: ignore[attr-defined]
        tick = int(math.floor(t * att_rate + 1e-9))
        if tick > last_tick:
            last_tick = tick
            angles, rates = x[:, 6:8], x[:, 9:11]
            if sensor is not None:
                angles, rates = sensor(angles, rates)
            u2, u3 = att_step(roll_d, pitch_d, angles[:, 0], angles[:, 1], rates[:, 0], rates[:, 1])
            U[:, 1], U[:, 2] = u2, u3
            if injection is not None:
                r_inj = injection(t)
                U[:, inj_col] = U[:, inj_col] + r_inj
            U[:, 3] = v.I[:, 2] * (YAW_KP * (0.0 - x[:, 8]) - YAW_KD * x[:, 11])
            if ap_mixer:
                om_d, att_step.limit = ardupilot_mix_rows(U, mix_p, mix_f)  # type: ignore[attr-defined]
            else:
                om_d = np.sqrt(np.clip(np.einsum("nij,nj->ni", Minv, U), 0.0, v.omega_max ** 2))
            if chirp_log is not None:
                for key, val in zip(_CHIRP_KEYS, (np.full(n, t), np.full(n, r_inj if injection else 0.0),
                                                  U[:, inj_col], rates[:, inj_col - 1], angles[:, inj_col - 1])):
                    chirp_log[key].append(np.array(val, dtype=float))
        x = rk4(v, x, dt, om_d, disturbance(t, n), None if wind is None else wind(t, n))
        if k % rec_every == 0:
            vals = (np.full(n, t), x[:, 0], x[:, 1], x[:, 2], ref["xd"], ref["yd"], ref["zd"], x[:, 6], x[:, 7],
                    x[:, 8], roll_d, pitch_d, U[:, 0], U[:, 1], U[:, 2], U[:, 3])
            for key, val in zip(_HISTORY_KEYS, vals):
                hist[key].append(np.broadcast_to(np.asarray(val, dtype=float), (n,)).copy())
        if state_every > 0 and k % state_every == 0:
            states.append(x.copy())
        if progress and k % _PROGRESS_EVERY == 0:
            progress(k / steps)
    if progress:
        progress(1.0)
    out = {k: np.stack(vv, axis=1) for k, vv in hist.items()}
    if state_every > 0:
        out["state"] = np.stack(states, axis=1)
    if chirp_log is not None:
        out.update({f"chirp_{k}": np.stack(vv, axis=1) for k, vv in chirp_log.items()})
    return out


def _fuzzy(d, out_key):
    return FuzzyPD(float(d["error_step_m"]), float(d["rate_step_m_s"]), float(d[out_key]))


def _controllers(flight, n, export_data, attitude, position, stack=None, compiled=False):
    """The attitude step and position controller of a configuration (``compiled``: the fuzzy sets' compiled form)."""
    v = as_vehicle(flight["vehicle"])
    mass: Any = v.mass_kg          # given: as_vehicle checked the flight fields
    baseline = flight.get("baseline") or {}
    if attitude == "qft" and stack is not None:
        # a stack design: its firmware loop on the vehicle flown (its mixer's torque), filters at the raw gyro rate
        from dataclasses import replace

        att: Any = FirmwareAttitude(replace(stack, frame=v.frame, max_thrust_n=v.max_thrust_n,
                                            arm_length_m=v.arm_length_m), n)
    elif attitude == "qft":
        rate = float((flight.get("export") or {}).get("rate_hz", ATTITUDE_RATE_HZ))
        att = RatedAttitude(qft_attitude(export_data, n), rate)
    elif attitude == "ardupilot":
        if "attitude" not in baseline:
            raise SpecError("baseline.attitude: missing (the ardupilot attitude controller needs its gains)")
        att = FirmwareAttitude(stack_baseline("ardupilot", v, baseline["attitude"]), n)
    else:
        att = FirmwareAttitude(stack_baseline("px4", v), n)
    f = flight["fuzzy"]
    if position == "fuzzy":
        fx, fy, fz = (_fuzzy(f["x"], "output_step_deg"), _fuzzy(f["y"], "output_step_deg"),
                      _fuzzy(f["z"], "output_step_n"))
        if compiled:
            from .batch import CompiledFuzzy

            pos = fuzzy_position(CompiledFuzzy(fx), CompiledFuzzy(fy), CompiledFuzzy(fz), mass)
        else:
            pos = fuzzy_position(fx, fy, fz, mass)
    else:
        pos = cascade_position(mass, **baseline.get("position", {}))
    return att, pos


def _check_configuration(attitude: str, position: str) -> None:
    if attitude not in ATTITUDE_CHOICES:
        raise SpecError(f"--attitude: expected one of {', '.join(ATTITUDE_CHOICES)}, got {attitude!r}")
    if position not in POSITION_CHOICES:
        raise SpecError(f"--position: expected one of {', '.join(POSITION_CHOICES)}, got {position!r}")


def _cases(flight: Mapping, scenario: str, monte_carlo: tuple[int, np.random.Generator] | None):
    """The family flown (the grid, or ``monte_carlo = (n, rng)`` samples of its box), its case list, step amplitudes."""
    fam = flight.get("family", {})
    if monte_carlo is None:
        veh, cases = family(flight["vehicle"], fam.get("inertia_points", 6), fam.get("km_points", 6),
                            fam.get("spread", 0.25))
    else:
        veh, cases = sample_family(flight["vehicle"], monte_carlo[0], monte_carlo[1], fam.get("spread", 0.25))
    amplitudes = None
    if scenario == "step":
        # every amplitude for every case, flown at once: amplitude major, case minor
        amps = flight["scenarios"].get("step", {}).get("amplitudes_deg", [5, 15, 25])
        veh = veh.repeat(len(amps))
        cases = [dict(c, amplitude_deg=a) for a in amps for c in cases]
        amplitudes = np.radians(np.repeat(amps, len(cases) // len(amps)))
    return veh, cases, amplitudes


def fly_many(flight: Mapping, scenario: str, export_data: Mapping, runs,
             progress: Callable[[float], None] | None = None, stack=None, batched: bool = True,
             monte_carlo: tuple[int, np.random.Generator] | None = None,
             state_every: int = 0) -> dict[tuple[str, str], tuple[dict, dict]]:
    """Run ``scenario`` for the whole family with each configuration of ``runs``.

    Batched (the default), every configuration's cases fly together in one run of
    :func:`qft.flight.batch.run_batched` (compiled when numba is installed); ``batched=False`` flies
    the configurations one after the other in the reference loop :func:`run_scenario`.  The two
    agree within 1e-9 in every state (``tests/test_flight_batch.py``).

    Parameters
    ----------
    flight, scenario, export_data, stack
        As :func:`fly`.
    runs : sequence of (str, str)
        ``(attitude, position)`` configurations.
    progress : callable, optional
        Called with the fraction of all flights done, in [0, 1].
    batched : bool
        One batched run, or the reference loop per configuration.
    monte_carlo : (int, numpy.random.Generator), optional
        Fly ``n`` cases drawn uniformly from the family's parameter box
        (:func:`~qft.flight.model.sample_family`, the same cases for every configuration) instead of the grid.
    state_every : int
        Also record the whole state every this many RK4 steps (see :func:`run_scenario`).

    Returns
    -------
    dict
        ``(attitude, position) -> (histories, metrics)`` in the order of ``runs``.
    """
    if scenario not in SCENARIOS:
        raise SpecError(f"--scenario: expected one of {', '.join(SCENARIOS)}, got {scenario!r}")
    runs = [tuple(r) for r in runs]
    for a, p in runs:
        _check_configuration(a, p)
    veh, cases, amplitudes = _cases(flight, scenario, monte_carlo)
    scenarios = [scenario_from_spec(scenario, flight["scenarios"], amplitudes) for _ in runs]  # set points keep state
    ctrls = [_controllers(flight, veh.n, export_data, a, p, stack if a == "qft" else None, compiled=batched)
             for a, p in runs]
    if batched:
        from .batch import Group, run_batched

        hists = run_batched([Group(veh, att, pos, sc) for (att, pos), sc in zip(ctrls, scenarios)], progress,
                            state_every=state_every)
    else:
        hists = []
        for i, ((att, pos), sc) in enumerate(zip(ctrls, scenarios)):
            def part(frac, i=i):
                if progress:
                    progress((i + frac) / len(runs))
            hists.append(run_scenario(scenario, veh, att, pos, sc, part, state_every))
    return {run: (h, scenario_metrics(scenario, h, cases, sc)) for run, h, sc in zip(runs, hists, scenarios)}


def fly(flight: Mapping, scenario: str, export_data: Mapping, attitude: str = "qft", position: str = "fuzzy",
        progress: Callable[[float], None] | None = None, stack=None,
        batched: bool = True) -> tuple[dict[str, np.ndarray], dict]:
    """Run ``scenario`` for the whole family with one controller configuration.

    Parameters
    ----------
    flight : mapping
        From :func:`~qft.flight.spec.load_flight_spec` (blocks may be changed, e.g. ``family``).
    scenario : str
        One of :data:`~qft.flight.scenarios.SCENARIOS`.
    export_data : mapping
        The design's export data (discrete SOS at :data:`ATTITUDE_RATE_HZ`).
    attitude : str
        ``'qft'`` (the design: its exported filters at the export rate, or a stack design's firmware
        loop), ``'ardupilot'`` (ArduCopter's firmware loop with the baseline gains and its default
        filters) or ``'px4'`` (PX4's firmware loop with its shipped defaults).
    position : str
        ``'fuzzy'`` (section 4.2) or ``'ardupilot'`` (position/velocity P cascade).
    progress : callable, optional
        Called with the fraction done, in [0, 1].
    stack : qft.stack.spec.StackSpec, optional
        The design's stack cascade (``attitude='qft'`` then flies it).
    batched : bool
        The batched, compiled run (default) or the reference loop :func:`run_scenario` (see :func:`fly_many`).

    Returns
    -------
    dict of ndarray
        Time histories (see :func:`run_scenario`).
    dict
        Metrics (see :func:`~qft.flight.metrics.scenario_metrics`).
    """
    return fly_many(flight, scenario, export_data, [(attitude, position)], progress, stack, batched)[
        (attitude, position)]


# ---------------------------------------------------------------- the identification chirp

def _scaled_vehicle(vehicle, inertia_scales) -> Vehicle6DOF:
    """One case per inertia scale (Ixx, Iyy, Izz scaled together, as the family does), km nominal."""
    v = as_vehicle(vehicle)
    sc = np.asarray(inertia_scales, dtype=float)
    n = sc.size
    I = np.stack([float(v.Ixx) * sc, float(v.Iyy) * sc, float(v.Izz) * sc], -1)  # type: ignore[arg-type]
    return Vehicle6DOF(np.full(n, v.mass_kg), np.full(n, v.arm_length_m), np.full(n, v.kT), np.full(n, v.kQ), I,
                       np.full(n, v.km), float(v.max_motor_speed_rad_s))  # type: ignore[arg-type]


def chirp_true_plant(vehicle, inertia_scale: float = 1.0, axis: str = "pitch"):
    """The plant the simulator realizes from the torque command to the angle of ``axis``, linearized at hover.

    The mixer's square root and the motors' lag on the rotor speed give, for opposite rotor
    pairs, a torque that follows the command through ``1/(km s + 1)`` (the second-order terms
    of the square roots cancel in the pair's difference; the rest is third order in the
    command); the rigid body adds ``1/(I s^2)`` (no gyroscopic coupling with the other axes at
    rest).  The command is held between attitude ticks: the *sampled-data* response from the
    logged command to the logged angle is this plant times the hold
    (:func:`qft.identify.estimate.zoh_response` at the loop period), which the identification
    divides out by default.

    Returns
    -------
    callable
        ``P(omega) -> complex ndarray`` (rad per N m), and the parameters as a dict (second value).
    """
    v = as_vehicle(vehicle)
    inertia = float(v.Iyy if axis == "pitch" else v.Ixx) * inertia_scale  # type: ignore[arg-type]
    km = float(v.km)  # type: ignore[arg-type]

    def P(omega):
        s = 1j * np.asarray(omega, dtype=float)
        return 1.0 / (inertia * s ** 2 * (km * s + 1))
    return P, {"inertia_kg_m2": inertia, "km_s": km, "expression": f"1/({inertia:.6g}*s^2*({km:.6g}*s + 1))"}


def fly_chirp(flight: Mapping, export_data: Mapping, inertia_scales=(1.0,), attitude: str = "qft",
              position: str = "fuzzy", rng: np.random.Generator | None = None, stack=None,
              progress: Callable[[float], None] | None = None, **chirp) -> tuple[dict[str, np.ndarray], dict]:
    """Fly the closed-loop chirp experiment on one case per inertia scale (all at once).

    Parameters
    ----------
    flight : mapping
        From :func:`~qft.flight.spec.load_flight_spec`.
    export_data : mapping
        The design's export data (see :func:`fly`).
    inertia_scales : sequence of float
        One case per scale of the nominal inertias (payloads), km nominal.
    attitude, position : str
        Controllers (see :func:`fly`); the position controller only holds the altitude.
    rng : numpy.random.Generator, optional
        Noise source (one for all cases; default seed 0).
    stack : qft.stack.spec.StackSpec, optional
        A stack design's cascade (``attitude='qft'`` then flies it).
    progress : callable, optional
        Called with the fraction done.
    **chirp
        Keyword arguments of :func:`~qft.flight.scenarios.chirp_scenario`.

    Returns
    -------
    dict of ndarray
        Histories (see :func:`run_scenario`, with the ``chirp_*`` log).
    dict
        The chirp settings, the cases' inertia scales and their true plants (expressions).
    """
    _check_configuration(attitude, position)
    veh = _scaled_vehicle(flight["vehicle"], inertia_scales)
    att, pos = _controllers(flight, veh.n, export_data, attitude, position, stack)
    rate = float(getattr(att, "rate_hz", ATTITUDE_RATE_HZ))
    if getattr(att, "gyro_hz", None) is not None and "dt_s" not in chirp:
        chirp = dict(chirp, dt_s=RK4_STEP_S)      # a firmware loop's raw gyro rate: the simulator's usual step
    sc = chirp_scenario(rng=rng, attitude_rate_hz=rate, **chirp)
    hist = run_scenario("chirp", veh, att, pos, sc, progress)
    axis = sc["chirp"]["axis"]
    cases = [{"inertia_scale": float(k), "true_plant": chirp_true_plant(flight["vehicle"], k, axis)[1]["expression"]}
             for k in np.atleast_1d(inertia_scales)]
    return hist, {"chirp": dict(sc["chirp"], attitude_rate_hz=rate, attitude=attitude), "cases": cases,
                  "columns": list(CHIRP_COLUMNS)}


def chirp_table(hist: Mapping[str, np.ndarray], case: int = 0) -> tuple[tuple[str, ...], tuple[tuple, ...]]:
    """The chirp log of one case as ``(header, rows)`` (:data:`~qft.flight.scenarios.CHIRP_COLUMNS`)."""
    cols = [np.asarray(hist[f"chirp_{k}"][case], dtype=float) for k in _CHIRP_KEYS]
    return tuple(CHIRP_COLUMNS), tuple(zip(*(c.tolist() for c in cols)))


# ---------------------------------------------------------------- qft simulate

@dataclass(frozen=True)
class SimulationResult:
    """What ``qft simulate`` reports and writes.

    Attributes
    ----------
    scenario : str
        The scenario flown.
    passed : bool or None
        The step scenario's verdict (every normalized response inside the TL/TU envelope); ``None`` for
        the other scenarios, which have no verdict.
    lines : tuple of str
        Text to print.
    metrics : dict
        The content of ``metrics.json``.
    tables : dict
        ``file name -> (header, rows)`` for CSV files (``metrics.csv``, ``comparison.csv``).
    texts : dict
        ``file name -> text`` (``comparison.md``).
    histories : dict
        ``(attitude, position) -> histories`` of every configuration flown, the reported one first.
    envelope : StepEnvelope or None
        The step scenario's responses and envelope (for its figure).
    """

    scenario: str
    passed: bool | None
    lines: tuple[str, ...]
    metrics: dict
    tables: dict = field(default_factory=dict)
    texts: dict = field(default_factory=dict)
    histories: dict = field(default_factory=dict)
    envelope: StepEnvelope | None = None

    @property
    def history(self) -> dict[str, np.ndarray]:
        """Histories of the reported configuration."""
        return next(iter(self.histories.values()))


def _exported_filters(design_path, rate_hz: float, method: str):
    """The design spec's problem and its export data (discrete controller and prefilter SOS at ``rate_hz`` Hz).

    The one place that knows the export API.
    """
    from ..errors import QFTError, SpecError
    from ..export import run_export
    from ..spec import load

    try:
        problem, design = load(design_path)
        return problem, run_export(problem, design, rate_hz, method, targets=("yaml",), points=400).data
    except QFTError as exc:
        problems = getattr(exc, "problems", None) or [str(exc)]
        raise SpecError([f"design: {design_path}: {p}" for p in problems]) from None


#: Most Monte-Carlo cases of one ``qft simulate`` (each case of the square keeps ~0.5 MB of histories
#: per configuration flown: 2,000 cases of the three-configuration square hold ~3 GB).
MAX_MONTE_CARLO_CASES = 2000


def run_simulation(flight_spec_path, scenario: str, attitude: str = "qft", position: str = "fuzzy",
                   progress: Callable[[float], None] | None = None, cases: int | None = None, seed: int = 0,
                   batched: bool = True) -> SimulationResult:
    """Everything ``qft simulate`` computes: load, export, fly, measure, judge (no files, no figures).

    Every scenario flies ``(attitude, position)``; the square scenario also flies the other
    configurations of :data:`SQUARE_RUNS` and compares them (the asked one reported first).

    Parameters
    ----------
    flight_spec_path : str or path-like
        The flight spec.
    scenario : str
        ``'step'``, ``'disturbance'``, ``'square'`` or ``'chirp'`` (the identification experiment on the
        nominal vehicle: :func:`fly_chirp` with the defaults of
        :func:`~qft.flight.scenarios.chirp_scenario`, seed 0; ``tables['chirp.csv']`` is its log).
    attitude, position : str
        Controllers (see :func:`fly`).
    progress : callable, optional
        Called with the fraction of all flights done, in [0, 1].
    cases : int, optional
        Monte-Carlo: fly this many cases drawn uniformly from the family's parameter box
        (:func:`~qft.flight.model.sample_family`) instead of its grid; the metrics' distributions
        (:func:`~qft.flight.metrics.case_distributions`) go to ``metrics["monte_carlo"]`` and the lines.
    seed : int
        Seed of the Monte-Carlo draw (``numpy.random.default_rng(seed)``).
    batched : bool
        Every configuration in one compiled run (default), or the reference loop (see :func:`fly_many`).

    Returns
    -------
    SimulationResult

    Example
    -------
    >>> r = run_simulation("specs/quadrotor.yaml", "disturbance")    # doctest: +SKIP
    >>> r.passed is None, r.lines[0]                                  # doctest: +SKIP
    (True, 'disturbance: 36 cases, attitude qft, position fuzzy')
    """
    if scenario not in FLIGHTS:
        raise SpecError(f"--scenario: expected one of {', '.join(FLIGHTS)}, got {scenario!r}")
    if cases is not None:
        if isinstance(cases, bool) or int(cases) != cases or not 1 <= cases <= MAX_MONTE_CARLO_CASES:
            raise SpecError(f"--cases: expected a whole number of cases in 1 .. {MAX_MONTE_CARLO_CASES}, got {cases!r}")
        if scenario == "chirp":
            raise SpecError("--cases: the chirp experiment flies the nominal vehicle only (no Monte-Carlo)")
    if isinstance(seed, bool) or int(seed) != seed or not 0 <= seed <= 2 ** 32 - 1:
        raise SpecError(f"--seed: expected a whole number in 0 .. {2 ** 32 - 1}, got {seed!r}")
    flight = load_flight_spec(flight_spec_path)
    exp = flight.get("export", {})
    design, export_data = _exported_filters(flight["_design_path"], exp.get("rate_hz", 400.0),
                                            exp.get("method", "tustin"))
    from ..spec import load

    stack = load(flight["_design_path"])[1].stack
    if scenario == "chirp":
        return _chirp_result(flight, export_data, attitude, position, stack if attitude == "qft" else None, progress)
    # the asked configuration first; the square flight also flies the comparison configurations
    runs = [(attitude, position)] + ([r for r in SQUARE_RUNS if r != (attitude, position)] if scenario == "square"
                                     else [])
    mc = None if cases is None else (int(cases), np.random.default_rng(int(seed)))
    results = fly_many(flight, scenario, export_data, runs, progress, stack, batched, mc)
    hist, metrics = results[runs[0]]
    lines = [f"{scenario}: {hist['x'].shape[0]} cases, attitude {runs[0][0]}, position {runs[0][1]}"]
    passed, envelope, tables, texts = None, None, {}, {}
    if scenario == "step":
        envelope = step_envelope(metrics, design)
        metrics = step_verdict(envelope.excursion)
        sm = metrics["summary"]
        passed = sm["passed"]
        lines.append(f"worst excursion outside the TL/TU step envelope: {envelope.excursion.max():.4g} (of the step); "
                     f"{sm['cases_outside']} of {envelope.excursion.size} responses outside -> "
                     f"{'PASS' if passed else 'FAIL'}")
    elif scenario == "disturbance":
        sm = metrics["summary"]
        lines.append(f"peak pitch deviation {sm['peak_deg_max']:.3g} deg; time to attenuate (worst case) "
                     f"{sm['attenuation_s_max']:.3f} s ({sm['attenuation_definition']})")
    else:
        header = ("controller", "axis", "MSE (mean over cases)", "MSE (worst case)", "error average deviation")
        rows = tuple((f"{a} attitude + {p} position", axis, r["mse_mean"], r["mse_max"], r["avg_dev_mean"])
                     for (a, p), (_, m) in results.items() for axis, r in m["summary"].items())
        tables["comparison.csv"] = (header, rows)
        md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        md += [f"| {r[0]} | {r[1]} | {r[2]:.4g} | {r[3]:.4g} | {r[4]:.4g} |" for r in rows]
        texts["comparison.md"] = "\n".join(md) + "\n"
        lines += [" ".join(f"{c}" for c in r[:2]) + f": MSE {r[2]:.4g}, avg dev {r[4]:.4g}" for r in rows]
    if mc is not None:
        spread = float(flight.get("family", {}).get("spread", 0.25))
        dists = {}
        for (a, p), (_, m) in results.items():
            m_final = metrics if (a, p) == runs[0] else m
            dists[f"{a} attitude + {p} position"] = case_distributions(scenario, m_final)
        metrics = dict(metrics, monte_carlo={
            "cases": int(cases), "seed": int(seed),  # type: ignore[arg-type]
            "sampling": f"inertia scale (Ixx, Iyy, Izz together) and km independent, uniform over 1 -+ {spread:g} "
                        "of nominal (numpy.random.default_rng(seed))",
            "percentiles": list(PERCENTILES), "distribution": dists})
        lines.append(f"Monte-Carlo: {cases} cases drawn uniformly from the parameter box (inertia scale, km over "
                     f"1 -+ {spread:g}), seed {seed}")
        for config, d in dists.items():
            for key, st in d.items():
                pct = ", ".join(f"p{q} {st[f'p{q}']:.4g}" for q in PERCENTILES)
                lines.append(f"  {config}: {key} mean {st['mean']:.4g}, worst {st['worst']:.4g}, {pct}")
    if metrics.get("cases"):
        keys = sorted({k for c in metrics["cases"] for k in c})
        tables["metrics.csv"] = (tuple(keys), tuple(tuple(c.get(k, "") for k in keys) for c in metrics["cases"]))
    return SimulationResult(scenario, passed, tuple(lines), metrics, tables, texts,
                            {run: results[run][0] for run in runs}, envelope)


def _chirp_result(flight, export_data, attitude, position, stack, progress) -> SimulationResult:
    """``qft simulate --scenario chirp``: the nominal vehicle, pitch, the default chirp (seed 0) -> chirp.csv."""
    hist, info = fly_chirp(flight, export_data, (1.0,), attitude, position, np.random.default_rng(0), stack,
                           progress)
    c = info["chirp"]
    lines = [f"chirp: nominal vehicle, {c['axis']} axis, attitude {attitude}; a {c['amplitude_nm']:g} N m torque sweep "
             f"{c['omega_start_rad_s']:g} .. {c['omega_stop_rad_s']:g} rad/s injected at the actuator command, gyro "
             f"noise {c['gyro_noise_rad_s']:g} rad/s (seed 0)",
             f"true plant (torque -> angle, linearized at hover): {info['cases'][0]['true_plant']}",
             "identify it: qft identify DIR/chirp.csv --axis pitch --out plant.csv"]
    metrics = dict(info, seed=0)
    return SimulationResult("chirp", None, tuple(lines), metrics, {"chirp.csv": chirp_table(hist)}, {},
                            {(attitude, position): hist}, None)


def render_simulation(result: SimulationResult) -> dict:
    """The figures ``qft simulate`` writes, as ``file stem -> matplotlib Figure`` (matplotlib imported here).

    The stems take the format's suffix when saved (``step_envelope`` -> ``step_envelope.png``).

    Parameters
    ----------
    result : SimulationResult
        From :func:`run_simulation`.

    Returns
    -------
    dict
        ``step_envelope`` (step), ``disturbance_pitch`` (disturbance), ``chirp`` (chirp), or
        ``trajectory_xy``, ``attitude`` and ``controls`` (square).
    """
    from ..plotting import plot_all_cases, plot_step_envelope, plot_time_series, plot_trajectories

    deg = 57.29577951308232       # 180/pi, as the figures have always been scaled
    hist = result.history
    if result.scenario == "step":
        e = result.envelope
        assert e is not None, "a step result carries its envelope"
        ax = plot_step_envelope(e.t_s, e.responses, e.lower, e.upper,
                                title="normalized nonlinear pitch steps (5, 15, 25 deg) vs TL/TU")
        return {"step_envelope": ax.figure}
    if result.scenario == "chirp":
        axis = result.metrics["chirp"]["axis"]
        h = {"t": hist["chirp_time_s"], "inj": hist["chirp_injection"], "u": hist["chirp_actuator"],
             "rate": hist["chirp_rate_rad_s"], "angle": hist["chirp_angle_rad"] * deg}
        ax = plot_time_series(h, [("inj", "injected torque (N m)"), ("u", "actuator command (N m)"),
                                  ("rate", f"measured {axis} rate (rad/s)"), ("angle", f"measured {axis} (deg)")],
                              title=f"closed-loop chirp experiment ({axis}, nominal vehicle)")
        return {"chirp": ax.figure}
    if result.scenario == "disturbance":
        sm = result.metrics.get("summary", {})
        t0, hang = sm.get("release_s"), sm.get("hang_s")
        events = [] if t0 is None else [(t0, "release"), (t0 + hang, "removal starts")]
        att = None if t0 is None else (t0, t0 + sm["attenuation_s_max"])
        ax = plot_all_cases(hist, "pitch", title="pitch under the 100 g pendulum disturbance", scale=deg,
                            ylabel="pitch (deg)", events=events, attenuation=att)
        return {"disturbance_pitch": ax.figure}
    mid = hist["x"].shape[0] // 2
    return {
        "trajectory_xy": plot_trajectories(hist, title="square trajectory at 5 m, QFT-fuzzy").figure,
        "attitude": plot_time_series(hist, [("roll_d", "roll desired"), ("roll", "roll"),
                                                ("pitch_d", "pitch desired"), ("pitch", "pitch")],
                                         scale=deg, ylabel="deg", title="attitude tracking (nominal-like case)",
                                         case=mid).figure,
        "controls": plot_time_series(hist, [("U1", "U1 (N)"), ("U2", "U2 (N m)"), ("U3", "U3 (N m)"),
                                                ("U4", "U4 (N m)")], title="control signals", case=mid).figure,
    }
