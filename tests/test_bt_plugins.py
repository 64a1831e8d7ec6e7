"""A third-party skill package (tests/plugins/chembt-demo-skills) is installed and its skill runs in a tree.

The package is installed the way an installer lays it out: its code and a ``.dist-info``
with METADATA and entry_points.txt written from its own pyproject.toml, into a fresh
folder put on the path of a new process (no network, no build backend needed).
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

PLUGIN = Path(__file__).parent / "plugins" / "chembt-demo-skills"


def install(target: Path) -> dict:
    """Lay out the plugin as installed in ``target``; returns its [project] table."""
    project = tomllib.loads((PLUGIN / "pyproject.toml").read_text())["project"]
    shutil.copytree(PLUGIN / "chembt_demo_skills", target / "chembt_demo_skills")
    dist = target / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    lines = []
    for group, entries in project["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{name} = {value}" for name, value in entries.items()]
    (dist / "entry_points.txt").write_text("\n".join(lines) + "\n")
    return project


def chembt(args, target: Path, cwd: Path, timeout=240):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run(
        [sys.executable, "-m", "chembt", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


def install_broken(target: Path) -> None:
    """A second plugin whose module does not import (a missing dependency)."""
    (target / "broken_lab_skills.py").write_text("import a_module_nobody_has\n")
    dist = target / "broken_lab_skills-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-lab-skills\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[chembt.skills]\nshake = broken_lab_skills:Shake\n")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    install(target)
    install_broken(target)
    return target


def test_the_plugin_is_listed_with_its_package(installed, tmp_path):
    done = chembt(["skills", "list", "--json"], installed, tmp_path)
    assert done.returncode == 0, done.stderr
    skills = {s["name"]: s for s in json.loads(done.stdout)["skills"]}
    assert skills["weigh_sample"]["package"] == "chembt-demo-skills"
    assert skills["weigh_sample"]["requires"] == ["balance"]
    assert skills["weigh_sample"]["outputs"]["sample_g"] == {
        "key": "/results/sample_g",
        "type": "float",
        "doc": "the mean of the stable readings (g)",
    }
    assert skills["let_stand"]["pddl_action"] == "let_stand"  # a PDDL action the plugin brings (test_bt_plugin_pddl)
    assert {"pick", "place", "wait"} <= set(skills)  # the built-ins still load beside it
    done = chembt(["skills", "list"], installed, tmp_path)
    assert done.returncode == 0 and "weigh_sample" in done.stdout
    assert "package broken-lab-skills" in done.stderr and "a_module_nobody_has" in done.stderr


def test_a_tree_using_the_plugin_runs_on_the_simulated_lab(installed, tmp_path):
    plan = {
        "experiment": "weigh with a plugin",
        "lab": "paper_lab",
        "robot": "panda8",
        "seed": 3,
        "goals": [
            {
                "step": 0,
                "description": "zero the balance",
                "items": [{"type": "action", "name": "tare", "args": {"device": "balance"}}],
            },
            {
                "step": 1,
                "description": "weigh",
                "items": [{"type": "action", "name": "weigh_sample", "args": {"readings": 4}}],
            },
        ],
    }
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    done = chembt(["run", "plan.json", "--seed", "3", "--record", "rec"], installed, tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "warning: package broken-lab-skills" in done.stderr  # named, and the run went on
    summary = json.loads((tmp_path / "rec" / "summary.json").read_text())
    assert summary["outcome"] == "done"
    assert summary["results"]["sample_g"] == pytest.approx(0.0, abs=0.05)  # tared just before
    events = [json.loads(line) for line in (tmp_path / "rec" / "events.jsonl").read_text().splitlines()]
    assert any(e.get("skill") == "weigh_sample" and e["kind"] == "status" and e["status"] == "SUCCESS" for e in events)


def test_without_the_plugin_the_plan_is_refused_naming_the_skill(tmp_path):
    plan = {
        "experiment": "x",
        "lab": "paper_lab",
        "robot": "panda8",
        "goals": [
            {"step": 0, "description": "weigh", "items": [{"type": "action", "name": "weigh_sample", "args": {}}]}
        ],
    }
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    done = chembt(["tree", "plan.json"], tmp_path / "nowhere", tmp_path)
    assert done.returncode == 2 and "no skill 'weigh_sample'" in done.stderr and "Traceback" not in done.stderr
