"""The units of a rig and the size of its capture box: :func:`rig_units` (metres or
millimetres), :func:`in_millimetres`, :func:`check_space` and a box given in metres with the rig
(see :mod:`mvgnn.geometry.sanity`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from mvgnn.geometry.camera import Camera
from mvgnn.geometry.sanity.limits import (
    MAX_SPACE_MM,
    METRES_SPAN,
    MIN_SPACE_MM,
    MIN_SPAN,
    RigScaleError,
    _centres,
    _distances,
    _numbers,
)

__all__ = [
    "check_space",
    "in_millimetres",
    "rig_units",
]


def rig_units(
    cameras: Camera, names: Sequence[str] | None = None, *, source: str = "rig"
) -> tuple[float, str | None]:
    """``(mm per unit, message)`` of a rig camera ``[V]``: ``(1000, why)`` when its scale says
    metres (module docstring), else ``(1, None)``.

    The verdict: some camera has more than half of the rig's cameras (itself included)
    within :data:`METRES_SPAN` units, and they are not all at one point. One camera far off
    (a typo) does not hide a rig in metres; a rig in mm with a pair of cameras on a stereo
    bar is not taken for metres, since a majority is needed.
    """
    centres = _centres(cameras)
    count = centres.shape[0]
    if count < 2:
        return 1.0, None
    distances = _distances(centres)
    near = distances < METRES_SPAN
    members = near.sum(1)
    best = int(np.argmax(members))
    group = np.flatnonzero(near[best])
    spread = float(distances[np.ix_(group, group)].max())
    if 2 * members[best] <= count or spread < MIN_SPAN:
        return 1.0, None
    t = cameras.t.detach().cpu().double().reshape(-1, 3).norm(dim=-1).numpy()
    which = (
        f"all {count} cameras"
        if len(group) == count
        else (
            f"{len(group)} of the {count} cameras"
            + ("" if names is None else f" ({', '.join(repr(names[i]) for i in group)})")
        )
    )
    return 1000.0, (
        f"{source}: the camera centres lie within {spread:.3g} units of each other ({which}; "
        f"|t| {t.min():.3g} to {t.max():.3g}): a rig in metres, not millimetres (in mm its "
        f"cameras would be {spread:.3g} mm apart; rigs for people span 2-50 m); t converted "
        "to mm (x 1000). Write t (or center) in millimetres to silence this warning"
    )


def in_millimetres(cameras: Camera, scale: float) -> Camera:
    """``cameras`` with ``t`` multiplied by ``scale`` (mm per unit); the same object at 1."""
    if scale == 1.0:
        return cameras
    return Camera(
        cameras.K, cameras.R, cameras.t * scale, cameras.dist, cameras.image_size, name=cameras.name
    )


def check_space(
    size,
    *,
    where: str = "",
    keys: tuple[str, str] = ("space_center", "space_size"),
    derived: bool = False,
) -> list[str]:
    """Warnings for a capture box of ``size [3]`` (mm) out of human scale; raises
    :class:`RigScaleError` for one that cannot hold a person (less than :data:`MIN_SPACE_MM`
    across in every direction) or is too large for the chain (more than
    :data:`MAX_SPACE_MM` across), naming ``keys[1]``. ``derived``: the box was derived from
    the cameras (named so instead of the key; its height is set, not derived, so its floor,
    ``x`` and ``y``, is what must reach 1 m: a smaller one says the rig is not in mm, or sees
    almost no floor). ``where`` prefixes the messages."""
    prefix = f"{where}: " if where else ""
    size = np.asarray(torch.as_tensor(size, dtype=torch.float64).reshape(3))
    label = (
        f"the capture space derived from the cameras (size {_numbers(size)} mm)"
        if derived
        else f"{keys[1]} = {_numbers(size)} mm"
    )
    largest = float(size.max())
    if derived and float(size[:2].max()) < MIN_SPACE_MM:
        raise RigScaleError(
            f"{prefix}{label}: a floor {float(size[:2].max()):.3g} mm across at most is too "
            "small for people to move in (capture spaces span 2-50 m): is the rig in mm (not "
            "cm) with z up? else give the capture space (space_center, space_size)"
        )
    if largest < MIN_SPACE_MM:
        raise RigScaleError(
            f"{prefix}{label}: a box {largest:.3g} mm across at most cannot hold a person "
            f"(people are 1-2 m tall, capture spaces 2-50 m); in metres? {keys[1]} is in mm: "
            f"{_numbers(size * 1000.0)}"
        )
    if largest > MAX_SPACE_MM:
        # Refused, not warned: the chain reads positions relative to the box (its modules
        # were trained in 7-13 m boxes), so in a box this large it misses people.
        raise RigScaleError(
            f"{prefix}{label} spans {largest / 1000:.4g} m, more than a capture space for "
            f"people (2-50 m; at most {MAX_SPACE_MM / 1000:.0f} m here): in a box this large "
            "the chain misses people; give the box the people move in (space_center, "
            "space_size, mm)"
        )
    return []


def _space_in_metres(center, size, scale, *, where, keys):
    """``(center, size, message)`` in mm where the given box looks like metres as the rig
    does (its size at most :data:`METRES_SPAN` units across; without a size, a centre within
    that of the origin), else ``None``."""
    if size is not None:
        if float(size.max()) > METRES_SPAN:
            return None
    elif center is None or float(center.abs().max()) > METRES_SPAN:
        return None
    prefix = f"{where}: " if where else ""
    given = [
        (key, value) for key, value in zip(keys, (center, size), strict=True) if value is not None
    ]
    before = ", ".join(f"{key} = {_numbers(value)}" for key, value in given)
    after = ", ".join(f"{key} = {_numbers(value * scale)}" for key, value in given)
    return (
        None if center is None else center * scale,
        None if size is None else size * scale,
        f"{prefix}{before} read as metres, like the rig: {after} mm. Give them in mm to "
        "silence this warning",
    )
