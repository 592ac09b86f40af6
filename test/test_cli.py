"""The command line: build-db and recognize, their output and their errors."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import trimesh

from fd_active_recog.cli import main
from fd_active_recog.silhouette.database import load_database


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    trimesh.creation.box(extents=[0.1, 0.06, 0.04]).export(d / "brick.stl")
    trimesh.creation.cone(radius=0.05, height=0.12).export(d / "cone.ply")
    trimesh.creation.capsule(radius=0.03, height=0.1).export(d / "pill.obj")
    assert main(["build-db", "--views", "80", "--chi", "0.5", "--quiet", "--out", str(d / "db.npz"),
                 str(d / "brick.stl"), str(d / "cone.ply"), str(d / "pill.obj")]) == 0
    assert main(["render-scenes", str(d / "brick.stl"), str(d / "cone.ply"), str(d / "pill.obj"),
                 "--out", str(d / "scenes"), "--count", "6", "--seed", "3"]) == 0
    return d


def test_build_db_names_objects_by_stem(workspace, capsys):
    db = load_database(workspace / "db.npz")
    assert db.object_names == ["brick", "cone", "pill"]
    assert len(db.directions) == 80


def test_recognize_prints_one_json_line_per_image(workspace, capsys):
    truth = json.loads((workspace / "scenes" / "ground_truth.json").read_text())
    images = [str(workspace / "scenes" / t["image"]) for t in truth]
    capsys.readouterr()
    rc = main(["recognize", "--db", str(workspace / "db.npz"), "--camera-info",
               str(workspace / "scenes" / "camera_info.yaml"), *images])
    assert rc == 0
    lines = [json.loads(s) for s in capsys.readouterr().out.splitlines()]
    assert len(lines) == len(images)
    right = 0
    for line, t in zip(lines, truth, strict=True):
        best = line["candidates"][0]
        assert {"object", "score", "pose"} <= set(best)
        assert np.array(best["pose"]["matrix"]).shape == (4, 4)
        assert "total" in line["timings_ms"]
        right += best["object"] == t["object"]
        if best["object"] == t["object"]:
            est, true = np.array(best["pose"]["matrix"]), np.array(t["T_cam_obj"])
            assert np.linalg.norm(est[:3, 3] - true[:3, 3]) < 0.03
    assert right >= 5


def test_distance_option_turns_on_the_size_cue(workspace, capsys):
    truth = json.loads((workspace / "scenes" / "ground_truth.json").read_text())[0]
    d = float(np.linalg.norm(np.array(truth["T_cam_obj"])[:3, 3]))
    capsys.readouterr()
    cam = str(workspace / "scenes" / "camera_info.yaml")
    main(["recognize", "--db", str(workspace / "db.npz"), "--camera-info", cam,
          "--distance", str(d), str(workspace / "scenes" / truth["image"])])
    line = json.loads(capsys.readouterr().out)
    assert line["candidates"][0]["size_ratio"] is not None


def test_bad_inputs_give_one_line_errors(workspace, tmp_path, capsys):
    cam = str(workspace / "scenes" / "camera_info.yaml")
    db = str(workspace / "db.npz")
    (tmp_path / "broken.npz").write_bytes(b"PK\x03\x04garbage")
    cases = [
        ["recognize", "--db", str(tmp_path / "missing.npz"), "--camera-info", cam, "x.png"],
        ["recognize", "--db", str(tmp_path / "broken.npz"), "--camera-info", cam, "x.png"],
        ["recognize", "--db", db, "--camera-info", str(tmp_path / "none.yaml"), "x.png"],
        ["build-db", "--views", "81", "--out", str(tmp_path / "o.npz"), str(workspace / "brick.stl")],
        ["build-db", "--out", str(tmp_path / "o.npz"), str(tmp_path / "nope.obj")],
        ["build-db", "--out", str(tmp_path / "o.npz")],
        # usage errors (argparse) keep the same one-line format
        ["build-db", "--views", "abc", "--out", str(tmp_path / "o.npz"), str(workspace / "brick.stl")],
        ["build-db", "--views", "0", "--out", str(tmp_path / "o.npz"), str(workspace / "brick.stl")],
        ["build-db", "--seed", "-1", "--out", str(tmp_path / "o.npz"), str(workspace / "brick.stl")],
        ["recognize", "--db", db, "--camera-info", cam, "--distance", "inf", "x.png"],
        ["recognize", "--db", db, "x.png"],
        ["no-such-command"],
        # output targets refused before any rendering
        ["build-db", "--out", str(tmp_path), str(workspace / "brick.stl")],
        ["build-db", "--out", str(workspace / "brick.stl"), str(workspace / "brick.stl")],
        ["build-db", "--out", str(tmp_path / "notes.txt"), str(workspace / "brick.stl")],
        ["build-db", "--out", str(tmp_path / "notes.txt" / "db.npz"), str(workspace / "brick.stl")],
        ["render-scenes", "--out", str(tmp_path / "notes.txt"), str(workspace / "brick.stl")],
        ["recognize", "--db", db, "--camera-info", str(tmp_path / "multi_line_yaml_error.yaml"), "x.png"],
    ]
    (tmp_path / "notes.txt").write_text("keep me")
    (tmp_path / "multi_line_yaml_error.yaml").write_text("k: [1, 2\nwidth: 3\n")
    brick = (workspace / "brick.stl").read_bytes()
    for args in cases:
        capsys.readouterr()
        assert main(args) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("fd-active-recog: error:") and "\n" not in err and "Traceback" not in err, err
    assert (tmp_path / "notes.txt").read_text() == "keep me" and (workspace / "brick.stl").read_bytes() == brick


def test_unreadable_and_mismatched_images_are_reported_per_image(workspace, tmp_path, capsys):
    (tmp_path / "junk.png").write_bytes(b"not a png")
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((100, 100, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "empty.png"), np.full((480, 640, 3), 50, np.uint8))
    capsys.readouterr()
    rc = main(["recognize", "--db", str(workspace / "db.npz"), "--camera-info",
               str(workspace / "scenes" / "camera_info.yaml"),
               str(tmp_path / "junk.png"), str(tmp_path / "small.png"), str(tmp_path / "empty.png")])
    lines = [json.loads(s) for s in capsys.readouterr().out.splitlines()]
    assert rc == 1 and len(lines) == 3
    assert "cannot decode" in lines[0]["error"]
    assert "camera_info says" in lines[1]["error"]
    assert lines[2]["flags"]["no_object"] and lines[2]["candidates"] == []
    # Every line has the same keys, failed ones included.
    assert all(set(line) == set(lines[2]) and set(line["flags"]) == set(lines[2]["flags"])
               and "total" in line["timings_ms"] for line in lines)


def test_rebuild_failure_keeps_the_old_database(workspace, tmp_path):
    out = tmp_path / "db.npz"
    assert main(["build-db", "--views", "20", "--quiet", "--out", str(out), str(workspace / "brick.stl")]) == 0
    before = out.read_bytes()
    assert main(["build-db", "--views", "20", "--quiet", "--out", str(out), str(tmp_path / "missing.stl")]) == 2
    assert out.read_bytes() == before


def test_help_of_every_command():
    for cmd in ([], ["build-db"], ["recognize"], ["render-scenes"], ["demo"]):
        out = subprocess.run([sys.executable, "-m", "fd_active_recog.cli", *cmd, "--help"], capture_output=True,
                             text=True)
        assert out.returncode == 0 and "usage:" in out.stdout


def test_parameter_file_matches_the_defaults_and_bad_keys_fail(tmp_path):

    from fd_active_recog.errors import ConfigError
    from fd_active_recog.silhouette.recognizer import RecognizerParams

    assert RecognizerParams.from_file("config/recognizer.yaml") == RecognizerParams()
    (tmp_path / "p.yaml").write_text("recognizer: {fine_ratio: 0.5}")
    with pytest.raises(ConfigError):
        RecognizerParams.from_file(str(tmp_path / "p.yaml"))
    (tmp_path / "q.yaml").write_text("recognizer: {no_such_key: 1}")
    with pytest.raises(ConfigError, match="unknown"):
        RecognizerParams.from_file(str(tmp_path / "q.yaml"))
    # Wrongly typed values name the key instead of failing deep inside numpy.
    for text, key in [("{epsilon: abc}", "epsilon"), ("{fine_ratio: .nan}", "fine_ratio"),
                      ("{max_candidates: 2.5}", "max_candidates"), ("{refine: 1}", "refine"),
                      ("{views_per_object: 0}", "views_per_object"), ("[1, 2]", "mapping"),
                      ("{segmentation: 5}", "segmentation"), ("{segmentation: {bogus: 1}}", "bogus")]:
        (tmp_path / "t.yaml").write_text(f"recognizer: {text}")
        with pytest.raises(ConfigError, match=key):
            RecognizerParams.from_file(str(tmp_path / "t.yaml"))
    from fd_active_recog.pipeline import ActiveParams

    for text, key in [("{max_views: two}", "max_views"), ("{planner: {min_energy: x}}", "min_energy"),
                      ("{reachability: {table: [[1, 0]]}}", "reachability"), ("{recognizer: 3}", "recognizer"),
                      ("{reachability: {blocked: [1, 2]}}", "reachability")]:
        (tmp_path / "a.yaml").write_text(f"active: {text}")
        with pytest.raises(ConfigError, match=key):
            ActiveParams.from_file(str(tmp_path / "a.yaml"))


def test_simulate_prints_a_final_summary_line(workspace, capsys):
    capsys.readouterr()
    rc = main(["simulate", "--db", str(workspace / "db.npz"), "--planner", "nbv", "--trials", "2", "--seed", "1",
               "--json", "--max-views", "3"])
    assert rc == 0
    lines = [json.loads(s) for s in capsys.readouterr().out.splitlines()]
    assert len(lines) == 3
    summary = lines[-1]
    for key in ("success_rate", "mean_views", "p95_views", "mean_planning_ms"):
        assert key in summary
    assert all(1 <= line["views"] <= 3 for line in lines[:-1])


def test_simulate_gives_every_planner_the_same_episodes_and_repeats_itself(workspace, capsys):
    def episodes(planner: str, trials: int) -> list[dict]:
        assert main(["simulate", "--db", str(workspace / "db.npz"), "--planner", planner, "--trials", str(trials),
                     "--seed", "7", "--json"]) == 0
        lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
        return lines[:-1]

    nbv, rnd, fixed = episodes("nbv", 4), episodes("random", 4), episodes("fixed", 4)
    assert [e["truth"] for e in nbv] == [e["truth"] for e in rnd] == [e["truth"] for e in fixed]
    first = [e["first_view"] for e in nbv]
    assert first == [e["first_view"] for e in rnd] == [e["first_view"] for e in fixed]
    again = episodes("nbv", 4)
    drop = ("planning_ms", "step_ms", "episode_s")
    assert [{k: v for k, v in e.items() if k not in drop} for e in again] == \
        [{k: v for k, v in e.items() if k not in drop} for e in nbv]
    assert [e["truth"] for e in episodes("random", 2)] == [e["truth"] for e in rnd[:2]]  # episode i: seed and i only


def test_simulate_bad_configurations(workspace, tmp_path, capsys):
    (tmp_path / "nowhere.yaml").write_text("active: {reachability: {elevation_min_deg: 89.99, elevation_max_deg: 90}}")
    (tmp_path / "zero.yaml").write_text("active: {max_views: 0}")
    db = str(workspace / "db.npz")
    for extra in (["--params", str(tmp_path / "nowhere.yaml")], ["--params", str(tmp_path / "zero.yaml")],
                  ["--trials", "0"], ["--objects", "teapot"]):
        capsys.readouterr()
        assert main(["simulate", "--db", db, *extra]) == 2, extra
        assert capsys.readouterr().err.startswith("fd-active-recog: error:")


def test_render_scenes_keeps_large_and_small_objects_in_view(tmp_path):
    from fd_active_recog.silhouette.contour import extract_contour

    trimesh.creation.box(extents=[0.4, 0.3, 0.2]).export(tmp_path / "crate.stl")
    trimesh.creation.box(extents=[0.02, 0.015, 0.01]).export(tmp_path / "chip.stl")
    assert main(["render-scenes", str(tmp_path / "crate.stl"), str(tmp_path / "chip.stl"), "--out",
                 str(tmp_path / "s"), "--count", "6", "--noise", "0"]) == 0
    for entry in json.loads((tmp_path / "s" / "ground_truth.json").read_text()):
        image = cv2.imread(str(tmp_path / "s" / entry["image"]))
        c = extract_contour(image)
        assert c.usable and not c.touches_border, entry["image"]
        assert c.area_px > 0.01 * image.shape[0] * image.shape[1]
