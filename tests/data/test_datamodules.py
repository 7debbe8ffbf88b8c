"""The frame DataModules and their Hydra configs (mvgnn.data.datamodules, conf/data/)."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from mvgnn.data.datamodules import (
    PanopticDataModule,
    ShelfDataModule,
    SyntheticDataModule,
    collate_frames,
    load_rig,
    noise_model_from_config,
)
from mvgnn.data.frame import Frame
from mvgnn.data.noise import NoiseModelError
from mvgnn.data.readers import (
    load_shipped_rig,
    read_4dassoc_detection_views,
    read_skeletons,
    write_rig_yaml,
)

CONF = Path(__file__).resolve().parents[2] / "conf"
SMALL = ["data.train_size=4", "data.val_size=2", "data.test_size=2", "data.batch_size=2"]
# Lightning warns about any IterableDataset with __len__ (ours is exact: each worker and rank
# takes distinct scene indices); and this Lightning's pytree use trips a torch deprecation.
LIGHTNING_WARNINGS = (
    pytest.mark.filterwarnings("ignore:Your `IterableDataset` has `__len__` defined"),
    pytest.mark.filterwarnings("ignore:`isinstance\\(treespec, LeafSpec\\)` is deprecated"),
)


def _compose(group: str, *overrides: str):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(overrides=[f"+data={group}", *overrides])


def _same(a: Frame, b: Frame) -> bool:
    return torch.equal(a.poses, b.poses) and torch.equal(a.evidence.keypoints, b.evidence.keypoints)


# --- configs ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("group", "views", "needs_data"),
    [("synthetic_shelf", 5, False), ("synthetic_campus", 3, False),
     ("synthetic_panoptic", 5, True)],
)  # fmt: skip
def test_synthetic_configs_compose_instantiate_and_stream(group, views, needs_data, request):
    if needs_data:
        request.getfixturevalue("data_dir")
    cfg = _compose(group, *SMALL)  # the shipped noise model
    assert cfg.data._target_ == "mvgnn.data.datamodules.SyntheticDataModule"
    dm = instantiate(cfg.data)
    assert isinstance(dm, SyntheticDataModule) and dm.num_views == views
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert isinstance(batch, list) and len(batch) == 2
    for frame in batch:
        assert isinstance(frame, Frame) and frame.num_views == views
        assert frame.view_names == dm.view_names
        assert torch.equal(frame.space_center, dm.space_center)
        assert 1 <= frame.num_people <= cfg.data.sampler.max_people
    assert len(dm.val_dataloader()) == 1 and len(dm.test_dataloader()) == 1


def test_campus_config_allows_nine_people_and_shelf_five():
    assert _compose("synthetic_campus").data.sampler.max_people == 9
    assert _compose("synthetic_shelf").data.sampler.max_people == 5


def test_any_rig_file_through_the_generic_config(tmp_path):
    rig = load_shipped_rig("shelf").subset(["0", "2", "4"])
    path = write_rig_yaml(rig, tmp_path / "my_rig.yaml")
    cfg = _compose("synthetic", *SMALL, f"data.rig={path}", "data.noise=generic",
                   "data.sampler.max_people=2")  # fmt: skip
    dm = instantiate(cfg.data)
    assert dm.view_names == ["0", "2", "4"]
    torch.testing.assert_close(dm.cameras.K, rig.cameras.K)
    frame = dm.dataset("val").frame(0)
    assert frame.num_views == 3 and 1 <= frame.num_people <= 2


def test_the_generic_config_requires_a_rig():
    cfg = _compose("synthetic")
    with pytest.raises(Exception, match="rig"):
        instantiate(cfg.data)


def test_real_configs_compose_and_instantiate(data_dir):
    shelf = instantiate(_compose("shelf", "data.frames=[0,5]").data)
    assert isinstance(shelf, ShelfDataModule) and shelf.num_views == 5
    assert [f.index for b in shelf.test_dataloader() for f in b] == [0, 5]
    panoptic = instantiate(_compose("panoptic", "data.noise=generic").data)
    assert isinstance(panoptic, PanopticDataModule)
    assert panoptic.view_names == ["00_03", "00_06", "00_12", "00_13", "00_23"]


def test_every_data_group_has_the_same_face(data_dir):
    modules = [
        instantiate(_compose(g, *SMALL, "data.noise=generic").data)
        for g in ("synthetic_shelf", "synthetic_panoptic")
    ] + [instantiate(_compose("shelf").data), instantiate(_compose("panoptic").data)]
    for dm in modules:
        assert isinstance(dm, L.LightningDataModule)
        assert dm.cameras.K.shape == (dm.num_views, 3, 3) and len(dm.view_names) == dm.num_views
        assert dm.space_center.shape == (3,) and (dm.space_size > 0).all()
        assert callable(dm.test_dataloader)
    # The real Shelf frames and the synthetic Shelf scenes share the derived capture box.
    torch.testing.assert_close(modules[2].space_center, modules[0].space_center, atol=1.0, rtol=0)


# --- synthetic DataModule -----------------------------------------------------------------
@pytest.fixture(scope="module")
def synthetic():
    return SyntheticDataModule("shelf", noise="generic", sampler={"max_people": 3},
                               train_size=6, val_size=2, test_size=2, batch_size=2)  # fmt: skip


class _Probe(L.LightningModule):
    """Records which frames each step sees."""

    def __init__(self):
        super().__init__()
        self.weight = torch.nn.Parameter(torch.zeros(1))
        self.train_frames: dict[int, list[Frame]] = {}
        self.val_frames: dict[int, list[Frame]] = {}

    def training_step(self, batch, batch_idx):
        assert isinstance(batch, list) and all(isinstance(f, Frame) for f in batch)
        self.train_frames.setdefault(self.current_epoch, []).extend(batch)
        return self.weight.sum() * 0.0

    def validation_step(self, batch, batch_idx):
        self.val_frames.setdefault(self.current_epoch, []).extend(batch)

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


@pytest.mark.parametrize("workers", [0, 2])
@LIGHTNING_WARNINGS[0]
@LIGHTNING_WARNINGS[1]
def test_training_sees_new_scenes_each_epoch_and_the_same_validation(workers):
    dm = SyntheticDataModule("shelf", noise="generic", sampler={"max_people": 2}, train_size=5,
                             val_size=3, batch_size=2, num_workers=workers)  # fmt: skip
    probe = _Probe()
    trainer = L.Trainer(max_epochs=2, accelerator="cpu", logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False,
                        num_sanity_val_steps=0)  # fmt: skip
    trainer.fit(probe, datamodule=dm)
    first, second = probe.train_frames[0], probe.train_frames[1]
    assert sorted(f.index for f in first) == sorted(f.index for f in second) == [0, 1, 2, 3, 4]
    by_index = {f.index: f for f in second}
    assert not any(_same(f, by_index[f.index]) for f in first)
    reference = dm.dataset("train")
    assert all(_same(f, reference.frame(f.index, epoch=1)) for f in second)
    v0, v1 = probe.val_frames[0], probe.val_frames[1]
    assert [f.index for f in v0] == [f.index for f in v1] == [0, 1, 2]
    assert all(_same(a, b) for a, b in zip(v0, v1))


def test_workers_split_the_scenes_without_changing_them(synthetic):
    single = {f.index: f for b in synthetic.val_dataloader() for f in b}
    dm = SyntheticDataModule("shelf", noise="generic", sampler={"max_people": 3}, val_size=5,
                             train_size=2, test_size=2, batch_size=2, num_workers=2)  # fmt: skip
    multi = [f for b in dm.val_dataloader() for f in b]
    assert sorted(f.index for f in multi) == [0, 1, 2, 3, 4]
    reference = dm.dataset("val")
    assert all(_same(f, reference.frame(f.index)) for f in multi)
    assert all(_same(single[i], reference.frame(i)) for i in single)


def test_splits_and_seeds(synthetic):
    train, val, test = (synthetic.dataset(s) for s in ("train", "val", "test"))
    assert (len(train), len(val), len(test)) == (6, 2, 2)
    assert train.advance_epochs and not val.advance_epochs and not test.advance_epochs
    assert not _same(val.frame(0), test.frame(0))
    assert {f.source for f in (val.frame(0), test.frame(0))} == {"synthetic:val", "synthetic:test"}
    with pytest.raises(ValueError, match="must differ"):
        SyntheticDataModule("shelf", noise="generic", train_seed=1, val_seed=1)
    with pytest.raises(KeyError, match="no split"):
        synthetic.dataset("holdout")


def test_given_capture_space_and_camera_subset():
    dm = SyntheticDataModule("shelf", noise="generic", cameras=[0, 2, "4"],
                             space_center=[450.0, -320.0, 800.0],
                             space_size=[8000.0, 8000.0, 2000.0], val_size=1)  # fmt: skip
    assert dm.view_names == ["0", "2", "4"]
    frame = dm.dataset("val").frame(0)
    assert frame.space_center.tolist() == [450.0, -320.0, 800.0] and frame.num_views == 3
    with pytest.raises(ValueError, match="both space_center and space_size"):
        SyntheticDataModule("shelf", noise="generic", space_center=[0.0, 0.0, 1000.0])


def test_rig_loading_and_its_errors(data_dir):
    rig = load_rig("shelf/4d_association/calibration.json", cameras=["1", "3"])
    assert rig.names == ["1", "3"]
    campus = load_rig("campus/calibration_campus.json", image_size=[360, 288])
    torch.testing.assert_close(campus.cameras.K, load_shipped_rig("campus").cameras.K)
    panoptic = load_rig("panoptic/160906_band1/calibration_160906_band1.json",
                        cameras=["00_03", "00_23"], z_up=True)  # fmt: skip
    assert panoptic.names == ["00_03", "00_23"]
    with pytest.raises(FileNotFoundError, match=r"nowhere/rig\.json not found"):
        load_rig("nowhere/rig.json")
    with pytest.raises(ValueError, match="shipped with its image size"):
        load_rig("shelf", image_size=[10, 10])


def test_noise_settings():
    generic = noise_model_from_config("generic")
    changed = noise_model_from_config({"base": "generic", "outlier_rate": 0.2})
    assert changed.outlier_rate == 0.2 and changed.miss_rate == generic.miss_rate
    with pytest.raises(NoiseModelError, match="unknown field"):
        noise_model_from_config({"base": "generic", "no_such_field": 1.0})
    with pytest.raises(ValueError, match=r"data\.noise\.base"):
        noise_model_from_config({"base": "fancy"})


def test_collate_keeps_frames_as_a_list(synthetic):
    frames = [synthetic.dataset("val").frame(i) for i in range(2)]
    assert collate_frames(tuple(frames)) == frames


# --- real Shelf ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def shelf_data(data_dir):
    dm = ShelfDataModule()
    dm.setup("test")
    return dm


def test_shelf_frames_hold_the_real_detections_and_ground_truth(shelf_data, data_dir):
    folder = data_dir / "shelf" / "4d_association"
    assert len(shelf_data.dataset) == 301
    gt = read_skeletons(folder / "gt.txt")
    views = read_4dassoc_detection_views(folder / "detection", shelf_data.rig)
    empty = next(k for k, people in enumerate(gt) if not people)
    for k in (0, 150, 300, empty):
        frame = shelf_data.dataset[k]
        assert frame.index == k and frame.source == "shelf" and frame.pose_joints == "shelf14"
        ids = sorted(gt[k])
        assert frame.person_ids.tolist() == ids
        expected = np.stack([gt[k][i][:14] for i in ids]) if ids else np.zeros((0, 14, 3))
        np.testing.assert_allclose(frame.poses.numpy(), expected, atol=1e-3)
        # Parsed by default: each person-centre candidate is a parsed 2D person's, at its
        # MidHip (BODY_25 joint 8) detection where it has one.
        ev = frame.evidence
        assert ev.keypoint_group is not None and ev.centre_group is not None
        for v in range(5):
            centres = ev.centres[ev.centre_view == v, :2].numpy()
            groups = ev.centre_group[ev.centre_view == v]
            assert len(set(groups.tolist())) == len(groups) and (groups >= 0).all()
            midhips = views[v][k].joints[8][:, :2]
            if len(centres) and len(midhips):
                nearest = np.linalg.norm(centres[:, None] - midhips[None], axis=-1).min(1)
                assert (nearest < 1e-3).mean() >= 0.5
        assert ev.keypoint_person is None  # real: the people are unknown
        # Unparsed: the centre candidates are exactly the MidHip detections.
        raw = ShelfDataModule(parse=False, frames=[k]).dataset[0].evidence
        assert raw.keypoint_group is None
        for v in range(5):
            np.testing.assert_allclose(raw.view(v)[2][:, :2].numpy(),
                                       views[v][k].joints[8][:, :2], atol=1e-3)  # fmt: skip
    batch = next(iter(shelf_data.test_dataloader()))
    assert isinstance(batch, list) and batch[0].index == 0


def test_shelf_options(data_dir):
    dm = ShelfDataModule(gt_joints="canonical15", frames=[3])
    frame = next(iter(dm.predict_dataloader()))[0]
    assert frame.index == 3 and frame.poses.shape[1:] == (15, 3)
    with pytest.raises(RuntimeError, match="synthetic_shelf"):
        dm.train_dataloader()
    with pytest.raises(ValueError, match="gt_joints"):
        ShelfDataModule(gt_joints="coco17")
    with pytest.raises(ValueError, match=r"frames \[301\]"):
        ShelfDataModule(frames=[301]).setup()


# --- Panoptic -----------------------------------------------------------------------------
def test_panoptic_frames(data_dir):
    dm = PanopticDataModule(noise="generic")
    data = dm.dataset
    assert len(data) == 20
    frames = [data[k] for k in range(len(data))]
    assert [f.index for f in frames] == list(range(168, 188))
    for frame in frames:
        assert frame.num_people == 3 and frame.pose_joints == "canonical15"
        assert torch.isfinite(frame.evidence.keypoints).all()
        # z up, mm, floor near z = 0 (the band plays seated: hips ~0.6 m up).
        ankles, neck = frame.poses[:, [8, 14], 2], frame.poses[:, 0, 2]
        assert ankles[torch.isfinite(ankles)].abs().max() < 250
        assert (neck[torch.isfinite(neck)] > 700).all()
    assert any(torch.isnan(f.poses).any() for f in frames)  # unreconstructed joints
    again = PanopticDataModule(noise="generic").dataset[0]
    other = PanopticDataModule(noise="generic", seed=5).dataset[0]
    assert torch.equal(again.evidence.keypoints, frames[0].evidence.keypoints)
    assert not torch.equal(other.evidence.keypoints, frames[0].evidence.keypoints)
    subset = PanopticDataModule(noise="generic", cameras=["00_03", "00_12", "00_23"])
    assert subset.dataset[0].num_views == 3
    assert (
        PanopticDataModule(noise="generic", gt_joints="panoptic15").dataset[0].poses.shape[1] == 15
    )
    with pytest.raises(RuntimeError, match="synthetic_panoptic"):
        dm.train_dataloader()


def test_noise_levels_reach_the_training_and_validation_sets_only():
    dm = SyntheticDataModule("shelf", noise="clean", noise_levels=[0, 2], train_size=2,
                             val_size=2, test_size=2)  # fmt: skip
    assert dm.noise_model.jitter_px == (1.5,) * 15
    assert dm.dataset("train").noise_levels == dm.dataset("val").noise_levels == (0.0, 2.0)
    assert dm.dataset("test").noise_levels is None
    with pytest.raises(ValueError, match=r"SyntheticDataModule: noise_levels \[1\]"):
        SyntheticDataModule("shelf", noise_levels=[1])
