"""The optimal control problem, paper eqs. (1)-(2), as one frozen dataclass.

Notation, used by every module of :mod:`lca_ros.core`:

- ``x``: states ``[N+1, n]`` (``x_0 = xi`` is given), ``u``: inputs ``[N, m]``, ``t`` the step.
- ``f(x_t, u_t, t) -> x_{t+1}``: discrete dynamics, a JAX-traceable function.
- ``r``: the redundant reference ``[N+1, q]`` with ``r = C x`` (``C = I`` for a full-order
  reference, eq. 2; a selection of coordinates for a low-order one, eq. 21).
- ``a``: the redundant input ``[N, m]`` with ``a = u`` when input constraints are on (eq. 22).

The objective (the planner's utility ``C_x`` and the input cost ``C_u``) is quadratic::

    C_x(r) = sum_{t=0..N} (r_t - g_t)^T Q_t (r_t - g_t)
    C_u(u) = sum_{t=0..N-1} (u_t - u_ref)^T R (u_t - u_ref)

``g_t`` is the goal (or the reference signal ``s_t`` of the linear experiment) and ``u_ref``
the input the cost is centred on (the hover thrust for the quadrotor, zero elsewhere). The
original problem (eq. 1) minimises ``C_x(C x) + C_u(u)`` subject to the dynamics and the
constraint sets, which act on ``r`` (state constraints, obstacles) and ``a`` (input box).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

__all__ = ["AffineConstraint", "InputBox", "Problem", "Rectangle", "validate", "wrap_angle"]

Dynamics = Callable[..., object]
"""``f(x, u, t) -> x_next`` for one step, JAX-traceable (``t`` an integer step index)."""


@dataclass(frozen=True)
class AffineConstraint:
    """``G r_t <= h`` at the steps ``steps`` (a per-time-step polytope on the reference).

    ``G: [k, q]``, ``h: [k]``. ``name`` appears in error messages (e.g. infeasibility).
    """

    G: np.ndarray
    h: np.ndarray
    steps: tuple[int, ...]
    name: str = "state constraint"

    def violation(self, r: np.ndarray) -> float:
        """Largest ``G r_t - h`` over the constrained steps (<= 0 when satisfied)."""
        r = np.asarray(r)
        return max(float(np.max(self.G @ r[t] - self.h)) for t in self.steps)


@dataclass(frozen=True)
class InputBox:
    """``lower <= a_t <= upper`` for every step (eq. 22); ``inf`` entries are unbounded."""

    lower: np.ndarray
    upper: np.ndarray
    name: str = "input limit"

    def violation(self, u: np.ndarray) -> float:
        u = np.asarray(u)
        return float(max(np.max(u - self.upper), np.max(self.lower - u)))


@dataclass(frozen=True)
class Rectangle:
    """Axis-aligned rectangular obstacle ``[xmin, xmax] x [ymin, ymax]`` in reference coordinates
    ``(axes[0], axes[1])``; the planned points must stay outside it (appendix, big-M)."""

    lower: tuple[float, float]
    upper: tuple[float, float]
    axes: tuple[int, int] = (0, 1)
    name: str = "obstacle"

    def depth(self, r: np.ndarray) -> np.ndarray:
        """Per-point penetration depth ``[N+1]``: > 0 inside the rectangle, <= 0 outside."""
        p = np.asarray(r)[:, list(self.axes)]
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        return np.min(np.concatenate([p - lo, hi - p], axis=1), axis=1)


@dataclass(frozen=True)
class Problem:
    """One OCP instance (paper eq. 2). Shapes: ``Q: [N+1, q, q]``, ``goal_ref: [N+1, q]``,
    ``R: [m, m]``, ``C: [q, n]``, ``x0: [n]``.

    Parameters
    ----------
    name: scenario name.
    dynamics: ``f(x, u, t)`` (JAX). For linear systems also ``A``, ``B`` (and ``H`` for noise).
    x0: initial state ``xi``.
    horizon: ``N``.
    m: input dimension.
    C: reference map ``r = C x``.
    Q, goal_ref: planner utility weights and targets ``g_t``.
    R, u_ref: input cost.
    state_constraints, input_box, obstacles: the constraint sets.
    workspace: ``(lower, upper)`` bounds of the reference coordinates, used for big-M.
    goal, goal_index, angle_index: success is ``||wrap(x_N[goal_index] - goal)|| <= success_radius``
        with the angles among ``goal_index`` positions ``angle_index`` wrapped to ``(-pi, pi]``.
    dt: the sampling time (for plotting and the plant).
    ode, integrator: the continuous vector field ``ode(x, u, params)`` behind ``dynamics`` and
        the integrator that discretised it (``"euler"``, ``"rk4"``, or ``"exact"`` for a
        discrete-time system, ``ode`` None); the plant integrates ``ode`` with RK4 sub-steps.
    params: the system parameters ``ode`` takes (model mismatch scales them).
    mujoco_model: the MJCF file of the MuJoCo plant (``plant_integrator: mujoco``; the scenario key of the same
        name): a name under ``sim/models/`` or a path; None: none (:mod:`lca_ros.mujoco.plant`).
    Qx, x_ref: a cost ``sum_t (x_t - x_ref)^T Qx_t (x_t - x_ref)`` on the state itself, ``Qx: [N+1, n, n]``
        (None: none): where a low-order reference leaves state coordinates free (a quadrotor's attitude
        and body rates), a small weight there keeps the problem well posed; it is the tracker's (6b).
    """

    name: str
    dynamics: Dynamics
    x0: np.ndarray
    horizon: int
    m: int
    C: np.ndarray
    Q: np.ndarray
    goal_ref: np.ndarray
    R: np.ndarray
    u_ref: np.ndarray
    goal: np.ndarray
    goal_index: tuple[int, ...]
    angle_index: tuple[int, ...] = ()
    success_radius: float = 0.5
    state_constraints: tuple[AffineConstraint, ...] = ()
    input_box: InputBox | None = None
    obstacles: tuple[Rectangle, ...] = ()
    workspace: tuple[np.ndarray, np.ndarray] | None = None
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    H: np.ndarray | None = None
    dt: float = 0.1
    ode: Callable | None = None
    integrator: str = "exact"
    params: dict = field(default_factory=dict)
    Qx: np.ndarray | None = None
    x_ref: np.ndarray | None = None
    mujoco_model: str | None = None

    # ---- derived sizes -------------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(np.asarray(self.x0).shape[0])

    @property
    def q(self) -> int:
        return int(np.asarray(self.C).shape[0])

    @property
    def N(self) -> int:
        return int(self.horizon)

    @property
    def is_linear(self) -> bool:
        return self.A is not None

    @property
    def full_order(self) -> bool:
        C = np.asarray(self.C)
        return C.shape[0] == C.shape[1] and np.array_equal(C, np.eye(C.shape[0]))

    @property
    def has_input_reference(self) -> bool:
        """Whether the planner carries the redundant input ``a = u`` (eq. 22)."""
        return self.input_box is not None

    @property
    def planner_is_closed_form(self) -> bool:
        """No constraint set on ``r`` or ``a``: the r-update is an unconstrained quadratic."""
        return not (self.state_constraints or self.obstacles or self.input_box is not None)

    @property
    def time_invariant(self) -> str | None:
        """None when the stage cost ``Q_t, g_t`` and every state constraint are the same at every
        step ``1..N-1`` (what a receding horizon may re-solve from any state at any time), else
        what varies with time."""
        N = self.N
        Q, g = np.asarray(self.Q), np.asarray(self.goal_ref)
        if N > 1 and not (np.allclose(Q[1:N], Q[1]) and np.allclose(g[1:N], g[1])):
            return "its stage cost (Q_t, g_t) changes with t"
        for con in self.state_constraints:
            if not set(range(1, N)) <= set(con.steps):
                return f"the constraint {con.name!r} holds at some steps only"
        return None

    def replace(self, **changes) -> "Problem":
        """A copy with fields changed, validated again."""
        return dataclasses.replace(self, **changes)

    def __post_init__(self) -> None:
        validate(self)

    # ---- the original objective (eq. 1) --------------------------------------------------
    def state_cost(self, r: np.ndarray) -> float:
        """``C_x(r) = sum_t (r_t - g_t)^T Q_t (r_t - g_t)``."""
        d = np.asarray(r) - self.goal_ref
        return float(np.einsum("ti,tij,tj->", d, self.Q, d))

    def input_cost(self, u: np.ndarray) -> float:
        """``C_u(u) = sum_t (u_t - u_ref)^T R (u_t - u_ref)``."""
        d = np.asarray(u) - self.u_ref
        return float(np.einsum("ti,ij,tj->", d, self.R, d))

    def free_state_cost(self, x: np.ndarray) -> float:
        """``sum_t (x_t - x_ref)^T Qx_t (x_t - x_ref)`` (0 without ``Qx``)."""
        if self.Qx is None:
            return 0.0
        d = np.asarray(x) - self.x_ref
        return float(np.einsum("ti,tij,tj->", d, self.Qx, d))

    def cost(self, x: np.ndarray, u: np.ndarray) -> float:
        """The original objective ``C_x(C x) + C_u(u)`` (eq. 1), with the free states' cost where the
        problem has one."""
        return self.state_cost(np.asarray(x) @ np.asarray(self.C).T) + self.input_cost(u) + self.free_state_cost(x)

    def terminal_error(self, x_final: np.ndarray) -> float:
        """Distance of a final state to the goal in the goal's coordinates, angles wrapped."""
        d = np.asarray(x_final)[list(self.goal_index)] - self.goal
        for i in self.angle_index:
            d[i] = wrap_angle(d[i])
        return float(np.linalg.norm(d))

    def constraint_violation(self, r: np.ndarray, a: np.ndarray | None = None) -> dict[str, float]:
        """Worst violation per constraint set on a reference (and input) trajectory; <= 0 holds.

        Path constraints apply from step 1 (``r_0`` is the given initial state)."""
        out: dict[str, float] = {}
        r = np.asarray(r)
        for c in self.state_constraints:
            steps = [t for t in c.steps if t >= 1]
            if steps:
                worst = max(float(np.max(c.G @ r[t] - c.h)) for t in steps)
                out[c.name] = max(out.get(c.name, -np.inf), worst)
        for ob in self.obstacles:
            out[ob.name] = max(out.get(ob.name, -np.inf), float(np.max(ob.depth(np.asarray(r)[1:]))))
        if self.input_box is not None and a is not None:
            out[self.input_box.name] = self.input_box.violation(a)
        return out


def wrap_angle(a):
    """Wrap angles to ``(-pi, pi]``."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def _shape_error(what: str, expected: Sequence[int], got: Sequence[int]) -> ValueError:
    return ValueError(f"{what} has shape {tuple(got)}, expected {tuple(expected)}")


def validate(p: Problem) -> None:
    """Check the shapes of a problem; raise ``ValueError`` naming the first bad field."""
    x0 = np.asarray(p.x0)
    if x0.ndim != 1:
        raise ValueError(f"x0 must be a vector, got shape {x0.shape}")
    if int(p.horizon) < 1:
        raise ValueError(f"horizon must be >= 1, got {p.horizon}")
    n, N, m = x0.shape[0], int(p.horizon), int(p.m)
    C = np.asarray(p.C)
    if C.ndim != 2 or C.shape[1] != n:
        raise _shape_error("C", ("q", n), C.shape)
    q = C.shape[0]
    checks = [
        ("Q", p.Q, (N + 1, q, q)),
        ("goal_ref", p.goal_ref, (N + 1, q)),
        ("R", p.R, (m, m)),
        ("u_ref", p.u_ref, (m,)),
        ("goal", p.goal, (len(p.goal_index),)),
    ]
    if p.A is not None:
        checks += [("A", p.A, (n, n)), ("B", p.B, (n, m))]
    if (p.Qx is None) != (p.x_ref is None):
        raise ValueError("Qx and x_ref go together: give both or neither")
    if p.Qx is not None:
        checks += [("Qx", p.Qx, (N + 1, n, n)), ("x_ref", p.x_ref, (n,))]
    if p.H is not None:
        checks.append(("H", p.H, (n, np.asarray(p.H).shape[1] if np.ndim(p.H) == 2 else -1)))
    for what, arr, shape in checks:
        if np.shape(arr) != tuple(shape):
            raise _shape_error(what, shape, np.shape(arr))
    if any(not (0 <= i < n) for i in p.goal_index):
        raise ValueError(f"goal_index {p.goal_index} out of range for a state of dimension {n}")
    if np.any(np.linalg.eigvalsh(np.asarray(p.R)) <= 0):
        raise ValueError("R must be positive definite")
    for c in p.state_constraints:
        G, h = np.asarray(c.G), np.asarray(c.h)
        if G.ndim != 2 or G.shape[1] != q or h.shape != (G.shape[0],):
            raise ValueError(f"{c.name}: G must be [k, {q}] and h [k], got {G.shape} and {h.shape}")
        if any(not (0 <= t <= N) for t in c.steps):
            raise ValueError(f"{c.name}: steps must lie in 0..{N}")
    if p.input_box is not None:
        for what, arr in (("lower", p.input_box.lower), ("upper", p.input_box.upper)):
            if np.shape(arr) != (m,):
                raise _shape_error(f"input_box.{what}", (m,), np.shape(arr))
        if np.any(np.asarray(p.input_box.lower) > np.asarray(p.input_box.upper)):
            raise ValueError("input_box: lower bound above upper bound")
    for ob in p.obstacles:
        if max(ob.axes) >= q:
            raise ValueError(f"{ob.name}: axes {ob.axes} out of range for a reference of dimension {q}")
        if np.any(np.asarray(ob.lower) >= np.asarray(ob.upper)):
            raise ValueError(f"{ob.name}: lower corner must be below the upper corner")
    if p.obstacles and p.workspace is None:
        raise ValueError("obstacles need workspace bounds (big-M is derived from them)")
