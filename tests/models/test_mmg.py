"""MMG: the network, graph building from frames, training, checkpoints, rig transfer."""

from __future__ import annotations

import pytest
import torch
from torch_geometric.data import Batch

from mvgnn.data.datamodules import SyntheticDataModule
from mvgnn.models.mmg import MMGModule, MMGNet


def _frames(rig: str = "shelf", n: int = 4, seed: int = 0, **sampler):
    dm = SyntheticDataModule(
        rig=rig, train_size=n, val_size=2, test_size=2, train_seed=seed, val_seed=seed + 1,
        test_seed=seed + 2, batch_size=n, sampler=sampler or None,
    )  # fmt: skip
    dm.setup("fit")
    dataset = dm.train_dataloader().dataset
    return [dataset.frame(i) for i in range(n)]


@pytest.fixture(scope="module")
def shelf_frames():
    return _frames("shelf", 4)


def test_network_shapes_and_view_relabelling_invariance():
    torch.manual_seed(0)
    net = MMGNet(in_channels=7, hidden_channels=16)
    x = torch.randn(6, 7)
    view = torch.tensor([0, 0, 1, 1, 2, 2])
    src, dst = torch.meshgrid(torch.arange(6), torch.arange(6), indexing="ij")
    keep = view[src] != view[dst]
    edge_index = torch.stack([src[keep], dst[keep]])
    attr = torch.rand(edge_index.shape[1], 1)
    logits = net(x, edge_index, attr)
    assert logits.shape == (edge_index.shape[1],)
    # Renumbering the nodes (e.g. another view order) permutes the edges, nothing else.
    perm = torch.tensor([4, 5, 0, 1, 2, 3])
    inverse = torch.argsort(perm)
    again = net(x[perm], inverse[edge_index], attr)
    torch.testing.assert_close(again, logits)


def test_build_graph_features_labels_and_matchers(shelf_frames):
    model = MMGModule(descriptor_radii_px=(24.0,), descriptor_directions=4)
    frame = shelf_frames[0]
    graph = model.build_graph(frame, training=True)
    assert graph.x.shape == (graph.num_nodes, 16 * 5 + 1)
    assert graph.num_people == frame.num_people
    # gt_jitter centres: one per person per view that sees its root, labelled by person.
    assert graph.has_person.all()
    test_graph = model.build_graph(frame)  # detected centres, false ones labelled -1
    assert test_graph.num_nodes == frame.evidence.centres.shape[0]
    # The oracle clusters the detected candidates perfectly.
    oracle = MMGModule(matcher="ground_truth")
    quality = oracle.matching_quality(frame)
    assert quality.precision == pytest.approx(100.0) and quality.recall == pytest.approx(100.0)
    proposals = oracle.localise(frame)
    truth = frame.poses[:, 2]
    nearest = torch.cdist(proposals.centres.float(), truth).min(dim=1).values
    assert proposals.centres.shape[0] >= 1 and (nearest < 150).all()
    epi = MMGModule(matcher="epipolar", threshold=0.3).localise(frame)
    assert epi.centres.shape[1] == 3 and torch.isfinite(epi.centres).all()
    with pytest.raises(ValueError, match=r"model\.matcher"):
        MMGModule(matcher="magic")


def test_overfits_a_small_batch(shelf_frames):
    torch.manual_seed(0)
    model = MMGModule(net={"hidden_channels": 32}, centre_source="evidence")
    batch = Batch.from_data_list([model.build_graph(f, training=True) for f in shelf_frames])
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        loss = model._loss(model(batch), batch.edge_label)
        first = loss.item() if first is None else first
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert loss.item() < 0.1 * first


def test_fast_dev_run_checkpoint_round_trip_and_another_rig(tmp_path, shelf_frames):
    import lightning as L

    dm = SyntheticDataModule(rig="shelf", train_size=8, val_size=4, test_size=4, batch_size=4)
    model = MMGModule(net={"hidden_channels": 16})
    trainer = L.Trainer(
        max_epochs=1, accelerator="cpu", logger=False, enable_progress_bar=False,
        enable_model_summary=False, default_root_dir=tmp_path,
    )  # fmt: skip
    trainer.fit(model, datamodule=dm)
    path = tmp_path / "mmg.ckpt"
    trainer.save_checkpoint(path)
    again = MMGModule.load_from_checkpoint(path)
    graph = model.build_graph(shelf_frames[1])
    model.eval()
    torch.testing.assert_close(again(graph), model(graph))
    assert again.hparams.net["hidden_channels"] == 16
    # Trained on the 5-view Shelf rig, the same model runs on Campus's 3 views.
    campus = _frames("campus", 1, seed=5)[0]
    assert campus.num_views == 3
    proposals = again.localise(campus)
    assert proposals.centres.shape[1] == 3
    assert proposals.members.shape[0] == campus.evidence.centres.shape[0]


def test_fast_dev_run_through_lightning():
    import lightning as L

    dm = SyntheticDataModule(rig="shelf", train_size=4, val_size=2, test_size=2, batch_size=2)
    trainer = L.Trainer(
        fast_dev_run=True, accelerator="cpu", enable_progress_bar=False, logger=False
    )
    trainer.fit(MMGModule(net={"hidden_channels": 8}, balanced_bce=True), datamodule=dm)
