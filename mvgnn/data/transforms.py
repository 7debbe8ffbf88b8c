"""Training graphs as dataset transforms: one frame -> one module's graph(s), seeded.

A graph module (:mod:`mvgnn.models`) says how it trains by a *transform*
(``module.graph_transform(stage)``): a picklable function object holding the module's
settings and CPU tensors, never its network, that turns one :class:`~mvgnn.data.frame.Frame`
into the module's training sample (a PyG ``Data``: CRG's query graphs, PRG's pose graphs, MMG's
matching graph, the volumetric modules' cubes and grids) and draws all of the sample's noise
from the ``torch.Generator`` it is given. The data side calls it with
:func:`sample_generator` of ``(seed, epoch, index)``, so a sample does not depend on which
DataLoader worker or DDP rank makes it, and the training epoch ``e`` of a run sees the same
samples in one process, with workers, on several ranks or in a notebook. Validation and test
samples are those of epoch 0 in every epoch (like with like).

:class:`GraphTransform` is the base (its :meth:`~GraphTransform.collate` batches samples with
PyG's ``Batch.from_data_list``, the one batching path); :class:`TransformedFrames` applies a
transform to a map-style dataset of frames (the synthetic stream applies its own:
:attr:`~mvgnn.data.synthetic.SyntheticFrames.transform`); :func:`collate_samples` batches
whatever a loader yields (frames stay a list).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset
from torch_geometric.data import Batch, Data

from mvgnn.data.frame import Frame

__all__ = [
    "STAGES",
    "GraphTransform",
    "TransformedFrames",
    "collate_samples",
    "sample_generator",
    "sample_seed",
]

#: The stages a transform is made for; ``"val"`` and ``"test"`` draw alike.
STAGES = ("train", "val", "test")

# Tells the graph noise's stream apart from the scene's (numpy's default_rng([seed, e, i])).
_GRAPH_STREAM = 0x6D76676E


def sample_seed(seed: int, epoch: int, index: int) -> int:
    """A 63-bit seed that is a stable function of ``(seed, epoch, index)`` (numpy's
    ``SeedSequence`` mixing: the same on every machine and Python, unlike ``hash``)."""
    values = [int(seed), int(epoch), int(index)]
    if min(values) < 0:
        raise ValueError(f"sample_seed: seed, epoch and index must be >= 0, got {values}")
    words = np.random.SeedSequence(values, spawn_key=(_GRAPH_STREAM,)).generate_state(2)
    return (int(words[0]) | int(words[1]) << 32) & (2**63 - 1)


def sample_generator(seed: int, epoch: int, index: int) -> torch.Generator:
    """The CPU generator of sample ``index`` of ``epoch`` under ``seed``."""
    return torch.Generator().manual_seed(sample_seed(seed, epoch, index))


def _check_stage(stage: str, who: str) -> str:
    if stage not in STAGES:
        raise ValueError(f"{who}: stage {stage!r} is not one of {list(STAGES)}")
    return stage


class GraphTransform:
    """Base of the modules' transforms: ``transform(frame, generator) -> sample``.

    ``stage``: ``"train"`` draws the training noise; ``"val"`` / ``"test"`` the
    validation samples (the same distributions where a module validates on them, else none,
    as MMG's detected centres). Subclasses implement :meth:`__call__`; :meth:`collate` may
    check a batch before PyG batches it.
    """

    def __init__(self, stage: str):
        self.stage = _check_stage(stage, type(self).__name__)

    @property
    def training(self) -> bool:
        return self.stage == "train"

    def __call__(self, frame: Frame, generator: torch.Generator) -> Data:
        raise NotImplementedError

    @staticmethod
    def ground_truth(frame: Frame, who: str, *, evidence_joints: bool = False) -> torch.Tensor:
        """``frame.poses``, refused (``ValueError`` naming ``who`` and the frame) where the
        frame has none, or with ``evidence_joints`` where they are in another skeleton than
        the evidence."""
        if frame.poses is None:
            raise ValueError(
                f"{who}: frame {frame.index} of {frame.source!r} has no ground-truth poses to "
                "train on"
            )
        if evidence_joints and frame.pose_joints != frame.evidence.joints:
            raise ValueError(
                f"{who}: frame {frame.index}: ground truth in {frame.pose_joints!r}, evidence "
                f"in {frame.evidence.joints!r}; training needs ground truth in the evidence's "
                "skeleton"
            )
        return frame.poses

    def collate(self, samples: Sequence[Data]) -> Batch:
        """One PyG batch of samples (``Batch.from_data_list``: their ``__inc__`` /
        ``__cat_dim__``)."""
        return Batch.from_data_list(list(samples))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(stage={self.stage!r})"


def collate_samples(batch: Sequence):
    """Frames -> the list of them; PyG samples -> one ``Batch``."""
    if batch and isinstance(batch[0], Data):
        return Batch.from_data_list(list(batch))
    return list(batch)


class TransformedFrames(Dataset):
    """A map-style dataset of frames with a transform applied: item ``k`` is
    ``transform(frames[k], sample_generator(seed, epoch, frame.index))``.

    The frame's own ``index`` (not ``k``) seeds it, so a subset of frames draws what the
    whole set draws for them. ``epoch`` stays 0 unless :meth:`set_epoch` moves it.
    """

    def __init__(
        self, frames: Dataset, transform: GraphTransform, *, seed: int = 0, epoch: int = 0
    ):
        self.frames, self.transform = frames, transform
        self.seed, self.epoch = int(seed), int(epoch)

    def __len__(self) -> int:
        return len(self.frames)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __getitem__(self, k: int):
        frame = self.frames[k]
        return self.transform(frame, sample_generator(self.seed, self.epoch, frame.index))
