"""The MLP-Baseline of the CRG ablation (paper section 3.3 and table 4).

The same per-view inputs as CRG (evidence descriptor, normalised 3D coordinates, 2D centre
confidence) concatenated over a fixed view order into an MLP of about CRG's parameter count.
A view that does not see the point is zero-filled and flagged by a mask input, so the MLP
knows what it cannot see, but it has no way to weigh views by content, and it is built for
one view count (``num_views``): by construction it can do no better than CRG, and it cannot
run on another rig. Everything else (training queries, target, loss, search) is CRG's: the
MLP-Baseline is :class:`~mvgnn.models.crg.CRGModule` with ``net:`` this module's
:class:`MLPBaselineNet` (``conf/model/mlp_baseline.yaml``), just another scorer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
from torch import Tensor, nn

from mvgnn.models.crg import CRGNet

__all__ = ["MLPBaselineNet", "matched_hidden_channels", "num_parameters"]

# Per view: visual features, xyz (3), centre score (1), mask (1).
_EXTRA_PER_VIEW = 5


def num_parameters(module: nn.Module) -> int:
    """The number of scalar parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())


def matched_hidden_channels(target: int, in_channels: int, num_layers: int) -> int:
    """The hidden width ``h`` whose MLP ``in -> h (x num_layers) -> 1`` has the parameter
    count nearest to ``target``: ``(in + 1) h + (num_layers - 1)(h^2 + h) + h + 1``."""
    if num_layers < 1:
        raise ValueError(f"matched_hidden_channels: num_layers must be >= 1, got {num_layers}")

    def count(h: int) -> int:
        return (in_channels + 1) * h + (num_layers - 1) * (h * h + h) + h + 1

    a, b, c = num_layers - 1, in_channels + 1 + (num_layers - 1) + 1, 1 - target
    h = -c / b if a == 0 else (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    candidates = [max(1, math.floor(h)), max(1, math.ceil(h))]
    return min(candidates, key=lambda w: abs(count(w) - target))


class MLPBaselineNet(nn.Module):
    """Centre logits from the per-view inputs concatenated in a fixed view order.

    Args:
        num_views: ``V``, fixed at construction (the rig's view count; at least 2).
        visual_channels: width of each view's visual input (the system passes it).
        hidden_channels: width of the hidden layers; ``None`` to match the parameter count of
            the CRG network built from ``crg`` (:class:`~mvgnn.models.crg.CRGNet` keyword
            arguments, its defaults if ``None``) on the same visual input.
        num_layers: hidden layers (ReLU after each).
        crg: see ``hidden_channels``.
    """

    def __init__(
        self,
        num_views: int,
        visual_channels: int,
        hidden_channels: int | None = None,
        num_layers: int = 2,
        crg: Mapping | None = None,
    ):
        super().__init__()
        self.num_views = int(num_views)
        if self.num_views < 2:
            raise ValueError(
                f"MLPBaselineNet: num_views {num_views}, expected >= 2 (a centre needs two "
                "views to be seen from)"
            )
        in_channels = self.num_views * (visual_channels + _EXTRA_PER_VIEW)
        if hidden_channels is None:
            reference = num_parameters(CRGNet(visual_channels, **dict(crg or {})))
            hidden_channels = matched_hidden_channels(reference, in_channels, num_layers)
        layers: list[nn.Module] = []
        width = in_channels
        for _ in range(num_layers):
            layers += [nn.Linear(width, hidden_channels), nn.ReLU()]
            width = hidden_channels
        layers.append(nn.Linear(width, 1))
        self.mlp = nn.Sequential(*layers)

    def forward_dense(self, x: Tensor, xyz: Tensor, score: Tensor, mask: Tensor) -> Tensor:
        """``x [B, V, F]``, ``xyz [B, V, 3]``, ``score [B, V, 1]``, ``mask [B, V]`` -> logits
        ``[B]``, ``-inf`` where no view sees the query (as :class:`~mvgnn.models.crg.CRGNet`).
        """
        if x.shape[1] != self.num_views:
            raise ValueError(
                f"MLPBaselineNet: built for {self.num_views} views, got {x.shape[1]}; an MLP "
                "over concatenated views cannot take another view count (CRG can)"
            )
        keep = mask[..., None].to(x.dtype)
        per_view = torch.cat([x, xyz, score], dim=-1) * keep  # masked views zero-filled
        inputs = torch.cat([per_view, keep], dim=-1).flatten(1)
        logits = self.mlp(inputs).squeeze(-1)
        return logits.masked_fill(~mask.any(dim=1), -math.inf)
