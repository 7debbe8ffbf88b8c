"""Real 2D detections (OpenPose BODY_25, COCO-17 top-down) as canonical15 Evidence2D."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvgnn.data.heatmaps import SigmaRule, candidate_sigmas
from mvgnn.data.noise import BODY25_TO_CANONICAL15_CANDIDATES
from mvgnn.data.paf_parse import parse_view
from mvgnn.data.readers import (
    BODY25_PAF_PAIRS,
    OpenPoseFrame,
    read_4dassoc_calibration,
    read_4dassoc_detection_views,
    read_skeletons,
    read_voxelpose_predictions,
)
from mvgnn.data.real_evidence import (
    body25_candidate_sources,
    evidence_from_coco,
    evidence_from_openpose,
    evidence_from_voxelpose_predictions,
)
from mvgnn.geometry import project
from mvgnn.skeletons import get_mapping, get_skeleton

CANONICAL = get_skeleton("canonical15")
BODY25 = get_skeleton("body25")
COCO = get_skeleton("coco17")
LIMB_JOINTS = list(range(3, 15))


def openpose_frame(seed: int, counts=None) -> OpenPoseFrame:
    """A BODY_25 frame with ``counts[j]`` random candidates of joint ``j`` and PAFs."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 4, 25) if counts is None else counts
    joints = [
        np.column_stack([rng.uniform(0, 1000, (n, 2)), rng.uniform(0, 1.05, n)]) for n in counts
    ]
    pafs = [rng.uniform(0, 1, (counts[a], counts[b])) for a, b in BODY25_PAF_PAIRS]
    return OpenPoseFrame(joints, pafs)


# --- OpenPose -------------------------------------------------------------------------------
UNPARSED = {}  # the default: candidates one by one, as ShelfDataModule reads them
PARSED = {"parse": True}


def test_openpose_candidates_map_one_by_one():
    frames = [openpose_frame(0), openpose_frame(1), openpose_frame(2, counts=[0] * 25)]
    evidence = evidence_from_openpose(frames, **UNPARSED)
    sources = body25_candidate_sources()
    assert sources == BODY25_TO_CANONICAL15_CANDIDATES
    assert evidence.joints == "canonical15" and evidence.num_views == 3
    assert evidence.keypoint_person is None and evidence.centre_person is None
    assert evidence.keypoint_group is None and evidence.centre_group is None
    for v, frame in enumerate(frames):
        kp, joint, centres = evidence.view(v)
        for c, b in enumerate(sources):
            want = frame.joints[b].copy()
            want[:, 2] = want[:, 2].clip(0, 1)
            np.testing.assert_allclose(kp[joint == c].double().numpy(), want, rtol=1e-6)
        mid_hip = frame.joints[BODY25.index("mid_hip")].copy()
        mid_hip[:, 2] = mid_hip[:, 2].clip(0, 1)
        np.testing.assert_allclose(centres.double().numpy(), mid_hip, rtol=1e-6)
        assert evidence.extras["pafs"][v] is not None
        for i, paf in enumerate(evidence.extras["pafs"][v]):
            np.testing.assert_array_equal(paf, frame.pafs[i])
    # Each candidate knows its BODY_25 joint and its row there (= its PAF row / column).
    joint_of = evidence.extras["keypoint_source_joint"]
    row_of = evidence.extras["keypoint_source_index"]
    for k in range(evidence.keypoints.shape[0]):
        v, b, r = int(evidence.keypoint_view[k]), int(joint_of[k]), int(row_of[k])
        np.testing.assert_allclose(
            evidence.keypoints[k, :2].double().numpy(), frames[v].joints[b][r, :2], rtol=1e-6
        )
    assert evidence.extras["paf_pairs"] == BODY25_PAF_PAIRS


def test_openpose_mapping_by_name_min_score_and_errors():
    frame = openpose_frame(3, counts=[3] * 25)
    names = {j: j for j in CANONICAL.joints[3:]}
    names |= {"shoulder_centre": "neck", "head_centre": "nose", "hip_centre": "mid_hip"}
    evidence = evidence_from_openpose([frame], mapping=names, min_score=0.5, **UNPARSED)
    kept = sum(int((frame.joints[b][:, 2] >= 0.5).sum()) for b in body25_candidate_sources(names))
    assert evidence.keypoints.shape[0] == kept and evidence.keypoints[:, 2].min() >= 0.5
    head = evidence.keypoints[evidence.keypoint_joint == 1, :2].double().numpy()
    nose = frame.joints[0]
    np.testing.assert_allclose(head, nose[nose[:, 2] >= 0.5, :2], rtol=1e-6)

    short = OpenPoseFrame(frame.joints[:24], frame.pafs)
    with pytest.raises(ValueError, match=r"shelf f7: view 1: 24 joint candidate arrays"):
        evidence_from_openpose([frame, short], source="shelf f7")
    bad = OpenPoseFrame([*frame.joints[:3], np.zeros((2, 2)), *frame.joints[4:]], frame.pafs)
    with pytest.raises(ValueError, match=r"view 0, BODY_25 joint 3 \(right_elbow\)"):
        evidence_from_openpose([bad])
    with pytest.raises(ValueError, match="no source for canonical joints"):
        body25_candidate_sources({"neck": 1})
    with pytest.raises(ValueError, match="14 entries"):
        body25_candidate_sources(list(range(14)))
    with pytest.raises(ValueError, match="head 'ears' needs parse=True"):
        evidence_from_openpose([frame], head="ears")
    with pytest.raises(ValueError, match="head 'nose', expected one of"):
        evidence_from_openpose([frame], parse=True, head="nose")
    # parse with the mapping's head: the nose candidates, grouped.
    grouped = evidence_from_openpose([frame], mapping=names, parse=True, head="mapping")
    assert grouped.keypoint_group is not None
    assert int((grouped.keypoint_joint == 1).sum()) == len(frame.joints[0])


def parsed_people_frame():
    """One view, three people (PAF 0.9 within a person, 0 across): person 0 whole; person 1
    without a MidHip and a right ear (its legs, hanging from the MidHip, come apart as two
    more parsed people); person 2 only a right arm. Plus one lone candidate of each joint
    that no limb reaches (ungrouped). Returns the frame and each candidate's person."""
    rng = np.random.default_rng(5)
    right_arm = set(BODY25.indices(("right_shoulder", "right_elbow", "right_wrist")))
    present = {0: set(range(25)), 1: set(range(25)) - set(BODY25.indices(("mid_hip",
               "right_ear"))), 2: right_arm}  # fmt: skip
    joints, owner = [], []
    for j in range(25):
        rows, who = [], []
        for p in range(3):
            if j in present[p]:
                rows.append([200.0 * p + rng.uniform(0, 100), rng.uniform(0, 400), 0.8])
                who.append(p)
        rows.append([900.0, 900.0, 0.5])  # the lone candidate
        who.append(-1)
        joints.append(np.array(rows))
        owner.append(np.array(who))
    pafs = [
        np.where((owner[a][:, None] == owner[b][None]) & (owner[a][:, None] >= 0), 0.9, 0.0)
        for a, b in BODY25_PAF_PAIRS
    ]
    return OpenPoseFrame(joints, pafs), owner


def test_openpose_parsed_people_group_candidates_heads_and_centres():
    frame, owner = parsed_people_frame()
    parse = parse_view(frame.joints, frame.pafs)
    evidence = evidence_from_openpose([frame], **PARSED)
    neck, mid_hip = BODY25.index("neck"), BODY25.index("mid_hip")
    r_ear, l_ear = BODY25.index("right_ear"), BODY25.index("left_ear")
    # Person 0, person 1's upper body, its two legs, person 2's arm.
    assert parse.num_people == 5
    first = parse.person[neck][0]  # the parse id of person 0
    upper = parse.person[neck][1]  # person 1's upper body
    group = evidence.keypoint_group
    source_joint = evidence.extras["keypoint_source_joint"]
    source_row = evidence.extras["keypoint_source_index"]
    head = CANONICAL.index("head_centre")
    # Limb and trunk candidates: as unparsed, one by one, each with its parsed person; the
    # lone candidates ungrouped.
    limbs = evidence.keypoint_joint != head
    sources = body25_candidate_sources()
    assert int(limbs.sum()) == sum(len(frame.joints[b]) for c, b in enumerate(sources) if c != 1)
    for k in torch.nonzero(limbs).flatten().tolist():
        b, r = int(source_joint[k]), int(source_row[k])
        assert b == sources[int(evidence.keypoint_joint[k])]
        assert int(group[k]) == parse.person[b][r]
        assert (int(group[k]) == -1) == (owner[b][r] == -1)
        np.testing.assert_allclose(
            evidence.keypoints[k].double().numpy(), frame.joints[b][r], rtol=1e-6
        )
    # Heads: person 0 the midpoint of its ears (the weaker score), person 1 its one ear at
    # half its score; none for the legs, the arm or the lone ears.
    heads = torch.nonzero(~limbs).flatten().tolist()
    assert sorted(int(group[k]) for k in heads) == sorted([first, upper])
    for k in heads:
        row = parse.people[int(group[k])]
        if int(group[k]) == first:
            ends = frame.joints[r_ear][row[r_ear]], frame.joints[l_ear][row[l_ear]]
            want = [*(ends[0][:2] + ends[1][:2]) / 2, min(ends[0][2], ends[1][2])]
            assert int(source_joint[k]) == -1 and int(source_row[k]) == -1
        else:
            ear = frame.joints[l_ear][row[l_ear]]
            want = [*ear[:2], ear[2] / 2]
            assert (int(source_joint[k]), int(source_row[k])) == (l_ear, row[l_ear])
        np.testing.assert_allclose(evidence.keypoints[k].double().numpy(), want, rtol=1e-6)
    # Centres: person 0 its MidHip; person 1 a torso length (500 mm, from its longest
    # neck-shoulder (185 mm) or upper-arm (290 mm) length) below its neck, at half the neck's
    # score; none for the legs or the arm.
    assert evidence.centre_group.tolist() == [first, upper]
    centres = evidence.centres.double().numpy()
    row = parse.people[first]
    np.testing.assert_allclose(centres[0], frame.joints[mid_hip][row[mid_hip]], rtol=1e-6)
    assert evidence.extras["centre_source_index"].tolist() == [row[mid_hip], -1]
    row = parse.people[upper]
    at = {j: frame.joints[j][row[j], :2] for j in range(25) if row[j] >= 0}
    cues = []
    for shoulder, elbow in ((2, 3), (5, 6)):
        cues.append(np.linalg.norm(at[shoulder] - at[neck]) * 500 / 185)
        cues.append(np.linalg.norm(at[elbow] - at[shoulder]) * 500 / 290)
    np.testing.assert_allclose(centres[1, :2], at[neck] + [0, max(cues)], rtol=1e-6)
    assert centres[1, 2] == pytest.approx(frame.joints[neck][row[neck], 2] / 2, rel=1e-6)
    # The same frame unparsed: no groups, the head from the left-ear candidates, the MidHip
    # candidates as the centres.
    plain = evidence_from_openpose([frame], **UNPARSED)
    assert plain.keypoint_group is None
    assert int((plain.keypoint_joint == head).sum()) == len(frame.joints[l_ear])
    np.testing.assert_allclose(plain.centres.double().numpy(), frame.joints[mid_hip], rtol=1e-6)


# --- COCO -----------------------------------------------------------------------------------
def coco_poses(seed: int, num: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate(
        [rng.uniform(0, 500, (num, 17, 2)), rng.uniform(0, 1, (num, 17, 1))], axis=2
    )


def test_coco_people_become_candidates_with_their_midpoints():
    preds = [coco_poses(0, 3), coco_poses(1, 0), coco_poses(2, 2)]
    preds[0][1, COCO.index("left_ear"), 2] = 0.1  # person 1 of view 0: ears unsure -> nose
    evidence = evidence_from_coco(preds)
    assert evidence.keypoints.shape[0] == 15 * 5 and evidence.centres.shape[0] == 5
    assert evidence.keypoint_view.tolist() == [0] * 45 + [2] * 30
    group = evidence.extras["keypoint_group"]
    for v, pred in enumerate(preds):
        for p, pose in enumerate(pred):
            rows = evidence.keypoints[(evidence.keypoint_view == v) & (group == p)].double()
            assert rows.shape == (15, 3)
            want = np.zeros((15, 3))
            for c, name in enumerate(CANONICAL.joints[3:], start=3):
                want[c] = pose[COCO.index(name)]
            for c, (a, b) in {0: ("left_shoulder", "right_shoulder"), 2: ("left_hip", "right_hip"),
                              1: ("left_ear", "right_ear")}.items():  # fmt: skip
                pa, pb = pose[COCO.index(a)], pose[COCO.index(b)]
                want[c] = [*(pa[:2] + pb[:2]) / 2, min(pa[2], pb[2])]
            if min(pose[3, 2], pose[4, 2]) < 0.3:
                want[1] = pose[COCO.index("nose")]
            np.testing.assert_allclose(rows.numpy(), want, rtol=1e-6)
    centre_rows = evidence.keypoints[evidence.keypoint_joint == 2]
    torch.testing.assert_close(evidence.centres, centre_rows)
    assert evidence.extras["centre_group"].tolist() == [0, 1, 2, 0, 1]
    # head modes: always the ears / always the nose
    ears = evidence_from_coco(preds, head="ears").keypoints[1]
    nose = evidence_from_coco(preds, head="nose").keypoints[1]
    np.testing.assert_allclose(
        ears[:2].double().numpy(), (preds[0][0, 3, :2] + preds[0][0, 4, :2]) / 2, rtol=1e-6
    )
    np.testing.assert_allclose(nose.double().numpy(), preds[0][0, 0], rtol=1e-6)
    # the detection groups size the Gaussians: one sigma per detection
    sk, _ = candidate_sigmas(evidence, SigmaRule())
    for v, p in [(0, 0), (0, 1), (0, 2), (2, 0), (2, 1)]:
        mask = (evidence.keypoint_view == v) & (group == p)
        assert torch.unique(sk[mask]).numel() == 1


def test_coco_errors_name_the_source_and_view():
    with pytest.raises(ValueError, match=r"pkl f3: view 1: poses have shape \(2, 15, 3\)"):
        evidence_from_coco([coco_poses(0, 1), np.zeros((2, 15, 3))], source="pkl f3")
    bad = coco_poses(0, 1)
    bad[0, 4, 0] = np.nan
    with pytest.raises(ValueError, match="view 0: a pose has a NaN"):
        evidence_from_coco([bad])
    with pytest.raises(ValueError, match="head 'ear'"):
        evidence_from_coco([bad], head="ear")


# --- the real files -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def shelf(data_dir):
    root = data_dir / "shelf" / "4d_association"
    rig = read_4dassoc_calibration(root / "calibration.json")
    views = read_4dassoc_detection_views(root / "detection", rig)
    return rig, views, read_skeletons(root / "gt.txt")


def test_the_301_shelf_frames_convert_with_the_files_candidate_counts(shelf):
    rig, views, _ = shelf
    sources = body25_candidate_sources()
    assert len(views[0]) == 301
    for f in range(301):
        frames = [views[v][f] for v in range(len(rig))]
        want = torch.tensor([[len(fr.joints[b]) for b in sources] for fr in frames])
        evidence = evidence_from_openpose(frames, source=f"shelf frame {f}", **UNPARSED)
        counts = torch.bincount(
            evidence.keypoint_view * 15 + evidence.keypoint_joint, minlength=5 * 15
        ).view(5, 15)
        assert torch.equal(counts, want), f"frame {f}"
        assert evidence.centres.shape[0] == sum(len(fr.joints[8]) for fr in frames)
        if f % 10:
            continue
        # Parsed: the same limb and trunk candidates; at most one head and one centre per
        # parsed person.
        parsed = evidence_from_openpose(frames, **PARSED)
        counts = torch.bincount(
            parsed.keypoint_view * 15 + parsed.keypoint_joint, minlength=5 * 15
        ).view(5, 15)
        people = torch.tensor([parse_view(fr.joints, fr.pafs).num_people for fr in frames])
        keep = torch.arange(15) != 1
        assert torch.equal(counts[:, keep], want[:, keep]), f"frame {f}"
        assert (counts[:, 1] <= people).all() and (counts[:, 1] >= 1).all()
        assert (torch.bincount(parsed.centre_view, minlength=5) <= people).all()
        assert (parsed.centre_group >= 0).all()


def _nearest_same_joint(evidence, pixels: np.ndarray) -> np.ndarray:
    """For ``pixels [P, V, 15, 2]``, the distance of each to the nearest candidate of its
    joint in its view (inf where there is none): ``[P, V, 15]``. (numpy: on these small
    arrays torch's thread start-up costs more than the arithmetic.)"""
    num_views = pixels.shape[1]
    cand = evidence.keypoints[:, :2].double().numpy()
    d = np.linalg.norm(pixels.reshape(-1, 1, 2) - cand[None], axis=-1)
    slot = np.tile(np.arange(num_views * 15), pixels.shape[0])
    cand_slot = (evidence.keypoint_view * 15 + evidence.keypoint_joint).numpy()
    d = np.where(cand_slot[None] == slot[:, None], d, np.inf)
    return d.min(axis=1, initial=np.inf).reshape(pixels.shape[:-1])


def test_projected_shelf_ground_truth_lies_near_the_mapped_candidates(shelf):
    rig, views, gt = shelf
    to_canonical = get_mapping("shelf14_to_canonical15")
    cameras = rig.cameras.to(torch.float64)
    mirror = [
        CANONICAL.index(j.replace("left", "@").replace("right", "left").replace("@", "right"))
        for j in CANONICAL.joints
    ]
    near, mirrored = [], []
    for f in range(301):
        if not gt[f]:
            continue
        evidence = evidence_from_openpose([views[v][f] for v in range(len(rig))])
        poses = np.stack([joints[:14] for joints in gt[f].values()])
        pose = to_canonical(torch.as_tensor(poses, dtype=torch.float64))  # [P, 15, 3]
        pixels = project(pose[:, None], cameras).numpy()  # [P, V, 15, 2]
        near.append(_nearest_same_joint(evidence, pixels)[..., LIMB_JOINTS])
        mirrored.append(_nearest_same_joint(evidence, pixels[..., mirror, :])[..., LIMB_JOINTS])
    near, mirrored = np.concatenate(near).ravel(), np.concatenate(mirrored).ravel()
    median = float(np.median(near))
    assert median < 25.0, median  # measured: 14.3 px over the 12 limb joints
    # The sides are right: the mirrored pose lies much farther from its "same" joints.
    assert float(np.median(mirrored)) > 2 * median, float(np.median(mirrored))


def _nearest_px(evidence, points, joint: int | None) -> np.ndarray:
    """Per view and point of ``points [V, P, 2]``: the distance to the nearest centre
    candidate (``joint`` None) or keypoint candidate of ``joint`` in that view."""
    out = []
    for v in range(points.shape[0]):
        if joint is None:
            cand = evidence.centres[evidence.centre_view == v, :2]
        else:
            cand = evidence.keypoints[(evidence.keypoint_view == v) & (evidence.keypoint_joint
                                                                       == joint), :2]  # fmt: skip
        d = np.linalg.norm(points[v][:, None] - cand.double().numpy()[None], axis=-1)
        out.append(d.min(1) if d.shape[1] else np.full(points.shape[1], np.inf))
    return np.concatenate(out)


def test_parsed_shelf_centres_and_heads_lie_near_the_ground_truth(shelf):
    rig, views, gt = shelf
    cameras = rig.cameras.to(torch.float64)
    found = {"parsed": ([], []), "unparsed": ([], [])}
    for f in range(0, 301, 5):
        if not gt[f]:
            continue
        poses = torch.as_tensor(np.stack(list(gt[f].values())))  # shelf15
        roots = project(poses[:, 14], cameras).numpy()  # [V, P, 2]: the mid-hip
        heads = project((poses[:, 12] + poses[:, 13]) / 2, cameras).numpy()
        frames = [views[v][f] for v in range(len(rig))]
        for name, options in (("parsed", PARSED), ("unparsed", UNPARSED)):
            evidence = evidence_from_openpose(frames, **options)
            found[name][0].append(_nearest_px(evidence, roots, None))
            found[name][1].append(_nearest_px(evidence, heads, CANONICAL.index("head_centre")))
    (centre, head), (centre_0, head_0) = (
        [np.concatenate(x) for x in found[name]] for name in ("parsed", "unparsed")
    )
    # Every fifth frame, measured: the parsed people's centres are the MidHip candidates
    # of the people (median 22 px from the projected mid-hip, 75 % within 30 px, as all
    # MidHip candidates); the ear midpoint lies a median 18 px from the middle of Shelf's
    # head segment (84 % within 30 px), the left-ear candidates 27 px (57 %).
    assert np.median(centre) < 30 and np.mean(centre < 30) >= np.mean(centre_0 < 30) - 0.01
    assert np.median(head) < 22 and np.median(head) < 0.8 * np.median(head_0)
    assert np.mean(head < 30) > np.mean(head_0 < 30) + 0.15


def test_voxelpose_coco_predictions_convert(data_dir):
    preds = read_voxelpose_predictions(
        data_dir / "shelf" / "mmpose_tests_subset" / "pred_shelf_maskrcnn_hrnet_coco.pkl"
    )
    frames = sorted({f for f, _ in preds})
    for f in frames:
        evidence = evidence_from_voxelpose_predictions(preds, f, cameras=range(5))
        for v in range(5):
            pose = preds[(f, v)]
            kp, _, centres = evidence.view(v)
            assert kp.shape[0] == 15 * len(pose) and centres.shape[0] == len(pose)
            hips = (pose[:, COCO.index("left_hip"), :2] + pose[:, COCO.index("right_hip"), :2]) / 2
            np.testing.assert_allclose(centres[:, :2].double().numpy(), hips, rtol=1e-6)
        sk, _ = candidate_sigmas(evidence)
        assert sk.min() >= 0.5 * 12 * 2**0.5 - 1e-4 and sk.max() <= 2 * 12 * 2**0.5 + 1e-4
    missing = evidence_from_voxelpose_predictions(preds, frames[0], cameras=[0, 99])
    assert missing.num_views == 2 and not (missing.keypoint_view == 1).any()
