"""The plant's closed loop, pure: when it re-solves (:class:`MPCSchedule`) and what it does each
step (:class:`PlantLoop`). The plant node is wiring around :class:`PlantLoop`; the closed-loop
study runs :class:`MPCSchedule` in process.

Each step ``t`` the loop runs the current plan's law (:func:`.execution.plan_input`: 2DOF, past
the final time the hold law of :func:`.execution.hold_law`) on the true plant (:mod:`.plant`,
with its noise), and measures the tracking error against the plan and the constraint violation.

MPC: every ``every`` steps ``t`` a re-solve for the plan that starts at step ``t + d``, the first
step it can be used at, ``d >= 1`` the steps the last re-solve took, from the model's prediction
``x^_{t+d}`` of where the current law takes the plant (``u_t`` applied now, then the law on the
prediction; this compensates the solve's own delay), with ``u_init`` the current plan shifted to
``t + d``. One solve is outstanding at a time (a boundary reached while one is pending counts an
overrun); a solution that arrives early waits for its first step, a late one is adopted at the
offset of the steps elapsed since. Re-solves end by ``mpc_deadline`` (a fraction of the time to
the next boundary) and after at most ``mpc_max_iters`` ADMM iterations (0: no cap): a real-time
iteration scheme, where the warm start carries what is left into the next re-solve.

``shrinking`` (the default: every built-in task has a fixed final time) asks each re-solve for
the remaining steps to the original final time ``N`` (the request's ``start_step``: the problem
advanced to that step, :func:`.shrinking.advance`); no re-solve starts at or past ``N``; after
``N`` the plant holds the last plan's final state for ``mpc_hold`` seconds (``N + hold`` steps in
all). ``receding`` re-solves the same horizon from every state (``mpc_steps`` steps, default
``2 N``) and refuses a time-indexed problem (:func:`.plant.check_mpc`). A new goal starts a new
solve from the current state (shrinking: a new task, its final time ``N`` steps from now).

``mpc_lockstep`` runs the loop in simulated time instead: at each boundary :meth:`PlantLoop.due`
asks for the plan from the state now and the loop does not step until it is adopted (no
deadline, no overrun, no look-ahead): the same closed loop however loaded the machine is.

``mpc_margin`` > 0: the plant measures the model error each step, the state reached against the state the
plan it follows predicted for that step (the plan's ``x``: the model's closed loop from the plan's start, so
the error adds up over the steps since the last re-solve), along the constraint normals
(:meth:`PlantLoop.measure`), and each re-solve plans against the sets tightened by ``mpc_margin`` times its
largest so far (:mod:`.tighten`).

A state or input that becomes NaN or infinite ends the run at that step (``stop_reason:
non_finite`` in the summary, with the step and the last finite state): nothing after it means
anything, and a run that blew up is never reported as finished.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .execution import hold_law, make_plan, plan_input
from .plant import PlantSettings, ProcessNoise, check_mpc, hold_steps, make_step, violation
from .problem import Problem
from .result import shift_plan
from .stochastic import lqr_gain
from .tighten import model_error

__all__ = ["MPCSchedule", "PlantLoop", "PlantStep", "SolveAsk"]


@dataclass(frozen=True)
class MPCSchedule:
    """When a plant re-solves and how many steps it runs.

    ``N`` the horizon, ``every`` steps between re-solves (0: never), ``hold`` steps held after
    the final time (shrinking), ``shrinking`` or receding, ``steps`` the receding run's length.
    A task begun at step ``task_start`` ends (shrinking) at ``task_start + N + hold``.
    """

    N: int
    every: int
    hold: int
    shrinking: bool
    steps: int

    @classmethod
    def of(cls, problem: Problem, s: PlantSettings) -> "MPCSchedule":
        """The schedule of the plant's settings (without ``mpc``: one plan, ``N`` steps)."""
        shrinking = s.mpc and s.mpc_mode == "shrinking"
        steps = (s.mpc_steps or 2 * problem.N) if s.mpc else problem.N
        return cls(problem.N, s.mpc_every if s.mpc else 0, hold_steps(s.mpc_hold, problem.dt), shrinking, steps)

    def total(self, task_start: int = 0) -> int:
        """Steps of the run (shrinking: to the final time, then the hold)."""
        return task_start + self.N + self.hold if self.shrinking else self.steps

    def last(self, task_start: int = 0) -> int:
        """No re-solve's plan starts at or past this step (shrinking: the final time)."""
        return task_start + self.N if self.shrinking else self.steps

    def due(self, t: int, ahead: int = 0, task_start: int = 0) -> bool:
        """A re-solve is due at step ``t`` for the plan that starts ``ahead`` steps later."""
        return bool(self.every) and t % self.every == 0 and t + ahead < self.last(task_start)

    def start_step(self, t_plan: int, task_start: int = 0) -> int:
        """The original step a plan first used at step ``t_plan`` starts at (shrinking; else 0)."""
        return t_plan - task_start if self.shrinking else 0


@dataclass(frozen=True)
class SolveAsk:
    """A solve the plant asks for: from ``x0`` (to ``goal``, None: the problem's), warm-started from
    ``u_init`` (and the duals shifted by ``shift``; None: cold), in at most ``max_iterations`` ADMM
    iterations (0: no cap) and ``deadline`` s (0: none), for the plan that starts at original
    step ``start_step`` (shrinking; 0: the problem as it is), its sets tightened by ``margin``
    (:mod:`.tighten`; 0: as they are)."""

    solve_id: int
    x0: np.ndarray
    u_init: np.ndarray | None
    goal: np.ndarray | None
    shift: int | None
    max_iterations: int
    deadline: float
    start_step: int
    margin: float = 0.0


@dataclass(frozen=True)
class PlantStep:
    """One executed step: the step count after it, the state reached, the input applied, the
    tracking error against the plan, the worst constraint violation, the solve whose plan ran,
    the solve asked for at this step (or None) and whether the run has ended (``non_finite``: it
    ended because the state or the input went NaN or infinite)."""

    t: int
    x: np.ndarray
    u: np.ndarray
    tracking_error: float
    violation: float
    executing: int
    ask: SolveAsk | None
    done: bool
    non_finite: bool = False


class PlantLoop:
    """The plant's closed loop (module docstring): its state, the plan it executes, the solve it
    waits for and its measurements.

    ``for_goal(goal)`` is the problem of a goal (its success set: the summary's terminal error).
    ``stepper`` is the true plant's one-step map ``x_{t+1} = stepper(x_t, u_t)`` (numpy in and out; default
    :func:`.plant.make_step` of the settings; the MuJoCo plant's is :class:`lca_ros.mujoco.plant.MujocoStepper`).
    """

    def __init__(self, problem: Problem, settings: PlantSettings,
                 for_goal: Callable[[np.ndarray], Problem] | None = None, stepper: Callable | None = None) -> None:
        p = self.problem = problem
        self.settings, self.for_goal = settings, for_goal or (lambda goal: problem)
        self.schedule = MPCSchedule.of(p, settings)
        if settings.mpc and not self.schedule.shrinking:
            check_mpc(p)
        self.deadline = settings.mpc_deadline * settings.mpc_every / settings.plant_rate_hz
        self.step_fn = stepper or make_step(p, settings.plant_integrator, settings.plant_substeps, settings.mismatch)
        self.predict = make_step(p, "model")  # the model the solvers plan with (no mismatch, no noise)
        self.noise = ProcessNoise(p, settings.noise, settings.noise_std, np.random.default_rng(settings.noise_seed))
        self.K_lqr = lqr_gain(p.A, p.B, p.Q[0], p.R) if p.is_linear and p.H is not None else None
        for f in (self.step_fn, self.predict):  # compile
            f(np.asarray(p.x0, dtype=float), np.asarray(p.u_ref, dtype=float))
        if self.schedule.shrinking:  # the hold's linearisation, traced once before the loop runs
            hold_law(p, p.x0)
        self.solve_id = 0
        self.measures_here = True  # tick measures the state it steps to (False: MeasuredLoop measures the odometry)
        self.restart(p.x0)

    def restart(self, x0, goal=None) -> None:
        """A new run from state ``x0`` (to ``goal``; None: the problem's): no plan, step 0, nothing
        measured, the noise from its seed again; solve ids go on counting (a serving plant's next goal)."""
        if isinstance(self.noise, ProcessNoise):  # (a measured plant's noise is the robot's)
            self.noise.rng = np.random.default_rng(self.settings.noise_seed)
        self.x = np.asarray(x0, dtype=float)
        self.goal = None if goal is None else np.asarray(goal, dtype=float)
        self.requested_goal = None  # the goal of the last request
        self.goals_seen = self.t = self.task_start = 0
        self.total = self.schedule.total()
        self.outstanding = None  # (solve_id, the step its plan starts at, the step it was asked at, start_step)
        self.waiting = None  # (plan, its first step): a solution that arrived before its first step
        self.ahead = 1  # steps between a re-solve's request and its first use (its last latency)
        self.plan, self.plan_t = None, 0  # the plan executed (make_plan) and its index now
        self.errors, self.violations = [], []
        self.solves = self.overruns = 0
        # the largest model error measured (:meth:`measure`: the state reached against its plan's, along the
        # constraint normals; mpc_margin > 0; None: not measured): a run's own, so a serving plant's goal does
        # not plan with the margin of the goal before it
        self.model_error = None
        self.done = False
        self.non_finite = None  # {"step", "input_finite", "last_finite_state"} once the run blew up
        self._last_boundary = -1

    # ---- solves ------------------------------------------------------------------------------
    def ask(self, x0=None, ahead: int = 0, max_iterations: int = 0, deadline: float = 0.0) -> SolveAsk:
        """The solve for the plan that starts ``ahead`` steps from now at state ``x0`` (default: now,
        at the current state), warm-started from the current plan advanced to that step."""
        u_init = shift = None
        if self.plan is not None:  # receding horizon: warm start from the plan, advanced
            shift = min(self.plan_t + ahead, self.plan["u"].shape[0])
            u_init = shift_plan(self.plan["u"], shift)
        self.solve_id += 1
        start_step = self.schedule.start_step(self.t + ahead, self.task_start)
        self.outstanding = (self.solve_id, self.t + ahead, self.t, start_step)
        self.requested_goal = None if self.goal is None else self.goal.copy()
        margin = self.settings.mpc_margin * (self.model_error or 0.0) if self.settings.mpc else 0.0
        return SolveAsk(self.solve_id, self.x if x0 is None else np.asarray(x0, dtype=float), u_init, self.goal,
                        shift, int(max_iterations), float(deadline), start_step, float(margin))

    def adopt(self, x, u, gains, r) -> SolveAsk | None:
        """The outstanding solve's solution: executed from its first step (it waits for it if that
        is still ahead); returns the solve of a goal that came meanwhile, if any."""
        _, t_start, t_asked, start_step = self.outstanding
        # end: the plan's index of the final time (shrinking: N - start_step; past it, padding)
        plan = make_plan(x, u, gains, r, end=np.shape(u)[0] - start_step)
        self.outstanding = None
        self.solves += 1
        if t_start > t_asked:  # a re-solve: the steps it took are the next one's look-ahead
            self.ahead = min(max(1, self.t - t_asked), self.problem.N - 1)
        if self.t < t_start:
            self.waiting = (plan, t_start)
            return None
        self.plan, self.plan_t = plan, self.t - t_start
        if self.done:  # a goal solve after the loop ended: run it again
            self.done, self.t, self.errors, self.violations = False, 0, [], []
        return self._newer_goal()

    def _newer_goal(self) -> SolveAsk | None:
        """A goal that arrived while a solve was outstanding: asked for now (with mpc the next
        boundary's request carries it anyway)."""
        if self.settings.mpc or self.outstanding is not None or self.goal is None:
            return None
        if self.requested_goal is None or not np.array_equal(self.requested_goal, self.goal):
            return self.ask()
        return None

    def goal_from(self, position) -> np.ndarray:
        """The goal whose leading (at most 3) coordinates are ``position``, the rest as now."""
        goal = np.array(self.goal if self.goal is not None else self.problem.goal, dtype=float)
        k = min(len(goal), 3)
        goal[:k] = np.asarray(position, dtype=float)[:k]
        return goal

    def new_goal(self, goal) -> SolveAsk | None:
        """A new (checked) goal: a new task from the current state; its solve now, unless one is
        outstanding (then once that one is adopted: a flood of goals coalesces)."""
        self.goal = np.asarray(goal, dtype=float)
        self.task_start = 0 if self.done else self.t
        self.total = self.schedule.total(self.task_start) if self.schedule.shrinking else self.total
        self.goals_seen += 1
        return self.ask() if self.outstanding is None else None

    # ---- the closed loop ---------------------------------------------------------------------
    def control(self, x, ahead: int = 0) -> np.ndarray:
        """The current plan's law at state ``x``, ``ahead`` steps from now (:func:`plan_input`)."""
        return plan_input(self.plan, self.plan_t + ahead, x, self.problem.input_box, self.K_lqr)

    def predicted(self, u, steps: int) -> np.ndarray:
        """The model's state ``steps`` steps from now: ``u`` applied now, then the plan's law."""
        x = self.predict(self.x, u)
        for j in range(1, steps):
            x = self.predict(x, self.control(x, j))
        return np.asarray(x, dtype=float)

    def due(self) -> SolveAsk | None:
        """Lockstep: the re-solve of a boundary reached, from the state now (the loop then waits for
        it: :meth:`tick` does nothing while it is outstanding); None otherwise."""
        if not (self.settings.mpc_lockstep and self.plan is not None and not self.done) or self.outstanding:
            return None
        if self.plan_t == 0 or not self.schedule.due(self.t, 0, self.task_start) or self.t == self._last_boundary:
            return None  # (a plan adopted at this very step is this step's re-solve)
        self._last_boundary = self.t
        return self.ask(max_iterations=self.settings.mpc_max_iters)

    def _due_ask(self, u) -> SolveAsk | None:
        """At an MPC boundary: the re-solve (or an overrun, while one is outstanding)."""
        if self.settings.mpc_lockstep or not self.schedule.due(self.t, self.ahead, self.task_start) \
                or self.t == self._last_boundary:
            return None
        self._last_boundary = self.t
        if self.outstanding is not None:
            self.overruns += 1
            return None
        if self.waiting is not None:  # a waiting plan is on time: no new request until it runs
            return None
        d = self.ahead  # the plan for step t+d, from where the model says the law takes the plant
        return self.ask(self.predicted(u, d), ahead=d, max_iterations=self.settings.mpc_max_iters,
                        deadline=self.deadline)

    def tick(self) -> PlantStep | None:
        """One plant step (None: no plan yet, the run has ended, or, lockstep, a re-solve is awaited)."""
        if self.plan is None or self.done or (self.settings.mpc_lockstep and self.outstanding is not None):
            return None
        if self.waiting is not None and self.t >= self.waiting[1]:
            (self.plan, start), self.waiting = self.waiting, None
            self.plan_t = self.t - start
        p = self.problem
        if self.schedule.shrinking and self.plan_t >= self.plan["end"] and "hold" not in self.plan:
            self.plan["hold"] = hold_law(p, self.plan["x"][self.plan["end"]])  # past the final time: hold
        u = self.control(self.x)
        with np.errstate(over="ignore", invalid="ignore"):  # a blow-up is measured, and said below
            x = self.noise(self.step_fn(self.x, u))
            planned = self.plan["x"][min(self.plan_t + 1, self.plan["end"])]  # the plan's state of this step
            err = float(np.linalg.norm(x - planned))
            viol = violation(p, x, min(self.t + 1, p.N))
            if self.measures_here:  # (MeasuredLoop: x is the model's prediction here, measured on the odometry)
                self.measure(x, planned)
        ask = self._due_ask(u)  # (after this step's model error is measured: a re-solve asked now plans with it)
        if self.non_finite is None and not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
            self.non_finite = {"step": self.t + 1, "input_finite": bool(np.all(np.isfinite(u))),
                               "last_finite_state": self.x.tolist()}
        self.x = x
        self.t += 1
        self.plan_t += 1
        self.errors.append(err)
        self.violations.append(viol)
        self.done = self.t >= self.total or self.non_finite is not None
        executing = self.solve_id - (self.outstanding is not None or self.waiting is not None)
        return PlantStep(self.t, self.x, u, err, viol, executing, ask, self.done, self.non_finite is not None)

    def measure(self, x, planned) -> None:
        """``mpc_margin`` > 0: the model error of a step, the state reached ``x`` against the state ``planned``
        that the plan it followed predicted for it, along the constraint normals (:func:`.tighten.model_error`
        of ``x - planned``), into the largest so far (:attr:`model_error`); nothing of a non-finite state."""
        if self.settings.mpc_margin > 0 and np.all(np.isfinite(x)):
            e = model_error(self.problem, np.asarray(x, dtype=float) - np.asarray(planned, dtype=float))
            self.model_error = e if self.model_error is None else max(self.model_error, e)

    def summary(self) -> dict:
        """The closed loop's figures (terminal error against the goal's problem, its success)."""
        p = self.problem if self.goal is None else self.for_goal(self.goal)
        with np.errstate(over="ignore", invalid="ignore"):
            return self._summary(p)

    def _summary(self, p: Problem) -> dict:
        err = p.terminal_error(self.x)
        viol = np.asarray(self.violations) if self.violations else np.zeros(1)
        return {
            "terminal_error": float(err),
            "success": bool(err <= p.success_radius),
            "rms_tracking_error": float(np.sqrt(np.mean(np.square(self.errors)))) if self.errors else 0.0,
            "constraint_violations": int(np.sum(viol > 1e-6)),
            "max_violation": float(max(0.0, np.max(viol))) if np.isfinite(np.max(viol)) else 0.0,
            "steps": int(self.t),
            "mpc_solves": int(self.solves),
            "mpc_overruns": int(self.overruns),
            # the re-solve the plant was still waiting for at the end (None: none)
            "outstanding_solve": None if self.outstanding is None else int(self.outstanding[0]),
            # the largest model error measured, the margin's (the state reached against the plan's, along the
            # constraint normals; None: not measured, mpc_margin 0)
            "model_error": None if self.model_error is None else float(self.model_error),
            "stop_reason": "non_finite" if self.non_finite is not None else "finished",
            "non_finite": self.non_finite,
            "x_final": self.x.tolist(),
        }
