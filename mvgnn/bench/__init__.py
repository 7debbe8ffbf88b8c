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
``bench.json`` has the schema ``{"machine", "threads", "stages": {stage:
{people: median_ms}}, "total_graph_ms": {people: ms}, "crg_queries": {people: n},
"volumetric_ms": {people: ms}, ...}``.

This package: the app (``bench(cfg)``, its checks of the config, the space scaling and the
centre accuracy runs, ``main``); :mod:`~mvgnn.bench.timing` times calls and measures the
machine; :mod:`~mvgnn.bench.chain` makes the scenes and the chain's separately timed stages;
:mod:`~mvgnn.bench.summary` turns a report into tables and a figure.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from omegaconf import DictConfig

from mvgnn.bench.chain import GRAPH_STAGES, STAGES, _Stages, scenes_with, validation_scenes_of
from mvgnn.bench.summary import PAPER_MS, _plot_scaling, paper_comparison, to_markdown
from mvgnn.bench.timing import _flops, _timed, device_name, machine, matmul_gflops, peak_rss_mb

log = logging.getLogger(__name__)

__all__ = [
    "GRAPH_STAGES",
    "PAPER_MS",
    "STAGES",
    "bench",
    "device_name",
    "machine",
    "main",
    "matmul_gflops",
    "paper_comparison",
    "peak_rss_mb",
    "scenes_with",
    "to_markdown",
    "validation_scenes_of",
]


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
        if detector is not None
        else {},
        "matmul_gflops": rate,
        "peak_rss_mb": peak_rss_mb(),
    }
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
        value,
        VolumetricPersonDetector,
        "volumetric_detector",
        shipped_default="volumetric_detector",
    ).eval()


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
                bins,
                len(rig),
                f"space_sizes: {float(side):g} mm at voxel_mm {voxel:g} mm",
                f"lower volumetric_max_voxels ({limit}), raise voxel_mm or drop that size",
            )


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


def main() -> None:
    from mvgnn.cli import run_app

    run_app("bench", bench)
