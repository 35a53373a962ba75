"""The r-update of one problem (:class:`Planner`): the closed forms where they apply, else one
DPP-parametrised cvxpy problem (QP; obstacles by enumeration or big-M MIQP), see the package
docstring."""

from __future__ import annotations

import itertools
import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..problem import Problem
from .closed_form import closed_form_bounds, closed_form_r, step_sets
from .sets import InfeasiblePlanError, big_m, diagnose, feasible, outside_faces

__all__ = ["Plan", "Planner"]

QP_SOLVER = "OSQP"
# OSQP with solution polishing (an active-set refinement) is exact to ~1e-10 on the measured
# problems and the fastest; a call whose OSQP solve fails, is unpolished or lands a hair outside a
# face falls back to CLARABEL with tight tolerances, for that call only (CLARABEL's defaults leave
# ~1e-3 errors in r: the objective without its constant is ~1e4 and the gap tolerance is relative).
QP_OPTS = {
    "OSQP": dict(polish=True, eps_abs=1e-7, eps_rel=1e-7, max_iter=20000),
    "CLARABEL": dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10),
}
FALLBACK_QP_SOLVER = "CLARABEL"
#: The fallback chain of the default planner: each call tries these in order and keeps the first
#: accurate answer; the next call starts again at the first.
QP_SOLVERS = (QP_SOLVER, FALLBACK_QP_SOLVER)
MIQP_SOLVER = "SCIP"
_OK = ("optimal",)
# SCIP stopped at its gap limit reads "optimal_inaccurate" in cvxpy; its point is feasible and
# the polishing QP re-solves it accurately with the binaries fixed.
_MIQP_OK = ("optimal", "optimal_inaccurate")
SCIP_PARAMS = {"limits/gap": 1e-6}


@dataclass(frozen=True)
class Plan:
    """One r-update: ``r [N+1, q]`` (``r[0] = C x0``), ``a [N, m]`` or ``None``."""

    r: np.ndarray
    a: np.ndarray | None
    solve_time_s: float
    status: str


class Planner:
    """The r-update of one :class:`Problem`; build once, call :meth:`update` every iteration.

    Parameters
    ----------
    problem: the OCP.
    qp_solver: cvxpy solver for the convex case (default OSQP, polished); the chain a call goes
        down is :attr:`qp_solvers`: this solver, then the rest of :data:`QP_SOLVERS` (CLARABEL)
        where it fails (that call only).
    miqp_solver: cvxpy solver for obstacles (default SCIP).
    tol: the largest constraint violation accepted on the output (default 1e-6).
    input_in_qp: put ``a`` in the cvxpy problem instead of the exact projection ``clip``.
    solver_opts: extra keyword arguments for the QP solver.
    exact_boxes: when every state constraint is an axis bound and every ``Q_t`` diagonal, solve
        the r-update exactly as the clipped closed form (no solver); False forces cvxpy.
    obstacle_method: ``"enumerate"`` (default: exact disjunctive form, one QP, see
        :meth:`_build_enumeration`) or ``"bigm"`` (the paper's MIQP with workspace big-M, SCIP,
        then a polishing QP with the binaries fixed).

    The solve path (:attr:`path`: ``"closed_form"``, ``"qp"``, ``"enumerate"`` or ``"bigm"``) is
    picked here, once, and every :meth:`update` takes it.
    """

    def __init__(
        self,
        problem: Problem,
        qp_solver: str = QP_SOLVER,
        miqp_solver: str = MIQP_SOLVER,
        tol: float = 1e-6,
        input_in_qp: bool = False,
        solver_opts: dict | None = None,
        obstacle_method: str = "enumerate",
        exact_boxes: bool = True,
    ) -> None:
        self.problem = problem
        self.N, self.q, self.m = problem.N, problem.q, problem.m
        self.tol = float(tol)
        self.qp_solver, self.miqp_solver = qp_solver, miqp_solver
        self.qp_solvers = (qp_solver,) + tuple(x for x in QP_SOLVERS[1:] if x != qp_solver)
        self.solver_opts = dict(solver_opts or {})
        self._C = np.asarray(problem.C, dtype=float)
        self._Q = np.asarray(problem.Q, dtype=float)
        self._g = np.asarray(problem.goal_ref, dtype=float)
        self._Qg2 = 2.0 * np.einsum("tij,tj->ti", self._Q[1:], self._g[1:])  # [N, q]
        box = problem.input_box
        self._lo = None if box is None else np.asarray(box.lower, dtype=float)
        self._hi = None if box is None else np.asarray(box.upper, dtype=float)
        self._cons = step_sets(problem)  # state constraints at steps >= 1 only (r_0 is pinned)
        self._obstacles = tuple(problem.obstacles)
        self._workspace = None
        if self._obstacles:
            lo, hi = (np.asarray(w, dtype=float) for w in problem.workspace)
            self._workspace = (lo, hi)
        # [n_obstacles, 4] per-face big-M, derived from the workspace (see :func:`big_m`)
        self.big_M = np.array([big_m(ob, problem.workspace) for ob in self._obstacles]).reshape(-1, 4)
        # the closed-form rule (the fused loop's too): with axis-aligned bounds and diagonal weights
        # the r-update separates per coordinate and its exact solution is the unconstrained
        # minimiser clipped to the bounds (no solver); exact_boxes=False keeps the solver for them
        bounds = closed_form_bounds(problem)
        self.r_closed_form = bounds is not None and (exact_boxes or not self._cons)
        self._box = bounds if self.r_closed_form and self._cons else None
        self.input_in_qp = bool(input_in_qp and box is not None)
        self.closed_form = problem.planner_is_closed_form or (self.r_closed_form and not self.input_in_qp)
        if obstacle_method not in ("enumerate", "bigm"):
            raise ValueError(f"obstacle_method must be 'enumerate' or 'bigm', got {obstacle_method!r}")
        self.obstacle_method = obstacle_method if self._obstacles else None
        self.path = "closed_form" if self.closed_form else (self.obstacle_method or "qp")
        self._update = {"closed_form": self._closed_form, "qp": self._qp, "enumerate": self._enumerated,
                        "bigm": self._big_m}[self.path]
        self.n_builds = 0
        self.n_fallbacks = 0  # calls that went past the first solver of their chain
        self.last_solver: str | None = None  # the solver that answered the last call (None: no solver)
        self.prob = None
        self.polish_prob = None
        self._copies: dict = {}  # (problem id, solver) -> the same cvxpy problem, compiled for that solver
        if not self.closed_form:
            self._build()

    # ---- construction ---------------------------------------------------------------------
    def _objective(self, cp, R):
        """``sum_{t>=1} (r_t-g_t)^T Q_t (r_t-g_t) + rho/2 ||y_t - r_t||^2`` up to a constant, for
        ``R [N, q]`` holding ``r_1..r_N`` (DPP: ``rho/2`` times a parameter-free square, plus a
        parameter-linear term)."""

        import scipy.sparse as sp  # noqa: PLC0415  (SciPy only where the r-update needs a solver, as cvxpy)

        z = cp.vec(R, order="C")
        Qbig = sp.block_diag(list(self._Q[1:]), format="csc")
        return cp.quad_form(z, cp.psd_wrap(Qbig)) + self._rho_half * cp.sum_squares(z) + self._lin_r @ z

    def _polytope_rows(self, t: int):
        """``(G, h)`` of every convex set on ``r_t`` (state constraints, workspace if obstacles)."""
        Gs, hs = [], []
        for c, steps in self._cons:
            if t in steps:
                Gs.append(np.asarray(c.G, dtype=float))
                hs.append(np.asarray(c.h, dtype=float))
        if self._workspace is not None:
            lo, hi = self._workspace
            G = np.vstack([np.eye(self.q), -np.eye(self.q)])
            h = np.concatenate([hi, -lo])
            keep = np.isfinite(h)
            Gs.append(G[keep])
            hs.append(h[keep])
        if not Gs:
            return np.zeros((0, self.q)), np.zeros(0)
        return np.vstack(Gs), np.concatenate(hs)

    def _convex_cons(self, R, steps=None):
        """State constraints (and workspace bounds) on ``R [N, q] = r_1..r_N`` at ``steps``."""
        steps = set(range(1, self.N + 1) if steps is None else steps)
        cons = []
        for c, csteps in self._cons:
            idx = [s - 1 for s in csteps if s in steps]
            if idx:
                G, h = np.asarray(c.G, dtype=float), np.asarray(c.h, dtype=float)
                cons.append(R[idx] @ G.T <= np.broadcast_to(h, (len(idx), h.shape[0])))
        if self._workspace is not None:
            idx = sorted(s - 1 for s in steps)
            lo, hi = self._workspace
            for k in range(self.q):
                if idx and np.isfinite(lo[k]):
                    cons.append(R[idx, k] >= lo[k])
                if idx and np.isfinite(hi[k]):
                    cons.append(R[idx, k] <= hi[k])
        return cons

    def _build(self) -> None:
        import cvxpy as cp  # noqa: PLC0415  (cvxpy only where the r-update needs a solver: never on the batched path)

        N, q, m = self.N, self.q, self.m
        self._rho_half = cp.Parameter(nonneg=True, name="rho_half")
        self._lin_r = cp.Parameter(N * q, name="lin_r")  # -(2 Q_t g_t + rho y_t), t >= 1
        self._r = r = cp.Variable((N + 1, q), name="r")
        self._r0 = cp.Parameter(q, name="r0")
        # the a-part (only with input_in_qp; otherwise a = clip(y_a), the exact projection)
        a_obj, a_cons = 0, []
        if self.input_in_qp:
            self._a = a = cp.Variable((N, m), name="a")
            self._lin_a = cp.Parameter(N * m, name="lin_a")  # -rho y_a
            av = cp.vec(a, order="C")
            a_obj = self._rho_half * cp.sum_squares(av) + self._lin_a @ av
            for k in range(m):
                if np.isfinite(self._lo[k]):
                    a_cons.append(a[:, k] >= self._lo[k])
                if np.isfinite(self._hi[k]):
                    a_cons.append(a[:, k] <= self._hi[k])
        if self.obstacle_method == "enumerate":
            self.prob = self._build_enumeration(cp, a_obj, a_cons)
        else:
            obj = self._objective(cp, r[1:]) + a_obj
            cons = [r[0] == self._r0] + self._convex_cons(r[1:]) + a_cons
            self._b, self._b_fixed = [], []
            obst_mi, obst_fixed = [], []
            for ob, M in zip(self._obstacles, self.big_M):
                b = cp.Variable((N, 4), boolean=True, name=f"b_{ob.name}")
                bf = cp.Parameter((N, 4), name=f"bfix_{ob.name}")
                self._b.append(b)
                self._b_fixed.append(bf)
                i, j = ob.axes
                (xmin, ymin), (xmax, ymax) = ob.lower, ob.upper
                s = [r[1:, i] - xmin, xmax - r[1:, i], r[1:, j] - ymin, ymax - r[1:, j]]
                obst_mi += [s[k] <= M[k] * b[:, k] for k in range(4)] + [cp.sum(b, axis=1) <= 3]
                obst_fixed += [s[k] <= M[k] * bf[:, k] for k in range(4)]
            self.prob = cp.Problem(cp.Minimize(obj), cons + obst_mi)
            if self._obstacles:
                self.polish_prob = cp.Problem(cp.Minimize(obj), cons + obst_fixed)
        for p in (self.prob, self.polish_prob):
            if p is not None and not p.is_dcp(dpp=True):  # pragma: no cover - construction bug
                raise AssertionError("planner problem is not DPP")
        self.n_builds += 1

    def _build_enumeration(self, cp, extra_obj, extra_cons):
        """Disjunctive form of the obstacles, exact because every set acts on one step: one copy
        ``R_c [N, q]`` of ``r_1..r_N`` per choice ``c`` of one outside face per obstacle, each
        row constrained to the step's polytope and the chosen faces, only where that
        intersection is non-empty (decided once here by LP: it depends on no parameter). One QP
        solves every copy; per step the cheapest feasible copy is the MIQP's global optimum."""
        N, q = self.N, self.q
        faces = [outside_faces(ob, q) for ob in self._obstacles]
        self._combos = list(itertools.product(range(4), repeat=len(self._obstacles)))
        feas = np.zeros((N, len(self._combos)), dtype=bool)
        for t in range(1, N + 1):
            G, h = self._polytope_rows(t)
            for ci, combo in enumerate(self._combos):
                Gf = np.vstack([G] + [faces[o][f][0][None, :] for o, f in enumerate(combo)])
                hf = np.concatenate([h] + [[faces[o][f][1]] for o, f in enumerate(combo)])
                feas[t - 1, ci] = feasible(Gf, hf)
        self._combo_feasible = feas
        self._R = []
        ecost, econs = 0, []
        for ci, combo in enumerate(self._combos):
            Rc = cp.Variable((N, q), name=f"r_combo{ci}")
            self._R.append(Rc)
            steps = [t for t in range(1, N + 1) if feas[t - 1, ci]]
            ecost = ecost + self._objective(cp, Rc)
            econs += self._convex_cons(Rc, steps)
            idx = [t - 1 for t in steps]
            for o, f in enumerate(combo):
                g, hb = faces[o][f]
                if idx:
                    econs.append(Rc[idx] @ g <= hb)
        return cp.Problem(cp.Minimize(ecost + extra_obj), econs + list(extra_cons))

    # ---- the update -----------------------------------------------------------------------
    def update(self, y_r, rho: float, y_a=None, x0=None) -> Plan:
        """Solve the r-update for ``y_r [N+1, q]`` (and ``y_a [N, m]`` when the problem has an
        input box; ignored otherwise). ``x0`` (default ``problem.x0``) pins ``r_0 = C x0``.
        Raises :class:`InfeasiblePlanError` when no plan satisfies the constraints."""
        t_start = time.perf_counter()
        N, q, m = self.N, self.q, self.m
        y_r = np.asarray(y_r, dtype=float)
        if y_r.shape != (N + 1, q):
            raise ValueError(f"y_r has shape {y_r.shape}, expected {(N + 1, q)}")
        rho = float(rho)
        if not rho > 0:
            raise ValueError(f"rho must be > 0, got {rho}")
        r0 = self._C @ np.asarray(self.problem.x0 if x0 is None else x0, dtype=float)
        a_needed = self._lo is not None
        if a_needed:
            if y_a is None:
                raise ValueError("this problem has an input box: update needs y_a")
            y_a = np.asarray(y_a, dtype=float)
            if y_a.shape != (N, m):
                raise ValueError(f"y_a has shape {y_a.shape}, expected {(N, m)}")

        r, a, status = self._update(y_r, rho, y_a if a_needed else None, r0)
        if a is None and a_needed:
            a = np.clip(y_a, self._lo, self._hi)
        self._verify(r, a, status)
        return Plan(r, a, time.perf_counter() - t_start, status)

    def _closed_form(self, y_r, rho, y_a, r0):
        """Path ``closed_form``: :func:`closed_form_r`, clipped to the axis bounds where there are any."""
        r = closed_form_r(self._Q, self._g, y_r, rho, r0)
        if self._box is not None:
            r[1:] = np.clip(r[1:], self._box[0], self._box[1])
        self.last_solver = None
        return r, None, "closed_form"

    def _set_parameters(self, y_r, rho, y_a, r0) -> None:
        self._r0.value = r0
        self._rho_half.value = 0.5 * rho
        self._lin_r.value = -(self._Qg2 + rho * y_r[1:]).ravel()
        if self.input_in_qp:
            self._lin_a.value = -(rho * y_a).ravel()

    def _answer(self, r0, status):
        """``(r, a, status)`` from the solved cvxpy problem (``a`` None: the caller's clip)."""
        r = np.array(self._r.value, dtype=float)
        r[0] = r0
        return r, (np.array(self._a.value, dtype=float) if self.input_in_qp else None), status

    def _qp(self, y_r, rho, y_a, r0):
        """Path ``qp``: the convex QP, down the solver chain until an answer is accurate (an
        "optimal" first-order solution a hair outside a face is not)."""
        self._set_parameters(y_r, rho, y_a, r0)

        def accurate():
            r = np.array(self._r.value, dtype=float)
            r[0] = r0
            return not self._violates(r)

        status = self._solve_qp(self.prob, accurate)
        if status not in _OK:
            raise InfeasiblePlanError(self.diagnose() or self._solver_failure(status))
        return self._answer(r0, status)

    def _enumerated(self, y_r, rho, y_a, r0):
        """Path ``enumerate``: one QP over every feasible face choice, the cheapest per step."""
        N, q = self.N, self.q
        if not self._combo_feasible.any(axis=1).all():
            raise InfeasiblePlanError(self.diagnose() or self._solver_failure("no feasible face"))
        self._set_parameters(y_r, rho, y_a, r0)
        status = self._solve_qp(self.prob)
        if status not in _OK:
            raise InfeasiblePlanError(self.diagnose() or self._solver_failure(status))
        r = np.empty((N + 1, q))
        r[0] = r0
        cands = np.stack([np.asarray(R.value, dtype=float) for R in self._R], axis=1)  # [N, c, q]
        d = cands - self._g[1:, None, :]
        e = cands - y_r[1:, None, :]
        cost = np.einsum("tci,tij,tcj->tc", d, self._Q[1:], d) + 0.5 * rho * np.sum(e * e, axis=2)
        cost = np.where(self._combo_feasible, cost, np.inf)
        r[1:] = cands[np.arange(N), np.argmin(cost, axis=1)]
        return r, (np.array(self._a.value, dtype=float) if self.input_in_qp else None), status

    def _big_m(self, y_r, rho, y_a, r0):
        """Path ``bigm``: the MIQP (SCIP), then the QP with its binaries fixed (the chain)."""
        self._set_parameters(y_r, rho, y_a, r0)
        status = self._solve(self.prob, self.miqp_solver)
        if status in _MIQP_OK:
            for b, bf in zip(self._b, self._b_fixed):
                bf.value = np.clip(np.round(b.value), 0.0, 1.0)
            status = self._solve_qp(self.polish_prob)
        if status not in _OK:
            raise InfeasiblePlanError(self.diagnose() or self._solver_failure(status))
        return self._answer(r0, status)

    def _solve_qp(self, prob, accurate=None) -> str:
        """``prob`` down :attr:`qp_solvers`: the first status that is optimal (and ``accurate()``,
        where given) ends the call; the next call starts at the first solver again. Each solver
        has its own copy of the problem (the same variables and parameters), so a fallback does
        not make cvxpy compile the problem again for the other solver on the next call."""
        status = "no solver"
        for i, solver in enumerate(self.qp_solvers):
            if i == 1:
                self.n_fallbacks += 1
            status = self._solve(self._for(prob, solver, i), solver)
            self.last_solver = solver
            if status in _OK and (accurate is None or accurate()):
                return status
        return status

    def _for(self, prob, solver: str, i: int):
        """``prob`` itself for the first solver, a copy compiled for ``solver`` for a later one."""
        if i == 0:
            return prob
        import cvxpy as cp  # noqa: PLC0415  (cvxpy only where the r-update needs a solver: never on the batched path)

        key = (id(prob), solver)
        if key not in self._copies:
            self._copies[key] = cp.Problem(prob.objective, prob.constraints)
        return self._copies[key]

    def _solve(self, prob, solver: str) -> str:
        import cvxpy as cp  # noqa: PLC0415  (cvxpy only where the r-update needs a solver: never on the batched path)

        opts = dict(QP_OPTS.get(solver, {}))
        if solver == self.qp_solver:
            opts.update(self.solver_opts)
        if solver == "SCIP":
            opts.setdefault("scip_params", dict(SCIP_PARAMS))
        try:
            with warnings.catch_warnings():
                if solver == "SCIP":  # stopping at the gap limit reads "inaccurate"; polished after
                    warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                prob.solve(solver=solver, warm_start=True, **opts)
            status = str(prob.status)
        except cp.error.SolverError as e:
            status = f"solver_error: {e}".splitlines()[0]
        if solver == "OSQP" and opts.get("polish") and status == "optimal":
            info = getattr(prob.solver_stats.extra_stats, "info", None)
            if getattr(info, "status_polish", 1) != 1:  # polish failed: not accurate enough
                status = "unpolished"
        return status

    def _solver_failure(self, status: str) -> str:
        solver = self.miqp_solver if self.path == "bigm" else " then ".join(self.qp_solvers)
        return (
            f"{self.problem.name}: planner solver {solver} failed ({status}) although every step's "
            f"constraint set is non-empty"
        )

    # ---- checks ---------------------------------------------------------------------------
    def violation(self, r, a=None) -> dict[str, float]:
        """Worst violation per named set on a plan (steps >= 1; <= 0 holds). The same sets as
        ``problem.constraint_violation`` with step 0 left out, plus the workspace bounds when
        obstacles are present."""
        r = np.asarray(r)
        out: dict[str, float] = {}
        for c, steps in self._cons:
            v = float(max(np.max(np.asarray(c.G) @ r[t] - np.asarray(c.h)) for t in steps))
            out[c.name] = max(out.get(c.name, -np.inf), v)
        for ob in self._obstacles:
            out[ob.name] = max(out.get(ob.name, -np.inf), float(np.max(ob.depth(r[1:]))))
        if self._workspace is not None:
            lo, hi = self._workspace
            out["workspace bounds"] = float(max(np.max(r[1:] - hi), np.max(lo - r[1:])))
        if self._lo is not None and a is not None:
            out[self.problem.input_box.name] = self.problem.input_box.violation(a)
        return out

    def _violates(self, r) -> bool:
        return any(v > self.tol for v in self.violation(r).values())

    def _verify(self, r, a, status: str) -> None:
        if not (np.all(np.isfinite(r)) and (a is None or np.all(np.isfinite(a)))):
            raise InfeasiblePlanError(f"{self.problem.name}: planner returned non-finite values ({status})")
        bad = {k: v for k, v in self.violation(r, a).items() if v > self.tol}
        if bad:
            worst = ", ".join(f"'{k}' by {v:.2e}" for k, v in bad.items())
            raise InfeasiblePlanError(
                f"{self.problem.name}: planner solution ({status}) violates {worst} (tol {self.tol:g})"
            )

    def diagnose(self) -> str | None:
        """Why the constraint sets admit no plan, as one line, or ``None`` when every step is
        feasible (:func:`.sets.diagnose`)."""
        return diagnose(self.problem.name, self.N, self.q, self._cons, self._workspace, self._obstacles)
