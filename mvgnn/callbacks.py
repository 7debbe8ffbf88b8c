"""Lightning callbacks of mvgnn's training runs (``conf/callbacks/``).

:class:`RandomStateCheckpoint` makes a resumed run continue with the random numbers the
uninterrupted run would have drawn. Lightning checkpoints the weights, optimiser, schedulers
and loop counters but not the global random generators. mvgnn's training samples do not draw
from them: the synthetic scenes and the modules' training graphs (the CRG's query points, the
PRG's root and pose jitter, the MMG's centre noise) are dataset transforms seeded per (seed,
epoch, index) (:mod:`mvgnn.data.transforms`), so a resume sees the same samples with or
without it; it keeps anything else a run draws from the global generators in step.

:func:`training_progress` gives Lightning's bar on a terminal and :class:`LoggedProgress`'s
log lines elsewhere (a bar's redraws would flood a log file or a pipe).
"""

from __future__ import annotations

import logging
import random
import sys
import time
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import ProgressBar

__all__ = ["LoggedProgress", "RandomStateCheckpoint", "training_progress"]

log = logging.getLogger(__name__)

_KEYS = ("torch", "numpy", "python")


class RandomStateCheckpoint(L.Callback):
    """Saves the global random states (torch CPU, numpy, python ``random``) in every
    checkpoint and restores them when training resumes from one.

    The states are those at the moment the checkpoint is written (for ``ModelCheckpoint``: the
    end of an epoch's validation), so the next epoch draws what it would have drawn. The
    validation loop must not draw from them (mvgnn's does not; Lightning's sanity check runs
    inside ``isolate_rng``). CUDA generators are not saved: GPU training is not bitwise
    deterministic anyway (scatter's atomics), see the README's "Determinism".

    The states are stored as plain tensors and lists, so that a checkpoint still loads with
    ``torch.load(weights_only=True)``.
    """

    # numpy's legacy global generator on purpose: it is the one seed_everything seeds.
    def state_dict(self) -> dict[str, Any]:
        kind, keys, position, has_gauss, cached = np.random.get_state()  # noqa: NPY002
        version, python_state, gauss = random.getstate()
        return {
            "torch": torch.get_rng_state(),
            "numpy": [
                str(kind),
                torch.from_numpy(keys.astype(np.int64)),
                int(position),
                int(has_gauss),
                float(cached),
            ],
            "python": [int(version), list(python_state), gauss],
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        missing = [k for k in _KEYS if k not in state_dict]
        if missing:
            raise ValueError(
                f"RandomStateCheckpoint: the checkpoint's callback state lacks {missing} "
                f"(expected the keys {list(_KEYS)})"
            )
        torch.set_rng_state(state_dict["torch"])
        kind, keys, position, has_gauss, cached = state_dict["numpy"]
        np.random.set_state(  # noqa: NPY002
            (kind, keys.numpy().astype(np.uint32), int(position), int(has_gauss), float(cached))
        )
        version, python_state, gauss = state_dict["python"]
        random.setstate((int(version), tuple(python_state), gauss))


def _seconds(value: float) -> str:
    return f"{value:.1f} s" if value < 10 else f"{value:.0f} s"


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or replaced by something without isatty
        return False


def training_progress(enabled: bool = True, every: float = 10.0) -> L.Callback:
    """The progress of a Lightning run (``conf/callbacks/default.yaml``): on a terminal,
    Lightning's own bar (this returns a callback that does nothing); otherwise (a log file,
    a pipe: the bar's redraws would flood it) a :class:`LoggedProgress` that logs a line
    every ``every`` percent. ``enabled``: the trainer's ``enable_progress_bar`` (false: no
    progress at all)."""
    if not enabled or _is_terminal(sys.stdout):  # where Lightning's bar writes
        return L.Callback()
    return LoggedProgress(every=every)


class LoggedProgress(ProgressBar):
    """Lightning's progress as log lines: one every ``every`` percent of the fit (of its
    epochs, or of ``max_steps``) with the progress-bar metrics, the time spent and left, one
    at its end; the same for testing."""

    def __init__(self, every: float = 10.0):
        super().__init__()
        if not 0 < every <= 100:
            raise ValueError(f"every: {every}; expected a percentage in (0, 100]")
        self.every = float(every)
        self._enabled = True
        self._start: float | None = None
        self._first = 0.0
        self._logged = -1

    def disable(self) -> None:
        self._enabled = False

    def enable(self) -> None:
        self._enabled = True

    def _metrics(self, trainer, module) -> str:
        items = self.get_metrics(trainer, module)
        items.pop("v_num", None)
        shown = []
        for name, value in items.items():
            value = value.item() if hasattr(value, "item") else value
            shown.append(f"{name} {value:.4g}" if isinstance(value, float) else f"{name} {value}")
        return ", ".join(shown)

    def _fraction(self, trainer, batch: int) -> float | None:
        per_epoch = self.total_train_batches
        if trainer.max_steps and trainer.max_steps > 0 and (trainer.max_epochs or -1) < 0:
            return min(1.0, trainer.global_step / trainer.max_steps)
        if not trainer.max_epochs or trainer.max_epochs < 0 or per_epoch in (0, float("inf")):
            return None
        return min(1.0, (trainer.current_epoch + batch / per_epoch) / trainer.max_epochs)

    def on_train_start(self, trainer, pl_module) -> None:
        self._start = time.perf_counter()
        self._first = self._fraction(trainer, 0) or 0.0
        self._logged = int(self._first * 100 // self.every)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        fraction = self._fraction(trainer, batch_idx + 1)
        if not self._enabled or fraction is None or self._start is None:
            return
        step = int(fraction * 100 // self.every)
        if step <= self._logged:
            return
        self._logged = step
        spent = time.perf_counter() - self._start
        done = fraction - self._first
        left = f", ~{_seconds(spent * (1 - fraction) / done)} left" if done > 0 else ""
        epochs = f"epoch {trainer.current_epoch + 1}/{trainer.max_epochs}"
        batches = f"batch {batch_idx + 1}/{self.total_train_batches}"
        metrics = self._metrics(trainer, pl_module)
        log.info(
            "training: %d%% (%s, %s), %s%s%s",
            round(100 * fraction),
            epochs,
            batches,
            _seconds(spent),
            left,
            f"; {metrics}" if metrics else "",
        )

    def on_train_end(self, trainer, pl_module) -> None:
        if not self._enabled or self._start is None:
            return
        metrics = self._metrics(trainer, pl_module)
        spent = time.perf_counter() - self._start
        log.info(
            "training: done, %d epoch(s) in %s%s",
            trainer.current_epoch,
            _seconds(spent),
            f"; {metrics}" if metrics else "",
        )

    def on_test_start(self, trainer, pl_module) -> None:
        self._test_logged = 0

    def on_test_batch_end(
        self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0
    ) -> None:
        if self.has_dataloader_changed(dataloader_idx):
            self._test_logged = 0
        total = self.total_test_batches_current_dataloader
        if not self._enabled or not total or total == float("inf"):
            return
        step = int((batch_idx + 1) * 100 / total // self.every)
        if step > getattr(self, "_test_logged", 0):
            self._test_logged = step
            log.info(
                "testing: %d%% (batch %d/%d)",
                round(100 * (batch_idx + 1) / total),
                batch_idx + 1,
                total,
            )
