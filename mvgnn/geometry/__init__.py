"""Batched multi-view geometry in torch: camera model, projection, epipolar geometry,
triangulation. Imports nothing else of mvgnn."""

from mvgnn.geometry.camera import Camera, CameraError, Rig

__all__ = ["Camera", "CameraError", "Rig"]
