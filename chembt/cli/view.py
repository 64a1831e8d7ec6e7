"""``chembt view RUN_DIR [--port N] [--at S]``: replay a run record in the 3-D view (viser), with a time slider.

Serves on localhost until Ctrl-C: the arm, the bench, the vessels with their contents'
levels, the planned paths, the camera's frustum with its last image and the running skill,
as the record kept them. Exit 0 (stopped), 2 bad input (no such record, a record without
the 3-D state, a port in use).
"""

from __future__ import annotations

import sys


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "view",
        help="replay a run record in the browser's 3-D view",
        description="Replay a run record in a 3-D view served on localhost (open the printed address); "
        "a slider moves through the run. Ctrl-C stops it. Exit 0, 2 bad input.",
    )
    parser.add_argument("path", metavar="RUN_DIR", help="a run record directory (from chembt run)")
    parser.add_argument("--port", type=int, default=8080, metavar="N", help="the server's port (default 8080)")
    parser.add_argument("--at", type=float, metavar="S", help="open at this time of the run clock (default: its start)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from chembt.view.server import ReplayView

    view = ReplayView(args.path, port=args.port, at=args.at)
    print(f"view: {view.url} (Ctrl-C to stop)", file=sys.stderr, flush=True)
    try:
        view.serve()
    except KeyboardInterrupt:
        pass
    finally:
        view.stop()
    return 0
