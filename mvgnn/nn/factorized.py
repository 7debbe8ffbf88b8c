r"""EdgeConv-E with a factorised first layer, for the stacks of linear layers it builds itself.

EdgeConv-style layers feed ``h(x_i || x_j - x_i || e)`` for every edge. When ``h`` starts with
a linear map ``W = [W_1 | W_2 | W_3]`` that first layer factorises exactly:

    W (x_i || x_j - x_i || e) + b = ((W_1 - W_2) x_i + b) + W_2 x_j + W_3 e

so the node parts cost one matrix product per *node* instead of per *edge*, and each edge only
pays a gather-add (plus ``W_3 e``, cheap for a few edge features). The layers here build their
networks (:class:`LinearStack`) from widths and so know where the first layer is; a layer for
any network is :class:`~mvgnn.nn.EdgeConvE`.
"""

import itertools
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor
from torch_geometric.nn.conv import MessagePassing
from torch_geometric.typing import Adj, OptTensor, PairTensor, Size
from torch_geometric.utils import is_sparse

from mvgnn.nn.edge_conv_e import checked_inputs

if TYPE_CHECKING:
    from mvgnn.nn.dense import DenseEdgeConvE

__all__ = ["FactorizedEdgeConvE", "LinearStack"]


class LinearStack(torch.nn.Sequential):
    """``Linear(w_0, w_1), ReLU, ..., Linear(w_{n-1}, w_n)`` and, with ``act_last``, a last
    ``ReLU``: a :class:`torch.nn.Sequential` (state-dict keys ``0.weight``, ``0.bias``,
    ``2.weight``, ...) whose owner knows its first layer.

    Args:
        widths (Sequence[int]): ``[in, *hidden, out]``, at least two.
        act_last (bool): A ReLU after the last layer too (PyG ``MLP``'s ``plain_last=False``).
    """

    def __init__(self, widths: Sequence[int], act_last: bool = False):
        widths = [int(w) for w in widths]
        if len(widths) < 2 or min(widths) < 1:
            raise ValueError(f"LinearStack: widths must be two or more positive ints, got {widths}")
        layers: list[torch.nn.Module] = []
        for i, (fan_in, fan_out) in enumerate(itertools.pairwise(widths)):
            layers.append(torch.nn.Linear(fan_in, fan_out))
            if act_last or i < len(widths) - 2:
                layers.append(torch.nn.ReLU())
        super().__init__(*layers)
        self.widths = widths
        self.act_last = act_last

    def reset_parameters(self):
        for module in self:
            if isinstance(module, torch.nn.Linear):
                module.reset_parameters()

    def tail(self, h: Tensor) -> Tensor:
        """The stack after its first linear layer: ``stack(z) == tail(first(z))``."""
        for i, module in enumerate(self):
            if i > 0:
                h = module(h)
        return h


def edge_conv_stacks(
    in_channels: int,
    out_channels: int,
    edge_dim: int,
    hidden_channels: int | Sequence[int],
    edge_out_channels: int | None,
    act_last: bool,
) -> tuple[list[int], LinearStack, LinearStack | None]:
    """``(hidden widths, nn, edge_nn)`` of an EdgeConv-E layer built from widths."""
    if in_channels < 1 or out_channels < 1 or edge_dim < 0:
        raise ValueError(
            f"EdgeConvE: in_channels, out_channels must be >= 1 and edge_dim >= 0, got "
            f"{in_channels}, {out_channels}, {edge_dim}"
        )
    hidden = [hidden_channels] if isinstance(hidden_channels, int) else list(hidden_channels)
    nn = LinearStack([2 * in_channels + edge_dim, *hidden, out_channels], act_last)
    edge_nn = None
    if edge_out_channels is not None:
        edge_nn = LinearStack([in_channels + edge_dim, *hidden, edge_out_channels], act_last)
    return hidden, nn, edge_nn


class FactorizedEdgeConvE(MessagePassing):
    r"""EdgeConv-E (:class:`~mvgnn.nn.EdgeConvE`) whose networks are stacks of linear layers
    it builds itself, with the first layer computed per node.

    .. math::
        \mathbf{x}^{\prime}_i = \max_{j \in \mathcal{N}(i)}
        h_{\mathbf{\Theta}}(\mathbf{x}_i \, \Vert \, \mathbf{x}_j - \mathbf{x}_i
        \, \Vert \, \mathbf{e}_{j,i}),
        \qquad
        h_{\mathbf{\Theta}}(\cdot) = \mathrm{tail}\big((\mathbf{W}_1 - \mathbf{W}_2)
        \mathbf{x}_i + \mathbf{b} + \mathbf{W}_2 \mathbf{x}_j + \mathbf{W}_3
        \mathbf{e}_{j,i}\big),

    where :math:`[\mathbf{W}_1 \Vert \mathbf{W}_2 \Vert \mathbf{W}_3]` is the first linear
    layer of :math:`h_{\mathbf{\Theta}}` (:obj:`self.nn[0]`) and :math:`\mathrm{tail}` the rest
    of it: one product per node and a gather-add per edge instead of a product per edge. The
    result equals :class:`~mvgnn.nn.EdgeConvE` with the same :obj:`nn` up to float rounding.
    With :obj:`edge_out_channels`, also the edge update

    .. math::
        \mathbf{e}^{\prime}_{j,i} = g_{\mathbf{\Phi}}(\mathbf{x}_j - \mathbf{x}_i
        \, \Vert \, \mathbf{e}_{j,i}),

    factorised the same way. :meth:`dense` gives the layer on batches of complete graphs
    (:class:`~mvgnn.nn.DenseEdgeConvE`) with these very parameters.

    Args:
        in_channels (int): Size of each input sample.
        out_channels (int): Size of each output sample.
        edge_dim (int, optional): Edge feature dimensionality; 0 for none.
            (default: :obj:`0`)
        hidden_channels (int or Sequence[int], optional): Hidden widths of both networks;
            none for a single linear layer. (default: :obj:`()`)
        edge_out_channels (int, optional): If given, an edge network
            :math:`g_{\mathbf{\Phi}}` of this output width, and :meth:`forward` returns
            ``(x_out, edge_out)``. (default: :obj:`None`)
        act_last (bool, optional): A ReLU after the last linear layer too; otherwise only
            between layers. (default: :obj:`False`)
        aggr (str, optional): The aggregation scheme to use (:obj:`"add"`, :obj:`"mean"`,
            :obj:`"max"`, ...). (default: :obj:`"max"`)
        **kwargs (optional): Additional arguments of
            :class:`torch_geometric.nn.conv.MessagePassing`.

    The networks are :obj:`self.nn` and :obj:`self.edge_nn` (:class:`LinearStack`, a
    :class:`torch.nn.Sequential`): ``nn`` maps ``2 * in_channels + edge_dim -> *hidden ->
    out_channels``, ``edge_nn`` ``in_channels + edge_dim -> *hidden -> edge_out_channels``,
    ReLU between layers.

    Shapes:
        - **input:**
          node features :math:`(|\mathcal{V}|, F_{in})` or
          :math:`((|\mathcal{V_s}|, F_{in}), (|\mathcal{V_t}|, F_{in}))` if bipartite,
          edge indices :math:`(2, |\mathcal{E}|)` or a sparse adjacency (without edge
          features), edge features :math:`(|\mathcal{E}|, D)` or :math:`(|\mathcal{E}|)`
          (:obj:`edge_dim = 1`)
        - **output:** node features :math:`(|\mathcal{V}|, F_{out})` or
          :math:`(|\mathcal{V}_t|, F_{out})` if bipartite; with :obj:`edge_out_channels`
          also edge features :math:`(|\mathcal{E}|, F_{e})`

    Isolated nodes (no incoming edge) get zeros, as PyG's aggregations give them.
    """

    # The argument types of PyG's generated (scriptable) propagate and edge_updater: the
    # first-layer terms of the targets [N_t, H] and the sources [N_s, H], and the edge block
    # of the first weight [H, D]. As class attributes (see EdgeConvE).
    propagate_type: ClassVar[dict[str, Any]] = {
        "h_target": Tensor,
        "h_source": Tensor,
        "edge_attr": OptTensor,
        "w_edge": OptTensor,
    }
    edge_updater_type: ClassVar[dict[str, Any]] = propagate_type

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        edge_dim: int = 0,
        hidden_channels: int | Sequence[int] = (),
        edge_out_channels: int | None = None,
        act_last: bool = False,
        aggr: str = "max",
        **kwargs,
    ):
        super().__init__(aggr=aggr, **kwargs)
        hidden, self.nn, self.edge_nn = edge_conv_stacks(
            in_channels, out_channels, edge_dim, hidden_channels, edge_out_channels, act_last
        )
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.edge_dim = edge_dim
        self.hidden_channels = hidden
        self.edge_out_channels = edge_out_channels
        self.act_last = act_last
        self.reset_parameters()

    def reset_parameters(self):
        super().reset_parameters()
        self.nn.reset_parameters()
        if self.edge_nn is not None:
            self.edge_nn.reset_parameters()

    def forward(
        self,
        x: Tensor | PairTensor,
        edge_index: Adj,
        edge_attr: OptTensor = None,
        size: Size = None,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Node features ``[N_t, F_out]``; with ``edge_nn`` ``(nodes, edges [E, F_e])``."""
        x, edge_attr = checked_inputs(x, edge_index, edge_attr)
        check_widths(x[0].size(-1), edge_attr, self.in_channels, self.edge_dim)
        if size is None and not is_sparse(edge_index):
            # No node-sized argument goes to propagate, so PyG could not infer the number
            # of targets (isolated trailing nodes would be dropped).
            size = (x[0].size(0), x[1].size(0))
        # PyG's generated collect takes x_j from x[0] and x_i from x[1] for either flow (the
        # flow only picks which edge_index row indexes which); the projections do the same.
        x_j, x_i = x[0], x[1]
        first = self.nn[0]
        w_i, w_j, w_e = first.weight.split([x_j.size(-1), x_j.size(-1), self.edge_dim], dim=1)
        h_source = F.linear(x_j, w_j)
        out = self.propagate(
            edge_index,
            h_target=target_term(x_i, w_i, w_j, first.bias, x_j, h_source),
            h_source=h_source,
            edge_attr=edge_attr,
            w_edge=w_e if edge_attr is not None else None,
            size=size,
        )
        if self.edge_nn is None:
            return out
        first = self.edge_nn[0]
        w_x, w_e = first.weight.split([x_j.size(-1), self.edge_dim], dim=1)
        edge_out = self.edge_updater(
            edge_index,
            h_target=F.linear(x_i, -w_x, first.bias),
            h_source=F.linear(x_j, w_x),
            edge_attr=edge_attr,
            w_edge=w_e if edge_attr is not None else None,
            size=size,
        )
        return out, edge_out

    def message(
        self,
        h_target: Tensor,
        h_source: Tensor,
        edge_attr: OptTensor,
        w_edge: OptTensor,
        edge_index_i: Tensor,
        edge_index_j: Tensor,
    ) -> Tensor:
        pre = first_layer(h_target, edge_index_i, h_source, edge_index_j, edge_attr, w_edge)
        return self.nn.tail(pre)

    def edge_update(
        self,
        h_target: Tensor,
        h_source: Tensor,
        edge_attr: OptTensor,
        w_edge: OptTensor,
        edge_index_i: Tensor,
        edge_index_j: Tensor,
    ) -> Tensor:
        assert self.edge_nn is not None
        pre = first_layer(h_target, edge_index_i, h_source, edge_index_j, edge_attr, w_edge)
        return self.edge_nn.tail(pre)

    def dense(self) -> "DenseEdgeConvE":
        """This layer on batches of complete graphs, computing with this layer's own
        :obj:`nn` and :obj:`edge_nn` (the same modules, so the same parameters: training,
        loading a state dict or moving either moves both). Not a submodule: build it once
        and keep it outside the module tree (a model's state dict then holds the weights
        once)."""
        from mvgnn.nn.dense import DenseEdgeConvE

        return DenseEdgeConvE.sharing(self)

    def __repr__(self) -> str:
        return f"{self.__class__.__name__}({stack_repr(self)})"


def stack_repr(layer: Any) -> str:
    """``in, out[, edge_dim=..][, hidden_channels=..][, ...]`` of a layer built from widths."""
    text = f"{layer.in_channels}, {layer.out_channels}"
    if layer.edge_dim:
        text += f", edge_dim={layer.edge_dim}"
    if layer.hidden_channels:
        text += f", hidden_channels={layer.hidden_channels}"
    if layer.edge_out_channels is not None:
        text += f", edge_out_channels={layer.edge_out_channels}"
    if layer.act_last:
        text += ", act_last=True"
    if str(layer.aggr) != "max":
        text += f", aggr={layer.aggr}"
    return text


def check_widths(width: int, edge_attr: OptTensor, in_channels: int, edge_dim: int) -> None:
    """The node and edge feature widths a layer built from widths takes."""
    got = 0 if edge_attr is None else edge_attr.size(-1)
    if width != in_channels or got != edge_dim:
        raise ValueError(
            f"EdgeConvE: the layer takes in_channels={in_channels} node and edge_dim="
            f"{edge_dim} edge features, got {width} and {got}"
        )


def first_layer(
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


def target_term(
    x_i: Tensor, w_i: Tensor, w_j: Tensor, bias: OptTensor, x_j: Tensor, h_source: Tensor
) -> Tensor:
    """``x_i @ (w_i - w_j).T + bias``: ``[..., N_i, H]``, the cheaper of two exact ways.

    Where targets and sources are the same nodes, fewer than the feature width, subtract
    the ``[N, H]`` outputs (``h_source = x_j @ w_j.T`` exists already) rather than the
    strided ``[H, F]`` weight blocks, which costs more than the products on small graphs.
    Compiled, scripted or exported: one form for every size (a test of the size would
    compile twice).
    """
    if torch.jit.is_scripting():
        return F.linear(x_i, w_i - w_j, bias)
    if not torch.compiler.is_compiling() and x_i is x_j and x_i.shape[:-1].numel() < x_i.size(-1):
        return F.linear(x_i, w_i, bias) - h_source
    return F.linear(x_i, w_i - w_j, bias)
