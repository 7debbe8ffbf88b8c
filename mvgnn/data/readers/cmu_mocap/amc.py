"""Reading an Acclaim AMC motion of an ASF skeleton: :func:`read_amc` (the format: see
:mod:`mvgnn.data.readers.cmu_mocap`).
"""

from __future__ import annotations

import os

import numpy as np

from mvgnn.data.readers.cmu_mocap.asf import _read_lines
from mvgnn.data.readers.cmu_mocap.skeleton import (
    CMU_FPS,
    ROOT,
    AsfSkeleton,
    MotionClip,
    _forward_kinematics,
)
from mvgnn.data.readers.errors import ReaderError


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
