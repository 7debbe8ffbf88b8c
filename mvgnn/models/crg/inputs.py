"""CRG's node inputs: what each view says about a 3D query point.

:func:`query_tensors` reads them as dense tensors (the search's path, through the dense
network); :func:`query_batch` as one frame's query graphs (training); :func:`candidate_rays`
are the rays of a frame's 2D centre candidates, which seed searches and training queries.
"""

from __future__ import annotations

import torch
from torch import Tensor

from mvgnn.data.features import FeatureSource, sample_reads
from mvgnn.data.frame import Frame
from mvgnn.data.graphs import QueryGraphs, query_graphs
from mvgnn.data.heatmaps import CENTRE_CHANNEL
from mvgnn.geometry import in_image, pixel_rays, project
from mvgnn.models.descriptors import frame_features

__all__ = ["candidate_rays", "query_batch", "query_tensors"]


def candidate_rays(frame: Frame) -> tuple[Tensor, Tensor]:
    """The rays of every 2D centre candidate of ``frame``'s evidence: ``origins [C, 3]`` and
    unit ``directions [C, 3]`` (mm, world, the cameras' dtype)."""
    ev = frame.evidence
    pixels = ev.centres[:, None, :2].to(frame.cameras.dtype)
    rays = pixel_rays(pixels, frame.cameras[ev.centre_view])
    return rays.origin[:, 0], rays.direction[:, 0]


def query_batch(
    frame: Frame,
    points: Tensor,
    offsets: Tensor,
    source: FeatureSource | None = None,
    edges: bool = True,
    body_offsets: Tensor | None = None,
) -> QueryGraphs:
    """The query graphs of ``points [Q, 3]`` (mm) in ``frame``, with the CRG node inputs.

    A :func:`~mvgnn.data.graphs.query_graphs` :class:`~mvgnn.data.graphs.QueryGraphs` (nodes
    ``q * V + v``; ``xyz``, ``mask``, ``edge_index`` with the edges out of masked nodes
    dropped) plus ``x [Q V, 16 K]``: the
    evidence descriptor (:func:`~mvgnn.models.descriptors.sample_descriptor`, ``offsets
    [K, 2]`` px, the origin first) and ``score [Q V, 1]``: its centre channel at the pixel.
    Both are float32; ``views_per_query = V`` is set. ``source``: the frame's evidence
    features when the caller already has them (a search scores several levels of one frame);
    ``edges=False``: no ``edge_index``. ``body_offsets [M, 3]`` (mm, world): the evidence is
    also read at the projections of ``point + offset`` (e.g. where a standing person's knees,
    shoulders and head would be if the point were their pelvis), appended to ``x`` as ``M``
    more blocks of ``C`` channels (``x [Q V, 16 (K + M)]``); such a point behind a camera
    reads 0. :func:`query_tensors` computes the inputs (the search uses it alone).
    """
    points = torch.as_tensor(points, dtype=frame.cameras.dtype).reshape(-1, 3)
    graphs = query_graphs(
        points,
        frame.cameras,
        space_center=frame.space_center,
        space_size=frame.space_size,
        edges=edges,
    )
    x, _, score, _ = query_tensors(frame, points, offsets, source, body_offsets)
    graphs.x = x.reshape(graphs.num_nodes, x.shape[-1])
    graphs.score = score.reshape(graphs.num_nodes, 1)
    graphs.xyz = graphs.xyz.float()
    return graphs


def query_tensors(
    frame: Frame,
    points: Tensor,
    offsets: Tensor,
    source: FeatureSource | None = None,
    body_offsets: Tensor | None = None,
    *,
    compiled: bool = False,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The CRG node inputs of ``points [Q, 3]`` (mm) as the dense tensors of
    ``forward_dense``: ``x [Q, V, F]``, ``xyz [Q, V, 3]``, ``score [Q, V, 1]`` (float32) and
    ``mask [Q, V]``; :func:`query_batch`'s fields (its arguments) viewed ``[Q, V, ...]``.

    The search's path: no PyG batch and no edges, and the queries and their body points are
    projected in one call (the graphs' bookkeeping and a second projection were a fifth of
    CRG's time at 4 people). The features are float32, within ~4e-4 of their value
    (:class:`~mvgnn.data.heatmaps.AnalyticHeatmaps`). ``compiled=True``: a source with a
    compiled reader uses it (:func:`~mvgnn.data.features.sample_reads`).
    """
    if offsets.shape[0] == 0 or bool(offsets[0].abs().max() > 0):
        raise ValueError("query_tensors: offsets must start with the origin (ring_offsets does)")
    points = torch.as_tensor(points, dtype=frame.cameras.dtype).reshape(-1, 3)
    num_queries, num_views = points.shape[0], frame.num_views
    body = torch.zeros(0, 3) if body_offsets is None else body_offsets
    moved = torch.cat([points[:, None, :], points[:, None, :] + body.to(points)[None]], dim=1)
    pixels, depth = project(moved.reshape(-1, 3), frame.cameras, return_depth=True)
    pixels = pixels.view(num_views, num_queries, 1 + body.shape[0], 2).float()
    depth = depth.view(num_views, num_queries, 1 + body.shape[0])
    mask = in_image(pixels[:, :, 0], depth[:, :, 0], frame.cameras.image_size).T  # [Q, V]
    # Offset-major with the origin first: the ring around the pixel, then the body points.
    # A moved point behind a camera goes far outside its image, where every feature source
    # reads 0 (its projection would mirror through the centre of the image).
    ring = pixels[:, :, :1] + offsets.to(pixels)[None, None]  # [V, Q, K, 2]
    moved_pixels = torch.where((depth[:, :, 1:] > 0)[..., None], pixels[:, :, 1:], -1e6)
    both = torch.cat([ring, moved_pixels], dim=2)  # [V, Q, K + M, 2]
    source = frame_features(frame) if source is None else source
    x = sample_reads(source, both, compiled=compiled).float()  # [Q, V, (K + M) C]
    center = torch.as_tensor(frame.space_center, dtype=points.dtype)
    extent = torch.as_tensor(frame.space_size, dtype=points.dtype)
    xyz = ((points - center) / extent * 2).float()[:, None, :].expand(-1, num_views, -1)
    return x, xyz, x[..., CENTRE_CHANNEL : CENTRE_CHANNEL + 1], mask
