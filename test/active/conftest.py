"""Fixtures of the active-recognition tests: spheres, a cylinder and the bunny, in a small database."""


import pytest
from active_helpers import prim

from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import load_mesh_model, resolve_mesh_path
from fd_active_recog.silhouette.database import BuildSettings, build_database


@pytest.fixture(scope="module")
def active_models():
    return [
        prim("sphere", type="sphere", radius=0.05),
        prim("big_sphere", type="sphere", radius=0.08),
        prim("cylinder", type="cylinder", radius=0.05, height=0.16),
        load_mesh_model(resolve_mesh_path("pybullet_data://bunny.obj"), scale=0.09),
    ]


@pytest.fixture(scope="module")
def active_db(active_models):
    settings = BuildSettings(chi=0.5, clusters=10)
    return build_database(active_models, view_sphere_for_count(320), settings, progress=False)
