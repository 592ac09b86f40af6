"""The recognizer node's class answer (method C): `class_model` set, ~/recognize also says which
class the last view's silhouette belongs to, a bad model is reported and the object still
answered; with no database, the episode is over class hypotheses (the class cue alone)."""

import pytest
from class_gallery import GALLERY
from ros_harness import camera, recognizer

pytest.importorskip("fd_active_recog.classes.human")


def test_the_answer_carries_the_class_of_the_last_view(ros, world, class_model_dir):
    camera(ros, world, "duck")
    recognizer(ros, world, "-p", f"class_model:={class_model_dir}")
    ok, doc = ros.trigger(timeout=120)
    assert doc["object"] == "duck", ros.logs()
    assert doc["class"] in GALLERY and {c["class"] for c in doc["classes"]} <= set(GALLERY)


def test_a_bad_class_model_is_reported_and_the_object_still_answered(ros, world, tmp_path):
    camera(ros, world, "duck")
    recognizer(ros, world, "-p", f"class_model:={tmp_path}")
    ok, doc = ros.trigger(timeout=120)
    assert doc["object"] == "duck"
    assert doc["class"] is None and "not a class model" in doc["class_error"]


def test_without_a_database_an_episode_is_over_class_hypotheses(ros, tmp_path, class_model_dir):
    """The class cue alone drives the episode: the node plans the second view over class
    hypotheses, the virtual camera moves there, and the answer is the class with its pose."""
    from geometry_msgs.msg import PoseStamped

    from fd_active_recog.classes.priors import human_family

    fam = human_family()
    fam.mesh(fam.validate(GALLERY["heavy_short"]), fam.pose("walk", 0.3)).export(tmp_path / "person.ply")
    (tmp_path / "objects.yaml").write_text('objects:\n  - {name: person, mesh: "person.ply"}\n')
    ros.start("fd-virtual-camera", "-p", f"config:={tmp_path / 'objects.yaml'}", "-p", "object:=person",
              "-p", "distance:=4.0", "-p", "start_direction:=[0.9, -0.35, 0.3]",
              "-p", "elevation_min_deg:=-10.0", "-p", "elevation_max_deg:=30.0")
    ros.wait_for_message("/camera/pose", PoseStamped)
    ros.start("fd-recognizer", "-p", f"class_model:={class_model_dir}", "-p", "max_views:=2",
              "-p", "reachability.distance:=4.0", "-p", "reachability.elevation_min_deg:=-10.0",
              "-p", "reachability.elevation_max_deg:=30.0")
    ok, doc = ros.trigger(timeout=180)
    assert doc.get("error") is None, ros.logs()
    # A class of the gallery, the episode's best; whether it is the true one on this one scene is
    # the small model's accuracy (bench/classes.py measures that on the full-size model).
    assert doc["object"] in GALLERY and doc["class"] == doc["object"], doc
    assert doc["candidates_per_step"][0] and doc["stop_reason"] is not None
    assert len(doc["views"]) == 2  # min_views: the first view's answer is checked from a second one
    assert abs(sum(c["posterior"] for c in doc["classes"]) - 1) < 1e-5
    assert set(doc["class_pose"]) == {"motion", "phase"} and doc["class_shape"] is not None
    assert doc["object_pose"] is not None  # the body's pose in the world, from the fitted camera


def test_a_bad_class_model_without_a_database_fails_the_episode_clearly(ros, tmp_path):
    ros.start("fd-recognizer", "-p", f"class_model:={tmp_path}")
    ok, doc = ros.trigger(timeout=60)
    assert not ok and doc["success"] is False and "not a class model" in doc["error"], doc
