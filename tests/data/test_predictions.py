"""predictions.json: exact round trip, atomic write, and a clear error for every malformed field."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mvgnn.data.predictions import (
    FramePredictions,
    PredictionsError,
    read_predictions,
    write_predictions,
)


def _frames(joints: int = 14) -> list[FramePredictions]:
    rng = np.random.default_rng(0)
    return [
        FramePredictions(0, rng.normal(scale=1000.0, size=(2, joints, 3)), rng.random(2)),
        FramePredictions(5, np.zeros((0, joints, 3)), np.zeros(0)),
        FramePredictions(300, np.array([[[1e-300, -1e300, 1 / 3]] * joints]), np.array([0.5])),
    ]


def _valid_document() -> dict:
    pose = [[float(j), 2.0 * j, 1000.0 + j] for j in range(14)]
    return {
        "joints": "shelf14",
        "units": "mm",
        "frames": [
            {"frame": 0, "poses": [pose, pose], "scores": [0.9, 0.1]},
            {"frame": 1, "poses": [], "scores": []},
        ],
    }


def test_round_trip_is_exact(tmp_path):
    path = write_predictions(tmp_path / "predictions.json", _frames())
    read = read_predictions(path)
    assert read.joints == "shelf14" and read.units == "mm"
    assert [f.frame for f in read.frames] == [0, 5, 300]
    for got, want in zip(read.frames, _frames(), strict=True):
        assert got.poses.dtype == np.float64 and got.poses.shape == want.poses.shape
        np.testing.assert_array_equal(got.poses, want.poses)
        np.testing.assert_array_equal(got.scores, want.scores)


def test_other_skeletons_round_trip(tmp_path):
    path = write_predictions(tmp_path / "p.json", _frames(15), joints="canonical15")
    assert read_predictions(path).frames[0].poses.shape == (2, 15, 3)


def test_the_file_follows_the_documented_layout(tmp_path):
    path = write_predictions(tmp_path / "p.json", _frames())
    document = json.loads(path.read_text())
    assert set(document) == {"joints", "units", "frames"}
    assert set(document["frames"][0]) == {"frame", "poses", "scores"}
    assert document["frames"][1] == {"frame": 5, "poses": [], "scores": []}


def test_write_is_atomic_and_leaves_no_temporary_file(tmp_path):
    path = tmp_path / "predictions.json"
    write_predictions(path, _frames())
    before = path.read_bytes()
    bad = [FramePredictions(0, np.full((1, 14, 3), np.nan), np.ones(1))]
    with pytest.raises(PredictionsError, match="non-finite"):
        write_predictions(path, bad)
    assert path.read_bytes() == before  # the old file is untouched
    write_predictions(path, _frames()[:1])  # overwriting replaces it whole
    assert [f.frame for f in read_predictions(path).frames] == [0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["predictions.json"]


@pytest.mark.parametrize(
    ("frames", "joints", "message"),
    [
        ([FramePredictions(0, np.zeros((1, 13, 3)), np.ones(1))], "shelf14", r"\[P, 14, 3\]"),
        ([FramePredictions(0, np.zeros((2, 14, 3)), np.ones(1))], "shelf14", r"expected \[2\]"),
        ([FramePredictions(-1, np.zeros((0, 14, 3)), np.zeros(0))], "shelf14", "'frame'"),
        (_frames()[:1] * 2, "shelf14", "repeats"),
        (_frames()[:1], "h36m", "field 'joints' is 'h36m'"),
    ],
)
def test_write_validates(tmp_path, frames, joints, message):
    with pytest.raises(PredictionsError, match=message):
        write_predictions(tmp_path / "p.json", frames, joints=joints)
    assert list(tmp_path.iterdir()) == []


def _break(document: dict, change) -> dict:
    change(document)
    return document


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def change(document):
        target = document
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value

    return change


def _delete(*keys):
    def change(document):
        target = document
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]

    return change


MALFORMED = {
    "missing joints": (_delete("joints"), r"missing field 'joints'"),
    "unknown skeleton": (_set("joints", "smpl24"), r"field 'joints' is 'smpl24'"),
    "metres": (_set("units", "m"), r"field 'units' is 'm', expected 'mm'"),
    "frames not a list": (_set("frames", {"0": []}), r"field 'frames' is not a list"),
    "frame entry not an object": (_set("frames", 1, [1, 2]), r"frames\[1\]: is list"),
    "missing scores": (_delete("frames", 0, "scores"), r"frames\[0\]: missing field 'scores'"),
    "negative frame": (_set("frames", 1, "frame", -3), r"frames\[1\]: field 'frame' is -3"),
    "float frame": (_set("frames", 1, "frame", 1.5), r"frames\[1\]: field 'frame' is 1.5"),
    "bool frame": (_set("frames", 1, "frame", True), r"frames\[1\]: field 'frame' is True"),
    "duplicate frame": (_set("frames", 1, "frame", 0), r"frames\[1\]: field 'frame' = 0 repeats"),
    "13 joints": (
        _set("frames", 0, "poses", [[[0.0, 0.0, 0.0]] * 13]),
        r"frames\[0\]: field 'poses' has shape \[1, 13, 3\], expected \[P, 14, 3\]",
    ),
    "ragged poses": (
        _set("frames", 0, "poses", [[[0.0, 0.0, 0.0]] * 14, [[0.0, 0.0]] * 14]),
        r"frames\[0\]: .*ragged",
    ),
    "score count": (
        _set("frames", 0, "scores", [1.0]),
        r"frames\[0\]: field 'scores' has shape \[1\], expected \[2\]",
    ),
    "string coordinate": (
        _set("frames", 0, "poses", 0, 3, 1, "12.5"),
        r"frames\[0\]: field 'poses': holds '12.5', expected numbers",
    ),
    "bool score": (_set("frames", 0, "scores", 1, False), r"frames\[0\]: field 'scores'"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_files_name_file_frame_and_field(tmp_path, case):
    change, message = MALFORMED[case]
    path = tmp_path / "bad_predictions.json"
    path.write_text(json.dumps(_break(_valid_document(), change)))
    with pytest.raises(PredictionsError, match=message) as info:
        read_predictions(path)
    assert "bad_predictions.json" in str(info.value)


def test_the_valid_document_itself_reads(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(_valid_document()))
    frames = read_predictions(path).frames
    assert frames[0].poses.shape == (2, 14, 3) and frames[1].poses.shape == (0, 14, 3)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"joints": "shelf14",', r"line 1, column \d+: not valid JSON"),
        ("[1, 2]", "top level is list, expected object"),
        (
            '{"joints": "shelf14", "units": "mm", "frames": [{"frame": 0, "poses": [], '
            '"scores": [NaN]}]}',
            "NaN is not a number",
        ),
    ],
)
def test_broken_json_is_reported_with_its_position(tmp_path, text, message):
    path = tmp_path / "broken.json"
    path.write_text(text)
    with pytest.raises(PredictionsError, match=message):
        read_predictions(path)


def test_frame_range_check_and_missing_file(tmp_path):
    path = write_predictions(tmp_path / "p.json", _frames())
    with pytest.raises(PredictionsError, match=r"frames\[2\]: field 'frame' = 300, expected < 300"):
        read_predictions(path, num_frames=300)
    assert len(read_predictions(path, num_frames=301).frames) == 3
    with pytest.raises(PredictionsError, match="cannot be read"):
        read_predictions(tmp_path / "absent.json")


def test_joint_confidence_is_optional_and_round_trips(tmp_path):
    rng = np.random.default_rng(3)
    poses = rng.normal(0, 500, (2, 15, 3))
    confidence = rng.random((2, 15))
    frames = [
        FramePredictions(0, poses, np.ones(2), confidence),
        FramePredictions(1, poses, np.ones(2)),
    ]
    path = write_predictions(tmp_path / "p.json", frames, joints="canonical15")
    back = read_predictions(path).frames
    np.testing.assert_array_equal(back[0].joint_confidence, confidence)
    assert back[1].joint_confidence is None
    bad = [FramePredictions(0, poses, np.ones(2), confidence * 2)]
    with pytest.raises(PredictionsError, match=r"frames\[0\]: field 'joint_confidence' is outside"):
        write_predictions(tmp_path / "q.json", bad, joints="canonical15")
    ragged = [FramePredictions(0, poses, np.ones(2), [[0.5] * 15, [0.5] * 3])]
    with pytest.raises(PredictionsError, match="regular"):
        write_predictions(tmp_path / "q.json", ragged, joints="canonical15")
    assert not (tmp_path / "q.json").exists()
