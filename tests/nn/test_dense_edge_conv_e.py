"""DenseEdgeConvE: the layer on batches of complete graphs equals the sparse layers on the
equivalent graph (masks, self loops, every aggregation, the reduce-before-the-ReLU path), shares
weights with FactorizedEdgeConvE, and scripts, exports and compiles."""

import pytest
import torch
from torch.testing import assert_close
from torch_geometric.nn import EdgeConv
from torch_geometric.utils import dense_to_sparse

from mvgnn.nn import DenseEdgeConvE, EdgeConvE, FactorizedEdgeConvE
from mvgnn.nn.dense import aggregate_neighbours, neighbour_index, reduce_over_neighbours

TOL = {"atol": 1e-5, "rtol": 1e-5}
TIGHT = {"atol": 1e-10, "rtol": 1e-10}  # float64


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(12345)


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


def _mask(batch, nodes):
    mask = torch.rand(batch, nodes) > 0.3
    mask[0] = False
    mask[0, 0] = True  # nodes 1..V-1 have one neighbour, node 0 none
    mask[1] = False  # nobody sends: all zeros
    mask[2] = True
    return mask


def _outputs(out):
    return out if isinstance(out, tuple) else (out,)


def test_neighbour_index():
    assert neighbour_index(3).tolist() == [[1, 2], [0, 2], [0, 1]]
    assert neighbour_index(3, self_loops=True).tolist() == [[0, 1, 2]] * 3
    assert neighbour_index(1).shape == (1, 0)


@pytest.mark.parametrize("self_loops", [False, True])
@pytest.mark.parametrize("with_mask", [False, True])
@pytest.mark.parametrize("aggr", ["max", "min", "mean", "add"])
@pytest.mark.parametrize(("edge_dim", "hidden", "act_last"), [
    (2, (8,), False), (0, (8,), True), (0, (), True), (0, (), False), (2, (), True),
])  # fmt: skip
@pytest.mark.parametrize("edge_out", [None, 3])
def test_dense_equals_sparse(self_loops, with_mask, aggr, edge_dim, hidden, act_last, edge_out):
    batch, nodes, width = 4, 5, 6
    x = torch.randn(batch, nodes, width, dtype=torch.double)
    edge_attr = None
    if edge_dim:  # not symmetric: pins the [b, source, target] layout
        edge_attr = torch.randn(batch, nodes, nodes, edge_dim, dtype=torch.double)
    mask = _mask(batch, nodes) if with_mask else None
    sparse = FactorizedEdgeConvE(
        width, 7, edge_dim=edge_dim, hidden_channels=hidden, edge_out_channels=edge_out,
        act_last=act_last, aggr=aggr,
    ).double()  # fmt: skip
    dense = sparse.dense()
    # Without hidden layers, max/min reduce before the activation.
    assert dense.reduces == (not hidden and aggr in ("max", "min"))

    out = _outputs(dense(x, edge_attr, mask, self_loops=self_loops))
    assert out[0].shape == (batch, nodes, 7)
    flat_x, edge_index, sparse_attr, pairs = _sparse_equivalent(x, edge_attr, mask, self_loops)
    expected = _outputs(sparse(flat_x, edge_index, sparse_attr))
    assert_close(out[0].reshape(batch * nodes, -1), expected[0], **TIGHT)
    if with_mask:
        assert torch.equal(out[0][1], torch.zeros_like(out[0][1]))
    if edge_out is not None:
        edge_values = out[1]
        assert edge_values.shape == (batch, nodes, nodes, 3)
        assert_close(edge_values[pairs], expected[1], **TIGHT)
        assert torch.equal(edge_values[~pairs], torch.zeros_like(edge_values[~pairs]))


def test_dense_without_edge_attr_equals_pyg_edge_conv():
    x = torch.randn(3, 5, 8)
    flat_x, edge_index, _, _ = _sparse_equivalent(x, None, None, self_loops=False)
    for hidden in ((), (12,)):
        dense = DenseEdgeConvE(8, 8, hidden_channels=hidden, act_last=True)
        theirs = EdgeConv(torch.nn.Sequential())
        theirs.nn = dense.nn  # not through the constructor, which would reset it
        assert_close(dense(x).reshape(15, 8), theirs(flat_x, edge_index), **TOL)


def test_dense_with_edge_nn_equals_per_edge_layer():
    x = torch.randn(3, 4, 6, dtype=torch.double)
    edge_attr = torch.randn(3, 4, 4, 2, dtype=torch.double)
    mask = torch.tensor([[True, True, False, True]] * 3)
    dense = DenseEdgeConvE(6, 5, edge_dim=2, hidden_channels=4, edge_out_channels=2).double()
    weights = {k: v.clone() for k, v in dense.state_dict().items()}
    naive = EdgeConvE(dense.nn, dense.edge_nn)  # resets the shared networks: restore them
    dense.load_state_dict(weights)
    out, edge_out = dense(x, edge_attr, mask)
    flat_x, edge_index, sparse_attr, pairs = _sparse_equivalent(x, edge_attr, mask, False)
    expected, expected_edges = naive(flat_x, edge_index, sparse_attr)
    assert_close(out.reshape(12, -1), expected, **TIGHT)
    assert_close(edge_out[pairs], expected_edges, **TIGHT)


def test_dense_shares_the_factorized_weights():
    sparse = FactorizedEdgeConvE(6, 5, edge_dim=1, hidden_channels=4, edge_out_channels=2)
    dense = sparse.dense()
    assert dense.nn is sparse.nn and dense.edge_nn is sparse.edge_nn
    assert str(dense) == (
        "DenseEdgeConvE(6, 5, edge_dim=1, hidden_channels=[4], edge_out_channels=2)"
    )
    x, edge_attr = torch.randn(2, 3, 6), torch.randn(2, 3, 3, 1)
    before = dense(x, edge_attr)[0]
    with torch.no_grad():
        sparse.nn[0].weight.add_(1.0)  # a training step on the sparse layer ...
    assert not torch.allclose(dense(x, edge_attr)[0], before)  # ... moves the dense one
    # A stand-alone dense layer has the same state-dict layout: the weights move between them.
    alone = DenseEdgeConvE(6, 5, edge_dim=1, hidden_channels=4, edge_out_channels=2)
    assert list(alone.state_dict()) == list(sparse.state_dict())
    alone.load_state_dict(sparse.state_dict())
    for got, want in zip(alone(x, edge_attr), dense(x, edge_attr), strict=True):
        assert torch.equal(got, want)


def test_dense_single_node_graphs_get_zeros():
    conv = DenseEdgeConvE(4, 3, edge_dim=1, edge_out_channels=2)
    out, edge_out = conv(torch.randn(2, 1, 4), torch.randn(2, 1, 1, 1))
    assert torch.equal(out, torch.zeros(2, 1, 3))
    assert torch.equal(edge_out, torch.zeros(2, 1, 1, 2))
    single = DenseEdgeConvE(4, 3, act_last=True)  # the reduced path
    assert torch.equal(single(torch.randn(2, 1, 4)), torch.zeros(2, 1, 3))


@pytest.mark.parametrize("hidden", [(), (4,)])
def test_dense_gradients(hidden):
    x = torch.randn(2, 4, 3, dtype=torch.double)
    mask = torch.tensor([[True, True, False, True], [False, True, False, False]])
    conv = DenseEdgeConvE(3, 5, hidden_channels=hidden, act_last=True).double()

    def dense(x):
        return conv(x, mask=mask)

    assert torch.autograd.gradcheck(dense, (x.requires_grad_(),))
    # The same gradients as the per-edge messages of the sparse layer (no ties).
    sparse = FactorizedEdgeConvE(3, 5, hidden_channels=hidden, act_last=True).double()
    sparse.load_state_dict(conv.state_dict())
    flat_x, edge_index, _, _ = _sparse_equivalent(x, None, mask, False)
    grads = []
    for run in (lambda: dense(x).reshape(8, -1), lambda: sparse(flat_x, edge_index)):
        x.grad = None
        run().square().sum().backward()
        grads.append(x.grad.clone())
    assert_close(grads[0], grads[1], **TIGHT)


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


def test_bad_input_raises_clear_errors():
    conv = DenseEdgeConvE(16, 8, edge_dim=3)
    x = torch.randn(1, 4, 16)
    with pytest.raises(ValueError, match=r"x must be \[B, V, F\]"):
        conv(x[0])
    with pytest.raises(ValueError, match=r"edge_attr must be \[B, V, V, D\]"):
        conv(x, torch.randn(1, 4, 3, 3))
    with pytest.raises(ValueError, match=r"mask must be a bool tensor \[B, V\]"):
        conv(x, torch.randn(1, 4, 4, 3), torch.ones(1, 4))
    with pytest.raises(ValueError, match=r"edge_dim=3 edge features, got 16 and 2"):
        conv(x, torch.randn(1, 4, 4, 2))
    with pytest.raises(ValueError, match="aggr must be one of"):
        DenseEdgeConvE(16, 8, aggr="std")
    with pytest.raises(ValueError, match="aggr must be one of"):
        FactorizedEdgeConvE(16, 8, aggr="std").dense()
    with pytest.raises(ValueError, match="dense message passing supports aggr"):
        aggregate_neighbours(torch.randn(1, 2, 1, 3), None, "std")


def test_reset_parameters():
    conv = DenseEdgeConvE(8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4)
    before = [p.detach().clone() for p in conv.parameters()]
    conv.reset_parameters()
    after = list(conv.parameters())
    assert len(before) == len(after) == 8
    assert all(not torch.equal(b, a) for b, a in zip(before, after, strict=True))


# TorchScript, torch.export, torch.compile #####################################################


def _cases():
    x, mask = torch.randn(3, 5, 8), torch.rand(3, 5) > 0.3
    edge_attr = torch.randn(3, 5, 5, 2)
    return [
        ("reduced", DenseEdgeConvE(8, 6, act_last=True), (x, None, mask)),
        (
            "edges",
            FactorizedEdgeConvE(8, 6, edge_dim=2, hidden_channels=5, edge_out_channels=3).dense(),
            (x, edge_attr, mask),
        ),
    ]


@pytest.mark.parametrize("case", range(2))
def test_torch_jit_script(case):
    name, conv, inputs = _cases()[case]
    scripted = torch.jit.script(conv)
    for got, want in zip(_outputs(scripted(*inputs)), _outputs(conv(*inputs)), strict=True):
        assert_close(got, want, **TOL, msg=name)
    for got, want in zip(
        _outputs(scripted(*inputs, self_loops=True)),
        _outputs(conv(*inputs, self_loops=True)),
        strict=True,
    ):
        assert_close(got, want, **TOL, msg=name)


@pytest.mark.parametrize("case", range(2))
def test_torch_export(case):
    name, conv, inputs = _cases()[case]
    exported = torch.export.export(conv, inputs)
    for got, want in zip(
        _outputs(exported.module()(*inputs)), _outputs(conv(*inputs)), strict=True
    ):
        assert_close(got, want, **TOL, msg=name)


@pytest.mark.slow
@pytest.mark.parametrize("case", range(2))
def test_torch_compile_fullgraph(case):
    name, conv, inputs = _cases()[case]
    torch._dynamo.reset()
    compiled = torch.compile(conv, dynamic=True, fullgraph=True)
    for got, want in zip(_outputs(compiled(*inputs)), _outputs(conv(*inputs)), strict=True):
        assert_close(got, want, **TOL, msg=name)
