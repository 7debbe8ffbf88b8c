"""``mvgnn-infer``: 3D poses of a user's own sequence (``conf/infer.yaml``).

A calibration (any format :func:`~mvgnn.data.readers.read_rig` reads, or a shipped rig name;
``rig_image_size`` for formats that do not store it) and 2D detections
(:func:`~mvgnn.data.readers.open_detections`: the mvgnn detections JSON, OpenPose-format JSON
folders in BODY_25, COCO-18, Halpe-26 or COCO-WholeBody, MMPose predictions) in; ``poses.json``
(:mod:`mvgnn.io.poses`, version 2: source frame numbers, the views of each frame, per person an
id, a score, joints in ``output_skeleton`` with ``null`` where not found and a confidence each,
and what chain produced it) and pictures out. The chain is the ``pipeline`` config (by
default the best shipped one). Frames are read, estimated and written one at a time: memory
stays flat over any length. A camera missing a frame, or one unreadable frame file, drops that
view from that frame with a warning; an error leaves no output half-written.

``infer(cfg)`` is a plain function; ``main`` the console script.
"""

from __future__ import annotations

import hashlib
import logging
import shutil
import time
import warnings
from collections.abc import Mapping
from pathlib import Path

from omegaconf import DictConfig

from mvgnn.skeletons import get_skeleton

log = logging.getLogger(__name__)

#: The first frames that run the chain count as warm-up (``torch.compile`` compiles there);
#: the per-stage medians are over the frames after them.
WARMUP_FRAMES = 3
#: At most this many per-frame problems are warned one by one; the summary counts them all.
SHOWN_PROBLEMS = 10
#: The checkpoint settings whose files the poses file names with their SHA-256.
CHECKPOINT_KEYS = ("mmg_checkpoint", "refiner_checkpoint", "prg_checkpoint")


def infer(cfg: DictConfig) -> dict:
    """Run the configured chain over every frame of ``cfg.detections`` and write
    ``<output_dir>/<cfg.output>`` and ``<output_dir>/pictures/``.

    Returns a summary: ``frames``; ``empty_frames`` (no one found); ``few_view_frames``
    (fewer than two views had detections: nothing can be triangulated); ``problems`` (views
    dropped from frames); ``people_per_frame`` (mean); ``ms_per_frame`` (the median of each
    stage and of the total, over the frames after the warm-up); ``warmup_s`` (the first
    frames, where ``torch.compile`` compiles) and ``setup_s`` (reading the rig, building the
    chain); ``poses`` (the written path) and ``pictures`` (the PNG paths).
    """
    import numpy as np
    import torch

    from mvgnn.data.readers import open_detections
    from mvgnn.data.user_frames import UserFrames
    from mvgnn.evaluation import progress
    from mvgnn.io.poses import PosesWriter
    from mvgnn.io.run_folder import claim_outputs
    from mvgnn.pipeline import ValidationScenes, build_pipeline, pipeline_settings

    started = time.perf_counter()
    count, image_size = _checked_settings(cfg)
    output_dir = Path(cfg.paths.output_dir)
    output, pictures_dir = _checked_outputs(cfg, output_dir, count)
    files, folders = run_outputs(cfg)
    claim_outputs(output_dir, files=files, folders=folders,
                  overwrite=bool(cfg.get("overwrite", False)))  # fmt: skip
    if cfg.get("torch_threads") is not None:
        torch.set_num_threads(int(cfg.torch_threads))
    stream = open_detections(str(cfg.detections), skeleton=cfg.get("skeleton"))
    if len(stream) == 0:
        raise ValueError(f"detections: {cfg.detections} holds no frames")
    space = [cfg.get("space_center"), cfg.get("space_size")]
    user = UserFrames(
        str(cfg.rig), stream, rig_image_size=image_size, min_score=float(cfg.min_score),
        space_center=None if space[0] is None else list(space[0]),
        space_size=None if space[1] is None else list(space[1]),
    )  # fmt: skip
    settings = pipeline_settings(cfg)
    pipeline = build_pipeline(
        settings,
        validation_frames=ValidationScenes(
            user.cameras, user.space_center, user.space_size, view_names=tuple(user.names)
        ),
    )
    mapping = _OutputMapping(
        str(cfg.output_skeleton), estimated=pipeline.prg is not None,
        detector=stream.skeleton, min_score=float(cfg.min_score),
    )  # fmt: skip
    fps = cfg.get("fps") if cfg.get("fps") is not None else stream.fps
    header = {
        "mapping": mapping.name,
        **mapping.header,
        "fps": None if fps is None else float(fps),
        "chain": _chain(cfg, settings, pipeline),
        "source": {"detections": str(cfg.detections), "detections_skeleton": stream.skeleton,
                   "rig": str(cfg.rig), "views": list(user.names)},
    }  # fmt: skip
    chosen = set(np.linspace(0, len(stream) - 1, min(count, len(stream))).round().astype(int))
    output.parent.mkdir(parents=True, exist_ok=True)
    staging = output_dir / f".pictures-{output.name}.tmp"
    shutil.rmtree(staging, ignore_errors=True)
    counts = {"frames": 0, "empty_frames": 0, "few_view_frames": 0, "problems": 0, "people": 0}
    timings: dict[str, list[float]] = {}
    warmup_s, ran, drawn = 0.0, 0, []
    setup_s = time.perf_counter() - started
    try:
        with PosesWriter(output, mapping.skeleton, header) as writer:
            frames = progress(stream, "frames", bool(cfg.get("progress", False)))
            for position, detected in enumerate(frames):
                _warn_problems(detected.problems, counts)
                frame = user.frame(detected.number, detected.people, detected.candidates)
                counts["frames"] += 1
                if frame.num_views < 2:
                    counts["few_view_frames"] += 1
                    counts["empty_frames"] += 1
                    writer.write(detected.number, frame.view_names, *mapping.empty())
                    continue
                start = time.perf_counter()
                found = pipeline(frame)
                if ran < WARMUP_FRAMES:
                    warmup_s += time.perf_counter() - start
                else:
                    for stage, ms in found.milliseconds.items():
                        timings.setdefault(stage, []).append(ms)
                    timings.setdefault("total", []).append(sum(found.milliseconds.values()))
                ran += 1
                counts["people"] += len(found.poses)
                counts["empty_frames"] += len(found.poses) == 0
                writer.write(detected.number, frame.view_names,
                             *mapping(found, frame, detected.people))  # fmt: skip
                if position in chosen:
                    drawn += _picture(staging, frame, found, cfg.evidence)
            summary = _summary(counts, timings, warmup_s, setup_s, user)
            writer.close(summary)
        pictures = _publish_pictures(staging, pictures_dir, drawn)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    _report(summary, stream, user, output)
    return summary | {"poses": str(output), "pictures": [str(p) for p in pictures]}


def _checked_settings(cfg) -> tuple[int, tuple[int, int] | None]:
    """The picture count and the rig's image size, and the other settings checked before
    anything is read or written: a bad setting must not cost the user a whole run."""
    from mvgnn.skeletons import SkeletonError, output_mapping
    from mvgnn.viz import EVIDENCE_MODES

    if cfg.get("evidence") not in EVIDENCE_MODES:
        raise ValueError(f"evidence: {cfg.evidence!r} is not one of {EVIDENCE_MODES}")
    count = int(cfg.get("pictures", 0))
    if count < 0:
        raise ValueError(f"pictures: {cfg.pictures} frames to draw; expected >= 0")
    name = str(cfg.output)
    if not name or name.endswith(("/", "\\")) or name in (".", ".."):
        raise ValueError(f"output: {name!r} is not a file name (e.g. poses.json)")
    if cfg.get("fps") is not None and not float(cfg.fps) > 0:
        raise ValueError(f"fps: {cfg.fps}, expected a positive frame rate (or null)")
    try:
        output_mapping(str(cfg.output_skeleton))
    except SkeletonError as error:
        raise ValueError(f"output_skeleton: {error}") from None
    return count, _image_size(cfg.get("rig_image_size"))


def _checked_outputs(cfg, output_dir: Path, count: int) -> tuple[Path, Path]:
    """The poses path and the pictures folder, checked before anything is read (the poses
    file is opened, so proved writable, before the chain runs)."""
    output = output_dir / str(cfg.output)
    if output.is_dir():
        raise ValueError(f"output: {output} is a folder, expected a file to write the poses to")
    pictures = output_dir / "pictures"
    if count and pictures.exists() and not pictures.is_dir():
        raise ValueError(f"pictures: {pictures} is a file, expected a folder for the pictures")
    return output, pictures


def _image_size(value):
    if value is None:
        return None
    size = list(value)
    if len(size) != 2 or not all(float(v) > 0 and float(v) == int(v) for v in size):
        raise ValueError(f"rig_image_size: {size}, expected [width, height] in pixels")
    return (int(size[0]), int(size[1]))


class _OutputMapping:
    """The estimators' canonical15 poses as ``skeleton``'s, every output joint's confidence
    the lowest of the canonical joints it is made from (read off the mapping by NaN
    propagation).

    A joint no detection showed (``FramePoses.missing``) is PRG's estimate from the rest of
    the body where a PRG ran, listed as ``unseen``; without PRG it is only a placeholder (its
    nearest found joint) and is written as not found (NaN, confidence 0). A joint of
    ``skeleton`` that canonical15 cannot make (the nose of COCO-17, the feet of BODY_25) but
    the ``detector``'s skeleton has is triangulated from the detections
    (:class:`~mvgnn.models.detector_joints.DetectorJoints`), else not found."""

    def __init__(self, skeleton: str, estimated: bool = True, detector: str | None = None,
                 min_score: float = 0.05):  # fmt: skip
        import numpy as np

        from mvgnn.models.prg import joint_height_template
        from mvgnn.skeletons import output_mapping

        self.estimated = bool(estimated)
        self.filled, self.detector = {}, None
        self.mapping = output_mapping(skeleton)
        self.skeleton = get_skeleton(skeleton).name
        self.name = None if self.mapping is None else self.mapping.name
        num_out = get_skeleton(skeleton).num_joints
        if self.mapping is None:
            self.depends = np.eye(num_out, dtype=bool)
            return
        # A plausible body (a standing template) keeps the head constructions well defined.
        base = np.asarray(_standing_pose(joint_height_template()), dtype=np.float64)
        self.depends = np.zeros((num_out, base.shape[0]), dtype=bool)
        with np.errstate(invalid="ignore", divide="ignore"):
            always = ~np.isfinite(self._map(base[None]))[0].all(-1)
            for j in range(base.shape[0]):
                probe = base.copy()
                probe[j] = np.nan
                self.depends[:, j] = ~np.isfinite(self._map(probe[None]))[0].all(-1)
        self.depends[always] = True  # never made: confidence 0
        # The joints canonical15 cannot make that the detector gives: triangulated from it.
        target = get_skeleton(skeleton)
        source = get_skeleton(detector) if detector is not None else None
        if source is None or source.name == "canonical15":
            return
        self.filled = {
            j: source.index(target.joints[j])
            for j in np.flatnonzero(always).tolist()
            if target.joints[j] in source.joints
        }
        if self.filled:
            from mvgnn.models.detector_joints import DetectorJoints

            self.detector = DetectorJoints(source.name, min_score=min_score)

    def _map(self, poses):
        import numpy as np

        if self.mapping is None:
            return poses
        return np.asarray(self.mapping(poses), dtype=np.float64)

    @property
    def header(self) -> dict:
        """What the poses file says of the joints triangulated from the detections."""
        if not self.filled:
            return {}
        joints = get_skeleton(self.skeleton).joints
        return {"detector_joints": {"skeleton": self.detector.skeleton.name,
                                    "joints": [joints[j] for j in self.filled]}}  # fmt: skip

    def __call__(self, found, frame=None, people=None):
        """``(poses [P, J, 3], scores [P], confidence [P, J], ids, unseen [P, J])`` of the
        people ``found`` in ``frame``; ``people``: its detections by camera name, for the
        joints triangulated from them."""
        import numpy as np

        if len(found.poses) == 0:
            return *self.empty(), None, np.zeros((0, self.depends.shape[0]), dtype=bool)
        poses = found.poses.double().numpy().copy()
        missing = found.missing.numpy()
        confidence = found.joint_confidence.double().clamp(0, 1).numpy()
        if not self.estimated:
            poses[missing] = np.nan
            confidence = confidence * ~missing
        unseen = (missing[:, None, :] & self.depends[None]).any(-1)  # [P, J_out]
        with np.errstate(invalid="ignore", divide="ignore"):
            out = self._map(poses).reshape(len(poses), -1, 3)
        out_conf = np.where(self.depends[None], confidence[:, None, :], np.inf).min(-1)
        out_conf = np.where(np.isfinite(out).all(-1), out_conf, 0.0)
        out_conf = np.where(np.isfinite(out_conf), out_conf, 0.0)
        if self.detector is not None and frame is not None and people is not None:
            extra, extra_conf = self.detector(
                found.poses.double().numpy(), frame.cameras,
                [people[name] for name in frame.view_names],
            )  # fmt: skip
            for j, k in self.filled.items():
                out[:, j], out_conf[:, j] = extra[:, k], extra_conf[:, k]
        unseen &= np.isfinite(out).all(-1)
        return out, found.scores.double().numpy(), out_conf, None, unseen

    def empty(self):
        import numpy as np

        num = self.depends.shape[0]
        return np.zeros((0, num, 3)), np.zeros(0), np.zeros((0, num))


def _standing_pose(template):
    """A canonical15 pose from :func:`~mvgnn.models.prg.joint_height_template` heights
    (mm): joints spread sideways so that no two coincide."""
    import numpy as np

    heights = np.asarray(template, dtype=np.float64).reshape(-1)
    side = np.zeros_like(heights)
    side[3:9], side[9:15] = 200.0, -200.0  # left (+y) and right (-y) joints
    forward = np.zeros_like(heights)
    forward[1] = 60.0  # the head centre sits forward of the shoulders
    return np.stack([forward, side, heights], axis=1)


def _chain(cfg, settings: Mapping, pipeline) -> dict:
    """What produced the poses: the pipeline preset's name and the presets it includes
    (``default`` -> ``realtime_seeded`` -> ``realtime``), its settings, the threshold used,
    each checkpoint's file and SHA-256."""
    from mvgnn.pipeline import preset_chain, shipped_checkpoint

    name, presets = None, []
    try:
        from hydra.core.hydra_config import HydraConfig

        name = HydraConfig.get().runtime.choices.get("pipeline")
    except (ImportError, ValueError):  # not inside a Hydra app
        name = None
    if name not in (None, "null"):
        presets = preset_chain(name)
    checkpoints = {}
    for key in CHECKPOINT_KEYS:
        value = settings.get(key)
        if value:
            default = settings.get("refiner", "crg") if key == "refiner_checkpoint" else key[:3]
            checkpoints[key] = _file_digest(shipped_checkpoint(value, default, key))
    estimator = settings.get("estimator") or {}
    if isinstance(estimator, Mapping) and estimator.get("checkpoint"):
        checkpoints["estimator"] = _file_digest(
            # A _target_ form names no estimator: the one that takes a checkpoint is volumetric.
            shipped_checkpoint(
                estimator["checkpoint"], estimator.get("name") or "volumetric", "estimator"
            )
        )
    threshold = getattr(getattr(pipeline.matcher, "hparams", None), "threshold", None)
    return {"pipeline": name, "presets": presets,
            "threshold": None if threshold is None else float(threshold),
            "checkpoints": checkpoints, "settings": _plain(settings)}  # fmt: skip


def _plain(value):
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value if value is None or isinstance(value, bool | int | float | str) else str(value)


def _file_digest(path) -> dict:
    path = Path(path)
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return {"file": str(path), "sha256": digest.hexdigest()}


def _warn_problems(problems, counts: dict) -> None:
    for problem in problems:
        counts["problems"] += 1
        if counts["problems"] <= SHOWN_PROBLEMS:
            warnings.warn(f"{problem}; that view is left out of the frame", stacklevel=3)
        elif counts["problems"] == SHOWN_PROBLEMS + 1:
            warnings.warn("more views were left out of frames; the summary counts them",
                          stacklevel=3)  # fmt: skip


def _picture(folder: Path, frame, found, evidence) -> list[Path]:
    from mvgnn.io.run_folder import writing
    from mvgnn.viz import plot_found

    stem = folder / f"frame_{frame.index:06d}"
    with writing(f"{stem}_*.png"):
        return list(
            plot_found(stem, frame, found, evidence=evidence,
                       title=f"frame {frame.index}: {len(found.poses)} found")
        )  # fmt: skip


def _publish_pictures(staging: Path, folder: Path, drawn: list[Path]) -> list[Path]:
    """Move this run's pictures into ``folder``, replacing an earlier run's, so that the
    folder never mixes two runs."""
    if not drawn:
        shutil.rmtree(staging, ignore_errors=True)
        return []
    shutil.rmtree(folder, ignore_errors=True)
    staging.rename(folder)
    return [folder / p.name for p in drawn]


def _summary(counts: dict, timings: dict, warmup_s: float, setup_s: float, user) -> dict:
    import numpy as np

    frames = counts["frames"]
    return {
        "frames": frames,
        "empty_frames": counts["empty_frames"],
        "few_view_frames": counts["few_view_frames"],
        "problems": counts["problems"],
        "joints_outside_images": user.dropped,
        "people_per_frame": counts["people"] / frames if frames else 0.0,
        "ms_per_frame": {stage: float(np.median(v)) for stage, v in timings.items()},
        "timed_frames": len(timings.get("total", [])),
        "warmup_s": warmup_s,
        "setup_s": setup_s,
    }


def _report(summary: dict, stream, user, output: Path) -> None:
    if user.outside_warning():
        warnings.warn(user.outside_warning(), stacklevel=3)
    frames, empty = summary["frames"], summary["empty_frames"]
    if frames and empty > frames / 2:
        warnings.warn(
            f"{stream.source}: no one was found in {empty} of {frames} frames; check that the "
            "views are named as the calibration's cameras, that the calibration is in "
            "millimetres and that the detections are in pixels",
            stacklevel=3,
        )
    ms = summary["ms_per_frame"]
    stages = ", ".join(f"{k} {v:.1f}" for k, v in ms.items() if k != "total")
    log.info(
        "%d frames (%d with no one found, %d with fewer than 2 views, %d views left out), "
        "%.1f people per frame; %.1f ms per frame (median of %d frames: %s); warm-up %.1f s "
        "(the first %d frames), setup %.1f s; poses: %s",
        frames, empty, summary["few_view_frames"], summary["problems"],
        summary["people_per_frame"], ms.get("total", float("nan")), summary["timed_frames"],
        stages, summary["warmup_s"], min(WARMUP_FRAMES, frames), summary["setup_s"], output,
    )  # fmt: skip


def run_outputs(cfg) -> tuple[list[str], list[str]]:
    """The files and folders ``infer`` writes into its run folder."""
    return [str(cfg.output)], ["pictures"]


def main() -> None:
    from mvgnn.cli import run_app

    run_app("infer", infer, outputs=run_outputs)


if __name__ == "__main__":
    main()
