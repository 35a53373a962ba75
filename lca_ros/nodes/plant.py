"""``/lca/plant``: the simulated plant that requests solves and executes their feedback law.

Start-up: once ``/lca/planner``, ``/lca/tracker``, ``/lca/dual`` (and ``/lca/launcher`` with
``wait_launcher``) have announced readiness on ``/lca/ready`` and every protocol topic is
matched, it publishes ``SolveRequest(1, x0)``. Once the solution of solve ``s`` (its final
Reference and Trajectory, which the dual node republishes on ``/lca/solution/*``) has arrived, it
runs the law in closed loop, one step per timer tick (``plant_rate_hz``):

- linear: ``u_t = apply_2dof(gains, r, t, x)`` (eq. 14); with noise (``problem.H``) the 2DOF law
  runs on the noise-free nominal ``x^d = x*`` and the deviation is fed back once through
  ``K_LQR = lqr_gain(A, B, Q_0, R)``: ``u_t = apply_2dof(gains, r, t, x^d_t) - K_LQR (x_t - x^d_t)``;
- nonlinear: ``u_t = u*_t + K_t (x_t - x*_t)``;

clipped to ``problem.input_box``, integrated by RK4 (``plant_integrator=rk4``, ``plant_substeps``
per ``dt``, parameters scaled by ``mismatch``) or by the model (``model``; linear systems always
``A x + B u + H w``), with seeded process noise (``noise`` for ``H w``, ``noise_std`` on the
state). Past the plan's end the last input and gain are held. Each step publishes PlantState and
the executed Path; the end publishes the JSON summary on ``/lca/plant/summary``.

``mpc``: every ``mpc_every`` steps ``t`` a new ``SolveRequest(s+1)`` for the plan that starts at
step ``t+d``, the first step it can be used at, ``d >= 1`` the steps the last re-solve took: from
the model's prediction ``x^_{t+d}`` of where the current law takes the plant (``u_t`` applied now,
then the law on the prediction; this compensates the solve's own delay, without which every plan
would start from a state already left behind), with ``u_init`` the current plan shifted to
``t+d``. One solve is outstanding at a time (a boundary reached while one is pending counts an
overrun); a solution that arrives early waits for its first step, a late one is adopted at the
offset of the steps elapsed since; ``mpc_steps`` steps in all. Re-solves end by
``mpc_deadline`` (a fraction of the time to the next boundary, 0.8; 0: no deadline) and after
at most ``mpc_max_iters`` ADMM iterations (0: no cap): a real-time iteration scheme, where the
warm start carries what is left into the next re-solve, since a re-solve that keeps up with the
plant matters more than one that converges late (without the deadline, one slow re-solve makes
the next start further ahead and slower still, until the swing-up of the cart-pole is lost).

``mpc_mode``: ``shrinking`` (the default; every built-in task has a fixed final time) asks each
re-solve for the remaining steps to the original final time ``N``: the request's ``start_step``
``t+d`` tells the solver nodes to solve the problem advanced to that step
(:func:`lca_ros.core.shrinking.advance`: costs and constraints at their original steps, fixed
shapes), with the duals warm-started at the same original steps; no re-solve starts at or past
``N``. After ``N`` the plant holds the last plan's final state for ``mpc_hold`` seconds (an LQR
law around it, :func:`lca_ros.core.execution.hold_law`) (``N + round(mpc_hold / dt)`` steps in all; ``mpc_steps`` is not used).
``receding`` re-solves the same horizon from every state (``mpc_steps`` steps, default ``2 N``)
and refuses a time-indexed problem (:func:`check_mpc`).

A PoseStamped on ``/lca/goal`` starts a new solve to that goal from the current state; a goal that
is not finite, outside the problem's workspace, or (without a workspace) beyond
:data:`~.common.MAX_GOAL_ABS` in any coordinate is logged and ignored (:func:`~.common.goal_rejected`). The
summary is valid JSON (:mod:`lca_ros.api.jsonsafe`: a non-finite value is ``null``).
"""

from __future__ import annotations

import numpy as np

from ..api import jsonsafe

from ..core.admm import shift_plan
from ..core.execution import hold_law, make_plan, plan_input
from . import common as c

DEFAULTS = c.PLANT_DEFAULTS


def make_step(problem, integrator: str = "rk4", substeps: int = 10, mismatch: dict | None = None):
    """The true one-step map ``x_{t+1} = F(x_t, u_t)`` (noise-free; numpy in, numpy out).

    ``mismatch`` scales the system's parameters (``{m_p: 1.1}``); its key :data:`INPUT_GAIN`
    scales every input the plant receives (``F(x, g u)``; any system, the linear ones included).
    Every factor must be a finite number > 0 (ValueError)."""
    mismatch = dict(mismatch or {})
    bad = {k: v for k, v in mismatch.items() if not (np.isfinite(v) and v > 0)}
    if bad:
        raise ValueError(f"mismatch factors must be > 0, got {bad}")
    gain = float(mismatch.pop(INPUT_GAIN, 1.0))
    step = _model_step(problem, integrator, substeps, mismatch)
    if gain == 1.0:
        return step
    return lambda x, u: step(x, gain * np.asarray(u, dtype=float))


#: The ``mismatch`` key that scales the plant's inputs (a gain error of the actuators).
INPUT_GAIN = "u_gain"


def _model_step(problem, integrator: str, substeps: int, mismatch: dict):
    """:func:`make_step` without the input gain."""
    import jax

    if problem.is_linear:
        if mismatch:
            raise ValueError(f"mismatch {sorted(mismatch)}: {problem.name} is linear and has no parameters")
        A, B = np.asarray(problem.A, dtype=float), np.asarray(problem.B, dtype=float)
        return lambda x, u: A @ x + B @ u
    unknown = sorted(set(mismatch) - set(problem.params))
    if unknown:
        raise ValueError(f"mismatch: unknown parameter(s) {unknown}; {problem.name} has {sorted(problem.params)}")
    if integrator not in ("rk4", "model"):
        raise ValueError(f"plant_integrator must be 'rk4' or 'model', got {integrator!r}")
    params = {k: v * float(mismatch.get(k, 1.0)) for k, v in problem.params.items()}
    if integrator == "model" and not mismatch:
        f = problem.dynamics
    else:
        from ..systems import discretize

        ode = problem.ode
        f = discretize(lambda x, u: ode(x, u, params) if params else ode(x, u), problem.dt,
                       "rk4" if integrator == "rk4" else problem.integrator,
                       int(substeps) if integrator == "rk4" else 1)
    fj = jax.jit(lambda x, u: f(x, u, 0))
    return lambda x, u: np.asarray(fj(np.asarray(x, dtype=float), np.asarray(u, dtype=float)))


def hold_steps(hold_s, dt) -> int:
    """Plant steps of a hold of ``hold_s`` seconds at sampling time ``dt`` (rounded; ValueError
    for a negative or non-finite hold)."""
    hold_s = float(hold_s)
    if not (np.isfinite(hold_s) and hold_s >= 0):
        raise ValueError(f"mpc_hold must be a number of seconds >= 0, got {hold_s:g}")
    return int(round(hold_s / float(dt)))


def check_mpc(problem) -> None:
    """A receding horizon re-solves the same problem from later states: it needs a cost and
    constraints that do not depend on the time step (ValueError otherwise)."""
    varies = problem.time_invariant
    if varies is not None:
        raise ValueError(f"--mpc re-solves {problem.name} from later states with the same time-indexed "
                         f"problem, but {varies}; run it without --mpc")


def violation(problem, x, step: int) -> float:
    """Worst violation (> 0 violated) of the problem's state constraints/obstacles at ``C x``."""
    r = np.asarray(problem.C, dtype=float) @ np.asarray(x, dtype=float)
    worst = -np.inf
    for con in problem.state_constraints:
        if step in con.steps:
            worst = max(worst, float(np.max(np.asarray(con.G) @ r - np.asarray(con.h))))
    for ob in problem.obstacles:
        worst = max(worst, float(ob.depth(r[None])[0]))
    return worst


class PlantNode:
    read_topics = {"Reference": c.T_SOLUTION_REFERENCE, "Trajectory": c.T_SOLUTION_TRAJECTORY,
                   "PoseStamped": c.T_GOAL}  # for the rejection log

    def __init__(self, spec, cache: c.ProblemCache, node) -> None:
        self.spec, self.cache, self.node = spec, cache, node
        p = self.problem = spec.problem
        prm = c.declare(node, c.PLANT_PARAMS, DEFAULTS, DEFAULTS)
        self.graph_id = int(c.declare(node, c.GRAPH_PARAMS, c.GRAPH_DEFAULTS, c.GRAPH_DEFAULTS)["graph_id"])
        self.mpc = bool(prm["mpc"])
        self.shrinking = self.mpc and prm["mpc_mode"] == "shrinking"
        if self.mpc and not self.shrinking:
            check_mpc(p)
        self.task_start = 0  # shrinking: the step the fixed-final-time task began at (a new goal restarts it)
        self.every = int(prm["mpc_every"])
        self.max_iters = int(prm["mpc_max_iters"])
        # a re-solve's time budget: this fraction of the time to the next boundary (0: none)
        self.deadline = float(prm["mpc_deadline"]) * self.every / float(prm["plant_rate_hz"])
        self.hold = hold_steps(prm["mpc_hold"], p.dt)
        if self.shrinking:  # to the final time, then hold the final state for mpc_hold seconds
            self.total = p.N + self.hold
        else:
            self.total = int(prm["mpc_steps"] or 2 * p.N) if self.mpc else p.N
        self.step_fn = make_step(p, prm["plant_integrator"], prm["plant_substeps"], prm["mismatch"])
        self.noise, self.noise_std = bool(prm["noise"]), float(prm["noise_std"])
        self.rng = np.random.default_rng(int(prm["noise_seed"]))
        self.K_lqr = None
        if p.is_linear and p.H is not None:
            from ..core.stochastic import lqr_gain

            self.K_lqr = lqr_gain(p.A, p.B, p.Q[0], p.R)
        self.predict = make_step(p, "model")  # the model the solvers plan with (no mismatch, no noise)
        for f in (self.step_fn, self.predict):  # compile
            f(np.asarray(p.x0, dtype=float), np.asarray(p.u_ref, dtype=float))
        if self.shrinking:  # the hold's linearisation, traced once before the loop runs
            hold_law(p, p.x0)
        self.x = np.asarray(p.x0, dtype=float)
        self.goal = None
        self.requested_goal = None  # the goal of the last request
        self.goals_seen = 0
        self.t = 0  # steps executed
        self.solve_id = 0
        self.outstanding = None  # (solve_id, the step its plan starts at, the step it was requested at)
        self.waiting = None  # (plan, its first step): a solution that arrived before its first step
        self.ahead = 1  # steps between a re-solve's request and its first use (its last latency)
        self.plan = None  # dict(x, u, gains, r, problem); self.plan_t its index
        self.plan_t = 0
        self.refs, self.trajs = {}, {}  # the solutions' Reference / Trajectory arrays by solve id
        self.errors, self.violations, self.path = [], [], [c.positions(p, self.x)[0]]
        self.solves = self.overruns = 0
        self.done = False
        self.ready: set[str] = set()
        self.need = {c.NODE_NAMES[k] for k in ("planner", "tracker", "dual")}
        if prm["wait_launcher"]:
            self.need.add(c.LAUNCHER_NAME)
        self.pub_req = node.create_publisher(c.SolveRequest, c.T_REQUEST, c.QOS_PROTOCOL)
        self.pub_state = node.create_publisher(c.PlantState, c.T_STATE)
        self.pub_path = node.create_publisher(c.Path, c.T_EXEC_PATH)
        self.pub_summary = node.create_publisher(c.String, c.T_SUMMARY, c.QOS_SUMMARY)
        self.sub_ready = node.create_subscription(c.String, c.T_READY, self.on_ready, c.QOS_READY)
        self.sub_ref = node.create_subscription(c.Reference, c.T_SOLUTION_REFERENCE, self.on_reference,
                                                c.QOS_LATCHED_READER)
        self.sub_traj = node.create_subscription(c.Trajectory, c.T_SOLUTION_TRAJECTORY, self.on_trajectory,
                                                 c.QOS_LATCHED_READER)
        self.sub_goal = node.create_subscription(c.PoseStamped, c.T_GOAL, self.on_goal)
        self.start_timer = node.create_timer(0.05, self.try_start)
        self.timer = node.create_timer(1.0 / float(prm["plant_rate_hz"]), self.tick)
        self.path_every = max(1, round(float(prm["plant_rate_hz"]) / 10.0))  # the executed Path at ~10 Hz

    # ---- start-up -----------------------------------------------------------------------------
    def on_ready(self, msg) -> None:
        self.ready.add(msg.data)

    def try_start(self) -> None:
        subs = [self.sub_ref, self.sub_traj]
        if self.need <= self.ready and self.pub_req.get_subscription_count() >= 3 \
                and all(s.get_publisher_count() >= 1 for s in subs):
            self.start_timer.cancel()
            self.node.get_logger().info("solver nodes ready: requesting the first solve")
            self.request()

    def request(self, x0=None, ahead: int = 0, max_iterations: int = 0, deadline: float = 0.0) -> None:
        """SolveRequest for the plan that starts ``ahead`` steps from now at state ``x0`` (default:
        now, at the current state), warm-started from the current plan advanced to that step, in
        at most ``max_iterations`` ADMM iterations (0: to convergence) and ``deadline`` s (0: none)."""
        u_init = shift = None
        if self.plan is not None:  # receding horizon: warm start from the plan, advanced
            shift = min(self.plan_t + ahead, self.plan["u"].shape[0])
            u_init = shift_plan(self.plan["u"], shift)
        self.solve_id += 1
        start_step = self.t + ahead - self.task_start if self.shrinking else 0
        self.outstanding = (self.solve_id, self.t + ahead, self.t, start_step)
        self.requested_goal = None if self.goal is None else self.goal.copy()
        x0 = self.x if x0 is None else x0
        self.pub_req.publish(c.request_msg(self.solve_id, x0, self.problem.m, u_init, self.goal, shift,
                                           max_iterations, deadline, start_step, self.graph_id))

    # ---- the solution ------------------------------------------------------------------------
    def awaited(self, msg) -> bool:
        """A solution message of the outstanding solve (others are logged, rate limited, and dropped)."""
        if self.outstanding is not None and int(msg.solve_id) == self.outstanding[0]:
            return True
        c.reject(self, msg, "not the outstanding solve" if self.outstanding else "no solve outstanding")
        return False

    @c.guarded
    def on_reference(self, msg) -> None:
        if self.awaited(msg):
            r, _, _ = c.parse_reference(msg, self.problem)
            self.refs[(int(msg.solve_id), int(msg.iteration))] = r
            self.try_adopt()

    @c.guarded
    def on_trajectory(self, msg) -> None:
        if self.awaited(msg):
            self.trajs[(int(msg.solve_id), int(msg.iteration))] = c.parse_trajectory(msg, self.problem)
            self.try_adopt()

    def try_adopt(self) -> None:
        """Run the outstanding solve's solution once its Reference and Trajectory (same iteration)
        are both here; older solutions are dropped."""
        if self.outstanding is None:
            return
        s, t_start, t_asked, start_step = self.outstanding
        c.drop_older(self.refs, s)
        c.drop_older(self.trajs, s)
        k = next((k for (sid, k) in self.trajs if sid == s and (sid, k) in self.refs), None)
        if k is None:
            return
        x, u, gains = self.trajs.pop((s, k))
        # end: the plan's index of the final time (shrinking: N - start_step; past it, padding)
        plan = make_plan(x, u, gains, self.refs.pop((s, k)), end=u.shape[0] - start_step)
        self.outstanding = None
        self.solves += 1
        if t_start > t_asked:  # a re-solve: the steps it took are the next one's look-ahead
            self.ahead = min(max(1, self.t - t_asked), self.problem.N - 1)
        if self.t < t_start:
            self.waiting = (plan, t_start)
            return
        self.plan, self.plan_t = plan, self.t - t_start
        if self.done:  # a goal solve after the loop ended: run it again
            self.done, self.t, self.errors, self.violations = False, 0, [], []
        self.solve_newer_goal()

    def solve_newer_goal(self) -> None:
        """A goal that arrived while a solve was outstanding: request it now (with mpc the next
        boundary's request carries it anyway)."""
        if self.mpc or self.outstanding is not None or self.goal is None:
            return
        if self.requested_goal is None or not np.array_equal(self.requested_goal, self.goal):
            self.request()

    @c.guarded
    def on_goal(self, msg) -> None:
        """A new goal. A flood coalesces: the latest goal wins, at most one solve is outstanding (a
        goal that came while one was is requested once it is adopted), the log is rate limited."""
        goal = np.array(self.goal if self.goal is not None else self.problem.goal, dtype=float)
        pos = [msg.pose.position.x, msg.pose.position.y, msg.pose.position.z]
        k = min(len(goal), 3)
        goal[:k] = pos[:k]
        reason = c.goal_rejected(self.problem, goal)
        if reason is not None:
            c.rejection_log(self).warn(c.T_GOAL, reason, line=f"ignored goal {goal.tolist()}: {reason}")
            return
        self.goal = goal
        self.task_start = 0 if self.done else self.t  # shrinking: the new task's final time is N steps from now
        if self.shrinking:
            self.total = self.task_start + self.problem.N + self.hold
        self.goals_seen += 1
        c.rejection_log(self).warn(c.T_GOAL, "new goal", line=f"new goal {goal.tolist()}: new solve from the "
                                   f"current state ({self.goals_seen} goal(s) so far)")
        if self.outstanding is None:
            self.request()

    # ---- the closed loop -----------------------------------------------------------------------
    def control(self, x, ahead: int = 0) -> np.ndarray:
        """The current plan's law at state ``x``, ``ahead`` steps from now (:func:`plan_input`)."""
        return plan_input(self.plan, self.plan_t + ahead, x, self.problem.input_box, self.K_lqr)

    def predicted(self, u, steps: int) -> np.ndarray:
        """The model's state ``steps`` steps from now: ``u`` applied now, then the plan's law."""
        x = self.predict(self.x, u)
        for j in range(1, steps):
            x = self.predict(x, self.control(x, j))
        return np.asarray(x, dtype=float)

    def tick(self) -> None:
        if self.plan is None or self.done:
            return
        if self.waiting is not None and self.t >= self.waiting[1]:
            (self.plan, start), self.waiting = self.waiting, None
            self.plan_t = self.t - start
        p = self.problem
        if self.shrinking and self.plan_t >= self.plan["end"] and "hold" not in self.plan:
            self.plan["hold"] = hold_law(p, self.plan["x"][self.plan["end"]])  # past the final time: hold
        u = self.control(self.x)
        last = self.task_start + p.N if self.shrinking else self.total  # no re-solve at or past it
        if self.mpc and self.t + self.ahead < last and self.t % self.every == 0 \
                and self.t != getattr(self, "_last_boundary", -1):
            self._last_boundary = self.t
            if self.outstanding is not None:
                self.overruns += 1
            elif self.waiting is None:  # (a waiting plan is on time: no new request until it runs)
                # the plan for step t+d, from where the model says the law takes the plant
                d = self.ahead
                self.request(self.predicted(u, d), ahead=d, max_iterations=self.max_iters, deadline=self.deadline)
        x = self.step_fn(self.x, u)
        if self.noise and p.H is not None:
            x = x + np.asarray(p.H) @ self.rng.standard_normal(np.shape(p.H)[1])
        if self.noise_std > 0:
            x = x + self.noise_std * self.rng.standard_normal(p.n)
        self.x = np.asarray(x, dtype=float)
        self.t += 1
        self.plan_t += 1
        xs = self.plan["x"]
        err = float(np.linalg.norm(self.x - xs[min(self.plan_t, self.plan["end"])]))
        viol = violation(p, self.x, min(self.t, p.N))
        self.errors.append(err)
        self.violations.append(viol)
        self.path.append(c.positions(p, self.x)[0])
        self.pub_state.publish(c.PlantState(
            header=c.make_header(c.FRAME), step=self.t,
            solve_id=self.solve_id - (self.outstanding is not None or self.waiting is not None),
            time=self.t * float(p.dt), state_dim=p.n, input_dim=p.m, x=c.to_field(self.x), u=c.to_field(u),
            tracking_error=err, constraint_violated=bool(viol > 1e-6)))
        if self.t % self.path_every == 0 or self.t >= self.total:
            self.pub_path.publish(c.path_msg(self.path))
        if self.t >= self.total:
            self.finish()

    def summary(self) -> dict:
        p = self.problem
        if self.goal is not None:
            _, p = self.cache.base(self.goal)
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
            "x_final": self.x.tolist(),
        }

    def finish(self) -> None:
        self.done = True
        s = self.summary()
        text = jsonsafe.dumps(s)  # valid JSON: a state driven to infinity is null, not Infinity
        self.pub_summary.publish(c.String(data=text))
        self.node.get_logger().info(f"closed loop done: {text}")
