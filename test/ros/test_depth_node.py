"""The recognizer node with the depth cue: the simulated arm's registered depth joins each view;
a camera without depth leaves the silhouettes to answer alone."""

import pytest
from ros_harness import OBJECTS, camera, sim_arm

from fd_active_recog.depth.views import DepthSettings
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import load_objects_config
from fd_active_recog.silhouette.database import BuildSettings, build_database


@pytest.fixture(scope="module")
def depth_world(tmp_path_factory):
    d = tmp_path_factory.mktemp("rosdepth")
    (d / "objects.yaml").write_text(OBJECTS)
    models, _ = load_objects_config(d / "objects.yaml")
    db = build_database(models, view_sphere_for_count(80), BuildSettings(chi=0.5, clusters=20), progress=False,
                        workers=2, depth=DepthSettings(descriptors=("vfh", "cvfh")))
    db.save(d / "db.npz")
    return d


def test_the_arm_s_depth_joins_every_view_and_icp_refines_the_pose(ros, depth_world):
    # Reliable both ways: best effort loses whole 1.2 MB depth frames over loopback under load
    # (the node then goes on without depth, which the next test covers).
    sim_arm(ros, depth_world, "duck", "-p", "reliable:=true")
    ros.start("fd-recognizer", "-p", f"database:={depth_world / 'db.npz'}", "-p", "reliable:=true")
    ok, doc = ros.trigger(timeout=180)
    assert doc["object"] == "duck", (doc, ros.logs())
    assert doc["views"] and all(v["depth"] for v in doc["views"]), ros.logs()
    assert doc["refinement"]["depth"]["after"] <= doc["refinement"]["depth"]["before"]


def test_without_depth_the_silhouettes_answer_and_the_node_says_so_once(ros, depth_world):
    camera(ros, depth_world, "bunny")  # the virtual camera publishes no depth
    ros.start("fd-recognizer", "-p", f"database:={depth_world / 'db.npz'}", "-p", "depth_timeout:=0.2")
    ok, doc = ros.trigger(timeout=180)
    assert doc["object"] == "bunny", (doc, ros.logs())
    assert not any(v["depth"] for v in doc["views"])
    assert ros.logs().count("views go on without depth") == 1
