"""CRG's training queries and their target (paper section 3.3.2).

:func:`sample_training_queries` draws a frame's queries (positives around the ground-truth
centres, uniform negatives in the capture space, optionally ray-pair seeds);
:func:`centre_target` is the paper's Gaussian target of a query; :class:`TrainingQueries`
is the dataset transform of a frame into its training query graphs. Lengths in mm.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor
from torch_geometric.data import Batch

from mvgnn.data.frame import Frame
from mvgnn.data.graphs import QueryGraphs
from mvgnn.data.transforms import GraphTransform
from mvgnn.skeletons import mid_hip

__all__ = ["TrainingQueries", "centre_target", "sample_training_queries"]


# --- queries and targets ------------------------------------------------------------------
def centre_target(points: Tensor, centres: Tensor, sigma: float = 200.0) -> Tensor:
    """The paper's target ``max_j exp(-|X - X_j|^2 / (2 sigma^2))``: ``[Q]`` for
    ``points [Q, 3]`` and ground-truth centres ``[P, 3]`` (mm); 0 everywhere if ``P = 0``."""
    if centres.shape[0] == 0:
        return points.new_zeros(points.shape[0])
    d2 = torch.cdist(points.double(), centres.double().to(points.device)).square()
    return torch.exp(-d2.min(dim=1).values / (2.0 * sigma**2)).to(points.dtype)


def sample_training_queries(
    centres: Tensor,
    space_center: Tensor,
    space_size: Tensor,
    num_queries: int = 256,
    positive_fraction: float = 0.8,
    positive_sigma: float = 400.0,
    generator: torch.Generator | None = None,
    seeds: Tensor | None = None,
    seed_fraction: float = 0.0,
    seed_sigma: float = 100.0,
) -> Tensor:
    """Training queries ``[num_queries, 3]`` (mm) of one frame (paper section 3.3.2).

    ``round(positive_fraction * num_queries)`` positives, each around a ground-truth centre
    (drawn uniformly among ``centres [P, 3]``) displaced by N(0, ``positive_sigma``^2) per
    axis; the rest uniform in the capture box. A frame without people gets negatives only.

    Not in the paper: with ``seed_fraction > 0`` and ``seeds [S, 3]`` (mm, e.g. where the rays
    of two 2D centre candidates meet, :func:`~mvgnn.models.search.ray_pair_seeds`), that share
    of the queries are seeds (drawn uniformly) displaced by N(0, ``seed_sigma``^2) per axis,
    and the rest split as above. Seeded search scores exactly such points, most of them
    ghosts of two people's rays; uniform negatives almost never fall there.
    """
    dtype = centres.dtype if centres.is_floating_point() else torch.float32
    center = torch.as_tensor(space_center, dtype=dtype)
    size = torch.as_tensor(space_size, dtype=dtype)
    have_seeds = seeds is not None and seeds.shape[0] > 0
    num_seed = round(seed_fraction * num_queries) if have_seeds else 0
    rest = num_queries - num_seed
    num_pos = round(positive_fraction * rest) if centres.shape[0] else 0
    who = torch.randint(max(centres.shape[0], 1), (num_pos,), generator=generator)
    noise = torch.randn(num_pos, 3, generator=generator, dtype=dtype) * positive_sigma
    positives = centres.to(dtype).reshape(-1, 3)[who] + noise if num_pos else noise
    parts = [positives]
    if num_seed:
        pick = torch.randint(seeds.shape[0], (num_seed,), generator=generator)
        jitter = torch.randn(num_seed, 3, generator=generator, dtype=dtype) * seed_sigma
        parts.append(seeds.to(dtype).reshape(-1, 3)[pick] + jitter)
    uniform = torch.rand(rest - num_pos, 3, generator=generator, dtype=dtype)
    parts.append(center + (uniform - 0.5) * size)
    return torch.cat(parts)


class TrainingQueries(GraphTransform):
    """A frame -> its training query graphs (:func:`~mvgnn.models.crg.inputs.query_batch`,
    without edges: training runs the dense network) with their ``target [Q]``, the queries
    drawn by :func:`sample_training_queries` from the generator given.

    Args:
        stage: ``"train"``, ``"val"`` or ``"test"`` (the same draws; the generator differs).
        offsets ``[K, 2]``, body_offsets ``[M, 3]``: the descriptor's (CPU tensors).
        queries_per_frame, positive_fraction, positive_sigma, target_sigma: as in
            :class:`~mvgnn.models.crg.CRGModule`.
        seed_fraction, seed_sigma, seed_gap: the ray-pair seed queries (0: none).
        keep_frame: also keep the frame (``graphs.frame``; a batch's ``frame`` is the list
            of them), for a validation that runs the search on it.
    """

    def __init__(self, stage: str, *, offsets: Tensor, body_offsets: Tensor,
                 queries_per_frame: int, positive_fraction: float, positive_sigma: float,
                 target_sigma: float, seed_fraction: float = 0.0, seed_sigma: float = 100.0,
                 seed_gap: float = 150.0, keep_frame: bool = False):  # fmt: skip
        super().__init__(stage)
        self.offsets, self.body_offsets = offsets.detach().cpu(), body_offsets.detach().cpu()
        self.queries_per_frame, self.positive_fraction = int(queries_per_frame), positive_fraction
        self.positive_sigma, self.target_sigma = float(positive_sigma), float(target_sigma)
        self.seed_fraction, self.seed_sigma = float(seed_fraction), float(seed_sigma)
        self.seed_gap, self.keep_frame = float(seed_gap), bool(keep_frame)

    def __call__(self, frame: Frame, generator: torch.Generator) -> QueryGraphs:
        from mvgnn.models.crg.inputs import candidate_rays, query_batch
        from mvgnn.models.search import ray_pair_seeds

        self.ground_truth(frame, "CRG")
        centres = mid_hip(frame.poses, frame.pose_joints).to(frame.cameras.dtype)
        seeds = None
        if self.seed_fraction > 0:
            seeds = ray_pair_seeds(
                *candidate_rays(frame), frame.space_center, frame.space_size, self.seed_gap
            )
        points = sample_training_queries(
            centres, frame.space_center, frame.space_size, self.queries_per_frame,
            self.positive_fraction, self.positive_sigma, generator, seeds, self.seed_fraction,
            self.seed_sigma,
        )  # fmt: skip
        graphs = query_batch(
            frame, points, self.offsets, edges=False, body_offsets=self.body_offsets
        )
        graphs.target = centre_target(points, centres, self.target_sigma).float()
        if self.keep_frame:
            graphs.frame = frame
        return graphs

    def collate(self, samples: Sequence[QueryGraphs]) -> Batch:
        views = {int(s.views_per_query) for s in samples}
        if len(views) > 1:
            raise ValueError(f"CRG: the frames of one batch must have one view count, got {views}")
        return super().collate(samples)
