"""Panoptic ``body3DScene_*.json`` poses (the calibration is in test_readers_calibration)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mvgnn.data.readers import ReaderError, read_panoptic_calibration, read_panoptic_poses
from mvgnn.geometry.projection import project

SESSION = "panoptic/160906_band1"


def _frames(data_dir):
    return sorted((data_dir / SESSION / "hdPose3d_stage1_coco19").glob("body3DScene_*.json"))


def test_every_frame_reads_in_mm_with_ids(data_dir):
    files = _frames(data_dir)
    assert len(files) == 20
    for path in files:
        bodies = read_panoptic_poses(path)
        raw = json.loads(path.read_text())["bodies"]
        assert bodies.ids.tolist() == [b["id"] for b in raw]
        assert bodies.joints.shape == (len(raw), 19, 3) and bodies.confidence.shape == (
            len(raw),
            19,
        )
        for b, body in enumerate(raw):
            values = np.reshape(body["joints19"], (19, 4))
            np.testing.assert_allclose(bodies.joints[b], values[:, :3] * 10.0)  # cm -> mm
            np.testing.assert_array_equal(bodies.confidence[b], values[:, 3])
        assert np.isfinite(bodies.univ_time)
    # Ids are stable: the same three people in every frame.
    assert {tuple(read_panoptic_poses(p).ids) for p in files} == {(0, 1, 2)}


def test_poses_project_into_the_hd_views(data_dir):
    """cm -> mm on both sides: the people land inside the 1920 x 1080 images."""
    rig = read_panoptic_calibration(
        data_dir / SESSION / "calibration_160906_band1.json", dtype=torch.float64
    )
    bodies = [read_panoptic_poses(p) for p in _frames(data_dir)]
    points = np.concatenate([b.joints[b.confidence > 0.1] for b in bodies])
    px = project(torch.from_numpy(points), rig.cameras)
    inside = ((px >= 0) & (px < torch.tensor([1920.0, 1080.0], dtype=px.dtype))).all(-1)
    assert inside.double().mean() > 0.9


def test_malformed_poses(tmp_path):
    path = tmp_path / "body3DScene_00000001.json"
    good = {"id": 3, "joints19": [1.0] * 76}
    path.write_text(json.dumps({"bodies": [good, {"id": 4, "joints19": [1.0] * 75}]}))
    with pytest.raises(
        ReaderError,
        match=r"body3DScene_00000001\.json: bodies\[1\]: key 'joints19' has 75 values, expected 76",
    ):
        read_panoptic_poses(path)
    path.write_text(json.dumps({"bodies": [good, good]}))
    with pytest.raises(ReaderError, match=r"body3DScene_00000001\.json: body ids \[3, 3\] repeat"):
        read_panoptic_poses(path)
    path.write_text(json.dumps({"univTime": 1.0}))
    with pytest.raises(
        ReaderError,
        match=r"body3DScene_00000001\.json: expected a JSON object with a list 'bodies'",
    ):
        read_panoptic_poses(path)
    path.write_text(json.dumps({"bodies": []}))
    empty = read_panoptic_poses(path)
    assert empty.joints.shape == (0, 19, 3) and empty.ids.shape == (0,)
