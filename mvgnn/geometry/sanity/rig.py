"""Every check of a rig in the order a run needs them: :func:`check_rig` and what it found,
:class:`RigCheck` (see :mod:`mvgnn.geometry.sanity`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

from mvgnn.geometry.camera import Camera
from mvgnn.geometry.sanity.cameras import camera_warnings, unseen_space_warnings
from mvgnn.geometry.sanity.scale import _space_in_metres, check_space, in_millimetres, rig_units

__all__ = [
    "RigCheck",
    "check_rig",
]


@dataclass
class RigCheck:
    """What :func:`check_rig` found.

    Attributes:
        cameras: the rig camera ``[V]`` in millimetres (converted where it was in metres).
        scale: mm per unit of the input (1, or 1000 for a rig in metres).
        space_center, space_size: the capture box ``[3]`` (mm, float32), given or derived
            (``None`` without ``derive_space`` where none was given).
        warnings: the warnings' texts, in order (:class:`RigWarning`; not yet issued).
    """

    cameras: Camera
    scale: float
    space_center: Tensor | None
    space_size: Tensor | None
    warnings: list[str] = field(default_factory=list)


def check_rig(
    cameras: Camera,
    names: Sequence[str],
    *,
    source: str = "rig",
    space_center=None,
    space_size=None,
    derive_space: Callable[[Camera], tuple[Tensor, Tensor]] | None = None,
    where: str = "",
    keys: tuple[str, str] = ("space_center", "space_size"),
) -> RigCheck:
    """Every check of this module, in the order a run needs them.

    1. units (:func:`rig_units`): a rig in metres is converted to mm (a warning says so),
       and so is a given box that looks like metres too (at most :data:`METRES_SPAN` units
       across; a centre given alone: within that of the origin);
    2. the cameras (:func:`camera_warnings`);
    3. the capture box: ``space_center`` / ``space_size`` (mm) where given, the others from
       ``derive_space(cameras in mm)`` (when one of them is missing), checked for human
       scale (:func:`check_space`; a box that cannot hold a person raises
       :class:`RigScaleError` naming ``keys``) and against the cameras
       (:func:`unseen_space_warnings`).

    ``source`` names the rig in the cameras' messages, ``where`` prefixes the box's.
    Returns a :class:`RigCheck`; the caller issues its warnings (as :class:`RigWarning`).
    """
    names = [str(n) for n in names]
    scale, message = rig_units(cameras, names, source=source)
    out = [message] if message else []
    cameras = in_millimetres(cameras, scale)
    out += camera_warnings(cameras, names, source=source)
    center = None if space_center is None else torch.as_tensor(space_center).float().reshape(3)
    size = None if space_size is None else torch.as_tensor(space_size).float().reshape(3)
    if scale != 1.0:  # a box in metres too, given with the rig in metres
        converted = _space_in_metres(center, size, scale, where=where, keys=keys)
        if converted is not None:
            center, size, message = converted
            out.append(message)
    if size is not None:  # a given size: checked before anything is derived
        out += check_space(size, where=where, keys=keys)
    derived = size is None
    if (center is None or size is None) and derive_space is not None:
        derived_center, derived_size = derive_space(cameras)
        center = derived_center if center is None else center
        if size is None:
            size = derived_size
            out += check_space(size, where=where, keys=keys, derived=True)
    if center is not None and size is not None:
        out += unseen_space_warnings(
            cameras,
            names,
            center,
            size,
            source=source,
            keys=keys,
            derived=derived and space_center is None,
        )
    return RigCheck(cameras, scale, center, size, out)
