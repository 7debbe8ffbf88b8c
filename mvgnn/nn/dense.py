"""Helpers for message passing on batches of equal-size complete graphs held as dense tensors.

Layout used throughout: a batch of ``B`` graphs of ``V`` nodes each; node features ``[B, V, F]``;
pairwise tensors ``[B, V, V, ...]`` indexed ``[b, source, target]`` as
``torch_geometric.utils.to_dense_adj`` builds them; messages ``[B, V, K, C]`` indexed
``[b, target, k]``, where the ``k``-th neighbour of target ``i`` is ``neighbour_index(V)[i, k]``.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["aggregate_neighbours", "neighbour_index", "reduce_over_neighbours"]

DENSE_AGGRS = ("max", "min", "sum", "add", "mean")


def neighbour_index(num_nodes: int, self_loops: bool = False, device=None) -> Tensor:
    """The sources of every target in a complete graph: ``[V, K]`` long, ``K = V - 1`` or ``V``.

    Row ``i`` lists the nodes that send to node ``i`` in increasing order: all nodes but ``i``
    (``self_loops=False``) or all nodes (``self_loops=True``).
    """
    if self_loops:
        return torch.arange(num_nodes, device=device).expand(num_nodes, num_nodes)
    k = torch.arange(num_nodes - 1, device=device)
    targets = torch.arange(num_nodes, device=device).unsqueeze(1)
    # Skip the diagonal: the k-th other node of i is k below i and k + 1 from i on.
    return k + (k >= targets).long()


def aggregate_neighbours(messages: Tensor, valid: Tensor | None, aggr: str) -> Tensor:
    """Reduces ``[B, V, K, C]`` messages over the neighbour axis ``K`` into ``[B, V, C]``.

    ``valid`` (``[B, V, K]`` bool, optional) drops messages; a target without any message gets
    zeros, as PyG's scatter aggregations give isolated nodes. ``aggr``: one of
    ``"max"``, ``"min"``, ``"sum"`` (or ``"add"``), ``"mean"``.
    """
    if aggr not in DENSE_AGGRS:
        raise ValueError(
            f"dense message passing supports aggr in {DENSE_AGGRS}, got {aggr!r}; "
            "use the sparse forward(x, edge_index) for other aggregations"
        )
    batch, nodes, neighbours, channels = messages.shape
    if neighbours == 0:
        return messages.new_zeros(batch, nodes, channels)
    keep = None if valid is None else valid.unsqueeze(-1)
    if aggr in ("sum", "add", "mean"):
        summed = (messages if keep is None else messages.masked_fill(~keep, 0.0)).sum(dim=2)
        if aggr != "mean":
            return summed
        if keep is None:
            return summed / neighbours
        return summed / keep.sum(dim=2).clamp(min=1).to(messages.dtype)
    fill = float("-inf") if aggr == "max" else float("inf")
    reduce = torch.amax if aggr == "max" else torch.amin
    if keep is None:
        return reduce(messages, dim=2)
    reduced = reduce(messages.masked_fill(~keep, fill), dim=2)
    return torch.where(keep.any(dim=2), reduced, torch.zeros_like(reduced))


def reduce_over_neighbours(
    values: Tensor, mask: Tensor | None, aggr: str, self_loops: bool = False
) -> tuple[Tensor, Tensor | None]:
    """The max (or min) of ``values [B, V, H]`` over each node's sources in its complete
    graph: every other node (``self_loops=False``) or every node, only the valid ones
    (``mask [B, V]`` bool, optional; the values of masked nodes must be finite: the fill is
    added to them).

    Returns ``(reduced [B, V, H], has [B, V] bool or None)``: ``has`` is False for a node
    without a valid source (its row is ``-inf`` for max, ``inf`` for min); ``None`` where
    every node has one. Cost ``O(B V H)``, against ``O(B V K H)`` for gathering the
    neighbours: the other nodes' max is the larger of the max over the nodes before and the
    max over the nodes after (running maxima over the ``V`` columns: ``torch.cummax`` and a
    max with indices are 5-10x slower here on the CPU, at ``V = 5``).
    """
    if aggr not in ("max", "min"):
        raise ValueError(f"reduce_over_neighbours: aggr must be 'max' or 'min', got {aggr!r}")
    fill = float("-inf") if aggr == "max" else float("inf")
    nodes = values.size(1)
    if mask is not None:
        # Adding 0 or the fill per node: exact for finite values and ~10x faster than a
        # masked_fill over [B, V, H] (whose broadcast boolean path is slow on this CPU).
        values = (
            values + torch.zeros_like(mask, dtype=values.dtype).masked_fill_(~mask, fill)[..., None]
        )
    if nodes == 0 or (nodes == 1 and not self_loops):
        none = values.new_zeros(values.shape[:2], dtype=torch.bool)
        return torch.full_like(values, fill), none
    if self_loops:
        reduced = (values.amax if aggr == "max" else values.amin)(dim=1, keepdim=True)
        has = None if mask is None else mask.any(dim=1, keepdim=True).expand_as(mask)
        return reduced.expand_as(values), has
    pick = torch.maximum if aggr == "max" else torch.minimum
    cols = values.unbind(dim=1)
    before = [cols[0]]  # before[i]: over the nodes 0..i
    for col in cols[1:-1]:
        before.append(pick(before[-1], col))
    after = [cols[-1]]  # after[k]: over the nodes V-1-k..V-1
    for col in cols[-2:0:-1]:
        after.append(pick(after[-1], col))
    after.reverse()  # after[i]: over the nodes i+1..V-1
    inner = [pick(before[i - 1], after[i]) for i in range(1, nodes - 1)]
    reduced = torch.stack([after[0], *inner, before[-1]], dim=1)
    has = None if mask is None else (mask.sum(dim=1, keepdim=True) - mask.long()) > 0
    return reduced, has
