"""The heatmaps rasterised on a grid: :func:`render_heatmaps` (see :mod:`mvgnn.data.heatmaps`)."""

from __future__ import annotations

import math

import torch
from torch import Tensor

from mvgnn.data.features import FeatureMaps
from mvgnn.data.frame import Evidence2D
from mvgnn.data.heatmaps import candidates as heatmap_candidates
from mvgnn.data.heatmaps.candidates import NUM_CHANNELS, SigmaRule, cut_exp

# Elements of one chunk of the [chunk, h w] intermediate of a render: bounds the memory at
# 64 MB whatever the frame holds.
_CHUNK_ELEMENTS = 1 << 23


def render_heatmaps(
    evidence: Evidence2D,
    image_size: Tensor | tuple[int, int],
    *,
    stride: int = 4,
    sigma: SigmaRule | None = None,
    dtype: torch.dtype = torch.float32,
) -> FeatureMaps:
    """Heatmaps ``[V, 16, h, w]`` of the candidates, rendered at ``1 / stride`` resolution.

    Args:
        evidence: canonical15 evidence of ``V`` views.
        image_size: ``[V, 2]`` or ``[2]``: (width, height) px of each view's image.
        stride: image px per heatmap cell; ``h = ceil(max H / stride)``,
            ``w = ceil(max W / stride)``.
        sigma: the per-candidate width rule (:class:`SigmaRule`, VoxelPose's by default).
        dtype: of the maps.

    Cell ``(i, j)`` of view ``v`` holds ``H[v, c]`` at the image pixel where
    :class:`~mvgnn.data.features.FeatureMaps` puts that cell's centre, ``u = (j + 0.5) W_v
    / w - 0.5`` (``= stride j + (stride - 1) / 2`` when ``stride`` divides ``W_v``), so
    sampling the result reads ``H`` up to the bilinear interpolation error.
    """
    heatmap_candidates.check_evidence(evidence, "render_heatmaps")
    if int(stride) != stride or stride < 1:
        raise ValueError(f"render_heatmaps: stride {stride} must be a positive integer")
    num_views = evidence.num_views
    size = heatmap_candidates.image_sizes(image_size, num_views, "render_heatmaps")
    w = math.ceil(float(size[:, 0].max()) / stride)
    h = math.ceil(float(size[:, 1].max()) / stride)
    # Cell centres in each view's image px (FeatureMaps' alignment): [V, w] and [V, h].
    cols = (torch.arange(w, dtype=torch.float64) + 0.5) * (size[:, :1] / w) - 0.5
    rows = (torch.arange(h, dtype=torch.float64) + 0.5) * (size[:, 1:] / h) - 0.5
    xy, score, sig, view, channel = heatmap_candidates.all_candidates(evidence, sigma)
    maps = torch.zeros(num_views * NUM_CHANNELS, h * w, dtype=dtype)
    target = view * NUM_CHANNELS + channel
    chunk = max(1, _CHUNK_ELEMENTS // (h * w))
    for start in range(0, xy.shape[0], chunk):
        part = slice(start, start + chunk)
        inv = 1.0 / (2.0 * sig[part].to(torch.float64) ** 2)
        # exp(-(dx^2 + dy^2) / 2 s^2) = exp(-dx^2 / 2 s^2) exp(-dy^2 / 2 s^2): one row and
        # one column of exponentials per candidate, their outer product for the window.
        gx = cut_exp(-((cols[view[part]] - xy[part, :1]) ** 2) * inv[:, None])
        gy = cut_exp(-((rows[view[part]] - xy[part, 1:]) ** 2) * inv[:, None])
        gy = gy * score[part, None]
        blobs = (gy[:, :, None] * gx[:, None, :]).to(dtype).view(-1, h * w)  # [k, h w]
        maps.scatter_reduce_(0, target[part, None].expand(-1, h * w), blobs, "amax")
    return FeatureMaps(maps.view(num_views, NUM_CHANNELS, h, w), size.to(dtype))
