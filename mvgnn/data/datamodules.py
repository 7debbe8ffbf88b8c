"""LightningDataModules that yield :class:`~mvgnn.data.frame.Frame` s, one per data group.

Every module has the same face, so that switching the Hydra ``data`` group is the only change
needed to train or evaluate on another rig:

* under a trainer whose module has a ``graph_transform`` (every graph module of
  :mod:`mvgnn.models`), the train / val / test loaders yield that module's PyG batches,
  ready for its network: each frame goes through the module's transform in the dataset (in
  the DataLoader workers), its noise drawn from a generator seeded by (seed, epoch, index)
  (:mod:`mvgnn.data.transforms`), so workers and DDP ranks make exactly the samples one
  process makes; :attr:`~_RigData.graph_transforms` sets the transforms without a trainer.
  Otherwise (and always for predict) batches are plain lists of frames
  (:func:`collate_frames`);
* ``rig``, ``cameras``, ``view_names``, ``num_views``, ``space_center`` and ``space_size``
  describe the rig and its capture space (given, or derived with
  :func:`~mvgnn.data.synthetic.capture_space_from_cameras`), which every frame carries too.

=========================  ==================================================================
:class:`SyntheticDataModule`  any rig (a shipped name or a calibration file of any format
                           :func:`~mvgnn.data.readers.read_rig` reads), synthetic scenes from
                           the pose bank and the detection noise model: train / val / test
:class:`ShelfDataModule`   the real Shelf test frames: 4D-Association's OpenPose detections
                           and ``gt.txt`` ground truth, 301 frames: test / predict
:class:`PanopticDataModule`  the Panoptic ground-truth frames of the shipped session through
                           its real calibration, evidence from the noise model (seeded):
                           val / test / predict
=========================  ==================================================================

Constructor arguments are plain values (a Hydra config maps onto them one to one: see
``conf/data/*.yaml``). Paths that are not absolute are read under the data root
(:func:`mvgnn.paths.data_root`: the ``root`` argument, else ``$MVGNN_DATA``, else
``../shared/data``).
"""

from __future__ import annotations

import copy
import os
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from mvgnn.data.frame import Frame
from mvgnn.data.synthetic import (
    SceneSampler,
    SyntheticFrames,
    capture_space_from_cameras,
    validation_scenes,
)
from mvgnn.data.transforms import STAGES, TransformedFrames
from mvgnn.geometry import Rig, RigWarning, check_rig
from mvgnn.geometry.sanity import check_space, unseen_space_warnings
from mvgnn.paths import require_data

__all__ = [
    "FrameLoader",
    "PanopticDataModule",
    "PanopticFrames",
    "ShelfDataModule",
    "ShelfFrames",
    "SyntheticDataModule",
    "checked_rig",
    "collate_frames",
    "load_rig",
    "noise_model_from_config",
]

SHELF_DIR = "shelf/4d_association"
PANOPTIC_SESSION = "panoptic/160906_band1"
PANOPTIC_CALIBRATION = f"{PANOPTIC_SESSION}/calibration_160906_band1.json"
PANOPTIC_POSES = f"{PANOPTIC_SESSION}/hdPose3d_stage1_coco19"


# --- shared pieces ------------------------------------------------------------------------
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
            :func:`~mvgnn.data.readers.read_rig` reads (absolute, or under the data root).
        cameras: the views to keep, in order (names or indices); for a Panoptic file the
            camera names to read (default its 5 standard HD cameras).
        image_size: VoxelPose files only (they do not store it): ``[w, h]`` or a dataset name.
        z_up: Panoptic files only: remap its y-down world to z-up.

    The rig is checked before it is returned (:func:`~mvgnn.geometry.sanity.check_rig`): one
    whose scale says metres is converted to mm with a warning (a format whose reader
    converts, as 4D-Association's, is in mm already and stays as it is), and identical, far
    or absurdly distorted cameras are named in warnings.
    """
    from mvgnn.assets import SHIPPED_RIGS
    from mvgnn.data.readers import detect_rig_format, load_shipped_rig, read_rig

    keys = None if cameras is None else [c if isinstance(c, int) else str(c) for c in cameras]
    if rig in SHIPPED_RIGS:
        if image_size is not None or z_up:
            raise ValueError(f"rig {rig!r} is shipped with its image size and z up; drop "
                             "image_size / z_up")  # fmt: skip
        loaded = load_shipped_rig(rig)
    else:
        path = require_data(
            rig, root, what=f"rig {rig!r} (not a shipped name: {sorted(SHIPPED_RIGS)})"
        )
        size = tuple(image_size) if isinstance(image_size, Sequence) and not isinstance(
            image_size, str
        ) else image_size  # fmt: skip
        if detect_rig_format(path) == "panoptic":
            names = None if keys is None else [str(k) for k in keys]
            return checked_rig(read_rig(path, cameras=names, z_up=z_up), str(rig))
        loaded = read_rig(path, image_size=size, z_up=z_up)
    return checked_rig(loaded if keys is None else loaded.subset(keys), str(rig))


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
    ``"generic"``: the model's unfitted field defaults; another string: a YAML file of the
    model's schema; a mapping: fields changed from ``base`` (``"default"`` or
    ``"generic"``; a mapping may name it under the key ``base``).
    """
    from mvgnn.data.noise import DetectionNoiseModel

    bases = {"default": DetectionNoiseModel.default, "generic": DetectionNoiseModel}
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
    return DetectionNoiseModel.from_dict(
        {**bases[base]().to_dict(), **changes}, source="data.noise"
    )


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


# --- synthetic scenes ---------------------------------------------------------------------
class SyntheticDataModule(_RigData):
    """Synthetic scenes in any rig: train / val / test sets of :class:`SyntheticFrames`.

    Args:
        rig: a shipped rig name (``"shelf"``, ``"campus"``) or a calibration file (any
            format :func:`~mvgnn.data.readers.read_rig` reads; absolute or under the data root).
        root: the data root for relative paths (default ``$MVGNN_DATA`` or ../shared/data).
        cameras: the views to use, in order (names or indices; Panoptic: camera names,
            default its 5 standard HD cameras).
        image_size: VoxelPose calibration files only: ``[w, h]`` or ``"shelf"`` / ``"campus"``.
        z_up: Panoptic calibration files only: remap the world to z up.
        space_center, space_size: the capture box (mm); both None to derive it from the
            cameras with ``space`` (keyword arguments of
            :func:`~mvgnn.data.synthetic.capture_space_from_cameras`).
        pose_bank: a pose-bank file (:func:`~mvgnn.data.pose_bank.load_pose_bank`); the
            shipped one if None.
        sampler: keyword arguments of :class:`~mvgnn.data.synthetic.SceneSampler`
            (``min_people``, ``max_people``, ``min_distance``, ``near_probability``, ...).
        noise: the detection noise model (:func:`noise_model_from_config`): None for the
            shipped default, ``"generic"``, a YAML file, or a mapping of fields to change.
        train_size, val_size, test_size: scenes per epoch of each set.
        train_seed, val_seed, test_seed: distinct seeds; training scenes change with the
            epoch, validation and test scenes do not.
        batch_size, num_workers, persistent_workers: DataLoader settings.
    """

    def __init__(
        self,
        rig: str = "shelf",
        *,
        root: str | None = None,
        cameras: Sequence[str | int] | None = None,
        image_size: Sequence[int] | str | None = None,
        z_up: bool = False,
        space_center: Sequence[float] | None = None,
        space_size: Sequence[float] | None = None,
        space: Mapping | None = None,
        pose_bank: str | None = None,
        sampler: Mapping | None = None,
        noise: Mapping | str | None = None,
        train_size: int = 10000,
        val_size: int = 500,
        test_size: int = 500,
        train_seed: int = 0,
        val_seed: int = 1,
        test_seed: int = 2,
        batch_size: int = 8,
        num_workers: int = 0,
        persistent_workers: bool = False,
    ):
        super().__init__(batch_size, num_workers, persistent_workers)
        self.save_hyperparameters()
        sizes = {"train_size": train_size, "val_size": val_size, "test_size": test_size}
        for key, value in sizes.items():
            if isinstance(value, bool) or int(value) != value or value < 0:
                raise ValueError(
                    f"SyntheticDataModule: {key} {value!r}, expected a whole number of scenes >= 0"
                )
        seeds = {"train_seed": train_seed, "val_seed": val_seed, "test_seed": test_seed}
        if len(set(seeds.values())) != 3:
            raise ValueError(f"SyntheticDataModule: seeds {seeds} must differ (else the sets "
                             "share scenes)")  # fmt: skip
        self.rig = load_rig(rig, root=root, cameras=_plain(cameras),
                            image_size=_plain(image_size), z_up=z_up)  # fmt: skip
        self._set_space(space_center, space_size, space)
        bank = None
        if pose_bank is not None:
            from mvgnn.data.pose_bank import load_pose_bank

            bank = load_pose_bank(require_data(pose_bank, root, what="pose_bank"))
        self.sampler = SceneSampler(
            self.rig.cameras,
            space_center=self.space_center,
            space_size=self.space_size,
            pose_bank=bank,
            **(_plain(sampler) or {}),
        )
        self.noise_model = noise_model_from_config(_plain(noise))
        self.sizes = {"train": int(train_size), "val": int(val_size), "test": int(test_size)}
        self.seeds = {"train": int(train_seed), "val": int(val_seed), "test": int(test_seed)}
        self._sets: dict[str, SyntheticFrames] = {}

    def dataset(self, split: str) -> SyntheticFrames:
        """The ``"train"``, ``"val"`` or ``"test"`` set (made on first use)."""
        if split not in self.sizes:
            raise KeyError(f"SyntheticDataModule: no split {split!r}; splits: train, val, test")
        if split not in self._sets:
            self._sets[split] = SyntheticFrames(
                self.sampler,
                self.noise_model,
                num_scenes=self.sizes[split],
                seed=self.seeds[split],
                advance_epochs=split == "train",
                view_names=self.view_names,
                block_size=self.batch_size,
                source=f"synthetic:{split}",
            )
        return self._sets[split]

    def setup(self, stage: str | None = None) -> None:
        wanted = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",)}
        for split in wanted.get(stage, ("train", "val", "test")):
            self.dataset(split)

    def train_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset("train"), "train")

    def val_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset("val"), "val")

    def test_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset("test"), "test")

    def predict_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset("test"))


# --- real Shelf ---------------------------------------------------------------------------
_SHELF_GT_JOINTS = ("shelf14", "shelf15", "canonical15")


def _shelf_gt(people: Mapping[int, np.ndarray], joints: str) -> tuple[torch.Tensor, torch.Tensor]:
    """``gt.txt`` people (id -> ``[15, 3]`` shelf15 mm) as ``(poses [P, J, 3], ids [P])``."""
    from mvgnn.skeletons import get_mapping

    ids = sorted(people)
    stacked = np.stack([people[i] for i in ids]) if ids else np.zeros((0, 15, 3))
    if joints == "shelf14":
        stacked = stacked[:, :14]
    elif joints == "canonical15":
        stacked = get_mapping("shelf14_to_canonical15")(stacked[:, :14])
    num_joints = 14 if joints == "shelf14" else 15
    poses = torch.as_tensor(np.asarray(stacked, dtype=np.float32).reshape(len(ids), num_joints, 3))
    return poses, torch.as_tensor(ids, dtype=torch.long)


class ShelfFrames(Dataset):
    """The real Shelf test frames: per-view OpenPose evidence and the ground truth.

    Frame ``k`` (``index``) is line-frame ``k`` of the 4D-Association files, Shelf frame
    ``300 + k``. Evidence: :func:`~mvgnn.data.real_evidence.evidence_from_openpose`.
    """

    def __init__(self, rig: Rig, views, ground_truth, *, gt_joints: str, min_score: float,
                 space_center, space_size, source: str, parse: bool = True,
                 ungrouped: bool = True):  # fmt: skip
        self.rig, self.views, self.ground_truth = rig, views, ground_truth
        self.parse, self.ungrouped = bool(parse), bool(ungrouped)
        self.gt_joints, self.min_score, self.source = gt_joints, float(min_score), source
        self.space_center, self.space_size = space_center, space_size

    def __len__(self) -> int:
        return len(self.ground_truth)

    def __getitem__(self, k: int) -> Frame:
        from mvgnn.data.real_evidence import evidence_from_openpose

        if not 0 <= k < len(self):
            raise IndexError(f"ShelfFrames: frame {k} outside 0..{len(self) - 1}")
        evidence = evidence_from_openpose(
            [view[k] for view in self.views],
            min_score=self.min_score,
            parse=self.parse,
            ungrouped=self.ungrouped,
            source=f"{self.source}: frame {k}",
        )
        poses, ids = _shelf_gt(self.ground_truth[k], self.gt_joints)
        return Frame(
            cameras=self.rig.cameras,
            evidence=evidence,
            poses=poses,
            person_ids=ids,
            pose_joints=self.gt_joints,
            space_center=self.space_center.clone(),
            space_size=self.space_size.clone(),
            view_names=list(self.rig.names),
            index=int(k),
            source="shelf",
        )


class ShelfDataModule(_RigData):
    """The 301 real Shelf test frames (test / predict): OpenPose detections + ground truth.

    Args:
        root: the data root (default ``$MVGNN_DATA`` or ../shared/data).
        folder: the 4D-Association Shelf folder under it (``calibration.json``,
            ``detection/{view}.txt``, ``gt.txt``).
        cameras: the views to use, in order (names or indices of the calibration).
        gt_joints: the ground truth's joint set: ``"shelf14"`` (the Shelf protocol's, as
            :func:`mvgnn.metrics.shelf_pcp3d` scores), ``"shelf15"`` (as stored, with the
            mid-hip) or ``"canonical15"``.
        min_score: detections scoring below it are dropped.
        parse: group each view's candidates into 2D people with the PAF scores
            (:func:`~mvgnn.data.real_evidence.evidence_from_openpose`): person centres from
            the parsed people, head centres from their ears; ``False``: ungrouped candidates,
            the MidHip candidates as centres.
        ungrouped: with ``parse``, keep the candidates the parse left out of every person
            (``False``: only the people's, what OpenPose's ``--write_json`` output holds
            without ``--part_candidates``).
        space_center, space_size, space: the capture box, as for :class:`SyntheticDataModule`
            (derived from the same cameras by default, so it matches ``synthetic_shelf``).
        frames: frame indices to keep (0..300), all if None.
    """

    def __init__(
        self,
        root: str | None = None,
        *,
        folder: str = SHELF_DIR,
        cameras: Sequence[str | int] | None = None,
        gt_joints: str = "shelf14",
        min_score: float = 0.0,
        parse: bool = True,
        ungrouped: bool = True,
        space_center: Sequence[float] | None = None,
        space_size: Sequence[float] | None = None,
        space: Mapping | None = None,
        frames: Sequence[int] | None = None,
        batch_size: int = 1,
        num_workers: int = 0,
        persistent_workers: bool = False,
    ):
        super().__init__(batch_size, num_workers, persistent_workers)
        self.save_hyperparameters()
        if gt_joints not in _SHELF_GT_JOINTS:
            raise ValueError(f"ShelfDataModule: gt_joints = {gt_joints!r}, expected one of "
                             f"{_SHELF_GT_JOINTS}")  # fmt: skip
        self.folder = require_data(folder, root, what="ShelfDataModule folder")
        self.rig = load_rig(str(self.folder / "calibration.json"), cameras=_plain(cameras))
        self._set_space(space_center, space_size, space)
        self.gt_joints, self.min_score, self.parse = gt_joints, float(min_score), bool(parse)
        self.ungrouped = bool(ungrouped)
        self.frames = None if frames is None else [int(f) for f in _plain(frames)]
        self._dataset: Dataset | None = None

    def setup(self, stage: str | None = None) -> None:
        if self._dataset is not None:
            return
        from mvgnn.data.readers import read_4dassoc_detection_views, read_skeletons

        views = read_4dassoc_detection_views(self.folder / "detection", self.rig)
        ground_truth = read_skeletons(self.folder / "gt.txt")
        if len(ground_truth) != len(views[0]):
            raise ValueError(
                f"{self.folder}: gt.txt holds {len(ground_truth)} frames, the detections "
                f"{len(views[0])}; expected the same frames"
            )
        dataset: Dataset = ShelfFrames(
            self.rig, views, ground_truth, gt_joints=self.gt_joints, min_score=self.min_score,
            space_center=self.space_center, space_size=self.space_size, source=str(self.folder),
            parse=self.parse, ungrouped=self.ungrouped,
        )  # fmt: skip
        if self.frames is not None:
            bad = [f for f in self.frames if not 0 <= f < len(dataset)]
            if bad:
                raise ValueError(f"ShelfDataModule: frames {bad} outside 0..{len(dataset) - 1}")
            dataset = torch.utils.data.Subset(dataset, self.frames)
        self._dataset = dataset

    @property
    def dataset(self) -> Dataset:
        self.setup()
        return self._dataset

    def train_dataloader(self):
        raise RuntimeError(
            "ShelfDataModule holds the real Shelf test frames only (test / predict); train on "
            "synthetic scenes in the same rig (data=synthetic_shelf)"
        )

    def test_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset, "test")

    def predict_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset)


# --- Panoptic ground truth ----------------------------------------------------------------
_PANOPTIC_GT_JOINTS = ("canonical15", "panoptic15")
_FRAME_NUMBER = re.compile(r"(\d+)$")


class PanopticFrames(Dataset):
    """Panoptic ground-truth frames through the real cameras, evidence from the noise model.

    Frame ``k``'s evidence is drawn from ``numpy.random.default_rng([seed, number])``
    (``number``: its HD frame number, the frame's ``index``): the same every time.
    Joints the Panoptic system did not reconstruct (confidence below ``min_confidence``)
    are NaN in the ground truth and give no evidence.
    """

    def __init__(self, rig: Rig, files: Sequence[Path], *, noise_model, seed: int,
                 gt_joints: str, min_confidence: float, space_center, space_size):  # fmt: skip
        self.rig, self.files, self.noise_model = rig, list(files), noise_model
        self.seed, self.gt_joints, self.min_confidence = int(seed), gt_joints, min_confidence
        self.space_center, self.space_size = space_center, space_size

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, k: int) -> Frame:
        from mvgnn.data.noise import synthesize_evidence
        from mvgnn.data.readers import read_panoptic_poses
        from mvgnn.skeletons import get_mapping

        path = self.files[k]
        bodies = read_panoptic_poses(path, z_up=True)
        joints19 = np.where(
            (bodies.confidence >= self.min_confidence)[..., None], bodies.joints, np.nan
        )
        canonical = get_mapping("panoptic19_to_canonical15")(joints19)
        number = int(_FRAME_NUMBER.search(path.stem).group(1))
        rng = np.random.default_rng([self.seed, number])
        poses = torch.as_tensor(canonical, dtype=torch.float32)
        evidence = synthesize_evidence(poses, self.rig.cameras, self.noise_model, rng)
        if self.gt_joints == "panoptic15":
            poses = torch.as_tensor(joints19[:, :15], dtype=torch.float32)
        return Frame(
            cameras=self.rig.cameras,
            evidence=evidence,
            poses=poses,
            person_ids=torch.as_tensor(bodies.ids, dtype=torch.long),
            pose_joints=self.gt_joints,
            space_center=self.space_center.clone(),
            space_size=self.space_size.clone(),
            view_names=list(self.rig.names),
            index=number,
            source="panoptic",
        )


class PanopticDataModule(_RigData):
    """The Panoptic ground-truth frames in the real calibration (val / test / predict).

    Args:
        root: the data root (default ``$MVGNN_DATA`` or ../shared/data).
        calibration: the session calibration file (under the root).
        poses: the folder of ``body3DScene_*.json`` files (under the root).
        cameras: HD camera names, in view order (default the standard 5).
        noise: the detection noise model (as for :class:`SyntheticDataModule`).
        seed: the evidence seed.
        gt_joints: ``"canonical15"`` (the evidence's joint set) or ``"panoptic15"`` (the
            set VoxelPose's Panoptic protocol scores).
        min_confidence: Panoptic joints below it are missing (NaN).
        space_center, space_size, space: the capture box (derived from the cameras by
            default), as for :class:`SyntheticDataModule`.
    """

    def __init__(
        self,
        root: str | None = None,
        *,
        calibration: str = PANOPTIC_CALIBRATION,
        poses: str = PANOPTIC_POSES,
        cameras: Sequence[str] = ("00_03", "00_06", "00_12", "00_13", "00_23"),
        noise: Mapping | str | None = None,
        seed: int = 0,
        gt_joints: str = "canonical15",
        min_confidence: float = 0.1,
        space_center: Sequence[float] | None = None,
        space_size: Sequence[float] | None = None,
        space: Mapping | None = None,
        batch_size: int = 1,
        num_workers: int = 0,
        persistent_workers: bool = False,
    ):
        super().__init__(batch_size, num_workers, persistent_workers)
        self.save_hyperparameters()
        if gt_joints not in _PANOPTIC_GT_JOINTS:
            raise ValueError(f"PanopticDataModule: gt_joints = {gt_joints!r}, expected one of "
                             f"{_PANOPTIC_GT_JOINTS}")  # fmt: skip
        calibration_path = require_data(calibration, root, what="PanopticDataModule calibration")
        self.rig = load_rig(str(calibration_path), cameras=_plain(cameras), z_up=True)
        self._set_space(space_center, space_size, space)
        folder = require_data(poses, root, what="PanopticDataModule poses")
        self.files = sorted(folder.glob("body3DScene_*.json"))
        if not self.files:
            raise FileNotFoundError(f"{folder}: no body3DScene_*.json files")
        self.noise_model = noise_model_from_config(_plain(noise))
        self.seed, self.gt_joints = int(seed), gt_joints
        self.sample_seed = self.seed
        self.min_confidence = float(min_confidence)
        self._dataset: PanopticFrames | None = None

    @property
    def dataset(self) -> PanopticFrames:
        if self._dataset is None:
            self._dataset = PanopticFrames(
                self.rig, self.files, noise_model=self.noise_model, seed=self.seed,
                gt_joints=self.gt_joints, min_confidence=self.min_confidence,
                space_center=self.space_center, space_size=self.space_size,
            )  # fmt: skip
        return self._dataset

    def setup(self, stage: str | None = None) -> None:
        self.dataset  # noqa: B018 - builds it

    def train_dataloader(self):
        raise RuntimeError(
            "PanopticDataModule holds the 20 Panoptic ground-truth frames only (val / test / "
            "predict); train on synthetic scenes in the same rig (data=synthetic_panoptic)"
        )

    def val_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset, "val")

    def test_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset, "test")

    def predict_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset)
