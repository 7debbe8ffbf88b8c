"""The multi-view graphs of MMG, CRG and PRG as PyG data, built with plain torch.

* :func:`matching_graph` (MMG): a node per 2D centre candidate per view, a directed edge for
  each pair of candidates in different views with the epipolar score as ``edge_attr``.
* :func:`query_graphs` (CRG): for each 3D query point, a complete graph over the views; all
  queries of a frame come out as **one** :class:`QueryGraphs` (their disjoint union), built
  from batched tensors (a ``Data`` per query and ``Batch.from_data_list`` cost ~500x more
  per frame).
* :func:`pose_graphs` (PRG): a node per (joint, view) at the projection of an initial pose,
  single-view skeleton edges and cross-view same-joint edges, and the pooling index that
  coarsens it to a joints-only skeleton graph; all people of a frame as one
  :class:`PoseGraphs`.

One batching path: the graphs of several frames batch with PyG's collate
(``Batch.from_data_list``), each data class saying by ``__inc__`` how its index fields
shift. PyG offsets a field whose name contains ``index`` by the graph's ``num_nodes``;
:class:`MultiViewGraph` offsets ``view_index`` by the number of views, ``person_index`` by the
number of people and ``pool_index``/``skeleton_edge_index`` by the number of pooled (joint)
nodes instead; :class:`QueryGraphs` offsets ``query_index`` by its queries and
:class:`PoseGraphs` ``pose_index`` by its poses. Cameras travel with the graph (``cam_*``
fields, concatenated over graphs, addressed by ``view_index``) so per-edge geometry can be
computed after batching.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import torch
from torch import Tensor
from torch_geometric.data import Data

from mvgnn.data.features import FeatureSource
from mvgnn.geometry import (
    Camera,
    epipolar_distance_from_matrix,
    essential_matrix,
    in_image,
    project,
    undistort_points,
)

__all__ = [
    "MultiViewGraph",
    "PoseGraphs",
    "QueryGraphs",
    "camera_fields",
    "count",
    "matching_graph",
    "per_view",
    "pose_graphs",
    "query_graphs",
]

# PRG edge types (one-hot in edge_attr).
SKELETON_EDGE, CROSS_VIEW_EDGE = 0, 1


def camera_fields(cameras: Camera) -> dict[str, Tensor]:
    """The ``cam_*`` fields a graph carries for a rig camera ``[V]``."""
    return {
        "cam_K": cameras.K,
        "cam_R": cameras.R,
        "cam_t": cameras.t,
        "cam_dist": cameras.dist,
        "cam_image_size": cameras.image_size,
    }


class MultiViewGraph(Data):
    """A PyG ``Data`` whose view, person and pooling indices survive batching.

    Fields (all optional but ``edge_index``; ``N`` nodes, ``E`` edges, ``V`` views):

    * ``view_index [N]``: the view of each node, into the ``cam_*`` fields ``[V, ...]``;
      offset by ``num_views`` when batched.
    * ``person_index [N]``: ground-truth person of each node, ``-1`` for none; offset by
      ``num_people`` when batched, so read it only where ``has_person [N]`` is true.
    * ``pool_index [N]``: the pooled node (joint) of each node; offset by ``num_pooled``.
    * ``skeleton_edge_index [2, E_s]``: edges between pooled nodes; offset by ``num_pooled``.
    * ``cam_K [V, 3, 3]``, ``cam_R``, ``cam_t [V, 3]``, ``cam_dist [V, 5]``,
      ``cam_image_size [V, 2]``: the rig, concatenated over graphs by batching.
    """

    def __inc__(self, key: str, value, *args, **kwargs):
        if key == "view_index":
            # Graphs that carry no cameras (CRG/PRG examples) index one shared rig.
            return self.num_views
        if key == "person_index":
            return int(self.num_people) if "num_people" in self else 0
        if key in ("pool_index", "skeleton_edge_index"):
            return int(self.num_pooled)
        return super().__inc__(key, value, *args, **kwargs)

    def __cat_dim__(self, key: str, value, *args, **kwargs):
        if key == "skeleton_edge_index":
            return -1
        return super().__cat_dim__(key, value, *args, **kwargs)

    @property
    def num_views(self) -> int:
        return int(self.cam_K.shape[0]) if "cam_K" in self else 0

    def cameras(self) -> Camera:
        """The graph's cameras as one batched :class:`Camera` ``[V]`` (all views of a batch)."""
        return Camera(self.cam_K, self.cam_R, self.cam_t, self.cam_dist, self.cam_image_size)


def count(value) -> int:
    """The total of a count field: an ``int`` on one graph, a tensor ``[B]`` once batched."""
    return int(torch.as_tensor(value).sum())


class QueryGraphs(MultiViewGraph):
    """CRG's query graphs of one frame, as one PyG ``Data``: the disjoint union of ``Q``
    complete graphs over the ``V`` views (node ``q * V + v`` is query ``q`` in view ``v``).

    Fields beyond :class:`MultiViewGraph`'s: ``query_index [N]``, the query of each node
    (offset by ``num_queries`` when batched); ``num_queries`` (``Q``); ``views_per_query``
    (``V``). Frames batch with ``Batch.from_data_list``; ``num_queries`` and
    ``views_per_query`` then hold one value per frame (:func:`count` totals them).
    """

    def __inc__(self, key: str, value, *args, **kwargs):
        if key == "query_index":
            return int(self.num_queries)
        return super().__inc__(key, value, *args, **kwargs)

    def query(self, q: int) -> MultiViewGraph:
        """Query ``q``'s own graph (its ``V`` nodes, its edges renumbered from 0)."""
        return MultiViewGraph(**self.subgraph(self.query_index == q).to_dict())


class PoseGraphs(MultiViewGraph):
    """PRG's pose graphs of one frame, as one PyG ``Data``: the disjoint union of the ``P``
    people's graphs (node ``p * V J + v * J + j``: joint ``j`` of person ``p`` in view ``v``).

    Fields beyond :class:`MultiViewGraph`'s: ``pose_index [N]``, the person of each node
    (offset by ``num_poses`` when batched); ``num_poses`` (``P``); ``num_pooled``
    (``P J``, the joint nodes ``pool_index`` and ``skeleton_edge_index`` address).
    """

    def __inc__(self, key: str, value, *args, **kwargs):
        if key == "pose_index":
            return int(self.num_poses)
        return super().__inc__(key, value, *args, **kwargs)

    def pose(self, p: int) -> MultiViewGraph:
        """Person ``p``'s own graph, its node, joint and skeleton indices from 0."""
        nodes = self.pose_index == p
        num_joints = int(self.num_pooled) // max(int(self.num_poses), 1)
        fields = self.subgraph(nodes).to_dict()
        fields["pool_index"] = self.pool_index[nodes] - p * num_joints
        edges = self.skeleton_edge_index
        own = (edges[0] >= p * num_joints) & (edges[0] < (p + 1) * num_joints)
        fields["skeleton_edge_index"] = edges[:, own] - p * num_joints
        fields.update(num_pooled=num_joints, num_poses=1)
        fields.pop("pose_index")
        return MultiViewGraph(**fields)


def _check_rig(cameras: Camera, func: str) -> int:
    if cameras.K.dim() != 3:
        raise ValueError(
            f"{func}: cameras must be a rig camera [V], got batch {tuple(cameras.batch_shape)}"
        )
    return int(cameras.K.shape[0])


# --- MMG ------------------------------------------------------------------------------------
def matching_graph(
    centres: Sequence[Tensor],
    cameras: Camera,
    *,
    features: FeatureSource | None = None,
    person_ids: Sequence[Tensor] | None = None,
    scores: Sequence[Tensor] | None = None,
    m: float = 10.0,
    symmetric: bool = True,
) -> MultiViewGraph:
    """The multi-view matching graph of one frame (MMG).

    Args:
        centres: per view ``v``, its 2D centre candidates ``[n_v, 2]`` (px); a view may have
            none (``[0, 2]``).
        cameras: the rig ``[V]``.
        features: if given, ``x [N, C]`` = the features sampled at the candidates.
        person_ids: per view, the ground-truth person of each candidate ``[n_v]`` (``-1`` for
            a false positive); gives ``person_index``, ``has_person`` and ``edge_label``.
        scores: per view, the candidates' detection scores ``[n_v]`` -> ``score [N]``.
        m: the score sharpness in ``s_corr = exp(-m d)``.
        symmetric: ``d`` = the mean of the two point-to-epipolar-line distances (the paper's
            symmetric distance; both directions of an edge get the same score). ``False``:
            the official code's one-way distance, measured in the target's image (edge
            ``u -> w`` scores the distance of ``w`` to the epipolar line of ``u``).

    ``d`` is measured in undistorted **normalised** image coordinates (``K^-1`` applied,
    units of focal length), as in the official code: with ``m = 10`` a score of ``1/e``
    is ~0.1 focal lengths (~100 px at f = 1000 px), while in pixels the score would vanish.

    Returns:
        :class:`MultiViewGraph` with ``pixel [N, 2]``, ``view_index [N]``,
        ``edge_index [2, E]`` (source -> target, every ordered pair of nodes in different
        views), ``edge_attr [E, 1]`` = ``s_corr``, ``epipolar_distance [E]``, the camera
        fields and, as available, ``x``, ``score``, ``person_index``, ``has_person``,
        ``edge_label [E]`` (1.0 when both ends are the same real person), ``num_people``.
    """
    num_views = _check_rig(cameras, "matching_graph")
    if len(centres) != num_views:
        raise ValueError(f"matching_graph: {len(centres)} candidate lists for {num_views} views")
    counts = torch.tensor([int(c.shape[0]) for c in centres])
    pixel = torch.cat([torch.as_tensor(c, dtype=cameras.dtype).reshape(-1, 2) for c in centres])
    view_index = torch.repeat_interleave(torch.arange(num_views), counts)
    num_nodes = int(pixel.shape[0])

    # Every ordered pair of nodes in different views, source-major.
    src, dst = torch.meshgrid(torch.arange(num_nodes), torch.arange(num_nodes), indexing="ij")
    keep = view_index[src] != view_index[dst]
    edge_index = torch.stack([src[keep], dst[keep]])
    # Undistort each view once, then score all edges with the essential matrix of their pair.
    normalized = per_view(
        pixel, view_index, counts, num_views, lambda p: undistort_points(p, cameras)
    )
    essential = essential_matrix(cameras[:, None], cameras[None, :])  # [V, V, 3, 3]
    s, d = edge_index
    distance = epipolar_distance_from_matrix(
        normalized[s, None],
        normalized[d, None],
        essential[view_index[s], view_index[d]],
        symmetric=symmetric,
    )[:, 0]

    graph = MultiViewGraph(
        pixel=pixel,
        view_index=view_index,
        edge_index=edge_index,
        edge_attr=torch.exp(-m * distance).unsqueeze(-1),
        epipolar_distance=distance,
        num_nodes=num_nodes,
        **camera_fields(cameras),
    )
    if features is not None:
        graph.x = per_view(pixel, view_index, counts, num_views, features.sample)
    if scores is not None:
        graph.score = torch.cat(
            [torch.as_tensor(s, dtype=cameras.dtype).reshape(-1) for s in scores]
        )
    if person_ids is not None:
        person = torch.cat([torch.as_tensor(p, dtype=torch.long).reshape(-1) for p in person_ids])
        if person.shape[0] != pixel.shape[0]:
            raise ValueError("matching_graph: person_ids do not match the candidate counts")
        graph.person_index = person
        graph.has_person = person >= 0
        graph.num_people = int(person.max()) + 1 if person.numel() else 0
        src, dst = edge_index
        graph.edge_label = ((person[src] == person[dst]) & (person[src] >= 0)).to(cameras.dtype)
    return graph


def per_view(pixel: Tensor, view_index: Tensor, counts: Tensor, num_views: int, fn) -> Tensor:
    """Apply a per-view batched ``fn([V, n, 2]) -> [V, n, C]`` (e.g. a feature source's
    ``sample``) to ragged per-view pixels ``[N, 2]`` (``counts [V]`` of them per view, in view
    order; padded to the longest view), returning ``[N, C]`` in node order."""
    longest = int(counts.max()) if counts.numel() else 0
    padded = pixel.new_zeros(num_views, max(longest, 1), 2)
    slot = torch.arange(pixel.shape[0]) - (torch.cumsum(counts, 0) - counts)[view_index]
    padded[view_index, slot] = pixel
    return fn(padded)[view_index, slot]


# --- CRG ------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=32)
def _complete_graph_edges(num_views: int) -> Tensor:
    """Directed edges of the complete graph on ``V`` nodes, no self loops: ``[2, V(V-1)]``.

    Cached (every CRG call of a rig needs the same one); callers must not modify it."""
    src, dst = torch.meshgrid(torch.arange(num_views), torch.arange(num_views), indexing="ij")
    keep = src != dst
    return torch.stack([src[keep], dst[keep]])


def query_graphs(
    points: Tensor,
    cameras: Camera,
    *,
    features: FeatureSource | None = None,
    centre_scores: FeatureSource | None = None,
    space_center: Tensor | Sequence[float] = (0.0, 0.0, 0.0),
    space_size: Tensor | Sequence[float] = (8000.0, 8000.0, 2000.0),
    drop_masked_edges: bool = True,
    edges: bool = True,
) -> QueryGraphs:
    """CRG's query graphs of one frame: a complete graph over the ``V`` views per 3D query.

    Node ``q * V + v`` is query ``q`` seen in view ``v``. Built directly as batched tensors:
    the edges are the ``V (V-1)`` directed pairs of one query, offset by ``q * V``.

    Args:
        points: the 3D queries ``[Q, 3]`` (mm, world).
        cameras: the rig ``[V]``.
        features: visual features at the projections -> ``x [Q V, C]``.
        centre_scores: the 2D centre confidence at the projections -> ``score [Q V, 1]``.
        space_center, space_size: the capture space (mm) for the normalised coordinates
            ``xyz = (X - center) / size * 2`` (the space spans [-1, 1]).
        drop_masked_edges: drop the edges out of a node whose point is outside its image or
            behind its camera (such a node sends no message; its own feature is still there,
            masked by ``mask``).
        edges: ``False`` for a consumer of the dense path (complete graphs as ``[Q, V, F]``
            tensors, e.g. CRG's search), which needs no ``edge_index``: it is left empty.

    Returns:
        a :class:`QueryGraphs` with ``pixel [Q V, 2]``, ``mask [Q V]`` (in front of the camera
        and inside the image), ``xyz [Q V, 3]``, ``view_index [Q V]``, ``edge_index``,
        ``query_index [Q V]`` (the query of each node), ``num_queries``, ``views_per_query``
        and ``x``/``score`` as given. :meth:`QueryGraphs.query` gives one query's graph.
    """
    num_views = _check_rig(cameras, "query_graphs")
    points = torch.as_tensor(points, dtype=cameras.dtype)
    if points.dim() != 2 or points.shape[-1] != 3:
        raise ValueError(f"query_graphs: points has shape {tuple(points.shape)}, expected [Q, 3]")
    num_queries = int(points.shape[0])
    pixel, depth = project(points, cameras, return_depth=True)  # [V, Q, 2], [V, Q]
    inside = in_image(pixel, depth, cameras.image_size)  # [V, Q]

    center = torch.as_tensor(space_center, dtype=points.dtype)
    extent = torch.as_tensor(space_size, dtype=points.dtype)
    xyz = ((points - center) / extent * 2).repeat_interleave(num_views, 0)  # [Q V, 3]

    base = _complete_graph_edges(num_views if edges else 1)  # [2, V(V-1)]; [2, 0] without
    offsets = torch.arange(num_queries) * num_views
    edge_index = (base[:, None, :] + offsets[None, :, None]).reshape(2, -1)
    mask = inside.T.reshape(-1)  # node order q * V + v
    if drop_masked_edges:
        edge_index = edge_index[:, mask[edge_index[0]]]

    graphs = QueryGraphs(
        pixel=pixel.transpose(0, 1).reshape(-1, 2),
        mask=mask,
        xyz=xyz,
        view_index=torch.arange(num_views).repeat(num_queries),
        edge_index=edge_index,
        query_index=torch.arange(num_queries).repeat_interleave(num_views),
        num_queries=num_queries,
        views_per_query=num_views,
        num_nodes=num_queries * num_views,
    )
    if features is not None:
        sampled = features.sample(pixel)  # [V, Q, C]; C spelled out: Q may be 0
        graphs.x = sampled.transpose(0, 1).reshape(num_queries * num_views, sampled.shape[-1])
    if centre_scores is not None:
        graphs.score = centre_scores.sample(pixel).transpose(0, 1).reshape(-1, 1)
    return graphs


# --- PRG ------------------------------------------------------------------------------------
def pose_graphs(
    poses: Tensor,
    cameras: Camera,
    limbs: Sequence[tuple[int, int]],
    *,
    features: FeatureSource | None = None,
    space_center: Tensor | Sequence[float] = (0.0, 0.0, 0.0),
    space_size: Tensor | Sequence[float] = (8000.0, 8000.0, 2000.0),
) -> PoseGraphs:
    """PRG's pose graphs for the ``P`` initial poses of a frame, as one :class:`PoseGraphs`.

    Node order per person: ``v * J + j`` = joint ``j`` in view ``v``. Edges (both
    directions): joint-to-joint along ``limbs`` within each view (type
    :data:`SKELETON_EDGE`) and joint ``j`` between every pair of views (type
    :data:`CROSS_VIEW_EDGE`); ``edge_attr`` is the one-hot type ``[E, 2]``.

    Args:
        poses: the initial poses ``[P, J, 3]`` (mm, world).
        cameras: the rig ``[V]``.
        limbs: the skeleton's ``(a, b)`` joint pairs.
        features: visual features at the projections -> ``x [P V J, C]``.
        space_center, space_size: the capture space for ``xyz`` (as in :func:`query_graphs`).

    Returns:
        a :class:`PoseGraphs` with ``pixel``, ``mask`` (in image, in front), ``xyz``,
        ``joint_type [N]`` (0..J-1), ``view_index``, ``edge_index``, ``edge_attr``,
        ``pool_index [N]`` (node -> pooled joint node ``p * J + j``: max-pool over views
        coarsens the graph to ``P J`` joint nodes), ``skeleton_edge_index`` (limb edges of
        the pooled graph, both directions), ``pose_index [N]`` (the person of each node),
        ``num_poses``, ``num_pooled`` and ``x`` as given. :meth:`PoseGraphs.pose` gives one
        person's graph.
    """
    num_views = _check_rig(cameras, "pose_graphs")
    poses = torch.as_tensor(poses, dtype=cameras.dtype)
    if poses.dim() != 3 or poses.shape[-1] != 3:
        raise ValueError(f"pose_graphs: poses has shape {tuple(poses.shape)}, expected [P, J, 3]")
    num_people, num_joints = int(poses.shape[0]), int(poses.shape[1])
    limbs_t = torch.as_tensor(list(limbs), dtype=torch.long).reshape(-1, 2)
    if limbs_t.numel() and (limbs_t.min() < 0 or limbs_t.max() >= num_joints):
        raise ValueError(f"pose_graphs: a limb index is outside 0..{num_joints - 1}")
    nodes_per_person = num_views * num_joints

    # Edges of one person's graph.
    limb_both = torch.cat([limbs_t, limbs_t.flip(1)]).T  # [2, 2L]
    view_off = torch.arange(num_views) * num_joints
    skeleton = (limb_both[:, None, :] + view_off[None, :, None]).reshape(2, -1)
    views = _complete_graph_edges(num_views)  # [2, V(V-1)]
    joints = torch.arange(num_joints)
    cross = (views[:, :, None] * num_joints + joints[None, None, :]).reshape(2, -1)
    one_graph = torch.cat([skeleton, cross], dim=1)
    edge_type = torch.cat(
        [
            torch.full((skeleton.shape[1],), SKELETON_EDGE),
            torch.full((cross.shape[1],), CROSS_VIEW_EDGE),
        ]
    )
    offsets = torch.arange(num_people) * nodes_per_person
    edge_index = (one_graph[:, None, :] + offsets[None, :, None]).reshape(2, -1)
    edge_attr = torch.nn.functional.one_hot(edge_type, 2).to(poses.dtype).repeat(num_people, 1)

    pixel, depth = project(poses.reshape(1, -1, 3), cameras, return_depth=True)  # [V, P J, *]
    inside = in_image(pixel, depth, cameras.image_size)

    # [V, P, J] -> node order p * V J + v * J + j
    def person_major(t: Tensor) -> Tensor:
        t = t.reshape(num_views, num_people, num_joints, *t.shape[2:])
        return t.transpose(0, 1).reshape(num_people * nodes_per_person, *t.shape[3:])

    center = torch.as_tensor(space_center, dtype=poses.dtype)
    extent = torch.as_tensor(space_size, dtype=poses.dtype)
    xyz = ((poses - center) / extent * 2)[:, None].expand(-1, num_views, -1, -1).reshape(-1, 3)
    joint_type = joints.repeat(num_people * num_views)
    person = torch.arange(num_people).repeat_interleave(nodes_per_person)
    pool_index = person * num_joints + joint_type
    skeleton_pooled = (
        limb_both[:, None, :] + (torch.arange(num_people) * num_joints)[None, :, None]
    ).reshape(2, -1)

    graphs = PoseGraphs(
        pixel=person_major(pixel),
        mask=person_major(inside),
        xyz=xyz,
        joint_type=joint_type,
        view_index=torch.arange(num_views).repeat_interleave(num_joints).repeat(num_people),
        edge_index=edge_index,
        edge_attr=edge_attr,
        pool_index=pool_index,
        skeleton_edge_index=skeleton_pooled,
        pose_index=person,
        num_poses=num_people,
        num_pooled=num_people * num_joints,
        num_nodes=num_people * nodes_per_person,
    )
    if features is not None:
        graphs.x = person_major(features.sample(pixel))
    return graphs
