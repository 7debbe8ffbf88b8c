"""Benchmark EdgeConvE against PyG's EdgeConv on the paper's graph sizes (CPU).

Graphs (one frame each, plain torch):

* MMG: 5 views x P people (P = 4, 10), one node per person per view, directed edges between
  every pair of nodes of different views, one edge feature (s_corr);
* CRG: 1,800 five-node complete query graphs (no self loops, no edge features: the paper uses
  plain EdgeConv there), also run through the dense ``[B, V, F]`` path;
* PRG: 15 joints x 5 views, single-view skeleton edges (both directions) and cross-view
  same-joint edges, a one-hot edge type (2 features); also ten such graphs batched (``prg10``,
  a frame's proposals), where per-call overheads weigh less.

Variants: ``edgeconv`` (PyG's EdgeConv, no edge features), ``naive`` (EdgeConvE: the
per-edge first layer), ``factorized`` (FactorizedEdgeConvE, the same weights), and on CRG
``dense_naive`` (every pair through h_theta, as dense tensors) and ``dense``
(DenseEdgeConvE sharing the factorised layer's weights). h_theta has 1 layer (Linear + ReLU,
DGCNN's EdgeConv) or 2 layers (Linear, ReLU, Linear), all widths equal to the feature width.

Timing: variants interleaved round-robin in one process, the order rotated every round; each
measurement repeats a call enough times to last ``--target-ms``; per case we report the median
time of each variant and the median over rounds of the per-round ratios (the machine's speed
drifts, a ratio within one round does not). Writes ``layers.json`` and ``layers.md``.

    python experiments/bench_layers.py               # the default run, ~3 minutes
    python experiments/bench_layers.py --threads 2   # both cores, on a quiet machine only
    python experiments/bench_layers.py --quick       # a smoke run

Threads: one by default. The development machine has 2 cores shared with other jobs; with 2
threads, any other busy process stalls every parallel region (measured 10-100x slow-downs),
while a single thread only loses its share. The ``others`` column reports how much CPU other
processes took during each row, so distorted rows can be told apart.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import torch
import torch_geometric
from torch_geometric.nn import EdgeConv

from mvgnn.nn import EdgeConvE, FactorizedEdgeConvE
from mvgnn.nn.dense import neighbour_index

RESULTS = Path(__file__).resolve().parent / "results"
VIEWS = 5
# A 15-joint tree with 14 bones (the Panoptic 15-joint layout's topology).
BONES_15 = [
    (0, 1), (0, 2), (0, 3), (3, 4), (4, 5), (0, 9), (9, 10),
    (10, 11), (2, 6), (2, 12), (6, 7), (7, 8), (12, 13), (13, 14),
]  # fmt: skip


# Graphs ######################################################################################


@dataclass
class Graph:
    name: str
    num_nodes: int
    edge_index: torch.Tensor  # [2, E]
    edge_dim: int  # 0: no edge features
    dense_batch: int | None = None  # complete graphs: node b * V + v is x_dense[b, v]
    note: str = ""


def _complete_multipartite(part: torch.Tensor) -> torch.Tensor:
    """Directed edges between all pairs of nodes whose ``part`` differs: ``[2, E]``."""
    src, dst = torch.meshgrid(torch.arange(part.numel()), torch.arange(part.numel()), indexing="ij")
    keep = part[src] != part[dst]
    return torch.stack([src[keep], dst[keep]])


def mmg_graph(people: int) -> Graph:
    view = torch.arange(VIEWS).repeat_interleave(people)
    edge_index = _complete_multipartite(view)
    return Graph(f"MMG {VIEWS}x{people}", view.numel(), edge_index, edge_dim=1)


def crg_graph(queries: int) -> Graph:
    one = _complete_multipartite(torch.arange(VIEWS))  # one complete graph, no self loops
    offsets = (torch.arange(queries) * VIEWS).repeat_interleave(one.size(1))
    edge_index = one.repeat(1, queries) + offsets
    return Graph(f"CRG {queries}x{VIEWS}", queries * VIEWS, edge_index, 0, dense_batch=queries)


def prg_graph(people: int = 1, joints: int = 15) -> Graph:
    bones = torch.tensor(BONES_15).t()  # [2, 14]
    views = _complete_multipartite(torch.arange(VIEWS))  # [2, 20]: ordered pairs of views
    node = torch.arange(people * VIEWS * joints).view(people, VIEWS, joints)
    edges = []
    for p in range(people):
        for v in range(VIEWS):
            single_view = node[p, v][bones]
            edges += [single_view, single_view.flip(0)]
        edges += [node[p, :, j][views] for j in range(joints)]  # cross-view, same joint
    name = f"PRG {joints}x{VIEWS}" + ("" if people == 1 else f"x{people}")
    return Graph(name, people * VIEWS * joints, torch.cat(edges, dim=1), edge_dim=2)


# Layers ######################################################################################


def h_theta(in_features: int, width: int, layers: int) -> torch.nn.Sequential:
    if layers == 1:
        return torch.nn.Sequential(torch.nn.Linear(in_features, width), torch.nn.ReLU())
    return torch.nn.Sequential(
        torch.nn.Linear(in_features, width), torch.nn.ReLU(), torch.nn.Linear(width, width)
    )


def factorized_layer(width: int, edge_dim: int, layers: int) -> FactorizedEdgeConvE:
    """The factorised layer whose ``nn`` is :func:`h_theta`'s stack (1 layer: Linear, ReLU)."""
    if layers == 1:
        return FactorizedEdgeConvE(width, width, edge_dim=edge_dim, act_last=True)
    return FactorizedEdgeConvE(width, width, edge_dim=edge_dim, hidden_channels=width)


@dataclass
class Inputs:
    x: torch.Tensor
    edge_attr: torch.Tensor | None
    x_dense: torch.Tensor | None


def make_inputs(graph: Graph, width: int) -> Inputs:
    x = torch.randn(graph.num_nodes, width)
    edge_attr = None
    if graph.edge_dim == 1:
        edge_attr = torch.rand(graph.edge_index.size(1), 1)
    elif graph.edge_dim > 1:
        kind = torch.randint(0, graph.edge_dim, (graph.edge_index.size(1),))
        edge_attr = torch.nn.functional.one_hot(kind, graph.edge_dim).float()
    x_dense = None if graph.dense_batch is None else x.view(graph.dense_batch, VIEWS, width)
    return Inputs(x, edge_attr, x_dense)


def make_variants(graph: Graph, width: int, layers: int) -> dict[str, Callable]:
    """Callables ``f(x, x_dense) -> Tensor`` per variant (edge features bound in)."""
    edge_index = graph.edge_index
    conv = EdgeConv(h_theta(2 * width, width, layers))
    conv_f = factorized_layer(width, graph.edge_dim, layers)
    conv_e = EdgeConvE(conv_f.nn)  # the same weights, the per-edge first layer

    def edgeconv(x, x_dense, edge_attr):
        return conv(x, edge_index)

    def naive(x, x_dense, edge_attr):
        return conv_e(x, edge_index, edge_attr)

    def factorized(x, x_dense, edge_attr):
        return conv_f(x, edge_index, edge_attr)

    variants = {"edgeconv": edgeconv, "naive": naive, "factorized": factorized}
    if graph.dense_batch is not None and graph.edge_dim == 0:
        dense_conv = conv_f.dense()

        def dense_naive(x, x_dense, edge_attr):
            return _dense_per_pair(conv_f.nn, x_dense).reshape(-1, width)

        def dense(x, x_dense, edge_attr):
            return dense_conv(x_dense).reshape(-1, width)

        variants |= {"dense_naive": dense_naive, "dense": dense}
    return variants


def _dense_per_pair(nn: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``max_{j != i} nn(x_i || x_j - x_i)`` on ``[B, V, F]``, every pair through ``nn``."""
    nbr = neighbour_index(x.size(1))  # [V, V - 1]
    x_i = x.unsqueeze(2).expand(-1, -1, nbr.size(1), -1)
    return nn(torch.cat([x_i, x[:, nbr] - x_i], dim=-1)).amax(dim=2)


def check_agreement(variants: dict[str, Callable], inputs: Inputs) -> float:
    """Largest difference between the EdgeConvE variants (same weights): must be ~1e-6."""
    with torch.inference_mode():
        outs = {k: f(inputs.x, inputs.x_dense, inputs.edge_attr) for k, f in variants.items()}
    ref = outs["naive"]
    diffs = [(outs[k] - ref).abs().max().item() for k in outs if k != "edgeconv"]
    return max(diffs)


# Timing ######################################################################################


def make_call(fn: Callable, inputs: Inputs, backward: bool) -> Callable[[], None]:
    if not backward:

        def forward_only():
            with torch.inference_mode():
                fn(inputs.x, inputs.x_dense, inputs.edge_attr)

        return forward_only

    def forward_backward():
        x = inputs.x.detach().requires_grad_()
        x_dense = None if inputs.x_dense is None else x.view_as(inputs.x_dense)
        fn(x, x_dense, inputs.edge_attr).sum().backward()

    return forward_backward


def seconds(call: Callable[[], None], repeat: int) -> float:
    start = time.perf_counter()
    for _ in range(repeat):
        call()
    return (time.perf_counter() - start) / repeat


@dataclass
class Measurement:
    times: dict[str, list[float]] = field(default_factory=dict)  # variant -> seconds per round
    repeat: dict[str, int] = field(default_factory=dict)
    foreign_cpu: float | None = None  # share of the CPUs other processes used meanwhile


def measure(
    calls: dict[str, Callable[[], None]], target_s: float, budget_s: float, rounds: int
) -> Measurement:
    result = Measurement()
    single = {}
    for name, call in calls.items():
        call()  # warm-up (allocations, PyG's generated code)
        single[name] = seconds(call, 1)
        result.repeat[name] = max(1, round(target_s / max(single[name], 1e-6)))
        result.times[name] = []
    round_cost = sum(single[n] * result.repeat[n] for n in calls)
    rounds = max(3, min(rounds, int(budget_s / max(round_cost, 1e-9))))
    names = list(calls)
    before = _cpu_ticks()
    for r in range(rounds):
        order = names[r % len(names) :] + names[: r % len(names)]
        for name in order:
            result.times[name].append(seconds(calls[name], result.repeat[name]))
    result.foreign_cpu = _foreign_share(before, _cpu_ticks())
    return result


def _cpu_ticks() -> tuple[int, int, int] | None:
    """(busy ticks of the machine, ticks of this process, all ticks) from /proc (Linux)."""
    try:
        with open("/proc/stat") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
        with open("/proc/self/stat") as f:
            own = f.read().rsplit(")", 1)[1].split()
    except (OSError, ValueError):
        return None
    idle = fields[3] + fields[4]  # idle + iowait
    return sum(fields) - idle, int(own[11]) + int(own[12]), sum(fields)


def _foreign_share(before, after) -> float | None:
    """Share of the machine's CPU time other processes used in between (0: alone, 1: all)."""
    if before is None or after is None or after[2] == before[2]:
        return None
    busy, own, total = (a - b for a, b in zip(after, before, strict=True))
    return round(max(0.0, (busy - own) / total), 3)


def median_ratio(m: Measurement, num: str, den: str) -> float:
    return statistics.median(a / b for a, b in zip(m.times[num], m.times[den], strict=True))


def min_ratio(m: Measurement, num: str, den: str) -> float:
    """Ratio of the fastest rounds: other processes only ever add time, so under load this
    is the better estimate of the intrinsic ratio."""
    return min(m.times[num]) / min(m.times[den])


# Report ######################################################################################

RATIOS = [
    ("E/EC", "factorized", "edgeconv", "FactorizedEdgeConvE / EdgeConv; goal <= 1.1"),
    ("naive E/EC", "naive", "edgeconv", "EdgeConvE (per edge) / EdgeConv: the edge features' cost"),
    ("naive/fact", "naive", "factorized", "speed-up of the factorised path; goal >= 2"),
    ("sparse/dense", "factorized", "dense", "speed-up of the dense path over sparse (CRG)"),
    ("dense naive/fact", "dense_naive", "dense", "factorisation within the dense path"),
]


def machine_info(threads: int) -> dict:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_geometric": torch_geometric.__version__,
        "torch_threads": threads,
        "torch_interop_threads": torch.get_num_interop_threads(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        # Other processes on the machine distort the timings; the 1-minute load says how much.
        "load_average_start": _load_average(),
    }


def _load_average() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def markdown(rows: list[dict], info: dict, args: argparse.Namespace) -> str:
    lines = [
        "# EdgeConvE layer benchmark (CPU)",
        "",
        f"{info['cpu']}, {info['cpu_count']} CPUs; torch {info['torch']}, torch threads: "
        f"{info['torch_threads']}; PyG {info['torch_geometric']}; Python {info['python']}; "
        f"{info['date']}; {info.get('elapsed_s')} s. Command: "
        f"`{' '.join(['python experiments/bench_layers.py', *args.argv])}`.",
        "",
        *summary(rows),
        "",
        "Median milliseconds per call (variants interleaved round-robin); ratios are medians "
        "of per-round ratios. `fwd`: forward in inference mode; `fwd+bwd`: forward and "
        "backward of `out.sum()` with gradients into x and the weights.",
        "",
    ]
    for key, num, den, text in RATIOS:
        lines.append(f"- **{key}** = {num} / {den}: {text}")
    lines.append(
        "- **others**: share of the machine's CPU time that other processes used while the "
        "row was measured (rows above ~10% are distorted)"
    )
    lines += [""]
    variants = ["edgeconv", "naive", "factorized", "dense_naive", "dense"]
    header = (
        "| graph | E | width | h layers | pass | "
        + " | ".join(variants)
        + " | "
        + " | ".join(key for key, *_ in RATIOS)
        + " | rounds | others |"
    )
    lines += [header, _rule(header)]
    for row in rows:
        cells = [row["graph"], row["edges"], row["width"], row["layers"], row["pass"]]
        cells += [_cell(row["ms"].get(v)) for v in variants]
        cells += [_cell(row["ratios"].get(key)) for key, *_ in RATIOS]
        cells += [row["rounds"], _percent(row["foreign_cpu"])]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    lines += [
        "",
        "Ratios of the fastest rounds (other processes only add time, so under load these "
        "estimate the intrinsic ratios better than the medians; 1-minute load average "
        f"{info['load_average_start']} at the start, {info.get('load_average_end')} at the end):",
        "",
    ]
    header = "| graph | width | h layers | pass | " + " | ".join(k for k, *_ in RATIOS) + " |"
    lines += [header, _rule(header)]
    for row in rows:
        cells = [row["graph"], row["width"], row["layers"], row["pass"]]
        cells += [_cell(row["min_ratios"].get(key)) for key, *_ in RATIOS]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def _percent(share: float | None) -> str:
    return "" if share is None else f"{100 * share:.0f}%"


def _cell(value: float | None) -> str:
    return "" if value is None else f"{value:.2f}"


def summary(rows: list[dict]) -> list[str]:
    """The goals, counted over the rows (medians of per-round ratios)."""
    lines = [
        "Goals, counted over the rows below (medians of per-round ratios). The factorisation "
        "removes only the first layer's per-edge product; the rest of h (a second layer), the "
        "max aggregation and its backward (PyG's scatter) cost the same on both paths, and "
        "on small graphs a fixed per-call cost (~0.1 ms of Python and dispatch here) weighs "
        "in, so the speed-up is largest for a 1-layer h, wide features and many edges per "
        "node.",
        "",
    ]
    cost = [r["ratios"]["E/EC"] for r in rows]
    lines.append(
        f"- FactorizedEdgeConvE <= 1.1x EdgeConv: {sum(c <= 1.1 for c in cost)}/{len(cost)} "
        f"rows (ratio {min(cost):.2f}-{max(cost):.2f})"
    )
    for layers in sorted({r["layers"] for r in rows}):
        for pass_ in ("fwd", "fwd+bwd"):
            picked = [
                r
                for r in rows
                if r["layers"] == layers and r["pass"] == pass_ and r["graph"][:3] in ("MMG", "PRG")
            ]
            if not picked:
                continue
            speed = [r["ratios"]["naive/fact"] for r in picked]
            missed = [
                f"{r['graph']} w{r['width']}" for r in picked if r["ratios"]["naive/fact"] < 2
            ]
            lines.append(
                f"- factorised >= 2x naive on MMG/PRG, {layers}-layer h, {pass_}: "
                f"{sum(v >= 2 for v in speed)}/{len(speed)} rows "
                f"({min(speed):.2f}-{max(speed):.2f}x)"
                + (f"; below 2x: {', '.join(missed)}" if missed else "")
            )
    return lines


def _rule(header: str) -> str:
    return "|" + "---|" * (header.count("|") - 1)


# Main ########################################################################################


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (1 by default: see the module docstring)",
    )
    parser.add_argument("--widths", type=int, nargs="+", default=[128, 256, 512])
    parser.add_argument("--layers", type=int, nargs="+", default=[1, 2], help="h_theta depth")
    parser.add_argument("--rounds", type=int, default=9, help="most rounds per case")
    parser.add_argument("--target-ms", type=float, default=15.0, help="time per measurement")
    parser.add_argument("--budget-s", type=float, default=1.2, help="time per case and pass")
    parser.add_argument("--crg-queries", type=int, default=1800)
    parser.add_argument(
        "--graphs",
        nargs="+",
        default=["mmg4", "mmg10", "crg", "prg", "prg10"],
        choices=["mmg4", "mmg10", "crg", "prg", "prg10"],
        help="prg10: ten people's PRG graphs batched into one",
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: tiny sizes")
    parser.add_argument("--out", type=Path, default=RESULTS, help="folder for layers.json/.md")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    args.argv = [] if argv is None else list(argv)
    if args.quick:
        args.widths, args.layers, args.rounds = [64], [2], 3
        args.crg_queries, args.target_ms, args.budget_s = 50, 2.0, 0.1
    return args


def main(argv: list[str] | None = None) -> list[dict]:
    import sys

    args = parse_args(sys.argv[1:] if argv is None else argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    info = machine_info(torch.get_num_threads())
    builders = {
        "mmg4": lambda: mmg_graph(4),
        "mmg10": lambda: mmg_graph(10),
        "crg": lambda: crg_graph(args.crg_queries),
        "prg": prg_graph,
        "prg10": lambda: prg_graph(people=10),
    }
    graphs = [builders[name]() for name in args.graphs]
    rows = []
    started = time.perf_counter()
    for graph in graphs:
        for width in args.widths:
            inputs = make_inputs(graph, width)
            for layers in args.layers:
                variants = make_variants(graph, width, layers)
                max_diff = check_agreement(variants, inputs)
                for backward in (False, True):
                    calls = {k: make_call(f, inputs, backward) for k, f in variants.items()}
                    m = measure(calls, args.target_ms / 1e3, args.budget_s, args.rounds)
                    ratios, min_ratios = {}, {}
                    for key, num, den, _ in RATIOS:
                        if num in m.times and den in m.times:
                            ratios[key] = median_ratio(m, num, den)
                            min_ratios[key] = min_ratio(m, num, den)
                    row = {
                        "graph": graph.name,
                        "nodes": graph.num_nodes,
                        "edges": graph.edge_index.size(1),
                        "edge_dim": graph.edge_dim,
                        "width": width,
                        "layers": layers,
                        "pass": "fwd+bwd" if backward else "fwd",
                        "ms": {k: 1e3 * statistics.median(v) for k, v in m.times.items()},
                        "min_ms": {k: 1e3 * min(v) for k, v in m.times.items()},
                        "ratios": ratios,
                        "min_ratios": min_ratios,
                        "rounds": len(next(iter(m.times.values()))),
                        "repeat": m.repeat,
                        "max_abs_diff_between_paths": max_diff,
                        "foreign_cpu": m.foreign_cpu,
                    }
                    rows.append(row)
                    print(_progress(row), flush=True)
    info["elapsed_s"] = round(time.perf_counter() - started, 1)
    info["load_average_end"] = _load_average()
    text = markdown(rows, info, args)
    print()
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "layers.json").write_text(
        json.dumps({"machine": info, "args": _plain(vars(args)), "rows": rows}, indent=1) + "\n"
    )
    (args.out / "layers.md").write_text(text)
    return rows


def _progress(row: dict) -> str:
    times = " ".join(f"{k}={v:.2f}" for k, v in row["ms"].items())
    ratios = " ".join(f"{k}={v:.2f}" for k, v in row["ratios"].items())
    fastest = " ".join(f"{k}={v:.2f}" for k, v in row["min_ratios"].items())
    return (
        f"{row['graph']:>12} w={row['width']:<3} L={row['layers']} {row['pass']:>7}: "
        f"{times} ms | {ratios} | fastest rounds: {fastest} | others {_percent(row['foreign_cpu'])}"
    )


def _plain(values: dict) -> dict:
    return {k: str(v) if isinstance(v, Path) else v for k, v in values.items()}


if __name__ == "__main__":
    main()
