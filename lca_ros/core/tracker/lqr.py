r"""Exact feedback layer for linear systems: the (x, u)-update (paper eq. 7b) as augmented LQR.

The subproblem (eq. 7b; with the redundant input ``a = u`` of eq. 22 optional)::

    min  rho/2 sum_{t=0..N} ||x_t - r_t + v_t||^2 + sum_{t<N} (u_t - u_ref)^T R (u_t - u_ref)
         [+ rho/2 sum_{t<N} ||u_t - a_t + w_t||^2]
    s.t. x_{t+1} = A x_t + B u_t,  x_0 = xi.

Derivation (paper eqs. 8-14, with the slips corrected)
------------------------------------------------------
*Input cost.* Up to a constant the input terms are ``u^T S u - 2 s_t^T u`` with
``S = R [+ rho/2 I]`` and ``s_t = R u_ref [+ rho/2 (a_t - w_t)]``.

*Augmented state (eq. 8-9).* ``e_t = x_t - r_t``, ``mu_t = (r_t, ..., r_N, 0, ..., 0)`` of length
``(N+1) n`` and ``z_t = (e_t, mu_t)`` of length ``n_z = n (N+2)``. With ``E_j`` the selector of
block ``j`` of ``mu`` (``E_0 mu_t = r_t``, ``E_1 mu_t = r_{t+1}``) and ``Sh`` the block shift
(``mu_{t+1} = Sh mu_t``)::

    e_{t+1} = A e_t + (A E_0 - E_1) mu_t + B u_t
    z_{t+1} = Abar z_t + Bbar u_t,   Abar = [[A, A E_0 - E_1], [0, Sh]],   Bbar = [B; 0].

``F = [I_n, 0] in R^{n x n(N+2)}`` picks ``e_t = F z_t`` and ``G = [0, I_{(N+1)n}]`` picks ``mu_t``.
(The appendix writes ``F in R^{n x (N+2)}``; the correct size is ``n x n(N+2)``.)

*Stage cost (eq. 10).* ``rho/2 ||e_t + v_t||^2 = z^T Qbar z + 2 q_t^T z + const`` with
``Qbar = rho/2 F^T F`` and ``q_t = rho/2 F^T v_t`` (as in the paper).

*Dynamic programming (eqs. 11-13).* With ``V_{t+1}(z) = z^T P_{t+1} z + 2 p_{t+1}^T z + c``,
setting the gradient of the stage Q-function in ``u`` to zero gives::

    M_t  = S + Bbar^T P_{t+1} Bbar
    u_t  = -K_t z_t - nu_t,
    K_t  = M_t^{-1} Bbar^T P_{t+1} Abar                       (paper: an extra minus sign)
    nu_t = M_t^{-1} (Bbar^T p_{t+1} - s_t)                     (paper: an extra minus sign, no s_t)
    P_t  = Qbar + K_t^T S K_t + (Abar - Bbar K_t)^T P_{t+1} (Abar - Bbar K_t)
                                                               (paper: K_{t+1} in the last factor)
    p_t  = q_t + Abar^T (p_{t+1} - P_{t+1} Bbar nu_t)
         = q_t + K_t^T (S nu_t + s_t) + (Abar - Bbar K_t)^T (p_{t+1} - P_{t+1} Bbar nu_t)
                                                               (paper: K_{t+1}, nu_{t+1}; no s_t)

with ``P_N = Qbar``, ``p_N = rho/2 F^T v_N``. With the paper's definition of ``K_t`` (minus sign)
its law ``u = -K_t z_t - nu_t`` would have the wrong sign; we define ``K_t, nu_t`` so that
``u_t = -K_t z_t - nu_t`` holds as written in eq. (14).

*2DOF split (eq. 14).* ``K_t z_t = K_t F^T e_t + K_t G^T mu_t``, so ``K_fb[t] = K_t F^T`` (the
first ``n`` columns) and ``K_ff[t] = K_t G^T`` (the rest)::

    u_t = -K_fb[t] e_t - K_ff[t] mu_t - nu_t.

*Separation.* ``P_t, K_t`` depend on ``rho`` (and on whether ``a`` is used, through ``S``) only;
``nu_t`` depends on ``v, u_ref, a, w`` only (never on ``r`` or ``x_0``), and ``K_ff mu`` on ``r``
only. Because ``Abar`` is block upper triangular and ``Bbar = [B; 0]``, the ``e``-block of ``P_t``
obeys the ordinary Riccati recursion for ``(A, B, rho/2 I, S)`` and ``nu_t`` needs only the
``e``-block ``p^e_t`` of ``p_t``::

    nu_t  = M_t^{-1} (B^T p^e_{t+1} - s_t),    M_t = S + B^T P^{ee}_{t+1} B
    p^e_t = rho/2 v_t + A^T (p^e_{t+1} - P^{ee}_{t+1} B nu_t),   p^e_N = rho/2 v_N,

which is the cheap affine recursion of every ADMM iteration. ``K_fb``, ``K_ff``, ``P`` and,
the recursion being linear in ``(v, s)``, its matrix ``vec(nu) = T_v vec(v) + T_s vec(s)``
are computed once per ``rho`` and cached, so a call with an unchanged ``rho`` costs two
mat-vecs for ``nu`` plus the ``N``-step closed-loop rollout.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..problem import Problem
from .cost import LinearGains, TrackResult

__all__ = ["LQRTracker", "RiccatiSolution", "apply_2dof", "rollout_2dof", "lookahead", "augmented_system"]


def augmented_system(A: np.ndarray, B: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``(Abar, Bbar)`` of the augmented state ``z_t = (e_t, mu_t)`` (paper eq. 9, corrected).

    ``Abar = [[A, A E_0 - E_1], [0, Sh]]`` of size ``n(N+2)``, ``Bbar = [B; 0]``.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    nz = n * (N + 2)
    Abar = np.zeros((nz, nz))
    Abar[:n, :n] = A
    Abar[:n, n : 2 * n] = A  # + A r_t
    Abar[:n, 2 * n : 3 * n] -= np.eye(n)  # - r_{t+1}
    # shift: mu_{t+1}[j] = mu_t[j+1], last block zero
    Abar[n : nz - n, 2 * n :] = np.eye(nz - 2 * n)
    Bbar = np.zeros((nz, m))
    Bbar[:n] = B
    return Abar, Bbar


def lookahead(r: np.ndarray, t: int) -> np.ndarray:
    """``mu_t = (r_t, ..., r_N, 0, ..., 0)`` flattened to ``[(N+1) n]`` (paper eq. 8)."""
    r = np.asarray(r, dtype=float)
    mu = np.zeros(r.size)
    tail = r[t:].ravel()
    mu[: tail.size] = tail
    return mu


@dataclass(frozen=True)
class RiccatiSolution:
    """The ``r, v, x_0``-independent part of the solution, for one ``(rho, S)``.

    ``K_fb: [N, m, n]``, ``K_ff: [N, m, (N+1) n]`` (the columns of ``K_t`` on ``e`` and ``mu``),
    ``P0: [n_z, n_z]`` the augmented cost-to-go matrix at ``t = 0``, ``P_ee: [N+1, n, n]`` the
    ``e``-blocks of all ``P_t``; ``Minv: [N, m, m]`` ``= M_t^{-1}``, ``L: [N, m, n]``
    ``= M_t^{-1} B^T`` and ``G: [N, n, m]`` ``= A^T P^{ee}_{t+1} B`` drive the affine ``nu``
    recursion. Since that recursion is linear in ``(v, s)``, it is also run once on the unit
    vectors to give ``T_v: [N m, (N+1) n]`` and ``T_s: [N m, N m]`` with
    ``vec(nu) = T_v vec(v) + T_s vec(s)``: the per-call coordination term is two mat-vecs.
    """

    rho: float
    S: np.ndarray
    K_fb: np.ndarray
    K_ff: np.ndarray
    P0: np.ndarray
    P_ee: np.ndarray
    Minv: np.ndarray
    L: np.ndarray
    G: np.ndarray
    T_v: np.ndarray
    T_s: np.ndarray


def _nu_recursion(L, G, Minv, A, rho, v, s):
    """The affine recursion (module docstring) on a batch: ``v: [N+1, n, k]``, ``s: [N, m, k]``.

    ``nu_t = L_t p_{t+1} - M_t^{-1} s_t``, ``p_t = rho/2 v_t + A^T p_{t+1} - G_t nu_t``,
    ``p_N = rho/2 v_N``. Returns ``nu: [N, m, k]``.
    """
    N, m = L.shape[0], L.shape[1]
    half = 0.5 * rho
    Ms = np.einsum("tij,tjk->tik", Minv, s)
    nu = np.empty((N, m, v.shape[2]))
    p = half * v[N]
    for t in range(N - 1, -1, -1):
        nut = L[t] @ p - Ms[t]
        nu[t] = nut
        p = half * v[t] + A.T @ p - G[t] @ nut
    return nu


def _times_Abar(X: np.ndarray, A: np.ndarray, n: int) -> np.ndarray:
    """``X @ Abar`` in ``O(k n_z n)`` using the structure of ``Abar`` (:func:`augmented_system`)."""
    Xe = X[:, :n]
    XeA = Xe @ A
    Y = np.zeros_like(X)
    Y[:, :n] = XeA
    Y[:, n : 2 * n] = XeA
    Y[:, 2 * n : 3 * n] = -Xe
    Y[:, 2 * n :] += X[:, n : X.shape[1] - n]  # the block shift of mu
    return Y


def _solve_riccati(A: np.ndarray, B: np.ndarray, N: int, rho: float, S: np.ndarray) -> RiccatiSolution:
    """Backward Riccati recursion of the augmented system (paper eqs. 11-12, corrected).

    ``P_t = Qbar + Abar^T P_{t+1} Abar - (Bbar^T P_{t+1} Abar)^T M_t^{-1} (Bbar^T P_{t+1} Abar)``,
    which equals the form ``Qbar + K_t^T S K_t + (Abar - Bbar K_t)^T P_{t+1} (Abar - Bbar K_t)``
    for the optimal ``K_t``; products with ``Abar`` use its shift structure.
    """
    n, m = B.shape
    nz = n * (N + 2)
    Qbar = np.zeros((nz, nz))
    Qbar[:n, :n] = 0.5 * rho * np.eye(n)
    P = Qbar.copy()
    K = np.empty((N, m, nz))
    P_ee = np.empty((N + 1, n, n))
    Minv = np.empty((N, m, m))
    P_ee[N] = P[:n, :n]
    for t in range(N - 1, -1, -1):
        PA = _times_Abar(P, A, n)  # P_{t+1} Abar
        BtPA = B.T @ PA[:n]  # Bbar^T P_{t+1} Abar, [m, nz]  (Bbar = [B; 0])
        M = S + B.T @ P[:n, :n] @ B
        Mi = np.linalg.inv(M)
        Mi = 0.5 * (Mi + Mi.T)
        Kt = Mi @ BtPA
        AtPA = _times_Abar(PA.T.copy(), A, n).T  # Abar^T P_{t+1} Abar
        P = Qbar + AtPA - BtPA.T @ Kt
        P = 0.5 * (P + P.T)
        K[t] = Kt
        Minv[t] = Mi
        P_ee[t] = P[:n, :n]
    L = Minv @ B.T  # [N, m, n]
    G = np.einsum("ji,tjk,kl->til", A, P_ee[1:], B)  # A^T P^ee_{t+1} B
    kv, ks = (N + 1) * n, N * m
    T_v = _nu_recursion(L, G, Minv, A, rho, np.eye(kv).reshape(N + 1, n, kv), np.zeros((N, m, kv)))
    T_s = _nu_recursion(L, G, Minv, A, rho, np.zeros((N + 1, n, ks)), np.eye(ks).reshape(N, m, ks))
    return RiccatiSolution(
        rho=float(rho),
        S=S,
        K_fb=np.ascontiguousarray(K[:, :, :n]),
        K_ff=np.ascontiguousarray(K[:, :, n:]),
        P0=P,
        P_ee=P_ee,
        Minv=Minv,
        L=L,
        G=G,
        T_v=T_v.reshape(ks, kv),
        T_s=T_s.reshape(ks, ks),
    )


class LQRTracker:
    """Exact solver of the linear feedback layer (paper eq. 7b) with the 2DOF gain split (eq. 14).

    Parameters
    ----------
    problem : Problem
        A linear problem (``A``, ``B`` set) with a full-order reference (``C = I``).
    cache_size : int
        How many Riccati solutions (one per distinct ``(rho, input reference used)``) to keep.

    Attributes
    ----------
    riccati_solves : int
        How many times the Riccati recursion has been run (cache misses).

    Raises
    ------
    ValueError
        If the problem is not linear, or ``C != I`` (the 2DOF split needs a full-order reference).
    """

    def __init__(self, problem: Problem, cache_size: int = 16) -> None:
        if not problem.is_linear:
            raise ValueError("LQRTracker needs a linear problem (A and B set)")
        if not problem.full_order:
            raise ValueError(
                "LQRTracker: the 2DOF split e_t = x_t - r_t needs a full-order reference (C = I); "
                f"got C of shape {np.shape(problem.C)}"
            )
        self.problem = problem
        self.A = np.asarray(problem.A, dtype=float)
        self.B = np.asarray(problem.B, dtype=float)
        self.R = np.asarray(problem.R, dtype=float)
        self.u_ref = np.asarray(problem.u_ref, dtype=float)
        self.N, self.n, self.m = problem.N, problem.n, problem.m
        self.cache_size = int(cache_size)
        self._cache: OrderedDict[tuple[float, bool], RiccatiSolution] = OrderedDict()
        self.riccati_solves = 0

    # ---- the r, v, x0-independent part --------------------------------------------------------
    def riccati(self, rho: float, input_reference: bool = False) -> RiccatiSolution:
        """The cached Riccati part for ``rho`` (``S = R + rho/2 I`` when ``input_reference``)."""
        key = (float(rho), bool(input_reference))
        sol = self._cache.get(key)
        if sol is not None:
            self._cache.move_to_end(key)
            return sol
        if not rho > 0:
            raise ValueError(f"rho must be positive, got {rho}")
        S = self.R + (0.5 * rho * np.eye(self.m) if input_reference else 0.0)
        sol = _solve_riccati(self.A, self.B, self.N, float(rho), S)
        self.riccati_solves += 1
        self._cache[key] = sol
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return sol

    # ---- the cheap affine part ----------------------------------------------------------------
    def coordination(
        self,
        v: np.ndarray,
        rho: float,
        a: np.ndarray | None = None,
        w: np.ndarray | None = None,
    ) -> np.ndarray:
        """The coordination term ``nu: [N, m]`` (eq. 13-14, corrected; see module docstring).

        ``nu_t = M_t^{-1}(B^T p^e_{t+1} - s_t)``, ``p^e_t = rho/2 v_t + A^T(p^e_{t+1} - P^ee_{t+1} B nu_t)``,
        ``p^e_N = rho/2 v_N``, ``s_t = R u_ref [+ rho/2 (a_t - w_t)]``. Independent of ``r`` and ``x_0``.
        """
        sol = self.riccati(rho, a is not None)
        N, m = self.N, self.m
        v = np.asarray(v, dtype=float)
        if v.shape != (N + 1, self.n):
            raise ValueError(f"v has shape {v.shape}, expected {(N + 1, self.n)}")
        s = np.broadcast_to(self.R @ self.u_ref, (N, m))
        if a is not None:
            a = np.asarray(a, dtype=float)
            w = np.zeros_like(a) if w is None else np.asarray(w, dtype=float)
            if a.shape != (N, m) or w.shape != (N, m):
                raise ValueError(f"a and w must have shape {(N, m)}, got {a.shape} and {w.shape}")
            s = s + 0.5 * rho * (a - w)
        return (sol.T_v @ v.ravel() + sol.T_s @ np.ravel(s)).reshape(N, m)

    def gains(
        self,
        v: np.ndarray,
        rho: float,
        a: np.ndarray | None = None,
        w: np.ndarray | None = None,
    ) -> LinearGains:
        """``LinearGains(K_fb, K_ff, nu)`` of eq. (14) for this ``v`` (and ``a, w``) and ``rho``."""
        sol = self.riccati(rho, a is not None)
        return LinearGains(K_fb=sol.K_fb, K_ff=sol.K_ff, nu=self.coordination(v, rho, a, w))

    def track(
        self,
        x0: np.ndarray,
        r: np.ndarray,
        v: np.ndarray,
        rho: float,
        a: np.ndarray | None = None,
        w: np.ndarray | None = None,
        u_init: np.ndarray | None = None,
    ) -> TrackResult:
        """Solve the (x, u)-update exactly (paper eq. 7b / 6b with eq. 22).

        Parameters
        ----------
        x0 : [n] initial state ``xi``.
        r : [N+1, n] reference from the planner.
        v : [N+1, n] scaled dual of ``x = r``.
        rho : ADMM penalty.
        a, w : [N, m] input reference and its scaled dual (eq. 22), or ``None``.
        u_init : ignored (the solve is exact); accepted for interface parity with iLQR.

        Returns
        -------
        TrackResult
            ``x`` the closed-loop rollout of ``u_t = -K_fb[t] e_t - K_ff[t] mu_t - nu_t``, ``u``
            the inputs, ``gains`` the :class:`LinearGains`, ``iterations = 1``.
        """
        del u_init
        r = np.asarray(r, dtype=float)
        if r.shape != (self.N + 1, self.n):
            raise ValueError(f"r has shape {r.shape}, expected {(self.N + 1, self.n)}")
        gains = self.gains(v, rho, a, w)
        x, u = rollout_2dof(self.A, self.B, gains, r, x0)
        return TrackResult(x=x, u=u, gains=gains, iterations=1)


def _feedforward(K_ff_t: np.ndarray, r: np.ndarray, t: int) -> np.ndarray:
    """``K_ff[t] mu_t`` without forming ``mu_t``: the zero blocks of ``mu_t`` drop out."""
    tail = r[t:].ravel()
    return K_ff_t[:, : tail.size] @ tail


def apply_2dof(gains: LinearGains, r: np.ndarray, t: int, x_t: np.ndarray) -> np.ndarray:
    """The 2DOF law of eq. (14) at step ``t``: ``u_t = -K_fb[t] (x_t - r_t) - K_ff[t] mu_t - nu[t]``.

    Parameters
    ----------
    gains : LinearGains from :meth:`LQRTracker.track`.
    r : [N+1, n] the reference the gains were computed for.
    t : step, ``0 <= t < N``.
    x_t : [n] the measured state.
    """
    r = np.asarray(r, dtype=float)
    e = np.asarray(x_t, dtype=float) - r[t]
    return -gains.K_fb[t] @ e - _feedforward(gains.K_ff[t], r, t) - gains.nu[t]


def rebase_2dof(gains: LinearGains, r_from: np.ndarray, r_to: np.ndarray) -> LinearGains:
    """The same control law written for another reference: ``apply_2dof(rebased, r_to, t, x) ==
    apply_2dof(gains, r_from, t, x)`` for every ``t`` and ``x`` (the law is affine in the
    reference, so only ``nu`` changes: ``nu'_t = nu_t + K_fb[t] (r_to,t - r_from,t) +
    K_ff[t] mu_t(r_from - r_to)``). Over-relaxed ADMM tracks ``h`` but publishes ``r``."""
    r_from, r_to = np.asarray(r_from, dtype=float), np.asarray(r_to, dtype=float)
    d = r_from - r_to
    nu = np.stack([gains.nu[t] - gains.K_fb[t] @ d[t] + _feedforward(gains.K_ff[t], d, t)
                   for t in range(gains.nu.shape[0])])
    return LinearGains(K_fb=gains.K_fb, K_ff=gains.K_ff, nu=nu)


def rollout_2dof(
    A: np.ndarray, B: np.ndarray, gains: LinearGains, r: np.ndarray, x0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop rollout ``x_{t+1} = A x_t + B u_t`` with ``u_t`` from :func:`apply_2dof`.

    Returns ``x: [N+1, n]``, ``u: [N, m]``.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    r = np.asarray(r, dtype=float)
    N, n = gains.nu.shape[0], A.shape[0]
    K_fb, nu = gains.K_fb, gains.nu
    # all feedforward terms K_ff[t] mu_t at once: mu_t = rpad[t n : t n + (N+1) n]
    rpad = np.concatenate([r.ravel(), np.zeros(N * n)])
    idx = n * np.arange(N)[:, None] + np.arange((N + 1) * n)[None, :]
    ff = np.einsum("tij,tj->ti", gains.K_ff, rpad[idx])
    c = np.einsum("tij,tj->ti", K_fb, r[:N]) - ff - nu  # u_t = -K_fb[t] x_t + c_t
    Acl = A[None] - B[None] @ K_fb
    Bc = c @ B.T
    x = np.empty((N + 1, n))
    x[0] = np.asarray(x0, dtype=float)
    for t in range(N):
        x[t + 1] = Acl[t] @ x[t] + Bc[t]
    u = c - np.einsum("tij,tj->ti", K_fb, x[:N])
    return x, u
