"""A learning-free chain on the real Shelf detections (a first issue-6 anchor).

Each view's OpenPose BODY_25 candidates are parsed into 2D people with their PAF scores
(:mod:`mvgnn.data.paf_parse`); epipolar matching of the parsed people's centres
(``MMGModule(matcher="epipolar")``) + triangulation gives person centres; the triangulation
estimator gives each person's 15 canonical joints from the parsed people (confidence-weighted
DLT, outlier views dropped); joints it did not find take their nearest found joint
(:func:`~mvgnn.models.initial_pose.complete_poses`); 4D-Association's head rule maps them to
Shelf-14 (``canonical15_to_shelf14_4da``, with head_centre = the ear midpoint: both fixed
before any scoring); the Shelf PCP3D protocol scores them against gt.txt. Nothing here is
trained; the Epi threshold is chosen on synthetic Shelf-rig validation scenes.

Rows: that chain; the same estimator from ground-truth centres (the hips' midpoint); the
previous chain (ungrouped candidates, head_centre = the left-ear candidates); and
4D-Association's own output (``skel.txt``) through the same scorer.

    python experiments/shelf_learning_free.py [--frames N]

Writes experiments/results/shelf_learning_free.md.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from mvgnn.data.readers import read_skeletons
from mvgnn.data.real_evidence import evidence_from_openpose
from mvgnn.metrics import shelf_pcp3d
from mvgnn.models.initial_pose import TriangulationPoseEstimator, complete_poses
from mvgnn.models.mmg import MMGModule
from mvgnn.skeletons import get_mapping

RESULTS = Path(__file__).resolve().parent / "results"
MAPPING = "canonical15_to_shelf14_4da"
ANCHORS = (
    "Anchors on the same detections and scorer: 4D-Association 96.3, a greedy PAF "
    "parse + epipolar clustering + DLT baseline 95.1."
)


def run_chain(frames, dataset, localise, estimator, *, parse: bool, complete: bool = True):
    """Shelf-14 predictions per frame and the median ms per frame (evidence conversion,
    centres, poses), with the evidence built as ``parse`` says."""
    to_shelf = get_mapping(MAPPING)
    options = {"parse": parse}
    predictions, elapsed = [], []
    for frame in frames:
        start = time.perf_counter()
        evidence = evidence_from_openpose([view[frame.index] for view in dataset.views], **options)
        frame = replace(frame, evidence=evidence)
        poses = estimator(frame, localise(frame)).poses
        if complete:
            poses = complete_poses(poses, evidence.joints)
        elapsed.append(time.perf_counter() - start)
        predictions.append(to_shelf(poses.double().numpy()).reshape(-1, 14, 3))
    return predictions, 1e3 * float(np.median(elapsed))


def ground_truth(frames) -> list[dict[int, np.ndarray]]:
    return [
        {int(i): p[:14] for i, p in zip(f.person_ids, f.poses.double().numpy(), strict=True)}
        for f in frames
    ]


def gt_centres(frame) -> torch.Tensor:
    """The hips' midpoint of each ground-truth actor (Shelf-14 joints 2, 3), mm."""
    return (frame.poses[:, 2] + frame.poses[:, 3]) / 2


def split_average(predictions, truth, start: int) -> float:
    """The average PCP over every other frame from ``start`` (0: the frames the parse and
    estimator were developed on, 1: the others)."""
    return shelf_pcp3d(predictions[start::2], truth[start::2]).average


def main() -> None:
    from table3_centres import choose_threshold, data_module

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    epi = MMGModule(matcher="epipolar")
    epi.hparams.threshold = choose_threshold(epi, "synthetic_shelf")
    dm = data_module("shelf", [])
    dm.setup("test")
    dataset = dm.test_dataloader().dataset
    frames = list(dataset)[: args.frames] if args.frames else list(dataset)
    truth = ground_truth(frames)

    def epi_centres(frame):
        return epi.localise(frame).centres

    estimator = TriangulationPoseEstimator()
    rows = {
        "Parsed people + Epi centres + triangulation estimator (the chain)": run_chain(
            frames, dataset, epi_centres, estimator, parse=True
        ),
        "Parsed people + ground-truth centres + triangulation estimator": run_chain(
            frames, dataset, gt_centres, estimator, parse=True
        ),
        "Previous chain: ungrouped candidates + Epi centres + estimator": run_chain(
            frames, dataset, epi_centres, estimator, parse=False, complete=False
        ),
    }
    skeletons = read_skeletons(dm.folder / "skel.txt")
    fourda = get_mapping("skel19_to_shelf14_4da")
    rows["4D-Association's own output (skel.txt, its head rule)"] = (
        [
            fourda(np.stack(list(skeletons[f.index].values())))
            if skeletons[f.index]
            else np.zeros((0, 14, 3))
            for f in frames
        ],
        float("nan"),
    )

    lines = [
        "# Learning-free chain on the real Shelf detections",
        "",
        "Command: `python experiments/shelf_learning_free.py`"
        + (f" `--frames {args.frames}`" if args.frames else ""),
        "",
        f"{len(frames)} frames. The chain: each view's OpenPose BODY_25 candidates parsed into "
        "2D people by their PAF scores (OpenPose's greedy parse, `mvgnn.data.paf_parse`); "
        "person-centre candidates = the parsed people's MidHip (else a torso length below "
        "the neck); Epi matching of those centres (threshold "
        f"{epi.hparams.threshold}, chosen on synthetic Shelf-rig validation scenes) + "
        "triangulated centres; `TriangulationPoseEstimator` (defaults): the centres put back "
        "on robust clusters of the 2D centres, per centre and view the parsed person that "
        "matches (centre, then first pose), per joint a confidence-weighted DLT with outlier "
        "views dropped, exclusive 2D people; joints found in fewer than two views from the "
        "candidates one by one; still missing joints at their nearest found joint "
        "(`complete_poses`). head_centre = the parsed person's ear midpoint (one ear where "
        f"only one is seen) and the head mapping `{MAPPING}`, both fixed in advance. Times: "
        "median per frame of evidence conversion (with the parse) + centres + poses, 2 CPU "
        "cores, one torch thread, on a shared machine (other jobs running).",
        "",
        "Development: the parse, the centre rules and the estimator were written and checked "
        "on the even frames (0, 2, ..., 300); the odd frames were first scored once the "
        "design was fixed (one change followed, checked on the even frames only: the "
        "candidate fallback no longer takes the candidates of 2D people serving another "
        "person), so the `odd frames` column is the nearest to a held-out figure. The "
        "estimator's constants (inliers within 100 mm, 2D-person matches within 250 mm of "
        "the centre / a 150 mm median joint distance, half weight for a lone ear or a "
        "neck-derived centre, OpenPose's parse thresholds) were set once, not tuned.",
        "",
        "| row | average PCP (actors 0-2) | even frames | odd frames | ms / frame |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    details = []
    for name, (predictions, ms) in rows.items():
        result = shelf_pcp3d(predictions, truth)
        even = split_average(predictions, truth, 0)
        odd = split_average(predictions, truth, 1) if len(frames) > 1 else float("nan")
        timing = "" if ms != ms else f"{ms:.1f}"
        lines.append(f"| {name} | {result.average:.1f} | {even:.1f} | {odd:.1f} | {timing} |")
        details += ["", f"## {name}", "", "```", str(result), "```"]
    lines += [
        "",
        ANCHORS,
        "",
        "Where the chain trails 4D-Association: actor 2's head (with ground-truth centres "
        "too), likely (not verified) because our head_centre is each view's 2D ear midpoint "
        "(or the one ear seen) while 4D-Association triangulates each ear and takes the 3D "
        "midpoint, which canonical15 (no ear joints) cannot express; and a few frames where "
        "Epi's clusters leave an actor without a centre near it (an epipolar confusion "
        "joins a wrong view) and the "
        "estimator's re-clustering hands that actor's cluster to another centre: the gap "
        "between the Epi and ground-truth-centre rows. Actor 1's lower arms (gt.txt id 1, "
        "actor 2) are missed by every method here, 4D-Association included.",
        *details,
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    (RESULTS / "shelf_learning_free.md").write_text(text)


if __name__ == "__main__":
    main()
