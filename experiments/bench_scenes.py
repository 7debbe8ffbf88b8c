"""Throughput and memory of synthetic scenes: sampler + evidence, one core.

For the shipped Shelf rig (5 views) and the Campus rig (3 views), and each people count
1..10: scenes per second of the :class:`~mvgnn.data.synthetic.SceneSampler` alone, of
:func:`~mvgnn.data.noise.synthesize_evidence` alone (on the sampled scenes) and of the two
together as :class:`~mvgnn.data.synthetic.SyntheticFrames` yields them. Then the resident
memory before and after streaming a long epoch of 1-5-person Shelf frames (nothing is
cached, so it should stay flat).

    python experiments/bench_scenes.py [--scenes 200] [--epoch 5000] [--out results/scenes.md]
"""

from __future__ import annotations

import argparse
import gc
import platform
import time
from pathlib import Path

import numpy as np
import torch

from mvgnn.data.noise import DetectionNoiseModel, synthesize_evidence
from mvgnn.data.pose_bank import load_pose_bank
from mvgnn.data.readers import load_shipped_rig
from mvgnn.data.synthetic import SceneSampler, SyntheticFrames, capture_space_from_cameras


def rss_mib() -> float:
    """Resident set size of this process (MiB), from /proc/self/status."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def rate(fn, count: int) -> float:
    start = time.perf_counter()
    for _ in range(count):
        fn()
    return count / (time.perf_counter() - start)


def throughput(rig_name: str, people: int, scenes: int, bank, model) -> dict:
    rig = load_shipped_rig(rig_name)
    center, size = capture_space_from_cameras(rig.cameras)
    sampler = SceneSampler(rig.cameras, space_center=center, space_size=size, pose_bank=bank,
                           min_people=people, max_people=people)  # fmt: skip
    rng = np.random.default_rng(0)
    sampled = [sampler.sample(rng) for _ in range(scenes)]
    it = iter(sampled)
    sampler_rate = rate(lambda: sampler.sample(rng), scenes)
    evidence_rate = rate(
        lambda: synthesize_evidence(next(it).poses, rig.cameras, model, rng), scenes
    )
    frames = SyntheticFrames(sampler, model, num_scenes=scenes, seed=1)
    start = time.perf_counter()
    keypoints = sum(f.evidence.keypoints.shape[0] for f in frames)
    frames_rate = scenes / (time.perf_counter() - start)
    return {
        "rig": rig_name,
        "views": len(rig),
        "people": people,
        "sampler": sampler_rate,
        "evidence": evidence_rate,
        "frames": frames_rate,
        "keypoints": keypoints / scenes,
    }


def memory(epoch: int, bank, model) -> tuple[float, float, float, float]:
    rig = load_shipped_rig("shelf")
    center, size = capture_space_from_cameras(rig.cameras)
    sampler = SceneSampler(rig.cameras, space_center=center, space_size=size, pose_bank=bank)
    frames = SyntheticFrames(sampler, model, num_scenes=epoch, seed=2)
    warm = SyntheticFrames(sampler, model, num_scenes=200, seed=3)
    for _ in warm:  # first-use allocations (allocator pools, lazy imports) before measuring
        pass
    gc.collect()
    before = rss_mib()
    middle = None
    start = time.perf_counter()
    for i, _ in enumerate(frames):
        if i == epoch // 2:
            middle = rss_mib()
    seconds = time.perf_counter() - start
    gc.collect()
    return before, middle, rss_mib(), epoch / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=200, help="scenes per timing")
    parser.add_argument("--epoch", type=int, default=5000, help="scenes of the memory epoch")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "scenes.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    bank, model = load_pose_bank(), DetectionNoiseModel.default()

    rows = [throughput(r, p, args.scenes, bank, model)
            for r in ("shelf", "campus") for p in range(1, 11)]  # fmt: skip
    before, middle, after, epoch_rate = memory(args.epoch, bank, model)

    lines = [
        "# Synthetic scenes: throughput and memory",
        "",
        f"`python experiments/bench_scenes.py --scenes {args.scenes} --epoch {args.epoch}`; "
        f"one core (`torch.set_num_threads(1)`), {platform.processor() or platform.machine()}, "
        f"torch {torch.__version__}, numpy {np.__version__}. Shipped pose bank "
        f"({len(bank)} poses), shipped noise model (fitted on Shelf), capture space derived "
        "from the cameras. Scenes per second; `frames` = sampler + evidence + Frame, as "
        "`SyntheticFrames` yields them; `keypoints` = mean 2D candidates per frame.",
        "",
        "| rig | views | people | sampler /s | evidence /s | frames /s | keypoints |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['rig']} | {r['views']} | {r['people']} | {r['sampler']:.0f} | "
            f"{r['evidence']:.0f} | {r['frames']:.0f} | {r['keypoints']:.0f} |"
        )
    slowest = min(rows, key=lambda r: r["evidence"])
    most = {
        name: max((r["people"] for r in rows if r["rig"] == name and r["frames"] >= 200), default=0)
        for name in ("shelf", "campus")
    }
    lines += [
        "",
        f"Goal >= 200 scenes/s for the evidence: slowest {slowest['evidence']:.0f}/s "
        f"({slowest['rig']}, {slowest['people']} people). Sampler + evidence together reach "
        f"200/s up to {most['shelf']} people (Shelf) and {most['campus']} people (Campus). "
        "Timings on a shared 2-core machine (other jobs running): read them as lower bounds.",
        "",
        f"Memory over an epoch of {args.epoch} Shelf frames (1-5 people, {epoch_rate:.0f} "
        f"frames/s): RSS {before:.1f} MiB before, {middle:.1f} MiB half way, {after:.1f} MiB "
        f"after ({after - before:+.1f} MiB).",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)


if __name__ == "__main__":
    main()
