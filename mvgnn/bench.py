"""``mvgnn-bench``: per-stage batch-1 latency of the chain (``conf/bench.yaml``).

For each number of people (synthetic scenes through the configured rig, ``scenes`` layouts
each), every stage of the configured chain is run on its own under ``torch.inference_mode``
and timed: the evidence features (the analytic heatmaps of the frame, built once and read by
MMG, CRG, PRG and the volumetric detector, as in the pipeline), MMG (matching graph + edge
scores), clustering + triangulation, the CRG search, the initial poses, PRG, and the
whole chain end to end (``total``). Stages are interleaved round-robin (each repeat runs every
stage of every scene once) so that the machine's drift hits them alike; figures are medians.
The VoxelPose-style volumetric person detector runs on the same frames in the same loop.

Also measured: CRG queries per frame, the process's peak resident memory, each stage's FLOPs
(``torch.utils.flop_counter``, matmuls and convolutions) against the machine's measured
``torch.mm`` rate, and the scaling of CRG and of the volumetric detector with the size of the
capture space (the same people, a larger box; the detector at a fixed voxel size).

``bench(cfg)`` is a plain function; ``main`` the ``@hydra.main`` console script. The output
``bench.json`` follows the schema of issue 8: ``{"machine", "threads", "stages": {stage:
{people: median_ms}}, "total_graph_ms": {people: ms}, "crg_queries": {people: n},
"volumetric_ms": {people: ms}, ...}``.
"""

from __future__ import annotations

import json
import logging
import platform
import time
from pathlib import Path

from omegaconf import DictConfig

log = logging.getLogger(__name__)

#: The stages timed, in chain order.
STAGES = ("evidence", "mmg", "cluster_triangulate", "crg", "initial_pose", "prg", "total")
#: The graph stages whose sum is the paper's "graph" time (MMG + CRG + PRG and what joins them).
GRAPH_STAGES = ("evidence", "mmg", "cluster_triangulate", "crg", "prg")


def machine() -> str:
    """The CPU model (from /proc/cpuinfo where there is one) and the platform."""
    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            name = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    import os

    return f"{name}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}"


def matmul_gflops(size: int, repeats: int = 5, device="cpu") -> float:
    """The machine's fp32 matmul rate: median GFLOP/s of ``torch.mm`` on two fresh
    ``size x size`` matrices on ``device`` (reused buffers, so page faults do not count)."""
    import statistics

    import torch

    a, b = torch.randn(size, size, device=device), torch.randn(size, size, device=device)
    out = torch.empty(size, size, device=device)
    torch.mm(a, b, out=out)
    rates = []
    for _ in range(repeats):
        ms = _timed(lambda: torch.mm(a, b, out=out), device)
        rates.append(2 * size**3 / (ms / 1e3) / 1e9)
    return statistics.median(rates)


def peak_rss_mb() -> float:
    """The process's peak resident set size so far (MB)."""
    import resource
    import sys

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024**2 if sys.platform == "darwin" else peak / 1024


def scenes_with(rig, people: int, count: int, seed: int, space=None):
    """``count`` synthetic frames of exactly ``people`` people through ``rig`` (a Rig)."""
    from mvgnn.data.synthetic import SceneSampler, SyntheticFrames, capture_space_from_cameras

    center, size = capture_space_from_cameras(rig.cameras) if space is None else space
    sampler = SceneSampler(
        rig.cameras, space_center=center, space_size=size, min_people=people,
        max_people=people, near_probability=0.0, tries_per_person=256,
    )  # fmt: skip
    frames = SyntheticFrames(sampler, num_scenes=count, seed=seed, advance_epochs=False,
                             view_names=list(rig.names))  # fmt: skip
    return list(frames)


class _Stages:
    """The chain's stages as separately callable steps on one frame."""

    def __init__(self, pipeline):
        self.pipeline = pipeline

    def run(self, frame) -> dict:
        """Every stage once, in order: ``{stage: callable}`` closures bound to this frame's
        intermediate results, run by the caller (so each can be timed on its own)."""
        from mvgnn.models.association import cluster_candidates, triangulate_clusters
        from mvgnn.models.descriptors import frame_features

        p, state = self.pipeline, {}

        def evidence():  # built once a frame and read by MMG, CRG and PRG, as in the pipeline
            state["source"] = frame_features(frame)

        def mmg():
            state["graph"] = graph = p.matcher.build_graph(frame, source=state["source"])
            state["pairs"] = p.matcher.pair_scores(graph)

        def cluster_triangulate():
            graph, (pairs, scores) = state["graph"], state["pairs"]
            labels = cluster_candidates(
                pairs, scores, graph.view_index, p.matcher.hparams.threshold
            )
            state["proposals"] = triangulate_clusters(
                graph.pixel, graph.view_index, labels, frame.cameras,
                pair_scores=(pairs, scores), weights=graph.score,
            )  # fmt: skip
            state["centres"] = state["proposals"].centres.to(frame.cameras.dtype).reshape(-1, 3)

        def crg():
            if p.refiner is not None:
                refined = p.refiner.refine(frame, state["proposals"], source=state["source"])
                state["centres"] = refined.centres.to(frame.cameras.dtype).reshape(-1, 3)
                state["queries"] = int(refined.queries)

        def initial_pose():
            state["initial"] = p.estimator(frame, state["centres"])

        def prg():
            if p.prg is not None:
                p.prg.refine(
                    frame, state["centres"], state["initial"], drop_unsure=False,
                    source=state["source"],
                )  # fmt: skip

        steps = {
            "evidence": evidence,
            "mmg": mmg,
            "cluster_triangulate": cluster_triangulate,
            "crg": crg,
            "initial_pose": initial_pose,
            "prg": prg,
            "total": lambda: p(frame),
        }
        return steps, state


def _timed(fn, device=None) -> float:
    """Milliseconds of ``fn()``; on a GPU after its queued kernels have finished."""
    import torch

    sync = device is not None and torch.device(device).type == "cuda"
    if sync:
        torch.cuda.synchronize(device)
    start = time.perf_counter()
    fn()
    if sync:
        torch.cuda.synchronize(device)
    return 1e3 * (time.perf_counter() - start)


def device_name(device) -> str:
    """``cpu``, or the GPU's name (``cuda:0, NVIDIA H100 80GB HBM3``)."""
    import torch

    device = torch.device(device)
    if device.type != "cuda":
        return device.type
    return f"{device}, {torch.cuda.get_device_name(device)}"


def _flops(fn) -> int:
    """The FLOPs of ``fn()``, counted eagerly: code compiled by ``torch.compile``
    (``compile=true``) run under the counter stayed as slow as eager code afterwards."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    with torch.compiler.set_stance("force_eager"), FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def bench(cfg: DictConfig) -> dict:
    """Run the benchmark of the module docstring; write ``bench.json`` and ``bench.md``
    (and ``scaling.png``) into ``cfg.paths.output_dir``; return the report."""
    import statistics

    import torch

    from mvgnn.pipeline import build_pipeline, pipeline_device, pipeline_settings

    people = [int(n) for n in cfg.people]
    if not people or min(people) < 1 or int(cfg.scenes) < 1 or int(cfg.repeats) < 1:
        raise ValueError(
            f"people, scenes, repeats: {list(cfg.people)}, {cfg.scenes}, {cfg.repeats}; "
            "expected people >= 1 each, scenes >= 1, repeats >= 1"
        )
    detector_value = cfg.get("volumetric_detector")
    if detector_value not in (None, "untrained"):  # refused now, not after the chain's build
        from mvgnn.checkpoints import checkpoint_file

        checkpoint_file(
            detector_value, "volumetric_detector", shipped_default="volumetric_detector"
        )
    if cfg.get("torch_threads") is not None:
        torch.set_num_threads(int(cfg.torch_threads))
    torch.manual_seed(int(cfg.seed))
    from mvgnn.data.datamodules import checked_rig
    from mvgnn.data.readers import read_rig_or_shipped

    size = cfg.get("rig_image_size")
    rig = read_rig_or_shipped(str(cfg.rig), image_size=None if size is None else tuple(size))
    rig = checked_rig(rig, str(cfg.rig))  # in mm, the cameras' problems warned
    frames = {n: scenes_with(rig, n, int(cfg.scenes), int(cfg.seed) + n) for n in people}
    first = frames[people[0]][0]
    from mvgnn.pipeline import ValidationScenes

    pipeline = build_pipeline(
        pipeline_settings(cfg), validation_frames=ValidationScenes.of_rig(first)
    )
    device = pipeline_device(cfg.get("device"))
    detector = _detector(detector_value)
    _check_space_sizes(cfg, rig, detector)  # refused now, not after the timed runs
    if detector is not None:
        detector.to(device)
    stages = _Stages(pipeline)
    samples = {(s, n): [] for s in (*STAGES, "volumetric") for n in people}
    queries, found = {n: [] for n in people}, {n: [] for n in people}
    flops = {(s, n): [] for s in (*STAGES, "volumetric") for n in people}
    with torch.inference_mode():
        for repeat in range(int(cfg.warmup) + int(cfg.repeats)):
            for n in people:  # round robin: every count and stage in every repeat
                for frame in frames[n]:
                    steps, state = stages.run(frame)
                    for stage, step in steps.items():
                        ms = _timed(step, device)
                        if repeat >= int(cfg.warmup):
                            samples[stage, n].append(ms)
                        if repeat == 0 and cfg.flops:
                            flops[stage, n].append(_flops(step))
                    timed = repeat - int(cfg.warmup)
                    if detector is not None and timed < int(cfg.volumetric_repeats):
                        # Seconds a frame here: fewer repeats (its spread is small).
                        # The frame's evidence as the chain's stages read it (built above).
                        ms = _timed(
                            lambda f=frame, s=state["source"]: detector.detect(f, source=s), device
                        )
                        if timed >= 0:
                            samples["volumetric", n].append(ms)
                        if repeat == 0 and cfg.flops:
                            flops["volumetric", n].append(
                                _flops(
                                    lambda f=frame, s=state["source"]: detector.detect(f, source=s)
                                )
                            )
                    if repeat == 0:
                        queries[n].append(state.get("queries", 0))
                        found[n].append(len(state["centres"]))
    median = {k: statistics.median(v) for k, v in samples.items() if v}
    rate = matmul_gflops(int(cfg.matmul_size), device=device)
    report = {
        "machine": machine(),
        "threads": torch.get_num_threads(),
        "device": device_name(device),
        "torch": torch.__version__,
        "pipeline": {k: v for k, v in pipeline_settings(cfg).items() if v is not None},
        "views": len(rig),
        "repeats": int(cfg.repeats),
        "scenes_per_count": int(cfg.scenes),
        "stages": {s: {str(n): median[s, n] for n in people} for s in STAGES},
        "total_graph_ms": {str(n): sum(median[s, n] for s in GRAPH_STAGES) for n in people},
        "crg_queries": {str(n): statistics.mean(queries[n]) for n in people},
        "people_found": {str(n): statistics.mean(found[n]) for n in people},
        "volumetric_ms": {str(n): median["volumetric", n] for n in people}
        if detector is not None else {},
        "matmul_gflops": rate,
        "peak_rss_mb": peak_rss_mb(),
    }  # fmt: skip
    report["paper_comparison"] = paper_comparison(report)
    if cfg.flops:
        report["gflop"] = {
            s: {str(n): statistics.mean(flops[s, n]) / 1e9 for n in people if flops[s, n]}
            for s in (*STAGES, "volumetric")
        }
        report["machine_fraction"] = {
            s: {
                n: (report["gflop"][s][n] / (median[s, int(n)] / 1e3)) / rate
                for n in report["gflop"][s]
                if median.get((s, int(n)), 0) > 0
            }
            for s in report["gflop"]
        }
    if detector is not None:
        report["volumetric_voxels"] = int(detector.num_voxels(first))
    if cfg.get("space_sizes"):
        report["space_scaling"] = _space_scaling(cfg, rig, detector, stages, device)
    if int(cfg.get("accuracy_scenes") or 0) > 0:
        report["centre_accuracy"] = _accuracy(cfg, rig, pipeline, detector)
    if cfg.get("real_accuracy"):
        report["centre_accuracy_shelf"] = _real_accuracy(cfg, pipeline, detector)
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(report, indent=2) + "\n")
    (out / "bench.md").write_text(to_markdown(report))
    _plot_scaling(report, out / "scaling.png")
    log.info("\n%s", to_markdown(report))
    return report


def _detector(value):
    """The volumetric person detector to time: ``shipped`` (the packaged trained one),
    ``untrained`` (the default config's network: the same cost, no accuracy) or a path."""
    if value is None:
        return None
    from mvgnn.checkpoints import load_module
    from mvgnn.models.volumetric_detector import VolumetricPersonDetector

    if value == "untrained":
        return VolumetricPersonDetector().eval()
    return load_module(
        value, VolumetricPersonDetector, "volumetric_detector",
        shipped_default="volumetric_detector",
    ).eval()  # fmt: skip


def _check_space_sizes(cfg, rig, detector) -> None:
    """``space_sizes`` and ``voxel_mm`` in range, and every volumetric grid the space scaling
    will run (those within ``volumetric_max_voxels``) within the memory budget
    (:func:`~mvgnn.models.volumetric_detector.check_grid_budget`): a ``ValueError`` naming
    the key and the number."""
    import math

    sides = list(cfg.get("space_sizes") or [])
    if not sides:
        return
    bad = [v for v in sides if not (math.isfinite(float(v)) and float(v) > 0)]
    if bad:
        raise ValueError(f"space_sizes: {bad} in {sides}, expected positive lengths (mm)")
    voxel = float(cfg.voxel_mm)
    if not (math.isfinite(voxel) and voxel > 0):
        raise ValueError(f"voxel_mm: {cfg.voxel_mm}, expected a positive length (mm)")
    if detector is None:
        return
    from mvgnn.data.synthetic import capture_space_from_cameras
    from mvgnn.models.volumetric_detector import check_grid_budget, grid_bins

    height = float(capture_space_from_cameras(rig.cameras)[1][2])
    limit = int(cfg.volumetric_max_voxels)
    for side in sides:
        bins = grid_bins([float(side), float(side), height], voxel, detector.net.pooling_factor)
        if math.prod(bins) <= limit:  # larger ones are skipped (and reported so)
            check_grid_budget(
                bins, len(rig), f"space_sizes: {float(side):g} mm at voxel_mm {voxel:g} mm",
                f"lower volumetric_max_voxels ({limit}), raise voxel_mm or drop that size",
            )  # fmt: skip


def _space_scaling(cfg, rig, detector, stages, device) -> dict:
    """CRG and the volumetric detector against the size of the capture space: the same
    ``space_people`` people (placed in the rig's own box), the box enlarged about its centre;
    the detector keeps a fixed voxel size (``voxel_mm``), so its grid grows with the box."""
    import statistics
    from dataclasses import replace

    import torch

    from mvgnn.data.synthetic import capture_space_from_cameras

    base = scenes_with(rig, int(cfg.space_people), int(cfg.scenes), int(cfg.seed))
    center, size = capture_space_from_cameras(rig.cameras)
    rows = {}
    sized = None
    if detector is not None:
        from mvgnn.models.volumetric_detector import VolumetricPersonDetector

        # VoxelPose's grid: 80 x 80 x 20 voxels over an 8 x 8 x 2 m space, 100 mm each.
        sized = VolumetricPersonDetector(**{**detector.hparams, "voxel_mm": float(cfg.voxel_mm)})
        sized.load_state_dict(detector.state_dict())
        sized.eval().to(device)
    for side in cfg.space_sizes:
        box = torch.tensor([float(side), float(side), float(size[2])], dtype=size.dtype)
        frames = [replace(f, space_center=center.clone(), space_size=box) for f in base]
        crg, vol = [], []
        voxels = None if sized is None else int(sized.num_voxels(frames[0]))
        with torch.inference_mode():
            for repeat in range(int(cfg.warmup) + max(1, int(cfg.repeats) // 2)):
                for frame in frames:
                    steps, _ = stages.run(frame)
                    for stage in ("evidence", "mmg", "cluster_triangulate"):
                        steps[stage]()
                    ms = _timed(steps["crg"], device)
                    if repeat >= int(cfg.warmup):
                        crg.append(ms)
                timed = repeat - int(cfg.warmup)
                big = voxels is None or voxels > int(cfg.volumetric_max_voxels)
                if not big and timed < int(cfg.volumetric_repeats):
                    ms = _timed(lambda f=frames[0]: sized.detect(f), device)
                    if timed >= 0:
                        vol.append(ms)
        rows[str(int(side))] = {
            "crg_ms": statistics.median(crg),
            "volumetric_ms": statistics.median(vol) if vol else None,
            "volumetric_voxels": voxels,
        }
    return rows


def _row(label: str, cells) -> str:
    return f"| {label} | " + " | ".join(cells) + " |"


def _accuracy(cfg, rig, pipeline, detector) -> dict:
    """Centre AP (%) and MPJPE (mm) of the chain's localisation (e.g. MMG + CRG) and of the
    volumetric detector on ``accuracy_scenes`` synthetic test scenes of the rig (1-5 people,
    the test seed 2); the detector only if it is a trained checkpoint."""
    frames = validation_scenes_of(rig, int(cfg.accuracy_scenes), seed=2)
    return _centre_accuracy(cfg, frames, pipeline, detector)


def _real_accuracy(cfg, pipeline, detector) -> dict:
    """The same on the 301 real Shelf test frames (OpenPose detections, ground truth; the
    first ``real_frames`` of them if set), when ``real_accuracy`` is set and the data is
    there; ``{"skipped": reason}`` otherwise."""
    from mvgnn.data.datamodules import ShelfDataModule

    count = cfg.get("real_frames")
    try:
        data = ShelfDataModule(frames=None if count is None else list(range(int(count))))
        data.setup("test")
    except FileNotFoundError as err:
        log.warning("real_accuracy: skipped, %s", err)
        return {"skipped": str(err)}
    return _centre_accuracy(cfg, list(data.test_dataloader().dataset), pipeline, detector)


def _centre_accuracy(cfg, frames, pipeline, detector) -> dict:
    import torch

    from mvgnn.evaluation import ground_truth_centres
    from mvgnn.metrics import centre_ap

    found = {"chain": ([], [])}
    if detector is not None and cfg.volumetric_detector != "untrained":
        found["volumetric"] = ([], [])
    truth = [ground_truth_centres(f).double().numpy() for f in frames]
    with torch.inference_mode():
        for frame in frames:
            centres, scores, _ = pipeline.centres(frame)
            found["chain"][0].append(centres.double().numpy().reshape(-1, 3))
            found["chain"][1].append(scores.double().numpy().reshape(-1))
            if "volumetric" in found:
                centres, scores = detector.detect(frame)
                found["volumetric"][0].append(centres.double().numpy().reshape(-1, 3))
                found["volumetric"][1].append(scores.double().numpy().reshape(-1))
    keys = ("AP@100", "AP@150", "mAP", "mAR", "MPJPE")
    out = {}
    for name, (centres, scores) in found.items():
        result = centre_ap(centres, scores, truth).as_dict()
        out[name] = {k: result[k] for k in keys} | {"frames": len(frames)}
    return out


def validation_scenes_of(rig, count: int, seed: int):
    """``count`` synthetic scenes of 1-5 people through ``rig`` (the data configs' sampler)."""
    from mvgnn.data.synthetic import capture_space_from_cameras, validation_scenes

    center, size = capture_space_from_cameras(rig.cameras)
    return validation_scenes(rig.cameras, center, size, num_scenes=count, seed=seed,
                             view_names=list(rig.names))  # fmt: skip


#: The paper's batch-1 times on a Titan X (ms; its table "Memory and runtime analysis"): MMG,
#: CRG, PRG per person, and VoxelPose's cuboid proposal network (its pose network: 52 ms per
#: person).
PAPER_MS = {"mmg": 2.4, "crg": 5.6, "prg_per_person": 6.8, "volumetric": 26.0}


def paper_comparison(report: dict, people: str | None = None) -> list[dict]:
    """The measured stages beside the paper's Titan X figures (:data:`PAPER_MS`) at one
    people count (default: 4 if measured, else the largest): per stage the paper's ms, ours
    and the ratio ours / paper. PRG is per person found (the paper's figure is per person)."""
    counts = list(report["stages"]["total"])
    if people is None:
        people = "4" if "4" in counts else counts[-1]
    found = report.get("people_found", {}).get(people) or 0.0
    ours = {
        "mmg": report["stages"]["mmg"][people],
        "crg": report["stages"]["crg"][people],
        "prg_per_person": report["stages"]["prg"][people] / found if found > 0 else None,
        "volumetric": (report.get("volumetric_ms") or {}).get(people),
    }
    return [
        {"stage": stage, "people": people, "paper_ms": paper, "ms": ours[stage],
         "ratio": None if ours[stage] is None else ours[stage] / paper}
        for stage, paper in PAPER_MS.items()
    ]  # fmt: skip


def to_markdown(report: dict) -> str:
    """The report's tables as markdown."""
    people = list(report["stages"]["total"])

    def per_count(label, row, fmt="{:.1f}"):
        return _row(label, [fmt.format(row[n]) if n in row else "" for n in people])

    lines = [
        f"Machine: {report['machine']}; device {report.get('device', 'cpu')}; "
        f"{report['threads']} torch thread(s); torch "
        f"{report['torch']}; {report['views']} views; medians of {report['repeats']} runs x "
        f"{report['scenes_per_count']} scenes per count; matmul rate "
        f"{report['matmul_gflops']:.0f} GFLOP/s; peak RSS {report['peak_rss_mb']:.0f} MB.",
        "",
        _row("stage (ms)", [f"{n} people" for n in people]),
        "| --- |" + " ---: |" * len(people),
        *(per_count(stage, row) for stage, row in report["stages"].items()),
        per_count("graph stages (sum)", report["total_graph_ms"]),
    ]
    if report.get("volumetric_ms"):
        lines.append(per_count("volumetric detector", report["volumetric_ms"]))
    lines.append(per_count("CRG queries / frame", report["crg_queries"], "{:.0f}"))
    lines.append(per_count("people found", report["people_found"]))
    if "machine_fraction" in report:
        lines += ["", "Share of the machine's matmul rate reached (FLOPs / time / rate):", "",
                  _row("stage", [f"{n} people" for n in people]),
                  "| --- |" + " ---: |" * len(people)]  # fmt: skip
        for stage, row in report["machine_fraction"].items():
            if row:
                lines.append(per_count(stage, {n: 100 * v for n, v in row.items()}, "{:.1f} %"))
    rows = paper_comparison(report)
    lines += ["", f"Beside the paper's Titan X figures, {rows[0]['people']} people (PRG per "
              "person found):", "", "| stage | paper (ms) | here (ms) | here / paper |",
              "| --- | ---: | ---: | ---: |"]  # fmt: skip
    for row in rows:
        if row["ms"] is not None:
            lines.append(f"| {row['stage']} | {row['paper_ms']:.1f} | {row['ms']:.1f} | "
                         f"{row['ratio']:.2f} |")  # fmt: skip
    for key, where in (("centre_accuracy", "synthetic test scenes"),
                       ("centre_accuracy_shelf", "real Shelf test frames")):  # fmt: skip
        table = report.get(key)
        if not table:
            continue
        if "skipped" in table:
            lines += ["", f"Centres on the {where}: skipped ({table['skipped']})."]
            continue
        lines += ["", f"| centres, {where} | AP@100 | AP@150 | mAP | mAR | MPJPE (mm) | frames |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]  # fmt: skip
        for name, row in table.items():
            lines.append(_row(name, [f"{row[k]:.1f}" for k in ("AP@100", "AP@150", "mAP",
                                                                "mAR", "MPJPE")]
                              + [str(row["frames"])]))  # fmt: skip
    if report.get("space_scaling"):
        lines += ["", "| space (mm on a side) | CRG ms | volumetric ms | voxels |",
                  "| ---: | ---: | ---: | ---: |"]  # fmt: skip
        for side, row in report["space_scaling"].items():
            vol = "skipped" if row["volumetric_ms"] is None else f"{row['volumetric_ms']:.1f}"
            lines.append(f"| {side} | {row['crg_ms']:.1f} | {vol} | {row['volumetric_voxels']} |")
    return "\n".join(lines) + "\n"


def _plot_scaling(report: dict, path: Path) -> None:
    """Cost against people and against the space size (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 4))
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(1, 2, 1)
    people = [int(n) for n in report["stages"]["total"]]
    for stage in ("mmg", "crg", "prg", "total"):
        ax.plot(people, list(report["stages"][stage].values()), marker="o", label=stage)
    if report.get("volumetric_ms"):
        ax.plot(people, list(report["volumetric_ms"].values()), marker="s", label="volumetric")
    ax.set(xlabel="people", ylabel="ms per frame", yscale="log", title="cost against people")
    ax.legend()
    scaling = report.get("space_scaling") or {}
    ax = figure.add_subplot(1, 2, 2)
    if scaling:
        sides = [int(s) / 1000 for s in scaling]
        ax.plot(sides, [r["crg_ms"] for r in scaling.values()], marker="o", label="CRG")
        vol = [(s, r["volumetric_ms"]) for s, r in zip(sides, scaling.values(), strict=True)
               if r["volumetric_ms"] is not None]  # fmt: skip
        if vol:
            ax.plot(*zip(*vol, strict=True), marker="s", label="volumetric")
        ax.legend()
    title = f"cost against space size ({report.get('views')} views)"
    ax.set(xlabel="capture space (m on a side)", ylabel="ms per frame", xscale="log",
           yscale="log", title=title)  # fmt: skip
    figure.tight_layout()
    figure.savefig(path, dpi=100)


def main() -> None:
    from mvgnn.cli import run_app

    run_app("bench", bench)


if __name__ == "__main__":
    main()
