"""pytest plugin (entry point ``pytest11``): fixtures giving a skill a lab to run against.

``chembt_lab``, ``sim_backend``, ``skill_context`` and ``skill_runner`` are the fixtures
README documents for skill authors; ``chembt_registry`` and ``fake_backend`` are for tree
logic. The simulator is an optional extra: without it, ``sim_backend`` skips.
"""

from __future__ import annotations

import os

# sila2 (chembt.sila) needs protobuf's pure-Python implementation, chosen before protobuf is first imported;
# Ray imports protobuf when test_campaign_* are collected, and sila2 imported after it fails (upb: "duplicate
# file name SiLAFramework.proto"). Set here, before any test module is collected.
os.environ.setdefault("PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION", "python")

from pathlib import Path

import pytest

from chembt.bt.registry import discover
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.resources import DEFAULT_LAB, tree_file
from chembt.robots import load_robot
from chembt.testing.fakes import FakeBackend, ScriptedSkill
from chembt.testing.runner import run_skill
from chembt.world.layout import load_lab


def pytest_configure(config) -> None:
    config.addinivalue_line(
        "markers", "chembt_lab(path): the lab layout (under trees/ or a path) the chembt fixtures build"
    )
    config.addinivalue_line("markers", "chembt_seed(n): the seed of the simulated lab the chembt fixtures build")


def _marker_arg(request, name: str, default):
    marker = request.node.get_closest_marker(name)
    return marker.args[0] if marker is not None and marker.args else default


@pytest.fixture
def chembt_lab(request):
    """The lab layout (default: trees/labs/paper_lab.yaml)."""
    path = _marker_arg(request, "chembt_lab", DEFAULT_LAB)
    candidate = Path(path)
    return load_lab(candidate if candidate.is_file() else tree_file(path))


@pytest.fixture
def sim_backend(request, chembt_lab):
    """The simulated lab (pybullet world, emulated devices, rendered camera) with its clock."""
    try:
        from chembt.sim import SimBackend  # an optional extra (pybullet): imported only where it is wanted
    except ImportError as exc:
        pytest.skip(f"chembt.sim is not available: {exc}")
    backend = SimBackend(chembt_lab, seed=int(_marker_arg(request, "chembt_seed", 0)))
    yield backend
    backend.close()


@pytest.fixture
def chembt_registry():
    """The discovered skills plus the ScriptedSkill test double (``scripted``)."""
    registry = discover()
    registry.add(ScriptedSkill, package="chembt.testing")
    return registry


@pytest.fixture
def fake_backend():
    """An in-memory backend for tree-logic tests (no physics); see chembt.testing.fakes."""
    return FakeBackend()


@pytest.fixture
def skill_context(sim_backend, chembt_lab):
    """A SkillContext on the simulated lab: backend, lab, robot model (no planner, no perception)."""
    clear_blackboard()
    robot_name = getattr(getattr(chembt_lab, "robot", None), "model", "panda7")
    return SkillContext(backend=sim_backend, robot=load_robot(robot_name), lab=chembt_lab)


@pytest.fixture
def skill_runner(skill_context, tmp_path):
    """``skill_runner(name_or_class, args, max_sim_time_s=600, trajectory=None) -> SkillRun``."""
    count = {"n": 0}

    def run(skill, args=None, max_sim_time_s: float = 600.0, trajectory=None, context=None):
        count["n"] += 1
        return run_skill(
            context or skill_context,
            skill,
            args,
            record_dir=tmp_path / f"record{count['n']}",
            max_sim_time_s=max_sim_time_s,
            trajectory=trajectory,
        )

    return run
