"""Shrinking horizon: the fixed-final-time problem re-solved from a later step, shapes unchanged.

A problem of horizon ``N`` re-solved at step ``k`` (``0 <= k < N``) from the state ``xi`` at that
step plans the remaining ``N - k`` steps to the original final time. Its arrays keep the original
shapes (``N + 1`` states, ``N`` inputs), so the compiled solvers (:mod:`.fused`, iLQR) never
recompile. Step ``j`` of the re-solve is the original step ``k + j``; each cost and constraint
stays at its original time step:

- ``Q'_j = Q_{k+j}``, ``g'_j = g_{k+j}`` for ``j <= N - k``;
- a state constraint that held at original step ``t`` holds at ``j = t - k`` (steps ``t < k`` have
  elapsed and are dropped);
- the ``k`` steps past the final time (``j > N - k``) are masked: ``Q'_j = 0`` (and ``Qx'_j = 0``), no
  constraint, so
  they cost nothing but the input cost pulling their inputs to ``u_ref`` and do not change the
  optimal plan of steps ``0 .. N - k``.

``final_index(N, k) = N - k`` is the re-solve's index of the original final time. A warm start
at the same original indices is the previous plan (and duals) advanced by the steps between the
two starts: :func:`~.admm.shift_plan` for inputs and duals alike (the terminal multiplier moves
with its step, unlike the receding horizon's :meth:`~.admm.DualStart.shifted`).
"""

from __future__ import annotations

import numpy as np

from .problem import Problem
from .result import DualStart, shift_plan

__all__ = ["advance", "final_index", "shifted_duals", "check_start"]


def check_start(problem: Problem, k: int) -> int:
    """``k`` as an int in ``0 .. N - 1`` (a re-solve plans at least one step); ValueError otherwise."""
    if isinstance(k, bool) or int(k) != k or not 0 <= int(k) < problem.N:
        raise ValueError(f"a shrinking-horizon re-solve starts at a step in 0..{problem.N - 1}, got {k}")
    return int(k)


def final_index(N: int, k: int) -> int:
    """The index, in the re-solve that starts at original step ``k``, of the final time ``N``."""
    return int(N) - int(k)


def advance(problem: Problem, k: int, x0=None) -> Problem:
    """``problem`` re-solved from original step ``k`` (state ``x0``, default ``problem.x0``): its
    time-indexed costs and constraints moved ``k`` steps earlier, the ``k`` steps past the final
    time masked (zero state cost, unconstrained). ``k = 0`` returns ``problem`` (with ``x0``)."""
    k = check_start(problem, k)
    x0 = problem.x0 if x0 is None else np.asarray(x0, dtype=float)
    if k == 0:
        return problem.replace(x0=x0)
    N = problem.N
    last = N - k  # the final time's index
    Q = np.zeros_like(np.asarray(problem.Q, dtype=float))
    Q[: last + 1] = np.asarray(problem.Q, dtype=float)[k:]
    g = np.empty_like(np.asarray(problem.goal_ref, dtype=float))
    g[: last + 1] = np.asarray(problem.goal_ref, dtype=float)[k:]
    g[last + 1:] = np.asarray(problem.goal_ref, dtype=float)[-1]
    cons = tuple(type(c)(G=c.G, h=c.h, steps=tuple(sorted(t - k for t in c.steps if t >= k)), name=c.name)
                 for c in problem.state_constraints)
    Qx = None
    if problem.Qx is not None:
        Qx = np.zeros_like(np.asarray(problem.Qx, dtype=float))
        Qx[: last + 1] = np.asarray(problem.Qx, dtype=float)[k:]
    return problem.replace(x0=x0, Q=Q, goal_ref=g, state_constraints=cons, Qx=Qx)


def shifted_duals(start: DualStart, steps: int) -> DualStart:
    """Duals of a re-solve advanced by ``steps`` to the next one's indices (every multiplier,
    the terminal one included, stays at its original time step)."""
    return DualStart(shift_plan(start.v, steps), None if start.w is None else shift_plan(start.w, steps), start.rho)
