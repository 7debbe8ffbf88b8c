"""10,000 frames of inference with flat memory: the resident memory of one process
running the chain frame after frame.

Synthetic Shelf-rig scenes (1-5 people, the data configs' sampler and noise model, made on
the fly so the frames themselves hold no memory) go through a configured chain; the process's
resident set size is sampled every ``--every`` frames. Flat means: after the warm-up the RSS
stops growing (the last sample within a few MB of the sample at 10 %).

    python experiments/memory_soak.py [--frames 10000] [--pipeline realtime]

Writes experiments/results/memory_soak.md.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

RESULTS = Path(__file__).resolve().parent / "results"


def rss_mb() -> float:
    """The current resident set size (MB), from /proc."""
    with open("/proc/self/statm", encoding="ascii") as f:
        pages = int(f.read().split()[1])
    import os

    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def main() -> None:
    from hydra import compose, initialize_config_module

    from mvgnn.data.readers import load_shipped_rig
    from mvgnn.data.synthetic import (
        SceneSampler,
        SyntheticFrames,
        capture_space_from_cameras,
        validation_scenes,
    )
    from mvgnn.pipeline import build_pipeline, pipeline_settings

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=10000)
    parser.add_argument("--every", type=int, default=500)
    parser.add_argument("--pipeline", default="realtime", help="a conf/pipeline/ name")
    parser.add_argument("--out", default=str(RESULTS / "memory_soak.md"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose("eval", [f"pipeline={args.pipeline}"])
    rig = load_shipped_rig("shelf")
    center, size = capture_space_from_cameras(rig.cameras)
    sampler = SceneSampler(rig.cameras, space_center=center, space_size=size)
    frames = SyntheticFrames(sampler, num_scenes=args.frames, seed=7, advance_epochs=False,
                             view_names=list(rig.names))  # fmt: skip
    pipeline = build_pipeline(
        pipeline_settings(cfg),
        validation_frames=lambda: validation_scenes(rig.cameras, center, size),
    )
    samples, people, start = [(0, rss_mb())], 0, time.perf_counter()
    for k, frame in enumerate(frames, start=1):
        people += len(pipeline(frame).poses)
        if k % args.every == 0:
            samples.append((k, rss_mb()))
    elapsed = time.perf_counter() - start
    tenth = next(mb for k, mb in samples if k >= args.frames // 10)
    lines = [
        "# 10,000 frames of inference: resident memory",
        "",
        f"Command: `python experiments/memory_soak.py --frames {args.frames} --pipeline "
        f"{args.pipeline}` (2-core CPU, one torch thread). {args.frames} synthetic Shelf-rig "
        f"scenes, made on the fly, through `pipeline={args.pipeline}`; {people} people found, "
        f"{1e3 * elapsed / args.frames:.1f} ms per frame (scene synthesis included).",
        "",
        f"RSS after {samples[1][0]} frames {samples[1][1]:.0f} MB, at 10 % {tenth:.0f} MB, at "
        f"the end {samples[-1][1]:.0f} MB: growth from 10 % to the end "
        f"{samples[-1][1] - tenth:+.1f} MB.",
        "",
        "| frames | RSS (MB) |",
        "| ---: | ---: |",
        *(f"| {k} | {mb:.1f} |" for k, mb in samples),
    ]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
