"""4D-Association detections and skeletons, on the real Shelf files and on broken copies."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
import torch

from mvgnn.data.readers import (
    BODY25_PAF_PAIRS,
    ReaderError,
    read_4dassoc_calibration,
    read_4dassoc_detection_views,
    read_actors_gt,
    read_openpose_detections,
    read_skeletons,
    read_skeletons_with_confidence,
    read_voxelpose_calibration,
)
from mvgnn.geometry.projection import project

FOUR_D = "shelf/4d_association"
SHELF_SIZE = (1032, 776)
# Shelf-14 joint -> BODY_25 joint, for the limbs both have (ankles .. wrists).
SHELF14_TO_BODY25 = {0: 11, 1: 10, 2: 9, 3: 12, 4: 13, 5: 14, 6: 4, 7: 3, 8: 2, 9: 5, 10: 6, 11: 7}


# --- a writer of the format, to build small files with known content ------------------------
def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _write_detections(path, frames, skel_type=4):
    """``frames``: list of (joints: 25 arrays [n, 3] normalised, pafs: 26 arrays [n_a, n_b])."""
    lines = [f"{skel_type}\t{len(frames)}"]
    for joints, pafs in frames:
        for cand in joints:
            lines.append(str(len(cand)))
            lines.extend(_fmt(row) for row in cand.T)
        for paf in pafs:
            lines.extend(_fmt(row) for row in paf)
    path.write_text("\n".join(lines) + "\n")


def _frame(rng, counts):
    """A frame with ``counts[j]`` random candidates for joint ``j`` and matching PAFs."""
    joints = [rng.random((int(n), 3)) for n in counts]
    pafs = [rng.random((len(joints[a]), len(joints[b]))) for a, b in BODY25_PAF_PAIRS]
    return joints, pafs


def _random_frames(rng, n_frames=3):
    return [_frame(rng, rng.integers(0, 4, size=25)) for _ in range(n_frames)]


def test_detections_round_trip_and_pixel_scaling(tmp_path):
    rng = np.random.default_rng(0)
    frames = _random_frames(rng)
    path = tmp_path / "0.txt"
    _write_detections(path, frames)
    read = read_openpose_detections(path, (640, 480))
    assert len(read) == len(frames)
    for (joints, pafs), got in zip(frames, read, strict=True):
        for cand, g in zip(joints, got.joints, strict=True):
            assert g.shape == (len(cand), 3) and g.dtype == np.float64
            # x / (W - 1), y / (H - 1) in the file, pixels out.
            np.testing.assert_allclose(g, cand * [639.0, 479.0, 1.0], rtol=1e-15)
        for paf, g in zip(pafs, got.pafs, strict=True):
            np.testing.assert_array_equal(g, paf)
    assert got.paf_pairs == BODY25_PAF_PAIRS


def _truncate_after(path, n_tokens):
    """Keep the first ``n_tokens`` whitespace tokens of ``path``."""
    data = path.read_bytes()
    ends = [m.end() for m in re.finditer(rb"\S+", data)]
    path.write_bytes(data[: ends[n_tokens - 1]] + b"\n")


def test_detections_truncated_name_file_frame_and_joint(tmp_path):
    rng = np.random.default_rng(1)
    counts = rng.integers(0, 4, size=25)
    counts[3] = 2  # frame 1, joint 3 has two candidates
    frames = [_frame(rng, rng.integers(0, 4, size=25)), _frame(rng, counts)]
    path = tmp_path / "3.txt"
    _write_detections(path, frames)
    # Count the tokens up to frame 1, joint 3's matrix, and cut inside it.
    per_frame0 = sum(1 + 3 * len(c) for c in frames[0][0]) + sum(p.size for p in frames[0][1])
    before = 2 + per_frame0 + sum(1 + 3 * len(c) for c in frames[1][0][:3]) + 1
    _truncate_after(path, before + 4)
    with pytest.raises(
        ReaderError, match=r"3\.txt: line \d+: file ends early: frame 1, joint 3: 3 x 2 candidate"
    ):
        read_openpose_detections(path, (640, 480))


def test_detections_truncated_in_paf_names_the_limb(tmp_path):
    rng = np.random.default_rng(2)
    # Frame 1: every joint has one candidate, so every PAF matrix is 1 x 1.
    frames = [_frame(rng, rng.integers(0, 4, size=25)), _frame(rng, np.ones(25))]
    path = tmp_path / "1.txt"
    _write_detections(path, frames)
    _truncate_after(path, len(path.read_text().split()) - 1)  # drop the last PAF value
    with pytest.raises(
        ReaderError, match=r"1\.txt: line \d+: file ends early: frame 1, PAF 25 \(joints 11-24\)"
    ):
        read_openpose_detections(path, (640, 480))


def test_detections_bad_token_header_and_trailing_data(tmp_path):
    rng = np.random.default_rng(3)
    counts = rng.integers(0, 4, size=25)
    counts[0] = 1
    frames = [_frame(rng, counts)]
    path = tmp_path / "2.txt"
    _write_detections(path, frames)
    text = path.read_text()
    lines = text.split("\n")
    lines[2] = "0.5x"  # frame 0, joint 0: its x row
    path.write_text("\n".join(lines))
    with pytest.raises(
        ReaderError, match=r"2\.txt: line 3: frame 0, joint 0: .*'0\.5x' is not a finite number"
    ):
        read_openpose_detections(path, (640, 480))
    path.write_text(text.replace("4\t1", "5\t1", 1))
    with pytest.raises(ReaderError, match=r"2\.txt: line 1: skeleton type 5, expected 4"):
        read_openpose_detections(path, (640, 480))
    path.write_text(text + "0.1 0.2\n")
    with pytest.raises(
        ReaderError, match=r"2\.txt: line \d+: 2 token\(s\) left after the 1 frames"
    ):
        read_openpose_detections(path, (640, 480))
    path.write_text(text.replace("4\t1", "4\t2", 1))
    with pytest.raises(
        ReaderError, match=r"2\.txt: line \d+: file ends early: frame 1, joint 0: candidate count"
    ):
        read_openpose_detections(path, (640, 480))


def test_real_detections_parse_fast_and_lie_in_the_image(data_dir):
    rig = read_4dassoc_calibration(data_dir / FOUR_D / "calibration.json")
    start = time.perf_counter()
    views = read_4dassoc_detection_views(data_dir / FOUR_D / "detection", rig)
    elapsed = time.perf_counter() - start
    assert elapsed < 2.0, f"5 x 301 frames took {elapsed:.2f} s"
    assert [len(v) for v in views] == [301] * 5
    for view in views:
        for frame in view:
            assert len(frame.joints) == 25 and len(frame.pafs) == 26
            for paf, (a, b) in zip(frame.pafs, BODY25_PAF_PAIRS, strict=True):
                assert paf.shape == (len(frame.joints[a]), len(frame.joints[b]))
            cand = np.concatenate(frame.joints)
            assert (cand[:, 0] >= 0).all() and (cand[:, 0] <= SHELF_SIZE[0] - 1).all()
            assert (cand[:, 1] >= 0).all() and (cand[:, 1] <= SHELF_SIZE[1] - 1).all()
            assert ((cand[:, 2] >= 0) & (cand[:, 2] < 1.5)).all()  # OpenPose scores: ~[0, 1]
    # Read independently: the first candidate of joint 0, frame 0, view 0 (lines 2-5).
    lines = (data_dir / FOUR_D / "detection" / "0.txt").read_text().split("\n")
    assert lines[0].split() == ["4", "301"] and int(lines[1]) == len(views[0][0].joints[0])
    first = [float(lines[i].split()[0]) for i in (2, 3, 4)]
    np.testing.assert_allclose(views[0][0].joints[0][0], np.multiply(first, [1031, 775, 1]))


def test_real_detection_truncated_copy(data_dir, tmp_path):
    original = data_dir / FOUR_D / "detection" / "4.txt"
    frames = read_openpose_detections(original, SHELF_SIZE)
    # Tokens per frame: 25 counts, 3 n per joint, n_a n_b per PAF; frame k starts after these.
    sizes = [25 + 3 * sum(map(len, f.joints)) + sum(p.size for p in f.pafs) for f in frames]
    starts = 2 + np.cumsum([0, *sizes])
    path = tmp_path / "4.txt"
    path.write_bytes(original.read_bytes())
    cut = int(starts[-1] * 0.6)
    _truncate_after(path, cut)
    with pytest.raises(ReaderError) as info:
        read_openpose_detections(path, SHELF_SIZE)
    message = str(info.value)
    lines = len(path.read_text().rstrip().split("\n"))
    assert message.startswith(f"{path}: line {lines}: file ends early")
    frame = int(re.search(r"frame (\d+), (joint|PAF) \d+", message)[1])
    assert starts[frame] <= cut < starts[frame + 1]


def test_projected_ground_truth_meets_the_detections(data_dir):
    """GT joints land a median ~15 px from the nearest OpenPose candidate (data README)."""
    rig = read_4dassoc_calibration(data_dir / FOUR_D / "calibration.json", dtype=torch.float64)
    views = read_4dassoc_detection_views(data_dir / FOUR_D / "detection", rig)
    gt = read_skeletons(data_dir / FOUR_D / "gt.txt")
    shelf = list(SHELF14_TO_BODY25)
    dists = []
    for f in range(0, 301, 5):
        for joints in gt[f].values():
            px = project(torch.from_numpy(joints[shelf]), rig.cameras).numpy()  # [V, 12, 2]
            for v, view in enumerate(views):
                for i, b in enumerate(SHELF14_TO_BODY25.values()):
                    cand = view[f].joints[b]
                    if len(cand):
                        dists.append(np.linalg.norm(cand[:, :2] - px[v, i], axis=1).min())
    dists = np.asarray(dists)
    assert len(dists) > 3000
    assert np.median(dists) < 25.0
    assert (dists < 50).mean() > 0.8


# --- skeletons -----------------------------------------------------------------------------
def test_ground_truth_skeletons(data_dir):
    gt = read_skeletons(data_dir / FOUR_D / "gt.txt")
    assert len(gt) == 301
    ids = set()
    for frame in gt:
        ids |= set(frame)
        for joints in frame.values():
            assert joints.shape == (15, 3) and joints.dtype == np.float64
            # The matrix is 4 x J row-major: joint 14 is the mid-hip, the mean of the hips.
            np.testing.assert_allclose(joints[14], joints[[2, 3]].mean(0), atol=0.01)
            # mm: the top of the head (13) stands 1.3-2.1 m above the lower ankle.
            assert 1300 < joints[13, 2] - joints[[0, 5], 2].min() < 2100
    assert ids == {0, 1, 2, 3}
    assert sum(len(f) for f in gt) == 510


def test_ground_truth_equals_actors_gt_mat(data_dir):
    """mmpose's 3-frame actorsGT.mat holds gt.txt frames 0 and 1 as its frames 1 and 2."""
    gt = read_skeletons(data_dir / FOUR_D / "gt.txt")
    mat = read_actors_gt(data_dir / "shelf/mmpose_tests_subset/actorsGT.mat")
    for k in (1, 2):
        assert set(mat[k]) == set(gt[k - 1])
        for actor, joints in mat[k].items():
            # gt.txt prints 6 significant digits of metres: agreement to 0.01 mm.
            np.testing.assert_allclose(gt[k - 1][actor][:14], joints, atol=0.01)


def test_4dassoc_own_skeletons_with_confidence(data_dir):
    skel = read_skeletons_with_confidence(data_dir / FOUR_D / "skel.txt")
    plain = read_skeletons(data_dir / FOUR_D / "skel.txt")
    assert len(skel) == len(plain) == 301
    for frame, frame_plain in zip(skel, plain, strict=True):
        assert set(frame) == set(frame_plain)
        for pid, (joints, conf) in frame.items():
            assert joints.shape == (19, 3) and conf.shape == (19,)
            np.testing.assert_array_equal(joints, frame_plain[pid])
            assert ((conf >= 0) & (conf <= 1)).all()
            np.testing.assert_array_equal(joints[conf == 0], 0.0)


def test_skeletons_malformed(tmp_path):
    rows = "\n".join(" ".join(["0.5"] * 3) for _ in range(3)) + "\n1 1 1\n"
    path = tmp_path / "gt.txt"
    path.write_text(f"3 2\n1\n0\n{rows}2\n1\n{rows}")
    with pytest.raises(
        ReaderError, match=r"gt\.txt: line \d+: file ends early: frame 1, person 1: id"
    ):
        read_skeletons(path)
    path.write_text(f"3 2\n1\n0\n{rows}2\n1\n{rows}1\n{rows}")
    with pytest.raises(ReaderError, match=r"gt\.txt: line 14: frame 1, person 1: id 1 repeats"):
        read_skeletons(path)
    path.write_text(f"3 1\n1\n0.5\n{rows}")
    with pytest.raises(ReaderError, match=r"gt\.txt: line 3: frame 0, person 0: id: found 0\.5"):
        read_skeletons(path)
    path.write_text(f"3 1\n1\n4\n{rows}")
    frames = read_skeletons(path)
    np.testing.assert_array_equal(frames[0][4], np.full((3, 3), 500.0))


def test_real_ground_truth_truncated_copy(data_dir, tmp_path):
    lines = (data_dir / FOUR_D / "gt.txt").read_text().split("\n")
    path = tmp_path / "gt.txt"
    path.write_text("\n".join(lines[: len(lines) // 2]) + "\n")
    with pytest.raises(
        ReaderError, match=r"gt\.txt: line \d+: file ends early: frame \d+, person \d+"
    ):
        read_skeletons(path)


# --- two calibrations of one rig -----------------------------------------------------------
def test_ground_truth_projects_alike_through_both_calibrations(data_dir):
    voxelpose = read_voxelpose_calibration(
        data_dir / "shelf/calibration_shelf.json", "shelf", dtype=torch.float64
    )
    four_d = read_4dassoc_calibration(data_dir / FOUR_D / "calibration.json", dtype=torch.float64)
    gt = read_skeletons(data_dir / FOUR_D / "gt.txt")
    points = torch.from_numpy(np.concatenate([j for frame in gt for j in frame.values()]))
    a, b = project(points, voxelpose.cameras), project(points, four_d.cameras)
    assert a.shape == (5, len(points), 2)
    err = (a - b).norm(dim=-1)
    assert err.max() < 0.01, f"max {err.max():.4f} px"
    # Both put the people in the pictures (a few joints leave the frame at its edges).
    inside = ((a >= 0) & (a < torch.tensor(SHELF_SIZE, dtype=a.dtype))).all(-1)
    assert inside.double().mean() > 0.95
