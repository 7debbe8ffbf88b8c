"""CRG, the centre refinement graph (paper section 3.3 and appendix figure (b)).

A 3D query point seen by ``V`` cameras is a complete graph over the views. Node ``v`` holds
what view ``v`` says about the point: the evidence descriptor at its projection (16 heatmap
channels at the pixel and at ring offsets around it), the normalised 3D coordinates of the
point and the 2D centre confidence there (the centre channel at the pixel). One FC per input
embeds them; three residual EdgeConv layers pass messages between the views; a max-pool over
the views and one FC give the logit of "this point is a person centre".

Views where the point falls outside the image or behind the camera are *masked*: such a node
sends no message and is left out of the pool (its features are never read, so whatever was
sampled there changes nothing). A query seen by no view has no evidence at all: its logit is
``-inf`` (confidence exactly 0), and it is left out of the loss.

:class:`CRGNet` is the network; :class:`CRGModule` the Lightning system: training queries
(positives ~ N(X_j, sigma_pos^2) around the ground-truth centres, negatives uniform in the
capture space), the Gaussian target, the L2 loss on the confidence, and the search of
:mod:`mvgnn.models.search` with the trained network as its scorer. :class:`CentreScorerModule`
holds everything that does not depend on the network, shared with the MLP-Baseline
(:mod:`mvgnn.models.mlp_baseline`).
"""

from __future__ import annotations

import math
import numbers
import os
import shutil
import warnings
from collections.abc import Callable, Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch_geometric.data import Batch
from torch_geometric.utils import scatter

from mvgnn.data.features import FeatureSource, sample_reads
from mvgnn.data.frame import Frame
from mvgnn.data.graphs import MultiViewGraph, query_graphs
from mvgnn.data.heatmaps import CENTRE_CHANNEL, NUM_CHANNELS
from mvgnn.geometry import BudgetError, in_image, pixel_rays, project
from mvgnn.models.association import CentreProposals
from mvgnn.models.base import FrameGraphModule
from mvgnn.models.descriptors import frame_features, ring_offsets
from mvgnn.models.search import (
    MAX_SEARCH_LEVELS,
    SearchResult,
    ball_lattice_size,
    coarse_to_fine_search,
    cube_search,
    ray_pair_seeds,
    search_level_count,
    search_levels,
    weighted_mean_refinement,
)
from mvgnn.nn import FactorizedEdgeConvE
from mvgnn.skeletons import mid_hip

__all__ = [
    "MAX_QUERIES_PER_PROPOSAL",
    "SEARCH_DEFAULTS",
    "CRGModule",
    "CRGNet",
    "CentreScorerModule",
    "candidate_rays",
    "centre_target",
    "check_search_settings",
    "check_search_size",
    "query_batch",
    "query_tensors",
    "sample_training_queries",
]

#: The search settings (``model.search`` in the configs): ``mode`` ``"paper"`` (the
#: coarse-to-fine balls) or ``"official"`` (one cubic lattice plus ray seeds).
SEARCH_DEFAULTS: dict = {
    "mode": "paper",
    "r0": 300.0,
    "tau0": 200.0,
    "radius_factor": 0.6,
    "step_factor": 0.25,
    "eps": 50.0,
    "cube_half_width": 200.0,
    "cube_points": 8,
    "ray_step": 200.0,
    "nms_distance": 300.0,
    "score_threshold": 0.5,
    "pair_seed_gap": 0.0,
    "pair_seed_threshold": 0.3,
    "pair_seed_rays": "unmatched",
    "pair_seed_refine": True,
    "mean_radius": 0.0,
    "mean_step": 100.0,
    "mean_power": 3.0,
}
SEARCH_MODES = ("paper", "official")
#: With ``mean_radius > 0`` the search hands over its centres down to this fraction of the
#: score threshold: the best of the weighted mean's ball scores higher than a coarse level's
#: best query (on validation scenes the same accuracy as handing over every centre, for
#: 12 % fewer queries).
MEAN_CANDIDATE_FRACTION = 0.5
#: Whose rays pair into seeds: the 2D centre candidates the matcher left unmatched, or all.
SEED_RAYS = ("unmatched", "all")
_NON_NUMERIC_KEYS = ("mode", "pair_seed_rays", "pair_seed_refine")
#: A search that would score more 3D points than this per proposal (all its levels, or its
#: cube, or the weighted mean's ball) is refused: the paper's search scores 198 per
#: proposal, the official cube 512, the realtime chain's 19 + 81; at ~10-20 us a query on one
#: CPU core, 100,000 is 1-2 s a person a frame.
MAX_QUERIES_PER_PROPOSAL = 100_000
#: The longest capture space (mm) a ray of the official search crosses, for its budget: the
#: diagonal of the largest human-scale box (100 m, :data:`mvgnn.geometry.sanity.MAX_SPACE_MM`).
RAY_LENGTH_MM = 100_000.0


def check_search_settings(settings: Mapping, where: str = "model.search") -> None:
    """Raise ``ValueError`` naming ``where.<key>`` for a search setting that cannot work.

    ``settings`` holds every key of :data:`SEARCH_DEFAULTS`. Lengths in mm: ``tau0``,
    ``eps``, ``ray_step`` > 0, ``eps <= tau0`` (else the search stops before its first
    refinement), ``r0``, ``cube_half_width``, ``nms_distance`` >= 0; ``0 < radius_factor <=
    1``, ``0 < step_factor < 1`` (the lattice must shrink), ``cube_points`` a whole number
    >= 1, ``score_threshold`` and ``pair_seed_threshold`` in [0, 1] (confidences),
    ``pair_seed_gap`` >= 0 mm (0: no seeds), ``pair_seed_rays`` one of :data:`SEED_RAYS`,
    ``pair_seed_refine`` a bool,
    ``mean_radius`` >= 0 mm (0: no :func:`~mvgnn.models.search.weighted_mean_refinement`),
    ``mean_step`` > 0 mm and ``mean_power`` > 0; every number finite. Then the search's size
    (:func:`check_search_size`): at most :data:`MAX_QUERIES_PER_PROPOSAL` queries per
    proposal, a :class:`~mvgnn.geometry.sanity.BudgetError` (a ``ValueError``) otherwise.
    """
    s = settings
    if s["mode"] not in SEARCH_MODES:
        raise ValueError(f"{where}.mode: {s['mode']!r} is not one of {SEARCH_MODES}")
    if s["pair_seed_rays"] not in SEED_RAYS:
        raise ValueError(
            f"{where}.pair_seed_rays: {s['pair_seed_rays']!r} is not one of {SEED_RAYS}"
        )
    if not isinstance(s["pair_seed_refine"], bool):
        raise ValueError(
            f"{where}.pair_seed_refine: {s['pair_seed_refine']!r} is not true or false"
        )
    for key in (k for k in SEARCH_DEFAULTS if k not in _NON_NUMERIC_KEYS):
        value = s[key]
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value):
            raise ValueError(f"{where}.{key}: {value!r} is not a number")
        if not math.isfinite(value):
            raise ValueError(f"{where}.{key}: {value!r} is not a finite number")
    rules = [
        ("tau0", s["tau0"] > 0, "> 0 mm"),
        ("eps", s["eps"] > 0, "> 0 mm"),
        ("ray_step", s["ray_step"] > 0, "> 0 mm"),
        ("r0", s["r0"] >= 0, ">= 0 mm"),
        ("cube_half_width", s["cube_half_width"] >= 0, ">= 0 mm"),
        ("nms_distance", s["nms_distance"] >= 0, ">= 0 mm"),
        ("radius_factor", 0 < s["radius_factor"] <= 1, "in (0, 1]"),
        ("step_factor", 0 < s["step_factor"] < 1, "in (0, 1)"),
        ("cube_points", s["cube_points"] >= 1 and s["cube_points"] == int(s["cube_points"]),
         "a whole number >= 1"),
        ("score_threshold", 0 <= s["score_threshold"] <= 1, "in [0, 1] (a confidence)"),
        ("pair_seed_gap", s["pair_seed_gap"] >= 0, ">= 0 mm (0: no seeds)"),
        ("pair_seed_threshold", 0 <= s["pair_seed_threshold"] <= 1, "in [0, 1] (a confidence)"),
        ("mean_radius", s["mean_radius"] >= 0, ">= 0 mm (0: no weighted mean)"),
        ("mean_step", s["mean_step"] > 0, "> 0 mm"),
        ("mean_power", s["mean_power"] > 0, "> 0"),
    ]  # fmt: skip
    for key, ok, expected in rules:
        if not ok:
            raise ValueError(f"{where}.{key}: {s[key]}, expected {expected}")
    if s["eps"] > s["tau0"]:
        raise ValueError(
            f"{where}.eps: {s['eps']} mm is larger than {where}.tau0 ({s['tau0']} mm): the "
            "search would stop before its first refinement; expected eps <= tau0"
        )
    check_search_size(s, where)


def check_search_size(settings: Mapping, where: str = "model.search") -> None:
    """Raise :class:`~mvgnn.geometry.sanity.BudgetError` naming ``where.<key>`` and the number
    when the search of ``settings`` (ranges already checked) would score more than
    :data:`MAX_QUERIES_PER_PROPOSAL` points per proposal, or make more than
    :data:`~mvgnn.models.search.MAX_SEARCH_LEVELS` levels. Counted, never built: the paper's
    levels (:func:`~mvgnn.models.search.ball_lattice_size` of each), the official cube and
    the points of a ray through a 100 m box, the weighted mean's ball."""
    s, budget = settings, MAX_QUERIES_PER_PROPOSAL
    over = f"over the budget of {budget:,} queries per proposal"
    if s["mode"] == "paper":
        count = search_level_count(s["tau0"], s["step_factor"], s["eps"])
        if count > MAX_SEARCH_LEVELS:
            raise BudgetError(
                f"{where}.eps: {s['eps']:g} mm from tau0 {s['tau0']:g} mm at step_factor "
                f"{s['step_factor']:g} makes {count:.3g} levels, over the limit of "
                f"{MAX_SEARCH_LEVELS}"
            )
        levels = search_levels(s["r0"], s["tau0"], s["radius_factor"], s["step_factor"], s["eps"])
        sizes = [ball_lattice_size(radius, step) for radius, step in levels]
        total = sum(sizes)
        if sizes[0] > budget:  # the first ball alone: r0 against tau0
            raise BudgetError(
                f"{where}.r0: {s['r0']:g} mm at {where}.tau0 {s['tau0']:g} mm makes a first "
                f"level of ~{sizes[0]:.3g} queries per proposal (~{total:.3g} over "
                f"{len(levels)} level{'s' if len(levels) > 1 else ''}), {over}"
            )
        if total > budget:  # the later levels: the balls shrink slower than the steps
            worst = max(range(len(sizes)), key=sizes.__getitem__)
            radius, step = levels[worst]
            raise BudgetError(
                f"{where}.eps: {s['eps']:g} mm makes {len(levels)} levels and ~{total:.3g} "
                f"queries per proposal, {over} (level {worst + 1}: a ball of radius "
                f"{radius:.4g} mm at step {step:.4g} mm, ~{sizes[worst]:.3g} points; r0 "
                f"{s['r0']:g} mm, tau0 {s['tau0']:g} mm, radius_factor {s['radius_factor']:g}, "
                f"step_factor {s['step_factor']:g})"
            )
    else:
        cube = float(s["cube_points"]) ** 3
        if cube > budget:
            raise BudgetError(
                f"{where}.cube_points: {s['cube_points']:g} makes {s['cube_points']:g}^3 = "
                f"{cube:.3g} queries per proposal, {over}"
            )
        along = RAY_LENGTH_MM / s["ray_step"]
        if along > budget:
            raise BudgetError(
                f"{where}.ray_step: {s['ray_step']:g} mm puts up to ~{along:.3g} queries on each "
                f"ray through a {RAY_LENGTH_MM / 1000:g} m capture space, {over}"
            )
    if s["mean_radius"] > 0:
        ball = ball_lattice_size(s["mean_radius"], s["mean_step"])
        if ball > budget:
            raise BudgetError(
                f"{where}.mean_radius: {s['mean_radius']:g} mm at mean_step {s['mean_step']:g} mm "
                f"makes a ball of ~{ball:.3g} queries per centre, {over}"
            )


def _cpp_compiler() -> str | None:
    """The C++ compiler inductor's CPU backend would use ($CXX, else g++), or None."""
    return shutil.which(os.environ.get("CXX") or "g++")


class _CompiledOnFirstCall:
    """``torch.compile(fn, dynamic=True)``, made at the first call: ``torch.compile`` itself
    imports inductor, which costs more than loading the module and belongs with the
    compiling of the first frames. Where dynamo does not run (an unsupported Python or
    platform) that first call raises, as a failed compile does."""

    def __init__(self, fn: Callable):
        self.fn, self.compiled = fn, None

    def __call__(self, *args):
        if self.compiled is None:
            self.compiled = torch.compile(self.fn, dynamic=True)
        return self.compiled(*args)


def _masked_logits(logits: Tensor, seen: Tensor) -> Tensor:
    """``-inf`` for a query no view sees (no evidence: confidence 0)."""
    return logits.masked_fill(~seen, -math.inf)


class CRGNet(nn.Module):
    r"""The CRG network: the centre logit of 3D queries from their per-view inputs.

    .. math::
        \mathbf{h}^0_v = \mathrm{ReLU}(W_f \mathbf{f}_v) \Vert \mathrm{ReLU}(W_p \mathbf{p})
        \Vert \mathrm{ReLU}(W_s s_v), \quad
        \mathbf{h}^{l+1} = S_l \mathbf{h}^l + \mathrm{EdgeConv}_l(\mathbf{h}^l), \quad
        \mathrm{logit} = W_o \max_{v \, \mathrm{seen}} \mathbf{h}^L_v

    (``S_l`` the identity, or a linear map where the widths differ.) The network knows nothing
    of the number of views: a model trained on 5 cameras runs on 3.

    Args:
        visual_channels: width of the visual input ``f_v`` (``16 K`` for ``K`` offsets).
        hidden_channels: width of the EdgeConv layers.
        visual_embed, coord_embed, score_embed: widths of the three input FCs.
        num_layers: residual EdgeConv layers (the paper: 3).
        edge_hidden: hidden widths of each EdgeConv's ``h_theta`` (default: one layer).
        head_hidden: hidden width of the output MLP; 0 for the paper's single FC.
        view_mean_embed: > 0: a fourth input FC of this width embeds the mean of ``f`` over
            the views that see the query (the fused evidence a volumetric detector reads),
            given to every node; 0 (the paper) leaves it out.
    """

    def __init__(
        self,
        visual_channels: int,
        hidden_channels: int = 48,
        visual_embed: int = 32,
        coord_embed: int = 8,
        score_embed: int = 8,
        num_layers: int = 3,
        edge_hidden: Sequence[int] = (),
        head_hidden: int = 0,
        view_mean_embed: int = 0,
    ):
        super().__init__()
        self.visual = nn.Sequential(nn.Linear(visual_channels, visual_embed), nn.ReLU())
        self.coords = nn.Sequential(nn.Linear(3, coord_embed), nn.ReLU())
        self.score = nn.Sequential(nn.Linear(1, score_embed), nn.ReLU())
        self.view_mean = None
        if view_mean_embed > 0:
            self.view_mean = nn.Sequential(nn.Linear(visual_channels, view_mean_embed), nn.ReLU())
        width = visual_embed + coord_embed + score_embed
        width += view_mean_embed if self.view_mean is not None else 0
        self.convs = nn.ModuleList()
        self.skips = nn.ModuleList()
        for _ in range(num_layers):
            self.convs.append(
                FactorizedEdgeConvE(width, hidden_channels, hidden_channels=list(edge_hidden),
                                    act_last=True)
            )  # fmt: skip
            skip = nn.Identity() if width == hidden_channels else nn.Linear(width, hidden_channels)
            self.skips.append(skip)
            width = hidden_channels
        # The dense path's layers compute with the sparse layers' own networks (one set of
        # weights, held once in the state dict): a tuple, not submodules.
        self.dense_convs = tuple(conv.dense() for conv in self.convs)
        if head_hidden > 0:
            self.head = nn.Sequential(
                nn.Linear(width, head_hidden), nn.ReLU(), nn.Linear(head_hidden, 1)
            )
        else:
            self.head = nn.Linear(width, 1)

    def embed(self, x: Tensor, xyz: Tensor, score: Tensor, mean: Tensor | None = None) -> Tensor:
        """``[..., F] , [..., 3], [..., 1]`` (and with ``view_mean_embed``, the mean ``[...,
        F]`` of ``x`` over the views that see the node's query) -> the first node features
        ``[..., H0]``."""
        parts = [self.visual(x), self.coords(xyz), self.score(score)]
        if self.view_mean is not None:  # a [B, 1, F] mean is embedded once per query
            parts.append(self.view_mean(mean).expand(*parts[0].shape[:-1], -1))
        return torch.cat(parts, dim=-1)

    def _embed_dense(self, x: Tensor, xyz: Tensor, score: Tensor, mask: Tensor) -> Tensor:
        """:meth:`embed` of ``[B, V, ...]`` inputs with the view mean, by linearity: the view
        mean's first layer is linear, so it commutes with the mean over the views. ``x``
        goes through one product with the visual and view-mean weights stacked, and the mean
        is taken over the ``[B, V, 16]`` products rather than the ``[B, V, F]`` inputs (the
        mean had been a fifth of CRG's network time at 486 queries). Equal to :meth:`embed`
        up to float rounding; a query no view sees gets the embedding of a zero mean, as
        there."""
        visual, view_mean = self.visual[0], self.view_mean[0]
        weight = torch.cat([visual.weight, view_mean.weight])
        bias = torch.cat([visual.bias, torch.zeros_like(view_mean.bias)])
        own, projected = F.linear(x, weight, bias).split(
            [visual.out_features, view_mean.out_features], dim=-1
        )
        count = mask.sum(dim=1, keepdim=True).clamp_min(1)[..., None]
        projected = torch.where(mask[..., None], projected, torch.zeros_like(projected))
        mean = projected.sum(dim=1, keepdim=True) / count + view_mean.bias  # [B, 1, H]
        parts = [self.visual[1:](own), self.coords(xyz), self.score(score)]
        parts.append(self.view_mean[1:](mean).expand(*own.shape[:-1], -1))
        return torch.cat(parts, dim=-1)

    def forward(
        self,
        x: Tensor,
        xyz: Tensor,
        score: Tensor,
        mask: Tensor,
        edge_index: Tensor,
        batch: Tensor,
        num_graphs: int,
    ) -> Tensor:
        """The sparse path, on any PyG batch of view graphs.

        Args:
            x: visual features ``[N, F]``; xyz: normalised coordinates ``[N, 3]``;
            score: 2D centre confidence ``[N, 1]``; mask: ``[N]`` bool, the node sees its point.
            edge_index: ``[2, E]`` (source, target); edges out of masked nodes are dropped
                here, whatever the builder did.
            batch: ``[N]`` the query of each node; num_graphs: ``B``.

        Returns:
            logits ``[B]``, ``-inf`` for a query no view sees.
        """
        edge_index = edge_index[:, mask[edge_index[0]]]
        mean = None
        if self.view_mean is not None:
            per_query = scatter(x[mask], batch[mask], dim=0, dim_size=num_graphs, reduce="mean")
            mean = per_query[batch]
        h = self.embed(x, xyz, score, mean)
        for conv, skip in zip(self.convs, self.skips, strict=True):
            h = skip(h) + conv(h, edge_index)
        pooled = scatter(h[mask], batch[mask], dim=0, dim_size=num_graphs, reduce="max")
        seen = torch.zeros(num_graphs, dtype=torch.bool, device=mask.device)
        seen[batch[mask]] = True
        return _masked_logits(self.head(pooled).squeeze(-1), seen)

    def forward_dense(self, x: Tensor, xyz: Tensor, score: Tensor, mask: Tensor) -> Tensor:
        """The same network on ``B`` complete graphs of ``V`` views as dense tensors.

        ``x [B, V, F]``, ``xyz [B, V, 3]``, ``score [B, V, 1]``, ``mask [B, V]`` -> logits
        ``[B]`` (``-inf`` where ``mask`` is all False). Equals :meth:`forward` on the
        complete view graphs. The inputs of masked views may be anything finite.
        """
        if self.view_mean is None:
            h = self.embed(x, xyz, score)
        else:
            h = self._embed_dense(x, xyz, score, mask)
        for conv, skip in zip(self.dense_convs, self.skips, strict=True):
            h = skip(h) + conv(h, mask=mask)
        seen = mask.any(dim=1)
        # -inf added at the unseen views (exact for finite rows, ~10x faster than masked_fill).
        unseen = torch.zeros_like(mask, dtype=h.dtype).masked_fill_(~mask, -math.inf)
        pooled = (h + unseen[..., None]).amax(dim=1)
        pooled = torch.where(seen[:, None], pooled, torch.zeros_like(pooled))
        return _masked_logits(self.head(pooled).squeeze(-1), seen)


# --- queries and targets ------------------------------------------------------------------
def centre_target(points: Tensor, centres: Tensor, sigma: float = 200.0) -> Tensor:
    """The paper's target ``max_j exp(-|X - X_j|^2 / (2 sigma^2))``: ``[Q]`` for
    ``points [Q, 3]`` and ground-truth centres ``[P, 3]`` (mm); 0 everywhere if ``P = 0``."""
    if centres.shape[0] == 0:
        return points.new_zeros(points.shape[0])
    d2 = torch.cdist(points.double(), centres.double().to(points.device)).square()
    return torch.exp(-d2.min(dim=1).values / (2.0 * sigma**2)).to(points.dtype)


def sample_training_queries(
    centres: Tensor,
    space_center: Tensor,
    space_size: Tensor,
    num_queries: int = 256,
    positive_fraction: float = 0.8,
    positive_sigma: float = 400.0,
    generator: torch.Generator | None = None,
    seeds: Tensor | None = None,
    seed_fraction: float = 0.0,
    seed_sigma: float = 100.0,
) -> Tensor:
    """Training queries ``[num_queries, 3]`` (mm) of one frame (paper section 3.3.2).

    ``round(positive_fraction * num_queries)`` positives, each around a ground-truth centre
    (drawn uniformly among ``centres [P, 3]``) displaced by N(0, ``positive_sigma``^2) per
    axis; the rest uniform in the capture box. A frame without people gets negatives only.

    Not in the paper: with ``seed_fraction > 0`` and ``seeds [S, 3]`` (mm, e.g. where the rays
    of two 2D centre candidates meet, :func:`~mvgnn.models.search.ray_pair_seeds`), that share
    of the queries are seeds (drawn uniformly) displaced by N(0, ``seed_sigma``^2) per axis,
    and the rest split as above. Seeded search scores exactly such points, most of them
    ghosts of two people's rays; uniform negatives almost never fall there.
    """
    dtype = centres.dtype if centres.is_floating_point() else torch.float32
    center = torch.as_tensor(space_center, dtype=dtype)
    size = torch.as_tensor(space_size, dtype=dtype)
    have_seeds = seeds is not None and seeds.shape[0] > 0
    num_seed = round(seed_fraction * num_queries) if have_seeds else 0
    rest = num_queries - num_seed
    num_pos = round(positive_fraction * rest) if centres.shape[0] else 0
    who = torch.randint(max(centres.shape[0], 1), (num_pos,), generator=generator)
    noise = torch.randn(num_pos, 3, generator=generator, dtype=dtype) * positive_sigma
    positives = centres.to(dtype).reshape(-1, 3)[who] + noise if num_pos else noise
    parts = [positives]
    if num_seed:
        pick = torch.randint(seeds.shape[0], (num_seed,), generator=generator)
        jitter = torch.randn(num_seed, 3, generator=generator, dtype=dtype) * seed_sigma
        parts.append(seeds.to(dtype).reshape(-1, 3)[pick] + jitter)
    uniform = torch.rand(rest - num_pos, 3, generator=generator, dtype=dtype)
    parts.append(center + (uniform - 0.5) * size)
    return torch.cat(parts)


def candidate_rays(frame: Frame) -> tuple[Tensor, Tensor]:
    """The rays of every 2D centre candidate of ``frame``'s evidence: ``origins [C, 3]`` and
    unit ``directions [C, 3]`` (mm, world, the cameras' dtype)."""
    ev = frame.evidence
    pixels = ev.centres[:, None, :2].to(frame.cameras.dtype)
    rays = pixel_rays(pixels, frame.cameras[ev.centre_view])
    return rays.origin[:, 0], rays.direction[:, 0]


def query_batch(
    frame: Frame,
    points: Tensor,
    offsets: Tensor,
    source: FeatureSource | None = None,
    edges: bool = True,
    body_offsets: Tensor | None = None,
) -> Batch:
    """The query graphs of ``points [Q, 3]`` (mm) in ``frame``, with the CRG node inputs.

    A :func:`~mvgnn.data.graphs.query_graphs` batch (nodes ``q * V + v``; ``xyz``, ``mask``,
    ``edge_index`` with the edges out of masked nodes dropped) plus ``x [Q V, 16 K]``: the
    evidence descriptor (:func:`~mvgnn.models.descriptors.sample_descriptor`, ``offsets
    [K, 2]`` px, the origin first) and ``score [Q V, 1]``: its centre channel at the pixel.
    Both are float32; ``views_per_query = V`` is set. ``source``: the frame's evidence
    features when the caller already has them (a search scores several levels of one frame);
    ``edges=False``: no ``edge_index``. ``body_offsets [M, 3]`` (mm, world): the evidence is
    also read at the projections of ``point + offset`` (e.g. where a standing person's knees,
    shoulders and head would be if the point were their pelvis), appended to ``x`` as ``M``
    more blocks of ``C`` channels (``x [Q V, 16 (K + M)]``); such a point behind a camera
    reads 0. :func:`query_tensors` computes the inputs (the search uses it alone).
    """
    points = torch.as_tensor(points, dtype=frame.cameras.dtype).reshape(-1, 3)
    graphs = query_graphs(
        points, frame.cameras, space_center=frame.space_center, space_size=frame.space_size,
        edges=edges,
    )  # fmt: skip
    x, _, score, _ = query_tensors(frame, points, offsets, source, body_offsets)
    graphs.x = x.reshape(graphs.num_nodes, x.shape[-1])
    graphs.score = score.reshape(graphs.num_nodes, 1)
    graphs.xyz = graphs.xyz.float()
    graphs.views_per_query = frame.num_views
    return graphs


def query_tensors(
    frame: Frame,
    points: Tensor,
    offsets: Tensor,
    source: FeatureSource | None = None,
    body_offsets: Tensor | None = None,
    *,
    compiled: bool = False,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The CRG node inputs of ``points [Q, 3]`` (mm) as the dense tensors of
    ``forward_dense``: ``x [Q, V, F]``, ``xyz [Q, V, 3]``, ``score [Q, V, 1]`` (float32) and
    ``mask [Q, V]``; :func:`query_batch`'s fields (its arguments) viewed ``[Q, V, ...]``.

    The search's path: no PyG batch and no edges, and the queries and their body points are
    projected in one call (the graphs' bookkeeping and a second projection were a fifth of
    CRG's time at 4 people). The features are float32, within ~4e-4 of their value
    (:class:`~mvgnn.data.heatmaps.AnalyticHeatmaps`). ``compiled=True``: a source with a
    compiled reader uses it (:func:`~mvgnn.data.features.sample_reads`).
    """
    if offsets.shape[0] == 0 or bool(offsets[0].abs().max() > 0):
        raise ValueError("query_tensors: offsets must start with the origin (ring_offsets does)")
    points = torch.as_tensor(points, dtype=frame.cameras.dtype).reshape(-1, 3)
    num_queries, num_views = points.shape[0], frame.num_views
    body = torch.zeros(0, 3) if body_offsets is None else body_offsets
    moved = torch.cat([points[:, None, :], points[:, None, :] + body.to(points)[None]], dim=1)
    pixels, depth = project(moved.reshape(-1, 3), frame.cameras, return_depth=True)
    pixels = pixels.view(num_views, num_queries, 1 + body.shape[0], 2).float()
    depth = depth.view(num_views, num_queries, 1 + body.shape[0])
    mask = in_image(pixels[:, :, 0], depth[:, :, 0], frame.cameras.image_size).T  # [Q, V]
    # Offset-major with the origin first: the ring around the pixel, then the body points.
    # A moved point behind a camera goes far outside its image, where every feature source
    # reads 0 (its projection would mirror through the centre of the image).
    ring = pixels[:, :, :1] + offsets.to(pixels)[None, None]  # [V, Q, K, 2]
    moved_pixels = torch.where((depth[:, :, 1:] > 0)[..., None], pixels[:, :, 1:], -1e6)
    both = torch.cat([ring, moved_pixels], dim=2)  # [V, Q, K + M, 2]
    source = frame_features(frame) if source is None else source
    x = sample_reads(source, both, compiled=compiled).float()  # [Q, V, (K + M) C]
    center = torch.as_tensor(frame.space_center, dtype=points.dtype)
    extent = torch.as_tensor(frame.space_size, dtype=points.dtype)
    xyz = ((points - center) / extent * 2).float()[:, None, :].expand(-1, num_views, -1)
    return x, xyz, x[..., CENTRE_CHANNEL : CENTRE_CHANNEL + 1], mask


def _concat_queries(parts: list[Batch], targets: list[Tensor] | None) -> Batch:
    """Query batches of several frames (same ``V``) -> one batch, ``frame [B]`` per graph."""
    views = {int(p.views_per_query) for p in parts}
    if len(views) != 1:
        raise ValueError(f"CRG: the frames of one batch must have one view count, got {views}")
    num_views = views.pop()
    graphs = torch.tensor([p.num_graphs for p in parts])
    node_start = torch.cumsum(graphs * num_views, 0) - graphs * num_views
    graph_start = torch.cumsum(graphs, 0) - graphs
    out = Batch(
        _base_cls=MultiViewGraph,
        x=torch.cat([p.x for p in parts]),
        xyz=torch.cat([p.xyz for p in parts]),
        score=torch.cat([p.score for p in parts]),
        mask=torch.cat([p.mask for p in parts]),
        view_index=torch.cat([p.view_index for p in parts]),
        edge_index=torch.cat([p.edge_index + s for p, s in zip(parts, node_start, strict=True)], 1),
        batch=torch.cat([p.batch + s for p, s in zip(parts, graph_start, strict=True)]),
        ptr=torch.arange(int(graphs.sum()) + 1) * num_views,
        frame=torch.repeat_interleave(torch.arange(len(parts)), graphs),
    )
    out.views_per_query = num_views
    if targets is not None:
        out.target = torch.cat(targets).float()
    return out


# --- the Lightning systems ----------------------------------------------------------------
class CentreScorerModule(FrameGraphModule):
    """What CRG and the MLP-Baseline share: queries, targets, loss, optimiser and search.

    A subclass builds ``self.net`` (with ``forward_dense(x, xyz, score, mask) -> [B]``
    logits) after :meth:`_setup`; see :class:`CRGModule` for the arguments.
    """

    net: nn.Module

    def _setup(
        self,
        descriptor_radii_px: Sequence[float],
        descriptor_directions: int,
        queries_per_frame: int,
        positive_fraction: float,
        positive_sigma: float,
        target_sigma: float,
        val_proposal_noise: float,
        search: Mapping | None,
        optimizer: Callable | None,
        body_offsets_mm: Sequence[Sequence[float]] = (),
        seed_fraction: float = 0.0,
        seed_sigma: float = 100.0,
        seed_gap: float = 150.0,
    ) -> int:
        """Checks and stores the shared settings; returns the visual input width."""
        name = type(self).__name__
        if not 0.0 <= positive_fraction <= 1.0:
            raise ValueError(f"{name}: positive_fraction {positive_fraction} is outside [0, 1]")
        if not 0.0 <= seed_fraction < 1.0 or seed_sigma < 0 or seed_gap <= 0:
            raise ValueError(
                f"{name}: need seed_fraction in [0, 1), seed_sigma >= 0 mm and seed_gap > 0 mm, "
                f"got {seed_fraction}, {seed_sigma}, {seed_gap}"
            )
        self.seed_sampling = {"fraction": seed_fraction, "sigma": seed_sigma, "gap": seed_gap}
        if queries_per_frame < 1 or positive_sigma <= 0 or target_sigma <= 0:
            raise ValueError(
                f"{name}: need queries_per_frame >= 1 and positive_sigma, target_sigma > 0 mm, "
                f"got {queries_per_frame}, {positive_sigma}, {target_sigma}"
            )
        unknown = set(search or {}) - set(SEARCH_DEFAULTS)
        if unknown:
            raise ValueError(
                f"{name}: unknown model.search keys {sorted(unknown)}; known: "
                f"{sorted(SEARCH_DEFAULTS)}"
            )
        self.search_settings = {**SEARCH_DEFAULTS, **dict(search or {})}
        try:
            check_search_settings(self.search_settings, "model.search")
        except ValueError as err:
            raise ValueError(f"{name}: {err}") from None
        self.optimizer_factory = optimizer
        self._compiled_dense = None  # compile_scorer
        self.register_buffer(
            "offsets", ring_offsets(descriptor_radii_px, descriptor_directions), persistent=False
        )
        body = torch.as_tensor([list(o) for o in body_offsets_mm], dtype=torch.float64)
        body = body.reshape(0, 3) if body.numel() == 0 else body
        if (
            body.dim() != 2
            or body.shape[1] != 3
            or not torch.isfinite(body).all()
            or bool((body.abs().sum(1) == 0).any())
        ):
            raise ValueError(
                f"{name}: body_offsets_mm must be finite [dx, dy, dz] triples (mm), none of "
                "them the origin (the descriptor already reads the query point itself)"
            )
        self.register_buffer("body_offsets", body, persistent=False)
        return NUM_CHANNELS * int(self.offsets.shape[0] + body.shape[0])

    # --- batches -----------------------------------------------------------------------------
    def training_batch(self, frames: Sequence[Frame], *, validation: bool = False) -> Batch:
        """The query graphs of the training queries of ``frames``, with their ``target``.

        Validation queries are drawn from a generator seeded by the frame's index, so that
        the validation loss of two epochs compares like with like.
        """
        parts, targets = [], []
        hp = self.hparams
        for frame in frames:
            if frame.poses is None:
                raise ValueError(
                    f"{type(self).__name__}: frame {frame.index} of {frame.source!r} has no "
                    "ground-truth poses to train on"
                )
            generator = torch.Generator().manual_seed(int(frame.index)) if validation else None
            centres = mid_hip(frame.poses, frame.pose_joints).to(frame.cameras.dtype)
            seeding = self.seed_sampling
            seeds = None
            if seeding["fraction"] > 0:
                seeds = ray_pair_seeds(
                    *candidate_rays(frame), frame.space_center, frame.space_size, seeding["gap"]
                )
            points = sample_training_queries(
                centres, frame.space_center, frame.space_size, hp.queries_per_frame,
                hp.positive_fraction, hp.positive_sigma, generator, seeds, seeding["fraction"],
                seeding["sigma"],
            )  # fmt: skip
            parts.append(
                query_batch(frame, points, self.offsets.cpu(), body_offsets=self.body_offsets.cpu())
            )
            targets.append(centre_target(points, centres, hp.target_sigma))
        return _concat_queries(parts, targets)

    def frames_to_batch(self, frames: Sequence[Frame], *, training: bool) -> Batch:
        """One PyG batch of the frames' training query graphs (validation: seeded queries)."""
        # Kept for the search of on_validation_batch_end (the graphs lack the frames).
        self._val_frames = None if training else list(frames)
        return self.training_batch(frames, validation=not training)

    # --- network -----------------------------------------------------------------------------
    def forward(self, batch: Batch) -> Tensor:
        """Centre logits ``[B]`` of a batch of query graphs (``-inf``: seen by no view)."""
        v = int(batch.views_per_query)
        b = batch.num_nodes // v
        return self.net.forward_dense(
            batch.x.view(b, v, -1),
            batch.xyz.view(b, v, 3),
            batch.score.view(b, v, 1),
            batch.mask.view(b, v),
        )

    # --- training ----------------------------------------------------------------------------
    def loss(self, batch: Batch) -> tuple[Tensor, Tensor]:
        """The L2 loss between confidence and target over the queries some view sees, and
        the mean absolute confidence error; ``(loss, mae)``."""
        logits = self(batch)
        seen = torch.isfinite(logits)
        # Unseen queries: sigmoid(-inf) = 0 and a zero weight, so no NaN and no gradient.
        error = (torch.sigmoid(logits) - batch.target) * seen
        count = seen.sum().clamp_min(1)
        return error.square().sum() / count, error.abs().sum() / count

    def _step(self, batch: Batch, stage: str) -> Tensor:
        loss, mae = self.loss(batch)
        size = batch.num_graphs
        self.log(f"{stage}/loss", loss, batch_size=size, prog_bar=True)
        self.log(f"{stage}/confidence_mae", mae, batch_size=size)
        return loss

    # --- inference ---------------------------------------------------------------------------
    def scorer(
        self, frame: Frame, chunk: int = 8192, *, source: FeatureSource | None = None
    ) -> Callable[[Tensor], Tensor]:
        """The confidence function of ``frame``: ``points [Q, 3] (mm) -> [Q]`` in [0, 1]
        (0 for a point no view sees), ``chunk`` queries per network call, reading ``source``
        (default: the frame's :func:`~mvgnn.models.descriptors.frame_features`)."""

        source = frame_features(frame) if source is None else source  # once for all levels
        offsets, body = self.offsets.cpu(), self.body_offsets.cpu()

        def logits(points: Tensor, network) -> Tensor:
            inputs = query_tensors(
                frame, points, offsets, source, body, compiled=network is not None
            )
            network = network or self.net.forward_dense
            return network(*(self.on_module_device(t) for t in inputs))

        @torch.inference_mode()
        def score(points: Tensor) -> Tensor:
            out = []
            for start in range(0, points.shape[0], chunk):
                part = points[start : start + chunk]
                # Read at each chunk: a compile that failed has fallen back to eager.
                compiled = self._compiled_dense
                if compiled is None:
                    value = logits(part, None)
                else:
                    try:
                        value = logits(part, compiled)
                    except Exception as error:  # inductor's failures have no common type
                        value = logits(part, None)  # raises too if the fault is not compile's
                        self._compile_failed(error)
                out.append(torch.sigmoid(value).to(points.device))
            return torch.cat(out) if out else points.new_zeros(0)

        return score

    def compile_scorer(self) -> CentreScorerModule:
        """Has :meth:`scorer` run the network through ``torch.compile(net.forward_dense,
        dynamic=True)`` and read analytic heatmaps with their compiled kernel
        (:meth:`~mvgnn.data.heatmaps.AnalyticHeatmaps.sample_reads`); returns the module.
        Inference only: training and ``forward`` stay eager.

        The CPU backend (inductor) fuses the network's element-wise tails and the evidence
        reads, which eager PyTorch runs one small pass at a time: 1.5-1.6x faster CRG at 4
        people on a 2-core CPU (``experiments/results/bench.md``), centres within ~1e-2 mm
        of the eager ones. The first frames compile (37 s on that CPU from a cold cache, 10 s
        from inductor's on-disk cache; two shape changes compile once more each); inductor
        needs a C++ compiler on the machine: without one, or where ``torch.compile`` raises
        (at the first compiled call, where it compiles), the scorer runs eagerly after one
        ``RuntimeWarning``. Count FLOPs of a compiled scorer under
        ``torch.compiler.set_stance("force_eager")`` (as ``mvgnn-bench`` does): a
        ``FlopCounterMode`` over the compiled code left it as slow as the eager one from
        then on (measured).
        """
        if not _cpp_compiler():  # the evidence reads run on the CPU whatever the device
            warnings.warn(
                "compile: inductor needs a C++ compiler ($CXX or g++) and none was found; "
                f"{type(self).__name__} scores eagerly",
                RuntimeWarning,
                stacklevel=2,
            )
            return self
        self._compiled_dense = _CompiledOnFirstCall(self.net.forward_dense)
        return self

    def _compile_failed(self, error: Exception, stacklevel: int = 4) -> None:
        """Scores eagerly from now on, with one warning naming ``error``: compiling is an
        optimisation, so a platform or compiler it does not work on must not stop the chain.
        Compilation is lazy (the first call compiles), so this runs when a compiled call
        raises (:meth:`scorer` then scores that chunk eagerly)."""
        self._compiled_dense = None
        first_line = (str(error).strip().splitlines() or [""])[0][:300]
        warnings.warn(
            f"compile: torch.compile failed ({type(error).__name__}: {first_line}); "
            f"{type(self).__name__} scores eagerly",
            RuntimeWarning,
            stacklevel=stacklevel,
        )

    def refine(
        self,
        frame: Frame,
        proposals: Tensor | CentreProposals,
        *,
        ray_origin: Tensor | None = None,
        ray_direction: Tensor | None = None,
        score_threshold: float | None = None,
        source: FeatureSource | None = None,
    ) -> SearchResult:
        """Refined person centres of ``frame`` from coarse centres ``proposals [P, 3]`` (mm),
        by the configured search (``model.search``); the rays (``[R, 3]``, the unmatched 2D
        candidates, e.g. of a :class:`~mvgnn.models.association.CentreProposals`) seed the
        official variant, and the paper's with ``pair_seed_gap > 0`` (where two of them
        nearly meet: :func:`~mvgnn.models.search.ray_pair_seeds`; ``pair_seed_rays: all``:
        the rays of every 2D centre candidate of the frame instead; ``pair_seed_refine:
        false``: the seeds kept skip the search levels, see
        :func:`~mvgnn.models.search.coarse_to_fine_search`). With ``mean_radius >
        0`` the centres found down to half the threshold then move to the weighted mean of a
        ball around them (:func:`~mvgnn.models.search.weighted_mean_refinement`), which applies
        the threshold. ``source``: the frame's evidence features where the caller has them
        (see :meth:`scorer`)."""
        s = self.search_settings
        threshold = s["score_threshold"] if score_threshold is None else score_threshold
        final_threshold = threshold
        if s["mean_radius"] > 0:  # the weighted mean's ball may lift a centre over it
            threshold = threshold * MEAN_CANDIDATE_FRACTION
        if isinstance(proposals, CentreProposals):  # MMG's output: its unmatched rays too
            ray_origin = proposals.ray_origin if ray_origin is None else ray_origin
            ray_direction = proposals.ray_direction if ray_direction is None else ray_direction
            proposals = proposals.centres
        proposals = torch.as_tensor(proposals, dtype=frame.cameras.dtype).reshape(-1, 3)
        score = self.scorer(frame, source=source)
        if s["mode"] == "paper":
            seeds = None
            if s["pair_seed_gap"] > 0 and s["pair_seed_rays"] == "all":
                ray_origin, ray_direction = candidate_rays(frame)
            if s["pair_seed_gap"] > 0 and ray_origin is not None and ray_direction is not None:
                seeds = ray_pair_seeds(
                    ray_origin.to(proposals), ray_direction.to(proposals), frame.space_center,
                    frame.space_size, s["pair_seed_gap"],
                )  # fmt: skip
            found = coarse_to_fine_search(
                score, proposals, r0=s["r0"], tau0=s["tau0"], radius_factor=s["radius_factor"],
                step_factor=s["step_factor"], eps=s["eps"], nms_distance=s["nms_distance"],
                score_threshold=threshold, seeds=seeds,
                seed_threshold=s["pair_seed_threshold"], refine_seeds=s["pair_seed_refine"],
            )  # fmt: skip
        else:
            found = cube_search(
                score, proposals, half_width=s["cube_half_width"],
                points_per_axis=s["cube_points"], ray_origins=ray_origin,
                ray_directions=ray_direction, space_center=frame.space_center,
                space_size=frame.space_size, ray_step=s["ray_step"],
                nms_distance=s["nms_distance"], score_threshold=threshold,
            )  # fmt: skip
        if s["mean_radius"] > 0:
            found = weighted_mean_refinement(
                score, found, s["mean_radius"], s["mean_step"], s["mean_power"],
                nms_distance=s["nms_distance"], score_threshold=final_threshold,
            )  # fmt: skip
        return found

    def on_validation_batch_end(self, outputs, batch, batch_idx: int, dataloader_idx: int = 0):
        """With ``val_proposal_noise > 0``: also the search, from the ground-truth centres
        moved by that much (mm, per axis, seeded by the frame), and its centre error."""
        noise = float(self.hparams.val_proposal_noise)
        frames = getattr(self, "_val_frames", None)
        if noise <= 0 or not frames:
            return
        errors = []
        for frame in frames:
            truth = mid_hip(frame.poses, frame.pose_joints).to(frame.cameras.dtype)
            if truth.shape[0] == 0:
                continue
            generator = torch.Generator().manual_seed(int(frame.index) + 1)
            start = truth + torch.randn(truth.shape, generator=generator, dtype=truth.dtype) * noise
            found = self.refine(frame, start, score_threshold=-math.inf).centres
            if found.shape[0]:
                errors.append(torch.cdist(truth.double(), found.double()).min(dim=1).values)
        if errors:
            error = torch.cat(errors).mean()
            self.log("val/centre_error_mm", error, batch_size=len(frames))


class CRGModule(CentreScorerModule):
    """CRG as a Lightning system (see the module docstring).

    Args:
        hidden_channels, visual_embed, coord_embed, score_embed, num_layers, edge_hidden,
            head_hidden: of :class:`CRGNet`.
        descriptor_radii_px, descriptor_directions: the visual feature is the evidence
            heatmap (16 channels) at the projection and at ``directions`` points on each ring
            of these radii (px).
        queries_per_frame: training queries per frame.
        positive_fraction: the share of positives (the paper: positives : negatives = 4 : 1).
        positive_sigma: spread of the positives around a ground-truth centre (mm per axis).
        target_sigma: the target's Gaussian width (mm).
        val_proposal_noise: > 0: validation also runs the search from the ground-truth
            centres displaced by N(0, this^2) mm per axis and logs ``val/centre_error_mm``.
        search: the search settings (keys of :data:`SEARCH_DEFAULTS`; missing ones default).
        optimizer: a partial ``torch.optim`` constructor (Hydra ``_partial_: true``);
            Adam(lr=1e-4) when omitted.
        body_offsets_mm: ``[M, 3]`` world offsets (mm) where the evidence is also read
            around each query (:func:`query_batch`); empty: the paper's descriptor.
        view_mean_embed: of :class:`CRGNet`.
        seed_fraction, seed_sigma, seed_gap: not in the paper. That share of the training
            queries lies around the points where the rays of two 2D centre candidates of the
            frame pass within ``seed_gap`` mm (the seeds of ``search.pair_seed_gap``),
            displaced by N(0, ``seed_sigma``^2) mm per axis (:func:`sample_training_queries`);
            0: the paper's queries.
        lr_schedule: ``constant`` (the paper) or ``cosine``
            (:attr:`~mvgnn.models.base.FrameGraphModule.lr_schedule`).
    """

    def __init__(
        self,
        hidden_channels: int = 48,
        visual_embed: int = 32,
        coord_embed: int = 8,
        score_embed: int = 8,
        num_layers: int = 3,
        edge_hidden: Sequence[int] = (),
        head_hidden: int = 0,
        descriptor_radii_px: Sequence[float] = (24.0, 48.0),
        descriptor_directions: int = 8,
        queries_per_frame: int = 256,
        positive_fraction: float = 0.8,
        positive_sigma: float = 400.0,
        target_sigma: float = 200.0,
        val_proposal_noise: float = 0.0,
        search: Mapping | None = None,
        optimizer: Callable | None = None,
        body_offsets_mm: Sequence[Sequence[float]] = (),
        view_mean_embed: int = 0,
        seed_fraction: float = 0.0,
        seed_sigma: float = 100.0,
        seed_gap: float = 150.0,
        lr_schedule: str = "constant",
    ):
        super().__init__()
        self.save_hyperparameters(ignore=["optimizer"])
        self._set_lr_schedule(lr_schedule)
        visual = self._setup(
            descriptor_radii_px, descriptor_directions, queries_per_frame, positive_fraction,
            positive_sigma, target_sigma, val_proposal_noise, search, optimizer,
            body_offsets_mm, seed_fraction, seed_sigma, seed_gap,
        )  # fmt: skip
        self.net = CRGNet(
            visual, hidden_channels, visual_embed, coord_embed, score_embed, num_layers,
            list(edge_hidden), head_hidden, view_mean_embed,
        )  # fmt: skip
