"""The small human gallery the class tests train once (method C): three well separated phenotypes."""

from fd_active_recog.classes.training import ClassTrainingParams

SMALL = ClassTrainingParams(poses=6, cameras=8, perturbations=8, features=400, trees=6, depth=14)
GALLERY = {"thin_tall": {"weight": 0.05, "height": 0.95}, "heavy_short": {"weight": 0.98, "height": 0.1},
           "child": {"age": 0.1}}
