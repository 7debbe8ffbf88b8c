"""The whole method on one frame: localise people, estimate their initial poses, refine them.

:class:`PosePipeline` chains the stages of the paper (figure 2): a matcher (MMG, or the
epipolar / ground-truth baselines) gives coarse centres, an optional refiner (CRG or the
MLP-Baseline) refines them, an initial-pose estimator (:mod:`mvgnn.models.estimators`) gives
each person's pose and an optional PRG refines it. Every stage is a module the user picked;
the pipeline only passes results along and times each stage.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.models.descriptors import frame_features
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.models.prg import fill_missing_joints, joint_height_template

__all__ = [
    "PIPELINE_KEYS",
    "FramePoses",
    "PosePipeline",
    "build_pipeline",
    "pipeline_settings",
    "shipped_checkpoint",
]


@dataclass
class FramePoses:
    """The people found in one frame.

    Every pose is complete: a joint the initial estimator did not find starts at its
    nearest found joint, or from a template at the person's centre when nothing of the
    person was found (:func:`~mvgnn.models.prg.fill_missing_joints`, the start PRG
    refines); it is flagged in ``missing`` and, without PRG, has confidence 0.

    Attributes:
        poses: ``[P, J, 3]`` mm (world) in ``joints``.
        scores: ``[P]`` the person scores (the centre score, times PRG's person confidence
            when a PRG ran).
        centres: ``[P, 3]`` mm, the person centres the poses were estimated at.
        initial: ``[P, J, 3]`` mm, the initial poses before PRG (= ``poses`` without PRG).
        joint_confidence: ``[P, J]`` in [0, 1] (PRG's, else the initial estimator's).
        missing: ``[P, J]`` bool, the joints the initial estimator did not find.
        joints: the skeleton name of the poses.
        milliseconds: time per stage on this frame (``evidence``, ``localise``,
            ``refine_centres``, ``initial_poses``, ``prg``).
    """

    poses: Tensor
    scores: Tensor
    centres: Tensor
    initial: Tensor
    joint_confidence: Tensor
    missing: Tensor
    joints: str
    milliseconds: dict[str, float] = field(default_factory=dict)


class PosePipeline:
    """Matcher (+ centre refiner) -> initial-pose estimator (+ PRG), on one frame at a time.

    The frame's evidence features (:func:`~mvgnn.models.descriptors.frame_features`) are
    built once and read by MMG, CRG and PRG alike.

    Args:
        matcher: an :class:`~mvgnn.models.mmg.MMGModule` (any matcher mode).
        estimator: ``(frame, centres [P, 3]) -> InitialPoses``; ``None`` for a pipeline
            that only localises people (:meth:`centres`).
        refiner: optional CRG / MLP-Baseline module (``refine(frame, proposals)``).
        prg: optional :class:`~mvgnn.models.prg.PRGModule`.
    """

    def __init__(
        self,
        matcher,
        estimator: Callable[[Frame, Tensor], InitialPoses] | None,
        refiner=None,
        prg=None,
    ):
        self.matcher = matcher
        self.estimator = estimator
        self.refiner = refiner
        self.prg = prg
        self.template = joint_height_template()

    @classmethod
    def shipped(
        cls,
        matcher: str = "mmg",
        refiner: bool = True,
        prg: bool = True,
        rig: Frame | None = None,
    ) -> PosePipeline:
        """The chain of the modules shipped in :mod:`mvgnn.assets` (trained on synthetic
        Shelf-rig scenes): ``matcher`` ``"mmg"`` (the shipped MMG, with the shipped CRG if
        ``refiner``) or ``"epipolar"`` (no CRG), the triangulation estimator, and the shipped
        PRG if ``prg``.

        The clustering threshold is the one chosen on synthetic Shelf-rig validation scenes
        (MMG 0.4, Epi 0.8); with ``rig`` (any frame of the user's rig: its cameras and
        capture space) it is chosen on 100 synthetic scenes of that rig instead
        (``threshold="auto"`` of :func:`build_pipeline`)."""
        if matcher not in ("mmg", "epipolar"):
            raise ValueError(f"PosePipeline.shipped: matcher {matcher!r} is not mmg or epipolar")
        settings = {"prg_checkpoint": "shipped" if prg else None}
        if matcher == "epipolar":
            settings |= {"matcher": "epipolar", "threshold": 0.8}
        else:
            settings |= {"matcher": "learned", "mmg_checkpoint": "shipped"}
            settings["refiner_checkpoint"] = "shipped" if refiner else None
        if rig is None:
            return build_pipeline(settings)
        from mvgnn.data.synthetic import validation_scenes

        def scenes() -> list[Frame]:
            return validation_scenes(
                rig.cameras, rig.space_center, rig.space_size, view_names=rig.view_names
            )

        return build_pipeline(settings | {"threshold": "auto"}, validation_frames=scenes)

    def centres(
        self, frame: Frame, *, source: FeatureSource | None = None
    ) -> tuple[Tensor, Tensor, dict[str, float]]:
        """The person centres ``[P, 3]`` (mm) and scores ``[P]`` of ``frame``, and the
        milliseconds of each localisation stage; ``source``: the frame's evidence features
        where the caller has them (default: built here, timed as ``evidence``).

        Raises:
            ValueError: when ``frame`` has fewer than two views: a centre is triangulated
                from two views or more, so nobody could ever be found (an empty answer
                would pass for an empty scene). A view without evidence is fine: people
                seen by two others are found, people seen by one view only are not.
        """
        if frame.num_views < 2:
            raise ValueError(
                "PosePipeline: localising people triangulates them, which needs at least "
                f"two views (cameras); the frame has {frame.num_views}"
            )
        ms = {}
        source = self._evidence(frame, ms) if source is None else source
        with torch.inference_mode():
            start = time.perf_counter()
            proposals = self.matcher.localize(frame, source=source)
            ms["localise"] = 1e3 * (time.perf_counter() - start)
            centres, scores = proposals.centres, proposals.scores
            if self.refiner is not None:
                start = time.perf_counter()
                refined = self.refiner.refine(frame, proposals, source=source)
                centres, scores = refined.centres, refined.scores
                ms["refine_centres"] = 1e3 * (time.perf_counter() - start)
        dtype = frame.cameras.dtype
        return centres.to(dtype).reshape(-1, 3), scores.to(dtype).reshape(-1), ms

    @torch.inference_mode()
    def poses_at(
        self,
        frame: Frame,
        centres: Tensor,
        scores: Tensor | None = None,
        *,
        source: FeatureSource | None = None,
    ) -> FramePoses:
        """The pose stage alone: poses of the people at ``centres [P, 3]`` (mm), e.g. the
        ground-truth roots for an oracle-localisation row (``source`` as in
        :meth:`centres`, read by PRG).

        A frame of one view works too: where the estimator finds nothing of a person (one
        view triangulates nothing), all of the person's joints are flagged in ``missing``
        and start from the template at its centre (see :class:`FramePoses`).
        """
        dtype = frame.cameras.dtype
        centres = torch.as_tensor(centres, dtype=dtype).reshape(-1, 3)
        scores = torch.ones(centres.shape[0], dtype=dtype) if scores is None else scores
        if self.estimator is None:
            raise ValueError("PosePipeline: no initial-pose estimator configured (estimator)")
        ms = {}
        start = time.perf_counter()
        initial = self.estimator(frame, centres)
        ms["initial_poses"] = 1e3 * (time.perf_counter() - start)
        if self.prg is None:
            start_poses, missing = fill_missing_joints(
                initial.poses.to(dtype), centres, self.template, frame.evidence.joints
            )
            confidence = torch.nan_to_num(initial.confidence.to(dtype)) * ~missing
            poses = start_poses
        else:
            # PRG fills the missing joints itself (the same rule) and starts from them.
            start = time.perf_counter()
            refined = self.prg.refine(frame, centres, initial, drop_unsure=False, source=source)
            ms["prg"] = 1e3 * (time.perf_counter() - start)
            keep = self.prg.confident(refined.person_confidence)
            missing = ~torch.isfinite(initial.poses).all(-1)[keep]
            centres, scores = centres[keep], scores[keep]
            poses, confidence = refined.poses[keep].to(dtype), refined.joint_confidence[keep]
            start_poses = refined.initial[keep].to(dtype)
            scores = scores * refined.person_confidence[keep].to(dtype)
        return FramePoses(
            poses, scores, centres, start_poses, confidence, missing, frame.evidence.joints, ms
        )

    @staticmethod
    @torch.inference_mode()
    def _evidence(frame: Frame, ms: dict[str, float]) -> FeatureSource:
        """The frame's evidence features, timed into ``ms["evidence"]``."""
        start = time.perf_counter()
        source = frame_features(frame)
        ms["evidence"] = 1e3 * (time.perf_counter() - start)
        return source

    def modules(self) -> list:
        """The pipeline's networks (``torch.nn.Module``): matcher, refiner, the estimator's
        module where it has one (the volumetric estimator), PRG."""
        owners = (self.matcher, self.refiner, getattr(self.estimator, "__self__", self.estimator),
                  self.prg)  # fmt: skip
        return [m for m in owners if isinstance(m, torch.nn.Module)]

    def to(self, device) -> PosePipeline:
        """Moves the networks to ``device`` (``"cpu"``, ``"cuda"``, ``"cuda:1"``, a
        ``torch.device``) and returns the pipeline. Only the networks move: each module sends
        its graph batch there and its outputs back, while frames, geometry, evidence
        features, clustering and triangulation stay on the CPU in float64."""
        for module in self.modules():
            module.to(device)
        return self

    def __call__(self, frame: Frame) -> FramePoses:
        """The people of ``frame``: centres, then poses (a frame of fewer than two views
        raises ValueError, see :meth:`centres`)."""
        ms = {}
        source = self._evidence(frame, ms)
        centres, scores, localise_ms = self.centres(frame, source=source)
        out = self.poses_at(frame, centres, scores, source=source)
        out.milliseconds = ms | localise_ms | out.milliseconds
        return out


#: The settings :func:`build_pipeline` reads (``conf/pipeline_defaults.yaml``, shared by
#: mvgnn-eval, mvgnn-infer and mvgnn-bench; the ``pipeline`` config group sets them together).
PIPELINE_KEYS = (
    "matcher", "mmg_checkpoint", "threshold", "refiner", "refiner_checkpoint", "search",
    "estimator", "prg_checkpoint", "person_threshold", "device", "compile",
)  # fmt: skip

#: The refiner classes by name (``refiner``).
REFINERS = {
    "crg": "mvgnn.models.crg.CRGModule",
    "mlp_baseline": "mvgnn.models.mlp_baseline.MLPBaselineModule",
}


def shipped_checkpoint(value: str, default: str, key: str = "checkpoint") -> str:
    """``value`` (the setting ``key``) as a checkpoint path: ``"shipped"`` is the packaged
    ``default`` module, ``"shipped:NAME"`` the packaged module NAME
    (:data:`mvgnn.assets.SHIPPED_CHECKPOINTS`), anything else a path."""
    value = str(value)
    if value == "shipped" or value.startswith("shipped:"):
        from mvgnn.assets import checkpoint_path

        try:
            return str(checkpoint_path(default if value == "shipped" else value[8:]))
        except KeyError as err:
            raise ValueError(f"{key}: {err.args[0]}") from None
    return value


def pipeline_settings(cfg) -> dict:
    """The :func:`build_pipeline` settings of a run's config: its :data:`PIPELINE_KEYS`
    (as ``conf/pipeline_defaults.yaml``, the ``pipeline`` group and the command line set
    them), resolved to plain values."""
    from omegaconf import OmegaConf

    def plain(value):
        return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value

    return {k: plain(cfg[k]) for k in PIPELINE_KEYS if k in cfg}


def build_pipeline(
    settings: Mapping, *, validation_frames: Callable[[], Sequence[Frame]] | None = None
) -> PosePipeline:
    """The pipeline a configuration describes, each stage by name or checkpoint.

    ``settings`` (a mapping or a DictConfig; missing keys take these defaults):

    * ``matcher``: ``learned`` (an MMG, ``mmg_checkpoint``), ``epipolar`` or
      ``ground_truth`` (the baselines).
    * ``threshold``: the clustering threshold in [0, 1]; ``None`` the module's; ``"auto"``
      the one with the best matching F1 on ``validation_frames()`` (synthetic scenes of the
      rig: :meth:`~mvgnn.models.mmg.MMGModule.choose_threshold`).
    * ``refiner`` (``crg`` | ``mlp_baseline``) and ``refiner_checkpoint`` (None: the
      triangulated centres as they are); ``search``: CRG search settings to override.
    * ``estimator``: a spec of :func:`~mvgnn.models.estimators.build_estimator` (default
      ``{"name": "triangulation"}``; None: the pipeline only localises);
      ``prg_checkpoint`` (None: no PRG) and ``person_threshold``.
    * ``device``: where the networks run (default ``cpu``; ``cuda``, ``cuda:N``), see
      :meth:`PosePipeline.to`.
    * ``compile``: ``True`` runs the refiner's scoring network and evidence reads (CRG's,
      the chain's hot spot) through ``torch.compile``
      (:meth:`~mvgnn.models.crg.CentreScorerModule.compile_scorer`: its first frames
      compile); default ``False``.

    A checkpoint may be ``shipped`` / ``shipped:NAME`` (:func:`shipped_checkpoint`).
    Errors name the key that is wrong.
    """
    from mvgnn.models.estimators import build_estimator

    unknown = set(settings) - set(PIPELINE_KEYS)
    if unknown:
        raise ValueError(f"pipeline: unknown keys {sorted(unknown)}; known: {list(PIPELINE_KEYS)}")
    get = settings.get
    compile_networks = get("compile", False)
    if not isinstance(compile_networks, bool):
        raise ValueError(f"compile: {compile_networks!r} is not true or false")
    matcher = _matcher(get("matcher", "learned"), get("mmg_checkpoint"))
    threshold = get("threshold")
    if threshold == "auto":
        if validation_frames is None:
            raise ValueError("threshold: 'auto' needs validation frames of the rig")
        matcher.choose_threshold(list(validation_frames()))
    elif threshold is not None:
        if isinstance(threshold, str) or not 0.0 <= float(threshold) <= 1.0:
            raise ValueError(f"threshold: {threshold!r} is not in [0, 1] (or auto / null)")
        matcher.hparams.threshold = float(threshold)
    refiner = _refiner(get("refiner", "crg"), get("refiner_checkpoint"), get("search"))
    spec = get("estimator", {"name": "triangulation"})
    if spec is not None and not isinstance(spec, (str, Mapping)):
        raise ValueError(f"estimator: {spec!r} is not a name or {{name: ..., ...}}")
    estimator = None if spec is None else build_estimator(_plain(spec))
    prg = None
    if get("prg_checkpoint"):
        if estimator is None:
            raise ValueError("prg_checkpoint: PRG refines initial poses; set an estimator")
        from mvgnn.models.prg import PRGModule

        path = shipped_checkpoint(get("prg_checkpoint"), "prg", "prg_checkpoint")
        prg = PRGModule.load_from_checkpoint(path, map_location="cpu").eval()
        if get("person_threshold") is not None:
            value = get("person_threshold")
            if isinstance(value, str) or not 0.0 <= float(value) <= 1.0:
                raise ValueError(f"person_threshold: {value!r}, expected in [0, 1] (or null)")
            prg.hparams.person_threshold = float(value)
    pipeline = PosePipeline(matcher, estimator, refiner=refiner, prg=prg)
    pipeline.to(pipeline_device(get("device")))
    if compile_networks and refiner is not None:
        refiner.compile_scorer()  # after the move: the compiled code is for that device
    return pipeline


def pipeline_device(value) -> torch.device:
    """The ``device`` setting as a ``torch.device`` (None: the CPU); a device this machine
    does not have is a ValueError naming the key."""
    if value is None:
        return torch.device("cpu")
    try:
        device = torch.device(str(value))
    except (RuntimeError, ValueError) as error:
        raise ValueError(f"device: {value!r} is not a torch device (cpu, cuda, cuda:N)") from error
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device: {value!r}, but this machine has no CUDA device")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(
                f"device: {value!r}, but this machine has {torch.cuda.device_count()} CUDA "
                "device(s)"
            )
    elif device.type != "cpu":
        raise ValueError(f"device: {value!r} is not supported (cpu, cuda, cuda:N)")
    return device


def _plain(node):
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf
    except ImportError:  # pragma: no cover - omegaconf comes with hydra-core
        return node
    if isinstance(node, (DictConfig, ListConfig)):
        return OmegaConf.to_container(node, resolve=True)
    return dict(node) if isinstance(node, Mapping) else node


def _matcher(name: str, checkpoint: str | None):
    from mvgnn.models.mmg import MATCHERS, MMGModule

    if name not in MATCHERS:
        raise ValueError(f"matcher: {name!r} is not one of {MATCHERS}")
    if name == "learned":
        if not checkpoint:
            raise ValueError("mmg_checkpoint: required with matcher=learned (or pick a baseline)")
        module = MMGModule.load_from_checkpoint(
            shipped_checkpoint(checkpoint, "mmg", "mmg_checkpoint")
        )
    else:
        module = MMGModule(matcher=name)
    return module.eval()


def _refiner(name: str, checkpoint: str | None, search: Mapping | None):
    from hydra.utils import get_class

    from mvgnn.models.crg import SEARCH_DEFAULTS, check_search_settings

    if not checkpoint:
        return None
    if name not in REFINERS:
        raise ValueError(f"refiner: {name!r} is not one of {sorted(REFINERS)}")
    path = shipped_checkpoint(checkpoint, name, "refiner_checkpoint")
    module = get_class(REFINERS[name]).load_from_checkpoint(path).eval()
    overrides = {k: v for k, v in (search or {}).items() if v is not None}
    unknown = set(overrides) - set(SEARCH_DEFAULTS)
    if unknown:
        raise ValueError(
            f"search: unknown keys {sorted(unknown)}; known: {sorted(SEARCH_DEFAULTS)}"
        )
    settings = {**module.search_settings, **overrides}
    check_search_settings(settings, "search")
    module.search_settings = settings
    return module
