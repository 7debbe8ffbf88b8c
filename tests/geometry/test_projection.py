"""Projection, undistortion and pixel rays, against OpenCV and by round trips."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from mvgnn.geometry import (
    Camera,
    distort_normalized,
    pixel_rays,
    project,
    undistort_points,
    world_to_camera,
)


def _cv2_project(points: torch.Tensor, cam: Camera, distort: bool) -> np.ndarray:
    rvec, _ = cv2.Rodrigues(cam.R.numpy())
    dist = cam.dist.numpy() if distort else None
    pixels, _ = cv2.projectPoints(points.numpy(), rvec, cam.t.numpy(), cam.K.numpy(), dist)
    return pixels[:, 0, :]


@pytest.mark.parametrize("distort", [True, False])
def test_project_matches_cv2_project_points(make_cameras, make_points, distort):
    cams = make_cameras(4, seed=1)
    points = make_points(200)
    ours = project(points, cams, distort=distort)
    assert ours.shape == (4, 200, 2)
    for v in range(4):
        reference = _cv2_project(points, cams[v], distort)
        # Measured: ~3e-13 px in float64 (sub-1e-6 px is the requirement).
        np.testing.assert_allclose(ours[v].numpy(), reference, rtol=0, atol=1e-6)
    if distort:  # the distortion is there and noticeable, so the check above means something
        assert (ours - project(points, cams, distort=False)).norm(dim=-1).amax() > 1.0


def test_world_to_camera_and_depth(make_cameras, make_points):
    cams = make_cameras(3, seed=2)
    points = make_points(10)
    x_cam = world_to_camera(points, cams)
    expected = torch.einsum("vij,nj->vni", cams.R, points) + cams.t[:, None, :]
    torch.testing.assert_close(x_cam, expected)
    # [N, 3] points in [V] cameras take one [N, 3] x [3, 3 V] product; [1, N, 3] points the
    # batched one: the same coordinates.
    torch.testing.assert_close(x_cam, world_to_camera(points[None], cams))
    _, depth = project(points, cams, return_depth=True)
    torch.testing.assert_close(depth, x_cam[..., 2])
    assert (depth > 0).all()


def test_broadcasting_rule(make_cameras, make_points):
    cams = make_cameras(3, seed=3)
    points = make_points(7)
    looped = torch.stack([project(points, cams[v]) for v in range(3)])
    torch.testing.assert_close(project(points, cams), looped)
    # Per-view points [V, N, 3] with cameras [V]: view v's points through camera v.
    per_view = torch.stack([points, points + 10.0, points - 10.0])
    out = project(per_view, cams)
    for v in range(3):
        torch.testing.assert_close(out[v], project(per_view[v], cams[v]))
    # Frames [T, 1, N, 3] with cameras [V] -> [T, V, N, 2].
    frames = torch.stack([points, 2 * points])[:, None]
    out = project(frames, cams)
    assert out.shape == (2, 3, 7, 2)
    torch.testing.assert_close(out[1], project(2 * points, cams))


def test_bad_shapes_raise_clear_errors(make_cameras, make_points):
    cams = make_cameras(3)
    with pytest.raises(ValueError, match=r"points has shape \(5, 2\), expected \[\.\.\., N, 3\]"):
        project(torch.zeros(5, 2, dtype=torch.float64), cams)
    with pytest.raises(ValueError, match="does not broadcast"):
        project(torch.zeros(4, 5, 3, dtype=torch.float64), cams)
    with pytest.raises(ValueError, match="pixels has shape"):
        undistort_points(torch.zeros(5, 3, dtype=torch.float64), cams)


@pytest.mark.parametrize("iterations", [5, 20])
def test_undistort_matches_cv2_undistort_points(make_cameras, make_points, iterations):
    cams = make_cameras(3, seed=4)
    pixels = project(make_points(200), cams)
    ours = undistort_points(pixels, cams, iterations=iterations)
    ours_px = undistort_points(pixels, cams, iterations=iterations, return_pixels=True)
    criteria = (cv2.TERM_CRITERIA_COUNT, iterations, 0.0)
    for v in range(3):
        K, dist = cams.K[v].numpy(), cams.dist[v].numpy()
        src = pixels[v].numpy()[:, None, :]
        reference = cv2.undistortPoints(src, K, dist, criteria=criteria)[:, 0, :]
        reference_px = cv2.undistortPoints(src, K, dist, P=K, criteria=criteria)[:, 0, :]
        # The same fixed-point scheme: measured ~1e-16 (normalised), ~2e-13 px.
        np.testing.assert_allclose(ours[v].numpy(), reference, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ours_px[v].numpy(), reference_px, rtol=0, atol=1e-7)
    if iterations == 5:  # OpenCV's default (5 steps) is exactly what it does without criteria
        K, dist = cams.K[0].numpy(), cams.dist[0].numpy()
        default = cv2.undistortPoints(pixels[0].numpy()[:, None, :], K, dist)[:, 0, :]
        np.testing.assert_allclose(ours[0].numpy(), default, rtol=0, atol=1e-10)


def test_undistort_inverts_distortion(make_cameras, make_points):
    cams = make_cameras(4, seed=5)
    points = make_points(300)
    pixels = project(points, cams)
    ideal = project(points, cams, distort=False)
    undistorted_px = undistort_points(pixels, cams, return_pixels=True)
    # Measured (distortion up to ~19 px here): the default 20 steps leave ~2e-13 px, 10 steps
    # ~2e-12 px, 5 steps (OpenCV's default) ~4e-6 px.
    err_default = (undistorted_px - ideal).norm(dim=-1).amax()
    err_five = undistort_points(pixels, cams, iterations=5, return_pixels=True) - ideal
    assert err_default < 1e-9
    assert err_five.norm(dim=-1).amax() > err_default
    normalized = undistort_points(pixels, cams)
    redistorted = distort_normalized(normalized, cams.dist)
    expected = (pixels - cams.K[:, None, :2, 2]) / torch.diagonal(cams.K, dim1=-2, dim2=-1)[
        :, None, :2
    ]
    torch.testing.assert_close(redistorted, expected, rtol=0, atol=1e-9)


def test_a_rig_without_distortion_skips_the_steps_exactly(make_cameras, make_points, monkeypatch):
    import mvgnn.geometry.projection as projection

    cams = make_cameras(3, seed=7, distortion=False)
    assert not cams.has_distortion
    points = make_points(200)
    pixels = project(points, cams)
    for v in range(3):  # still OpenCV's projection
        np.testing.assert_allclose(pixels[v].numpy(), _cv2_project(points, cams[v], True),
                                   rtol=0, atol=1e-9)  # fmt: skip
    normalized = undistort_points(pixels, cams)
    # The skipped work gives the same values: the full formulas with zero coefficients.
    monkeypatch.setattr(Camera, "has_distortion", property(lambda self: True))
    assert torch.equal(project(points, cams), pixels)
    assert torch.equal(undistort_points(pixels, cams), normalized)
    assert projection.DEFAULT_UNDISTORT_ITERATIONS > 0
    # One distorted camera in the batch: all are distorted by their own coefficients.
    monkeypatch.undo()
    mixed = make_cameras(3, seed=7, distortion=True)
    mixed.dist[1:] = 0
    assert mixed.has_distortion
    projected = project(points, mixed)
    for v in range(3):
        reference = _cv2_project(points, mixed[v], True)
        np.testing.assert_allclose(projected[v].numpy(), reference, rtol=0, atol=1e-9)


def test_round_trip_ray_hits_the_point(make_cameras, make_points):
    cams = make_cameras(4, seed=6)
    points = make_points(100)
    rays = pixel_rays(project(points, cams), cams)
    assert rays.origin.shape == rays.direction.shape == (4, 100, 3)
    torch.testing.assert_close(rays.direction.norm(dim=-1), torch.ones(4, 100, dtype=torch.float64))
    torch.testing.assert_close(rays.origin[:, 0], cams.center)
    to_point = points - rays.origin
    along = (to_point * rays.direction).sum(-1)
    off_ray = (to_point - along[..., None] * rays.direction).norm(dim=-1)
    assert (along > 0).all()  # in front of the camera
    assert off_ray.amax() < 1e-6  # mm; measured ~3e-12


def test_float32_agrees_with_float64(make_cameras, make_points):
    cams64, points64 = make_cameras(3, seed=7), make_points(50)
    cams32, points32 = cams64.to(torch.float32), points64.float()
    px32 = project(points32, cams32)
    assert px32.dtype == torch.float32
    torch.testing.assert_close(px32.double(), project(points64, cams64), rtol=0, atol=1e-3)
    und32 = undistort_points(px32, cams32, return_pixels=True)
    assert und32.dtype == torch.float32
    torch.testing.assert_close(
        und32.double(), project(points64, cams64, distort=False), rtol=0, atol=1e-2
    )
    # Mixed inputs promote: float64 points through float32 cameras give float64.
    assert project(points64, cams32).dtype == torch.float64


def test_gradcheck_project_and_undistort(make_cameras, make_points):
    cams = make_cameras(2, seed=8)
    points = make_points(3).requires_grad_()
    t = cams.t.clone().requires_grad_()
    dist = cams.dist.clone().requires_grad_()

    def through(points, t, dist):
        cam = Camera(cams.K, cams.R, t, dist, cams.image_size)
        return project(points, cam)

    assert torch.autograd.gradcheck(through, (points, t, dist))
    pixels = project(points.detach(), cams).requires_grad_()
    assert torch.autograd.gradcheck(lambda p: undistort_points(p, cams, iterations=8), (pixels,))
