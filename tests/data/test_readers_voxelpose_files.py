"""Shelf/Campus ``actorsGT.mat``/``.npy`` and VoxelPose's detection pickle."""

from __future__ import annotations

import pickle
from collections import defaultdict

import numpy as np
import pytest
import scipy.io

from mvgnn.data.readers import ReaderError, read_actors_gt, read_voxelpose_predictions

SUBSETS = {"shelf": (4, [0, 2]), "campus": (3, [0])}  # actors in actor3D, those present
PKL = "shelf/mmpose_tests_subset/pred_shelf_maskrcnn_hrnet_coco.pkl"


@pytest.mark.parametrize("dataset", sorted(SUBSETS))
def test_actors_gt_mat(data_dir, dataset):
    path = data_dir / dataset / "mmpose_tests_subset/actorsGT.mat"
    frames = read_actors_gt(path)
    n_actors, present = SUBSETS[dataset]
    raw = scipy.io.loadmat(path)["actor3D"]
    assert raw.shape == (1, n_actors)
    assert len(frames) == 3
    for f, frame in enumerate(frames):
        assert sorted(frame) == present
        for actor, joints in frame.items():
            assert joints.shape == (14, 3) and joints.dtype == np.float64
            np.testing.assert_array_equal(joints, raw[0, actor][f, 0] * 1000.0)  # metres -> mm
            assert 1300 < joints[13, 2] - joints[[0, 5], 2].min() < 2100  # head top over ankles


@pytest.mark.parametrize("dataset", sorted(SUBSETS))
def test_actors_gt_npy_holds_the_present_actors_of_the_mat(data_dir, dataset):
    folder = data_dir / dataset / "mmpose_tests_subset"
    mat, npy = read_actors_gt(folder / "actorsGT.mat"), read_actors_gt(folder / "actorsGT.npy")
    present = SUBSETS[dataset][1]
    assert len(npy) == len(mat)
    for frame_npy, frame_mat in zip(npy, mat, strict=True):
        assert sorted(frame_npy) == list(range(len(present)))
        for position, actor in enumerate(present):
            np.testing.assert_array_equal(frame_npy[position], frame_mat[actor])


def test_actors_gt_object_npy_and_mat_nesting(tmp_path):
    """VoxelPose-style object arrays: empty cells are absent actors; ids are positions."""
    rng = np.random.default_rng(0)
    a0 = [rng.random((14, 3)), np.zeros((1, 0)), rng.random((14, 3))]
    a1 = [np.zeros((0, 0)), rng.random((14, 3)), np.zeros((1, 0))]
    cells = np.empty((2, 3), dtype=object)
    for f in range(3):
        cells[0, f], cells[1, f] = a0[f], a1[f]
    np.save(tmp_path / "actorsGT.npy", cells, allow_pickle=True)
    frames = read_actors_gt(tmp_path / "actorsGT.npy")
    assert [sorted(f) for f in frames] == [[0], [1], [0]]
    np.testing.assert_array_equal(frames[2][0], a0[2] * 1000.0)
    # The same content as MATLAB writes it: a 1 x 2 cell of 3 x 1 cells.
    actor3d = np.empty((1, 2), dtype=object)
    for a, actor in enumerate((a0, a1)):
        col = np.empty((3, 1), dtype=object)
        for f in range(3):
            col[f, 0] = actor[f]
        actor3d[0, a] = col
    scipy.io.savemat(tmp_path / "actorsGT.mat", {"actor3D": actor3d})
    mat = read_actors_gt(tmp_path / "actorsGT.mat")
    assert [sorted(f) for f in mat] == [[0], [1], [0]]
    np.testing.assert_array_equal(mat[1][1], frames[1][1])


def test_actors_gt_malformed(tmp_path, data_dir):
    actor3d = np.empty((1, 1), dtype=object)
    col = np.empty((2, 1), dtype=object)
    col[0, 0], col[1, 0] = np.ones((14, 3)), np.ones((13, 3))
    actor3d[0, 0] = col
    path = tmp_path / "bad.mat"
    scipy.io.savemat(path, {"actor3D": actor3d})
    with pytest.raises(
        ReaderError, match=r"bad\.mat: actor 0, frame 1: shape \(13, 3\), expected \(14, 3\)"
    ):
        read_actors_gt(path)
    scipy.io.savemat(path, {"actor2D": actor3d})
    with pytest.raises(ReaderError, match=r"bad\.mat: no variable 'actor3D' \(has \['actor2D'\]\)"):
        read_actors_gt(path)
    data = (data_dir / "shelf/mmpose_tests_subset/actorsGT.mat").read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ReaderError, match=r"bad\.mat: not a readable MATLAB file"):
        read_actors_gt(path)
    npy = tmp_path / "actorsGT.npy"
    np.save(npy, np.ones((2, 3, 14, 2)))
    with pytest.raises(
        ReaderError, match=r"actorsGT\.npy: array of shape \(2, 3, 14, 2\), expected"
    ):
        read_actors_gt(npy)
    data = (data_dir / "shelf/mmpose_tests_subset/actorsGT.npy").read_bytes()
    npy.write_bytes(data[: len(data) - 100])
    with pytest.raises(ReaderError, match=r"actorsGT\.npy: not a readable \.npy file"):
        read_actors_gt(npy)


# --- VoxelPose 2D detections -----------------------------------------------------------------
def test_voxelpose_predictions(data_dir):
    preds = read_voxelpose_predictions(data_dir / PKL)
    with open(data_dir / PKL, "rb") as f:
        raw = pickle.load(f)  # trusted test fixture: the reference for the safe reader
    assert len(preds) == len(raw) == 15
    assert list(preds) == sorted(preds)
    for (frame, camera), poses in preds.items():
        people = raw[f"{camera}_{frame}"]
        assert poses.shape == (len(people), 17, 3) and poses.dtype == np.float64
        for pose, person in zip(poses, people, strict=True):
            np.testing.assert_array_equal(pose, person["pred"])
    scores = np.concatenate([p[..., 2].ravel() for p in preds.values()])
    assert ((scores >= 0) & (scores <= 1)).all()


class _Evil:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_voxelpose_predictions_refuse_code_and_bad_layout(tmp_path, capsys):
    path = tmp_path / "pred.pkl"
    path.write_bytes(pickle.dumps({"0_0": [{"pred": _Evil()}]}))
    with pytest.raises(
        ReaderError, match=r"pred\.pkl: the pickle asks for builtins\.print, which is not allowed"
    ):
        read_voxelpose_predictions(path)
    assert "never run" not in capsys.readouterr().out
    good = defaultdict(list)
    good["1_7"].append({"pred": np.zeros((17, 3))})
    good["2_7"] = []
    path.write_bytes(pickle.dumps(good))
    preds = read_voxelpose_predictions(path)
    assert list(preds) == [(7, 1), (7, 2)] and preds[(7, 2)].shape == (0, 17, 3)
    for bad, message in [
        ({"cam1_7": []}, r"key 'cam1_7': expected '<camera>_<frame>'"),
        (
            {"1_7": [{"pred": np.zeros((16, 3))}]},
            r"key '1_7', detection 0: 'pred' has shape \(16, 3\)",
        ),
        ({"1_7": [{"box": 1}]}, r"key '1_7', detection 0: expected a dict with key 'pred'"),
    ]:
        path.write_bytes(pickle.dumps(bad))
        with pytest.raises(ReaderError, match=r"pred\.pkl: " + message):
            read_voxelpose_predictions(path)
    data = tmp_path / "full.pkl"
    data.write_bytes(pickle.dumps(good))
    path.write_bytes(data.read_bytes()[:-20])
    with pytest.raises(ReaderError, match=r"pred\.pkl: not a readable pickle"):
        read_voxelpose_predictions(path)
