"""What ``chembt run`` adds for looking at a run: the record's 3-D state, the optional browser view, report.html."""

from __future__ import annotations

import sys

from chembt.bt.live import ViewGroup, make_view
from chembt.report import write_report
from chembt.view.state import StateSampler


def run_views(args, root, record, backend, robot, lab, robot_name: str):
    """The terminal view (``--live`` or plain lines), the record's 3-D state sampler, and with
    ``--view`` the live browser view (viser imported only then), as one view for the executive."""
    browser = None
    if getattr(args, "view", False):
        from chembt.view.server import LiveBrowserView

        browser = LiveBrowserView(record, robot_name, port=args.port)
        print(f"view: {browser.url}", file=sys.stderr, flush=True)
    return ViewGroup(
        make_view(root, live=args.live, stream=sys.stdout),
        StateSampler(record, backend, robot, lab, robot_name),
        browser,
    )


def write_report_of(record_dir) -> None:
    """report.html into the record; a report that fails is a warning, never a lost run."""

    if record_dir is None:
        return
    try:
        write_report(record_dir)
    except Exception as exc:  # the record itself is complete
        print(f"warning: report.html not written: {type(exc).__name__}: {exc}", file=sys.stderr)
