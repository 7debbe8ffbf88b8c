"""CRG compiled against eager: the realtime chains' CRG with ``compile: true`` and
with ``compile: false``, round-robin in one process.

Both pipelines are built from the same preset; each round times CRG alone (its input
stages run first, untimed) on the same synthetic Shelf-rig frames of ``--people`` people,
eager then compiled, and the ratio of the two medians is that round's figure (the machine's
speed drifts by up to 2x over minutes: only ratios measured side by side are compared). The
compilation happens in the warm-up; its wall time is reported too (inductor's on-disk cache
makes a second run's shorter). One torch thread.

    python experiments/crg_compile_ab.py            # writes experiments/results/crg_compile.md
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

RESULTS = Path(__file__).resolve().parent / "results"
CONF = Path(__file__).resolve().parents[1] / "conf"


def _pipelines(preset: str, frames):
    from hydra import compose, initialize_config_dir

    from mvgnn.bench.chain import _Stages
    from mvgnn.data.synthetic import validation_scenes
    from mvgnn.pipeline import build_pipeline, pipeline_settings

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        settings = pipeline_settings(compose("bench", overrides=[f"pipeline={preset}"]))
    first = frames[0]

    def validation():
        return validation_scenes(
            first.cameras, first.space_center, first.space_size, view_names=first.view_names
        )

    return {
        name: _Stages(build_pipeline({**settings, "compile": flag}, validation_frames=validation))
        for name, flag in (("eager", False), ("compiled", True))
    }


def _crg(stages, frame) -> tuple[float, dict]:
    """CRG's milliseconds on ``frame`` (its inputs computed first) and the stages' state."""
    steps, state = stages.run(frame)
    for name in ("evidence", "mmg", "cluster_triangulate"):
        steps[name]()
    start = time.perf_counter()
    steps["crg"]()
    return 1e3 * (time.perf_counter() - start), state


def measure(preset: str, people: int, scenes: int, rounds: int, seed: int) -> dict:
    from mvgnn.bench import scenes_with
    from mvgnn.data.readers import read_rig_or_shipped

    frames = scenes_with(read_rig_or_shipped("shelf"), people, scenes, seed)
    pipelines = _pipelines(preset, frames)
    with torch.inference_mode():
        start = time.perf_counter()
        for frame in frames:  # warm-up: the compilation
            for stages in pipelines.values():
                _crg(stages, frame)
        warmup_s = time.perf_counter() - start
        gap = 0.0
        for frame in frames:
            eager, compiled = (_crg(s, frame)[1]["centres"] for s in pipelines.values())
            if eager.shape != compiled.shape:
                raise RuntimeError(f"{preset}: compiled CRG found {len(compiled)} centres, "
                                   f"eager {len(eager)}")  # fmt: skip
            gap = max(gap, float((eager - compiled).abs().max()) if len(eager) else 0.0)
        medians = {name: [] for name in pipelines}
        queries = []
        for _ in range(rounds):
            for name, stages in pipelines.items():
                times = []
                for _ in range(3):
                    for frame in frames:
                        ms, state = _crg(stages, frame)
                        times.append(ms)
                        queries.append(state["queries"])
                medians[name].append(statistics.median(times))
    ratios = [c / e for e, c in zip(medians["eager"], medians["compiled"], strict=True)]
    return {
        "preset": preset, "people": people, "queries": statistics.mean(queries),
        "eager_ms": statistics.median(medians["eager"]),
        "compiled_ms": statistics.median(medians["compiled"]),
        "ratio": statistics.median(ratios), "ratio_range": (min(ratios), max(ratios)),
        "centre_gap_mm": gap, "warmup_s": warmup_s,
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--presets", nargs="+", default=["realtime", "realtime_seeded"])
    parser.add_argument("--people", type=int, default=4)
    parser.add_argument("--scenes", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--seed", type=int, default=4)
    parser.add_argument("--out", type=Path, default=RESULTS / "crg_compile.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    from mvgnn.bench import machine

    rows = [measure(p, args.people, args.scenes, args.rounds, args.seed) for p in args.presets]
    lines = [
        "# CRG compiled against eager (`compile: true` / `false`), round-robin in one process",
        "",
        f"Machine: {machine()}; torch {torch.__version__}, one thread. "
        f"`python experiments/crg_compile_ab.py`: CRG alone on {args.scenes} synthetic "
        f"Shelf-rig scenes of {args.people} people, {args.rounds} rounds of 3 passes, eager "
        "then compiled in each; the ratio is the median of the rounds' ratios of medians. "
        "Warm-up: the first passes of both pipelines, the compilation included.",
        "",
        "| preset | CRG queries | eager ms | compiled ms | compiled / eager (range) | "
        "largest centre difference (mm) | warm-up (s) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        low, high = r["ratio_range"]
        lines.append(
            f"| `{r['preset']}` | {r['queries']:.0f} | {r['eager_ms']:.2f} | "
            f"{r['compiled_ms']:.2f} | {r['ratio']:.3f} ({low:.3f}-{high:.3f}) | "
            f"{r['centre_gap_mm']:.1e} | {r['warmup_s']:.1f} |"
        )
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
