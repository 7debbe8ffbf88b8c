r"""EdgeConv-E on batches of equal-size complete graphs held as dense tensors.

Layout used throughout: a batch of ``B`` graphs of ``V`` nodes each; node features ``[B, V, F]``;
pairwise tensors ``[B, V, V, ...]`` indexed ``[b, source, target]`` as
``torch_geometric.utils.to_dense_adj`` builds them; messages ``[B, V, K, C]`` indexed
``[b, target, k]``, where the ``k``-th neighbour of target ``i`` is ``neighbour_index(V)[i, k]``.
"""

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor
from torch_geometric.typing import OptTensor

from mvgnn.nn.factorized import (
    FactorizedEdgeConvE,
    LinearStack,
    check_widths,
    edge_conv_stacks,
    first_layer,
    stack_repr,
    target_term,
)

__all__ = ["DenseEdgeConvE", "aggregate_neighbours", "neighbour_index", "reduce_over_neighbours"]

DENSE_AGGRS = ("max", "min", "sum", "add", "mean")


class DenseEdgeConvE(torch.nn.Module):
    r"""EdgeConv-E (:class:`~mvgnn.nn.FactorizedEdgeConvE`) on :math:`B` complete graphs of
    :math:`V` nodes each, as dense tensors, with a validity mask per node.

    .. math::
        \mathbf{x}^{\prime}_{b,i} = \max_{j \ne i,\ m_{b,j}}
        h_{\mathbf{\Theta}}(\mathbf{x}_{b,i} \, \Vert \, \mathbf{x}_{b,j} - \mathbf{x}_{b,i}
        \, \Vert \, \mathbf{e}_{b,j,i}),
        \qquad
        \mathbf{e}^{\prime}_{b,j,i} = g_{\mathbf{\Phi}}(\mathbf{x}_{b,j} - \mathbf{x}_{b,i}
        \, \Vert \, \mathbf{e}_{b,j,i}),

    over every source :math:`j` of the same graph that is valid (:math:`m_{b,j}`), :math:`j =
    i` included with :obj:`self_loops=True`. This equals :class:`FactorizedEdgeConvE` (and
    :class:`~mvgnn.nn.EdgeConvE` with the same networks) on the equivalent sparse graph: node
    ``b * V + v``, an edge ``j -> i`` for every such pair, i.e.
    ``torch_geometric.utils.dense_to_sparse`` of the ``[B, V, V]`` pair mask, with the edge
    attributes ``edge_attr[pairs]``.

    The first layer is factorised as in :class:`FactorizedEdgeConvE`; with max / min
    aggregation, no edge features and a single linear layer (:obj:`hidden_channels=()`, a ReLU
    after it or none), the source terms are also reduced before the activation:
    :math:`\mathrm{ReLU}(\mathbf{a}_i + \max_j \mathbf{b}_j)`, the same values (float addition
    and the ReLU are monotone) for :math:`O(BVH)` work instead of :math:`O(BV^2H)`.

    A masked node sends no messages but still receives them (its row is computed; drop it
    downstream if it means nothing); a node with no valid neighbour gets zeros. The features
    of masked nodes may be anything finite.

    Args:
        in_channels, out_channels, edge_dim, hidden_channels, edge_out_channels, act_last:
            As :class:`FactorizedEdgeConvE`; the networks :obj:`self.nn`,
            :obj:`self.edge_nn` have the same layout and state-dict keys.
        aggr (str, optional): :obj:`"max"`, :obj:`"min"`, :obj:`"sum"` (or :obj:`"add"`) or
            :obj:`"mean"`. (default: :obj:`"max"`)

    :meth:`sharing` (or :meth:`FactorizedEdgeConvE.dense`) builds one that computes with a
    sparse layer's networks, for models that run the same weights on either path.

    Shapes:
        - **input:** node features :math:`(B, V, F_{in})`, edge features
          :math:`(B, V, V, D)` or :math:`(B, V, V)` indexed ``[b, source, target]`` (the
          diagonal read only with :obj:`self_loops`) *(optional)*, mask :math:`(B, V)` bool
          *(optional)*
        - **output:** node features :math:`(B, V, F_{out})`; with :obj:`edge_out_channels`
          also edge features :math:`(B, V, V, F_e)` indexed ``[b, source, target]``, zero
          where there is no edge.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        edge_dim: int = 0,
        hidden_channels: int | Sequence[int] = (),
        edge_out_channels: int | None = None,
        act_last: bool = False,
        aggr: str = "max",
    ):
        super().__init__()
        hidden, nn, edge_nn = edge_conv_stacks(
            in_channels, out_channels, edge_dim, hidden_channels, edge_out_channels, act_last
        )
        self._setup(
            nn,
            edge_nn,
            in_channels,
            out_channels,
            edge_dim,
            hidden,
            edge_out_channels,
            act_last,
            aggr,
        )
        self.reset_parameters()

    @classmethod
    def sharing(cls, conv: FactorizedEdgeConvE) -> "DenseEdgeConvE":
        """A dense layer computing with ``conv.nn`` and ``conv.edge_nn`` themselves (no copy:
        one set of parameters for both paths)."""
        dense = cls.__new__(cls)
        torch.nn.Module.__init__(dense)
        dense._setup(
            conv.nn,
            conv.edge_nn,
            conv.in_channels,
            conv.out_channels,
            conv.edge_dim,
            conv.hidden_channels,
            conv.edge_out_channels,
            conv.act_last,
            str(conv.aggr),
        )
        return dense

    def _setup(
        self,
        nn: LinearStack,
        edge_nn: LinearStack | None,
        in_channels: int,
        out_channels: int,
        edge_dim: int,
        hidden: list[int],
        edge_out_channels: int | None,
        act_last: bool,
        aggr: str,
    ) -> None:
        if aggr not in DENSE_AGGRS:
            raise ValueError(
                f"DenseEdgeConvE: aggr must be one of {DENSE_AGGRS}, got {aggr!r}; use the "
                "sparse layer for other aggregations"
            )
        self.nn = nn
        self.edge_nn = edge_nn
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.edge_dim = edge_dim
        self.hidden_channels = list(hidden)
        self.edge_out_channels = edge_out_channels
        self.act_last = act_last
        self.aggr = aggr
        # max_j tail(a + b_j) = tail(a + max_j b_j) for a tail of monotone activations.
        self.reduces = not hidden and aggr in ("max", "min")

    def reset_parameters(self):
        self.nn.reset_parameters()
        if self.edge_nn is not None:
            self.edge_nn.reset_parameters()

    def forward(
        self,
        x: Tensor,
        edge_attr: OptTensor = None,
        mask: OptTensor = None,
        self_loops: bool = False,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """``[B, V, F_out]``; with ``edge_nn`` also the edges ``[B, V, V, F_e]``."""
        edge_attr = checked_dense(x, edge_attr, mask)
        check_widths(x.size(-1), edge_attr, self.in_channels, self.edge_dim)
        nodes = x.size(1)
        if self.reduces and edge_attr is None and self.edge_nn is None:
            return self._reduced(x, mask, self_loops)
        nbr = neighbour_index(nodes, self_loops, x.device)  # [V, K]
        tgt = torch.arange(nodes, device=x.device).unsqueeze(1).expand_as(nbr)
        # Per (target i, k-th source): edge features of nbr[i, k] -> i, and source validity.
        e_nb: OptTensor = None
        if edge_attr is not None:
            e_nb = edge_attr[:, nbr, tgt]  # [B, V, K, D]
        valid: OptTensor = None
        if mask is not None:
            valid = mask[:, nbr]  # [B, V, K]

        if self.reduces and edge_attr is None:
            out = self._reduced(x, mask, self_loops)
        else:
            first = self.nn[0]
            w_i, w_j, w_e = first.weight.split([x.size(-1), x.size(-1), self.edge_dim], dim=1)
            h_src = F.linear(x, w_j)  # [B, V, H]
            h_dst = target_term(x, w_i, w_j, first.bias, x, h_src)
            pre = _dense_first_layer(h_dst, h_src, nbr, e_nb, w_e)
            out = aggregate_neighbours(_unflatten(self.nn.tail(pre), nbr, x), valid, self.aggr)
        if self.edge_nn is None:
            return out

        first = self.edge_nn[0]
        w_x, w_e = first.weight.split([x.size(-1), self.edge_dim], dim=1)
        h_src = F.linear(x, w_x)
        pre = _dense_first_layer(F.linear(x, -w_x, first.bias), h_src, nbr, e_nb, w_e)
        edges = _unflatten(self.edge_nn.tail(pre), nbr, x)  # [B, V, K, F_e]
        if valid is not None:
            edges = edges.masked_fill(~valid.unsqueeze(-1), 0.0)
        edge_out = edges.new_zeros(x.size(0), nodes, nodes, edges.size(-1))
        edge_out[:, nbr, tgt] = edges
        return out, edge_out

    def _reduced(self, x: Tensor, mask: OptTensor, self_loops: bool) -> Tensor:
        r"""The node outputs ``[B, V, F_out]`` as ``tail(a_i + max_{j valid} b_j)`` with the
        factorised terms ``a = (W_1 - W_2) x + b``, ``b = W_2 x``: exactly the max of the
        messages; zeros for a node without a valid source."""
        first = self.nn[0]
        w_i, w_j = first.weight.split([x.size(-1), x.size(-1)], dim=1)
        h_src = F.linear(x, w_j)  # [B, V, H]
        h_dst = target_term(x, w_i, w_j, first.bias, x, h_src)
        best, has = reduce_over_neighbours(h_src, mask, self.aggr, self_loops)
        out = self.nn.tail(h_dst + best)
        if has is None or (self.aggr == "max" and self.act_last):
            return out  # a node without a valid source has best = -inf; the ReLU reads 0
        return torch.where(has.unsqueeze(-1), out, torch.zeros_like(out))

    def __repr__(self) -> str:
        return f"{self.__class__.__name__}({stack_repr(self)})"


def checked_dense(x: Tensor, edge_attr: OptTensor, mask: OptTensor) -> OptTensor:
    """Checks the dense inputs; returns ``edge_attr`` as ``[B, V, V, D]``."""
    if x.dim() != 3:
        raise ValueError(f"DenseEdgeConvE: x must be [B, V, F], got {list(x.shape)}")
    batch, nodes = x.size(0), x.size(1)
    if edge_attr is not None:
        if edge_attr.dim() == 3:
            edge_attr = edge_attr.unsqueeze(-1)
        if edge_attr.dim() != 4 or list(edge_attr.shape[:3]) != [batch, nodes, nodes]:
            raise ValueError(
                f"DenseEdgeConvE: edge_attr must be [B, V, V, D] = [{batch}, {nodes}, {nodes}, "
                f"D] (or [B, V, V]), got {list(edge_attr.shape)}"
            )
    if mask is not None and (mask.dtype != torch.bool or list(mask.shape) != [batch, nodes]):
        raise ValueError(
            f"DenseEdgeConvE: mask must be a bool tensor [B, V] = [{batch}, {nodes}], got "
            f"{mask.dtype} {list(mask.shape)}"
        )
    return edge_attr


def _dense_first_layer(
    h_dst: Tensor, h_src: Tensor, nbr: Tensor, e_nb: OptTensor, w_edge: Tensor
) -> Tensor:
    """The first layer's pre-activation of every (target i, source nbr[i, k]) pair:
    ``h_dst [B, V, H]``, ``h_src [B, V, H]``, ``e_nb [B, V, K, D]`` -> ``[B V K, H]``.

    Flattened, the dense batch is a sparse graph with node ``b * V + v``: the sparse layer's
    one-pass gather-add, rather than broadcasting ``[B, V, 1, H] + [B, V, K, H]``.
    """
    batch, nodes, hidden = h_src.size(0), h_src.size(1), h_src.size(2)
    neighbours = nbr.size(1)
    offset = (torch.arange(batch, device=nbr.device) * nodes).view(batch, 1, 1)
    index_i = offset + torch.arange(nodes, device=nbr.device).view(1, nodes, 1)
    index_i = index_i.expand(batch, nodes, neighbours)
    index_j = offset + nbr  # [B, V, K]
    e_flat: OptTensor = None
    w_e: OptTensor = None
    if e_nb is not None:
        e_flat = e_nb.reshape(batch * nodes * neighbours, e_nb.size(-1))
        w_e = w_edge
    return first_layer(
        h_dst.reshape(batch * nodes, hidden),
        index_i.reshape(-1),
        h_src.reshape(batch * nodes, hidden),
        index_j.reshape(-1),
        e_flat,
        w_e,
    )


def _unflatten(flat: Tensor, nbr: Tensor, x: Tensor) -> Tensor:
    """``[B V K, C]`` -> ``[B, V, K, C]``."""
    return flat.reshape(x.size(0), x.size(1), nbr.size(1), flat.size(-1))


def neighbour_index(
    num_nodes: int, self_loops: bool = False, device: torch.device | None = None
) -> Tensor:
    """The sources of every target in a complete graph: ``[V, K]`` long, ``K = V - 1`` or ``V``.

    Row ``i`` lists the nodes that send to node ``i`` in increasing order: all nodes but ``i``
    (``self_loops=False``) or all nodes (``self_loops=True``).
    """
    if self_loops:
        return torch.arange(num_nodes, device=device).expand(num_nodes, num_nodes)
    k = torch.arange(max(num_nodes - 1, 0), device=device)
    targets = torch.arange(num_nodes, device=device).unsqueeze(1)
    # Skip the diagonal: the k-th other node of i is k below i and k + 1 from i on.
    return k + (k >= targets).long()


def aggregate_neighbours(messages: Tensor, valid: OptTensor, aggr: str) -> Tensor:
    """Reduces ``[B, V, K, C]`` messages over the neighbour axis ``K`` into ``[B, V, C]``.

    ``valid`` (``[B, V, K]`` bool, optional) drops messages; a target without any message gets
    zeros, as PyG's scatter aggregations give isolated nodes. ``aggr``: one of
    ``"max"``, ``"min"``, ``"sum"`` (or ``"add"``), ``"mean"``.
    """
    if aggr not in ["max", "min", "sum", "add", "mean"]:  # DENSE_AGGRS (TorchScript)
        raise ValueError(
            "dense message passing supports aggr in ('max', 'min', 'sum', 'add', 'mean'), "
            f"got '{aggr}'; "
            "use the sparse layer for other aggregations"
        )
    neighbours = messages.size(2)
    if neighbours == 0:
        return messages.new_zeros(messages.size(0), messages.size(1), messages.size(3))
    if aggr in ("sum", "add", "mean"):
        if valid is None:
            summed = messages.sum(dim=2)
            return summed / neighbours if aggr == "mean" else summed
        keep = valid.unsqueeze(-1)
        summed = messages.masked_fill(~keep, 0.0).sum(dim=2)
        if aggr != "mean":
            return summed
        return summed / keep.sum(dim=2).clamp(min=1).to(messages.dtype)
    if valid is None:
        return messages.amax(dim=2) if aggr == "max" else messages.amin(dim=2)
    keep = valid.unsqueeze(-1)
    if aggr == "max":
        reduced = messages.masked_fill(~keep, float("-inf")).amax(dim=2)
    else:
        reduced = messages.masked_fill(~keep, float("inf")).amin(dim=2)
    return torch.where(keep.any(dim=2), reduced, torch.zeros_like(reduced))


def reduce_over_neighbours(
    values: Tensor, mask: OptTensor, aggr: str, self_loops: bool = False
) -> tuple[Tensor, OptTensor]:
    """The max (or min) of ``values [B, V, H]`` over each node's sources in its complete
    graph: every other node (``self_loops=False``) or every node, only the valid ones
    (``mask [B, V]`` bool, optional; the values of masked nodes must be finite: the fill is
    added to them).

    Returns ``(reduced [B, V, H], has [B, V] bool or None)``: ``has`` is False for a node
    without a valid source (its row is ``-inf`` for max, ``inf`` for min); ``None`` where
    every node has one. Cost ``O(B V H)``, against ``O(B V K H)`` for gathering the
    neighbours: the other nodes' max is the larger of the max over the nodes before and the
    max over the nodes after (running maxima over the ``V`` columns: ``torch.cummax`` and a
    max with indices are slower here on the CPU, at ``V = 5``).
    """
    if aggr not in ("max", "min"):
        raise ValueError(f"reduce_over_neighbours: aggr must be 'max' or 'min', got '{aggr}'")
    is_max = aggr == "max"
    fill = float("-inf") if is_max else float("inf")
    nodes = values.size(1)
    if mask is not None:
        # Adding 0 or the fill per node: exact for finite values and faster than a
        # masked_fill over [B, V, H] (whose broadcast boolean path is slow on the CPU).
        values = (
            values + torch.zeros_like(mask, dtype=values.dtype).masked_fill_(~mask, fill)[..., None]
        )
    if nodes == 0 or (nodes == 1 and not self_loops):
        none = torch.zeros(values.size(0), nodes, dtype=torch.bool, device=values.device)
        return torch.full_like(values, fill), none
    has: OptTensor = None
    if self_loops:
        if is_max:
            reduced = values.amax(dim=1, keepdim=True)
        else:
            reduced = values.amin(dim=1, keepdim=True)
        if mask is not None:
            has = mask.any(dim=1, keepdim=True).expand_as(mask)
        return reduced.expand_as(values), has
    cols = values.unbind(dim=1)
    before = [cols[0]]  # before[i]: over the nodes 0..i
    for i in range(1, nodes - 1):
        before.append(_pick(before[-1], cols[i], is_max))
    after = [cols[nodes - 1]]  # built backwards; reversed: after[i] over the nodes i+1..V-1
    for i in range(nodes - 2, 0, -1):
        after.append(_pick(after[-1], cols[i], is_max))
    after = after[::-1]
    reduced_cols = [after[0]]
    for i in range(1, nodes - 1):
        reduced_cols.append(_pick(before[i - 1], after[i], is_max))
    reduced_cols.append(before[-1])
    reduced = torch.stack(reduced_cols, dim=1)
    if mask is not None:
        has = (mask.sum(dim=1, keepdim=True) - mask.long()) > 0
    return reduced, has


def _pick(a: Tensor, b: Tensor, is_max: bool) -> Tensor:
    return torch.maximum(a, b) if is_max else torch.minimum(a, b)
