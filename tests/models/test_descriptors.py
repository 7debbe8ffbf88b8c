"""Node descriptors read from the evidence."""

from __future__ import annotations

from dataclasses import replace

import torch

from mvgnn.data.features import FeatureMaps
from mvgnn.models.descriptors import frame_features, ring_offsets, sample_descriptor
from tests.models.test_mmg import _frames


def test_ring_offsets_and_descriptor_layout():
    offsets = ring_offsets([10.0, 20.0], directions=4)
    assert offsets.shape == (9, 2)
    torch.testing.assert_close(offsets[0], torch.zeros(2))
    torch.testing.assert_close(offsets.norm(dim=1)[1:5], torch.full((4,), 10.0))
    maps = torch.randn(2, 3, 50, 60, dtype=torch.float64)
    source = FeatureMaps(maps, (60, 50))
    pixels = torch.tensor([[[20.0, 20.0]], [[30.0, 25.0]]], dtype=torch.float64)
    desc = sample_descriptor(source, pixels, offsets)
    assert desc.shape == (2, 1, 9 * 3)
    # Offset-major: block k holds the features at pixel + offset k.
    torch.testing.assert_close(desc[:, :, 3:6], source.sample(pixels + offsets[1]))


def test_features_do_not_depend_on_knowing_the_persons():
    # Synthetic candidates know their person, real ones do not: the model's features must be
    # the same either way, or training and test features would differ.
    frame = _frames("shelf", 1, seed=3)[0]
    unlabelled = replace(
        frame, evidence=replace(frame.evidence, keypoint_person=None, centre_person=None)
    )
    pixels = torch.rand(frame.num_views, 50, 2, dtype=frame.cameras.dtype) * 700
    torch.testing.assert_close(
        frame_features(frame).sample(pixels), frame_features(unlabelled).sample(pixels)
    )
