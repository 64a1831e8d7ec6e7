"""Skill discovery: built-ins by entry point; a broken or clashing plugin is named, the rest load."""

import sys
import textwrap

import pytest

from chembt.bt.registry import Registry, discover
from chembt.bt.skill import Skill
from chembt.errors import InputError

BUILT_INS = {"constrained_move", "pick", "place", "stir", "heat", "wait", "tare"}


def test_built_in_skills_are_discovered_with_their_package():
    registry = discover()
    assert BUILT_INS <= set(registry.names())
    assert registry.entries["wait"].package == "chembt"
    assert registry.find("move").name == "constrained_move"  # by PDDL action


def _fake_distribution(tmp_path, name, entry_points: str, module: str | None = None, code: str = ""):
    dist = tmp_path / f"{name}-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[chembt.skills]\n" + textwrap.dedent(entry_points))
    if module:
        (tmp_path / f"{module}.py").write_text(textwrap.dedent(code))


@pytest.fixture
def on_path(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for mod in [m for m in sys.modules if m.startswith("broken_plugin") or m.startswith("clash_plugin")]:
        del sys.modules[mod]


def test_a_plugin_that_fails_to_import_is_named_and_others_still_load(on_path):
    _fake_distribution(
        on_path, "broken-skills", "explode = broken_plugin:Explode\n", "broken_plugin", "raise RuntimeError('kaboom')\n"
    )
    registry = discover()
    assert BUILT_INS <= set(registry.names())
    assert "explode" not in registry.names()
    (problem,) = [p for p in registry.problems if "explode" in p]
    assert "package broken-skills" in problem and "kaboom" in problem
    with pytest.raises(InputError, match="failed to import"):
        registry.get("explode")


def test_a_name_clash_is_named_and_the_built_in_kept(on_path):
    code = """
        from chembt.bt.skill import Skill, SkillManifest
        class Wait(Skill):
            manifest = SkillManifest("wait", "an impostor")
        class NotASkill:
            pass
    """
    _fake_distribution(
        on_path, "clash-skills", "wait = clash_plugin:Wait\nodd = clash_plugin:NotASkill\n", "clash_plugin", code
    )
    registry = discover()
    assert registry.entries["wait"].package == "chembt"
    assert any("clash-skills" in p and "clashes" in p for p in registry.problems)
    assert any("clash-skills" in p and "not a chembt.bt.skill.Skill" in p for p in registry.problems)
    assert BUILT_INS <= set(registry.names())


def test_unknown_skill_lists_the_known_ones():
    registry = Registry()
    with pytest.raises(InputError, match=r"no skill 'fly' \(skills: none\)"):
        registry.get("fly")


def test_entry_point_name_must_match_the_manifest():
    from chembt.bt.skill import SkillManifest

    class Mislabelled(Skill):
        manifest = SkillManifest("right", "x")

    registry = Registry()
    registry.add(Mislabelled, package="pkg", name="wrong")
    assert "wrong" not in registry.entries and "does not match" in registry.problems[0]
