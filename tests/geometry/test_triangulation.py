"""Triangulation: DLT against OpenCV and known points, masks and weights, the robust
variant, the two-ray midpoint and the reprojection error."""

from __future__ import annotations

import cv2
import pytest
import torch

from mvgnn.geometry import (
    Camera,
    pixel_rays,
    project,
    reprojection_error,
    triangulate,
    triangulate_midpoint,
    triangulate_robust,
)


def _noise(shape, sigma: float, seed: int = 0) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return sigma * torch.randn(shape, generator=gen, dtype=torch.float64)


def _cv2_triangulate(pixels: torch.Tensor, cams: Camera) -> torch.Tensor:
    X = cv2.triangulatePoints(
        cams.projection_matrix[0].numpy(),
        cams.projection_matrix[1].numpy(),
        pixels[0].numpy().T,
        pixels[1].numpy().T,
    )
    return torch.from_numpy((X[:3] / X[3]).T)


def test_two_views_match_cv2_triangulate_points(make_cameras, make_points):
    cams = make_cameras(2, seed=22, distortion=False)
    points = make_points(50)
    pixels = project(points, cams)
    ours = triangulate(pixels, cams)
    assert ours.points.shape == (50, 3) and ours.valid.all()
    reference = _cv2_triangulate(pixels, cams)
    torch.testing.assert_close(ours.points, reference, rtol=0, atol=1e-6)  # measured ~2e-12 mm
    torch.testing.assert_close(ours.points, points, rtol=0, atol=1e-6)
    # With 0.5 px noise both are algebraic least squares, weighted differently (unit rows
    # here): measured 0.36 mm apart, while each is ~16 mm from the truth on this rig.
    noisy = pixels + _noise(pixels.shape, 0.5)
    ours, reference = triangulate(noisy, cams).points, _cv2_triangulate(noisy, cams)
    gap = (ours - reference).norm(dim=-1).amax()
    error = (reference - points).norm(dim=-1).amax()
    assert gap < 0.1 * error


@pytest.mark.parametrize("num_views", [3, 4, 5])
def test_exact_recovery_through_distorted_cameras(make_cameras, make_points, num_views):
    cams = make_cameras(num_views, seed=30 + num_views)
    points = make_points(40, seed=num_views)
    result = triangulate(project(points, cams), cams)
    torch.testing.assert_close(result.points, points, rtol=0, atol=1e-6)  # measured ~5e-12 mm
    assert result.valid.all()


def test_masked_or_zero_weight_view_changes_nothing(make_cameras, make_points):
    cams = make_cameras(4, seed=40)
    points = make_points(30)
    pixels = project(points, cams) + _noise((4, 30, 2), 1.0)
    others = triangulate(pixels[[0, 1, 3]], cams[[0, 1, 3]]).points
    corrupted = pixels.clone()
    corrupted[2] += 300.0
    weights = torch.ones(4, 30, dtype=torch.float64)
    weights[2] = 0.0
    mask = torch.ones(4, 30, dtype=torch.bool)
    mask[2] = False
    by_weight = triangulate(corrupted, cams, weights=weights).points
    by_mask = triangulate(corrupted, cams, mask=mask).points
    torch.testing.assert_close(by_weight, others, rtol=0, atol=1e-9)
    torch.testing.assert_close(by_mask, others, rtol=0, atol=1e-9)
    # Missing observations given as NaN, masked out: same result, nothing leaks.
    corrupted[2] = float("nan")
    torch.testing.assert_close(triangulate(corrupted, cams, mask=mask).points, others)
    # Non-finite pixels are dropped even without a mask.
    torch.testing.assert_close(triangulate(corrupted, cams).points, others)
    # And the corruption does matter when the view is used.
    used = triangulate(pixels + torch.tensor([0.0, 0.0, 300.0, 0.0])[:, None, None], cams)
    assert (used.points - others).norm(dim=-1).amin() > 1.0


def test_weights_act_as_confidences(make_cameras, make_points):
    cams = make_cameras(4, seed=41)
    points = make_points(20)
    pixels = project(points, cams) + _noise((4, 20, 2), 2.0, seed=1)
    plain = triangulate(pixels, cams).points
    # A common scale of the weights changes nothing.
    torch.testing.assert_close(
        triangulate(pixels, cams, weights=torch.full((4, 20), 3.0, dtype=torch.float64)).points,
        plain,
    )
    # Trusting view 0 a lot pulls the point onto view 0's ray.
    weights = torch.ones(4, 20, dtype=torch.float64)
    weights[0] = 100.0
    heavy = triangulate(pixels, cams, weights=weights).points
    err_plain = reprojection_error(plain, pixels, cams)[0]
    err_heavy = reprojection_error(heavy, pixels, cams)[0]
    assert (err_heavy < err_plain).all()
    assert err_heavy.amax() < 0.05 * err_plain.mean()


def test_too_few_views_give_nan_and_invalid(make_cameras, make_points):
    cams = make_cameras(3, seed=42)
    points = make_points(5)
    pixels = project(points, cams).requires_grad_()
    mask = torch.ones(3, 5, dtype=torch.bool)
    mask[1:, 0] = False  # point 0: one view
    mask[:, 1] = False  # point 1: none
    result = triangulate(pixels, cams, mask=mask)
    assert result.valid.tolist() == [False, False, True, True, True]
    assert torch.isnan(result.points[:2]).all()
    torch.testing.assert_close(result.points[2:], points[2:].detach(), rtol=0, atol=1e-6)
    # Gradients through the valid points stay finite; the invalid ones get none.
    result.points[result.valid].sum().backward()
    assert torch.isfinite(pixels.grad).all()
    assert (pixels.grad[:, :2] == 0).all()
    # A single view in the whole rig: every point invalid, no crash.
    single = triangulate(pixels.detach()[:1], cams[:1])
    assert not single.valid.any() and torch.isnan(single.points).all()


def test_batched_equals_looped_and_rig_per_frame(make_cameras, make_points):
    cams = make_cameras(3, seed=43)
    frames = torch.stack([make_points(6, seed=s) for s in range(4)])  # [T, N, 3]
    pixels = project(frames[:, None], cams) + _noise((4, 3, 6, 2), 1.0)  # [T, V, N, 2]
    batched = triangulate(pixels, cams)
    assert batched.points.shape == (4, 6, 3) and batched.valid.shape == (4, 6)
    for f in range(4):
        torch.testing.assert_close(batched.points[f], triangulate(pixels[f], cams).points)
    # A rig per frame: cameras [T, V].
    per_frame = Camera.stack([cams[v] for v in range(3)] * 4)
    per_frame = Camera(
        per_frame.K.reshape(4, 3, 3, 3),
        per_frame.R.reshape(4, 3, 3, 3),
        per_frame.t.reshape(4, 3, 3),
        per_frame.dist.reshape(4, 3, 5),
        per_frame.image_size.reshape(4, 3, 2),
    )
    torch.testing.assert_close(triangulate(pixels, per_frame).points, batched.points)


def test_float32_works(make_cameras, make_points):
    cams = make_cameras(4, seed=44)
    points = make_points(30)
    pixels = project(points, cams)
    result = triangulate(pixels.float(), cams.to(torch.float32))
    assert result.points.dtype == torch.float32
    # Measured ~1e-3 mm at 3-6 m (the per-point conditioning keeps float32 usable).
    torch.testing.assert_close(result.points.double(), points, rtol=0, atol=0.05)


def test_gradcheck_dlt(make_cameras, make_points):
    cams = make_cameras(3, seed=45)
    pixels = project(make_points(2), cams) + _noise((3, 2, 2), 1.0)
    pixels.requires_grad_()
    weights = torch.tensor([[1.0, 0.5], [0.7, 1.0], [0.2, 2.0]], dtype=torch.float64)
    weights.requires_grad_()
    assert torch.autograd.gradcheck(
        lambda p, w: triangulate(p, cams, weights=w, iterations=8).points, (pixels, weights)
    )


@pytest.mark.parametrize("num_bad", [1, 2])
def test_robust_removes_corrupted_views(make_cameras, make_points, num_bad):
    cams = make_cameras(5, seed=50)
    points = make_points(40)
    clean = project(points, cams) + _noise((5, 40, 2), 0.5, seed=2)
    corrupted = clean.clone()
    bad_views = [1, 3][:num_bad]
    shift = torch.tensor([120.0, -90.0], dtype=torch.float64)
    for v in bad_views:
        corrupted[v, ::2] += shift  # every other point corrupted in the bad views
    good = [v for v in range(5) if v not in bad_views]
    result = triangulate_robust(corrupted, cams, threshold=10.0)
    assert result.valid.all()
    expected_inliers = torch.ones(5, 40, dtype=torch.bool)
    expected_inliers[bad_views, ::2] = False
    assert torch.equal(result.inliers, expected_inliers)
    reference = triangulate(corrupted[good], cams[good]).points
    torch.testing.assert_close(result.points[::2], reference[::2], rtol=0, atol=1e-9)
    assert (result.errors[bad_views][:, ::2] > 10.0).all()
    # Plain DLT on the same data is pulled far off; the robust one stays at noise level.
    plain_error = (triangulate(corrupted, cams).points - points).norm(dim=-1)[::2]
    robust_error = (result.points - points).norm(dim=-1)[::2]
    assert robust_error.amax() < 0.2 * plain_error.amin()


def test_robust_marks_points_without_consensus(make_cameras, make_points):
    cams = make_cameras(3, seed=51)
    points = make_points(4)
    pixels = project(points, cams)
    pixels[0, 0] += 200.0
    pixels[1, 0] -= 200.0  # point 0: every pair disagrees
    mask = torch.ones(3, 4, dtype=torch.bool)
    mask[1:, 1] = False  # point 1: one view
    result = triangulate_robust(pixels, cams, mask=mask, threshold=5.0)
    assert result.valid.tolist() == [False, False, True, True]
    assert not result.inliers[:, :2].any()
    assert torch.isnan(result.points[:2]).all()
    torch.testing.assert_close(result.points[2:], points[2:], rtol=0, atol=1e-6)


def test_midpoint_of_intersecting_and_skew_rays(make_cameras, make_points):
    cams = make_cameras(2, seed=60)
    points = make_points(10)
    rays = pixel_rays(project(points, cams), cams)
    result = triangulate_midpoint(
        rays.origin[0], rays.direction[0], rays.origin[1], rays.direction[1]
    )
    torch.testing.assert_close(result.point, points, rtol=0, atol=1e-6)
    assert result.gap.amax() < 1e-6
    # Skew rays: the x axis, and a line along y through (3, 7, 5): closest points (3, 0, 0)
    # and (3, 0, 5); directions need not be unit.
    f64 = {"dtype": torch.float64}
    skew = triangulate_midpoint(
        torch.zeros(3, **f64),
        torch.tensor([2.0, 0, 0], **f64),
        torch.tensor([3.0, 7, 5], **f64),
        torch.tensor([0.0, -4, 0], **f64),
    )
    torch.testing.assert_close(skew.point, torch.tensor([3.0, 0, 2.5], **f64))
    torch.testing.assert_close(skew.gap, torch.tensor(5.0, **f64))


def test_reprojection_error_known_values(make_cameras, make_points):
    cams = make_cameras(3, seed=61)
    points = make_points(8)
    pixels = project(points, cams)
    assert reprojection_error(points, pixels, cams).amax() < 1e-9
    shifted = pixels + torch.tensor([3.0, 4.0], dtype=torch.float64)
    torch.testing.assert_close(
        reprojection_error(points, shifted, cams), torch.full((3, 8), 5.0, dtype=torch.float64)
    )


def test_bad_input_raises(make_cameras):
    cams = make_cameras(3)
    with pytest.raises(ValueError, match=r"expected \[\.\.\., V, N, 2\]"):
        triangulate(torch.zeros(3, 5, 3, dtype=torch.float64), cams)
    with pytest.raises(ValueError, match="single camera"):
        triangulate(torch.zeros(3, 5, 2, dtype=torch.float64), cams[0])
    with pytest.raises(ValueError, match="does not broadcast"):
        triangulate(torch.zeros(4, 5, 2, dtype=torch.float64), cams)
    with pytest.raises(ValueError, match="mask has dtype"):
        triangulate(torch.zeros(3, 5, 2, dtype=torch.float64), cams, mask=torch.ones(3, 5))
    with pytest.raises(ValueError, match=r"weights has shape \(2, 5\)"):
        triangulate(torch.zeros(3, 5, 2, dtype=torch.float64), cams, weights=torch.ones(2, 5))
