"""Initial pose estimators side by side, from ground-truth centres.

Each estimator gets every frame's ground-truth centres (the mid-hips of the ground truth) and
returns canonical15 poses; they run round-robin in one process (the order rotates per frame),
on (a) synthetic Shelf-rig validation scenes and (b) the 301 real Shelf frames (OpenPose
detections; needs ``MVGNN_DATA``). Columns: MPJPE (mm) over the ground-truth joints the
estimator found; MPJPE over the joints every listed estimator found (the same joints for
each row); the share of the ground-truth joints found, and found within 100 mm; on real
Shelf the PCP3D (head mapping ``canonical15_to_shelf14_4da``, fixed in advance; MPJPE there
is over the 14 Shelf joints after that mapping); the median ms per frame on this machine
(one thread).

    python experiments/compare_initial_poses.py [--estimators NAME ...]
        [--datasets synthetic_shelf shelf] [--frames N] [--synthetic-scenes 200] [--write]

Prints the table; with ``--write`` also writes experiments/results/initial_poses.md. Add an
estimator by name to :data:`ESTIMATORS` (a factory taking no arguments).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from mvgnn.metrics import shelf_pcp3d
from mvgnn.models.heatmap_fusion import HeatmapFusionPoseEstimator
from mvgnn.models.initial_pose import TriangulationPoseEstimator
from mvgnn.skeletons import get_mapping, mid_hip

RESULTS = Path(__file__).resolve().parent / "results"
MAPPING = "canonical15_to_shelf14_4da"

#: name -> factory of an estimator ``(frame, centres [P, 3] mm) -> InitialPoses``.
ESTIMATORS: dict[str, Callable[[], Callable]] = {
    "triangulation": TriangulationPoseEstimator,
    "heatmap_fusion": HeatmapFusionPoseEstimator,
    # Ablations of the heatmap-fusion estimator's choices (one change each).
    "heatmap_fusion/nearest_centre": lambda: HeatmapFusionPoseEstimator(assignment="nearest"),
    "heatmap_fusion/nearest_then_skeleton": lambda: HeatmapFusionPoseEstimator(
        assignment="nearest", reassign_passes=1
    ),
    "heatmap_fusion/no_exclusivity": lambda: HeatmapFusionPoseEstimator(assignment="none"),
    "heatmap_fusion/no_prior": lambda: HeatmapFusionPoseEstimator(reach_weight=0.0),
    "heatmap_fusion/centre_cube": lambda: HeatmapFusionPoseEstimator(search="centre"),
    "heatmap_fusion/two_views": lambda: HeatmapFusionPoseEstimator(min_views=2),
    "heatmap_fusion/no_lattice_blur": lambda: HeatmapFusionPoseEstimator(lattice_blur=0.0),
    "heatmap_fusion/soft_argmax": lambda: HeatmapFusionPoseEstimator(final="soft_argmax"),
}
DEFAULT_ESTIMATORS = ("triangulation", "heatmap_fusion")
NOTES = (
    "The heatmap-fusion settings were chosen on the first 60 synthetic Shelf-rig training "
    "scenes, not on these validation scenes; the real frames were looked at while it was "
    "developed (their failures led to the prior and to `min_views=1`), so they are no clean "
    "held-out test for it. Each ablation row changes one setting: `nearest_centre` gives each"
    " candidate to its nearest centre only; `nearest_then_skeleton` then once more by the "
    "first pass's joints; `no_exclusivity` lets every person within `radius_mm` use every "
    "candidate; `no_prior` drops the prior towards the parent (`reach_weight=0`); "
    "`centre_cube` searches every joint in one 2 m cube around the centre instead of down the"
    " tree; `two_views` needs two supporting views, else NaN (Shelf PCP3D never picks a pose "
    "with a NaN joint while a complete one exists, so its actor's limbs are all scored "
    "against another pose); `no_lattice_blur` keeps the Gaussians at `sigma_px` on the coarse"
    " lattices; `soft_argmax` ends with the local soft-argmax."
)


def load_frames(dataset: str, limit: int | None, synthetic_scenes: int) -> list:
    """The frames of ``dataset``: ``synthetic_shelf`` (its validation split) or ``shelf``."""
    from table3_centres import data_module, test_frames

    if dataset == "shelf":
        return test_frames("shelf", limit)
    if dataset.startswith("synthetic"):
        dm = data_module(dataset, [f"data.val_size={synthetic_scenes}"])
        dm.setup("validate")
        frames = list(dm.val_dataloader().dataset)
        return frames[:limit] if limit else frames
    raise ValueError(f"--datasets: unknown dataset {dataset!r}")


def in_truth_joints(poses: np.ndarray, frame) -> np.ndarray:
    """Canonical15 predictions ``[P, 15, 3]`` in the ground truth's joint set."""
    if frame.pose_joints == "canonical15":
        return poses
    if frame.pose_joints == "shelf14":
        return get_mapping(MAPPING)(poses).reshape(-1, 14, 3)
    raise ValueError(f"frame {frame.index}: no mapping to its pose_joints {frame.pose_joints!r}")


def run(frames: list, estimators: dict[str, Callable]) -> dict[str, dict]:
    """Every estimator on every frame, round-robin; per estimator its joint errors per frame
    ``[P, J]`` (NaN where not found), predictions in the truth's joints and ms per frame."""
    names = list(estimators)
    out = {n: {"errors": [], "predictions": [], "ms": []} for n in names}
    truth = []
    for name in names:  # first calls pay one-off costs (allocations, lazy imports)
        frame = frames[0]
        estimators[name](frame, mid_hip(frame.poses.double(), frame.pose_joints).float())
    for f, frame in enumerate(frames):
        gt = frame.poses.double()
        centres = mid_hip(gt, frame.pose_joints).to(frame.cameras.dtype)
        truth.append(gt.numpy())
        for name in names[f % len(names) :] + names[: f % len(names)]:
            start = time.perf_counter()
            poses = estimators[name](frame, centres).poses
            out[name]["ms"].append(1e3 * (time.perf_counter() - start))
            pred = in_truth_joints(poses.double().numpy(), frame)
            out[name]["predictions"].append(pred)
            out[name]["errors"].append(np.linalg.norm(pred - gt.numpy(), axis=-1))
    for name in names:
        out[name]["truth"] = truth
    return out


def summarise(frames: list, results: dict[str, dict]) -> dict[str, dict]:
    errors = {n: np.concatenate([e.reshape(-1) for e in r["errors"]]) for n, r in results.items()}
    common = np.logical_and.reduce([np.isfinite(e) for e in errors.values()])
    rows = {}
    for name, result in results.items():
        e = errors[name]
        found = np.isfinite(e)
        row = {
            "mpjpe": float(e[found].mean()) if found.any() else float("nan"),
            "mpjpe_common": float(e[common].mean()) if common.any() else float("nan"),
            "found": 100.0 * float(found.mean()),
            "within_100": 100.0 * float((np.where(found, e, np.inf) < 100.0).mean()),
            "ms": float(np.median(result["ms"])),
            "pcp": None,
        }
        if frames[0].pose_joints == "shelf14":
            truth = [
                {int(i): p for i, p in zip(frame.person_ids, gt, strict=True)}
                for frame, gt in zip(frames, result["truth"], strict=True)
            ]
            row["pcp"] = shelf_pcp3d(result["predictions"], truth)
        rows[name] = row
    return rows


def table(dataset: str, frames: list, rows: dict[str, dict]) -> list[str]:
    joints = int(sum(f.poses.shape[0] * f.poses.shape[1] for f in frames))
    lines = [
        f"## {dataset} ({len(frames)} frames, {joints} ground-truth joints)",
        "",
        "| estimator | MPJPE (mm) | MPJPE, joints all found (mm) | joints found (%) "
        "| joints within 100 mm (%) | PCP3D avg | ms/frame |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, row in rows.items():
        pcp = "" if row["pcp"] is None else f"{row['pcp'].average:.1f}"
        lines.append(
            f"| {name} | {row['mpjpe']:.1f} | {row['mpjpe_common']:.1f} | {row['found']:.1f} "
            f"| {row['within_100']:.1f} | {pcp} | {row['ms']:.1f} |"
        )
    for name, row in rows.items():
        if row["pcp"] is not None:
            lines += ["", f"{name}:", "", "```", str(row["pcp"]), "```"]
    return [*lines, ""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--estimators", nargs="+", default=list(DEFAULT_ESTIMATORS))
    parser.add_argument("--datasets", nargs="+", default=["synthetic_shelf", "shelf"])
    parser.add_argument("--frames", type=int, default=None, help="at most this many frames")
    parser.add_argument("--synthetic-scenes", type=int, default=200)
    parser.add_argument("--write", action="store_true", help="write results/initial_poses.md")
    args = parser.parse_args()
    unknown = [n for n in args.estimators if n not in ESTIMATORS]
    if unknown:
        parser.error(f"--estimators: unknown {unknown}; known: {sorted(ESTIMATORS)}")
    torch.set_num_threads(1)
    estimators = {n: ESTIMATORS[n]() for n in args.estimators}
    command = "python experiments/compare_initial_poses.py " + " ".join(sys.argv[1:])
    lines = [
        "# Initial pose estimators from ground-truth centres",
        "",
        f"Command: `{command.strip()}` (2 CPU cores, one thread; round-robin in one process).",
        "",
        "Centres: the mid-hips of the ground truth. MPJPE over the ground-truth joints an "
        "estimator found; on real Shelf over the 14 Shelf joints after the head mapping "
        f"`{MAPPING}` (fixed in advance), which PCP3D scores too. Estimator settings:",
        "",
        *[f"- `{n}`: `{vars(e)}`" for n, e in estimators.items()],
        "",
        NOTES,
        "",
    ]
    for dataset in args.datasets:
        frames = load_frames(dataset, args.frames, args.synthetic_scenes)
        rows = summarise(frames, run(frames, estimators))
        block = table(dataset, frames, rows)
        print("\n".join(block), flush=True)
        lines += block
    if args.write:
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / "initial_poses.md").write_text("\n".join(lines))
        print(f"wrote {RESULTS / 'initial_poses.md'}")


if __name__ == "__main__":
    main()
