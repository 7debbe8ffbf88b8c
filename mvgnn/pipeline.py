"""The whole method on one frame: localise people, estimate their initial poses, refine them.

:class:`PosePipeline` chains the stages of the paper (figure 2): a matcher (MMG, or the
epipolar / ground-truth baselines) gives coarse centres, an optional refiner (CRG or the
MLP-Baseline) refines them, an initial-pose estimator (:mod:`mvgnn.models.estimators`) gives
each person's pose and an optional PRG refines it. Every stage is a module the user picked;
the pipeline only passes results along and times each stage.

:func:`build_pipeline` makes one from config keys (:data:`PIPELINE_KEYS`); the default chain
is the pipeline preset ``default`` (``conf/pipeline/default.yaml``, the one place that names
it: :func:`default_settings`). The clustering threshold a chain chooses on synthetic scenes of
the rig (``threshold: auto``) is cached on disk (:func:`threshold_cache_dir`), so building a
chain for a rig a second time loads its modules and nothing more.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import json
import os
import re
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import Tensor

from mvgnn.checkpoints import checkpoint_file, load_module, shipped_checkpoint
from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.models.descriptors import frame_features
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.models.prg import fill_missing_joints, joint_height_template

__all__ = [
    "DEFAULT_PIPELINE",
    "PIPELINE_KEYS",
    "FramePoses",
    "PosePipeline",
    "ValidationScenes",
    "build_pipeline",
    "checkpoint_settings",
    "choose_threshold",
    "default_settings",
    "pipeline_settings",
    "preset_chain",
    "preset_settings",
    "resolve_checkpoints",
    "shipped_checkpoint",
    "threshold_cache_dir",
]

#: How far outside its frame's capture space a person's centre may lie (mm) and be kept:
#: a margin for a person at the box's edge whose centre the triangulation places beyond it.
OUTSIDE_SPACE_MM = 500.0


def _in_space(centres: Tensor, space_center, space_size, margin: float) -> Tensor:
    """``[P]`` bool: ``centres [P, 3]`` (mm) within ``margin`` of the box."""
    center = torch.as_tensor(space_center, dtype=centres.dtype).reshape(3)
    half = torch.as_tensor(space_size, dtype=centres.dtype).reshape(3) / 2 + margin
    return ((centres - center).abs() <= half).all(-1)


#: The pipeline preset every app and :meth:`PosePipeline.shipped` run by default: the file
#: ``conf/pipeline/default.yaml``, which names the chain (its ``defaults`` list).
DEFAULT_PIPELINE = "default"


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
            proposals = self.matcher.localize(frame, source=source)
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


#: The settings :func:`build_pipeline` reads (``conf/pipeline_defaults.yaml``, shared by
#: mvgnn-eval, mvgnn-infer, mvgnn-demo and mvgnn-bench; the ``pipeline`` config group sets
#: them together). ``torch_threads`` is the apps' own key (one thread: their default).
PIPELINE_KEYS = (
    "matcher", "mmg_checkpoint", "threshold", "refiner", "refiner_checkpoint", "search",
    "estimator", "prg_checkpoint", "person_threshold", "device", "compile", "checkpoints",
    "torch_threads",
)  # fmt: skip

#: The refiner classes by name (``refiner``).
REFINERS = {
    "crg": "mvgnn.models.crg.CRGModule",
    "mlp_baseline": "mvgnn.models.mlp_baseline.MLPBaselineModule",
}


# --- presets ---------------------------------------------------------------------------------


def _conf_dir():
    """The Hydra tree as installed (``mvgnn.conf``: ``conf/`` of the repository)."""
    from importlib.resources import files

    return files("mvgnn.conf")


def preset_settings(name: str = DEFAULT_PIPELINE) -> dict:
    """The :func:`build_pipeline` settings of pipeline preset ``name``
    (``conf/pipeline/<name>.yaml`` over ``conf/pipeline_defaults.yaml``): what ``mvgnn-eval
    pipeline=<name>`` composes, without Hydra's global state, so that it works inside and
    outside a Hydra app alike (a preset's ``defaults`` list names other presets, merged
    before its own keys unless ``_self_`` says otherwise)."""
    from omegaconf import OmegaConf

    merged = OmegaConf.merge(
        OmegaConf.create((_conf_dir() / "pipeline_defaults.yaml").read_text()),
        _preset(str(name), ()),
    )
    return {k: _plain(merged[k]) for k in PIPELINE_KEYS if k in merged}


def default_settings() -> dict:
    """The settings of the default chain (preset ``default``, see :data:`DEFAULT_PIPELINE`):
    ``build_pipeline(default_settings(), validation_frames=ValidationScenes.of_rig(frame))``
    is what ``mvgnn-infer`` runs without ``pipeline=...``."""
    return preset_settings(DEFAULT_PIPELINE)


def preset_chain(name: str) -> list[str]:
    """Preset ``name`` and the presets it includes, outermost first (``default`` ->
    ``["default", "realtime_seeded", "realtime"]``): what a poses file records as its
    chain's name."""
    from omegaconf import OmegaConf

    chain, todo = [], [str(name)]
    while todo:
        current = todo.pop(0)
        _preset(current, ())  # checks the name
        chain.append(current)
        node = OmegaConf.create((_conf_dir() / "pipeline" / f"{current}.yaml").read_text())
        todo += [e for e in (node.get("defaults") or []) if e != "_self_" and e not in chain]
    return chain


def _preset(name: str, outer: tuple[str, ...]):
    from omegaconf import OmegaConf

    folder = _conf_dir() / "pipeline"
    known = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))
    if name not in known:
        raise ValueError(f"pipeline: no preset {name!r}; presets: {known}")
    if name in outer:
        raise ValueError(f"pipeline: preset {name!r} includes itself ({' -> '.join(outer)})")
    node = OmegaConf.create((folder / f"{name}.yaml").read_text())
    defaults = list(node.pop("defaults", None) or [])
    if "_self_" not in defaults:  # Hydra's rule: its own keys last
        defaults.append("_self_")
    merged = OmegaConf.create()
    for entry in defaults:
        if entry == "_self_":
            merged = OmegaConf.merge(merged, node)
        elif isinstance(entry, str):
            merged = OmegaConf.merge(merged, _preset(entry, (*outer, name)))
        else:
            raise ValueError(
                f"pipeline: preset {name!r}: defaults entry {entry!r} is not another preset's "
                "name (mvgnn.pipeline.preset_settings reads only those)"
            )
    return merged


# --- checkpoints.yaml ------------------------------------------------------------------------


def _stage_keys(target: str, path: str) -> dict | None:
    """The settings a trained module of class ``target`` sets (None: no stage of the chain)."""
    refiners = {cls: name for name, cls in REFINERS.items()}
    if target == "mvgnn.models.mmg.MMGModule":
        return {"matcher": "learned", "mmg_checkpoint": path}
    if target in refiners:
        return {"refiner": refiners[target], "refiner_checkpoint": path}
    if target == "mvgnn.models.prg.PRGModule":
        return {"prg_checkpoint": path}
    if target == "mvgnn.models.volumetric.VolumetricPoseModule":
        return {"estimator": {"name": "volumetric", "checkpoint": path}}
    return None


def _model_target(stage: str, outer: tuple[str, ...] = ()) -> str | None:
    """The ``_target_`` of model config ``conf/model/<stage>.yaml``, following its
    ``defaults`` list (``crg_fused_seeds`` -> ``crg_fused`` -> ``crg``); None if there is no
    such config."""
    import yaml

    if not re.fullmatch(r"[A-Za-z0-9_.-]+", stage) or stage in outer:
        return None
    file = _conf_dir() / "model" / f"{stage}.yaml"
    if not file.is_file():
        return None
    node = yaml.safe_load(file.read_text()) or {}
    if "_target_" in node:
        return str(node["_target_"])
    for entry in reversed(node.get("defaults") or []):
        if isinstance(entry, str) and entry != "_self_":
            target = _model_target(entry, (*outer, stage))
            if target is not None:
                return target
    return None


def checkpoint_settings(file: str | os.PathLike) -> dict:
    """The :func:`build_pipeline` settings a ``checkpoints.yaml`` gives (``mvgnn-train
    stages=[...]`` writes one into its run directory: stage -> checkpoint path).

    Each entry puts its module into the chain, by the class its stage's model config
    trains (``conf/model/<stage>.yaml`` ``_target_``, so ``crg_fused_seeds`` is a CRG):
    an MMG sets ``matcher: learned`` and ``mmg_checkpoint``; a CRG or MLP-Baseline
    ``refiner`` and ``refiner_checkpoint``; a PRG ``prg_checkpoint``; the volumetric pose
    regressor ``estimator: {name: volumetric, checkpoint: ...}``. A relative path is read
    from the file's folder.

    Raises:
        ValueError: naming ``checkpoints``, the file and the entry: a missing or unreadable
            file, a stage no model config names or that is no stage of the chain (the
            volumetric person detector), a stage that wrote no checkpoint, a path that does
            not exist, two entries for one stage.
    """
    import yaml

    path = Path(file).expanduser()
    where = f"checkpoints: {path}"
    if not path.is_file():
        raise ValueError(f"{where}: no such file (mvgnn-train stages=[...] writes one)")
    try:
        entries = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f"{where}: not readable as YAML ({error})") from None
    if not isinstance(entries, Mapping) or not entries:
        raise ValueError(f"{where}: expected a mapping stage -> checkpoint path, got {entries!r}")
    settings, owner = {}, {}
    for stage, value in entries.items():
        entry = f"{where}: entry {stage!r}"
        target = _model_target(str(stage))
        if target is None:
            raise ValueError(f"{entry}: no model config conf/model/{stage}.yaml names this stage")
        if value is None:
            raise ValueError(f"{entry}: no checkpoint (the stage wrote none)")
        checkpoint = Path(str(value)).expanduser()
        checkpoint = checkpoint if checkpoint.is_absolute() else path.parent / checkpoint
        if not checkpoint.is_file():
            raise ValueError(f"{entry}: {checkpoint} does not exist")
        keys = _stage_keys(target, str(checkpoint))
        if keys is None:
            raise ValueError(f"{entry}: a {target.rsplit('.', 1)[-1]} is no stage of the chain")
        for key in keys:
            if key in owner:
                raise ValueError(f"{entry}: sets {key} as entry {owner[key]!r} does")
            owner[key] = stage
        settings |= keys
    return settings


def resolve_checkpoints(settings: Mapping, keep: Iterable[str] = ()) -> dict:
    """``settings`` with its ``checkpoints`` file (:func:`checkpoint_settings`) put in: the
    file's entries replace the settings' values of the keys they set, except the keys in
    ``keep`` (``pipeline_settings`` keeps those given on the command line); ``checkpoints``
    is then None, so resolving twice changes nothing."""
    values = dict(settings)
    file = values.get("checkpoints")
    if not file:
        return values
    keep = set(keep)
    values |= {k: v for k, v in checkpoint_settings(file).items() if k not in keep}
    values["checkpoints"] = None
    return values


def _command_line_keys(cfg) -> set[str] | None:
    """The top-level keys set on the command line of the run ``cfg`` belongs to (its
    ``hydra.overrides.task``, or the running Hydra job's), None where unknown."""
    overrides = None
    hydra_node = cfg.get("hydra") if hasattr(cfg, "get") else None
    if hydra_node is not None:
        overrides = list(hydra_node.overrides.task)
    else:
        try:
            from hydra.core.hydra_config import HydraConfig
        except ImportError:  # pragma: no cover - hydra-core is a dependency
            return None
        if HydraConfig.initialized():
            job = HydraConfig.get()
            try:  # a Hydra job of this process that ended earlier is not this run
                mine = str(cfg["paths"]["output_dir"]) == str(job.runtime.output_dir)
            except Exception:
                mine = False
            overrides = list(job.overrides.task) if mine else None
    if overrides is None:
        return None
    return {re.split(r"[=.]", o.lstrip("+~"), maxsplit=1)[0] for o in overrides}


def pipeline_settings(cfg, command_line: Iterable[str] | None = None) -> dict:
    """The :func:`build_pipeline` settings of a run's config: its :data:`PIPELINE_KEYS`
    (as ``conf/pipeline_defaults.yaml``, the ``pipeline`` group and the command line set
    them), resolved to plain values.

    A ``checkpoints`` file is put in here (:func:`resolve_checkpoints`): its entries win over
    the config tree's values (``conf/pipeline_defaults.yaml``, the preset, an experiment),
    and a key given on the command line (or a sweep's parameter) wins over the file.
    ``command_line``: those keys where the caller knows them; default: read from the run
    (Hydra's task overrides), else none."""
    from omegaconf import OmegaConf

    def plain(value):
        return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value

    values = {k: plain(cfg[k]) for k in PIPELINE_KEYS if k in cfg}
    if values.get("checkpoints"):
        given = _command_line_keys(cfg) if command_line is None else set(command_line)
        values = resolve_checkpoints(values, keep=given or ())
    return values


# --- the clustering threshold of a rig, cached -----------------------------------------------

#: Bumped whenever the cache entries' meaning changes (what the key holds, the file layout).
THRESHOLD_CACHE_VERSION = 1
CACHE_ENV = "MVGNN_CACHE"


def threshold_cache_dir() -> Path | None:
    """Where chosen thresholds are kept: ``$MVGNN_CACHE`` (``off``: nowhere, no cache), else
    ``$XDG_CACHE_HOME/mvgnn``, else ``~/.cache/mvgnn``; entries go under ``thresholds/``."""
    value = os.environ.get(CACHE_ENV, "").strip()
    if value.lower() == "off":
        return None
    if value:
        return Path(value).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "mvgnn"


@dataclass(frozen=True, eq=False)  # tensors: compare fingerprints, not fields
class ValidationScenes:
    """The synthetic scenes of a rig that ``threshold: auto`` chooses on
    (:func:`~mvgnn.data.synthetic.validation_scenes`: never the test frames), as a
    description: calling it makes the frames, :meth:`fingerprint` says what they depend on
    without making them (the cache key of the threshold chosen on them).

    Attributes:
        cameras: the rig camera ``[V]`` (mm, world -> camera).
        space_center, space_size: the capture box ``[3]`` (mm).
        view_names: the views' labels (None: unnamed).
        num_scenes, seed: how many scenes, drawn from which seed (the data configs' 1).
        sampler, noise_model: a :class:`~mvgnn.data.synthetic.SceneSampler` and a
            :class:`~mvgnn.data.noise.DetectionNoiseModel` (None: the defaults).
    """

    cameras: object
    space_center: object
    space_size: object
    view_names: tuple[str, ...] | None = None
    num_scenes: int = 100
    seed: int = 1
    sampler: object = None
    noise_model: object = None

    @classmethod
    def of_rig(cls, frame: Frame, **kwargs) -> ValidationScenes:
        """The scenes of ``frame``'s rig and capture space (any frame of it)."""
        names = None if frame.view_names is None else tuple(frame.view_names)
        return cls(frame.cameras, frame.space_center, frame.space_size, names, **kwargs)

    @classmethod
    def of_data(cls, datamodule, num_scenes: int = 100) -> ValidationScenes:
        """The scenes ``datamodule.validation_scenes(num_scenes)`` makes: its rig, capture
        space, validation seed, and its own sampler and noise model where it has them."""
        return cls(
            datamodule.rig.cameras, datamodule.space_center, datamodule.space_size,
            tuple(datamodule.view_names), num_scenes,
            getattr(datamodule, "seeds", {}).get("val", 1),
            getattr(datamodule, "sampler", None), getattr(datamodule, "noise_model", None),
        )  # fmt: skip

    def __call__(self) -> list[Frame]:
        from mvgnn.data.synthetic import validation_scenes

        return validation_scenes(
            self.cameras, self.space_center, self.space_size, num_scenes=self.num_scenes,
            seed=self.seed, view_names=self.view_names, sampler=self.sampler,
            noise_model=self.noise_model,
        )  # fmt: skip

    def fingerprint(self) -> dict:
        """Everything the scenes depend on, as plain values (tensors by their digests)."""
        return {name: _fingerprint(getattr(self, name)) for name in self.__dataclass_fields__}


class _Unkeyable(TypeError):
    """A value :func:`_fingerprint` cannot describe reproducibly (then nothing is cached)."""


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _fingerprint(value, _inside: tuple[int, ...] = ()):
    """``value`` as plain JSON values that are equal exactly when the values are (tensors
    and arrays by dtype, shape and a digest of their bytes; objects by class and fields)."""
    import numpy as np

    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return repr(value)  # exact, and NaN-safe
    if isinstance(value, Tensor):
        value = value.detach().cpu().contiguous()
        return ["tensor", str(value.dtype), list(value.shape), _digest(value.numpy().tobytes())]
    if isinstance(value, np.ndarray):
        if value.dtype == object:  # the bytes are pointers
            return ["object array", list(value.shape), _fingerprint(value.tolist(), _inside)]
        value = np.ascontiguousarray(value)
        return ["array", str(value.dtype), list(value.shape), _digest(value.tobytes())]
    if isinstance(value, np.generic):
        return _fingerprint(value.item(), _inside)
    if isinstance(value, (Path, torch.dtype, torch.device)):
        return str(value)
    if id(value) in _inside:
        raise _Unkeyable(f"a cycle through {type(value).__name__}")
    inside = (*_inside, id(value))
    if isinstance(value, Mapping):
        return {str(k): _fingerprint(v, inside) for k, v in sorted(value.items(), key=str)}
    if isinstance(value, (list, tuple)):
        return [_fingerprint(v, inside) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted(json.dumps(_fingerprint(v, inside), sort_keys=True) for v in value)
    kind = type(value)
    if isinstance(value, type) or inspect.isroutine(value):  # a named class or function
        name = f"{getattr(value, '__module__', '')}.{getattr(value, '__qualname__', '')}"
        if "<" in name or inspect.ismethod(value):  # a lambda, a local, a bound method
            raise _Unkeyable(name)
        return ["named", name]
    if hasattr(value, "__dict__"):
        return [f"{kind.__module__}.{kind.__qualname__}", _fingerprint(vars(value), inside)]
    raise _Unkeyable(f"{kind.__module__}.{kind.__qualname__}")


def _code_digest() -> str:
    """A digest of the code and data the scenes and the choice run through (the packages
    data, geometry, metrics, models, nn, skeletons and the shipped pose bank and noise
    model), so that an edited source tree does not reuse a threshold chosen by other code."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    files = []
    for package in ("data", "geometry", "metrics", "models", "nn", "skeletons"):
        files += sorted((root / package).rglob("*.py"))
    files += sorted(p for p in (root / "assets").glob("*.*") if p.suffix in (".npz", ".yaml"))
    for file in files:
        h.update(str(file.relative_to(root)).encode() + b"\0" + file.read_bytes())
    return h.hexdigest()


def _threshold_key(matcher, checkpoint: str | None, scenes) -> tuple[str, dict] | None:
    """The cache key of the threshold ``matcher`` chooses on ``scenes`` (and a readable
    summary), None where the scenes cannot be described (a plain callable: its frames'
    content then, which costs making them)."""
    import mvgnn
    from mvgnn.models.mmg import THRESHOLD_GRID

    try:
        described = scenes.fingerprint() if isinstance(scenes, ValidationScenes) else None
        if described is None:
            described = {"frames": _fingerprint(list(scenes()))}
        hparams = {k: v for k, v in dict(matcher.hparams).items() if k != "threshold"}
        key = {
            "version": THRESHOLD_CACHE_VERSION,
            "mvgnn": mvgnn.__version__,
            "torch": torch.__version__,
            "code": _code_digest(),
            "matcher": _fingerprint(hparams),
            "checkpoint": None if checkpoint is None else _digest(Path(checkpoint).read_bytes()),
            "grid": _fingerprint(list(THRESHOLD_GRID)),
            "scenes": described,
        }
    except _Unkeyable:
        return None
    text = json.dumps(key, sort_keys=True)
    summary = {"matcher": hparams.get("matcher"), "checkpoint": checkpoint}
    return _digest(text.encode()), summary


def _read_threshold(entry: Path) -> float | None:
    """The cached threshold of ``entry``, None if there is none; a corrupt entry is warned
    about (and rewritten by the caller)."""
    from mvgnn.models.mmg import THRESHOLD_GRID

    try:
        text = entry.read_text()
    except (FileNotFoundError, NotADirectoryError):  # not cached yet (the write says why)
        return None
    except OSError as error:
        warnings.warn(f"threshold cache: {entry} unreadable ({error}); choosing again",
                      RuntimeWarning, stacklevel=4)  # fmt: skip
        return None
    try:
        value = json.loads(text)["threshold"]
        if isinstance(value, bool) or not any(float(value) == float(g) for g in THRESHOLD_GRID):
            raise ValueError(f"threshold {value!r} is not of the grid")
        return float(value)
    except (ValueError, KeyError, TypeError) as error:
        warnings.warn(f"threshold cache: {entry} is corrupt ({error}); choosing again and "
                      "rewriting it", RuntimeWarning, stacklevel=4)  # fmt: skip
        return None


def _write_threshold(entry: Path, value: float, summary: dict) -> None:
    """Writes ``entry`` atomically (a temporary file in its folder, then a rename), so that a
    reader, another process included, sees the old entry or the new one, never a part."""
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        record = {"threshold": value, **summary, "written": time.strftime("%Y-%m-%d %H:%M:%S")}
        handle, temporary = tempfile.mkstemp(dir=entry.parent, prefix=entry.stem, suffix=".tmp")
        try:
            with os.fdopen(handle, "w") as out:
                out.write(json.dumps(record, indent=1) + "\n")
            os.replace(temporary, entry)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
            raise
    except OSError as error:
        warnings.warn(f"threshold cache: cannot write {entry} ({error}); set {CACHE_ENV} to a "
                      f"writable folder or to off", RuntimeWarning, stacklevel=4)  # fmt: skip


def choose_threshold(matcher, scenes: Callable[[], Sequence[Frame]], checkpoint: str | None):
    """Sets and returns ``matcher``'s clustering threshold chosen on ``scenes()``
    (:meth:`~mvgnn.models.mmg.MMGModule.choose_threshold`), through the on-disk cache
    (:func:`threshold_cache_dir`): keyed by the scenes (a :class:`ValidationScenes`: its
    rig cameras K, dist, R, t and image sizes, capture space, scene count, seed, sampler and
    noise model; another callable: its frames' content), the matcher's settings and
    checkpoint file (a digest of its bytes), the threshold grid, the versions of the cache,
    mvgnn and torch and a digest of the code."""
    folder = threshold_cache_dir()
    keyed = None if folder is None else _threshold_key(matcher, checkpoint, scenes)
    if keyed is not None:
        entry = folder / "thresholds" / f"{keyed[0]}.json"
        value = _read_threshold(entry)
        if value is not None:
            matcher.hparams.threshold = value
            return value
    value = matcher.choose_threshold(list(scenes()))
    if keyed is not None:
        _write_threshold(entry, value, keyed[1])
    return value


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


# --- building --------------------------------------------------------------------------------


def build_pipeline(
    settings: Mapping, *, validation_frames: Callable[[], Sequence[Frame]] | None = None
) -> PosePipeline:
    """The pipeline a configuration describes, each stage by name or checkpoint.

    ``settings`` (a mapping or a DictConfig; missing keys take these defaults, which are
    not the default chain: that is :func:`default_settings`):

    * ``matcher``: ``learned`` (an MMG, ``mmg_checkpoint``), ``epipolar`` or
      ``ground_truth`` (the baselines).
    * ``threshold``: the clustering threshold in [0, 1]; ``None`` the module's; ``"auto"``
      the one with the best matching F1 on ``validation_frames()`` (synthetic scenes of the
      rig, best a :class:`ValidationScenes`: :func:`choose_threshold`, cached on disk).
    * ``refiner`` (``crg`` | ``mlp_baseline``) and ``refiner_checkpoint`` (None: the
      triangulated centres as they are); ``search``: CRG search settings to override.
    * ``estimator``: a spec of :func:`~mvgnn.models.estimators.build_estimator` (default
      ``{"name": "triangulation"}``; None: the pipeline only localises);
      ``prg_checkpoint`` (None: no PRG) and ``person_threshold``.
    * ``checkpoints``: a ``checkpoints.yaml`` of ``mvgnn-train stages=[...]``, whose entries
      set the keys of their stages (:func:`checkpoint_settings`) over this mapping's
      (:func:`pipeline_settings` lets the command line win).
    * ``device``: where the networks run (default ``cpu``; ``cuda``, ``cuda:N``), see
      :meth:`PosePipeline.to`.
    * ``compile``: ``True`` runs the refiner's scoring network and evidence reads (CRG's,
      the chain's hot spot) through ``torch.compile``
      (:meth:`~mvgnn.models.crg.CentreScorerModule.compile_scorer`: its first frames
      compile; eagerly, after one warning, where compiling does not work); default ``False``.
    * ``torch_threads``: the intra-op threads each frame runs with (default 1; None: the
      caller's), see :class:`PosePipeline`; the build runs with them too.

    A checkpoint is a local file or ``shipped`` / ``shipped:NAME``
    (:func:`~mvgnn.checkpoints.shipped_checkpoint`), loaded by
    :func:`~mvgnn.checkpoints.load_module` (a URL is refused unread).
    Errors name the key that is wrong.
    """
    unknown = set(settings) - set(PIPELINE_KEYS)
    if unknown:
        raise ValueError(f"pipeline: unknown keys {sorted(unknown)}; known: {list(PIPELINE_KEYS)}")
    settings = resolve_checkpoints(settings)
    threads = _check_threads(settings.get("torch_threads", 1))
    with _scoped_threads(threads):
        return _build(settings, validation_frames, threads)


def _build(settings: dict, validation_frames, threads: int | None) -> PosePipeline:
    from mvgnn.models.estimators import build_estimator

    get = settings.get
    compile_networks = get("compile", False)
    if not isinstance(compile_networks, bool):
        raise ValueError(f"compile: {compile_networks!r} is not true or false")
    matcher, matcher_path = _matcher(get("matcher", "learned"), get("mmg_checkpoint"))
    threshold = get("threshold")
    if threshold == "auto":
        if validation_frames is None:
            raise ValueError("threshold: 'auto' needs validation frames of the rig")
        choose_threshold(matcher, validation_frames, matcher_path)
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

        prg = load_module(
            get("prg_checkpoint"), PRGModule, "prg_checkpoint", shipped_default="prg"
        ).eval()
        if get("person_threshold") is not None:
            value = get("person_threshold")
            if isinstance(value, str) or not 0.0 <= float(value) <= 1.0:
                raise ValueError(f"person_threshold: {value!r}, expected in [0, 1] (or null)")
            prg.hparams.person_threshold = float(value)
    pipeline = PosePipeline(matcher, estimator, refiner=refiner, prg=prg, torch_threads=threads)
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
    """The matcher module and the checkpoint file it came from (None: a baseline)."""
    from mvgnn.models.mmg import MATCHERS, MMGModule

    if name not in MATCHERS:
        raise ValueError(f"matcher: {name!r} is not one of {MATCHERS}")
    path = None
    if name == "learned":
        if not checkpoint:
            raise ValueError("mmg_checkpoint: required with matcher=learned (or pick a baseline)")
        path = str(checkpoint_file(checkpoint, "mmg_checkpoint", shipped_default="mmg"))
        module = load_module(path, MMGModule, "mmg_checkpoint")
    else:
        module = MMGModule(matcher=name)
    return module.eval(), path


def _refiner(name: str, checkpoint: str | None, search: Mapping | None):
    from hydra.utils import get_class

    from mvgnn.models.search import SearchSettings

    if not checkpoint:
        return None
    if name not in REFINERS:
        raise ValueError(f"refiner: {name!r} is not one of {sorted(REFINERS)}")
    module = load_module(
        checkpoint, get_class(REFINERS[name]), "refiner_checkpoint", shipped_default=name
    ).eval()
    overrides = {k: v for k, v in (search or {}).items() if v is not None}
    # The checkpoint's settings with the chain's overrides, checked as a whole.
    merged = {**module.search_settings.to_dict(), **overrides}
    module.search_settings = SearchSettings.from_mapping(merged, "search")
    return module
