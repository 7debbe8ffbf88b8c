"""The CMU mocap records (:class:`AsfSkeleton` and its :class:`AsfBone`, :class:`MotionClip`),
their constants and the Acclaim forward kinematics that turns a motion into joint positions
(see :mod:`mvgnn.data.readers.cmu_mocap`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

INCH_MM = 25.4
CMU_FPS = 120.0
ROOT = "root"

#: Rotation y-up -> z-up world, on column vectors: ``(x, y, z) -> (x, -z, y)``.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_ROTATION_DOFS = {"rx": "X", "ry": "Y", "rz": "Z"}


@dataclass(frozen=True)
class AsfBone:
    """One bone of an ASF skeleton (lengths in file units, angles in radians).

    Attributes:
        id: the file's bone id.
        name: the bone name.
        direction: ``[3]`` unit vector, world axes, rest pose.
        length: in file length units (see :attr:`AsfSkeleton.mm_per_unit`).
        axis: ``[3]`` angles (rad) of the bone's local frame ``C``, applied in ``axis_order``.
        axis_order: e.g. ``"XYZ"``: rotate about X first.
        dof: rotational degrees of freedom in AMC order, a subset of ``("rx", "ry", "rz")``.
        limits: one ``(low, high)`` pair (rad) per dof.
    """

    id: int
    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str
    dof: tuple[str, ...]
    limits: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class AsfSkeleton:
    """An Acclaim ASF skeleton.

    Attributes:
        name: the ``:name`` of the file.
        length_unit: ``:units length`` (0.45 for CMU).
        mm_per_unit: millimetres per file length unit, ``25.4 / length_unit``.
        angle_unit: ``"deg"`` or ``"rad"`` (``:units angle``).
        root_order: the AMC root channels, e.g. ``("TX", "TY", "TZ", "RX", "RY", "RZ")``.
        root_axis: the order of the root orientation angles, e.g. ``"XYZ"``.
        root_position: ``[3]`` file units.
        root_orientation: ``[3]`` rad.
        bones: name -> :class:`AsfBone`.
        children: parent name (``"root"`` or a bone) -> child names, in file order.
        source: the file it came from.
    """

    name: str
    length_unit: float
    mm_per_unit: float
    angle_unit: str
    root_order: tuple[str, ...]
    root_axis: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    bones: dict[str, AsfBone]
    children: dict[str, tuple[str, ...]]
    source: str = ""
    bone_names: tuple[str, ...] = field(init=False)
    parents: np.ndarray = field(init=False)

    def __post_init__(self):
        order, parents = [ROOT], [-1]
        stack = [(ROOT, c) for c in reversed(self.children.get(ROOT, ()))]
        while stack:  # depth first, children in file order: parents precede children
            parent, name = stack.pop()
            parents.append(order.index(parent))
            order.append(name)
            stack.extend((name, c) for c in reversed(self.children.get(name, ())))
        object.__setattr__(self, "bone_names", tuple(order))
        object.__setattr__(self, "parents", np.asarray(parents, dtype=np.int64))

    def rest_positions(self) -> np.ndarray:
        """Joint positions ``[B, 3]`` (mm) with every degree of freedom at zero."""
        motion = {n: np.zeros((1, len(b.dof))) for n, b in self.bones.items() if b.dof}
        return _forward_kinematics(self, np.zeros((1, len(self.root_order))), motion)[0]


@dataclass(frozen=True)
class MotionClip:
    """Joint positions of an AMC clip.

    Attributes:
        positions: ``[F, B, 3]`` float64 mm: the root, then the end of every bone, in
            ``bone_names`` order (y up unless converted with :meth:`z_up`).
        bone_names: ``B`` names, ``"root"`` first, parents before children.
        parents: ``[B]`` index of each bone's parent, -1 for the root.
        frame_numbers: ``[F]`` the AMC frame numbers.
        fps: frames per second (120 for CMU).
        up_axis: ``"y"`` or ``"z"``.
        source: the AMC file.
    """

    positions: np.ndarray
    bone_names: tuple[str, ...]
    parents: np.ndarray
    frame_numbers: np.ndarray
    fps: float
    up_axis: str = "y"
    source: str = ""

    @property
    def num_frames(self) -> int:
        return len(self.positions)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def z_up(self) -> MotionClip:
        """The clip in a z-up world (:data:`Y_UP_TO_Z_UP`); a no-op if it already is."""
        if self.up_axis == "z":
            return self
        return replace(self, positions=self.positions @ Y_UP_TO_Z_UP.T, up_axis="z")


def _axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotations ``[..., 3, 3]`` by ``angle [...]`` (rad) about world axis ``X``/``Y``/``Z``."""
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    rows = {
        "X": ((one, zero, zero), (zero, c, -s), (zero, s, c)),
        "Y": ((c, zero, s), (zero, one, zero), (-s, zero, c)),
        "Z": ((c, -s, zero), (s, c, zero), (zero, zero, one)),
    }[axis]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def _euler(angles: np.ndarray, order: str) -> np.ndarray:
    """``angles [..., k]`` (rad) about the axes of ``order`` (first applied first)."""
    out = np.broadcast_to(np.eye(3), (*angles.shape[:-1], 3, 3))
    for i, axis in enumerate(order):
        out = _axis_rotation(axis, angles[..., i]) @ out
    return out


def _forward_kinematics(
    skeleton: AsfSkeleton, root: np.ndarray, motion: dict[str, np.ndarray]
) -> np.ndarray:
    """Positions ``[F, B, 3]`` (mm) from root channels ``[F, C]`` and bone dof ``[F, k]`` (rad)."""
    n_frames = len(root)
    channel = {c: root[:, i] for i, c in enumerate(skeleton.root_order)}
    zeros = np.zeros(n_frames)
    translation = np.stack([channel.get(f"T{a}", zeros) for a in "XYZ"], axis=-1)
    rot_axes = "".join(c[1] for c in skeleton.root_order if c.startswith("R"))
    rot_angles = np.stack([channel[f"R{a}"] for a in rot_axes], axis=-1) if rot_axes else None
    C = _euler(skeleton.root_orientation, skeleton.root_axis)
    M = _euler(rot_angles, rot_axes) if rot_axes else np.broadcast_to(np.eye(3), (n_frames, 3, 3))
    global_rot = {ROOT: C @ M @ C.T}
    scale = skeleton.mm_per_unit
    positions = np.empty((n_frames, len(skeleton.bone_names), 3))
    positions[:, 0] = (skeleton.root_position + translation) * scale
    for b, name in enumerate(skeleton.bone_names[1:], start=1):
        bone = skeleton.bones[name]
        parent = skeleton.bone_names[skeleton.parents[b]]
        C = _euler(bone.axis, bone.axis_order)
        if bone.dof:
            order = "".join(_ROTATION_DOFS[d] for d in bone.dof)
            local = C @ _euler(motion[name], order) @ C.T
        else:
            local = np.broadcast_to(np.eye(3), (n_frames, 3, 3))
        rot = global_rot[parent] @ local
        global_rot[name] = rot
        offset = rot @ (bone.direction * bone.length * scale)
        positions[:, b] = positions[:, skeleton.parents[b]] + offset
    return positions
