"""What every frame DataModule shares (see :mod:`mvgnn.data.datamodules`): the loaders of
frames (:func:`collate_frames`, :class:`FrameLoader`), the rig and noise model from a config
value (:func:`load_rig`, :func:`checked_rig`, :func:`noise_model_from_config`) and the common
face, rig, capture space and loaders, of :class:`_RigData`.
"""

from __future__ import annotations

import copy
import os
import warnings
from collections.abc import Callable, Mapping, Sequence

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader

from mvgnn.data.frame import Frame
from mvgnn.data.synthetic import SyntheticFrames, capture_space_from_cameras, validation_scenes
from mvgnn.data.transforms import STAGES, TransformedFrames
from mvgnn.geometry import Rig, RigWarning, check_rig
from mvgnn.geometry.sanity import check_space, unseen_space_warnings

__all__ = ["FrameLoader", "checked_rig", "collate_frames", "load_rig", "noise_model_from_config"]


def collate_frames(batch: Sequence[Frame]) -> list[Frame]:
    """A batch is the list of its frames (graphs are built from them by the models)."""
    return list(batch)


class FrameLoader(DataLoader):
    """A DataLoader of frames (or of their graphs) that moves a :class:`SyntheticFrames` on
    to the next epoch.

    Before each pass it sets the dataset's epoch (training sets only, ``advance_epochs``):
    to ``epoch_source()`` where that gives a number (the trainer's current epoch, so that a
    resumed run sees the scenes an uninterrupted one would), else to its own pass count.
    DataLoader workers copy the dataset when a pass starts, so this reaches them;
    persistent workers keep their copy, which moves itself on at each pass.
    """

    def __init__(self, dataset, *, epoch_source: Callable[[], int | None] | None = None, **kw):
        kw.setdefault("collate_fn", collate_frames)
        super().__init__(dataset, **kw)
        self._epoch_source = epoch_source
        self._passes = 0

    def __iter__(self):
        dataset = self.dataset
        if isinstance(dataset, SyntheticFrames) and dataset.advance_epochs:
            epoch = self._epoch_source() if self._epoch_source is not None else None
            dataset.set_epoch(self._passes if epoch is None else epoch)
        self._passes += 1
        return super().__iter__()


def _plain(value):
    """Hydra's DictConfig / ListConfig (or anything mapping- or list-like) as plain values."""
    if isinstance(value, Mapping) or hasattr(value, "items"):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str | bytes):
        return [_plain(v) for v in value]
    return value


def load_rig(
    rig: str,
    *,
    root: str | None = None,
    cameras: Sequence[str | int] | None = None,
    image_size: Sequence[int] | str | None = None,
    z_up: bool = False,
) -> Rig:
    """A rig from a shipped name (``"shelf"``, ``"campus"``) or a calibration file.

    Args:
        rig: a shipped rig name, or a calibration file of any format
            :func:`~mvgnn.data.readers.read_rig` reads, found as
            :func:`~mvgnn.data.readers.read_rig_or_shipped` says (under the data root too).
        cameras: the views to keep, in order (names or indices); for a Panoptic file the
            camera names to read (default its 5 standard HD cameras).
        image_size: VoxelPose files only (they do not store it): ``[w, h]`` or a dataset name.
        z_up: Panoptic files only: remap its y-down world to z-up.

    The rig is checked before it is returned (:func:`~mvgnn.geometry.sanity.check_rig`): one
    whose scale says metres is converted to mm with a warning (a format whose reader
    converts, as 4D-Association's, is in mm already and stays as it is), and identical, far
    or absurdly distorted cameras are named in warnings.
    """
    from mvgnn.data.readers import read_rig_or_shipped

    size = tuple(image_size) if isinstance(image_size, Sequence) and not isinstance(
        image_size, str
    ) else image_size  # fmt: skip
    loaded = read_rig_or_shipped(
        rig, image_size=size, cameras=cameras, z_up=z_up, root=root, under_data_root=True
    )
    return checked_rig(loaded, str(rig))


def checked_rig(rig: Rig, source: str) -> Rig:
    """``rig`` in millimetres (a rig whose scale says metres converted, with a warning) after
    the camera checks of :func:`~mvgnn.geometry.sanity.check_rig`, each problem one
    :class:`~mvgnn.geometry.sanity.RigWarning` naming the camera."""
    checked = check_rig(rig.cameras, rig.names, source=source)
    for message in checked.warnings:
        warnings.warn(message, RigWarning, stacklevel=3)
    if checked.scale == 1.0:
        return rig
    return Rig([checked.cameras[v] for v in range(len(rig))], rig.names)


def noise_model_from_config(noise=None, base: str = "default"):
    """A :class:`~mvgnn.data.noise.DetectionNoiseModel` from a config value.

    ``None`` or ``"default"``: the shipped default (fitted to real Shelf detections);
    ``"generic"``: the model's unfitted field defaults; ``"zero"`` or ``"clean"``: the
    :data:`~mvgnn.data.noise.NOISE_PRESETS` (a perfect and a good detector); another string:
    a YAML file of the model's schema; a mapping: fields changed from ``base`` (one of those
    names; a mapping may name it under the key ``base``), and with the key ``level`` the
    result scaled by it (:meth:`~mvgnn.data.noise.DetectionNoiseModel.scaled`: 0 perfect, 1
    as it is, 2 twice as noisy).
    """
    from mvgnn.data.noise import NOISE_PRESETS, DetectionNoiseModel

    def changed(model, changes: dict, source: str):
        changes = dict(changes)
        level = changes.pop("level", None)
        if changes:
            model = DetectionNoiseModel.from_dict({**model.to_dict(), **changes}, source=source)
        return model if level is None else model.scaled(level)

    bases = {"default": DetectionNoiseModel.default, "generic": DetectionNoiseModel}
    for name, preset in NOISE_PRESETS.items():
        bases[name] = lambda preset=preset, name=name: changed(
            DetectionNoiseModel.default(), preset, f"noise preset {name!r}"
        )
    if noise is None:
        noise = base
    if isinstance(noise, str | os.PathLike):
        if str(noise) in bases:
            return bases[str(noise)]()
        return DetectionNoiseModel.load(noise)
    changes = _plain(noise)
    if not isinstance(changes, dict):
        raise ValueError(f"data.noise = {noise!r}: expected null, a mapping of fields or a path")
    base = str(changes.pop("base", base))
    if base not in bases:
        raise ValueError(f"data.noise.base = {base!r}, expected one of {sorted(bases)}")
    return changed(bases[base](), changes, "data.noise")


class _RigData(L.LightningDataModule):
    """The face every frame DataModule shares: rig, capture space, loaders of frames."""

    #: ``stage -> transform`` (e.g. a module's ``graph_transform``) for the train / val / test
    #: loaders; None: the trainer's module's ``graph_transform`` where there is one.
    graph_transforms: Callable | None = None

    def __init__(self, batch_size: int, num_workers: int, persistent_workers: bool):
        super().__init__()
        if batch_size < 1 or num_workers < 0:
            raise ValueError(
                f"{type(self).__name__}: batch_size = {batch_size}, num_workers = "
                f"{num_workers}; expected batch_size >= 1, num_workers >= 0"
            )
        self.batch_size = int(batch_size)
        self.num_workers = int(num_workers)
        self.persistent_workers = bool(persistent_workers) and self.num_workers > 0
        self.rig: Rig
        self.space_center: torch.Tensor
        self.space_size: torch.Tensor

    def _set_space(self, space_center, space_size, space: Mapping | None) -> None:
        if (space_center is None) != (space_size is None):
            raise ValueError(
                f"{type(self).__name__}: give both space_center and space_size, or neither "
                "(to derive the capture space from the cameras)"
            )
        name = type(self).__name__
        if space_center is None:
            center, size = capture_space_from_cameras(self.rig.cameras, **(_plain(space) or {}))
        else:
            center = torch.as_tensor(_plain(space_center), dtype=torch.float32)
            size = torch.as_tensor(_plain(space_size), dtype=torch.float32)
            if center.shape != (3,) or size.shape != (3,) or (size <= 0).any():
                raise ValueError(
                    f"{name}: space_center = {space_center}, space_size = "
                    f"{space_size}; expected 3 values each (mm), sizes > 0"
                )
        # Human scale, and cameras that see none of the box: before any frame is made.
        derived = space_center is None
        found = check_space(size, where=name, derived=derived)
        found += unseen_space_warnings(self.rig.cameras, self.rig.names, center, size,
                                       source=name, derived=derived)  # fmt: skip
        for message in found:
            warnings.warn(message, RigWarning, stacklevel=3)
        self.space_center, self.space_size = center, size

    @property
    def cameras(self):
        """The rig camera ``[V]``."""
        return self.rig.cameras

    @property
    def view_names(self) -> list[str]:
        return list(self.rig.names)

    @property
    def num_views(self) -> int:
        return len(self.rig)

    def validation_scenes(self, num_scenes: int = 100) -> list[Frame]:
        """Synthetic scenes through this data's rig and capture space (validation seed; the
        data's own sampler and noise model where it has them), to choose settings on
        without touching its test frames
        (:func:`~mvgnn.data.synthetic.validation_scenes`)."""
        return validation_scenes(
            self.rig.cameras, self.space_center, self.space_size, num_scenes=num_scenes,
            seed=getattr(self, "seeds", {}).get("val", 1), view_names=self.view_names,
            sampler=getattr(self, "sampler", None), noise_model=getattr(self, "noise_model", None),
        )  # fmt: skip

    def _current_epoch(self) -> int | None:
        """The epoch the training loader's next pass belongs to (None without a trainer).

        Lightning's ``current_epoch`` counts *completed* epochs, and a checkpoint written at
        the end of an epoch's validation holds that epoch as processed but not completed: a
        run resumed from it makes its first training pass while ``current_epoch`` still says
        the finished epoch, so it would see that epoch's scenes again. The fit loop's count of
        processed epochs is the next epoch both in a fresh and in a resumed run.
        """
        trainer = self.trainer
        if trainer is None:
            return None
        progress = getattr(getattr(trainer, "fit_loop", None), "epoch_progress", None)
        if progress is not None:
            return int(progress.current.processed)
        return int(trainer.current_epoch)

    def transform(self, stage: str):
        """The transform of ``stage`` (``"train"``, ``"val"``, ``"test"``): from
        :attr:`graph_transforms`, else the trainer's module's ``graph_transform``; None
        (frames) without either, or for ``"predict"``."""
        if stage not in STAGES:
            return None
        source = self.graph_transforms
        if source is None and self.trainer is not None:
            source = getattr(self.trainer.lightning_module, "graph_transform", None)
        return None if source is None else source(stage)

    def _transformed(self, dataset, transform):
        """``dataset`` yielding ``transform``'s samples: a synthetic stream applies it itself
        (a copy of the set, so the frames stay frames to other users); map-style frames are
        wrapped (seeded by :attr:`sample_seed`)."""
        if isinstance(dataset, SyntheticFrames):
            dataset = copy.copy(dataset)
            dataset.transform = transform
            return dataset
        return TransformedFrames(dataset, transform, seed=self.sample_seed)

    #: The seed of map-style frames' graph noise (synthetic sets use their split's seed).
    sample_seed: int = 0

    def _loader(self, dataset, stage: str = "predict") -> FrameLoader:
        transform = self.transform(stage)
        collate = collate_frames
        if transform is not None:
            dataset, collate = self._transformed(dataset, transform), transform.collate
        return FrameLoader(
            dataset,
            batch_size=self.batch_size,
            num_workers=self.num_workers,
            persistent_workers=self.persistent_workers,
            epoch_source=self._current_epoch if stage == "train" else None,
            collate_fn=collate,
        )


class _RecordedData(_RigData):
    """A rig's recorded frames with their ground truth, for evaluation only: the test and
    predict loaders over :attr:`dataset`; training is refused with :attr:`no_training`."""

    #: Why there is nothing to train on here, and what to train on instead.
    no_training: str = "this DataModule holds evaluation frames only"

    @property
    def dataset(self):
        raise NotImplementedError

    def train_dataloader(self):
        raise RuntimeError(f"{type(self).__name__} {self.no_training}")

    def test_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset, "test")

    def predict_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset)
