"""Skills and the executive must never see the simulator's ground truth.

A controller that read chembt.sim (truth, physics, twins) would work only in simulation, so
no module under skills/ or chembt/bt may import chembt.sim or chembt.backends.sim at all:
they get a chembt.backends.base.Backend. Checked on the source (every import form).
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FORBIDDEN = ("chembt.sim", "chembt.backends.sim")
GUARDED = [ROOT / "skills", ROOT / "chembt" / "bt"]


def forbidden_imports(source: str, filename: str) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
            "import_module",
            "__import__",
        ):
            names = [arg.value for arg in node.args[:1] if isinstance(arg, ast.Constant) and isinstance(arg.value, str)]
        for name in names:
            if any(name == f or name.startswith(f + ".") for f in FORBIDDEN):
                found.append(f"{filename}:{node.lineno}: imports {name}")
    return found


def guarded_files():
    return [p for folder in GUARDED if folder.is_dir() for p in sorted(folder.rglob("*.py"))]


def test_no_skill_or_executive_module_imports_the_simulator():
    problems = []
    for path in guarded_files():
        problems += forbidden_imports(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))
    assert not problems, "ground truth reachable from controllers:\n" + "\n".join(problems)


@pytest.mark.parametrize(
    "source",
    [
        "import chembt.sim.truth",
        "from chembt.sim import SimBackend",
        "from chembt.sim.truth import SimTruth",
        "from chembt import sim",
        "import importlib\nimportlib.import_module('chembt.sim.truth')",
        "from chembt.backends.sim import SimBackend",
    ],
)
def test_the_check_catches_every_import_form(source):
    assert forbidden_imports(source, "x.py")


def test_the_check_lets_the_backend_interface_through():
    assert not forbidden_imports("from chembt.backends.base import Backend\nimport chembt.simulation_free", "x.py")
