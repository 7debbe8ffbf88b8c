"""MMG, the multi-view matching graph (paper section 3.2 and appendix figure (a)).

A node per 2D person-centre candidate per view, a directed edge between every two candidates
of different views with the epipolar score ``s_corr = exp(-m d)`` as its attribute. Two
EdgeConv-E layers update the node features; two FC layers over (target feature, source
feature - target feature, edge attribute) predict whether the edge joins two candidates of
the same person. The two directions of an edge are averaged, candidates are clustered with
at most one per view, and each cluster is triangulated into a coarse 3D centre.

:class:`MMGNet` is the network (a plain ``nn.Module``), :class:`MMGModule` the Lightning
system (graph building from :class:`~mvgnn.data.frame.Frame` s, loss, metrics, optimiser)
and the localiser; ``matcher="epipolar"`` and ``matcher="ground_truth"`` give the paper's
"Epi" and "GT" rows through the same clustering and triangulation.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch_geometric.data import Batch

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.graphs import MultiViewGraph, matching_graph, per_view
from mvgnn.data.transforms import GraphTransform
from mvgnn.geometry import project
from mvgnn.metrics import MatchingScores, matching_scores_from_labels
from mvgnn.models.association import (
    CentreProposals,
    cluster_candidates,
    symmetric_pair_scores,
    triangulate_clusters,
)
from mvgnn.models.base import FrameGraphModule
from mvgnn.models.descriptors import frame_features, ring_offsets, sample_descriptor
from mvgnn.models.nets import build_net, net_config
from mvgnn.nn import FactorizedEdgeConvE
from mvgnn.skeletons import mid_hip

#: The clustering thresholds :meth:`MMGModule.choose_threshold` tries.
THRESHOLD_GRID = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)

__all__ = ["DEFAULT_NET", "MATCHERS", "Association", "MMGModule", "MMGNet", "MatchingGraphs"]

MATCHERS = ("learned", "epipolar", "ground_truth")
#: The learned matcher's network when ``net`` is not given (:class:`MMGNet`'s defaults).
DEFAULT_NET = {"_target_": "mvgnn.models.mmg.MMGNet", "hidden_channels": 64, "num_layers": 2,
               "edge_in_classifier": True}  # fmt: skip
CENTRE_SOURCES = ("gt_jitter", "evidence")


class Association(NamedTuple):
    """A frame's matching graph, its candidate pairs ``[2, M]`` with scores ``[M]``, and the
    person label of each candidate ``[N]``."""

    graph: MultiViewGraph
    pairs: Tensor
    scores: Tensor
    labels: Tensor


class MMGNet(nn.Module):
    """The MMG network: edge logits of a matching graph.

    Args:
        in_channels: node feature width.
        hidden_channels: width of the EdgeConv-E layers and of the classifier.
        edge_dim: edge attribute width (1: ``s_corr``).
        num_layers: EdgeConv-E layers (the paper: 2).
        edge_in_classifier: also feed the edge attribute to the classifier (the paper's
            figure feeds it to the EdgeConv-E layers only).
    """

    def __init__(
        self,
        in_channels: int,
        hidden_channels: int = 64,
        edge_dim: int = 1,
        num_layers: int = 2,
        edge_in_classifier: bool = True,
    ):
        super().__init__()
        widths = [in_channels] + [hidden_channels] * num_layers
        self.convs = nn.ModuleList(
            FactorizedEdgeConvE(a, b, edge_dim=edge_dim, hidden_channels=b, act_last=True)
            for a, b in itertools.pairwise(widths)
        )
        self.edge_in_classifier = edge_in_classifier
        classifier_in = 2 * hidden_channels + (edge_dim if edge_in_classifier else 0)
        self.classifier = nn.Sequential(
            nn.Linear(classifier_in, hidden_channels), nn.ReLU(), nn.Linear(hidden_channels, 1)
        )

    def forward(self, x: Tensor, edge_index: Tensor, edge_attr: Tensor) -> Tensor:
        """Node features ``[N, C]``, edges ``[2, E]`` (source, target), ``edge_attr [E, D]``
        -> edge logits ``[E]``."""
        h = x
        for conv in self.convs:
            h = conv(h, edge_index, edge_attr)
        src, dst = edge_index
        parts = [h[dst], h[src] - h[dst]]
        if self.edge_in_classifier:
            parts.append(edge_attr)
        return self.classifier(torch.cat(parts, dim=-1)).squeeze(-1)


class MatchingGraphs(GraphTransform):
    """A frame -> its matching graph (:func:`~mvgnn.data.graphs.matching_graph`) with MMG's
    node features ``x [N, 16 K + 1]`` (the descriptor at ``offsets [K, 2]`` px and the
    detection score) and ``edge_label``.

    ``"train"``: the centres of ``centre_source``, ``"gt_jitter"`` (the paper: the
    ground-truth centres' projections moved by a uniform 0..``centre_noise_px`` px in a
    uniform direction, from the generator given) or ``"evidence"`` (the detected candidates,
    false ones included); ``"val"`` / ``"test"``: the detected candidates, labelled where the
    frame knows their person.
    """

    def __init__(self, stage: str, *, offsets: Tensor, m: float, symmetric: bool,
                 centre_source: str = "gt_jitter", centre_noise_px: float = 25.0):  # fmt: skip
        super().__init__(stage)
        self.offsets = offsets.detach().cpu()
        self.m, self.symmetric = float(m), bool(symmetric)
        self.centre_source, self.centre_noise_px = centre_source, float(centre_noise_px)

    @staticmethod
    def detected_centres(frame: Frame) -> tuple[list[Tensor], list[Tensor] | None, list[Tensor]]:
        """Per view: the detected centre candidates' pixels, persons (``None`` where the
        frame does not know them) and scores."""
        ev = frame.evidence
        views = [ev.centre_view == v for v in range(ev.num_views)]
        person = ev.centre_person
        return (
            [ev.centres[m, :2] for m in views],
            None if person is None else [person[m] for m in views],
            [ev.centres[m, 2] for m in views],
        )

    def training_centres(
        self, frame: Frame, generator: torch.Generator | None
    ) -> tuple[list[Tensor], list[Tensor], list[Tensor]]:
        """Per view: centre pixels, their person (-1 false) and scores, as configured."""
        cams = frame.cameras
        if self.centre_source == "evidence" or frame.poses is None:
            centres, persons, scores = self.detected_centres(frame)
            if persons is None:
                persons = [torch.full((c.shape[0],), -1, dtype=torch.long) for c in centres]
            return centres, persons, scores
        roots = mid_hip(frame.poses, frame.pose_joints).to(cams.dtype)  # [P, 3]
        pixels, depth = project(roots, cams, return_depth=True)  # [V, P, 2]
        size = cams.image_size.to(pixels.dtype)[:, None, :]
        seen = (depth > 0) & (pixels >= 0).all(-1) & (pixels <= size - 1).all(-1)
        seen &= torch.isfinite(pixels).all(-1)
        # The paper's noise: a uniform offset of 0..noise px in a uniform direction.
        radius = torch.rand(pixels.shape[:2], generator=generator) * self.centre_noise_px
        angle = torch.rand(pixels.shape[:2], generator=generator) * (2 * torch.pi)
        jitter = torch.stack([angle.cos(), angle.sin()], -1) * radius[..., None]
        pixels = pixels + jitter.to(pixels)
        ids = torch.arange(roots.shape[0])
        return (
            [pixels[v][seen[v]] for v in range(pixels.shape[0])],
            [ids[seen[v]] for v in range(pixels.shape[0])],
            [torch.ones(int(seen[v].sum()), dtype=pixels.dtype) for v in range(pixels.shape[0])],
        )

    def graph(
        self,
        frame: Frame,
        generator: torch.Generator | None = None,
        source: FeatureSource | None = None,
    ) -> MultiViewGraph:
        """The matching graph, its features read from ``source`` (default: the frame's
        :func:`~mvgnn.models.descriptors.frame_features`)."""
        if self.training:
            centres, persons, scores = self.training_centres(frame, generator)
        else:
            centres, persons, scores = self.detected_centres(frame)
        graph = matching_graph(
            centres, frame.cameras, person_ids=persons, scores=scores, m=self.m,
            symmetric=self.symmetric,
        )  # fmt: skip
        source = frame_features(frame) if source is None else source
        counts = torch.tensor([int(c.shape[0]) for c in centres])
        desc = per_view(
            graph.pixel, graph.view_index, counts, frame.num_views,
            lambda pixels: sample_descriptor(source, pixels, self.offsets),
        )  # fmt: skip
        graph.x = torch.cat([desc, graph.score[:, None]], dim=-1).float()
        graph.edge_attr = graph.edge_attr.float()
        return graph

    def __call__(self, frame: Frame, generator: torch.Generator) -> MultiViewGraph:
        return self.graph(frame, generator)


class MMGModule(FrameGraphModule):
    """MMG as a Lightning system over PyG batches of matching graphs.

    Args:
        net: the network, a config ``{_target_: mvgnn.models.mmg.MMGNet, hidden_channels: 64,
            ...}`` built with the node feature width as ``in_channels``; None:
            :data:`DEFAULT_NET`; without ``_target_``: settings over it. Only
            ``matcher="learned"`` has one: the baselines build none (``net`` saved as None).
        descriptor_radii_px, descriptor_directions: the node feature is the evidence heatmap
            (16 channels) at the candidate and at ``directions`` points on each ring of
            these radii (px), plus the candidate's detection score.
        m: sharpness of ``s_corr = exp(-m d)``, ``d`` the epipolar distance in normalised
            image coordinates.
        symmetric_distance: ``d`` = the symmetric distance (the paper) or the official code's
            one-way distance per direction.
        centre_source: training centres: ``"gt_jitter"`` (the paper: the ground-truth
            centres' projections moved by a uniform 0..``centre_noise_px`` px) or
            ``"evidence"`` (the frame's detected centre candidates, false ones included).
        centre_noise_px: the paper's 25 px.
        balanced_bce: the official code's class-balanced BCE (positives weighted by
            negatives / positives) instead of the plain BCE.
        matcher: ``"learned"`` (MMG), ``"epipolar"`` (the paper's Epi: ``s_corr`` against
            ``threshold``) or ``"ground_truth"`` (the GT oracle; needs labelled candidates).
        threshold: the pair score above which candidates may join one person.
        optimizer, lr_schedule: see :class:`~mvgnn.models.base.FrameGraphModule`; by default
            Adam(lr=1e-4) at a constant rate.
    """

    def __init__(
        self,
        net: Mapping | None = None,
        descriptor_radii_px: Sequence[float] = (24.0, 48.0),
        descriptor_directions: int = 8,
        m: float = 10.0,
        symmetric_distance: bool = True,
        centre_source: str = "gt_jitter",
        centre_noise_px: float = 25.0,
        balanced_bce: bool = False,
        matcher: str = "learned",
        threshold: float = 0.5,
        optimizer: Callable | None = None,
        lr_schedule: str = "constant",
    ):
        super().__init__()
        # Plain values in the checkpoint (a Hydra ListConfig would not load with weights_only).
        descriptor_radii_px = [float(r) for r in descriptor_radii_px]
        if matcher not in MATCHERS:
            raise ValueError(f"model.matcher: {matcher!r} is not one of {MATCHERS}")
        if centre_source not in CENTRE_SOURCES:
            raise ValueError(
                f"model.centre_source: {centre_source!r} is not one of {CENTRE_SOURCES}"
            )
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"model.threshold: {threshold} is outside [0, 1]")
        # A baseline matcher scores pairs without a network: it builds none.
        net = net_config(net, DEFAULT_NET, "MMGModule") if matcher == "learned" else None
        self.save_hyperparameters(ignore=["optimizer"])
        self._set_optimisation(optimizer, lr_schedule)
        self.register_buffer(
            "offsets", ring_offsets(descriptor_radii_px, descriptor_directions), persistent=False
        )
        in_channels = 16 * int(self.offsets.shape[0]) + 1
        self.net = None if net is None else build_net(net, "MMGModule", in_channels=in_channels)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        """A baseline matcher's checkpoint saved with a network it never used loads without
        it (no network to fit)."""
        if self.net is None:
            state = checkpoint.get("state_dict", {})
            for key in [k for k in state if k.startswith("net.")]:
                del state[key]

    # --- graphs ------------------------------------------------------------------------------
    def graph_transform(self, stage: str) -> MatchingGraphs:
        """The frame -> matching graph transform (:class:`MatchingGraphs`): training centres
        with their noise for ``"train"``, the detected centres otherwise."""
        hp = self.hparams
        return MatchingGraphs(
            stage, offsets=self.offsets, m=hp.m, symmetric=hp.symmetric_distance,
            centre_source=hp.centre_source, centre_noise_px=hp.centre_noise_px,
        )  # fmt: skip

    def build_graph(
        self,
        frame: Frame,
        *,
        training: bool = False,
        source: FeatureSource | None = None,
        generator: torch.Generator | None = None,
    ) -> MultiViewGraph:
        """The matching graph of a frame, with node features (``x [N, 16 K + 1]``) read from
        ``source`` (default: the frame's :func:`~mvgnn.models.descriptors.frame_features`).

        Training graphs take their centres from ``centre_source`` (noise from ``generator``,
        default torch's global one); otherwise the frame's detected centre candidates
        (labelled where the frame knows their person).
        """
        return self.graph_transform("train" if training else "val").graph(frame, generator, source)

    # --- training ----------------------------------------------------------------------------
    def forward(self, batch: Batch) -> Tensor:
        """Edge logits ``[E]`` of a batch of matching graphs."""
        if self.net is None:
            raise RuntimeError(f"MMGModule(matcher={self.hparams.matcher!r}) has no network")
        return self.net(batch.x, batch.edge_index, batch.edge_attr)

    def _loss(self, logits: Tensor, labels: Tensor) -> Tensor:
        if self.hparams.balanced_bce:
            positives = labels.sum()
            pos_weight = (labels.numel() - positives) / positives.clamp_min(1)
            return F.binary_cross_entropy_with_logits(logits, labels, pos_weight=pos_weight)
        return F.binary_cross_entropy_with_logits(logits, labels)

    def _step(self, batch: Batch, stage: str) -> Tensor:
        logits = self(batch)
        labels = batch.edge_label.to(logits.dtype)
        loss = self._loss(logits, labels)
        predicted = logits > 0
        truth = labels > 0.5
        tp = (predicted & truth).sum()
        precision = tp / predicted.sum().clamp_min(1)
        recall = tp / truth.sum().clamp_min(1)
        size = batch.num_graphs
        self.log(f"{stage}/loss", loss, batch_size=size, prog_bar=True)
        self.log(f"{stage}/edge_precision", precision, batch_size=size)
        self.log(f"{stage}/edge_recall", recall, batch_size=size)
        return loss

    # --- inference ---------------------------------------------------------------------------
    def pair_scores(self, graph: MultiViewGraph) -> tuple[Tensor, Tensor]:
        """Unordered candidate pairs ``[2, M]`` and their scores ``[M]`` for the matcher."""
        matcher = self.hparams.matcher
        if matcher == "learned":
            # The network runs where the module is; the graph and its scores stay on the CPU.
            logits = self(self.on_module_device(graph))
            scores = torch.sigmoid(logits).to(graph.pixel.device, graph.pixel.dtype)
        elif matcher == "epipolar":
            scores = graph.edge_attr[:, 0].to(graph.pixel.dtype)
        else:
            if "edge_label" not in graph:
                raise ValueError("matcher='ground_truth' needs candidates with known persons")
            scores = graph.edge_label.to(graph.pixel.dtype)
        return symmetric_pair_scores(graph.edge_index, scores)

    @torch.inference_mode()
    def associate(self, frame: Frame, *, source: FeatureSource | None = None) -> Association:
        """The matching graph of a frame's detected centres, its scored candidate pairs and
        the clustering into people (at most one candidate per view in a person); ``source``
        as in :meth:`build_graph`."""
        graph = self.build_graph(frame, source=source)
        pairs, scores = self.pair_scores(graph)
        labels = cluster_candidates(pairs, scores, graph.view_index, self.hparams.threshold)
        return Association(graph, pairs, scores, labels)

    @torch.inference_mode()
    def localise(
        self,
        frame: Frame,
        association: Association | None = None,
        *,
        source: FeatureSource | None = None,
    ) -> CentreProposals:
        """Coarse 3D person centres of one frame from its detected centre candidates (from
        ``association`` when the caller already has it; ``source`` as in
        :meth:`build_graph`)."""
        a = self.associate(frame, source=source) if association is None else association
        return triangulate_clusters(
            a.graph.pixel, a.graph.view_index, a.labels, frame.cameras,
            pair_scores=(a.pairs, a.scores), weights=a.graph.score,
        )  # fmt: skip

    @torch.inference_mode()
    def choose_threshold(
        self, frames: Sequence[Frame], grid: Sequence[float] = THRESHOLD_GRID
    ) -> float:
        """The clustering threshold of ``grid`` with the best same-person matching F1 over
        ``frames`` (validation frames with known candidate persons, e.g. synthetic scenes of
        the rig: never the test frames). Sets it and returns it."""
        graphs = [self.build_graph(f) for f in frames]
        if not graphs:
            raise ValueError("choose_threshold: no frames")
        scored = [self.pair_scores(g) for g in graphs]
        best = (-1.0, float(grid[0]))
        for threshold in grid:
            match = MatchingScores(0, 0, 0)
            for graph, (pairs, scores) in zip(graphs, scored, strict=True):
                labels = cluster_candidates(pairs, scores, graph.view_index, float(threshold))
                match += matching_scores_from_labels(labels.numpy(), graph.person_index.numpy())
            best = max(best, (match.f1, float(threshold)))
        self.hparams.threshold = best[1]
        return best[1]

    def matching_quality(self, frame: Frame):
        """Same-person pair precision / recall / F1 of the clustering, against the frame's
        candidate labels (:func:`mvgnn.metrics.matching_scores_from_labels`)."""
        a = self.associate(frame)
        return matching_scores_from_labels(a.labels.numpy(), a.graph.person_index.numpy())
