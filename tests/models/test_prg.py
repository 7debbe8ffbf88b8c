"""PRG: graph inputs, masking, view invariance, the template fill, training by overfitting,
Lightning runs, checkpoints, inference with any number of views, and the estimator registry."""

from __future__ import annotations

import lightning as L
import pytest
import torch

from mvgnn.data.datamodules import SyntheticDataModule
from mvgnn.data.graphs import count
from mvgnn.models.estimators import GroundTruthPoseEstimator, build_estimator
from mvgnn.models.initial_pose import InitialPoses, TriangulationPoseEstimator
from mvgnn.models.prg import (
    PRGModule,
    fill_missing_joints,
    joint_height_template,
    limb_length_template,
)
from mvgnn.models.prg.graphs import _false_centres
from mvgnn.skeletons import get_skeleton, mid_hip

SMALL = dict(descriptor_radii_px=(16.0,), descriptor_directions=4,
             net={"hidden_channels": 32, "visual_embed": 32, "head_hidden": 32})  # fmt: skip


def _datamodule(n: int = 4, batch_size: int = 2) -> SyntheticDataModule:
    return SyntheticDataModule(
        "shelf", noise="generic", sampler={"max_people": 3}, train_size=n, val_size=2,
        test_size=2, batch_size=batch_size,
    )  # fmt: skip


@pytest.fixture(scope="module")
def frames():
    dataset = _datamodule().dataset("train")
    return [dataset.frame(i) for i in range(3)]


def _net_inputs(model, batch, **replace):
    fields = dict(
        x=batch.x, joint_type=batch.joint_type, xyz=batch.xyz, mask=batch.mask,
        edge_index=batch.edge_index, edge_attr=batch.edge_attr, pool_index=batch.pool_index,
        skeleton_edge_index=batch.skeleton_edge_index, num_pooled=count(batch.num_pooled),
        prior=batch.prior, camera=batch.camera,
    )  # fmt: skip
    fields.update(replace)
    return fields


def _randomise_heads(model):
    # The offset head starts at zero (keep the initial pose); tests of what the network
    # sees need it to say something.
    torch.nn.init.normal_(model.net.offset_head[-1].weight, std=0.5)


def test_batch_fields_and_targets(frames):
    model = PRGModule(false_proposals=2, **SMALL)
    batch = model.training_batch(frames)
    num_joints, num_views = 15, frames[0].num_views
    people = sum(f.num_people for f in frames)
    assert batch.num_graphs == len(frames)  # a graph per frame, its people disjoint in it
    num_people = count(batch.num_poses)
    assert num_people == people + int((~batch.is_person).sum())
    assert int(batch.is_person.sum()) == people and (~batch.is_person).sum() >= 1
    assert batch.num_nodes == num_people * num_views * num_joints
    assert batch.x.shape == (batch.num_nodes, 16 * 5)
    assert batch.prior.shape == (batch.num_nodes, 2) and batch.camera.shape == (batch.num_nodes, 7)
    assert count(batch.num_pooled) == num_people * num_joints
    assert int(batch.pool_index.max()) == count(batch.num_pooled) - 1
    assert batch.pose_index.unique().tolist() == list(range(num_people))
    # The target is the ground truth minus the initial pose, for the true people only.
    truth = torch.cat([f.poses for f in frames])
    start = batch.initial.view(-1, num_joints, 3)[batch.is_person]
    target = batch.target.view(-1, num_joints, 3)[batch.is_person]
    torch.testing.assert_close(start + target, truth.to(start), rtol=0, atol=1e-3)
    assert not batch.target_valid.view(-1, num_joints)[~batch.is_person].any()


def test_false_proposals_keep_away_from_everyone(frames):
    frame = frames[2]
    roots = mid_hip(frame.poses, frame.pose_joints).double()
    generator = torch.Generator().manual_seed(0)
    false = _false_centres(frame, roots, 6, generator)
    assert false.shape == (6, 3)
    assert torch.cdist(false, roots).min() >= 1000.0
    half = frame.space_size.double() / 2
    assert ((false[:, :2] - frame.space_center[:2]).abs() <= half[:2]).all()
    assert _false_centres(frame, roots, 0, generator).shape == (0, 3)


def test_missing_joints_start_at_a_neighbour_or_the_template():
    skeleton = get_skeleton("canonical15")
    template = joint_height_template()
    head, neck = skeleton.index("head_centre"), skeleton.index("shoulder_centre")
    ankle = skeleton.index("left_ankle")
    assert template[head] > 400 and template[ankle] < -700  # mm above / below the root
    poses = torch.arange(3 * 15 * 3, dtype=torch.float64).view(3, 15, 3)
    poses[0, head] = float("nan")
    poses[2] = float("nan")  # nothing found of this one
    centres = torch.tensor([[100.0, 200.0, 900.0], [0, 0, 0], [50, 60, 1000]]).double()
    filled, missing = fill_missing_joints(poses, centres, template)
    assert missing[0].sum() == 1 and missing[0, head] and missing[2].all()
    torch.testing.assert_close(filled[0, head], poses[0, neck])  # its one neighbour
    torch.testing.assert_close(filled[1], poses[1])
    expected = centres[2].expand(15, 3).clone()
    expected[:, 2] += template
    torch.testing.assert_close(filled[2], expected)


def test_missing_joints_that_one_view_sees_go_on_its_ray():
    skeleton = get_skeleton("canonical15")
    template, lengths = joint_height_template(), limb_length_template()
    elbow, wrist = skeleton.index("left_elbow"), skeleton.index("left_wrist")
    shoulder = skeleton.index("left_shoulder")
    truth = torch.tensor(
        [[0, 0, 1450], [0, 0, 1640], [0, 0, 950], [0, 180, 1420], [0, 330, 1180],
         [150, 330, 1180], [0, 100, 950], [0, 110, 510], [0, 110, 80], [0, -180, 1420],
         [0, -200, 1130], [0, -210, 860], [0, -100, 950], [0, -110, 510], [0, -110, 80]],
        dtype=torch.float64,
    )  # fmt: skip
    # A forearm held forward, the limbs of the bank's mean lengths: of the two points of each
    # ray a limb's length from the neighbour, the true one is nearer the mean joint height.
    for a, b in ((shoulder, elbow), (elbow, wrist)):
        limb = skeleton.limbs.index((a, b))
        truth[b] = truth[a] + (truth[b] - truth[a]) * lengths[limb] / (truth[b] - truth[a]).norm()
    camera = torch.tensor([3000.0, 400.0, 2500.0], dtype=torch.float64)
    rays = torch.full((1, 15, 2, 3), float("nan"), dtype=torch.float64)
    for j in (elbow, wrist):  # elbow and wrist each seen by one view only
        rays[0, j, 0] = camera
        rays[0, j, 1] = (truth[j] - camera) / (truth[j] - camera).norm()
    poses = truth[None].clone()
    poses[0, [elbow, wrist]] = float("nan")
    centres = truth[None, 2]
    filled, missing = fill_missing_joints(poses, centres, template, rays=rays, limb_lengths=lengths)
    assert missing[0].tolist() == [j in (elbow, wrist) for j in range(15)]
    # The elbow from its shoulder, then the wrist from that elbow.
    torch.testing.assert_close(filled[0], truth, atol=1e-6, rtol=0)
    # Without rays, the neighbour rule as before.
    plain, _ = fill_missing_joints(poses, centres, template)
    torch.testing.assert_close(plain[0, wrist], truth[shoulder])


def test_masked_nodes_change_nothing(frames):
    torch.manual_seed(0)
    model = PRGModule(**SMALL).eval()
    _randomise_heads(model)
    # A person near the edge of the space, so that some joints leave some views.
    frame = frames[0]
    batch = model.training_batch([frame], validation=True)
    batch.mask[::7] = False  # whatever the geometry, some masked nodes
    base = model.net(**_net_inputs(model, batch))
    noisy = {k: getattr(batch, k).clone() for k in ("x", "xyz", "prior", "camera")}
    for t in noisy.values():
        t[~batch.mask] += 100.0 * torch.randn_like(t[~batch.mask])
    again = model.net(**_net_inputs(model, batch, **noisy))
    torch.testing.assert_close(again[0], base[0])
    torch.testing.assert_close(again[1], base[1])
    seen = {k: getattr(batch, k).clone() for k in ("x",)}
    seen["x"][batch.mask] += torch.randn_like(seen["x"][batch.mask])
    moved = model.net(**_net_inputs(model, batch, **seen))
    assert (moved[0] - base[0]).abs().max() > 1e-4


def test_view_order_invariance_and_another_view_count(frames):
    torch.manual_seed(1)
    model = PRGModule(**SMALL).eval()
    _randomise_heads(model)
    frame = frames[1]
    centres = mid_hip(frame.poses, frame.pose_joints).double()
    initial = GroundTruthPoseEstimator()(frame, centres + 30.0)
    initial = InitialPoses(initial.poses + 20.0, initial.confidence)
    base = model.refine(frame, centres, initial)
    perm = [3, 0, 4, 2, 1]
    permuted = model.refine(frame.subset_views(perm), centres, initial)
    torch.testing.assert_close(permuted.poses, base.poses)
    torch.testing.assert_close(permuted.joint_confidence, base.joint_confidence)
    # Trained on 5 views, it runs on 3 as it is.
    three = model.refine(frame.subset_views([0, 2, 4]), centres, initial)
    assert three.poses.shape == base.poses.shape and three.poses.isfinite().all()
    assert (three.poses - base.poses).abs().max() > 1e-6


def test_overfits_a_small_batch(frames):
    torch.manual_seed(0)
    model = PRGModule(false_proposals=1, pose_jitter=40.0, **SMALL)
    batch = model.training_batch(frames)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = model.losses(batch)
    for _ in range(150):
        out = model.losses(batch)
        optimizer.zero_grad()
        out["loss"].backward()
        optimizer.step()
    last = model.losses(batch)
    assert first["mpjpe_after"] == pytest.approx(first["mpjpe_before"].item())  # zero start
    assert last["mpjpe_after"] < 0.3 * last["mpjpe_before"], (last["mpjpe_before"],
                                                              last["mpjpe_after"])  # fmt: skip
    assert last["confidence_bce"] < first["confidence_bce"]


def test_fast_dev_run_checkpoint_round_trip_and_refine(tmp_path, frames):
    model = PRGModule(false_proposals=1, person_threshold=0.0, **SMALL)
    trainer = L.Trainer(
        fast_dev_run=True, accelerator="cpu", logger=False, enable_progress_bar=False,
        enable_model_summary=False, default_root_dir=tmp_path,
    )  # fmt: skip
    trainer.fit(model, datamodule=_datamodule(n=2))
    metrics = trainer.callback_metrics
    assert torch.isfinite(metrics["train/loss"]) and "val/mpjpe_after_mm" in metrics
    path = tmp_path / "prg.ckpt"
    trainer.save_checkpoint(path)
    again = PRGModule.load_from_checkpoint(path)
    assert again.hparams == model.hparams
    assert isinstance(again.estimator, TriangulationPoseEstimator)
    frame = frames[0]
    centres = mid_hip(frame.poses, frame.pose_joints)
    model.eval()
    ours, theirs = model.refine(frame, centres), again.refine(frame, centres)
    torch.testing.assert_close(theirs.poses, ours.poses)
    assert ours.poses.shape == (frame.num_people, 15, 3)
    assert ((ours.person_confidence >= 0) & (ours.person_confidence <= 1)).all()
    none = model.refine(frame, torch.zeros(0, 3))
    assert none.poses.shape == (0, 15, 3)
    strict = PRGModule(person_threshold=1.01, **SMALL)
    assert strict.refine(frame, centres).poses.shape[0] == 0  # nobody is that sure


def test_estimator_registry_and_bad_settings(frames):
    frame = frames[0]
    truth = mid_hip(frame.poses, frame.pose_joints)
    oracle = build_estimator("ground_truth")(frame, truth + 10.0)
    torch.testing.assert_close(oracle.poses, frame.poses.to(oracle.poses))
    assert isinstance(build_estimator({"name": "triangulation", "threshold_px": 15}),
                      TriangulationPoseEstimator)  # fmt: skip
    with pytest.raises(ValueError, match="not one of"):
        build_estimator({"name": "magic"})
    with pytest.raises(ValueError, match="needs a checkpoint"):
        build_estimator({"name": "volumetric"})
    with pytest.raises(ValueError, match="centre_jitter"):
        PRGModule(centre_jitter=-1.0)
    with pytest.raises(ValueError, match="offset_scale"):
        PRGModule(offset_scale=0.0)
    model = PRGModule(**SMALL)
    wrong = InitialPoses(torch.zeros(5, 15, 3), torch.ones(5, 15))
    with pytest.raises(ValueError, match="5 initial poses for"):
        model.refine(frame, truth, wrong)


def test_initial_confidence_keeps_a_start_the_network_rates_better(frames):
    """With ``initial_confidence`` the network also rates each start; trained on starts of
    which half are exact (the ground truth) and half displaced by 60 mm, it learns to tell
    them apart; ``refine`` keeps a start exactly where it is rated above its refinement."""
    from torch_geometric.data import Batch

    torch.manual_seed(0)
    net = {**SMALL["net"], "initial_confidence": True}
    model = PRGModule(false_proposals=0, pose_jitter=60.0, **{**SMALL, "net": net},
                      initial_estimator={"name": "ground_truth"})  # fmt: skip
    displaced = model.training_batch(frames)
    model.hparams.pose_jitter = 0.0
    exact = model.training_batch(frames)
    batch = Batch.from_data_list(displaced.to_data_list() + exact.to_data_list())
    offsets, logits = model(batch)
    assert logits.shape == (offsets.shape[0], 2)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(200):
        out = model.losses(batch)
        optimizer.zero_grad()
        out["loss"].backward()
        optimizer.step()
    # The head rates exact starts above displaced ones.
    rated = torch.sigmoid(model(batch)[1][:, 1]).detach()
    half = displaced.target.shape[0]
    assert rated[half:].mean() > rated[:half].mean() + 0.3, (
        rated[half:].mean(),
        rated[:half].mean(),
    )
    # refine keeps a start wherever it is rated above its refinement, and only there.
    frame = frames[0]
    centres = mid_hip(frame.poses, frame.pose_joints)
    off = InitialPoses(frame.poses + 60.0, torch.ones(frame.poses.shape[:2]))
    model.eval()
    _randomise_heads(model)
    head = model.net.initial_head[-1]
    for bias, kept in ((20.0, True), (-20.0, False)):
        torch.nn.init.constant_(head.bias, bias)
        refined = model.refine(frame, centres, off, drop_unsure=False)
        unmoved = (refined.poses == refined.initial).all(-1)
        assert bool(unmoved.all()) if kept else not bool(unmoved.any()), (bias, unmoved)
    plain = PRGModule(**SMALL)
    assert plain.net.initial_head is None and plain(batch)[1].dim() == 1


def test_ray_fill_starts_single_view_joints_on_their_ray(frames):
    """``ray_fill``: PRG's start (training and inference graphs) takes the estimator's rays,
    so a joint one view sees starts on that view's ray, not at its neighbour."""
    frame = frames[0]
    truth = frame.poses.double()
    centres = mid_hip(truth, frame.pose_joints)
    elbow = get_skeleton("canonical15").index("left_elbow")
    poses = truth.clone()
    poses[:, elbow] = float("nan")
    camera = frame.cameras.center[0].double()
    rays = torch.full((*truth.shape[:2], 2, 3), float("nan"), dtype=torch.float64)
    rays[:, elbow, 0] = camera
    rays[:, elbow, 1] = torch.nn.functional.normalize(truth[:, elbow] - camera, dim=-1)
    initial = InitialPoses(poses, torch.ones(truth.shape[:2]), rays)
    on_ray = PRGModule(ray_fill=True, **SMALL)._graphs(frame, initial, centres)
    plain = PRGModule(**SMALL)._graphs(frame, initial, centres)
    start = on_ray.initial.view(-1, 15, 3)[:, elbow]
    # On the ray: the start's offset from the camera is along the ray's direction.
    along = ((start - camera) * rays[:, elbow, 1]).sum(-1, keepdim=True) * rays[:, elbow, 1]
    torch.testing.assert_close((start - camera).double(), along, atol=1e-2, rtol=0)  # float32
    assert not torch.allclose(start, plain.initial.view(-1, 15, 3)[:, elbow])
    assert torch.equal(on_ray.prior, plain.prior)  # still flagged missing
