"""Checkpoints saved before the modules took their network from a ``net:`` config.

Such a file holds the network's settings among the module's own hyperparameters
(``hidden_channels``, ``num_layers``, ...) and, for the MLP-Baseline, a class that is now a
config of :class:`~mvgnn.models.crg.CRGModule`. :func:`upgraded` rewrites its hyperparameters
into today's (``net: {_target_, ...}``); the state dict is the same. :func:`mvgnn.checkpoints.
load_module` applies it, so a module a user trained before loads as it did;
``experiments/convert_checkpoints.py`` applied it once to the shipped files.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["converted_hparams", "is_legacy", "upgraded"]

# Old hyperparameter keys that were the network's, per class, and the net target.
_CRG_KEYS = ("hidden_channels", "visual_embed", "coord_embed", "score_embed", "num_layers",
             "edge_hidden", "head_hidden", "view_mean_embed")  # fmt: skip
_NETS = {
    "mvgnn.models.mmg.MMGModule": (
        "mvgnn.models.mmg.MMGNet",
        ("hidden_channels", "num_layers", "edge_in_classifier"),
    ),
    "mvgnn.models.crg.CRGModule": ("mvgnn.models.crg.CRGNet", _CRG_KEYS),
    "mvgnn.models.mlp_baseline.MLPBaselineModule": (
        "mvgnn.models.mlp_baseline.MLPBaselineNet",
        ("num_views", "hidden_channels", "num_layers", "crg"),
    ),
    "mvgnn.models.prg.PRGModule": (
        "mvgnn.models.prg.PRGNet",
        (
            "hidden_channels",
            "visual_embed",
            "joint_embed",
            "coord_embed",
            "cross_layers",
            "skeleton_layers",
            "head_hidden",
        ),
    ),
    "mvgnn.models.volumetric.VolumetricPoseModule": (
        "mvgnn.nn.v2v.V2VNet",
        ("widths", "front_kernel", "norm"),
    ),
    "mvgnn.models.volumetric_detector.VolumetricPersonDetector": (
        "mvgnn.nn.v2v.V2VNet",
        ("widths", "front_kernel", "norm"),
    ),
}
# The class of an old file, told by hyperparameters only that class took (the old code's table).
_OLD_HPARAMS_OF = {
    "mvgnn.models.mmg.MMGModule": ("matcher", "symmetric_distance", "balanced_bce"),
    "mvgnn.models.crg.CRGModule": ("edge_hidden", "score_embed"),
    "mvgnn.models.mlp_baseline.MLPBaselineModule": ("num_views", "crg"),
    "mvgnn.models.prg.PRGModule": ("initial_estimator", "skeleton_layers", "joint_embed"),
    "mvgnn.models.volumetric.VolumetricPoseModule": ("cube_size", "softmax_beta"),
    "mvgnn.models.volumetric_detector.VolumetricPersonDetector": ("max_people", "nms_voxels"),
}
# The classes the converted files hold (the MLP-Baseline is CRG's system with its own net).
_NEW_CLASS = {"mvgnn.models.mlp_baseline.MLPBaselineModule": "mvgnn.models.crg.CRGModule"}


def converted_hparams(cls: str, hparams: dict) -> dict:
    """The hyperparameters of a module of class ``cls`` saved by the old code, with the
    network's keys moved into ``net``."""
    target, keys = _NETS[cls]
    old = dict(hparams)
    net = {"_target_": target}
    for key in keys:
        if key in old:
            net[key] = old.pop(key)
    if cls == "mvgnn.models.mmg.MMGModule" and old.get("matcher") != "learned":
        net = None  # a baseline matcher has no network
    if cls == "mvgnn.models.prg.PRGModule":  # the two switches were the widths 8 and 16
        net["prior_embed"] = 8 if old.pop("prior_features", True) else 0
        net["camera_embed"] = 16 if old.pop("camera_features", True) else 0
    return {**old, "net": net}


def is_legacy(checkpoint: Mapping) -> bool:
    """Whether ``checkpoint`` was saved before the ``net:`` configs (no ``net`` among the
    hyperparameters of a class that has one)."""
    hparams = checkpoint.get("hyper_parameters")
    return (
        isinstance(hparams, Mapping) and "net" not in hparams and _old_class(checkpoint) is not None
    )


def _old_class(checkpoint: Mapping) -> str | None:
    recorded = checkpoint.get("mvgnn_module")
    if isinstance(recorded, str) and recorded in _NETS:
        return recorded
    hparams = checkpoint.get("hyper_parameters") or {}
    told = [c for c, keys in _OLD_HPARAMS_OF.items() if any(k in hparams for k in keys)]
    return told[0] if len(told) == 1 else None


def upgraded(checkpoint: dict) -> dict:
    """``checkpoint`` with today's hyperparameters and class where it is a legacy one
    (:func:`is_legacy`), else itself."""
    if not is_legacy(checkpoint):
        return checkpoint
    cls = _old_class(checkpoint)
    out = dict(checkpoint)
    out["hyper_parameters"] = converted_hparams(cls, dict(checkpoint["hyper_parameters"]))
    out["mvgnn_module"] = _NEW_CLASS.get(cls, cls)
    return out
