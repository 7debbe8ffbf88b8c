"""The chain itself: :class:`PosePipeline` (matcher, centre refiner, initial-pose estimator,
PRG) on one frame or a stream, the capture-space check of its centres and the intra-op thread
scope each frame runs in.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterable, Iterator

import torch
from torch import Tensor

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.models.descriptors import frame_features
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.models.prg import fill_missing_joints, joint_height_template, limb_length_template
from mvgnn.pipeline.records import FramePoses
from mvgnn.pipeline.settings import DEFAULT_PIPELINE, preset_settings
from mvgnn.pipeline.threshold import ValidationScenes

#: How far outside its frame's capture space a person's centre may lie (mm) and be kept:
#: a margin for a person at the box's edge whose centre the triangulation places beyond it.
OUTSIDE_SPACE_MM = 500.0


def _in_space(centres: Tensor, space_center, space_size, margin: float) -> Tensor:
    """``[P]`` bool: ``centres [P, 3]`` (mm) within ``margin`` of the box."""
    center = torch.as_tensor(space_center, dtype=centres.dtype).reshape(3)
    half = torch.as_tensor(space_size, dtype=centres.dtype).reshape(3) / 2 + margin
    return ((centres - center).abs() <= half).all(-1)


class PosePipeline:
    """Matcher (+ centre refiner) -> initial-pose estimator (+ PRG), on one frame at a time.

    The frame's evidence features (:func:`~mvgnn.models.descriptors.frame_features`) are
    built once and read by MMG, CRG and PRG alike.

    Each call (:meth:`__call__`, :meth:`centres`, :meth:`poses_at`, each frame of
    :meth:`stream`) runs with ``torch_threads`` intra-op threads and gives the caller's
    setting back when it returns: the graphs of a frame are small, so a second thread costs
    more in hand-offs than it brings (the console scripts set one thread for the whole
    process for the same reason). ``torch.set_num_threads`` is process-wide: a program that
    runs torch in other threads at the same time should pass ``torch_threads=None`` and set
    the threads itself.

    Args:
        matcher: an :class:`~mvgnn.models.mmg.MMGModule` (any matcher mode).
        estimator: ``(frame, centres [P, 3]) -> InitialPoses``; ``None`` for a pipeline
            that only localises people (:meth:`centres`).
        refiner: optional CRG / MLP-Baseline module (``refine(frame, proposals)``).
        prg: optional :class:`~mvgnn.models.prg.PRGModule`.
        torch_threads: intra-op threads each frame runs with (``None``: the caller's).
    """

    def __init__(
        self,
        matcher,
        estimator: Callable[[Frame, Tensor], InitialPoses] | None,
        refiner=None,
        prg=None,
        *,
        torch_threads: int | None = 1,
    ):
        self.matcher = matcher
        self.estimator = estimator
        self.refiner = refiner
        self.prg = prg
        self.torch_threads = _check_threads(torch_threads)
        self.template = joint_height_template()
        self.limb_lengths = limb_length_template()

    @classmethod
    def shipped(
        cls,
        matcher: str | None = None,
        refiner: bool = True,
        prg: bool = True,
        rig: Frame | None = None,
        *,
        preset: str | None = None,
        **settings,
    ) -> PosePipeline:
        """A chain of the modules shipped in :mod:`mvgnn.assets` (trained on synthetic
        Shelf-rig scenes).

        Without ``matcher``: the pipeline preset ``preset`` (default: the default chain,
        :func:`default_settings`; any name of ``conf/pipeline/``), without its centre
        refiner if ``refiner`` is false and without its PRG if ``prg`` is false. ``settings``
        override its keys (:func:`build_pipeline`), e.g. ``compile=False``.

        ``matcher`` ``"mmg"`` (the shipped MMG, with the shipped CRG if ``refiner``) or
        ``"epipolar"`` (no CRG), the triangulation estimator and the shipped PRG if ``prg``:
        the older chains, as they were
        (``settings`` override their keys too).

        ``rig`` (any frame of the user's rig: its cameras and capture space): a threshold
        ``"auto"`` is chosen on 100 synthetic scenes of that rig (:class:`ValidationScenes`,
        cached on disk: :func:`threshold_cache_dir`); the ``"mmg"`` / ``"epipolar"`` chains
        choose theirs so too. Without ``rig`` there are no scenes to choose on, and the
        module's own threshold stands (the one chosen on synthetic Shelf-rig scenes: 0.5 for
        the default chain's MMG, 0.4 for ``"mmg"``, 0.8 for ``"epipolar"``)."""
        from mvgnn.pipeline.build import build_pipeline  # here: build imports this module

        if matcher is not None and preset is not None:
            raise ValueError("PosePipeline.shipped: give a preset or a matcher, not both")
        if matcher is None:
            values = preset_settings(DEFAULT_PIPELINE if preset is None else preset)
            if not refiner:
                values["refiner_checkpoint"] = None
            if not prg:
                values["prg_checkpoint"] = None
        elif matcher not in ("mmg", "epipolar"):
            raise ValueError(f"PosePipeline.shipped: matcher {matcher!r} is not mmg or epipolar")
        else:
            values = {"prg_checkpoint": "shipped" if prg else None}
            if matcher == "epipolar":
                values |= {"matcher": "epipolar", "threshold": 0.8}
            else:
                values |= {"matcher": "learned", "mmg_checkpoint": "shipped"}
                values["refiner_checkpoint"] = "shipped" if refiner else None
            if rig is not None:
                values["threshold"] = "auto"
        values |= settings
        if rig is None:
            if values.get("threshold") == "auto":
                values["threshold"] = None
            return build_pipeline(values)
        return build_pipeline(values, validation_frames=ValidationScenes.of_rig(rig))

    def threads(self) -> contextlib.AbstractContextManager:
        """A context that runs its body with :attr:`torch_threads` intra-op threads and then
        restores the caller's count (nothing to do where they are equal)."""
        return _scoped_threads(self.torch_threads)

    def centres(
        self, frame: Frame, *, source: FeatureSource | None = None
    ) -> tuple[Tensor, Tensor, dict[str, float]]:
        """The person centres ``[P, 3]`` (mm) and scores ``[P]`` of ``frame``, and the
        milliseconds of each localisation stage; ``source``: the frame's evidence features
        where the caller has them (default: built here, timed as ``evidence``).

        A centre more than :data:`OUTSIDE_SPACE_MM` outside the frame's capture space is
        dropped: the space is where people are (given, or what two cameras see), and a
        centre far outside it comes of candidates that do not belong together (a camera
        whose calibration is off puts its rays' crossings hundreds of metres away).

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
        with self.threads(), torch.inference_mode():
            source = self._evidence(frame, ms) if source is None else source
            start = time.perf_counter()
            proposals = self.matcher.localise(frame, source=source)
            ms["localise"] = 1e3 * (time.perf_counter() - start)
            centres, scores = proposals.centres, proposals.scores
            if self.refiner is not None:
                start = time.perf_counter()
                refined = self.refiner.refine(frame, proposals, source=source)
                centres, scores = refined.centres, refined.scores
                ms["refine_centres"] = 1e3 * (time.perf_counter() - start)
        dtype = frame.cameras.dtype
        centres, scores = centres.to(dtype).reshape(-1, 3), scores.to(dtype).reshape(-1)
        inside = _in_space(centres, frame.space_center, frame.space_size, OUTSIDE_SPACE_MM)
        return centres[inside], scores[inside], ms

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
        with self.threads(), torch.inference_mode():
            return self._poses_at(frame, centres, scores, source)

    def _poses_at(self, frame, centres, scores, source) -> FramePoses:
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
            # A joint that one view sees goes on that view's ray; PRG fills the way it was
            # trained to (its ray_fill setting, below).
            start_poses, missing = fill_missing_joints(
                initial.poses.to(dtype),
                centres,
                self.template,
                frame.evidence.joints,
                rays=initial.rays,
                limb_lengths=self.limb_lengths,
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
        owners = (
            self.matcher,
            self.refiner,
            getattr(self.estimator, "__self__", self.estimator),
            self.prg,
        )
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
        with self.threads():
            ms = {}
            source = self._evidence(frame, ms)
            centres, scores, localise_ms = self.centres(frame, source=source)
            out = self.poses_at(frame, centres, scores, source=source)
        out.milliseconds = ms | localise_ms | out.milliseconds
        return out

    def stream(self, frames: Iterable[Frame]) -> Iterator[FramePoses]:
        """The :class:`FramePoses` of each frame of ``frames`` (any iterable: a list, a
        reader, a generator of live frames), one at a time as they come: nothing is held
        from one frame to the next, and the caller's code between two frames runs with its
        own thread setting (see the class docstring)."""
        for frame in frames:
            yield self(frame)


# --- threads ---------------------------------------------------------------------------------


def _check_threads(value, key: str = "torch_threads") -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{key}: {value!r} is not a thread count >= 1 (or null: the caller's)")
    return value


@contextlib.contextmanager
def _scoped_threads(count: int | None):
    """Runs the body with ``count`` intra-op threads (None: as it is) and restores the
    caller's count; a switch costs about a microsecond."""
    before = torch.get_num_threads()
    if count is None or count == before:
        yield
        return
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)
