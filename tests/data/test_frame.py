"""The frame record's helpers."""

from __future__ import annotations

import pytest
import torch

from mvgnn.data.frame import Evidence2D, ranks_in_groups


def test_ranks_in_groups_count_rows_in_order_within_each_group():
    group = torch.tensor([2, 0, 2, 2, 0, 3])
    rank, counts = ranks_in_groups(group, 5)
    assert rank.tolist() == [0, 0, 1, 2, 1, 0]
    assert counts.tolist() == [2, 0, 3, 1, 0]
    rank, counts = ranks_in_groups(torch.zeros(0, dtype=torch.long), 3)
    assert rank.numel() == 0 and counts.tolist() == [0, 0, 0]


def _evidence(**groups) -> Evidence2D:
    """Three views: keypoints in views 0, 1, 2, 1 and centres in views 2, 0."""
    return Evidence2D(
        keypoints=torch.arange(12.0).view(4, 3),
        keypoint_view=torch.tensor([0, 1, 2, 1]),
        keypoint_joint=torch.tensor([0, 1, 2, 3]),
        centres=torch.arange(6.0).view(2, 3),
        centre_view=torch.tensor([2, 0]),
        num_views=3,
        joints="canonical15",
        **groups,
    )


def test_2d_person_groups_are_optional_checked_and_follow_a_view_subset():
    plain = _evidence()
    assert plain.keypoint_group is None and plain.centre_group is None
    assert plain.subset_views([2, 0]).keypoint_group is None
    grouped = _evidence(
        keypoint_group=torch.tensor([0, -1, 1, 0]), centre_group=torch.tensor([1, 0])
    )
    sub = grouped.subset_views([2, 0])
    # Views 2 and 0 become 0 and 1: keypoints 0 and 2, centres 0 and 1 stay, in order.
    assert sub.keypoint_view.tolist() == [1, 0] and sub.keypoint_group.tolist() == [0, 1]
    assert sub.centre_view.tolist() == [0, 1] and sub.centre_group.tolist() == [1, 0]
    with pytest.raises(ValueError, match=r"keypoint_group has shape \(3,\), expected \(4,\)"):
        _evidence(keypoint_group=torch.zeros(3, dtype=torch.long))
    with pytest.raises(ValueError, match=r"centre_group has shape \(1,\), expected \(2,\)"):
        _evidence(centre_group=torch.zeros(1, dtype=torch.long))
