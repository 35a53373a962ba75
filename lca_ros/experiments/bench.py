"""``lca-ros bench``: medians and ratios side by side, in one run.

Per scenario (by default every ADMM row of the paper's tables, plus linear2d and cartpole-rk4)
and per variant (ours: the defaults; paper: ``--set variant=paper``, the paper's algorithm),
in one run: the one-time JIT compile (persistent cache off, so it is the real figure), the
median wall time of a full solve after warm-up for the fused path and the layer-by-layer
path (and their ratio), the mean oracle calls and ADMM iterations, the success rate over
the initial states; the start-up of whole ``lca-ros`` commands (:func:`bench_startup`: ``--help``, a
refusal, ``solve unicycle``, each a new process); then iLQR's time per iteration, beside trajax's as
a constant (measured once by the team, not in the run: :data:`TRAJAX_MS_PER_ITER`); with ``--graph``,
the node graph's time per ADMM iteration next to the in-process solver's.

``--startup`` instead: only the start-up row.

``--batch`` instead: solves per second of the batched solve (:func:`lca_ros.api.solve_batch`,
the fused loop under ``vmap``) at batch 1, 20, 200, 1000, against the same starts solved one by
one in the same run (at most :data:`SEQUENTIAL_STARTS` of them), and the memory per start
(peak resident memory growth during the call over the batch size).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import threading
import time

import jax
import numpy as np

from .. import (
    _jax,  # noqa: F401  (float64 + the compile cache, before any tracing)
    api,
    scenarios,
)
from ..api.spec import InputError, split_overrides
from ..core.fused import compile_batch, eligible
from ..core.tracker.ilqr import solve_ilqr_baseline

__all__ = ["BATCH_SCENARIOS", "BATCH_SIZES", "DEFAULT_SCENARIOS", "GRAPH_STARTUP_COMMANDS", "SEQUENTIAL_STARTS",
           "STARTUP_COMMANDS", "STARTUP_EXIT", "TRAJAX_MEASURED", "TRAJAX_MS_PER_ITER", "VARIANTS", "bench_batch",
           "bench_graph", "bench_ilqr_iteration", "bench_scenario", "bench_startup", "main", "main_batch",
           "print_startup"]

DEFAULT_SCENARIOS = ("linear2d", "cartpole", "cartpole-rk4", "unicycle", "unicycle-corridor", "unicycle-loworder",
                     "unicycle-loworder-corridor", "unicycle-loworder-corridor-speed", "quadrotor",
                     "quadrotor-loworder")
VARIANTS = ("ours", "paper")
TRAJAX_MS_PER_ITER = (0.8, 1.1)  # trajax iLQR on cartpole, N = 40, this 2-core machine (the team's measurement)
TRAJAX_MEASURED = "2026-12-13, the team's 2-core machine"  # when and where; not re-measured by the bench
BATCH_SCENARIOS = ("unicycle", "cartpole-rk4", "quadrotor")
BATCH_SIZES = (1, 20, 200, 1000)
SEQUENTIAL_STARTS = 20
#: the start-up row: label -> ``lca-ros`` arguments, each run as a whole new process
STARTUP_COMMANDS = {"--help": ("--help",), "refusal": ("solve", "nope"), "solve unicycle": ("solve", "unicycle")}
#: ``--graph``'s start-up row: the whole graph command beside the whole one-process solve (issue 32, item 1)
GRAPH_STARTUP_COMMANDS = {"solve unicycle": ("solve", "unicycle"), "launch unicycle": ("launch", "unicycle", "--quiet")}
#: the exit code each measured command must end with (any other: RuntimeError, no figure); 0 otherwise
STARTUP_EXIT = {"refusal": 2}


def _timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def bench_scenario(name: str, ics: int, repeats: int, overrides: dict | None = None) -> dict:
    overrides = dict(overrides or {})
    specs = [api.resolve(name, ic=i, overrides=overrides) for i in range(ics)]
    _, first = _timed(lambda: api.solve(specs[0]))  # compile (cache off) + one solve
    fused, layered, oracle, iters, success = [], [], [], [], []
    for spec in specs:
        for _ in range(repeats):
            res, dt = _timed(lambda spec=spec: api.solve(spec))
            fused.append(dt)
        oracle.append(res.oracle_calls)
        iters.append(res.iterations)
        success.append(api.summary(spec, res)["success"])

    if eligible(specs[0].problem):
        lay_specs = [api.resolve(name, ic=i, overrides={**overrides, "fused": False}) for i in range(ics)]
        api.solve(lay_specs[0])
        for spec in lay_specs:
            _, dt = _timed(lambda spec=spec: api.solve(spec))
            layered.append(dt)
    warm = statistics.median(fused)
    return {
        "scenario": name, "compile_s": max(first - warm, 0.0), "fused_ms": 1e3 * warm,
        "layered_ms": 1e3 * statistics.median(layered) if layered else None, "oracle_calls": float(np.mean(oracle)),
        "admm_iterations": float(np.mean(iters)), "success": float(np.mean(success)),
    }


def bench_startup(repeats: int = 5, commands: dict | None = None) -> dict:
    """Median wall time (s) of each of :data:`STARTUP_COMMANDS` as a whole ``python -m lca_ros ...`` process
    (interpreter start, imports, the command, exit; the JAX compile cache as the user has it), after one
    unmeasured run of each; ``{label: seconds}``."""
    commands = STARTUP_COMMANDS if commands is None else commands
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")

    def run(label, argv) -> float:
        t = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "lca_ros", *argv], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True, timeout=600)
        dt = time.perf_counter() - t
        if out.returncode != STARTUP_EXIT.get(label, 0):  # a command that failed measures nothing
            raise RuntimeError(f"lca-ros {' '.join(argv)} exited {out.returncode}: {out.stderr.strip()[-500:]}")
        return dt

    for label, argv in commands.items():
        run(label, argv)  # warm: the OS's file cache, the compile cache
    return {label: statistics.median(run(label, argv) for _ in range(max(1, repeats)))
            for label, argv in commands.items()}


def print_startup(repeats: int) -> None:
    """The start-up row: the medians side by side."""
    t = bench_startup(repeats)
    print(f"{f'start-up, median of {repeats} (s)':<34}" + "".join(f"{label:>16}" for label in t))
    print(f"{'lca-ros (a whole process)':<34}" + "".join(f"{v:>16.2f}" for v in t.values()), flush=True)
    print("(refusal = lca-ros solve nope, refused before JAX, cvxpy or rclpy load; solve unicycle with the JAX "
          "compile cache as it is)")


def bench_ilqr_iteration(repeats: int = 30) -> list[dict]:
    """Time per iLQR iteration of the baseline (200 iterations max) after warm-up."""

    rows = []
    for name in ("cartpole", "unicycle", "quadrotor"):
        spec = api.resolve(name, ic=0)
        solve_ilqr_baseline(spec.problem, max_iters=50)
        per_iter = []
        for _ in range(repeats):
            res, dt = _timed(lambda spec=spec: solve_ilqr_baseline(spec.problem, max_iters=50))
            per_iter.append(dt / max(res.iterations, 1))
        rows.append({"scenario": name, "ms_per_iter": 1e3 * statistics.median(per_iter)})
    return rows


class _PeakRSS:
    """Peak resident memory (bytes) of this process while the ``with`` block runs, sampled every
    2 ms from ``/proc/self/statm``; ``growth`` is the peak minus the resident memory at entry."""

    def __enter__(self):
        self._page = os.sysconf("SC_PAGE_SIZE")
        self.start = self.peak = self._rss()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _rss(self) -> int:
        try:
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * self._page
        except OSError:  # not Linux: no figure
            return 0

    def _sample(self):
        while not self._stop.wait(0.002):
            self.peak = max(self.peak, self._rss())

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self._rss())
        self.growth = max(self.peak - self.start, 0)


def bench_batch(name: str, sizes=BATCH_SIZES, seed: int = 0) -> list[dict]:
    """Per batch size: solves per second batched and one by one (the same starts, at most
    ``SEQUENTIAL_STARTS``), their ratio, iterations, and memory per start. Each batch size is
    compiled (and run for one iteration) before it is timed."""

    spec = api.resolve(name, ic=0, seed=seed)
    x0s = scenarios.initial_states(name, max(sizes), seed)

    api.solve(spec)  # compile the single solve
    seq_times: list[float] = []
    for k in range(min(SEQUENTIAL_STARTS, max(sizes))):
        _, dt = _timed(lambda k=k: api.solve(api.with_x0(spec, x0s[k])))
        seq_times.append(dt)
    rows = []
    for b in sizes:
        compile_batch(spec.problem, spec.options, b)  # compile this batch size (one iteration)
        with _PeakRSS() as mem:
            res, dt = _timed(lambda b=b: api.solve_batch(spec, x0s[:b]))
        n_seq = min(b, len(seq_times))
        seq_rate = n_seq / sum(seq_times[:n_seq])
        iters = [r.iterations for r in res]
        rows.append({"scenario": name, "batch": b, "solves_per_s": b / dt, "sequential_per_s": seq_rate,
                     "sequential_starts": n_seq, "ratio": (b / dt) / seq_rate, "max_iterations": max(iters),
                     "mean_iterations": float(np.mean(iters)), "converged": float(np.mean([r.converged for r in res])),
                     "mem_per_start_kib": mem.growth / b / 1024, "wall_s": dt})
    return rows


def main_batch(args) -> int:
    names = args.scenarios or list(BATCH_SCENARIOS)
    sizes = tuple(args.sizes) if getattr(args, "sizes", None) else BATCH_SIZES
    dev = jax.devices()[0]
    print(f"lca-ros bench --batch: ADMM from many starts in one compiled call (the fused loop under vmap), "
          f"device {dev.platform} ({getattr(dev, 'device_kind', '?')}); sequential = the same starts one by one "
          f"(the first min(batch, {SEQUENTIAL_STARTS})), in this run")
    head = (f"{'scenario':<16}{'batch':>6}{'solves/s':>10}{'seq solves/s':>14}{'ratio':>7}{'wall s':>8}"
            f"{'max it':>8}{'mean it':>9}{'conv':>6}{'mem/start KiB':>15}")
    print(head)
    print("-" * len(head))
    for name in names:
        for r in bench_batch(name, sizes):
            print(f"{name:<16}{r['batch']:>6}{r['solves_per_s']:>10.1f}{r['sequential_per_s']:>14.1f}{r['ratio']:>7.2f}"
                  f"{r['wall_s']:>8.2f}{r['max_iterations']:>8}{r['mean_iterations']:>9.1f}"
                  f"{100 * r['converged']:>5.0f}%"
                  f"{r['mem_per_start_kib']:>15.1f}", flush=True)
    print("(ratio = batched / sequential solves per second; a batch runs until its slowest start stops (max it), each"
          " start masked after its own stop; mem/start = peak resident memory growth during the call / batch size)")
    return 0


def main(args) -> int:
    if getattr(args, "batch", False):
        return main_batch(args)
    if getattr(args, "baseline", None):
        from . import baseline  # noqa: PLC0415  (only with --baseline)

        try:
            rows = baseline.measure(args.baseline, args.scenarios or list(DEFAULT_SCENARIOS), args.ics, args.repeats,
                                    progress=lambda r: print(f"  measured {r['scenario']} ({r['variant']})",
                                                             file=sys.stderr, flush=True))
        except ValueError as e:
            raise InputError(str(e)) from None
        baseline.print_rows(rows, args.baseline)
        return 0
    if getattr(args, "startup", False):
        print_startup(args.repeats)
        return 0
    print_startup(args.repeats)  # first: the subprocesses run with the compile cache on
    print()
    jax.config.update("jax_enable_compilation_cache", False)
    names = args.scenarios or list(DEFAULT_SCENARIOS)
    print(f"lca-ros bench: {args.ics} initial states x {args.repeats} repeats per scenario; medians after warm-up")
    head = (f"{'scenario':<34}{'variant':>8}{'compile s':>10}{'solve ms':>10}{'layered ms':>12}{'ratio':>7}"
            f"{'oracle':>8}{'ADMM it':>9}{'success':>9}")
    print(head)
    print("-" * len(head))
    for name in names:
        for variant in VARIANTS:
            r = bench_scenario(name, args.ics, args.repeats, {"variant": variant})
            lay = r["layered_ms"]
            lay_s, ratio = (f"{lay:>12.1f}", f"{lay / r['fused_ms']:>7.2f}") if lay else (f"{'(same)':>12}",
                                                                                          f"{'-':>7}")
            label = name if variant == VARIANTS[0] else ""
            print(f"{label:<34}{variant:>8}{r['compile_s']:>10.2f}{r['fused_ms']:>10.1f}"
                  f"{lay_s}{ratio}{r['oracle_calls']:>8.1f}{r['admm_iterations']:>9.1f}{100 * r['success']:>8.0f}%",
                  flush=True)
    print("(variant: ours = the defaults, paper = --set variant=paper, the paper's algorithm; solve = what"
          " `lca-ros solve` runs: the whole ADMM loop in one jit where the planner has a closed form and the"
          " tracker is iLQR, else layer by layer; layered = layer by layer, as the node graph; ratio ="
          " layered / solve; oracle = mean oracle calls)")
    print()
    lo, hi = TRAJAX_MS_PER_ITER
    print(f"{'iLQR per iteration':<34}{'ours ms':>10}{'trajax ms*':>12}")
    for r in bench_ilqr_iteration():
        trajax = f"{lo:.1f}-{hi:.1f}" if r["scenario"] == "cartpole" else "-"
        print(f"{r['scenario']:<34}{r['ms_per_iter']:>10.3f}{trajax:>12}")
    print("(* trajax: a constant, not measured in this run: trajax's iLQR on cartpole, N = 40, measured "
          f"{TRAJAX_MEASURED}; no ratio is taken against it)")
    if args.graph:
        from ..api.launcher import launch  # noqa: PLC0415  (rclpy only with --graph)
        from .ring import ring_hop_ms  # noqa: PLC0415  (rclpy only with --graph)

        hop, hop_single = ring_hop_ms(), ring_hop_ms(executor="single")
        goal = 3 * hop + 0.5
        print()
        print(f"{'graph vs in-process':<34}{'graph ms/it':>12}{'in-proc ms/it':>15}{'added ms/it':>13}"
              f"{'goal ms/it':>12}")
        steady = {"tol": 1e-9, "max_iters": 150}  # no convergence test: 150 iterations in both
        for name, extra in (("linear2d", {}), ("unicycle", {}), ("cartpole", {}), ("unicycle", steady),
                            ("cartpole", steady)):
            g = bench_graph(name, overrides=extra)
            label = f"{name} ({g['admm_iterations']} it)"
            print(f"{label:<34}{g['graph_ms_per_iter']:>12.2f}{g['inprocess_ms_per_iter']:>15.2f}"
                  f"{g['graph_ms_per_iter'] - g['inprocess_ms_per_iter']:>13.2f}{goal:>12.2f}", flush=True)
        print(f"{'ring hop (EventsExecutor)':<34}{hop:>12.3f}")
        print(f"{'ring hop (SingleThreadedExecutor)':<34}{hop_single:>12.3f}")
        print("(in-proc = the layered loop the graph reproduces, after warm-up; graph = the first solve of a launch,"
              " SolveRequest to final Dual; ring hop = three rclpy processes passing a Dual-sized message around a"
              " ring, ms per hop: the part of an iteration's three hops no layer code is in; goal = 3 hops + 0.5 ms)")
        print()
        print(f"{'start-up, warm compile cache':<34}{'ready s':>12}{'total s':>15}{'solve s':>13}")
        for _ in range(2):
            t = launch("unicycle", verbose=False)["graph"]["timings"]
            print(f"{'lca-ros launch unicycle':<34}{t['graph_ready_s']:>12.2f}{t['total_s']:>15.2f}"
                  f"{t['first_solve_s']:>13.3f}", flush=True)
        w = bench_startup(3, GRAPH_STARTUP_COMMANDS)
        print(f"{'whole commands, median of 3 (s)':<34}" + "".join(f"{label:>16}" for label in w) + f"{'ratio':>8}")
        print(f"{'wall time of a new process':<34}" + "".join(f"{v:>16.2f}" for v in w.values())
              + f"{w['launch unicycle'] / w['solve unicycle']:>8.2f}", flush=True)
        print("(ready / total: the launcher's own timings from its start, in this process; whole commands: "
              "`lca-ros solve unicycle` and `lca-ros launch unicycle` each a new process, start to exit; "
              "the goal is a ratio of 1.5, ready within 2 s)")
        from ..client import IN_FLIGHT  # noqa: PLC0415  (rclpy only with --graph)
        from .serving import bench_serving  # noqa: PLC0415  (as above)

        sv = bench_serving()
        print()
        print(f"{'serving graph (unicycle, 5 starts)':<34}{'one-shot ms':>12}{'goal ms':>10}{'added ms':>10}"
              f"{'in plant ms':>12}{'goals/s':>9}{'pipelined/s':>13}{'2 clients/s':>13}")
        print(f"{'median solve, client-side':<34}{sv['oneshot_ms']:>12.1f}{sv['serving_ms']:>10.1f}"
              f"{sv['serving_ms'] - sv['oneshot_ms']:>10.1f}{sv['serving_solve_ms']:>12.1f}{sv['rate_one']:>9.1f}"
              f"{sv['rate_piped']:>13.1f}{' + '.join(f'{r:.1f}' for r in sv['rate_two']):>13}")
        print("(one-shot = a launch's first solve, SolveRequest to final Dual; goal = send_goal to result through"
              " lca_ros.client, 20 warm goals over the same starts; in plant = the plant's request to final Dual of"
              f" those goals; goals/s: one client, each answer before the next goal; pipelined: one client keeping"
              f" {IN_FLIGHT} goals in flight, as `lca-ros solve --graph --ic 0:20`;"
              f" 2 clients: each its own answers: {'yes' if sv['two_own'] else 'NO'})")
        print()
        print(f"{'MPC through the four nodes':<34}{'re-solves/s':>12}{'ms/re-solve':>13}{'ADMM it':>9}"
              f"{'overruns':>10}{'success':>9}")
        # every step at the plant's 50 Hz; the cart-pole swing-up on its own model (against a finer
        # RK4 plant its receding-horizon re-solves postpone the swing-up: see the README)
        for name, extra in (("unicycle", {}), ("cartpole", {"plant_integrator": "model"}),
                            ("cartpole-rk4", {"plant_integrator": "model"})):
            g = bench_graph(name, mpc=True, overrides={"mpc_every": 1, **extra})
            lat = g.get("mpc_mean_resolve_s")
            label = f"{name} ({'model' if extra else 'rk4'} plant)"
            print(f"{label:<34}{g['mpc_rate_hz']:>12.1f}"
                  f"{(1e3 * lat if lat else float('nan')):>13.1f}{g.get('mpc_mean_resolve_iterations') or 0:>9.1f}"
                  f"{g['mpc_overruns']:>10d}{'yes' if g['mpc_success'] else 'no':>9}", flush=True)
    return 0


def bench_graph(scenario: str, ic: int = 0, seed: int = 0, overrides: dict | None = None, mpc: bool = False,
                repeats: int = 1, **launch_kwargs) -> dict:
    """Per-ADMM-iteration wall time of the graph vs the in-process :func:`solve_admm`.

    In-process figures are the best of ``repeats`` solves after a warm-up solve (no JIT in the
    timing), for the layered loop (``fused=False``: the arithmetic the graph reproduces, so
    ``graph - inprocess`` is the graph's overhead) and for the default (fused where eligible).
    The graph figure is solve 1 of :func:`launch` (SolveRequest to the final Dual as the launcher
    sees them), best of ``repeats`` launches. With ``mpc`` also the re-solve rate: solves after
    the first per second of closed loop, and their mean latency.
    """

    from ..api.launcher import launch  # noqa: PLC0415  (rclpy only for the graph's rows)

    problem_overrides = split_overrides(overrides).problem

    def best_inprocess(extra):
        spec = api.resolve(scenario, ic=ic, seed=seed, overrides={**problem_overrides, **extra})
        api.solve(spec)
        return min((api.solve(spec) for _ in range(max(1, repeats))), key=lambda r: r.wall_time_s)

    layered, default = best_inprocess({"fused": False}), best_inprocess({})
    runs = [launch(scenario, ic, seed, overrides, mpc=mpc, verbose=False, **launch_kwargs)
            for _ in range(max(1, repeats))]
    g = min(runs, key=lambda r: r["graph"]["per_iteration_s"])
    per = lambda r: r.wall_time_s / max(1, r.iterations)  # noqa: E731
    out = {
        "scenario": scenario,
        "admm_iterations": g["admm_iterations"],
        "inprocess_iterations": int(layered.iterations),
        "graph_solve_s": g["graph"]["solve_time_s"],
        "graph_ms_per_iter": 1e3 * g["graph"]["per_iteration_s"],
        "inprocess_solve_s": layered.wall_time_s,
        "inprocess_ms_per_iter": 1e3 * per(layered),
        "inprocess_default_iterations": int(default.iterations),
        "inprocess_default_ms_per_iter": 1e3 * per(default),
    }
    out["graph_over_inprocess"] = out["graph_ms_per_iter"] / max(out["inprocess_ms_per_iter"], 1e-12)
    if mpc:
        solves = g["graph"]["solves"]
        later = {s: v for s, v in solves.items() if s > 1}
        out.update({
            "mpc_solves": g["closed_loop"]["mpc_solves"],
            "mpc_overruns": g["closed_loop"]["mpc_overruns"],
            "mpc_success": bool(g["closed_loop"]["success"]),
            "mpc_steps": g["closed_loop"]["steps"],
            "mpc_rate_hz": len(later) / max(g["graph"]["closed_loop_time_s"], 1e-9),
            "mpc_mean_resolve_s": float(np.mean([v["solve_time_s"] for v in later.values()])) if later else None,
            "mpc_mean_resolve_iterations": float(np.mean([v["iterations"] for v in later.values()]))
            if later else None,
        })
    return out
