"""Node features of the graph modules, read from a frame's 2D evidence.

Image-free, a node's "visual feature" is the evidence heatmap (15 canonical joints + the
centre channel) read at its pixel and at a few pixel offsets around it: a small local
descriptor of which body parts are where around that point. With a 2D backbone the same
call reads the backbone's feature maps instead (any :class:`FeatureSource`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.heatmaps import AnalyticHeatmaps, SigmaRule

__all__ = ["frame_features", "ring_offsets", "sample_descriptor"]


def ring_offsets(radii_px: Sequence[float], directions: int = 8) -> Tensor:
    """Offsets ``[K, 2]`` (px): the origin, then ``directions`` points on each ring."""
    offsets = [torch.zeros(1, 2)]
    angles = torch.arange(directions) * (2 * math.pi / directions)
    for r in radii_px:
        offsets.append(float(r) * torch.stack([angles.cos(), angles.sin()], dim=1))
    return torch.cat(offsets)


def sample_descriptor(source: FeatureSource, pixels: Tensor, offsets: Tensor | None) -> Tensor:
    """The features of ``source`` at ``pixels [V, N, 2]`` and at each offset around them.

    Returns ``[V, N, K C]`` (``K`` offsets including the origin; ``C`` source channels),
    ordered offset-major, in the dtype of the pixels.
    """
    if offsets is None or offsets.shape[0] == 1:
        return source.sample(pixels).to(pixels.dtype)
    v, n = pixels.shape[:2]
    k = offsets.shape[0]
    shifted = pixels[:, :, None, :] + offsets.to(pixels)[None, None]  # [V, N, K, 2]
    out = source.sample(shifted.reshape(v, n * k, 2)).to(pixels.dtype)  # [V, N K, C]
    return out.reshape(v, n, k * out.shape[-1])


# One fixed Gaussian width for every candidate: real detections carry no person grouping, so
# scale-adaptive widths (known for synthetic candidates only) would make the features of the
# training scenes differ from those of real frames.
MODEL_SIGMA = SigmaRule(adaptive=False)


def frame_features(frame: Frame) -> FeatureSource:
    """The frame's evidence as analytic heatmaps (the fast, rasterisation-free source), with
    the same fixed Gaussian width for synthetic and real candidates, in float32: the models'
    dtype, whose exponents take the fast matmul path float64 lacks, each feature within 4e-4
    of its value at this width (:class:`~mvgnn.data.heatmaps.AnalyticHeatmaps`); the shipped
    models score the same centre mAP as with float64 features, to 0.01."""
    return AnalyticHeatmaps(
        frame.evidence, frame.cameras.image_size, sigma=MODEL_SIGMA, dtype=torch.float32
    )
