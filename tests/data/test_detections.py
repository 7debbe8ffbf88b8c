"""A user's 2D detections: the mvgnn detections JSON (as a sequence and as a stream), writing,
format detection, bad input. OpenPose and MMPose folders: test_openpose_json.py,
test_mmpose_json.py."""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest

from mvgnn.data.readers import (
    DETECTION_SKELETONS,
    MAX_CLAMPED_SCORE,
    DetectionFrame,
    DetectionSequence,
    DetectionStream,
    ReaderError,
    open_detections,
    read_detections,
    write_detections,
)
from mvgnn.skeletons import get_skeleton


def random_people(rng, count: int, num_joints: int) -> np.ndarray:
    """``[count, J, 3]`` people: pixels in a 1000 x 800 image, scores in [0, 1], some 0."""
    people = np.column_stack(
        [rng.uniform(0, 1000, count * num_joints), rng.uniform(0, 800, count * num_joints)]
    )
    scores = rng.uniform(0, 1, count * num_joints)
    scores[rng.random(scores.size) < 0.2] = 0.0
    return np.column_stack([people, scores]).reshape(count, num_joints, 3)


def random_sequence(skeleton: str, seed: int = 0) -> DetectionSequence:
    rng = np.random.default_rng(seed)
    num_joints = get_skeleton(skeleton).num_joints
    views = ["cam_b", "cam_a", "cam_c"]
    frames = [
        [random_people(rng, int(rng.integers(0, 3)), num_joints) for _ in views] for _ in "xyz"
    ]
    return DetectionSequence(skeleton, views, frames, [10, 11, 15], "memory")


def person(num_joints: int, score: float = 0.9) -> list[list[float]]:
    return [[100.0 + j, 200.0 + j, score] for j in range(num_joints)]


def write_json(path, data) -> str:
    path.write_text(json.dumps(data))
    return str(path)


def assert_same(a: DetectionSequence, b: DetectionSequence) -> None:
    assert (a.skeleton, a.views, a.indices) == (b.skeleton, b.views, b.indices)
    assert len(a.frames) == len(b.frames)
    for frame_a, frame_b in zip(a.frames, b.frames, strict=True):
        for people_a, people_b in zip(frame_a, frame_b, strict=True):
            np.testing.assert_array_equal(people_a, people_b)


# --- the mvgnn JSON ---------------------------------------------------------------------------
@pytest.mark.parametrize("skeleton", DETECTION_SKELETONS)
def test_write_then_read_gives_the_sequence_back_exactly(tmp_path, skeleton):
    sequence = random_sequence(skeleton)
    path = write_detections(tmp_path / "dets.json", sequence)
    back = read_detections(path)
    assert_same(back, sequence)
    assert back.source == str(path)
    assert sum(p.shape[0] for f in back.frames for p in f) > 0
    assert os.listdir(tmp_path) == ["dets.json"]  # no temporary file left behind


def test_a_hand_written_file_reads_with_defaults(tmp_path):
    path = write_json(
        tmp_path / "dets.json",
        {
            "skeleton": "coco17",
            "views": ["cam0", "cam1", "cam2"],
            "frames": [
                {"cam0": [person(17), person(17, 0.5)], "cam1": []},
                {"cam2": [person(17, 1.03)], "index": 7},
            ],
        },
    )
    sequence = read_detections(path)
    assert sequence.skeleton == "coco17" and sequence.views == ["cam0", "cam1", "cam2"]
    assert sequence.indices == [0, 7]  # the list position where "index" is left out
    shapes = [[people.shape for people in frame] for frame in sequence.frames]
    assert shapes == [[(2, 17, 3), (0, 17, 3), (0, 17, 3)], [(0, 17, 3), (0, 17, 3), (1, 17, 3)]]
    np.testing.assert_array_equal(sequence.frames[0][0][1], np.array(person(17, 0.5)))
    assert sequence.frames[0][0].dtype == np.float64
    # OpenPose-style scores a little above 1 are clamped, not rejected.
    assert (sequence.frames[1][2][..., 2] == 1.0).all()


def test_write_replaces_an_existing_file_and_cleans_up_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "dets.json"
    write_detections(path, random_sequence("coco17", seed=1))
    new = random_sequence("coco17", seed=2)
    write_detections(path, new)
    assert_same(read_detections(path), new)

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_detections(path, random_sequence("coco17", seed=3))
    assert_same(read_detections(path), new)  # the old file is intact
    assert os.listdir(tmp_path) == ["dets.json"]


def valid(**changes) -> dict:
    data = {
        "skeleton": "coco17",
        "views": ["cam0", "cam1"],
        "frames": [{"cam0": [person(17)], "cam1": [person(17)]} for _ in range(4)],
    }
    data.update(changes)
    return data


def with_person(rows, frame: int = 3, view: str = "cam1") -> dict:
    data = valid()
    data["frames"][frame][view] = [rows]
    return data


def with_joint(row, joint: int = 5) -> dict:
    rows = person(17)
    rows[joint] = row
    return with_person(rows)


def without(key: str) -> dict:
    return {k: v for k, v in valid().items() if k != key}


JOINT5 = "frames[3]['cam1'][0][5] (left_shoulder)"
KNOWN = "expected one of coco17, coco18, body25, halpe26, coco_wholebody133, canonical15"
BAD_FILES = {
    "missing skeleton": (without("skeleton"), "missing key 'skeleton'"),
    "missing views": (without("views"), "missing key 'views'"),
    "missing frames": (without("frames"), "missing key 'frames'"),
    "unknown skeleton": (valid(skeleton="h36m"), f"'skeleton': \"h36m\" is not known, {KNOWN}"),
    "views not a list": (valid(views="cam0"), "'views': expected a non-empty list"),
    "duplicate views": (valid(views=["cam0", "cam1", "cam0"]), "'views': camera 'cam0' repeats"),
    "frames not a list": (valid(frames={"cam0": []}), "'frames': expected a non-empty list"),
    "frame not an object": (valid(frames=[[]]), "frames[0]: expected an object"),
    "unknown view": (
        valid(frames=[{"cam0": [], "cam9": []}]),
        "frames[0]: view 'cam9' is not in 'views' ['cam0', 'cam1']",
    ),
    "index not an integer": (valid(frames=[{"index": "3"}]), "frames[0]['index']: expected an int"),
    "repeated index": (
        valid(frames=[{"index": 2}, {"index": 2}]),
        "frames[1]['index']: 2 repeats frames[0]",
    ),
    "people not a list": (
        valid(frames=[{"cam1": {"x": 1}}]),
        "frames[0]['cam1']: expected a list of people",
    ),
    "wrong joint count": (
        with_person(person(16)),
        "frames[3]['cam1'][0]: 16 joints, expected 17 (coco17)",
    ),
    "row of 2 numbers": (
        with_joint([1.0, 2.0]),
        f"{JOINT5}: expected 3 numbers [x, y, score], got [1.0, 2.0]",
    ),
    "row with a string": (with_joint([1.0, "2", 0.5]), f"{JOINT5}: expected 3 numbers"),
    "row with null": (with_joint([1.0, None, 0.5]), f"{JOINT5}: expected 3 numbers"),
    "NaN": (with_joint([float("nan"), 2.0, 0.5]), f"{JOINT5}: a NaN or infinite value"),
    "infinity": (with_joint([1.0, float("inf"), 0.5]), f"{JOINT5}: a NaN or infinite value"),
    "negative score": (with_joint([1.0, 2.0, -0.1]), f"{JOINT5}: score -0.1, expected in [0, 1]"),
    "score above 1.05": (with_joint([1.0, 2.0, 1.2]), f"{JOINT5}: score 1.2, expected in [0, 1]"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_files_name_the_file_and_the_field(tmp_path, case):
    data, message = BAD_FILES[case]
    path = write_json(tmp_path / "dets.json", data)
    with pytest.raises(ReaderError, match=re.escape(f"{path}: {message}")):
        read_detections(path)


def test_valid_helpers_are_valid(tmp_path):
    # The bad cases above differ from this file by the one fault they name.
    assert len(read_detections(write_json(tmp_path / "ok.json", valid()))) == 4


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"skeleton": "coco17",\n "views": [', "line 2, column 12: not valid JSON"),
        ("[1, 2]", "expected a JSON object {'skeleton', 'views', 'frames'}"),
        ('{"version": 1.3, "people": []}', "this looks like one OpenPose *_keypoints.json file"),
    ],
)
def test_files_that_are_not_detections(tmp_path, text, message):
    path = tmp_path / "dets.json"
    path.write_text(text)
    with pytest.raises(ReaderError, match=re.escape(f"{path}: {message}")):
        read_detections(path)


def test_a_missing_file_is_a_reader_error(tmp_path):
    with pytest.raises(ReaderError, match="cannot be read"):
        read_detections(tmp_path / "nowhere.json")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"skeleton": "h36m"}, "skeleton 'h36m', expected one of"),
        ({"views": ["a", "a"]}, "views ['a', 'a'] are not unique"),
        ({"indices": [0, 0]}, "indices are not unique"),
        ({"indices": [0]}, "1 indices for 2 frames"),
        ({"frames": [[np.zeros((1, 17, 3))], [np.zeros((0, 17, 3))]]}, "frames[0] has 1 views"),
        ({"frames": [[np.zeros((1, 15, 3))] * 2] * 2}, "has shape (1, 15, 3), expected [P, 17, 3]"),
        ({"frames": [[np.full((1, 17, 3), np.nan)] * 2] * 2}, "NaN or inf"),
        ({"frames": [[np.full((1, 17, 3), 2.0)] * 2] * 2}, "score outside [0, 1]"),
        ({"fps": 0.0}, "fps 0.0, expected a positive number or None"),
    ],
)
def test_a_sequence_checks_its_contents(change, message):
    fields = {
        "skeleton": "coco17",
        "views": ["a", "b"],
        "frames": [[np.zeros((1, 17, 3)), []], [[], np.zeros((2, 17, 3))]],
        "indices": [0, 1],
    }
    DetectionSequence(**fields)  # valid as it is: empty views may be given as []
    with pytest.raises(ValueError, match=re.escape(message)):
        DetectionSequence(**(fields | change))


def test_every_skeleton_is_known():
    assert DETECTION_SKELETONS == (
        "coco17",
        "coco18",
        "body25",
        "halpe26",
        "coco_wholebody133",
        "canonical15",
    )
    for name in DETECTION_SKELETONS:
        get_skeleton(name)  # registered


def test_fps_is_written_and_read_back(tmp_path):
    sequence = random_sequence("halpe26")
    sequence = DetectionSequence(
        sequence.skeleton, sequence.views, sequence.frames, sequence.indices, fps=29.97
    )
    back = read_detections(write_detections(tmp_path / "dets.json", sequence))
    assert back.fps == 29.97
    assert_same(back, sequence)
    assert open_detections(tmp_path / "dets.json").fps == 29.97
    assert read_detections(write_json(tmp_path / "no_fps.json", valid())).fps is None


@pytest.mark.parametrize("fps", [0, -25, "25", True, None])
def test_a_bad_fps_is_an_error(tmp_path, fps):
    data = valid()
    data["fps"] = fps
    path = write_json(tmp_path / "dets.json", data)
    if fps is None:
        assert open_detections(path).fps is None
        return
    with pytest.raises(ReaderError, match=re.escape(f"{path}: 'fps': expected a positive")):
        open_detections(path)


# --- the mvgnn JSON as a stream ---------------------------------------------------------------
def test_the_mvgnn_json_opens_as_a_stream(tmp_path):
    data = valid(views=["cam0", "cam1", "cam2"])
    data["frames"] = [
        {"index": 7, "cam0": [person(17)], "cam1": []},
        {"index": 3, "cam2": [person(17), person(17, 0.5)]},
    ]
    path = write_json(tmp_path / "dets.json", data)
    stream = open_detections(path)
    assert isinstance(stream, DetectionStream)
    assert (stream.skeleton, stream.views, stream.source) == ("coco17", data["views"], path)
    assert stream.numbers == [3, 7] and len(stream) == 2 and stream.fps is None
    frames = list(stream)
    assert all(isinstance(f, DetectionFrame) for f in frames)
    assert [f.number for f in frames] == [3, 7]
    # A view left out of a frame of the mvgnn JSON has no one: it is there, empty.
    shapes = [{view: people.shape for view, people in f.people.items()} for f in frames]
    assert shapes == [
        {"cam0": (0, 17, 3), "cam1": (0, 17, 3), "cam2": (2, 17, 3)},
        {"cam0": (1, 17, 3), "cam1": (0, 17, 3), "cam2": (0, 17, 3)},
    ]
    assert all(f.problems == () for f in frames)
    assert stream.report() == [f"camera {v!r}: all 2 frames (3, 7)" for v in data["views"]]
    np.testing.assert_array_equal(stream.frame(3).people["cam2"][1], np.array(person(17, 0.5)))
    with pytest.raises(KeyError):
        stream.frame(4)


def test_a_fault_of_one_view_is_a_problem_of_its_frame(tmp_path):
    path = write_json(tmp_path / "dets.json", with_joint([1.0, 2.0, -0.1]))
    frames = list(open_detections(path))
    assert len(frames) == 4 and [f.problems for f in frames[:3]] == [()] * 3
    assert set(frames[3].people) == {"cam0"}  # cam1 of frame 3 is dropped, the rest read
    assert frames[3].problems == (
        f"{path}: {JOINT5}: score -0.1, expected in [0, 1] (0 = not "
        "detected; up to 1.05 is read as 1)",
    )
    # read_detections raises it, or with strict=False reads the view as empty.
    with pytest.raises(ReaderError, match=re.escape(f"{path}: {JOINT5}: score -0.1")):
        read_detections(path)
    sequence = read_detections(path, strict=False)
    assert sequence.frames[3][1].shape == (0, 17, 3) and sequence.frames[3][0].shape[0] == 1
    assert sequence.problems == frames[3].problems
    # A strict stream raises it when the frame is read.
    stream = open_detections(path, strict=True)
    assert stream.strict and stream.frame(2).problems == ()
    with pytest.raises(ReaderError, match=re.escape(f"{path}: {JOINT5}: score -0.1")):
        stream.frame(3)


def test_views_pick_and_order_the_cameras(tmp_path):
    path = write_json(tmp_path / "dets.json", valid(views=["cam0", "cam1"]))
    stream = open_detections(path, views=["cam1"])
    assert stream.views == ["cam1"] and set(next(iter(stream)).people) == {"cam1"}
    assert read_detections(path, views=["cam1", "cam0"]).views == ["cam1", "cam0"]
    with pytest.raises(ReaderError, match=re.escape(f"{path}: no camera 'cam7' in the")):
        open_detections(path, views=["cam0", "cam7"])


def test_skeleton_must_match_the_files(tmp_path):
    path = write_json(tmp_path / "dets.json", valid())
    assert open_detections(path, skeleton="coco17").skeleton == "coco17"
    with pytest.raises(ReaderError, match=re.escape(f"{path}: 'skeleton': 'coco17', but")):
        open_detections(path, skeleton="body25")


def test_max_score_raises_the_clamp(tmp_path):
    path = write_json(tmp_path / "dets.json", with_joint([1.0, 2.0, 1.15]))
    with pytest.raises(ReaderError, match="pass max_score to read higher scores as 1"):
        read_detections(path)
    assert MAX_CLAMPED_SCORE == 1.05
    assert read_detections(path, max_score=1.2).frames[3][1][0, 5, 2] == 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"skeleton": "h36m"}, "skeleton='h36m': expected one of coco17"),
        ({"views": "cam0"}, "expected a list of camera names, not one name"),
        ({"views": []}, "expected at least one camera name"),
        ({"views": ["cam0", "cam0"]}, "the names repeat"),
        ({"max_score": 0.5}, "max_score=0.5: expected a finite number of at least 1"),
    ],
)
def test_bad_arguments(tmp_path, kwargs, message):
    path = write_json(tmp_path / "dets.json", valid())
    with pytest.raises(ValueError, match=re.escape(message)):
        open_detections(path, **kwargs)


def test_a_folder_of_no_known_format(tmp_path):
    (tmp_path / "cam0").mkdir()
    (tmp_path / "cam0" / "image.png").write_bytes(b"")
    with pytest.raises(ReaderError, match=re.escape(f"{tmp_path}: no detections found; expected")):
        open_detections(tmp_path)
    with pytest.raises(ReaderError, match="no detections found"):
        read_detections(tmp_path)
