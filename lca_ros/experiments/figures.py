"""The paper's figures (sec. 5 and the appendix) from an experiment's solved runs, as PNGs.

Uses :class:`matplotlib.figure.Figure` with the Agg canvas directly (no pyplot, no global
backend state). Each figure is built by one function taking the
:class:`~lca_ros.experiments.studies.ExperimentResult`; :func:`make_figures` writes those of the
experiment and returns the file names (and any figure that failed, with its message).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # noqa: E402 - before anything touches a canvas

import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle as RectPatch  # noqa: E402

from .noisy import noisy_closed_loop  # noqa: E402

__all__ = ["COLORS", "FIGURE_ROLLOUTS", "FIGURES", "cartpole", "linear", "make_figures", "obstacle", "pick_ic",
           "quadrotor", "unicycle"]

FIGURE_ROLLOUTS = 5  # noisy rollouts drawn in the linear figure

COLORS = {"s": "tab:blue", "r": "tab:orange", "x": "tab:green", "ilqr": "tab:red", "box": "tab:blue"}


def _figure(ncols=1, nrows=1, width=5.2, height=4.2, **kw):
    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=110)


def pick_ic(res, ours: str, other: str | None = None) -> int:
    """With ``other``: an initial state where ``other`` fails and ``ours`` succeeds, else the
    first one. Without: the first where ``ours`` succeeds, else the first. (The first that
    solved, if ``ours`` raised on initial state 0.)"""
    a = {r.ic: r for r in res.runs.get(ours, [])}
    b = {r.ic: r for r in res.runs.get(other, [])} if other else {}
    for ic, r in a.items():
        if r.ok and r.entry["success"] and (
            other is None or (ic in b and not b[ic].entry["success"])
        ):
            return ic
    for ic, r in a.items():
        if r.ok:
            return ic
    return 0


def _run(res, label: str, ic: int):
    for r in res.runs.get(label, []):
        if r.ic == ic:
            return r
    return None


def _no_data(ax, label):
    ax.text(0.5, 0.5, f"{label}: no solution\n(the solve raised)", ha="center", va="center", transform=ax.transAxes)


def _status(run) -> str:
    e = run.entry
    return (f"{'converged' if e['converged'] else 'not converged'}, "
            f"{'success' if e['success'] else 'failure'} (err {e['terminal_error']:.2f}), "
            f"{e['oracle_calls']} calls")


# ---- linear -------------------------------------------------------------------------------
def linear(res, out: Path) -> list[str]:
    files = []
    for label, fname, noisy in (("Ours (deterministic)", "linear_deterministic.png", False),
                                ("Ours (noise)", "linear_noise.png", True)):
        fig = _figure()
        ax = fig.add_subplot()
        run = _run(res, label, 0)
        if run is None or not run.ok:
            _no_data(ax, label)
        else:
            p = run.spec.problem
            s = np.asarray(p.goal_ref)
            ax.plot(s[:, 0], s[:, 1], "o-", color=COLORS["s"], ms=3, label="reference signal s")
            ax.plot(run.result.r[:, 0], run.result.r[:, 1], "s--", color=COLORS["r"], ms=3, label="final reference r")
            if noisy:
                xc, xo = noisy_closed_loop(run.spec, run.result, res.seed, 0, FIGURE_ROLLOUTS, stream=1)
                for k in range(xc.shape[0]):
                    ax.plot(xo[k, :, 0], xo[k, :, 1], ":", color="0.6", lw=1,
                            label="open-loop rollouts (u = u^d)" if k == 0 else None)
                for k in range(xc.shape[0]):
                    ax.plot(xc[k, :, 0], xc[k, :, 1], "-", color=COLORS["x"], lw=1, alpha=0.7,
                            label="closed-loop rollouts x" if k == 0 else None)
                ax.plot(run.result.x[:, 0], run.result.x[:, 1], "k-", lw=1, alpha=0.5, label="nominal x^d")
                pts = np.concatenate([s, run.result.r, xc.reshape(-1, 2)])
                lo, hi = pts.min(axis=0) - 0.6, pts.max(axis=0) + 0.6
                ax.set_xlim(lo[0], hi[0])  # the open loop drifts far off: clipped
                ax.set_ylim(lo[1], hi[1])
                ax.set_title(f"(b) with disturbance H = 0.1 I: {FIGURE_ROLLOUTS} noisy rollouts")
            else:
                ax.plot(run.result.x[:, 0], run.result.x[:, 1], ".-", color=COLORS["x"], label="executed x")
                ax.set_title("(a) no disturbance")
            ax.set_xlabel("$x_1$")
            ax.set_ylabel("$x_2$")
            ax.set_aspect("equal", adjustable="box" if noisy else "datalim")
            ax.legend(fontsize=8, loc="best")
        _save(fig, out / fname)
        files.append(fname)
    return files


# ---- cart-pole ----------------------------------------------------------------------------
def _cartpole_traces(res, out: Path, ours: str, ilqr: str, fname: str, title: str) -> str:
    ic = pick_ic(res, ours, ilqr)
    fig = _figure(ncols=2, height=3.8)
    axes = fig.subplots(1, 2, sharey=True)
    for ax, label, tag in ((axes[0], ilqr, "(a)"), (axes[1], ours, "(b)")):
        run = _run(res, label, ic)
        if run is None or not run.ok:
            _no_data(ax, label)
            continue
        x = run.result.x
        t = np.arange(x.shape[0]) * run.spec.problem.dt
        ax.plot(t, x[:, 1], color="tab:blue", label=r"$\theta$ (rad)")
        ax.plot(t, x[:, 0], color="tab:orange", label="p (m)")
        ax.axhline(np.pi, color="tab:blue", ls="--", lw=0.8, label=r"goal $\theta = \pi$")
        ax.axhline(0.0, color="tab:orange", ls="--", lw=0.8)
        ax.set_title(f"{tag} {label}: {_status(run)}", fontsize=9)
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=8, loc="best")
    fig.suptitle(f"{title}, initial state {ic}", fontsize=10)
    _save(fig, out / fname)
    return fname


def cartpole(res, out: Path) -> list[str]:
    return [
        _cartpole_traces(res, out, "Ours", "iLQR", "cartpole_traces.png", "Cart-pole (authors' Euler model)"),
        _cartpole_traces(res, out, "Ours (rk4)", "iLQR (rk4)", "cartpole_rk4_traces.png", "Cart-pole (RK4)"),
    ]


# ---- unicycle -----------------------------------------------------------------------------
def _goal(ax, problem):
    g = np.asarray(problem.goal)
    ax.add_patch(matplotlib.patches.Circle(g[:2], problem.success_radius, fill=False, ls=":", color="k", lw=0.8))
    ax.plot(g[0], g[1], "k*", ms=10, label="goal")


def _xy(ax, run, ref=True, color=None, label_x="state x"):
    x = run.result.x
    ax.plot(x[0, 0], x[0, 1], "ko", ms=5, mfc="none")
    if ref:
        r = run.result.r
        ax.plot(r[:, 0], r[:, 1], "s--", color=COLORS["r"], ms=3, lw=1.2, label="reference r", zorder=3)
    ax.plot(x[:, 0], x[:, 1], ".-", color=color or COLORS["x"], label=label_x)
    _goal(ax, run.spec.problem)
    ax.set_xlabel("$x_1$")
    ax.set_ylabel("$x_2$")
    ax.set_aspect("equal", adjustable="datalim")


def _corridor(ax, color=COLORS["box"]):
    ax.axvspan(0.0, 1.0, color=color, alpha=0.12, label="corridor, steps 1..N/2: 0 <= x1 <= 1")
    ax.axhspan(1.5, 2.5, color="tab:purple", alpha=0.12, label="corridor, steps N/2+1..N: 1.5 <= x2 <= 2.5")
    for v in (0.0, 1.0):
        ax.axvline(v, color=color, lw=0.8)
    for v in (1.5, 2.5):
        ax.axhline(v, color="tab:purple", lw=0.8)


def unicycle(res, out: Path) -> list[str]:
    files = []
    ic = pick_ic(res, "Ours", "iLQR")
    fig = _figure(ncols=2)
    axes = fig.subplots(1, 2)
    for ax, label, tag, ref in ((axes[0], "iLQR", "(a)", False), (axes[1], "Ours", "(b)", True)):
        run = _run(res, label, ic)
        if run is None or not run.ok:
            _no_data(ax, label)
            continue
        _xy(ax, run, ref=ref, color=COLORS["ilqr"] if label == "iLQR" else None)
        ax.set_title(f"{tag} {label}: {_status(run)}", fontsize=9)
        ax.legend(fontsize=8, loc="best")
    fig.suptitle(f"Unicycle to (3, 2), initial state {ic}", fontsize=10)
    _save(fig, out / "unicycle_trajectories.png")
    files.append("unicycle_trajectories.png")

    ic = pick_ic(res, "Ours (corridor)")
    fig = _figure()
    ax = fig.add_subplot()
    run = _run(res, "Ours (corridor)", ic)
    if run is None or not run.ok:
        _no_data(ax, "Ours (corridor)")
    else:
        _corridor(ax)
        _xy(ax, run)
        ax.set_title(f"Ours (corridor), initial state {ic}\n{_status(run)}", fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
    _save(fig, out / "unicycle_corridor.png")
    files.append("unicycle_corridor.png")

    label = "Ours (low order, corr., vel constr)"
    ic = pick_ic(res, label)
    fig = _figure(ncols=2)
    axes = fig.subplots(1, 2)
    run = _run(res, label, ic)
    if run is None or not run.ok:
        _no_data(axes[0], label)
        _no_data(axes[1], label)
    else:
        _corridor(axes[0])
        _xy(axes[0], run)
        axes[0].set_title(f"(a) low order + corridor + |v| <= 7, initial state {ic}", fontsize=9)
        axes[0].legend(fontsize=7, loc="lower right")
        p = run.spec.problem
        t = np.arange(run.result.u.shape[0]) * p.dt
        ax = axes[1]
        if run.result.a is not None:
            ax.step(t, run.result.a[:, 0], where="post", color=COLORS["r"], label="reference $a_v$")
        ax.step(t, run.result.u[:, 0], where="post", color=COLORS["x"], ls="-.", label="actual v")
        lo, hi = p.input_box.lower[0], p.input_box.upper[0]
        ax.axhline(hi, color="tab:green", ls="--", lw=1, label=f"speed limits ±{hi:g}")
        ax.axhline(lo, color="tab:green", ls="--", lw=1)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("linear speed v (m/s)")
        ax.set_title(f"(b) speed: {_status(run)}", fontsize=9)
        ax.legend(fontsize=8, loc="best")
    _save(fig, out / "unicycle_loworder_speed.png")
    files.append("unicycle_loworder_speed.png")

    fig = _figure(ncols=2)
    axes = fig.subplots(1, 2, sharey=True)
    for ax, label, tag in ((axes[0], "Ours", "(a) no constraints"), (axes[1], "Ours (corridor)", "(b) corridor")):
        tol = None
        for run in res.runs.get(label, []):
            if not run.ok:
                continue
            pr = np.asarray(run.result.history.get("primal_residual", []), dtype=float)
            ax.semilogy(np.arange(1, len(pr) + 1), np.maximum(pr, 1e-16), lw=1, alpha=0.8)
            tol = run.spec.options.tol
        if tol is not None:
            ax.axhline(tol, color="k", ls="--", lw=0.8, label=f"tol {tol:g}")
            ax.legend(fontsize=8)
        ax.set_xlabel("ADMM iteration")
        ax.set_title(f"{tag}: {len(res.runs.get(label, []))} initial states", fontsize=9)
    axes[0].set_ylabel("primal residual")
    _save(fig, out / "unicycle_convergence.png")
    files.append("unicycle_convergence.png")
    return files


# ---- quadrotor ----------------------------------------------------------------------------
def quadrotor(res, out: Path) -> list[str]:
    fig = _figure(ncols=2, height=4.6)
    for k, (label, tag) in enumerate((("Ours", "(a) full order"), ("Ours (low order)", "(b) low order (x, y, z)"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ic = pick_ic(res, label, "iLQR")
        run = _run(res, label, ic)
        if run is None or not run.ok:
            ax.text2D(0.5, 0.5, f"{label}: no solution", transform=ax.transAxes, ha="center")
            continue
        x, r = run.result.x, run.result.r
        ax.plot(r[:, 0], r[:, 1], r[:, 2], "s--", color=COLORS["r"], ms=3, lw=1.2, label="reference r", zorder=3)
        ax.plot(x[:, 0], x[:, 1], x[:, 2], ".-", color=COLORS["x"], label="state x")
        ax.scatter(*x[0, :3], color="k", s=15, label="start")
        g = run.spec.problem.goal
        ax.scatter(g[0], g[1], g[2], color="k", marker="*", s=80, label="goal (3, 2, 1.5)")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        ax.set_title(f"{tag}, initial state {ic}\n{_status(run)}", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    _save(fig, out / "quadrotor_3d.png")
    return ["quadrotor_3d.png"]


# ---- obstacle -----------------------------------------------------------------------------
def obstacle(res, out: Path) -> list[str]:
    label = "Ours (obstacle)"
    ic = pick_ic(res, label)
    fig = _figure()
    ax = fig.add_subplot()
    run = _run(res, label, ic)
    if run is None or not run.ok:
        _no_data(ax, label)
    else:
        for ob in run.spec.problem.obstacles:
            lo, hi = np.asarray(ob.lower), np.asarray(ob.upper)
            ax.add_patch(RectPatch(lo, *(hi - lo), color=COLORS["box"], alpha=0.35, label="obstacle"))
        r = run.result.r
        ax.plot(r[:, 0], r[:, 1], "s--", color=COLORS["r"], ms=3, lw=1, label="reference r (kept outside)")
        x = run.result.x
        ax.plot(x[:, 0], x[:, 1], "-", color=COLORS["x"], label="state x")
        ax.plot(x[:, 0], x[:, 1], "k.", ms=5, label="Euler sampling points of x")
        ax.plot(x[0, 0], x[0, 1], "ko", ms=5, mfc="none")
        _goal(ax, run.spec.problem)
        ax.set_xlabel("$x_1$")
        ax.set_ylabel("$x_2$")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"Obstacle avoidance, initial state {ic}\n{_status(run)}", fontsize=9)
        ax.legend(fontsize=7, loc="best")
    _save(fig, out / "unicycle_obstacle.png")
    return ["unicycle_obstacle.png"]


FIGURES = {"linear": linear, "cartpole": cartpole, "unicycle": unicycle, "quadrotor": quadrotor, "obstacle": obstacle}


def make_figures(res) -> tuple[list[str], dict[str, str]]:
    """Write the experiment's figures into ``res.out_dir``: ``(files, {name: error})``."""
    fn = FIGURES[res.experiment.name]
    out = Path(res.out_dir)
    try:
        return fn(res, out), {}
    except Exception as e:  # noqa: BLE001 - a broken plot must not lose the table
        made = [f for f in res.experiment.figures if (out / f).exists()]
        return made, {res.experiment.name: f"{type(e).__name__}: {e}"}
