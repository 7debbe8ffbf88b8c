"""CRG as a Lightning system: :class:`CRGModule`, and :class:`CentreScorerModule`, the
system of any centre scorer. The MLP-Baseline (:mod:`mvgnn.models.mlp_baseline`) is this
system with another ``net:`` (``conf/model/mlp_baseline.yaml``).

The system gives the data side its transform
(:class:`~mvgnn.models.crg.queries.TrainingQueries`: a frame's training queries, their inputs
and Gaussian target, drawn in the dataset), computes the L2 loss of the confidence against
the target, and runs the search of :mod:`mvgnn.models.search` with the trained network as
its scorer (:meth:`CentreScorerModule.refine`).
"""

from __future__ import annotations

import math
import os
import shutil
import warnings
from collections.abc import Callable, Mapping, Sequence

import torch
from torch import Tensor, nn
from torch_geometric.data import Batch

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.graphs import QueryGraphs, count
from mvgnn.data.heatmaps import NUM_CHANNELS
from mvgnn.models.association import CentreProposals
from mvgnn.models.base import FrameGraphModule
from mvgnn.models.crg.inputs import candidate_rays, query_tensors
from mvgnn.models.crg.queries import TrainingQueries
from mvgnn.models.descriptors import frame_features, ring_offsets
from mvgnn.models.nets import build_net, net_config
from mvgnn.models.search import SearchResult, SearchSettings
from mvgnn.skeletons import mid_hip

__all__ = ["DEFAULT_NET", "CRGModule", "CentreScorerModule"]

#: CRG's network when ``net`` is not given (:class:`CRGNet`'s defaults).
DEFAULT_NET = {
    "_target_": "mvgnn.models.crg.CRGNet", "hidden_channels": 48, "visual_embed": 32,
    "coord_embed": 8, "score_embed": 8, "num_layers": 3, "edge_hidden": [], "head_hidden": 0,
    "view_mean_embed": 0,
}  # fmt: skip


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


# --- the Lightning systems ----------------------------------------------------------------
class CentreScorerModule(FrameGraphModule):
    """What any centre scorer's system does: queries, targets, loss, optimiser and search.

    :meth:`_setup` checks the settings and builds ``self.net`` from its ``net:`` config (a
    network with ``forward_dense(x, xyz, score, mask) -> [B]`` logits: CRG's or the
    MLP-Baseline's); see :class:`CRGModule` for the arguments.
    """

    net: nn.Module

    def _setup(
        self,
        net: Mapping,
        descriptor_radii_px: Sequence[float],
        descriptor_directions: int,
        queries_per_frame: int,
        positive_fraction: float,
        positive_sigma: float,
        target_sigma: float,
        val_proposal_noise: float,
        search: Mapping | None,
        body_offsets_mm: Sequence[Sequence[float]] = (),
        seed_fraction: float = 0.0,
        seed_sigma: float = 100.0,
        seed_gap: float = 150.0,
    ) -> int:
        """Checks and stores the settings and builds ``self.net`` from ``net``, with the visual
        input width (``16`` channels per descriptor read) as ``visual_channels``."""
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
        try:
            self.search_settings = SearchSettings.from_mapping(search, "model.search")
        except ValueError as err:
            raise ValueError(f"{name}: {err}") from None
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
        visual = NUM_CHANNELS * int(self.offsets.shape[0] + body.shape[0])
        self.net = build_net(net, name, visual_channels=visual)

    # --- batches -----------------------------------------------------------------------------
    def graph_transform(self, stage: str) -> TrainingQueries:
        """The frame -> training query graphs transform (:class:`TrainingQueries`); for
        ``"val"`` with ``val_proposal_noise > 0`` its graphs keep their frame (the search of
        :meth:`on_validation_batch_end` runs on it)."""
        hp = self.hparams
        return TrainingQueries(
            stage, offsets=self.offsets, body_offsets=self.body_offsets,
            queries_per_frame=hp.queries_per_frame, positive_fraction=hp.positive_fraction,
            positive_sigma=hp.positive_sigma, target_sigma=hp.target_sigma,
            seed_fraction=self.seed_sampling["fraction"], seed_sigma=self.seed_sampling["sigma"],
            seed_gap=self.seed_sampling["gap"],
            keep_frame=stage == "val" and float(hp.val_proposal_noise) > 0,
        )  # fmt: skip

    def training_batch(self, frames: Sequence[Frame], *, validation: bool = False) -> Batch:
        """The query graphs of the training queries of ``frames``, with their ``target``
        (:meth:`frames_to_batch`: fresh draws; validation ones seeded by the frame's index,
        so that the validation loss of two epochs compares like with like)."""
        return self.frames_to_batch(frames, training=not validation)

    # --- network -----------------------------------------------------------------------------
    def forward(self, batch: QueryGraphs | Batch) -> Tensor:
        """Centre logits ``[Q]`` of one frame's query graphs or a batch of frames' (``-inf``:
        seen by no view); every frame of a batch has the same ``V`` views."""
        v = int(torch.as_tensor(batch.views_per_query).reshape(-1)[0])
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
        size = count(batch.num_queries)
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
        if isinstance(proposals, CentreProposals):  # MMG's output: its unmatched rays too
            ray_origin = proposals.ray_origin if ray_origin is None else ray_origin
            ray_direction = proposals.ray_direction if ray_direction is None else ray_direction
            proposals = proposals.centres
        proposals = torch.as_tensor(proposals, dtype=frame.cameras.dtype).reshape(-1, 3)
        settings = self.search_settings
        every_ray = settings.pair_seed_gap > 0 and settings.pair_seed_rays == "all"
        return settings.run(
            self.scorer(frame, source=source), proposals, space_center=frame.space_center,
            space_size=frame.space_size, ray_origin=ray_origin, ray_direction=ray_direction,
            all_rays=candidate_rays(frame) if every_ray else None,
            score_threshold=score_threshold,
        )  # fmt: skip

    def on_validation_batch_end(self, outputs, batch, batch_idx: int, dataloader_idx: int = 0):
        """With ``val_proposal_noise > 0``: also the search, from the ground-truth centres
        moved by that much (mm, per axis, seeded by the frame), and its centre error."""
        noise = float(self.hparams.val_proposal_noise)
        frames = getattr(batch, "frame", None) if noise > 0 else None
        if not frames:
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
        net: the scoring network, a config ``{_target_: mvgnn.models.crg.CRGNet,
            hidden_channels: 48, ...}`` (or the MLP-Baseline's
            :class:`~mvgnn.models.mlp_baseline.MLPBaselineNet`) built with the visual input
            width as ``visual_channels``; None: :data:`DEFAULT_NET`; without ``_target_``:
            settings over it.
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
        optimizer, lr_schedule: see :class:`~mvgnn.models.base.FrameGraphModule`; by default
            Adam(lr=1e-4) (the paper's) at a constant rate.
        body_offsets_mm: ``[M, 3]`` world offsets (mm) where the evidence is also read
            around each query (:func:`query_batch`); empty: the paper's descriptor.
        seed_fraction, seed_sigma, seed_gap: not in the paper. That share of the training
            queries lies around the points where the rays of two 2D centre candidates of the
            frame pass within ``seed_gap`` mm (the seeds of ``search.pair_seed_gap``),
            displaced by N(0, ``seed_sigma``^2) mm per axis (:func:`sample_training_queries`);
            0: the paper's queries.
    """

    def __init__(
        self,
        net: Mapping | None = None,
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
        seed_fraction: float = 0.0,
        seed_sigma: float = 100.0,
        seed_gap: float = 150.0,
        lr_schedule: str = "constant",
    ):
        super().__init__()
        net = net_config(net, DEFAULT_NET, "CRGModule")
        self.save_hyperparameters(ignore=["optimizer"])
        self._set_optimisation(optimizer, lr_schedule)
        self._setup(
            net, descriptor_radii_px, descriptor_directions, queries_per_frame,
            positive_fraction, positive_sigma, target_sigma, val_proposal_noise, search,
            body_offsets_mm, seed_fraction, seed_sigma, seed_gap,
        )  # fmt: skip
