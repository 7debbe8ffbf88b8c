"""The Lightning plumbing every graph module shares.

A graph module says how one :class:`~mvgnn.data.frame.Frame` becomes its training sample by
:meth:`~FrameGraphModule.graph_transform` (a picklable transform of its settings, not its
network: :mod:`mvgnn.data.transforms`); the data modules apply it in the dataset, seeded per
(seed, epoch, index), and yield PyG batches ready for the network. The module computes one
loss per stage in ``_step`` and optimises with a partial ``torch.optim`` constructor (Hydra
``_partial_: true``), Adam(lr=1e-4) by default, at a constant rate or on a cosine decay over
the run (``lr_schedule``). Given plain lists of frames (a notebook's DataLoader), it applies
the same transform itself in ``on_before_batch_transfer``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence

import lightning as L
import torch
from torch import Tensor
from torch_geometric.data import Batch

from mvgnn.data.frame import Frame
from mvgnn.data.transforms import GraphTransform, sample_generator
from mvgnn.models.nets import optimizer_factory

__all__ = ["FrameGraphModule"]


class FrameGraphModule(L.LightningModule):
    """Base of MMG, CRG, the MLP-Baseline and PRG.

    Subclasses implement :meth:`graph_transform` and :meth:`_step`, and pass their
    ``optimizer`` and ``lr_schedule`` arguments to :meth:`_set_optimisation`:

    * ``optimizer``: a partial ``torch.optim`` constructor (Hydra ``_partial_: true``) or its
      config; ``None``: Adam at the subclass's :attr:`default_lr`;
    * ``lr_schedule``: ``constant`` or ``cosine`` (:attr:`lr_schedule`).
    """

    default_lr = 1e-4
    optimizer_factory: Callable | None = None
    #: ``constant`` or ``cosine``: the rate decays to zero over the run's optimiser steps
    #: (``Trainer.estimated_stepping_batches``, so ``max_epochs`` or ``max_steps``), a step
    #: at a time. (For ``crg_fused_seeds`` it did not raise the chain's centre accuracy:
    #: ``experiments/results/bench.md``.)
    lr_schedule: str = "constant"
    LR_SCHEDULES = ("constant", "cosine")

    def _set_optimisation(self, optimizer: Callable | Mapping | None, lr_schedule: str) -> None:
        self.optimizer_factory = optimizer_factory(optimizer)
        if lr_schedule not in self.LR_SCHEDULES:
            raise ValueError(
                f"{type(self).__name__}: lr_schedule {lr_schedule!r} is not one of "
                f"{list(self.LR_SCHEDULES)}"
            )
        self.lr_schedule = lr_schedule

    def graph_transform(self, stage: str) -> GraphTransform:
        """The transform turning one frame into this module's ``stage`` sample (``"train"``,
        ``"val"``, ``"test"``): settings and CPU tensors only, picklable for DataLoader
        workers (:mod:`mvgnn.data.transforms`)."""
        raise NotImplementedError

    def frames_to_batch(
        self, frames: Sequence[Frame], *, training: bool, epoch: int | None = None, seed: int = 0
    ) -> Batch:
        """The PyG batch a step consumes, built from a list of frames by
        :meth:`graph_transform`: each frame's noise drawn from ``sample_generator(seed, epoch,
        frame.index)``, validation ones (``training=False``) from epoch 0. Training without an
        ``epoch``: fresh draws (generators seeded from torch's global generator)."""
        transform = self.graph_transform("train" if training else "val")
        if training and epoch is None:
            seeds = torch.randint(2**62, (len(frames),)).tolist()
            generators = [torch.Generator().manual_seed(s) for s in seeds]
        else:
            epoch = int(epoch or 0) if training else 0
            generators = [sample_generator(seed, epoch, f.index) for f in frames]
        return transform.collate([transform(f, g) for f, g in zip(frames, generators, strict=True)])

    def _step(self, batch: Batch, stage: str) -> Tensor:
        """The loss of one batch, logged under ``stage/``."""
        raise NotImplementedError

    def on_module_device(self, graph):
        """``graph`` (a PyG ``Data`` / ``Batch`` or a tensor) on this module's device, for
        inference: the same object where it is there already, else a moved shallow copy.
        PyG's ``Data.to`` moves the attributes in place, and the callers keep using the
        graph's CPU tensors (pixels, initial poses) after the network has run."""
        if isinstance(graph, Tensor):
            return graph.to(self.device)
        devices = {t.device for st in graph.stores for t in st.values() if isinstance(t, Tensor)}
        if devices <= {self.device}:
            return graph
        return copy.copy(graph).to(self.device)

    def log(self, name: str, value, *args, **kwargs) -> None:
        """Lightning's ``log``; validation and test metrics are reduced across DDP ranks
        (each rank sees a shard of the frames, and the epoch figure is the mean over all;
        a no-op in one process). Training metrics stay per rank (no sync per step)."""
        if not name.startswith("train/"):
            kwargs.setdefault("sync_dist", True)
        super().log(name, value, *args, **kwargs)

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        """Records the module's class in the checkpoint (``mvgnn_module``), so that loading
        it as another module is refused by name (:func:`mvgnn.checkpoints.load_module`)."""
        from mvgnn.checkpoints import record_module

        record_module(self, checkpoint)

    def on_before_batch_transfer(self, batch, dataloader_idx: int):
        """A list of frames (a plain DataLoader's) -> one PyG batch by the module's
        transform, seeded by (0, the trainer's epoch, index); the data modules' batches are
        ready and pass through."""
        if isinstance(batch, list) and batch and isinstance(batch[0], Frame):
            training = self.trainer is not None and self.trainer.training
            epoch = int(self.trainer.current_epoch) if training else 0
            return self.frames_to_batch(batch, training=training, epoch=epoch)
        return batch

    def training_step(self, batch: Batch, batch_idx: int) -> Tensor:
        return self._step(batch, "train")

    def validation_step(self, batch: Batch, batch_idx: int) -> Tensor:
        return self._step(batch, "val")

    def test_step(self, batch: Batch, batch_idx: int) -> Tensor:
        return self._step(batch, "test")

    def configure_optimizers(self):
        if self.optimizer_factory is None:
            optimizer = torch.optim.Adam(self.parameters(), lr=self.default_lr)
        else:
            optimizer = self.optimizer_factory(self.parameters())
        if self.lr_schedule == "constant":
            return optimizer
        steps = self.trainer.estimated_stepping_batches
        if not 0 < steps < float("inf"):
            raise ValueError(
                f"{type(self).__name__}: lr_schedule {self.lr_schedule!r} needs a run of known "
                f"length (trainer.max_epochs or trainer.max_steps), got {steps} steps"
            )
        decay = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=int(steps))
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": decay, "interval": "step"}}
