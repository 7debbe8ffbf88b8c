"""Shelf / Campus ground truth ``actorsGT.mat`` (Belagiannis et al.) and its ``.npy`` copies.

``actorsGT.mat`` (MATLAB v5) holds ``actor3D``: a ``1 x A`` cell array, one cell per actor,
each an ``F x 1`` cell array of per-frame ``14 x 3`` matrices in metres (Shelf/Campus 14
joints), an empty matrix where the actor is absent.

``actorsGT.npy`` files are numpy dumps of the same cells, ``[A, F]`` (an object array of
per-frame arrays, as VoxelPose's conversion writes it) or ``[A, F, 14, 3]`` float (when every
kept actor is present in every frame). They carry no actor ids: the first axis is the
position in the file. In mmpose's Shelf/Campus test fixtures the absent actors were dropped,
so position ``i`` is the ``i``-th actor *present* in the ``.mat``.
"""

from __future__ import annotations

import os
import struct
import zlib

import numpy as np

from mvgnn.data.readers import _common
from mvgnn.data.readers._common import open_user_file, read_npy_header, size_text
from mvgnn.data.readers._safe_pickle import safe_load
from mvgnn.data.readers.errors import ReaderError

__all__ = ["read_actors_gt"]

M_TO_MM = 1000.0
JOINTS = 14


def read_actors_gt(path: str | os.PathLike) -> list[dict[int, np.ndarray]]:
    """Per-frame ground truth of ``actorsGT.mat`` or ``actorsGT.npy``.

    Returns one dict per frame (frame ``k`` of the file at index ``k``): actor -> joints
    ``[14, 3]`` float64 in mm; absent actors are left out. For ``.mat`` the actor key is
    its index in ``actor3D``; for ``.npy`` it is the position in the array (see the module
    docstring).
    """
    suffix = os.fspath(path).lower().rsplit(".", 1)[-1]
    if suffix == "mat":
        cells = _mat_cells(path)
    elif suffix == "npy":
        cells = _npy_cells(path)
    else:
        raise ReaderError(f"{path}: expected an actorsGT .mat or .npy file")
    n_frames = {len(frames) for frames in cells}
    if len(n_frames) > 1:
        counts = [len(frames) for frames in cells]
        raise ReaderError(f"{path}: actors have different frame counts {counts}, expected equal")
    frames: list[dict[int, np.ndarray]] = [{} for _ in range(n_frames.pop() if cells else 0)]
    for actor, actor_frames in enumerate(cells):
        for f, value in enumerate(actor_frames):
            joints = _joints(value, path, actor, f)
            if joints is not None:
                frames[f][actor] = joints
    return frames


def _joints(value, path, actor: int, frame: int) -> np.ndarray | None:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ReaderError(f"{path}: actor {actor}, frame {frame}: not a numeric matrix") from None
    if array.size == 0:
        return None
    if array.shape != (JOINTS, 3):
        raise ReaderError(
            f"{path}: actor {actor}, frame {frame}: shape {array.shape}, expected (14, 3) "
            f"(metres) or an empty cell"
        )
    if not np.isfinite(array).all():
        raise ReaderError(f"{path}: actor {actor}, frame {frame}: NaN or infinite coordinate")
    return array * M_TO_MM


def _mat_cells(path) -> list[list]:
    import scipy.io  # here, not at module level: scipy.io costs ~0.2 s to import

    with open_user_file(path, "ground truth") as f:
        try:
            _check_unpacked_size(f, path)
            f.seek(0)
            mat = scipy.io.loadmat(f)
        except ReaderError:
            raise
        except Exception as err:  # scipy raises many types (OSError, ValueError, struct.error)
            raise ReaderError(
                f"{path}: not a readable MATLAB file ({type(err).__name__}: {err}); truncated?"
            ) from None
    if "actor3D" not in mat:
        keys = sorted(k for k in mat if not k.startswith("__"))
        raise ReaderError(f"{path}: no variable 'actor3D' (has {keys})")
    actors = mat["actor3D"]
    if actors.dtype != object or actors.ndim != 2 or 1 not in actors.shape:
        raise ReaderError(
            f"{path}: key 'actor3D' is a {actors.dtype} array of shape {actors.shape}, "
            f"expected a 1 x A cell array"
        )
    cells = []
    for a, actor in enumerate(actors.ravel()):
        if not isinstance(actor, np.ndarray) or actor.dtype != object:
            raise ReaderError(
                f"{path}: actor3D{{{a + 1}}} (actor {a}): expected an F x 1 cell array of frames"
            )
        cells.append(list(actor.ravel()))
    return cells


def _check_unpacked_size(f, path) -> None:
    """Raise :class:`ReaderError` if the compressed variables of a MATLAB v5 file ``f``
    unpack to more than ``FILE_LIMITS["ground truth"]`` bytes (scipy unpacks each whole):
    the unpacked data are counted, never kept. Other versions are left to scipy."""
    limit = _common.FILE_LIMITS["ground truth"]
    header = f.read(128)
    order = {b"IM": "<", b"MI": ">"}.get(header[126:128])
    if len(header) < 128 or order is None:
        return
    total = 0
    while len(tag := f.read(8)) == 8:
        kind, count = struct.unpack(order + "II", tag)
        if kind >> 16:  # small data element: the data sit in the tag
            continue
        if kind != 15:  # not miCOMPRESSED
            f.seek(count, os.SEEK_CUR)
            continue
        unpack = zlib.decompressobj()
        left = count
        while left > 0 and not unpack.eof:
            chunk = f.read(min(left, 1 << 20))
            if not chunk:
                break
            left -= len(chunk)
            while chunk and not unpack.eof:
                total += len(unpack.decompress(chunk, 1 << 22))
                chunk = unpack.unconsumed_tail
                if total > limit:
                    raise ReaderError(
                        f"{path}: its compressed variables unpack to more than "
                        f"{size_text(limit)}, over the limit for a ground-truth file "
                        "(FILE_LIMITS['ground truth'] in mvgnn.data.readers._common)"
                    )
        f.seek(left, os.SEEK_CUR)


def _npy_cells(path) -> list[list]:
    try:
        with open_user_file(path, "ground truth") as f:
            dtype = read_npy_header(f, path, os.fstat(f.fileno()).st_size)
            if dtype.hasobject:
                # numpy stores object arrays as a pickle after the header; unpickle it with
                # the restricted unpickler rather than np.load(allow_pickle=True).
                array = np.asarray(safe_load(f, str(path)))
            else:
                f.seek(0)
                array = np.load(f, allow_pickle=False)
    except ReaderError:
        raise
    except OSError as err:
        raise ReaderError(f"{path}: cannot be read ({err})") from None
    except ValueError as err:
        raise ReaderError(f"{path}: not a readable .npy file ({err}); truncated?") from None
    if array.dtype == object:
        if array.ndim == 3 and array.shape[2] == 1:  # [A, F, 1] cells, as MATLAB nests them
            array = array[:, :, 0]
        if array.ndim != 2:
            raise ReaderError(
                f"{path}: object array of shape {array.shape}, expected [actors, frames]"
            )
        return [list(row) for row in array]
    if array.ndim != 4 or array.shape[2:] != (JOINTS, 3):
        raise ReaderError(
            f"{path}: array of shape {array.shape}, expected [actors, frames, 14, 3] (metres)"
        )
    return [list(row) for row in array]
