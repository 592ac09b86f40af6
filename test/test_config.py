"""Parameter files: every shipped config/*.yaml equals the defaults of what reads it; typed values."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from fd_active_recog.config import checked_value, read_param_block
from fd_active_recog.errors import ConfigError
from fd_active_recog.pipeline import ActiveParams
from fd_active_recog.silhouette.database import BuildSettings, config_views, settings_from
from fd_active_recog.silhouette.recognizer import RecognizerParams

ROOT = Path(__file__).resolve().parent.parent
OBJECT_SETS = ("objects.yaml", "hard_set.yaml", "heldout_set.yaml", "size_set.yaml", "lookalike_set.yaml")


def node_defaults(name: str) -> dict:
    """The parameters of a node, by the node name its YAML file uses, with their defaults."""
    if name == "recognizer":
        from fd_active_recog.ros.recognizer_node import PARAMETERS

        spec = PARAMETERS
    elif name == "virtual_camera":
        from fd_active_recog.ros.virtual_camera_node import VirtualCameraNode

        spec = VirtualCameraNode.parameter_spec()
    elif name == "sim_arm":
        from fd_active_recog.sim.arm_driver_node import SimArmNode

        spec = SimArmNode.parameter_spec()
    else:
        raise AssertionError(f"no node named {name!r}")
    return {key: p.default for key, p in spec.items()}


# The node each shipped ROS parameter file is for (the files say `/**:`, any node name).
NODE_OF_FILE = {"recognizer_node.yaml": "recognizer", "sim_arm.yaml": "sim_arm",
                "virtual_camera.yaml": "virtual_camera"}


def ros_parameter_file(path: Path) -> tuple[str, dict]:
    doc = yaml.safe_load(path.read_text())
    ((key, block),) = doc.items()
    assert key == "/**", f"{path.name}: parameters for any node name, as ROS users expect"
    return NODE_OF_FILE[path.name], block["ros__parameters"]


def test_every_shipped_parameter_file_equals_the_defaults():
    checked = set()
    assert ActiveParams.from_file(ROOT / "config" / "active.yaml") == ActiveParams()
    checked.add("active.yaml")
    assert RecognizerParams.from_file(ROOT / "config" / "recognizer.yaml") == RecognizerParams()
    checked.add("recognizer.yaml")
    for name in OBJECT_SETS:
        block = yaml.safe_load((ROOT / "config" / name).read_text())["database"]
        assert settings_from(block) == BuildSettings() and config_views(block) == 320, name
        checked.add(name)
    # The class gallery: its training block is the training defaults, and its classes read.
    from fd_active_recog.classes.training import ClassTrainingParams, params_from, read_classes

    gallery = ROOT / "config" / "human_classes.yaml"
    assert params_from(yaml.safe_load(gallery.read_text())["training"]) == ClassTrainingParams()
    assert len(read_classes(gallery, (), lambda shape: shape)) == 12
    checked.add(gallery.name)
    for path in sorted((ROOT / "config").glob("*.yaml")):
        if path.name in checked:
            continue
        node, values = ros_parameter_file(path)
        defaults = node_defaults(node)
        # A ROS parameter file cannot say "unset": those parameters are named in its comments.
        unset = [k for k, v in defaults.items() if v is None]
        assert values == {k: v for k, v in defaults.items() if v is not None}, path.name
        assert all(f"# {k}:" in path.read_text() for k in unset), (path.name, unset)
        checked.add(path.name)
    assert checked == {p.name for p in (ROOT / "config").glob("*.yaml")}


def test_a_changed_default_is_caught(tmp_path):
    text = (ROOT / "config" / "active.yaml").read_text().replace("max_views: 6", "max_views: 7")
    (tmp_path / "a.yaml").write_text(text)
    assert ActiveParams.from_file(tmp_path / "a.yaml") != ActiveParams()


def test_a_parameter_block_or_a_bare_mapping(tmp_path):
    (tmp_path / "block.yaml").write_text("active: {max_views: 3}\n")
    (tmp_path / "bare.yaml").write_text("max_views: 3\n")
    assert read_param_block(tmp_path / "block.yaml", "active") == read_param_block(tmp_path / "bare.yaml", "active")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        read_param_block(tmp_path / "list.yaml", "active")


@pytest.mark.parametrize("value,default,ok", [(3, 1.0, 3.0), (True, 1, None), (2.5, 1, None), ("x", 1.0, None),
                                              (float("nan"), 1.0, None), ([1, 2], [0.0], [1, 2]), (1, True, None)])
def test_values_take_the_type_of_their_default(value, default, ok):
    if ok is None:
        with pytest.raises(ConfigError, match="p.x"):
            checked_value(value, default, "p.x")
    else:
        assert checked_value(value, default, "p.x") == ok and type(checked_value(value, default, "p.x")) is type(ok)
