"""Named input limits, each with its reason, and the work estimate of a problem.

Every limit here is a size no real QFT problem comes near; each exists so
that a malformed or hostile input is refused at once with a message that
says what to change, instead of running out of memory, recursing without
end or computing a meaningless answer.  :func:`check_work` is called at the
top of :func:`qft.bounds.compute_bounds` and :func:`qft.check.check_design`.

Example
-------
>>> estimate_work(37, 10, 361).peak_bytes < 100e6
True
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import SpecError

__all__ = ["MAX_BOUND_VALUES", "BLOCK_BYTES_PER_VALUE",
    "MAX_SPEC_BYTES", "MAX_YAML_ALIASES", "MAX_YAML_NODES", "MAX_YAML_DEPTH", "MAX_NAME_LENGTH",
    "MAX_POINTS_PER_PARAMETER", "MAX_PARAMETERS", "MAX_PLANTS", "MAX_FREQUENCIES", "MIN_OMEGA_RAD_S",
    "MAX_OMEGA_RAD_S", "MAX_SPECS", "MAX_ELEMENTS", "MIN_FREE", "MAX_FREE", "MIN_ELEMENT_VALUE",
    "MAX_ELEMENT_VALUE", "MAX_EXPRESSION_LENGTH", "MAX_EXPRESSION_DEPTH", "MAX_EXPONENT", "MAX_DEGREE",
    "MAX_COEFFICIENT", "MAX_WORK_BYTES", "BYTES_PER_VALUE", "REFINE_POINTS", "Work",
    "estimate_work", "check_work", "check_problem_work", "check_bounds_work", "check_check_work",
]

# --- the spec file --------------------------------------------------------
#: The biggest spec file read (bytes).  The shipped specs are under 3 kB; a
#: spec is a hand-written text, and 1 MiB bounds the parser's time and memory.
MAX_SPEC_BYTES = 1 << 20
#: Alias uses (``*name``) in one YAML document.  A spec needs few or none;
#: a "billion laughs" bomb needs many.
MAX_YAML_ALIASES = 100
#: Values in a YAML document counting every alias expanded: refuses an alias
#: bomb while it is composed (the shipped specs hold ~100 values).
MAX_YAML_NODES = 100_000
#: Nesting depth of a YAML document.  A spec is 4 levels deep; PyYAML's
#: composer recurses, so this keeps it far from Python's recursion limit.
MAX_YAML_DEPTH = 64
#: Characters of ``name`` (printed in titles and reports).
MAX_NAME_LENGTH = 200

# --- the problem ----------------------------------------------------------
#: Sample points of one parameter.  A template boundary is resolved by tens
#: of points; 1000 is far beyond any use and keeps the grid build bounded.
MAX_POINTS_PER_PARAMETER = 1000
#: Plants in the set (grid product plus the nominal).  10^4 plants (e.g. 100 x
#: 100) must pass; the plant table, templates (n_plants x n_freqs complex) and
#: the per-plant stability test grow linearly, and 10^5 keeps the set itself
#: under ~100 MB.  The bound engine works in blocks (memory bounded) and its
#: work is limited by MAX_BOUND_VALUES.
MAX_PLANTS = 100_000
#: Design frequencies.  QFT designs use 5 to 20; every one multiplies the
#: bound engine's work.
MAX_FREQUENCIES = 200
#: Range of a design frequency (rad/s): from one cycle in ~72 days to ~160 MHz.
#: Beyond these, ``s^n`` terms of ordinary degree overflow or underflow double
#: precision and the dense check grid (a decade further each side) loses meaning.
MIN_OMEGA_RAD_S = 1e-6
MAX_OMEGA_RAD_S = 1e9
#: Specs in one file (each is one pass of the bound engine).
MAX_SPECS = 50
#: Parameters of the plant: numpy broadcasts at most 64 arrays at once, and a
#: physical model has a handful.
MAX_PARAMETERS = 32
#: Elements in one controller or prefilter list.
MAX_ELEMENTS = 100
#: Range of a ``{free: [lo, hi]}`` search interval: the search works on a log
#: scale, and 24 decades of span is already far wider than any meaningful
#: controller parameter; the ends keep ``lo^2``, ``hi^2`` finite and normal.
MIN_FREE = 1e-12
MAX_FREE = 1e12
#: Magnitude range of a controller element's number (a corner frequency in
#: rad/s, a gain, a damping ratio, a PID gain): the same 24 decades, so
#: ``(s/w)^2`` and ``1/w^2`` stay finite and normal in double precision.
MIN_ELEMENT_VALUE = 1e-12
MAX_ELEMENT_VALUE = 1e12

# --- expressions ----------------------------------------------------------
#: Characters of one expression (the longest shipped one has ~60).
MAX_EXPRESSION_LENGTH = 10_000
#: Nesting depth of an expression (parentheses, unary signs, power chains,
#: ``exp``).  The parser and evaluators recurse once per level; 100 keeps
#: them far from Python's recursion limit.
MAX_EXPRESSION_DEPTH = 100
#: Largest ``|n|`` of an integer power ``x^n`` of an expression in ``s`` or of
#: a parameter: every physical model has small orders, and a bigger power is
#: either a typo or an attempt at a huge polynomial.
MAX_EXPONENT = 64
#: Largest numerator or denominator degree of the rational form.  Poles come
#: from ``np.roots`` (eigenvalues of the companion matrix); beyond ~200 the
#: roots of a polynomial in double precision are meaningless, and the matrix
#: is O(n^2) memory and O(n^3) time.
MAX_DEGREE = 200
#: Largest coefficient magnitude of a rational form's numerator or denominator.
#: The closed-loop pole test multiplies the controller's and each plant's
#: polynomials and adds them (``num(C P) + den(C P)``); with both under 1e100
#: the result (up to 200 terms of 1e200) stays finite, so ``np.roots`` never
#: sees an infinite coefficient.
MAX_COEFFICIENT = 1e100

# --- work of the bound engine and the checker -----------------------------
#: Peak memory allowed for the bound engine or the checker (bytes).  Any
#: accepted problem stays under about 2 GB; 10^4 plants x 10 frequencies x
#: 361 phases with weight specs (1.74 GB measured) passes.
MAX_WORK_BYTES = 2.0e9
#: Peak bytes per value of the biggest (rows x phases) arrays of the bound
#: engine, measured with tracemalloc on 10^4 plants x 10 frequencies x 361
#: phases: 48.2 for the stability spec (several float64 temporaries of the
#: quadratic's coefficients, discriminant and roots live at once; other weight
#: specs measured 18.7).  Tracking works on plant pairs (every plant against
#: every hull vertex of the template): 18.2 measured on 901 plants.  The
#: checker (plants x dense grid points, refinement included): 36 measured on
#: 10^4 plants x 1000 points (785 MB), 58 on 2501 plants x 5000 points.
BYTES_PER_VALUE = {"bounds": 48.0, "tracking": 20.0, "check": 60.0}
#: The bound engine evaluates its rows (plants, or plant pairs for tracking)
#: in blocks of ``qft.bounds.BLOCK_VALUES`` rows x phases, so its memory no
#: longer grows with the plant count: ~50 bytes per value of one block, plus
#: the template.  Measured: 10^4 plants x 10 frequencies x 361 phases, every
#: pitch spec including tracking, 321 MB peak RSS (12.8 s).  What grows is the
#: time: rows x phases in all.  This machine does ~5e7 values per second, so
#: MAX_BOUND_VALUES (~3 minutes of bound computation) caps the work.
MAX_BOUND_VALUES = 1.0e10
#: Bytes per value of one block of the bound engine (measured 48.2, rounded up).
BLOCK_BYTES_PER_VALUE = 50.0
#: Points the checker's refinement adds to its dense grid (3 rounds x 8 peaks x 48 points).
REFINE_POINTS = 3 * 8 * 48


@dataclass(frozen=True)
class Work:
    """Estimated size of the biggest arrays: ``values`` (floats), ``peak_bytes``, and which step."""

    values: float
    peak_bytes: float
    what: str

    def describe(self) -> str:
        return f"~{self.values:.2g} values ({_gb(self.peak_bytes)})"


def _gb(n):
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


def estimate_work(n_plants, n_freqs, n_phases=None, dense_points=None, hull_vertices_estimate=None,
                  tracking=False):
    """Estimate the biggest arrays of the bound engine (``n_phases``) or the checker (``dense_points``).

    Parameters
    ----------
    n_plants, n_freqs : int
        Plants in the set and design frequencies (of the spec that uses most).
    n_phases : int, optional
        Phase grid points of the bound engine (361 for a 1 deg step).
    dense_points : int, optional
        Dense check grid points (the refinement adds :data:`REFINE_POINTS`).
    hull_vertices_estimate : int or sequence of int, optional
        Convex-hull vertices of the template at each frequency (tracking
        works on plant pairs: every plant against every hull vertex).
        Default: ``min(n_plants, 4 n_plants^0.25 + 4)``, which holds for grid
        templates (10^4-plant templates measured 14 to 25 vertices).
    tracking : bool
        Estimate a tracking spec (plant pairs) instead of a weight spec.

    Returns
    -------
    Work
        ``values`` is the element count of the biggest array, ``peak_bytes``
        the estimated peak memory (:data:`BYTES_PER_VALUE` per value).

    Example
    -------
    >>> estimate_work(10001, 10, 361).peak_bytes < MAX_WORK_BYTES
    True
    """
    from .bounds import BLOCK_VALUES

    n_plants, n_freqs = max(int(n_plants), 1), max(int(n_freqs), 1)
    best = Work(0.0, 0.0, "bounds")
    if n_phases is not None:
        # blocked engine: one block of rows x phases at a time, plus the template and the merged holes
        fixed = 64.0 * n_plants * n_freqs + 300.0 * n_freqs * int(n_phases)
        if tracking:
            if hull_vertices_estimate is None:
                h = min(n_plants, int(4 * n_plants ** 0.25) + 4) * n_freqs
            elif isinstance(hull_vertices_estimate, (int, float)):
                h = float(hull_vertices_estimate) * n_freqs
            else:
                h = float(sum(hull_vertices_estimate))
            values = float(n_plants) * h * int(n_phases)
            block = min(values, BLOCK_VALUES)
            best = Work(values, block * BLOCK_BYTES_PER_VALUE + fixed, "tracking")
        else:
            values = float(n_plants) * n_freqs * int(n_phases)
            block = min(values, BLOCK_VALUES)
            best = Work(values, block * BLOCK_BYTES_PER_VALUE + fixed, "bounds")
    if dense_points is not None:
        values = float(n_plants) * (int(dense_points) + n_freqs + REFINE_POINTS)
        check = Work(values, values * BYTES_PER_VALUE["check"], "check")
        if check.peak_bytes > best.peak_bytes:
            best = check
    return best


def check_work(n_plants, n_freqs, n_phases=None, dense_points=None, hull_vertices_estimate=None,
               tracking=False, limit_bytes=MAX_WORK_BYTES):
    """:func:`estimate_work`, raising :class:`SpecError` when its peak exceeds ``limit_bytes``.

    Example
    -------
    >>> check_work(10**5, 200, 3601)                  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    qft.errors.SpecError: the bounds would take ~7.2e+10 evaluations ...
    """
    work = estimate_work(n_plants, n_freqs, n_phases, dense_points, hull_vertices_estimate, tracking)
    if work.what != "check" and work.values > MAX_BOUND_VALUES:
        kind = "tracking bounds (plant pairs)" if work.what == "tracking" else "bounds"
        raise SpecError(f"the {kind} would take ~{work.values:.2g} evaluations ({n_plants} plants x {n_freqs} "
                        f"frequencies x {n_phases} phases{' x hull vertices' if work.what == 'tracking' else ''}), "
                        f"about {work.values / 5e7 / 60:.0f} min here; the limit is {MAX_BOUND_VALUES:.2g} "
                        "(about 3 min): reduce plant points, frequencies or use a coarser --phase-step")
    if work.peak_bytes > limit_bytes:
        limit_values = limit_bytes / BYTES_PER_VALUE[work.what]
        if work.what == "check":
            hint = "reduce plant points or the dense grid's points"
            shape = f"{n_plants} plants x {int(dense_points) + n_freqs + REFINE_POINTS} grid points"
            step = "check"
        else:
            hint = "reduce plant points, frequencies or use a coarser --phase-step"
            shape = f"{n_plants} plants x {n_freqs} frequencies x {n_phases} phases"
            step = "bounds"
            if work.what == "tracking":
                hint += "; tracking bounds work on plant pairs (every plant against every template hull vertex)"
                step = "tracking bounds"
        raise SpecError(f"the {step} would need {work.describe()}; the limit is {limit_values:.2g} "
                        f"(about {_gb(limit_bytes)}): {hint} ({shape})")
    return work


def check_problem_work(problem, n_phases=None, dense_points=None, templates=None):
    """:func:`check_work` for a :class:`qft.spec.Problem`, spec by spec (the engine runs one at a time).

    For tracking, the template hull sizes are computed (cheaply) from
    ``templates`` or the plant set, unless the set is small anyway.
    Returns the largest :class:`Work`.
    """
    import numpy as np

    n_plants = problem.plant.n_plants
    omega = np.asarray(problem.frequencies, dtype=float)
    worst = Work(0.0, 0.0, "bounds")
    for spec in problem.specs:
        n_freqs = omega.size if spec.frequencies is None else len(spec.frequencies)
        hulls = None
        if n_phases is not None and spec.type == "tracking":
            # an upper bound first; compute the real hull sizes only when it matters
            rough = estimate_work(n_plants, n_freqs, n_phases, None, n_plants, True)
            if rough.peak_bytes > MAX_WORK_BYTES:
                hulls = _hull_sizes(problem, spec, omega, templates)
        work = check_work(n_plants, n_freqs, n_phases, None, hulls, spec.type == "tracking")
        worst = work if work.peak_bytes > worst.peak_bytes else worst
    if dense_points is not None:
        work = check_work(n_plants, omega.size, None, dense_points)
        worst = work if work.peak_bytes > worst.peak_bytes else worst
    return worst


def _hull_sizes(problem, spec, omega, templates):
    import numpy as np

    from .bounds import hull_vertices

    at = np.flatnonzero(spec.applies(omega))
    if templates is not None and np.array_equal(np.asarray(templates.omega), omega):
        P = np.asarray(templates.values)[:, at]
    else:
        P = problem.plant.freqresp(omega[at])
    with np.errstate(all="ignore"):
        q = P[0][None, :] / P
    return [len(hull_vertices(q[:, j])) for j in range(at.size)]


def check_bounds_work(problem, phase_step_deg=1.0, templates=None):
    """Refuse (:class:`SpecError`) a bound computation whose peak memory would exceed :data:`MAX_WORK_BYTES`.

    Called first in :func:`qft.bounds.compute_bounds`.  An invalid phase
    step is left for :func:`qft.bounds.phase_grid` to report.
    """
    try:
        step = float(phase_step_deg)
    except (TypeError, ValueError):
        return None
    if not step > 0 or step != step or step == float("inf"):
        return None
    return check_problem_work(problem, n_phases=int(round(360.0 / max(step, 1e-9))) + 1, templates=templates)


def check_check_work(problem, points=1000):
    """Refuse (:class:`SpecError`) a check whose dense-grid arrays would exceed :data:`MAX_WORK_BYTES`.

    Called first in :func:`qft.check.check_design`.
    """
    try:
        n = int(points)
    except (TypeError, ValueError, OverflowError):
        return None
    return check_problem_work(problem, dense_points=max(n, 1))
