"""Benchmark the two heatmap feature sources on Shelf-sized frames (CPU): rendered maps vs the
analytic evaluation, and how far apart they read.

Evidence (5 views, 1032 x 776 px, canonical15 + centre = 16 channels):

* ``real``: the real OpenPose BODY_25 detections of Shelf frames (4D-Association files,
  :func:`mvgnn.data.real_evidence.evidence_from_openpose`), several frames;
* ``synthetic``: pose-bank poses (3-5 people) placed in the Shelf space and turned into
  detections by :func:`mvgnn.data.noise.synthesize_evidence` (the fitted model when it is
  shipped, else the generic one).

Query sets per view, as the graph builders ask for them: ``CRG`` 1,800 points (a 12 x 12 x
12.5 lattice's worth of random 3D points in the capture space, projected), ``MMG`` the
centre candidates (padded to the largest view), ``PRG`` 15 joints x 4 people.

Variants: ``render+sample`` (render_heatmaps at stride 4, then FeatureMaps.sample),
``analytic`` (AnalyticHeatmaps: build the table, then sample), and the per-query parts alone
(``sample (maps)`` on maps rendered beforehand, ``sample (analytic)`` on a table built
beforehand), since a frame's maps serve all its queries.

Timing: variants interleaved round-robin, the order rotated each round; each measurement
repeats a call enough times to last ``--target-ms``; medians over rounds, and ratios as the
median of the per-round ratios. Agreement: |rendered - analytic| at the CRG query points that
lie inside the grid of cell centres, against the bounds of mvgnn/data/heatmaps.py. One torch
thread by default: on a small shared machine two threads measure the contention (tiny calls
took 10-100x longer), not the code. Writes
``results/evidence.json`` and ``results/evidence.md``.

    python experiments/bench_evidence.py            # the default run, ~1 minute on 2 cores
    python experiments/bench_evidence.py --quick    # a smoke run
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.heatmaps import AnalyticHeatmaps, candidate_sigmas, render_heatmaps
from mvgnn.data.readers import (
    read_4dassoc_calibration,
    read_4dassoc_detection_views,
    read_skeletons,
)
from mvgnn.data.real_evidence import evidence_from_openpose
from mvgnn.geometry import Camera, project
from mvgnn.paths import data_root
from mvgnn.skeletons import get_mapping

RESULTS = Path(__file__).resolve().parent / "results"
STRIDE = 4
CRG_QUERIES = 1800
PRG_PEOPLE = 4
# The Shelf capture space (VoxelPose's config): centre and full extent, mm.
SPACE_CENTER = torch.tensor([450.0, -320.0, 800.0])
SPACE_SIZE = torch.tensor([8000.0, 8000.0, 2000.0])


# Frames ######################################################################################


def real_frames(root: Path, frames: list[int]):
    """``(cameras [V], [(name, evidence, gt canonical15 [P, 15, 3])])`` of Shelf frames."""
    shelf = root / "shelf" / "4d_association"
    rig = read_4dassoc_calibration(shelf / "calibration.json")
    views = read_4dassoc_detection_views(shelf / "detection", rig)
    gt = read_skeletons(shelf / "gt.txt")
    to_canonical = get_mapping("shelf14_to_canonical15")
    out = []
    for f in frames:
        f = next(k for k in range(f, len(gt)) if gt[k])  # the first frame with people
        evidence = evidence_from_openpose([v[f] for v in views], source=f"shelf frame {f}")
        poses = [p[:14] for p in gt[f].values()]
        pose = to_canonical(torch.tensor(np.stack(poses), dtype=torch.float32))
        out.append((f"real {f}", evidence, pose))
    return rig.cameras, out


def synthetic_frames(cameras: Camera, count: int, seed: int):
    """Pose-bank scenes through the Shelf cameras; ``[]`` when the modules are missing."""
    try:
        from mvgnn.data import noise
        from mvgnn.data.pose_bank import load_pose_bank
    except ImportError as err:
        print(f"synthetic evidence skipped: {err}")
        return []
    try:
        model = noise.DetectionNoiseModel.default()
        model_name = "fitted Shelf model"
    except (OSError, ValueError):
        model = noise.DetectionNoiseModel()
        model_name = "generic model"
    bank = load_pose_bank()
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        people = int(rng.integers(3, 6))
        poses = torch.as_tensor(bank.sample(rng, people))
        angle = torch.as_tensor(rng.uniform(-math.pi, math.pi, people), dtype=torch.float32)
        c, s = torch.cos(angle), torch.sin(angle)
        rot = torch.stack([torch.stack([c, -s]), torch.stack([s, c])]).permute(2, 0, 1)
        poses[..., :2] = poses[..., :2] @ rot.transpose(1, 2)
        roots = torch.as_tensor(rng.uniform(-1200, 1200, (people, 2)), dtype=torch.float32)
        poses[..., :2] += roots[:, None] + SPACE_CENTER[:2]
        evidence = noise.synthesize_evidence(poses, cameras, model, rng)
        out.append((f"synthetic {i} ({model_name})", evidence, poses))
    return out


# Queries #####################################################################################


def crg_queries(cameras: Camera, n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    points = SPACE_CENTER + (torch.rand(n, 3, generator=g) - 0.5) * SPACE_SIZE * 0.6
    return project(points, cameras).float()  # [V, n, 2]


def mmg_queries(evidence: Evidence2D) -> torch.Tensor:
    lists = evidence.centre_lists()
    n = max(1, max(len(c) for c in lists))
    out = torch.zeros(len(lists), n, 2)
    for v, c in enumerate(lists):
        out[v, : len(c)] = c
    return out


def prg_queries(cameras: Camera, poses: torch.Tensor) -> torch.Tensor:
    poses = poses[:PRG_PEOPLE]
    if poses.shape[0] < PRG_PEOPLE:  # repeat people to reach the size
        reps = -(-PRG_PEOPLE // poses.shape[0])
        poses = poses.repeat(reps, 1, 1)[:PRG_PEOPLE]
    return project(poses.reshape(-1, 3), cameras).float()  # [V, 60, 2]


# Timing ######################################################################################


def seconds(call: Callable[[], object], repeat: int) -> float:
    start = time.perf_counter()
    for _ in range(repeat):
        call()
    return (time.perf_counter() - start) / repeat


def measure(calls: dict[str, Callable], target_s: float, rounds: int) -> dict[str, list[float]]:
    for call in calls.values():  # warm-up
        call()
    repeat = {n: max(1, round(target_s / max(seconds(c, 1), 1e-7))) for n, c in calls.items()}
    times: dict[str, list[float]] = {n: [] for n in calls}
    names = list(calls)
    for r in range(rounds):
        order = names[r % len(names) :] + names[: r % len(names)]
        for name in order:
            times[name].append(seconds(calls[name], repeat[name]))
    return times


def median_ratio(times: dict[str, list[float]], num: str, den: str) -> float:
    return statistics.median(a / b for a, b in zip(times[num], times[den], strict=True))


# Agreement ###################################################################################


def agreement(evidence: Evidence2D, size: torch.Tensor, pixels: torch.Tensor) -> dict:
    """|rendered - analytic| (float64) at ``pixels`` inside the grid of cell centres."""
    maps = render_heatmaps(evidence, size, stride=STRIDE, dtype=torch.float64)
    exact = AnalyticHeatmaps(evidence, size, dtype=torch.float64).sample(pixels.double())
    read = maps.sample(pixels.double())
    w, h = maps.maps.shape[-1], maps.maps.shape[-2]
    hx, hy = float(size[0, 0]) / w, float(size[0, 1]) / h
    lo = torch.tensor([hx / 2 - 0.5, hy / 2 - 0.5])
    hi = size.double() - torch.tensor([hx / 2 + 0.5, hy / 2 + 0.5])
    inside = ((pixels >= lo) & (pixels <= hi[:, None, :])).all(-1)
    diff = (read - exact)[inside]  # [M, 16]
    sk, sc = candidate_sigmas(evidence)
    scores = torch.cat([evidence.keypoints[:, 2], evidence.centres[:, 2]]).double().clamp(0, 1)
    sigmas = torch.cat([sk, sc]).double()
    return {
        "points": int(inside.sum()),
        "max_abs": float(diff.abs().max()),
        "p99_abs": float(diff.abs().flatten().quantile(0.99)),
        "median_abs_nonzero": float(diff.abs()[exact[inside] > 1e-3].median()),
        "min_diff": float(diff.min()),
        "max_diff": float(diff.max()),
        "second_order_bound": float((scores / sigmas**2).max()) * (hx**2 + hy**2) / 8,
        "lipschitz_bound": float((scores * math.exp(-0.5) / sigmas).max()) * math.hypot(hx, hy),
        "sigma_px_range": [float(sigmas.min()), float(sigmas.max())],
    }


# Report ######################################################################################


def machine_info(threads: int) -> dict:
    return {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "threads": threads,
    }


VARIANTS = ("render+sample", "analytic", "sample (maps)", "sample (analytic)")


def markdown(rows: list[dict], accuracy: list[dict], info: dict) -> str:
    lines = [
        "# Heatmap features: rendered maps vs analytic evaluation",
        "",
        "Written by `experiments/bench_evidence.py` "
        f"({info['date']}; torch {info['torch']}, {info['cores']} cores, "
        f"{info['threads']} threads, CPU). Shelf rig: 5 views, 1032 x 776 px; stride-{STRIDE} "
        "maps are 258 x 194 cells x 16 channels (15 canonical joints + centre).",
        "",
        "Median milliseconds per frame and query set (variants interleaved round-robin); "
        "`ratio` = median over rounds of (render+sample) / analytic; `ratio (sample)` the same "
        "for the per-query parts alone (maps rendered / table built beforehand).",
        "",
        "| evidence | queries | K | Kmax | " + " | ".join(VARIANTS) + " | ratio | ratio (sample) |",
        "|" + "---|" * (4 + len(VARIANTS) + 2),
    ]
    for r in rows:
        cells = [r["evidence"], r["queries"], str(r["candidates"]), str(r["kmax"])]
        cells += [f"{r['ms'][v]:.3f}" for v in VARIANTS]
        cells += [f"{r['ratio']:.1f}x", f"{r['ratio_sample']:.2f}x"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", *reading(rows)]
    lines += [
        "",
        "## Agreement at the CRG query points inside the grid (float64)",
        "",
        "`rendered - analytic`; bounds from mvgnn/data/heatmaps.py: one Gaussian errs by at "
        "most `s (hx^2 + hy^2) / (8 sigma^2)` (the lower side holds for the max too); the "
        "upper side of the max is bounded by the Lipschitz constant times the cell diagonal.",
        "",
        "| evidence | points | max abs | p99 abs | median abs (H > 1e-3) | min diff | max diff "
        "| 2nd-order bound | Lipschitz bound | sigma px |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for a in accuracy:
        lines.append(
            f"| {a['evidence']} | {a['points']} | {a['max_abs']:.4f} | {a['p99_abs']:.4f} | "
            f"{a['median_abs_nonzero']:.4f} | {a['min_diff']:.4f} | {a['max_diff']:.4f} | "
            f"{a['second_order_bound']:.4f} | {a['lipschitz_bound']:.4f} | "
            f"{a['sigma_px_range'][0]:.1f}-{a['sigma_px_range'][1]:.1f} |"
        )
    return "\n".join(lines) + "\n"


def reading(rows: list[dict]) -> list[str]:
    """What the table says: the per-frame ratio by query set, and after how many queries
    per frame maps rendered once would catch up with the analytic path."""
    lines = ["## Reading", ""]
    for kind in ("CRG", "MMG", "PRG"):
        ratios = [r["ratio"] for r in rows if r["queries"].startswith(kind)]
        if ratios:
            lines.append(
                f"* {kind}: analytic is {statistics.median(ratios):.0f}x faster per frame "
                f"(median; {min(ratios):.0f}x-{max(ratios):.0f}x) than rendering and sampling."
            )
    even = []
    for r in rows:
        if r["queries"].startswith("CRG"):
            n = int(r["queries"].split()[1])
            render = r["ms"]["render+sample"] - r["ms"]["sample (maps)"]
            extra = r["ms"]["sample (analytic)"] - r["ms"]["sample (maps)"]
            if extra > 0:
                even.append(n * render / extra)
    if even:
        lines.append(
            "* Per query, bilinear reads of maps rendered beforehand are cheaper (`ratio "
            "(sample)` < 1: one grid_sample against an exp per candidate slot), so maps "
            "rendered once per frame catch up with the analytic path only after "
            f"{min(even) / 1e3:.0f}k-{max(even) / 1e3:.0f}k queries per view and frame "
            "(render time / the per-query difference, CRG rows); even a 200 mm lattice over "
            "the whole 8 x 8 x 2 m Shelf space is 16k points, and the paper's balls around "
            "coarse centres ask for far fewer. Analytic features also carry no rasterisation "
            "error and no "
            "image-sized memory (5 x 16 x 194 x 258 floats = 16 MB per frame rendered)."
        )
    return lines


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[0, 100, 200])
    parser.add_argument("--synthetic", type=int, default=2, help="synthetic frames")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--target-ms", type=float, default=40.0)
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads (1: see the module docstring)"
    )
    parser.add_argument("--quick", action="store_true", help="1 frame each, 3 rounds")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    if args.quick:
        args.frames, args.synthetic, args.rounds, args.target_ms = args.frames[:1], 1, 3, 5.0
    return args


def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    cameras, frames = real_frames(data_root(), args.frames)
    frames += synthetic_frames(cameras, args.synthetic, seed=0)
    size = cameras.image_size.float()
    crg = crg_queries(cameras, CRG_QUERIES, seed=0)
    rows, accuracy = [], []
    for name, evidence, poses in frames:
        queries = {
            f"CRG {CRG_QUERIES}": crg,
            f"MMG {mmg_queries(evidence).shape[1]}": mmg_queries(evidence),
            f"PRG {15 * PRG_PEOPLE}": prg_queries(cameras, poses),
        }
        maps = render_heatmaps(evidence, size, stride=STRIDE)
        table = AnalyticHeatmaps(evidence, size)
        for qname, pixels in queries.items():
            calls = {
                "render+sample": lambda p=pixels, e=evidence: render_heatmaps(e, size).sample(p),
                "analytic": lambda p=pixels, e=evidence: AnalyticHeatmaps(e, size).sample(p),
                "sample (maps)": lambda p=pixels, m=maps: m.sample(p),
                "sample (analytic)": lambda p=pixels, t=table: t.sample(p),
            }
            with torch.inference_mode():
                times = measure(calls, args.target_ms / 1e3, args.rounds)
            row = {
                "evidence": name,
                "queries": qname,
                "candidates": int(evidence.keypoints.shape[0] + evidence.centres.shape[0]),
                "kmax": table.max_candidates,
                "ms": {k: 1e3 * statistics.median(v) for k, v in times.items()},
                "ratio": median_ratio(times, "render+sample", "analytic"),
                "ratio_sample": median_ratio(times, "sample (maps)", "sample (analytic)"),
                "rounds": args.rounds,
            }
            rows.append(row)
            print(
                f"{name:32s} {qname:9s} "
                + " ".join(f"{k}={v:.3f}ms" for k, v in row["ms"].items())
                + f" ratio={row['ratio']:.1f}x sample-ratio={row['ratio_sample']:.2f}x",
                flush=True,
            )
        accuracy.append({"evidence": name, **agreement(evidence, size, crg)})
        print(f"  agreement: {accuracy[-1]}", flush=True)
    info = machine_info(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    payload = {"info": info, "rows": rows, "agreement": accuracy}
    (args.out / "evidence.json").write_text(json.dumps(payload, indent=1) + "\n")
    (args.out / "evidence.md").write_text(markdown(rows, accuracy, info))
    return rows


if __name__ == "__main__":
    main()
