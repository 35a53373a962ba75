"""What every command shares: exit codes, errors, ``--set`` parsing, the problem arguments, summaries.

Exit codes: 0 success (converged); 3 finished without converging (the JSON is still printed);
2 bad input or an infeasible problem (one line on stderr naming it); 1 anything else.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import yaml

from ..api import jsonsafe
from ..graph.topics import node_name

__all__ = ["GRAPH_COMMANDS", "add_problem_args", "ArgumentParser", "CliError", "emit_summary", "load_starts", "na",
           "new_bag_dir", "nonnegative_seconds", "parse_ic", "parse_set", "positive_count", "positive_seconds",
           "print_batch", "print_summary"]

EXIT_OK, EXIT_ERROR, EXIT_INPUT, EXIT_NOT_CONVERGED, EXIT_NON_FINITE = 0, 1, 2, 3, 4
#: the commands that create a ROS node (and so need a valid ROS_DOMAIN_ID)
GRAPH_COMMANDS = ("launch", "run", "manage", "graphs", "topic", "node", "param", "faults")


class CliError(Exception):
    def __init__(self, message: str, code: int = EXIT_INPUT):
        super().__init__(message)
        self.code = code


def parse_set(pairs: list[str] | None) -> dict:
    """``["tol=1e-3", "x0=[0, 1, 0]"]`` -> ``{"tol": 0.001, "x0": [0, 1, 0]}`` (YAML values)."""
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
            mark = getattr(e, "problem_mark", None)
            where = f" at column {mark.column + 1}" if mark is not None else ""
            why = getattr(e, "problem", None) or str(e).splitlines()[0]
            raise CliError(f"--set {key}: cannot parse value {value!r}: {why}{where}") from None
    return out


# ---- argparse types: a bad value is the parser's one-line error (exit 2), before anything runs ------
def _number(text: str, kind: type, ok, what: str):
    try:
        value = kind(text)
    except ValueError:
        value = None
    if value is None or (kind is float and not math.isfinite(value)) or not ok(value):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def positive_seconds(text: str) -> float:
    """A duration in seconds > 0 (``--timeout``, ``--duration``)."""
    return _number(text, float, lambda v: v > 0, "a finite number of seconds > 0")


def nonnegative_seconds(text: str) -> float:
    """A duration in seconds >= 0 (``--wait``)."""
    return _number(text, float, lambda v: v >= 0, "a finite number of seconds >= 0")


def positive_count(text: str) -> int:
    """An integer >= 1 (``--count``)."""
    return _number(text, int, lambda v: v >= 1, "an integer >= 1")


def new_bag_dir(text: str) -> str:
    """``--record DIR``: a bag directory to create, in a directory that exists (nothing is made
    for it but the bag itself)."""
    path = Path(text).expanduser()
    if path.exists():
        raise argparse.ArgumentTypeError(f"{text} already exists (a bag is written to a new directory)")
    if not path.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: its directory {str(path.parent)!r} does not exist")
    return text


class ArgumentParser(argparse.ArgumentParser):
    """argparse, whose usage errors are one line on stderr (exit 2), as every other bad input."""

    def error(self, message: str):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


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
        why = "empty" if a == b else "reversed"
        raise CliError(f"--ic {text}: the range is {why} (A:B takes starts A..B-1, A < B)")
    return range(a, b)


def load_starts(path: str, n: int, what: str):
    """The starts ``[B, n]`` of a ``.npy`` or ``.csv`` file (one start per row); CliError naming
    the problem (missing file, wrong dimension, not numbers) otherwise."""
    try:
        if path.endswith(".npy"):
            x = np.load(path, allow_pickle=False)
        elif path.endswith(".csv"):
            with warnings.catch_warnings():  # an empty file: said below, in one line
                warnings.simplefilter("ignore")
                x = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
        else:
            raise CliError(f"--x0-file {path}: expected a .npy or .csv file")
        x = np.asarray(x, dtype=float)
    except CliError:
        raise
    except (OSError, ValueError, TypeError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CliError(f"--x0-file {path}: cannot read the starts: {msg}") from None
    if x.size == 0:
        raise CliError(f"--x0-file {path}: no starts in the file")
    if x.ndim == 1 and x.shape[0] == n:
        x = x[None]
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] != n:
        raise CliError(f"--x0-file {path}: starts have shape {x.shape}, expected (B, {n}): the {what} state is {n}-D")
    if not np.all(np.isfinite(x)):
        raise CliError(f"--x0-file {path}: the starts must be finite numbers")
    return x


def add_problem_args(p: argparse.ArgumentParser, ic_range: bool = False) -> None:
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
                   help="override tol, rho, max_iters, tracker_iters, horizon, x0, cost_form, goal, or a system "
                        "parameter")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def na(v, spec: str = "") -> str:
    """A summary's number as printed: ``n/a`` where the method has no such quantity (None)."""
    return "n/a" if v is None else format(v, spec)


def print_summary(s: dict, file=sys.stdout) -> None:
    status = "converged" if s["converged"] else f"NOT converged ({s['stop_reason']})"
    lines = [
        f"{s['scenario']} [{s['method']}]: {status}",
        f"  ADMM iterations {na(s['admm_iterations'])}, oracle calls {s['oracle_calls']}, rho {na(s['rho'], 'g')}",
        f"  primal residual {na(s['primal_residual'], '.3e')}, dual residual {na(s['dual_residual'], '.3e')}",
        f"  cost {s['cost']:.6g}, terminal error {s['terminal_error']:.4f} -> "
        f"{'success' if s['success'] else 'failure'}",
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


def emit_summary(s: dict, as_json: bool) -> int:
    """Print a solve summary (JSON or readable) and return its exit code: 0 converged, 3 not, 4 when
    the answer or its closed loop went non-finite (then one line on stderr says where)."""
    if as_json:
        print(jsonsafe.dumps(s))  # valid JSON: a non-finite value is null
    else:
        print_summary(s)
    why = non_finite_line(s)
    if why is not None:
        print(f"lca-ros: error: {why}", file=sys.stderr)
        return EXIT_NON_FINITE
    return EXIT_OK if s["converged"] else EXIT_NOT_CONVERGED


def non_finite_line(s: dict) -> str | None:
    """One line naming where a summary's answer or closed loop went non-finite, or None."""
    cl = s.get("closed_loop") or {}
    if cl.get("stop_reason") == "non_finite":
        bad = cl.get("non_finite") or {}
        what = "state" if bad.get("input_finite", True) else "input"
        said = f"; MuJoCo: {bad['mujoco_warning']}" if bad.get("mujoco_warning") else ""
        return (f"the closed loop stopped at step {bad.get('step')}: the plant's {what} went non-finite (node "
                f"{bad.get('node', node_name('plant'))}{said}); last finite state {bad.get('last_finite_state')}")
    bad = s.get("non_finite")
    if bad is None:
        return None
    if bad["where"] == "solve":
        return f"the solve diverged: its iterates went non-finite by ADMM iteration {bad['iteration']}"
    return (f"the executed rollout of the answer went non-finite at step {bad['step']}; last finite state "
            f"{bad['last_finite_state']}")


def print_batch(summaries: list[dict], labels: list[int], label: str, elapsed: float, file=sys.stdout) -> None:
    """A batch of starts' summaries as the table ``solve --ic A:B`` prints."""
    s0 = summaries[0]
    conv = sum(s["converged"] for s in summaries)
    succ = sum(s["success"] for s in summaries)
    lines = [f"{s0['scenario']} [{s0['method']}]: {len(summaries)} starts, {conv} converged, {succ} successes; "
             f"{elapsed:.2f} s ({1e3 * elapsed / len(summaries):.1f} ms per start)",
             f"  {label:>6} {'converged':>10} {'ADMM it':>8} {'oracle':>7} {'cost':>12} {'term. err':>10} "
             f"{'success':>8}"]
    for k, s in zip(labels, summaries):
        lines.append(f"  {k:>6} {'yes' if s['converged'] else 'NO':>10} {na(s['admm_iterations']):>8} "
                     f"{s['oracle_calls']:>7}"
                     f" {s['cost']:>12.6g} {s['terminal_error']:>10.4f} {'yes' if s['success'] else 'no':>8}")
    print("\n".join(lines), file=file)
