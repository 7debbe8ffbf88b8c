"""MMPose inferencer predictions: one video JSON per camera, or per-camera folders of per-image
JSON; every skeleton, frame numbers, gaps, faults of single frames, streaming, errors."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from mvgnn.data.readers import ReaderError, mmpose_json, open_detections, read_detections
from mvgnn.data.readers.mmpose_json import MMPOSE_JOINTS
from mvgnn.skeletons import get_skeleton

SKELETONS = ["coco17", "halpe26", "coco_wholebody133"]


def random_people(rng, count: int, num_joints: int) -> np.ndarray:
    """``[count, J, 3]`` people: pixels in a 1000 x 800 image, scores in [0, 1]."""
    xy = rng.uniform(0, 1, (count, num_joints, 2)) * [1000, 800]
    return np.concatenate([xy, rng.uniform(0, 1, (count, num_joints, 1))], axis=-1)


def instances(people) -> list[dict]:
    """MMPose's ``split_instances`` of ``people`` ``[P, J, 3]``."""
    return [
        {
            "keypoints": p[:, :2].tolist(),
            "keypoint_scores": p[:, 2].tolist(),
            "bbox": [[10.0, 20.0, 300.0, 400.0]],
            "bbox_score": 0.97,
        }
        for p in people
    ]


def video_folder(root, frames: dict[str, list[int]], num_joints=17, seed=0) -> dict:
    """``root/{camera}.json`` as the inferencer writes a video's predictions; returns
    ``{camera: {frame_id: [P, J, 3]}}``."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    written = {}
    for camera, ids in frames.items():
        written[camera] = {i: random_people(rng, int(rng.integers(0, 3)), num_joints) for i in ids}
        data = [{"frame_id": i, "instances": instances(p)} for i, p in written[camera].items()]
        (root / f"{camera}.json").write_text(json.dumps(data, indent=2))
    return written


def image_folder(root, frames: dict[str, list[int]], num_joints=17, seed=0, name="{:06d}"):
    """``root/{camera}/{camera}_{number}.json`` as the inferencer writes images'
    predictions; returns ``{camera: {number: [P, J, 3]}}``."""
    rng = np.random.default_rng(seed)
    written = {}
    for camera, numbers in frames.items():
        (root / camera).mkdir(parents=True, exist_ok=True)
        written[camera] = {}
        for n in reversed(numbers):
            people = random_people(rng, int(rng.integers(1, 3)), num_joints)
            path = root / camera / f"{camera}_{name.format(n)}.json"
            path.write_text(json.dumps(instances(people)))
            written[camera][n] = people
    return written


def image_file(root, camera: str, number: int):
    return root / camera / f"{camera}_{number:06d}.json"


# --- videos -----------------------------------------------------------------------------------
@pytest.mark.parametrize("skeleton", SKELETONS)
def test_video_predictions_of_every_skeleton(tmp_path, skeleton):
    num_joints = get_skeleton(skeleton).num_joints
    assert MMPOSE_JOINTS[num_joints] == skeleton
    written = video_folder(tmp_path, {"cam1": [0, 1, 2], "cam0": [0, 1, 2]}, num_joints)
    for given in (None, skeleton):
        stream = open_detections(tmp_path, skeleton=given)
        assert stream.skeleton == skeleton and stream.views == ["cam0", "cam1"]
        assert stream.numbers == [0, 1, 2] and stream.source == str(tmp_path)
        for frame in stream:
            assert set(frame.people) == {"cam0", "cam1"} and frame.problems == ()
            for camera, people in frame.people.items():
                assert people.dtype == np.float64 and people.shape[1:] == (num_joints, 3)
                np.testing.assert_array_equal(people, written[camera][frame.number])


def test_video_frame_ids_that_differ_are_reported(tmp_path):
    video_folder(tmp_path, {"a": [0, 1, 2, 3], "b": [0, 2, 3], "c": [10, 11, 12]})
    stream = open_detections(tmp_path)
    assert stream.numbers == [0, 1, 2, 3, 10, 11, 12]
    assert [sorted(f.people) for f in stream][:2] == [["a", "b"], ["a"]]
    assert stream.report() == [
        "camera 'a': no prediction for frames 10-12 (3 of 7)",
        "camera 'b': no prediction for frames 1, 10-12 (4 of 7)",
        "camera 'c': frames 10-12, the others 0-3: no frame in common",
    ]
    sequence = read_detections(tmp_path)
    assert sequence.indices == stream.numbers and sequence.frames[1][1].shape == (0, 17, 3)


def test_the_demo_scripts_files_are_read_too(tmp_path):
    written = video_folder(tmp_path, {"cam0": [0, 1], "cam1": [0, 1]})
    data = json.loads((tmp_path / "cam1.json").read_text())
    (tmp_path / "cam1.json").write_text(json.dumps({"meta_info": {}, "instance_info": data}))
    frame = list(open_detections(tmp_path))[1]
    np.testing.assert_array_equal(frame.people["cam1"], written["cam1"][1])


def _bad_instance(**changes) -> dict:
    instance = instances(np.full((1, 17, 3), 0.5))[0]
    instance.update(changes)
    return {k: v for k, v in instance.items() if v is not None}


FAULTS = {
    "negative score": (
        _bad_instance(keypoint_scores=[0.5] * 16 + [-0.2]),
        "instances[0]: joint 16 (right_ankle): score -0.2, expected in [0, 1]",
    ),
    "score far above 1": (
        _bad_instance(keypoint_scores=[0.5] * 16 + [3.0]),
        "instances[0]: joint 16 (right_ankle): score 3, expected in [0, 1]",
    ),
    "NaN": (
        _bad_instance(keypoints=[[float("nan"), 1.0]] + [[1.0, 1.0]] * 16),
        "instances[0]: joint 0 (nose): a NaN or infinite value",
    ),
    "missing scores": (_bad_instance(keypoint_scores=None), "missing key 'keypoint_scores'"),
    "3D keypoints": (
        _bad_instance(keypoints=[[1.0, 2.0, 3.0]] * 17),
        "'keypoints': expected a list of [x, y] pairs, got rows of 3 numbers",
    ),
    "short scores": (
        _bad_instance(keypoint_scores=[0.5] * 3),
        "'keypoint_scores': expected 17 numbers, got [0.5, 0.5, 0.5]",
    ),
    "unknown count": (
        _bad_instance(keypoints=[[1.0, 2.0]] * 16, keypoint_scores=[0.5] * 16),
        "instances[0]: 'keypoints' has 16 rows, expected 17 (coco17)",
    ),
}


@pytest.mark.parametrize("case", list(FAULTS))
def test_a_bad_video_frame_drops_that_camera_for_that_frame(tmp_path, case):
    instance, message = FAULTS[case]
    written = video_folder(tmp_path, {"cam0": [0, 1, 2], "cam1": [0, 1, 2]})
    path = tmp_path / "cam1.json"
    data = json.loads(path.read_text())
    data[1]["instances"] = [instance]
    path.write_text(json.dumps(data))
    frames = list(open_detections(tmp_path))
    assert [sorted(f.people) for f in frames] == [["cam0", "cam1"], ["cam0"], ["cam0", "cam1"]]
    (problem,) = frames[1].problems
    assert problem.startswith(f"{path}: frame_id 1: instances[0]") and message in problem
    np.testing.assert_array_equal(frames[2].people["cam1"], written["cam1"][2])
    assert frames[0].problems == frames[2].problems == ()


def test_scores_above_one_are_clamped(tmp_path):
    """RTMPose / RTMW's SimCC scores are not normalised: they reach about 1.1-1.3."""
    video_folder(tmp_path, {"cam0": [0], "cam1": [0]})
    path = tmp_path / "cam1.json"
    instance = _bad_instance(keypoint_scores=[1.03, 1.3] * 8 + [1.1])
    path.write_text(json.dumps([{"frame_id": 0, "instances": [instance]}]))
    frame = next(iter(open_detections(tmp_path)))
    assert (frame.people["cam1"][..., 2] == 1.0).all() and frame.problems == ()


def test_cameras_of_different_skeletons(tmp_path):
    video_folder(tmp_path, {"cam0": [0, 1]}, num_joints=17)
    video_folder(tmp_path, {"cam1": [0, 1]}, num_joints=133, seed=1)
    with pytest.raises(ReaderError) as info:
        open_detections(tmp_path)
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'cam1.json'}: frame_id ")
    assert "has 133 rows (coco_wholebody133), but" in message
    assert f"{tmp_path / 'cam0.json'} has 17 (coco17)" in message
    stream = open_detections(tmp_path, skeleton="coco_wholebody133")
    assert stream.skeleton == "coco_wholebody133"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ({"a": 1}, "expected MMPose predictions of a video: a list of frames"),
        ([{"frame_id": 0}], "[0]: expected an object {'frame_id', 'instances'}"),
        ([{"frame_id": "0", "instances": []}], "[0]['frame_id']: expected an integer"),
        (
            [{"frame_id": 3, "instances": []}, {"frame_id": 3, "instances": []}],
            "[1]['frame_id']: 3 repeats",
        ),
        (instances(np.zeros((1, 17, 3))), "holds one image's MMPose predictions"),
        (
            {"skeleton": "coco17", "views": ["a"], "frames": []},
            "this is an mvgnn detections JSON, not MMPose predictions",
        ),
    ],
)
def test_bad_video_files(tmp_path, content, message):
    video_folder(tmp_path, {"cam0": [0]})
    bad = tmp_path / "cam1.json"
    bad.write_text(json.dumps(content))
    with pytest.raises(ReaderError, match=re.escape(f"{bad}: ")) as info:
        open_detections(tmp_path)
    assert message in str(info.value)
    assert open_detections(tmp_path, views=["cam0"]).views == ["cam0"]  # left out: not read


def test_one_video_file_names_the_folder_to_pass(tmp_path):
    video_folder(tmp_path, {"cam0": [0, 1]})
    with pytest.raises(ReaderError, match="this is one camera's MMPose predictions") as info:
        open_detections(tmp_path / "cam0.json")
    assert "pass the folder holding one such JSON per camera" in str(info.value)
    image_folder(tmp_path / "images", {"a": [0]})
    with pytest.raises(ReaderError, match="this is one image's MMPose predictions") as info:
        open_detections(image_file(tmp_path / "images", "a", 0))
    assert "pass the folder holding one sub-folder per camera" in str(info.value)


def test_no_person_in_any_video_needs_a_named_skeleton(tmp_path):
    for camera in ("cam0", "cam1"):
        (tmp_path / f"{camera}.json").write_text(json.dumps([{"frame_id": 0, "instances": []}]))
    with pytest.raises(ReaderError, match="no prediction holds a person"):
        open_detections(tmp_path)
    frame = next(iter(open_detections(tmp_path, skeleton="halpe26")))
    assert frame.people["cam0"].shape == (0, 26, 3)


def test_a_camera_before_the_first_person_is_read_with_the_skeleton_found_later(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps([{"frame_id": 0, "instances": []}]))
    written = video_folder(tmp_path, {"b": [0]}, num_joints=26)
    frame = next(iter(open_detections(tmp_path)))
    assert frame.people["a"].shape == (0, 26, 3)
    np.testing.assert_array_equal(frame.people["b"], written["b"][0])


# --- images -----------------------------------------------------------------------------------
@pytest.mark.parametrize("skeleton", SKELETONS)
def test_image_predictions_of_every_skeleton(tmp_path, skeleton):
    num_joints = get_skeleton(skeleton).num_joints
    written = image_folder(tmp_path, {"1": [0, 1], "0": [0, 1]}, num_joints)
    stream = open_detections(tmp_path)
    assert stream.skeleton == skeleton and stream.views == ["0", "1"]
    for frame in stream:
        for camera, people in frame.people.items():
            np.testing.assert_array_equal(people, written[camera][frame.number])


def test_image_numbers_come_from_the_names(tmp_path):
    written = image_folder(tmp_path, {"a": [9, 10, 11], "b": [10, 11]}, name="{}")
    stream = open_detections(tmp_path)
    assert stream.numbers == [9, 10, 11]
    assert stream.report()[1] == "camera 'b': no file for frames 9 (1 of 3)"
    for frame in stream:
        for camera, people in frame.people.items():
            np.testing.assert_array_equal(people, written[camera][frame.number])


def test_a_bad_image_file_is_a_problem_of_its_frame(tmp_path):
    image_folder(tmp_path, {"a": [0, 1], "b": [0, 1]})
    image_file(tmp_path, "b", 0).write_text("[{")
    image_file(tmp_path, "b", 1).write_text('{"people": []}')
    frames = list(open_detections(tmp_path))
    assert [sorted(f.people) for f in frames] == [["a"], ["a"]]
    assert "not valid JSON" in frames[0].problems[0]
    assert frames[1].problems == (
        f"{image_file(tmp_path, 'b', 1)}: expected one image's MMPose predictions (a list of "
        'instances), got {"people": []}',
    )


def test_an_image_with_no_one_is_an_empty_view(tmp_path):
    image_folder(tmp_path, {"a": [0], "b": [0]})
    image_file(tmp_path, "b", 0).write_text("[]")
    frame = next(iter(open_detections(tmp_path)))
    assert frame.people["b"].shape == (0, 17, 3) and frame.problems == ()


def test_image_frames_are_read_one_by_one(tmp_path, monkeypatch):
    image_folder(tmp_path, {c: list(range(30)) for c in ("a", "b")})
    opened = []
    real = mmpose_json.load_json
    monkeypatch.setattr(mmpose_json, "load_json", lambda p: opened.append(p) or real(p))
    stream = open_detections(tmp_path)
    assert sorted(opened) == [image_file(tmp_path, c, 0) for c in ("a", "b")]  # the skeleton
    opened.clear()
    frames = iter(stream)
    next(frames)
    next(frames)
    assert sorted(opened) == sorted(image_file(tmp_path, c, n) for c in "ab" for n in (0, 1))


def test_an_image_camera_folder_without_files(tmp_path):
    image_folder(tmp_path, {"a": [0]})
    (tmp_path / "b").mkdir()
    with pytest.raises(ReaderError, match=re.escape(f"{tmp_path / 'b'}: no *.json files")):
        open_detections(tmp_path)
