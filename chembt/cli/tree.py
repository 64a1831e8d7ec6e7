"""``chembt tree [EXP.xdl|plan.json] [--format unicode|dot|btcpp-xml]``: the compiled behaviour tree.

Plans the experiment (or reads a plan JSON), compiles it exactly as ``chembt run`` would,
and prints the tree: as indented text, as Graphviz dot, or as BehaviorTree.CPP v4 XML
(with a TreeNodesModel of every skill's ports) for Groot. Nothing runs.
"""

from __future__ import annotations


def add_parser(subparsers) -> None:
    from chembt.cli.run import add_input_arguments

    parser = subparsers.add_parser(
        "tree",
        help="print the behaviour tree an experiment compiles to",
        description="Plan an experiment (or read a plan JSON) and print its compiled behaviour tree. "
        "Exit 0, 2 bad input, 3 no plan.",
    )
    add_input_arguments(parser)
    parser.add_argument("--format", choices=("unicode", "dot", "btcpp-xml"), default="unicode",
                        help="indented text (default), Graphviz dot, or BehaviorTree.CPP v4 XML")
    parser.add_argument("--out", metavar="FILE", help="write to FILE instead of standard output")
    parser.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from chembt.bt.compiler import compile_plan, to_btcpp_xml, to_dot, to_unicode
    from chembt.bt.skill import SkillContext
    from chembt.cli.run import load_inputs

    plan, lab, source = load_inputs(args)
    root = compile_plan(plan, SkillContext(lab=lab), source=source)
    tree_id = "".join(c if c.isalnum() or c in "_-" else "_" for c in (plan.experiment or "experiment"))
    text = {"unicode": lambda: to_unicode(root) + "\n", "dot": lambda: to_dot(root) + "\n",
            "btcpp-xml": lambda: to_btcpp_xml(root, tree_id=tree_id)}[args.format]()
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    else:
        print(text, end="")
    return 0
