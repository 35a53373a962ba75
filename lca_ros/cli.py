"""``lca-ros``: the command line.

Exit codes: 0 success (converged); 3 finished without converging (the JSON is still printed);
2 bad input or an infeasible problem (one line on stderr naming it); 1 anything else.
"""

from __future__ import annotations

import argparse
import sys

from . import jsonsafe

EXIT_OK, EXIT_ERROR, EXIT_INPUT, EXIT_NOT_CONVERGED = 0, 1, 2, 3
#: the commands that create a ROS node (and so need a valid ROS_DOMAIN_ID)
GRAPH_COMMANDS = ("launch", "run", "topic", "node", "param", "faults")


class CliError(Exception):
    def __init__(self, message: str, code: int = EXIT_INPUT):
        super().__init__(message)
        self.code = code


def parse_set(pairs: list[str] | None) -> dict:
    """``["tol=1e-3", "x0=[0, 1, 0]"]`` -> ``{"tol": 0.001, "x0": [0, 1, 0]}`` (YAML values)."""
    import yaml

    out = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise CliError(f"--set expects KEY=VALUE, got {pair!r}")
        try:
            parsed = yaml.safe_load(value)
            if isinstance(parsed, str):  # YAML 1.1 reads "1e-8" as a string
                try:
                    parsed = float(parsed)
                except ValueError:
                    pass
            out[key.strip()] = parsed
        except yaml.YAMLError as e:
            raise CliError(f"--set {key}: cannot parse value {value!r}: {e}") from None
    return out


def parse_ic(text: str) -> int | range:
    """``"K"`` -> ``K``; ``"A:B"`` -> ``range(A, B)`` (non-empty, ``A < B``); CliError otherwise."""
    start, sep, stop = str(text).partition(":")
    try:
        if not sep:
            return int(start)
        a, b = int(start), int(stop)
    except ValueError:
        raise CliError(f"--ic expects K or A:B (integers), got {text!r}") from None
    if a < 0:
        raise CliError(f"--ic {text}: the range must start at 0 or later")
    if b <= a:
        raise CliError(f"--ic {text}: the range is {'empty' if a == b else 'reversed'} (A:B takes starts A..B-1, A < B)")
    return range(a, b)


def load_starts(path: str, n: int, what: str):
    """The starts ``[B, n]`` of a ``.npy`` or ``.csv`` file (one start per row); CliError naming
    the problem (missing file, wrong dimension, not numbers) otherwise."""
    import numpy as np

    try:
        if path.endswith(".npy"):
            x = np.load(path, allow_pickle=False)
        elif path.endswith(".csv"):
            x = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
        else:
            raise CliError(f"--x0-file {path}: expected a .npy or .csv file")
        x = np.asarray(x, dtype=float)
    except CliError:
        raise
    except (OSError, ValueError, TypeError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CliError(f"--x0-file {path}: cannot read the starts: {msg}") from None
    if x.ndim == 1 and x.shape[0] == n:
        x = x[None]
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] != n:
        raise CliError(f"--x0-file {path}: starts have shape {x.shape}, expected (B, {n}): the {what} state is {n}-D")
    if not np.all(np.isfinite(x)):
        raise CliError(f"--x0-file {path}: the starts must be finite numbers")
    return x


def _add_problem_args(p: argparse.ArgumentParser, ic_range: bool = False) -> None:
    p.add_argument("scenario", help="scenario name, path/to/problem.yaml, or module:function")
    if ic_range:
        p.add_argument("--ic", default="0", metavar="K|A:B",
                       help="index of the seeded initial state (0-based), or a range A:B of them (starts A..B-1, "
                            "solved as one batch; JSON {\"results\": [...]})")
        p.add_argument("--x0-file", default=None, metavar="STARTS.npy|csv",
                       help="solve from each row of this file (one start per row), as one batch")
    else:
        p.add_argument("--ic", type=int, default=0, help="index of the seeded initial state (0-based)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial-state draw")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override tol, rho, max_iters, tracker_iters, horizon, x0, cost_form, goal, or a system parameter")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _print_summary(s: dict, file=sys.stdout) -> None:
    status = "converged" if s["converged"] else "NOT converged"
    lines = [
        f"{s['scenario']} [{s['method']}]: {status}",
        f"  ADMM iterations {s['admm_iterations']}, oracle calls {s['oracle_calls']}, rho {s['rho']:g}",
        f"  primal residual {s['primal_residual']:.3e}, dual residual {s['dual_residual']:.3e}",
        f"  cost {s['cost']:.6g}, terminal error {s['terminal_error']:.4f} -> {'success' if s['success'] else 'failure'}",
        f"  wall time {s['wall_time_s'] * 1e3:.1f} ms",
    ]
    for name, v in s.get("constraint_violation", {}).items():
        lines.append(f"  {name}: worst violation {v:+.2e} ({'ok' if v <= 1e-6 else 'VIOLATED'})")
    if "closed_loop" in s:
        cl = s["closed_loop"]
        fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
        lines.append("  closed loop: " + ", ".join(f"{k.replace('_', ' ')} {fmt(v)}" for k, v in cl.items()
                                               if not isinstance(v, (list, dict))))
    print("\n".join(lines), file=file)


def cmd_scenarios(args) -> int:
    from .scenarios import SCENARIOS

    width = max(map(len, SCENARIOS))
    for name, sc in SCENARIOS.items():
        print(f"{name:<{width}}  {sc.summary}")
    return EXIT_OK


def cmd_solve(args) -> int:
    from . import api

    ic = parse_ic(args.ic)
    overrides = parse_set(args.set)
    if isinstance(ic, range) or args.x0_file:
        return solve_many(args, ic, overrides)
    spec = api.resolve(args.scenario, ic=ic, seed=args.seed, overrides=overrides)
    result = api.solve(spec, args.method)
    return emit_summary(api.summary(spec, result), args.json)


def solve_many(args, ic, overrides: dict) -> int:
    """``--ic A:B`` or ``--x0-file``: every start in one batched solve; exit 0 when all converged."""
    import time

    import numpy as np

    from . import api, scenarios

    if args.x0_file and (isinstance(ic, range) or str(args.ic) != "0"):
        raise CliError("--x0-file and --ic exclude each other")
    if "x0" in overrides:
        raise CliError("--set x0 gives one start: use --x0-file for several")
    first = ic.start if isinstance(ic, range) else 0
    spec = api.resolve(args.scenario, ic=first, seed=args.seed, overrides=overrides)
    p = spec.problem
    if args.x0_file:
        x0s = load_starts(args.x0_file, p.n, p.name)
        labels = list(range(len(x0s)))
    elif args.scenario in scenarios.SCENARIOS:
        x0s = scenarios.initial_states(args.scenario, ic.stop, args.seed)[ic.start:]
        labels = list(ic)
    else:
        x0s = np.stack([api.resolve(args.scenario, ic=k, seed=args.seed, overrides=overrides).problem.x0 for k in ic])
        labels = list(ic)
    t0 = time.perf_counter()
    results = api.solve_batch(spec, x0s, args.method,
                              note=lambda msg: print(f"lca-ros: note: {msg}", file=sys.stderr))
    elapsed = time.perf_counter() - t0
    summaries = [api.summary(api.with_x0(spec, x0), r) for x0, r in zip(x0s, results)]
    if args.json:
        print(jsonsafe.dumps({"results": summaries}))
    else:
        _print_batch(summaries, labels, "start" if args.x0_file else "ic", elapsed)
    return EXIT_OK if all(s["converged"] for s in summaries) else EXIT_NOT_CONVERGED


def _print_batch(summaries: list[dict], labels: list[int], label: str, elapsed: float, file=sys.stdout) -> None:
    s0 = summaries[0]
    conv = sum(s["converged"] for s in summaries)
    succ = sum(s["success"] for s in summaries)
    lines = [f"{s0['scenario']} [{s0['method']}]: {len(summaries)} starts, {conv} converged, {succ} successes; "
             f"{elapsed:.2f} s ({1e3 * elapsed / len(summaries):.1f} ms per start)",
             f"  {label:>6} {'converged':>10} {'ADMM it':>8} {'oracle':>7} {'cost':>12} {'term. err':>10} {'success':>8}"]
    for k, s in zip(labels, summaries):
        lines.append(f"  {k:>6} {'yes' if s['converged'] else 'NO':>10} {s['admm_iterations']:>8} {s['oracle_calls']:>7}"
                     f" {s['cost']:>12.6g} {s['terminal_error']:>10.4f} {'yes' if s['success'] else 'no':>8}")
    print("\n".join(lines), file=file)


def emit_summary(s: dict, as_json: bool) -> int:
    """Print a solve summary (JSON or readable) and return its exit code (0 or 3)."""
    if as_json:
        print(jsonsafe.dumps(s))  # valid JSON: a non-finite value is null
    else:
        _print_summary(s)
    return EXIT_OK if s["converged"] else EXIT_NOT_CONVERGED


def cmd_bench(args) -> int:
    from .bench import main as bench_main

    return bench_main(args)


class ArgumentParser(argparse.ArgumentParser):
    """argparse, whose usage errors are one line on stderr (exit 2), as every other bad input."""

    def error(self, message: str):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="lca-ros", description="Optimal control as a layered control architecture (ADMM) on a ROS 2 node graph.")
    sub = parser.add_subparsers(dest="command", required=True)

    sub.add_parser("scenarios", help="list the built-in scenarios").set_defaults(func=cmd_scenarios)

    p = sub.add_parser("solve", help="solve one problem in-process (or a batch of starts: --ic A:B, --x0-file)")
    _add_problem_args(p, ic_range=True)
    p.add_argument("--method", default="admm", choices=["admm", "ilqr"])
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("bench", help="benchmark: medians and ratios side by side")
    p.add_argument("scenarios", nargs="*", help="scenarios (default: a representative set)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--ics", type=int, default=5, help="initial states per scenario")
    p.add_argument("--graph", action="store_true", help="also time the node graph against the in-process solve")
    p.add_argument("--batch", action="store_true",
                   help="instead: batched solves per second at batch 1, 20, 200, 1000 against one-by-one solves, memory per start")
    p.add_argument("--sizes", type=int, nargs="+", default=None, metavar="B", help="batch sizes for --batch")
    p.set_defaults(func=cmd_bench)

    _add_graph_commands(sub)
    return parser


def _add_graph_commands(sub) -> None:
    from .graph_cli import add_commands as add_graph
    from .sim_cli import add_commands as add_experiment

    add_graph(sub, _add_problem_args)
    add_experiment(sub)
    from .faults.report import add_command as add_faults

    add_faults(sub)


def main(argv: list[str] | None = None) -> int:
    from .api import InputError

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:  # ROS arguments go to the node, as in `ros2 run`
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i + 1:]
    args = parser.parse_args(argv)
    try:
        if ros_args:
            from .graph.node import parse_ros_args

            if args.command != "run":
                raise CliError("--ros-args is for `lca-ros run NODE ...`")
            try:
                args.ros_params = parse_ros_args(["--ros-args", *ros_args])
            except ValueError as e:
                raise CliError(f"--ros-args: {e}") from None
        else:
            args.ros_params = {}
        if getattr(args, "seed", 0) < 0:
            raise CliError(f"--seed must be >= 0, got {args.seed}")
        if args.command in GRAPH_COMMANDS:  # before any node (a DDS participant) exists
            from .graph.env import domain_id

            try:
                domain_id()
            except ValueError as e:
                raise CliError(str(e)) from None
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into `head`
        sys.stderr.close()
        return EXIT_OK
    except CliError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return e.code
    except InputError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except ValueError as e:
        from .core.planner import InfeasiblePlanError

        if isinstance(e, InfeasiblePlanError):
            print(f"lca-ros: error: infeasible planning problem: {e}", file=sys.stderr)
            return EXIT_INPUT
        print(f"lca-ros: error: ValueError: {e}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as e:  # noqa: BLE001 - the last resort: one line, exit 1
        print(f"lca-ros: error: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_ERROR


def _ros2_run(node: str) -> int:
    """``ros2 run lca_ros NODE ARGS...`` (the entry points of ament/lca_ros/setup.py) = ``lca-ros run NODE ARGS...``."""
    return main(["run", node, *sys.argv[1:]])


def ros2_run_planner() -> int:
    return _ros2_run("planner")


def ros2_run_tracker() -> int:
    return _ros2_run("tracker")


def ros2_run_dual() -> int:
    return _ros2_run("dual")


def ros2_run_plant() -> int:
    return _ros2_run("plant")


if __name__ == "__main__":
    sys.exit(main())
