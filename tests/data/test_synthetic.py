"""Capture space, scene sampler and the streaming synthetic dataset (mvgnn.data.synthetic)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from mvgnn.data.frame import Evidence2D, Frame
from mvgnn.data.noise import DetectionNoiseModel
from mvgnn.data.pose_bank import load_pose_bank
from mvgnn.data.readers import load_shipped_rig, read_skeletons
from mvgnn.data.synthetic import (
    SceneSampler,
    SceneSamplingError,
    SyntheticFrames,
    capture_space_from_cameras,
    visible_in_views,
)
from mvgnn.geometry import Camera, look_at_rotation, project, world_to_camera

ROOT = 2  # hip_centre
ANKLES = (8, 14)


@pytest.fixture(scope="module")
def shelf():
    return load_shipped_rig("shelf")


@pytest.fixture(scope="module")
def campus():
    return load_shipped_rig("campus")


@pytest.fixture(scope="module")
def shelf_space(shelf):
    return capture_space_from_cameras(shelf.cameras)


@pytest.fixture(scope="module")
def bank():
    return load_pose_bank()


def _box(center, size):
    return (center - size / 2).numpy(), (center + size / 2).numpy()


# --- visibility ---------------------------------------------------------------------------
def _camera(k1=0.0, size=(1000, 800)):
    centre = torch.tensor([0.0, -5000.0, 1500.0], dtype=torch.float64)
    R = look_at_rotation(centre, torch.tensor([0.0, 0.0, 1000.0], dtype=torch.float64))
    K = [[900.0, 0.0, 500.0], [0.0, 900.0, 400.0], [0.0, 0.0, 1.0]]
    dist = [k1, 0.0, 0.001, -0.002, 0.0]
    return Camera.stack([Camera.create(K, R, -R @ centre, dist, size, dtype=torch.float64)])


def test_visibility_agrees_with_opencv_projection_inside_the_field_of_view():
    cam = _camera(k1=-0.1)
    rng = np.random.default_rng(0)
    points = rng.uniform([-3000, -2000, 0], [3000, 3000, 2000], size=(2000, 3))
    R, t = cam.R[0].numpy(), cam.t[0].numpy()
    pixels, _ = cv2.projectPoints(points, cv2.Rodrigues(R)[0], t, cam.K[0].numpy(),
                                  cam.dist[0].numpy())  # fmt: skip
    pixels = pixels.reshape(-1, 2)
    depth = (points @ R.T + t)[:, 2]
    expected = (depth > 100) & (pixels >= 0).all(1) & (pixels <= [999, 799]).all(1)
    got = visible_in_views(torch.from_numpy(points), cam)[0].numpy()
    assert 200 < expected.sum() < 1900  # both outcomes occur
    np.testing.assert_array_equal(got, expected)
    margin = visible_in_views(torch.from_numpy(points), cam, margin_px=50)[0].numpy()
    inner = (pixels >= 50).all(1) & (pixels <= [949, 749]).all(1) & (depth > 100)
    np.testing.assert_array_equal(margin, inner)


def test_points_behind_or_far_outside_the_view_are_not_seen_even_where_distortion_folds_back():
    cam = _camera(k1=-0.35)
    x_cam = torch.tensor(
        [[1.7, 0.05, 1.0], [0.0, 0.0, -1.0], [0.1, 0.05, 1.0]], dtype=torch.float64
    )
    x_cam = x_cam * 3000.0
    world = (x_cam - cam.t[0]) @ cam.R[0]  # camera -> world: R^T (x - t)
    pixels = project(world, cam)[0]
    # OpenCV's polynomial folds the far off-axis point (x/z = 1.7) back into the image.
    assert 0 <= pixels[0, 0] < 1000 and 0 <= pixels[0, 1] < 800
    seen = visible_in_views(world, cam)[0]
    assert seen.tolist() == [False, False, True]


# --- capture space ------------------------------------------------------------------------
def test_shelf_capture_space_holds_every_ground_truth_root(shelf, shelf_space, data_dir):
    center, size = shelf_space
    low, high = _box(center, size)
    frames = read_skeletons(data_dir / "shelf" / "4d_association" / "gt.txt")
    roots = np.concatenate([np.stack(list(f.values()))[:, 14] for f in frames if f])
    assert len(roots) > 400
    assert (roots[:, :2] >= low[:2]).all() and (roots[:, :2] <= high[:2]).all()


def test_capture_space_shapes_of_shelf_and_campus(shelf, campus, shelf_space):
    center, size = shelf_space
    assert center.dtype == torch.float32 and center.shape == (3,) and size.shape == (3,)
    assert center[2] == 1000.0 and size[2] == 2000.0  # z spans [floor, floor + height]
    # A room: a few metres across, not the strips out to the horizon that two cameras
    # looking the same way share.
    assert (size[:2] > 4000).all() and (size[:2] < 12000).all()
    # Every point of the box's core is seen by at least two cameras.
    core = center + torch.tensor([[dx, dy, 0.0] for dx in (-500, 0, 500) for dy in (-500, 0, 500)])
    core[:, 2] = 0.0
    assert (visible_in_views(core, shelf.cameras).sum(0) >= 2).all()

    c_center, c_size = capture_space_from_cameras(campus.cameras)
    assert (c_size[:2] > 9000).all()  # a wide outdoor space
    assert c_size[0] * c_size[1] > 1.5 * size[0] * size[1]
    # Its centre lies in front of all three cameras, and two of them see it.
    floor_centre = torch.cat([c_center[:2], torch.zeros(1)])[None]
    depth = (world_to_camera(floor_centre, campus.cameras)[..., 2]).squeeze(-1)
    assert (depth > 0).all()
    assert visible_in_views(floor_centre, campus.cameras).sum() >= 2


def test_capture_space_options(shelf, shelf_space):
    size = shelf_space[1]
    wide_s = capture_space_from_cameras(shelf.cameras, min_angle_deg=0.0)[1]
    assert wide_s[0] * wide_s[1] > 2 * size[0] * size[1]  # the angle is what trims the strips
    raised_c, raised_s = capture_space_from_cameras(shelf.cameras, floor_z=100.0, height=1800.0)
    assert raised_c[2] == pytest.approx(1000.0) and raised_s[2] == 1800.0
    three_s = capture_space_from_cameras(shelf.cameras, min_views=3)[1]
    assert three_s[0] * three_s[1] <= size[0] * size[1]
    with pytest.raises(ValueError, match="no floor point"):
        capture_space_from_cameras(shelf.cameras, floor_z=5000.0)  # above every camera
    with pytest.raises(ValueError, match="min_views = 6"):
        capture_space_from_cameras(shelf.cameras, min_views=6)


# --- the scene sampler --------------------------------------------------------------------
@pytest.fixture(scope="module")
def shelf_scenes(shelf, shelf_space, bank):
    sampler = SceneSampler(shelf.cameras, space_center=shelf_space[0],
                           space_size=shelf_space[1], pose_bank=bank)  # fmt: skip
    rng = np.random.default_rng(7)
    return sampler, [sampler.sample(rng) for _ in range(150)]


def test_scenes_follow_the_recipe(shelf_scenes, bank):
    sampler, scenes = shelf_scenes
    counts = np.array([s.num_people for s in scenes])
    assert set(counts) == {1, 2, 3, 4, 5}
    low, high = _box(sampler.space_center, sampler.space_size)
    yaws, near = [], []
    bank_heights = np.sort(bank.poses[:, ROOT, 2])
    for scene in scenes:
        poses = scene.poses.double().numpy()
        assert scene.poses.dtype == torch.float32 and poses.shape[1:] == (15, 3)
        roots = poses[:, ROOT]
        assert (roots[:, :2] >= low[:2]).all() and (roots[:, :2] <= high[:2]).all()
        # Each pose stands on the floor: its lower ankle at z = floor_z, as in the bank.
        np.testing.assert_allclose(poses[:, ANKLES, 2].min(1), 0.0, atol=1e-3)
        # Its root height is one of the bank's (a rigid turn about the vertical).
        nearest = np.abs(bank_heights[None] - roots[:, 2:3]).min(1)
        assert (nearest < 1e-2).all()
        gaps = np.linalg.norm(roots[:, None, :2] - roots[None, :, :2], axis=-1)
        assert (gaps[~np.eye(len(roots), dtype=bool)] >= sampler.min_distance - 1e-3).all()
        for k in np.flatnonzero(scene.placed_near):
            assert gaps[k, :k].min() <= sampler.near_distance + 1e-3
        yaws.extend(scene.yaw_deg)
        near.extend(scene.placed_near[1:])
    yaws = np.array(yaws)
    assert yaws.min() < -150 and yaws.max() > 150
    near = np.array(near)
    share, n = near.mean(), len(near)
    assert abs(share - 0.3) < 4 * math.sqrt(0.3 * 0.7 / n)
    assert not any(s.placed_near[0] for s in scenes)


def test_every_person_is_seen_by_two_views(shelf, shelf_scenes):
    scenes = shelf_scenes[1]
    cameras = shelf.cameras.to(torch.float64)
    size = cameras.image_size.double()[:, None, :]
    for scene in scenes[:60]:
        points = scene.poses.double().reshape(-1, 3)
        pixels, depth = project(points, cameras, return_depth=True)
        inside = ((pixels >= 0) & (pixels <= size - 1)).all(-1) & (depth > 100)
        inside = inside.reshape(len(shelf), scene.num_people, 15)
        good = inside[..., ROOT] & (inside.sum(-1) >= math.ceil(0.75 * 15))
        assert (good.sum(0) >= 2).all()
        np.testing.assert_array_equal(good.sum(0).numpy(), scene.views_seeing)


def test_sampling_is_seeded(shelf, shelf_space, bank):
    sampler = SceneSampler(shelf.cameras, space_center=shelf_space[0],
                           space_size=shelf_space[1], pose_bank=bank, max_people=3)  # fmt: skip
    a = sampler.sample(np.random.default_rng(3))
    b = sampler.sample(np.random.default_rng(3))
    c = sampler.sample(np.random.default_rng(4))
    assert torch.equal(a.poses, b.poses)
    assert a.poses.shape != c.poses.shape or not torch.equal(a.poses, c.poses)


def test_footprint_separation_and_rotation_range(shelf, shelf_space, bank):
    sampler = SceneSampler(shelf.cameras, space_center=shelf_space[0], space_size=shelf_space[1],
                           pose_bank=bank, min_people=4, max_people=4, separation="footprint",
                           rotation_range_deg=[10.0, 20.0], near_probability=1.0,
                           near_distance=2500.0)  # fmt: skip
    rng = np.random.default_rng(0)
    for _ in range(20):
        scene = sampler.sample(rng)
        poses = scene.poses.double().numpy()
        assert scene.num_people == 4 and scene.placed_near[1:].all()
        assert ((scene.yaw_deg >= 10) & (scene.yaw_deg <= 20)).all()
        roots = poses[:, ROOT, :2]
        radius = np.linalg.norm(poses[..., :2] - roots[:, None], axis=-1).max(1)
        for i in range(4):
            for j in range(i):
                assert np.linalg.norm(roots[i] - roots[j]) >= radius[i] + radius[j] - 1e-3


def test_impossible_settings_fail_clearly(shelf, shelf_space, bank):
    center, size = shelf_space
    with pytest.raises(SceneSamplingError, match="do not fit"):
        SceneSampler(shelf.cameras, space_center=center, space_size=size, pose_bank=bank,
                     max_people=40, min_distance=2000.0, near_distance=3000.0)  # fmt: skip
    # Nobody fits in the images with a 390 px margin: the error says what rejected them.
    sampler = SceneSampler(shelf.cameras, space_center=center, space_size=size, pose_bank=bank,
                           margin_px=390.0, tries_per_person=8, scene_tries=2)  # fmt: skip
    with pytest.raises(SceneSamplingError, match=r"not seen: [1-9]"):
        sampler.sample(np.random.default_rng(0))
    for bad, match in (
        ({"min_people": 3, "max_people": 2}, "people range"),
        ({"min_views": 6}, "min_views = 6"),
        ({"separation": "boxes"}, "separation"),
        ({"near_probability": 1.5}, "near_probability"),
        ({"rotation_range_deg": [10.0]}, "rotation_range_deg"),
    ):
        with pytest.raises(ValueError, match=match):
            SceneSampler(shelf.cameras, space_center=center, space_size=size, pose_bank=bank,
                         **bad)  # fmt: skip


def test_campus_takes_up_to_nine_people(campus, bank):
    center, size = capture_space_from_cameras(campus.cameras)
    sampler = SceneSampler(campus.cameras, space_center=center, space_size=size, pose_bank=bank,
                           min_people=9, max_people=9)  # fmt: skip
    scene = sampler.sample(np.random.default_rng(1))
    assert scene.num_people == 9 and (scene.views_seeing >= 2).all()


# --- the streaming dataset ----------------------------------------------------------------
@pytest.fixture(scope="module")
def shelf_sampler(shelf, shelf_space, bank):
    return SceneSampler(shelf.cameras, space_center=shelf_space[0], space_size=shelf_space[1],
                        pose_bank=bank, max_people=3)  # fmt: skip


def _frames_equal(a: Frame, b: Frame) -> bool:
    return torch.equal(a.poses, b.poses) and torch.equal(a.evidence.keypoints, b.evidence.keypoints)


def test_frames_carry_scene_evidence_and_space(shelf, shelf_sampler):
    data = SyntheticFrames(shelf_sampler, DetectionNoiseModel(), num_scenes=5, seed=3,
                           view_names=shelf.names)  # fmt: skip
    frames = list(data)
    assert len(frames) == len(data) == 5
    assert [f.index for f in frames] == list(range(5))
    for frame in frames:
        assert isinstance(frame, Frame) and frame.source == "synthetic"
        assert frame.num_views == 5 and frame.view_names == shelf.names
        assert frame.pose_joints == "canonical15" and frame.evidence.joints == "canonical15"
        assert torch.equal(frame.person_ids, torch.arange(frame.num_people))
        assert torch.equal(frame.space_center, shelf_sampler.space_center)
        assert torch.equal(frame.space_size, shelf_sampler.space_size)
        person = frame.evidence.keypoint_person
        assert person is not None and person.min() >= -1 and person.max() < frame.num_people
        # Every person leaves true candidates (seen by >= 2 views).
        assert set(person[person >= 0].tolist()) == set(range(frame.num_people))


def test_frames_are_seeded_per_scene_and_epoch(shelf_sampler):
    model = DetectionNoiseModel()
    a = SyntheticFrames(shelf_sampler, model, num_scenes=4, seed=11)
    b = SyntheticFrames(shelf_sampler, model, num_scenes=4, seed=11)
    other = SyntheticFrames(shelf_sampler, model, num_scenes=4, seed=12)
    first_a, first_b, first_other = list(a), list(b), list(other)
    assert all(_frames_equal(x, y) for x, y in zip(first_a, first_b))
    assert not any(_frames_equal(x, y) for x, y in zip(first_a, first_other))
    # Each pass is the next epoch: other scenes, again reproducible.
    second_a = list(a)
    assert a.epoch == 2
    assert not any(_frames_equal(x, y) for x, y in zip(first_a, second_a))
    b.set_epoch(1)
    assert all(_frames_equal(x, y) for x, y in zip(second_a, list(b)))
    # A scene depends only on (seed, epoch, index): frame() gives it directly.
    assert _frames_equal(a.frame(2, epoch=0), first_a[2])
    # Validation sets stay put.
    fixed = SyntheticFrames(shelf_sampler, model, num_scenes=3, seed=11, advance_epochs=False)
    assert all(_frames_equal(x, y) for x, y in zip(list(fixed), list(fixed)))
    assert fixed.epoch == 0


def test_a_custom_evidence_function_gets_the_scene(shelf_sampler):
    calls = []

    def stub(poses, cameras, model, generator):
        calls.append(poses)
        assert isinstance(generator, np.random.Generator) and model == "stub-model"
        pixels = project(poses.reshape(-1, 3), cameras)  # [V, P*15, 2]
        V, N = pixels.shape[:2]
        keypoints = torch.cat([pixels.reshape(-1, 2), torch.ones(V * N, 1)], 1)
        view = torch.arange(V).repeat_interleave(N)
        joint = torch.arange(15).repeat(V * N // 15)
        person = torch.arange(N // 15).repeat_interleave(15).repeat(V)
        root = joint == ROOT
        return Evidence2D(keypoints, view, joint, keypoints[root], view[root], V, "canonical15",
                          person, person[root])  # fmt: skip

    data = SyntheticFrames(shelf_sampler, "stub-model", num_scenes=2, evidence_fn=stub)
    frames = list(data)
    assert len(calls) == 2
    assert all(torch.equal(c, f.poses) for c, f in zip(calls, frames))


def test_dataset_arguments_are_checked(shelf_sampler):
    with pytest.raises(ValueError, match="num_scenes = -1"):
        SyntheticFrames(shelf_sampler, DetectionNoiseModel(), num_scenes=-1)
    with pytest.raises(ValueError, match="2 view names for 5 views"):
        SyntheticFrames(shelf_sampler, DetectionNoiseModel(), num_scenes=1, view_names=["a", "b"])


def test_ranks_and_workers_take_whole_blocks(shelf_sampler, monkeypatch):
    import mvgnn.data.synthetic.frames as synthetic

    data = SyntheticFrames(shelf_sampler, DetectionNoiseModel(), num_scenes=11, block_size=2)
    assert len(data) == 11
    monkeypatch.setattr(synthetic, "_rank", lambda: (1, 2))
    # 6 blocks (the last holds one scene): rank 1 of 2 takes blocks 1, 3, 5.
    assert len(data) == 5
    assert [f.index for f in data] == [2, 3, 6, 7, 10]
    monkeypatch.setattr(synthetic, "_rank", lambda: (0, 4))
    # 6 blocks over 4 ranks: one each, the other two dropped so every rank steps equally.
    assert [f.index for f in data] == [0, 1]


def test_default_noise_model_and_pose_bank(shelf, shelf_space):
    sampler = SceneSampler(shelf.cameras, space_center=shelf_space[0], space_size=shelf_space[1])
    data = SyntheticFrames(sampler, num_scenes=2, seed=5)
    assert data.noise_model == DetectionNoiseModel.default()
    frames = list(data)
    assert all(f.evidence.keypoints.shape[0] > 0 for f in frames)


def test_noise_levels_are_drawn_per_scene_and_seeded(shelf_sampler):
    model = DetectionNoiseModel.default()
    ranged = SyntheticFrames(shelf_sampler, model, num_scenes=6, seed=4, noise_levels=(0.0, 2.0))
    again = SyntheticFrames(shelf_sampler, model, num_scenes=6, seed=4, noise_levels=(0.0, 2.0))
    plain = SyntheticFrames(shelf_sampler, model, num_scenes=6, seed=4)
    first, second, fixed = list(ranged), list(again), list(plain)
    assert all(_frames_equal(x, y) for x, y in zip(first, second))
    # The scenes are the same people; only their evidence differs.
    assert all(torch.equal(x.poses, y.poses) for x, y in zip(first, fixed))
    assert not all(_frames_equal(x, y) for x, y in zip(first, fixed))
    # A range of one level 0 is the perfect detector: no false candidates at all.
    perfect = SyntheticFrames(shelf_sampler, model, num_scenes=3, seed=4, noise_levels=(0, 0))
    for frame in perfect:
        assert (frame.evidence.keypoint_person >= 0).all()
    with pytest.raises(ValueError, match=r"noise_levels \[2.0, 1.0\]"):
        SyntheticFrames(shelf_sampler, model, num_scenes=1, noise_levels=(2.0, 1.0))
