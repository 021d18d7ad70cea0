"""Inference (the Predictor API): Predictor, fast exact path, yaw search, pose suggestions.

    from o2o_core.inference import Predictor, Prediction, PoseSuggestion
    pred = Predictor.from_checkpoint(path, device="auto", dtype="fp32")   # or Predictor.default(task)
    res = pred.predict(scene_xyz, object_xyz, yaw_samples=8)
    poses = pred.suggest_poses(res, scene_xyz, object_xyz, top_k=5, min_distance=0.05)

Modules: predictor.py (the API), seed_scoring.py (fast and reference seed scoring),
fast_kernel.py + folding.py (the fast exact Conv_object), three_nn.py (exact 3-NN),
yaw.py, poses.py (NMS, start poses), normals.py (PCA normals), inputs.py (validation),
calibration.py (calibrated scores and their ``<weights>.calibration.json`` sidecar).  Its benchmarks (``o2o bench``, the micro-benchmarks) are in
:mod:`o2o_core.benchmarks`.
"""

from o2o_core.inference.poses import PoseSuggestion
from o2o_core.inference.predictor import Prediction, Predictor

__all__ = ["Predictor", "Prediction", "PoseSuggestion"]
