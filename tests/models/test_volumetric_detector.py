"""The volumetric person detector (VoxelPose's CPN): the grid and its voxel counts, the fused
input volume, training crops, peak extraction, view-order invariance, empty frames, overfitting
(full grids and crops), Lightning, checkpoints, bad settings and the config."""

from __future__ import annotations

from dataclasses import replace

import lightning as L
import pytest
import torch
import torch.nn.functional as F
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.utils import instantiate

from mvgnn.data.datamodules import SyntheticDataModule
from mvgnn.data.frame import Evidence2D
from mvgnn.geometry import project
from mvgnn.models.crg import centre_target
from mvgnn.models.descriptors import frame_features
from mvgnn.models.volumetric import fused_evidence
from mvgnn.models.volumetric_detector import VolumetricPersonDetector, volume_peaks
from mvgnn.skeletons import mid_hip

# A 16 x 16 x 8 grid over the Shelf box (~570 x 450 x 290 mm voxels) and two levels: small
# enough to overfit in a few seconds; a 400 mm target is still resolved by such voxels.
# Full-grid training with batch norm (VoxelPose's recipe) unless a test asks for crops.
TINY = dict(bins=[16, 16, 8], net={"widths": [8, 16], "norm": "batch"}, sigma_mm=400.0,
            train_crop=None)  # fmt: skip
# The defaults' recipe: no normalisation, crops of a quarter of the tiny grid's x-y area
# (~4.0 x 3.2 x 2.0 m) at its full height.
TINY_CROP = TINY | dict(train_crop=[8, 8, 8], net={"widths": [8, 16], "norm": "none"})


def _datamodule(n: int = 4, batch_size: int = 2) -> SyntheticDataModule:
    return SyntheticDataModule(
        "shelf", noise="generic", sampler={"max_people": 3}, train_size=n, val_size=2,
        test_size=2, batch_size=batch_size,
    )  # fmt: skip


def _roots(frame):
    return mid_hip(frame.poses, frame.pose_joints)


def _empty(frame):
    """``frame`` with no people and no evidence at all."""
    evidence = Evidence2D(
        keypoints=torch.zeros(0, 3), keypoint_view=torch.zeros(0, dtype=torch.long),
        keypoint_joint=torch.zeros(0, dtype=torch.long), centres=torch.zeros(0, 3),
        centre_view=torch.zeros(0, dtype=torch.long), num_views=frame.num_views,
        joints="canonical15",
    )  # fmt: skip
    return replace(frame, evidence=evidence, poses=frame.poses[:0], person_ids=None)


@pytest.fixture(scope="module")
def frames():
    dataset = _datamodule().dataset("train")
    return [dataset.frame(i) for i in range(3)]


@pytest.fixture(scope="module")
def trained(frames):
    """The tiny detector overfit to three frames and an empty one: (model, frames, losses,
    the loss of predicting 0 everywhere)."""
    torch.manual_seed(0)
    model = VolumetricPersonDetector(**TINY)
    train = [*frames, _empty(frames[0])]
    batch = model.frames_to_batch(train, training=True)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(200):
        loss = F.mse_loss(model(batch["volumes"]), batch["target"])
        losses.append(loss.item())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return model, train, losses, batch["target"].square().mean().item()


def _spacing(model, frame):
    bins = torch.tensor(model.bins_for(frame), dtype=torch.float64)
    return frame.space_size.double() / (bins - 1)


def test_grid_shapes_and_voxel_counts(frames):
    frame = frames[0]
    default = VolumetricPersonDetector()
    assert default.bins_for(frame) == [80, 80, 20] and default.num_voxels(frame) == 128_000
    # A fixed voxel size: the bins follow the space, rounded up to the pooling factor.
    fixed = VolumetricPersonDetector(voxel_mm=100.0)
    assert frame.space_size.tolist() == [8600.0, 6800.0, 2000.0]
    assert fixed.bins_for(frame) == [86, 68, 20]
    wide = replace(frame, space_size=frame.space_size * torch.tensor([2.0, 2.0, 1.0]))
    assert fixed.bins_for(wide) == [172, 136, 20]
    assert 3.8 < fixed.num_voxels(wide) / fixed.num_voxels(frame) < 4.2
    assert default.num_voxels(wide) == 128_000  # fixed bins: coarser voxels instead
    three_levels = VolumetricPersonDetector(voxel_mm=300.0, net={"widths": [8, 16, 32]})
    assert three_levels.bins_for(frame) == [32, 24, 8]  # ceil(28.7, 22.7, 6.7) up to x4
    # Non-cubic grids run through the network.
    model = VolumetricPersonDetector(voxel_mm=600.0, net={"widths": [8, 16]})
    assert model.bins_for(frame) == [16, 12, 4]
    volume = model.volume(frame)
    assert volume.shape == (16, 16, 12, 4) and volume.dtype == torch.float32
    assert model(volume[None]).shape == (1, 16, 12, 4)
    centre_only = VolumetricPersonDetector(
        voxel_mm=600.0, net={"widths": [8, 16]}, input_channels="centre"
    )
    assert centre_only.volume(frame).shape == (1, 16, 12, 4)
    assert model.voxel_centres(frame).shape == (16 * 12 * 4, 3)


def test_input_volume_is_the_mean_over_the_views_that_see_a_voxel(frames):
    model = VolumetricPersonDetector(**TINY)
    frame = frames[1]
    volume = model.volume(frame)  # [16, 16, 16, 8]
    assert 0 <= volume.min() and volume.max() <= 1
    spacing = _spacing(model, frame)
    corner = frame.space_center.double() - frame.space_size.double() / 2
    nearest = ((_roots(frame).double() - corner) / spacing).round().long()  # the roots' voxels
    indices = [tuple(i) for i in nearest.tolist()] + [(0, 0, 0), (15, 3, 7), (4, 15, 0)]
    points = torch.stack([corner + torch.tensor(i) * spacing for i in indices])
    joints, views = fused_evidence(frame, points)
    assert views.min() < frame.num_views  # some voxels are not seen by every view
    # The centre channel, fused here independently of the module's route to it.
    pixels, depth = project(points.float(), frame.cameras, return_depth=True)
    size = frame.cameras.image_size.to(pixels.dtype)[:, None]
    seen = (depth > 0) & ((pixels >= -0.5) & (pixels <= size - 0.5)).all(-1)
    sampled = frame_features(frame).sample(torch.where(seen[..., None], pixels, 0.0))[..., 15]
    centre = (sampled * seen).sum(0) / seen.sum(0).clamp_min(1)
    for k, index in enumerate(indices):
        voxel = volume[(slice(None), *index)]
        torch.testing.assert_close(voxel[:15], joints[k].float())
        torch.testing.assert_close(voxel[15], centre[k].float())
    # The people's centres are in the voxels nearest their roots (up to ~300 mm away).
    assert centre[: frame.num_people].min() > 0.1
    centre_only = VolumetricPersonDetector(**TINY, input_channels="centre").volume(frame)
    torch.testing.assert_close(centre_only[0], volume[15])


def _crop_box(model, frame, start, size):
    """The crop's first and last voxel centres (mm), from the grid's spacing alone."""
    corner = frame.space_center.double() - frame.space_size.double() / 2
    spacing = _spacing(model, frame)
    first = corner + torch.tensor(start, dtype=torch.float64) * spacing
    return first, first + (torch.tensor(size, dtype=torch.float64) - 1) * spacing


def test_training_crops_are_the_full_grid_restricted_to_the_crop(frames):
    torch.manual_seed(0)
    model = VolumetricPersonDetector(**TINY_CROP)
    batch = model.frames_to_batch(frames, training=True)
    assert batch["volumes"].shape == (3, 16, 8, 8, 8) and batch["target"].shape == (3, 8, 8, 8)
    for i, frame in enumerate(frames):
        start = batch["crop_start"][i].tolist()
        assert all(0 <= a <= b - 8 for a, b in zip(start, [16, 16, 8], strict=True)), start
        assert start[2] == 0  # the crop's height is the grid's
        crop = (start, [8, 8, 8])
        window = tuple(slice(a, a + 8) for a in start)
        # The crop's voxel centres are the full grid's there, and lie on its spacing.
        centres = model.voxel_centres(frame, crop)
        full = model.voxel_centres(frame).view(16, 16, 8, 3)
        assert torch.equal(centres, full[window].reshape(-1, 3))
        first, last = _crop_box(model, frame, start, [8, 8, 8])
        torch.testing.assert_close(centres[0], first)
        torch.testing.assert_close(centres[-1], last)
        # Input and target: the full grid's, restricted to the crop.
        torch.testing.assert_close(batch["volumes"][i], model.volume(frame)[(slice(None), *window)])
        target = centre_target(model.voxel_centres(frame), _roots(frame).double(), 400.0)
        torch.testing.assert_close(batch["target"][i], target.float().view(16, 16, 8)[window])
        # Near-root crops (80 %): all three of these frames' crops hold a person's root.
        roots = _roots(frame).double()
        inside = ((roots >= first - 1e-6) & (roots <= last + 1e-6)).all(-1)
        assert inside.any(), (start, roots)
    # Outside training: the full grid, at the origin.
    full_batch = model.frames_to_batch(frames, training=False)
    assert full_batch["volumes"].shape == (3, 16, 16, 16, 8)
    assert full_batch["crop_start"].abs().sum() == 0


def test_crop_placement_around_roots_and_anywhere(frames):
    frame = frames[0]
    roots = _roots(frame).double()
    near = VolumetricPersonDetector(**TINY_CROP | dict(crop_near_root=1.0))
    anywhere = VolumetricPersonDetector(**TINY_CROP | dict(crop_near_root=0.0))
    generator = torch.Generator().manual_seed(0)
    starts = []
    for _ in range(200):
        start, size = near.sample_crop(frame, roots, generator)
        assert size == [8, 8, 8]
        first, last = _crop_box(near, frame, start, size)
        assert ((roots >= first - 1e-6) & (roots <= last + 1e-6)).all(-1).any()
        starts.append(anywhere.sample_crop(frame, roots, generator)[0])
    starts = torch.tensor(starts)
    # Uniform starts cover every x and y start of the grid (0..8) and only those.
    assert set(starts[:, 0].tolist()) == set(range(9)) == set(starts[:, 1].tolist())
    assert starts[:, 2].eq(0).all()
    # No people: anywhere, even when crops should be near a root.
    empty_start, _ = near.sample_crop(frame, roots[:0], generator)
    assert all(0 <= a <= 8 for a in empty_start)
    # A crop side longer than the grid's is the grid's.
    wide = VolumetricPersonDetector(**TINY | dict(train_crop=[32, 8, 16]))
    assert wide.sample_crop(frame, roots)[1] == [16, 8, 8]


def test_overfits_with_crops_and_finds_the_roots_on_the_full_grid(frames):
    torch.manual_seed(0)
    model = VolumetricPersonDetector(**TINY_CROP)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(200):
        batch = model.frames_to_batch(frames, training=True)  # fresh crops every step
        loss = F.mse_loss(model(batch["volumes"]), batch["target"])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    full = model.frames_to_batch(frames, training=False)
    model.eval()
    with torch.no_grad():
        full_loss = F.mse_loss(model(full["volumes"]), full["target"]).item()
    zero_loss = full["target"].square().mean().item()
    # Measured: 0.0001 on the full grids (eval mode), 0.0053 for predicting 0 everywhere.
    assert full_loss < 0.1 * zero_loss, (full_loss, zero_loss)
    for frame in frames:
        centres, _ = model.detect(frame)
        error = torch.cdist(_roots(frame).double(), centres.double()).min(dim=1).values
        # Measured: all within 170 mm, under a third of the voxel's 570 mm.
        assert (error < 2 * _spacing(model, frame).min()).all(), error


def test_peaks_of_a_gaussian_volume_are_the_roots_to_sub_voxel_precision(frames):
    model = VolumetricPersonDetector()
    frame = frames[0]
    roots = _roots(frame).double()
    points = model.voxel_centres(frame)
    volume = centre_target(points, roots, 200.0).float().view(80, 80, 20)
    found, scores = volume_peaks(volume, frame.space_center, frame.space_size)
    assert found.shape == (roots.shape[0], 3) and found.dtype == torch.float64
    assert (scores[:-1] >= scores[1:]).all() and scores.min() >= 0.3
    error = torch.cdist(roots, found).min(dim=1).values
    to_voxel = torch.cdist(roots, points).min(dim=1).values  # what voxel centres alone give
    assert error.max() < 1.0 and to_voxel.mean() > 20.0, (error, to_voxel)
    # top-k, threshold and suppression.
    two, _ = volume_peaks(volume, frame.space_center, frame.space_size, max_people=2)
    torch.testing.assert_close(two, found[:2])
    none, no_scores = volume_peaks(volume, frame.space_center, frame.space_size, threshold=1.01)
    assert none.shape == (0, 3) and no_scores.shape == (0,)
    crowd, _ = volume_peaks(volume, frame.space_center, frame.space_size, nms_voxels=0)
    assert crowd.shape[0] == 10  # without suppression a person's neighbour voxels count


def test_overfits_a_small_batch_and_finds_the_roots(trained):
    model, train, losses, zero_loss = trained
    # Measured: 0.79 -> 0.0013, a third of the loss of predicting 0 everywhere (0.0040).
    assert losses[-1] < 0.01 * losses[0] and losses[-1] < 0.5 * zero_loss, (losses, zero_loss)
    for frame in train[:-1]:
        centres, scores = model.detect(frame)
        assert centres.dtype == frame.cameras.dtype and scores.shape == (centres.shape[0],)
        error = torch.cdist(_roots(frame).double(), centres.double()).min(dim=1).values
        # Measured: all within 210 mm, under half the voxel's 570 mm.
        assert (error < 2 * _spacing(model, frame).min()).all(), error


def test_a_frame_without_people_has_no_detections(trained):
    model, train, _, _ = trained
    centres, scores = model.detect(train[-1])
    assert centres.shape == (0, 3) and scores.shape == (0,)


def test_detections_do_not_depend_on_the_view_order(trained):
    model, train, _, _ = trained
    frame = train[1]
    order = list(reversed(range(frame.num_views)))
    centres, scores = model.detect(frame)
    again, again_scores = model.detect(frame.subset_views(order))
    assert centres.shape[0] > 0
    torch.testing.assert_close(again, centres, atol=1e-2, rtol=0)
    torch.testing.assert_close(again_scores, scores, atol=1e-5, rtol=0)


def test_fast_dev_run_and_checkpoint_round_trip(tmp_path, frames):
    torch.manual_seed(0)
    model = VolumetricPersonDetector(**TINY_CROP)  # crops in training, full grids in validation
    assert model.hparams.bins == [16, 16, 8] and type(model.hparams.net["widths"]) is list
    assert model.hparams.train_crop == [8, 8, 8] and type(model.hparams.train_crop) is list
    trainer = L.Trainer(
        fast_dev_run=True, accelerator="cpu", logger=False, enable_checkpointing=False,
        enable_progress_bar=False, enable_model_summary=False, default_root_dir=tmp_path,
    )  # fmt: skip
    trainer.fit(model, datamodule=_datamodule(n=2))
    metrics = trainer.callback_metrics
    assert torch.isfinite(metrics["train/loss"]) and torch.isfinite(metrics["val/loss"])
    assert 0 <= metrics["val/centre_error_mm"] <= 500
    path = tmp_path / "detector.ckpt"
    trainer.save_checkpoint(path)
    again = VolumetricPersonDetector.load_from_checkpoint(path)
    assert again.hparams == model.hparams
    volume = model.volume(frames[2])[None]
    model.eval()
    again.eval()
    with torch.no_grad():
        assert torch.equal(model(volume), again(volume))
    for first, second in zip(model.detect(frames[2]), again.detect(frames[2]), strict=True):
        assert torch.equal(first, second)


def test_rejects_bad_settings(frames):
    with pytest.raises(ValueError, match="bins"):
        VolumetricPersonDetector(bins=[80, 80, 21])
    with pytest.raises(ValueError, match="bins"):
        VolumetricPersonDetector(bins=[80, 80], net={"widths": [8]})
    with pytest.raises(ValueError, match="sigma_mm"):
        VolumetricPersonDetector(sigma_mm=-1.0)
    with pytest.raises(ValueError, match="voxel_mm"):
        VolumetricPersonDetector(voxel_mm=0.0)
    with pytest.raises(ValueError, match="input_channels"):
        VolumetricPersonDetector(input_channels="joints")
    with pytest.raises(ValueError, match="norm"):
        VolumetricPersonDetector(net={"norm": "layer"})
    with pytest.raises(ValueError, match="max_people"):
        VolumetricPersonDetector(max_people=0)
    with pytest.raises(ValueError, match="train_crop"):
        VolumetricPersonDetector(train_crop=[32, 32, 21])
    with pytest.raises(ValueError, match="train_crop"):
        VolumetricPersonDetector(train_crop=[32, 32])
    with pytest.raises(ValueError, match="group"):
        VolumetricPersonDetector(net={"norm": "group"})  # with the default crops
    VolumetricPersonDetector(net={"norm": "group"}, train_crop=None)  # full grids: fine
    with pytest.raises(ValueError, match="crop_near_root"):
        VolumetricPersonDetector(crop_near_root=1.5)
    with pytest.raises(ValueError, match="train_crop"):
        VolumetricPersonDetector(**TINY).sample_crop(frames[0], _roots(frames[0]))
    model = VolumetricPersonDetector(voxel_mm=1200.0, net={"widths": [8, 16]})
    wide = replace(frames[1], space_size=frames[1].space_size * 2)
    with pytest.raises(ValueError, match="grid shape"):
        model.frames_to_batch([frames[0], wide], training=True)


def test_config_composes_with_mvgnn_train():
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=["model=volumetric_detector"])
    model = instantiate(cfg.model)
    assert isinstance(model, VolumetricPersonDetector)
    assert model.hparams.bins == [80, 80, 20] and type(model.hparams.bins) is list
    assert model.hparams.voxel_mm is None and model.hparams.input_channels == "all"
    assert model.hparams.sigma_mm == 200.0 and model.hparams.threshold == 0.3
    assert model.hparams.train_crop == [32, 32, 20] and type(model.hparams.train_crop) is list
    assert model.hparams.net["norm"] == "none" and model.hparams.crop_near_root == 0.8
    optimizer = model.configure_optimizers()
    assert isinstance(optimizer, torch.optim.Adam)
    assert optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
