"""A user's 2D detections: the mvgnn detections JSON, OpenPose folders, writing, bad input."""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest

from mvgnn.data.readers import (
    DETECTION_SKELETONS,
    DetectionSequence,
    ReaderError,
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
KNOWN = "expected one of coco17, body25, canonical15"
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


# --- OpenPose folders -------------------------------------------------------------------------
def openpose_file(path, people) -> None:
    """An OpenPose ``--write_json`` file of ``people`` ``[P, 25, 3]`` (or flat lists)."""
    entries = [
        {"person_id": [-1], "pose_keypoints_2d": np.asarray(p).ravel().tolist()} for p in people
    ]
    path.write_text(json.dumps({"version": 1.3, "people": entries}))


def openpose_folder(root, counts: dict[str, int], seed: int = 0) -> dict:
    """Folders ``root/{view}`` with ``counts[view]`` files; returns ``{view: [[P, 25, 3]]}``."""
    rng = np.random.default_rng(seed)
    written = {}
    for view, count in counts.items():
        (root / view).mkdir(parents=True)
        written[view] = []
        # Written in reverse so that the reader must sort by name, not by creation.
        for f in reversed(range(count)):
            people = random_people(rng, int(rng.integers(0, 3)), 25)
            openpose_file(root / view / f"video_{f:012d}_keypoints.json", people)
            written[view].insert(0, people)
    return written


def test_openpose_folders_read_as_body25(tmp_path):
    written = openpose_folder(tmp_path, {"cam_b": 3, "cam_a": 3})
    (tmp_path / ".hidden").mkdir()
    (tmp_path / "notes.txt").write_text("not a view")
    (tmp_path / "cam_a" / "video_000000000000_rendered.png").write_bytes(b"")
    sequence = read_detections(tmp_path)
    assert sequence.skeleton == "body25"
    assert sequence.views == ["cam_a", "cam_b"]
    assert sequence.indices == [0, 1, 2] and sequence.source == str(tmp_path)
    for f in range(3):
        for v, view in enumerate(sequence.views):
            np.testing.assert_array_equal(sequence.frames[f][v], written[view][f])


def test_openpose_scores_slightly_above_one_are_clamped(tmp_path):
    (tmp_path / "c0").mkdir()
    (tmp_path / "c1").mkdir()
    people = np.full((1, 25, 3), 10.0)
    people[..., 2] = 1.02
    openpose_file(tmp_path / "c0" / "a_keypoints.json", people)
    openpose_file(tmp_path / "c1" / "a_keypoints.json", [])
    sequence = read_detections(tmp_path)
    assert (sequence.frames[0][0][..., 2] == 1.0).all()
    assert sequence.frames[0][1].shape == (0, 25, 3)


def test_openpose_views_must_hold_the_same_number_of_files(tmp_path):
    openpose_folder(tmp_path, {"cam0": 3, "cam1": 2})
    with pytest.raises(
        ReaderError, match=re.escape(f"{tmp_path / 'cam1'}: 2 *_keypoints.json files, but")
    ) as info:
        read_detections(tmp_path)
    assert f"{tmp_path / 'cam0'} has 3" in str(info.value)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ([1.0] * 54, "54 values: OpenPose's COCO-18 model, which is not supported"),
        ([1.0] * 72, "72 values, expected 75 (BODY_25"),
        ([1.0] * 73 + [2.0, 1.5], "joint 24 (right_heel): score 1.5, expected in [0, 1]"),
        ("abc", "expected a flat list of numbers"),
    ],
)
def test_bad_openpose_files(tmp_path, values, message):
    openpose_folder(tmp_path, {"cam0": 1, "cam1": 1})
    bad = tmp_path / "cam1" / "video_000000000000_keypoints.json"
    openpose_file(bad, [])
    data = json.loads(bad.read_text())
    data["people"] = [{"pose_keypoints_2d": values}]
    bad.write_text(json.dumps(data))
    with pytest.raises(ReaderError, match=re.escape(f"{bad}: people[0]: ")) as info:
        read_detections(tmp_path)
    assert message in str(info.value)


def test_openpose_folder_errors(tmp_path):
    with pytest.raises(ReaderError, match="no camera sub-folders"):
        read_detections(tmp_path)
    (tmp_path / "cam0").mkdir()
    with pytest.raises(ReaderError, match=re.escape(f"{tmp_path / 'cam0'}: no *_keypoints.json")):
        read_detections(tmp_path)
    (tmp_path / "cam0" / "x_keypoints.json").write_text('{"version": 1.3}')
    with pytest.raises(ReaderError, match="expected an OpenPose object with a list 'people'"):
        read_detections(tmp_path)
