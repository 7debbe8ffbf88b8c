"""The checks that a rig is at human scale and in millimetres (mvgnn.geometry.sanity)."""

from __future__ import annotations

import math
import re
import time

import pytest
import torch

from mvgnn.data.readers import load_shipped_rig
from mvgnn.data.synthetic import capture_space_from_cameras
from mvgnn.geometry import BudgetError, Camera, Rig, RigScaleError, check_budget, check_rig
from mvgnn.geometry.sanity import (
    camera_warnings,
    check_space,
    distortion_problems,
    format_bytes,
    rig_units,
    unseen_space_warnings,
)


@pytest.fixture(scope="module")
def shelf() -> Rig:
    return load_shipped_rig("shelf")


def edited(rig: Rig, **changes) -> Rig:
    """``rig`` with camera ``name`` changed by ``changes[name](camera) -> camera``."""
    return Rig([changes.get(n, lambda c: c)(c) for n, c in zip(rig.names, rig, strict=True)],
               rig.names)  # fmt: skip


def moved(offset) -> callable:
    """A change moving a camera's centre by ``offset`` (mm, world)."""

    def change(c: Camera) -> Camera:
        t = c.t - c.R @ torch.as_tensor(offset, dtype=c.t.dtype)
        return Camera(c.K, c.R, t, c.dist, c.image_size, c.name)

    return change


def scaled(rig: Rig, factor: float) -> Rig:
    return Rig([Camera(c.K, c.R, c.t * factor, c.dist, c.image_size, c.name) for c in rig],
               rig.names)  # fmt: skip


def with_dist(dist) -> callable:
    def change(c: Camera) -> Camera:
        return Camera(c.K, c.R, c.t, torch.tensor(dist, dtype=c.K.dtype), c.image_size, c.name)

    return change


def checked(rig: Rig, **kwargs):
    return check_rig(rig.cameras, rig.names, source="rig.yaml", **kwargs)


# --- the shipped rigs are clean ---------------------------------------------------------------
@pytest.mark.parametrize("name", ["shelf", "campus"])
def test_the_shipped_rigs_give_no_warning(name):
    rig = load_shipped_rig(name)
    found = checked(rig, derive_space=capture_space_from_cameras)
    assert found.warnings == [] and found.scale == 1.0
    assert found.cameras is rig.cameras  # nothing converted, not even copied
    given = checked(rig, space_center=[0, 0, 1000], space_size=[8000, 8000, 2000])
    assert given.warnings == []


# --- units -------------------------------------------------------------------------------------
def test_a_rig_in_metres_is_converted_to_millimetres_with_a_warning(shelf):
    metres = scaled(shelf, 1e-3)
    found = checked(metres, derive_space=capture_space_from_cameras)
    assert found.scale == 1000.0
    torch.testing.assert_close(found.cameras.t, shelf.cameras.t)
    assert torch.equal(found.cameras.R, shelf.cameras.R)
    assert torch.equal(found.cameras.K, shelf.cameras.K)
    (message,) = found.warnings
    assert message.startswith("rig.yaml: the camera centres lie within 7.36 units of each other")
    assert "(all 5 cameras; |t| 2.86 to 4.1): a rig in metres" in message
    assert "t converted to mm (x 1000)" in message
    # The capture space is derived from the converted cameras: the mm rig's, to float32.
    center, size = capture_space_from_cameras(shelf.cameras)
    torch.testing.assert_close(found.space_size, size)
    torch.testing.assert_close(found.space_center, center, atol=0.1, rtol=0)
    # Idempotent: a rig already in mm (as a reader that converts leaves it) stays as it is.
    again = check_rig(found.cameras, shelf.names)
    assert again.scale == 1.0 and again.warnings == []


def test_one_camera_far_off_does_not_hide_a_rig_in_metres(shelf):
    metres = edited(scaled(shelf, 1e-3), **{"2": moved([1000.0, 0.0, 0.0])})  # 1 km, in metres
    scale, message = rig_units(metres.cameras, metres.names, source="rig.yaml")
    assert scale == 1000.0 and "4 of the 5 cameras ('0', '1', '3', '4')" in message
    found = checked(metres)
    far = [m for m in found.warnings if "camera '2'" in m]
    assert len(far) == 1 and re.search(r"camera '2' is 99\d\.\d m from the nearest other", far[0])


def test_a_rig_in_mm_with_stereo_pairs_is_not_taken_for_metres():
    """Two stereo pairs 60 mm apart, 5 m from each other: no majority within 100 units."""
    cameras = []
    for x in (0.0, 60.0, 5000.0, 5060.0):
        centre = torch.tensor([x, -4000.0, 1500.0])
        cameras.append(Camera.create(torch.eye(3) * torch.tensor([1000.0, 1000.0, 1.0]),
                                     torch.eye(3), -centre, image_size=(1000, 800)))  # fmt: skip
    rig = Rig(cameras, ["a", "b", "c", "d"])
    assert rig_units(rig.cameras, rig.names) == (1.0, None)
    two = Rig(cameras[:2] + cameras[2:3], ["a", "b", "c"])  # a majority within 60 mm
    assert rig_units(two.cameras, two.names)[0] == 1000.0


def test_a_box_in_metres_with_a_rig_in_metres_is_converted_too(shelf):
    found = checked(scaled(shelf, 1e-3), space_center=[0, 0, 1], space_size=[8, 8, 2],
                    where="load_user_frames")  # fmt: skip
    assert found.space_center.tolist() == [0.0, 0.0, 1000.0]
    assert found.space_size.tolist() == [8000.0, 8000.0, 2000.0]
    assert len(found.warnings) == 2
    assert found.warnings[1] == (
        "load_user_frames: space_center = [0, 0, 1], space_size = [8, 8, 2] read as metres, "
        "like the rig: space_center = [0, 0, 1000], space_size = [8000, 8000, 2000] mm. Give "
        "them in mm to silence this warning"
    )
    kept = checked(scaled(shelf, 1e-3), space_center=[0, 0, 1000], space_size=[8000, 8000, 2000])
    assert kept.space_size.tolist() == [8000.0, 8000.0, 2000.0] and len(kept.warnings) == 1


def test_a_rig_in_centimetres_covers_too_little_floor_and_is_refused(shelf):
    with pytest.raises(RigScaleError) as info:
        checked(scaled(shelf, 0.1), derive_space=capture_space_from_cameras, where="load")
    assert str(info.value) == (
        "load: the capture space derived from the cameras (size [600, 600, 2000] mm): a floor "
        "600 mm across at most is too small for people to move in (capture spaces span 2-50 m): "
        "is the rig in mm (not cm) with z up? else give the capture space (space_center, "
        "space_size)"
    )


# --- the capture box ---------------------------------------------------------------------------
def test_a_box_that_cannot_hold_a_person_is_refused_naming_the_key(shelf):
    with pytest.raises(RigScaleError) as info:
        checked(shelf, space_center=[0, 0, 1], space_size=[2, 2, 2], where="load_user_frames")
    assert str(info.value) == (
        "load_user_frames: space_size = [2, 2, 2] mm: a box 2 mm across at most cannot hold a "
        "person (people are 1-2 m tall, capture spaces 2-50 m); in metres? space_size is in mm: "
        "[2000, 2000, 2000]"
    )
    with pytest.raises(RigScaleError, match=r"space_size = \[900, 800, 500\] mm: a box 900 mm"):
        check_space([900, 800, 500])
    assert check_space([1000, 800, 500]) == []  # 1 m: a person lying down fits


def test_a_box_beyond_human_scale_is_refused_with_its_key(shelf):
    with pytest.raises(RigScaleError) as info:
        check_space([1e6, 1e6, 2000], where="load_user_frames")
    assert str(info.value).startswith(
        "load_user_frames: space_size = [1e+06, 1e+06, 2000] mm spans 1000 m, more than a "
        "capture space for people (2-50 m; at most 100 m here)"
    )
    assert check_space([100_000, 8000, 2000]) == []  # 100 m: the edge, still accepted
    with pytest.raises(RigScaleError, match=r"^the capture space derived from the cameras \(size "
                                            r"\[2e\+05, 8000,"):  # fmt: skip
        check_space([2e5, 8000, 2000], derived=True)


# --- cameras -----------------------------------------------------------------------------------
def test_identical_cameras_are_named(shelf):
    rig = edited(shelf, **{"3": lambda c: shelf["1"]})
    assert camera_warnings(rig.cameras, rig.names, source="rig.yaml") == [
        "rig.yaml: cameras '1' and '3' are identical (same K, R and t): a copied calibration? "
        "the second adds nothing to triangulate from"
    ]


def test_a_camera_far_from_the_others_is_named(shelf):
    rig = edited(shelf, **{"2": moved([0.0, 1.0e6, 0.0])})  # 1 km off
    (message,) = camera_warnings(rig.cameras, rig.names, source="rig.yaml")
    assert re.fullmatch(
        r"rig\.yaml: camera '2' is 99\d\.?\d* m from the nearest other camera \('\d'; the rig's "
        r"cameras are 4\.25 m from their nearest, median\): a wrong t \(units, sign or a typo\)\?",
        message,
    ), message
    pair = Rig([shelf["0"], moved([0.0, 1.0e5, 0.0])(shelf["1"])], ["a", "b"])
    (message,) = camera_warnings(pair.cameras, pair.names)
    assert "cameras 'a' and 'b' are 10" in message and "m apart" in message


@pytest.mark.parametrize(
    ("dist", "problem"),
    [
        ([1.5, 0, 0, 0, 0], "|k1| = 1.5 > 1"),
        ([-0.5, 0, 0, 0, 0], "the radial model folds back 615 px from the principal point, "
                             "inside the image (its corner is 697 px away)"),
        ([0, 0, 0.3, 0, 0], "|p1| = 0.3 > 0.1"),
        ([0, 1e6, 0, 0, 0], "it moves the image corner by a factor of 10.9"),
    ],
)  # fmt: skip
def test_absurd_distortion_is_named(shelf, dist, problem):
    rig = edited(shelf, **{"2": with_dist(dist)})
    (message,) = camera_warnings(rig.cameras, rig.names, source="rig.yaml")
    assert message.startswith(f"rig.yaml: camera '2' has absurd distortion: {problem}")
    assert "(dist = (k1, k2, p1, p2, k3) = [" in message


@pytest.mark.parametrize(
    "dist",
    [[-0.28, 0.17, -2e-4, 2e-5, -0.037],  # Panoptic's HD cameras
     [0.1, -0.5, 0, 0, 0], [-0.3, 0.1, 0.001, -0.002, 0], [0.9, 0, 0, 0, 0]],
)  # fmt: skip
def test_real_lens_distortion_passes(shelf, dist):
    assert distortion_problems(with_dist(dist)(shelf["2"])) == []


def test_a_camera_that_sees_none_of_the_box_is_named(shelf):
    back = torch.diag(torch.tensor([-1.0, 1.0, -1.0]))  # half a turn about its y axis

    def turn(c: Camera) -> Camera:
        return Camera(c.K, back @ c.R, back @ c.t, c.dist, c.image_size, c.name)

    turned = edited(shelf, **{"2": turn})
    torch.testing.assert_close(turned.cameras.center, shelf.cameras.center)
    center, size = [0.0, 0.0, 1000.0], [8000.0, 8000.0, 2000.0]
    (message,) = unseen_space_warnings(turned.cameras, turned.names, center, size,
                                       source="rig.yaml")  # fmt: skip
    assert message == (
        "rig.yaml: camera '2' sees none of the capture space (space_center = [0, 0, 1000], "
        "space_size = [8000, 8000, 2000] mm): a wrong R or t, or it looks elsewhere (it adds "
        "nothing there)"
    )
    (message,) = unseen_space_warnings(shelf.cameras, shelf.names, [0, 0, 3e5], size)  # above
    assert message.startswith("rig: no camera sees the capture space (space_center = [0, 0, 3e+05]")
    assert re.search(r"the nearest camera \('2'\) is 29\d\.?\d* m from it", message), message


# --- memory ------------------------------------------------------------------------------------
def test_the_budget_names_the_number():
    check_budget(4 * 2**30, "four GiB")
    with pytest.raises(BudgetError) as info:
        check_budget(3 * 2**40, "a grid of 1e12 points", "use fewer")
    assert str(info.value) == (
        "a grid of 1e12 points would need ~3 TiB, over the 4 GiB memory budget; use fewer"
    )
    with pytest.raises(BudgetError):
        check_budget(math.nan, "NaN bytes")
    assert format_bytes(1.5 * 2**30) == "1.5 GiB" and format_bytes(2**61) == "2 EiB"


def test_a_camera_1e9_mm_away_costs_no_more_than_a_near_one(shelf):
    rig = edited(shelf, **{"2": moved([1.0e9, 0.0, 0.0])})
    start = time.perf_counter()
    found = checked(rig, derive_space=capture_space_from_cameras)
    assert time.perf_counter() - start < 1.0
    assert [m for m in found.warnings if "camera '2' is 1e+06 m from the nearest" in m]
    # The other four cameras' cover, as if the far one were not there.
    alone = Rig([c for n, c in zip(shelf.names, shelf, strict=True) if n != "2"])
    center, size = capture_space_from_cameras(alone.cameras)
    assert torch.equal(found.space_size, size) and torch.equal(found.space_center, center)
