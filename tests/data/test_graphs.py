"""The MMG/CRG/PRG graph builders and their batching."""

from __future__ import annotations

import math

import pytest
import torch
from torch_geometric.data import Batch, Data
from torch_geometric.utils import scatter

from mvgnn.data.features import FeatureMaps
from mvgnn.data.graphs import (
    CROSS_VIEW_EDGE,
    SKELETON_EDGE,
    MultiViewGraph,
    PoseGraphs,
    QueryGraphs,
    matching_graph,
    pose_graphs,
    query_graphs,
)
from mvgnn.geometry import Camera, look_at_rotation, project


def ring_rig(num_views: int, radius: float = 4000.0, dtype=torch.float64) -> Camera:
    """``num_views`` cameras on a ring 2 m up, looking at (0, 0, 0.9 m), 1000 x 800 px."""
    cams = []
    for i in range(num_views):
        angle = 2 * math.pi * i / num_views + 0.3
        centre = torch.tensor(
            [radius * math.cos(angle), radius * math.sin(angle), 2000.0], dtype=torch.float64
        )
        R = look_at_rotation(centre, torch.tensor([0.0, 0.0, 900.0], dtype=torch.float64))
        K = [[1000.0, 0.0, 500.0], [0.0, 1000.0, 400.0], [0.0, 0.0, 1.0]]
        cams.append(Camera.create(K, R, -R @ centre, image_size=(1000, 800), dtype=dtype))
    return Camera.stack(cams)


def _scene_candidates(rig: Camera, centres3d: torch.Tensor, drop_view: int | None = None):
    """Per view: the projected centres of every person (+ one false positive in view 0)."""
    pixels = project(centres3d, rig)  # [V, P, 2]
    cand, ids = [], []
    for v in range(pixels.shape[0]):
        if v == drop_view:
            cand.append(torch.empty(0, 2, dtype=rig.dtype))
            ids.append(torch.empty(0, dtype=torch.long))
            continue
        c, i = pixels[v], torch.arange(centres3d.shape[0])
        if v == 0:
            c = torch.cat([c, torch.tensor([[50.0, 60.0]], dtype=rig.dtype)])
            i = torch.cat([i, torch.tensor([-1])])
        cand.append(c)
        ids.append(i)
    return cand, ids


# --- features -------------------------------------------------------------------------------
def test_feature_maps_sample_pixel_centres_and_coarser_maps():
    maps = torch.arange(2 * 3 * 8 * 10, dtype=torch.float64).reshape(2, 3, 8, 10)
    source = FeatureMaps(maps, (10, 8))
    pixels = torch.tensor([[[0.0, 0.0], [9.0, 7.0]], [[3.0, 2.0], [4.5, 2.0]]], dtype=torch.float64)
    out = source.sample(pixels)
    assert out.shape == (2, 2, 3)
    torch.testing.assert_close(out[0, 0], maps[0, :, 0, 0])
    torch.testing.assert_close(out[0, 1], maps[0, :, 7, 9])
    torch.testing.assert_close(out[1, 0], maps[1, :, 2, 3])
    torch.testing.assert_close(out[1, 1], 0.5 * (maps[1, :, 2, 4] + maps[1, :, 2, 5]))
    # A map at half resolution: image pixel (2u + 0.5) is the centre of map column u.
    half = FeatureMaps(maps, (20, 16))
    got = half.sample(torch.tensor([[[2 * 3 + 0.5, 2 * 2 + 0.5]]] * 2, dtype=torch.float64))
    torch.testing.assert_close(got[:, 0], maps[:, :, 2, 3])
    # Far outside: zeros.
    assert half.sample(torch.full((2, 1, 2), -100.0, dtype=torch.float64)).abs().max() == 0
    with pytest.raises(ValueError, match="expected \\[2, N, 2\\]"):
        source.sample(torch.zeros(3, 1, 2))


# --- MMG ------------------------------------------------------------------------------------
def test_matching_graph_edges_labels_and_scores_on_a_hand_built_scene():
    rig = ring_rig(3)
    people = torch.tensor([[0.0, 0.0, 900.0], [1200.0, -600.0, 900.0]], dtype=torch.float64)
    cand, ids = _scene_candidates(rig, people)
    counts = [len(c) for c in cand]  # 3, 2, 2
    graph = matching_graph(cand, rig, person_ids=ids, scores=[torch.ones(n) for n in counts])
    num_edges = 2 * sum(counts[a] * counts[b] for a in range(3) for b in range(a + 1, 3))
    assert graph.num_nodes == 7 and graph.edge_index.shape == (2, num_edges)
    src, dst = graph.edge_index
    assert (graph.view_index[src] != graph.view_index[dst]).all()
    # Each ordered pair once.
    assert len({(int(a), int(b)) for a, b in graph.edge_index.T}) == num_edges
    # Labels: same real person across views; the false positive matches nobody.
    person = graph.person_index
    expected = (person[src] == person[dst]) & (person[src] >= 0)
    assert torch.equal(graph.edge_label.bool(), expected)
    assert int(graph.edge_label.sum()) == 2 * 2 * 3  # 2 people x 3 view pairs x 2 directions
    # True matches lie on each other's epipolar lines: score exp(-10 * ~0) = 1.
    true_scores = graph.edge_attr[graph.edge_label.bool(), 0]
    torch.testing.assert_close(true_scores, torch.ones_like(true_scores))
    assert graph.edge_attr[~graph.edge_label.bool()].max() < 0.999
    # Symmetric distance: both directions of an edge share it.
    d = {
        (int(a), int(b)): float(x) for (a, b), x in zip(graph.edge_index.T, graph.epipolar_distance)
    }
    assert all(math.isclose(d[(a, b)], d[(b, a)], rel_tol=1e-9, abs_tol=1e-12) for a, b in d)
    assert graph.num_people == 2 and graph.has_person.sum() == 6


def test_matching_graph_one_way_distances_differ_by_direction():
    rig = ring_rig(3)
    people = torch.tensor([[0.0, 0.0, 900.0], [1200.0, -600.0, 900.0]], dtype=torch.float64)
    cand, ids = _scene_candidates(rig, people)
    graph = matching_graph(cand, rig, person_ids=ids, symmetric=False)
    d = {
        (int(a), int(b)): float(x) for (a, b), x in zip(graph.edge_index.T, graph.epipolar_distance)
    }
    assert any(
        not math.isclose(d[(a, b)], d[(b, a)], rel_tol=1e-6) for a, b in d if d[(a, b)] > 1e-3
    )
    sym = matching_graph(cand, rig, person_ids=ids)
    # The symmetric distance is the mean of the two one-way ones.
    for (a, b), value in zip(sym.edge_index.T.tolist(), sym.epipolar_distance.tolist()):
        assert math.isclose(value, 0.5 * (d[(a, b)] + d[(b, a)]), rel_tol=1e-9, abs_tol=1e-12)


def test_matching_graph_view_without_candidates_and_features():
    rig = ring_rig(4)
    people = torch.tensor([[0.0, 0.0, 900.0], [800.0, 500.0, 900.0]], dtype=torch.float64)
    cand, ids = _scene_candidates(rig, people, drop_view=2)
    maps = torch.randn(4, 5, 80, 100, dtype=torch.float64)
    features = FeatureMaps(maps, (1000, 800))
    graph = matching_graph(cand, rig, features=features, person_ids=ids)
    assert not (graph.view_index == 2).any()
    assert graph.x.shape == (graph.num_nodes, 5)
    for n in range(graph.num_nodes):
        v = int(graph.view_index[n])
        expected = features.sample(graph.pixel[n].expand(4, 1, 2))[v, 0]
        torch.testing.assert_close(graph.x[n], expected)
    # No candidates at all: an empty but valid graph.
    empty = matching_graph([torch.empty(0, 2)] * 4, rig, person_ids=[torch.empty(0)] * 4)
    assert empty.num_nodes == 0 and empty.edge_index.shape == (2, 0) and empty.num_people == 0


def test_matching_graphs_batch_and_unbatch_with_different_view_and_people_counts():
    graphs = []
    for num_views, num_people in [(3, 2), (5, 4), (2, 1)]:
        rig = ring_rig(num_views)
        people = torch.stack(
            [torch.tensor([700.0 * k - 1000.0, 300.0 * (k % 2), 900.0]) for k in range(num_people)]
        ).double()
        cand, ids = _scene_candidates(rig, people)
        graphs.append(matching_graph(cand, rig, person_ids=ids))
    batch = Batch.from_data_list(graphs)
    assert batch.cam_K.shape[0] == 3 + 5 + 2
    # view_index addresses the concatenated cameras: each node finds its own camera.
    cams = batch.cameras()
    reproj_ok = []
    for g, offset_v, offset_p in zip(graphs, [0, 3, 8], [0, 2, 6]):
        nodes = slice(int(batch.ptr[len(reproj_ok)]), int(batch.ptr[len(reproj_ok) + 1]))
        torch.testing.assert_close(batch.view_index[nodes], g.view_index + offset_v)
        torch.testing.assert_close(cams.K[batch.view_index[nodes]], g.cam_K[g.view_index])
        has = batch.has_person[nodes]
        torch.testing.assert_close(
            batch.person_index[nodes][has], g.person_index[g.has_person] + offset_p
        )
        reproj_ok.append(True)
    # People are distinct across graphs after batching.
    people_per_graph = [
        set(batch.person_index[batch.batch == i][batch.has_person[batch.batch == i]].tolist())
        for i in range(3)
    ]
    assert not (people_per_graph[0] & people_per_graph[1]) and not (
        people_per_graph[1] & people_per_graph[2]
    )
    for original, again in zip(graphs, batch.to_data_list()):
        for key in ("view_index", "person_index", "edge_index", "edge_label", "cam_R"):
            torch.testing.assert_close(again[key], original[key])


# --- CRG ------------------------------------------------------------------------------------
def _query_graphs_by_list(points, rig):
    """The slow reference: one Data per query, collated by PyG."""
    pixel, depth = project(points, rig, return_depth=True)
    size = rig.image_size.to(pixel.dtype)
    data = []
    for q in range(points.shape[0]):
        mask = (
            (depth[:, q] > 0) & (pixel[:, q] >= -0.5).all(-1) & (pixel[:, q] <= size - 0.5).all(-1)
        )
        edges = [
            (a, b)
            for a in range(rig.K.shape[0])
            for b in range(rig.K.shape[0])
            if a != b and mask[a]
        ]
        edge_index = torch.tensor(edges, dtype=torch.long).reshape(-1, 2).T
        data.append(
            Data(pixel=pixel[:, q], mask=mask, edge_index=edge_index, num_nodes=rig.K.shape[0])
        )
    return Batch.from_data_list(data)


def test_query_graphs_match_the_collated_reference_and_mask_outside_points():
    rig = ring_rig(5)
    gen = torch.Generator().manual_seed(0)
    points = torch.rand(40, 3, generator=gen, dtype=torch.float64) * torch.tensor(
        [8000.0, 8000.0, 2000.0]
    ) - torch.tensor([4000.0, 4000.0, 0.0])
    points[0] = torch.tensor([0.0, 0.0, 900.0])  # seen by all
    points[1] = torch.tensor([0.0, 0.0, 50_000.0])  # far above: outside every image
    batch = query_graphs(points, rig)
    reference = _query_graphs_by_list(points, rig)
    assert batch.num_queries == 40 and batch.num_nodes == 200
    torch.testing.assert_close(batch.edge_index, reference.edge_index)
    torch.testing.assert_close(batch.mask, reference.mask)
    torch.testing.assert_close(batch.pixel, reference.pixel)
    torch.testing.assert_close(batch.query_index, reference.batch)
    assert batch.mask[:5].all() and not batch.mask[5:10].any()
    q_of = batch.query_index
    assert not (q_of[batch.edge_index[0]] != q_of[batch.edge_index[1]]).any()
    # One query's graph alone is the reference's example.
    for q in (0, 1, 17):
        mine, theirs = batch.query(q), reference.get_example(q)
        for key in ("edge_index", "mask", "pixel"):
            torch.testing.assert_close(mine[key], theirs[key])
    # Two frames' query graphs batch by PyG's collate and come apart again.
    other = query_graphs(points[:7], rig)
    both = Batch.from_data_list([batch, other])
    assert both.num_graphs == 2 and both.num_queries.tolist() == [40, 7]
    torch.testing.assert_close(both.query_index[200:], other.query_index + 40)
    torch.testing.assert_close(
        both.edge_index[:, batch.edge_index.shape[1] :], other.edge_index + 200
    )
    again = both.to_data_list()
    for original, back in zip([batch, other], again, strict=True):
        assert isinstance(back, QueryGraphs)
        for key in ("edge_index", "query_index", "view_index", "mask"):
            torch.testing.assert_close(back[key], original[key])
    # Keeping masked edges gives the complete graph per query.
    full = query_graphs(points, rig, drop_masked_edges=False)
    assert full.edge_index.shape[1] == 40 * 5 * 4


def test_query_graph_features_xyz_and_scores():
    rig = ring_rig(3)
    points = torch.tensor([[0.0, 0.0, 900.0], [1000.0, 2000.0, 1000.0]], dtype=torch.float64)
    maps = torch.randn(3, 4, 40, 50, dtype=torch.float64)
    features = FeatureMaps(maps, (1000, 800))
    scores = FeatureMaps(torch.rand(3, 1, 40, 50, dtype=torch.float64), (1000, 800))
    batch = query_graphs(
        points,
        rig,
        features=features,
        centre_scores=scores,
        space_center=(0.0, 0.0, 1000.0),
        space_size=(8000.0, 8000.0, 2000.0),
    )
    sampled = features.sample(project(points, rig))  # [V, Q, C]
    torch.testing.assert_close(batch.x.view(2, 3, 4), sampled.transpose(0, 1))
    assert batch.score.shape == (6, 1)
    torch.testing.assert_close(batch.xyz[3], torch.tensor([0.25, 0.5, 0.0], dtype=torch.float64))
    torch.testing.assert_close(batch.view_index, torch.tensor([0, 1, 2, 0, 1, 2]))


# --- PRG ------------------------------------------------------------------------------------
LIMBS = [(0, 1), (1, 2), (1, 3), (3, 4)]


def test_pose_graph_edges_types_and_pooling():
    rig = ring_rig(4)
    gen = torch.Generator().manual_seed(1)
    poses = torch.randn(3, 5, 3, generator=gen, dtype=torch.float64) * 200 + torch.tensor(
        [0.0, 0.0, 1000.0]
    )
    batch = pose_graphs(poses, rig, LIMBS)
    V, J, P = 4, 5, 3
    assert batch.num_poses == P and batch.num_nodes == P * V * J
    per_graph = 2 * len(LIMBS) * V + V * (V - 1) * J
    assert batch.edge_index.shape == (2, P * per_graph)
    src, dst = batch.edge_index
    types = batch.edge_attr.argmax(1)
    skel, cross = types == SKELETON_EDGE, types == CROSS_VIEW_EDGE
    # Skeleton edges stay in one view, between joints of a limb; cross-view edges join one joint.
    assert (batch.view_index[src[skel]] == batch.view_index[dst[skel]]).all()
    limb_set = {(a, b) for a, b in LIMBS} | {(b, a) for a, b in LIMBS}
    pairs = zip(batch.joint_type[src[skel]].tolist(), batch.joint_type[dst[skel]].tolist())
    assert all(p in limb_set for p in pairs)
    assert (batch.joint_type[src[cross]] == batch.joint_type[dst[cross]]).all()
    assert (batch.view_index[src[cross]] != batch.view_index[dst[cross]]).all()
    assert (batch.pose_index[src] == batch.pose_index[dst]).all()
    # Pixels are the projections of the initial joints.
    node = 1 * V * J + 2 * J + 3  # person 1, view 2, joint 3
    torch.testing.assert_close(batch.pixel[node], project(poses[1, 3][None], rig[2])[0])
    # Max-pool over views coarsens to P*J joint nodes; skeleton edges index them.
    pooled = scatter(batch.xyz, batch.pool_index, dim=0, reduce="max")
    assert pooled.shape == (P * J, 3)
    torch.testing.assert_close(pooled.view(P, J, 3), poses / torch.tensor([4000.0, 4000.0, 1000.0]))
    assert batch.skeleton_edge_index.shape == (2, P * 2 * len(LIMBS))
    assert int(batch.skeleton_edge_index.max()) == P * J - 1


def test_pose_graphs_batch_and_unbatch_keep_pooling_indices():
    rig = ring_rig(3)
    poses = torch.randn(4, 5, 3, dtype=torch.float64) * 200 + torch.tensor([0.0, 0.0, 1000.0])
    graphs = pose_graphs(poses, rig, LIMBS)
    one = graphs.pose(2)
    assert isinstance(one, MultiViewGraph) and one.num_nodes == 3 * 5
    assert one.pool_index.tolist() == list(range(5)) * 3
    alone = pose_graphs(poses[2:3], rig, LIMBS)
    for key in ("edge_index", "pool_index", "skeleton_edge_index", "edge_attr", "pixel", "mask"):
        torch.testing.assert_close(one[key], alone[key])
    # Two frames batch by PyG's collate: every index shifts by what it addresses.
    other = pose_graphs(poses[:2], rig, LIMBS)
    both = Batch.from_data_list([graphs, other])
    assert both.num_poses.tolist() == [4, 2] and both.num_pooled.tolist() == [20, 10]
    torch.testing.assert_close(both.pool_index[graphs.num_nodes :], other.pool_index + 20)
    torch.testing.assert_close(both.pose_index[graphs.num_nodes :], other.pose_index + 4)
    width = graphs.skeleton_edge_index.shape[1]
    torch.testing.assert_close(both.skeleton_edge_index[:, width:], other.skeleton_edge_index + 20)
    for original, back in zip([graphs, other], both.to_data_list(), strict=True):
        assert isinstance(back, PoseGraphs)
        for key in ("edge_index", "pool_index", "skeleton_edge_index", "pose_index"):
            torch.testing.assert_close(back[key], original[key])


def test_pose_graph_rejects_bad_limbs():
    with pytest.raises(ValueError, match="limb index"):
        pose_graphs(torch.zeros(1, 3, 3), ring_rig(2), [(0, 3)])


def test_query_graphs_without_edges_and_without_queries():
    from mvgnn.data.graphs import query_graphs
    from mvgnn.data.readers import load_shipped_rig

    rig = load_shipped_rig("shelf")
    points = torch.tensor([[0.0, 0.0, 1000.0], [500.0, -300.0, 900.0]])
    full = query_graphs(points, rig.cameras)
    bare = query_graphs(points, rig.cameras, edges=False)
    assert bare.edge_index.shape == (2, 0) and bare.query(1).edge_index.shape == (2, 0)
    for key in ("pixel", "mask", "xyz", "view_index", "query_index"):
        assert torch.equal(full[key], bare[key])
    for edges in (True, False):
        empty = query_graphs(torch.zeros(0, 3), rig.cameras, edges=edges)
        assert empty.num_queries == 0 and empty.edge_index.shape == (2, 0)
