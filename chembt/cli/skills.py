"""``chembt skills list``: every discovered skill plugin, its package and its manifest summary.

Plugins that failed to load (an import error, a name clash, not a Skill) are listed
after the table, each naming its package; the others are listed as usual. ``chembt skills
show NAME`` prints one skill's whole manifest.
"""

from __future__ import annotations

import json
import sys

from rich.console import Console
from rich.table import Table

from chembt.bt.registry import discover


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "skills",
        help="list the skill plugins found (entry points chembt.skills)",
        description="List the skill plugins registered under the chembt.skills entry points.",
    )
    sub = parser.add_subparsers(dest="skills_command", metavar="ACTION")
    listing = sub.add_parser("list", help="every skill with its package and manifest summary")
    listing.add_argument("--json", action="store_true", help="as JSON")
    listing.set_defaults(func=run_list)
    show = sub.add_parser("show", help="one skill's manifest")
    show.add_argument("name")
    show.set_defaults(func=run_show)
    parser.set_defaults(func=run_list, json=False)


def run_list(args) -> int:

    registry = discover()
    if args.json:
        data = {"skills": [_as_dict(e) for e in registry.entries.values()], "problems": registry.problems}
        print(json.dumps(data, indent=2, ensure_ascii=False))
        return 0
    table = Table(title=f"{len(registry.entries)} skills (entry points chembt.skills)")
    for column in ("skill", "package", "PDDL action", "requires", "parameters", "description"):
        table.add_column(column, overflow="fold")
    for name in registry.names():
        entry = registry.entries[name]
        m = entry.cls.manifest
        params = ", ".join(f"{k} ({p.kind}{', ' + p.unit if p.unit else ''})" for k, p in m.parameters.items())
        table.add_row(name, entry.package, m.pddl_action or "", ", ".join(m.requires), params, m.description)
    console = Console(width=None if sys.stdout.isatty() else 160)
    console.print(table)
    for problem in registry.problems:
        print(f"problem: {problem}", file=sys.stderr)
    return 0


def run_show(args) -> int:

    registry = discover()
    entry = registry.get(args.name)
    print(json.dumps(_as_dict(entry), indent=2, ensure_ascii=False))
    return 0


def _as_dict(entry) -> dict:
    m = entry.cls.manifest
    return {
        "name": m.name,
        "package": entry.package,
        "target": entry.target,
        "description": m.description,
        "pddl_action": m.pddl_action,
        "requires": list(m.requires),
        "reads": [p.key for p in m.inputs.values()],
        "writes": [p.key for p in m.outputs.values()],
        "inputs": {k: {"key": p.key, "type": p.type_name(), "doc": p.doc} for k, p in m.inputs.items()},
        "outputs": {k: {"key": p.key, "type": p.type_name(), "doc": p.doc} for k, p in m.outputs.items()},
        "parameters": {
            k: {
                "kind": p.kind,
                "unit": p.unit,
                "default": None if p.required else _plain(p.default),
                "required": p.required,
                "minimum": p.minimum,
                "maximum": p.maximum,
                "doc": p.doc,
            }
            for k, p in m.parameters.items()
        },
    }


def _plain(value):
    return value if isinstance(value, (str, int, float, bool, type(None))) else str(value)
