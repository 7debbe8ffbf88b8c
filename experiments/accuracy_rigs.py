"""Fine accuracy by rig, detector noise and chain, before and after PRG.

Each row is one ``mvgnn-eval`` run (its command is printed beside it), evaluated in this
process: synthetic test scenes through a rig (``data=synthetic_<rig>``, fixed test seed) at a
named detector quality (``data.noise=zero|clean`` or the shipped model, fitted to the real
Shelf detections), scored by pose mAP and MPJPE (mm) after the chain and before PRG, and the
centre mAP. ``--prg`` compares PRG checkpoints on the same rows (e.g. the shipped one against
one trained over a range of noise levels).

    python experiments/accuracy_rigs.py --scenes 100 --out experiments/results/accuracy_rigs.md
    python experiments/accuracy_rigs.py --rigs panoptic --noise zero clean \\
        --chains gt_tri epi_tri --prg shipped=shipped:prg wide=/tmp/prg_wide/last.ckpt
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

#: The detector qualities: the data.noise value of each (null: the shipped model).
NOISE = {"zero": "zero", "clean": "clean", "shipped": "null"}
#: The chains: their pipeline preset and whether PRG runs (when a PRG checkpoint is given).
CHAINS = ("gt_tri", "epi_tri", "realtime_seeded", "default")


def overrides(rig: str, noise: str, chain: str, scenes: int, prg: str | None) -> list[str]:
    """The ``mvgnn-eval`` overrides of one row (``prg``: a checkpoint, or None for none)."""
    return [
        f"data=synthetic_{rig}",
        f"data.test_size={scenes}",
        f"data.noise={NOISE[noise]}",
        f"pipeline={chain}",
        f"prg_checkpoint={prg if prg is not None else 'null'}",
    ]


def run(args: list[str]) -> dict:
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import open_dict

    from mvgnn.evaluate import evaluate

    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="mvgnn.conf", version_base="1.3"):
        cfg = compose(config_name="eval", overrides=args, return_hydra_config=True)
    with tempfile.TemporaryDirectory() as folder, open_dict(cfg):
        cfg.paths.output_dir = folder
        return evaluate(cfg)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rigs", nargs="+", default=["panoptic", "shelf"])
    parser.add_argument("--noise", nargs="+", default=list(NOISE), choices=list(NOISE))
    parser.add_argument("--chains", nargs="+", default=["gt_tri", "epi_tri"], choices=CHAINS)
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument(
        "--prg", nargs="*", default=["shipped=shipped:prg"],
        help="name=checkpoint pairs of the PRGs to compare (each row also runs without PRG)",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None)
    a = parser.parse_args()
    prgs = dict(item.split("=", 1) for item in a.prg)
    rows = []
    for rig in a.rigs:
        for noise in a.noise:
            for chain in a.chains:
                for name, checkpoint in [("none", None), *prgs.items()]:
                    args = overrides(rig, noise, chain, a.scenes, checkpoint)
                    start = time.perf_counter()
                    m = run(args)
                    row = {
                        "rig": rig, "noise": noise, "chain": chain, "prg": name,
                        "centre_mAP": m["mAP"], "pose_mAP": m["pose/mAP"],
                        "MPJPE": m["pose/MPJPE"], "before_PRG": m["initial/MPJPE"],
                        "seconds": time.perf_counter() - start,
                        "command": "mvgnn-eval " + " ".join(args),
                    }  # fmt: skip
                    rows.append(row)
                    print(
                        f"{rig:9s} {noise:8s} {chain:16s} prg={name:8s} centre mAP "
                        f"{row['centre_mAP']:6.2f}  pose mAP {row['pose_mAP']:6.2f}  MPJPE "
                        f"{row['MPJPE']:6.1f} (before PRG {row['before_PRG']:6.1f})",
                        flush=True,
                    )
    lines = [
        "# Fine accuracy by rig, detector noise and chain",
        "",
        f"Command: `python experiments/accuracy_rigs.py --rigs {' '.join(a.rigs)} --noise "
        f"{' '.join(a.noise)} --chains {' '.join(a.chains)} --scenes {a.scenes} --prg "
        f"{' '.join(a.prg)}`  ",
        f"Machine: {platform.machine()} CPU, {platform.python_version()}. Synthetic test scenes "
        f"(test seed 2), {a.scenes} per row; PRG `none`: the chain without PRG.",
        "",
        "| rig | noise | chain | PRG | centre mAP | pose mAP | MPJPE (mm) | before PRG (mm) |",
        "| --- | --- | --- | --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['rig']} | {r['noise']} | {r['chain']} | {r['prg']} | {r['centre_mAP']:.1f} | "
            f"{r['pose_mAP']:.1f} | {r['MPJPE']:.1f} | {r['before_PRG']:.1f} |"
        )
    lines += ["", "Commands:", ""] + [f"- `{r['command']}`" for r in rows]
    text = "\n".join(lines) + "\n"
    if a.out:
        a.out.write_text(text)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1) + "\n")
    print(text)


if __name__ == "__main__":
    main()
