"""Degenerate scenes through the shipped chains: defined outputs, never NaN.

Each case runs :meth:`PosePipeline.shipped` ``"mmg"`` (MMG + CRG + triangulation + PRG) and
``"epipolar"`` (epipolar matching + triangulation + PRG) on synthetic Shelf-rig frames edited
into the case. Every answer must keep the :class:`~mvgnn.pipeline.FramePoses` contract
(:func:`_defined`: consistent shapes, no NaN in poses / scores / centres / confidences,
scores and confidences in [0, 1]); what each case must find on top of that is in its test.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from mvgnn.bench import scenes_with
from mvgnn.data.frame import Evidence2D, Frame
from mvgnn.data.noise import DetectionNoiseModel, synthesize_evidence
from mvgnn.data.readers import load_shipped_rig
from mvgnn.data.synthetic import SceneSampler
from mvgnn.geometry import Camera, project
from mvgnn.models.association import triangulate_clusters
from mvgnn.pipeline import FramePoses, PosePipeline
from mvgnn.skeletons import mid_hip

CHAINS = ("mmg", "epipolar")
#: A person counts as found when a returned centre is this close to its root (mm).
FOUND_MM = 300.0


@pytest.fixture(scope="module")
def rig():
    return load_shipped_rig("shelf")


@pytest.fixture(scope="module")
def chains():
    return {name: PosePipeline.shipped(name) for name in CHAINS}


@pytest.fixture(scope="module")
def two_people(rig) -> Frame:
    """Two people seen by the 5 Shelf views; both chains find both (within 130 mm)."""
    return scenes_with(rig, 2, 1, seed=2)[0]


def _defined(out: FramePoses) -> int:
    """Check the output contract; the number of people found."""
    people = int(out.poses.shape[0])
    assert out.joints == "canonical15"
    assert out.poses.shape == out.initial.shape == (people, 15, 3)
    assert out.scores.shape == (people,) and out.centres.shape == (people, 3)
    assert out.joint_confidence.shape == out.missing.shape == (people, 15)
    assert out.missing.dtype == torch.bool
    for name in ("poses", "initial", "scores", "centres", "joint_confidence"):
        assert torch.isfinite(getattr(out, name)).all(), f"{name} has NaN or inf"
    for name in ("scores", "joint_confidence"):
        value = getattr(out, name)
        assert ((value >= 0) & (value <= 1)).all(), f"{name} outside [0, 1]"
    return people


def _found(out: FramePoses, frame: Frame) -> list[bool]:
    """Per ground-truth person: whether a returned centre lies within FOUND_MM of its root."""
    roots = mid_hip(frame.poses, frame.pose_joints).double()
    if out.centres.shape[0] == 0:
        return [False] * roots.shape[0]
    nearest = torch.cdist(roots, out.centres.double()).min(dim=1).values
    return (nearest < FOUND_MM).tolist()


def _keep_rows(evidence: Evidence2D, keypoints: torch.Tensor, centres: torch.Tensor):
    """The evidence with only the chosen keypoint / centre rows (bool masks)."""

    def pick(table, keep):
        return None if table is None else table[keep]

    return replace(
        evidence,
        keypoints=evidence.keypoints[keypoints],
        keypoint_view=evidence.keypoint_view[keypoints],
        keypoint_joint=evidence.keypoint_joint[keypoints],
        keypoint_person=pick(evidence.keypoint_person, keypoints),
        keypoint_group=pick(evidence.keypoint_group, keypoints),
        centres=evidence.centres[centres],
        centre_view=evidence.centre_view[centres],
        centre_person=pick(evidence.centre_person, centres),
        centre_group=pick(evidence.centre_group, centres),
    )


def _rescaled_view(frame: Frame, view: int, factor: float) -> Frame:
    """The frame with camera ``view`` at ``factor`` times the resolution: its K, image size
    and evidence pixels scaled alike (the same rays, another image size)."""
    cams, ev = frame.cameras, frame.evidence
    scale = torch.ones(cams.K.shape[0], dtype=cams.dtype)
    scale[view] = factor
    K = cams.K.clone()
    K[:, :2] *= scale[:, None, None]
    sizes = (cams.image_size * scale[:, None]).round().long()
    keypoints, centres = ev.keypoints.clone(), ev.centres.clone()
    keypoints[:, :2] *= scale[ev.keypoint_view][:, None]
    centres[:, :2] *= scale[ev.centre_view][:, None]
    return replace(
        frame,
        cameras=Camera(K, cams.R, cams.t, cams.dist, sizes),
        evidence=replace(ev, keypoints=keypoints, centres=centres),
    )


# --- no people ----------------------------------------------------------------------------
@pytest.mark.parametrize("chain", CHAINS)
def test_no_evidence_at_all_gives_empty_tables(chains, two_people, chain):
    nothing = torch.zeros(two_people.evidence.keypoints.shape[0], dtype=torch.bool)
    no_centres = torch.zeros(two_people.evidence.centres.shape[0], dtype=torch.bool)
    frame = replace(two_people, evidence=_keep_rows(two_people.evidence, nothing, no_centres))
    out = chains[chain](frame)
    assert _defined(out) == 0
    assert out.poses.shape == (0, 15, 3) and out.centres.shape == (0, 3)
    assert out.scores.shape == (0,) and out.missing.shape == (0, 15)


@pytest.mark.parametrize("chain", CHAINS)
def test_an_empty_scene_with_false_detections_makes_nobody(chains, rig, chain):
    frame = scenes_with(rig, 0, 1, seed=0)[0]
    assert frame.num_people == 0 and frame.evidence.centres.shape[0] > 0  # false candidates
    assert _defined(chains[chain](frame)) == 0


# --- too few views ------------------------------------------------------------------------
@pytest.mark.parametrize("chain", CHAINS)
def test_a_single_view_frame_says_triangulation_needs_two_views(chains, two_people, chain):
    one_view = two_people.subset_views([0])
    with pytest.raises(ValueError, match="needs at least two views"):
        chains[chain](one_view)
    # Given the centres, each person comes back with every joint flagged missing.
    out = chains[chain].poses_at(one_view, mid_hip(two_people.poses, "canonical15"))
    assert _defined(out) == 2 and out.missing.all()


def test_a_single_view_without_prg_has_zero_confidence(two_people):
    bare = PosePipeline.shipped("epipolar", prg=False)
    out = bare.poses_at(two_people.subset_views([0]), mid_hip(two_people.poses, "canonical15"))
    assert _defined(out) == 2 and out.missing.all() and (out.joint_confidence == 0).all()


@pytest.mark.parametrize("chain", CHAINS)
def test_a_person_seen_by_one_view_only_is_not_found(chains, two_people, chain):
    ev = two_people.evidence
    keypoints = (ev.keypoint_person != 1) | (ev.keypoint_view == 0)
    centres = (ev.centre_person != 1) | (ev.centre_view == 0)
    frame = replace(two_people, evidence=_keep_rows(ev, keypoints, centres))
    out = chains[chain](frame)
    _defined(out)
    assert _found(out, frame) == [True, False]


@pytest.mark.parametrize("chain", CHAINS)
def test_a_completely_empty_view_loses_nobody(chains, two_people, chain):
    ev = two_people.evidence
    frame = replace(two_people, evidence=_keep_rows(ev, ev.keypoint_view != 2, ev.centre_view != 2))
    out = chains[chain](frame)
    assert _defined(out) == 2 and _found(out, frame) == [True, True]


# --- nearly parallel rays -----------------------------------------------------------------
def _stereo_frame(two_people: Frame, baseline_mm: float, seed: int = 3) -> Frame:
    """Two people through Shelf camera 0 and a copy of it ``baseline_mm`` to its right."""
    cam = two_people.cameras[0]
    t = cam.t.clone()
    t[0] -= baseline_mm  # the centre moves along the camera's x axis
    pair = Camera.stack([cam, Camera(cam.K, cam.R, t, cam.dist, cam.image_size)])
    space = {"space_center": two_people.space_center, "space_size": two_people.space_size}
    sampler = SceneSampler(pair, min_people=2, max_people=2, near_probability=0.0, **space)
    rng = np.random.default_rng(seed)
    scene = sampler.sample(rng)
    evidence = synthesize_evidence(scene.poses, pair, DetectionNoiseModel.default(), rng)
    return Frame(pair, evidence, poses=scene.poses, person_ids=torch.arange(2), **space)


@pytest.mark.parametrize("baseline_mm", [0.0, 1.0, 20.0])
@pytest.mark.parametrize("chain", CHAINS)
def test_nearly_parallel_rays_give_defined_outputs(chains, two_people, chain, baseline_mm):
    _defined(chains[chain](_stereo_frame(two_people, baseline_mm)))


@pytest.mark.parametrize("chain", CHAINS)
def test_two_copies_of_one_view_make_nobody(chains, two_people, chain):
    # Identical rays meet nowhere (their midpoint is NaN): no depth, so no person.
    one = two_people.subset_views([0])
    ev = one.evidence

    def twice(t):
        return torch.cat([t, t])

    copies = Evidence2D(
        twice(ev.keypoints), torch.cat([ev.keypoint_view, ev.keypoint_view + 1]),
        twice(ev.keypoint_joint), twice(ev.centres),
        torch.cat([ev.centre_view, ev.centre_view + 1]), 2, "canonical15",
    )  # fmt: skip
    cameras = Camera.stack([one.cameras[0], one.cameras[0]])
    frame = replace(one, cameras=cameras, evidence=copies, view_names=None)
    assert _defined(chains[chain](frame)) == 0


def test_coinciding_rays_give_no_proposal_and_stay_unmatched(two_people):
    cam = two_people.cameras[0]
    cameras = Camera.stack([cam, cam, two_people.cameras[1]]).to(torch.float64)
    root = mid_hip(two_people.poses, "canonical15")[:1].double()
    pixels = project(root, cameras)[:, 0]  # [3, 2]
    # Cluster 0: the same pixel in two cameras at one place; cluster 1: a real pair.
    props = triangulate_clusters(
        pixels[[0, 1, 0, 2]], torch.tensor([0, 1, 0, 2]), torch.tensor([0, 0, 1, 1]), cameras
    )
    assert props.centres.shape == (1, 3)
    torch.testing.assert_close(props.centres[0], root[0], atol=1e-3, rtol=0)
    assert props.members.tolist() == [-1, -1, 0, 0]
    assert props.num_views.tolist() == [2] and props.scores.shape == (1,)
    assert props.ray_origin.shape == props.ray_direction.shape == (2, 3)


# --- the capture space, crowds, image sizes -----------------------------------------------
@pytest.mark.parametrize("chain", CHAINS)
def test_people_outside_the_capture_space_give_defined_outputs(chains, two_people, chain):
    away = torch.tensor([9000.0, 0.0, 0.0])  # the box moves; everyone is now outside it
    frame = replace(two_people, space_center=two_people.space_center + away)
    roots = mid_hip(frame.poses, "canonical15")
    half = frame.space_size / 2
    assert ((roots - frame.space_center).abs() > half).any(-1).all()
    _defined(chains[chain](frame))
    # A centre more than OUTSIDE_SPACE_MM outside the box is dropped: nobody is reported.
    moved, scores, _ = chains[chain].centres(frame)
    inside, _, _ = chains[chain].centres(two_people)
    assert moved.shape == (0, 3) and scores.shape == (0,) and len(inside) >= 1


@pytest.mark.parametrize("chain", CHAINS)
def test_thirty_people_in_five_views(chains, rig, chain):
    frame = scenes_with(rig, 30, 1, seed=0)[0]
    assert frame.num_people == 30 and frame.num_views == 5
    out = chains[chain](frame)
    people = _defined(out)
    # Crowded (30 people, 500 mm apart, in 8.6 x 6.8 m): measured 11 (mmg) and 21 (epipolar).
    assert 5 <= people <= 30
    assert sum(_found(out, frame)) >= 3


@pytest.mark.parametrize("factor", [0.5, 2.0])
@pytest.mark.parametrize("chain", CHAINS)
def test_a_camera_with_another_image_size(chains, two_people, chain, factor):
    frame = _rescaled_view(two_people, view=1, factor=factor)
    assert (frame.cameras.image_size[1] != frame.cameras.image_size[0]).all()
    out = chains[chain](frame)
    _defined(out)
    if chain == "epipolar":
        # Matching and triangulation work in normalised coordinates: the same rays give the
        # same people at the same centres. The learned MMG and CRG read features of pixel
        # scale (ring radii and heatmap widths in px), so the mmg chain need not: rescaling
        # view 1 by 0.5 or 2 lost a person in 4 of 12 two-person scenes (seeds 0-5).
        reference = chains[chain](two_people)
        torch.testing.assert_close(out.centres, reference.centres, atol=1e-2, rtol=0)
        assert _found(out, frame) == [True, True]
