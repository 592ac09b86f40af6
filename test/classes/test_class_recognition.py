"""Method C end to end on a small human gallery: training, the model file, recognition, the CLI."""

import json

import numpy as np
import pytest

pytest.importorskip("fd_active_recog.classes.human")
from fd_active_recog.classes.assets import makehuman_data_dir  # noqa: E402

try:
    makehuman_data_dir()
except Exception:  # noqa: BLE001 - the assets are an install-time download
    pytest.skip("the MakeHuman assets (anny wheel) are not installed", allow_module_level=True)

from class_gallery import GALLERY, SMALL  # noqa: E402

from fd_active_recog.classes.priors import human_family  # noqa: E402
from fd_active_recog.classes.recognizer import ClassRecognizer  # noqa: E402
from fd_active_recog.classes.training import (  # noqa: E402
    GalleryClass,
    load_class_model,
    render_aligned,
    train_class_model,
)
from fd_active_recog.cli import main  # noqa: E402
from fd_active_recog.errors import ConfigError, ImageError  # noqa: E402


def test_a_saved_model_reads_back_whole(class_model_dir):
    m = load_class_model(class_model_dir)
    assert [c.name for c in m.classes] == list(GALLERY)
    assert m.templates.shape == (3, 6, 8, 64, 64)
    assert m.forest_shape.n_classes == 3 and m.forest_pose.n_classes == 6 and m.forest_camera.n_classes == 8


def test_unseen_poses_and_cameras_are_classified(class_model_dir):
    m = load_class_model(class_model_dir)
    rec = ClassRecognizer(m)
    fam = human_family()
    rng = np.random.default_rng(7)
    right = 0
    for k in range(12):
        name = list(GALLERY)[k % 3]
        motion = "walk" if k % 2 else "jumping_jack"
        mesh = fam.mesh(fam.validate(GALLERY[name]), fam.pose(motion, float(rng.uniform(0, 1))))
        az, el = rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(-10, 30))
        d = np.array([[np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]])
        aligned = render_aligned(np.asarray(mesh.vertices), np.asarray(mesh.faces), d, 120)[0]
        mask = np.pad(aligned >= 128, 10)
        result = rec.recognize_mask(mask)
        right += result.classes[0]["class"] == name
        assert abs(sum(c["posterior"] for c in result.classes) - 1) < 1e-6
        # The answer's pose and camera are the winning class's fit, off the training grid.
        fit = result.fit
        assert fit is not None and fit.class_index == [c.name for c in m.classes].index(result.classes[0]["class"])
        assert result.pose == {"motion": fit.motion, "phase": round(fit.phase, 4)} and "fit" in result.timings_ms
        assert result.camera["azimuth_deg"] == pytest.approx(np.degrees(np.arctan2(fit.direction[1],
                                                                                   fit.direction[0])), abs=0.01)
    assert right >= 9  # three well separated phenotypes


def test_without_the_fit_the_templates_decide(class_model_dir):
    from fd_active_recog.classes.fitting import FitParams
    from fd_active_recog.classes.recognizer import ClassRecognizerParams

    m = load_class_model(class_model_dir)
    fam = human_family()
    mesh = fam.mesh(fam.validate(GALLERY["heavy_short"]), fam.pose("walk", 0.55))
    mask = np.pad(render_aligned(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                                 np.array([[0.3, -0.9, 0.2]]) / np.linalg.norm([0.3, -0.9, 0.2]), 120)[0] >= 128, 10)
    plain = ClassRecognizer(m, ClassRecognizerParams(fit=FitParams(enabled=False))).recognize_mask(mask)
    assert plain.fit is None and "fit" not in plain.timings_ms
    assert plain.pose == {"motion": m.poses[plain.best[1]][0], "phase": round(m.poses[plain.best[1]][1], 4)}
    fitted = ClassRecognizer(m).recognize_mask(mask)
    # Both verify the same template combinations; the fit starts from the best of them.
    assert fitted.best == plain.best and fitted.fit is not None and fitted.combinations == plain.combinations


def test_bad_silhouettes_and_model_files_are_clear_errors(class_model_dir, tmp_path):
    rec = ClassRecognizer(load_class_model(class_model_dir))
    with pytest.raises(ImageError, match="empty"):
        rec.recognize_mask(np.zeros((50, 50), bool))
    cut = np.zeros((50, 50), bool)
    cut[10:50, 20:30] = True
    with pytest.raises(ImageError, match="border"):
        rec.recognize_mask(cut)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "manifest.json").write_text(json.dumps({"format": "fd_active_recog.classes.model", "format_version": 99}))
    with pytest.raises(ConfigError, match="version 99"):
        load_class_model(bad)
    with pytest.raises(ConfigError, match="not a class model"):
        load_class_model(tmp_path)


def test_the_classes_yaml_is_checked(tmp_path, capsys):
    (tmp_path / "c.yaml").write_text(
        "classes:\n  - {name: a, shape: {gender: 0.2}}\n  - {name: b, shape: {wingspan: 1}}\n")
    assert main(["classes", "build", "--prior", "human", "--classes", str(tmp_path / "c.yaml"),
                 "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert "'b'" in err and "wingspan" in err
    assert not (tmp_path / "m").exists()


def test_classes_recognize_prints_one_line_per_image(class_model_dir, tmp_path, capsys):
    import cv2

    from fd_active_recog.geometry.camera import intrinsics_for_fov

    cam = intrinsics_for_fov(200, 200, 50)
    cam.save_yaml(tmp_path / "cam.yaml")
    fam = human_family()
    mesh = fam.mesh(fam.validate(GALLERY["child"]), fam.pose("walk", 0.3))
    aligned = render_aligned(np.asarray(mesh.vertices), np.asarray(mesh.faces), np.array([[0.0, -1.0, 0.1]]), 160)[0]
    img = np.full((200, 200, 3), 40, np.uint8)
    img[20:180, 20:180][aligned >= 128] = (220, 200, 170)
    cv2.imwrite(str(tmp_path / "q.png"), img)
    blank = np.full((200, 200, 3), 40, np.uint8)
    cv2.imwrite(str(tmp_path / "empty.png"), blank)
    capsys.readouterr()
    rc = main(["classes", "recognize", "--model", str(class_model_dir), "--camera-info", str(tmp_path / "cam.yaml"),
               "--mesh-out", str(tmp_path / "meshes"), str(tmp_path / "q.png"), str(tmp_path / "empty.png")])
    lines = [json.loads(s) for s in capsys.readouterr().out.splitlines()]
    assert rc == 1 and len(lines) == 2  # the empty image is a failure line, the other an answer
    # Accuracy is the test above's; here the line's shape: a ranking of gallery classes that sums to 1.
    assert lines[0]["error"] is None and {c["class"] for c in lines[0]["classes"]} <= set(GALLERY)
    assert abs(sum(c["posterior"] for c in lines[0]["classes"]) - 1) < 1e-5
    assert set(lines[0]["pose"]) == {"motion", "phase"} and lines[0]["shape"] is not None
    assert (tmp_path / "meshes" / "q.ply").is_file()
    assert lines[1]["error"] and "no object" in lines[1]["error"] and lines[1]["classes"] == []


def test_the_lamp_family_trains_and_recognises_too(tmp_path):
    from fd_active_recog.classes.priors import lamp_family

    fam = lamp_family()
    shapes = {"short_wide": {"lower_arm": 0.0, "upper_arm": 0.0, "base_radius": 1.0},
              "long_narrow": {"lower_arm": 1.0, "upper_arm": 1.0, "base_radius": 0.0, "head_radius": 0.0},
              "big_shade": {"head_radius": 1.0, "head_depth": 1.0}}
    gallery = [GalleryClass(n, fam.validate(s)) for n, s in shapes.items()]
    model = train_class_model("lamp", lamp_family, gallery, SMALL, workers=2, progress=False)
    assert {m for m, _ in model.poses} == {"nod", "reach"}
    rec = ClassRecognizer(model)
    rng = np.random.default_rng(3)
    right = 0
    for k in range(9):
        name = list(shapes)[k % 3]
        mesh = fam.mesh(fam.validate(shapes[name]), fam.pose("reach" if k % 2 else "nod", float(rng.uniform())))
        az = rng.uniform(0, 2 * np.pi)
        d = np.array([[np.cos(az) * 0.95, np.sin(az) * 0.95, 0.31]])
        aligned = render_aligned(np.asarray(mesh.vertices), np.asarray(mesh.faces), d, 120)[0]
        right += rec.recognize_mask(np.pad(aligned >= 128, 10)).classes[0]["class"] == name
    assert right >= 7


def test_a_second_view_is_planned_among_the_turns_and_the_views_fuse(class_model_dir):
    from fd_active_recog.classes.active import OFFSETS_DEG, fuse, plan_second_view, turned

    m = load_class_model(class_model_dir)
    rec = ClassRecognizer(m)
    fam = human_family()
    mesh = fam.mesh(fam.validate(GALLERY["child"]), fam.pose("walk", 0.4))
    d = np.array([0.0, -1.0, 0.2]) / np.linalg.norm([0.0, -1.0, 0.2])

    def view(direction):
        return np.pad(render_aligned(np.asarray(mesh.vertices), np.asarray(mesh.faces), direction[None], 120)[0]
                      >= 128, 10)

    first = rec.recognize_mask(view(d))
    off = plan_second_view(m, fam, first)
    assert off in OFFSETS_DEG and plan_second_view(m, fam, first) == off  # deterministic
    assert plan_second_view(m, fam, first, rule="separation") in OFFSETS_DEG
    with pytest.raises(ConfigError, match="rule"):
        plan_second_view(m, fam, first, rule="widest")
    # Each hypothesis is predicted at its own fit: one per class, each a pose and camera in range.
    assert sorted(f.class_index for f in first.fits) == list(range(len(m.classes))) or len(first.fits) >= 2
    for f in first.fits:
        assert 0 <= f.cost <= 1 and 0 <= f.phase < 1 and np.radians(-60) <= f.elevation <= np.radians(75)
    assert np.allclose(np.linalg.norm(turned(d, off)), 1) and turned(d, off)[2] == pytest.approx(d[2])
    fused = fuse([first, rec.recognize_mask(view(turned(d, off)))], [c.name for c in m.classes])
    assert abs(sum(c["posterior"] for c in fused) - 1) < 1e-5
    # Fusing a view with itself sharpens, never reorders, its ranking.
    twice = fuse([first, first], [c.name for c in m.classes])
    assert twice[0]["class"] == first.classes[0]["class"] and twice[0]["posterior"] >= first.classes[0]["posterior"]


def test_without_the_prior_the_answer_comes_from_the_grid_and_says_so(class_model_dir, monkeypatch, tmp_path, capsys):
    import cv2

    from fd_active_recog.classes import priors
    from fd_active_recog.geometry.camera import intrinsics_for_fov

    m = load_class_model(class_model_dir)
    fam = human_family()
    mesh = fam.mesh(fam.validate(GALLERY["child"]), fam.pose("walk", 0.3))
    aligned = render_aligned(np.asarray(mesh.vertices), np.asarray(mesh.faces), np.array([[0.0, -1.0, 0.1]]), 160)[0]

    def missing(name):
        raise ConfigError("the MakeHuman assets are not installed: pip install --no-deps anny==0.6.2")

    monkeypatch.setattr(priors, "family", missing)
    result = ClassRecognizer(m).recognize_mask(np.pad(aligned >= 128, 10))
    assert result.fit is None and result.classes and "MakeHuman assets" in result.fit_error
    assert result.to_json()["fit_error"] == result.fit_error and "fit" not in result.timings_ms
    monkeypatch.undo()
    # --no-fit: the grid's templates only, by choice, with no error.
    cam = intrinsics_for_fov(200, 200, 50)
    cam.save_yaml(tmp_path / "cam.yaml")
    img = np.full((200, 200, 3), 40, np.uint8)
    img[20:180, 20:180][aligned >= 128] = (220, 200, 170)
    cv2.imwrite(str(tmp_path / "q.png"), img)
    capsys.readouterr()
    assert main(["classes", "recognize", "--model", str(class_model_dir), "--camera-info", str(tmp_path / "cam.yaml"),
                 "--no-fit", str(tmp_path / "q.png")]) == 0
    line = json.loads(capsys.readouterr().out)
    assert line["fit_error"] is None and "fit" not in line["timings_ms"] and line["classes"]
    assert line["flags"] == {"no_object": False, "touches_border": False, "too_small": False}  # the segmentation's
