"""A learning-free chain on the real Shelf detections (a first issue-6 anchor).

Epipolar matching of the MidHip candidates + triangulation gives person centres; the
triangulation estimator gives each person's 15 canonical joints from the OpenPose
candidates; 4D-Association's head rule maps them to Shelf-14; the Shelf PCP3D protocol
scores them against gt.txt. Nothing here is trained; the Epi threshold is chosen on
synthetic Shelf-rig validation scenes.

    python experiments/shelf_learning_free.py [--frames N]

Writes experiments/results/shelf_learning_free.md.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from mvgnn.metrics import shelf_pcp3d
from mvgnn.models.initial_pose import TriangulationPoseEstimator
from mvgnn.models.mmg import MMGModule
from mvgnn.skeletons import get_mapping

RESULTS = Path(__file__).resolve().parent / "results"
MAPPING = "canonical15_to_shelf14_4da"


def main() -> None:
    from table3_centres import choose_threshold, test_frames

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    epi = MMGModule(matcher="epipolar")
    epi.hparams.threshold = choose_threshold(epi, "synthetic_shelf")
    estimator = TriangulationPoseEstimator()
    to_shelf = get_mapping(MAPPING)
    frames = test_frames("shelf", args.frames)
    predictions, truth, elapsed = [], [], []
    for frame in frames:
        start = time.perf_counter()
        proposals = epi.localize(frame)
        poses = estimator(frame, proposals.centres).poses
        elapsed.append(time.perf_counter() - start)
        predictions.append(to_shelf(poses.double().numpy()).reshape(-1, 14, 3))
        truth.append(
            {
                int(i): p[:14]
                for i, p in zip(frame.person_ids, frame.poses.double().numpy(), strict=True)
            }
        )
    result = shelf_pcp3d(predictions, truth)
    ms = 1e3 * float(np.median(elapsed))
    lines = [
        "# Learning-free chain on the real Shelf detections (preliminary: issue 6 is open)",
        "",
        "Command: `python experiments/shelf_learning_free.py`",
        "",
        f"Epi matching (threshold {epi.hparams.threshold}, chosen on synthetic Shelf-rig "
        "validation scenes) + triangulated centres + `TriangulationPoseEstimator` (defaults) "
        f"on {len(frames)} frames; head mapping `{MAPPING}` (fixed in advance); median "
        f"{ms:.1f} ms per frame (2 CPU cores, one thread).",
        "",
        "```",
        str(result),
        "```",
        "",
        "Anchors on the same detections and scorer (issue 6): 4D-Association 96.3, a greedy "
        "PAF parse + epipolar clustering + DLT baseline 95.1.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    (RESULTS / "shelf_learning_free.md").write_text(text)


if __name__ == "__main__":
    main()
