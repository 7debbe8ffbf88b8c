"""The learning-free heatmap-fusion estimator of initial poses."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise import synthesize_evidence
from mvgnn.geometry import Camera, project
from mvgnn.models.heatmap_fusion import HeatmapFusionPoseEstimator, tree_stages
from tests.data.test_noise import EXACT
from tests.models.test_mmg import _frames

LEFT_SHOULDER, LEFT_ELBOW, LEFT_WRIST = 3, 4, 5
RIGHT_ELBOW, RIGHT_WRIST = 10, 11


def _with_poses(frame, poses):
    """The frame with these canonical15 poses ``[P, 15, 3]`` and their exact evidence."""
    poses = torch.as_tensor(poses, dtype=torch.float32)
    evidence = synthesize_evidence(poses, frame.cameras, EXACT, np.random.default_rng(0))
    return replace(frame, poses=poses, person_ids=torch.arange(poses.shape[0]), evidence=evidence)


def _seen(frame, views: int = 2):
    """``[P, J]``: joints inside at least ``views`` images (in front of the camera)."""
    pixels, depth = project(frame.poses.double().reshape(-1, 3), frame.cameras, return_depth=True)
    size = frame.cameras.image_size.to(pixels.dtype)[:, None]
    inside = (depth > 0) & (pixels >= 0).all(-1) & (pixels <= size - 1).all(-1)
    return (inside.sum(0) >= views).view(frame.num_people, -1)


@pytest.fixture(scope="module")
def separated():
    """Synthetic Shelf-rig scenes of people at least 1.8 m apart, with exact evidence."""
    frames = _frames(
        "shelf", 3, seed=31, min_distance=1800.0, near_probability=0.0, near_distance=2000.0
    )
    return [_with_poses(f, f.poses) for f in frames]


def test_tree_stages_cover_every_joint_once_parents_first():
    stages = tree_stages("canonical15")
    assert stages[0] == ((2,), (-1,))  # the hip centre is the root
    seen = []
    for joints, parents in stages:
        assert all(p in seen for p in parents if p >= 0)
        seen += list(joints)
    assert sorted(seen) == list(range(15))


def test_exact_evidence_recovers_the_joints_within_a_few_mm(separated):
    # Without the prior (reach_weight=0) the optimum is the evidence's own: exact where
    # three views fix the point. (Two far views at a narrow angle fix it poorly.)
    estimator = HeatmapFusionPoseEstimator(reach_weight=0.0)
    checked = 0
    for frame in separated:
        out = estimator(frame, frame.poses[:, 2])
        assert out.poses.shape == frame.poses.shape
        assert out.confidence.shape == frame.poses.shape[:2]
        error = (out.poses - frame.poses).norm(dim=-1)
        three = _seen(frame, 3)
        assert (error[three] < 3.0).all(), error[three].max()
        checked += int(three.sum())
    assert checked > 50


def test_the_default_prior_biases_little_and_nan_marks_unseen_joints(separated):
    estimator = HeatmapFusionPoseEstimator()
    for frame in separated:
        out = estimator(frame, frame.poses[:, 2])
        error = (out.poses - frame.poses).norm(dim=-1)
        three, some = _seen(frame, 3), _seen(frame, 1)
        # The prior pulls an optimum towards its parent where the views leave it loose.
        assert error[three].median() < 5.0, error[three].median()
        # NaN exactly where no view sees the joint; one view gives a guess on its ray, with
        # at most that view's support as confidence.
        assert torch.isfinite(out.poses[some]).all() and torch.isnan(out.poses[~some]).all()
        assert (out.confidence[some] > 0).all() and (out.confidence[~some] == 0).all()
        assert (out.confidence <= 1).all()
        lone = some & ~_seen(frame, 2)
        assert (out.confidence[lone] <= 1 / frame.num_views + 1e-6).all()


def test_soft_argmax_and_the_centre_cube_recover_the_joints_too(separated):
    frame = separated[0]
    three = _seen(frame, 3)
    for estimator in (
        HeatmapFusionPoseEstimator(reach_weight=0.0, final="soft_argmax"),
        HeatmapFusionPoseEstimator(reach_weight=0.0, search="centre", assignment="nearest"),
    ):
        error = (estimator(frame, frame.poses[:, 2]).poses - frame.poses).norm(dim=-1)
        assert (error[three] < 3.0).all(), error[three].max()


def _side_by_side(frame, gap_mm: float):
    """Two copies of the frame's first pose, the second ``gap_mm`` along x from the first."""
    pose = frame.poses[0].clone()
    pose[:, :2] -= pose[2, :2].clone()  # root at the origin of the floor plane
    shift = torch.tensor([gap_mm, 0.0, 0.0])
    return torch.stack([pose - shift / 2, pose + shift / 2])


def test_a_person_whose_arm_is_undetected_does_not_take_the_neighbours_arm(separated):
    # Two people 700 mm apart; the right elbow and wrist of person 1 are detected nowhere.
    # Their heatmaps then peak only at person 0's right arm, 700 mm from person 1's own.
    frame = separated[0]
    poses = _side_by_side(frame, 700.0)
    frame = _with_poses(frame, poses)
    ev = frame.evidence
    hidden = (ev.keypoint_person == 1) & (
        (ev.keypoint_joint == RIGHT_ELBOW) | (ev.keypoint_joint == RIGHT_WRIST)
    )
    keep = ~hidden
    evidence = Evidence2D(
        ev.keypoints[keep], ev.keypoint_view[keep], ev.keypoint_joint[keep], ev.centres,
        ev.centre_view, ev.num_views, ev.joints, keypoint_person=ev.keypoint_person[keep],
        centre_person=ev.centre_person,
    )  # fmt: skip
    frame = replace(frame, evidence=evidence)
    arm = [RIGHT_ELBOW, RIGHT_WRIST]
    shared = HeatmapFusionPoseEstimator(assignment="none")(frame, poses[:, 2]).poses
    # Without exclusivity person 1 takes person 0's arm (the case is hard).
    assert ((shared[1, arm] - poses[0, arm]).norm(dim=-1) < 50.0).all()
    for assignment in ("claim", "nearest"):
        out = HeatmapFusionPoseEstimator(assignment=assignment)(frame, poses[:, 2])
        assert torch.isnan(out.poses[1, arm]).all(), assignment
        assert (out.confidence[1, arm] == 0).all()
        assert ((out.poses[0, arm] - poses[0, arm]).norm(dim=-1) < 5.0).all()


def test_an_arm_stretched_towards_a_neighbour_stays_its_owners(separated):
    # Person 0 points its left arm horizontally at person 1, 800 mm away: its elbow and
    # wrist then lie nearer person 1's centre than its own, so a candidate given to the
    # nearest centre goes to person 1; claiming (or a pass by the estimated skeleton)
    # gives it back.
    frame = separated[0]
    poses = _side_by_side(frame, 800.0)
    left = poses[0, LEFT_SHOULDER]
    towards = torch.tensor([1.0, 0.0, 0.0])
    poses[0, LEFT_ELBOW] = left + 300.0 * towards
    poses[0, LEFT_WRIST] = left + 570.0 * towards
    frame = _with_poses(frame, poses)
    arm = [LEFT_ELBOW, LEFT_WRIST]
    centres = poses[:, 2]
    distance = (poses[0, arm, None, :2] - centres[None, :, :2]).norm(dim=-1)
    assert (distance[:, 1] < distance[:, 0]).all()  # the arm lies nearer person 1's centre
    seen = _seen(frame)
    assert seen[:, arm].all()
    by_centre = HeatmapFusionPoseEstimator(assignment="nearest")(frame, centres).poses
    error = (by_centre[0, arm] - poses[0, arm]).norm(dim=-1)
    assert not (error < 50.0).all()  # the nearest centre alone gives the arm away
    for estimator in (
        HeatmapFusionPoseEstimator(),
        HeatmapFusionPoseEstimator(assignment="nearest", reassign_passes=1),
    ):
        out = estimator(frame, centres).poses
        error = (out[0, arm] - poses[0, arm]).norm(dim=-1)
        assert (error < 10.0).all(), (estimator.assignment, error)
        # Person 1's arms stay its own.
        others = (out[1] - poses[1]).norm(dim=-1)
        assert (others[seen[1]] < 30.0).all(), (estimator.assignment, others)


def _turned_away(camera: Camera) -> Camera:
    """The camera rotated by 180 degrees about its own y axis, in place: what it saw now
    lies behind it, and projects (mirrored) into the image still."""
    flip = torch.diag(torch.tensor([-1.0, 1.0, -1.0], dtype=camera.R.dtype))
    return replace(camera, R=flip @ camera.R, t=flip @ camera.t)


def test_views_that_do_not_see_a_point_are_ignored(separated):
    frame = separated[0]
    estimator = HeatmapFusionPoseEstimator()
    centres = frame.poses[:, 2]
    ev = frame.evidence
    others = ev.keypoint_view != 0
    without = replace(
        frame,
        evidence=Evidence2D(
            ev.keypoints[others], ev.keypoint_view[others], ev.keypoint_joint[others],
            ev.centres, ev.centre_view, ev.num_views, ev.joints,
        ),
    )  # fmt: skip
    # View 0 turned away, with candidates where the people behind it project (mirrored):
    # counted, they would agree exactly with the other views. (Neither the assignment nor
    # the fusion counts them: both check the depth.)
    cameras = Camera(
        K=frame.cameras.K, R=frame.cameras.R.clone(), t=frame.cameras.t.clone(),
        dist=frame.cameras.dist, image_size=frame.cameras.image_size,
    )  # fmt: skip
    cameras.R[0], cameras.t[0] = _turned_away(cameras[0]).R, _turned_away(cameras[0]).t
    pixels, depth = project(frame.poses.reshape(-1, 3), cameras[0], return_depth=True)
    assert (depth < 0).all()
    joint = torch.arange(15).repeat(frame.num_people)
    behind = torch.cat([torch.as_tensor(pixels), torch.ones(joint.shape[0], 1)], dim=1)
    evidence = Evidence2D(
        torch.cat([without.evidence.keypoints, behind]),
        torch.cat([without.evidence.keypoint_view, torch.zeros_like(joint)]),
        torch.cat([without.evidence.keypoint_joint, joint]),
        ev.centres, ev.centre_view, ev.num_views, ev.joints,
    )  # fmt: skip
    turned = replace(frame, cameras=cameras, evidence=evidence)
    reference = estimator(replace(without, cameras=cameras), centres)
    out = estimator(turned, centres)
    torch.testing.assert_close(out.poses, reference.poses, equal_nan=True)
    torch.testing.assert_close(out.confidence, reference.confidence)
    assert (out.confidence <= (frame.num_views - 1) / frame.num_views + 1e-6).all()


def test_views_whose_image_a_point_falls_outside_are_ignored(separated):
    # View 0 cropped to a corner: the people fall outside its image, though its candidates
    # (now outside too) still lie exactly where they project.
    frame = separated[0]
    estimator = HeatmapFusionPoseEstimator()
    ev = frame.evidence
    size = frame.cameras.image_size.clone()
    size[0] = torch.tensor([8, 8])
    cameras = replace(frame.cameras, image_size=size)
    pixels = project(frame.poses.reshape(-1, 3), frame.cameras[0])
    assert ((pixels > 8).any(-1)).all()
    others = ev.keypoint_view != 0
    without = Evidence2D(
        ev.keypoints[others], ev.keypoint_view[others], ev.keypoint_joint[others], ev.centres,
        ev.centre_view, ev.num_views, ev.joints,
    )  # fmt: skip
    assert (~others).sum() > 10
    reference = estimator(replace(frame, cameras=cameras, evidence=without), frame.poses[:, 2])
    out = estimator(replace(frame, cameras=cameras), frame.poses[:, 2])
    torch.testing.assert_close(out.poses, reference.poses, equal_nan=True)
    torch.testing.assert_close(out.confidence, reference.confidence)


def test_no_evidence_gives_nan_and_zero_confidence(separated):
    frame = separated[0]
    estimator = HeatmapFusionPoseEstimator()
    none = estimator(frame, torch.zeros(0, 3))
    assert none.poses.shape == (0, 15, 3) and none.confidence.shape == (0, 15)
    empty = replace(
        frame,
        evidence=Evidence2D(
            torch.zeros(0, 3), torch.zeros(0, dtype=torch.long), torch.zeros(0, dtype=torch.long),
            torch.zeros(0, 3), torch.zeros(0, dtype=torch.long), frame.num_views, "canonical15",
        ),
    )  # fmt: skip
    out = estimator(empty, frame.poses[:, 2])
    assert out.poses.shape == frame.poses.shape
    assert torch.isnan(out.poses).all() and (out.confidence == 0).all()
    # One view's evidence fixes no depth: not found with min_views=2.
    one_view = frame.subset_views([0])
    strict = HeatmapFusionPoseEstimator(min_views=2)(one_view, frame.poses[:, 2])
    assert torch.isnan(strict.poses).all() and (strict.confidence == 0).all()
    # Nobody's: every candidate beyond radius_mm of the only centre.
    far = estimator(frame, frame.poses[:1, 2] + torch.tensor([0.0, 0.0, 20000.0]))
    assert torch.isnan(far.poses).all() and (far.confidence == 0).all()


@pytest.mark.parametrize("shape", [(3,), (2, 2), (2, 3, 1), (1, 15, 3)])
def test_centres_of_the_wrong_shape_raise(separated, shape):
    with pytest.raises(ValueError, match=r"centres has shape .*expected \[P, 3\]"):
        HeatmapFusionPoseEstimator()(separated[0], torch.zeros(shape))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"shrink": 0.1}, "shrink"),
        ({"points_per_axis": 2}, "points_per_axis"),
        ({"levels": 0}, "levels"),
        ({"sigma_px": 0.0}, "sigma_px"),
        ({"assignment": "skeleton"}, "assignment"),
        ({"share_ratio": 0.5}, "share_ratio"),
        ({"reach_weight": -1.0}, "reach_weight"),
        ({"search": "ball"}, "search"),
        ({"final": "mean"}, "final"),
        ({"min_views": 0}, "min_views"),
        ({"lattice_blur": -1.0}, "lattice_blur"),
    ],
)
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HeatmapFusionPoseEstimator(**kwargs)
