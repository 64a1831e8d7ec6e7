"""Skill discovery through the ``chembt.skills`` entry-point group.

Built-in skills (skills/) and third-party ones are found the same way: a package lists
``name = "module:Class"`` under ``[project.entry-points."chembt.skills"]``. One broken
plugin must not take the others down, so a plugin that fails to import, is not a Skill,
or clashes with a name already taken is recorded as a problem naming its package, and
discovery goes on. Plans name skills by skill name or by the PDDL action a skill
implements (``move`` is implemented by ``constrained_move``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import metadata

from chembt.bt.skill import Skill
from chembt.errors import InputError

GROUP = "chembt.skills"


@dataclass
class SkillEntry:
    name: str
    cls: type[Skill]
    package: str
    target: str  # "module:Class"


@dataclass
class Registry:
    """The skills found, and the problems met while finding them."""

    entries: dict[str, SkillEntry] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def add(self, cls: type, package: str = "", target: str = "", name: str | None = None) -> None:
        """Register ``cls``; a clash or a non-skill becomes a problem naming ``package``."""
        where = f"package {package or '?'} ({target or cls!r})"
        if not (isinstance(cls, type) and issubclass(cls, Skill)):
            self.problems.append(f"{where}: {name or target} is not a chembt.bt.skill.Skill subclass")
            return
        manifest = getattr(cls, "manifest", None)
        if manifest is None:
            self.problems.append(f"{where}: skill class has no manifest")
            return
        name = name or manifest.name
        if name != manifest.name:
            self.problems.append(f"{where}: entry point {name!r} does not match the manifest's name {manifest.name!r}")
            return
        if name in self.entries:
            other = self.entries[name]
            self.problems.append(
                f"{where}: skill name {name!r} clashes with the one from package {other.package} ({other.target}); "
                f"keeping {other.package}'s"
            )
            return
        cls.package = package
        self.entries[name] = SkillEntry(name, cls, package, target)

    def names(self) -> list[str]:
        return sorted(self.entries)

    def find(self, action_name: str) -> SkillEntry | None:
        """The skill that runs a plan action: by skill name, else by its PDDL action."""
        if action_name in self.entries:
            return self.entries[action_name]
        for entry in self.entries.values():
            if entry.cls.manifest.pddl_action == action_name:
                return entry
        return None

    def get(self, action_name: str, where: str | None = None) -> SkillEntry:
        entry = self.find(action_name)
        if entry is None:
            raise InputError(self.unknown_message(action_name, where))
        return entry

    def unknown_message(self, action_name: str, where: str | None = None) -> str:
        prefix = f"{where}: " if where else ""
        text = f"{prefix}no skill {action_name!r} (skills: {', '.join(self.names()) or 'none'})"
        failed = [p for p in self.problems if f"{action_name!r}" in p or f" {action_name} " in p]
        if failed:
            text += "; " + "; ".join(failed)
        return text


def discover(group: str = GROUP) -> Registry:
    """Load every skill registered under ``group``; problems are collected, never raised."""
    registry = Registry()
    for ep in sorted(metadata.entry_points(group=group), key=lambda e: (_package(e) != "chembt", _package(e), e.name)):
        package = _package(ep)
        try:
            cls = ep.load()
        except Exception as exc:  # any error in someone else's plugin
            registry.problems.append(
                f"package {package} ({ep.value}): skill {ep.name!r} failed to import: {type(exc).__name__}: {exc}"
            )
            continue
        registry.add(cls, package=package, target=ep.value, name=ep.name)
    return registry


def _package(ep) -> str:
    dist = getattr(ep, "dist", None)
    return dist.name if dist is not None else ep.value.split(":")[0].split(".")[0]
