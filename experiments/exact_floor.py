"""The exact floor: where the error of perfect 2D evidence with oracle matching comes from.

Synthetic scenes through the real Panoptic 5-camera rig (``data=synthetic_panoptic``), every
rate and pixel error of the detection noise model set to zero (:data:`ZERO_NOISE`), the
ground-truth matcher and the triangulation estimator without PRG (``pipeline=gt_tri
prg_checkpoint=null``): ``mvgnn-eval`` with :func:`eval_overrides` scores what this breaks down.

Per ground-truth person: how many views see its root / its joints (in front and inside the
image, without and with the sampler's field-of-view test), how many views have its centre
candidate, whether a proposal reaches it (and if not, why), the error of the centre and of
each joint of its initial pose;
per candidate: whether it is a point outside the field of view folded into the image by the
distortion polynomial, and the round trip of undistortion (pixel -> ray -> pixel); per joint
of the initial poses (at the chain's centres, and at the ground-truth roots): its error by
the number of views that see it, and whether the estimator found it or it was filled.

    python experiments/exact_floor.py --scenes 30
    python experiments/exact_floor.py --scenes 100 --out report.txt

experiments/results/exact_floor.md holds its report on 100 scenes before and after the
fixes, with the ``mvgnn-eval`` figures.
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

import numpy as np
import torch

#: The data.noise override of a noise-free detector: the ``zero`` preset (every rate and
#: pixel error 0, occluded joints as sharp as the others; :data:`mvgnn.data.noise.NOISE_PRESETS`).
ZERO_NOISE = "data.noise=zero"


def eval_overrides(scenes: int) -> list[str]:
    """The ``mvgnn-eval`` overrides of the exact-floor run."""
    return [
        "data=synthetic_panoptic",
        f"data.test_size={scenes}",
        "pipeline=gt_tri",
        "prg_checkpoint=null",
        ZERO_NOISE,
    ]


def _compose(overrides: list[str]):
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        return compose("eval", overrides)


def _fov_inside(points: torch.Tensor, cameras) -> torch.Tensor:
    """``[V, N]``: points inside each view's field of view by the sampler's rule."""
    from mvgnn.data.synthetic.visibility import visible_in_views

    return visible_in_views(points.reshape(-1, 3), cameras)


def _image_inside(points: torch.Tensor, cameras) -> torch.Tensor:
    """``[V, N]``: in front and projected inside the image, without the field-of-view test
    (the rule the synthesis had before it asked for the field of view too)."""
    from mvgnn.geometry import project

    px, depth = project(points.reshape(-1, 3).to(cameras.dtype), cameras, return_depth=True)
    size = cameras.image_size.to(px.dtype)[:, None, :] - 1
    return (depth > 100) & (px >= 0).all(-1) & (px <= size).all(-1)


def analyse(frames, pipeline) -> dict:
    from mvgnn.evaluation import ground_truth_centres
    from mvgnn.geometry import pixel_rays, project
    from mvgnn.metrics import pose_ap

    rows = []  # one per GT person
    cand = collections.Counter()
    roundtrip = []
    preds, scores_all, truths = [], [], []
    for frame in frames:
        cams = frame.cameras
        gt = frame.poses.double()  # [P, J, 3]
        P, J = gt.shape[:2]
        roots = ground_truth_centres(frame).double()
        ev = frame.evidence
        # Candidates: folded (outside the FOV) or not; undistortion round trip.
        person, joint, view = ev.keypoint_person, ev.keypoint_joint, ev.keypoint_view
        true = person >= 0
        pts = gt[person[true], joint[true]]
        fov = _fov_inside(pts, cams)[view[true], torch.arange(int(true.sum()))]
        cand["true"] += int(true.sum())
        cand["folded"] += int((~fov).sum())
        px = ev.keypoints[true, :2].double()
        rays = pixel_rays(px[:, None, :], cams[view[true]])
        back = project((rays.origin + 1000 * rays.direction)[:, 0:1], cams[view[true]]).reshape(
            -1, 2
        )
        trip = (back - px).norm(dim=-1)
        exact = project(pts[:, None, :], cams[view[true]]).reshape(-1, 2)
        roundtrip.append(torch.stack([trip, (exact - px).norm(dim=-1)], 1))

        fov_joint = _fov_inside(gt, cams).view(-1, P, J)  # [V, P, J]
        syn_joint = _image_inside(gt, cams).view(-1, P, J)
        centre_views = torch.zeros(P, dtype=torch.long)
        for p in ev.centre_person[ev.centre_person >= 0].tolist():
            centre_views[p] += 1

        proposals = pipeline.matcher.localise(frame)
        kept, _, _ = pipeline.centres(frame)
        out = pipeline(frame)
        preds.append(out.poses.double().numpy())
        scores_all.append(out.scores.double().numpy())
        truths.append({i: gt[i].numpy() for i in range(P)})
        oracle = pipeline.poses_at(frame, roots.to(cams.dtype))
        for i in range(P):
            d_prop = (proposals.centres.double() - roots[i]).norm(dim=-1)
            d_kept = (kept.double() - roots[i]).norm(dim=-1)
            row = {
                "frame": int(frame.index),
                "people": P,
                "root_views_syn": int(syn_joint[:, i, 2].sum()),
                "root_views_fov": int(fov_joint[:, i, 2].sum()),
                "centre_cands": int(centre_views[i]),
                "joint_views_fov": fov_joint[:, i].sum(0).numpy(),  # [J]
                "joint_views_syn": syn_joint[:, i].sum(0).numpy(),
                "proposal_mm": float(d_prop.min()) if d_prop.numel() else np.inf,
                "kept_mm": float(d_kept.min()) if d_kept.numel() else np.inf,
                "nearest_other_mm": float(
                    min(
                        [(roots[i] - roots[k]).norm().item() for k in range(P) if k != i],
                        default=np.inf,
                    )
                ),
                "inside_space": bool(
                    (
                        (roots[i] - frame.space_center.double()).abs()
                        <= frame.space_size.double() / 2
                    ).all()
                ),
            }
            if out.poses.shape[0]:
                err = (out.poses.double() - gt[i]).norm(dim=-1)  # [Q, J]
                q = int(err.mean(-1).argmin())
                row["pose_err"] = err[q].numpy()
                row["pose_missing"] = out.missing[q].numpy()
            row["oracle_err"] = (oracle.poses[i].double() - gt[i]).norm(dim=-1).numpy()
            row["oracle_missing"] = oracle.missing[i].numpy()
            rows.append(row)
    rt = torch.cat(roundtrip).numpy()
    pose = pose_ap(preds, scores_all, truths)
    return {"rows": rows, "candidates": cand, "roundtrip": rt, "pose": pose}


def report(result: dict) -> str:
    rows = result["rows"]
    lines = []
    n = len(rows)
    lines.append(f"people: {n}")
    c = result["candidates"]
    rt = result["roundtrip"]
    lines.append(
        f"true candidates: {c['true']}, folded into the image from outside the field of view: "
        f"{c['folded']}"
    )
    lines.append(
        f"undistortion round trip (px): median {np.median(rt[:, 0]):.2g}, p99 "
        f"{np.quantile(rt[:, 0], 0.99):.2g}, max {rt[:, 0].max():.3g}; candidate vs exact "
        f"projection: max {rt[:, 1].max():.3g}"
    )
    found = [r for r in rows if r["proposal_mm"] < 25]
    kept = [r for r in rows if r["kept_mm"] < 25]
    lines.append(f"proposed within 25 mm: {len(found)} ({100 * len(found) / n:.1f} %)")
    lines.append(f"kept after the capture-space check: {len(kept)} ({100 * len(kept) / n:.1f} %)")
    why = collections.Counter()
    for r in rows:
        if r["kept_mm"] < 25:
            continue
        if r["proposal_mm"] < 25:
            why["dropped outside the capture space"] += 1
        elif r["centre_cands"] < 2:
            why[f"centre candidates in {r['centre_cands']} view(s)"] += 1
        else:
            why["clustered / triangulated wrongly"] += 1
    lines.append("not kept: " + ", ".join(f"{k}: {v}" for k, v in sorted(why.items())))
    by_views = collections.Counter((r["root_views_syn"], r["root_views_fov"]) for r in rows)
    lines.append(
        "root seen in (image rule without the FOV test, FOV rule) views: "
        + ", ".join(f"{k}: {v}" for k, v in sorted(by_views.items()))
    )
    two = [r for r in rows if r["root_views_fov"] >= 2]
    two_kept = [r for r in two if r["kept_mm"] < 25]
    lines.append(
        f"people whose root >= 2 views see (FOV rule): {len(two)}, kept: {len(two_kept)} "
        f"({100 * len(two_kept) / max(len(two), 1):.1f} %)"
    )
    outside = [r for r in rows if not r["inside_space"]]
    lines.append(f"roots outside the capture box: {len(outside)}")

    for key in ("pose", "oracle"):
        err = np.stack([r[f"{key}_err"] for r in rows if f"{key}_err" in r and r["kept_mm"] < 25])
        miss = np.stack(
            [r[f"{key}_missing"] for r in rows if f"{key}_err" in r and r["kept_mm"] < 25]
        )
        views = np.stack(
            [r["joint_views_fov"] for r in rows if f"{key}_err" in r and r["kept_mm"] < 25]
        )
        lines.append(
            f"{key} poses of the kept people: joint error mean {err.mean():.2f} mm, median "
            f"{np.median(err):.3g}, p95 {np.quantile(err, 0.95):.3g}; filled (missing) joints "
            f"{miss.sum()} ({100 * miss.mean():.2f} %), their mean error "
            f"{err[miss].mean() if miss.any() else 0:.1f} mm; error of the found joints "
            f"{err[~miss].mean():.3f} mm"
        )
        for v in range(6):
            sel = views == v
            if sel.any():
                lines.append(
                    f"  joints seen in {v} views (FOV rule): {sel.sum()}, missing "
                    f"{miss[sel].sum()}, mean error {err[sel].mean():.2f} mm, share of the "
                    f"total error {100 * err[sel].sum() / err.sum():.1f} %"
                )
        big = (err > 5) & ~miss
        lines.append(f"  found joints with error > 5 mm: {big.sum()}")
    p = result["pose"]
    lines.append(str(p))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=30)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    from hydra.utils import instantiate

    from mvgnn.evaluation import with_centre_labels
    from mvgnn.pipeline import build_pipeline, pipeline_settings

    torch.set_num_threads(1)
    cfg = _compose(eval_overrides(args.scenes))
    datamodule = instantiate(cfg.data)
    datamodule.setup("test")
    frames = [with_centre_labels(f) for f in datamodule.test_dataloader().dataset]
    pipeline = build_pipeline(pipeline_settings(cfg))
    text = report(analyse(frames, pipeline))
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
