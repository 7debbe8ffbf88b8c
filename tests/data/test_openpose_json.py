"""OpenPose-format JSON folders (OpenPose, AlphaPose, Pose2Sim / RTMLib): every skeleton,
frame numbers from the names, gaps and offsets, faults of single files, streaming, errors."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from mvgnn.data.readers import (
    TOOL_MAX_SCORE,
    DetectionFrame,
    ReaderError,
    open_detections,
    openpose_json,
    read_detections,
    read_openpose_folder,
    write_openpose_folder,
)
from mvgnn.data.readers.openpose_json import OPENPOSE_VALUES
from mvgnn.skeletons import get_skeleton

SKELETONS = ["coco17", "coco18", "body25", "halpe26", "coco_wholebody133"]


def random_people(rng, count: int, num_joints: int) -> np.ndarray:
    """``[count, J, 3]`` people: pixels in a 1000 x 800 image, scores in [0, 1], some 0."""
    xy = rng.uniform(0, 1, (count, num_joints, 2)) * [1000, 800]
    scores = rng.uniform(0, 1, (count, num_joints, 1))
    scores[rng.random(scores.shape) < 0.2] = 0.0
    return np.concatenate([xy, scores], axis=-1)


def openpose_file(path, people, **extra) -> None:
    """An OpenPose ``--write_json`` file of ``people`` (``[P, J, 3]`` or flat lists)."""
    entries = [
        {"person_id": [-1], "pose_keypoints_2d": np.asarray(p).ravel().tolist(), **extra}
        for p in people
    ]
    path.write_text(json.dumps({"version": 1.3, "people": entries}))


def openpose_folder(root, numbers: dict[str, list[int]], num_joints=25, seed=0, name="{:012d}"):
    """``root/{view}/video_{number}_keypoints.json`` for each view's numbers (1-2 people);
    returns ``{view: {number: [P, J, 3]}}``."""
    rng = np.random.default_rng(seed)
    written = {}
    for view, view_numbers in numbers.items():
        (root / view).mkdir(parents=True, exist_ok=True)
        written[view] = {}
        # Written in reverse so that the reader must order by number, not by creation.
        for number in reversed(view_numbers):
            people = random_people(rng, int(rng.integers(1, 3)), num_joints)
            openpose_file(root / view / f"video_{name.format(number)}_keypoints.json", people)
            written[view][number] = people
    return written


def frame_file(root, view: str, number: int):
    return root / view / f"video_{number:012d}_keypoints.json"


# --- reading ----------------------------------------------------------------------------------
@pytest.mark.parametrize("skeleton", SKELETONS)
def test_every_skeleton_is_told_from_the_value_count(tmp_path, skeleton):
    num_joints = get_skeleton(skeleton).num_joints
    assert OPENPOSE_VALUES[num_joints * 3] == skeleton
    written = openpose_folder(tmp_path, {"cam_b": [0, 1, 2], "cam_a": [0, 1, 2]}, num_joints)
    for given in (None, skeleton):
        stream = open_detections(tmp_path, skeleton=given)
        assert stream.skeleton == skeleton and stream.views == ["cam_a", "cam_b"]
        assert stream.numbers == [0, 1, 2] and stream.source == str(tmp_path)
        assert stream.fps is None
        for frame in stream:
            assert set(frame.people) == {"cam_a", "cam_b"} and frame.problems == ()
            for view, people in frame.people.items():
                assert people.dtype == np.float64
                np.testing.assert_array_equal(people, written[view][frame.number])


def test_read_detections_and_read_openpose_folder_give_a_sequence(tmp_path):
    written = openpose_folder(tmp_path, {"0": [0, 1], "1": [0, 1]})
    for sequence in (read_detections(tmp_path), read_openpose_folder(tmp_path)):
        assert sequence.skeleton == "body25" and sequence.views == ["0", "1"]
        assert sequence.indices == [0, 1] and sequence.source == str(tmp_path)
        for f in range(2):
            for v, view in enumerate(sequence.views):
                np.testing.assert_array_equal(sequence.frames[f][v], written[view][f])


def test_face_hand_and_other_files_are_ignored(tmp_path):
    written = openpose_folder(tmp_path, {"cam0": [0], "cam1": [0]})
    openpose_file(
        frame_file(tmp_path, "cam1", 0),
        written["cam1"][0],
        face_keypoints_2d=[1.0] * 210,
        hand_left_keypoints_2d=[1.0] * 63,
    )
    (tmp_path / ".hidden").mkdir()
    openpose_file(tmp_path / ".hidden" / "x_keypoints.json", [[1.0] * 54])
    (tmp_path / "notes.txt").write_text("not a view")
    (tmp_path / "cam0" / "video_000000000000_rendered.png").write_bytes(b"")
    (tmp_path / "cam0" / "._video_000000000005_keypoints.json").write_bytes(b"\x00\x05")
    stream = open_detections(tmp_path)
    assert stream.views == ["cam0", "cam1"] and stream.numbers == [0]
    np.testing.assert_array_equal(next(iter(stream)).people["cam1"], written["cam1"][0])


def test_scores_slightly_above_one_are_clamped_and_empty_files_are_empty(tmp_path):
    (tmp_path / "c0").mkdir()
    (tmp_path / "c1").mkdir()
    people = np.full((1, 25, 3), 10.0)
    people[..., 2] = 1.02
    openpose_file(tmp_path / "c0" / "a_keypoints.json", people)
    openpose_file(tmp_path / "c1" / "a_keypoints.json", [])
    frame = next(iter(open_detections(tmp_path)))
    assert (frame.people["c0"][..., 2] == 1.0).all()
    assert frame.people["c1"].shape == (0, 25, 3)  # a file with no one: present, empty


# --- frame numbers ----------------------------------------------------------------------------
def test_numbers_are_compared_as_integers(tmp_path):
    # Unpadded: a text sort would put 10 before 9.
    written = openpose_folder(tmp_path, {"a": [8, 9, 10, 11], "b": [8, 9, 10, 11]}, name="{}")
    stream = open_detections(tmp_path)
    assert stream.numbers == [8, 9, 10, 11]
    for frame in stream:
        np.testing.assert_array_equal(frame.people["a"], written["a"][frame.number])


def test_the_last_run_of_digits_is_the_number(tmp_path):
    (tmp_path / "cam0").mkdir()
    one = np.zeros((1, 25, 3))
    openpose_file(tmp_path / "cam0" / "cam0_000000000042_keypoints.json", one)
    openpose_file(tmp_path / "cam0" / "cam0_000000000007_keypoints.json", one)
    assert open_detections(tmp_path).numbers == [7, 42]


def test_unnumbered_files_take_their_place_in_a_natural_sort(tmp_path):
    (tmp_path / "cam0").mkdir()
    for name, x in [("b_keypoints.json", 2.0), ("a_keypoints.json", 1.0), ("c_keypoints.json", 3)]:
        people = np.full((1, 25, 3), 0.5)
        people[..., 0] = x
        openpose_file(tmp_path / "cam0" / name, people)
    stream = open_detections(tmp_path)
    assert stream.numbers == [0, 1, 2]
    assert [f.people["cam0"][0, 0, 0] for f in stream] == [1.0, 2.0, 3.0]


def test_cameras_are_in_natural_order(tmp_path):
    openpose_folder(tmp_path, {"cam10": [0], "cam9": [0], "cam2": [0]})
    assert open_detections(tmp_path).views == ["cam2", "cam9", "cam10"]
    assert open_detections(tmp_path, views=["cam10", "cam2"]).views == ["cam10", "cam2"]


def test_offset_cameras_share_no_frame_and_the_report_says_so(tmp_path):
    openpose_folder(tmp_path, {"1": [0, 1, 2], "2": [0, 1, 2], "3": [100, 101, 102]})
    stream = open_detections(tmp_path)
    assert stream.numbers == [0, 1, 2, 100, 101, 102] and len(stream) == 6
    assert [sorted(f.people) for f in stream] == [["1", "2"]] * 3 + [["3"]] * 3
    report = stream.report()
    assert report[2] == "camera '3': frames 100-102, the others 0-2: no frame in common"
    assert report[0] == "camera '1': no file for frames 100-102 (3 of 6)"
    # read_detections: the views of a frame a camera lacks are empty.
    sequence = read_detections(tmp_path)
    assert sequence.indices == [0, 1, 2, 100, 101, 102]
    assert [[p.shape[0] > 0 for p in f] for f in sequence.frames] == [[True, True, False]] * 3 + [
        [False, False, True]
    ] * 3


def test_a_camera_missing_frames_is_reported(tmp_path):
    numbers = list(range(301))
    openpose_folder(tmp_path, {"1": numbers, "2": [n for n in numbers if n not in (17, 18)]})
    stream = open_detections(tmp_path)
    assert len(stream) == 301
    assert stream.report() == [
        "camera '1': all 301 frames (0-300)",
        "camera '2': no file for frames 17, 18 (2 of 301)",
    ]
    frames = {f.number: f for f in stream}
    assert sorted(frames[17].people) == ["1"] and sorted(frames[19].people) == ["1", "2"]
    assert all(f.problems == () for f in frames.values())


# --- faults of one file -----------------------------------------------------------------------
def _write(path, text: str) -> None:
    path.write_text(text)


BODY = [1.0, 2.0, 0.5] * 25
FAULTS = {
    "broken JSON": ('{"version": 1.3, "people": [', "line 1, column 29: not valid JSON"),
    "truncated": ('{"version": 1.3, "peo', "not valid JSON"),
    "missing people": ('{"version": 1.3}', "'people': expected an OpenPose object with a list"),
    "people not a list": ('{"people": {}}', "'people': expected an OpenPose object"),
    "no pose_keypoints_2d": ('{"people": [{"face_keypoints_2d": []}]}', "people[0]: missing key"),
    "not numbers": ('{"people": [{"pose_keypoints_2d": "abc"}]}', "expected a flat list"),
    "unknown count": (
        json.dumps({"people": [{"pose_keypoints_2d": [1.0] * 72}]}),
        "people[0]: 'pose_keypoints_2d' has 72 values, expected 75 (body25)",
    ),
    "NaN": (
        json.dumps({"people": [{"pose_keypoints_2d": [float("nan"), *BODY[1:]]}]}),
        "people[0]: joint 0 (nose): a NaN or infinite value",
    ),
    "negative score": (
        json.dumps({"people": [{"pose_keypoints_2d": [*BODY[:-1], -0.5]}]}),
        "people[0]: joint 24 (right_heel): score -0.5, expected in [0, 1]",
    ),
    "score above 2": (
        json.dumps({"people": [{"pose_keypoints_2d": [*BODY[:-1], 2.5]}]}),
        "people[0]: joint 24 (right_heel): score 2.5, expected in [0, 1]",
    ),
    "bad part candidates": (
        json.dumps({"people": [], "part_candidates": [{"0": [1.0, 2.0]}]}),
        "'part_candidates'['0']: expected a flat list of x, y, score triples",
    ),
}


@pytest.mark.parametrize("case", list(FAULTS))
def test_a_corrupt_file_drops_its_view_for_its_frame_only(tmp_path, case):
    text, message = FAULTS[case]
    written = openpose_folder(tmp_path, {"cam0": [0, 1, 2], "cam1": [0, 1, 2]})
    bad = frame_file(tmp_path, "cam1", 1)
    _write(bad, text)
    stream = open_detections(tmp_path)
    frames = list(stream)
    assert [sorted(f.people) for f in frames] == [["cam0", "cam1"], ["cam0"], ["cam0", "cam1"]]
    assert frames[0].problems == frames[2].problems == ()
    (problem,) = frames[1].problems
    assert problem.startswith(f"{bad}: ") and message in problem
    np.testing.assert_array_equal(frames[2].people["cam1"], written["cam1"][2])
    assert stream.report()[1] == (
        "camera 'cam1': all 3 frames (0-2); frame(s) 1 could not be read (see the problems)"
    )
    # read_detections raises the fault (strict), or reads the view as empty.
    with pytest.raises(ReaderError, match=re.escape(f"{bad}: ")) as info:
        read_detections(tmp_path)
    assert message in str(info.value)
    sequence = read_detections(tmp_path, strict=False)
    assert sequence.frames[1][1].shape == (0, 25, 3) and sequence.problems == (problem,)


def test_a_named_skeleton_makes_other_sizes_a_problem_not_an_error(tmp_path):
    openpose_folder(tmp_path, {"cam0": [0, 1], "cam1": [0, 1]})
    bad = frame_file(tmp_path, "cam0", 1)
    openpose_file(bad, [[1.0, 2.0, 0.5] * 18])  # coco18
    frames = list(open_detections(tmp_path, skeleton="body25"))
    assert sorted(frames[1].people) == ["cam1"]
    assert frames[1].problems == (
        f"{bad}: people[0]: 'pose_keypoints_2d' has 54 values, expected 75 (body25)",
    )


# --- streaming --------------------------------------------------------------------------------
def _count_loads(monkeypatch) -> list:
    opened = []
    real = openpose_json.load_json

    def load(path):
        opened.append(path)
        return real(path)

    monkeypatch.setattr(openpose_json, "load_json", load)
    return opened


def test_frames_are_read_one_by_one(tmp_path, monkeypatch):
    openpose_folder(tmp_path, {v: list(range(50)) for v in ("c0", "c1", "c2")})
    opened = _count_loads(monkeypatch)
    stream = open_detections(tmp_path, skeleton="body25")
    assert opened == []  # only the file index is built
    frames = iter(stream)
    assert next(frames).number == 0
    assert sorted(opened) == [frame_file(tmp_path, v, 0) for v in ("c0", "c1", "c2")]
    opened.clear()
    assert next(frames).number == 1
    assert sorted(opened) == [frame_file(tmp_path, v, 1) for v in ("c0", "c1", "c2")]
    opened.clear()
    assert stream.frame(42).number == 42 and len(opened) == 3


def test_telling_the_skeleton_opens_the_first_file_of_each_camera(tmp_path, monkeypatch):
    openpose_folder(tmp_path, {v: list(range(50)) for v in ("c0", "c1")})
    opened = _count_loads(monkeypatch)
    assert open_detections(tmp_path).skeleton == "body25"
    assert sorted(opened) == [frame_file(tmp_path, v, 0) for v in ("c0", "c1")]


# --- errors of the whole input ----------------------------------------------------------------
def test_folder_errors(tmp_path):
    openpose_folder(tmp_path, {"cam0": [0]})
    (tmp_path / "cam1").mkdir()
    with pytest.raises(ReaderError, match=re.escape(f"{tmp_path / 'cam1'}: no *_keypoints.json")):
        open_detections(tmp_path)
    assert open_detections(tmp_path, views=["cam0"]).views == ["cam0"]
    with pytest.raises(ReaderError, match=re.escape(f"{tmp_path}: no camera 'cam7' in the")):
        open_detections(tmp_path, views=["cam7"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ReaderError, match=re.escape(f"{empty}: no camera sub-folders")):
        read_openpose_folder(empty)


def test_cameras_of_different_skeletons(tmp_path):
    openpose_folder(tmp_path, {"cam0": [0, 1]}, num_joints=25)
    openpose_folder(tmp_path, {"cam1": [0, 1]}, num_joints=18)
    with pytest.raises(ReaderError) as info:
        open_detections(tmp_path)
    message = str(info.value)
    assert message.startswith(f"{frame_file(tmp_path, 'cam1', 0)}: 54 values a person (coco18)")
    assert f"but {frame_file(tmp_path, 'cam0', 0)}: 75 (body25)" in message
    assert "skeleton=" in message
    # Named, the other camera's files are problems of their frames.
    frame = next(iter(open_detections(tmp_path, skeleton="coco18")))
    assert sorted(frame.people) == ["cam1"] and len(frame.problems) == 1


def test_a_later_file_of_another_skeleton_stops_the_stream(tmp_path):
    openpose_folder(tmp_path, {"cam0": list(range(20)), "cam1": list(range(20))})
    late = frame_file(tmp_path, "cam1", 15)
    openpose_file(late, [[1.0, 2.0, 0.5] * 133])
    stream = open_detections(tmp_path)
    frames = iter(stream)
    for _ in range(15):
        next(frames)
    with pytest.raises(ReaderError) as info:
        next(frames)
    assert str(info.value).startswith(
        f"{late}: people[0]: 'pose_keypoints_2d' has 399 values (coco_wholebody133), but "
        f"{frame_file(tmp_path, 'cam0', 0)} has 75 (body25)"
    )


def test_no_person_anywhere_needs_a_named_skeleton(tmp_path):
    for view in ("cam0", "cam1"):
        (tmp_path / view).mkdir()
        for f in range(12):
            openpose_file(frame_file(tmp_path, view, f), [])
    with pytest.raises(ReaderError, match="no file holds a person, so the skeleton cannot"):
        open_detections(tmp_path)
    frames = list(open_detections(tmp_path, skeleton="coco17"))
    assert len(frames) == 12 and frames[0].people["cam0"].shape == (0, 17, 3)


def test_a_person_after_the_first_files_is_found(tmp_path):
    (tmp_path / "cam0").mkdir()
    for f in range(15):
        openpose_file(frame_file(tmp_path, "cam0", f), [] if f < 12 else [[1.0, 2.0, 0.5] * 26])
    assert open_detections(tmp_path).skeleton == "halpe26"


@pytest.mark.parametrize(
    ("names", "message"),
    [
        (["x_01_keypoints.json", "x_1_keypoints.json"], "x_01_keypoints.json and x_1_keypoints"),
        (["x_1_keypoints.json", "y_keypoints.json"], "y_keypoints.json has no frame number"),
    ],
)
def test_names_that_do_not_number_the_frames(tmp_path, names, message):
    (tmp_path / "cam0").mkdir()
    for name in names:
        openpose_file(tmp_path / "cam0" / name, [])
    with pytest.raises(ReaderError, match=re.escape(f"{tmp_path / 'cam0'}: ")) as info:
        open_detections(tmp_path, skeleton="body25")
    assert message in str(info.value)


def test_rtmpose_scores_above_one_are_read_as_one(tmp_path):
    """RTMPose / RTMW (through RTMLib, Pose2Sim) write unnormalised SimCC scores up to ~1.3."""
    openpose_folder(tmp_path, {"cam0": [0], "cam1": [0]})
    _write(frame_file(tmp_path, "cam1", 0),
           json.dumps({"people": [{"pose_keypoints_2d": [*BODY[:-1], 1.3]}]}))  # fmt: skip
    frame = next(iter(open_detections(tmp_path)))
    assert frame.problems == () and frame.people["cam1"][0, -1, 2] == 1.0
    assert TOOL_MAX_SCORE == 2.0


def test_part_candidates_come_with_their_frame_and_round_trip(tmp_path):
    """OpenPose's --part_candidates: every candidate of each joint, before the people."""
    rng = np.random.default_rng(4)
    body = get_skeleton("body25").num_joints
    people = {v: rng.uniform(1, 500, (2, body, 3)) for v in ("cam0", "cam1")}
    for pose in people.values():
        pose[..., 2] = rng.uniform(0.1, 1.0, (2, body))

    def loose(count: int) -> np.ndarray:  # candidates no person took
        return rng.uniform(1, 500, (count, 3)) * [1, 1, 0.002]

    cands = {v: tuple(np.concatenate([people[v][:, j], loose(j % 3)]) for j in range(body))
             for v in people}  # fmt: skip
    frames = [DetectionFrame(7, people, (), cands), DetectionFrame(9, people, (), {})]
    folder = write_openpose_folder(tmp_path / "op", frames, ["cam0", "cam1"], prefix="take")
    assert sorted(p.name for p in (folder / "cam0").iterdir()) == [
        "take_000000000007_keypoints.json", "take_000000000009_keypoints.json"]  # fmt: skip
    stream = open_detections(folder)
    assert stream.skeleton == "body25" and stream.numbers == [7, 9]
    first, second = list(stream)
    for v in people:
        np.testing.assert_array_equal(first.people[v], people[v])
        assert len(first.candidates[v]) == body
        for j in range(body):
            np.testing.assert_array_equal(first.candidates[v][j], cands[v][j])
    assert second.candidates == {}
    with pytest.raises(ReaderError, match="exists"):
        write_openpose_folder(folder, frames, ["cam0", "cam1"])
