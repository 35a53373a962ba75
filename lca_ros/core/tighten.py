"""Constraint tightening: MPC against a plant that is not the solver's model plans inside its sets.

The plant is not the solvers' model ``f`` (mismatch, integrator, physics, a state the model lacks, noise):
a plan on a state constraint's boundary is crossed by the first deviation that points outward (seen:
unicycle-corridor, shrinking MPC, the RK4 plant). The planner instead plans against its sets moved inward
by a distance ``delta``::

    G_i r <= h_i - delta ||G_i||_2      every state-constraint row (its half-space, ``delta`` inside)
    [lo - delta, hi + delta]             every obstacle, grown by ``delta`` on each side

so the executed state stays in the original sets while its deviation from the plan along each row's
normal is at most ``delta``. That deviation is what the plant measures, as the model error
(:func:`model_error`, :meth:`lca_ros.core.mpc.PlantLoop.measure`): at each step ``t``, with ``x_t`` the
state reached and ``x^p_t`` the state the plan being executed predicted for step ``t`` (the plan's ``x``
at its index of step ``t``: the model's closed loop from the plan's start under its law),

    epsilon_t = max_i |G_i C (x_t - x^p_t)| / ||G_i||      (an obstacle's rows are its two axes)

and each re-solve asks for ``delta = mpc_margin * max_{s<=t} epsilon_s`` (``mpc_margin`` a declared plant
setting, 0: no tightening, the sets as they are, nothing measured; the default, 1: the largest deviation
measured so far). ``epsilon`` is thus not a one-step error ``x_{t+1} - f(x_t, u_t)`` but the error the
model's prediction has accumulated since the plan began (the last re-solve, ``mpc_every`` steps at most;
in real time from the model's prediction of the re-solve's first state, so that prediction's error
counts too): on a plant whose errors the feedback removes step by step it is about one one-step error,
on one whose errors add up (a lag the model lacks) it is their sum. The error of step ``t`` is measured
before a re-solve asked at step ``t`` takes its margin. Noise is model error too (the model does not
predict it): it is measured with the rest. A margin of 1 holds as long as no later deviation exceeds the
largest one seen; a plan the plant cannot follow (a re-solve that stopped unconverged with inputs past
the box, which the plant clips) is deviated from too, and its deviation counts: it can take the margin to
the cap below, and the goal's accuracy pays (starts 6 and 8 of unicycle-base-corridor, docs/mujoco.md).

Measured (lockstep: in process and through the graph, the same run; shrinking MPC every 5 steps; docs/mujoco.md
has the tables): unicycle-corridor on the RK4 plant (the solvers' model Euler at dt 0.1), start 0:
``epsilon`` = 0.122 (the largest one-step error of the same run is 0.088), 3 of 30 steps outside the
corridor (by up to 0.024) at margin 0, none at 1; unicycle-base-corridor on the MuJoCo diff-drive base
(``robot_sim: mujoco``; its velocity lags the command), start 0: ``epsilon`` = 0.151 (one-step: 0.071), 5 of
60 steps outside (by up to 0.10) at margin 0, none at 1, the goal reached in both (and in real time).

A constraint's margin is capped at :data:`KEEP` (45 %) of its narrowest slab (two opposite rows, e.g. a
bound's lower and upper), so a large measured error narrows a corridor to a tenth of its width instead of
emptying it (an empty set would make the re-solve infeasible); half-spaces without an opposite row and
obstacles take the whole margin. The first plan is asked for before any step, with nothing measured: its
margin is 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .problem import Problem, Rectangle

__all__ = ["KEEP", "model_error", "tighten"]

#: the most a margin takes of a constraint's slab width (opposite rows): the tightened set is never empty
KEEP = 0.45


def tighten(problem: Problem, margin: float) -> Problem:
    """``problem`` with its state constraints moved inward and its obstacles grown by ``margin`` (module
    docstring; 0: ``problem`` itself). ValueError unless ``margin`` is a finite number >= 0."""
    margin = float(margin)
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"a constraint margin must be a finite number >= 0, got {margin:g}")
    if margin == 0:
        return problem
    cons = []
    for c in problem.state_constraints:
        G, h = np.asarray(c.G, dtype=float), np.asarray(c.h, dtype=float)
        norms = np.linalg.norm(G, axis=1)
        cons.append(dataclasses.replace(c, h=h - min(margin, KEEP * _width(G, h)) * norms))
    obstacles = tuple(Rectangle(tuple(float(v) - margin for v in ob.lower), tuple(float(v) + margin for v in ob.upper),
                                ob.axes, ob.name)
                      for ob in problem.obstacles)
    return problem.replace(state_constraints=tuple(cons), obstacles=obstacles)


def _width(G: np.ndarray, h: np.ndarray) -> float:
    """The smallest distance between two opposite rows of ``G r <= h`` (``G_i / ||G_i|| = -G_j / ||G_j||``:
    a slab of width ``h_i / ||G_i|| + h_j / ||G_j||``); inf where no two rows are opposite."""
    n = np.linalg.norm(G, axis=1)
    g, b = G / n[:, None], h / n
    opposite = np.isclose(g @ g.T, -1.0, rtol=0, atol=1e-12)
    return float(np.min(b[:, None] + b[None, :], where=opposite, initial=np.inf))


def model_error(problem: Problem, e) -> float:
    """``max_i |G_i C e| / ||G_i||`` over the rows of every state constraint and the axes of every obstacle
    (0.0 where the problem has neither): a deviation ``e`` along the sets' normals (the plant's model error:
    ``e = x_t - x^p_t``, the state reached less the state its plan predicted, module docstring)."""
    r = np.asarray(problem.C, dtype=float) @ np.asarray(e, dtype=float)
    worst = 0.0
    for c in problem.state_constraints:
        G = np.asarray(c.G, dtype=float)
        worst = max(worst, float(np.max(np.abs(G @ r) / np.linalg.norm(G, axis=1))))
    for ob in problem.obstacles:
        worst = max(worst, float(np.max(np.abs(r[list(ob.axes)]))))
    return worst
