"""Database building, the file format, its errors, and safe rebuilding."""

import json
import zipfile

import numpy as np
import pytest

from fd_active_recog.errors import ConfigError, DatabaseError
from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.silhouette.database import FORMAT_VERSION, BuildSettings, build_database, load_database


def test_database_contents(small_db, models):
    db = small_db
    assert db.object_names == [m.name for m in models]
    assert len(db.view_object) == len(models) * 320
    assert db.S.shape == (len(db.view_object), 2 * db.K)
    assert (np.diff(db.cluster) >= 0).all()
    # every view lies within its cluster's radius
    d = np.linalg.norm(db.features - db.prototypes[db.cluster], axis=1)
    assert (d <= db.radii[db.cluster] + 1e-12).all()
    assert (db.lookup >= 0).all()
    for o in db.manifest["objects"]:
        assert len(o["mesh_hash"]) == 64 and o["distance"] > 0 and "camera" in o
    # K meets chi for every view (chi 0.5 render pixels)
    assert db.K == db.K_view.max()


def test_round_trip(tmp_path, small_db):
    p = tmp_path / "db.npz"
    small_db.save(p)
    db = load_database(p)
    np.testing.assert_array_equal(db.S, small_db.S)
    assert db.manifest == json.loads(json.dumps(small_db.manifest))


def test_missing_and_corrupt_files(tmp_path, small_db):
    with pytest.raises(DatabaseError, match="not found"):
        load_database(tmp_path / "none.npz")
    p = tmp_path / "db.npz"
    small_db.save(p)
    data = p.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(DatabaseError, match="corrupt"):
        load_database(tmp_path / "trunc.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(DatabaseError):
        load_database(tmp_path / "text.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(DatabaseError, match="not an fd_active_recog database"):
        load_database(tmp_path / "other.npz")


def rewrite_manifest(src, dst, change):
    with np.load(src) as npz:
        arrays = {k: npz[k] for k in npz.files}
    manifest = json.loads(arrays["manifest"].tobytes())
    change(manifest, arrays)
    arrays["manifest"] = np.frombuffer(json.dumps(manifest).encode(), np.uint8)
    np.savez(dst, **arrays)


def test_other_version_and_inconsistent_arrays(tmp_path, small_db):
    p = tmp_path / "db.npz"
    small_db.save(p)
    rewrite_manifest(p, tmp_path / "v.npz", lambda m, a: m.update(format_version=FORMAT_VERSION + 1))
    with pytest.raises(DatabaseError, match="format version"):
        load_database(tmp_path / "v.npz")
    rewrite_manifest(p, tmp_path / "k.npz", lambda m, a: m.update(K=m["K"] + 1))
    with pytest.raises(DatabaseError, match="corrupt"):
        load_database(tmp_path / "k.npz")

    def drop(m, a):
        del a["S"]

    rewrite_manifest(p, tmp_path / "s.npz", drop)
    with pytest.raises(DatabaseError, match="missing"):
        load_database(tmp_path / "s.npz")


def _set(key, value):
    return lambda m, a: a.__setitem__(key, value(a[key]))


@pytest.mark.parametrize("change", [
    lambda m, a: m.update(format_version=str(FORMAT_VERSION)),
    lambda m, a: m.pop("settings"),
    lambda m, a: m["objects"][0].pop("distance"),
    lambda m, a: m.update(objects=[]),
    lambda m, a: m["settings"].update(n_samples=8),
    _set("neighbours", lambda x: x[:-3]),
    _set("neighbours", lambda x: x + 10_000),
    _set("prototypes", lambda x: x[:, :2]),
    _set("radii", lambda x: x[:-1]),
    _set("cluster_start", lambda x: x[::-1]),
    _set("cluster", lambda x: x + 10_000),
    _set("K_view", lambda x: x[:-1]),
    _set("S", lambda x: np.zeros_like(x)),
], ids=["version-as-text", "no-settings", "object-without-distance", "no-objects", "n-samples", "short-neighbours",
        "neighbour-out-of-range", "2d-prototypes", "short-radii", "cluster-start-order", "cluster-out-of-range",
        "short-K-view", "empty-descriptors"])
def test_every_damaged_manifest_or_array_is_a_database_error(tmp_path, small_db, change):
    p = tmp_path / "db.npz"
    small_db.save(p)
    rewrite_manifest(p, tmp_path / "bad.npz", change)
    with pytest.raises(DatabaseError, match="bad.npz"):
        load_database(tmp_path / "bad.npz")


def test_a_manifest_that_is_not_json_bytes_or_a_folder(tmp_path, small_db):
    np.savez(tmp_path / "foreign.npz", manifest=np.array([1.5, 2.5]))
    with pytest.raises(DatabaseError, match="not an fd_active_recog database"):
        load_database(tmp_path / "foreign.npz")
    (tmp_path / "folder.npz").mkdir()
    with pytest.raises(DatabaseError, match="folder"):
        load_database(tmp_path / "folder.npz")


def test_damaged_member_is_detected(tmp_path, small_db):
    p = tmp_path / "db.npz"
    small_db.save(p)
    with zipfile.ZipFile(p) as z:
        info = z.getinfo("S.npy")
    raw = bytearray(p.read_bytes())
    start = info.header_offset + 30 + len(info.filename) + 200
    raw[start : start + 64] = b"\xff" * 64
    (tmp_path / "bad.npz").write_bytes(bytes(raw))
    with pytest.raises(DatabaseError):
        load_database(tmp_path / "bad.npz")


def test_failed_save_keeps_the_old_file(tmp_path, small_db, monkeypatch):
    p = tmp_path / "db.npz"
    small_db.save(p)
    before = p.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError):
        small_db.save(p)
    assert p.read_bytes() == before
    assert [f.name for f in tmp_path.iterdir()] == ["db.npz"]  # no temporary left behind


def test_saved_file_mode_follows_the_umask_or_the_old_file(tmp_path, small_db):
    import os
    import stat

    p = tmp_path / "db.npz"
    old = os.umask(0o022)
    try:
        small_db.save(p)
        assert stat.S_IMODE(p.stat().st_mode) == 0o644
        p.chmod(0o640)
        small_db.save(p)
        assert stat.S_IMODE(p.stat().st_mode) == 0o640
    finally:
        os.umask(old)


def test_build_errors(models):
    with pytest.raises(ConfigError):
        build_database([], view_sphere_for_count(80), progress=False)
    with pytest.raises(ConfigError, match="unique"):
        build_database([models[0], models[0]], view_sphere_for_count(80), progress=False)
    with pytest.raises(ConfigError):
        BuildSettings(n_samples=500)


def test_recluster_keeps_every_view(small_db):
    from fd_active_recog.silhouette.database import recluster

    db = recluster(small_db, 7)
    assert len(db.prototypes) <= 7 and db.manifest["settings"]["clusters"] == 7
    assert sorted(zip(db.view_object, db.view_index, strict=True)) == sorted(
        zip(small_db.view_object, small_db.view_index, strict=True)
    )
    row_a = db.lookup[1, 5]
    row_b = small_db.lookup[1, 5]
    np.testing.assert_array_equal(db.S[row_a], small_db.S[row_b])
    assert (np.diff(db.cluster) >= 0).all()


def test_models_are_rebuilt_from_the_manifest(small_db, models, tmp_path):
    import trimesh

    from fd_active_recog.objects.models import load_mesh_model, rebuild_models

    rebuilt = rebuild_models(small_db.manifest)
    assert [m.mesh_hash for m in rebuilt] == [m.mesh_hash for m in models]
    trimesh.creation.box(extents=[0.1, 0.1, 0.1]).export(tmp_path / "box.stl")
    db = build_database([load_mesh_model(tmp_path / "box.stl")], view_sphere_for_count(20), progress=False)
    trimesh.creation.box(extents=[0.2, 0.1, 0.1]).export(tmp_path / "box.stl")
    with pytest.raises(DatabaseError, match="changed"):
        rebuild_models(db.manifest)
