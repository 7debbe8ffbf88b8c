"""A pose bank's file: :func:`save_pose_bank` (a byte-reproducible ``.npz``) and
:func:`load_pose_bank` (within the readers' limits, the format and conventions checked).
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from mvgnn.data.pose_bank.bank import (
    _SKELETON,
    JOINTS,
    SHIPPED_POSE_BANK,
    PoseBank,
    PoseBankError,
)

__all__ = [
    "load_pose_bank",
    "save_pose_bank",
]

# A zip entry's timestamp would otherwise be "now": fixed, so a rebuild is byte-identical.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def save_pose_bank(bank: PoseBank, path: str | os.PathLike) -> Path:
    """Write ``bank`` as a compressed ``.npz`` (``poses``, ``sources``, ``joints``,
    ``metadata`` as JSON) that ``np.load(..., allow_pickle=False)`` reads; the same bank
    gives the same bytes (fixed zip timestamps)."""
    path = Path(path)
    arrays = {
        "poses": bank.poses,
        "sources": np.asarray(bank.sources, dtype=np.str_),
        "joints": np.asarray(bank.joints),
        "metadata": np.asarray(json.dumps(bank.metadata, sort_keys=True)),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for key, value in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, value, allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, buffer.getvalue(), compresslevel=9)
    return path


def _check_unpacked_size(f, path) -> None:
    """Raise ``ReaderError`` if the members of the ``.npz`` ``f`` unpack to more than
    ``FILE_LIMITS["pose bank"]`` bytes, or one's ``.npy`` header declares an array larger
    than the member (numpy allocates the declared shape first). A file that is no zip is
    left to ``np.load``."""
    from mvgnn.data.readers._common import FILE_LIMITS, read_npy_header, size_text
    from mvgnn.data.readers.errors import ReaderError

    try:
        archive = zipfile.ZipFile(f)
    except zipfile.BadZipFile:
        return
    with archive:
        members = archive.infolist()
        unpacked = sum(m.file_size for m in members)
        limit = FILE_LIMITS["pose bank"]
        if unpacked > limit:
            raise ReaderError(
                f"{path}: unpacks to {size_text(unpacked)}, over the "
                f"{size_text(limit)} limit for a pose bank (FILE_LIMITS['pose bank'] "
                "in mvgnn.data.readers._common)"
            )
        for member in members:
            if member.filename.endswith(".npy"):
                with archive.open(member) as entry:
                    where = f"{path}: {member.filename}"
                    read_npy_header(entry, where, member.file_size, unreadable_ok=True)


def _scalar_string(value: np.ndarray, path, key: str) -> str:
    if value.ndim != 0 or value.dtype.kind != "U":
        raise PoseBankError(f"{path}: {key} is {value.dtype} {value.shape}, expected one string")
    return str(value[()])


def load_pose_bank(path: str | os.PathLike | None = None) -> PoseBank:
    """Read a bank written by :func:`save_pose_bank`; the shipped one if ``path`` is None.

    Raises:
        FileNotFoundError: the file does not exist.
        PoseBankError: a key is missing, or an array breaks the format or the conventions
            (the message names the file and the field).
    """
    path = SHIPPED_POSE_BANK if path is None else Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"{path}: no pose bank there (rebuild the shipped one with "
            f"experiments/build_pose_bank.py)"
        )
    from mvgnn.data.readers import _common  # here: the readers import torch
    from mvgnn.data.readers.errors import ReaderError

    try:
        with _common.open_user_file(path, "pose bank") as f:
            _check_unpacked_size(f, path)
            f.seek(0)
            with np.load(f, allow_pickle=False) as data:
                missing = [k for k in ("poses", "sources", "joints", "metadata") if k not in data]
                if missing:
                    raise PoseBankError(f"{path}: keys {missing} missing, expected a pose bank")
                poses = data["poses"]
                sources = data["sources"].tolist()
                joints = _scalar_string(data["joints"], path, "joints")
                metadata = json.loads(_scalar_string(data["metadata"], path, "metadata"))
    except ReaderError as err:
        raise PoseBankError(str(err)) from None
    except (OSError, zipfile.BadZipFile, ValueError, MemoryError, RecursionError) as err:
        if isinstance(err, PoseBankError):
            raise
        raise PoseBankError(f"{path}: not a readable pose bank ({err})") from None
    if joints != JOINTS:
        raise PoseBankError(f"{path}: joints {joints!r}, expected {JOINTS!r}")
    if poses.dtype != np.float32:
        raise PoseBankError(f"{path}: poses are {poses.dtype}, expected float32")
    if poses.ndim != 3 or poses.shape[1:] != (_SKELETON.num_joints, 3):
        raise PoseBankError(f"{path}: poses have shape {poses.shape}, expected [N, 15, 3]")
    if not isinstance(sources, list) or len(sources) != len(poses):
        raise PoseBankError(f"{path}: sources do not give one string per pose")
    try:
        return PoseBank(poses, sources, metadata)
    except PoseBankError as err:
        raise PoseBankError(f"{path}: {err}") from None
