"""``chembt validate EXP.xdl [--lab LAB.yaml]``: parse and check an experiment, run nothing.

Prints the procedure, one line a step with its normalised values (and, with a lab, what
the step maps to there), or every error as ``file:line:column: message`` on stderr.
Exit 0 valid, 2 invalid.
"""

from __future__ import annotations

import sys


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "validate",
        help="parse and check an experiment (and its fit to a lab) without running it",
        description="Parse an XDL experiment, print its steps with normalised values and, with --lab, "
        "what each step maps to in that lab; print every error as file:line: message. Exit 0 valid, 2 invalid.",
    )
    parser.add_argument("experiment", metavar="EXP.xdl", help="the XDL file to check")
    parser.add_argument("--lab", metavar="LAB.yaml", help="a lab layout to check the experiment against (e.g. trees/labs/paper_lab.yaml)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from chembt.errors import InputError
    from chembt.xdl import parse_file

    try:
        experiment = parse_file(args.experiment)
        lab = binding = None
        if args.lab:
            from chembt.world.binding import bind
            from chembt.world.layout import load_lab

            lab = load_lab(args.lab)
            binding = bind(experiment, lab)
    except InputError as exc:
        for diagnostic in exc.diagnostics:
            print(diagnostic, file=sys.stderr)
        count = len(exc.diagnostics)
        print(f"{count} error{'s' if count != 1 else ''}: not valid", file=sys.stderr)
        return 2

    total = sum(1 for _ in experiment.walk())
    version = f"XDL {experiment.version}, " if experiment.version else ""
    where = f" in lab {lab.name}" if lab else ""
    print(f"{experiment.path}: valid{where} ({version}{len(experiment.steps)} steps, {total} with nested steps)")
    width = max((len(str(step.line or "")) for step in experiment.walk()), default=1)
    for depth, step in experiment.outline():
        line = f"{step.line or '':>{width}}  {'  ' * depth}{step.describe()}"
        if binding is not None:
            mapped = binding.for_step(step).describe(lab)
            if mapped:
                line += f"  => {mapped}"
        print(line)
    return 0
