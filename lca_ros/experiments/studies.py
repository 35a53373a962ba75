"""The paper's studies (sec. 5, appendix): which scenario and method make which table row.

Every row of an experiment is solved from the same seeded initial states: those of the
experiment's *family* scenario, ``initial_states(family, n, seed)`` (all unicycle rows use the
``unicycle`` draw, ...). Each solve goes through :func:`lca_ros.api.resolve` /
:func:`~lca_ros.api.solve` / :func:`~lca_ros.api.summary` with ``ic=k``, so entry ``k`` of a row
is exactly ``lca-ros solve SCENARIO --ic k --seed S [--method ilqr]``; :func:`check_initial_states`
asserts that the family draw and each row scenario's own draw agree.

A solve that raises (e.g. ``InfeasiblePlanError``) becomes a failed, unconverged entry carrying
the error message; ``results.json`` is rewritten after every row so nothing computed is lost.

Batching: an ADMM row on the fused loop solves all its starts in one
:func:`lca_ros.api.solve_batch` call (see :func:`row_is_batched`), the same answers as one by one; its wall
time per entry is then the batch's time per start. ``batch=False`` (``--no-batch``) solves
every start on its own; ``results.json``'s ``row_times`` holds each row's solve time and
whether it was batched.

The noisy linear row ("Ours (noise)") solves the deterministic part by ADMM (``linear2d-noise``)
and executes it in closed loop, ``u_t = u^d_t - K_LQR (x_t - x^d_t)`` with
``K_LQR = lqr_gain(A, B, C^T Q_0 C, R)`` (sec. 3.2), on one noise realisation per initial
state (``default_rng([seed, ic])``); its success is the terminal error of that noisy closed loop
``<= 0.5``. The open loop (nominal inputs only, same noise) is recorded beside it for contrast.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .. import api
from .. import scenarios as _scenarios
from ..scenarios.data import experiments as experiments_data
from . import figures as _figures
from . import tables
from .noisy import noisy_closed_loop
from .paper import VARIANT_SUFFIX

__all__ = ["EXPERIMENTS", "NAMES", "NOISE_SUCCESS_RADIUS", "check_initial_states", "compute_rows", "Experiment",
           "ExperimentResult", "get", "n_solves", "Row", "row_is_batched", "Run", "run_experiment", "solve_one",
           "solve_row", "table_notes", "with_paper_variant"]

NOISE_SUCCESS_RADIUS = 0.5


@dataclass(frozen=True)
class Row:
    """One table line: ``label`` solved on ``scenario`` by ``method`` ("admm" or "ilqr") with the
    ``--set`` ``overrides`` (pairs)."""

    label: str
    scenario: str
    method: str = "admm"
    noise: bool = False  # execute the ADMM nominal in closed loop on the noisy linear system
    overrides: tuple = ()


def with_paper_variant(rows) -> tuple[Row, ...]:
    """Every ADMM row followed by the same row solved by the paper's algorithm
    (``--set variant=paper``: rho0 = 25, no relaxation, residual balancing, 10 tracker
    iterations), labelled ``"<label>, paper's ADMM"``."""
    out = []
    for row in rows:
        out.append(row)
        if row.method == "admm":
            out.append(Row(row.label + VARIANT_SUFFIX, row.scenario, "admm", row.noise, (("variant", "paper"),)))
    return tuple(out)


@dataclass(frozen=True)
class Experiment:
    name: str
    title: str
    family: str  # the scenario whose initial-state draw every row uses
    rows: tuple[Row, ...]
    figures: tuple[str, ...]  # the PNG files it writes


def _experiment(name: str, d: dict) -> Experiment:
    rows = tuple(Row(str(r["label"]), str(r["scenario"]), str(r.get("method", "admm")), bool(r.get("noise", False)))
                 for r in d["rows"])
    return Experiment(name, str(d["title"]), str(d["family"]),
                      with_paper_variant(rows) if d.get("paper_variant", True) else rows, tuple(d.get("figures", ())))


EXPERIMENTS: dict[str, Experiment] = {name: _experiment(name, d) for name,
                                      d in experiments_data()["experiments"].items()}
"""The studies of ``sim/experiments.yaml``, in its order."""
NAMES = tuple(EXPERIMENTS)


def get(name: str) -> Experiment:
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ValueError(f"unknown experiment {name!r}; expected one of {', '.join(NAMES + ('all',))}") from None


def check_initial_states(exp: Experiment, n_ics: int, seed: int) -> np.ndarray:
    """The family draw ``[n, dim]``; ``AssertionError`` if some row's scenario draws otherwise."""
    x0s = _scenarios.initial_states(exp.family, n_ics, seed)
    for row in exp.rows:
        own = _scenarios.initial_states(row.scenario, n_ics, seed)
        if own.shape != x0s.shape or not np.array_equal(own, x0s):
            raise AssertionError(f"{row.scenario} draws other initial states than {exp.family} (seed {seed})")
    return x0s


@dataclass
class Run:
    """One solved (row, initial state), kept in memory for the figures."""

    row: Row
    ic: int
    entry: dict
    spec: object = None
    result: object = None
    extra: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.result is not None


def solve_one(row: Row, ic: int, seed: int) -> Run:
    """Solve one (row, initial state) through the API; an exception becomes a failed entry."""
    entry: dict = {"ic": ic}
    t0 = time.perf_counter()
    try:
        spec = api.resolve(row.scenario, ic=ic, seed=seed, overrides=dict(row.overrides))
        result = api.solve(spec, row.method)
        s = api.summary(spec, result)
    except Exception as e:  # noqa: BLE001 - one bad initial state must not kill the study
        entry.update(converged=False, success=False, error=f"{type(e).__name__}: {e}",
                     elapsed_s=time.perf_counter() - t0,
                     traceback=traceback.format_exc(limit=3))
        return Run(row, ic, entry)
    return _run(row, ic, seed, spec, result, s)


def _run(row: Row, ic: int, seed: int, spec, result, s: dict) -> Run:
    """The entry of a solved (row, initial state) from its summary ``s``."""
    entry: dict = {"ic": ic}
    entry.update(
        x0=s["x0"], converged=s["converged"], success=s["success"], oracle_calls=s["oracle_calls"],
        admm_iterations=s["admm_iterations"], terminal_error=s["terminal_error"], cost=s["cost"],
        primal_residual=s["primal_residual"], dual_residual=s["dual_residual"],
        constraint_violation=s["constraint_violation"], wall_time_s=s["wall_time_s"], error=None,
        stop_reason=s["stop_reason"], non_finite=s["non_finite"],
    )
    run = Run(row, ic, entry, spec, result)
    if row.noise:
        xc, xo = noisy_closed_loop(spec, result, seed, ic)
        p = spec.problem
        err_c, err_o = p.terminal_error(xc[0, -1]), p.terminal_error(xo[0, -1])
        entry.update(
            nominal_terminal_error=s["terminal_error"], nominal_success=s["success"],
            terminal_error=err_c, success=bool(err_c <= NOISE_SUCCESS_RADIUS),
            open_loop_terminal_error=err_o, open_loop_success=bool(err_o <= NOISE_SUCCESS_RADIUS),
        )
        run.extra["closed_loop_x"] = xc[0]
    return run


def _overrides(row: Row) -> dict:
    """The row's ``--set`` pairs, where rows carry them (the paper-variant rows)."""
    return dict(getattr(row, "overrides", ()) or ())


def row_is_batched(row: Row, seed: int = 0) -> bool:
    """Whether the row's starts are solved in one batched call (:func:`lca_ros.api.solve_batch`):
    the ADMM rows on the fused loop. The iLQR rows stay one by one: batched (no compaction) they
    were slower than one by one on cart-pole and quadrotor (0.4-0.7x), and on the authors'
    cart-pole the batch's rounding flips some starts' success."""
    if row.method != "admm":
        return False
    spec = api.resolve(row.scenario, ic=0, seed=seed, overrides=_overrides(row))
    return api.sequential_reason(spec, row.method) is None


def solve_row(row: Row, n_ics: int, seed: int, batch: bool = True) -> tuple[list[Run], bool]:
    """Every initial state of a row: ``(runs, batched)``. With ``batch`` and where the row's solver
    batches, all starts in one :func:`lca_ros.api.solve_batch` call (entry ``k`` equal to
    ``solve_one(row, k, seed)``; ``wall_time_s`` the batch's time per start); otherwise, or if the
    batch raises, start by start so that each error is recorded with its start."""
    if batch and row_is_batched(row, seed):
        try:
            specs = [api.resolve(row.scenario, ic=ic, seed=seed, overrides=_overrides(row)) for ic in range(n_ics)]
            results = api.solve_batch(specs[0], np.stack([sp.problem.x0 for sp in specs]), row.method)
            return [_run(row, ic, seed, sp, res, api.summary(sp, res))
                    for ic, (sp, res) in enumerate(zip(specs, results))], True
        except Exception:  # noqa: BLE001 - fall back to single solves, which record the error per start
            pass
    return [solve_one(row, ic, seed) for ic in range(n_ics)], False


@dataclass
class ExperimentResult:
    experiment: Experiment
    n_ics: int
    seed: int
    x0s: np.ndarray
    runs: dict[str, list[Run]]
    rows: list[dict]
    out_dir: Path
    files: list[str] = field(default_factory=list)
    figure_errors: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    row_times: dict = field(default_factory=dict)  # label -> {"seconds": solve time of the row, "batched": bool}

    def to_json(self, complete: bool) -> dict:
        return {
            "experiment": self.experiment.name,
            "title": self.experiment.title,
            "n_ics": self.n_ics,
            "seed": self.seed,
            "family": self.experiment.family,
            "x0s": np.asarray(self.x0s).tolist(),
            "complete": complete,
            "rows": self.rows,
            "entries": {label: [r.entry for r in runs] for label, runs in self.runs.items()},
            "figures": self.files,
            "figure_errors": self.figure_errors,
            "elapsed_s": round(self.elapsed_s, 3),
            "row_times": self.row_times,
        }


def _write_json(path: Path, obj: dict) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=float))
    os.replace(tmp, path)


def compute_rows(exp: Experiment, runs: dict[str, list[Run]]) -> list[dict]:
    return [tables.row_stats(exp.name, row.label, row.scenario, row.method, [r.entry for r in runs[row.label]])
            for row in exp.rows if runs.get(row.label)]


def table_notes(res: ExperimentResult) -> list[str]:
    notes = [f"Rows ending in \"{VARIANT_SUFFIX.lstrip(', ')}\": the same problem solved by the paper's algorithm "
             "(`--set variant=paper`: rho0 = 25, no over-relaxation, residual balancing, 10 iLQR iterations "
             "per (x, u)-update); the others by our defaults (rho0 = 0.5, over-relaxation 1.6, spectral "
             "penalty, 2 iLQR iterations). Same tol, same residuals."]
    batched = [label for label, t in res.row_times.items() if t.get("batched")]
    if batched:
        notes.append("Wall time of the rows solved as one batch (" + ", ".join(batched) + "): the batch's "
                     "time per start (`--no-batch` times each start alone).")
    if res.experiment.name == "linear":
        noisy = res.runs.get("Ours (noise)", [])
        ol = [r.entry["open_loop_terminal_error"] for r in noisy if r.ok]
        if ol:
            notes.append(f"Ours (noise): success and mean terminal error of the noisy closed loop "
                         f"u = u^d - K_LQR (x - x^d) (one noise draw per initial state); open loop "
                         f"(u = u^d, same noise): mean terminal error {np.mean(ol):.4f}, success "
                         f"{100 * np.mean([e <= NOISE_SUCCESS_RADIUS for e in ol]):.0f} %.")
    if res.experiment.name == "cartpole":
        rk4 = _scenarios.get("cartpole-rk4").data
        notes.append("cartpole is the authors' model (m_c = 10, force 5 tanh(u), Euler, N = 40); "
                     f"cartpole-rk4 integrates with RK4, N = {rk4['horizon']}, "
                     f"force limit {rk4['params']['force_limit']:g} N.")
    return notes


def run_experiment(name: str, n_ics: int = 20, seed: int = 0, out_dir: str | Path | None = None,
                   progress: Callable[[Row, int, Run], None] | None = None, figures: bool = True,
                   batch: bool = True) -> ExperimentResult:
    """Solve every (row, initial state) of experiment ``name``; write table.md, results.json, PNGs.

    ``batch`` (default) solves a row's starts in one batched call where its solver batches
    (:func:`solve_row`); ``batch=False`` (``--no-batch``) solves them one by one."""
    exp = get(name)
    if n_ics < 1:
        raise ValueError(f"--ics must be >= 1, got {n_ics}")
    out = Path(out_dir) if out_dir is not None else Path("results") / name
    out.mkdir(parents=True, exist_ok=True)
    x0s = check_initial_states(exp, n_ics, seed)
    res = ExperimentResult(exp, n_ics, seed, x0s, {row.label: [] for row in exp.rows}, [], out)
    t0 = time.perf_counter()
    json_path = out / "results.json"
    for row in exp.rows:
        t_row = time.perf_counter()
        runs, batched = solve_row(row, n_ics, seed, batch)
        res.row_times[row.label] = {"seconds": round(time.perf_counter() - t_row, 4), "batched": batched}
        for ic, run in enumerate(runs):
            if run.ok and not np.allclose(run.entry["x0"], x0s[ic]):
                raise AssertionError(f"{row.scenario} --ic {ic}: x0 differs from the {exp.family} draw")
            res.runs[row.label].append(run)
            if progress is not None:
                progress(row, ic, run)
        res.rows = compute_rows(exp, res.runs)
        res.elapsed_s = time.perf_counter() - t0
        _write_json(json_path, res.to_json(complete=False))
    if figures:
        res.files, res.figure_errors = _figures.make_figures(res)
    res.elapsed_s = time.perf_counter() - t0
    (out / "table.md").write_text(tables.markdown(exp.name, exp.title, res.rows, n_ics, seed, table_notes(res)))
    _write_json(json_path, res.to_json(complete=True))
    return res


def n_solves(names: list[str], n_ics: int) -> int:
    return sum(len(get(n).rows) for n in names) * n_ics
