"""Fixtures of the depth tests."""

import pytest
import trimesh
from depth_helpers import CAMERA, depth_view, rotation

from fd_active_recog.depth.cloud import back_project, oriented_cloud


@pytest.fixture(scope="session")
def box_cloud():
    mesh = trimesh.creation.box((0.12, 0.08, 0.06))
    return oriented_cloud(back_project(depth_view(mesh, rotation(3)), CAMERA))
