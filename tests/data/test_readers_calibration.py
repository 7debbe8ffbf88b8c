"""Calibration readers: VoxelPose, 4D-Association, Panoptic, the plain schema, shipped rigs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mvgnn.assets import SHIPPED_RIGS, rig_path
from mvgnn.data.readers import (
    PANOPTIC_HD_CAMERAS,
    PANOPTIC_TO_Z_UP,
    ReaderError,
    detect_rig_format,
    load_shipped_rig,
    read_4dassoc_calibration,
    read_panoptic_calibration,
    read_panoptic_poses,
    read_rig,
    read_rig_file,
    read_voxelpose_calibration,
    write_rig_yaml,
)
from mvgnn.geometry import Camera, Rig
from mvgnn.geometry.projection import project

F64 = torch.float64
SHELF = "shelf/calibration_shelf.json"
CAMPUS = "campus/calibration_campus.json"
FOUR_D = "shelf/4d_association/calibration.json"
PANOPTIC = "panoptic/160906_band1/calibration_160906_band1.json"


def _raw(path):
    with open(path) as f:
        return json.load(f)


def _assert_same_rig(a: Rig, b: Rig):
    assert a.names == b.names
    for field in ("K", "R", "t", "dist", "image_size"):
        x, y = getattr(a.cameras, field), getattr(b.cameras, field)
        assert x.dtype == y.dtype and torch.equal(x, y), field


# --- VoxelPose ------------------------------------------------------------------------------
@pytest.mark.parametrize(("file", "dataset", "views"), [(SHELF, "shelf", 5), (CAMPUS, "campus", 3)])
def test_voxelpose_calibration_centre_and_intrinsics(data_dir, file, dataset, views):
    path = data_dir / file
    rig = read_voxelpose_calibration(path, dataset, dtype=F64)
    raw = _raw(path)
    assert rig.names == list(raw) and len(rig) == views
    w, h = SHIPPED_RIGS[dataset].image_size
    for name, cam in zip(rig.names, rig, strict=True):
        entry = raw[name]
        # T is the camera centre: x_cam = R (X - T), and C = -R^T t gives T back (to 0.01 mm:
        # the file's R has 6 decimals, so it is orthonormal to ~1e-6 only).
        np.testing.assert_allclose(cam.center.numpy(), np.ravel(entry["T"]), atol=1e-2)
        X = np.array([100.0, -200.0, 1500.0])
        x_cam = cam.R.numpy() @ X + cam.t.numpy()
        np.testing.assert_allclose(
            x_cam, np.array(entry["R"]) @ (X - np.ravel(entry["T"])), atol=1e-6
        )
        assert cam.K[0, 0] == entry["fx"] and cam.K[1, 1] == entry["fy"]
        assert cam.K[0, 2] == entry["cx"] and cam.K[1, 2] == entry["cy"]
        k, p = np.ravel(entry["k"]), np.ravel(entry["p"])
        np.testing.assert_array_equal(cam.dist.numpy(), [k[0], k[1], p[0], p[1], k[2]])
        assert cam.image_size.tolist() == [w, h]


def _voxelpose_entry(k=(0.1, 0.2, 0.3), p=(0.01, 0.02)):
    return {
        "R": np.eye(3).tolist(), "T": [[1.0], [2.0], [3.0]], "fx": 500.0, "fy": 510.0,
        "cx": 320.0, "cy": 240.0, "k": [[v] for v in k], "p": [[v] for v in p],
    }  # fmt: skip


def test_voxelpose_distortion_order(tmp_path):
    path = tmp_path / "cal.json"
    path.write_text(json.dumps({"a": _voxelpose_entry()}))
    cam = read_voxelpose_calibration(path, (640, 480), dtype=F64)["a"]
    np.testing.assert_array_equal(cam.dist.numpy(), [0.1, 0.2, 0.01, 0.02, 0.3])
    np.testing.assert_array_equal(cam.t.numpy(), [-1.0, -2.0, -3.0])


def test_voxelpose_image_size_forms(tmp_path):
    path = tmp_path / "cal.json"
    path.write_text(json.dumps({"a": _voxelpose_entry(), "b": _voxelpose_entry()}))
    rig = read_voxelpose_calibration(path, {"a": (640, 480), "b": (320, 240)})
    assert rig.cameras.image_size.tolist() == [[640, 480], [320, 240]]
    assert (
        read_voxelpose_calibration(path, "campus").cameras.image_size.tolist() == [[360, 288]] * 2
    )
    with pytest.raises(
        ReaderError, match=r"cal\.json: no image size given for camera\(s\) \['b'\]"
    ):
        read_voxelpose_calibration(path, {"a": (640, 480)})
    with pytest.raises(ReaderError, match="unknown dataset 'mars'"):
        read_voxelpose_calibration(path, "mars")
    with pytest.raises(ReaderError, match="has no image size"):
        read_voxelpose_calibration(path, None)
    with pytest.raises(ReaderError, match="image_size"):
        read_rig(path)  # the format cannot say its size: read_rig needs it too


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda e: e.pop("fx"), r"camera b: missing key 'fx'"),
        (lambda e: e.update(T=[1.0, 2.0]), r"camera b: key 'T' has 2 values, expected 3"),
        (
            lambda e: e.update(R=[[1, 0, 0], [0, 1, 0], [0, 0, 2]]),
            r"camera b: field 'R' is not a rotation",
        ),
        (lambda e: e.update(fy="abc"), r"camera b: key 'fy' is not a \(nested\) list of numbers"),
        (lambda e: e.update(cx=float("nan")), r"camera b: key 'cx' has a NaN"),
    ],
)
def test_voxelpose_malformed_camera_names_file_camera_and_key(tmp_path, change, message):
    entry = _voxelpose_entry()
    change(entry)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"a": _voxelpose_entry(), "b": entry}))
    with pytest.raises(ReaderError, match=r"bad\.json: " + message):
        read_voxelpose_calibration(path, (640, 480))


def test_truncated_json_names_file_and_line(data_dir, tmp_path):
    text = (data_dir / SHELF).read_text()
    path = tmp_path / "calibration_shelf.json"
    path.write_text(text[: len(text) // 2])
    with pytest.raises(
        ReaderError, match=r"calibration_shelf\.json: line \d+, column \d+: not valid JSON"
    ):
        read_voxelpose_calibration(path, "shelf")
    with pytest.raises(ReaderError, match=r"calibration_shelf\.json: line \d+"):
        read_rig(path)


# --- 4D-Association ---------------------------------------------------------------------------
def test_4dassoc_calibration_units_and_agreement_with_voxelpose(data_dir):
    rig = read_4dassoc_calibration(data_dir / FOUR_D, dtype=F64)
    raw = _raw(data_dir / FOUR_D)
    assert rig.names == list(raw)
    for name, cam in zip(rig.names, rig, strict=True):
        RT = np.reshape(raw[name]["RT"], (3, 4))
        np.testing.assert_allclose(cam.t.numpy(), RT[:, 3] * 1000.0, rtol=1e-12)
        np.testing.assert_array_equal(cam.K.numpy().ravel(), raw[name]["K"])
        assert cam.image_size.tolist() == raw[name]["imgSize"]
    voxelpose = read_voxelpose_calibration(data_dir / SHELF, "shelf", dtype=F64)
    assert voxelpose.names == rig.names
    # The same rig: centres within 5 mm (the 4D file stores metres to ~7 digits), R to 1e-5.
    np.testing.assert_allclose(
        rig.cameras.center.numpy(), voxelpose.cameras.center.numpy(), atol=5.0
    )
    np.testing.assert_allclose(rig.cameras.R.numpy(), voxelpose.cameras.R.numpy(), atol=1e-5)


def test_4dassoc_calibration_malformed(tmp_path):
    entry = {"K": [500, 0, 320, 0, 500, 240, 0, 0, 1], "RT": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1],
             "imgSize": [640, 480]}  # fmt: skip
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps({"7": entry}))
    with pytest.raises(
        ReaderError, match=r"calibration\.json: camera '7': key 'RT' has 11 values, expected 12"
    ):
        read_4dassoc_calibration(path)


# --- Panoptic -----------------------------------------------------------------------------------
def test_panoptic_calibration_selects_cameras_in_order(data_dir):
    raw = {c["name"]: c for c in _raw(data_dir / PANOPTIC)["cameras"]}
    order = ["00_23", "00_03", "00_12"]
    rig = read_panoptic_calibration(data_dir / PANOPTIC, order, dtype=F64)
    assert rig.names == order
    for name, cam in zip(order, rig, strict=True):
        np.testing.assert_allclose(cam.t.numpy(), np.ravel(raw[name]["t"]) * 10.0, rtol=1e-12)
        np.testing.assert_array_equal(cam.dist.numpy(), raw[name]["distCoef"])
        assert cam.image_size.tolist() == raw[name]["resolution"] == [1920, 1080]
    assert read_panoptic_calibration(data_dir / PANOPTIC).names == list(PANOPTIC_HD_CAMERAS)
    assert len(read_panoptic_calibration(data_dir / PANOPTIC, None)) == len(raw)
    with pytest.raises(
        ReaderError, match=r"calibration_160906_band1\.json: no camera\(s\) \['00_99'\]"
    ):
        read_panoptic_calibration(data_dir / PANOPTIC, ["00_03", "00_99"])


def test_panoptic_z_up_remap(data_dir):
    frame = data_dir / "panoptic/160906_band1/hdPose3d_stage1_coco19/body3DScene_00000169.json"
    y_down = read_panoptic_calibration(data_dir / PANOPTIC, dtype=F64)
    z_up = read_panoptic_calibration(data_dir / PANOPTIC, z_up=True, dtype=F64)
    bodies, bodies_up = read_panoptic_poses(frame), read_panoptic_poses(frame, z_up=True)
    A = torch.from_numpy(PANOPTIC_TO_Z_UP)
    torch.testing.assert_close(z_up.cameras.center, y_down.cameras.center @ A.T)
    np.testing.assert_allclose(bodies_up.joints, bodies.joints @ PANOPTIC_TO_Z_UP.T)
    # The remap moves world and cameras together: every pixel stays where it was.
    pts = torch.from_numpy(bodies.joints.reshape(-1, 3))
    pts_up = torch.from_numpy(bodies_up.joints.reshape(-1, 3))
    torch.testing.assert_close(project(pts_up, z_up.cameras), project(pts, y_down.cameras))
    # And z points up: cameras above the floor, necks (0) above ankles (8, 14) by > 0.5 m
    # (some of the band sit), ankles near the floor.
    assert (z_up.cameras.center[:, 2] > 500).all()
    seen = bodies_up.confidence > 0
    checked = 0
    for b in range(len(bodies_up.ids)):
        for ankle in (8, 14):
            if seen[b, 0] and seen[b, ankle]:
                assert bodies_up.joints[b, 0, 2] - bodies_up.joints[b, ankle, 2] > 500
                assert abs(bodies_up.joints[b, ankle, 2]) < 300
                checked += 1
    assert checked >= 4


# --- plain schema, detection, writing ------------------------------------------------------------
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("name", ["shelf", "campus"])
def test_write_rig_yaml_round_trips_exactly(tmp_path, name, dtype):
    rig = load_shipped_rig(name, dtype=dtype)
    path = write_rig_yaml(rig, tmp_path / f"{name}.yaml")
    assert path.read_text().startswith("# mvgnn rig")
    _assert_same_rig(read_rig_file(path, dtype=dtype), rig)
    _assert_same_rig(read_rig(path, dtype=dtype), rig)


def test_write_rig_yaml_round_trips_distortion_and_names(tmp_path):
    cams = [
        Camera.create(
            [[800.0, 0.5, 320.0], [0.0, 790.0, 240.0], [0.0, 0.0, 1.0]],
            torch.linalg.matrix_exp(
                torch.tensor([[0.0, -0.3, 0.1], [0.3, 0.0, -0.2], [-0.1, 0.2, 0.0]])
            ),
            [12.5, -3.25, 4000.0], [-0.2, 0.05, 1e-3, -2e-4, 0.01], (640, 480), name=n,
        )
        for n in ("left", "right")
    ]  # fmt: skip
    rig = Rig(cams)
    _assert_same_rig(read_rig(write_rig_yaml(rig, tmp_path / "rig.yml")), rig)


def test_plain_rig_json_and_errors(tmp_path):
    cam = {"image_size": [640, 480], "fx": 500, "fy": 500, "cx": 320, "cy": 240,
           "R": np.eye(3).tolist(), "center": [0, 0, -1000]}  # fmt: skip
    path = tmp_path / "rig.json"
    path.write_text(json.dumps({"cameras": {"front": cam}}))
    assert detect_rig_format(path) == "mvgnn"
    rig = read_rig(path, dtype=F64)
    assert rig.names == ["front"] and rig.cameras.t.tolist() == [[0.0, 0.0, 1000.0]]
    bad = dict(cam)
    bad.pop("image_size")
    path.write_text(json.dumps({"cameras": {"front": bad}}))
    with pytest.raises(
        ReaderError, match=r"rig\.json: cameras\['front'\]: missing field 'image_size'"
    ):
        read_rig(path)
    yaml_path = tmp_path / "rig.yaml"
    yaml_path.write_text("cameras:\n  - name: a\n    K: [[1, 0, 0], [0, 1, 0]\n")
    with pytest.raises(ReaderError, match=r"rig\.yaml: line \d+, column \d+: not valid YAML"):
        read_rig(yaml_path)
    path.write_text(json.dumps({"0": {"foo": 1}}))
    with pytest.raises(ReaderError, match=r"rig\.json: not a known rig format"):
        read_rig(path)


def test_read_rig_detects_each_real_format(data_dir):
    assert detect_rig_format(data_dir / SHELF) == "voxelpose"
    assert detect_rig_format(data_dir / CAMPUS) == "voxelpose"
    assert detect_rig_format(data_dir / FOUR_D) == "4d_association"
    assert detect_rig_format(data_dir / PANOPTIC) == "panoptic"
    _assert_same_rig(read_rig(data_dir / SHELF, image_size="shelf"), load_shipped_rig("shelf"))
    _assert_same_rig(read_rig(data_dir / FOUR_D), read_4dassoc_calibration(data_dir / FOUR_D))
    _assert_same_rig(
        read_rig(data_dir / PANOPTIC, cameras=["00_06"], z_up=True),
        read_panoptic_calibration(data_dir / PANOPTIC, ["00_06"], z_up=True),
    )
    with pytest.raises(ReaderError, match="for Panoptic files; this is 4d_association"):
        read_rig(data_dir / FOUR_D, z_up=True)


# --- shipped rigs ---------------------------------------------------------------------
def test_shipped_rigs_are_the_data_files(data_dir):
    for name, file in (("shelf", SHELF), ("campus", CAMPUS)):
        assert rig_path(name).read_bytes() == (data_dir / file).read_bytes()
        _assert_same_rig(
            load_shipped_rig(name, dtype=F64),
            read_voxelpose_calibration(data_dir / file, name, dtype=F64),
        )


def test_shipped_rigs_without_data():
    shelf, campus = load_shipped_rig("shelf"), load_shipped_rig("campus")
    assert len(shelf) == 5 and shelf.cameras.image_size.tolist() == [[1032, 776]] * 5
    assert len(campus) == 3 and campus.cameras.image_size.tolist() == [[360, 288]] * 3
    # Shelf's cameras all see the world origin (the middle of the room); Campus's have it
    # in front of them (the origin is at the edge of its square, out of one view).
    px = project(torch.zeros(1, 3), shelf.cameras)[:, 0]
    assert ((px > 0) & (px < shelf.cameras.image_size)).all()
    assert (campus.cameras.t[:, 2] > 0).all()
    with pytest.raises(KeyError, match="no shipped rig 'mars'"):
        load_shipped_rig("mars")
