"""Scale and budget checks where a user's rig meets their detections, in the data groups, and
in the sizes CRG's search, the capture-space search and the volumetric grid would allocate:
a rig in metres read as mm, cameras and boxes out of human scale named, sizes over the budget
refused with the number, fast."""

from __future__ import annotations

import re
import time
import warnings

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from mvgnn.data.readers import (
    DetectionFrame,
    load_shipped_rig,
    write_detections,
    write_openpose_folder,
    write_rig_yaml,
)
from mvgnn.data.synthetic import capture_space_from_cameras
from mvgnn.data.user_frames import UserFrames, load_user_frames
from mvgnn.geometry import BudgetError, Camera, Rig, RigScaleError, RigWarning
from mvgnn.skeletons import get_skeleton
from tests._people import canonical_as_body25

CHEAP = ["pipeline=epi_tri", "threshold=0.8", "progress=false", "pictures=0"]
SPACE = {"space_center": [0.0, 0.0, 1000.0], "space_size": [8000.0, 8000.0, 2000.0]}


def in_metres(rig: Rig) -> Rig:
    return Rig([Camera(c.K, c.R, c.t / 1000, c.dist, c.image_size, c.name) for c in rig],
               rig.names)  # fmt: skip


def moved(rig: Rig, name: str, offset) -> Rig:
    """``rig`` with camera ``name``'s centre moved by ``offset`` (mm, world)."""
    cameras = []
    for n, c in zip(rig.names, rig, strict=True):
        if n == name:
            c = Camera(c.K, c.R, c.t - c.R @ torch.as_tensor(offset, dtype=c.t.dtype), c.dist,
                       c.image_size, c.name)  # fmt: skip
        cameras.append(c)
    return Rig(cameras, rig.names)


def messages(caught, category=RigWarning) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, category)]


@pytest.fixture(scope="module")
def shelf() -> Rig:
    return load_shipped_rig("shelf")


@pytest.fixture(scope="module")
def scenes(tmp_path_factory, shelf):
    """Three synthetic Shelf-rig scenes: the detections file, the true poses, and the rig
    written in mm and in metres."""
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.data.user_frames import frames_to_detections

    folder = tmp_path_factory.mktemp("scale")
    dataset = SyntheticDataModule("shelf", test_size=3).dataset("test")
    frames = [dataset.frame(i) for i in range(3)]
    detections = frames_to_detections(frames)
    return {
        "detections": detections,
        "file": write_detections(folder / "dets.json", detections),
        "poses": [f.poses for f in frames],
        "mm": write_rig_yaml(shelf, folder / "rig_mm.yaml"),
        "m": write_rig_yaml(in_metres(shelf), folder / "rig_m.yaml"),
        "folder": folder,
    }


def run_infer(tmp_path, *overrides) -> dict:
    from mvgnn.infer import infer

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("infer", [*CHEAP, *overrides])
    cfg.paths.output_dir = str(tmp_path)
    return infer(cfg)


# --- a rig in metres -------------------------------------------------------------------------
def test_a_rig_in_metres_is_read_as_mm_through_load_user_frames(scenes, shelf):
    with pytest.warns(RigWarning) as caught:
        frames = load_user_frames(scenes["m"], scenes["file"])
    (message,) = messages(caught)
    assert message.startswith(f"{scenes['m']}: the camera centres lie within 7.36 units")
    assert "a rig in metres, not millimetres" in message and "(x 1000)" in message
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        reference = load_user_frames(scenes["mm"], scenes["file"])  # in mm: no word at all
    for frame, ref in zip(frames, reference, strict=True):
        torch.testing.assert_close(frame.cameras.t, shelf.cameras.t)
        torch.testing.assert_close(frame.cameras.t, ref.cameras.t)
        torch.testing.assert_close(frame.space_size, ref.space_size)
        torch.testing.assert_close(frame.space_center, ref.space_center, atol=0.1, rtol=0)
        assert torch.equal(frame.evidence.keypoints, ref.evidence.keypoints)


def test_a_rig_and_box_in_metres_give_people_of_human_size_through_infer(scenes, tmp_path):
    """The red team's case: the rig in metres, the space in metres, a fixed threshold."""
    from mvgnn.io import read_poses

    space = ["space_center=[0,0,1]", "space_size=[8,8,2]"]
    with pytest.warns(RigWarning) as caught:
        run_infer(tmp_path / "m", f"rig={scenes['m']}", f"detections={scenes['file']}", *space)
    found = messages(caught)
    assert len(found) == 2 and "a rig in metres" in found[0]
    assert found[1] == (
        "load_user_frames: space_center = [0, 0, 1], space_size = [8, 8, 2] read as metres, "
        "like the rig: space_center = [0, 0, 1000], space_size = [8000, 8000, 2000] mm. Give "
        "them in mm to silence this warning"
    )
    run_infer(tmp_path / "mm", f"rig={scenes['mm']}", f"detections={scenes['file']}",
              "space_center=[0,0,1000]", "space_size=[8000,8000,2000]")  # fmt: skip
    metres, mm = (read_poses(tmp_path / k / "poses.json") for k in ("m", "mm"))
    heights = []
    for got, ref, truth in zip(metres.frames, mm.frames, scenes["poses"], strict=True):
        assert len(got.poses) == len(ref.poses) > 0
        np.testing.assert_allclose(got.poses, ref.poses, atol=1.0)  # mm: the same people
        heights += list(np.nanmax(got.poses[..., 2], 1) - np.nanmin(got.poses[..., 2], 1))
        assert len(got.poses) <= len(truth)
    assert 1300 < np.median(heights) < 2100, heights  # people, not 300 mm dolls


def test_a_4d_association_rig_is_not_converted_twice(data_dir):
    from mvgnn.data.datamodules import load_rig

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rig = load_rig("shelf/4d_association/calibration.json")  # metres in the file
    spread = torch.cdist(rig.cameras.center, rig.cameras.center).max()
    assert 7000 < spread < 8000  # mm, once


# --- the rigs this project ships and reads give no word ----------------------------------------
def test_the_shipped_and_real_rigs_give_no_warning(data_dir, scenes):
    from mvgnn.data.datamodules import PanopticDataModule, ShelfDataModule, SyntheticDataModule

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in ("shelf", "campus"):
            SyntheticDataModule(name, test_size=1)
        ShelfDataModule()
        panoptic = PanopticDataModule(noise="generic")
        SyntheticDataModule("panoptic/160906_band1/calibration_160906_band1.json", z_up=True,
                            test_size=1)  # fmt: skip
        SyntheticDataModule("campus/calibration_campus.json", image_size=[360, 288], test_size=1)
        load_user_frames("campus", write_detections(
            scenes["folder"] / "campus.json", _people_for(load_shipped_rig("campus"))))  # fmt: skip
    assert len(panoptic.rig) == 5


def _people_for(rig: Rig):
    from mvgnn.data.readers import DetectionSequence

    num_joints = get_skeleton("canonical15").num_joints
    person = np.zeros((1, num_joints, 3))
    person[0, :, :2], person[0, :, 2] = [100.0, 100.0], 0.9
    return DetectionSequence("canonical15", list(rig.names), [[person] * len(rig)], [0], "d")


# --- cameras ----------------------------------------------------------------------------------
def test_a_camera_1_km_off_is_named(scenes, shelf, tmp_path):
    rig = write_rig_yaml(moved(shelf, "2", [0.0, 1.0e6, 0.0]), tmp_path / "far.yaml")
    with pytest.warns(RigWarning) as caught:
        frames = load_user_frames(rig, scenes["file"])
    far, blind = messages(caught)
    assert re.search(r"far\.yaml: camera '2' is 99\d\.\d m from the nearest other camera", far)
    assert blind.startswith(f"{rig}: camera '2' sees none of the capture space derived from "
                            "the cameras")  # fmt: skip
    # The capture space is the other cameras' cover, not a box reaching out to camera 2.
    assert (frames[0].space_size[:2] < 10_000).all()


def test_a_camera_1e9_mm_away_is_named_fast(scenes, shelf, tmp_path):
    rig = write_rig_yaml(moved(shelf, "2", [1.0e9, 0.0, 0.0]), tmp_path / "far.yaml")
    start = time.perf_counter()
    with pytest.warns(RigWarning) as caught:
        frames = load_user_frames(rig, scenes["file"])
    assert time.perf_counter() - start < 1.0 and len(frames) == 3
    far, blind = messages(caught)
    assert "camera '2' is 1e+06 m from the nearest other camera" in far
    assert "camera '2' sees none of the capture space" in blind
    with pytest.warns(RigWarning):  # and the whole run goes through, on the other views' people
        summary = run_infer(tmp_path / "run", f"rig={rig}", f"detections={scenes['file']}")
    assert summary["frames"] == 3 and summary["people_per_frame"] > 0


def test_identical_and_distorted_cameras_are_named(scenes, shelf):
    cameras = list(shelf)
    cameras[3] = shelf["1"]
    c = cameras[4]
    cameras[4] = Camera(c.K, c.R, c.t, torch.tensor([-0.5, 0, 0, 0, 0.0]), c.image_size, c.name)
    with pytest.warns(RigWarning) as caught:
        load_user_frames(Rig(cameras, shelf.names), scenes["detections"], **SPACE)
    found = messages(caught)
    assert found[0].startswith("the rig: cameras '1' and '3' are identical (same K, R and t)")
    assert found[1].startswith("the rig: camera '4' has absurd distortion: the radial model "
                               "folds back")  # fmt: skip


def test_a_camera_that_sees_none_of_the_space_is_named(scenes, shelf):
    back = torch.diag(torch.tensor([-1.0, 1.0, -1.0]))  # half a turn about its y axis
    cameras = [Camera(c.K, back @ c.R, back @ c.t, c.dist, c.image_size, c.name) if n == "2"
               else c for n, c in zip(shelf.names, shelf, strict=True)]  # fmt: skip
    with pytest.warns(RigWarning) as caught:
        load_user_frames(Rig(cameras, shelf.names), scenes["detections"], **SPACE)
    assert messages(caught) == [
        "the rig: camera '2' sees none of the capture space (space_center = [0, 0, 1000], "
        "space_size = [8000, 8000, 2000] mm): a wrong R or t, or it looks elsewhere (it adds "
        "nothing there)"
    ]


# --- a camera the detections lack --------------------------------------------------------------
def test_a_camera_the_detections_lack_is_named_once(shelf, scenes, tmp_path):
    """OpenPose folders for cameras 0-3 of the 5-camera rig, camera 1 missing frame 1: one
    warning names camera 4, the frame-gap warning keeps its text."""
    bodies = [[canonical_as_body25(p) for p in views] for views in scenes["detections"].frames]
    names = scenes["detections"].views
    frames = [DetectionFrame(f, {v: people for v, people in zip(names, views, strict=True)
                                 if v != "4" and (v != "1" or f != 1)})
              for f, views in enumerate(bodies)]  # fmt: skip
    folder = write_openpose_folder(tmp_path / "op", frames, ["0", "1", "2", "3"])
    with pytest.warns(UserWarning) as caught:
        user = UserFrames(scenes["mm"], folder)
    lacking = [str(w.message) for w in caught if "no detections for camera" in str(w.message)]
    assert lacking == [
        f"{folder}: no detections for camera(s) ['4'] of {scenes['mm']} (the detections' views "
        "are ['0', '1', '2', '3']); those cameras are left out: name the views (folders, files) "
        "as the calibration's cameras to use them"
    ]
    gaps = [str(w.message) for w in caught if "those frames have the other views" in str(w.message)]
    assert len(gaps) == 1 and "'1'" in gaps[0] and len(caught) == 2
    assert user.names == ["0", "1", "2", "3"]


# --- the capture space --------------------------------------------------------------------------
def test_a_box_out_of_human_scale_is_named_with_its_key(scenes):
    with pytest.raises(RigScaleError) as info:
        load_user_frames(load_shipped_rig("shelf"), scenes["detections"],
                         space_center=[0, 0, 1], space_size=[2, 2, 2])  # fmt: skip
    assert str(info.value).startswith(
        "load_user_frames: space_size = [2, 2, 2] mm: a box 2 mm across at most cannot hold a "
        "person"
    )
    with pytest.raises(RigScaleError) as info:
        load_user_frames(load_shipped_rig("shelf"), scenes["detections"],
                         space_center=[0, 0, 1000], space_size=[1e6, 1e6, 2000])  # fmt: skip
    message = str(info.value)
    assert message.startswith("load_user_frames: space_size = [1e+06, 1e+06, 2000] mm spans "
                              "1000 m, more than a capture space for people")  # fmt: skip


def test_the_data_groups_check_their_space():
    from mvgnn.data.datamodules import SyntheticDataModule

    with pytest.raises(RigScaleError, match=r"SyntheticDataModule: space_size = \[1e\+06, "
                                            r"1e\+06, 2000\] mm spans 1000 m"):  # fmt: skip
        SyntheticDataModule("shelf", space_center=[0, 0, 1000], space_size=[1e6, 1e6, 2000],
                            test_size=1)  # fmt: skip
    with pytest.raises(RigScaleError, match=r"SyntheticDataModule: space_size = \[8, 8, 2\] mm"):
        SyntheticDataModule("shelf", space_center=[0, 0, 1], space_size=[8, 8, 2], test_size=1)


def test_a_data_group_converts_a_rig_in_metres(scenes, shelf):
    from mvgnn.data.datamodules import SyntheticDataModule

    with pytest.warns(RigWarning, match="a rig in metres") as caught:
        dm = SyntheticDataModule(str(scenes["m"]), test_size=1)
    assert len(messages(caught)) == 1
    torch.testing.assert_close(dm.rig.cameras.t, shelf.cameras.t)
    torch.testing.assert_close(dm.space_size, capture_space_from_cameras(shelf.cameras)[1])


# --- budgets: refused with the number, fast -----------------------------------------------------
def refused(call, pattern: str) -> str:
    start = time.perf_counter()
    with pytest.raises(BudgetError) as info:
        call()
    assert time.perf_counter() - start < 1.0
    assert re.search(pattern, str(info.value)), str(info.value)
    return str(info.value)


def test_the_capture_space_search_is_budgeted(shelf):
    message = refused(lambda: capture_space_from_cameras(shelf.cameras, grid_step=1.0),
                      r"grid_step 1 mm within max_distance 20000 mm of 5 cameras \(8e\+09 "
                      r"points\) would need ~477 GiB, over the 4 GiB memory budget")  # fmt: skip
    assert message.endswith("raise grid_step or lower max_distance, or give the capture space "
                            "(space_center, space_size)")  # fmt: skip


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"r0": 1e9}, r"^search\.r0: 1e\+09 mm at search\.tau0 200 mm makes a first level of "
                      r"~5\.24e\+20 queries per proposal .*over the budget of 100,000 queries"),
        ({"tau0": 0.01, "eps": 0.01}, r"^search\.r0: 300 mm at search\.tau0 0\.01 mm makes a "
                                      r"first level of ~1\.13e\+14 queries"),
        ({"eps": 0.001}, r"^search\.eps: 0\.001 mm makes 9 levels and ~2\.03e\+10 queries"),
        ({"eps": 1e-300}, r"^search\.eps: 1e-300 mm .* makes 503 levels, over the limit of 32"),
        ({"mode": "official", "cube_points": 1000},
         r"^search\.cube_points: 1000 makes 1000\^3 = 1e\+09 queries per proposal"),
        ({"mode": "official", "ray_step": 0.5},
         r"^search\.ray_step: 0\.5 mm puts up to ~2e\+05 queries on each ray"),
        ({"mean_radius": 1e4, "mean_step": 10.0},
         r"^search\.mean_radius: 10000 mm at mean_step 10 mm makes a ball of ~4\.19e\+09"),
    ],
)  # fmt: skip
def test_the_crg_search_is_budgeted(change, pattern):
    from mvgnn.models.search import SEARCH_DEFAULTS, check_search_settings

    refused(lambda: check_search_settings({**SEARCH_DEFAULTS, **change}, "search"), pattern)


def test_the_shipped_search_settings_pass():
    from mvgnn.models.search import SEARCH_DEFAULTS, check_search_settings

    for change in ({}, {"eps": 200.0, "mean_radius": 250.0}, {"tau0": 100.0, "eps": 25.0},
                   {"mode": "official"}):  # fmt: skip
        check_search_settings({**SEARCH_DEFAULTS, **change}, "search")
    with pytest.raises(ValueError, match=r"search\.r0: inf is not a finite number"):
        check_search_settings({**SEARCH_DEFAULTS, "r0": float("inf")}, "search")


def test_the_lattices_refuse_before_allocating():
    from mvgnn.models.search import ball_lattice, ball_lattice_size, search_levels

    refused(lambda: ball_lattice(1e9, 200.0), r"ball_lattice: a ball of radius 1e\+09 mm at step "
                                              r"200 mm .* would need ~.* EiB")  # fmt: skip
    refused(lambda: search_levels(eps=1e-300), r"makes 503 levels, over the limit of 32")
    assert ball_lattice_size(300, 200) == 19 and ball_lattice_size(180, 50) == 179


def test_an_infer_run_with_search_r0_1e9_is_refused_before_any_frame(scenes, tmp_path):
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"search\.r0: 1e\+09 mm at search\.tau0"):
        run_infer(tmp_path, f"rig={scenes['mm']}", f"detections={scenes['file']}",
                  "pipeline=epi_crg", "search.r0=1e9", "compile=false")  # fmt: skip
    assert time.perf_counter() - start < 20  # the chain's setup, no search
    assert not (tmp_path / "poses.json").exists()


def test_the_volumetric_grid_is_budgeted(scenes):
    from mvgnn.data.user_frames import load_user_frames as load
    from mvgnn.models.volumetric_detector import VolumetricPersonDetector

    frame = load(scenes["mm"], scenes["file"])[0]
    detector = VolumetricPersonDetector(voxel_mm=5.0)
    refused(lambda: detector.voxel_centres(frame),
            r"VolumetricPersonDetector: voxel_mm 5 mm over space_size \[8600\.0, 6800\.0, "
            r"2000\.0\] mm: a volumetric grid of 1720 x 1360 x 400 = 9\.36e\+08 voxels would "
            r"need ~1\.02 TiB, over the 4 GiB memory budget; raise voxel_mm")  # fmt: skip
    assert VolumetricPersonDetector(voxel_mm=100.0).voxel_centres(frame).shape[0] == 116960


def test_the_bench_refuses_its_space_sizes_before_timing(shelf):
    from mvgnn.bench import _check_space_sizes
    from mvgnn.models.volumetric_detector import VolumetricPersonDetector

    detector = VolumetricPersonDetector()

    def cfg(**values):
        base = {"space_sizes": [8000, 16000], "voxel_mm": 100.0, "volumetric_max_voxels": 3000000}
        return OmegaConf.create({**base, **values})

    _check_space_sizes(cfg(), shelf, detector)
    _check_space_sizes(cfg(space_sizes=[8000, 1e6]), shelf, detector)  # skipped: no allocation
    refused(lambda: _check_space_sizes(cfg(space_sizes=[8000, 1e6], volumetric_max_voxels=10**12),
                                       shelf, detector),
            r"^space_sizes: 1e\+06 mm at voxel_mm 100 mm: a volumetric grid of 10000 x 10000 x "
            r"20 = 2e\+09 voxels would need ~2\.18 TiB.*lower volumetric_max_voxels")  # fmt: skip
    with pytest.raises(ValueError, match=r"space_sizes: \[-5\.0\] in \[8000, -5\.0\], expected"):
        _check_space_sizes(cfg(space_sizes=[8000, -5.0]), shelf, detector)
    with pytest.raises(ValueError, match=r"voxel_mm: 0\.0, expected a positive length"):
        _check_space_sizes(cfg(voxel_mm=0.0), shelf, detector)
