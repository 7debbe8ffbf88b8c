"""The CRG network (paper section 3.3 and appendix figure (b)): :class:`CRGNet`.

A 3D query point seen by ``V`` cameras is a complete graph over the views. Node ``v`` holds
what view ``v`` says about the point: the evidence descriptor at its projection, the
normalised 3D coordinates of the point and the 2D centre confidence there. One FC per input
embeds them; three residual EdgeConv layers pass messages between the views; a max-pool over
the views and one FC give the logit of "this point is a person centre".

Views where the point falls outside the image or behind the camera are *masked*: such a node
sends no message and is left out of the pool. A query seen by no view has no evidence at
all: its logit is ``-inf`` (confidence exactly 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch_geometric.utils import scatter

from mvgnn.nn import FactorizedEdgeConvE

__all__ = ["CRGNet"]


def _masked_logits(logits: Tensor, seen: Tensor) -> Tensor:
    """``-inf`` for a query no view sees (no evidence: confidence 0)."""
    return logits.masked_fill(~seen, -math.inf)


class CRGNet(nn.Module):
    r"""The CRG network: the centre logit of 3D queries from their per-view inputs.

    .. math::
        \mathbf{h}^0_v = \mathrm{ReLU}(W_f \mathbf{f}_v) \Vert \mathrm{ReLU}(W_p \mathbf{p})
        \Vert \mathrm{ReLU}(W_s s_v), \quad
        \mathbf{h}^{l+1} = S_l \mathbf{h}^l + \mathrm{EdgeConv}_l(\mathbf{h}^l), \quad
        \mathrm{logit} = W_o \max_{v \, \mathrm{seen}} \mathbf{h}^L_v

    (``S_l`` the identity, or a linear map where the widths differ.) The network knows nothing
    of the number of views: a model trained on 5 cameras runs on 3.

    Args:
        visual_channels: width of the visual input ``f_v`` (``16 K`` for ``K`` offsets).
        hidden_channels: width of the EdgeConv layers.
        visual_embed, coord_embed, score_embed: widths of the three input FCs.
        num_layers: residual EdgeConv layers (the paper: 3).
        edge_hidden: hidden widths of each EdgeConv's ``h_theta`` (default: one layer).
        head_hidden: hidden width of the output MLP; 0 for the paper's single FC.
        view_mean_embed: > 0: a fourth input FC of this width embeds the mean of ``f`` over
            the views that see the query (the fused evidence a volumetric detector reads),
            given to every node; 0 (the paper) leaves it out.
    """

    def __init__(
        self,
        visual_channels: int,
        hidden_channels: int = 48,
        visual_embed: int = 32,
        coord_embed: int = 8,
        score_embed: int = 8,
        num_layers: int = 3,
        edge_hidden: Sequence[int] = (),
        head_hidden: int = 0,
        view_mean_embed: int = 0,
    ):
        super().__init__()
        self.visual = nn.Sequential(nn.Linear(visual_channels, visual_embed), nn.ReLU())
        self.coords = nn.Sequential(nn.Linear(3, coord_embed), nn.ReLU())
        self.score = nn.Sequential(nn.Linear(1, score_embed), nn.ReLU())
        self.view_mean = None
        if view_mean_embed > 0:
            self.view_mean = nn.Sequential(nn.Linear(visual_channels, view_mean_embed), nn.ReLU())
        width = visual_embed + coord_embed + score_embed
        width += view_mean_embed if self.view_mean is not None else 0
        self.convs = nn.ModuleList()
        self.skips = nn.ModuleList()
        for _ in range(num_layers):
            self.convs.append(
                FactorizedEdgeConvE(
                    width, hidden_channels, hidden_channels=list(edge_hidden), act_last=True
                )
            )
            skip = nn.Identity() if width == hidden_channels else nn.Linear(width, hidden_channels)
            self.skips.append(skip)
            width = hidden_channels
        # The dense path's layers compute with the sparse layers' own networks (one set of
        # weights, held once in the state dict): a tuple, not submodules.
        self.dense_convs = tuple(conv.dense() for conv in self.convs)
        if head_hidden > 0:
            self.head = nn.Sequential(
                nn.Linear(width, head_hidden), nn.ReLU(), nn.Linear(head_hidden, 1)
            )
        else:
            self.head = nn.Linear(width, 1)

    def embed(self, x: Tensor, xyz: Tensor, score: Tensor, mean: Tensor | None = None) -> Tensor:
        """``[..., F] , [..., 3], [..., 1]`` (and with ``view_mean_embed``, the mean ``[...,
        F]`` of ``x`` over the views that see the node's query) -> the first node features
        ``[..., H0]``."""
        parts = [self.visual(x), self.coords(xyz), self.score(score)]
        if self.view_mean is not None:  # a [B, 1, F] mean is embedded once per query
            parts.append(self.view_mean(mean).expand(*parts[0].shape[:-1], -1))
        return torch.cat(parts, dim=-1)

    def _embed_dense(self, x: Tensor, xyz: Tensor, score: Tensor, mask: Tensor) -> Tensor:
        """:meth:`embed` of ``[B, V, ...]`` inputs with the view mean, by linearity: the view
        mean's first layer is linear, so it commutes with the mean over the views. ``x``
        goes through one product with the visual and view-mean weights stacked, and the mean
        is taken over the ``[B, V, 16]`` products rather than the ``[B, V, F]`` inputs (the
        mean had been a fifth of CRG's network time at 486 queries). Equal to :meth:`embed`
        up to float rounding; a query no view sees gets the embedding of a zero mean, as
        there."""
        visual, view_mean = self.visual[0], self.view_mean[0]
        weight = torch.cat([visual.weight, view_mean.weight])
        bias = torch.cat([visual.bias, torch.zeros_like(view_mean.bias)])
        own, projected = F.linear(x, weight, bias).split(
            [visual.out_features, view_mean.out_features], dim=-1
        )
        count = mask.sum(dim=1, keepdim=True).clamp_min(1)[..., None]
        projected = torch.where(mask[..., None], projected, torch.zeros_like(projected))
        mean = projected.sum(dim=1, keepdim=True) / count + view_mean.bias  # [B, 1, H]
        parts = [self.visual[1:](own), self.coords(xyz), self.score(score)]
        parts.append(self.view_mean[1:](mean).expand(*own.shape[:-1], -1))
        return torch.cat(parts, dim=-1)

    def forward(
        self,
        x: Tensor,
        xyz: Tensor,
        score: Tensor,
        mask: Tensor,
        edge_index: Tensor,
        batch: Tensor,
        num_graphs: int,
    ) -> Tensor:
        """The sparse path, on any PyG batch of view graphs.

        Args:
            x: visual features ``[N, F]``; xyz: normalised coordinates ``[N, 3]``;
            score: 2D centre confidence ``[N, 1]``; mask: ``[N]`` bool, the node sees its point.
            edge_index: ``[2, E]`` (source, target); edges out of masked nodes are dropped
                here, whatever the builder did.
            batch: ``[N]`` the query of each node; num_graphs: ``B``.

        Returns:
            logits ``[B]``, ``-inf`` for a query no view sees.
        """
        edge_index = edge_index[:, mask[edge_index[0]]]
        mean = None
        if self.view_mean is not None:
            per_query = scatter(x[mask], batch[mask], dim=0, dim_size=num_graphs, reduce="mean")
            mean = per_query[batch]
        h = self.embed(x, xyz, score, mean)
        for conv, skip in zip(self.convs, self.skips, strict=True):
            h = skip(h) + conv(h, edge_index)
        pooled = scatter(h[mask], batch[mask], dim=0, dim_size=num_graphs, reduce="max")
        seen = torch.zeros(num_graphs, dtype=torch.bool, device=mask.device)
        seen[batch[mask]] = True
        return _masked_logits(self.head(pooled).squeeze(-1), seen)

    def forward_dense(self, x: Tensor, xyz: Tensor, score: Tensor, mask: Tensor) -> Tensor:
        """The same network on ``B`` complete graphs of ``V`` views as dense tensors.

        ``x [B, V, F]``, ``xyz [B, V, 3]``, ``score [B, V, 1]``, ``mask [B, V]`` -> logits
        ``[B]`` (``-inf`` where ``mask`` is all False). Equals :meth:`forward` on the
        complete view graphs. The inputs of masked views may be anything finite.
        """
        if self.view_mean is None:
            h = self.embed(x, xyz, score)
        else:
            h = self._embed_dense(x, xyz, score, mask)
        for conv, skip in zip(self.dense_convs, self.skips, strict=True):
            h = skip(h) + conv(h, mask=mask)
        seen = mask.any(dim=1)
        # -inf added at the unseen views: exact for finite rows, and one fused add where
        # masked_fill would allocate and write a copy of h.
        unseen = torch.zeros_like(mask, dtype=h.dtype).masked_fill_(~mask, -math.inf)
        pooled = (h + unseen[..., None]).amax(dim=1)
        pooled = torch.where(seen[:, None], pooled, torch.zeros_like(pooled))
        return _masked_logits(self.head(pooled).squeeze(-1), seen)
