"""EdgeConvE and FactorizedEdgeConvE: PyG-style layer tests (PyG's test/nn/conv/test_edge_conv.py
adapted: shapes, pairs, bipartite graphs, sparse adjacencies, torch.compile; plus TorchScript,
torch.export and the factorised layer against the per-edge one)."""

import pytest
import torch
from torch.nn import Linear as Lin
from torch.nn import ReLU
from torch.nn import Sequential as Seq
from torch.testing import assert_close
from torch_geometric.nn import EdgeConv
from torch_geometric.testing import assert_module
from torch_geometric.typing import WITH_TORCH_SPARSE, SparseTensor
from torch_geometric.utils import scatter, to_torch_coo_tensor, to_torch_csc_tensor

from mvgnn.nn import EdgeConvE, FactorizedEdgeConvE, LinearStack

# PyG's test builds CSC adjacencies, which torch 2.13 calls beta once per process.
pytestmark = pytest.mark.filterwarnings("ignore:Sparse CSC tensor support is in beta:UserWarning")

TOL = {"atol": 1e-5, "rtol": 1e-5}
TIGHT = {"atol": 1e-10, "rtol": 1e-10}  # float64


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(12345)


def _graph():
    """PyG's test graph: 4 source and 2 target nodes, 4 edges; plus 3 edge features."""
    x1 = torch.randn(4, 16)
    x2 = torch.randn(2, 16)
    edge_index = torch.tensor([[0, 1, 2, 3], [0, 0, 1, 1]])
    edge_attr = torch.randn(edge_index.size(1), 3)
    return x1, x2, edge_index, edge_attr


def _random_graph(num_nodes=12, num_edges=40, width=8, edge_dim=3, dtype=torch.float32):
    x = torch.randn(num_nodes, width, dtype=dtype)
    edge_index = torch.randint(0, num_nodes, (2, num_edges))
    edge_attr = torch.randn(num_edges, edge_dim, dtype=dtype) if edge_dim else None
    return x, edge_index, edge_attr


def _adj_t(edge_index, size, layout):
    """The transposed sparse adjacency PyG's layers take: CSC transposed (CSR), as PyG's test,
    or COO transposed and coalesced (PyG reads the indices of a coalesced COO tensor)."""
    # Opting in to the invariant checks keeps torch's "sparse invariant checks are implicitly
    # disabled" warning quiet (pytest turns warnings into errors).
    with torch.sparse.check_sparse_tensor_invariants(enable=True):
        if layout == "csc":
            return to_torch_csc_tensor(edge_index, size=size).t()
        return to_torch_coo_tensor(edge_index, size=size).t().coalesce()


def _naive(conv: FactorizedEdgeConvE) -> EdgeConvE:
    """The per-edge layer computing with ``conv``'s own networks (built without resetting
    them: EdgeConvE's constructor resets its nn, as EdgeConv's does)."""
    weights = {k: v.clone() for k, v in conv.state_dict().items()}
    naive = EdgeConvE(conv.nn, conv.edge_nn, aggr=conv.aggr, flow=conv.flow)
    conv.load_state_dict(weights)
    return naive


def _outputs(out):
    return out if isinstance(out, tuple) else (out,)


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
    # The layers' three modules; nothing of data, geometry or models.
    assert set(loaded) == {
        "mvgnn",
        "mvgnn.nn",
        "mvgnn.nn.dense",
        "mvgnn.nn.edge_conv_e",
        "mvgnn.nn.factorized",
    }


# PyG's test_edge_conv_conv, adapted ##########################################################


def _check_like_pyg_edge_conv(conv, x1, x2, edge_index, expected, expected_bipartite):
    """PyG's checks: pair input, CSC (and COO, SparseTensor) adjacencies, bipartite graphs."""
    out = conv(x1, edge_index)
    assert out.size() == (4, 32)
    assert_close(out, expected, **TOL)
    assert_close(conv((x1, x1), edge_index), out, **TOL)
    for layout in ("csc", "coo"):
        adj_t = _adj_t(edge_index, (4, 4), layout)
        assert_close(conv(x1, adj_t), out, **TOL)
        assert_close(conv((x1, x1), adj_t), out, **TOL)
    if WITH_TORCH_SPARSE:
        adj = SparseTensor.from_edge_index(edge_index, sparse_sizes=(4, 4))
        assert_close(conv(x1, adj.t()), out, **TOL)

    out = conv((x1, x2), edge_index)
    assert out.size() == (2, 32)
    assert_close(out, expected_bipartite, **TOL)
    for layout in ("csc", "coo"):
        assert_close(conv((x1, x2), _adj_t(edge_index, (4, 2), layout)), out, **TOL)
    if WITH_TORCH_SPARSE:
        adj = SparseTensor.from_edge_index(edge_index, sparse_sizes=(4, 2))
        assert_close(conv((x1, x2), adj.t()), out, **TOL)


def test_edge_conv_e_like_pyg_edge_conv():
    x1, x2, edge_index, _ = _graph()
    nn = Seq(Lin(32, 16), ReLU(), Lin(16, 32))
    ours, theirs = EdgeConvE(nn), EdgeConv(nn)  # shared weights (both reset the same nn)
    assert ours.nn is theirs.nn
    assert str(ours) == (
        "EdgeConvE(nn=Sequential(\n"
        "  (0): Linear(in_features=32, out_features=16, bias=True)\n"
        "  (1): ReLU()\n"
        "  (2): Linear(in_features=16, out_features=32, bias=True)\n"
        "))"
    )
    expected, expected_bipartite = theirs(x1, edge_index), theirs((x1, x2), edge_index)
    _check_like_pyg_edge_conv(ours, x1, x2, edge_index, expected, expected_bipartite)
    # Without edge attributes, bitwise PyG's EdgeConv (the same operations).
    x, edge_index, _ = _random_graph(edge_dim=0)
    assert torch.equal(ours(x.repeat(1, 2), edge_index), theirs(x.repeat(1, 2), edge_index))


def test_factorized_like_pyg_edge_conv():
    x1, x2, edge_index, _ = _graph()
    conv = FactorizedEdgeConvE(16, 32, hidden_channels=16)
    assert isinstance(conv.nn, Seq) and [type(m) for m in conv.nn] == [Lin, ReLU, Lin]
    assert str(conv) == "FactorizedEdgeConvE(16, 32, hidden_channels=[16])"
    theirs = EdgeConv(Seq())
    theirs.nn = conv.nn  # not through the constructor, which would reset it
    expected, expected_bipartite = theirs(x1, edge_index), theirs((x1, x2), edge_index)
    _check_like_pyg_edge_conv(conv, x1, x2, edge_index, expected, expected_bipartite)


@pytest.mark.parametrize("layer", ["edge_conv_e", "factorized"])
def test_with_edge_attr_shapes_and_assert_module(layer):
    x1, x2, edge_index, edge_attr = _graph()
    if layer == "factorized":
        conv = FactorizedEdgeConvE(16, 32, edge_dim=3, hidden_channels=16)
    else:
        conv = EdgeConvE(Seq(Lin(35, 16), ReLU(), Lin(16, 32)))
    out = conv(x1, edge_index, edge_attr)
    assert out.size() == (4, 32)
    assert_close(conv((x1, x1), edge_index, edge_attr), out)
    # Edge permutations (the edge features permuted alike); a sparse adjacency cannot carry
    # edge_attr in the caller's edge order, so no sparse layouts.
    assert_module(
        conv, x1, edge_index, expected_size=(4, 32), test_sparse_layouts=[], edge_attr=edge_attr
    )
    assert_module(
        conv, (x1, x2), edge_index, expected_size=(2, 32), test_sparse_layouts=[],
        edge_attr=edge_attr,
    )  # fmt: skip
    assert_close(
        conv((x1, x2), edge_index, edge_attr, size=(4, 2)), conv((x1, x2), edge_index, edge_attr)
    )


def test_edge_conv_e_written_out():
    """Eq. 2 and the edge update from the definition, with any networks."""
    x, edge_index, edge_attr = _random_graph()
    conv = EdgeConvE(Seq(Lin(19, 5), torch.nn.Tanh(), Lin(5, 6)), edge_nn=Lin(11, 4))
    out, edge_out = conv(x, edge_index, edge_attr)
    src, dst = edge_index
    diff = x[src] - x[dst]
    expected_edges = conv.edge_nn(torch.cat([diff, edge_attr], dim=-1))
    messages = conv.nn(torch.cat([x[dst], diff, edge_attr], dim=-1))
    assert_close(out, scatter(messages, dst, dim=0, dim_size=12, reduce="max"))
    assert_close(edge_out, expected_edges)


def test_one_dimensional_edge_attr_is_one_feature():
    x1, _, edge_index, _ = _graph()
    s_corr = torch.rand(edge_index.size(1))
    for conv in (FactorizedEdgeConvE(16, 8, edge_dim=1), EdgeConvE(Lin(33, 8))):
        assert_close(conv(x1, edge_index, s_corr), conv(x1, edge_index, s_corr.unsqueeze(-1)))


# The factorised layer equals the per-edge one #################################################


@pytest.mark.parametrize("edge_dim", [0, 3])
@pytest.mark.parametrize("hidden", [(), (5,), (5, 4)])
@pytest.mark.parametrize("act_last", [False, True])
@pytest.mark.parametrize("num_nodes", [12, 5])  # more/fewer nodes than features: both routes
def test_factorized_equals_naive(edge_dim, hidden, act_last, num_nodes):
    x, edge_index, edge_attr = _random_graph(num_nodes, edge_dim=edge_dim, dtype=torch.double)
    conv = FactorizedEdgeConvE(
        8, 6, edge_dim=edge_dim, hidden_channels=hidden, edge_out_channels=3, act_last=act_last
    ).double()
    (out, edge_out), (naive, naive_edges) = (
        conv(x, edge_index, edge_attr),
        _naive(conv)(x, edge_index, edge_attr),
    )
    assert out.shape == (num_nodes, 6) and edge_out.shape == (40, 3)
    assert_close(out, naive, **TIGHT)
    assert_close(edge_out, naive_edges, **TIGHT)


@pytest.mark.parametrize("aggr", ["max", "mean", "add", "min"])
@pytest.mark.parametrize("bipartite", [False, True])
def test_factorized_equals_naive_aggr(aggr, bipartite):
    x_src, edge_index, edge_attr = _random_graph(num_nodes=9, dtype=torch.double)
    x = x_src
    if bipartite:
        x = (x_src, torch.randn(5, x_src.size(1), dtype=torch.double))
        edge_index[1] %= 5
    conv = FactorizedEdgeConvE(
        8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4, aggr=aggr
    ).double()
    assert conv.aggr == aggr
    out, edges = conv(x, edge_index, edge_attr)
    naive, naive_edges = _naive(conv)(x, edge_index, edge_attr)
    assert out.size(0) == (5 if bipartite else 9)
    assert_close(out, naive, **TIGHT)
    assert_close(edges, naive_edges, **TIGHT)


def test_factorized_target_to_source():
    x, edge_index, edge_attr = _random_graph(dtype=torch.double)
    conv = FactorizedEdgeConvE(
        8, 6, edge_dim=3, edge_out_channels=4, flow="target_to_source"
    ).double()
    out, edges = conv(x, edge_index, edge_attr)
    naive, naive_edges = _naive(conv)(x, edge_index, edge_attr)
    assert_close(out, naive, **TIGHT)
    assert_close(edges, naive_edges, **TIGHT)
    # target_to_source on edge_index equals source_to_target on the flipped edges.
    conv.flow = "source_to_target"
    assert_close(conv(x, edge_index.flip(0), edge_attr)[0], out, **TIGHT)


def test_edge_order_invariance():
    x, edge_index, edge_attr = _random_graph()
    conv = FactorizedEdgeConvE(8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4)
    perm = torch.randperm(edge_index.size(1))
    out, edge_out = conv(x, edge_index, edge_attr)
    perm_out, perm_edge_out = conv(x, edge_index[:, perm], edge_attr[perm])
    assert_close(perm_out, out)
    assert_close(perm_edge_out, edge_out[perm])


@pytest.mark.parametrize("layer", ["edge_conv_e", "factorized"])
def test_gradients(layer):
    x, edge_index, edge_attr = _random_graph(num_nodes=6, num_edges=14, width=3, edge_dim=2)
    conv = FactorizedEdgeConvE(3, 4, edge_dim=2, hidden_channels=5, edge_out_channels=2)
    conv = (_naive(conv) if layer == "edge_conv_e" else conv).double()
    inputs = (x.double().requires_grad_(), edge_attr.double().requires_grad_())

    def run(x, edge_attr):
        return conv(x, edge_index, edge_attr)

    assert torch.autograd.gradcheck(run, inputs)


def test_gradients_agree_between_layers():
    x, edge_index, edge_attr = _random_graph(dtype=torch.double)
    conv = FactorizedEdgeConvE(8, 6, edge_dim=3, hidden_channels=5).double()
    grads = []
    for layer in (conv, _naive(conv)):
        conv.zero_grad()
        xs, es = x.clone().requires_grad_(), edge_attr.clone().requires_grad_()
        layer(xs, edge_index, es).pow(2).sum().backward()
        grads.append([xs.grad, es.grad, *(p.grad for p in conv.parameters())])
    for fast, naive in zip(*grads, strict=True):
        assert_close(fast, naive, **TIGHT)


@pytest.mark.parametrize("layer", ["edge_conv_e", "factorized"])
def test_isolated_nodes_get_zeros(layer):
    x = torch.randn(6, 4)
    # Node 0 and the trailing nodes 4, 5 receive nothing; node 5 appears in no edge at all.
    edge_index = torch.tensor([[0, 0, 2, 3, 4], [1, 2, 1, 1, 3]])
    edge_attr = torch.randn(5, 2)
    conv = FactorizedEdgeConvE(4, 8, edge_dim=2, hidden_channels=8)
    conv = _naive(conv) if layer == "edge_conv_e" else conv
    out = conv(x, edge_index, edge_attr)
    assert out.size() == (6, 8)
    assert torch.equal(out[[0, 4, 5]], torch.zeros(3, 8))
    assert out[[1, 2, 3]].abs().sum() > 0


@pytest.mark.parametrize("layer", ["edge_conv_e", "factorized"])
def test_no_edges_and_int32_indices(layer):
    conv = FactorizedEdgeConvE(4, 3, edge_dim=2, edge_out_channels=2)
    conv = _naive(conv) if layer == "edge_conv_e" else conv
    x = torch.randn(5, 4)
    out, edge_out = conv(x, torch.empty(2, 0, dtype=torch.long), torch.empty(0, 2))
    assert torch.equal(out, torch.zeros(5, 3)) and edge_out.shape == (0, 2)
    edge_index, edge_attr = torch.tensor([[0, 1, 2], [1, 2, 0]]), torch.randn(3, 2)
    expected = conv(x, edge_index, edge_attr)
    for got, want in zip(conv(x, edge_index.int(), edge_attr), expected, strict=True):
        assert_close(got, want, **TOL)


# Construction, reset_parameters, __repr__ ####################################################


def test_factorized_networks_from_widths():
    conv = FactorizedEdgeConvE(16, 32, edge_dim=2, hidden_channels=[24, 20], edge_out_channels=3)
    assert isinstance(conv.nn, LinearStack) and isinstance(conv.nn, Seq)
    assert [(m.in_features, m.out_features) for m in conv.nn if isinstance(m, Lin)] == [
        (34, 24), (24, 20), (20, 32),
    ]  # fmt: skip
    assert isinstance(conv.nn[-1], Lin)  # plain last layer
    assert [(m.in_features, m.out_features) for m in conv.edge_nn if isinstance(m, Lin)] == [
        (18, 24), (24, 20), (20, 3),
    ]  # fmt: skip
    # The state-dict keys of a Sequential (the shipped checkpoints rely on them).
    assert list(FactorizedEdgeConvE(4, 4, hidden_channels=3, act_last=True).state_dict()) == [
        "nn.0.weight", "nn.0.bias", "nn.2.weight", "nn.2.bias",
    ]  # fmt: skip
    assert isinstance(FactorizedEdgeConvE(4, 4, act_last=True).nn[-1], ReLU)
    assert FactorizedEdgeConvE(4, 4, aggr="mean").aggr == "mean"
    assert FactorizedEdgeConvE(4, 4).edge_nn is None
    z = torch.randn(7, 8)
    assert conv.nn.tail(conv.nn[0](torch.randn(7, 34))).shape == (7, 32)
    stack = LinearStack([8, 5, 3], act_last=True)
    assert_close(stack.tail(stack[0](z)), stack(z))
    with pytest.raises(ValueError, match="two or more positive"):
        LinearStack([8])


def test_repr():
    assert str(FactorizedEdgeConvE(16, 32)) == "FactorizedEdgeConvE(16, 32)"
    conv = FactorizedEdgeConvE(
        8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4, act_last=True, aggr="mean"
    )
    assert str(conv) == (
        "FactorizedEdgeConvE(8, 6, edge_dim=3, hidden_channels=[5], edge_out_channels=4, "
        "act_last=True, aggr=mean)"
    )
    conv = EdgeConvE(Lin(35, 32), edge_nn=Lin(19, 4))
    assert str(conv) == (
        "EdgeConvE(nn=Linear(in_features=35, out_features=32, bias=True), "
        "edge_nn=Linear(in_features=19, out_features=4, bias=True))"
    )


@pytest.mark.parametrize("layer", ["edge_conv_e", "factorized"])
def test_reset_parameters(layer):
    conv = FactorizedEdgeConvE(8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4)
    conv = _naive(conv) if layer == "edge_conv_e" else conv
    before = [p.detach().clone() for p in conv.parameters()]
    conv.reset_parameters()
    after = list(conv.parameters())
    assert len(before) == len(after) == 8
    assert all(not torch.equal(b, a) for b, a in zip(before, after, strict=True))


def test_bad_input_raises_clear_errors():
    x1, _, edge_index, edge_attr = _graph()
    conv = FactorizedEdgeConvE(16, 8, edge_dim=3)
    with pytest.raises(ValueError, match=r"in_channels=16 node and edge_dim=3 edge .* 16 and 2"):
        conv(x1, edge_index, edge_attr[:, :2])
    with pytest.raises(ValueError, match=r"in_channels=16 node and edge_dim=3 edge .* 16 and 0"):
        conv(x1, edge_index)
    with pytest.raises(ValueError, match=r"in_channels=16 .* 8 and 3"):
        conv(x1[:, :8], edge_index, edge_attr)
    for layer in (conv, EdgeConvE(Lin(35, 8))):
        with pytest.raises(ValueError, match=r"edge_attr must be \[E, D\] or \[E\] with E = 4"):
            layer(x1, edge_index, edge_attr[:3])
        with pytest.raises(ValueError, match="sparse adjacency"):
            layer(x1, _adj_t(edge_index, (4, 4), "coo"), edge_attr)
        with pytest.raises(ValueError, match="same width"):
            layer((x1, x1[:, :8]), edge_index, edge_attr)
        with pytest.raises(ValueError, match=r"must be \[N, F\], got \[1, 4, 16\]"):
            layer(x1[None], edge_index, edge_attr)
    with pytest.raises(ValueError, match="in_channels, out_channels must be >= 1"):
        FactorizedEdgeConvE(0, 4)


def test_readme_point_cloud_example():
    # The README snippet: a kNN graph of a point cloud, edges built in plain torch.
    pos = torch.rand(100, 3)
    k = 8
    dist = torch.cdist(pos, pos).fill_diagonal_(float("inf"))
    neighbours = dist.topk(k, largest=False).indices  # [N, k]
    edge_index = torch.stack([neighbours.flatten(), torch.arange(100).repeat_interleave(k)])
    edge_attr = (pos[edge_index[0]] - pos[edge_index[1]]).norm(dim=-1, keepdim=True)  # [E, 1]
    conv = FactorizedEdgeConvE(3, 64, edge_dim=1, hidden_channels=32)
    out = conv(pos, edge_index, edge_attr)
    assert out.shape == (100, 64)
    assert_close(out, _naive(conv)(pos, edge_index, edge_attr), **TOL)


# TorchScript, torch.export, torch.compile #####################################################


def _layers():
    """(name, layer, inputs) for every layer kind: with and without edge features and edge
    networks."""
    x, edge_index, edge_attr = _random_graph()
    return [
        ("edge_conv_e", EdgeConvE(Seq(Lin(16, 6), ReLU())), (x, edge_index)),
        (
            "edge_conv_e_edges",
            EdgeConvE(Seq(Lin(19, 5), ReLU(), Lin(5, 6)), edge_nn=Lin(11, 4)),
            (x, edge_index, edge_attr),
        ),
        ("factorized", FactorizedEdgeConvE(8, 6, act_last=True), (x, edge_index)),
        (
            "factorized_edges",
            FactorizedEdgeConvE(8, 6, edge_dim=3, hidden_channels=5, edge_out_channels=4),
            (x, edge_index, edge_attr),
        ),
    ]


def test_pyg_edge_conv_scripts_on_this_torch():
    """The premise of the TorchScript tests: PyG's EdgeConv scripts on the pinned torch."""
    x, edge_index, _ = _random_graph(edge_dim=0)
    conv = EdgeConv(Seq(Lin(16, 6), ReLU()))
    assert_close(torch.jit.script(conv)(x, edge_index), conv(x, edge_index))


@pytest.mark.parametrize("case", range(4))
def test_torch_jit_script(case):
    name, conv, inputs = _layers()[case]
    scripted = torch.jit.script(conv)
    for got, want in zip(_outputs(scripted(*inputs)), _outputs(conv(*inputs)), strict=True):
        assert_close(got, want, **TOL, msg=name)
    x, edge_index = inputs[:2]
    pair = scripted((x, x[:5]), edge_index[:, edge_index[1] < 5], *_edges(inputs, edge_index))
    assert _outputs(pair)[0].shape == (5, 6)


def _edges(inputs, edge_index):
    return [inputs[2][edge_index[1] < 5]] if len(inputs) == 3 else []


@pytest.mark.parametrize("case", range(4))
def test_torch_export(case):
    name, conv, inputs = _layers()[case]
    exported = torch.export.export(conv, inputs)
    for got, want in zip(
        _outputs(exported.module()(*inputs)), _outputs(conv(*inputs)), strict=True
    ):
        assert_close(got, want, **TOL, msg=name)


@pytest.mark.slow
@pytest.mark.parametrize("case", [1, 3])
def test_torch_compile_fullgraph(case):
    name, conv, inputs = _layers()[case]
    expected = conv(*inputs)
    torch._dynamo.reset()
    compiled = torch.compile(conv, dynamic=True, fullgraph=True)
    for got, want in zip(_outputs(compiled(*inputs)), _outputs(expected), strict=True):
        assert_close(got, want, **TOL, msg=name)
    # Another graph size reuses the dynamic graph and stays exact.
    x, edge_index, edge_attr = _random_graph(num_nodes=20, num_edges=70)
    assert_close(compiled(x, edge_index, edge_attr)[0], conv(x, edge_index, edge_attr)[0], **TOL)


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


def test_benchmark_layers_share_weights():
    bench = _bench_module()
    for layers in (1, 2):
        conv = bench.factorized_layer(8, 2, layers)
        widths = [(m.in_features, m.out_features) for m in conv.nn if isinstance(m, Lin)]
        reference = bench.h_theta(18, 8, layers)
        assert widths == [(m.in_features, m.out_features) for m in reference if isinstance(m, Lin)]
        assert [type(m) for m in conv.nn] == [type(m) for m in reference]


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
    crg = [row for row in saved["rows"] if row["graph"].startswith("CRG")]
    assert all({"dense", "dense_naive"} <= set(row["ms"]) for row in crg)
    assert "| PRG 15x5 |" in (tmp_path / "layers.md").read_text()
