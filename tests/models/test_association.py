"""Clustering candidates into people and triangulating the clusters."""

from __future__ import annotations

import torch

from mvgnn.geometry import project
from mvgnn.models.association import (
    cluster_candidates,
    symmetric_pair_scores,
    triangulate_clusters,
)
from tests.data.test_graphs import ring_rig


def test_symmetric_pair_scores_average_both_directions():
    edge_index = torch.tensor([[0, 1, 0, 2], [1, 0, 2, 0]])
    pairs, scores = symmetric_pair_scores(edge_index, torch.tensor([0.2, 0.6, 0.9, 0.9]))
    assert pairs.tolist() == [[0, 0], [1, 2]]
    torch.testing.assert_close(scores, torch.tensor([0.4, 0.9]))
    # A pair seen in one direction only keeps that score.
    pairs, scores = symmetric_pair_scores(torch.tensor([[3], [1]]), torch.tensor([0.7]))
    assert pairs.tolist() == [[1], [3]]
    torch.testing.assert_close(scores, torch.tensor([0.7]))


def test_clusters_never_hold_two_candidates_of_one_view():
    # Nodes 0, 1 in view 0; 2 in view 1; 3 in view 2. Node 1 scores high with 2, but 0 got
    # there first: 1 must stay out of the cluster {0, 2, 3}.
    view = torch.tensor([0, 0, 1, 2])
    pairs = torch.tensor([[0, 1, 2, 0], [2, 2, 3, 3]])
    scores = torch.tensor([0.95, 0.9, 0.8, 0.7])
    labels = cluster_candidates(pairs, scores, view, threshold=0.5)
    assert labels[0] == labels[2] == labels[3] and labels[1] != labels[0]
    # Below the threshold nothing joins.
    assert len(set(cluster_candidates(pairs, scores, view, 0.99).tolist())) == 4


def test_triangulate_clusters_pairs_by_midpoint_larger_by_dlt_and_rays_for_the_rest():
    rig = ring_rig(4)
    people = torch.tensor([[0.0, 0.0, 900.0], [1000.0, 500.0, 1000.0]], dtype=torch.float64)
    pixels = project(people, rig)  # [V, 2, 2]
    # Person 0 in all 4 views, person 1 in views 1 and 3 only, plus a lone candidate in view 2.
    pixel = torch.cat([pixels[:, 0], pixels[[1, 3], 1], torch.tensor([[10.0, 20.0]]).double()])
    view = torch.tensor([0, 1, 2, 3, 1, 3, 2])
    labels = torch.tensor([0, 0, 0, 0, 1, 1, 2])
    props = triangulate_clusters(pixel, view, labels, rig)
    assert props.centres.shape == (2, 3)
    torch.testing.assert_close(props.centres, people, atol=1e-6, rtol=0)
    assert props.num_views.tolist() == [4, 2]
    assert props.members.tolist() == [0, 0, 0, 0, 1, 1, -1]
    assert props.ray_origin.shape == (1, 3)
    torch.testing.assert_close(props.ray_origin[0], rig.center[2])
