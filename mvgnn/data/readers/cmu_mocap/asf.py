"""Reading an Acclaim ASF skeleton: :func:`read_asf` (the format: see
:mod:`mvgnn.data.readers.cmu_mocap`).
"""

from __future__ import annotations

import os
import re

import numpy as np

from mvgnn.data.readers._common import read_user_text
from mvgnn.data.readers.cmu_mocap.skeleton import (
    _ROTATION_DOFS,
    INCH_MM,
    ROOT,
    AsfBone,
    AsfSkeleton,
)
from mvgnn.data.readers.errors import ReaderError

_LIMIT = re.compile(r"\(\s*([^\s()]+)\s+([^\s()]+)\s*\)")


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
