"""The O2O-Afford network, its ablation and baselines (the model interface; docs/architecture.md).

    from o2o_core.models import build_model, METHODS, PRESETS, Preset
    model = build_model("ours", preset="small", task="placement")
    logits = model(scene_xyz, scene_normals, object_xyz, query_idx)   # [B, q]

Modules (sizes: o2o_core/presets.py, torch-free): layers.py (shared MLPs), pointnet2.py (Enc_scene,
Enc_object), heads.py (Conv_object, Dec_critic), baselines.py, affordance.py (the model),
inputs.py (validation).
"""

from o2o_core.presets import PRESETS, Preset, get_preset

from .affordance import METHODS, MODEL_VERSION, AffordanceModel


def build_model(method: str = "ours", preset: "str | Preset | dict" = "small",
                task: str = "placement") -> AffordanceModel:
    """A freshly initialised :class:`AffordanceModel`; ValueError on an unknown method/preset/task."""
    return AffordanceModel(method, get_preset(preset), task)


__all__ = ["AffordanceModel", "METHODS", "MODEL_VERSION", "PRESETS", "Preset", "build_model", "get_preset"]
