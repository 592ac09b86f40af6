"""Fixtures of the silhouette tests."""

import pytest

from fd_active_recog.geometry.viewsphere import view_sphere_for_count
from fd_active_recog.objects.models import build_model, make_primitive
from fd_active_recog.silhouette.database import BuildSettings, build_database


@pytest.fixture(scope="module")
def look_alikes():
    """A cube and a box 20 % longer: at 80 views their nearest stored silhouettes often swap."""
    objects = [build_model("cube", make_primitive("box", extents=[0.1, 0.1, 0.1]), "p"),
               build_model("box", make_primitive("box", extents=[0.1, 0.1, 0.12]), "p")]
    db = build_database(objects, view_sphere_for_count(80), BuildSettings(chi=0.5, clusters=5), progress=False)
    return objects, db
