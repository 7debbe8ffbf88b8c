"""The Panoptic ground-truth frames through the real calibration: :class:`PanopticFrames`
and :class:`PanopticDataModule` (see :mod:`mvgnn.data.datamodules`).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from mvgnn.data.datamodules.base import (
    FrameLoader,
    _plain,
    _RecordedData,
    load_rig,
    noise_model_from_config,
)
from mvgnn.data.frame import Frame
from mvgnn.geometry import Rig
from mvgnn.paths import require_data

__all__ = [
    "PANOPTIC_CALIBRATION",
    "PANOPTIC_POSES",
    "PANOPTIC_SESSION",
    "PanopticDataModule",
    "PanopticFrames",
]

PANOPTIC_SESSION = "panoptic/160906_band1"
PANOPTIC_CALIBRATION = f"{PANOPTIC_SESSION}/calibration_160906_band1.json"
PANOPTIC_POSES = f"{PANOPTIC_SESSION}/hdPose3d_stage1_coco19"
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


class PanopticDataModule(_RecordedData):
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

    no_training = (
        "holds the 20 Panoptic ground-truth frames only (val / test / predict); train on "
        "synthetic scenes in the same rig (data=synthetic_panoptic)"
    )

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

    def val_dataloader(self) -> FrameLoader:
        return self._loader(self.dataset, "val")
