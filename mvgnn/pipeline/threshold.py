"""The clustering threshold a chain chooses on synthetic scenes of its rig (``threshold:
auto``): the scenes (:class:`ValidationScenes`), the choice (:func:`choose_threshold`) and its
on-disk cache (:func:`threshold_cache_dir`), keyed by fingerprints of everything it depends on.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import json
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from mvgnn.data.frame import Frame

#: Bumped whenever the cache entries' meaning changes (what the key holds, the file layout).
THRESHOLD_CACHE_VERSION = 1
CACHE_ENV = "MVGNN_CACHE"


def threshold_cache_dir() -> Path | None:
    """Where chosen thresholds are kept: ``$MVGNN_CACHE`` (``off``: nowhere, no cache), else
    ``$XDG_CACHE_HOME/mvgnn``, else ``~/.cache/mvgnn``; entries go under ``thresholds/``."""
    value = os.environ.get(CACHE_ENV, "").strip()
    if value.lower() == "off":
        return None
    if value:
        return Path(value).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "mvgnn"


@dataclass(frozen=True, eq=False)  # tensors: compare fingerprints, not fields
class ValidationScenes:
    """The synthetic scenes of a rig that ``threshold: auto`` chooses on
    (:func:`~mvgnn.data.synthetic.validation_scenes`: never the test frames), as a
    description: calling it makes the frames, :meth:`fingerprint` says what they depend on
    without making them (the cache key of the threshold chosen on them).

    Attributes:
        cameras: the rig camera ``[V]`` (mm, world -> camera).
        space_center, space_size: the capture box ``[3]`` (mm).
        view_names: the views' labels (None: unnamed).
        num_scenes, seed: how many scenes, drawn from which seed (the data configs' 1).
        sampler, noise_model: a :class:`~mvgnn.data.synthetic.SceneSampler` and a
            :class:`~mvgnn.data.noise.DetectionNoiseModel` (None: the defaults).
    """

    cameras: object
    space_center: object
    space_size: object
    view_names: tuple[str, ...] | None = None
    num_scenes: int = 100
    seed: int = 1
    sampler: object = None
    noise_model: object = None

    @classmethod
    def of_rig(cls, frame: Frame, **kwargs) -> ValidationScenes:
        """The scenes of ``frame``'s rig and capture space (any frame of it)."""
        names = None if frame.view_names is None else tuple(frame.view_names)
        return cls(frame.cameras, frame.space_center, frame.space_size, names, **kwargs)

    @classmethod
    def of_data(cls, datamodule, num_scenes: int = 100) -> ValidationScenes:
        """The scenes ``datamodule.validation_scenes(num_scenes)`` makes: its rig, capture
        space, validation seed, and its own sampler and noise model where it has them."""
        return cls(
            datamodule.rig.cameras,
            datamodule.space_center,
            datamodule.space_size,
            tuple(datamodule.view_names),
            num_scenes,
            getattr(datamodule, "seeds", {}).get("val", 1),
            getattr(datamodule, "sampler", None),
            getattr(datamodule, "noise_model", None),
        )

    def __call__(self) -> list[Frame]:
        from mvgnn.data.synthetic import validation_scenes

        return validation_scenes(
            self.cameras,
            self.space_center,
            self.space_size,
            num_scenes=self.num_scenes,
            seed=self.seed,
            view_names=self.view_names,
            sampler=self.sampler,
            noise_model=self.noise_model,
        )

    def fingerprint(self) -> dict:
        """Everything the scenes depend on, as plain values (tensors by their digests)."""
        return {name: _fingerprint(getattr(self, name)) for name in self.__dataclass_fields__}


class _Unkeyable(TypeError):
    """A value :func:`_fingerprint` cannot describe reproducibly (then nothing is cached)."""


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _fingerprint(value, _inside: tuple[int, ...] = ()):
    """``value`` as plain JSON values that are equal exactly when the values are (tensors
    and arrays by dtype, shape and a digest of their bytes; objects by class and fields)."""
    import numpy as np

    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return repr(value)  # exact, and NaN-safe
    if isinstance(value, Tensor):
        value = value.detach().cpu().contiguous()
        return ["tensor", str(value.dtype), list(value.shape), _digest(value.numpy().tobytes())]
    if isinstance(value, np.ndarray):
        if value.dtype == object:  # the bytes are pointers
            return ["object array", list(value.shape), _fingerprint(value.tolist(), _inside)]
        value = np.ascontiguousarray(value)
        return ["array", str(value.dtype), list(value.shape), _digest(value.tobytes())]
    if isinstance(value, np.generic):
        return _fingerprint(value.item(), _inside)
    if isinstance(value, (Path, torch.dtype, torch.device)):
        return str(value)
    if id(value) in _inside:
        raise _Unkeyable(f"a cycle through {type(value).__name__}")
    inside = (*_inside, id(value))
    if isinstance(value, Mapping):
        return {str(k): _fingerprint(v, inside) for k, v in sorted(value.items(), key=str)}
    if isinstance(value, (list, tuple)):
        return [_fingerprint(v, inside) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted(json.dumps(_fingerprint(v, inside), sort_keys=True) for v in value)
    kind = type(value)
    if isinstance(value, type) or inspect.isroutine(value):  # a named class or function
        name = f"{getattr(value, '__module__', '')}.{getattr(value, '__qualname__', '')}"
        if "<" in name or inspect.ismethod(value):  # a lambda, a local, a bound method
            raise _Unkeyable(name)
        return ["named", name]
    if hasattr(value, "__dict__"):
        return [f"{kind.__module__}.{kind.__qualname__}", _fingerprint(vars(value), inside)]
    raise _Unkeyable(f"{kind.__module__}.{kind.__qualname__}")


def _code_digest() -> str:
    """A digest of the code and data the scenes and the choice run through (the packages
    data, geometry, metrics, models, nn, skeletons and the shipped pose bank and noise
    model), so that an edited source tree does not reuse a threshold chosen by other code."""
    root = Path(__file__).resolve().parents[1]  # mvgnn/
    h = hashlib.sha256()
    files = []
    for package in ("data", "geometry", "metrics", "models", "nn", "skeletons"):
        files += sorted((root / package).rglob("*.py"))
    files += sorted(p for p in (root / "assets").glob("*.*") if p.suffix in (".npz", ".yaml"))
    for file in files:
        h.update(str(file.relative_to(root)).encode() + b"\0" + file.read_bytes())
    return h.hexdigest()


def _threshold_key(matcher, checkpoint: str | None, scenes) -> tuple[str, dict] | None:
    """The cache key of the threshold ``matcher`` chooses on ``scenes`` (and a readable
    summary), None where the scenes cannot be described (a plain callable: its frames'
    content then, which costs making them)."""
    import mvgnn
    from mvgnn.models.mmg import THRESHOLD_GRID

    try:
        described = scenes.fingerprint() if isinstance(scenes, ValidationScenes) else None
        if described is None:
            described = {"frames": _fingerprint(list(scenes()))}
        hparams = {k: v for k, v in dict(matcher.hparams).items() if k != "threshold"}
        key = {
            "version": THRESHOLD_CACHE_VERSION,
            "mvgnn": mvgnn.__version__,
            "torch": torch.__version__,
            "code": _code_digest(),
            "matcher": _fingerprint(hparams),
            "checkpoint": None if checkpoint is None else _digest(Path(checkpoint).read_bytes()),
            "grid": _fingerprint(list(THRESHOLD_GRID)),
            "scenes": described,
        }
    except _Unkeyable:
        return None
    text = json.dumps(key, sort_keys=True)
    summary = {"matcher": hparams.get("matcher"), "checkpoint": checkpoint}
    return _digest(text.encode()), summary


def _read_threshold(entry: Path) -> float | None:
    """The cached threshold of ``entry``, None if there is none; a corrupt entry is warned
    about (and rewritten by the caller)."""
    from mvgnn.models.mmg import THRESHOLD_GRID

    try:
        text = entry.read_text()
    except (FileNotFoundError, NotADirectoryError):  # not cached yet (the write says why)
        return None
    except OSError as error:
        warnings.warn(
            f"threshold cache: {entry} unreadable ({error}); choosing again",
            RuntimeWarning,
            stacklevel=4,
        )
        return None
    try:
        value = json.loads(text)["threshold"]
        if isinstance(value, bool) or not any(float(value) == float(g) for g in THRESHOLD_GRID):
            raise ValueError(f"threshold {value!r} is not of the grid")
        return float(value)
    except (ValueError, KeyError, TypeError) as error:
        warnings.warn(
            f"threshold cache: {entry} is corrupt ({error}); choosing again and rewriting it",
            RuntimeWarning,
            stacklevel=4,
        )
        return None


def _write_threshold(entry: Path, value: float, summary: dict) -> None:
    """Writes ``entry`` atomically (a temporary file in its folder, then a rename), so that a
    reader, another process included, sees the old entry or the new one, never a part."""
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        record = {"threshold": value, **summary, "written": time.strftime("%Y-%m-%d %H:%M:%S")}
        handle, temporary = tempfile.mkstemp(dir=entry.parent, prefix=entry.stem, suffix=".tmp")
        try:
            with os.fdopen(handle, "w") as out:
                out.write(json.dumps(record, indent=1) + "\n")
            os.replace(temporary, entry)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
            raise
    except OSError as error:
        warnings.warn(
            f"threshold cache: cannot write {entry} ({error}); set {CACHE_ENV} to a "
            f"writable folder or to off",
            RuntimeWarning,
            stacklevel=4,
        )


def choose_threshold(matcher, scenes: Callable[[], Sequence[Frame]], checkpoint: str | None):
    """Sets and returns ``matcher``'s clustering threshold chosen on ``scenes()``
    (:meth:`~mvgnn.models.mmg.MMGModule.choose_threshold`), through the on-disk cache
    (:func:`threshold_cache_dir`): keyed by the scenes (a :class:`ValidationScenes`: its
    rig cameras K, dist, R, t and image sizes, capture space, scene count, seed, sampler and
    noise model; another callable: its frames' content), the matcher's settings and
    checkpoint file (a digest of its bytes), the threshold grid, the versions of the cache,
    mvgnn and torch and a digest of the code."""
    folder = threshold_cache_dir()
    keyed = None if folder is None else _threshold_key(matcher, checkpoint, scenes)
    if keyed is not None:
        entry = folder / "thresholds" / f"{keyed[0]}.json"
        value = _read_threshold(entry)
        if value is not None:
            matcher.hparams.threshold = value
            return value
    value = matcher.choose_threshold(list(scenes()))
    if keyed is not None:
        _write_threshold(entry, value, keyed[1])
    return value
