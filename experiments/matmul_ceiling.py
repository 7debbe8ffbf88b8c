"""The matmul ceiling of the graph stages: how much of the machine's matmul rate
the CRG and PRG stages could reach if they were nothing but their own matrix products.

``mvgnn-bench`` reports each stage's share of the machine's measured ``torch.mm`` rate
(FLOPs / time / rate). This script explains that share: it records every matrix product a
stage runs on a 4-person frame of the Shelf rig (operator, shapes, dtype; through a
``TorchDispatchMode``), then replays each one alone on fresh operands of the same shapes and
dtype, and sums them. ``ceiling`` = the products' FLOPs / their replay time / the rate: the
stage's share if everything else in it cost nothing. Everything is timed round-robin in one
process (medians of the rounds), one torch thread.

    python experiments/matmul_ceiling.py            # writes experiments/results/matmul_ceiling.md
"""

from __future__ import annotations

import argparse
import statistics
from collections import Counter
from pathlib import Path

import torch
from torch.utils._python_dispatch import TorchDispatchMode

RESULTS = Path(__file__).resolve().parent / "results"
# Under inference_mode nn.Linear reaches the dispatcher as one ``linear`` (not t + addmm).
_MATMULS = {"mm", "addmm", "bmm", "baddbmm", "linear", "matmul"}


class _RecordMatmuls(TorchDispatchMode):
    """Records ``(op, shapes, dtype)`` of every matrix product dispatched inside it."""

    def __init__(self):
        super().__init__()
        self.calls: list[tuple[str, tuple, torch.dtype]] = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func.overloadpacket.__name__
        if name in _MATMULS:
            tensors = [a for a in args if isinstance(a, torch.Tensor)]
            self.calls.append((name, tuple(tuple(t.shape) for t in tensors), tensors[-1].dtype))
        return func(*args, **(kwargs or {}))


def _flops(name: str, shapes: tuple) -> int:
    if name == "linear":  # input [..., in], weight [out, in] (, bias [out])
        rows = 1
        for n in shapes[0][:-1]:
            rows *= n
        return 2 * rows * shapes[1][1] * shapes[1][0]
    if name == "matmul":
        return (
            int(torch.zeros(shapes[0]).matmul(torch.zeros(shapes[1])).numel()) * 2 * shapes[0][-1]
        )
    a, b = shapes[-2], shapes[-1]
    if name in ("bmm", "baddbmm"):
        return 2 * a[0] * a[1] * a[2] * b[2]
    return 2 * a[0] * a[1] * b[1]


def _replay(name: str, shapes: tuple, dtype: torch.dtype):
    operands = [torch.randn(s, dtype=dtype) for s in shapes]
    op = torch.nn.functional.linear if name == "linear" else getattr(torch, name)
    return lambda: op(*operands)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--scenes", type=int, default=3)
    parser.add_argument("--out", type=Path, default=RESULTS / "matmul_ceiling.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    from hydra import compose, initialize_config_module

    from mvgnn.bench import machine, matmul_gflops, scenes_with
    from mvgnn.bench.chain import _Stages
    from mvgnn.bench.timing import _timed
    from mvgnn.data.readers import read_rig_or_shipped
    from mvgnn.pipeline import build_pipeline, pipeline_settings

    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose(config_name="bench")  # pipeline=realtime, as the bench's default
    rig = read_rig_or_shipped("shelf")
    frames = scenes_with(rig, 4, args.scenes, 4)
    pipeline = build_pipeline({**pipeline_settings(cfg), "threshold": 0.4})
    stages = _Stages(pipeline)
    names = ("crg", "prg")
    with torch.inference_mode():
        prepared = []
        for frame in frames:
            steps, _ = stages.run(frame)
            for stage in ("evidence", "mmg", "cluster_triangulate", "crg", "initial_pose"):
                steps[stage]()
            prepared.append(steps)
        calls = {s: [] for s in names}
        for steps in prepared:
            for stage in names:
                with _RecordMatmuls() as recorder:
                    steps[stage]()
                calls[stage].append(recorder.calls)
        replays = {s: [[_replay(*c) for c in frame] for frame in calls[s]] for s in names}
        stage_ms = {s: [] for s in names}
        matmul_ms = {s: [] for s in names}
        for _ in range(2 + args.rounds):  # round robin: the stage, then its products alone
            for stage in names:
                stage_ms[stage].append(sum(_timed(steps[stage]) for steps in prepared))
                matmul_ms[stage].append(sum(_timed(fn) for frame in replays[stage] for fn in frame))
    rate = matmul_gflops(2048) * 1e9
    lines = [
        "# The matmul ceiling of CRG and PRG",
        "",
        f"`python experiments/matmul_ceiling.py`; {machine()}; one torch thread; torch "
        f"{torch.__version__}; `pipeline=realtime`, 4 people, {len(frames)} Shelf-rig scenes; "
        f"medians of {args.rounds} rounds; matmul rate (2048 x 2048 fp32 `torch.mm`) "
        f"{rate / 1e9:.0f} GFLOP/s.",
        "",
        "Per frame. *share* = the stage's matmul FLOPs / its time / the rate (what `mvgnn-bench`"
        " reports); *ceiling* = the same FLOPs / the time of its matrix products replayed alone"
        " / the rate: the share the stage would reach if nothing but its products cost time.",
        "",
        "| stage | products | MFLOP | stage ms | products alone ms | share | ceiling |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    shapes_lines = []
    for stage in names:
        count = sum(len(f) for f in calls[stage]) / len(frames)
        flop = sum(_flops(n, s) for f in calls[stage] for n, s, _ in f) / len(frames)
        per_frame_ms = statistics.median(stage_ms[stage]) / len(frames)
        alone_ms = statistics.median(matmul_ms[stage]) / len(frames)
        share = flop / (per_frame_ms / 1e3) / rate
        ceiling = flop / (alone_ms / 1e3) / rate
        lines.append(
            f"| {stage} | {count:.0f} | {flop / 1e6:.1f} | {per_frame_ms:.2f} | {alone_ms:.2f} | "
            f"{100 * share:.1f} % | {100 * ceiling:.1f} % |"
        )
        common = Counter(
            (n, s, str(d).removeprefix("torch.")) for f in calls[stage] for n, s, d in f
        )
        shapes_lines += ["", f"{stage}: its most frequent products (per {len(frames)} frames)", ""]
        shapes_lines += [f"- {n} {' x '.join(map(str, s))} {d}: {k}" for (n, s, d), k in
                         common.most_common(6)]  # fmt: skip
    text = "\n".join(lines + shapes_lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
