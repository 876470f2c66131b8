"""Tuning a position controller's gains on the nominal vehicle, the same way for every controller.

The thesis compares its fuzzy position controller (section 4.2, Table 3) with ArduCopter's
(Table 5) after tuning the fuzzy one by simulation; a fair comparison tunes both the same way.
:func:`tune_position` tunes one position controller in the square flight on the nominal vehicle
with scipy's differential evolution: every generation (a population of parameter vectors) is one
batched run (:func:`qft.flight.batch.run_batched`, one group per vector, so that each vector's
square waits only for its own flight), the same optimizer settings, seed and number of
simulated flights for every controller.

What is tuned (the structure is kept):

- ``fuzzy``: the X and Y controllers' scalings (identical, as the thesis's are): the error and
  rate membership steps (input scalings) and the output step (output scaling; the output
  saturates at two steps, i.e. it is also the lean limit).  Table 3's rules, the triangle sets,
  min/max inference and the centre of area are unchanged; Z keeps the flight spec's scalings.
- ``ardupilot``: the ArduCopter-style cascade's horizontal position P, velocity P and lean-angle
  limit; the altitude gains keep the flight spec's values.

Three parameters each, searched on a log scale within :data:`SPACES`.  The objective
(:func:`objective`) is the thesis's Table 5 figure: the mean of the X and Y MSE (eq. 22a, m^2)
of the square flight (the flight spec's ``scenarios.square``).

Example
-------
>>> from qft.flight.tune import tune_position, TuneSettings          # doctest: +SKIP
>>> r = tune_position(flight, export, "fuzzy", TuneSettings(seed=0))  # doctest: +SKIP
>>> r.flights, r.best_objective <= r.start_objective                  # doctest: +SKIP
(240, True)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SpecError
from .metrics import mse, scenario_metrics
from .model import family
from .scenarios import scenario_from_spec

__all__ = ["SPACES", "TuneSettings", "TuneProgress", "TuneResult", "FamilyRow", "objective", "start_vector",
           "with_parameters", "evaluate_batched", "evaluate_reference", "tune_position", "fly_family"]

#: Tuned parameters per position controller: ``(name, lower, upper)`` in the flight spec's units
#: (searched on a log scale).  The fuzzy output step's range gives the same lean limits
#: (2 output steps, 10 .. 40 deg) as the cascade's.
SPACES: dict[str, tuple[tuple[str, float, float], ...]] = {
    "fuzzy": (("error_step_m", 0.5, 10.0), ("rate_step_m_s", 0.2, 5.0), ("output_step_deg", 5.0, 20.0)),
    "ardupilot": (("pos_p", 0.2, 5.0), ("vel_p", 0.5, 8.0), ("max_tilt_deg", 10.0, 40.0)),
}
#: The objective of a flight that leaves the square (a non-finite MSE), m^2.
DIVERGED = 1e6
#: What :func:`objective` measures (for reports).
OBJECTIVE = ("mean of the X and Y MSE (eq. 22a, m^2) of the square flight on the nominal vehicle "
             "(Table 5's 'average MSE')")


@dataclass(frozen=True)
class TuneSettings:
    """Differential-evolution settings (scipy.optimize.differential_evolution), the same for every controller.

    Attributes
    ----------
    popsize : int
        Population multiplier: ``popsize * 3`` vectors per generation.
    generations : int
        Generations after the initial population (``maxiter``); with ``tol = atol = 0`` every one runs,
        so a tuning flies ``popsize * 3 * (generations + 1)`` flights unless the budget stops it.
    seed : int
        The optimizer's seed (initial Latin hypercube and mutations).
    mutation, recombination : float or tuple
        DE's differential weight (dithered over a tuple's range) and crossover probability.
    strategy : str
        DE strategy.
    budget_s : float
        Wall-time budget (s): no generation starts that the last one's duration says would end past it
        (the initial population always flies).
    """

    popsize: int = 8
    generations: int = 9
    seed: int = 0
    mutation: tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    strategy: str = "best1bin"
    budget_s: float = 600.0

    def to_dict(self) -> dict:
        return {"optimizer": "scipy.optimize.differential_evolution", "strategy": self.strategy,
                "popsize": self.popsize, "generations": self.generations, "seed": self.seed,
                "mutation": list(self.mutation), "recombination": self.recombination, "tol": 0.0, "atol": 0.0,
                "polish": False, "init": "latinhypercube (the start vector replaces one member)",
                "updating": "deferred (one batched run per generation)", "budget_s": self.budget_s,
                "search": "log10 of each parameter within its bounds"}


@dataclass(frozen=True)
class TuneProgress:
    """Reported after every generation: its index (0: the initial population), flights so far, best, wall time."""

    generation: int
    flights: int
    best_objective: float
    elapsed_s: float


@dataclass(frozen=True)
class TuneResult:
    """One tuning: the start and best parameter vectors with their objectives, flights flown, time taken.

    Attributes
    ----------
    position, attitude : str
        The position controller tuned and the attitude loop it flew with.
    names : tuple of str
        Parameter names (:data:`SPACES`), in the flight spec's units.
    start, best : tuple of float
        The flight spec's values and the best vector found.
    start_objective, best_objective : float
        :func:`objective` of each (m^2).
    flights : int
        Simulated flights (one per objective evaluation).
    generations : int
        Generations run after the initial population.
    elapsed_s : float
        Wall time (s).
    budget_exhausted : bool
        Whether the time budget stopped the run before its generations were done.
    history : tuple of float
        Best objective after the initial population and after each generation.
    settings : TuneSettings
    """

    position: str
    attitude: str
    names: tuple[str, ...]
    start: tuple[float, ...]
    start_objective: float
    best: tuple[float, ...]
    best_objective: float
    flights: int
    generations: int
    elapsed_s: float
    budget_exhausted: bool
    history: tuple[float, ...]
    settings: TuneSettings = field(default_factory=TuneSettings)

    @property
    def parameters(self) -> dict[str, float]:
        """The best vector by name."""
        return dict(zip(self.names, self.best))

    def to_dict(self) -> dict:
        return {"position": self.position, "attitude": self.attitude, "objective": OBJECTIVE,
                "start": dict(zip(self.names, self.start)), "start_objective": self.start_objective,
                "best": self.parameters, "best_objective": self.best_objective, "flights": self.flights,
                "generations": self.generations, "elapsed_s": self.elapsed_s,
                "budget_exhausted": self.budget_exhausted, "history": list(self.history),
                "settings": self.settings.to_dict()}


# ---------------------------------------------------------------- parameters <-> flight spec

def _space(position: str):
    if position not in SPACES:
        raise SpecError(f"position: expected one of {', '.join(SPACES)}, got {position!r}")
    return SPACES[position]


def start_vector(flight: Mapping, position: str) -> tuple[float, ...]:
    """The flight spec's values of the tuned parameters (the cascade's lean limit defaults to 30 deg)."""
    if position == "fuzzy":
        fx = flight["fuzzy"]["x"]
        return tuple(float(fx[k]) for k, _, _ in _space(position))
    pos = (flight.get("baseline") or {}).get("position", {})
    defaults = {"pos_p": 1.0, "vel_p": 2.0, "max_tilt_deg": 30.0}
    return tuple(float(pos.get(k, defaults[k])) for k, _, _ in _space(position))


def with_parameters(flight: Mapping, position: str, values: Sequence[float]) -> dict:
    """A copy of ``flight`` (shallow, the changed blocks new) with the tuned parameters set to ``values``."""
    names = [k for k, _, _ in _space(position)]
    if len(values) != len(names):
        raise ValueError(f"{position}: expected {len(names)} values ({', '.join(names)}), got {len(values)}")
    out = dict(flight)
    vals = {k: float(v) for k, v in zip(names, values)}
    if position == "fuzzy":
        fz = dict(flight["fuzzy"])
        fz["x"] = dict(fz["x"], **vals)
        fz["y"] = dict(fz["y"], **vals)            # X and Y identical (section 4.2)
        out["fuzzy"] = fz
    else:
        base = dict(flight.get("baseline") or {})
        base["position"] = dict(base.get("position", {}), **vals)
        out["baseline"] = base
    return out


def objective(hist: Mapping[str, np.ndarray]) -> np.ndarray:
    """Per flight (row): the mean of the X and Y MSE (eq. 22a, m^2); :data:`DIVERGED` where not finite."""
    j = 0.5 * (mse(hist["xd"], hist["x"]) + mse(hist["yd"], hist["y"]))
    return np.where(np.isfinite(j), j, DIVERGED)


# ---------------------------------------------------------------- evaluation

def _nominal(flight: Mapping):
    return family(flight["vehicle"], 1, 1, 0.0)[0]


def evaluate_batched(flight: Mapping, export_data: Mapping, attitude: str, position: str,
                     vectors: np.ndarray, stack=None) -> np.ndarray:
    """:func:`objective` of every parameter vector ``vectors (k, 3)`` on the nominal vehicle, one batched run.

    Each vector is its own group (its own square set point, which waits only for its own flight).
    """
    from .batch import Group, run_batched
    from .run import _controllers

    veh = _nominal(flight)
    groups = []
    for v in np.atleast_2d(vectors):
        fl = with_parameters(flight, position, v)
        att, pos = _controllers(fl, 1, export_data, attitude, position, stack, compiled=True)
        groups.append(Group(veh, att, pos, scenario_from_spec("square", fl["scenarios"])))
    hists = run_batched(groups)
    return np.array([float(objective(h)[0]) for h in hists])


def evaluate_reference(flight: Mapping, export_data: Mapping, attitude: str, position: str,
                       vector: Sequence[float], stack=None) -> float:
    """:func:`objective` of one vector by the per-case reference loop (:func:`qft.flight.run.run_scenario`)."""
    from .run import _controllers, run_scenario

    fl = with_parameters(flight, position, vector)
    veh = _nominal(fl)
    att, pos = _controllers(fl, 1, export_data, attitude, position, stack, compiled=False)
    h = run_scenario("square", veh, att, pos, scenario_from_spec("square", fl["scenarios"]))
    return float(objective(h)[0])


# ---------------------------------------------------------------- the tuner

def tune_position(flight: Mapping, export_data: Mapping, position: str, settings: TuneSettings | None = None,
                  attitude: str = "qft", progress: Callable[[TuneProgress], None] | None = None,
                  stack=None) -> TuneResult:
    """Tune ``position``'s parameters (:data:`SPACES`) for :func:`objective` by differential evolution.

    Parameters
    ----------
    flight : mapping
        A loaded flight spec (:func:`qft.flight.spec.load_flight_spec`); its square scenario is flown.
    export_data : mapping
        The design's export (the QFT attitude loop's filters), as :func:`qft.flight.run.fly_many` takes.
    position : str
        ``'fuzzy'`` or ``'ardupilot'``.
    settings : TuneSettings, optional
        Optimizer settings and time budget (default :class:`TuneSettings`).
    attitude : str
        The attitude loop flown (``'qft'``, ``'ardupilot'`` or ``'px4'``).
    progress : callable, optional
        Called with a :class:`TuneProgress` after every generation.
    stack : qft.stack.spec.StackSpec, optional
        A stack design's cascade (``attitude='qft'`` then flies it).

    Returns
    -------
    TuneResult
        The best vector is never worse than the start (the start is a member of the initial population).
    """
    from scipy.optimize import differential_evolution

    s = settings or TuneSettings()
    space = _space(position)
    names = tuple(k for k, _, _ in space)
    lo = np.log10([a for _, a, _ in space])
    hi = np.log10([b for _, _, b in space])
    start = start_vector(flight, position)
    x0 = np.clip(np.log10(start), lo, hi)
    t0 = time.perf_counter()
    state: dict[str, Any] = {"flights": 0, "gen": 0, "best": math.inf, "start_j": None, "last_gen_s": 0.0,
                             "gen_t": t0, "history": [], "stopped": False}

    def fun(xs):                    # xs: (3, k) log10 vectors, as scipy's vectorized mode passes them
        vec = 10.0 ** np.asarray(xs, dtype=float).T
        j = evaluate_batched(flight, export_data, attitude, position, vec, stack)
        state["flights"] += len(j)
        if state["start_j"] is None:            # the start's row of the initial population
            hit = np.flatnonzero(np.all(np.isclose(np.asarray(xs).T, x0, rtol=0, atol=1e-12), axis=1))
            if hit.size:
                state["start_j"] = float(j[hit[0]])
        state["best"] = min(state["best"], float(np.min(j)))
        if not state["history"]:                # the initial population: generation 0
            now = time.perf_counter()
            state["last_gen_s"], state["gen_t"] = now - t0, now
            state["history"].append(state["best"])
            if progress:
                progress(TuneProgress(0, state["flights"], state["best"], now - t0))
        return j

    def callback(intermediate_result):          # after every generation (not after the initial population)
        now = time.perf_counter()
        state["last_gen_s"] = now - state["gen_t"]
        state["gen_t"] = now
        state["gen"] += 1
        state["history"].append(float(intermediate_result.fun))
        if progress:
            progress(TuneProgress(state["gen"], state["flights"], float(intermediate_result.fun), now - t0))
        if state["gen"] < s.generations and now - t0 + state["last_gen_s"] > s.budget_s:
            state["stopped"] = True             # the next generation would end past the budget
            return True
        return False

    res = differential_evolution(fun, list(zip(lo, hi)), strategy=s.strategy, maxiter=s.generations,
                                 popsize=s.popsize, tol=0.0, atol=0.0, mutation=s.mutation,
                                 recombination=s.recombination, rng=s.seed, callback=callback, polish=False,
                                 init="latinhypercube", updating="deferred", vectorized=True, x0=x0)
    start_j = state["start_j"]
    if start_j is None:                          # pragma: no cover - scipy always evaluates x0 first
        start_j = float(evaluate_batched(flight, export_data, attitude, position, np.array([start]), stack)[0])
    best = tuple(float(v) for v in 10.0 ** np.asarray(res.x))
    return TuneResult(position, attitude, names, tuple(float(v) for v in start), float(start_j), best,
                      float(res.fun), int(state["flights"]), int(state["gen"]),
                      time.perf_counter() - t0, bool(state["stopped"]), tuple(state["history"]), s)


# ---------------------------------------------------------------- the family

#: A case whose X, Y or Z tracking MSE (eq. 22a) exceeds this, or is not finite, has left the square (m^2).
LEFT_MSE_M2 = 100.0


def _left(x, y, z) -> np.ndarray:
    """Per case: left the square (an MSE above :data:`LEFT_MSE_M2` or not finite on any position axis)."""
    mse = np.stack([np.asarray(v, dtype=float) for v in (x, y, z)])
    return ~np.all(np.isfinite(mse) & (mse <= LEFT_MSE_M2), axis=0)


@dataclass(frozen=True)
class FamilyRow:
    """One configuration flown on the whole family: per axis the MSE (eq. 22a) mean and worst over the cases.

    Attributes
    ----------
    label : str
    attitude, position : str
    parameters : dict
        The position controller's tuned parameters flown (empty: the flight spec's).
    mse_mean, mse_worst : dict
        ``x_m``, ``y_m``, ``z_m`` (m^2), ``roll_deg``, ``pitch_deg`` (deg^2) -> value.
    avg_dev_mean : dict
        Error average deviation (eq. 22b) per axis, mean over the cases.
    diverged : int
        Cases whose X, Y or Z MSE exceeds :data:`LEFT_MSE_M2` or is not finite (left the square: a case
        that falls or climbs away has left it as surely as one that drifts off sideways).
    cases : int
    per_case : dict
        Axis -> the MSE of every case (the family's order).
    """

    label: str
    attitude: str
    position: str
    parameters: dict
    mse_mean: dict
    mse_worst: dict
    avg_dev_mean: dict
    diverged: int
    cases: int
    per_case: dict = field(default_factory=dict)

    def stayed_mean(self, axis: str) -> float:
        """The MSE of ``axis`` averaged over the cases that did not leave the square (nan if none did not)."""
        ok = ~_left(*(np.asarray(self.per_case[k]) for k in ("x_m", "y_m", "z_m")))
        return float(np.mean(np.asarray(self.per_case[axis])[ok])) if ok.any() else math.nan

    def to_dict(self) -> dict:
        return {"label": self.label, "attitude": self.attitude, "position": self.position,
                "parameters": dict(self.parameters), "mse_mean": dict(self.mse_mean),
                "mse_worst": dict(self.mse_worst), "avg_dev_mean": dict(self.avg_dev_mean),
                "diverged": self.diverged, "cases": self.cases,
                "per_case": {k: list(v) for k, v in self.per_case.items()}}


def fly_family(flight: Mapping, export_data: Mapping,
               configurations: Sequence[tuple[str, str, str, Sequence[float] | None]],
               stack=None, independent: bool = True) -> tuple[FamilyRow, ...]:
    """Fly the flight spec's family (its grid) on the square with each configuration, all in one batched run.

    Parameters
    ----------
    configurations : sequence of (label, attitude, position, values or None)
        ``values``: the tuned parameters of ``position`` (:data:`SPACES` order); ``None`` flies the spec's.
    independent : bool
        Every case flies its own square (its set point waits at a corner for that case only, as
        separate simulations do); ``False``: one set point per configuration waits for all its
        cases (as ``qft simulate`` flies them, so that a case that leaves the square holds the
        others' set point at a corner).

    Returns
    -------
    tuple of FamilyRow
    """
    from .batch import Group, run_batched
    from .run import _controllers

    fam = flight.get("family", {})
    veh, cases = family(flight["vehicle"], fam.get("inertia_points", 6), fam.get("km_points", 6),
                        fam.get("spread", 0.25))
    groups, flights, scen = [], [], []
    for _label, att_name, pos_name, values in configurations:
        fl = flight if values is None else with_parameters(flight, pos_name, values)
        att, pos = _controllers(fl, veh.n, export_data, att_name, pos_name, stack if att_name == "qft" else None,
                                compiled=True)
        if independent:
            one = [veh.select(i) for i in range(veh.n)]
            for v1 in one:
                a1, p1 = _controllers(fl, 1, export_data, att_name, pos_name, stack if att_name == "qft" else None,
                                      compiled=True)
                groups.append(Group(v1, a1, p1, scenario_from_spec("square", fl["scenarios"])))
        else:
            groups.append(Group(veh, att, pos, scenario_from_spec("square", fl["scenarios"])))
        flights.append(fl)
        scen.append(scenario_from_spec("square", fl["scenarios"]))
    hists = run_batched(groups)
    if independent:               # the cases' histories back into one dict per configuration
        per = veh.n
        hists = [{k: np.concatenate([h[k] for h in hists[i * per:(i + 1) * per]]) for k in hists[0]}
                 for i in range(len(configurations))]
    rows = []
    for (label, att_name, pos_name, values), h, sc in zip(configurations, hists, scen):
        m = scenario_metrics("square", h, cases, sc)
        per = m["cases"]
        keys = ("x_m", "y_m", "z_m", "roll_deg", "pitch_deg")
        worst = {k: float(max(c[f"{k}_mse"] for c in per)) for k in keys}
        bad = int(np.sum(_left(*(np.array([c[f"{k}_mse"] for c in per]) for k in ("x_m", "y_m", "z_m")))))
        params = {} if values is None else dict(zip((k for k, _, _ in _space(pos_name)), map(float, values)))
        rows.append(FamilyRow(label, att_name, pos_name, params,
                              {k: m["summary"][k]["mse_mean"] for k in keys}, worst,
                              {k: m["summary"][k]["avg_dev_mean"] for k in keys}, bad, len(per),
                              {k: tuple(float(c[f"{k}_mse"]) for c in per) for k in keys}))
    return tuple(rows)
