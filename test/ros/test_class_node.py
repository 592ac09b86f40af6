"""The recognizer node's class answer (method C): `class_model` set, ~/recognize also says which
class the last view's silhouette belongs to; a bad model is reported and the object still answered."""

import pytest
from ros_harness import camera, recognizer

pytest.importorskip("fd_active_recog.classes.human")


@pytest.fixture(scope="module")
def class_model(tmp_path_factory):
    from fd_active_recog.classes.assets import makehuman_data_dir

    try:
        makehuman_data_dir()
    except Exception:  # noqa: BLE001 - the assets are an install-time download
        pytest.skip("the MakeHuman assets (anny wheel) are not installed")
    from fd_active_recog.classes.priors import human_family
    from fd_active_recog.classes.training import ClassTrainingParams, GalleryClass, train_class_model

    fam = human_family()
    gallery = [GalleryClass("slim", fam.validate({"weight": 0.05})),
               GalleryClass("heavy", fam.validate({"weight": 1.0}))]
    model = train_class_model("human", human_family, gallery,
                              ClassTrainingParams(poses=2, cameras=4, perturbations=4, features=200, trees=3, depth=8),
                              workers=1, progress=False)
    path = tmp_path_factory.mktemp("classmodel") / "model"
    model.save(path)
    return path


def test_the_answer_carries_the_class_of_the_last_view(ros, world, class_model):
    camera(ros, world, "duck")
    recognizer(ros, world, "-p", f"class_model:={class_model}")
    ok, doc = ros.trigger(timeout=120)
    assert doc["object"] == "duck", ros.logs()
    assert doc["class"] in ("slim", "heavy") and {c["class"] for c in doc["classes"]} <= {"slim", "heavy"}


def test_a_bad_class_model_is_reported_and_the_object_still_answered(ros, world, tmp_path):
    camera(ros, world, "duck")
    recognizer(ros, world, "-p", f"class_model:={tmp_path}")
    ok, doc = ros.trigger(timeout=120)
    assert doc["object"] == "duck"
    assert doc["class"] is None and "not a class model" in doc["class_error"]
