"""Files shipped inside the package: the calibrations of public rigs and small trained
modules (see README.md here and checkpoints/README.md).

Plain Python and the standard library only, so the table is cheap to import; readers in
:mod:`mvgnn.data.readers` turn the files into cameras (``load_shipped_rig("shelf")``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "ASSETS_DIR",
    "SHIPPED_CHECKPOINTS",
    "SHIPPED_RIGS",
    "ShippedRig",
    "checkpoint_path",
    "rig_path",
]

ASSETS_DIR = Path(__file__).resolve().parent


@dataclass(frozen=True)
class ShippedRig:
    """One shipped calibration: its file under ``rigs/``, format and image size."""

    file: str
    format: str
    image_size: tuple[int, int]  # (width, height) px; the VoxelPose format does not store it
    source: str


SHIPPED_RIGS: dict[str, ShippedRig] = {
    "shelf": ShippedRig(
        "shelf.json",
        "voxelpose",
        (1032, 776),
        "microsoft/voxelpose-pytorch data/Shelf/calibration_shelf.json (MIT)",
    ),
    "campus": ShippedRig(
        "campus.json",
        "voxelpose",
        (360, 288),
        "microsoft/voxelpose-pytorch data/CampusSeq1/calibration_campus.json (MIT)",
    ),
}


def rig_path(name: str) -> Path:
    """The file of shipped rig ``name`` (one of :data:`SHIPPED_RIGS`)."""
    try:
        return ASSETS_DIR / "rigs" / SHIPPED_RIGS[name].file
    except KeyError:
        raise KeyError(f"no shipped rig {name!r}; shipped: {sorted(SHIPPED_RIGS)}") from None


#: The trained modules shipped under ``checkpoints/`` (weights and hyperparameters only, no
#: optimiser state), trained image-free on synthetic Shelf-rig scenes by the commands in
#: ``checkpoints/README.md``.
SHIPPED_CHECKPOINTS: dict[str, str] = {
    "mmg": "mmg.ckpt",
    "mmg_long": "mmg_long.ckpt",  # the same MMG, 5x longer schedule: the realtime chains' MMG
    "crg": "crg.ckpt",
    "crg_fused": "crg_fused.ckpt",  # model=crg_fused (the realtime chains' CRG until 2026-12-18)
    "crg_fused_seeds": "crg_fused_seeds.ckpt",  # model=crg_fused_seeds: the realtime chains' CRG
    "prg": "prg.ckpt",  # PRG on the triangulation estimator's poses
    "mlp_baseline": "mlp_baseline.ckpt",
    "volumetric": "volumetric.ckpt",
    "prg_heatmap_fusion": "prg_heatmap_fusion.ckpt",
    "prg_volumetric": "prg_volumetric.ckpt",
    "volumetric_detector": "volumetric_detector.ckpt",  # VoxelPose's CPN, the bench's baseline
}


def checkpoint_path(name: str) -> Path:
    """The file of shipped module ``name`` (one of :data:`SHIPPED_CHECKPOINTS`)."""
    try:
        return ASSETS_DIR / "checkpoints" / SHIPPED_CHECKPOINTS[name]
    except KeyError:
        raise KeyError(
            f"no shipped checkpoint {name!r}; shipped: {sorted(SHIPPED_CHECKPOINTS)}"
        ) from None
