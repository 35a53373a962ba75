"""``lca-ros faults [--trials N] [--kind K] [--json]``: the fault-injection report (:mod:`lca_ros.faults`)."""

from __future__ import annotations

from .common import CliError

__all__ = ["add_commands", "cmd_faults"]


def cmd_faults(args) -> int:
    """The ``faults`` command: 0 when every trial survived, 1 otherwise."""
    from ..faults.report import format_table, run_report  # noqa: PLC0415  (a command loads what it runs)
    from ..faults.trials import TRIAL_KINDS  # noqa: PLC0415  (a command loads what it runs)

    if args.trials < 1:
        raise CliError(f"--trials must be an integer >= 1, got {args.trials}")
    bad = [k for k in args.kind or [] if k not in TRIAL_KINDS]
    if bad:
        raise CliError(f"--kind {bad[0]!r}: expected one of {', '.join(TRIAL_KINDS)}")
    report = run_report(args.trials, kinds=args.kind or None, seed=args.seed, progress=not args.quiet,
                        log_root=args.log_dir)
    if args.json:
        from ..api import jsonsafe  # noqa: PLC0415  (a command loads what it runs)

        print(jsonsafe.dumps(report))
    else:
        print(format_table(report))
    return 0 if all(r["survived"] == r["trials"] for r in report["rows"]) else 1


def add_commands(sub) -> None:
    """``lca-ros faults`` on the CLI's subparsers."""
    p = sub.add_parser("faults", help="fault-injection report: node faults and hostile input on real node processes")
    p.add_argument("--trials", type=int, default=3, help="trials per kind (default 3)")
    p.add_argument("--kind", action="append", metavar="KIND",
                   help="only this trial kind (repeatable: kill, stop, kill-mpc, stop-mpc, kill-launcher, "
                        "input-layout, input-truncated, input-length, input-nonfinite, input-ids, input-goals, "
                        "input-goal_flood, input-request_flood); default all")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="the report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--log-dir", default=None, help="keep each trial's node logs here")
    p.set_defaults(func=cmd_faults)
