"""The volumetric initial-pose regressor: the fused input volume (masking, voxel order),
training cubes, overfitting, the estimator interface, Lightning, checkpoints, the config."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import lightning as L
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.utils import instantiate

from mvgnn.data.datamodules import SyntheticDataModule
from mvgnn.data.frame import Evidence2D
from mvgnn.geometry import project
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.models.volumetric import VolumetricPoseModule, evidence_at_points, fused_evidence
from mvgnn.skeletons import mid_hip

CONF = Path(__file__).resolve().parents[2] / "conf"
# 8^3 voxels and two levels: small enough to overfit in about a second.
TINY = dict(bins=8, net={"widths": (8, 16)})


def _datamodule(n: int = 4, batch_size: int = 2) -> SyntheticDataModule:
    return SyntheticDataModule(
        "shelf", noise="generic", sampler={"max_people": 2}, train_size=n, val_size=2,
        test_size=2, batch_size=batch_size,
    )  # fmt: skip


@pytest.fixture(scope="module")
def frames():
    dataset = _datamodule().dataset("train")
    return [dataset.frame(i) for i in range(3)]


def _roots(frame):
    return mid_hip(frame.poses, frame.pose_joints)


def test_fused_evidence_leaves_out_views_that_do_not_see_a_point(frames):
    """A point behind camera 0 projects onto its principal point: a score-1 candidate there
    must not count, nor must view 0 count in the mean's denominator."""
    frame = frames[0]
    cams = frame.cameras
    axis = cams.R[0, 2]  # camera 0's optical axis in world coordinates
    point = cams.center[0] - 1500.0 * axis  # 1.5 m behind camera 0
    pixels, depth = project(point[None], cams, return_depth=True)
    size = cams.image_size.to(pixels.dtype)
    seen = (depth[:, 0] > 0) & ((pixels[:, 0] >= 0) & (pixels[:, 0] < size - 1)).all(-1)
    assert depth[0, 0] < 0 and not seen[0]
    others = torch.nonzero(seen).flatten()
    assert others.numel() >= 2, "the test needs a point behind camera 0 seen by other views"
    # Joint 0: a score-1 decoy at camera 0's (meaningless) pixel, 0.6 at the point in one
    # view that sees it. Joint 1: 0.4 at the point in every view that sees it.
    first = int(others[0])
    rows = [(pixels[0, 0], 1.0, 0, 0), (pixels[first, 0], 0.6, first, 0)]
    rows += [(pixels[v, 0], 0.4, int(v), 1) for v in others]
    evidence = Evidence2D(
        keypoints=torch.stack([torch.cat([p, torch.tensor([s])]) for p, s, _, _ in rows]),
        keypoint_view=torch.tensor([r[2] for r in rows]),
        keypoint_joint=torch.tensor([r[3] for r in rows]),
        centres=torch.zeros(0, 3),
        centre_view=torch.zeros(0, dtype=torch.long),
        num_views=frame.num_views,
        joints="canonical15",
    )
    probe = replace(frame, evidence=evidence)
    far = torch.tensor([0.0, 0.0, -50000.0])  # below the floor: no view sees it
    fused, views = fused_evidence(probe, torch.stack([point, far]))
    assert fused.shape == (2, 15) and views.tolist() == [others.numel(), 0]
    # The features' float32 exponents keep them to ~1e-4 of their value.
    tol = {"rtol": 2e-4, "atol": 1e-6}
    torch.testing.assert_close(fused[0, 0], torch.tensor(0.6 / others.numel()), **tol)
    torch.testing.assert_close(fused[0, 1], torch.tensor(0.4), **tol)  # a mean, not zero-averaged
    assert fused[0, 2:].abs().max() < 1e-6 and fused[1].abs().max() == 0


def test_input_volume_voxel_order(frames):
    """Voxel ``[x, y, z]`` of a cube holds the fused evidence at ``centre - size / 2 + index *
    size / (bins - 1)`` on each axis."""
    model = VolumetricPoseModule(bins=16, cube_size=[2000.0, 1600.0, 1200.0],
                                 visibility_channel=True)  # fmt: skip
    frame = frames[1]
    centres = _roots(frame)
    volumes = model.volumes(frame, centres)  # [P, 16, D, D, D]
    assert volumes.shape == (frame.num_people, 16, 16, 16, 16)
    assert volumes.dtype == torch.float32 and 0 <= volumes.min() and volumes.max() <= 1
    assert volumes[:, :15].amax() > 0.3  # the people's joints are in their cubes
    size = torch.tensor([2000.0, 1600.0, 1200.0])
    for person, index in [(0, (3, 7, 12)), (1, (12, 0, 5)), (1, (8, 9, 10)), (0, (15, 15, 0))]:
        point = centres[person] - size / 2 + torch.tensor(index) * size / 15
        expected, views = fused_evidence(frame, point[None])
        voxel = volumes[(person, slice(None), *index)]
        # Float32 exponents: a pixel's last bit moves a feature by up to ~1e-4 of its value.
        torch.testing.assert_close(voxel[:15], expected[0], rtol=1e-3, atol=1e-5)
        torch.testing.assert_close(voxel[15], views[0].float() / frame.num_views)
    # Not every voxel is seen by every view (the fraction is informative in this rig).
    assert volumes[:, 15].min() < volumes[:, 15].max()
    volumes = volumes[:, :15]
    # Somewhere near the joints the volume holds most of the evidence at the joints themselves.
    at_joints = evidence_at_points(frame, frame.poses.reshape(-1, 3)).view(-1, 15, 15)
    own = torch.diagonal(at_joints, dim1=1, dim2=2)  # [P, 15]
    assert (volumes.flatten(2).amax(-1) > 0.5 * own).float().mean() > 0.9


def test_training_cubes_are_jittered_and_validation_cubes_reproducible(frames):
    exact = VolumetricPoseModule(centre_jitter=0.0, **TINY)
    batch = exact.frames_to_batch(frames, training=True)
    people = sum(f.num_people for f in frames)
    assert batch["volumes"].shape == (people, 15, 8, 8, 8)
    roots = torch.cat([_roots(f) for f in frames])
    torch.testing.assert_close(batch["centres"], roots)
    torch.testing.assert_close(batch["target"], torch.cat([f.poses for f in frames]))
    jittered = VolumetricPoseModule(centre_jitter=100.0, **TINY)
    a = jittered.frames_to_batch(frames, training=False)
    b = jittered.frames_to_batch(frames, training=False)
    assert torch.equal(a["centres"], b["centres"]) and torch.equal(a["volumes"], b["volumes"])
    offset = (a["centres"] - roots).abs()
    assert 5.0 < offset.mean() < 300.0
    train = jittered.frames_to_batch(frames, training=True)
    assert not torch.equal(train["centres"], a["centres"])


def test_rejects_bad_settings():
    with pytest.raises(ValueError, match="multiple of 4"):
        VolumetricPoseModule(bins=10, net={"widths": (8, 16, 32)})
    with pytest.raises(ValueError, match="cube_size"):
        VolumetricPoseModule(cube_size=[2000.0, 0.0, 2000.0])
    with pytest.raises(ValueError, match="norm"):
        VolumetricPoseModule(net={"norm": "layer"})
    with pytest.raises(ValueError, match="centre_jitter"):
        VolumetricPoseModule(centre_jitter=-1.0)


def test_overfits_a_small_batch(frames):
    torch.manual_seed(0)
    model = VolumetricPoseModule(**TINY)
    batch = model.frames_to_batch(frames, training=False)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(80):
        predicted = model(batch["volumes"], batch["centres"])
        loss = (predicted - batch["target"]).abs().mean()
        losses.append(loss.item())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert losses[-1] < 0.1 * losses[0], (losses[0], losses[-1])
    model.eval()
    with torch.no_grad():
        mpjpe = (model(batch["volumes"], batch["centres"]) - batch["target"]).norm(dim=-1)
    # Measured: ~500 mm untrained (the cube's centre), ~25 mm after 80 steps.
    assert mpjpe.mean() < 60.0, mpjpe.mean()


def test_estimate_interface(frames):
    torch.manual_seed(0)
    model = VolumetricPoseModule(**TINY)
    model.train()
    frame = frames[1]
    out = model.estimate(frame, _roots(frame))
    assert isinstance(out, InitialPoses) and model.training  # the mode is restored
    p = frame.num_people
    assert out.poses.shape == (p, 15, 3) and out.confidence.shape == (p, 15)
    assert out.poses.dtype == frame.cameras.dtype and torch.isfinite(out.poses).all()
    assert ((0 <= out.confidence) & (out.confidence <= 1)).all()
    # The confidence is joint j's own fused channel at the predicted joint j.
    fused = evidence_at_points(frame, out.poses.reshape(-1, 3)).view(p, 15, 15)
    torch.testing.assert_close(out.confidence, torch.diagonal(fused, dim1=1, dim2=2))
    # Cubes are independent: one person alone, or in chunks of one, gives the same pose.
    torch.testing.assert_close(model.estimate(frame, _roots(frame)[1:]).poses, out.poses[1:])
    torch.testing.assert_close(model.estimate(frame, _roots(frame), chunk=1).poses, out.poses)
    empty = model.estimate(frame, torch.zeros(0, 3))
    assert empty.poses.shape == (0, 15, 3) and empty.confidence.shape == (0, 15)


def test_fast_dev_run_and_checkpoint_round_trip(tmp_path, frames):
    torch.manual_seed(0)
    model = VolumetricPoseModule(cube_size=1800.0, **TINY)
    assert model.hparams.cube_size == [1800.0] * 3 and model.hparams.net["widths"] == [8, 16]
    trainer = L.Trainer(
        fast_dev_run=True, accelerator="cpu", logger=False, enable_checkpointing=False,
        enable_progress_bar=False, enable_model_summary=False, default_root_dir=tmp_path,
    )  # fmt: skip
    trainer.fit(model, datamodule=_datamodule(n=2))
    metrics = trainer.callback_metrics
    assert torch.isfinite(metrics["train/loss"]) and torch.isfinite(metrics["val/mpjpe_mm"])
    assert "val/loss" in metrics
    path = tmp_path / "volumetric.ckpt"
    trainer.save_checkpoint(path)
    again = VolumetricPoseModule.load_from_checkpoint(path)
    assert again.hparams == model.hparams
    frame = frames[2]
    first, second = model.estimate(frame, _roots(frame)), again.estimate(frame, _roots(frame))
    assert torch.equal(first.poses, second.poses)
    assert torch.equal(first.confidence, second.confidence)


def test_config_instantiates():
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF / "model"), version_base="1.3"):
        cfg = compose(config_name="volumetric")
    model = instantiate(cfg)
    assert isinstance(model, VolumetricPoseModule)
    assert model.hparams.bins == 16 and model.hparams.cube_size == [2000.0] * 3
    assert type(model.hparams.net["widths"]) is list
    optimizer = model.configure_optimizers()
    assert isinstance(optimizer, torch.optim.Adam)
    assert optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
