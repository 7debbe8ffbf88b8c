"""A user's rig + detections as frames (and synthetic frames back as a detections file)."""

from __future__ import annotations

import re
import warnings
from dataclasses import replace

import numpy as np
import pytest
import torch

from mvgnn.data.datamodules import SyntheticDataModule
from mvgnn.data.readers import (
    DetectionSequence,
    ReaderError,
    load_shipped_rig,
    read_detections,
    write_detections,
    write_rig_yaml,
)
from mvgnn.data.real_evidence import evidence_from_people
from mvgnn.data.synthetic import capture_space_from_cameras
from mvgnn.data.user_frames import frames_to_detections, load_user_frames
from mvgnn.geometry import Rig, RigWarning
from mvgnn.skeletons import get_skeleton

CANONICAL = get_skeleton("canonical15")
COCO = get_skeleton("coco17")
BODY25 = get_skeleton("body25")
HIP_CENTRE = CANONICAL.index("hip_centre")
NAMES = ["a", "b", "c", "d", "e"]
SPACE = {"space_center": [0.0, 0.0, 1000.0], "space_size": [8000.0, 8000.0, 2000.0]}


@pytest.fixture(scope="module")
def rig() -> Rig:
    """The Shelf rig (1032 x 776 px images) with its cameras named a..e."""
    return Rig(list(load_shipped_rig("shelf")), NAMES)


def people(rng, count: int, skeleton: str, low: float = 0.3) -> np.ndarray:
    """``[count, J, 3]`` people inside a 1032 x 776 image, scores in [low, 1)."""
    num_joints = get_skeleton(skeleton).num_joints
    xy = rng.uniform([50, 50], [950, 700], (count, num_joints, 2))
    return np.concatenate([xy, rng.uniform(low, 1, (count, num_joints, 1))], axis=-1)


def candidates(evidence, v: int, joint: int) -> torch.Tensor:
    """View ``v``'s candidates of ``joint`` ``[n, 3]``, sorted by x."""
    rows = evidence.keypoints[(evidence.keypoint_view == v) & (evidence.keypoint_joint == joint)]
    return rows[rows[:, 0].argsort()]


# --- evidence_from_people ---------------------------------------------------------------------
def person(skeleton: str, **joints) -> np.ndarray:
    """One ``[J, 3]`` person with the named joints at (x, y, score), the rest not found."""
    skel = get_skeleton(skeleton)
    pose = np.zeros((skel.num_joints, 3))
    for name, row in joints.items():
        pose[skel.index(name)] = row
    return pose


LIMBS = {f"{side}_{part}": (100.0 + 40 * k + (0 if side == "left" else 300), 200.0 + 30 * k, 0.8)
         for k, part in enumerate(("shoulder", "elbow", "wrist", "hip", "knee", "ankle"))
         for side in ("left", "right")}  # fmt: skip


def only(evidence, v: int, joint: str) -> list:
    return candidates(evidence, v, CANONICAL.index(joint)).tolist()


@pytest.mark.parametrize("skeleton", ["body25", "coco18", "halpe26"])
def test_a_detectors_neck_and_mid_hip_are_the_shoulder_and_hip_centres(skeleton):
    has_mid_hip = "mid_hip" in get_skeleton(skeleton).joints  # COCO-18 has only a neck
    mid_hip = {"mid_hip": (300.0, 400.0, 0.6)} if has_mid_hip else {}
    pose = person(skeleton, neck=(310.0, 190.0, 0.7), **mid_hip, **LIMBS)
    evidence = evidence_from_people([pose[None], pose[None, :0]], skeleton, min_score=0.05)
    assert only(evidence, 0, "shoulder_centre") == [pytest.approx([310.0, 190.0, 0.7])]
    hips = [LIMBS["left_hip"], LIMBS["right_hip"]]
    midpoint = [(hips[0][0] + hips[1][0]) / 2, (hips[0][1] + hips[1][1]) / 2, 0.8]
    want = [300.0, 400.0, 0.6] if has_mid_hip else midpoint
    assert only(evidence, 0, "hip_centre") == [pytest.approx(want)]
    assert evidence.centres.tolist() == [pytest.approx(want)]  # the person's centre
    for joint, row in LIMBS.items():  # limbs by name, not by position
        assert only(evidence, 0, joint) == [pytest.approx(row)]
    assert only(evidence, 0, "head_centre") == []  # no ears: no head centre
    assert evidence.keypoint_group.tolist() == [0] * evidence.keypoints.shape[0]


@pytest.mark.parametrize("skeleton", ["coco17", "coco_wholebody133"])
def test_without_a_neck_the_shoulder_and_hip_centres_are_midpoints(skeleton):
    pose = person(skeleton, **LIMBS)
    evidence = evidence_from_people([pose[None]], skeleton, min_score=0.05)
    for centre, pair in (("shoulder_centre", "shoulder"), ("hip_centre", "hip")):
        a, b = LIMBS[f"left_{pair}"], LIMBS[f"right_{pair}"]
        assert only(evidence, 0, centre) == [pytest.approx([(a[0] + b[0]) / 2, (a[1] + b[1]) / 2,
                                                              0.8])]  # fmt: skip


def test_the_head_centre_is_the_ears_midpoint_or_one_ear_at_half_its_score():
    both = person("body25", left_ear=(100.0, 50.0, 0.9), right_ear=(140.0, 54.0, 0.6))
    one = person("body25", left_ear=(100.0, 50.0, 0.9))
    evidence = evidence_from_people([np.stack([both, one])], "body25", min_score=0.05)
    heads = only(evidence, 0, "head_centre")
    assert heads == [pytest.approx([100.0, 50.0, 0.45]), pytest.approx([120.0, 52.0, 0.6])]


def test_a_person_without_hips_is_centred_one_torso_below_the_neck():
    pose = person("body25", neck=(500.0, 300.0, 0.8), right_shoulder=(463.0, 300.0, 0.9))
    evidence = evidence_from_people([pose[None]], "body25", min_score=0.05)
    # The neck-shoulder length, 37 px, at 500 / 185 torso lengths a neck-shoulder length.
    assert evidence.centres.tolist() == [pytest.approx([500.0, 300.0 + 37 * 500 / 185, 0.4])]
    assert only(evidence, 0, "hip_centre") == []


def test_top_down_body25_people_are_the_shelf_evaluation_paths_parse(data_dir):
    """The evaluator's PAF-parsed people and a user's OpenPose JSON of the same people
    (--part_candidates: every candidate) give the same evidence, bit for bit; without the
    candidates, the same minus the candidates no person took."""
    from mvgnn.data.datamodules import ShelfDataModule
    from mvgnn.data.paf_parse import openpose_frames
    from mvgnn.data.readers import read_4dassoc_detection_views

    shelf = ShelfDataModule(root=str(data_dir))
    views = read_4dassoc_detection_views(shelf.folder / "detection", shelf.rig)
    numbers = range(0, 301, 30)
    subset = [[view[f] for f in numbers] for view in views]
    fields = ("keypoints", "keypoint_view", "keypoint_joint", "keypoint_group", "centres",
              "centre_view", "centre_group")  # fmt: skip
    for k, frame in enumerate(openpose_frames(subset, numbers, shelf.rig.names,
                                              part_candidates=True)):  # fmt: skip
        theirs = shelf.dataset[numbers[k]].evidence
        people = [frame.people[name] for name in shelf.rig.names]
        cands = [frame.candidates[name] for name in shelf.rig.names]
        ours = evidence_from_people(people, "body25", min_score=0.0, candidates=cands)
        for field in fields:
            assert torch.equal(getattr(ours, field), getattr(theirs, field)), (k, field)
        alone = evidence_from_people(people, "body25", min_score=0.0)
        grouped = theirs.keypoint_group >= 0

        def rows(evidence, keep):
            table = torch.cat([evidence.keypoints, evidence.keypoint_view[:, None].float(),
                               evidence.keypoint_joint[:, None].float()], 1)[keep]  # fmt: skip
            return sorted(map(tuple, table.tolist()))

        assert rows(alone, slice(None)) == rows(theirs, grouped), k
        assert torch.equal(alone.centres, theirs.centres), k


def test_canonical15_people_are_the_candidates_grouped_by_person():
    rng = np.random.default_rng(2)
    views = [people(rng, 3, "canonical15"), people(rng, 2, "canonical15")]
    views[0][1, 4, 2] = 0.01  # below min_score
    evidence = evidence_from_people(views, "canonical15", min_score=0.05)
    assert evidence.keypoints.shape[0] == 5 * 15 - 1
    for v, pose in enumerate(views):
        for p in range(pose.shape[0]):
            mine = (evidence.keypoint_view == v) & (evidence.keypoint_group == p)
            kept = pose[p][pose[p, :, 2] >= 0.05]
            torch.testing.assert_close(
                evidence.keypoints[mine], torch.as_tensor(kept, dtype=torch.float32)
            )
    is_hip = evidence.keypoint_joint == HIP_CENTRE
    assert torch.equal(evidence.centres, evidence.keypoints[is_hip])
    assert torch.equal(evidence.centre_group, evidence.keypoint_group[is_hip])
    assert torch.equal(evidence.extras["keypoint_group"], evidence.keypoint_group)


@pytest.mark.parametrize("skeleton", ["coco17", "coco_wholebody133"])  # no mid-hip of their own
@pytest.mark.parametrize("min_score", [0.05, 0.0])
def test_a_missing_hip_gives_no_hip_centre_halfway_to_the_origin(skeleton, min_score):
    skel = get_skeleton(skeleton)
    pose = np.tile(np.array([[500.0, 400.0, 0.9]]), (2, skel.num_joints, 1))
    pose[:, skel.index("right_hip"), :2] = [520.0, 410.0]
    pose[0, skel.index("left_hip")] = 0.0  # OpenPose's "not detected": (0, 0, 0)
    evidence = evidence_from_people([pose, pose[:0]], skeleton, min_score=min_score)
    hip_centres = candidates(evidence, 0, HIP_CENTRE)
    # Only the second person has both hips; its centre lies between them.
    torch.testing.assert_close(hip_centres, torch.tensor([[510.0, 405.0, 0.9]]))
    assert hip_centres.tolist()[0] in evidence.centres.tolist()
    assert (evidence.keypoints[:, :2] > 100).all()  # nothing near (0, 0) survived
    assert (evidence.centres[:, :2] > 100).all()
    assert candidates(evidence, 0, CANONICAL.index("left_hip")).shape[0] == 1


def test_evidence_from_people_rejects_bad_input():
    with pytest.raises(ValueError, match="skeleton 'h36m', expected one of"):
        evidence_from_people([np.zeros((1, 17, 3))], "h36m")
    with pytest.raises(ValueError, match=re.escape("view 1: people have shape (1, 16, 3)")):
        evidence_from_people([np.zeros((1, 17, 3)), np.zeros((1, 16, 3))], "coco17")
    with pytest.raises(ValueError, match=re.escape("min_score 1.5, expected in")):
        evidence_from_people([np.zeros((1, 17, 3))], "coco17", min_score=1.5)


# --- load_user_frames -------------------------------------------------------------------------
def sequence_of(views, skeleton="coco17", frames=2, seed=3) -> DetectionSequence:
    rng = np.random.default_rng(seed)
    data = [[people(rng, 1 + v, skeleton) for v in range(len(views))] for _ in range(frames)]
    return DetectionSequence(skeleton, views, data, [5 + f for f in range(frames)], "dets.json")


def test_views_are_matched_to_the_rig_by_name(rig):
    detections = sequence_of(["d", "b"])  # a subset of the rig, in another order
    with pytest.warns(RigWarning, match=re.escape("no detections for camera(s) ['a', 'c', 'e']")):
        frames = load_user_frames(rig, detections, **SPACE)
    assert len(frames) == 2
    for frame, people_f in zip(frames, detections.frames, strict=True):
        assert frame.view_names == ["b", "d"] and frame.num_views == 2
        assert torch.equal(frame.cameras.K, torch.stack([rig["b"].K, rig["d"].K]))
        # rig view 0 ("b") has the detections' second view: 2 people, 2 hip centres.
        expected = evidence_from_people([people_f[1], people_f[0]], "coco17")
        assert torch.equal(frame.evidence.keypoints, expected.keypoints)
        assert torch.equal(frame.evidence.keypoint_view, expected.keypoint_view)
        assert frame.evidence.centre_view.tolist() == [0, 0, 1]
        assert frame.poses is None and frame.source == "dets.json"
    assert [f.index for f in frames] == [5, 6]
    assert frames[0].space_center.tolist() == SPACE["space_center"]
    assert frames[0].space_size.tolist() == SPACE["space_size"]


def test_a_detected_view_the_rig_lacks_is_named(rig):
    with pytest.raises(
        ReaderError,
        match=re.escape("dets.json: view 'x' is not a camera of the rig; its cameras are ['a',"),
    ):
        load_user_frames(rig, sequence_of(["a", "x", "c"]), **SPACE)


def test_one_view_is_not_enough(rig):
    with pytest.raises(ReaderError, match="1 view"):
        load_user_frames(rig, sequence_of(["c"]), **SPACE)


def test_joints_outside_the_image_are_dropped_with_one_warning(rig):
    detections = sequence_of(NAMES, frames=3)
    left_hip, wrist = COCO.index("left_hip"), COCO.index("left_wrist")
    outside = [(0, 0, 0, left_hip, (-3.0, 100.0)), (1, 1, 1, 2, (1032.0, 100.0)),
               (2, 1, 0, wrist, (100.0, 776.0))]  # fmt: skip
    for f, v, p, j, xy in outside:
        detections.frames[f][v][p, j, :2] = xy
    detections.frames[2][0][0, 3, :2] = [1031.5, 775.5]  # the last pixel: inside
    with pytest.warns(UserWarning, match=r"dets.json: 3 detected joint\(s\) lie outside") as info:
        frames = load_user_frames(rig, detections, **SPACE)
    assert len(info) == 1
    assert "frame 5, view 'a', person 0, left_hip at (-3.0, 100.0) px" in str(info[0].message)
    inside = evidence_from_people(detections.frames[2], "coco17")
    assert frames[2].evidence.keypoints.shape[0] == inside.keypoints.shape[0] - 1
    for frame in frames:
        size = frame.cameras.image_size[frame.evidence.keypoint_view]
        xy = frame.evidence.keypoints[:, :2]
        assert ((xy >= 0) & (xy < size)).all()
    # The hip_centre of person 0 in frame 0, view a, was built from the outside hip: gone;
    # its centre is a point below its shoulders' midpoint instead (at half the score).
    hips = frames[0].evidence.keypoint_joint == HIP_CENTRE
    assert ((frames[0].evidence.keypoint_view == 0) & hips).sum() == 0
    shoulders = detections.frames[0][0][0, list(COCO.indices(("left_shoulder", "right_shoulder")))]
    centre = frames[0].evidence.centres[frames[0].evidence.centre_view == 0]
    assert centre.shape[0] == 1
    assert centre[0, 0].item() == pytest.approx(shoulders[:, 0].mean(), abs=1e-3)
    assert centre[0, 2].item() == pytest.approx(shoulders[:, 2].min() / 2, abs=1e-6)
    assert detections.frames[0][0][0, left_hip, 2] > 0  # the input is left as it was


def test_no_warning_when_every_joint_is_inside(rig):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_user_frames(rig, sequence_of(NAMES), **SPACE)


@pytest.mark.filterwarnings("ignore:.*no detections for camera:mvgnn.geometry.sanity.RigWarning")
def test_the_capture_space_defaults_to_the_cameras_cover(rig):
    frames = load_user_frames(rig, sequence_of(["a", "c", "e"], frames=1))
    center, size = capture_space_from_cameras(rig.cameras[torch.tensor([0, 2, 4])])
    assert torch.equal(frames[0].space_center, center)
    assert torch.equal(frames[0].space_size, size)
    frames = load_user_frames(rig, sequence_of(NAMES, frames=1), space_size=[1000, 2000, 3000])
    assert frames[0].space_size.tolist() == [1000.0, 2000.0, 3000.0]
    with pytest.raises(ValueError, match="space_size"):
        load_user_frames(rig, sequence_of(NAMES), space_center=[0, 0, 0], space_size=[1, 0, 1])
    with pytest.raises(ValueError, match="space_center"):
        load_user_frames(rig, sequence_of(NAMES), space_center=[0, 0], space_size=[1, 1, 1])


@pytest.mark.filterwarnings("ignore:.*no detections for camera:mvgnn.geometry.sanity.RigWarning")
def test_paths_read_like_objects(rig, tmp_path):
    detections = sequence_of(["e", "a"])
    rig_file = write_rig_yaml(rig, tmp_path / "rig.yaml")
    dets_file = write_detections(tmp_path / "dets.json", detections)
    from_files = load_user_frames(rig_file, dets_file, **SPACE)
    from_objects = load_user_frames(rig, detections, **SPACE)
    for a, b in zip(from_files, from_objects, strict=True):
        assert torch.equal(a.evidence.keypoints, b.evidence.keypoints)
        torch.testing.assert_close(a.cameras.K, b.cameras.K)
        assert a.view_names == b.view_names == ["a", "e"]
    assert from_files[0].source == str(dets_file)


# --- frames_to_detections ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def synthetic_frames():
    dataset = SyntheticDataModule("shelf", test_size=2).dataset("test")
    return [dataset.frame(i) for i in range(2)]


def test_synthetic_frames_round_trip_through_a_detections_file(synthetic_frames, tmp_path):
    path = write_detections(tmp_path / "scene.json", frames_to_detections(synthetic_frames))
    first = synthetic_frames[0]
    rig = Rig([first.cameras[v] for v in range(first.num_views)], first.view_names)
    loaded = load_user_frames(
        rig, read_detections(path), min_score=0.0,
        space_center=first.space_center, space_size=first.space_size,
    )  # fmt: skip
    for original, back in zip(synthetic_frames, loaded, strict=True):
        assert back.view_names == original.view_names and back.index == original.index
        ev, ev_back = original.evidence, back.evidence
        grouped = ev.keypoint_group >= 0
        assert (~grouped).any()  # scattered false candidates exist and are left out
        assert ev_back.keypoints.shape[0] == int(grouped.sum())
        for v in range(original.num_views):
            ids = ev.keypoint_group[grouped & (ev.keypoint_view == v)].unique()
            for new_id, old_id in enumerate(ids.tolist()):
                for j in range(CANONICAL.num_joints):
                    want = ev.keypoints[
                        (ev.keypoint_view == v) & (ev.keypoint_group == old_id)
                        & (ev.keypoint_joint == j)
                    ]  # fmt: skip
                    got = ev_back.keypoints[
                        (ev_back.keypoint_view == v) & (ev_back.keypoint_group == new_id)
                        & (ev_back.keypoint_joint == j)
                    ]  # fmt: skip
                    torch.testing.assert_close(got, want)
        is_hip = ev.keypoint_joint == HIP_CENTRE
        assert ev_back.centres.shape[0] == int((grouped & is_hip).sum())


def test_frames_to_detections_keeps_the_best_of_two_candidates(synthetic_frames):
    frame = synthetic_frames[0]
    ev = frame.evidence
    k = int(torch.nonzero(ev.keypoint_group >= 0)[0])
    weaker = ev.keypoints[k].clone()
    weaker[2] = ev.keypoints[k, 2] / 2
    weaker[0] += 7.0

    def around(extra, column):  # the weaker copy both before and after the original
        return torch.cat([extra, column, extra])

    doubled = replace(
        ev,
        keypoints=around(weaker[None], ev.keypoints),
        keypoint_view=around(ev.keypoint_view[k : k + 1], ev.keypoint_view),
        keypoint_joint=around(ev.keypoint_joint[k : k + 1], ev.keypoint_joint),
        keypoint_group=around(ev.keypoint_group[k : k + 1], ev.keypoint_group),
        keypoint_person=None,
    )
    plain = frames_to_detections([frame])
    with_double = frames_to_detections([replace(frame, evidence=doubled)])
    for a, b in zip(plain.frames[0], with_double.frames[0], strict=True):
        np.testing.assert_array_equal(a, b)


def test_frames_to_detections_rejects_frames_it_cannot_export(synthetic_frames):
    frame = synthetic_frames[0]
    with pytest.raises(ValueError, match="frames is empty"):
        frames_to_detections([])
    ungrouped = replace(frame, evidence=replace(frame.evidence, keypoint_group=None))
    with pytest.raises(ValueError, match="frame 0 has no 2D people"):
        frames_to_detections([ungrouped])
    renamed = replace(frame, view_names=list("vwxyz"))
    with pytest.raises(ValueError, match="frame 1 has views"):
        frames_to_detections([frame, renamed])
    with pytest.raises(
        ValueError, match="frame 0 has evidence in 'canonical15', expected 'coco17'"
    ):
        frames_to_detections([frame], skeleton="coco17")


def test_a_shipped_rig_by_name(tmp_path):
    from mvgnn.data.readers import load_shipped_rig, read_rig_or_shipped

    rig = load_shipped_rig("shelf")
    assert read_rig_or_shipped("shelf").names == rig.names
    with pytest.raises(ReaderError, match=r"nothing\.yaml"):
        read_rig_or_shipped(tmp_path / "nothing.yaml")
