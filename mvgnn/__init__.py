"""mvgnn: graph-based multi-view multi-person 3D human pose estimation.

Implements Wu et al., "Graph-Based 3D Multi-Person Pose Estimation Using Multi-View Images"
(ICCV 2021) on PyTorch Geometric. Sub-packages import lazily: ``import mvgnn`` is cheap, and
the user-facing names below load their modules on first use::

    import mvgnn

    frames = mvgnn.UserFrames("rig.yaml", "openpose_json/")  # read one frame at a time
    pipeline = mvgnn.PosePipeline.shipped(rig=frames)         # the default chain, this rig
    for found in pipeline.stream(frames):                     # poses [P, 15, 3] mm, ...
        ...
"""

__version__ = "0.1.0"

# name -> module: resolved on first access (PEP 562), so the console scripts start fast.
_LAZY = {
    "PosePipeline": "mvgnn.pipeline",
    "FramePoses": "mvgnn.pipeline",
    "build_pipeline": "mvgnn.pipeline",
    "UserFrames": "mvgnn.data.user_frames",
    "load_user_frames": "mvgnn.data.user_frames",
    "open_detections": "mvgnn.data.readers",
    "read_detections": "mvgnn.data.readers",
    "read_poses": "mvgnn.io",
    "read_rig": "mvgnn.data.readers",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mvgnn' has no attribute {name!r}")
