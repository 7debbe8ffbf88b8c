"""The one door trained modules come in by: :func:`load_module`.

Every checkpoint setting (``mmg_checkpoint``, ``refiner_checkpoint``, ``prg_checkpoint``, an
estimator's ``checkpoint``, mvgnn-bench's ``volumetric_detector``) is loaded here, and
mvgnn-train's ``ckpt_path`` is checked here (:func:`resume_checkpoint`) before Lightning
resumes from it. A checkpoint is a local regular file or a shipped name (``shipped``: the
stage's packaged module, ``shipped:NAME``: :data:`mvgnn.assets.SHIPPED_CHECKPOINTS`):

* a value with a URL scheme (``http://``, ``s3://``, ``file://``, ...) is refused before any
  network or file access. Lightning's own loader fetches ``http(s)`` paths and unpickles them
  in full (``weights_only=False``: a hostile file runs code) and opens other URLs through
  fsspec;
* a path that is not a regular file (missing, a folder, a FIFO, a device) is refused from its
  ``stat``, unopened, and so is a file over :data:`MAX_BYTES`;
* the file is read once into memory and unpickled with ``torch.load(weights_only=True)``:
  tensors and plain values only (:data:`SAFE_GLOBALS` lists the other types allowed: none);
* the module is built by Lightning's ``load_from_checkpoint`` from those bytes in memory (so
  exactly as from the file, and never from a path it could fetch again), after the class the
  checkpoint holds was checked against the one expected (:func:`module_class`).

Every refusal is a :class:`CheckpointError` (a ``ValueError``) naming the setting and the file.
"""

from __future__ import annotations

import io
import os
import pickle
import re
import stat
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from mvgnn.legacy_checkpoints import is_legacy, upgraded

__all__ = [
    "MAX_BYTES",
    "MODULE_KEY",
    "SAFE_GLOBALS",
    "CheckpointError",
    "checkpoint_file",
    "load_module",
    "module_class",
    "read_checkpoint",
    "record_module",
    "resume_checkpoint",
    "shipped_checkpoint",
]

#: The largest checkpoint read (bytes): the shipped ones are under 4 MB, a training run's a
#: few times that; anything this large is not one of ours.
MAX_BYTES = 2 * 1024**3

#: The types beyond tensors and plain values (dict, list, tuple, str, numbers, None) that a
#: checkpoint may hold. None is needed: every shipped checkpoint, and the ``last.ckpt`` of
#: ``mvgnn-train`` for every model config (optimiser and scheduler states, loops, the
#: callbacks' states, :class:`mvgnn.callbacks.RandomStateCheckpoint`'s random states, which
#: it stores as tensors and lists for this reason) loads with this empty list
#: (``tests/test_checkpoints.py``). Add a type here only if its unpickling runs no code of
#: the file's choosing.
SAFE_GLOBALS: tuple[type, ...] = ()

#: The checkpoint entry where mvgnn's modules record their class (:func:`record_module`).
MODULE_KEY = "mvgnn_module"

# The class of a checkpoint saved before MODULE_KEY existed, told by system hyperparameters
# that only that class takes (the network's settings are in its ``net``, and a CRG and an
# MLP-Baseline are one class). The shipped checkpoints record their class
# (experiments/convert_checkpoints.py).
_HPARAMS_OF = {
    "mvgnn.models.mmg.MMGModule": ("matcher", "symmetric_distance", "balanced_bce"),
    "mvgnn.models.crg.CRGModule": ("queries_per_frame", "positive_sigma"),
    "mvgnn.models.prg.PRGModule": ("initial_estimator", "confidence_sigma", "offset_scale"),
    "mvgnn.models.volumetric.VolumetricPoseModule": ("cube_size", "softmax_beta"),
    "mvgnn.models.volumetric_detector.VolumetricPersonDetector": ("max_people", "nms_voxels"),
}

_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")
_SHIPPED = "a shipped name (shipped, shipped:NAME)"


class CheckpointError(ValueError):
    """A checkpoint setting that cannot be loaded; the message names the setting and file."""


def shipped_checkpoint(value: str, default: str, key: str = "checkpoint") -> str:
    """``value`` (the setting ``key``) as a checkpoint path: ``"shipped"`` is the packaged
    ``default`` module, ``"shipped:NAME"`` the packaged module NAME
    (:data:`mvgnn.assets.SHIPPED_CHECKPOINTS`), anything else a path (unchecked: see
    :func:`checkpoint_file`)."""
    value = str(value)
    if value == "shipped" or value.startswith("shipped:"):
        from mvgnn.assets import checkpoint_path

        try:
            return str(checkpoint_path(default if value == "shipped" else value[8:]))
        except KeyError as err:
            raise CheckpointError(f"{key}: {err.args[0]}") from None
    return value


def checkpoint_file(
    value: str | os.PathLike, key: str, *, shipped_default: str | None = None,
    shipped: bool = True,
) -> Path:  # fmt: skip
    """The local file the setting ``key`` names, checked without opening it.

    ``value``: a path, or (``shipped=True``) ``shipped:NAME`` or ``shipped`` (the packaged
    module ``shipped_default``). Raises :class:`CheckpointError` for a URL, a path that is
    not a regular file (missing, a folder, a FIFO, a device, ...), an empty file or one over
    :data:`MAX_BYTES`.
    """
    text = os.fspath(value) if isinstance(value, os.PathLike) else str(value)
    if _URL.match(text):
        kinds = f"a local file or {_SHIPPED}" if shipped else "a local file"
        raise CheckpointError(f"{key}: {text!r} is a URL; a checkpoint is {kinds}")
    if text == "shipped" or text.startswith("shipped:"):
        if not shipped:
            raise CheckpointError(
                f"{key}: {text!r}: a shipped checkpoint holds weights only, no training state "
                "to resume; give the last.ckpt of a run"
            )
        if text == "shipped" and shipped_default is None:
            raise CheckpointError(f"{key}: 'shipped' names no module here; give shipped:NAME")
        text = shipped_checkpoint(text, shipped_default or "", key)
    if not text:
        raise CheckpointError(f"{key}: empty; a checkpoint is a local file or {_SHIPPED}")
    path = Path(text).expanduser()
    try:
        info = path.stat()
    except (FileNotFoundError, NotADirectoryError):
        raise CheckpointError(f"{key}: {path}: no such file") from None
    except OSError as error:
        raise CheckpointError(f"{key}: {path}: {error.strerror or error}") from None
    _check_kind(info, path, key)
    return path


def _check_kind(info: os.stat_result, path: Path, key: str) -> None:
    mode = info.st_mode
    if not stat.S_ISREG(mode):
        kind = (
            "a folder" if stat.S_ISDIR(mode)
            else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode)
            else "not a regular file"
        )  # fmt: skip
        raise CheckpointError(f"{key}: {path} is {kind}, not a checkpoint file")
    if info.st_size > MAX_BYTES:
        raise CheckpointError(
            f"{key}: {path} is {info.st_size} bytes, over the {MAX_BYTES} bytes "
            f"({MAX_BYTES / 2**30:.3g} GiB) a checkpoint may have"
        )
    if info.st_size == 0:
        raise CheckpointError(f"{key}: {path} is not a checkpoint (an empty file)")


def _read_bytes(path: Path, key: str) -> bytes:
    """The file's bytes, read through a descriptor checked again after opening (non-blocking:
    a path swapped for a FIFO since :func:`checkpoint_file` cannot hang the read)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as error:
        raise CheckpointError(f"{key}: {path}: {error.strerror or error}") from None
    with os.fdopen(fd, "rb") as file:
        _check_kind(os.fstat(fd), path, key)
        data = file.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise CheckpointError(f"{key}: {path} grew over {MAX_BYTES} bytes while read")
    if not data:
        raise CheckpointError(f"{key}: {path} is not a checkpoint (an empty file)")
    return data


def _unpickle(data: bytes, path: Path, key: str, map_location) -> Any:
    """``torch.load(weights_only=True)`` of ``data``; a failure names the file and why."""
    try:
        with warnings.catch_warnings(), torch.serialization.safe_globals(list(SAFE_GLOBALS)):
            # A plain pickle of a newer protocol warns before it is refused.
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            return torch.load(io.BytesIO(data), map_location=map_location, weights_only=True)
    except Exception as error:  # torch raises several types for a file that is no checkpoint
        raise CheckpointError(f"{key}: {path} is not a checkpoint ({_why(error, data)})") from None


def _why(error: Exception, data: bytes) -> str:
    text = str(error)
    named = re.search(r"unsupported GLOBAL (\S+?)\.? whose|Unsupported global: GLOBAL (\S+)", text)
    if named:
        name = named.group(1) or named.group(2)
        return (
            f"it holds the Python object {name}, refused: unpickling it could run code; "
            "checkpoints are read as tensors and plain values only"
        )
    if isinstance(error, pickle.UnpicklingError) or "WeightsUnpickler" in text:
        detail = re.search(r"WeightsUnpickler error: \s*(.+?)\s*(?:\n|$)", text)
        return "not a file torch.save wrote" + (f": {detail.group(1)}" if detail else "")
    first = text.strip().split("\n")[0].split(". ")[0].rstrip(".") or type(error).__name__
    if data[:4] == b"PK\x03\x04":
        return f"a torch archive cut short or damaged: {first}"
    if isinstance(error, EOFError):
        return "it ends early"
    return first


def read_checkpoint(
    value: str | os.PathLike, key: str, *, shipped_default: str | None = None,
    map_location: Any = "cpu",
) -> dict:  # fmt: skip
    """The checkpoint the setting ``key`` names (:func:`checkpoint_file`), loaded as tensors
    and plain values (``torch.load(weights_only=True)``) and checked to be a Lightning
    checkpoint (a mapping with a ``state_dict``)."""
    path = checkpoint_file(value, key, shipped_default=shipped_default)
    return _checked(_unpickle(_read_bytes(path, key), path, key, map_location), path, key)


def _checked(checkpoint: Any, path: Path, key: str) -> dict:
    if not isinstance(checkpoint, dict):
        kind = type(checkpoint).__name__
        raise CheckpointError(f"{key}: {path} is not a checkpoint (it holds a {kind})")
    state = checkpoint.get("state_dict")
    if not isinstance(state, Mapping):
        if checkpoint and all(isinstance(v, torch.Tensor) for v in checkpoint.values()):
            why = "bare weights (a state dict) without the module's hyperparameters"
        else:
            why = f"no state_dict; its keys: {sorted(map(str, checkpoint))[:8]}"
        raise CheckpointError(f"{key}: {path} is not a checkpoint ({why})")
    hparams = checkpoint.get("hyper_parameters", {})
    if not isinstance(hparams, Mapping):
        kind = type(hparams).__name__
        raise CheckpointError(f"{key}: {path} is not a checkpoint (hyper_parameters is a {kind})")
    return checkpoint


def _name(cls: type) -> str:
    """The shortest import path of ``cls``: its module's parents are tried first, so a class
    re-exported by its package (``mvgnn.models.crg.CRGModule``, defined in
    ``mvgnn.models.crg.module``) keeps one name when the package's files move."""
    parts = cls.__module__.split(".")
    for end in range(1, len(parts) + 1):
        module = sys.modules.get(".".join(parts[:end]))
        if module is not None and getattr(module, cls.__qualname__, None) is cls:
            return f"{module.__name__}.{cls.__qualname__}"
    return f"{cls.__module__}.{cls.__qualname__}"


def record_module(module, checkpoint: dict) -> None:
    """Record ``module``'s class in ``checkpoint`` (mvgnn's modules do it on every save:
    ``on_save_checkpoint``), for :func:`module_class` to read back."""
    checkpoint[MODULE_KEY] = _name(type(module))


def module_class(checkpoint: Mapping) -> str | None:
    """The qualified name of the class a checkpoint holds: the one recorded on saving
    (:data:`MODULE_KEY`), else, for checkpoints saved before that (the shipped ones), the
    mvgnn module whose own hyperparameters it has; None if neither tells."""
    recorded = checkpoint.get(MODULE_KEY)
    if isinstance(recorded, str) and recorded:
        return recorded
    hparams = checkpoint.get("hyper_parameters") or {}
    told = [name for name, keys in _HPARAMS_OF.items() if any(k in hparams for k in keys)]
    return told[0] if len(told) == 1 else None


def _article(name: str) -> str:
    spoken_vowel = name[:1] in "AEIOU" or (name[:2].isupper() and name[:1] in "FHLMNRSX")
    return "an" if spoken_vowel else "a"


def _check_class(checkpoint: Mapping, expected: type, path: Path, key: str) -> None:
    held = module_class(checkpoint)
    if held is None:
        return  # an older or foreign checkpoint: building it says whether it fits
    fits = {_name(c) for c in expected.__mro__}
    todo = list(expected.__subclasses__())
    while todo:  # a subclass of the expected class is one too
        sub = todo.pop()
        fits.add(_name(sub))
        todo += sub.__subclasses__()
    if held not in fits:
        short, want = held.rsplit(".", 1)[-1], expected.__name__
        raise CheckpointError(
            f"{key}: {path} holds {_article(short)} {short}, expected {_article(want)} {want}"
        )


def load_module(
    value: str | os.PathLike, expected_class: type, key: str, *,
    shipped_default: str | None = None, map_location: Any = "cpu",
):  # fmt: skip
    """The trained ``expected_class`` (a LightningModule) of the checkpoint setting ``key``.

    ``value``: a local file, or ``shipped`` (the packaged module ``shipped_default``) /
    ``shipped:NAME``. The file is checked (:func:`checkpoint_file`), read once, loaded with
    ``weights_only=True``, its class checked against ``expected_class``, and the module built
    by ``expected_class.load_from_checkpoint`` from the bytes read (the same module as from
    the file; in training mode, as Lightning returns it).

    Raises:
        CheckpointError: naming ``key`` and the file: a URL, a path that is not a regular
            file, a file that is empty, cut short or no checkpoint, one that holds Python
            objects beyond weights, another module's checkpoint, or weights that do not fit.
    """
    path = checkpoint_file(value, key, shipped_default=shipped_default)
    data = _read_bytes(path, key)
    checkpoint = _checked(_unpickle(data, path, key, "cpu"), path, key)
    if is_legacy(checkpoint):  # saved before the net: configs: today's hyperparameters
        checkpoint = upgraded(checkpoint)
        buffer = io.BytesIO()
        torch.save(checkpoint, buffer)
        data = buffer.getvalue()
    _check_class(checkpoint, expected_class, path, key)
    try:
        with torch.serialization.safe_globals(list(SAFE_GLOBALS)):
            return expected_class.load_from_checkpoint(
                io.BytesIO(data), map_location=map_location, weights_only=True
            )
    except CheckpointError:
        raise
    except Exception as error:
        detail = " ".join(str(error).split())[:300] or type(error).__name__
        raise CheckpointError(
            f"{key}: {path} does not fit {_article(expected_class.__name__)} "
            f"{expected_class.__name__} ({detail})"
        ) from error


def resume_checkpoint(
    value: str | os.PathLike, expected_class: type | None, key: str = "ckpt_path"
) -> str:
    """The checked path for ``Trainer.fit(ckpt_path=...)``: a local regular file (no URL, no
    shipped name) that loads with ``weights_only=True``, holds ``expected_class`` (the model
    being trained; None: any) and a training state to resume. Returns its absolute path, for
    Lightning to read again (with ``weights_only=True``: :func:`mvgnn.train.train` passes
    it)."""
    path = checkpoint_file(value, key, shipped=False)
    checkpoint = _checked(_unpickle(_read_bytes(path, key), path, key, "cpu"), path, key)
    if is_legacy(checkpoint):  # Lightning reads the file itself: it cannot be upgraded there
        raise CheckpointError(
            f"{key}: {path} was saved before the modules took their network from net: "
            "(its weights load as ever through load_module); a run resumes from a checkpoint "
            "of this version"
        )
    if expected_class is not None:
        _check_class(checkpoint, expected_class, path, key)
    missing = [k for k in ("optimizer_states", "loops") if k not in checkpoint]
    if missing:
        raise CheckpointError(
            f"{key}: {path} holds no training state to resume (no {', '.join(missing)}: "
            "weights only); give the last.ckpt of a run"
        )
    resolved = str(path.resolve())
    if "::" in resolved:  # fsspec, which Lightning opens the path with, reads it as a chain
        raise CheckpointError(f"{key}: {resolved}: a path with '::' cannot be resumed from")
    return resolved
