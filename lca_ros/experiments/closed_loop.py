"""``lca-ros experiment closed-loop``: how the layered law holds up against model error and noise.

For each system of :data:`SYSTEMS`, from ``n`` seeded starts (``initial_states(system, n, seed)``,
the starts of ``lca-ros solve SYSTEM --ic k --seed S``), the nominal plans are solved in one
batched call (:func:`lca_ros.api.solve_batch`) and executed in closed loop against the plant of
the node graph (:func:`lca_ros.core.plant.make_step`: RK4 with :data:`PLANT_SUBSTEPS` sub-steps
per step; the linear system exactly) by three laws (:func:`lca_ros.core.execution.plan_input`):

- ``ff``: feedforward only, ``u_t = u*_t``;
- ``2dof``: feedforward + the tracker's feedback gains (the paper's 2DOF law);
- ``mpc``: shrinking-horizon MPC: every :data:`MPC_EVERY` steps ``t < N`` the remaining steps to
  the final time re-solved in process from the measured state (:func:`lca_ros.core.shrinking.advance`),
  at most :data:`MPC_MAX_ITERS` ADMM iterations, warm-started from the last plan and duals at the
  same original steps, then its 2DOF law; each re-solve plans inside the constraints tightened by the plant's
  ``mpc_margin`` times the largest model error measured so far (the state reached against the state its
  plan predicted, along the constraints' normals: :mod:`lca_ros.core.tighten`, as the plant node does;
  :data:`MPC_MARGIN`, the plant's default).

Every run lasts ``N`` steps and then holds for :data:`HOLD_S` seconds (the last law around the
plan's final state); success is a terminal error (goal coordinates, angles wrapped) within the
problem's ``success_radius`` after the hold. Two sweeps: model mismatch at zero noise (the plant's
parameters scaled by :data:`MISMATCH_FACTORS`: :data:`SCALED_PARAMS`; the systems without physical
parameters get the factor as a gain on every input, :data:`~lca_ros.core.plant.INPUT_GAIN`), and
process noise (``noise_std`` on every state coordinate each step, one realisation per start,
``default_rng([seed, ic])``, the same for every law) at no mismatch. For the corridor, steps
whose state violates the constraint of its step are counted.

The MuJoCo rows (:data:`MUJOCO_SYSTEMS`, named ``SCENARIO@MODEL``) run the same laws on the scenario's
plans with MuJoCo as the plant (:class:`lca_ros.mujoco.plant.MujocoStepper`, the MJCF ``MODEL`` under
``sim/models/``, 10 sub-steps, ``plant_integrator: mujoco``), the mismatch scaling the model's masses and
lengths; ``cartpole.xml`` is the paper's cart-pole (the RK4 plant to ~1e-13), ``cartpole-physical.xml`` adds
what the project's model lacks (a distributed-mass pole, damping, friction, a force limit).
``unicycle-base@diffdrive.xml`` is the unicycle on the differential-drive base (the stand-in robot's
``robot_sim: mujoco``, :class:`lca_ros.mujoco.base.BaseStepper`): each step ``dt`` of the base's physics with
the law's ``(v, omega)`` as its command, the state the chassis' true pose ``(x, y, theta)``, a fresh base at rest
per run; its mismatch is a gain on the command, which is kinematically what a wheel radius off by the factor does (wheel
speeds computed for radius ``r`` on wheels of radius ``factor r`` scale both ``v`` and ``omega``), and its noise
moves the chassis' pose. They have no node-graph row (:data:`GRAPH_SYSTEMS`).

With ``graph_ics > 0`` the MPC row of each system at the nominal plant also runs through the
node graph (one serving graph per system, :class:`lca_ros.experiments.serving.ServingGraph` with ``--mpc``,
each start an executed Solve goal: shrinking, the plant's deadline rules)
from the first ``graph_ics`` starts; its success count is set beside the in-process one on the
same starts.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Callable

import numpy as np

from .. import api, scenarios
from ..core.admm import DualStart, shift_plan, solve_admm
from ..core.execution import hold_law, make_plan, plan_input
from ..core.mpc import MPCSchedule
from ..core.plant import INPUT_GAIN, ProcessNoise, hold_steps, make_step, violation
from ..core.robot import is_unicycle
from ..core.shrinking import advance, shifted_duals
from ..core.tighten import model_error, tighten
from ..scenarios import plant_settings
from .figures import _figure, _save

__all__ = ["GRAPH_SYSTEMS", "HOLD_S", "LAWS", "MISMATCH_FACTORS", "MPC_EVERY", "MPC_MARGIN", "MPC_MAX_ITERS",
           "MUJOCO_SYSTEMS", "NOISE_STDS", "PLANT_SUBSTEPS", "SCALED_PARAMS", "SYSTEMS", "VIOLATION_TOL", "Setting",
           "figure", "in_process_row", "markdown", "mismatch_for", "n_runs", "plant_step", "run", "run_graph_row",
           "run_law", "run_system", "settings"]

#: the MuJoCo rows: a study name -> (its scenario, its MJCF model under sim/models/)
MUJOCO_SYSTEMS = {"cartpole-rk4@cartpole.xml": ("cartpole-rk4", "cartpole.xml"),
                  "cartpole-rk4@cartpole-physical.xml": ("cartpole-rk4", "cartpole-physical.xml"),
                  "unicycle-base@diffdrive.xml": ("unicycle-base", "diffdrive.xml")}
#: the systems with a node-graph row (graph_ics > 0)
GRAPH_SYSTEMS = ("linear2d", "cartpole-rk4", "unicycle", "unicycle-corridor", "quadrotor")
SYSTEMS = (*GRAPH_SYSTEMS, *MUJOCO_SYSTEMS)
LAWS = {"ff": "feedforward only", "2dof": "feedforward + feedback", "mpc": "shrinking MPC"}
MISMATCH_FACTORS = (0.8, 0.9, 1.0, 1.1, 1.2)
NOISE_STDS = (0.01, 0.05)  # (noise 0 is the mismatch sweep's factor 1.0)
#: the parameters a mismatch factor scales; a system not named here gets an input gain
SCALED_PARAMS = {"cartpole-rk4": ("m_c", "m_p", "l"), "quadrotor": ("m", "Ixx", "Iyy", "Izz")}
PLANT_SUBSTEPS = 10
MPC_EVERY = 5
MPC_MAX_ITERS = 50
HOLD_S = 1.0
VIOLATION_TOL = 1e-6
#: the MPC law's constraint margin, in measured model errors: the plant's default (sim/plant.yaml)
MPC_MARGIN = plant_settings({}).mpc_margin


@dataclasses.dataclass(frozen=True)
class Setting:
    """One plant: its parameters scaled by ``factor`` and state noise of std ``noise_std``."""

    sweep: str  # "mismatch" or "noise"
    factor: float
    noise_std: float


def settings() -> list[Setting]:
    """The mismatch sweep at zero noise, then the noise sweep at no mismatch."""
    return ([Setting("mismatch", f, 0.0) for f in MISMATCH_FACTORS]
            + [Setting("noise", 1.0, s) for s in NOISE_STDS])


def mismatch_for(system: str, factor: float) -> dict:
    """The plant's ``mismatch`` parameter for ``factor`` (ValueError unless ``factor > 0``)."""

    factor = float(factor)
    if not (np.isfinite(factor) and factor > 0):
        raise ValueError(f"a mismatch factor must be > 0, got {factor:g}")
    if factor == 1.0:
        return {}
    return {k: factor for k in SCALED_PARAMS.get(system, (INPUT_GAIN,))}


def run_law(problem, options, nominal, law: str, step_fn: Callable, noise_std: float,
            rng: np.random.Generator, hold: int, margin: float = MPC_MARGIN) -> tuple[np.ndarray, int, int]:
    """One closed loop of ``law`` from ``problem.x0`` with the nominal solve ``nominal``: the
    final state (non-finite where the run blew up: it stops there), the steps whose state violated
    a constraint, and the MPC re-solves (their sets tightened by ``margin`` times the largest model
    error so far, :mod:`lca_ros.core.tighten`; 0: as they are)."""

    schedule = MPCSchedule(problem.N, MPC_EVERY, hold, shrinking=True, steps=problem.N)  # the plant's, in process
    noise = ProcessNoise(problem, False, noise_std, rng)
    plan, start = make_plan(nominal.x, nominal.u, nominal.gains, nominal.r), 0
    duals = DualStart(nominal.v, nominal.w, nominal.rho)
    mpc_options = dataclasses.replace(options, max_iters=MPC_MAX_ITERS)
    x = np.asarray(problem.x0, dtype=float)
    if hasattr(step_fn, "reset"):  # a plant with a state of its own (the MuJoCo base): a fresh one per run
        step_fn.reset()
    violations = resolves = 0
    constrained = bool(problem.state_constraints or problem.obstacles)
    measure = constrained and law == "mpc" and margin > 0
    worst = 0.0  # the largest model error measured (PlantLoop.measure: the state against its plan's)
    for t in range(schedule.total()):
        if law == "mpc" and t > 0 and schedule.due(t):  # (the nominal solve is the plan of step 0)
            shift = t - start
            res = solve_admm(tighten(advance(problem, t, x), margin * worst), mpc_options,
                             u_init=shift_plan(plan["u"], shift), dual_start=shifted_duals(duals, shift))
            plan, start = make_plan(res.x, res.u, res.gains, res.r, end=schedule.last() - t), t
            duals = DualStart(res.v, res.w, res.rho)
            resolves += 1
        if t == schedule.last():  # the final time: hold the plan's final state
            plan["hold"] = hold_law(problem, plan["x"][plan["end"]])
        u = plan_input(plan, t - start, x, problem.input_box, feedback=law != "ff")
        x = noise(step_fn(x, u))
        if not np.all(np.isfinite(x)):  # it blew up: nothing after this step means anything
            break
        if measure:  # the state reached against the plan's state of its step (the plant's PlantLoop.measure)
            worst = max(worst, model_error(problem, x - plan["x"][min(t - start + 1, plan["end"])]))
        if constrained and violation(problem, x, min(t + 1, problem.N)) > VIOLATION_TOL:
            violations += 1
    return x, violations, resolves


def _row(system, law, setting, source, errors, radius, violations, constrained, starts) -> dict:
    errors = np.asarray(errors, dtype=float)
    ok = np.isfinite(errors) & (errors <= radius)
    return {
        "system": system, "law": law, "law_label": LAWS[law], "sweep": setting.sweep,
        "factor": setting.factor, "noise_std": setting.noise_std, "source": source,
        "n_ics": int(errors.size), "starts": list(starts), "n_success": int(ok.sum()),
        "success": ok.tolist(), "terminal_errors": [float(e) if np.isfinite(e) else None for e in errors],
        # runs whose state went NaN/Inf (stop_reason non_finite: a failure, and the study goes on)
        "n_non_finite": int(np.sum(~np.isfinite(errors))),
        "success_rate": float(ok.mean()),
        "mean_terminal_error": float(np.mean(errors)) if np.all(np.isfinite(errors)) else None,
        "mean_violating_steps": float(np.mean(violations)) if constrained else None,
        "runs_with_violation": int(np.sum(np.asarray(violations) > 0)) if constrained else None,
    }


def plant_step(system: str, problem, factor: float) -> Callable:
    """The plant of ``system``'s rows at mismatch ``factor``: RK4, or MuJoCo for a :data:`MUJOCO_SYSTEMS` name:
    a unicycle's is the differential-drive base (:class:`lca_ros.mujoco.base.BaseStepper`, the factor a gain on
    its command), any other system's its binding's model (:class:`lca_ros.mujoco.plant.MujocoStepper`)."""
    scenario, model = MUJOCO_SYSTEMS.get(system, (system, None))
    mismatch = mismatch_for(scenario, factor)
    if model is None:
        return make_step(problem, "rk4", PLANT_SUBSTEPS, mismatch)
    from ..mujoco.plant import MujocoStepper, model_path  # noqa: PLC0415  (MuJoCo only for its rows)

    if not is_unicycle(problem):
        return MujocoStepper(problem, model, PLANT_SUBSTEPS, mismatch)
    from ..mujoco.base import BaseStepper  # noqa: PLC0415  (as above)

    if set(mismatch) - {INPUT_GAIN}:
        raise ValueError(f"{system}: the MuJoCo base's mismatch is a gain on its command ({INPUT_GAIN}), "
                         f"not {sorted(set(mismatch) - {INPUT_GAIN})}")
    return BaseStepper(model_path(model), problem.dt, mismatch.get(INPUT_GAIN, 1.0))


def run_system(system: str, n_ics: int, seed: int, progress: Callable[[str], None] | None = None) -> list[dict]:
    """The in-process rows of one system: every law under every :func:`settings` plant."""

    scenario = MUJOCO_SYSTEMS.get(system, (system, None))[0]
    spec = api.resolve(scenario, seed=seed)
    x0s = scenarios.initial_states(scenario, n_ics, seed)
    nominal = api.solve_batch(spec, x0s, note=lambda _: None)
    hold = hold_steps(HOLD_S, spec.problem.dt)
    constrained = bool(spec.problem.state_constraints or spec.problem.obstacles)
    rows = []
    for setting in settings():
        step_fn = plant_step(system, spec.problem, setting.factor)
        for law in LAWS:
            errors, violations = [], []
            for i, (x0, res) in enumerate(zip(x0s, nominal)):
                problem = spec.problem.replace(x0=x0)
                rng = np.random.default_rng([seed, i])
                xf, viol, _ = run_law(problem, spec.options, res, law, step_fn, setting.noise_std, rng, hold)
                errors.append(problem.terminal_error(xf) if np.all(np.isfinite(xf)) else np.inf)
                violations.append(viol)
                if progress is not None:
                    progress(f"{system} {law} {setting.sweep} {setting.factor:g}/{setting.noise_std:g}")
            rows.append(_row(system, law, setting, "in-process", errors, spec.problem.success_radius,
                             violations, constrained, range(n_ics)))
    return rows


def run_graph_row(system: str, graph_ics: int, seed: int, progress=None, graphs=None) -> dict:
    """The MPC row at the nominal plant through the node graph, from starts ``0 .. graph_ics-1``,
    each start an executed Solve goal: to one serving graph of its own (``lca-ros launch SYSTEM
    --serve --mpc``), or with ``graphs`` (``"all"`` or namespaces) spread over the serving graphs
    of ``system`` among them (:func:`lca_ros.client.solve_all`; each must serve with ``--mpc``)."""
    from ..api.launcher import GraphError  # noqa: PLC0415  (rclpy only for the graph row)
    from ..client import ClientError, FleetError, solve_all  # noqa: PLC0415  (as above)
    from .serving import ServingGraph  # noqa: PLC0415  (as above)

    errors, violations, failures = [], [], []
    x0s = scenarios.initial_states(system, graph_ics, seed) if graph_ics else []

    def take(i: int, a) -> None:
        cl = None if a is None else a.closed_loop
        if cl is None:  # a failed goal is a failed start, its reason kept in the row
            why = "not answered (every graph lost)" if a is None else f"the goal was {a.status}: {a.stop_reason} " \
                f"{a.detail}"
            failures.append(f"ic {i}: {why.strip()}")
            errors.append(np.inf)
            violations.append(0)
            return
        errors.append(np.inf if cl["terminal_error"] is None else float(cl["terminal_error"]))
        violations.append(int(cl["constraint_violations"]))
        if progress is not None:
            progress(f"{system} mpc graph ic {i}")

    if graphs is None:
        with ServingGraph(system, f"/study_{system.replace('-', '_')}", "--mpc") as g:
            for i in range(graph_ics):
                try:
                    take(i, g.client.solve(x0s[i], execute=True))
                except (GraphError, ClientError) as e:
                    failures.append(f"ic {i}: {str(e).splitlines()[0]}")
                    errors.append(np.inf)
                    violations.append(0)
    else:
        clients = study_clients(system, graphs)
        try:
            goals = [next(iter(clients.values())).goal(x0, execute=True) for x0 in x0s]
            try:
                answers = solve_all(clients, goals)
            except FleetError as e:
                answers = e.answers
            for i, a in enumerate(answers):
                take(i, a)
        finally:
            for c in clients.values():
                c.close()

    problem = api.resolve(system, seed=seed).problem
    radius = problem.success_radius
    constrained = bool(problem.state_constraints or problem.obstacles)
    row = _row(system, "mpc", Setting("mismatch", 1.0, 0.0), "graph", errors, radius, violations,
               constrained, range(graph_ics))
    row["graph_failures"] = failures
    if graphs is not None:
        row["graphs"] = sorted(clients)
    return row


def study_clients(system: str, graphs, wait: float = 5.0) -> dict:
    """``{namespace: GraphClient}`` of the serving graphs of ``system`` among ``graphs`` (``"all"``:
    every one on the domain; else namespaces, those of other scenarios left to their own systems).
    InputError when none serves ``system``, or one of them serves it without ``--mpc`` or with
    other settings than the study's (named)."""
    from ..api.spec import InputError, server_settings, settings_differences  # noqa: PLC0415  (as above)
    from ..client import GraphClient, discover  # noqa: PLC0415  (rclpy only for the graph row)

    seen = discover(wait)
    wanted = None if graphs == "all" else set(graphs)
    mine = [g for g in seen if g["scenario"] == system and g["serving"] == "yes"
            and (wanted is None or g["namespace"] in wanted)]
    if not mine:
        what = "; ".join(f"{g['namespace']} ({g['scenario']}, serving: {g['serving']})" for g in seen) or "nothing"
        raise InputError(f"--graphs: no graph serving {system} among {graphs if wanted is None else sorted(wanted)}; "
                         f"seen on the domain: {what}")
    expected = server_settings(system, {}, api.resolve(system).options)
    clients = {}
    try:
        for g in mine:
            c = clients[g["namespace"]] = GraphClient(g["namespace"], server_timeout=60.0)
            info = c.wait_until_serving()
            if not info.get("mpc"):
                raise InputError(f"--graphs: {g['namespace']} serves {system} without --mpc (the study's graph row "
                                 "is MPC: lca-ros launch SYSTEM --serve --mpc)")
            diff = settings_differences(expected, info["settings"])
            if diff:
                raise InputError(f"--graphs: {g['namespace']} serves {system} with other settings: " + "; ".join(diff))
    except BaseException:
        for c in clients.values():
            c.close()
        raise
    return clients


def run(n_ics: int = 20, seed: int = 0, graph_ics: int = 0, systems=SYSTEMS, out_dir=None,
        progress: Callable[[str], None] | None = None, graphs=None) -> dict:
    """The whole study: its rows, the Markdown table, the figure (in ``out_dir`` if given);
    ``graphs`` (``"all"`` or namespaces): the graph rows on those serving graphs (:func:`run_graph_row`)."""
    t0 = time.perf_counter()
    rows = []
    for system in systems:
        rows += run_system(system, n_ics, seed, progress)
    if out_dir is not None:  # the in-process rows kept before the (slower) graph rows run
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "results.json").write_text(json.dumps({"rows": rows, "n_ics": n_ics, "seed": seed}))
    for system in [s for s in systems if s in GRAPH_SYSTEMS] if graph_ics else ():
        g = run_graph_row(system, min(graph_ics, n_ics), seed, progress, graphs)
        ref = in_process_row(rows, system)
        g["in_process_n_success"] = int(sum(ref["success"][i] for i in g["starts"]))
        g["within_one_start"] = abs(g["n_success"] - g["in_process_n_success"]) <= 1
        rows.append(g)
    out = {"rows": rows, "n_ics": n_ics, "seed": seed, "elapsed_s": time.perf_counter() - t0}
    out["table"] = markdown(rows, n_ics, seed)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "table.md").write_text(out["table"])
        (out_dir / "results.json").write_text(json.dumps({k: out[k] for k in ("rows", "n_ics", "seed", "elapsed_s")},
                                                         indent=1))
        out["figure"] = str(figure(rows, out_dir / "success_vs_mismatch.png"))
    return out


def in_process_row(rows: list[dict], system: str) -> dict:
    """The in-process MPC row of ``system`` at the nominal plant."""
    return next(r for r in rows if r["system"] == system and r["law"] == "mpc" and r["source"] == "in-process"
                and r["sweep"] == "mismatch" and r["factor"] == 1.0)


def _cell(row: dict | None) -> str:
    if row is None:
        return ""
    err = row["mean_terminal_error"]
    return f"{100 * row['success_rate']:.0f}% ({'diverged' if err is None else f'{err:.2g}'})"


def markdown(rows: list[dict], n_ics: int, seed: int) -> str:
    """One table: a line per (system, law), a column per plant; each cell ``success (mean error)``."""
    cols = settings()
    head = ["system", "law"] + [f"x{s.factor:g}" if s.sweep == "mismatch" else f"noise {s.noise_std:g}" for s in cols]
    head.append("violating steps (nominal)")
    lines = [f"### Closed loop: success rate (mean terminal error) over {n_ics} starts, seed {seed}", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    systems = list(dict.fromkeys(r["system"] for r in rows))
    for system in systems:
        for law in LAWS:
            mine = {(r["sweep"], r["factor"], r["noise_std"]): r for r in rows
                    if r["system"] == system and r["law"] == law and r["source"] == "in-process"}
            cells = [_cell(mine.get((s.sweep, s.factor, s.noise_std))) for s in cols]
            nominal = mine.get(("mismatch", 1.0, 0.0))
            v = nominal and nominal["mean_violating_steps"]
            lines.append(f"| {system} | {LAWS[law]} | " + " | ".join(cells) + f" | {'' if v is None else f'{v:.1f}'} |")
    graph = [r for r in rows if r["source"] == "graph"]
    if graph:
        lines += ["", "Node graph (shrinking MPC, nominal plant, `lca-ros launch SYSTEM --mpc`):", ""]
        for g in graph:
            lines.append(f"- {g['system']}: {g['n_success']}/{g['n_ics']} succeed through the graph, "
                         f"{g['in_process_n_success']}/{g['n_ics']} in process on the same starts"
                         + (f" ({len(g['graph_failures'])} launch(es) failed: {'; '.join(g['graph_failures'])})"
                            if g.get("graph_failures") else ""))
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path) -> Path:
    """Success rate against the mismatch factor: a panel per system, a line per law (the graph's
    nominal MPC row as a marker)."""

    systems = list(dict.fromkeys(r["system"] for r in rows))
    fig = _figure(ncols=len(systems), width=3.2, height=3.0)
    axes = fig.subplots(1, len(systems), squeeze=False)[0]
    for ax, system in zip(axes, systems):
        for law, label in LAWS.items():
            pts = sorted((r["factor"], r["success_rate"]) for r in rows if r["system"] == system and r["law"] == law
                         and r["sweep"] == "mismatch" and r["source"] == "in-process")
            ax.plot([p[0] for p in pts], [100 * p[1] for p in pts], marker="o", label=label)
        for g in (r for r in rows if r["system"] == system and r["source"] == "graph"):
            ax.plot([1.0], [100 * g["success_rate"]], marker="*", ms=12, ls="none", color="k", label="MPC, node graph")
        ax.set_title(system)
        ax.set_xlabel("plant parameter factor")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success rate [%]")
    axes[0].legend(fontsize=7, loc="lower left")
    path = Path(path)
    _save(fig, path)
    return path


def n_runs(n_ics: int, graph_ics: int, systems=SYSTEMS) -> int:
    """Closed loops the study runs (the progress bar's total)."""
    return (len(systems) * len(settings()) * len(LAWS) * n_ics
            + sum(s in GRAPH_SYSTEMS for s in systems) * min(graph_ics, n_ics))
