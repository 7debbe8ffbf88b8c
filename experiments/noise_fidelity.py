"""Why synthetic Shelf-rig scenes are harder than the real Shelf frames the noise model was
fitted on: the learning-free chains on both, with the noise model's terms and the scene
sampler's settings changed one at a time.

Each row is one ``mvgnn-eval`` run, evaluated in this process: synthetic Shelf-rig test
scenes (``data=synthetic_shelf``, test seed 2) with one change to the noise model
(``data.noise={field: value}``) or the sampler (``data.sampler.*``), through
``pipeline=epi_tri`` (Epi matching + triangulation) or ``pipeline=gt_tri`` (oracle matching),
both with ``prg_checkpoint=null``; and the real Shelf frames (``data=shelf``) through the
same chains. Scored by MPJPE (mm, the VoxelPose protocol, predictions matched within 500 mm),
pose mAP and centre mAP, and a Shelf PCP3D: on Shelf gt.txt's actors 0-2 as the paper's
protocol; on synthetic scenes every person, poses and ground truth both mapped from
canonical15 to Shelf-14 by the same head rule (``canonical15_to_shelf14_4da``), pooled over
people.

The second table compares the 2D evidence itself (:func:`detection_statistics`, 50 px
match radius) on the real Shelf frames 150-300 and on synthetic test scenes, including what
the fit does not look at: errors beyond the match radius, the nearest candidate's error
tail, confident false candidates near people.

    python experiments/noise_fidelity.py [--scenes 50] [--rows base,...] [--out FILE]

Writes experiments/results/noise_fidelity.md with --out.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))

ZERO15 = "[" + ",".join(["0"] * 15) + "]"
#: Synthetic rows: name -> (overrides, what the change is).
ROWS: dict[str, tuple[list[str], str]] = {
    "base": ([], "the shipped model, the default sampler (1-5 people, near 0.3)"),
    "no_bias": ([f"+data.noise.bias_px={ZERO15}"], "bias ring off"),
    "no_outliers": (["+data.noise.outlier_rate=0"], "outliers off"),
    "no_false_persons": (["+data.noise.false_person_rate=0"], "false persons off"),
    "no_false": ([f"+data.noise.false_rate={ZERO15}"], "scattered false candidates off"),
    "no_occlusion": (
        ["+data.noise.occlusion_miss_rate=0", "+data.noise.occlusion_jitter_scale=1"],
        "occlusion off (no loss, no extra jitter)",
    ),
    "no_misses": (
        [f"+data.noise.miss_rate={ZERO15}", "+data.noise.person_miss_rate=0"],
        "joint and person misses off",
    ),
    "flat_depth": (["+data.noise.jitter_depth_exponent=0"], "jitter not scaled by depth"),
    "people_2_4": (
        ["data.sampler.min_people=2", "data.sampler.max_people=4"],
        "2-4 people (Shelf's sequence)",
    ),
    "no_near": (["data.sampler.near_probability=0"], "no near placement"),
    "per_view_model": (
        [f"data.noise={ROOT.parent / 'mvgnn/assets/noise_shelf_per_view.yaml'}"],
        "the earlier fit (every error independent per view, no offset_mm)",
    ),
    "zero": (["data.noise=zero"], "a perfect detector"),
}
CHAINS = ("epi_tri", "gt_tri")
MAPPING = "canonical15_to_shelf14_4da"


def compose(overrides: list[str]):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        return hydra_compose(config_name="eval", overrides=overrides, return_hydra_config=True)


def run(overrides: list[str]) -> dict:
    """One ``mvgnn-eval`` run's metrics, plus ``pcp`` (%) and ``joint_mm`` ``[15]`` (the
    median error of each canonical15 joint of the matched poses; NaN on real Shelf, whose
    ground truth is Shelf-14)."""
    from hydra.utils import instantiate
    from omegaconf import open_dict

    from mvgnn.evaluation import localisation_metrics, pose_metrics, with_centre_labels
    from mvgnn.pipeline import ValidationScenes, build_pipeline, pipeline_settings

    cfg = compose([*overrides, "progress=false"])
    with tempfile.TemporaryDirectory() as folder, open_dict(cfg):
        cfg.paths.output_dir = folder
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(0)
    datamodule = instantiate(cfg.data)
    pipeline = build_pipeline(
        pipeline_settings(cfg), validation_frames=ValidationScenes.of_data(datamodule)
    )
    datamodule.setup("test")
    frames = [with_centre_labels(f) for f in datamodule.test_dataloader().dataset]
    metrics = localisation_metrics(frames, pipeline.matcher, pipeline.refiner)
    poses = pose_metrics(frames, pipeline, mapping=cfg.get("pose_mapping"))
    metrics |= poses.metrics
    metrics["threshold"] = float(pipeline.matcher.hparams.threshold)
    if poses.pcp is not None:
        metrics["pcp"] = poses.pcp.average
        metrics["joint_mm"] = np.full(15, math.nan)
    else:
        metrics["pcp"], metrics["joint_mm"] = synthetic_pcp(frames, poses.predictions)
    return metrics


def synthetic_pcp(frames, predictions) -> tuple[float, np.ndarray]:
    """Shelf PCP3D (%) pooled over every person of canonical15 scenes (poses and ground
    truth mapped alike), and the median error (mm) ``[15]`` per canonical15 joint of each
    person's best pose (lowest mean error; persons farther than 500 mm left out)."""
    from mvgnn.metrics import shelf_pcp3d
    from mvgnn.skeletons import get_mapping

    to_shelf = get_mapping(MAPPING)
    pred14, truth, errors = [], [], []
    for frame, kept in zip(frames, predictions, strict=True):
        gt = frame.poses.double().numpy()
        pred = np.asarray(kept.poses, dtype=np.float64)
        pred14.append(to_shelf(pred).reshape(-1, 14, 3) if len(pred) else np.zeros((0, 14, 3)))
        truth.append({i: p for i, p in enumerate(to_shelf(gt).reshape(-1, 14, 3))})
        if len(pred):
            err = np.linalg.norm(pred[:, None] - gt[None], axis=-1)  # [Q, P, 15]
            best = np.nanmean(err, -1).argmin(0)
            for p in range(len(gt)):
                if np.nanmean(err[best[p], p]) < 500:
                    errors.append(err[best[p], p])
    result = shelf_pcp3d(pred14, truth, average_over=range(64))
    counts = np.array([result.frames[a] for a in result.per_actor])
    values = np.array([result.per_actor[a] for a in result.per_actor])
    joint_mm = np.nanmedian(np.stack(errors), 0) if errors else np.full(15, math.nan)
    return float((counts * values).sum() / counts.sum()), joint_mm


# --- 2D evidence ---------------------------------------------------------------------------


def evidence_table(scenes: int, frames_range=range(150, 301)) -> list[str]:
    """The 2D statistics of the real Shelf frames and of synthetic test scenes (shipped
    model; the default sampler and the shelf_sequence one)."""
    from fit_noise_model import load_shelf
    from hydra.utils import instantiate

    from mvgnn.paths import require_data

    shelf = load_shelf(require_data("shelf/4d_association"))
    columns = {"real Shelf 150-300": shelf.real(list(frames_range))}
    for name, extra in (
        ("synthetic, default sampler", []),
        ("synthetic, 2-4 people", ["data.sampler.min_people=2", "data.sampler.max_people=4"]),
    ):
        cfg = compose(["data=synthetic_shelf", f"data.test_size={scenes}", *extra])
        dm = instantiate(cfg.data)
        dm.setup("test")
        columns[name] = [(f.evidence, f.poses, f.cameras) for f in dm.test_dataloader().dataset]
    stats = {k: evidence_statistics(v) for k, v in columns.items()}
    lines = ["| statistic | " + " | ".join(stats) + " |", "| --- |" + " ---: |" * len(stats)]
    for key in next(iter(stats.values())):
        lines.append(f"| {key} | " + " | ".join(_fmt(s[key]) for s in stats.values()) + " |")
    return lines


def evidence_statistics(samples) -> dict[str, float]:
    from mvgnn.data.detection_stats import detection_statistics

    s = detection_statistics(samples)
    summary = s.summary()
    people = [int(p.shape[0]) for _, p, _ in samples]
    err = s.error
    finite = np.isfinite(err)
    true_score = s.score[s.is_true]
    false_high = (~s.is_true) & (s.score >= 0.5)
    return {
        "people per frame": float(np.mean(people)),
        "occluded share of the joints": summary["occluded"][-1],
        "missed (no candidate within 50 px)": summary["miss"][-1],
        "median px (matched)": summary["median_px"][-1],
        "q90 px (matched)": summary["q90_px"][-1],
        "nearest candidate 50-150 px": float(((err >= 50) & (err < 150)).mean()),
        "no candidate of the type in the view": float((~finite).mean()),
        "false / view": summary["false_per_view"][-1],
        "false / view, score >= 0.5": summary["false_high_per_view"][-1],
        "false share of the candidates": summary["false_share"][-1],
        "false near a person (< 100 px)": summary["false_near_share"],
        "confident false near a person / view": float((false_high & (s.near_any < 100)).sum())
        / max(s.view_frames, 1),
        "true score mean": float(true_score.mean()) if len(true_score) else math.nan,
        "people missed in a view": summary["person_miss"],
    }


def _fmt(v) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3f}"


# --- main ----------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, default=50)
    parser.add_argument("--rows", default=",".join(ROWS))
    parser.add_argument("--chains", default=",".join(CHAINS))
    parser.add_argument("--noise", default=None, help="data.noise of every synthetic row")
    parser.add_argument("--no-real", action="store_true")
    parser.add_argument("--no-evidence", action="store_true")
    parser.add_argument("--out", type=Path, default=None)
    a = parser.parse_args()
    head = (
        "| data | change | chain | MPJPE (mm) | pose mAP | centre mAP | PCP3D | centre recall@500 "
        "| threshold |"
    )
    lines = [head, "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    joints = []

    def row(data: str, change: str, chain: str, overrides: list[str]) -> None:
        start = time.perf_counter()
        m = run([*overrides, f"pipeline={chain}", "prg_checkpoint=null"])
        line = (
            f"| {data} | {change} | {chain} | {m['pose/MPJPE']:.1f} | {m['pose/mAP']:.1f} | "
            f"{m['mAP']:.1f} | {m['pcp']:.1f} | {m['recall@500']:.1f} | {m['threshold']:.2f} |"
        )
        lines.append(line)
        joints.append((f"{data} {change} {chain}", m["joint_mm"]))
        print(line, f"({time.perf_counter() - start:.0f} s)", flush=True)

    chains = a.chains.split(",")
    if not a.no_real:
        for chain in chains:
            row("real Shelf", "301 frames", chain, ["data=shelf"])
    noise = [] if a.noise is None else [f"data.noise={a.noise}"]
    for name in a.rows.split(","):
        overrides, change = ROWS[name]
        for chain in chains:
            base = ["data=synthetic_shelf", f"data.test_size={a.scenes}", *noise]
            row("synthetic", f"{name}: {change}", chain, base + overrides)
    from mvgnn.skeletons import get_skeleton

    names = get_skeleton("canonical15").joints
    joint_lines = ["| row | " + " | ".join(names) + " |", "| --- |" + " ---: |" * len(names)]
    for label, values in joints:
        if np.isfinite(values).any():
            joint_lines.append(f"| {label} | " + " | ".join(f"{v:.0f}" for v in values) + " |")
    text = ["## Chains", "", *lines, "", "## Median error per joint (mm)", "", *joint_lines]
    if not a.no_evidence:
        text += ["", "## 2D evidence", "", *evidence_table(a.scenes)]
    out = "\n".join(text) + "\n"
    print(out)
    if a.out:
        a.out.write_text(out)


if __name__ == "__main__":
    main()
