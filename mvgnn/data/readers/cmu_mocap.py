"""CMU motion capture (mocap.cs.cmu.edu) in Acclaim ASF (skeleton) / AMC (motion) form.

ASF: ``:units`` (``length`` 0.45 in CMU files: a file length unit is ``1 / length`` inch, so
mm = value / length * 25.4), ``:root`` (``order`` of the AMC root channels, ``axis`` order,
``position``, ``orientation``), ``:bonedata`` (per bone: ``direction`` - unit vector in world
axes at the rest pose - ``length``, ``axis`` - three angles and their order, giving the bone's
local frame ``C`` - ``dof`` and ``limits``) and ``:hierarchy`` (parent -> children).
AMC: a header, then per frame its number and one line per bone with degrees of freedom, the
values in the bone's ``dof`` order (the root's in its ``order``), at 120 fps for CMU.

Forward kinematics (Acclaim convention, column vectors): a bone's local rotation is
``L = C M C^T`` with ``M`` its ``dof`` rotations composed in their listed order (``rx ry rz``
-> ``Rz Ry Rx``) and ``C`` likewise from ``axis``; its global rotation ``G = G_parent L``;
its end ``p = p_parent + length * G direction``. The root sits at ``position + (TX, TY,
TZ)``. Positions come out in the data's world axes: **y up**, the ground near ``y = 0``;
:data:`Y_UP_TO_Z_UP` / :meth:`MotionClip.z_up` turn them into a z-up world.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field, replace

import numpy as np

from mvgnn.data.readers._common import read_user_text
from mvgnn.data.readers.errors import ReaderError

__all__ = ["Y_UP_TO_Z_UP", "AsfBone", "AsfSkeleton", "MotionClip", "read_amc", "read_asf"]

INCH_MM = 25.4
CMU_FPS = 120.0
ROOT = "root"

#: Rotation y-up -> z-up world, on column vectors: ``(x, y, z) -> (x, -z, y)``.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_ROTATION_DOFS = {"rx": "X", "ry": "Y", "rz": "Z"}
_LIMIT = re.compile(r"\(\s*([^\s()]+)\s+([^\s()]+)\s*\)")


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


# --- ASF ------------------------------------------------------------------------------------
def _read_lines(path) -> list[str]:
    return read_user_text(path, "mocap", encoding="latin-1").splitlines()


def _floats(tokens: list[str], n: int, path, lineno: int, what: str) -> np.ndarray:
    if len(tokens) < n:
        raise ReaderError(f"{path}: line {lineno}: {what}: {len(tokens)} value(s), expected {n}")
    try:
        values = np.array([float(t) for t in tokens[:n]])
    except ValueError:
        raise ReaderError(f"{path}: line {lineno}: {what}: {tokens[:n]} are not numbers") from None
    if not np.isfinite(values).all():
        raise ReaderError(f"{path}: line {lineno}: {what}: NaN or infinite value")
    return values


def _axis_order(token: str, path, lineno: int, what: str) -> str:
    order = token.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ReaderError(f"{path}: line {lineno}: {what}: axis order {token!r}, expected e.g. XYZ")
    return order


def read_asf(path: str | os.PathLike) -> AsfSkeleton:
    """Parse an Acclaim ASF skeleton; :class:`ReaderError` names the line of any fault."""
    lines = _read_lines(path)
    sections: dict[str, list[tuple[int, list[str]]]] = {}
    current = None
    for lineno, line in enumerate(lines, 1):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        if tokens[0].startswith(":"):
            current = tokens[0][1:].lower()
            sections.setdefault(current, [])
            if len(tokens) > 1:  # ":name VICON", ":version 1.10"
                sections[current].append((lineno, tokens[1:]))
            continue
        if current is None:
            raise ReaderError(f"{path}: line {lineno}: text before the first ':section'")
        sections[current].append((lineno, tokens))
    for required in ("root", "bonedata", "hierarchy"):
        if required not in sections:
            raise ReaderError(f"{path}: no ':{required}' section, expected one (truncated file?)")

    units = {t[0].lower(): (n, t[1:]) for n, t in sections.get("units", []) if t}
    length_unit = 1.0
    if "length" in units:
        n, rest = units["length"]
        length_unit = float(_floats(rest, 1, path, n, ":units length")[0])
        if length_unit <= 0:
            raise ReaderError(f"{path}: line {n}: :units length {length_unit}, expected > 0")
    angle_unit = "deg"
    if "angle" in units:
        n, rest = units["angle"]
        angle_unit = rest[0].lower() if rest else ""
        if angle_unit not in ("deg", "rad"):
            raise ReaderError(f"{path}: line {n}: :units angle {rest}, expected deg or rad")
    to_rad = np.pi / 180.0 if angle_unit == "deg" else 1.0

    root = {t[0].lower(): (n, t[1:]) for n, t in sections["root"]}
    for key in ("order", "axis"):
        if key not in root:
            raise ReaderError(f"{path}: :root has no '{key}' line")
    n, order = root["order"]
    root_order = tuple(c.upper() for c in order)
    allowed = {"TX", "TY", "TZ", "RX", "RY", "RZ"}
    if not root_order or not set(root_order) <= allowed or len(set(root_order)) != len(root_order):
        raise ReaderError(
            f"{path}: line {n}: root order {order}, expected channels of {sorted(allowed)}"
        )
    n, axis = root["axis"]
    root_axis = _axis_order(axis[0] if axis else "", path, n, "root axis")
    position = np.zeros(3)
    orientation = np.zeros(3)
    if "position" in root:
        position = _floats(root["position"][1], 3, path, root["position"][0], "root position")
    if "orientation" in root:
        n, rest = root["orientation"]
        orientation = _floats(rest, 3, path, n, "root orientation") * to_rad

    bones = _parse_bonedata(sections["bonedata"], path, to_rad)
    children = _parse_hierarchy(sections["hierarchy"], bones, path)
    name = " ".join(sections["name"][0][1]) if sections.get("name") else ""
    return AsfSkeleton(
        name=name,
        length_unit=length_unit,
        mm_per_unit=INCH_MM / length_unit,
        angle_unit=angle_unit,
        root_order=root_order,
        root_axis=root_axis,
        root_position=position,
        root_orientation=orientation,
        bones=bones,
        children=children,
        source=os.fspath(path),
    )


def _parse_bonedata(entries, path, to_rad: float) -> dict[str, AsfBone]:
    bones: dict[str, AsfBone] = {}
    block: dict | None = None
    pending_limits = 0
    begin_line = 0
    for lineno, tokens in entries:
        key = tokens[0].lower()
        if pending_limits:
            pairs = _LIMIT.findall(" ".join(tokens))
            if pairs:
                block["limits"].extend(pairs)
                pending_limits -= len(pairs)
                continue
            name = block["name"][1][0] if block.get("name", (0, []))[1] else "?"
            raise ReaderError(
                f"{path}: line {lineno}: bone {name!r}: {pending_limits} limit pair(s) "
                f"missing, expected '(low high)'"
            )
        if key == "begin":
            if block is not None:
                raise ReaderError(
                    f"{path}: line {lineno}: 'begin' inside the bone begun on line {begin_line}"
                )
            block, begin_line = {"limits": [], "line": lineno}, lineno
            continue
        if block is None:
            raise ReaderError(
                f"{path}: line {lineno}: {tokens[0]!r} outside a begin/end bone block"
            )
        if key == "end":
            bone = _make_bone(block, path, to_rad)
            if bone.name in bones or bone.name == ROOT:
                raise ReaderError(f"{path}: line {begin_line}: bone name {bone.name!r} repeats")
            bones[bone.name] = bone
            block = None
        elif key == "limits":
            n_dof = len(block["dof"][1]) if "dof" in block else 0
            pairs = _LIMIT.findall(" ".join(tokens[1:]))
            block["limits"].extend(pairs)
            pending_limits = n_dof - len(pairs)
            if pending_limits < 0:
                raise ReaderError(f"{path}: line {lineno}: more limits than the {n_dof} dof")
        else:
            block[key] = (lineno, tokens[1:])
    if block is not None:
        raise ReaderError(f"{path}: bone begun on line {begin_line} has no 'end' (truncated file?)")
    if not bones:
        raise ReaderError(f"{path}: :bonedata has no bones")
    return bones


def _make_bone(block: dict, path, to_rad: float) -> AsfBone:
    where = f"{path}: line {block['line']}"
    for key in ("name", "direction", "length"):
        if key not in block:
            raise ReaderError(f"{where}: bone block has no '{key}'")
    name = block["name"][1][0] if block["name"][1] else ""
    n, rest = block["direction"]
    direction = _floats(rest, 3, path, n, f"bone {name!r} direction")
    norm = np.linalg.norm(direction)
    if norm < 1e-9:
        raise ReaderError(
            f"{path}: line {n}: bone {name!r} direction is zero, expected a unit vector"
        )
    n, rest = block["length"]
    length = float(_floats(rest, 1, path, n, f"bone {name!r} length")[0])
    if length < 0:
        raise ReaderError(f"{path}: line {n}: bone {name!r} length {length} < 0")
    axis, axis_order = np.zeros(3), "XYZ"
    if "axis" in block:
        n, rest = block["axis"]
        axis = _floats(rest, 3, path, n, f"bone {name!r} axis") * to_rad
        if len(rest) < 4:
            raise ReaderError(
                f"{path}: line {n}: bone {name!r} axis has no order, expected e.g. XYZ"
            )
        axis_order = _axis_order(rest[3], path, n, f"bone {name!r} axis")
    dof: tuple[str, ...] = ()
    if "dof" in block:
        n, rest = block["dof"]
        dof = tuple(d.lower() for d in rest)
        bad = [d for d in dof if d not in _ROTATION_DOFS]
        if bad or len(set(dof)) != len(dof):
            raise ReaderError(
                f"{path}: line {n}: bone {name!r} dof {list(rest)}: only distinct rx, ry, rz "
                f"are supported"
            )
    try:
        limits = tuple((float(lo) * to_rad, float(hi) * to_rad) for lo, hi in block["limits"])
    except ValueError:
        raise ReaderError(
            f"{where}: bone {name!r} limits {block['limits']} are not numbers"
        ) from None
    if len(limits) not in (0, len(dof)):
        raise ReaderError(f"{where}: bone {name!r} has {len(limits)} limits for {len(dof)} dof")
    try:
        bone_id = int(block["id"][1][0]) if "id" in block else -1
    except (ValueError, IndexError):
        raise ReaderError(f"{path}: line {block['id'][0]}: bone id is not an integer") from None
    return AsfBone(
        id=bone_id,
        name=name,
        direction=direction / norm,
        length=length,
        axis=axis,
        axis_order=axis_order,
        dof=dof,
        limits=limits,
    )


def _parse_hierarchy(entries, bones: dict[str, AsfBone], path) -> dict[str, tuple[str, ...]]:
    children: dict[str, tuple[str, ...]] = {}
    parent_of: dict[str, str] = {}
    started = ended = False
    for lineno, tokens in entries:
        key = tokens[0].lower()
        if key == "begin":
            started = True
            continue
        if key == "end":
            ended = True
            break
        if not started:
            raise ReaderError(f"{path}: line {lineno}: :hierarchy lines must follow 'begin'")
        parent, kids = tokens[0], tokens[1:]
        for name in (parent, *kids):
            if name != ROOT and name not in bones:
                raise ReaderError(f"{path}: line {lineno}: hierarchy names unknown bone {name!r}")
        for kid in kids:
            if kid in parent_of or kid == ROOT:
                raise ReaderError(f"{path}: line {lineno}: bone {kid!r} has a second parent")
            parent_of[kid] = parent
        children[parent] = children.get(parent, ()) + tuple(kids)
    if not ended:
        raise ReaderError(f"{path}: :hierarchy has no 'end' (truncated file?)")
    reached, stack = set(), [ROOT]
    while stack:
        name = stack.pop()
        reached.add(name)
        stack.extend(children.get(name, ()))
    orphans = [b for b in bones if b not in reached]
    if orphans:
        raise ReaderError(f"{path}: bones {orphans} are not connected to the root in :hierarchy")
    return children


# --- AMC -----------------------------------------------------------------------------------
def read_amc(path: str | os.PathLike, skeleton: AsfSkeleton, *, fps: float = CMU_FPS) -> MotionClip:
    """Parse an AMC motion of ``skeleton`` and run forward kinematics.

    Every frame must give every bone that has degrees of freedom (and the root) exactly
    once, with as many values as its ``dof``; a truncated or malformed file raises
    :class:`ReaderError` naming the line and the frame.
    """
    lines = _read_lines(path)
    widths = {ROOT: len(skeleton.root_order)}
    widths.update({n: len(b.dof) for n, b in skeleton.bones.items() if b.dof})
    rows: dict[str, list[list[str]]] = {n: [] for n in widths}
    row_lines: dict[str, list[int]] = {n: [] for n in widths}
    frame_numbers: list[int] = []
    frame_lines: list[int] = []
    angle_unit = skeleton.angle_unit
    seen: set[str] = set()

    def close_frame():
        if frame_numbers and len(seen) != len(widths):
            missing = sorted(set(widths) - seen)
            raise ReaderError(
                f"{path}: line {frame_lines[-1]}: frame {frame_numbers[-1]} lacks bone(s) "
                f"{missing} (truncated file?)"
            )
        seen.clear()

    for lineno, line in enumerate(lines, 1):
        tokens = line.split()
        if not tokens:
            continue
        head = tokens[0]
        if not frame_numbers and (head.startswith("#") or head.startswith(":")):
            if head.upper() == ":RADIANS":
                angle_unit = "rad"
            elif head.upper() == ":DEGREES":
                angle_unit = "deg"
            continue
        if len(tokens) == 1 and head.isdigit():
            close_frame()
            number = int(head)
            if frame_numbers and number != frame_numbers[-1] + 1:
                expected = frame_numbers[-1] + 1
                raise ReaderError(
                    f"{path}: line {lineno}: frame number {number}, expected {expected}"
                )
            frame_numbers.append(number)
            frame_lines.append(lineno)
            continue
        if not frame_numbers:
            raise ReaderError(f"{path}: line {lineno}: {head!r} before the first frame number")
        width = widths.get(head)
        if width is None:
            known = "unknown bone" if head not in skeleton.bones else "bone without dof"
            raise ReaderError(f"{path}: line {lineno}: frame {frame_numbers[-1]}: {known} {head!r}")
        if head in seen:
            raise ReaderError(
                f"{path}: line {lineno}: frame {frame_numbers[-1]}: bone {head!r} repeats"
            )
        if len(tokens) - 1 != width:
            raise ReaderError(
                f"{path}: line {lineno}: frame {frame_numbers[-1]}: bone {head!r} has "
                f"{len(tokens) - 1} value(s), expected {width}"
            )
        seen.add(head)
        rows[head].append(tokens[1:])
        row_lines[head].append(lineno)
    if not frame_numbers:
        raise ReaderError(f"{path}: no frames")
    close_frame()

    to_rad = np.pi / 180.0 if angle_unit == "deg" else 1.0
    values = {n: _to_array(rows[n], row_lines[n], path, n, frame_numbers) for n in widths}
    root = values.pop(ROOT)
    rot = [i for i, c in enumerate(skeleton.root_order) if c.startswith("R")]
    root = root.copy()
    root[:, rot] *= to_rad
    motion = {n: v * to_rad for n, v in values.items()}
    positions = _forward_kinematics(skeleton, root, motion)
    return MotionClip(
        positions=positions,
        bone_names=skeleton.bone_names,
        parents=skeleton.parents,
        frame_numbers=np.asarray(frame_numbers, dtype=np.int64),
        fps=float(fps),
        source=os.fspath(path),
    )


def _to_array(rows, lines, path, bone, frame_numbers) -> np.ndarray:
    try:
        array = np.array(rows, dtype=np.float64)
    except ValueError:
        array = None
    if array is not None and np.isfinite(array).all():
        return array
    for f, row in enumerate(rows):  # slow path, only to name the faulty line
        try:
            ok = np.isfinite(np.array(row, dtype=np.float64)).all()
        except ValueError:
            ok = False
        if not ok:
            raise ReaderError(
                f"{path}: line {lines[f]}: frame {frame_numbers[f]}: bone {bone!r} values "
                f"{row} are not finite numbers"
            )
    raise AssertionError("unreachable")


# --- forward kinematics -------------------------------------------------------------------------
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
