"""EdgeConvE: PyG-style layer tests (modelled on PyG's test/nn/conv/test_edge_conv.py)."""

from __future__ import annotations

import pytest
import torch
from torch.nn import Linear as Lin
from torch.nn import ReLU
from torch.nn import Sequential as Seq
from torch.testing import assert_close
from torch_geometric.nn import MLP, EdgeConv
from torch_geometric.nn import Linear as PygLinear
from torch_geometric.testing import assert_module
from torch_geometric.utils import dense_to_sparse, scatter, to_torch_coo_tensor

from mvgnn.nn import EdgeConvE, split_first_linear
from mvgnn.nn.dense import aggregate_neighbours, neighbour_index, reduce_over_neighbours
from mvgnn.nn.factorized import is_monotone_after_first_linear

TOL = {"atol": 1e-5, "rtol": 1e-5}


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(12345)


def _graph():
    x1 = torch.randn(4, 16)
    x2 = torch.randn(2, 16)
    edge_index = torch.tensor([[0, 1, 2, 3, 0, 2], [0, 0, 1, 1, 1, 0]])
    edge_attr = torch.randn(edge_index.size(1), 3)
    return x1, x2, edge_index, edge_attr


def _random_graph(num_nodes=12, num_edges=40, width=8, edge_dim=3):
    x = torch.randn(num_nodes, width)
    edge_index = torch.randint(0, num_nodes, (2, num_edges))
    edge_attr = torch.randn(num_edges, edge_dim) if edge_dim else None
    return x, edge_index, edge_attr


def _coo(edge_index, size):
    # Opting in explicitly keeps torch's "sparse invariant checks are implicitly disabled"
    # warning quiet (pytest turns warnings into errors).
    with torch.sparse.check_sparse_tensor_invariants(enable=True):
        return to_torch_coo_tensor(edge_index, size=size)


def _paths(conv, *args, **kwargs):
    """Output of the factorised and of the naive path (restoring the flag)."""
    conv.factorized = True
    fast = conv(*args, **kwargs)
    conv.factorized = False
    naive = conv(*args, **kwargs)
    conv.factorized = True
    return fast, naive


def test_import_pulls_in_nothing_else_of_mvgnn():
    import ast
    import subprocess
    import sys

    code = (
        "import sys; from mvgnn.nn import EdgeConvE; "
        "print(sorted(m for m in sys.modules if m.startswith('mvgnn')))"
    )
    result = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True, check=True
    )
    loaded = ast.literal_eval(result.stdout)  # a printed list of module names
    # The layer and its two helper modules; nothing of data, geometry, models or backbone.
    assert set(loaded) == {
        "mvgnn",
        "mvgnn.nn",
        "mvgnn.nn.dense",
        "mvgnn.nn.edge_conv_e",
        "mvgnn.nn.factorized",
    }


def test_repr():
    conv = EdgeConvE(Seq(Lin(35, 16), ReLU(), Lin(16, 32)))
    assert str(conv) == (
        "EdgeConvE(nn=Sequential(\n"
        "  (0): Linear(in_features=35, out_features=16, bias=True)\n"
        "  (1): ReLU()\n"
        "  (2): Linear(in_features=16, out_features=32, bias=True)\n"
        "))"
    )
    conv = EdgeConvE(Lin(35, 32), edge_nn=Lin(19, 4))
    assert str(conv) == (
        "EdgeConvE(nn=Linear(in_features=35, out_features=32, bias=True), "
        "edge_nn=Linear(in_features=19, out_features=4, bias=True))"
    )


def test_edge_conv_e_shapes_and_pair_input():
    x1, x2, edge_index, edge_attr = _graph()
    conv = EdgeConvE(Seq(Lin(35, 16), ReLU(), Lin(16, 32)))

    out = conv(x1, edge_index, edge_attr)
    assert out.size() == (4, 32)
    assert_close(conv((x1, x1), edge_index, edge_attr), out)
    assert_module(
        conv, x1, edge_index, expected_size=(4, 32), test_sparse_layouts=[], edge_attr=edge_attr
    )

    # Bipartite message passing: sources x1, targets x2.
    out = conv((x1, x2), edge_index, edge_attr)
    assert out.size() == (2, 32)
    assert_module(
        conv,
        (x1, x2),
        edge_index,
        expected_size=(2, 32),
        test_sparse_layouts=[],
        edge_attr=edge_attr,
    )
    assert conv((x1, x2), edge_index, edge_attr, size=(4, 3)).size() == (3, 32)


def test_one_dimensional_edge_attr_is_one_feature():
    x1, _, edge_index, _ = _graph()
    s_corr = torch.rand(edge_index.size(1))
    conv = EdgeConvE.mlp(16, 8, edge_dim=1)
    assert_close(conv(x1, edge_index, s_corr), conv(x1, edge_index, s_corr.unsqueeze(-1)))


@pytest.mark.parametrize("factorized", [True, False])
def test_equals_pyg_edge_conv_without_edge_attr(factorized):
    x1, x2, edge_index, _ = _graph()
    nn = Seq(Lin(32, 16), ReLU(), Lin(16, 32))
    ours, theirs = EdgeConvE(nn, factorized=factorized), EdgeConv(nn)
    assert ours.nn is theirs.nn  # shared weights

    expected = theirs(x1, edge_index)
    assert_close(ours(x1, edge_index), expected, **TOL)
    assert_close(ours((x1, x1), edge_index), expected, **TOL)
    adj = _coo(edge_index, (4, 4))
    assert_close(ours(x1, adj.t().coalesce()), expected, **TOL)

    expected = theirs((x1, x2), edge_index)
    assert_close(ours((x1, x2), edge_index), expected, **TOL)
    adj = _coo(edge_index, (4, 2))
    assert_close(ours((x1, x2), adj.t().coalesce()), expected, **TOL)


def test_naive_path_is_bitwise_edge_conv():
    x, edge_index, _ = _random_graph(edge_dim=0)
    nn = Seq(Lin(16, 16), ReLU(), Lin(16, 8))
    # Both constructors reset the shared nn: build both before running either.
    ours, theirs = EdgeConvE(nn, factorized=False), EdgeConv(nn)
    assert torch.equal(ours(x, edge_index), theirs(x, edge_index))


def _networks(in_features, out_features=6, hidden=10):
    """Every network kind the factorisation recognises, one per PyG MLP option."""
    return {
        "linear": Lin(in_features, out_features),
        "pyg_linear": PygLinear(in_features, out_features),
        "linear_no_bias": Lin(in_features, out_features, bias=False),
        "sequential": Seq(Lin(in_features, hidden), ReLU(), Lin(hidden, out_features)),
        "nested": Seq(Seq(Lin(in_features, hidden), ReLU()), Lin(hidden, out_features)),
        "mlp_batch_norm": MLP([in_features, hidden, out_features]),
        "mlp_layer_norm_act_first": MLP(
            [in_features, hidden, hidden, out_features], norm="layer_norm", act_first=True
        ),
        "mlp_not_plain_last": MLP([in_features, hidden, out_features], plain_last=False),
        "mlp_one_layer": MLP([in_features, out_features]),
        "mlp_dropout": MLP([in_features, hidden, out_features], dropout=0.5, norm=None),
    }


@pytest.mark.parametrize("kind", list(_networks(1)))
@pytest.mark.parametrize("edge_dim", [0, 3])
@pytest.mark.parametrize("training", [False, True])
@pytest.mark.parametrize("num_nodes", [12, 5])  # more/fewer nodes than features: both routes
def test_factorized_equals_naive(kind, edge_dim, training, num_nodes):
    x, edge_index, edge_attr = _random_graph(num_nodes=num_nodes, edge_dim=edge_dim)
    nn = _networks(2 * x.size(1) + edge_dim)[kind]
    assert split_first_linear(nn) is not None
    conv = EdgeConvE(nn).train(training)
    if training and kind == "mlp_dropout":
        conv.eval()  # random dropout masks differ between the two runs
    messages = []
    conv.register_message_forward_pre_hook(lambda _m, inputs: messages.append(inputs[0]))
    fast, naive = _paths(conv, x, edge_index, edge_attr)
    assert_close(fast, naive, **TOL)
    # The two runs really took the two paths.
    assert messages[0]["h_target"] is not None and messages[0]["x_i"] is None
    assert messages[1]["h_target"] is None and messages[1]["x_i"] is not None


def test_split_matches_network_forward():
    z = torch.randn(7, 5)
    for kind, network in _networks(5).items():
        network.eval()
        first = split_first_linear(network)
        pre = torch.nn.functional.linear(z, first.weight, first.bias)
        assert_close(first.tail(pre), network(z), **TOL, msg=kind)


def test_unrecognised_networks_fall_back_to_naive():
    class Custom(torch.nn.Linear):
        def forward(self, x):
            return super().forward(x).tanh()

    for network in (Seq(ReLU(), Lin(4, 2)), Custom(4, 2), PygLinear(-1, 2), Seq()):
        assert split_first_linear(network) is None


def test_lazy_first_layer():
    x, edge_index, edge_attr = _random_graph()
    conv = EdgeConvE(Seq(PygLinear(-1, 8), ReLU()))
    first = conv(x, edge_index, edge_attr)  # naive path initialises the lazy weight
    assert split_first_linear(conv.nn) is not None
    assert_close(conv(x, edge_index, edge_attr), first, **TOL)


@pytest.mark.parametrize("aggr", ["max", "mean", "add"])
@pytest.mark.parametrize("bipartite", [False, True])
def test_factorized_equals_naive_aggr(aggr, bipartite):
    x_src, edge_index, edge_attr = _random_graph(num_nodes=9)
    x = x_src
    if bipartite:
        x = (x_src, torch.randn(5, x_src.size(1)))
        edge_index[1] %= 5
    conv = EdgeConvE.mlp(8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4, aggr=aggr)
    (fast, fast_e), (naive, naive_e) = _paths(conv, x, edge_index, edge_attr)
    assert fast.size(0) == (5 if bipartite else 9)
    assert_close(fast, naive, **TOL)
    assert_close(fast_e, naive_e, **TOL)


def test_factorized_equals_naive_target_to_source():
    x, edge_index, edge_attr = _random_graph()
    conv = EdgeConvE.mlp(8, 6, edge_dim=3, edge_out_channels=4, flow="target_to_source")
    (fast, fast_e), (naive, naive_e) = _paths(conv, x, edge_index, edge_attr)
    assert_close(fast, naive, **TOL)
    assert_close(fast_e, naive_e, **TOL)
    # target_to_source on edge_index equals source_to_target on the flipped edges.
    conv.flow = "source_to_target"
    assert_close(conv(x, edge_index.flip(0), edge_attr)[0], fast, **TOL)


def test_edge_update():
    x, edge_index, edge_attr = _random_graph()
    conv = EdgeConvE.mlp(8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4)
    (out, edge_out), (naive, naive_edge) = _paths(conv, x, edge_index, edge_attr)
    assert out.size() == (12, 6) and edge_out.size() == (40, 4)
    # Eq. 2 and the edge update written out from the definition.
    src, dst = edge_index
    diff = x[src] - x[dst]
    expected_edge = conv.edge_nn(torch.cat([diff, edge_attr], dim=-1))
    message = conv.nn(torch.cat([x[dst], diff, edge_attr], dim=-1))
    expected = scatter(message, dst, dim=0, dim_size=12, reduce="max")
    for nodes, edges in ((out, edge_out), (naive, naive_edge)):
        assert_close(nodes, expected, **TOL)
        assert_close(edges, expected_edge, **TOL)


def test_edge_order_invariance():
    x, edge_index, edge_attr = _random_graph()
    conv = EdgeConvE.mlp(8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4)
    perm = torch.randperm(edge_index.size(1))
    out, edge_out = conv(x, edge_index, edge_attr)
    perm_out, perm_edge_out = conv(x, edge_index[:, perm], edge_attr[perm])
    assert_close(perm_out, out)
    assert_close(perm_edge_out, edge_out[perm])


@pytest.mark.parametrize("factorized", [True, False])
def test_gradients(factorized):
    x, edge_index, edge_attr = _random_graph(num_nodes=6, num_edges=14, width=3, edge_dim=2)
    conv = EdgeConvE.mlp(3, 4, edge_dim=2, hidden_channels=5, edge_out_channels=2)
    conv = conv.double()
    conv.factorized = factorized
    inputs = (x.double().requires_grad_(), edge_attr.double().requires_grad_())

    def layer(x, edge_attr):
        out, edge_out = conv(x, edge_index, edge_attr)
        return out, edge_out

    assert torch.autograd.gradcheck(layer, inputs)
    out, edge_out = layer(*inputs)
    (out.sum() + edge_out.sum()).backward()
    assert inputs[1].grad.abs().sum() > 0


def test_gradients_agree_between_paths():
    x, edge_index, edge_attr = _random_graph()
    conv = EdgeConvE.mlp(8, 6, edge_dim=3, hidden_channels=5)
    grads = []
    for factorized in (True, False):
        conv.factorized = factorized
        conv.zero_grad()
        xs, es = x.clone().requires_grad_(), edge_attr.clone().requires_grad_()
        conv(xs, edge_index, es).pow(2).sum().backward()
        grads.append([xs.grad, es.grad, *(p.grad for p in conv.parameters())])
    for fast, naive in zip(*grads, strict=True):
        assert_close(fast, naive, **TOL)


@pytest.mark.parametrize("factorized", [True, False])
def test_isolated_nodes_get_zeros(factorized):
    x = torch.randn(6, 4)
    # Node 0 and the trailing nodes 4, 5 receive nothing; node 5 appears in no edge at all.
    edge_index = torch.tensor([[0, 0, 2, 3, 4], [1, 2, 1, 1, 3]])
    edge_attr = torch.randn(5, 2)
    conv = EdgeConvE.mlp(4, 8, edge_dim=2, hidden_channels=8, factorized=factorized)
    out = conv(x, edge_index, edge_attr)
    assert out.size() == (6, 8)
    assert torch.equal(out[[0, 4, 5]], torch.zeros(3, 8))
    assert out[[1, 2, 3]].abs().sum() > 0


@pytest.mark.parametrize("factorized", [True, False])
def test_no_edges_and_int32_indices(factorized):
    conv = EdgeConvE.mlp(4, 3, edge_dim=2, edge_out_channels=2, factorized=factorized)
    x = torch.randn(5, 4)
    out, edge_out = conv(x, torch.empty(2, 0, dtype=torch.long), torch.empty(0, 2))
    assert torch.equal(out, torch.zeros(5, 3)) and edge_out.shape == (0, 2)
    edge_index, edge_attr = torch.tensor([[0, 1, 2], [1, 2, 0]]), torch.randn(3, 2)
    expected = conv(x, edge_index, edge_attr)
    for got, want in zip(conv(x, edge_index.int(), edge_attr), expected, strict=True):
        assert_close(got, want, **TOL)


def test_reset_parameters():
    conv = EdgeConvE.mlp(8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4)
    before = [p.detach().clone() for p in conv.parameters()]
    conv.reset_parameters()
    after = list(conv.parameters())
    assert len(before) == len(after) == 8
    assert all(not torch.equal(b, a) for b, a in zip(before, after, strict=True))


def test_mlp_constructor():
    conv = EdgeConvE.mlp(16, 32, edge_dim=2, hidden_channels=[24, 20], edge_out_channels=3)
    widths = [(m.in_features, m.out_features) for m in conv.nn if isinstance(m, Lin)]
    assert widths == [(34, 24), (24, 20), (20, 32)]
    assert isinstance(conv.nn[-1], Lin)  # plain last layer
    edge_widths = [(m.in_features, m.out_features) for m in conv.edge_nn if isinstance(m, Lin)]
    assert edge_widths == [(18, 24), (24, 20), (20, 3)]
    assert isinstance(EdgeConvE.mlp(4, 4, act_last=True).nn[-1], ReLU)
    assert EdgeConvE.mlp(4, 4, aggr="mean").aggr == "mean"
    assert EdgeConvE.mlp(4, 4).edge_nn is None


def test_bad_input_raises_clear_errors():
    x1, _, edge_index, edge_attr = _graph()
    conv = EdgeConvE(Lin(35, 8))
    for factorized in (True, False):
        conv.factorized = factorized
        with pytest.raises(ValueError, match=r"takes 35 input features.*16 \+ 16 \+ 2 = 34"):
            conv(x1, edge_index, edge_attr[:, :2])
    with pytest.raises(ValueError, match=r"edge_attr must be \[E, D\] or \[E\] with E = 6"):
        conv(x1, edge_index, edge_attr[:5])
    with pytest.raises(ValueError, match="sparse adjacency"):
        conv(x1, _coo(edge_index, (4, 4)).t().coalesce(), edge_attr)
    with pytest.raises(ValueError, match="same width"):
        conv((x1, x1[:, :8]), edge_index, edge_attr)
    with pytest.raises(ValueError, match=r"x must be \[B, V, F\]"):
        conv.forward_dense(x1)
    with pytest.raises(ValueError, match=r"edge_attr must be \[B, V, V, D\]"):
        conv.forward_dense(x1[None], torch.randn(1, 4, 3, 3))
    with pytest.raises(ValueError, match=r"mask must be a bool tensor \[B, V\]"):
        conv.forward_dense(x1[None], torch.randn(1, 4, 4, 3), torch.ones(1, 4))
    with pytest.raises(ValueError, match="dense message passing supports aggr"):
        EdgeConvE(Lin(35, 8), aggr="std").forward_dense(x1[None], torch.randn(1, 4, 4, 3))


# Dense path ##################################################################################


def test_neighbour_index():
    assert neighbour_index(3).tolist() == [[1, 2], [0, 2], [0, 1]]
    assert neighbour_index(3, self_loops=True).tolist() == [[0, 1, 2]] * 3
    assert neighbour_index(1).shape == (1, 0)


def _sparse_equivalent(x, edge_attr, mask, self_loops):
    """The sparse graph of a dense batch, built with PyG's own dense_to_sparse."""
    batch, nodes = x.shape[:2]
    pairs = torch.ones(batch, nodes, nodes, dtype=torch.bool)
    if not self_loops:
        pairs &= ~torch.eye(nodes, dtype=torch.bool)
    if mask is not None:
        pairs &= mask.unsqueeze(2)  # masked sources send nothing
    edge_index, _ = dense_to_sparse(pairs.long())
    sparse_attr = None if edge_attr is None else edge_attr[pairs]
    return x.reshape(batch * nodes, -1), edge_index, sparse_attr, pairs


@pytest.mark.parametrize("self_loops", [False, True])
@pytest.mark.parametrize("with_mask", [False, True])
@pytest.mark.parametrize("aggr", ["max", "mean", "add"])
@pytest.mark.parametrize("factorized", [True, False])
@pytest.mark.parametrize("width", [6, 32])  # fewer/more features than nodes: both routes
def test_dense_equals_sparse(self_loops, with_mask, aggr, factorized, width):
    batch, nodes, edge_dim = 4, 5, 2
    x = torch.randn(batch, nodes, width)
    edge_attr = torch.randn(batch, nodes, nodes, edge_dim)  # not symmetric: pins the layout
    mask = None
    if with_mask:
        mask = torch.rand(batch, nodes) > 0.3
        mask[0] = torch.tensor([True, False, False, False, False])  # nodes 1-4: one neighbour
        mask[1] = False  # nobody sends: all zeros
    conv = EdgeConvE.mlp(
        width, 7, edge_dim=edge_dim, hidden_channels=8, edge_out_channels=3, aggr=aggr
    )
    conv.factorized = factorized

    out, edge_out = conv.forward_dense(x, edge_attr, mask, self_loops=self_loops)
    assert out.shape == (batch, nodes, 7) and edge_out.shape == (batch, nodes, nodes, 3)

    flat_x, edge_index, sparse_attr, pairs = _sparse_equivalent(x, edge_attr, mask, self_loops)
    expected, expected_edges = conv(flat_x, edge_index, sparse_attr)
    assert_close(out.reshape(batch * nodes, -1), expected, **TOL)
    assert_close(edge_out[pairs], expected_edges, **TOL)
    assert torch.equal(edge_out[~pairs], torch.zeros_like(edge_out[~pairs]))
    if with_mask:
        assert torch.equal(out[1], torch.zeros_like(out[1]))


def test_dense_without_edge_attr_equals_pyg_edge_conv():
    x = torch.randn(3, 5, 8)
    nn = Seq(Lin(16, 12), ReLU(), Lin(12, 8))
    flat_x, edge_index, _, _ = _sparse_equivalent(x, None, None, self_loops=False)
    ours, theirs = EdgeConvE(nn), EdgeConv(nn)  # both reset the shared nn: build both first
    expected = theirs(flat_x, edge_index)
    for factorized in (True, False):
        ours.factorized = factorized
        assert_close(ours.forward_dense(x).reshape(15, 8), expected, **TOL)


def test_dense_single_node_graphs_get_zeros():
    conv = EdgeConvE.mlp(4, 3, edge_dim=1, edge_out_channels=2)
    out, edge_out = conv.forward_dense(torch.randn(2, 1, 4), torch.randn(2, 1, 1, 1))
    assert torch.equal(out, torch.zeros(2, 1, 3))
    assert torch.equal(edge_out, torch.zeros(2, 1, 1, 2))


def test_dense_gradients_agree_with_sparse():
    x = torch.randn(2, 4, 3, dtype=torch.double)
    edge_attr = torch.randn(2, 4, 4, 1, dtype=torch.double)
    mask = torch.tensor([[True, True, False, True], [True, True, True, True]])
    conv = EdgeConvE.mlp(3, 5, edge_dim=1, hidden_channels=4).double()

    def dense(x, edge_attr):
        return conv.forward_dense(x, edge_attr, mask)

    assert torch.autograd.gradcheck(dense, (x.requires_grad_(), edge_attr.requires_grad_()))


# The dense path that reduces before the activations ##########################################

_MONOTONE_TAILS = {
    "linear": [],
    "relu": [ReLU()],
    "leaky": [torch.nn.LeakyReLU(0.2)],
    "sigmoid": [torch.nn.Sigmoid()],
    "tanh_relu6": [torch.nn.Tanh(), torch.nn.ReLU6()],
    # -inf reads 0 without the final where (relu, sigmoid, relu6 then tanh); not here:
    "sigmoid_sigmoid": [torch.nn.Sigmoid(), torch.nn.Sigmoid()],
    "relu6_tanh": [torch.nn.ReLU6(), torch.nn.Tanh()],
}


@pytest.mark.parametrize("tail", list(_MONOTONE_TAILS))
@pytest.mark.parametrize("self_loops", [False, True])
@pytest.mark.parametrize("with_mask", [False, True])
@pytest.mark.parametrize("aggr", ["max", "min"])
@pytest.mark.parametrize("width", [6, 32])  # fewer/more features than nodes: both routes
def test_dense_reduced_equals_sparse(tail, self_loops, with_mask, aggr, width):
    batch, nodes = 4, 5
    x = torch.randn(batch, nodes, width)
    mask = None
    if with_mask:
        mask = torch.rand(batch, nodes) > 0.3
        mask[0] = torch.tensor([True, False, False, False, False])  # nodes 1-4: one neighbour
        mask[1] = False  # nobody sends: all zeros
        mask[2] = True
    conv = EdgeConvE(Seq(Lin(2 * width, 7), *_MONOTONE_TAILS[tail]), aggr=aggr)
    assert conv._reduces_before_tail(None)
    out = conv.forward_dense(x, mask=mask, self_loops=self_loops)

    flat_x, edge_index, _, _ = _sparse_equivalent(x, None, mask, self_loops)
    assert_close(out.reshape(batch * nodes, -1), conv(flat_x, edge_index), **TOL)
    conv.factorized = False  # the per-edge messages, then the reduction
    assert not conv._reduces_before_tail(None)
    assert_close(out, conv.forward_dense(x, mask=mask, self_loops=self_loops), **TOL)
    if with_mask:
        assert torch.equal(out[1], torch.zeros_like(out[1]))


def test_dense_reduced_with_edge_nn_and_single_nodes():
    x = torch.randn(3, 4, 6)
    mask = torch.tensor([[True, True, False, True]] * 3)
    conv = EdgeConvE(Seq(Lin(12, 5), ReLU()), edge_nn=Seq(Lin(6, 2)))
    out, edge_out = conv.forward_dense(x, mask=mask)
    flat_x, edge_index, _, pairs = _sparse_equivalent(x, None, mask, self_loops=False)
    expected, expected_edges = conv(flat_x, edge_index)
    assert_close(out.reshape(12, -1), expected, **TOL)
    assert_close(edge_out[pairs], expected_edges, **TOL)
    single = EdgeConvE(Seq(Lin(8, 3), ReLU()))
    assert torch.equal(single.forward_dense(torch.randn(2, 1, 4)), torch.zeros(2, 1, 3))


def test_dense_reduced_gradients():
    x = torch.randn(2, 4, 3, dtype=torch.double)
    mask = torch.tensor([[True, True, False, True], [False, True, False, False]])
    conv = EdgeConvE(Seq(Lin(6, 5), torch.nn.Tanh())).double()
    assert conv._reduces_before_tail(None)

    def dense(x):
        return conv.forward_dense(x, mask=mask)

    assert torch.autograd.gradcheck(dense, (x.requires_grad_(),))
    # The same gradients as the per-edge messages (no ties in random data).
    x.grad = None
    dense(x).square().sum().backward()
    reduced = x.grad.clone()
    conv.factorized = False
    x.grad = None
    dense(x).square().sum().backward()
    assert_close(reduced, x.grad)


def test_which_networks_reduce_before_the_tail():
    reduce = [Lin(4, 2), Seq(Lin(4, 2)), Seq(Lin(4, 2), ReLU()), Seq(PygLinear(4, 2), ReLU()),
              Seq(Lin(4, 2), torch.nn.LeakyReLU(0.0), torch.nn.Identity())]  # fmt: skip
    for network in reduce:
        assert is_monotone_after_first_linear(network), network
    keep = [
        Seq(Lin(4, 3), ReLU(), Lin(3, 2)),  # a second layer: max does not commute with it
        Seq(Lin(4, 2), torch.nn.LeakyReLU(-0.5)),  # decreasing on one side
        Seq(Lin(4, 2), torch.nn.GELU()),  # not monotone
        Seq(Lin(4, 2), torch.nn.Dropout(0.5)),
        MLP([4, 2]),  # PyG's MLP: its forward may normalise
        Seq(PygLinear(-1, 2), ReLU()),  # lazy, not initialised
        Seq(),
    ]
    for network in keep:
        assert not is_monotone_after_first_linear(network), network
    assert not EdgeConvE(Seq(Lin(8, 2), ReLU()), aggr="mean")._reduces_before_tail(None)
    assert not EdgeConvE(Seq(Lin(9, 2), ReLU()))._reduces_before_tail(torch.zeros(1, 1))


@pytest.mark.parametrize("nodes", [1, 2, 3, 5, 8])
def test_reduce_over_neighbours_equals_gathered_messages(nodes):
    values = torch.randn(6, nodes, 3)
    values[1, -1] = values[1, 0]  # ties
    mask = torch.rand(6, nodes) > 0.4
    mask[0] = False
    mask[1] = True
    for self_loops in (False, True):
        nbr = neighbour_index(nodes, self_loops)
        for aggr in ("max", "min"):
            reduced, has = reduce_over_neighbours(values, mask, aggr, self_loops)
            want = aggregate_neighbours(values[:, nbr], mask[:, nbr], aggr)
            assert torch.equal(has, mask[:, nbr].any(dim=2))
            assert torch.equal(reduced[has], want[has])
            assert torch.isinf(reduced[~has]).all()
    with pytest.raises(ValueError, match="'max' or 'min'"):
        reduce_over_neighbours(values, None, "mean")


def test_readme_point_cloud_example():
    # The README snippet: EdgeConvE on a kNN graph of a point cloud, edges built in plain torch.
    pos = torch.rand(100, 3)
    k = 8
    dist = torch.cdist(pos, pos).fill_diagonal_(float("inf"))
    neighbours = dist.topk(k, largest=False).indices  # [N, k]
    edge_index = torch.stack([neighbours.flatten(), torch.arange(100).repeat_interleave(k)])
    edge_attr = (pos[edge_index[0]] - pos[edge_index[1]]).norm(dim=-1, keepdim=True)  # [E, 1]
    conv = EdgeConvE.mlp(3, 64, edge_dim=1, hidden_channels=32)
    out = conv(pos, edge_index, edge_attr)
    assert out.shape == (100, 64)
    assert_close(out, _paths(conv, pos, edge_index, edge_attr)[1], **TOL)


# torch.compile ################################################################################


@pytest.mark.slow
def test_compile_sparse_no_graph_breaks():
    x, edge_index, edge_attr = _random_graph()
    conv = EdgeConvE.mlp(8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4)
    expected = conv(x, edge_index, edge_attr)
    torch._dynamo.reset()
    compiled = torch.compile(conv, dynamic=True, fullgraph=True)
    out = compiled(x, edge_index, edge_attr)
    assert_close(out[0], expected[0], **TOL)
    assert_close(out[1], expected[1], **TOL)
    # Another graph size reuses the dynamic graph and stays exact.
    x, edge_index, edge_attr = _random_graph(num_nodes=20, num_edges=70)
    assert_close(compiled(x, edge_index, edge_attr)[0], conv(x, edge_index, edge_attr)[0], **TOL)


@pytest.mark.slow
def test_compile_dense_no_graph_breaks():
    x = torch.randn(3, 5, 8)
    edge_attr = torch.randn(3, 5, 5, 2)
    mask = torch.rand(3, 5) > 0.3
    conv = EdgeConvE.mlp(8, 6, edge_dim=2, hidden_channels=5)
    torch._dynamo.reset()
    compiled = torch.compile(conv.forward_dense, dynamic=True, fullgraph=True)
    assert_close(compiled(x, edge_attr, mask), conv.forward_dense(x, edge_attr, mask), **TOL)
    reduced = EdgeConvE.mlp(8, 6, act_last=True)  # CRG's layers: reduced before the ReLU
    assert reduced._reduces_before_tail(None)
    compiled = torch.compile(reduced.forward_dense, dynamic=True, fullgraph=True)
    assert_close(compiled(x, mask=mask), reduced.forward_dense(x, mask=mask), **TOL)


# The benchmark script #########################################################################


def _bench_module():
    """experiments/bench_layers.py, a script outside the package, loaded by path."""
    import importlib.util
    import sys
    from pathlib import Path

    if "bench_layers" not in sys.modules:
        path = Path(__file__).resolve().parents[2] / "experiments" / "bench_layers.py"
        spec = importlib.util.spec_from_file_location("bench_layers", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules["bench_layers"] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    return sys.modules["bench_layers"]


def test_benchmark_graphs_have_the_paper_sizes():
    bench = _bench_module()
    for people in (4, 10):
        graph = bench.mmg_graph(people)
        src, dst = graph.edge_index
        view = torch.arange(5).repeat_interleave(people)
        assert graph.num_nodes == 5 * people
        assert graph.edge_index.size(1) == (5 * people) * (4 * people)  # all other-view nodes
        assert bool((view[src] != view[dst]).all())
    crg = bench.crg_graph(3)
    assert crg.edge_index.size(1) == 3 * 5 * 4 and bool(
        (crg.edge_index // 5).diff(dim=0).eq(0).all()
    )
    prg = bench.prg_graph()
    # 14 bones x 2 directions x 5 views + 15 joints x 5 x 4 ordered view pairs.
    assert prg.num_nodes == 75 and prg.edge_index.size(1) == 140 + 300
    assert prg.edge_index.unique(dim=1).size(1) == 440
    assert bench.prg_graph(people=2).edge_index.size(1) == 880


def test_benchmark_quick_run_writes_results(tmp_path):
    import json

    bench = _bench_module()
    threads = torch.get_num_threads()
    try:
        rows = bench.main(
            ["--quick", "--threads", "1", "--graphs", "prg", "crg", "--out", str(tmp_path)]
        )
    finally:
        torch.set_num_threads(threads)  # the script sets the process-wide thread count
    saved = json.loads((tmp_path / "layers.json").read_text())
    assert saved["machine"]["torch_threads"] == 1 and saved["machine"]["torch"] == torch.__version__
    assert len(saved["rows"]) == len(rows) == 4  # 2 graphs x fwd, fwd+bwd
    for row in saved["rows"]:
        assert row["max_abs_diff_between_paths"] < 1e-4
        assert {"edgeconv", "naive", "factorized"} <= set(row["ms"])
    assert "| PRG 15x5 |" in (tmp_path / "layers.md").read_text()
