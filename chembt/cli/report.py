"""``chembt report RUN_DIR [--out FILE]``: write a run record's report.html again.

RUN_DIR is one run record (summary.json, events.jsonl) or a folder of them (a campaign):
then each run gets its page and the folder one page over all its runs. The page is
self-contained (no network). Exit 0, 2 when the folder holds no record.
"""

from __future__ import annotations

from chembt.report import write_report


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "report",
        help="write report.html for a run record or a folder of run records",
        description="Write report.html (one self-contained page: outcome, results, steps, the tree with each node's "
        "status and time, a timeline, plots) for a run record, or for a folder of run records (a campaign). Exit 0, 2 bad input.",
    )
    parser.add_argument("path", metavar="RUN_DIR", help="a run record directory, or a directory of run records")
    parser.add_argument("--out", metavar="FILE", help="where the page goes (default: RUN_DIR/report.html)")
    parser.set_defaults(func=run)


def run(args) -> int:

    print(f"report: {write_report(args.path, args.out)}")
    return 0
