"""Table 4 of the paper: MPJPE before and after PRG, for several initial-pose estimators.

For each estimator (learning-free triangulation, learning-free heatmap fusion, the trained
volumetric regressor) and the PRG trained on that estimator's poses (synthetic Shelf-rig
scenes only), on the real Shelf detections (301 frames) and on synthetic Panoptic 5-camera
scenes: pose MPJPE (VoxelPose protocol: each prediction's best person within 500 mm) before
and after PRG, the improvement in mm and %, and on Shelf the PCP3D average before and after.
Two localisations: the people's ground-truth roots (the pose stage alone) and the epipolar
matcher + triangulated centres (learning-free; its threshold chosen on synthetic validation
scenes of the rig). "Before" is the initial pose exactly as PRG receives it (a joint the
estimator did not find starts at its nearest found joint). Last, PRG's person-confidence
option: pose mAP with the Epi localisation when people below a confidence are dropped.

    python experiments/table4_prg.py --prg triangulation=PRG_T.ckpt \
        [heatmap_fusion=PRG_H.ckpt] [volumetric=PRG_V.ckpt] [--volumetric VOL.ckpt] \
        [--datasets shelf synthetic_panoptic] [--frames N]

Writes experiments/results/table4_prg.{md,json}.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import torch

from mvgnn.checkpoints import load_module
from mvgnn.evaluation import pose_metrics
from mvgnn.models.estimators import build_estimator
from mvgnn.models.mmg import MMGModule
from mvgnn.models.prg import PRGModule
from mvgnn.pipeline import PosePipeline

RESULTS = Path(__file__).resolve().parent / "results"
MAPPING = "canonical15_to_shelf14_4da"


def main() -> None:
    from table3_centres import VALIDATION_RIG, choose_threshold, command_line, test_frames

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--prg", nargs="+", required=True, help="estimator=PRG checkpoint")
    parser.add_argument("--volumetric", default=None, help="VolumetricPoseModule checkpoint")
    parser.add_argument("--datasets", nargs="+", default=["shelf", "synthetic_panoptic"])
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--person-thresholds", nargs="+", type=float, default=[0.2, 0.4])
    parser.add_argument("--out", default=str(RESULTS / "table4_prg"))
    args = parser.parse_args()
    torch.set_num_threads(1)

    checkpoints = dict(item.split("=", 1) for item in args.prg)
    report = {
        "command": command_line("table4_prg.py", args),
        "machine": f"{platform.machine()} CPU, {torch.get_num_threads()} torch thread",
        "mapping": MAPPING,
        "datasets": {},
    }  # fmt: skip
    for dataset in args.datasets:
        frames = test_frames(dataset, args.frames)
        epi = MMGModule(matcher="epipolar")
        epi.hparams.threshold = choose_threshold(epi, VALIDATION_RIG[dataset])
        block = {"frames": len(frames), "epi_threshold": epi.hparams.threshold, "rows": {}}
        for name, checkpoint in checkpoints.items():
            spec = {"name": name}
            if name == "volumetric":
                spec["checkpoint"] = args.volumetric
            estimator = build_estimator(spec)
            prg = load_module(checkpoint, PRGModule, "checkpoint").eval()
            pipeline = PosePipeline(epi, estimator, prg=prg)
            for localisation, oracle in (("ground-truth roots", True), ("Epi+Tri", False)):
                m = pose_metrics(frames, pipeline, mapping=MAPPING, oracle_centres=oracle).metrics
                row = {
                    "before": m["initial/MPJPE"],
                    "after": m["pose/MPJPE"],
                    "before_mAP": m["initial/mAP"],
                    "after_mAP": m["pose/mAP"],
                    "ms_initial": m["ms/initial_poses"],
                    "ms_prg": m["ms/prg"],
                }
                if "pcp/average" in m:
                    row["pcp_before"] = m["initial_pcp/average"]
                    row["pcp_after"] = m["pcp/average"]
                block["rows"][f"{name} | {localisation}"] = row
                print(dataset, name, localisation, json.dumps(row))
            block.setdefault("person_threshold", {})[name] = {"none": row["after_mAP"]}
            for threshold in args.person_thresholds:
                prg.hparams.person_threshold = threshold
                m = pose_metrics(frames, pipeline, mapping=MAPPING).metrics
                block["person_threshold"][name][f"{threshold:g}"] = m["pose/mAP"]
            prg.hparams.person_threshold = None
        report["datasets"][dataset] = block
    write(report, Path(args.out))


def write(report: dict, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    lines = [
        "# Table 4: MPJPE before and after PRG",
        "",
        f"Command: `{report['command']}`  ",
        f"Machine: {report['machine']}. Shelf poses mapped with `{report['mapping']}` "
        "(fixed in advance). Each PRG was trained on synthetic Shelf-rig scenes only, on the "
        "poses of the estimator of its row.",
        "",
    ]
    for dataset, block in report["datasets"].items():
        shelf = any("pcp_before" in r for r in block["rows"].values())
        head = "| estimator | centres | before (mm) | after (mm) | improvement (mm) | (%) |"
        head += " mAP before | mAP after |" + (" PCP before | PCP after |" if shelf else "")
        head += " ms/frame initial | ms/frame PRG |"
        lines += [
            f"## {dataset} ({block['frames']} frames; Epi threshold {block['epi_threshold']})",
            "",
            head,
            "| --- | --- |" + " ---: |" * (head.count("|") - 3),
        ]
        for name, row in block["rows"].items():
            estimator, centres = name.split(" | ")
            gain = row["before"] - row["after"]
            cells = [
                f"{row['before']:.1f}", f"{row['after']:.1f}", f"{gain:+.1f}",
                f"{100 * gain / row['before']:+.1f}", f"{row['before_mAP']:.1f}",
                f"{row['after_mAP']:.1f}",
            ]  # fmt: skip
            if shelf:
                cells += [f"{row['pcp_before']:.1f}", f"{row['pcp_after']:.1f}"]
            cells += [f"{row['ms_initial']:.1f}", f"{row['ms_prg']:.1f}"]
            lines.append(f"| {estimator} | {centres} | " + " | ".join(cells) + " |")
        lines.append("")
        drops = block.get("person_threshold", {})
        if drops:
            keys = list(next(iter(drops.values())))
            lines += [
                "PRG's person confidence: pose mAP (Epi+Tri centres) when people below the "
                "threshold are dropped:",
                "",
                "| estimator | " + " | ".join(f"threshold {k}" for k in keys) + " |",
                "| --- |" + " ---: |" * len(keys),
            ]
            for name, values in drops.items():
                lines.append(f"| {name} | " + " | ".join(f"{values[k]:.1f}" for k in keys) + " |")
            lines.append("")
    lines.append("Paper (Panoptic, VoxelPose PRN at 32^3 / 48^3 / 64^3): 7.3-8.2 % improvement.")
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
