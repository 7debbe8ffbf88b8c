"""Synthetic scenes in any rig: :class:`SyntheticDataModule` (see
:mod:`mvgnn.data.datamodules`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from mvgnn.data.datamodules.base import (
    FrameLoader,
    _plain,
    _RigData,
    load_rig,
    noise_model_from_config,
)
from mvgnn.data.synthetic import SceneSampler, SyntheticFrames, checked_noise_levels
from mvgnn.paths import require_data

__all__ = ["SyntheticDataModule"]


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
            shipped default, ``"generic"``, ``"zero"``, ``"clean"``, a YAML file, or a mapping
            of fields to change (and a ``level`` to scale it by).
        noise_levels: ``[low, high]``: the training and validation scenes' evidence from
            the noise model scaled by a level drawn per scene in that range
            (:class:`~mvgnn.data.synthetic.SyntheticFrames`); the test scenes keep the model
            as it is. ``None``: every set at the model.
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
        noise_levels: Sequence[float] | None = None,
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
        try:
            self.noise_levels = checked_noise_levels(_plain(noise_levels))
        except (TypeError, ValueError) as err:
            raise ValueError(f"SyntheticDataModule: {err}") from None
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
                noise_levels=self.noise_levels if split != "test" else None,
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
