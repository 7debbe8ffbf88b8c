"""The learning-free triangulation estimator of initial poses."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise import synthesize_evidence
from mvgnn.data.synthetic import visible_in_views
from mvgnn.geometry import project, triangulate
from mvgnn.models.initial_pose import TriangulationPoseEstimator, complete_poses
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


# --- parsed 2D people -------------------------------------------------------------------------
def _parsed(frame):
    """Exact evidence whose candidates are grouped into their true 2D people (the parse a
    perfect PAF parser would give): ``keypoint_group`` = the ground-truth person."""
    ev = _exact(frame).evidence
    return replace(
        frame,
        evidence=replace(ev, keypoint_group=ev.keypoint_person, centre_group=ev.centre_person),
    )


def _separated(n: int, seed: int):
    return _frames(
        "shelf", n, seed=seed, min_distance=1800.0, near_probability=0.0, near_distance=2000.0
    )


def test_parsed_people_are_triangulated_from_their_own_2d_people():
    estimator = TriangulationPoseEstimator()
    for frame in _separated(3, 31):
        frame = _parsed(frame)
        (grouped, owner) = estimator._grouped_poses(frame, frame.poses[:, 2].double())
        error = (grouped.poses - frame.poses.double()).norm(dim=-1)
        seen = _seen_twice(frame)
        # The parsed people alone find every joint that two views see, exactly.
        assert (error[seen] < 1.0).all() and torch.isnan(grouped.poses[~seen]).all()
        assert (grouped.confidence[seen] > 0).all() and (grouped.confidence[~seen] == 0).all()
        # Each candidate is owned by its own person (through its 2D person).
        assert torch.equal(owner, frame.evidence.keypoint_person)
        out = estimator(frame, frame.poses[:, 2])
        torch.testing.assert_close(out.poses[seen], grouped.poses[seen])


def test_a_joint_that_one_view_sees_comes_with_that_views_ray():
    estimator = TriangulationPoseEstimator()
    single = 0
    for frame in _separated(3, 33):
        frame = _parsed(frame)
        out = estimator(frame, frame.poses[:, 2])
        seen = visible_in_views(frame.poses.double().reshape(-1, 3), frame.cameras)
        once = (seen.sum(0) == 1).view(frame.num_people, -1)
        found = torch.isfinite(out.poses).all(-1)
        has_ray = torch.isfinite(out.rays).all(-1).all(-1)
        assert torch.equal(has_ray, once) and not (found & has_ray).any()
        # The true joint lies on its ray.
        truth = frame.poses.double()[once]
        origin, direction = out.rays[once][:, 0], out.rays[once][:, 1]
        along = ((truth - origin) * direction).sum(-1, keepdim=True)
        assert ((origin + along * direction - truth).norm(dim=-1) < 0.05).all()  # float32 rays
        single += int(once.sum())
    assert single > 0  # the scenes have such joints


def test_centres_far_off_are_put_back_on_their_people():
    estimator = TriangulationPoseEstimator()
    rng = torch.Generator().manual_seed(1)
    for frame in _separated(2, 32):
        frame = _parsed(frame)
        seen = _seen_twice(frame)
        # Centres 450 mm off in a random horizontal direction: a centre a matcher pulled off
        # with one wrong view in its cluster.
        angle = torch.rand(frame.num_people, generator=rng) * 2 * torch.pi
        off = frame.poses[:, 2].double().clone()
        off[:, 0] += 450 * angle.cos()
        off[:, 1] += 450 * angle.sin()
        grouped, _ = estimator._grouped_poses(frame, off)  # no fallback to the candidates
        error = (grouped.poses - frame.poses.double()).norm(dim=-1)
        assert (error[seen] < 1.0).all()


def test_a_wrong_joint_in_one_2d_person_is_dropped_where_views_outvote_it():
    frame = _parsed(_separated(1, 33)[0])
    ev = frame.evidence
    estimator = TriangulationPoseEstimator()
    clean = estimator(frame, frame.poses[:, 2])
    # Joints four views see: the three others outvote a wrong one (with three, a wrong
    # joint moved along an epipolar line would tie with the right pair).
    decided = _seen_twice(frame, views=4)
    person = int(decided.sum(-1).argmax())
    view = int(torch.bincount(ev.keypoint_view[ev.keypoint_group == person]).argmax())
    # In that view the wrists and the right knee move 60 px (~200 mm at Shelf depths) off,
    # still in the person's 2D person: a parse that joined wrong candidates to it.
    joints = torch.tensor([5, 11, 13])
    moved = ev.keypoints.clone()
    bad = (ev.keypoint_view == view) & (ev.keypoint_group == person)
    bad &= torch.isin(ev.keypoint_joint, joints)
    moved[bad, 0] += 60.0
    wrong = replace(frame, evidence=replace(ev, keypoints=moved))
    out = estimator(wrong, frame.poses[:, 2])
    error = (out.poses - clean.poses).norm(dim=-1)[person][decided[person]]
    assert error.numel() > 5 and (error < 0.01).all(), error  # float32 DLT noise
    # A plain score-weighted DLT over all the person's views would move those joints.
    for k in torch.nonzero(bad).flatten().tolist():
        j = int(ev.keypoint_joint[k])
        rows = (ev.keypoint_group == person) & (ev.keypoint_joint == j)
        pixels = torch.zeros(ev.num_views, 1, 2)
        weights = torch.zeros(ev.num_views, 1)
        pixels[ev.keypoint_view[rows], 0] = moved[rows, :2]
        weights[ev.keypoint_view[rows], 0] = moved[rows, 2]
        plain = triangulate(pixels, frame.cameras, weights=weights, mask=weights > 0).points[0]
        assert (plain.double() - frame.poses[person, j].double()).norm() > 5


def test_a_2d_person_serves_one_3d_person_and_groups_can_be_ignored():
    frame = _parsed(_separated(1, 34)[0])
    estimator = TriangulationPoseEstimator()
    centre = frame.poses[:1, 2]
    # The same person proposed twice: its 2D people (and their candidates) go to one.
    out = estimator(frame, torch.cat([centre, centre + torch.tensor([0.0, 0.0, 100.0])]))
    seen = _seen_twice(frame)[0]
    error = (out.poses[0] - frame.poses[0].double()).norm(dim=-1)
    assert (error[seen] < 1.0).all() and torch.isnan(out.poses[1]).all()
    # use_groups=False: the candidates one by one, as for evidence without groups.
    plain = TriangulationPoseEstimator(use_groups=False)
    ungrouped = replace(frame.evidence, keypoint_group=None, centre_group=None)
    torch.testing.assert_close(
        plain(frame, frame.poses[:, 2]).poses,
        estimator(replace(frame, evidence=ungrouped), frame.poses[:, 2]).poses,
        equal_nan=True,
    )


def test_complete_poses_fill_missing_joints_from_their_nearest_found_joint():
    poses = torch.arange(3 * 15 * 3, dtype=torch.float64).view(3, 15, 3)
    missing = poses.clone()
    # canonical15: 0 shoulder_centre, 1 head_centre, 3 / 4 / 5 left shoulder / elbow / wrist.
    missing[0, [4, 5]] = float("nan")  # the elbow and the wrist: both -> the shoulder
    missing[1, 1] = float("nan")  # the head -> the shoulder centre
    missing[2] = float("nan")  # nothing found: stays missing
    out = complete_poses(missing, "canonical15")
    torch.testing.assert_close(out[0, 4], poses[0, 3])
    torch.testing.assert_close(out[0, 5], poses[0, 3])
    torch.testing.assert_close(out[1, 1], poses[1, 0])
    keep = torch.isfinite(missing).all(-1)
    torch.testing.assert_close(out[keep], poses[keep])
    assert torch.isnan(out[2]).all() and torch.isnan(missing[0, 5]).all()  # input untouched


def test_bad_settings_name_the_argument():
    with pytest.raises(ValueError, match="inlier_mm"):
        TriangulationPoseEstimator(inlier_mm=0)
    with pytest.raises(ValueError, match="radius_mm"):
        TriangulationPoseEstimator(radius_mm=-1)


def test_pair_hypotheses_equal_the_dense_enumeration_in_its_order():
    from mvgnn.models.initial_pose.triangulation import _pair_hypotheses

    generator = torch.Generator().manual_seed(0)
    for shape, density in (((3, 4, 5, 6), 0.3), ((2, 5, 15, 3), 0.7), ((1, 2, 1, 1), 1.0)):
        near = torch.rand(shape, generator=generator) < density
        needed = torch.rand(shape[0], shape[2], generator=generator) < 0.8
        num_people, num_views, num_joints, kmax = shape
        va, vb = torch.triu_indices(num_views, num_views, offset=1)
        ka, kb = torch.meshgrid(torch.arange(kmax), torch.arange(kmax), indexing="ij")
        ka, kb = ka.reshape(-1), kb.reshape(-1)
        p, j, m, k = (t.reshape(-1) for t in torch.meshgrid(
            torch.arange(num_people), torch.arange(num_joints), torch.arange(va.numel()),
            torch.arange(ka.numel()), indexing="ij"))  # fmt: skip
        a, b, c, d = va[m], vb[m], ka[k], kb[k]
        usable = near[p, a, j, c] & near[p, b, j, d] & needed[p, j]
        dense = [t[usable] for t in (p, j, a, b, c, d)]
        sparse = _pair_hypotheses(near, needed)
        for want, got in zip(dense, sparse, strict=True):
            assert torch.equal(want, got)
    empty = _pair_hypotheses(torch.zeros(2, 3, 4, 5, dtype=torch.bool))
    assert all(t.numel() == 0 for t in empty)
