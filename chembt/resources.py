"""Where the shipped data lives: domains/ and trees/, installed or in a checkout."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

_REPO_ROOT = Path(__file__).resolve().parent.parent


def data_dir(name: str) -> Path:
    """The folder ``domains`` or ``trees``, wherever the package was installed from."""
    local = _REPO_ROOT / name
    if local.is_dir():
        return local
    return Path(str(resources.files(f"chembt.data.{name}")))


def tree_file(relative: str) -> Path:
    """A file under trees/, e.g. ``labs/paper_lab.yaml`` or ``solubility_nacl.xdl``."""
    return data_dir("trees") / relative


def domain_file(relative: str) -> Path:
    """A file under domains/, e.g. ``chemlab/domain.pddl``."""
    return data_dir("domains") / relative


DEFAULT_LAB = "labs/paper_lab.yaml"
DEFAULT_EXPERIMENT = "solubility_nacl.xdl"
