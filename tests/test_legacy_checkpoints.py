"""A module trained before the net: configs (its network's settings among the module's own
hyperparameters) still loads through load_module, as the same module."""

from __future__ import annotations

import pytest
import torch

from mvgnn.assets import checkpoint_path
from mvgnn.checkpoints import CheckpointError, load_module, resume_checkpoint
from mvgnn.legacy_checkpoints import is_legacy, upgraded
from mvgnn.models.crg import CRGModule
from mvgnn.models.mlp_baseline import MLPBaselineNet
from mvgnn.models.prg import PRGModule


def _as_saved_before(name: str, old_class: str | None) -> dict:
    """The shipped checkpoint ``name`` as the code before the net: configs saved it."""
    checkpoint = torch.load(checkpoint_path(name), map_location="cpu", weights_only=True)
    hparams = dict(checkpoint["hyper_parameters"])
    net = {k: v for k, v in hparams.pop("net").items() if k != "_target_"}
    if name.startswith("prg"):  # the two inputs were switches
        hparams["prior_features"] = net.pop("prior_embed") > 0
        hparams["camera_features"] = net.pop("camera_embed") > 0
    checkpoint["hyper_parameters"] = {**hparams, **net}
    checkpoint.pop("mvgnn_module", None)
    if old_class is not None:
        checkpoint["mvgnn_module"] = old_class
    return checkpoint


@pytest.mark.parametrize(
    ("name", "cls", "old_class"),
    [
        ("crg", CRGModule, None),
        ("prg", PRGModule, "mvgnn.models.prg.PRGModule"),
        ("mlp_baseline", CRGModule, "mvgnn.models.mlp_baseline.MLPBaselineModule"),
    ],
)
def test_a_checkpoint_saved_before_the_net_configs_loads_as_the_same_module(
    name, cls, old_class, tmp_path
):
    old = _as_saved_before(name, old_class)
    assert is_legacy(old) and not is_legacy(upgraded(old))
    path = tmp_path / f"{name}_old.ckpt"
    torch.save(old, path)
    loaded = load_module(path, cls, "refiner_checkpoint")
    shipped = load_module(f"shipped:{name}", cls, "refiner_checkpoint")
    assert type(loaded.net) is type(shipped.net)
    assert name != "mlp_baseline" or isinstance(loaded.net, MLPBaselineNet)
    mine, theirs = loaded.state_dict(), shipped.state_dict()
    assert list(mine) == list(theirs)
    for key in mine:
        assert torch.equal(mine[key], theirs[key]), key
    # It cannot resume a run: Lightning reads the file as it is.
    with pytest.raises(CheckpointError, match=r"saved before the modules took their network"):
        resume_checkpoint(path, cls)


def test_a_current_checkpoint_is_left_as_it_is():
    current = torch.load(checkpoint_path("crg"), map_location="cpu", weights_only=True)
    assert not is_legacy(current) and upgraded(current) is current
