"""Table 3 of the paper, centre columns: MMG and CRG against their baselines.

Rows (all through the same clustering and triangulation code): Epi+Triangulation,
MMG+Triangulation, GT+Triangulation, MMG+MLP-Baseline, Epi+CRG, MMG+CRG. Columns: centre AP
at 25..150 mm, mAP, mAR, centre MPJPE (matched within 500 mm), recall@500, the matching
precision / recall / F1 of the clustering against the ground-truth association (real
candidates are labelled by their nearest projected ground-truth root, within 50 px), and
the CRG queries per frame.

Evaluated on the real Shelf detections (301 frames; modules trained on synthetic Shelf-rig
scenes only) and on synthetic Panoptic 5-camera scenes (HD 00_03 00_06 00_12 00_13 00_23).
The clustering thresholds of Epi and MMG are chosen on synthetic validation scenes of the
same rig (best matching F1), never on the test frames.

    python experiments/table3_centres.py --mmg MMG.ckpt [--crg CRG.ckpt] [--mlp MLP.ckpt]
        [--datasets shelf synthetic_panoptic] [--frames N]

Writes experiments/results/table3_centres.{md,json}.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.utils import instantiate

from mvgnn.checkpoints import load_module
from mvgnn.evaluation import localisation_metrics
from mvgnn.models.mmg import MMGModule

RESULTS = Path(__file__).resolve().parent / "results"
VALIDATION_RIG = {"shelf": "synthetic_shelf", "synthetic_panoptic": "synthetic_panoptic"}


def data_module(name: str, overrides: list[str]):
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=[f"data={name}", *overrides])
    dm = instantiate(cfg.data)
    return dm


def command_line(script: str, args: argparse.Namespace) -> str:
    """The command that reproduces a run: ``python experiments/<script>`` and the flags set
    in ``args`` (``--out`` left out)."""
    flags = [
        f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
        for k, v in vars(args).items()
        if v and k != "out"
    ]
    return f"python experiments/{script} " + " ".join(flags)


def test_frames(name: str, limit: int | None) -> list:
    dm = data_module(name, ["data.test_size=300"] if name.startswith("synthetic") else [])
    dm.setup("test")
    frames = list(dm.test_dataloader().dataset)
    return frames[:limit] if limit else frames


def choose_threshold(module: MMGModule, rig_data: str) -> float:
    """The clustering threshold with the best matching F1 on synthetic validation scenes of
    the rig (never on the test frames)."""
    dm = data_module(rig_data, ["data.val_size=100"])
    dm.setup("validate")
    return module.choose_threshold(list(dm.val_dataloader().dataset))


def table3_rows(dataset: str, mmg: MMGModule, crg=None, mlp=None) -> tuple[MMGModule, dict]:
    """The epipolar matcher and the rows ``name -> (matcher, refiner)`` of Table 3 on
    ``dataset``, both clustering thresholds chosen on synthetic validation scenes of the rig."""
    epi = MMGModule(matcher="epipolar", m=mmg.hparams.m)
    epi.hparams.threshold = choose_threshold(epi, VALIDATION_RIG[dataset])
    mmg.hparams.threshold = choose_threshold(mmg, VALIDATION_RIG[dataset])
    rows = {
        "Epi+Triangulation": (epi, None),
        "MMG+Triangulation": (mmg, None),
        "GT+Triangulation": (MMGModule(matcher="ground_truth"), None),
    }
    if mlp is not None:
        rows["MMG+MLP-Baseline"] = (mmg, mlp)
    if crg is not None:
        rows["Epi+CRG"] = (epi, crg)
        rows["MMG+CRG"] = (mmg, crg)
    return epi, rows


def load_modules(args) -> tuple[MMGModule, object, object]:
    """The trained MMG and, where given, CRG and MLP-Baseline of ``args``."""
    mmg = load_module(args.mmg, MMGModule, "--mmg").eval()
    crg = mlp = None
    if args.crg:
        from mvgnn.models.crg import CRGModule

        crg = load_module(args.crg, CRGModule, "--crg").eval()
    if args.mlp:  # the MLP-Baseline is CRG's system with its own net
        from mvgnn.models.crg import CRGModule

        mlp = load_module(args.mlp, CRGModule, "--mlp").eval()
    return mmg, crg, mlp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mmg", required=True, help="trained MMG checkpoint")
    parser.add_argument("--crg", default=None, help="trained CRG checkpoint")
    parser.add_argument("--mlp", default=None, help="trained MLP-Baseline checkpoint")
    parser.add_argument("--datasets", nargs="+", default=["shelf", "synthetic_panoptic"])
    parser.add_argument("--frames", type=int, default=None, help="at most this many frames")
    parser.add_argument("--out", default=str(RESULTS / "table3_centres"))
    args = parser.parse_args()
    torch.set_num_threads(1)

    mmg, crg, mlp = load_modules(args)

    report = {"command": command_line("table3_centres.py", args), "datasets": {}}
    for dataset in args.datasets:
        epi, rows = table3_rows(dataset, mmg, crg, mlp)
        frames = test_frames(dataset, args.frames)
        report["datasets"][dataset] = {
            "frames": len(frames),
            "epi_threshold": epi.hparams.threshold,
            "mmg_threshold": mmg.hparams.threshold,
            "rows": {
                name: localisation_metrics(frames, matcher, refiner)
                for name, (matcher, refiner) in rows.items()
            },
        }
        print(dataset, json.dumps(report["datasets"][dataset], indent=1))
    write(report, Path(args.out))


def write(report: dict, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    cols = ["AP@25", "AP@50", "AP@100", "AP@150", "mAP", "mAR", "MPJPE", "match_f1"]
    lines = ["# Table 3, centre columns", "", f"Command: `{report['command']}`", ""]
    for dataset, block in report["datasets"].items():
        lines += [
            f"## {dataset} ({block['frames']} frames; thresholds chosen on synthetic validation "
            f"scenes: Epi {block['epi_threshold']}, MMG {block['mmg_threshold']})",
            "",
            "| row | " + " | ".join(cols) + " | queries/frame | ms/frame |",
            "| --- |" + " ---: |" * (len(cols) + 2),
        ]
        for name, row in block["rows"].items():
            q = row["queries_per_frame"]
            q = None if q != q else q  # NaN without a refiner
            cells = [f"{row[c]:.2f}" for c in cols]
            lines.append(
                f"| {name} | " + " | ".join(cells)
                + f" | {'' if q is None else f'{q:.0f}'} | {row['ms_per_frame']:.1f} |"
            )  # fmt: skip
        lines.append("")
    out.with_suffix(".md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
