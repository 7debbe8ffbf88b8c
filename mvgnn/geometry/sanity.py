"""Is a rig at human scale, in millimetres, and usable? Checked before a run, not after.

Nothing here reads a file or runs a model: the checks look at the cameras (and the capture
box where there is one) and say what is wrong in one line naming the camera or the key and
the number. Where the geometry says something is surely wrong but the run can go on, a
:class:`RigWarning`; where it cannot give anything but nonsense, a :class:`RigScaleError`.

Human scale, the yardstick of every rule (all in mm after the units are settled):

* people are 1-2 m tall; a capture space for them spans 2-50 m; so do rigs (Shelf 7.4 m,
  Campus 19.5 m, Panoptic's five HD cameras 4.8 m between the farthest two).

The rules:

* **units** (:func:`rig_units`): a rig whose cameras (more than half of them) lie within
  :data:`METRES_SPAN` = 100 units of one camera is in metres: in millimetres they would all
  be within 10 cm of each other, closer than any multi-view rig for people, while a rig in
  metres spans 2-50 units. The margin is 20x on the millimetre side (2 m, the smallest rig,
  is 2000 units) and 2x on the metre side. Such a rig is **converted** to millimetres
  (``t`` x 1000; ``K``, ``R`` and the distortion have no units) with a warning saying so:
  a user's calibration in metres is the common case, the verdict is unambiguous at these
  margins, and a rig already in millimetres (e.g. a 4D-Association file, which its reader
  converts) never converts again, since the rule reads the numbers, not the format.
* **capture box** (:func:`check_space`): a given box less than :data:`MIN_SPACE_MM` = 1 m
  across in every direction cannot hold a standing person: refused, naming the key (in
  metres? the message gives the mm values), unless the rig is in metres too and the box at
  most :data:`METRES_SPAN` units across, when it is converted with the rig (a warning says
  so). A box derived from the cameras whose floor is less than 1 m across is refused too
  (a rig in cm, or seeing almost no floor). A box more than :data:`MAX_SPACE_MM` = 100 m
  across (2x the largest capture space for people) is refused too: the chain reads
  positions relative to the box, and its modules were trained in 7-13 m boxes.
* **cameras** (:func:`camera_warnings`): two cameras with the same ``K``, ``R`` and ``t``
  (a copied calibration); a camera more than :data:`FAR_CAMERA_MM` = 50 m from its nearest
  neighbour and 5x farther than the rig's typical neighbour distance (a typo in ``t``);
  absurd distortion (:func:`distortion_problems`: ``|k1| > 1``, tangential terms beyond
  0.1, a radial model that folds back inside the image, or one that moves the image corner
  by more than 3x); a camera that sees no part of the capture box.
* **memory** (:func:`check_budget`): a size that would need more than
  :data:`MEMORY_BUDGET_BYTES` (4 GiB) is refused with the number, before anything is
  allocated.

:func:`check_rig` runs them all in the order a run needs them (units, then the box, then the
cameras against the box) and returns the rig in millimetres with the warnings' texts.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from mvgnn.geometry.camera import Camera

__all__ = [
    "FAR_CAMERA_MM",
    "MAX_SPACE_MM",
    "MEMORY_BUDGET_BYTES",
    "METRES_SPAN",
    "MIN_SPACE_MM",
    "BudgetError",
    "RigCheck",
    "RigScaleError",
    "RigWarning",
    "camera_warnings",
    "check_budget",
    "check_rig",
    "check_space",
    "distortion_problems",
    "format_bytes",
    "in_millimetres",
    "rig_units",
    "unseen_space_warnings",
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


# --- units ---------------------------------------------------------------------------------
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
    which = f"all {count} cameras" if len(group) == count else (
        f"{len(group)} of the {count} cameras"
        + ("" if names is None else f" ({', '.join(repr(names[i]) for i in group)})")
    )  # fmt: skip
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
    return Camera(cameras.K, cameras.R, cameras.t * scale, cameras.dist, cameras.image_size,
                  name=cameras.name)  # fmt: skip


# --- the capture box ---------------------------------------------------------------------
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
        if derived else f"{keys[1]} = {_numbers(size)} mm"
    )  # fmt: skip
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


# --- cameras -------------------------------------------------------------------------------
def _corner_radius(camera: Camera) -> float | None:
    """The distorted normalised radius of the image corner farthest from the principal point
    (``None`` without an image size)."""
    width, height = (float(v) for v in camera.image_size.tolist())
    if width <= 0 or height <= 0:
        return None
    K = camera.K.detach().cpu().double()
    fx, skew, cx, fy, cy = K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2]
    right, bottom = width - 1, height - 1
    corners = torch.tensor([[0.0, 0.0], [right, 0.0], [0.0, bottom], [right, bottom]],
                           dtype=torch.float64)  # fmt: skip
    y = (corners[:, 1] - cy) / fy
    x = (corners[:, 0] - cx - skew * y) / fx
    return float(torch.sqrt(x * x + y * y).max())


def _radial(dist: np.ndarray, corner: float) -> tuple[float, float | None]:
    """``(r_u, r_fold)``: the undistorted radius whose distorted radius reaches ``corner`` on
    the monotone part of OpenCV's radial model ``r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` (``inf``
    where it never does: it folds, or grows too slowly within 4x the corner radius), and the
    radius where the model stops increasing, if it does before reaching the corner."""
    k1, k2, k3 = dist[0], dist[1], dist[4]
    r = np.linspace(0.0, max(4.0 * corner, 1.0), 8001)
    r2 = r * r
    radial = r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    slope = 1 + r2 * (3 * k1 + r2 * (5 * k2 + r2 * 7 * k3))
    falling = np.flatnonzero(slope <= 0)
    stop = falling[0] if falling.size else r.size
    reached = np.flatnonzero(radial[:stop] >= corner)
    if reached.size:
        return float(r[reached[0]]), None
    return math.inf, (float(r[stop - 1]) if falling.size else None)


def distortion_problems(camera: Camera) -> list[str]:
    """What is absurd about one camera's distortion (an empty list when nothing): ``|k1| >
    1``; ``|p1|`` or ``|p2| > 0.1``; a radial model that stops increasing inside the image
    (points past that radius map back inward: the model folds); one that moves the image
    corner by more than 3x (in or out)."""
    dist = camera.dist.detach().cpu().double().numpy().reshape(5)
    problems = []
    if abs(dist[0]) > MAX_K1:
        problems.append(f"|k1| = {abs(dist[0]):.3g} > {MAX_K1:g}")
    for name, value in (("p1", dist[2]), ("p2", dist[3])):
        if abs(value) > MAX_TANGENTIAL:
            problems.append(f"|{name}| = {abs(value):.3g} > {MAX_TANGENTIAL:g}")
    corner = _corner_radius(camera)
    if corner is None or corner == 0 or not dist[[0, 1, 4]].any():
        return problems
    undistorted, fold = _radial(dist, corner)
    fx = float(camera.K[0, 0])
    if fold is not None:
        folded = fold * (1 + fold**2 * (dist[0] + fold**2 * (dist[1] + fold**2 * dist[4])))
        problems.append(
            f"the radial model folds back {folded * fx:.0f} px from the principal point, inside "
            f"the image (its corner is {corner * fx:.0f} px away): farther points map back inward"
        )
    elif undistorted == math.inf or not (
        1 / MAX_CORNER_FACTOR <= corner / undistorted <= MAX_CORNER_FACTOR
    ):
        factor = corner / undistorted if undistorted > 0 else math.inf
        problems.append(f"it moves the image corner by a factor of {factor:.3g}")
    return problems


def _fov_radius2(camera: Camera) -> float:
    """The squared undistorted normalised radius a seen point may have (``inf``: no limit)."""
    corner = _corner_radius(camera)
    if corner is None:
        return math.inf
    dist = camera.dist.detach().cpu().double().numpy().reshape(5)
    undistorted = corner if not dist[[0, 1, 4]].any() else _radial(dist, corner)[0]
    if undistorted == math.inf:  # it folds: the radius where it stops increasing
        undistorted = _radial(dist, corner)[1] or corner
    return (undistorted * FOV_SLACK) ** 2


def camera_warnings(cameras: Camera, names: Sequence[str], *, source: str = "rig") -> list[str]:
    """Warnings naming the cameras of ``cameras [V]`` (mm) that are identical to another, far
    from the others, or absurdly distorted (module docstring)."""
    names = [str(n) for n in names]
    out = []
    count = len(names)
    centres = _centres(cameras)
    K = cameras.K.detach().cpu().double().numpy()
    R = cameras.R.detach().cpu().double().numpy()
    distances = _distances(centres)
    for a in range(count):
        for b in range(a + 1, count):
            scale = max(abs(K[a, 0, 0]), 1.0)
            if (
                distances[a, b] < 1.0
                and np.abs(R[a] - R[b]).max() < 1e-4
                and np.abs(K[a] - K[b]).max() < 1e-6 * scale
            ):
                out.append(
                    f"{source}: cameras {names[a]!r} and {names[b]!r} are identical (same K, R "
                    "and t): a copied calibration? the second adds nothing to triangulate from"
                )
    if count >= 2:
        nearest = np.where(np.eye(count, dtype=bool), np.inf, distances)
        gap, other = nearest.min(1), nearest.argmin(1)
        typical = float(np.median(gap))
        if count == 2 and gap[0] > FAR_CAMERA_MM:
            out.append(
                f"{source}: cameras {names[0]!r} and {names[1]!r} are {gap[0] / 1000:.4g} m "
                "apart, more than a rig for people spans (2-50 m): a wrong t (units, sign or "
                "a typo)?"
            )
        for v in range(count if count > 2 else 0):
            if gap[v] > FAR_CAMERA_MM and gap[v] > FAR_FACTOR * typical:
                out.append(
                    f"{source}: camera {names[v]!r} is {gap[v] / 1000:.4g} m from the nearest "
                    f"other camera ({names[int(other[v])]!r}; the rig's cameras are "
                    f"{typical / 1000:.3g} m from their nearest, median): a wrong t (units, sign "
                    "or a typo)?"
                )
    for v in range(count):
        problems = distortion_problems(cameras[v])
        if problems:
            values = _numbers(cameras.dist[v].tolist(), 3)
            out.append(
                f"{source}: camera {names[v]!r} has absurd distortion: {'; '.join(problems)} "
                f"(dist = (k1, k2, p1, p2, k3) = {values}); check its calibration"
            )
    return out


def _box_points(center: np.ndarray, size: np.ndarray) -> np.ndarray:
    axes = [np.linspace(c - s / 2, c + s / 2, n) for c, s, n in zip(center, size, BOX_SAMPLES,
                                                                      strict=True)]  # fmt: skip
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _sees(camera: Camera, points: np.ndarray) -> bool:
    """Whether one camera sees any of ``points [N, 3]`` (mm): in front, within its field of
    view, inside its image (an image size of 0: anywhere in front)."""
    R = camera.R.detach().cpu().double().numpy()
    t = camera.t.detach().cpu().double().numpy()
    x_cam = points @ R.T + t
    depth = x_cam[:, 2]
    front = depth > 0
    if not front.any():
        return False
    x, y = x_cam[front, 0] / depth[front], x_cam[front, 1] / depth[front]
    width, height = (float(v) for v in camera.image_size.tolist())
    if width <= 0 or height <= 0:
        return True
    r2 = x * x + y * y
    k1, k2, p1, p2, k3 = camera.dist.detach().cpu().double().numpy().reshape(5)
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    K = camera.K.detach().cpu().double().numpy()
    u = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
    v = K[1, 1] * yd + K[1, 2]
    inside = (u >= -0.5) & (v >= -0.5) & (u <= width - 0.5) & (v <= height - 0.5)
    return bool((inside & (r2 <= _fov_radius2(camera))).any())


def unseen_space_warnings(
    cameras: Camera,
    names: Sequence[str],
    center,
    size,
    *,
    source: str = "rig",
    keys: tuple[str, str] = ("space_center", "space_size"),
    derived: bool = False,
) -> list[str]:
    """Warnings for the cameras of ``cameras [V]`` that see no part of the capture box
    ``center, size [3]`` (mm; a grid of :data:`BOX_SAMPLES` points through it), or one
    warning when none does, with the distance from the box to the nearest camera."""
    center = np.asarray(torch.as_tensor(center, dtype=torch.float64).reshape(3))
    size = np.asarray(torch.as_tensor(size, dtype=torch.float64).reshape(3))
    points = _box_points(center, size)
    blind = [v for v in range(len(names)) if not _sees(cameras[v], points)]
    box = (
        f"the capture space derived from the cameras (centre {_numbers(center)}, size "
        f"{_numbers(size)} mm)" if derived
        else f"the capture space ({keys[0]} = {_numbers(center)}, {keys[1]} = "
        f"{_numbers(size)} mm)"
    )  # fmt: skip
    if blind and len(blind) == len(names):
        centres = _centres(cameras)
        gap = np.linalg.norm(np.maximum(np.abs(centres - center) - size / 2, 0.0), axis=-1)
        v = int(gap.argmin())
        return [
            f"{source}: no camera sees {box}; the nearest camera ({names[v]!r}) is "
            f"{gap[v] / 1000:.4g} m from it: the box is elsewhere, or the cameras' R or t are "
            "wrong"
        ]
    return [
        f"{source}: camera {names[v]!r} sees none of {box}: a wrong R or t, or it looks "
        "elsewhere (it adds nothing there)"
        for v in blind
    ]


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
    given = [(key, value) for key, value in zip(keys, (center, size), strict=True)
             if value is not None]  # fmt: skip
    before = ", ".join(f"{key} = {_numbers(value)}" for key, value in given)
    after = ", ".join(f"{key} = {_numbers(value * scale)}" for key, value in given)
    return (
        None if center is None else center * scale,
        None if size is None else size * scale,
        f"{prefix}{before} read as metres, like the rig: {after} mm. Give them in mm to "
        "silence this warning",
    )


# --- all together --------------------------------------------------------------------------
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
        out += unseen_space_warnings(cameras, names, center, size, source=source, keys=keys,
                                     derived=derived and space_center is None)  # fmt: skip
    return RigCheck(cameras, scale, center, size, out)
