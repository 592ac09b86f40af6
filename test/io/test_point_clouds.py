"""Point-cloud files: PCD and .npy round trips, PLY through trimesh, PCL's own files, and one clear error per
kind of bad input."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fd_active_recog.errors import FdError
from fd_active_recog.io.point_clouds import PointCloudError, read_cloud, write_pcd

PCL_CONVERT = shutil.which("pcl_convert_pcd_ascii_binary")
needs_pcl = pytest.mark.skipif(PCL_CONVERT is None, reason="pcl-tools (pcl_convert_pcd_ascii_binary) not installed")

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, width=32)


def clouds(with_normals: bool):
    return st.integers(1, 40).flatmap(lambda n: st.tuples(
        arrays(np.float64, (n, 3), elements=finite),
        arrays(np.float64, (n, 3), elements=finite) if with_normals else st.none(),
    ))


def as_f4(a: np.ndarray) -> np.ndarray:
    return a.astype(np.float32).astype(np.float64)


def pcd_header(fields: str, size: str, type_: str, count: str, n: int, data: str) -> bytes:
    return (f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {type_}\nCOUNT {count}\n"
            f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n").encode()


# ---- round trips -------------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cloud=st.booleans().flatmap(clouds), binary=st.booleans())
def test_pcd_round_trip(tmp_path, cloud, binary):
    points, normals = cloud
    path = tmp_path / "c.pcd"
    write_pcd(path, points, normals, binary=binary)
    got_p, got_n = read_cloud(path)
    assert got_p.dtype == np.float64 and got_p.shape == points.shape
    np.testing.assert_array_equal(got_p, as_f4(points))
    if normals is None:
        assert got_n is None
    else:
        np.testing.assert_array_equal(got_n, as_f4(normals))


def test_written_header_is_pcd_v07_with_curvature(tmp_path):
    path = tmp_path / "c.pcd"
    write_pcd(path, np.zeros((2, 3)), np.ones((2, 3)), binary=False, curvature=np.array([0.5, 0.25]))
    text = path.read_text()
    assert "VERSION 0.7\n" in text
    assert "FIELDS x y z normal_x normal_y normal_z curvature\n" in text
    assert "TYPE F F F F F F F\n" in text and "SIZE 4 4 4 4 4 4 4\n" in text
    assert text.endswith("0.0 0.0 0.0 1.0 1.0 1.0 0.5\n0.0 0.0 0.0 1.0 1.0 1.0 0.25\n")
    write_pcd(path, np.zeros((2, 3)), binary=True)
    raw = path.read_bytes()
    assert b"FIELDS x y z\n" in raw and raw.endswith(b"DATA binary\n" + bytes(24))


def test_non_finite_rows_are_dropped(tmp_path):
    points = np.array([[0.0, 1, 2], [np.nan, 0, 0], [3, 4, 5], [0, np.inf, 0]])
    normals = np.array([[0.0, 0, 1], [0, 1, 0], [np.nan, np.nan, np.nan], [1, 0, 0]])
    for binary in (True, False):
        write_pcd(tmp_path / "c.pcd", points, normals, binary=binary)
        got_p, got_n = read_cloud(tmp_path / "c.pcd")
        np.testing.assert_array_equal(got_p, [[0, 1, 2], [3, 4, 5]])
        # Normals follow their points; a NaN normal of a finite point is kept as the file has it.
        np.testing.assert_array_equal(got_n, [[0, 0, 1], [np.nan, np.nan, np.nan]])


@pytest.mark.parametrize("columns", [3, 6])
def test_npy_round_trip(tmp_path, columns):
    arr = np.random.default_rng(1).normal(size=(7, columns))
    np.save(tmp_path / "c.npy", arr)
    points, normals = read_cloud(tmp_path / "c.npy")
    np.testing.assert_array_equal(points, arr[:, :3])
    if columns == 3:
        assert normals is None
    else:
        np.testing.assert_array_equal(normals, arr[:, 3:])


def test_npy_of_float32_or_ints_reads_as_float64(tmp_path):
    np.save(tmp_path / "c.npy", np.arange(12, dtype=np.int16).reshape(4, 3))
    points, _ = read_cloud(tmp_path / "c.npy")
    assert points.dtype == np.float64
    np.testing.assert_array_equal(points, np.arange(12).reshape(4, 3))


@pytest.mark.parametrize("encoding", ["ascii", "binary"])
def test_ply_mesh_through_trimesh_with_normals(tmp_path, encoding):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    path = tmp_path / "m.ply"
    path.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding=encoding, vertex_normal=True))
    points, normals = read_cloud(path)
    # trimesh writes float64 vertices in binary and ~8 decimals in ascii.
    np.testing.assert_allclose(points, mesh.vertices, atol=1e-7)
    np.testing.assert_allclose(normals, mesh.vertex_normals, atol=1e-7)
    assert len(points) == len(mesh.vertices)


@pytest.mark.parametrize("encoding", ["ascii", "binary"])
def test_ply_point_cloud_through_trimesh(tmp_path, encoding):
    pts = np.random.default_rng(2).uniform(-1, 1, size=(50, 3))
    path = tmp_path / "p.ply"
    path.write_bytes(trimesh.exchange.ply.export_ply(trimesh.PointCloud(pts), encoding=encoding))
    points, normals = read_cloud(path)
    np.testing.assert_allclose(points, pts, atol=1e-7)
    assert normals is None


def test_ply_vertices_after_a_face_element_big_endian(tmp_path):
    header = (b"ply\nformat binary_big_endian 1.0\ncomment faces first\nelement face 2\n"
              b"property list uchar int vertex_indices\nelement vertex 3\nproperty float x\nproperty double y\n"
              b"property float z\nproperty uchar red\nproperty float nx\nproperty float ny\nproperty float nz\n"
              b"end_header\n")
    faces = np.array([3], ">u1").tobytes() + np.array([0, 1, 2], ">i4").tobytes()
    faces += np.array([4], ">u1").tobytes() + np.array([0, 1, 2, 0], ">i4").tobytes()
    vdt = np.dtype([("x", ">f4"), ("y", ">f8"), ("z", ">f4"), ("r", "u1"), ("nx", ">f4"), ("ny", ">f4"),
                    ("nz", ">f4")])
    verts = np.array([(1, 2, 3, 9, 0, 0, 1), (4, 5, 6, 9, 0, 1, 0), (7, 8, 9, 9, 1, 0, 0)], vdt)
    (tmp_path / "v.ply").write_bytes(header + faces + verts.tobytes())
    points, normals = read_cloud(tmp_path / "v.ply")
    np.testing.assert_array_equal(points, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    np.testing.assert_array_equal(normals, [[0, 0, 1], [0, 1, 0], [1, 0, 0]])


def test_pcd_other_types_counts_and_padding(tmp_path):
    """Fields of other types, a COUNT > 1 histogram and a '_' padding field are skipped; F8 and ints convert."""
    dt = np.dtype([("rgb", "<u4"), ("x", "<f8"), ("hist", "<f4", (3,)), ("y", "<i2"), ("_", "u1"),
                   ("z", "<f4"), ("normal_x", "<f4"), ("normal_y", "<f4"), ("normal_z", "<f4")])
    rows = np.array([(7, 0.5, (1, 2, 3), -2, 0, 1.25, 1, 0, 0), (8, 1.5, (4, 5, 6), 3, 0, 2.5, 0, 1, 0)], dt)
    head = dict(fields="rgb x hist y _ z normal_x normal_y normal_z", size="4 8 4 2 1 4 4 4 4",
                type_="U F F I U F F F F", count="1 1 3 1 1 1 1 1 1", n=2)
    (tmp_path / "b.pcd").write_bytes(pcd_header(**head, data="binary") + rows.tobytes())
    ascii_rows = "7 0.5 1 2 3 -2 0 1.25 1 0 0\n8 1.5 4 5 6 3 0 2.5 0 1 0\n"
    (tmp_path / "a.pcd").write_bytes(pcd_header(**head, data="ascii") + ascii_rows.encode())
    for name in ("b.pcd", "a.pcd"):
        points, normals = read_cloud(tmp_path / name)
        np.testing.assert_array_equal(points, [[0.5, -2, 1.25], [1.5, 3, 2.5]])
        np.testing.assert_array_equal(normals, [[1, 0, 0], [0, 1, 0]])


@needs_pcl
@pytest.mark.parametrize("mode", ["0", "1"])
def test_pcl_reads_what_we_write_and_we_read_what_pcl_writes(tmp_path, mode):
    rng = np.random.default_rng(3)
    points, normals = rng.normal(size=(30, 3)), rng.normal(size=(30, 3))
    write_pcd(tmp_path / "ours.pcd", points, normals, binary=mode == "0")
    out = subprocess.run([PCL_CONVERT, str(tmp_path / "ours.pcd"), str(tmp_path / "pcl.pcd"), mode],
                         capture_output=True, text=True, check=True)
    out = out.stdout + out.stderr
    assert "Loaded a point cloud with 30 points" in out and "normal_x normal_y normal_z curvature" in out
    got_p, got_n = read_cloud(tmp_path / "pcl.pcd")
    # PCL's ascii writer keeps 7-8 significant digits.
    np.testing.assert_allclose(got_p, as_f4(points), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(got_n, as_f4(normals), rtol=1e-6, atol=1e-7)


# ---- errors ------------------------------------------------------------------------------------------------


def raises_naming(path: Path, pattern: str):
    """pytest.raises for a PointCloudError whose message names `path` and matches `pattern`."""
    return pytest.raises(PointCloudError, match=re.escape(str(path)) + ".*" + pattern)


@needs_pcl
def test_binary_compressed_is_refused_with_the_conversion(tmp_path):
    write_pcd(tmp_path / "c.pcd", np.ones((4, 3)))
    subprocess.run([PCL_CONVERT, str(tmp_path / "c.pcd"), str(tmp_path / "z.pcd"), "2"], capture_output=True,
                   check=True)
    with raises_naming(tmp_path / "z.pcd", "binary_compressed.*not supported.*pcl_convert_pcd_ascii_binary"):
        read_cloud(tmp_path / "z.pcd")


def test_binary_compressed_header_is_refused(tmp_path):
    path = tmp_path / "z.pcd"
    path.write_bytes(pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 1, "binary_compressed") + bytes(20))
    with raises_naming(path, "binary_compressed.*not supported"):
        read_cloud(path)


def test_errors_are_fd_errors():
    assert issubclass(PointCloudError, FdError)


def test_missing_file(tmp_path):
    with raises_naming(tmp_path / "nope.pcd", "not found"):
        read_cloud(tmp_path / "nope.pcd")


@pytest.mark.parametrize("name", ["c.xyz", "c", "c.pcd.gz"])
def test_unknown_extension(tmp_path, name):
    (tmp_path / name).write_text("1 2 3\n")
    with raises_naming(tmp_path / name, "unknown point-cloud format.*\\.npy, \\.pcd, \\.ply"):
        read_cloud(tmp_path / name)


def test_extension_is_case_insensitive(tmp_path):
    write_pcd(tmp_path / "C.PCD", np.ones((2, 3)))
    assert read_cloud(tmp_path / "C.PCD")[0].shape == (2, 3)


GOOD = dict(fields="x y z", size="4 4 4", type_="F F F", count="1 1 1", n=1, data="ascii")


@pytest.mark.parametrize(("header", "pattern"), [
    (b"VERSION 0.7\nFIELDS x y z\n", "no DATA line"),
    (pcd_header(**{**GOOD, "size": "4 4"}), "3 FIELDS but 2 SIZE"),
    (pcd_header(**{**GOOD, "type_": "F F Q"}), "field 'z' has TYPE Q with SIZE 4"),
    (pcd_header(**{**GOOD, "size": "4 4 3"}), "field 'z' has TYPE F with SIZE 3"),
    (pcd_header(**{**GOOD, "count": "1 2 1"}), "field 'y' has COUNT 2, expected 1"),
    (pcd_header(**{**GOOD, "data": "text"}), "DATA 'text'; expected ascii or binary"),
    (pcd_header(**{**GOOD, "fields": "x y w"}), "no 'z' field"),
    (pcd_header(**{**GOOD, "fields": "x y z normal_x", "size": "4 4 4 4", "type_": "F F F F",
                   "count": "1 1 1 1"}), "only some of normal_x normal_y normal_z"),
    (pcd_header(**GOOD).replace(b"POINTS 1", b"POINTS one"), "must be integers"),
    (pcd_header(**GOOD).replace(b"POINTS 1", b"POINTS 2"), "WIDTH 1 x HEIGHT 1 != POINTS 2"),
    (b"FIELDS x y z\nTYPE F F F\nDATA ascii\n", "SIZE and TYPE lines are required"),
    (b"SIZE 4\nTYPE F\nDATA ascii\n", "no FIELDS line"),
    (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n\xff\xfe\nDATA ascii\n", "non-text bytes"),
])
def test_malformed_pcd_header(tmp_path, header, pattern):
    path = tmp_path / "bad.pcd"
    path.write_bytes(header + b"1 2 3\n")
    with raises_naming(path, pattern):
        read_cloud(path)


def test_truncated_binary_pcd(tmp_path):
    path = tmp_path / "t.pcd"
    path.write_bytes(pcd_header(**{**GOOD, "n": 3, "data": "binary"}) + bytes(30))
    with raises_naming(path, "truncated PCD data \\(30 bytes after the header, 3 points of 12 bytes need 36\\)"):
        read_cloud(path)


@pytest.mark.parametrize(("body", "pattern"), [
    (b"1 2 3\n4 5\n", "has 5 values, expected 2 points x 3 values = 6"),
    (b"1 2 3\n4 five 6\n", "not a number"),
])
def test_bad_ascii_pcd_data(tmp_path, body, pattern):
    path = tmp_path / "a.pcd"
    path.write_bytes(pcd_header(**{**GOOD, "n": 2}) + body)
    with raises_naming(path, pattern):
        read_cloud(path)


@pytest.mark.parametrize("data", ["ascii", "binary"])
def test_empty_pcd(tmp_path, data):
    path = tmp_path / "e.pcd"
    path.write_bytes(pcd_header(**{**GOOD, "n": 0, "data": data}))
    with raises_naming(path, "empty point cloud \\(0 points\\)"):
        read_cloud(path)


def test_cloud_of_only_nan_points_is_empty(tmp_path):
    write_pcd(tmp_path / "n.pcd", np.full((3, 3), np.nan))
    with raises_naming(tmp_path / "n.pcd", "empty point cloud \\(none of its 3 points has finite coordinates\\)"):
        read_cloud(tmp_path / "n.pcd")


@pytest.mark.parametrize(("array", "pattern"), [
    (np.zeros((4, 4)), "shape \\(N, 3\\) or \\(N, 6\\), got shape \\(4, 4\\)"),
    (np.zeros(3), "got shape \\(3,\\)"),
    (np.array([["a", "b", "c"]]), "of dtype <U1"),
])
def test_npy_wrong_shape_or_dtype(tmp_path, array, pattern):
    np.save(tmp_path / "w.npy", array)
    with raises_naming(tmp_path / "w.npy", pattern):
        read_cloud(tmp_path / "w.npy")


def test_npy_that_is_not_an_array(tmp_path):
    (tmp_path / "x.npy").write_text("not numpy")
    with raises_naming(tmp_path / "x.npy", "not a readable .npy array"):
        read_cloud(tmp_path / "x.npy")


def test_empty_npy(tmp_path):
    np.save(tmp_path / "e.npy", np.zeros((0, 3)))
    with raises_naming(tmp_path / "e.npy", "empty point cloud"):
        read_cloud(tmp_path / "e.npy")


PLY_HEAD = "ply\nformat {fmt} 1.0\nelement vertex {n}\n{props}end_header\n"
XYZ = "property float x\nproperty float y\nproperty float z\n"


@pytest.mark.parametrize(("text", "pattern"), [
    ("solid x\n", "does not start with 'ply'"),
    ("ply\nformat ascii 1.0\nelement vertex 1\n", "no end_header line"),
    (PLY_HEAD.format(fmt="binary_middle_endian", n=1, props=XYZ) + "1 2 3\n", "format 'binary_middle_endian'"),
    (PLY_HEAD.format(fmt="ascii", n=1, props=XYZ + "property quad w\n") + "1 2 3 4\n",
     "property 'w' has unknown type"),
    (PLY_HEAD.format(fmt="ascii", n=1, props=XYZ + "bogus line\n") + "1 2 3\n", "header line 'bogus line'"),
    ("ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n3 0 1 2\n",
     "no vertex element"),
    (PLY_HEAD.format(fmt="ascii", n=1, props="property float x\nproperty float y\n") + "1 2\n",
     "no 'z' property"),
    (PLY_HEAD.format(fmt="ascii", n=1, props=XYZ + "property float nx\n") + "1 2 3 4\n", "only some of nx ny nz"),
    (PLY_HEAD.format(fmt="ascii", n=3, props=XYZ) + "1 2 3\n4 5 6\n", "fewer than the 3 vertices"),
    (PLY_HEAD.format(fmt="ascii", n=2, props=XYZ) + "1 2 3\n4 5 x\n", "malformed \\(ragged or not numbers\\)"),
    (PLY_HEAD.format(fmt="binary_little_endian", n=2, props=XYZ) + "\0" * 12, "truncated PLY data"),
    (PLY_HEAD.format(fmt="ascii", n=0, props=XYZ), "empty point cloud"),
])
def test_bad_ply(tmp_path, text, pattern):
    path = tmp_path / "bad.ply"
    path.write_bytes(text.encode())
    with raises_naming(path, pattern):
        read_cloud(path)


@pytest.mark.parametrize(("points", "normals", "curvature", "pattern"), [
    (np.zeros((3, 2)), None, None, "points must have shape \\(N, 3\\), got \\(3, 2\\)"),
    (np.zeros((0, 3)), None, None, "empty point cloud"),
    (np.zeros((3, 3)), np.zeros((2, 3)), None, "normals must have the points' shape \\(3, 3\\), got \\(2, 3\\)"),
    (np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(2), "curvature must have shape \\(3,\\), got \\(2,\\)"),
    (np.zeros((3, 3)), None, np.zeros(3), "only written along with normals"),
])
def test_write_pcd_refuses_bad_shapes(tmp_path, points, normals, curvature, pattern):
    path = tmp_path / "w.pcd"
    with raises_naming(path, pattern):
        write_pcd(path, points, normals, curvature=curvature)
    assert not path.exists()
