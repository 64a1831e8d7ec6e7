"""``chembt tree [EXP.xdl|plan.json|TREE.xml] [--format unicode|dot|btcpp-xml]``: the compiled behaviour tree.

Plans the experiment (or reads a plan JSON), compiles it exactly as ``chembt run`` would,
and prints the tree: as indented text, as Graphviz dot, or as BehaviorTree.CPP v4 XML
(with a TreeNodesModel of every skill's ports) for Groot. A BT.CPP tree file is loaded
(every problem at file:line, exit 2) and printed the same ways. Nothing runs.
"""

from __future__ import annotations

from pathlib import Path

from chembt.bt.btcpp import is_btcpp, load_tree
from chembt.bt.compiler import compile_plan, to_btcpp_xml, to_dot, to_unicode
from chembt.bt.skill import SkillContext
from chembt.cli.run import add_input_arguments, load_inputs, resolve_lab_path
from chembt.world.layout import load_lab


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "tree",
        help="print the behaviour tree an experiment compiles to",
        description="Plan an experiment (or read a plan JSON, or load a BT.CPP tree) and print its behaviour tree. "
        "Exit 0, 2 bad input, 3 no plan.",
    )
    add_input_arguments(parser)
    parser.add_argument(
        "--format",
        choices=("unicode", "dot", "btcpp-xml"),
        default="unicode",
        help="indented text (default), Graphviz dot, or BehaviorTree.CPP v4 XML",
    )
    parser.add_argument("--out", metavar="FILE", help="write to FILE instead of standard output")
    parser.set_defaults(func=run)


def run(args) -> int:
    if args.experiment and is_btcpp(args.experiment):
        loaded = load_tree(args.experiment, SkillContext(lab=load_lab(resolve_lab_path(args.lab))))
        root, name = loaded.root, loaded.tree_id
    else:
        plan, lab, source = load_inputs(args)
        root, name = compile_plan(plan, SkillContext(lab=lab), source=source), plan.experiment or "experiment"
    tree_id = "".join(c if c.isalnum() or c in "_-" else "_" for c in name)
    text = {
        "unicode": lambda: to_unicode(root) + "\n",
        "dot": lambda: to_dot(root) + "\n",
        "btcpp-xml": lambda: to_btcpp_xml(root, tree_id=tree_id),
    }[args.format]()
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    else:
        print(text, end="")
    return 0
