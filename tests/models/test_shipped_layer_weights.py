"""The shipped checkpoints against the EdgeConv-E layers: every file's weights load strictly
into the module built from it (the same state-dict keys, none missing or left over), and every
EdgeConv-E layer in them computes the per-edge eq. 2 with its stored networks; CRG's dense
path runs those very weights."""

import importlib

import pytest
import torch
from torch.testing import assert_close

from mvgnn.assets import SHIPPED_CHECKPOINTS
from mvgnn.checkpoints import load_module, module_class, read_checkpoint
from mvgnn.nn import EdgeConvE, FactorizedEdgeConvE

# The shipped modules whose networks hold EdgeConv-E layers.
WITH_LAYERS = {"mmg", "mmg_long", "crg", "crg_fused", "crg_fused_seeds", "prg",
               "prg_heatmap_fusion", "prg_volumetric"}  # fmt: skip


def _load(name: str):
    """The shipped module ``name``, built as the checkpoint says (its recorded class)."""
    checkpoint = read_checkpoint(f"shipped:{name}", "checkpoint")
    module, cls = module_class(checkpoint).rsplit(".", 1)
    expected = getattr(importlib.import_module(module), cls)
    return checkpoint["state_dict"], load_module(f"shipped:{name}", expected, "checkpoint")


@pytest.mark.parametrize("name", sorted(SHIPPED_CHECKPOINTS))
def test_weights_load_strictly(name):
    stored, module = _load(name)
    assert sorted(module.state_dict()) == sorted(stored)
    result = module.load_state_dict(stored, strict=True)
    assert not result.missing_keys and not result.unexpected_keys
    layers = [m for m in module.modules() if isinstance(m, FactorizedEdgeConvE)]
    assert bool(layers) == (name in WITH_LAYERS)


@pytest.mark.parametrize("name", sorted(WITH_LAYERS))
def test_layers_compute_eq_2_with_the_stored_networks(name):
    module = _load(name)[1].eval()
    generator = torch.Generator().manual_seed(0)
    for path, conv in module.named_modules():
        if not isinstance(conv, FactorizedEdgeConvE):
            continue
        x = torch.randn(12, conv.in_channels, generator=generator)
        edge_index = torch.randint(0, 12, (2, 40), generator=generator)
        edge_attr = None
        if conv.edge_dim:
            edge_attr = torch.randn(40, conv.edge_dim, generator=generator)
        weights = {k: v.clone() for k, v in conv.state_dict().items()}
        naive = EdgeConvE(conv.nn)  # resets the shared network: restore it
        conv.load_state_dict(weights)
        with torch.no_grad():
            assert_close(conv(x, edge_index, edge_attr), naive(x, edge_index, edge_attr), msg=path)


@pytest.mark.parametrize("name", ["crg", "crg_fused", "crg_fused_seeds"])
def test_crg_dense_path_runs_the_stored_weights(name):
    net = _load(name)[1].eval().net
    for conv, dense in zip(net.convs, net.dense_convs, strict=True):
        assert dense.nn is conv.nn and dense.edge_nn is conv.edge_nn
    generator = torch.Generator().manual_seed(1)
    batch, views = 7, 5
    x = torch.randn(batch, views, net.visual[0].in_features, generator=generator)
    xyz = torch.randn(batch, views, 3, generator=generator)
    score = torch.rand(batch, views, 1, generator=generator)
    mask = torch.rand(batch, views, generator=generator) > 0.3
    mask[0] = False
    mask[1] = torch.tensor([True, False, False, False, False])
    src, dst = torch.meshgrid(torch.arange(views), torch.arange(views), indexing="ij")
    one = torch.stack([src[src != dst], dst[src != dst]])
    edge_index = torch.cat([one + b * views for b in range(batch)], dim=1)
    with torch.no_grad():
        dense = net.forward_dense(x, xyz, score, mask)
        sparse = net(
            x.flatten(0, 1), xyz.flatten(0, 1), score.flatten(0, 1), mask.flatten(),
            edge_index, torch.arange(batch).repeat_interleave(views), batch,
        )  # fmt: skip
    assert dense[0] == -torch.inf and torch.isfinite(dense[1:]).all()
    assert_close(dense, sparse, atol=1e-5, rtol=1e-5)
