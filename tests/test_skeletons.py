"""Joint sets and mappings: registry sanity, name-based reorderings checked against the
sources' own tables, the VoxelPose and 4D-Association head constructions on hand-made poses."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from mvgnn.skeletons import (
    MAPPINGS,
    OUTPUT_SKELETONS,
    SKELETONS,
    Skeleton,
    SkeletonError,
    by_name,
    coco2shelf3D,
    get_mapping,
    get_skeleton,
    mid_hip,
    output_mapping,
)

EXPECTED_SIZES = {
    "body25": 25,
    "coco17": 17,
    "panoptic19": 19,
    "panoptic15": 15,
    "shelf14": 14,
    "shelf15": 15,
    "skel19": 19,
    "cmu_asf31": 31,
    "canonical15": 15,
    "coco18": 18,
    "halpe26": 26,
    "coco_wholebody133": 133,
    "h36m17": 17,
}
# Sets whose limbs form a tree (connected, J - 1 limbs); the others close loops (COCO's hips
# and shoulders, Shelf's trunk).
TREES = ("body25", "panoptic19", "panoptic15", "skel19", "cmu_asf31", "canonical15", "coco18",
         "halpe26", "h36m17")  # fmt: skip
# Joints that no published limb reaches: COCO-WholeBody's 68 face landmarks.
UNLINKED = {"coco_wholebody133": {f"face_{k}" for k in range(68)}}

# The sources' own joint names, written as they publish them (independent of our vocabulary).
OPENPOSE_BODY25 = (
    "Nose Neck RShoulder RElbow RWrist LShoulder LElbow LWrist MidHip RHip RKnee RAnkle LHip "
    "LKnee LAnkle REye LEye REar LEar LBigToe LSmallToe LHeel RBigToe RSmallToe RHeel"
).split()
# OpenPose poseParameters: POSE_COCO_BODY_PARTS (background left out), POSE_COCO_PAIRS_RENDER.
OPENPOSE_COCO18 = (
    "Nose Neck RShoulder RElbow RWrist LShoulder LElbow LWrist RHip RKnee RAnkle LHip LKnee "
    "LAnkle REye LEye REar LEar"
).split()
OPENPOSE_COCO18_PAIRS = (1, 2, 1, 5, 2, 3, 3, 4, 5, 6, 6, 7, 1, 8, 8, 9, 9, 10, 1, 11, 11, 12,
                         12, 13, 1, 0, 0, 14, 14, 16, 0, 15, 15, 17)  # fmt: skip
# mmpose configs/_base_/datasets/halpe26.py: keypoint names after COCO's, and its links.
HALPE26_EXTRA = (
    "head neck hip left_big_toe right_big_toe left_small_toe right_small_toe left_heel right_heel"
).split()
MMPOSE_HALPE26_LINKS = (
    ("left_ankle", "left_knee"), ("left_knee", "left_hip"), ("left_hip", "hip"),
    ("right_ankle", "right_knee"), ("right_knee", "right_hip"), ("right_hip", "hip"),
    ("head", "neck"), ("neck", "hip"), ("neck", "left_shoulder"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"), ("neck", "right_shoulder"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"), ("left_eye", "right_eye"),
    ("nose", "left_eye"), ("nose", "right_eye"), ("left_eye", "left_ear"),
    ("right_eye", "right_ear"), ("left_ear", "left_shoulder"), ("right_ear", "right_shoulder"),
    ("left_ankle", "left_big_toe"), ("left_ankle", "left_small_toe"), ("left_ankle", "left_heel"),
    ("right_ankle", "right_big_toe"), ("right_ankle", "right_small_toe"),
    ("right_ankle", "right_heel"),
)  # fmt: skip
# mmpose configs/_base_/datasets/coco_wholebody.py: names after COCO's 17.
WHOLEBODY_FEET = (
    "left_big_toe left_small_toe left_heel right_big_toe right_small_toe right_heel".split()
)
WHOLEBODY_FINGERS = ("thumb", "forefinger", "middle_finger", "ring_finger", "pinky_finger")
# VideoPose3D: H36M's 17 joints after remove_joints and the shoulder rewiring.
H36M_NAMES = (
    "Hip RHip RKnee RFoot LHip LKnee LFoot Spine Thorax Neck/Nose Head LShoulder LElbow LWrist "
    "RShoulder RElbow RWrist"
).split()
VIDEOPOSE3D_PARENTS = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15)
VIDEOPOSE3D_LEFT, VIDEOPOSE3D_RIGHT = (4, 5, 6, 11, 12, 13), (1, 2, 3, 14, 15, 16)
COCO_KEYPOINTS = (
    "nose left_eye right_eye left_ear right_ear left_shoulder right_shoulder left_elbow "
    "right_elbow left_wrist right_wrist left_hip right_hip left_knee right_knee left_ankle "
    "right_ankle"
).split()
VOXELPOSE_PANOPTIC15 = (
    "neck nose mid-hip l-shoulder l-elbow l-wrist l-hip l-knee l-ankle r-shoulder r-elbow "
    "r-wrist r-hip r-knee r-ankle"
).split()
# 4D-Association src/skel.h: BODY25 -> SKEL19 jointMapping (OpenPose joint i -> SKEL19 m[i]).
FOURDA_BODY25_TO_SKEL19 = (4, 1, 5, 11, 15, 6, 12, 16, 0, 2, 7, 13, 3, 8, 14, -1, -1, 9, 10,
                           17, -1, -1, 18, -1, -1)  # fmt: skip
# 4D-Association evaluate_shelf/main.cpp: MappingToShelf's index table.
FOURDA_SKEL19_TO_SHELF15 = (13, 7, 2, 3, 8, 14, 15, 11, 5, 6, 12, 16, 1, 4, 0)


# canonical limb (from, to) and the CMU bone that spans it
CMU_LIMB_BONES = (
    ("hip", "knee", "femur"),
    ("knee", "ankle", "tibia"),
    ("shoulder", "elbow", "humerus"),
    ("elbow", "wrist", "radius"),
)


def _openpose_to_ours(name: str) -> str:
    side = {"L": "left_", "R": "right_"}
    words = {"MidHip": "mid_hip", "BigToe": "big_toe", "SmallToe": "small_toe"}
    if name in ("Nose", "Neck", "MidHip"):
        return words.get(name, name.lower())
    rest = name[1:]
    return side[name[0]] + words.get(rest, rest.lower())


def _coded_pose(skeleton: str, dims: int = 3, batch=()) -> np.ndarray:
    """A pose whose joint j sits at (j, 100 j, 10000 j + 7): every joint recognisable."""
    j = np.arange(get_skeleton(skeleton).num_joints, dtype=np.float64)
    pose = np.stack([j, 100 * j, 10000 * j + 7], axis=-1)[:, :dims]
    return np.broadcast_to(pose, (*batch, *pose.shape)).copy()


# --- registry ---------------------------------------------------------------------------------


def _reached_from(skel: Skeleton, start: int) -> set[int]:
    reached, frontier = {start}, [start]
    while frontier:
        j = frontier.pop()
        for a, b in skel.limbs:
            for u, v in ((a, b), (b, a)):
                if u == j and v not in reached:
                    reached.add(v)
                    frontier.append(v)
    return reached


@pytest.mark.parametrize("name", sorted(EXPECTED_SIZES))
def test_registered_skeleton_is_sane(name):
    skel = get_skeleton(name)
    assert skel.name == name and skel.num_joints == EXPECTED_SIZES[name]
    assert len(set(skel.joints)) == skel.num_joints
    assert all(0 <= a < skel.num_joints and 0 <= b < skel.num_joints for a, b in skel.limbs)
    assert len({frozenset(limb) for limb in skel.limbs}) == len(skel.limbs)
    # every joint hangs on the skeleton (the limb graph is connected), but those that no
    # published limb reaches, which no limb touches at all
    unlinked = set(skel.indices(UNLINKED.get(name, ())))
    assert _reached_from(skel, 0) == set(range(skel.num_joints)) - unlinked
    assert not unlinked & {j for limb in skel.limbs for j in limb}


@pytest.mark.parametrize("name", TREES)
def test_tree_skeletons_have_one_limb_per_joint_but_the_root(name):
    skel = get_skeleton(name)
    assert len(skel.limbs) == skel.num_joints - 1  # connected (above) with J - 1 edges: a tree


def test_registry_lists_exactly_the_expected_sets():
    assert set(SKELETONS) == set(EXPECTED_SIZES)


def test_unknown_names_raise_listing_the_known_ones():
    with pytest.raises(SkeletonError, match=r"unknown skeleton 'h36m'.*shelf14"):
        get_skeleton("h36m")
    with pytest.raises(SkeletonError, match=r"unknown joint mapping 'x'.*coco17_to_shelf14"):
        get_mapping("x")
    with pytest.raises(SkeletonError, match="has no joint 'tail'"):
        get_skeleton("coco17").index("tail")


@pytest.mark.parametrize(
    ("joints", "limbs", "message"),
    [
        (("a", "b", "a"), ((0, 1),), "repeats"),
        (("a", "b"), ((0, 2),), r"limb 0 = \(0, 2\)"),
        (("a", "b"), ((1, 1),), "two different joints"),
    ],
)
def test_skeleton_rejects_bad_definitions(joints, limbs, message):
    with pytest.raises(SkeletonError, match=message):
        Skeleton("bad", joints, limbs)


def test_every_mapping_is_registered_under_its_name_between_known_sets():
    assert len(MAPPINGS) >= 15
    for name, mapping in MAPPINGS.items():
        assert mapping.name == name
        assert mapping.source in SKELETONS and mapping.target in SKELETONS
        assert name.startswith(f"{mapping.source}_to_{mapping.target}")


@pytest.mark.parametrize("name", sorted(MAPPINGS))
def test_mappings_keep_batch_dims_and_agree_between_numpy_and_torch(name):
    mapping = get_mapping(name)
    rng = np.random.default_rng(0)
    source, target = get_skeleton(mapping.source), get_skeleton(mapping.target)
    x = rng.normal(scale=500.0, size=(2, 3, source.num_joints, 3))
    out = mapping(x)
    assert isinstance(out, np.ndarray) and out.shape == (2, 3, target.num_joints, 3)
    out_t = mapping(torch.from_numpy(x))
    assert isinstance(out_t, torch.Tensor) and out_t.dtype == torch.float64
    np.testing.assert_allclose(out_t.numpy(), out, rtol=1e-12, atol=1e-9, equal_nan=True)
    out32 = mapping(x.astype(np.float32))
    assert out32.dtype == np.float32
    # a single pose maps like the batch
    np.testing.assert_allclose(mapping(x[1, 2]), out[1, 2], rtol=1e-12, equal_nan=True)


def test_mappings_reject_wrong_shapes_with_the_expected_one():
    with pytest.raises(SkeletonError, match=r"coco17_to_shelf14_voxelpose.*\[\.\.\., 17, 3\]"):
        get_mapping("coco17_to_shelf14_voxelpose")(np.zeros((16, 3)))
    with pytest.raises(SkeletonError, match=r"expected \[\.\.\., 17, 3\]"):
        coco2shelf3D(np.zeros((17, 2)))  # the head construction is 3D only
    assert get_mapping("body25_to_coco17")(np.zeros((4, 25, 2))).shape == (4, 17, 2)


# --- reorderings by name ----------------------------------------------------------------------


def test_our_body25_names_follow_openpose_order():
    assert get_skeleton("body25").joints == tuple(map(_openpose_to_ours, OPENPOSE_BODY25))


def test_coco18_follows_openpose_coco_order_and_pairs():
    skel = get_skeleton("coco18")
    assert skel.joints == tuple(map(_openpose_to_ours, OPENPOSE_COCO18))
    pairs = zip(OPENPOSE_COCO18_PAIRS[::2], OPENPOSE_COCO18_PAIRS[1::2])
    assert {frozenset(p) for p in pairs} == {frozenset(limb) for limb in skel.limbs}


def test_halpe26_follows_mmpose_order_and_is_its_links_made_a_tree():
    ours = {"head": "top_head", "hip": "mid_hip"}  # our vocabulary (Shelf's, BODY_25's)
    skel = get_skeleton("halpe26")
    assert skel.joints == tuple(ours.get(n, n) for n in (*COCO_KEYPOINTS, *HALPE26_EXTRA))
    links = {frozenset(ours.get(n, n) for n in link) for link in MMPOSE_HALPE26_LINKS}
    # the three links that close loops out, the neck-nose link (as OpenPose) in
    loops = ({"left_eye", "right_eye"}, {"left_ear", "left_shoulder"},
             {"right_ear", "right_shoulder"})  # fmt: skip
    expected = (links - {frozenset(loop) for loop in loops}) | {frozenset({"neck", "nose"})}
    assert {frozenset(skel.joints[j] for j in limb) for limb in skel.limbs} == expected


def test_coco_wholebody133_follows_mmpose_order_with_hands_on_the_wrists():
    skel = get_skeleton("coco_wholebody133")
    hand = ["hand_root", *(f"{f}{k}" for f in WHOLEBODY_FINGERS for k in range(1, 5))]
    published = (
        *COCO_KEYPOINTS, *WHOLEBODY_FEET, *(f"face-{k}" for k in range(68)),
        *(f"{side}_{p}" for side in ("left", "right") for p in hand),
    )  # fmt: skip
    ours = {f"{side}_{p}": f"{side}_hand_{k}" for side in ("left", "right")
            for k, p in enumerate(hand)}  # fmt: skip
    assert skel.joints == tuple(ours.get(n, n.replace("face-", "face_")) for n in published)
    limbs = {frozenset(skel.joints[j] for j in limb) for limb in skel.limbs}
    body = {frozenset(COCO_KEYPOINTS[j] for j in limb) for limb in get_skeleton("coco17").limbs}
    feet = {frozenset({f"{side}_ankle", f"{side}_{p}"}) for side in ("left", "right")
            for p in ("big_toe", "small_toe", "heel")}  # fmt: skip
    # mmpose: wrist - finger1 - finger2 - finger3 - finger4; ours goes through hand_0
    fingers = set()
    for side in ("left", "right"):
        fingers.add(frozenset({f"{side}_wrist", f"{side}_hand_0"}))
        for f in WHOLEBODY_FINGERS:
            chain = [f"{side}_hand_0", *(ours[f"{side}_{f}{k}"] for k in range(1, 5))]
            fingers |= {frozenset(pair) for pair in itertools.pairwise(chain)}
    assert limbs == body | feet | fingers


def test_h36m17_follows_videopose3d():
    skel = get_skeleton("h36m17")

    def ours(name):
        if name in ("Hip", "Neck/Nose"):
            return {"Hip": "mid_hip", "Neck/Nose": "neck_nose"}[name]
        if name[0] in "LR" and name[1].isupper():  # H36M's 17-joint "Foot" is the ankle
            part = {"Foot": "ankle"}.get(name[1:], name[1:].lower())
            return {"L": "left_", "R": "right_"}[name[0]] + part
        return name.lower()

    assert skel.joints == tuple(map(ours, H36M_NAMES))
    assert set(skel.limbs) == {(p, j) for j, p in enumerate(VIDEOPOSE3D_PARENTS) if p >= 0}
    assert all(skel.joints[j].startswith("left_") for j in VIDEOPOSE3D_LEFT)
    assert all(skel.joints[j].startswith("right_") for j in VIDEOPOSE3D_RIGHT)


@pytest.mark.parametrize("source", ["coco18", "halpe26", "coco_wholebody133"])
def test_2d_layouts_to_coco17_pick_each_coco_joint_by_name(source):
    pose = _coded_pose(source, dims=2, batch=(3,))
    coco = get_mapping(f"{source}_to_coco17")(pose)
    src = get_skeleton(source)
    for k, name in enumerate(COCO_KEYPOINTS):
        np.testing.assert_array_equal(coco[:, k], pose[:, src.index(name)])
    if source == "coco18":  # OpenPose's order is not COCO's: a real reordering
        assert src.index("left_eye") == OPENPOSE_COCO18.index("LEye") == 15
    else:  # Halpe and WholeBody start with COCO-17
        np.testing.assert_array_equal(coco, pose[:, :17])


def test_body25_to_coco17_picks_each_coco_joint_by_its_openpose_name():
    pose = _coded_pose("body25")
    coco = get_mapping("body25_to_coco17")(pose)
    for k, coco_name in enumerate(COCO_KEYPOINTS):
        openpose_name = next(n for n in OPENPOSE_BODY25 if _openpose_to_ours(n) == coco_name)
        np.testing.assert_array_equal(coco[k], pose[OPENPOSE_BODY25.index(openpose_name)])
    assert get_skeleton("coco17").joints == tuple(COCO_KEYPOINTS)


def test_body25_to_shelf14_goes_through_coco17_and_coco2shelf3D():
    pose = np.random.default_rng(1).normal(size=(3, 25, 3)) * 300
    np.testing.assert_array_equal(
        get_mapping("body25_to_shelf14_voxelpose")(pose),
        coco2shelf3D(get_mapping("body25_to_coco17")(pose)),
    )


def test_skel19_names_agree_with_4d_association_body25_mapping():
    skel19, body25 = get_skeleton("skel19"), get_skeleton("body25")
    for i, m in enumerate(FOURDA_BODY25_TO_SKEL19):
        if m >= 0:
            assert skel19.joints[m] == body25.joints[i]
    assert sorted(m for m in FOURDA_BODY25_TO_SKEL19 if m >= 0) == list(range(19))


def test_panoptic19_to_panoptic15_is_the_voxelpose_joint_set():
    names = [n.replace("l-", "left_").replace("r-", "right_").replace("-", "_")
             for n in VOXELPOSE_PANOPTIC15]  # fmt: skip
    assert get_skeleton("panoptic15").joints == tuple(names)
    pose = _coded_pose("panoptic19")
    np.testing.assert_array_equal(get_mapping("panoptic19_to_panoptic15")(pose), pose[:15])


def test_skel19_to_coco17_has_nan_eyes_and_named_joints_elsewhere():
    pose = _coded_pose("skel19")
    coco = get_mapping("skel19_to_coco17")(pose)
    skel19 = get_skeleton("skel19")
    for k, name in enumerate(COCO_KEYPOINTS):
        if name.endswith("_eye"):
            assert np.isnan(coco[k]).all()
        else:
            np.testing.assert_array_equal(coco[k], pose[skel19.index(name)])


def test_by_name_refuses_missing_joints():
    assert by_name("shelf15", "shelf14") == tuple(range(14))
    with pytest.raises(SkeletonError, match="lacks joints"):
        by_name("coco17", "body25")


# --- VoxelPose coco2shelf3D -------------------------------------------------------------------


def _hand_made_coco() -> np.ndarray:
    pose = np.full((17, 3), np.nan)
    named = {
        "nose": (0, 100, 1600),
        "left_ear": (80, 0, 1600),
        "right_ear": (-80, 0, 1600),
        "left_eye": (30, 90, 1620),
        "right_eye": (-30, 90, 1620),
        "left_shoulder": (200, 0, 1400),
        "right_shoulder": (-200, 0, 1400),
        "left_elbow": (220, 0, 1100),
        "right_elbow": (-220, 0, 1100),
        "left_wrist": (230, 0, 850),
        "right_wrist": (-230, 0, 850),
        "left_hip": (100, 0, 900),
        "right_hip": (-100, 0, 900),
        "left_knee": (100, 0, 480),
        "right_knee": (-100, 0, 480),
        "left_ankle": (100, 0, 60),
        "right_ankle": (-100, 0, 60),
    }
    for name, xyz in named.items():
        pose[COCO_KEYPOINTS.index(name)] = xyz
    return pose


def test_coco2shelf3D_head_on_a_hand_made_pose():
    coco = _hand_made_coco()
    shelf = coco2shelf3D(coco)
    # By hand: shoulder centre S = (0, 0, 1400), ear centre E = (0, 0, 1600), nose N =
    # (0, 100, 1600); hb = (S + E) / 2 = (0, 0, 1500), ht = 2 E - hb = (0, 0, 1700).
    # bottom = 0.75 (S + 0.5 (N - S)) + 0.25 hb = 0.75 (0, 50, 1500) + 0.25 (0, 0, 1500)
    # top = 0.75 (S + (N - S) * (.75, .75, 1.5)) + 0.25 ht = 0.75 (0, 75, 1700) + 0.25 (0, 0, 1700)
    np.testing.assert_allclose(shelf[12], [0.0, 37.5, 1500.0], atol=1e-12)
    np.testing.assert_allclose(shelf[13], [0.0, 56.25, 1700.0], atol=1e-12)
    shelf_names = get_skeleton("shelf14").joints
    for k, name in enumerate(shelf_names[:12]):
        np.testing.assert_array_equal(shelf[k], coco[COCO_KEYPOINTS.index(name)])
    assert np.isfinite(shelf).all()  # the eyes (NaN here) are not used


def test_coco2shelf3D_is_equivariant_to_a_shift_and_a_rotation_about_z():
    # the (0.75, 0.75, 1.5) scaling singles out z: rotations about z and shifts commute
    coco = _hand_made_coco()
    coco[[1, 2]] = 0.0
    a = 0.7
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    shift = np.array([1234.0, -567.0, 89.0])
    np.testing.assert_allclose(
        coco2shelf3D(coco @ rot.T + shift), coco2shelf3D(coco) @ rot.T + shift, atol=1e-9
    )


# --- 4D-Association MappingToShelf ------------------------------------------------------------


def _hand_made_skel19() -> np.ndarray:
    """Facing +x: (neck - pelvis) x (R-shoulder - L-shoulder) = +x."""
    named = {
        "mid_hip": (0, 0, 900),
        "neck": (0, 0, 1400),
        "right_hip": (0, -100, 900),
        "left_hip": (0, 100, 900),
        "nose": (100, 0, 1600),
        "right_shoulder": (0, -200, 1400),
        "left_shoulder": (0, 200, 1400),
        "right_knee": (0, -100, 480),
        "left_knee": (0, 100, 480),
        "right_ear": (0, -80, 1600),
        "left_ear": (0, 80, 1600),
        "right_elbow": (0, -220, 1100),
        "left_elbow": (0, 220, 1100),
        "right_ankle": (0, -100, 60),
        "left_ankle": (0, 100, 60),
        "right_wrist": (0, -230, 850),
        "left_wrist": (0, 230, 850),
        "left_big_toe": (150, 100, 0),
        "right_big_toe": (150, -100, 0),
    }
    skel = get_skeleton("skel19")
    pose = np.zeros((19, 3))
    for name, xyz in named.items():
        pose[skel.index(name)] = xyz
    return pose


def test_skel19_to_shelf15_4da_head_on_a_hand_made_pose():
    pose = _hand_made_skel19()
    shelf = get_mapping("skel19_to_shelf15_4da")(pose)
    # bottom = midpoint of shoulder centre (0, 0, 1400) and ear centre (0, 0, 1600);
    # top = bottom + 125 mm along the face direction +x + 145 mm up.
    np.testing.assert_allclose(shelf[12], [0.0, 0.0, 1500.0], atol=1e-12)
    np.testing.assert_allclose(shelf[13], [125.0, 0.0, 1645.0], atol=1e-12)
    skel19, shelf15 = get_skeleton("skel19"), get_skeleton("shelf15")
    for k in (*range(12), 14):
        assert shelf15.joints[k] == skel19.joints[FOURDA_SKEL19_TO_SHELF15[k]]
        np.testing.assert_array_equal(shelf[k], pose[FOURDA_SKEL19_TO_SHELF15[k]])
    np.testing.assert_array_equal(get_mapping("skel19_to_shelf14_4da")(pose), shelf[:14])


def test_4da_top_head_turns_with_the_body():
    pose = _hand_made_skel19()
    a = np.pi / 2  # turn to face +y
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    shelf = get_mapping("skel19_to_shelf15_4da")(pose @ rot.T)
    np.testing.assert_allclose(shelf[13], [0.0, 125.0, 1645.0], atol=1e-9)


def test_canonical15_to_shelf14_uses_the_4da_head_rule():
    pose = _hand_made_skel19()
    via_canonical = get_mapping("canonical15_to_shelf14_4da")(
        get_mapping("skel19_to_canonical15")(pose)
    )
    # here the SKEL19 neck is the shoulder centre, so the two routes agree exactly
    np.testing.assert_allclose(via_canonical, get_mapping("skel19_to_shelf14_4da")(pose))


# --- canonical 15 -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("source", "head"),
    [
        ("panoptic19", ("left_ear", "right_ear")),
        ("body25", ("left_ear", "right_ear")),
        ("coco17", ("left_ear", "right_ear")),
        ("skel19", ("left_ear", "right_ear")),
        ("coco18", ("left_ear", "right_ear")),
        ("halpe26", ("left_ear", "right_ear")),
        ("coco_wholebody133", ("left_ear", "right_ear")),
        ("shelf14", ("bottom_head", "top_head")),
    ],
)
def test_named_sources_to_canonical15(source, head):
    pose = _coded_pose(source, batch=(2,))
    out = get_mapping(f"{source}_to_canonical15")(pose)
    src, canonical = get_skeleton(source), get_skeleton("canonical15")
    assert canonical.joints[:3] == ("shoulder_centre", "head_centre", "hip_centre")
    for k, name in enumerate(canonical.joints[3:], start=3):
        np.testing.assert_array_equal(out[:, k], pose[:, src.index(name)])

    def mid(a, b):
        return (pose[:, src.index(a)] + pose[:, src.index(b)]) / 2

    np.testing.assert_array_equal(out[:, 0], mid("left_shoulder", "right_shoulder"))
    np.testing.assert_array_equal(out[:, 1], mid(*head))
    np.testing.assert_array_equal(out[:, 2], mid("left_hip", "right_hip"))


def test_mid_hip_native_or_derived():
    np.testing.assert_array_equal(
        mid_hip(_coded_pose("body25"), "body25"), _coded_pose("body25")[8]
    )
    coco = _coded_pose("coco17", dims=2)
    np.testing.assert_array_equal(mid_hip(coco, "coco17"), (coco[11] + coco[12]) / 2)
    cmu = _coded_pose("cmu_asf31")
    np.testing.assert_array_equal(mid_hip(cmu, "cmu_asf31"), (cmu[1] + cmu[6]) / 2)
    shelf = _coded_pose("shelf14")
    np.testing.assert_array_equal(
        mid_hip(shelf, "shelf14"),
        get_mapping("shelf14_to_canonical15")(shelf)[2],
    )


def test_cmu_asf31_matches_the_asf_files_and_maps_bone_ends(data_dir):
    from mvgnn.data.readers import read_asf

    skel = get_skeleton("cmu_asf31")
    for subject in ("02", "03"):
        asf = read_asf(data_dir / "motion" / "CMU_mocap_asfamc" / subject / f"{subject}.asf")
        assert asf.bone_names == skel.joints
        assert {(int(p), c) for c, p in enumerate(asf.parents) if p >= 0} == set(skel.limbs)

    # In the rest pose, each canonical limb is as long as the ASF bone it stands for.
    rest = asf.rest_positions()
    canonical = get_skeleton("canonical15")
    out = get_mapping("cmu_asf31_to_canonical15")(rest)
    for side in ("left", "right"):
        s = side[0]
        for a, b, bone in CMU_LIMB_BONES:
            length = np.linalg.norm(
                out[canonical.index(f"{side}_{b}")] - out[canonical.index(f"{side}_{a}")]
            )
            assert length == pytest.approx(asf.bones[s + bone].length * asf.mm_per_unit)
    # y is up in ASF: head centre above the shoulder centre above the hip centre
    assert out[1, 1] > out[0, 1] > out[2, 1]


# --- output skeletons: canonical15 -> another set ---------------------------------------------

SHO, HEAD, HIP = "shoulder_centre", "head_centre", "hip_centre"
FACE = {"nose", "left_eye", "right_eye", "left_ear", "right_ear"}
FEET = {f"{side}_{p}" for side in ("left", "right") for p in ("big_toe", "small_toe", "heel")}
# Per output set: the joints made from canonical centres (the mean of the listed ones) and
# the joints that must be NaN; every other joint is copied from canonical15 by name.
OUTPUT_RULES = {
    "coco17": ({}, FACE),
    "body25": ({"neck": (SHO,), "mid_hip": (HIP,)}, FACE | FEET),
    "panoptic15": ({"neck": (SHO,), "mid_hip": (HIP,)}, {"nose"}),
    "h36m17": (
        {"mid_hip": (HIP,), "spine": (HIP, SHO), "thorax": (SHO,), "neck_nose": (SHO, HEAD),
         "head": (HEAD,)},
        set(),
    ),
}  # fmt: skip


def test_output_skeletons_name_their_mappings_from_canonical15():
    assert set(OUTPUT_SKELETONS) >= {*OUTPUT_RULES, "canonical15", "shelf14"}
    assert output_mapping("canonical15") is None and OUTPUT_SKELETONS["canonical15"] is None
    assert output_mapping("shelf14") is get_mapping("canonical15_to_shelf14_4da")
    for skeleton, name in OUTPUT_SKELETONS.items():
        if name is None:
            continue
        mapping = output_mapping(skeleton)
        assert mapping is get_mapping(name)
        assert (mapping.source, mapping.target) == ("canonical15", skeleton)
    with pytest.raises(TypeError):
        OUTPUT_SKELETONS["mine"] = None  # read-only


@pytest.mark.parametrize("name", ["h36m", "coco_wholebody133", "Canonical15", ""])
def test_unknown_output_skeleton_raises_listing_the_known_ones(name):
    with pytest.raises(SkeletonError, match=rf"unknown output skeleton '{name}'.*body25.*shelf14"):
        output_mapping(name)


@pytest.mark.parametrize("skeleton", sorted(OUTPUT_SKELETONS))
def test_every_output_skeleton_maps_numpy_and_torch_poses(skeleton):
    mapping = output_mapping(skeleton)
    poses = np.random.default_rng(2).normal(scale=500.0, size=(4, 2, 15, 3))
    if mapping is None:  # canonical15 itself
        assert skeleton == "canonical15"
        return
    joints = get_skeleton(skeleton).num_joints
    out = mapping(poses)
    assert isinstance(out, np.ndarray) and out.shape == (4, 2, joints, 3)
    out_t = mapping(torch.from_numpy(poses))
    assert isinstance(out_t, torch.Tensor) and out_t.shape == (4, 2, joints, 3)
    np.testing.assert_allclose(out_t.numpy(), out, rtol=1e-12, atol=1e-9, equal_nan=True)


@pytest.mark.parametrize("target", sorted(OUTPUT_RULES))
@pytest.mark.parametrize("as_torch", [False, True])
@pytest.mark.parametrize("dims", [2, 3])
def test_canonical15_outputs_copy_make_and_nan_as_documented(target, as_torch, dims):
    made, nan = OUTPUT_RULES[target]
    mapping = get_mapping(f"canonical15_to_{target}")
    assert mapping is output_mapping(target)
    pose = _coded_pose("canonical15", dims=dims, batch=(2, 3))
    out = mapping(torch.from_numpy(pose) if as_torch else pose)
    assert isinstance(out, torch.Tensor) is as_torch
    out = out.numpy() if as_torch else out
    canonical, dst = get_skeleton("canonical15"), get_skeleton(target)
    assert out.shape == (2, 3, dst.num_joints, dims) and out.dtype == np.float64
    for k, joint in enumerate(dst.joints):
        if joint in nan:
            assert np.isnan(out[..., k, :]).all(), joint
        elif joint in made:
            points = [pose[..., canonical.index(n), :] for n in made[joint]]
            expected = points[0] if len(points) == 1 else (points[0] + points[1]) / 2
            np.testing.assert_array_equal(out[..., k, :], expected, err_msg=joint)
        else:
            np.testing.assert_array_equal(out[..., k, :], pose[..., canonical.index(joint), :])
    # the rules above cover every target joint that canonical15 does not share by name
    assert set(dst.joints) - set(canonical.joints) == set(made) - set(canonical.joints) | nan
    assert mapping.exact is False
    for joint in (*made, *nan):  # the note says how each joint that is not copied is made
        assert joint in mapping.note


def test_canonical15_to_h36m17_trunk_and_head_on_a_hand_made_pose():
    canonical = get_skeleton("canonical15")
    pose = np.zeros((15, 3))
    pose[canonical.index(SHO)] = (10, 20, 1400)
    pose[canonical.index(HEAD)] = (30, 20, 1600)
    pose[canonical.index(HIP)] = (0, 0, 900)
    h36m = get_skeleton("h36m17")
    out = get_mapping("canonical15_to_h36m17")(pose)
    by_joint = dict(zip(h36m.joints, out))
    np.testing.assert_array_equal(by_joint["mid_hip"], [0, 0, 900])
    np.testing.assert_array_equal(by_joint["spine"], [5, 10, 1150])  # hip-shoulder midpoint
    np.testing.assert_array_equal(by_joint["thorax"], [10, 20, 1400])
    np.testing.assert_array_equal(by_joint["neck_nose"], [20, 20, 1500])  # shoulder-ear middle
    np.testing.assert_array_equal(by_joint["head"], [30, 20, 1600])
    assert np.isfinite(out).all()


def test_canonical15_to_panoptic15_and_back_keeps_the_limb_joints():
    # Panoptic's own neck and mid-hip differ from the centres; the limb joints do not.
    pose = _coded_pose("canonical15", batch=(2,))
    panoptic = get_mapping("canonical15_to_panoptic15")(pose)
    skel = get_skeleton("panoptic15")
    np.testing.assert_array_equal(panoptic[:, skel.index("neck")], pose[:, 0])
    np.testing.assert_array_equal(panoptic[:, skel.index("mid_hip")], pose[:, 2])
    np.testing.assert_array_equal(panoptic[:, 3:], pose[:, 3:])  # same limb order as Panoptic
