"""Essential and fundamental matrices, epipolar lines and distances."""

from __future__ import annotations

import cv2
import pytest
import torch

from mvgnn.geometry import (
    Camera,
    epipolar_distance,
    epipolar_lines,
    essential_matrix,
    fundamental_matrix,
    point_line_distance,
    project,
    undistort_points,
)


def _hom(x: torch.Tensor) -> torch.Tensor:
    return torch.cat([x, torch.ones_like(x[..., :1])], dim=-1)


def _same_up_to_scale(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a / a.norm(), b / b.norm()
    return min((a - b).abs().max().item(), (a + b).abs().max().item())


def test_fundamental_constraint_on_true_correspondences(make_cameras, make_points):
    cams = make_cameras(2, seed=11)
    points = make_points(100)
    ideal = project(points, cams, distort=False)  # undistorted pixels [2, N, 2]
    F = fundamental_matrix(cams[0], cams[1])
    torch.testing.assert_close(F.norm(), torch.tensor(1.0, dtype=torch.float64))
    xa, xb = _hom(ideal[0]), _hom(ideal[1])
    residual = ((xb @ F) * xa).sum(-1) / (xa.norm(dim=-1) * xb.norm(dim=-1))
    assert residual.abs().amax() < 1e-12  # measured ~1e-20
    # A wrong correspondence does not satisfy it: the check above can fail.
    shuffled = ((xb.roll(1, 0) @ F) * xa).sum(-1) / (xa.norm(dim=-1) * xb.norm(dim=-1))
    assert shuffled.abs().amax() > 1e-6
    # Rank 2, and the epipoles are the projections of the other camera's centre.
    assert torch.linalg.matrix_rank(F) == 2
    e_b = _hom(project(cams[0].center[None], cams[1], distort=False)[0])
    assert (e_b @ F).abs().amax() < 1e-12


def test_fundamental_matches_cv2_eight_point(make_cameras, make_points):
    cams = make_cameras(2, seed=12, distortion=False)
    ideal = project(make_points(60), cams)
    F_cv, _ = cv2.findFundamentalMat(ideal[0].numpy(), ideal[1].numpy(), cv2.FM_8POINT)
    F = fundamental_matrix(cams[0], cams[1])
    # Measured ~1e-10 (unit-norm entries, up to sign).
    assert _same_up_to_scale(F, torch.from_numpy(F_cv)) < 1e-8


def test_essential_matrix_relation(make_cameras, make_points):
    cams = make_cameras(2, seed=13)
    E = essential_matrix(cams[0], cams[1])
    F = fundamental_matrix(cams[0], cams[1])
    # E = K_b^T F K_a up to scale; singular values (s, s, 0).
    assert _same_up_to_scale(E, cams[1].K.T @ F @ cams[0].K) < 1e-12
    sv = torch.linalg.svdvals(E)
    torch.testing.assert_close(sv[0], sv[1])
    assert sv[2] < 1e-12
    points = make_points(50)
    normalized = undistort_points(project(points, cams), cams)
    xa, xb = _hom(normalized[0]), _hom(normalized[1])
    assert ((xb @ E) * xa).sum(-1).abs().amax() < 1e-12


def test_distance_zero_for_correspondences(make_cameras, make_points):
    cams = make_cameras(2, seed=14)
    pixels = project(make_points(80), cams)  # observed, distorted
    d_px = epipolar_distance(pixels[0], pixels[1], cams[0], cams[1])
    d_n = epipolar_distance(pixels[0], pixels[1], cams[0], cams[1], normalized=True)
    assert d_px.shape == d_n.shape == (80,)
    assert d_px.amax() < 1e-6  # px; measured ~3e-13
    assert d_n.amax() < 1e-9
    # Without undistortion the distortion would show: the undistortion step matters.
    F = fundamental_matrix(cams[0], cams[1])
    raw = point_line_distance(pixels[1], epipolar_lines(pixels[0], F))
    assert raw.amax() > 0.1


def _rectified_pair(fy_b: float) -> tuple[Camera, Camera]:
    """Two parallel cameras 500 mm apart along x; view b has focal length fy_b in y."""
    eye = torch.eye(3, dtype=torch.float64)
    K_a = [[1000.0, 0, 500], [0, 1000.0, 400], [0, 0, 1]]
    K_b = [[1000.0, 0, 500], [0, fy_b, 400], [0, 0, 1]]
    cam_a = Camera.create(K_a, eye, [0.0, 0, 0], None, (1000, 800), dtype=torch.float64)
    cam_b = Camera.create(K_b, eye, [-500.0, 0, 0], None, (1000, 800), dtype=torch.float64)
    return cam_a, cam_b


def test_distance_known_values_hand_made():
    # Epipolar lines are rows. x_a = (600, 450) -> y_n = 0.05 -> in b the row v = 400 +
    # 2000 * 0.05 = 500, so x_b = (700, 510) is 10 px off; x_b's y_n = 0.055 -> in a the row
    # v = 455, so x_a is 5 px off. Mean 7.5 px; in normalised units 0.005 both ways.
    cam_a, cam_b = _rectified_pair(2000.0)
    x_a = torch.tensor([[600.0, 450.0]], dtype=torch.float64)
    x_b = torch.tensor([[700.0, 510.0]], dtype=torch.float64)
    expect = {(True, False): 7.5, (False, False): 10.0, (True, True): 0.005, (False, True): 0.005}
    for (symmetric, normalized), value in expect.items():
        d = epipolar_distance(x_a, x_b, cam_a, cam_b, symmetric=symmetric, normalized=normalized)
        torch.testing.assert_close(d, torch.tensor([value], dtype=torch.float64))
    # Swapping the views gives the other one-way distance.
    d_ba = epipolar_distance(x_b, x_a, cam_b, cam_a, symmetric=False)
    torch.testing.assert_close(d_ba, torch.tensor([5.0], dtype=torch.float64))
    # The lines themselves: unit normal, the row v = 500 in b.
    lines = epipolar_lines(x_a, fundamental_matrix(cam_a, cam_b))
    line = lines[0] * torch.sign(lines[0, 1])
    torch.testing.assert_close(line, torch.tensor([0.0, 1.0, -500.0], dtype=torch.float64))


def test_point_line_distance_any_scale():
    points = torch.tensor([[3.0, 4.0], [0.0, 0.0]], dtype=torch.float64)
    lines = torch.tensor(
        [[0.0, 2.0, -2.0], [3.0, 4.0, 10.0]], dtype=torch.float64
    )  # y=1; 3x+4y+10=0
    torch.testing.assert_close(
        point_line_distance(points, lines), torch.tensor([3.0, 2.0], dtype=torch.float64)
    )


@pytest.mark.parametrize("normalized", [False, True])
def test_pairwise_matches_elementwise(make_cameras, make_points, normalized):
    cams = make_cameras(2, seed=15)
    pixels = project(make_points(6), cams)
    x_a, x_b = pixels[0], pixels[1, :4] + 3.0
    matrix = epipolar_distance(x_a, x_b, cams[0], cams[1], pairwise=True, normalized=normalized)
    assert matrix.shape == (6, 4)
    for i in range(6):
        row = epipolar_distance(x_a[i].expand(4, 2), x_b, cams[0], cams[1], normalized=normalized)
        torch.testing.assert_close(matrix[i], row)
    # The true correspondences (shifted by 3 px here) are not at zero, the others further.
    true = epipolar_distance(pixels[0], pixels[1], cams[0], cams[1], pairwise=True)
    assert torch.diagonal(true).amax() < 1e-6
    assert (true + torch.eye(6, dtype=torch.float64) * 1e9).amin() > 1e-3


def test_batched_over_view_pairs(make_cameras, make_points):
    cams = make_cameras(4, seed=16)
    pixels = project(make_points(5), cams) + 2.0  # [V, N, 2], slightly off
    pairs = torch.combinations(torch.arange(4), 2)
    cam_a, cam_b = cams[pairs[:, 0]], cams[pairs[:, 1]]
    batched = epipolar_distance(
        pixels[pairs[:, 0]], pixels[pairs[:, 1]], cam_a, cam_b, pairwise=True
    )
    assert batched.shape == (6, 5, 5)
    for q, (i, j) in enumerate(pairs.tolist()):
        single = epipolar_distance(pixels[i], pixels[j], cams[i], cams[j], pairwise=True)
        torch.testing.assert_close(batched[q], single)
    F = fundamental_matrix(cam_a, cam_b)
    assert F.shape == (6, 3, 3)
    torch.testing.assert_close(F[2], fundamental_matrix(cams[0], cams[3]))


def test_float32_and_gradcheck(make_cameras, make_points):
    cams = make_cameras(2, seed=17)
    pixels = (
        project(make_points(20), cams) + torch.linspace(-5, 5, 20, dtype=torch.float64)[:, None]
    )
    d64 = epipolar_distance(pixels[0], pixels[1], cams[0], cams[1])
    cams32 = cams.to(torch.float32)
    d32 = epipolar_distance(pixels[0].float(), pixels[1].float(), cams32[0], cams32[1])
    assert d32.dtype == torch.float32
    torch.testing.assert_close(d32.double(), d64, rtol=0, atol=1e-2)  # px; measured ~1e-4

    x_a = pixels[0, :3].clone().requires_grad_()
    x_b = pixels[1, :3].clone().requires_grad_()
    t_b = cams.t[1].clone().requires_grad_()

    def distance(x_a, x_b, t_b):
        cam_b = Camera(cams.K[1], cams.R[1], t_b, cams.dist[1], cams.image_size[1])
        return epipolar_distance(x_a, x_b, cams[0], cam_b, iterations=8)

    assert torch.autograd.gradcheck(distance, (x_a, x_b, t_b))
    assert torch.autograd.gradcheck(
        lambda a, b: epipolar_distance(a, b, cams[0], cams[1], pairwise=True, normalized=True),
        (x_a, x_b),
    )


def test_bad_input_raises():
    cam_a, cam_b = _rectified_pair(1000.0)
    x = torch.zeros(3, 2, dtype=torch.float64)
    with pytest.raises(ValueError, match="same number"):
        epipolar_distance(x, x[:2], cam_a, cam_b)
    with pytest.raises(ValueError, match=r"x_b has shape \(3, 3\)"):
        epipolar_distance(x, torch.zeros(3, 3), cam_a, cam_b)
