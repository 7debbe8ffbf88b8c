"""V2VNet: shapes, the side check, gradients; cube_grid's order; soft_argmax_3d's values."""

from __future__ import annotations

import math

import pytest
import torch

from mvgnn.nn.v2v import V2VNet, cube_grid, soft_argmax_3d


@pytest.mark.parametrize("norm", ["batch", "group", "none"])
def test_v2v_shapes_and_gradients(norm):
    torch.manual_seed(0)
    net = V2VNet(5, 3, widths=(4, 8, 8), front_kernel=5, norm=norm)
    assert net.pooling_factor == 4
    x = torch.rand(2, 5, 8, 12, 4)  # any sides divisible by 4, not only cubes
    y = net(x)
    assert y.shape == (2, 3, 8, 12, 4)
    y.square().mean().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in net.parameters())
    # Every block takes part (the skips, the deepest level): non-zero weight gradients.
    for block in (*net.skips, net.middle, *net.decoders):
        assert block.body[0].weight.grad.abs().sum() > 0


def test_v2v_rejects_bad_sides_and_settings():
    net = V2VNet(15, 15, widths=(4, 8, 16))  # pools twice: sides must divide by 4
    with pytest.raises(ValueError, match="multiples of 4"):
        net(torch.zeros(1, 15, 8, 8, 10))
    with pytest.raises(ValueError, match="expected"):
        net(torch.zeros(1, 14, 8, 8, 8))
    with pytest.raises(ValueError, match="expected"):
        net(torch.zeros(15, 8, 8, 8))
    with pytest.raises(ValueError, match="front_kernel"):
        V2VNet(15, 15, front_kernel=4)
    with pytest.raises(ValueError, match="norm"):
        V2VNet(15, 15, norm="layer")
    with pytest.raises(ValueError, match="widths"):
        V2VNet(15, 15, widths=())


def test_cube_grid_order_and_extent():
    grid = cube_grid((3, 4, 5), (2000.0, 3000.0, 4000.0), centre=[10.0, 20.0, 30.0],
                     dtype=torch.float64)  # fmt: skip
    assert grid.shape == (60, 3)
    # Voxel (i, j, k) of a volume indexed [x, y, z] is row (i * 4 + j) * 5 + k.
    volume = torch.arange(60.0).view(3, 4, 5)
    i, j, k = 2, 1, 3
    row = int(volume[i, j, k])
    expected = [10.0 - 1000 + 1000 * i, 20.0 - 1500 + 1000 * j, 30.0 - 2000 + 1000 * k]
    torch.testing.assert_close(grid[row], torch.tensor(expected, dtype=torch.float64))
    torch.testing.assert_close(grid.min(0).values, torch.tensor([-990.0, -1480.0, -1970.0],
                               dtype=torch.float64))  # fmt: skip
    torch.testing.assert_close(grid.max(0).values, torch.tensor([1010.0, 1520.0, 2030.0],
                               dtype=torch.float64))  # fmt: skip
    with pytest.raises(ValueError, match="bins"):
        cube_grid(1, 2000.0)
    with pytest.raises(ValueError, match="size"):
        cube_grid(4, -1.0)


def test_soft_argmax_known_values():
    d = 4
    grid = cube_grid(d, 300.0, dtype=torch.float64)  # points at -150, -50, 50, 150 mm
    volumes = torch.full((2, 3, d, d, d), -1e4, dtype=torch.float64)
    # A single peak: the expectation is that voxel's centre.
    volumes[0, 0, 1, 2, 3] = 0.0
    # Two equal peaks: their midpoint.
    volumes[0, 1, 0, 0, 0] = 5.0
    volumes[0, 1, 3, 3, 3] = 5.0
    # Two peaks of logits a and b: weights e^a / (e^a + e^b) and e^b / (e^a + e^b).
    volumes[0, 2, 0, 1, 1] = 2.0
    volumes[0, 2, 0, 1, 2] = 0.0
    # Flat: the cube's centre.
    volumes[1] = 3.0
    out = soft_argmax_3d(volumes, grid)
    w = math.exp(2.0) / (math.exp(2.0) + 1.0)
    expected = torch.tensor(
        [
            [[-50.0, 50.0, 150.0], [0.0, 0.0, 0.0], [-150.0, -50.0, -50 * w + 50 * (1 - w)]],
            [[0.0, 0.0, 0.0]] * 3,
        ],
        dtype=torch.float64,
    )
    torch.testing.assert_close(out, expected, rtol=0, atol=1e-9)
    # beta sharpens: two peaks of logits 1 and 0 with beta = 50 give the first one.
    sharp = torch.full((1, 1, d, d, d), 0.0, dtype=torch.float64)
    sharp[0, 0, 3, 0, 0] = 1.0
    soft = soft_argmax_3d(sharp, grid, beta=1.0)
    hard = soft_argmax_3d(sharp, grid, beta=50.0)
    torch.testing.assert_close(hard[0, 0], grid[3 * 16], rtol=0, atol=1e-9)
    assert (soft[0, 0] - grid[3 * 16]).abs().max() > 50.0


def test_soft_argmax_per_item_grids_and_gradients():
    torch.manual_seed(0)
    d = 4
    base = cube_grid(d, 400.0, dtype=torch.float64)
    centres = torch.tensor([[0.0, 0.0, 0.0], [1000.0, -500.0, 900.0]], dtype=torch.float64)
    volumes = torch.randn(2, 3, d, d, d, dtype=torch.float64, requires_grad=True)
    per_item = soft_argmax_3d(volumes, base[None] + centres[:, None])
    shared = soft_argmax_3d(volumes, base)
    # The expectation is linear: moving a cube moves its points by the same amount.
    torch.testing.assert_close(per_item, shared + centres[:, None], rtol=0, atol=1e-9)
    assert torch.autograd.gradcheck(lambda v: soft_argmax_3d(v, base, beta=2.0), (volumes,))
    with pytest.raises(ValueError, match="grid"):
        soft_argmax_3d(volumes, base[:-1])
    with pytest.raises(ValueError, match="volumes"):
        soft_argmax_3d(volumes[0], base)
