"""``mvgnn-eval``: score localisation and 3D poses on a data group's test frames
(``conf/eval.yaml``).

``evaluate(cfg)`` is a plain function (tests call it with ``hydra.compose``); ``main`` the
thin ``@hydra.main`` console script. The matcher is a trained MMG checkpoint or one of the
baselines (``matcher=epipolar`` / ``ground_truth``), the optional refiner a trained CRG or
MLP-Baseline checkpoint whose search settings the ``search`` keys override, so each row of
the paper's Table 3 and each point of the search sweep is this one command. With
``estimator`` set (the default), the people found also get poses (the initial estimator, then
a trained PRG if ``prg_checkpoint`` is given): pose AP / mAR / MPJPE before and after PRG and,
on Shelf, PCP3D join ``metrics.json``, and the poses are written to ``predictions.json``
(in the ground truth's joints, through ``pose_mapping`` where they differ).
"""

from __future__ import annotations

import json
import logging

from omegaconf import DictConfig

log = logging.getLogger(__name__)


def evaluate(cfg: DictConfig) -> dict[str, float]:
    """Localisation (and pose) metrics of the configured chain on ``cfg.data``'s test frames;
    written to ``<output_dir>/metrics.json`` with the resolved settings, the poses to
    ``<output_dir>/predictions.json``."""
    import torch
    from hydra.utils import instantiate

    from mvgnn.data.predictions import write_predictions
    from mvgnn.evaluation import localisation_metrics, pose_metrics, with_centre_labels
    from mvgnn.io.run_folder import claim_outputs, writing
    from mvgnn.pipeline import ValidationScenes, build_pipeline, pipeline_settings

    if cfg.get("frames") is not None and int(cfg.frames) < 1:
        raise ValueError(f"frames: {cfg.frames}, expected at least 1 test frame (or null: all)")
    if cfg.get("torch_threads") is not None:
        torch.set_num_threads(int(cfg.torch_threads))
    if cfg.get("seed") is not None:
        torch.manual_seed(int(cfg.seed))
    datamodule = instantiate(cfg.data)
    settings = pipeline_settings(cfg)  # a checkpoints file is put in here
    pipeline = build_pipeline(settings, validation_frames=ValidationScenes.of_data(datamodule))
    out = claim_outputs(
        cfg.paths.output_dir, files=run_outputs(cfg)[0], overwrite=bool(cfg.get("overwrite", False))
    )
    matcher, refiner, estimator = pipeline.matcher, pipeline.refiner, pipeline.estimator
    datamodule.setup("test")
    frames = list(datamodule.test_dataloader().dataset)
    if cfg.get("frames"):
        frames = frames[: int(cfg.frames)]
    if cfg.get("views") is not None:
        frames = [_subset_views(frame, list(cfg.views)) for frame in frames]
    # Labelled once here: both scorers below need the labels and skip labelled frames.
    frames = [with_centre_labels(f) if f.poses is not None else f for f in frames]
    bar = bool(cfg.get("progress", False))
    metrics = localisation_metrics(frames, matcher, refiner, show_progress=bar)
    out.mkdir(parents=True, exist_ok=True)
    if estimator is not None:
        poses = pose_metrics(
            frames,
            pipeline,
            mapping=cfg.get("pose_mapping"),
            oracle_centres=bool(cfg.get("oracle_centres", False)),
            show_progress=bar,
        )
        metrics |= {k: v for k, v in poses.metrics.items() if k != "ms_per_frame"}
        metrics["pose_ms_per_frame"] = poses.metrics["ms_per_frame"]
        joints = frames[0].pose_joints if frames else "canonical15"
        with writing(out / "predictions.json"):
            write_predictions(out / "predictions.json", poses.predictions, joints=joints)
        if poses.pcp is not None:
            log.info("Shelf PCP3D:\n%s", poses.pcp)
    learned = matcher.hparams.matcher == "learned"
    report = {
        "frames": len(frames),
        "matcher": matcher.hparams.matcher,
        "threshold": float(matcher.hparams.threshold),
        "search": None if refiner is None else refiner.search_settings.to_dict(),
        "estimator": None if estimator is None else settings["estimator"],
        "mmg_checkpoint": settings.get("mmg_checkpoint") if learned else None,
        "refiner": None if refiner is None else settings.get("refiner"),
        "refiner_checkpoint": None if refiner is None else settings.get("refiner_checkpoint"),
        "prg_checkpoint": settings.get("prg_checkpoint"),
        "checkpoints": cfg.get("checkpoints"),
        "oracle_centres": bool(cfg.get("oracle_centres", False)),
        "pose_mapping": cfg.get("pose_mapping"),
        "views": None if cfg.get("views") is None else [str(v) for v in cfg.views],
        "metrics": metrics,
    }
    with writing(out / "metrics.json"):
        (out / "metrics.json").write_text(json.dumps(report, indent=2) + "\n")
    keys = ["AP@25", "AP@50", "AP@100", "AP@150", "mAP", "mAR", "MPJPE", "match_f1"]
    log.info("%d frames: %s", len(frames), ", ".join(f"{k} {metrics[k]:.2f}" for k in keys))
    if refiner is not None:
        log.info("CRG queries per frame: %.0f", metrics["queries_per_frame"])
    if estimator is not None:
        keys = ["pose/mAP", "pose/mAR", "pose/MPJPE", "initial/MPJPE"]
        log.info("poses: %s", ", ".join(f"{k} {metrics[k]:.2f}" for k in keys))
    return metrics


def run_outputs(cfg) -> tuple[list[str], list[str]]:
    """The files and folders ``evaluate`` writes into its run folder."""
    return ["metrics.json", "predictions.json"], []


def _subset_views(frame, views: list):
    """The frame seen by ``views`` only (view names or indices, in that order): the same
    scene with fewer cameras, for a model trained on more (paper Table A1)."""
    names = frame.view_names or [str(v) for v in range(frame.num_views)]
    indices = []
    for view in views:
        if isinstance(view, int) and 0 <= view < frame.num_views:
            indices.append(view)
        elif str(view) in names:
            indices.append(names.index(str(view)))
        else:
            raise ValueError(f"views: {view!r} is not a view of the data (views: {names})")
    if len(indices) < 2:
        raise ValueError(f"views: {views} leaves fewer than 2 views")
    return frame.subset_views(indices)


def main() -> None:
    from mvgnn.cli import run_app

    def _run(cfg: DictConfig) -> float:
        return evaluate(cfg)["mAP"]

    run_app("eval", _run, outputs=run_outputs)


if __name__ == "__main__":
    main()
