"""CRG's training queries and their target (paper section 3.3.2).

:func:`sample_training_queries` draws a frame's queries (positives around the ground-truth
centres, uniform negatives in the capture space, optionally ray-pair seeds);
:func:`centre_target` is the paper's Gaussian target of a query. Lengths in mm.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["centre_target", "sample_training_queries"]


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
