"""EdgeConv-E (Wu et al., ICCV 2021, eq. 2): EdgeConv with edge attributes in the message."""

from collections.abc import Callable
from typing import Any, ClassVar

import torch
from torch import Tensor
from torch_geometric.nn.conv import MessagePassing
from torch_geometric.nn.inits import reset
from torch_geometric.typing import Adj, OptTensor, PairTensor, Size
from torch_geometric.utils import is_sparse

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

    :math:`h_{\mathbf{\Theta}}` and :math:`g_{\mathbf{\Phi}}` are any networks, run once per
    edge on the concatenation. Without edge attributes the layer is exactly
    :class:`torch_geometric.nn.conv.EdgeConv`.
    :class:`~mvgnn.nn.FactorizedEdgeConvE` computes the same function for stacks of linear
    layers it builds itself, with the first layer evaluated per node rather than per edge, and
    :class:`~mvgnn.nn.DenseEdgeConvE` on batches of complete graphs.

    Args:
        nn (torch.nn.Module): The network :math:`h_{\mathbf{\Theta}}` mapping
            concatenated features of shape :obj:`[-1, 2 * in_channels + edge_dim]` to
            :obj:`[-1, out_channels]` (:obj:`edge_dim = 0` without edge attributes),
            *e.g.* a :class:`torch.nn.Sequential`.
        edge_nn (torch.nn.Module, optional): The network :math:`g_{\mathbf{\Phi}}` mapping
            :obj:`[-1, in_channels + edge_dim]` to :obj:`[-1, edge_out_channels]`. If given,
            :meth:`forward` returns ``(x_out, edge_out)``, the edge outputs computed by
            :meth:`edge_updater`. (default: :obj:`None`)
        aggr (str, optional): The aggregation scheme to use (:obj:`"add"`, :obj:`"mean"`,
            :obj:`"max"`, ...). (default: :obj:`"max"`)
        **kwargs (optional): Additional arguments of
            :class:`torch_geometric.nn.conv.MessagePassing`.

    Shapes:
        - **input:**
          node features :math:`(|\mathcal{V}|, F_{in})` or
          :math:`((|\mathcal{V_s}|, F_{in}), (|\mathcal{V_t}|, F_{in}))` if bipartite,
          edge indices :math:`(2, |\mathcal{E}|)` or a sparse adjacency (without edge
          features: a sparse matrix orders its entries, not the caller's edges),
          edge features :math:`(|\mathcal{E}|, D)` or :math:`(|\mathcal{E}|)` *(optional)*
        - **output:** node features :math:`(|\mathcal{V}|, F_{out})` or
          :math:`(|\mathcal{V}_t|, F_{out})` if bipartite; with :obj:`edge_nn` also edge
          features :math:`(|\mathcal{E}|, F_{e})`

    Isolated nodes (no incoming edge) get zeros, as PyG's aggregations give them.
    """

    # The argument types of PyG's generated (and scriptable) propagate and edge_updater, as
    # class attributes: the generated code star-imports this module, which exports only
    # its classes, and these are written out in names it can resolve.
    propagate_type: ClassVar[dict[str, Any]] = {"x": PairTensor, "edge_attr": OptTensor}
    edge_updater_type: ClassVar[dict[str, Any]] = {"x": PairTensor, "edge_attr": OptTensor}

    def __init__(self, nn: Callable, edge_nn: Callable | None = None, aggr: str = "max", **kwargs):
        super().__init__(aggr=aggr, **kwargs)
        self.nn = nn
        self.edge_nn = edge_nn
        self.reset_parameters()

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
        """Node features ``[N_t, F_out]``; with ``edge_nn`` ``(nodes, edges [E, F_e])``."""
        x, edge_attr = checked_inputs(x, edge_index, edge_attr)
        out = self.propagate(edge_index, x=x, edge_attr=edge_attr, size=size)
        if self.edge_nn is None:
            return out
        edge_out = self.edge_updater(edge_index, x=x, edge_attr=edge_attr, size=size)
        return out, edge_out

    def message(self, x_i: Tensor, x_j: Tensor, edge_attr: OptTensor) -> Tensor:
        if edge_attr is None:
            return self.nn(torch.cat([x_i, x_j - x_i], dim=-1))
        return self.nn(torch.cat([x_i, x_j - x_i, edge_attr], dim=-1))

    def edge_update(self, x_i: Tensor, x_j: Tensor, edge_attr: OptTensor) -> Tensor:
        assert self.edge_nn is not None
        if edge_attr is None:
            return self.edge_nn(x_j - x_i)
        return self.edge_nn(torch.cat([x_j - x_i, edge_attr], dim=-1))

    def __repr__(self) -> str:
        if self.edge_nn is None:
            return f"{self.__class__.__name__}(nn={self.nn})"
        return f"{self.__class__.__name__}(nn={self.nn}, edge_nn={self.edge_nn})"


# Input checks shared by the EdgeConv-E layers (TorchScript compiles them too) ##############


def checked_inputs(
    x: Tensor | PairTensor, edge_index: Adj, edge_attr: OptTensor
) -> tuple[PairTensor, OptTensor]:
    """``(x_j source, x_i target)`` features and ``edge_attr`` as ``[E, D]``, checked."""
    if isinstance(x, Tensor):
        x = (x, x)
    check_node_features(x)
    return x, checked_edge_attr(edge_index, edge_attr)


def check_node_features(x: tuple[Tensor, Tensor]) -> None:
    """Source and target features ``[N, F]`` of one width (``x_j - x_i`` needs it)."""
    if x[0].dim() != 2 or x[1].dim() != 2:
        raise ValueError(
            f"EdgeConvE: node features must be [N, F], got {list(x[0].shape)} (source) and "
            f"{list(x[1].shape)} (target)"
        )
    if x[0].size(-1) != x[1].size(-1):
        raise ValueError(
            f"EdgeConvE: source and target features need the same width for x_j - x_i, got "
            f"{x[0].size(-1)} and {x[1].size(-1)}"
        )


def checked_edge_attr(edge_index: Adj, edge_attr: OptTensor) -> OptTensor:
    """``edge_attr`` as ``[E, D]`` (a 1-D ``[E]`` is one feature), checked against the edges."""
    if edge_attr is None:
        return None
    if is_sparse(edge_index):
        raise ValueError(
            "EdgeConvE: edge_attr needs edge_index as a [2, E] tensor; a sparse adjacency "
            "orders its edges differently from edge_attr"
        )
    assert isinstance(edge_index, Tensor)
    if edge_attr.dim() == 1:
        edge_attr = edge_attr.unsqueeze(-1)
    if edge_attr.dim() != 2 or edge_attr.size(0) != edge_index.size(1):
        raise ValueError(
            f"EdgeConvE: edge_attr must be [E, D] or [E] with E = {edge_index.size(1)} edges, "
            f"got {list(edge_attr.shape)}"
        )
    return edge_attr
