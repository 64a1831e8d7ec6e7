"""The ``chembt`` command line: one module per subcommand, dispatched from here.

Each subcommand module ``chembt.cli.<name>`` defines ``add_parser(subparsers)``, which
adds its parser and sets ``func`` to a function ``(args) -> int``. Modules import what they
need at their top; a command line that names its subcommand imports only that module (so
``chembt devices probe`` does not pay for the planner and the simulator), ``chembt --help``
imports them all to list them.

Exit codes: 0 done, 2 bad input, 3 no plan, 4 aborted safely. A ChembtError prints its
message (never a traceback); anything else is a bug and says so.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from chembt import __version__
from chembt.errors import ChembtError

SUBCOMMANDS = ("validate", "plan", "tree", "run", "skills", "emulate", "devices", "report", "view", "campaign", "sila")


class _Parser(argparse.ArgumentParser):
    """argparse exits with 2 on bad arguments, as the contract wants; keep it."""


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv`` naming a subcommand, only that subcommand's module is imported."""
    parser = _Parser(prog="chembt", description="Chemistry experiments on a robot arm, from XDL.")
    parser.add_argument("--version", action="version", version=f"chembt {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    first = next((word for word in argv or [] if not word.startswith("-")), None)  # options first: --debug
    if first not in SUBCOMMANDS:
        # listing every subcommand imports both Ray's (campaign) and sila2's (sila) protobuf users; sila2 needs
        # the pure-Python implementation, chosen at protobuf's first import, so choose it before Ray imports it
        os.environ.setdefault("PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION", "python")
    for name in [first] if first in SUBCOMMANDS else SUBCOMMANDS:
        try:
            module = importlib.import_module(f"chembt.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"chembt.cli.{name}":
                continue  # subcommand not built yet
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except ChembtError as exc:
        print(f"chembt {args.command}: error: {exc}" if "\n" not in str(exc) else str(exc), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("chembt: interrupted", file=sys.stderr)
        return 4
    except BrokenPipeError:
        return 0
    except Exception as exc:  # a bug, not the user's fault
        if args.debug:
            raise
        print(
            f"chembt {args.command}: internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return 1


def console_main() -> None:
    """The ``chembt`` console script: main(), then exit without interpreter teardown.

    OMPL's nanobind bindings report "leaked instances" while the interpreter tears its
    modules down; that is noise to a user. Everything chembt writes is flushed and closed
    by then, so we leave with os._exit and the exit code.
    """

    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    console_main()
