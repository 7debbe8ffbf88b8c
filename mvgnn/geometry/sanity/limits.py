"""The rules' numbers (human scale, distortion, the memory budget), the rig checks' warning
and errors, the memory budget's check (:func:`check_budget`) and the helpers every check
shares (see :mod:`mvgnn.geometry.sanity`).
"""

from __future__ import annotations

import numpy as np

from mvgnn.geometry.camera import Camera

__all__ = [
    "BOX_SAMPLES",
    "FAR_CAMERA_MM",
    "FAR_FACTOR",
    "FOV_SLACK",
    "MAX_CORNER_FACTOR",
    "MAX_K1",
    "MAX_SPACE_MM",
    "MAX_TANGENTIAL",
    "MEMORY_BUDGET_BYTES",
    "METRES_SPAN",
    "MIN_SPACE_MM",
    "MIN_SPAN",
    "BudgetError",
    "RigScaleError",
    "RigWarning",
    "check_budget",
    "format_bytes",
]

#: Sizes needing more memory than this are refused (bytes): 4 GiB.
MEMORY_BUDGET_BYTES = 4 * 2**30
#: A rig whose cameras (a majority) lie within this many units of one camera is in metres.
METRES_SPAN = 100.0
#: ...unless they all coincide (within this many units): no verdict then.
MIN_SPAN = 1e-3
#: A capture box smaller than this in every direction cannot hold a standing person (mm).
MIN_SPACE_MM = 1000.0
#: A capture box larger than this in some direction is beyond human scale (mm).
MAX_SPACE_MM = 100_000.0
#: A camera this far from its nearest neighbour (and 5x the rig's typical neighbour
#: distance) is named (mm).
FAR_CAMERA_MM = 50_000.0
FAR_FACTOR = 5.0
#: Distortion beyond these is absurd for OpenCV's 5-term model of a real lens.
MAX_K1 = 1.0
MAX_TANGENTIAL = 0.1
MAX_CORNER_FACTOR = 3.0
#: A point counts as seen when its undistorted radius is at most this much beyond the image
#: corner's (as :mod:`mvgnn.data.synthetic` does): outside the field of view OpenCV's
#: polynomial folds points back into the image.
FOV_SLACK = 1.05
#: Points per axis of the capture box sampled for "does a camera see it" (x, y, z).
BOX_SAMPLES = (17, 17, 5)


class RigWarning(UserWarning):
    """A rig or capture space that is probably wrong; the run goes on."""


class RigScaleError(ValueError):
    """A rig or capture space out of human scale that would give nothing but nonsense."""


class BudgetError(ValueError):
    """A size that would need more memory (or queries) than the budget: not attempted."""


def format_bytes(count: float) -> str:
    """``count`` bytes in GiB (or TiB / PiB / EiB for the absurd), 3 significant digits."""
    for unit, power in (("EiB", 60), ("PiB", 50), ("TiB", 40)):
        if count >= 2**power:
            return f"{count / 2**power:.3g} {unit}"
    return f"{count / 2**30:.3g} GiB"


def check_budget(
    nbytes: float, what: str, fix: str = "", *, budget: float = MEMORY_BUDGET_BYTES
) -> None:
    """Raise :class:`BudgetError` ``"<what> would need ~X GiB, over the 4 GiB budget; <fix>"``
    when ``nbytes`` exceeds ``budget`` (nothing is allocated here)."""
    if not nbytes <= budget:  # NaN too
        raise BudgetError(
            f"{what} would need ~{format_bytes(nbytes)}, over the {format_bytes(budget)} "
            f"memory budget{'; ' + fix if fix else ''}"
        )


def _numbers(values, digits: int = 4) -> str:
    return "[" + ", ".join(f"{float(v):.{digits}g}" for v in values) + "]"


def _centres(cameras: Camera) -> np.ndarray:
    return cameras.center.detach().cpu().double().numpy().reshape(-1, 3)


def _distances(centres: np.ndarray) -> np.ndarray:
    return np.linalg.norm(centres[:, None] - centres[None], axis=-1)
