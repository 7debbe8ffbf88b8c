"""Cost of building the graphs of one frame: direct batched tensors vs a list of PyG ``Data``
collated by ``Batch.from_data_list``.

The CRG query graphs of a frame (~1,830 five-node complete graphs in the paper) must be built
as one batch directly; this measures why. Also times the MMG and PRG builders at the paper's
sizes. Variants run round-robin in one process (the machine's speed drifts); the table gives
medians over rounds and the median of the per-round ratios.

    python experiments/bench_graphs.py [--rounds 15] [--threads 1]

Writes experiments/results/graphs.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from pathlib import Path

import torch
from torch_geometric.data import Batch, Data

from mvgnn.data.graphs import matching_graph, pose_graphs, query_graphs
from mvgnn.geometry import Camera, look_at_rotation, project

RESULTS = Path(__file__).resolve().parent / "results"
LIMBS15 = [(0, 1), (0, 2), (0, 3), (3, 4), (4, 5), (2, 6), (6, 7), (7, 8), (0, 9), (9, 10),
           (10, 11), (2, 12), (12, 13), (13, 14)]  # fmt: skip


def ring_rig(num_views: int) -> Camera:
    cams = []
    for i in range(num_views):
        angle = 2 * math.pi * i / num_views
        centre = torch.tensor([4500 * math.cos(angle), 4500 * math.sin(angle), 2200.0])
        R = look_at_rotation(centre, torch.tensor([0.0, 0.0, 900.0]))
        K = [[1000.0, 0.0, 960.0], [0.0, 1000.0, 540.0], [0.0, 0.0, 1.0]]
        cams.append(Camera.create(K, R, -R @ centre, image_size=(1920, 1080)))
    return Camera.stack(cams)


def query_graphs_by_list(points: torch.Tensor, rig: Camera) -> Batch:
    """The slow way: one ``Data`` per query, then ``Batch.from_data_list``."""
    num_views = rig.K.shape[0]
    pixel, depth = project(points, rig, return_depth=True)
    size = rig.image_size.to(pixel.dtype)
    inside = (depth > 0) & (pixel >= -0.5).all(-1) & (pixel <= size[:, None] - 0.5).all(-1)
    src, dst = torch.meshgrid(torch.arange(num_views), torch.arange(num_views), indexing="ij")
    keep = src != dst
    complete = torch.stack([src[keep], dst[keep]])
    data = []
    for q in range(points.shape[0]):
        edges = complete[:, inside[complete[0], q]]
        data.append(
            Data(pixel=pixel[:, q], mask=inside[:, q], edge_index=edges, num_nodes=num_views)
        )
    return Batch.from_data_list(data)


def timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return (time.perf_counter() - start) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--queries", type=int, default=1830)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rig = ring_rig(5)
    gen = torch.Generator().manual_seed(0)
    lo, hi = torch.tensor([-3000.0, -3000.0, 0.0]), torch.tensor([3000.0, 3000.0, 2000.0])
    points = lo + (hi - lo) * torch.rand(args.queries, 3, generator=gen)
    people = torch.randn(4, 15, 3, generator=gen) * 200 + torch.tensor([0.0, 0.0, 1000.0])
    centres = [project(people[:, 2], rig[v]) for v in range(5)]

    variants = {
        f"CRG {args.queries} queries, direct batch": lambda: query_graphs(points, rig),
        f"CRG {args.queries} queries, list of Data + from_data_list": lambda: query_graphs_by_list(
            points, rig
        ),
        "MMG 5 views x 4 people": lambda: matching_graph(centres, rig),
        "PRG 4 people x 15 joints x 5 views": lambda: pose_graphs(people, rig, LIMBS15),
    }
    names = list(variants)
    for fn in variants.values():  # warm-up
        fn()
    times: dict[str, list[float]] = {n: [] for n in names}
    for _ in range(args.rounds):
        for name in names:
            times[name].append(timed(variants[name]))
    direct, listed = names[0], names[1]
    ratios = [b / a for a, b in zip(times[direct], times[listed], strict=True)]
    result = {
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "threads": args.threads,
        "torch": torch.__version__,
        "rounds": args.rounds,
        "median_ms": {n: statistics.median(t) for n, t in times.items()},
        "list_over_direct_ratio_median": statistics.median(ratios),
    }
    lines = [
        f"Graph building, {result['machine']}, torch {torch.__version__}, {args.threads} "
        f"thread(s), median of {args.rounds} round-robin rounds",
        "",
        "| graphs of one frame | median ms |",
        "| --- | ---: |",
        *[f"| {n} | {ms:.3f} |" for n, ms in result["median_ms"].items()],
        "",
        f"list-of-Data / direct (median of per-round ratios): "
        f"{result['list_over_direct_ratio_median']:.0f}x",
        "",
        "Command: `python experiments/bench_graphs.py`",
    ]
    table = "\n".join(lines)
    print(table)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "graphs.json").write_text(json.dumps(result, indent=2) + "\n")
    (RESULTS / "graphs.md").write_text(table + "\n")


if __name__ == "__main__":
    main()
