"""The real Shelf test frames: :class:`ShelfFrames` and :class:`ShelfDataModule` (see
:mod:`mvgnn.data.datamodules`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from mvgnn.data.datamodules.base import _plain, _RecordedData, load_rig
from mvgnn.data.frame import Frame
from mvgnn.geometry import Rig
from mvgnn.paths import require_data

__all__ = ["SHELF_DIR", "ShelfDataModule", "ShelfFrames"]

SHELF_DIR = "shelf/4d_association"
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


class ShelfDataModule(_RecordedData):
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

    no_training = (
        "holds the real Shelf test frames only (test / predict); train on synthetic scenes in "
        "the same rig (data=synthetic_shelf)"
    )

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
