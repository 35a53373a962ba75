"""The law a plant runs from one solve's plan (the layered control law), as a pure function.

A plan is the solve's ``x [N+1, n]``, ``u [N, m]``, ``gains`` (:class:`~.tracker.LinearGains`
or :class:`~.tracker.ILQRGains`), ``r [N+1, q]`` and ``end``, the plan's index of the final time
(``N``; a shrinking-horizon re-solve from original step ``k`` has ``end = N - k``, its later
steps are padding). At the plan's step ``t`` and state ``x``:

- feedforward only: ``u_t = u*_t``;
- feedforward + feedback (the paper's 2DOF law): linear, ``u_t = apply_2dof(gains, r, t, x)``
  (eq. 14), or with the noise-free nominal ``x^d = x*`` and ``K_LQR`` given,
  ``apply_2dof(gains, r, t, x^d_t) - K_LQR (x_t - x^d_t)``; nonlinear,
  ``u_t = u*_t + K_t (x_t - x*_t)``;

and past ``end`` the last law around the plan's final state: ``u*_{end-1}`` (feedforward only)
or ``u*_{end-1} + K_{end-1} (x - x*_end)`` (linear: ``- K_fb[end-1]``, or ``-K_LQR``); the
result clipped to the problem's input box.

A plan with a ``hold`` (:func:`hold_law`, what a shrinking horizon runs after its final time)
holds its final state instead: ``u = u_eq + K_hold (x - x*_end)`` (feedforward only: ``u_eq``).
The tracker's last law is no hold: ``u*_{N-1}`` is a transition input (about -60 N for the
cart-pole-rk4 swing-up) and ``K_{N-1}`` a one-step gain toward ``x_N``; held, the pole falls
within 0.5 s.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .tracker import LinearGains
from .tracker.lqr import apply_2dof

__all__ = ["HOLD_RICCATI_STEPS", "hold_law", "make_plan", "plan_input"]


def make_plan(x, u, gains, r, end: int | None = None) -> dict:
    """A plan as :func:`plan_input` reads it (``end`` default: the plan's last step ``N``)."""
    u = np.asarray(u, dtype=float)
    return dict(x=np.asarray(x, dtype=float), u=u, gains=gains, r=np.asarray(r, dtype=float),
                end=u.shape[0] if end is None else int(end))


def plan_input(plan: dict, t: int, x, input_box=None, K_lqr=None, feedback: bool = True) -> np.ndarray:
    """The input of ``plan``'s law at its step ``t`` and state ``x`` (module docstring)."""
    xs, us, g, r, N = plan["x"], plan["u"], plan["gains"], plan["r"], plan["end"]
    x = np.asarray(x, dtype=float)
    xd = xs[min(t, N)]
    hold = plan.get("hold")
    if hold is not None and t >= N:
        u = hold[0] + (hold[1] @ (x - xd) if feedback else 0.0)
    elif not feedback:
        u = us[min(t, N - 1)]
    elif isinstance(g, LinearGains):
        if t < N:
            u = apply_2dof(g, r, t, xd if K_lqr is not None else x)
            if K_lqr is not None:
                u = u - K_lqr @ (x - xd)
        else:
            K = K_lqr if K_lqr is not None else g.K_fb[N - 1]
            u = us[N - 1] - K @ (x - xd)
    else:
        tt = min(t, N - 1)
        u = us[tt] + g.K[tt] @ (x - xd)
    if input_box is not None:
        u = np.clip(u, input_box.lower, input_box.upper)
    return np.asarray(u, dtype=float)


@lru_cache(maxsize=16)
def _jacobians(dynamics):
    """Jitted ``(x, u) -> (f, df/dx)`` and ``(x, u) -> (f, df/du)`` of ``dynamics`` at step 0,
    as ``(fx, fu)`` with ``fx`` returning ``(df/dx, df/du)``."""

    import jax  # noqa: PLC0415  (JAX where a model is linearised: the launcher checks a plan's settings without it)

    from .. import _jax  # noqa: F401, PLC0415  (float64 and the compile cache before any tracing)

    f = lambda x, u: dynamics(x, u, 0)  # noqa: E731
    jac = jax.jit(lambda x, u: (jax.jacobian(f, 0)(x, u), jax.jacobian(f, 1)(x, u)))
    fu = jax.jit(lambda x, u: (f(x, u), jax.jacobian(f, 1)(x, u)))
    return jac, fu


#: Riccati iterations of the hold gain (a horizon long enough for the gain to settle).
HOLD_RICCATI_STEPS = 200


def hold_law(problem, x_final) -> tuple[np.ndarray, np.ndarray]:
    """``(u_eq, K_hold)``: the law that holds the model at ``x_final``.

    ``u_eq`` is the input closest to making ``x_final`` a fixed point of the model,
    ``argmin_u ||f(x_final, u) - x_final||^2 + 1e-6 ||u - u_ref||^2`` (Gauss-Newton from
    ``u_ref``); ``K_hold`` the LQR gain of the model linearised at ``(x_final, u_eq)`` with the
    terminal weight ``C^T Q_N C`` as stage and terminal cost and input cost ``R``, from
    :data:`HOLD_RICCATI_STEPS` Riccati iterations (so an uncontrollable direction, the unicycle's
    sideways one at rest, leaves a finite gain)."""
    x = np.asarray(x_final, dtype=float)
    fx, fu = _jacobians(problem.dynamics)
    u_ref = np.asarray(problem.u_ref, dtype=float)
    u, lam = u_ref.copy(), 1e-6
    for _ in range(20):
        res, B = (np.asarray(a) for a in fu(x, u))
        du = np.linalg.solve(B.T @ B + lam * np.eye(u.size), -(B.T @ (res - x) + lam * (u - u_ref)))
        u = u + du
        if np.max(np.abs(du)) < 1e-10:
            break
    A, B = (np.asarray(a) for a in fx(x, u))
    C = np.asarray(problem.C, dtype=float)
    Q = C.T @ np.asarray(problem.Q, dtype=float)[-1] @ C
    R = np.asarray(problem.R, dtype=float)
    P = Q.copy()
    for _ in range(HOLD_RICCATI_STEPS):
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A + B @ K)
        P = 0.5 * (P + P.T)
    return u, K
