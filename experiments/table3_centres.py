"""Table 3 of the paper, centre columns: MMG and CRG against their baselines.

Rows (all through the same clustering and triangulation code): Epi+Triangulation,
MMG+Triangulation, GT+Triangulation, MMG+MLP-Baseline, Epi+CRG, MMG+CRG. Columns: centre AP
at 25..150 mm, mAP, mAR, centre MPJPE (matched within 500 mm), recall@500, the matching
precision / recall / F1 of the clustering against the ground-truth association (real
candidates are labelled by their nearest projected ground-truth root, within 50 px), and
the CRG queries per frame.

Evaluated on the real Shelf detections (301 frames; modules trained on synthetic Shelf-rig
scenes only) and on synthetic Panoptic 5-camera scenes (HD 00_03 00_06 00_12 00_13 00_23).
The clustering thresholds of Epi and MMG are chosen on synthetic validation scenes of the
same rig (best matching F1), never on the test frames.

    python experiments/table3_centres.py --mmg MMG.ckpt [--crg CRG.ckpt] [--mlp MLP.ckpt]
        [--datasets shelf synthetic_panoptic] [--frames N]

Writes experiments/results/table3_centres.{md,json}.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.utils import instantiate

from mvgnn.metrics import centre_ap, matching_scores
from mvgnn.models.association import cluster_candidates, label_centres_by_ground_truth
from mvgnn.models.mmg import MMGModule
from mvgnn.skeletons import mid_hip

RESULTS = Path(__file__).resolve().parent / "results"
THRESHOLD_GRID = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
VALIDATION_RIG = {"shelf": "synthetic_shelf", "synthetic_panoptic": "synthetic_panoptic"}


def data_module(name: str, overrides: list[str]):
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=[f"data={name}", *overrides])
    dm = instantiate(cfg.data)
    return dm


def test_frames(name: str, limit: int | None) -> list:
    dm = data_module(name, ["data.test_size=300"] if name.startswith("synthetic") else [])
    dm.setup("test")
    frames = list(dm.test_dataloader().dataset)
    return frames[:limit] if limit else frames


def roots(frame) -> torch.Tensor:
    if frame.poses is None or frame.poses.shape[0] == 0:
        return torch.zeros(0, 3)
    r = mid_hip(frame.poses, frame.pose_joints)
    return r[torch.isfinite(r).all(-1)]


def with_centre_labels(frame):
    """The frame with its centre candidates labelled by ground-truth person where unknown."""
    if frame.evidence.centre_person is not None:
        return frame
    labels = label_centres_by_ground_truth(
        frame.evidence.centres, frame.evidence.centre_view, roots(frame), frame.cameras
    )
    return replace(frame, evidence=replace(frame.evidence, centre_person=labels))


def pair_set(labels: torch.Tensor, offset: int) -> set:
    out = set()
    for label in labels.unique().tolist():
        if label < 0:
            continue
        members = (torch.nonzero(labels == label).flatten() + offset).tolist()
        out.update((a, b) for i, a in enumerate(members) for b in members[i + 1 :])
    return out


def choose_threshold(module: MMGModule, rig_data: str) -> float:
    """The clustering threshold with the best matching F1 on synthetic validation scenes of
    the rig (never on the test frames)."""
    dm = data_module(rig_data, ["data.val_size=100"])
    dm.setup("validate")
    frames = list(dm.val_dataloader().dataset)
    graphs = [module.build_graph(f) for f in frames]
    with torch.inference_mode():
        scored = [module.pair_scores(g) for g in graphs]
    best = (-1.0, THRESHOLD_GRID[0])
    for threshold in THRESHOLD_GRID:
        predicted, actual, offset = set(), set(), 0
        for graph, (pairs, scores) in zip(graphs, scored, strict=True):
            labels = cluster_candidates(pairs, scores, graph.view_index, threshold)
            predicted |= pair_set(labels, offset)
            actual |= pair_set(graph.person_index, offset)
            offset += graph.num_nodes
        best = max(best, (matching_scores(predicted, actual).f1, threshold))
    return best[1]


def _cluster_labels(module: MMGModule, graph) -> torch.Tensor:
    pairs, scores = module.pair_scores(graph)
    return cluster_candidates(pairs, scores, graph.view_index, module.hparams.threshold)


def evaluate(rows: dict, frames: list) -> dict:
    out = {}
    for name, (matcher, refiner) in rows.items():
        centres, scores, truth = [], [], []
        predicted, actual, offset, queries, elapsed = set(), set(), 0, [], 0.0
        for frame in frames:
            frame = with_centre_labels(frame)
            start = time.perf_counter()
            with torch.inference_mode():
                graph = matcher.build_graph(frame)
                labels = _cluster_labels(matcher, graph)
                proposals = matcher.localize(frame)
                if refiner is not None:
                    result = refiner.refine(frame, proposals)
                    c, s = result.centres, result.scores
                    queries.append(int(result.queries))
                else:
                    c, s = proposals.centres, proposals.scores
            elapsed += time.perf_counter() - start
            predicted |= pair_set(labels, offset)
            actual |= pair_set(graph.person_index, offset)
            offset += graph.num_nodes
            centres.append(c.double().numpy().reshape(-1, 3))
            scores.append(s.double().numpy().reshape(-1))
            truth.append(roots(frame).double().numpy())
        result = centre_ap(centres, scores, truth)
        match = matching_scores(predicted, actual)
        out[name] = result.as_dict() | {
            "match_precision": match.precision,
            "match_recall": match.recall,
            "match_f1": match.f1,
            "queries_per_frame": float(np.mean(queries)) if queries else None,
            "ms_per_frame": 1e3 * elapsed / max(len(frames), 1),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mmg", required=True, help="trained MMG checkpoint")
    parser.add_argument("--crg", default=None, help="trained CRG checkpoint")
    parser.add_argument("--mlp", default=None, help="trained MLP-Baseline checkpoint")
    parser.add_argument("--datasets", nargs="+", default=["shelf", "synthetic_panoptic"])
    parser.add_argument("--frames", type=int, default=None, help="at most this many frames")
    parser.add_argument("--out", default=str(RESULTS / "table3_centres"))
    args = parser.parse_args()
    torch.set_num_threads(1)

    mmg = MMGModule.load_from_checkpoint(args.mmg).eval()
    gt = MMGModule(matcher="ground_truth")
    crg = mlp = None
    if args.crg:
        from mvgnn.models.crg import CRGModule

        crg = CRGModule.load_from_checkpoint(args.crg).eval()
    if args.mlp:
        from mvgnn.models.mlp_baseline import MLPBaselineModule

        mlp = MLPBaselineModule.load_from_checkpoint(args.mlp).eval()

    flags = [
        f"--{k} {' '.join(map(str, v)) if isinstance(v, list) else v}"
        for k, v in vars(args).items()
        if v and k != "out"
    ]
    report = {"command": "python experiments/table3_centres.py " + " ".join(flags), "datasets": {}}
    for dataset in args.datasets:
        epi = MMGModule(matcher="epipolar", m=mmg.hparams.m)
        epi.hparams.threshold = choose_threshold(epi, VALIDATION_RIG[dataset])
        mmg.hparams.threshold = choose_threshold(mmg, VALIDATION_RIG[dataset])
        rows = {
            "Epi+Triangulation": (epi, None),
            "MMG+Triangulation": (mmg, None),
            "GT+Triangulation": (gt, None),
        }
        if mlp is not None:
            rows["MMG+MLP-Baseline"] = (mmg, mlp)
        if crg is not None:
            rows["Epi+CRG"] = (epi, crg)
            rows["MMG+CRG"] = (mmg, crg)
        frames = test_frames(dataset, args.frames)
        report["datasets"][dataset] = {
            "frames": len(frames),
            "epi_threshold": epi.hparams.threshold,
            "mmg_threshold": mmg.hparams.threshold,
            "rows": evaluate(rows, frames),
        }
        print(dataset, json.dumps(report["datasets"][dataset], indent=1))
    write(report, Path(args.out))


def write(report: dict, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    cols = ["AP@25", "AP@50", "AP@100", "AP@150", "mAP", "mAR", "MPJPE", "match_f1"]
    lines = ["# Table 3, centre columns", "", f"Command: `{report['command']}`", ""]
    for dataset, block in report["datasets"].items():
        lines += [
            f"## {dataset} ({block['frames']} frames; thresholds chosen on synthetic validation "
            f"scenes: Epi {block['epi_threshold']}, MMG {block['mmg_threshold']})",
            "",
            "| row | " + " | ".join(cols) + " | queries/frame | ms/frame |",
            "| --- |" + " ---: |" * (len(cols) + 2),
        ]
        for name, row in block["rows"].items():
            q = row["queries_per_frame"]
            cells = [f"{row[c]:.2f}" for c in cols]
            lines.append(
                f"| {name} | " + " | ".join(cells)
                + f" | {'' if q is None else f'{q:.0f}'} | {row['ms_per_frame']:.1f} |"
            )  # fmt: skip
        lines.append("")
    out.with_suffix(".md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
