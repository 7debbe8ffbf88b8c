"""The camera model: construction, validation, derived quantities, the plain dict schema."""

from __future__ import annotations

import math

import pytest
import torch

from mvgnn.geometry import Camera, CameraError, Rig


def _rotation_z(angle: float) -> torch.Tensor:
    c, s = math.cos(angle), math.sin(angle)
    return torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)


def _camera(name: str = "cam", angle: float = 0.3) -> Camera:
    K = [[1000.0, 0.0, 500.0], [0.0, 1010.0, 400.0], [0.0, 0.0, 1.0]]
    return Camera.create(
        K,
        _rotation_z(angle),
        [10.0, -20.0, 4000.0],
        [0.1, -0.05, 1e-3, -2e-3, 0.01],
        (1000, 800),
        name,
        dtype=torch.float64,
    )


def test_center_and_projection_matrix_known_values():
    cam = _camera()
    R, t = cam.R, cam.t
    # C = -R^T t: the centre maps to the camera origin.
    torch.testing.assert_close(R @ cam.center + t, torch.zeros(3, dtype=torch.float64))
    assert cam.projection_matrix.shape == (3, 4)
    torch.testing.assert_close(cam.projection_matrix[:, :3], cam.K @ R)
    torch.testing.assert_close(cam.projection_matrix[:, 3], cam.K @ t)
    assert cam.has_distortion
    assert cam.image_size.tolist() == [1000, 800]


def test_dict_round_trip_and_centre_form():
    cam = _camera("left")
    again = Camera.from_dict(cam.to_dict(), dtype=torch.float64)
    for field in ("K", "R", "t", "dist"):
        torch.testing.assert_close(getattr(again, field), getattr(cam, field))
    assert again.name == "left"
    # The same camera given by its centre instead of t, and by fx fy cx cy instead of K.
    d = {
        "fx": 1000.0,
        "fy": 1010.0,
        "cx": 500.0,
        "cy": 400.0,
        "R": cam.R.tolist(),
        "center": cam.center.tolist(),
        "image_size": [1000, 800],
    }
    by_centre = Camera.from_dict(d, dtype=torch.float64)
    torch.testing.assert_close(by_centre.t, cam.t)
    torch.testing.assert_close(by_centre.K, cam.K)
    assert not by_centre.has_distortion


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"K": [[0.0, 0, 500], [0, 1000, 400], [0, 0, 1]]}, "focal length"),
        ({"K": [[float("nan"), 0, 500], [0, 1000, 400], [0, 0, 1]]}, "'K' has a NaN"),
        ({"R": [[1.0, 0, 0], [0, 1, 0], [0, 0, 2]]}, "'R' is not a rotation"),
        ({"R": [[1.0, 0, 0], [0, 1, 0], [0, 0, -1]]}, "'R' is not a rotation"),
        ({"t": [1.0, 2.0]}, "'t' has shape"),
        ({"dist": [0.1, 0.2, 0.3]}, "'dist' has shape"),
        ({"R": "abc"}, "'R' is not numeric"),
    ],
)
def test_bad_fields_raise_naming_source_and_field(change, message):
    d = _camera().to_dict() | change
    with pytest.raises(CameraError, match=message) as info:
        Camera.from_dict(d, source="my_rig.yaml: camera 3")
    assert "my_rig.yaml: camera 3" in str(info.value)


def test_missing_fields_are_named():
    d = _camera().to_dict()
    for key in ("R", "image_size"):
        broken = {k: v for k, v in d.items() if k != key}
        with pytest.raises(CameraError, match=f"missing field '{key}'"):
            Camera.from_dict(broken)
    broken = {k: v for k, v in d.items() if k != "t"}
    with pytest.raises(CameraError, match="missing field 't'"):
        Camera.from_dict(broken)


def test_rig_stacks_indexes_and_subsets():
    cams = [_camera(f"c{i}", angle=0.1 * i) for i in range(4)]
    rig = Rig(cams)
    assert len(rig) == 4 and rig.names == ["c0", "c1", "c2", "c3"]
    assert rig.cameras.batch_shape == (4,)
    torch.testing.assert_close(rig.cameras.center[2], cams[2].center)
    torch.testing.assert_close(rig["c3"].R, cams[3].R)
    sub = rig.subset(["c3", 1])
    assert sub.names == ["c3", "c1"]
    torch.testing.assert_close(sub.cameras.R, torch.stack([cams[3].R, cams[1].R]))
    # Batched indexing of the stacked camera equals the single camera.
    torch.testing.assert_close(rig.cameras[1].K, cams[1].K)
    with pytest.raises(KeyError, match="no camera 'x'"):
        rig["x"]
    with pytest.raises(CameraError, match="not unique"):
        Rig([cams[0], cams[1]], ["a", "a"])


def test_rig_dict_schema_round_trip_list_and_mapping():
    rig = Rig([_camera("a"), _camera("b", 0.7)])
    again = Rig.from_dict(rig.to_dict(), dtype=torch.float64)
    assert again.names == ["a", "b"]
    torch.testing.assert_close(again.cameras.R, rig.cameras.R)
    as_mapping = {"cameras": {c["name"]: c for c in rig.to_dict()["cameras"]}}
    assert Rig.from_dict(as_mapping).names == ["a", "b"]
    with pytest.raises(CameraError, match=r"rig.yaml: cameras\['b'\]: missing field 'R'"):
        broken = rig.to_dict()
        del broken["cameras"][1]["R"]
        Rig.from_dict(broken, source="rig.yaml")
    with pytest.raises(CameraError, match="missing field 'cameras'"):
        Rig.from_dict({"cams": []})


def test_to_dtype_keeps_integer_image_size():
    cam = _camera().to(torch.float32)
    assert cam.K.dtype == torch.float32 and cam.image_size.dtype == torch.int64


def test_look_at_rotation_is_a_rotation_facing_the_target_with_up_up():
    from mvgnn.geometry import look_at_rotation

    center = torch.tensor([[4000.0, -3000.0, 2000.0], [0.0, 5000.0, 1500.0]], dtype=torch.float64)
    target = torch.tensor([100.0, 200.0, 900.0], dtype=torch.float64).expand(2, 3)
    R = look_at_rotation(center, target)
    torch.testing.assert_close(
        R @ R.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(2, 3, 3)
    )
    assert torch.allclose(torch.linalg.det(R), torch.ones(2, dtype=torch.float64))
    # The target lies on the optical axis, in front of the camera.
    cam_target = (R @ (target - center).unsqueeze(-1)).squeeze(-1)
    torch.testing.assert_close(cam_target[:, :2], torch.zeros(2, 2, dtype=torch.float64))
    assert (cam_target[:, 2] > 0).all()
    # A point above the target (world +z) appears above it in the image (smaller y).
    above = (
        R @ (target + torch.tensor([0.0, 0.0, 100.0], dtype=torch.float64) - center).unsqueeze(-1)
    ).squeeze(-1)
    assert (above[:, 1] < 0).all()
