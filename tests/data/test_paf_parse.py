"""The greedy PAF parse of one view's BODY_25 candidates into people."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvgnn.data.paf_parse import PARSE_ORDER, parse_view
from mvgnn.data.readers import (
    BODY25_PAF_PAIRS,
    read_4dassoc_calibration,
    read_4dassoc_detection_views,
    read_skeletons,
)
from mvgnn.geometry import project
from mvgnn.skeletons import get_skeleton

BODY25 = get_skeleton("body25")
SHELF15 = get_skeleton("shelf15")


def two_people(offset: float = 300.0):
    """A view with two whole people side by side (every BODY_25 joint once each, person 0
    at x ~ 100, person 1 at x ~ 100 + offset): candidate rows alternate person 0, person 1;
    a same-person pair has PAF 0.9, a cross pair 0.3."""
    rng = np.random.default_rng(0)
    shift = np.array([[0.0, 0.0], [offset, 0.0]])
    joints = [np.column_stack([rng.uniform(0, 100, (2, 2)) + shift, [0.8, 0.7]]) for _ in range(25)]
    owner = [np.array([0, 1])] * 25
    pafs = [np.array([[0.9, 0.3], [0.3, 0.9]]) for _ in BODY25_PAF_PAIRS]
    return joints, pafs, owner


def test_parse_order_visits_every_paf_limb_once_along_the_body_tree():
    assert sorted(PARSE_ORDER) == sorted(BODY25_PAF_PAIRS) and len(PARSE_ORDER) == 26
    # Each limb after the first touches a joint that an earlier limb reached (a tree walk
    # from the neck), so a person grows from its trunk outwards.
    reached = set(PARSE_ORDER[0])
    for a, b in PARSE_ORDER[1:]:
        assert a in reached or b in reached, (a, b)
        reached |= {a, b}
    assert reached == set(range(25))


def test_two_people_are_separated_by_their_paf_scores():
    joints, pafs, owner = two_people()
    parse = parse_view(joints, pafs)
    assert parse.num_people == 2
    for j in range(25):
        # Person ids follow the parse (person 0 starts at the first neck-midhip pair).
        np.testing.assert_array_equal(parse.person[j], owner[j])
    np.testing.assert_array_equal(parse.people, np.array([[0] * 25, [1] * 25]))
    # Each person scores its 25 candidates and its 26 connections (24 tree + 2 redundant).
    np.testing.assert_allclose(parse.scores, [25 * 0.8 + 26 * 0.9, 25 * 0.7 + 26 * 0.9])


def test_greedy_takes_the_best_pair_first_and_each_candidate_once_per_limb():
    joints, pafs, _ = two_people()
    # On the neck-midhip limb, the cross pair (neck 0, midhip 1) now scores best: greedy
    # takes it, then the only pair left with both ends free is (neck 1, midhip 0).
    limb = BODY25_PAF_PAIRS.index((1, 8))
    pafs[limb] = np.array([[0.5, 0.95], [0.6, 0.1]])
    parse = parse_view(joints, pafs)
    neck, mid_hip = BODY25.index("neck"), BODY25.index("mid_hip")
    assert parse.person[neck][0] == parse.person[mid_hip][1]
    assert parse.person[neck][1] == parse.person[mid_hip][0]
    assert parse.person[neck][0] != parse.person[neck][1]


def test_fragments_merge_and_small_or_weak_people_are_dropped():
    joints = [np.array([[10.0 * j, 5.0 * j, 0.9]]) for j in range(25)]
    pafs = [np.ones((1, 1)) for _ in BODY25_PAF_PAIRS]
    assert parse_view(joints, pafs).num_people == 1
    # Without the neck-shoulder link the right arm starts a person of its own (at the
    # shoulder-elbow limb); the later shoulder-ear link joins it to the head: one person.
    no_link = list(pafs)
    no_link[BODY25_PAF_PAIRS.index((1, 2))] = np.zeros((1, 1))
    parse = parse_view(joints, no_link)
    assert parse.num_people == 1 and (parse.people >= 0).all()
    # Without the trunk link the upper body and the legs (mid-hip down) grow apart and no
    # later link joins them: two people.
    pafs[BODY25_PAF_PAIRS.index((1, 8))] = np.zeros((1, 1))
    parse = parse_view(joints, pafs)
    assert parse.num_people == 2
    legs = {8, 9, 10, 11, 12, 13, 14, 19, 20, 21, 22, 23, 24}
    for j in range(25):
        assert parse.person[j][0] == parse.person[8 if j in legs else 1][0]
    # A lone pair of candidates is too small a person (min_parts 3); a weak one too.
    lone = [np.zeros((0, 3)) for _ in range(25)]
    lone[2], lone[3] = np.array([[0.0, 0.0, 0.9]]), np.array([[0.0, 50.0, 0.9]])
    lone_pafs = [np.ones((len(lone[a]), len(lone[b]))) for a, b in BODY25_PAF_PAIRS]
    parse = parse_view(lone, lone_pafs)
    assert parse.num_people == 0 and parse.people.shape == (0, 25)
    assert parse.person[2].tolist() == [-1] and parse.person[0].shape == (0,)
    assert parse_view(lone, lone_pafs, min_parts=2).num_people == 1
    weak = [np.array([[10.0 * j, 5.0 * j, 0.05]]) for j in range(25)]
    low = [np.full((1, 1), 0.06) for _ in BODY25_PAF_PAIRS]
    assert parse_view(weak, low).num_people == 0  # mean score 0.11 < 0.4
    assert parse_view(weak, low, min_paf=0.1).num_people == 0  # no link at all


def test_bad_input_names_the_argument():
    joints, pafs, _ = two_people()
    with pytest.raises(ValueError, match="joints has 24 arrays"):
        parse_view(joints[:24], pafs)
    with pytest.raises(ValueError, match="pafs has 25 matrices"):
        parse_view(joints, pafs[:25])
    pafs[3] = np.ones((2, 3))
    with pytest.raises(ValueError, match=r"pafs\[3\] \(joints 8-9\) has shape \(2, 3\)"):
        parse_view(joints, pafs)


# --- the real files -------------------------------------------------------------------------
LABELLED = [(BODY25.index(name), SHELF15.index(name)) for name in SHELF15.joints if name in
            BODY25.joints]  # fmt: skip


def test_real_shelf_people_are_pure_and_cover_the_detections(data_dir):
    root = data_dir / "shelf" / "4d_association"
    rig = read_4dassoc_calibration(root / "calibration.json")
    views = read_4dassoc_detection_views(root / "detection", rig)
    gt = read_skeletons(root / "gt.txt")
    cameras = rig.cameras.to(torch.float64)
    purity, grouped = [], []
    for f in range(0, 301, 3):
        ids = sorted(gt[f])
        if not ids:
            continue
        poses = torch.as_tensor(np.stack([gt[f][i] for i in ids]))  # [P, 15, 3]
        pixels = project(poses.reshape(-1, 3), cameras).view(-1, len(ids), 15, 2).numpy()
        for v, frame in enumerate([view[f] for view in views]):
            parse = parse_view(frame.joints, frame.pafs)
            # A candidate's actor: the actor whose projected joint of that type is within
            # 40 px (-1 none).
            label = {}
            for b, s in LABELLED:
                d = np.linalg.norm(frame.joints[b][:, None, :2] - pixels[v][None, :, s], axis=-1)
                for r in range(len(frame.joints[b])):
                    k = int(np.argmin(d[r])) if d.shape[1] else -1
                    label[b, r] = ids[k] if k >= 0 and d[r, k] < 40 else -1
                    if label[b, r] >= 0:
                        grouped.append(parse.person[b][r] >= 0)
            for row in parse.people:
                actors = [label[b, row[b]] for b, _ in LABELLED if row[b] >= 0]
                actors = np.array([a for a in actors if a >= 0])
                if actors.size >= 3:
                    purity.append(np.mean(actors == np.bincount(actors).argmax()))
    purity = np.array(purity)
    # Measured on every third frame: mean purity 0.99, 5 % of people with a foreign joint,
    # 99.5 % of the candidates near an actor's joint grouped.
    assert purity.mean() > 0.97 and (purity < 1).mean() < 0.1, purity.mean()
    assert np.mean(grouped) > 0.97, np.mean(grouped)
