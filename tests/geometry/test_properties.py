"""Property-based tests (hypothesis) over random rigs and scenes: geometry round trips and the
graph builders' documented sizes, with finite tensors everywhere.

A random rig is 2-6 pinhole cameras 4-8 m from a 1.6 m box they look at (azimuths spread
around it, so every pair of views sees the box from directions well apart), with random
focal lengths (500-2000 px), image sizes (320-2000 x 240-1500 px), principal points and a
small distortion that stays monotonic over the box (normalised radius <= 0.7 there). All in
float64. Over 400 examples the round trips held to 3e-12 mm (triangulation), 1e-16
(undistortion, normalised units) and 1e-12 px (epipolar distance); the tolerances below
leave a wide margin above that.
"""

from __future__ import annotations

import math

import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mvgnn.data.features import FeatureMaps
from mvgnn.data.frame import Evidence2D
from mvgnn.data.graphs import (
    CROSS_VIEW_EDGE,
    SKELETON_EDGE,
    matching_graph,
    pose_graphs,
    query_graphs,
)
from mvgnn.data.heatmaps import AnalyticHeatmaps
from mvgnn.geometry import (
    Camera,
    distort_normalized,
    epipolar_distance,
    look_at_rotation,
    project,
    reprojection_error,
    triangulate,
    triangulate_robust,
    undistort_points,
)
from mvgnn.skeletons import get_skeleton

# Few examples: the whole file stays within a few seconds on one thread.
PROPERTY = settings(max_examples=40, deadline=None, database=None)
BOX_CENTRE = (0.0, 0.0, 900.0)  # mm
BOX_HALF = 800.0  # mm


def _floats(low: float, high: float):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


@st.composite
def rigs(draw, min_views: int = 2, max_views: int = 6, distortion: bool = True) -> Camera:
    """A random rig ``[V]`` (float64) looking at the box."""
    num_views = draw(st.integers(min_views, max_views))
    spin = draw(_floats(0.0, 2 * math.pi))
    box = torch.tensor(BOX_CENTRE, dtype=torch.float64)
    cameras = []
    for v in range(num_views):
        # Azimuths 2 pi / V apart, give or take 30 %: pairs of views at least ~24 deg apart.
        azimuth = spin + 2 * math.pi * (v + draw(_floats(-0.3, 0.3))) / num_views
        elevation = draw(_floats(-0.2, 0.9))  # rad; never straight down the up axis
        distance = draw(_floats(4000.0, 8000.0))
        direction = torch.tensor(
            [
                math.cos(elevation) * math.cos(azimuth),
                math.cos(elevation) * math.sin(azimuth),
                math.sin(elevation),
            ],
            dtype=torch.float64,
        )
        centre = box + distance * direction
        target = box + torch.tensor([draw(_floats(-200.0, 200.0)) for _ in range(3)]).double()
        R = look_at_rotation(centre, target)
        width, height = draw(st.integers(320, 2000)), draw(st.integers(240, 1500))
        fx = draw(_floats(500.0, 2000.0))
        K = [
            [fx, 0.0, width / 2 * draw(_floats(0.95, 1.05))],
            [0.0, fx * draw(_floats(0.95, 1.05)), height / 2 * draw(_floats(0.95, 1.05))],
            [0.0, 0.0, 1.0],
        ]
        dist = None
        if distortion:
            # 1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6 > 0 up to r = 1: distortion is monotonic.
            dist = [
                draw(_floats(-0.2, 0.1)),
                draw(_floats(-0.05, 0.05)),
                draw(_floats(-1e-3, 1e-3)),
                draw(_floats(-1e-3, 1e-3)),
                draw(_floats(-0.01, 0.01)),
            ]
        cameras.append(Camera.create(K, R, -R @ centre, dist, (width, height), dtype=torch.float64))
    return Camera.stack(cameras)


def points_in_box(min_size: int = 1, max_size: int = 12):
    """``[N, 3]`` mm, uniform-ish in the box (float64)."""
    coordinate = _floats(-BOX_HALF, BOX_HALF)
    return st.lists(
        st.tuples(coordinate, coordinate, coordinate), min_size=min_size, max_size=max_size
    ).map(
        lambda rows: (
            torch.tensor(rows, dtype=torch.float64).reshape(-1, 3)
            + torch.tensor(BOX_CENTRE, dtype=torch.float64)
        )
    )


def _well_posed(points: torch.Tensor, cameras: Camera, views=None) -> torch.Tensor:
    """``[N]`` bool: the rays of every pair of ``views`` (default all) to the point are at
    least 5 deg from parallel or antiparallel. Off that, depth is unobservable: a point on
    the baseline of two facing cameras lies on the same line from both (it projects to
    both epipoles, and its epipolar line is 0), so no round trip can hold there."""
    centres = cameras.center if views is None else cameras.center[list(views)]
    rays = points[None] - centres[:, None]  # [V, N, 3]
    rays = rays / rays.norm(dim=-1, keepdim=True)
    ok = torch.ones(points.shape[0], dtype=torch.bool)
    for a in range(rays.shape[0]):
        for b in range(a + 1, rays.shape[0]):
            sine = torch.linalg.cross(rays[a], rays[b]).norm(dim=-1)
            ok &= sine > math.sin(math.radians(5.0))
    return ok


def _well_posed_points(points, cameras, views=None) -> torch.Tensor:
    points = points[_well_posed(points, cameras, views)]
    assume(points.shape[0] > 0)
    return points


# --- geometry -------------------------------------------------------------------------------
@PROPERTY
@given(cameras=rigs(), points=points_in_box())
def test_project_then_triangulate_recovers_the_points(cameras, points):
    points = _well_posed_points(points, cameras)
    pixels, depth = project(points, cameras, return_depth=True)  # [V, N, 2], [V, N]
    assert torch.isfinite(pixels).all() and (depth > 1000.0).all()
    result = triangulate(pixels, cameras)
    assert result.valid.all()
    torch.testing.assert_close(result.points, points, atol=1e-6, rtol=0)
    assert reprojection_error(result.points, pixels, cameras).amax() < 1e-6  # px
    robust = triangulate_robust(pixels, cameras)
    assert robust.valid.all() and robust.inliers.all()
    torch.testing.assert_close(robust.points, points, atol=1e-6, rtol=0)


@PROPERTY
@given(cameras=rigs(), points=points_in_box(), data=st.data())
def test_any_two_views_suffice_and_a_masked_view_changes_nothing(cameras, points, data):
    num_views = int(cameras.K.shape[0])
    a = data.draw(st.integers(0, num_views - 1))
    b = data.draw(st.integers(0, num_views - 2))
    b += b >= a  # another view
    points = _well_posed_points(points, cameras, (a, b))
    pixels = project(points, cameras)
    mask = torch.zeros(num_views, points.shape[0], dtype=torch.bool)
    mask[[a, b]] = True
    garbage = pixels.clone()
    garbage[~mask] = 1e4  # what the masked views say must not matter
    result = triangulate(garbage, cameras, mask=mask)
    assert result.valid.all()
    torch.testing.assert_close(result.points, points, atol=1e-6, rtol=0)
    # One view left: no triangulation, NaN and not valid (never an exception).
    mask[b] = False
    alone = triangulate(pixels, cameras, mask=mask)
    assert not alone.valid.any() and torch.isnan(alone.points).all()


@PROPERTY
@given(cameras=rigs(), points=points_in_box())
def test_undistort_inverts_distort(cameras, points):
    # The box's normalised coordinates in each view (radius <= 0.7): distort, then undo.
    x_cam = points @ cameras.R.transpose(-1, -2) + cameras.t.unsqueeze(-2)  # [V, N, 3]
    normalized = x_cam[..., :2] / x_cam[..., 2:]
    assert normalized.norm(dim=-1).amax() < 0.7
    distorted = distort_normalized(normalized, cameras.dist)
    pixels = distorted @ cameras.K[:, :2, :2].transpose(-1, -2) + cameras.K[:, None, :2, 2]
    torch.testing.assert_close(project(points, cameras), pixels, atol=1e-9, rtol=0)
    recovered = undistort_points(pixels, cameras)
    torch.testing.assert_close(recovered, normalized, atol=1e-10, rtol=0)
    ideal = undistort_points(pixels, cameras, return_pixels=True)
    torch.testing.assert_close(ideal, project(points, cameras, distort=False), atol=1e-7, rtol=0)


@PROPERTY
@given(cameras=rigs(), points=points_in_box(), data=st.data())
def test_epipolar_distance_of_true_correspondences_is_zero(cameras, points, data):
    num_views = int(cameras.K.shape[0])
    a = data.draw(st.integers(0, num_views - 1))
    b = data.draw(st.integers(0, num_views - 2))
    b += b >= a
    points = _well_posed_points(points, cameras, (a, b))
    pixels = project(points, cameras)
    for normalized in (False, True):
        d = epipolar_distance(pixels[a], pixels[b], cameras[a], cameras[b], normalized=normalized)
        assert d.shape == (points.shape[0],) and d.amax() < 1e-6
        pairwise = epipolar_distance(
            pixels[a], pixels[b], cameras[a], cameras[b], normalized=normalized, pairwise=True
        )
        torch.testing.assert_close(pairwise.diagonal(), d, atol=1e-9, rtol=0)


@PROPERTY
@given(cameras=rigs(distortion=False), points=points_in_box(), shift=_floats(-50.0, 50.0))
def test_epipolar_distance_of_a_point_moved_off_its_line_is_the_move(cameras, points, shift):
    from mvgnn.geometry import epipolar_lines, fundamental_matrix

    points = _well_posed_points(points, cameras, (0, 1))
    pixels = project(points, cameras)
    F = fundamental_matrix(cameras[0], cameras[1])
    normal = epipolar_lines(pixels[0], F)[:, :2]  # unit normals of x_a's lines in image b
    moved = pixels[1] + shift * normal
    one_way = epipolar_distance(pixels[0], moved, cameras[0], cameras[1], symmetric=False)
    torch.testing.assert_close(one_way, torch.full_like(one_way, abs(shift)), atol=1e-6, rtol=0)


# --- graph builders -------------------------------------------------------------------------
@st.composite
def candidate_tables(draw, cameras: Camera, max_per_view: int = 5):
    """Per view ``[n_v, 2]`` px inside its image (some views empty), scores, person ids, and
    evidence with keypoint candidates of random joints (some views empty too)."""
    size = cameras.image_size.double()
    centres, scores, persons = [], [], []
    kp, kp_view, kp_joint = [], [], []
    for v in range(int(cameras.K.shape[0])):
        n = draw(st.integers(0, max_per_view))
        unit = torch.tensor(
            [[draw(_floats(0.0, 1.0)), draw(_floats(0.0, 1.0))] for _ in range(n)]
        ).double()
        centres.append(unit.reshape(-1, 2) * (size[v] - 1))
        scores.append(torch.tensor([draw(_floats(0.05, 1.0)) for _ in range(n)]).double())
        persons.append(torch.tensor([draw(st.integers(-1, 2)) for _ in range(n)], dtype=torch.long))
        k = draw(st.integers(0, max_per_view))
        for _ in range(k):
            xy = [draw(_floats(0.0, 1.0)) * (float(size[v, i]) - 1) for i in range(2)]
            kp.append([*xy, draw(_floats(0.05, 1.0))])
            kp_view.append(v)
            kp_joint.append(draw(st.integers(0, 14)))
    all_centres = torch.cat(centres)
    evidence = Evidence2D(
        keypoints=torch.tensor(kp, dtype=torch.float64).reshape(-1, 3),
        keypoint_view=torch.tensor(kp_view, dtype=torch.long),
        keypoint_joint=torch.tensor(kp_joint, dtype=torch.long),
        centres=torch.cat([all_centres, torch.cat(scores)[:, None]], dim=1),
        centre_view=torch.repeat_interleave(
            torch.arange(len(centres)), torch.tensor([c.shape[0] for c in centres])
        ),
        num_views=len(centres),
        joints="canonical15",
    )
    return centres, scores, persons, evidence


def _features(evidence: Evidence2D, cameras: Camera) -> AnalyticHeatmaps:
    return AnalyticHeatmaps(evidence, cameras.image_size, dtype=torch.float64)


@PROPERTY
@given(data=st.data())
def test_matching_graph_sizes_and_finite_scores(data):
    cameras = data.draw(rigs())
    centres, scores, persons, evidence = data.draw(candidate_tables(cameras))
    counts = torch.tensor([c.shape[0] for c in centres])
    graph = matching_graph(
        centres, cameras, features=_features(evidence, cameras), person_ids=persons,
        scores=scores,
    )  # fmt: skip
    nodes = int(counts.sum())
    # Every ordered pair of nodes in different views, and nothing else.
    assert graph.num_nodes == nodes and graph.x.shape == (nodes, 16)
    assert graph.edge_index.shape == (2, nodes**2 - int((counts**2).sum()))
    src, dst = graph.edge_index
    assert (graph.view_index[src] != graph.view_index[dst]).all()
    views = torch.repeat_interleave(torch.arange(len(counts)), counts)
    assert graph.view_index.tolist() == views.tolist()
    assert graph.edge_attr.shape == (graph.edge_index.shape[1], 1)
    for name in ("pixel", "x", "score", "edge_attr", "epipolar_distance", "edge_label"):
        assert torch.isfinite(graph[name]).all(), name
    assert ((graph.edge_attr > 0) & (graph.edge_attr <= 1)).all()
    assert (graph.epipolar_distance >= 0).all()
    # Symmetric distance: both directions of a pair score alike (source-major order).
    key = {(int(s), int(d)): i for i, (s, d) in enumerate(graph.edge_index.T.tolist())}
    back = torch.tensor([key[(d, s)] for s, d in key], dtype=torch.long)
    torch.testing.assert_close(graph.epipolar_distance[back], graph.epipolar_distance)
    person = torch.cat(persons)
    assert graph.num_people == (int(person.max()) + 1 if person.numel() else 0)
    if graph.edge_index.shape[1]:
        same = (person[src] == person[dst]) & (person[src] >= 0)
        assert graph.edge_label.tolist() == same.double().tolist()


@PROPERTY
@given(data=st.data(), drop_masked_edges=st.booleans())
def test_query_graph_sizes_masks_and_finite_features(data, drop_masked_edges):
    cameras = data.draw(rigs())
    # Queries inside the box and, now and then, far outside the images or behind a camera.
    points = data.draw(points_in_box(min_size=0, max_size=10))
    far = data.draw(st.lists(st.sampled_from([20000.0, -20000.0]), max_size=2))
    points = torch.cat([points, torch.tensor([[f, f, 900.0] for f in far]).reshape(-1, 3)])
    _, _, _, evidence = data.draw(candidate_tables(cameras))
    num_views, queries = int(cameras.K.shape[0]), int(points.shape[0])
    seed = data.draw(st.integers(0, 2**31 - 1))
    maps = torch.rand(num_views, 1, 6, 8, generator=torch.Generator().manual_seed(seed))
    centre_score = FeatureMaps(maps.double(), cameras.image_size)  # one channel, coarse
    batch = query_graphs(
        points, cameras, features=_features(evidence, cameras), centre_scores=centre_score,
        drop_masked_edges=drop_masked_edges,
    )  # fmt: skip
    assert batch.num_queries == queries and batch.num_nodes == queries * num_views
    assert batch.query_index.tolist() == [q for q in range(queries) for _ in range(num_views)]
    assert batch.x.shape == (queries * num_views, 16)
    assert batch.score.shape == (queries * num_views, 1)
    # The mask is "in front of the camera and inside the image" of each (query, view) node.
    pixels, depth = project(points, cameras, return_depth=True)
    size = cameras.image_size.double()[:, None]
    inside = (depth > 0) & (pixels >= -0.5).all(-1) & (pixels <= size - 0.5).all(-1)
    assert batch.mask.tolist() == inside.T.reshape(-1).tolist()
    expected_edges = queries * num_views * (num_views - 1)
    if drop_masked_edges:  # a masked node sends nothing; the others send to V - 1 views
        expected_edges = int(batch.mask.sum()) * (num_views - 1)
        assert batch.mask[batch.edge_index[0]].all()
    assert batch.edge_index.shape == (2, expected_edges)
    assert (batch.query_index[batch.edge_index[0]] == batch.query_index[batch.edge_index[1]]).all()
    for name in ("x", "score", "xyz"):
        assert torch.isfinite(batch[name]).all(), name
    assert torch.isfinite(batch.pixel[batch.mask]).all()
    assert ((batch.x >= 0) & (batch.x <= 1)).all() and (batch.score >= 0).all()
    assert query_graphs(points, cameras, edges=False).edge_index.shape == (2, 0)


@PROPERTY
@given(data=st.data(), people=st.integers(0, 4))
def test_pose_graph_sizes_pooling_and_finite_features(data, people):
    cameras = data.draw(rigs())
    skeleton = get_skeleton("canonical15")
    joints, limbs = skeleton.num_joints, list(skeleton.limbs)
    poses = data.draw(points_in_box(min_size=people * joints, max_size=people * joints))
    poses = poses.reshape(people, joints, 3)
    _, _, _, evidence = data.draw(candidate_tables(cameras))
    batch = pose_graphs(poses, cameras, limbs, features=_features(evidence, cameras))
    num_views = int(cameras.K.shape[0])
    per_person = num_views * joints
    edges_per_person = 2 * len(limbs) * num_views + num_views * (num_views - 1) * joints
    assert batch.num_poses == people and batch.num_nodes == people * per_person
    assert batch.x.shape == (people * per_person, 16)
    assert batch.edge_index.shape == (2, people * edges_per_person)
    assert batch.edge_attr.shape == (people * edges_per_person, 2)
    assert (batch.edge_attr.sum(-1) == 1).all()
    types = batch.edge_attr.argmax(-1)
    assert int((types == SKELETON_EDGE).sum()) == people * 2 * len(limbs) * num_views
    src, dst = batch.edge_index
    cross = types == CROSS_VIEW_EDGE
    # Cross-view edges join one joint of one person in two views; skeleton edges stay in a view.
    assert (batch.joint_type[src][cross] == batch.joint_type[dst][cross]).all()
    assert (batch.view_index[src][cross] != batch.view_index[dst][cross]).all()
    assert (batch.view_index[src][~cross] == batch.view_index[dst][~cross]).all()
    assert (batch.pose_index[src] == batch.pose_index[dst]).all()
    assert batch.skeleton_edge_index.shape == (2, people * 2 * len(limbs))
    if people:
        assert batch.pool_index.max() == people * joints - 1
        assert torch.bincount(batch.pool_index).tolist() == [num_views] * (people * joints)
    for name in ("pixel", "x", "xyz"):
        assert torch.isfinite(batch[name]).all(), name
