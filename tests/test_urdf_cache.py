"""Generated URDFs know where they came from: a cache made from one environment's pybullet_data is
never used by another (its meshes' absolute paths point into the first one)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pybullet_data
import pytest
from lxml import etree

from chembt.robots import urdf

REAL_DATA = Path(pybullet_data.getDataPath())


def fake_data(root: Path) -> Path:
    """A pybullet_data folder as another virtual environment would have it: the same panda.urdf elsewhere."""
    (root / "franka_panda").mkdir(parents=True)
    shutil.copy(REAL_DATA / "franka_panda" / "panda.urdf", root / "franka_panda" / "panda.urdf")
    return root


def meshes(path: Path) -> set[str]:
    return {m.get("filename") for m in etree.parse(str(path)).getroot().iter("mesh")}


@pytest.fixture
def environments(tmp_path, monkeypatch):
    monkeypatch.setenv("CHEMBT_CACHE", str(tmp_path / "cache"))
    first, second = fake_data(tmp_path / "venv1" / "pybullet_data"), fake_data(tmp_path / "venv2" / "pybullet_data")

    def use(data: Path) -> None:
        monkeypatch.setattr(pybullet_data, "getDataPath", lambda: str(data))

    return first, second, use


def test_a_cache_generated_with_another_pybullet_data_is_not_reused(environments):
    first, second, use = environments
    use(first)
    from_first = urdf.generate_urdf("panda8")
    assert meshes(from_first) and all(m.startswith(str(first.resolve())) for m in meshes(from_first))
    use(second)
    from_second = urdf.generate_urdf("panda8")
    assert from_second != from_first
    assert all(m.startswith(str(second.resolve())) for m in meshes(from_second))  # never into the first venv
    shutil.rmtree(first)  # the first environment deleted: the second's file still stands on its own
    assert urdf.generate_urdf("panda8") == from_second


def test_the_same_sources_reuse_the_cached_file(environments):
    first, _, use = environments
    use(first)
    path = urdf.generate_urdf("panda7")
    stamp = path.stat().st_mtime_ns
    assert urdf.generate_urdf("panda7") == path and path.stat().st_mtime_ns == stamp
    assert urdf.generate_urdf("panda8") != path  # the robot's name is part of the key


def test_an_edited_source_makes_a_new_file(environments):
    first, _, use = environments
    use(first)
    before = urdf.generate_urdf("panda7")
    source = first / "franka_panda" / "panda.urdf"
    source.write_text(source.read_text().replace("<robot ", "<!-- edited -->\n<robot ", 1))
    assert urdf.generate_urdf("panda7") != before


def test_the_simulator_s_meshes_are_keyed_by_the_code_that_draws_them(tmp_path, monkeypatch):
    from chembt.sim import meshes

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    vessel, texture = meshes.open_vessel_obj(0.04, 0.1, 0.003), meshes.tag_texture_png(3)
    assert meshes.source_key() in vessel.name and meshes.source_key() in texture.name
    monkeypatch.setattr(meshes, "source_key", lambda: "edited0000")  # as after an edit of meshes.py or markers.py
    assert meshes.open_vessel_obj(0.04, 0.1, 0.003) != vessel and meshes.tag_texture_png(3) != texture
