"""The learning-free triangulation estimator of initial poses."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise import synthesize_evidence
from mvgnn.geometry import project
from mvgnn.models.initial_pose import TriangulationPoseEstimator
from tests.data.test_noise import EXACT
from tests.models.test_mmg import _frames


def _exact(frame):
    evidence = synthesize_evidence(frame.poses, frame.cameras, EXACT, np.random.default_rng(0))
    return replace(frame, evidence=evidence)


def _seen_twice(frame, views: int = 2):
    """``[P, J]``: joints inside at least ``views`` images (in front of the camera)."""
    pixels, depth = project(frame.poses.double().reshape(-1, 3), frame.cameras, return_depth=True)
    size = frame.cameras.image_size.to(pixels.dtype)[:, None]
    inside = (depth > 0) & (pixels >= 0).all(-1) & (pixels <= size - 1).all(-1)
    return (inside.sum(0) >= views).view(frame.num_people, -1)


def test_exact_candidates_of_separated_people_are_recovered():
    estimator = TriangulationPoseEstimator()
    for frame in _frames(
        "shelf", 3, seed=21, min_distance=1800.0, near_probability=0.0, near_distance=2000.0
    ):
        frame = _exact(frame)
        out = estimator(frame, frame.poses[:, 2])
        error = (out.poses - frame.poses.double()).norm(dim=-1)
        seen = _seen_twice(frame)
        assert (error[seen] < 1.0).all()
        assert torch.isnan(out.poses[~seen]).all()
        assert (out.confidence[seen] > 0).all() and (out.confidence[~seen] == 0).all()


def test_false_candidates_change_nothing_where_three_views_decide():
    frame = _exact(
        _frames(
            "shelf", 1, seed=22, min_distance=1800.0, near_probability=0.0, near_distance=2000.0
        )[0]
    )
    estimator = TriangulationPoseEstimator()
    clean = estimator(frame, frame.poses[:, 2])
    ev = frame.evidence
    # One false candidate per view and joint, more confident than any true one, 40 px off
    # the first true candidate in a random direction.
    first = torch.stack(
        [ev.keypoints[(ev.keypoint_view == v) & (ev.keypoint_joint == j)][0]
         for v in range(ev.num_views) for j in range(15)
         if ((ev.keypoint_view == v) & (ev.keypoint_joint == j)).any()]
    )  # fmt: skip
    views = torch.tensor(
        [v for v in range(ev.num_views) for j in range(15)
         if ((ev.keypoint_view == v) & (ev.keypoint_joint == j)).any()]
    )  # fmt: skip
    joints = torch.tensor(
        [j for v in range(ev.num_views) for j in range(15)
         if ((ev.keypoint_view == v) & (ev.keypoint_joint == j)).any()]
    )  # fmt: skip
    # Independent directions: the false candidates of two views form no coherent ghost.
    angle = torch.rand(first.shape[0], generator=torch.Generator().manual_seed(0)) * 2 * torch.pi
    false = first.clone()
    false[:, 0] += 40.0 * angle.cos()
    false[:, 1] += 40.0 * angle.sin()
    false[:, 2] = 1.0
    noisy = Evidence2D(
        torch.cat([ev.keypoints, false]), torch.cat([ev.keypoint_view, views]),
        torch.cat([ev.keypoint_joint, joints]), ev.centres, ev.centre_view, ev.num_views,
        ev.joints,
    )  # fmt: skip
    out = estimator(replace(frame, evidence=noisy), frame.poses[:, 2])
    # With two views, a candidate moved along the epipolar line is a consistent (wrong) pair,
    # and the confident false one wins: only a third view can tell. Where three views see
    # the joint, the true candidates win; a false candidate more confident than a weak true
    # one in the same view may still replace it (inliers are weighted by score), which moves
    # the joint by the 40 px seen from one view of three, not to the false candidate's ray.
    decided = _seen_twice(frame, views=3)
    error = (out.poses[decided] - clean.poses[decided]).norm(dim=-1)
    assert decided.sum() > 10
    assert (error < 1e-3).float().mean() > 0.9 and (error < 20.0).all()


def test_no_people_no_candidates_and_too_few_views():
    frame = _frames("shelf", 1, seed=23)[0]
    estimator = TriangulationPoseEstimator()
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
    assert torch.isnan(out.poses).all() and (out.confidence == 0).all()
    one_view = frame.subset_views([0])
    assert torch.isnan(estimator(one_view, frame.poses[:, 2]).poses).all()
