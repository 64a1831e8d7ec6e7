"""``chembt campaign CAMPAIGN.yaml [--workers N] [--address ADDR] [--out DIR]`` and ``chembt campaign status DIR``.

Runs a campaign's grid of runs on Ray (a local Ray with N workers by default, or the
cluster at ADDR), each run a ``chembt run`` in its own process under the campaign's
wall-clock limit; results go to DIR (default campaigns/<name>/) as the runs finish. The
same command again runs only what is missing. Exit 0 every run ok, 1 some failed (or
pending after Ctrl-C), 2 bad input.

``python -m chembt.cli.campaign run EXP [chembt run's options] --fault KIND --fault-device D
--fault-at S`` is one faulted run of a campaign (:mod:`chembt.campaign.faultrun`): what a
campaign's worker starts for a run with a fault.
"""

from __future__ import annotations

import argparse
import sys

import chembt.cli.run as run_command
from chembt.campaign.driver import default_out, print_status, run_campaign
from chembt.campaign.faultrun import faulted_backend, note_fault, record_dir_of
from chembt.campaign.spec import FAULT_KINDS, load_campaign
from chembt.cli import main as chembt_main
from chembt.errors import InputError


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "campaign",
        help="run a grid of experiments on Ray (resumable); 'campaign status DIR' shows its progress",
        description="Run a campaign (a YAML grid of experiments, labs, robots, seeds and XDL parameters) on Ray, "
        "or show a campaign folder's status with 'chembt campaign status DIR'. "
        "Exit 0 all ok, 1 some failed or pending, 2 bad input.",
    )
    parser.add_argument("target", metavar="CAMPAIGN.yaml | status", help="the campaign file, or 'status'")
    parser.add_argument("directory", nargs="?", metavar="DIR", help="status: the campaign's folder")
    parser.add_argument("--workers", type=int, metavar="N", help="local Ray: runs at once (default: the CPUs)")
    parser.add_argument(
        "--address", metavar="ADDR", help="an existing Ray cluster (ray start --head prints it), e.g. auto"
    )
    parser.add_argument("--out", metavar="DIR", help="where results go (default: campaigns/<name>/)")
    parser.add_argument(
        "--retry-failed", action="store_true", help="run the failed runs again too, not only the missing ones"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    if args.target == "status":
        if not args.directory:
            raise InputError("campaign status: give the campaign's folder (campaign status DIR)")
        return print_status(args.directory)
    if args.directory:
        raise InputError(f"campaign: unexpected argument {args.directory!r} (did you mean --out {args.directory}?)")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: at least 1, got {args.workers}")
    if args.workers is not None and args.address:
        raise InputError("--workers is for a local Ray; a cluster at --address has its own workers")
    spec = load_campaign(args.target)
    try:
        outcome = run_campaign(
            spec, out=args.out, workers=args.workers, address=args.address, retry_failed=args.retry_failed
        )
    except KeyboardInterrupt:  # the runs in flight were halted safely; what finished is in the store
        out = args.out or default_out(spec)
        print(
            f"chembt campaign: interrupted; the same command runs what is missing (chembt campaign status {out})",
            file=sys.stderr,
        )
        return 1
    return outcome.exit_code


def faulted_run(argv: list[str] | None = None) -> int:
    """``chembt run`` (its options in ``argv``) with one device fault; the fault and the safety checks into summary.json."""

    parser = argparse.ArgumentParser(prog="python -m chembt.cli.campaign", description="one faulted campaign run")
    parser.add_argument("--fault", choices=FAULT_KINDS, required=True)
    parser.add_argument("--fault-device", required=True, metavar="ID")
    parser.add_argument("--fault-at", type=float, required=True, metavar="S", help="from this time on the run's clock")
    ns, rest = parser.parse_known_args(argv)
    made = []

    def make_backend(args, lab, robot_name):
        if args.backend != "sim" or ns.fault_device not in lab.devices:
            raise InputError(f"--fault-device {ns.fault_device}: the simulated lab has no such device")
        made.append(faulted_backend(ns.fault, ns.fault_device, ns.fault_at, lab, robot_name, args.seed, args.gui))
        return made[-1]

    run_command.make_backend = make_backend  # this process runs one faulted chembt run and nothing else
    code = chembt_main(rest)
    record = record_dir_of(rest)
    if made and record is not None:
        note_fault(record, made[0], ns)
    return code


if __name__ == "__main__":  # pragma: no cover - started by chembt.campaign.runs for a faulted run
    sys.exit(faulted_run())
