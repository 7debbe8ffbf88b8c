"""``mvgnn-demo``: the README's main job (``conf/demo.yaml``), a Hydra app.

1. Embedded default (nothing outside the package): real motion-capture poses from the
   shipped pose bank are placed in the shipped Shelf rig's space by the scene sampler,
   projected through its 5 real cameras with pixel noise and outlier views, then triangulated
   back (weighted DLT and the robust variant); MPJPE and PCP3D against the known truth (on
   Shelf-14 joints, 4D-Association's head mapping) are printed.
2. The whole chain with the shipped trained modules (``mvgnn/assets/checkpoints``): MMG,
   CRG, the triangulation estimator and PRG on synthetic Shelf-rig test scenes (noise-model
   detections), pose AP / MPJPE before and after PRG.
3. When the real data is found (``$MVGNN_DATA``, default ``../shared/data``): the projected
   Shelf ground truth against the real OpenPose candidates, the reference check of the
   Shelf scorer on 4D-Association's own output (PCP 96.3 expected), and the shipped PRG's
   chain (Epi + triangulation of the PAF-parsed people + PRG) on the 301 real frames.

Pictures of one synthetic scene and one real frame go to ``<run dir>/pictures``. With
``train=true`` the MMG, CRG and PRG are first retrained (``mvgnn-train
experiment=shipped_modules``, into ``<run dir>/train``) and used in place of the shipped ones.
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


def chain_demo(num_scenes: int, modules: dict, pictures: Path | None) -> None:
    from mvgnn.data.datamodules import SyntheticDataModule
    from mvgnn.evaluation import pose_metrics
    from mvgnn.pipeline import build_pipeline

    data = SyntheticDataModule("shelf", test_size=num_scenes)
    frames = [data.dataset("test").frame(i) for i in range(num_scenes)]
    settings = {
        "matcher": "learned", "mmg_checkpoint": modules["mmg"], "threshold": "auto",
        "refiner_checkpoint": modules["crg"], "prg_checkpoint": modules["prg"],
    }  # fmt: skip
    pipeline = build_pipeline(settings, validation_frames=data.validation_scenes)
    result = pose_metrics(frames, pipeline)
    m = result.metrics
    print(
        f"{modules['label']} MMG + CRG + triangulation + PRG on {num_scenes} synthetic "
        f"Shelf-rig scenes (noise-model detections): pose mAP {m['pose/mAP']:.1f} (before PRG "
        f"{m['initial/mAP']:.1f}), MPJPE {m['pose/MPJPE']:.1f} mm (before PRG "
        f"{m['initial/MPJPE']:.1f}), {m['ms_per_frame']:.0f} ms per frame"
    )
    if pictures is not None:
        _draw(pictures / "synthetic", frames[0], pipeline(frames[0]))


def _draw(stem: Path, frame, found) -> None:
    from mvgnn.plots import plot_found

    title = f"{frame.source} frame {frame.index}: {len(found.poses)} found (truth in black)"
    scene, views = plot_found(stem, frame, found, title=title)
    print(f"  pictures: {scene}, {views}")


def real_chain_demo(root, modules: dict, pictures: Path | None) -> None:
    from mvgnn.data.datamodules import ShelfDataModule
    from mvgnn.evaluation import pose_metrics
    from mvgnn.pipeline import build_pipeline

    data = ShelfDataModule(root=str(root))
    frames = list(data.dataset)
    settings = {"matcher": "epipolar", "threshold": "auto", "prg_checkpoint": modules["prg"]}
    pipeline = build_pipeline(settings, validation_frames=data.validation_scenes)
    result = pose_metrics(frames, pipeline, mapping="canonical15_to_shelf14_4da")
    print(
        f"{modules['label']} chain on the real Shelf detections (Epi + triangulation of the "
        f"PAF-parsed people + PRG; {result.metrics['ms_per_frame']:.0f} ms per frame; before "
        f"PRG {result.metrics['initial_pcp/average']:.1f}):"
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


def trained_modules(cfg: DictConfig) -> dict:
    """The checkpoints the demo runs: the shipped ones, or (``train=true``) the ones it
    trains first with ``mvgnn-train experiment=shipped_modules`` + ``train_overrides``."""
    if not cfg.get("train", False):
        return {"mmg": "shipped", "crg": "shipped", "prg": "shipped", "label": "Shipped"}
    from hydra import compose

    from mvgnn.train import train_stages

    overrides = ["experiment=shipped_modules", *list(cfg.get("train_overrides") or [])]
    plan = compose(config_name="train", overrides=overrides)
    start = time.perf_counter()
    checkpoints, _ = train_stages(
        list(plan.stages), overrides, str(Path(cfg.paths.output_dir) / "train"),
        {k: list(v) for k, v in plan.stage_overrides.items()}, int(plan.get("stage_jobs") or 1),
    )  # fmt: skip
    minutes = (time.perf_counter() - start) / 60
    missing = [stage for stage, path in checkpoints.items() if path is None]
    if missing:
        raise RuntimeError(f"train=true: stages {missing} wrote no checkpoint")
    print(f"Retrained {', '.join(checkpoints)} in {minutes:.1f} min: {checkpoints}")
    return checkpoints | {"label": "Retrained"}


def demo(cfg: DictConfig) -> None:
    """Everything of the module docstring, printed; pictures into the run directory."""
    import torch

    from mvgnn.paths import ENV_VAR, data_root

    if cfg.get("torch_threads") is not None:
        torch.set_num_threads(int(cfg.torch_threads))
    if int(cfg.scenes) < 1 or int(cfg.people) < 1:
        raise ValueError(f"scenes, people: {cfg.scenes}, {cfg.people}; expected >= 1 each")
    pictures = Path(cfg.paths.output_dir) / "pictures" if cfg.pictures else None
    modules = trained_modules(cfg)
    synthetic_demo(int(cfg.people), float(cfg.noise_px), float(cfg.outliers), int(cfg.seed))
    print()
    chain_demo(int(cfg.scenes), modules, pictures)
    root = data_root(cfg.get("data_root"))
    if (root / "shelf" / "4d_association" / "gt.txt").exists():
        print()
        real_shelf_demo(root)
        print()
        real_chain_demo(root, modules, pictures)
    else:
        print(f"\nReal Shelf data not found at {root} (set {ENV_VAR}): skipping the real part.")


def main() -> None:
    import hydra

    @hydra.main(version_base="1.3", config_path="pkg://mvgnn.conf", config_name="demo")
    def _run(cfg: DictConfig) -> None:
        demo(cfg)

    _run()


if __name__ == "__main__":
    main()
