"""``mvgnn-infer``: 3D poses of a user's own sequence (``conf/infer.yaml``).

A calibration file (any format :func:`~mvgnn.data.readers.read_rig` reads, or a shipped rig
name) and a detections file (:mod:`mvgnn.data.readers.detections`: the mvgnn JSON, or
OpenPose ``--write_json`` folders) in; ``poses.json`` (the
:mod:`~mvgnn.data.predictions` layout: canonical15 joints, mm, world frame, a score per
person and a confidence per joint) and pictures out. The chain is the ``pipeline`` config
(default: Epi matching, the triangulation estimator and the shipped PRG, the clustering
threshold chosen on synthetic scenes of the user's rig). ``infer(cfg)`` is a plain function;
``main`` the ``@hydra.main`` console script.
"""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig

log = logging.getLogger(__name__)


def infer(cfg: DictConfig) -> dict:
    """Run the configured chain over every frame of ``cfg.detections``; write
    ``<output_dir>/<cfg.output>`` and ``<output_dir>/pictures/``. Returns a summary:
    ``frames``, ``people_per_frame`` (mean), ``ms_per_frame`` (mean, per stage and total),
    ``poses`` (the written path) and ``pictures`` (the PNG paths)."""
    import numpy as np
    import torch

    from mvgnn.data.predictions import FramePredictions, write_predictions
    from mvgnn.data.synthetic import validation_scenes
    from mvgnn.data.user_frames import load_user_frames
    from mvgnn.evaluation import progress
    from mvgnn.pipeline import build_pipeline, pipeline_settings
    from mvgnn.plots import EVIDENCE_MODES

    # Checked before the chain runs: a bad picture setting must not cost the user a whole run.
    if cfg.get("evidence") not in EVIDENCE_MODES:
        raise ValueError(f"evidence: {cfg.evidence!r} is not one of {EVIDENCE_MODES}")
    if int(cfg.get("pictures", 0)) < 0:
        raise ValueError(f"pictures: {cfg.pictures} frames to draw; expected >= 0")
    if cfg.get("torch_threads") is not None:
        torch.set_num_threads(int(cfg.torch_threads))
    space = [cfg.get("space_center"), cfg.get("space_size")]
    space = [None if s is None else list(s) for s in space]
    frames = load_user_frames(
        str(cfg.rig), str(cfg.detections), min_score=float(cfg.min_score),
        space_center=space[0], space_size=space[1],
    )  # fmt: skip
    if not frames:
        raise ValueError(f"detections: {cfg.detections} holds no frames")
    first = frames[0]
    pipeline = build_pipeline(
        pipeline_settings(cfg),
        validation_frames=lambda: validation_scenes(
            first.cameras, first.space_center, first.space_size, view_names=first.view_names
        ),
    )
    results, timings = [], {}
    for frame in progress(frames, "frames", bool(cfg.get("progress", False))):
        out = pipeline(frame)
        results.append(out)
        for stage, ms in out.milliseconds.items():
            timings.setdefault(stage, []).append(ms)
    output_dir = Path(cfg.paths.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    entries = [
        FramePredictions(
            int(frame.index), out.poses.double().numpy(), out.scores.double().numpy(),
            out.joint_confidence.double().clamp(0, 1).numpy(),
        )
        for frame, out in zip(frames, results, strict=True)
    ]  # fmt: skip
    poses_path = write_predictions(
        output_dir / str(cfg.output), entries, joints=first.evidence.joints
    )
    pictures = _pictures(frames, results, output_dir / "pictures", int(cfg.pictures), cfg.evidence)
    ms = {stage: float(np.mean(v)) for stage, v in timings.items()}
    summary = {
        "frames": len(frames),
        "people_per_frame": float(np.mean([len(r.poses) for r in results])),
        "ms_per_frame": ms | {"total": float(sum(ms.values()))},
        "poses": str(poses_path),
        "pictures": [str(p) for p in pictures],
    }
    log.info(
        "%d frames, %.1f people per frame, %.1f ms per frame (%s); poses: %s",
        summary["frames"], summary["people_per_frame"], summary["ms_per_frame"]["total"],
        ", ".join(f"{k} {v:.1f}" for k, v in ms.items()), poses_path,
    )  # fmt: skip
    return summary


def _pictures(frames, results, folder: Path, count: int, evidence) -> list[Path]:
    """The 3D scene and the per-view reprojections of ``count`` frames, evenly spaced."""
    import numpy as np

    from mvgnn.plots import plot_found

    if count == 0:
        return []
    chosen = np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(int)
    written = []
    for k in sorted(set(chosen.tolist())):
        frame, out = frames[k], results[k]
        written += plot_found(
            folder / f"frame_{frame.index:06d}", frame, out, evidence=evidence,
            title=f"frame {frame.index}: {len(out.poses)} found",
        )  # fmt: skip
    return written


def main() -> None:
    import hydra

    @hydra.main(version_base="1.3", config_path="pkg://mvgnn.conf", config_name="infer")
    def _run(cfg: DictConfig) -> None:
        infer(cfg)

    _run()


if __name__ == "__main__":
    main()
