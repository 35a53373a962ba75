"""Trajectory generation layer: the r-update, paper eq. (6a) with eqs. (21)-(22) of the appendix.

::

    (r, a) = argmin  C_x(r) + rho/2 ||y_r - r||^2  [+ rho/2 ||y_a - a||^2]
             s.t.    r_t in R_t (t >= 1),  a_t in U,  r_0 = C x0 (pinned)

with ``y_r = C x^k + v^k`` (``[N+1, q]``), ``y_a = u^k + w^k`` (``[N, m]``) and
``C_x(r) = sum_t (r_t - g_t)^T Q_t (r_t - g_t)``.

Structure used here (all exact, no approximation):

- ``r_0`` is pinned, so the step-0 terms are constants and constraints at step 0 are skipped
  (a corridor that excludes ``x0`` must not make the problem unsolvable).
- The problem is separable: ``a`` enters neither ``C_x`` nor a constraint shared with ``r``, so
  the ``a``-part is the Euclidean projection of ``y_a`` on the box ``U``, i.e. ``clip`` (exact).
  (``Planner(..., input_in_qp=True)`` puts ``a`` into the QP instead; same answer, slower.)
  Likewise every set acts on a single step, so feasibility is decided step by step, which is
  how :class:`InfeasiblePlanError` names the culprit constraints and steps.
- With no constraint on ``r`` at steps >= 1 the ``r``-part is the closed form
  :func:`closed_form_r` and no solver is called.

Otherwise one DPP-parametrized cvxpy problem is built at construction (parameters: ``rho/2``,
the linear term ``-(2 Q_t g_t + rho y_t)``, and ``r_0 = C x0``) and re-solved with warm start on
every :meth:`Planner.update` (default solver OSQP with polishing; a call it fails falls back to
CLARABEL, that call only: :data:`~.qp.QP_SOLVERS`). Which of these paths a planner takes is decided
once, when it is built (:attr:`Planner.path`); the closed forms' eligibility is
:func:`closed_form_bounds`, the fused loop's rule too.

Obstacles, two exact methods:

- ``"enumerate"`` (default): since every set acts on one step, the MIQP splits per step into a
  choice of one outside face per obstacle; one QP holds a copy of ``r_1..r_N`` per face choice
  (rows only where that choice is feasible, decided once by LP) and per step the cheapest copy
  wins. Global optimum of the MIQP, ~3-8 ms.
- ``"bigm"``: the paper's formulation (appendix, Richards & How): 4 binaries per step and
  obstacle, ``sum <= 3``, big-M derived from the workspace bounds, per face the largest
  violation possible inside the workspace plus a margin (not the paper's ``1e8``, which with
  solver tolerances lets points inside the box pass); SCIP (gap 1e-6), then the binaries are
  rounded and the convex QP re-solved accurately ("polish"). ~0.8-1.3 s per update.
"""

from .closed_form import axis_boxes, closed_form_bounds, closed_form_r
from .qp import Plan, Planner
from .sets import InfeasiblePlanError, big_m

__all__ = ["InfeasiblePlanError", "Plan", "Planner", "axis_boxes", "big_m", "closed_form_bounds", "closed_form_r"]
