"""Lab layouts: the paper's bench loads, and every kind of bad layout names its key path."""

import textwrap

import numpy as np
import pytest

from chembt.errors import InputError
from chembt.resources import tree_file
from chembt.world.layout import load_lab


def test_paper_lab_loads_with_poses_on_supports():
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    assert lab.robot.model == "panda8"
    dish = lab.vessels["dish"]
    hotplate = lab.devices["hotplate"]
    assert dish.support == "hotplate"
    np.testing.assert_allclose(dish.pose[:3, 3], hotplate.top_center())
    assert lab.vessels["water_beaker"].contents.liquids == {"water": 150.0}
    assert lab.reagents["sodium chloride"] == "nacl_beaker"
    assert set(lab.devices["hotplate"].roles) == {"hotplate", "stirrer", "scale"}
    assert lab.camera.K[0, 0] > 500


def _load(tmp_path, text):
    path = tmp_path / "lab.yaml"
    path.write_text(textwrap.dedent(text))
    return load_lab(path)


BASE = """
name: t
robot: {model: panda7}
devices:
  - {id: plate, model: ika_ret_control_visc, pose: {xy: [0.5, 0]}, size: [0.2, 0.2, 0.1]}
vessels:
  - id: b
    kind: beaker
    radius: 30 mm
    height: 90 mm
    capacity: %s
    pose: {xy: [0.4, 0.1]}
    contents: {water: %s}
reagents: {water: b}
"""


def test_bad_capacity_names_key_path_and_line(tmp_path):
    with pytest.raises(InputError) as err:
        _load(tmp_path, BASE % ("lots", "10 mL"))
    text = str(err.value)
    assert "vessels[0].capacity: expected a volume such as" in text
    assert "lab.yaml:11:" in text


def test_overfull_vessel_and_negative_amounts_are_errors(tmp_path):
    with pytest.raises(InputError, match=r"300 mL of liquid is more than the capacity 250 mL"):
        _load(tmp_path, BASE % ("250 mL", "300 mL"))
    with pytest.raises(InputError, match=r"cannot be negative"):
        _load(tmp_path, BASE % ("250 mL", "-3 mL"))


def test_all_errors_are_collected(tmp_path):
    text = BASE % ("250 mL", "10 mL")
    text = text.replace("model: panda7", "model: panda9").replace("reagents: {water: b}", "reagents: {water: nowhere}")
    with pytest.raises(InputError) as err:
        _load(tmp_path, text)
    assert len(err.value.diagnostics) == 2
    assert "robot.model: expected one of panda7, panda8" in str(err.value)
    assert "reagents.water: no vessel 'nowhere'" in str(err.value)


def test_unknown_keys_and_unquoted_yaml_booleans(tmp_path):
    text = (BASE % ("250 mL", "10 mL")).replace(
        "    pose: {xy: [0.4, 0.1]}", "    pose: {xy: [0.4, 0.1]}\n    on: plate\n    colour: red"
    )
    with pytest.raises(InputError) as err:
        _load(tmp_path, text)
    assert "YAML read a bare on/off/yes/no as a boolean" in str(err.value)
    assert "unknown key 'colour'" in str(err.value)


@pytest.mark.parametrize(
    "content, message",
    [(b"", "expected a mapping"), (b"\xff\xfe\x00bin", "not UTF-8"), (b"name: [unclosed", "malformed YAML")],
)
def test_unreadable_layouts(tmp_path, content, message):
    path = tmp_path / "lab.yaml"
    path.write_bytes(content)
    with pytest.raises(InputError, match=message):
        load_lab(path)


def test_missing_path_and_directory(tmp_path):
    with pytest.raises(InputError, match="no such lab layout"):
        load_lab(tmp_path / "nope.yaml")
    with pytest.raises(InputError, match="is a directory"):
        load_lab(tmp_path)
