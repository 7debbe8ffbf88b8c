"""The pose bank: the shipped file's conventions, deduplication, provenance, seeded sampling,
and its reproduction from the raw CMU clips when the data is present."""

from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest

from mvgnn.data.pose_bank import (
    CMU_ACKNOWLEDGEMENT,
    DEDUP_MM,
    SHIPPED_POSE_BANK,
    PoseBank,
    PoseBankError,
    build_pose_bank,
    cmu_clip_poses,
    deduplicate,
    load_pose_bank,
    normalise_poses,
    root_aligned_mpjpe,
    save_pose_bank,
    standing_height,
)
from mvgnn.paths import ENV_VAR
from mvgnn.skeletons import get_skeleton

SKELETON = get_skeleton("canonical15")
ROOT = SKELETON.index("hip_centre")
HEAD = SKELETON.index("head_centre")
ANKLES = list(SKELETON.indices(("left_ankle", "right_ankle")))
# Stored as float32: coordinates up to ~2 m carry ~1e-4 mm of rounding, far below this.
FLOAT32_MM = 1e-2


@pytest.fixture(scope="module")
def bank():
    return load_pose_bank()


def _rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _random_poses(rng: np.random.Generator, n: int, spread_mm: float = 40.0) -> np.ndarray:
    """Pose-like arrays: a shared body plus per-joint offsets of ~``spread_mm``, placed
    anywhere."""
    body = rng.normal(0.0, 300.0, size=(15, 3))
    poses = body + rng.normal(0.0, spread_mm, size=(n, 15, 3))
    return poses + rng.uniform(-3000.0, 3000.0, size=(n, 1, 3))


def test_shipped_bank_loads_without_the_data(monkeypatch, tmp_path):
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "no_data_here"))
    bank = load_pose_bank()
    assert SHIPPED_POSE_BANK.is_file()
    assert SHIPPED_POSE_BANK.stat().st_size < 4 * 2**20  # a few MB at most
    assert bank.joints == "canonical15" and bank.poses.dtype == np.float32
    assert bank.poses.shape == (len(bank), SKELETON.num_joints, 3) and len(bank) > 100
    assert np.isfinite(bank.poses).all()
    assert CMU_ACKNOWLEDGEMENT in bank.metadata["licence"]
    with np.load(SHIPPED_POSE_BANK, allow_pickle=False) as raw:  # no pickled objects inside
        assert set(raw.files) == {"poses", "sources", "joints", "metadata"}


def test_floor_root_and_up_conventions(bank):
    P = bank.poses
    assert (P[:, ROOT, :2] == 0).all()
    np.testing.assert_array_equal(P[:, ANKLES, 2].min(axis=1), 0.0)
    # z is up: the head is above the root and the root above the ankle plane in most poses
    # (a y-up or upside-down bank fails here); the few exceptions are deep bends.
    assert np.mean(P[:, HEAD, 2] > P[:, ROOT, 2]) > 0.9
    assert np.median(P[:, ROOT, 2]) > 700
    # Nothing far below the ankle plane (a hand on the floor lies ~ an ankle height lower).
    assert P[..., 2].min() > -150


def test_no_two_poses_within_the_dedup_radius(bank):
    distances = root_aligned_mpjpe(bank.poses[:, None], bank.poses[None, :])  # all pairs
    np.fill_diagonal(distances, np.inf)
    assert distances.min() > DEDUP_MM - FLOAT32_MM
    assert bank.metadata["dedup_mm"] == DEDUP_MM


def test_heights_are_those_of_adults(bank):
    height = standing_height(bank.poses)
    assert ((height > 1400) & (height < 1900)).all(), (height.min(), height.max())
    # The head cannot rise above the ankle plane by more than the chain from the lower
    # ankle through knee, hip, hip centre, shoulder centre to the head centre.
    P = bank.poses.astype(np.float64)
    lower = np.argmin(P[:, ANKLES, 2], axis=1)
    for side_index, side in enumerate(("left", "right")):
        chain = SKELETON.indices(
            (f"{side}_ankle", f"{side}_knee", f"{side}_hip", "hip_centre", "shoulder_centre")
        )
        chain = [*chain, HEAD]
        reach = np.linalg.norm(np.diff(P[:, chain], axis=1), axis=-1).sum(axis=1)
        mine = lower == side_index
        assert (P[mine, HEAD, 2] <= reach[mine] + FLOAT32_MM).all()


def test_provenance(bank):
    pattern = re.compile(r"^cmu:\d+_\d+:frame \d+$")
    assert all(pattern.match(s) for s in bank.sources), "the shipped bank is CMU-only"
    assert len(set(bank.sources)) == len(bank)
    counts = bank.metadata["sources"]
    clips = [s.split(":")[1] for s in bank.sources]
    for group, c in counts.items():
        assert c["kept"] == clips.count(group.split(":")[1]) and 0 < c["kept"] <= c["poses"]
    assert sum(c["kept"] for c in counts.values()) == len(bank)


def test_sample_is_seeded_and_copies(bank):
    a = bank.sample(np.random.default_rng(7), 64)
    b = bank.sample(np.random.default_rng(7), 64)
    c = bank.sample(np.random.default_rng(8), 64)
    assert a.shape == (64, 15, 3) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    index = bank.sample_indices(np.random.default_rng(7), 64)
    np.testing.assert_array_equal(a, bank.poses[index])
    a += 1.0  # the caller owns its sample; the bank itself is read-only
    np.testing.assert_array_equal(bank.poses[index], b)
    with pytest.raises(ValueError):
        bank.poses[0, 0, 0] = 1.0
    assert len(np.unique(bank.sample_indices(np.random.default_rng(0), 4000))) > 0.9 * len(bank)


def test_normalise_moves_root_and_floor_and_keeps_the_orientation():
    rng = np.random.default_rng(0)
    poses = _random_poses(rng, 6)
    out = normalise_poses(poses)
    assert np.abs(out[:, ROOT, :2]).max() < 1e-9
    np.testing.assert_allclose(out[:, ANKLES, 2].min(axis=1), 0.0, atol=1e-9)
    shifted = normalise_poses(poses + np.array([120.0, -40.0, 300.0]))
    np.testing.assert_allclose(shifted, out, atol=1e-9)
    # Orientation is kept: a yaw of the input is the same yaw of the output (about the root).
    R = _rotation_z(0.7)
    np.testing.assert_allclose(normalise_poses(poses @ R.T), out @ R.T, atol=1e-9)
    # Body shape is untouched: root-aligned poses only move vertically as a whole.
    np.testing.assert_allclose(root_aligned_mpjpe(out, poses), 0.0, atol=1e-9)


def test_deduplicate_matches_a_plain_greedy_loop():
    rng = np.random.default_rng(1)
    poses = _random_poses(rng, 80, spread_mm=25.0)
    keep = deduplicate(poses, threshold_mm=60.0)
    expected = []
    for i in range(len(poses)):
        if all(root_aligned_mpjpe(poses[i], poses[j]) > 60.0 for j in expected):
            expected.append(i)
    assert 1 < len(expected) < len(poses)  # the case exercises both outcomes
    np.testing.assert_array_equal(keep, expected)
    # Root alignment: a rigidly shifted copy is a duplicate; "within" includes the radius.
    moved = poses[0].copy()
    moved[HEAD] += [0.0, 0.0, 15 * 60.0]  # one joint 900 mm away: MPJPE exactly 60 mm
    np.testing.assert_array_equal(deduplicate(np.stack([poses[0], poses[0] + 500.0])), [0])
    np.testing.assert_array_equal(deduplicate(np.stack([poses[0], moved]), 60.0), [0])
    np.testing.assert_array_equal(deduplicate(np.stack([poses[0], moved]), 59.9), [0, 1])


def test_save_load_round_trip_is_byte_stable(tmp_path):
    rng = np.random.default_rng(2)
    poses = normalise_poses(_random_poses(rng, 5)).astype(np.float32)
    bank = PoseBank(poses, [f"test:{i}" for i in range(5)], {"note": "unit test"})
    a = save_pose_bank(bank, tmp_path / "a.npz")
    b = save_pose_bank(bank, tmp_path / "b.npz")
    assert a.read_bytes() == b.read_bytes()
    loaded = load_pose_bank(a)
    np.testing.assert_array_equal(loaded.poses, poses)
    assert loaded.sources == bank.sources and loaded.metadata == bank.metadata


def test_bad_files_and_arrays_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"missing\.npz"):
        load_pose_bank(tmp_path / "missing.npz")
    broken = tmp_path / "broken.npz"
    with zipfile.ZipFile(broken, "w") as archive:
        archive.writestr("poses.npy", b"not an array")
    with pytest.raises(PoseBankError, match=r"broken\.npz.*\['sources', 'joints', 'metadata'\]"):
        load_pose_bank(broken)
    with pytest.raises(PoseBankError, match=r"expected \[N, 15, 3\]"):
        PoseBank(np.zeros((2, 14, 3), np.float32), ["a", "b"])
    with pytest.raises(PoseBankError, match="one each"):
        PoseBank(np.zeros((2, 15, 3), np.float32), ["a"])


# --- with the raw data ---------------------------------------------------------------------
def _rows(bank: PoseBank, clips: tuple[str, ...]) -> PoseBank:
    return bank.subset([s.split(":")[1] in clips for s in bank.sources])


def test_building_the_first_clips_reproduces_the_shipped_rows(data_dir, bank):
    clips = ("02_01", "02_02")
    built = build_pose_bank(list(clips), root=data_dir)
    shipped = _rows(bank, clips)
    assert built.sources == shipped.sources == bank.sources[: len(built)]
    np.testing.assert_array_equal(built.poses, shipped.poses)  # bit for bit
    assert built.metadata["sources"] == {f"cmu:{c}": bank.metadata["sources"][f"cmu:{c}"]
                                         for c in clips}  # fmt: skip


def test_a_later_clip_extends_the_earlier_rows_as_shipped(data_dir, bank):
    # The shipped rows of a later clip = a greedy pass over its frames that starts from the
    # rows kept before it.
    poses, sources = cmu_clip_poses("03_02", root=data_dir)
    assert len(poses) == 365  # the clip's AMC frames
    first = next(i for i, s in enumerate(bank.sources) if s.startswith("cmu:03_02:"))
    keep = deduplicate(poses, kept=bank.poses[:first])
    shipped = _rows(bank, ("03_02",))
    assert [sources[i] for i in keep] == shipped.sources
    np.testing.assert_array_equal(poses[keep].astype(np.float32), shipped.poses)
