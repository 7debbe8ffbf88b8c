"""``mvgnn-demo``: the README's main job (``conf/demo.yaml``), a Hydra app.

1. Embedded default (nothing outside the package): real motion-capture poses from the
   shipped pose bank are placed in the shipped Shelf rig's space by the scene sampler,
   projected through its 5 real cameras with pixel noise and outlier views, then triangulated
   back (weighted DLT and the robust variant); MPJPE and PCP3D against the known truth (on
   Shelf-14 joints, 4D-Association's head mapping) are printed.
2. The default chain (``conf/pipeline/default.yaml``; any ``pipeline=...`` and chain key as
   in ``mvgnn-eval``) with the shipped trained modules (``mvgnn/assets/checkpoints``) on
   synthetic Shelf-rig test scenes (noise-model detections): pose AP / MPJPE before and after
   PRG.
3. When the real data is found (``$MVGNN_DATA``, default ``../shared/data``): the projected
   Shelf ground truth against the real OpenPose candidates, the reference check of the
   Shelf scorer on 4D-Association's own output (PCP 96.3 expected), and the same chain on the
   301 real frames (PCP3D).

Pictures of one synthetic scene and one real frame go to ``<run dir>/pictures``. With
``train=true`` the chain's modules are first retrained (``mvgnn-train
experiment=<train_experiment>``, into ``<run dir>/train``) and used in place of the shipped
ones (its ``checkpoints.yaml`` as the chain's ``checkpoints``).
``demo(cfg)`` is a plain function (tests call it on a composed config); ``main`` the
``@hydra.main`` console script.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

log = logging.getLogger(__name__)


def synthetic_demo(num_people: int, noise_px: float, outlier_rate: float, seed: int) -> None:
    import torch

    from mvgnn.data.readers import load_shipped_rig
    from mvgnn.data.synthetic import SceneSampler, capture_space_from_cameras
    from mvgnn.geometry import project, triangulate, triangulate_robust
    from mvgnn.metrics import shelf_pcp3d
    from mvgnn.skeletons import get_mapping

    rig = load_shipped_rig("shelf", dtype=torch.float64)
    print(f"Shipped rig: {rig}")
    rng = np.random.default_rng(seed)
    center, size = capture_space_from_cameras(rig.cameras)
    sampler = SceneSampler(
        rig.cameras, space_center=center, space_size=size, min_people=num_people,
        max_people=num_people, min_distance=1000.0,
    )  # fmt: skip
    scene = sampler.sample(rng)  # canonical15 poses from the shipped bank
    to_shelf = get_mapping("canonical15_to_shelf14_4da")
    people = to_shelf(scene.poses.double().numpy())  # [P, 14, 3] mm
    points = torch.from_numpy(people.reshape(-1, 3))
    pixels = project(points, rig.cameras)  # [V, P*14, 2]
    noisy = pixels + torch.from_numpy(rng.normal(0, noise_px, pixels.shape))
    outlier = torch.from_numpy(rng.random(pixels.shape[:2]) < outlier_rate)
    noisy[outlier] += torch.from_numpy(rng.uniform(60, 150, (int(outlier.sum()), 2)))
    size = rig.cameras.image_size.to(pixels.dtype)[:, None, :]
    visible = ((pixels >= 0) & (pixels < size)).all(-1)

    start = time.perf_counter()
    dlt = triangulate(noisy, rig.cameras, mask=visible).points
    robust = triangulate_robust(noisy, rig.cameras, mask=visible, threshold=20.0).points
    elapsed_ms = (time.perf_counter() - start) * 1e3
    print(
        f"{num_people} people (shipped pose bank) x 14 joints through {len(rig)} views, "
        f"{noise_px:g} px noise, "
        f"{outlier.float().mean():.0%} outlier observations (60-150 px off)"
    )
    truth = [dict(enumerate(people))]
    for name, estimate in (("weighted DLT", dlt), ("robust (outlier views dropped)", robust)):
        est = estimate.numpy().reshape(num_people, 14, 3)
        mpjpe = np.nanmean(np.linalg.norm(est - people, axis=-1))
        pcp = shelf_pcp3d([est], truth, average_over=range(num_people))
        print(f"  {name:<31} MPJPE {mpjpe:6.1f} mm   PCP3D {pcp.average:5.1f} %")
    print(f"  (both triangulations: {elapsed_ms:.1f} ms)")


def chain_demo(num_scenes: int, settings: dict, label: str, pictures: Path | None) -> None:
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.evaluation import pose_metrics
    from mvgnn.pipeline import ValidationScenes, build_pipeline

    data = SyntheticDataModule("shelf", test_size=num_scenes)
    frames = [data.dataset("test").frame(i) for i in range(num_scenes)]
    pipeline = build_pipeline(settings, validation_frames=ValidationScenes.of_data(data))
    result = pose_metrics(frames, pipeline)
    m = result.metrics
    print(
        f"{label} {_describe(pipeline)} on {num_scenes} synthetic Shelf-rig scenes "
        f"(noise-model detections): pose mAP {m['pose/mAP']:.1f} (before PRG "
        f"{m['initial/mAP']:.1f}), MPJPE {m['pose/MPJPE']:.1f} mm (before PRG "
        f"{m['initial/MPJPE']:.1f}), {m['ms_per_frame']:.0f} ms per frame"
    )
    if pictures is not None:
        _draw(pictures / "synthetic", frames[0], pipeline(frames[0]))


def _describe(pipeline) -> str:
    """``MMG + CRG + triangulation + PRG`` and the like: the stages of ``pipeline``."""
    matcher = {"learned": "MMG", "epipolar": "Epi", "ground_truth": "GT matching"}
    stages = [matcher.get(pipeline.matcher.hparams.matcher, pipeline.matcher.hparams.matcher)]
    if pipeline.refiner is not None:
        stages.append("CRG" if type(pipeline.refiner).__name__ == "CRGModule" else "MLP-Baseline")
    if pipeline.estimator is not None:
        owner = getattr(pipeline.estimator, "__self__", pipeline.estimator)
        stages.append(
            {
                "TriangulationPoseEstimator": "triangulation",
                "HeatmapFusionPoseEstimator": "heatmap fusion",
                "VolumetricPoseModule": "volumetric",
            }.get(type(owner).__name__, type(owner).__name__)
        )
    if pipeline.prg is not None:
        stages.append("PRG")
    return " + ".join(stages)


def _draw(stem: Path, frame, found) -> None:
    from mvgnn.viz import plot_found

    title = f"{frame.source} frame {frame.index}: {len(found.poses)} found (truth in black)"
    scene, views = plot_found(stem, frame, found, title=title)
    print(f"  pictures: {scene}, {views}")


def real_chain_demo(root, settings: dict, label: str, pictures: Path | None) -> None:
    from mvgnn.data.datamodules import ShelfDataModule
    from mvgnn.evaluation import pose_metrics
    from mvgnn.pipeline import ValidationScenes, build_pipeline

    data = ShelfDataModule(root=str(root))
    frames = list(data.dataset)
    pipeline = build_pipeline(settings, validation_frames=ValidationScenes.of_data(data))
    result = pose_metrics(frames, pipeline, mapping="canonical15_to_shelf14_4da")
    print(
        f"{label} chain on the real Shelf detections ({_describe(pipeline)}; "
        f"{result.metrics['ms_per_frame']:.0f} ms per frame; before PRG "
        f"{result.metrics['initial_pcp/average']:.1f}):"
    )
    print(result.pcp)
    if pictures is not None:
        # Real Shelf truth is in Shelf-14 joints: draw the poses mapped the way they are scored.
        _draw(pictures / "shelf", frames[0], _as_shelf14(pipeline(frames[0])))


def _as_shelf14(found):
    from dataclasses import replace

    import torch

    from mvgnn.skeletons import get_mapping

    mapped = get_mapping("canonical15_to_shelf14_4da")(found.poses.double().numpy())
    return replace(found, poses=torch.from_numpy(np.asarray(mapped)), joints="shelf14")


def real_shelf_demo(root) -> None:
    import torch

    from mvgnn.data.readers import (
        read_4dassoc_calibration,
        read_4dassoc_detection_views,
        read_skeletons,
    )
    from mvgnn.geometry import project
    from mvgnn.metrics import shelf_pcp3d
    from mvgnn.skeletons import get_mapping

    folder = root / "shelf" / "4d_association"
    rig = read_4dassoc_calibration(folder / "calibration.json", dtype=torch.float64)
    gt = read_skeletons(folder / "gt.txt")
    views = read_4dassoc_detection_views(folder / "detection", rig)
    # Shelf-14 joints 0..11 are BODY_25 joints (ankles .. wrists) by name.
    body25_of_shelf = [11, 10, 9, 12, 13, 14, 4, 3, 2, 5, 6, 7]
    gaps = []
    for f, people in enumerate(gt):
        for pose in people.values():
            pixels = project(torch.from_numpy(pose[:12]), rig.cameras).numpy()  # [V, 12, 2]
            for v, frames in enumerate(views):
                for j, b in enumerate(body25_of_shelf):
                    cand = frames[f].joints[b]
                    if len(cand):
                        gaps.append(np.min(np.linalg.norm(cand[:, :2] - pixels[v, j], axis=1)))
    gaps = np.asarray(gaps)
    print(
        f"Real Shelf ({len(gt)} test frames, {len(rig)} views): projected ground truth lies a "
        f"median {np.median(gaps):.1f} px from the nearest OpenPose candidate "
        f"({np.mean(gaps < 50):.0%} within 50 px)"
    )
    mapping = get_mapping("skel19_to_shelf14_4da")
    skel = read_skeletons(folder / "skel.txt")
    predictions = [
        np.stack([mapping(p) for p in frame.values()]) if frame else np.zeros((0, 14, 3))
        for frame in skel
    ]
    truth = [{k: v[:14] for k, v in frame.items()} for frame in gt]
    result = shelf_pcp3d(predictions, truth)
    print(f"4D-Association's own output scored by mvgnn ({mapping.name}; reference 96.3):")
    print(result)


def trained_modules(cfg: DictConfig) -> tuple[dict, str]:
    """The chain settings the demo runs (:func:`mvgnn.pipeline.pipeline_settings` of ``cfg``)
    and their label: the shipped modules, or (``train=true``) the ones it trains first with
    ``mvgnn-train experiment=<train_experiment>`` + ``train_overrides``, put in through the
    ``checkpoints.yaml`` that run writes."""
    from mvgnn.pipeline import pipeline_settings

    if not cfg.get("train", False):
        return pipeline_settings(cfg), "Shipped"
    from hydra import compose
    from omegaconf import OmegaConf

    from mvgnn.train import train_stages

    experiment = str(cfg.get("train_experiment") or "realtime_modules")
    overrides = [f"experiment={experiment}", *list(cfg.get("train_overrides") or [])]
    plan = compose(config_name="train", overrides=overrides)
    start = time.perf_counter()
    run = Path(cfg.paths.output_dir) / "train"
    checkpoints, _ = train_stages(
        list(plan.stages), overrides, str(run),
        {k: list(v) for k, v in (plan.stage_overrides or {}).items()},
        int(plan.get("stage_jobs") or 1),
    )  # fmt: skip
    minutes = (time.perf_counter() - start) / 60
    missing = [stage for stage, path in checkpoints.items() if path is None]
    if missing:
        raise RuntimeError(f"train=true: stages {missing} wrote no checkpoint")
    print(f"Retrained {', '.join(checkpoints)} in {minutes:.1f} min: {checkpoints}")
    # As checkpoints=<file> on the command line: a chain key given there still wins.
    trained = OmegaConf.merge(cfg, {"checkpoints": str(run / "checkpoints.yaml")})
    return pipeline_settings(trained), "Retrained"


def demo(cfg: DictConfig) -> None:
    """Everything of the module docstring, printed; pictures into the run directory."""
    import torch

    from mvgnn.paths import ENV_VAR, data_root

    if cfg.get("torch_threads") is not None:
        torch.set_num_threads(int(cfg.torch_threads))
    if int(cfg.scenes) < 1 or int(cfg.people) < 1:
        raise ValueError(f"scenes, people: {cfg.scenes}, {cfg.people}; expected >= 1 each")
    pictures = Path(cfg.paths.output_dir) / "pictures" if cfg.pictures else None
    settings, label = trained_modules(cfg)
    synthetic_demo(int(cfg.people), float(cfg.noise_px), float(cfg.outliers), int(cfg.seed))
    print()
    chain_demo(int(cfg.scenes), settings, label, pictures)
    root = data_root(cfg.get("data_root"))
    if (root / "shelf" / "4d_association" / "gt.txt").exists():
        print()
        real_shelf_demo(root)
        print()
        real_chain_demo(root, settings, label, pictures)
    else:
        print(f"\nReal Shelf data not found at {root} (set {ENV_VAR}): skipping the real part.")


def main() -> None:
    from mvgnn.cli import run_app

    run_app("demo", demo)


if __name__ == "__main__":
    main()
