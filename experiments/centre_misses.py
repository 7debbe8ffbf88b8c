"""Where the realtime chain's centre search misses people, against the volumetric
detector: recall of both against the number of views whose 2D centre candidates include one
within 40 px of the person's projected centre, on synthetic validation scenes (seed 1, never
the test scenes). For the people the chain misses it also reports CRG's confidence at their
true centre and at the best point along their candidates' rays (sampled every 100 mm through
the capture space): what a search along single rays could recover.

    python experiments/centre_misses.py                  # writes results/centre_misses.md
    python experiments/centre_misses.py --pipeline realtime --scenes 40
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

RESULTS = Path(__file__).resolve().parent / "results"
NEAR_PX = 40.0  # a candidate this near the projected centre counts as the person's
FOUND_MM = 300.0  # a centre this near the person counts as found (the mAP's loosest bound)


def _per_person(frames, pipeline, detector) -> list[dict]:
    """One row per ground-truth person: both detectors' distance to it (mm), its candidate
    views and, where the chain missed it, CRG's confidences."""
    from mvgnn.evaluation import ground_truth_centres
    from mvgnn.geometry.projection import project
    from mvgnn.models.crg import candidate_rays
    from mvgnn.models.search import ray_points

    def nearest(truth, found):
        found = found.double().reshape(-1, 3)
        if found.shape[0] == 0:
            return torch.full((truth.shape[0],), float("inf"), dtype=torch.float64)
        return torch.cdist(truth, found).min(dim=1).values

    rows = []
    for frame in frames:
        truth = ground_truth_centres(frame).double()
        if truth.shape[0] == 0:
            continue
        chain = nearest(truth, pipeline.centres(frame)[0])
        volumetric = nearest(truth, detector.detect(frame)[0])
        ev, score = frame.evidence, pipeline.refiner.scorer(frame)
        origins, directions = candidate_rays(frame)
        for i in range(truth.shape[0]):
            near = []
            for v in range(len(frame.view_names)):
                pixel = project(truth[i : i + 1], frame.cameras[v]).reshape(2)
                index = torch.nonzero(ev.centre_view == v).flatten()
                if index.numel():
                    gap = (ev.centres[index, :2].double() - pixel).norm(dim=1)
                    if gap.min() < NEAR_PX:
                        near.append(int(index[gap.argmin()]))
            row = {"chain": float(chain[i]), "volumetric": float(volumetric[i]), "views": len(near)}
            if row["chain"] > FOUND_MM:
                row["score_at_truth"] = float(score(truth[i : i + 1].to(origins)).reshape(-1)[0])
                if near:
                    points, _ = ray_points(
                        origins[near], directions[near], frame.space_center, frame.space_size, 100.0
                    )
                    scores = score(points).reshape(-1)
                    best = int(scores.argmax())
                    row["ray_best_score"] = float(scores[best])
                    row["ray_best_mm"] = float((points[best].double() - truth[i]).norm())
            rows.append(row)
    return rows


def _table(rows: list[dict]) -> list[str]:
    def share(sel, key, bound):
        return f"{100 * sum(r[key] <= bound for r in sel) / len(sel):.1f}" if sel else ""

    lines = [
        "| views with a candidate | people | chain found (300 mm) | volumetric | chain within "
        "100 mm | volumetric |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for views in range(max(r["views"] for r in rows) + 1):
        sel = [r for r in rows if r["views"] == views]
        if sel:
            lines.append(
                f"| {views} | {len(sel)} | {share(sel, 'chain', FOUND_MM)} | "
                f"{share(sel, 'volumetric', FOUND_MM)} | {share(sel, 'chain', 100)} | "
                f"{share(sel, 'volumetric', 100)} |"
            )
    lines.append(
        f"| all | {len(rows)} | {share(rows, 'chain', FOUND_MM)} | "
        f"{share(rows, 'volumetric', FOUND_MM)} | {share(rows, 'chain', 100)} | "
        f"{share(rows, 'volumetric', 100)} |"
    )
    return lines


def main() -> None:
    import statistics

    from hydra import compose, initialize_config_module

    from mvgnn.bench import machine, validation_scenes_of
    from mvgnn.checkpoints import load_module
    from mvgnn.data.readers import read_rig_or_shipped
    from mvgnn.data.synthetic import validation_scenes
    from mvgnn.models.volumetric_detector import VolumetricPersonDetector
    from mvgnn.pipeline import build_pipeline, pipeline_settings

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pipeline", default="realtime_seeded")
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--out", type=Path, default=RESULTS / "centre_misses.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("bench", overrides=[f"pipeline={args.pipeline}"])
    rig = read_rig_or_shipped("shelf")
    frames = validation_scenes_of(rig, args.scenes, seed=1)
    first = frames[0]
    pipeline = build_pipeline(
        pipeline_settings(cfg),
        validation_frames=lambda: validation_scenes(
            first.cameras, first.space_center, first.space_size, view_names=first.view_names
        ),
    )
    if pipeline.refiner is None:
        raise SystemExit(f"--pipeline {args.pipeline}: has no CRG to look into")
    detector = load_module(
        "shipped", VolumetricPersonDetector, "volumetric_detector",
        shipped_default="volumetric_detector",
    ).eval()  # fmt: skip
    with torch.inference_mode():
        rows = _per_person(frames, pipeline, detector)
    missed = [r for r in rows if r["chain"] > FOUND_MM]
    on_rays = [r for r in missed if "ray_best_mm" in r]
    median = statistics.median
    lines = [
        f"# Where `pipeline={args.pipeline}` misses people, against the volumetric detector",
        "",
        f"Command: `python experiments/centre_misses.py --pipeline {args.pipeline} --scenes "
        f"{args.scenes}`; {machine()}. {args.scenes} synthetic validation scenes of the Shelf "
        f"rig (seed 1, 1-5 people; never the test scenes). A person counts as found within "
        f"{FOUND_MM:.0f} mm; a view has a candidate for them when one of its 2D centre "
        f"candidates lies within {NEAR_PX:.0f} px of their projected centre.",
        "",
        *_table(rows),
        "",
        f"The chain misses {len(missed)} people.",
    ]
    if missed:
        lines.append(
            f"- CRG's confidence at their true centres: median "
            f"{median(r['score_at_truth'] for r in missed):.2f}; "
            f"{sum(r['score_at_truth'] >= 0.3 for r in missed)} of {len(missed)} reach 0.3."
        )
    if on_rays:
        close = [r for r in on_rays if r["ray_best_mm"] <= FOUND_MM]
        lines.append(
            f"- The best point along their candidates' rays ({len(on_rays)} with a candidate): "
            f"median confidence {median(r['ray_best_score'] for r in on_rays):.2f}, median "
            f"{median(r['ray_best_mm'] for r in on_rays):.0f} mm from the person; within "
            f"{FOUND_MM:.0f} mm for {len(close)}, {sum(r['ray_best_score'] >= 0.3 for r in close)}"
            f" of them at confidence >= 0.3."
        )
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
