"""Independent brute-force oracle for QFT bounds.

It never forms the quadratic: at a fixed phase it evaluates the closed-loop
quantity of every plant directly on a dense magnitude scan of L0, then
refines every change of verdict by bisection.  Tracking uses every plant
(no convex-hull pruning).
"""

import numpy as np


def violation(spec_type, P, P0, W, l, psi):
    """max over plants of (|quantity| - W) (tracking: max|T|/min|T| - W) at L0 = l e^{j psi}."""
    l = np.atleast_1d(np.asarray(l, dtype=float))
    L0 = l[:, None] * np.exp(1j * psi)
    r = (np.asarray(P) / P0)[None, :]
    L = r * L0
    with np.errstate(divide="ignore", invalid="ignore"):
        if spec_type == "stability":
            q = np.abs(L / (1 + L))
        elif spec_type == "output_disturbance":
            q = np.abs(1 / (1 + L))
        elif spec_type == "input_disturbance":
            q = np.abs(np.asarray(P)[None, :] / (1 + L))
        elif spec_type == "control_effort":
            q = np.abs((L0 / P0) / (1 + L))
        elif spec_type == "tracking":
            T = np.abs(L / (1 + L))
            return np.nan_to_num(T.max(axis=1) / T.min(axis=1) - W, nan=np.inf)
        else:
            raise ValueError(spec_type)
    return np.nan_to_num(q.max(axis=1) - W, nan=np.inf)


def brute_force_intervals(spec_type, P, P0, W, psi, db_lo=-200.0, db_hi=300.0, step_db=0.002):
    """Forbidden intervals of |L0| (in dB) found by scan + bisection."""
    db = np.arange(db_lo, db_hi + step_db, step_db)
    l = 10.0 ** (db / 20.0)
    v = violation(spec_type, P, P0, W, l, psi)
    # tri-state with hysteresis: where |v| is at rounding level (e.g. W = 1 and
    # l -> inf, where the quantity tends to W itself) keep the previous verdict
    tol = 1e-13 * max(W, 1.0)
    state = np.where(v > tol, 1, np.where(v < -tol, 0, -1))
    known = np.flatnonzero(state >= 0)
    if known.size == 0:
        return []
    idx = np.maximum.accumulate(np.where(state >= 0, np.arange(state.size), 0))
    state = np.where(state >= 0, state, state[known[0]])
    state = state[idx] if state[0] >= 0 else state
    bad = state.astype(bool)
    edges = np.flatnonzero(bad[1:] != bad[:-1])

    def bisect(a, b):
        fa = violation(spec_type, P, P0, W, a, psi)[0] > 0
        for _ in range(200):
            m = np.sqrt(a * b)
            if m in (a, b):
                break
            if (violation(spec_type, P, P0, W, m, psi)[0] > 0) == fa:
                a = m
            else:
                b = m
        return 20 * np.log10(np.sqrt(a * b))

    points = [bisect(l[i], l[i + 1]) for i in edges]
    out, start = [], (-np.inf if bad[0] else None)
    for e, x in zip(edges, points):
        if bad[e + 1]:
            start = x
        else:
            out.append((start, x))
            start = None
    if start is not None:
        out.append((start, np.inf))
    return out
