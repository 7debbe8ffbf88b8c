"""The detector's joints canonical15 lacks, triangulated from the people's 2D detections."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvgnn.data.pose_bank import load_pose_bank
from mvgnn.data.readers import load_shipped_rig
from mvgnn.data.synthetic import capture_space_from_cameras
from mvgnn.geometry import project
from mvgnn.models.detector_joints import DetectorJoints
from mvgnn.skeletons import get_skeleton

BODY25 = get_skeleton("body25")
CANONICAL = get_skeleton("canonical15")


@pytest.fixture(scope="module")
def scene():
    """Two people of the pose bank in the Shelf rig (float64), as BODY_25 in 3D: the
    canonical joints by name, the face and feet made up around the head and the ankles."""
    rig = load_shipped_rig("shelf")
    cameras = rig.cameras.to(torch.float64)
    centre, _ = capture_space_from_cameras(rig.cameras)
    bank = np.asarray(load_pose_bank().poses, dtype=np.float64)
    rng = np.random.default_rng(0)
    people = []
    for k, offset in enumerate(([-600.0, 0.0], [700.0, 300.0])):
        pose = bank[100 + 50 * k].copy()
        pose[:, :2] += centre[:2].numpy() + offset - pose[2, :2]
        body = np.full((BODY25.num_joints, 3), np.nan)
        for j, name in enumerate(CANONICAL.joints):
            if name in BODY25.joints:
                body[BODY25.index(name)] = pose[j]
        body[BODY25.index("neck")] = pose[0]
        body[BODY25.index("mid_hip")] = pose[2]
        for j in range(BODY25.num_joints):  # the rest near the head (j < 19) or the feet
            if np.isnan(body[j]).any():
                near = (
                    pose[1]
                    if j < 19
                    else pose[CANONICAL.index("left_ankle" if j < 22 else "right_ankle")]
                )
                body[j] = near + rng.normal(0, 60, 3)
        people.append((pose, body))
    return cameras, people


def detections(cameras, bodies, drop=()):
    """Per view the people's exact BODY_25 pixels, score 0.9; ``drop``: (view, person) left out."""
    out = []
    for v in range(len(cameras.K)):
        pix = project(torch.as_tensor(np.stack(bodies)), cameras[v]).numpy()
        rows = [np.c_[pix[p], np.full(BODY25.num_joints, 0.9)]
                for p in range(len(bodies)) if (v, p) not in drop]  # fmt: skip
        out.append(np.stack(rows) if rows else np.zeros((0, BODY25.num_joints, 3)))
    return out


def test_exact_detections_give_the_joints_back(scene):
    cameras, people = scene
    poses = np.stack([p for p, _ in people])
    bodies = [b for _, b in people]
    found, confidence = DetectorJoints("body25")(poses, cameras, detections(cameras, bodies))
    np.testing.assert_allclose(found, np.stack(bodies), atol=1e-4)
    np.testing.assert_allclose(confidence, 0.9)


def test_each_person_takes_its_own_detection_in_any_order_and_strays_are_ignored(scene):
    cameras, people = scene
    poses = np.stack([p for p, _ in people])
    bodies = [b for _, b in people]
    views = detections(cameras, bodies, drop={(0, 1), (3, 0)})
    stray = views[2][0].copy()
    stray[:, :2] = stray[:, :2] * 0.2 + 5.0  # a detection of nobody found
    views[2] = np.stack([stray, views[2][1], views[2][0]])  # shuffled, with the stray
    found, _ = DetectorJoints("body25")(poses, cameras, views)
    np.testing.assert_allclose(found, np.stack(bodies), atol=1e-4)


def test_a_joint_seen_in_one_view_is_not_found_and_an_outlier_view_is_dropped(scene):
    cameras, people = scene
    poses = np.stack([p for p, _ in people])
    bodies = [b for _, b in people]
    views = detections(cameras, bodies)
    nose = BODY25.index("nose")
    for v in range(1, 5):
        views[v][0, nose, 2] = 0.0  # person 0's nose only in view 0
    views[4][1, BODY25.index("left_heel"), :2] += 60.0  # person 1's heel wrong in one view
    found, confidence = DetectorJoints("body25")(poses, cameras, views)
    assert np.isnan(found[0, nose]).all() and confidence[0, nose] == 0
    np.testing.assert_allclose(found[1, BODY25.index("left_heel")],
                               bodies[1][BODY25.index("left_heel")], atol=1e-4)  # fmt: skip


def test_no_people_and_bad_settings():
    rig = load_shipped_rig("shelf")
    found, confidence = DetectorJoints("coco17")(np.zeros((0, 15, 3)), rig.cameras, [])
    assert found.shape == (0, 17, 3) and confidence.shape == (0, 17)
    with pytest.raises(ValueError, match="lacks the limb joints"):
        DetectorJoints("cmu_asf31")
    with pytest.raises(ValueError, match="threshold_px"):
        DetectorJoints("body25", threshold_px=0)
