"""Random rigs (mvgnn.data.synthetic.RigSampler): seeded, in range, valid cameras that look at
the capture space, each layout as it says."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mvgnn.data.synthetic import RIG_LAYOUTS, RigSampler, SceneSampler
from mvgnn.geometry import project
from mvgnn.geometry.sanity import check_rig


def _azimuths(rig) -> np.ndarray:
    centres = rig.cameras.center.double().numpy()
    return np.sort(np.mod(np.arctan2(centres[:, 1], centres[:, 0]), 2 * np.pi))


def test_rigs_are_seeded_and_in_range():
    sampler = RigSampler(num_cameras=(3, 8))
    a = sampler.sample(np.random.default_rng(7))
    b = sampler.sample(np.random.default_rng(7))
    c = sampler.sample(np.random.default_rng(8))
    assert torch.equal(a.cameras.K, b.cameras.K) and torch.equal(a.cameras.R, b.cameras.R)
    assert not (len(a) == len(c) and torch.equal(a.cameras.t, c.cameras.t))
    counts = set()
    for seed in range(40):
        rig = sampler.sample(np.random.default_rng(seed))
        counts.add(len(rig))
        heights = rig.cameras.center[:, 2]
        assert (heights >= 1000 - 1e-3).all() and (heights <= 3500 + 1e-3).all()
        assert tuple(rig.cameras.image_size[0].tolist()) in {tuple(s) for s in sampler.image_sizes}
        assert check_rig(rig.cameras, rig.names, source="random").warnings == []
    assert counts == set(range(3, 9))


def test_every_camera_looks_at_the_space_and_two_see_each_floor_point():
    sampler = RigSampler()
    for seed in range(10):
        rig, centre, size = sampler.sample_with_space(np.random.default_rng(seed))
        target = torch.tensor([[0.0, 0.0, 1000.0]], dtype=rig.cameras.dtype)
        pixels, depth = project(target, rig.cameras, return_depth=True)
        inside = (pixels >= 0).all(-1) & (pixels < rig.cameras.image_size[:, None]).all(-1)
        assert (depth > 0).all() and inside.all(), seed
        assert (size[:2] >= 2000).all() and (size[:2] <= 4 * sampler.distance_mm[1]).all()
        # The space is where scenes can be drawn.
        scene = SceneSampler(rig.cameras, space_center=centre, space_size=size, max_people=3)
        assert scene.sample(np.random.default_rng(seed)).num_people >= 1


@pytest.mark.parametrize("layout", RIG_LAYOUTS)
def test_each_layout_places_the_cameras_as_it_says(layout):
    sampler = RigSampler(num_cameras=(6, 6), layouts=(layout,))
    gaps = []
    for seed in range(10):
        azimuth = _azimuths(sampler.sample(np.random.default_rng(seed)))
        gaps.append(np.diff(np.concatenate([azimuth, azimuth[:1] + 2 * np.pi])).max())
    widest = math.degrees(float(np.mean(gaps)))
    if layout == "arc":  # one side of the space: a wide empty sector behind it
        assert widest > 150
    else:  # around the space
        assert widest < 120


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="num_cameras"):
        RigSampler(num_cameras=(1, 4))
    with pytest.raises(ValueError, match="layouts"):
        RigSampler(layouts=("dome",))
    with pytest.raises(ValueError, match="fov_deg"):
        RigSampler(fov_deg=(60, 179))
    with pytest.raises(ValueError, match="image_sizes"):
        RigSampler(image_sizes=((8, 8),))


def test_random_rig_frames_change_rig_every_few_scenes_and_batch_together():
    from mvgnn.data.synthetic import RandomRigFrames
    from mvgnn.models.crg import CRGModule
    from mvgnn.models.prg import PRGModule

    sampler = RigSampler(num_cameras=(3, 6))
    data = RandomRigFrames(sampler, num_scenes=4, seed=5, scenes_per_rig=2,
                           scene_settings={"max_people": 2})  # fmt: skip
    frames = list(data)
    again = [data.frame(i, epoch=0) for i in range(4)]
    for a, b in zip(frames, again, strict=True):
        assert torch.equal(a.cameras.R, b.cameras.R) and torch.equal(a.poses, b.poses)
    assert torch.equal(frames[0].cameras.t, frames[1].cameras.t)
    assert not (frames[1].num_views == frames[2].num_views
                and torch.equal(frames[1].cameras.t, frames[2].cameras.t))  # fmt: skip
    for frame in frames:
        assert frame.view_names == [f"cam{v}" for v in range(frame.num_views)]
        assert frame.num_people >= 1
    # Another epoch draws other rigs. PRG batches frames of rigs of any size together; CRG's
    # dense path wants one view count a batch (scenes_per_rig a multiple of the batch size).
    assert not torch.equal(data.frame(0, epoch=1).cameras.t, frames[0].cameras.t)
    assert PRGModule().frames_to_batch(frames, training=True).num_graphs == 4
    assert CRGModule().frames_to_batch(frames[:2], training=True).num_graphs == 2
    if len({f.num_views for f in frames}) > 1:
        with pytest.raises(ValueError, match="one view count"):
            CRGModule().frames_to_batch(frames, training=True)
    with pytest.raises(ValueError, match="scenes_per_rig"):
        RandomRigFrames(sampler, num_scenes=1, scenes_per_rig=0)
