"""CMU mocap ASF/AMC: parsing, units, forward kinematics checked against the body it moves."""

from __future__ import annotations

import numpy as np
import pytest

from mvgnn.data.readers import Y_UP_TO_Z_UP, ReaderError, read_amc, read_asf

MOCAP = "motion/CMU_mocap_asfamc"
FEET = ("lfoot", "rfoot", "ltoes", "rtoes")


@pytest.fixture(scope="module")
def subject02(data_dir):
    return read_asf(data_dir / MOCAP / "02/02.asf")


@pytest.fixture(scope="module")
def walk(data_dir, subject02):
    return read_amc(data_dir / MOCAP / "02/02_01.amc", subject02)


def _index(clip, *names):
    return [clip.bone_names.index(n) for n in names]


def test_asf_units_and_structure(subject02):
    s = subject02
    assert s.length_unit == 0.45 and s.angle_unit == "deg"
    assert s.mm_per_unit == pytest.approx(1 / 0.45 * 2.54 / 100 * 1000)  # the data README's rule
    assert s.root_order == ("TX", "TY", "TZ", "RX", "RY", "RZ") and s.root_axis == "XYZ"
    assert len(s.bones) == 30 and s.bone_names[0] == "root" and len(s.bone_names) == 31
    for b in range(1, len(s.bone_names)):  # parents come first
        assert 0 <= s.parents[b] < b
    femur = s.bones["lfemur"]
    assert femur.dof == ("rx", "ry", "rz") and len(femur.limits) == 3
    assert femur.limits[0] == pytest.approx((np.radians(-160.0), np.radians(20.0)))
    assert s.bones["lhipjoint"].dof == () and s.bones["ltibia"].dof == ("rx",)
    assert np.linalg.norm(femur.direction) == pytest.approx(1.0)
    assert s.bone_names[s.parents[s.bone_names.index("head")]] == "upperneck"


def test_walk_is_a_person_of_the_right_height_and_speed(walk):
    assert walk.num_frames == 343 and walk.fps == 120.0
    assert walk.positions.shape == (343, 31, 3) and walk.positions.dtype == np.float64
    P = walk.positions
    head, feet = _index(walk, "head")[0], _index(walk, *FEET)
    height = P[0, head, 1] - P[0, feet, 1].min()  # y up; frame 0 stands
    assert 1500 < height < 1700
    root = P[:, 0, [0, 2]]  # horizontal: x, z
    speed = np.linalg.norm(root[-1] - root[0]) / walk.duration
    assert 1000 < speed < 1600, f"{speed:.0f} mm/s"
    # Feet meet the ground (y ~ 0) all along the walk.
    lowest = P[:, :, 1].min(axis=1)
    assert (np.abs(lowest) < 100).all()


def test_forward_kinematics_moves_the_body_as_a_body(walk, subject02):
    P = walk.positions
    # Rigid bones: every bone keeps its ASF length in every frame.
    lengths = np.linalg.norm(P[:, 1:] - P[:, walk.parents[1:]], axis=-1)
    expected = [subject02.bones[n].length * subject02.mm_per_unit for n in walk.bone_names[1:]]
    np.testing.assert_allclose(lengths, np.broadcast_to(expected, lengths.shape), atol=1e-9)
    # Joints bend the right way while walking forward: knees and toes point forward, the
    # left hip is on the left (up x forward, right-handed).
    forward = P[-1, 0] - P[0, 0]
    forward[1] = 0
    forward /= np.linalg.norm(forward)
    left = np.cross([0.0, 1.0, 0.0], forward)
    for side in "lr":
        hip, knee, ankle, toes = (
            P[:, i]
            for i in _index(walk, *(side + b for b in ("hipjoint", "femur", "tibia", "toes")))
        )
        assert ((knee - (hip + ankle) / 2) @ forward > 0).all()
        assert ((toes - ankle) @ forward > 0).all()
    (lhip, rhip) = _index(walk, "lhipjoint", "rhipjoint")
    assert ((P[:, lhip] - P[:, rhip]) @ left > 100).all()


def test_rest_pose_and_z_up(walk, subject02):
    rest = subject02.rest_positions()
    head, feet = _index(walk, "head")[0], _index(walk, *FEET)
    assert 1450 < rest[head, 1] - rest[feet, 1].min() < 1700
    up = walk.z_up()
    assert up.up_axis == "z" and up.z_up() is up
    np.testing.assert_allclose(up.positions, walk.positions @ Y_UP_TO_Z_UP.T)
    np.testing.assert_allclose(up.positions[..., 2], walk.positions[..., 1])  # y up -> z up
    assert np.linalg.det(Y_UP_TO_Z_UP) == pytest.approx(1.0)


def test_every_clip_parses(data_dir):
    clips = sorted((data_dir / MOCAP).glob("*/*.amc"))
    assert len(clips) == 12
    for path in clips:
        (asf,) = path.parent.glob("*.asf")
        clip = read_amc(path, read_asf(asf))
        expected = sum(1 for line in path.read_text().splitlines() if line.strip().isdigit())
        assert clip.num_frames == expected and clip.frame_numbers[0] == 1
        assert np.isfinite(clip.positions).all()
        head, feet = _index(clip, "head")[0], _index(clip, *FEET)
        height = clip.positions[:, head, 1] - clip.positions[:, feet, 1].min(axis=1)
        assert 1400 < np.median(height) < 1750, path.name


# --- broken copies ---------------------------------------------------------------------------
def _copy(src, dst, edit):
    text = src.read_text()
    dst.write_text(edit(text))
    return dst


def test_truncated_and_corrupted_amc(data_dir, subject02, tmp_path):
    src = data_dir / MOCAP / "02/02_01.amc"
    lines = src.read_text().splitlines()
    path = _copy(src, tmp_path / "02_01.amc", lambda t: "\n".join(lines[:-5]) + "\n")
    with pytest.raises(ReaderError, match=r"02_01\.amc: line \d+: frame 343 lacks bone\(s\) \["):
        read_amc(path, subject02)
    bad = list(lines)
    i = next(k for k, line in enumerate(bad) if line.startswith("rtibia"))
    bad[i] = "rtibia abc"
    path.write_text("\n".join(bad))
    with pytest.raises(
        ReaderError, match=rf"02_01\.amc: line {i + 1}: frame 1: bone 'rtibia' values \['abc'\]"
    ):
        read_amc(path, subject02)
    bad[i] = "rtibia 1 2"
    path.write_text("\n".join(bad))
    with pytest.raises(
        ReaderError, match=rf"line {i + 1}: frame 1: bone 'rtibia' has 2 value\(s\), expected 1"
    ):
        read_amc(path, subject02)
    bad[i] = "tail 1"
    path.write_text("\n".join(bad))
    with pytest.raises(ReaderError, match=rf"line {i + 1}: frame 1: unknown bone 'tail'"):
        read_amc(path, subject02)
    skipped = [line for line in lines if line.strip() != "2"]
    path.write_text("\n".join(skipped))
    with pytest.raises(ReaderError, match=r"frame 1: bone 'root' repeats"):
        read_amc(path, subject02)


def test_malformed_asf(data_dir, tmp_path):
    src = data_dir / MOCAP / "02/02.asf"
    text = src.read_text()
    lines = text.splitlines()
    path = tmp_path / "02.asf"
    path.write_text("\n".join(lines[:50]))
    with pytest.raises(
        ReaderError, match=r"02\.asf: no ':hierarchy' section, expected one \(truncated"
    ):
        read_asf(path)
    end = next(k for k, line in enumerate(lines) if line.strip() == "end")  # lhipjoint's
    path.write_text("\n".join(lines[:end] + lines[end + 1 :]))
    with pytest.raises(
        ReaderError, match=rf"02\.asf: line {end + 1}: 'begin' inside the bone begun on line 18"
    ):
        read_asf(path)
    number = next(k for k, line in enumerate(lines) if "length 7.59371" in line) + 1
    path.write_text(text.replace("length 7.59371", "length seven", 1))
    with pytest.raises(
        ReaderError,
        match=rf"02\.asf: line {number}: bone 'lfemur' length: \['seven'\] are not numbers",
    ):
        read_asf(path)
    path.write_text(text.replace("lfemur ltibia", "lfemur ltibia lfoot", 1))
    with pytest.raises(ReaderError, match=r"02\.asf: line \d+: bone 'lfoot' has a second parent"):
        read_asf(path)
    path.write_text(text.replace("dof rx ry rz", "dof rx ry tx", 1))
    with pytest.raises(
        ReaderError, match=r"02\.asf: line \d+: bone 'lfemur' dof .* only distinct rx, ry, rz"
    ):
        read_asf(path)
    path.write_text(text.replace("dof rx ry rz", "dof rx ry rz rx", 1))
    with pytest.raises(
        ReaderError, match=r"02\.asf: line \d+: bone 'lfemur': 1 limit pair\(s\) missing"
    ):
        read_asf(path)
    path.write_text(text.replace("lfoot ltoes", "lfoot", 1))
    with pytest.raises(
        ReaderError, match=r"02\.asf: bones \['ltoes'\] are not connected to the root"
    ):
        read_asf(path)
    path.write_text(text.replace(":hierarchy", ":hierarchi", 1))
    with pytest.raises(ReaderError, match=r"02\.asf: no ':hierarchy' section"):
        read_asf(path)
