"""Lightning callbacks of mvgnn's training runs (``conf/callbacks/``).

:class:`RandomStateCheckpoint` makes a resumed run continue with the random numbers the
uninterrupted run would have drawn. Lightning checkpoints the weights, optimiser, schedulers
and loop counters but not the global random generators, and mvgnn's training batches draw from
them (the CRG's query points, the PRG's root and pose jitter, the MMG's centre noise): without
it, the epochs after a resume see other draws and end elsewhere (``tests/test_train.py``).
The synthetic scenes need nothing: they are a function of (seed, epoch, index)
(:class:`~mvgnn.data.datamodules.FrameLoader`).
"""

from __future__ import annotations

import random
from typing import Any

import lightning as L
import numpy as np
import torch

__all__ = ["RandomStateCheckpoint"]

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
            "numpy": [str(kind), torch.from_numpy(keys.astype(np.int64)), int(position),
                      int(has_gauss), float(cached)],
            "python": [int(version), list(python_state), gauss],
        }  # fmt: skip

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
