"""Rebuild the shipped pose bank (mvgnn/assets/pose_bank.npz) from the raw CMU ASF/AMC clips.

Reads every clip under ``<data root>/motion/CMU_mocap_asfamc`` (``$MVGNN_DATA`` or
``../shared/data``), maps it to ``canonical15``, normalises and deduplicates it
(:func:`mvgnn.data.pose_bank.build_pose_bank`), writes the bank and prints its statistics:
poses per source before / after deduplication, the standing-height distribution and the bone
lengths. The build is deterministic: a rebuild gives the same file, byte for byte.

    python experiments/build_pose_bank.py                 # rebuild the shipped bank
    python experiments/build_pose_bank.py --check         # rebuild in memory, compare
    python experiments/build_pose_bank.py --with-panoptic --out /tmp/local_bank.npz

``--with-panoptic`` adds the Panoptic ground-truth bodies: research-only terms, and our
Panoptic evaluation poses, so such a bank is for local experiments only and is never written
to the shipped path.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

from mvgnn.data.pose_bank import (
    DEDUP_MM,
    SHIPPED_POSE_BANK,
    PoseBank,
    bone_lengths,
    build_pose_bank,
    load_pose_bank,
    save_pose_bank,
    standing_height,
)
from mvgnn.skeletons import get_skeleton


def print_statistics(bank: PoseBank, path: Path | None = None) -> None:
    """Poses per source (read / kept), standing heights and bone lengths, per subject."""
    if path is not None:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
        print(f"{path}: {path.stat().st_size / 1024:.0f} KiB, sha256 {digest}...")
    counts = bank.metadata.get("sources", {})
    print(f"\n{len(bank)} poses ({bank.metadata.get('dedup', '')})\n")
    print(f"{'source':<14}{'poses':>8}{'kept':>8}{'kept %':>9}")
    for source, c in counts.items():
        print(f"{source:<14}{c['poses']:>8}{c['kept']:>8}{100 * c['kept'] / c['poses']:>8.1f}%")
    total = sum(c["poses"] for c in counts.values())
    print(f"{'total':<14}{total:>8}{len(bank):>8}{100 * len(bank) / max(total, 1):>8.1f}%")

    # One skeleton per CMU subject (or Panoptic session): statistics by subject.
    groups: dict[str, list[int]] = defaultdict(list)
    for i, source in enumerate(bank.sources):
        kind, name = source.split(":")[:2]
        groups[f"{kind}:{name.split('_')[0]}" if kind == "cmu" else kind].append(i)
    height = standing_height(bank.poses)
    head_z = bank.poses[:, get_skeleton("canonical15").index("head_centre"), 2]
    print("\nstanding height (ankle -> knee -> hip, hip centre -> shoulder centre -> head centre,")
    print("mm; stature is ~150-200 mm more) and head-centre height above the ankle plane:")
    print(f"{'group':<12}{'n':>6}{'h min':>8}{'h p50':>8}{'h max':>8}{'head p5':>9}{'head p50':>9}")
    for group, index in groups.items():
        h, z = height[index], head_z[index]
        print(
            f"{group:<12}{len(index):>6}{h.min():>8.0f}{np.median(h):>8.0f}{h.max():>8.0f}"
            f"{np.percentile(z, 5):>9.0f}{np.median(z):>9.0f}"
        )
    skeleton = get_skeleton("canonical15")
    lengths = bone_lengths(bank.poses)
    print("\nbone lengths (mm): mean +- std [min, max] per group")
    print(f"{'bone':<34}" + "".join(f"{g:>24}" for g in groups))
    for b, (j, k) in enumerate(skeleton.limbs):
        row = f"{skeleton.joints[j] + ' - ' + skeleton.joints[k]:<34}"
        for index in groups.values():
            x = lengths[index, b]
            row += f"{f'{x.mean():.0f} +- {x.std():.0f} [{x.min():.0f}, {x.max():.0f}]':>24}"
        print(row)
    low = bank.poses[..., 2].min(axis=1)
    print(f"\nlowest joint z (mm): min {low.min():.0f}, p5 {np.percentile(low, 5):.0f} (0 = ankle)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", help="data root (default: $MVGNN_DATA or ../shared/data)")
    parser.add_argument("--out", type=Path, default=SHIPPED_POSE_BANK, help="output .npz")
    parser.add_argument("--clips", nargs="*", help="CMU clips, e.g. 02_01 (default: all)")
    parser.add_argument("--dedup-mm", type=float, default=DEDUP_MM)
    parser.add_argument(
        "--with-panoptic", action="store_true", help="add Panoptic GT bodies (local use only)"
    )
    parser.add_argument(
        "--check", action="store_true", help="rebuild in memory and compare with --out"
    )
    args = parser.parse_args(argv)

    if args.with_panoptic and args.out.resolve() == SHIPPED_POSE_BANK.resolve():
        parser.error("--with-panoptic: the shipped bank is CMU-only; give --out elsewhere")
    bank = build_pose_bank(
        args.clips, root=args.root, with_panoptic=args.with_panoptic, threshold_mm=args.dedup_mm
    )
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            rebuilt = save_pose_bank(bank, Path(tmp) / "pose_bank.npz")
            same_bytes = rebuilt.read_bytes() == args.out.read_bytes()
        shipped = load_pose_bank(args.out)
        same_rows = (
            shipped.poses.shape == bank.poses.shape
            and np.array_equal(shipped.poses, bank.poses)
            and shipped.sources == bank.sources
        )
        print(f"{args.out}: rows identical: {same_rows}, file identical: {same_bytes}")
        print_statistics(bank)
        return 0 if same_rows else 1
    path = save_pose_bank(bank, args.out)
    print_statistics(load_pose_bank(path), path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
