"""Shelf PCP3D of the whole chain: localisation, initial poses, PRG (the headline figure).

Chains, all trained (where trained) on synthetic Shelf-rig scenes only, all scored on the 301
real Shelf frames with their PAF-parsed OpenPose detections: Epi + triangulated centres +
the triangulation estimator (learning-free), the same + PRG, MMG + triangulated centres +
PRG, and MMG + CRG + PRG (the paper's chain). The head mapping is fixed in advance:
``canonical15_to_shelf14_4da`` (4D-Association's rule) on the parsed people's ear midpoint.
Clustering thresholds are chosen on synthetic Shelf-rig validation scenes.

    python experiments/shelf_pcp.py --mmg MMG.ckpt --crg CRG.ckpt --prg PRG.ckpt

Writes experiments/results/shelf_pcp.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from mvgnn.checkpoints import load_module
from mvgnn.evaluation import pose_metrics
from mvgnn.models.crg import CRGModule
from mvgnn.models.initial_pose import TriangulationPoseEstimator
from mvgnn.models.mmg import MMGModule
from mvgnn.models.prg import PRGModule
from mvgnn.pipeline import PosePipeline

RESULTS = Path(__file__).resolve().parent / "results"
MAPPING = "canonical15_to_shelf14_4da"


def main() -> None:
    from table3_centres import choose_threshold, test_frames

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mmg", required=True)
    parser.add_argument("--crg", required=True)
    parser.add_argument("--prg", required=True)
    parser.add_argument("--frames", type=int, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    epi = MMGModule(matcher="epipolar")
    epi.hparams.threshold = choose_threshold(epi, "synthetic_shelf")
    mmg = load_module(args.mmg, MMGModule, "--mmg").eval()
    mmg.hparams.threshold = choose_threshold(mmg, "synthetic_shelf")
    crg = load_module(args.crg, CRGModule, "--crg").eval()
    prg = load_module(args.prg, PRGModule, "--prg").eval()
    estimator = TriangulationPoseEstimator()
    chains = {
        "Epi + triangulation estimator (learning-free)": PosePipeline(epi, estimator),
        "Epi + triangulation estimator + PRG": PosePipeline(epi, estimator, prg=prg),
        "MMG + triangulation estimator + PRG": PosePipeline(mmg, estimator, prg=prg),
        "MMG + CRG + triangulation estimator + PRG": PosePipeline(
            mmg, estimator, refiner=crg, prg=prg
        ),
    }
    frames = test_frames("shelf", args.frames)
    command = (
        f"python experiments/shelf_pcp.py --mmg {args.mmg} --crg {args.crg} --prg {args.prg}"
        + (f" --frames {args.frames}" if args.frames else "")
    )
    lines = [
        "# Shelf PCP3D of the whole chain",
        "",
        f"Command: `{command}`",
        "",
        f"{len(frames)} real Shelf frames; thresholds chosen on synthetic Shelf-rig validation "
        f"scenes (Epi {epi.hparams.threshold}, MMG {mmg.hparams.threshold}); head mapping "
        f"`{MAPPING}` (4D-Association's rule on the parsed people's ear midpoint), fixed in "
        "advance. Every learned module was trained on synthetic Shelf-rig scenes only. "
        "ms/frame: the chain on 2 CPU cores, one torch thread, on a machine shared with other "
        "jobs. Anchors on the same detections and scorer: 4D-Association's own output 96.3; "
        "the paper's full chain 97.7.",
        "",
        "| chain | actor 0 | actor 1 | actor 2 | average | ms/frame |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    tables = []
    for name, pipeline in chains.items():
        result = pose_metrics(frames, pipeline, mapping=MAPPING)
        pcp, ms = result.pcp, result.metrics["ms_per_frame"]
        actors = " | ".join(f"{pcp.per_actor[a]:.1f}" for a in (0, 1, 2))
        lines.append(f"| {name} | {actors} | **{pcp.average:.1f}** | {ms:.1f} |")
        tables += [f"## {name}", "", "```", str(pcp), "```", ""]
        print(name, pcp.average)
    text = "\n".join([*lines, "", *tables])
    (RESULTS / "shelf_pcp.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
