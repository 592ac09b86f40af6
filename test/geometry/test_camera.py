"""camera_info YAML, object configs and meshes."""

import numpy as np
import pytest
import trimesh
import yaml

from fd_active_recog.errors import CameraInfoError, ConfigError, MeshError
from fd_active_recog.geometry.camera import CameraIntrinsics, intrinsics_for_fov, load_camera_info
from fd_active_recog.objects.models import build_model, load_mesh_model, load_objects_config, make_primitive


def test_camera_info_round_trip(tmp_path):
    cam = CameraIntrinsics(640, 480, 500.0, 505.0, 320.5, 239.5, "plumb_bob", (0.1, -0.05, 0.001, 0.002, 0.0))
    cam.save_yaml(tmp_path / "c.yaml")
    assert load_camera_info(tmp_path / "c.yaml") == cam


def test_undistortion_inverts_distortion():
    import cv2

    cam = CameraIntrinsics(640, 480, 500.0, 500.0, 320.0, 240.0, "plumb_bob", (0.1, -0.05, 0.001, 0.002, 0.0))
    norm = np.array([[0.1, -0.2], [0.3, 0.25], [-0.4, 0.1]])
    px, _ = cv2.projectPoints(
        np.column_stack([norm, np.ones(3)]), np.zeros(3), np.zeros(3), cam.K, np.array(cam.distortion)
    )
    np.testing.assert_allclose(cam.normalize(px.reshape(-1, 2)), norm, atol=1e-5)


@pytest.mark.parametrize(
    "doc",
    [
        {"image_width": 640},
        {"image_width": 640, "image_height": 480, "camera_matrix": {"data": [1, 2, 3]}},
        {"image_width": 640, "image_height": 480, "camera_matrix": {"data": [0, 0, 0, 0, 0, 0, 0, 0, 1]}},
        {
            "image_width": 640,
            "image_height": 480,
            "camera_matrix": {"data": [500, 0, 320, 0, 500, 240, 0, 0, 1]},
            "distortion_model": "fisheye_magic",
        },
        "just a string",
        {"image_width": 640, "image_height": 480, "camera_matrix": {"data": [500, 0, 320, 0, 500, 240, 0, 0, 1]},
         "distortion_coefficients": {"data": [0.1, 0.01, 0.0]}},  # OpenCV would assert deep inside
        {"image_width": 640.7, "image_height": 480, "camera_matrix": {"data": [500, 0, 320, 0, 500, 240, 0, 0, 1]}},
        {"image_width": 640, "image_height": 480, "camera_matrix": {"data": [500, 0, 320, 0, 500, 240, 0, 0, 0]}},
        {"image_width": 640, "image_height": 480, "camera_matrix": {"data": [500, 0, ".nan", 0, 500, 240, 0, 0, 1]}},
    ],
)
def test_bad_camera_info_is_a_clear_error(tmp_path, doc):
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(doc))
    with pytest.raises(CameraInfoError):
        load_camera_info(p)


def test_camera_info_as_ros2_topic_echo_prints_it_with_binning_and_roi(tmp_path):
    """`ros2 topic echo --once` output: sensor_msgs field names and a trailing `---`."""
    p = tmp_path / "echo.yaml"
    p.write_text("""header:
  stamp: {sec: 1, nanosec: 0}
  frame_id: camera
height: 960
width: 1280
distortion_model: plumb_bob
d: [0.0, 0.0, 0.0, 0.0, 0.0]
k: [1000.0, 0.0, 640.0, 0.0, 1000.0, 480.0, 0.0, 0.0, 1.0]
binning_x: 2
binning_y: 2
roi: {x_offset: 100, y_offset: 50, height: 800, width: 1000, do_rectify: false}
---
""")
    cam = load_camera_info(p)
    assert (cam.width, cam.height) == (500, 400)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (500.0, 500.0, 270.0, 215.0)


def test_real_calibrations_with_float_noise_residual_skew_or_scaled_k_are_accepted():
    from fd_active_recog.geometry.camera import intrinsics_from_dict

    for k in ([500, 0, 320, 1e-17, 500, 240, 0, 0, 1], [500, 0.3, 320, 0, 500, 240, 0, 0, 1],
              [1000, 0, 640, 0, 1000, 480, 0, 0, 2]):
        cam = intrinsics_from_dict({"width": 640, "height": 480, "k": k, "d": []})
        assert (cam.fx, cam.cx, cam.cy) == (500.0, 320.0, 240.0)
    with pytest.raises(CameraInfoError, match="skew"):
        intrinsics_from_dict({"width": 640, "height": 480, "k": [500, 5, 320, 0, 500, 240, 0, 0, 1]})


def test_yaml_errors_are_one_line(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("image_width: [640\nimage_height: 480\n")
    with pytest.raises(CameraInfoError) as err:
        load_camera_info(p)
    assert "\n" not in str(err.value) and "line" in str(err.value)


def test_missing_camera_info(tmp_path):
    with pytest.raises(CameraInfoError, match="not found"):
        load_camera_info(tmp_path / "nope.yaml")


def test_fov_camera():
    cam = intrinsics_for_fov(640, 480, 90)
    assert cam.fx == pytest.approx(320)


def test_models_are_centred_scaled_and_rotated(tmp_path):
    mesh = trimesh.creation.box(extents=[1.0, 2.0, 4.0])
    mesh.apply_translation([5, 5, 5])
    m = build_model("b", mesh, "x", size=0.2, up_axis="y")
    np.testing.assert_allclose(m.extents, [0.05, 0.2, 0.1], atol=1e-9)  # y (2) -> z, z (4) -> -y
    np.testing.assert_allclose(m.vertices.mean(axis=0), 0, atol=1e-9)
    assert m.radius == pytest.approx(np.linalg.norm([0.025, 0.1, 0.05]))
    mesh.export(tmp_path / "thing.stl")
    loaded = load_mesh_model(tmp_path / "thing.stl")
    assert loaded.name == "thing"
    np.testing.assert_allclose(loaded.centre, [5, 5, 5], atol=1e-6)


@pytest.mark.parametrize("suffix", ["stl", "ply", "off", "obj", "dae"])
def test_every_advertised_mesh_format_loads(tmp_path, suffix):
    mesh = trimesh.creation.box(extents=[0.1, 0.06, 0.04])
    path = tmp_path / f"brick.{suffix}"
    if suffix == "dae":  # COLLADA goes through pycollada, a declared dependency
        path.write_bytes(trimesh.exchange.dae.export_collada(mesh))
    else:
        mesh.export(path)
    m = load_mesh_model(path)
    assert m.name == "brick" and len(m.faces) == 12
    np.testing.assert_allclose(m.extents, [0.1, 0.06, 0.04], atol=1e-9)


def test_primitives():
    for kind, dims in [
        ("cone", {"radius": 0.05, "height": 0.1}),
        ("cube", {"size": 0.1}),
        ("cylinder", {"radius": 0.03, "height": 0.1}),
        ("triangular_prism", {"side": 0.1, "length": 0.1}),
        ("sphere", {"radius": 0.05}),
    ]:
        mesh = make_primitive(kind, **dims)
        assert mesh.is_watertight, kind
    with pytest.raises(ConfigError):
        make_primitive("dodecahedron")
    with pytest.raises(ConfigError, match="needs dimension"):
        make_primitive("cone", radius=1)


def test_hull_and_compound_primitives_are_closed_and_checked():
    hull = make_primitive("hull", points=[[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1], [0.02, 0.02, 0.02]])
    assert hull.is_watertight and hull.volume == pytest.approx(0.1**3 / 6)
    parts = [{"type": "box", "extents": [0.04, 0.06, 0.04], "offset": [-0.04, 0, 0]},
             {"type": "cylinder", "radius": 0.01, "height": 0.05, "offset": [0.02, 0, 0], "rotate_deg": [0, 90, 0]}]
    compound = make_primitive("compound", parts=parts)
    assert compound.is_watertight and compound.is_winding_consistent and compound.volume > 0
    # The cylinder turned onto x: the compound spans from the box's far face to the cylinder's end.
    assert compound.bounds[:, 0] == pytest.approx([-0.06, 0.045])
    for kind, dims, match in [
        ("hull", {"points": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]}, "span a volume"),
        ("hull", {"points": [[0, 0], [1, 0]]}, "points"),
        ("hull", {"points": "corners"}, "points"),
        ("hull", {"points": [[0, 0, 0]], "size": 1}, "only 'points'"),
        ("compound", {"parts": []}, "non-empty list"),
        ("compound", {"parts": [{"extents": [1, 1, 1]}]}, "type"),
        ("compound", {"parts": [{"type": "compound", "parts": parts}]}, "cannot be compounds"),
        ("compound", {"parts": [{"type": "box", "size": 0.1, "offset": [0, 0]}]}, "offset"),
        ("compound", {"parts": [{"type": "box", "size": -0.1}]}, "positive"),
    ]:
        with pytest.raises(ConfigError, match=match):
            make_primitive(kind, **dims)


def test_lookalike_pairs_are_closed_and_differ_only_by_their_feature():
    from fd_active_recog.objects.models import load_objects_config
    from fd_active_recog.paths import installed_config

    models = {m.name: m for m in load_objects_config(installed_config("lookalike_set.yaml"))[0]}
    # (plain, variant, volume of the feature: a groove, a slot in a square bar, a slot in a rod)
    features = [("block", "block_groove", 0.008 * 0.06 * 0.03), ("bar", "bar_fork", 0.008 * 0.04 * 0.05),
                ("rod", "rod_fork", 0.008 * 0.04 * 0.05)]
    for plain, variant, volume in features:
        a, b = models[plain], models[variant]
        assert a.closed and b.closed, (plain, variant)
        np.testing.assert_allclose(a.extents, b.extents, atol=1e-9)
        assert a.trimesh().volume - b.trimesh().volume == pytest.approx(volume, rel=0.05), variant


def test_bad_meshes(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        load_mesh_model(tmp_path / "missing.obj")
    (tmp_path / "junk.obj").write_text("this is not a mesh\n")
    with pytest.raises(MeshError):
        load_mesh_model(tmp_path / "junk.obj")
    (tmp_path / "x.txt").write_text("v 0 0 0\n")
    with pytest.raises(MeshError, match="unsupported"):
        load_mesh_model(tmp_path / "x.txt")


def test_default_config_loads_19_objects_of_plausible_size():
    models, settings = load_objects_config("config/objects.yaml")
    assert len(models) >= 19
    names = {m.name for m in models}
    assert {"cone", "cube", "cylinder", "triangular_prism", "sphere", "bunny", "duck", "teddy", "mug", "torus"} <= names
    for m in models:
        assert 0.10 <= m.extents.max() <= 0.25, (m.name, m.extents)
    assert settings["views"] == 320


def test_bad_configs(tmp_path):
    p = tmp_path / "c.yaml"
    for text in ["objects: []", "objects: [{mesh: a.obj}]", "objects: [{name: a}]", ": : :", "[1, 2]",
                 "objects: [{name: a, primitive: {type: cube, size: abc}}]",
                 "objects: [{name: a, primitive: [1, 2]}]",
                 "objects: [{name: a, primitive: {type: sphere, radius: -0.1}}]",
                 "objects: [{name: a, primitive: {type: box, extents: [0.1, 0.1]}}]",
                 "objects: [{name: a, primitive: {type: cube, size: 0.1}, size: -1}]",
                 "objects: [{name: a, primitive: {type: cube, size: 0.1}, scale: abc}]"]:
        p.write_text(text)
        with pytest.raises(ConfigError):
            load_objects_config(p)
    cube = "primitive: {type: cube, size: 0.1}"
    p.write_text(f"objects: [{{name: a, {cube}}}, {{name: a, {cube}}}]")
    with pytest.raises(ConfigError, match="duplicate"):
        load_objects_config(p)


def test_non_finite_vertices_are_refused():
    mesh = trimesh.creation.box()
    mesh.vertices[0, 0] = np.nan
    with pytest.raises(MeshError, match="non-finite"):
        build_model("nan", mesh, "x", size=0.1)
