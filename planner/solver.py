"""A small projected, preconditioned L-BFGS for the trajectory objective.

Why not scipy's L-BFGS-B: a replan has a budget of about ten cost evaluations, and its line
search spends two to four per iteration. Here the search direction is L-BFGS with the
*smoothness Hessian* as the initial inverse-Hessian model (CHOMP's covariant gradient: a step
spreads over neighbouring waypoints instead of kinking one), steps are capped in joint space
(a trust region in radians), box bounds are kept by projection, and an Armijo backtracking
search usually accepts the first trial, so one iteration costs about one evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class SolveResult:
    """Solver outcome: the point, its value, iterations and function evaluations."""

    x: np.ndarray
    f: float
    iterations: int
    evaluations: int
    message: str


def minimize_lbfgs(
    fun: Callable[[np.ndarray], tuple[float, np.ndarray]],
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    precondition: Callable[[np.ndarray], np.ndarray],
    max_evals: int,
    max_step: float = 0.25,
    memory: int = 8,
    ftol: float = 1e-7,
) -> SolveResult:
    """Minimise ``fun`` (returning value, gradient) within [lower, upper] from ``x0``.

    ``precondition(g)`` applies the initial inverse-Hessian model to a gradient. Stops after
    ``max_evals`` evaluations, when a step no longer decreases the value by a relative
    ``ftol``, or when the projected gradient vanishes.
    """
    x = np.clip(np.asarray(x0, dtype=np.float64), lower, upper)
    f, g = fun(x)
    evals = 1
    S: list[np.ndarray] = []
    Y: list[np.ndarray] = []
    it = 0
    message = "max evaluations"
    while evals < max_evals:
        # Variables held at a bound by a gradient pushing outwards are frozen this step.
        free = ~(((x <= lower) & (g > 0)) | ((x >= upper) & (g < 0)))
        gf = np.where(free, g, 0.0)
        if not np.any(gf):
            message = "projected gradient zero"
            break
        d = -_two_loop(gf, S, Y, precondition)
        d = np.where(free, d, 0.0)
        if np.dot(d, gf) >= 0:
            # Not a descent direction (curvature pairs went stale at the bounds): restart.
            S.clear()
            Y.clear()
            d = -np.where(free, precondition(gf), 0.0)
        big = np.max(np.abs(d))
        if big > max_step:
            d *= max_step / big
        step = 1.0
        accepted = False
        while evals < max_evals:
            x_new = np.clip(x + step * d, lower, upper)
            f_new, g_new = fun(x_new)
            evals += 1
            if f_new <= f + 1e-4 * np.dot(g, x_new - x):
                accepted = True
                break
            step *= 0.25
        if not accepted:
            message = "line search failed" if evals < max_evals else "max evaluations"
            break
        it += 1
        s, y = x_new - x, g_new - g
        if np.dot(s, y) > 1e-12 * np.dot(y, y):
            S.append(s)
            Y.append(y)
            if len(S) > memory:
                S.pop(0)
                Y.pop(0)
        decrease = f - f_new
        x, f, g = x_new, f_new, g_new
        if decrease <= ftol * max(abs(f), 1e-12):
            message = "converged"
            break
    return SolveResult(x, float(f), it, evals, message)


def _two_loop(g, S, Y, precondition) -> np.ndarray:
    if not S:
        return precondition(g)
    q = g.copy()
    alphas = []
    rhos = [1.0 / np.dot(y, s) for s, y in zip(S, Y, strict=True)]
    for s, y, rho in zip(reversed(S), reversed(Y), reversed(rhos), strict=True):
        a = rho * np.dot(s, q)
        alphas.append(a)
        q -= a * y
    # Scale the preconditioner by the newest curvature pair, as plain L-BFGS scales identity.
    s, y = S[-1], Y[-1]
    Hy = precondition(y)
    gamma = np.dot(s, y) / max(np.dot(y, Hy), 1e-300)
    r = gamma * precondition(q)
    for s, y, rho, a in zip(S, Y, rhos, reversed(alphas), strict=True):
        b = rho * np.dot(y, r)
        r += s * (a - b)
    return r
