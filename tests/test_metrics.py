"""Metrics on hand-made cases with known values, and the end-to-end reference check: scoring
4D-Association's own Shelf output against its ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from mvgnn.metrics import (
    AP_THRESHOLDS_MM,
    SHELF_PCP_LIMBS,
    MatchingScores,
    average_precision,
    centre_ap,
    match_to_ground_truth,
    matching_scores,
    matching_scores_from_labels,
    pairs_from_edge_index,
    pose_ap,
    same_person_pairs,
    shelf_pcp3d,
)
from mvgnn.skeletons import get_mapping

EPS = 1e-5  # VoxelPose's denominators carry + 1e-5


def _person(offset=(0.0, 0.0, 0.0), joints=15, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-300, 300, size=(joints, 3)) + np.array([0, 0, 1000.0]) + offset


def _shelf_actor(x=0.0, y=0.0) -> np.ndarray:
    """A standing Shelf-14 actor with simple limb lengths (mm)."""
    pose = np.array(
        [
            [-100, 0, 0], [-100, 0, 400], [-100, 0, 850], [100, 0, 850], [100, 0, 400],
            [100, 0, 0], [-250, 0, 900], [-250, 0, 1150], [-200, 0, 1400], [200, 0, 1400],
            [250, 0, 1150], [250, 0, 900], [0, 0, 1500], [0, 0, 1720],
        ],
        dtype=np.float64,
    )  # fmt: skip
    return pose + np.array([x, y, 0.0])


# --- VoxelPose AP -----------------------------------------------------------------------------


def test_perfect_predictions_give_voxelpose_ap_of_100():
    gts = [np.stack([_person((0, 0, 0), seed=1), _person((2000, 0, 0), seed=2)]) for _ in range(3)]
    result = pose_ap([g.copy() for g in gts], [np.array([0.9, 0.4])] * 3, gts)
    n = 6
    # all true positives: precision n / (n + eps), recall n / (n + eps), AP their product
    expected_ap = 100 * (n / (n + EPS)) ** 2
    assert result.ap == pytest.approx((expected_ap,) * 6, rel=1e-12)
    assert result.recall == pytest.approx((100 * n / (n + EPS),) * 6, rel=1e-12)
    assert result.mean_ap == pytest.approx(100, abs=1e-2)
    assert result.mpjpe == 0.0 and result.recall_500 == 100.0
    assert (result.num_predictions, result.num_ground_truth) == (6, 6)


@pytest.mark.parametrize(("shift", "first_hit"), [(50.0, 75.0), (49.99, 50.0), (25.0, 50.0)])
def test_a_shifted_prediction_flips_exactly_at_the_threshold(shift, first_hit):
    gt = _person()
    # every joint off by (shift, 0, 0): the MPJPE is exactly `shift`; a hit needs error < t
    result = pose_ap([gt[None] + [shift, 0, 0]], [[1.0]], [gt[None]])
    for t, ap, rec in zip(result.thresholds, result.ap, result.recall, strict=True):
        hit = t >= first_hit
        assert ap == pytest.approx(100 * (1 / (1 + EPS)) ** 2 if hit else 0.0)
        assert rec == pytest.approx(100 / (1 + EPS) if hit else 0.0)
    assert result.mpjpe == pytest.approx(shift)


def test_false_positives_lower_ap_but_not_recall_and_score_order_matters():
    gt = _person()[None]
    good, bad = gt[0], gt[0] + [0, 0, 1000.0]
    fp_first = pose_ap([np.stack([good, bad])], [[0.2, 0.9]], [gt])
    tp_first = pose_ap([np.stack([good, bad])], [[0.9, 0.2]], [gt])
    alone = pose_ap([good[None]], [[0.5]], [gt])
    # FP ranked first: precision at the hit is 1 / 2 -> AP about 50, recall unchanged
    assert fp_first.ap[0] == pytest.approx(100 * (1 / (1 + EPS)) * (1 / (2 + EPS)))
    assert fp_first.recall == pytest.approx(alone.recall)
    assert tp_first.ap == pytest.approx(alone.ap)
    assert fp_first.ap[0] < tp_first.ap[0]


def test_average_precision_by_hand():
    # by score: TP (gt 0), FP (far), TP (gt 1), duplicate of gt 0 -> FP; 3 people
    errors = [10.0, 900.0, 20.0, 5.0]
    scores = [0.9, 0.8, 0.7, 0.6]
    gt_ids = [0, 2, 1, 0]
    ap, recall = average_precision(errors, scores, gt_ids, 3, threshold=50.0)
    p1, p3 = 1 / (1 + EPS), 2 / (3 + EPS)
    r1, r3 = 1 / (3 + EPS), 2 / (3 + EPS)
    # envelope: max precision at or after each rank -> [p1, p3, p3, 2/4]
    assert ap == pytest.approx(r1 * p1 + (r3 - r1) * p3, rel=1e-12)
    assert recall == pytest.approx(r3, rel=1e-12)
    # the same list shuffled, scores kept: the result depends on scores only
    order = [2, 0, 3, 1]
    shuffled = average_precision(
        np.take(errors, order), np.take(scores, order), np.take(gt_ids, order), 3, 50.0
    )
    assert shuffled == pytest.approx((ap, recall), rel=1e-12)


def test_average_precision_with_nothing_predicted_is_zero():
    assert average_precision([], [], [], 4, 25.0) == (0.0, 0.0)


def test_mpjpe_takes_the_first_match_by_score_within_500():
    gt = _person()[None]
    preds = np.stack([gt[0] + [20.0, 0, 0], gt[0] + [10.0, 0, 0], gt[0] + [600.0, 0, 0]])
    result = pose_ap([preds], [[0.9, 0.5, 0.95]], [gt])
    assert result.mpjpe == pytest.approx(20.0)  # the 600 mm one is not matched, 10 comes late
    assert result.recall_500 == 100.0
    far = pose_ap([preds[2:]], [[1.0]], [gt])
    assert far.recall_500 == 0.0 and far.mpjpe == float("inf")


def test_frames_without_ground_truth_are_skipped_like_voxelpose():
    gt = _person()[None]
    empty = np.zeros((0, 15, 3))
    with_extra = pose_ap([gt.copy(), gt + 5000], [[1.0], [1.0]], [gt, empty])
    alone = pose_ap([gt.copy()], [[1.0]], [gt])
    assert with_extra.ap == alone.ap and with_extra.num_predictions == 1


def test_visibility_mask_and_nan_ground_truth_joints_are_left_out():
    gt = _person()
    pred = gt.copy()
    pred[3] += [0, 0, 5000.0]
    vis = np.ones((1, 15), bool)
    vis[0, 3] = False
    masked = pose_ap([pred[None]], [[1.0]], [gt[None]], visible=[vis])
    gt_nan = gt.copy()
    gt_nan[3] = np.nan
    nan_gt = pose_ap([pred[None]], [[1.0]], [gt_nan[None]])
    plain = pose_ap([pred[None]], [[1.0]], [gt[None]])
    assert masked.mpjpe == 0.0 and nan_gt.mpjpe == 0.0
    assert plain.mpjpe == pytest.approx(5000 / 15)


def test_dict_ground_truth_equals_array_ground_truth():
    a, b = _person(seed=3), _person((1500, 0, 0), seed=4)
    preds = [np.stack([b + 30, a + np.array([0, 60, 0])])]
    as_array = pose_ap(preds, [[0.3, 0.8]], [np.stack([a, b])])
    as_dict = pose_ap(preds, [[0.3, 0.8]], [{7: a, 2: b}])
    assert as_array == as_dict


def test_match_to_ground_truth_picks_the_nearest_person():
    a, b = _person(seed=5), _person((1000, 0, 0), seed=6)
    index, err = match_to_ground_truth(np.stack([b + 10, a]), np.stack([a, b]))
    assert index.tolist() == [1, 0]
    assert err == pytest.approx([np.sqrt(300.0), 0.0])


def test_missing_predicted_joints_never_match():
    gt = _person()
    pred = gt.copy()
    pred[0] = np.nan
    result = pose_ap([pred[None]], [[1.0]], [gt[None]])
    assert result.ap == (0.0,) * 6 and result.recall_500 == 0.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"scores": [[1.0, 2.0]]}, "2 scores for 1 predictions"),
        ({"scores": [[np.nan]]}, "finite"),
        ({"ground_truth": [np.zeros((0, 15, 3))]}, "no ground-truth person"),
        ({"scores": [[1.0], [1.0]]}, "frame counts differ"),
        ({"predictions": [np.zeros((1, 14, 3))]}, "14 joints, ground truth 15"),
    ],
)
def test_pose_ap_rejects_bad_input(kwargs, message):
    gt = _person()[None]
    args = {"predictions": [gt.copy()], "scores": [[1.0]], "ground_truth": [gt]} | kwargs
    with pytest.raises(ValueError, match=message):
        pose_ap(**args)


def test_detection_result_prints_as_a_table_and_flattens():
    gt = _person()[None]
    result = pose_ap([gt + np.array([30.0, 0, 0])], [[1.0]], [gt])
    text = str(result)
    assert "threshold (mm)" in text and "AP (%)" in text and "recall@500" in text
    flat = result.as_dict()
    assert flat["AP@25"] == 0.0 and flat["AP@50"] > 99.9
    assert flat["mAP"] == pytest.approx(np.mean(result.ap))
    assert len(flat) == 2 * len(AP_THRESHOLDS_MM) + 4


def test_centre_ap_on_points():
    gt = np.array([[0.0, 0.0, 900.0], [2000.0, 0.0, 900.0]])
    pred = gt + np.array([[30.0, 40.0, 0.0], [0.0, 0.0, 0.0]])  # 50 mm and 0 mm off
    result = centre_ap([pred], [[0.9, 0.8]], [gt])
    assert result.name == "centre"
    assert result.recall[0] == pytest.approx(100 * 1 / (2 + EPS))  # 25 mm: one of two
    assert result.recall[1] == pytest.approx(100 * 1 / (2 + EPS))  # 50 mm is not < 50
    assert result.recall[2] == pytest.approx(100 * 2 / (2 + EPS))
    assert result.mpjpe == pytest.approx(25.0)
    as_dict = centre_ap([pred], [[0.9, 0.8]], [{0: gt[0], 1: gt[1]}])
    assert as_dict.ap == result.ap


# --- Shelf PCP3D ------------------------------------------------------------------------------


def test_pcp_perfect_predictions_score_100():
    gts = [{0: _shelf_actor(), 1: _shelf_actor(2000), 2: _shelf_actor(0, 2000)}] * 2
    preds = [np.stack([_shelf_actor(0, 2000), _shelf_actor(), _shelf_actor(2000)])] * 2
    result = shelf_pcp3d(preds, gts)
    assert result.per_actor == {0: 100.0, 1: 100.0, 2: 100.0}
    assert result.average == 100.0 and result.recall_500 == 100.0
    assert result.frames == {0: 2, 1: 2, 2: 2}
    assert result.per_actor_limb[1] == (100.0,) * 10


@pytest.mark.parametrize(("shift", "correct"), [(400.0, True), (400.5, False)])
def test_pcp_limb_flips_exactly_at_half_its_length(shift, correct):
    gt = _shelf_actor()  # right lower leg: ankle (0) to knee (1), 400 mm
    pred = gt.copy()
    pred[0] += [shift, 0, 0]  # mean end-point error shift / 2 against 0.5 * 400
    result = shelf_pcp3d([pred[None]], [{0: gt}], average_over=(0,))
    assert result.per_actor_limb[0][0] == (100.0 if correct else 0.0)
    assert result.per_actor[0] == (100.0 if correct else 90.0)


def test_pcp_torso_uses_the_hip_centre():
    gt = _shelf_actor()
    pred = gt.copy()
    pred[2] += [-1000.0, 0, 0]  # hips spread apart, their centre stays
    pred[3] += [1000.0, 0, 0]
    limbs = dict(zip([n for n, _, _ in SHELF_PCP_LIMBS], range(10), strict=True))
    result = shelf_pcp3d([pred[None]], [{0: gt}], average_over=(0,))
    per_limb = result.per_actor_limb[0]
    assert per_limb[limbs["torso"]] == 100.0
    assert per_limb[limbs["right upper leg"]] == 0.0 and per_limb[limbs["left upper leg"]] == 0.0
    assert result.per_group["torso"][0] == 100.0


def test_pcp_frame_without_predictions_scores_zero_for_present_actors():
    gt = {0: _shelf_actor()}
    result = shelf_pcp3d([_shelf_actor()[None], np.zeros((0, 14, 3))], [gt, gt], average_over=(0,))
    assert result.per_actor[0] == 50.0 and result.frames[0] == 2
    assert result.recall_500 == 50.0


def test_pcp_one_prediction_may_serve_several_actors():
    # VoxelPose takes, per actor, its nearest prediction, without exclusivity
    gts = [{0: _shelf_actor(), 1: _shelf_actor(3000)}]
    result = shelf_pcp3d([_shelf_actor()[None]], gts)
    assert result.per_actor == {0: 100.0, 1: 0.0}
    assert result.averaged_actors == (0, 1) and result.average == 50.0


def test_pcp_average_is_over_actors_0_1_2_only():
    gts = [
        {0: _shelf_actor(), 1: _shelf_actor(2000), 2: _shelf_actor(0, 2000), 3: _shelf_actor(5000)}
    ]
    preds = [np.stack([_shelf_actor(), _shelf_actor(2000), _shelf_actor(0, 2000)])]
    result = shelf_pcp3d(preds, gts)
    assert result.per_actor[3] == 0.0
    assert result.average == 100.0 and result.averaged_actors == (0, 1, 2)
    assert "average over actors 0, 1, 2: 100.0" in str(result)


def test_pcp_array_ground_truth_with_absent_rows():
    absent = np.full((14, 3), np.nan)
    gt_array = [np.stack([_shelf_actor(), absent, _shelf_actor(2000)])]
    preds = [np.stack([_shelf_actor(2000), _shelf_actor()])]
    result = shelf_pcp3d(preds, gt_array)
    assert set(result.per_actor) == {0, 2} and result.average == 100.0


def test_pcp_missing_predicted_joint_makes_its_limbs_wrong():
    gt = _shelf_actor()
    pred = gt.copy()
    pred[13] = np.nan  # top head
    result = shelf_pcp3d([pred[None]], [{0: gt}], average_over=(0,))
    assert result.per_actor[0] == 90.0
    assert result.per_group["head"][0] == 0.0


def test_pcp_rejects_bad_input():
    with pytest.raises(ValueError, match=r"predictions, frame 0: shape \(1, 15, 3\)"):
        shelf_pcp3d([np.zeros((1, 15, 3))], [{0: _shelf_actor()}])
    partial = _shelf_actor()
    partial[4] = np.nan
    with pytest.raises(ValueError, match="frame 0, actor 0: NaN joints"):
        shelf_pcp3d([_shelf_actor()[None]], [{0: partial}])
    with pytest.raises(ValueError, match="none of the actors"):
        shelf_pcp3d([_shelf_actor()[None]], [{5: _shelf_actor()}])


def _score_4da(data_dir, mapping_name: str):
    from mvgnn.data.readers.four_d_association import read_skeletons

    folder = data_dir / "shelf" / "4d_association"
    gt = read_skeletons(folder / "gt.txt")  # 15 joints: Shelf-14 + mid-hip
    skel = read_skeletons(folder / "skel.txt")  # SKEL19, missing joints stored as (0, 0, 0)
    assert len(gt) == len(skel) == 301
    to_shelf = get_mapping(mapping_name)
    preds = [to_shelf(np.stack(list(frame.values()))) for frame in skel]
    return shelf_pcp3d(preds, [{k: v[:14] for k, v in frame.items()} for frame in gt])


def test_reference_4d_association_skel_scores_its_published_pcp(data_dir):
    result = _score_4da(data_dir, "skel19_to_shelf14_4da")
    per_actor = [round(result.per_actor[a], 1) for a in (0, 1, 2)]
    assert per_actor == [99.7, 91.4, 97.7]
    assert round(result.average, 1) == 96.3


def test_reference_4d_association_skel_through_coco2shelf3D(data_dir):
    # SKEL19 -> COCO-17 by joint name, then VoxelPose's head. Measured: 99.7 / 90.3 / 98.3,
    # average 96.1. An issue quotes 95.5: the one variant found to give it (95.52) puts
    # SKEL19's neck in place of the COCO ear centre, which this name-based mapping does not.
    result = _score_4da(data_dir, "skel19_to_shelf14_voxelpose")
    assert [round(result.per_actor[a], 1) for a in (0, 1, 2)] == [99.7, 90.3, 98.3]
    assert round(result.average, 1) == 96.1


# --- matching (MMG edges) ---------------------------------------------------------------------


def test_matching_scores_from_labels_by_hand():
    true = [0, 0, 1, 1, -1]  # pairs (0, 1), (2, 3); node 4 is nobody
    pred = [0, 0, 0, 1, 1]  # pairs (0, 1), (0, 2), (1, 2), (3, 4)
    scores = matching_scores_from_labels(pred, true)
    assert (scores.true_positives, scores.false_positives, scores.false_negatives) == (1, 3, 1)
    assert scores.precision == 25.0 and scores.recall == 50.0
    assert scores.f1 == pytest.approx(100 / 3)


def test_pairs_from_edge_index_are_unordered_and_filtered():
    edge_index = np.array([[0, 1, 1, 2, 3], [1, 0, 2, 1, 0]])
    keep = np.array([True, True, False, False, True])
    assert pairs_from_edge_index(edge_index, keep) == {(0, 1), (0, 3)}
    assert pairs_from_edge_index(edge_index) == {(0, 1), (1, 2), (0, 3)}
    assert same_person_pairs([2, -1, 2, 2]) == {(0, 2), (0, 3), (2, 3)}


def test_matching_scores_add_over_frames_and_handle_empty_sets():
    a = matching_scores([(0, 1)], [(1, 0)])
    b = matching_scores([(2, 3)], [(0, 1)])
    total = a + b
    assert total == MatchingScores(1, 1, 1) and total.f1 == 50.0
    empty = matching_scores([], [])
    assert (empty.precision, empty.recall, empty.f1) == (100.0, 100.0, 100.0)
    missed = matching_scores([], [(0, 1)])
    assert (missed.precision, missed.recall, missed.f1) == (100.0, 0.0, 0.0)
    assert "precision" in str(total)
    with pytest.raises(ValueError, match="pair 0 joins node 1 to itself"):
        matching_scores([(1, 1)], [])
