"""Files shipped inside the package: the calibrations of public rigs (see README.md here).

Plain Python and the standard library only, so the table is cheap to import; readers in
:mod:`mvgnn.data.readers` turn the files into cameras (``load_shipped_rig("shelf")``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["ASSETS_DIR", "SHIPPED_RIGS", "ShippedRig", "rig_path"]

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
        "shelf.json", "voxelpose", (1032, 776),
        "microsoft/voxelpose-pytorch data/Shelf/calibration_shelf.json (MIT)",
    ),
    "campus": ShippedRig(
        "campus.json", "voxelpose", (360, 288),
        "microsoft/voxelpose-pytorch data/CampusSeq1/calibration_campus.json (MIT)",
    ),
}  # fmt: skip


def rig_path(name: str) -> Path:
    """The file of shipped rig ``name`` (one of :data:`SHIPPED_RIGS`)."""
    try:
        return ASSETS_DIR / "rigs" / SHIPPED_RIGS[name].file
    except KeyError:
        raise KeyError(f"no shipped rig {name!r}; shipped: {sorted(SHIPPED_RIGS)}") from None
