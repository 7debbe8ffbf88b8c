"""Reading per-view features at pixel positions: the one interface between 2D evidence and
the graph builders.

A :class:`FeatureSource` answers ``sample(pixels [V, N, 2]) -> [V, N, C]``: the feature of
view ``v`` at pixel ``pixels[v, n]`` (image pixels of the camera, OpenCV convention: the
centre of the top-left pixel is (0, 0)). Where the features come from (rendered heatmaps,
heatmaps evaluated analytically from keypoint candidates, a 2D backbone's feature maps) is
the source's business; the graph builders and the models only see this interface.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ["FeatureMaps", "FeatureSource", "query_layout", "sample_channels_first", "sample_reads"]


@runtime_checkable
class FeatureSource(Protocol):
    """Per-view features sampled at pixels."""

    @property
    def num_channels(self) -> int:
        """``C``, the feature width."""
        ...

    def sample(self, pixels: Tensor) -> Tensor:
        """Features at ``pixels [V, N, 2]`` (px) -> ``[V, N, C]``; zero outside the image."""
        ...


class FeatureMaps:
    """Dense per-view feature maps ``[V, C, h, w]`` covering images of ``image_size``.

    The maps may be coarser than the images (a backbone's stride, or heatmaps rendered at a
    lower resolution): pixel ``u`` of an image of width ``W`` maps to the feature-map column
    ``(u + 0.5) * w / W - 0.5`` (pixel centres aligned, as ``align_corners=False``).
    Sampling is bilinear; outside the map it reads zeros.

    Args:
        maps: ``[V, C, h, w]``.
        image_size: ``[V, 2]`` or ``[2]``: (width, height) in px of the images the maps cover.
    """

    def __init__(self, maps: Tensor, image_size: Tensor | tuple[int, int]):
        if maps.dim() != 4:
            raise ValueError(
                f"FeatureMaps: maps has shape {tuple(maps.shape)}, expected [V, C, h, w]"
            )
        size = torch.as_tensor(image_size, dtype=maps.dtype, device=maps.device)
        self.maps = maps
        self.image_size = size.expand(maps.shape[0], 2)

    @property
    def num_channels(self) -> int:
        return self.maps.shape[1]

    def sample(self, pixels: Tensor) -> Tensor:
        """Bilinear features at ``pixels [V, N, 2]`` (px) -> ``[V, N, C]`` (a view)."""
        return self.sample_channels_first(pixels).transpose(1, 2)

    def sample_channels_first(self, pixels: Tensor) -> Tensor:
        """:meth:`sample` as ``[V, C, N]``, the layout ``grid_sample`` gives."""
        if pixels.dim() != 3 or pixels.shape[0] != self.maps.shape[0] or pixels.shape[-1] != 2:
            raise ValueError(
                f"FeatureMaps.sample: pixels has shape {tuple(pixels.shape)}, expected "
                f"[{self.maps.shape[0]}, N, 2]"
            )
        # grid_sample's normalised coordinates with align_corners=False: -1 and +1 are the
        # outer edges of the border pixels, so (u + 0.5) / W * 2 - 1 in image pixels.
        grid = (pixels.to(self.maps.dtype) + 0.5) / self.image_size[:, None, :] * 2 - 1
        out = F.grid_sample(
            self.maps,
            grid[:, :, None, :],
            mode="bilinear",
            padding_mode="zeros",
            align_corners=False,
        )  # [V, C, N, 1]
        return out[..., 0]


def sample_channels_first(source: FeatureSource, pixels: Tensor) -> Tensor:
    """``source``'s features at ``pixels [V, N, 2]`` as ``[V, C, N]``: the source's own
    ``sample_channels_first`` where it has one (both sources here compute that layout, so a
    caller that wants another one permutes once instead of twice), else its ``sample``
    transposed (a view)."""
    channels_first = getattr(source, "sample_channels_first", None)
    if channels_first is not None:
        return channels_first(pixels)
    return source.sample(pixels).transpose(1, 2)


def query_layout(channels_first: Tensor, reads: int) -> Tensor:
    """Features ``[V, C, Q R]`` (``R`` reads of each of ``Q`` queries, query-major) in the
    layout of a query's node features: ``[Q, V, R C]`` (read-major), one copy."""
    views, channels, n = channels_first.shape
    queries = n // reads
    return (
        channels_first.view(views, channels, queries, reads)
        .permute(2, 0, 3, 1)
        .reshape(queries, views, reads * channels)
    )


def sample_reads(source: FeatureSource, pixels: Tensor, *, compiled: bool = False) -> Tensor:
    """``source``'s features at ``pixels [V, Q, R, 2]`` in the query layout ``[Q, V, R C]``:
    the source's own ``sample_reads`` where it has one (``compiled``: its compiled kernel,
    :meth:`~mvgnn.data.heatmaps.AnalyticHeatmaps.sample_reads`), else
    :func:`sample_channels_first` and :func:`query_layout`."""
    own = getattr(source, "sample_reads", None)
    if own is not None:
        return own(pixels, compiled=compiled)
    views, queries, reads = pixels.shape[:3]
    flat = pixels.reshape(views, queries * reads, 2)
    return query_layout(sample_channels_first(source, flat), reads)
