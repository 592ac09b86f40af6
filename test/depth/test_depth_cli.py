"""The depth cue from the command line: build-db --depth, recognize --depth --cue, describe."""

import json

import cv2
import numpy as np
import pytest
import trimesh

from fd_active_recog.cli import main


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    d = tmp_path_factory.mktemp("depthcli")
    trimesh.creation.box(extents=[0.1, 0.06, 0.04]).export(d / "brick.stl")
    trimesh.creation.icosphere(3, radius=0.04).export(d / "ball.ply")
    trimesh.creation.cylinder(0.03, 0.1, sections=32).export(d / "can.obj")
    meshes = [str(d / n) for n in ("brick.stl", "ball.ply", "can.obj")]
    assert main(["build-db", "--depth", "--views", "42", "--quiet", "--out", str(d / "db.npz"), *meshes]) == 0
    assert main(["build-db", "--views", "42", "--quiet", "--out", str(d / "plain.npz"), *meshes]) == 0
    assert main(["render-scenes", *meshes, "--out", str(d / "scenes"), "--count", "6", "--seed", "2",
                 "--depth", "--depth-noise", "0.0005"]) == 0
    truth = json.loads((d / "scenes" / "ground_truth.json").read_text())
    return d, truth


def _run(capsys, *args):
    capsys.readouterr()
    rc = main(list(args))
    return rc, [json.loads(s) for s in capsys.readouterr().out.splitlines()]


def _inputs(ws):
    d, truth = ws
    return ([str(d / "scenes" / t["image"]) for t in truth], [str(d / "scenes" / t["depth"]) for t in truth],
            str(d / "scenes" / "camera_info.yaml"))


@pytest.mark.parametrize("cue", ["fused", "depth", "silhouette"])
def test_recognize_with_depth_ranks_by_the_chosen_cue(ws, capsys, cue):
    d, truth = ws
    images, depths, cam = _inputs(ws)
    args = ["recognize", "--db", str(d / "db.npz"), "--camera-info", cam, "--cue", cue]
    for p in depths:
        args += ["--depth", p]
    rc, lines = _run(capsys, *args, *images)
    assert rc == 0 and len(lines) == len(images)
    right = sum(line["objects"][0] == t["object"] for line, t in zip(lines, truth, strict=True))
    assert right >= 5
    for line in lines:
        assert line["cue"] == cue and "timings_ms" in line and "flags" in line
        if cue != "silhouette":
            assert set(line["candidates"][0]["costs"]) == ({"depth"} if cue == "depth" else {"silhouette", "depth"})
            assert line["depth"]["points"] > 100
            assert np.array(line["candidates"][0]["pose"]["matrix"]).shape == (4, 4)


def test_icp_refines_the_fused_pose(ws, capsys):
    d, truth = ws
    images, depths, cam = _inputs(ws)
    rc, lines = _run(capsys, "recognize", "--db", str(d / "db.npz"), "--camera-info", cam,
                     "--depth", depths[0], images[0])
    assert lines[0]["cue"] == "fused"  # the default with --depth
    icp = lines[0]["icp"]
    assert icp["rms_after_mm"] <= icp["rms_before_mm"]


def test_sixteen_bit_png_depth_in_millimetres_is_read(ws, capsys, tmp_path):
    d, truth = ws
    images, depths, cam = _inputs(ws)
    mm = np.nan_to_num(np.load(depths[1]) * 1000).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "d.png"), mm)
    rc, lines = _run(capsys, "recognize", "--db", str(d / "db.npz"), "--camera-info", cam, "--cue", "depth",
                     "--depth", str(tmp_path / "d.png"), images[1])
    assert rc == 0 and lines[0]["objects"][0] == truth[1]["object"]


@pytest.mark.parametrize("make, message", [
    (lambda d: np.full_like(d, np.nan), "valid object points"),
    (lambda d: np.zeros_like(d), "valid object points"),
    (lambda d: d[:100, :100], "camera_info says"),
    (lambda d: (d * 1000).astype(np.int32), "float"),
])
def test_bad_depth_is_flagged_and_the_silhouette_still_answers(ws, capsys, tmp_path, make, message):
    d, truth = ws
    images, depths, cam = _inputs(ws)
    np.save(tmp_path / "bad.npy", make(np.load(depths[0])))
    rc, lines = _run(capsys, "recognize", "--db", str(d / "db.npz"), "--camera-info", cam,
                     "--depth", str(tmp_path / "bad.npy"), images[0])
    line = lines[0]
    assert rc == 0 and line["flags"]["depth_unusable"]
    assert message in line["depth"]["error"]
    assert line["objects"][0] == truth[0]["object"]


def test_depth_options_are_checked_before_any_work(ws, capsys):
    d, truth = ws
    images, depths, cam = _inputs(ws)
    for args, message in [
        (["--db", str(d / "plain.npz"), "--depth", depths[0], images[0]], "build-db --depth"),
        (["--db", str(d / "db.npz"), "--depth", depths[0], images[0], images[1]], "one per image"),
        (["--db", str(d / "db.npz"), "--cue", "depth", images[0]], "needs a --depth"),
    ]:
        assert main(["recognize", "--camera-info", cam, *args]) == 2
        assert message in capsys.readouterr().err


@pytest.mark.parametrize("descriptor, rows", [("fpfh", "points"), ("vfh", 1), ("cvfh", None), ("pfh", "points")])
def test_describe_prints_pcl_shaped_histograms(ws, capsys, tmp_path, descriptor, rows):
    d, _ = ws
    from fd_active_recog.depth.cloud import back_project, voxel_downsample
    from fd_active_recog.geometry.camera import load_camera_info

    cam = load_camera_info(d / "scenes" / "camera_info.yaml")
    depth = np.load(sorted((d / "scenes").glob("*_depth.npy"))[0])
    pts = voxel_downsample(back_project(depth, cam), 0.004).astype(np.float32)
    np.save(tmp_path / "c.npy", pts)
    rc, lines = _run(capsys, "describe", "--descriptor", descriptor, str(tmp_path / "c.npy"), "--json")
    doc = lines[0]
    assert rc == 0 and doc["descriptor"] == descriptor
    assert {"points", "histograms", "timings_ms"} <= set(doc)
    h = np.array(doc["histograms"], dtype=float)
    assert h.shape[1] == {"fpfh": 33, "vfh": 308, "cvfh": 308, "pfh": 125}[descriptor]
    if rows == "points":
        assert len(h) == doc["points"]
    elif rows == 1:
        assert len(h) == 1


def test_describe_refuses_a_bad_cloud(capsys, tmp_path):
    (tmp_path / "c.xyz").write_text("1 2 3\n")
    assert main(["describe", "--descriptor", "vfh", str(tmp_path / "c.xyz")]) == 2
    assert "c.xyz" in capsys.readouterr().err


def test_simulate_with_the_depth_cue_reports_pose_errors_and_icp(ws, capsys):
    d, _ = ws
    rc, lines = _run(capsys, "simulate", "--db", str(d / "db.npz"), "--trials", "2", "--seed", "1", "--json",
                     "--cue", "fused")
    assert rc == 0
    episodes, summary = lines[:-1], lines[-1]
    assert len(episodes) == 2
    for e in episodes:
        if e["correct_object"]:
            assert e["position_error_mm"] is not None and e["add_s_mm"] is not None
            assert e["refinement"]["depth"]["after"] <= e["refinement"]["depth"]["before"]
    assert "median_add_s_mm" in summary
    assert main(["simulate", "--db", str(d / "plain.npz"), "--trials", "1", "--cue", "depth"]) == 2
    assert "build-db --depth" in capsys.readouterr().err


def test_build_db_stores_the_descriptors_asked_for(ws, capsys, tmp_path):
    d, _ = ws
    rc, lines = _run(capsys, "build-db", "--depth-descriptors", "vfh", "--views", "42", "--quiet",
                     "--out", str(tmp_path / "v.npz"), str(d / "brick.stl"))
    assert rc == 0 and set(lines[0]["depth"]) == {"vfh"}
    from fd_active_recog.silhouette.database import load_database

    assert load_database(tmp_path / "v.npz").depth.settings.match_descriptor == "vfh"


def test_simulate_reports_the_camera_path(ws, capsys):
    d, _ = ws
    rc, lines = _run(capsys, "simulate", "--db", str(d / "plain.npz"), "--trials", "2", "--seed", "3", "--json")
    for e in lines[:-1]:
        assert (e["camera_path_m"] > 0) == (e["views"] > 1) and e["camera_rotation_deg"] >= 0
    assert lines[-1]["camera_path_m_mean"] == pytest.approx(np.mean([e["camera_path_m"] for e in lines[:-1]]), abs=1e-4)
