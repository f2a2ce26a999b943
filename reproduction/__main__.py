"""The reproduction campaigns' command line, run from the repository root (not part of the wheel):

    python -m reproduction run NAME [NAME ...] [--jobs N] [--address ADDR] [--only GLOB] [--limit N]
                               [--resume-every SECONDS] [--time-limit MINUTES]
    python -m reproduction status NAME
    python -m reproduction report
    python -m reproduction baselines [NAME ...] [--episodes N]

Errors print one line and exit with status 2, as ``damarl`` does.
"""

from __future__ import annotations

import argparse
import math
import sys

from reproduction import baselines, report, scheduler, status
from reproduction.training import RESUME_EVERY_S
from reproduction.trials import CAMPAIGNS
from rllib_damarl.cli import EXIT_USAGE, CLIError


def cmd_run(args) -> int:
    for name in args.names:
        if name not in CAMPAIGNS:
            raise CLIError(f"unknown campaign {name!r}; choose from {sorted(CAMPAIGNS)}")
    if args.jobs is not None and args.jobs < 1:
        raise CLIError(f"--jobs must be >= 1, got {args.jobs}")
    if args.limit is not None and args.limit < 1:
        raise CLIError(f"--limit must be >= 1 trials, got {args.limit}")
    if not (math.isfinite(args.resume_every) and args.resume_every >= 0):  # nan passes a bare >= 0 check
        raise CLIError(f"--resume-every must be >= 0 seconds (0: no resume points), got {args.resume_every}")
    if args.time_limit is not None and not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise CLIError(f"--time-limit must be > 0 minutes, got {args.time_limit}")
    if args.time_limit is not None and args.address:
        raise CLIError("--time-limit is for local runs (a cluster's trials restart from scratch)")
    try:
        failed = scheduler.run_campaigns(
            args.names,
            jobs=args.jobs,
            address=args.address,
            only=args.only,
            limit=args.limit,
            resume_every_s=args.resume_every or None,
            time_limit_s=None if args.time_limit is None else 60 * args.time_limit,
        )
    except (FileNotFoundError, KeyError) as e:
        raise CLIError(str(e)) from None
    return 1 if failed else 0


def cmd_status(args) -> int:
    if args.name not in CAMPAIGNS:
        raise CLIError(f"unknown campaign {args.name!r}; choose from {sorted(CAMPAIGNS)}")
    st = status.status(args.name)
    print(
        f"campaign {args.name}: {st['finished']} finished, {st['running']} running, {st['pending']} pending"
        + (f" ({st['resumable']} of them from a resume point)" if st["resumable"] else "")
        + (f"; {st['mean_trial_wall_s'] / 60:.0f} min per trial on average" if st["mean_trial_wall_s"] else "")
        + (
            f"; about {st['remaining_trial_s'] / 3600:.1f} trial-hours left (divide by --jobs)"
            if st["remaining_trial_s"]
            else ""
        )
    )
    for cell, c in st["cells"].items():
        print(
            f"  {cell}: {c['finished']} finished, {c['running']} running, {c['pending']} pending"
            + (f" ({c['resumable']} from a resume point)" if c["resumable"] else "")
        )
    return 0


def cmd_baselines(args) -> int:
    for name in args.names:
        if name not in CAMPAIGNS:
            raise CLIError(f"unknown campaign {name!r}; choose from {sorted(CAMPAIGNS)}")
    if args.episodes < 1:
        raise CLIError(f"--episodes must be >= 1, got {args.episodes}")
    print(f"written: {baselines.write_baselines(args.names or list(CAMPAIGNS), episodes=args.episodes)}")
    return 0


def cmd_report(args) -> int:
    print(f"written: {report.report()}")
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m reproduction",
        description="the paper's experiments as resumable campaigns (fig4, fig5, table2, intersection, delay-models)",
    )
    sub = p.add_subparsers(dest="command", required=True)
    cr = sub.add_parser(
        "run", help="run every unfinished trial of a campaign (resumable); of several, one campaign after another"
    )
    cr.add_argument("names", nargs="+", metavar="NAME")
    cr.add_argument("--jobs", type=int, default=None, help="trials at a time (default: the CPU count)")
    cr.add_argument("--address", default=None, help="run on this Ray cluster (e.g. auto) instead of locally")
    cr.add_argument("--only", default=None, metavar="GLOB", help="only trials whose name matches, e.g. 'navigation-*'")
    cr.add_argument("--limit", type=int, default=None, help="start at most this many trials (of each campaign)")
    cr.add_argument(
        "--resume-every",
        type=float,
        default=RESUME_EVERY_S,
        metavar="SECONDS",
        help=f"a local trial saves a resume point this often (default {RESUME_EVERY_S:g}; 0: never); a stopped run's "
        "next run continues its trials from there, bit for bit",
    )
    cr.add_argument(
        "--time-limit",
        type=float,
        default=None,
        metavar="MINUTES",
        help="start no trial that would end later than this (by the wall times of finished ones); then "
        "stop the running ones at their resume points; with several campaigns, for all of them",
    )
    cr.set_defaults(func=cmd_run)
    cs = sub.add_parser("status", help="finished, running and pending trials of a campaign")
    cs.add_argument("name")
    cs.set_defaults(func=cmd_status)
    rp = sub.add_parser("report", help="regenerate docs/reproduction.md from the finished trials")
    rp.set_defaults(func=cmd_report)
    bl = sub.add_parser("baselines", help="play the random policy in every trial's world (for normalized scores)")
    bl.add_argument("names", nargs="*", metavar="NAME", help="campaigns (default: all)")
    bl.add_argument("--episodes", type=int, default=baselines.EPISODES)
    bl.set_defaults(func=cmd_baselines)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except CLIError as e:
        print(f"python -m reproduction {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
