"""Batched multi-view geometry in torch: camera model, projection, epipolar geometry,
triangulation, and the checks that a rig is at human scale and in millimetres
(:mod:`mvgnn.geometry.sanity`). Imports nothing else of mvgnn."""

from mvgnn.geometry.camera import Camera, CameraError, Rig, look_at_rotation
from mvgnn.geometry.epipolar import (
    epipolar_distance,
    epipolar_distance_from_matrix,
    epipolar_lines,
    essential_matrix,
    fundamental_matrix,
    point_line_distance,
)
from mvgnn.geometry.projection import (
    Rays,
    distort_normalized,
    in_image,
    pixel_rays,
    project,
    undistort_points,
    world_to_camera,
)
from mvgnn.geometry.sanity import (
    BudgetError,
    RigCheck,
    RigScaleError,
    RigWarning,
    check_budget,
    check_rig,
)
from mvgnn.geometry.triangulation import (
    MidpointTriangulation,
    RobustTriangulation,
    Triangulation,
    reprojection_error,
    triangulate,
    triangulate_midpoint,
    triangulate_robust,
)

__all__ = [
    "BudgetError",
    "Camera",
    "CameraError",
    "MidpointTriangulation",
    "Rays",
    "Rig",
    "RigCheck",
    "RigScaleError",
    "RigWarning",
    "RobustTriangulation",
    "Triangulation",
    "check_budget",
    "check_rig",
    "distort_normalized",
    "epipolar_distance",
    "epipolar_distance_from_matrix",
    "epipolar_lines",
    "essential_matrix",
    "fundamental_matrix",
    "in_image",
    "look_at_rotation",
    "pixel_rays",
    "point_line_distance",
    "project",
    "reprojection_error",
    "triangulate",
    "triangulate_midpoint",
    "triangulate_robust",
    "undistort_points",
    "world_to_camera",
]
