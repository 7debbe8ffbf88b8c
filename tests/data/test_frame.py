"""The frame record's helpers."""

from __future__ import annotations

import torch

from mvgnn.data.frame import ranks_in_groups


def test_ranks_in_groups_count_rows_in_order_within_each_group():
    group = torch.tensor([2, 0, 2, 2, 0, 3])
    rank, counts = ranks_in_groups(group, 5)
    assert rank.tolist() == [0, 0, 1, 2, 1, 0]
    assert counts.tolist() == [2, 0, 3, 1, 0]
    rank, counts = ranks_in_groups(torch.zeros(0, dtype=torch.long), 3)
    assert rank.numel() == 0 and counts.tolist() == [0, 0, 0]
