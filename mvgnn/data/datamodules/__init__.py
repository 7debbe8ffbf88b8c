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

The package's modules: :mod:`~mvgnn.data.datamodules.base` (the loaders, the rig and noise
model from a config value, the shared face), :mod:`~mvgnn.data.datamodules.synthetic`,
:mod:`~mvgnn.data.datamodules.shelf` and :mod:`~mvgnn.data.datamodules.panoptic`.
"""

from mvgnn.data.datamodules.base import (
    FrameLoader,
    checked_rig,
    collate_frames,
    load_rig,
    noise_model_from_config,
)
from mvgnn.data.datamodules.panoptic import (
    PANOPTIC_CALIBRATION,
    PANOPTIC_POSES,
    PANOPTIC_SESSION,
    PanopticDataModule,
    PanopticFrames,
)
from mvgnn.data.datamodules.shelf import SHELF_DIR, ShelfDataModule, ShelfFrames
from mvgnn.data.datamodules.synthetic import SyntheticDataModule

__all__ = [
    "PANOPTIC_CALIBRATION",
    "PANOPTIC_POSES",
    "PANOPTIC_SESSION",
    "SHELF_DIR",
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
