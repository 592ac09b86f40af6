"""Shared fixtures: a few models, a small database built once, a camera."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from fd_active_recog.geometry.camera import intrinsics_for_fov  # noqa: E402
from fd_active_recog.geometry.viewsphere import view_sphere_for_count  # noqa: E402
from fd_active_recog.objects.models import (  # noqa: E402
    load_mesh_model,
    load_objects_config,
    model_from_entry,
    resolve_mesh_path,
)
from fd_active_recog.silhouette.database import BuildSettings, build_database  # noqa: E402


@pytest.fixture(scope="session")
def camera():
    return intrinsics_for_fov(640, 480, 60.0)


@pytest.fixture(scope="session")
def models():
    bunny = load_mesh_model(resolve_mesh_path("pybullet_data://bunny.obj"), scale=0.09)
    duck = load_mesh_model(resolve_mesh_path("pybullet_data://duck.obj"), scale=0.09)
    return [
        bunny,
        duck,
        model_from_entry({"name": "cube", "primitive": {"type": "cube", "size": 0.1}}, Path(".")),
        model_from_entry({"name": "cone", "primitive": {"type": "cone", "radius": 0.05, "height": 0.14}}, Path(".")),
        model_from_entry(
            {"name": "prism", "primitive": {"type": "triangular_prism", "side": 0.1, "length": 0.16}}, Path(".")
        ),
    ]


@pytest.fixture(scope="session")
def small_db(models):
    return build_database(models, view_sphere_for_count(320), BuildSettings(chi=0.5, clusters=20), progress=False)


@pytest.fixture()
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A folder with a small objects config and its database, for the node tests."""
    from ros_harness import OBJECTS

    d = tmp_path_factory.mktemp("ros")
    (d / "objects.yaml").write_text(OBJECTS)
    models, _ = load_objects_config(d / "objects.yaml")
    db = build_database(models, view_sphere_for_count(320), BuildSettings(chi=0.5, clusters=20), progress=False)
    db.save(d / "db.npz")
    return d


@pytest.fixture()
def ros(tmp_path):
    """A DDS domain of this test's own, closed (every node stopped) at the end."""
    from ros_harness import RosSession

    session = RosSession(tmp_path)
    yield session
    session.close()


@pytest.fixture(scope="session")
def class_model_dir(tmp_path_factory):
    """A small human class model (test/class_gallery.py), trained once per run (method C)."""
    from class_gallery import GALLERY, SMALL

    from fd_active_recog.classes.assets import makehuman_data_dir
    from fd_active_recog.classes.priors import human_family
    from fd_active_recog.classes.training import GalleryClass, train_class_model

    try:
        makehuman_data_dir()
    except Exception:  # noqa: BLE001 - the assets are an install-time download
        pytest.skip("the MakeHuman assets (anny wheel) are not installed")
    fam = human_family()
    gallery = [GalleryClass(n, fam.validate(s)) for n, s in GALLERY.items()]
    model = train_class_model("human", human_family, gallery, SMALL, workers=2, progress=False)
    d = tmp_path_factory.mktemp("classes") / "model"
    model.save(d)
    return d
