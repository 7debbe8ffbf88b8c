"""A small V2V-style 3D CNN and the 3D soft-argmax (VoxelPose's pose regression network).

:class:`V2VNet` is the encoder-decoder of VoxelPose's ``V2VNet`` (Moon et al.'s V2V-PoseNet
as VoxelPose uses it) with configurable, small widths: a front convolution, residual 3D
blocks, one max-pool per encoder level, a transposed convolution per decoder level, a residual
skip connection at every resolution, and a 1x1x1 output convolution. ``widths`` sets the
channels per resolution (VoxelPose: a 32-wide front and levels 64, 128); with ``L + 1``
widths the volume is pooled ``L`` times, so its side must be divisible by ``2^L``.

:func:`soft_argmax_3d` turns the output volumes into points: a softmax over the voxels and
the expectation of the voxel centres under it (VoxelPose's ``SoftArgmaxLayer``).
:func:`cube_grid` gives the voxel centres of a cube, in the order both use.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

__all__ = ["NORMS", "V2VNet", "cube_grid", "soft_argmax_3d"]

#: The normalisation layers :class:`V2VNet` can use after each convolution.
NORMS = ("batch", "group", "none")


def _norm(kind: str, channels: int) -> nn.Module:
    if kind == "batch":
        return nn.BatchNorm3d(channels)
    if kind == "group":
        # Up to 8 groups that divide the width: independent of the batch (one person at a time).
        groups = max(g for g in range(1, 9) if channels % g == 0)
        return nn.GroupNorm(groups, channels)
    return nn.Identity()


class _ConvBlock(nn.Sequential):
    """Conv3d (same padding) -> norm -> ReLU."""

    def __init__(self, in_channels: int, out_channels: int, kernel: int, norm: str):
        super().__init__(
            nn.Conv3d(in_channels, out_channels, kernel, padding=kernel // 2, bias=norm == "none"),
            _norm(norm, out_channels),
            nn.ReLU(inplace=True),
        )


class _ResBlock(nn.Module):
    """Two 3x3x3 convolutions plus a skip (a 1x1x1 convolution where the widths differ)."""

    def __init__(self, in_channels: int, out_channels: int, norm: str):
        super().__init__()
        bias = norm == "none"
        self.body = nn.Sequential(
            nn.Conv3d(in_channels, out_channels, 3, padding=1, bias=bias),
            _norm(norm, out_channels),
            nn.ReLU(inplace=True),
            nn.Conv3d(out_channels, out_channels, 3, padding=1, bias=bias),
            _norm(norm, out_channels),
        )
        if in_channels == out_channels:
            self.skip: nn.Module = nn.Identity()
        else:
            self.skip = nn.Sequential(
                nn.Conv3d(in_channels, out_channels, 1, bias=bias), _norm(norm, out_channels)
            )

    def forward(self, x: Tensor) -> Tensor:
        return torch.relu(self.body(x) + self.skip(x))


class _Upsample(nn.Sequential):
    """Transposed 2x2x2 convolution of stride 2 -> norm -> ReLU."""

    def __init__(self, in_channels: int, out_channels: int, norm: str):
        super().__init__(
            nn.ConvTranspose3d(in_channels, out_channels, 2, stride=2, bias=norm == "none"),
            _norm(norm, out_channels),
            nn.ReLU(inplace=True),
        )


class V2VNet(nn.Module):
    """Volumes ``[B, in_channels, D1, D2, D3]`` -> volumes ``[B, out_channels, D1, D2, D3]``.

    Args:
        in_channels: input channels (e.g. 15 fused joint heatmaps).
        out_channels: output channels (one volume per joint).
        widths: channels at each resolution, full resolution first; ``len(widths) - 1``
            poolings by 2, so each side must be divisible by :attr:`pooling_factor`.
        front_kernel: kernel of the first convolution (VoxelPose: 7; odd).
        norm: ``"batch"`` (VoxelPose), ``"group"`` or ``"none"`` after each convolution.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        widths: Sequence[int] = (16, 32, 64),
        front_kernel: int = 3,
        norm: str = "batch",
    ):
        super().__init__()
        widths = [int(w) for w in widths]
        if not widths or min(widths) < 1 or in_channels < 1 or out_channels < 1:
            raise ValueError(
                f"V2VNet: widths {widths}, in_channels {in_channels} and out_channels "
                f"{out_channels} must be positive (at least one width)"
            )
        if front_kernel < 1 or front_kernel % 2 == 0:
            raise ValueError(f"V2VNet: front_kernel {front_kernel} must be odd and positive")
        if norm not in NORMS:
            raise ValueError(f"V2VNet: norm {norm!r} is not one of {NORMS}")
        self.in_channels = int(in_channels)
        self.widths = widths
        self.front = nn.Sequential(
            _ConvBlock(in_channels, widths[0], front_kernel, norm),
            _ResBlock(widths[0], widths[0], norm),
        )
        levels = range(1, len(widths))
        self.skips = nn.ModuleList(_ResBlock(widths[i - 1], widths[i - 1], norm) for i in levels)
        self.encoders = nn.ModuleList(_ResBlock(widths[i - 1], widths[i], norm) for i in levels)
        self.middle = _ResBlock(widths[-1], widths[-1], norm)
        self.decoders = nn.ModuleList(_ResBlock(widths[i], widths[i], norm) for i in levels)
        self.upsamples = nn.ModuleList(_Upsample(widths[i], widths[i - 1], norm) for i in levels)
        self.pool = nn.MaxPool3d(2)
        self.output = nn.Conv3d(widths[0], out_channels, 1)

    @property
    def pooling_factor(self) -> int:
        """Each side of the input must be divisible by this (``2^(len(widths) - 1)``)."""
        return 2 ** (len(self.widths) - 1)

    def forward(self, volumes: Tensor) -> Tensor:
        if volumes.dim() != 5 or volumes.shape[1] != self.in_channels:
            raise ValueError(
                f"V2VNet: volumes has shape {tuple(volumes.shape)}, expected "
                f"[B, {self.in_channels}, D1, D2, D3]"
            )
        sides = tuple(volumes.shape[2:])
        if any(s == 0 or s % self.pooling_factor for s in sides):
            raise ValueError(
                f"V2VNet: the volume sides {sides} must be positive multiples of "
                f"{self.pooling_factor} (widths {self.widths} pool {len(self.widths) - 1} times)"
            )
        x = self.front(volumes)
        skipped = []
        for skip, encoder in zip(self.skips, self.encoders, strict=True):
            skipped.append(skip(x))
            x = encoder(self.pool(x))
        x = self.middle(x)
        for level in reversed(range(len(self.decoders))):
            x = self.upsamples[level](self.decoders[level](x)) + skipped[level]
        return self.output(x)


def cube_grid(
    bins: int | Sequence[int],
    size: float | Sequence[float],
    centre: Tensor | Sequence[float] | None = None,
    *,
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """The voxel centres ``[D1 D2 D3, 3]`` of an axis-aligned cube (VoxelPose's
    ``compute_grid``): per axis ``bins`` points from ``centre - size / 2`` to ``centre + size
    / 2`` inclusive (spacing ``size / (bins - 1)``), flattened with x slowest and z fastest,
    the order of ``volume.flatten(-3)`` for a volume indexed ``[..., x, y, z]``.

    Args:
        bins: points per axis (one value or three; each >= 2).
        size: the cube's extent per axis (mm; one value or three).
        centre: ``[3]`` (mm); the origin if None.
    """
    bins = [int(bins)] * 3 if isinstance(bins, int) else [int(b) for b in bins]
    sizes = [float(s) for s in torch.as_tensor(size, dtype=torch.float64).reshape(-1)]
    sizes = sizes * 3 if len(sizes) == 1 else sizes
    if len(bins) != 3 or min(bins) < 2:
        raise ValueError(f"cube_grid: bins {bins} must be one or three integers >= 2")
    if len(sizes) != 3 or min(sizes) <= 0:
        raise ValueError(f"cube_grid: size {sizes} must be one or three positive lengths")
    axes = [
        torch.linspace(-s / 2, s / 2, b, dtype=torch.float64)
        for s, b in zip(sizes, bins, strict=True)
    ]
    grid = torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1).reshape(-1, 3)
    if centre is not None:
        grid = grid + torch.as_tensor(centre, dtype=torch.float64).reshape(3)
    return grid.to(dtype)


def soft_argmax_3d(volumes: Tensor, grid: Tensor, beta: float = 1.0) -> Tensor:
    """The expected voxel centre under a softmax over each volume's voxels.

    Args:
        volumes: ``[B, J, D1, D2, D3]`` scores (any real values).
        grid: the voxel centres, ``[D1 D2 D3, 3]`` shared by the batch or ``[B, D1 D2 D3, 3]``
            one cube per item, in the order of ``volumes.flatten(2)`` (see :func:`cube_grid`).
        beta: the softmax's inverse temperature (VoxelPose: 100).

    Returns:
        points ``[B, J, 3]`` in the grid's units, differentiable in ``volumes`` (and ``grid``).
    """
    if volumes.dim() != 5:
        raise ValueError(
            f"soft_argmax_3d: volumes has shape {tuple(volumes.shape)}, expected [B, J, D1, D2, D3]"
        )
    b, j = volumes.shape[:2]
    voxels = volumes.shape[2] * volumes.shape[3] * volumes.shape[4]
    if grid.shape not in ((voxels, 3), (b, voxels, 3)):
        raise ValueError(
            f"soft_argmax_3d: grid has shape {tuple(grid.shape)}, expected [{voxels}, 3] or "
            f"[{b}, {voxels}, 3] for volumes {tuple(volumes.shape)}"
        )
    weights = torch.softmax(beta * volumes.reshape(b, j, voxels), dim=-1)
    return torch.matmul(weights, grid.to(weights.dtype))
