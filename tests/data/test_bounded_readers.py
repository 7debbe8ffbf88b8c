"""A user's file can neither hang a reader nor exhaust its memory.

Every reader opens files through :mod:`mvgnn.data.readers._common`: regular files only (a
FIFO, a device, a folder refused by name, never opened), a size limit per kind of file, JSON
and YAML at most 64 levels deep, YAML aliases counted as the copies they make, and pickles
bounded in the objects and bytes they build. Each case is one line of :class:`ReaderError`
naming the file and the limit, within a second, in bounded memory; every real file still
reads.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import pickle
import re
import signal
import struct
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from mvgnn.assets import ASSETS_DIR, SHIPPED_RIGS
from mvgnn.data.noise import DetectionNoiseModel, NoiseModelError
from mvgnn.data.pose_bank import PoseBankError, load_pose_bank
from mvgnn.data.predictions import PredictionsError, read_predictions
from mvgnn.data.readers import (
    ReaderError,
    _common,
    load_shipped_rig,
    open_detections,
    read_actors_gt,
    read_amc,
    read_asf,
    read_detections,
    read_openpose_detections,
    read_panoptic_poses,
    read_rig,
    read_rig_or_shipped,
    read_skeletons,
    read_voxelpose_predictions,
    write_rig_yaml,
)
from mvgnn.data.readers._common import FILE_LIMITS, MAX_NESTING, check_json_depth
from mvgnn.data.readers._safe_pickle import safe_load
from mvgnn.io.poses import read_poses

needs_fifo = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
needs_alarm = pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="no SIGALRM here")
DEV_ZERO = Path("/dev/zero")
needs_dev_zero = pytest.mark.skipif(not DEV_ZERO.exists(), reason="no /dev/zero here")
DEEP = 100_000


# --- helpers ----------------------------------------------------------------------------------
@contextlib.contextmanager
def watchdog(seconds: float):
    """Raise TimeoutError in the test if it blocks ``seconds`` (a reader that waits on a
    FIFO fails instead of hanging the test run)."""
    if not hasattr(signal, "setitimer"):
        yield
        return

    def ring(signum, frame):
        raise TimeoutError(f"the reader blocked for {seconds} s")

    old = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def refused(call, match: str, error: type[Exception] = ReaderError, *, peak_mb: float = 64):
    """``call()`` raises ``error`` with a one-line message matching ``match``, within a
    second, its Python and numpy allocations peaking under ``peak_mb``; the message."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with watchdog(10), pytest.raises(error) as info:
            call()
        elapsed = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    message = str(info.value)
    assert "\n" not in message, message
    assert re.search(match, message), f"{match!r} not in {message!r}"
    assert elapsed < 1.0, f"refused after {elapsed:.2f} s: {message}"
    assert peak < peak_mb * 1e6, f"peaked at {peak / 1e6:.0f} MB: {message}"
    return message


def at(path) -> str:
    """The start of a message naming ``path``."""
    return re.escape(str(path)) + ": "


def write_detections_json(path: Path, frames=None) -> Path:
    frames = [{"index": 0, "0": []}] if frames is None else frames
    path.write_text(json.dumps({"skeleton": "coco17", "views": ["0"], "frames": frames}))
    return path


def keypoints_file(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    person = {"pose_keypoints_2d": [10.0, 20.0, 0.9] * 25}
    path.write_text(json.dumps({"version": 1.3, "people": [person]}))
    return path


@pytest.fixture
def rig_yaml(tmp_path) -> Path:
    return write_rig_yaml(load_shipped_rig("shelf"), tmp_path / "rig.yaml")


# --- not a regular file -------------------------------------------------------------------------
@needs_fifo
@pytest.mark.parametrize("name", ["rig.json", "rig.yaml"])
def test_a_fifo_as_a_calibration_is_refused_without_opening_it(tmp_path, name):
    fifo = tmp_path / name
    os.mkfifo(fifo)
    expected = at(fifo) + r"is a named pipe \(FIFO\), not a regular file; expected a calibration"
    refused(lambda: read_rig(fifo), expected)
    refused(lambda: read_rig_or_shipped(fifo), expected)


@needs_fifo
def test_a_fifo_as_the_detections_json_is_refused(tmp_path):
    fifo = tmp_path / "detections.json"
    os.mkfifo(fifo)
    refused(lambda: open_detections(fifo), at(fifo) + r"is a named pipe \(FIFO\)")


@needs_fifo
@pytest.mark.parametrize("with_real_file", [True, False])
def test_a_fifo_in_an_openpose_camera_folder_is_refused_by_name(tmp_path, with_real_file):
    if with_real_file:
        keypoints_file(tmp_path / "c0" / "c0_000000000000_keypoints.json")
    else:
        (tmp_path / "c0").mkdir()
    fifo = tmp_path / "c0" / "c0_000000000001_keypoints.json"
    os.mkfifo(fifo)
    refused(
        lambda: open_detections(tmp_path),
        at(fifo) + r"is a named pipe \(FIFO\), not a regular file; expected a per-frame",
    )


@needs_fifo
def test_a_fifo_as_an_mmpose_video_file_is_refused_by_name(tmp_path):
    fifo = tmp_path / "cam0.json"
    os.mkfifo(fifo)
    refused(
        lambda: open_detections(tmp_path),
        at(fifo) + r"is a named pipe \(FIFO\), not a regular file; expected a detections file",
    )


@needs_fifo
@needs_alarm
def test_a_fifo_swapped_in_after_the_check_does_not_block(tmp_path, monkeypatch):
    """The race: os.stat saw a regular file, then a FIFO took its place before open. The
    open is non-blocking and the opened file is checked again."""
    fifo, regular = tmp_path / "rig.json", tmp_path / "regular.json"
    os.mkfifo(fifo)
    regular.write_text("{}")
    real_stat = os.stat
    monkeypatch.setattr(
        _common.files.os, "stat", lambda p, *a, **k: real_stat(regular if Path(p) == fifo else p)
    )
    refused(lambda: read_rig(fifo), at(fifo) + r"is a named pipe \(FIFO\)")


@needs_dev_zero
@pytest.mark.parametrize(
    ("reader", "error"),
    [
        (read_rig, ReaderError),
        (open_detections, ReaderError),
        (read_voxelpose_predictions, ReaderError),
        (read_skeletons, ReaderError),
        (read_poses, PredictionsError),
        (read_predictions, PredictionsError),
    ],
    ids=["calibration", "detections", "pickle", "4d-association", "poses", "predictions"],
)
def test_dev_zero_is_refused_as_a_device(reader, error):
    refused(lambda: reader(DEV_ZERO), at(DEV_ZERO) + r"is a character device", error)


@pytest.mark.parametrize(
    ("reader", "name", "error"),
    [
        (read_rig, "rig.json", ReaderError),
        (read_rig, "rig.yaml", ReaderError),
        (read_voxelpose_predictions, "pred.pkl", ReaderError),
        (read_actors_gt, "actorsGT.npy", ReaderError),
        (read_skeletons, "gt.txt", ReaderError),
        (read_asf, "01.asf", ReaderError),
        (read_poses, "poses.json", PredictionsError),
        (DetectionNoiseModel.load, "noise.yaml", NoiseModelError),
    ],
)
def test_a_folder_where_a_file_is_expected(tmp_path, reader, name, error):
    folder = tmp_path / name
    folder.mkdir()
    refused(
        lambda: reader(folder), at(folder) + r"is a folder, not a regular file; expected", error
    )


def test_a_missing_file_still_says_so(tmp_path):
    missing = tmp_path / "rig.json"
    refused(lambda: read_rig(missing), at(missing) + r"cannot be read \(No such file or directory")


# --- sizes --------------------------------------------------------------------------------------
def test_a_calibration_over_the_limit(rig_yaml, monkeypatch):
    monkeypatch.setitem(FILE_LIMITS, "calibration", 100)
    size = rig_yaml.stat().st_size
    refused(
        lambda: read_rig(rig_yaml),
        at(rig_yaml) + rf"{size:,} bytes, over the 100 bytes limit for a calibration file "
        r"\(FILE_LIMITS\['calibration'\] in mvgnn\.data\.readers\._common\)",
    )


def test_detections_and_frame_files_over_their_limits(tmp_path, monkeypatch):
    dets = write_detections_json(tmp_path / "dets.json")
    frame = keypoints_file(tmp_path / "op" / "c0" / "c0_000000000000_keypoints.json")
    monkeypatch.setitem(FILE_LIMITS, "detections", 50)
    monkeypatch.setitem(FILE_LIMITS, "frame", 50)
    refused(lambda: open_detections(dets), at(dets) + r".* over the 50 bytes limit for a detect")
    # One frame's file: a problem of its frame (strict: an error when the frame is read).
    refused(
        lambda: read_detections(tmp_path / "op", skeleton="body25"),
        at(frame) + r".* over the 50 bytes limit for a per-frame detections file",
    )
    frames = list(open_detections(tmp_path / "op", skeleton="body25"))
    assert "over the 50 bytes limit" in frames[0].problems[0]


def test_pickle_text_and_poses_over_their_limits(tmp_path, monkeypatch):
    pkl = tmp_path / "pred.pkl"
    pkl.write_bytes(pickle.dumps({"0_0": []}) * 10)
    txt = tmp_path / "gt.txt"
    txt.write_text("14 0\n" + " " * 100)
    poses = tmp_path / "poses.json"
    poses.write_text(json.dumps({"joints": "shelf14", "units": "mm", "frames": []}) + " " * 100)
    for kind in ("pickle", "text", "poses"):
        monkeypatch.setitem(FILE_LIMITS, kind, 20)
    refused(lambda: read_voxelpose_predictions(pkl), at(pkl) + r".* 20 bytes limit for a pickle")
    refused(lambda: read_skeletons(txt), at(txt) + r".* 20 bytes limit for a 4D-Association")
    refused(lambda: read_poses(poses), at(poses) + r".* 20 bytes limit", PredictionsError)


# --- depth --------------------------------------------------------------------------------------
def deep_json(path: Path, depth: int = DEEP) -> Path:
    path.write_text("[" * depth + "]" * depth)
    return path


DEPTH_MESSAGE = rf"JSON nested more than {MAX_NESTING} levels deep, over the limit \(MAX_NESTING"


@pytest.mark.parametrize(
    ("reader", "error"),
    [
        (read_rig, ReaderError),
        (open_detections, ReaderError),
        (read_poses, PredictionsError),
        (read_predictions, PredictionsError),
    ],
    ids=["calibration", "detections", "poses", "predictions"],
)
def test_100000_deep_json_is_one_reader_error(tmp_path, reader, error):
    path = deep_json(tmp_path / "deep.json")
    refused(lambda: reader(path), at(path) + DEPTH_MESSAGE, error)


def test_a_100000_deep_openpose_frame_is_a_problem_of_its_frame(tmp_path):
    keypoints_file(tmp_path / "c0" / "c0_000000000000_keypoints.json")
    deep = deep_json(tmp_path / "c0" / "c0_000000000001_keypoints.json")
    refused(lambda: read_detections(tmp_path), at(deep) + DEPTH_MESSAGE)
    frames = list(open_detections(tmp_path))
    assert frames[0].people["c0"].shape == (1, 25, 3)
    assert re.match(at(deep) + DEPTH_MESSAGE, frames[1].problems[0])


def test_the_depth_limit_is_exact_and_ignores_brackets_in_strings(tmp_path):
    check_json_depth(b"[" * MAX_NESTING + b"]" * MAX_NESTING, "ok.json")
    with pytest.raises(ReaderError, match=DEPTH_MESSAGE):
        check_json_depth(b'{"a": ' * (MAX_NESTING + 1) + b"1" + b"}" * (MAX_NESTING + 1), "x")
    # Brackets inside strings (and escaped quotes and backslashes) are no nesting.
    name = '[[{"\\' * 100
    path = write_detections_json(tmp_path / "dets.json", [{"index": 0, "0": []}])
    data = json.loads(path.read_text())
    data["views"], data["frames"] = [name], [{"index": 0, name: []}]
    path.write_text(json.dumps(data))
    assert open_detections(path).views == [name]


def test_100000_deep_yaml_is_one_reader_error(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text("cameras: " + "[" * DEEP + "]" * DEEP + "\n")
    refused(
        lambda: read_rig(path),
        at(path) + rf"line 1(, column \d+)?: YAML nested more than {MAX_NESTING} levels deep",
    )
    path.write_text("cameras:\n" + "".join("  " * i + "- \n" for i in range(200)))
    refused(lambda: read_rig(path), at(path) + rf"line 65: YAML nested more than {MAX_NESTING}")


# --- YAML aliases -------------------------------------------------------------------------------
def billion_laughs(path: Path, levels: int = 9) -> Path:
    lines = ['lol0: &lol0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels + 1):
        lines.append(f"lol{i}: &lol{i} [" + ", ".join([f"*lol{i - 1}"] * 9) + "]")
    lines.append(f"cameras: [{{name: c0, image_size: [10, 10], K: *lol{levels}}}]")
    # Padded with comments to the red team's 2.4 KB.
    text = "\n".join(lines) + "\n"
    path.write_text(text + "# " + "laugh " * ((2400 - len(text)) // 6) + "\n")
    return path


def test_a_yaml_alias_bomb_is_refused_while_it_is_parsed(tmp_path):
    bomb = billion_laughs(tmp_path / "rig.yaml")
    assert 2000 < bomb.stat().st_size < 2600
    message = refused(
        lambda: read_rig(bomb),
        at(bomb) + r"line \d+: the YAML holds more than 1,000,000 nodes, each \*alias counted "
        r"as a copy of the &anchor it names \(the limit, MAX_YAML_NODES",
    )
    assert "lol" not in message  # one line, no echo of the bomb
    noise = billion_laughs(tmp_path / "noise.yaml")
    refused(lambda: DetectionNoiseModel.load(noise), r"MAX_YAML_NODES", NoiseModelError)


def test_a_recursive_yaml_alias_is_refused(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text("cameras: &loop [*loop]\n")
    refused(lambda: read_rig(path), at(path) + r"line 1: the alias \*loop is inside the node")


def test_a_rig_yaml_that_shares_values_by_alias_still_reads(rig_yaml, tmp_path):
    text = rig_yaml.read_text()
    for key in ("image_size", "dist"):  # the same in every Shelf camera
        value = re.search(rf"  {key}: (\[.*\])\n", text).group(1)
        text = text.replace(f"  {key}: {value}\n", f"  {key}: *{key}\n")
        text = text.replace(f"  {key}: *{key}\n", f"  {key}: &{key} {value}\n", 1)
    assert text.count("*image_size") == 4 and text.count("*dist") == 4
    path = tmp_path / "shared.yaml"
    path.write_text(text)
    assert read_rig(path).to_dict() == read_rig(rig_yaml).to_dict()


# --- pickles ------------------------------------------------------------------------------------
def doubling_bomb(levels: int = 40) -> bytes:
    """``{"0_0": [{"pred": L}]}`` where ``L0 = []`` and ``Lk = [Lk-1, Lk-1]`` through memo
    references: 80 objects in 438 bytes that expand to 2**40 (numpy's ``asarray`` of it ran
    out of memory)."""
    out = [b"\x80\x02}X\x03\x00\x00\x000_0]q\x00}q\x01X\x04\x00\x00\x00predq\x02]q\x030"]
    for k in range(1, levels + 1):
        get = b"h" + bytes([k + 2])
        out.append(b"](" + get + get + b"eq" + bytes([k + 3]) + b"0")
    return b"".join([*out, b"h" + bytes([levels + 3]), b"sas."])


PICKLE_BOMBS = {
    "a list doubled 40 times through memo references": (
        doubling_bomb(),
        r"expands to more than 10,000,000 objects through shared references \(the limit, "
        r"MAX_PICKLE_OBJECTS",
    ),
    "a memo index of 2**28 (the C unpickler's memo array: GBs)": (
        b"\x80\x02}r" + struct.pack("<I", 2**28) + b".",
        r"a memo index 268,435,456 past the 3 objects built so far \(a memo bomb",
    ),
    "a BINUNICODE of 4 GB": (
        b"\x80\x02X" + struct.pack("<I", 0xFFFFFFF0) + b"abc.",
        r"not a readable pickle \(a BINUNICODE of 4\.29 GB in a file of 11 bytes\)",
    ),
    "a BINBYTES8 of 2**60 bytes": (
        b"\x80\x04\x8e" + struct.pack("<Q", 2**60) + b"abc.",
        r"not a readable pickle \(a BINBYTES8 of .* GB in a file of 15 bytes\)",
    ),
    "a BYTEARRAY8 of 8 GB": (
        b"\x80\x05\x96" + struct.pack("<Q", 2**33) + b"abc.",
        r"not a readable pickle \(a BYTEARRAY8 of 8\.59 GB",
    ),
    "an object array of 10**9 elements": (
        b"\x80\x02cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\n"
        b"J\x00\xca\x9a;\x85C\x01O\x87R.",
        r"builds more than 2 GB of array data \(the limit, MAX_PICKLE_BYTES",
    ),
    "ndarray((10**9,)) called": (
        b"\x80\x02cnumpy\nndarray\nJ\x00\xca\x9a;\x85\x85R.",
        r"the pickle calls numpy\.ndarray, which is not allowed",
    ),
    "a list that holds itself": (
        pickle.dumps((lambda a: a.append(a) or a)([]), protocol=2),
        r"holds itself \(a circular reference\)",
    ),
    "code": (pickle.dumps(os.system, protocol=2), r"the pickle asks for \w+\.system"),
}


@pytest.mark.parametrize("name", list(PICKLE_BOMBS))
def test_pickle_bombs_are_refused_in_bounded_memory(tmp_path, name):
    data, message = PICKLE_BOMBS[name]
    assert len(data) < 500
    path = tmp_path / "pred.pkl"
    path.write_bytes(data)
    refused(lambda: read_voxelpose_predictions(path), at(path) + message, peak_mb=16)


def test_pickles_over_the_object_count_or_too_deep(tmp_path, monkeypatch):
    path = tmp_path / "pred.pkl"
    path.write_bytes(pickle.dumps({"0_0": list(range(5000))}))
    monkeypatch.setattr(_common, "MAX_PICKLE_OBJECTS", 1000)
    refused(
        lambda: read_voxelpose_predictions(path),
        at(path) + r"builds more than 1,000 objects \(the limit, MAX_PICKLE_OBJECTS",
    )
    nested: list = []
    for _ in range(100):
        nested = [nested]
    path.write_bytes(pickle.dumps({"0_0": nested}))
    refused(lambda: read_voxelpose_predictions(path), at(path) + r"nested more than 64 levels")


@pytest.mark.parametrize("protocol", [0, 1, 2, 3, 4])
def test_a_legitimate_pickle_still_reads(tmp_path, protocol):
    rng = np.random.default_rng(0)
    people = collections.defaultdict(list)
    for key in ("0_300", "1_300", "0_301"):
        for _ in range(2):
            people[key].append({"pred": rng.random((17, 3)), "score": np.float64(0.5)})
    people["1_301"] = []
    path = tmp_path / "pred.pkl"
    path.write_bytes(pickle.dumps(people, protocol=protocol))
    read = read_voxelpose_predictions(path)
    assert list(read) == [(300, 0), (300, 1), (301, 0), (301, 1)]
    assert np.array_equal(read[(300, 1)], np.stack([p["pred"] for p in people["1_300"]]))
    assert read[(301, 1)].shape == (0, 17, 3)
    with path.open("rb") as f:
        assert isinstance(safe_load(f, str(path)), collections.defaultdict)


def test_an_object_npy_still_reads(tmp_path):
    cells = np.empty((2, 3), dtype=object)
    for a in range(2):
        for f in range(3):
            cells[a, f] = np.full((14, 3), a + f / 10) if (a, f) != (1, 2) else np.zeros(0)
    path = tmp_path / "actorsGT.npy"
    np.save(path, cells, allow_pickle=True)
    frames = read_actors_gt(path)
    assert [sorted(f) for f in frames] == [[0, 1], [0, 1], [0]]
    assert np.allclose(frames[1][1], 1100.0)


def test_npy_and_npz_headers_may_not_declare_more_than_the_file(tmp_path):
    path = tmp_path / "actorsGT.npy"
    np.save(path, np.zeros((2, 3, 14, 3)))
    header = path.read_bytes().replace(b"(2, 3, 14, 3)", b"(2000000000, 3, 14, 3)", 1)
    path.write_bytes(header)
    refused(
        lambda: read_actors_gt(path),
        at(path) + r"not a readable \.npy file \(its header declares a float64 array of shape "
        r"\(2000000000, 3, 14, 3\)",
    )


def test_a_pose_bank_that_unpacks_past_its_limit(tmp_path, monkeypatch):
    monkeypatch.setitem(FILE_LIMITS, "pose bank", 1000)
    refused(
        lambda: load_pose_bank(ASSETS_DIR / "pose_bank.npz"),
        r"pose_bank\.npz: .* over the 1,000 bytes limit for a pose bank",
        PoseBankError,
    )


# --- frame numbers ------------------------------------------------------------------------------
def test_a_negative_frame_index_is_refused_when_the_file_is_opened(tmp_path):
    path = write_detections_json(
        tmp_path / "dets.json", [{"index": 0, "0": []}, {"index": -3, "0": []}]
    )
    refused(
        lambda: open_detections(path),
        at(path)
        + r"frames\[1\]\['index'\]: -3, expected a frame number from 0 to "
        + str(2**63 - 1),
    )


def test_a_negative_mmpose_frame_id_is_refused(tmp_path):
    person = {"keypoints": [[1.0, 2.0]] * 17, "keypoint_scores": [0.5] * 17}
    path = tmp_path / "cam0.json"
    path.write_text(json.dumps([{"frame_id": -1, "instances": [person]}]))
    refused(lambda: open_detections(tmp_path), at(path) + r"\[0\]\['frame_id'\]: -1, expected")


def test_an_openpose_frame_number_past_int64_is_refused(tmp_path):
    keypoints_file(tmp_path / "c0" / "c0_000000000000_keypoints.json")
    big = keypoints_file(tmp_path / "c0" / f"c0_{'9' * 25}_keypoints.json")
    refused(lambda: open_detections(tmp_path), at(big) + r"frame number 9{25} \(the last dig")


# --- every real file still reads ----------------------------------------------------------------
def test_every_real_data_file_still_reads(data_dir):
    """Each file under the data root through its reader (none left unread), and the
    VoxelPose pickle exactly as ``pickle.load`` gives it."""
    read: set[Path] = set()

    def mark(path: Path) -> Path:
        read.add(path)
        return path

    for name in ("shelf", "campus"):
        rig = read_rig(mark(data_dir / name / f"calibration_{name}.json"), image_size=name)
        assert len(rig) == len(load_shipped_rig(name))  # Shelf 5 cameras, Campus 3
        for gt in ("actorsGT.mat", "actorsGT.npy"):
            assert len(read_actors_gt(mark(data_dir / name / "mmpose_tests_subset" / gt))) > 0
    pkl = mark(data_dir / "shelf/mmpose_tests_subset/pred_shelf_maskrcnn_hrnet_coco.pkl")
    with pkl.open("rb") as f:
        expected = pickle.load(f)
    with pkl.open("rb") as f:
        mine = safe_load(f, str(pkl))
    assert type(mine) is type(expected) and list(mine) == list(expected)
    for key, people in expected.items():
        assert len(mine[key]) == len(people)
        for a, b in zip(mine[key], people):
            assert a.keys() == b.keys() and np.array_equal(a["pred"], b["pred"])
    assert len(read_voxelpose_predictions(pkl)) == len(expected)

    four_d = data_dir / "shelf/4d_association"
    rig = read_rig(mark(four_d / "calibration.json"))
    for name, camera in zip(rig.names, rig):
        view = mark(four_d / "detection" / f"{name}.txt")
        assert len(read_openpose_detections(view, camera.image_size.tolist())) > 0
    for name in ("gt.txt", "skel.txt"):
        assert len(read_skeletons(mark(four_d / name))) > 0

    for session in sorted((data_dir / "panoptic").iterdir()):
        assert len(read_rig(mark(session / f"calibration_{session.name}.json"))) == 5
        for scene in sorted(session.glob("hdPose3d_stage1_coco19/*.json")):
            read_panoptic_poses(mark(scene))

    for subject in sorted((data_dir / "motion/CMU_mocap_asfamc").iterdir()):
        skeleton = read_asf(mark(subject / f"{subject.name}.asf"))
        for clip in sorted(subject.glob("*.amc")):
            assert read_amc(mark(clip), skeleton).num_frames > 0

    files = {p for p in data_dir.rglob("*") if p.is_file() and p.name != "README.md"}
    assert files - read == set(), "a real file no test reads: add it here"


def test_every_shipped_asset_still_reads():
    for name in SHIPPED_RIGS:
        assert len(load_shipped_rig(name)) > 0
    assert len(DetectionNoiseModel.load(ASSETS_DIR / "noise_shelf.yaml").to_dict()) > 0
    assert len(load_pose_bank().poses) > 0
