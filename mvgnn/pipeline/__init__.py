"""The whole method on one frame: localise people, estimate their initial poses, refine them.

:class:`PosePipeline` chains the stages of the paper (figure 2): a matcher (MMG, or the
epipolar / ground-truth baselines) gives coarse centres, an optional refiner (CRG or the
MLP-Baseline) refines them, an initial-pose estimator (:mod:`mvgnn.models.estimators`) gives
each person's pose and an optional PRG refines it. Every stage is a module the user picked;
the pipeline only passes results along and times each stage.

:func:`build_pipeline` makes one from config keys (:data:`PIPELINE_KEYS`); the default chain
is the pipeline preset ``default`` (``conf/pipeline/default.yaml``, the one place that names
it: :func:`default_settings`). The clustering threshold a chain chooses on synthetic scenes of
the rig (``threshold: auto``) is cached on disk (:func:`threshold_cache_dir`), so building a
chain for a rig a second time loads its modules and nothing more.

The package's modules, each importing only those above it here (chain's
:meth:`PosePipeline.shipped` imports build when it runs):

* :mod:`~mvgnn.pipeline.records`: :class:`FramePoses`, the people of one frame.
* :mod:`~mvgnn.pipeline.settings`: the chain's keys, the presets, ``checkpoints.yaml``.
* :mod:`~mvgnn.pipeline.threshold`: ``threshold: auto``, its scenes and its cache.
* :mod:`~mvgnn.pipeline.chain`: :class:`PosePipeline`, one frame or a stream.
* :mod:`~mvgnn.pipeline.build`: :func:`build_pipeline`, the chain from its settings.
"""

from mvgnn.checkpoints import shipped_checkpoint
from mvgnn.pipeline.build import build_pipeline, pipeline_device
from mvgnn.pipeline.chain import OUTSIDE_SPACE_MM, PosePipeline
from mvgnn.pipeline.records import FramePoses
from mvgnn.pipeline.settings import (
    DEFAULT_PIPELINE,
    PIPELINE_KEYS,
    REFINERS,
    checkpoint_settings,
    default_settings,
    pipeline_settings,
    preset_chain,
    preset_settings,
    resolve_checkpoints,
)
from mvgnn.pipeline.threshold import (
    CACHE_ENV,
    THRESHOLD_CACHE_VERSION,
    ValidationScenes,
    choose_threshold,
    threshold_cache_dir,
)

__all__ = [
    "CACHE_ENV",
    "DEFAULT_PIPELINE",
    "OUTSIDE_SPACE_MM",
    "PIPELINE_KEYS",
    "REFINERS",
    "THRESHOLD_CACHE_VERSION",
    "FramePoses",
    "PosePipeline",
    "ValidationScenes",
    "build_pipeline",
    "checkpoint_settings",
    "choose_threshold",
    "default_settings",
    "pipeline_device",
    "pipeline_settings",
    "preset_chain",
    "preset_settings",
    "resolve_checkpoints",
    "shipped_checkpoint",
    "threshold_cache_dir",
]
