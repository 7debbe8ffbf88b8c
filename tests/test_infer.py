"""``mvgnn-infer``'s own work: detections in, a version 2 poses file out, frame by frame.

The chain here is a cheap one (Epi + triangulation + the shipped PRG at a fixed threshold):
these tests are about what the app does around the chain. The best chain through the user's
door is tested in ``test_user_door.py``; every README command in ``test_readme.py``.
"""

from __future__ import annotations

import hashlib
import json
import re
import warnings

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra

from mvgnn.data.readers import (
    DetectionSequence,
    load_shipped_rig,
    write_detections,
    write_openpose_folder,
    write_rig_yaml,
)
from mvgnn.infer import _OutputMapping, infer
from mvgnn.io import read_poses
from mvgnn.pipeline import FramePoses
from mvgnn.skeletons import OUTPUT_SKELETONS, get_skeleton
from tests._people import canonical_as_body25

CHEAP = ["pipeline=epi_tri", "threshold=0.8", "progress=false"]


def run(tmp_path, *overrides, name: str = "run") -> dict:
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("infer", [*CHEAP, *overrides])
    cfg.paths.output_dir = str(tmp_path / name)
    return infer(cfg)


@pytest.fixture(scope="module")
def shelf_people(tmp_path_factory):
    """Six synthetic Shelf-rig scenes as canonical15 top-down people and the rig's file."""
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.data.user_frames import frames_to_detections

    folder = tmp_path_factory.mktemp("shelf_people")
    scenes = SyntheticDataModule("shelf", test_size=6).dataset("test")
    detections = frames_to_detections([scenes.frame(i) for i in range(6)])
    rig = write_rig_yaml(load_shipped_rig("shelf"), folder / "rig.yaml")
    return rig, detections


@pytest.fixture(scope="module")
def openpose_folder(shelf_people, tmp_path_factory):
    """The scenes as OpenPose BODY_25 JSON folders, frames numbered 40..45; camera '3' lacks
    frame 42 and its frame 44 file is truncated."""
    from mvgnn.data.readers import DetectionFrame

    rig, detections = shelf_people
    bodies = [[canonical_as_body25(p) for p in people] for people in detections.frames]
    frames = [
        DetectionFrame(40 + f, dict(zip(detections.views, views, strict=True)))
        for f, views in enumerate(bodies)
    ]
    folder = tmp_path_factory.mktemp("openpose") / "op"
    write_openpose_folder(folder, frames, detections.views, prefix="take")
    (folder / "3" / "take_000000000042_keypoints.json").unlink()
    bad = folder / "3" / "take_000000000044_keypoints.json"
    bad.write_text(bad.read_text()[:50])
    return rig, folder


def test_openpose_folders_give_a_version_2_poses_file(openpose_folder, tmp_path):
    rig, folder = openpose_folder
    with pytest.warns(UserWarning) as caught:
        summary = run(tmp_path, f"rig={rig}", f"detections={folder}", "output_skeleton=shelf14",
                      "fps=25", "pictures=2")  # fmt: skip
    messages = [str(w.message) for w in caught]
    missing = [m for m in messages if "camera '3': no file for frames 42" in m]
    assert len(missing) == 1 and "those frames have the other views" in missing[0]
    truncated = [m for m in messages if "take_000000000044_keypoints.json" in m]
    assert len(truncated) == 1 and "left out of the frame" in truncated[0]

    poses = read_poses(tmp_path / "run" / "poses.json")
    assert poses.version == 2 and poses.skeleton == "shelf14" and poses.fps == 25.0
    assert poses.mapping == "canonical15_to_shelf14_4da"
    assert [f.frame for f in poses.frames] == [40, 41, 42, 43, 44, 45]
    views = {f.frame: f.views for f in poses.frames}
    assert views[41] == ("0", "1", "2", "3", "4")
    assert views[42] == views[44] == ("0", "1", "2", "4")
    assert sum(len(f.poses) for f in poses.frames) >= 6
    for frame in poses.frames:
        assert frame.ids == (None,) * len(frame.poses)
        assert frame.poses.shape[1:] == (14, 3) and frame.confidence.shape[1:] == (14,)
        assert ((frame.confidence >= 0) & (frame.confidence <= 1)).all()
        assert np.isfinite(frame.poses).all()  # with PRG every joint has an estimate
    assert poses.source["detections_skeleton"] == "body25"
    chain = poses.chain
    assert chain["threshold"] == 0.8 and chain["settings"]["matcher"] == "epipolar"
    prg = chain["checkpoints"]["prg_checkpoint"]
    with open(prg["file"], "rb") as f:
        assert prg["sha256"] == hashlib.sha256(f.read()).hexdigest()
    assert summary["frames"] == 6 and summary["problems"] == 1
    assert poses.summary["frames"] == 6 and poses.summary["problems"] == 1
    pictures = sorted(p.name for p in (tmp_path / "run" / "pictures").iterdir())
    assert pictures == ["frame_000040_scene.png", "frame_000040_views.png",
                        "frame_000045_scene.png", "frame_000045_views.png"]  # fmt: skip
    assert not list((tmp_path / "run").glob(".*"))  # no temporary file or folder left


def test_the_summary_gives_medians_and_the_warm_up_apart(openpose_folder, tmp_path):
    rig, folder = openpose_folder
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summary = run(tmp_path, f"rig={rig}", f"detections={folder}", "pictures=0")
    ms = summary["ms_per_frame"]
    assert summary["timed_frames"] == 6 - 3  # after the three warm-up frames
    assert {"evidence", "localise", "initial_poses", "prg", "total"} <= set(ms)
    assert ms["total"] >= max(v for k, v in ms.items() if k != "total")
    assert summary["warmup_s"] > 0 and summary["setup_s"] > 0


def test_frames_are_read_one_at_a_time(openpose_folder, tmp_path, monkeypatch):
    """A frame's files are read when the frame is reached, after the previous frame ran."""
    import mvgnn.data.readers.openpose_json as openpose_json
    from mvgnn.pipeline import PosePipeline

    rig, folder = openpose_folder
    read, seen = [], []
    loader = openpose_json.read_openpose_file

    def reading(path, *args, **kwargs):
        read.append(path.name)
        return loader(path, *args, **kwargs)

    call = PosePipeline.__call__

    def estimating(self, frame):
        seen.append((frame.index, len(read)))
        return call(self, frame)

    monkeypatch.setattr(openpose_json, "read_openpose_file", reading)
    monkeypatch.setattr(PosePipeline, "__call__", estimating)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run(tmp_path, f"rig={rig}", f"detections={folder}", "pictures=0")
    opened = {}
    for name in read:
        number = int(re.search(r"_(\d+)_keypoints", name).group(1))
        opened[number] = opened.get(number, 0) + 1
    cumulative = np.cumsum([opened[n] for n in sorted(opened)])
    sniffed = len(read) - sum(opened[n] for n in sorted(opened))  # none, or the skeleton's sniff
    for position, (index, count) in enumerate(seen):
        assert count <= cumulative[position] + max(sniffed, 0) + 10 * 5, (index, count)
        assert count < len(read) or position == len(seen) - 1


def test_nothing_is_half_written_when_a_run_fails(openpose_folder, tmp_path, monkeypatch):
    from mvgnn.pipeline import PosePipeline

    rig, folder = openpose_folder
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run(tmp_path, f"rig={rig}", f"detections={folder}", "pictures=2")
    before = (tmp_path / "run" / "poses.json").read_bytes()
    pictures = sorted((tmp_path / "run" / "pictures").iterdir())
    calls = []
    call = PosePipeline.__call__

    def failing(self, frame):
        calls.append(frame.index)
        if len(calls) == 4:
            raise RuntimeError("the machine went away")
        return call(self, frame)

    monkeypatch.setattr(PosePipeline, "__call__", failing)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(RuntimeError, match="went away"):  # in a folder of its own
            run(tmp_path, f"rig={rig}", f"detections={folder}", "pictures=6", name="other")
        calls.clear()
        with pytest.raises(RuntimeError, match="went away"):  # over the earlier run
            run(tmp_path, f"rig={rig}", f"detections={folder}", "pictures=6", "overwrite=true")
    assert before and pictures  # the first run wrote both
    for name in ("other", "run"):  # neither half a file nor an earlier run's outputs
        assert sorted(p.name for p in (tmp_path / name).iterdir()) == [], name


def test_a_sequence_where_no_one_is_found_says_so(shelf_people, tmp_path):
    rig, detections = shelf_people
    blank = DetectionSequence(
        detections.skeleton, detections.views,
        [[np.zeros((0, 15, 3)) for _ in people] for people in detections.frames],
        detections.indices,
    )  # fmt: skip
    path = write_detections(tmp_path / "blank.json", blank)
    with pytest.warns(UserWarning, match="no one was found in 6 of 6 frames"):
        summary = run(tmp_path, f"rig={rig}", f"detections={path}", "pictures=0")
    assert summary["empty_frames"] == 6 and summary["people_per_frame"] == 0.0
    poses = read_poses(tmp_path / "run" / "poses.json")
    assert [len(f.poses) for f in poses.frames] == [0] * 6


def test_a_frame_with_one_view_is_written_empty_and_counted(openpose_folder, tmp_path):
    import shutil

    rig, folder = openpose_folder
    copy = shutil.copytree(folder, tmp_path / "op")
    for camera in ("1", "2", "3", "4"):
        (copy / camera / "take_000000000043_keypoints.json").unlink()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summary = run(tmp_path, f"rig={rig}", f"detections={copy}", "pictures=0")
    assert summary["few_view_frames"] == 1 and summary["frames"] == 6
    frame = {f.frame: f for f in read_poses(tmp_path / "run" / "poses.json").frames}[43]
    assert frame.views == ("0",) and len(frame.poses) == 0


def test_a_voxelpose_calibration_takes_its_image_size_from_the_command_line(
    data_dir, shelf_people, tmp_path
):
    _, detections = shelf_people
    path = write_detections(tmp_path / "dets.json", detections)
    calibration = data_dir / "shelf" / "calibration_shelf.json"
    with pytest.raises(ValueError, match=r"rig_image_size=\[W,H\]"):
        run(tmp_path, f"rig={calibration}", f"detections={path}", name="no_size")
    summary = run(tmp_path, f"rig={calibration}", "rig_image_size=[1032,776]",
                  f"detections={path}", "pictures=0")  # fmt: skip
    assert summary["frames"] == 6 and summary["people_per_frame"] > 0
    with pytest.raises(ValueError, match=r"rig_image_size: .*expected \[width, height\]"):
        run(tmp_path, f"rig={calibration}", "rig_image_size=[1032]", f"detections={path}")


@pytest.mark.parametrize("skeleton", sorted(OUTPUT_SKELETONS))
def test_every_output_skeleton_through_its_registered_mapping(skeleton):
    """Joints copied or made from canonical15, NaN with confidence 0 where no canonical
    joint can make them; a joint's confidence the lowest of the joints it is made of."""
    rng = np.random.default_rng(0)
    pose = torch.as_tensor(rng.normal(0, 300, (2, 15, 3)) + np.array([0, 0, 1000]))
    confidence = torch.as_tensor(rng.uniform(0.2, 1, (2, 15)))
    missing = torch.zeros(2, 15, dtype=torch.bool)
    source = get_skeleton("canonical15").index("left_wrist")
    missing[1, source] = True
    found = FramePoses(pose, torch.tensor([0.9, 0.8]), pose[:, 2], pose, confidence, missing,
                       "canonical15")  # fmt: skip
    with_prg = _OutputMapping(skeleton, estimated=True)
    poses, _, conf, _, unseen = with_prg(found)
    target = get_skeleton(skeleton)
    assert poses.shape == (2, target.num_joints, 3) and conf.shape == (2, target.num_joints)
    assert with_prg.name == (None if skeleton == "canonical15" else OUTPUT_SKELETONS[skeleton])
    made = np.isfinite(poses[0]).all(-1)
    assert (conf[:, ~made] == 0).all() and (conf[:, made] > 0).all()
    if "left_wrist" in target.joints:
        wrist = target.index("left_wrist")
        np.testing.assert_allclose(poses[:, wrist], pose[:, source].numpy())
        assert conf[0, wrist] == pytest.approx(float(confidence[0, source]))
        assert unseen[1, wrist] and not unseen[0].any()
    if skeleton == "coco17":
        face = [target.index(j) for j in ("nose", "left_eye", "right_eye", "left_ear", "right_ear")]
        assert not made[face].any() and made.sum() == 12
    # Without PRG a joint not found is only a placeholder: not found, confidence 0.
    poses, _, conf, _, _ = _OutputMapping(skeleton, estimated=False)(found)
    if "left_wrist" in target.joints:
        assert np.isnan(poses[1, target.index("left_wrist")]).all()
        assert conf[1, target.index("left_wrist")] == 0
    assert np.isfinite(poses[0][made]).all()


def test_an_unknown_output_skeleton_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(ValueError, match=r"output_skeleton|unknown output skeleton|known"):
        run(tmp_path, "rig=shelf", "detections=nothing.json", "output_skeleton=smpl24")
    assert not (tmp_path / "run").exists()


def test_poses_files_of_version_1_are_still_read(tmp_path):
    from mvgnn.data.predictions import FramePredictions, write_predictions

    path = write_predictions(
        tmp_path / "old.json",
        [FramePredictions(3, np.ones((1, 15, 3)), np.array([0.5]), np.full((1, 15), 0.7))],
        joints="canonical15",
    )
    old = read_poses(path)
    assert old.version == 1 and old.skeleton == "canonical15"
    assert old.frames[0].frame == 3 and old.frames[0].confidence[0, 0] == 0.7
    assert json.loads(path.read_text()).get("version") is None


def test_joints_canonical15_lacks_are_triangulated_from_the_detections(openpose_folder, tmp_path):
    """COCO-17 out of BODY_25 in: the ears (in the detections, here at the head centre) are
    triangulated from them, onto the head the chain triangulates from the same points; the
    nose and eyes (not detected) are not found."""
    rig, folder = openpose_folder
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run(tmp_path, f"rig={rig}", f"detections={folder}", "output_skeleton=coco17",
            "pictures=0", name="coco")  # fmt: skip
        # The heads triangulated as the ears are (no PRG moving them): the same 2D points.
        run(tmp_path, f"rig={rig}", f"detections={folder}", "pictures=0", "prg_checkpoint=null",
            name="canonical")  # fmt: skip
    coco = read_poses(tmp_path / "coco" / "poses.json")
    canonical = read_poses(tmp_path / "canonical" / "poses.json")
    assert coco.mapping == "canonical15_to_coco17"
    filled = coco.summary and read_json(tmp_path / "coco" / "poses.json")["detector_joints"]
    assert filled == {"skeleton": "body25", "joints": ["nose", "left_eye", "right_eye",
                                                        "left_ear", "right_ear"]}  # fmt: skip
    skel = get_skeleton("coco17")
    ears = list(skel.indices(("left_ear", "right_ear")))
    face = list(skel.indices(("nose", "left_eye", "right_eye")))
    people = found = 0
    for mine, theirs in zip(coco.frames, canonical.frames, strict=True):
        assert np.isnan(mine.poses[:, face]).all() and (mine.confidence[:, face] == 0).all()
        for pose, head, score in zip(mine.poses, theirs.poses[:, 1], mine.scores, strict=True):
            if score < 0.3:  # a ghost of this cheap chain's: whose ears, nobody knows
                continue
            people += 1
            if np.isfinite(pose[ears]).all():
                found += 1
                assert np.linalg.norm(pose[ears] - head, axis=-1).max() < 1.0
    assert people > 0 and found >= people // 2, (found, people)


def read_json(path):
    return json.loads(path.read_text())


def test_the_chain_record_names_a_target_estimators_shipped_checkpoint():
    from types import SimpleNamespace

    from mvgnn.assets import checkpoint_path
    from mvgnn.infer import _chain

    target = "mvgnn.models.estimators.volumetric_estimator"
    settings = {"estimator": {"name": None, "_target_": target, "checkpoint": "shipped"}}
    record = _chain(None, settings, SimpleNamespace(matcher=None))
    digest = hashlib.sha256(checkpoint_path("volumetric").read_bytes()).hexdigest()
    assert digest in json.dumps(record["checkpoints"]["estimator"])
