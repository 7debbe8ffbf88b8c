"""MMG's proposals feed CRG's search directly (the chain of Table 3)."""

from __future__ import annotations

import torch

from mvgnn.models.crg import CRGModule
from mvgnn.models.mmg import MMGModule
from tests.models.test_mmg import _frames


def test_crg_refines_mmg_proposals_in_both_search_modes():
    frame = _frames("shelf", 1, seed=7)[0]
    proposals = MMGModule(matcher="ground_truth").localise(frame)
    for mode in ("paper", "official"):
        search = {"mode": mode, "score_threshold": 0.0}
        crg = CRGModule(net={"hidden_channels": 8}, search=search).eval()
        result = crg.refine(frame, proposals)
        assert result.centres.shape[1] == 3 and result.scores.shape == result.centres.shape[:1]
        assert result.queries > 0 and torch.isfinite(result.centres).all()
    # The official mode also queries along the unmatched candidates' rays.
    paper = CRGModule(net={"hidden_channels": 8}, search={"mode": "official"}).eval()
    with_rays = paper.refine(frame, proposals).queries
    without = paper.refine(frame, proposals.centres).queries
    assert proposals.ray_origin.shape[0] > 0  # the frame has unmatched (false) candidates
    assert with_rays > without


def test_crg_trained_on_shelf_runs_unchanged_on_campus():
    torch.manual_seed(0)
    shelf = _frames("shelf", 3, seed=11)
    crg = CRGModule(net={"hidden_channels": 16}, queries_per_frame=64)
    optimizer = torch.optim.Adam(crg.parameters(), lr=3e-3)
    for _ in range(20):
        loss, _ = crg.loss(crg.training_batch(shelf))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    crg.eval()
    campus = _frames("campus", 1, seed=12)[0]
    assert campus.num_views == 3 != shelf[0].num_views
    result = crg.refine(campus, MMGModule(matcher="ground_truth").localise(campus))
    assert result.queries > 0 and torch.isfinite(result.scores).all()
    assert ((result.scores >= 0) & (result.scores <= 1)).all()
