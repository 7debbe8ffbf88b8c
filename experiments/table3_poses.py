"""Table 3 of the paper, pose columns: the six localisation rows, each followed by the same
pose stage (an initial estimator and, if given, PRG).

Rows as in experiments/table3_centres.py (Epi / MMG / GT matching + triangulation, MMG +
MLP-Baseline, Epi + CRG, MMG + CRG; clustering thresholds chosen on synthetic validation
scenes of the rig). Columns: pose AP at 25..150 mm, mAP, mAR, MPJPE (VoxelPose protocol),
recall@500 and, on Shelf, the PCP3D average (poses mapped with ``canonical15_to_shelf14_4da``,
fixed in advance), and milliseconds per frame for the whole chain on this machine.

    python experiments/table3_poses.py --mmg MMG.ckpt [--crg CRG.ckpt] [--mlp MLP.ckpt]
        [--estimator triangulation] [--prg PRG.ckpt] [--datasets ...] [--frames N]

Writes experiments/results/table3_poses.{md,json}.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from mvgnn.checkpoints import load_module
from mvgnn.evaluation import pose_metrics
from mvgnn.models.estimators import build_estimator
from mvgnn.pipeline import PosePipeline

RESULTS = Path(__file__).resolve().parent / "results"
MAPPING = "canonical15_to_shelf14_4da"


def main() -> None:
    from table3_centres import command_line, load_modules, table3_rows, test_frames

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mmg", default=None, help="trained MMG checkpoint (required)")
    parser.add_argument("--crg", default=None, help="trained CRG checkpoint")
    parser.add_argument("--mlp", default=None, help="trained MLP-Baseline checkpoint")
    parser.add_argument("--estimator", default="triangulation", help="initial estimator name")
    parser.add_argument("--volumetric", default=None, help="with --estimator volumetric")
    parser.add_argument("--prg", default=None, help="trained PRG checkpoint")
    parser.add_argument("--datasets", nargs="+", default=["shelf", "synthetic_panoptic"])
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--out", default=str(RESULTS / "table3_poses"))
    parser.add_argument("--rewrite", action="store_true", help="only rewrite the .md from .json")
    args = parser.parse_args()
    if args.rewrite:
        out = Path(args.out)
        write(json.loads(out.with_suffix(".json").read_text()), out)
        return
    if not args.mmg:
        parser.error("--mmg is required")
    torch.set_num_threads(1)

    mmg, crg, mlp = load_modules(args)
    spec = {"name": args.estimator}
    if args.estimator == "volumetric":
        spec["checkpoint"] = args.volumetric
    estimator = build_estimator(spec)
    prg = None
    if args.prg:
        from mvgnn.models.prg import PRGModule

        prg = load_module(args.prg, PRGModule, "--prg").eval()
    report = {"command": command_line("table3_poses.py", args), "datasets": {}}
    for dataset in args.datasets:
        epi, rows = table3_rows(dataset, mmg, crg, mlp)
        frames = test_frames(dataset, args.frames)
        block = {
            "frames": len(frames),
            "epi_threshold": epi.hparams.threshold,
            "mmg_threshold": mmg.hparams.threshold,
            "rows": {},
        }
        for name, (matcher, refiner) in rows.items():
            pipeline = PosePipeline(matcher, estimator, refiner=refiner, prg=prg)
            block["rows"][name] = pose_metrics(frames, pipeline, mapping=MAPPING).metrics
            print(dataset, name, json.dumps(block["rows"][name]))
        report["datasets"][dataset] = block
    write(report, Path(args.out))


def write(report: dict, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    cols = ["AP@25", "AP@50", "AP@100", "AP@150", "mAP", "mAR", "MPJPE", "recall@500"]
    lines = ["# Table 3, pose columns", "", f"Command: `{report['command']}`", ""]
    for dataset, block in report["datasets"].items():
        shelf = any("pcp/average" in r for r in block["rows"].values())
        lines += [
            f"## {dataset} ({block['frames']} frames; thresholds chosen on synthetic validation "
            f"scenes: Epi {block['epi_threshold']}, MMG {block['mmg_threshold']})",
            "",
            "| row | " + " | ".join(cols)
            + (" | PCP actor 0 | actor 1 | actor 2 | PCP avg (before PRG)" if shelf else "")
            + " | ms/frame |",
            "| --- |" + " ---: |" * (len(cols) + 1 + 4 * shelf),
        ]  # fmt: skip
        for name, row in block["rows"].items():
            cells = [f"{row['pose/' + c]:.2f}" for c in cols]
            if shelf:
                cells += [f"{row[f'pcp/actor {a}']:.1f}" for a in range(3)]
                cells.append(f"**{row['pcp/average']:.1f}** ({row['initial_pcp/average']:.1f})")
            cells.append(f"{row['ms_per_frame']:.1f}")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    out.with_suffix(".md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
