"""EdgeConv-E (Wu et al., ICCV 2021, eq. 2): EdgeConv with edge attributes in the message."""

import itertools
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor
from torch_geometric.nn.conv import MessagePassing
from torch_geometric.nn.inits import reset
from torch_geometric.typing import Adj, OptTensor, PairTensor, Size
from torch_geometric.utils import is_sparse

from mvgnn.nn.dense import aggregate_neighbours, neighbour_index, reduce_over_neighbours
from mvgnn.nn.factorized import FirstLinear, is_monotone_after_first_linear, split_first_linear

__all__ = ["EdgeConvE"]


class EdgeConvE(MessagePassing):
    r"""EdgeConv with edge attributes, from the `"Graph-Based 3D Multi-Person Pose Estimation
    Using Multi-View Images" <https://arxiv.org/abs/2109.05885>`_ paper (eq. 2).

    .. math::
        \mathbf{x}^{\prime}_i = \max_{j \in \mathcal{N}(i)}
        h_{\mathbf{\Theta}}(\mathbf{x}_i \, \Vert \, \mathbf{x}_j - \mathbf{x}_i
        \, \Vert \, \mathbf{e}_{j,i}),

    and, if :obj:`edge_nn` is given, an edge update read from the same layer:

    .. math::
        \mathbf{e}^{\prime}_{j,i} = g_{\mathbf{\Phi}}(\mathbf{x}_j - \mathbf{x}_i
        \, \Vert \, \mathbf{e}_{j,i}).

    Without edge attributes this is exactly :class:`torch_geometric.nn.conv.EdgeConv`.

    When a network starts with a linear layer (``torch.nn.Linear``,
    ``torch_geometric.nn.Linear``, a ``torch.nn.Sequential`` starting with one, or
    ``torch_geometric.nn.MLP``), its first layer is computed *factorised*:
    :math:`\mathbf{W}[\mathbf{x}_i \Vert \mathbf{x}_j - \mathbf{x}_i \Vert \mathbf{e}] =
    (\mathbf{W}_1 - \mathbf{W}_2)\mathbf{x}_i + \mathbf{W}_2 \mathbf{x}_j + \mathbf{W}_3
    \mathbf{e}`, i.e. one product per node and a gather-add per edge. The result equals the
    per-edge computation up to float rounding; :obj:`factorized=False` forces the latter.

    :meth:`forward_dense` runs the same layer on a batch of equal-size complete graphs held as
    dense tensors (``[B, V, F]``), with an optional validity mask per node.

    Args:
        nn (torch.nn.Module): The network :math:`h_{\mathbf{\Theta}}` mapping
            concatenated features of shape :obj:`[-1, 2 * in_channels + edge_dim]` to
            :obj:`[-1, out_channels]` (:obj:`edge_dim = 0` without edge attributes),
            *e.g.* a :class:`torch.nn.Sequential`.
        edge_nn (torch.nn.Module, optional): The network :math:`g_{\mathbf{\Phi}}` mapping
            :obj:`[-1, in_channels + edge_dim]` to :obj:`[-1, edge_out_channels]`. If given,
            :meth:`forward` returns ``(x_out, edge_out)``; the edge outputs come from
            :meth:`edge_updater`. (default: :obj:`None`)
        aggr (str, optional): The aggregation scheme (:obj:`"max"`, :obj:`"mean"`,
            :obj:`"add"`, ...; the dense path takes :obj:`"max"`, :obj:`"min"`,
            :obj:`"sum"`/:obj:`"add"`, :obj:`"mean"`). (default: :obj:`"max"`)
        factorized (bool, optional): Use the factorised first layer where it applies.
            (default: :obj:`True`)
        **kwargs (optional): Additional arguments of
            :class:`torch_geometric.nn.conv.MessagePassing`.

    Shapes:
        - **input:**
          node features :math:`(|\mathcal{V}|, F_{in})` or
          :math:`((|\mathcal{V_s}|, F_{in}), (|\mathcal{V_t}|, F_{in}))` if bipartite,
          edge indices :math:`(2, |\mathcal{E}|)`,
          edge features :math:`(|\mathcal{E}|, D)` or :math:`(|\mathcal{E}|)` *(optional)*
        - **output:** node features :math:`(|\mathcal{V}|, F_{out})` or
          :math:`(|\mathcal{V}_t|, F_{out})` if bipartite; with :obj:`edge_nn` also edge
          features :math:`(|\mathcal{E}|, F_{e})`

    Isolated nodes (no incoming edge) get zeros, as PyG's aggregations give them.
    """

    # Explicit signatures for PyG's generated propagate/edge_updater. Both paths pass every
    # argument, the unused ones as None: the naive path the node features `x`; the factorised
    # path the first-layer node terms (`*_target` [N_i, H], `*_source` [N_j, H]) and the edge
    # block of the first weight (`w_edge` [H, D]).
    propagate_type: ClassVar[dict[str, Any]] = {
        "x": PairTensor | None,
        "edge_attr": OptTensor,
        "h_target": OptTensor,
        "h_source": OptTensor,
        "w_edge": OptTensor,
    }
    edge_updater_type: ClassVar[dict[str, Any]] = {
        "x": PairTensor | None,
        "edge_attr": OptTensor,
        "g_target": OptTensor,
        "g_source": OptTensor,
        "w_edge": OptTensor,
    }

    def __init__(
        self,
        nn: Callable,
        edge_nn: Callable | None = None,
        aggr: str = "max",
        factorized: bool = True,
        **kwargs,
    ):
        super().__init__(aggr=aggr, **kwargs)
        self.nn = nn
        self.edge_nn = edge_nn
        self.factorized = factorized
        self.reset_parameters()

    @classmethod
    def mlp(
        cls,
        in_channels: int,
        out_channels: int,
        edge_dim: int = 0,
        hidden_channels: int | Sequence[int] = (),
        edge_out_channels: int | None = None,
        act_last: bool = False,
        **kwargs,
    ) -> "EdgeConvE":
        """An EdgeConvE whose networks are ``Linear``/``ReLU`` stacks built from widths.

        ``nn``: ``2 * in_channels + edge_dim -> *hidden_channels -> out_channels``, ReLU
        between layers and, with ``act_last``, after the last one (PyG ``MLP``'s
        ``plain_last`` convention otherwise). ``edge_nn`` (only if ``edge_out_channels`` is
        given): ``in_channels + edge_dim -> *hidden_channels -> edge_out_channels``, same
        activations. Other keyword arguments go to the constructor.
        """
        hidden = [hidden_channels] if isinstance(hidden_channels, int) else list(hidden_channels)
        nn = _linear_stack([2 * in_channels + edge_dim, *hidden, out_channels], act_last)
        edge_nn = None
        if edge_out_channels is not None:
            edge_nn = _linear_stack([in_channels + edge_dim, *hidden, edge_out_channels], act_last)
        return cls(nn, edge_nn=edge_nn, **kwargs)

    def reset_parameters(self):
        super().reset_parameters()
        reset(self.nn)
        if self.edge_nn is not None:
            reset(self.edge_nn)

    def forward(
        self,
        x: Tensor | PairTensor,
        edge_index: Adj,
        edge_attr: OptTensor = None,
        size: Size = None,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Node features ``[N_t, F_out]``, and ``(nodes, edges [E, F_e])`` with ``edge_nn``."""
        if isinstance(x, Tensor):
            x = (x, x)
        edge_attr = self._checked_edge_attr(x, edge_index, edge_attr)
        if size is None and not is_sparse(edge_index):
            # The factorised path passes no node-sized pair to propagate, so PyG could not
            # infer the number of targets (isolated trailing nodes would be dropped).
            size = (x[0].size(0), x[1].size(0))
        # PyG's generated collect takes x_j from x[0] and x_i from x[1] for either flow (the
        # flow only picks which edge_index row indexes which); the projections do the same.
        x_j, x_i = x
        width = x_j.size(-1)

        first = split_first_linear(self.nn) if self.factorized else None
        if first is None:
            _check_in_features(self.nn, [width, width], edge_attr, "nn")
            out = self.propagate(
                edge_index,
                x=x,
                edge_attr=edge_attr,
                h_target=None,
                h_source=None,
                w_edge=None,
                size=size,
            )
        else:
            w_i, w_j, w_e = _split_weight(first, [width, width], edge_attr, "nn")
            h_source = F.linear(x_j, w_j)
            out = self.propagate(
                edge_index,
                x=None,
                edge_attr=edge_attr,
                h_target=_target_term(x_i, w_i, w_j, first.bias, x_j, h_source),
                h_source=h_source,
                w_edge=w_e,
                size=size,
            )
        if self.edge_nn is None:
            return out

        first = split_first_linear(self.edge_nn) if self.factorized else None
        if first is None:
            _check_in_features(self.edge_nn, [width], edge_attr, "edge_nn")
            edge_out = self.edge_updater(
                edge_index,
                x=x,
                edge_attr=edge_attr,
                g_target=None,
                g_source=None,
                w_edge=None,
                size=size,
            )
        else:
            w_x, w_e = _split_weight(first, [width], edge_attr, "edge_nn")
            edge_out = self.edge_updater(
                edge_index,
                x=None,
                edge_attr=edge_attr,
                g_target=F.linear(x_i, -w_x, first.bias),
                g_source=F.linear(x_j, w_x),
                w_edge=w_e,
                size=size,
            )
        return out, edge_out

    def message(
        self,
        x_i: OptTensor,
        x_j: OptTensor,
        edge_attr: OptTensor,
        h_target: OptTensor,
        h_source: OptTensor,
        w_edge: OptTensor,
        edge_index_i: Tensor,
        edge_index_j: Tensor,
    ) -> Tensor:
        if h_target is not None and h_source is not None:
            pre = _first_layer(h_target, edge_index_i, h_source, edge_index_j, edge_attr, w_edge)
            return _tail(self.nn)(pre)
        assert x_i is not None and x_j is not None
        return self.nn(_concat(x_i, x_j, edge_attr))

    def edge_update(
        self,
        x_i: OptTensor,
        x_j: OptTensor,
        edge_attr: OptTensor,
        g_target: OptTensor,
        g_source: OptTensor,
        w_edge: OptTensor,
        edge_index_i: Tensor,
        edge_index_j: Tensor,
    ) -> Tensor:
        assert self.edge_nn is not None
        if g_target is not None and g_source is not None:
            pre = _first_layer(g_target, edge_index_i, g_source, edge_index_j, edge_attr, w_edge)
            return _tail(self.edge_nn)(pre)
        assert x_i is not None and x_j is not None
        diff = x_j - x_i
        return self.edge_nn(diff if edge_attr is None else torch.cat([diff, edge_attr], dim=-1))

    def forward_dense(
        self,
        x: Tensor,
        edge_attr: OptTensor = None,
        mask: OptTensor = None,
        self_loops: bool = False,
    ) -> Tensor | tuple[Tensor, Tensor]:
        r"""The layer on ``B`` complete graphs of ``V`` nodes each, as dense tensors.

        Equals :meth:`forward` on the equivalent sparse graph: node ``b * V + v``; an edge
        ``j -> i`` for every ordered pair of nodes of the same graph with ``j != i`` (all pairs
        with ``self_loops=True``) whose source ``j`` is valid. That graph is
        ``torch_geometric.utils.dense_to_sparse(pairs)`` of the ``[B, V, V]`` pair mask, and
        its edge attributes are ``edge_attr[pairs]``.

        A masked node sends no messages but still receives them (its row is computed; drop
        it downstream if it means nothing); a node with no valid neighbour gets zeros. The
        features of masked nodes may be anything finite.
        The first layer is factorised as in :meth:`forward`; with max / min aggregation, no
        edge features and an ``nn`` of one linear layer and non-decreasing activations (e.g.
        ``Linear, ReLU``), the source terms are reduced before the activations
        (``tail(a_i + max_j b_j)``, the same values for ``O(B V H)`` work instead of
        ``O(B V^2 H)``). Note that normalisation layers
        that use statistics across rows (BatchNorm in training, PyG's graph-mode
        ``LayerNorm``) also see the messages of masked sources here, which the sparse graph
        lacks.

        Args:
            x (torch.Tensor): Node features ``[B, V, F]``.
            edge_attr (torch.Tensor, optional): Edge features ``[B, V, V, D]`` (or
                ``[B, V, V]`` for one feature) indexed ``[b, source, target]``
                (``to_dense_adj``'s layout); the diagonal is read only with ``self_loops``.
            mask (torch.Tensor, optional): ``[B, V]`` bool, ``False`` for nodes that send
                nothing (*e.g.* a view where the point falls outside the image).
            self_loops (bool): Include the ``i -> i`` messages. (default: :obj:`False`;
                a self-message :math:`h(\mathbf{x}_i \Vert \mathbf{0} \Vert \mathbf{e}_{i,i})`
                carries no cross-view information)

        Returns:
            ``[B, V, F_out]``; with :obj:`edge_nn` also edge features ``[B, V, V, F_e]``
            indexed ``[b, source, target]``, zero where there is no edge.
        """
        nodes, edge_attr, mask = self._checked_dense(x, edge_attr, mask)
        reduced = self._reduces_before_tail(edge_attr)
        if reduced and self.edge_nn is None:
            return self._dense_reduced(x, mask, self_loops)
        nbr = neighbour_index(nodes, self_loops, device=x.device)  # [V, K]
        tgt = torch.arange(nodes, device=x.device).unsqueeze(1).expand_as(nbr)
        # Per (target i, k-th source): edge features of nbr[i, k] -> i, and source validity.
        e_nb = None if edge_attr is None else edge_attr[:, nbr, tgt]  # [B, V, K, D]
        valid = None if mask is None else mask[:, nbr]  # [B, V, K]

        if reduced:
            out = self._dense_reduced(x, mask, self_loops)
        else:
            messages = _dense_apply(
                self.nn, x, e_nb, nbr, with_x_i=True, factorized=self.factorized
            )
            out = aggregate_neighbours(messages, valid, str(self.aggr))
        if self.edge_nn is None:
            return out

        edges = _dense_apply(self.edge_nn, x, e_nb, nbr, with_x_i=False, factorized=self.factorized)
        if valid is not None:
            edges = edges.masked_fill(~valid.unsqueeze(-1), 0.0)
        edge_out = edges.new_zeros(x.size(0), nodes, nodes, edges.size(-1))
        edge_out[:, nbr, tgt] = edges
        return out, edge_out

    def _reduces_before_tail(self, edge_attr: OptTensor) -> bool:
        """Whether the dense path may reduce the source terms before ``nn``'s activations:
        max / min aggregation, no edge features, and an ``nn`` of one linear layer and
        non-decreasing activations (:func:`~mvgnn.nn.factorized.is_monotone_after_first_linear`)."""
        return (
            self.factorized
            and edge_attr is None
            and str(self.aggr) in ("max", "min")
            and is_monotone_after_first_linear(self.nn)
        )

    def _dense_reduced(self, x: Tensor, mask: OptTensor, self_loops: bool) -> Tensor:
        r"""The node outputs ``[B, V, F_out]`` as ``tail(a_i + max_{j valid} b_j)`` with the
        factorised terms ``a = (W_1 - W_2) x + b``, ``b = W_2 x``: exactly the max of the
        messages (float addition and the tail are monotone), for ``O(B V H)`` work instead of
        ``O(B V^2 H)``; zeros for a node without a valid source."""
        first = split_first_linear(self.nn)
        assert first is not None
        w_i, w_j, _ = _split_weight(first, [x.size(-1), x.size(-1)], None, "nn")
        h_src = F.linear(x, w_j)  # [B, V, H]
        h_dst = _target_term(x, w_i, w_j, first.bias, x, h_src)
        best, has = reduce_over_neighbours(h_src, mask, str(self.aggr), self_loops)
        out = first.tail(h_dst + best)
        if has is None or (str(self.aggr) == "max" and _tail_zeroes_minus_inf(self.nn)):
            return out  # a node without a valid source has best = -inf and reads 0 already
        return torch.where(has.unsqueeze(-1), out, torch.zeros_like(out))

    def __repr__(self) -> str:
        edge = "" if self.edge_nn is None else f", edge_nn={self.edge_nn}"
        return f"{self.__class__.__name__}(nn={self.nn}{edge})"

    # Input checks ###########################################################################

    def _checked_edge_attr(self, x: PairTensor, edge_index: Adj, edge_attr: OptTensor) -> OptTensor:
        name = self.__class__.__name__
        if x[0].dim() != 2 or x[1].dim() != 2:
            raise ValueError(
                f"{name}: node features must be [N, F], got {tuple(x[0].shape)} (source) and "
                f"{tuple(x[1].shape)} (target)"
            )
        if x[0].size(-1) != x[1].size(-1):
            raise ValueError(
                f"{name}: source and target features need the same width for x_j - x_i, got "
                f"{x[0].size(-1)} and {x[1].size(-1)}"
            )
        if edge_attr is None:
            return None
        if is_sparse(edge_index):
            raise ValueError(
                f"{name}: edge_attr needs edge_index as a [2, E] tensor; a sparse adjacency "
                "orders its edges differently from edge_attr"
            )
        if edge_attr.dim() == 1:
            edge_attr = edge_attr.unsqueeze(-1)
        if edge_attr.dim() != 2 or edge_attr.size(0) != edge_index.size(1):
            raise ValueError(
                f"{name}: edge_attr must be [E, D] or [E] with E = {edge_index.size(1)} edges, "
                f"got {tuple(edge_attr.shape)}"
            )
        return edge_attr

    def _checked_dense(
        self, x: Tensor, edge_attr: OptTensor, mask: OptTensor
    ) -> tuple[int, OptTensor, OptTensor]:
        name = f"{self.__class__.__name__}.forward_dense"
        if x.dim() != 3:
            raise ValueError(f"{name}: x must be [B, V, F], got {tuple(x.shape)}")
        batch, nodes = x.shape[:2]
        if edge_attr is not None:
            if edge_attr.dim() == 3:
                edge_attr = edge_attr.unsqueeze(-1)
            if edge_attr.dim() != 4 or tuple(edge_attr.shape[:3]) != (batch, nodes, nodes):
                raise ValueError(
                    f"{name}: edge_attr must be [B, V, V, D] = [{batch}, {nodes}, {nodes}, D] "
                    f"(or [B, V, V]), got {tuple(edge_attr.shape)}"
                )
        if mask is not None and (mask.dtype != torch.bool or tuple(mask.shape) != (batch, nodes)):
            raise ValueError(
                f"{name}: mask must be a bool tensor [B, V] = [{batch}, {nodes}], got "
                f"{mask.dtype} {tuple(mask.shape)}"
            )
        return nodes, edge_attr, mask


def _linear_stack(widths: list[int], act_last: bool) -> torch.nn.Sequential:
    layers: list[torch.nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(itertools.pairwise(widths)):
        layers.append(torch.nn.Linear(fan_in, fan_out))
        if act_last or i < len(widths) - 2:
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers)


def _concat(x_i: Tensor, x_j: Tensor, edge_attr: OptTensor) -> Tensor:
    parts = [x_i, x_j - x_i] if edge_attr is None else [x_i, x_j - x_i, edge_attr]
    return torch.cat(parts, dim=-1)


def _first_layer(
    target: Tensor,
    index_i: Tensor,
    source: Tensor,
    index_j: Tensor,
    edge_attr: OptTensor,
    w_edge: OptTensor,
) -> Tensor:
    """``target[index_i] + source[index_j] (+ edge_attr @ w_edge.T)``: ``[E, H]``.

    One ``embedding_bag`` (sum of two rows per edge) writes the ``[E, H]`` result once, where
    two gathers and an add would write it three times; the edge term fuses into ``addmm``.
    """
    table = torch.cat([target, source], dim=0)
    bags = torch.stack([index_i, index_j + target.size(0)], dim=1)
    pre = F.embedding_bag(bags, table, mode="sum")
    if edge_attr is None or w_edge is None:
        return pre
    # In place: embedding_bag's backward does not read its output.
    return pre.addmm_(edge_attr, w_edge.t())


def _target_term(
    x_i: Tensor, w_i: Tensor, w_j: Tensor, bias: OptTensor, x_j: Tensor, h_source: Tensor
) -> Tensor:
    """``x_i @ (w_i - w_j).T + bias``: ``[..., N_i, H]``, the cheaper of two exact ways.

    Where targets and sources are the same nodes, fewer than the feature width, subtract
    the ``[N, H]`` outputs (``h_source = x_j @ w_j.T`` exists already) rather than the
    strided ``[H, F]`` weight blocks, which costs more than the products on small graphs.
    """
    # Compiled, one form for every size (asked first: a test of the size would compile twice).
    if not torch.compiler.is_compiling() and x_i is x_j and x_i.shape[:-1].numel() < x_i.size(-1):
        return F.linear(x_i, w_i, bias) - h_source
    return F.linear(x_i, w_i - w_j, bias)


# Activations that map -inf to 0, and those that keep 0 at 0.
_ZERO_AT_MINUS_INF = (torch.nn.ReLU, torch.nn.ReLU6, torch.nn.Sigmoid)
_ZERO_AT_ZERO = (torch.nn.ReLU, torch.nn.ReLU6, torch.nn.Identity, torch.nn.Tanh,
                 torch.nn.LeakyReLU)  # fmt: skip


def _tail_zeroes_minus_inf(network: Callable) -> bool:
    """Whether the activations after ``network``'s first linear layer map ``-inf`` to exactly
    0 (a ``Sequential`` whose second module is a ReLU, ReLU6 or Sigmoid, followed only by
    activations that keep 0): then a max over no valid source (``-inf``) reads 0 without a
    ``torch.where``, which is ~10x slower than the arithmetic around it on this CPU."""
    if type(network) is not torch.nn.Sequential or len(network) < 2:
        return False
    rest = list(network)[1:]
    return type(rest[0]) in _ZERO_AT_MINUS_INF and all(type(m) in _ZERO_AT_ZERO for m in rest[1:])


def _tail(network: Callable) -> Callable[[Tensor], Tensor]:
    first = split_first_linear(network)
    assert first is not None
    return first.tail


def _edge_dim(edge_attr: OptTensor) -> int:
    return 0 if edge_attr is None else edge_attr.size(-1)


def _split_weight(
    first: FirstLinear, node_widths: list[int], edge_attr: OptTensor, name: str
) -> list[Tensor]:
    """Column blocks of the first weight: one per node part, then the edge part."""
    widths = [*node_widths, _edge_dim(edge_attr)]
    _raise_on_width(first.weight.size(1), widths, name)
    return list(first.weight.split(widths, dim=1))


def _check_in_features(
    network: Callable, node_widths: list[int], edge_attr: OptTensor, name: str
) -> None:
    """The naive path's check: only where the first layer is identifiable."""
    first = split_first_linear(network)
    if first is not None:
        _raise_on_width(first.weight.size(1), [*node_widths, _edge_dim(edge_attr)], name)


def _raise_on_width(in_features: int, widths: list[int], name: str) -> None:
    if in_features != sum(widths):
        parts = "x_i, x_j - x_i" if len(widths) == 3 else "x_j - x_i"
        raise ValueError(
            f"EdgeConvE: the first layer of `{name}` takes {in_features} input features, but "
            f"concat({parts}, edge_attr) has {' + '.join(map(str, widths))} = {sum(widths)}"
        )


def _dense_apply(
    network: Callable, x: Tensor, e_nb: OptTensor, nbr: Tensor, with_x_i: bool, factorized: bool
) -> Tensor:
    """``network(concat([x_i,] x_j - x_i[, e]))`` for every (target i, source nbr[i, k]).

    ``x [B, V, F]``, ``e_nb [B, V, K, D]``, ``nbr [V, K]`` -> ``[B, V, K, C]``.
    """
    batch, nodes, width = x.shape
    neighbours = nbr.size(1)
    node_widths = [width, width] if with_x_i else [width]
    name = "nn" if with_x_i else "edge_nn"
    first = split_first_linear(network) if factorized else None
    if first is None:
        _check_in_features(network, node_widths, e_nb, name)
        x_i = x.unsqueeze(2).expand(batch, nodes, neighbours, width)
        diff = x[:, nbr] - x_i
        parts = [x_i, diff] if with_x_i else [diff]
        if e_nb is not None:
            parts.append(e_nb)
        inputs = torch.cat(parts, dim=-1)
        flat = network(inputs.reshape(-1, inputs.size(-1)))
    else:
        blocks = _split_weight(first, node_widths, e_nb, name)
        w_j = blocks[len(node_widths) - 1]
        h_src = F.linear(x, w_j)  # [B, V, H]
        if with_x_i:
            h_dst = _target_term(x, blocks[0], w_j, first.bias, x, h_src)
        else:
            h_dst = F.linear(x, -w_j, first.bias)
        # Flattened, the dense batch is a sparse graph with node b * V + v: reuse its
        # one-pass gather-add rather than broadcasting [B, V, 1, H] + [B, V, K, H].
        rows, hidden = batch * nodes, h_src.size(-1)
        offset = (torch.arange(batch, device=x.device) * nodes).view(batch, 1, 1)
        index_i = (offset + torch.arange(nodes, device=x.device).view(1, nodes, 1)).expand(
            batch, nodes, neighbours
        )
        index_j = offset + nbr  # [B, V, K]
        e_flat = None if e_nb is None else e_nb.reshape(rows * neighbours, e_nb.size(-1))
        pre = _first_layer(
            h_dst.reshape(rows, hidden),
            index_i.reshape(-1),
            h_src.reshape(rows, hidden),
            index_j.reshape(-1),
            e_flat,
            blocks[-1] if e_nb is not None else None,
        )
        flat = first.tail(pre)
    return flat.reshape(batch, nodes, neighbours, flat.size(-1))
